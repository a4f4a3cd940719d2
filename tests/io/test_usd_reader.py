"""Tests of usdrig.io.usd: stages built in code, tiny bad files, and the real USD models."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdShade, UsdSkel, Vt

from conftest import FIXTURES
from usdrig.errors import UsdInputError
from usdrig.io.usd import read_usd, triangulate

BAD = FIXTURES / "bad"

TRI = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]
QUAD = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]


# --------------------------------------------------------------------------
# Builders


def new_stage(path: Path, up: str = "Y", mpu: float | None = 1.0) -> Usd.Stage:
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, up)
    if mpu is not None:
        UsdGeom.SetStageMetersPerUnit(stage, mpu)
    return stage


def add_mesh(
    stage: Usd.Stage,
    path: str,
    points=TRI,
    counts=(3,),
    indices=(0, 1, 2),
    **attrs,
) -> UsdGeom.Mesh:
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*p) for p in points]))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray(list(counts)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray(list(indices)))
    for name, value in attrs.items():
        mesh.GetPrim().GetAttribute(name).Set(value)
    return mesh


def translate(prim: Usd.Prim, xyz) -> None:
    UsdGeom.Xformable(prim).AddTranslateOp().Set(Gf.Vec3d(*xyz))


def write_asset(path: Path) -> None:
    """A layer whose default prim /Asset holds one triangle Mesh /Asset/Geo."""
    stage = new_stage(path)
    root = UsdGeom.Xform.Define(stage, "/Asset")
    stage.SetDefaultPrim(root.GetPrim())
    add_mesh(stage, "/Asset/Geo")
    stage.Save()


def normals(scene) -> np.ndarray:
    """(T, 3) unnormalised face normals of a scene's triangles."""
    p = scene.points[scene.triangles]
    return np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])


# --------------------------------------------------------------------------
# Triangulation


def test_triangulate_fans_quad_and_pentagon():
    tris, face = triangulate(np.array([4, 5]), np.array([0, 1, 2, 3, 4, 5, 6, 7, 8]))
    assert tris.tolist() == [[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7], [4, 7, 8]]
    assert face.tolist() == [0, 0, 1, 1, 1]
    assert tris.dtype == np.int64


def test_triangulate_keep_and_flip():
    counts = np.array([3, 2, 4])
    indices = np.array([0, 1, 2, 3, 4, 5, 6, 7, 8])
    tris, face = triangulate(counts, indices, keep=np.array([True, True, False]), flip=True)
    # The 2-vertex face gives nothing, the quad is left out, the triangle is reversed.
    assert tris.tolist() == [[0, 2, 1]]
    assert face.tolist() == [0]


def test_quad_pentagon_and_short_face_counts(tmp_path):
    stage = new_stage(tmp_path / "poly.usda")
    pts = QUAD + [(2, 0, 0), (3, 0, 0), (3, 1, 0), (2.5, 2, 0), (2, 1, 0)]
    add_mesh(stage, "/Poly", pts, counts=(4, 5, 2), indices=(0, 1, 2, 3, 4, 5, 6, 7, 8, 0, 1))
    stage.Save()
    scene = read_usd(tmp_path / "poly.usda")
    assert scene.triangles.shape == (5, 3)
    assert scene.tri_prim.tolist() == [0] * 5
    assert any("dropped 1 faces with fewer than 3 vertices" in w for w in scene.warnings)
    # Counter-clockwise in the XY plane: every normal points along +Z.
    assert (normals(scene)[:, 2] > 0).all()


def test_hole_faces_are_left_out(tmp_path):
    stage = new_stage(tmp_path / "holes.usda")
    pts = QUAD + [(2, 0, 0), (3, 0, 0), (3, 1, 0), (2, 1, 0)]
    add_mesh(
        stage,
        "/Holey",
        pts,
        counts=(4, 4),
        indices=(0, 1, 2, 3, 4, 5, 6, 7),
        holeIndices=Vt.IntArray([1, 9]),
    )
    stage.Save()
    scene = read_usd(tmp_path / "holes.usda")
    assert scene.triangles.shape == (2, 3)
    assert scene.triangles.max() <= 3
    assert any("left out 1 faces listed in holeIndices" in w for w in scene.warnings)
    assert any("ignored 1 holeIndices entries" in w for w in scene.warnings)


