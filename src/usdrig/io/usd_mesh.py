"""One USD Mesh prim as world-space triangles, for :mod:`usdrig.io.usd`.

Reads points, face counts and indices at the default time, checks their
consistency and finiteness (one-line errors naming the prim), applies the
world transform (flipping triangles under a mirroring one) and fan-triangulates
polygons in one vectorised pass (:func:`triangulate`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Sdf, Usd, UsdGeom

from usdrig.errors import UsdInputError
from usdrig.io.usd_open import _DEFAULT

# Two placements of a skinned mesh (its transform, its UsdSkel bind pose) that
# differ by less than this, relative to the largest matrix entry, are the same
# placement written twice; float32 round-trips of authored matrices stay far
# below it.
_BIND_PLACEMENT_TOL = 1e-6


@dataclass
class _Part:
    points: np.ndarray  # (P, 3) float64 world
    triangles: np.ndarray  # (T, 3) int64 into points
    face: np.ndarray  # (T,) int64 the face each triangle came from
    corner: np.ndarray  # (T, 3) int64 the face-vertex (faceVarying element) of each corner
    n_faces: int  # faces of the prim (uniform primvars have one value each)
    n_face_vertices: int  # face vertices of the prim (faceVarying primvars have one value each)


class _Notes:
    """Per-prim findings that become one warning per kind, with a count and the first prim."""

    # kind -> (message with {n}, counts prims rather than faces)
    _TEXT = {
        "short_faces": ("dropped {n} faces with fewer than 3 vertices", False),
        "holes": ("left out {n} faces listed in holeIndices (USD does not draw them)", False),
        "bad_holes": ("ignored {n} holeIndices entries outside the range of faces", False),
        "sampled_geometry": (
            "read {n} Mesh prims at their earliest time sample: their points or topology "
            "have no default value",
            True,
        ),
        "sampled_xform": (
            "{n} prims have transforms only as time samples, which USD ignores at the "
            "default time; author default values",
            True,
        ),
        "bind_placement": (
            "placed {n} skinned Mesh prims in their UsdSkel bind pose (geomBindTransform x "
            "Skeleton transform), which differs from their own transform",
            True,
        ),
    }

    def __init__(self) -> None:
        self._found: dict[str, dict[str, int]] = {}  # kind -> {prim path: amount}
        # Prims whose xformOps were already checked for time samples: ancestors
        # are shared by many meshes.
        self.xform_checked: set[Sdf.Path] = set()

    def add(self, kind: str, path: str, amount: int = 1) -> None:
        per_prim = self._found.setdefault(kind, {})
        if self._TEXT[kind][1]:
            per_prim[path] = 1
        else:
            per_prim[path] = per_prim.get(path, 0) + amount

    def lines(self) -> list[str]:
        out = []
        for kind, per_prim in self._found.items():
            first = next(iter(per_prim))
            where = f"<{first}>" + (
                f" and {len(per_prim) - 1} more prims" if len(per_prim) > 1 else ""
            )
            out.append(f"{self._TEXT[kind][0].format(n=sum(per_prim.values()))} (in {where})")
        return out


def _value(attr: Usd.Attribute, notes: _Notes, path: str) -> object:
    """The attribute's default value, or its earliest time sample when it has only samples."""
    value = attr.Get(_DEFAULT)
    if value is None and attr.GetNumTimeSamples() > 0:
        notes.add("sampled_geometry", path)
        value = attr.Get(Usd.TimeCode.EarliestTime())
    return value


