"""Benchmark: read every shared model and split it into components.

Prints, per model of ``meshes/manifest.json``, triangles, components (islands)
and the median time of ``load_scene`` + ``split`` over several runs, and the
median time of ``usdrig motion`` (read + author + save .usdc) on two clips.

Run: ``python benchmarks/bench_readers.py [--data DIR] [--runs N]``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from bench_contact import median_seconds  # benchmarks/ is on sys.path when run as a script
from benchdata import default_data_dir

from usdrig.io import load_scene
from usdrig.rig.components import split
from usdrig.usd.motion_stage import write_motion


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = str(default_data_dir())
    ap.add_argument("--data", default=default)
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    data = Path(args.data)
    manifest = json.loads((data / "meshes" / "manifest.json").read_text())
    print(f"{'model':<28} {'tris':>7} {'parts':>6} {'read+split ms':>14}")
    for entry in manifest["models"]:
        path = data / entry["file"]
        model = split(load_scene(path))  # warm-up, and the counts
        sec = median_seconds(lambda p=path: split(load_scene(p)), args.runs)
        print(
            f"{path.name:<28} {model.scene.triangles.shape[0]:>7} {model.n_components:>6} "
            f"{sec * 1000:>14.1f}"
        )
    with tempfile.TemporaryDirectory() as tmp:
        for clip in ("cmu_12_01_walk.bvh", "cmu_01_03_climb.bvh"):
            src = data / "motion" / "clips" / clip
            out = Path(tmp) / "clip.usdc"
            sec = median_seconds(lambda s=src, o=out: write_motion(s, o), args.runs)
            print(f"usdrig motion {clip:<24} median {sec:.3f} s (read + author + save .usdc)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
