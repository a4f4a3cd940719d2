"""A rigged model as UsdSkel: a Skeleton and the model's meshes, bound rigidly.

Layout (``<Root>`` from ``root_name`` or the model file's stem)::

    /<Root>                 SkelRoot, default prim, kind = component, UsdrigProvenanceAPI
    /<Root>/Skeleton        Skeleton: joints, bindTransforms, restTransforms
                        (UsdrigSkeletonMappingAPI where the animation names source joints)
    /<Root>/Skeleton/Animation   SkelAnimation, only with a RigAnimation
    /<Root>/Geometry        Scope
    /<Root>/Geometry/<Mesh> one Mesh per source prim of the scene, in prim order

Conventions
-----------
* Every transform on the stage is identity, so skeleton space, mesh space and
  model space (the world space of the input) coincide. Joints carry no rest
  rotation: a joint's bind matrix is the translation to its pivot, its rest
  matrix the translation from its parent's pivot.
* A Mesh holds exactly its prim's triangles, in input order, over a compact
  points array (the points those triangles use, in order of first use). Its
  original path is kept in ``uniform string usdrig:sourcePrim``.
* Binding is rigid (``Rig.component_joint``): a Mesh whose triangles all follow
  one joint gets ``constant`` joint influences (one index, weight 1), the rigid
  path of UsdSkel; otherwise ``vertex`` influences, one joint per point, weight
  1. A point that triangles of two joints share (a limb split out of a
  one-piece part, ``usdrig.rig.limbs``) is written once and follows the one
  of them nearest the root: the seam between a limb and its part stretches
  as the limb turns, where a point written once per joint would open a crack
  in the mesh.
* ``primvars:skel:geomBindTransform`` is not authored: identity is its schema
  fallback and the meshes are authored in skeleton space already.
* Prims without triangles get no Mesh: an empty Mesh has nothing to skin, and
  tools that measure rigs report it as a mesh without faces.
* Large arrays go through ``Vt.*Array.FromNumpy`` after their shapes are
  checked, and all Mesh specs are written through Sdf inside one
  ``Sdf.ChangeBlock`` (OpenUSD's advice for bulk authoring); the per-point work
  is done in numpy over the whole scene at once.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Kind, Sdf, Usd, UsdGeom, UsdSkel, Vt

from usdrig.core.names import unique_identifiers, valid_identifier
from usdrig.io.scene import Scene
from usdrig.motion.animation import RigAnimation
from usdrig.rig.rigged import Rig, joint_depths, rest_translations
from usdrig.usd import schema
from usdrig.usd import skel as usdskel
from usdrig.usd.look import author_materials, mesh_look, texture_files
from usdrig.usd.look_usd import author_usd_materials, usd_mesh_look, usd_texture_files
from usdrig.usd.stage import (
    StageSettings,
    check_output_path,
    create_stage,
    save_stage,
    texture_folder,
)

__all__ = ["mesh_names", "rig_to_stage", "scene_texture_files", "write_rig"]

SOURCE_JOINTS_ATTR = schema.SOURCE_JOINTS  # declared by UsdrigSkeletonMappingAPI
SOURCE_PRIM_ATTR = "usdrig:sourcePrim"

_GLTF_PATH = re.compile(r"^nodes\[(\d+)\](?::(.*?))?(?:/instances\[(\d+)\])?/primitives\[(\d+)\]$")


def mesh_names(paths: tuple[str, ...] | list[str]) -> list[str]:
    """Valid, unique Mesh prim names for source prim paths, stable in order.

    ``nodes[3]:Body/primitives[0]`` -> ``Body_p0``; an unnamed node gives
    ``node3_p0``; an instance adds ``_i7``. A USD path gives its leaf name
    (``/BrainStem/geo/mesh_12`` -> ``mesh_12``), prefixed with its parent's where
    leaves repeat (``node_1_1_primitive_0``). Anything else is sanitised whole.
    """
    base: list[str] = []
    usd_parent: list[str | None] = []
    for p in paths:
        m = _GLTF_PATH.match(p)
        parent = None
        if m:
            node, name, inst, prim = m.groups()
            stem = name or f"node{node}"
            if inst is not None:
                stem = f"{stem}_i{inst}"
            base.append(f"{stem}_p{prim}")
        elif p.startswith("/") and Sdf.Path.IsValidPathString(p):
            sp = Sdf.Path(p)
            base.append(sp.name)
            parent = sp.GetParentPath().name if sp.pathElementCount > 1 else None
        else:
            base.append(p)
        usd_parent.append(parent)
    counts: dict[str, int] = {}
    for b in base:
        counts[b] = counts.get(b, 0) + 1
    named = [
        f"{par}_{b}" if par and counts[b] > 1 else b
        for b, par in zip(base, usd_parent, strict=True)
    ]
    return unique_identifiers([valid_identifier(n, "Mesh") for n in named])


@dataclass(frozen=True)
class _Meshes:
    """Every prim's mesh arrays, concatenated in prim order (structure of arrays)."""

    tri_order: np.ndarray  # (T,) triangle indices grouped by prim, input order within a prim
    tri_start: np.ndarray  # (M + 1,) start of each prim's triangles in tri_order
    indices: np.ndarray  # (T, 3) int32 prim-local point index per corner, rows as tri_order
    vert_point: np.ndarray  # (V,) scene point of each mesh point, prims concatenated
    vert_joint: np.ndarray  # (V,) joint of each mesh point
    vert_start: np.ndarray  # (M + 1,) start of each prim's points in vert_point
    prim_joint: np.ndarray  # (M,) the one joint of a rigid prim, -1 where several


