"""Mirror symmetry of components."""

from __future__ import annotations

import numpy as np
import pytest
from test_clustering import make_input

from usdrig.rig.clustering import Criteria, collapse
from usdrig.rig.symmetry import (
    CENTRE,
    SIDE_A,
    SIDE_B,
    mirror_twins,
    sides,
    sides_and_plane,
    voted_planes,
)


def biped_centres() -> tuple[np.ndarray, np.ndarray]:
    # torso, head on the plane; two legs and two arms mirrored across x = 0.
    c = np.array(
        [[0, 1.0, 0], [0, 1.6, 0], [-0.2, 0.5, 0], [0.2, 0.5, 0], [-0.5, 1.2, 0], [0.5, 1.2, 0]]
    )
    a = np.array([4.0, 1.0, 1.0, 1.0, 0.5, 0.5])
    return c, a


def test_sides_of_a_biped() -> None:
    c, a = biped_centres()
    masks, axis = sides(c, a, diagonal=2.0)
    assert axis == 0
    assert masks.tolist() == [CENTRE, CENTRE, SIDE_A, SIDE_B, SIDE_A, SIDE_B]


def test_mirror_twins_of_a_biped() -> None:
    c, a = biped_centres()
    assert mirror_twins(c, a, diagonal=2.0).tolist() == [0, 1, 3, 2, 5, 4]
    c = np.vstack([c, [[2.5, 1.2, 0.3]]])  # a part without a twin
    a = np.append(a, 0.2)
    assert mirror_twins(c, a, diagonal=3.0).tolist() == [0, 1, 3, 2, 5, 4, -1]
    rng = np.random.default_rng(1)
    assert (mirror_twins(rng.random((20, 3)), rng.random(20) + 0.1, diagonal=1.7) == -1).all()


def test_posed_limb_does_not_move_the_plane_off_the_origin() -> None:
    c, a = biped_centres()
    c = np.vstack([c, [[2.5, 1.2, 0.3]]])  # one extra asymmetric part far to one side
    a = np.append(a, 0.2)
    masks, axis = sides(c, a, diagonal=3.0)
    assert axis == 0
    assert masks[-1] == 0  # no twin: unconstrained
    assert masks[2] == SIDE_A and masks[3] == SIDE_B


def test_the_plane_moves_with_the_model() -> None:
    # A posed biped standing off the origin: the plane is where its twins
    # mirror, not at its bounding box's or area's centre (both moved by the
    # raised arm and the extra part), wherever it stands.
    c, a = biped_centres()
    c[:, 2] = [0.0, 0.1, 0.2, 0.2, -0.15, -0.15]  # depth: no plane across z
    c = np.vstack([c, [[2.5, 1.2, 0.3]], [[0.9, 1.6, -0.15]]])
    a = np.append(a, [0.2, 0.5])
    c[5], c[7] = c[7].copy(), c[5].copy()  # the right arm raised; a like part where it was
    base = sides(c, a, diagonal=3.0)[0]
    rng = np.random.default_rng(7)
    for shift in [np.zeros(3), [0.013, 0.0, 0.0], *rng.normal(0.0, 5.0, (5, 3))]:
        masks, axis, mid = sides_and_plane(c + shift, a, diagonal=3.0)
        assert axis == 0 and abs(mid - float(np.asarray(shift)[0])) < 1e-9
        assert masks.tolist() == base.tolist()
    assert voted_planes(c, a, 0, 0.03)[0] == 0.0


def test_a_model_mostly_on_its_plane_finds_it_off_the_origin() -> None:
    # An engine's crank, pistons and block lie on its plane (each its own
    # twin); one small pair of bolts mirrors across it. The plane is where the
    # parts' own centres vote for it, 3.2 off the origin.
    c = np.array([[3.2, 0, 0], [3.2, 1, 0], [3.2, 2, 0.5], [3.2, 3, 0], [2.7, 1, 1], [3.7, 1, 1]])
    a = np.array([5.0, 4.0, 3.0, 2.0, 0.1, 0.1])
    masks, axis, mid = sides_and_plane(c, a, diagonal=5.0)
    assert axis == 0 and mid == pytest.approx(3.2)
    assert masks.tolist() == [CENTRE] * 4 + [SIDE_A, SIDE_B]


