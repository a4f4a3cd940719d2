"""A textured multi-part model made in code: the demo robot with materials and textures.

The demo robot's GLB gets two UV sets on every primitive (planar projections
of its local positions, so a UV is a function of the point), vertex colours
on its first primitive, two images (a PNG in the binary chunk and one as a
data URI), a third image whose file is missing, and three materials that use
them in turn: an opaque one with a base-colour texture under
``KHR_texture_transform``, a metallic-roughness texture, a normal map on the
second UV set and ``KHR_materials_emissive_strength``; a double-sided MASK
one; a BLEND one whose occlusion map is missing.
"""

from __future__ import annotations

import json
import struct
import zlib
from pathlib import Path

import numpy as np

from usdrig import demo
from usdrig.core.glb import glb_container

TRANSFORM = {"offset": [0.25, 0.1], "rotation": 0.3, "scale": [2.0, 0.5]}
MATERIALS = [
    {
        "name": "Body Paint",
        "pbrMetallicRoughness": {
            "baseColorFactor": [0.9, 0.8, 0.7, 1.0],
            "baseColorTexture": {
                "index": 0,
                "extensions": {"KHR_texture_transform": TRANSFORM},
            },
            "metallicFactor": 0.25,
            "roughnessFactor": 0.75,
            "metallicRoughnessTexture": {"index": 2},
        },
        "normalTexture": {"index": 1, "texCoord": 1, "scale": 0.5},
        "emissiveFactor": [0.1, 0.2, 0.3],
        "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 2.0}},
    },
    {
        "name": "Leaf",
        "pbrMetallicRoughness": {"baseColorTexture": {"index": 1, "texCoord": 1}},
        "alphaMode": "MASK",
        "alphaCutoff": 0.3,
        "doubleSided": True,
    },
    {
        "name": "Glass",
        "pbrMetallicRoughness": {"baseColorFactor": [0.2, 0.4, 0.6, 0.4], "metallicFactor": 0.0},
        "occlusionTexture": {"index": 3, "strength": 0.7},
        "alphaMode": "BLEND",
    },
]


def png(width: int, height: int, seed: int) -> bytes:
    """An RGBA PNG of a fixed pattern (bytes identical on every call)."""
    rng = np.random.default_rng(seed)
    pixels = rng.integers(0, 256, (height, width, 4), dtype=np.uint8)
    raw = b"".join(b"\0" + pixels[y].tobytes() for y in range(height))

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    header = struct.pack(">IIBBBBB", width, height, 8, 6, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(raw, 9))
        + chunk(b"IEND", b"")
    )


IMAGE_0 = png(8, 4, 0)
IMAGE_1 = png(4, 4, 1)


def uv0(local: np.ndarray) -> np.ndarray:
    return np.stack([0.5 + 0.8 * local[:, 0], 0.5 - 0.6 * local[:, 1]], axis=1)


def uv1(local: np.ndarray) -> np.ndarray:
    return np.stack([0.3 + 0.5 * local[:, 2], 0.2 + 0.9 * local[:, 1]], axis=1)


def _split(raw: bytes) -> tuple[dict, bytes]:
    n_json = struct.unpack_from("<I", raw, 12)[0]
    doc = json.loads(raw[20 : 20 + n_json])
    b0 = 20 + n_json
    n_bin = struct.unpack_from("<I", raw, b0)[0]
    return doc, raw[b0 + 8 : b0 + 8 + n_bin]


def _join(doc: dict, binary: bytes) -> bytes:
    return glb_container(json.dumps(doc, separators=(",", ":")).encode(), binary)


def textured_glb_bytes() -> bytes:
    doc, binary = _split(demo.robot_glb_bytes())
    data = bytearray(binary)

    def add(array: np.ndarray) -> int:
        data.extend(b"\0" * (-len(data) % 4))
        doc["bufferViews"].append(
            {"buffer": 0, "byteOffset": len(data), "byteLength": array.nbytes}
        )
        data.extend(array.tobytes())
        return len(doc["bufferViews"]) - 1

    def accessor(array: np.ndarray, kind: str) -> int:
        doc["accessors"].append(
            {"bufferView": add(array), "componentType": 5126, "count": len(array), "type": kind}
        )
        return len(doc["accessors"]) - 1

    for m, mesh in enumerate(doc["meshes"]):
        for prim in mesh["primitives"]:
            acc = doc["accessors"][prim["attributes"]["POSITION"]]
            view = doc["bufferViews"][acc["bufferView"]]
            start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
            local = np.frombuffer(binary, np.float32, acc["count"] * 3, start).reshape(-1, 3)
            prim["attributes"]["TEXCOORD_0"] = accessor(uv0(local).astype(np.float32), "VEC2")
            prim["attributes"]["TEXCOORD_1"] = accessor(uv1(local).astype(np.float32), "VEC2")
            if m == 0:
                rgba = np.tile(np.float32([0.2, 0.5, 0.8, 0.9]), (acc["count"], 1))
                prim["attributes"]["COLOR_0"] = accessor(rgba, "VEC4")
            prim["material"] = m % 3
    image_view = add(np.frombuffer(IMAGE_0, np.uint8))
    import base64

    doc["images"] = [
        {"name": "paint", "bufferView": image_view, "mimeType": "image/png"},
        {"uri": "data:image/png;base64," + base64.b64encode(IMAGE_1).decode()},
        {"uri": "missing_occlusion.png"},
    ]
    doc["samplers"] = [{"wrapS": 33071, "wrapT": 33648}]
    doc["textures"] = [
        {"source": 0, "sampler": 0},
        {"source": 1},
        {"source": 0},
        {"source": 2},
    ]
    doc["materials"] = MATERIALS
    doc["extensionsUsed"] = ["KHR_texture_transform", "KHR_materials_emissive_strength"]
    doc["buffers"][0]["byteLength"] = len(data) + (-len(data) % 4)
    return _join(doc, bytes(data))


def write_textured_inputs(folder: Path) -> tuple[Path, Path]:
    """The textured robot (``textured.glb``) and the demo walk (``walk.bvh``) in *folder*."""
    folder.mkdir(parents=True, exist_ok=True)
    model = folder / "textured.glb"
    model.write_bytes(textured_glb_bytes())
    walk = folder / "walk.bvh"
    walk.write_text(demo.walk_bvh_text(frames=20))
    return model, walk
