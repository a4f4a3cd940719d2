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

The broad phase is in :mod:`usdrig.rig.contact_broad`, the narrow phase in
:mod:`usdrig.rig.contact_narrow`; this module builds the graph and repairs it.
Measurements behind the choices: docs/contact.md.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from usdrig import tolerances
from usdrig.rig.components import Model
from usdrig.rig.contact_broad import _Boxes, _candidate_pairs
from usdrig.rig.contact_narrow import (
    _Cloud,
    _cloud_contacts,
    _index,
    _intra_pairs_estimate,
    _narrow,
    _Near,
)
from usdrig.rig.sampling import Samples, model_diagonal

__all__ = ["CONTACT", "PROXIMITY", "ContactGraph", "contact_graph", "graph_report"]

CONTACT = 0  # surfaces within epsilon
PROXIMITY = 1  # added by the repair: nearest piece of a floating piece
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
    # (T, 3) int64 rows (edge, side, sample), sorted: the samples ``touch``
    # counts, side 0 of node i, side 1 of node j, as indices into the samples'
    # points. The collapse reads them to count a part's samples near a cluster
    # once however many of its members they touch. Empty: not recorded.
    touching: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int64))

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
        if self.touching.ndim != 2 or self.touching.shape[1] != 3:
            raise ValueError("ContactGraph touching must be (T, 3) rows (edge, side, sample)")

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
        From :func:`usdrig.rig.sampling.sample_components`: ``points`` (S, 3),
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
        touching=near.touching[np.lexsort(near.touching.T[::-1])],
    )


def _pieces(n: int, pairs: np.ndarray) -> tuple[int, np.ndarray]:
    """Connected pieces of ``n`` nodes under ``pairs`` (P, 2), numbered by first node."""
    g = coo_matrix((np.ones(pairs.shape[0], np.int8), (pairs[:, 0], pairs[:, 1])), (n, n))
    k, label = connected_components(g, directed=False)
    _, first = np.unique(label, return_index=True)
    rank = np.empty(k, np.int64)
    rank[np.argsort(first)] = np.arange(k)
    return int(k), rank[label]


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
