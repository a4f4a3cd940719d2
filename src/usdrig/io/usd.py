"""Read a USD stage into a :class:`usdrig.scene.Scene`.

The reader works on the *composed* stage: references, payloads (all loaded)
and variants as authored. It keeps every Mesh prim a renderer would draw at
the default time code and turns it into one world-space triangle soup.

Rules, in the order :func:`read_usd` applies them:

1. **Open.** ``.usd``, ``.usda``, ``.usdc`` and ``.usdz`` files are opened
   with every payload loaded; an already open ``Usd.Stage`` is read as it is
   (payloads it has not loaded are reported, not loaded, because loading would
   change the caller's stage). A file USD cannot open is a
   :class:`~usdrig.errors.UsdInputError` with USD's first diagnostic on one
   line. Composition errors (a missing referenced layer, say) do not stop USD;
   they become warnings.
2. **Select.** Mesh prims are found with ``Usd.TraverseInstanceProxies()``, so
   prims under instances count once per instance, named by their instance-proxy
   path. A Mesh is skipped when its computed visibility is ``invisible`` or its
   computed purpose is ``guide`` or ``proxy`` (``default`` and ``render`` are
   what a final render shows); skipped prims are counted in
   ``Scene.info["skipped_mesh_prims"]``. Other gprims (Cube, Sphere, ...) and
   PointInstancers are not read; they are reported as a warning.
3. **Place.** Points are taken at the default time code and moved to world
   space with ``UsdGeom.XformCache(Usd.TimeCode.Default())``. A skinned Mesh
   (under a SkelRoot, bound to a Skeleton, with joint influences) is placed in
   its UsdSkel bind pose instead: ``points * geomBindTransform * Skeleton
   local-to-world``, which is what UsdSkel skinning yields when the joints are
   at their bind transforms. The authored points are used, never a skinned
   result. A Mesh whose points or topology exist only as time samples is read
   at its earliest sample, with a warning; transforms authored only as time
   samples are reported (USD ignores them at the default time).
4. **Triangulate.** ``faceVertexCounts`` / ``faceVertexIndices`` are fanned
   into triangles, vectorised. Faces with fewer than 3 vertices are dropped
   with a warning. Faces listed in ``holeIndices`` are left out (USD does not
   draw them), with a warning giving their number. ``orientation =
   "leftHanded"`` and a world transform with negative determinant each flip the
   winding, so every triangle of the Scene is counter-clockwise seen from
   outside in a right-handed frame.
5. **Describe.** Each prim gets its bound material (``full`` purpose, falling
   back to ``allPurpose``, as UsdShade resolves it). A Mesh without its own
   binding whose ``materialBind`` GeomSubsets carry bindings gets the material
   of the subset with the most faces. Its colour is the bound
   UsdPreviewSurface's ``diffuseColor`` / ``opacity`` when they are constants
   (what a renderer shows), else the first value of ``primvars:displayColor`` /
   ``displayOpacity`` (inherited primvars included), else opaque white, the
   same neutral default the glTF reader has.

Units and axes are not changed: points are in the stage's own units with its
own up axis (``Scene.meters_per_unit``, ``Scene.up_axis``). When
``metersPerUnit`` or ``upAxis`` is not authored, USD's fallbacks (0.01, "Y")
are used and a warning says so. Layers used by the stage that author other
units or up axis are reported, because USD does not rescale references.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from pxr import Sdf, Tf, Usd, UsdGeom, UsdShade, UsdSkel

from usdrig.errors import UsdInputError
from usdrig.scene import PrimInfo, Scene

USD_EXTENSIONS = (".usd", ".usda", ".usdc", ".usdz")

_DEFAULT = Usd.TimeCode.Default()
_PREDICATE = Usd.TraverseInstanceProxies()
_WHITE = (1.0, 1.0, 1.0)

# Two placements of a skinned mesh (its transform, its UsdSkel bind pose) that
# differ by less than this, relative to the largest matrix entry, are the same
# placement written twice; float32 round-trips of authored matrices stay far
# below it.
_BIND_PLACEMENT_TOL = 1e-6


def read_usd(source: str | os.PathLike[str] | Usd.Stage) -> Scene:
    """Read a USD file or an open stage into a world-space triangle soup.

    Parameters
    ----------
    source : str, path-like or Usd.Stage
        A ``.usd``, ``.usda``, ``.usdc`` or ``.usdz`` file, or an already open
        stage (read as it is; its root layer's identifier becomes
        ``Scene.file``).

    Returns
    -------
    Scene
        ``points`` (P, 3) float64 world space, stage units and up axis;
        ``triangles`` (T, 3) int64; ``tri_prim`` (T,) int64 index into
        ``prims``, one prim per visible Mesh prim in traversal order.
        ``info`` holds ``mesh_prims``, ``skeletons``, ``skel_animations``,
        ``skel_roots``, ``joints`` (most joints of any Skeleton),
        ``default_prim``, ``time_codes`` ([start, end] or None),
        ``variant_sets`` ({prim path: {set: selection}}, authored selections
        only), ``materials`` (Material prims), ``meters_per_unit_authored``,
        ``up_axis_authored`` and ``skipped_mesh_prims`` ({reason: count}).

    Raises
    ------
    UsdInputError
        The file is missing or not USD, USD cannot open it, the stage has no
        visible Mesh prim, or a Mesh has inconsistent topology or non-finite
        points. The message is one line naming the file and the prim.
    """
    warnings: list[str] = []
    diagnostics: list[str] = []
    with _trapped_diagnostics(diagnostics):
        stage, file, fmt = _open(source, warnings)
        scene = _read_stage(stage, file, fmt, warnings)
    # USD's own diagnostics are known only once the trap closes.
    extra = tuple(d for d in diagnostics if d not in scene.warnings)
    return replace(scene, warnings=scene.warnings + extra) if extra else scene


# --------------------------------------------------------------------------
# 1. Open


def _open(source: str | os.PathLike[str] | Usd.Stage, warnings: list[str]) -> tuple:
    if isinstance(source, Usd.Stage):
        layer = source.GetRootLayer()
        loadable = {str(p) for p in source.FindLoadable()}
        loaded = {str(p) for p in source.GetLoadSet()}
        unloaded = sorted(loadable - loaded)
        if unloaded:
            warnings.append(
                f"{len(unloaded)} payloads of the given stage are not loaded and were not read "
                f"(first: <{unloaded[0]}>); load them (stage.Load()) or pass the file path"
            )
        return source, layer.identifier, _format_of(layer)

    path = Path(os.fspath(source))
    if not path.exists():
        raise UsdInputError("file not found", file=path, hint="check the path")
    if path.is_dir():
        raise UsdInputError("is a folder, not a USD file", file=path, hint="give a file path")
    if path.suffix.lower() not in USD_EXTENSIONS:
        raise UsdInputError(
            f"not a USD file extension {path.suffix or '(none)'!r}",
            file=path,
            hint=f"give a {', '.join(USD_EXTENSIONS)} file",
        )
    try:
        stage = Usd.Stage.Open(str(path), Usd.Stage.LoadAll)
    except Exception as exc:  # pxr raises Tf.ErrorException; nothing from it may escape raw
        where, what = _summarise_tf_error(exc)
        raise UsdInputError(
            f"USD cannot open it: {what}",
            file=path,
            where=where,
            hint="fix the file; usdcat or usdview show USD's full diagnostics",
        ) from None
    if stage is None:
        raise UsdInputError("USD cannot open it", file=path, hint="check it is a USD file")
    return stage, str(path), path.suffix.lower()[1:]


def _format_of(layer: Sdf.Layer) -> str:
    ext = Path(layer.realPath).suffix.lower() if layer.realPath else ""
    if ext in USD_EXTENSIONS:
        return ext[1:]
    # Anonymous (in-memory) layers have no path; their file format says what they are.
    return layer.GetFileFormat().primaryFileExtension


_PXR_NAMESPACE = re.compile(r"pxrInternal_v\w*?__pxrReserved__::")
_POINTER = re.compile(r"\s*<0x[0-9a-fA-F]+>")
_INSTANTIATING = re.compile(r"\s*\(instantiating stage on stage @[^@]*@\s*\)")
_TF_ERROR = re.compile(
    r"Error in '[^']*' at line \d+ in file [^:]* : '(.*?)'\s*(?=Error in '|\Z)", re.S
)
_FILE_LINE = re.compile(r"^(?P<path>.*?):(?P<line>\d+):(?P<col>\d+):\s*")


def _clean(text: str) -> str:
    """One line, without pxr's versioned namespace or memory addresses (not deterministic)."""
    text = _PXR_NAMESPACE.sub("", text)
    text = _POINTER.sub("", text)
    text = _INSTANTIATING.sub("", text)
    return " ".join(text.split())


