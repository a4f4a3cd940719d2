"""The contact graph's narrow phase, for :mod:`usdrig.rig.contact`.

Which samples of two components come within epsilon of each other: per
candidate pair of the broad phase (:func:`_narrow`, in chunks of bounded
memory, over blocks of Morton-ordered samples with their bounding boxes), or
in one query over the whole sample cloud (:func:`_cloud_contacts`) when few
samples of one component lie within epsilon of each other. Both give the
nearest sample pairs (:class:`_Near`) the graph's edges are made of.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from usdrig.rig.contact_broad import _Boxes
from usdrig.rig.sampling import Samples

# Rows of (pair, sample) handled at once in the narrow phase; bounds its memory
# to some hundred MB however many pairs a model has.
_CHUNK_ROWS = 4_000_000


# -- narrow phase over the whole cloud ---------------------------------------------------


def _intra_pairs_estimate(samples: Samples, eps: float) -> float:
    """Expected pairs of samples within ``eps`` inside the same component.

    A sample of component ``c`` has about ``n_c * pi * eps^2 / area_c``
    neighbours of its own component within ``eps`` on a flat surface, and at
    most ``n_c - 1``.
    """
    n = samples.counts.astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        per = n * np.pi * eps * eps / samples.area
    per = np.where(samples.area > 0, np.minimum(per, n - 1), n - 1)
    return float(0.5 * (n * per).sum())


def _cloud_contacts(samples: Samples, eps: float) -> tuple[np.ndarray, _Near]:
    """Contact pairs from one radius query over all samples at once.

    Returns
    -------
    pairs : (E, 2) int64 components ``a < b`` with samples within ``eps``, sorted
    near : _Near per pair
    """
    pts, comp = samples.points, samples.component
    # Leaf size 16 measured fastest for this query on BrainStem (8 to 64 tried).
    tree = cKDTree(pts, leafsize=16, balanced_tree=False, compact_nodes=False)
    close = tree.query_pairs(eps, output_type="ndarray")
    # i < j in every pair and samples are sorted by component, so comp[i] <= comp[j].
    ca, cb = np.take(comp, close[:, 0]), np.take(comp, close[:, 1])
    other = ca != cb
    ia, ib, ca, cb = close[other, 0], close[other, 1], ca[other], cb[other]
    if ia.shape[0] == 0:
        return np.zeros((0, 2), np.int64), _Near.empty(0)
    n = samples.n_components
    key, edge = np.unique(ca * n + cb, return_inverse=True)
    e = key.shape[0]
    pairs = np.stack([key // n, key % n], axis=1).astype(np.int64)
    pa, pb = np.take(pts, ia, axis=0), np.take(pts, ib, axis=0)
    d = np.linalg.norm(pa - pb, axis=1)
    gap = np.full(e, np.inf)
    np.minimum.at(gap, edge, d)
    s = samples.n_samples
    count = np.zeros((e, 2), np.int64)
    touching = []
    for c, side in enumerate((ia, ib)):  # distinct samples of each side
        k = np.sort(edge * s + side)
        k = k[np.r_[True, k[1:] != k[:-1]]]
        count[:, c] = np.bincount(k // s, minlength=e)
        touching.append(_touching(k // s, c, k % s))
    n_close = np.bincount(edge, minlength=e)
    mid = 0.5 * (pa + pb)
    meet = np.stack([np.bincount(edge, weights=mid[:, k], minlength=e) for k in range(3)], axis=1)
    return pairs, _Near(gap, count, meet / n_close[:, None], np.concatenate(touching))


# -- narrow phase -----------------------------------------------------------------------


@dataclass(frozen=True)
class _Near:
    """Narrow-phase result per pair."""

    gap: np.ndarray  # (P,) smallest sample distance within the radius, inf if none
    count: np.ndarray  # (P, 2) int64 samples of side a, side b with a partner within the radius
    meet: np.ndarray  # (P, 3) mean midpoint of those samples and partners (nan if none)
    # (T, 3) int64 rows (pair, side 0 or 1, sample index into Samples.points):
    # which samples ``count`` counts, each once.
    touching: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int64))

    @staticmethod
    def empty(p: int) -> _Near:
        return _Near(np.full(p, np.inf), np.zeros((p, 2), np.int64), np.full((p, 3), np.nan))

    @staticmethod
    def concat(*parts: _Near) -> _Near:
        offset = np.cumsum([0] + [p.gap.shape[0] for p in parts])[:-1].tolist()
        rows = [p.touching + np.array([o, 0, 0]) for p, o in zip(parts, offset, strict=True)]
        return _Near(
            np.concatenate([p.gap for p in parts]),
            np.concatenate([p.count for p in parts]),
            np.concatenate([p.meet for p in parts]),
            np.concatenate(rows) if rows else np.zeros((0, 3), np.int64),
        )

    def take(self, sel: np.ndarray) -> _Near:
        """The pairs *sel* (a mask or indices, each pair at most once), renumbered."""
        index = np.flatnonzero(sel) if sel.dtype == bool else np.asarray(sel, np.int64)
        new = np.full(self.gap.shape[0], -1, np.int64)
        new[index] = np.arange(index.shape[0])
        rows = self.touching[new[self.touching[:, 0]] >= 0]
        rows = np.c_[new[rows[:, 0]], rows[:, 1:]]
        return _Near(self.gap[index], self.count[index], self.meet[index], rows)


def _touching(pair: np.ndarray, side: int, sample: np.ndarray) -> np.ndarray:
    """(N, 3) rows (pair, side, sample) of :attr:`_Near.touching`."""
    return np.stack([pair, np.full(pair.shape[0], side, np.int64), sample], axis=1).astype(np.int64)


def _narrow(
    cloud: _Cloud,
    boxes: _Boxes,
    pairs: np.ndarray,
    radius: np.ndarray,
    diag: float,
    *,
    nearest: bool = False,
) -> _Near:
    """Samples of the two sides of every pair within ``radius`` (P,) of each other.

    With ``nearest=False`` every sample pair within the radius counts (the
    contact region: few pairs, as the radius is epsilon). With ``nearest=True``
    only each sample and its nearest sample of the other side do, which bounds
    the work for the large radii of the repair. Pairs are processed in chunks
    of at most ``_CHUNK_ROWS`` samples.
    """
    p = pairs.shape[0]
    if p == 0:
        return _Near.empty(0)
    size = cloud.count[pairs].sum(axis=1)
    chunk = np.cumsum(size) // _CHUNK_ROWS
    cuts = np.flatnonzero(np.r_[True, chunk[1:] != chunk[:-1], True])
    parts = [
        _narrow_chunk(cloud, boxes, pairs[s:e], radius[s:e], diag, nearest)
        for s, e in zip(cuts[:-1], cuts[1:], strict=True)
    ]
    return _Near.concat(*parts)


def _narrow_chunk(
    cloud: _Cloud,
    boxes: _Boxes,
    pairs: np.ndarray,
    radius: np.ndarray,
    diag: float,
    nearest: bool,
) -> _Near:
    p = pairs.shape[0]
    gap = np.full(p, np.inf)
    count = np.zeros((p, 2), np.int64)
    meet = np.full((p, 3), np.nan)
    rmax = float(radius.max())
    # Slot coordinate: pairs lie 2 * (diag + radius) apart in a fourth dimension,
    # farther than any query radius, so no pair sees another pair's samples.
    slot = 2.0 * (diag + rmax)
    pa, sa, pb, sb = _near_blocks(cloud, boxes, pairs, radius)
    if pa.shape[0] == 0 or pb.shape[0] == 0:
        return _Near(gap, count, meet)
    pts = cloud.points
    xa, xb = np.c_[pts[sa], pa * slot], np.c_[pts[sb], pb * slot]
    if nearest:
        # Each sample of either side with its nearest sample of the other side.
        da, ja = _tree(xb).query(xa, distance_upper_bound=rmax)
        db, jb = _tree(xa).query(xb, distance_upper_bound=rmax)
        ia = np.flatnonzero(da <= radius[pa])
        ib = np.flatnonzero(db <= radius[pb])
        i = np.concatenate([ia, jb[ib]])
        j = np.concatenate([ja[ia], ib])
        d = np.concatenate([da[ia], db[ib]])
        count[:, 0] = np.bincount(pa[ia], minlength=p)
        count[:, 1] = np.bincount(pb[ib], minlength=p)
        src = cloud.source
        touching = np.concatenate(
            [_touching(pa[ia], 0, src[sa[ia]]), _touching(pb[ib], 1, src[sb[ib]])]
        )
    else:
        close = _tree(xa).sparse_distance_matrix(_tree(xb), rmax, output_type="ndarray")
        i, j, d = close["i"], close["j"], close["v"]
        ok = d <= radius[pa[i]]
        i, j, d = i[ok], j[ok], d[ok]
        # Distinct samples of either side with a partner within the radius.
        rows = []
        for c, (side_pair, side_smp, idx) in enumerate(((pa, sa, i), (pb, sb, j))):
            flag = np.zeros(side_pair.shape[0], bool)
            flag[idx] = True
            count[:, c] = np.bincount(side_pair[flag], minlength=p)
            rows.append(_touching(side_pair[flag], c, cloud.source[side_smp[flag]]))
        touching = np.concatenate(rows)
    qp = pa[i]
    np.minimum.at(gap, qp, d)
    # Meeting point: mean midpoint of the close sample pairs.
    n_close = np.bincount(qp, minlength=p)
    mid = 0.5 * (pts[sa[i]] + pts[sb[j]])
    hit = n_close > 0
    for k in range(3):
        meet[hit, k] = np.bincount(qp, weights=mid[:, k], minlength=p)[hit] / n_close[hit]
    return _Near(gap, count, meet, touching)


def _tree(x: np.ndarray) -> cKDTree:
    """A KD-tree built for one query: sliding-midpoint splits build fastest (measured)."""
    return cKDTree(x, leafsize=32, balanced_tree=False, compact_nodes=False)


def _near_blocks(
    cloud: _Cloud, boxes: _Boxes, pairs: np.ndarray, radius: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Samples of each side of every pair inside the other side's box grown by ``radius``.

    Only these can lie within ``radius`` of a sample of the other side, since a
    box holds all of its component's samples. Blocks whose bounding sphere
    misses the grown box are dropped before their samples are looked at, so
    that a big component in many pairs costs its blocks, not its samples.

    Returns
    -------
    pa, sa : (Na,) int64 pair index and sample index of side ``a``
    pb, sb : (Nb,) int64 the same for side ``b``
    """
    out = []
    for src, dst in ((pairs[:, 0], pairs[:, 1]), (pairs[:, 1], pairs[:, 0])):
        nb = cloud.block_start[src + 1] - cloud.block_start[src]
        pair, blk = _expand(cloud.block_start[src], nb)
        reach = cloud.block_radius[blk] + radius[pair]
        near = _box_distance(boxes, dst[pair], cloud.block_centre[blk]) <= reach
        pair, blk = pair[near], blk[near]
        row, smp = _expand(cloud.start[blk], cloud.start[blk + 1] - cloud.start[blk])
        pair = pair[row]
        box = dst[pair]
        d = cloud.points[smp] - boxes.centre[box]
        keep = np.ones(pair.shape[0], bool)
        for k in range(3):
            proj = np.einsum("ni,ni->n", d, boxes.axes[box, :, k])
            keep &= np.abs(proj) <= boxes.half[box, k] + radius[pair]
        out += [pair[keep], smp[keep]]
    return out[0], out[1], out[2], out[3]


