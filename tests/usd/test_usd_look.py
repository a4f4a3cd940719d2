"""A USD input's look survives rigging: its Material networks, bindings, primvars and textures.

The model of ``usd_look_model.py`` (Materials bound directly, by collection,
on GeomSubsets and for the preview purpose; a network without
UsdPreviewSurface) goes through the main job with a BVH walk to ``.usda``
and ``.usdz``: every triangle keeps its bound Material (per purpose), the
networks arrive attribute by attribute, the primvars they read arrive at
the same corners, the textures resolve from the output.
"""

from __future__ import annotations

import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from pxr import Ar, Sdf, Usd, UsdGeom, UsdShade

sys.path.insert(0, str(Path(__file__).resolve().parent))
from usd_look_model import METAL_PNG, PAINT_PNG, write_usd_look_inputs  # noqa: E402

from usdrig import api  # noqa: E402
from usdrig.checks.validate import validate_file  # noqa: E402
from usdrig.io.usd import triangulate  # noqa: E402

PURPOSES = (UsdShade.Tokens.full, UsdShade.Tokens.preview)


def _source(material: UsdShade.Material) -> str:
    if not material:
        return ""
    src = material.GetPrim().GetCustomDataByKey("usdrig:source")
    return src if src is not None else str(material.GetPath())


def _bound(prim: Usd.Prim, purpose: str) -> str:
    return _source(UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial(purpose)[0])


def per_face_materials(mesh: Usd.Prim) -> list[tuple[str, str]]:
    """(full, preview) bound material of every face, subsets first (as renderers do)."""
    n = len(UsdGeom.Mesh(mesh).GetFaceVertexCountsAttr().Get())
    faces = [tuple(_bound(mesh, p) for p in PURPOSES)] * n
    for subset in UsdShade.MaterialBindingAPI(mesh).GetMaterialBindSubsets():
        pair = tuple(_bound(subset.GetPrim(), p) for p in PURPOSES)
        for f in subset.GetIndicesAttr().Get():
            faces[f] = pair
    return faces


def input_triangles(stage: Usd.Stage) -> dict[str, dict]:
    """Per Mesh path: each fan triangle's (full, preview) material and corner st."""
    out = {}
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        mesh = UsdGeom.Mesh(prim)
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get())
        indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get())
        tris, face = triangulate(counts, indices)
        faces = per_face_materials(prim)
        starts = np.cumsum(counts) - counts
        # Each triangle's corners as face-vertex indices (the fan of triangulate).
        j = np.arange(face.size) - (np.cumsum(np.maximum(counts - 2, 0)) - (counts - 2))[face]
        s = starts[face]
        fv = np.stack([s, s + j + 1, s + j + 2], axis=1)
        out[str(prim.GetPath())] = {
            "materials": [faces[f] for f in face],
            "st": _corner_values(prim, "st", tris, fv, face),
            "uv2": _corner_values(prim, "uv2", tris, fv, face),
        }
    return out


def _corner_values(prim, name, tris, fv, face):
    pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar(name)
    if not pv or not pv.HasValue():
        return None
    values = np.asarray(pv.ComputeFlattened())
    interp = pv.GetInterpolation()
    if interp == UsdGeom.Tokens.faceVarying:
        return values[fv]
    if interp == UsdGeom.Tokens.uniform:
        return np.repeat(values[face][:, None], 3, axis=1)
    return values[tris]


def output_triangles(stage: Usd.Stage) -> dict[str, dict]:
    out = {}
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        mesh = UsdGeom.Mesh(prim)
        indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
        fv = np.arange(indices.size).reshape(-1, 3)
        face = np.arange(indices.shape[0])
        src = prim.GetAttribute("usdrig:sourcePrim").Get()
        out[src] = {
            "materials": per_face_materials(prim),
            "st": _corner_values(prim, "st", indices, fv, face),
            "uv2": _corner_values(prim, "uv2", indices, fv, face),
        }
    return out


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    folder = tmp_path_factory.mktemp("usdlook")
    model, walk = write_usd_look_inputs(folder / "in")
    out = folder / "out"
    out.mkdir()
    results = {
        ext: api.rig(model, motion=walk, output=out / f"rig.{ext}") for ext in ("usda", "usdz")
    }
    return model, walk, results


