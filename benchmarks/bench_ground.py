"""A floor under every character: does the rig stay the character's?

Library models often stand on a display plate of their own. For every
character of the shared manifest (``quality_rig.CHARACTERS``), this writes a
copy of its glTF with one more node, a disc 4 % of the model's height thick
whose top is the model's lowest point and whose radius is 0.6 of its larger
horizontal extent (``with_plate``), runs the main job on both with the walk
(in-process) and prints per character: the joints of the original and of the
plated model (a ``ground`` joint left out), whether they are the same, and
the share of the character's surface driven by the same clip joint as in the
original (a part's driver: its joint's clip joint, or its nearest driven
ancestor's); with ``--no-ground`` the plate is rigged as a part (the rig
before ``usdrig.rig.ground``).

Run: ``python benchmarks/bench_ground.py [--data DIR] [--models A.glb ...] [--no-ground]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
from benchdata import default_data_dir
from pygltflib import GLTF2, Accessor, Buffer, BufferView, Mesh, Node, Primitive
from quality_rig import CHARACTERS, models

from usdrig.api import Options, rig
from usdrig.io import load_scene

CLIP = "cmu_12_01_walk.bvh"


def disc(
    centre: np.ndarray, radius: float, thick: float, up: int, n: int = 48
) -> tuple[np.ndarray, np.ndarray]:
    """Points and triangles of a closed disc (a prism over an *n*-gon) whose top
    face is at ``centre[up]``."""
    a = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    h = [x for x in range(3) if x != up]
    ring = np.zeros((n, 3))
    ring[:, h[0]] = centre[h[0]] + radius * np.cos(a)
    ring[:, h[1]] = centre[h[1]] + radius * np.sin(a)
    top, bottom = ring.copy(), ring.copy()
    top[:, up] = centre[up]
    bottom[:, up] = centre[up] - thick
    c_top, c_bottom = centre.copy(), centre.copy()
    c_bottom[up] -= thick
    pts = np.vstack([top, bottom, c_top[None], c_bottom[None]])
    tris = []
    for i in range(n):
        j = (i + 1) % n
        tris += [(i, n + i, n + j), (i, n + j, j), (2 * n, i, j), (2 * n + 1, n + j, n + i)]
    return pts, np.array(tris, np.int64)


def with_plate(src: Path, out: Path) -> Path:
    """*src* (a .glb) with a disc node under its feet, written to *out*."""
    scene = load_scene(src)
    lo, hi = scene.bbox
    up = 2 if scene.up_axis == "Z" else 1
    h = [x for x in range(3) if x != up]
    height = float(hi[up] - lo[up])
    centre = (lo + hi) / 2.0
    centre[up] = lo[up]
    radius = 0.6 * float(max(hi[h] - lo[h]))
    pts, tris = disc(centre, radius, 0.04 * height, up)
    return with_mesh(src, out, pts, tris)


def with_mesh(src: Path, out: Path, pts: np.ndarray, tris: np.ndarray) -> Path:
    """*src* (a .glb) with one more node, a mesh named Plate of *pts* and
    *tris* in the scene's frame, written to *out*."""
    g = GLTF2().load(str(src))
    blob = bytearray(g.binary_blob() or b"")
    while len(blob) % 4:
        blob.append(0)
    p32 = pts.astype(np.float32).tobytes()
    i32 = tris.astype(np.uint32).tobytes()
    off_p = len(blob)
    blob += p32
    off_i = len(blob)
    blob += i32
    if not g.buffers:
        g.buffers.append(Buffer(byteLength=0))
    g.buffers[0].byteLength = len(blob)
    bv = len(g.bufferViews)
    g.bufferViews += [
        BufferView(buffer=0, byteOffset=off_p, byteLength=len(p32), target=34962),
        BufferView(buffer=0, byteOffset=off_i, byteLength=len(i32), target=34963),
    ]
    acc = len(g.accessors)
    g.accessors += [
        Accessor(
            bufferView=bv,
            componentType=5126,
            count=len(pts),
            type="VEC3",
            min=pts.min(axis=0).astype(float).tolist(),
            max=pts.max(axis=0).astype(float).tolist(),
        ),
        Accessor(bufferView=bv + 1, componentType=5125, count=tris.size, type="SCALAR"),
    ]
    g.meshes.append(
        Mesh(name="Plate", primitives=[Primitive(attributes={"POSITION": acc}, indices=acc + 1)])
    )
    g.nodes.append(Node(name="Plate", mesh=len(g.meshes) - 1))
    g.scenes[g.scene or 0].nodes.append(len(g.nodes) - 1)
    g.set_binary_blob(bytes(blob))
    g.save_binary(str(out))
    return out


def _drivers(path: Path, clip: Path, ground: bool) -> tuple[tuple[str, ...], np.ndarray]:
    """The main job's rig joints (a ``ground`` joint left out) and, per triangle
    of the rigged model, the clip joint that drives it (its joint's, or its
    nearest driven ancestor's; "" for none)."""
    res = rig(path, clip, options=Options(ground=ground), validate=False)
    r, m = res.animated.rig, res.animated.mapping
    names = tuple(n for n in res.rig.joint_names if n != "ground")
    own = [m.motion_joints[x] if x >= 0 else "" for x in m.source.tolist()]
    driver = []
    for j in range(r.n_joints):
        k = j
        while k >= 0 and not own[k]:
            k = int(r.joint_parents[k])
        driver.append(own[k] if k >= 0 else "")
    tri = r.component_joint[r.model.tri_component]
    return names, np.array(driver, dtype=object)[tri]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=default_data_dir())
    ap.add_argument("--models", nargs="*", default=None)
    ap.add_argument("--no-ground", action="store_true", help="rig the plate as a part")
    args = ap.parse_args(argv)
    clip = args.data / "motion" / "clips" / CLIP
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for src, _gt, _entry in models(args.data):
            if src.name not in CHARACTERS or (args.models and src.name not in args.models):
                continue
            if src.suffix.lower() != ".glb":
                continue
            plated = with_plate(src, Path(tmp) / f"plated_{src.name}")
            a, da = _drivers(src, clip, True)
            b, db = _drivers(plated, clip, not args.no_ground)
            scene = load_scene(src)
            p = scene.points[scene.triangles]
            area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
            # the plate's triangles come last: the character's are the original's
            same = float(area[da == db[: da.shape[0]]].sum() / area.sum())
            rows.append((src.name, len(a), len(b), a == b, same))
            print(f"measured {src.name}", file=sys.stderr)
    print(
        "| model | joints | on a plate (a ground joint left out) | same joints "
        "| surface driven by the same clip joint |"
    )
    print("| --- | --- | --- | --- | --- |")
    for name, na, nb, sr, same in rows:
        print(f"| {name} | {na} | {nb} | {'yes' if sr else 'no'} | {same:.3f} |")
    kept = sum(r[4] > 0.999 for r in rows)
    print(f"\n{kept} of {len(rows)} characters move as they do without the plate")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
