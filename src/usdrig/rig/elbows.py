"""Elbows inside one-part arms.

Many characters are built of parts but model each arm, from the shoulder to
the fingertips, as one rigid mesh: the Quaternius platformer character, the
KayKit adventurers, and the modular women once their arms are cut out of the
torso (:mod:`usdrig.rig.limbs`). Bound to one joint, such an arm swings whole
from the shoulder and never bends, where the clip's arm bends at its elbow.
Their artists gave every one of those arms an elbow (upper and lower arm
joints); the Kenney toys' block arms they gave none.

What tells the two apart is the arm's shape. Measured on the arm parts of the
17 shared characters (``benchmarks/limb_survey.py``: the longest principal
extent of the part's vertices over the second longest), the arms their
artists bend measure 2.28 (the Quaternius character), 2.92 to 3.30 (KayKit),
3.55 and 3.96 (the modular women); the block arms 2.07 (the Kenney mini) and
1.62 (the Kenney platformer character), the Kenney minis' three-part arms
1.19. An arm at least ``ELBOW_MIN_ELONGATION`` times longer than it is thick
gets an elbow.

Where: at ``ELBOW_AT`` of the part's length along its longest axis, from its
shoulder's end (the end its joint's pivot, where it meets the trunk, lies
towards). 0.42 is where the elbow falls on the line from
shoulder to fingertip in Drillis and Contini's segment proportions (upper arm
0.186 of the height, forearm 0.146, hand 0.108, as Winter's *Biomechanics
and Motor Control of Human Movement* gives them in its chapter on
anthropometry). A separately modelled arm
starts at its shoulder inside the body, and the artists' elbow joints sit at
0.41 to 0.44 of those parts (the Quaternius character and the KayKit arms);
an arm cut out of a torso starts where it leaves the trunk, outside the
anatomical shoulder, and their artists' elbows sit at 0.25 to 0.30 of it.

Which parts: the largest part of a limb's first joint (a joint off the mirror
plane whose parent holds a part on it) among those that touch the parent,
when its joint's subtree does not reach the ground (legs keep the knees their
parts give them), its longest axis, from the joint's pivot out, does not
rise within 30 degrees of straight up (an arm at rest spreads sideways or
hangs; a part rising from the trunk is an antenna or a horn) and is within
45 degrees of the plane of the mirror and up axes (a part reaching forward
is a gun barrel), and both pieces are at least ``LOW_RES_MIN_LENGTH`` of the
diagonal long (the smallest cluster the low-resolution graph keeps; its
area floor, 2 % of the surface, would refuse a toy's upper arm under a big
helmet: 1.2 % on the KayKit Knight). A symmetric body has two arms: arms
are cut only when one is found on each side of the plane.

The cut needs the rig's tree (which joints are limbs, where they meet their
parents), so :func:`usdrig.rig.build.rig_model` rigs twice when it finds one.
The second rig keeps each forearm apart from its upper arm, and each cut-out
limb apart from the rest of its part, as the first did. What touches the arm
joins either piece by the usual tests: a shield strapped along the forearm
joins the forearm, as a strapped shield turns with it (the KayKit Knight's
and Barbarian's; their artists hang them from the hand, which no part of its
own separates here). Kept apart from every other part instead, the forearm
had left the shield to the upper arm and hung from it by the wrist (tried:
the Knight's forearm then pivoted 0.74 of the way out).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usdrig import tolerances
from usdrig.core.shape import principal_extents
from usdrig.rig.components import Model
from usdrig.rig.contact import CONTACT, ContactGraph
from usdrig.rig.limbs import cut_out
from usdrig.rig.rigged import Rig, grounded_joints, subtree_mask
from usdrig.rig.sampling import Samples
from usdrig.rig.symmetry import CENTRE, sides_twins_and_plane

__all__ = ["ELBOW_AT", "ELBOW_MIN_ELONGATION", "ElbowSplit", "find_elbows", "limb_first_parts"]

# Drillis and Contini (as Winter gives them): shoulder to elbow 0.186 of the
# height, shoulder to fingertip 0.186 + 0.146 + 0.108 = 0.440: 0.42.
ELBOW_AT: float = 0.42
# Ours: between the block arms' 2.07 and the bent arms' 2.28 (module docstring).
ELBOW_MIN_ELONGATION: float = 2.2
# Ours: an arm, from its shoulder out, does not rise within 30 degrees of
# straight up (cos above 0.87: an antenna, a horn), and its axis is at most 45
# degrees from the plane of the mirror axis and the up axis (|cos| with the
# facing axis at most 0.71: a part reaching forward is a gun barrel).
ELBOW_MAX_RISE: float = 0.866
ELBOW_MAX_FACING: float = 0.7071
# An arm part continued along its axis by a joint of its own that reaches at
# least this share of the part's length beyond its far end already bends
# there: it is an upper arm, its forearm a part of its own. Forearm and hand
# are 1.37 upper arms long, a hand 0.33 of the shoulder-to-wrist (Drillis and
# Contini, as above); 2/3 lies between. "Along" is its own parts' longest
# axis within 25 degrees of the arm's (cos 0.9): the KayKit weapons held in
# the fist, 0.18 to 0.60 of the arm beyond its end, lie at 81 to 89 degrees.
ELBOW_CONTINUED: float = 2.0 / 3.0
ELBOW_CONTINUED_COS: float = 0.9
# The triangles the elbow cuts across, the median of them, reach at most this
# share of the arm's length along it: the writer keeps each seam point on one
# side, so the triangles across the cut stretch as the elbow bends. A box arm
# of twelve triangles, each long face two triangles from shoulder to hand
# (1.0: the Kenney blocky character's, the zoo's), has no elbow to bend at and
# bent as a fan of spikes. The five shared models whose arms bend measure
# 0.046 (the KayKit Knight), 0.083 to 0.09 (the Quaternius character, the
# Soldier, the Barbarian) and 0.243 (Medieval's sleeve); half the arm lies
# between them and the box.
ELBOW_MAX_SEAM: float = 0.5


@dataclass(frozen=True)
class ElbowSplit:
    """A model whose one-part arms are cut at the elbow."""

    model: Model
    apart: np.ndarray  # (C',) collapse apart codes: an arm's upper piece 2h, its forearm 2h + 1
    source: np.ndarray  # (C',) the rigged model's component each component came from
    rest: np.ndarray  # (C,) the component that is what is left of each rigged model's component
    arms: tuple[tuple[int, int], ...]  # (rigged model's arm component, its forearm component)


def limb_first_parts(
    rig: Rig, samples: Samples, graph: ContactGraph
) -> tuple[list[tuple[int, int]], int, float]:
    """Each limb's first joint and the part it leaves the trunk by.

    A limb's first joint is a joint off the mirror plane (none of its parts on
    it) whose parent holds a part on the plane; its part is the largest of its
    parts that touch the parent's (contact edges; ties to the lower id).
    Returns the (joint, component) pairs in joint order and the mirror plane
    (axis, where on it; axis -1 and no pairs without a plane).
    """
    lo, hi = rig.model.scene.bbox
    diagonal = float(np.linalg.norm(hi - lo)) or 1.0
    side, _twins, axis, mid = sides_twins_and_plane(samples.centroid, samples.area, diagonal)
    if axis < 0:
        return [], -1, 0.0
    parents = rig.joint_parents
    cj = rig.component_joint
    on_plane = np.zeros(rig.n_joints, bool)
    on_plane[cj[side == CENTRE]] = True
    contact = graph.edges[graph.kind == CONTACT]
    ends = cj[contact]
    out = []
    for j in range(1, rig.n_joints):
        p = int(parents[j])
        if on_plane[j] or not on_plane[p]:
            continue
        touching = np.r_[
            contact[(ends[:, 0] == j) & (ends[:, 1] == p), 0],
            contact[(ends[:, 1] == j) & (ends[:, 0] == p), 1],
        ]
        if touching.size:
            out.append((j, int(touching[np.argmax(samples.area[touching])])))
    return out, axis, mid


def find_elbows(rig: Rig, samples: Samples, graph: ContactGraph) -> ElbowSplit | None:
    """The rig's model with its one-part arms cut at the elbow, or None (module docstring).

    *samples* and *graph* are the ones the rig was made from.
    """
    model = rig.model
    lo, hi = model.scene.bbox
    diagonal = float(np.linalg.norm(hi - lo)) or 1.0
    up = 2 if model.scene.up_axis == "Z" else 1
    if rig.n_joints < 3:
        return None
    limbs, axis, mid = limb_first_parts(rig, samples, graph)
    if axis < 0 or axis == up:
        return None
    facing = ({0, 1, 2} - {axis, up}).pop()
    parents = rig.joint_parents
    reaches_ground = grounded_joints(rig).copy()
    for j in range(rig.n_joints - 1, 0, -1):  # children after parents: fold upwards
        reaches_ground[parents[j]] |= reaches_ground[j]
    mesh = _Triangles(model.scene.points, model.scene.triangles)
    order = np.argsort(model.tri_component, kind="stable")
    starts = np.searchsorted(model.tri_component[order], np.arange(model.n_components + 1))
    min_length = tolerances.LOW_RES_MIN_LENGTH * diagonal
    found: list[tuple[int, np.ndarray, float]] = []  # (component, forearm triangles, side)
    for j, a in limbs:
        if reaches_ground[j]:
            continue
        tris = order[starts[a] : starts[a + 1]]
        arm = _arm_axis(mesh, tris, rig.joint_positions[j], up, facing)
        if arm is None or _bends_already(rig, j, arm, mesh, order, starts):
            continue
        forearm = _forearm(mesh, tris, arm)
        if forearm is None:
            continue
        upper = np.setdiff1d(tris, forearm)
        if not all(mesh.length(x) >= min_length for x in (upper, forearm)):
            continue
        found.append((a, forearm, float(np.sign(samples.centroid[a, axis] - mid))))
    if not ({s for _a, _f, s in found} >= {-1.0, 1.0}):
        return None  # a symmetric body has an arm on each side
    found.sort(key=lambda x: x[0])
    out, source, new_rest, new_piece = cut_out(model, [f for _a, f, _s in found])
    apart = np.full(out.n_components, -1, np.int64)
    arms = []
    for h, (a, _f, _s) in enumerate(found):
        apart[new_rest[a]] = 2 * h
        apart[new_piece[h]] = 2 * h + 1
        arms.append((a, int(new_piece[h])))
    return ElbowSplit(model=out, apart=apart, source=source, rest=new_rest, arms=tuple(arms))


class _Triangles:
    """The scene's triangles, read one arm part at a time (positions only: no
    weld of the whole scene, which costs more than the cut on a big model)."""

    def __init__(self, points: np.ndarray, triangles: np.ndarray) -> None:
        self.points = points
        self.triangles = triangles

    def vertices(self, tris: np.ndarray) -> np.ndarray:
        """The triangles' distinct corner positions (a seam's copies once)."""
        return np.unique(self.points[np.unique(self.triangles[tris])], axis=0)

    def centres(self, tris: np.ndarray) -> np.ndarray:
        return self.points[self.triangles[tris]].mean(axis=1)

    def length(self, tris: np.ndarray) -> float:
        """The diagonal of the triangles' bounding box."""
        if tris.size == 0:
            return 0.0
        return float(np.linalg.norm(np.ptp(self.vertices(tris), axis=0)))


