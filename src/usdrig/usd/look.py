"""The look of the model on the rig stage: UsdPreviewSurface materials, UVs, textures.

:func:`author_materials` turns every :class:`usdrig.io.look.Material` into a
``Material`` prim under ``/<Root>/Looks`` holding one ``UsdPreviewSurface``,
one ``UsdUVTexture`` per texture, one ``UsdPrimvarReader_float2`` per UV set
the textures use (``st``, ``st1``, ...), and a ``UsdTransform2d`` where a
texture has ``KHR_texture_transform``. :func:`mesh_look` gives a Mesh's
primvars (UVs with V flipped, vertex colours), its binding and
double-sidedness; :func:`texture_files` the image bytes under their
stage-relative names, which ``usdrig.usd.stage.save_stage`` writes next to
the output or into the ``.usdz``.

The mapping follows the glTF 2.0 and UsdPreviewSurface specifications (and
what Blender's and NVIDIA's converters do); ``docs/materials.md`` has the
table and the reasons.
"""

from __future__ import annotations

import math

import numpy as np
from pxr import Gf, Sdf, Usd, UsdShade, Vt

from usdrig.core.names import unique_identifiers, valid_identifier
from usdrig.io.look import Look, Material, TextureRef

__all__ = ["author_materials", "material_names", "mesh_look", "texture_files", "uv_name"]

_SRGB = {"baseColor", "emissive"}  # colour data; the others are raw values


def uv_name(k: int) -> str:
    """The primvar of UV set *k*: ``st``, ``st1``, ``st2``..."""
    return "st" if k == 0 else f"st{k}"


def material_names(look: Look) -> list[str]:
    """Valid, unique prim names of the materials, from their glTF names."""
    return unique_identifiers(
        [
            valid_identifier(m.name or f"material{i}", "Material")
            for i, m in enumerate(look.materials)
        ]
    )


def texture_files(look: Look, folder: str) -> dict[str, bytes]:
    """``{stage-relative path: bytes}`` of every image some material uses and that was found.

    Names are ``<folder>/image<index>_<name><ext>``: deterministic, unique (the
    index), readable (the name).
    """
    out: dict[str, bytes] = {}
    used = sorted({t.image for m in look.materials for _, t in m.textures()})
    for i in used:
        image = look.images[i]
        if image.data is None:
            continue
        stem = valid_identifier(image.name, "") if image.name else ""
        out[_image_path(i, stem, image.extension, folder)] = image.data
    return out


def _image_path(i: int, stem: str, ext: str, folder: str) -> str:
    return f"{folder}/image{i:02d}_{stem}{ext}" if stem else f"{folder}/image{i:02d}{ext}"


def _image_paths(look: Look, folder: str) -> dict[int, str]:
    paths = {}
    for i, image in enumerate(look.images):
        if image.data is not None:
            stem = valid_identifier(image.name, "") if image.name else ""
            paths[i] = "./" + _image_path(i, stem, image.extension, folder)
    return paths


def _transform(ref: TextureRef) -> tuple[Gf.Vec2f, float, Gf.Vec2f] | None:
    """UsdTransform2d (scale, rotation in degrees, translation) of a glTF texture transform.

    glTF transforms (u, v) with V down: uv' = T R S uv. In USD's st = (u, 1 - v)
    that is st' = S st rotated by +rotation, then translated by
    (tx + sy sin r, 1 - ty - sy cos r).
    """
    if ref.offset is None:
        return None
    (tx, ty), r, (sx, sy) = ref.offset, ref.rotation, ref.scale
    translation = Gf.Vec2f(tx + sy * math.sin(r), 1.0 - ty - sy * math.cos(r))
    return Gf.Vec2f(sx, sy), math.degrees(r), translation


def _shader(stage: Usd.Stage, path: Sdf.Path, ident: str) -> UsdShade.Shader:
    shader = UsdShade.Shader.Define(stage, path)
    shader.CreateIdAttr(ident)
    return shader


