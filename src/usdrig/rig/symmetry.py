"""Mirror symmetry of a model's components: which parts are left, right or centre.

Most rigs are symmetric, and the paper lists the lack of a symmetry criterion
among its limits. A mirrored pair of parts (two legs, two ears) is what an
artist makes into limbs that move on their own, so the clustering never merges
a part that has a mirror twin into the central body, nor a left part with a
right one.

The plane is found among axis-aligned planes (models from libraries are
authored axis-aligned) through the area-weighted centre, the bounding-box
centre or where pairs of like parts vote for it (:func:`voted_planes`): the
one whose reflection maps the most surface area onto components of the same
area. None of the three depends on where the model stands in its file.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from usdrig import tolerances

CENTRE, SIDE_A, SIDE_B = 1, 2, 4


def sides(centroids: np.ndarray, areas: np.ndarray, diagonal: float) -> tuple[np.ndarray, int]:
    """Side bit mask per component and the mirror axis (-1 if none).

    Parameters
    ----------
    centroids : (C, 3) component centres
    areas : (C,) component areas
    diagonal : model bounding-box diagonal

    Returns
    -------
    masks : (C,) int64
        ``CENTRE`` for a part on the plane, ``SIDE_A`` / ``SIDE_B`` for a part
        with a mirror twin on the negative / positive side, 0 for a part with
        no twin (no constraint).
    axis : int
        0, 1 or 2 for the plane ``x``, ``y`` or ``z`` = centre, -1 when the
        model is not symmetric enough (less than ``SYMMETRY_MIN_AREA`` of its
        area matched).
    """
    masks, axis, _mid = sides_and_plane(centroids, areas, diagonal)
    return masks, axis


def sides_and_plane(
    centroids: np.ndarray, areas: np.ndarray, diagonal: float
) -> tuple[np.ndarray, int, float]:
    """:func:`sides` and where on its axis the plane lies (0.0 without one)."""
    masks, _twins, axis, mid = sides_twins_and_plane(centroids, areas, diagonal)
    return masks, axis, mid


def mirror_twins(centroids: np.ndarray, areas: np.ndarray, diagonal: float) -> np.ndarray:
    """Per component, its mirror twin across the plane :func:`sides` finds: a
    component of the other side (itself for a part on the plane), -1 for none."""
    return sides_twins_and_plane(centroids, areas, diagonal)[1]


def sides_twins_and_plane(
    centroids: np.ndarray, areas: np.ndarray, diagonal: float
) -> tuple[np.ndarray, np.ndarray, int, float]:
    """:func:`sides`, :func:`mirror_twins` and the plane, from one plane search."""
    c = centroids.shape[0]
    masks = np.zeros(c, np.int64)
    twin = -np.ones(c, np.int64)
    axis, mid, ok, near = _plane(centroids, areas, diagonal)
    if axis < 0:
        return masks, twin, -1, 0.0
    tol = tolerances.SYMMETRY_TOLERANCE * diagonal
    offset = centroids[:, axis] - mid
    on_plane = np.abs(offset) <= tol
    masks[ok & on_plane] = CENTRE
    masks[ok & ~on_plane & (offset < 0)] = SIDE_A
    masks[ok & ~on_plane & (offset > 0)] = SIDE_B
    # a twin of a twin is the part itself: pairs only, where both are matched
    pair = ok & ok[near] & (near[near] == np.arange(c))
    twin[pair] = near[pair]
    return masks, twin, axis, mid


def twin_asymmetry(component_joint: np.ndarray, twins: np.ndarray) -> tuple[int, int]:
    """Twin pairs of parts, and how many of them do not have mirrored joints.

    A pair (a, b) of mirror twins has mirrored joints when the twins of the
    parts sharing a's joint are the parts sharing b's (parts without a twin
    left out): mirror twins are then limbs with the same joint structure.
    """
    # Over the parts with a twin, the pair of a has mirrored joints iff the
    # parts sharing a's joint are those whose twins share its twin's joint:
    # a's block is the same in the partition by joint and in the one by the
    # twin's joint, i.e. both blocks are as large as their intersection.
    has = np.flatnonzero(twins >= 0)
    if has.size == 0:
        return 0, 0
    own = np.unique(np.asarray(component_joint)[has], return_inverse=True)[1]
    image = np.unique(np.asarray(component_joint)[twins[has]], return_inverse=True)[1]
    both = np.unique(own * (image.max() + 1) + image, return_inverse=True)[1]
    same = (np.bincount(own)[own] == np.bincount(both)[both]) & (
        np.bincount(image)[image] == np.bincount(both)[both]
    )
    first = twins[has] > has  # one part per pair
    return int(first.sum()), int((first & ~same).sum())


def mirror_plane(centroids: np.ndarray, areas: np.ndarray, diagonal: float) -> tuple[int, float]:
    """The mirror plane :func:`sides` finds: its axis (-1 if none) and where on it."""
    axis, mid, _ok, _near = _plane(centroids, areas, diagonal)
    return axis, mid


def mirror_plane_scores(
    centroids: np.ndarray, areas: np.ndarray, diagonal: float
) -> tuple[int, float, np.ndarray]:
    """:func:`mirror_plane`, and per axis (3,) the share of the surface the best
    plane across that axis maps onto twins (or keeps on the plane)."""
    scores, found = _planes(centroids, areas, diagonal)
    axis, mid, _ok, _near = _best_plane(scores, found)
    return axis, mid, scores


def _planes(
    centroids: np.ndarray, areas: np.ndarray, diagonal: float
) -> tuple[np.ndarray, list[tuple[float, np.ndarray, np.ndarray] | None]]:
    """Per axis, the best plane's score and (position, twin flags, matches)."""
    scores = np.zeros(3)
    found: list[tuple[float, np.ndarray, np.ndarray] | None] = [None, None, None]
    c = centroids.shape[0]
    if c < 3:
        return scores, found
    tol = tolerances.SYMMETRY_TOLERANCE * diagonal
    lo, hi = centroids.min(axis=0), centroids.max(axis=0)
    total = float(areas.sum()) or 1.0
    tree = cKDTree(centroids)
    for axis in range(3):
        # Candidate planes: where the most area of like-area pairs mirrors
        # (voted_planes: models are authored symmetric, wherever they stand;
        # a posed limb does not move them), the area-weighted centre and the
        # bounding-box centre (both moved by a posed limb).
        weighted = float(np.average(centroids[:, axis], weights=np.maximum(areas, 1e-30)))
        candidates = {weighted, 0.5 * float(lo[axis] + hi[axis])}
        candidates.update(voted_planes(centroids, areas, axis, tol))
        for mid in sorted(candidates):
            mirrored = centroids.copy()
            mirrored[:, axis] = 2 * mid - mirrored[:, axis]
            match, ok = _match(tree, areas, mirrored, tol)
            score = float(areas[ok].sum()) / total
            if score > scores[axis]:
                scores[axis] = score
                found[axis] = (mid, ok, match)
    return scores, found


