"""Blender (bpy 5.0.1) as a client of usdrig's UsdSkel output.

Each case writes an animated rig stage with usdrig's own API, imports it into
Blender with ``bpy.ops.wm.usd_import`` (default options) in a subprocess, and
compares what Blender deforms with what UsdSkel itself computes:

* the armature has one bone per Skeleton joint, with the joints' names;
* the action is keyed at exactly the stage's time codes ``0 .. F-1``, and those
  are Blender frame numbers (see "Blender's mapping" below);
* every Mesh prim is one Blender mesh object of the same name and point count,
  deformed by an Armature modifier on that armature;
* at the first, middle and last frame, the evaluated (depsgraph) world-space
  vertex positions of every mesh agree with UsdSkel's skinning
  (``SkinningQuery.ComputeSkinnedPoints`` with
  ``SkelQuery.ComputeSkinningTransforms``), vertex ``i`` with point ``i``, to
  0.05 % of the model's height.

Blender's mapping (bpy 5.0.1, checked here; sources in docs/blender.md):

* up axis: a stage whose ``upAxis`` is not Z gets a +90 degree rotation about X
  on its root objects, so USD (x, y, z) is Blender (x, -z, y);
* units: with ``apply_unit_conversion_scale`` (default on) the root objects are
  scaled by ``metersPerUnit`` times the operator's ``scale`` (default 1);
* time: a time code t is keyed at Blender frame t; the scene frame range is set
  to start/endTimeCode, but the scene's frame rate is left alone (the factory
  24 fps), so Blender plays a 30 fps clip at 24 fps unless the user sets it;
* meshes: one object per Mesh prim named after the prim, its vertices the
  prim's points in order (the importer neither merges nor reorders them while
  ``validate_meshes`` is off, its default).

bpy and usd-core each bundle their own USD, so bpy never runs in this process:
the Blender side is a script run with ``sys.executable`` that writes JSON and
npz files. Without bpy the tests are skipped, except with ``CI=true``, where a
missing bpy is a failure (CI installs it through the ``test`` extra).
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdSkel

from conftest import run_in_blender
from usdrig import api, demo
from usdrig.motion.animation import RigAnimation
from usdrig.rig.rigged import rest_translations
from usdrig.usd.rig_stage import write_rig

# The largest vertex difference allowed, as a fraction of the model's height.
TOLERANCE = 0.0005  # 0.05 %

# Frames of the procedural clip, and its swing amplitude.
SINE_FRAMES = 30
SINE_DEGREES = 35.0

BLENDER_SCRIPT = r"""
import numpy as np
from bpy_extras import anim_utils

bpy.ops.wm.read_factory_settings(use_empty=True)
result = bpy.ops.wm.usd_import(filepath=job["stage"])
scene = bpy.context.scene
report = {
    "blender": bpy.app.version_string,
    "numpy": np.__version__,
    "result": sorted(result),
    "fps": scene.render.fps,
    "fps_base": scene.render.fps_base,
    "frame_start": scene.frame_start,
    "frame_end": scene.frame_end,
    "armatures": sorted(o.name for o in scene.objects if o.type == "ARMATURE"),
}
arm = next(o for o in scene.objects if o.type == "ARMATURE")
report["bones"] = [b.name for b in arm.data.bones]
anim = arm.animation_data
action = anim.action if anim else None
if action is not None:
    report["action"] = action.name
    report["action_frame_range"] = list(action.frame_range)
    bag = anim_utils.action_get_channelbag_for_slot(action, anim.action_slot)
    keys = {kp.co[0] for fc in bag.fcurves for kp in fc.keyframe_points}
    report["key_frames"] = sorted(keys)
meshes = sorted((o for o in scene.objects if o.type == "MESH"), key=lambda o: o.name)
report["meshes"] = {
    o.name: {
        "vertices": len(o.data.vertices),
        "armatures": [m.object.name for m in o.modifiers if m.type == "ARMATURE" and m.object],
    }
    for o in meshes
}
arrays = {}
for frame in job["frames"]:
    scene.frame_set(frame)
    for name, points in world_points(meshes).items():
        arrays[f"{frame}/{name}"] = points
np.savez(job["points"], **arrays)
with open(job["report"], "w", encoding="utf-8") as f:
    json.dump(report, f)
"""


@dataclass(frozen=True)
class BlenderImport:
    """What Blender made of a stage: the script's report and the evaluated points."""

    report: dict
    points: dict[str, np.ndarray]  # "<frame>/<object name>" -> (N, 3) world positions


