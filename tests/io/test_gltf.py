"""Tests of the glTF 2.0 reader: glTFs built in code, bad files, and fuzzed input.

The bad files in ``tests/fixtures/bad/`` (one per error rule) are written by
:func:`bad_fixtures`; ``python tests/io/test_gltf.py`` rewrites them, and
``test_bad_fixtures_are_current`` checks that the committed files still match.
"""

from __future__ import annotations

import base64
import json
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

from usdrig import errors as usdrig_errors
from usdrig.errors import GltfError
from usdrig.io import gltf
from usdrig.io.gltf import read_gltf
from usdrig.rig import components

BAD = Path(__file__).resolve().parents[1] / "fixtures" / "bad"  # also run as a script


# -- building glTFs in code ------------------------------------------------------------


class Doc:
    """A glTF document under construction: one binary buffer, one bufferView per array."""

    def __init__(self) -> None:
        self.json: dict = {
            "asset": {"version": "2.0", "generator": "usdrig tests"},
            "scene": 0,
            "scenes": [{"nodes": []}],
            "nodes": [],
            "meshes": [],
            "accessors": [],
            "bufferViews": [],
        }
        self.blob = bytearray()

    def view(self, data: bytes, stride: int | None = None) -> int:
        self.blob += b"\0" * (-len(self.blob) % 4)
        bv = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if stride:
            bv["byteStride"] = stride
        self.blob += data
        self.json["bufferViews"].append(bv)
        return len(self.json["bufferViews"]) - 1

    def accessor(self, values: np.ndarray, **props: object) -> int:
        a = np.ascontiguousarray(values)
        ctype = {"f4": 5126, "u1": 5121, "u2": 5123, "u4": 5125, "i1": 5120, "i2": 5122}[
            a.dtype.str[1:]
        ]
        width = 1 if a.ndim == 1 else a.shape[1]
        acc = {
            "bufferView": self.view(a.astype(a.dtype.newbyteorder("<")).tobytes()),
            "componentType": ctype,
            "count": a.shape[0],
            "type": "SCALAR" if width == 1 else f"VEC{width}",
            **props,
        }
        self.json["accessors"].append(acc)
        return len(self.json["accessors"]) - 1

    def prim(
        self,
        positions: np.ndarray,
        indices: np.ndarray | None = None,
        mode: int | None = None,
        material: int | None = None,
    ) -> dict:
        p: dict = {"attributes": {"POSITION": self.accessor(np.asarray(positions, np.float32))}}
        if indices is not None:
            p["indices"] = self.accessor(np.asarray(indices, np.uint16))
        if mode is not None:
            p["mode"] = mode
        if material is not None:
            p["material"] = material
        return p

    def mesh(self, *prims: dict, name: str | None = None) -> int:
        m: dict = {"primitives": list(prims)}
        if name:
            m["name"] = name
        self.json["meshes"].append(m)
        return len(self.json["meshes"]) - 1

    def node(self, root: bool = True, **props: object) -> int:
        self.json["nodes"].append(dict(props))
        i = len(self.json["nodes"]) - 1
        if root:
            self.json["scenes"][0]["nodes"].append(i)
        return i

    def gltf_json(self, uri: str | None) -> dict:
        doc = json.loads(json.dumps(self.json))
        doc["buffers"] = [{"byteLength": len(self.blob)}]
        if uri is not None:
            doc["buffers"][0]["uri"] = uri
        return doc

    def write_gltf(self, path: Path, data_uri: bool = False) -> Path:
        if data_uri:
            uri = "data:application/octet-stream;base64," + base64.b64encode(self.blob).decode()
        else:
            uri = path.with_suffix(".bin").name
            path.with_suffix(".bin").write_bytes(bytes(self.blob))
        path.write_text(json.dumps(self.gltf_json(uri), indent=1))
        return path

    def write_glb(self, path: Path) -> Path:
        path.write_bytes(glb_bytes(self.gltf_json(None), bytes(self.blob)))
        return path


def glb_bytes(doc: dict, blob: bytes | None) -> bytes:
    """A GLB container of a JSON document and an optional binary chunk."""
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text
    if blob is not None:
        blob = blob + b"\0" * (-len(blob) % 4)
        chunks += struct.pack("<II", len(blob), 0x004E4942) + blob
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


