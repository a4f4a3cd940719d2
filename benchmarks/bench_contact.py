"""Benchmark: surface sampling and the contact graph (method section 2).

Three parts:

* BrainStem.glb and StainedGlassLamp.gltf from the shared data: median time of
  ``sample_components`` and ``contact_graph`` over several runs.
* A synthetic scaling series (:func:`comb_model`): 100, 1,000 and 10,000
  touching boxes with a few floating ones, per-stage times and peak memory.
* ``--table``: pieces before repair, contact and proximity edges of six shared
  models at four contact distances, and how our edges agree with the contact
  graph ``rigeval.py`` builds for itself (the numbers of docs/contact.md).

Run: ``python benchmarks/bench_contact.py [--data DIR] [--runs N] [--table]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import tracemalloc
import types
from pathlib import Path

import numpy as np

from usdrig.io import load_scene
from usdrig.io.scene import PrimInfo, Scene
from usdrig.rig.components import Model, split
from usdrig.rig.contact import contact_graph
from usdrig.rig.sampling import sample_components

# Corners and triangles of a unit box, outward facing.
_CORNERS = np.array(
    [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]],
    dtype=np.float64,
)
_BOX_TRIS = np.array(
    [
        [0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
        [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7],
    ],
    dtype=np.int64,
)  # fmt: skip


def boxes_model(lo: np.ndarray, hi: np.ndarray) -> Model:
    """A model of axis-aligned boxes, one prim and one component per box.

    Parameters
    ----------
    lo, hi : (N, 3) float
        Opposite corners of every box.

    Returns
    -------
    Model
        ``mode="prims"``: touching boxes may share corner positions, which
        island welding would merge into one part.
    """
    lo = np.asarray(lo, np.float64).reshape(-1, 3)
    hi = np.asarray(hi, np.float64).reshape(-1, 3)
    n = lo.shape[0]
    points = (lo[:, None, :] + _CORNERS[None] * (hi - lo)[:, None, :]).reshape(-1, 3)
    tris = (_BOX_TRIS[None] + 8 * np.arange(n)[:, None, None]).reshape(-1, 3)
    scene = Scene(
        points=points,
        triangles=tris,
        tri_prim=np.repeat(np.arange(n, dtype=np.int64), 12),
        prims=PrimInfo(
            paths=tuple(f"box{i}" for i in range(n)),
            materials=("",) * n,
            colors=np.ones((n, 4)),
        ),
        up_axis="Y",
        meters_per_unit=1.0,
        file="<boxes>",
        format="usda",
    )
    return split(scene, mode="prims")


def comb_model(
    nx: int, rows: int, layers: int, floating: int = 3, gap: float = 1.0
) -> tuple[Model, dict]:
    """Layers of combs of unit boxes: a spine per layer with rows of touching boxes.

    Layer ``k`` (along z) has ``rows`` rows (along y) of ``nx`` unit boxes
    that touch face to face along x; box 0 of every row touches the layer's
    spine, a box along y at ``x in [-1, 0]`` that is ``gap / 2`` taller than the
    rows on both sides, so consecutive spines touch. Rows, layers, and each
    spine and the other layers' rows are ``gap`` or ``gap / 2`` apart. Rows 0,
    2, 4, ... of layer 0 (``floating`` of them) get one more box ``gap``
    beyond their end: floating parts that the repair must join to their row's
    last box, their one nearest part.

    Returns
    -------
    model : Model
        ``layers * (rows * nx + 1) + floating`` components.
    expected : dict
        ``contact_edges``, ``proximity_edges``, ``pieces`` (before repair) for
        any contact distance below ``gap / 2`` (and above the sample spacing).
    """
    pitch = 1.0 + gap
    i, j, k = np.meshgrid(np.arange(nx), np.arange(rows), np.arange(layers), indexing="ij")
    lo = np.stack([i.ravel(), j.ravel() * pitch, k.ravel() * pitch], axis=1).astype(np.float64)
    hi = lo + 1.0
    ks = np.arange(layers) * pitch
    spine_lo = np.stack([np.full(layers, -1.0), np.zeros(layers), ks - gap / 2], axis=1)
    spine_hi = np.stack(
        [np.zeros(layers), np.full(layers, rows * pitch - gap), ks + 1.0 + gap / 2], axis=1
    )
    if 2 * floating - 1 > rows:
        raise ValueError("comb_model needs rows >= 2 * floating - 1")
    f = 2 * np.arange(floating)
    float_lo = np.stack([np.full(floating, nx + gap), f * pitch, np.zeros(floating)], axis=1)
    model = boxes_model(
        np.concatenate([lo, spine_lo, float_lo]), np.concatenate([hi, spine_hi, float_lo + 1.0])
    )
    expected = {
        "contact_edges": layers * rows * nx + layers - 1,
        "proximity_edges": floating,
        "pieces": 1 + floating,
    }
    return model, expected


def median_seconds(fn, runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_file(path: Path, runs: int) -> None:
    model = split(load_scene(path))
    samples = sample_components(model)
    graph = contact_graph(model, samples)
    t_s = median_seconds(lambda: sample_components(model), runs)
    t_c = median_seconds(lambda: contact_graph(model, samples), runs)
    print(
        f"{path.name:<24} parts {model.n_components:>5}  samples {samples.n_samples:>7}  "
        f"sampling {t_s * 1000:6.1f} ms  contact {t_c * 1000:6.1f} ms  "
        f"total {(t_s + t_c) * 1000:6.1f} ms  (edges {graph.n_contact} + {graph.n_proximity}, "
        f"pieces {graph.pieces_before_repair})"
    )


def bench_scaling() -> None:
    print("\nsynthetic combs: per-stage seconds, peak traced memory (MiB), peak RSS")
    shapes = {100: (5, 5, 4), 1_000: (10, 10, 10), 10_000: (25, 20, 20)}
    totals = {}
    for target, shape in shapes.items():
        model, expected = comb_model(*shape)
        tracemalloc.start()
        t0 = time.perf_counter()
        samples = sample_components(model)
        t1 = time.perf_counter()
        graph = contact_graph(model, samples)
        t2 = time.perf_counter()
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        ok = (graph.n_contact, graph.n_proximity, graph.pieces_before_repair) == (
            expected["contact_edges"],
            expected["proximity_edges"],
            expected["pieces"],
        )
        totals[target] = t2 - t0
        print(
            f"  {model.n_components:>6} parts  samples {samples.n_samples:>8}  "
            f"sampling {t1 - t0:6.3f}  contact {t2 - t1:6.3f} "
            f"(narrow {graph.info['seconds']['contacts']:.3f}, "
            f"repair {graph.info['seconds']['repair']:.3f})  peak {peak / 2**20:7.1f} MiB  "
            f"rss {_max_rss_mib():7.1f} MiB  edges {graph.n_contact}+{graph.n_proximity} "
            f"{'as expected' if ok else 'UNEXPECTED ' + str(expected)}"
        )
    print(f"  growth 1,000 -> 10,000 parts: {totals[10_000] / totals[1_000]:.1f}x")


def _max_rss_mib() -> float:
    import resource

    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / 1024.0 if sys.platform != "darwin" else rss / 2**20


TABLE_MODELS = (
    "brainstem/BrainStem.glb",
    "quaternius-mech/Leela.glb",
    "quaternius-mech/George.glb",
    "robot-expressive/RobotExpressive.glb",
    "kenney-mini/character-male-a.glb",
    "stained-glass-lamp/StainedGlassLamp.gltf",
)
TABLE_EPSILONS = (0.001, 0.0025, 0.005, 0.01)


def epsilon_table(data: Path) -> None:
    """Pieces / contact / proximity edges per epsilon, and agreement with rigeval.py."""
    sys.path.insert(0, str(data.parent / "tools"))
    import rigeval  # the shared evaluator, beside the data

    print("pieces before repair / contact edges / proximity edges")
    print(f"{'model':<24} {'parts':>5} {'samples':>7} " + "".join(
        f"{e:>14.2%}" for e in TABLE_EPSILONS))  # fmt: skip
    agree = []
    for rel in TABLE_MODELS:
        model = split(load_scene(data / "meshes" / rel))
        samples = sample_components(model)
        cells, ours = [], {}
        for eps in TABLE_EPSILONS:
            g = contact_graph(model, samples, epsilon=eps)
            cells.append(f"{g.pieces_before_repair}/{g.n_contact}/{g.n_proximity}")
            ours[eps] = {tuple(e) for e in g.edges.tolist()}
        name = Path(rel).name
        print(f"{name:<24} {model.n_components:>5} {samples.n_samples:>7} "
              + "".join(f"{c:>14}" for c in cells))  # fmt: skip
        theirs = _rigeval_edges(rigeval, model)
        cells = [(len(ours[e] & theirs), len(ours[e] - theirs), len(theirs - ours[e]))
                 for e in TABLE_EPSILONS]  # fmt: skip
        agree.append((name, len(theirs), cells))
    print(
        "\nagreement with rigeval.py's contact graph (0.5 %, repaired): "
        "both / only ours / only rigeval"
    )
    for name, n, cells in agree:
        print(f"{name:<24} {n:>5} edges " + "".join(f"{f'{a}/{b}/{c}':>14}" for a, b, c in cells))
    print("\nsample density (per squared diagonal): pieces / contact / proximity, ms at 0.5 %")
    for rel in TABLE_MODELS[:4]:
        model = split(load_scene(data / "meshes" / rel))
        for density in (15_000, 30_000, 60_000, 120_000):
            samples = sample_components(model, density=density)
            cells = []
            for eps in TABLE_EPSILONS:
                g = contact_graph(model, samples, epsilon=eps)
                cells.append(f"{g.pieces_before_repair}/{g.n_contact}/{g.n_proximity}")
            sec = median_seconds(lambda m=model, s=samples: contact_graph(m, s), 3)
            print(f"{Path(rel).name:<24} {density:>7} {samples.n_samples:>7} "
                  + "".join(f"{c:>14}" for c in cells) + f"{sec * 1000:>8.0f}")  # fmt: skip


def _rigeval_edges(rigeval, model: Model) -> set[tuple[int, int]]:
    """rigeval.py's contact edges, renumbered to our component ids."""
    from scipy.spatial import cKDTree

    sc = model.scene
    joint = np.array(["j"] * sc.points.shape[0], dtype=object)
    rig = types.SimpleNamespace(meshes=[{"rest": sc.points, "tris": sc.triangles, "joint": joint}])
    soup = rigeval.split_parts(rig)
    edges, _ = rigeval.contact_edges(soup)
    # rigeval numbers parts differently: match them by vertex centroid.
    n, p = model.n_components, sc.points.shape[0]
    key = np.unique(model.tri_component[:, None] * p + sc.triangles)
    comp, vert = key // p, key % p
    cnt = np.bincount(comp, minlength=n)
    ours = np.stack([np.bincount(comp, sc.points[vert, k], n) for k in range(3)], axis=1)
    _, match = cKDTree(ours / cnt[:, None]).query([q["centroid"] for q in soup["parts"]])
    return {tuple(sorted((int(match[a]), int(match[b])))) for a, b in edges}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    from benchdata import default_data_dir  # here: tests import this module by path

    default = str(default_data_dir())
    ap.add_argument("--data", default=default)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--table", action="store_true", help="print the epsilon table instead")
    args = ap.parse_args()
    data = Path(args.data)
    if args.table:
        epsilon_table(data)
        return 0
    for rel in ("brainstem/BrainStem.glb", "stained-glass-lamp/StainedGlassLamp.gltf"):
        bench_file(data / "meshes" / rel, args.runs)
    bench_scaling()
    return 0


if __name__ == "__main__":
    sys.exit(main())
