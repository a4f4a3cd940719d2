"""Edge collapse: quadrics, costs, criteria, history; tree extraction and pivots."""

from __future__ import annotations

from dataclasses import replace

import networkx as nx
import numpy as np
import pytest

from usdrig.rig.clustering import ClusterInput, Criteria, collapse, initial_quadrics
from usdrig.rig.tree import betweenness, build_tree


def make_input(centres, edges, touch=None) -> ClusterInput:
    centres = np.asarray(centres, float)
    edges = np.asarray(edges, np.int64).reshape(-1, 2)
    n = centres.shape[0]
    return ClusterInput(
        centres=centres,
        areas=np.ones(n),
        samples=np.full(n, 100),
        edges=edges,
        touch=np.full((edges.shape[0], 2), 10.0) if touch is None else np.asarray(touch, float),
        diagonal=float(np.linalg.norm(np.ptp(centres, axis=0))) or 1.0,
    )


def test_quadric_is_squared_distance_to_edge_lines() -> None:
    centres = np.array([[0.0, 0, 0], [1, 0, 0], [0, 2, 0]])
    edges = np.array([[0, 1], [0, 2]])
    q = initial_quadrics(centres, edges)
    p = np.array([0.3, -0.7, 0.5])
    pt = np.append(p, 1.0)
    # Node 0 has lines along x and along y through the origin.
    d2_x = p[1] ** 2 + p[2] ** 2
    d2_y = p[0] ** 2 + p[2] ** 2
    assert pt @ q[0] @ pt == pytest.approx(d2_x + d2_y)


def test_cycle_criterion_turns_a_ring_with_a_tail_into_a_tree() -> None:
    # A square ring 0-1-2-3 with a tail 3-4-5.
    centres = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 2, 0], [0, 3, 0]]
    edges = [[0, 1], [1, 2], [2, 3], [0, 3], [3, 4], [4, 5]]
    res = collapse(make_input(centres, edges), Criteria(branch="", cycle=True))
    # In the multigraph sense the whole ring is one 2-edge-connected block: one node.
    assert res.n_clusters == 3
    assert len(set(res.labels[:4].tolist())) == 1
    assert res.labels[4] != res.labels[5]
    g = nx.Graph(res.edges.tolist())
    assert nx.is_tree(g)
    assert res.history.shape == (3, 2)
    assert np.all(np.diff(res.costs) >= -1e-12) or res.costs.size == 3


def test_literal_either_reading_destroys_branching() -> None:
    # A star: centre 0 with three arms of two nodes each.
    centres = [[0, 0, 0], [1, 0, 0], [2, 0, 0], [-1, 0, 0], [-2, 0, 0], [0, 1, 0], [0, 2, 0]]
    edges = [[0, 1], [1, 2], [0, 3], [3, 4], [0, 5], [5, 6]]
    inp = make_input(centres, edges)
    either = collapse(inp, Criteria(branch="either", cycle=True))
    both = collapse(inp, Criteria(branch="both", cycle=True))
    assert both.n_clusters == 7  # no two junctions touch, no cycles: nothing collapses
    assert either.n_clusters < 7
    assert max(dict(nx.Graph(either.edges.tolist()).degree()).values(), default=0) <= 2


def test_attach_merges_a_part_mostly_in_contact() -> None:
    centres = [[0, 0, 0], [1, 0, 0], [2, 0, 0]]
    edges = [[0, 1], [1, 2]]
    touch = [[90, 5], [2, 3]]  # 90 of node 0's 100 samples touch node 1
    res = collapse(make_input(centres, edges, touch), Criteria(branch="", cycle=False, attach=0.5))
    assert res.labels.tolist() == [0, 0, 1]


def test_satellites_join_their_host() -> None:
    """Three tufts in a row on a head, each touching the head: all join it.

    A finger chain on a palm (only its base touches the palm) stays, and so
    does a part too large for its host.
    """
    from dataclasses import replace

    # 0 head; 1-2-3 tufts, each touching the head; 4 palm, 5-6 a finger chain
    # (only 5 touches the palm); 7 a big part touching the head and tuft 3.
    centres = [
        [0, 0, 0],
        [1, 1, 0],
        [0, 1, 0],
        [-1, 1, 0],
        [3, 0, 0],
        [4, 0, 0],
        [5, 0, 0],
        [-2, 0, 0],
    ]
    edges = [[0, 1], [0, 2], [0, 3], [1, 2], [2, 3], [0, 4], [4, 5], [5, 6], [0, 7], [3, 7]]
    inp = make_input(centres, edges)
    areas = np.array([10.0, 0.5, 0.9, 0.5, 3.0, 0.2, 0.2, 6.0])
    inp = replace(inp, areas=areas)
    res = collapse(inp, Criteria(branch="", cycle=False, satellite=0.1))
    labels = res.labels.tolist()
    assert labels[1] == labels[2] == labels[3] == labels[0]  # tufts merged into the head
    assert len({labels[0], labels[4], labels[5], labels[6], labels[7]}) == 5
    off = collapse(inp, Criteria(branch="", cycle=False))
    assert off.n_clusters == 8


