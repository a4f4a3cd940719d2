"""Blender imports the textured robot's USD output and finds image-textured materials.

bpy bundles its own USD, so it runs in a subprocess (as in ``tests/test_blender.py``).
Without bpy the test is skipped, except with ``CI=true``, where it fails.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from conftest import run_in_blender

sys.path.insert(0, str(Path(__file__).resolve().parent))
from textured_model import write_textured_inputs  # noqa: E402

from usdrig import api  # noqa: E402

SCRIPT = r"""
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.wm.usd_import(filepath=job["stage"])
meshes = {}
for obj in bpy.data.objects:
    if obj.type != "MESH":
        continue
    mats = []
    for slot in obj.material_slots:
        m = slot.material
        images = []
        if m is not None and m.node_tree is not None:
            for node in m.node_tree.nodes:
                if node.type == "TEX_IMAGE" and node.image is not None:
                    images.append([node.image.name, list(node.image.size)])
        mats.append({"name": m.name if m else "", "images": images})
    meshes[obj.name] = {"materials": mats, "uv_layers": [uv.name for uv in obj.data.uv_layers]}
json.dump(meshes, open(job["report"], "w"))
"""


@pytest.mark.parametrize("ext", ["usdc", "usdz"])
def test_blender_finds_image_textured_materials(tmp_path: Path, ext: str) -> None:
    model, walk = write_textured_inputs(tmp_path / "in")
    out = tmp_path / f"robot.{ext}"
    result = api.rig(model, motion=walk, output=out)
    scene = result.rig.model.scene
    report = tmp_path / "report.json"
    run_in_blender(SCRIPT, {"stage": str(out), "report": str(report)}, tmp_path, "import")
    meshes = json.loads(report.read_text(encoding="utf-8"))
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(out))
    expected = {"Body_Paint": {"image00_paint.png", "image01.png"}, "Leaf": {"image01.png"}}
    checked = 0
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        i = scene.prims.paths.index(prim.GetAttribute("usdrig:sourcePrim").Get())
        material = ["Body_Paint", "Leaf", "Glass"][int(scene.look.prim_material[i])]
        got = meshes[prim.GetName()]
        assert [m["name"] for m in got["materials"]] == [material]
        assert {"st", "st1"} <= set(got["uv_layers"])
        images = got["materials"][0]["images"]
        assert {Path(n).name for n, _ in images} == expected.get(material, set())
        # The pixels loaded: Blender knows the image's size.
        assert all(size[0] > 0 and size[1] > 0 for _, size in images)
        checked += 1
    assert checked == len(scene.prims.paths)
