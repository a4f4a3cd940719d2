"""The rig as a layer over an untouched USD input (``usdrig.usd.layer``)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt
from scipy.spatial.transform import Rotation

from conftest import skinned_world
from usdrig import api
from usdrig.checks.validate import Finding, validate_stage
from usdrig.errors import InputError, OutputError, UsdInputError
from usdrig.io.usd import read_usd
from usdrig.motion.animation import RigAnimation
from usdrig.rig import components
from usdrig.rig.rigged import Rig, rest_translations
from usdrig.usd import schema
from usdrig.usd.layer import rig_layer, write_rig_layer

# A unit box: 8 corners, 12 outward-facing triangles (as 6 quads here).
CORNERS = [(x, y, z) for x in (0, 1) for y in (0, 1) for z in (0, 1)]
QUADS = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]

TRACTOR = "meshes/usd-mini-car-kit/assets/vehicles/tractor/asset/tractorFullAsset.usda"


def add_boxes(
    stage: Usd.Stage, path: str, offsets: list[tuple[float, float, float]], extra_point=False
) -> UsdGeom.Mesh:
    """One Mesh of separate unit boxes at *offsets*; optionally a point no face uses."""
    pts = [Gf.Vec3f(*(np.add(c, o))) for o in offsets for c in CORNERS]
    if extra_point:
        pts.append(Gf.Vec3f(9.0, 9.0, 9.0))
    idx = [i + 8 * b for b in range(len(offsets)) for q in QUADS for i in q]
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray(pts))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4] * (6 * len(offsets))))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray(idx))
    return mesh


def write_model(path: Path) -> Path:
    """/Model (moved and turned), Body box (own transform), Arm: one Mesh of two boxes.

    The arm Mesh's two boxes are two components (islands); the arm's Mesh has
    a point no face uses, so point indices of the Mesh and of its triangles differ.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    root = UsdGeom.Xform.Define(stage, "/Model")
    root.AddTranslateOp().Set(Gf.Vec3d(10.0, 0.0, -2.0))
    root.AddRotateYOp().Set(30.0)
    stage.SetDefaultPrim(root.GetPrim())
    body = add_boxes(stage, "/Model/Body", [(0.0, 0.0, 0.0)])
    body.AddScaleOp().Set(Gf.Vec3f(1.0, 2.0, 1.0))
    arm = UsdGeom.Xform.Define(stage, "/Model/ArmGroup")
    arm.AddTranslateOp().Set(Gf.Vec3d(1.05, 0.0, 0.0))
    add_boxes(stage, "/Model/ArmGroup/Arm", [(0.0, 0.0, 0.0), (1.05, 0.0, 0.0)], extra_point=True)
    stage.GetRootLayer().Save()
    return path


def box_rig(model_path: Path) -> Rig:
    """root (body) -> arm -> hand: each box of the model on its own joint, by position."""
    model = components.split(read_usd(model_path))
    assert model.n_components == 3
    scene = model.scene
    # Box order along the model's turned x axis: body, arm, hand.
    axis = np.array([np.cos(np.radians(30.0)), 0.0, -np.sin(np.radians(30.0))])
    c = model.n_components
    centre = np.zeros((c, 3))
    np.add.at(centre, model.tri_component, scene.points[scene.triangles].mean(axis=1))
    centre /= np.bincount(model.tri_component, minlength=c)[:, None]
    order = np.argsort(centre @ axis)
    comp_joint = np.empty(c, np.int64)
    comp_joint[order] = np.arange(c)
    return Rig(
        model=model,
        joint_names=("root", "arm", "hand"),
        joint_parents=np.array([-1, 0, 1]),
        joint_positions=centre[order],
        component_joint=comp_joint,
        info={"epsilon": 0.005},
    )


def new_findings(stage: Usd.Stage, input_path: Path) -> list[Finding]:
    return api.new_findings(stage, input_path)


def digest(paths: list[str]) -> dict[str, str]:
    return {p: hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in paths}


def used_files(path: Path) -> list[str]:
    stage = Usd.Stage.Open(str(path))
    return sorted(lay.realPath for lay in stage.GetUsedLayers() if lay.realPath)


def bound_meshes(stage: Usd.Stage) -> dict[str, Usd.Prim]:
    return {
        str(p.GetPath()): p
        for p in stage.Traverse()
        if p.IsA(UsdGeom.Mesh) and p.HasAPI(UsdSkel.BindingAPI)
    }


def authored_world(stage: Usd.Stage, path: str) -> np.ndarray:
    prim = stage.GetPrimAtPath(path)
    m = np.array(UsdGeom.XformCache().GetLocalToWorldTransform(prim))
    p = np.asarray(UsdGeom.Mesh(prim).GetPointsAttr().Get(), np.float64)
    return p @ m[:3, :3] + m[3, :3]