def _summarise_tf_error(exc: Exception) -> tuple[str | None, str]:
    """(where, what) from a Tf.ErrorException: its first, most specific, message."""
    raw = str(exc)
    messages = [m.strip() for m in _TF_ERROR.findall(raw) if m.strip()]
    first = messages[0] if messages else (raw.strip() or type(exc).__name__)
    where = None
    m = _FILE_LINE.match(first)
    if m:
        where = f"line {m['line']}"
        first = first[m.end() :]
    return where, _clean(first)


@contextmanager
def _trapped_diagnostics(out: list[str]) -> Iterator[None]:
    """Collect into ``out`` the warnings and errors USD would print on stderr."""
    trap_type = getattr(Tf, "DiagnosticTrap", None)
    if trap_type is None:  # older usd-core: USD prints them itself
        yield
        return
    with trap_type() as trap:
        try:
            yield
        finally:
            for diag in [*trap.GetErrors(), *trap.GetWarnings()]:
                # UsdStage::_ReportErrors repeats the composition errors, which
                # _composition_warnings reports from the stage itself.
                if diag.sourceFunction.endswith("_ReportErrors"):
                    continue
                text = f"USD: {_clean(diag.commentary)}"
                if text not in out:
                    out.append(text)
            trap.Clear()


# --------------------------------------------------------------------------
# 2.-5. Read


