"""The look survives rigging: glTF materials, textures, UV sets and colours on the stage.

The textured robot of ``textured_model.py`` goes through the main job
(``usdrig.api.rig`` with the demo walk) to ``.usda``, ``.usdc`` and ``.usdz``;
the material networks and primvars are checked attribute by attribute.
"""

from __future__ import annotations

import math
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdShade

sys.path.insert(0, str(Path(__file__).resolve().parent))
from textured_model import IMAGE_0, IMAGE_1, TRANSFORM, uv0, write_textured_inputs  # noqa: E402

from usdrig import api  # noqa: E402
from usdrig.checks.validate import validate_file  # noqa: E402
from usdrig.errors import OutputPathError  # noqa: E402
from usdrig.io import load_scene  # noqa: E402
from usdrig.io.options import ReadOptions  # noqa: E402

ROOT = "/textured"
LOOKS = f"{ROOT}/Looks"


def _run(folder: Path, name: str, **kw) -> api.Result:
    model, walk = write_textured_inputs(folder / "in")
    out = folder / "out"
    out.mkdir(exist_ok=True)
    return api.rig(model, motion=walk, output=out / name, **kw)


@pytest.fixture(scope="module")
def usda(tmp_path_factory) -> tuple[Path, api.Result, Usd.Stage]:
    folder = tmp_path_factory.mktemp("look")
    result = _run(folder, "robot.usda")
    return result.output, result, Usd.Stage.Open(str(result.output))


def _input(stage: Usd.Stage, shader: str, name: str):
    return UsdShade.Shader(stage.GetPrimAtPath(f"{LOOKS}/{shader}")).GetInput(name)


def _source(stage: Usd.Stage, shader: str, name: str) -> tuple[str, str]:
    """(source prim path, output name) an input is connected to."""
    src = _input(stage, shader, name).GetConnectedSource()
    assert src, f"{shader}.{name} is not connected"
    return str(src[0].GetPath()), src[1]


def test_every_material_is_a_preview_surface_network(usda):
    _, result, stage = usda
    names = [p.GetName() for p in stage.GetPrimAtPath(LOOKS).GetChildren()]
    assert names == ["Body_Paint", "Leaf", "Glass"]
    paint = stage.GetPrimAtPath(f"{LOOKS}/Body_Paint")
    assert paint.GetDisplayName() == "Body Paint"  # the glTF name survives
    surf = UsdShade.Material(paint).ComputeSurfaceSource()[0]
    assert surf.GetIdAttr().Get() == "UsdPreviewSurface"
    assert surf.GetInput("useSpecularWorkflow").Get() == 0


def test_base_color_texture_with_transform(usda):
    _, _, stage = usda
    tex = "Body_Paint/baseColorTexture"
    assert _source(stage, "Body_Paint/PreviewSurface", "diffuseColor") == (
        f"{LOOKS}/{tex}",
        "rgb",
    )
    assert _input(stage, tex, "file").Get().path == "./robot_textures/image00_paint.png"
    assert _input(stage, tex, "sourceColorSpace").Get() == "sRGB"
    assert _input(stage, tex, "wrapS").Get() == "clamp"
    assert _input(stage, tex, "wrapT").Get() == "mirror"
    assert tuple(_input(stage, tex, "scale").Get()) == pytest.approx((0.9, 0.8, 0.7, 1.0))
    # OPAQUE: alpha is not wired, opacity stays 1.
    assert _input(stage, "Body_Paint/PreviewSurface", "opacity").Get() == 1.0
    assert not _input(stage, "Body_Paint/PreviewSurface", "opacity").HasConnectedSource()
    xf = f"{LOOKS}/Body_Paint/baseColorTransform"
    assert _source(stage, tex, "st") == (xf, "result")
    assert _source(stage, "Body_Paint/baseColorTransform", "in") == (
        f"{LOOKS}/Body_Paint/Primvar_st",
        "result",
    )
    assert _input(stage, "Body_Paint/Primvar_st", "varname").Get() == "st"