def run_blender(stage_path: Path, frames: list[int], work: Path) -> BlenderImport:
    """Import *stage_path* into a fresh Blender (a subprocess) and evaluate *frames*."""
    job = {
        "stage": str(stage_path),
        "frames": frames,
        "points": str(work / "blender_points.npz"),
        "report": str(work / "blender_report.json"),
    }
    run_in_blender(BLENDER_SCRIPT, job, work, "blender_import")
    report = json.loads(Path(job["report"]).read_text(encoding="utf-8"))
    if int(report["numpy"].split(".")[0]) >= 2:
        warnings.warn(
            f"bpy {report['blender']} is built for numpy<2 but runs with numpy "
            f"{report['numpy']} here: Blender's numpy-using C modules did not load",
            stacklevel=2,
        )
    with np.load(job["points"]) as data:
        points = {k: data[k] for k in data.files}
    return BlenderImport(report, points)


def usd_to_blender(stage: Usd.Stage) -> np.ndarray:
    """(3, 3) map of USD world positions to Blender's, as bpy 5.0.1's importer does it.

    Defaults of ``wm.usd_import``: ``scale`` 1 and ``apply_unit_conversion_scale``
    on, so a factor of ``metersPerUnit``; a +90 degree rotation about X for a
    stage that is not Z-up. Both act on the root objects, so on the whole scene.
    """
    scale = UsdGeom.GetStageMetersPerUnit(stage)
    if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z:
        rotate = np.eye(3)
    else:
        rotate = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    return rotate * scale


def _points_world(points: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Row points through a USD (row-vector) 4x4 matrix."""
    return points @ m[:3, :3] + m[3, :3]


def usdskel_points(stage: Usd.Stage, frames: list[int]) -> dict[str, np.ndarray]:
    """UsdSkel's skinned world positions, "<frame>/<Mesh prim name>" -> (N, 3)."""
    root = UsdSkel.Root(stage.GetDefaultPrim())
    assert root, "the default prim is not a SkelRoot"
    cache = UsdSkel.Cache()
    cache.Populate(root, Usd.PrimDefaultPredicate)
    bindings = cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)
    assert len(bindings) == 1, "one Skeleton binding expected"
    binding = bindings[0]
    skel_query = cache.GetSkelQuery(binding.GetSkeleton())
    out: dict[str, np.ndarray] = {}
    for frame in frames:
        time = Usd.TimeCode(frame)
        xforms = skel_query.ComputeSkinningTransforms(time)
        # ComputeSkinnedPoints gives skeleton-space points (OpenUSD's
        # skinningQuery.h): the Skeleton's local-to-world takes them to the world.
        skel_to_world = np.array(
            UsdGeom.Xformable(binding.GetSkeleton().GetPrim()).ComputeLocalToWorldTransform(time)
        )
        for target in binding.GetSkinningTargets():
            prim = target.GetPrim()
            points = UsdGeom.Mesh(prim).GetPointsAttr().Get(time)
            assert target.ComputeSkinnedPoints(xforms, points, time), prim.GetPath()
            out[f"{frame}/{prim.GetName()}"] = _points_world(np.array(points, float), skel_to_world)
    return out


def rest_height(stage: Usd.Stage, to_blender: np.ndarray) -> float:
    """The model's height in Blender (Z extent of the unskinned points, world space)."""
    zs = []
    cache = UsdGeom.XformCache()
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            m = np.array(cache.GetLocalToWorldTransform(prim))
            pts = _points_world(np.array(UsdGeom.Mesh(prim).GetPointsAttr().Get(), float), m)
            zs.append((pts @ to_blender.T)[:, 2])
    z = np.concatenate(zs)
    return float(z.max() - z.min())


# ----------------------------------------------------------------------------
# Stages under test, each written by usdrig's API.


def sine_animation(rig, frames: int = SINE_FRAMES, fps: float = 30.0) -> RigAnimation:
    """Every joint swings about its own fixed axis, a sine in time, phase by joint."""
    k = rig.n_joints
    f = np.arange(frames, dtype=float)[:, None]
    j = np.arange(k, dtype=float)[None, :]
    angle = np.radians(SINE_DEGREES) * np.sin(2.0 * np.pi * f / frames + 0.7 * j + 0.5)
    axis = np.stack([np.sin(1.3 * j[0] + 0.2), np.cos(0.7 * j[0]), np.sin(0.4 * j[0] + 1.0)], -1)
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    half = angle[..., None] / 2.0
    rotations = np.concatenate([axis[None] * np.sin(half), np.cos(half)], axis=-1)
    translations = np.broadcast_to(rest_translations(rig), (frames, k, 3)).copy()
    return RigAnimation(translations, rotations, np.ones((frames, k, 3)), fps=fps)


