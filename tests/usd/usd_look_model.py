"""A textured USD model made in code, for the USD input's look on the full output.

The demo robot's parts as Mesh prims under ``/robot/geo`` (placed by a
translate op), with three Materials under ``/robot/Looks``:

- ``Paint``: UsdPreviewSurface, its ``diffuseColor`` from a UsdUVTexture
  (``textures/paint.png``) reading ``st`` through a UsdPrimvarReader_float2;
- ``Metal``: the same network on ``textures/metal.png``, its reader's
  ``varname`` connected to the Material's interface input ``uv2Name`` =
  ``"uv2"``;
- ``Toon``: no UsdPreviewSurface: its surface is a ``UsdPrimvarReader_float3``
  reading the colour primvar ``toonColor`` (a shader of a custom id,
  ``Studio_Toon``, with ``toon_id=True``).

Bindings: most parts bind ``Paint`` directly; the chest (six quads, so each
face is two triangles) binds ``Paint`` and ``Metal`` on two ``materialBind``
GeomSubsets; the legs get ``Toon`` through a collection-based binding on
``/robot``; the head binds ``Metal`` for all purposes and ``Paint`` for the
``preview`` purpose; the antenna binds nothing. Every Mesh has
``primvars:st`` (vertex; the chest's is faceVarying and indexed), the chest
and the head ``primvars:uv2`` (vertex, faceVarying), the legs
``primvars:toonColor`` (color3f, uniform).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, Vt

from usdrig import demo

sys.path.insert(0, str(Path(__file__).resolve().parent))
from textured_model import png  # noqa: E402

PAINT_PNG = png(8, 8, 7)
METAL_PNG = png(4, 8, 8)
LEGS = ("l_thigh", "l_knee", "l_shin", "l_foot", "r_thigh", "r_knee", "r_shin", "r_foot")

# A cube of six quads, counter-clockwise seen from outside.
_CUBE = np.array(
    [
        [-1, -1, -1],
        [1, -1, -1],
        [1, 1, -1],
        [-1, 1, -1],
        [-1, -1, 1],
        [1, -1, 1],
        [1, 1, 1],
        [-1, 1, 1],
    ],
    dtype=np.float64,
)
_QUADS = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [2, 3, 7, 6], [1, 2, 6, 5], [0, 4, 7, 3]]


def st_of(local: np.ndarray) -> np.ndarray:
    return np.stack([0.5 + 0.7 * local[:, 0], 0.5 + 0.4 * local[:, 1]], axis=1).astype(np.float32)


def uv2_of(local: np.ndarray) -> np.ndarray:
    return np.stack([0.1 + 0.3 * local[:, 2], 0.9 - 0.2 * local[:, 1]], axis=1).astype(np.float32)


def _network(stage: Usd.Stage, path: str, texture: str, varname_from_interface: bool) -> None:
    tn = Sdf.ValueTypeNames
    mat = UsdShade.Material.Define(stage, path)
    surf = UsdShade.Shader.Define(stage, f"{path}/Surface")
    surf.CreateIdAttr("UsdPreviewSurface")
    surf.CreateInput("roughness", tn.Float).Set(0.4)
    surf.CreateInput("metallic", tn.Float).Set(0.0 if not varname_from_interface else 1.0)
    mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
    tex = UsdShade.Shader.Define(stage, f"{path}/Texture")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", tn.Asset).Set(Sdf.AssetPath(texture))
    tex.CreateInput("wrapS", tn.Token).Set("repeat")
    tex.CreateInput("sourceColorSpace", tn.Token).Set("sRGB")
    tex.CreateOutput("rgb", tn.Float3)
    reader = UsdShade.Shader.Define(stage, f"{path}/Reader")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    varname = reader.CreateInput("varname", tn.String)
    if varname_from_interface:
        iface = mat.CreateInput("uv2Name", tn.String)
        iface.Set("uv2")
        varname.ConnectToSource(iface)
    else:
        varname.Set("st")
    reader.CreateOutput("result", tn.Float2)
    tex.CreateInput("st", tn.Float2).ConnectToSource(reader.ConnectableAPI(), "result")
    surf.CreateInput("diffuseColor", tn.Color3f).ConnectToSource(tex.ConnectableAPI(), "rgb")


def build_stage(path: Path, toon_id: bool = False) -> Usd.Stage:
    """Author the model at *path* (textures in ``textures/`` beside it) and save it."""
    folder = path.parent
    (folder / "textures").mkdir(parents=True, exist_ok=True)
    (folder / "textures" / "paint.png").write_bytes(PAINT_PNG)
    (folder / "textures" / "metal.png").write_bytes(METAL_PNG)
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    root = UsdGeom.Xform.Define(stage, "/robot")
    stage.SetDefaultPrim(root.GetPrim())
    UsdGeom.Scope.Define(stage, "/robot/Looks")
    _network(stage, "/robot/Looks/Paint", "./textures/paint.png", False)
    _network(stage, "/robot/Looks/Metal", "./textures/metal.png", True)
    toon = UsdShade.Material.Define(stage, "/robot/Looks/Toon")
    shader = UsdShade.Shader.Define(stage, "/robot/Looks/Toon/Toon")
    if toon_id:
        shader.CreateIdAttr("Studio_Toon")
        shader.CreateInput("shade", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0.8, 0.3, 0.1))
        shader.CreateInput("bands", Sdf.ValueTypeNames.Int).Set(3)
        out = shader.CreateOutput("surface", Sdf.ValueTypeNames.Token)
    else:
        shader.CreateIdAttr("UsdPrimvarReader_float3")
        shader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("toonColor")
        shader.CreateInput("fallback", Sdf.ValueTypeNames.Float3).Set(Gf.Vec3f(0.8, 0.3, 0.1))
        out = shader.CreateOutput("result", Sdf.ValueTypeNames.Float3)
    toon.CreateSurfaceOutput().ConnectToSource(out)
    looks = {n: UsdShade.Material.Get(stage, f"/robot/Looks/{n}") for n in ("Paint", "Metal")}

    UsdGeom.Scope.Define(stage, "/robot/geo")
    for part in demo.PARTS:
        mesh = UsdGeom.Mesh.Define(stage, f"/robot/geo/{part.name}")
        mesh.AddTranslateOp().Set(Gf.Vec3d(*part.center))
        pv = UsdGeom.PrimvarsAPI(mesh)
        tex2 = Sdf.ValueTypeNames.TexCoord2fArray
        if part.name == "chest":
            local = _CUBE * np.asarray(part.size) / 2
            mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(local.astype(np.float32)))
            mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4] * 6))
            mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([i for q in _QUADS for i in q]))
            # faceVarying and indexed: each face's corners take the value of their point.
            st = pv.CreatePrimvar("st", tex2, UsdGeom.Tokens.faceVarying)
            st.Set(Vt.Vec2fArray.FromNumpy(st_of(local)))
            st.SetIndices(Vt.IntArray([i for q in _QUADS for i in q]))
            uv2 = pv.CreatePrimvar("uv2", tex2, UsdGeom.Tokens.vertex)
            uv2.Set(Vt.Vec2fArray.FromNumpy(uv2_of(local)))
            api = UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim())
            for name, faces in (("front", [0, 2, 4]), ("back", [1, 3, 5])):
                subset = api.CreateMaterialBindSubset(name, Vt.IntArray(faces))
                mat = looks["Paint" if name == "front" else "Metal"]
                UsdShade.MaterialBindingAPI.Apply(subset.GetPrim()).Bind(mat)
            api.SetMaterialBindSubsetsFamilyType(UsdGeom.Tokens.partition)
            continue
        local, _, tris = demo.part_mesh(part)
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(local.astype(np.float32)))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(tris)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(tris.astype(np.int32).ravel()))
        pv.CreatePrimvar("st", tex2, UsdGeom.Tokens.vertex).Set(
            Vt.Vec2fArray.FromNumpy(st_of(local))
        )
        if part.name == "head":
            uv2 = pv.CreatePrimvar("uv2", tex2, UsdGeom.Tokens.faceVarying)
            uv2.Set(Vt.Vec2fArray.FromNumpy(uv2_of(local[tris.ravel()])))
            api = UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim())
            api.Bind(looks["Metal"])
            api.Bind(looks["Paint"], materialPurpose=UsdShade.Tokens.preview)
        elif part.name in LEGS:
            colors = np.linspace(0.1, 0.9, 3 * len(tris), dtype=np.float32).reshape(-1, 3)
            pv.CreatePrimvar(
                "toonColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.uniform
            ).Set(Vt.Vec3fArray.FromNumpy(colors))
        elif part.name != "antenna":
            UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(looks["Paint"])
    legs = Usd.CollectionAPI.Apply(root.GetPrim(), "legs")
    legs.CreateIncludesRel().SetTargets([Sdf.Path(f"/robot/geo/{n}") for n in LEGS])
    UsdShade.MaterialBindingAPI.Apply(root.GetPrim()).Bind(legs, toon, "legs")
    stage.Save()
    return stage


def write_usd_look_inputs(folder: Path, toon_id: bool = False) -> tuple[Path, Path]:
    """``robot.usda`` (with its textures) and ``walk.bvh`` in *folder*."""
    folder.mkdir(parents=True, exist_ok=True)
    model = folder / "robot.usda"
    build_stage(model, toon_id)
    walk = folder / "walk.bvh"
    walk.write_text(demo.walk_bvh_text(12, 30.0), encoding="ascii")
    return model, walk
