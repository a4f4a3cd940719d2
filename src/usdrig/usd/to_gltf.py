"""A usdrig UsdSkel stage as glTF 2.0: one skin, one animation, the model's materials.

:func:`stage_to_gltf` reads the stage that :func:`usdrig.usd.rig_stage.rig_to_stage`
built (and that ``usdrig.api.rig`` validated) and lays it out as glTF;
:func:`save_gltf` writes it as ``.glb`` (one file, images in the binary chunk)
or ``.gltf`` (JSON, ``OUT.bin`` and the images in ``OUT_textures/``, the folder
the USD writer uses). Geometry, skeleton and clip come from the stage, so the
glTF and the USD output agree by construction; the materials come from the
model's :class:`usdrig.io.look.Look`, which keeps glTF's own meaning (the
UsdPreviewSurface networks are a lossy copy of it: a BLEND material with
opacity 1 reads back as opaque).

Layout (``docs/gltf_output.md`` has the table and the reasons)::

    scene 0: node <Root> (the SkelRoot's name; identity) -> the joint nodes,
             parented as the Skeleton's topology, TRS = restTransforms;
             one node per Mesh prim, each a scene root with the mesh and skin 0
    skin 0:  joints in the Skeleton's joint order, inverseBindMatrices from
             bindTransforms, skeleton = <Root>
    meshes:  one primitive each: POSITION, NORMAL, TEXCOORD_n, COLOR_0,
             JOINTS_0 / WEIGHTS_0, indices; material from the Mesh's binding
    animation 0 (with a SkelAnimation): per joint a translation and a rotation
             channel (and scale where the clip scales), LINEAR, one shared
             input of seconds = time code / timeCodesPerSecond

Axes and units: glTF is Y-up in metres. The stage's data is converted, not
wrapped in a root transform: with ``C = metersPerUnit * R`` (R the rotation
taking the stage's up axis to +Y, the identity for a Y-up stage), points and
translations become ``C p``, rotations ``R q R^-1``, normals ``R n`` and
matrices ``C M C^-1``. A skinned mesh's node transform is ignored by glTF and
a transform above the joints would be baked differently by every importer;
converting the data leaves every node in the glTF frame.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote

import numpy as np
from pxr import Gf, Usd, UsdGeom, UsdShade, UsdSkel

from usdrig.core.files import write_bytes_atomic
from usdrig.core.glb import glb_container
from usdrig.core.version import __version__
from usdrig.errors import OutputError
from usdrig.io.look import Look, Material, TextureRef
from usdrig.usd.look import texture_files, uv_name
from usdrig.usd.stage import (
    GLTF_EXTENSIONS,
    check_output_path,
    save_files,
    texture_folder,
)

__all__ = ["GLTF_EXTENSIONS", "GltfAsset", "encode_glb", "save_gltf", "stage_to_gltf"]

# glTF component types and buffer-view targets.
_FLOAT, _UBYTE, _USHORT, _UINT = 5126, 5121, 5123, 5125
_ARRAY, _ELEMENTS = 34962, 34963
_WRAP = {"repeat": 10497, "clamp": 33071, "mirror": 33648}
_MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}
_MAX_UV_SETS = 8  # TEXCOORD_0 .. TEXCOORD_7 looked for


@dataclass(frozen=True)
class GltfAsset:
    """A glTF document, its binary buffer and the files a ``.gltf`` refers to.

    ``document`` is the JSON object; ``binary`` buffer 0 (padded to 4 bytes);
    ``files`` ``{path relative to the .gltf: bytes}`` of the images when they
    are not embedded (empty for a ``.glb``); ``warnings`` what was left out.
    """

    document: dict
    binary: bytes
    files: dict[str, bytes] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    def json_bytes(self) -> bytes:
        """The document as compact UTF-8 JSON (key order as built, so the same every run)."""
        return json.dumps(self.document, separators=(",", ":"), ensure_ascii=False).encode()


def _up_rotation(stage: Usd.Stage) -> np.ndarray:
    """(3, 3) rotation taking the stage's up axis to glTF's +Y."""
    if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z:
        # (x, y, z) Z-up -> (x, z, -y): +Z goes to +Y, +Y to -Z (right-handed both).
        return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    return np.eye(3)


class _Buffer:
    """Buffer 0 and its views and accessors, appended in order (so deterministic)."""

    def __init__(self) -> None:
        self.data = bytearray()
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def view(self, raw: bytes, target: int | None = None) -> int:
        self.data.extend(b"\0" * (-len(self.data) % 4))
        view = {"buffer": 0, "byteOffset": len(self.data), "byteLength": len(raw)}
        if target is not None:
            view["target"] = target
        self.data.extend(raw)
        self.views.append(view)
        return len(self.views) - 1

    def accessor(
        self,
        array: np.ndarray,
        kind: str,
        component: int,
        *,
        target: int | None = None,
        bounds: bool = False,
    ) -> int:
        dtype = {_FLOAT: "<f4", _UBYTE: "u1", _USHORT: "<u2", _UINT: "<u4"}[component]
        arr = np.ascontiguousarray(array, dtype=dtype)
        count = arr.shape[0]
        acc: dict = {
            "bufferView": self.view(arr.tobytes(), target),
            "componentType": component,
            "count": int(count),
            "type": kind,
        }
        if bounds and count:
            flat = arr.reshape(count, -1)
            acc["min"] = [_number(x) for x in flat.min(axis=0)]
            acc["max"] = [_number(x) for x in flat.max(axis=0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def bytes(self) -> bytes:
        return bytes(self.data) + b"\0" * (-len(self.data) % 4)


def _number(x: object) -> float | int:
    """A JSON number that reads back as exactly the stored value (float32 or integer)."""
    if isinstance(x, (np.integer, int)):
        return int(x)
    return float(x)


def _trs(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(translation, rotation xyzw, scale) of a USD row-vector 4x4 matrix."""
    xf = Gf.Transform(Gf.Matrix4d(matrix.tolist()))
    q = xf.GetRotation().GetQuat()
    return (
        np.array(xf.GetTranslation(), float),
        np.array([*q.GetImaginary(), q.GetReal()], float),
        np.array(xf.GetScale(), float),
    )


