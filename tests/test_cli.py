"""The command line: help, exit codes, one-line errors, no partial outputs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from conftest import run_usdrig
from usdrig.cli import main

run = run_usdrig


@pytest.mark.parametrize("cmd", [[], ["inspect"], ["motion"], ["demo"]])
def test_help_everywhere_with_examples(cmd: list[str], capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main([*cmd, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "usage: usdrig" in out
    assert "example" in out


def test_console_script_entry_point_resolves() -> None:
    from importlib.metadata import entry_points

    (ep,) = [e for e in entry_points(group="console_scripts") if e.name == "usdrig"]
    assert ep.load() is main


def test_version(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.startswith("usdrig ")


@pytest.mark.parametrize(
    ("args", "pattern"),
    [
        (["inspect", "{d}/nope.glb"], "nope.glb: file not found; check the path"),
        (["inspect", "{d}/model.obj"], "unknown model file extension '.obj'"),
        (["motion", "{d}/nope.bvh", "{d}/out.usda"], "nope.bvh: file not found"),
        (["motion", "{d}/clip.txt", "{d}/out.usda"], "unknown motion file extension '.txt'"),
    ],
)
def test_bad_input_is_one_line_exit_2(tmp_path: Path, args, pattern, capsys) -> None:
    (tmp_path / "model.obj").write_text("v 0 0 0\n")
    (tmp_path / "clip.txt").write_text("HIERARCHY\n")
    code = main([a.format(d=tmp_path) for a in args])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith("usdrig: error: ")
    assert pattern in err
    assert "Traceback" not in err
    assert not (tmp_path / "out.usda").exists()


def test_main_form_needs_three_arguments(capsys) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["in.glb", "walk.bvh"])
    err = capsys.readouterr().err
    assert exit_.value.code == 2
    assert "usage: usdrig IN MOTION OUT" in err and "required: OUT" in err


def test_motion_command_writes_stage_and_reports(tmp_path: Path) -> None:
    from conftest import TWO_JOINTS

    bvh = tmp_path / "walk.bvh"
    bvh.write_text(TWO_JOINTS)
    before = bvh.read_bytes()
    res = run("motion", str(bvh), str(tmp_path / "walk.usda"), "--meters-per-unit", "1")
    assert res.returncode == 0, res.stderr
    assert "2 joints, 3 frames at 25 fps" in res.stderr
    assert (tmp_path / "walk.usda").read_text().startswith("#usda 1.0")
    assert bvh.read_bytes() == before  # inputs are never modified
    quiet = run("motion", str(bvh), str(tmp_path / "q.usda"), "--quiet")
    assert quiet.returncode == 0 and quiet.stderr == ""


def test_bvh_syntax_error_via_cli(tmp_path: Path) -> None:
    bvh = tmp_path / "broken.bvh"
    bvh.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 zero\n}\n")
    res = run("motion", str(bvh), str(tmp_path / "out.usda"))
    assert res.returncode == 2
    assert "broken.bvh: line 4" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out.usda").exists()


def test_inspect_json_on_demo_robot(tmp_path: Path) -> None:
    from usdrig.demo import write_demo_inputs

    robot, _ = write_demo_inputs(tmp_path)
    res = run("inspect", str(robot), "--json")
    assert res.returncode == 0, res.stderr
    rep = json.loads(res.stdout)
    for key in (
        "triangles",
        "components",
        "bbox_min",
        "bbox_max",
        "up_axis",
        "meters_per_unit",
        "warnings",
    ):
        assert key in rep
    assert rep["components"] >= 15
    assert rep["up_axis"] == "Y" and rep["meters_per_unit"] == 1.0


def test_demo_command(tmp_path: Path) -> None:
    from usdrig.checks.validate import errors, validate_file

    out = tmp_path / "demo" / "robot_walk.usda"
    res = run("demo", str(out))
    assert res.returncode == 0, res.stderr
    for name in ("robot.glb", "walk.bvh", "walk.usda", "robot_rig.usda", "robot_walk.map.json"):
        assert (tmp_path / "demo" / name).is_file()
    for name in ("walk.usda", "robot_rig.usda", "robot_walk.usda"):
        assert errors(validate_file(tmp_path / "demo" / name)) == []
    assert res.stdout.strip() == str(out)
    assert "25 components, 23 joints" in res.stderr and "60 frames at 30 fps" in res.stderr


def test_demo_command_default_folder(tmp_path: Path) -> None:
    res = run("demo", "--inputs", str(tmp_path / "d"), "--quiet")
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "d" / "robot_walk.usda").is_file()
    assert res.stderr == ""


# Bad files that are readable with a warning rather than refused.
WARNING_ONLY = {"usd_missing_reference.usda"}
BAD = sorted(
    p
    for p in (Path(__file__).parent / "fixtures" / "bad").iterdir()
    if p.suffix in (".bvh", ".gltf", ".glb", ".usda") and p.name not in WARNING_ONLY
)


def test_missing_reference_is_a_warning_in_inspect(capsys):
    bad = Path(__file__).parent / "fixtures" / "bad" / "usd_missing_reference.usda"
    assert main(["inspect", str(bad), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert any("no_such_layer.usda" in w for w in rep["warnings"])


@pytest.mark.parametrize("bad", BAD, ids=[p.name for p in BAD])
def test_every_bad_fixture_is_one_line_exit_2_and_no_output(bad: Path, tmp_path: Path, capsys):
    """Through the CLI, each tiny bad file gives one line naming it, exit 2, no output file."""
    out = tmp_path / "out.usda"
    before = bad.read_bytes()
    if bad.suffix == ".bvh":
        code = main(["motion", str(bad), str(out)])
    else:
        code = main(["inspect", str(bad)])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"usdrig: error: {bad}")
    assert "Traceback" not in err
    assert not out.exists()
    assert bad.read_bytes() == before


def test_a_negative_facing_is_a_value_not_an_option(tmp_path: Path, capsys) -> None:
    """`--facing -Z` as users type it (argparse had read -Z as an option: "expected
    one argument"), in the main job and in preview; both spellings give one stage."""
    from usdrig.cli import joined_facing
    from usdrig.demo import write_demo_inputs

    assert joined_facing(["a", "--facing", "-Z", "b"]) == ["a", "--facing=-Z", "b"]
    assert joined_facing(["--facing", "up"]) == ["--facing", "up"]  # argparse says what is wrong
    assert joined_facing(["x", "--facing"]) == ["x", "--facing"]
    robot, walk = write_demo_inputs(tmp_path)
    spaced, joined = tmp_path / "spaced.usda", tmp_path / "joined.usda"
    assert main([str(robot), str(walk), str(spaced), "--facing", "-Z", "--quiet"]) == 0
    assert main([str(robot), str(walk), str(joined), "--facing=-Z", "--quiet"]) == 0
    assert spaced.read_bytes() == joined.read_bytes()
    sheet = tmp_path / "sheet.png"
    args = ["preview", str(spaced), str(sheet), "--facing", "-Z", "--frames", "2", "--quiet"]
    assert main(args) == 0
    assert sheet.stat().st_size > 0
