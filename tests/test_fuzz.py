"""Fuzzing: mutated real files through every reader and command end in exit 0 or 2, one line.

The mutators, the worker that runs ``usdrig.cli.main`` and the checks of every
promise (exit code, one line, no traceback, no hang, no output left on
failure, input unchanged) are ``benchmarks/fuzz.py``'s, shared with the long
run. Here hypothesis draws a bounded, derandomised number of cases per reader,
so CI is deterministic and stays within about two minutes; the regression
fixtures below are the crashes the fuzzer found, each built in code.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import ROOT
from usdrig.cli import main


def _load_fuzz():
    """benchmarks/fuzz.py as a module (registered first: its dataclasses look it up)."""
    spec = importlib.util.spec_from_file_location(
        "usdrig_bench_fuzz", ROOT / "benchmarks" / "fuzz.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


fuzz = _load_fuzz()

# Cases per reader in CI: measured on a 2-core shared Linux box (Python 3.11.7),
# 2026-12-17, the whole file ran in 25 s (docs/reliability.md).
EXAMPLES = {"glb": 80, "gltf": 60, "bvh": 100, "usda": 80, "usdc": 80, "draco": 60}
TIMEOUT = 60.0  # seconds per case; a hang is a finding


@pytest.fixture(scope="module")
def worker():
    w = fuzz.Worker(TIMEOUT)
    yield w
    w.close()


@pytest.fixture(scope="module")
def companions(tmp_path_factory) -> dict[str, str]:
    return fuzz.demo_companions(tmp_path_factory.mktemp("demo"))


@pytest.fixture(scope="module")
def generated(tmp_path_factory) -> Path:
    """The seeds built in code (Draco GLBs), as the long run builds them."""
    return fuzz.write_generated_seeds(tmp_path_factory.mktemp("seeds"))


def _settings(kind: str):
    return settings(
        max_examples=EXAMPLES[kind],
        derandomize=True,  # the same cases on every run: CI is deterministic
        database=None,
        deadline=None,  # the worker enforces TIMEOUT per case
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
        print_blob=True,
    )


def _commands(kind: str) -> list[list[str]]:
    return fuzz.COMMANDS[kind] + ([fuzz.MAIN_JOB[kind]] if kind in fuzz.MAIN_JOB else [])


def _case(kind: str):
    seeds = fuzz.GENERATED.get(kind) or fuzz.SEEDS[kind]
    return st.tuples(
        st.integers(0, len(seeds) - 1),
        st.sampled_from(fuzz.mutators_for(kind)),
        st.integers(0, 2**32 - 1),
        st.sampled_from(range(len(_commands(kind)))),
    )


def _run(kind: str, case, shared_data: Path, worker, companions, generated: Path) -> None:
    seed_index, mutator, seed, c = case
    command = _commands(kind)[c]
    finding, _ = fuzz.run_case(
        worker, shared_data, kind, seed_index, mutator, seed, command, companions, generated
    )
    assert finding is None, finding.one_line()


@pytest.mark.parametrize("kind", sorted(EXAMPLES))
def test_fuzz_reader(kind: str, shared_data: Path, worker, companions, generated) -> None:
    assert sorted(EXAMPLES) == fuzz.kinds()

    @_settings(kind)
    @given(case=_case(kind))
    def run(case) -> None:
        _run(kind, case, shared_data, worker, companions, generated)

    run()


def test_the_mutators_are_deterministic_and_change_the_file(
    shared_data: Path, generated: Path
) -> None:
    for kind in fuzz.kinds():
        data = fuzz.seed_file(kind, 0, shared_data, generated)[0].read_bytes()
        changed = 0
        names = fuzz.mutators_for(kind)
        for name in names:
            a = fuzz.mutate(data, kind, name, 7)
            assert a == fuzz.mutate(data, kind, name, 7), (kind, name)
            changed += a != data
        assert changed >= len(names) - 1, kind


def test_the_generated_draco_seeds_read_and_their_mutations_are_refused(
    generated: Path, capfd
) -> None:
    """Both Draco methods are seeds; huge declared counts stop before the decoder."""
    from usdrig.io.draco import parse_header

    methods = set()
    for name, _ in fuzz.GENERATED["draco"]:
        path = generated / name
        data = path.read_bytes()
        methods.add(parse_header(data[data.find(b"DRACO") :]).method)
        assert main(["inspect", str(path)]) == 0
        capfd.readouterr()
        refused = 0
        for seed in range(40):
            bad = generated / f"bad-{name}"
            bad.write_bytes(fuzz.mutate(data, "draco", "draco_header", seed))
            code = main(["inspect", str(bad)])
            err = capfd.readouterr().err
            assert code in (0, 2) and "Traceback" not in err, err
            refused += code == 2 and len(err.strip().splitlines()) == 1
        assert refused >= 20, name
    assert methods == {"sequential", "edgebreaker"}


def test_the_checks_catch_a_broken_promise(tmp_path: Path, shared_data: Path) -> None:
    """The fuzzer's verdicts can fail: each broken promise is reported."""
    res = fuzz.Result
    inputs: dict[Path, str] = {}
    out = tmp_path / "out"
    out.mkdir()
    problem = fuzz._problem
    assert "exit 3" in problem(["inspect"], res(3, "usdrig: internal error: x", 0.1), out, inputs)
    assert "one line" in problem(["inspect"], res(2, "warn\nusdrig: error: x", 0.1), out, inputs)
    assert "hang" in problem(["inspect"], res(None, "", 60.0, "hang"), out, inputs)
    (out / "out.usda").write_text("x")
    assert "output left" in problem(["rig"], res(2, "usdrig: error: x", 0.1), out, inputs)
    src = tmp_path / "in.bvh"
    src.write_text("a")
    digest = fuzz._digest(src)
    src.write_text("b")
    (out / "out.usda").unlink()
    assert "input modified" in problem(["motion"], res(0, "", 0.1), out, {src: digest})