def test_mirrored_satellites_join_a_head_on_the_plane() -> None:
    """An eye and a brow on each side of a head (mirror twins, side masks 2 and
    4), each eye touching its brow and the head, each brow the head: with the
    symmetry rule they had stayed four joints (the KayKit Barbarian's eyes and
    brows: ARI 0.347); as satellites of the head they join it (0.499), and
    the two sides still never join each other away from it."""
    from dataclasses import replace

    # 0 head (centre); 1 left eye, 2 left brow, 3 right eye, 4 right brow;
    # 5 a left arm and 6 a right arm, touching only the head
    centres = [
        [0, 0, 0],
        [1, 0.2, 0],
        [1, 0.6, 0],
        [-1, 0.2, 0],
        [-1, 0.6, 0],
        [3, 0, 0],
        [-3, 0, 0],
    ]
    edges = [[0, 1], [0, 2], [1, 2], [0, 3], [0, 4], [3, 4], [0, 5], [0, 6]]
    inp = replace(make_input(centres, edges), areas=np.array([20.0, 0.5, 0.5, 0.5, 0.5, 4, 4]))
    sides = np.array([1, 4, 4, 2, 2, 4, 2])
    res = collapse(inp, Criteria(branch="", cycle=False, satellite=0.1), sides=sides)
    labels = res.labels.tolist()
    assert labels[0] == labels[1] == labels[2] == labels[3] == labels[4]
    assert len({labels[0], labels[5], labels[6]}) == 3  # arms are no satellites
    alone = collapse(inp, Criteria(branch="", cycle=False), sides=sides)
    assert alone.n_clusters == 7


def test_a_band_riding_on_the_locks_of_a_head_joins_it_with_them() -> None:
    """Two buns of hair (mirror twins) on a head, and a band across the head
    that touches the buns but not the head (Kenney mini female-b): the band
    rides on the head's bumps, so the buns are still satellites of the head
    and the band joins it after them (they had stayed three joints: ARI 0.248,
    0.845 now). A finger chain on a palm still stays (its tip has one
    neighbour)."""
    from dataclasses import replace

    # 0 head (centre); 1 left bun, 2 right bun, 3 band (centre, touching only
    # the buns); 4 palm, 5-6 a finger chain
    centres = [[0, 0, 0], [1, 1, 0], [-1, 1, 0], [0, 1.2, 0], [3, 0, 0], [4, 0, 0], [5, 0, 0]]
    edges = [[0, 1], [0, 2], [1, 3], [2, 3], [0, 4], [4, 5], [5, 6]]
    inp = replace(make_input(centres, edges), areas=np.array([20.0, 1, 1, 1, 3, 0.2, 0.2]))
    sides = np.array([1, 4, 2, 1, 0, 0, 0])
    res = collapse(inp, Criteria(branch="", cycle=False, satellite=0.1), sides=sides)
    labels = res.labels.tolist()
    assert labels[0] == labels[1] == labels[2] == labels[3]
    assert len({labels[0], labels[4], labels[5], labels[6]}) == 4


def test_mirrored_parts_attached_to_a_head_on_the_plane_join_it() -> None:
    """Locks of hair on each side of a head (mirror twins), most of their
    surface on the head and touching each other, and a lock tip touching only
    its lock: no leaves and no satellites, so with the symmetry rule they had
    stayed joints of their own (the Quaternius Soldier's helmet and hair: ARI
    0.176); attached to the head (at least Criteria.attach of their samples on
    it) they join it and the head stays on the plane (0.995). Arms, touching
    the head with a tenth of their samples, stay apart."""
    from dataclasses import replace

    # 0 head (centre); 1, 2 left locks, 3 left tip; 4, 5 right locks, 6 right
    # tip; 7 left arm, 8 right arm
    centres = [
        [0, 0, 0],
        [1, 0.2, 0],
        [1, 0.6, 0],
        [1.5, 0.8, 0],
        [-1, 0.2, 0],
        [-1, 0.6, 0],
        [-1.5, 0.8, 0],
        [3, 0, 0],
        [-3, 0, 0],
    ]
    edges = [[0, 1], [0, 2], [1, 2], [2, 3], [0, 4], [0, 5], [4, 5], [5, 6], [0, 7], [0, 8]]
    touch = [[5, 60], [5, 55], [20, 20], [10, 10], [5, 60], [5, 55], [20, 20], [10, 10]]
    touch += [[5, 10], [5, 10]]
    inp = replace(make_input(centres, edges, touch), areas=np.array([20.0] + [1.0] * 6 + [4, 4]))
    sides = np.array([1, 4, 4, 4, 2, 2, 2, 4, 2])
    res = collapse(inp, Criteria(branch="", cycle=False, attach=0.4), sides=sides)
    labels = res.labels.tolist()
    assert labels[0] == labels[1] == labels[2] == labels[4] == labels[5]
    # the tips (a tenth on their lock) and the arms stay; no cluster holds both sides
    assert len({labels[0], labels[3], labels[6], labels[7], labels[8]}) == 5
    alone = collapse(inp, Criteria(branch="", cycle=False), sides=sides)
    assert alone.n_clusters == 9
    # attached parts of one side (the two left locks) join each other as before,
    # and the pair joins the head too
    tight = [list(t) for t in touch]
    tight[2] = [60, 60]
    tight[6] = [60, 60]
    inp2 = replace(inp, touch=np.asarray(tight, float))
    labels = collapse(inp2, Criteria(branch="", cycle=False, attach=0.4), sides=sides).labels
    assert labels[0] == labels[1] == labels[2] == labels[4] == labels[5]