def _read_mesh(
    prim: Usd.Prim,
    file: str,
    xforms: UsdGeom.XformCache,
    bind: np.ndarray | None,
    notes: _Notes,
) -> _Part | None:
    """Read one Mesh prim into world-space points and triangles; None when it has no face."""
    path = str(prim.GetPath())
    where = f"<{path}>"
    mesh = UsdGeom.Mesh(prim)
    counts = _int_array(_value(mesh.GetFaceVertexCountsAttr(), notes, path))
    indices = _int_array(_value(mesh.GetFaceVertexIndicesAttr(), notes, path))
    raw_points = _value(mesh.GetPointsAttr(), notes, path)
    local = np.asarray(raw_points if raw_points is not None else [], dtype=np.float64)
    local = local.reshape(-1, 3)

    if counts.size and counts.min() < 0:
        raise UsdInputError(
            f"faceVertexCounts has a negative entry ({int(counts.min())})",
            file=file,
            where=where,
            hint="every face needs a vertex count of 0 or more",
        )
    total = int(counts.sum())
    if total != indices.size:
        raise UsdInputError(
            f"faceVertexCounts sum to {total} but faceVertexIndices has {indices.size} entries",
            file=file,
            where=where,
            hint="the counts must add up to the number of indices",
        )
    if indices.size and (indices.min() < 0 or indices.max() >= local.shape[0]):
        bad = int(indices.max()) if indices.max() >= local.shape[0] else int(indices.min())
        raise UsdInputError(
            f"faceVertexIndices reference point {bad} but the mesh has {local.shape[0]} points",
            file=file,
            where=where,
            hint="every index must be in 0..len(points)-1",
        )

    keep = counts >= 3
    n_short = int(np.count_nonzero(~keep))
    if n_short:
        notes.add("short_faces", path, n_short)
    holes = _int_array(mesh.GetHoleIndicesAttr().Get(_DEFAULT))
    if holes.size:
        valid = (holes >= 0) & (holes < counts.size)
        if not valid.all():
            notes.add("bad_holes", path, int(np.count_nonzero(~valid)))
        hole_faces = np.unique(holes[valid])
        n_holes = int(np.count_nonzero(keep[hole_faces]))
        if n_holes:
            notes.add("holes", path, n_holes)
        keep[hole_faces] = False
    if not keep.any():
        return None

    matrix = np.array(xforms.GetLocalToWorldTransform(prim), dtype=np.float64)
    _note_sampled_xforms(prim, notes)
    if bind is not None:
        scale = max(1.0, float(np.abs(matrix).max()))
        if not np.allclose(bind, matrix, rtol=0.0, atol=_BIND_PLACEMENT_TOL * scale):
            notes.add("bind_placement", path)
        matrix = bind
    # Gf matrices act on row vectors: p_world = p @ M[:3, :3] + M[3, :3].
    with np.errstate(all="ignore"):  # NaN and overflow are reported just below
        world = local @ matrix[:3, :3] + matrix[3, :3]
    finite = np.isfinite(world).all(axis=1)
    if not finite.all():
        first = int(np.flatnonzero(~finite)[0])
        raise UsdInputError(
            f"{int(np.count_nonzero(~finite))} of {finite.size} points are NaN or infinite "
            f"in world space (first: point {first})",
            file=file,
            where=where,
            hint="fix the points or the transforms above the prim",
        )

    left = mesh.GetOrientationAttr().Get(_DEFAULT) == UsdGeom.Tokens.leftHanded
    mirrored = bool(np.linalg.det(matrix[:3, :3]) < 0)
    corner, face = _fan(counts, keep=keep, flip=left != mirrored)
    return _Part(
        points=world,
        triangles=indices[corner],
        face=face,
        corner=corner,
        n_faces=counts.size,
        n_face_vertices=indices.size,
    )


def _note_sampled_xforms(prim: Usd.Prim, notes: _Notes) -> None:
    """Report the prim or an ancestor whose xformOps have time samples but no default value."""
    p = prim
    while p and not p.IsPseudoRoot() and p.GetPath() not in notes.xform_checked:
        notes.xform_checked.add(p.GetPath())
        xf = UsdGeom.Xformable(p)
        if xf:
            for op in xf.GetOrderedXformOps():
                attr = op.GetAttr()
                if attr.GetNumTimeSamples() > 0 and attr.Get(_DEFAULT) is None:
                    notes.add("sampled_xform", str(p.GetPath()))
                    return
        p = p.GetParent()


def _int_array(value: object) -> np.ndarray:
    if value is None:
        return np.zeros(0, dtype=np.int64)
    return np.asarray(value, dtype=np.int64).reshape(-1)


def triangulate(
    counts: np.ndarray,
    indices: np.ndarray,
    *,
    keep: np.ndarray | None = None,
    flip: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Fan-triangulate polygons given as USD face vertex counts and indices.

    Face ``f`` with vertices ``v0 .. v(n-1)`` becomes the ``n - 2`` triangles
    ``(v0, v(j+1), v(j+2))``, ``j = 0 .. n-3``: exact for convex faces and the
    same split USD's own renderers make.

    Parameters
    ----------
    counts : (F,) int
        Vertices per face, each >= 0; faces with fewer than 3 give no triangle.
    indices : (sum(counts),) int
        Point index of each face vertex, face after face.
    keep : (F,) bool, optional
        Faces to triangulate; the others (holes, say) are left out.
    flip : bool
        Reverse the winding (left-handed orientation or a mirroring transform).

    Returns
    -------
    triangles : (T, 3) int64
        Point indices, counter-clockwise unless ``flip`` reverses them.
    face : (T,) int64
        The face each triangle came from.
    """
    corner, face = _fan(counts, keep=keep, flip=flip)
    indices = np.asarray(indices, dtype=np.int64).reshape(-1)
    return indices[corner], face


def _fan(
    counts: np.ndarray, *, keep: np.ndarray | None = None, flip: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """(T, 3) face-vertex index of each fan triangle's corners and (T,) its face."""
    counts = np.asarray(counts, dtype=np.int64).reshape(-1)
    per_face = np.maximum(counts - 2, 0)
    if keep is not None:
        per_face = np.where(keep, per_face, 0)
    starts = np.cumsum(counts) - counts  # (F,) first index of each face
    face = np.repeat(np.arange(counts.size, dtype=np.int64), per_face)
    first_tri = np.cumsum(per_face) - per_face  # (F,) first triangle of each face
    j = np.arange(face.size, dtype=np.int64) - first_tri[face]
    s = starts[face]
    a, b, c = s, s + j + 1, s + j + 2
    if flip:
        b, c = c, b
    return np.stack([a, b, c], axis=1), face
