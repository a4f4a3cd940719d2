"""glTF 2.0 output (``OUT.glb`` / ``OUT.gltf``, :mod:`usdrig.usd.to_gltf`).

The textured robot (``textured_model.py``: two textures, two UV sets, a normal
map, a MASK and a BLEND material, vertex colours) goes through the main job
to ``.glb`` and ``.gltf``. The skin, accessors, clip and materials are
checked field by field; the posed skin (glTF's skinning, in numpy) is
compared with UsdSkel's skinning of the stage the job validated; the
Khronos glTF Validator must find no error; the same inputs give the same
bytes. One real model from the shared data goes through the validator too.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdSkel

from conftest import gltf_errors
from test_blender import usdskel_points
from usdrig import api, cli
from usdrig.errors import OutputPathError
from usdrig.io.look import Material
from usdrig.usd.to_gltf import _material_json, stage_to_gltf

sys.path.insert(0, str(Path(__file__).resolve().parent))
from gltf_reading import accessor, read_asset, skinned_points  # noqa: E402
from textured_model import IMAGE_0, IMAGE_1, TRANSFORM, write_textured_inputs  # noqa: E402

# glTF and UsdSkel skinning in float32 data: they agree to rounding.
TOLERANCE = 1e-4  # of the model's height


@pytest.fixture(scope="module")
def job(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The main job on the textured robot, written as .glb and as .gltf."""
    tmp = tmp_path_factory.mktemp("gltf_out")
    model, walk = write_textured_inputs(tmp / "in")
    out = {"model": model, "walk": walk, "tmp": tmp}
    for ext in ("glb", "gltf"):
        res = api.rig(model, walk, output=tmp / f"robot.{ext}")
        out[ext] = res
    return out


def _conversion(stage: Usd.Stage) -> np.ndarray:
    """USD stage coordinates to glTF's Y-up metres (written independently of the writer)."""
    from pxr import UsdGeom

    mpu = UsdGeom.GetStageMetersPerUnit(stage)
    if UsdGeom.GetStageUpAxis(stage) == "Z":
        return mpu * np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])
    return mpu * np.eye(3)


def test_glb_and_gltf_hold_the_same_document(job: dict) -> None:
    glb_doc, glb_bin = read_asset(job["glb"].output)
    gltf_doc, gltf_bin = read_asset(job["gltf"].output)
    assert gltf_doc["buffers"] == [{"uri": "robot.bin", "byteLength": len(gltf_bin)}]
    assert "uri" not in glb_doc["buffers"][0]
    assert glb_doc["nodes"] == gltf_doc["nodes"]
    assert glb_doc["skins"] == gltf_doc["skins"]
    assert glb_doc["materials"] == gltf_doc["materials"]
    assert glb_doc["asset"]["version"] == "2.0"
    assert glb_doc["asset"]["generator"].startswith("usdrig ")


def test_skin_is_the_skeleton(job: dict) -> None:
    res = job["glb"]
    doc, binary = read_asset(res.output)
    skel = next(UsdSkel.Skeleton(p) for p in res.stage.Traverse() if p.IsA(UsdSkel.Skeleton))
    names = list(skel.GetJointNamesAttr().Get())
    assert len(doc["skins"]) == 1
    skin = doc["skins"][0]
    assert [doc["nodes"][j]["name"] for j in skin["joints"]] == names
    assert skin["skeleton"] == 0 and doc["scenes"][0]["nodes"][0] == 0
    # The joints hang under node 0 as the Skeleton's topology says.
    parents = UsdSkel.Topology(skel.GetJointsAttr().Get()).GetParentIndices()
    parent_of = {c: i for i, n in enumerate(doc["nodes"]) for c in n.get("children", [])}
    for k, j in enumerate(skin["joints"]):
        expected = 0 if parents[k] < 0 else skin["joints"][parents[k]]
        assert parent_of[j] == expected
    # inverseBindMatrices: the inverse of each joint's bind matrix (a translation here).
    ibm = accessor(doc, binary, skin["inverseBindMatrices"]).reshape(-1, 4, 4)
    bind = np.array(skel.GetBindTransformsAttr().Get())
    assert ibm.shape == (len(names), 4, 4)
    np.testing.assert_allclose(ibm[:, 3, :3], -bind[:, 3, :3], atol=1e-6)
    np.testing.assert_allclose(ibm[:, :3, :3], np.tile(np.eye(3), (len(names), 1, 1)))


