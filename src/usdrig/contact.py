"""The contact graph: which components touch (section 2 of the method).

Node ``i`` is component ``i``. Edge ``(i, j)`` means some sample of ``i`` and
some sample of ``j`` lie within epsilon of each other (epsilon relative to the
model's bounding-box diagonal). No phase loops over pairs of components:

1. Broad phase. An oriented bounding box per component (PCA of its samples),
   grown by epsilon / 2 on every side; candidate pairs from a KD-tree over box
   centres (a pair whose boxes overlap is found from the larger box, within
   twice its radius), then an axis-aligned overlap test and the separating
   axis test of the two oriented boxes, all vectorised over pairs.
2. Narrow phase, one of two that give the same graph:

   ``cloud``
       One radius query over all samples at once, keeping the sample pairs of
       different components. Fastest while the pairs inside components are
       few; it needs no broad phase.
   ``pairs``
       For every candidate pair, the samples of each side inside the other
       side's grown box (blocks of Morton-ordered samples are dropped first by
       their bounding spheres); then all pairs at once through two KD-trees in
       which a fourth coordinate ``pair index * L``, with ``L`` longer than any
       distance in the model, keeps every pair's samples apart from the other
       pairs'. It never produces pairs of samples inside one component, which
       dominate when parts are small next to epsilon.

   An edge's gap is its smallest sample distance, its meeting point the mean
   midpoint of its sample pairs within epsilon (the contact region, where a
   joint pivot belongs), and it counts the distinct samples of each side in
   those pairs.
3. Repair. Real models have floating parts, and a part outside the graph gets
   no bone. While the graph falls into several pieces, every piece but the
   largest is joined to its nearest other piece by sample distance (Boruvka's
   rounds of a minimum spanning forest over the gaps). A piece's nearest piece
   is found with the broad phase and the ``pairs`` narrow phase (nearest
   neighbours only) at a growing radius, doubling from the last round's
   smallest gap: once a piece has any pair within radius ``r``, its smallest
   such pair is its nearest, because every pair within ``r`` is found. These
   are proximity edges; their meeting point is made of every sample within
   ``gap + epsilon`` of the other side and its nearest partner (the tolerance
   ``rigeval.py`` uses for the same repair).

Measurements behind the choices: docs/contact.md.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from usdrig import tolerances
from usdrig.sampling import Samples, model_diagonal
from usdrig.scene import Model

__all__ = ["CONTACT", "PROXIMITY", "ContactGraph", "contact_graph", "graph_report"]

CONTACT = 0  # surfaces within epsilon
PROXIMITY = 1  # added by the repair: nearest piece of a floating piece

# Rows of (pair, sample) handled at once in the narrow phase; bounds its memory
# to some hundred MB however many pairs a model has.
_CHUNK_ROWS = 4_000_000
# Above this many estimated same-component sample pairs per sample, ``auto``
# leaves the whole-cloud query for the pairwise narrow phase. Only speed
# depends on it: on the 13 multi-part shared models the cloud query is as fast
# or faster up to about 8 (BrainStem at 0.5 %: 3.7, 99 ms against 160 ms) and
# slower above (the lamp at 0.5 %: 11; every model at 1 %: 9 to 19).
NARROW_CLOUD_LIMIT = 8.0


@dataclass(frozen=True)
class ContactGraph:
    """Components as nodes, contacts and repair links as edges."""

    n_nodes: int
    edges: np.ndarray  # (E, 2) int64, i < j, sorted lexicographically
    kind: np.ndarray  # (E,) int8 CONTACT or PROXIMITY
    gap: np.ndarray  # (E,) float64 smallest sample distance, model units
    meet: np.ndarray  # (E, 3) float64 where the two components meet
    n_contact_samples: np.ndarray  # (E,) int64 samples (both sides) that make up `meet`
    touch: np.ndarray  # (E, 2) int64 of those, the samples of node i and of node j
    pieces_before_repair: int  # connected pieces of the contact edges alone
    piece_before_repair: np.ndarray  # (C,) int64 piece of each node, numbered by first node
    centroids: np.ndarray  # (C, 3) float64 node centre n_i (mean of the samples)
    areas: np.ndarray  # (C,) float64 surface area of each component
    epsilon: float  # contact distance relative to the diagonal
    epsilon_abs: float  # contact distance, model units
    diagonal: float  # bounding-box diagonal, model units
    n_samples: int
    warnings: tuple[str, ...] = ()
    # Facts for reports: the narrow phase used and per-stage seconds. Not
    # part of the graph; the seconds differ from run to run.
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        e = self.edges.shape[0]
        c = self.n_nodes
        if self.edges.shape != (e, 2) or self.meet.shape != (e, 3):
            raise ValueError("ContactGraph edges must be (E, 2) and meet (E, 3)")
        if (
            self.kind.shape != (e,)
            or self.gap.shape != (e,)
            or self.n_contact_samples.shape != (e,)
            or self.touch.shape != (e, 2)
        ):
            raise ValueError("ContactGraph per-edge arrays disagree in length")
        if self.centroids.shape != (c, 3) or self.areas.shape != (c,):
            raise ValueError("ContactGraph per-node arrays disagree with n_nodes")
        if self.piece_before_repair.shape != (c,):
            raise ValueError("piece_before_repair must have one entry per node")
        if e and (np.any(self.edges[:, 0] >= self.edges[:, 1]) or self.edges.max() >= c):
            raise ValueError("ContactGraph edges must be (i, j) with i < j < n_nodes")

    @property
    def n_edges(self) -> int:
        return int(self.edges.shape[0])

    @property
    def n_contact(self) -> int:
        return int(np.count_nonzero(self.kind == CONTACT))

    @property
    def n_proximity(self) -> int:
        return int(np.count_nonzero(self.kind == PROXIMITY))

    def to_networkx(self):
        """The graph as a ``networkx.Graph``.

        Nodes ``0..C-1`` carry ``centroid`` (3,) and ``area``; edges carry
        ``kind`` ("contact" or "proximity"), ``gap``, ``meet`` (3,),
        ``n_contact_samples`` and ``touch`` (samples of the smaller, larger node).
        """
        import networkx as nx

        g = nx.Graph()
        g.add_nodes_from(
            (i, {"centroid": self.centroids[i], "area": float(self.areas[i])})
            for i in range(self.n_nodes)
        )
        names = ("contact", "proximity")
        g.add_edges_from(
            (
                int(i),
                int(j),
                {
                    "kind": names[int(k)],
                    "gap": float(d),
                    "meet": m,
                    "n_contact_samples": int(n),
                    "touch": (int(t[0]), int(t[1])),
                },
            )
            for (i, j), k, d, m, n, t in zip(
                self.edges,
                self.kind,
                self.gap,
                self.meet,
                self.n_contact_samples,
                self.touch,
                strict=True,
            )
        )
        return g


def graph_report(graph: ContactGraph) -> dict:
    """Facts about a contact graph for ``usdrig inspect --graph``; JSON-able values.

    Returns
    -------
    dict
        ``nodes``, ``contact_edges``, ``proximity_edges``,
        ``pieces_before_repair``, ``epsilon`` (``relative``, ``absolute``),
        ``samples``.
    """
    return {
        "nodes": graph.n_nodes,
        "contact_edges": graph.n_contact,
        "proximity_edges": graph.n_proximity,
        "pieces_before_repair": graph.pieces_before_repair,
        "epsilon": {"relative": graph.epsilon, "absolute": graph.epsilon_abs},
        "samples": graph.n_samples,
    }


def contact_graph(
    model: Model,
    samples: Samples,
    *,
    epsilon: float = tolerances.CONTACT_EPSILON,
    narrow_phase: str = "auto",
) -> ContactGraph:
    """Build the contact graph of a model's components and repair it to one piece.

    Parameters
    ----------
    model : Model
        The model the samples were taken from; gives the bounding-box diagonal.
    samples : Samples
        From :func:`usdrig.sampling.sample_components`: ``points`` (S, 3),
        ``start`` (C + 1,).
    epsilon : float
        Contact distance relative to the bounding-box diagonal.
    narrow_phase : {"auto", "cloud", "pairs"}
        How sample pairs within epsilon are found; all give the same graph.
        ``cloud``: one radius query over the whole sample cloud, keeping pairs
        of different components. ``pairs``: broad phase, then each candidate
        pair's two sides against each other (never touches pairs of samples
        inside one component). ``auto`` takes ``cloud`` unless the estimated
        pairs inside components exceed ``NARROW_CLOUD_LIMIT`` per sample
        (parts small next to epsilon, or a large epsilon); the faster of the
        two on the shared models either side of that limit.

    Returns
    -------
    ContactGraph
        Contact edges (``kind`` 0) where samples lie within ``epsilon``, then
        proximity edges (``kind`` 1) joining floating pieces, so that the graph
        is connected. ``warnings`` says how many pieces were joined.

    Raises
    ------
    ValueError
        If ``epsilon`` is not positive, ``narrow_phase`` unknown, or the samples
        do not match the model.
    """
    if not epsilon > 0:
        raise ValueError("epsilon must be positive")
    t0 = time.perf_counter()
    if narrow_phase not in ("auto", "cloud", "pairs"):
        raise ValueError(f"unknown narrow phase {narrow_phase!r}; use auto, cloud or pairs")
    n = model.n_components
    if samples.n_components != n:
        raise ValueError(f"samples are of {samples.n_components} components, model has {n}")
    diag = model_diagonal(model)
    eps = epsilon * diag
    if n == 0:
        return _graph(
            samples, np.zeros((0, 2), np.int64), np.zeros(0, np.int8), _Near.empty(0),
            piece=np.zeros(0, np.int64), n_pieces=0, epsilon=epsilon, diag=diag,
            warnings=samples.warnings, info={},
        )  # fmt: skip
    if narrow_phase == "auto":
        per_sample = _intra_pairs_estimate(samples, eps) / max(samples.n_samples, 1)
        narrow_phase = "cloud" if per_sample <= NARROW_CLOUD_LIMIT else "pairs"
    boxes = cloud = None
    if narrow_phase == "cloud":
        c_pairs, c_near = _cloud_contacts(samples, eps)
    else:
        boxes, cloud = _index(samples)
        cand = _candidate_pairs(boxes, eps)
        near = _narrow(cloud, boxes, cand, np.full(cand.shape[0], eps), diag)
        hit = near.count.sum(axis=1) > 0
        c_pairs, c_near = cand[hit], near.take(hit)
    n_pieces, piece = _pieces(n, c_pairs)
    t1 = time.perf_counter()

    p_pairs, p_near = np.zeros((0, 2), np.int64), _Near.empty(0)
    if n_pieces > 1:
        if boxes is None:
            boxes, cloud = _index(samples)
        p_pairs, p_gap = _repair(cloud, boxes, piece, eps, diag)
        p_near = _narrow(cloud, boxes, p_pairs, p_gap + eps, diag, nearest=True)

    pairs = np.concatenate([c_pairs, p_pairs])
    kind = np.concatenate(
        [np.full(c_pairs.shape[0], CONTACT, np.int8), np.full(p_pairs.shape[0], PROXIMITY, np.int8)]
    )
    allnear = _Near.concat(c_near, p_near)
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    warnings = samples.warnings
    if n_pieces > 1:
        floating = int(n - np.bincount(piece).max())
        warnings += (
            f"the contact graph fell into {n_pieces} pieces at epsilon {epsilon:.2%} of the "
            f"diagonal; {p_pairs.shape[0]} proximity edges join {floating} floating components "
            f"to the rest (largest gap {float(p_near.gap.max()) / diag:.2%} of the diagonal)",
        )
    info = {
        "narrow_phase": narrow_phase,
        "seconds": {"contacts": t1 - t0, "repair": time.perf_counter() - t1},
    }
    return _graph(
        samples, pairs[order], kind[order], allnear.take(order), piece=piece,
        n_pieces=n_pieces, epsilon=epsilon, diag=diag, warnings=warnings, info=info,
    )  # fmt: skip


def _graph(
    samples: Samples,
    pairs: np.ndarray,
    kind: np.ndarray,
    near: _Near,
    *,
    piece: np.ndarray,
    n_pieces: int,
    epsilon: float,
    diag: float,
    warnings: tuple[str, ...],
    info: dict,
) -> ContactGraph:
    return ContactGraph(
        n_nodes=samples.n_components,
        edges=pairs.astype(np.int64),
        kind=kind,
        gap=near.gap,
        meet=near.meet,
        n_contact_samples=near.count.sum(axis=1),
        touch=near.count,
        pieces_before_repair=int(n_pieces),
        piece_before_repair=piece.astype(np.int64),
        centroids=samples.centroid,
        areas=samples.area,
        epsilon=float(epsilon),
        epsilon_abs=float(epsilon * diag),
        diagonal=float(diag),
        n_samples=samples.n_samples,
        warnings=warnings,
        info=info,
    )


def _pieces(n: int, pairs: np.ndarray) -> tuple[int, np.ndarray]:
    """Connected pieces of ``n`` nodes under ``pairs`` (P, 2), numbered by first node."""
    g = coo_matrix((np.ones(pairs.shape[0], np.int8), (pairs[:, 0], pairs[:, 1])), (n, n))
    k, label = connected_components(g, directed=False)
    _, first = np.unique(label, return_index=True)
    rank = np.empty(k, np.int64)
    rank[np.argsort(first)] = np.arange(k)
    return int(k), rank[label]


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
    for c, side in enumerate((ia, ib)):  # distinct samples of each side
        k = np.sort(edge * s + side)
        first = np.r_[True, k[1:] != k[:-1]]
        count[:, c] = np.bincount(k[first] // s, minlength=e)
    n_close = np.bincount(edge, minlength=e)
    mid = 0.5 * (pa + pb)
    meet = np.stack([np.bincount(edge, weights=mid[:, k], minlength=e) for k in range(3)], axis=1)
    return pairs, _Near(gap, count, meet / n_close[:, None])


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


# -- narrow phase -----------------------------------------------------------------------


@dataclass(frozen=True)
class _Near:
    """Narrow-phase result per pair."""

    gap: np.ndarray  # (P,) smallest sample distance within the radius, inf if none
    count: np.ndarray  # (P, 2) int64 samples of side a, side b with a partner within the radius
    meet: np.ndarray  # (P, 3) mean midpoint of those samples and partners (nan if none)

    @staticmethod
    def empty(p: int) -> _Near:
        return _Near(np.full(p, np.inf), np.zeros((p, 2), np.int64), np.full((p, 3), np.nan))

    @staticmethod
    def concat(*parts: _Near) -> _Near:
        return _Near(
            np.concatenate([p.gap for p in parts]),
            np.concatenate([p.count for p in parts]),
            np.concatenate([p.meet for p in parts]),
        )

    def take(self, sel: np.ndarray) -> _Near:
        return _Near(self.gap[sel], self.count[sel], self.meet[sel])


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
    else:
        close = _tree(xa).sparse_distance_matrix(_tree(xb), rmax, output_type="ndarray")
        i, j, d = close["i"], close["j"], close["v"]
        ok = d <= radius[pa[i]]
        i, j, d = i[ok], j[ok], d[ok]
        # Distinct samples of either side with a partner within the radius.
        for c, (side_pair, idx) in enumerate(((pa, i), (pb, j))):
            flag = np.zeros(side_pair.shape[0], bool)
            flag[idx] = True
            count[:, c] = np.bincount(side_pair[flag], minlength=p)
    qp = pa[i]
    np.minimum.at(gap, qp, d)
    # Meeting point: mean midpoint of the close sample pairs.
    n_close = np.bincount(qp, minlength=p)
    mid = 0.5 * (pts[sa[i]] + pts[sb[j]])
    hit = n_close > 0
    for k in range(3):
        meet[hit, k] = np.bincount(qp, weights=mid[:, k], minlength=p)[hit] / n_close[hit]
    return _Near(gap, count, meet)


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
        return _Cloud(points, counts, start, block_start, centre, radius)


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


# -- repair -----------------------------------------------------------------------------


def _repair(
    cloud: _Cloud, boxes: _Boxes, piece: np.ndarray, eps: float, diag: float
) -> tuple[np.ndarray, np.ndarray]:
    """Proximity edges joining the pieces into one: Boruvka rounds over sample gaps.

    Parameters
    ----------
    piece : (C,) int64
        Piece of each component before repair.

    Returns
    -------
    pairs : (K - 1, 2) int64 components joined, ``a < b``
    gap : (K - 1,) float64 their sample distance
    """
    label = piece.copy()
    out_pairs: list[np.ndarray] = []
    out_gap: list[float] = []
    reach = 2.0 * eps  # pieces are farther apart than eps, else they would touch
    weight = cloud.count
    while True:
        k = int(label.max()) + 1 if label.size else 0
        if k <= 1:
            break
        size = np.bincount(label, weights=weight, minlength=k)
        # Every piece but the largest looks for its nearest piece: each such
        # edge is a minimum edge out of a piece, so it belongs to the forest,
        # and the largest piece is reached through the others.
        unresolved = np.ones(k, bool)
        unresolved[int(np.argmax(size))] = False
        best_gap = np.full(k, np.inf)
        best_pair = np.zeros((k, 2), np.int64)
        r = reach
        while unresolved.any():
            comps = np.flatnonzero(unresolved[label])
            pairs = _candidate_pairs(boxes, r, comps)
            pairs = pairs[label[pairs[:, 0]] != label[pairs[:, 1]]]
            near = _narrow(cloud, boxes, pairs, np.full(pairs.shape[0], r), diag, nearest=True)
            hit = np.isfinite(near.gap)
            pairs, gap = pairs[hit], near.gap[hit]
            for side in (0, 1):
                pc = label[pairs[:, side]]
                sel = unresolved[pc]
                _keep_best(best_gap, best_pair, pc[sel], gap[sel], pairs[sel])
            unresolved &= ~(best_gap <= r)
            if r > 4.0 * diag:  # every pair of samples is within r by now
                break
            r *= 2.0
        chosen = np.flatnonzero(np.isfinite(best_gap))
        order = np.lexsort((best_pair[chosen, 1], best_pair[chosen, 0], best_gap[chosen]))
        parent = np.arange(k)
        merged = False
        for c in chosen[order]:  # one edge per piece, at most K per round
            a, b = best_pair[c]
            ra, rb = _root(parent, int(label[a])), _root(parent, int(label[b]))
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
                out_pairs.append(best_pair[c])
                out_gap.append(float(best_gap[c]))
                merged = True
        if not merged:  # no samples at all on the other pieces; cannot happen with Samples
            break
        reach = max(reach, float(best_gap[chosen].min()))
        while not np.array_equal(parent, parent[parent]):  # flatten: parent = root
            parent = parent[parent]
        _, label = np.unique(parent[label], return_inverse=True)
        label = label.astype(np.int64)
    if not out_pairs:
        return np.zeros((0, 2), np.int64), np.zeros(0)
    return np.array(out_pairs, np.int64).reshape(-1, 2), np.array(out_gap)


def _root(parent: np.ndarray, x: int) -> int:
    """Union-find root of ``x``, halving the path on the way."""
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = int(parent[x])
    return x


def _keep_best(
    best_gap: np.ndarray,
    best_pair: np.ndarray,
    piece: np.ndarray,
    gap: np.ndarray,
    pairs: np.ndarray,
) -> None:
    """Lower ``best_gap`` / ``best_pair`` per piece; ties go to the smallest pair (a, b)."""
    if piece.shape[0] == 0:
        return
    order = np.lexsort((pairs[:, 1], pairs[:, 0], gap, piece))
    piece, gap, pairs = piece[order], gap[order], pairs[order]
    first = np.r_[True, piece[1:] != piece[:-1]]
    piece, gap, pairs = piece[first], gap[first], pairs[first]
    old = best_gap[piece]
    old_pair = best_pair[piece]
    better = (gap < old) | (
        (gap == old)
        & (
            (pairs[:, 0] < old_pair[:, 0])
            | ((pairs[:, 0] == old_pair[:, 0]) & (pairs[:, 1] < old_pair[:, 1]))
        )
    )
    best_gap[piece[better]] = gap[better]
    best_pair[piece[better]] = pairs[better]
