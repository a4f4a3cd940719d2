"""Regression check: every output usdrig writes, hashed, on every shared model and clip.

Runs the command line in-process, through ``usdrig.cli.main``, on the shared
data:

- ``usdrig rig MODEL OUT.usda`` and ``OUT.usdc`` for every model of the
  manifest (single-shell models are refused: their error line is hashed
  instead), and ``--as-layer`` for the USD ones;
- the main job ``usdrig MODEL CLIP OUT.usda --mapping-out MAP.json`` for every
  multi-part model and every clip in ``motion/clips`` (the stage and the
  mapping file are hashed);
- ``usdrig motion CLIP OUT.usda`` for every clip and every parser edge case;
- ``usdrig inspect MODEL --json --graph``, and ``usdrig check STAGE --json``
  and ``usdrig check STAGE --fix -o FIXED.usda`` on the shared validation
  stages (standard output and the fixed file are hashed);
- ``usdrig demo`` (every file it writes);
- ``usdrig inspect MODEL --preview`` on every multi-part model and ``usdrig
  preview`` on every USD model (the images).

``record FILE`` writes the hashes as JSON; ``compare FILE`` runs again and
lists every output whose bytes changed, exit 1 if any did. Run it before and
after a change that must not change behaviour (a refactor):

    python benchmarks/regression_outputs.py record /tmp/before.json
    ... change the code ...
    python benchmarks/regression_outputs.py compare /tmp/before.json

Tasks run in ``--jobs`` worker processes (default: all cores); every output
is written in-process and hashed from the file, so the figures do not depend
on the worker count. Each task works in a folder named from the task (under the
system's temporary folder), the same in every run.
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import hashlib
import io
import json
import os
import shutil
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from benchdata import default_data_dir

Task = tuple[str, tuple[str, ...], tuple[str, ...]]  # (key, argv, output names)


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def tasks(data: Path) -> list[Task]:
    """Every command to run: (key, argv with {out} placeholders, outputs to hash)."""
    manifest = json.loads((data / "meshes" / "manifest.json").read_text())
    entries = manifest["models"] if isinstance(manifest, dict) else manifest
    models = [(data / e["file"], int(e["parts"])) for e in entries]
    clips = sorted((data / "motion" / "clips").glob("*.bvh"))
    edges = sorted((data / "motion" / "edge").glob("*.bvh"))
    out: list[Task] = []
    for model, parts in models:
        name = model.relative_to(data / "meshes").as_posix()
        out.append((f"rig {name}", ("rig", str(model), "{out}/rig.usda"), ("rig.usda",)))
        out.append((f"rig .usdc {name}", ("rig", str(model), "{out}/rig.usdc"), ("rig.usdc",)))
        out.append((f"inspect {name}", ("inspect", str(model), "--json", "--graph"), ()))
        if parts > 1:
            graph = ("inspect", str(model), "--preview", "{out}/graph.png")
            out.append((f"inspect --preview {name}", graph, ("graph.png",)))
        if model.suffix.lower() in (".usd", ".usda", ".usdc", ".usdz"):
            sheet = ("preview", str(model), "{out}/sheet.png", "--skeleton", "--size", "128")
            out.append((f"preview {name}", sheet, ("sheet.png",)))
        if model.suffix.lower() in (".usd", ".usda", ".usdc") and parts > 1:
            out.append(
                (
                    f"rig --as-layer {name}",
                    ("rig", str(model), "{out}/layer.usda", "--as-layer"),
                    ("layer.usda",),
                )
            )
        if parts <= 1:
            continue
        for clip in clips:
            out.append(
                (
                    f"main {name} x {clip.name}",
                    (
                        str(model),
                        str(clip),
                        "{out}/anim.usda",
                        "--mapping-out",
                        "{out}/map.json",
                        "--quiet",
                    ),
                    ("anim.usda", "map.json"),
                )
            )
    for clip in clips + edges:
        rel = clip.relative_to(data / "motion").as_posix()
        out.append((f"motion {rel}", ("motion", str(clip), "{out}/clip.usda"), ("clip.usda",)))
    demo = ("robot_walk.usda", "robot_walk.map.json", "robot.glb", "walk.bvh", "walk.usda")
    out.append(
        ("demo", ("demo", "{out}/robot_walk.usda", "--inputs", "{out}"), (*demo, "robot_rig.usda"))
    )
    for stage in sorted((data / "usd-validation").rglob("*.usd*")):
        rel = stage.relative_to(data).as_posix()
        out.append((f"check {rel}", ("check", str(stage), "--json"), ()))
        fixed = ("check", str(stage), "--fix", "-o", "{out}/fixed.usda", "--json")
        out.append((f"check --fix {rel}", fixed, ("fixed.usda",)))
    return out


def run_task(task: Task) -> tuple[str, dict[str, str]]:
    """Run one command in this process; the hashes of its outputs, stdout and exit code."""
    from usdrig.cli import main

    key, argv, outputs = task
    # A folder named from the task, the same in every run: outputs that record
    # their inputs' paths (the demo's provenance) then hash the same.
    work = Path(tempfile.gettempdir()) / "usdrig-regression" / _sha(key.encode())[:16]
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    tmp = str(work)
    try:
        args = [a.replace("{out}", tmp) for a in argv]
        stdout, stderr = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            try:
                code = main(args)
            except SystemExit as exc:  # argparse
                code = exc.code if isinstance(exc.code, int) else 1
        result = {"exit": str(code)}
        # The output folder in the text (a summary line naming OUT) is written as {out}.
        text = stdout.getvalue().replace(tmp, "{out}")
        result["stdout"] = _sha(text.encode())
        if code != 0:
            last = [ln for ln in stderr.getvalue().splitlines() if ln.strip()]
            result["error"] = last[-1].replace(tmp, "{out}") if last else ""
        for name in outputs:
            p = Path(tmp) / name
            result[name] = _sha(p.read_bytes()) if p.exists() else "(absent)"
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return key, result


def _lock_work_root() -> object:
    """Hold a lock on the shared work folder: two runs at once would share task folders."""
    root = Path(tempfile.gettempdir()) / "usdrig-regression"
    root.mkdir(parents=True, exist_ok=True)
    handle = open(root / ".lock", "w")  # noqa: SIM115 (held for the whole run)
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        sys.exit(f"regression_outputs: another run is using {root}; wait for it to finish")
    return handle


def run_all(data: Path, jobs: int) -> dict[str, dict[str, str]]:
    lock = _lock_work_root()  # noqa: F841 (released when the process ends)
    todo = tasks(data)
    results: dict[str, dict[str, str]] = {}
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        for i, (key, res) in enumerate(pool.map(run_task, todo, chunksize=1), 1):
            results[key] = res
            print(f"[{i}/{len(todo)}] {key}: exit {res['exit']}", file=sys.stderr)
    print(f"{len(todo)} commands in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return results


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=("record", "compare"))
    ap.add_argument("file", help="the JSON file of hashes to write (record) or read (compare)")
    ap.add_argument("--data", default=str(default_data_dir()))
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args()
    data = Path(args.data)
    if not (data / "meshes" / "manifest.json").exists():
        print(f"regression_outputs: no shared data at {data} (use --data)", file=sys.stderr)
        return 2
    results = run_all(data, args.jobs)
    path = Path(args.file)
    if args.mode == "record":
        path.write_text(json.dumps(results, indent=1, sort_keys=True) + "\n")
        print(f"recorded {len(results)} commands in {path}")
        return 0
    before = json.loads(path.read_text())
    changed = [k for k in sorted(set(before) | set(results)) if before.get(k) != results.get(k)]
    for key in changed:
        print(f"changed: {key}: {before.get(key)} -> {results.get(key)}")
    print(f"{len(results)} commands, {len(changed)} with changed outputs")
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