def test_mirror_twins_collapse_together() -> None:
    """Two mirrored limbs whose greedy order differs (the right one's parts sit
    a little closer, so it collapses B-C where the left collapses A-B, each
    collapse taking the other's junction away): with their twins given, the
    first collapse's mirror image follows at once and the limbs come out with
    the same joints (the flying robot's two hands had taken different
    fingers)."""
    # 0 hub (centre); left A1 B2 C3 D4; right A5 B6 C7 D8, its C nearer B
    centres = [
        [0, 0, 0],
        [-1, 0, 0],
        [-2, 0, 0],
        [-2, 1.0, 0],
        [-3, 0.5, 0],
        [1, 0, 0],
        [2, 0, 0],
        [2, 0.6, 0],
        [3, 0.5, 0],
    ]
    edges = [[0, 1], [1, 2], [1, 3], [2, 3], [2, 4], [3, 4]]
    edges += [[0, 5], [5, 6], [5, 7], [6, 7], [6, 8], [7, 8]]
    inp = make_input(centres, edges)
    sides = np.array([1, 2, 2, 2, 2, 4, 4, 4, 4])
    twins = np.array([0, 5, 6, 7, 8, 1, 2, 3, 4])
    crit = Criteria(branch="both", cycle=False)
    alone = collapse(inp, crit, sides=sides).labels
    assert alone[1] == alone[2] and alone[6] == alone[7]  # A-B on the left, B-C on the right
    labels = collapse(inp, crit, sides=sides, twins=twins).labels
    for a in range(1, 5):
        for b in range(1, 5):
            assert (labels[a] == labels[b]) == (labels[a + 4] == labels[b + 4])
    assert labels[2] == labels[3] and labels[1] != labels[2]


def test_twin_contacts_are_read_alike() -> None:
    """A finger on each hand, 0.5 and 0.36 of its samples on its palm (twins
    differ by their sampling): alone the attachment test (0.4) joins one
    finger only; with the twins given, each reads the mean, 0.43, and both
    join their palm."""
    # 0 body (centre); 1 left palm, 2 left finger; 3 right palm, 4 right finger
    centres = [[0, 0, 0], [-1, 0, 0], [-1.5, 0, 0], [1, 0, 0], [1.5, 0, 0]]
    edges = [[0, 1], [1, 2], [0, 3], [3, 4]]
    touch = [[5, 5], [20, 50], [5, 5], [20, 36]]
    inp = make_input(centres, edges, touch)
    sides = np.array([1, 2, 2, 4, 4])
    twins = np.array([0, 3, 4, 1, 2])
    crit = Criteria(branch="", cycle=False, attach=0.4)
    alone = collapse(inp, crit, sides=sides).labels
    assert alone[1] == alone[2] and alone[3] != alone[4]
    labels = collapse(inp, crit, sides=sides, twins=twins).labels
    assert labels[1] == labels[2] and labels[3] == labels[4] and labels[1] != labels[3]