@dataclass(frozen=True)
class _Axis:
    """An arm part's long axis, from its shoulder out."""

    along: np.ndarray  # (3,) unit
    mean: np.ndarray  # (3,) the part's vertex mean
    start: float  # where the part starts along the axis (relative to mean)
    length: float  # the part's extent along the axis


def _arm_axis(
    mesh: _Triangles, tris: np.ndarray, pivot: np.ndarray, up: int, facing: int
) -> _Axis | None:
    """The long axis of one arm part, or None when the part is no arm to bend
    (too stubby, rising, or reaching forward). *pivot*: where the arm's joint
    meets its parent, which marks the shoulder's end."""
    pts = mesh.vertices(tris)
    if pts.shape[0] < 4:
        return None
    mean, v, ext = principal_extents(pts)
    rank = np.argsort(-ext, kind="stable")
    if ext[rank[1]] <= 0 or ext[rank[0]] < ELBOW_MIN_ELONGATION * ext[rank[1]]:
        return None
    along = v[:, rank[0]]
    if float((pivot - mean) @ along) > 0:
        along = -along  # from the shoulder out
    if along[up] > ELBOW_MAX_RISE or abs(along[facing]) > ELBOW_MAX_FACING:
        return None
    t = (pts - mean) @ along
    return _Axis(along=along, mean=mean, start=float(t.min()), length=float(np.ptp(t)))