def test_asymmetric_model_has_no_plane() -> None:
    rng = np.random.default_rng(1)
    masks, axis = sides(rng.random((20, 3)), rng.random(20) + 0.1, diagonal=1.7)
    assert axis == -1 and not masks.any()


def test_collapse_keeps_limbs_off_the_centre() -> None:
    c, a = biped_centres()
    edges = [[0, 1], [0, 2], [0, 3], [0, 4], [0, 5]]
    touch = [[5, 5], [5, 20], [5, 20], [5, 20], [5, 20]]  # limbs touch the torso at their root
    inp = make_input(c, edges, touch)
    from dataclasses import replace

    inp = replace(inp, areas=a)
    small = Criteria(branch="", cycle=False, min_area=0.5, attach=0.4)  # every small part merges
    free = collapse(inp, small)
    masks, _ = sides(c, a, diagonal=2.0)
    kept = collapse(inp, small, sides=masks)
    assert free.n_clusters == 1
    assert kept.n_clusters == 5  # the head joins the torso; the limbs stay off the centre


def test_mirrored_parts_lying_on_the_torso_join_it_and_limbs_do_not() -> None:
    """Four limbs at their root (a fifth of their samples on the torso) and a
    mirrored pair of pads lying on it (nine tenths): with the symmetry rule the
    pads join the torso, which stays on the plane, and the limbs stay apart.
    A pad larger than the torso does not join it (what sits on a part is
    smaller than it)."""
    from dataclasses import replace

    c, a = biped_centres()
    c = np.vstack([c, [[-0.3, 1.1, 0.1], [0.3, 1.1, 0.1]]])
    a = np.append(a, [0.3, 0.3])
    edges = [[0, 1], [0, 2], [0, 3], [0, 4], [0, 5], [0, 6], [0, 7]]
    touch = [[5, 5], [5, 20], [5, 20], [5, 20], [5, 20], [20, 90], [20, 90]]
    inp = replace(make_input(c, edges, touch), areas=a)
    masks, _ = sides(c, a, diagonal=2.0)
    assert masks[6] == SIDE_A and masks[7] == SIDE_B
    labels = collapse(inp, Criteria(branch="", cycle=False, attach=0.5), sides=masks).labels
    assert labels[6] == labels[7] == labels[0]
    assert len(set(labels[[0, 1, 2, 3, 4, 5]].tolist())) == 6
    big = replace(inp, areas=np.append(a[:6], [5.0, 5.0]))
    labels = collapse(big, Criteria(branch="", cycle=False, attach=0.5), sides=masks).labels
    assert len(set(labels.tolist())) == 8


def test_spine_junctions_on_the_plane_stay_apart() -> None:
    # chest (0) and hips (1) on the plane, each a junction with two mirrored limbs.
    c = np.array(
        [[0, 1.5, 0], [0, 1.0, 0], [-0.5, 1.5, 0], [0.5, 1.5, 0], [-0.2, 0.4, 0], [0.2, 0.4, 0]]
    )
    a = np.array([2.0, 2.0, 0.5, 0.5, 0.6, 0.6])
    edges = [[0, 1], [0, 2], [0, 3], [1, 4], [1, 5]]
    inp = make_input(c, edges)
    masks, _ = sides(c, a, diagonal=2.0)
    merged = collapse(inp, Criteria(branch="both", cycle=False), sides=masks)
    kept = collapse(inp, Criteria(branch="both", branch_on_plane=False, cycle=False), sides=masks)
    assert merged.labels[0] == merged.labels[1]
    assert kept.labels[0] != kept.labels[1]
    assert kept.n_clusters == 6