def _triangles(counts: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """(T, 3) fan triangulation of a polygon mesh's face-vertex indices."""
    if counts.size and np.all(counts == 3):
        return indices.reshape(-1, 3)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    fans = [
        np.stack([np.full(n - 2, s), s + np.arange(1, n - 1), s + np.arange(2, n)], axis=1)
        for s, n in zip(starts.tolist(), counts.tolist(), strict=True)
        if n >= 3
    ]
    if not fans:
        return np.zeros((0, 3), np.int64)
    return indices[np.concatenate(fans)]


def _smooth_normals(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    p = points[tris]
    face = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n = np.zeros_like(points)
    for k in range(3):
        np.add.at(n, tris[:, k], face)
    return n


def _unit(v: np.ndarray) -> np.ndarray:
    """Rows made unit length in float32 (+Y for a zero row: glTF wants unit normals)."""
    v = np.asarray(v, np.float64)
    length = np.linalg.norm(v, axis=1, keepdims=True)
    out = np.divide(v, length, out=np.tile([0.0, 1.0, 0.0], (len(v), 1)), where=length > 0)
    return out.astype(np.float32)


def _vertex_primvar(prim: Usd.Prim, name: str, n: int, warnings: list[str]) -> np.ndarray | None:
    """A per-point primvar's flattened values, None if absent or not per point."""
    pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar(name)
    if not pv or not pv.HasAuthoredValue():
        return None
    value = pv.ComputeFlattened(Usd.TimeCode.Default())
    if value is None:
        return None
    arr = np.asarray(value, np.float64)
    interp = pv.GetInterpolation()
    if interp == UsdGeom.Tokens.constant:
        return None
    if interp not in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying) or arr.shape[0] != n:
        warnings.append(f"{prim.GetPath()}: primvars:{name} is {interp}, not per point: left out")
        return None
    return arr.reshape(n, -1)


def _material_json(
    mat: Material, texture: dict[tuple[int, str, str], int], ext_used: set[str]
) -> dict:
    """A glTF material of a Look material (``texture``: (image, wrapS, wrapT) -> index)."""

    def info(ref: TextureRef | None, amount_key: str = "") -> dict | None:
        if ref is None:
            return None
        index = texture.get((ref.image, ref.wrap_s, ref.wrap_t))
        if index is None:
            return None  # the image was not found: the factors stand alone
        out: dict = {"index": index}
        if ref.uv_set:
            out["texCoord"] = int(ref.uv_set)
        if amount_key:
            out[amount_key] = float(ref.amount)
        if ref.offset is not None:
            ext_used.add("KHR_texture_transform")
            out["extensions"] = {
                "KHR_texture_transform": {
                    "offset": [float(ref.offset[0]), float(ref.offset[1])],
                    "rotation": float(ref.rotation),
                    "scale": [float(ref.scale[0]), float(ref.scale[1])],
                }
            }
        return out

    pbr: dict = {
        "baseColorFactor": [float(x) for x in mat.base_color],
        "metallicFactor": float(mat.metallic),
        "roughnessFactor": float(mat.roughness),
    }
    for key, ref in (
        ("baseColorTexture", mat.base_color_texture),
        ("metallicRoughnessTexture", mat.metallic_roughness_texture),
    ):
        if (t := info(ref)) is not None:
            pbr[key] = t
    out: dict = {"name": mat.name} if mat.name else {}
    out["pbrMetallicRoughness"] = pbr
    for key, ref, amount in (
        ("normalTexture", mat.normal_texture, "scale"),
        ("occlusionTexture", mat.occlusion_texture, "strength"),
        ("emissiveTexture", mat.emissive_texture, ""),
    ):
        if (t := info(ref, amount)) is not None:
            out[key] = t
    # The Look holds emissiveFactor times KHR_materials_emissive_strength; a
    # factor over 1 is split back into a unit factor and a strength.
    emissive = [float(x) for x in mat.emissive]
    strength = max(emissive)
    if strength > 1.0:
        out["emissiveFactor"] = [x / strength for x in emissive]
        out["extensions"] = {"KHR_materials_emissive_strength": {"emissiveStrength": strength}}
        ext_used.add("KHR_materials_emissive_strength")
    else:
        out["emissiveFactor"] = emissive
    out["alphaMode"] = mat.alpha_mode
    if mat.alpha_mode == "MASK":
        out["alphaCutoff"] = float(mat.alpha_cutoff)
    out["doubleSided"] = bool(mat.double_sided)
    return out


def _surface_constant(shader: UsdShade.Shader, name: str, default: object) -> object:
    inp = shader.GetInput(name)
    if not inp:
        return default
    value = inp.Get()
    return default if value is None else value


def _preview_material(material: UsdShade.Material, color: np.ndarray | None) -> dict:
    """A glTF material of a UsdPreviewSurface's constant inputs (a stage without a Look).

    A diffuseColor wired to a network (a texture this writer does not carry)
    takes the Mesh's display colour *color* (RGBA), which the USD reader
    derived from the material, instead of UsdPreviewSurface's 0.18 grey.
    """
    shader, _, _ = material.ComputeSurfaceSource()
    out: dict = {"name": material.GetPrim().GetName()}
    if not shader or shader.GetShaderId() != "UsdPreviewSurface":
        return out
    diffuse = shader.GetInput("diffuseColor")
    shown = Gf.Vec3f(0.18, 0.18, 0.18)
    if diffuse and diffuse.HasConnectedSource() and color is not None:
        shown = Gf.Vec3f(*(float(x) for x in color[:3]))
    rgb = _surface_constant(shader, "diffuseColor", shown)
    opacity = float(_surface_constant(shader, "opacity", 1.0))
    threshold = float(_surface_constant(shader, "opacityThreshold", 0.0))
    out["pbrMetallicRoughness"] = {
        "baseColorFactor": [*(float(x) for x in rgb), opacity],
        "metallicFactor": float(_surface_constant(shader, "metallic", 0.0)),
        "roughnessFactor": float(_surface_constant(shader, "roughness", 0.5)),
    }
    out["emissiveFactor"] = [
        min(float(x), 1.0) for x in _surface_constant(shader, "emissiveColor", (0, 0, 0))
    ]
    if threshold > 0:
        out["alphaMode"], out["alphaCutoff"] = "MASK", threshold
    elif opacity < 1:
        out["alphaMode"] = "BLEND"
    return out


def stage_to_gltf(
    stage: Usd.Stage,
    look: Look | None = None,
    *,
    embed: bool = True,
    buffer_uri: str | None = None,
    texture_folder: str = "textures",
) -> GltfAsset:
    """Lay out a usdrig rig stage (one SkelRoot, one Skeleton) as a glTF 2.0 asset.

    Parameters
    ----------
    stage : Usd.Stage
        A stage as :func:`usdrig.usd.rig_stage.rig_to_stage` builds it: a
        SkelRoot default prim whose Meshes are bound to one Skeleton,
        optionally animated by a SkelAnimation. Transforms on the prims are
        not read (usdrig authors none: every space is the model's).
    look : Look, optional
        The model's look (``scene.look``): materials (matched to the Meshes
        through their Material prims' ``usdrig:source``) and image bytes.
        Without it, bound UsdPreviewSurface materials give their constant
        factors.
    embed : bool
        True: images in the binary buffer (a ``.glb``). False: images as files
        ``<texture_folder>/imageNN_name.ext`` (the USD writer's names), in
        ``GltfAsset.files``.
    buffer_uri : str, optional
        The buffer's URI (``OUT.bin`` beside a ``.gltf``); None for a ``.glb``.
    texture_folder : str
        The images' folder relative to the ``.gltf`` (only with ``embed=False``).

    Returns
    -------
    GltfAsset

    Raises
    ------
    OutputError
        The stage has no SkelRoot default prim, or not exactly one Skeleton.
    """
    warnings: list[str] = []
    root = stage.GetDefaultPrim()
    if not root or not root.IsA(UsdSkel.Root):
        raise OutputError(
            "glTF output needs a SkelRoot default prim", hint="give a stage usdrig wrote"
        )
    cache = UsdSkel.Cache()
    cache.Populate(UsdSkel.Root(root), Usd.PrimDefaultPredicate)
    bindings = cache.ComputeSkelBindings(UsdSkel.Root(root), Usd.PrimDefaultPredicate)
    if len(bindings) != 1:
        raise OutputError(
            f"glTF output takes one Skeleton, the stage binds {len(bindings)}",
            where=str(root.GetPath()),
        )
    binding = bindings[0]
    skel = binding.GetSkeleton()
    skel_query = cache.GetSkelQuery(skel)
    rot = _up_rotation(stage)
    scale = float(UsdGeom.GetStageMetersPerUnit(stage))
    conv = scale * rot  # points and translations
    conv4 = np.eye(4)
    conv4[:3, :3] = conv
    conv4_inv = np.linalg.inv(conv4)
    buf = _Buffer()

    # 1. Joints: nodes 1..K (node 0 is the root), TRS from the rest transforms.
    joint_tokens = [str(t) for t in skel_query.GetJointOrder()]
    k = len(joint_tokens)
    parents = np.asarray(skel_query.GetTopology().GetParentIndices(), np.int64)
    names_attr = skel.GetJointNamesAttr().Get()
    names = [str(n) for n in names_attr] if names_attr and len(names_attr) == k else []
    names = names or [t.rsplit("/", 1)[-1] for t in joint_tokens]
    rest = np.asarray(skel.GetRestTransformsAttr().Get() or [], np.float64).reshape(-1, 4, 4)
    bind = np.asarray(skel.GetBindTransformsAttr().Get() or [], np.float64).reshape(-1, 4, 4)
    if rest.shape[0] != k or bind.shape[0] != k:
        raise OutputError(
            "the Skeleton's restTransforms and bindTransforms must have one matrix per joint",
            where=str(skel.GetPrim().GetPath()),
        )
    nodes: list[dict] = [{"name": root.GetName(), "children": []}]
    for j in range(k):
        t, q, s = _trs(rest[j])
        node: dict = {"name": names[j]}
        t = conv @ t
        q = np.concatenate([rot @ q[:3], q[3:]])
        if np.any(t != 0):
            node["translation"] = [float(x) for x in t.astype(np.float32)]
        if np.any(q[:3] != 0):
            node["rotation"] = [float(x) for x in _quat32(q[None])[0]]
        s = np.abs(rot) @ s
        if np.any(s != 1):
            node["scale"] = [float(x) for x in s.astype(np.float32)]
        nodes.append(node)
    for j in range(k):
        p = int(parents[j])
        nodes[0 if p < 0 else p + 1].setdefault("children", []).append(j + 1)
    # glTF matrices are column-major for column vectors: a USD (row-vector,
    # row-major) matrix's bytes in order are such a matrix already.
    bind_gltf = conv4 @ np.transpose(bind, (0, 2, 1)) @ conv4_inv
    ibm = np.linalg.inv(bind_gltf)
    ibm[:, 3, :] = (0.0, 0.0, 0.0, 1.0)
    ibm_acc = buf.accessor(np.transpose(ibm, (0, 2, 1)).reshape(k, 16), "MAT4", _FLOAT)
    skin = {
        "name": skel.GetPrim().GetName(),
        "inverseBindMatrices": ibm_acc,
        "joints": list(range(1, k + 1)),
        "skeleton": 0,
    }

    # 2. Materials: the Look's, in its order; images and textures as they use them.
    ext_used: set[str] = set()
    images: list[dict] = []
    textures: list[dict] = []
    samplers: list[dict] = []
    materials: list[dict] = []
    files: dict[str, bytes] = {}
    by_source: dict[str, int] = {}
    if look is not None:
        named = texture_files(look, texture_folder)
        rel_of = {_image_index(p): p for p in named}
        image_of: dict[int, int] = {}
        texture: dict[tuple[int, str, str], int] = {}
        sampler_of: dict[tuple[str, str], int] = {}
        for mat in look.materials:
            for _slot, ref in mat.textures():
                img = look.images[ref.image]
                if img.data is None:
                    continue
                mime = _MIME.get(img.extension.lower())
                if mime is None:
                    warnings.append(
                        f"image {ref.image} is {img.extension}, which core glTF cannot hold: "
                        "left out"
                    )
                    continue
                if ref.image not in image_of:
                    entry: dict = {"name": img.name} if img.name else {}
                    if embed:
                        entry["bufferView"] = buf.view(img.data)
                        entry["mimeType"] = mime
                    else:
                        rel = rel_of[ref.image]
                        files[rel] = named[rel]
                        entry["uri"] = quote(rel)
                    image_of[ref.image] = len(images)
                    images.append(entry)
                wrap = (ref.wrap_s, ref.wrap_t)
                if wrap not in sampler_of:
                    sampler_of[wrap] = len(samplers)
                    samplers.append({"wrapS": _WRAP[wrap[0]], "wrapT": _WRAP[wrap[1]]})
                key = (ref.image, ref.wrap_s, ref.wrap_t)
                if key not in texture:
                    texture[key] = len(textures)
                    textures.append({"sampler": sampler_of[wrap], "source": image_of[ref.image]})
        for i, mat in enumerate(look.materials):
            by_source[mat.where] = i
            materials.append(_material_json(mat, texture, ext_used))
    # (material path, display colour) -> material index
    preview_of: dict[tuple[str, tuple[float, ...] | None], int] = {}
    color_of: dict[tuple[float, ...], int] = {}

    def material_of(prim: Usd.Prim, color: np.ndarray | None) -> int | None:
        bound, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
        if bound:
            source = bound.GetPrim().GetCustomDataByKey("usdrig:source")
            if source in by_source:
                return by_source[source]
            key = (str(bound.GetPath()), None if color is None else tuple(color.tolist()))
            if key not in preview_of:
                preview_of[key] = len(materials)
                materials.append(_preview_material(bound, color))
            return preview_of[key]
        if color is None or np.all(color == 1.0):
            return None  # glTF's default material is white too
        key = tuple(float(x) for x in color)
        if key not in color_of:
            color_of[key] = len(materials)
            materials.append(
                {
                    "name": f"displayColor{len(color_of) - 1}",
                    "pbrMetallicRoughness": {
                        "baseColorFactor": list(key),
                        "metallicFactor": 0.0,
                        "roughnessFactor": 1.0,
                    },
                    "alphaMode": "BLEND" if key[3] < 1.0 else "OPAQUE",
                }
            )
        return color_of[key]

    # 3. Meshes: one node and one single-primitive mesh per Mesh prim, in stage order.
    meshes: list[dict] = []
    mesh_nodes: list[int] = []
    n_uv_used = [
        max((ref.uv_set for _, ref in m.textures()), default=-1) + 1
        for m in (look.materials if look is not None else ())
    ]
    joint_index = {t: j for j, t in enumerate(joint_tokens)}
    for target in binding.GetSkinningTargets():
        prim = target.GetPrim()
        mesh = UsdGeom.Mesh(prim)
        where = str(prim.GetPath())
        points = np.asarray(mesh.GetPointsAttr().Get() or [], np.float64).reshape(-1, 3)
        n = points.shape[0]
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get() or [], np.int64)
        fvi = np.asarray(mesh.GetFaceVertexIndicesAttr().Get() or [], np.int64)
        tris = _triangles(counts, fvi)
        if n == 0 or tris.shape[0] == 0:
            continue
        geom_bind = np.asarray(target.GetGeomBindTransform(), np.float64)
        points = points @ geom_bind[:3, :3] + geom_bind[3, :3]  # skeleton space
        normals = None
        if mesh.GetNormalsInterpolation() in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying):
            value = mesh.GetNormalsAttr().Get()
            if value is not None and len(value) == n:
                normals = np.asarray(value, np.float64) @ np.linalg.inv(geom_bind[:3, :3]).T
        if normals is None:
            normals = _smooth_normals(points, tris)
        # Influences: one joint per point for a rigid bind (weight 1, three empty slots).
        idx, wts = target.ComputeVaryingJointInfluences(n)
        width = target.GetNumInfluencesPerComponent()
        idx = np.asarray(idx, np.int64).reshape(n, width)
        wts = np.asarray(wts, np.float64).reshape(n, width)
        order = target.GetJointOrder()
        if order:
            remap = np.array([joint_index.get(str(t), 0) for t in order], np.int64)
            idx = remap[idx]
        if width > 4:
            top = np.argsort(-wts, axis=1, kind="stable")[:, :4]
            idx = np.take_along_axis(idx, top, 1)
            wts = np.take_along_axis(wts, top, 1)
            warnings.append(f"{where}: {width} influences per point, the 4 largest kept")
            width = 4
        joints4 = np.zeros((n, 4), np.int64)
        weights4 = np.zeros((n, 4), np.float64)
        joints4[:, :width], weights4[:, :width] = idx, wts
        joints4[weights4 == 0] = 0
        total = weights4.sum(axis=1, keepdims=True)
        weights4 = np.divide(weights4, total, out=np.tile([1.0, 0, 0, 0], (n, 1)), where=total > 0)

        attrs = {
            "POSITION": buf.accessor(points @ conv.T, "VEC3", _FLOAT, target=_ARRAY, bounds=True),
            "NORMAL": buf.accessor(_unit(normals @ rot.T), "VEC3", _FLOAT, target=_ARRAY),
        }
        # TEXCOORD_n are numbered from 0 without gaps: a missing set is zeros.
        primvars = UsdGeom.PrimvarsAPI(prim)
        present = [s for s in range(_MAX_UV_SETS) if primvars.HasPrimvar(uv_name(s))]
        uvs = [
            _vertex_primvar(prim, uv_name(s), n, warnings)
            for s in range(max(present, default=-1) + 1)
        ]
        color = None
        dc = primvars.GetPrimvar("displayColor")
        do = primvars.GetPrimvar("displayOpacity")
        rgb = _vertex_primvar(prim, "displayColor", n, warnings)
        if rgb is None and dc and dc.Get() is not None and len(dc.Get()) == 1:
            a = do.Get() if do and do.Get() is not None and len(do.Get()) == 1 else [1.0]
            color = np.array([*dc.Get()[0], a[0]], np.float32)
        ma = material_of(prim, color)
        need = n_uv_used[ma] if (look is not None and ma is not None and ma < len(n_uv_used)) else 0
        while len(uvs) < need:
            uvs.append(None)
        for k_set, uv in enumerate(uvs):
            st = np.zeros((n, 2))
            if uv is not None:
                st[:, 0], st[:, 1] = uv[:, 0], 1.0 - uv[:, 1]  # USD's V runs up, glTF's down
            attrs[f"TEXCOORD_{k_set}"] = buf.accessor(st, "VEC2", _FLOAT, target=_ARRAY)
        if rgb is not None:
            alpha = _vertex_primvar(prim, "displayOpacity", n, warnings)
            if alpha is not None:
                rgba = np.concatenate([rgb[:, :3], alpha[:, :1]], axis=1)
                attrs["COLOR_0"] = buf.accessor(rgba, "VEC4", _FLOAT, target=_ARRAY)
            else:
                attrs["COLOR_0"] = buf.accessor(rgb[:, :3], "VEC3", _FLOAT, target=_ARRAY)
        small = k <= 256
        attrs["JOINTS_0"] = buf.accessor(
            joints4, "VEC4", _UBYTE if small else _USHORT, target=_ARRAY
        )
        attrs["WEIGHTS_0"] = buf.accessor(weights4, "VEC4", _FLOAT, target=_ARRAY)
        if mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded:
            tris = tris[:, ::-1]
        primitive: dict = {
            "attributes": attrs,
            "indices": buf.accessor(
                tris.reshape(-1), "SCALAR", _USHORT if n <= 65535 else _UINT, target=_ELEMENTS
            ),
            "mode": 4,
        }
        if ma is not None:
            primitive["material"] = ma
        meshes.append({"name": prim.GetName(), "primitives": [primitive]})
        nodes.append({"name": prim.GetName(), "mesh": len(meshes) - 1, "skin": 0})
        mesh_nodes.append(len(nodes) - 1)

    bound = {str(t.GetPrim().GetPath()) for t in binding.GetSkinningTargets()}
    for prim in Usd.PrimRange(root):
        if prim.IsA(UsdGeom.Mesh) and str(prim.GetPath()) not in bound:
            warnings.append(f"{prim.GetPath()}: a Mesh not bound to the Skeleton: left out")

    # 4. The clip: one animation, every joint it drives, LINEAR in seconds.
    animations = _animation(stage, skel_query, joint_index, rot, conv, buf, nodes, warnings)

    doc: dict = {"asset": {"version": "2.0", "generator": f"usdrig {__version__}"}}
    if ext_used:
        doc["extensionsUsed"] = sorted(ext_used)
    doc["scene"] = 0
    doc["scenes"] = [{"name": root.GetName(), "nodes": [0, *mesh_nodes]}]
    doc["nodes"] = nodes
    doc["meshes"] = meshes
    doc["skins"] = [skin]
    if animations:
        doc["animations"] = animations
    for key, items in (
        ("materials", materials),
        ("textures", textures),
        ("samplers", samplers),
        ("images", images),
    ):
        if items:
            doc[key] = items
    doc["accessors"] = buf.accessors
    doc["bufferViews"] = buf.views
    binary = buf.bytes()
    buffer: dict = {"byteLength": len(binary)}
    if buffer_uri is not None:
        buffer = {"uri": quote(buffer_uri), **buffer}
    doc["buffers"] = [buffer]
    return GltfAsset(doc, binary, files, tuple(warnings))


