"""BVH -> UsdSkel (``usdrig motion``): golden values, world positions through UsdSkel, hygiene."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdSkel

from conftest import TWO_JOINTS
from usdrig.checks.validate import errors, validate_file
from usdrig.errors import OutputError
from usdrig.io.bvh import parse_bvh, read_bvh
from usdrig.usd.motion_stage import MotionOptions, motion_to_stage, write_motion
from usdrig.usd.stage import save_stage


def joint_world_positions(path: Path) -> tuple[list[str], np.ndarray]:
    """(joints, (F, J, 3)) world positions of the stage's skeleton, computed by UsdSkel."""
    stage = Usd.Stage.Open(str(path))
    cache = UsdSkel.Cache()
    skel = next(UsdSkel.Skeleton(p) for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton))
    query = cache.GetSkelQuery(skel)
    start, end = int(stage.GetStartTimeCode()), int(stage.GetEndTimeCode())
    out = []
    for t in range(start, end + 1):
        xf = UsdGeom.XformCache(t)
        mats = query.ComputeJointWorldTransforms(xf)  # time comes from the cache
        out.append([[m[3][0], m[3][1], m[3][2]] for m in mats])
    return list(query.GetJointOrder()), np.asarray(out)


def test_two_joint_clip_round_trips_through_usdskel(tmp_path: Path) -> None:
    motion = parse_bvh(TWO_JOINTS, "two.bvh")
    out = tmp_path / "two.usda"
    save_stage(motion_to_stage(motion).stage, out)
    joints, pos = joint_world_positions(out)
    assert joints == ["Hips", "Hips/Chest"]
    assert pos.shape == (3, 2, 3)
    from usdrig.motion.kinematics import world_positions

    np.testing.assert_allclose(pos, world_positions(motion), atol=1e-4)
    stage = Usd.Stage.Open(str(out))
    assert stage.GetTimeCodesPerSecond() == pytest.approx(25.0)
    assert stage.GetFramesPerSecond() == pytest.approx(25.0)
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 2.0)
    assert stage.GetDefaultPrim().IsA(UsdSkel.Root)
    assert UsdGeom.GetStageUpAxis(stage) == "Y"
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.01)
    assert errors(validate_file(out)) == []


def test_units_and_up_axis_conversion(tmp_path: Path) -> None:
    motion = parse_bvh(TWO_JOINTS, "two.bvh")
    out = tmp_path / "z.usda"
    opts = MotionOptions(up_axis="Z", meters_per_unit=1.0)
    save_stage(motion_to_stage(motion, opts).stage, out)
    _, pos = joint_world_positions(out)
    from usdrig.motion.kinematics import world_positions

    y_up_cm = world_positions(motion)
    # Y-up to Z-up: (x, y, z) -> (x, -z, y); centimetres to metres.
    expect = np.stack([y_up_cm[..., 0], -y_up_cm[..., 2], y_up_cm[..., 1]], axis=-1) * 0.01
    np.testing.assert_allclose(pos, expect, atol=1e-6)
    stage = Usd.Stage.Open(str(out))
    assert UsdGeom.GetStageUpAxis(stage) == "Z"
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert errors(validate_file(out)) == []


def test_z_up_clip_to_y_up_stage(tmp_path: Path) -> None:
    motion = parse_bvh(TWO_JOINTS, "two.bvh")
    out = tmp_path / "y.usda"
    save_stage(motion_to_stage(motion, MotionOptions(motion_up_axis="Z", up_axis="Y")).stage, out)
    _, pos = joint_world_positions(out)
    from usdrig.motion.kinematics import world_positions

    z_up = world_positions(motion)
    expect = np.stack([z_up[..., 0], z_up[..., 2], -z_up[..., 1]], axis=-1)
    np.testing.assert_allclose(pos, expect, atol=1e-4)


@pytest.mark.parametrize("ext", [".usda", ".usdc", ".usd"])
def test_output_is_byte_identical_across_runs(tmp_path: Path, ext: str) -> None:
    motion = parse_bvh(TWO_JOINTS, "two.bvh")
    a, b = tmp_path / f"a{ext}", tmp_path / f"b{ext}"
    save_stage(motion_to_stage(motion).stage, a)
    save_stage(motion_to_stage(motion).stage, b)
    assert a.read_bytes() == b.read_bytes()
    head = a.read_bytes()[:8]
    assert head.startswith(b"#usda") == (ext == ".usda")