def test_low_resolution_continues_from_high_resolution() -> None:
    centres = [[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [3.1, 0, 0]]
    edges = [[0, 1], [1, 2], [2, 3], [3, 4]]
    inp = make_input(centres, edges)
    high = collapse(inp, Criteria(branch="both", cycle=True))
    low = collapse(inp, Criteria(branch="both", cycle=True, min_length=0.1), start=high)
    assert high.n_clusters == 5
    assert low.n_clusters == 4
    # Nested: nodes together at high resolution stay together at low resolution.
    for a in range(5):
        for b in range(5):
            if high.labels[a] == high.labels[b]:
                assert low.labels[a] == low.labels[b]
    assert low.history.shape[0] == high.history.shape[0] + 1


def test_collapse_is_deterministic() -> None:
    rng = np.random.default_rng(3)
    g = nx.random_labeled_tree(60, seed=3)
    g.add_edges_from([(0, 7), (3, 20), (11, 40), (25, 26), (50, 59)])
    inp = make_input(rng.random((60, 3)), sorted(tuple(sorted(e)) for e in g.edges()))
    a = collapse(inp, Criteria(branch="both", cycle=True))
    b = collapse(inp, Criteria(branch="both", cycle=True))
    assert np.array_equal(a.labels, b.labels) and np.array_equal(a.history, b.history)
    assert 1 < a.n_clusters < 60
    assert nx.is_tree(nx.Graph(a.edges.tolist()))


def test_betweenness_matches_networkx() -> None:
    g = nx.random_geometric_graph(120, 0.2, seed=5)
    g = nx.convert_node_labels_to_integers(g.subgraph(max(nx.connected_components(g), key=len)))
    pos = np.array([g.nodes[i]["pos"] for i in g])
    e = np.array(sorted(tuple(sorted(x)) for x in g.edges()))
    length = np.linalg.norm(pos[e[:, 0]] - pos[e[:, 1]], axis=1)
    for u, v in g.edges():
        g[u][v]["w"] = float(np.linalg.norm(pos[u] - pos[v]))
    ref = nx.betweenness_centrality(g, weight="w", normalized=False)
    ours = betweenness(len(pos), e, length)
    np.testing.assert_allclose(ours, 2 * np.array([ref[i] for i in range(len(pos))]), atol=1e-9)


def test_tree_pivots_sit_where_clusters_meet() -> None:
    # Three components in a row; clusters {0}, {1, 2}.
    labels = np.array([0, 1, 1])
    edges = np.array([[0, 1], [1, 2]])
    meet = np.array([[0.5, 0, 0], [1.5, 0, 0]])
    centres = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    tree = build_tree(labels, 2, edges, meet, np.array([10.0, 10.0]), centres, np.ones(3))
    assert tree.parents.tolist() == [-1, 0]
    assert tree.root_node == 1  # the middle node lies between the others
    assert tree.order[0] == 1  # its cluster is the root
    np.testing.assert_allclose(tree.pivots[1], [0.5, 0, 0])  # not the centroid of {0}


def test_apart_groups_never_share_a_cluster() -> None:
    """collapse(apart=...): a trunk and the limb leaving it stay apart even where
    every criterion would merge them; nodes in no group merge as before."""
    centres = [[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]]
    edges = [[0, 1], [1, 2], [2, 3]]
    inp = make_input(centres, edges)
    crit = Criteria(branch="", cycle=False, min_length=1.0)  # every edge collapses
    assert collapse(inp, crit).n_clusters == 1
    # 0 and 1 on one side of group 0, 3 on the other; 2 in no group
    res = collapse(inp, crit, apart=np.array([0, 0, -1, 1]))
    assert res.n_clusters == 2
    assert res.labels[0] == res.labels[1] != res.labels[3]
    # the free node joined one side, and the two sides never met through it
    assert res.labels[2] in (res.labels[1], res.labels[3])


def test_a_node_may_be_in_one_apart_group_per_column() -> None:
    """collapse(apart=(C, K)): the narrowing's groups and the limbs' groups
    (usdrig.rig.limbs) together; node 1 is in both, so it joins neither 0
    (the other side of column 0's group) nor 2 (of column 1's)."""
    centres = [[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]]
    edges = [[0, 1], [1, 2], [2, 3]]
    inp = make_input(centres, edges)
    crit = Criteria(branch="", cycle=False, min_length=1.0)
    apart = np.array([[1, -1], [0, 0], [-1, 1], [-1, -1]])
    res = collapse(inp, crit, apart=apart)
    assert res.labels[1] not in (res.labels[0], res.labels[2])
    assert res.n_clusters == 3
    # one column alone lets 1 and 2 merge
    one = collapse(inp, crit, apart=apart[:, 0])
    assert one.labels[1] == one.labels[2] != one.labels[0]


def test_the_trunk_joins_the_tree_first() -> None:
    """build_tree(central=...): a central part (a neck ring) that touches the two
    halves of a chest more than the spine below it hangs from the spine, so the
    trunk is one subtree and no half of the chest carries the other."""
    # clusters: 0 spine (central), 1 left chest, 2 right chest, 3 neck ring (central)
    labels = np.arange(4)
    edges = np.array([[0, 1], [0, 2], [0, 3], [1, 3], [2, 3]])
    meet = np.array([[0.5, 1, 0], [-0.5, 1, 0], [0, 1.5, 0], [0.3, 2, 0], [-0.3, 2, 0]])
    weight = np.array([50.0, 50.0, 5.0, 40.0, 40.0])
    centres = np.array([[0.0, 0, 0], [1, 1.5, 0], [-1, 1.5, 0], [0, 2, 0]])
    plain = build_tree(labels, 4, edges, meet, weight, centres, np.ones(4))
    trunk = build_tree(
        labels, 4, edges, meet, weight, centres, np.ones(4), np.array([True, False, False, True])
    )

    def tree_edges(tree) -> set[frozenset[int]]:
        return {
            frozenset((int(tree.order[k]), int(tree.order[p])))
            for k, p in enumerate(tree.parents.tolist())
            if p >= 0
        }

    # by contact alone the spine-ring edge (the weakest) is left out: the ring
    # hangs between the chest halves; with the trunk first it is in
    assert frozenset((0, 3)) not in tree_edges(plain)
    assert frozenset((0, 3)) in tree_edges(trunk)
    # and each half of the chest hangs from the trunk, not from the other half
    assert frozenset((1, 2)) not in tree_edges(trunk)


def tree_edges(tree) -> set[frozenset[int]]:
    return {
        frozenset((int(tree.order[k]), int(tree.order[p])))
        for k, p in enumerate(tree.parents.tolist())
        if p >= 0
    }


def test_twins_hang_from_the_trunk_and_a_cut_piece_from_its_part() -> None:
    """build_tree(sides=, cuts=): two box legs pressed against each other more
    than against the torso hang from the torso, not one from the other; a
    forearm cut out of an arm, pressed against the torso more than against its
    upper arm, hangs from the upper arm."""
    # clusters: 0 torso (plane), 1 left leg, 2 right leg, 3 upper arm, 4 forearm (left)
    labels = np.arange(5)
    edges = np.array([[0, 1], [0, 2], [1, 2], [0, 3], [0, 4], [3, 4]])
    meet = np.zeros((6, 3))
    weight = np.array([10.0, 10.0, 25.0, 20.0, 20.0, 5.0])
    centres = np.array([[0.0, 1.4, 0], [0.2, 0.5, 0], [-0.2, 0.5, 0], [0.6, 1.6, 0], [0.6, 1.1, 0]])
    central = np.array([True, False, False, False, False])
    plain = tree_edges(build_tree(labels, 5, edges, meet, weight, centres, np.ones(5), central))
    assert frozenset((1, 2)) in plain and frozenset((3, 4)) not in plain
    sides = np.array([1, 2, 4, 2, 0])
    tree = tree_edges(
        build_tree(labels, 5, edges, meet, weight, centres, np.ones(5), central, sides, [(3, 4)])
    )
    assert tree == {frozenset(e) for e in ((0, 1), (0, 2), (0, 3), (3, 4))}


def test_mirrored_arms_hang_from_one_trunk_cluster() -> None:
    """build_tree(twins=): two arms whose forearms are mirror twins but whose
    upper arms are not (the KayKit Barbarian's, one strapped) hang from one
    trunk cluster, the one their summed contact is largest with: the tree had
    hung one from the chest and the other from the hips."""
    # clusters: 0 hips, 1 chest (plane), 2 left upper arm, 3 right upper arm,
    # 4 left forearm, 5 right forearm
    labels = np.arange(6)
    edges = np.array([[0, 1], [0, 2], [1, 2], [0, 3], [1, 3], [2, 4], [3, 5]])
    weight = np.array([50.0, 10.0, 30.0, 25.0, 20.0, 8.0, 8.0])
    centres = np.array(
        [[0, 1.0, 0], [0, 1.5, 0], [0.3, 1.4, 0], [-0.3, 1.4, 0], [0.7, 1.4, 0], [-0.7, 1.4, 0]]
    )
    central = np.array([True, True, False, False, False, False])
    args = (labels, 6, edges, np.zeros((7, 3)), weight, centres, np.ones(6), central)
    plain = tree_edges(build_tree(*args))
    assert frozenset((1, 2)) in plain and frozenset((0, 3)) in plain
    twins = np.array([0, 1, -1, -1, 5, 4])
    tree = tree_edges(build_tree(*args, twins=twins))
    assert frozenset((1, 2)) in tree and frozenset((1, 3)) in tree  # 30 + 20 > 10 + 25
    assert frozenset((0, 3)) not in tree


def test_an_arm_against_a_leg_stays_an_arm() -> None:
    """The branch and cycle criteria do not join a part reaching the ground with
    one that does not, both off the mirror plane and both touching a part of it
    (Kenney blocky's box arm against its box leg, both off its torso)."""
    # nodes: 0 torso (plane), 1 leg (grounded), 2 arm, 3 head (plane), 4 other leg
    edges = np.array([[0, 1], [0, 2], [1, 2], [0, 3], [2, 3], [0, 4], [1, 4]])
    touch = np.full((7, 2), 30.0)
    centres = np.array([[0.0, 1.4, 0], [0.2, 0.5, 0], [0.6, 1.3, 0], [0, 2.3, 0], [-0.2, 0.5, 0]])
    base = ClusterInput(centres, np.ones(5), np.full(5, 300), edges, touch, 3.0)
    sides = np.array([1, 2, 2, 1, 4])
    grounded = np.array([False, True, False, False, True])
    for crit in (Criteria(branch="both", cycle=False), Criteria(branch="", cycle=True)):
        merged = collapse(base, crit, sides=sides)
        assert merged.labels[1] == merged.labels[2]  # ground unknown: one limb
        known = replace(base, grounded=grounded, part_sides=sides)
        apart = collapse(known, crit, sides=sides)
        assert apart.labels[1] != apart.labels[2]


def test_an_arm_on_the_torso_against_a_leg_on_the_pelvis_stays_an_arm() -> None:
    """The trunk may be two nodes: an arm hanging from the torso against a leg
    hanging from the pelvis below it is a second limb of the trunk too (zoo
    seed 0 once its pelvis stayed apart from its torso)."""
    # nodes: 0 pelvis (plane), 1 torso (plane), 2 leg (grounded), 3 arm, 4 hand,
    # 5 head (plane)
    edges = np.array([[0, 1], [0, 2], [1, 3], [1, 5], [2, 3], [2, 4], [3, 4], [3, 5]])
    centres = np.array(
        [[0, 1.0, 0], [0, 1.6, 0], [0.3, 0.5, 0], [0.7, 1.2, 0], [0.7, 0.8, 0], [0, 2.4, 0]]
    )
    base = ClusterInput(centres, np.ones(6), np.full(6, 300), edges, np.full((8, 2), 30.0), 3.0)
    sides = np.array([1, 1, 2, 2, 2, 1])
    grounded = np.array([False, False, True, False, False, False])
    known = replace(base, grounded=grounded, part_sides=sides)
    res = collapse(known, Criteria(branch="both", cycle=False), sides=sides)
    assert res.labels[2] != res.labels[3]


def test_an_object_in_one_hand_hangs_from_the_forearm() -> None:
    """A shield and a sword in one hand touch each other and the forearm: the
    cycle merged the forearm into the shield (KayKit Knight). The shield has no
    mirror twin, touches no part of the plane and is larger than the forearm,
    which has a twin: they stay apart."""
    # 0 torso, 1 2 left upper arm and forearm, 3 4 their right twins, 5 shield,
    # 6 sword
    centres = [[0, 1.5, 0], [0.4, 1.5, 0], [0.8, 1.5, 0], [-0.4, 1.5, 0], [-0.8, 1.5, 0],
               [0.95, 1.5, 0.05], [1.0, 1.5, 0.3]]  # fmt: skip
    edges = [[0, 1], [1, 2], [0, 3], [3, 4], [2, 5], [2, 6], [5, 6]]
    inp = replace(make_input(centres, edges), areas=np.array([4.0, 1.0, 1.0, 1.0, 1.0, 3.0, 0.5]))
    twins = np.array([0, 3, 4, 1, 2, -1, -1])
    sides = np.array([1, 4, 4, 2, 2, 0, 0])
    crit = Criteria(branch="both", cycle=True)
    blind = collapse(replace(inp, part_sides=sides), crit, sides=sides)
    assert blind.labels[2] == blind.labels[5]  # no twins known: forearm and shield merge
    res = collapse(replace(inp, part_sides=sides), crit, sides=sides, twins=twins)
    assert res.labels[2] != res.labels[5]
    assert len({res.labels[a] for a in (0, 1, 2, 5)}) == 4


def touching_rows(edges, near) -> np.ndarray:
    """ClusterInput.touching from {(edge, side): sample ids}."""
    rows = [(e, s, x) for (e, s), ids in near.items() for x in ids]
    return np.array(sorted(rows), np.int64).reshape(-1, 3)


def test_a_part_held_where_two_others_meet_counts_its_samples_once() -> None:
    """A pelvis touches the torso and a belt round their junction with the same
    samples: once the two are one cluster its contact with it is the union of
    the two contacts, not their sum (zoo seed 18's pelvis had counted 59.7 %
    of its samples as touching the torso, 31.1 % do)."""
    # nodes: 0 torso, 1 belt, 2 pelvis (samples 200..299); preset joins 0 and 1
    centres = [[0, 2, 0], [0, 1.5, 0], [0, 1, 0]]
    edges = np.array([[0, 1], [0, 2], [1, 2]])
    touch = np.array([[40, 40], [10, 30], [10, 30]], float)  # 30 of the pelvis near each
    near = {(0, 0): range(0, 40), (0, 1): range(100, 140), (1, 0): range(0, 10),
            (1, 1): range(200, 230), (2, 0): range(100, 110), (2, 1): range(200, 230)}  # fmt: skip
    inp = replace(make_input(centres, edges, touch), touching=touching_rows(edges, near))
    crit = Criteria(branch="", cycle=False, attach=0.5)
    preset = np.array([0, 0, -1])
    summed = collapse(replace(inp, touching=None), crit, preset=preset)
    assert summed.labels.tolist() == [0, 0, 0]  # 60 of 100 samples: "attached"
    once = collapse(inp, crit, preset=preset)
    assert once.labels.tolist() == [0, 0, 1]  # 30 of 100
    assert once.touch.tolist() == [[20.0, 30.0]]
    # samples apart add up: the pelvis touching each with samples of its own
    near[(2, 1)] = range(230, 260)
    apart = collapse(replace(inp, touching=touching_rows(edges, near)), crit, preset=preset)
    assert apart.labels.tolist() == [0, 0, 0]


def test_bridges_match_networkx_on_random_graphs() -> None:
    import networkx as nx

    from usdrig.rig.clustering import _bridges

    rng = np.random.default_rng(7)
    for trial in range(200):
        n = int(rng.integers(1, 40))
        m = int(rng.integers(0, 2 * n + 1))
        e = rng.integers(0, n, size=(m, 2))
        e = np.unique(np.sort(e[e[:, 0] != e[:, 1]], axis=1), axis=0)
        g = nx.Graph()
        g.add_nodes_from(range(n))
        g.add_edges_from(map(tuple, e.tolist()))
        want = {(min(a, b), max(a, b)) for a, b in nx.bridges(g)}
        assert _bridges(n, e) == want, trial
    # a chain longer than the recursion limit
    chain = np.stack([np.arange(5000), np.arange(1, 5001)], axis=1)
    assert len(_bridges(5001, chain)) == 5000


def _mirrored_graph(rng: np.random.Generator, half: int, centre: int, noise: float):
    """A random contact graph mirrored across x = 0: *centre* nodes on the
    plane, *half* nodes on each side, contacts and areas of twins differing by
    up to *noise* (relative), their centres by a hundredth of a unit."""
    n = centre + 2 * half
    left = np.arange(centre, centre + half)
    twin = np.arange(n)
    twin[left], twin[left + half] = left + half, left
    pos = np.zeros((n, 3))
    pos[:centre] = np.c_[np.zeros(centre), rng.uniform(0, 4, (centre, 2))]
    pos[left] = np.c_[rng.uniform(0.5, 3, half), rng.uniform(0, 4, (half, 2))]
    pos[left + half] = pos[left] * [-1, 1, 1] + rng.normal(0, 0.01, (half, 3))
    area = np.empty(n)
    area[:centre] = rng.uniform(1, 20, centre)
    area[left] = rng.uniform(0.1, 5, half)
    area[left + half] = area[left] * (1 + rng.uniform(-noise, noise, half))
    edges, touch = set(), {}
    for a in range(n):
        for b in range(a + 1, n):
            if twin[a] == b or (a, b) in edges:
                continue
            if rng.random() < 3.0 / n:
                ta, tb = sorted((int(twin[a]), int(twin[b])))
                f = rng.uniform(0.01, 0.9, 2)
                for u, v, fu, fv in ((a, b, f[0], f[1]), (ta, tb, f[0], f[1])):
                    if (u, v) in edges:
                        continue
                    edges.add((u, v))
                    jitter = 1 + rng.uniform(-noise, noise, 2)
                    touch[(u, v)] = (100 * fu * jitter[0], 100 * fv * jitter[1])
    e = sorted(edges)
    side = np.zeros(n, np.int64)
    side[:centre], side[left], side[left + half] = 1, 2, 4
    inp = ClusterInput(
        centres=pos,
        areas=area,
        samples=np.full(n, 100),
        edges=np.asarray(e, np.int64).reshape(-1, 2),
        touch=np.asarray([touch[k] for k in e], float).reshape(-1, 2),
        diagonal=float(np.linalg.norm(np.ptp(pos, axis=0))) or 1.0,
    )
    return inp, side, twin


def test_clusters_of_a_mirrored_graph_mirror_whatever_the_noise() -> None:
    """Property (random mirrored graphs, 300 of them): with twins given, the
    collapse under the high-resolution criteria gives every pair of nodes the
    same fate as their twins (together or apart), whatever the noise between
    twins' contacts, areas and centres."""
    from usdrig.rig.build import HIGH_RESOLUTION

    rng = np.random.default_rng(2026)
    checked = 0
    for trial in range(300):
        inp, side, twin = _mirrored_graph(
            rng, int(rng.integers(2, 12)), int(rng.integers(1, 4)), 0.1
        )
        labels = collapse(inp, HIGH_RESOLUTION, sides=side, twins=twin).labels
        same = labels[:, None] == labels[None, :]
        assert np.array_equal(same, same[np.ix_(twin, twin)]), trial
        checked += int((~same).sum() > 0 and same.sum() > len(labels))
    assert checked > 100  # most graphs both merge and keep apart


def test_a_graze_on_one_side_makes_no_satellite_of_a_shoulder() -> None:
    """A big head over a T-posed toy: each shoulder ball touches the torso,
    the head and its upper arm. On one side the sampling also finds the upper
    arm grazing the head, which made that ball a satellite of the head (every
    neighbour touching the head) and left its twin a joint of its own. With
    the mirror twins given, a contact whose mirror image is missing is not
    read, and the two shoulders stay alike."""
    from dataclasses import replace

    # 0 torso, 1 head (centre); 2 left ball, 3 right ball; 4 left upper arm,
    # 5 right upper arm (grazing the head: edge 1-5, no edge 1-4)
    centres = [[0, 0, 0], [0, 2, 0], [1, 0.8, 0], [-1, 0.8, 0], [2, 0.8, 0], [-2, 0.8, 0]]
    edges = [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 4], [3, 5], [1, 5]]
    inp = replace(make_input(centres, edges), areas=np.array([8.0, 20, 0.8, 0.8, 1.4, 1.4]))
    sides = np.array([1, 1, 4, 2, 4, 2])
    twins = np.array([0, 1, 3, 2, 5, 4])
    crit = Criteria(branch="", cycle=False, satellite=0.1)
    lopsided = collapse(inp, crit, sides=sides).labels.tolist()
    # without the twins the grazed side merges (its ball and arm join the
    # trunk and the head) and the other does not
    assert len(set(lopsided)) < 6
    assert lopsided.count(lopsided[2]) == 1 and lopsided.count(lopsided[4]) == 1
    labels = collapse(inp, crit, sides=sides, twins=twins).labels.tolist()
    assert len(set(labels)) == 6  # no ball joins the head, on either side


