"""Quality of the main job (rig + mapping + retargeting), measured with rigeval.

For every multi-part model of the shared manifest that has a ``gt/`` file and
each of the clips ``cmu_12_01_walk.bvh``, ``bandai_kick.bvh`` and
``jesse_dance.bvh`` (or the clips given with ``--clips``), runs the main job
in-process (``usdrig.api.rig(model, clip)``), then
``../shared/tools/rigeval.py OUT --gt GT --motion CLIP --json`` in a separate
process, and prints a Markdown table: semantic agreement (the share of
triangles driven by a clip joint of the artist's body part and side), pose
fidelity (the angle between each limb chunk and the clip's limb: median, 95th
percentile, share of chunks within 30 degrees, the worst chunk), joint
dislocation (median, 95th percentile, % of model height), biped checks
correct, mapped joints and structure problems. ``--summary`` adds, per
character, how many of its clips meet every target of the motion issue
(angle median <= 10, >= 90 % of chunks within 30 degrees, semantic >= 0.9,
dislocation median <= 1 % and p95 <= 3 %, biped >= 90 %).

Run: ``python benchmarks/quality_main.py [--data DIR] [--clips A.bvh B.bvh] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from benchdata import default_data_dir
from quality_rig import CHARACTERS, models, run_rigeval

from usdrig.api import rig

CLIPS = ("cmu_12_01_walk.bvh", "bandai_kick.bvh", "jesse_dance.bvh")


def measure(model: Path, gt: Path, clip: Path, out_dir: Path, rigeval: Path) -> dict:
    out = out_dir / f"{model.stem}__{clip.stem}.usdc"
    res = rig(model, clip, output=out)
    rep = run_rigeval(rigeval, out, gt, clip)
    anim, mp, fid = rep.get("animation", {}), rep.get("mapping", {}), rep.get("fidelity", {})
    return {
        "model": model.name,
        "clip": clip.name,
        "character": model.name in CHARACTERS,
        "structure": rep.get("structure", []),
        "joints": res.rig.n_joints,
        "mapped": mp.get("mapped"),
        "dislocation_median_pct": anim.get("dislocation_median_pct"),
        "dislocation_p95_pct": anim.get("dislocation_p95_pct"),
        "dislocation_max_pct": anim.get("dislocation_max_pct"),
        "mean_vertex_motion_pct": anim.get("mean_vertex_motion_pct"),
        "biped_checks": mp.get("biped_checks"),
        "biped_correct": mp.get("biped_correct"),
        "semantic_agreement": mp.get("semantic_agreement"),
        "semantic_mismatches": mp.get("semantic_mismatches", []),
        "limb_chunks": fid.get("limb_chunks"),
        "angle_median_deg": fid.get("angle_median_deg"),
        "angle_p95_deg": fid.get("angle_p95_deg"),
        "within_30deg": fid.get("chunks_within_30deg"),
        "worst_chunk": fid.get("worst", ""),
        "seconds": round(sum(res.timings.values()), 2),
    }


def _misses(r: dict) -> list[str]:
    """The motion issue's targets a row misses."""
    out = []
    if (r["angle_median_deg"] or 0) > 10:
        out.append(f"angle {r['angle_median_deg']}")
    if (r["within_30deg"] if r["within_30deg"] is not None else 0) < 0.9:
        out.append(f"within30 {r['within_30deg']}")
    if (r["semantic_agreement"] or 0) < 0.9:
        out.append(f"semantic {r['semantic_agreement']}")
    if (r["dislocation_median_pct"] or 0) > 1 or (r["dislocation_p95_pct"] or 0) > 3:
        out.append(f"dislocation {r['dislocation_median_pct']}/{r['dislocation_p95_pct']}")
    if r["biped_checks"] and r["biped_correct"] / r["biped_checks"] < 0.9:
        out.append(f"biped {r['biped_correct']}/{r['biped_checks']}")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = str(default_data_dir())
    ap.add_argument("--data", default=default)
    ap.add_argument("--clips", nargs="*", default=None, help="clip file names in motion/clips")
    ap.add_argument("--models", nargs="*", default=None, help="only these model file names")
    ap.add_argument("--out", default=None, help="keep the stages in this folder")
    ap.add_argument("--json", default=None, help="also write the rows as JSON")
    ap.add_argument("--summary", action="store_true", help="add the targets met per character")
    args = ap.parse_args()
    data = Path(args.data)
    rigeval = data.parent / "tools" / "rigeval.py"
    clips = [data / "motion" / "clips" / c for c in (args.clips or CLIPS)]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = Path(args.out) if args.out else Path(tmp)
        out_dir.mkdir(parents=True, exist_ok=True)
        for model, gt, _entry in models(data):
            if args.models and model.name not in args.models:
                continue
            for clip in clips:
                rows.append(measure(model, gt, clip, out_dir, rigeval))
                r = rows[-1]
                print(
                    f"measured {model.name} x {clip.name}: semantic {r['semantic_agreement']} "
                    f"angle {r['angle_median_deg']} within30 {r['within_30deg']} "
                    f"dislocation {r['dislocation_median_pct']}/{r['dislocation_p95_pct']} "
                    f"biped {r['biped_correct']}/{r['biped_checks']}",
                    file=sys.stderr,
                )
    print(
        "| model | clip | semantic | angle median | p95 | within 30 deg | worst chunk "
        "| dislocation median % | p95 % | biped | mapped / joints | structure |"
    )
    print("|" + " --- |" * 12)
    for r in rows:
        star = " *" if r["character"] else ""
        checks = f"{r['biped_correct']}/{r['biped_checks']}" if r["biped_checks"] else "-"
        print(
            f"| {r['model']}{star} | {r['clip']} | {r['semantic_agreement']} "
            f"| {r['angle_median_deg']} | {r['angle_p95_deg']} | {r['within_30deg']} "
            f"| {r['worst_chunk']} | {r['dislocation_median_pct']} | {r['dislocation_p95_pct']} "
            f"| {checks} | {r['mapped']} / {r['joints']} | {len(r['structure'])} |"
        )
    if args.summary:
        print()
        print("| character | clips meeting every target | failing |")
        print("| --- | --- | --- |")
        for name in dict.fromkeys(r["model"] for r in rows if r["character"]):
            mine = [r for r in rows if r["model"] == name]
            fails = [f"{r['clip']}: {', '.join(why)}" for r in mine if (why := _misses(r))]
            print(f"| {name} | {len(mine) - len(fails)}/{len(mine)} | {'; '.join(fails)} |")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
