"""The glTF reader's look (usdrig.io.gltf_look): materials, images, UV sets, colours."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_gltf import Doc, box  # noqa: E402

from usdrig.errors import GltfError  # noqa: E402
from usdrig.io.gltf import read_gltf  # noqa: E402
from usdrig.io.options import ReadOptions  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n" + b"pixels"


def textured(image: dict, material: dict | None = None) -> Doc:
    doc = Doc()
    pts, idx = box()
    prim = doc.prim(pts, idx, material=0)
    uv = np.stack([pts[:, 0], pts[:, 1]], axis=1).astype(np.float32)
    prim["attributes"]["TEXCOORD_0"] = doc.accessor(uv)
    prim["attributes"]["TEXCOORD_1"] = doc.accessor(uv[:, ::-1].copy())
    doc.node(mesh=doc.mesh(prim), name="box")
    doc.json["images"] = [image]
    doc.json["textures"] = [{"source": 0}]
    doc.json["materials"] = [
        material
        or {
            "name": "Rusty Metal",
            "pbrMetallicRoughness": {
                "baseColorTexture": {
                    "index": 0,
                    "extensions": {"KHR_texture_transform": {"texCoord": 1, "rotation": 0.5}},
                }
            },
        }
    ]
    return doc


def test_image_file_next_to_the_model_is_read(tmp_path):
    (tmp_path / "rust.png").write_bytes(PNG)
    scene = read_gltf(textured({"uri": "rust.png"}).write_gltf(tmp_path / "m.gltf"))
    look = scene.look
    assert look.images[0].data == PNG
    assert look.images[0].name == "rust" and look.images[0].extension == ".png"
    mat = look.materials[0]
    assert mat.name == "Rusty Metal" and mat.where == "materials[0]"
    ref = mat.base_color_texture
    assert ref.uv_set == 1  # KHR_texture_transform's texCoord overrides the texture info's
    assert ref.rotation == pytest.approx(0.5) and ref.offset == (0.0, 0.0)
    assert len(look.uvs) == 2 and look.prim_uv.tolist() == [[True, True]]
    assert look.prim_material.tolist() == [0]
    used = np.unique(scene.triangles)
    assert look.uvs[0][used] == pytest.approx(scene.points[used][:, :2])


def test_image_outside_the_model_folder_is_refused(tmp_path):
    (tmp_path / "rust.png").write_bytes(PNG)
    (tmp_path / "model").mkdir()
    path = textured({"uri": "../rust.png"}).write_gltf(tmp_path / "model" / "m.gltf")
    with pytest.raises(GltfError, match="points outside the model's folder"):
        read_gltf(path)
    # --allow-path widens the confinement, for images as for buffers.
    scene = read_gltf(path, ReadOptions(allow_paths=(str(tmp_path),)))
    assert scene.look.images[0].data == PNG


def test_missing_image_keeps_the_material(tmp_path):
    scene = read_gltf(textured({"uri": "gone.png"}).write_gltf(tmp_path / "m.gltf"))
    assert scene.look.images[0].data is None
    assert scene.look.materials[0].base_color_texture is not None
    assert [w for w in scene.warnings if "gone.png" in w]


def test_bad_alpha_mode_is_a_one_line_error(tmp_path):
    doc = textured({"uri": "x.png"}, {"alphaMode": "CUTOUT"})
    with pytest.raises(GltfError, match=r"materials\[0\].*unknown alphaMode 'CUTOUT'"):
        read_gltf(doc.write_gltf(tmp_path / "m.gltf"))


def test_look_false_reads_geometry_only(tmp_path):
    scene = read_gltf(
        textured({"uri": "gone.png"}).write_gltf(tmp_path / "m.gltf"), ReadOptions(look=False)
    )
    assert scene.look is None
