"""Entry-point hooks (``usdrig.hooks``): usdrig's declared ones, and third-party ones faked here."""

from __future__ import annotations

import sys
import types
from importlib import metadata
from pathlib import Path

import pytest
from pxr import Usd, UsdGeom

from usdrig import api, hooks
from usdrig.demo import write_demo_inputs
from usdrig.errors import OutputError, UsdrigError
from usdrig.rig.build import RigResult
from usdrig.usd import schema

ROOT = Path(__file__).resolve().parent.parent

# The hooks usdrig itself declares in pyproject.toml: (group, name) -> object path.
BUILT_IN = {(hooks.PRE_WRITE, "provenance"): "usdrig.hooks:provenance"}


@pytest.fixture(scope="module")
def robot(tmp_path_factory: pytest.TempPathFactory) -> Path:
    robot, _walk = write_demo_inputs(tmp_path_factory.mktemp("demo"))
    return robot


def usdrig_entry_points() -> list[metadata.EntryPoint]:
    """Every entry point the installed usdrig distribution declares in usdrig's groups."""
    eps = metadata.distribution("usdrig").entry_points
    return [ep for ep in eps if ep.group in hooks.GROUPS or ep.group == "console_scripts"]


# -- usdrig's own entry points ---------------------------------------------------------


def test_every_declared_entry_point_loads() -> None:
    eps = usdrig_entry_points()
    assert eps, "the installed usdrig declares no entry points"
    for ep in eps:
        obj = ep.load()  # what an installed package does: import by the declared name
        assert callable(obj), f"{ep.group}: {ep.name} = {ep.value} is not callable"
        assert hooks.load(ep) is obj


def test_built_in_hooks_are_declared_and_discovered() -> None:
    declared = {(ep.group, ep.name): ep.value for ep in usdrig_entry_points()}
    for key, value in BUILT_IN.items():
        assert declared.get(key) == value, (
            f"{key[0]}: {key[1]} = {value!r} missing from the installed metadata; declare it in "
            "pyproject.toml and reinstall (pip install -e .)"
        )
    names = [ep.name for ep in hooks.discover(hooks.PRE_WRITE)]
    assert "provenance" in names


def test_pyproject_and_installed_metadata_agree() -> None:
    tomllib = pytest.importorskip("tomllib", reason="tomllib is in the standard library from 3.11")
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = {
        (group, name): value
        for group, table in project.get("entry-points", {}).items()
        for name, value in table.items()
    }
    declared |= {("console_scripts", k): v for k, v in project.get("scripts", {}).items()}
    installed = {(ep.group, ep.name): ep.value for ep in usdrig_entry_points()}
    assert installed == declared, "installed metadata is stale: reinstall (pip install -e .)"


def test_provenance_hook_records_the_call() -> None:
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.Xform.Define(stage, "/Robot")
    stage.SetDefaultPrim(stage.GetPrimAtPath("/Robot"))
    context = hooks.HookContext(
        model="in/robot.glb",
        motion="in/walk.bvh",
        output=None,
        components="prims",
        component_count=25,
        epsilon=0.01,
        as_layer=False,
    )
    assert hooks.provenance(stage, context) is None
    prov = schema.read_provenance(stage.GetPrimAtPath("/Robot"))
    assert prov is not None
    assert (prov.source_model, prov.source_motion) == ("in/robot.glb", "in/walk.bvh")
    assert (prov.component_mode, prov.component_count, prov.contact_epsilon) == ("prims", 25, 0.01)


def test_provenance_hook_needs_a_default_prim() -> None:
    context = hooks.HookContext("m.glb", "", None, "islands", 2, 0.005, False)
    with pytest.raises(UsdrigError, match="no default prim"):
        hooks.provenance(Usd.Stage.CreateInMemory(), context)


# -- third-party hooks, through a faked discovery ---------------------------------------