@pytest.mark.parametrize("ext", ["usda", "usdz"])
def test_every_triangle_keeps_its_material_and_primvars(job, ext):
    model, _, results = job
    inp = input_triangles(Usd.Stage.Open(str(model)))
    out = output_triangles(Usd.Stage.Open(str(results[ext].output)))
    assert set(out) == set(inp)
    kinds = set()
    for path, want in inp.items():
        got = out[path]
        assert got["materials"] == want["materials"], path
        kinds.update(want["materials"])
        for name in ("st", "uv2"):
            if want[name] is None:
                assert got[name] is None, (path, name)
            else:
                np.testing.assert_array_equal(got[name], want[name], err_msg=f"{path} {name}")
    # Direct, subset, collection and preview bindings, and an unbound prim, all seen.
    assert kinds == {
        ("/robot/Looks/Paint",) * 2,
        ("/robot/Looks/Metal",) * 2,
        ("/robot/Looks/Toon",) * 2,
        ("/robot/Looks/Metal", "/robot/Looks/Paint"),
        ("", ""),
    }


def test_subsets_partition_the_chest(job):
    stage = Usd.Stage.Open(str(job[2]["usda"].output))
    chest = stage.GetPrimAtPath("/robot/Geometry/chest")
    subsets = UsdShade.MaterialBindingAPI(chest).GetMaterialBindSubsets()
    assert [s.GetPrim().GetName() for s in subsets] == ["Paint", "Metal"]
    family = UsdGeom.Subset.GetFamilyType(UsdGeom.Imageable(chest), "materialBind")
    assert family == UsdGeom.Tokens.partition
    valid, why = UsdGeom.Subset.ValidateFamily(
        UsdGeom.Imageable(chest), UsdGeom.Tokens.face, "materialBind"
    )
    assert valid, why
    # The quads of the input are two triangles each: three quads, six triangles a subset.
    assert [len(s.GetIndicesAttr().Get()) for s in subsets] == [6, 6]


def _network(stage: Usd.Stage, root: str) -> dict:
    """{relative property path: (type, value or connections)} of a Material and its shaders."""
    out = {}
    for prim in Usd.PrimRange(stage.GetPrimAtPath(root)):
        rel = str(prim.GetPath().MakeRelativePath(Sdf.Path(root)))
        out[(rel, "type")] = prim.GetTypeName()
        for attr in prim.GetAuthoredAttributes():
            value = attr.Get()
            if isinstance(value, Sdf.AssetPath):
                asset = Ar.GetResolver().OpenAsset(Ar.ResolvedPath(value.resolvedPath))
                value = bytes(asset.GetBuffer()) if asset else None
            links = [str(p.MakeRelativePath(Sdf.Path(root))) for p in attr.GetConnections()]
            out[(rel, attr.GetName())] = (str(attr.GetTypeName()), value, links)
    return out


@pytest.mark.parametrize("ext", ["usda", "usdz"])
def test_networks_arrive_attribute_by_attribute(job, ext):
    model, _, results = job
    src = Usd.Stage.Open(str(model))
    dst = Usd.Stage.Open(str(results[ext].output))
    for name in ("Paint", "Metal", "Toon"):
        want = _network(src, f"/robot/Looks/{name}")
        got = _network(dst, f"/robot/Looks/{name}")
        assert got == want, name
    textures = {
        v[1] for k, v in _network(dst, "/robot/Looks/Paint").items() if k[1] == "inputs:file"
    }
    assert textures == {PAINT_PNG}
    ids = {UsdShade.Shader(p).GetShaderId() for p in dst.Traverse() if p.IsA(UsdShade.Shader)}
    assert "UsdPrimvarReader_float3" in ids  # Toon's surface: no UsdPreviewSurface


def test_textures_beside_the_stage_and_in_the_package(job):
    _, _, results = job
    folder = results["usda"].output.parent
    assert (folder / "rig_textures" / "image00_paint.png").read_bytes() == PAINT_PNG
    assert (folder / "rig_textures" / "image01_metal.png").read_bytes() == METAL_PNG
    names = zipfile.ZipFile(results["usdz"].output).namelist()
    assert names == ["rig.usdc", "rig_textures/image00_paint.png", "rig_textures/image01_metal.png"]
    text = results["usda"].output.read_text()
    assert "@./rig_textures/image00_paint.png@" in text
    assert f"@{job[0].parent}" not in text  # no asset path refers back into the input's folder


