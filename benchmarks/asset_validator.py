"""Report: NVIDIA's omniverse-asset-validator on every kind of usdrig output.

Writes the outputs that ``tests/usd/test_asset_validator.py`` checks (demo robot
rig, CMU walk motion and Leela rig, each as .usda and .usdc, and an
``--as-layer`` rig of the USD tractor, with the tractor itself for comparison),
runs the validator's default rules on each and prints one markdown table row
per output, rule and severity, with the validation time of each file: the
table of ``docs/asset-validator.md``.

Needs ``pip install omniverse-asset-validator``. Run:
``python benchmarks/asset_validator.py [--data DIR]``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
import time
from collections import Counter
from pathlib import Path

import omni.asset_validator as oav
from benchdata import default_data_dir

from usdrig.cli import main as usdrig

TRACTOR = "meshes/usd-mini-car-kit/assets/vehicles/tractor/asset/tractorFullAsset.usda"


def outputs(data: Path, out: Path) -> dict[str, Path]:
    """Write every output kind into *out* with the CLI; name -> file."""
    usdrig(["demo", "--inputs", str(out / "demo")])
    walk = str(data / "motion/clips/cmu_12_01_walk.bvh")
    leela = str(data / "meshes/quaternius-mech/Leela.glb")
    jobs: dict[str, tuple[list[str], list[str]]] = {}  # name -> (args before OUT, after OUT)
    for ext in ("usda", "usdc"):
        jobs[f"robot.{ext}"] = (["rig", str(out / "demo" / "robot.glb")], [])
        jobs[f"walk.{ext}"] = (["motion", walk], [])
        jobs[f"leela.{ext}"] = (["rig", leela], [])
    jobs["tractor.usda"] = (["rig", str(data / TRACTOR)], ["--components", "prims", "--as-layer"])
    files = {}
    for name, (head, tail) in jobs.items():
        files[name] = out / name
        if usdrig([*head, str(files[name]), *tail]) != 0:
            raise SystemExit(f"usdrig {' '.join(head)} {name} failed")
    files["tractorFullAsset.usda (input)"] = data / TRACTOR
    return files


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = str(default_data_dir())
    ap.add_argument("--data", default=default)
    args = ap.parse_args()
    engine = oav.ValidationEngine()
    print(f"omniverse-asset-validator {oav.__version__}\n")
    print("| output | severity | rule | issues |")
    print("| --- | --- | --- | ---: |")
    with tempfile.TemporaryDirectory() as tmp:
        with contextlib.redirect_stdout(io.StringIO()):  # usdrig's own lines, not the table's
            files = outputs(Path(args.data), Path(tmp))
        seconds = {}
        for name, path in files.items():
            t0 = time.perf_counter()
            issues = engine.validate(str(path)).issues()
            seconds[name] = time.perf_counter() - t0
            counts = Counter((i.severity.name, i.rule.__name__ if i.rule else "-") for i in issues)
            if not counts:
                print(f"| {name} | - | (none) | 0 |")
            for (severity, rule), n in sorted(counts.items()):
                print(f"| {name} | {severity} | {rule} | {n} |")
    print()
    for name, sec in seconds.items():
        print(f"validate {name:<32} {sec:6.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
