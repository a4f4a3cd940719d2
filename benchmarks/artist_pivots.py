"""Dislocation with the artist's pivots: is a missed dislocation target ours?

rigeval's dislocation follows, for each joint, the best-kept of the points where
its parts meet its parent's at rest. For every character and clip given, this
runs the main job twice on the same rig and mapping: once as usdrig places the
pivots, once with each joint's pivot moved to the bind position of the artist's
joint that moves most of its triangles (the ``gt/`` file; a joint whose artist
joint is already an ancestor's keeps its own, so a rig with more joints than
the artist's is not given one pivot for a whole chain). Both are measured with
``rigeval.py --gt --motion``. Where the artist's pivots dislocate as much, the
figure is what the measure makes of a limb turning where the artist turns it,
not a misplaced pivot.

Run: ``python benchmarks/artist_pivots.py [--data DIR] [--models A.glb ...] [--clips A.bvh ...]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
from benchdata import default_data_dir
from quality_rig import models, run_rigeval
from scipy.spatial import cKDTree

from usdrig.io import load_motion, load_scene
from usdrig.motion.animate import animate
from usdrig.rig.build import RigResult, rig_model
from usdrig.rig.components import split
from usdrig.usd.rig_stage import rig_to_stage
from usdrig.usd.stage import save_stage

CLIPS = ("cmu_12_01_walk.bvh", "bandai_kick.bvh", "jesse_dance.bvh")
DEFAULT_MODELS = (
    "character-male-a.glb",
    "character-male-b.glb",
    "character-female-b.glb",
    "character.glb",
    "Barbarian.glb",
    "Enemy_Large_Gun.glb",
    "Enemy_Large.glb",
)
# Not the Bee: its gt joints are not in the frame of its mesh (the artist
# pivots land 39 % of its height from ours, median), so the comparison is void.


def artist_pivots(details: RigResult, gt: dict) -> np.ndarray:
    """Each joint's pivot at its artist joint (see the module's text)."""
    rig, model = details.rig, details.rig.model
    scene = model.scene
    where = {str(j["node"]): np.asarray(j["bind_pos"], np.float64) for j in gt["joints"]}
    parts = cKDTree(np.array([p["centroid"] for p in gt["parts"]]))
    pivots = rig.joint_positions.copy()
    artist: dict[int, str] = {}
    for k in range(rig.n_joints):
        votes: dict[str, int] = {}
        for c in np.flatnonzero(rig.component_joint == k).tolist():
            tris = scene.triangles[model.tri_component == c]
            _, i = parts.query(scene.points[np.unique(tris)].mean(axis=0))
            node = str(gt["parts"][int(i)]["dominant_node"])
            votes[node] = votes.get(node, 0) + len(tris)
        if not votes:
            continue
        node = max(sorted(votes), key=votes.__getitem__)
        artist[k] = node
        above, seen = int(rig.joint_parents[k]), False
        while above >= 0:
            seen |= artist.get(above) == node
            above = int(rig.joint_parents[above])
        if node in where and not seen:
            pivots[k] = where[node]
    return pivots


def run(details: RigResult, clip: Path, out: Path, rigeval: Path, gt: Path) -> dict:
    animated = animate(details, load_motion(clip))
    stage = rig_to_stage(animated.rig, animation=animated.retargeted.animation, source_motion=clip)
    save_stage(stage, out)
    rep = run_rigeval(rigeval, out, gt, clip)
    anim, fid = rep.get("animation", {}), rep.get("fidelity", {})
    return {
        "median": anim.get("dislocation_median_pct"),
        "p95": anim.get("dislocation_p95_pct"),
        "angle": fid.get("angle_median_deg"),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(default_data_dir()))
    ap.add_argument("--models", nargs="*", default=list(DEFAULT_MODELS))
    ap.add_argument("--clips", nargs="*", default=list(CLIPS))
    ap.add_argument("--json", default=None, help="also write the rows as JSON")
    args = ap.parse_args()
    data = Path(args.data)
    rigeval = data.parent / "tools" / "rigeval.py"
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for model, gt_path, _entry in models(data):
            if model.name not in args.models:
                continue
            details = rig_model(split(load_scene(model), "islands"))
            pivots = artist_pivots(details, json.loads(gt_path.read_text()))
            theirs = replace(details, rig=replace(details.rig, joint_positions=pivots))
            moved = np.linalg.norm(pivots - details.rig.joint_positions, axis=1)
            lo, hi = details.rig.model.scene.bbox
            height = float(hi[1] - lo[1]) or 1.0
            for name in args.clips:
                clip = data / "motion" / "clips" / name
                ours = run(details, clip, Path(tmp) / "ours.usdc", rigeval, gt_path)
                art = run(theirs, clip, Path(tmp) / "artist.usdc", rigeval, gt_path)
                rows.append(
                    {
                        "model": model.name,
                        "clip": clip.stem,
                        "pivots_moved_median_pct": round(100 * float(np.median(moved)) / height, 2),
                        "ours": ours,
                        "artist": art,
                    }
                )
                print(f"measured {model.name} x {clip.name}", file=sys.stderr)
    print(
        "| model | clip | pivots moved, median % | ours: dislocation median / p95 % "
        "| artist pivots: median / p95 % | angle median, ours / artist |"
    )
    print("|" + " --- |" * 6)
    for r in rows:
        o, a = r["ours"], r["artist"]
        print(
            f"| {r['model']} | {r['clip']} | {r['pivots_moved_median_pct']} "
            f"| {o['median']} / {o['p95']} | {a['median']} / {a['p95']} "
            f"| {o['angle']} / {a['angle']} |"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
