"""``usdrig check``: the rules, the UsdValidation plugin, --fix, the CLI.

Every rule has one tiny bad file in tests/fixtures/check/ (each breaks one rule of
``good.usda``); the real broken and valid stages of
``../shared/data/usd-validation`` are checked too.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, UsdValidation, Vt

from conftest import FIXTURES as CONFTEST_FIXTURES
from usdrig import checks
from usdrig.checks import registry
from usdrig.checks.fix import default_output, fix_file
from usdrig.checks.run import check_file
from usdrig.checks.skinning import SkinWeights
from usdrig.checks.validate import Finding, counts, errors, validate_file, validate_stage
from usdrig.cli import main
from usdrig.errors import OutputError, UsdInputError

FIXTURES = CONFTEST_FIXTURES / "check"
PREFIX = checks.PLUGIN_NAME + ":"

# fixture -> (rule, problem name, severity, words the message must contain)
BAD_FIXTURES = {
    "stage_metadata_missing": ("StageMetadata", "MissingUpAxis", "error", "upAxis is not authored"),
    "stage_time_codes_missing": (
        "StageTimeCodes",
        "MissingTimeCodes",
        "error",
        "startTimeCode, endTimeCode, timeCodesPerSecond are not authored",
    ),
    "skin_binding_api_missing": (
        "SkinBindingAPI",
        "MissingSkelBindingAPI",
        "error",
        "authored without SkelBindingAPI",
    ),
    "skin_not_under_skelroot": (
        "SkinUnderSkelRoot",
        "NotUnderSkelRoot",
        "error",
        "outside any SkelRoot",
    ),
    "skin_skeleton_not_skeleton": (
        "SkinSkeleton",
        "NotASkeleton",
        "error",
        "targets </Rig/Other>, a Xform prim, not a Skeleton",
    ),
    "skin_interpolation_mismatch": (
        "SkinPrimvarLayout",
        "InterpolationMismatch",
        "error",
        "interpolation 'vertex' differs from jointIndices interpolation 'constant'",
    ),
    "skin_primvar_length": (
        "SkinPrimvarLength",
        "LengthMismatch",
        "error",
        "jointIndices has 2 values, expected 1 (elementSize 1, constant)",
    ),
    "skin_joint_index_range": (
        "SkinJointIndices",
        "IndexOutOfRange",
        "error",
        "outside 0..0 (first: element 0 = 1)",
    ),
    "skin_weights_negative": (
        "SkinWeights",
        "NegativeWeight",
        "error",
        "(first: element 1 = -0.5)",
    ),
    "skin_weights_sum": ("SkinWeights", "NotNormalized", "error", "group 0 sums to 0.5"),
    "skin_geom_bind_moved": (
        "SkinGeomBindTransform",
        "BindPoseMoved",
        "error",
        "moves 3 of 3 points away from where they are authored, up to 5",
    ),
    "skelroot_unbound_mesh": (
        "SkelRootUnboundMesh",
        "UnboundMesh",
        "warning",
        "Mesh under SkelRoot </Rig> is not skinned by any Skeleton",
    ),
    "skel_joints_not_parent_first": (
        "SkelJointTopology",
        "NotParentFirst",
        "error",
        "joint 'root/arm' (0) comes before its parent 'root'",
    ),
    "skel_joints_duplicate": (
        "SkelJointTopology",
        "DuplicateJoint",
        "error",
        "'root' more than once",
    ),
    "skel_rest_transforms_count": (
        "SkelTransforms",
        "CountMismatch",
        "error",
        "restTransforms has 2 entries but the Skeleton has 1 joint",
    ),
    "anim_unknown_joint": ("AnimJoints", "UnknownJoint", "error", "('root/nope')"),
    "anim_sample_length": (
        "AnimSampleLengths",
        "LengthMismatch",
        "error",
        "rotations has the wrong length at 1 time(s) (first: 2 values at time 1)",
    ),
    "anim_quaternion_not_unit": ("AnimUnitQuaternions", "NotUnit", "error", "length 0.5"),
    "anim_non_finite": ("AnimFiniteValues", "NonFinite", "error", "translations holds NaN"),
    "geom_non_finite": (
        "GeomFiniteValues",
        "NonFinite",
        "error",
        "points holds NaN or infinite values at 1 time(s) (first: 1 number at the default time)",
    ),
}

# ../shared/data/usd-validation/bad: file -> the usdrig rules that must fail, exactly.
SHARED_BAD = {
    "anim_unknown_joint.usda": {"AnimJoints"},
    "bind_transforms_count_mismatch.usda": {"SkelTransforms"},
    "element_size_mismatch.usda": {"SkinPrimvarLayout", "SkinPrimvarLength"},
    "joint_index_out_of_range.usda": {"SkinJointIndices"},
    "missing_binding_api.usda": {"SkinBindingAPI"},
    "missing_skel_skeleton.usda": {"SkinSkeleton"},
    "not_under_skelroot.usda": {"SkinUnderSkelRoot"},
    "primvar_length_mismatch.usda": {"SkinPrimvarLength"},
    "weights_not_normalized.usda": {"SkinWeights"},
}


def usdrig_rules(findings: list[Finding], severities=("error", "warning")) -> set[str]:
    """Rule names (without the plugin prefix and problem name) of usdrig's findings."""
    return {
        f.rule[len(PREFIX) :].split(".")[0]
        for f in findings
        if f.rule.startswith(PREFIX) and f.severity in severities
    }


