"""NVIDIA's omniverse-asset-validator on usdrig's outputs (see docs/asset-validator.md).

Every output kind is written through the command line, as a user would, and
validated with the validator's default rules. The requirement is no error:
an issue of severity ERROR (the rule itself broke) or FAILURE (the asset
breaks the rule). Warnings are not errors and are not asserted.

One rule is excepted, precisely: ``UsdAsciiPerformanceChecker`` fails every
``.usda`` holding an array longer than 64 values or more than 4 time samples,
that is every rig and every animation written as text. The same output
written as ``.usdc`` must then pass with no error at all, and the ``.usda``
must differ from it by that one finding only.

Without the validator installed these tests are skipped, except with
``CI=true``, where its absence is a failure.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, replace
from pathlib import Path

import pytest

from conftest import in_ci
from usdrig.cli import main

# Outside CI a missing validator skips this module; in CI every test here fails
# with the reason (a collection error would stop the whole run instead).
MISSING = ""
try:
    import omni.asset_validator as oav
except ImportError as exc:  # only a missing package; anything else is a real error
    if not in_ci():
        oav = pytest.importorskip(
            "omni.asset_validator", reason="omniverse-asset-validator is not installed"
        )
    oav = None
    MISSING = (
        f"omniverse-asset-validator is not installed ({exc}); CI=true requires it: "
        "pip install omniverse-asset-validator"
    )

TRACTOR = "meshes/usd-mini-car-kit/assets/vehicles/tractor/asset/tractorFullAsset.usda"
WALK = "motion/clips/cmu_12_01_walk.bvh"
LEELA = "meshes/quaternius-mech/Leela.glb"

# The validator's two severities (IssueSeverity names) that mean "does not
# pass": ERROR = the rule raised, FAILURE = the asset fails the rule.
ERRORS = ("ERROR", "FAILURE")
# The one rule excepted for .usda outputs (docs/asset-validator.md says why).
ASCII_RULE = "UsdAsciiPerformanceChecker"


@dataclass(frozen=True, order=True)
class Issue:
    """One validator issue, reduced to what is compared: rule, severity, where, message."""

    rule: str
    severity: str
    at: str
    message: str


def _issues(engine: oav.ValidationEngine, path: Path) -> list[Issue]:
    results = engine.validate(str(path))
    return sorted(
        Issue(
            rule=i.rule.__name__ if i.rule else "",
            severity=i.severity.name,
            at=i.at.as_str() if i.at else "",
            message=i.message or "",
        )
        for i in results.issues()
    )


def _errors(issues: list[Issue]) -> list[Issue]:
    return [i for i in issues if i.severity in ERRORS]


def _show(issues: list[Issue]) -> str:
    return "\n".join(f"{i.severity} {i.rule} {i.at}: {i.message}" for i in issues)


def _cli(*args: object) -> None:
    assert main([str(a) for a in args]) == 0, f"usdrig {' '.join(map(str, args))} failed"


@pytest.fixture(scope="module")
def engine() -> oav.ValidationEngine:
    if oav is None:
        pytest.fail(MISSING, pytrace=False)
    return oav.ValidationEngine()


@pytest.fixture(scope="module")
def outputs(shared_data: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Every output kind, each as .usda and .usdc, written by the CLI."""
    out = tmp_path_factory.mktemp("oav")
    _cli("demo", "--inputs", out / "demo")
    files = {}
    for ext in ("usda", "usdc"):
        files[f"robot.{ext}"] = out / f"robot.{ext}"
        _cli("rig", out / "demo" / "robot.glb", files[f"robot.{ext}"])
        files[f"walk.{ext}"] = out / f"walk.{ext}"
        _cli("motion", shared_data / WALK, files[f"walk.{ext}"])
        files[f"leela.{ext}"] = out / f"leela.{ext}"
        _cli("rig", shared_data / LEELA, files[f"leela.{ext}"])
        files[f"robot_walk.{ext}"] = out / f"robot_walk.{ext}"
        _cli(out / "demo" / "robot.glb", shared_data / WALK, files[f"robot_walk.{ext}"])
    files["tractor.usda"] = out / "tractor.usda"
    _cli("rig", shared_data / TRACTOR, files["tractor.usda"], "--components", "prims", "--as-layer")
    return files


