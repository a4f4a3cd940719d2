"""Benchmark: Blender (bpy) and usdrig, each turning BrainStem.glb into a USD stage.

* Blender: ``bpy.ops.import_scene.gltf`` of the GLB, then
  ``bpy.ops.wm.usd_export(..., export_armatures=True)`` (its 5.0 name; the
  operator's other options at their defaults, so no animation is exported).
* usdrig: the main job ``usdrig BrainStem.glb cmu_12_01_walk.bvh out.usdc``
  (rig, map, retarget the 524-frame walk, validate, write) when the CLI accepts
  it, else ``usdrig rig BrainStem.glb out.usdc``; the script says which it ran.

Each run is a fresh process started with ``sys.executable`` (bpy and usd-core
each bundle their own USD, so they never share a process). Inside it the child
times its own imports (``import bpy``; ``import usdrig.cli, usdrig.api``) apart
from the work, and this script times the whole process (wall, including the
interpreter's start and exit). Printed: every run, the median of ``--runs``
runs, and the ratio Blender / usdrig of the medians.

Run: ``python benchmarks/bench_blender.py [--data DIR] [--runs N]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchdata import default_data_dir

ROOT = Path(__file__).resolve().parent.parent

# The child processes print one line "BENCH {json}" with their own timings.
BLENDER_CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import bpy
t1 = time.perf_counter()
bpy.ops.wm.read_factory_settings(use_empty=True)
t2 = time.perf_counter()
bpy.ops.import_scene.gltf(filepath=sys.argv[1])
t3 = time.perf_counter()
result = bpy.ops.wm.usd_export(filepath=sys.argv[2], export_armatures=True)
t4 = time.perf_counter()
print("BENCH " + json.dumps({
    "import": t1 - t0, "reset": t2 - t1, "gltf_import": t3 - t2, "usd_export": t4 - t3,
    "work": t4 - t2, "result": sorted(result), "version": bpy.app.version_string,
}), flush=True)
"""

USDRIG_CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import usdrig.api, usdrig.cli
t1 = time.perf_counter()
rc = usdrig.cli.main(sys.argv[1:])
t2 = time.perf_counter()
print("BENCH " + json.dumps({"import": t1 - t0, "work": t2 - t1, "rc": rc}), flush=True)
sys.exit(rc)
"""


def run_child(code: str, args: list[str]) -> tuple[float, dict, subprocess.CompletedProcess]:
    """Run *code* in a fresh interpreter; (wall seconds, its BENCH record, the process)."""
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=900
    )
    wall = time.perf_counter() - t0
    record = {}
    for line in proc.stdout.splitlines():
        if line.startswith("BENCH "):
            record = json.loads(line[6:])
    return wall, record, proc


def usdrig_command(model: Path, motion: Path, out: Path) -> tuple[list[str], str]:
    """The usdrig arguments to benchmark: the main job if the CLI takes it, else ``rig``."""
    main_job = [str(model), str(motion), str(out)]
    _wall, record, proc = run_child(USDRIG_CHILD, main_job)
    if proc.returncode == 0 and record.get("rc") == 0:
        return main_job, "usdrig IN MOTION OUT (the main job)"
    print(f"the main job failed ({proc.stderr.strip()[-200:]}); using 'usdrig rig'")
    return ["rig", str(model), str(out)], "usdrig rig IN OUT (no motion)"


def summary(name: str, runs: list[tuple[float, dict]]) -> dict[str, float]:
    walls = [w for w, _ in runs]
    imports = [r["import"] for _, r in runs]
    works = [r["work"] for _, r in runs]
    for i, (w, r) in enumerate(runs, 1):
        extra = ""
        if "gltf_import" in r:
            extra = f"  (reset {r['reset']:.3f}, glTF {r['gltf_import']:.3f}, "
            extra += f"USD export {r['usd_export']:.3f})"
        print(
            f"  {name} run {i}: wall {w:6.3f} s  import {r['import']:6.3f} s  "
            f"work {r['work']:6.3f} s{extra}"
        )
    med = {
        "wall": statistics.median(walls),
        "import": statistics.median(imports),
        "work": statistics.median(works),
    }
    print(
        f"  {name} median: wall {med['wall']:6.3f} s  import {med['import']:6.3f} s  "
        f"work {med['work']:6.3f} s"
    )
    return med


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=default_data_dir())
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args(argv)
    model = args.data / "meshes" / "brainstem" / "BrainStem.glb"
    motion = args.data / "motion" / "clips" / "cmu_12_01_walk.bvh"
    for p in (model, motion):
        if not p.is_file():
            print(f"missing {p} (give --data)", file=sys.stderr)
            return 2

    import numpy

    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, numpy {numpy.__version__}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        blender_out = work / "blender.usdc"
        usdrig_out = work / "usdrig.usdc"
        cmd, label = usdrig_command(model, motion, usdrig_out)  # also a warm-up run
        run_child(BLENDER_CHILD, [str(model), str(blender_out)])  # warm-up (file cache)

        blender, usdrig = [], []
        for _ in range(args.runs):  # interleaved, so that load drifts hit both alike
            wall, record, proc = run_child(BLENDER_CHILD, [str(model), str(blender_out)])
            if proc.returncode != 0 or record.get("result") != ["FINISHED"]:
                print(proc.stdout[-2000:], proc.stderr[-2000:], file=sys.stderr)
                return 1
            blender.append((wall, record))
            wall, record, proc = run_child(USDRIG_CHILD, cmd)
            if proc.returncode != 0:
                print(proc.stderr[-2000:], file=sys.stderr)
                return 1
            usdrig.append((wall, record))

        print(f"\nBlender {blender[0][1]['version']}: import_scene.gltf + wm.usd_export")
        b = summary("blender", blender)
        print(f"\nusdrig: {label}: usdrig {' '.join(Path(a).name for a in cmd)}")
        u = summary("usdrig ", usdrig)
        print(
            f"\nratio Blender / usdrig (medians): wall {b['wall'] / u['wall']:.2f}x, "
            f"work {b['work'] / u['work']:.2f}x, import {b['import'] / u['import']:.2f}x"
        )
        sizes = {p.name: p.stat().st_size for p in (blender_out, usdrig_out)}
        print(f"outputs: {sizes}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
