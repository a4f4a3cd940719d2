"""Benchmark: the rigging pipeline (``rig_model``) and ``usdrig rig`` end to end.

Three parts:

* BrainStem.glb: median of ``--runs`` runs of each stage of ``rig_model``
  (sampling, contact graph, clustering (high and low resolution), tree, from
  its ``timings``) and of their sum (target under 0.5 s); writing the rig to
  ``.usdc``; the whole ``usdrig rig BrainStem.glb out.usdc`` process (wall
  time, target under 2.5 s), and for context the start-up of ``python``,
  ``import usdrig.cli`` and ``import usdrig.api`` (what ``rig`` imports).
* StainedGlassLamp.gltf (853 parts): per-stage times and peak memory.
* A synthetic scaling series: 100, 1,000 and 10,000 touching boxes (the combs
  of ``bench_contact.comb_model``), full ``rig_model`` and ``write_rig`` to
  ``.usdc``: per-stage times, total, peak memory, and the growth
  time(10k) / time(1k) (targets: at most 15x; 10k under 20 s and 4 GiB).

Each model of the last two parts runs in a fresh process (this script with
``--child``), so that ``ru_maxrss`` is that model's peak resident memory. A
child first rigs a tiny comb, so that one-off costs (lazy imports, first
calls into scipy and USD) are not counted; then it times ``runs`` runs
untraced, then one more under ``tracemalloc`` for the peak of traced
allocations (numpy and Python; USD's C++ allocations are only in the RSS).

Run: ``python benchmarks/bench_rig.py [--data DIR] [--runs N] [--scale-runs N] [--table]``;
``--table`` prints Markdown tables (for docs/benchmarks.md) instead of plain text.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

from benchdata import default_data_dir

HERE = Path(__file__).resolve().parent
STAGES = ("sampling", "contact_graph", "clustering", "tree")
# Comb shapes (nx, rows, layers) of bench_contact's scaling series; components
# are layers * (rows * nx + 1) + 3 floating boxes: 107, 1,013 and 10,023.
SHAPES = {100: (5, 5, 4), 1_000: (10, 10, 10), 10_000: (25, 20, 20)}
BRAINSTEM = "brainstem/BrainStem.glb"
LAMP = "stained-glass-lamp/StainedGlassLamp.gltf"


def _bench_contact():
    """bench_contact.py beside this file, imported by path (benchmarks/ is no package)."""
    spec = importlib.util.spec_from_file_location("bench_contact", HERE / "bench_contact.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _max_rss_mib() -> float:
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / 2**20 if sys.platform == "darwin" else rss / 1024.0


# -- one model, one process ----------------------------------------------------------------


def _model(spec: str):
    """The Model of ``comb:N`` (a synthetic size of SHAPES) or of a model file."""
    from usdrig.io import load_scene
    from usdrig.rig.components import split

    if spec.startswith("comb:"):
        return _bench_contact().comb_model(*SHAPES[int(spec[5:])])[0]
    return split(load_scene(spec))


def _one_run(model, out: Path) -> dict:
    from usdrig.rig.build import rig_model
    from usdrig.usd.rig_stage import write_rig

    t0 = time.perf_counter()
    res = rig_model(model)
    t1 = time.perf_counter()
    write_rig(res.rig, out)
    t2 = time.perf_counter()
    row = {k: res.timings[k] for k in STAGES}
    row["rig_model"] = t1 - t0
    row["write"] = t2 - t1
    row["total"] = t2 - t0
    row["joints"] = res.rig.n_joints
    row["samples"] = res.samples.n_samples
    row["edges"] = res.graph.n_edges
    return row


def child(spec: str, runs: int) -> dict:
    """Rig one model ``runs`` times (after a warm-up), then once traced; JSON-able figures."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "rig.usdc"
        _one_run(_bench_contact().comb_model(2, 1, 2, floating=1)[0], out)  # warm-up
        t0 = time.perf_counter()
        model = _model(spec)
        read = time.perf_counter() - t0
        rows = [_one_run(model, out) for _ in range(runs)]
        size = out.stat().st_size
        rss = _max_rss_mib()
        tracemalloc.start()
        _one_run(model, out)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    med = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    for k in ("joints", "samples", "edges"):  # the same in every run: counts, not medians
        med[k] = rows[0][k]
    return {
        "spec": spec,
        "components": model.n_components,
        "triangles": int(model.scene.triangles.shape[0]),
        "runs": runs,
        "read": read,
        "median": med,
        "rss_mib": rss,
        "traced_peak_mib": peak / 2**20,
        "out_bytes": size,
    }


