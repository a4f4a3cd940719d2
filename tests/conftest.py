"""Shared test helpers: where the real test data lives, and how its absence is handled.

Tests that need ``../shared/data`` use the ``shared_data`` fixture. Where the
folder is absent they are skipped with a visible reason, except when
``CI=true``: CI always has the data, so there a missing folder is a failure.

Tests of the glTF output use the ``gltf_validator`` fixture: the Khronos glTF
Validator (its npm package, pinned), installed with npm on first use into a
cache folder and run with node. Without node or npm those tests are skipped
with the reason, except with ``CI=true``, where that is a failure too.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest

if TYPE_CHECKING:
    from pxr import Usd

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = Path(__file__).resolve().parent / "fixtures"

# The 17 characters of ../shared/data (under meshes/), which the targets of
# docs/mapping.md and docs/quality.md apply to.
CHARACTERS = (
    "brainstem/BrainStem.glb",
    "quaternius-mech/George.glb",
    "quaternius-mech/Leela.glb",
    "quaternius-platformer/Character.glb",
    "quaternius-platformer/Bee.glb",
    "robot-expressive/RobotExpressive.glb",
    "kenney-mini/character-male-a.glb",
    "kenney-mini/character-male-b.glb",
    "kenney-mini/character-female-b.glb",
    "kenney-platformer/character.glb",
    "quaternius-cyberpunk/Enemy_Large_Gun.glb",
    "quaternius-cyberpunk/Enemy_Large.glb",
    "quaternius-cyberpunk/Enemy_Flying_Gun.glb",
    "quaternius-modular-women/Soldier.glb",
    "quaternius-modular-women/Medieval.glb",
    "kaykit-adventurers/Knight.glb",
    "kaykit-adventurers/Barbarian.glb",
)


def shared_data_dir() -> Path:
    env = os.environ.get("USDRIG_TEST_DATA")
    return Path(env) if env else ROOT.parent / "shared" / "data"


def in_ci() -> bool:
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


# The exit status of a Blender script whose `import bpy` failed.
NO_BPY = 17

_BPY_PREAMBLE = f"""
import json
import sys

try:
    import bpy
except ImportError as err:
    print(f"import bpy failed: {{err}}", file=sys.stderr)
    sys.exit({NO_BPY})

job = json.loads(open(sys.argv[1], encoding="utf-8").read())


# name -> (n, 3) world positions of the evaluated (deformed) meshes, this frame
def world_points(objects):
    import numpy as np

    depsgraph = bpy.context.evaluated_depsgraph_get()
    out = {{}}
    for o in objects:
        evaluated = o.evaluated_get(depsgraph)
        mesh = evaluated.to_mesh()
        co = np.empty(3 * len(mesh.vertices), np.float32)
        mesh.vertices.foreach_get("co", co)
        world = np.array(evaluated.matrix_world, dtype=np.float64)
        out[o.name] = co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]
        evaluated.to_mesh_clear()
    return out