@dataclass
class _Survey:
    """What one traversal of the stage found."""

    meshes: list[Usd.Prim]
    skipped: dict[str, int]
    other_gprims: dict[str, int]
    instancers: int
    skeletons: list[Usd.Prim]
    skel_animations: int
    skel_roots: list[Usd.Prim]
    materials: int
    textures: list[Usd.Prim]
    variant_sets: dict[str, dict[str, str]]


def _read_stage(stage: Usd.Stage, file: str, fmt: str, warnings: list[str]) -> Scene:
    warnings.extend(_composition_warnings(stage))
    up_axis, mpu, up_authored, mpu_authored = _units(stage, warnings)
    survey = _survey(stage)
    _gprim_warnings(survey, warnings)
    if not survey.meshes:
        raise UsdInputError(
            "no visible Mesh prims on the composed stage",
            file=file,
            hint=_no_mesh_hint(survey),
        )

    xforms = UsdGeom.XformCache(_DEFAULT)
    bind_placement = _skel_bind_placements(survey.skel_roots, xforms)
    parts = []
    notes = _Notes()
    kept = []
    for prim in survey.meshes:
        part = _read_mesh(prim, file, xforms, bind_placement.get(prim.GetPath()), notes)
        if part is None:
            survey.skipped["empty"] = survey.skipped.get("empty", 0) + 1
            continue
        parts.append(part)
        kept.append(prim)
    warnings.extend(notes.lines())
    if not parts:
        raise UsdInputError(
            "no Mesh prim has a face with 3 or more vertices",
            file=file,
            hint="the stage's meshes are empty or only points and lines",
        )

    materials, colors = _materials_and_colors(kept)
    _texture_warnings(survey.textures, warnings)

    offsets = np.cumsum([0] + [p.points.shape[0] for p in parts])
    points = np.concatenate([p.points for p in parts])
    triangles = np.concatenate(
        [p.triangles + off for p, off in zip(parts, offsets[:-1], strict=True)]
    )
    tri_prim = np.repeat(
        np.arange(len(parts), dtype=np.int64), [p.triangles.shape[0] for p in parts]
    )

    info = {
        "mesh_prims": len(parts),
        "skeletons": len(survey.skeletons),
        "skel_animations": survey.skel_animations,
        "skel_roots": len(survey.skel_roots),
        "joints": _max_joints(survey.skeletons),
        "default_prim": str(stage.GetDefaultPrim().GetPath()) if stage.GetDefaultPrim() else "",
        "time_codes": (
            [float(stage.GetStartTimeCode()), float(stage.GetEndTimeCode())]
            if stage.HasAuthoredTimeCodeRange()
            else None
        ),
        "variant_sets": survey.variant_sets,
        "materials": survey.materials,
        "meters_per_unit_authored": mpu_authored,
        "up_axis_authored": up_authored,
        "skipped_mesh_prims": dict(sorted(survey.skipped.items())),
    }
    return Scene(
        points=points,
        triangles=triangles,
        tri_prim=tri_prim,
        prims=PrimInfo(
            paths=tuple(str(p.GetPath()) for p in kept),
            materials=tuple(materials),
            colors=colors,
            # A Mesh that no skeleton deforms is moved by its transforms alone.
            groups=np.array(
                [-1 if p.GetPath() in bind_placement else i for i, p in enumerate(kept)],
                dtype=np.int64,
            ),
        ),
        up_axis=up_axis,
        meters_per_unit=mpu,
        file=file,
        format=fmt,
        warnings=tuple(warnings),
        info=info,
    )


