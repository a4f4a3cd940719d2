"""Non-destructive output for USD inputs: the rig as a layer over the untouched input.

Studio pipelines keep an asset's files as they are and add departments' work
in layers over them. :func:`write_rig_layer` writes only the rig into a new
layer whose sublayer is the input file::

    #usda 1.0
    (
        defaultPrim = "<the input's default prim>"
        metersPerUnit, upAxis           copied from the input (USD takes them
                                        from the root layer only)
        subLayers = [@<input, relative to this layer>@]
    )
    over SkelRoot "<Root>" (prepend apiSchemas = ["UsdrigProvenanceAPI"])
    {
        def Skeleton "Skeleton" { ... }           the rig's joints, world space
        over "<...>" { over "<Mesh>" (prepend apiSchemas = ["SkelBindingAPI"])
            { skel:skeleton, jointIndices, jointWeights, geomBindTransform } }
    }

Decisions
---------
* **Sublayer, not reference.** A sublayer keeps every prim at its own path, so
  the composed stage shows the input's meshes where they were, with their
  materials and variants; a reference would move them under a new root.
* **The SkelRoot is the input's default prim, re-typed by an ``over``.** UsdSkel
  skins only prims under a SkelRoot, so the SkelRoot must be an ancestor of
  every bound Mesh: the default prim when it holds them all, else their
  lowest common ancestor. Its type changes to ``SkelRoot`` (an Xformable, so
  its transforms still apply); only ``Xform``, ``Scope`` and untyped prims are
  re-typed, anything else is refused.
* **World space skeleton.** The rig's joints are in the world space of the
  input (the reader's triangle soup). The Skeleton gets the inverse of its
  parent's world transform as its own, so skeleton space is world space, and
  each Mesh's ``primvars:skel:geomBindTransform`` is its world transform: at
  rest, UsdSkel skinning gives exactly the points the input draws.
* **Joint influences per authored point.** The USD reader keeps every authored
  point of a Mesh, in order, so the scene's points of prim ``i`` are its
  authored points, offset by the points of the prims before it. A Mesh whose
  triangles all follow one joint gets ``constant`` influences; otherwise
  ``vertex`` influences over its authored points (a point used by parts on two
  joints follows the first one, with a warning: splitting it would change the
  input's topology).
* **Inputs that are rigged already are refused.** A SkelRoot or Skeleton in the
  input means its meshes may be skinned (BrainStem.usdz is); replacing those
  bindings from a layer would leave their blend shapes, joint subsets and
  animation bound to nothing. Write a standalone rig instead.
* **Instances are made non-instanceable in the layer.** Meshes under an
  instance share one prototype, so they cannot follow different joints; the
  layer authors ``instanceable = false`` on each instance above a bound Mesh,
  with a warning.
* **Anchoring.** With an output path the sublayer is the input's path relative
  to the output's folder (portable, and the same bytes wherever the tree is
  checked out); the in-memory layer is anchored in that folder so that the
  stage composes before it is written (under a hidden name in that folder that
  is never written: save it with ``usdrig.usd.stage.save_stage``, not
  ``Usd.Stage.Save``). Without one the sublayer is the input's absolute path.
"""

from __future__ import annotations

import itertools
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from usdrig.core.names import unique_identifiers
from usdrig.errors import UsdInputError
from usdrig.motion.animation import RigAnimation
from usdrig.rig.build import RigResult
from usdrig.rig.rigged import Rig, rest_translations
from usdrig.usd import schema
from usdrig.usd import skel as usdskel
from usdrig.usd.rig_stage import author_rig_animation
from usdrig.usd.stage import StageSettings, check_output_path, create_stage, save_stage

__all__ = ["RigLayer", "rig_layer", "write_rig_layer"]

# Types a SkelRoot override may replace: they carry no schema properties a
# SkelRoot would lose (an Xform's transform ops stay valid on a SkelRoot).
_RETYPABLE = ("", "Xform", "Scope")

