"""Speed of ``usdrig preview``: BrainStem animated with the CMU walk, 8 frames x 2 views.

Runs the main job on ``brainstem/BrainStem.glb`` with ``cmu_12_01_walk.bvh``
in-process (not timed), then times, on the stage it wrote:

- posing: UsdSkel skinning of every Mesh at the 8 frames (once);
- rendering alone: framing and drawing the 16 cells at ``--size`` pixels per
  cell (default 512), median of ``--repeat`` runs (default 5); target 2 s;
- writing the PNG (median of the same runs).

As an in-run baseline, the same cells are drawn at 128 pixels per cell: the
ratio says how the cost grows with the pixels (16x the pixels).

Run: ``python benchmarks/bench_preview.py [--data DIR] [--size 512] [--repeat 5]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

from benchdata import default_data_dir
from pxr import Usd

from usdrig.api import rig
from usdrig.preview.image import write_image
from usdrig.preview.posing import pose_stage, stage_times
from usdrig.preview.sheet import framing, parse_views, render_cells


def _render(posed, views, size: int):
    cells = render_cells(posed.frames, framing(posed.frames, views, size, size))
    return cells


def _median_time(fn, repeat: int) -> tuple[float, list[float]]:
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - t0)
    return statistics.median(runs), runs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(default_data_dir()))
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    data = Path(args.data)
    model = data / "meshes" / "brainstem" / "BrainStem.glb"
    clip = data / "motion" / "clips" / "cmu_12_01_walk.bvh"
    if not model.is_file() or not clip.is_file():
        print(f"bench_preview: {model} or {clip} not found (use --data)", file=sys.stderr)
        return 2
    views = parse_views("front,side")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "brainstem_walk.usdc"
        rig(model, clip, output=out)
        stage = Usd.Stage.Open(str(out))
        times = stage_times(stage, 8)
        t0 = time.perf_counter()
        posed = pose_stage(stage, times)
        pose_s = time.perf_counter() - t0
        _render(posed, views, args.size)  # warm-up
        render_s, runs = _median_time(lambda: _render(posed, views, args.size), args.repeat)
        base_s, _ = _median_time(lambda: _render(posed, views, 128), args.repeat)
        import numpy as np

        cells = _render(posed, views, args.size)
        sheet = np.concatenate([np.concatenate(row, axis=1) for row in cells], axis=0)
        write_s, _ = _median_time(
            lambda: write_image(Path(tmp) / "sheet.png", sheet, {"usdrig:frames": "x"}),
            args.repeat,
        )
    print(f"BrainStem x cmu_12_01_walk: {posed.meshes} meshes, {posed.triangles} triangles")
    print(f"frames {len(times)} x views {len(views)} at {args.size} px per cell")
    print(f"posing (UsdSkel skinning, once): {pose_s:.3f} s")
    print(
        f"rendering alone: median {render_s:.3f} s of {args.repeat} "
        f"({', '.join(f'{r:.3f}' for r in runs)}); target 2 s"
    )
    print(f"baseline at 128 px per cell: {base_s:.3f} s; ratio {render_s / base_s:.2f}x")
    print(f"writing the {sheet.shape[1]}x{sheet.shape[0]} PNG: median {write_s:.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
