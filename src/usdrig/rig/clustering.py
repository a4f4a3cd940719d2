"""Graph clustering by edge collapse (section 3 of the method; the paper's 3.3).

Nodes are contact-graph nodes (components); collapsing edge E_ij merges N_i
and N_j into one node with centre n = (n_i + n_j) / 2, quadric Q = Q_i + Q_j
and the union of both nodes' edges. The lowest-cost collapsible edge goes
first, until no edge is collapsible. The history of collapses is kept, so
every contact-graph node knows its cluster.

Cost (Au et al. 2008's skeleton-contraction quadric, as the paper uses it)::

    C(E_ij)   = w1 * C_shape + w2 * C_sample
    C_shape   = F_i(n) + F_j(n),   F_i(p) = p~^T Q_i p~,  p~ = (p, 1)
    Q_i       = sum over edges (i, k) of K_ik^T K_ik,  K_ik = [ [a]_x | -(a x n_i) ]
    C_sample  = |n_i - n_j| * (sum over edges (i, k) of |n_i - n_k|
                               + sum over edges (j, k) of |n_j - n_k|)

with ``a`` the unit direction of edge (i, k). ``C_sample`` sums over both ends
so that the cost of an edge does not depend on which end is called i (the
paper's formula names only i).

Mirror twins (:func:`usdrig.rig.symmetry.mirror_twins`) collapse together:
their contacts are read as the mean of the two sides' and the mirror image of
every collapse follows it at once, so that the greedy order cannot give two
mirrored limbs different joints.

Collapsibility is a :class:`Criteria` object, because the translated
criteria are ambiguous (``docs/rigging.md`` gives the readings measured and the
numbers behind the default). Cycle test (A.2): an edge lies on a cycle of the
current graph iff it bundles several original edges or its one original edge
is not a bridge of the contact graph. Contracting an edge keeps every other
edge's bridge status (in the multigraph sense), so this needs one bridge
computation on the input, not one per collapse.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from usdrig import tolerances


@dataclass(frozen=True)
class Criteria:
    """Which edges may collapse (criterion A of the paper, and our additions).

    An edge is collapsible when any enabled test holds.
    """

    # A.1 "the degree of N_i or N_j is greater than 2": "either" is the literal
    # reading, "both" the branch-preserving one, "" disables it.
    branch: str = "both"
    # A.1 between two nodes on a mirror plane (the spine of a symmetric model:
    # hips, chest, neck, head) too; False keeps the spine's segments apart.
    branch_on_plane: bool = True
    # ...except two nested parts of similar area (at least half the larger's)
    # whose centres are closer than this fraction of the sum of their
    # sphere-equivalent radii, e.g. a head's inner and outer shell.
    nested: float = 0.0
    cycle: bool = True  # A.2: the edge lies on a cycle
    min_area: float = 0.0  # A.3: a node's area below this fraction of the total area
    min_length: float = 0.0  # A.4: edge length below this fraction of the diagonal
    # Ours: the smaller side of the contact is at least this fraction in
    # contact with the other (a bolt or plate sitting on its host); 0 disables.
    # A mirrored part attached to a part of the plane joins it despite the
    # symmetry rule (locks of hair on a head), which stays on the plane.
    attach: float = 0.0
    # Ours: a mirrored leaf (one neighbour) on a part of the mirror plane, with
    # at most this fraction of its area, collapses into it despite the
    # symmetry rule; 0 disables.
    leaf_ratio: float = 0.0
    # Ours: a part with two or more neighbours, all of them touching one host
    # part too (a tuft of hair among others on a head), collapses into that host
    # when it has at most this fraction of the host's area; 0 disables.
    satellite: float = 0.0


@dataclass(frozen=True)
class ClusterInput:
    """A contact graph as the clustering needs it."""

    centres: np.ndarray  # (C, 3) node centres n_i (centroid of the component's samples)
    areas: np.ndarray  # (C,) surface area per component
    samples: np.ndarray  # (C,) int surface samples per component
    edges: np.ndarray  # (E, 2) int64, i < j
    touch: np.ndarray  # (E, 2) samples of edges[:,0] near edges[:,1], and vice versa
    diagonal: float  # bounding-box diagonal of the model
    # (C,) bool: the component reaches the model's lowest point (within
    # MAPPING_GROUND_REACH of its height: a foot, a wheel); None: unknown.
    grounded: np.ndarray | None = None
    # (C,) int: each component's symmetry side bits (usdrig.rig.symmetry.sides)
    # for telling an arm from a leg of one side, also where the collapse itself
    # runs without sides (the low-resolution graph); None: unknown.
    part_sides: np.ndarray | None = None
    # (T, 3) int64 rows (edge, side, sample) naming the samples *touch* counts
    # (:attr:`usdrig.rig.contact.ContactGraph.touching`); None: not known, and
    # a merged cluster's contact is the sum of its members'.
    touching: np.ndarray | None = None

    @property
    def n_nodes(self) -> int:
        return int(self.centres.shape[0])


@dataclass(frozen=True)
class Clustering:
    """The result of collapsing: clusters of contact-graph nodes, and how they were made."""

    labels: np.ndarray  # (C,) int64 cluster per contact-graph node, 0..K-1 by smallest member
    centres: np.ndarray  # (K, 3) collapse centres n of the clusters
    edges: np.ndarray  # (Ek, 2) int64 cluster adjacency, i < j
    # (Ek, 2) contact samples across each cluster edge: each sample once when
    # ClusterInput.touching names them, else the members' counts summed
    touch: np.ndarray
    history: np.ndarray  # (M, 2) int64 (kept, absorbed) contact-graph representatives per collapse
    costs: np.ndarray  # (M,) float64 cost of each collapse

    @property
    def n_clusters(self) -> int:
        return int(self.centres.shape[0])


def _cross_matrix(a: np.ndarray) -> np.ndarray:
    """(N, 3, 3) cross-product matrices [a]_x of (N, 3) vectors."""
    z = np.zeros(a.shape[0])
    return np.stack(
        [
            np.stack([z, -a[:, 2], a[:, 1]], axis=1),
            np.stack([a[:, 2], z, -a[:, 0]], axis=1),
            np.stack([-a[:, 1], a[:, 0], z], axis=1),
        ],
        axis=1,
    )


def initial_quadrics(centres: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(C, 4, 4) Q_i = sum over edges (i, k) of K_ik^T K_ik, vectorised over edges."""
    c = centres.shape[0]
    q = np.zeros((c, 4, 4))
    if edges.shape[0] == 0:
        return q
    for src, dst in ((edges[:, 0], edges[:, 1]), (edges[:, 1], edges[:, 0])):
        d = centres[dst] - centres[src]
        length = np.linalg.norm(d, axis=1)
        ok = length > 0
        a = d[ok] / length[ok, None]
        k = np.concatenate([_cross_matrix(a), -np.cross(a, centres[src[ok]])[:, :, None]], axis=2)
        np.add.at(q, src[ok], np.einsum("eki,ekj->eij", k, k))
    return q


