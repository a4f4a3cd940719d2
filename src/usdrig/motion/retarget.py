"""Retargeting: the clip's motion onto the rig's joints, through the mapping (method 6).

The paper left this step to Autodesk HumanIK; this is ours. Everything happens
in one canonical frame (Y up, facing +Z, left on +X): the model's frame turned
Y-up, and the clip's frame turned by :func:`usdrig.motion.frame.motion_frame`.

For a rig joint t driven by animation joint s:

- its *bone vectors* v_k run from t's pivot to the pivots of its nearest mapped
  descendants d_k whose animation joints descend from s; the matching
  animation vectors u_k(f) run from s to those joints at frame f. A mapped leaf
  uses the vector from its pivot to the centroid of its rigid chunk (its parts
  and those of the undriven joints below it), matched with the clip's chain
  from s to the mean of its end sites.
- rest alignment C_t: the rotation closest to identity that turns the v_k onto
  the u_k of the clip's reference pose (a T-pose clip on an A-pose model turns
  the model's arms up to the clip's first);
- at frame f the joint takes the clip joint's world rotation change since the
  reference, D_s(f) = R_s(f) R_s(ref)^T, then the smallest correction Corr(f)
  that turns its bone vectors onto the clip's (needed where the mapping skips
  animation joints, e.g. one rig arm joint for the clip's arm and forearm):
  R_t(f) = Corr(f) D_s(f) C_t.

Rest alignment and correction apply to limb joints (a side in the clip
joint's name; in a skeleton that names no sides, off its mirror plane through
the hips); trunk joints (hips, spine, neck, head) take the clip joint's
rotation change alone, R_t(f) = D_s(f), keeping the model's own upright
posture. Joints without a source keep their rest
orientation relative to their parent. With ``joint_limits="geometry"`` (the
default) a driven joint's turn relative to its parent is then scaled down
until its parts do not lift off the parent's (they may sink in or slide
along them); with ``"meeting-points"`` until the points where they meet stay
together (:mod:`usdrig.rig.attachment`). Under either, a limb joint on a leaf
that pivots at its parts' centre (:func:`usdrig.motion.trees.spinning_leaves`)
keeps none of its turn: it would spin in place, half into its parent and half
off it.
Every non-root joint stays at its rest offset from its parent (rigid parts do
not stretch), so children stay attached where their parts meet the parent's.
The root's translation is the travel of its source joint (horizontally since
the first frame; vertically its height above the clip's floor against its
height in the reference pose), scaled by the ratio of hip heights (target over
clip), with ``root_motion``:

- ``full``: all of it;
- ``in-place``: vertical only (the model bobs but does not travel);
- ``none``: none.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation

from usdrig import tolerances
from usdrig.core.rotations import axis_angle_matrices, matrix_to_quaternion, mul33
from usdrig.io.clip import Motion
from usdrig.motion.animation import RigAnimation
from usdrig.motion.frame import MotionFrame, joint_side
from usdrig.motion.kinematics import world_joint_major
from usdrig.motion.mapping import JointMapping, children_lists
from usdrig.motion.trees import RigFrame, reference_pose, rig_grounded
from usdrig.rig.attachment import limit_rotations
from usdrig.rig.rigged import Rig, rest_translations

ROOT_MOTION_MODES = ("full", "in-place", "none")
JOINT_LIMIT_MODES = ("geometry", "meeting-points", "none")
# Wahba's problem is regularised towards "no correction" with this weight per
# bone vector, so that two nearly parallel vectors (a hip's two legs) do not
# leave the twist about them to noise.
_CORRECTION_PRIOR = 0.05


def _min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(F, 3, 3) smallest rotations turning unit vectors a (F, 3) onto b (F, 3)."""
    v = np.cross(a, b)
    c = np.einsum("fi,fi->f", a, b)
    s = np.sqrt(np.einsum("fi,fi->f", v, v))
    out = np.tile(np.eye(3), (a.shape[0], 1, 1))
    ok = s > 1e-9
    if ok.any():
        axis = v[ok] / s[ok, None]
        out[ok] = axis_angle_matrices(axis, np.arctan2(s[ok], c[ok]))
    opposite = (~ok) & (c < 0)
    if opposite.any():
        # 180 degrees about any axis perpendicular to a.
        for f in np.flatnonzero(opposite).tolist():
            perp = np.cross(a[f], [1.0, 0.0, 0.0])
            if np.linalg.norm(perp) < 1e-6:
                perp = np.cross(a[f], [0.0, 1.0, 0.0])
            out[f] = Rotation.from_rotvec(np.pi * perp / np.linalg.norm(perp)).as_matrix()
    return out