# -- the layer on a stage built in code ------------------------------------------------


@pytest.fixture
def model(tmp_path: Path) -> Path:
    return write_model(tmp_path / "in" / "model.usda")


@pytest.fixture
def outdir(tmp_path: Path) -> Path:
    (tmp_path / "out").mkdir()
    return tmp_path / "out"


def test_layer_holds_only_the_rig_and_sublayers_the_input(model: Path, outdir: Path) -> None:
    before = model.read_bytes()
    out = write_rig_layer(box_rig(model), model, outdir / "rig.usda")
    assert model.read_bytes() == before
    layer = Sdf.Layer.FindOrOpen(str(out.path))
    assert list(layer.subLayerPaths) == ["../in/model.usda"]
    assert layer.defaultPrim == "Model"
    assert layer.pseudoRoot.GetInfo("upAxis") == "Y"
    assert layer.pseudoRoot.GetInfo("metersPerUnit") == 1.0
    root = layer.GetPrimAtPath("/Model")
    assert root.specifier == Sdf.SpecifierOver and root.typeName == "SkelRoot"
    # No geometry is copied: the layer has no points and no topology anywhere.
    props: list[str] = []
    layer.Traverse("/", lambda p: props.append(p.name) if p.IsPropertyPath() else None)
    assert "points" not in props and "faceVertexIndices" not in props
    assert {"primvars:skel:jointIndices", "primvars:skel:geomBindTransform"} <= set(props)
    mesh_specs = [layer.GetPrimAtPath(p) for p in ("/Model/Body", "/Model/ArmGroup/Arm")]
    assert all(s.specifier == Sdf.SpecifierOver and not s.typeName for s in mesh_specs)


def test_composed_meshes_keep_their_paths_and_are_bound(model: Path, outdir: Path) -> None:
    out = write_rig_layer(box_rig(model), model, outdir / "rig.usda")
    stage = Usd.Stage.Open(str(out.path))
    assert stage.GetDefaultPrim().IsA(UsdSkel.Root)
    assert stage.GetDefaultPrim().HasAPI(schema.PROVENANCE_API)
    meshes = bound_meshes(stage)
    assert sorted(meshes) == ["/Model/ArmGroup/Arm", "/Model/Body"]
    for prim in meshes.values():
        assert UsdSkel.BindingAPI(prim).GetSkeletonRel().GetTargets() == ["/Model/Skeleton"]
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(out.skeleton_path))
    assert list(skel.GetJointsAttr().Get()) == ["root", "root/arm", "root/arm/hand"]


def test_rest_pose_skinning_gives_the_input_points(model: Path, outdir: Path) -> None:
    out = write_rig_layer(box_rig(model), model, outdir / "rig.usda")
    stage = Usd.Stage.Open(str(out.path))
    skinned = skinned_world(stage, Usd.TimeCode.Default())
    assert sorted(skinned) == ["/Model/ArmGroup/Arm", "/Model/Body"]
    for path, pts in skinned.items():
        np.testing.assert_allclose(pts, authored_world(stage, path), atol=1e-5)
    # UsdSkel's own baking (points and transforms as a renderer would show
    # them) leaves every point where the input draws it.
    want = {path: authored_world(stage, path) for path in skinned}
    stage.SetEditTarget(stage.GetSessionLayer())
    assert UsdSkel.BakeSkinning(stage.Traverse())
    for path, pts in want.items():
        np.testing.assert_allclose(authored_world(stage, path), pts, atol=1e-5)


def test_joint_influences_follow_the_authored_points(model: Path, outdir: Path) -> None:
    rig = box_rig(model)
    out = write_rig_layer(rig, model, outdir / "rig.usda")
    stage = Usd.Stage.Open(str(out.path))
    body = UsdSkel.BindingAPI(stage.GetPrimAtPath("/Model/Body"))
    assert body.GetJointIndicesPrimvar().GetInterpolation() == UsdGeom.Tokens.constant
    assert list(body.GetJointIndicesPrimvar().Get()) == [0]
    arm = UsdSkel.BindingAPI(stage.GetPrimAtPath("/Model/ArmGroup/Arm"))
    pv = arm.GetJointIndicesPrimvar()
    assert pv.GetInterpolation() == UsdGeom.Tokens.vertex and pv.GetElementSize() == 1
    # 17 authored points: the arm box (joint 1), the hand box (joint 2), and
    # the point no face uses, which follows the Mesh's first triangle (joint 1).
    assert list(pv.Get()) == [1] * 8 + [2] * 8 + [1]
    assert list(arm.GetJointWeightsPrimvar().Get()) == [1.0] * 17