def test_every_mesh_is_bound_rigidly(job: dict) -> None:
    res = job["glb"]
    doc, binary = read_asset(res.output)
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(res.stage.GetDefaultPrim())
    cache.Populate(root, Usd.PrimDefaultPredicate)
    binding = cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)[0]
    by_name = {n["name"]: n for n in doc["nodes"] if "mesh" in n}
    targets = binding.GetSkinningTargets()
    assert sorted(by_name) == sorted(t.GetPrim().GetName() for t in targets)
    for target in targets:
        node = by_name[target.GetPrim().GetName()]
        assert node["skin"] == 0 and node["name"] in [
            doc["nodes"][i]["name"] for i in doc["scenes"][0]["nodes"]
        ]
        prim = doc["meshes"][node["mesh"]]["primitives"][0]
        attrs = prim["attributes"]
        n = len(res.stage.GetPrimAtPath(target.GetPrim().GetPath()).GetAttribute("points").Get())
        joints = accessor(doc, binary, attrs["JOINTS_0"])
        weights = accessor(doc, binary, attrs["WEIGHTS_0"])
        assert joints.shape == weights.shape == (n, 4)
        assert doc["accessors"][attrs["JOINTS_0"]]["componentType"] == 5121  # unsigned byte
        np.testing.assert_array_equal(weights, np.tile([1.0, 0, 0, 0], (n, 1)))
        np.testing.assert_array_equal(joints[:, 1:], 0)
        idx, _ = target.ComputeVaryingJointInfluences(n)
        np.testing.assert_array_equal(joints[:, 0], np.array(idx))
        pos = doc["accessors"][attrs["POSITION"]]
        values = accessor(doc, binary, attrs["POSITION"])
        assert pos["min"] == values.min(axis=0).tolist()
        assert pos["max"] == values.max(axis=0).tolist()
        normals = accessor(doc, binary, attrs["NORMAL"])
        np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-6)
        assert {"TEXCOORD_0", "TEXCOORD_1"} <= set(attrs)


def test_animation_is_the_clip_in_seconds(job: dict) -> None:
    res = job["glb"]
    doc, binary = read_asset(res.output)
    clip = res.animated.retargeted.animation
    f, k = clip.n_frames, res.rig.n_joints
    (anim,) = doc["animations"]
    assert len(anim["channels"]) == 2 * k
    assert {s["interpolation"] for s in anim["samplers"]} == {"LINEAR"}
    assert len({s["input"] for s in anim["samplers"]}) == 1
    inp = anim["samplers"][0]["input"]
    times = accessor(doc, binary, inp)
    np.testing.assert_allclose(times, np.arange(f) / clip.fps, rtol=1e-6)
    assert doc["accessors"][inp]["min"] == [float(times[0])]
    assert doc["accessors"][inp]["max"] == [float(times[-1])]
    skin = doc["skins"][0]
    joint_node = {j: k_ for k_, j in enumerate(skin["joints"])}
    paths = {(joint_node[c["target"]["node"]], c["target"]["path"]) for c in anim["channels"]}
    assert paths == {(j, p) for j in range(k) for p in ("translation", "rotation")}
    for ch in anim["channels"]:
        j = joint_node[ch["target"]["node"]]
        out = accessor(doc, binary, anim["samplers"][ch["sampler"]]["output"])
        if ch["target"]["path"] == "rotation":
            q = clip.rotations[:, j] / np.linalg.norm(clip.rotations[:, j], axis=-1)[:, None]
            np.testing.assert_allclose(out, q, atol=1e-6)
        else:
            np.testing.assert_allclose(out, clip.translations[:, j], atol=1e-5)