def test_failed_write_leaves_existing_output_untouched(tmp_path: Path, monkeypatch) -> None:
    from pxr import Sdf

    out = tmp_path / "out.usda"
    out.write_text("previous content")
    motion = parse_bvh(TWO_JOINTS, "two.bvh")
    stage = motion_to_stage(motion).stage

    def broken_export(self, *args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(Sdf.Layer, "Export", broken_export)
    with pytest.raises(OutputError, match="disk full"):
        save_stage(stage, out)
    assert out.read_text() == "previous content"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.usda"]


def test_bad_output_path_is_refused_before_reading(tmp_path: Path) -> None:
    bvh = tmp_path / "two.bvh"
    bvh.write_text(TWO_JOINTS)
    with pytest.raises(OutputError, match="unknown output extension '.txt'"):
        write_motion(bvh, tmp_path / "out.txt")
    with pytest.raises(OutputError, match="output folder does not exist"):
        write_motion(bvh, tmp_path / "missing" / "out.usda")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["two.bvh"]


def test_zero_frame_clip_writes_a_posed_skeleton(tmp_path: Path) -> None:
    text = TWO_JOINTS.split("MOTION")[0] + "MOTION\nFrames: 0\nFrame Time: 0.04\n"
    out = tmp_path / "rest.usda"
    save_stage(motion_to_stage(parse_bvh(text, "rest.bvh")).stage, out)
    stage = Usd.Stage.Open(str(out))
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/rest/Skeleton/Animation"))
    assert anim.GetTranslationsAttr().GetNumTimeSamples() == 0
    assert len(anim.GetTranslationsAttr().Get()) == 2
    assert errors(validate_file(out)) == []


# --- the real files -------------------------------------------------------------------


def _expected(shared_data: Path) -> dict:
    return json.loads((shared_data / "motion" / "expected.json").read_text())["files"]


def test_golden_usdbvhanim_frame_19(shared_data: Path, tmp_path: Path) -> None:
    """The usdBVHAnim plugin's own test clip: values at the last frame are exact."""
    out = tmp_path / "golden.usda"
    write_motion(shared_data / "motion" / "edge" / "usdbvhanim_test_bvh.bvh", out)
    stage = Usd.Stage.Open(str(out))
    anim = next(UsdSkel.Animation(p) for p in stage.Traverse() if p.IsA(UsdSkel.Animation))
    assert list(anim.GetJointsAttr().Get()) == ["Root", "Root/Foo"]
    t = anim.GetTranslationsAttr().Get(19)
    r = anim.GetRotationsAttr().Get(19)
    s45 = np.sin(np.pi / 4)
    np.testing.assert_allclose(t[0], (0, 1, 0), atol=1e-6)
    np.testing.assert_allclose(t[1], (0, 0, 1), atol=1e-6)

    def close(q: Gf.Quatf, xyzw: tuple[float, float, float, float]) -> float:
        a = np.array([*q.GetImaginary(), q.GetReal()])
        return abs(float(np.dot(a, xyzw)))

    assert close(r[0], (s45, 0, 0, s45)) == pytest.approx(1.0, abs=1e-6)
    assert close(r[1], (0, s45, 0, s45)) == pytest.approx(1.0, abs=1e-6)


def _clips_with_positions(shared_data_dir: Path) -> list[str]:
    path = shared_data_dir / "motion" / "expected.json"
    if not path.is_file():
        return []
    files = json.loads(path.read_text())["files"]
    return sorted(k for k, v in files.items() if v.get("world_positions"))


def _param_clips() -> list[str]:
    from conftest import shared_data_dir

    return _clips_with_positions(shared_data_dir()) or ["(no shared data)"]


@pytest.mark.parametrize("rel", _param_clips())
def test_usdskel_world_positions_match_expected(shared_data: Path, tmp_path: Path, rel: str):
    exp = _expected(shared_data)[rel]
    out = tmp_path / "clip.usdc"
    res = write_motion(shared_data / "motion" / rel, out)
    assert res.frames == exp["frames"]
    stage = Usd.Stage.Open(str(out))
    # The rate's frame time rounds to the file's Frame Time text (30 for "0.0333333").
    text = exp["frame_time_text"].strip()
    decimals = len(text.split(".", 1)[1]) if "." in text else 0
    rate = stage.GetTimeCodesPerSecond()
    assert abs(1.0 / rate - float(text)) <= 0.5 * 10.0**-decimals + 1e-15
    assert stage.GetEndTimeCode() == exp["frames"] - 1
    joints, pos = joint_world_positions(out)
    motion = read_bvh(shared_data / "motion" / rel)
    index = {name: i for i, name in enumerate(motion.skeleton.names)}
    all_pos = np.array([p for fr in exp["world_positions"].values() for p in fr.values()])
    height = float(np.ptp(all_pos[:, 1])) or float(np.ptp(all_pos, axis=0).max())
    checked = 0
    for frame, by_joint in exp["world_positions"].items():
        for name, xyz in by_joint.items():
            if name not in index:  # end sites are not Skeleton joints
                continue
            got = pos[int(frame), index[name]]
            assert np.abs(got - xyz).max() <= 1e-4 * height, (rel, frame, name, got, xyz)
            checked += 1
    assert checked >= len(exp["world_positions"]) * len(exp["joints"])
    assert errors(validate_file(out)) == []


def test_motion_up_axis_auto_detects_a_z_up_clip(shared_data: Path, tmp_path: Path) -> None:
    """`auto` on the Z-up zombie writes what `--motion-up-axis Z` writes."""
    clip = shared_data / "motion" / "clips" / "zombie_zup.bvh"
    auto, given = tmp_path / "auto.usda", tmp_path / "given.usda"
    write_motion(clip, auto, MotionOptions(motion_up_axis="auto", up_axis="Y"))
    write_motion(clip, given, MotionOptions(motion_up_axis="Z", up_axis="Y"))
    assert auto.read_bytes() == given.read_bytes()