def test_layer_validates_and_is_byte_identical(model: Path, outdir: Path) -> None:
    a = write_rig_layer(box_rig(model), model, outdir / "a.usda")
    b = write_rig_layer(box_rig(model), model, outdir / "b.usda")
    assert a.path.read_bytes() == b.path.read_bytes()
    assert new_findings(Usd.Stage.Open(str(a.path)), model) == []
    assert [f.one_line() for f in validate_stage(a.stage)] == []
    c = write_rig_layer(box_rig(model), model, outdir / "c.usdc")
    d = write_rig_layer(box_rig(model), model, outdir / "d.usdc")
    assert c.path.read_bytes() == d.path.read_bytes()


def test_in_memory_layer_composes_with_an_absolute_sublayer(model: Path) -> None:
    built = rig_layer(box_rig(model), model)
    assert list(built.stage.GetRootLayer().subLayerPaths) == [model.resolve().as_posix()]
    assert sorted(bound_meshes(built.stage)) == ["/Model/ArmGroup/Arm", "/Model/Body"]


def test_animation_moves_the_input_meshes(model: Path, tmp_path: Path) -> None:
    rig = box_rig(model)
    k, frames = rig.n_joints, 3
    t = np.tile(rest_translations(rig), (frames, 1, 1))
    q = np.zeros((frames, k, 4))
    q[..., 3] = 1.0
    q[:, 1] = Rotation.from_euler("y", [[0.0], [45.0], [90.0]], degrees=True).as_quat()
    anim = RigAnimation(t, q, np.ones((frames, k, 3)), fps=24.0, source_joints=("", "Arm", ""))
    out = write_rig_layer(rig, model, tmp_path / "rig.usda", animation=anim, source_motion="a.bvh")
    stage = Usd.Stage.Open(str(out.path))
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 2.0)
    skel = stage.GetPrimAtPath(out.skeleton_path)
    assert skel.HasAPI(schema.MAPPING_API)
    assert list(skel.GetAttribute(schema.SOURCE_JOINTS).Get()) == ["", "Arm", ""]
    assert stage.GetDefaultPrim().GetAttribute(schema.SOURCE_MOTION).Get() == "a.bvh"
    pivot = rig.joint_positions[1]
    rest = authored_world(stage, "/Model/ArmGroup/Arm")
    turned = skinned_world(stage, Usd.TimeCode(2))["/Model/ArmGroup/Arm"]
    want = Rotation.from_euler("y", 90.0, degrees=True).apply(rest - pivot) + pivot
    np.testing.assert_allclose(turned[:16], want[:16], atol=1e-4)  # every face's point
    body = skinned_world(stage, Usd.TimeCode(2))["/Model/Body"]
    np.testing.assert_allclose(body, authored_world(stage, "/Model/Body"), atol=1e-5)
    assert new_findings(stage, model) == []


def test_instances_are_expanded_so_each_follows_its_joint(tmp_path: Path) -> None:
    path = tmp_path / "instanced.usda"
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    proto = stage.CreateClassPrim("/_proto")
    add_boxes(stage, "/_proto/Geo", [(0.0, 0.0, 0.0)])
    root = UsdGeom.Xform.Define(stage, "/Robot")
    stage.SetDefaultPrim(root.GetPrim())
    for i, name in enumerate(("A", "B")):
        inst = UsdGeom.Xform.Define(stage, f"/Robot/{name}")
        inst.GetPrim().GetInherits().AddInherit(proto.GetPath())
        inst.GetPrim().SetInstanceable(True)
        inst.AddTranslateOp().Set(Gf.Vec3d(1.02 * i, 0.0, 0.0))
    stage.GetRootLayer().Save()
    model = components.split(read_usd(path), "prims")
    assert model.scene.prims.paths == ("/Robot/A/Geo", "/Robot/B/Geo")
    rig = Rig(
        model=model,
        joint_names=("root", "b"),
        joint_parents=np.array([-1, 0]),
        joint_positions=np.array([[0.5, 0.5, 0.5], [1.52, 0.5, 0.5]]),
        component_joint=np.array([0, 1]),
    )
    out = write_rig_layer(rig, path, tmp_path / "rig.usda")
    assert out.warnings and "made 2 instanceable prims non-instanceable" in out.warnings[0]
    composed = Usd.Stage.Open(str(out.path))
    assert not composed.GetPrimAtPath("/Robot/A").IsInstance()
    meshes = bound_meshes(composed)
    assert sorted(meshes) == ["/Robot/A/Geo", "/Robot/B/Geo"]
    idx = [
        list(UsdSkel.BindingAPI(meshes[p]).GetJointIndicesPrimvar().Get()) for p in sorted(meshes)
    ]
    assert idx == [[0], [1]]
    for p, pts in skinned_world(composed, Usd.TimeCode.Default()).items():
        np.testing.assert_allclose(pts, authored_world(composed, p), atol=1e-5)
    assert new_findings(composed, path) == []
    assert Usd.Stage.Open(str(path)).GetPrimAtPath("/Robot/A").IsInstance()  # input untouched


