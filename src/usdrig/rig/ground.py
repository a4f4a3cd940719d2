"""The floor a model stands on: a ground plate, a pedestal, a display base.

Models from online libraries often come with the plate they were shown on: a
disc or slab under the feet, part of the file. Rigged as one more part, it
touches every foot, so the contact graph runs from one leg to the other
through it, the clustering joins legs to it and the mapping drives it with
the clip's hips: measured with a disc 4 % of the height thick under each of
the 17 shared characters, walking (``benchmarks/bench_ground.py
--no-ground``), only the Bee (which floats above it) moved as it does
alone, and of the others' surface a median 0.36 was driven by the clip joint
that drives it without the disc; the KayKit Knight's rig fell from 12 joints
to 6, and in its dance the disc rose to its waist.

A plate is not a body part: it is where the body stands. :func:`find_ground`
tells one by three facts, each of a floor and none of a foot:

flat
    its extent along the up axis is at most ``GROUND_FLATNESS`` of its
    smaller horizontal extent;
beneath
    its top is no higher than ``MAPPING_GROUND_REACH`` of the rest's height
    above the lowest point of the rest (feet stand on it or sink into it a
    little), and its bottom no higher than that lowest point;
under everything that stands
    it spans, in both horizontal directions, every point of the rest that is
    within ``MAPPING_GROUND_REACH`` of the rest's lowest point: a floor holds
    all the feet, a sole only its own.

The rig is then made of the rest (:func:`without`), the plate left out of
the contact graph, the clustering and the mapping. :func:`attach` gives the
written rig one more joint for the plates, a child of the root whose motion
cancels the root's (:func:`usdrig.motion.animation.with_still_joint`), so
the plate stays where it lies while the character walks or dances on it
(and walks off it with ``--root-motion full``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from usdrig import tolerances
from usdrig.core.names import unique_identifiers
from usdrig.rig.components import Model
from usdrig.rig.rigged import Rig

__all__ = ["GROUND_FLATNESS", "Ground", "attach", "find_ground", "without"]

# Ours: a plate is at most this thick for its width (its up extent over its
# smaller horizontal extent). Display discs and slabs are 0.02 to 0.1; a
# pedestal a fifth of its width is still one. A flat sole passes this test;
# the span test tells it apart (a foot never spans the other feet).
GROUND_FLATNESS: float = 0.25


class Ground:
    """Components of a model that are its floor, and which triangles are the rest's."""

    def __init__(self, model: Model, components: np.ndarray) -> None:
        self.model = model  # the whole model
        self.components = np.asarray(components, np.int64)  # its floor's components
        drop = np.isin(model.tri_component, self.components)
        self.kept = np.flatnonzero(~drop)  # triangles of the rest, in order
        self.dropped = np.flatnonzero(drop)