@pytest.mark.parametrize("ext", ["usda", "usdz"])
def test_written_stage_validates(job, ext):
    findings = validate_file(job[2][ext].output)
    assert [f for f in findings if f.severity == "error"] == []


def test_same_input_same_bytes(job, tmp_path):
    model, walk, results = job
    for ext in ("usda", "usdz"):
        again = api.rig(model, motion=walk, output=tmp_path / f"rig.{ext}")
        assert again.output.read_bytes() == results[ext].output.read_bytes(), ext
    for tex in ("image00_paint.png", "image01_metal.png"):
        first = results["usda"].output.parent / "rig_textures" / tex
        assert (tmp_path / "rig_textures" / tex).read_bytes() == first.read_bytes()


def test_unknown_shader_id_is_a_warning_and_kept(tmp_path):
    model, walk = write_usd_look_inputs(tmp_path / "in", toon_id=True)
    result = api.rig(model, motion=walk, output=tmp_path / "rig.usda")
    assert any("MissingShaderIdInRegistry" in w and "Studio_Toon" in w for w in result.warnings)
    stage = Usd.Stage.Open(str(result.output))
    shader = UsdShade.Shader(stage.GetPrimAtPath("/robot/Looks/Toon/Toon"))
    assert shader.GetShaderId() == "Studio_Toon"
    assert shader.GetInput("bands").Get() == 3


def test_confined_texture_outside_is_not_read(tmp_path):
    model, walk = write_usd_look_inputs(tmp_path / "in")
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    (outside / "paint.png").write_bytes(PAINT_PNG)
    text = model.read_text().replace("./textures/paint.png", "../elsewhere/paint.png")
    model.write_text(text)
    out = tmp_path / "out"
    out.mkdir()
    from usdrig.io.options import ReadOptions

    opts = api.Options(read=ReadOptions(confine=(str(tmp_path / "in"), str(walk.parent))))
    result = api.rig(model, motion=walk, output=out / "rig.usdz", options=opts)
    assert any("outside the confining folders" in w for w in result.warnings)
    names = zipfile.ZipFile(result.output).namelist()
    assert not any("paint" in n for n in names)
    stage = Usd.Stage.Open(str(result.output))
    tex = UsdShade.Shader(stage.GetPrimAtPath("/robot/Looks/Paint/Texture"))
    assert tex.GetInput("file").Get() is None  # left without a file
    assert any("metal" in n for n in names)


def test_look_can_be_left_out(tmp_path):
    model, walk = write_usd_look_inputs(tmp_path / "in")
    from usdrig.io.options import ReadOptions

    opts = api.Options(read=ReadOptions(look=False))
    result = api.rig(model, motion=walk, output=tmp_path / "rig.usda", options=opts)
    stage = Usd.Stage.Open(str(result.output))
    assert not stage.GetPrimAtPath("/robot/Looks")
    assert not (tmp_path / "rig_textures").exists()


# -- shared USD models ----------------------------------------------------------------

SHARED = (
    "meshes/brainstem/BrainStem.usdz",
    "meshes/usd-mini-car-kit/assets/vehicles/tractor/asset/tractorFullAsset.usda",
)


@pytest.mark.parametrize("rel", SHARED)
def test_shared_usd_model_materials_bound_to_the_same_triangles(shared_data, tmp_path, rel):
    model = shared_data / rel
    inp = input_triangles(Usd.Stage.Open(str(model), Usd.Stage.LoadAll))
    expected: dict[tuple[str, str], int] = {}
    for t in inp.values():
        for pair in t["materials"]:
            expected[pair] = expected.get(pair, 0) + 1
    result = api.rig(model, output=tmp_path / "out.usda")
    out = output_triangles(Usd.Stage.Open(str(result.output)))
    got: dict[tuple[str, str], int] = {}
    for path, t in out.items():
        if path in inp:
            assert t["materials"] == inp[path]["materials"], path
        for pair in t["materials"]:
            got[pair] = got.get(pair, 0) + 1
    assert got == expected
    assert len({p for p in got if p[0]}) > 1
    assert [f for f in validate_file(result.output) if f.severity == "error"] == []