CASES = ["robot", "walk", "leela", "robot_walk"]


def _assert_no_errors(errors: list[Issue], name: str) -> None:
    assert errors == [], f"{name}: validator errors:\n{_show(errors)}"


@pytest.mark.parametrize("name", CASES)
def test_usdc_output_has_no_errors(engine: oav.ValidationEngine, outputs, name: str) -> None:
    errors = _errors(_issues(engine, outputs[f"{name}.usdc"]))
    _assert_no_errors(errors, f"{name}.usdc")


@pytest.mark.parametrize("name", CASES)
def test_usda_output_fails_only_the_ascii_rule(
    engine: oav.ValidationEngine, outputs, name: str
) -> None:
    path = outputs[f"{name}.usda"]
    issues = _issues(engine, path)
    ascii_issues = [i for i in issues if i.rule == ASCII_RULE]
    # The exception, exactly: the ASCII rule's FAILUREs about this layer, one per
    # kind of large data it holds (the animated rig has both).
    kinds = {
        "robot": {"array lengths"},
        "leela": {"array lengths"},
        "walk": {"numbers of time samples"},
        "robot_walk": {"array lengths", "numbers of time samples"},
    }[name]
    assert len(ascii_issues) == len(kinds), _show(ascii_issues)
    found = set()
    for issue in ascii_issues:
        assert issue.severity == "FAILURE"
        assert f"in '{path}' have large" in issue.message
        found |= {k for k in kinds if f"have large {k}" in issue.message}
    assert found == kinds
    # Apart from it the text file is judged exactly as its binary twin.
    rest = [i for i in issues if i.rule != ASCII_RULE]
    assert rest == _issues(engine, outputs[f"{name}.usdc"])
    _assert_no_errors(_errors(rest), f"{name}.usda")


_ABS_PATH = re.compile(r"/[^\s'\"@<>]+")


def _resolved(issue: Issue) -> Issue:
    msg = _ABS_PATH.sub(lambda m: os.path.realpath(m.group(0)), issue.message)
    return replace(issue, message=msg)


def test_rig_layer_adds_no_errors_to_its_input(
    engine: oav.ValidationEngine, outputs, shared_data: Path
) -> None:
    """``--as-layer`` output: every error is one the input itself has.

    The tractor's own layers fail MaterialUsdPreviewSurfaceChecker (vector3f
    texture outputs), MissingReferenceChecker (its textures are absent on
    purpose) and the ASCII rule (its ASCII ``.usd`` geometry layers); none of
    that is usdrig's to fix, since the rig layer leaves the input untouched.
    """
    path = outputs["tractor.usda"]
    errors = _errors(_issues(engine, path))
    input_errors = _errors(_issues(engine, shared_data / TRACTOR))
    assert input_errors, "the tractor was expected to have findings of its own"
    # The rig layer sublayers the input by a relative path, so its findings
    # name the input's files by the path seen from the output (which may pass
    # through a symlinked data folder); compare them with paths resolved.
    known = {_resolved(e) for e in input_errors}
    new = sorted(e for e in set(errors) if _resolved(e) not in known)
    assert new == [], f"errors the rig layer adds:\n{_show(new)}"
    # No finding is about the rig layer itself (the ASCII rule names each layer).
    assert not [e for e in errors if str(path) in e.message]


@pytest.mark.parametrize("ext", ["usdc", "usdz"])
def test_textured_model_outputs_have_no_errors(
    engine: oav.ValidationEngine, tmp_path: Path, ext: str
) -> None:
    """The textured robot (two textures, two UV sets, normal map, MASK, BLEND) through
    the main job: the materials, their textures and the package pass with no error."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from textured_model import write_textured_inputs

    model, walk = write_textured_inputs(tmp_path / "in")
    out = tmp_path / f"textured.{ext}"
    _cli(model, walk, out)
    issues = _issues(engine, out)
    _assert_no_errors(_errors(issues), out.name)
    rules = {i.rule for i in issues}
    assert not {r for r in rules if "Material" in r or "Texture" in r} - {
        "NormalMapTextureChecker"
    }, _show(issues)