# --------------------------------------------------------------------------
# Composition


def test_referenced_mesh_is_composed_and_placed(tmp_path):
    write_asset(tmp_path / "asset.usda")
    stage = new_stage(tmp_path / "main.usda")
    car = stage.DefinePrim("/World/Car", "Xform")
    car.GetReferences().AddReference("./asset.usda")
    translate(car, (10, 0, 0))
    stage.Save()
    scene = read_usd(tmp_path / "main.usda")
    assert scene.prims.paths == ("/World/Car/Geo",)
    np.testing.assert_allclose(scene.points, np.array(TRI) + [10, 0, 0])
    assert scene.points.dtype == np.float64
    assert scene.warnings == ()
    assert scene.format == "usda"
    assert scene.file == str(tmp_path / "main.usda")


def test_payload_is_loaded(tmp_path):
    write_asset(tmp_path / "asset.usda")
    stage = new_stage(tmp_path / "main.usda")
    prim = stage.DefinePrim("/World/Heavy", "Xform")
    prim.GetPayloads().AddPayload("./asset.usda")
    stage.Save()
    scene = read_usd(tmp_path / "main.usda")
    assert scene.prims.paths == ("/World/Heavy/Geo",)
    assert scene.triangles.shape == (1, 3)


def test_given_stage_with_unloaded_payload_is_read_as_it_is(tmp_path):
    write_asset(tmp_path / "asset.usda")
    stage = new_stage(tmp_path / "main.usda")
    stage.DefinePrim("/World/Heavy", "Xform").GetPayloads().AddPayload("./asset.usda")
    add_mesh(stage, "/World/Light")
    stage.Save()
    unloaded = Usd.Stage.Open(str(tmp_path / "main.usda"), Usd.Stage.LoadNone)
    scene = read_usd(unloaded)
    assert scene.prims.paths == ("/World/Light",)
    assert any("1 payloads of the given stage are not loaded" in w for w in scene.warnings)
    assert unloaded.GetLoadSet() == []  # the caller's stage is left as it was


def test_variant_selection_picks_one_of_two_meshes(tmp_path):
    stage = new_stage(tmp_path / "variants.usda")
    thing = stage.DefinePrim("/World/Thing", "Xform")
    vset = thing.GetVariantSets().AddVariantSet("shape")
    for name, mesh_name, pts, counts, indices in (
        ("tri", "Tri", TRI, (3,), (0, 1, 2)),
        ("quad", "Quad", QUAD, (4,), (0, 1, 2, 3)),
    ):
        vset.AddVariant(name)
        vset.SetVariantSelection(name)
        with vset.GetVariantEditContext():
            add_mesh(stage, f"/World/Thing/{mesh_name}", pts, counts, indices)
    vset.SetVariantSelection("quad")
    stage.Save()

    scene = read_usd(tmp_path / "variants.usda")
    assert scene.prims.paths == ("/World/Thing/Quad",)
    assert scene.triangles.shape == (2, 3)
    assert scene.info["variant_sets"] == {"/World/Thing": {"shape": "quad"}}

    vset.SetVariantSelection("tri")
    stage.Save()
    scene = read_usd(tmp_path / "variants.usda")
    assert scene.prims.paths == ("/World/Thing/Tri",)
    assert scene.triangles.shape == (1, 3)


def test_instanceable_reference_used_twice_gives_two_prims(tmp_path):
    write_asset(tmp_path / "asset.usda")
    stage = new_stage(tmp_path / "instances.usda")
    for i, x in enumerate((0, 5)):
        prim = stage.DefinePrim(f"/World/Wheel{i}", "Xform")
        prim.GetReferences().AddReference("./asset.usda")
        prim.SetInstanceable(True)
        translate(prim, (x, 0, 0))
    stage.Save()
    assert stage.GetPrimAtPath("/World/Wheel1/Geo").IsInstanceProxy()

    scene = read_usd(tmp_path / "instances.usda")
    assert scene.prims.paths == ("/World/Wheel0/Geo", "/World/Wheel1/Geo")
    assert scene.triangles.shape == (2, 3)
    lo, hi = scene.bbox
    np.testing.assert_allclose(lo, [0, 0, 0])
    np.testing.assert_allclose(hi, [6, 1, 0])


