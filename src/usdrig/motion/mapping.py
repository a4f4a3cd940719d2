"""Joint mapping: which animation joint drives each rig joint (method 5; the paper's 3.4).

Both skeletons are trees over positions in one canonical frame (Y up, facing
+Z, left on +X), scaled to unit height and placed with their ground at 0,
the rig with its horizontal centre at the origin, the clip with its hips there
(where a symmetric model's mirror plane is). Then, as in the paper:

1. A *branch* is the path from the root to one leaf. The rig's high-resolution
   tree has I branches, its low-resolution tree L, the animation skeleton J.
2. For every pair (rig branch i, animation branch j) the best order-preserving
   assignment of nodes is found by dynamic programming on a trellis: node s of
   the shorter branch maps to node t of the longer, and s + 1 maps to some
   t' > t. The branch cost Q(i, j) is the sum of the node costs::

       K = a1 K_pos + a2 K_perc + a3 K_deg + a4 K_bet + a5 K_area
       a = (10.0, 2.0, 0.2, 1.0, 0.5)                      (the paper)

   K_pos is the distance of the two nodes, K_perc the difference of their
   relative positions along their branches (fraction of branch length, which
   runs to the leaf's tip: the far end of a rig leaf's geometry, a clip leaf's
   end site; a toy's one-part leg is a whole leg, not a hip), K_deg
   and K_bet the differences of their degree and betweenness centralities in
   their trees, K_area the difference of their shares of the whole: surface
   area for a rig joint, and for an animation joint (which has no surface) its
   share of the skeleton's bone length (our reading; the paper does not say).
   Ours: Q also adds a1 times the distance between the two branches' tips
   (where the limbs end), so that a toy's short leg, whose joint sits where a
   human knee would, still goes to a leg and not to an arm; and a penalty when
   the two tips are not on the same side of the mirror plane (left, right, on it).
3. Each rig branch keeps the animation branch of lowest Q.
4. Reduction: each rig branch belongs to the low-resolution branch it shares
   the most components with; within each low-resolution branch only the
   mapping of lowest Q is kept, one mapping per limb. (Ours: Q per rig node,
   since the paper's sum favours the shortest branch of a limb.)
5. Conflicts near the root (a rig joint on several kept branches, assigned
   different animation joints): the branch of lowest Q (per node) wins.
6. Rig joints left unmapped follow their parent. The paper hands their
   vertices to the nearest mapped ancestor; following the parent rigidly moves
   every vertex the same way and keeps the joints for an animator.

A rig with more limbs than the animation: without ground facts (the paper's
case) several rig limbs may be driven by one animation limb; with them (the
pipeline), only legs on the clip leg's side share it, and the other extra rig
limbs follow their parent (see the rules in :func:`map_skeletons` and
``docs/mapping.md``). Extra animation limbs drive nothing.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from usdrig import tolerances
from usdrig.motion.trees import MapTree
from usdrig.rig.rigged import subtree_mask


@dataclass(frozen=True)
class BranchMatch:
    """The mapping of one rig branch: its animation branch and node pairs."""

    rig_leaf: str  # the rig branch's leaf joint
    motion_leaf: str  # the chosen animation branch's leaf joint
    cost: float  # Q(i, j)
    pairs: tuple[tuple[int, int], ...]  # (rig node, animation node) assigned by the DP
    kept: bool  # survived the reduction to one mapping per low-resolution limb
    limb: int  # its low-resolution branch and side (see map_skeletons)
    # The next best animation branches: (leaf joint, Q), cheapest first.
    alternatives: tuple[tuple[str, float], ...] = ()


@dataclass(frozen=True)
class JointMapping:
    """Which animation joint drives each rig joint."""

    rig_joints: tuple[str, ...]  # (K,)
    motion_joints: tuple[str, ...]  # (J,)
    source: np.ndarray  # (K,) int64 animation joint index per rig joint, -1 = follows its parent
    origin: tuple[str, ...]  # (K,) "auto", "file" or "" (unmapped)
    branches: tuple[BranchMatch, ...] = ()
    notes: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        k = len(self.rig_joints)
        if self.source.shape != (k,) or len(self.origin) != k:
            raise ValueError("JointMapping arrays disagree in length")
        if k and (self.source.min() < -1 or self.source.max() >= len(self.motion_joints)):
            raise ValueError("JointMapping source index out of range")

    @property
    def source_names(self) -> tuple[str, ...]:
        """(K,) the animation joint driving each rig joint, "" where none."""
        return tuple(self.motion_joints[s] if s >= 0 else "" for s in self.source.tolist())

    @property
    def n_mapped(self) -> int:
        return int((self.source >= 0).sum())


# --- trees ------------------------------------------------------------------


@dataclass(frozen=True)
class _Sides:
    """Sides of the mirror plane (see _sides) and limbs (see _limb_roots)."""

    rig: np.ndarray  # (K,) side of each rig joint
    motion: np.ndarray  # (J,) side of each clip joint
    rig_limb: np.ndarray  # (K,) the first joint off the plane of each rig joint's limb, -1


def children_lists(parents: np.ndarray) -> list[list[int]]:
    kids: list[list[int]] = [[] for _ in range(parents.shape[0])]
    for i, p in enumerate(parents.tolist()):
        if p >= 0:
            kids[p].append(i)
    return kids


def branches(parents: np.ndarray) -> list[np.ndarray]:
    """Root-to-leaf paths, leaves in index order (deterministic)."""
    kids = children_lists(parents)
    out = []
    for leaf in range(parents.shape[0]):
        if kids[leaf]:
            continue
        path = [leaf]
        while parents[path[-1]] >= 0:
            path.append(int(parents[path[-1]]))
        out.append(np.array(path[::-1], np.int64))
    return out


def tree_centralities(parents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(degree, betweenness) centralities of a tree, both normalised as networkx does.

    In a tree, the pairs whose path runs through v are those split by removing
    v: with c_i the sizes of the pieces, ((n - 1)^2 - sum c_i^2) / 2.
    """
    n = parents.shape[0]
    if n < 2:
        return np.zeros(n), np.zeros(n)
    deg = np.bincount(parents[parents >= 0], minlength=n).astype(np.float64)
    deg[1:] += 1.0  # the edge to the parent
    size = np.ones(n)
    for i in range(n - 1, 0, -1):
        size[parents[i]] += size[i]
    sq = np.zeros(n)
    for i in range(1, n):
        sq[parents[i]] += size[i] ** 2
    sq += (n - size) ** 2  # the piece above v (0 for the root)
    pairs = ((n - 1) ** 2 - sq) / 2.0
    norm = (n - 1) * (n - 2) / 2.0
    bet = pairs / norm if norm > 0 else np.zeros(n)
    return deg / (n - 1), bet


def along(tree: MapTree, path: np.ndarray) -> np.ndarray:
    """(len(path),) each node's distance from the root along *path*, as a fraction of its length."""
    p = tree.positions[path]
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = cum[-1]
    if tree.tips is not None:
        total += float(np.linalg.norm(tree.tips[path[-1]] - p[-1]))
    return cum / total if total > 0 else np.linspace(0.0, 1.0, len(path))


# --- dynamic programming ------------------------------------------------------


def match_branch(cost: np.ndarray) -> tuple[float, list[tuple[int, int]]]:
    """Best strictly increasing assignment of the rows of *cost* to its columns.

    ``cost`` is (n, m) with n <= m: row s goes to column t_s with
    t_0 < t_1 < ... (the trellis of scan-line stereo matching). Returns the
    summed cost and the (row, column) pairs.
    """
    n, m = cost.shape
    if n > m:
        raise ValueError("match_branch needs rows <= columns")
    inf = np.inf
    dp = np.full((n, m), inf)
    dp[0] = cost[0]
    arg = np.zeros((n, m), np.int64)
    for s in range(1, n):
        prev = dp[s - 1]
        # best[t] = min over t' < t of prev[t'], and where it is
        best = np.full(m, inf)
        where = np.zeros(m, np.int64)
        run = np.minimum.accumulate(prev)
        best[1:] = run[:-1]
        idx = np.arange(m)
        is_new = np.r_[True, prev[1:] < run[:-1]]
        last = np.maximum.accumulate(np.where(is_new, idx, 0))
        where[1:] = last[:-1]
        dp[s] = cost[s] + best
        arg[s] = where
    t = int(np.argmin(dp[n - 1]))
    total = float(dp[n - 1, t])
    pairs = [(n - 1, t)]
    for s in range(n - 1, 0, -1):
        t = int(arg[s, t])
        pairs.append((s - 1, t))
    return total, pairs[::-1]