def _bends_already(
    rig: Rig, joint: int, arm: _Axis, mesh: _Triangles, order: np.ndarray, starts: np.ndarray
) -> bool:
    """Does a joint below *joint* continue its arm part along its axis, well past
    its end (``ELBOW_CONTINUED``): a forearm of its own, the part an upper arm?"""

    def corners(joints: np.ndarray) -> np.ndarray:
        comps = np.flatnonzero(np.isin(rig.component_joint, joints))
        return mesh.vertices(np.concatenate([order[starts[c] : starts[c + 1]] for c in comps]))

    parents = rig.joint_parents
    end = arm.start + arm.length
    for k in np.flatnonzero(parents == joint).tolist():
        if not (rig.component_joint == k).any():
            continue
        pts = corners(np.array([k]))
        if pts.shape[0] < 2:
            continue
        _mean, v, ext = principal_extents(pts)
        if abs(float(v[:, int(np.argmax(ext))] @ arm.along)) < ELBOW_CONTINUED_COS:
            continue
        reach = corners(np.flatnonzero(subtree_mask(parents, k)))
        if float(((reach - arm.mean) @ arm.along).max()) - end >= ELBOW_CONTINUED * arm.length:
            return True
    return False


def _forearm(mesh: _Triangles, tris: np.ndarray, arm: _Axis) -> np.ndarray | None:
    """The triangles of one arm part beyond its elbow (``ELBOW_AT`` of its length),
    or None when the mesh has no seam there to bend at (``ELBOW_MAX_SEAM``)."""
    cut = arm.start + ELBOW_AT * arm.length
    corners = (mesh.points[mesh.triangles[tris]] - arm.mean) @ arm.along  # (T, 3)
    lo, hi = corners.min(axis=1), corners.max(axis=1)
    across = (lo < cut) & (hi > cut)
    if across.any() and float(np.median(hi[across] - lo[across])) > ELBOW_MAX_SEAM * arm.length:
        return None
    centre = corners.mean(axis=1)
    return tris[centre >= cut]