def copy_fixture(name: str, tmp_path: Path) -> Path:
    dst = tmp_path / f"{name}.usda"
    dst.write_bytes((FIXTURES / f"{name}.usda").read_bytes())
    return dst


# -- rules on the tiny fixtures ------------------------------------------------------------


def test_good_fixture_has_no_findings_at_all() -> None:
    assert [f.one_line() for f in validate_file(FIXTURES / "good.usda")] == []


@pytest.mark.parametrize("name", sorted(BAD_FIXTURES))
def test_each_bad_fixture_breaks_exactly_its_rule(name: str) -> None:
    rule, problem, severity, words = BAD_FIXTURES[name]
    findings = validate_file(FIXTURES / f"{name}.usda")
    assert usdrig_rules(findings) == {rule}
    mine = [f for f in findings if f.rule == f"{PREFIX}{rule}.{problem}"]
    assert mine, [f.one_line() for f in findings]
    assert all(f.severity == severity for f in mine)
    assert any(words in f.message for f in mine), [f.message for f in mine]
    assert all("\n" not in f.message for f in findings)


def test_every_rule_has_a_bad_fixture() -> None:
    assert {r.name for r in checks.RULES} == {v[0] for v in BAD_FIXTURES.values()}
    on_disk = {p.stem for p in FIXTURES.glob("*.usda")} - {"good"}
    assert on_disk == set(BAD_FIXTURES)


def test_rules_are_small_classes_with_a_name_and_one_line_description() -> None:
    names = [r.name for r in checks.RULES]
    assert len(set(names)) == len(names)
    for r in checks.RULES:
        assert type(r).__name__ == r.name
        assert r.description.endswith(".") and "\n" not in r.description
        assert r.kind in ("stage", "prim")


def test_check_stage_runs_the_rules_without_the_registry() -> None:
    stage = Usd.Stage.Open(str(FIXTURES / "skin_weights_sum.usda"))
    issues = checks.check_stage(stage)
    assert [(i.name, i.path) for i in issues] == [("NotNormalized", "/Rig/Tri")]


def test_broken_skinning_prints_no_usd_warnings(capfd) -> None:
    # UsdSkel prints a warning when it is asked to skin broken data; the rules that
    # use UsdSkel.Cache only do so on clean data, so findings are the only output.
    for name in BAD_FIXTURES:
        validate_file(FIXTURES / f"{name}.usda")
    for path in sorted(Path(FIXTURES).glob("*.usda")):
        validate_file(path)
    assert capfd.readouterr().err == ""


