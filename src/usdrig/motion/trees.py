"""The two trees the mapping compares, built in one canonical frame.

The mapping (:mod:`usdrig.motion.mapping`) sees the rig and the clip as
:class:`MapTree` objects: parents first, positions in the canonical frame (Y
up, facing +Z, left on +X), unit height, ground at 0, centred. This module
builds both: the rig's from its joints and parts (:func:`rig_frame`,
:func:`rig_map_tree`), the clip's from a pose of the clip turned by
:func:`usdrig.motion.frame.motion_frame` (:func:`motion_subtree`,
:func:`motion_map_tree`). Retargeting reuses the rig's frame and the clip's
reference pose (:func:`reference_pose`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usdrig import tolerances
from usdrig.core.facing import FACINGS, default_facing, model_facing, model_to_canonical
from usdrig.core.shape import principal_extents
from usdrig.io.clip import Motion
from usdrig.motion.frame import MotionFrame, frames_positions, joint_side
from usdrig.motion.kinematics import rest_world_positions
from usdrig.rig.attachment import MeetingPairs, held_at_its_end, meeting_pairs
from usdrig.rig.rigged import Rig
from usdrig.rig.sampling import Samples
from usdrig.rig.symmetry import mirror_plane_scores

__all__ = [
    "MapTree",
    "RigFrame",
    "FACINGS",
    "default_facing",
    "model_facing",
    "model_to_canonical",
    "motion_map_tree",
    "motion_subtree",
    "reference_pose",
    "rig_frame",
    "rig_grounded",
    "rig_sides",
    "subtree_elongation",
    "subtree_reach",
    "rig_map_tree",
]


@dataclass(frozen=True)
class MapTree:
    """A tree as the mapping sees it: parents first, canonical unit-height positions."""

    names: tuple[str, ...]  # (N,)
    parents: np.ndarray  # (N,) int64, -1 for the root; parents[i] < i
    positions: np.ndarray  # (N, 3) canonical frame, unit height, ground at 0
    share: np.ndarray  # (N,) area share (rig) or bone-length share (animation), sums to 1
    # (N, 3) where each node's own extent ends (a rig leaf's geometry, a clip
    # leaf's end site): a branch's length runs to its leaf's tip. None: at the node.
    tips: np.ndarray | None = None
    # (N,) -1, 0, +1: the side of the mirror plane each node's limb is on, when
    # known better than from this pose's tips (a clip's joint names). None: from tips.
    sides: np.ndarray | None = None
    # (N,) bool: the node's geometry (rig) or end site (clip) reaches the ground
    # in the standing pose (tolerances.MAPPING_GROUND_REACH). None: unknown.
    grounded: np.ndarray | None = None
    # (N,) rig: the longest principal extent of the geometry of each node's
    # subtree over its shortest (1: a ball or a cube). None: unknown (a clip).
    elongation: np.ndarray | None = None
    # (N,) bool rig: the node is a forearm the rig cut at the elbow
    # (usdrig.rig.elbows). None: no such cut (a clip).
    elbows: np.ndarray | None = None
    # (N,) rig: how far the geometry of each node's subtree reaches outside the
    # bounding box of its parent's own geometry, in heights (0 for the root).
    # None: unknown (a clip).
    reach: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.names)
        if self.parents.shape != (n,) or self.positions.shape != (n, 3) or self.share.shape != (n,):
            raise ValueError("MapTree arrays disagree in length")
        if self.tips is not None and self.tips.shape != (n, 3):
            raise ValueError("MapTree tips must be (N, 3)")
        if self.grounded is not None and self.grounded.shape != (n,):
            raise ValueError("MapTree grounded must be (N,)")
        if self.elongation is not None and self.elongation.shape != (n,):
            raise ValueError("MapTree elongation must be (N,)")
        if self.elbows is not None and self.elbows.shape != (n,):
            raise ValueError("MapTree elbows must be (N,)")
        if n and (int((self.parents < 0).sum()) != 1 or self.parents[0] >= 0):
            raise ValueError("a MapTree has one root, first")
        if n and np.any(self.parents >= np.arange(n)):
            raise ValueError("MapTree nodes must be ordered parents first")

    @property
    def n(self) -> int:
        return len(self.names)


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
    # to hold): its turns are limited so that they hold (usdrig.rig.attachment).
    meeting: tuple[MeetingPairs | None, ...] = ()
    # (K,) bool: leaf joints that pivot at their parts' centre (spinning_leaves);
    # the joint limits hold them to their parent. None: not known (no samples).
    spins: np.ndarray | None = None
    facing: str = "+Z"  # the model's front, a signed axis of its file
    facing_source: str = "convention"  # "given", "convention" or model_facing's reason


def rig_frame(
    rig: Rig,
    centroids: np.ndarray,
    areas: np.ndarray,
    samples: Samples | None = None,
    contact: float = 0.0,
    facing: str = "auto",
) -> RigFrame:
    """The rig in canonical coordinates.

    Parameters
    ----------
    centroids : (C, 3) component centroids, model space
    areas : (C,) component surface areas
    samples : the surface samples; with them, each joint's meeting pairs with
        its parent (joint limits), pairs within *contact* (model units) of the
        closest one, with the parent's surface normals at its samples
    facing : a signed axis of the model's file its front faces (one of
        :data:`FACINGS`), or "auto": :func:`model_facing`

    Raises
    ------
    ValueError
        *facing* is not one of :data:`FACINGS` or is the model's up axis.
    """
    if facing not in FACINGS:
        raise ValueError(f"facing must be one of {', '.join(FACINGS)}; got {facing!r}")
    scene = rig.model.scene
    used = scene.points[np.unique(scene.triangles)]
    # (a rotation of the model keeps its bounding box's diagonal: a permutation of axes)
    diagonal = float(np.linalg.norm(used.max(axis=0) - used.min(axis=0))) or 1.0
    axis, mid, scores = mirror_plane_scores(centroids, areas, diagonal)
    if facing == "auto":
        facing, source = model_facing(scene.points, scene.triangles, scene.up_axis, scores)
    else:
        source = "given"
    m = model_to_canonical(scene.up_axis, facing)
    pts = used @ m.T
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
    spins = None
    if samples is not None:
        spins = spinning_leaves(rig, samples, cen)
        pts_c = samples.points @ m.T
        sample_joint = rig.component_joint[samples.component]
        meeting = meeting_pairs(
            pts_c,
            sample_joint,
            rig.joint_parents,
            contact,
            tolerances.ATTACHMENT_REACH * height,
            normals=samples.normals @ m.T,
        )
        # each joint's samples, grouped once (stable: in sample order)
        by_joint = np.argsort(sample_joint, kind="stable")
        bounds = np.searchsorted(sample_joint[by_joint], np.arange(k + 1))
        piv_c = rig.joint_positions @ m.T
        meeting = tuple(
            None
            if mp is None
            else held_at_its_end(mp, piv_c[j], pts_c[by_joint[bounds[j] : bounds[j + 1]]], contact)
            for j, mp in enumerate(meeting)
        )
    centre = np.array([(lo[0] + hi[0]) / 2, 0.0, (lo[2] + hi[2]) / 2])
    # Sides are taken from the mirror plane where the model has one across its
    # left-right axis (the canonical x): the bounding box's centre moves with a
    # raised arm (BrainStem's, 2.5 % of its height), and a hip part on the plane
    # had been a left one, carrying the whole body as its limb.
    if axis >= 0 and abs(m[0, axis]) > 0.5:
        centre[0] = float(m[0, axis]) * mid
    return RigFrame(
        to_canonical=m,
        pivots=rig.joint_positions @ m.T,
        centroids=cen @ m.T,
        area=area,
        height=height,
        ground=float(lo[1]),
        centre=centre,
        support=tuple(support),
        meeting=meeting,
        spins=spins,
        facing=facing,
        facing_source=source,
    )


def spinning_leaves(rig: Rig, samples: Samples, centres: np.ndarray) -> np.ndarray:
    """(K,) bool: the rig's leaf joints that pivot at their parts' centre.

    *centres*: (K, 3) each joint's area-weighted centroid of its parts, model
    space. A limb joint's turn swings its parts about its pivot, and the
    retargeting points them from the pivot to their centroid, where the clip's
    limb points. A leaf whose parts' centroid lies within
    ``MAPPING_SPIN_CENTRE`` of their radius of gyration (of the surface
    samples) from its pivot has no such direction: a turn spins it in place,
    and all of it moves against its parent by the angle times its distance
    from the centre, half into the parent and half off it, so the joint
    limits' share of pairs that hold does not catch it. The cyberpunk gun
    robot's barrels, housed in their pods and driven by the clip's forearms,
    had turned about their middles and stood out of the pods.
    """
    k = rig.n_joints
    joint = rig.component_joint[samples.component]
    d2 = ((samples.points - centres[joint]) ** 2).sum(axis=1)
    count = np.bincount(joint, minlength=k)
    gyration = np.sqrt(np.bincount(joint, weights=d2, minlength=k) / np.maximum(count, 1))
    off = np.linalg.norm(centres - rig.joint_positions, axis=1)
    leaf = np.ones(k, bool)
    leaf[rig.joint_parents[rig.joint_parents >= 0]] = False
    leaf &= rig.joint_parents >= 0
    return leaf & (count > 0) & (gyration > 0) & (off <= tolerances.MAPPING_SPIN_CENTRE * gyration)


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


def rig_map_tree(rig: Rig, frame: RigFrame, root_on_plane: bool = True) -> MapTree:
    """The rig's joints as a :class:`MapTree` (unit height, ground at 0, centred).

    *root_on_plane*: the root is the hips the mapping roots at, on the mirror
    plane whatever its parts' sides (False: by its parts, to choose that root).
    """
    origin = frame.centre + np.array([0.0, frame.ground, 0.0])
    total = float(frame.area.sum()) or 1.0
    # A joint's parts reach about twice as far from its pivot as their centroid.
    tips = frame.pivots + 2.0 * (frame.centroids - frame.pivots)
    tips_n = (tips - origin) / frame.height
    sides = rig_sides(frame, tips_n[:, 0])
    # a piece of the trunk a limb narrows out of (usdrig.rig.narrowing) is on the plane
    pieces = np.asarray(rig.info.get("trunk_components", ()), np.int64)
    sides[np.unique(rig.component_joint[pieces])] = 0.0
    if root_on_plane:  # the hips the mapping roots at, where the limbs leave
        sides[0] = 0.0
    return MapTree(
        names=rig.joint_names,
        parents=rig.joint_parents,
        positions=(frame.pivots - origin) / frame.height,
        share=frame.area / total,
        tips=tips_n,
        grounded=rig_grounded(frame),
        sides=sides,
        elongation=subtree_elongation(rig.joint_parents, frame.support),
        elbows=_elbow_joints(rig),
        reach=subtree_reach(rig.joint_parents, frame.support, frame.height),
    )


def _subtree_support(parents: np.ndarray, support: tuple[np.ndarray, ...]) -> list[np.ndarray]:
    """(K,) the support points of each joint's subtree (parents first: a joint's
    children are gathered before it is)."""
    members: list[list[np.ndarray]] = [[support[j]] for j in range(parents.shape[0])]
    for j in range(parents.shape[0] - 1, 0, -1):
        members[int(parents[j])].extend(members[j])
    return [np.concatenate(m) if m else np.zeros((0, 3)) for m in members]


def subtree_reach(
    parents: np.ndarray, support: tuple[np.ndarray, ...], height: float
) -> np.ndarray:
    """(K,) how far each joint's subtree reaches outside its parent's own box.

    The largest distance of the subtree's support points from the axis-aligned
    bounding box of the parent joint's own support points, over *height*: a
    limb leaves its trunk (an arm beside a torso, a leg below the hips); a
    plate lying on the body stays within it."""
    k = parents.shape[0]
    out = np.zeros(k)
    if len(support) != k or height <= 0:
        return out
    for j, pts in enumerate(_subtree_support(parents, support)):
        p = int(parents[j])
        own = support[p] if p >= 0 else np.zeros((0, 3))
        if p < 0 or own.shape[0] == 0 or pts.shape[0] == 0:
            out[j] = np.inf if p >= 0 else 0.0
            continue
        lo, hi = own.min(axis=0), own.max(axis=0)
        gap = np.maximum(lo - pts, 0.0) + np.maximum(pts - hi, 0.0)
        out[j] = float(np.linalg.norm(gap, axis=1).max()) / height
    return out


def _elbow_joints(rig: Rig) -> np.ndarray | None:
    """(K,) bool: the joints of the forearms the rig cut at the elbow, None if none."""
    forearms = [int(k) for _c, kind, k in rig.info.get("limbs", ()) if kind == "forearm"]
    if not forearms:
        return None
    out = np.zeros(rig.n_joints, bool)
    out[rig.component_joint[np.asarray(forearms, np.int64)]] = True
    return out


def subtree_elongation(parents: np.ndarray, support: tuple[np.ndarray, ...]) -> np.ndarray:
    """(K,) the longest over the shortest principal extent of each joint's subtree.

    From the joints' support points (their extreme vertices along 26
    directions): a ball measures 1.04 this way, a cube about 1; the shortest
    limb of the shared characters (a Kenney mini's leg) 1.39. 1.0 where a
    subtree has too few points to tell.
    """
    k = parents.shape[0]
    out = np.ones(k)
    if len(support) != k:
        return out
    for j, pts in enumerate(_subtree_support(parents, support)):
        if pts.shape[0] < 4:
            continue
        _mean, _v, ext = principal_extents(pts)
        if ext.min() > 0:
            out[j] = float(ext.max() / ext.min())
        else:
            out[j] = np.inf
    return out


def rig_sides(frame: RigFrame, tip_x: np.ndarray) -> np.ndarray:
    """(K,) -1, 0 or +1: the side of the mirror plane each joint is on.

    Its tip's side (beyond MAPPING_SIDE_MARGIN of the height), unless its parts
    straddle the plane, reaching at least MAPPING_STRADDLE as far on one side
    as on the other: a torso is on the plane even when an antenna or a turned
    head puts its centroid off it (RobotExpressive's head-and-torso part, 2 %
    of its height right of the plane, had made its right arm a second limb of
    the trunk's right side and cost it its mapping).
    """
    side = np.where(np.abs(tip_x) > tolerances.MAPPING_SIDE_MARGIN, np.sign(tip_x), 0.0)
    for j, pts in enumerate(frame.support):
        if side[j] == 0 or pts.shape[0] == 0:
            continue
        x = pts[:, 0] - frame.centre[0]
        left, right = float(x.max()), float(-x.min())
        if (
            left > 0
            and right > 0
            and min(left, right) >= tolerances.MAPPING_STRADDLE * max(left, right)
        ):
            side[j] = 0.0
    return side


def rig_grounded(frame: RigFrame) -> np.ndarray:
    """(K,) bool: the joints whose parts reach the model's lowest point (rest pose)."""
    reach = frame.ground + tolerances.MAPPING_GROUND_REACH * frame.height
    return (
        np.array([s.shape[0] > 0 and float(s[:, 1].min()) <= reach for s in frame.support], bool)
        if frame.support
        else np.zeros(frame.pivots.shape[0], bool)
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


def motion_map_tree(
    motion: Motion, frame: MotionFrame, joints: np.ndarray, standing: MotionFrame | None = None
) -> MapTree:
    """The clip's skeleton (the joints *joints*) as a :class:`MapTree`.

    Positions come from the pose ``frame.reference_frame``; which joints reach
    the ground from the standing pose ``standing.reference_frame`` (default:
    the same pose).
    """
    sk = motion.skeleton
    all_pos, ends = reference_pose(motion, frame)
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
    # Horizontally the skeleton is placed with its hips (the first joint) at the
    # origin, where a symmetric model's mirror plane is: the middle of a pose
    # that reaches out to one side (a dance's frame, a fighting stance) is not.
    origin = np.array([pos[0, 0], ground, pos[0, 2]])
    height = frame.height if frame.height > 0 else (float(hi[1] - lo[1]) or 1.0)
    tips = pos.copy()
    for j, jj in enumerate(joints.tolist()):
        mine = np.flatnonzero(sk.end_site_parents == jj)
        if mine.size:
            tips[j] = ends[mine].mean(axis=0)
    # Sides from the joint names. A skeleton that names the sides of its joints
    # names every joint on a side (CMU's LHipJoint, Bandai's Shoulder_L), so
    # there the unnamed ones are on the mirror plane: poses do not tell (the
    # Bandai kick's frame 178 leans, its head 8 % of the height right of the
    # hips; the first frame of the Jesse dance tilts its head left of them, and
    # its rest pose from the OFFSETs lies its spine along +X). A skeleton that
    # names no sides takes them from this pose's tips.
    named = np.array([{"L": 1.0, "R": -1.0}.get(joint_side(sk.names[j]), np.nan) for j in joints])
    if np.isfinite(named).any():
        by_pose = np.zeros(len(joints))
    else:
        tip_x = (tips[:, 0] - origin[0]) / height
        by_pose = np.where(np.abs(tip_x) > tolerances.MAPPING_SIDE_MARGIN, np.sign(tip_x), 0.0)
    return MapTree(
        names=tuple(sk.names[j] for j in joints.tolist()),
        parents=parents,
        positions=(pos - origin) / height,
        share=share,
        tips=(tips - origin) / height,
        sides=np.where(np.isnan(named), by_pose, named),
        grounded=_clip_grounded(motion, standing or frame, joints),
    )


def _clip_grounded(motion: Motion, frame: MotionFrame, joints: np.ndarray) -> np.ndarray:
    """(N,) bool: the joints with an end site near the lowest one of the standing pose."""
    sk = motion.skeleton
    pos, ends = reference_pose(motion, frame)
    out = np.zeros(len(joints), bool)
    mine = np.isin(sk.end_site_parents, joints)
    if not mine.any():
        return out
    y = ends[mine, 1]
    height = frame.height if frame.height > 0 else float(np.ptp(pos[joints, 1])) or 1.0
    near = y <= float(y.min()) + tolerances.MAPPING_GROUND_REACH * height
    index = {int(j): i for i, j in enumerate(joints.tolist())}
    for parent in sk.end_site_parents[mine][near].tolist():
        out[index[int(parent)]] = True
    return out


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


def reference_pose(motion: Motion, frame: MotionFrame) -> tuple[np.ndarray, np.ndarray]:
    """Joints (J, 3) and end sites (E, 3) of the reference pose, canonical frame."""
    j = motion.skeleton.n_joints
    if frame.reference_frame < 0 or motion.n_frames == 0:
        both = rest_world_positions(motion.skeleton, end_sites=True)
    else:
        both = frames_positions(motion, np.array([frame.reference_frame]))[0]
    both = both @ frame.rotation.T
    return both[:j], both[j:]
