"""Read a USD stage into a :class:`usdrig.io.scene.Scene`.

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

Step 1 and USD's diagnostics are in :mod:`usdrig.io.usd_open`, steps 3 and 4
for one Mesh in :mod:`usdrig.io.usd_mesh`, step 5 in :mod:`usdrig.io.usd_look`;
this module selects the prims and assembles the Scene.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace

import numpy as np
from pxr import Sdf, Tf, Usd, UsdGeom, UsdShade, UsdSkel

from usdrig.errors import UsdInputError
from usdrig.io.options import DEFAULT_READ, ReadOptions
from usdrig.io.scene import PrimInfo, Scene
from usdrig.io.usd_look import _materials_and_colors, _texture_warnings, read_usd_look
from usdrig.io.usd_mesh import _Notes, _read_mesh, triangulate
from usdrig.io.usd_open import (
    _DEFAULT,
    USD_EXTENSIONS,
    _clean,
    _open,
    trapped_diagnostics,
    usd_failed,
)

__all__ = ["USD_EXTENSIONS", "read_usd", "triangulate"]

_PREDICATE = Usd.TraverseInstanceProxies()


def read_usd(source: str | os.PathLike[str] | Usd.Stage, read: ReadOptions = DEFAULT_READ) -> Scene:
    """Read a USD file or an open stage into a world-space triangle soup.

    Parameters
    ----------
    source : str, path-like or Usd.Stage
        A ``.usd``, ``.usda``, ``.usdc`` or ``.usdz`` file, or an already open
        stage (read as it is; its root layer's identifier becomes
        ``Scene.file``).
    read : ReadOptions
        ``confine``: folders every layer of the stage must lie in, checked
        before each is read (:mod:`usdrig.io.usd_confine`); the triangle limit.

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
    with trapped_diagnostics(diagnostics):
        stage, file, fmt = _open(source, warnings, read.confine)
        try:
            scene = _read_stage(stage, file, fmt, warnings, read)
        except Tf.ErrorException as exc:  # a composition error met while reading prims
            raise usd_failed(exc, file, "read") from None
    # USD's own diagnostics are known only once the trap closes.
    extra = tuple(d for d in diagnostics if d not in scene.warnings)
    return replace(scene, warnings=scene.warnings + extra) if extra else scene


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


def _read_stage(
    stage: Usd.Stage, file: str, fmt: str, warnings: list[str], read: ReadOptions = DEFAULT_READ
) -> Scene:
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
    n_tris = 0
    for prim in survey.meshes:
        part = _read_mesh(prim, file, xforms, bind_placement.get(prim.GetPath()), notes)
        if part is None:
            survey.skipped["empty"] = survey.skipped.get("empty", 0) + 1
            continue
        n_tris += part.triangles.shape[0]
        where = f"<{prim.GetPath()}>"
        read.over("triangles", n_tris, "max_triangles", file=file, where=where)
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
    usd_look = read_usd_look(stage, kept, parts, read.confine) if read.look else None
    if usd_look is not None:
        warnings.extend(usd_look.warnings)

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
        usd_look=usd_look,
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


def _max_joints(skeletons: list[Usd.Prim]) -> int:
    n = 0
    for prim in skeletons:
        joints = UsdSkel.Skeleton(prim).GetJointsAttr().Get(_DEFAULT)
        n = max(n, len(joints) if joints is not None else 0)
    return n