# --- the mapping --------------------------------------------------------------


def match_either(cost: np.ndarray) -> tuple[float, list[tuple[int, int]]]:
    """:func:`match_branch` of the shorter side of *cost* onto the longer: the
    summed cost and the (row, column) pairs, whichever of the two has more."""
    if cost.shape[0] <= cost.shape[1]:
        return match_branch(cost)
    q, pairs = match_branch(cost.T)
    return q, [(t, s) for s, t in pairs]


def map_skeletons(
    rig: MapTree,
    low_of_rig: np.ndarray,
    low_parents: np.ndarray,
    rig_components: list[np.ndarray],
    motion: MapTree,
    weights: tuple[float, float, float, float, float] = tolerances.MAPPING_WEIGHTS,
    forced: dict[str, str] | None = None,
) -> JointMapping:
    """Map the rig's joints onto the animation skeleton's (method 5).

    Parameters
    ----------
    rig : MapTree
        The high-resolution tree (the rig's joints).
    low_of_rig : (K,) int
        The low-resolution node each rig joint belongs to.
    low_parents : (L,) int
        The low-resolution tree, parents first.
    rig_components : list of (n_k,) int arrays
        The components each rig joint moves (to count what branches share).
    motion : MapTree
        The animation skeleton.
    weights : (a1, ..., a5)
        Node-cost weights.
    forced : {rig leaf: animation leaf}, optional
        Rig branches to map onto the named animation branch whatever it costs
        (a person's choice from a mapping file's ranked alternatives); they are
        kept and assigned first.
    """
    a1, a2, a3, a4, a5 = weights
    forced = forced or {}
    m_index = {n: j for j, n in enumerate(motion.names)}
    r_deg, r_bet = tree_centralities(rig.parents)
    m_deg, m_bet = tree_centralities(motion.parents)
    # Branch-independent node costs, (K, J).
    base = (
        a1 * np.linalg.norm(rig.positions[:, None, :] - motion.positions[None, :, :], axis=2)
        + a3 * np.abs(r_deg[:, None] - m_deg[None, :])
        + a4 * np.abs(r_bet[:, None] - m_bet[None, :])
        + a5 * np.abs(rig.share[:, None] - motion.share[None, :])
    )
    r_side = _sides(rig)
    m_side = _sides(motion)
    r_br = branches(rig.parents)
    m_br = branches(motion.parents)
    r_along = [along(rig, b) for b in r_br]
    m_along = [along(motion, b) for b in m_br]
    r_limb = _limb_roots(rig)
    sides = _Sides(r_side, m_side, r_limb)
    best, ranked = _branch_choices(
        rig, motion, base, a1, a2, r_br, m_br, r_along, m_along, sides, forced, m_index
    )

    # Reduction: one mapping per low-resolution branch (limb). Every low branch
    # holds the low root, so a rig branch's limb is the low branch it shares the
    # most components with outside the low root. A rig branch that shares none
    # (the low-resolution graph folded its limb into the root, as it does with
    # George's arms and head) is grouped with the branches that chose the same
    # animation branch: one head, one arm per clip arm. Ours: branches on
    # different sides of the mirror plane are different limbs even when they
    # share a low-resolution branch (RobotExpressive's arms both hang from its
    # head-and-torso part, which the low-resolution graph keeps out of its
    # root: its left arm won the pair and its right arm followed the trunk).
    low_br = branches(low_parents)
    root_low = set(
        np.concatenate([rig_components[k] for k in np.flatnonzero(low_of_rig == 0)]).tolist()
    )
    low_members = []
    for lb in low_br:
        joints = np.flatnonzero(np.isin(low_of_rig, lb))
        comps = np.concatenate([rig_components[k] for k in joints]) if len(joints) else []
        low_members.append(set(np.asarray(comps, np.int64).tolist()) - root_low)
    limb_of = []  # low branch x 3 + side + 1, or past 3 x len(low_br): by clip branch
    folded = 3 * len(low_br)
    for i, rb in enumerate(r_br):
        comps = set(np.concatenate([rig_components[k] for k in rb]).tolist()) - root_low
        shared = [len(comps & s) for s in low_members]
        if shared and max(shared) > 0:
            side = _branch_side(rb, r_side, r_limb)
            limb_of.append(3 * int(np.argmax(shared)) + int(side) + 1)
        else:
            limb_of.append(folded + max(best[i][1], 0))

    # Branches of one limb differ in length (a knee cap's branch stops where the
    # leg's goes on to the foot), and Q sums over nodes: they are compared by
    # Q per rig node, or the shortest branch would always win its limb.
    # Ours: mirror twins (branches whose leaves mirror across the plane) are
    # one choice made twice, so a branch is ranked by the mean of its own and
    # its twin's cost per node: twins win or give way together. Ranked alone,
    # a clip pose off its mirror (a walk mid-stride) had given the
    # Enemy_Large_Gun's left back plate the clip's left arm and its right gun
    # pod the right arm (walk01, semantic 0.824).
    twin_of = _twin_branches(rig, r_br, r_side)
    per_node = [best[i][0] / len(r_br[i]) for i in range(len(r_br))]

    def rank(i: int) -> tuple[float, int]:
        k = twin_of[i]
        if k < 0 or best[k][1] < 0 or best[i][1] < 0:
            return (per_node[i], i)
        return ((per_node[i] + per_node[k]) / 2.0, min(i, k))

    grounds_known = rig.grounded is not None and motion.grounded is not None

    def attach_y(i: int) -> float:
        first = int(r_limb[int(r_br[i][-1])])
        return float(rig.positions[first, 1]) if first >= 0 else np.inf

    # A group of branches (one low-resolution limb, or branches that share none
    # and chose the same clip branch, see above) may hold several rig limbs
    # competing for one clip limb (BrainStem's right arm and a shoulder piece
    # beside it share a low-resolution limb once half its chest is trunk). A
    # clip's arm or leg (a sided limb; a head is not) is a major part of its
    # body: the cheapest branch (per node) wins, unless what it does not
    # share with a branch of another rig limb (another first joint off the
    # mirror plane) is less than MAPPING_MINOR_LIMB of what that one does not
    # share with it: it is then an attachment (an eye, a pad, a tassel), not
    # the limb (the KayKit Knight's eyes, inside its helmet, had taken the
    # clip's arms from its arms in the kick: their short branches cost less per
    # node). What a branch does not share starts no higher than its first joint
    # off the mirror plane.
    def own_share(i: int, j: int) -> float:
        bi, bj = r_br[i], r_br[j]
        first = int(r_limb[int(bi[-1])])
        start = int(np.flatnonzero(bi == first)[0]) if first >= 0 else 0
        n = min(len(bi), len(bj))
        differ = np.flatnonzero(bi[:n] != bj[:n])
        start = max(start, int(differ[0]) if differ.size else n)
        return float(rig.share[bi[start:]].sum())

    # Ours: a limb reaches away from the trunk, so its geometry is longer than it
    # is thick; a ball or a cube on the body (the cyberpunk walker's two
    # spheres on its front, which its artist keeps rigid with the body) is no
    # limb: it follows its parent, and does not compete for its group (the
    # Enemy_Large_Gun's back plates then win theirs, as on the other side).
    # A branch whose limb follows its parent by this rule or those below still
    # maps its trunk joints above the limb to the clip's trunk joints the
    # branch gave them, where no other branch gives them a joint (the cyberpunk
    # walker's body is its spine when its spheres are no arms).
    trunk_only: list[int] = []

    def no_limb(i: int) -> bool:
        first = int(r_limb[int(r_br[i][-1])])
        if first < 0:
            return False
        ball = (
            rig.elongation is not None
            and rig.elongation[first] < tolerances.MAPPING_LIMB_ELONGATION
        )
        inside = rig.reach is not None and rig.reach[first] < tolerances.MAPPING_SIDE_MARGIN
        return ball or inside

    def walks_to_ground(i: int) -> bool:
        return _walks(rig, motion, int(r_br[i][-1]), int(m_br[best[i][1]][-1]), r_side, m_side)

    m_limb = _limb_roots(motion)
    kept = np.zeros(len(r_br), bool)
    for limb in sorted(set(limb_of)):
        members = sorted(
            (i for i in range(len(r_br)) if limb_of[i] == limb and best[i][1] >= 0), key=rank
        )
        balls = [i for i in members if no_limb(i)]
        trunk_only.extend(balls)
        members = [i for i in members if i not in balls]
        if not members:
            continue
        win = members[0]
        if grounds_known and not walks_to_ground(win):
            # Ours: a branch that carries the body to the ground on the side of
            # the clip leg it chose is the limb's leg, whatever a side branch of
            # the same limb fits better per node (the Soldier's holster, hanging
            # from its thigh, had taken the clip's thumb and made the leg an arm).
            win = next((i for i in members if walks_to_ground(i)), win)
        if m_limb[int(m_br[best[win][1]][-1])] >= 0:
            for i in members[1:]:
                other_limb = r_limb[int(r_br[i][-1])] != r_limb[int(r_br[win][-1])]
                if other_limb and own_share(win, i) < tolerances.MAPPING_MINOR_LIMB * own_share(
                    i, win
                ):
                    win = i
        kept[win] = True

    # Ours: a limb attached above the middle of the trunk's top joint (a toy's
    # ears, antennae or horns on its head) has no counterpart among a clip's
    # limbs, which leave the trunk below its head; it follows its parent.
    top = _trunk_top(rig)
    if top >= 0:
        centre_y = _centroids(rig)[top, 1]
        on_top = []
        for i in np.flatnonzero(kept).tolist():
            first = int(r_limb[int(r_br[i][-1])])
            if first >= 0 and rig.parents[first] == top and rig.positions[first, 1] > centre_y:
                on_top.append(i)
        # Ears are told from arms by the body's having other limbs: a model whose
        # only limb sits on its top (an antique camera on its tripod) keeps it.
        if len(on_top) < int(kept.sum()):
            kept[on_top] = False
            trunk_only.extend(on_top)

    # Ours: and a clip's arms leave its trunk at one joint, the chest. Limbs
    # that do not reach the ground leave a rig's trunk at several joints of one
    # chain (a toy's arms at its torso, its ears at the head above it): the
    # lowest such joint above the legs' is the chest, and the limbs leaving the
    # trunk above it are the head's and follow it (a big ball head's ears had
    # fit the kick's raised arms better than its arms: 16.1 against 23.0). A
    # hat or an antenna above the head makes the rule above miss its ears.
    # Limbs leaving where the legs do (plates on the hips) are not counted.
    if grounds_known:
        head_limbs = _head_limbs(rig, r_br, r_limb, r_side, kept)
        if head_limbs and len(head_limbs) < int(kept.sum()):
            kept[head_limbs] = False
            trunk_only.extend(head_limbs)

    # Ours: a clip's trunk rises from its hips to its head, and so does the
    # rig's: the branch on the mirror plane through the trunk's top. Another
    # branch on the plane (a tail, a backpack) has no counterpart in the clip
    # and follows its parent: every tail of the zoo (docs/zoo.md) had taken
    # the clip's lower back and neck, and its head then no clip joint.
    # A model that would keep no branch then (a lamp, all one stack on the
    # plane, whose top branch found no clip branch) keeps them.
    if grounds_known and top >= 0:
        aside = [
            i
            for i in np.flatnonzero(kept).tolist()
            if r_limb[int(r_br[i][-1])] < 0 and top not in r_br[i].tolist()
        ]
        if len(aside) < int(kept.sum()):
            kept[aside] = False

    # Ours: one rig limb per clip limb. A clip limb (an arm, a leg: the subtree
    # from its first joint off the mirror plane) drives one rig limb; another
    # rig limb that chose it has no counterpart in the clip and follows its
    # parent (a toy's ears are not a second pair of arms). The rig limb that
    # fits the clip limb best (cost per node) chooses first: the cyberpunk
    # walker's back plates, hanging along its body, leave the trunk lower than
    # its gun arms and had taken the clip's arms in the dance while fitting
    # them twice as badly (6.3 against 3.0 per node); ears and hair on a head
    # are told by the rule above, so leaving the trunk lowest no longer needs
    # to come first (measured: no other of the 51 runs changed).
    # Legs that reach the ground on the clip leg's side share it (a spider's
    # eight legs walk with a biped's two); a cape or a tail reaching the ground
    # on the mirror plane is no leg. Without ground facts (trees made by hand)
    # the paper's sharing stands.
    minor_pieces: list[int] = []  # branches that move with a larger limb's clip limb
    if grounds_known:
        minor_pieces = _one_rig_limb_per_clip_limb(
            rig, motion, r_br, m_br, sides, m_limb, best, kept, trunk_only, rank, attach_y
        )

    # Ours: a limb leaves the trunk at its first joint, in the rig as in the
    # clip, so a rig limb's first joint takes one of the clip limb's first two
    # joints (a hip joint or the thigh below it, a clavicle or the arm below
    # it), whichever costs less, where the positions put it deeper (a toy's
    # short leg, its pivot where a human knee is; a toy's one-part arm, which
    # had been driven by the clip's fingers) or on the trunk (the KayKit
    # Knight's arms had taken the clip's lower back); the joints below it are
    # matched again below that joint (_anchor_limb).
    if grounds_known:
        best = _anchor_limbs(
            rig,
            motion,
            base,
            a2,
            r_br,
            m_br,
            r_along,
            m_along,
            m_limb,
            sides,
            best,
            kept,
            minor_pieces,
        )

    # A person's choice stands: forced branches are kept, and assigned first.
    is_forced = [rig.names[int(rb[-1])] in forced and best[i][1] >= 0 for i, rb in enumerate(r_br)]
    kept |= np.array(is_forced, bool)

    # Winner takes all: assign in order of increasing cost, first assignment stays.
    order = sorted(np.flatnonzero(kept).tolist(), key=lambda i: (not is_forced[i], rank(i)))
    source = np.full(rig.n, -1, np.int64)
    for i in order:
        for r, m in best[i][2]:
            # the trunk (no limb above it) takes no limb joint of the clip: half
            # a chest an arm leaves stays the chest (a person's choice stands)
            if source[r] < 0 and (is_forced[i] or r_limb[r] >= 0 or m_limb[m] < 0):
                source[r] = m
    for i in trunk_only:
        first = int(r_limb[int(r_br[i][-1])])
        if first < 0:
            continue  # a branch on the mirror plane: no limb, so no trunk above one
        above = set(r_br[i][: int(np.flatnonzero(r_br[i] == first)[0])].tolist())
        for r, m in best[i][2]:
            if r in above and source[r] < 0 and m_limb[m] < 0 and m not in source:
                source[r] = m
    # Ours: the head is the trunk above the chest, the joint the arms hang
    # from, in the rig as in the clip; it takes the clip's neck or head, and
    # its hat, face plate or hair follow it (a head on a narrow neck keeps the
    # clip's head, the neck its neck). By height a
    # big-headed toy's head, whose pivot sits where a person's waist is, had
    # taken the clip's spine or lower back (the Kenney minis, the Barbarian),
    # and a hat or a face plate above it the clip's neck, sliding on the head
    # (the Barbarian's hat, 4 % of its height walking). The chest itself
    # keeps the branches' choice: taking the clip's chest, a one-part torso
    # turns at its waist by the whole spine's bend (measured: the Quaternius
    # character's kick, dislocation median 0.42 -> 1.21 %). A mapping file's
    # joint lines are applied after, and stand.
    if grounds_known:
        source = _head_by_attachment(rig, motion, base, source, r_limb, m_limb)
    source = _shared_joints(source, [r_br[i] for i in order], [best[i] for i in order], m_br)
    records = tuple(
        BranchMatch(
            rig_leaf=rig.names[int(rb[-1])],
            motion_leaf=motion.names[int(m_br[best[i][1]][-1])] if best[i][1] >= 0 else "",
            cost=float(best[i][0]),
            pairs=tuple(best[i][2]),
            kept=bool(kept[i]),
            limb=limb_of[i],
            alternatives=_alternatives(ranked[i], best[i][1], m_br, motion.names),
        )
        for i, rb in enumerate(r_br)
    )
    origin = tuple("auto" if s >= 0 else "" for s in source.tolist())
    return JointMapping(rig.names, motion.names, source, origin, records)


