"""The look of a glTF file for :mod:`usdrig.io.gltf`: materials, images, UV sets, colours.

Reads, for the prims the geometry pass made, what :class:`usdrig.io.look.Look`
holds: every material of the file (metallic-roughness factors and textures,
normal, occlusion and emissive maps, ``KHR_materials_emissive_strength``,
``KHR_texture_transform``, alpha mode and cutoff, double-sidedness), the
images' bytes (from the GLB binary chunk, a data URI or a file next to the
model, the last through the same confinement as buffers), and per scene point
every ``TEXCOORD_n`` and ``COLOR_0``.

A missing or unreadable image file is a warning: the material keeps its
factors and loses that texture. A malformed material is a
:class:`~usdrig.errors.GltfError` like any other malformed JSON.
"""

from __future__ import annotations

import base64
import binascii
from pathlib import PurePosixPath
from typing import TYPE_CHECKING
from urllib.parse import unquote, unquote_to_bytes

import numpy as np

from usdrig.io.look import Image, Look, Material, TextureRef
from usdrig.io.options import file_size_checked

if TYPE_CHECKING:
    from usdrig.io.gltf_document import _Document

__all__ = ["read_look"]

_WRAP = {10497: "repeat", 33071: "clamp", 33648: "mirror"}
_MIME_EXT = {
    "image/png": ".png",
    "image/jpeg": ".jpg",
    "image/webp": ".webp",
    "image/ktx2": ".ktx2",
    "image/vnd-ms.dds": ".dds",
    "image/avif": ".avif",
}
_MAGIC = ((b"\x89PNG", ".png"), (b"\xff\xd8\xff", ".jpg"), (b"RIFF", ".webp"))
_IMAGE_SOURCES = ("EXT_texture_webp", "KHR_texture_basisu", "EXT_texture_avif", "MSFT_texture_dds")
_MAX_UV_SETS = 8


def _extension_of(mime: str | None, uri: str | None, data: bytes | None) -> str:
    if mime in _MIME_EXT:
        return _MIME_EXT[mime]
    if uri and not uri.startswith("data:"):
        suffix = PurePosixPath(unquote(uri)).suffix.lower()
        if suffix:
            return ".jpg" if suffix == ".jpeg" else suffix
    for magic, ext in _MAGIC:
        if data is not None and data.startswith(magic):
            return ext
    return ".png"


def _image(doc: _Document, i: int) -> Image:
    where = f"images[{i}]"
    image = doc.table("images")[i]
    name = doc.field(image, "name", where, str, "")
    uri = doc.field(image, "uri", where, str, None)
    mime = doc.field(image, "mimeType", where, str, None)
    data: bytes | None = None
    if uri is None:
        if "bufferView" in image:
            view, _ = doc.buffer_view(doc.index(image, "bufferView", where, "bufferViews"))
            data = bytes(view)
        else:
            doc.warnings.append(f"{where}: image has neither uri nor bufferView; texture dropped")
    elif uri.startswith("data:"):
        head, comma, payload = uri.partition(",")
        if mime is None and head[5:]:
            mime = head[5:].split(";")[0]
        try:
            if not comma:
                raise ValueError
            data = (
                base64.b64decode(payload, validate=True)
                if head.endswith(";base64")
                else unquote_to_bytes(payload)
            )
        except (binascii.Error, ValueError):
            doc.warnings.append(f"{where}: malformed data URI; texture dropped")
    elif "://" in uri:
        doc.warnings.append(f"{where}: remote image {uri!r} is not fetched; texture dropped")
    else:
        name = name or PurePosixPath(unquote(uri)).stem
        file = doc.local_file(uri, f"{where}.uri", "image")  # confinement first
        try:
            data = file_size_checked(file, doc.read_options, where).read_bytes()
        except FileNotFoundError:
            pass  # the geometry pass has warned (check_images)
        except OSError as e:
            doc.warnings.append(
                f"{where}: cannot read texture file {uri!r} ({e.strerror or e}); "
                "the material keeps its factors"
            )
    return Image(name=name, extension=_extension_of(mime, uri, data), data=data)


