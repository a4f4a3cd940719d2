"""Benchmark: ``usdrig batch``, a library at once.

Two parts, in one run:

* **Parallel speed-up.** Every multi-part shared model (every manifest entry
  with more than one part) times ``cmu_12_01_walk`` and ``bandai_kick``,
  ``usdrig batch ... --force --quiet`` as a whole process: ``--jobs 1`` (the
  baseline: serial, the same code path) and ``--jobs 2``, interleaved
  (serial, parallel, serial, parallel, ...) so that both see the same load.
  Target: ``--jobs 2`` at least 1.7x faster on two cores.
* **Scheduler overhead.** A synthetic library of 200 procedural models
  (generated here: rows of 2 to 9 touching boxes of random sizes, as USD
  files), rigged alone (``usdrig.api.batch`` with no clips) through a
  two-worker ``dask.distributed.LocalCluster`` started here, and, as the
  baseline in the same run, through the local pool with ``jobs=2``. Per-task
  overhead = (workers x wall time - sum of the tasks' own seconds) / tasks:
  the time a worker slot spends on a task outside the task's work (submitting,
  pickling, the round trips, the report). The cluster and each worker's runner
  process are started (and warmed up on one small batch) before the clock
  starts. Target: under 50 ms.

Every figure is printed with its individual runs; the summary is the median.
The machine is shared, so the figures move with its load: the script prints
the load average before and after.

Run: ``python benchmarks/bench_batch.py [--data DIR] [--rounds N] [--library N]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_main import _code_version
from benchdata import default_data_dir

CLIPS = ("motion/clips/cmu_12_01_walk.bvh", "motion/clips/bandai_kick.bvh")
TARGET_SPEEDUP = 1.7
TARGET_OVERHEAD_MS = 50.0


def multi_part_models(data: Path) -> list[str]:
    """Every model of the shared manifest with more than one part, in manifest order."""
    manifest = json.loads((data / "meshes" / "manifest.json").read_text())
    return [str(data / m["file"]) for m in manifest["models"] if (m.get("parts") or 0) > 1]


def write_box_row(path: Path, sizes: np.ndarray) -> None:
    """A USD model: boxes of the given (x, y, z) sizes in a row along x, each touching the next."""
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    root = UsdGeom.Xform.Define(stage, "/Model")
    stage.SetDefaultPrim(root.GetPrim())
    corners = np.array(
        [[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=np.float64
    )
    faces = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    x = 0.0
    for i, size in enumerate(sizes):
        lo = np.array([x, -size[1] / 2, -size[2] / 2])
        points = lo + corners * size
        mesh = UsdGeom.Mesh.Define(stage, f"/Model/Part{i:02d}")
        mesh.CreatePointsAttr([tuple(p) for p in points.tolist()])
        mesh.CreateFaceVertexCountsAttr([4] * 6)
        mesh.CreateFaceVertexIndicesAttr([v for f in faces for v in f])
        x += float(size[0]) - 0.01 * float(min(size[0], sizes[min(i + 1, len(sizes) - 1)][0]))
    stage.GetRootLayer().Save()


def write_library(folder: Path, n: int, seed: int = 0) -> list[str]:
    """*n* procedural models (2 to 9 boxes each) in *folder*; their paths."""
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for k in range(n):
        parts = int(rng.integers(2, 10))
        sizes = rng.uniform(0.3, 1.0, size=(parts, 3))
        path = folder / f"boxes_{k:03d}.usda"
        write_box_row(path, sizes)
        paths.append(str(path))
    return paths


def loadavg() -> str:
    try:
        return "load average " + " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "load average unknown"


_BURN = (
    "import time\n"
    "t0 = time.time()\n"
    "while time.time() - t0 < {s}: pass\n"
    "print(time.process_time())\n"
)


def cores_available(seconds: float = 5.0) -> float:
    """Cores two busy Python loops get together (2.0 on two idle cores): the machine's share."""
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _BURN.format(s=seconds)], stdout=subprocess.PIPE, text=True
        )
        for _ in range(2)
    ]
    return sum(float(p.communicate()[0]) for p in procs) / seconds


def bench_speedup(models: list[str], clips: list[str], rounds: int, out: Path) -> dict:
    times: dict[int, list[float]] = {1: [], 2: []}
    statuses: dict[int, dict[str, int]] = {}
    for r in range(rounds):
        for jobs in (1, 2):
            cmd = [sys.executable, "-m", "usdrig", "batch", *models, "--motion", *clips]
            cmd += ["--out", str(out / f"jobs{jobs}"), "--jobs", str(jobs), "--force", "--quiet"]
            c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            run = subprocess.run(cmd, capture_output=True, text=True, check=False)
            times[jobs].append(time.perf_counter() - t0)
            c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (c1.ru_utime - c0.ru_utime) + (c1.ru_stime - c0.ru_stime)
            doc = json.loads((out / f"jobs{jobs}" / "report.json").read_text())
            statuses[jobs] = doc["counts"]
            task_s = sum(row["seconds"] for row in doc["rows"])
            print(
                f"  round {r + 1}, --jobs {jobs}: {times[jobs][-1]:.1f} s wall, "
                f"{task_s:.1f} s in tasks, {cpu:.1f} s CPU "
                f"({cpu / times[jobs][-1]:.2f} cores busy on average), exit {run.returncode}, "
                f"{ {k: v for k, v in doc['counts'].items() if v} }",
                flush=True,
            )
    return {"times": times, "statuses": statuses}


