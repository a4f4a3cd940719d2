"""Limbs inside one connected part: a one-piece body's legs and arms.

The method rigs the parts a model is built of, and binds each part rigidly to
one joint. Some characters are built of parts, yet carry several limbs in one
connected mesh: the Quaternius modular women's trousers hold both legs and
the hips, their torsos both arms (T-posed), the chest and the head. Rigged as
parts, such a body keeps its arms out and its legs still while its boots
walk. The shape still shows where the limbs leave the part:

legs
    Sweeping a horizontal plane up from the part's lowest point, the part
    below the plane is two pieces, mirror twins across the model's mirror
    plane, until the sweep reaches the crotch, where they join. The two pieces
    at the last level where they are apart are the legs.
arms
    Going out from the mirror plane, the part's cross-section is the trunk's
    until the shoulder and then, for the rest of the way, less than
    ``NARROWING_RATIO`` of it (the test of :mod:`usdrig.rig.narrowing`, here on
    one part's vertices and triangle centres). The first bins of that narrow run still cut the
    trunk's flank beside the armpit, so the arm starts at the first bin whose
    thickness is within ``LIMB_SECTION_SLACK`` of the arm's median section.
    Both sides must narrow: a symmetric body has two arms.

Each limb found becomes a component of its own, and the rest of the part
another; :func:`split_limbs` returns the split model with *apart* groups so
that the collapse never joins a limb back to the rest of its part (the limb's
joint pivots where the two meet, :mod:`usdrig.rig.tree`). Only parts that
cross the mirror plane are read: a limb inside one part is a limb of a
symmetric body. A limb must be worth a joint: at least ``LOW_RES_MIN_AREA`` of
the model's surface and ``LOW_RES_MIN_LENGTH`` of its diagonal long, the
smallest cluster the low-resolution graph keeps.

The rigid binding then bends the part's mesh where the limb leaves it: the
writer keeps a point the limb and the rest share once, on the joint nearer
the root (:mod:`usdrig.usd.rig_stage`), so the seam stretches as the limb
turns; a smooth skin across it is left to skinning tools.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from usdrig import tolerances
from usdrig.rig.components import Model, welded_corners
from usdrig.rig.narrowing import narrowing_start
from usdrig.rig.sampling import Samples
from usdrig.rig.symmetry import sides_twins_and_plane

__all__ = ["LimbSplit", "describe_limbs", "find_limbs", "split_limbs"]

# Ours: the bins at the start of an arm's narrow run that are more than this
# many times the arm's median section cut the trunk's flank beside the armpit
# (the Soldier: 0.124 of the height at 0.06 out, the arm 0.02 to 0.06 beyond).
LIMB_SECTION_SLACK: float = 1.5
# Ours: two pieces below a level are a pair of legs when they lie on either
# side of the mirror plane, the smaller at least LEG_AREA_RATIO of the larger,
# their offsets from the plane within LEG_OFFSET_SLACK of the larger offset
# (a mesh's two sides are not exact mirrors: the modular women's legs match
# within 2 % of their offsets and to the triangle in count).
LEG_AREA_RATIO: float = 0.5
LEG_OFFSET_SLACK: float = 0.25


@dataclass(frozen=True)
class LimbSplit:
    """A model whose one-piece limbs are components of their own."""

    model: Model
    apart: np.ndarray  # (C',) collapse apart codes: a split part's rest 2g, its limbs 2g + 1
    source: np.ndarray  # (C',) the input model's component each component came from
    limbs: tuple[tuple[int, str, int], ...]  # (input component, "leg" or "arm", new component)


def find_limbs(model: Model, samples: Samples) -> LimbSplit | None:
    """:func:`split_limbs` across the mirror plane the components' samples give
    (:func:`usdrig.rig.symmetry.sides_twins_and_plane`), up the scene's up axis:
    what the rig cuts (``usdrig.rig.build.rig_model``) and ``usdrig inspect``
    reports."""
    lo, hi = model.scene.bbox
    diagonal = float(np.linalg.norm(hi - lo)) or 1.0
    up = 2 if model.scene.up_axis == "Z" else 1
    _sides, _twins, axis, mid = sides_twins_and_plane(samples.centroid, samples.area, diagonal)
    return split_limbs(model, samples, axis, mid, up, float(hi[up] - lo[up]) or diagonal)


def split_limbs(
    model: Model, samples: Samples, axis: int, mid: float, up: int, height: float
) -> LimbSplit | None:
    """The model with the legs and arms found inside its parts split off, or None.

    Parameters
    ----------
    model, samples : the components and their surface samples
    axis, mid : the mirror plane ``x[axis] = mid`` (:mod:`usdrig.rig.symmetry`); -1 none
    up : the up axis (1 for Y, 2 for Z); height : the model's extent along it
    """
    if axis < 0 or height <= 0 or model.n_components == 0:
        return None
    reach = tolerances.NARROWING_PLANE_REACH * height
    min_area = tolerances.LOW_RES_MIN_AREA * (float(samples.area.sum()) or 1.0)
    min_length = tolerances.LOW_RES_MIN_LENGTH * samples.diagonal
    candidates = []
    for c in range(model.n_components):
        off = samples.points[samples.start[c] : samples.start[c + 1], axis] - mid
        # a part holding a limb and a rest, each worth a joint, across the plane
        if samples.area[c] >= 2 * min_area and off.min() < -reach and off.max() > reach:
            candidates.append(c)
    if not candidates:
        return None
    mesh = _Mesh(model.scene.points, model.scene.triangles)
    order = np.argsort(model.tri_component, kind="stable")
    cuts = np.searchsorted(model.tri_component[order], np.arange(model.n_components + 1))
    pieces: list[tuple[int, str, np.ndarray]] = []
    for c in candidates:
        tris = order[cuts[c] : cuts[c + 1]]
        legs = mesh.legs(tris, axis, mid, up, height)
        if len(legs) != 2 or not all(mesh.worth(t, min_area, min_length) for t in legs):
            legs = []
        rest = np.setdiff1d(tris, np.concatenate(legs)) if legs else tris
        arms = mesh.arms(rest, axis, mid, height)
        if len(arms) != 2 or not all(mesh.worth(t, min_area, min_length) for t in arms):
            arms = []
        pieces += [(c, "leg", t) for t in legs] + [(c, "arm", t) for t in arms]
    if not pieces:
        return None
    out, source, new_rest, new_piece = cut_out(model, [t for _c, _k, t in pieces])
    apart = np.full(out.n_components, -1, np.int64)
    split_parts = sorted({c for c, _k, _t in pieces})
    for g, c in enumerate(split_parts):
        apart[new_rest[c]] = 2 * g
    limbs = []
    for k, (c, kind, _t) in enumerate(pieces):
        apart[new_piece[k]] = 2 * split_parts.index(c) + 1
        limbs.append((c, kind, int(new_piece[k])))
    return LimbSplit(model=out, apart=apart, source=source, limbs=tuple(limbs))


def cut_out(
    model: Model, pieces: list[np.ndarray]
) -> tuple[Model, np.ndarray, np.ndarray, np.ndarray]:
    """*model* with each of *pieces* (triangle ids, disjoint, each inside one
    component) a component of its own.

    Returns the new model (components numbered by first triangle, as
    :func:`usdrig.rig.components.split` numbers them), the (C',) component of
    *model* each new component came from, the (C,) new component of what is
    left of each component of *model* (-1 where its triangles all went to
    pieces) and the new component of each piece.
    """
    n = model.n_components
    label = model.tri_component.copy()
    for k, t in enumerate(pieces):
        label[t] = n + k
    uniq, first, inverse = np.unique(label, return_index=True, return_inverse=True)
    rank = np.empty(uniq.shape[0], np.int64)
    rank[np.argsort(first)] = np.arange(uniq.shape[0])
    new = np.full(n + len(pieces), -1, np.int64)
    new[uniq] = rank
    old = np.array(
        [u if u < n else int(model.tri_component[pieces[u - n][0]]) for u in uniq.tolist()],
        np.int64,
    )
    source = np.empty(uniq.shape[0], np.int64)
    source[rank] = old
    out = Model(
        scene=model.scene,
        mode=model.mode,
        tri_component=rank[inverse.reshape(-1)],
        component_prim=model.component_prim[source],
    )
    return out, source, new[:n], new[n:]


class _Mesh:
    """The scene's triangles over welded vertices, for the sweeps over one part."""

    def __init__(self, points: np.ndarray, triangles: np.ndarray) -> None:
        corners, point = welded_corners(points, triangles)  # the islands' weld
        self.corners = corners  # (T, 3) welded vertex of each corner
        self.vertices = points[point]  # one position of each welded vertex
        a, b, c = (points[triangles[:, k]] for k in range(3))
        self.area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
        self.centre = (a + b + c) / 3.0

    @staticmethod
    def pieces(local: np.ndarray, m: int) -> np.ndarray:
        """(len(local),) connected piece of each triangle, among these triangles alone.

        *local* holds each triangle's corners as ids below *m* (the part's
        welded vertices, numbered once for a whole sweep); piece ids are
        vertex ids, not compact."""
        rows = np.concatenate([local[:, 0], local[:, 1]])
        cols = np.concatenate([local[:, 1], local[:, 2]])
        graph = coo_matrix((np.ones(rows.shape[0], np.int8), (rows, cols)), (m, m))
        _, lab = connected_components(graph, directed=False)
        return lab[local[:, 0]]

    def worth(self, tris: np.ndarray, min_area: float, min_length: float) -> bool:
        """Is a limb big enough for a joint of its own?"""
        if tris.size == 0 or float(self.area[tris].sum()) < min_area:
            return False
        p = self.vertices[np.unique(self.corners[tris])]
        return float(np.linalg.norm(np.ptp(p, axis=0))) >= min_length

    def legs(
        self, tris: np.ndarray, axis: int, mid: float, up: int, height: float
    ) -> list[np.ndarray]:
        """The two legs among one part's triangles, or [] (the module docstring)."""
        heights = self.vertices[self.corners[tris], up]
        top = heights.max(axis=1)  # a triangle is below a level when all of it is
        step = tolerances.NARROWING_BIN * height
        area = self.area[tris]
        total = float(area.sum())
        ids, local = np.unique(self.corners[tris], return_inverse=True)
        local = local.reshape(-1, 3)
        legs: list[np.ndarray] = []
        for level in np.arange(float(heights.min()) + step, float(top.max()), step).tolist():
            below = np.flatnonzero(top <= level)
            if below.size < 2:
                continue
            lab = self.pieces(local[below], ids.shape[0])
            share = np.bincount(lab, area[below])
            # the two largest pieces (ties to the lower id)
            top2 = np.argpartition(-share, 1)[:2] if share.shape[0] > 1 else np.arange(1)
            big = sorted((int(k) for k in top2 if share[k] > 0), key=lambda k: (-share[k], k))
            if len(big) == 2 and self._twins(tris, below, lab, big, share, axis, mid):
                legs = [tris[below[lab == k]] for k in big]
            elif legs:
                break  # the legs have joined: the last level they were apart is the crotch
            elif share.max() > 0.5 * total:
                # one piece holds most of the part and no legs were apart below:
                # two legs would each be less than half of it (a torso's sweep
                # stops here instead of climbing to its top)
                break
        return legs

    def _twins(
        self,
        tris: np.ndarray,
        below: np.ndarray,
        lab: np.ndarray,
        big: list[int],
        share: np.ndarray,
        axis: int,
        mid: float,
    ) -> bool:
        """Are the two pieces mirror twins: on either side, alike in area and offset?"""
        a, b = (float(share[k]) for k in big)
        if min(a, b) < LEG_AREA_RATIO * max(a, b):
            return False
        off = []
        for k in big:
            sel = tris[below[lab == k]]
            w = np.maximum(self.area[sel], 1e-30)
            off.append(float(np.average(self.centre[sel, axis], weights=w)) - mid)
        apart = abs(off[0] + off[1]) <= LEG_OFFSET_SLACK * max(map(abs, off))
        return off[0] * off[1] < 0 and apart

    def arms(self, tris: np.ndarray, axis: int, mid: float, height: float) -> list[np.ndarray]:
        """One arm on each side among one part's triangles, or [] (the module docstring).

        The profile is read on the part's vertices and triangle centres, not
        on its samples: samples follow the order of the file's triangles, and
        the cut must not (a file with its nodes in another order)."""
        if tris.size == 0:
            return []
        pts = np.concatenate([self.vertices[np.unique(self.corners[tris])], self.centre[tris]])
        other = [a for a in range(3) if a != axis]
        width = tolerances.NARROWING_BIN * height
        cuts = []
        for side in (-1.0, 1.0):
            out = side * (pts[:, axis] - mid)
            inner = out >= 0
            if inner.sum() < 3:
                return []
            cut = narrowing_start(out[inner], pts[inner][:, other], width)
            if cut is None:
                return []
            cuts.append(_section_start(out[inner], pts[inner][:, other], cut, width))
        # mirror twins get one cut: where both sides have narrowed
        cut = max(cuts)
        return [tris[side * (self.centre[tris, axis] - mid) >= cut] for side in (-1.0, 1.0)]


def _section_start(out: np.ndarray, across: np.ndarray, cut: float, width: float) -> float:
    """The first bin from *cut* out whose thickness is within the slack of the limb's median."""
    beyond = out >= cut
    b = np.floor((out[beyond] - cut) / width).astype(np.int64)
    thick = {}
    for i in np.unique(b).tolist():
        sel = b == i
        if sel.sum() >= 3:
            thick[i] = float(np.ptp(across[beyond][sel], axis=0).mean())
    if not thick:
        return cut
    median = float(np.median(list(thick.values())))
    for i in sorted(thick):
        if thick[i] <= LIMB_SECTION_SLACK * median:
            return cut + i * width
    return cut


def describe_limbs(limbs: Iterable[tuple[str, str]]) -> str:
    """ "PART: 2 arms; PART: 2 legs" for (part, kind) pairs: the source path of
    each part a limb was cut from and the limb's kind."""
    cut: dict[str, list[str]] = {}
    for part, kind in limbs:
        cut.setdefault(part, []).append(kind)
    said = []
    for part, kinds in cut.items():
        counts = {k: kinds.count(k) for k in dict.fromkeys(kinds)}
        each = (f"{n} {k}{'s' if n > 1 else ''}" for k, n in counts.items())
        said.append(f"{part}: " + ", ".join(each))
    return "; ".join(said)
