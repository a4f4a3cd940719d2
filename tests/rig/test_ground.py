"""The floor a model stands on (usdrig.rig.ground).

A display plate under a character is no body part: found, it is left out of
the rig and bound to a joint that holds it still, so the character's rig and
mapping are the ones it has without the plate.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdSkel

from conftest import load_benchmark, run_usdrig, skinned_world
from usdrig import api
from usdrig.demo import write_demo_inputs
from usdrig.io import load_scene
from usdrig.rig.components import split
from usdrig.rig.ground import find_ground, without

plates = load_benchmark("bench_ground")


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    folder = tmp_path_factory.mktemp("ground")
    robot, walk = write_demo_inputs(folder)
    plated = plates.with_plate(robot, folder / "plated.glb")
    return robot, walk, plated


def test_a_plate_under_the_feet_is_found_and_nothing_else(demo) -> None:
    robot, _walk, plated = demo
    model = split(load_scene(plated))
    ground = find_ground(model)
    assert ground is not None and len(ground.components) == 1
    (c,) = ground.components.tolist()
    assert "Plate" in model.component_source[c]
    rest = without(ground)
    original = split(load_scene(robot))
    assert rest.n_components == original.n_components
    assert np.array_equal(rest.scene.triangles, original.scene.triangles)
    # the robot alone stands on its feet: no floor
    assert find_ground(original) is None


def test_a_sole_or_a_block_is_no_floor(tmp_path: Path, demo) -> None:
    robot, _walk, _plated = demo
    scene = load_scene(robot)
    lo, hi = scene.bbox
    height = float(hi[1] - lo[1])
    # a plate under one foot only: it does not span the other
    small = plates.disc(np.array([hi[0] * 0.5, lo[1], 0.0]), 0.05 * height, 0.02 * height, 1)
    # a wide block as thick as it is wide: not flat
    block = plates.disc(np.array([0.0, lo[1], 0.0]), 0.6 * height, 1.2 * height, 1)
    for pts, tris in (small, block):
        out = tmp_path / "extra.glb"
        plates.with_mesh(robot, out, pts, tris)
        assert find_ground(split(load_scene(out))) is None


def test_the_character_walks_on_a_plate_that_stays_still(tmp_path: Path, demo) -> None:
    robot, walk, plated = demo
    plain = api.rig(robot, walk, output=tmp_path / "plain.usda")
    said: list[str] = []
    on = api.rig(plated, walk, output=tmp_path / "plated.usda", progress=said.append)
    assert any(m.startswith("ground: ") for m in said)
    # the character's rig and mapping are the ones it has without the plate
    names = [n for n in on.rig.joint_names if n != "ground"]
    assert names == list(plain.rig.joint_names) and "ground" in on.rig.joint_names
    assert np.allclose(on.rig.joint_positions[: len(names)], plain.rig.joint_positions)
    assert on.mapping.source.tolist() == plain.mapping.source.tolist()
    # the plate's joint hangs from the root, drives nothing, follows no clip joint
    g = on.rig.joint_names.index("ground")
    assert on.rig.joint_parents[g] == 0
    stage = Usd.Stage.Open(str(tmp_path / "plated.usda"))
    start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
    first = skinned_world(stage, Usd.TimeCode(start))
    (plate,) = [k for k in first if "Plate" in k]
    for t in np.linspace(start, end, 7).tolist():
        now = skinned_world(stage, Usd.TimeCode(t))
        # the plate lies still, to float precision of its metres-scale coordinates
        assert np.abs(now[plate] - first[plate]).max() < 1e-4
    # the robot moves as it does without the plate
    plain_stage = Usd.Stage.Open(str(tmp_path / "plain.usda"))
    last = skinned_world(stage, Usd.TimeCode(end))
    for path, pts in skinned_world(plain_stage, Usd.TimeCode(end)).items():
        name = path.rsplit("/", 1)[-1]
        (mine,) = [v for k, v in last.items() if k.rsplit("/", 1)[-1] == name]
        assert np.abs(mine - pts).max() < 1e-4
    # and without the rule the plate is one more part of the rig
    off = api.rig(plated, walk, options=api.Options(ground=False), validate=False)
    assert "ground" not in off.rig.joint_names


def test_inspect_names_the_floor(demo) -> None:
    _robot, _walk, plated = demo
    proc = run_usdrig("inspect", plated, "--json")
    assert proc.returncode == 0, proc.stderr
    rep = json.loads(proc.stdout)
    assert len(rep["ground"]) == 1 and "Plate" in rep["ground"][0]
    text = run_usdrig("inspect", plated)
    assert "ground" in text.stdout and "held still" in text.stdout


def test_the_command_line_can_rig_the_floor_as_a_part(tmp_path: Path, demo) -> None:
    _robot, _walk, plated = demo
    for flag, held in ((("--ground", "part"), False), ((), True)):
        out = tmp_path / f"rig{len(flag)}.usda"
        proc = run_usdrig("rig", plated, out, *flag)
        assert proc.returncode == 0, proc.stderr
        stage = Usd.Stage.Open(str(out))
        (skel,) = [UsdSkel.Skeleton(p) for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)]
        joints = [str(j).rsplit("/", 1)[-1] for j in skel.GetJointsAttr().Get()]
        assert ("ground" in joints) == held


def test_the_mapping_file_of_a_plated_model_reads_back(tmp_path: Path, demo) -> None:
    """The mapping file names the character's joints only (the floor's joint
    is the writer's), and passed back it gives the same mapping and stage."""
    _robot, walk, plated = demo
    first = api.rig(plated, walk, output=tmp_path / "a.usda", mapping_output=tmp_path / "map.json")
    joints = json.loads((tmp_path / "map.json").read_text())["joints"]
    assert "ground" not in joints and len(joints) == first.rig.n_joints - 1
    again = api.rig(plated, walk, output=tmp_path / "b.usda", mapping=tmp_path / "map.json")
    assert again.mapping.source.tolist() == first.mapping.source.tolist()
    a = (tmp_path / "a.usda").read_text().split("\n")
    b = (tmp_path / "b.usda").read_text().split("\n")
    # the same animation; only the provenance (the mapping file named) may differ
    assert [x for x in a if "mapping" not in x.lower()] == [
        x for x in b if "mapping" not in x.lower()
    ]