def _branch_choices(
    rig: MapTree,
    motion: MapTree,
    base: np.ndarray,
    a1: float,
    a2: float,
    r_br: list[np.ndarray],
    m_br: list[np.ndarray],
    r_along: list[np.ndarray],
    m_along: list[np.ndarray],
    sides: _Sides,
    forced: dict[str, str],
    m_index: dict[str, int],
) -> tuple[list[tuple[float, int, list[tuple[int, int]]]], list[list[tuple[float, int]]]]:
    """Per rig branch, the clip branch it chooses (cost Q, index, node pairs),
    and every clip branch's cost for it, cheapest first (method 5's branch
    matching, with our structural terms)."""
    r_side, m_side, r_limb = sides.rig, sides.motion, sides.rig_limb
    best: list[tuple[float, int, list[tuple[int, int]]]] = []
    ranked: list[list[tuple[float, int]]] = []
    # Ours: a limb that ends on one side of the mirror plane is the clip's limb
    # on that side, and one on the plane (a head, a tail, a cockpit) is one on
    # the plane, whenever the clip has such a limb: the side is structure, the
    # same in every pose, where positions depend on the pose (George in a T-pose
    # against the first frame of a dance, its arms down: by cost its left arm
    # took the clip's head, sides penalty and all). Other limbs stay among the
    # ranked alternatives, for a person to choose.
    clip_sides = {float(m_side[int(mb[-1])]) for mb in m_br}
    # Ours: legs carry a body to the ground. A model none of whose limbs reaches
    # the ground (it stands on its trunk or floats: the flying robot, a turret)
    # has no legs, so when the clip has limbs that do not reach the ground (arms),
    # its limbs take those (its eight-part arms, a height and a half wide, had
    # cost less on the clip's five-joint legs in the kick and the dance).
    legless = (
        rig.grounded is not None
        and motion.grounded is not None
        and not any(bool(rig.grounded[int(b[-1])]) for b in r_br if r_limb[int(b[-1])] >= 0)
        and any(not motion.grounded[int(b[-1])] and m_side[int(b[-1])] != 0 for b in m_br)
    )
    # Ours: and a model that stands on legs has them among its limbs that reach
    # the ground: a limb none of whose parts does is no leg (the KayKit
    # Barbarian's right arm, its two-handed axe hanging at its side, had cost
    # less on the kick's raised right leg than on its arm once the arm had an
    # elbow: 33.4 against 36.4).
    limb_grounded = np.zeros(rig.n, bool)
    if rig.grounded is not None:
        for j in range(rig.n):
            if rig.grounded[j] and r_limb[j] >= 0:
                limb_grounded[int(r_limb[j])] = True
    walking = bool(limb_grounded.any()) and motion.grounded is not None
    for i, rb in enumerate(r_br):
        choice = (np.inf, -1, [])
        costs: list[tuple[float, int]] = []
        want = forced.get(rig.names[int(rb[-1])])
        side = _branch_side(rb, r_side, r_limb)
        first = int(r_limb[int(rb[-1])])
        no_leg = walking and first >= 0 and not limb_grounded[first]
        strict = rig.tips is not None and motion.tips is not None and side in clip_sides
        for j, mb in enumerate(m_br):
            c = base[np.ix_(rb, mb)] + a2 * np.abs(r_along[i][:, None] - m_along[j][None, :])
            q, pairs = match_either(c)
            pairs = [(int(rb[s]), int(mb[t])) for s, t in pairs]
            if rig.tips is not None and motion.tips is not None:
                # Ours: where the limbs end (a foot on the ground, a hand at the side).
                q += a1 * float(np.linalg.norm(rig.tips[rb[-1]] - motion.tips[mb[-1]]))
                # Ours: a whole height of distance for pairing a limb that ends on
                # one side with one that ends on the other side or on the mirror
                # plane (a head, a tail, a mech's cockpit); in a walking pose the
                # feet may cross in depth, so distance alone can pair a right foot
                # with a left one.
                if r_side[rb[-1]] != m_side[mb[-1]]:
                    q += a1 * tolerances.MAPPING_SIDE_PENALTY
            if rig.grounded is not None and motion.grounded is not None:
                # Ours: a leg carries the body to the ground, an arm does not,
                # whatever their heights (a toy's arms hang where a knee would be).
                if bool(rig.grounded[rb[-1]]) != bool(motion.grounded[mb[-1]]):
                    q += a1 * tolerances.MAPPING_GROUND_PENALTY
            costs.append((q, j))
            if want is not None:
                if m_index.get(want) == int(mb[-1]):
                    choice = (q, j, pairs)
            elif (
                q < choice[0] - 1e-12
                and (not strict or m_side[int(mb[-1])] == side)
                and not ((legless or no_leg) and bool(motion.grounded[int(mb[-1])]))
            ):
                choice = (q, j, pairs)
        best.append(choice)
        ranked.append(sorted(costs))

    return best, ranked