def box(lo=(0.0, 0.0, 0.0), hi=(1.0, 1.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """(24, 3) positions (4 per face, as exporters split them at seams) and (36,) indices."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    quad = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    points, indices = [], []
    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3
        for side in (0, 1):
            corners = np.empty((4, 3))
            corners[:, axis] = (lo, hi)[side][axis]
            corners[:, u] = lo[u] + quad[:, 0] * (hi[u] - lo[u])
            corners[:, v] = lo[v] + quad[:, 1] * (hi[v] - lo[v])
            # e_u x e_v = e_axis, so counter-clockwise (u, v) faces +axis.
            order = [0, 1, 2, 0, 2, 3] if side else [0, 2, 1, 0, 3, 2]
            indices.extend(np.array(order) + 4 * len(points))
            points.append(corners)
    return np.concatenate(points).astype(np.float32), np.array(indices, np.uint16)


def signed_volume(points: np.ndarray, triangles: np.ndarray) -> float:
    """Volume of a closed mesh, positive when its triangles face outward."""
    a, b, c = (points[triangles[:, k]] for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def quat(axis, degrees: float) -> list[float]:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    h = np.radians(degrees) / 2
    return [*(axis * np.sin(h)), float(np.cos(h))]


# -- in-code fixtures ------------------------------------------------------------------


def two_boxes(gap: float) -> Doc:
    doc = Doc()
    pts, idx = box()
    m = doc.mesh(doc.prim(pts, idx))
    doc.node(mesh=m, name="left")
    doc.node(mesh=m, name="right", translation=[1.0 + gap, 0.0, 0.0])
    return doc


@pytest.mark.parametrize("container", ["gltf", "glb", "data-uri"])
def test_two_touching_boxes(tmp_path, container):
    doc = two_boxes(gap=0.0)
    if container == "glb":
        path = doc.write_glb(tmp_path / "boxes.glb")
    else:
        path = doc.write_gltf(tmp_path / "boxes.gltf", data_uri=container == "data-uri")
    scene = read_gltf(path)
    assert scene.format == ("glb" if container == "glb" else "gltf")
    assert scene.triangles.shape == (24, 3)
    assert scene.prims.paths == ("nodes[0]:left/primitives[0]", "nodes[1]:right/primitives[0]")
    assert np.array_equal(scene.tri_prim, np.repeat([0, 1], 12))
    lo, hi = scene.bbox
    assert np.allclose(lo, [0, 0, 0]) and np.allclose(hi, [2, 1, 1])
    assert scene.points.dtype == np.float64
    assert (scene.up_axis, scene.meters_per_unit) == ("Y", 1.0)
    assert scene.warnings == ()
    # Touching boxes share the positions of the face they meet at, but each is
    # a closed prim, which welds only among its own vertices: two islands.
    assert components.split(scene).n_components == 2
    assert components.split(scene, "prims").n_components == 2


def test_two_boxes_with_a_gap(tmp_path):
    scene = read_gltf(two_boxes(gap=0.01).write_glb(tmp_path / "b.glb"))
    model = components.split(scene)
    assert model.n_components == 2
    assert np.array_equal(model.tri_component, np.repeat([0, 1], 12))
    assert np.array_equal(model.component_prim, [0, 1])


def test_triangle_strip(tmp_path):
    doc = Doc()
    pts = [[0, 0, 0], [0, 1, 0], [1, 0, 0], [1, 1, 0], [2, 0, 0]]
    doc.node(mesh=doc.mesh(doc.prim(pts, mode=5)))
    scene = read_gltf(doc.write_glb(tmp_path / "strip.glb"))
    assert scene.triangles.tolist() == [[0, 1, 2], [1, 3, 2], [2, 3, 4]]
    # Every triangle of the strip keeps the winding of the first (all face -z).
    p = scene.points[scene.triangles]
    normals = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert np.all(normals[:, 2] < 0)


def test_strip_joins_are_dropped_with_a_warning(tmp_path):
    doc = Doc()
    pts = np.array([[0, 0, 0], [0, 1, 0], [1, 0, 0], [5, 0, 0], [5, 1, 0], [6, 0, 0]])
    # Two strips joined by repeating the last index of one and the first of the next.
    doc.node(mesh=doc.mesh(doc.prim(pts, indices=[0, 1, 2, 2, 3, 3, 4, 5], mode=5)))
    scene = read_gltf(doc.write_glb(tmp_path / "strips.glb"))
    assert len(scene.triangles) == 2
    assert scene.warnings == (
        "meshes[0].primitives[0]: 4 strip triangles with a repeated index (strip joins) dropped",
    )
    assert components.split(scene).n_components == 2


def test_triangle_fan(tmp_path):
    doc = Doc()
    pts = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [-1, 1, 0]]
    doc.node(mesh=doc.mesh(doc.prim(pts, indices=[0, 1, 2, 3, 4], mode=6)))
    scene = read_gltf(doc.write_glb(tmp_path / "fan.glb"))
    assert scene.triangles.tolist() == [[1, 2, 0], [2, 3, 0], [3, 4, 0]]


def test_non_indexed_triangles(tmp_path):
    doc = Doc()
    pts, idx = box()
    doc.node(mesh=doc.mesh(doc.prim(pts[idx])))
    scene = read_gltf(doc.write_gltf(tmp_path / "soup.gltf"))
    assert scene.triangles.tolist() == np.arange(36).reshape(12, 3).tolist()
    assert signed_volume(scene.points, scene.triangles) == pytest.approx(1.0)
    assert components.split(scene).n_components == 1


def test_instanced_mesh_gives_one_prim_per_node(tmp_path):
    doc = Doc()
    pts, idx = box(lo=(-0.5, -0.5, -0.5), hi=(0.5, 0.5, 0.5))
    m = doc.mesh(doc.prim(pts, idx))
    rot = quat([0, 0, 1], 90)
    doc.node(mesh=m, name="moved", translation=[10.0, 0.0, 0.0])
    doc.node(mesh=m, name="turned", rotation=rot, scale=[2.0, 1.0, 1.0])
    mirror = np.diag([-1.0, 1.0, 1.0, 1.0])
    mirror[:3, 3] = [0.0, 5.0, 0.0]
    doc.node(mesh=m, matrix=mirror.T.reshape(-1).tolist())  # column-major, no name
    scene = read_gltf(doc.write_glb(tmp_path / "instances.glb"))
    assert scene.prims.paths == (
        "nodes[0]:moved/primitives[0]",
        "nodes[1]:turned/primitives[0]",
        "nodes[2]/primitives[0]",
    )
    assert scene.triangles.shape == (36, 3)
    per_prim = [scene.points[np.unique(scene.triangles[scene.tri_prim == k])] for k in range(3)]
    assert np.allclose(per_prim[0], pts + [10, 0, 0])
    # Scale x by 2, then turn 90 degrees about z: x -> y.
    expected = np.stack([-pts[:, 1], 2 * pts[:, 0], pts[:, 2]], axis=1)
    assert np.allclose(per_prim[1], expected, atol=1e-6)
    assert np.allclose(per_prim[2], pts * [-1, 1, 1] + [0, 5, 0])
    # The mirrored use has its winding flipped, so every copy stays outward.
    for k, volume in enumerate((1.0, 2.0, 1.0)):
        tris = scene.triangles[scene.tri_prim == k]
        assert signed_volume(scene.points, tris) == pytest.approx(volume, rel=1e-6)
    assert scene.info["mesh_nodes"] == 3 and scene.info["meshes"] == 1
    assert components.split(scene).n_components == 3


def test_node_hierarchy_composes_parent_first(tmp_path):
    doc = Doc()
    m = doc.mesh(doc.prim([[1, 0, 0], [0, 1, 0], [0, 0, 1]]))
    child = doc.node(root=False, mesh=m, translation=[1.0, 0.0, 0.0])
    doc.node(children=[child], rotation=quat([0, 1, 0], 90), scale=[3.0, 3.0, 3.0])
    scene = read_gltf(doc.write_glb(tmp_path / "tree.glb"))
    local = np.array([[2, 0, 0], [1, 1, 0], [1, 0, 1]], float)
    # Parent: scale 3 then rotate 90 degrees about y: (x, y, z) -> (3z, 3y, -3x).
    expected = np.stack([3 * local[:, 2], 3 * local[:, 1], -3 * local[:, 0]], axis=1)
    assert np.allclose(scene.points, expected, atol=1e-12)
    assert scene.info["nodes"] == 2 and scene.info["mesh_nodes"] == 1


def test_default_scene_selection(tmp_path):
    doc = Doc()
    m = doc.mesh(doc.prim([[0, 0, 0], [1, 0, 0], [0, 1, 0]]))
    doc.node(mesh=m, name="a")
    doc.node(root=False, mesh=m, name="b", translation=[0.0, 0.0, 1.0])
    doc.json["scenes"].append({"nodes": [1]})
    doc.json["scene"] = 1
    assert read_gltf(doc.write_glb(tmp_path / "s1.glb")).prims.paths == (
        "nodes[1]:b/primitives[0]",
    )
    del doc.json["scene"]  # no default: the first scene
    assert read_gltf(doc.write_glb(tmp_path / "s0.glb")).prims.paths == (
        "nodes[0]:a/primitives[0]",
    )
    del doc.json["scenes"]  # no scenes: every root node
    assert read_gltf(doc.write_glb(tmp_path / "all.glb")).prims.paths == (
        "nodes[0]:a/primitives[0]",
        "nodes[1]:b/primitives[0]",
    )


def test_materials_and_multiple_primitives(tmp_path):
    doc = Doc()
    doc.json["materials"] = [
        {"name": "Red", "pbrMetallicRoughness": {"baseColorFactor": [1, 0, 0, 0.5]}},
        {},
    ]
    tri = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    doc.node(mesh=doc.mesh(doc.prim(tri, material=0), doc.prim(tri, material=1), doc.prim(tri)))
    scene = read_gltf(doc.write_glb(tmp_path / "mat.glb"))
    assert scene.prims.materials == ("Red", "materials[1]", "")
    assert np.array_equal(scene.prims.colors, [[1, 0, 0, 0.5], [1, 1, 1, 1], [1, 1, 1, 1]])
    assert scene.prims.paths[2] == "nodes[0]/primitives[2]"
    assert scene.info["materials"] == 2 and scene.info["primitives"] == 3


def test_points_and_lines_are_skipped_with_a_warning(tmp_path):
    doc = Doc()
    tri = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    doc.node(mesh=doc.mesh(doc.prim(tri, mode=0), doc.prim(tri, mode=1), doc.prim(tri)))
    scene = read_gltf(doc.write_glb(tmp_path / "lines.glb"))
    assert scene.prims.paths == ("nodes[0]/primitives[2]",)
    assert scene.warnings == (
        "meshes[0].primitives[0]: POINTS primitive skipped (no triangles)",
        "meshes[0].primitives[1]: LINES primitive skipped (no triangles)",
    )


def test_missing_texture_is_a_warning(tmp_path):
    doc = two_boxes(gap=0.0)
    doc.json["images"] = [{"uri": "tex%20ture.png"}, {"uri": "present.png"}]
    (tmp_path / "present.png").write_bytes(b"")
    scene = read_gltf(doc.write_gltf(tmp_path / "tex.gltf"))
    assert scene.warnings == (
        "images[0]: texture file 'tex%20ture.png' not found; "
        "the geometry is read and its material keeps its factors",
    )
    assert scene.info["images"] == 2


def test_interleaved_normalized_and_sparse_accessors(tmp_path):
    doc = Doc()
    # Interleaved POSITION + 4 bytes of padding per vertex (byteStride 16).
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [9, 9, 9]], np.float32)
    interleaved = np.zeros((4, 4), np.float32)
    interleaved[:, :3] = pos
    bv = doc.view(interleaved.tobytes(), stride=16)
    acc = {"bufferView": bv, "componentType": 5126, "count": 4, "type": "VEC3"}
    doc.json["accessors"].append(acc)
    # Sparse: replace vertex 3 by (0, 0, 2).
    sparse_idx = doc.view(np.array([3], np.uint8).tobytes())
    sparse_val = doc.view(np.array([0, 0, 2], np.float32).tobytes())
    acc["sparse"] = {
        "count": 1,
        "indices": {"bufferView": sparse_idx, "componentType": 5121},
        "values": {"bufferView": sparse_val},
    }
    # Normalized int16 positions (KHR_mesh_quantization style): 32767 -> 1.0.
    q = np.array([[0, 0, 0], [32767, 0, 0], [0, -32767, 0]], np.int16)
    qa = doc.accessor(q, normalized=True)
    idx = doc.accessor(np.array([0, 1, 2, 0, 1, 3], np.uint8))
    doc.node(mesh=doc.mesh({"attributes": {"POSITION": 0}, "indices": idx}))
    doc.node(mesh=doc.mesh({"attributes": {"POSITION": qa}}))
    scene = read_gltf(doc.write_glb(tmp_path / "acc.glb"))
    assert np.array_equal(scene.points[:4], [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 2]])
    assert np.allclose(scene.points[4:], [[0, 0, 0], [1, 0, 0], [0, -1, 0]])
    assert scene.triangles.tolist() == [[0, 1, 2], [0, 1, 3], [4, 5, 6]]


def test_ext_mesh_gpu_instancing(tmp_path):
    doc = Doc()
    m = doc.mesh(doc.prim([[0, 0, 0], [1, 0, 0], [0, 1, 0]]))
    t = doc.accessor(np.array([[0, 0, 0], [0, 0, 5]], np.float32))
    s = doc.accessor(np.array([[1, 1, 1], [2, 2, 2]], np.float32))
    doc.node(
        mesh=m,
        name="grass",
        translation=[1.0, 0.0, 0.0],
        extensions={"EXT_mesh_gpu_instancing": {"attributes": {"TRANSLATION": t, "SCALE": s}}},
    )
    doc.json["extensionsUsed"] = doc.json["extensionsRequired"] = ["EXT_mesh_gpu_instancing"]
    scene = read_gltf(doc.write_glb(tmp_path / "inst.glb"))
    assert scene.prims.paths == (
        "nodes[0]:grass/instances[0]/primitives[0]",
        "nodes[0]:grass/instances[1]/primitives[0]",
    )
    assert np.allclose(scene.points[3:], [[1, 0, 5], [3, 0, 5], [1, 2, 5]])


def test_info_counts_skins_and_animations(tmp_path):
    doc = two_boxes(gap=0.0)
    doc.json["skins"] = [{"joints": [0, 1]}, {"joints": [1]}]
    doc.json["animations"] = [{"channels": [], "samplers": []}]
    scene = read_gltf(doc.write_glb(tmp_path / "info.glb"))
    assert scene.info == {
        "nodes": 2,
        "meshes": 1,
        "primitives": 1,
        "mesh_nodes": 2,
        "skins": 2,
        "joints": 2,
        "animations": 1,
        "materials": 0,
        "images": 0,
        "generator": "usdrig tests",
    }


def test_read_is_deterministic(tmp_path):
    path = two_boxes(gap=0.5).write_glb(tmp_path / "d.glb")
    a, b = read_gltf(path), read_gltf(path)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.triangles, b.triangles)
    assert a.prims.paths == b.prims.paths and a.info == b.info


def test_overflowing_transform_is_an_error(tmp_path):
    doc = two_boxes(gap=0.0)
    doc.json["nodes"][1]["scale"] = [1e308, 1e308, 1e308]
    doc.json["nodes"][1]["translation"] = [1e308, 0, 0]
    with pytest.raises(GltfError, match=r"nodes\[1\]: the world transform of nodes\[1\]:right"):
        read_gltf(doc.write_glb(tmp_path / "big.glb"))


def test_known_required_extensions_are_accepted(tmp_path):
    doc = two_boxes(gap=0.0)
    doc.json["extensionsRequired"] = ["KHR_materials_unlit", "KHR_mesh_quantization"]
    assert read_gltf(doc.write_glb(tmp_path / "ext.glb")).triangles.shape == (24, 3)


# -- Draco -----------------------------------------------------------------------------


def draco_doc(
    tmp_path: Path,
    encoded: bytes,
    required: bool = True,
    counts: tuple[int, int] = (4, 6),
    name: str = "draco.glb",
) -> Path:
    """A GLB whose one primitive is *encoded*; *counts*: POSITION's and the indices' counts."""
    doc = Doc()
    bv = doc.view(encoded)
    doc.json["accessors"] = [
        {"componentType": 5126, "count": counts[0], "type": "VEC3"},
        {"componentType": 5125, "count": counts[1], "type": "SCALAR"},
    ]
    ext = {"KHR_draco_mesh_compression": {"bufferView": bv, "attributes": {"POSITION": 0}}}
    doc.node(mesh=doc.mesh({"attributes": {"POSITION": 0}, "indices": 1, "extensions": ext}))
    doc.json["extensionsUsed"] = ["KHR_draco_mesh_compression"]
    if required:
        doc.json["extensionsRequired"] = ["KHR_draco_mesh_compression"]
    return doc.write_glb(tmp_path / "draco.glb")


def test_draco_primitive_is_decoded(tmp_path):
    import DracoPy as dracopy  # a test dependency, so the decoder path always runs

    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float32)
    faces = np.array([[0, 1, 2], [0, 2, 3]], np.uint32)
    path = draco_doc(tmp_path, dracopy.encode(pts, faces, preserve_order=True))
    scene = read_gltf(path)
    assert np.allclose(scene.points, pts, atol=1e-3)
    assert scene.triangles.tolist() == faces.tolist()


def test_corrupt_draco_data_is_a_gltf_error(tmp_path):
    assert gltf._have_draco()
    with pytest.raises(GltfError, match=r"not a Draco bitstream \(no 'DRACO' magic\)"):
        read_gltf(draco_doc(tmp_path, b"not draco at all"))
    # A sound header over a body cut short reaches the decoder, which refuses it.
    whole = grid_draco(0)
    with pytest.raises(GltfError, match=r"Draco decoding failed"):
        read_gltf(draco_doc(tmp_path, whole[:20], counts=(36, 150)))


# Draco payloads built in code: a 6 x 6 grid of points, 50 triangles, each method.


def grid_mesh() -> tuple[np.ndarray, np.ndarray]:
    n = 6
    pts = np.array([[x, y, 0.1 * x * y] for y in range(n) for x in range(n)], np.float32)
    faces = []
    for y in range(n - 1):
        for x in range(n - 1):
            a = y * n + x
            faces += [[a, a + 1, a + n + 1], [a, a + n + 1, a + n]]
    return pts, np.array(faces, np.uint32)


def grid_draco(level: int, **kw: object) -> bytes:
    """compression_level 0 encodes sequentially, 7 with edgebreaker (checked below)."""
    import DracoPy as dracopy

    pts, faces = grid_mesh()
    return bytes(dracopy.encode(pts, faces, compression_level=level, **kw))


def varint(value: int) -> bytes:
    out = bytearray()
    while True:
        byte, value = value & 0x7F, value >> 7
        out.append(byte | (0x80 if value else 0))
        if not value:
            return bytes(out)


def skip_varint(data: bytes, pos: int) -> int:
    while data[pos] & 0x80:
        pos += 1
    return pos + 1


def with_counts(payload: bytes, faces: int, points: int) -> bytes:
    """*payload* (version 2.2, no metadata) with its connectivity header's counts replaced."""
    assert payload[:5] == b"DRACO" and payload[5:7] == b"\x02\x02" and payload[9:11] == b"\0\0"
    if payload[8] == 0:  # sequential: varUI32 num_faces, varUI32 num_points
        rest = skip_varint(payload, skip_varint(payload, 11))
        return payload[:11] + varint(faces) + varint(points) + payload[rest:]
    # edgebreaker: UI8 decoder type, varUI32 num_encoded_vertices, varUI32 num_faces
    rest = skip_varint(payload, skip_varint(payload, 12))
    return payload[:12] + varint(points) + varint(faces) + payload[rest:]


@pytest.mark.parametrize(("level", "method"), [(0, "sequential"), (7, "edgebreaker")])
def test_draco_header_counts_are_read(level, method):
    from usdrig.io.draco import parse_header

    for metadata in (False, True):  # the metadata section is stepped over
        head = parse_header(grid_draco(level, create_metadata=metadata))
        assert (head.version, head.method, head.faces, head.points) == ((2, 2), method, 50, 36)
    head = parse_header(with_counts(grid_draco(level), 10**9, 2**32 - 1))
    assert (head.faces, head.points) == (10**9, 2**32 - 1)


@pytest.mark.parametrize("level", [0, 7])
def test_valid_draco_payloads_decode_as_the_decoder_gives_them(tmp_path, level):
    import DracoPy as dracopy

    payload = grid_draco(level)
    mesh = dracopy.decode(payload)
    want_points = np.asarray(mesh.points, np.float64).reshape(-1, 3)
    want_faces = np.asarray(mesh.faces, np.int64).reshape(-1, 3)
    scene = read_gltf(draco_doc(tmp_path, payload, counts=(len(want_points), 150)))
    assert np.array_equal(scene.points, want_points)
    assert np.array_equal(scene.triangles, want_faces)
    assert scene.triangles.shape == (50, 3) and not scene.warnings


@pytest.mark.parametrize("level", [0, 7])
@pytest.mark.parametrize(
    ("faces", "points", "message"),
    [
        (2**32 - 1, 36, r"4294967295 Draco faces, over the limit of 20000000"),
        (10**9, 36, r"1000000000 Draco faces, over the limit of 20000000"),
        (50, 2**32 - 1, r"4294967295 Draco points, over the limit of 60000000"),
        (51, 36, r"declares 51 faces need 153 indices, more than accessors\[1\] \(indices\)"),
        (50, 37, r"declares 37 points, more than accessors\[0\] \(POSITION\) declares \(36\)"),
    ],
)
def test_huge_draco_counts_are_refused_before_decoding(
    tmp_path, monkeypatch, level, faces, points, message
):
    import DracoPy as dracopy

    def never(*_args: object) -> None:
        raise AssertionError("the decoder was called")

    monkeypatch.setattr(dracopy, "decode", never)
    path = draco_doc(tmp_path, with_counts(grid_draco(level), faces, points), counts=(36, 150))
    with pytest.raises(usdrig_errors.InputError, match=message) as err:
        read_gltf(path)
    line = err.value.one_line()
    assert "\n" not in line and "meshes[0].primitives[0].extensions" in line


@pytest.mark.parametrize("level", [0, 7])
def test_huge_draco_counts_through_the_command_line(tmp_path, capsys, level):
    from usdrig.cli import main

    path = draco_doc(tmp_path, with_counts(grid_draco(level), 2**32 - 1, 2**32 - 1))
    assert main(["inspect", str(path)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "4294967295 Draco faces, over the limit of 20000000" in err
    # The limits are the read options': a lower --max-triangles refuses the sound payload.
    sound = draco_doc(tmp_path, grid_draco(level), counts=(36, 150), name="sound.glb")
    assert main(["inspect", str(sound)]) == 0
    capsys.readouterr()
    assert main(["inspect", str(sound), "--max-triangles", "49"]) == 2
    assert "50 Draco faces, over the limit of 49" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda b: b[:5] + b"\x03\x00" + b[7:], r"version 3\.0 is not supported"),
        (lambda b: b[:5] + b"\x01\x03" + b[7:], r"version 1\.3 is not supported"),
        (lambda b: b[:7] + b"\x00" + b[8:], r"the payload is a point cloud, not a triangular mesh"),
        (lambda b: b[:7] + b"\x05" + b[8:], r"encoder type 5, not a triangular mesh"),
        (lambda b: b[:8] + b"\x02" + b[9:], r"unknown Draco encoder method 2"),
        (lambda b: b[:9] + b"\x01\x00" + b[11:], r"unknown Draco header flags 0x0001"),
        (lambda b: b[:11] + b"\x07" + b[12:], r"unknown edgebreaker decoder type 7"),
        (lambda b: b[:13], r"the payload ends inside its header \(num_faces at byte 13"),
        (lambda b: b[:12] + b"\xff" * 8, r"is a varint longer than 5 bytes"),
        (lambda b: b[:3], r"not a Draco bitstream"),
    ],
)
def test_unsupported_draco_headers_are_one_line(tmp_path, change, message):
    path = draco_doc(tmp_path, change(grid_draco(7)), counts=(36, 150))
    with pytest.raises(GltfError, match=message) as err:
        read_gltf(path)
    assert "\n" not in err.value.one_line()


def test_draco_metadata_lengths_are_checked():
    from usdrig.io.draco import DracoHeaderError, parse_header

    payload = grid_draco(7, create_metadata=True)
    assert payload[9:11] == b"\x00\x80"  # the metadata flag
    cut = payload[:11] + varint(0) + varint(10**6)  # no attribute metadata, 10**6 entries
    with pytest.raises(DracoHeaderError, match=r"declares 1000000 entries in fewer bytes"):
        parse_header(cut)


def test_draco_without_dracopy_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setattr(gltf, "_have_draco", lambda: False)
    path = draco_doc(tmp_path, b"\0" * 8)
    with pytest.raises(GltfError) as err:
        read_gltf(path)
    assert str(err.value) == (
        f"{path}: extensionsRequired[0]: KHR_draco_mesh_compression: the file is "
        "Draco-compressed and DracoPy is not installed; install the decoder with "
        "pip install 'usdrig[draco]'"
    )
    # Not required and no uncompressed fallback: still an error, not zeros.
    with pytest.raises(GltfError, match=r"usdrig\[draco\]"):
        read_gltf(draco_doc(tmp_path, b"\0" * 8, required=False))


def test_draco_without_dracopy_reads_the_uncompressed_fallback(tmp_path, monkeypatch):
    monkeypatch.setattr(gltf, "_have_draco", lambda: False)
    doc = Doc()
    prim = doc.prim([[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    ext = {"bufferView": doc.view(b"\0" * 8), "attributes": {"POSITION": 0}}
    prim["extensions"] = {"KHR_draco_mesh_compression": ext}
    doc.node(mesh=doc.mesh(prim))
    doc.json["extensionsUsed"] = ["KHR_draco_mesh_compression"]
    scene = read_gltf(doc.write_glb(tmp_path / "fallback.glb"))
    assert np.array_equal(scene.points, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    assert scene.warnings == (
        "meshes[0].primitives[0]: DracoPy not installed, uncompressed fallback read",
    )


# -- bad files, one per rule -----------------------------------------------------------


def _triangle_json(**changes: object) -> tuple[dict, bytes]:
    """A one-triangle glTF document and its buffer bytes (positions, then indices)."""
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "<f4")
    blob = positions.tobytes() + np.array([0, 1, 2, 0], "<u2").tobytes()
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
            {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"},
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": 36, "byteLength": 6},
        ],
        "buffers": [{"byteLength": 44}],
    }
    doc.update(changes)
    return doc, blob


def _data_uri(blob: bytes) -> str:
    return "data:application/octet-stream;base64," + base64.b64encode(blob).decode()


def _gltf_text(doc: dict, blob: bytes | None = None) -> bytes:
    if blob is not None:
        doc["buffers"][0]["uri"] = _data_uri(blob)
    return (json.dumps(doc, indent=1) + "\n").encode()


def bad_fixtures() -> dict[str, bytes]:
    """Name -> bytes of every file in tests/fixtures/bad/ that the glTF reader must refuse."""
    files: dict[str, bytes] = {}
    glb = glb_bytes({"asset": {"version": "2.0"}}, bytes(8))
    files["gltf_truncated.glb"] = glb[: len(glb) // 2]
    overrun = bytearray(glb)
    overrun[12:16] = struct.pack("<I", len(glb))  # JSON chunk longer than the file
    files["gltf_chunk_overrun.glb"] = bytes(overrun)
    files["gltf_bad_magic.glb"] = b"gLTF" + glb[4:]
    files["gltf_broken_json.gltf"] = b'{\n "asset": {"version": "2.0"}\n "scene": 0\n}\n'
    doc, _ = _triangle_json()
    doc["buffers"][0]["uri"] = "gltf_missing.bin"
    files["gltf_missing_buffer.gltf"] = _gltf_text(doc)
    doc, blob = _triangle_json()
    doc["buffers"][0]["uri"] = "gltf_short_buffer.bin"
    files["gltf_short_buffer.gltf"] = _gltf_text(doc)
    files["gltf_short_buffer.bin"] = blob[:20]
    doc, blob = _triangle_json()
    doc["bufferViews"][1]["byteOffset"] = 40
    files["gltf_bufferview_range.gltf"] = _gltf_text(doc, blob)
    doc, blob = _triangle_json()
    doc["accessors"][0]["count"] = 4
    files["gltf_accessor_range.gltf"] = _gltf_text(doc, blob)
    doc, blob = _triangle_json()
    doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = 5
    files["gltf_accessor_index.gltf"] = _gltf_text(doc, blob)
    doc, blob = _triangle_json()
    files["gltf_index_range.gltf"] = _gltf_text(doc, blob[:40] + struct.pack("<HH", 3, 0))
    doc, blob = _triangle_json()
    files["gltf_nan_position.gltf"] = _gltf_text(doc, struct.pack("<f", np.nan) + blob[4:])
    doc, blob = _triangle_json(asset={"version": "1.0"})
    files["gltf_version_1.gltf"] = _gltf_text(doc, blob)
    doc, blob = _triangle_json(extensionsRequired=["EXT_meshopt_compression"])
    files["gltf_meshopt.gltf"] = _gltf_text(doc, blob)
    doc, blob = _triangle_json()
    doc["bufferViews"][0]["extensions"] = {"EXT_meshopt_compression": {}}
    files["gltf_meshopt_view.gltf"] = _gltf_text(doc, blob)
    doc, blob = _triangle_json(extensionsRequired=["KHR_unknown_thing"])
    files["gltf_unknown_extension.gltf"] = _gltf_text(doc, blob)
    doc, blob = _triangle_json(nodes=[{"mesh": 0, "children": [1]}, {"children": [0]}])
    files["gltf_node_cycle.gltf"] = _gltf_text(doc, blob)
    return files


BAD_MESSAGES = {
    "gltf_truncated.glb": "truncated GLB: header declares 68 bytes, the file has 34; "
    "the download or copy was cut short; fetch the file again",
    "gltf_chunk_overrun.glb": "GLB chunk 0 at byte 12: truncated GLB: chunk declares "
    "68 bytes, only 48 remain",
    "gltf_bad_magic.glb": "bad GLB magic b'gLTF', expected b'glTF'; the file is not a GLB; "
    "check that it is not truncated or another format",
    "gltf_broken_json.gltf": "line 3 column 2: broken JSON: Expecting ',' delimiter; "
    "the file is truncated or hand-edited; re-export it",
    "gltf_missing_buffer.gltf": "buffers[0].uri: buffer file 'gltf_missing.bin' not found "
    "next to the glTF file; put the .bin file next to the .gltf, or use a .glb",
    "gltf_short_buffer.gltf": "buffers[0]: buffer holds 20 bytes but byteLength declares 44; "
    "the file is truncated; fetch or export it again",
    "gltf_bufferview_range.gltf": "bufferViews[1]: bytes 40..46 are outside buffers[0] (44 bytes)",
    "gltf_accessor_range.gltf": "accessors[0]: needs bytes 0..48 of bufferViews[0], "
    "which has 36 bytes",
    "gltf_accessor_index.gltf": "meshes[0].primitives[0].attributes.POSITION: accessors "
    "index 5 out of range (the file has 2 accessors)",
    "gltf_index_range.gltf": "meshes[0].primitives[0].indices: index 3 (at position 2) is out "
    "of range of POSITION count 3 (accessors[1] vs accessors[0])",
    "gltf_nan_position.gltf": "accessors[0]: POSITION holds NaN or infinite values at 1 of 3 "
    "vertices (first: vertex 0); fix or remove the broken vertices in the authoring tool",
    "gltf_version_1.gltf": "asset.version: glTF version 1.0 is not supported, only 2.x; "
    "convert the file to glTF 2.0 (e.g. with gltf-pipeline or Blender)",
    "gltf_meshopt.gltf": "extensionsRequired[0]: EXT_meshopt_compression is not supported "
    "(meshopt-compressed buffers); decompress it first, e.g. gltfpack -i in.glb -o out.glb "
    "-noq, or gltf-transform copy in.glb out.glb",
    "gltf_meshopt_view.gltf": "bufferViews[0]: EXT_meshopt_compression is not supported "
    "(meshopt-compressed buffer view); decompress it first, e.g. gltfpack -i in.glb "
    "-o out.glb -noq, or gltf-transform copy in.glb out.glb",
    "gltf_unknown_extension.gltf": "extensionsRequired[0]: the file requires extension "
    "KHR_unknown_thing, which usdrig cannot read; re-export the file without it",
    "gltf_node_cycle.gltf": "nodes[0]: nodes[0] is reached twice from scenes[0].nodes "
    "(cycle or shared child); the node hierarchy must be a forest",
}


def test_bad_fixtures_are_current():
    expected = bad_fixtures()
    committed = {p.name: p.read_bytes() for p in BAD.glob("gltf_*")}
    assert committed == expected, "run python tests/io/test_gltf.py to rewrite tests/fixtures/bad"


@pytest.mark.parametrize("name", sorted(BAD_MESSAGES))
def test_bad_file(name):
    path = BAD / name
    with pytest.raises(GltfError) as err:
        read_gltf(path)
    assert str(err.value) == f"{path}: {BAD_MESSAGES[name]}"
    assert "\n" not in str(err.value)


def test_every_bad_gltf_file_has_a_message():
    readable = {n for n in bad_fixtures() if not n.endswith(".bin")}
    assert readable == set(BAD_MESSAGES)


def test_missing_file(tmp_path):
    with pytest.raises(GltfError, match=r"nope\.glb: file not found; check the path"):
        read_gltf(tmp_path / "nope.glb")


# -- fuzzing: malformed input gives GltfError, never another exception ------------------


def _fuzz_doc() -> tuple[dict, bytes]:
    doc = two_boxes(gap=0.0)
    pts = [[0, 0, 0], [0, 1, 0], [1, 0, 0], [1, 1, 0]]
    doc.json["materials"] = [{"name": "m", "pbrMetallicRoughness": {"baseColorFactor": [1] * 4}}]
    strip = doc.mesh(doc.prim(pts, indices=[0, 1, 2, 3], mode=5, material=0))
    child = doc.node(root=False, mesh=strip, rotation=[0, 0, 0, 1], scale=[1, 2, 1])
    doc.json["nodes"][0]["children"] = [child]
    doc.json["accessors"][0]["sparse"] = {
        "count": 1,
        "indices": {"bufferView": doc.view(bytes([1])), "componentType": 5121},
        "values": {"bufferView": doc.view(np.zeros(3, np.float32).tobytes())},
    }
    doc.json["images"] = [{"uri": "missing.png"}]
    doc.json["skins"] = [{"joints": [0]}]
    t = doc.accessor(np.array([[0, 0, 0], [0, 0, 5]], np.float32))
    r = doc.accessor(np.array([[0, 0, 0, 127], [0, 127, 0, 0]], np.int8), normalized=True)
    instancing = {"attributes": {"TRANSLATION": t, "ROTATION": r}}
    doc.node(mesh=0, extensions={"EXT_mesh_gpu_instancing": instancing})
    return doc.gltf_json(None), bytes(doc.blob)


def _leaf_paths(obj, prefix=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield prefix + (k,)
            yield from _leaf_paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield prefix + (i,)
            yield from _leaf_paths(v, prefix + (i,))


def _set(obj, path, value):
    for key in path[:-1]:
        obj = obj[key]
    if value is _DELETE:
        del obj[path[-1]]
    else:
        obj[path[-1]] = value


_DELETE = object()
_BAD_VALUES = (_DELETE, -1, 7, 10**9, 10**400, 1.5, float("nan"), True, None, "x", [], {}, [0, "x"])


def test_fuzzed_json_raises_only_gltf_errors(tmp_path):
    doc, blob = _fuzz_doc()
    read_gltf(_write(tmp_path / "ok.glb", doc, blob))  # the unmutated file reads
    paths = list(_leaf_paths(doc))
    assert len(paths) > 100
    outcomes = {"read": 0, "refused": 0}
    for n, path in enumerate(paths):
        for value in _BAD_VALUES:
            mutated = json.loads(json.dumps(doc))
            _set(mutated, path, value)
            try:
                read_gltf(_write(tmp_path / f"f{n}.glb", mutated, blob))
                outcomes["read"] += 1
            except GltfError as e:
                assert "\n" not in str(e)
                outcomes["refused"] += 1
    assert outcomes["refused"] > 0 and outcomes["read"] > 0


def test_truncated_and_corrupted_glb_raise_only_gltf_errors(tmp_path):
    doc, blob = _fuzz_doc()
    data = glb_bytes(doc, blob)
    path = tmp_path / "t.glb"
    for n in range(len(data)):
        path.write_bytes(data[:n])
        with pytest.raises(GltfError):
            read_gltf(path)
    rng = np.random.default_rng(7)
    for _ in range(300):
        corrupt = bytearray(data)
        at = rng.integers(0, len(data), size=3)
        corrupt_bytes = rng.integers(0, 256, size=3)
        for a, b in zip(at, corrupt_bytes, strict=True):
            corrupt[a] = b
        path.write_bytes(bytes(corrupt))
        try:
            read_gltf(path)
        except GltfError:
            pass


def _write(path: Path, doc: dict, blob: bytes) -> Path:
    path.write_bytes(glb_bytes(doc, blob))
    return path


if __name__ == "__main__":
    if sys.argv[1:] != []:
        sys.exit("usage: python tests/io/test_gltf.py  (rewrites tests/fixtures/bad/gltf_*)")
    BAD.mkdir(parents=True, exist_ok=True)
    for name, data in bad_fixtures().items():
        (BAD / name).write_bytes(data)
