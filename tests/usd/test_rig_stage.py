"""Rig -> UsdSkel (``usdrig.usd.rig_stage``): boxes built in code, checked through UsdSkel."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdSkel, Vt
from scipy.spatial.transform import Rotation

from conftest import rigeval
from usdrig.checks.validate import errors, validate_file, validate_stage
from usdrig.errors import OutputError
from usdrig.io.scene import PrimInfo, Scene
from usdrig.motion.animation import RigAnimation
from usdrig.rig import components
from usdrig.rig.components import Model
from usdrig.rig.rigged import Rig, rest_translations
from usdrig.usd.rig_stage import (
    SOURCE_JOINTS_ATTR,
    SOURCE_PRIM_ATTR,
    mesh_names,
    rig_to_stage,
    write_rig,
)
from usdrig.usd.stage import save_stage

# A unit box: 8 corners, 12 outward-facing triangles.
BOX_POINTS = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
BOX_TRIS = np.array(
    [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
     [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
)  # fmt: skip

PATHS = (
    "nodes[0]:Body/primitives[0]",
    "nodes[1]:Arm/primitives[0]",
    "nodes[2]:Empty/primitives[0]",
)
COLORS = np.array([[1.0, 0.0, 0.0, 1.0], [0.0, 0.2, 1.0, 0.5], [1.0, 1.0, 1.0, 1.0]])
# Root inside the body, arm and hand pivots in the gaps between the boxes.
JOINT_POSITIONS = np.array([[0.5, 0.5, 0.5], [1.025, 0.5, 0.5], [2.075, 0.5, 0.5]])


def three_boxes(up_axis: str = "Y", mpu: float = 1.0) -> Scene:
    """Body box (prim 0), then arm and hand boxes (both in prim 1), in a row along +x.

    The boxes are 0.05 apart, so they are three components. Triangles are
    shuffled (seeded) so that prims interleave; one point is used by no
    triangle; prim 2 has no triangles.
    """
    offsets = np.array([[0.0, 0.0, 0.0], [1.05, 0.0, 0.0], [2.1, 0.0, 0.0]])
    points = np.concatenate([BOX_POINTS + o for o in offsets] + [np.full((1, 3), 9.0)])
    tris = np.concatenate([BOX_TRIS + 8 * b for b in range(3)])
    tri_prim = np.repeat([0, 1, 1], 12)
    perm = np.random.default_rng(7).permutation(len(tris))
    return Scene(
        points=points,
        triangles=tris[perm],
        tri_prim=tri_prim[perm].astype(np.int64),
        prims=PrimInfo(paths=PATHS, materials=("red", "blue", "white"), colors=COLORS),
        up_axis=up_axis,
        meters_per_unit=mpu,
        file="/some/where/three_boxes.glb",
        format="glb",
    )


def three_joint_rig(scene: Scene | None = None) -> Rig:
    """root (body) -> arm -> hand, each box on its own joint."""
    model = components.split(scene or three_boxes())
    assert model.n_components == 3
    # Components are numbered by first triangle; find each one's box by position.
    scene = model.scene
    box_of_tri = (scene.points[scene.triangles].mean(axis=1)[:, 0] // 1.05).astype(np.int64)
    comp_box = np.zeros(3, np.int64)
    comp_box[model.tri_component] = box_of_tri
    return Rig(
        model=model,
        joint_names=("root", "arm", "hand"),
        joint_parents=np.array([-1, 0, 1]),
        joint_positions=JOINT_POSITIONS.copy(),
        component_joint=comp_box,  # box b on joint b
    )


def skinned(stage: Usd.Stage, time: Usd.TimeCode) -> dict[str, np.ndarray]:
    """Skinned points of every bound Mesh at *time*, computed by UsdSkel."""
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetDefaultPrim())
    cache.Populate(root, Usd.PrimDefaultPredicate)
    out = {}
    for binding in cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate):
        sq = cache.GetSkelQuery(binding.GetSkeleton())
        xf = sq.ComputeSkinningTransforms(time)
        for q in binding.GetSkinningTargets():
            pts = Vt.Vec3fArray(UsdGeom.Mesh(q.GetPrim()).GetPointsAttr().Get())
            assert q.ComputeSkinnedPoints(xf, pts, time)
            out[str(q.GetPrim().GetPath())] = np.asarray(pts, np.float64)
    return out


def mesh_prims(stage: Usd.Stage) -> list[Usd.Prim]:
    return [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]


def swing_animation(rig: Rig, joint: int, degrees: float, frames: int = 5) -> RigAnimation:
    """Rest pose with *joint* turning about +z from 0 to *degrees* over *frames*."""
    k = rig.n_joints
    t = np.tile(rest_translations(rig), (frames, 1, 1))
    q = np.zeros((frames, k, 4))
    q[..., 3] = 1.0
    angles = np.linspace(0.0, degrees, frames)
    q[:, joint] = Rotation.from_euler("z", angles[:, None], degrees=True).as_quat()
    return RigAnimation(
        translations=t,
        rotations=q,
        scales=np.ones((frames, k, 3)),
        fps=30.0,
        source_joints=("Hips", "LeftArm", ""),
    )


# -- layout -----------------------------------------------------------------------------


def test_stage_metadata_and_skeleton(tmp_path: Path) -> None:
    out = write_rig(three_joint_rig(three_boxes("Z", 0.01)), tmp_path / "rig.usda")
    stage = Usd.Stage.Open(str(out))
    root = stage.GetDefaultPrim()
    assert root.GetPath() == "/three_boxes" and root.IsA(UsdSkel.Root)
    assert UsdGeom.GetStageUpAxis(stage) == "Z"
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.01)
    assert not stage.HasAuthoredTimeCodeRange()
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/three_boxes/Skeleton"))
    assert list(skel.GetJointsAttr().Get()) == ["root", "root/arm", "root/arm/hand"]
    assert list(skel.GetJointNamesAttr().Get()) == ["root", "arm", "hand"]
    bind = np.array([np.array(m) for m in skel.GetBindTransformsAttr().Get()])
    rest = np.array([np.array(m) for m in skel.GetRestTransformsAttr().Get()])
    np.testing.assert_allclose(bind[:, :3, :3], np.tile(np.eye(3), (3, 1, 1)))
    np.testing.assert_allclose(bind[:, 3, :3], JOINT_POSITIONS)
    np.testing.assert_allclose(rest[:, 3, :3], [[0.5, 0.5, 0.5], [0.525, 0, 0], [1.05, 0, 0]])
    assert not skel.GetPrim().GetAttribute(SOURCE_JOINTS_ATTR)
    assert errors(validate_file(out)) == []


def test_root_name_is_made_valid() -> None:
    stage = rig_to_stage(three_joint_rig(), root_name="my rig")
    assert stage.GetDefaultPrim().GetPath() == "/my_rig"


def test_one_mesh_per_prim_with_its_triangles_in_order(tmp_path: Path) -> None:
    rig = three_joint_rig()
    scene = rig.model.scene
    stage = Usd.Stage.Open(str(write_rig(rig, tmp_path / "rig.usdc")))
    meshes = mesh_prims(stage)
    # The prim without triangles gets no Mesh.
    assert [str(p.GetPath()) for p in meshes] == [
        "/three_boxes/Geometry/Body_p0",
        "/three_boxes/Geometry/Arm_p0",
    ]
    for i, prim in enumerate(meshes):
        mesh = UsdGeom.Mesh(prim)
        assert prim.GetAttribute(SOURCE_PRIM_ATTR).Get() == PATHS[i]
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get())
        idx = np.asarray(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
        pts = np.asarray(mesh.GetPointsAttr().Get(), np.float64)
        want = scene.triangles[scene.tri_prim == i]
        assert (counts == 3).all() and len(counts) == len(want)
        np.testing.assert_allclose(pts[idx], scene.points[want], atol=1e-6)
        # Compact: exactly the points used, numbered in order of first use.
        assert len(pts) == len(np.unique(want))
        first_use = idx.ravel()[np.sort(np.unique(idx.ravel(), return_index=True)[1])]
        np.testing.assert_array_equal(first_use, np.arange(len(pts)))
        lo, hi = np.asarray(mesh.GetExtentAttr().Get())
        np.testing.assert_allclose(lo, pts.min(0))
        np.testing.assert_allclose(hi, pts.max(0))
        assert mesh.GetSubdivisionSchemeAttr().Get() == "none"
        assert mesh.GetOrientationAttr().Get() == "rightHanded"
        assert not prim.GetAttribute("xformOpOrder").HasAuthoredValue()


def test_display_colour_and_opacity() -> None:
    stage = rig_to_stage(three_joint_rig())
    body, arm = (UsdGeom.Mesh(p) for p in mesh_prims(stage))
    for mesh, rgba in ((body, COLORS[0]), (arm, COLORS[1])):
        pv = mesh.GetDisplayColorPrimvar()
        assert pv.GetInterpolation() == "constant"
        np.testing.assert_allclose(np.asarray(pv.Get())[0], rgba[:3], atol=1e-7)
    assert not body.GetDisplayOpacityPrimvar().HasAuthoredValue()
    op = arm.GetDisplayOpacityPrimvar()
    assert op.GetInterpolation() == "constant"
    assert list(op.Get()) == pytest.approx([0.5])


def test_binding_constant_where_one_joint_vertex_where_several() -> None:
    stage = rig_to_stage(three_joint_rig())
    body, arm = mesh_prims(stage)
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetDefaultPrim())
    cache.Populate(root, Usd.PrimDefaultPredicate)
    (binding,) = cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)
    assert binding.GetSkeleton().GetPath() == "/three_boxes/Skeleton"
    targets = {str(q.GetPrim().GetPath()): q for q in binding.GetSkinningTargets()}
    assert set(targets) == {str(body.GetPath()), str(arm.GetPath())}

    qb = targets[str(body.GetPath())]
    assert qb.IsRigidlyDeformed() and qb.GetInterpolation() == "constant"
    assert qb.GetNumInfluencesPerComponent() == 1
    assert list(qb.GetJointIndicesPrimvar().Get()) == [0]
    assert list(qb.GetJointWeightsPrimvar().Get()) == [1.0]

    qa = targets[str(arm.GetPath())]
    assert not qa.IsRigidlyDeformed() and qa.GetInterpolation() == "vertex"
    assert qa.GetNumInfluencesPerComponent() == 1
    ji = np.asarray(qa.GetJointIndicesPrimvar().Get())
    pts = np.asarray(UsdGeom.Mesh(arm).GetPointsAttr().Get())
    assert len(ji) == len(pts) == 16
    # Arm box (x < 2.075) on joint 1, hand box on joint 2.
    np.testing.assert_array_equal(ji, np.where(pts[:, 0] < 2.075, 1, 2))
    assert (np.asarray(qa.GetJointWeightsPrimvar().Get()) == 1.0).all()
    for prim in (body, arm):
        assert prim.HasAPI(UsdSkel.BindingAPI)
        rel = UsdSkel.BindingAPI(prim).GetSkeletonRel()
        assert rel.GetTargets() == ["/three_boxes/Skeleton"]


def test_skinned_rest_points_are_the_input_points() -> None:
    rig = three_joint_rig()
    scene = rig.model.scene
    stage = rig_to_stage(rig)
    pts = skinned(stage, Usd.TimeCode.Default())
    for i, prim in enumerate(mesh_prims(stage)):
        mesh = UsdGeom.Mesh(prim)
        idx = np.asarray(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
        want = scene.points[scene.triangles[scene.tri_prim == i]]
        np.testing.assert_allclose(pts[str(prim.GetPath())][idx], want, atol=1e-6)


def test_validators_find_nothing() -> None:
    rig = three_joint_rig()
    assert errors(validate_stage(rig_to_stage(rig))) == []
    findings = validate_stage(rig_to_stage(rig, animation=swing_animation(rig, 1, 90.0)))
    assert [f.one_line() for f in findings] == []


@pytest.mark.parametrize("ext", [".usda", ".usdc"])
def test_output_is_byte_identical_across_runs(tmp_path: Path, ext: str) -> None:
    rig = three_joint_rig()
    anim = swing_animation(rig, 1, 45.0)
    a = write_rig(rig, tmp_path / f"a{ext}", animation=anim).read_bytes()
    b = write_rig(three_joint_rig(), tmp_path / f"b{ext}", animation=anim).read_bytes()
    assert a == b and len(a) > 1000


# -- animation --------------------------------------------------------------------------


def test_animation_rotates_a_joint_about_its_pivot(tmp_path: Path) -> None:
    rig = three_joint_rig()
    scene = rig.model.scene
    out = write_rig(rig, tmp_path / "anim.usda", animation=swing_animation(rig, 1, 90.0))
    stage = Usd.Stage.Open(str(out))
    assert stage.GetTimeCodesPerSecond() == 30.0 and stage.GetFramesPerSecond() == 30.0
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 4.0)
    skel = stage.GetPrimAtPath("/three_boxes/Skeleton")
    anim_rel = UsdSkel.BindingAPI(skel).GetAnimationSourceRel()
    assert anim_rel.GetTargets() == ["/three_boxes/Skeleton/Animation"]
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/three_boxes/Skeleton/Animation"))
    assert anim.GetRotationsAttr().GetTimeSamples() == [0.0, 1.0, 2.0, 3.0, 4.0]
    src = skel.GetAttribute(SOURCE_JOINTS_ATTR)
    # Declared by usdrig's schema, so not custom.
    assert not src.IsCustom() and src.GetVariability() == Sdf.VariabilityUniform
    assert skel.GetPrim().HasAPI("UsdrigSkeletonMappingAPI")
    assert list(src.Get()) == ["Hips", "LeftArm", ""]

    body, arm = mesh_prims(stage)
    idx = np.asarray(UsdGeom.Mesh(arm).GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
    rest = scene.points[scene.triangles[scene.tri_prim == 1]]  # arm and hand boxes
    body_rest = np.asarray(UsdGeom.Mesh(body).GetPointsAttr().Get(), np.float64)
    pivot = JOINT_POSITIONS[1]
    for frame, angle in enumerate(np.linspace(0.0, 90.0, 5)):
        pts = skinned(stage, Usd.TimeCode(frame))
        r = Rotation.from_euler("z", angle, degrees=True)
        want = r.apply((rest - pivot).reshape(-1, 3)).reshape(rest.shape) + pivot
        np.testing.assert_allclose(pts[str(arm.GetPath())][idx], want, atol=1e-5)
        np.testing.assert_allclose(pts[str(body.GetPath())], body_rest, atol=1e-6)


def test_animation_must_match_the_rig() -> None:
    rig = three_joint_rig()
    anim = swing_animation(rig, 1, 10.0)
    short = RigAnimation(anim.translations[:, :2], anim.rotations[:, :2], anim.scales[:, :2], 30.0)
    with pytest.raises(ValueError, match="animation has 2 joints, the rig 3"):
        rig_to_stage(rig, animation=short)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"rotations": np.zeros((5, 3, 4))}, "unit quaternions"),
        ({"scales": np.ones((5, 3))}, "scales must be"),
        ({"fps": 0.0}, "fps must be positive"),
        ({"source_joints": ("a",)}, "source_joints must have 3 entries"),
        ({"translations": np.full((5, 3, 3), np.nan)}, "finite"),
    ],
)
def test_rig_animation_checks_its_arrays(change: dict, message: str) -> None:
    anim = swing_animation(three_joint_rig(), 1, 10.0)
    fields = {
        "translations": anim.translations,
        "rotations": anim.rotations,
        "scales": anim.scales,
        "fps": anim.fps,
        "source_joints": anim.source_joints,
    }
    with pytest.raises(ValueError, match=message):
        RigAnimation(**(fields | change))


# -- edge cases -------------------------------------------------------------------------


def test_point_shared_by_two_joints_follows_the_one_nearest_the_root() -> None:
    """A hand-made model whose one component boundary runs through shared points
    (a limb split out of a one-piece part, usdrig.rig.limbs): the seam stays
    closed, its points written once and bound to the parent joint."""
    quad = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    scene = Scene(
        points=quad,
        triangles=np.array([[0, 1, 2], [0, 2, 3]]),
        tri_prim=np.zeros(2, np.int64),
        prims=PrimInfo(paths=("/World/quad",), materials=("",), colors=np.ones((1, 4))),
        up_axis="Y",
        meters_per_unit=1.0,
        file="quad.usda",
        format="usda",
    )
    model = Model(scene, "islands", np.array([0, 1]), np.array([0, 0]))
    rig = Rig(
        model=model,
        joint_names=("a", "b"),
        joint_parents=np.array([-1, 0]),
        joint_positions=np.array([[0.0, 0, 0], [1.0, 1, 0]]),
        component_joint=np.array([0, 1]),
    )
    stage = rig_to_stage(rig)
    (prim,) = mesh_prims(stage)
    assert prim.GetName() == "quad"
    mesh = UsdGeom.Mesh(prim)
    idx = np.asarray(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
    pts = np.asarray(mesh.GetPointsAttr().Get(), np.float64)
    ji = np.asarray(UsdSkel.BindingAPI(prim).GetJointIndicesPrimvar().Get())
    assert len(pts) == 4  # points 0 and 2 once, on joint a
    np.testing.assert_array_equal(ji[idx], [[0, 0, 0], [0, 0, 1]])
    np.testing.assert_allclose(pts[idx], quad[scene.triangles])
    assert errors(validate_stage(stage)) == []


def test_mesh_names() -> None:
    paths = [
        "nodes[3]:Body/primitives[0]",
        "nodes[4]/primitives[2]",
        "nodes[5]:Gear/instances[7]/primitives[1]",
        "nodes[6]:a/b/primitives[0]",
        "/BrainStem/geo/mesh_12",
        "/BrainStem/Geom/node_1/primitive_0",
        "/BrainStem/Geom/node_2/primitive_0",
        "/A/same",
        "/B/A/same",
        "weird path",
        "nodes[7]:Body/primitives[0]",
    ]
    assert mesh_names(paths) == [
        "Body_p0",
        "node4_p2",
        "Gear_i7_p1",
        "a_b_p0",
        "mesh_12",
        "node_1_primitive_0",
        "node_2_primitive_0",
        "A_same",
        "A_same_1",
        "weird_path",
        "Body_p0_1",
    ]


def test_write_rig_rejects_a_bad_target(tmp_path: Path) -> None:
    rig = three_joint_rig()
    with pytest.raises(OutputError, match="unknown output extension"):
        write_rig(rig, tmp_path / "rig.obj")
    with pytest.raises(OutputError, match="output folder does not exist"):
        write_rig(rig, tmp_path / "missing" / "rig.usda")
    assert list(tmp_path.iterdir()) == []


def test_saved_stage_equals_written_file(tmp_path: Path) -> None:
    rig = three_joint_rig()
    a = save_stage(rig_to_stage(rig), tmp_path / "a.usda").read_bytes()
    b = write_rig(rig, tmp_path / "b.usda").read_bytes()
    assert a == b


# -- rigeval on the stages written here ------------------------------------------------


def trivial_rig(model: Model) -> Rig:
    """Every component on its own joint under one root at the model's centroid."""
    scene = model.scene
    c = model.n_components
    corners = scene.points[scene.triangles.reshape(-1)]
    sums = np.zeros((c, 3))
    np.add.at(sums, np.repeat(model.tri_component, 3), corners)
    centroids = sums / (3 * np.bincount(model.tri_component, minlength=c))[:, None]
    return Rig(
        model=model,
        joint_names=("root", *(f"part{i}" for i in range(c))),
        joint_parents=np.r_[-1, np.zeros(c, np.int64)],
        joint_positions=np.vstack([corners.mean(axis=0), centroids]),
        component_joint=np.arange(1, c + 1),
    )


