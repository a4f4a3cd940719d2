"""``usdrig rig`` and ``usdrig inspect --graph`` end to end: what the written stage holds.

Every check here is structural (the output opens, validates, binds every Mesh
rigidly, keeps the input's geometry and metadata, has no idle joint), so it
holds whatever collapse criteria the rigging uses. The CLI runs in-process
through :func:`usdrig.cli.main`; one test runs it as a separate process to
compare bytes across processes.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdSkel, Vt

from conftest import rigeval
from usdrig.checks.validate import errors, validate_file
from usdrig.cli import main
from usdrig.demo import write_demo_inputs
from usdrig.io import load_scene
from usdrig.io.scene import Scene
from usdrig.usd.rig_stage import SOURCE_PRIM_ATTR

TRACTOR = "usd-mini-car-kit/assets/vehicles/tractor/asset/tractorFullAsset.usda"
# (id, model path under meshes/ or "demo", extra CLI arguments, folder whose files are hashed)
CASES = (
    ("demo-robot", "demo", (), None),
    ("Leela", "quaternius-mech/Leela.glb", (), None),
    ("kenney-platformer", "kenney-platformer/character.glb", (), None),
    ("BrainStem", "brainstem/BrainStem.glb", (), None),
    ("tractor-prims", TRACTOR, ("--components", "prims"), "usd-mini-car-kit"),
)
SINGLE_SHELLS = ("cesium-man/CesiumMan.glb", "fox/Fox.glb", "rigged-simple/RiggedSimple.glb")


def run_cli(*args: str) -> tuple[int, str, str]:
    """``usdrig ARGS`` in this process: exit code, stdout, stderr."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    return code, out.getvalue(), err.getvalue()


