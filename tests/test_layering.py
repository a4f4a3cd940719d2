"""The package layout holds: data flows one way, io -> rig -> motion -> usd; checks reads stages.

Walks the import graph of ``src/usdrig`` from the source (every ``import`` and
``from ... import`` of a usdrig module, at module level, inside functions and
under ``TYPE_CHECKING``) and fails on an import that runs against the flow, on
an import cycle between modules, and on ``pxr`` where a stage must not use it.
``docs/architecture.md`` draws the same layers.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

SRC = Path(__file__).resolve().parent.parent / "src" / "usdrig"

# What each part of the package may import (besides itself). The base layer
# (errors, tolerances, core) is below every stage; the front (hooks, demo, api,
# cli) above them all.
BASE = {"usdrig.errors", "usdrig.tolerances", "usdrig.core"}
ALLOWED: dict[str, set[str]] = {
    "usdrig.errors": set(),
    "usdrig.tolerances": set(),
    "usdrig.core": {"usdrig.errors", "usdrig.tolerances"},
    "usdrig.io": BASE,
    "usdrig.rig": BASE | {"usdrig.io"},
    "usdrig.motion": BASE | {"usdrig.io", "usdrig.rig"},
    "usdrig.usd": BASE | {"usdrig.io", "usdrig.rig", "usdrig.motion"},
    "usdrig.checks": BASE | {"usdrig.usd"},
    # Pictures of stages (and of a model's contact graph, for inspect): reads, writes images.
    "usdrig.preview": BASE | {"usdrig.io", "usdrig.rig", "usdrig.usd", "usdrig.checks"},
    "usdrig.demo": BASE,
    "usdrig.hooks": BASE | {"usdrig.usd"},
    # Runs tasks it is given (usdrig.api's) in worker processes; reads outputs' provenance.
    "usdrig.batch": BASE | {"usdrig.usd"},
    "usdrig.api": BASE
    | {"usdrig.io", "usdrig.rig", "usdrig.motion", "usdrig.usd", "usdrig.checks", "usdrig.hooks"}
    | {"usdrig.preview", "usdrig.batch"},
    "usdrig.cli": BASE
    | {"usdrig.io", "usdrig.rig", "usdrig.motion", "usdrig.usd", "usdrig.checks"}
    | {"usdrig.preview", "usdrig.api", "usdrig.demo", "usdrig.batch"},
    "usdrig.__main__": {"usdrig.cli"},
    # The package root registers the schemas (usdrig.usd.schema) and re-exports the version.
    "usdrig": {"usdrig.core", "usdrig.usd"},
}
# Stages that never touch pxr: what they compute is plain arrays.
NO_PXR = ("usdrig.core", "usdrig.rig", "usdrig.motion", "usdrig.errors", "usdrig.tolerances")


def _module_name(path: Path) -> str:
    parts = ("usdrig", *path.relative_to(SRC).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(SRC.rglob("*.py"))}


def _imports(path: Path, name: str, modules: dict[str, Path]) -> tuple[set[str], set[str]]:
    """(usdrig modules *path* imports, other top-level packages it imports)."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    external: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                (found if alias.name.startswith("usdrig") else external).add(alias.name)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1])
                base = f"{base}.{node.module}" if node.module else base
            if not base.startswith("usdrig"):
                external.add(base)
                continue
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                found.add(sub if sub in modules else base)
    external = {e.split(".")[0] for e in external}
    return {m for m in found if m in modules and m != name}, external


def _part(module: str) -> str:
    """The part of the package a module belongs to: its stage package or its top module."""
    parts = module.split(".")
    return ".".join(parts[:2])


@pytest.fixture(scope="module")
def graph() -> nx.DiGraph:
    modules = _modules()
    g = nx.DiGraph()
    for name, path in modules.items():
        deps, external = _imports(path, name, modules)
        g.add_node(name, external=external)
        g.add_edges_from((name, d) for d in deps)
    return g


def test_every_module_belongs_to_a_known_part(graph: nx.DiGraph) -> None:
    unknown = sorted(m for m in graph if _part(m) not in ALLOWED)
    assert not unknown, f"modules outside the layout (add them to a stage package): {unknown}"


def test_no_import_runs_against_the_flow(graph: nx.DiGraph) -> None:
    upward = sorted(
        f"{a} -> {b}"
        for a, b in graph.edges
        if _part(a) != _part(b) and _part(b) not in ALLOWED.get(_part(a), set())
    )
    assert not upward, "imports against io -> rig -> motion -> usd -> checks:\n" + "\n".join(upward)


def test_no_import_cycles(graph: nx.DiGraph) -> None:
    cycles = sorted(" -> ".join(c) for c in nx.simple_cycles(graph))
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_array_stages_do_not_use_pxr(graph: nx.DiGraph) -> None:
    bad = sorted(m for m in graph if m.startswith(NO_PXR) and "pxr" in graph.nodes[m]["external"])
    assert not bad, f"modules that import pxr in a stage of plain arrays: {bad}"


def test_readers_author_nothing(graph: nx.DiGraph) -> None:
    """io reads: no reader module saves, exports or defines anything on a stage."""
    for path in sorted((SRC / "io").glob("*.py")):
        text = path.read_text()
        for call in (".Save(", ".Export(", "CreateNew(", "DefinePrim("):
            assert call not in text, f"usdrig.io.{path.stem} calls {call}: readers must not author"


def test_the_checker_catches_an_upward_import(tmp_path: Path) -> None:
    """The walker itself: an upward import in a module of ``usdrig.rig`` is seen as one."""
    fake = tmp_path / "usdrig" / "rig" / "bad.py"
    fake.parent.mkdir(parents=True)
    fake.write_text("from usdrig.usd.stage import save_stage\nfrom . import tree\n")
    modules = {"usdrig.rig.bad": fake, "usdrig.usd.stage": fake, "usdrig.rig.tree": fake}
    deps, _ = _imports(fake, "usdrig.rig.bad", modules)
    assert deps == {"usdrig.usd.stage", "usdrig.rig.tree"}
    assert _part("usdrig.usd.stage") not in ALLOWED[_part("usdrig.rig.bad")]


def test_lazy_exports_match_their_type_checking_imports() -> None:
    """A stage package's TYPE_CHECKING imports and its lazy export table name the same things."""
    import importlib

    for pkg in ("usdrig.rig", "usdrig.motion", "usdrig.usd"):
        tree = ast.parse((SRC / pkg.split(".")[1] / "__init__.py").read_text())
        typed = {
            (node.module, a.name)
            for node in ast.walk(tree)
            if isinstance(node, ast.ImportFrom) and node.module != "usdrig.core.exports"
            for a in node.names
            if node.module and node.module.startswith("usdrig")
        }
        module = importlib.import_module(pkg)
        exported = set(module.__all__)
        assert {n for _m, n in typed} == exported, pkg
        for mod, name in typed:  # each export resolves, to the object its module defines
            assert getattr(module, name) is getattr(importlib.import_module(mod), name)
