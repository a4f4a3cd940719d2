"""A USD input's look on the rig stage: its Material networks, bindings and primvars.

The reader (:func:`usdrig.io.usd_look.read_usd_look`) gives the bound
Materials as a flattened layer and the binding of every scene triangle;
:func:`author_usd_materials` copies each network under ``/<Root>/Looks``
(``Sdf.CopySpec`` remaps the connections inside it), with its asset paths
rewritten to the files :func:`usd_texture_files` names; :func:`usd_mesh_look`
binds one output Mesh, on the Mesh when its triangles share one binding,
else on ``materialBind`` GeomSubsets, and writes the primvars the networks
read, remapped to the Mesh's points and faces. ``docs/materials.md`` ("USD
in") has the reasons.
"""

from __future__ import annotations

import numpy as np
from pxr import Sdf, UsdGeom, Vt

from usdrig.core.names import unique_identifiers, valid_identifier
from usdrig.errors import OutputError
from usdrig.io.look import UsdLook
from usdrig.io.usd_look import asset_attributes

__all__ = ["author_usd_materials", "usd_mesh_look", "usd_texture_files"]

# Primvars the stage writes from the Scene's prim colours (as for every input).
_KEPT = {"displayColor", "displayOpacity"}
_BIND = "material:binding"


def _texture_path(i: int, stem: str, ext: str, folder: str) -> str:
    stem = valid_identifier(stem, "") if stem else ""
    return f"{folder}/image{i:02d}_{stem}{ext}" if stem else f"{folder}/image{i:02d}{ext}"


def usd_texture_files(look: UsdLook, folder: str) -> dict[str, bytes]:
    """``{stage-relative path: bytes}`` of every asset file of the networks that was read.

    Names are ``<folder>/image<index>_<stem><ext>``, the index in the order the
    networks first use the files: deterministic and unique.
    """
    return {
        _texture_path(i, t.name, t.extension, folder): t.data
        for i, t in enumerate(look.textures)
        if t.data is not None
    }


def _rewrite(value: object, paths: dict[str, str]) -> object:
    if isinstance(value, Sdf.AssetPath):
        return Sdf.AssetPath(paths[value.path]) if value.path in paths else value
    if isinstance(value, Sdf.AssetPathArray):
        return Sdf.AssetPathArray([_rewrite(v, paths) for v in value])
    return value


def author_usd_materials(layer: Sdf.Layer, root: str, look: UsdLook, folder: str) -> list[Sdf.Path]:
    """Copy every network of *look* to ``<root>/Looks/<name>``; return their paths, by index.

    Asset paths of files that were read become ``./<folder>/image...``, where
    ``usdrig.usd.stage.save_stage`` writes them (beside the stage, or in the
    ``.usdz``); an input naming a file that was not read (missing, outside the
    confinement) keeps no value. Asset paths of other properties
    (``info:*:sourceAsset``) keep the path the flattened input gives them
    (anchored to the layer that authored them).
    """
    src = Sdf.Layer.CreateAnonymous("usdrig_input_looks.usda")
    if not src.ImportFromString(look.layer):
        raise OutputError("USD could not re-read the input's materials", file=src.identifier)
    # A file that was read goes to the texture folder; one that was not is named by no input.
    paths = {
        t.source: "./" + _texture_path(i, t.name, t.extension, folder) if t.data else ""
        for i, t in enumerate(look.textures)
    }
    for attr in asset_attributes(src):
        if attr.HasDefaultValue():
            value = _rewrite(attr.default, paths)
            if isinstance(value, Sdf.AssetPath) and not value.path:
                attr.ClearDefaultValue()
            else:
                attr.default = value
        for t in sorted(src.ListTimeSamplesForPath(attr.path)):
            value = src.QueryTimeSample(attr.path, t)
            src.SetTimeSample(attr.path, t, _rewrite(value, paths))
    looks = Sdf.CreatePrimInLayer(layer, f"{root}/Looks")
    looks.specifier = Sdf.SpecifierDef
    looks.typeName = "Scope"
    out = []
    for name in look.names:
        dst = looks.path.AppendChild(name)
        if not Sdf.CopySpec(src, Sdf.Path("/Looks").AppendChild(name), layer, dst):
            raise OutputError(f"USD could not copy the material {name}", file=layer.identifier)
        out.append(dst)
    return out


def _bind(spec: Sdf.PrimSpec, full: int, preview: int, paths: list[Sdf.Path]) -> None:
    """Author the relationships that make ComputeBoundMaterial give *full* and *preview*.

    ``full`` falls back to the all-purpose binding, and so does ``preview``:
    one all-purpose binding serves both when they agree, a ``:preview`` one
    adds the difference, and a ``:full`` one alone keeps a preview-less binding
    from the preview purpose.
    """
    rels: list[tuple[str, int]] = []
    if full >= 0 and preview == full:
        rels.append((_BIND, full))
    elif full >= 0 and preview >= 0:
        rels += [(_BIND, full), (f"{_BIND}:preview", preview)]
    elif full >= 0:
        rels.append((f"{_BIND}:full", full))
    elif preview >= 0:
        rels.append((f"{_BIND}:preview", preview))
    for name, m in rels:
        rel = Sdf.RelationshipSpec(spec, name, False)
        rel.targetPathList.explicitItems = [paths[m]]