def _composition_warnings(stage: Usd.Stage) -> list[str]:
    get = getattr(stage, "GetCompositionErrors", None)
    if get is None:  # older usd-core: the trapped _ReportErrors warnings are all we get
        return []
    out = []
    for err in get():
        text = f"composition error, USD composed the stage without it: {_clean(str(err))}"
        if text not in out:
            out.append(text)
    return out


def _units(stage: Usd.Stage, warnings: list[str]) -> tuple[str, float, bool, bool]:
    up_axis = str(UsdGeom.GetStageUpAxis(stage))
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    up_authored = bool(stage.HasAuthoredMetadata(UsdGeom.Tokens.upAxis))
    mpu_authored = bool(UsdGeom.StageHasAuthoredMetersPerUnit(stage))
    if not mpu_authored:
        warnings.append(
            f"metersPerUnit is not authored; USD's fallback {mpu:g} (centimetres) is used; "
            "author metersPerUnit in the root layer"
        )
    if not up_authored:
        warnings.append(
            f"upAxis is not authored; USD's fallback {up_axis} is used; "
            "author upAxis in the root layer"
        )

    # USD does not convert units or axes across references and payloads, so a
    # sublayer or referenced layer that authors others is either compensated by
    # a transform or a mistake; only the asset's author can tell.
    root = stage.GetRootLayer()
    odd = []
    for layer in sorted(stage.GetUsedLayers(), key=lambda lay: lay.identifier):
        if layer == root or layer.anonymous:
            continue
        meta = layer.pseudoRoot
        diffs = []
        if meta.HasInfo(UsdGeom.Tokens.metersPerUnit):
            val = float(meta.GetInfo(UsdGeom.Tokens.metersPerUnit))
            if not np.isclose(val, mpu, rtol=1e-9):
                diffs.append(f"metersPerUnit {val:g}")
        if meta.HasInfo(UsdGeom.Tokens.upAxis):
            val = str(meta.GetInfo(UsdGeom.Tokens.upAxis))
            if val != up_axis:
                diffs.append(f"upAxis {val}")
        if diffs:
            odd.append((layer.identifier, diffs))
    if odd:
        first, diffs = odd[0]
        warnings.append(
            f"{len(odd)} layers used by the stage author other units than the stage "
            f"(metersPerUnit {mpu:g}, upAxis {up_axis}), first @{first}@ with {', '.join(diffs)}; "
            "USD does not rescale them, check that the asset's transforms compensate"
        )
    return up_axis, mpu, up_authored, mpu_authored


def _survey(stage: Usd.Stage) -> _Survey:
    s = _Survey([], {}, {}, 0, [], 0, [], 0, [], {})
    for prim in stage.Traverse(_PREDICATE):
        if prim.IsA(UsdGeom.Mesh):
            reason = _skip_reason(prim)
            if reason:
                s.skipped[reason] = s.skipped.get(reason, 0) + 1
            else:
                s.meshes.append(prim)
        elif prim.IsA(UsdGeom.Gprim):
            name = prim.GetTypeName()
            s.other_gprims[name] = s.other_gprims.get(name, 0) + 1
        elif prim.IsA(UsdGeom.PointInstancer):
            s.instancers += 1
        elif prim.IsA(UsdSkel.Skeleton):
            s.skeletons.append(prim)
        elif prim.IsA(UsdSkel.Animation):
            s.skel_animations += 1
        elif prim.IsA(UsdSkel.Root):
            s.skel_roots.append(prim)
        elif prim.IsA(UsdShade.Material):
            s.materials += 1
        elif prim.IsA(UsdShade.Shader) and UsdShade.Shader(prim).GetShaderId() == "UsdUVTexture":
            s.textures.append(prim)
        if prim.HasVariantSets():
            chosen = {}
            vsets = prim.GetVariantSets()
            for name in vsets.GetNames():
                vset = vsets.GetVariantSet(name)
                if vset.HasAuthoredVariantSelection():
                    chosen[name] = vset.GetVariantSelection()
            if chosen:
                s.variant_sets[str(prim.GetPath())] = chosen
    return s