_IMAGE_NAME = re.compile(r"image(\d+)")


def _image_index(rel: str) -> int:
    """The image index in a ``texture_files`` name (``<folder>/image07_name.png`` -> 7)."""
    m = _IMAGE_NAME.match(rel.rsplit("/", 1)[-1])
    return int(m.group(1)) if m else -1


def _quat32(q: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions (x, y, z, w) made unit length, in float32 (the validator checks it)."""
    q = np.asarray(q, np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return q.astype(np.float32)


def _animation(
    stage: Usd.Stage,
    skel_query: UsdSkel.SkeletonQuery,
    joint_index: dict[str, int],
    rot: np.ndarray,
    conv: np.ndarray,
    buf: _Buffer,
    nodes: list[dict],
    warnings: list[str],
) -> list[dict]:
    """The SkelAnimation as glTF animations (a list of one, or empty without a clip)."""
    anim_query = skel_query.GetAnimQuery()
    if not anim_query:
        return []
    anim_joints = [str(t) for t in anim_query.GetJointOrder()]
    targets = [joint_index.get(t, -1) for t in anim_joints]
    times = sorted(anim_query.GetJointTransformTimeSamples())
    if not times:  # a clip without frames poses the joints: its defaults become the nodes' TRS
        tr, qr, sc = anim_query.ComputeJointLocalTransformComponents(Usd.TimeCode.Default())
        for a, j in enumerate(targets):
            if j >= 0 and len(tr) == len(targets):
                node = nodes[j + 1]
                node["translation"] = [float(x) for x in (conv @ np.array(tr[a])).astype("f4")]
                q = np.array([*qr[a].GetImaginary(), qr[a].GetReal()])
                q = np.concatenate([rot @ q[:3], q[3:]])
                node["rotation"] = [float(x) for x in _quat32(q[None])[0]]
        return []
    f, n = len(times), len(anim_joints)
    tr = np.empty((f, n, 3))
    qr = np.empty((f, n, 4))
    sc = np.empty((f, n, 3))
    for i, t in enumerate(times):
        ti, ri, si = anim_query.ComputeJointLocalTransformComponents(Usd.TimeCode(t))
        tr[i] = np.asarray(ti, np.float64).reshape(n, 3)
        qr[i] = np.asarray(ri, np.float64).reshape(n, 4)  # GfQuatf is (i, j, k, real) in memory
        sc[i] = np.asarray(si, np.float64).reshape(n, 3)
    tr = tr @ conv.T
    qr = np.concatenate([qr[..., :3] @ rot.T, qr[..., 3:]], axis=-1)
    sc = sc @ np.abs(rot).T
    tcps = stage.GetTimeCodesPerSecond() or 24.0
    seconds = np.asarray(times, np.float64) / tcps
    seconds = seconds.astype(np.float32)
    if np.any(np.diff(seconds) <= 0):
        raise OutputError(
            "the clip's time codes are too close to be distinct in seconds (float32)",
            where=str(anim_query.GetPrim().GetPath()),
        )
    inp = buf.accessor(seconds, "SCALAR", _FLOAT, bounds=True)
    samplers: list[dict] = []
    channels: list[dict] = []
    scaled = bool(np.any(np.abs(sc - 1.0) > 1e-6))
    for a, j in enumerate(targets):
        if j < 0:
            warnings.append(f"the clip's joint {anim_joints[a]} is not in the Skeleton: left out")
            continue
        outputs = [("translation", tr[:, a], "VEC3"), ("rotation", _quat32(qr[:, a]), "VEC4")]
        if scaled:
            outputs.append(("scale", sc[:, a], "VEC3"))
        for path, values, kind in outputs:
            samplers.append(
                {
                    "input": inp,
                    "interpolation": "LINEAR",
                    "output": buf.accessor(values, kind, _FLOAT),
                }
            )
            channels.append({"sampler": len(samplers) - 1, "target": {"node": j + 1, "path": path}})
    name = anim_query.GetPrim().GetName() if anim_query.GetPrim() else "Animation"
    return [{"name": name, "channels": channels, "samplers": samplers}]


def encode_glb(asset: GltfAsset) -> bytes:
    """The GLB container: header, JSON chunk (space-padded), BIN chunk (zero-padded)."""
    return glb_container(asset.json_bytes(), asset.binary)


def save_gltf(
    stage: Usd.Stage, path: str | os.PathLike[str], look: Look | None = None
) -> tuple[Path, tuple[str, ...]]:
    """Write *stage* (and *look*'s materials) as ``.glb`` or ``.gltf`` atomically.

    A ``.glb`` is one file, its images in the binary chunk: what engines and
    web viewers load directly. A ``.gltf`` is written as the glTF "separate"
    layout that Blender's exporter and Khronos's samples use: ``OUT.bin``
    beside it and the images in ``OUT_textures/`` (the USD writer's folder and
    names), so textures stay editable files and nothing is base64-inflated by a
    third as data URIs would be. Every file goes through a temporary file and a
    rename; the ``.gltf`` itself is written last, so a failure leaves an
    existing output's JSON untouched.

    Returns the written path and the conversion's warnings.
    """
    target = check_output_path(path, gltf=True)
    if target.suffix.lower() == ".glb":
        asset = stage_to_gltf(stage, look, embed=True)
        write_bytes_atomic(target, encode_glb(asset))
        return target, asset.warnings
    folder = texture_folder(target)
    asset = stage_to_gltf(
        stage, look, embed=False, buffer_uri=f"{target.stem}.bin", texture_folder=folder
    )
    files = {**asset.files, f"{target.stem}.bin": asset.binary}
    save_files(target, files, lambda: write_bytes_atomic(target, asset.json_bytes()))
    return target, asset.warnings