def runner_startup(runs: int = 3) -> list[float]:
    """Seconds to start a runner process and import usdrig.api in it (what a local batch
    pays once per worker, and a Dask worker once in its life)."""
    from usdrig.batch.runner import Runner

    times = []
    for _ in range(runs):
        r = Runner()
        t0 = time.perf_counter()
        r._start(("usdrig.api",))
        times.append(time.perf_counter() - t0)
        r.stop()
    return times


def bench_overhead(library: list[str], warm: list[str], out: Path) -> dict:
    import distributed

    from usdrig import api

    results = {}
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        # Warm up: the workers import usdrig and start their runner processes.
        api.batch(warm, [], out / "warm-dask", scheduler=cluster, force=True)
        t0 = time.perf_counter()
        rows = api.batch(library, [], out / "dask", scheduler=cluster, force=True)
        results["dask"] = (time.perf_counter() - t0, rows)
    api.batch(warm, [], out / "warm-local", jobs=2, force=True)  # runners start per batch
    t0 = time.perf_counter()
    rows = api.batch(library, [], out / "local", jobs=2, force=True)
    results["local"] = (time.perf_counter() - t0, rows)
    return results


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=default_data_dir())
    ap.add_argument("--rounds", type=int, default=2, help="serial/parallel pairs (default 2)")
    ap.add_argument("--library", type=int, default=200, help="synthetic models (default 200)")
    ap.add_argument("--skip-speedup", action="store_true")
    ap.add_argument("--skip-overhead", action="store_true")
    args = ap.parse_args()
    import usdrig

    print(
        f"bench_batch {time.strftime('%Y-%m-%d')}, Python {platform.python_version()}, "
        f"usdrig {usdrig.__version__} ({_code_version()}), {os.cpu_count()} cores, {loadavg()}"
    )
    with tempfile.TemporaryDirectory(prefix="bench_batch_") as tmp:
        out = Path(tmp)
        if not args.skip_speedup:
            models = multi_part_models(args.data)
            clips = [str(args.data / c) for c in CLIPS]
            print(
                f"speed-up: {len(models)} multi-part models x {len(clips)} clips = "
                f"{len(models) * len(clips)} tasks, usdrig batch --jobs 1 vs --jobs 2"
            )
            print(f"  two busy loops get {cores_available():.2f} cores together (baseline)")
            res = bench_speedup(models, clips, args.rounds, out)
            print(f"  two busy loops get {cores_available():.2f} cores together (baseline)")
            t1, t2 = res["times"][1], res["times"][2]
            ratio = statistics.median(t1) / statistics.median(t2)
            pairs = [a / b for a, b in zip(t1, t2, strict=True)]
            for jobs, ts in ((1, t1), (2, t2)):
                runs = ", ".join(f"{t:.1f}" for t in ts)
                print(f"  --jobs {jobs}: {runs} s, median {statistics.median(ts):.1f} s")
            print(
                f"  speed-up {ratio:.2f}x (per round {', '.join(f'{p:.2f}' for p in pairs)}); "
                f"target {TARGET_SPEEDUP}x: {'met' if ratio >= TARGET_SPEEDUP else 'not met'}; "
                f"{loadavg()}"
            )
        if not args.skip_overhead:
            library = write_library(out / "library", args.library)
            warm = write_library(out / "warm", 4, seed=1)
            print(f"overhead: {len(library)} procedural models rigged alone, 2 workers")
            res = bench_overhead(library, warm, out)
            for name in ("local", "dask"):
                wall, rows = res[name]
                work = sum(r.seconds for r in rows)
                per = (2 * wall - work) / len(rows)
                bad = [r for r in rows if r.status != "ok"]
                print(
                    f"  {name:5}: wall {wall:.2f} s, tasks' own time {work:.2f} s "
                    f"(median {statistics.median(r.seconds for r in rows) * 1000:.0f} ms), "
                    f"overhead {per * 1000:.1f} ms per task"
                    + (f", {len(bad)} not ok (first: {bad[0].error})" if bad else "")
                    + (
                        f"; target {TARGET_OVERHEAD_MS:.0f} ms: "
                        f"{'met' if per * 1000 < TARGET_OVERHEAD_MS else 'not met'}"
                        if name == "dask"
                        else " (baseline)"
                    )
                )
            start = runner_startup()
            print(
                f"  runner start-up (process + import usdrig.api): "
                f"{', '.join(f'{t:.2f}' for t in start)} s, "
                f"median {statistics.median(start):.2f} s;"
                f" the local pool pays it once per worker inside its wall time"
            )
            wall, rows = res["local"]
            work = sum(r.seconds for r in rows)
            steady = (2 * wall - work - 2 * statistics.median(start)) / len(rows)
            print(f"  local pool less its two start-ups: {steady * 1000:.1f} ms per task")
            print(f"  {loadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