def _skip_reason(prim: Usd.Prim) -> str | None:
    img = UsdGeom.Imageable(prim)
    if img.ComputeVisibility(_DEFAULT) == UsdGeom.Tokens.invisible:
        return "invisible"
    purpose = img.ComputePurpose()
    if purpose in (UsdGeom.Tokens.guide, UsdGeom.Tokens.proxy):
        return str(purpose)
    return None


def _gprim_warnings(survey: _Survey, warnings: list[str]) -> None:
    if survey.other_gprims:
        kinds = ", ".join(f"{n} {k}" for k, n in sorted(survey.other_gprims.items()))
        warnings.append(f"gprims that are not Mesh prims are not read ({kinds})")
    if survey.instancers:
        warnings.append(
            f"{survey.instancers} PointInstancer prims are not read; "
            "only Mesh prims (including instance proxies) are"
        )


def _no_mesh_hint(survey: _Survey) -> str:
    if survey.skipped:
        counts = ", ".join(f"{n} {k}" for k, n in sorted(survey.skipped.items()))
        return (
            f"Mesh prims found but skipped ({counts}); "
            "make the geometry visible, with default or render purpose"
        )
    if survey.other_gprims:
        kinds = ", ".join(sorted(survey.other_gprims))
        return f"the stage has only {kinds} gprims; convert them to Mesh prims"
    return "usdrig needs geometry as UsdGeom Mesh prims"


def _skel_bind_placements(
    skel_roots: list[Usd.Prim], xforms: UsdGeom.XformCache
) -> dict[Sdf.Path, np.ndarray]:
    """Per skinned Mesh path, its bind-pose matrix (4, 4): geomBindTransform * Skeleton world."""
    out: dict[Sdf.Path, np.ndarray] = {}
    if not skel_roots:
        return out
    cache = UsdSkel.Cache()
    for root_prim in skel_roots:
        root = UsdSkel.Root(root_prim)
        cache.Populate(root, _PREDICATE)
        for binding in cache.ComputeSkelBindings(root, _PREDICATE):
            skel_world = xforms.GetLocalToWorldTransform(binding.GetSkeleton().GetPrim())
            for query in binding.GetSkinningTargets():
                prim = query.GetPrim()
                if prim.IsA(UsdGeom.Mesh) and query.HasJointInfluences():
                    bind = query.GetGeomBindTransform(_DEFAULT) * skel_world
                    out[prim.GetPath()] = np.array(bind, dtype=np.float64)
    return out


@dataclass
class _Part:
    points: np.ndarray  # (P, 3) float64 world
    triangles: np.ndarray  # (T, 3) int64 into points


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
    triangles, _ = triangulate(counts, indices, keep=keep, flip=left != mirrored)
    return _Part(points=world, triangles=triangles)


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
    counts = np.asarray(counts, dtype=np.int64).reshape(-1)
    indices = np.asarray(indices, dtype=np.int64).reshape(-1)
    per_face = np.maximum(counts - 2, 0)
    if keep is not None:
        per_face = np.where(keep, per_face, 0)
    starts = np.cumsum(counts) - counts  # (F,) first index of each face
    face = np.repeat(np.arange(counts.size, dtype=np.int64), per_face)
    first_tri = np.cumsum(per_face) - per_face  # (F,) first triangle of each face
    j = np.arange(face.size, dtype=np.int64) - first_tri[face]
    s = starts[face]
    a, b, c = indices[s], indices[s + j + 1], indices[s + j + 2]
    if flip:
        b, c = c, b
    return np.stack([a, b, c], axis=1), face