def test_transform2d_equals_the_gltf_transform_in_flipped_uv(usda):
    _, _, stage = usda
    xf = "Body_Paint/baseColorTransform"
    scale = np.array(_input(stage, xf, "scale").Get())
    rot = math.radians(_input(stage, xf, "rotation").Get())
    trans = np.array(_input(stage, xf, "translation").Get())
    (tx, ty), r, (sx, sy) = TRANSFORM["offset"], TRANSFORM["rotation"], TRANSFORM["scale"]
    for u, v in [(0.0, 0.0), (0.3, 0.7), (1.0, 0.25)]:
        # glTF (KHR_texture_transform): T * R * S with R = [[c, s], [-s, c]].
        c, s = math.cos(r), math.sin(r)
        gu, gv = sx * u, sy * v
        gltf = np.array([c * gu + s * gv + tx, -s * gu + c * gv + ty])
        # USD: scale, rotate counter-clockwise, translate, on st = (u, 1 - v).
        st = np.array([u, 1 - v]) * scale
        cr, sr = math.cos(rot), math.sin(rot)
        usd = np.array([cr * st[0] - sr * st[1], sr * st[0] + cr * st[1]]) + trans
        assert usd == pytest.approx([gltf[0], 1 - gltf[1]], abs=1e-5)


def test_metallic_roughness_normal_emissive(usda):
    _, _, stage = usda
    surf = "Body_Paint/PreviewSurface"
    mr = f"{LOOKS}/Body_Paint/metallicRoughnessTexture"
    assert _source(stage, surf, "roughness") == (mr, "g")
    assert _source(stage, surf, "metallic") == (mr, "b")
    assert _input(stage, surf, "metallic").Get() == pytest.approx(0.25)
    assert _input(stage, surf, "roughness").Get() == pytest.approx(0.75)
    assert tuple(_input(stage, "Body_Paint/metallicRoughnessTexture", "scale").Get()) == (
        pytest.approx((1.0, 0.75, 0.25, 1.0))
    )
    assert _input(stage, "Body_Paint/metallicRoughnessTexture", "sourceColorSpace").Get() == "raw"
    normal = "Body_Paint/normalTexture"
    assert _source(stage, surf, "normal") == (f"{LOOKS}/{normal}", "rgb")
    assert _input(stage, normal, "file").Get().path == "./robot_textures/image01.png"
    assert _input(stage, normal, "sourceColorSpace").Get() == "raw"
    # normalTexture.scale 0.5 scales X and Y of the tangent-space normal.
    assert tuple(_input(stage, normal, "scale").Get()) == pytest.approx((1.0, 1.0, 2.0, 1.0))
    assert tuple(_input(stage, normal, "bias").Get()) == pytest.approx((-0.5, -0.5, -1.0, 0.0))
    assert _source(stage, normal, "st") == (f"{LOOKS}/Body_Paint/Primvar_st1", "result")
    assert _input(stage, "Body_Paint/Primvar_st1", "varname").Get() == "st1"
    # emissiveFactor times KHR_materials_emissive_strength.
    assert tuple(_input(stage, surf, "emissiveColor").Get()) == pytest.approx((0.2, 0.4, 0.6))


def test_mask_and_blend(usda):
    _, result, stage = usda
    leaf = "Leaf/PreviewSurface"
    assert _input(stage, leaf, "opacityThreshold").Get() == pytest.approx(0.3)
    assert _source(stage, leaf, "opacity") == (f"{LOOKS}/Leaf/baseColorTexture", "a")
    assert _source(stage, "Leaf/baseColorTexture", "st") == (f"{LOOKS}/Leaf/Primvar_st1", "result")
    glass = "Glass/PreviewSurface"
    assert _input(stage, glass, "opacity").Get() == pytest.approx(0.4)
    assert not _input(stage, glass, "opacityThreshold")
    assert tuple(_input(stage, glass, "diffuseColor").Get()) == pytest.approx((0.2, 0.4, 0.6))
    # The occlusion image is missing: a warning, and the material keeps its factors.
    assert not stage.GetPrimAtPath(f"{LOOKS}/Glass/occlusionTexture")
    assert not _input(stage, glass, "occlusion")
    assert any("missing_occlusion.png" in w for w in result.warnings)