def test_missing_reference_is_a_warning(tmp_path):
    stage = new_stage(tmp_path / "missing.usda")
    stage.DefinePrim("/World/Gone").GetReferences().AddReference("./nowhere.usda")
    add_mesh(stage, "/World/Here")
    stage.Save()
    scene = read_usd(tmp_path / "missing.usda")
    assert scene.prims.paths == ("/World/Here",)
    (warning,) = scene.warnings
    assert warning.startswith("composition error")
    assert "nowhere.usda" in warning and "</World/Gone>" in warning
    assert "\n" not in warning and "0x" not in warning


def test_usd_diagnostics_are_returned_not_printed(tmp_path, monkeypatch, capfd):
    import usdrig.io.usd as usd_reader

    survey = usd_reader._survey

    def noisy_survey(stage):
        Tf.Warn("something USD wants to say")
        return survey(stage)

    monkeypatch.setattr(usd_reader, "_survey", noisy_survey)
    write_asset(tmp_path / "asset.usda")
    scene = read_usd(tmp_path / "asset.usda")
    assert scene.warnings == ("USD: something USD wants to say",)
    assert "something" not in capfd.readouterr().err


# --------------------------------------------------------------------------
# Visibility and purpose


def test_invisible_guide_and_proxy_meshes_are_skipped(tmp_path):
    stage = new_stage(tmp_path / "vis.usda")
    add_mesh(stage, "/World/Shown")
    UsdGeom.Xform.Define(stage, "/World/Hidden").MakeInvisible()
    add_mesh(stage, "/World/Hidden/Child")  # invisible by inheritance
    add_mesh(stage, "/World/Guide", purpose=UsdGeom.Tokens.guide)
    add_mesh(stage, "/World/Proxy", purpose=UsdGeom.Tokens.proxy)
    add_mesh(stage, "/World/Render", purpose=UsdGeom.Tokens.render)
    stage.Save()
    scene = read_usd(tmp_path / "vis.usda")
    assert scene.prims.paths == ("/World/Shown", "/World/Render")
    assert scene.info["mesh_prims"] == 2
    assert scene.info["skipped_mesh_prims"] == {"guide": 1, "invisible": 1, "proxy": 1}


def test_only_skipped_meshes_is_an_error_with_hint(tmp_path):
    stage = new_stage(tmp_path / "guides.usda")
    add_mesh(stage, "/World/Guide", purpose=UsdGeom.Tokens.guide)
    stage.Save()
    with pytest.raises(UsdInputError, match=r"no visible Mesh prims.*1 guide") as err:
        read_usd(tmp_path / "guides.usda")
    assert "\n" not in str(err.value)


def test_other_gprims_are_reported(tmp_path):
    stage = new_stage(tmp_path / "cube.usda")
    add_mesh(stage, "/World/Body")
    UsdGeom.Cube.Define(stage, "/World/Box")
    UsdGeom.Sphere.Define(stage, "/World/Ball")
    stage.Save()
    scene = read_usd(tmp_path / "cube.usda")
    assert scene.prims.paths == ("/World/Body",)
    assert "gprims that are not Mesh prims are not read (1 Cube, 1 Sphere)" in scene.warnings


# --------------------------------------------------------------------------
# Units, axes, winding


def test_z_up_centimetre_stage(tmp_path):
    stage = new_stage(tmp_path / "zup.usda", up="Z", mpu=0.01)
    add_mesh(stage, "/Tri")
    stage.Save()
    scene = read_usd(tmp_path / "zup.usda")
    assert scene.up_axis == "Z"
    assert scene.meters_per_unit == pytest.approx(0.01)
    assert scene.info["meters_per_unit_authored"] is True
    assert scene.info["up_axis_authored"] is True
    assert scene.warnings == ()