# Unique identifiers for in-memory layers anchored in an output folder; the
# identifier is never written (save_stage exports the content only).
_ANCHOR_IDS = itertools.count()

_DEFAULT = Usd.TimeCode.Default()


@dataclass(frozen=True)
class RigLayer:
    """A rig layer over a USD input, composed with it."""

    stage: Usd.Stage  # root layer = the rig layer, sublayering the input
    input_path: Path
    skel_root_path: str
    skeleton_path: str
    path: Path | None = None  # the written file, None until written
    warnings: tuple[str, ...] = ()


def _as_rig(rig: Rig | RigResult) -> Rig:
    return rig.rig if isinstance(rig, RigResult) else rig


def _open_input(input_path: Path, rig: Rig) -> Usd.Stage:
    if not input_path.is_file():
        raise UsdInputError("file not found", file=input_path, hint="check the path")
    scene_file = rig.model.scene.file
    try:
        same = os.path.samefile(scene_file, input_path)
    except OSError:  # an in-memory stage's identifier, or a file that is gone
        same = False
    if not same:
        raise UsdInputError(
            f"the rig was made from {scene_file or 'an in-memory stage'}, not from this file",
            file=input_path,
            hint="rig the USD file itself (a path, or a stage opened from it) to write "
            "the rig as a layer over it",
        )
    try:
        stage = Usd.Stage.Open(str(input_path), Usd.Stage.LoadAll)
    except Exception as exc:  # Tf.ErrorException: one line of it is enough here
        raise UsdInputError(
            f"USD cannot open it: {' '.join(str(exc).split())[:200]}", file=input_path
        ) from None
    if stage is None:
        raise UsdInputError("USD cannot open it", file=input_path)
    return stage


def _refuse_rigged(stage: Usd.Stage, input_path: Path) -> None:
    rigged = [
        p
        for p in stage.Traverse(Usd.TraverseInstanceProxies())
        if p.IsA(UsdSkel.Root) or p.IsA(UsdSkel.Skeleton)
    ]
    if rigged:
        kinds = sorted({str(p.GetTypeName()) for p in rigged})
        raise UsdInputError(
            f"the input has a UsdSkel rig already ({len(rigged)} {' and '.join(kinds)} "
            "prims); a rig layer does not replace existing skeleton bindings",
            file=input_path,
            where=f"<{rigged[0].GetPath()}>",
            hint="write a standalone rig instead (without --as-layer), which places "
            "skinned meshes in their bind pose",
        )


def _mesh_prims(stage: Usd.Stage, rig: Rig, input_path: Path) -> list[Usd.Prim]:
    prims = []
    for path in rig.model.scene.prims.paths:
        prim = stage.GetPrimAtPath(path) if Sdf.Path.IsValidPathString(path) else None
        if not prim or not prim.IsA(UsdGeom.Mesh):
            raise UsdInputError(
                "the rig's Mesh prim is not in the input",
                file=input_path,
                where=f"<{path}>",
                hint="rig this file as it is now (variant selections included)",
            )
        prims.append(prim)
    return prims


def _authored_points(prim: Usd.Prim) -> np.ndarray:
    """(N, 3) float64 authored points, read as the USD reader reads them."""
    attr = UsdGeom.Mesh(prim).GetPointsAttr()
    value = attr.Get(_DEFAULT)
    if value is None and attr.GetNumTimeSamples() > 0:
        value = attr.Get(Usd.TimeCode.EarliestTime())
    return np.asarray(value if value is not None else [], np.float64).reshape(-1, 3)


