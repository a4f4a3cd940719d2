"""Joint limits from geometry (usdrig.rig.attachment) and their use in retargeting."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import rigeval
from usdrig import tolerances
from usdrig.api import Options, rig
from usdrig.rig.attachment import (
    MeetingPairs,
    held_at_its_end,
    limit_rotations,
    meeting_pairs,
    opening,
)

TOL = 0.01


def pairs_of(child: np.ndarray, parent: np.ndarray) -> MeetingPairs:
    return MeetingPairs(child, parent, np.linalg.norm(child - parent, axis=1))


def ring(radius: float = 0.1, n: int = 24) -> MeetingPairs:
    """A cuff around a leg: meeting points on a circle in the XZ plane, centre at the origin."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    pts = np.c_[radius * np.cos(t), np.zeros(n), radius * np.sin(t)]
    return pairs_of(pts, pts * 1.001)


def swings(axis, degrees) -> np.ndarray:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return Rotation.from_rotvec(np.radians(np.atleast_1d(degrees))[:, None] * axis).as_matrix()


def limit(turns: np.ndarray, pivot, pairs: MeetingPairs, stride: int = 1):
    """limit_rotations with a parent at rest: the world rotations are the turns."""
    parent = np.broadcast_to(np.eye(3), turns.shape).copy()
    return limit_rotations(parent, turns, np.asarray(pivot, float), pairs, TOL, stride=stride)


def test_a_hinge_on_the_contact_is_free() -> None:
    # Parts meeting along a line through the pivot (a hinge's edge): turning
    # about that line keeps every pair closed, however far it turns.
    x = np.linspace(-0.1, 0.1, 24)
    edge = np.c_[x, np.zeros(24), np.zeros(24)]
    pairs = pairs_of(edge, edge + [0.0, 0.0001, 0.0])
    turns = swings([1.0, 0.0, 0.0], np.linspace(0.0, 170.0, 35))
    out, kept = limit(turns, [0.0, 0.0, 0.0], pairs)
    assert (kept == 1.0).all() and np.array_equal(out, turns)
    # Swinging the same edge about a crossing axis opens all but the pairs near
    # the pivot: held back, to within the tolerance.
    out, kept = limit(swings([0.0, 1.0, 0.0], np.linspace(0.0, 90.0, 31)), [0.0, 0.0, 0.0], pairs)
    assert kept[0] == 1.0 and kept[-1] < 0.5
    assert (opening(out, np.zeros(3), pairs) <= TOL + 1e-6).all()


def test_a_cuff_swinging_off_its_leg_is_held_back_exactly() -> None:
    pairs = ring(radius=0.1)
    turns = swings([1.0, 0.0, 1.0], np.linspace(0.0, 80.0, 41))
    out, kept = limit(turns, [0.0, 0.0, 0.0], pairs)
    held = opening(out, np.zeros(3), pairs)
    assert (held <= TOL + 1e-6).all()
    assert kept[-1] < 0.5  # 80 degrees would open a 0.1 cuff by far more than 0.01
    # The limit is tight: the allowed angle, not less. Limited turns take
    # _MARGIN (98 %) of it, so a turn 3 % larger opens.
    limited = kept < 1.0
    wider = Rotation.from_matrix(turns[limited]).as_rotvec() * (kept[limited] * 1.03)[:, None]
    assert (opening(Rotation.from_rotvec(wider).as_matrix(), np.zeros(3), pairs) > TOL).all()
    # The turn keeps its axis.
    axes = Rotation.from_matrix(out[1:]).as_rotvec()
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    np.testing.assert_allclose(axes, np.tile([2**-0.5, 0.0, 2**-0.5], (40, 1)), atol=1e-6)


def test_every_fourth_frame_interpolated_stays_close() -> None:
    pairs = ring(radius=0.1)
    t = np.linspace(0.0, 4.0, 481)[:, None]
    vec = np.c_[np.sin(t), 0.3 * np.cos(1.7 * t), 0.8 * np.sin(2.3 * t)]
    turns = Rotation.from_rotvec(vec).as_matrix()
    exact, k1 = limit(turns, [0.0, 0.0, 0.0], pairs, stride=1)
    fast, k4 = limit(turns, [0.0, 0.0, 0.0], pairs, stride=4)
    assert (k1 < 1.0).sum() > 100
    # Measured: the fractions kept differ by 9e-5 (median), 0.07 at worst, where
    # the axis sweeps fast; 3 % of the frames open by up to 10 % more than the
    # tolerance.
    assert np.median(np.abs(k4 - k1)) < 1e-3
    held = opening(fast, np.zeros(3), pairs)
    assert (held <= TOL).mean() > 0.95 and held.max() <= TOL * 1.15