def test_unauthored_units_use_usd_fallbacks_and_warn(tmp_path):
    stage = Usd.Stage.CreateNew(str(tmp_path / "bare.usda"))
    add_mesh(stage, "/Tri")
    stage.Save()
    scene = read_usd(tmp_path / "bare.usda")
    assert scene.meters_per_unit == pytest.approx(0.01)
    assert scene.up_axis == "Y"
    assert scene.info["meters_per_unit_authored"] is False
    assert any(w.startswith("metersPerUnit is not authored") for w in scene.warnings)
    assert any(w.startswith("upAxis is not authored") for w in scene.warnings)


def test_referenced_layer_with_other_units_is_reported(tmp_path):
    asset = new_stage(tmp_path / "inches.usda", up="Z", mpu=0.0254)
    asset.SetDefaultPrim(add_mesh(asset, "/Part").GetPrim())
    asset.Save()
    stage = new_stage(tmp_path / "main.usda")
    stage.DefinePrim("/World/Part").GetReferences().AddReference("./inches.usda")
    stage.Save()
    scene = read_usd(tmp_path / "main.usda")
    (warning,) = scene.warnings
    assert "1 layers used by the stage author other units" in warning
    assert "metersPerUnit 0.0254, upAxis Z" in warning


def test_left_handed_and_mirrored_meshes_flip_winding(tmp_path):
    stage = new_stage(tmp_path / "hands.usda")
    cases = {  # prim: (orientation, scale, side the front faces in world space)
        "/Right": (UsdGeom.Tokens.rightHanded, None, 1),
        "/Left": (UsdGeom.Tokens.leftHanded, None, -1),
        # Mirroring x moves the points, not the side that faces +Z.
        "/MirrorX": (UsdGeom.Tokens.rightHanded, (-1, 1, 1), 1),
        # Mirroring z leaves points at z = 0 where they are but turns the front to -Z.
        "/MirrorZ": (UsdGeom.Tokens.rightHanded, (1, 1, -1), -1),
        "/LeftMirrorX": (UsdGeom.Tokens.leftHanded, (-1, 1, 1), -1),
        "/LeftMirrorZ": (UsdGeom.Tokens.leftHanded, (1, 1, -1), 1),
    }
    for path, (orientation, scale, _) in cases.items():
        mesh = add_mesh(stage, path, orientation=orientation)
        if scale:
            UsdGeom.Xformable(mesh).AddScaleOp().Set(Gf.Vec3f(*scale))
    stage.Save()
    scene = read_usd(tmp_path / "hands.usda")
    assert scene.prims.paths == tuple(cases)
    # Scene triangles are counter-clockwise seen from their front side.
    assert np.sign(normals(scene)[:, 2]).tolist() == [side for *_, side in cases.values()]


# --------------------------------------------------------------------------
# Materials and colours


def preview_material(stage, path, rgb=None, opacity=None, texture=None) -> UsdShade.Material:
    material = UsdShade.Material.Define(stage, path)
    shader = UsdShade.Shader.Define(stage, f"{path}/Surface")
    shader.CreateIdAttr("UsdPreviewSurface")
    diffuse = shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f)
    if rgb is not None:
        diffuse.Set(Gf.Vec3f(*rgb))
    if opacity is not None:
        shader.CreateInput("opacity", Sdf.ValueTypeNames.Float).Set(opacity)
    if texture is not None:
        tex = UsdShade.Shader.Define(stage, f"{path}/Texture")
        tex.CreateIdAttr("UsdUVTexture")
        tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(texture)
        diffuse.ConnectToSource(tex.ConnectableAPI(), "rgb")
    material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    return material


def bind(prim, material) -> None:
    UsdShade.MaterialBindingAPI.Apply(prim).Bind(material)


