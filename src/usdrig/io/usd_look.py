"""The look of a USD input for :mod:`usdrig.io.usd`: each prim's material name and
display colour (from its bound material's UsdPreviewSurface constants or its
``primvars:displayColor``), warnings for texture files that are missing, and
(:func:`read_usd_look`) the bound Material networks themselves, copied whole,
with the binding of every triangle and the primvars the networks read.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import PurePosixPath

import numpy as np
from pxr import Ar, Sdf, Usd, UsdGeom, UsdShade

from usdrig.core.names import unique_identifiers, valid_identifier
from usdrig.core.paths import inside
from usdrig.io.look import UsdLook, UsdPrimvar, UsdTexture
from usdrig.io.usd_mesh import _Part
from usdrig.io.usd_open import _DEFAULT

__all__ = ["display_colors", "read_usd_look"]

_WHITE = (1.0, 1.0, 1.0)  # the display colour of a prim without material or colour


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


def display_colors(prims: list[Usd.Prim]) -> np.ndarray:
    """(M, 3) the colour a renderer shows each prim in, as the reader gives it.

    The bound UsdPreviewSurface's constant ``diffuseColor``, else the first
    ``primvars:displayColor``, else white (rule 5 of :mod:`usdrig.io.usd`).
    """
    return _materials_and_colors(prims)[1][:, :3]


# --------------------------------------------------------------------------
# The networks themselves (the full output keeps them)

_PURPOSES = (UsdShade.Tokens.full, UsdShade.Tokens.preview)
# Shader inputs that name the primvar a reader node reads: UsdPrimvarReader_*
# (varname) and MaterialX's geompropvalue (geomprop).
_VARNAME_INPUTS = ("inputs:varname", "inputs:geomprop")
_ASSET_TYPES = (Sdf.ValueTypeNames.Asset, Sdf.ValueTypeNames.AssetArray)
_CONNECTION_HOPS = 16  # a varname connected through interface inputs, followed this far


def read_usd_look(
    stage: Usd.Stage,
    prims: list[Usd.Prim],
    parts: list[_Part],
    confine: Sequence[str] = (),
) -> UsdLook | None:
    """The bound Material networks of *prims*, the binding of each triangle, their primvars.

    Parameters
    ----------
    stage : Usd.Stage
        The composed input.
    prims, parts : list
        The Mesh prims read and their triangles, in Scene prim order (the
        Scene's points and triangles are the parts concatenated).
    confine : sequence of str
        Folders every texture read must lie in (``ReadOptions.confine``); a
        texture elsewhere is not read, with a warning.

    Returns
    -------
    UsdLook or None
        None when no triangle is bound to a material.
    """
    paths: dict[str, int] = {}  # material path -> index, in order of first use
    prim_mats: list[np.ndarray] = []
    bound = [
        UsdShade.MaterialBindingAPI.ComputeBoundMaterials(prims, purpose)[0]
        for purpose in _PURPOSES
    ]

    def index(material: UsdShade.Material) -> int:
        if not material:
            return -1
        return paths.setdefault(str(material.GetPath()), len(paths))

    for i, (prim, part) in enumerate(zip(prims, parts, strict=True)):
        face_mat = np.empty((part.n_faces, 2), np.int64)
        face_mat[:] = [index(bound[0][i]), index(bound[1][i])]
        taken = np.zeros(part.n_faces, bool)  # a face in two subsets keeps the first
        for subset in UsdShade.MaterialBindingAPI(prim).GetMaterialBindSubsets():
            if subset.GetElementTypeAttr().Get(_DEFAULT) != UsdGeom.Tokens.face:
                continue
            faces = np.asarray(subset.GetIndicesAttr().Get(_DEFAULT) or [], np.int64)
            faces = faces[(faces >= 0) & (faces < part.n_faces)]
            faces = faces[~taken[faces]]
            taken[faces] = True
            api = UsdShade.MaterialBindingAPI(subset.GetPrim())
            face_mat[faces] = [index(api.ComputeBoundMaterial(p)[0]) for p in _PURPOSES]
        prim_mats.append(face_mat[part.face])
    if not paths:
        return None
    tri_material = np.concatenate(prim_mats) if prim_mats else np.zeros((0, 2), np.int64)

    warnings: list[str] = []
    sources = tuple(paths)
    names = tuple(
        unique_identifiers([valid_identifier(Sdf.Path(p).name, "Material") for p in sources])
    )
    layer = _copy_networks(stage, sources, names, warnings)
    textures = _textures(layer, confine, warnings)
    primvars = _primvars(prims, parts, _varnames(layer), warnings)
    sided = np.array(
        [bool(UsdGeom.Mesh(p).GetDoubleSidedAttr().Get(_DEFAULT)) for p in prims], dtype=bool
    )
    return UsdLook(
        layer=layer.ExportToString(),
        names=names,
        sources=sources,
        tri_material=tri_material,
        primvars=primvars,
        textures=textures,
        double_sided=sided,
        warnings=tuple(warnings),
    )


def _copy_networks(
    stage: Usd.Stage, sources: tuple[str, ...], names: tuple[str, ...], warnings: list[str]
) -> Sdf.Layer:
    """A layer with each Material of *sources*, flattened, at ``/Looks/<name>``.

    The stage is opened again masked to the Materials and flattened, which
    resolves their composition (references to a material library,
    inherits, variants) into plain specs with asset paths anchored to the
    layers that authored them; ``Sdf.CopySpec`` then moves each network and
    remaps the connections inside it to its new path.
    """
    mask = Usd.StagePopulationMask([Sdf.Path(p) for p in sources])
    masked = Usd.Stage.OpenMasked(
        stage.GetRootLayer(),
        stage.GetSessionLayer(),
        stage.GetPathResolverContext(),
        mask,
        Usd.Stage.LoadAll,
    )
    flat = masked.Flatten(False)
    out = Sdf.Layer.CreateAnonymous("usdrig_looks.usda")
    looks = Sdf.CreatePrimInLayer(out, "/Looks")
    looks.specifier = Sdf.SpecifierDef
    looks.typeName = "Scope"
    dangling: list[str] = []
    for source, name in zip(sources, names, strict=True):
        src = _flat_path(flat, masked.GetPrimAtPath(source))
        dst = looks.path.AppendChild(name)
        if src is None or not flat.GetPrimAtPath(src) or not Sdf.CopySpec(flat, src, out, dst):
            warnings.append(f"the Material <{source}> could not be copied; its meshes keep none")
            Sdf.CreatePrimInLayer(out, dst).specifier = Sdf.SpecifierDef
            out.GetPrimAtPath(dst).typeName = "Material"
        spec = out.GetPrimAtPath(dst)
        spec.specifier = Sdf.SpecifierDef
        if spec.HasInfo("instanceable"):
            spec.ClearInfo("instanceable")
        data = dict(spec.customData)
        # The key path usdrig:source, as UsdObject.SetCustomDataByKey nests it.
        data["usdrig"] = {**dict(data.get("usdrig", {})), "source": source}
        spec.customData = data
        dangling.extend(_drop_outside_links(spec, dst))
    if dangling:
        warnings.append(
            f"{len(dangling)} connections or targets of the copied Materials lead outside them "
            f"and were left out (first: {dangling[0]})"
        )
    return out


def _flat_path(flat: Sdf.Layer, prim: Usd.Prim) -> Sdf.Path | None:
    """Where *prim* is in the flattened layer; an instance proxy is in its prototype."""
    if not prim:
        return None
    if not prim.IsInstanceProxy():
        return prim.GetPath()
    inst = prim.GetParent()
    while inst and not inst.IsInstance():
        inst = inst.GetParent()
    inst_path = _flat_path(flat, inst)
    spec = flat.GetPrimAtPath(inst_path) if inst_path is not None else None
    if spec is None:
        return None
    refs = spec.referenceList
    items = list(refs.explicitItems) + list(refs.prependedItems) + list(refs.appendedItems)
    internal = [r.primPath for r in items if not r.assetPath and not r.primPath.isEmpty]
    if not internal:
        return None
    return prim.GetPath().ReplacePrefix(inst.GetPath(), internal[0])


def _specs(spec: Sdf.PrimSpec) -> list[Sdf.PrimSpec]:
    """*spec* and its descendants, in namespace order."""
    out = [spec]
    for child in spec.nameChildren:
        out.extend(_specs(child))
    return out


def _drop_outside_links(spec: Sdf.PrimSpec, root: Sdf.Path) -> list[str]:
    """Remove connections and relationship targets that leave *root*; return them."""
    dropped: list[str] = []
    for prim in _specs(spec):
        for name in sorted(prim.properties.keys()):
            prop = prim.properties[name]
            if isinstance(prop, Sdf.AttributeSpec):
                links = prop.connectionPathList
            else:
                links = prop.targetPathList
            items = list(links.GetAddedOrExplicitItems())
            outside = [p for p in items if not p.HasPrefix(root)]
            if not outside:
                continue
            dropped.extend(f"<{prop.path}> -> <{p}>" for p in outside)
            links.ClearEditsAndMakeExplicit()
            links.explicitItems = [p for p in items if p.HasPrefix(root)]
    return dropped


def _asset_values(attr: Sdf.AttributeSpec) -> list[Sdf.AssetPath]:
    values = [attr.default] if attr.HasDefaultValue() else []
    layer = attr.layer
    values += [
        layer.QueryTimeSample(attr.path, t) for t in sorted(layer.ListTimeSamplesForPath(attr.path))
    ]
    out: list[Sdf.AssetPath] = []
    for v in values:
        if isinstance(v, Sdf.AssetPath):
            out.append(v)
        elif v is not None:
            out.extend(a for a in v if isinstance(a, Sdf.AssetPath))
    return out


def asset_attributes(layer: Sdf.Layer) -> list[Sdf.AttributeSpec]:
    """Every asset-valued attribute spec of *layer*, in namespace then name order."""
    out: list[Sdf.AttributeSpec] = []
    for root in layer.rootPrims:
        for prim in _specs(root):
            for name in sorted(prim.attributes.keys()):
                attr = prim.attributes[name]
                if attr.typeName in _ASSET_TYPES:
                    out.append(attr)
    return out


def _textures(
    layer: Sdf.Layer, confine: Sequence[str], warnings: list[str]
) -> tuple[UsdTexture, ...]:
    """Every file an asset-valued shader input names, read where found (and inside *confine*).

    A file that is not read (missing, unreadable, outside *confine*, or a
    ``<UDIM>`` set) has ``data`` None: the writer leaves that input without a
    file, as the glTF path leaves out a missing image, so that the output
    refers to nothing it cannot resolve.
    """
    resolver = Ar.GetResolver()
    found: dict[str, UsdTexture] = {}
    unread: dict[str, list[str]] = {"missing": [], "outside the confining folders": [], "UDIM": []}
    for attr in asset_attributes(layer):
        if not attr.name.startswith("inputs:"):
            continue  # info:*:sourceAsset and the like define shaders; kept as they are
        for asset in _asset_values(attr):
            path = asset.path
            if not path or path in found:
                continue
            data = None
            resolved = "" if "<UDIM>" in path else str(resolver.Resolve(path))
            if "<UDIM>" in path:
                unread["UDIM"].append(path)
            elif resolved and confine and not inside(_outer(resolved), confine):
                unread["outside the confining folders"].append(resolved)
            else:
                data = _read_asset(resolver, resolved) if resolved else None
                if data is None:
                    unread["missing"].append(path)
            inner = resolved or path
            if Ar.IsPackageRelativePath(inner):
                inner = Ar.SplitPackageRelativePathInner(inner)[1]
            leaf = PurePosixPath(inner.replace("\\", "/")).name
            stem, ext = os.path.splitext(leaf)
            found[path] = UsdTexture(source=path, name=stem, extension=ext, data=data)
    # Missing files have their warning already (_texture_warnings); the others are said here.
    kinds = [(k, v) for k, v in unread.items() if v and k != "missing"]
    if kinds:
        counts = ", ".join(f"{len(v)} {k}" for k, v in kinds)
        warnings.append(
            f"{sum(len(v) for _, v in kinds)} texture files of the materials were not read "
            f"({counts}; first: @{kinds[0][1][0]}@); the output's shader inputs that name them "
            "are left without a file"
        )
    return tuple(found.values())


def _outer(path: str) -> str:
    while Ar.IsPackageRelativePath(path):
        path = Ar.SplitPackageRelativePathOuter(path)[0]
    return path


def _read_asset(resolver: Ar.Resolver, resolved: str) -> bytes | None:
    try:
        asset = resolver.OpenAsset(Ar.ResolvedPath(resolved))
        return bytes(asset.GetBuffer()) if asset else None
    except Exception:  # Tf.ErrorException or OSError: unreadable is missing
        return None


def _varnames(layer: Sdf.Layer) -> list[str]:
    """``st`` and every primvar name a reader node of the networks reads."""
    names = ["st"]
    for root in layer.rootPrims:
        for prim in _specs(root):
            for inp in _VARNAME_INPUTS:
                attr = prim.attributes.get(inp)
                value = _value_through(layer, attr) if attr is not None else None
                if isinstance(value, str) and value and value not in names:
                    names.append(value)
    return names


def _value_through(layer: Sdf.Layer, attr: Sdf.AttributeSpec) -> object:
    """The attribute's value, following its connection to an interface input."""
    for _ in range(_CONNECTION_HOPS):
        links = list(attr.connectionPathList.GetAddedOrExplicitItems())
        if not links:
            return attr.default if attr.HasDefaultValue() else None
        nxt = layer.GetAttributeAtPath(links[0])
        if nxt is None:
            return None
        attr = nxt
    return None


def _primvars(
    prims: list[Usd.Prim], parts: list[_Part], names: list[str], warnings: list[str]
) -> tuple[UsdPrimvar, ...]:
    n_points = [p.points.shape[0] for p in parts]
    n_tris = [p.triangles.shape[0] for p in parts]
    p_off = np.concatenate([[0], np.cumsum(n_points)]).astype(np.int64)
    t_off = np.concatenate([[0], np.cumsum(n_tris)]).astype(np.int64)
    out: list[UsdPrimvar] = []
    skipped: list[str] = []
    for name in names:
        type_name = ""
        size = 1
        width = 0
        dtype = None
        interp = [""] * len(prims)
        arrays: dict[str, np.ndarray] = {}
        constants: dict[int, np.ndarray] = {}
        for i, (prim, part) in enumerate(zip(prims, parts, strict=True)):
            pv = UsdGeom.PrimvarsAPI(prim).FindPrimvarWithInheritance(name)
            if not pv or not pv.HasValue():
                continue
            raw = pv.ComputeFlattened(_DEFAULT)
            if raw is None:
                raw = pv.ComputeFlattened(Usd.TimeCode.EarliestTime())
            tn = pv.GetTypeName()
            values = np.asarray(raw) if raw is not None and tn.isArray else None
            if values is None or values.dtype.kind not in "fiub" or values.size == 0:
                skipped.append(f"<{prim.GetPath()}> primvars:{name}")
                continue
            es = max(int(pv.GetElementSize()), 1)
            kind = str(pv.GetInterpolation())
            count = {
                UsdGeom.Tokens.vertex: part.points.shape[0],
                UsdGeom.Tokens.varying: part.points.shape[0],
                UsdGeom.Tokens.faceVarying: part.n_face_vertices,
                UsdGeom.Tokens.uniform: part.n_faces,
                UsdGeom.Tokens.constant: 1,
            }.get(kind)
            flat = values.reshape(values.shape[0], -1)
            if count is None or flat.shape[0] != count * es:
                skipped.append(f"<{prim.GetPath()}> primvars:{name}")
                continue
            rows = flat.reshape(count, -1)
            if not type_name:
                type_name, size, width, dtype = str(tn), es, rows.shape[1], flat.dtype
            elif (str(tn), es, rows.shape[1]) != (type_name, size, width):
                skipped.append(f"<{prim.GetPath()}> primvars:{name}")
                continue
            interp[i] = kind
            rows = rows.astype(dtype, copy=False)
            if kind == UsdGeom.Tokens.constant:
                constants[i] = rows[0]
                continue
            key = (
                "corners"
                if kind == UsdGeom.Tokens.faceVarying
                else ("faces" if kind == UsdGeom.Tokens.uniform else "points")
            )
            if key not in arrays:
                shape = {
                    "points": (int(p_off[-1]), width),
                    "corners": (int(t_off[-1]), 3, width),
                    "faces": (int(t_off[-1]), width),
                }[key]
                arrays[key] = np.zeros(shape, dtype)
            if key == "points":
                arrays[key][p_off[i] : p_off[i + 1]] = rows
            elif key == "corners":
                arrays[key][t_off[i] : t_off[i + 1]] = rows[part.corner]
            else:
                arrays[key][t_off[i] : t_off[i + 1]] = rows[part.face]
        if type_name:
            out.append(
                UsdPrimvar(
                    name=name,
                    type_name=type_name,
                    element_size=size,
                    interpolation=tuple(interp),
                    points=arrays.get("points"),
                    corners=arrays.get("corners"),
                    faces=arrays.get("faces"),
                    constants=constants,
                )
            )
    if skipped:
        warnings.append(
            f"{len(skipped)} primvars the materials read are not carried: not numeric arrays, "
            f"or their length does not match their interpolation (first: {skipped[0]})"
        )
    return tuple(out)
