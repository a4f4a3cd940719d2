"""The main job, ``usdrig IN MOTION OUT``: rig, map, retarget, write."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdSkel

from conftest import run_usdrig, shared_data_dir
from usdrig import api, demo
from usdrig.checks.validate import errors, validate_file
from usdrig.errors import InputError

run = run_usdrig


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("inputs")
    robot, walk = demo.write_demo_inputs(folder)
    return Path(robot), Path(walk)


def skeleton(stage: Usd.Stage) -> UsdSkel.Skeleton:
    return next(UsdSkel.Skeleton(p) for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton))


def test_main_job_writes_an_animated_rig(inputs, tmp_path: Path) -> None:
    robot, walk = inputs
    out = tmp_path / "robot_walk.usda"
    before = (robot.read_bytes(), walk.read_bytes())
    res = run(str(robot), str(walk), str(out))
    assert res.returncode == 0, res.stderr
    assert (robot.read_bytes(), walk.read_bytes()) == before  # inputs untouched
    assert errors(validate_file(out)) == []
    # Progress on stderr, then the summary.
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith(f"usdrig: wrote {out}: 25 components, 23 joints, ")
    assert "mapped, 0 held back by joint limits, 60 frames at 30 fps, 0 warnings" in last
    stage = Usd.Stage.Open(str(out))
    assert stage.GetTimeCodesPerSecond() == pytest.approx(30.0, rel=1e-6)
    assert stage.GetFramesPerSecond() == stage.GetTimeCodesPerSecond()
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 59.0)
    skel = skeleton(stage)
    joints = list(skel.GetJointsAttr().Get())
    sources = list(skel.GetPrim().GetAttribute("usdrig:sourceJoints").Get())
    assert len(sources) == len(joints) == 23
    assert sum(bool(s) for s in sources) >= 15
    anim = UsdSkel.BindingAPI(skel.GetPrim()).GetAnimationSourceRel().GetTargets()
    assert len(anim) == 1
    query = UsdSkel.Cache().GetSkelQuery(skel)
    rest = np.array(query.ComputeJointSkelTransforms(Usd.TimeCode(0)))
    later = np.array(query.ComputeJointSkelTransforms(Usd.TimeCode(30)))
    assert np.abs(rest - later).max() > 1e-3  # the rig really moves


def test_main_job_is_byte_identical(inputs, tmp_path: Path) -> None:
    robot, walk = inputs
    a, b = tmp_path / "a.usdc", tmp_path / "b.usdc"
    assert run(str(robot), str(walk), str(a), "--quiet").returncode == 0
    assert run(str(robot), str(walk), str(b), "--quiet").returncode == 0
    assert a.read_bytes() == b.read_bytes()


def test_mapping_file_reproduces_and_overrides(inputs, tmp_path: Path) -> None:
    robot, walk = inputs
    first, again, edited = (tmp_path / n for n in ("first.usda", "again.usda", "edited.usda"))
    mapping = tmp_path / "map.json"
    res = run(str(robot), str(walk), str(first), "--mapping-out", str(mapping), "--quiet")
    assert res.returncode == 0, res.stderr
    doc = json.loads(mapping.read_text())
    assert doc["format"] == "usdrig-mapping" and len(doc["joints"]) == 23
    res = run(str(robot), str(walk), str(again), "--mapping", str(mapping), "--quiet")
    assert res.returncode == 0, res.stderr
    assert again.read_bytes() == first.read_bytes()
    # An edit: the left foot follows the right foot's clip joint, the head nothing.
    doc["joints"] = {"l_foot": "RightFoot", "head": ""}
    mapping.write_text(json.dumps(doc))
    res = run(str(robot), str(walk), str(edited), "--mapping", str(mapping))
    assert res.returncode == 0, res.stderr
    assert "lists 2 of 23 joints" in res.stderr
    stage = Usd.Stage.Open(str(edited))  # kept: a prim dies with its stage
    skel = skeleton(stage)
    got = dict(
        zip(
            skel.GetJointNamesAttr().Get(),
            skel.GetPrim().GetAttribute("usdrig:sourceJoints").Get(),
            strict=True,
        )
    )
    assert got["l_foot"] == "RightFoot" and got["head"] == "" and got["r_foot"] == "RightFoot"


def test_bad_mapping_file_is_one_line_and_no_output(inputs, tmp_path: Path) -> None:
    robot, walk = inputs
    bad = tmp_path / "map.json"
    bad.write_text('{"format": "usdrig-mapping", "version": 1, "joints": {"wing": "Hips"}}')
    out = tmp_path / "out.usda"
    res = run(str(robot), str(walk), str(out), "--mapping", str(bad))
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert lines[-1].startswith(f"usdrig: error: {bad}: ")
    assert "'wing' is not in this rig" in lines[-1]
    assert not out.exists()


@pytest.mark.parametrize("mode", ["full", "in-place", "none"])
def test_root_motion_modes_on_the_stage(inputs, tmp_path: Path, mode: str) -> None:
    robot, walk = inputs
    out = tmp_path / f"{mode}.usda"
    assert run(str(robot), str(walk), str(out), "--root-motion", mode, "--quiet").returncode == 0
    stage = Usd.Stage.Open(str(out))
    query = UsdSkel.Cache().GetSkelQuery(skeleton(stage))
    root = np.array(
        [np.array(query.ComputeJointSkelTransforms(Usd.TimeCode(f)))[0, 3, :3] for f in range(60)]
    )
    travel = np.ptp(root, axis=0)
    if mode == "none":
        assert travel.max() < 1e-6
    elif mode == "in-place":
        assert travel[0] < 1e-6 and travel[2] < 1e-6 and travel[1] > 1e-4
    else:
        assert travel[2] > 0.2  # the demo walk goes forward about a metre


def test_empty_clip_is_refused(inputs, tmp_path: Path) -> None:
    robot, _walk = inputs
    clip = tmp_path / "still.bvh"
    clip.write_text(
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xrotation Yrotation Zrotation\n"
        " End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 0\nFrame Time: 0.04\n"
    )
    out = tmp_path / "out.usda"
    with pytest.raises(InputError, match="no frames"):
        api.rig(robot, clip, output=out)
    assert not out.exists()


def test_api_returns_the_mapping(inputs, tmp_path: Path) -> None:
    robot, walk = inputs
    res = api.rig(robot, walk, mapping_output=tmp_path / "m.json")
    assert res.mapping is not None and res.mapping.n_mapped >= 15
    assert res.mapping.rig_joints == res.rig.joint_names
    assert res.mapping_output == tmp_path / "m.json" and res.mapping_output.is_file()
    assert {"read_motion", "mapping", "retarget"} <= set(res.timings)


# Morphology differences on the real files: more or fewer limbs than the clip,
# a quadruped and a bird clip on bipeds, a Z-up clip, a T-pose clip on an A-pose model.
REAL = [
    ("quaternius-tank/Tank.glb", "cmu_12_01_walk.bvh"),
    ("two-cylinder-engine/2CylinderEngine.gltf", "cmu_12_01_walk.bvh"),
    ("stained-glass-lamp/StainedGlassLamp.gltf", "bandai_kick.bvh"),
    ("antique-camera/AntiqueCamera.gltf", "cmu_12_01_walk.bvh"),
    ("quaternius-mech/George.glb", "elephant_idle1.bvh"),
    ("kenney-mini/character-male-a.glb", "chicken_walk.bvh"),
    ("quaternius-mech/Leela.glb", "zombie_zup.bvh"),
    ("robot-expressive/RobotExpressive.glb", "jesse_dance.bvh"),
]


@pytest.mark.parametrize(("model", "clip"), REAL, ids=[f"{m.split('/')[1]}-{c}" for m, c in REAL])
def test_real_models_and_clips(shared_data: Path, tmp_path: Path, model: str, clip: str) -> None:
    out = tmp_path / "out.usdc"
    res = api.rig(
        shared_data / "meshes" / model, shared_data / "motion" / "clips" / clip, output=out
    )
    assert out.is_file() and errors(validate_file(out)) == []  # api.rig refuses errors too
    an = res.animated
    assert res.mapping.n_mapped >= 2
    anim = an.retargeted.animation
    assert np.isfinite(anim.rotations).all() and np.isfinite(anim.translations).all()
    # The model moves: some joint turns by more than 5 degrees during the clip.
    w = np.abs(anim.rotations[..., 3])
    assert np.degrees(2 * np.arccos(np.clip(w.min(), 0, 1))) > 5
    if clip == "zombie_zup.bvh":
        assert an.motion_frame.up_axis == "Z"


def _all_pairs() -> list[tuple[str, str]]:
    data = shared_data_dir()
    manifest = data / "meshes" / "manifest.json"
    if not manifest.is_file():
        return [("(no shared data)", "")]
    models = [e["file"] for e in json.loads(manifest.read_text())["models"] if e["parts"] > 1]
    clips = sorted(p.name for p in (data / "motion" / "clips").glob("*.bvh"))
    return [(m, c) for m in models for c in clips]


@pytest.mark.parametrize(("model", "clip"), _all_pairs())
def test_every_model_with_every_clip(shared_data: Path, model: str, clip: str) -> None:
    """Every multi-part shared model with every shared clip: a valid animated stage, no crash."""
    res = api.rig(shared_data / model, shared_data / "motion" / "clips" / clip)
    assert res.mapping.n_mapped >= 1
    anim = res.animated.retargeted.animation
    assert anim.n_frames > 0 and np.isfinite(anim.rotations).all()
    assert np.isfinite(anim.translations).all()


def test_bad_clip_fails_before_the_model_is_read(tmp_path: Path) -> None:
    """A missing clip is reported even when the model is missing too: it is read first."""
    with pytest.raises(InputError, match="walk.bvh: file not found"):
        api.rig(tmp_path / "missing.glb", tmp_path / "walk.bvh", output=tmp_path / "o.usda")
    assert not (tmp_path / "o.usda").exists()


def _edge_clips() -> list[str]:
    folder = shared_data_dir() / "motion" / "edge"
    return sorted(p.name for p in folder.glob("*.bvh")) or ["(no shared data)"]


@pytest.mark.parametrize("clip", _edge_clips())
def test_parser_edge_clips_drive_a_model(shared_data: Path, clip: str) -> None:
    """The BVH parsers' edge cases (odd layouts, one frame, two roots) in the main job."""
    model = shared_data / "meshes" / "kenney-mini" / "character-male-a.glb"
    path = shared_data / "motion" / "edge" / clip
    if clip == "zero_frames.bvh":
        with pytest.raises(InputError, match="no frames"):
            api.rig(model, path)
        return
    res = api.rig(model, path)
    assert res.mapping.n_mapped >= 1
    assert np.isfinite(res.animated.retargeted.animation.rotations).all()


def test_result_and_stage_share_the_driven_rig(inputs) -> None:
    """The rig re-rooted for the clip is the one in Result.rig, Result.details and the stage."""
    robot, walk = inputs
    res = api.rig(robot, walk)
    assert res.details.rig is res.rig is res.animated.rig
    skel = skeleton(res.stage)
    assert list(skel.GetJointNamesAttr().Get()) == list(res.rig.joint_names)