def test_nothing_to_limit() -> None:
    pairs = ring()
    out, kept = limit(np.zeros((0, 3, 3)), [0.0, 0.0, 0.0], pairs)
    assert out.shape == (0, 3, 3) and kept.shape == (0,)
    rest = np.tile(np.eye(3), (5, 1, 1))
    out, kept = limit(rest, [0.0, 0.0, 0.0], pairs)
    assert (kept == 1.0).all() and np.array_equal(out, rest)
    # The parent's own turn does not count: only the turn relative to it.
    parent = swings([0.0, 1.0, 0.0], [0.0, 40.0, 170.0])
    out, kept = limit_rotations(parent, parent.copy(), np.zeros(3), pairs, TOL)
    assert (kept == 1.0).all()


def box(lo, hi, n: int = 6) -> np.ndarray:
    """Samples on the surface of an axis-aligned box."""
    g = np.linspace(0.0, 1.0, n)
    u, v = np.meshgrid(g, g)
    u, v = u.ravel(), v.ravel()
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    faces = []
    for ax in range(3):
        a, b = [i for i in range(3) if i != ax]
        for side in (lo[ax], hi[ax]):
            f = np.empty((u.size, 3))
            f[:, ax] = side
            f[:, a] = lo[a] + u * (hi[a] - lo[a])
            f[:, b] = lo[b] + v * (hi[b] - lo[b])
            faces.append(f)
    return np.concatenate(faces)


def test_meeting_pairs_are_where_parts_touch() -> None:
    body = box([-1.0, 0.0, -1.0], [1.0, 2.0, 1.0])
    arm = box([1.0, 1.0, -0.2], [3.0, 1.4, 0.2])  # touches the body's +X face
    far = box([10.0, 0.0, 0.0], [11.0, 1.0, 1.0])  # beyond reach
    pts = np.concatenate([body, arm, far])
    joint = np.repeat([0, 1, 2], [body.shape[0], arm.shape[0], far.shape[0]])
    got = meeting_pairs(pts, joint, np.array([-1, 0, 0]), contact=0.05, reach=1.0, max_pairs=24)
    assert got[0] is None and got[2] is None
    arm_pairs = got[1]
    assert arm_pairs is not None and 1 <= arm_pairs.child.shape[0] <= 24
    np.testing.assert_allclose(arm_pairs.child[:, 0], 1.0)  # the arm's face on the body
    assert (arm_pairs.rest <= arm_pairs.rest.min() + 0.05 + 1e-12).all()


def test_options_reject_unknown_joint_limits() -> None:
    with pytest.raises(ValueError, match="joint_limits"):
        Options(joint_limits="soft")


# -- the shared toys, measured with rigeval ------------------------------------------------


def dislocation(shared_data: Path, out: Path) -> dict:
    return rigeval(shared_data, out)["animation"]


def test_meeting_point_limits_keep_a_toy_together(shared_data: Path, tmp_path: Path) -> None:
    """Kenney mini with the CMU walk: its T-pose arms, cuffs and shoes tore open
    (p95 dislocation 9.6 % of its height) when every joint turned as the clip
    said; with the meeting-point limits it meets rigeval's dislocation targets."""
    model = shared_data / "meshes" / "kenney-mini" / "character-male-a.glb"
    walk = shared_data / "motion" / "clips" / "cmu_12_01_walk.bvh"
    free = rig(model, walk, output=tmp_path / "free.usdc", options=Options(joint_limits="none"))
    held = rig(
        model,
        walk,
        output=tmp_path / "held.usdc",
        options=Options(joint_limits="meeting-points"),
    )
    assert free.animated.retargeted.limited_joints == 0
    assert held.animated.retargeted.limited_joints > 0
    a_free = dislocation(shared_data, tmp_path / "free.usdc")
    a_held = dislocation(shared_data, tmp_path / "held.usdc")
    assert a_free["dislocation_p95_pct"] > 3.0
    assert a_held["dislocation_median_pct"] <= 1.0
    assert a_held["dislocation_p95_pct"] <= 3.0
    assert a_held["mean_vertex_motion_pct"] > 0.5
    # Every turn holds the meeting pairs within the tolerance, give or take the
    # interpolation (the walk is at 120 fps: limits solved every 4th frame,
    # interpolated between; measured: 1.2 times the tolerance at worst with the
    # position-led mapping, 1.27 with the structural one, whose limbs swing more).
    an = held.animated
    rf = an.rig_frame
    w = np.moveaxis(an.retargeted.world_rotations, 0, 1)  # (K, F, 3, 3)
    worst = 0.0
    for t in range(1, an.rig.n_joints):
        pairs = rf.meeting[t]
        if pairs is None:
            continue
        p = int(an.rig.joint_parents[t])
        turn = np.swapaxes(w[p], -1, -2) @ w[t]
        worst = max(worst, float(opening(turn, rf.pivots[t], pairs).max()))
    assert worst <= 1.3 * tolerances.ATTACHMENT_TOLERANCE * rf.height