def _walks(
    rig: MapTree, motion: MapTree, leaf: int, m_leaf: int, r_side: np.ndarray, m_side: np.ndarray
) -> bool:
    """Does a rig branch ending at *leaf* carry the body to the ground where the
    clip branch ending at *m_leaf* does, on the same side?"""
    grounded = bool(rig.grounded[leaf]) and bool(motion.grounded[m_leaf])
    return grounded and r_side[leaf] == m_side[m_leaf]


def _one_rig_limb_per_clip_limb(
    rig: MapTree,
    motion: MapTree,
    r_br: list[np.ndarray],
    m_br: list[np.ndarray],
    sides: _Sides,
    m_limb: np.ndarray,
    best: list[tuple[float, int, list[tuple[int, int]]]],
    kept: np.ndarray,
    trunk_only: list[int],
    rank: Callable[[int], tuple[float, int]],
    attach_y: Callable[[int], float],
) -> list[int]:
    """One rig limb per clip limb and one clip limb per rig limb (see
    map_skeletons); the branches that give way leave *kept* for *trunk_only*.
    Returns the minor limbs that move as pieces of a larger one."""
    r_side, m_side, r_limb = sides.rig, sides.motion, sides.rig_limb
    minor_pieces: list[int] = []
    claimed: set[int] = set()
    # One clip limb per rig limb, too. A rig limb (the
    # subtree of its first joint off the plane) is one limb, so once one of
    # its branches has a clip limb, another that chose another clip limb
    # follows its parent (the Kenney mini's leg has a side part at its knee
    # that, in a frame of the dance, took the clip's hand from the arm).
    # Before both, as in a group above: a rig limb with less than
    # MAPPING_MINOR_LIMB of the surface of the largest rig limb that chose
    # the same clip limb is not that limb. When it leaves the trunk no
    # higher than the larger one, it is a piece of it: it neither claims the
    # clip limb nor gives way, but moves with it when the larger one has it
    # (RobotExpressive's shoulder balls and upper arms, a sixth of its
    # forearms, leave the trunk lower and had taken the clip's arms, the
    # forearms then T-posed; then the forearms had them and the upper arms
    # stood still). Higher up it is on the head, above where a clip's limbs
    # leave the trunk (the KayKit Knight's eyes, on the arms' side), and
    # follows its parent, as does a piece whose larger limb has none.
    subtree = _subtree_sums(rig.parents, rig.share.astype(np.float64))
    largest: dict[int, float] = {}
    largest_at: dict[int, float] = {}  # where the largest leaves the trunk
    for i in np.flatnonzero(kept).tolist():
        limb, own = int(m_limb[int(m_br[best[i][1]][-1])]), int(r_limb[int(r_br[i][-1])])
        if limb >= 0 and own >= 0 and float(subtree[own]) > largest.get(limb, 0.0):
            largest[limb], largest_at[limb] = float(subtree[own]), attach_y(i)
    took: dict[int, int] = {}
    pieces: list[tuple[int, int]] = []  # (branch, clip limb) of the minor limbs

    def walking(i: int) -> bool:
        return _walks(rig, motion, int(r_br[i][-1]), int(m_br[best[i][1]][-1]), r_side, m_side)

    # Walking legs choose first: a rig limb that carries the body to the
    # ground on its side is that leg, whatever its side parts chose
    # (BrainStem's thigh shells, branches of its leg, had taken the clip's
    # hand for the whole leg); then by fit.
    for i in sorted(np.flatnonzero(kept).tolist(), key=lambda i: (not walking(i), rank(i))):
        leaf, m_leaf = int(r_br[i][-1]), int(m_br[best[i][1]][-1])
        limb = int(m_limb[m_leaf])
        if limb < 0:
            continue
        walks = walking(i)
        own = int(r_limb[leaf])
        minor = (
            own >= 0
            and not walks
            and subtree[own] < tolerances.MAPPING_MINOR_LIMB * largest.get(limb, 0.0)
        )
        if minor and attach_y(i) <= largest_at[limb]:
            pieces.append((i, limb))
            continue
        if minor:
            kept[i] = False
            trunk_only.append(i)
            continue
        if (limb in claimed and not walks) or (own >= 0 and took.get(own, limb) != limb):
            kept[i] = False
            trunk_only.append(i)
            continue
        claimed.add(limb)
        if own >= 0:
            took[own] = limb
    for i, limb in pieces:
        if limb not in claimed:
            kept[i] = False
            trunk_only.append(i)
        else:
            minor_pieces.append(i)
    return minor_pieces


