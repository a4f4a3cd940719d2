"""File-level jobs: read a model, run the stages, write the result.

The orchestrators behind the CLI commands, callable from Python too.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from usdrig.components import split
from usdrig.io import load_scene
from usdrig.rig import Rig
from usdrig.rig_stage import write_rig
from usdrig.rigging import RigOptions, RigResult, rig_model
from usdrig.usdstage import check_output_path


@dataclass(frozen=True)
class RigFileResult:
    rig: Rig
    stages: RigResult
    out: Path
    warnings: tuple[str, ...]


def rig_file(
    model_path: str | os.PathLike[str],
    out_path: str | os.PathLike[str],
    *,
    components: str = "islands",
    epsilon: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> RigFileResult:
    """``usdrig rig``: read *model_path*, rig it, write the rigged rest pose to *out_path*."""
    say = progress or (lambda _msg: None)
    check_output_path(out_path)
    scene = load_scene(model_path)
    model = split(scene, components)
    say(f"read {model_path}: {scene.triangles.shape[0]} triangles, {model.n_components} components")
    opts = RigOptions() if epsilon is None else replace(RigOptions(), epsilon=epsilon)
    res = rig_model(model, opts)
    t = res.timings
    say(
        f"rigged: {res.rig.n_joints} joints (sampling {t['sampling']:.2f}s, contact graph "
        f"{t['contact_graph']:.2f}s, clustering {t['clustering']:.2f}s, tree {t['tree']:.2f}s)"
    )
    out = write_rig(res.rig, out_path)
    return RigFileResult(res.rig, res, out, tuple(scene.warnings) + tuple(res.rig.warnings))