def _mesh_arrays(rig: Rig) -> _Meshes:
    """Split the scene into per-prim compact meshes, without a per-prim numpy pass."""
    scene = rig.model.scene
    m = len(scene.prims.paths)
    tri_prim = scene.tri_prim
    tri_joint = rig.component_joint[rig.model.tri_component]
    # One joint per prim unless its triangles disagree.
    jmin = np.full(m, np.iinfo(np.int64).max)
    jmax = np.full(m, -1)
    np.minimum.at(jmin, tri_prim, tri_joint)
    np.maximum.at(jmax, tri_prim, tri_joint)
    prim_joint = np.where(jmin == jmax, jmax, -1)

    corner_point = scene.triangles.ravel()  # (3T,)
    corner_prim = np.repeat(tri_prim, 3)
    corner_joint = np.repeat(tri_joint, 3)
    order = np.lexsort((corner_point, corner_prim))  # stable: first corner first
    a, b = corner_prim[order], corner_point[order]
    new = np.ones(order.size, bool)
    new[1:] = (a[1:] != a[:-1]) | (b[1:] != b[:-1])
    group_of_sorted = np.cumsum(new) - 1
    corner_group = np.empty(order.size, np.int64)
    corner_group[order] = group_of_sorted
    first_corner = order[new]  # (G,) lowest corner index of each group
    group_prim = corner_prim[first_corner]
    # A point shared by triangles of several joints follows the one nearest
    # the root (then the lowest index): the seam of a split limb stretches.
    depth = joint_depths(rig.joint_parents)
    n_joints = max(int(depth.shape[0]), 1)
    rank_key = depth[corner_joint] * n_joints + corner_joint
    group_key = np.full(first_corner.shape[0], np.iinfo(np.int64).max)
    np.minimum.at(group_key, corner_group, rank_key)
    group_joint = group_key % n_joints
    # Points in order of first use within each prim.
    vorder = np.lexsort((first_corner, group_prim))
    vert_start = np.zeros(m + 1, np.int64)
    np.cumsum(np.bincount(group_prim, minlength=m), out=vert_start[1:])
    rank = np.empty(vorder.size, np.int64)
    rank[vorder] = np.arange(vorder.size)
    local = rank - vert_start[group_prim]  # (G,) prim-local index of each group

    tri_order = np.argsort(tri_prim, kind="stable")
    tri_start = np.zeros(m + 1, np.int64)
    np.cumsum(np.bincount(tri_prim, minlength=m), out=tri_start[1:])
    indices = local[corner_group].reshape(-1, 3)[tri_order].astype(np.int32)
    fc = first_corner[vorder]
    return _Meshes(
        tri_order=tri_order,
        tri_start=tri_start,
        indices=indices,
        vert_point=corner_point[fc],
        vert_joint=group_joint[vorder],
        vert_start=vert_start,
        prim_joint=prim_joint,
    )


