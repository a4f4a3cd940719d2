"""Quality of the main job (rig + mapping + retargeting), measured with rigeval.

For every multi-part model of the shared manifest that has a ``gt/`` file and
each of the clips ``cmu_12_01_walk.bvh`` and ``bandai_kick.bvh`` (or the clips
given with ``--clips``), runs the main job in-process (``usdrig.api.rig(model,
clip)``), then ``../shared/tools/rigeval.py OUT --gt GT --json`` in a separate
process, and prints a Markdown table: structure problems, joint dislocation
(median, 95th percentile, max, % of model height), mean vertex motion, mapped
joints, biped checks correct.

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

CLIPS = ("cmu_12_01_walk.bvh", "bandai_kick.bvh")


def measure(model: Path, gt: Path, clip: Path, out_dir: Path, rigeval: Path) -> dict:
    out = out_dir / f"{model.stem}__{clip.stem}.usdc"
    res = rig(model, clip, output=out)
    rep = run_rigeval(rigeval, out, gt)
    anim, mp = rep.get("animation", {}), rep.get("mapping", {})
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
        "seconds": round(sum(res.timings.values()), 2),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = str(default_data_dir())
    ap.add_argument("--data", default=default)
    ap.add_argument("--clips", nargs="*", default=None, help="clip file names in motion/clips")
    ap.add_argument("--models", nargs="*", default=None, help="only these model file names")
    ap.add_argument("--out", default=None, help="keep the stages in this folder")
    ap.add_argument("--json", default=None, help="also write the rows as JSON")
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
                    f"measured {model.name} x {clip.name}: median {r['dislocation_median_pct']} "
                    f"p95 {r['dislocation_p95_pct']} motion {r['mean_vertex_motion_pct']} "
                    f"biped {r['biped_correct']}/{r['biped_checks']}",
                    file=sys.stderr,
                )
    print(
        "| model | clip | joints | mapped | dislocation median % | p95 % | max % "
        "| mean vertex motion % | biped checks correct | structure problems |"
    )
    print("|" + " --- |" * 10)
    for r in rows:
        star = " *" if r["character"] else ""
        checks = f"{r['biped_correct']}/{r['biped_checks']}" if r["biped_checks"] else "-"
        print(
            f"| {r['model']}{star} | {r['clip']} | {r['joints']} | {r['mapped']} "
            f"| {r['dislocation_median_pct']} | {r['dislocation_p95_pct']} "
            f"| {r['dislocation_max_pct']} | {r['mean_vertex_motion_pct']} | {checks} "
            f"| {len(r['structure'])} |"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