def _author_material(
    stage: Usd.Stage, path: Sdf.Path, mat: Material, images: dict[int, str]
) -> None:
    tn = Sdf.ValueTypeNames
    material = UsdShade.Material.Define(stage, path)
    material.GetPrim().SetCustomDataByKey("usdrig:source", mat.where)
    if mat.name:
        material.GetPrim().SetDisplayName(mat.name)
    surface = _shader(stage, path.AppendChild("PreviewSurface"), "UsdPreviewSurface")
    material.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    inp = surface.CreateInput
    inp("useSpecularWorkflow", tn.Int).Set(0)
    r, g, b, a = mat.base_color
    blended = mat.alpha_mode != "OPAQUE"
    inp("diffuseColor", tn.Color3f).Set(Gf.Vec3f(r, g, b))
    inp("opacity", tn.Float).Set(float(a) if blended else 1.0)
    if mat.alpha_mode == "MASK":
        inp("opacityThreshold", tn.Float).Set(float(mat.alpha_cutoff))
    inp("metallic", tn.Float).Set(float(mat.metallic))
    inp("roughness", tn.Float).Set(float(mat.roughness))
    inp("emissiveColor", tn.Color3f).Set(Gf.Vec3f(*mat.emissive))

    readers: dict[int, UsdShade.Shader] = {}

    def reader(k: int) -> UsdShade.Shader:
        if k not in readers:
            rd = _shader(
                stage, path.AppendChild(f"Primvar_{uv_name(k)}"), "UsdPrimvarReader_float2"
            )
            rd.CreateInput("varname", tn.String).Set(uv_name(k))
            rd.CreateOutput("result", tn.Float2)
            readers[k] = rd
        return readers[k]

    for slot, ref in mat.textures():
        if ref.image not in images:
            continue  # the image was not found: the factors stand alone
        tex = _shader(stage, path.AppendChild(f"{slot}Texture"), "UsdUVTexture")
        tex.CreateInput("file", tn.Asset).Set(Sdf.AssetPath(images[ref.image]))
        tex.CreateInput("sourceColorSpace", tn.Token).Set("sRGB" if slot in _SRGB else "raw")
        tex.CreateInput("wrapS", tn.Token).Set(ref.wrap_s)
        tex.CreateInput("wrapT", tn.Token).Set(ref.wrap_t)
        source = reader(ref.uv_set)
        xf = _transform(ref)
        if xf is not None:
            t2 = _shader(stage, path.AppendChild(f"{slot}Transform"), "UsdTransform2d")
            t2.CreateInput("in", tn.Float2).ConnectToSource(source.ConnectableAPI(), "result")
            t2.CreateInput("scale", tn.Float2).Set(xf[0])
            t2.CreateInput("rotation", tn.Float).Set(float(xf[1]))
            t2.CreateInput("translation", tn.Float2).Set(xf[2])
            t2.CreateOutput("result", tn.Float2)
            source = t2
        tex.CreateInput("st", tn.Float2).ConnectToSource(source.ConnectableAPI(), "result")
        api = tex.ConnectableAPI()
        if slot == "baseColor":
            tex.CreateInput("scale", tn.Float4).Set(Gf.Vec4f(r, g, b, a))
            tex.CreateOutput("rgb", tn.Float3)
            surface.GetInput("diffuseColor").ConnectToSource(api, "rgb")
            if blended:
                tex.CreateOutput("a", tn.Float)
                surface.GetInput("opacity").ConnectToSource(api, "a")
        elif slot == "metallicRoughness":
            # glTF packs roughness in G and metallic in B.
            tex.CreateInput("scale", tn.Float4).Set(Gf.Vec4f(1, mat.roughness, mat.metallic, 1))
            tex.CreateOutput("g", tn.Float)
            tex.CreateOutput("b", tn.Float)
            surface.GetInput("roughness").ConnectToSource(api, "g")
            surface.GetInput("metallic").ConnectToSource(api, "b")
        elif slot == "normal":
            s = float(ref.amount)
            tex.CreateInput("scale", tn.Float4).Set(Gf.Vec4f(2 * s, 2 * s, 2, 1))
            tex.CreateInput("bias", tn.Float4).Set(Gf.Vec4f(-s, -s, -1, 0))
            tex.CreateOutput("rgb", tn.Float3)
            inp("normal", tn.Normal3f).ConnectToSource(api, "rgb")
        elif slot == "occlusion":
            s = float(ref.amount)
            tex.CreateInput("scale", tn.Float4).Set(Gf.Vec4f(s, s, s, 1))
            tex.CreateInput("bias", tn.Float4).Set(Gf.Vec4f(1 - s, 1 - s, 1 - s, 0))
            tex.CreateOutput("r", tn.Float)
            inp("occlusion", tn.Float).ConnectToSource(api, "r")
        else:  # emissive
            tex.CreateInput("scale", tn.Float4).Set(Gf.Vec4f(*mat.emissive, 1))
            tex.CreateOutput("rgb", tn.Float3)
            surface.GetInput("emissiveColor").ConnectToSource(api, "rgb")


