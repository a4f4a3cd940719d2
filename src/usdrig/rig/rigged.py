"""The rig of a multi-component model: a joint tree and a rigid binding of components.

This is what the rigging stages produce (contact graph -> clusters -> tree ->
skin) and what :mod:`usdrig.usd.rig_stage` writes as UsdSkel.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from usdrig.rig.components import Model


@dataclass(frozen=True)
class Rig:
    """A skeleton over a model's components, every component bound to one joint."""

    model: Model
    joint_names: tuple[str, ...]  # (K,) unique, valid USD identifiers
    joint_parents: np.ndarray  # (K,) int64, -1 for the root; parents before children
    joint_positions: np.ndarray  # (K, 3) float64 pivot of each joint, model space (bind pose)
    component_joint: np.ndarray  # (C,) int64 the joint that moves each component
    warnings: tuple[str, ...] = ()
    # Facts for reports (counts, parameters, timings); JSON-able values.
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        k = len(self.joint_names)
        if self.joint_parents.shape != (k,) or self.joint_positions.shape != (k, 3):
            raise ValueError("Rig joint arrays disagree in length")
        if k and np.any(self.joint_parents >= np.arange(k)):
            raise ValueError("Rig joints must be ordered parents first")
        if k and int((self.joint_parents < 0).sum()) != 1:
            raise ValueError("a Rig has exactly one root joint")
        if self.component_joint.shape != (self.model.n_components,):
            raise ValueError("component_joint must have one entry per component")
        if self.component_joint.size and (
            self.component_joint.min() < 0 or self.component_joint.max() >= k
        ):
            raise ValueError("component_joint out of range of the joints")
        if len(set(self.joint_names)) != k:
            raise ValueError("Rig joint names must be unique")

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def vertex_joint(self) -> np.ndarray:
        """(P,) int64 joint of every point used by a triangle (-1 for unused points)."""
        scene = self.model.scene
        out = np.full(scene.points.shape[0], -1, np.int64)
        tri_joint = self.component_joint[self.model.tri_component]
        out[scene.triangles] = tri_joint[:, None]
        return out


def joint_depths(parents: np.ndarray) -> np.ndarray:
    """(K,) number of ancestors of each joint of a parents-first joint tree."""
    depth = np.zeros(parents.shape[0], np.int64)
    for j, p in enumerate(parents.tolist()):
        if p >= 0:
            depth[j] = depth[p] + 1
    return depth


def subtree_mask(parents: np.ndarray, j: int) -> np.ndarray:
    """(K,) bool: the joints of *j*'s subtree (*j* included) of a parents-first tree."""
    inside = np.zeros(parents.shape[0], bool)
    inside[j] = True
    for k in range(j + 1, parents.shape[0]):
        inside[k] = parents[k] >= 0 and inside[parents[k]]
    return inside


def rest_translations(rig: Rig) -> np.ndarray:
    """(K, 3) float64 rest translation of every joint relative to its parent's pivot.

    Roots are relative to the Skeleton (model space), so theirs is their position.
    """
    pos = rig.joint_positions
    parents = rig.joint_parents
    out = pos.copy()
    has_parent = parents >= 0
    out[has_parent] -= pos[parents[has_parent]]
    return out


def hips_pivot(rig: Rig) -> np.ndarray | None:
    """(3,) where the root's legs meet it, or None when it stands on fewer than two.

    A root joint has no parent to meet, so its pivot is a choice. A model
    standing on its root's children (a character's legs, a table's legs, a
    vehicle's wheels) carries its body where they meet it: an artist's root,
    hips or pelvis joint sits there (between the hip joints), and a walk turns
    the body about it. The legs are the root's child subtrees whose geometry
    comes within ``MAPPING_GROUND_REACH`` of the height of the model's lowest
    point; the pivot is the mean of their pivots (where each meets the root).
    """
    low, reach = _lowest(rig)
    if low.size == 0:
        return None
    own = low.copy()
    k = rig.n_joints
    for j in range(k - 1, 0, -1):  # children after parents: fold subtrees upwards
        p = int(rig.joint_parents[j])
        low[p] = min(low[p], low[j])
    legs = [j for j in range(1, k) if rig.joint_parents[j] == 0 and low[j] <= reach]
    if len(legs) < 2 or own[0] <= reach:
        return None  # fewer than two legs, or the root stands on its own geometry
    return rig.joint_positions[legs].mean(axis=0)


def grounded_joints(rig: Rig) -> np.ndarray:
    """(K,) bool: the joints whose own parts reach the model's lowest point.

    Within ``MAPPING_GROUND_REACH`` of the model's height, in the rest pose
    (feet, wheels, a base).
    """
    low, reach = _lowest(rig)
    if low.size == 0:
        return np.zeros(rig.n_joints, bool)
    return low <= reach


def ground_reach(heights: np.ndarray) -> float:
    """The height up to which a point counts as on the ground: within
    ``MAPPING_GROUND_REACH`` of the model's height above its lowest point."""
    from usdrig import tolerances

    ground = float(heights.min())
    return ground + tolerances.MAPPING_GROUND_REACH * (float(heights.max()) - ground)


def _lowest(rig: Rig) -> tuple[np.ndarray, float]:
    """(K,) each joint's lowest point along the up axis, and the height that counts
    as the ground (empty when no point is used)."""

    scene = rig.model.scene
    up = 2 if scene.up_axis == "Z" else 1
    vj = rig.vertex_joint
    used = vj >= 0
    if not used.any():
        return np.zeros(0), 0.0
    y = scene.points[:, up]
    low = np.full(rig.n_joints, np.inf)
    np.minimum.at(low, vj[used], y[used])
    return low, ground_reach(y[used])