def _apply_binding_api(spec: Sdf.PrimSpec) -> None:
    listop = spec.GetInfo("apiSchemas") if spec.HasInfo("apiSchemas") else Sdf.TokenListOp()
    items = list(listop.prependedItems)
    if "MaterialBindingAPI" not in items:
        items.append("MaterialBindingAPI")
    spec.SetInfo("apiSchemas", Sdf.TokenListOp.Create(prependedItems=items))


def _vt(type_name: str, rows: np.ndarray, element_size: int) -> object:
    vtype = Sdf.ValueTypeNames.Find(type_name)
    tuple_width = rows.shape[1] // element_size
    flat = rows.reshape(-1) if tuple_width == 1 else rows.reshape(-1, tuple_width)
    return vtype, vtype.type.pythonClass.FromNumpy(np.ascontiguousarray(flat))


def usd_mesh_look(
    spec: Sdf.PrimSpec,
    look: UsdLook,
    prim: int,
    tris: np.ndarray,
    vert_point: np.ndarray,
    material_paths: list[Sdf.Path],
) -> None:
    """Author prim *prim*'s primvars, bindings and sidedness on its output Mesh *spec*.

    Parameters
    ----------
    spec : Sdf.PrimSpec
        The Mesh, its faces the triangles *tris* in order.
    look : UsdLook
        The input's look.
    prim : int
        The Scene prim the Mesh is made of.
    tris : (F,) int64
        Scene triangle of each face of the Mesh.
    vert_point : (V,) int64
        Scene point of each point of the Mesh.
    material_paths : list of Sdf.Path
        The output Materials, by index (:func:`author_usd_materials`).
    """
    for pv in look.primvars:
        kind = pv.interpolation[prim]
        if not kind or pv.name in _KEPT:
            continue
        if kind == UsdGeom.Tokens.constant:
            rows = pv.constants[prim][None, :]
        elif kind == UsdGeom.Tokens.faceVarying:
            rows = pv.corners[tris].reshape(-1, pv.corners.shape[2])
        elif kind == UsdGeom.Tokens.uniform:
            rows = pv.faces[tris]
        else:  # vertex, varying
            rows = pv.points[vert_point]
        vtype, value = _vt(pv.type_name, rows, pv.element_size)
        attr = Sdf.AttributeSpec(spec, f"primvars:{pv.name}", vtype)
        attr.default = value
        attr.SetInfo(UsdGeom.Tokens.interpolation, kind)
        if pv.element_size > 1:
            attr.SetInfo(UsdGeom.Tokens.elementSize, pv.element_size)
    if look.double_sided is not None and look.double_sided[prim]:
        sided = Sdf.AttributeSpec(
            spec, "doubleSided", Sdf.ValueTypeNames.Bool, Sdf.VariabilityUniform
        )
        sided.default = True

    pairs = look.tri_material[tris]  # (F, 2) full, preview
    if not pairs.size or (pairs < 0).all():
        return
    _apply_binding_api(spec)
    uniq, first, group = np.unique(pairs, axis=0, return_index=True, return_inverse=True)
    group = group.reshape(-1)
    if uniq.shape[0] == 1:
        _bind(spec, int(uniq[0, 0]), int(uniq[0, 1]), material_paths)
        return
    # Several bindings: one GeomSubset per binding, in order of first face.
    order = np.argsort(first, kind="stable")
    bound = [k for k in order.tolist() if (uniq[k] >= 0).any()]
    names = unique_identifiers(
        [material_paths[int(uniq[k, 0] if uniq[k, 0] >= 0 else uniq[k, 1])].name for k in bound]
    )
    tn = Sdf.ValueTypeNames
    covered = len(bound) == uniq.shape[0]
    family = Sdf.AttributeSpec(
        spec, "subsetFamily:materialBind:familyType", tn.Token, Sdf.VariabilityUniform
    )
    family.default = UsdGeom.Tokens.partition if covered else UsdGeom.Tokens.nonOverlapping
    faces = np.arange(group.size, dtype=np.int32)
    for k, name in zip(bound, names, strict=True):
        sub = Sdf.PrimSpec(spec, name, Sdf.SpecifierDef, "GeomSubset")
        sub.SetInfo("apiSchemas", Sdf.TokenListOp.Create(prependedItems=["MaterialBindingAPI"]))
        for attr_name, value in (
            ("elementType", UsdGeom.Tokens.face),
            ("familyName", "materialBind"),
        ):
            a = Sdf.AttributeSpec(sub, attr_name, tn.Token, Sdf.VariabilityUniform)
            a.default = value
        idx = Sdf.AttributeSpec(sub, "indices", tn.IntArray)
        idx.default = Vt.IntArray.FromNumpy(np.ascontiguousarray(faces[group == k]))
        _bind(sub, int(uniq[k, 0]), int(uniq[k, 1]), material_paths)