def test_weights_within_float32_rounding_pass(tmp_path: Path) -> None:
    stage = Usd.Stage.Open(str(FIXTURES / "good.usda"))
    mesh = stage.GetPrimAtPath("/Rig/Tri")
    third = np.float32(1.0) / np.float32(3.0)
    mesh.GetAttribute("primvars:skel:jointIndices").Set(Vt.IntArray([0, 0, 0]))
    w = mesh.GetAttribute("primvars:skel:jointWeights")
    w.Set(Vt.FloatArray([float(third)] * 3))
    UsdGeom.Primvar(w).SetElementSize(3)
    UsdGeom.Primvar(mesh.GetAttribute("primvars:skel:jointIndices")).SetElementSize(3)
    assert abs(3 * float(third) - 1) > 0  # really not exactly 1 in float32
    assert usdrig_rules(validate_stage(stage)) == set()
    w.Set(Vt.FloatArray([float(third)] * 2 + [float(third) * 1.001]))
    assert usdrig_rules(validate_stage(stage)) == {"SkinWeights"}


def test_geom_bind_transform_matching_the_mesh_transform_passes() -> None:
    # A mesh placed by its own transform, with geomBindTransform = that transform, is
    # where the bind pose expects it; without geomBindTransform it is not.
    stage = Usd.Stage.Open(str(FIXTURES / "good.usda"))
    mesh = stage.GetPrimAtPath("/Rig/Tri")
    move = Gf.Matrix4d().SetTranslate(Gf.Vec3d(0, 3, 0))
    UsdGeom.Xformable(mesh).AddTransformOp().Set(move)
    assert usdrig_rules(validate_stage(stage)) == {"SkinGeomBindTransform"}
    UsdSkel.BindingAPI(mesh).CreateGeomBindTransformAttr(move)
    assert usdrig_rules(validate_stage(stage)) == set()


def test_time_dependent_rules_look_only_at_the_asked_times() -> None:
    stage = Usd.Stage.Open(str(FIXTURES / "anim_sample_length.usda"))
    registry = UsdValidation.ValidationRegistry()
    validator = registry.GetOrLoadValidatorByName(PREFIX + "AnimSampleLengths")
    assert validator.GetMetadata().isTimeDependent
    context = UsdValidation.ValidationContext([validator])
    at0 = UsdValidation.ValidationTimeRange(Gf.Interval(0, 0))
    at1 = UsdValidation.ValidationTimeRange(Gf.Interval(1, 1))
    assert [e.GetName() for e in context.Validate(stage, at0)] == []
    assert [e.GetName() for e in context.Validate(stage, at1)] == ["LengthMismatch"]


def test_a_failing_rule_becomes_an_internal_error_finding() -> None:
    stage = Usd.Stage.CreateInMemory()

    def broken():
        yield checks.Issue("X", "error", "/", "fine")
        raise ValueError("boom")

    errs = registry._to_errors(stage, broken(), checks.RULES[0])
    assert [e.GetName() for e in errs] == ["X", "InternalError"]
    assert "ValueError: boom" in errs[1].GetMessage()


# -- the real shared stages ----------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(SHARED_BAD))
def test_shared_bad_stage_fails_with_the_right_rule(shared_data: Path, name: str) -> None:
    path = shared_data / "usd-validation" / "bad" / name
    findings = validate_file(path)
    assert usdrig_rules(findings, ("error",)) == SHARED_BAD[name]
    assert usdrig_rules(findings, ("warning",)) == set()


def test_shared_bad_folder_is_all_mapped(shared_data: Path) -> None:
    assert {p.name for p in (shared_data / "usd-validation" / "bad").glob("*.usd*")} == set(
        SHARED_BAD
    )


@pytest.mark.parametrize("name", ["tiny_rigid.usda", "tiny_vertex.usda"])
def test_shared_good_stage_passes_without_warnings(shared_data: Path, name: str) -> None:
    findings = validate_file(shared_data / "usd-validation" / "good" / name)
    assert counts(findings) == {"error": 0, "warning": 0, "info": 0}, [
        f.one_line() for f in findings
    ]