def _attr(
    spec: Sdf.PrimSpec,
    name: str,
    type_name: Sdf.ValueTypeName,
    value: object = None,
    *,
    uniform: bool = False,
    custom: bool = False,
    interpolation: str | None = None,
    element_size: int | None = None,
) -> Sdf.AttributeSpec:
    variability = Sdf.VariabilityUniform if uniform else Sdf.VariabilityVarying
    attr = Sdf.AttributeSpec(spec, name, type_name, variability, custom)
    if value is not None:
        attr.default = value
    if interpolation is not None:
        attr.SetInfo(UsdGeom.Tokens.interpolation, interpolation)
    if element_size is not None:
        attr.SetInfo(UsdGeom.Tokens.elementSize, element_size)
    return attr


# Properties whose value differs per Mesh; every other property of a Mesh is
# the same on all of them and comes from a template (see _mesh_template).
_POINTS, _COUNTS, _INDICES, _EXTENT = "points", "faceVertexCounts", "faceVertexIndices", "extent"
_COLOR, _OPACITY = "primvars:displayColor", "primvars:displayOpacity"
_NORMALS = "normals"
_JOINT_INDICES, _JOINT_WEIGHTS = "primvars:skel:jointIndices", "primvars:skel:jointWeights"


def _mesh_template(layer: Sdf.Layer, path: str, skel_path: str, rigid: bool) -> Sdf.Path:
    """A Mesh spec with every property declared and the shared values set.

    Copying it with ``Sdf.CopySpec`` (C++) and setting the per-Mesh values
    writes a Mesh in about half the time of declaring each property from
    Python, which is what a model of thousands of prims spends its time on.
    """
    tn = Sdf.ValueTypeNames
    interp = UsdGeom.Tokens.constant if rigid else UsdGeom.Tokens.vertex
    spec = Sdf.CreatePrimInLayer(layer, path)
    spec.specifier = Sdf.SpecifierDef
    spec.typeName = "Mesh"
    spec.SetInfo("apiSchemas", Sdf.TokenListOp.Create(prependedItems=["SkelBindingAPI"]))
    _attr(spec, SOURCE_PRIM_ATTR, tn.String, uniform=True, custom=True)
    _attr(spec, _POINTS, tn.Point3fArray)
    _attr(spec, _COUNTS, tn.IntArray)
    _attr(spec, _INDICES, tn.IntArray)
    _attr(spec, _EXTENT, tn.Float3Array)
    _attr(spec, "orientation", tn.Token, UsdGeom.Tokens.rightHanded, uniform=True)
    _attr(spec, "subdivisionScheme", tn.Token, UsdGeom.Tokens.none, uniform=True)
    # A polygonal Mesh (scheme "none") needs its shading normals authored.
    _attr(spec, _NORMALS, tn.Normal3fArray, interpolation=UsdGeom.Tokens.vertex)
    _attr(spec, _COLOR, tn.Color3fArray, interpolation=UsdGeom.Tokens.constant)
    _attr(spec, _JOINT_INDICES, tn.IntArray, interpolation=interp, element_size=1)
    weights = Vt.FloatArray([1.0]) if rigid else None
    _attr(spec, _JOINT_WEIGHTS, tn.FloatArray, weights, interpolation=interp, element_size=1)
    rel = Sdf.RelationshipSpec(spec, "skel:skeleton", False)
    rel.targetPathList.explicitItems = [Sdf.Path(skel_path)]
    return spec.path