def sine_stage(folder: Path) -> Path:
    """The demo robot rigged by ``usdrig.api.rig`` with a procedural clip (write_rig)."""
    robot, _walk = demo.write_demo_inputs(folder / "inputs")
    rig = api.rig(robot).rig
    return write_rig(rig, folder / "robot_sine.usda", animation=sine_animation(rig))


def walk_stage(folder: Path) -> Path:
    """The main job through the API: the demo robot, rigged, with the demo walk retargeted."""
    robot, walk = demo.write_demo_inputs(folder / "inputs")
    return api.rig(robot, walk, output=folder / "robot_walk.usda").output


def sine_stage_z_up_cm(folder: Path) -> Path:
    """The sine stage relabelled Z-up in centimetres: exercises the importer's other branch.

    Only the layer metadata changes (the data stays as written), so Blender must
    apply no rotation and a 0.01 scale; the same comparison then has to hold.
    """
    src = sine_stage(folder)
    layer = Sdf.Layer.OpenAsAnonymous(str(src))
    layer.pseudoRoot.SetInfo("upAxis", "Z")
    layer.pseudoRoot.SetInfo("metersPerUnit", 0.01)
    out = folder / "robot_sine_zup_cm.usda"
    assert layer.Export(str(out))
    return out


STAGES = {
    "sine": sine_stage,
    "sine-z-up-cm": sine_stage_z_up_cm,
    "demo-walk": walk_stage,
}


@pytest.mark.parametrize("case", list(STAGES))
def test_blender_deforms_like_usdskel(case: str, tmp_path: Path) -> None:
    stage_path = STAGES[case](tmp_path)
    stage = Usd.Stage.Open(str(stage_path))
    skel = next(UsdSkel.Skeleton(p) for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton))
    anim = UsdSkel.Animation(stage.GetPrimAtPath(skel.GetPrim().GetPath().AppendChild("Animation")))
    time_codes = anim.GetRotationsAttr().GetTimeSamples()
    n = len(time_codes)
    assert n >= 3 and time_codes == [float(t) for t in range(n)], "clip at time codes 0..F-1"
    frames = [0, n // 2, n - 1]

    got = run_blender(stage_path, frames, tmp_path)
    rep = got.report
    assert rep["result"] == ["FINISHED"]

    # Armature: one, with one bone per joint, named as the joints.
    joint_names = list(skel.GetJointNamesAttr().Get())
    assert len(rep["armatures"]) == 1, rep["armatures"]
    assert len(rep["bones"]) == len(skel.GetJointsAttr().Get())
    assert sorted(rep["bones"]) == sorted(joint_names)

    # Time: keys at exactly the time codes, as frame numbers; the scene's range
    # follows start/endTimeCode, its rate stays Blender's factory 24 fps.
    assert rep["key_frames"] == [float(t) for t in range(n)]
    assert rep["action_frame_range"] == [0.0, float(n - 1)]
    assert (rep["frame_start"], rep["frame_end"]) == (
        int(stage.GetStartTimeCode()),
        int(stage.GetEndTimeCode()),
    )
    assert (rep["fps"], rep["fps_base"]) == (24, 1.0), (
        "bpy 5.0.1 leaves the scene rate at 24 fps whatever the stage's timeCodesPerSecond "
        f"({stage.GetTimeCodesPerSecond()}); if this changed, update docs/blender.md"
    )

    # Meshes: matched by name, each deformed by the armature, same point count.
    expected = usdskel_points(stage, frames)
    prim_names = sorted(k.split("/", 1)[1] for k in expected if k.startswith(f"{frames[0]}/"))
    assert sorted(rep["meshes"]) == prim_names
    for name in prim_names:
        info = rep["meshes"][name]
        assert info["armatures"] == rep["armatures"], name
        assert info["vertices"] == expected[f"{frames[0]}/{name}"].shape[0], name

    # Positions, vertex i against point i, in Blender's frame.
    to_blender = usd_to_blender(stage)
    height = rest_height(stage, to_blender)
    assert height > 0
    worst = {}
    for key, usd in expected.items():
        blender = got.points[key]
        assert blender.shape == usd.shape, key
        worst[key] = float(np.abs(blender - usd @ to_blender.T).max())
    key = max(worst, key=worst.get)
    assert worst[key] < TOLERANCE * height, (
        f"{case}: largest difference {worst[key]:.3g} at {key}, limit {TOLERANCE * height:.3g} "
        f"(0.05 % of the height {height:.4g})"
    )
    # The clip really moves the meshes: a static import would pass the above at frame 0.
    moved = max(
        float(np.abs(expected[f"{f}/{name}"] - expected[f"{frames[0]}/{name}"]).max())
        for f in frames[1:]
        for name in prim_names
    )
    assert moved > 100 * TOLERANCE * height, f"{case}: the clip barely moves ({moved:.3g})"
