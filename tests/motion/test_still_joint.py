"""A joint that holds still under a moving root (usdrig.motion.animation.with_still_joint)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from usdrig.motion.animation import RigAnimation, with_still_joint


def _matrix(t: np.ndarray, q: np.ndarray, s: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(q).as_matrix() * s
    m[:3, 3] = t
    return m


def test_the_still_joint_stands_at_its_pivot_whatever_the_root_does() -> None:
    rng = np.random.default_rng(7)
    f, k = 9, 3
    q = Rotation.random(f * k, random_state=3).as_quat().reshape(f, k, 4)
    t = rng.normal(size=(f, k, 3))
    s = np.ones((f, k, 3))
    s[:, 0] = rng.uniform(0.5, 2.0, size=(f, 1))  # a uniform scale on the root too
    anim = RigAnimation(t, q, s, 24.0, source_joints=("Hips", "Spine", ""))
    pivot = np.array([0.3, -0.1, 2.0])
    out = with_still_joint(anim, 0, pivot)
    assert out.n_joints == k + 1 and out.source_joints[-1] == ""
    # the others are untouched
    assert np.array_equal(out.translations[:, :k], t)
    for i in range(f):
        root = _matrix(t[i, 0], q[i, 0], s[i, 0])
        local = _matrix(out.translations[i, k], out.rotations[i, k], out.scales[i, k])
        world = root @ local
        assert np.allclose(world, _matrix(pivot, np.array([0, 0, 0, 1.0]), np.ones(3)))