def _align(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """(F, 3, 3) rotations turning vector sets src (F, n, 3) onto dst (F, n, 3), closest to I.

    One vector: the smallest rotation. Several: Wahba's problem (SVD) with a
    weak prior towards the identity.
    """
    a = src / np.maximum(np.sqrt(np.einsum("fni,fni->fn", src, src)), 1e-12)[..., None]
    b = dst / np.maximum(np.sqrt(np.einsum("fni,fni->fn", dst, dst)), 1e-12)[..., None]
    n = a.shape[1]
    if n == 1:
        return _min_rotation(a[:, 0], b[:, 0])
    m = np.einsum("fki,fkj->fij", b, a) + _CORRECTION_PRIOR * n * np.eye(3)
    u, _s, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    fix = np.ones((a.shape[0], 3))
    fix[:, 2] = d
    return mul33(u * fix[:, None, :], vt)


@dataclass(frozen=True)
class RetargetResult:
    animation: RigAnimation
    world_rotations: np.ndarray  # (F, K, 3, 3) canonical
    world_positions: np.ndarray  # (F, K, 3) canonical joint pivots
    scale: float  # target units per clip unit (hip-height ratio)
    # (F, K) fraction of each joint's turn (its angle) the joint limits kept; 1: all
    kept: np.ndarray | None = None
    # (K,) the most each joint's turn relative to its parent was cut, degrees
    held_degrees: np.ndarray | None = None

    @property
    def held_back(self) -> np.ndarray:
        """(L,) the joints the joint limits held back at some frame (by more than 1 %)."""
        if self.kept is None:
            return np.zeros(0, np.int64)
        return np.flatnonzero(self.kept.min(axis=0) < 0.99)

    @property
    def limited_joints(self) -> int:
        """How many joints the joint limits held back (:attr:`held_back`)."""
        return int(self.held_back.size)


def retarget(
    rig: Rig,
    rig_frame_: RigFrame,
    motion: Motion,
    frame: MotionFrame,
    mapping: JointMapping,
    motion_joints: np.ndarray,
    *,
    root_motion: str = "full",
    joint_limits: str = "geometry",
    limited: Sequence[bool] | None = None,
) -> RetargetResult:
    """Drive the rig's joints with the clip through *mapping*.

    Parameters
    ----------
    rig_frame_ : RigFrame
        The rig in canonical coordinates (:func:`rig_frame`).
    frame : MotionFrame
        The clip's canonical frame (:func:`usdrig.motion.frame.motion_frame`).
    mapping : JointMapping
        Its ``source`` indexes ``motion_joints``.
    motion_joints : (N,) int
        The clip joints the mapping's motion joints are (:func:`motion_subtree`).
    root_motion : "full", "in-place" or "none"
    joint_limits : "geometry" (every joint turns only as far as its parts do not
        lift off its parent's, :mod:`usdrig.rig.attachment`), "meeting-points"
        (as far as the points where they meet stay together: its meeting pairs
        without normals, :func:`usdrig.motion.animate.animate` drops them) or "none"
    limited : (K,) bool, optional
        Per joint, whether the limits apply; overrides *joint_limits*.

    Returns
    -------
    RetargetResult
        The rig's animation (local transforms, model frame) and, for checks,
        the canonical world rotations and pivots.
    """
    if root_motion not in ROOT_MOTION_MODES:
        raise ValueError(f"root_motion must be one of {ROOT_MOTION_MODES}, got {root_motion!r}")
    if joint_limits not in JOINT_LIMIT_MODES:
        raise ValueError(f"joint_limits must be one of {JOINT_LIMIT_MODES}, got {joint_limits!r}")
    # Which joints the limits apply to: all (geometry) or none, unless *limited*
    # says per joint (a mapping file's "joint_limits").
    if limited is None:
        limited = [joint_limits != "none"] * rig.n_joints
    elif len(limited) != rig.n_joints:
        raise ValueError(f"limited must have one entry per joint ({rig.n_joints})")
    if len(rig_frame_.meeting) != rig.n_joints:
        limited = [False] * rig.n_joints
    f = motion.n_frames
    k = rig.n_joints
    a = frame.rotation
    src = np.where(mapping.source >= 0, motion_joints[np.maximum(mapping.source, 0)], -1)
    sk = motion.skeleton
    # Joint-major (J, F, ...) layouts: the loop below reads one joint's frames at a time.
    # Joint-major world transforms, turned into the canonical frame by one matrix
    # product each (tensordot: a GEMM, not a stack of 3 x 3 products).
    w_lin, w_t = world_joint_major(motion)  # (J, 3, 3, F), (J, 3, F), clip frame
    rot = np.ascontiguousarray(np.tensordot(a, w_lin, axes=([1], [1])).transpose(1, 3, 0, 2))
    pos = np.ascontiguousarray(np.tensordot(a, w_t, axes=([1], [1])).transpose(1, 2, 0))
    ep = sk.end_site_parents
    e_world = w_t[ep] + np.einsum("eikf,ek->eif", w_lin[ep], sk.end_site_offsets)  # (E, 3, F)
    ends = np.ascontiguousarray(np.tensordot(a, e_world, axes=([1], [1])).transpose(1, 2, 0))
    ref_pos, ref_ends = reference_pose(motion, frame)
    if frame.reference_frame < 0 or f == 0:
        ref_rot = np.tile(a, (sk.n_joints, 1, 1))
    else:
        ref_rot = rot[:, frame.reference_frame]

    is_desc = _descendant_matrix(sk.parents)
    limb = _limb_joints(sk, ref_pos, frame.height, frame.hips)
    kids = children_lists(rig.joint_parents)
    piv = rig_frame_.pivots
    w_rot = np.empty((k, f, 3, 3))
    w_pos = np.empty((k, f, 3))
    # Scale: target hip height over the clip's; the target's hips are the rig joint
    # driven by the clip's root, or the rig's root.
    scale = _hip_scale(rig_frame_, ref_pos, frame.ground, frame.height, src, sk)
    root_src = int(src[0]) if src[0] >= 0 else int(motion_joints[0])
    hold = tolerances.ATTACHMENT_TOLERANCE * rig_frame_.height
    kept = np.ones((k, f))
    held_deg = np.zeros(k)
    starts = np.full(k, -1, np.int64)  # the clip joint each driven rig joint turns with
    spins = rig_frame_.spins if rig_frame_.spins is not None else np.zeros(k, bool)
    chunk_cen = _chunk_centroids(rig.joint_parents, src, rig_frame_.centroids, rig_frame_.area)
    # Joint limits are solved 30 times a second and interpolated between.
    stride = max(1, round(motion.fps / 30.0))
    for t in range(k):
        p = int(rig.joint_parents[t])
        s = int(src[t])
        if s < 0:
            w_rot[t] = w_rot[p] if p >= 0 else np.eye(3)
        else:
            start = _turn_start(t, rig.joint_parents, src, starts, sk.parents, limb, is_desc)
            starts[t] = start
            delta = mul33(rot[start], ref_rot[start].T)
            v, u_ref, u_now = _bone_vectors(
                t,
                start,
                kids,
                src,
                is_desc,
                piv,
                chunk_cen,
                sk,
                pos,
                ends,
                ref_pos,
                ref_ends,
                tip_of=s,
            )
            if v is None or not limb[s]:
                w_rot[t] = delta
            else:
                c = _align(v[None], u_ref[None])[0]
                guess = mul33(delta, c)
                moved = np.swapaxes(guess @ v.T, 1, 2)  # (F, n, 3)
                w_rot[t] = mul33(_align(moved, u_now), guess)
            if p >= 0 and limited[t] and spins[t] and limb[s]:
                # A leaf pivoting at its parts' centre would spin in place, its
                # parts half into the parent and half off it: it keeps none of
                # a limb's turn (trunk joints, a head, turn in place).
                held_deg[t] = float(_turn_degrees(w_rot[p], w_rot[t]).max()) if f else 0.0
                w_rot[t] = w_rot[p]
                kept[t] = 0.0
            elif p >= 0 and limited[t] and rig_frame_.meeting[t] is not None:
                # Joint limits from geometry: the turn relative to the parent,
                # scaled down until the parts still meet.
                asked = _turn_degrees(w_rot[p], w_rot[t])
                w_rot[t], frac = limit_rotations(
                    w_rot[p], w_rot[t], piv[t], rig_frame_.meeting[t], hold, stride=stride
                )
                kept[t] = frac
                held_deg[t] = float(((1.0 - frac) * asked).max()) if f else 0.0
        if p < 0:
            disp = _root_travel(pos, ends, root_src, ref_pos, frame.ground) * scale
            if root_motion == "in-place":
                disp[:, [0, 2]] = 0.0
            elif root_motion == "none":
                disp[:] = 0.0
            w_pos[t] = piv[t] + disp
        else:
            w_pos[t] = w_pos[p] + w_rot[p] @ (piv[t] - piv[p])

    if root_motion != "none" and f:
        # Feet on the ground: the model's lowest point follows the clip's lowest
        # point above its floor (scaled), so that proportions that differ from
        # the clip's neither float the model nor sink it.
        w_pos[:, :, 1] += _ground_correction(rig_frame_, w_rot, w_pos, pos, ends, scale)[None]
    anim = _to_local(rig, rig_frame_.to_canonical, w_rot, w_pos, motion.fps, mapping)
    anim = replace(anim, facing=rig_frame_.facing)
    return RetargetResult(
        anim,
        np.moveaxis(w_rot, 0, 1),
        np.moveaxis(w_pos, 0, 1),
        scale,
        np.ascontiguousarray(kept.T),
        held_deg,
    )


def _turn_degrees(parent: np.ndarray, child: np.ndarray) -> np.ndarray:
    """(F,) the angle of each frame's turn of *child* relative to *parent*, degrees."""
    rel = mul33(parent, child, transpose_a=True)
    cos = (np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def _ground_correction(
    rf: RigFrame,
    w_rot: np.ndarray,
    w_pos: np.ndarray,
    pos: np.ndarray,
    ends: np.ndarray,
    scale: float,
) -> np.ndarray:
    """(F,) vertical shift putting the posed model's lowest point where the clip's is.

    On a model that stands on legs (a joint off the mirror plane whose parts
    reach the ground at rest, within ``MAPPING_GROUND_REACH`` of the height
    of its lowest point, as the mapping's legs), the lowest point is that of
    the joints that reach the ground: what it stands on. A sword or an axe
    that the clip's hanging arms bring lower than the feet is not: counted,
    the KayKit Knight's two-handed sword had held its feet a median 44 % of
    its height above the floor all through the walk, the Barbarian's 32 %.
    A model without legs (the flying robot, whose body is its lowest part at
    rest) keeps every part above the floor."""
    f = w_pos.shape[1]
    lowest = np.full(f, np.inf)
    grounded = rig_grounded(rf)
    # a leg: a grounded joint whose parts' centroid is off the mirror plane
    margin = tolerances.MAPPING_SIDE_MARGIN * rf.height
    off_plane = np.abs(rf.centroids[:, 0] - rf.centre[0]) > margin
    legs = bool((grounded & off_plane).any())
    standing = grounded if legs else [pts.shape[0] > 0 for pts in rf.support]
    for t, pts in enumerate(rf.support):
        if not standing[t]:
            continue
        rel = (pts - rf.pivots[t]).T  # (3, n)
        y = w_rot[t][:, 1, :] @ rel + w_pos[t][:, 1:2]  # (F, n)
        lowest = np.minimum(lowest, y.min(axis=1))
    if not np.isfinite(lowest).all():
        return np.zeros(f)
    clip_low = pos[..., 1].min(axis=0)
    if ends.shape[0]:
        clip_low = np.minimum(clip_low, ends[..., 1].min(axis=0))
    floor = float(np.percentile(clip_low, 5))
    target = rf.ground + scale * (clip_low - floor)
    return target - lowest


def _root_travel(
    pos: np.ndarray, ends: np.ndarray, root: int, ref_pos: np.ndarray, ref_ground: float
) -> np.ndarray:
    """(F, 3) the clip root's travel, canonical clip units: horizontal since the
    first frame, vertical as its height above the clip's floor minus its height
    above the ground in the reference pose.

    A rest pose built from OFFSETs stands wherever the file put the root (CMU:
    hips at the origin), while the frames stand on the mocap floor; comparing
    the two directly floated the CMU walk's models by their hip height. The
    floor is the 5th percentile over frames of the lowest joint or end site
    (robust to a jump's airborne frames and to a stray low frame).
    """
    lowest = pos[..., 1].min(axis=0)
    if ends.shape[0]:
        lowest = np.minimum(lowest, ends[..., 1].min(axis=0))
    floor = float(np.percentile(lowest, 5))
    travel = pos[root] - pos[root][:1]
    travel[:, 1] = (pos[root][:, 1] - floor) - (ref_pos[root, 1] - ref_ground)
    return travel


def _hip_scale(
    rf: RigFrame, ref_pos: np.ndarray, ground: float, height: float, src: np.ndarray, sk
) -> float:
    """Target units per clip unit: the ratio of hip heights (heights if no hips).

    The clip's hips are its root, or, when the root sits on the ground (Bandai's
    ``joint_Root``), the first joint below it that stands clear of the ground.
    The rig's hips are the joint the clip's hips drive, else the rig's root.
    """
    hip = int(np.flatnonzero(sk.parents < 0)[0])
    while ref_pos[hip, 1] - ground < 0.1 * height:
        below = np.flatnonzero(sk.parents == hip)
        if below.size == 0:
            break
        hip = int(below[0])
    clip_hip = float(ref_pos[hip, 1] - ground)
    driven = np.flatnonzero(src == hip)
    t = int(driven[0]) if driven.size else 0
    rig_hip = float(rf.pivots[t, 1] - rf.ground)
    if clip_hip > 0.05 * height and rig_hip > 0.05 * rf.height:
        return rig_hip / clip_hip
    return rf.height / height if height > 0 else 1.0


def _limb_joints(sk, ref_pos: np.ndarray, height: float, hips: int) -> np.ndarray:
    """(J,) bool: the clip joints of limbs (a side in the name, or off the mirror plane).

    A skeleton that names the sides of its joints names every joint on a
    side (as in the mapping, :func:`usdrig.motion.trees.motion_map_tree`):
    there the names alone tell. Otherwise the mirror plane passes through the
    hips (joint *hips*) of the reference pose. Measured from the origin, the
    jesse dance's and the Bandai walk's first frames (standing 6 % of the
    height off it) had made limbs of their hips and spine, and of the Bandai
    walk's chest, neck and head.

    Rest alignment and bone correction apply to limbs only: a T-pose clip on
    an A-pose model is a difference of limbs, while two spines differ in
    proportions (the clip's lower back may lean where the model's torso is
    upright), and turning a torso part onto the clip's short spine segments
    tears it from its hips (measured on the Kenney toys).
    """
    named = np.array([joint_side(n) is not None for n in sk.names], bool)
    if named.any():
        return named
    return np.abs(ref_pos[:, 0] - ref_pos[hips, 0]) > 0.05 * height


def _descendant_matrix(parents: np.ndarray) -> np.ndarray:
    """(J, J) bool: [a, d] is True when d is a proper descendant of a."""
    n = parents.shape[0]
    out = np.zeros((n, n), bool)
    for j in range(n):
        p = parents[j]
        while p >= 0:
            out[p, j] = True
            p = parents[p]
    return out


def _limb_head(s: int, parents: np.ndarray, limb: np.ndarray) -> bool:
    """Whether clip joint *s* is its limb's first joint or the one below it.

    The mapping puts a rig limb's first joint there (a clavicle, or the arm
    below it); the rig joint's pivot is then where *s* is, and the clip joints
    above *s* (a clavicle the rig has no part for) move with the rig's parent.
    """
    p = int(parents[s])
    return p < 0 or not limb[p] or int(parents[p]) < 0 or not limb[int(parents[p])]


def _chunk_centroids(
    parents: np.ndarray, src: np.ndarray, centroids: np.ndarray, area: np.ndarray
) -> np.ndarray:
    """(K, 3) the area-weighted centroid of each joint's rigid chunk.

    A driven joint moves its own parts and those of the undriven joints below
    it (they follow their parent): that is the limb the eye sees, and what a
    rig leaf's direction must point along (the cyberpunk walker's knee joint on
    the clip's toes carries its shin and foot: its own part pointed sideways
    while the chunk hung down, 90 degrees off the clip's toes in the dance).
    """
    k = parents.shape[0]
    owner = np.arange(k)
    for t in range(1, k):
        if src[t] < 0:
            owner[t] = owner[parents[t]]
    w = np.bincount(owner, weights=area, minlength=k)
    out = np.zeros((k, 3))
    for a in range(3):
        out[:, a] = np.bincount(owner, weights=area * centroids[:, a], minlength=k)
    have = w > 0
    out[have] /= w[have, None]
    out[~have] = centroids[~have]
    return out


def _turn_start(
    t: int,
    rig_parents: np.ndarray,
    src: np.ndarray,
    starts: np.ndarray,
    parents: np.ndarray,
    limb: np.ndarray,
    is_desc: np.ndarray,
) -> int:
    """The clip joint rig joint *t* (driven by ``src[t]``) turns with and points from.

    A rig limb joint that stands for a chain of clip limb joints (a toy's
    one-part arm for the clip's shoulder to fingers, its parent on the trunk)
    turns with the chain's first limb joint and points along the whole chain
    (:func:`_span_start`), unless it is on its limb's first or second joint
    (:func:`_limb_head`). But when the nearest driven rig joint above is a limb
    joint whose bone already points along the clip's chain down to ``src[t]``
    (a toy's one-part leg on the clip's thigh, its shoe on the clip's foot), the
    clip joints skipped between them (the knee) are that joint's: *t*'s pivot is
    where ``src[t]`` is, and *t* turns like it. ``starts`` holds the answer for
    the rig joints before *t* (parents come first).
    """
    s = int(src[t])
    if not limb[s] or _limb_head(s, parents, limb):
        return s
    q = int(rig_parents[t])
    while q >= 0 and src[q] < 0:
        q = int(rig_parents[q])
    if q >= 0 and limb[src[q]] and starts[q] >= 0 and is_desc[starts[q], s]:
        return s
    p = int(rig_parents[t])
    return _span_start(s, int(src[p]) if p >= 0 else -1, parents, limb)


def _span_start(s: int, s_parent: int, parents: np.ndarray, limb: np.ndarray) -> int:
    """The topmost limb joint on the clip's path from *s_parent* (exclusive) down to *s*."""
    start, j = s, s
    while j >= 0 and j != s_parent:
        if limb[j]:
            start = j
        j = int(parents[j])
    return start


def _bone_vectors(
    t, s, kids, src, is_desc, piv, centroids, sk, pos, ends, ref_pos, ref_ends, tip_of=None
):
    """Rig vectors v (n, 3) with the clip's u at the reference (n, 3) and every frame (F, n, 3).

    Vectors run from clip joint *s*; a rig leaf's runs to the tip of clip joint
    *tip_of* (default *s*: its children or end sites). ``pos`` (J, F, 3) and
    ``ends`` (E, F, 3) are joint-major.
    """
    tip = s if tip_of is None else tip_of
    targets = []
    stack = list(kids[t])
    while stack:
        d = stack.pop()
        sd = int(src[d])
        if sd >= 0 and sd != s:
            if is_desc[s, sd]:
                targets.append((d, sd))
            continue  # a mapped joint ends the search along this path
        stack.extend(kids[d])
    if targets:
        targets.sort()
        v = np.array([piv[d] - piv[t] for d, _ in targets])
        u_ref = np.array([ref_pos[sd] - ref_pos[s] for _, sd in targets])
        u_now = np.stack([pos[sd] - pos[s] for _, sd in targets], axis=1)
        keep = (np.linalg.norm(v, axis=1) > 1e-9) & (np.linalg.norm(u_ref, axis=1) > 1e-9)
        if keep.any():
            return v[keep], u_ref[keep], u_now[:, keep]
    # A leaf (or nothing mapped below): its geometry's direction against the
    # clip's chain below the tip joint, to the mean of the chain's end sites: the
    # rig's last part stands for all of it (a toy's one-part arm for the arm,
    # forearm and hand). With no end sites, to the tip joint's children.
    v = centroids[t] - piv[t]
    ep = sk.end_site_parents
    end = np.flatnonzero((ep == tip) | is_desc[tip, ep]) if ep.size else np.zeros(0, np.int64)
    child = np.flatnonzero(sk.parents == tip) if end.size == 0 else np.zeros(0, np.int64)
    if np.linalg.norm(v) < 1e-9 or (child.size == 0 and end.size == 0):
        return None, None, None
    u_ref = np.concatenate([ref_pos[child], ref_ends[end]]).mean(axis=0) - ref_pos[s]
    u_now = np.concatenate([pos[child], ends[end]], axis=0).mean(axis=0) - pos[s]
    if np.linalg.norm(u_ref) < 1e-9:
        return None, None, None
    return v[None], u_ref[None], u_now[:, None]


def _to_local(
    rig: Rig,
    m: np.ndarray,
    w_rot: np.ndarray,
    w_pos: np.ndarray,
    fps: float,
    mapping: JointMapping,
) -> RigAnimation:
    """Canonical world transforms -> the rig's local (parent-space) transforms, model frame."""
    k, f = w_pos.shape[:2]
    # Back to the model frame: R_model = M^T R M, p_model = M^T p (a Y-up model: M = I).
    # w_rot (K, F, 3, 3) and w_pos (K, F, 3) are joint-major.
    identity = np.array_equal(m, np.eye(3))
    r_model = w_rot if identity else m.T @ w_rot @ m
    p_model = w_pos if identity else w_pos @ m
    par = rig.joint_parents
    # Joints without a source turn with their parent: their local rotation is the
    # identity, exactly (most of a detailed rig's joints: 47 of BrainStem's 71).
    turns = np.flatnonzero((par < 0) | (mapping.source >= 0))
    child = turns[par[turns] >= 0]
    local = np.empty((k, f, 3, 3))
    local[0] = r_model[0]
    for t in child.tolist():  # one joint at a time: stacked 3 x 3 products (mul33)
        local[t] = mul33(r_model[par[t]], r_model[t], transpose_a=True)
    q_joint = np.zeros((k, f, 4))
    q_joint[..., 3] = 1.0
    q_joint[turns] = matrix_to_quaternion(local[turns].reshape(-1, 3, 3)).reshape(-1, f, 4)
    quat = np.ascontiguousarray(q_joint.transpose(1, 0, 2))
    # Same hemisphere frame to frame, so interpolation between samples is short.
    if f > 1:
        flips = np.einsum("fki,fki->fk", quat[1:], quat[:-1]) < 0
        sign = np.cumprod(np.where(flips, -1.0, 1.0), axis=0)
        quat[1:] *= sign[..., None]
    trans = np.broadcast_to(rest_translations(rig), (f, k, 3)).copy()
    trans[:, 0] = p_model[0]
    return RigAnimation(
        translations=trans,
        rotations=quat,
        scales=np.ones((f, k, 3)),
        fps=fps,
        source_joints=mapping.source_names,
    )