def test_usdrig_outputs_pass_strict(tmp_path: Path, capsys) -> None:
    assert main(["demo", "--quiet", "--inputs", str(tmp_path)]) == 0
    rig = tmp_path / "robot_rig.usda"
    assert main(["rig", "--quiet", str(tmp_path / "robot.glb"), str(rig)]) == 0
    capsys.readouterr()
    assert main(["check", "--strict", str(tmp_path / "walk.usda"), str(rig)]) == 0
    out = capsys.readouterr().out
    assert out.count(": 0 errors, 0 warnings") == 2


# -- the plugin ----------------------------------------------------------------------------


def plug_info() -> dict:
    text = (
        resources.files("usdrig")
        .joinpath("plugins", "usdrigValidators", "plugInfo.json")
        .read_text(encoding="utf-8")
    )
    return json.loads(text)


def test_plug_info_and_code_agree() -> None:
    (plugin,) = plug_info()["Plugins"]
    assert plugin["Type"] == "python"
    assert plugin["Name"] == checks.PLUGIN_NAME == checks.__name__  # Plug imports this module
    declared = plugin["Info"]["Validators"]
    assert set(declared) == {r.name for r in checks.RULES}
    allowed = {"doc", "keywords", "schemaTypes", "isTimeDependent"}
    for rule in checks.RULES:
        d = declared[rule.name]
        assert set(d) <= allowed, f"{rule.name}: unknown keys {set(d) - allowed}"
        assert d["doc"] == rule.description
        assert d["keywords"] == list(rule.keywords)
        assert d.get("schemaTypes", []) == list(rule.schema_types)
        assert d.get("isTimeDependent", False) == rule.time_dependent
        for t in rule.schema_types:
            assert not Usd.SchemaRegistry.GetTypeFromName(t).isUnknown, t


def test_registry_holds_every_rule_with_the_declared_metadata() -> None:
    registry = UsdValidation.ValidationRegistry()
    loaded = {v.GetMetadata().name for v in registry.GetOrLoadAllValidators()}
    for rule in checks.RULES:
        name = checks.validator_name(rule)
        assert name in loaded
        meta = registry.GetOrLoadValidatorByName(name).GetMetadata()
        assert meta.doc == rule.description
        assert list(meta.GetSchemaTypes()) == list(rule.schema_types)
        assert meta.isTimeDependent == rule.time_dependent
    ours = {n for n in loaded if n.startswith(PREFIX)}
    assert ours == {checks.validator_name(r) for r in checks.RULES}


def test_plugin_folder_ships_in_the_package() -> None:
    folder = resources.files("usdrig").joinpath("plugins", "usdrigValidators")
    assert folder.joinpath("plugInfo.json").is_file()
    assert Path(str(folder)) == checks.PLUGIN_DIR


def python(code: str, **env: str) -> dict:
    """Run *code* in a fresh interpreter; it prints one JSON object."""
    full = {k: v for k, v in os.environ.items() if k != "PXR_PLUGINPATH_NAME"}
    full.update(env)
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=full, timeout=120
    )
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_any_registry_consumer_runs_usdrig_rules_via_pxr_pluginpath() -> None:
    # No "import usdrig": the registry finds the plugin on PXR_PLUGINPATH_NAME, knows
    # the metadata before loading it, and imports usdrig.checks when asked for it.
    code = f"""
import json, sys
from pxr import Usd, UsdValidation
registry = UsdValidation.ValidationRegistry()
declared = sorted(m.name for m in registry.GetAllValidatorMetadata()
                  if m.name.startswith("{PREFIX}"))
before = "usdrig.checks" in sys.modules
validators = registry.GetOrLoadAllValidators()
stage = Usd.Stage.Open({str(FIXTURES / "skin_weights_sum.usda")!r})
found = sorted({{e.GetValidator().GetMetadata().name + "." + e.GetName()
                 for e in UsdValidation.ValidationContext(validators).Validate(stage)
                 if e.GetValidator()}})
import usdrig.checks
print(json.dumps({{"declared": declared, "imported_before": before, "found": found,
                  "registration": usdrig.checks.REGISTRATION}}))
"""
    out = python(code, PXR_PLUGINPATH_NAME=str(checks.PLUGIN_DIR))
    assert out["declared"] == sorted(checks.validator_name(r) for r in checks.RULES)
    assert out["imported_before"] is False
    assert out["found"] == [f"{PREFIX}SkinWeights.NotNormalized"]
    assert out["registration"] == "plugin"