def test_meshes_bound_with_uvs_flipped_and_colours(usda):
    _, result, stage = usda
    scene = result.rig.model.scene
    look = scene.look
    order = ["Body_Paint", "Leaf", "Glass"]
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert len(meshes) == len(scene.prims.paths)
    for prim in meshes:
        source = prim.GetAttribute("usdrig:sourcePrim").Get()
        i = scene.prims.paths.index(source)
        bound, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
        assert bound.GetPrim().GetName() == order[int(look.prim_material[i])]
        assert UsdGeom.Mesh(prim).GetDoubleSidedAttr().Get() == (look.prim_material[i] == 1)
        pv = UsdGeom.PrimvarsAPI(prim)
        st = np.array(pv.GetPrimvar("st").Get())
        assert pv.GetPrimvar("st").GetTypeName() == Sdf.ValueTypeNames.TexCoord2fArray
        assert pv.GetPrimvar("st").GetInterpolation() == "vertex"
        assert pv.GetPrimvar("st1").Get() is not None
        # UV0 is a planar projection of the local point: the mesh's points,
        # less the node's translation, give it back, V flipped.
        points = np.array(UsdGeom.Mesh(prim).GetPointsAttr().Get(), np.float64)
        rows = np.flatnonzero(scene.tri_prim == i)
        used = np.unique(scene.triangles[rows])
        offset = scene.points[used].mean(0) - points.mean(0)
        expected = look.uvs[0][used]
        uv = np.array([1.0, -1.0]) * st + np.array([0.0, 1.0])
        # Every output point's UV is the input UV of the same point.
        key = {tuple(np.round(scene.points[u] - offset, 5)): look.uvs[0][u] for u in used}
        for p, got in zip(points, uv, strict=True):
            assert got == pytest.approx(key[tuple(np.round(p, 5))], abs=1e-6)
        assert expected.shape[0] == points.shape[0]
        colour = pv.GetPrimvar("displayColor")
        if look.prim_color[i]:
            assert colour.GetInterpolation() == "vertex"
            assert np.array(colour.Get()) == pytest.approx(np.tile([0.2, 0.5, 0.8], (len(st), 1)))
            assert np.array(pv.GetPrimvar("displayOpacity").Get()) == pytest.approx(0.9)
        else:
            assert colour.GetInterpolation() == "constant"


def test_uv0_is_the_planar_projection():
    local = np.array([[0.1, 0.2, 0.3]])
    assert uv0(local)[0] == pytest.approx([0.58, 0.38])


def test_textures_written_next_to_the_output(usda):
    out, _, _ = usda
    folder = out.parent / "robot_textures"
    assert sorted(p.name for p in folder.iterdir()) == ["image00_paint.png", "image01.png"]
    assert (folder / "image00_paint.png").read_bytes() == IMAGE_0
    assert (folder / "image01.png").read_bytes() == IMAGE_1  # from the data URI
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # no temporaries


def test_written_stage_validates_with_its_textures(usda):
    out, _, _ = usda
    errors = [f for f in validate_file(out) if f.severity == "error"]
    assert errors == []


