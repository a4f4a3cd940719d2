"""Retargeting: the clip's motion onto the rig's joints, through the mapping (method 6).

The paper left this step to Autodesk HumanIK; this is ours. Everything happens
in one canonical frame (Y up, facing +Z, left on +X): the model's frame turned
Y-up, and the clip's frame turned by :func:`usdrig.motion_align.motion_frame`.

For a rig joint t driven by animation joint s:

- its *bone vectors* v_k run from t's pivot to the pivots of its nearest mapped
  descendants d_k whose animation joints descend from s; the matching
  animation vectors u_k(f) run from s to those joints at frame f. A mapped leaf
  uses the vector from its pivot to its geometry's centroid, matched with s's
  own bone (to its children or end site).
- rest alignment C_t: the rotation closest to identity that turns the v_k onto
  the u_k of the clip's reference pose (a T-pose clip on an A-pose model turns
  the model's arms up to the clip's first);
- at frame f the joint takes the clip joint's world rotation change since the
  reference, D_s(f) = R_s(f) R_s(ref)^T, then the smallest correction Corr(f)
  that turns its bone vectors onto the clip's (needed where the mapping skips
  animation joints, e.g. one rig arm joint for the clip's arm and forearm):
  R_t(f) = Corr(f) D_s(f) C_t.

Rest alignment and correction apply to limb joints (a side in the clip
joint's name, or off its mirror plane); trunk joints (hips, spine, neck,
head) take the clip joint's rotation change alone, R_t(f) = D_s(f), keeping
the model's own upright posture. Joints without a source keep their rest
orientation relative to their parent. With ``joint_limits="geometry"`` (the
default) a driven joint's turn relative to its parent is then scaled down
until its parts still meet the parent's (:mod:`usdrig.attachment`).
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
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from usdrig import tolerances
from usdrig.attachment import MeetingPairs, limit_rotations, meeting_pairs
from usdrig.mapping import JointMapping, MapTree, children_lists
from usdrig.motion import Motion, rest_world_positions, world_joint_major
from usdrig.motion_align import MotionFrame, frames_positions, joint_side
from usdrig.rig import Rig
from usdrig.rig_stage import RigAnimation, rest_translations
from usdrig.rotations import axis_angle_matrices, matrix_to_quaternion, mul33
from usdrig.sampling import Samples

ROOT_MOTION_MODES = ("full", "in-place", "none")
JOINT_LIMIT_MODES = ("geometry", "none")
# Wahba's problem is regularised towards "no correction" with this weight per
# bone vector, so that two nearly parallel vectors (a hip's two legs) do not
# leave the twist about them to noise.
_CORRECTION_PRIOR = 0.05


def model_to_canonical(up_axis: str) -> np.ndarray:
    """(3, 3) rotation from the model's frame to Y-up (a Z-up model's +Y becomes -Z)."""
    if up_axis == "Z":
        return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    return np.eye(3)


@dataclass(frozen=True)
class RigFrame:
    """The rig in the canonical frame, and what the mapping and retargeting need of it."""

    to_canonical: np.ndarray  # (3, 3) model -> canonical
    pivots: np.ndarray  # (K, 3) canonical joint pivots
    centroids: np.ndarray  # (K, 3) canonical area-weighted centroid of each joint's parts
    area: np.ndarray  # (K,) surface area each joint moves
    height: float  # model height (canonical Y extent of the geometry)
    ground: float  # lowest canonical Y of the geometry
    centre: np.ndarray  # (3,) horizontal bbox centre (y = 0)
    # Each joint's support points (canonical, rest): its vertices extreme along
    # 26 directions, enough to find the lowest point of the posed model.
    support: tuple[np.ndarray, ...] = ()
    # Each joint's meeting pairs with its parent (canonical, rest; None: nothing
    # to hold): its turns are limited so that they hold (usdrig.attachment).
    meeting: tuple[MeetingPairs | None, ...] = ()


def rig_frame(
    rig: Rig,
    centroids: np.ndarray,
    areas: np.ndarray,
    samples: Samples | None = None,
    contact: float = 0.0,
) -> RigFrame:
    """The rig in canonical coordinates.

    Parameters
    ----------
    centroids : (C, 3) component centroids, model space
    areas : (C,) component surface areas
    samples : the surface samples; with them, each joint's meeting pairs with
        its parent (joint limits), pairs within *contact* (model units) of the
        closest one
    """
    m = model_to_canonical(rig.model.scene.up_axis)
    pts = rig.model.scene.points[np.unique(rig.model.scene.triangles)] @ m.T
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    k = rig.n_joints
    area = np.bincount(rig.component_joint, weights=areas, minlength=k)
    cen = np.zeros((k, 3))
    for a in range(3):
        cen[:, a] = np.bincount(rig.component_joint, weights=areas * centroids[:, a], minlength=k)
    cen /= np.maximum(area, 1e-300)[:, None]
    height = float(hi[1] - lo[1]) or float(np.linalg.norm(hi - lo)) or 1.0
    vj = rig.vertex_joint
    all_pts = rig.model.scene.points @ m.T
    support = []
    for j in range(k):
        mine = all_pts[vj == j]
        if mine.shape[0] == 0:
            support.append(np.zeros((0, 3)))
            continue
        pick = np.unique(np.argmax(mine @ _DIRECTIONS.T, axis=0))
        support.append(mine[pick])
    meeting: tuple[MeetingPairs | None, ...] = ()
    if samples is not None:
        meeting = meeting_pairs(
            samples.points @ m.T,
            rig.component_joint[samples.component],
            rig.joint_parents,
            contact,
            tolerances.ATTACHMENT_REACH * height,
        )
    return RigFrame(
        to_canonical=m,
        pivots=rig.joint_positions @ m.T,
        centroids=cen @ m.T,
        area=area,
        height=height,
        ground=float(lo[1]),
        centre=np.array([(lo[0] + hi[0]) / 2, 0.0, (lo[2] + hi[2]) / 2]),
        support=tuple(support),
        meeting=meeting,
    )


# The 26 directions of the 3 x 3 x 3 grid around the origin.
_DIRECTIONS = np.array(
    [
        (x, y, z)
        for x in (-1, 0, 1)
        for y in (-1, 0, 1)
        for z in (-1, 0, 1)
        if (x, y, z) != (0, 0, 0)
    ],
    float,
)


def rig_map_tree(rig: Rig, frame: RigFrame) -> MapTree:
    """The rig's joints as a :class:`MapTree` (unit height, ground at 0, centred)."""
    origin = frame.centre + np.array([0.0, frame.ground, 0.0])
    total = float(frame.area.sum()) or 1.0
    # A joint's parts reach about twice as far from its pivot as their centroid.
    tips = frame.pivots + 2.0 * (frame.centroids - frame.pivots)
    return MapTree(
        names=rig.joint_names,
        parents=rig.joint_parents,
        positions=(frame.pivots - origin) / frame.height,
        share=frame.area / total,
        tips=(tips - origin) / frame.height,
    )