def _twin_branches(rig: MapTree, r_br: list[np.ndarray], r_side: np.ndarray) -> list[int]:
    """For each rig branch, its mirror twin (-1: none): the branch on the other
    side whose leaf mirrors its leaf across the plane within
    ``MAPPING_SIDE_MARGIN`` of the height, the nearest if several."""
    leaves = np.array([int(b[-1]) for b in r_br], np.int64)
    pos = rig.positions[leaves]
    mirrored = pos * np.array([-1.0, 1.0, 1.0])
    out = [-1] * len(r_br)
    for i, leaf in enumerate(leaves.tolist()):
        if r_side[leaf] == 0:
            continue
        far = np.abs(mirrored - pos[i]).max(axis=1)
        far[r_side[leaves] != -r_side[leaf]] = np.inf
        k = int(np.argmin(far))
        if far[k] <= tolerances.MAPPING_SIDE_MARGIN:
            out[i] = k
    return out


def _subtree_sums(parents: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(N,) the sum of *values* over each node's subtree; parents come first."""
    out = values.copy()
    for k in range(parents.shape[0] - 1, 0, -1):
        out[parents[k]] += out[k]
    return out


def _path_from_root(parents: np.ndarray, j: int) -> list[int]:
    """The nodes from the root to *j*, both included."""
    path = [j]
    while parents[path[-1]] >= 0:
        path.append(int(parents[path[-1]]))
    return path[::-1]


def _clip_arms(motion: MapTree, m_limb: np.ndarray) -> list[int]:
    """The first joints of the clip's arms: its limbs that reach no ground
    (none without ground facts)."""
    if motion.grounded is None:
        return []
    grounded_below = _subtree_sums(motion.parents, motion.grounded.astype(np.float64)) > 0
    return [j for j in range(motion.n) if m_limb[j] == j and not grounded_below[j]]


def _clip_chest(motion: MapTree, arms: list[int]) -> int:
    """The clip's chest: the trunk joint its arms (their first joints, *arms*)
    hang from, the deepest joint above them all; -1 without arms."""
    if not arms:
        return -1
    common = _path_from_root(motion.parents, int(motion.parents[arms[0]]))
    for j in arms[1:]:
        path = _path_from_root(motion.parents, int(motion.parents[j]))
        n = 0
        while n < min(len(common), len(path)) and common[n] == path[n]:
            n += 1
        common = common[:n]  # the paths from the root, as far as they agree
    return common[-1] if common else -1


def _head_by_attachment(
    rig: MapTree,
    motion: MapTree,
    base: np.ndarray,
    source: np.ndarray,
    r_limb: np.ndarray,
    m_limb: np.ndarray,
) -> np.ndarray:
    """*source* with the rig's head found by what hangs below it (see map_skeletons).

    The clip's chest is the joint above both its arms (:func:`_clip_chest`) and
    its head the trunk joints below the chest (neck, head). The rig's chest is
    the trunk joint the rig limbs mapped onto the clip's arms hang from (the
    highest, by its parts' middle, when they hang from two), and its head the
    trunk joints in the chest's subtree, above the chest's middle, holding no
    leg and no arm. Each first joint of the head (a child of the chest, or of
    the trunk below the head) keeps its clip joint if that is of the clip's
    head, or else takes the one of them it costs least on (*base*, the
    branches' node costs; the clip joints on the longest path of the clip's
    head). A joint above it that stands on a neck (a joint of at most
    ``MAPPING_NECK_SHARE`` of its subtree's surface) keeps its clip joint if
    that is of the clip's head and deeper in it than the clip joint turning
    the neck; else it follows (a hat, a face plate: they had slid on the
    head).
    """
    if rig.grounded is None:
        return source
    clip_arms = _clip_arms(motion, m_limb)
    chest_m = _clip_chest(motion, clip_arms)
    if chest_m < 0:
        return source
    r_side = _sides(rig)
    chest_sub_m = subtree_mask(motion.parents, chest_m)
    m_arm_limb = set(clip_arms)  # all below the chest, which is above them all
    arm_roots = sorted(
        {
            int(r_limb[k])
            for k in range(rig.n)
            if r_limb[k] >= 0 and source[k] >= 0 and int(m_limb[source[k]]) in m_arm_limb
        }
    )
    trunk_r = (r_side == 0) & (r_limb < 0)
    holders = sorted({int(rig.parents[f]) for f in arm_roots if rig.parents[f] >= 0})
    holders = [h for h in holders if trunk_r[h]]
    if not holders:
        return source
    mid = _centroids(rig)[:, 1]
    chest_r = max(holders, key=lambda h: (mid[h], -h))
    arm_mask = np.zeros(rig.n, bool)
    arm_mask[arm_roots] = True
    holds = _subtree_sums(rig.parents, (rig.grounded | arm_mask).astype(np.float64)) > 0
    head_r = trunk_r & subtree_mask(rig.parents, chest_r) & (mid > mid[chest_r]) & ~holds
    head_r[chest_r] = False
    carried = _subtree_sums(rig.parents, rig.share.astype(np.float64))
    m_side = _sides(motion)
    head_m = (m_side == 0) & (m_limb < 0) & chest_sub_m
    head_m[chest_m] = False
    clip_head = np.zeros(0, np.int64)
    if head_m.any():
        tips = [k for k in np.flatnonzero(head_m).tolist() if not head_m[motion.parents == k].any()]
        paths = [[k for k in _path_from_root(motion.parents, t) if head_m[k]] for t in tips]
        clip_head = np.array(max(paths, key=len), np.int64)
    out = source.copy()
    for k in np.flatnonzero(head_r).tolist():  # parents first
        p = int(rig.parents[k])
        if not head_r[p]:  # a first joint of the head
            if out[k] >= 0 and not head_m[out[k]]:
                out[k] = int(clip_head[np.argmin(base[k, clip_head])]) if clip_head.size else -1
            continue
        # above it, a joint that stands on a neck (a piece at most
        # MAPPING_NECK_SHARE of it) keeps a clip joint of the head deeper than
        # the one turning the neck; else it follows (a hat, a face plate)
        neck = float(rig.share[p]) <= tolerances.MAPPING_NECK_SHARE * float(carried[k])
        while p >= 0 and out[p] < 0:
            p = int(rig.parents[p])
        under = subtree_mask(motion.parents, int(out[p])) if p >= 0 else None
        if under is not None and neck and head_m[out[p]] and out[k] in (-1, out[p]):
            # a head on a neck that the branches gave no clip joint, or the
            # neck's, takes the clip's head joint below the neck's it costs
            # least on (a toy's ball head on a neck of its own had turned
            # with the neck)
            below = [int(m) for m in clip_head if m != out[p] and under[m]]
            if below:
                out[k] = min(below, key=lambda m: float(base[k, m]))
            continue
        deeper = under is None or (out[k] != out[p] and bool(under[out[k]]))
        if out[k] >= 0 and not (head_m[out[k]] and deeper and neck):
            out[k] = -1
    return out


def _anchor_limbs(
    rig: MapTree,
    motion: MapTree,
    base: np.ndarray,
    a2: float,
    r_br: list[np.ndarray],
    m_br: list[np.ndarray],
    r_along: list[np.ndarray],
    m_along: list[np.ndarray],
    m_limb: np.ndarray,
    sides: _Sides,
    best: list[tuple[float, int, list[tuple[int, int]]]],
    kept: np.ndarray,
    minor_pieces: list[int],
) -> list[tuple[float, int, list[tuple[int, int]]]]:
    """*best* with every kept limb anchored on its clip limb's first or second
    joint (see map_skeletons and _anchor_limb), mirror twins alike, and the
    minor pieces keeping only their first joint and the trunk above it."""
    r_limb = sides.rig_limb
    best = list(best)
    anchored: dict[int, tuple[np.ndarray, tuple[np.ndarray, np.ndarray] | None]] = {}
    for i in np.flatnonzero(kept).tolist():
        if best[i][1] >= 0:
            mb = m_br[best[i][1]]
            trellis = base[np.ix_(r_br[i], mb)] + a2 * np.abs(
                r_along[i][:, None] - m_along[best[i][1]][None, :]
            )
            leg = bool(rig.grounded[int(r_br[i][-1])]) and bool(motion.grounded[int(mb[-1])])
            bones = (rig.positions, motion.positions) if leg else None
            anchored[i] = (trellis, bones)
            best[i] = _anchor_limb(best[i], r_br[i], mb, r_limb, m_limb, trellis, bones)
    # Mirror twins leave the trunk at the same joint of their clip limbs: a
    # rig limb and its twin (first joints mirrored across the plane) take
    # the clip limbs' first or second joints alike, whichever the two cost
    # less at (RobotExpressive's legs in the dance: the left one from the
    # clip's knee, the right one from its thigh).
    best = _twin_anchors(rig, motion, r_br, m_br, r_limb, m_limb, best, anchored)
    # An arm the rig cut at its elbow (usdrig.rig.elbows) bends there, as the
    # clip's arm bends at the joint its name calls the elbow (a forearm or
    # lower arm): the forearm takes that joint and the upper arm the one above
    # it. By position a toy's shoulder, under a big head, had taken the clip's
    # clavicle (the Knight, the Barbarian, the Soldier walking) and the
    # Quaternius character's fist a finger.
    if rig.elbows is not None:
        for i in anchored:
            best[i] = _anchor_elbow(best[i], r_br[i], m_br[best[i][1]], rig, motion, anchored[i][0])
    # The joint below the forearm is a hand, or what the hand holds (the KayKit
    # shields and axes, usdrig.rig.clustering): it turns as the clip's hand,
    # not as a finger of it (they had taken the dance's pinky and turned with
    # its curl).
    for i in anchored:
        best[i] = _hand_below_forearm(best[i], r_br[i], m_br[best[i][1]], motion)
    # A piece of a limb turns with the clip limb's first joint, as a whole:
    # the larger limb takes the joints below (RobotExpressive's upper arm,
    # below its shoulder ball, had pointed along the clip's fingers); the
    # trunk above it stays the clip's trunk.
    for i in minor_pieces:
        rb = r_br[i].tolist()
        first = int(r_limb[rb[-1]])
        above = set(rb[: rb.index(first)])
        cost, mb_i, pairs = best[i]
        keep = [(r, m) for r, m in pairs if r == first or (r in above and m_limb[m] < 0)]
        best[i] = (cost, mb_i, keep)
    return best


def _anchor_limb(
    choice: tuple[float, int, list[tuple[int, int]]],
    rb: np.ndarray,
    mb: np.ndarray,
    r_limb: np.ndarray,
    m_limb: np.ndarray,
    trellis: np.ndarray,
    along_bones: tuple[np.ndarray, np.ndarray] | None = None,
    head: int | None = None,
) -> tuple[float, int, list[tuple[int, int]]]:
    """*choice* with the rig limb's first joint on one of the clip limb's first two joints.

    *rb* and *mb* are the rig and clip branches of the choice, *trellis* their
    node costs (len(rb), len(mb)). Where the trellis put the first joint
    deeper, on the trunk or nowhere, it moves to the head (of the two, the one
    whose limb costs less) and the joints below it are matched again by the
    same trellis, among the clip joints below the head: moving the first joint alone left
    a short leg's shin on the clip's foot and its foot on the toes
    (RobotExpressive: its knee at 18 % of its height, the CMU walker's at 34 %),
    and the shin pointed like a foot. Q stays the branch's cost.

    With *along_bones* (rig and clip positions; given for a leg on a leg), the
    clip limb's first joint is no head when its bone (to the next joint of the
    clip branch) leaves the rig's leg (from its first joint to the branch's
    last) at more than ``MAPPING_HEAD_ANGLE`` beyond the second's: a clip's hip
    joint is a pelvis bone inside its hips, leaving them sideways (CMU's
    ``LHipJoint``, 42 degrees off its thigh), and a rig's first leg joint that
    points down the leg is its thigh. BrainStem's thighs, on the hip joints by
    position, had been turned out along them: the legs splayed.

    *head* (0 or 1) chooses the head instead (mirror twins, ``_twin_anchors``).
    """
    q, j, pairs = choice
    if j < 0:
        return choice
    first = int(r_limb[int(rb[-1])])
    root = int(m_limb[int(mb[-1])])
    on_branch = mb.tolist()
    on_rig = rb.tolist()
    if first < 0 or root < 0 or root not in on_branch or first not in on_rig[1:]:
        return choice  # (a rig root off the mirror plane, BrainStem's thigh, stays the hips)
    k = on_branch.index(root)
    heads = on_branch[k : k + 2]
    if head is not None:  # that one of the two (usdrig's mirror twins)
        if k + head >= len(on_branch):
            return choice
        heads = [on_branch[k + head]]
    now = dict(pairs).get(first)
    f = on_rig.index(first)
    if along_bones is not None and f + 1 < len(on_rig) and k + 2 < len(on_branch):
        rp, mp = along_bones
        bone = rp[on_rig[-1]] - rp[first]  # the leg, from its first joint to its last

        def angle(h: int) -> float:
            d = mp[on_branch[on_branch.index(h) + 1]] - mp[h]
            c = float(bone @ d) / max(float(np.linalg.norm(bone) * np.linalg.norm(d)), 1e-12)
            return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))

        if len(heads) == 2 and angle(heads[0]) > angle(heads[1]) + tolerances.MAPPING_HEAD_ANGLE:
            heads = heads[1:]
    if now in heads:
        return choice
    best: tuple[float, list[tuple[int, int]]] | None = None
    for h in heads:
        t = on_branch.index(h)
        below = trellis[f + 1 :, t + 1 :]
        cost = float(trellis[f, t])
        limb_pairs = [(first, h)]
        if below.shape[0] and below.shape[1]:
            more, sub = match_either(below)
            limb_pairs += [(on_rig[f + 1 + a], on_branch[t + 1 + b]) for a, b in sub]
            cost += more
        if best is None or cost < best[0] - 1e-12:
            best = (cost, limb_pairs)
    limb = set(on_rig[f:])
    above = [(r, mm) for r, mm in pairs if r not in limb]
    return q, j, above + best[1]