def _texture(doc: _Document, mat: dict, key: str, where: str, amount_key: str = "") -> TextureRef:
    info = doc.field(mat, key, where, dict)
    tw = f"{where}.{key}"
    t = doc.index(info, "index", tw, "textures")
    texture = doc.table("textures")[t]
    ttw = f"textures[{t}]"
    source = doc.field(texture, "source", ttw, int, None)
    if source is None:
        for ext_name in _IMAGE_SOURCES:
            ext = doc.extensions(texture, ttw).get(ext_name)
            if isinstance(ext, dict) and "source" in ext:
                source = doc.field(ext, "source", f"{ttw}.extensions.{ext_name}", int)
                break
    if source is None:
        raise doc.error("texture has no image source", ttw)
    image = doc.index_value(source, f"{ttw}.source", "images")
    wrap_s = wrap_t = "repeat"
    if "sampler" in texture:
        s = doc.index(texture, "sampler", ttw, "samplers")
        sampler = doc.table("samplers")[s]
        wrap_s = _WRAP.get(doc.field(sampler, "wrapS", f"samplers[{s}]", int, 10497), "repeat")
        wrap_t = _WRAP.get(doc.field(sampler, "wrapT", f"samplers[{s}]", int, 10497), "repeat")
    uv_set = doc.field(info, "texCoord", tw, int, 0)
    offset, rotation, scale = None, 0.0, (1.0, 1.0)
    xf = doc.extensions(info, tw).get("KHR_texture_transform")
    if isinstance(xf, dict):
        xw = f"{tw}.extensions.KHR_texture_transform"
        offset = tuple(float(v) for v in doc.numbers(xf, "offset", xw, 2, (0.0, 0.0)))
        rotation = float(doc.numbers({"r": [xf.get("rotation", 0.0)]}, "r", xw, 1, (0.0,))[0])
        scale = tuple(float(v) for v in doc.numbers(xf, "scale", xw, 2, (1.0, 1.0)))
        uv_set = doc.field(xf, "texCoord", xw, int, uv_set)
    amount = 1.0
    if amount_key:
        amount = float(doc.numbers({"a": [info.get(amount_key, 1.0)]}, "a", tw, 1, (1.0,))[0])
    return TextureRef(
        image=image,
        uv_set=uv_set,
        wrap_s=wrap_s,
        wrap_t=wrap_t,
        offset=offset,  # type: ignore[arg-type]
        rotation=rotation,
        scale=scale,  # type: ignore[arg-type]
        amount=amount,
    )


def _material(doc: _Document, i: int) -> Material:
    mw = f"materials[{i}]"
    mat = doc.table("materials")[i]
    pbr = doc.field(mat, "pbrMetallicRoughness", mw, dict, {})
    pw = f"{mw}.pbrMetallicRoughness"

    def tex(obj: dict, key: str, where: str, amount_key: str = "") -> TextureRef | None:
        return _texture(doc, obj, key, where, amount_key) if key in obj else None

    def scalar(obj: dict, key: str, where: str, default: float) -> float:
        return float(
            doc.numbers({key: [obj[key]]} if key in obj else {}, key, where, 1, [default])[0]
        )

    emissive = doc.numbers(mat, "emissiveFactor", mw, 3, (0.0, 0.0, 0.0))
    strength = doc.extensions(mat, mw).get("KHR_materials_emissive_strength")
    if isinstance(strength, dict):
        emissive = emissive * scalar(strength, "emissiveStrength", mw, 1.0)
    mode = doc.field(mat, "alphaMode", mw, str, "OPAQUE")
    if mode not in ("OPAQUE", "MASK", "BLEND"):
        raise doc.error(f"unknown alphaMode {mode!r}", mw, hint="use OPAQUE, MASK or BLEND")
    return Material(
        name=doc.field(mat, "name", mw, str, ""),
        where=mw,
        base_color=tuple(  # type: ignore[arg-type]
            float(v) for v in doc.numbers(pbr, "baseColorFactor", pw, 4, (1.0, 1.0, 1.0, 1.0))
        ),
        base_color_texture=tex(pbr, "baseColorTexture", pw),
        metallic=scalar(pbr, "metallicFactor", pw, 1.0),
        roughness=scalar(pbr, "roughnessFactor", pw, 1.0),
        metallic_roughness_texture=tex(pbr, "metallicRoughnessTexture", pw),
        normal_texture=tex(mat, "normalTexture", mw, "scale"),
        occlusion_texture=tex(mat, "occlusionTexture", mw, "strength"),
        emissive=tuple(float(v) for v in emissive),  # type: ignore[arg-type]
        emissive_texture=tex(mat, "emissiveTexture", mw),
        alpha_mode=mode,
        alpha_cutoff=scalar(mat, "alphaCutoff", mw, 0.5),
        double_sided=bool(doc.field(mat, "doubleSided", mw, bool, False)),
    )