def _expand(first: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(row, first[row] + 0..n[row]-1) for every row: ranges laid end to end."""
    row = np.repeat(np.arange(n.shape[0], dtype=np.int64), n)
    offset = np.concatenate([[0], np.cumsum(n)[:-1]])
    return row, first[row] + np.arange(row.shape[0], dtype=np.int64) - offset[row]


def _box_distance(boxes: _Boxes, box: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(N,) distance from points ``x`` (N, 3) to boxes ``box`` (N,) (0 inside)."""
    local = np.einsum("nij,ni->nj", boxes.axes[box], x - boxes.centre[box])
    return np.linalg.norm(np.maximum(np.abs(local) - boxes.half[box], 0.0), axis=1)


@dataclass(frozen=True)
class _Cloud:
    """The samples reordered into small, spatially compact blocks per component.

    Within each component samples are sorted along a Morton (Z-order) curve of
    their box coordinates and cut into runs of ``_BLOCK`` samples, so each block
    is a compact patch with a small bounding sphere.
    """

    points: np.ndarray  # (S, 3) samples, grouped by component, Morton order inside
    source: np.ndarray  # (S,) int64 index of each of them into Samples.points
    count: np.ndarray  # (C,) int64 samples per component
    start: np.ndarray  # (B + 1,) sample offsets of the blocks
    block_start: np.ndarray  # (C + 1,) block offsets of the components
    block_centre: np.ndarray  # (B, 3)
    block_radius: np.ndarray  # (B,)

    @staticmethod
    def of(samples: Samples, unit: np.ndarray) -> _Cloud:
        """Blocks from ``unit`` (S, 3), the samples' coordinates in their boxes."""
        q = np.clip(unit * 1023.0, 0, 1023).astype(np.int64)
        # Samples are grouped by component already: one sort on (component, Morton).
        order = np.argsort(samples.component << 30 | _morton3(q), kind="stable")
        points = np.take(samples.points, order, axis=0)
        counts = samples.counts
        nblk = -(-counts // _BLOCK)
        block_start = np.concatenate([[0], np.cumsum(nblk)]).astype(np.int64)
        bcomp, k = _expand(np.zeros(counts.shape[0], np.int64), nblk)
        first = samples.start[bcomp] + k * _BLOCK
        start = np.append(first, samples.n_samples).astype(np.int64)
        size = np.diff(start)
        centre = np.add.reduceat(points, first, axis=0) / size[:, None]
        dist = np.linalg.norm(points - np.repeat(centre, size, axis=0), axis=1)
        radius = np.maximum.reduceat(dist, first)
        return _Cloud(points, order.astype(np.int64), counts, start, block_start, centre, radius)


def _index(samples: Samples) -> tuple[_Boxes, _Cloud]:
    """Boxes and blocks of the samples, for the pairwise narrow phase and the repair."""
    boxes, unit = _Boxes.of(samples)
    return boxes, _Cloud.of(samples, unit)


_BLOCK = 16  # samples per block: of 8, 16 and 32, best or near it on BrainStem and the lamp


def _morton3(q: np.ndarray) -> np.ndarray:
    """(N,) Z-order key of (N, 3) integer coordinates in [0, 1024)."""
    key = np.zeros(q.shape[0], np.int64)
    for axis in range(3):
        # Spread the 10 bits of x two zeros apart (the classic magic-number steps).
        x = q[:, axis]
        x = (x | (x << 16)) & 0x030000FF
        x = (x | (x << 8)) & 0x0300F00F
        x = (x | (x << 4)) & 0x030C30C3
        x = (x | (x << 2)) & 0x09249249
        key |= x << axis
    return key