def _vertex_normals(vert_pos: np.ndarray, arr: _Meshes, tri_prim: np.ndarray) -> np.ndarray:
    """Area-weighted unit normals of the mesh points, all prims at once.

    Parameters
    ----------
    vert_pos : (V, 3) float64
        Mesh points, prims concatenated (``arr.vert_point`` order).
    arr : _Meshes
        The per-prim mesh arrays of those points.
    tri_prim : (T,) int64
        Prim of each scene triangle.

    Returns
    -------
    (V, 3) float32
        Sum of the (area-weighted) normals of the triangles using each point,
        normalised. Points split in the input (a hard edge, a seam) keep apart,
        so flat faces stay flat. A point used only by zero-area triangles gets
        +Y: the validator wants unit normals, and there is no face to shade.
    """
    corners = arr.indices.astype(np.int64) + arr.vert_start[tri_prim[arr.tri_order]][:, None]
    p = vert_pos[corners]  # (T, 3, 3)
    face = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])  # (T, 3), length = 2 x area
    flat = corners.ravel()
    n = np.stack(
        [np.bincount(flat, np.repeat(face[:, k], 3), vert_pos.shape[0]) for k in range(3)], axis=1
    )
    length = np.linalg.norm(n, axis=1, keepdims=True)
    unit = np.divide(n, length, out=np.tile([0.0, 1.0, 0.0], (len(n), 1)), where=length > 0)
    return unit.astype(np.float32)


def _author_meshes(
    layer: Sdf.Layer,
    geom_path: str,
    skel_path: str,
    rig: Rig,
    material_paths: list[Sdf.Path] | None = None,
    usd_material_paths: list[Sdf.Path] | None = None,
) -> None:
    """Write one Mesh spec per prim with triangles under *geom_path* (Sdf only).

    With the scene's look, each Mesh also gets its UV sets, vertex colours and
    material binding (``usdrig.usd.look.mesh_look``) to *material_paths*; with
    a USD input's look, its primvars and bindings
    (``usdrig.usd.look_usd.usd_mesh_look``) to *usd_material_paths*.
    """
    scene = rig.model.scene
    look = scene.look if material_paths is not None else None
    usd_look = scene.usd_look if usd_material_paths is not None else None
    prims = scene.prims
    arr = _mesh_arrays(rig)
    names = mesh_names(prims.paths)
    # Slices of these (V, 3) and (T, 3) arrays are what FromNumpy receives: the
    # shapes are fixed here, so no flat array can be regrouped silently.
    vert_pos = scene.points.astype(np.float32)[arr.vert_point]  # (V, 3) prims concatenated
    vert_joint = arr.vert_joint.astype(np.int32)
    ones = np.ones(vert_pos.shape[0], np.float32)
    vert_nrm = _vertex_normals(scene.points[arr.vert_point], arr, scene.tri_prim)
    # Extents of all prims at once; a prim without points gets no Mesh.
    has = arr.vert_start[1:] > arr.vert_start[:-1]
    lo = np.zeros((len(names), 3), np.float32)
    hi = np.zeros((len(names), 3), np.float32)
    if has.any():
        lo[has] = np.minimum.reduceat(vert_pos, arr.vert_start[:-1][has], axis=0)
        hi[has] = np.maximum.reduceat(vert_pos, arr.vert_start[:-1][has], axis=0)
    rgb = np.asarray(prims.colors[:, :3], np.float32)
    alpha = prims.colors[:, 3]
    tn = Sdf.ValueTypeNames
    templates = Sdf.Layer.CreateAnonymous("usdrig_mesh_templates.usda")
    rigid_t = _mesh_template(templates, "/Rigid", skel_path, rigid=True)
    skinned_t = _mesh_template(templates, "/Skinned", skel_path, rigid=False)
    with Sdf.ChangeBlock():
        geom = Sdf.CreatePrimInLayer(layer, geom_path)
        geom.specifier = Sdf.SpecifierDef
        geom.typeName = "Scope"
        for i, name in enumerate(names):
            t0, t1 = int(arr.tri_start[i]), int(arr.tri_start[i + 1])
            if t1 == t0:
                continue
            v0, v1 = int(arr.vert_start[i]), int(arr.vert_start[i + 1])
            j = int(arr.prim_joint[i])
            path = geom.path.AppendChild(name)
            Sdf.CopySpec(templates, rigid_t if j >= 0 else skinned_t, layer, path)
            pts = np.ascontiguousarray(vert_pos[v0:v1])
            idx = np.ascontiguousarray(arr.indices[t0:t1].ravel())
            values = {
                SOURCE_PRIM_ATTR: prims.paths[i],
                _POINTS: Vt.Vec3fArray.FromNumpy(pts),
                _COUNTS: Vt.IntArray(t1 - t0, 3),
                _INDICES: Vt.IntArray.FromNumpy(idx),
                _EXTENT: Vt.Vec3fArray.FromNumpy(np.stack([lo[i], hi[i]])),
                _COLOR: Vt.Vec3fArray.FromNumpy(rgb[i : i + 1]),
                _NORMALS: Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(vert_nrm[v0:v1])),
            }
            if j >= 0:
                values[_JOINT_INDICES] = Vt.IntArray([j])
            else:
                values[_JOINT_INDICES] = Vt.IntArray.FromNumpy(vert_joint[v0:v1])
                values[_JOINT_WEIGHTS] = Vt.FloatArray.FromNumpy(ones[v0:v1])
            for prop, value in values.items():
                layer.GetAttributeAtPath(path.AppendProperty(prop)).default = value
            if alpha[i] < 1.0:
                opacity = Vt.FloatArray([float(alpha[i])])
                spec = layer.GetPrimAtPath(path)
                _attr(spec, _OPACITY, tn.FloatArray, opacity, interpolation=UsdGeom.Tokens.constant)
            if look is not None:
                mesh_look(
                    layer.GetPrimAtPath(path), look, i, arr.vert_point[v0:v1], material_paths or []
                )
            if usd_look is not None:
                usd_mesh_look(
                    layer.GetPrimAtPath(path),
                    usd_look,
                    i,
                    arr.tri_order[t0:t1],
                    arr.vert_point[v0:v1],
                    usd_material_paths or [],
                )