@pytest.mark.parametrize("ext", ["glb", "gltf"])
def test_posed_skin_matches_usdskel(job: dict, ext: str) -> None:
    """glTF's skinning of the output at three frames against UsdSkel's of the stage."""
    res = job[ext]
    doc, binary = read_asset(res.output)
    f = res.animated.retargeted.animation.n_frames
    frames = [0, f // 2, f - 1]
    expected = usdskel_points(res.stage, frames)
    to_gltf = _conversion(res.stage)
    rest = np.concatenate([v for v in skinned_points(doc, binary, None).values()])
    height = float(np.ptp(rest[:, 1]))
    worst = 0.0
    for frame in frames:
        got = skinned_points(doc, binary, frame)
        for name, pts in got.items():
            worst = max(worst, float(np.abs(pts - expected[f"{frame}/{name}"] @ to_gltf.T).max()))
    assert worst < TOLERANCE * height, f"{worst:.3g} vs height {height:.3g}"


def test_z_up_centimetres_become_y_up_metres(job: dict) -> None:
    """A Z-up stage in centimetres: the data is converted, and the pose still agrees."""
    res = job["glb"]
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.ImportFromString(res.stage.GetRootLayer().ExportToString())
    layer.pseudoRoot.SetInfo("upAxis", "Z")
    layer.pseudoRoot.SetInfo("metersPerUnit", 0.01)
    stage = Usd.Stage.Open(layer)
    asset = stage_to_gltf(stage, res.rig.model.scene.look)
    doc, binary = asset.document, asset.binary
    to_gltf = _conversion(stage)
    f = res.animated.retargeted.animation.n_frames
    frames = [0, f // 2, f - 1]
    expected = usdskel_points(stage, frames)
    rest = np.concatenate([v for v in skinned_points(doc, binary, None).values()])
    height = float(np.ptp(rest[:, 1]))
    # The stage's Z (its up axis now) is glTF's Y, in metres.
    usd_rest = np.concatenate(
        [np.array(p.GetAttribute("points").Get()) for p in stage.Traverse() if p.IsA("Mesh")]
    )
    assert height == pytest.approx(0.01 * np.ptp(usd_rest[:, 2]), rel=1e-6)
    for frame in frames:
        for name, pts in skinned_points(doc, binary, frame).items():
            diff = np.abs(pts - expected[f"{frame}/{name}"] @ to_gltf.T).max()
            assert diff < TOLERANCE * height, (frame, name, diff)


def test_materials_carry_the_look(job: dict) -> None:
    doc, _ = read_asset(job["glb"].output)
    mats = {m["name"]: m for m in doc["materials"]}
    assert list(mats) == ["Body Paint", "Leaf", "Glass"]
    body, leaf, glass = mats["Body Paint"], mats["Leaf"], mats["Glass"]
    pbr = body["pbrMetallicRoughness"]
    assert pbr["baseColorFactor"] == pytest.approx([0.9, 0.8, 0.7, 1.0])
    assert (pbr["metallicFactor"], pbr["roughnessFactor"]) == (0.25, 0.75)
    ktt = pbr["baseColorTexture"]["extensions"]["KHR_texture_transform"]
    assert ktt["offset"] == pytest.approx(TRANSFORM["offset"])
    assert ktt["scale"] == pytest.approx(TRANSFORM["scale"])
    assert ktt["rotation"] == pytest.approx(TRANSFORM["rotation"])
    assert "metallicRoughnessTexture" in pbr
    assert body["normalTexture"]["scale"] == 0.5 and body["normalTexture"]["texCoord"] == 1
    # emissiveFactor (0.1, 0.2, 0.3) x strength 2 stays under 1: no extension is needed.
    assert body["emissiveFactor"] == pytest.approx([0.2, 0.4, 0.6])
    assert "extensions" not in body
    assert body["alphaMode"] == "OPAQUE" and body["doubleSided"] is False
    assert leaf["alphaMode"] == "MASK" and leaf["alphaCutoff"] == pytest.approx(0.3)
    assert leaf["doubleSided"] is True
    assert leaf["pbrMetallicRoughness"]["baseColorTexture"]["texCoord"] == 1
    assert glass["alphaMode"] == "BLEND" and "alphaCutoff" not in glass
    assert glass["pbrMetallicRoughness"]["baseColorFactor"] == pytest.approx([0.2, 0.4, 0.6, 0.4])
    assert "occlusionTexture" not in glass  # its image is missing: the factors stand alone
    assert doc["extensionsUsed"] == ["KHR_texture_transform"]
    # The clamp / mirror sampler of texture 0, the default one of texture 1.
    assert {(s["wrapS"], s["wrapT"]) for s in doc["samplers"]} == {(33071, 33648), (10497, 10497)}
    # Every mesh's material is its source prim's.
    scene = job["glb"].rig.model.scene
    names = ["Body Paint", "Leaf", "Glass"]
    stage = job["glb"].stage
    for node in (n for n in doc["nodes"] if "mesh" in n):
        prim = next(p for p in stage.Traverse() if p.GetName() == node["name"] and p.IsA("Mesh"))
        i = scene.prims.paths.index(prim.GetAttribute("usdrig:sourcePrim").Get())
        material = doc["meshes"][node["mesh"]]["primitives"][0]["material"]
        assert doc["materials"][material]["name"] == names[int(scene.look.prim_material[i])]


def test_vertex_colours_are_color_0(job: dict) -> None:
    doc, binary = read_asset(job["glb"].output)
    scene = job["glb"].rig.model.scene
    colored = [p for p, has in zip(scene.prims.paths, scene.look.prim_color, strict=True) if has]
    assert colored
    with_color = [m for m in doc["meshes"] if "COLOR_0" in m["primitives"][0]["attributes"]]
    assert len(with_color) == len(colored)
    rgba = accessor(doc, binary, with_color[0]["primitives"][0]["attributes"]["COLOR_0"])
    np.testing.assert_allclose(rgba, np.tile([0.2, 0.5, 0.8, 0.9], (len(rgba), 1)), atol=1e-6)


def test_images_embedded_in_glb_and_beside_gltf(job: dict) -> None:
    doc, binary = read_asset(job["glb"].output)
    assert [i.get("mimeType") for i in doc["images"]] == ["image/png", "image/png"]
    views = [doc["bufferViews"][i["bufferView"]] for i in doc["images"]]
    got = [binary[v["byteOffset"] : v["byteOffset"] + v["byteLength"]] for v in views]
    assert got == [IMAGE_0, IMAGE_1]
    out = job["gltf"].output
    doc, _ = read_asset(out)
    uris = [i["uri"] for i in doc["images"]]
    assert uris == ["robot_textures/image00_paint.png", "robot_textures/image01.png"]
    assert [(out.parent / u).read_bytes() for u in uris] == [IMAGE_0, IMAGE_1]


@pytest.mark.parametrize("ext", ["glb", "gltf"])
def test_khronos_validator_finds_no_error(job: dict, ext: str, gltf_validator) -> None:
    report = gltf_validator(job[ext].output)
    assert report["issues"]["numErrors"] == 0, gltf_errors(report)
    info = report["info"]
    assert info["hasSkins"] and info["hasTextures"] and info["animationCount"] == 1
    assert info["materialCount"] == 3


def test_same_inputs_same_bytes(job: dict, tmp_path: Path) -> None:
    for ext in ("glb", "gltf"):
        again = api.rig(job["model"], job["walk"], output=tmp_path / f"robot.{ext}").output
        assert again.read_bytes() == job[ext].output.read_bytes(), ext
    first, second = job["gltf"].output.parent, tmp_path
    for rel in ("robot.bin", "robot_textures/image00_paint.png", "robot_textures/image01.png"):
        assert (first / rel).read_bytes() == (second / rel).read_bytes(), rel


def test_rig_without_motion_is_a_skin_without_animation(job: dict, tmp_path: Path, gltf_validator):
    out = tmp_path / "robot_rig.glb"
    assert cli.main(["rig", str(job["model"]), str(out), "--quiet"]) == 0
    doc, _ = read_asset(out)
    assert "animations" not in doc and len(doc["skins"]) == 1
    assert gltf_validator(out)["issues"]["numErrors"] == 0


def test_as_layer_refuses_gltf(job: dict, tmp_path: Path) -> None:
    with pytest.raises(OutputPathError, match="glTF cannot"):
        api.rig(job["model"], output=tmp_path / "layer.glb", as_layer=True)
    assert not (tmp_path / "layer.glb").exists()


def test_unknown_extension_names_gltf(tmp_path: Path, job: dict) -> None:
    with pytest.raises(OutputPathError, match=r"\.glb / \.gltf"):
        api.rig(job["model"], output=tmp_path / "robot.fbx")


def test_failed_write_leaves_the_previous_output(job: dict, tmp_path: Path, monkeypatch) -> None:
    """The main file's rename fails (a full disk): the earlier output, whole, is still there.

    For a ``.gltf`` that includes its ``.bin`` and images, which are written
    first and get their previous bytes back.
    """
    import os

    replace = os.replace
    for ext in ("glb", "gltf"):
        folder = tmp_path / ext
        folder.mkdir()
        out = folder / f"robot.{ext}"
        api.rig(job["model"], output=out)  # the rest pose: a different .bin than the job's
        before = {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}

        def failing(src, dst, _out=out):
            if Path(dst) == _out:
                raise OSError(28, "No space left on device")
            return replace(src, dst)

        with monkeypatch.context() as m:
            m.setattr(os, "replace", failing)
            with pytest.raises(OutputPathError, match="No space left"):
                api.rig(job["model"], job["walk"], output=out)
        after = {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}
        assert after == before, ext


def test_emissive_over_one_gets_a_strength() -> None:
    mat = Material(name="Lamp", where="materials[0]", emissive=(4.0, 2.0, 1.0))
    used: set[str] = set()
    out = _material_json(mat, {}, used)
    assert out["emissiveFactor"] == [1.0, 0.5, 0.25]
    assert out["extensions"] == {"KHR_materials_emissive_strength": {"emissiveStrength": 4.0}}
    assert used == {"KHR_materials_emissive_strength"}


def test_real_model_passes_the_validator(shared_data: Path, tmp_path: Path, gltf_validator):
    """RobotExpressive with the Bandai walk: the main job to .glb, zero validator errors."""
    model = shared_data / "meshes" / "robot-expressive" / "RobotExpressive.glb"
    clip = shared_data / "motion" / "clips" / "bandai_walk_active.bvh"
    res = api.rig(model, clip, output=tmp_path / "robot_expressive.glb")
    report = gltf_validator(res.output)
    assert report["issues"]["numErrors"] == 0, gltf_errors(report)
    assert report["info"]["animationCount"] == 1 and report["info"]["hasSkins"]
    doc, binary = read_asset(res.output)
    f = res.animated.retargeted.animation.n_frames
    expected = usdskel_points(res.stage, [f // 2])
    rest = np.concatenate([v for v in skinned_points(doc, binary, None).values()])
    height = float(np.ptp(rest[:, 1]))
    for name, pts in skinned_points(doc, binary, f // 2).items():
        diff = np.abs(pts - expected[f"{f // 2}/{name}"] @ _conversion(res.stage).T).max()
        assert diff < TOLERANCE * height, (name, diff)


def test_main_job_cli_writes_glb_and_its_preview(job: dict, tmp_path: Path) -> None:
    out, png = tmp_path / "robot_walk.glb", tmp_path / "robot_walk.png"
    args = [str(job["model"]), str(job["walk"]), str(out), "--preview", str(png), "--quiet"]
    assert cli.main(args) == 0
    assert out.read_bytes() == job["glb"].output.read_bytes()
    assert png.stat().st_size > 0


def test_names_with_spaces_are_uri_escaped(job: dict, tmp_path: Path, gltf_validator) -> None:
    out = api.rig(job["model"], output=tmp_path / "my robot.gltf").output
    doc, _ = read_asset(out)
    assert doc["buffers"][0]["uri"] == "my%20robot.bin"
    assert doc["images"][0]["uri"] == "my%20robot_textures/image00_paint.png"
    assert (tmp_path / "my robot_textures" / "image00_paint.png").read_bytes() == IMAGE_0
    assert gltf_validator(out)["issues"]["numErrors"] == 0


def test_usd_model_to_gltf_keeps_its_display_colours(
    shared_data: Path, tmp_path: Path, gltf_validator
) -> None:
    """A USD input (no glTF look): constant displayColor becomes a material of that colour."""
    model = shared_data / "meshes" / "usd-mini-car-kit" / "assets" / "vehicles" / "tractor"
    res = api.rig(model / "asset" / "tractorFullAsset.usda", output=tmp_path / "tractor.gltf")
    report = gltf_validator(res.output)
    assert report["issues"]["numErrors"] == 0, gltf_errors(report)
    doc, _ = read_asset(res.output)
    colours = {
        tuple(np.round(np.array(p.GetAttribute("primvars:displayColor").Get()[0], float), 6))
        for p in res.stage.Traverse()
        if p.IsA("Mesh")
    }
    written = {
        tuple(np.round(np.array(m["pbrMetallicRoughness"]["baseColorFactor"][:3], float), 6))
        for m in doc.get("materials", [])
    }
    assert written == colours - {(1.0, 1.0, 1.0)}
