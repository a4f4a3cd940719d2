"""Reading usdrig's glTF output back in the tests: accessors, and glTF skinning in numpy.

:func:`skinned_points` poses the skin as the glTF 2.0 specification says a
viewer does (node TRS, or the animation's sample, up the node tree; joint
matrix = world x inverseBindMatrix; weighted sum over JOINTS_0 / WEIGHTS_0),
so the output can be compared with UsdSkel's own skinning of the stage.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path
from urllib.parse import unquote

import numpy as np

_DTYPE = {5126: "<f4", 5121: "u1", 5123: "<u2", 5125: "<u4"}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def read_asset(path: Path) -> tuple[dict, bytes]:
    """(document, buffer 0) of a .glb, or of a .gltf with its .bin beside it."""
    raw = path.read_bytes()
    if raw[:4] == b"glTF":
        n_json = struct.unpack_from("<I", raw, 12)[0]
        doc = json.loads(raw[20 : 20 + n_json])
        b0 = 20 + n_json
        n_bin = struct.unpack_from("<I", raw, b0)[0]
        return doc, raw[b0 + 8 : b0 + 8 + n_bin]
    doc = json.loads(raw)
    return doc, (path.parent / unquote(doc["buffers"][0]["uri"])).read_bytes()


def accessor(doc: dict, binary: bytes, index: int) -> np.ndarray:
    """An accessor's values, (count, width) (or (count,) for SCALAR)."""
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    width = _WIDTH[acc["type"]]
    arr = np.frombuffer(binary, _DTYPE[acc["componentType"]], acc["count"] * width, start)
    return arr.reshape(acc["count"], width) if width > 1 else arr


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = (float(v) for v in q / np.linalg.norm(q))
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _local(t, r, s) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = _quat_matrix(np.asarray(r, float)) @ np.diag(np.asarray(s, float))
    m[:3, 3] = t
    return m


def skinned_points(doc: dict, binary: bytes, key: int | None) -> dict[str, np.ndarray]:
    """World positions of every skinned mesh node, "<node name>" -> (N, 3).

    *key* is the index of the animation's keyframe to pose (every sampler
    shares one input); None poses the nodes' own TRS (the rest pose).
    """
    nodes = doc["nodes"]
    trs = [
        [
            n.get("translation", [0, 0, 0]),
            n.get("rotation", [0, 0, 0, 1]),
            n.get("scale", [1, 1, 1]),
        ]
        for n in nodes
    ]
    if key is not None:
        anim = doc["animations"][0]
        slot = {"translation": 0, "rotation": 1, "scale": 2}
        for ch in anim["channels"]:
            sampler = anim["samplers"][ch["sampler"]]
            values = accessor(doc, binary, sampler["output"])
            trs[ch["target"]["node"]][slot[ch["target"]["path"]]] = values[key]
    parent = {c: i for i, n in enumerate(nodes) for c in n.get("children", [])}
    world: dict[int, np.ndarray] = {}

    def world_of(i: int) -> np.ndarray:
        if i not in world:
            m = _local(*trs[i])
            world[i] = world_of(parent[i]) @ m if i in parent else m
        return world[i]

    skin = doc["skins"][0]
    ibm = accessor(doc, binary, skin["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
    joint_m = np.stack([world_of(j) @ ibm[k] for k, j in enumerate(skin["joints"])])
    out = {}
    for node in nodes:
        if "mesh" not in node:
            continue
        prim = doc["meshes"][node["mesh"]]["primitives"][0]
        pos = accessor(doc, binary, prim["attributes"]["POSITION"]).astype(np.float64)
        joints = accessor(doc, binary, prim["attributes"]["JOINTS_0"]).astype(np.int64)
        weights = accessor(doc, binary, prim["attributes"]["WEIGHTS_0"]).astype(np.float64)
        hom = np.concatenate([pos, np.ones((len(pos), 1))], axis=1)
        acc = np.zeros((len(pos), 4))
        for slot_k in range(4):
            m = joint_m[joints[:, slot_k]]  # (N, 4, 4)
            acc += weights[:, slot_k, None] * np.einsum("nij,nj->ni", m, hom)
        out[node["name"]] = acc[:, :3]
    return out