@pytest.mark.parametrize("name", ["robot.usda", "robot.usdc", "robot.usdz"])
def test_same_input_same_bytes(tmp_path, name):
    """Two runs (the second from scratch) give the same stage and texture bytes.

    Same folder both times: the provenance records the input's path.
    """
    a = _run(tmp_path, name).output
    first = {p.relative_to(tmp_path): p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    shutil.rmtree(tmp_path / "out")
    b = _run(tmp_path, name).output
    second = {p.relative_to(tmp_path): p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    assert a == b
    assert first == second
    assert len(first) == (3 if name == "robot.usdz" else 5)  # model, walk, stage (+2 textures)


def test_usdz_package_holds_stage_and_textures(tmp_path):
    out = _run(tmp_path, "robot.usdz").output
    assert not (out.parent / "robot_textures").exists()  # inside the package only
    names = Sdf.ZipFile.Open(str(out)).GetFileNames()
    assert names == ["robot.usdc", "robot_textures/image00_paint.png", "robot_textures/image01.png"]
    stage = Usd.Stage.Open(str(out))
    files = 0
    for prim in stage.Traverse():
        shader = UsdShade.Shader(prim)
        if shader and shader.GetIdAttr().Get() == "UsdUVTexture":
            asset = shader.GetInput("file").Get()
            assert asset.resolvedPath.startswith(str(out) + "[robot_textures/")
            files += 1
    assert files == 4
    assert len([p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]) > 10
    assert [f for f in validate_file(out) if f.severity == "error"] == []


def test_look_can_be_left_out(tmp_path):
    result = _run(tmp_path, "robot.usda", options=api.Options(read=ReadOptions(look=False)))
    stage = Usd.Stage.Open(str(result.output))
    assert not stage.GetPrimAtPath(LOOKS)
    assert not (result.output.parent / "robot_textures").exists()


def test_a_rig_layer_is_not_a_usdz(tmp_path):
    with pytest.raises(OutputPathError, match="usdz"):
        api.rig(tmp_path / "model.usda", output=tmp_path / "rig.usdz", as_layer=True)


# -- the shared textured models ------------------------------------------------------

TEXTURED = [
    "kenney-blocky/character-a.glb",
    "quaternius-mech/George.glb",
    "robot-expressive/RobotExpressive.glb",
]


@pytest.mark.parametrize("rel", TEXTURED)
def test_shared_model_materials_bound_to_the_same_triangles(shared_data, tmp_path, rel):
    model = shared_data / "meshes" / rel
    scene = load_scene(model)
    look = scene.look
    expected: dict[str, int] = {}
    for m, n in zip(look.prim_material[scene.tri_prim], [1] * len(scene.tri_prim), strict=True):
        key = look.materials[m].where if m >= 0 else ""
        expected[key] = expected.get(key, 0) + n
    result = api.rig(model, output=tmp_path / "out.usdc")
    stage = Usd.Stage.Open(str(result.output))
    got: dict[str, int] = {}
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        bound, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
        key = bound.GetPrim().GetCustomDataByKey("usdrig:source") if bound else ""
        n = len(UsdGeom.Mesh(prim).GetFaceVertexCountsAttr().Get())
        got[key] = got.get(key, 0) + n
    assert got == expected


def test_without_an_output_the_stage_refers_to_textures(tmp_path):
    """In memory (no output): validation passes and the textures are under textures/."""
    model, _ = write_textured_inputs(tmp_path)
    result = api.rig(model)
    tex = UsdShade.Shader(result.stage.GetPrimAtPath(f"{LOOKS}/Leaf/baseColorTexture"))
    assert tex.GetInput("file").Get().path == "./textures/image01.png"
    assert not (tmp_path / "textures").exists()


def test_no_usd_noise_about_textures_not_yet_written(tmp_path, capfd):
    """The in-memory validation before the write does not print USD warnings."""
    result = _run(tmp_path, "robot.usdc")
    err = capfd.readouterr().err
    assert "Failed to resolve" not in err and "robot_textures" not in err
    assert not [w for w in result.warnings if w.startswith("USD:")]


def test_usdz_entries_carry_one_fixed_date(tmp_path):
    """Sdf.ZipFileWriter stores each file's modification time: packages written a
    second apart differed in those bytes alone. Every entry is dated 1980-01-02 noon."""
    import zipfile

    out = _run(tmp_path, "robot.usdz").output
    with zipfile.ZipFile(out) as z:
        assert {i.date_time for i in z.infolist()} == {(1980, 1, 2, 12, 0, 0)}