def _point_offsets(
    prims: list[Usd.Prim], worlds: np.ndarray, rig: Rig, input_path: Path
) -> np.ndarray:
    """(M + 1,) start of each prim's authored points in the scene's points.

    Checks that the scene's points are the input's authored points in world
    space, so that the joint influences land on the right points.
    """
    scene = rig.model.scene
    local = [_authored_points(p) for p in prims]
    offsets = np.zeros(len(prims) + 1, np.int64)
    np.cumsum([pts.shape[0] for pts in local], out=offsets[1:])
    if offsets[-1] != scene.points.shape[0]:
        raise UsdInputError(
            f"the rig's model has {scene.points.shape[0]} points, the input's Mesh prims "
            f"{int(offsets[-1])}",
            file=input_path,
            hint="rig this file as it is now",
        )
    tri_lo = offsets[scene.tri_prim]
    tri_hi = offsets[scene.tri_prim + 1]
    inside = (scene.triangles >= tri_lo[:, None]) & (scene.triangles < tri_hi[:, None])
    scale = max(1.0, float(np.abs(scene.points).max(initial=0.0)))
    for i, (prim, world) in enumerate(zip(prims, worlds, strict=True)):
        placed = local[i] @ world[:3, :3] + world[3, :3]
        got = scene.points[offsets[i] : offsets[i + 1]]
        if not np.allclose(placed, got, rtol=0.0, atol=1e-6 * scale):
            raise UsdInputError(
                "the rig's points differ from the input's points of this Mesh",
                file=input_path,
                where=f"<{prim.GetPath()}>",
                hint="rig this file as it is now",
            )
    if not inside.all():
        raise UsdInputError(
            "the rig's triangles do not match the input's Mesh prims",
            file=input_path,
            hint="rig this file as it is now",
        )
    return offsets


def _skel_root_path(stage: Usd.Stage, mesh_paths: list[Sdf.Path], input_path: Path) -> Sdf.Path:
    """The default prim when it holds every Mesh, else their lowest common ancestor."""
    default = stage.GetDefaultPrim()
    if default and all(p.HasPrefix(default.GetPath()) for p in mesh_paths):
        root = default.GetPath()
    else:
        root = mesh_paths[0]
        for p in mesh_paths[1:]:
            root = root.GetCommonPrefix(p)
    if root in mesh_paths:  # a Mesh cannot be its own SkelRoot
        root = root.GetParentPath()
    if root == Sdf.Path.absoluteRootPath:
        raise UsdInputError(
            "the meshes are under several root prims, so no one prim can be their SkelRoot",
            file=input_path,
            where=f"<{mesh_paths[0]}>",
            hint="put the model under one root prim (the default prim)",
        )
    type_name = str(stage.GetPrimAtPath(root).GetTypeName())
    if type_name not in _RETYPABLE:
        raise UsdInputError(
            f"the prim that holds every Mesh is a {type_name}, which cannot become a SkelRoot",
            file=input_path,
            where=f"<{root}>",
            hint="put the model under an Xform (the default prim)",
        )
    return root


def _instances_above(stage: Usd.Stage, paths: list[Sdf.Path]) -> list[Sdf.Path]:
    """Instance prims on the way to *paths*, outermost first, in path order."""
    found: set[Sdf.Path] = set()
    for path in paths:
        for prefix in path.GetPrefixes():
            prim = stage.GetPrimAtPath(prefix)
            if prim and prim.IsInstance():
                found.add(prefix)
    return sorted(found)


def _child_name(stage: Usd.Stage, parent: Sdf.Path, wanted: str) -> str:
    """*wanted*, or a suffixed variant, that is no child of *parent* on *stage*."""
    taken = {c.GetName() for c in stage.GetPrimAtPath(parent).GetAllChildren()}
    return unique_identifiers([*sorted(taken), wanted])[-1]


