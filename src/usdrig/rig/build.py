"""The rigging pipeline, in the order of the method.

components -> samples -> contact graph -> clusters (high and low resolution)
-> joint tree -> rigid skin. One function, :func:`rig_model`, runs the stages
and returns a :class:`~usdrig.rig.Rig`; each stage lives in its own module.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from usdrig import tolerances
from usdrig.core.names import unique_identifiers
from usdrig.errors import InputError
from usdrig.rig.clustering import Clustering, ClusterInput, Criteria, collapse
from usdrig.rig.components import Model
from usdrig.rig.contact import ContactGraph, contact_graph
from usdrig.rig.rigged import Rig, hips_pivot
from usdrig.rig.sampling import Samples, sample_components
from usdrig.rig.symmetry import sides
from usdrig.rig.tree import build_tree

# The readings of the paper's collapse criteria that usdrig uses; docs/rigging.md
# gives the readings measured against the artist rigs and why these won.
HIGH_RESOLUTION = Criteria(
    branch="both",
    branch_on_plane=False,
    nested=tolerances.NESTED_FRACTION,
    leaf_ratio=tolerances.LEAF_RATIO,
    satellite=tolerances.SATELLITE_RATIO,
    cycle=False,
    attach=tolerances.ATTACH_FRACTION,
)
LOW_RESOLUTION = Criteria(
    branch="both",
    cycle=True,
    min_area=tolerances.LOW_RES_MIN_AREA,
    min_length=tolerances.LOW_RES_MIN_LENGTH,
    attach=tolerances.ATTACH_FRACTION,
)


@dataclass(frozen=True)
class RigOptions:
    epsilon: float = tolerances.CONTACT_EPSILON  # contact distance, fraction of the diagonal
    sample_budget: int = tolerances.SAMPLE_BUDGET
    min_samples: int = tolerances.SAMPLE_MIN_PER_COMPONENT
    high: Criteria = HIGH_RESOLUTION
    low: Criteria = LOW_RESOLUTION
    # Keep the parts of one rigid group of the file (an unskinned glTF mesh
    # node or USD Mesh: one transform moves them) on one joint.
    prim_groups: bool = True
    # Keep mirrored parts apart from the centre and from each other (usdrig.rig.symmetry).
    symmetry: bool = True
    seed: int = 0


@dataclass(frozen=True)
class RigResult:
    """A rig and everything the stages made on the way (for mapping and reports)."""

    rig: Rig
    samples: Samples
    graph: ContactGraph
    high: Clustering
    low: Clustering
    timings: dict = field(default_factory=dict)


def cluster_input(graph: ContactGraph, samples: Samples, diagonal: float) -> ClusterInput:
    """The clustering's view of a contact graph."""
    counts = np.diff(samples.start)
    return ClusterInput(
        centres=samples.centroid,
        areas=samples.area,
        samples=counts,
        edges=graph.edges,
        touch=graph.touch.astype(np.float64),
        diagonal=diagonal,
    )


def rig_model(model: Model, options: RigOptions | None = None) -> RigResult:
    """Rig a multi-component model: a joint per high-resolution cluster, rigid skin.

    Raises
    ------
    InputError
        If the model has fewer than two components: the method rigs models made
        of several rigid parts and has nothing to articulate in a single shell.
    """
    opts = options or RigOptions()
    c = model.n_components
    if c < 2:
        raise InputError(
            f"found {c} component{'s' if c != 1 else ''} "
            f"({model.mode} mode); usdrig rigs models made of several separate rigid "
            "parts and a single shell has no parts to articulate",
            file=model.scene.file,
            hint="try --components prims if the parts are separate meshes, or use a "
            "skinning tool for one-piece characters",
        )
    t = {}
    t0 = time.perf_counter()
    samples = sample_components(
        model, budget=opts.sample_budget, min_per_component=opts.min_samples, seed=opts.seed
    )
    t["sampling"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    graph = contact_graph(model, samples, epsilon=opts.epsilon)
    t["contact_graph"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    lo, hi = model.scene.bbox
    diagonal = float(np.linalg.norm(hi - lo)) or 1.0
    inp = cluster_input(graph, samples, diagonal)
    preset = model.scene.prims.groups[model.component_prim] if opts.prim_groups else None
    side = None
    if opts.symmetry:
        side, _axis = sides(samples.centroid, samples.area, diagonal)
    high = collapse(inp, opts.high, preset=preset, sides=side)
    low = collapse(inp, opts.low, start=high)
    t["clustering"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    weight = np.maximum(graph.touch.sum(axis=1).astype(np.float64), 1.0)
    tree = build_tree(
        high.labels,
        high.n_clusters,
        graph.edges,
        graph.meet,
        weight,
        samples.centroid,
        samples.area,
    )
    # Joint k is cluster tree.order[k]; every component follows its cluster's joint.
    joint_of_cluster = np.empty(high.n_clusters, np.int64)
    joint_of_cluster[tree.order] = np.arange(high.n_clusters)
    component_joint = joint_of_cluster[high.labels]
    names = joint_names(model, component_joint, tree.parents, samples.area)
    t["tree"] = time.perf_counter() - t0
    rig = Rig(
        model=model,
        joint_names=tuple(names),
        joint_parents=tree.parents,
        joint_positions=tree.pivots,
        component_joint=component_joint,
        warnings=graph.warnings,
        info={
            "components": c,
            "joints": high.n_clusters,
            "low_resolution_clusters": low.n_clusters,
            "contact_edges": int((graph.kind == 0).sum()),
            "proximity_edges": int((graph.kind == 1).sum()),
            "pieces_before_repair": graph.pieces_before_repair,
            "epsilon": opts.epsilon,
            "root_component": tree.root_node,
        },
    )
    hips = hips_pivot(rig)
    if hips is not None:
        pivots = rig.joint_positions.copy()
        pivots[0] = hips
        rig = replace(rig, joint_positions=pivots)
    return RigResult(rig, samples, graph, high, low, t)


def joint_names(
    model: Model, component_joint: np.ndarray, parents: np.ndarray, areas: np.ndarray
) -> list[str]:
    """Readable, unique joint names: the source prim name of each joint's largest part.

    The root is ``root``; names repeat a prim name (BrainStem is one mesh) with
    a numeric suffix.
    """
    k = parents.shape[0]
    best = np.zeros(k, np.int64)
    best_area = np.full(k, -1.0)
    for comp in np.argsort(-areas, kind="stable"):
        j = component_joint[comp]
        if best_area[j] < 0:
            best[j], best_area[j] = comp, areas[comp]
    sources = model.component_source
    raw = ["root" if parents[j] < 0 else _short_name(sources[best[j]]) for j in range(k)]
    return unique_identifiers(raw)


def _short_name(path: str) -> str:
    """``nodes[3]:arm-left/primitives[0]`` -> ``arm_left``; ``/Robot/geo/wheel`` -> ``wheel``."""
    if path.startswith("nodes["):
        head = path.split("/", 1)[0]
        return head.split(":", 1)[1] if ":" in head else head.replace("[", "").replace("]", "")
    return path.rstrip("/").rsplit("/", 1)[-1] or "joint"
