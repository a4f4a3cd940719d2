"""Benchmark: what carrying the look (materials, textures, UVs, colours) costs the main job.

The main job (``usdrig.api.rig`` with ``cmu_12_01_walk``, written as
``.usdc``) on BrainStem and on the Kenney blocky character, with the look
(the default) and without it (``ReadOptions(look=False)``: the geometry
alone, as before the look was carried), interleaved (with, without, with,
...) so that both see the same load of the shared machine. Prints every run
and the medians; target: at most +10 %.

Run: ``python benchmarks/bench_look.py [--data DIR] [--rounds N]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

from usdrig import api
from usdrig.io.options import ReadOptions

MODELS = ("brainstem/BrainStem.glb", "kenney-blocky/character-a.glb")
CLIP = "motion/clips/cmu_12_01_walk.bvh"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = os.environ.get("USDRIG_TEST_DATA", str(Path(__file__).parents[2] / "shared" / "data"))
    parser.add_argument("--data", default=default)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    data = Path(args.data)
    print(f"python {platform.python_version()} on {platform.node()}, load {os.getloadavg()}")
    with tempfile.TemporaryDirectory() as tmp:
        for rel in MODELS:
            model = data / "meshes" / rel
            times: dict[bool, list[float]] = {True: [], False: []}
            for r in range(args.rounds + 1):  # the first round warms up
                for look in (True, False):
                    opts = api.Options(read=ReadOptions(look=look))
                    t0 = time.perf_counter()
                    api.rig(model, motion=data / CLIP, output=Path(tmp) / "out.usdc", options=opts)
                    if r:
                        times[look].append(time.perf_counter() - t0)
            with_look = statistics.median(times[True])
            without = statistics.median(times[False])
            print(
                f"{rel}: with look {with_look:.3f} s {[round(t, 3) for t in times[True]]}, "
                f"without {without:.3f} s {[round(t, 3) for t in times[False]]}, "
                f"{100 * (with_look / without - 1):+.1f} %"
            )
    print(f"load after {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
