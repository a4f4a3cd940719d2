"""The look of a USD input for :mod:`usdrig.io.usd`: each prim's material name and
display colour (from its bound material's UsdPreviewSurface constants or its
``primvars:displayColor``), and warnings for texture files that are missing.
"""

from __future__ import annotations

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdShade

from usdrig.io.usd_open import _DEFAULT

__all__ = ["display_colors"]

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