def test_a_thigh_carries_the_body_to_the_ground_and_an_arm_beside_it_does_not() -> None:
    from usdrig.rig.clustering import carries_to_ground

    # 0 hips (plane); left: 1 thigh, 2 shin, 3 foot (on the ground), 4 an arm
    # pressed against the thigh, 5 a one-piece leg on the right with 6 an arm
    # pressed against it, 7 a pad on the shin
    edges = np.array([[0, 1], [0, 4], [0, 5], [0, 6], [1, 2], [1, 4], [2, 3], [2, 7], [5, 6]])
    grounded = np.array([False, False, False, True, False, True, False, False])
    side = np.array([1, 4, 4, 4, 4, 2, 2, 4])
    got = carries_to_ground(grounded, side, edges)
    assert got.tolist() == [False, True, True, True, False, True, False, True]


def test_cluster_contacts_are_the_union_of_their_members_samples() -> None:
    """On random graphs, every cluster edge's touch is the number of distinct
    samples of each side within the contact distance of the other, whatever
    the order the collapse merged them in (summed, the members' counts exceed
    it wherever two members touch one neighbour with the same samples)."""
    rng = np.random.default_rng(11)
    for _trial in range(40):
        n = int(rng.integers(4, 12))
        pairs = sorted(
            {tuple(sorted(rng.choice(n, 2, replace=False).tolist())) for _ in range(2 * n)}
        )
        edges = np.array(pairs, np.int64)
        near = {}
        touch = np.zeros((len(pairs), 2))
        for e, pair in enumerate(pairs):
            for side, node in enumerate(pair):
                ids = 100 * node + np.unique(rng.integers(0, 100, int(rng.integers(1, 40))))
                near[(e, side)] = ids.tolist()
                touch[e, side] = ids.size
        inp = ClusterInput(
            rng.uniform(0, 1, (n, 3)), np.ones(n), np.full(n, 100), edges, touch, 2.0,
            touching=touching_rows(edges, near),
        )  # fmt: skip
        # the file's rigid groups merge nodes whatever their contacts, so that
        # cluster edges are made of several member edges; attachment merges more
        preset = rng.integers(0, max(2, n // 2), n)
        res = collapse(inp, Criteria(branch="", cycle=False, attach=0.3), preset=preset)
        want: dict[tuple[int, int], list[set[int]]] = {}
        for e, (a, b) in enumerate(pairs):
            la, lb = int(res.labels[a]), int(res.labels[b])
            if la == lb:
                continue
            key, flip = ((la, lb), False) if la < lb else ((lb, la), True)
            sets = want.setdefault(key, [set(), set()])
            sets[int(flip)] |= set(near[(e, 0)])
            sets[1 - int(flip)] |= set(near[(e, 1)])
        got = {tuple(e): t for e, t in zip(res.edges.tolist(), res.touch.tolist(), strict=True)}
        assert set(got) == set(want)
        for key, (s0, s1) in want.items():
            assert got[key] == [float(len(s0)), float(len(s1))], key
