"""Benchmark: the main job, ``usdrig IN MOTION OUT``, and its retargeting step.

Three parts, all in one run:

* Whole process: ``usdrig BrainStem.glb cmu_12_01_walk.bvh out.usdc --quiet``
  started as ``sys.executable -m usdrig`` (wall time, target under 3 s), and
  the same job in process through ``usdrig.api.rig(model, motion,
  output=...)``: every entry of ``Result.timings`` (read, components,
  read_motion, sampling, ..., mapping, retarget, hooks, stage, validate,
  write), their sum and the wall time of the call, after one warm-up call;
  and, for context, the wall time of ``python -c "import usdrig.api"``.
* Retargeting alone: ``usdrig.motion.retarget.retarget`` of ``cmu_01_03_climb.bvh``
  (4511 frames) onto two targets: BrainStem.glb's rig (71 joints), and a
  synthetic model of exactly 60 joints, ``bench_contact.comb_model(8, 7, 1,
  floating=3)`` (one comb of 7 rows of 8 touching boxes on a spine, plus 3
  floating boxes: 60 parts, one joint each). ``usdrig.motion.animate.animate`` runs
  once per target; its pieces (re-rooted rig, rig frame, clip frame, mapping,
  clip joints) are then passed to ``retarget`` as ``animate`` passes them.
  Target under 0.5 s.
* Baselines in the same run: the same ``retarget`` call with
  ``joint_limits="none"`` (what the joint limits cost), reading the clip
  (``usdrig.io.load_motion``), and
  the mapping step (``animate``'s ``timings["mapping"]``: re-rooting, canonical
  frames, and ``map_skeletons`` on every candidate clip pose) of each target.

The first line gives the date, versions and the code measured (``git``
commit, and the files under ``src/`` that differ from it, if any).

Every figure is printed with its individual runs; the summary is their median.

Run: ``python benchmarks/bench_main.py [--data DIR] [--runs N] [--retarget-runs N]``.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_rig import _bench_contact
from benchdata import default_data_dir

HERE = Path(__file__).resolve().parent
BRAINSTEM = "meshes/brainstem/BrainStem.glb"
WALK = "motion/clips/cmu_12_01_walk.bvh"
CLIMB = "motion/clips/cmu_01_03_climb.bvh"
# comb_model(nx, rows, layers, floating): layers * (rows * nx + 1) + floating parts.
COMB_60 = (8, 7, 1, 3)
TARGET_PROCESS = 3.0
TARGET_RETARGET = 0.5


def _code_version() -> str:
    """The git commit of the checkout, and the files under src/ edited since, if any."""
    root = HERE.parent
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--", "src"], cwd=root, capture_output=True, text=True
        ).stdout.split("\n")
    except OSError:
        return "commit unknown"
    edited = [line[3:] for line in dirty if line.strip()]
    return f"commit {head or 'unknown'}" + (f" + edits to {', '.join(edited)}" if edited else "")


def _runs(times: list[float], unit: str = "s") -> str:
    if unit == "ms":
        return ", ".join(f"{t * 1000:.0f}" for t in times) + " ms"
    return ", ".join(f"{t:.3f}" for t in times) + " s"


def _timed(fn, runs: int) -> tuple[list[float], object]:
    times, out = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return times, out


# -- 1. the whole job ----------------------------------------------------------------------


def bench_process(model: Path, motion: Path, runs: int) -> list[float]:
    """Wall seconds of ``python -m usdrig MODEL MOTION out.usdc --quiet``, one per run."""
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.usdc"
        cmd = [sys.executable, "-m", "usdrig", str(model), str(motion), str(out), "--quiet"]
        for _ in range(runs):
            out.unlink(missing_ok=True)
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
            times.append(time.perf_counter() - t0)
            if proc.returncode != 0 or not out.is_file():
                raise RuntimeError(f"{' '.join(cmd)} failed: {proc.stderr.strip()[-2000:]}")
    return times


def bench_imports(runs: int) -> list[float]:
    """Wall seconds of ``python -c "import usdrig.api"`` (what the main job imports)."""
    cmd = [sys.executable, "-c", "import usdrig.api"]
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(cmd, capture_output=True, check=True)
        times.append(time.perf_counter() - t0)
    return times


def bench_api(model: Path, motion: Path, runs: int) -> dict:
    """``usdrig.api.rig(model, motion, output=...)`` in process: its timings, per run."""
    from usdrig import api

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.usdc"
        first = api.rig(model, motion, output=out)  # warm-up: lazy imports, first calls
        rows, walls = [], []
        for _ in range(runs):
            t0 = time.perf_counter()
            res = api.rig(model, motion, output=out)
            walls.append(time.perf_counter() - t0)
            rows.append(dict(res.timings))
    steps = list(first.timings)
    for r in rows:
        steps += [k for k in r if k not in steps]
    a = res.animated
    return {
        "steps": steps,
        "rows": rows,
        "walls": walls,
        "joints": res.rig.n_joints,
        "mapped": res.mapping.n_mapped,
        "frames": a.retargeted.world_positions.shape[0],
        "warnings": len(res.warnings),
    }


# -- 2. retargeting alone, 3. baselines ----------------------------------------------------


def bench_retarget(name: str, details, clip, runs: int, map_runs: int) -> dict:
    """``retarget`` on ``animate``'s pieces, ``runs`` times; then ``animate`` itself
    ``map_runs`` more times for its ``mapping`` timing (the baseline)."""
    from usdrig.motion.animate import animate
    from usdrig.motion.retarget import retarget

    a = animate(details, clip)  # the pieces; also the warm-up

    def once(limits: str = "geometry"):
        return retarget(
            a.rig,
            a.rig_frame,
            clip,
            a.motion_frame,
            a.mapping,
            a.motion_joints,
            root_motion="full",
            joint_limits=limits,
        )

    times, res = _timed(once, runs)
    # Baseline in the same run: the same call without the joint limits.
    free, _ = _timed(lambda: once("none"), runs)
    # The same call animate made: the same result (nothing cached between runs).
    same = np.array_equal(res.world_rotations, a.retargeted.world_rotations) and np.array_equal(
        res.world_positions, a.retargeted.world_positions
    )
    mapping, inside = [], []
    for _ in range(map_runs):
        b = animate(details, clip)
        mapping.append(b.timings["mapping"])
        inside.append(b.timings["retarget"])
    return {
        "name": name,
        "frames": clip.n_frames,
        "clip_joints": clip.skeleton.n_joints,
        "joints": a.rig.n_joints,
        "mapped": a.mapping.n_mapped,
        "times": times,
        "times_no_limits": free,
        "limited": res.limited_joints,
        "same": bool(same),
        "mapping": mapping,
        "retarget_in_animate": inside,
    }


def bench_read(path: Path, runs: int) -> tuple[list[float], object]:
    from usdrig.io import load_motion

    load_motion(path)  # warm-up
    return _timed(lambda: load_motion(path), runs)


# -- output --------------------------------------------------------------------------------


def _met(value: float, target: float) -> str:
    return "met" if value < target else "NOT met"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = str(default_data_dir())
    ap.add_argument("--data", default=default, help="shared data folder (default %(default)s)")
    ap.add_argument("--runs", type=int, default=5, help="runs of the whole job (default 5)")
    ap.add_argument(
        "--retarget-runs", type=int, default=7, help="runs of retarget alone (default 7)"
    )
    args = ap.parse_args()
    data = Path(args.data)
    model, walk, climb = data / BRAINSTEM, data / WALK, data / CLIMB
    missing = [p for p in (model, walk, climb) if not p.is_file()]
    if missing:
        print(f"shared data not found: {missing[0]} (use --data)", file=sys.stderr)
        return 2
    runs, rruns = max(args.runs, 1), max(args.retarget_runs, 1)
    med = statistics.median
    started = time.perf_counter()
    versions = ", ".join(
        f"{p} {importlib.metadata.version(p)}" for p in ("usd-core", "numpy", "scipy")
    )
    print(
        f"{time.strftime('%Y-%m-%d')}, {platform.python_implementation()} "
        f"{platform.python_version()}, {versions}, {os.cpu_count()} cores; {_code_version()}"
    )

    # 1. The whole process, then the same job in process, stage by stage.
    print(f"\n1. usdrig {model.name} {walk.name} out.usdc --quiet (python -m usdrig, wall)")
    proc = bench_process(model, walk, runs)
    print(f"  runs: {_runs(proc)}")
    print(
        f"  median of {runs}: {med(proc):.3f} s (target < {TARGET_PROCESS:g} s: "
        f"{_met(med(proc), TARGET_PROCESS)})"
    )

    imports = bench_imports(runs)
    print(f'  for context, python -c "import usdrig.api": {med(imports):.3f} s ({_runs(imports)})')

    api_res = bench_api(model, walk, runs)
    rows = api_res["rows"]
    print(
        f"\n  usdrig.api.rig in process ({api_res['joints']} joints, {api_res['mapped']} mapped, "
        f"{api_res['frames']} frames), median of {runs} after a warm-up; Result.timings:"
    )
    width = max(len(s) for s in api_res["steps"]) + 2
    for step in api_res["steps"]:
        vals = [r.get(step, 0.0) for r in rows]
        print(f"  {step:<{width}} {med(vals) * 1000:>7.1f} ms   ({_runs(vals, 'ms')})")
    sums = [sum(r.values()) for r in rows]
    print(f"  {'sum of timings':<{width}} {med(sums) * 1000:>7.1f} ms   ({_runs(sums, 'ms')})")
    walls = api_res["walls"]
    print(f"  {'api.rig wall':<{width}} {med(walls) * 1000:>7.1f} ms   ({_runs(walls, 'ms')})")
    top = max(api_res["steps"], key=lambda s: med(r.get(s, 0.0) for r in rows))
    share = med(r.get(top, 0.0) for r in rows) / med(sums)
    print(f"  largest step: {top}, {share:.0%} of the sum of timings")

    # 2. Retargeting alone, and 3. the baselines.
    from usdrig.io import load_scene
    from usdrig.rig.build import rig_model
    from usdrig.rig.components import split

    read_climb, clip = bench_read(climb, rruns)
    read_walk, _ = bench_read(walk, rruns)
    targets = [("BrainStem.glb", rig_model(split(load_scene(model))))]
    nx, rows_, layers, floating = COMB_60
    comb = _bench_contact().comb_model(nx, rows_, layers, floating=floating)[0]
    targets.append((f"comb_model{COMB_60} ({comb.n_components} boxes)", rig_model(comb)))
    print(
        f"\n2. retarget {climb.name} ({clip.n_frames} frames, {clip.skeleton.n_joints} clip "
        f"joints), median of {rruns}; target < {TARGET_RETARGET:g} s"
    )
    results = [bench_retarget(n, d, clip, rruns, runs) for n, d in targets]
    for r in results:
        t = med(r["times"])
        rate = r["frames"] * r["joints"] / t
        print(
            f"  {r['name']}: {r['joints']} target joints, {r['mapped']} mapped: "
            f"{t:.3f} s ({_met(t, TARGET_RETARGET)}), {rate / 1e6:.2f} M frame-joints/s, "
            f"{t / r['frames'] * 1e6:.0f} us/frame"
        )
        print(f"    runs: {_runs(r['times'])}; same result as animate's: {r['same']}")
        free = r["times_no_limits"]
        print(
            f"    joint limits held back {r['limited']} joints; without them (--joint-limits "
            f"none), median of {len(free)}: {med(free):.3f} s ({_runs(free)}); "
            f"ratio {t / med(free):.2f}x"
        )
        inside = r["retarget_in_animate"]
        print(f"    retarget inside animate, median of {len(inside)}: {med(inside):.3f} s")

    print("\n3. baselines, same run")
    print(f"  read {climb.name}: {med(read_climb) * 1000:.0f} ms ({_runs(read_climb, 'ms')})")
    print(f"  read {walk.name}: {med(read_walk) * 1000:.0f} ms ({_runs(read_walk, 'ms')})")
    for r in results:
        m = r["mapping"]
        print(
            f"  mapping (animate), {r['name']} onto {climb.name}: {med(m) * 1000:.0f} ms "
            f"({_runs(m, 'ms')})"
        )
    m = [r.get("mapping", 0.0) for r in rows]
    print(f"  mapping (api), BrainStem.glb onto {walk.name}: {med(m) * 1000:.0f} ms")
    bs = results[0]
    print(
        f"  retarget / read ({climb.name}, BrainStem): "
        f"{med(bs['times']) / med(read_climb):.1f}x; retarget / mapping: "
        f"{med(bs['times']) / med(bs['mapping']):.1f}x"
    )
    print(f"\ntotal benchmark time {time.perf_counter() - started:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