def test_materials_and_colours(tmp_path):
    stage = new_stage(tmp_path / "looks.usda")
    red = preview_material(stage, "/World/Looks/Red", rgb=(1, 0, 0), opacity=0.5)
    textured = preview_material(stage, "/World/Looks/Tex", texture="./missing.png")
    green = preview_material(stage, "/World/Looks/Green", rgb=(0, 1, 0))

    bind(add_mesh(stage, "/World/A").GetPrim(), red)
    b = add_mesh(stage, "/World/B")
    b.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(0, 0, 1)]))
    bind(b.GetPrim(), textured)  # texture: not a constant, displayColor is used
    add_mesh(stage, "/World/C")  # nothing: white
    d = add_mesh(stage, "/World/D", QUAD, (3, 3), (0, 1, 2, 0, 2, 3))
    subset = UsdGeom.Subset.CreateGeomSubset(
        d, "paint", UsdGeom.Tokens.face, Vt.IntArray([0, 1]), UsdShade.Tokens.materialBind
    )
    bind(subset.GetPrim(), green)
    stage.Save()

    scene = read_usd(tmp_path / "looks.usda")
    assert scene.prims.materials == (
        "/World/Looks/Red",
        "/World/Looks/Tex",
        "",
        "/World/Looks/Green",
    )
    np.testing.assert_allclose(
        scene.prims.colors,
        [[1, 0, 0, 0.5], [0, 0, 1, 1], [1, 1, 1, 1], [0, 1, 0, 1]],
    )
    assert scene.info["materials"] == 3
    assert any(
        w.startswith("1 texture files are missing (first: @./missing.png@") for w in scene.warnings
    )


# --------------------------------------------------------------------------
# Skeletons and time


def test_skinned_mesh_is_read_in_its_bind_pose(tmp_path):
    stage = new_stage(tmp_path / "skin.usda")
    root = UsdSkel.Root.Define(stage, "/Char")
    skel = UsdSkel.Skeleton.Define(stage, "/Char/Skel")
    translate(skel.GetPrim(), (1, 0, 0))
    skel.CreateJointsAttr(["hip", "hip/knee"])
    eye = Vt.Matrix4dArray([Gf.Matrix4d(1), Gf.Matrix4d(1)])
    skel.CreateBindTransformsAttr(eye)
    skel.CreateRestTransformsAttr(eye)
    anim = UsdSkel.Animation.Define(stage, "/Char/Anim")
    anim.CreateJointsAttr(["hip", "hip/knee"])
    mesh = add_mesh(stage, "/Char/Body")
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(False, 1).Set(Vt.IntArray([0, 0, 1]))
    binding.CreateJointWeightsPrimvar(False, 1).Set(Vt.FloatArray([1, 1, 1]))
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d().SetTranslate(Gf.Vec3d(0, 5, 0)))
    UsdSkel.BindingAPI.Apply(root.GetPrim())
    stage.Save()

    scene = read_usd(tmp_path / "skin.usda")
    # points * geomBindTransform * Skeleton world: the mesh's own (identity)
    # transform is not what UsdSkel draws.
    np.testing.assert_allclose(scene.points, np.array(TRI) + [1, 5, 0])
    assert any(
        "placed 1 skinned Mesh prims in their UsdSkel bind pose" in w for w in scene.warnings
    )
    info = scene.info
    assert (info["skeletons"], info["skel_roots"], info["skel_animations"]) == (1, 1, 1)
    assert info["joints"] == 2


def test_time_sampled_points_are_read_at_the_earliest_sample(tmp_path):
    stage = new_stage(tmp_path / "anim.usda")
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(24)
    mesh = UsdGeom.Mesh.Define(stage, "/Blob")
    mesh.CreateFaceVertexCountsAttr([3])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2])
    mesh.CreatePointsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(*p) for p in TRI]), 1)
    mesh.GetPointsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(p[0] + 9, p[1], p[2]) for p in TRI]), 24)
    UsdGeom.Xformable(mesh).AddTranslateOp().Set(Gf.Vec3d(0, 0, 3), 1)
    stage.Save()
    scene = read_usd(tmp_path / "anim.usda")
    np.testing.assert_allclose(scene.points, TRI)  # the sampled translate is ignored
    assert scene.info["time_codes"] == [1.0, 24.0]
    assert any("read 1 Mesh prims at their earliest time sample" in w for w in scene.warnings)
    assert any("1 prims have transforms only as time samples" in w for w in scene.warnings)


# --------------------------------------------------------------------------
# Inputs, determinism


