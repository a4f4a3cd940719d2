"""Map a clip onto a rig and retarget it: the steps after rigging (method 5 and 6).

:func:`animate` takes the rigging stages' products (:class:`~usdrig.rig.build.RigResult`)
and a clip, puts both in the canonical frame, maps the rig's joints onto the
clip's (:mod:`usdrig.motion.mapping`), optionally applies a mapping file, and
retargets the clip (:mod:`usdrig.motion.retarget`).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, replace

import numpy as np

from usdrig import tolerances
from usdrig.errors import InputError
from usdrig.io.clip import Motion
from usdrig.motion.frame import MotionFrame, motion_frame
from usdrig.motion.mapping import JointMapping, branches, map_skeletons, tree_centralities
from usdrig.motion.mapping_file import apply_overrides, read_mapping_file
from usdrig.motion.retarget import RetargetResult, retarget
from usdrig.motion.trees import (
    RigFrame,
    default_facing,
    motion_map_tree,
    motion_subtree,
    rig_frame,
    rig_map_tree,
)
from usdrig.rig.build import RigResult, joining_subtree, reroot
from usdrig.rig.rigged import Rig


@dataclass(frozen=True)
class Animated:
    """A clip mapped onto a rig and retargeted."""

    rig: Rig  # the rig the clip drives (re-rooted for the clip, see reroot)
    mapping: JointMapping
    motion_frame: MotionFrame
    rig_frame: RigFrame
    retargeted: RetargetResult
    motion_joints: np.ndarray  # (N,) the clip joints the mapping uses
    mapping_pose: int = -1  # the clip pose the mapping compared positions in (-1: rest)
    warnings: tuple[str, ...] = ()
    timings: dict = field(default_factory=dict)
    # Per rig joint, the joint-limit rule it took (a JOINT_LIMIT_MODES value).
    limit_modes: tuple[str, ...] = ()


def mapping_root(
    rig: Rig,
    areas: np.ndarray,
    positions: np.ndarray,
    hips: np.ndarray,
    grounded: np.ndarray | None = None,
    sides: np.ndarray | None = None,
) -> int:
    """The joint the mapping roots the rig at: where the legs meet, near the clip's hips.

    The rig's own root is the contact-graph node of highest betweenness (the
    paper's choice), which on a toy with a big many-part head is the head; the
    animation skeleton is rooted at its hips. Hips are where the legs meet:
    with *grounded* (the joints whose parts reach the ground, the feet), the
    candidates are the joints of the smallest subtree joining every grounded
    joint (a biped's path from foot to foot; a one-part body and legs alone).
    Without grounded joints (a floating robot), they are the joint tree's
    central joints (tree betweenness at least half the highest): the tree's
    centre alone was a shoulder part on BrainStem. The candidate nearest the
    clip's hips (both skeletons at unit height, ground at 0, centred) roots
    the mapping, among those on the mirror plane when *sides* puts any there:
    a clip's hips are on its plane, and BrainStem's right thigh with half its
    hips, nearest the dance's hips, had rooted it as the hips (the thigh then
    moved as the hips, not as a leg). Ties: larger area, lower index.

    Parameters
    ----------
    positions : (K, 3) the rig's joint pivots, unit height (``rig_map_tree``)
    hips : (3,) the clip's hips, the same way (``motion_map_tree``)
    grounded : (K,) bool, the joints that reach the ground (``MapTree.grounded``)
    sides : (K,) the side of the mirror plane of each joint (``MapTree.sides``)
    """
    area = np.bincount(rig.component_joint, weights=areas, minlength=rig.n_joints)
    if grounded is not None and grounded.any():
        central = joining_subtree(rig.joint_parents, np.flatnonzero(grounded))
    else:
        _deg, bet = tree_centralities(rig.joint_parents)
        central = (
            np.flatnonzero(bet >= 0.5 * bet.max()) if bet.max() > 0 else np.arange(rig.n_joints)
        )
    if sides is not None and np.any(sides[central] == 0):
        central = central[sides[central] == 0]
    dist = np.linalg.norm(positions[central] - hips, axis=1)
    order = np.lexsort((central, -area[central], np.round(dist, 9)))
    return int(central[order[0]])


def low_resolution_tree(rig: Rig, low_labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The low-resolution tree as a quotient of the joint tree.

    Returns ``low_of_joint`` (K,) and ``low_parents`` (L,): low-resolution nodes
    are numbered in order of their first joint (parents first), and a node's
    parent is the node of its first joint's parent joint.
    """
    k = rig.n_joints
    label_of_joint = np.full(k, -1, np.int64)
    label_of_joint[rig.component_joint] = low_labels
    low_of_joint = np.empty(k, np.int64)
    number: dict[int, int] = {}
    parents: list[int] = []
    for j in range(k):
        lab = int(label_of_joint[j])
        if lab not in number:
            number[lab] = len(number)
            p = int(rig.joint_parents[j])
            parents.append(int(low_of_joint[p]) if p >= 0 else -1)
        low_of_joint[j] = number[lab]
    return low_of_joint, np.array(parents, np.int64)