def test_import_registers_the_plugin_without_the_environment_variable() -> None:
    code = """
import json
import usdrig.checks
from pxr import Plug
p = Plug.Registry().GetPluginWithName("usdrig.checks")
print(json.dumps({"registration": usdrig.checks.REGISTRATION, "plugin": p is not None}))
"""
    assert python(code) == {"registration": "plugin", "plugin": True}


def test_registry_created_before_import_gets_explicit_registration() -> None:
    # The registry reads plugin metadata once, when created; rules registered after
    # that go in with explicit metadata, under the same names and docs.
    code = f"""
import json
from pxr import UsdValidation
registry = UsdValidation.ValidationRegistry()
import usdrig.checks
v = registry.GetOrLoadValidatorByName("{PREFIX}SkinWeights")
print(json.dumps({{"registration": usdrig.checks.REGISTRATION, "doc": v.GetMetadata().doc,
                  "n": sum(m.name.startswith("{PREFIX}")
                           for m in registry.GetAllValidatorMetadata())}}))
"""
    out = python(code)
    assert out == {
        "registration": "explicit",
        "doc": SkinWeights.description,
        "n": len(checks.RULES),
    }


# -- --fix ---------------------------------------------------------------------------------


def test_fix_normalises_weights_into_a_new_file(tmp_path: Path) -> None:
    src = copy_fixture("skin_weights_sum", tmp_path)
    before = src.read_bytes()
    res = fix_file(src)
    assert res.output == tmp_path / "skin_weights_sum.fixed.usda" == default_output(src)
    assert [c.one_line() for c in res.changes] == [
        "fixed /Rig/Tri: normalised 1 of 1 influence groups of primvars:skel:jointWeights "
        "to sum to 1"
    ]
    assert src.read_bytes() == before
    stage = Usd.Stage.Open(str(res.output))
    assert list(
        stage.GetPrimAtPath("/Rig/Tri").GetAttribute("primvars:skel:jointWeights").Get()
    ) == [1.0]
    assert errors(validate_file(res.output)) == []
    # The input's layer in this process is untouched too.
    assert errors(validate_file(src))


def test_fix_applies_binding_api_and_authors_safe_metadata(tmp_path: Path) -> None:
    src = tmp_path / "m.usda"
    layer = Sdf.Layer.FindOrOpen(str(FIXTURES / "skin_binding_api_missing.usda"))
    text = layer.ExportToString()
    for key in ('defaultPrim = "Rig"', "metersPerUnit = 1", 'upAxis = "Y"'):
        assert key in text
        text = text.replace(key, "")
    src.write_text(text)
    res = fix_file(src, tmp_path / "out.usdc")
    lines = [c.one_line() for c in res.changes]
    assert lines[:3] == [
        "fixed /: authored upAxis = Y: USD's fallback, the axis readers already assumed; "
        "change it if the model is authored with another axis up",
        "fixed /: authored metersPerUnit = 0.01: USD's fallback (centimetres), the unit readers "
        "already assumed; change it if the model is in other units",
        "fixed /: authored defaultPrim = 'Rig', the only root prim",
    ]
    assert lines[3].startswith("fixed /Rig/Tri: applied SkelBindingAPI")
    stage = Usd.Stage.Open(str(res.output))
    assert UsdGeom.GetStageMetersPerUnit(stage) == 0.01
    assert UsdGeom.GetStageUpAxis(stage) == "Y"
    assert stage.GetDefaultPrim().GetName() == "Rig"
    assert stage.GetPrimAtPath("/Rig/Tri").HasAPI(UsdSkel.BindingAPI)
    assert usdrig_rules(validate_file(res.output)) == set()


