"""The one internal representation of every input model.

A reader (``usdrig.io.gltf``, ``usdrig.io.usd``) turns a file into a
:class:`Scene`: a world-space triangle soup with, per triangle, the *prim* it
came from (a glTF node/primitive pair, or a USD Mesh prim). ``usdrig.rig.components``
then labels triangles with component ids, giving a :class:`Model`.

Everything is structure of arrays; shapes are given in the comments.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from usdrig.io.look import Look, UsdLook


@dataclass(frozen=True)
class PrimInfo:
    """Per-prim facts a reader found, kept for ``inspect`` and for writing."""

    paths: tuple[str, ...]  # (M,) glTF "node[/primitive]" path or USD prim path
    materials: tuple[str, ...]  # (M,) material name, "" if none
    colors: np.ndarray  # (M, 4) float64 base colour RGBA in [0, 1]
    # (M,) int64 rigid group of each prim, -1 where unknown. Prims of one group
    # are moved by one transform in the file (a glTF mesh node or USD Mesh that
    # is not skinned), so they are rigid together; skinned prims are -1.
    groups: np.ndarray | None = None

    def __post_init__(self) -> None:
        m = len(self.paths)
        if len(self.materials) != m or self.colors.shape != (m, 4):
            raise ValueError("PrimInfo arrays disagree in length")
        if self.groups is None:
            object.__setattr__(self, "groups", -np.ones(m, np.int64))
        elif self.groups.shape != (m,):
            raise ValueError("PrimInfo.groups must have one entry per prim")


@dataclass(frozen=True)
class Scene:
    """A model as read from a file: world-space triangles and where they came from."""

    points: np.ndarray  # (P, 3) float64, world space, file units, file up axis
    triangles: np.ndarray  # (T, 3) int64 indices into points
    tri_prim: np.ndarray  # (T,) int64 index into prims
    prims: PrimInfo
    up_axis: str  # "Y" or "Z"
    meters_per_unit: float
    file: str
    format: str  # "gltf", "glb", "usd", "usda", "usdc", "usdz"
    warnings: tuple[str, ...] = ()
    # Free-form facts for ``usdrig inspect``: counts of meshes, skins,
    # animations and so on already in the file. Values must be JSON-able.
    info: dict = field(default_factory=dict)
    # Materials, textures, UV sets and vertex colours (glTF input), None where
    # the reader keeps none (``usdrig.io.look``).
    look: Look | None = None
    # A USD input's bound Material networks, per-triangle bindings and the
    # primvars they read (``usdrig.io.look.UsdLook``), None for other inputs.
    usd_look: UsdLook | None = None

    def __post_init__(self) -> None:
        p, t = self.points, self.triangles
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"points must be (P, 3), got {p.shape}")
        if t.ndim != 2 or t.shape[1] != 3:
            raise ValueError(f"triangles must be (T, 3), got {t.shape}")
        if self.tri_prim.shape != (t.shape[0],):
            raise ValueError("tri_prim must have one entry per triangle")
        if t.size and (t.min() < 0 or t.max() >= p.shape[0]):
            raise ValueError("triangle index out of range of points")
        if self.up_axis not in ("Y", "Z"):
            raise ValueError(f"up_axis must be 'Y' or 'Z', got {self.up_axis!r}")

    @property
    def bbox(self) -> tuple[np.ndarray, np.ndarray]:
        """(min, max), each (3,), of the points used by triangles."""
        if self.triangles.size == 0:
            z = np.zeros(3)
            return z, z.copy()
        used = self.points[np.unique(self.triangles)]
        return used.min(axis=0), used.max(axis=0)
