"""Shared test helpers: where the real test data lives, and how its absence is handled.

Tests that need ``../shared/data`` use the ``shared_data`` fixture. Where the
folder is absent they are skipped with a visible reason, except when
``CI=true``: CI always has the data, so there a missing folder is a failure.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = Path(__file__).resolve().parent / "fixtures"


def shared_data_dir() -> Path:
    env = os.environ.get("USDRIG_TEST_DATA")
    return Path(env) if env else ROOT.parent / "shared" / "data"


def in_ci() -> bool:
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    d = shared_data_dir()
    if not (d / "meshes" / "manifest.json").is_file():
        msg = f"shared test data not found at {d} (set USDRIG_TEST_DATA)"
        if in_ci():
            pytest.fail(msg + "; CI=true requires it")
        pytest.skip(msg)
    return d


def load_benchmark(name: str):
    """A module of ``benchmarks/`` (its synthetic model generators are shared with tests)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def rigeval(
    shared_data: Path, stage: Path, gt: Path | None = None, motion: Path | None = None
) -> dict:
    """``rigeval.py STAGE [--gt GT] [--motion CLIP] --json``, the shared evaluator, as a process."""
    tool = shared_data.parent / "tools" / "rigeval.py"
    if not tool.is_file():
        pytest.fail(f"{tool} is missing from the shared data")
    cmd = [sys.executable, str(tool), str(stage), "--json"]
    if gt is not None:
        cmd += ["--gt", str(gt)]
    if motion is not None:
        cmd += ["--motion", str(motion)]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
    assert run.stdout, run.stderr[-2000:]
    return json.loads(run.stdout)


# A two-joint BVH clip of three frames (tests of motion conversion and of the CLI).
TWO_JOINTS = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.04
0 90 0 0 0 0 0 0 0
1 91 2 10 20 30 0 45 0
2 92 4 20 40 60 90 0 0
"""