def motion_subtree(motion: Motion, hips: int | None = None) -> np.ndarray:
    """(N,) the clip joints the mapping uses, parents first.

    The subtree of the clip's hips (``MotionFrame.hips``): a helper root above
    them that stays on the ground (Bandai's ``joint_Root``) has no body to
    drive, and rooting the mapping there would pair the rig's hips with a
    joint that never moves. Without hips: the largest tree of a forest.
    """
    sk = motion.skeleton
    if hips is not None and 0 <= hips < sk.n_joints:
        inside = np.zeros(sk.n_joints, bool)
        inside[hips] = True
        for j, p in enumerate(sk.parents.tolist()):
            if p >= 0 and inside[p]:
                inside[j] = True
        return np.flatnonzero(inside)
    roots = sk.roots
    if len(roots) == 1:
        return np.arange(sk.n_joints)
    top = np.arange(sk.n_joints)
    for j, p in enumerate(sk.parents.tolist()):
        if p >= 0:
            top[j] = top[p]
    sizes = [(int((top == r).sum()), -int(r)) for r in roots]
    best = int(roots[max(range(len(roots)), key=lambda i: sizes[i])])
    return np.flatnonzero(top == best)


def motion_map_tree(motion: Motion, frame: MotionFrame, joints: np.ndarray) -> MapTree:
    """The clip's skeleton (the joints *joints*) as a :class:`MapTree`."""
    sk = motion.skeleton
    all_pos, ends = _reference_pose(motion, frame)
    # A frame of the clip may face elsewhere than its reference pose: turn the
    # pose about the up axis so that its own left side is on +X.
    turn = _face_left_to_x(all_pos[joints], tuple(sk.names[j] for j in joints.tolist()))
    all_pos, ends = all_pos @ turn.T, ends @ turn.T
    pos = all_pos[joints]
    index = -np.ones(sk.n_joints, np.int64)
    index[joints] = np.arange(len(joints))
    parents = np.array([index[p] if p >= 0 else -1 for p in sk.parents[joints]], np.int64)
    # Bone length share: each joint's bones to its children and end sites.
    length = np.zeros(sk.n_joints)
    child = np.flatnonzero(sk.parents >= 0)
    np.add.at(
        length,
        sk.parents[child],
        np.linalg.norm(all_pos[child] - all_pos[sk.parents[child]], axis=1),
    )
    ep = sk.end_site_parents
    np.add.at(length, ep, np.linalg.norm(ends - all_pos[ep], axis=1))
    share = length[joints]
    share = share / share.sum() if share.sum() > 0 else np.full(len(joints), 1.0 / len(joints))
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    # The ground of this pose: its lowest joint or end site (a frame of a clip
    # need not stand where the rest pose does).
    ground = float(lo[1])
    if sk.end_site_parents.size:
        ground = min(ground, float(ends[np.isin(sk.end_site_parents, joints), 1].min()))
    origin = np.array([(lo[0] + hi[0]) / 2, ground, (lo[2] + hi[2]) / 2])
    height = frame.height if frame.height > 0 else (float(hi[1] - lo[1]) or 1.0)
    tips = pos.copy()
    for j, jj in enumerate(joints.tolist()):
        mine = np.flatnonzero(sk.end_site_parents == jj)
        if mine.size:
            tips[j] = ends[mine].mean(axis=0)
    # Sides from the joint names where they say (a walking pose's feet may pass
    # under the body), else from this pose's tips.
    named = np.array([{"L": 1.0, "R": -1.0}.get(joint_side(sk.names[j]), np.nan) for j in joints])
    tip_x = (tips[:, 0] - origin[0]) / height
    by_pose = np.where(np.abs(tip_x) > tolerances.MAPPING_SIDE_MARGIN, np.sign(tip_x), 0.0)
    return MapTree(
        names=tuple(sk.names[j] for j in joints.tolist()),
        parents=parents,
        positions=(pos - origin) / height,
        share=share,
        tips=(tips - origin) / height,
        sides=np.where(np.isnan(named), by_pose, named),
    )


