"""Retargeting (usdrig.motion.retarget and .animate) on the demo robot and the shared clips."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import rigeval
from usdrig import demo
from usdrig.api import Options, rig
from usdrig.io import load_motion, load_scene
from usdrig.motion.animate import animate, low_resolution_tree
from usdrig.motion.frame import joint_side, motion_frame, reference_positions
from usdrig.motion.kinematics import world_positions
from usdrig.motion.retarget import _descendant_matrix, _limb_joints, _turn_start
from usdrig.rig.build import RigOptions, rig_model
from usdrig.rig.components import split


@pytest.fixture(scope="module")
def robot(tmp_path_factory):
    folder = tmp_path_factory.mktemp("robot")
    glb, bvh = demo.write_demo_inputs(folder)
    details = rig_model(split(load_scene(glb), "islands"))
    return details, load_motion(bvh)


def bone_vectors_agree(an, motion, details) -> tuple[float, int]:
    """Largest angle (degrees) between a mapped rig joint's bone and the clip's.

    Over limb joints with one child (one bone vector, which the retargeting
    matches exactly; with several it fits them all at once, as well as the two
    skeletons' proportions allow; trunk joints take the clip's rotation change
    and keep the model's posture).
    """
    rig = an.rig
    n_kids = np.bincount(rig.joint_parents[1:], minlength=rig.n_joints)
    src = an.motion_joints[np.maximum(an.mapping.source, 0)]
    pos = world_positions(motion) @ an.motion_frame.rotation.T
    w_pos = an.retargeted.world_positions
    sk = motion.skeleton
    fr = an.motion_frame
    limb = _limb_joints(sk, reference_positions(motion, fr), fr.height, fr.hips)
    # The clip joint each driven rig joint turns with and points from
    # (retarget._turn_start): parents first.
    source = np.where(an.mapping.source >= 0, src, -1)
    starts = np.full(rig.n_joints, -1, np.int64)
    is_desc = _descendant_matrix(sk.parents)
    for t in range(rig.n_joints):
        if source[t] >= 0:
            starts[t] = _turn_start(t, rig.joint_parents, source, starts, sk.parents, limb, is_desc)
    worst, checked = 0.0, 0
    for c in range(1, rig.n_joints):
        p = int(rig.joint_parents[c])
        if an.mapping.source[c] < 0 or an.mapping.source[p] < 0 or src[c] == src[p]:
            continue
        if n_kids[p] != 1 or joint_side(motion.skeleton.names[src[p]]) is None:
            continue  # several bones, or a trunk joint (rotation change only)
        a = int(src[c])
        while a >= 0 and a != src[p]:
            a = int(sk.parents[a])
        if a != src[p]:
            continue  # the child's clip joint does not descend from the parent's
        start = int(starts[p])
        ours = w_pos[:, c] - w_pos[:, p]
        theirs = pos[:, src[c]] - pos[:, start]
        cos = np.einsum("fi,fi->f", ours, theirs) / (
            np.linalg.norm(ours, axis=1) * np.linalg.norm(theirs, axis=1)
        )
        worst = max(worst, float(np.degrees(np.arccos(np.clip(cos, -1, 1))).max()))
        checked += 1
    return worst, checked


def test_demo_walk_bones_follow_the_clip(robot) -> None:
    details, motion = robot
    an = animate(details, motion)
    assert an.mapping.n_mapped >= an.rig.n_joints // 2
    # A mapped joint's bone to a mapped child points where the clip's bone does.
    worst, checked = bone_vectors_agree(an, motion, details)
    assert checked >= 6 and worst < 1.0
    anim = an.retargeted.animation
    assert anim.n_frames == motion.n_frames and anim.fps == pytest.approx(motion.fps)
    np.testing.assert_allclose(np.linalg.norm(anim.rotations, axis=-1), 1.0, atol=1e-9)
    # Consecutive quaternions on one hemisphere (short interpolation).
    assert (np.einsum("fki,fki->fk", anim.rotations[1:], anim.rotations[:-1]) > 0).all()


def test_children_stay_at_their_rest_offset(robot) -> None:
    details, motion = robot
    an = animate(details, motion)
    rig = an.rig
    r, p = an.retargeted.world_rotations, an.retargeted.world_positions
    piv = an.rig_frame.pivots
    for c in range(1, rig.n_joints):
        q = int(rig.joint_parents[c])
        expect = p[:, q] + np.einsum("fij,j->fi", r[:, q], piv[c] - piv[q])
        np.testing.assert_allclose(p[:, c], expect, atol=1e-9)


@pytest.mark.parametrize("mode", ["full", "in-place", "none"])
def test_root_motion_modes(robot, mode: str) -> None:
    details, motion = robot
    an = animate(details, motion, root_motion=mode)
    root = an.retargeted.world_positions[:, 0]
    travel = root - root[0]
    if mode == "none":
        np.testing.assert_allclose(travel, 0.0, atol=1e-12)
    elif mode == "in-place":
        np.testing.assert_allclose(travel[:, [0, 2]], 0.0, atol=1e-12)
    else:
        # Horizontally the root travels as the clip's does, scaled (vertically the
        # feet-on-the-ground correction decides, see the next test).
        clip_root = world_positions(motion)[:, an.motion_joints[an.mapping.source[0]]]
        clip_travel = (clip_root - clip_root[0]) @ an.motion_frame.rotation.T
        np.testing.assert_allclose(
            travel[:, [0, 2]], clip_travel[:, [0, 2]] * an.retargeted.scale, atol=1e-9
        )


@pytest.mark.parametrize("mode", ["full", "in-place"])
def test_feet_stay_on_the_ground(robot, mode: str) -> None:
    """The posed model's lowest vertex is where the clip's lowest point is, scaled."""
    details, motion = robot
    an = animate(details, motion, root_motion=mode)
    rig, rf = an.rig, an.rig_frame
    vj = rig.vertex_joint
    pts = rig.model.scene.points[vj >= 0] @ rf.to_canonical.T
    j = vj[vj >= 0]
    r, p = an.retargeted.world_rotations, an.retargeted.world_positions
    lowest = np.array(
        [
            (np.einsum("nij,nj->ni", r[f, j], pts - rf.pivots[j]) + p[f, j])[:, 1].min()
            for f in range(motion.n_frames)
        ]
    )
    clip = world_positions(motion, end_sites=True) @ an.motion_frame.rotation.T
    clip_low = clip[..., 1].min(axis=1)
    target = rf.ground + an.retargeted.scale * (clip_low - np.percentile(clip_low, 5))
    np.testing.assert_allclose(lowest, target, atol=0.005 * rf.height)


def _lowest(an, joints=None) -> np.ndarray:
    """(F,) the posed model's lowest vertex (of *joints*' parts, or all), canonical."""
    rig, rf = an.rig, an.rig_frame
    vj = rig.vertex_joint
    keep = vj >= 0 if joints is None else np.isin(vj, joints)
    pts = rig.model.scene.points[keep] @ rf.to_canonical.T
    j = vj[keep]
    r, p = an.retargeted.world_rotations, an.retargeted.world_positions
    return np.array(
        [
            (np.einsum("nij,nj->ni", r[f, j], pts - rf.pivots[j]) + p[f, j])[:, 1].min()
            for f in range(0, r.shape[0], 8)
        ]
    )


@pytest.mark.parametrize(
    ("pack", "model", "legs"),
    [
        ("kaykit-adventurers", "Knight.glb", True),
        ("quaternius-cyberpunk", "Enemy_Flying_Gun.glb", False),
    ],
)
def test_a_model_on_legs_stands_on_its_feet_not_on_its_sword(
    shared_data, pack: str, model: str, legs: bool
) -> None:
    """The Knight's two-handed sword, lowered by the walk's hanging arms, reaches
    below its feet: the feet are what it stands on (they had floated a median
    44 % of its height above the floor, the sword's tip on it). The flying
    robot has no legs: every part stays above the floor."""
    an = rig(
        shared_data / "meshes" / pack / model,
        shared_data / "motion" / "clips" / "cmu_12_01_walk.bvh",
        options=Options(root_motion="in-place"),
        validate=False,
    ).animated
    rf = an.rig_frame
    grounded = [
        t
        for t, pts in enumerate(rf.support)
        if pts.shape[0] and pts[:, 1].min() <= rf.ground + 0.05 * rf.height
    ]
    feet = (_lowest(an, grounded) - rf.ground) / rf.height
    every = (_lowest(an) - rf.ground) / rf.height
    if legs:
        # the walk's feet lift a few per cent; the sword passes below the floor
        assert np.median(feet) < 0.03 and feet.min() > -0.015
        assert every.min() < -0.2
    else:
        # (the correction reads 26 support points a part: within 1.5 %)
        assert every.min() > -0.015 and np.median(every) < 0.03


def test_low_resolution_tree_is_a_quotient(robot) -> None:
    details, _ = robot
    rig = details.rig
    low_of, low_parents = low_resolution_tree(rig, details.low.labels)
    assert low_parents[0] == -1 and (low_parents[1:] >= 0).all()
    assert (low_parents < np.arange(len(low_parents))).all()
    for node in range(1, len(low_parents)):
        first = int(np.flatnonzero(low_of == node)[0])
        assert low_parents[node] == low_of[rig.joint_parents[first]]
    # Every joint's components are in one low-resolution cluster.
    for j in range(rig.n_joints):
        labels = details.low.labels[rig.component_joint == j]
        assert len(set(labels.tolist())) == 1


def test_clip_units_do_not_matter(robot) -> None:
    """The same walk in units 100 times smaller retargets to the same animation."""
    from dataclasses import replace

    from usdrig.io.clip import POSITION_CHANNELS

    details, motion = robot
    sk = motion.skeleton
    small = replace(sk, offsets=sk.offsets / 100.0, end_site_offsets=sk.end_site_offsets / 100.0)
    data = motion.data.copy()
    for j, names in enumerate(motion.channels):
        for k, name in enumerate(names):
            if name in POSITION_CHANNELS:
                data[:, motion.channel_start[j] + k] /= 100.0
    scaled = replace(motion, skeleton=small, data=data)
    a = animate(details, motion).retargeted
    b = animate(details, scaled).retargeted
    assert b.scale == pytest.approx(a.scale * 100.0)
    np.testing.assert_allclose(b.world_rotations, a.world_rotations, atol=1e-9)
    np.testing.assert_allclose(b.world_positions, a.world_positions, atol=1e-9)


def test_matrix_to_quaternion_matches_scipy() -> None:
    """Random rotations, half-turns and near half-turns (w ~ 0), compared as abs(dot)."""
    from scipy.spatial.transform import Rotation

    from usdrig.core.rotations import matrix_to_quaternion

    rng = np.random.default_rng(7)
    axes = rng.normal(size=(200, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    rots = [
        Rotation.random(500, random_state=3),
        Rotation.from_rotvec(np.pi * axes),
        Rotation.from_rotvec((np.pi - 1e-7) * axes),
        Rotation.from_matrix(np.stack([np.eye(3), np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1])])),
    ]
    for r in rots:
        q = matrix_to_quaternion(r.as_matrix())
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
        dot = np.abs(np.einsum("ni,ni->n", q, r.as_quat()))
        np.testing.assert_allclose(dot, 1.0, atol=1e-9)


def test_a_toys_one_part_arms_point_along_the_clips_whole_arm(shared_data) -> None:
    """The Quaternius platformer character's arms are one part each, T-posed, on a
    body whose head is half its height. Each is the clip's whole arm: anchored at the
    clip arm's first joints, it turns like the arm (not the clavicle above it) and
    points from the arm joint to the arm's end sites. Without joint limits (which the
    geometry sets), its direction follows the clip's within a few degrees; before,
    it pointed from the clavicle to the elbow, 42 degrees off in the CMU walk. (The
    rig now cuts these arms at the elbow, usdrig.rig.elbows; without that cut they
    are the one-part arms this is about.)"""
    model = shared_data / "meshes" / "quaternius-platformer" / "Character.glb"
    clip = load_motion(shared_data / "motion" / "clips" / "cmu_12_01_walk.bvh")
    details = rig_model(split(load_scene(model), "islands"), RigOptions(elbows=False))
    an = animate(details, clip, joint_limits="none")
    rig, rf, sk = an.rig, an.rig_frame, clip.skeleton
    names = dict(zip(rig.joint_names, an.mapping.source_names, strict=True))
    pos = world_positions(clip, end_sites=True) @ an.motion_frame.rotation.T
    ends_of = sk.end_site_parents
    checked = 0
    for t, name in enumerate(rig.joint_names):
        s = names[name]
        if not s or joint_side(s) is None or (rig.joint_parents == t).any():
            continue  # arms and legs that end the rig's chain
        j = sk.names.index(s)
        below = [e for e in range(len(ends_of)) if ends_of[e] == j or _descends(sk, ends_of[e], j)]
        theirs = pos[:, sk.n_joints + np.array(below)].mean(axis=1) - pos[:, j]
        r = an.retargeted.world_rotations[:, t]
        ours = np.einsum("fij,j->fi", r, rf.centroids[t] - rf.pivots[t])
        cos = np.einsum("fi,fi->f", ours, theirs) / (
            np.linalg.norm(ours, axis=1) * np.linalg.norm(theirs, axis=1)
        )
        angle = np.degrees(np.arccos(np.clip(cos, -1, 1)))
        if "Arm" in s:
            assert np.median(angle) < 10.0, (name, s, np.median(angle))
            checked += 1
    assert checked == 2


def _descends(sk, j: int, a: int) -> bool:
    while j >= 0:
        if j == a:
            return True
        j = int(sk.parents[j])
    return False


def test_a_toys_shoe_turns_like_the_clips_foot(shared_data) -> None:
    """The Kenney mini's leg is one part on the clip's thigh, its shoe another on the
    clip's foot: the leg's bone (hip to ankle) points along the clip's thigh and shin,
    so the knee the rig has no part for is the leg's, and the shoe turns like the
    clip's foot and points from it to the toes' end. Before, it turned like the knee
    and pointed along the shin, tipping the shoe toes-down: 47 and 40 degrees off the
    clip's foot in the CMU walk (rigeval's fidelity); within a few degrees now."""
    model = shared_data / "meshes" / "kenney-mini" / "character-male-a.glb"
    clip = load_motion(shared_data / "motion" / "clips" / "cmu_12_01_walk.bvh")
    details = rig_model(split(load_scene(model), "islands"))
    an = animate(details, clip, joint_limits="none")
    rig, rf, sk = an.rig, an.rig_frame, clip.skeleton
    pos = world_positions(clip, end_sites=True) @ an.motion_frame.rotation.T
    ends_of = sk.end_site_parents
    checked = 0
    for t, s in enumerate(an.mapping.source_names):
        if not s or "Foot" not in s and "Toe" not in s or (rig.joint_parents == t).any():
            continue  # the shoes: leaves on the clip's foot or toes
        j = sk.names.index(s)
        below = [e for e in range(len(ends_of)) if ends_of[e] == j or _descends(sk, ends_of[e], j)]
        theirs = pos[:, sk.n_joints + np.array(below)].mean(axis=1) - pos[:, j]
        ours = np.einsum(
            "fij,j->fi", an.retargeted.world_rotations[:, t], rf.centroids[t] - rf.pivots[t]
        )
        cos = np.einsum("fi,fi->f", ours, theirs) / (
            np.linalg.norm(ours, axis=1) * np.linalg.norm(theirs, axis=1)
        )
        angle = np.degrees(np.arccos(np.clip(cos, -1, 1)))
        assert np.median(angle) < 10.0, (rig.joint_names[t], s, np.median(angle))
        checked += 1
    assert checked == 2


def test_a_chunk_centroid_counts_the_undriven_joints_below() -> None:
    """A driven joint moves its undriven descendants rigidly: its chunk's centroid
    weighs their parts by area; a driven descendant starts a chunk of its own."""
    from usdrig.motion.retarget import _chunk_centroids

    parents = np.array([-1, 0, 1, 2, 1])
    src = np.array([0, 3, -1, -1, 5])  # joints 2 and 3 follow joint 1; joint 4 is driven
    cen = np.array([[0.0, 0, 0], [1, 0, 0], [1, -1, 0], [1, -3, 0], [5, 5, 5]])
    area = np.array([1.0, 1.0, 2.0, 1.0, 1.0])
    out = _chunk_centroids(parents, src, cen, area)
    np.testing.assert_allclose(out[1], [1.0, -5.0 / 4.0, 0.0])
    np.testing.assert_allclose(out[[0, 4]], cen[[0, 4]])


def test_a_leaf_chunk_points_where_the_clips_chain_points(shared_data, tmp_path) -> None:
    """The cyberpunk walker's leg ends in three joints below its knee, and the
    mapping drives the first one with the clip's toes: its chunk (its part, the shin
    and the foot below it) hangs down while its own part points sideways. Aligned by
    its own part, that chunk was 76 degrees off the clip's toes all through the
    dance; aligned by the chunk, rigeval measures every chunk within 30 degrees."""
    model = shared_data / "meshes" / "quaternius-cyberpunk" / "Enemy_Large.glb"
    clip = shared_data / "motion" / "clips" / "jesse_dance.bvh"
    out = tmp_path / "dance.usdc"
    rig(model, clip, output=out)
    fid = rigeval(shared_data, out, motion=clip)["fidelity"]
    assert fid["angle_median_deg"] <= 10.0, fid
    assert fid["chunks_within_30deg"] == 1.0, fid


def test_a_leaf_pivoting_at_its_centre_turns_with_its_parent(robot) -> None:
    """A limb leaf whose pivot is its parts' centre would spin in place, half into
    its parent and half off it: the joint limits hold it to its parent, and say by
    how much. Without limits it turns as the clip says; the demo robot's own
    parts meet at their pivots, and none of them spins."""
    from dataclasses import replace

    details, motion = robot
    an = animate(details, motion)
    assert not an.rig_frame.spins.any()
    rig_ = an.rig
    src = an.motion_joints[np.maximum(an.mapping.source, 0)]
    leaves = [
        t
        for t in range(1, rig_.n_joints)
        if t not in rig_.joint_parents
        and an.mapping.source[t] >= 0
        and joint_side(motion.skeleton.names[src[t]]) is not None
        and an.retargeted.held_degrees[t] == 0.0
    ]
    assert leaves
    t = leaves[0]
    s = details.samples
    comps = np.flatnonzero(details.rig.component_joint == t)
    centre = (s.centroid[comps] * s.area[comps, None]).sum(axis=0) / s.area[comps].sum()
    pivots = details.rig.joint_positions.copy()
    pivots[t] = centre
    moved = replace(details, rig=replace(details.rig, joint_positions=pivots))
    held = animate(moved, motion)
    assert held.rig_frame.spins[t] and held.rig_frame.spins.sum() == 1
    p = int(held.rig.joint_parents[t])
    w = held.retargeted.world_rotations
    np.testing.assert_allclose(w[:, t], w[:, p], atol=1e-9)
    assert (held.retargeted.kept[:, t] == 0.0).all()
    assert held.retargeted.held_degrees[t] > 1.0
    assert t in held.retargeted.held_back
    free = animate(moved, motion, joint_limits="none")
    w = free.retargeted.world_rotations
    turn = np.einsum("fji,fjk->fik", w[:, p], w[:, t])
    cos = (np.trace(turn, axis1=1, axis2=2) - 1.0) / 2.0
    assert np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).max() > 1.0


def test_a_gun_barrel_housed_in_its_pod_turns_with_it(shared_data, tmp_path) -> None:
    """The cyberpunk gun robot's barrels sit in their pods, touching them on
    opposite sides, so each pivots at its centre. When the mapping gave them
    the clip's forearms, spinning about their middles they had stood out of
    the pods (rigeval's dislocation p95 walking 10.7 % of the height). A
    driven barrel keeps its pod's turn and the mapping file lists it as held
    back; since the hip sockets hang from the body (usdrig.rig.tree's legs)
    the walk's mapping drives the pods and leaves the barrels to follow them.
    Either way no barrel spins, and the pods point where the clip's arms do
    (the p95 left is the gun arms sliding on their mounts, two meeting
    points 7 and 12.6 % of the height from their pivots)."""
    model = shared_data / "meshes" / "quaternius-cyberpunk" / "Enemy_Large_Gun.glb"
    clip = shared_data / "motion" / "clips" / "cmu_12_01_walk.bvh"
    out, mapping = tmp_path / "walk.usdc", tmp_path / "walk.json"
    res = rig(model, clip, output=out, mapping_output=mapping)
    an = res.animated
    names = [n.rsplit("/", 1)[-1] for n in an.rig.joint_names]
    spinning = {names[t] for t in np.flatnonzero(an.rig_frame.spins)}
    assert spinning == {"Cylinder_001_24", "Cylinder_001_26"}
    data = json.loads(mapping.read_text())
    held, driven = data["held_back"], data["joints"]
    for j in spinning:
        assert driven[j] == "" or held[j]["frames"] == 1.0, (j, driven[j], held)
    rep = rigeval(shared_data, out, motion=clip)
    assert rep["animation"]["dislocation_p95_pct"] < 7.0, rep["animation"]
    assert rep["fidelity"]["angle_median_deg"] <= 1.0, rep["fidelity"]


def test_limbs_are_told_from_the_hips_not_the_origin(shared_data) -> None:
    """A clip's trunk is not a limb wherever its reference pose stands. The jesse
    dance's and the Bandai walk's first frames stand 6 % of their height off the
    origin, and their hips and spine (and the walk's head) had counted as limbs
    (off the mirror plane): rest alignment and bone correction had turned the
    rig's trunk onto them. A skeleton that names sides is read by its names; one
    that names none by its pose, about its hips."""
    from types import SimpleNamespace

    for name in ("jesse_dance.bvh", "bandai_walk_active.bvh"):
        motion = load_motion(shared_data / "motion" / "clips" / name)
        fr = motion_frame(motion, "auto")
        limb = _limb_joints(motion.skeleton, reference_positions(motion, fr), fr.height, fr.hips)
        sided = np.array([joint_side(n) is not None for n in motion.skeleton.names])
        assert np.array_equal(limb, sided), name
    # No names: a pose 0.3 off the origin, hips at x = 0.3, arms 0.2 out.
    sk = SimpleNamespace(names=("root", "spine", "head", "arm_a", "arm_b"))
    pos = np.array([[0.3, 1.0, 0], [0.3, 1.3, 0], [0.31, 1.7, 0], [0.5, 1.4, 0], [0.1, 1.4, 0]])
    np.testing.assert_array_equal(_limb_joints(sk, pos, 1.8, 0), [False, False, False, True, True])