# A clip joint whose name calls it the elbow: its bone is the forearm
# (CMU's LeftForeArm, Bandai's LowerArm_L, Mixamo's LeftForeArm, Elbow_L).
_ELBOW_NAME = re.compile(r"fore_?arm|lower_?arm|elbow", re.IGNORECASE)


def _anchor_elbow(
    choice: tuple[float, int, list[tuple[int, int]]],
    rb: np.ndarray,
    mb: np.ndarray,
    rig: MapTree,
    motion: MapTree,
    trellis: np.ndarray,
) -> tuple[float, int, list[tuple[int, int]]]:
    """*choice* with a rig elbow on the clip branch's elbow and its upper arm on
    the joint above; the rig joints below the elbow matched again by *trellis*
    among the clip joints below it. Unchanged when the branch has no rig elbow
    below a joint of the same limb, or the clip branch names no elbow below a
    limb joint."""
    q, j, pairs = choice
    if j < 0 or rig.elbows is None:
        return choice
    on_rig, on_branch = rb.tolist(), mb.tolist()
    e = next((k for k in range(1, len(on_rig)) if rig.elbows[on_rig[k]]), None)
    if e is None:
        return choice
    names = [motion.names[m] for m in on_branch]
    t = next((k for k in range(1, len(on_branch)) if _ELBOW_NAME.search(names[k])), None)
    if t is None:
        return choice
    mapped = dict(pairs)
    if on_rig[e - 1] not in mapped or on_rig[e] not in mapped:
        return choice  # the upper arm or the forearm follows its parent: leave it so
    limb = set(on_rig[e - 1 :])
    out = [(r, m) for r, m in pairs if r not in limb]
    out += [(on_rig[e - 1], on_branch[t - 1]), (on_rig[e], on_branch[t])]
    below = trellis[e + 1 :, t + 1 :]
    if below.shape[0] and below.shape[1]:
        _more, sub = match_either(below)
        out += [(on_rig[e + 1 + a], on_branch[t + 1 + b]) for a, b in sub]
    return q, j, out


