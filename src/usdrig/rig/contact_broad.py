"""The contact graph's broad phase, for :mod:`usdrig.rig.contact`.

Candidate component pairs whose surfaces may come within epsilon: each
component's oriented bounding box from its samples (:class:`_Boxes`), pairs
whose bounding spheres overlap (a KD-tree ball query), then pairs whose
oriented boxes, grown by the reach, overlap (separating axis test).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from usdrig.rig.sampling import Samples

# -- broad phase ------------------------------------------------------------------------


@dataclass(frozen=True)
class _Boxes:
    """Oriented bounding box of each component's samples."""

    centre: np.ndarray  # (C, 3)
    axes: np.ndarray  # (C, 3, 3) columns are the box axes (orthonormal)
    half: np.ndarray  # (C, 3) half extents along the axes

    @staticmethod
    def of(samples: Samples) -> tuple[_Boxes, np.ndarray]:
        """The boxes, and (S, 3) every sample's coordinates in its box, in [0, 1]."""
        start = samples.start[:-1]
        counts = samples.counts
        mean = samples.centroid
        comp = samples.component
        d = samples.points - np.take(mean, comp, axis=0)
        upper = np.stack([d[:, a] * d[:, b] for a, b in _UPPER], axis=1)
        m = np.add.reduceat(upper, start, axis=0) / counts[:, None]
        cov = m[:, [0, 1, 2, 1, 3, 4, 2, 4, 5]].reshape(-1, 3, 3)
        _, axes = np.linalg.eigh(cov)  # principal axes, the classic PCA box
        local = np.einsum("si,sij->sj", d, np.take(axes, comp, axis=0))
        lo = np.minimum.reduceat(local, start, axis=0)
        hi = np.maximum.reduceat(local, start, axis=0)
        centre = mean + np.einsum("cij,cj->ci", axes, 0.5 * (lo + hi))
        span = np.maximum(hi - lo, 1e-300)
        unit = (local - np.take(lo, comp, axis=0)) / np.take(span, comp, axis=0)
        return _Boxes(centre=centre, axes=axes, half=0.5 * (hi - lo)), unit


_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))  # covariance entries to sum


def _candidate_pairs(boxes: _Boxes, reach: float, subset: np.ndarray | None = None) -> np.ndarray:
    """Pairs of components whose boxes, grown by ``reach / 2`` on every side, overlap.

    Parameters
    ----------
    boxes : _Boxes
        C boxes.
    reach : float
        Distance up to which samples of two components must be caught.
    subset : (K,) int64, optional
        Only pairs with at least one component in ``subset``.

    Returns
    -------
    (P, 2) int64
        ``a < b``, sorted, unique.
    """
    n = boxes.centre.shape[0]
    half = boxes.half + 0.5 * reach
    world = np.einsum("cij,cj->ci", np.abs(boxes.axes), half)  # axis-aligned half extents
    radius = 2.0 * np.linalg.norm(world, axis=1)
    tree = cKDTree(boxes.centre)
    if subset is None:
        a, b = _ball_pairs(tree, boxes.centre, radius)
    else:
        # Overlapping boxes are within the larger one's radius: query from the
        # subset over everything, and from everything over the subset.
        a1, b1 = _ball_pairs(tree, boxes.centre[subset], radius[subset])
        a2, b2 = _ball_pairs(cKDTree(boxes.centre[subset]), boxes.centre, radius)
        a = np.concatenate([subset[a1], a2])
        b = np.concatenate([b1, subset[b2]])
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    keep = lo != hi
    key = np.unique(lo[keep] * n + hi[keep])
    a, b = key // n, key % n
    aabb = np.all(np.abs(boxes.centre[a] - boxes.centre[b]) <= world[a] + world[b], axis=1)
    a, b = a[aabb], b[aabb]
    sat = _obb_overlap(boxes.centre, boxes.axes, half, a, b)
    return np.stack([a[sat], b[sat]], axis=1).astype(np.int64)


def _ball_pairs(tree: cKDTree, x: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(query index, tree index) of every tree point within ``r`` (Q,) of ``x`` (Q, 3)."""
    hits = tree.query_ball_point(x, r)
    lengths = np.fromiter((len(h) for h in hits), np.int64, count=len(hits))
    b = np.fromiter((j for h in hits for j in h), np.int64, count=int(lengths.sum()))
    return np.repeat(np.arange(len(hits), dtype=np.int64), lengths), b


def _obb_overlap(
    centre: np.ndarray, axes: np.ndarray, half: np.ndarray, a: np.ndarray, b: np.ndarray
) -> np.ndarray:
    """(P,) bool: do boxes ``a[k]`` and ``b[k]`` overlap (separating axis theorem).

    The fifteen axes of Gottschalk et al. (OBBTree, 1996) in the form of
    Ericson, Real-Time Collision Detection, 4.4.1: both boxes' face normals and
    the nine cross products of their edges. A small constant on ``|R|`` keeps
    the cross-product tests conservative for near-parallel edges.
    """
    if a.shape[0] == 0:
        return np.zeros(0, bool)
    ra_ax, rb_ax = axes[a], axes[b]
    ha, hb = half[a], half[b]
    rot = np.einsum("pki,pkj->pij", ra_ax, rb_ax)  # b's axes in a's frame
    t = np.einsum("pki,pk->pi", ra_ax, centre[b] - centre[a])
    absr = np.abs(rot) + 1e-9
    sep = np.zeros(a.shape[0], bool)
    for i in range(3):  # a's axes
        sep |= np.abs(t[:, i]) > ha[:, i] + np.einsum("pj,pj->p", hb, absr[:, i, :])
    for j in range(3):  # b's axes
        ra = np.einsum("pi,pi->p", ha, absr[:, :, j])
        sep |= np.abs(np.einsum("pi,pi->p", t, rot[:, :, j])) > ra + hb[:, j]
    for i in range(3):  # a_i x b_j
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            ra = ha[:, i1] * absr[:, i2, j] + ha[:, i2] * absr[:, i1, j]
            rb = hb[:, j1] * absr[:, i, j2] + hb[:, j2] * absr[:, i, j1]
            sep |= np.abs(t[:, i2] * rot[:, i1, j] - t[:, i1] * rot[:, i2, j]) > ra + rb
    return ~sep