def _face_left_to_x(pos: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    """(3, 3) turn about +Y putting the mean of left-named joints on +X of the right-named."""
    side = np.array([joint_side(n) or "" for n in names])
    left, right = side == "L", side == "R"
    if not (left.any() and right.any()):
        return np.eye(3)
    d = pos[left].mean(axis=0) - pos[right].mean(axis=0)
    d[1] = 0.0
    n = float(np.linalg.norm(d))
    if n < 1e-12:
        return np.eye(3)
    c, s_ = d[0] / n, d[2] / n  # turn by -atan2(z, x) about +Y
    return np.array([[c, 0.0, s_], [0.0, 1.0, 0.0], [-s_, 0.0, c]])


def _reference_pose(motion: Motion, frame: MotionFrame) -> tuple[np.ndarray, np.ndarray]:
    """Joints (J, 3) and end sites (E, 3) of the reference pose, canonical frame."""
    j = motion.skeleton.n_joints
    if frame.reference_frame < 0 or motion.n_frames == 0:
        both = rest_world_positions(motion.skeleton, end_sites=True)
    else:
        both = frames_positions(motion, np.array([frame.reference_frame]))[0]
    both = both @ frame.rotation.T
    return both[:j], both[j:]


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
        The clip's canonical frame (:func:`usdrig.motion_align.motion_frame`).
    mapping : JointMapping
        Its ``source`` indexes ``motion_joints``.
    motion_joints : (N,) int
        The clip joints the mapping's motion joints are (:func:`motion_subtree`).
    root_motion : "full", "in-place" or "none"
    joint_limits : "geometry" (every joint turns only as far as its parts stay
        attached, :mod:`usdrig.attachment`) or "none"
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
        limited = [joint_limits == "geometry"] * rig.n_joints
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
    ref_pos, ref_ends = _reference_pose(motion, frame)
    if frame.reference_frame < 0 or f == 0:
        ref_rot = np.tile(a, (sk.n_joints, 1, 1))
    else:
        ref_rot = rot[:, frame.reference_frame]

    is_desc = _descendant_matrix(sk.parents)
    limb = _limb_joints(sk, ref_pos, frame.height)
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
    # Joint limits are solved 30 times a second and interpolated between.
    stride = max(1, round(motion.fps / 30.0))
    for t in range(k):
        p = int(rig.joint_parents[t])
        s = int(src[t])
        if s < 0:
            w_rot[t] = w_rot[p] if p >= 0 else np.eye(3)
        else:
            # A rig limb joint that stands for a chain of clip limb joints (a toy's
            # one-part arm for the clip's shoulder to fingers) turns with the
            # chain's first joint and points along the whole chain.
            start = s
            if limb[s]:
                start = _span_start(s, int(src[p]) if p >= 0 else -1, sk.parents, limb)
            delta = mul33(rot[start], ref_rot[start].T)
            v, u_ref, u_now = _bone_vectors(
                t,
                start,
                kids,
                src,
                is_desc,
                piv,
                rig_frame_.centroids,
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
            if p >= 0 and limited[t] and rig_frame_.meeting[t] is not None:
                # Joint limits from geometry: the turn relative to the parent,
                # scaled down until the parts still meet.
                w_rot[t], frac = limit_rotations(
                    w_rot[p], w_rot[t], piv[t], rig_frame_.meeting[t], hold, stride=stride
                )
                kept[t] = frac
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
    return RetargetResult(
        anim,
        np.moveaxis(w_rot, 0, 1),
        np.moveaxis(w_pos, 0, 1),
        scale,
        np.ascontiguousarray(kept.T),
    )


def _ground_correction(
    rf: RigFrame,
    w_rot: np.ndarray,
    w_pos: np.ndarray,
    pos: np.ndarray,
    ends: np.ndarray,
    scale: float,
) -> np.ndarray:
    """(F,) vertical shift putting the posed model's lowest point where the clip's is."""
    f = w_pos.shape[1]
    lowest = np.full(f, np.inf)
    for t, pts in enumerate(rf.support):
        if pts.shape[0] == 0:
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


def _limb_joints(sk, ref_pos: np.ndarray, height: float) -> np.ndarray:
    """(J,) bool: the clip joints of limbs (a side in the name, or off the mirror plane).

    Rest alignment and bone correction apply to limbs only: a T-pose clip on
    an A-pose model is a difference of limbs, while two spines differ in
    proportions (the clip's lower back may lean where the model's torso is
    upright), and turning a torso part onto the clip's short spine segments
    tears it from its hips (measured on the Kenney toys).
    """
    named = np.array([joint_side(n) is not None for n in sk.names], bool)
    return named | (np.abs(ref_pos[:, 0]) > 0.05 * height)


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
    # A leaf (or nothing mapped below): its geometry's direction against the clip bone.
    v = centroids[t] - piv[t]
    child = np.flatnonzero(sk.parents == tip)
    end = np.flatnonzero(sk.end_site_parents == tip)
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