class Fake:
    """A module of hooks and the entry points that name them."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.calls: list[tuple[str, str, object]] = []
        self.module = types.ModuleType("usdrig_test_fake_hooks")
        self.entries: dict[str, list[metadata.EntryPoint]] = {g: [] for g in hooks.GROUPS}
        monkeypatch.setitem(sys.modules, self.module.__name__, self.module)
        monkeypatch.setattr(hooks, "discover", self.discover)

    def discover(self, group: str) -> tuple[metadata.EntryPoint, ...]:
        # The real discover's order rule, on the fake entry points.
        return tuple(sorted(self.entries[group], key=lambda ep: (ep.name, ep.value)))

    def add(self, group: str, name: str, fn=None, value: str | None = None) -> None:
        if fn is not None:
            setattr(self.module, f"hook_{name}", fn)
        value = value or f"{self.module.__name__}:hook_{name}"
        self.entries[group].append(metadata.EntryPoint(name=name, value=value, group=group))

    def recorder(self, group: str, name: str, returned=None):
        def hook(subject, context):
            self.calls.append((group, name, subject))
            return returned

        return hook


def test_hooks_run_in_name_order_with_their_subjects(
    monkeypatch: pytest.MonkeyPatch, robot: Path, tmp_path: Path
) -> None:
    fake = Fake(monkeypatch)
    for name in ("b_second", "c_third", "a_first"):
        fake.add(hooks.PRE_WRITE, name, fake.recorder(hooks.PRE_WRITE, name))
    fake.add(hooks.POST_RIG, "check", fake.recorder(hooks.POST_RIG, "check", ["looks odd"]))
    res = api.rig(robot, output=tmp_path / "rig.usda")
    assert [(g, n) for g, n, _ in fake.calls] == [
        (hooks.POST_RIG, "check"),
        (hooks.PRE_WRITE, "a_first"),
        (hooks.PRE_WRITE, "b_second"),
        (hooks.PRE_WRITE, "c_third"),
    ]
    assert isinstance(fake.calls[0][2], RigResult)
    assert all(subject is res.stage for g, _, subject in fake.calls if g == hooks.PRE_WRITE)
    assert "check: looks odd" in res.warnings
    assert {"post_rig:check", "pre_write:a_first", "pre_write:c_third"} <= set(res.timings)
    keys = list(res.timings)
    assert keys.index("post_rig:check") < keys.index("stage") < keys.index("pre_write:a_first")


def test_a_pre_write_hook_edits_what_is_written(
    monkeypatch: pytest.MonkeyPatch, robot: Path, tmp_path: Path
) -> None:
    def stamp(stage, context):
        stage.GetDefaultPrim().SetAssetInfoByKey("name", "robot")
        return (f"stamped for {Path(context.output).name}",)

    fake = Fake(monkeypatch)
    fake.add(hooks.PRE_WRITE, "stamp", stamp)
    out = tmp_path / "rig.usda"
    res = api.rig(robot, output=out)
    assert res.warnings == ("stamp: stamped for rig.usda",)
    assert Usd.Stage.Open(str(out)).GetDefaultPrim().GetAssetInfoByKey("name") == "robot"


def test_hooks_false_runs_none(monkeypatch: pytest.MonkeyPatch, robot: Path) -> None:
    fake = Fake(monkeypatch)
    fake.add(hooks.PRE_WRITE, "never", fake.recorder(hooks.PRE_WRITE, "never"))
    api.rig(robot, hooks=False)
    assert fake.calls == []


def test_a_hook_that_cannot_load_is_named(
    monkeypatch: pytest.MonkeyPatch, robot: Path, tmp_path: Path
) -> None:
    fake = Fake(monkeypatch)
    fake.add(hooks.PRE_WRITE, "a_fine", fake.recorder(hooks.PRE_WRITE, "a_fine"))
    fake.add(hooks.PRE_WRITE, "broken", value="usdrig_no_such_module:hook")
    out = tmp_path / "rig.usda"
    with pytest.raises(UsdrigError) as err:
        api.rig(robot, output=out)
    assert str(err.value) == (
        "hook 'broken' (usdrig.pre_write = 'usdrig_no_such_module:hook', from an unknown "
        "distribution) cannot be loaded: ModuleNotFoundError: No module named "
        "'usdrig_no_such_module'; fix or uninstall the package that declares it"
    )
    assert fake.calls == []  # every hook is loaded before any runs
    assert not out.exists()


def test_a_missing_attribute_and_a_non_callable_are_named(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = Fake(monkeypatch)
    fake.module.not_a_function = 42
    ep = metadata.EntryPoint("number", f"{fake.module.__name__}:not_a_function", hooks.PRE_WRITE)
    with pytest.raises(UsdrigError, match="hook 'number' .* is a int, not a function"):
        hooks.load(ep)
    ep = metadata.EntryPoint("gone", f"{fake.module.__name__}:gone", hooks.PRE_WRITE)
    with pytest.raises(UsdrigError, match="hook 'gone' .* cannot be loaded: AttributeError"):
        hooks.load(ep)


def test_a_hook_that_raises_is_named_and_nothing_is_written(
    monkeypatch: pytest.MonkeyPatch, robot: Path, tmp_path: Path
) -> None:
    def explode(result, context):
        raise KeyError("joint")

    fake = Fake(monkeypatch)
    fake.add(hooks.POST_RIG, "explode", explode)
    out = tmp_path / "rig.usda"
    with pytest.raises(UsdrigError) as err:
        api.rig(robot, output=out)
    msg = str(err.value)
    assert msg.startswith("hook 'explode' (usdrig.post_rig = 'usdrig_test_fake_hooks:hook_explode'")
    assert "failed: KeyError: 'joint'; nothing was written" in msg
    assert isinstance(err.value.__cause__, KeyError)
    assert not out.exists()


@pytest.mark.parametrize(
    ("returned", "message"),
    [("one string", "returned a str"), (3, "returned a int"), ([1], "a warning that is a int")],
)
def test_a_hook_returning_something_else_is_an_error(
    monkeypatch: pytest.MonkeyPatch, returned: object, message: str
) -> None:
    fake = Fake(monkeypatch)
    fake.add(hooks.PRE_WRITE, "odd", fake.recorder(hooks.PRE_WRITE, "odd", returned))
    context = hooks.HookContext("m.glb", "", None, "islands", 2, 0.005, False)
    with pytest.raises(UsdrigError, match=message):
        hooks.run(hooks.PRE_WRITE, Usd.Stage.CreateInMemory(), context, {})


def test_a_hook_that_breaks_the_stage_is_caught_by_validation(
    monkeypatch: pytest.MonkeyPatch, robot: Path, tmp_path: Path
) -> None:
    def break_units(stage, context):
        stage.GetRootLayer().pseudoRoot.ClearInfo("metersPerUnit")

    fake = Fake(monkeypatch)
    fake.add(hooks.PRE_WRITE, "break_units", break_units)
    out = tmp_path / "rig.usda"
    with pytest.raises(
        OutputError, match=r"fails USD validation with \d+ errors \(first: .*MissingMetersPerUnit"
    ):
        api.rig(robot, output=out)
    assert not out.exists()
    assert api.rig(robot, validate=False).stage is not None  # the gate can be turned off


def test_unknown_group_is_a_programming_error() -> None:
    context = hooks.HookContext("m.glb", "", None, "islands", 2, 0.005, False)
    with pytest.raises(ValueError, match="unknown hook group"):
        hooks.run("usdrig.whenever", None, context, {})