def _plane(
    centroids: np.ndarray, areas: np.ndarray, diagonal: float
) -> tuple[int, float, np.ndarray | None, np.ndarray | None]:
    """Axis, position, per-component twin flags and matches of the best mirror plane."""
    return _best_plane(*_planes(centroids, areas, diagonal))


def _best_plane(
    scores: np.ndarray, found: list[tuple[float, np.ndarray, np.ndarray] | None]
) -> tuple[int, float, np.ndarray | None, np.ndarray | None]:
    axis = int(np.argmax(scores))  # the lowest axis on ties
    # A plane that pairs no parts, every part it matches lying on it, says
    # nothing of left and right: a toy built of boxes centred front to back
    # lies on its front-back plane whole, which scores more than its true
    # plane as soon as one part (a weapon, a tail) has no mirror image. A
    # plane that pairs parts wins over one that pairs none.
    pairs = np.array([_paired(f) for f in found])
    if not pairs[axis] and pairs.any():
        axis = int(np.argmax(np.where(pairs, scores, -1.0)))
    best = found[axis]
    if best is None or scores[axis] < tolerances.SYMMETRY_MIN_AREA:
        return -1, 0.0, None, None
    mid, ok, match = best
    return axis, float(mid), ok, match


def _paired(found: tuple[float, np.ndarray, np.ndarray] | None) -> bool:
    """Does the plane match some part to a part other than itself?"""
    if found is None:
        return False
    _mid, ok, match = found
    return bool((ok & (match != np.arange(match.shape[0]))).any())