def _attribute(doc: _Document, prim: dict, name: str, where: str, width: tuple[int, ...]):
    attrs = doc.field(prim, "attributes", where, dict)
    if name not in attrs:
        return None
    a = doc.index(attrs, name, f"{where}.attributes", "accessors")
    values = doc.accessor(a)
    if values.shape[1] not in width:
        raise doc.error(f"{name} accessor has {values.shape[1]} components", f"{where}.attributes")
    return values.astype(np.float32)


def read_look(
    doc: _Document,
    prim_sources: list[tuple[int, int, int, int, int]],
    n_points: int,
) -> Look:
    """The :class:`Look` of the prims read.

    Parameters
    ----------
    doc : the read's document (a ``usdrig.io.gltf._Reader``)
    prim_sources : per prim, ``(mesh, primitive, material or -1, first point, point count)``
    n_points : the scene's point count
    """
    materials = tuple(_material(doc, i) for i in range(len(doc.table("materials"))))
    used = sorted({t.image for m in materials for _, t in m.textures()})
    images = [Image(name="", extension=".png")] * len(doc.table("images"))
    for i in used:
        images[i] = _image(doc, i)
    m = len(prim_sources)
    uvs: list[np.ndarray] = []
    prim_uv = np.zeros((m, _MAX_UV_SETS), bool)
    colors: np.ndarray | None = None
    prim_color = np.zeros(m, bool)
    meshes = doc.table("meshes")
    for p, (mesh, k, _mat, start, count) in enumerate(prim_sources):
        prim = meshes[mesh]["primitives"][k]
        where = f"meshes[{mesh}].primitives[{k}]"
        if "KHR_draco_mesh_compression" in doc.extensions(prim, where):
            continue  # the decoder gives positions only
        for s in range(_MAX_UV_SETS):
            uv = _attribute(doc, prim, f"TEXCOORD_{s}", where, (2,))
            if uv is None:
                break
            if uv.shape[0] != count:
                raise doc.error(
                    f"TEXCOORD_{s} count {uv.shape[0]} != POSITION count {count}", where
                )
            while len(uvs) <= s:
                uvs.append(np.zeros((n_points, 2), np.float32))
            uvs[s][start : start + count] = uv
            prim_uv[p, s] = True
        color = _attribute(doc, prim, "COLOR_0", where, (3, 4))
        if color is not None:
            if color.shape[0] != count:
                raise doc.error(f"COLOR_0 count {color.shape[0]} != POSITION count {count}", where)
            if colors is None:
                colors = np.ones((n_points, 4), np.float32)
            colors[start : start + count, : color.shape[1]] = color
            prim_color[p] = True
    return Look(
        materials=materials,
        images=tuple(images),
        prim_material=np.array([s[2] for s in prim_sources], np.int64).reshape(m),
        uvs=tuple(uvs),
        prim_uv=prim_uv[:, : len(uvs)],
        colors=colors,
        prim_color=prim_color if colors is not None else None,
    )
