"""Outputs never replace inputs; a bad output name, folder or disk is one line, exit 2.

Every command that writes is refused, before any work, when its output names
one of its inputs by any path: the same text, ``./``, ``dir/../``, a symlink
or a hard link. The input's bytes are checked to be unchanged. Failures to
write (a folder without write permission, a full disk) leave the previous
output intact and no temporary file behind. See docs/reliability.md.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import TWO_JOINTS
from usdrig import api
from usdrig.cli import main
from usdrig.core.paths import inside, refuse_output_over_inputs, same_file
from usdrig.errors import InputError, OutputError, OutputPathError

USDA = '#usda 1.0\n(\n    defaultPrim = "A"\n)\n\ndef Xform "A"\n{\n}\n'


def _one_line_exit_2(code: int, err: str) -> str:
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("usdrig: error: ")
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture
def files(tmp_path: Path) -> dict[str, Path]:
    model = tmp_path / "r.usda"
    model.write_text(USDA)
    clip = tmp_path / "clip.bvh"
    clip.write_text(TWO_JOINTS)
    return {"model": model, "clip": clip, "dir": tmp_path}


def _aliases(target: Path, tmp_path: Path) -> dict[str, str]:
    """Other names of *target*: relative, ./, dir/../, a symlink and a hard link."""
    sub = tmp_path / "sub"
    sub.mkdir(exist_ok=True)
    link = tmp_path / f"link{target.suffix}"
    link.symlink_to(target)
    hard = tmp_path / f"hard{target.suffix}"
    os.link(target, hard)
    return {
        "same": str(target),
        "dot": f"./{target.name}",
        "updown": str(sub / ".." / target.name),
        "symlink": str(link),
        "hardlink": str(hard),
    }


ALIASES = ["same", "dot", "updown", "symlink", "hardlink"]


def test_same_file_and_inside(tmp_path: Path) -> None:
    a = tmp_path / "a.txt"
    a.write_text("x")
    names = _aliases(a, tmp_path)
    os.chdir(tmp_path)
    for name in names.values():
        assert same_file(name, a)
    assert not same_file(tmp_path / "b.txt", a)
    assert inside(a, [tmp_path]) and inside(tmp_path, [tmp_path])
    assert not inside("/etc/hostname", [tmp_path])
    assert not inside(tmp_path / ".." / "x", [tmp_path])
    out = tmp_path / "out"
    out.symlink_to("/etc")
    assert not inside(out / "hostname", [tmp_path])


def test_refuse_output_over_inputs_names_the_input(tmp_path: Path) -> None:
    a = tmp_path / "a.usda"
    a.write_text(USDA)
    link = tmp_path / "b.usda"
    link.symlink_to(a)
    with pytest.raises(OutputPathError) as err:
        refuse_output_over_inputs(link, [None, a])
    assert err.value.exit_code == 2
    assert isinstance(err.value, OutputError) and isinstance(err.value, InputError)
    assert f"the output is an input file ({a})" in err.value.one_line()
    free = tmp_path / "c.usda"
    assert refuse_output_over_inputs(free, [a], outputs=[None]) == free
    with pytest.raises(OutputPathError, match="another output"):
        refuse_output_over_inputs(tmp_path / "c.usda", [a], outputs=[tmp_path / "c.usda"])


@pytest.mark.parametrize("alias", ALIASES)
@pytest.mark.parametrize("command", ["rig", "main", "motion", "check"])
def test_every_writing_command_refuses_an_input_as_output(
    files: dict[str, Path], alias: str, command: str, capsys, monkeypatch
) -> None:
    d = files["dir"]
    monkeypatch.chdir(d)
    target = files["clip"] if command == "motion" else files["model"]
    if command == "motion":  # the clip by another name, with a USD extension
        link = d / "clip_link.usda"
        link.symlink_to(target)
        hard = d / "clip_hard.usda"
        os.link(target, hard)
        name = {"same": link, "dot": "./clip_link.usda", "updown": "sub/../clip_hard.usda"}
        (d / "sub").mkdir()
        out = str(name.get(alias, link if alias == "symlink" else hard))
    else:
        out = _aliases(target, d)[alias]
    before = {p: p.read_bytes() for p in (files["model"], files["clip"])}
    if command == "rig":
        argv = ["rig", str(files["model"]), out]
    elif command == "main":
        argv = [str(files["model"]), str(files["clip"]), out]
    elif command == "motion":
        argv = ["motion", str(files["clip"]), out]
    else:
        argv = ["check", str(files["model"]), "--fix", "-o", out]
    code = main(argv)
    line = _one_line_exit_2(code, capsys.readouterr().err)
    assert "the output is an input file" in line
    assert {p: p.read_bytes() for p in before} == before
    assert not [p for p in d.iterdir() if p.name.startswith(".")]  # no temporary file


def test_main_job_mapping_and_preview_outputs_may_not_name_inputs(files, capsys) -> None:
    d = files["dir"]
    mapping = d / "map.json"
    mapping.write_text("{}")
    link = d / "clip.png"
    link.symlink_to(files["clip"])
    argv = [str(files["model"]), str(files["clip"]), str(d / "out.usda")]
    code = main([*argv, "--mapping", str(mapping), "--mapping-out", str(mapping)])
    assert "the output is an input file" in _one_line_exit_2(code, capsys.readouterr().err)
    code = main([*argv, "--preview", str(link)])
    assert "the output is an input file" in _one_line_exit_2(code, capsys.readouterr().err)
    assert mapping.read_text() == "{}" and files["clip"].read_text() == TWO_JOINTS
    assert not (d / "out.usda").exists()


def test_api_rig_refuses_its_model_as_output(files) -> None:
    with pytest.raises(OutputPathError, match="the output is an input file"):
        api.rig(files["model"], output=files["model"])
    assert files["model"].read_text() == USDA


def test_demo_refuses_an_output_that_is_one_of_its_files(tmp_path: Path, capsys) -> None:
    folder = tmp_path / "in"
    folder.mkdir()
    (folder / "robot.glb").write_bytes(b"glTF")
    (tmp_path / "out.usda").symlink_to(folder / "robot.glb")
    code = main(["demo", str(tmp_path / "out.usda"), "--inputs", str(folder), "--quiet"])
    assert "the output is an input file" in _one_line_exit_2(code, capsys.readouterr().err)
    assert (folder / "robot.glb").read_bytes() == b"glTF"
    code = main(["demo", str(folder / "walk.usda"), "--inputs", str(folder), "--quiet"])
    assert "another output" in _one_line_exit_2(code, capsys.readouterr().err)


@pytest.mark.parametrize(
    "argv",
    [
        ["rig", "{m}", "{d}/out.bvh"],
        ["{m}", "{c}", "{d}/out.bvh"],
        ["motion", "{c}", "{d}/out.txt"],
        ["check", "{m}", "--fix", "-o", "{d}/out.json"],
        ["rig", "{m}", "{d}/missing/out.usda"],
        ["rig", "{m}", "{d}"],
        ["preview", "{m}", "{d}/out.jpg"],
        ["demo", "{d}/out.glb", "--quiet"],
    ],
)
def test_a_wrong_output_name_is_bad_input(files, argv: list[str], capsys) -> None:
    d = files["dir"]
    code = main([a.format(m=files["model"], c=files["clip"], d=d) for a in argv])
    _one_line_exit_2(code, capsys.readouterr().err)
    assert sorted(p.name for p in d.iterdir()) == ["clip.bvh", "r.usda"]


# -- writing fails: unwritable folder, full disk, two writers at once ----------------------


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_unwritable_folder_is_one_line_exit_2_previous_output_intact(files, capsys) -> None:
    d = files["dir"]
    ro = d / "ro"
    ro.mkdir()
    (ro / "out.usda").write_text("previous")
    ro.chmod(0o555)
    try:
        code = main(["motion", str(files["clip"]), str(ro / "out.usda"), "--quiet"])
        line = _one_line_exit_2(code, capsys.readouterr().err)
        assert "cannot write in the output folder (Permission denied)" in line
        assert sorted(p.name for p in ro.iterdir()) == ["out.usda"]
        assert (ro / "out.usda").read_text() == "previous"
    finally:
        ro.chmod(0o755)


def test_unwritable_folder_mocked(files, capsys, monkeypatch) -> None:
    """The same refusal where the tests run as root (which may write anywhere)."""
    import tempfile

    def denied(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    out = files["dir"] / "out.usda"
    out.write_text("previous")
    monkeypatch.setattr(tempfile, "mkstemp", denied)
    for argv in (["motion", str(files["clip"]), str(out)], ["rig", str(files["model"]), str(out)]):
        code = main([*argv, "--quiet"])
        line = _one_line_exit_2(code, capsys.readouterr().err)
        if argv[0] == "motion":
            assert "cannot write in the output folder (Permission denied)" in line
    assert out.read_text() == "previous"


FULL_DISK = """
import resource, sys
from usdrig.cli import main
resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[1]), resource.RLIM_INFINITY))
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.parametrize("command", ["motion", "main", "check", "preview"])
def test_full_disk_is_one_line_exit_2_previous_output_intact(
    files, command: str, tmp_path: Path
) -> None:
    """A file size limit (RLIMIT_FSIZE) makes every write past 2 kB fail as a full disk does."""
    from usdrig.demo import write_demo_inputs

    robot, walk = write_demo_inputs(tmp_path / "demo")
    out = tmp_path / ("out.png" if command == "preview" else "out.usda")
    out.write_bytes(b"previous")
    stage = tmp_path / "walk.usda"
    assert main(["motion", str(walk), str(stage), "--quiet"]) == 0
    if command == "preview":  # a stage with meshes to draw
        stage = tmp_path / "rig.usda"
        assert main(["rig", str(robot), str(stage), "--quiet"]) == 0
    argv = {
        "motion": ["motion", str(walk), str(out), "--quiet"],
        "main": [str(robot), str(walk), str(out), "--quiet"],
        "check": ["check", str(stage), "--fix", "-o", str(out)],
        "preview": ["preview", str(stage), str(out), "--size", "256", "--quiet"],
    }[command]
    if command == "check":  # give --fix something to repair
        stage.write_text(stage.read_text().replace('upAxis = "Y"', ""))
    before = sorted(p.name for p in tmp_path.iterdir())
    res = subprocess.run(
        [sys.executable, "-c", FULL_DISK, "2048", *argv],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
    )
    line = _one_line_exit_2(res.returncode, res.stderr)
    assert "writing failed" in line or "could not write" in line, line
    assert out.read_bytes() == b"previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == before


CONCURRENT = """
import sys
from usdrig.usd.motion_stage import write_motion, MotionOptions
for _ in range(int(sys.argv[3])):
    write_motion(sys.argv[1], sys.argv[2], MotionOptions(meters_per_unit=float(sys.argv[4])))
"""


def test_two_writers_at_once_leave_one_complete_file(tmp_path: Path) -> None:
    from pxr import Sdf

    from usdrig.demo import walk_bvh_text

    clip = tmp_path / "walk.bvh"
    clip.write_text(walk_bvh_text(120, 30.0))
    out = tmp_path / "out.usda"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    runs = [
        subprocess.Popen(
            [sys.executable, "-c", CONCURRENT, str(clip), str(out), "15", mpu], env=env
        )
        for mpu in ("1", "2")
    ]
    assert [r.wait(timeout=300) for r in runs] == [0, 0]
    # The file is one writer's whole output: it parses and its metersPerUnit is 1 or 2.
    layer = Sdf.Layer.FindOrOpen(str(out))
    assert layer is not None
    assert layer.pseudoRoot.GetInfo("metersPerUnit") in (1.0, 2.0)
    text = out.read_text()
    assert text.count("def SkelRoot") == 1 and text.rstrip().endswith("}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.usda", "walk.bvh"]
