"""Put any clip into one canonical frame: Y up, facing +Z, left on +X, scale-free.

The retargeter compares clips from different sources (CMU, Bandai Namco,
Rokoko, Truebones, Mixamo-style Z-up exports...). They disagree on the up
axis, on which way the character faces, on units, and on whether the rest pose
(zero rotations, offsets only) is a pose at all. :func:`motion_frame` finds,
per clip, a proper rotation ``R`` (column vectors, ``v_canon = R @ v_clip``)
taking clip coordinates to glTF's character convention (+Y up, facing +Z, the
character's left on +X), and the clip's height so that callers can remove
scale. Nothing here rescales or translates: heights are in clip units.

Heuristics, and why each was chosen (figures measured on the shared clips in
``../shared/data/motion/clips``):

Hips joint
    The pelvis is the first joint below the root that has more than one child,
    found by walking down single-child chains. Bandai Namco files put a
    ``joint_Root`` on the ground at the world origin that never moves while its
    only child ``Hips`` walks 980 units; Truebones files put ``Bip01_Pelvis``
    under a one-child ``Hips``. Height above the feet and root travel need the
    pelvis, not the file's root. In a forest the root with the most descendants
    is used.

Up axis: the feet-to-hips direction
    In every frame, the vector from the mean of the foot joints (names with
    foot, toe, ankle, heel, paw or hoof) to the hips is normalised; the mean of
    these unit vectors is snapped to the nearest signed axis. Without foot
    names, the "feet" are the leaf ends of the hips' child subtrees other than
    the largest one (the largest is the spine with arms and head; the others
    are legs, and a tail, which hangs below the hips too). This cue was
    chosen because it holds for bipeds, quadrupeds and birds alike, in the
    frames even when the rest pose is not upright (Rokoko's rest pose lies
    along X, the chicken's is flat, Bandai's spine and legs point along +-X):
    its mean unit vector has a component of 0.88-1.00 along the true up axis
    on all nine shared clips, the dancing one (crouches, kicks) being lowest.
    Rejected alternatives: the axis of largest per-frame extent picks Z for
    Bandai's walk (the static ground root 500 units from the walking body)
    and X for the elephant (a quadruped is longer than tall); the rest pose's
    own feet-to-hips direction is +-X for the Rokoko, Bandai and chicken
    rest poses. Frames are sampled (at most :data:`MAX_SAMPLES`, evenly, first
    and last included) since a direction needs no more, and full forward
    kinematics of a 4511-frame clip alone takes 60 ms. Without feet (a
    single joint, a single chain) or when fewer than half the sampled frames
    agree with the snapped axis, up falls back to +Y.

Reference pose: the rest pose if it is upright, else the first standing frame
    The rest pose is the natural reference (CMU's T-pose) when it is a real
    standing pose: its extent along up is at least 0.6 of the median per-frame
    extent along up, and its hips stand above its feet by at least half of the
    median per-frame hips-above-feet height. Both are measured on the body
    (see below): Bandai's rest pose, lying along X with the feet level with
    the hips, fails both; measured with its ground helper root it would pass
    the first (98 of the frames' 136), and the second also catches a rest
    pose that is tall without standing. Otherwise the reference is the first
    sampled frame in which the character stands: hips above feet (or,
    without feet, the extent along up) at least 0.9 of its 95th percentile
    over the clip. The first such frame rather than a median one, because
    retargeting aligns the start of the clip and a clip may turn later;
    standing rather than simply the first frame, because a clip may start in
    a crouch, which would understate the height.

Facing: left x up, from the names of the limb roots
    ``left`` is the mean, over joints paired by name (``LeftUpLeg`` with
    ``RightUpLeg``, ``Bip01_L_Thigh`` with ``Bip01_R_Thigh``), of the left
    joint minus the right joint in the reference pose, projected onto the
    horizontal plane; ``forward = left x up``. Side names are the most
    reliable facing cue a clip has: they are how the artist labelled the
    character. Only the limb roots are used, the side joints whose parent is
    a centre joint (thighs, clavicles, wing roots, ears), since their
    positions are fixed to the trunk; where a limb root sits on its parent
    (CMU's zero-offset ``LHipJoint`` and ``LeftShoulder``) its children stand
    in. Using every pair instead turned Bandai's walk 27 degrees off its
    travel (a stride puts one foot far ahead of the other, arms swing) and
    the chicken 54 degrees off its beak (its toes splay); with limb roots
    they are 6 and 0.1 degrees off. Without pairs, the mean of all
    left-named joints minus that of the right-named ones. Fallbacks: the
    hips' horizontal travel from the first to the last frame, if it exceeds
    half the height (a walk goes forward); else clip +Z (clip -Y when up is
    +-Z, since +Z is then vertical; -Y is the front in Blender's Z-up
    convention). When the
    sampled frames, on average, face more than 45 degrees away from the
    reference pose (the root turns the character), ``facing_source`` says
    so; forward still follows the reference pose, which is what a retargeter
    maps onto the target's bind pose.

Height, hips height and ground are measured along up in the reference pose,
over the joints and end sites of the body: the hips and everything below
them. Helper joints above the hips are left out (Bandai's ``joint_Root`` lies
at the world origin, on the floor, and never moves).
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass

import numpy as np

from usdrig.io.clip import Motion, Skeleton
from usdrig.motion.kinematics import rest_world_positions, world_positions

__all__ = [
    "MAX_SAMPLES",
    "MotionFrame",
    "joint_side",
    "motion_frame",
    "reference_positions",
]

MAX_SAMPLES = 256
"""Frames sampled (evenly, first and last included) for the clip statistics."""

# Thresholds of the heuristics (see the module docstring for the reasons).
_REST_EXTENT_RATIO = 0.6  # rest extent along up / median frame extent
_REST_HIPS_RATIO = 0.5  # rest hips-above-feet / median frame hips-above-feet
_STANDING_RATIO = 0.9  # a standing frame: hips-above-feet / its 95th percentile
_UP_AGREEMENT = 0.5  # share of sampled frames that must agree with the up axis
_TRAVEL_RATIO = 0.5  # root travel / height needed for facing from travel
_LEFT_MIN_RATIO = 0.02  # horizontal left-right vector / height needed for facing

_AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}
_FOOT = re.compile(r"foot|toe|ankle|(?<!w)heel|(?<!s)paw|hoof", re.IGNORECASE)
_SEPARATORS = re.compile(r"[\s_.\-]+")
_CAMEL = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+")
_SIDE_WORDS = {
    **dict.fromkeys(("l", "left", "lf", "lft"), "L"),
    **dict.fromkeys(("r", "right", "rt", "rgt"), "R"),
}
# Words that may follow a one-letter side prefix glued to them: CMU's ASF names
# (lhipjoint, rfemur, ltibia, lclavicle, rhumerus, lradius, rwrist...) and the
# like. "ear" is left out on purpose: "rear" is a word.
_LIMB_WORDS = (
    "hip",
    "femur",
    "tibia",
    "thigh",
    "upleg",
    "leg",
    "knee",
    "shin",
    "calf",
    "ankle",
    "foot",
    "heel",
    "toe",
    "clavicle",
    "collar",
    "shoulder",
    "humerus",
    "uparm",
    "upperarm",
    "arm",
    "forearm",
    "lowarm",
    "elbow",
    "radius",
    "ulna",
    "wrist",
    "hand",
    "finger",
    "thumb",
    "index",
    "middle",
    "ring",
    "pinky",
    "eye",
)
_PREFIXED = re.compile(r"([lr])(?:" + "|".join(_LIMB_WORDS) + r")", re.IGNORECASE)


@dataclass(frozen=True, eq=False)
class MotionFrame:
    """A clip's canonical frame and size, all lengths in clip units.

    Attributes
    ----------
    rotation : (3, 3) float64
        Proper rotation (det +1) taking clip coordinates to canonical ones,
        column vectors: ``v_canon = rotation @ v_clip``. Maps the clip's up to
        +Y, its forward to +Z and the character's left to +X.
    up_axis : str
        The clip's up axis, ``"X"``, ``"Y"``, ``"Z"`` or with a ``"-"`` sign.
    up_source : str
        ``"given"``, ``"detected: <reason>"`` or ``"default: <reason>"``.
    forward : (3,) float64
        Unit forward direction of the character in clip coordinates
        (horizontal: perpendicular to up).
    facing_source : str
        How forward was found: ``"names: ..."``, ``"root travel: ..."`` or
        ``"default: ..."``.
    reference_frame : int
        -1 when the rest pose (zero rotations, offsets only) is upright and
        is the reference pose; else the index of the frame used.
    height : float
        Extent along up of the reference pose, over the joints and end sites
        of the body (the hips and their descendants).
    hip_height : float
        Height of the hips joint (:attr:`hips`) above the lowest joint or end
        site of the body in the reference pose.
    ground : float
        Lowest point of the body along up in the reference pose:
        ``min(p @ up)`` over its joints and end sites, with ``up`` the signed
        unit up axis (so for ``"-Y"`` it is ``min(-y)``).
    hips : int
        Index of the joint used as hips / root: the first joint below the
        root with more than one child (see the module docstring).
    """

    rotation: np.ndarray
    up_axis: str
    up_source: str
    forward: np.ndarray
    facing_source: str
    reference_frame: int
    height: float
    hip_height: float
    ground: float
    hips: int = 0

    @property
    def up(self) -> np.ndarray:
        """(3,) float64 unit up vector in clip coordinates."""
        return _axis_vector(self.up_axis)


# --------------------------------------------------------------------------- names


def _tokens(name: str) -> list[str]:
    """Words of a joint name: namespace dropped, split at separators and camel case."""
    base = re.split(r"[:|]", name)[-1]
    out: list[str] = []
    for part in _SEPARATORS.split(base):
        out.extend(_CAMEL.findall(part))
    return out


def _side_and_key(name: str) -> tuple[str | None, str]:
    """Side of a joint name and its side-free key (equal for the two joints of a pair)."""
    toks = _tokens(name)
    low = [t.lower() for t in toks]
    # 1. A word that is a side by itself: Left, L, Rt ("LeftArm", "Bip01 L Thigh", "Hand_L").
    hits = [(i, _SIDE_WORDS[t], len(t)) for i, t in enumerate(low) if t in _SIDE_WORDS]
    if not hits:
        # 2. A word starting with left/right: "leftarm", "rightupleg".
        hits = [
            (i, "L" if t.startswith("left") else "R", 4 if t.startswith("left") else 5)
            for i, t in enumerate(low)
            if t.startswith(("left", "right"))
        ]
    if not hits:
        # 3. A one-letter prefix glued to a limb word: "lhipjoint", "rfemur".
        hits = [(i, t[0].upper(), 1) for i, t in enumerate(low) if _PREFIXED.match(t)]
    for i, _, n in hits:  # the key: the name with its side word replaced by "*"
        low[i] = "*" + low[i][n:]
    sides = {s for _, s, _ in hits}
    key = " ".join(low)
    return (sides.pop() if len(sides) == 1 else None), key


def joint_side(name: str) -> str | None:
    """The side of the body a joint name says it is on.

    Recognised: ``Left*`` / ``Right*`` in any case and after a namespace
    (``mixamorig:LeftArm``), ``*_L`` / ``*_R``, ``*.L``, side words between
    separators (``Bip01 L Thigh``, ``Bip01_L_Thigh``, ``BN_Ear_L_01``,
    ``l_hip``), camel case (``HandL``, ``LThumb``, ``LHipJoint``), a one-letter
    prefix glued to a limb word (``lhipjoint``, ``rfemur``), and the short
    forms ``Lf`` / ``Lft`` / ``Rt`` / ``Rgt``.

    Parameters
    ----------
    name : str
        Joint name.

    Returns
    -------
    str or None
        ``"L"``, ``"R"``, or None for a centre joint, an unrecognised name or
        a name that says both.
    """
    return _side_and_key(name)[0]


def _side_pairs(names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Left and right joints of a skeleton.

    Returns
    -------
    pair_left, pair_right : (P,) int64
        Joints paired by name (``LeftArm`` with ``RightArm``), same position
        in both, in the left joints' order.
    left, right : (A,), (B,) int64
        Every left-named and every right-named joint.
    """
    left: list[int] = []
    right: list[int] = []
    left_keys: dict[str, int] = {}
    right_keys: dict[str, int] = {}
    for j, n in enumerate(names):
        side, key = _side_and_key(n)
        if side == "L":
            left.append(j)
            left_keys.setdefault(key, j)
        elif side == "R":
            right.append(j)
            right_keys.setdefault(key, j)
    common = [k for k in left_keys if k in right_keys]
    return (
        np.asarray([left_keys[k] for k in common], np.int64),
        np.asarray([right_keys[k] for k in common], np.int64),
        np.asarray(left, np.int64),
        np.asarray(right, np.int64),
    )