def test_open_stage_is_accepted(tmp_path):
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdGeom.SetStageUpAxis(stage, "Y")
    stage.SetDefaultPrim(add_mesh(stage, "/Tri").GetPrim())
    scene = read_usd(stage)
    assert scene.file == stage.GetRootLayer().identifier
    assert scene.format == "usda"
    assert scene.info["default_prim"] == "/Tri"
    assert scene.info["time_codes"] is None


def test_same_input_same_output(tmp_path):
    write_asset(tmp_path / "asset.usda")
    a, b = read_usd(tmp_path / "asset.usda"), read_usd(tmp_path / "asset.usda")
    assert np.array_equal(a.points, b.points) and np.array_equal(a.triangles, b.triangles)
    assert a.warnings == b.warnings and a.info == b.info


def test_usdc_file(tmp_path):
    stage = new_stage(tmp_path / "bin.usdc")
    add_mesh(stage, "/Quad", QUAD, (4,), (0, 1, 2, 3))
    stage.Save()
    scene = read_usd(str(tmp_path / "bin.usdc"))
    assert scene.format == "usdc"
    assert scene.triangles.shape == (2, 3)


def test_negative_face_count_is_an_error(tmp_path):
    stage = new_stage(tmp_path / "neg.usda")
    add_mesh(stage, "/Bad", counts=(-1, 4), indices=(0, 1, 2))
    stage.Save()
    with pytest.raises(UsdInputError, match=r"</Bad>: faceVertexCounts has a negative entry"):
        read_usd(tmp_path / "neg.usda")


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("missing.usda", "missing.usda: file not found"),
        (".", "is a folder, not a USD file"),
        ("model.obj", "not a USD file extension '.obj'"),
    ],
)
def test_path_errors(tmp_path, name, message):
    (tmp_path / "model.obj").write_text("v 0 0 0\n")
    with pytest.raises(UsdInputError, match=message):
        read_usd(tmp_path / name)


# --------------------------------------------------------------------------
# One tiny bad file per rule


