"""Canonical frame of a clip (usdrig.motion.frame): up, facing, reference pose, size.

Synthetic clips are built in code as BVH text; the real clips of
``../shared/data/motion/clips`` are checked through the ``shared_data`` fixture
(skipped visibly without the data, a failure when CI=true).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import in_ci
from usdrig.io.bvh import parse_bvh, read_bvh
from usdrig.io.clip import Motion
from usdrig.motion.frame import MotionFrame, joint_side, motion_frame, reference_positions
from usdrig.motion.kinematics import rest_world_positions, world_positions

# ----------------------------------------------------------------------------- helpers

ROT = ("Zrotation", "Xrotation", "Yrotation")
ROOT_CH = ("Xposition", "Yposition", "Zposition", *ROT)


def _bvh(joints: list[tuple], frames: list[list[float]]) -> Motion:
    """Build a clip from (name, parent, offset, end_site_offset or None) rows.

    The rows must be in file (depth-first) order. The first is the root (6
    channels, ``Xposition Yposition Zposition Zrotation Xrotation
    Yrotation``), every other joint has the 3 rotations. ``frames`` hold the
    channel values in row order.
    """
    children: dict[str | None, list[tuple]] = {}
    for row in joints:
        children.setdefault(row[1], []).append(row)
    lines = ["HIERARCHY"]

    def emit(row: tuple, depth: int) -> None:
        name, parent, offset, end = row
        pad = "  " * depth
        kind = "ROOT" if parent is None else "JOINT"
        chans = ROOT_CH if parent is None else ROT
        lines.append(f"{pad}{kind} {name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {offset[0]} {offset[1]} {offset[2]}")
        lines.append(f"{pad}  CHANNELS {len(chans)} {' '.join(chans)}")
        for child in children.get(name, []):
            emit(child, depth + 1)
        if end is not None:
            lines.append(f"{pad}  End Site")
            lines.append(f"{pad}  {{")
            lines.append(f"{pad}    OFFSET {end[0]} {end[1]} {end[2]}")
            lines.append(f"{pad}  }}")
        lines.append(f"{pad}}}")

    emit(joints[0], 0)
    m_names = [ln.split()[1] for ln in lines if ln.strip().startswith(("ROOT", "JOINT"))]
    assert m_names == [r[0] for r in joints], "rows must be in depth-first order"
    lines += ["MOTION", f"Frames: {len(frames)}", "Frame Time: 0.0333333"]
    lines += [" ".join(f"{v:g}" for v in f) for f in frames]
    return parse_bvh("\n".join(lines) + "\n")


def _biped(up: np.ndarray, left: np.ndarray, names: bool = True, feet_names: bool = True):
    """Joint rows (file order) of an 80-unit biped with the given up and left directions.

    Forward is left x up; the toes point forward. Hips 40 above the soles,
    the head's end site 80.
    """
    up, left = np.asarray(up, float), np.asarray(left, float)
    fwd = np.cross(left, up)

    def o(v):
        return tuple(np.round(v, 6))

    side = {"L": "Left", "R": "Right"} if names else {"L": "a", "R": "b"}
    foot = "Foot" if feet_names else "Lower"
    rows = [("Hips", None, o(40 * up), None)]
    rows.append(("Spine", "Hips", o(10 * up), None))
    rows.append(("Chest", "Spine", o(10 * up), None))
    rows.append(("Head", "Chest", o(10 * up), o(10 * up)))
    for s, sign in (("L", 1), ("R", -1)):
        n = side[s]
        rows.append((f"{n}Arm", "Chest", o(sign * 8 * left), None))
        rows.append((f"{n}Hand", f"{n}Arm", o(sign * 20 * left), o(sign * 5 * left)))
    for s, sign in (("L", 1), ("R", -1)):
        n = side[s]
        rows.append((f"{n}UpLeg", "Hips", o(sign * 5 * left), None))
        rows.append((f"{n}Knee", f"{n}UpLeg", o(-20 * up), None))
        rows.append((f"{n}{foot}", f"{n}Knee", o(-18 * up), o(-2 * up + 6 * fwd)))
    if not names:
        rows = [
            (r[0].replace("Hips", "j0"), r[1] and r[1].replace("Hips", "j0"), *r[2:]) for r in rows
        ]
    return rows, fwd


def _still_frames(rows: list[tuple], n: int, travel=(0.0, 0.0, 0.0)) -> list[list[float]]:
    """Frames at the rest pose, the root moving linearly by ``travel`` overall."""
    root = np.asarray(rows[0][2], float)
    out = []
    for k in range(n):
        t = root + np.asarray(travel) * (k / max(n - 1, 1))
        out.append([*t, 0.0, 0.0, 0.0] + [0.0] * (3 * (len(rows) - 1)))
    return out


def _check_proper(frame: MotionFrame) -> None:
    r = frame.rotation
    assert r.shape == (3, 3)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    np.testing.assert_allclose(r @ frame.up, [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(r @ frame.forward, [0, 0, 1], atol=1e-12)


def _left_right_x(motion: Motion, frame: MotionFrame) -> tuple[float, float, float]:
    """Mean canonical x of left- and right-named joints, and the share of pairs in order.

    Pairs are found by swapping Left/Right and _L/_R in the names; pairs whose
    joints coincide (zero offsets, CMU's LeftShoulder) are not counted.
    """
    ref = reference_positions(motion, frame)
    names = motion.skeleton.names
    sides = np.array([joint_side(n) or "" for n in names])
    lx, rx = ref[sides == "L", 0].mean(), ref[sides == "R", 0].mean()
    index = {n: j for j, n in enumerate(names)}
    pairs = []
    for j, n in enumerate(names):
        mirror = n.replace("Left", "Right").replace("_L", "_R")
        if sides[j] == "L" and mirror != n and mirror in index:
            k = index[mirror]
            if np.linalg.norm(ref[j] - ref[k]) > 0.01 * frame.height:
                pairs.append((j, k))
    ok = np.mean([ref[a, 0] > ref[b, 0] for a, b in pairs]) if pairs else 1.0
    return float(lx), float(rx), float(ok)


# ----------------------------------------------------------------------------- joint names


@pytest.mark.parametrize(
    ("name", "side"),
    [
        ("LeftArm", "L"),
        ("RightUpLeg", "R"),
        ("leftarm", "L"),
        ("RIGHT_HAND", "R"),
        ("mixamorig:LeftArm", "L"),
        ("mixamorig:RightHandIndex1", "R"),
        ("Hand_L", "L"),
        ("UpperLeg_R", "R"),
        ("hand.L", "L"),
        ("Thigh.R", "R"),
        ("Bip01 L Thigh", "L"),
        ("Bip01_R_Thigh", "R"),
        ("Bip01_L_Toe0Nub", "L"),
        ("BN_Ear_L_01", "L"),
        ("BN_Finger_R_02", "R"),
        ("lhipjoint", "L"),
        ("rfemur", "R"),
        ("ltibia", "L"),
        ("rhumerus", "R"),
        ("LHipJoint", "L"),
        ("RThumb", "R"),
        ("LFingers", "L"),
        ("l_hip", "L"),
        ("r_shoulder", "R"),
        ("HandL", "L"),
        ("Lf_Arm", "L"),
        ("Rt_Leg", "R"),
        ("Hips", None),
        ("Spine1", None),
        ("LowerBack", None),
        ("Root", None),
        ("joint_Root", None),
        ("Bip01_Pelvis", None),
        ("RingFinger", None),
        ("Rear_Leg", None),
        ("Head", None),
        ("Left_R", None),  # says both: no side
        ("", None),
    ],
)
def test_joint_side(name: str, side: str | None) -> None:
    assert joint_side(name) == side


# ----------------------------------------------------------------------------- synthetic


def test_y_up_biped_facing_z() -> None:
    rows, fwd = _biped([0, 1, 0], [1, 0, 0])
    m = _bvh(rows, _still_frames(rows, 5))
    f = motion_frame(m)
    assert f.up_axis == "Y" and f.up_source.startswith("detected:")
    assert f.reference_frame == -1
    np.testing.assert_allclose(f.forward, [0, 0, 1], atol=1e-9)
    np.testing.assert_allclose(f.rotation, np.eye(3), atol=1e-9)
    assert f.facing_source.startswith("names:")
    assert f.height == pytest.approx(80.0)  # soles at 0 (toe end sites), head end at 80
    assert f.hip_height == pytest.approx(40.0)
    assert f.ground == pytest.approx(0.0)
    _check_proper(f)


def test_z_up_biped() -> None:
    rows, fwd = _biped([0, 0, 1], [1, 0, 0])  # Blender-style: faces -Y
    np.testing.assert_allclose(fwd, [0, -1, 0])
    m = _bvh(rows, _still_frames(rows, 4, travel=(0, -100, 0)))
    f = motion_frame(m)
    assert f.up_axis == "Z" and f.up_source.startswith("detected:")
    np.testing.assert_allclose(f.forward, [0, -1, 0], atol=1e-9)
    _check_proper(f)
    assert f.height == pytest.approx(80.0)
    lx, rx, ok = _left_right_x(m, f)
    assert lx > rx and ok == 1.0
    hips = world_positions(m)[:, f.hips] @ f.rotation.T
    assert (hips[-1] - hips[0])[2] == pytest.approx(100.0)  # walks toward canonical +Z
    # Given as Z (any case, optional sign) it is used as is and agrees.
    for given in ("Z", "z", "+Z", " +z "):
        g = motion_frame(m, up_axis=given)
        assert g.up_axis == "Z" and g.up_source == "given"
        np.testing.assert_allclose(g.rotation, f.rotation)


def test_biped_facing_minus_x() -> None:
    rows, fwd = _biped([0, 1, 0], [0, 0, 1])  # left on +Z: faces -X
    np.testing.assert_allclose(fwd, [-1, 0, 0])
    m = _bvh(rows, _still_frames(rows, 4))
    f = motion_frame(m)
    assert f.up_axis == "Y"
    np.testing.assert_allclose(f.forward, [-1, 0, 0], atol=1e-9)
    _check_proper(f)
    np.testing.assert_allclose(f.rotation @ [-1, 0, 0], [0, 0, 1], atol=1e-9)
    np.testing.assert_allclose(f.rotation @ [0, 0, 1], [1, 0, 0], atol=1e-9)  # its left -> +X
    lx, rx, ok = _left_right_x(m, f)
    assert lx > rx and ok == 1.0


def test_negative_up_axis() -> None:
    rows, _ = _biped([0, -1, 0], [1, 0, 0])  # upside down: up is -Y
    f = motion_frame(_bvh(rows, _still_frames(rows, 3)))
    assert f.up_axis == "-Y"
    _check_proper(f)
    assert f.height == pytest.approx(80.0)
    assert f.ground == pytest.approx(0.0)  # min(-y) over the body


def test_no_side_names_facing_from_travel() -> None:
    rows, _ = _biped([0, 1, 0], [1, 0, 0], names=False, feet_names=False)
    assert all(joint_side(r[0]) is None for r in rows)
    m = _bvh(rows, _still_frames(rows, 10, travel=(80, 0, 0)))
    f = motion_frame(m)
    # Up from the leg branches (no foot names), facing from the root travel.
    assert f.up_axis == "Y" and "leg leaf ends" in f.up_source
    assert f.facing_source.startswith("root travel:")
    np.testing.assert_allclose(f.forward, [1, 0, 0], atol=1e-9)
    _check_proper(f)


def test_no_side_names_no_travel_defaults_to_z() -> None:
    rows, _ = _biped([0, 1, 0], [1, 0, 0], names=False, feet_names=False)
    f = motion_frame(_bvh(rows, _still_frames(rows, 10, travel=(5, 0, 0))))
    assert f.facing_source.startswith("default: clip +Z")
    np.testing.assert_allclose(f.forward, [0, 0, 1])
    _check_proper(f)


def test_default_forward_for_z_up_is_minus_y() -> None:
    rows, _ = _biped([0, 0, 1], [1, 0, 0], names=False, feet_names=False)
    f = motion_frame(_bvh(rows, _still_frames(rows, 3)))
    assert f.up_axis == "Z"
    np.testing.assert_allclose(f.forward, [0, -1, 0])
    _check_proper(f)


def test_single_joint_clip_defaults() -> None:
    text = (
        "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 " + " ".join(ROOT_CH) + "\n}\n"
        "MOTION\nFrames: 3\nFrame Time: 0.04\n0 0 0 0 0 0\n0.1 0 0 0 0 0\n0.2 0 0 0 0 0\n"
    )
    m = parse_bvh(text)
    f = motion_frame(m)
    assert f.up_axis == "Y" and f.up_source.startswith("default:")
    assert f.facing_source.startswith("default:")
    assert f.reference_frame == -1
    assert f.height == 0.0 and f.hip_height == 0.0
    _check_proper(f)
    assert reference_positions(m, f).shape == (1, 3)


def test_zero_frames_uses_rest() -> None:
    rows, _ = _biped([0, 1, 0], [1, 0, 0])
    m = _bvh(rows, [])
    assert m.n_frames == 0
    f = motion_frame(m)
    assert f.up_axis == "Y" and f.reference_frame == -1
    assert f.height == pytest.approx(80.0)
    np.testing.assert_allclose(f.forward, [0, 0, 1], atol=1e-9)


def test_lying_rest_pose_picks_first_standing_frame() -> None:
    # Rest pose lying along +X (like Rokoko's); a 90 deg Z rotation of the hips
    # stands it up. Frames 0 and 1 sit (thighs bent 80 deg), frames 2.. stand.
    rows, _ = _biped([1, 0, 0], [0, 0, 1])  # up +X, left +Z in the rest pose
    rows[0] = ("Hips", None, (0.0, 40.0, 0.0), None)
    n_rot = 3 * (len(rows) - 1)
    # The Zrotation column (first of Z X Y) of each thigh.
    thighs = [6 + 3 * (k - 1) for k, r in enumerate(rows) if r[0].endswith("UpLeg")]
    frames = []
    for k in range(6):
        f = [0.0, 40.0 if k >= 2 else 20.0, 0.0, 90.0, 0.0, 0.0] + [0.0] * n_rot
        if k < 2:
            for c in thighs:
                f[c] = 80.0
        frames.append(f)
    m = _bvh(rows, frames)
    rest = rest_world_positions(m.skeleton, end_sites=True)
    assert np.ptp(rest[:, 1]) < 15  # the rest pose is flat in Y
    f = motion_frame(m)
    assert f.up_axis == "Y"
    assert f.reference_frame == 2
    assert f.height == pytest.approx(80.0)
    assert f.hip_height == pytest.approx(40.0)
    _check_proper(f)
    # Rotated into canonical, the reference pose stands: hips above the feet.
    ref = reference_positions(m, f)
    names = m.skeleton.names
    assert (
        ref[names.index("Head"), 1] > ref[names.index("Hips"), 1] > ref[names.index("LeftFoot"), 1]
    )


def test_upright_rest_pose_is_the_reference() -> None:
    rows, _ = _biped([0, 1, 0], [1, 0, 0])
    frames = _still_frames(rows, 4)
    for fr in frames:
        fr[4] = 20.0  # the root leans 20 deg about X in every frame
    m = _bvh(rows, frames)
    f = motion_frame(m)
    assert f.reference_frame == -1
    ref = reference_positions(m, f)
    np.testing.assert_allclose(ref, rest_world_positions(m.skeleton) @ f.rotation.T)


@pytest.mark.parametrize("bad", ["W", "YZ", "", "up", "--Y", "x2", 1])
def test_invalid_up_axis(bad) -> None:
    rows, _ = _biped([0, 1, 0], [1, 0, 0])
    m = _bvh(rows, _still_frames(rows, 2))
    with pytest.raises(ValueError, match="up_axis"):
        motion_frame(m, up_axis=bad)


def test_given_up_axis_overrides_detection() -> None:
    rows, _ = _biped([0, 1, 0], [1, 0, 0])
    m = _bvh(rows, _still_frames(rows, 2))
    f = motion_frame(m, up_axis="AUTO")
    assert f.up_axis == "Y" and f.up_source.startswith("detected:")
    g = motion_frame(m, up_axis="-X")
    assert g.up_axis == "-X" and g.up_source == "given"
    _check_proper(g)


def test_motion_frame_is_read_only() -> None:
    rows, _ = _biped([0, 1, 0], [1, 0, 0])
    f = motion_frame(_bvh(rows, _still_frames(rows, 2)))
    with pytest.raises(ValueError):
        f.rotation[0, 0] = 2.0
    with pytest.raises(AttributeError):
        f.height = 1.0  # type: ignore[misc]


# ----------------------------------------------------------------------------- real clips

# clip: (up axis, reference is the rest pose?, height range in clip units)
CLIPS = {
    "cmu_12_01_walk": ("Y", True, (22, 28)),  # CMU: ~26 units
    "cmu_01_03_climb": ("Y", True, (22, 28)),
    # Bandai: the rest pose lies along X; joint to joint the body measures ~130
    # (the Head joint sits at the skull base with a zero end site, the toe joints
    # 4-5 cm above the floor), for a performer of ~160 cm.
    "bandai_kick": ("Y", False, (120, 170)),
    "bandai_walk_active": ("Y", False, (120, 170)),
    "jesse_dance": ("Y", False, (140, 185)),  # rest pose along local X
    "elephant_idle1": ("Y", True, (1.8, 2.3)),  # quadruped: its up extent, ~2 m
    "chicken_walk": ("Y", False, (20, 35)),  # rest pose flat, 1.75 tall
    "zombie_zup": ("Z", True, (40, 50)),
    "walk01": ("Y", True, (170, 200)),
}
WALKS = ("cmu_12_01_walk", "bandai_walk_active", "walk01")


def _clips_dir(shared_data: Path) -> Path:
    d = shared_data / "motion" / "clips"
    if not d.is_dir():
        msg = f"{d} not found (set USDRIG_TEST_DATA)"
        if in_ci():
            pytest.fail(msg + "; CI=true requires it")
        pytest.skip(msg)
    return d


@pytest.fixture(scope="module")
def clips(shared_data: Path) -> dict[str, Motion]:
    d = _clips_dir(shared_data)
    return {name: read_bvh(d / f"{name}.bvh") for name in CLIPS}


@pytest.mark.parametrize("name", sorted(CLIPS))
def test_real_clip(name: str, clips: dict[str, Motion]) -> None:
    m = clips[name]
    up, rest_ref, (h_lo, h_hi) = CLIPS[name]
    f = motion_frame(m)
    assert f.up_axis == up, f.up_source
    assert f.up_source.startswith("detected:")
    assert (f.reference_frame == -1) == rest_ref
    assert 0 <= f.reference_frame < m.n_frames or f.reference_frame == -1
    assert h_lo < f.height < h_hi
    assert 0.45 * f.height < f.hip_height < 0.8 * f.height
    _check_proper(f)
    assert f.facing_source.startswith("names:")
    lx, rx, ok = _left_right_x(m, f)
    assert lx > rx
    assert ok >= 0.9  # all pairs on the shared clips; a dance frame may cross hands


@pytest.mark.parametrize("name", WALKS)
def test_walks_travel_forward(name: str, clips: dict[str, Motion]) -> None:
    m = clips[name]
    f = motion_frame(m)
    hips = world_positions(m)[:, f.hips] @ f.rotation.T
    travel = hips[-1] - hips[0]
    travel[1] = 0.0
    assert travel[2] > f.height  # walks toward canonical +Z, more than a body length
    assert travel[2] / np.linalg.norm(travel) > 0.9  # within 25 deg of +Z


@pytest.mark.parametrize("name", ["elephant_idle1", "chicken_walk"])
def test_animals_head_ahead(name: str, clips: dict[str, Motion]) -> None:
    m = clips[name]
    f = motion_frame(m)
    ref = reference_positions(m, f)
    names = m.skeleton.names
    head, pelvis = ref[names.index("Bip01_Head")], ref[names.index("Bip01_Pelvis")]
    d = head - pelvis
    assert d[2] > 0.9 * np.hypot(d[0], d[2])  # the head is in front of the hips


def test_bandai_hips_below_ground_root(clips: dict[str, Motion]) -> None:
    # Bandai's joint_Root stays at the origin: the hips joint is its child.
    m = clips["bandai_walk_active"]
    f = motion_frame(m)
    assert m.skeleton.names[f.hips] == "Hips"
    assert f.ground > 0  # toes, not the root on the floor


def test_zombie_given_up_agrees(clips: dict[str, Motion]) -> None:
    m = clips["zombie_zup"]
    np.testing.assert_allclose(motion_frame(m, "Z").rotation, motion_frame(m).rotation)


def _tilted_biped_clip(names: bool) -> Motion:
    """The biped leaning: its chest turned 25 degrees about the forward axis in every
    frame, so that its head ends well left of its hips, and its right arm raised."""
    up, left = np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])
    rows, _fwd = _biped(up, left, names=names)
    frames = _still_frames(rows, 4)
    for f in frames:
        chest = [r[0] for r in rows].index("Chest")
        f[3 + 3 * chest] = 25.0  # Zrotation, the first rotation channel
    return _bvh(rows, frames)


def test_clip_tree_sides_come_from_names_and_origin_from_the_hips() -> None:
    """Which side a clip joint is on is structure: a skeleton that names its sides
    names every joint on a side, so its unnamed joints (spine, head) are on the
    mirror plane however the pose leans; the tree is placed with its hips at the
    horizontal origin (the middle of a leaning pose is not the mirror plane)."""
    from usdrig.motion.trees import motion_map_tree, motion_subtree

    clip = _tilted_biped_clip(names=True)
    frame = motion_frame(clip)
    frame = MotionFrame(**{**frame.__dict__, "reference_frame": 0})
    tree = motion_map_tree(clip, frame, motion_subtree(clip, frame.hips))
    side = dict(zip(tree.names, tree.sides.tolist(), strict=True))
    head = tree.names.index("Head")
    assert abs(tree.tips[head, 0]) > 0.05  # the pose leans: the head is far off the plane
    assert side["Head"] == side["Chest"] == side["Spine"] == side["Hips"] == 0.0
    assert side["LeftHand"] == 1.0 and side["RightFoot"] == -1.0
    np.testing.assert_allclose(tree.positions[0, [0, 2]], 0.0, atol=1e-12)


def test_clip_tree_without_side_names_takes_sides_from_the_pose() -> None:
    from usdrig.motion.trees import motion_map_tree, motion_subtree

    clip = _tilted_biped_clip(names=False)
    frame = motion_frame(clip)
    frame = MotionFrame(**{**frame.__dict__, "reference_frame": 0})
    tree = motion_map_tree(clip, frame, motion_subtree(clip, frame.hips))
    side = dict(zip(tree.names, tree.sides.tolist(), strict=True))
    assert side["j0"] == 0.0
    assert side["Head"] != 0.0  # nothing says otherwise: the leaning head is off the plane