def test_fix_authors_time_codes_from_the_samples(tmp_path: Path) -> None:
    res = fix_file(copy_fixture("stage_time_codes_missing", tmp_path))
    stage = Usd.Stage.Open(str(res.output))
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 1.0)
    assert stage.GetRootLayer().HasTimeCodesPerSecond()
    assert stage.GetTimeCodesPerSecond() == 24.0
    assert res.n_fixed == 3
    assert usdrig_rules(validate_file(res.output)) == set()


def test_fix_leaves_what_is_not_safe_and_says_so(tmp_path: Path) -> None:
    src = copy_fixture("skin_weights_negative", tmp_path)
    stage = Usd.Stage.Open(str(src))
    w = stage.GetPrimAtPath("/Rig/Tri").GetAttribute("primvars:skel:jointWeights")
    w.Set(Vt.FloatArray([2.0, -0.5]))  # negative, and sums to 1.5
    stage.GetRootLayer().Save()
    res = fix_file(src)
    assert [(c.fixed, c.message) for c in res.changes] == [
        (
            False,
            "1 of 1 influence groups sum to 0 or hold negative or non-finite weights: "
            "not normalised (no safe repair)",
        )
    ]
    assert usdrig_rules(validate_file(res.output)) == {"SkinWeights"}


def test_fix_in_place_rewrites_the_input_only_when_asked(tmp_path: Path) -> None:
    src = copy_fixture("skin_weights_sum", tmp_path)
    res = fix_file(src, in_place=True)
    assert res.output == src
    assert not default_output(src).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["skin_weights_sum.usda"]  # no temp
    assert errors(validate_file(src)) == []
    mtime = src.stat().st_mtime_ns
    again = fix_file(src, in_place=True)
    assert again.changes == () and not again.written
    assert src.stat().st_mtime_ns == mtime


def test_fix_refuses_to_overwrite_the_input_without_in_place(tmp_path: Path) -> None:
    src = copy_fixture("skin_weights_sum", tmp_path)
    with pytest.raises(OutputError, match="the output is an input file.*use --in-place"):
        fix_file(src, src)


def test_fix_refuses_usdz(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match="cannot rewrite a .usdz package"):
        fix_file(tmp_path / "model.usdz")


def test_fix_keeps_relative_references_working_from_another_folder(tmp_path: Path) -> None:
    (tmp_path / "in").mkdir()
    (tmp_path / "out").mkdir()
    (tmp_path / "in" / "part.usda").write_text(
        '#usda 1.0\n(\n    defaultPrim = "Part"\n)\ndef Xform "Part"\n{\n}\n'
    )
    src = tmp_path / "in" / "model.usda"
    src.write_text(
        '#usda 1.0\n(\n    defaultPrim = "Model"\n)\n'
        'def Xform "Model" (\n    references = @./part.usda@\n)\n{\n}\n'
    )
    res = fix_file(src, tmp_path / "out" / "model.usda")
    stage = Usd.Stage.Open(str(res.output))
    deps = stage.GetRootLayer().GetCompositionAssetDependencies()
    assert deps == ["../in/part.usda"]
    assert stage.GetPrimAtPath("/Model").GetPrimStack()[-1].layer.identifier.endswith("part.usda")
    assert "@./part.usda@" in src.read_text()


def test_fix_keeps_a_text_usd_file_text(tmp_path: Path) -> None:
    src = tmp_path / "m.usd"
    src.write_text((FIXTURES / "skin_weights_sum.usda").read_text())
    fix_file(src, in_place=True)
    assert src.read_text().startswith("#usda 1.0")


# -- the command line ----------------------------------------------------------------------