BAD_FILES = {
    "usd_syntax_error.usda": (
        "usd_syntax_error.usda: line 6: USD cannot open it: parse error matching "
        "Sdf_TextFileFormatParser::ListValueClose at 'int[] faceVertexCounts = [3]' in "
        "</Tri.points>; fix the file; usdcat or usdview show USD's full diagnostics"
    ),
    "usd_no_mesh.usda": (
        "usd_no_mesh.usda: no visible Mesh prims on the composed stage; "
        "the stage has only Cube gprims; convert them to Mesh prims"
    ),
    "usd_index_out_of_range.usda": (
        "usd_index_out_of_range.usda: </Root/Tri>: faceVertexIndices reference point 3 "
        "but the mesh has 3 points; every index must be in 0..len(points)-1"
    ),
    "usd_counts_mismatch.usda": (
        "usd_counts_mismatch.usda: </Root/Quad>: faceVertexCounts sum to 4 but "
        "faceVertexIndices has 3 entries; the counts must add up to the number of indices"
    ),
    "usd_nan_points.usda": (
        "usd_nan_points.usda: </Root/Tri>: 1 of 3 points are NaN or infinite in world space "
        "(first: point 1); fix the points or the transforms above the prim"
    ),
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_file(name):
    with pytest.raises(UsdInputError) as err:
        read_usd(BAD / name)
    text = str(err.value)
    assert text == f"{BAD / name}: {BAD_FILES[name].split(': ', 1)[1]}"
    assert "\n" not in text


def test_bad_file_missing_reference_is_a_warning():
    scene = read_usd(BAD / "usd_missing_reference.usda")
    assert scene.prims.paths == ("/Root/Body",)
    expected = (
        "composition error, USD composed the stage without it: Could not open asset "
        f"@{BAD / 'no_such_layer.usda'}@ for reference introduced by "
        f"@{BAD / 'usd_missing_reference.usda'}@</Root/Wheel>."
    )
    assert scene.warnings == (expected,)


def test_every_usd_bad_file_has_a_test():
    on_disk = {p.name for p in BAD.glob("usd_*.usda")}
    assert on_disk == set(BAD_FILES) | {"usd_missing_reference.usda"}


# --------------------------------------------------------------------------
# Real models (../shared/data)

MANIFEST_USD = (
    "meshes/brainstem/BrainStem.usdz",
    "meshes/usd-mini-car-kit/assets/vehicles/tractor/asset/tractorFullAsset.usda",
)
# Mesh prims of each model, from the manifest's notes (its mesh_nodes field is
# empty for USD entries): BrainStem has 59, the tractor body + shovel + 4 wheels.
MESH_PRIMS = {MANIFEST_USD[0]: 59, MANIFEST_USD[1]: 6}


def manifest_entry(shared_data: Path, file: str) -> dict:
    models = json.loads((shared_data / "meshes" / "manifest.json").read_text())["models"]
    (entry,) = [m for m in models if m["file"] == file]
    return entry


@pytest.mark.parametrize("file", MANIFEST_USD)
def test_manifest_counts(shared_data, file):
    entry = manifest_entry(shared_data, file)
    scene = read_usd(shared_data / file)
    assert scene.triangles.shape[0] == entry["tris"]
    assert scene.info["mesh_prims"] == MESH_PRIMS[file]
    # bbox_size is in the stage's own units and axes (both models are Y up).
    lo, hi = scene.bbox
    np.testing.assert_allclose(hi - lo, entry["bbox_size"], rtol=1e-3)
    assert scene.up_axis == "Y"


@pytest.mark.parametrize("file", MANIFEST_USD)
def test_manifest_parts(shared_data, file):
    from usdrig.rig import components

    entry = manifest_entry(shared_data, file)
    model = components.split(read_usd(shared_data / file), "islands")
    assert model.n_components == entry["parts"]


def test_brainstem_facts(shared_data):
    scene = read_usd(shared_data / MANIFEST_USD[0])
    info = scene.info
    assert scene.format == "usdz"
    assert scene.meters_per_unit == 1.0
    assert (info["skeletons"], info["skel_roots"], info["skel_animations"]) == (1, 1, 1)
    assert info["joints"] == 19
    assert info["default_prim"] == "/BrainStem"
    assert info["materials"] == 59
    assert all(scene.prims.materials)
    assert scene.warnings == ()


def test_tractor_facts(shared_data):
    scene = read_usd(shared_data / MANIFEST_USD[1])
    assert scene.info["variant_sets"] == {
        "/tractor/wheel1": {"wheels": "wheelWide"},
        "/tractor/wheel2": {"wheels": "wheelBlack"},
        "/tractor/wheel3": {"wheels": "wheelWide"},
        "/tractor/wheel4": {"wheels": "wheelBlack"},
    }
    assert scene.prims.paths[0] == "/tractor/tractor/geo/tractor"
    # The body binds its materials on GeomSubsets: the largest one names the prim.
    assert scene.prims.materials[0] == "/tractor/tractor/materials/greyMediumMaterial"
    # The kit's textures folder is not part of the test data, and its geometry
    # layers are authored in inches.
    assert any("texture files are missing" in w for w in scene.warnings)
    assert any("author other units than the stage" in w for w in scene.warnings)


KIT = "meshes/usd-mini-car-kit/assets/vehicles"
OTHER_VEHICLES = {  # full asset -> (Mesh prims, triangles), measured with this reader
    "4wd/asset/4wdFullAsset.usda": (5, 1940),
    "ambulance/asset/ambulanceFullAsset.usda": (5, 1879),
    "formula/asset/formulaFullAsset.usda": (5, 1212),
    "sedan/asset/sedanFullAsset.usda": (5, 1359),
    "truckFlat/asset/truckFlatFullAsset.usda": (5, 1424),
    "van/asset/vanFullAsset.usda": (5, 1877),
    "vehicleVariants.usda": (6, 1988),  # its variant selects the tractor
}


@pytest.mark.parametrize("name", sorted(OTHER_VEHICLES))
def test_other_vehicles_read(shared_data, name):
    scene = read_usd(shared_data / KIT / name)
    prims, tris = OTHER_VEHICLES[name]
    assert (scene.info["mesh_prims"], scene.triangles.shape[0]) == (prims, tris)
    assert len(set(scene.prims.paths)) == prims
    assert np.isfinite(scene.points).all()