def animate(
    details: RigResult,
    motion: Motion,
    *,
    motion_up_axis: str = "auto",
    root_motion: str = "full",
    joint_limits: str = "geometry",
    mapping_file: str | os.PathLike[str] | None = None,
    facing: str = "auto",
) -> Animated:
    """Map *motion* onto the rig of *details* and retarget it.

    *facing*: which way the model's front faces, a signed axis of its file, or
    "auto" (:func:`usdrig.core.facing.model_facing`: the file's convention
    unless its mirror plane says it faces along another axis).

    Raises
    ------
    InputError
        The clip has no frames; a bad mapping file; *facing* is the model's up axis.
    """
    if motion.n_frames == 0:
        raise InputError(
            "the clip has no frames, nothing to retarget",
            file=motion.file or None,
            hint="use a clip with at least one frame",
        )
    t: dict[str, float] = {}
    t0 = time.perf_counter()
    areas, centroids = details.samples.area, details.samples.centroid
    try:
        frame = motion_frame(motion, motion_up_axis)
    except ValueError as exc:
        raise InputError(str(exc), file=motion.file or None, hint="use Y or Z") from exc
    joints = motion_subtree(motion, frame.hips)
    try:
        first = rig_frame(details.rig, centroids, areas, facing=facing)
    except ValueError as exc:
        raise InputError(
            str(exc),
            file=details.rig.model.scene.file or None,
            hint="give a horizontal axis of the model, or auto",
        ) from exc
    as_rigged = rig_map_tree(details.rig, first, root_on_plane=False)
    hips = motion_map_tree(motion, frame, joints).positions[0]
    root = mapping_root(
        details.rig, areas, as_rigged.positions, hips, as_rigged.grounded, as_rigged.sides
    )
    rig = reroot(details.rig, root, areas, centroids)
    rf = rig_frame(
        rig,
        centroids,
        areas,
        details.samples,
        details.graph.epsilon_abs,
        facing=first.facing,
    )
    rf = replace(rf, facing_source=first.facing_source)
    target = rig_map_tree(rig, rf)
    low_of_joint, low_parents = low_resolution_tree(rig, details.low.labels)
    comps = [np.flatnonzero(rig.component_joint == j) for j in range(rig.n_joints)]
    # The mapping compares positions, so the clip's pose matters: its rest pose
    # can splay the legs (CMU's) where a toy has its arms. Candidates: the
    # reference pose and MAPPING_POSES frames evenly spread over the clip; the
    # pose whose best branch costs sum lowest (the clip pose most like the
    # model's) wins, ties to the earlier.
    per_joint: dict[str, str] = {}
    best = None
    f = motion.n_frames
    poses = [frame.reference_frame] + [
        (f - 1) * k // max(tolerances.MAPPING_POSES - 1, 1) for k in range(tolerances.MAPPING_POSES)
    ]
    for pose in dict.fromkeys(poses):
        source = motion_map_tree(motion, replace(frame, reference_frame=pose), joints, frame)
        candidate = map_skeletons(target, low_of_joint, low_parents, comps, source)
        total = sum(b.cost for b in candidate.branches)
        if best is None or total < best[0] - 1e-9:
            best = (total, pose, candidate, source)
    _total, mapping_pose, mapping, source = best
    warnings: list[str] = []
    if first.facing_source not in ("given", "convention"):
        warnings.append(
            f"the model is taken to face {first.facing} (from its {first.facing_source}), "
            f"not its format's {default_facing(details.rig.model.scene.up_axis)}; "
            "pass --facing to choose"
        )
    if len(motion.skeleton.roots) > 1:
        warnings.append(
            f"{motion.file}: the clip has {len(motion.skeleton.roots)} root joints; "
            f"only the tree of its hips ({len(joints)} of {motion.skeleton.n_joints} joints) "
            "drives the rig"
        )
    if mapping_file is not None:
        from_file = read_mapping_file(mapping_file, target.names, source.names)
        chosen = {b.rig_leaf: b.motion_leaf for b in mapping.branches}
        edits = {r: m for r, m in from_file.limbs.items() if m and chosen.get(r) != m}
        # An edit names a rig branch and a clip branch by their leaf joints.
        rig_leaves = {target.names[int(b[-1])] for b in branches(target.parents)}
        clip_leaves = {source.names[int(b[-1])] for b in branches(source.parents)}
        for r, m in edits.items():
            bad = r if r not in rig_leaves else m if m not in clip_leaves else None
            if bad is not None:
                whose = "the rig" if bad == r else "the clip's tree"
                raise InputError(
                    f"limb {r!r} cannot follow {m!r}: {bad!r} is not a leaf joint of {whose}",
                    file=mapping_file,
                    where='"limbs"',
                    hint="use a motion_leaf from the limb's alternatives",
                )
        left: frozenset[str] = frozenset()
        if edits:
            # A limb edited to one of its alternatives: map it onto that clip
            # branch. Joint lines still as the tool wrote them do not undo it.
            before = dict(zip(mapping.rig_joints, mapping.source_names, strict=True))
            mapping = map_skeletons(target, low_of_joint, low_parents, comps, source, forced=edits)
            after = dict(zip(mapping.rig_joints, mapping.source_names, strict=True))
            left = frozenset(
                r for r, s in from_file.joints.items() if s == before[r] and after[r] != s
            )
        mapping = apply_overrides(mapping, from_file.joints, left)
        per_joint = from_file.joint_limits
        warnings.extend(f"{os.fspath(mapping_file)}: {n}" for n in mapping.notes)
    t["mapping"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    # Each joint's rule: the mapping file's, else joint_limits. The meeting pairs
    # carry the parent's normals (lifting off opens them); "meeting-points" drops
    # them (the two points drifting apart opens them).
    modes = tuple(per_joint.get(n, joint_limits) for n in target.names)
    rf = replace(
        rf,
        meeting=tuple(
            replace(mp, normal=None) if mp is not None and m == "meeting-points" else mp
            for mp, m in zip(rf.meeting, modes, strict=True)
        ),
    )
    result = retarget(
        rig,
        rf,
        motion,
        frame,
        mapping,
        joints,
        root_motion=root_motion,
        joint_limits=joint_limits,
        limited=[m != "none" for m in modes],
    )
    t["retarget"] = time.perf_counter() - t0
    return Animated(
        rig, mapping, frame, rf, result, joints, mapping_pose, tuple(warnings), t, modes
    )
