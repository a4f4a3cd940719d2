"""Blender imports usdrig's .glb and deforms it as UsdSkel deforms the stage.

The textured robot goes through the main job to ``.glb``; Blender (bpy 5.0.1,
in a subprocess as in ``tests/test_blender.py``: bpy bundles its own USD)
imports it with ``bpy.ops.import_scene.gltf`` (default options) and evaluates
the depsgraph at the clip's first, middle and last frame. Every mesh object's
world-space vertices must agree with UsdSkel's skinning of the stage the job
validated (``SkinningQuery.ComputeSkinnedPoints``), vertex ``i`` with point
``i``, within 1e-4 of the model's height.

Blender's mapping (bpy 5.0.1's glTF importer, ``io_scene_gltf2``): glTF's Y-up
(x, y, z) is Blender's (x, -z, y), in metres; a keyframe at t seconds lands on
frame ``t * scene.render.fps``, so the script sets the scene's rate to the
clip's first; with ``merge_vertices`` off (its default) each primitive's
vertices keep their order. Without bpy the test is skipped, except with
``CI=true``, where it fails.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from conftest import run_in_blender
from test_blender import usdskel_points
from usdrig import api

sys.path.insert(0, str(Path(__file__).resolve().parent))
from textured_model import write_textured_inputs  # noqa: E402

TOLERANCE = 1e-4  # of the model's height

SCRIPT = r"""
import math

import numpy as np

bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.fps = job["fps"]
scene.render.fps_base = 1.0
result = bpy.ops.import_scene.gltf(filepath=job["glb"])
meshes = sorted((o for o in scene.objects if o.type == "MESH"), key=lambda o: o.name)
report = {
    "result": sorted(result),
    "armatures": [o.name for o in scene.objects if o.type == "ARMATURE"],
    "meshes": {
        o.name: [m.object.name for m in o.modifiers if m.type == "ARMATURE" and m.object]
        for o in meshes
    },
    "materials": sorted(m.name for m in bpy.data.materials),
    "images": sorted(i.name for i in bpy.data.images),
}
arrays = {}
for key, seconds in job["times"].items():
    frame = seconds * job["fps"]
    whole = math.floor(frame + 1e-9)
    scene.frame_set(whole, subframe=max(frame - whole, 0.0))
    for name, points in world_points(meshes).items():
        arrays[f"{key}/{name}"] = points
np.savez(job["points"], **arrays)
with open(job["report"], "w", encoding="utf-8") as f:
    json.dump(report, f)
"""

# glTF (x, y, z) -> Blender (x, -z, y)
GLTF_TO_BLENDER = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def test_blender_deforms_the_glb_like_usdskel(tmp_path: Path) -> None:
    model, walk = write_textured_inputs(tmp_path / "in")
    res = api.rig(model, walk, output=tmp_path / "robot.glb")
    clip = res.animated.retargeted.animation
    f = clip.n_frames
    frames = [0, f // 2, f - 1]
    fps = int(round(clip.fps))
    assert fps == clip.fps, "the script keys whole frames; give the test clip a whole rate"
    job = {
        "glb": str(res.output),
        "fps": fps,
        "times": {str(k): k / clip.fps for k in frames},
        "points": str(tmp_path / "points.npz"),
        "report": str(tmp_path / "report.json"),
    }
    run_in_blender(SCRIPT, job, tmp_path, "import_gltf")
    report = json.loads(Path(job["report"]).read_text(encoding="utf-8"))
    assert report["result"] == ["FINISHED"]
    assert len(report["armatures"]) == 1
    assert {"Body Paint", "Leaf", "Glass"} <= set(report["materials"])
    assert len(report["images"]) == 2

    expected = usdskel_points(res.stage, frames)  # Y-up metres: the stage's own frame here
    names = sorted(k.split("/", 1)[1] for k in expected if k.startswith("0/"))
    # The importer adds an unskinned "Icosphere" of its own (the bones' display shape).
    skinned = {name: arms for name, arms in report["meshes"].items() if arms}
    assert sorted(skinned) == names
    assert all(arms == report["armatures"] for arms in skinned.values())
    with np.load(job["points"]) as data:
        got = {k: data[k] for k in data.files}
    rest = np.concatenate([expected[f"0/{n}"] for n in names])
    height = float(np.ptp(rest[:, 1]))
    worst, where = 0.0, ""
    for key, usd in expected.items():
        diff = float(np.abs(got[key] - usd @ GLTF_TO_BLENDER.T).max())
        if diff > worst:
            worst, where = diff, key
    print(f"Blender vs UsdSkel: {worst:.3g} at {where}, {worst / height:.3g} of the height")
    assert worst < TOLERANCE * height, f"{worst:.3g} at {where} (height {height:.3g})"
    moved = max(
        float(np.abs(expected[f"{k}/{n}"] - expected[f"0/{n}"]).max())
        for k in frames
        for n in names
    )
    assert moved > 0.05 * height, "the clip barely moves the robot"