def test_surface_limits_let_a_sunk_arm_swing(shared_data: Path, tmp_path: Path) -> None:
    """The Quaternius platformer character with the CMU walk: its one-part
    T-posed arms are sunk into its body. The meeting-point limits held them out
    (fidelity angle 37.7 degrees, no chunk within 30); the default limits let
    them hang and swing (measured 2.5 degrees, every chunk within 30), while no
    part lifts off its parent by more than the tolerance (and the interpolation)
    and rigeval's dislocation stays within its targets (measured p95 1.03 %)."""
    model = shared_data / "meshes" / "quaternius-platformer" / "Character.glb"
    gt = shared_data / "gt" / "quaternius-platformer__Character.gt.json"
    walk = shared_data / "motion" / "clips" / "cmu_12_01_walk.bvh"
    out = tmp_path / "walk.usdc"
    res = rig(model, walk, output=out)
    rep = rigeval(shared_data, out, gt, walk)
    assert rep["fidelity"]["angle_median_deg"] <= 10.0
    assert rep["fidelity"]["chunks_within_30deg"] >= 0.9
    assert rep["animation"]["dislocation_median_pct"] <= 1.0
    assert rep["animation"]["dislocation_p95_pct"] <= 3.0
    an = res.animated
    rf = an.rig_frame
    w = np.moveaxis(an.retargeted.world_rotations, 0, 1)
    worst = 0.0
    for t in range(1, an.rig.n_joints):
        pairs = rf.meeting[t]
        if pairs is None:
            continue
        assert pairs.normal is not None
        p = int(an.rig.joint_parents[t])
        turn = np.swapaxes(w[p], -1, -2) @ w[t]
        worst = max(worst, float(opening(turn, rf.pivots[t], pairs).max()))
    assert worst <= 1.3 * tolerances.ATTACHMENT_TOLERANCE * rf.height