# -- regression fixtures: every crash the fuzzer found, built in code ---------------------


def _one_line_exit_2(argv: list[str], capfd) -> str:
    code = main(argv)
    err = capfd.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("usdrig: error: "), err
    assert "internal error" not in err and "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize("command", ["inspect", "check"])
def test_usd_error_quoting_non_utf8_bytes_is_one_line(tmp_path: Path, command: str, capfd):
    """A USD parser message quoting bytes that are not UTF-8 made Tf.ErrorException's
    str() raise UnicodeDecodeError: internal error, exit 3 (fuzz: usda and usdc flip_bits)."""
    path = tmp_path / "bad.usda"
    path.write_bytes(b'#usda 1.0\ndef Xform "R"\n{\n    \xb5\xff oops\n}\n')
    line = _one_line_exit_2([command, str(path)], capfd)
    assert "USD cannot open" in line


def test_overflowing_world_points_print_no_numpy_warning(tmp_path: Path, capfd) -> None:
    """A scale that overflows float64 printed numpy's RuntimeWarning (two extra stderr
    lines) before the one-line error (fuzz: usda replace_number)."""
    path = tmp_path / "huge.usda"
    path.write_text(
        '#usda 1.0\n(\n    defaultPrim = "M"\n    metersPerUnit = 1\n    upAxis = "Y"\n)\n'
        'def Mesh "M"\n{\n    int[] faceVertexCounts = [3]\n'
        "    int[] faceVertexIndices = [0, 1, 2]\n"
        "    point3f[] points = [(0, 0, 0), (1e38, 0, 0), (0, 1, 0)]\n"
        "    double3 xformOp:scale = (1e300, 1, 1)\n"
        '    uniform token[] xformOpOrder = ["xformOp:scale"]\n}\n'
    )
    line = _one_line_exit_2(["inspect", str(path)], capfd)
    assert "NaN or infinite in world space" in line


FOUND = [
    # (kind, mutator, seed, command): crate files whose composition fails while prims
    # are read (a material:binding that is not a relationship) raised Tf.ErrorException
    # out of the reader: internal error, exit 3.
    ("usdc", "drop_token", 2796218285, ["inspect", "{in}"]),
    # Non-UTF-8 bytes in a crate file's error message, through check and inspect.
    ("usdc", "replace_number", 2845346764, ["inspect", "{in}"]),
    ("usdc", "flip_bits", 3924095084, ["check", "{in}"]),
    ("usda", "flip_bits", 502739574, ["check", "{in}", "--fix", "-o", "{out}.usda"]),
    ("usda", "replace_number", 3020804471, ["inspect", "{in}"]),
    # Coordinates near 1e308 overflowed in the weld tolerance: numpy's RuntimeWarning
    # on stderr before the one-line error.
    ("glb", "replace_number", 3121626655, ["rig", "{in}", "{out}.usda", "--quiet"]),
]


@pytest.mark.parametrize("case", FOUND, ids=[f"{c[0]}-{c[1]}-{c[2]}" for c in FOUND])
def test_fuzz_findings_stay_fixed(case, shared_data: Path, worker, companions) -> None:
    kind, mutator, seed, command = case
    finding, res = fuzz.run_case(worker, shared_data, kind, 0, mutator, seed, command, companions)
    assert finding is None, finding.one_line()
    assert res.code in (1, 2), res.stderr


def test_a_forest_clip_whose_limbs_leave_the_mirror_plane_maps(
    tmp_path: Path, shared_data: Path, companions, capfd
) -> None:
    """A finding that now succeeds: the demo robot with a two-root clip mutated
    (repeat_token, seed 371) has a rig branch on the mirror plane that the mapping
    leaves to follow its parent; the step that keeps a dropped limb's trunk joints
    looked for its first joint off the plane (there is none) and raised IndexError:
    internal error, exit 3. Now the main job maps the clip and writes its stage."""
    data = (shared_data / "motion" / "edge" / "two_roots.bvh").read_bytes()
    clip = tmp_path / "two_roots.bvh"
    clip.write_bytes(fuzz.mutate(data, "bvh", "repeat_token", 371))
    out = tmp_path / "out.usda"
    code = main([companions["model"], str(clip), str(out), "--quiet"])
    assert code == 0, capfd.readouterr().err
    assert out.is_file()
