"""The pipeline API (``usdrig.api.rig``) on the procedural demo robot and stages built in code."""

from __future__ import annotations

import dataclasses
import doctest
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt

import usdrig.api
from usdrig import api
from usdrig.checks.validate import errors, validate_file
from usdrig.demo import write_demo_inputs
from usdrig.errors import InputError, OutputError, UsdrigError
from usdrig.usd import schema
from usdrig.usd.stage import save_stage

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def robot(tmp_path_factory: pytest.TempPathFactory) -> Path:
    robot, _walk = write_demo_inputs(tmp_path_factory.mktemp("demo"))
    return robot


def boxes_stage() -> Usd.Stage:
    """An in-memory stage: two unit-box Meshes that touch, under /Toy."""
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/Toy").GetPrim())
    corners = [(x, y, z) for x in (0, 1) for y in (0, 1) for z in (0, 1)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    for name, dx in (("A", 0.0), ("B", 0.999)):
        mesh = UsdGeom.Mesh.Define(stage, f"/Toy/{name}")
        mesh.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(x + dx, y, z) for x, y, z in corners]))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4] * 6))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([i for q in quads for i in q]))
    return stage


# -- documentation that runs ----------------------------------------------------------


def test_module_docstring_example_runs() -> None:
    res = doctest.testmod(usdrig.api, optionflags=doctest.ELLIPSIS)
    assert res.attempted >= 10 and res.failed == 0


def test_pipeline_doc_example_runs() -> None:
    res = doctest.testfile(str(ROOT / "docs" / "pipeline.md"), module_relative=False)
    assert res.attempted >= 8 and res.failed == 0


# -- results ----------------------------------------------------------------------------


def test_in_memory_result(robot: Path) -> None:
    res = api.rig(robot)
    assert res.output is None and res.mapping is None
    assert res.stage.GetRootLayer().anonymous
    assert res.stage.GetDefaultPrim().IsA(UsdSkel.Root)
    assert res.rig.n_joints == res.details.rig.n_joints > 1
    assert list(res.timings)[:7] == [
        "read", "components", "sampling", "limbs", "contact_graph", "clustering", "tree",
    ]  # fmt: skip
    assert all(v >= 0.0 for v in res.timings.values())
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.rig = None  # type: ignore[misc]
    with pytest.raises(TypeError):
        res.timings["read"] = 0.0  # type: ignore[index]


def test_written_file_is_the_stage_validates_and_repeats(robot: Path, tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = api.rig(robot, output=tmp_path / "a" / "rig.usda")
    b = api.rig(robot, output=tmp_path / "b" / "rig.usda")
    assert a.output == tmp_path / "a" / "rig.usda"
    assert a.output.read_bytes() == b.output.read_bytes()
    assert save_stage(a.stage, tmp_path / "again.usda").read_bytes() == a.output.read_bytes()
    assert errors(validate_file(a.output)) == []
    assert "timings" not in a.output.read_text()  # nothing that varies run to run


def test_provenance_of_an_api_run(robot: Path) -> None:
    res = api.rig(robot, options=api.Options(components="prims", epsilon=0.01))
    prov = schema.read_provenance(res.stage.GetDefaultPrim())
    assert prov is not None
    assert prov.source_model == robot.as_posix() and prov.source_motion == ""
    assert (prov.component_mode, prov.contact_epsilon) == ("prims", 0.01)
    assert prov.component_count == res.rig.model.n_components
    assert res.rig.info["epsilon"] == 0.01


def test_an_open_stage_is_a_model() -> None:
    stage = boxes_stage()
    res = api.rig(stage, options=api.Options(components="prims"))
    assert res.rig.model.scene.prims.paths == ("/Toy/A", "/Toy/B")
    prov = schema.read_provenance(res.stage.GetDefaultPrim())
    assert prov is not None and prov.source_model == ""  # an in-memory layer names no file
    assert stage.GetPrimAtPath("/Toy/A").IsA(UsdGeom.Mesh)  # the given stage is untouched
    assert not stage.GetPrimAtPath("/Toy").IsA(UsdSkel.Root)


def test_progress_messages(robot: Path) -> None:
    seen: list[str] = []
    api.rig(robot, progress=seen.append)
    assert seen[0].startswith(f"read {robot}: ") and seen[1].startswith("rigged: ")


# -- refusals --------------------------------------------------------------------------


def test_mapping_file_without_motion_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "rig.usda"
    with pytest.raises(UsdrigError, match="a mapping file needs a motion"):
        api.rig(tmp_path / "missing.glb", mapping=tmp_path / "map.json", output=out)
    assert not out.exists()


def test_motion_with_as_layer_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="--as-layer writes the rig alone"):
        api.rig(tmp_path / "m.usda", tmp_path / "walk.bvh", as_layer=True)


def test_bad_output_is_refused_before_reading(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match="unknown output extension '.txt'"):
        api.rig(tmp_path / "missing.glb", output=tmp_path / "rig.txt")


def test_missing_model_is_an_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="file not found"):
        api.rig(tmp_path / "missing.glb")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"components": "isle"}, "components must be one of"), ({"epsilon": 0.0}, "positive")],
)
def test_options_are_checked(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        api.Options(**kwargs)


def test_single_shell_is_refused() -> None:
    stage = boxes_stage()
    stage.RemovePrim("/Toy/B")
    with pytest.raises(InputError, match="found 1 component"):
        api.rig(stage, options=api.Options(components="prims"))


def test_as_layer_needs_a_file() -> None:
    with pytest.raises(InputError, match="this stage has no file"):
        api.rig(boxes_stage(), options=api.Options(components="prims"), as_layer=True)


def test_as_layer_through_an_open_stage(tmp_path: Path) -> None:
    path = tmp_path / "toy.usda"
    toy = boxes_stage()  # kept alive: its root layer dies with it
    toy.GetRootLayer().Export(str(path))
    (tmp_path / "out").mkdir()
    res = api.rig(
        Usd.Stage.Open(str(path)),
        output=tmp_path / "out" / "toy_rig.usda",
        options=api.Options(components="prims"),
        as_layer=True,
    )
    composed = Usd.Stage.Open(str(res.output))
    assert list(composed.GetRootLayer().subLayerPaths) == ["../toy.usda"]
    bound = [p for p in composed.Traverse() if p.HasAPI(UsdSkel.BindingAPI)]
    assert [str(p.GetPath()) for p in bound] == ["/Toy/A", "/Toy/B"]
    pts = np.asarray(UsdGeom.Mesh(bound[1]).GetPointsAttr().Get())
    assert pts[:, 0].min() == pytest.approx(0.999)  # the input's points, not a copy
    assert errors(validate_file(res.output)) == []
