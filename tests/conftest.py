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


def rigeval(shared_data: Path, stage: Path, gt: Path | None = None) -> dict:
    """``rigeval.py STAGE [--gt GT] --json``, the shared evaluator, run as a process."""
    tool = shared_data.parent / "tools" / "rigeval.py"
    if not tool.is_file():
        pytest.fail(f"{tool} is missing from the shared data")
    cmd = [sys.executable, str(tool), str(stage), "--json"]
    if gt is not None:
        cmd += ["--gt", str(gt)]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
    assert run.stdout, run.stderr[-2000:]
    return json.loads(run.stdout)