def _materials_and_colors(prims: list[Usd.Prim]) -> tuple[list[str], np.ndarray]:
    """Per prim the bound material path ("" if none) and RGBA colour (M, 4) float64."""
    bound, _ = UsdShade.MaterialBindingAPI.ComputeBoundMaterials(prims, UsdShade.Tokens.full)
    paths: list[str] = []
    colors = np.ones((len(prims), 4), dtype=np.float64)
    surface_cache: dict[str, tuple] = {}
    for i, (prim, material) in enumerate(zip(prims, bound, strict=True)):
        if not material:
            material = _largest_subset_material(prim)
        path = str(material.GetPath()) if material else ""
        paths.append(path)
        if path and path not in surface_cache:
            surface_cache[path] = _surface_constants(material)
        rgb, opacity = surface_cache[path] if path else (None, None)
        if rgb is None or opacity is None:
            dc, do = _display_primvars(prim)
            rgb = dc if rgb is None else rgb
            opacity = do if opacity is None else opacity
        colors[i, :3] = _WHITE if rgb is None else rgb
        colors[i, 3] = 1.0 if opacity is None else opacity
    return paths, np.clip(colors, 0.0, 1.0)


def _largest_subset_material(prim: Usd.Prim) -> UsdShade.Material:
    subsets = UsdGeom.Subset.GetGeomSubsets(
        UsdGeom.Imageable(prim), UsdGeom.Tokens.face, UsdShade.Tokens.materialBind
    )
    best, best_n = UsdShade.Material(), -1
    for subset in subsets:
        material, _ = UsdShade.MaterialBindingAPI(subset.GetPrim()).ComputeBoundMaterial(
            UsdShade.Tokens.full
        )
        n = len(subset.GetIndicesAttr().Get(_DEFAULT) or [])
        if material and n > best_n:
            best, best_n = material, n
    return best


def _surface_constants(material: UsdShade.Material) -> tuple:
    """(rgb or None, opacity or None) of a UsdPreviewSurface whose inputs are constants."""
    shader, _, _ = material.ComputeSurfaceSource()
    if not shader or shader.GetShaderId() != "UsdPreviewSurface":
        return None, None
    rgb = _constant_input(shader, "diffuseColor")
    opacity = _constant_input(shader, "opacity")
    return (
        None if rgb is None else tuple(float(x) for x in rgb),
        None if opacity is None else float(opacity),
    )


def _constant_input(shader: UsdShade.Shader, name: str) -> object:
    inp = shader.GetInput(name)
    if not inp:
        return None
    # Follow connections to material interface inputs; a connection to a
    # shader output (a texture) is not a constant.
    for attr in inp.GetValueProducingAttributes():
        if UsdShade.Input.IsInput(attr):
            return attr.Get(_DEFAULT)
        return None
    return None


def _display_primvars(prim: Usd.Prim) -> tuple:
    """(rgb or None, opacity or None): first values of displayColor / displayOpacity."""
    api = UsdGeom.PrimvarsAPI(prim)
    out = []
    for name in ("displayColor", "displayOpacity"):
        pv = api.FindPrimvarWithInheritance(name)
        value = None
        if pv and pv.HasAuthoredValue():
            values = pv.Get(_DEFAULT)
            if values is not None and len(values):
                idx = pv.GetIndices(_DEFAULT)
                first = values[int(idx[0])] if idx is not None and len(idx) else values[0]
                value = tuple(float(x) for x in first) if name == "displayColor" else float(first)
        out.append(value)
    return out[0], out[1]


def _texture_warnings(textures: list[Usd.Prim], warnings: list[str]) -> None:
    missing: dict[str, str] = {}
    for prim in textures:
        inp = UsdShade.Shader(prim).GetInput("file")
        asset = inp.Get(_DEFAULT) if inp else None
        if not isinstance(asset, Sdf.AssetPath) or not asset.path:
            continue
        if "<UDIM>" in asset.path:  # tiles resolve one by one at render time
            continue
        if not asset.resolvedPath:
            missing.setdefault(asset.path, str(prim.GetPath()))
    if missing:
        first = sorted(missing)[0]
        warnings.append(
            f"{len(missing)} texture files are missing (first: @{first}@ in <{missing[first]}>); "
            "rigging does not use textures"
        )


def _max_joints(skeletons: list[Usd.Prim]) -> int:
    n = 0
    for prim in skeletons:
        joints = UsdSkel.Skeleton(prim).GetJointsAttr().Get(_DEFAULT)
        n = max(n, len(joints) if joints is not None else 0)
    return n
