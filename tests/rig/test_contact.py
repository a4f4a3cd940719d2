"""Tests of the contact graph: box models built in code, and shared models."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.sparse.csgraph import minimum_spanning_tree
from scipy.spatial.distance import cdist
from scipy.spatial.transform import Rotation

from conftest import load_benchmark
from usdrig import tolerances
from usdrig.io import load_scene
from usdrig.rig import contact_broad, contact_narrow
from usdrig.rig.components import split
from usdrig.rig.contact import CONTACT, PROXIMITY, ContactGraph, contact_graph, graph_report
from usdrig.rig.sampling import sample_components

bench = load_benchmark("bench_contact")


def boxes(lo, hi):
    return bench.boxes_model(np.asarray(lo, float), np.asarray(hi, float))


def graph_of(model, **kw) -> ContactGraph:
    return contact_graph(model, sample_components(model), **kw)


def assert_connected(g: ContactGraph) -> None:
    h = g.to_networkx()
    assert h.number_of_nodes() == g.n_nodes
    assert nx.is_connected(h)


# -- small models -----------------------------------------------------------------------


def test_two_touching_boxes_meet_on_the_shared_face():
    # B's face x = 1 lies on A's face; the shared patch is centred at (1, 0.5, 0.5).
    g = graph_of(boxes([[0, 0, 0], [1, 0.2, 0.2]], [[1, 1, 1], [2, 0.8, 0.8]]))
    assert g.edges.tolist() == [[0, 1]]
    assert g.kind.tolist() == [CONTACT]
    assert g.pieces_before_repair == 1 and g.n_proximity == 0
    assert g.gap[0] < g.epsilon_abs
    assert abs(g.meet[0, 0] - 1.0) < g.epsilon_abs
    assert np.allclose(g.meet[0, 1:], 0.5, atol=0.02)
    assert g.n_contact_samples[0] > 20
    assert np.all(g.touch[0] > 10) and g.touch[0].sum() == g.n_contact_samples[0]
    assert g.warnings == ()


def test_two_boxes_with_a_gap_get_a_proximity_edge_with_that_gap():
    gap = 0.1  # 3 % of the diagonal, far above epsilon
    g = graph_of(boxes([[0, 0, 0], [1 + gap, 0, 0]], [[1, 1, 1], [2 + gap, 1, 1]]))
    assert g.edges.tolist() == [[0, 1]]
    assert g.kind.tolist() == [PROXIMITY]
    assert g.pieces_before_repair == 2
    assert gap <= g.gap[0] < gap * 1.02
    # The samples within gap + epsilon are the two facing faces: the meeting
    # point is midway between them.
    assert g.meet[0] == pytest.approx([1 + gap / 2, 0.5, 0.5], abs=0.02)
    face = g.n_samples / 12  # samples on one face of either box
    assert np.all(g.touch[0] > 0.9 * face) and np.all(g.touch[0] < 1.5 * face)
    assert len(g.warnings) == 1 and "2 pieces" in g.warnings[0]
    assert_connected(g)


def test_chain_of_boxes():
    n = 6
    lo = np.c_[np.arange(n), np.zeros(n), np.zeros(n)]
    g = graph_of(boxes(lo, lo + 1))
    assert g.edges.tolist() == [[i, i + 1] for i in range(n - 1)]
    assert np.all(g.kind == CONTACT)
    # Every meeting point lies on the face between the two boxes.
    assert np.allclose(g.meet[:, 0], np.arange(1, n), atol=g.epsilon_abs)


def test_tiny_part_touching_a_big_one_gets_samples_and_its_edge():
    m = boxes([[0, 0, 0], [10, 5, 5]], [[10, 10, 10], [10.02, 5.02, 5.02]])
    s = sample_components(m)
    assert s.counts[1] == tolerances.SAMPLE_MIN_PER_COMPONENT
    g = contact_graph(m, s)
    assert g.edges.tolist() == [[0, 1]] and g.kind.tolist() == [CONTACT]
    assert g.meet[0] == pytest.approx([10.0, 5.01, 5.01], abs=g.epsilon_abs)


def test_overlapping_boxes_are_in_contact():
    # Interpenetrating parts (a peg in a block) touch where their surfaces cross.
    g = graph_of(boxes([[0, 0, 0], [0.4, 0.4, 0.5]], [[1, 1, 1], [0.6, 0.6, 2]]))
    assert g.edges.tolist() == [[0, 1]] and g.kind.tolist() == [CONTACT]


def test_same_input_same_graph():
    m, _ = bench.comb_model(4, 3, 2, floating=2)
    a, b = graph_of(m), graph_of(m)
    for name in ("edges", "kind", "gap", "meet", "n_contact_samples", "piece_before_repair"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_scattered_boxes_are_joined_into_a_minimum_spanning_tree():
    # No two boxes touch: every box is a piece; the repair must add C - 1 edges
    # whose gaps sum to the minimum spanning tree of the sample distances.
    rng = np.random.default_rng(7)
    lo = rng.uniform(0, 20, (12, 3))
    m = boxes(lo, lo + rng.uniform(0.3, 1.0, (12, 3)))
    s = sample_components(m)
    g = contact_graph(m, s, epsilon=1e-4)
    c = m.n_components
    dist = np.zeros((c, c))
    for i in range(c):
        for j in range(i + 1, c):
            pi = s.points[s.start[i] : s.start[i + 1]]
            pj = s.points[s.start[j] : s.start[j + 1]]
            dist[i, j] = cdist(pi, pj).min()
    assert dist[np.triu_indices(c, 1)].min() > g.epsilon_abs  # really no contact
    assert g.pieces_before_repair == c
    assert g.n_contact == 0 and g.n_proximity == c - 1
    assert_connected(g)
    mst = minimum_spanning_tree(dist).toarray()
    assert g.gap.sum() == pytest.approx(mst.sum(), rel=1e-12)
    assert {tuple(e) for e in g.edges.tolist()} == {tuple(e) for e in np.argwhere(mst > 0)}


def test_pieces_before_repair_counts_touching_groups():
    # Three groups of touching boxes (2, 3 and 1 boxes), far apart.
    lo = np.array([[0, 0, 0], [1, 0, 0], [5, 0, 0], [6, 0, 0], [7, 0, 0], [0, 5, 0]], float)
    g = graph_of(boxes(lo, lo + 1))
    assert g.pieces_before_repair == 3
    assert g.n_contact == 3 and g.n_proximity == 2
    assert g.piece_before_repair.tolist() == [0, 0, 1, 1, 1, 2]
    assert_connected(g)


def test_two_thousand_part_grid_has_the_expected_edges():
    m, expected = bench.comb_model(10, 10, 20)
    g = graph_of(m)
    assert m.n_components == 2023
    assert g.n_contact == expected["contact_edges"]
    assert g.n_proximity == expected["proximity_edges"]
    assert g.pieces_before_repair == expected["pieces"]
    # Each floating box is joined to the last box of its row, a gap of 1 away.
    prox = g.edges[g.kind == PROXIMITY]
    assert np.allclose(g.gap[g.kind == PROXIMITY], 1.0, atol=0.02)
    assert np.all(prox[:, 1] >= 2020)
    assert_connected(g)


def test_both_narrow_phases_give_the_same_graph():
    m, _ = bench.comb_model(6, 5, 3, floating=2)
    s = sample_components(m)
    a = contact_graph(m, s, narrow_phase="cloud")
    b = contact_graph(m, s, narrow_phase="pairs")
    assert a.info["narrow_phase"] == "cloud" and b.info["narrow_phase"] == "pairs"
    assert np.array_equal(a.edges, b.edges) and np.array_equal(a.kind, b.kind)
    assert np.allclose(a.gap, b.gap)
    assert np.allclose(a.meet, b.meet)
    assert np.array_equal(a.n_contact_samples, b.n_contact_samples)


def test_touching_names_the_samples_touch_counts_alike_in_both_phases():
    """Each edge's touching rows are distinct samples of its own two nodes, as
    many as ``touch`` counts, the same in either narrow phase and on the
    proximity edges of the repair."""
    m, _ = bench.comb_model(6, 5, 3, floating=2)
    s = sample_components(m)
    graphs = [contact_graph(m, s, narrow_phase=p) for p in ("cloud", "pairs")]
    for g in graphs:
        assert g.n_proximity > 0
        rows = g.touching
        assert np.array_equal(rows, rows[np.lexsort(rows.T[::-1])])
        assert np.unique(rows, axis=0).shape == rows.shape
        count = np.zeros((g.n_edges, 2), np.int64)
        np.add.at(count, (rows[:, 0], rows[:, 1]), 1)
        assert np.array_equal(count, g.touch)
        node = g.edges[rows[:, 0], rows[:, 1]]
        assert np.array_equal(s.component[rows[:, 2]], node)
    assert np.array_equal(graphs[0].touching, graphs[1].touching)


def test_auto_takes_the_pairwise_phase_when_parts_are_small_next_to_epsilon():
    # 200 tiny boxes in a row: each is far smaller than 0.5 % of the row's length.
    lo = np.c_[np.arange(200) * 0.05, np.zeros(200), np.zeros(200)]
    m = boxes(lo, lo + [0.05, 0.01, 0.01])
    g = graph_of(m)
    assert g.info["narrow_phase"] == "pairs"
    assert g.pieces_before_repair == 1
    assert {(i, i + 1) for i in range(199)} <= {tuple(e) for e in g.edges.tolist()}


def test_edges_are_sorted_and_oriented():
    m, _ = bench.comb_model(5, 3, 3, floating=2)
    g = graph_of(m)
    assert np.all(g.edges[:, 0] < g.edges[:, 1])
    order = np.lexsort((g.edges[:, 1], g.edges[:, 0]))
    assert np.array_equal(order, np.arange(g.n_edges))
    assert g.edges.dtype == np.int64 and g.kind.dtype == np.int8


def test_to_networkx_and_report():
    g = graph_of(boxes([[0, 0, 0], [1, 0, 0], [3, 0, 0]], [[1, 1, 1], [2, 1, 1], [4, 1, 1]]))
    h = g.to_networkx()
    assert sorted(h.edges()) == [(0, 1), (1, 2)]
    assert h.edges[0, 1]["kind"] == "contact" and h.edges[1, 2]["kind"] == "proximity"
    assert h.edges[1, 2]["gap"] == pytest.approx(1.0, abs=0.02)
    assert h.nodes[2]["area"] == pytest.approx(6.0)
    assert sum(h.edges[0, 1]["touch"]) == h.edges[0, 1]["n_contact_samples"] > 0
    assert np.allclose(h.nodes[0]["centroid"], [0.5, 0.5, 0.5], atol=0.01)
    rep = graph_report(g)
    assert rep == {
        "nodes": 3,
        "contact_edges": 1,
        "proximity_edges": 1,
        "pieces_before_repair": 2,
        "epsilon": {"relative": tolerances.CONTACT_EPSILON, "absolute": g.epsilon_abs},
        "samples": g.n_samples,
    }
    assert g.epsilon_abs == pytest.approx(tolerances.CONTACT_EPSILON * np.sqrt(16 + 1 + 1))


def test_single_and_empty_models():
    g = graph_of(boxes([[0, 0, 0]], [[1, 1, 1]]))
    assert g.n_nodes == 1 and g.n_edges == 0 and g.pieces_before_repair == 1
    e = graph_of(boxes(np.zeros((0, 3)), np.zeros((0, 3))))
    assert e.n_nodes == 0 and e.n_edges == 0 and e.pieces_before_repair == 0


def test_bad_arguments_raise():
    m = boxes([[0, 0, 0], [1, 0, 0]], [[1, 1, 1], [2, 1, 1]])
    s = sample_components(m)
    with pytest.raises(ValueError):
        contact_graph(m, s, epsilon=0.0)
    with pytest.raises(ValueError):
        contact_graph(m, s, narrow_phase="fast")
    with pytest.raises(ValueError):
        contact_graph(boxes([[0, 0, 0]], [[1, 1, 1]]), s)


# -- broad phase ------------------------------------------------------------------------


def _halfspaces(centre, axes, half):
    a = np.concatenate([axes.T, -axes.T])
    b = np.concatenate([half + axes.T @ centre, half - axes.T @ centre])
    return a, b


def test_separating_axis_test_agrees_with_linear_programming():
    # Ground truth: two convex boxes overlap iff their 12 half-spaces have a common point.
    rng = np.random.default_rng(11)
    n = 300
    centre = rng.uniform(-1, 1, (2 * n, 3))
    axes = Rotation.random(2 * n, random_state=rng).as_matrix()
    half = rng.uniform(0.05, 0.8, (2 * n, 3))
    a, b = np.arange(n), np.arange(n, 2 * n)
    got = contact_broad._obb_overlap(centre, axes, half, a, b)
    truth = []
    for i, j in zip(a, b, strict=True):
        ai, bi = _halfspaces(centre[i], axes[i], half[i])
        aj, bj = _halfspaces(centre[j], axes[j], half[j])
        res = linprog(np.zeros(3), A_ub=np.r_[ai, aj], b_ub=np.r_[bi, bj], bounds=(None, None))
        truth.append(res.status == 0)
    truth = np.array(truth)
    assert 0.2 < truth.mean() < 0.8  # both outcomes are exercised
    assert np.array_equal(got, truth)


def test_candidate_pairs_find_every_pair_within_reach():
    # Boxes of very different sizes: the broad phase must miss no pair whose
    # samples come within the reach (checked by brute force).
    rng = np.random.default_rng(5)
    lo = rng.uniform(0, 10, (40, 3))
    size = np.where(rng.random((40, 1)) < 0.1, 6.0, 0.3) * rng.uniform(0.5, 1.5, (40, 3))
    m = boxes(lo, lo + size)
    s = sample_components(m, density=2000)
    boxes_, _ = contact_narrow._index(s)
    reach = 0.4
    got = {tuple(p) for p in contact_broad._candidate_pairs(boxes_, reach).tolist()}
    c = m.n_components
    for i in range(c):
        for j in range(i + 1, c):
            pi = s.points[s.start[i] : s.start[i + 1]]
            pj = s.points[s.start[j] : s.start[j + 1]]
            if cdist(pi, pj).min() <= reach:
                assert (i, j) in got


# -- shared data ------------------------------------------------------------------------


def test_brainstem_is_connected_after_repair(shared_data):
    model = split(load_scene(shared_data / "meshes" / "brainstem" / "BrainStem.glb"))
    s = sample_components(model)
    g = contact_graph(model, s)
    # Recorded in docs/contact.md: at 0.5 % BrainStem is one piece with 920 edges.
    assert g.n_nodes == 391
    assert g.pieces_before_repair == 1
    assert g.n_contact == 920 and g.n_proximity == 0
    assert_connected(g)
    low = contact_graph(model, s, epsilon=0.001)
    assert low.pieces_before_repair == 94
    assert low.n_proximity == 93
    assert_connected(low)


def test_kenney_floating_limbs_get_proximity_edges(shared_data):
    meshes = shared_data / "meshes"
    # kenney-platformer: antenna and ears float 0.57 % of the diagonal away.
    m = split(load_scene(meshes / "kenney-platformer" / "character.glb"))
    g = graph_of(m)
    assert g.pieces_before_repair == 4 and g.n_proximity == 3
    assert np.all(g.gap[g.kind == PROXIMITY] > g.epsilon_abs)
    assert len(g.warnings) == 1 and "proximity" in g.warnings[0]
    assert_connected(g)
    # kenney-mini: the limbs float at 0.1 %; at 0.5 % the samples find them touching.
    mini = split(load_scene(meshes / "kenney-mini" / "character-male-a.glb"))
    s = sample_components(mini)
    g1 = contact_graph(mini, s, epsilon=0.001)
    assert g1.pieces_before_repair == 4 and g1.n_proximity == 3
    assert_connected(g1)
    assert contact_graph(mini, s).pieces_before_repair == 1