def run_child(spec: str, runs: int) -> dict:
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--child", spec, "--runs", str(runs)],
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"child {spec} failed: {proc.stderr.strip()[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


# -- BrainStem in process and as a command -------------------------------------------------


def bench_brainstem(path: Path, runs: int) -> dict:
    from usdrig.io import load_scene
    from usdrig.rig.build import rig_model
    from usdrig.rig.components import split
    from usdrig.usd.rig_stage import write_rig

    t0 = time.perf_counter()
    model = split(load_scene(path))
    read = time.perf_counter() - t0
    rig_model(model)  # warm-up: lazy imports and first calls
    stage_runs, writes = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(runs):
            res = rig_model(model)
            t0 = time.perf_counter()
            write_rig(res.rig, Path(tmp) / "out.usdc")
            writes.append(time.perf_counter() - t0)
            stage_runs.append(dict(res.timings))
    med = {k: statistics.median(r[k] for r in stage_runs) for k in STAGES}
    med["sum"] = statistics.median(sum(r[k] for k in STAGES) for r in stage_runs)
    return {
        "components": model.n_components,
        "joints": res.rig.n_joints,
        "read": read,
        "stages": med,
        "write": statistics.median(writes),
    }


def _wall(cmd: list[str], runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        times.append(time.perf_counter() - t0)
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed: {proc.stderr.strip()[-2000:]}")
    return statistics.median(times)


def bench_process(path: Path, runs: int) -> dict:
    script = Path(sys.executable).parent / "usdrig"
    usdrig = [str(script)] if script.is_file() else [sys.executable, "-m", "usdrig"]
    py = sys.executable
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.usdc"
        rig = _wall([*usdrig, "rig", str(path), str(out), "--quiet"], runs)
    return {
        "command": " ".join([Path(usdrig[0]).name, *usdrig[1:], "rig", path.name, "out.usdc"]),
        "rig": rig,
        "python": _wall([py, "-c", "pass"], runs),
        "import_cli": _wall([py, "-c", "import usdrig.cli"], runs),
        "import_api": _wall([py, "-c", "import usdrig.api"], runs),
    }


# -- output --------------------------------------------------------------------------------


def _ms(s: float) -> str:
    return f"{s * 1000:.0f} ms"


def _s(s: float) -> str:
    return f"{s:.2f} s" if s < 10 else f"{s:.1f} s"


def report(bs: dict, proc: dict, lamp: dict, scale: dict[int, dict], runs: int, table: bool):
    t = bs["stages"]
    ten, one = scale.get(10_000), scale.get(1_000)
    growth = ten["median"]["total"] / one["median"]["total"] if ten and one else None
    growth_rig = ten["median"]["rig_model"] / one["median"]["rig_model"] if ten and one else None
    if not table:
        print(f"BrainStem.glb ({bs['components']} parts, {bs['joints']} joints), median of {runs}")
        print("  " + "  ".join(f"{k} {_ms(t[k])}" for k in STAGES))
        print(f"  sum of stages {_ms(t['sum'])} (target < 500 ms)  write .usdc {_ms(bs['write'])}")
        print(
            f"  process `{proc['command']}` {_s(proc['rig'])} (target < 2.5 s); start-up: "
            f"python {_ms(proc['python'])}, import usdrig.cli {_ms(proc['import_cli'])}, "
            f"import usdrig.api {_ms(proc['import_api'])}"
        )
        rows = [("StainedGlassLamp", lamp)] + [(f"comb {n}", r) for n, r in scale.items()]
        print("\nper model (fresh process each): seconds, MiB")
        head = [
            "model",
            "parts",
            "samples",
            "joints",
            *STAGES,
            "rig_model",
            "write",
            "total",
            "rss",
            "traced",
        ]
        print("  " + " ".join(f"{h:>13}" for h in head))
        for name, r in rows:
            m = r["median"]
            cells = [name, r["components"], m["samples"], m["joints"]]
            cells += [f"{m[k]:.3f}" for k in (*STAGES, "rig_model", "write", "total")]
            cells += [f"{r['rss_mib']:.0f}", f"{r['traced_peak_mib']:.0f}"]
            print("  " + " ".join(f"{c!s:>13}" for c in cells))
        if growth is not None:
            print(
                f"  growth 1,000 -> 10,000 parts: total {growth:.1f}x (target <= 15x), "
                f"rig_model {growth_rig:.1f}x; 10k total {_s(ten['median']['total'])} "
                f"(target < 20 s), RSS {ten['rss_mib']:.0f} MiB (target < 4096)"
            )
        return
    print(f"BrainStem.glb ({bs['components']} parts, {bs['joints']} joints), median of {runs}:\n")
    print("| sampling | contact graph | clustering (high + low) | tree | sum | write .usdc |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: |")
    print("| " + " | ".join(_ms(t[k]) for k in (*STAGES, "sum")) + f" | {_ms(bs['write'])} |\n")
    print("| process (wall, median) | time |")
    print("| --- | ---: |")
    print(f"| `{proc['command']}` | {_s(proc['rig'])} |")
    print(f"| `python -c pass` | {_s(proc['python'])} |")
    print(f'| `python -c "import usdrig.cli"` | {_s(proc["import_cli"])} |')
    print(f'| `python -c "import usdrig.api"` | {_s(proc["import_api"])} |\n')
    print("| model | parts | samples | joints | sampling | contact graph | clustering | tree | "
          "rig_model | write .usdc | total | peak RSS | traced peak |")  # fmt: skip
    print("| --- |" + " ---: |" * 12)
    rows = [("StainedGlassLamp.gltf", lamp)] + [(f"comb, {n:,} boxes", r) for n, r in scale.items()]
    for name, r in rows:
        m = r["median"]
        cells = [name, f"{r['components']:,}", f"{m['samples']:,}", f"{m['joints']:,}"]
        cells += [_s(m[k]) for k in (*STAGES, "rig_model", "write", "total")]
        cells += [f"{r['rss_mib']:.0f} MiB", f"{r['traced_peak_mib']:.0f} MiB"]
        print("| " + " | ".join(cells) + " |")
    if growth is not None:
        print(f"\nGrowth 1,000 -> 10,000 boxes: total {growth:.1f}x, rig_model {growth_rig:.1f}x.")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = str(default_data_dir())
    ap.add_argument("--data", default=default)
    ap.add_argument("--runs", type=int, default=5, help="runs per median (default 5)")
    ap.add_argument("--scale-runs", type=int, default=3, help="runs per synthetic size (default 3)")
    ap.add_argument("--sizes", default="100,1000,10000", help="synthetic sizes (of 100,1000,10000)")
    ap.add_argument("--table", action="store_true", help="print Markdown tables")
    ap.add_argument("--child", metavar="SPEC", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.runs)))
        return 0
    meshes = Path(args.data) / "meshes"
    brainstem = meshes / BRAINSTEM
    if not brainstem.is_file():
        print(f"shared data not found at {args.data} (use --data)", file=sys.stderr)
        return 2
    bs = bench_brainstem(brainstem, args.runs)
    proc = bench_process(brainstem, args.runs)
    lamp = run_child(str(meshes / LAMP), args.runs)
    sizes = [int(s) for s in args.sizes.split(",") if s]
    scale = {n: run_child(f"comb:{n}", args.scale_runs) for n in sizes}
    if args.table:
        cpu = shutil.which("nproc") and subprocess.run(["nproc"], capture_output=True, text=True)
        cores = cpu.stdout.strip() if cpu else "?"
        print(
            f"<!-- {time.strftime('%Y-%m-%d')}, {platform.python_implementation()} "
            f"{platform.python_version()}, {cores} cores -->"
        )
    report(bs, proc, lamp, scale, args.runs, args.table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