def author_materials(stage: Usd.Stage, root: str, look: Look, folder: str) -> list[Sdf.Path]:
    """Define every material under ``<root>/Looks``; return their paths, by material index."""
    if not look.materials:
        return []
    looks = Sdf.Path(root).AppendChild("Looks")
    stage.DefinePrim(looks, "Scope")
    images = _image_paths(look, folder)
    paths = [looks.AppendChild(n) for n in material_names(look)]
    for mat, path in zip(look.materials, paths, strict=True):
        _author_material(stage, path, mat, images)
    return paths


def mesh_look(
    spec: Sdf.PrimSpec,
    look: Look,
    prim: int,
    vert_point: np.ndarray,
    material_paths: list[Sdf.Path],
) -> None:
    """Author prim *prim*'s UV sets, vertex colours, binding and sidedness on its Mesh spec.

    *vert_point* (V,) are the scene points of the Mesh's points, in order.
    """
    tn = Sdf.ValueTypeNames
    for k, uv in enumerate(look.uvs):
        if not look.prim_uv[prim, k]:
            continue
        st = uv[vert_point].astype(np.float32)
        st[:, 1] = 1.0 - st[:, 1]  # glTF's V runs down the image, USD's up
        attr = Sdf.AttributeSpec(spec, f"primvars:{uv_name(k)}", tn.TexCoord2fArray)
        attr.default = Vt.Vec2fArray.FromNumpy(np.ascontiguousarray(st))
        attr.SetInfo("interpolation", "vertex")
    if look.colors is not None and look.prim_color[prim]:
        rgba = look.colors[vert_point]
        color = spec.attributes["primvars:displayColor"]
        color.default = Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(rgba[:, :3]))
        color.SetInfo("interpolation", "vertex")
        attr = spec.attributes.get("primvars:displayOpacity")
        if attr is None:
            attr = Sdf.AttributeSpec(spec, "primvars:displayOpacity", tn.FloatArray)
        attr.default = Vt.FloatArray.FromNumpy(np.ascontiguousarray(rgba[:, 3]))
        attr.SetInfo("interpolation", "vertex")
    m = int(look.prim_material[prim])
    if m < 0 or m >= len(material_paths):
        return
    schemas = ["SkelBindingAPI", "MaterialBindingAPI"]
    spec.SetInfo("apiSchemas", Sdf.TokenListOp.Create(prependedItems=schemas))
    rel = Sdf.RelationshipSpec(spec, "material:binding", False)
    rel.targetPathList.explicitItems = [material_paths[m]]
    if look.materials[m].double_sided:
        sided = Sdf.AttributeSpec(spec, "doubleSided", tn.Bool, Sdf.VariabilityUniform)
        sided.default = True