def _influences(rig: Rig, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Per prim its rigid joint (-1 where several), per scene point its joint.

    Returns
    -------
    prim_joint : (M,) int64
    point_joint : (P,) int64, the joint of the first triangle using the point;
        points no triangle uses take their prim's first triangle's joint
    shared_per_prim : (M,) int64, per prim, points used by triangles on two joints
    n_shared : int
    """
    scene = rig.model.scene
    m = offsets.shape[0] - 1
    tri_joint = rig.component_joint[rig.model.tri_component]
    jmin = np.full(m, np.iinfo(np.int64).max)
    jmax = np.full(m, -1)
    np.minimum.at(jmin, scene.tri_prim, tri_joint)
    np.maximum.at(jmax, scene.tri_prim, tri_joint)
    prim_joint = np.where(jmin == jmax, jmax, -1)

    corner_point = scene.triangles.ravel()
    corner_joint = np.repeat(tri_joint, 3)
    p = scene.points.shape[0]
    # The prim's first triangle's joint for points no triangle uses.
    n_tri = scene.tri_prim.shape[0]
    first_tri = np.full(m, n_tri)
    np.minimum.at(first_tri, scene.tri_prim, np.arange(n_tri))
    fill = np.where(first_tri < n_tri, tri_joint[np.minimum(first_tri, n_tri - 1)], 0)
    point_prim = np.repeat(np.arange(m), np.diff(offsets))
    point_joint = fill[point_prim].astype(np.int64)
    used, first_corner = np.unique(corner_point, return_index=True)
    point_joint[used] = corner_joint[first_corner]
    pmin = np.full(p, np.iinfo(np.int64).max)
    pmax = np.full(p, -1)
    np.minimum.at(pmin, corner_point, corner_joint)
    np.maximum.at(pmax, corner_point, corner_joint)
    shared = (pmax >= 0) & (pmin != pmax)
    shared_per_prim = np.bincount(point_prim[shared], minlength=m)
    return prim_joint, point_joint, shared_per_prim, int(shared.sum())


def _settings(input_stage: Usd.Stage, animation: RigAnimation | None, name: str) -> StageSettings:
    root = input_stage.GetRootLayer()
    if animation is not None:
        f = animation.n_frames
        tcps, start, end = animation.fps, 0.0, float(max(f - 1, 0))
    elif root.HasTimeCodesPerSecond() or root.HasStartTimeCode() or root.HasEndTimeCode():
        # Keep the input's time line: USD reads it from the root layer only.
        tcps = input_stage.GetTimeCodesPerSecond()
        start, end = input_stage.GetStartTimeCode(), input_stage.GetEndTimeCode()
    else:
        tcps = start = end = None
    return StageSettings(
        up_axis=str(UsdGeom.GetStageUpAxis(input_stage)),
        meters_per_unit=float(UsdGeom.GetStageMetersPerUnit(input_stage)),
        time_codes_per_second=tcps,
        start_time_code=start,
        end_time_code=end,
        comment=f"rig of {name}, as a layer over it",
    )


def rig_layer(
    rig: Rig | RigResult,
    input_usd_path: str | os.PathLike[str],
    *,
    anchor: str | os.PathLike[str] | None = None,
    animation: RigAnimation | None = None,
    source_motion: str | os.PathLike[str] | None = None,
) -> RigLayer:
    """Build (in memory) the rig of a USD input as a layer over it.

    Parameters
    ----------
    rig : Rig or RigResult
        A rig of the model read from *input_usd_path* (``usdrig.io.usd``).
    input_usd_path : path-like
        The input; it is sublayered, never written.
    anchor : path-like, optional
        The file the layer will be written to: the sublayer path is made
        relative to its folder. None: the input's absolute path.
    animation : RigAnimation, optional
        A clip of the rig's joints, bound to the Skeleton.
    source_motion : path-like, optional
        Recorded in the provenance.

    Raises
    ------
    UsdInputError
        The input is missing, rigged already, not the file the rig was made
        from, or has its meshes under several root prims.
    """
    rig = _as_rig(rig)
    input_path = Path(input_usd_path)
    k = rig.n_joints
    if animation is not None and animation.n_joints != k:
        raise ValueError(f"animation has {animation.n_joints} joints, the rig {k}")
    input_stage = _open_input(input_path, rig)
    _refuse_rigged(input_stage, input_path)
    prims = _mesh_prims(input_stage, rig, input_path)
    mesh_paths = [p.GetPath() for p in prims]
    warnings: list[str] = []

    # 1. The layer: the input as its sublayer, the input's stage metadata.
    root = _skel_root_path(input_stage, mesh_paths, input_path)
    default = input_stage.GetDefaultPrim()
    default_name = default.GetName() if default else root.GetPrefixes()[0].name
    stage = create_stage(_settings(input_stage, animation, input_path.name), default_name)
    layer = stage.GetRootLayer()
    layer.subLayerPaths.append(input_path.resolve().as_posix())

    # 2. Instances above bound meshes become ordinary prims, outermost first
    # (an inner instance is only seen once its outer one is expanded).
    expanded: list[Sdf.Path] = []
    for _ in range(max(len(p.GetPrefixes()) for p in mesh_paths)):
        found = [p for p in _instances_above(stage, [root, *mesh_paths]) if p not in expanded]
        if not found:
            break
        for path in found:
            Sdf.CreatePrimInLayer(layer, path).SetInfo("instanceable", False)
        expanded.extend(found)
    if expanded:
        warnings.append(
            f"made {len(expanded)} instanceable prims non-instanceable in the rig layer "
            f"(first <{expanded[0]}>), so that each instance's meshes follow their own joint"
        )

    # 3. SkelRoot: the holding prim, re-typed, with the provenance.
    root_spec = Sdf.CreatePrimInLayer(layer, root)
    root_spec.typeName = "SkelRoot"
    schema.author_provenance(layer, str(root), schema.provenance_of_rig(rig, source_motion))

    # 4. Skeleton in world space: its own transform undoes its parent's.
    xforms = UsdGeom.XformCache(_DEFAULT)
    skel_path = root.AppendChild(_child_name(stage, root, "Skeleton"))
    joints = usdskel.joint_paths(rig.joint_names, rig.joint_parents)
    rest_t = rest_translations(rig)
    skel = usdskel.author_skeleton(
        stage,
        str(skel_path),
        joints,
        usdskel.translation_matrices(rig.joint_positions),
        usdskel.translation_matrices(rest_t),
        list(rig.joint_names),
    )
    parent_world = np.array(xforms.GetLocalToWorldTransform(input_stage.GetPrimAtPath(root)))
    if not np.allclose(parent_world, np.eye(4), rtol=0.0, atol=1e-12):
        inverse = Gf.Matrix4d(*parent_world.ravel().tolist()).GetInverse()
        UsdGeom.Xformable(skel.GetPrim()).AddTransformOp().Set(inverse)
    if animation is not None:
        author_rig_animation(stage, skel, str(skel_path), joints, animation, rest_t)

    # 5. Bindings on the input's meshes, as overs (Sdf only, one change block).
    worlds = np.array([np.array(xforms.GetLocalToWorldTransform(p)) for p in prims])
    offsets = _point_offsets(prims, worlds, rig, input_path)
    prim_joint, point_joint, shared, n_shared = _influences(rig, offsets)
    if n_shared:
        first = mesh_paths[int(np.flatnonzero(shared)[0])]
        warnings.append(
            f"{n_shared} points are used by parts on different joints and follow the first "
            f"one (first in <{first}>); a layer cannot split points of the input's meshes"
        )
    _author_bindings(layer, mesh_paths, worlds, offsets, prim_joint, point_joint, skel_path)
    return RigLayer(
        stage=_anchored(stage, input_path, anchor),
        input_path=input_path,
        skel_root_path=str(root),
        skeleton_path=str(skel_path),
        warnings=tuple(warnings),
    )


def _author_bindings(
    layer: Sdf.Layer,
    mesh_paths: list[Sdf.Path],
    worlds: np.ndarray,
    offsets: np.ndarray,
    prim_joint: np.ndarray,
    point_joint: np.ndarray,
    skel_path: Sdf.Path,
) -> None:
    """``SkelBindingAPI`` overs on every Mesh: skeleton, influences, geomBindTransform."""
    tn = Sdf.ValueTypeNames
    binding = Sdf.TokenListOp.Create(prependedItems=["SkelBindingAPI"])
    joint32 = point_joint.astype(np.int32)
    with Sdf.ChangeBlock():
        for i, path in enumerate(mesh_paths):
            spec = Sdf.CreatePrimInLayer(layer, path)
            spec.SetInfo("apiSchemas", binding)
            rel = Sdf.RelationshipSpec(spec, "skel:skeleton", False)
            rel.targetPathList.explicitItems = [skel_path]
            j = int(prim_joint[i])
            if j >= 0:
                interp = UsdGeom.Tokens.constant
                idx = Vt.IntArray([j])
                wts = Vt.FloatArray([1.0])
            else:
                interp = UsdGeom.Tokens.vertex
                n = int(offsets[i + 1] - offsets[i])
                idx = Vt.IntArray.FromNumpy(
                    np.ascontiguousarray(joint32[offsets[i] : offsets[i + 1]])
                )
                wts = Vt.FloatArray(n, 1.0)
            for name, type_name, value in (
                ("primvars:skel:jointIndices", tn.IntArray, idx),
                ("primvars:skel:jointWeights", tn.FloatArray, wts),
            ):
                attr = Sdf.AttributeSpec(spec, name, type_name)
                attr.default = value
                attr.SetInfo(UsdGeom.Tokens.interpolation, interp)
                attr.SetInfo(UsdGeom.Tokens.elementSize, 1)
            geom_bind = Sdf.AttributeSpec(spec, "primvars:skel:geomBindTransform", tn.Matrix4d)
            geom_bind.default = Gf.Matrix4d(*worlds[i].ravel().tolist())


def _anchored(
    stage: Usd.Stage, input_path: Path, anchor: str | os.PathLike[str] | None
) -> Usd.Stage:
    """The stage with its sublayer relative to *anchor*'s folder, composed there."""
    if anchor is None:
        return stage
    target = Path(anchor)
    folder = (target.parent if str(target.parent) else Path(".")).resolve()
    try:
        rel = Path(os.path.relpath(input_path.resolve(), folder)).as_posix()
    except ValueError:  # another drive (Windows): only an absolute path reaches it
        rel = input_path.resolve().as_posix()
    fmt = Sdf.FileFormat.FindByExtension(target.suffix.lstrip(".").lower() or "usda")
    ident = folder / f".{target.stem}.usdrig-{os.getpid()}-{next(_ANCHOR_IDS)}{target.suffix}"
    anchored = Sdf.Layer.New(fmt, str(ident))
    anchored.TransferContent(stage.GetRootLayer())
    anchored.subLayerPaths[0] = rel
    return Usd.Stage.Open(anchored)


def write_rig_layer(
    rig: Rig | RigResult,
    input_usd_path: str | os.PathLike[str],
    out_path: str | os.PathLike[str],
    *,
    animation: RigAnimation | None = None,
    source_motion: str | os.PathLike[str] | None = None,
) -> RigLayer:
    """Write the rig of a USD input as a layer over it (see the module docstring).

    The input is never written. The output is saved atomically; its format
    follows the extension (``.usda``, ``.usdc``, ``.usd``).

    Raises
    ------
    OutputError
        Unknown extension or missing folder (checked before any work).
    UsdInputError
        See :func:`rig_layer`.
    """
    target = check_output_path(out_path)
    built = rig_layer(
        rig, input_usd_path, anchor=target, animation=animation, source_motion=source_motion
    )
    path = save_stage(built.stage, target)
    return RigLayer(
        stage=built.stage,
        input_path=built.input_path,
        skel_root_path=built.skel_root_path,
        skeleton_path=built.skeleton_path,
        path=path,
        warnings=built.warnings,
    )