def tree_digest(folder: Path) -> dict[str, str]:
    """SHA-256 of every file under *folder*, by relative path."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@dataclass
class Rigged:
    """One ``usdrig rig`` run and what the checks need from it."""

    model: Path
    out: Path
    code: int
    stderr: str
    components: str
    digest_before: dict[str, str]
    digest_after: dict[str, str]

    @property
    def stage(self) -> Usd.Stage:
        return Usd.Stage.Open(str(self.out))

    @property
    def scene(self) -> Scene:
        return load_scene(self.model)


@pytest.fixture(scope="module", params=CASES, ids=[c[0] for c in CASES])
def rigged(request, tmp_path_factory) -> Rigged:
    name, rel, extra, hashed = request.param
    work = tmp_path_factory.mktemp(f"rig-{name}")
    if rel == "demo":
        model, _ = write_demo_inputs(work / "inputs")
        folder = model.parent
    else:
        data = request.getfixturevalue("shared_data") / "meshes"
        model = data / rel
        folder = data / hashed if hashed else model.parent
    before = tree_digest(folder)
    out = work / f"{name}.usda"
    code, _, err = run_cli("rig", model, out, "--quiet", *extra)
    return Rigged(
        model=model,
        out=out,
        code=code,
        stderr=err,
        components="prims" if "prims" in extra else "islands",
        digest_before=before,
        digest_after=tree_digest(folder),
    )


def mesh_prims(stage: Usd.Stage) -> list[Usd.Prim]:
    return [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]


def skin_queries(stage: Usd.Stage) -> tuple[UsdSkel.SkeletonQuery, list[UsdSkel.SkinningQuery]]:
    """The one Skeleton bound under the default prim and its skinning queries (by UsdSkel)."""
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetDefaultPrim())
    assert root, "default prim is not a SkelRoot"
    cache.Populate(root, Usd.PrimDefaultPredicate)
    bindings = cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)
    assert len(bindings) == 1, "expected exactly one bound Skeleton"
    skel_query = cache.GetSkelQuery(bindings[0].GetSkeleton())
    return skel_query, list(bindings[0].GetSkinningTargets())


# -- rigging shared models and the demo robot: structure of the output -------------------


def test_rig_exits_0_and_the_output_validates(rigged: Rigged) -> None:
    assert rigged.code == 0, rigged.stderr
    assert "usdrig: error" not in rigged.stderr and "Traceback" not in rigged.stderr
    assert rigged.out.is_file()
    assert rigged.stage is not None
    assert errors(validate_file(rigged.out)) == []


def test_skel_root_is_default_prim_and_units_are_the_inputs(rigged: Rigged) -> None:
    stage, scene = rigged.stage, rigged.scene
    root = stage.GetDefaultPrim()
    assert root.IsValid() and root.IsA(UsdSkel.Root)
    assert root.GetPath().pathElementCount == 1
    assert UsdGeom.GetStageUpAxis(stage) == scene.up_axis
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(scene.meters_per_unit)


def test_every_visible_mesh_is_bound(rigged: Rigged) -> None:
    stage = rigged.stage
    visible = {
        str(p.GetPath())
        for p in mesh_prims(stage)
        if UsdGeom.Imageable(p).ComputeVisibility() != UsdGeom.Tokens.invisible
    }
    _, queries = skin_queries(stage)
    bound = {str(q.GetPrim().GetPath()) for q in queries}
    assert visible
    assert visible <= bound
    # Every Mesh on the stage is skinned: nothing is left in model space unbound.
    assert bound == {str(p.GetPath()) for p in mesh_prims(stage)}


def test_every_point_follows_exactly_one_joint_with_weight_one(rigged: Rigged) -> None:
    stage = rigged.stage  # kept alive while its prims are used
    skel, queries = skin_queries(stage)
    k = len(skel.GetJointOrder())
    for q in queries:
        mesh = UsdGeom.Mesh(q.GetPrim())
        n_points = len(mesh.GetPointsAttr().Get())
        assert q.GetNumInfluencesPerComponent() == 1, q.GetPrim().GetPath()
        interp = q.GetInterpolation()
        assert interp in (UsdGeom.Tokens.constant, UsdGeom.Tokens.vertex)
        indices, weights = q.ComputeJointInfluences()
        indices, weights = np.asarray(indices), np.asarray(weights)
        expected = 1 if interp == UsdGeom.Tokens.constant else n_points
        assert indices.shape == weights.shape == (expected,), q.GetPrim().GetPath()
        assert np.all(weights == 1.0)
        assert indices.min() >= 0 and indices.max() < k
        if interp == UsdGeom.Tokens.vertex:
            # Components are rigid: the three corners of a triangle follow one joint.
            tri = np.asarray(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
            corner = indices[tri]
            assert np.all(corner == corner[:, :1]), q.GetPrim().GetPath()


def test_every_joint_moves_some_geometry(rigged: Rigged) -> None:
    stage = rigged.stage  # kept alive while its prims are used
    skel, queries = skin_queries(stage)
    order = list(skel.GetJointOrder())
    used: set[int] = set()
    for q in queries:
        indices = np.asarray(q.ComputeJointInfluences()[0])
        mesh_order = q.GetJointOrder()
        if mesh_order:  # a Mesh with its own joint order: map to the Skeleton's
            indices = np.array([order.index(mesh_order[i]) for i in indices])
        used.update(int(i) for i in np.unique(indices))
    assert used == set(range(len(order)))


def test_skinned_rest_points_are_the_input_world_points(rigged: Rigged) -> None:
    stage, scene = rigged.stage, rigged.scene
    lo, hi = scene.bbox
    atol = 1e-5 * float(np.linalg.norm(hi - lo))
    skel, queries = skin_queries(stage)
    # No animation on the stage: these are the rest pose's skinning transforms.
    xf = skel.ComputeSkinningTransforms(Usd.TimeCode.Default())
    prim_index = {p: i for i, p in enumerate(scene.prims.paths)}
    seen = set()
    for q in queries:
        prim = q.GetPrim()
        source = prim.GetAttribute(SOURCE_PRIM_ATTR).Get()
        assert source in prim_index, f"{prim.GetPath()}: unknown source {source!r}"
        i = prim_index[source]
        assert i not in seen, f"two Meshes of source {source}"
        seen.add(i)
        mesh = UsdGeom.Mesh(prim)
        pts = Vt.Vec3fArray(mesh.GetPointsAttr().Get())
        assert q.ComputeSkinnedPoints(xf, pts, Usd.TimeCode.Default())
        skinned = np.asarray(pts, np.float64)
        idx = np.asarray(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
        want = scene.points[scene.triangles[scene.tri_prim == i]]  # (T_i, 3, 3), input order
        assert skinned[idx].shape == want.shape, source
        np.testing.assert_allclose(skinned[idx], want, rtol=0, atol=atol, err_msg=source)
    # Every prim with triangles got its Mesh.
    assert seen == set(np.unique(scene.tri_prim).tolist())


def test_triangle_count_is_preserved(rigged: Rigged) -> None:
    stage = rigged.stage
    counts = np.concatenate(
        [np.asarray(UsdGeom.Mesh(p).GetFaceVertexCountsAttr().Get()) for p in mesh_prims(stage)]
    )
    assert np.all(counts == 3)
    assert counts.size == rigged.scene.triangles.shape[0]


def test_display_colours_are_authored(rigged: Rigged) -> None:
    stage = rigged.stage
    for p in mesh_prims(stage):
        pv = UsdGeom.PrimvarsAPI(p).GetPrimvar("displayColor")
        assert pv and pv.HasAuthoredValue(), p.GetPath()
        rgb = np.asarray(pv.Get())
        assert rgb.ndim == 2 and rgb.shape[1] == 3 and rgb.shape[0] >= 1
        assert np.all((rgb >= 0) & (rgb <= 1))


def test_inputs_are_not_modified(rigged: Rigged) -> None:
    assert rigged.digest_before  # something was hashed
    assert rigged.digest_after == rigged.digest_before


# -- determinism --------------------------------------------------------------------------


@pytest.mark.parametrize("ext", [".usda", ".usdc"])
def test_output_is_byte_identical_across_runs(shared_data: Path, tmp_path: Path, ext) -> None:
    model = shared_data / "meshes" / "kenney-platformer" / "character.glb"
    # One name in two folders: the stage refers to its textures in OUT_textures/.
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a, b = tmp_path / "a" / f"out{ext}", tmp_path / "b" / f"out{ext}"
    assert run_cli("rig", model, a, "--quiet")[0] == 0
    assert run_cli("rig", model, b, "--quiet")[0] == 0
    assert a.read_bytes() == b.read_bytes()


def test_output_is_byte_identical_in_another_process(shared_data: Path, tmp_path: Path) -> None:
    """Two processes with different string hash seeds write the same bytes.

    Output that depended on set or dict order of strings would differ here,
    and so would a crate file written straight from the edited layer (its spec
    order follows the layer's hash table, i.e. the process's history); usdrig
    writes crate files from a layer re-read from text (usdstage.canonical_layer).
    """
    model = shared_data / "meshes" / "quaternius-mech" / "Leela.glb"

    def fresh(out: Path, seed: str) -> None:
        env = dict(os.environ, PYTHONHASHSEED=seed)
        proc = subprocess.run(
            [sys.executable, "-m", "usdrig", "rig", str(model), str(out), "--quiet"],
            capture_output=True,
            text=True,
            env=env,
            timeout=300,
        )
        assert proc.returncode == 0, proc.stderr
        assert "Traceback" not in proc.stderr

    # One name in several folders: the stage refers to its textures in OUT_textures/.
    for name in ("seed1", "seed2", "here", "there"):
        (tmp_path / name).mkdir()
    a, b = tmp_path / "seed1" / "out.usdc", tmp_path / "seed2" / "out.usdc"
    fresh(a, "1")
    fresh(b, "4242")
    assert a.read_bytes() == b.read_bytes()
    for ext in (".usda", ".usdc"):
        here, there = tmp_path / "here" / f"out{ext}", tmp_path / "there" / f"out{ext}"
        assert run_cli("rig", model, here, "--quiet")[0] == 0
        fresh(there, "7")
        assert here.read_bytes() == there.read_bytes()


# -- refusals -----------------------------------------------------------------------------


@pytest.mark.parametrize("rel", SINGLE_SHELLS)
def test_single_shell_is_refused_in_one_line(shared_data: Path, tmp_path: Path, rel: str) -> None:
    out = tmp_path / "out.usda"
    code, stdout, err = run_cli("rig", shared_data / "meshes" / rel, out)
    assert code == 2
    lines = err.strip().splitlines()
    # Progress lines are allowed before the error; the error itself is one line.
    errs = [ln for ln in lines if ln.startswith("usdrig: error: ")]
    assert len(errs) == 1, err
    assert lines[-1] == errs[0]
    assert "found 1 component" in errs[0]
    assert "several" in errs[0]  # says why: the method needs several parts
    assert Path(rel).name in errs[0]
    assert "Traceback" not in err and stdout == ""
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # no temporary file left either


@pytest.mark.parametrize(
    ("target", "pattern"),
    [
        ("out.obj", "unknown output extension '.obj'"),
        ("rig", "unknown output extension '(none)'"),
        ("missing/out.usda", "output folder does not exist"),
    ],
)
def test_bad_output_path_fails_before_any_work(
    tmp_path: Path, monkeypatch, target: str, pattern: str
) -> None:
    import usdrig.api

    robot, _ = write_demo_inputs(tmp_path / "inputs")
    calls = []
    monkeypatch.setattr(usdrig.api, "load_scene", lambda *a, **k: calls.append(a))
    work = tmp_path / "work"
    work.mkdir()
    code, _, err = run_cli("rig", robot, work / target)
    assert calls == []  # the model was not even read
    assert code == 2  # a wrong output name is bad input
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith("usdrig: error: ") and pattern in err
    assert list(work.iterdir()) == []


# -- inspect --graph ----------------------------------------------------------------------


def inspect_graph(model: Path) -> dict:
    code, out, err = run_cli("inspect", model, "--graph", "--json")
    assert code == 0, err
    return json.loads(out)


def test_inspect_graph_json_of_the_demo_robot(tmp_path: Path) -> None:
    robot, _ = write_demo_inputs(tmp_path)
    rep = inspect_graph(robot)
    g = rep["graph"]
    assert {"nodes", "contact_edges", "proximity_edges", "pieces_before_repair"} <= set(g)
    assert g["nodes"] == rep["components"] > 1
    # Repair joins the pieces: at least pieces - 1 proximity edges, and a tree at least.
    assert g["proximity_edges"] >= g["pieces_before_repair"] - 1
    assert g["contact_edges"] + g["proximity_edges"] >= g["nodes"] - 1


def test_inspect_graph_json_of_a_model_with_floating_parts(shared_data: Path) -> None:
    rep = inspect_graph(shared_data / "meshes" / "kenney-platformer" / "character.glb")
    g = rep["graph"]
    assert g["nodes"] == rep["components"] == 11
    assert g["pieces_before_repair"] > 1
    assert g["proximity_edges"] > 0
    assert g["proximity_edges"] >= g["pieces_before_repair"] - 1
    # The repair is reported as a warning, not printed.
    assert any("pieces" in w for w in rep["warnings"])


def test_inspect_without_graph_has_no_graph(tmp_path: Path) -> None:
    robot, _ = write_demo_inputs(tmp_path)
    code, out, _ = run_cli("inspect", robot, "--json")
    assert code == 0 and "graph" not in json.loads(out)


# -- rigeval, the shared evaluator --------------------------------------------------------


def test_rigeval_finds_no_structure_problem(shared_data: Path, tmp_path: Path) -> None:
    model = shared_data / "meshes" / "quaternius-mech" / "Leela.glb"
    gt = shared_data / "gt" / "quaternius-mech__Leela.gt.json"
    out = tmp_path / "Leela.usdc"
    assert run_cli("rig", model, out, "--quiet")[0] == 0
    rep = rigeval(shared_data, out, gt)
    assert rep["structure"] == []
    counts = rep["counts"]
    assert counts["skeleton_joints"] == counts["joints_moving_parts"] > 1
    assert counts["triangles"] == load_scene(model).triangles.shape[0]
    assert counts["parts_split_across_joints"] == 0