def voted_planes(
    centroids: np.ndarray, areas: np.ndarray, axis: int, tol: float, count: int = 8
) -> list[float]:
    """Where along *axis* mirror planes map the most area of parts onto parts
    of like area, heaviest run first (at most *count* runs, two planes each).

    Every pair of parts of like area (SYMMETRY_AREA) whose centres agree
    across the axis within *tol*, and lie apart along it, votes with both
    areas for the plane halfway between them, and every part with its own
    area for a plane through its centre (a part on the plane is its own
    twin), so that a vote weighs what the plane's score counts. The votes are
    binned at *tol*; each of the heaviest runs of three bins (not overlapping)
    gives planes at the weighted median of its pair votes (twins mirror
    exactly where the model was authored symmetric) and at that of all its
    votes (a part's own centre lies on the plane only as far as the part is
    symmetric, but a model whose area is mostly on its plane has few pairs);
    the caller scores them all.
    Unlike a fixed candidate (the file's origin), the planes move with the
    model: a character standing off the origin keeps its twins. Several,
    since a row of like parts (an engine's bolts) votes for planes between
    its members.
    """
    others = [a for a in range(3) if a != axis]
    pairs = cKDTree(centroids[:, others]).query_pairs(tol, output_type="ndarray")
    pairs = pairs.reshape(-1, 2)
    i, j = pairs[:, 0], pairs[:, 1]
    small = np.minimum(areas[i], areas[j])
    large = np.maximum(areas[i], areas[j])
    like = (large - small) <= tolerances.SYMMETRY_AREA * np.maximum(small, 1e-30)
    apart = np.abs(centroids[i, axis] - centroids[j, axis]) > tol
    keep = like & apart
    mid = np.concatenate(
        [0.5 * (centroids[i[keep], axis] + centroids[j[keep], axis]), centroids[:, axis]]
    )
    w = np.concatenate([small[keep] + large[keep], areas])
    paired = np.arange(mid.size) < int(keep.sum())
    if mid.size == 0:
        return []
    bins = np.floor((mid - mid.min()) / tol).astype(np.int64)
    heavy = np.bincount(bins, weights=w)
    run = heavy.copy()
    run[1:] += heavy[:-1]
    run[:-1] += heavy[1:]
    out: list[float] = []
    for _ in range(count):
        best = int(np.argmax(run))  # the lowest bin on ties: deterministic
        if not run[best] > 0:
            break
        near = np.abs(bins - best) <= 1
        if (near & paired).any():
            out.append(_weighted_median(mid[near & paired], w[near & paired]))
        out.append(_weighted_median(mid[near], w[near]))
        run[max(best - 2, 0) : best + 3] = 0.0  # the next run shares no bin with this one
    return out


def _weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    order = np.argsort(values, kind="stable")
    cum = np.cumsum(weights[order])
    return float(values[order][int(np.searchsorted(cum, 0.5 * cum[-1]))])


def _match(
    tree: cKDTree, areas: np.ndarray, mirrored: np.ndarray, tol: float
) -> tuple[np.ndarray, np.ndarray]:
    """Each component's match among the components whose centre lies within
    *tol* of its reflected centre: the one closest in area (nested parts of
    one joint, a ring in a ball, share a centre, so the nearest centre may be
    the wrong one), and whether it is a twin (areas within SYMMETRY_AREA)."""
    c = mirrored.shape[0]
    k = min(_CANDIDATES, c)
    d, near = tree.query(mirrored, k=k, distance_upper_bound=tol)
    d, near = d.reshape(c, k), near.reshape(c, k)
    found = np.isfinite(d)
    idx = np.where(found, near, 0)
    off = np.where(found, np.abs(areas[idx] / np.maximum(areas, 1e-30)[:, None] - 1.0), np.inf)
    # closest in area, then nearest (candidates come nearest first)
    best = np.argmin(off, axis=1)
    rows = np.arange(c)
    match = idx[rows, best]
    lost = ~found[:, 0]  # nothing within tol: the nearest centre, never a twin
    if lost.any():
        match[lost] = tree.query(mirrored[lost])[1]
    return match, off[rows, best] < tolerances.SYMMETRY_AREA


# Components whose centres within the tolerance are compared by area: nested
# parts of one joint share a centre (BrainStem's rings in balls, two or three deep).
_CANDIDATES = 8