def test_cli_prints_one_line_per_finding_and_exits_1_on_error(capsys) -> None:
    path = FIXTURES / "skin_joint_index_range.usda"
    assert main(["check", str(path)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines == [
        f"{path}: ERROR {PREFIX}SkinJointIndices.IndexOutOfRange /Rig/Tri: 1 of 1 "
        "primvars:skel:jointIndices are outside 0..0 (first: element 0 = 1); indices address "
        "the 1 joint of </Rig/Skel>",
        f"{path}: 1 error, 0 warnings",
    ]


def test_cli_warnings_fail_only_with_strict(capsys) -> None:
    path = str(FIXTURES / "skelroot_unbound_mesh.usda")
    assert main(["check", path]) == 0
    assert main(["check", "--strict", path]) == 1
    assert "WARNING" in capsys.readouterr().out


def test_cli_json_one_object_per_run(capsys) -> None:
    good, bad = FIXTURES / "good.usda", FIXTURES / "skin_weights_sum.usda"
    assert main(["check", "--json", str(good), str(bad)]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["exit_code"] == 1 and doc["strict"] is False
    assert doc["counts"] == {"error": 1, "warning": 0, "info": 0}
    g, b = doc["files"]
    assert (g["file"], g["findings"], g["counts"]["error"]) == (str(good), [], 0)
    (f,) = b["findings"]
    assert set(f) == {"severity", "rule", "path", "message"}
    assert (f["severity"], f["rule"], f["path"]) == (
        "error",
        f"{PREFIX}SkinWeights.NotNormalized",
        "/Rig/Tri",
    )


def test_cli_unreadable_input_is_one_line_exit_2(tmp_path: Path, capsys) -> None:
    broken = tmp_path / "broken.usda"
    broken.write_text('#usda 1.0\ndef Xform "A"\n{\n    float x =\n}\n')
    assert main(["check", str(broken), str(FIXTURES / "good.usda")]) == 2
    captured = capsys.readouterr()
    (err,) = captured.err.splitlines()
    assert err.startswith(f"usdrig: error: {broken}: line 4, column 5: USD cannot parse it:")
    assert f"{FIXTURES / 'good.usda'}: 0 errors, 0 warnings" in captured.out
    assert main(["check", str(tmp_path / "nope.usda")]) == 2
    assert "nope.usda: file not found" in capsys.readouterr().err


def test_validate_file_raises_usd_input_error_for_garbage(tmp_path: Path) -> None:
    bad = tmp_path / "x.usdc"
    bad.write_bytes(b"\x00garbage" * 10)
    with pytest.raises(UsdInputError, match="USD cannot open the file: .*bootstrap"):
        validate_file(bad)


def test_cli_fix_says_what_changed_and_rechecks(tmp_path: Path, capsys) -> None:
    src = copy_fixture("skin_weights_sum", tmp_path)
    before = src.read_bytes()
    out = tmp_path / "repaired.usdc"
    assert main(["check", "--fix", "-o", str(out), str(src)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines == [
        f"{src}: fixed /Rig/Tri: normalised 1 of 1 influence groups of "
        "primvars:skel:jointWeights to sum to 1",
        f"{src}: wrote {out} (1 change); checking it",
        f"{out}: 0 errors, 0 warnings",
    ]
    assert src.read_bytes() == before
    assert Sdf.Layer.FindOrOpen(str(out)).GetFileFormat().formatId == "usdc"


def test_cli_fix_exit_code_comes_from_the_recheck(tmp_path: Path, capsys) -> None:
    src = copy_fixture("skin_joint_index_range", tmp_path)
    assert main(["check", "--fix", str(src)]) == 1
    out = capsys.readouterr().out
    assert f"{tmp_path / 'skin_joint_index_range.fixed.usda'}: ERROR " in out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--in-place"], "--in-place and -o/--output only go with --fix"),
        (["--fix", "-o", "x.usda", "{f}"], "-o/--output takes one STAGE"),
    ],
)
def test_cli_fix_option_errors(args: list[str], message: str, capsys) -> None:
    f = str(FIXTURES / "good.usda")
    assert main(["check", *[a.format(f=f) for a in args], f]) == 2
    assert message in capsys.readouterr().err


def test_cli_help_has_examples(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["check", "--help"])
    out = capsys.readouterr().out
    assert "--fix" in out and "usdrig check model.usda --fix --in-place" in out


def test_finding_sort_and_counts_are_stable() -> None:
    a = Finding("/b", "r", "error", "m")
    b = Finding("/a", "r", "warning", "m")
    assert sorted([a, b]) == [b, a]
    assert counts([a, b, a]) == {"error": 2, "warning": 1, "info": 0}


def test_check_file_without_fix_has_no_fix_result() -> None:
    res = check_file(FIXTURES / "good.usda")
    assert res.fix is None and res.findings == () and not res.failed(strict=True)


@pytest.mark.parametrize(
    ("attr", "value", "time"),
    [
        ("points", "[(0, 0, 0), (1, 0, inf), (0, 1, 0)]", None),
        ("normals", "[(0, 0, nan), (0, 0, 1), (0, 0, 1)]", None),
        ("extent", "[(0, 0, 0), (1, -inf, 0)]", None),
        ("xformOp:translate", "(nan, 0, 0)", None),
        ("xformOp:transform", "( (1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, nan, 0, 1) )", None),
        ("xformOp:orient", "(1, 0, nan, 0)", None),
        (
            "primvars:skel:geomBindTransform",
            "( (nan, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1) )",
            None,
        ),
        ("points", "[(0, 0, 0), (1, nan, 0), (0, 1, 0)]", 3.0),
    ],
)
def test_non_finite_geometry_is_an_error(attr: str, value: str, time: float | None) -> None:
    """A NaN or an infinity in any geometric attribute, at the default time or a sample."""
    types = {
        "points": "point3f[]",
        "normals": "normal3f[]",
        "extent": "float3[]",
        "xformOp:translate": "double3",
        "xformOp:transform": "matrix4d",
        "xformOp:orient": "quatf",
        "primvars:skel:geomBindTransform": "matrix4d",
    }
    order = f'uniform token[] xformOpOrder = ["{attr}"]' if attr.startswith("xformOp") else ""
    good = "[(0, 0, 0), (1, 0, 0), (0, 1, 0)]"
    if time is None:
        authored = f"{types[attr]} {attr} = {value}"
        if attr != "points":
            authored += f"\n        point3f[] points = {good}"
        meta = ""
    else:
        authored = f"{types[attr]} {attr}.timeSamples = {{ 1: {good}, {time:g}: {value} }}"
        meta = "startTimeCode = 1\n    endTimeCode = 3\n    timeCodesPerSecond = 24\n"
    text = (
        '#usda 1.0\n(\n    defaultPrim = "M"\n    metersPerUnit = 1\n    upAxis = "Y"\n'
        f"    {meta})\n"
        f'def Mesh "M"\n{{\n        int[] faceVertexCounts = [3]\n'
        f"        int[] faceVertexIndices = [0, 1, 2]\n        {authored}\n        {order}\n}}\n"
    )
    layer = Sdf.Layer.CreateAnonymous(".usda")
    assert layer.ImportFromString(text), text
    stage = Usd.Stage.Open(layer)
    issues = [i for i in checks.check_stage(stage) if i.name == "NonFinite"]
    assert len(issues) == 1, issues
    (issue,) = issues
    assert issue.path == "/M" and issue.severity == "error"
    assert issue.message.startswith(f"{attr} holds NaN or infinite values at 1 time(s)")
    assert ("the default time" if time is None else f"time {time:g}") in issue.message
    # ... and through the registry, as 'usdrig check' runs it.
    rules = {f.rule for f in validate_stage(stage) if f.severity == "error"}
    assert f"{PREFIX}GeomFiniteValues.NonFinite" in rules