"""


def run_in_blender(body: str, job: dict, work: Path, name: str = "blender") -> None:
    """Run *body* with bpy in a subprocess: bpy bundles its own USD, never loaded here.

    *body* sees ``bpy``, ``json``, ``sys``, ``job`` (the JSON of *job*) and
    ``world_points(objects)`` (the evaluated meshes' world positions at the
    current frame); it writes its results to files the job names. Without bpy the test is skipped,
    except with ``CI=true``, where it fails (the test extra installs bpy).
    """
    script = work / f"{name}.py"
    script.write_text(_BPY_PREAMBLE + body, encoding="utf-8")
    (work / f"{name}.json").write_text(json.dumps(job), encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, str(script), str(work / f"{name}.json")],
        cwd=work,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    if proc.returncode == NO_BPY:
        msg = f"bpy is not importable by {sys.executable}: {proc.stderr.strip()[-300:]}"
        if in_ci():
            pytest.fail(msg + "; CI=true requires it (pip install '.[test]' installs bpy)")
        pytest.skip(msg)
    assert proc.returncode == 0, (
        f"the Blender script failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n"
        f"{proc.stderr[-3000:]}"
    )


@pytest.fixture(scope="session")
def shared_data() -> Path:
    d = shared_data_dir()
    if not (d / "meshes" / "manifest.json").is_file():
        msg = f"shared test data not found at {d} (set USDRIG_TEST_DATA)"
        if in_ci():
            pytest.fail(msg + "; CI=true requires it")
        pytest.skip(msg)
    return d


# The Khronos glTF Validator's npm package, pinned so that a new release cannot
# change what the tests accept.
GLTF_VALIDATOR_VERSION = "2.0.0-dev.3.10"


def gltf_validator_cache() -> Path:
    """Where the validator is installed: ``$USDRIG_GLTF_VALIDATOR_DIR`` or the user's cache."""
    env = os.environ.get("USDRIG_GLTF_VALIDATOR_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "usdrig-gltf-validator"


def _installed_version(package: Path) -> str:
    try:
        return json.loads((package / "package.json").read_text(encoding="utf-8"))["version"]
    except (OSError, ValueError, KeyError):
        return ""


@pytest.fixture(scope="session")
def gltf_validator() -> Callable[[Path], dict]:
    """A function that validates a .glb/.gltf file and returns the validator's report.

    The report is the validator's JSON (``issues.numErrors``, ``issues.messages``,
    ``info``). The package is installed with ``npm install --prefix CACHE``
    when it is missing or another version.
    """
    node, npm = shutil.which("node"), shutil.which("npm")
    if not node or not npm:
        msg = "node and npm are needed to run the Khronos glTF Validator"
        if in_ci():
            pytest.fail(msg + "; CI=true requires them")
        pytest.skip(msg)
    cache = gltf_validator_cache()
    package = cache / "node_modules" / "gltf-validator"
    if _installed_version(package) != GLTF_VALIDATOR_VERSION:
        cache.mkdir(parents=True, exist_ok=True)
        cmd = [npm, "install", "--prefix", str(cache), "--no-audit", "--no-fund"]
        cmd.append(f"gltf-validator@{GLTF_VALIDATOR_VERSION}")
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
        if run.returncode != 0 or _installed_version(package) != GLTF_VALIDATOR_VERSION:
            pytest.fail(f"npm could not install gltf-validator into {cache}: {run.stderr[-2000:]}")
    script = FIXTURES / "gltf_validate.js"

    def validate(path: Path) -> dict:
        run = subprocess.run(
            [node, str(script), str(package), str(path)],
            capture_output=True,
            text=True,
            timeout=600,
            check=False,
        )
        assert run.returncode == 0, f"the glTF Validator failed on {path}: {run.stderr[-2000:]}"
        return json.loads(run.stdout)

    return validate


def gltf_errors(report: dict) -> list[str]:
    """The report's errors as one line each (code, pointer, message)."""
    return [
        f"{m['code']} at {m.get('pointer', '')}: {m['message']}"
        for m in report["issues"]["messages"]
        if m["severity"] == 0
    ]


def wrapped_glb(src: Path, matrix, out: Path, reverse: bool = False) -> Path:
    """*src* turned, moved or reordered (``benchmarks/quality_variants.py: transformed_glb``)."""
    return load_benchmark("quality_variants").transformed_glb(
        src, np.asarray(matrix, float), out, reverse
    )


def run_usdrig(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """``python -m usdrig ARGS`` in a fresh process, its output captured as text."""
    return subprocess.run(
        [sys.executable, "-m", "usdrig", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


def load_benchmark(name: str):
    """A module of ``benchmarks/`` (its synthetic model generators are shared with tests)."""
    import importlib.util

    folder = str(ROOT / "benchmarks")
    if folder not in sys.path:  # the benchmarks import one another (benchdata, quality_rig)
        sys.path.append(folder)
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(name, mod)  # dataclasses look their module up while it loads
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


def skinned_world(stage: Usd.Stage, time: Usd.TimeCode) -> dict[str, np.ndarray]:
    """World-space skinned points of every skinned Mesh, computed by UsdSkel."""
    from pxr import Usd, UsdGeom, UsdSkel, Vt

    cache = UsdSkel.Cache()
    xforms = UsdGeom.XformCache(time)
    out = {}
    for root_prim in stage.Traverse():
        if not root_prim.IsA(UsdSkel.Root):
            continue
        root = UsdSkel.Root(root_prim)
        cache.Populate(root, Usd.PrimDefaultPredicate)
        for binding in cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate):
            skel = binding.GetSkeleton()
            xf = cache.GetSkelQuery(skel).ComputeSkinningTransforms(time)
            skel_world = np.array(xforms.GetLocalToWorldTransform(skel.GetPrim()))
            for q in binding.GetSkinningTargets():
                pts = Vt.Vec3fArray(UsdGeom.Mesh(q.GetPrim()).GetPointsAttr().Get())
                assert q.ComputeSkinnedPoints(xf, pts, time)
                p = np.asarray(pts, np.float64)
                out[str(q.GetPrim().GetPath())] = p @ skel_world[:3, :3] + skel_world[3, :3]
    return out