def test_rigeval_reads_brainstem_trivial_rig(shared_data: Path, tmp_path: Path) -> None:
    from usdrig.io import load_scene

    model = components.split(load_scene(shared_data / "meshes/brainstem/BrainStem.glb"))
    out = write_rig(trivial_rig(model), tmp_path / "BrainStem.usda")
    assert errors(validate_file(out)) == []
    rep = rigeval(shared_data, out)
    assert rep["structure"] == []
    assert rep["counts"]["parts"] == 391
    assert rep["counts"]["meshes"] == 59
    assert rep["counts"]["triangles"] == 61666
    assert rep["counts"]["parts_split_across_joints"] == 0
    assert rep["counts"]["joints_moving_parts"] == 391


def test_rigeval_reads_animation_and_source_joints(shared_data: Path, tmp_path: Path) -> None:
    rig = three_joint_rig()
    out = write_rig(rig, tmp_path / "anim.usdc", animation=swing_animation(rig, 1, 90.0))
    rep = rigeval(shared_data, out)
    assert rep["structure"] == []
    assert rep["counts"]["parts"] == 3 and rep["counts"]["joints_moving_parts"] == 3
    assert rep["animation"]["end"] == 4.0 and rep["animation"]["fps"] == 30.0
    assert rep["animation"]["mean_vertex_motion_pct"] > 0
    assert rep["mapping"]["mapped"] == 2 and rep["mapping"]["joints"] == 3


def test_gf_quaternion_layout_is_xyzw() -> None:
    """The rotations we hand to Vt.QuatfArray.FromNumpy are (x, y, z, w)."""
    q = Vt.QuatfArray.FromNumpy(np.array([[0.0, 0.0, 0.6, 0.8]], np.float32))[0]
    assert q.GetReal() == pytest.approx(0.8)
    assert list(q.GetImaginary()) == pytest.approx([0.0, 0.0, 0.6])