class _State:
    """Mutable collapse state; lives only inside :func:`collapse`."""

    def __init__(
        self,
        inp: ClusterInput,
        sides: np.ndarray | None = None,
        apart: np.ndarray | None = None,
        attach: float = 0.0,
        twins: np.ndarray | None = None,
    ) -> None:
        n = inp.n_nodes
        self.inp = inp
        self.attach = attach  # Criteria.attach, for merge() to keep a host on the plane
        # Per node, {group: side bits} of the apart groups its members are in
        # (see collapse's *apart*): no node may hold both sides of a group.
        self.apart: list[dict[int, int]] = [{} for _ in range(n)]
        if apart is not None:
            codes = apart.reshape(n, -1)  # one column per set of groups
            for a, row in enumerate(codes.tolist()):
                for code in row:
                    if code >= 0:
                        self.apart[a][code // 2] = self.apart[a].get(code // 2, 0) | 1 << (code % 2)
        # Bit mask per node of the symmetry sides its members are on (1 centre,
        # 2 one side, 4 the other; 0 unconstrained).
        self.side = np.zeros(n, np.int64) if sides is None else sides.astype(np.int64).copy()
        self.pos = inp.centres.astype(np.float64).copy()
        self.q = initial_quadrics(inp.centres, inp.edges)
        self.area = inp.areas.astype(np.float64).copy()
        self.samples = inp.samples.astype(np.float64).copy()
        self.total_area = float(inp.areas.sum()) or 1.0
        self.alive = np.ones(n, bool)
        self.parent = np.arange(n)
        # nbr[i][k] = [multiplicity, touch_i, touch_k, n_non_bridge]
        self.nbr: list[dict[int, list[float]]] = [{} for _ in range(n)]
        bridges = _bridges(n, inp.edges)
        for e, (i, j) in enumerate(inp.edges.tolist()):
            nb = 0.0 if (i, j) in bridges else 1.0
            self.nbr[i][j] = [1.0, float(inp.touch[e, 0]), float(inp.touch[e, 1]), nb]
            self.nbr[j][i] = [1.0, float(inp.touch[e, 1]), float(inp.touch[e, 0]), nb]
        # near[i][k]: the samples of node i within the contact distance of node k.
        self.near = _touching_sets(n, inp.edges, inp.touching)
        # Original nodes each node is a satellite of (see Criteria.satellite).
        self.sat_hosts = _satellite_hosts(self.nbr, twins)
        # Per node: every member has a mirror twin across the plane (a piece of
        # a mirrored limb); no member has a twin (an object held on one side).
        tw = np.full(n, -2, np.int64) if twins is None else np.asarray(twins, np.int64)
        self.twinned = ((tw >= 0) & (tw != np.arange(n))).tolist()
        self.twinless = (tw == -1).tolist()
        self.size = np.ones(n, np.int64)
        self.part_side = (
            np.zeros(n, np.int64) if inp.part_sides is None else inp.part_sides.astype(np.int64)
        )
        self.grounded = (
            np.zeros(n, bool)
            if inp.grounded is None
            else carries_to_ground(inp.grounded.astype(bool), self.part_side, inp.edges)
        )
        self.members: list[list[int]] = [[a] for a in range(n)]
        self.history: list[tuple[int, int]] = []
        self.costs: list[float] = []
        self.xyz: list[tuple[float, float, float]] = [tuple(p) for p in self.pos.tolist()]
        self._sums: dict[int, float] = {}

    def sum_lengths(self, i: int) -> float:
        """Sum of node i's edge lengths, cached until i or a neighbour moves."""
        cached = self._sums.get(i)
        if cached is None:
            pi = self.xyz[i]
            cached = sum(math.dist(pi, self.xyz[k]) for k in self.nbr[i])
            self._sums[i] = cached
        return cached

    def cost(self, i: int, j: int, w1: float, w2: float) -> float:
        # Plain floats: numpy's per-call overhead on 3- and 4-vectors dominated
        # clustering time (measured: 266 ms of BrainStem's 553 ms of rigging).
        pi, pj = self.xyz[i], self.xyz[j]
        m = (0.5 * (pi[0] + pj[0]), 0.5 * (pi[1] + pj[1]), 0.5 * (pi[2] + pj[2]), 1.0)
        q = self.q[i] + self.q[j]
        shape = float(np.dot(m, np.dot(q, m)))
        length = math.dist(pi, pj)
        return w1 * shape + w2 * length * (self.sum_lengths(i) + self.sum_lengths(j))

    def _arm_on_leg(self, i: int, j: int) -> bool:
        """Are i and j a leg and an arm off one trunk: off the mirror plane, each
        touching a node of the plane (one node, or two: a torso and a pelvis),
        one reaching the ground and the other not?

        The branch criterion makes one limb of two junctions, and the cycle
        criterion of the edge of a loop (arm, leg and trunk touch each other);
        an arm hanging against a leg (Kenney blocky's box arms press on its box
        legs) is a second limb of the trunk both leave.
        """
        if self.grounded[i] == self.grounded[j]:
            return False
        side = self.part_side
        if (side[i] | side[j]) & _CENTRE_ONLY:
            return False  # a piece of the trunk is no limb
        return self._on_trunk(i) and self._on_trunk(j)

    def _two_limbs(self, i: int, j: int) -> bool:
        """Do the branch and cycle criteria leave i and j apart (an arm against
        a leg, a limb and the object it holds)?"""
        return self._arm_on_leg(i, j) or self._held(i, j)

    def _held(self, i: int, j: int) -> bool:
        """Is one of i and j a piece of a limb and the other an object it
        holds, larger than it?

        A hand holding a shield and a sword that touch each other closes a
        cycle, and the cycle and branch criteria then merged the forearm with
        the shield (the KayKit Knight and Barbarian). Body parts come in
        mirrored pairs; an object in one hand has no mirror image and is no
        piece of the limb: it hangs from the limb as a joint of its own, where
        artists give it one (KayKit's ``handslot``). The object: no member
        has a mirror twin, and it touches no part of the mirror plane (it
        hangs from a limb, not from the trunk). The limb piece: every member
        has a twin across the plane, or none has and it touches a part of the
        plane (an upper arm unlike its twin, the Barbarian's strapped one).
        A small part without a twin on a limb (a strap, a badge) still merges.
        """
        for limb, obj in ((i, j), (j, i)):
            if (
                self.twinless[obj]
                and self.area[obj] > self.area[limb]
                and (self.twinned[limb] or self.twinless[limb] and self._on_trunk(limb))
                and not self._on_trunk(obj)
            ):
                return True
        return False

    def _on_trunk(self, a: int) -> bool:
        """Does node *a* touch a node holding a part of the mirror plane?"""
        side = self.part_side
        return any(int(side[k]) & _CENTRE_ONLY for k in self.nbr[a])

    def _apart(self, i: int, j: int) -> bool:
        """Would joining i and j put both sides of an apart group in one node?"""
        ai, aj = self.apart[i], self.apart[j]
        return bool(ai and aj and any(ai[g] | aj.get(g, 0) == 3 for g in ai))

    def collapsible(self, i: int, j: int, crit: Criteria) -> bool:
        if self._apart(i, j):
            return False
        di, dj = len(self.nbr[i]), len(self.nbr[j])
        mask = self.side[i] | self.side[j]
        if mask in _MIXED_SIDES:
            # Exceptions: a mirrored part that is a small leaf on a part of the
            # plane (an ear or an eye on a head) belongs to it, and so does a
            # mirrored satellite of it (an eye that also touches a brow, the
            # brow touching the head too) or a mirrored part attached to it.
            if mask in (_CENTRE_ONLY | 2, _CENTRE_ONLY | 4):
                for leaf, host in ((i, j), (j, i)):
                    if (
                        crit.leaf_ratio > 0
                        and self._mirrored_leaf_on_plane(leaf, host)
                        and self.area[leaf] <= crit.leaf_ratio * self.area[host]
                    ):
                        return True
                    if (
                        crit.satellite > 0
                        and self._mirrored_satellite_on_plane(leaf, host)
                        and self.area[leaf] <= crit.satellite * self.area[host]
                    ):
                        return True
                    if crit.attach > 0 and self._attached_on_plane(leaf, host, crit.attach):
                        return True
            return False
        if crit.satellite > 0:
            for sat, host in ((i, j), (j, i)):
                # A node that is still one original part, a satellite of the host
                # node (by the input graph, so the last tuft still counts once its
                # neighbours have joined the host).
                if (
                    self.size[sat] == 1
                    and host in self.sat_hosts[sat] | self._absorbed_hosts(sat, host)
                    and self.area[sat] <= crit.satellite * self.area[host]
                ):
                    return True
        if crit.branch == "both" and di > 2 and dj > 2 and not self._two_limbs(i, j):
            if crit.branch_on_plane or mask != _CENTRE_ONLY:
                return True
            if crit.nested > 0:
                small, large = sorted((self.area[i], self.area[j]))
                r = math.sqrt(small / (4 * math.pi)) + math.sqrt(large / (4 * math.pi))
                # Shells of one thing are alike in size; a turret on a hull is not.
                if small >= 0.5 * large and math.dist(self.xyz[i], self.xyz[j]) < crit.nested * r:
                    return True
        if crit.branch == "either" and (di > 2 or dj > 2):
            return True
        e = self.nbr[i][j]
        if crit.cycle and (e[0] > 1 or e[3] > 0) and not self._two_limbs(i, j):
            return True
        if crit.min_area > 0 and min(self.area[i], self.area[j]) < crit.min_area * self.total_area:
            return True
        if crit.min_length > 0:
            if np.linalg.norm(self.pos[i] - self.pos[j]) < crit.min_length * self.inp.diagonal:
                return True
        if crit.attach > 0:
            frac = max(e[1] / max(self.samples[i], 1.0), e[2] / max(self.samples[j], 1.0))
            if frac >= crit.attach:
                return True
        return False

    def mirror_pair(
        self, first: list[int], second: list[int], twins: np.ndarray
    ) -> tuple[int, int] | None:
        """The two nodes whose collapse mirrors the collapse just made of the
        nodes that held *first* and *second*, if any.

        The mirror of a node is the node holding the twins of all its members
        and nothing else (a node on the plane that is its own mirror: the node
        it is now part of); a node with a member without a twin has none. The
        criteria were met by the first pair, and its mirror image is the same
        decision (the contact fractions of twins differ by their sampling), so
        only what keeps the structure is checked: here that the two are
        adjacent, and by :meth:`mirror_allowed` once the first pair has merged.
        """
        ends = []
        for members in (first, second):
            tw = twins[members]
            if (tw < 0).any():
                return None
            image = set(tw.tolist())
            roots = {self._root(t) for t in image}
            if len(roots) != 1:
                return None
            (r,) = roots
            if set(self.members[r]) != image:
                return None
            ends.append(r)
        ti, tj = ends
        if ti == tj or tj not in self.nbr[ti]:
            return None
        return (ti, tj) if ti < tj else (tj, ti)

    def mirror_allowed(self, i: int, j: int) -> bool:
        """Apart groups stay apart and no node holds both sides."""
        if self._apart(i, j):
            return False
        mask = self.side[i] | self.side[j]
        return (mask & (_SIDE_BITS_A | _SIDE_BITS_B)) != (_SIDE_BITS_A | _SIDE_BITS_B)

    def _absorbed_hosts(self, sat: int, host: int) -> frozenset[int]:
        """{host} if an original host of *sat* now belongs to node *host*, else empty."""
        for h in self.sat_hosts[sat]:
            if self._root(h) == host:
                return frozenset((host,))
        return frozenset()

    def _root(self, a: int) -> int:
        while self.parent[a] != a:
            a = int(self.parent[a])
        return a

    def _sided_on_plane(self, part: int, host: int) -> bool:
        """*part* is on one side of the mirror plane and *host* on the plane only."""
        return (
            self.side[part] in (_SIDE_BITS_A, _SIDE_BITS_B)
            and bool(self.side[host] & _CENTRE_ONLY)
            and not self.side[host] & (_SIDE_BITS_A | _SIDE_BITS_B)
        )

    def _mirrored_satellite_on_plane(self, sat: int, host: int) -> bool:
        return (
            self.size[sat] == 1
            and self._sided_on_plane(sat, host)
            and host in self.sat_hosts[sat] | self._absorbed_hosts(sat, host)
        )

    def _attached_on_plane(self, part: int, host: int, attach: float) -> bool:
        """*part* is on one side and sits on *host*, a larger part of the plane:
        at least *attach* of its samples touch it (a lock of hair on a head,
        whose locks touch each other too, so that they are no satellites).

        A limb leaves its parent: it touches it at its root, with a small share
        of its samples, and stays apart."""
        return (
            self._sided_on_plane(part, host)
            and self.area[part] <= self.area[host]
            and host in self.nbr[part]
            and self.nbr[part][host][1] >= attach * max(self.samples[part], 1.0)
        )

    def _mirrored_leaf_on_plane(self, leaf: int, host: int) -> bool:
        return len(self.nbr[leaf]) == 1 and self._sided_on_plane(leaf, host)

    def merge(self, i: int, j: int, cost: float) -> None:
        """Merge j into i."""
        side = self.side[i] | self.side[j]
        for leaf, host in ((i, j), (j, i)):
            # An ear absorbed by a head leaves the head a part of the plane.
            if (
                self._mirrored_leaf_on_plane(leaf, host)
                or self._mirrored_satellite_on_plane(leaf, host)
                or (self.attach > 0 and self._attached_on_plane(leaf, host, self.attach))
            ):
                side = self.side[host]
        self.pos[i] = 0.5 * (self.pos[i] + self.pos[j])
        self.xyz[i] = tuple(self.pos[i].tolist())
        self.q[i] += self.q[j]
        self.area[i] += self.area[j]
        self.samples[i] += self.samples[j]
        self.grounded[i] |= self.grounded[j]
        self.twinned[i] = self.twinned[i] and self.twinned[j]
        self.twinless[i] = self.twinless[i] and self.twinless[j]
        self.part_side[i] |= self.part_side[j]
        self.size[i] += self.size[j]
        self.members[i] += self.members[j]
        self.members[j] = []
        self.side[i] = side
        for g, bits in self.apart[j].items():
            self.apart[i][g] = self.apart[i].get(g, 0) | bits
        self.apart[j] = {}
        self.nbr[i].pop(j, None)  # preset merges join nodes that need not touch
        self.nbr[j].pop(i, None)
        near = self.near
        if near is not None:
            near[i].pop(j, None)
            near[j].pop(i, None)
        for k, ej in self.nbr[j].items():
            ek = self.nbr[k].pop(j)
            if k in self.nbr[i]:
                ei, eki = self.nbr[i][k], self.nbr[k][i]
                for t in (0, 1, 2, 3):
                    ei[t] += ej[t]
                    eki[t] += ek[t]
                if near is not None:
                    # i's and j's samples are apart, so their counts add; k's
                    # samples near i and near j may be the same ones (a part
                    # held at the junction of two others), counted once.
                    a, b = near[k][i], near[k].pop(j)
                    if a.size and b.size:
                        both = np.union1d(a, b)
                        once = both.size / (a.size + b.size)
                        ei[2] *= once
                        eki[1] *= once
                        near[k][i] = both
                    elif b.size:
                        near[k][i] = b
                    c, d = near[i][k], near[j][k]
                    near[i][k] = np.concatenate([c, d]) if c.size and d.size else c if c.size else d
            else:
                self.nbr[i][k] = ej
                self.nbr[k][i] = ek
                if near is not None:
                    near[i][k] = near[j][k]
                    near[k][i] = near[k].pop(j)
        self.nbr[j] = {}
        if near is not None:
            near[j] = {}
        # i moved and gained edges: its sum and every neighbour's sum change.
        for k in self.nbr[i]:
            self._sums.pop(k, None)
        self._sums.pop(i, None)
        self._sums.pop(j, None)
        self.alive[j] = False
        self.parent[j] = i
        self.history.append((i, j))
        self.costs.append(cost)


def _touching_sets(
    n: int, edges: np.ndarray, touching: np.ndarray | None
) -> list[dict[int, np.ndarray]] | None:
    """Per node *i*, {k: sample indices of i within the contact distance of k}
    from :attr:`ClusterInput.touching` (None when it is None)."""
    if touching is None:
        return None
    out: list[dict[int, np.ndarray]] = [{} for _ in range(n)]
    empty = np.zeros(0, np.int64)
    for i, j in edges.tolist():
        out[i][j] = out[j][i] = empty
    if touching.shape[0]:
        key = touching[:, 0] * 2 + touching[:, 1]
        if (key[1:] < key[:-1]).any():  # the contact graph's rows come grouped
            order = np.argsort(key, kind="stable")
            touching, key = touching[order], key[order]
        cuts = np.flatnonzero(np.r_[True, key[1:] != key[:-1], True])
        ids = touching[:, 2]
        pairs = edges.tolist()
        first = cuts[:-1].tolist()
        for s, t, k in zip(first, cuts[1:].tolist(), key[first].tolist(), strict=True):
            pair = pairs[k // 2]
            out[pair[k % 2]][pair[1 - k % 2]] = ids[s:t]
    return out


def _satellite_hosts(
    nbr: list[dict[int, list[float]]], twins: np.ndarray | None = None
) -> list[frozenset[int]]:
    """Per node, the nodes it is a satellite of (see Criteria.satellite).

    *a* is a satellite of a neighbour *h* when it has two or more neighbours
    and every other one touches *h* too, or only rides on *h*'s bumps: a band
    across a head that touches the locks of hair on it but not the head
    itself (two or more neighbours, each touching *h*). Such a band is a
    satellite of *h* as well; it joins *h* once a lock has.

    With *twins* (each node's mirror twin, itself on the plane, -1 for none)
    the test reads only contacts that both sides have: a contact between two
    nodes with twins whose twins do not touch is left out. The test reads
    which parts touch, and a graze of one sample on one side only (a T-posed
    arm under a big head) had made one shoulder ball a satellite of the head
    and left its twin a joint. Contacts with a part that has no twin (a
    headphone on one ear) count as they are.
    """
    if twins is not None:
        tw = np.asarray(twins)
        nbr = [
            {k: e for k, e in nb.items() if tw[a] < 0 or tw[k] < 0 or int(tw[k]) in nbr[int(tw[a])]}
            for a, nb in enumerate(nbr)
        ]
    n = len(nbr)
    riders: list[frozenset[int]] = [frozenset()] * n
    for a in range(n):
        if len(nbr[a]) >= 2:
            common = None
            for k in nbr[a]:
                common = set(nbr[k]) if common is None else common & nbr[k].keys()
            riders[a] = frozenset(common - {a} - nbr[a].keys())
    hosts: list[frozenset[int]] = [frozenset()] * n
    for a in range(n):
        nbrs = nbr[a]
        if len(nbrs) >= 2:
            hosts[a] = (
                frozenset(
                    h for h in nbrs if all(k == h or k in nbr[h] or h in riders[k] for k in nbrs)
                )
                | riders[a]
            )
    return hosts


def carries_to_ground(grounded: np.ndarray, part_side: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(C,) bool: the parts that reach the ground, and the parts off the mirror
    plane that carry the body to it: a leg's thigh, whose shin and foot below
    it touch no part of the plane.

    From the grounded parts that touch no part of the plane (a foot) the flag
    spreads over the parts off the plane that touch none either (a shin, a
    knee), and on to the parts off the plane they touch (the thigh, which
    touches the hips). Read per part, a leg of three pieces had a thigh no
    nearer the ground than an arm hanging beside it, and an arm pressed
    against a thigh merged with it into one limb. A grounded part touching the
    plane (a one-piece leg) passes nothing on: an arm pressed against it does
    not carry the body. *edges*: (E, 2) the contact graph's edges.
    """
    n = grounded.shape[0]
    edges = np.asarray(edges, np.int64).reshape(-1, 2)
    centre = (part_side & _CENTRE_ONLY).astype(bool)
    off = (part_side != 0) & ~centre
    a, b = edges[:, 0], edges[:, 1]
    touches_plane = np.zeros(n, bool)
    touches_plane[a[centre[b]]] = True
    touches_plane[b[centre[a]]] = True
    free = off & ~touches_plane
    # the free parts joined through free parts to a grounded free part
    inner = free[a] & free[b]
    graph = coo_matrix((np.ones(int(inner.sum())), (a[inner], b[inner])), shape=(n, n))
    _count, piece = connected_components(graph, directed=False)
    reached = free & np.isin(piece, piece[grounded & free])
    # and the parts off the plane they touch
    near = np.zeros(n, bool)
    near[b[reached[a]]] = True
    near[a[reached[b]]] = True
    return grounded | reached | (off & near)


# A cluster may not hold the centre and a side, or both sides, of a mirror-symmetric model.
_MIXED_SIDES = frozenset({1 | 2, 1 | 4, 2 | 4, 1 | 2 | 4})
_CENTRE_ONLY = 1
_SIDE_BITS_A, _SIDE_BITS_B = 2, 4


def _bridges(n: int, edges: np.ndarray) -> set[tuple[int, int]]:
    """The bridges (i < j) of the simple graph on n nodes with *edges*.

    Tarjan's low-link, iterative (a chain of thousands of parts would exceed
    Python's recursion limit): an edge from a node to its DFS child is a
    bridge iff nothing in the child's subtree reaches above the child.
    networkx's chain decomposition gave the same sets and took 45 % of the
    collapse's time on the 853-part lamp.
    """
    adj: list[list[int]] = [[] for _ in range(n)]
    for a, b in edges.tolist():
        if a != b:
            adj[a].append(b)
            adj[b].append(a)
    order = [-1] * n
    low = [0] * n
    out: set[tuple[int, int]] = set()
    count = 0
    for root in range(n):
        if order[root] >= 0:
            continue
        order[root] = low[root] = count
        count += 1
        # (node, parent, next neighbour index)
        stack = [(root, -1, 0)]
        while stack:
            v, parent, k = stack[-1]
            if k < len(adj[v]):
                stack[-1] = (v, parent, k + 1)
                w = adj[v][k]
                if order[w] < 0:
                    order[w] = low[w] = count
                    count += 1
                    stack.append((w, v, 0))
                elif w != parent:
                    low[v] = min(low[v], order[w])
                continue
            stack.pop()
            if parent >= 0:
                low[parent] = min(low[parent], low[v])
                if low[v] > order[parent]:
                    out.add((min(v, parent), max(v, parent)))
    return out


def collapse(
    inp: ClusterInput,
    criteria: Criteria,
    *,
    w1: float = tolerances.COLLAPSE_W1,
    w2: float = tolerances.COLLAPSE_W2,
    start: Clustering | None = None,
    preset: np.ndarray | None = None,
    sides: np.ndarray | None = None,
    apart: np.ndarray | None = None,
    twins: np.ndarray | None = None,
) -> Clustering:
    """Collapse collapsible edges, lowest cost first, until none is left.

    Parameters
    ----------
    inp : ClusterInput
        The contact graph: centres (C, 3), areas (C,), samples (C,), edges (E, 2),
        touch (E, 2).
    criteria : Criteria
        Which edges may collapse.
    w1, w2 : float
        Weights of the shape and sampling costs (the paper: 1.0 and 0.1).
    start : Clustering, optional
        Continue from an earlier clustering of the same input (the
        low-resolution graph continues from the high-resolution one, so its
        clusters are unions of high-resolution clusters).
    preset : (C,) int, optional
        Nodes with the same non-negative value are merged before any edge
        collapses (recorded in the history with cost 0): parts the file itself
        moves as one rigid body.
    sides : (C,) int, optional
        Symmetry side bit masks (see :func:`usdrig.rig.symmetry.sides`): no collapse
        joins the centre of a mirror-symmetric model with one side, or two sides.
    apart : (C,) or (C, K) int, optional
        ``2 * g + s`` puts a node on side ``s`` (0 or 1) of group ``g``, -1 in
        none: no collapse joins the two sides of a group (a trunk and a limb
        leaving it, :mod:`usdrig.rig.narrowing`; a limb split out of its part,
        :mod:`usdrig.rig.limbs`). With K columns a node may be in K groups, one
        per column. Preset and replayed merges are not checked.
    twins : (C,) int, optional
        Each node's mirror twin (:func:`usdrig.rig.symmetry.mirror_twins`), -1
        for none: when a collapse joins two nodes, the collapse of their twins'
        clusters follows at once where it is allowed, so that mirror twins
        become limbs with the same joints (greedy order alone had let the
        two hands of a robot take different fingers).

    Returns
    -------
    Clustering
    """
    if twins is not None:
        inp = symmetric_contacts(inp, twins)
    st = _State(inp, sides, apart, criteria.attach, twins)
    if preset is not None and start is None:
        for members in _preset_groups(preset):
            for j in members[1:]:
                st.merge(int(members[0]), int(j), 0.0)
    if start is not None:
        for i, j in start.history.tolist():
            st.merge(int(i), int(j), 0.0)
        st.history.clear()
        st.costs.clear()
        # Positions replay exactly because merge() is deterministic.
    scale = inp.diagonal or 1.0
    # Costs have units of length^2; normalise so that heap ties do not depend on units.
    norm = 1.0 / (scale * scale)
    heap: list[tuple[float, int, int]] = []
    for i in np.flatnonzero(st.alive).tolist():
        for k in st.nbr[i]:
            if i < k and st.collapsible(i, k, criteria):
                heap.append((st.cost(i, k, w1, w2) * norm, i, k))
    heapq.heapify(heap)
    while heap:
        c, i, j = heapq.heappop(heap)
        if not (st.alive[i] and st.alive[j]) or j not in st.nbr[i]:
            continue
        if not st.collapsible(i, j, criteria):
            continue
        now = st.cost(i, j, w1, w2) * norm
        if now > c + 1e-12:  # stale: the neighbourhood moved since it was pushed
            heapq.heappush(heap, (now, i, j))
            continue
        mirror = st.mirror_pair(st.members[i], st.members[j], twins) if twins is not None else None
        st.merge(i, j, now)
        merged = [i]
        if mirror is not None and mirror != (i, j):
            a, b = st._root(mirror[0]), st._root(mirror[1])
            if a != b and b in st.nbr[a] and st.mirror_allowed(a, b):
                a, b = (a, b) if a < b else (b, a)
                st.merge(a, b, st.cost(a, b, w1, w2) * norm)
                merged.append(a)
        for m in merged:
            for k in sorted(st.nbr[m]):
                if st.collapsible(m, k, criteria):
                    a, b = (m, k) if m < k else (k, m)
                    heapq.heappush(heap, (st.cost(a, b, w1, w2) * norm, a, b))
    return _result(st, start)


def symmetric_contacts(inp: ClusterInput, twins: np.ndarray) -> ClusterInput:
    """*inp* with the contact of every pair of mirror-twin edges made alike.

    Twin parts touch their twin neighbours with fractions of their samples
    that differ by the sampling alone (a robot's two hands: 0.41 and 0.35 of a
    finger's samples on its palm), which the attachment test would read as
    two decisions. Each end's fraction becomes the mean of its own and its
    twin's (an edge between twins, two legs touching, evens out its ends).
    """
    edges = inp.edges
    if edges.shape[0] == 0:
        return inp
    n = inp.n_nodes
    scale = np.maximum(inp.samples[edges], 1.0)
    frac = inp.touch / scale
    out = frac.copy()
    keys = edges[:, 0] * n + edges[:, 1]  # edges are i < j
    order = np.argsort(keys, kind="stable")
    tw = twins[edges]
    has = (tw >= 0).all(axis=1)
    flipped = tw[:, 0] > tw[:, 1]  # the twin edge runs the other way
    want = np.minimum(tw[:, 0], tw[:, 1]) * n + np.maximum(tw[:, 0], tw[:, 1])
    at = np.minimum(np.searchsorted(keys[order], want), keys.size - 1)
    f = order[at]
    found = has & (keys[f] == want)
    partner = np.where(flipped[:, None], frac[f][:, ::-1], frac[f])
    out[found] = 0.5 * (frac[found] + partner[found])
    return replace(inp, touch=out * scale)


def _preset_groups(preset: np.ndarray) -> list[np.ndarray]:
    """Members (ascending) of every preset group with two or more nodes, by group value."""
    nodes = np.flatnonzero(preset >= 0)
    order = nodes[np.argsort(preset[nodes], kind="stable")]
    values = preset[order]
    cuts = np.flatnonzero(np.diff(values)) + 1
    return [g for g in np.split(order, cuts) if g.size > 1]


def _find(parent: np.ndarray) -> np.ndarray:
    root = parent.copy()
    while True:
        nxt = root[root]
        if np.array_equal(nxt, root):
            return root
        root = nxt


def _result(st: _State, start: Clustering | None) -> Clustering:
    root = _find(st.parent)
    reps = np.flatnonzero(st.alive)  # representatives, in index order = smallest member first
    rank = -np.ones(st.parent.shape[0], np.int64)
    rank[reps] = np.arange(reps.size)
    labels = rank[root]
    edges, touch = [], []
    for a in reps.tolist():
        for b, e in st.nbr[a].items():
            if a < b:
                edges.append((rank[a], rank[b]))
                touch.append((e[1], e[2]))
    order = np.lexsort(np.array(edges).T[::-1]) if edges else np.zeros(0, np.int64)
    hist = np.array(st.history, np.int64).reshape(-1, 2)
    costs = np.array(st.costs, np.float64)
    if start is not None:
        hist = np.concatenate([start.history, hist])
        costs = np.concatenate([start.costs, costs])
    return Clustering(
        labels=labels,
        centres=st.pos[reps].copy(),
        edges=np.array(edges, np.int64).reshape(-1, 2)[order],
        touch=np.array(touch, np.float64).reshape(-1, 2)[order],
        history=hist,
        costs=costs,
    )