# -- refusals ----------------------------------------------------------------------------


def test_rigged_input_is_refused(tmp_path: Path, model: Path) -> None:
    rig = box_rig(model)
    stage = Usd.Stage.Open(str(model))
    UsdSkel.Skeleton.Define(stage, "/Model/Skel")
    stage.GetRootLayer().Save()
    with pytest.raises(UsdInputError) as err:
        rig_layer(rig, model)
    msg = str(err.value)
    assert msg.startswith(f"{model}: </Model/Skel>: the input has a UsdSkel rig already")
    assert "without --as-layer" in msg


def test_rig_of_another_file_is_refused(tmp_path: Path, model: Path) -> None:
    other = write_model(tmp_path / "other" / "model.usda")
    with pytest.raises(UsdInputError, match="the rig was made from .*in/model.usda, not from"):
        rig_layer(box_rig(model), other)


def test_meshes_under_several_roots_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "two_roots.usda"
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    add_boxes(stage, "/A/Geo", [(0.0, 0.0, 0.0)])
    add_boxes(stage, "/B/Geo", [(1.02, 0.0, 0.0)])
    stage.GetRootLayer().Save()
    model = components.split(read_usd(path), "prims")
    rig = Rig(
        model=model,
        joint_names=("root", "b"),
        joint_parents=np.array([-1, 0]),
        joint_positions=np.zeros((2, 3)),
        component_joint=np.array([0, 1]),
    )
    with pytest.raises(UsdInputError, match="under several root prims"):
        rig_layer(rig, path)


def test_bad_output_is_refused_before_any_work(model: Path, tmp_path: Path) -> None:
    with pytest.raises(OutputError, match="unknown output extension"):
        write_rig_layer(box_rig(model), model, tmp_path / "rig.txt")


# -- through the API, on the shared USD models ----------------------------------------


def test_api_as_layer_on_the_usd_tractor(shared_data: Path, tmp_path: Path) -> None:
    tractor = shared_data / TRACTOR
    files = used_files(tractor)
    before = digest(files)
    out = tmp_path / "tractor_rig.usda"
    res = api.rig(tractor, output=out, options=api.Options(components="prims"), as_layer=True)
    assert digest(files) == before  # every layer of the input is untouched
    assert res.output == out and res.rig.model.n_components == 6
    stage = Usd.Stage.Open(str(out))
    assert stage.GetDefaultPrim().GetPath() == "/tractor"
    assert stage.GetDefaultPrim().IsA(UsdSkel.Root)
    meshes = bound_meshes(stage)
    assert sorted(meshes) == sorted(res.rig.model.scene.prims.paths)
    assert len(meshes) == 6
    for path, pts in skinned_world(stage, Usd.TimeCode.Default()).items():
        want = authored_world(stage, path)
        np.testing.assert_allclose(pts, want, atol=1e-6 * np.abs(want).max())
    # The input's own findings (its textures are absent on purpose) are not ours.
    assert new_findings(stage, tractor) == []
    prov = schema.read_provenance(stage.GetDefaultPrim())
    assert prov is not None and prov.component_mode == "prims" and prov.component_count == 6
    again = api.rig(
        tractor, output=tmp_path / "again.usda", options=api.Options(components="prims"),
        as_layer=True,
    )  # fmt: skip
    assert again.output.read_bytes() == out.read_bytes()


def test_api_as_layer_refuses_brainstem_usdz(shared_data: Path, tmp_path: Path) -> None:
    brainstem = shared_data / "meshes/brainstem/BrainStem.usdz"
    out = tmp_path / "brainstem_rig.usda"
    with pytest.raises(UsdInputError) as err:
        api.rig(brainstem, output=out, as_layer=True)
    msg = str(err.value)
    assert msg.startswith(f"{brainstem}: </BrainStem/")
    assert "the input has a UsdSkel rig already (2 SkelRoot and Skeleton prims)" in msg
    assert not out.exists()


def test_api_as_layer_needs_a_usd_file(tmp_path: Path) -> None:
    from usdrig.demo import write_demo_inputs

    robot, _ = write_demo_inputs(tmp_path)
    with pytest.raises(InputError, match="a rig layer goes over a USD file, and this model is glb"):
        api.rig(robot, as_layer=True)