def _component_points(model: Model) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(C, 3) min and max corner of each component's triangles, and the points
    they use with their component ((N, 3), (N,), sorted by component)."""
    scene = model.scene
    c = model.n_components
    # each used point with the component of a triangle using it; a point two
    # components share (prims that share vertices) counts for each
    vert = scene.triangles.ravel()
    comp = np.repeat(model.tri_component, 3)
    key = np.unique(comp.astype(np.int64) * scene.points.shape[0] + vert)
    comp, vert = np.divmod(key, scene.points.shape[0])
    pts = scene.points[vert]
    lo = np.full((c, 3), np.inf)
    hi = np.full((c, 3), -np.inf)
    if comp.size:
        starts = np.searchsorted(comp, np.arange(c))
        has = np.zeros(c, bool)
        has[comp] = True
        lo[has] = np.minimum.reduceat(pts, starts[has], axis=0)
        hi[has] = np.maximum.reduceat(pts, starts[has], axis=0)
    return lo, hi, pts, comp


def find_ground(model: Model) -> Ground | None:
    """The components of *model* that are its floor (the module docstring), or None."""
    c = model.n_components
    if c < 3:
        return None
    scene = model.scene
    up = 2 if scene.up_axis == "Z" else 1
    horiz = [a for a in range(3) if a != up]
    lo, hi, pts, pts_comp = _component_points(model)
    ground: list[int] = []
    while True:
        rest = np.setdiff1d(np.arange(c), ground)
        if rest.shape[0] < 3:
            break
        found = None
        # beneath the rest: only a part whose bottom is the lowest can be
        # (anything else has another part below it); ties in id order
        bottom = float(lo[rest, up].min())
        for k in rest[lo[rest, up] <= bottom].tolist():
            others = rest[rest != k]
            floor = float(lo[others, up].min())
            height = float(hi[others, up].max()) - floor
            if height <= 0:
                continue
            reach = tolerances.MAPPING_GROUND_REACH * height
            width = float((hi[k, horiz] - lo[k, horiz]).min())
            thick = float(hi[k, up] - lo[k, up])
            if not (width > 0 and thick <= GROUND_FLATNESS * width):
                continue
            if lo[k, up] > floor or hi[k, up] > floor + reach:
                continue
            low = _points_near(pts, pts_comp, c, others, up, floor + reach)
            if low.shape[0] == 0:
                continue
            if np.all(low[:, horiz].min(axis=0) >= lo[k, horiz]) and np.all(
                low[:, horiz].max(axis=0) <= hi[k, horiz]
            ):
                found = k
                break
        if found is None:
            break
        ground.append(found)
    if not ground:
        return None
    return Ground(model, np.array(sorted(ground), np.int64))


def _points_near(
    pts: np.ndarray, pts_comp: np.ndarray, c: int, comps: np.ndarray, up: int, level: float
) -> np.ndarray:
    """The points of *comps* (of *pts*, each of component *pts_comp*) at or below
    *level* along *up*."""
    member = np.zeros(c, bool)
    member[comps] = True
    return pts[member[pts_comp] & (pts[:, up] <= level)]


def without(ground: Ground) -> Model:
    """The model without its floor: the same points, the rest's triangles in
    order, components renumbered in order (materials and looks are left out:
    the rig reads geometry; the stage is written from the whole model)."""
    model = ground.model
    scene = model.scene
    keep = ground.kept
    sub_scene = replace(
        scene,
        triangles=scene.triangles[keep],
        tri_prim=scene.tri_prim[keep],
        look=None,
        usd_look=None,
    )
    rest = np.setdiff1d(np.arange(model.n_components), ground.components)
    new = np.full(model.n_components, -1, np.int64)
    new[rest] = np.arange(rest.shape[0])
    return Model(
        scene=sub_scene,
        mode=model.mode,
        tri_component=new[model.tri_component[keep]],
        component_prim=model.component_prim[rest],
    )


def attach(rig: Rig, ground: Ground) -> Rig:
    """*rig* (of :func:`without`'s model) over the whole model, its floor bound
    to one more joint, the last, a child of the root, pivoting at the floor's
    centre (its triangles' mean corner, on its top). The joint holds the floor
    still when the rig is animated: its animation undoes the root's
    (:func:`usdrig.motion.animation.with_still_joint`)."""
    model = ground.model
    scene = model.scene
    sub = rig.model
    n = sub.n_components
    g = ground.components.shape[0]
    tri_component = np.empty(scene.triangles.shape[0], np.int64)
    tri_component[ground.kept] = sub.tri_component
    rank = np.searchsorted(ground.components, model.tri_component[ground.dropped])
    tri_component[ground.dropped] = n + rank
    full = Model(
        scene=scene,
        mode=model.mode,
        tri_component=tri_component,
        component_prim=np.concatenate(
            [sub.component_prim, model.component_prim[ground.components]]
        ),
    )
    up = 2 if scene.up_axis == "Z" else 1
    corners = scene.points[scene.triangles[ground.dropped]].reshape(-1, 3)
    pivot = corners.mean(axis=0)
    pivot[up] = corners[:, up].max()
    k = rig.n_joints
    root = int(np.flatnonzero(rig.joint_parents < 0)[0])
    name = unique_identifiers([*rig.joint_names, "ground"])[-1]
    info = dict(rig.info)
    info["ground_components"] = list(range(n, n + g))
    return Rig(
        model=full,
        joint_names=(*rig.joint_names, name),
        joint_parents=np.concatenate([rig.joint_parents, [root]]).astype(np.int64),
        joint_positions=np.vstack([rig.joint_positions, pivot[None]]),
        component_joint=np.concatenate([rig.component_joint, np.full(g, k, np.int64)]),
        warnings=rig.warnings,
        info=info,
    )