def rig_to_stage(
    rig: Rig,
    *,
    root_name: str = "",
    animation: RigAnimation | None = None,
    source_motion: str | os.PathLike[str] | None = None,
    texture_folder: str = "textures",
) -> Usd.Stage:
    """Build an in-memory UsdSkel stage of *rig* (layout in the module docstring).

    Parameters
    ----------
    rig : Rig
        Joints (K,) over the components of ``rig.model``; every component is
        bound rigidly to ``rig.component_joint``.
    root_name : str, optional
        SkelRoot prim name; "" derives it from the model file's stem. Made a
        valid identifier.
    animation : RigAnimation, optional
        A clip of the rig's K joints. With it the Skeleton is bound to a
        SkelAnimation sampled at time codes ``0 .. F-1`` and the stage gets
        ``timeCodesPerSecond = framesPerSecond = fps``; without it the stage is
        static, in the rest pose.
    source_motion : path-like, optional
        The motion file the animation came from, recorded (as given) in the
        provenance (``usdrig.usd.schema``) with the model file and rig settings.
    texture_folder : str, optional
        Where, relative to the stage's file, the textures of the scene's look
        are referred to (``usdrig.usd.look.texture_files`` gives their bytes).

    Returns
    -------
    Usd.Stage
        Anonymous in-memory stage; :func:`write_rig` saves it.
    """
    scene = rig.model.scene
    k = rig.n_joints
    if animation is not None and animation.n_joints != k:
        raise ValueError(f"animation has {animation.n_joints} joints, the rig {k}")
    # 1. Stage and its metadata.
    f = animation.n_frames if animation is not None else 0
    settings = StageSettings(
        up_axis=scene.up_axis,
        meters_per_unit=scene.meters_per_unit,
        time_codes_per_second=animation.fps if animation is not None else None,
        start_time_code=0.0 if animation is not None else None,
        end_time_code=float(max(f - 1, 0)) if animation is not None else None,
        comment=f"rig of {Path(scene.file).name}" if scene.file else "",
    )
    name = valid_identifier(root_name or Path(scene.file).stem or "Model", "Model")
    root = f"/{name}"
    stage = create_stage(settings, default_prim=name)
    root_prim = UsdSkel.Root.Define(stage, root).GetPrim()
    Usd.ModelAPI(root_prim).SetKind(Kind.Tokens.component)
    schema.author_provenance(
        stage.GetRootLayer(), root, schema.provenance_of_rig(rig, source_motion)
    )

    # 2. Skeleton: bind pose = the joints' pivots in model space, no rotation.
    joints = usdskel.joint_paths(rig.joint_names, rig.joint_parents)
    rest_t = rest_translations(rig)
    skel_path = f"{root}/Skeleton"
    skel = usdskel.author_skeleton(
        stage,
        skel_path,
        joints,
        usdskel.translation_matrices(rig.joint_positions),
        usdskel.translation_matrices(rest_t),
        list(rig.joint_names),
    )

    # 3. Animation and the joints' sources.
    if animation is not None:
        author_rig_animation(stage, skel, skel_path, joints, animation, rest_t)

    # 4. Materials, then geometry: one Mesh per source prim, bound to the Skeleton.
    material_paths = usd_paths = None
    if scene.look is not None:
        material_paths = author_materials(stage, root, scene.look, texture_folder)
    if scene.usd_look is not None:
        usd_paths = author_usd_materials(stage.GetRootLayer(), root, scene.usd_look, texture_folder)
    _author_meshes(
        stage.GetRootLayer(), f"{root}/Geometry", skel_path, rig, material_paths, usd_paths
    )
    return stage