def test_nested_shells_on_the_plane_merge_but_stacked_segments_do_not() -> None:
    # Two head shells (0, 1) nested at one centre, a neck below (2) on the
    # plane; each is a junction because mirrored ears (3, 4) and arms (5, 6) touch them.
    c = np.array(
        [
            [0, 2.0, 0],
            [0, 2.02, 0],
            [0, 1.2, 0],
            [-0.6, 2.0, 0],
            [0.6, 2.0, 0],
            [-0.8, 1.2, 0],
            [0.8, 1.2, 0],
        ]
    )
    a = np.array([3.0, 3.2, 3.0, 0.4, 0.4, 0.5, 0.5])
    edges = [[0, 1], [0, 2], [1, 2], [0, 3], [1, 4], [2, 5], [2, 6], [0, 4], [1, 3]]
    inp = make_input(c, edges)
    inp = type(inp)(**{**inp.__dict__, "areas": a})
    masks, _ = sides(c, a, diagonal=3.0)
    crit = Criteria(branch="both", branch_on_plane=False, nested=0.25, cycle=False)
    res = collapse(inp, crit, sides=masks)
    assert res.labels[0] == res.labels[1]  # the shells merged
    assert res.labels[0] != res.labels[2]  # the neck did not


def test_a_small_mirrored_leaf_joins_the_part_of_the_plane_it_sits_on() -> None:
    # A head (0) on the plane with two small mirrored ears (1, 2), each touching only the head.
    c = np.array([[0, 2.0, 0], [-0.5, 2.2, 0], [0.5, 2.2, 0]])
    a = np.array([10.0, 0.2, 0.2])
    inp = make_input(c, [[0, 1], [0, 2]])
    inp = type(inp)(**{**inp.__dict__, "areas": a})
    masks, _ = sides(c, a, diagonal=2.0)
    apart = collapse(inp, Criteria(branch="", cycle=False), sides=masks)
    joined = collapse(inp, Criteria(branch="", cycle=False, leaf_ratio=0.05), sides=masks)
    assert apart.n_clusters == 3
    assert joined.n_clusters == 1


def test_a_twin_is_the_part_of_like_area_among_parts_sharing_a_centre() -> None:
    """A ring inside a ball on each side, both at one centre (the nested parts
    of a joint): the nearest reflected centre may be either, so the twin is
    the one of like area (the ring's twin had been the other side's ball and
    the ring had had no twin at all)."""
    # 0 body (centre); 1 left ball, 2 left ring; 3 right ball, 4 right ring;
    # the right ring sits a hair nearer the reflected left ball than the right ball
    c = np.array([[0, 0, 0], [-1, 0, 0], [-1, 0, 0], [1.001, 0, 0], [0.9995, 0, 0]], float)
    a = np.array([10.0, 1.0, 0.6, 1.0, 0.6])
    assert mirror_twins(c, a, diagonal=3.0).tolist() == [0, 3, 4, 1, 2]
    masks, _axis = sides(c, a, diagonal=3.0)
    assert masks.tolist() == [CENTRE, SIDE_A, SIDE_A, SIDE_B, SIDE_B]


def test_twin_asymmetry_counts_pairs_whose_joints_do_not_mirror() -> None:
    from usdrig.rig.symmetry import twin_asymmetry

    # 0 centre; 1, 2 left; 3, 4 their twins on the right; 5 without a twin
    twins = np.array([0, 3, 4, 1, 2, -1])
    assert twin_asymmetry(np.array([0, 1, 1, 2, 2, 1]), twins) == (2, 0)
    # the right side splits what the left keeps together: both pairs differ
    assert twin_asymmetry(np.array([0, 1, 1, 2, 3, 1]), twins) == (2, 2)


def test_a_plane_that_pairs_no_parts_loses_to_one_that_does() -> None:
    # A toy of boxes all centred front to back (z = 0) lies whole on its
    # front-back plane; across x its arms and legs pair, but a weapon in its
    # right hand has no twin. The front-back plane maps more area (every part
    # onto itself) and had won, making every part a part of the plane.
    c, a = biped_centres()
    c = np.vstack([c, [[-0.5, 1.5, 0.0]]])  # the weapon, beside the right hand
    a = np.append(a, 0.4)
    masks, axis = sides(c, a, diagonal=2.0)
    assert axis == 0
    assert masks.tolist()[:6] == [CENTRE, CENTRE, SIDE_A, SIDE_B, SIDE_A, SIDE_B]
    assert masks[6] == 0
