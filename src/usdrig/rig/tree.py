"""From clusters to a joint tree: root, tree extraction, joint pivots (method 3 and 4).

- Root: the cluster holding the contact-graph node of highest betweenness
  centrality (the paper found betweenness best among the centralities it tried).
- Tree: the cluster graph's maximum spanning tree, edges weighted by how many
  surface samples are in contact across them, oriented away from the root. If
  the collapse criteria removed every cycle the cluster graph already is that
  tree; otherwise the strongest physical attachments become the parent links.
- Pivots: a joint sits where its cluster's parts meet its parent's parts (the
  contact-weighted mean of the meeting points of the contact edges between the
  two clusters), not at the cluster's centroid; a pivot away from the meeting
  region tears the model apart when the joint rotates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, minimum_spanning_tree, shortest_path
from scipy.spatial import cKDTree

from usdrig import tolerances
from usdrig.core.shape import LimbAxis, in_middle, limb_axis
from usdrig.rig.symmetry import CENTRE, SIDE_A, SIDE_B


@dataclass(frozen=True)
class JointTree:
    """A tree over clusters, parents first."""

    order: np.ndarray  # (K,) cluster id of each joint, root first, parents before children
    parents: np.ndarray  # (K,) int64 joint index of the parent, -1 for the root
    pivots: np.ndarray  # (K, 3) joint positions
    root_node: int  # the contact-graph node the root was chosen by


def betweenness(
    n: int, edges: np.ndarray, lengths: np.ndarray, sources: int = tolerances.BETWEENNESS_SOURCES
) -> np.ndarray:
    """(n,) betweenness centrality estimated from shortest-path trees.

    For each of up to ``sources`` source nodes (all of them on small graphs,
    otherwise evenly spaced node ids), a shortest-path tree is computed with
    scipy (C speed) and every node is credited with the number of nodes below
    it in that tree: the pairs whose shortest path runs through it. This is
    Brandes' accumulation with one shortest path per pair, so ties between
    equally short paths are broken arbitrarily; sampling sources is the
    standard approximation of Brandes & Pich (2007).

    Parameters
    ----------
    edges : (E, 2) int
    lengths : (E,) float, positive edge lengths
    """
    if n <= 2 or edges.shape[0] == 0:
        return np.zeros(n)
    w = np.maximum(lengths, 1e-12)
    g = coo_matrix((w, (edges[:, 0], edges[:, 1])), shape=(n, n)).tocsr()
    src = np.arange(n) if n <= sources else np.linspace(0, n - 1, sources).round().astype(int)
    dist, pred = shortest_path(g, directed=False, indices=src, return_predecessors=True)
    score = np.zeros(n)
    for row in range(src.shape[0]):
        p = pred[row]
        has = p >= 0
        # Depth of every node in its shortest-path tree, by pointer doubling.
        depth = has.astype(np.int64)
        up = np.where(has, p, np.arange(n))
        while True:
            step = depth[up]
            if not step.any():
                break
            depth = depth + step
            up = up[up]
        below = np.isfinite(dist[row]).astype(np.float64)
        kids = np.flatnonzero(has)
        kd = depth[kids]
        # Deepest first, one level at a time: every child is added to its
        # parent before the parent's own count moves up.
        order = kids[np.argsort(-kd, kind="stable")]
        levels = np.flatnonzero(np.diff(-depth[order])) + 1
        for group in np.split(order, levels):
            np.add.at(below, p[group], below[group])
        below[src[row]] = 0.0
        score += np.maximum(below - 1.0, 0.0)  # a node is not between a pair it ends
    return score


def build_tree(
    labels: np.ndarray,
    n_clusters: int,
    node_edges: np.ndarray,
    node_meet: np.ndarray,
    node_weight: np.ndarray,
    node_centres: np.ndarray,
    node_areas: np.ndarray,
    central: np.ndarray | None = None,
    sides: np.ndarray | None = None,
    cuts: list[tuple[int, int]] | None = None,
    legs: np.ndarray | None = None,
    points: tuple[np.ndarray, np.ndarray] | None = None,
    up: int | None = None,
    contact: float = 0.0,
    twins: np.ndarray | None = None,
) -> JointTree:
    """Root, spanning tree and pivots of a clustering.

    Parameters
    ----------
    labels : (C,) cluster of every contact-graph node
    n_clusters : K
    node_edges : (E, 2) contact-graph edges (contact and proximity)
    node_meet : (E, 3) where the two components of each edge meet
    node_weight : (E,) contact strength of each edge (contact samples; > 0)
    node_centres : (C, 3) component centres
    node_areas : (C,) component areas
    central : (K,) bool, optional
        Clusters on the mirror plane of a symmetric model. The edges between
        two of them join the tree first (by contact, as all edges), so the
        trunk is one subtree and a limb never carries a piece of it: BrainStem's
        neck ring touches both halves of its chest, more than the spine below
        it, and had hung the head and the right arm from the left half.
    sides : (K,) int, optional
        Each cluster's side bits (1 the mirror plane, 2 and 4 its two sides).
        An edge between a cluster of one side only and one of the other joins
        the tree after every other edge: a limb hangs from the trunk, not from
        its mirror twin (Kenney blocky's box legs press against each other
        more than against its torso, and one leg had been the other's parent).
    cuts : (cluster, cluster) pairs, optional
        The two pieces of a part the rig cut (a forearm and its upper arm, a
        leg and the body it was cut out of): their edge joins the tree first,
        so the cut-out piece hangs from the rest of its part, a chain from the
        trunk, whatever else it presses against (Kenney blocky's box forearm
        touches its torso more than its upper arm, and had hung from it).
    legs : (K,) bool, optional
        Clusters that carry the body to the ground
        (:func:`usdrig.rig.clustering.carries_to_ground`). An edge between
        one and a cluster that does not, both off the plane, joins the
        tree after every edge but those across the plane: an arm hanging
        against a leg hangs from the trunk it leaves, and the leg too, not
        one from the other (a toy's box arm pressed along its thigh, whose
        contact is its largest, had carried the whole leg). A part touching
        only a leg (a holster, a knee pad) still hangs from it.
    points : ((S, 3) surface samples, (S,) component of each), optional
        With *sides*: an edge between the trunk (a cluster on the plane) and
        a limb cluster (off it, at least ``LIMB_ALONG_ELONGATION`` times as
        long as thick) that it meets in the middle half of the limb's
        length, along a strip of its side (:class:`_Along`), joins the tree
        after every edge but those across the plane, as an arm's edge with a
        leg, when the limb's end meets a root piece of its own side: a
        cluster off the plane that touches the trunk and is not elongated
        itself (a shoulder ball). Then so do the limb's other edges to the
        trunk (a belt its lower end rests on). A limb hangs from the part at
        its end, not from one it lies along: a toy's arm hanging flush
        against its torso's side below a shoulder ball touches the torso
        most, and had swung about its middle. Where the limb's end meets the
        trunk itself (a block arm under a head) nothing changes.
    up : int, optional
        The up axis' index. With *points*, a limb cluster that hangs along
        the trunk it hangs from (lies along it, its axis rising at least
        ``LIMB_ALONG_HANGING``; a leaf, with no joint below it, within 30
        degrees of straight down, ``LIMB_ALONG_HANGING_LEAF``) pivots at its
        higher end instead of the middle of the contact, where it meets the
        trunk's extent along it. A box arm hanging flush against a torso had
        turned about its middle, its top swinging into the torso as its
        bottom swung out; held at the top it swings as a pendulum, as a
        shoulder holds an arm. (The end away from the joints below it is no
        surer: a weapon lying along a hanging arm pivots half way down it,
        and a shoulder ball can hang from its arm.)
    contact : float
        The contact distance (model units) that tells which samples of a
        limb touch a part: a limb lies along a part when those samples span
        at least ``LIMB_ALONG_SPAN`` of its length (:class:`_Along`).
    twins : (C,) int, optional
        With *central*: each contact-graph node's mirror twin
        (:func:`usdrig.rig.symmetry.mirror_twins`; itself on the plane, -1
        for none). Two limbs holding mirror twins (a forearm and its twin)
        hang from one trunk cluster, the one their contacts with, summed over
        both, are largest (:func:`_mirrored_limbs_share_a_parent`).
    """
    c = labels.shape[0]
    ends = node_centres[node_edges]
    lengths = np.linalg.norm(ends[:, 0] - ends[:, 1], axis=1)
    bc = betweenness(c, node_edges, lengths)
    root_node = int(np.argmax(bc)) if c else 0  # argmax takes the lowest id on ties
    root = int(labels[root_node])
    if n_clusters == 1:
        cen = _weighted_centroid(labels, node_centres, node_areas, 1)
        return JointTree(np.zeros(1, np.int64), -np.ones(1, np.int64), cen, root_node)
    # Cluster adjacency with summed weights and weighted meeting points.
    a, b = labels[node_edges[:, 0]], labels[node_edges[:, 1]]
    cross = a != b
    lo, hi = np.minimum(a, b)[cross], np.maximum(a, b)[cross]
    key = lo * n_clusters + hi
    uk, inv = np.unique(key, return_inverse=True)
    wsum = np.bincount(inv, node_weight[cross], uk.size)
    meet = (
        np.stack(
            [np.bincount(inv, node_weight[cross] * node_meet[cross, d], uk.size) for d in range(3)],
            axis=1,
        )
        / wsum[:, None]
    )
    ca, cb = np.divmod(uk, n_clusters)
    # Maximum spanning tree = minimum spanning tree of (max + 1 - w); deterministic.
    cost = (wsum.max() + 1.0) - wsum
    if central is not None:
        cost = cost + np.where(central[ca] & central[cb], 0.0, wsum.max() + 1.0)
    if sides is not None:
        one_side = (sides == SIDE_A) | (sides == SIDE_B)
        across = one_side[ca] & one_side[cb] & (sides[ca] != sides[cb])
        cost = cost + np.where(across, 2.0 * (wsum.max() + 1.0), 0.0)
    if legs is not None and sides is not None and sides.any():
        # off the plane: of one side, or of none (a piece whose twin the
        # sampling missed, a weapon)
        off = (sides & CENTRE) == 0
        arm_leg = off[ca] & off[cb] & (legs[ca] != legs[cb])
        cost = cost + np.where(arm_leg, wsum.max() + 1.0, 0.0)
    along = None
    if points is not None and sides is not None and sides.any():
        along = _Along(_limb_axes(labels, points, (sides & CENTRE) == 0), labels, points, contact)
        late = _lies_along(ca, cb, meet, along, sides)
        cost = cost + np.where(late, wsum.max() + 1.0, 0.0)
    if cuts:
        ends = np.array(cuts, np.int64).reshape(-1, 2)
        keys = np.minimum(ends[:, 0], ends[:, 1]) * n_clusters + np.maximum(ends[:, 0], ends[:, 1])
        # below every other edge's cost (at least 1)
        cost = np.where(np.isin(uk, keys[ends[:, 0] != ends[:, 1]]), 0.5, cost)
    mst = minimum_spanning_tree(coo_matrix((cost, (ca, cb)), shape=(n_clusters,) * 2)).tocoo()
    rows, cols = mst.row.astype(np.int64), mst.col.astype(np.int64)
    if twins is not None and central is not None:
        rows, cols = _mirrored_limbs_share_a_parent(
            rows, cols, root, n_clusters, labels, twins, central, ca, cb, wsum
        )
    ones = np.ones(rows.shape[0])
    sym = coo_matrix(
        (np.r_[ones, ones], (np.r_[rows, cols], np.r_[cols, rows])),
        shape=(n_clusters,) * 2,
    ).tocsr()
    order, pred = breadth_first_order(sym, root, directed=False, return_predecessors=True)
    if order.shape[0] != n_clusters:  # pragma: no cover - the contact graph is connected
        raise ValueError("cluster graph is not connected")
    index = -np.ones(n_clusters, np.int64)
    index[order] = np.arange(n_clusters)
    parents = np.where(pred[order] >= 0, index[np.maximum(pred[order], 0)], -1)
    parents[0] = -1
    # Pivot of a joint: where its cluster meets its parent's cluster.
    lookup = {(int(x), int(y)): i for i, (x, y) in enumerate(zip(ca, cb, strict=True))}
    pivots = np.empty((n_clusters, 3))
    cen = _weighted_centroid(labels, node_centres, node_areas, n_clusters)
    pivots[0] = cen[root]
    for k in range(1, n_clusters):
        u, v = int(order[k]), int(order[parents[k]])
        pivots[k] = meet[lookup[(min(u, v), max(u, v))]]
    if along is not None and along.axes and up is not None:
        pivots = _held_at_the_end(pivots, order, parents, along, (sides & CENTRE) != 0, up)
    return JointTree(order.astype(np.int64), parents.astype(np.int64), pivots, root_node)


def _mirrored_limbs_share_a_parent(
    rows: np.ndarray,
    cols: np.ndarray,
    root: int,
    n_clusters: int,
    labels: np.ndarray,
    twins: np.ndarray,
    central: np.ndarray,
    ca: np.ndarray,
    cb: np.ndarray,
    wsum: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The spanning tree's edges (*rows*, *cols*) with mirrored limbs hung from
    one trunk cluster.

    A limb is the subtree of a cluster off the trunk (not *central*) whose
    parent is on it. Two limbs that hold a pair of mirror twins are mirrored
    limbs, even when their first pieces are not twins (the KayKit
    Barbarian's upper arms, one strapped, differ in area by 42 %), and the
    maximum-contact tree, reading each alone, had hung its right arm from
    the hips' cluster (247 contact samples against 205 with the chest) and
    its left from the chest (531 against 293): when the spine bent, the right
    arm stayed behind. Both now hang from the trunk cluster both touch whose
    contact summed over the two is largest (the chest, 736 against 540);
    where no trunk cluster touches both, the tree stays as it is.
    """
    adj: list[set[int]] = [set() for _ in range(n_clusters)]
    for u, v in zip(rows.tolist(), cols.tolist(), strict=True):
        adj[u].add(v)
        adj[v].add(u)
    tree = coo_matrix((np.ones(rows.shape[0]), (rows, cols)), shape=(n_clusters,) * 2)
    order, parent = breadth_first_order(tree, root, directed=False, return_predecessors=True)
    # first cluster off the trunk above each cluster (-1 on the trunk);
    # breadth first, a parent comes before its children
    limb = -np.ones(n_clusters, np.int64)
    for u in order.tolist():
        p = int(parent[u])
        if central[u] or p < 0:
            continue
        limb[u] = u if central[p] else limb[p]
    weight = {(int(x), int(y)): float(w) for x, y, w in zip(ca, cb, wsum, strict=True)}

    def w(x: int, y: int) -> float:
        return weight.get((min(x, y), max(x, y)), 0.0)

    node = np.flatnonzero((twins >= 0) & (twins != np.arange(labels.shape[0])))
    la, lt = limb[labels[node]], limb[labels[twins[node]]]
    keep = (la >= 0) & (lt >= 0) & (la != lt)
    pairs = np.unique(np.c_[np.minimum(la, lt), np.maximum(la, lt)][keep], axis=0)
    for x, y in pairs.tolist():
        px, py = int(parent[x]), int(parent[y])
        if px == py:
            continue
        best = max(
            (q for q in (px, py) if w(x, q) > 0 and w(y, q) > 0),
            key=lambda q: (w(x, q) + w(y, q), -q),
            default=None,
        )
        if best is None:
            continue
        for z, pz in ((x, px), (y, py)):
            if pz != best:
                adj[z].discard(pz)
                adj[pz].discard(z)
                adj[z].add(best)
                adj[best].add(z)
                parent[z] = best
    out = sorted({(min(u, v), max(u, v)) for u in range(n_clusters) for v in adj[u]})
    e = np.array(out, np.int64).reshape(-1, 2)
    return e[:, 0], e[:, 1]


def _limb_axes(
    labels: np.ndarray, points: tuple[np.ndarray, np.ndarray], off: np.ndarray
) -> dict[int, LimbAxis]:
    """The long axis of every cluster off the plane (*off*) at least
    ``LIMB_ALONG_ELONGATION`` times as long as thick."""
    pts, comp = points
    cl = labels[comp]
    order = np.argsort(cl, kind="stable")
    bounds = np.searchsorted(cl[order], np.arange(off.shape[0] + 1))
    out = {}
    for k in np.flatnonzero(off).tolist():
        ax = limb_axis(pts[order[bounds[k] : bounds[k + 1]]])
        if ax is not None:
            out[k] = ax
    return out


class _Along:
    """Which limb clusters lie along which others: the limb's samples within
    the contact distance of the other's span at least ``LIMB_ALONG_SPAN`` of
    the limb's length (a strip down its side), rather than a ring round one
    place of it (an arm sunk into a torso's side, a leg into a pelvis)."""

    def __init__(
        self,
        axes: dict[int, LimbAxis],
        labels: np.ndarray,
        points: tuple[np.ndarray, np.ndarray],
        contact: float,
    ) -> None:
        self.axes = axes
        self.pts, comp = points
        self.cl = labels[comp]
        self.contact = contact
        self._trees: dict[int, cKDTree] = {}
        self._spans: dict[tuple[int, int], float] = {}

    def lies_along(self, limb: int, other: int, meet: np.ndarray) -> bool:
        """*limb* (a key of the axes) meets *other* in the middle half of its
        length, along a strip."""
        ax = self.axes[limb]
        if not in_middle(float(ax.at(meet))):
            return False
        key = (limb, other)
        if key not in self._spans:
            if other not in self._trees:
                self._trees[other] = cKDTree(self.pts[self.cl == other])
            mine = self.pts[self.cl == limb]
            d, _i = self._trees[other].query(mine, distance_upper_bound=self.contact)
            near = mine[np.isfinite(d)]
            t = ax.along(near)
            self._spans[key] = float(np.ptp(t)) / (ax.hi - ax.lo) if near.shape[0] else 0.0
        return self._spans[key] >= tolerances.LIMB_ALONG_SPAN


def _lies_along(
    ca: np.ndarray, cb: np.ndarray, meet: np.ndarray, along: _Along, sides: np.ndarray
) -> np.ndarray:
    """(edges,) bool: the edges between the trunk and a limb cluster that lies
    along it while its end meets a better root for it (see :func:`build_tree`'s
    *points*)."""
    axes = along.axes
    central = (sides & CENTRE) != 0
    n = sides.shape[0]
    # A limb's root piece: off the plane, touching the trunk, and no longer
    # than thick (a shoulder ball; a gun's back piece on its mount is long).
    elongated = np.zeros(n, bool)
    elongated[list(axes)] = True
    root_piece = np.zeros(n, bool)
    for k, o in ((ca, cb), (cb, ca)):
        root_piece[k[~central[k] & central[o] & ~elongated[k]]] = True
    out = np.zeros(ca.shape[0], bool)
    for k, o in ((ca, cb), (cb, ca)):
        # edges to the trunk in the middle of limb cluster k...
        for e in np.flatnonzero(elongated[k] & central[o]).tolist():
            kk = int(k[e])
            if not along.lies_along(kk, int(o[e]), meet[e]):
                continue
            # ...when k's end meets a root piece of its own side: then every
            # edge of k to the trunk joins late (a belt its lower end rests on
            # is no better parent than the torso)
            mine = np.flatnonzero((ca == kk) | (cb == kk))
            for f in mine.tolist():
                other = int(cb[f]) if int(ca[f]) == kk else int(ca[f])
                if (
                    root_piece[other]
                    and sides[other] == sides[kk]
                    and not in_middle(float(axes[kk].at(meet[f])))
                ):
                    ends = np.c_[ca[mine], cb[mine]]
                    out[mine[central[ends].any(axis=1)]] = True
                    break
    return out


def _held_at_the_end(
    pivots: np.ndarray,
    order: np.ndarray,
    parents: np.ndarray,
    along: _Along,
    central: np.ndarray,
    up: int,
) -> np.ndarray:
    """*pivots* with every limb that lies along the trunk pivoting at its root end
    (see :func:`build_tree`'s *up*)."""
    out = pivots.copy()
    for j in range(1, order.shape[0]):
        u, v = int(order[j]), int(order[parents[j]])
        ax = along.axes.get(u)
        if ax is None or not central[v] or not along.lies_along(u, v, pivots[j]):
            continue
        if abs(ax.axis[up]) < tolerances.LIMB_ALONG_HANGING:
            continue  # it lies sideways along the trunk: no end holds it
        if not (parents == j).any() and abs(ax.axis[up]) < tolerances.LIMB_ALONG_HANGING_LEAF:
            continue  # a plate lying aslant on the trunk: no end holds it
        top = bool(ax.axis[up] > 0)  # it hangs from its higher end ("top": the axis' far end)
        tp = ax.along(along.pts[along.cl == v])  # the parent's extent along the limb
        end = min(ax.hi, float(tp.max())) if top else max(ax.lo, float(tp.min()))
        t_now = float(ax.along(pivots[j]))
        out[j] = pivots[j] + (end - t_now) * ax.axis
    return out


def _weighted_centroid(labels, centres, areas, k) -> np.ndarray:
    w = np.maximum(areas, 1e-30)
    s = np.bincount(labels, w, k)
    return (
        np.stack([np.bincount(labels, w * centres[:, d], k) for d in range(3)], axis=1) / s[:, None]
    )
