"""The same character in another file gives the same rig: moved, scaled, its nodes reordered.

A part is told by its triangle count and its centre (moved back into the
original's frame), so that two rigs can be compared whatever order their
components come in.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import wrapped_glb
from usdrig import api


def partition(res: api.Result, back: np.ndarray) -> list[tuple]:
    """The rig's grouping of parts into joints, each part keyed by (centre, triangles)."""
    model = res.rig.model
    scene = model.scene
    centres = scene.points[scene.triangles].mean(axis=1)
    n = model.n_components
    count = np.bincount(model.tri_component, minlength=n)
    mean = np.stack([np.bincount(model.tri_component, centres[:, k], n) for k in range(3)], 1)
    mean = mean / count[:, None]
    mean = mean @ back[:3, :3].T + back[:3, 3]
    keys = [(*np.round(c, 4).tolist(), int(k)) for c, k in zip(mean, count, strict=True)]
    groups: dict[int, list[tuple]] = {}
    for key, joint in zip(keys, res.rig.component_joint.tolist(), strict=True):
        groups.setdefault(joint, []).append(key)
    return sorted(tuple(sorted(g)) for g in groups.values())


def moved(scale: float, offset: tuple[float, float, float]) -> np.ndarray:
    m = np.diag([scale, scale, scale, 1.0])
    m[:3, 3] = offset
    return m


@pytest.mark.parametrize(
    ("model", "matrix"),
    [
        # Moved 1 cm, BrainStem had lost its mirror plane (the file's origin was
        # one of the plane's candidates; its raised arm moves the others): 75
        # joints instead of 72; moved 1.5 m, 53.
        ("brainstem/BrainStem.glb", moved(1.0, (0.01, 0.0, 0.0))),
        ("brainstem/BrainStem.glb", moved(1.0, (1.5, 0.0, -0.8))),
        ("quaternius-mech/George.glb", moved(100.0, (150.0, 0.0, -80.0))),
    ],
    ids=["brainstem-1cm", "brainstem-1.5m", "george-x100"],
)
def test_a_moved_or_scaled_character_has_the_same_rig(
    shared_data: Path, tmp_path: Path, model: str, matrix: np.ndarray
) -> None:
    src = shared_data / "meshes" / model
    base = api.rig(src)
    other = api.rig(wrapped_glb(src, matrix, tmp_path / "moved.glb"))
    assert other.rig.n_joints == base.rig.n_joints
    assert partition(other, np.linalg.inv(matrix)) == partition(base, np.eye(4))


@pytest.mark.parametrize(
    "model",
    ["quaternius-modular-women/Medieval.glb", "quaternius-cyberpunk/Enemy_Flying_Gun.glb"],
)
def test_a_character_with_its_nodes_reordered_has_the_same_rig(
    shared_data: Path, tmp_path: Path, model: str
) -> None:
    # With each part's sampling offset drawn in id order, the reversed files
    # had made Medieval 6 joints instead of 7 and the flying robot 27 instead
    # of 29 (usdrig.rig.sampling: the offset is now a hash of the part's counts).
    src = shared_data / "meshes" / model
    base = api.rig(src)
    other = api.rig(wrapped_glb(src, np.eye(4), tmp_path / "reordered.glb", reverse=True))
    assert other.rig.n_joints == base.rig.n_joints
    assert partition(other, np.eye(4)) == partition(base, np.eye(4))
