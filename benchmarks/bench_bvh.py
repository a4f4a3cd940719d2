"""Benchmark: read a BVH clip and compute every joint's world position at every frame.

The same job is timed with usdrig (``read_bvh`` + ``world_positions``) and with
bvhio 1.5.4 (``readAsHierarchy`` + ``loadPose(frame)`` and ``PositionWorld`` of
every joint for every frame), and the two results are compared.

Targets: usdrig median < 0.15 s and at least 50x faster than bvhio on
``motion/clips/cmu_01_03_climb.bvh`` (4511 frames, 31 joints).

Run: ``python benchmarks/bench_bvh.py [--data DIR] [--runs N] [--bvhio-runs M]``;
``DIR`` is the shared data folder (default ``$USDRIG_TEST_DATA`` or
``../shared/data``). Exit status 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from usdrig.io.bvh import read_bvh
from usdrig.motion.kinematics import world_positions

CLIP = Path("motion") / "clips" / "cmu_01_03_climb.bvh"
TARGET_SECONDS = 0.15
TARGET_RATIO = 50.0


def ours(path: Path) -> tuple[tuple[str, ...], np.ndarray]:
    m = read_bvh(path)
    return m.skeleton.names, world_positions(m)  # (F, J, 3)


def with_bvhio(path: Path) -> tuple[tuple[str, ...], np.ndarray]:
    import bvhio

    root = bvhio.readAsHierarchy(str(path))
    layout = [joint for joint, _index, _depth in root.layout()]
    first, last = root.getKeyframeRange()
    out = np.empty((last - first + 1, len(layout), 3))
    for f in range(first, last + 1):
        root.loadPose(f)
        out[f - first] = [tuple(j.PositionWorld) for j in layout]
    return tuple(j.Name for j in layout), out


def timed(fn, path: Path, runs: int) -> tuple[list[float], tuple[tuple[str, ...], np.ndarray]]:
    times, result = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        result = fn(path)
        times.append(time.perf_counter() - t0)
    return times, result


def main(argv: list[str] | None = None) -> int:
    default = Path(__file__).resolve().parent.parent.parent / "shared" / "data"
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path(os.environ.get("USDRIG_TEST_DATA", default)))
    ap.add_argument("--runs", type=int, default=7, help="usdrig runs (median), >= 5")
    ap.add_argument("--bvhio-runs", type=int, default=3, help="bvhio runs (median); it is slow")
    args = ap.parse_args(argv)
    path = args.data / CLIP
    if not path.is_file():
        print(f"clip not found: {path} (use --data or USDRIG_TEST_DATA)", file=sys.stderr)
        return 2
    runs = max(args.runs, 5)

    ours(path)  # warm-up: imports and first-touch page faults are not the reader's cost
    our_times, (names, ours_wp) = timed(ours, path, runs)
    bvhio_times, (bvhio_names, bvhio_wp) = timed(with_bvhio, path, max(args.bvhio_runs, 1))

    ours_med = statistics.median(our_times)
    bvhio_med = statistics.median(bvhio_times)
    ratio = bvhio_med / ours_med
    f, j = ours_wp.shape[:2]
    same = bvhio_wp[:, [bvhio_names.index(n) for n in names]]
    diff = float(np.abs(same - ours_wp).max())

    print(f"clip: {path} ({f} frames, {j} joints)")
    print(f"usdrig read_bvh + world_positions: median {ours_med:.4f} s over {runs} runs")
    print(
        f"bvhio readAsHierarchy + loadPose/PositionWorld per frame: median {bvhio_med:.2f} s "
        f"over {len(bvhio_times)} run(s) (fewer runs: one takes seconds)"
    )
    print(f"ratio bvhio / usdrig: {ratio:.0f}x")
    print(f"max |usdrig - bvhio| world position: {diff:.2e} (file units)")
    ok_time = ours_med < TARGET_SECONDS
    ok_ratio = ratio >= TARGET_RATIO
    print(f"target usdrig < {TARGET_SECONDS} s: {'met' if ok_time else 'MISSED'}")
    print(f"target >= {TARGET_RATIO:.0f}x faster than bvhio: {'met' if ok_ratio else 'MISSED'}")
    return 0 if ok_time and ok_ratio else 1


if __name__ == "__main__":
    sys.exit(main())
