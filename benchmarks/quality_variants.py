"""Does the main job depend on where a character stands, which way it faces or its units?

A rule that is right for a reason gives the same rig and the same motion
when the whole model is turned about its up axis, scaled or moved: a
character from another pack may face +X instead of +Z, be modelled in
centimetres or stand away from the origin. For every character of the shared
manifest (``quality_rig.CHARACTERS``) and every variant, this wraps the
glTF scene's root nodes in one new node carrying the variant's transform
(the file is otherwise unchanged: a copy in a temporary folder), moves the
artist rig's part centroids and joint positions the same way, runs the main
job with one clip in-process and measures the stage with
``../shared/tools/rigeval.py --gt --motion``. It prints, per character and
variant, the cut recall and ARI of the rig, the semantic agreement, the
fidelity angle median and share within 30 degrees and the dislocation
median / p95, and the rows of the variants whose figures differ from the
original's by more than a tolerance (0.02 for shares, 1 degree, 0.2 points
of dislocation): those are what a rule bound to the frame decides.

rigeval's biped check assumes the model faces +Z, so it is not reported
(a turned model fails it by construction); every other figure is measured in
the stage's own frame or after a best rotation and does not depend on it.

Run: ``python benchmarks/quality_variants.py [--data DIR] [--clip C.bvh] [--models M.glb ...]
[--json FILE]``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np
from benchdata import default_data_dir
from pygltflib import GLTF2, Node
from quality_rig import CHARACTERS, models, run_rigeval

from usdrig.api import Options, rig


def _turn(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    m = np.eye(4)
    m[0, 0], m[0, 2], m[2, 0], m[2, 2] = c, s, -s, c
    return m


def _scaled(k: float, offset: tuple[float, float, float]) -> np.ndarray:
    m = np.diag([k, k, k, 1.0])
    m[:3, 3] = offset
    return m


# name -> (4x4 matrix acting on column vectors (glTF's convention), in the
# model's frame; the main job's facing option).
VARIANTS: dict[str, tuple[np.ndarray, str]] = {
    "turned 90": (_turn(90.0), "auto"),
    "turned -90": (_turn(-90.0), "auto"),
    "turned 180": (_turn(180.0), "auto"),
    "turned 180, facing -Z": (_turn(180.0), "-Z"),
    "turned 33": (_turn(33.0), "auto"),
    "x100, moved": (_scaled(100.0, (150.0, 0.0, -80.0)), "auto"),
}

FIGURES = (
    ("cut_recall", 0.02),
    ("ari", 0.02),
    ("semantic_agreement", 0.02),
    ("angle_median_deg", 1.0),
    ("within_30deg", 0.02),
    ("dislocation_median_pct", 0.2),
    ("dislocation_p95_pct", 0.2),
)


def transformed_glb(src: Path, matrix: np.ndarray, out: Path, reverse: bool = False) -> Path:
    """Write *src* with its scene's root nodes under one new node of *matrix* (4x4,
    column vectors); with *reverse*, every node's children, the scene's nodes and
    every mesh's primitives listed in reverse order (another exporter's order).
    The file is otherwise unchanged. The tests share this (tests/conftest.py)."""
    g = GLTF2().load(str(src))
    scene = g.scenes[g.scene or 0]
    if reverse:
        for node in g.nodes:
            if node.children:
                node.children = list(reversed(node.children))
        for mesh in g.meshes:
            mesh.primitives = list(reversed(mesh.primitives))
        scene.nodes = list(reversed(scene.nodes))
    g.nodes.append(
        Node(name="variant", matrix=[float(v) for v in matrix.T.ravel()], children=scene.nodes)
    )
    scene.nodes = [len(g.nodes) - 1]
    g.save_binary(str(out))
    return out


def transformed_gt(src: Path, matrix: np.ndarray, out: Path) -> None:
    """Write the artist rig *src* with its positions moved by *matrix*."""
    gt = json.loads(src.read_text())

    def move(p: list[float]) -> list[float]:
        return [float(v) for v in matrix[:3, :3] @ np.asarray(p, float) + matrix[:3, 3]]

    for j in gt.get("joints", []):
        j["bind_pos"] = move(j["bind_pos"])
    for p in gt.get("parts", []):
        p["centroid"] = move(p["centroid"])
        if "bbox_min" in p and "bbox_max" in p:
            lo, hi = np.asarray(p["bbox_min"], float), np.asarray(p["bbox_max"], float)
            corners = np.array(
                [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
            )
            moved = corners @ matrix[:3, :3].T + matrix[:3, 3]
            p["bbox_min"], p["bbox_max"] = moved.min(0).tolist(), moved.max(0).tolist()
    out.write_text(json.dumps(gt))


def measure(
    model: Path, gt: Path, clip: Path, out_dir: Path, rigeval: Path, facing: str = "auto"
) -> dict:
    out = out_dir / f"{model.stem}.usdc"
    res = rig(model, clip, output=out, options=Options(facing=facing))
    assert res.animated is not None
    rep = run_rigeval(rigeval, out, gt, clip)
    g, anim, mp, fid = (rep.get(k, {}) for k in ("gt", "animation", "mapping", "fidelity"))
    return {
        "facing": f"{res.animated.rig_frame.facing} ({res.animated.rig_frame.facing_source})",
        # what our output is, to tell our changes from rigeval's sampling (its
        # samples follow the order of its parts, which follows their coordinates)
        "_rig": (
            res.rig.joint_names,
            res.rig.component_joint.tolist(),
            res.animated.mapping.source_names,
        ),
        "cut_recall": g.get("cut_recall"),
        "ari": g.get("ari"),
        "semantic_agreement": mp.get("semantic_agreement"),
        "angle_median_deg": fid.get("angle_median_deg"),
        "within_30deg": fid.get("chunks_within_30deg"),
        "dislocation_median_pct": anim.get("dislocation_median_pct"),
        "dislocation_p95_pct": anim.get("dislocation_p95_pct"),
    }


def _differs(a: dict, b: dict) -> list[str]:
    out = []
    for key, tol in FIGURES:
        x, y = a.get(key), b.get(key)
        if x is None or y is None:
            if x != y:
                out.append(f"{key} {x} -> {y}")
        elif abs(x - y) > tol:
            out.append(f"{key} {x} -> {y}")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(default_data_dir()))
    ap.add_argument("--clip", default="cmu_12_01_walk.bvh", help="clip file name in motion/clips")
    ap.add_argument("--models", nargs="*", default=None, help="only these model file names")
    ap.add_argument("--variants", nargs="*", default=None, help=f"of {', '.join(VARIANTS)}")
    ap.add_argument("--json", default=None, help="also write the rows as JSON")
    args = ap.parse_args()
    data = Path(args.data)
    rigeval = data.parent / "tools" / "rigeval.py"
    clip = data / "motion" / "clips" / args.clip
    names = args.variants or list(VARIANTS)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for model, gt, _entry in models(data):
            if model.name not in CHARACTERS or (args.models and model.name not in args.models):
                continue
            base = measure(model, gt, clip, work, rigeval)
            kept = {k: v for k, v in base.items() if k != "_rig"}
            rows.append({"model": model.name, "variant": "original", **kept, "same_rig": True})
            print(f"measured {model.name}: {base}", file=sys.stderr)
            for name in names:
                vdir = work / "".join(ch if ch.isalnum() else "_" for ch in name)
                vdir.mkdir(exist_ok=True)
                glb, vgt = vdir / model.name, vdir / gt.name
                matrix, facing = VARIANTS[name]
                transformed_glb(model, matrix, glb)
                transformed_gt(gt, matrix, vgt)
                r = measure(glb, vgt, clip, vdir, rigeval, facing)
                differs = _differs(base, r)
                same = r.pop("_rig") == base["_rig"]
                rows.append(
                    {
                        "model": model.name,
                        "variant": name,
                        **r,
                        "same_rig": same,
                        "differs": differs,
                    }
                )
                print(f"measured {model.name} {name}: {rows[-1]['differs']}", file=sys.stderr)
    print(
        "| model | variant | facing | same rig and mapping | cut recall | ARI | semantic "
        "| angle median | within 30 deg | dislocation median / p95 % | differs from the original |"
    )
    print("|" + " --- |" * 11)
    for r in rows:
        print(
            f"| {r['model']} | {r['variant']} | {r['facing']} | {'yes' if r['same_rig'] else 'no'} "
            f"| {r['cut_recall']} | {r['ari']} "
            f"| {r['semantic_agreement']} | {r['angle_median_deg']} | {r['within_30deg']} "
            f"| {r['dislocation_median_pct']} / {r['dislocation_p95_pct']} "
            f"| {'; '.join(r.get('differs', []))} |"
        )
    varied = [r for r in rows if r["variant"] != "original"]
    print()
    n = sum(1 for r in varied if r["differs"])
    same = sum(1 for r in varied if r["same_rig"])
    print(
        f"{n} of {len(varied)} variant runs differ from their original by rigeval; "
        f"{same} have the original's rig and mapping"
    )
    for name in names:
        mine = [r for r in varied if r["variant"] == name]
        print(
            f"- {name}: {sum(r['same_rig'] for r in mine)} of {len(mine)} the same rig and "
            f"mapping, {sum(not r['differs'] for r in mine)} the same figures"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