def _limb_root_pairs(
    sk: Skeleton,
    pair_l: np.ndarray,
    pair_r: np.ndarray,
    sided: np.ndarray,
    ref: np.ndarray,
    min_sep: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The pairs where the limbs leave the trunk: hips/thighs, clavicles, ears.

    A limb root is a side joint whose parent is a centre joint, so its position
    is fixed to the trunk; hands and feet swing (a stride puts one foot half a
    metre in front of the other) and would turn the left-right vector. A limb
    root at its parent's position (CMU's ``LHipJoint``, ``LeftShoulder`` have
    zero offsets) says nothing, so its children stand in for it.

    Parameters
    ----------
    sk : Skeleton
    pair_l, pair_r : (P,) int64
        Joints paired by name.
    sided : (S,) int64
        Every joint with a side name, paired or not.
    ref : (J, 3) float64
        Reference pose.
    min_sep : float
        Distance below which the two joints of a pair count as one point.

    Returns
    -------
    (Q,) int64, (Q,) int64
        The selected pairs; all pairs when none is a limb root.
    """
    side = np.zeros(sk.n_joints, bool)
    side[sided] = True
    parents = sk.parents
    side_parent = np.zeros(sk.n_joints, bool)
    has_parent = parents >= 0
    side_parent[has_parent] = side[parents[has_parent]]
    sep = np.linalg.norm(ref[pair_l] - ref[pair_r], axis=1)
    roots = ~side_parent[pair_l]
    useful = roots & (sep > min_sep)
    flat_roots = pair_l[roots & ~useful]
    stand_in = np.isin(parents[pair_l], flat_roots) & (sep > min_sep)
    keep = useful | stand_in
    if not keep.any():
        return pair_l, pair_r
    return pair_l[keep], pair_r[keep]


# --------------------------------------------------------------------------- structure


def _hips_joint(sk: Skeleton) -> int:
    """The first joint from the largest root down that has more than one child.

    A skeleton that never branches (a single chain) has no pelvis: its root is
    returned.
    """
    j = sk.n_joints
    parents = sk.parents
    n_children = np.bincount(parents[parents >= 0], minlength=j)
    size = np.ones(j, np.int64)
    for k in range(j - 1, 0, -1):  # children after parents: accumulate upward
        if parents[k] >= 0:
            size[parents[k]] += size[k]
    roots = sk.roots
    h = int(roots[np.argmax(size[roots])])
    first_child = np.full(j, -1, np.int64)
    for k in range(j - 1, -1, -1):
        if parents[k] >= 0:
            first_child[parents[k]] = k
    root = h
    while n_children[h] == 1:
        h = int(first_child[h])
    return h if n_children[h] > 1 else root


def _body_points(sk: Skeleton, hips: int) -> np.ndarray:
    """Points (indices into joints + end sites) of the body: the hips and everything below.

    Excludes helper joints above the hips (Bandai's ``joint_Root`` stays at the
    world origin while the body walks away) and other roots of a forest.
    """
    j = sk.n_joints
    inside = np.zeros(j, bool)
    inside[hips] = True
    for k in range(hips + 1, j):  # parents first: one pass
        p = sk.parents[k]
        inside[k] = p >= 0 and inside[p]
    return np.concatenate([np.flatnonzero(inside), j + np.flatnonzero(inside[sk.end_site_parents])])


def _leg_leaves(sk: Skeleton, hips: int) -> np.ndarray:
    """Leaf points (indices into joints + end sites) of the hips' subtrees but the largest.

    The largest subtree below the hips is taken to be the spine (with arms and
    head); the leaves of the others are the feet (and a tail's tip). No cue
    (empty) when no subtree is strictly the largest or fewer than two leaves
    remain: a toy skeleton with two equal branches has no telling structure.
    """
    j = sk.n_joints
    parents = sk.parents
    branch = np.full(j, -1, np.int64)
    for k in range(j):
        p = parents[k]
        if p == hips:
            branch[k] = k
        elif p >= 0:
            branch[k] = branch[p]
    tops = np.flatnonzero(parents == hips)
    if len(tops) < 2:
        return np.zeros(0, np.int64)
    sizes = np.array([np.count_nonzero(branch == t) for t in tops])
    if np.count_nonzero(sizes == sizes.max()) > 1:
        return np.zeros(0, np.int64)
    spine = tops[np.argmax(sizes)]
    has_child = np.zeros(j, bool)
    has_child[parents[parents >= 0]] = True
    has_end = np.zeros(j, bool)
    has_end[sk.end_site_parents] = True
    leaf_joints = np.flatnonzero(~has_child & ~has_end)
    ends = np.arange(len(sk.end_site_parents))
    points = np.concatenate([leaf_joints, j + ends])
    point_branch = np.concatenate([branch[leaf_joints], branch[sk.end_site_parents]])
    legs = points[(point_branch >= 0) & (point_branch != spine)]
    return legs if len(legs) >= 2 else np.zeros(0, np.int64)


def _feet(sk: Skeleton, hips: int) -> tuple[np.ndarray, str]:
    """Foot points (indices into joints + end sites) and how they were found."""
    named = np.asarray(
        [k for k, n in enumerate(sk.names) if k != hips and _FOOT.search(n)], np.int64
    )
    if len(named):
        return named, f"{len(named)} foot-named joints"
    legs = _leg_leaves(sk, hips)
    if len(legs):
        return legs, f"{len(legs)} leg leaf ends (no foot names)"
    return legs, ""


# --------------------------------------------------------------------------- axes


def _parse_up(up_axis: str) -> str | None:
    """Normalised signed axis name ("Y", "-Z"), or None for "auto"."""
    if not isinstance(up_axis, str):
        raise ValueError(f"up_axis must be a string such as 'auto', 'Y' or '-Z', got {up_axis!r}")
    s = up_axis.strip().upper()
    if s == "AUTO":
        return None
    m = re.fullmatch(r"([+-]?)([XYZ])", s)
    if not m:
        raise ValueError(
            f"up_axis must be 'auto' or an axis X, Y or Z with an optional sign "
            f"(e.g. 'Y', '+Z', '-Y'); got {up_axis!r}"
        )
    return ("-" if m.group(1) == "-" else "") + m.group(2)


def _axis_vector(name: str) -> np.ndarray:
    v = np.zeros(3)
    v[_AXIS_INDEX[name[-1]]] = -1.0 if name.startswith("-") else 1.0
    return v


def _axis_name(index: int, sign: float) -> str:
    return ("-" if sign < 0 else "") + "XYZ"[index]


def _detect_up(pos: np.ndarray, hips: int, feet: np.ndarray, how: str) -> tuple[str | None, str]:
    """Snap the mean feet-to-hips unit vector of the sampled poses (S, P, 3) to an axis."""
    if not len(feet):
        return None, "default: no feet found (no foot names, no leg branches below the hips)"
    d = pos[:, hips] - pos[:, feet].mean(axis=1)  # (S, 3)
    n = np.linalg.norm(d, axis=1)
    ok = n > 1e-9 * max(float(np.ptp(pos)), 1e-300)
    if not ok.any():
        return None, "default: feet coincide with the hips"
    u = d[ok] / n[ok, None]
    mean = u.mean(axis=0)
    ax = int(np.argmax(np.abs(mean)))
    sign = float(np.sign(mean[ax]))
    per_frame = np.argmax(np.abs(u), axis=1)
    agree = float(np.mean((per_frame == ax) & (np.sign(u[np.arange(len(u)), ax]) == sign)))
    name = _axis_name(ax, sign)
    if agree < _UP_AGREEMENT:
        return None, (
            f"default: feet-to-hips direction inconsistent ({name} in only {agree:.0%} of "
            f"{len(u)} sampled poses)"
        )
    return name, (
        f"detected: feet-to-hips direction ({how}) snaps to {name} in {agree:.0%} of "
        f"{len(u)} sampled poses"
    )


# --------------------------------------------------------------------------- main


def _sample_indices(n_frames: int) -> np.ndarray:
    if n_frames <= MAX_SAMPLES:
        return np.arange(n_frames)
    return np.unique(np.linspace(0, n_frames - 1, MAX_SAMPLES).round().astype(np.int64))


def frames_positions(motion: Motion, frames: np.ndarray) -> np.ndarray:
    """(S, J + E, 3) world positions (joints then end sites) of the given frames only."""
    sub = dataclasses.replace(motion, data=np.ascontiguousarray(motion.data[frames]))
    return world_positions(sub, end_sites=True)


def _default_forward(up: np.ndarray) -> tuple[np.ndarray, str]:
    if abs(up[2]) > 0.5:
        return np.array([0.0, -1.0, 0.0]), "default: clip -Y (up is Z, Blender's front)"
    return np.array([0.0, 0.0, 1.0]), "default: clip +Z"


def _horizontal(v: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Component of (..., 3) vectors perpendicular to the unit vector ``up``."""
    return v - (v @ up)[..., None] * up


def _facing(
    sk: Skeleton,
    ref: np.ndarray,
    pos: np.ndarray,
    up: np.ndarray,
    height: float,
    travel: np.ndarray | None,
) -> tuple[np.ndarray, str]:
    """Forward (3,) unit horizontal vector in clip coordinates and its source.

    ``ref`` is the reference pose (J, 3); ``pos`` the sampled poses (S, J, 3),
    used to say when the clip as a whole faces away from the reference pose.
    """
    pair_l, pair_r, left, right = _side_pairs(sk.names)
    reason = "no left/right joint names"
    scale = max(height, 1e-300)
    if len(pair_l) or (len(left) and len(right)):
        if len(pair_l):
            sided = np.concatenate([left, right])
            sel_l, sel_r = _limb_root_pairs(sk, pair_l, pair_r, sided, ref, _LEFT_MIN_RATIO * scale)
            what = f"{len(sel_l)} limb-root left/right pairs of {len(pair_l)}"
        else:
            sel_l, sel_r = left, right
            what = f"{len(left)} left- and {len(right)} right-named joints (unpaired)"

        def left_vector(p: np.ndarray) -> np.ndarray:
            return _horizontal(p[..., sel_l, :].mean(-2) - p[..., sel_r, :].mean(-2), up)

        lr_h = left_vector(ref)
        norm = float(np.linalg.norm(lr_h))
        if norm > _LEFT_MIN_RATIO * scale:
            forward = np.cross(lr_h / norm, up)
            note = ""
            if len(pos) > 1:
                # The clip's mean facing, to tell when its root turns it away
                # from the reference pose (frame left vectors, unit, averaged).
                lf = left_vector(pos)
                n = np.linalg.norm(lf, axis=1, keepdims=True)
                mean = (lf / np.maximum(n, 1e-300)).mean(axis=0)
                if np.linalg.norm(mean) > 0.5:
                    cos = float(np.clip(mean @ lr_h / (np.linalg.norm(mean) * norm), -1, 1))
                    angle = np.degrees(np.arccos(cos))
                    if angle > 45:
                        note = f"; the frames face {angle:.0f} deg away from it on average"
            return forward, f"names: {what}, forward = left x up{note}"
        reason = f"left/right joints ({what}) are not apart horizontally"
    if travel is not None and height > 0:
        t_h = _horizontal(travel, up)
        dist = float(np.linalg.norm(t_h))
        if dist > _TRAVEL_RATIO * scale and dist > 0:
            return t_h / dist, (
                f"root travel: {dist:.3g} clip units first to last frame ({reason})"
            )
        reason += f"; root travel {dist:.3g} <= {_TRAVEL_RATIO} x height"
    f, src = _default_forward(up)
    return f, f"{src} ({reason})"


def motion_frame(motion: Motion, up_axis: str = "auto") -> MotionFrame:
    """Find the rotation to the canonical frame and the size of a clip.

    Parameters
    ----------
    motion : Motion
        The clip (any number of frames, including none: the rest pose is then
        the only pose).
    up_axis : str
        ``"auto"`` to detect among +-X, +-Y, +-Z (see the module docstring),
        or the clip's up axis as ``"X"``, ``"Y"``, ``"Z"``, optionally signed
        (``"+Z"``, ``"-Y"``), any case; used as given.

    Returns
    -------
    MotionFrame

    Raises
    ------
    ValueError
        ``up_axis`` is neither ``"auto"`` nor a (signed) axis.
    """
    given = _parse_up(up_axis)
    sk = motion.skeleton
    if sk.n_joints == 0:
        raise ValueError("motion has no joints")
    hips = _hips_joint(sk)
    feet, how = _feet(sk, hips)
    rest = rest_world_positions(sk, end_sites=True)  # (P, 3)
    frames = _sample_indices(motion.n_frames)
    pos = frames_positions(motion, frames) if len(frames) else rest[None]

    if given is not None:
        up_name, up_source = given, "given"
    else:
        up_name, up_source = _detect_up(pos, hips, feet, how)
        if up_name is None:
            up_name = "Y"
    up = _axis_vector(up_name)

    # Reference pose, measured on the body only (the hips' subtree, see _body_points).
    body = _body_points(sk, hips)
    h_pos = pos @ up  # (S, P) height of every point
    extent = np.ptp(h_pos[:, body], axis=1)  # (S,)
    rest_h = rest @ up
    if len(feet):
        above = h_pos[:, hips] - h_pos[:, feet].mean(axis=1)  # (S,) hips above feet
        rest_above = float(rest_h[hips] - rest_h[feet].mean())
    if not len(frames):
        ref_index, ref = -1, rest
    else:
        upright = bool(np.ptp(rest_h[body]) >= _REST_EXTENT_RATIO * np.median(extent))
        if len(feet):
            upright &= rest_above > 0 and rest_above >= _REST_HIPS_RATIO * np.median(above)
        if upright:
            ref_index, ref = -1, rest
        else:
            score = above if len(feet) else extent
            standing = score >= _STANDING_RATIO * np.percentile(score, 95)
            k = int(np.argmax(standing))  # the first standing sample (one always is)
            ref_index, ref = int(frames[k]), pos[k]

    ref_h = ref[body] @ up
    ground = float(ref_h.min())
    height = float(ref_h.max() - ground)
    hip_height = float(ref[hips] @ up - ground)

    travel = pos[-1, hips] - pos[0, hips] if len(frames) > 1 else None
    j = sk.n_joints
    forward, facing_source = _facing(sk, ref[:j], pos[:, :j], up, height, travel)
    left = np.cross(up, forward)
    rotation = np.stack([left, up, forward])
    rotation.setflags(write=False)
    forward.setflags(write=False)
    return MotionFrame(
        rotation=rotation,
        up_axis=up_name,
        up_source=up_source,
        forward=forward,
        facing_source=facing_source,
        reference_frame=ref_index,
        height=height,
        hip_height=hip_height,
        ground=ground,
        hips=hips,
    )


def reference_positions(motion: Motion, frame: MotionFrame) -> np.ndarray:
    """Joint positions of the reference pose, rotated into canonical coordinates.

    Parameters
    ----------
    motion : Motion
        The clip ``frame`` was computed for.
    frame : MotionFrame
        From :func:`motion_frame`.

    Returns
    -------
    (J, 3) float64
        ``rotation @ p`` for every joint position ``p`` of the reference pose
        (the rest pose, or frame ``frame.reference_frame``): rotated only, not
        scaled and not translated, in clip units.
    """
    if frame.reference_frame < 0:
        p = rest_world_positions(motion.skeleton)
    else:
        one = frames_positions(motion, np.array([frame.reference_frame]))
        p = one[0, : motion.skeleton.n_joints]
    return p @ frame.rotation.T
