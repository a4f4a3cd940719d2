"""Limbs leaving a trunk where its silhouette narrows (usdrig.rig.narrowing)."""

from __future__ import annotations

import numpy as np

from usdrig.rig.narrowing import lateral_limbs


def _box(lo, hi, n: int, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(lo, hi, size=(n, 3))


def _cluster(parts: list[np.ndarray]):
    samples = np.concatenate(parts)
    comp = np.concatenate([np.full(len(p), i) for i, p in enumerate(parts)])
    centroids = np.array([p.mean(axis=0) for p in parts])
    areas = np.array([float(len(p)) for p in parts])
    return samples, comp, centroids, areas


def test_an_arm_narrowing_out_of_half_a_chest_is_split_off() -> None:
    """Half a chest (x 0 to 0.15, 0.2 thick) and an arm beyond it (0.08 thick,
    0.3 long) in one cluster: the arm's parts go on the far side of a group."""
    rng = np.random.default_rng(0)
    chest = _box([0.0, 0.6, -0.1], [0.15, 0.8, 0.1], 400, rng)
    shoulder = _box([0.12, 0.66, -0.05], [0.2, 0.76, 0.05], 100, rng)
    arm = _box([0.22, 0.67, -0.04], [0.5, 0.75, 0.04], 200, rng)
    hand = _box([0.5, 0.68, -0.03], [0.56, 0.74, 0.03], 50, rng)
    samples, comp, centroids, areas = _cluster([chest, shoulder, arm, hand])
    labels = np.zeros(4, np.int64)
    apart = lateral_limbs(labels, samples, comp, centroids, areas, 0, 0.0, 1.0)
    assert apart is not None
    assert apart[0] == 0 and apart[2] == apart[3] == 1
    assert apart[1] in (0, 1)


def test_no_split_without_a_narrowing_or_away_from_the_plane() -> None:
    rng = np.random.default_rng(1)
    # a leg beside the plane: as thick all the way out (its profile along x)
    leg = [_box([0.02, 0.0, -0.05], [0.12, 0.45, 0.05], 300, rng) for _ in range(2)]
    samples, comp, centroids, areas = _cluster(leg)
    assert (
        lateral_limbs(np.zeros(2, np.int64), samples, comp, centroids, areas, 0, 0.0, 1.0) is None
    )
    # a sword in a hand, far from the plane: thick hilt, thin blade, not the trunk
    hilt = _box([0.4, 0.5, -0.1], [0.5, 0.7, 0.1], 200, rng)
    blade = _box([0.5, 0.58, -0.01], [0.9, 0.62, 0.01], 200, rng)
    samples, comp, centroids, areas = _cluster([hilt, blade])
    assert (
        lateral_limbs(np.zeros(2, np.int64), samples, comp, centroids, areas, 0, 0.0, 1.0) is None
    )
    # without a mirror plane nothing is read
    assert (
        lateral_limbs(np.zeros(2, np.int64), samples, comp, centroids, areas, -1, 0.0, 1.0) is None
    )


def test_a_rigid_group_of_the_file_stays_on_one_side() -> None:
    """Two parts the file moves as one (preset group) straddling the narrowing go
    to the side of their common centre."""
    rng = np.random.default_rng(2)
    chest = _box([0.0, 0.6, -0.1], [0.15, 0.8, 0.1], 400, rng)
    arm_in = _box([0.2, 0.67, -0.04], [0.3, 0.75, 0.04], 60, rng)
    arm_out = _box([0.3, 0.67, -0.04], [0.5, 0.75, 0.04], 120, rng)
    samples, comp, centroids, areas = _cluster([chest, arm_in, arm_out])
    preset = np.array([-1, 7, 7])
    apart = lateral_limbs(
        np.zeros(3, np.int64), samples, comp, centroids, areas, 0, 0.0, 1.0, preset
    )
    assert apart is not None and apart[1] == apart[2] != apart[0]


def test_mirrored_groups_put_twins_in_the_mirrored_group() -> None:
    """Two apart groups, a left and a right chest-and-arm half, read on their
    own: the left one holds a part (4) whose twin (9) the right one left out.
    The twin joins the right group on the same side of the cut (beyond), and
    a group whose twins are in no group gets a mirrored group of its own."""
    from usdrig.rig.narrowing import mirrored_groups

    # left: 0, 1 nearer the plane, 2, 3, 4 beyond (group 0); right: 5, 6
    # nearer, 7, 8 beyond (group 1), 9 in none; 10 (group 2, beyond) and its
    # twin 11 in none; 12 without a twin
    apart = np.array([0, 0, 1, 1, 1, 2, 2, 3, 3, -1, 5, -1, -1])
    twins = np.array([5, 6, 7, 8, 9, 0, 1, 2, 3, 4, 11, 10, -1])
    out = mirrored_groups(apart, twins)
    assert out[:9].tolist() == apart[:9].tolist()
    assert out[9] == 3  # group 1, beyond
    assert out[11] == 2 * 3 + 1  # a new group 3, beyond, as its twin
    assert out[12] == -1
