"""A limb reaches away from the trunk (usdrig.motion.trees.subtree_reach)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from usdrig.api import rig
from usdrig.motion.trees import subtree_reach


def _box(lo, hi) -> np.ndarray:
    """The 8 corners of the box from *lo* to *hi*."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    pick = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    return np.where(pick == 0, lo, hi)


def test_a_plate_on_the_body_reaches_nowhere_an_arm_beside_it_does() -> None:
    body = _box([-1, 0, -1], [1, 2, 1])
    plate = _box([-0.5, 1.9, -0.5], [0.5, 2.0, 0.5])  # lies on its top, within its box
    arm = _box([1.0, 1.0, -0.2], [1.3, 1.9, 0.2])  # hangs beside it
    hand = _box([1.0, 0.6, -0.2], [1.3, 1.0, 0.2])
    parents = np.array([-1, 0, 0, 2])
    reach = subtree_reach(parents, (body, plate, arm, hand), 2.0)
    assert reach[0] == 0.0 and reach[1] == 0.0
    # the arm's subtree (with its hand) reaches 0.3 beyond the body's side
    assert abs(reach[2] - 0.15) < 1e-12
    # the hand is measured against the arm's own box: 0.4 below it
    assert abs(reach[3] - 0.2) < 1e-12


def test_the_toy_cars_roof_pieces_are_no_arms(shared_data: Path) -> None:
    """The ToyCar alone (its cloth is the floor, usdrig.rig.ground) is mirror-
    symmetric, so its two roof pieces are joints of their own, one on each side;
    they lie on the car's body and had taken the clip's arms, flapping on the
    roof as it walked."""
    an = rig(
        shared_data / "meshes" / "toy-car" / "ToyCar.gltf",
        shared_data / "motion" / "clips" / "cmu_12_01_walk.bvh",
        validate=False,
    ).animated
    names, src = an.rig.joint_names, an.mapping.source
    roof = [j for j, n in enumerate(names) if n.startswith("ToyCar")]
    assert len(roof) == 2 and all(src[j] < 0 for j in roof)
