"""Contact sheets of the models the quality tables talk about, from ``../shared/data``.

For every multi-part model of the shared manifest that has a ``gt/`` file (the
characters and objects of ``docs/quality.md`` and ``docs/mapping.md``), runs
the main job with each clip (default ``cmu_12_01_walk.bvh`` and
``bandai_kick.bvh``) and draws the result with ``usdrig preview`` (8 frames,
front and side, skeleton on), and draws the model's components and contact
graph with ``usdrig inspect --preview``. The images show third-party models,
so they are written under ``out/sheets/`` (git-ignored), never into the
repository; ``docs/preview.md`` says what they show.

Run: ``python benchmarks/preview_sheets.py [--data DIR] [--out out/sheets] [--clips A.bvh ...]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from benchdata import REPO, default_data_dir
from quality_rig import models

from usdrig.api import preview, preview_model, rig

CLIPS = ("cmu_12_01_walk.bvh", "bandai_kick.bvh")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(default_data_dir()))
    ap.add_argument("--out", default=str(REPO / "out" / "sheets"))
    ap.add_argument("--clips", nargs="*", default=list(CLIPS))
    ap.add_argument("--models", nargs="*", default=None, help="only these model file names")
    ap.add_argument("--size", default="256")
    args = ap.parse_args()
    data, out = Path(args.data), Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    written = 0
    with tempfile.TemporaryDirectory() as tmp:
        for model, _gt, _entry in models(data):
            if args.models and model.name not in args.models:
                continue
            graph = out / f"{model.stem}__contact_graph.png"
            preview_model(model, graph)
            written += 1
            for name in args.clips:
                clip = data / "motion" / "clips" / name
                stage = Path(tmp) / f"{model.stem}__{clip.stem}.usdc"
                rig(model, clip, output=stage)
                sheet = out / f"{model.stem}__{clip.stem}.png"
                preview(stage, sheet, size=args.size, skeleton=True)
                written += 1
                print(f"wrote {sheet}", file=sys.stderr)
    print(f"{written} images in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