def test_command_line_switches_the_limits_off(shared_data: Path, tmp_path: Path) -> None:
    model = shared_data / "meshes" / "kenney-mini" / "character-male-a.glb"
    walk = shared_data / "motion" / "clips" / "cmu_12_01_walk.bvh"
    lines = {}
    for mode in ("geometry", "meeting-points", "none"):
        out = tmp_path / f"{mode}.usda"
        run = subprocess.run(
            [
                sys.executable,
                "-m",
                "usdrig",
                str(model),
                str(walk),
                str(out),
                "--joint-limits",
                mode,
            ],
            capture_output=True,
            text=True,
            timeout=600,
            check=False,
        )
        assert run.returncode == 0, run.stderr[-2000:]
        lines[mode] = run.stderr.strip().splitlines()[-1]
    assert " 0 held back by joint limits" in lines["none"]

    def held(mode: str) -> int:
        return int(lines[mode].split(" held back by joint limits")[0].rsplit(" ", 1)[-1])

    # The mini's arms sink into its body as they hang: only the meeting points hold them.
    assert held("meeting-points") > held("geometry") >= 0
    bad = subprocess.run(
        [
            sys.executable,
            "-m",
            "usdrig",
            str(model),
            str(walk),
            str(tmp_path / "x.usda"),
            "--joint-limits",
            "soft",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert bad.returncode == 2 and not (tmp_path / "x.usda").exists()


def test_mapping_file_sets_limits_per_joint(shared_data: Path, tmp_path: Path) -> None:
    """--mapping-out lists the joints the limits held back; setting one to "none"
    frees that joint alone, and "meeting-points" limits a joint under --joint-limits none."""
    model = shared_data / "meshes" / "kenney-mini" / "character-male-a.glb"
    walk = shared_data / "motion" / "clips" / "cmu_12_01_walk.bvh"
    points = Options(joint_limits="meeting-points")
    first = rig(model, walk, mapping_output=tmp_path / "map.json", options=points)
    names = first.animated.rig.joint_names
    held = [names[j] for j in first.animated.retargeted.held_back.tolist()]
    doc = json.loads((tmp_path / "map.json").read_text())
    assert doc["joint_limits"] == {n: "meeting-points" for n in held} and len(held) > 1
    # Passed back unchanged: the same animation.
    same = rig(model, walk, mapping=tmp_path / "map.json", options=points)
    np.testing.assert_array_equal(
        same.animated.retargeted.animation.rotations, first.animated.retargeted.animation.rotations
    )
    freed = held[0]
    doc["joint_limits"][freed] = "none"
    (tmp_path / "edited.json").write_text(json.dumps(doc))
    edited = rig(model, walk, mapping=tmp_path / "edited.json", options=points)
    now = [names[j] for j in edited.animated.retargeted.held_back.tolist()]
    assert freed not in now and set(now) <= set(held) and len(now) >= len(held) - 1
    one_limit = {**doc, "joint_limits": {held[-1]: "meeting-points"}}
    (tmp_path / "one.json").write_text(json.dumps(one_limit))
    one = rig(model, walk, mapping=tmp_path / "one.json", options=Options(joint_limits="none"))
    assert [names[j] for j in one.animated.retargeted.held_back.tolist()] == [held[-1]]


def test_mapping_file_says_how_far_the_limits_held_each_joint_back(
    shared_data: Path, tmp_path: Path
) -> None:
    """Every joint the limits held back is listed with the most degrees cut and how often."""
    import json

    model = shared_data / "meshes" / "kenney-mini" / "character-male-a.glb"
    walk = shared_data / "motion" / "clips" / "cmu_12_01_walk.bvh"
    out = tmp_path / "map.json"
    res = rig(model, walk, mapping_output=out, options=Options(joint_limits="meeting-points"))
    doc = json.loads(out.read_text())
    assert set(doc["held_back"]) == set(doc["joint_limits"]) and doc["held_back"]
    rt = res.animated.retargeted
    names = res.animated.rig.joint_names
    for name, held in doc["held_back"].items():
        j = names.index(name)
        assert 0.0 < held["frames"] <= 1.0
        assert held["max_degrees"] == round(float(rt.held_degrees[j]), 2) > 0.0
    # Joints not held back were cut by less than a degree's worth of rounding.
    free = [j for j in range(len(names)) if names[j] not in doc["held_back"]]
    assert all(rt.held_degrees[j] < 2.0 for j in free)


def test_a_part_may_sink_or_slide_but_not_lift_off() -> None:
    """A block arm flush against a body's +X face, its pivot on the face's top
    edge: with the body's normals, hanging the arm down (its inner face sinks
    into the body) and swinging it forward (the face slides down the body's
    side) are free; lifting it up and away is held back to within the
    tolerance. The same pairs without normals hold every one of the three."""
    n = 7
    g = np.linspace(-0.1, 0.1, n)
    y, z = np.meshgrid(g + 0.1, g)
    face = np.c_[np.zeros(n * n), y.ravel(), z.ravel()]  # the arm's inner face, x = 0
    body = face - [0.0005, 0.0, 0.0]  # the body's face just inside
    normal = np.tile([1.0, 0.0, 0.0], (n * n, 1))
    surface = MeetingPairs(face, body, np.linalg.norm(face - body, axis=1), normal)
    points = MeetingPairs(face, body, np.linalg.norm(face - body, axis=1))
    pivot = [0.0, 0.2, 0.0]
    down = swings([0.0, 0.0, 1.0], np.linspace(0.0, -80.0, 17))  # tip (+X) down, face into -X
    forward = swings([1.0, 0.0, 0.0], np.linspace(0.0, 40.0, 9))  # about the face's normal
    up = swings([0.0, 0.0, 1.0], np.linspace(0.0, 60.0, 13))  # the face's lower part lifts off
    for turns in (down, forward):
        out, kept = limit(turns, pivot, surface)
        assert (kept == 1.0).all()
        assert (opening(turns, np.asarray(pivot), surface) <= TOL + 1e-9).all()
        _, kept = limit(turns, pivot, points)
        assert kept[-1] < 0.5
    out, kept = limit(up, pivot, surface)
    assert kept[-1] < 0.5
    assert (opening(out, np.asarray(pivot), surface) <= TOL + 1e-6).all()


def test_normals_wound_inwards_are_turned_outwards() -> None:
    body = box([-1.0, 0.0, -1.0], [1.0, 2.0, 1.0])
    arm = box([1.0, 1.0, -0.2], [3.0, 1.4, 0.2])
    pts = np.concatenate([body, arm])
    joint = np.repeat([0, 1], [body.shape[0], arm.shape[0]])
    outward = np.zeros_like(pts)
    centre = np.where(joint[:, None] == 0, [0.0, 1.0, 0.0], [2.0, 1.2, 0.0])
    rel = (pts - centre) / np.where(joint[:, None] == 0, [1.0, 1.0, 1.0], [1.0, 0.2, 0.2])
    ax = np.abs(rel).argmax(axis=1)
    outward[np.arange(pts.shape[0]), ax] = np.sign(rel[np.arange(pts.shape[0]), ax])
    parents = np.array([-1, 0])
    right = meeting_pairs(pts, joint, parents, 0.05, 1.0, normals=outward)[1]
    wrong = meeting_pairs(pts, joint, parents, 0.05, 1.0, normals=-outward)[1]
    assert right is not None and wrong is not None
    np.testing.assert_array_equal(right.normal, wrong.normal)
    np.testing.assert_allclose(right.normal, np.tile([1.0, 0.0, 0.0], (right.normal.shape[0], 1)))


def _hanging_arm() -> tuple[np.ndarray, MeetingPairs]:
    """A box arm 0.5 thick hanging from y = 4.4 down to y = 2.2 against a torso's
    side at x = 1: its surface samples, and meeting pairs down its inner face."""
    rng = np.random.default_rng(3)
    arm = rng.uniform([1.0, 2.2, -0.25], [1.5, 4.4, 0.25], (400, 3))
    y = np.linspace(2.2, 4.4, 23)
    inner = np.c_[np.full(23, 1.0), y, np.zeros(23)]
    torso = inner - [0.001, 0.0, 0.0]
    normal = np.tile([1.0, 0.0, 0.0], (23, 1))
    return arm, MeetingPairs(inner, torso, np.full(23, 0.001), normal)


def test_an_arm_hanging_along_the_torso_is_held_where_it_pivots() -> None:
    arm, pairs = _hanging_arm()
    top = held_at_its_end(pairs, np.array([1.0, 4.4, 0.0]), arm, contact=0.05)
    assert top.child[:, 1].tolist() == [4.4]  # the pairs level with the pivot
    assert top.normal is not None and top.normal.shape == (1, 3)
    # it swings out from the torso 60 degrees, about its top: nothing holds it back
    out = Rotation.from_rotvec([0.0, 0.0, np.radians(60.0)]).as_matrix()[None]
    pivot = np.array([1.0, 4.4, 0.0])
    _r, kept = limit_rotations(np.eye(3)[None], out, pivot, top, TOL)
    assert kept[0] == pytest.approx(1.0)
    # counted down the whole strip, the pairs below the pivot lift off and hold it
    _r, kept_all = limit_rotations(np.eye(3)[None], out, pivot, pairs, TOL)
    assert kept_all[0] < 0.2


def test_pairs_of_a_limb_held_in_its_middle_or_by_a_ring_are_all_kept() -> None:
    arm, pairs = _hanging_arm()
    middle = held_at_its_end(pairs, np.array([1.0, 3.3, 0.0]), arm, contact=0.05)
    assert middle.child.shape == pairs.child.shape
    ring_pairs = ring()
    cuff = np.random.default_rng(4).uniform([-0.1, -1.0, -0.1], [0.1, 0.0, 0.1], (300, 3))
    assert held_at_its_end(ring_pairs, np.zeros(3), cuff, 0.05) is ring_pairs
    # a stubby part is no limb lying along anything
    stub = np.random.default_rng(5).uniform([1.0, 3.9, -0.25], [1.5, 4.4, 0.25], (300, 3))
    assert held_at_its_end(pairs, np.array([1.0, 4.4, 0.0]), stub, 0.05) is pairs