def scene_texture_files(scene: Scene, folder: str) -> dict[str, bytes] | None:
    """``{stage-relative path: bytes}`` of the textures the scene's look refers to, or None.

    The files :func:`rig_to_stage` refers to in *folder* (its ``texture_folder``):
    ``usdrig.usd.look.texture_files`` for a glTF look,
    ``usdrig.usd.look_usd.usd_texture_files`` for a USD input's.
    """
    if scene.look is not None:
        return texture_files(scene.look, folder)
    if scene.usd_look is not None:
        return usd_texture_files(scene.usd_look, folder)
    return None


def author_rig_animation(
    stage: Usd.Stage,
    skel: UsdSkel.Skeleton,
    skel_path: str,
    joints: list[str],
    animation: RigAnimation,
    rest_t: np.ndarray,
) -> str:
    """Author *animation* as ``<skel_path>/Animation``, bind it, record its source joints.

    ``rest_t`` (K, 3) are the joints' rest translations, the animation's
    default values when it has no frames. Returns the animation's path.
    """
    k = len(joints)
    anim_path = f"{skel_path}/Animation"
    q = animation.rotations / np.linalg.norm(animation.rotations, axis=-1, keepdims=True)
    usdskel.author_animation(
        stage,
        anim_path,
        joints,
        animation.translations,
        q,
        animation.scales,
        np.arange(animation.translations.shape[0], dtype=np.float64),
        rest=(rest_t, usdskel.identity_quaternions(k), np.ones((k, 3))),
    )
    usdskel.bind_animation(skel, anim_path)
    if animation.source_joints:
        schema.author_source_joints(
            stage.GetEditTarget().GetLayer(),
            str(skel_path),
            animation.source_joints,
            animation.facing,
        )
    return anim_path


def write_rig(
    rig: Rig,
    out_path: str | os.PathLike[str],
    *,
    root_name: str = "",
    animation: RigAnimation | None = None,
    source_motion: str | os.PathLike[str] | None = None,
) -> Path:
    """Build the stage of *rig* (see :func:`rig_to_stage`) and save it atomically.

    The format follows the extension: ``.usda`` text, ``.usdc`` and ``.usd``
    binary, ``.usdz`` a package with the textures. Textures of the model's
    look go to ``<stem>_textures/`` beside the stage (or into the package).
    Returns the written path.

    Raises
    ------
    OutputError
        Unknown extension, missing folder, or USD could not write the file.
    """
    target = check_output_path(out_path)  # fail before the work on a bad target
    folder = texture_folder(target)
    stage = rig_to_stage(
        rig,
        root_name=root_name,
        animation=animation,
        source_motion=source_motion,
        texture_folder=folder,
    )
    return save_stage(stage, target, scene_texture_files(rig.model.scene, folder))