def _hand_below_forearm(
    choice: tuple[float, int, list[tuple[int, int]]],
    rb: np.ndarray,
    mb: np.ndarray,
    motion: MapTree,
) -> tuple[float, int, list[tuple[int, int]]]:
    """*choice* with the rig joint below the one on the clip's forearm (a joint
    the name calls the elbow) on the clip joint below the forearm, the hand,
    where the matching had put it deeper, on a finger."""
    q, j, pairs = choice
    if j < 0:
        return choice
    on_rig, on_branch = rb.tolist(), mb.tolist()
    mapped = dict(pairs)
    k = next(
        (
            k
            for k in range(len(on_rig) - 1)
            if on_rig[k] in mapped
            and mapped[on_rig[k]] in on_branch
            and _ELBOW_NAME.search(motion.names[mapped[on_rig[k]]])
        ),
        None,
    )
    if k is None:
        return choice
    t = on_branch.index(mapped[on_rig[k]])
    hand = on_rig[k + 1]
    if t + 1 >= len(on_branch) or mapped.get(hand) not in on_branch[t + 1 :]:
        return choice
    return q, j, [(r, on_branch[t + 1] if r == hand else m) for r, m in pairs]


def _twin_anchors(
    rig: MapTree,
    motion: MapTree,
    r_br: list[np.ndarray],
    m_br: list[np.ndarray],
    r_limb: np.ndarray,
    m_limb: np.ndarray,
    best: list[tuple[float, int, list[tuple[int, int]]]],
    anchored: dict[int, tuple[np.ndarray, tuple[np.ndarray, np.ndarray] | None]],
) -> list[tuple[float, int, list[tuple[int, int]]]]:
    """*best* with mirror-twin rig limbs anchored at the same depth of their clip limbs.

    Twins: two rig limbs' first joints on opposite sides whose positions mirror
    across the plane (x negated) within ``MAPPING_SIDE_MARGIN`` of the height,
    each anchored (*anchored*: branch -> its trellis and bone directions) on a
    clip limb on its side. The depth is the anchored clip joint's place in its
    clip limb (0: the limb's first joint, 1: the next). When the twins' depths
    differ, every branch of both is anchored again at the depth whose trellis
    cost, summed over their limb joints, is lower.
    """
    best = list(best)
    by_first: dict[int, list[int]] = {}
    for i in anchored:
        first = int(r_limb[int(r_br[i][-1])])
        if first >= 0 and int(m_limb[int(m_br[best[i][1]][-1])]) >= 0:
            by_first.setdefault(first, []).append(i)
    side = _sides(rig)

    def depth(i: int, first: int) -> int | None:
        mb = m_br[best[i][1]].tolist()
        m = dict(best[i][2]).get(first)
        root = int(m_limb[mb[-1]])
        if m is None or m not in mb or root not in mb:
            return None
        return mb.index(m) - mb.index(root)

    def limb_cost(i: int, choice: tuple[float, int, list[tuple[int, int]]], first: int) -> float:
        rb, mb = r_br[i].tolist(), m_br[choice[1]].tolist()
        below = set(rb[rb.index(first) :])
        trellis = anchored[i][0]
        return float(
            sum(trellis[rb.index(r), mb.index(m)] for r, m in choice[2] if r in below and m in mb)
        )

    flip = np.array([-1.0, 1.0, 1.0])

    def mirror_of(a: int, b: int) -> bool:  # rig joints mirrored across the plane
        far = np.abs(rig.positions[a] - flip * rig.positions[b]).max()
        return bool(far <= tolerances.MAPPING_SIDE_MARGIN)

    firsts = sorted(by_first)
    twins = [
        (f, g)
        for a_pos, f in enumerate(firsts)
        for g in firsts[a_pos + 1 :]
        if side[f] != 0 and side[g] == -side[f] and mirror_of(f, g)
    ]
    for f, g in twins:
        branches_ = [(i, f) for i in by_first[f]] + [(i, g) for i in by_first[g]]
        depths = {depth(i, j) for i, j in branches_}
        if len(depths) < 2 or None in depths or not depths <= {0, 1}:
            continue
        options = {}
        for d in sorted(depths):
            moved = {
                i: _anchor_limb(
                    best[i], r_br[i], m_br[best[i][1]], r_limb, m_limb, anchored[i][0], None, d
                )
                for i, _j in branches_
            }
            options[d] = (sum(limb_cost(i, moved[i], j) for i, j in branches_), moved)
        _cost, moved = min(options.values(), key=lambda o: o[0])
        for i, choice in moved.items():
            best[i] = choice
    # and below the first joints: a twin's branch (its leaf mirrors the other's)
    # takes the same joints of its clip limb as the other, whichever pairing of
    # the two costs less (RobotExpressive's walk: one shoe on the clip's toes,
    # the other on its foot)
    for f, g in twins:
        for i in by_first[f]:
            near = [k for k in by_first[g] if mirror_of(int(r_br[i][-1]), int(r_br[k][-1]))]
            if len(near) == 1:
                best = _twin_pairs(r_br, m_br, m_limb, best, anchored, (i, f), (near[0], g))
    return best


