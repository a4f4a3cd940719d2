"""The pre-commit hook and the documented CI snippet run `usdrig check` as they say."""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
GOOD_MOTION = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  End Site
  {
    OFFSET 0 10 0
  }
}
MOTION
Frames: 2
Frame Time: 0.04
0 90 0 0 0 0
1 91 2 10 20 30
"""


def hook() -> dict[str, str]:
    """The one hook of .pre-commit-hooks.yaml as a flat dict (the file is a list of one mapping)."""
    text = (ROOT / ".pre-commit-hooks.yaml").read_text()
    fields: dict[str, str] = {}
    for line in text.splitlines():
        m = re.match(r"^[- ] (\w+): (.*)$", line)
        if m:
            fields[m.group(1)] = m.group(2).strip()
    return fields


def usd_files(tmp: Path, shared_data: Path) -> tuple[Path, Path]:
    from usdrig.usd.motion_stage import write_motion

    bvh = tmp / "walk.bvh"
    bvh.write_text(GOOD_MOTION)
    good = tmp / "good.usda"
    write_motion(bvh, good)
    bad = tmp / "bad.usda"
    shutil.copy(shared_data / "usd-validation" / "bad" / "weights_not_normalized.usda", bad)
    return good, bad


def test_hook_declares_usdrig_check_on_usd_files() -> None:
    h = hook()
    assert h["id"] == "usdrig-check"
    assert h["entry"] == "usdrig check"
    assert h["language"] == "python"
    files = re.compile(h["files"])
    for name in ("a.usd", "dir/b.usda", "c.usdc", "d.usdz"):
        assert files.search(name), name
    for name in ("a.glb", "b.usda.txt", "c.bvh"):
        assert not files.search(name), name


def test_hook_entry_passes_good_and_fails_bad(shared_data: Path, tmp_path: Path) -> None:
    good, bad = usd_files(tmp_path, shared_data)
    entry = shlex.split(hook()["entry"])
    ok = subprocess.run([*entry, str(good)], capture_output=True, text=True, timeout=300)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    fail = subprocess.run(
        [*entry, str(good), str(bad)], capture_output=True, text=True, timeout=300
    )
    assert fail.returncode == 1
    assert "usdrig.checks:SkinWeights" in fail.stdout


def ci_command() -> str:
    doc = (ROOT / "docs" / "check.md").read_text()
    block = doc.split("<!-- ci-snippet -->", 1)[1].split("```", 2)[1]
    lines = block.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.strip() == "run: |") + 1
    # The install line installs the published package; here the package under
    # test is already installed, so only the check line runs.
    cmds = [ln.strip() for ln in lines[start:] if ln.strip()]
    assert cmds[0].startswith("python3 -m pip install usdrig")
    return cmds[1]


@pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")
def test_ci_snippet_fails_exactly_when_a_stage_is_broken(shared_data: Path, tmp_path: Path):
    cmd = ci_command()
    repo = tmp_path / "assets"
    repo.mkdir()
    good, bad = usd_files(repo, shared_data)
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    subprocess.run(["git", "-C", str(repo), "add", good.name], check=True)
    passed = subprocess.run(["bash", "-c", cmd], cwd=repo, capture_output=True, text=True)
    assert passed.returncode == 0, passed.stdout + passed.stderr
    subprocess.run(["git", "-C", str(repo), "add", bad.name], check=True)
    failed = subprocess.run(["bash", "-c", cmd], cwd=repo, capture_output=True, text=True)
    assert failed.returncode != 0
    assert "bad.usda" in failed.stdout