def _twin_pairs(
    r_br: list[np.ndarray],
    m_br: list[np.ndarray],
    m_limb: np.ndarray,
    best: list[tuple[float, int, list[tuple[int, int]]]],
    anchored: dict[int, tuple[np.ndarray, tuple[np.ndarray, np.ndarray] | None]],
    one: tuple[int, int],
    other: tuple[int, int],
) -> list[tuple[float, int, list[tuple[int, int]]]]:
    """*best* with two twin branches (branch, first joint) paired alike below their
    first joints: the same steps down the rig limb on the same steps down the
    clip limb, the cheaper of the two pairings, where both limbs have the shape."""

    def steps(i: int, first: int) -> list[tuple[int, int]] | None:
        rb, mb = r_br[i].tolist(), m_br[best[i][1]].tolist()
        root = int(m_limb[mb[-1]])
        if root not in mb or first not in rb:
            return None
        f, k = rb.index(first), mb.index(root)
        return sorted((rb.index(r) - f, mb.index(m) - k) for r, m in best[i][2] if rb.index(r) >= f)

    def apply(
        i: int, first: int, rel: list[tuple[int, int]]
    ) -> tuple[tuple[float, int, list[tuple[int, int]]], float] | None:
        rb, mb = r_br[i].tolist(), m_br[best[i][1]].tolist()
        f, k = rb.index(first), mb.index(int(m_limb[mb[-1]]))
        if any(f + a >= len(rb) or k + b >= len(mb) for a, b in rel):
            return None
        above = [(r, m) for r, m in best[i][2] if rb.index(r) < f]
        limb = [(rb[f + a], mb[k + b]) for a, b in rel]
        cost = float(sum(anchored[i][0][f + a, k + b] for a, b in rel))
        return (best[i][0], best[i][1], above + limb), cost

    (i, f), (j, g) = one, other
    si, sj = steps(i, f), steps(j, g)
    if si is None or sj is None or si == sj:
        return best
    if len(r_br[i]) - r_br[i].tolist().index(f) != len(r_br[j]) - r_br[j].tolist().index(g):
        return best
    options = []
    for rel in (si, sj):
        a, b = apply(i, f, rel), apply(j, g, rel)
        if a is not None and b is not None:
            options.append((a[1] + b[1], a[0], b[0]))
    if not options:
        return best
    _cost, ci, cj = min(options, key=lambda o: o[0])
    best = list(best)
    best[i], best[j] = ci, cj
    return best


def _alternatives(
    ranked: list[tuple[float, int]], chosen: int, m_br: list[np.ndarray], names: tuple[str, ...]
) -> tuple[tuple[str, float], ...]:
    """The three cheapest animation branches after the chosen one, one per leaf joint."""
    out: list[tuple[str, float]] = []
    for q, j in ranked:
        leaf = names[int(m_br[j][-1])]
        if j == chosen or any(leaf == n for n, _ in out) or not np.isfinite(q):
            continue
        out.append((leaf, float(q)))
        if len(out) == 3:
            break
    return tuple(out)


def _centroids(tree: MapTree) -> np.ndarray:
    """(N, 3) the middle of each node's own extent: halfway from its pivot to its tip."""
    return tree.positions if tree.tips is None else (tree.positions + tree.tips) / 2.0


def _head_limbs(
    rig: MapTree,
    r_br: list[np.ndarray],
    r_limb: np.ndarray,
    r_side: np.ndarray,
    kept: np.ndarray,
) -> list[int]:
    """The kept branches of limbs that leave the trunk above its chest (see
    map_skeletons): limbs that do not reach the ground leave the trunk
    sideways (their first joint more to the side of the joint they leave than
    in front of it or behind) at two or more joints of one chain, above the
    joints the legs leave from; the lowest of those joints is the chest, the
    branches leaving above it are returned."""
    if rig.grounded is None:
        return []
    reach = _subtree_sums(rig.parents, rig.grounded.astype(np.float64)) > 0

    def leaves_at(first: int) -> int:
        p = int(rig.parents[first])
        while p >= 0 and r_side[p] != 0:
            p = int(rig.parents[p])
        return p

    mid = _centroids(rig)
    legs_at, others = set(), {}
    for i in np.flatnonzero(kept).tolist():
        first = int(r_limb[int(r_br[i][-1])])
        if first < 0:
            continue
        at = leaves_at(first)
        if at < 0:
            continue
        if reach[first]:
            legs_at.add(at)
            continue
        # a limb leaves the trunk sideways, as arms and ears do; one leaving
        # it to the front or back (the cyberpunk walker's back plates) is no
        # arm and marks no chest
        off = rig.positions[first] - mid[at]
        if abs(float(off[0])) >= abs(float(off[2])):
            others.setdefault(at, []).append(i)
    levels = [a for a in others if a not in legs_at]
    if len(levels) < 2:
        return []
    chains = {a: set(_path_from_root(rig.parents, a)) for a in levels}
    chest = [a for a in levels if all(a in chains[b] for b in levels)]
    if not chest:
        return []  # not one chain: two trunks, or branches of one
    return sorted(i for a in levels if a != chest[0] for i in others[a])


def _trunk_top(tree: MapTree) -> int:
    """The trunk's top: the node on the mirror plane whose middle is highest (-1: none)."""
    on_plane = np.flatnonzero(_sides(tree) == 0)
    if on_plane.size == 0:
        return -1
    return int(on_plane[np.argmax(_centroids(tree)[on_plane, 1])])


def _limb_roots(tree: MapTree) -> np.ndarray:
    """(N,) for each node, the first node off the mirror plane on its path from the root (-1: none).

    A clip's arm is the subtree of its first sided joint (``RightShoulder``,
    ``RHipJoint``); joints on the mirror plane (hips, spine, neck, head) belong
    to no limb.
    """
    side = _sides(tree)
    out = np.full(tree.n, -1, np.int64)
    for j, p in enumerate(tree.parents.tolist()):
        if side[j] == 0:
            continue
        out[j] = out[p] if p >= 0 and out[p] >= 0 and side[p] == side[j] else j
    return out


def _branch_side(rb: np.ndarray, side: np.ndarray, limb_root: np.ndarray) -> float:
    """The side of a rig branch: its tip's, or if that is on the plane, its limb's first joint's.

    A sword held across the body ends near the mirror plane, but the arm that
    holds it leaves the trunk on one side (KayKit's Knight).
    """
    leaf = int(rb[-1])
    if side[leaf] != 0 or limb_root[leaf] < 0:
        return float(side[leaf])
    return float(side[int(limb_root[leaf])])


def _sides(tree: MapTree) -> np.ndarray:
    """(N,) -1, 0 or +1: the side of the mirror plane (x = 0) each node's tip is on."""
    if tree.sides is not None:
        return tree.sides.astype(np.float64)
    x = (tree.tips if tree.tips is not None else tree.positions)[:, 0]
    return np.where(np.abs(x) > tolerances.MAPPING_SIDE_MARGIN, np.sign(x), 0.0)


def _shared_joints(
    source: np.ndarray,
    rig_branches: list[np.ndarray],
    choices: list[tuple[float, int, list[tuple[int, int]]]],
    motion_branches: list[np.ndarray],
) -> np.ndarray:
    """Keep limb joints off rig joints that several limbs share.

    A rig joint on kept branches that go to different animation limbs (a
    pelvis part above both legs) may only take an animation joint that those
    limbs share (the clip's hips); otherwise one leg's swing would carry the
    other leg. Such an assignment moves down each branch that made it, to that
    branch's next unassigned rig joint, and the shared joint takes the deepest
    animation joint the limbs share.
    """
    source = source.copy()
    n = source.shape[0]
    through: list[list[int]] = [[] for _ in range(n)]
    for b, rb in enumerate(rig_branches):
        for r in rb.tolist():
            through[r].append(b)
    for r in range(n):
        limbs = {choices[b][1] for b in through[r]}
        if len(limbs) < 2 or source[r] < 0:
            continue
        first = motion_branches[limbs.pop()].tolist()
        common = set(first)
        for j in limbs:
            common &= set(motion_branches[j].tolist())
        deepest = max((first.index(c), c) for c in common)[1] if common else -1
        if int(source[r]) in common:
            continue
        for b in through[r]:
            pairs = dict(choices[b][2])
            m = pairs.get(r)
            if m is None or m in common:
                continue
            rb = rig_branches[b].tolist()
            for below in rb[rb.index(r) + 1 :]:
                if source[below] < 0 and below not in pairs:
                    source[below] = m
                    break
                if below in pairs:
                    break  # the branch's next joint has its own animation joint
        source[r] = deepest
    return source


# --- mapping files ------------------------------------------------------------
