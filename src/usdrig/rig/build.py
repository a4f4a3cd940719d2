"""The rigging pipeline, in the order of the method.

components -> samples -> contact graph -> clusters (high and low resolution)
-> joint tree -> rigid skin. One function, :func:`rig_model`, runs the stages
and returns a :class:`~usdrig.rig.Rig`; each stage lives in its own module.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import shortest_path

from usdrig import tolerances
from usdrig.core.names import unique_identifiers
from usdrig.errors import InputError
from usdrig.rig.clustering import (
    Clustering,
    ClusterInput,
    Criteria,
    carries_to_ground,
    collapse,
)
from usdrig.rig.components import Model
from usdrig.rig.contact import ContactGraph, contact_graph
from usdrig.rig.elbows import find_elbows
from usdrig.rig.limbs import find_limbs
from usdrig.rig.narrowing import lateral_limbs, mirrored_groups
from usdrig.rig.rigged import Rig, ground_reach, grounded_joints, hips_pivot, joint_depths
from usdrig.rig.sampling import Samples, sample_components
from usdrig.rig.symmetry import CENTRE, sides_twins_and_plane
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
    # Keep a limb apart from the piece of trunk it narrows out of (usdrig.rig.narrowing).
    narrowing: bool = True
    # Split the legs and arms a one-piece body holds out of its part (usdrig.rig.limbs).
    limbs: bool = True
    # Cut one-part arms at the elbow, rigging twice (usdrig.rig.elbows).
    elbows: bool = True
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


def cluster_input(
    graph: ContactGraph, samples: Samples, diagonal: float, up: int | None = None
) -> ClusterInput:
    """The clustering's view of a contact graph; with *up* (the up axis' index)
    which components reach the ground (within ``MAPPING_GROUND_REACH`` of the
    height of the lowest sample)."""
    counts = np.diff(samples.start)
    grounded = None
    if up is not None and samples.points.shape[0]:
        y = samples.points[:, up]
        low = np.full(samples.area.shape[0], np.inf)
        np.minimum.at(low, samples.component, y)
        grounded = low <= ground_reach(y)
    return ClusterInput(
        centres=samples.centroid,
        areas=samples.area,
        samples=counts,
        edges=graph.edges,
        touch=graph.touch.astype(np.float64),
        diagonal=diagonal,
        grounded=grounded,
        touching=graph.touching,
    )


def _cut_pairs(labels: np.ndarray, cut_apart: np.ndarray | None) -> list[tuple[int, int]]:
    """(cluster of the rest, cluster of a piece cut out) of every cut of a part
    (codes 2g and 2g + 1 of *cut_apart*, one column per set of cuts). A part may
    lose several pieces (a torso its two arms and its head): each cluster they
    fell into pairs with the rest."""
    if cut_apart is None:
        return []
    out: list[tuple[int, int]] = []
    for col in cut_apart.reshape(labels.shape[0], -1).T:
        for g in np.unique(col[col >= 0] // 2).tolist():
            rest = np.unique(labels[col == 2 * g])
            if rest.size == 1:
                pieces = np.unique(labels[col == 2 * g + 1]).tolist()
                out += [(int(rest[0]), int(p)) for p in pieces if p != rest[0]]
    return out


def _apart_columns(*codes: np.ndarray | None) -> np.ndarray | None:
    """The collapse's apart groups from several sets, one column each (None if none).

    Each set numbers its groups from 0 (codes 2g and 2g + 1); the collapse reads
    a group by its number whatever the column, so each set's numbers follow the
    previous sets' (two sets' group 0 would otherwise be one group)."""
    cols: list[np.ndarray] = []
    used = 0
    for c in codes:
        if c is None:
            continue
        for col in c.reshape(c.shape[0], -1).T:
            cols.append(np.where(col >= 0, col + 2 * used, -1))
            used += int(col.max()) // 2 + 1 if (col >= 0).any() else 0
    return None if not cols else cols[0] if len(cols) == 1 else np.column_stack(cols)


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
    limbs = None
    if opts.symmetry and opts.limbs:
        # Legs and arms inside one part become parts of their own, sampled
        # again (usdrig.rig.limbs); the collapse keeps them apart from the rest.
        t0 = time.perf_counter()
        limbs = find_limbs(model, samples)
        if limbs is not None:
            model = limbs.model
            samples = sample_components(
                model, budget=opts.sample_budget, min_per_component=opts.min_samples, seed=opts.seed
            )
        t["limbs"] = time.perf_counter() - t0
    limb_info = [] if limbs is None else [(int(c), k, int(n)) for c, k, n in limbs.limbs]
    cut_apart = None if limbs is None else limbs.apart
    res = _rig_parts(model, samples, opts, cut_apart, limb_info, t)
    if opts.symmetry and opts.elbows:
        # One-part arms bend at the elbow (usdrig.rig.elbows): the cut needs the
        # rig's limbs, so the model is rigged again with the forearms apart.
        t0 = time.perf_counter()
        elbows = find_elbows(res.rig, res.samples, res.graph)
        if elbows is not None:
            model = elbows.model
            samples = sample_components(
                model, budget=opts.sample_budget, min_per_component=opts.min_samples, seed=opts.seed
            )
            input_of = np.arange(elbows.source.shape[0]) if limbs is None else limbs.source
            limb_info = [(c, k, int(elbows.rest[n])) for c, k, n in limb_info]
            limb_info += [(int(input_of[a]), "forearm", f) for a, f in elbows.arms]
            cut_apart = _apart_columns(
                None if cut_apart is None else cut_apart[elbows.source], elbows.apart
            )
        t["elbows"] = time.perf_counter() - t0
        if elbows is not None:
            res = _rig_parts(model, samples, opts, cut_apart, limb_info, t)
    return res


def _rig_parts(
    model: Model,
    samples: Samples,
    opts: RigOptions,
    cut_apart: np.ndarray | None,
    limb_info: list[tuple[int, str, int]],
    t: dict,
) -> RigResult:
    """The contact graph, clustering, tree and skin of *model*: :func:`rig_model`
    after its cuts. *cut_apart*: (C,) or (C, K) collapse apart codes of the parts
    cut out of one part (odd: the piece cut out), None without cuts; stage
    seconds are added to *t*."""
    c = model.n_components
    lo, hi = model.scene.bbox
    diagonal = float(np.linalg.norm(hi - lo)) or 1.0
    up = 2 if model.scene.up_axis == "Z" else 1
    height = float(hi[up] - lo[up]) or diagonal
    t0 = time.perf_counter()
    graph = contact_graph(model, samples, epsilon=opts.epsilon)
    t["contact_graph"] = t.get("contact_graph", 0.0) + time.perf_counter() - t0
    t0 = time.perf_counter()
    inp = cluster_input(graph, samples, diagonal, up)
    preset = model.scene.prims.groups[model.component_prim] if opts.prim_groups else None
    if preset is not None and cut_apart is not None:
        # a limb cut out of its part leaves the part's rigid group: the
        # group's merges come before the apart groups are checked
        cut = cut_apart.reshape(c, -1)
        preset = np.where(((cut >= 0) & (cut % 2 == 1)).any(axis=1), -1, preset)
    side = None
    apart = None
    twins = None
    limb_apart = cut_apart
    if opts.symmetry:
        side, twins, axis, mid = sides_twins_and_plane(samples.centroid, samples.area, diagonal)
        inp = replace(inp, part_sides=side)
    high = None
    if opts.symmetry and opts.narrowing:
        # Where a piece of the trunk narrows into a limb, the two never share a
        # joint: the collapse runs again with them apart (usdrig.rig.narrowing).
        # The narrowing reads the plain greedy collapse: where the contact
        # graph cannot cut a limb from its trunk, they show as one cluster.
        high = collapse(inp, opts.high, preset=preset, sides=side, apart=limb_apart)
        apart = lateral_limbs(
            high.labels,
            samples.points,
            samples.component,
            samples.centroid,
            samples.area,
            axis,
            mid,
            height,
            preset,
        )
        if apart is not None and twins is not None:
            apart = mirrored_groups(apart, twins)
    both = _apart_columns(apart, limb_apart)
    if high is None or both is not None or (twins is not None and (twins >= 0).any()):
        # Again with the limbs apart from their trunk pieces, and with mirror
        # twins collapsing together (usdrig.rig.clustering.collapse's twins).
        high = collapse(inp, opts.high, preset=preset, sides=side, apart=both, twins=twins)
    low = collapse(inp, opts.low, start=high, apart=both, twins=twins)
    t["clustering"] = t.get("clustering", 0.0) + time.perf_counter() - t0
    t0 = time.perf_counter()
    weight = np.maximum(graph.touch.sum(axis=1).astype(np.float64), 1.0)
    central = None
    masks = None
    legs = None
    if side is not None:
        masks = np.zeros(high.n_clusters, np.int64)
        np.bitwise_or.at(masks, high.labels, side)
        central = masks == CENTRE
        if inp.grounded is not None:
            carries = carries_to_ground(inp.grounded.astype(bool), side, graph.edges)
            legs = np.bincount(high.labels, carries, high.n_clusters) > 0
    tree = build_tree(
        high.labels,
        high.n_clusters,
        graph.edges,
        graph.meet,
        weight,
        samples.centroid,
        samples.area,
        central,
        masks,
        _cut_pairs(high.labels, cut_apart),
        legs,
        (samples.points, samples.component),
        up,
        graph.epsilon_abs,
        twins,
    )
    # Joint k is cluster tree.order[k]; every component follows its cluster's joint.
    joint_of_cluster = np.empty(high.n_clusters, np.int64)
    joint_of_cluster[tree.order] = np.arange(high.n_clusters)
    component_joint = joint_of_cluster[high.labels]
    names = joint_names(model, component_joint, tree.parents, samples.area)
    # The components on the trunk's side of a narrowing: the joints holding them
    # are pieces of the trunk (half a chest an arm leaves), which the mapping
    # keeps on the mirror plane. Components, not joint names: re-rooting renames.
    trunk_pieces: list[int] = []
    if apart is not None:
        trunk_pieces = np.flatnonzero((apart >= 0) & (apart % 2 == 0)).tolist()
    t["tree"] = t.get("tree", 0.0) + time.perf_counter() - t0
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
            "trunk_components": trunk_pieces,
            "limbs": [list(x) for x in limb_info],
        },
    )
    root = hips_root(rig, samples.area)
    if root != 0:
        rig = reroot(rig, root, samples.area, samples.centroid)
    else:
        rig = with_hips_pivot(rig)
    return RigResult(rig, samples, graph, high, low, t)


def with_hips_pivot(rig: Rig) -> Rig:
    """*rig* with its root's pivot where its legs meet it, if it stands on two or more
    (:func:`usdrig.rig.rigged.hips_pivot`)."""
    hips = hips_pivot(rig)
    if hips is None:
        return rig
    pivots = rig.joint_positions.copy()
    pivots[0] = hips
    return replace(rig, joint_positions=pivots)


def hips_root(rig: Rig, areas: np.ndarray) -> int:
    """The joint to root the rig at: where the paths between its grounded joints meet.

    The tree comes rooted at the contact-graph node of highest betweenness (the
    paper's choice), which on a toy with a big many-part head is the head, and
    an artist roots a skeleton at its hips. The joints whose parts reach the
    ground (within ``MAPPING_GROUND_REACH`` of the height: feet, wheels, a base)
    are joined by the smallest subtree holding them all (a biped's path from
    foot to foot); its centre (the joint whose farthest grounded joint is the
    fewest joints away: a biped's hips, a car's body) is the root. Ties:
    larger area, lower index. With no grounded joint, the root stays.
    """
    k = rig.n_joints
    grounded = np.flatnonzero(grounded_joints(rig))
    if k < 2 or grounded.size == 0:
        return 0
    candidates = joining_subtree(rig.joint_parents, grounded)
    child = np.flatnonzero(rig.joint_parents >= 0)
    tree = coo_matrix(
        (np.ones(child.size), (child, rig.joint_parents[child])), shape=(k, k)
    ).tocsr()
    hops = shortest_path(tree, directed=False, unweighted=True, indices=candidates)
    farthest = hops[:, grounded].max(axis=1)
    area = np.bincount(rig.component_joint, weights=areas, minlength=k)
    order = np.lexsort((candidates, -area[candidates], farthest))
    return int(candidates[order[0]])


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


def joining_subtree(parents: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """The joints of the smallest subtree of the joint tree that holds every joint of *nodes*."""
    depth = joint_depths(parents)
    keep = set(int(n) for n in nodes)
    first = int(nodes[0])
    for n in nodes[1:].tolist():
        a, b = first, int(n)
        while a != b:  # walk both up to their common ancestor, keeping the path
            if depth[a] >= depth[b]:
                a = int(parents[a])
                keep.add(a)
            else:
                b = int(parents[b])
                keep.add(b)
    # In a tree, the paths from one node of the set to all the others make up
    # the smallest subtree that holds the set.
    return np.array(sorted(keep), np.int64)


def reroot(rig: Rig, new_root: int, areas: np.ndarray, centroids: np.ndarray) -> Rig:
    """The same rig with its tree rooted at joint *new_root*.

    Joints are renumbered parents first (breadth first, children in old index
    order) and renamed (:func:`usdrig.rig.build.joint_names`). A joint's pivot is
    where it meets its parent, so along the path from the old root to the new
    one each joint takes the pivot of the joint that was its child (their
    meeting point); the new root's pivot is where its legs meet it
    (:func:`usdrig.rig.rigged.hips_pivot`), else its parts' area-weighted centroid.
    """
    k = rig.n_joints
    if new_root == 0:
        return rig
    nbrs: list[list[int]] = [[] for _ in range(k)]
    for j, p in enumerate(rig.joint_parents.tolist()):
        if p >= 0:
            nbrs[j].append(p)
            nbrs[p].append(j)
    order, parent_old = [new_root], {new_root: -1}
    for j in order:
        for n in sorted(nbrs[j]):
            if n not in parent_old:
                parent_old[n] = j
                order.append(n)
    new_index = np.empty(k, np.int64)
    new_index[order] = np.arange(k)
    parents = np.array(
        [new_index[parent_old[j]] if parent_old[j] >= 0 else -1 for j in order], np.int64
    )
    pivots = rig.joint_positions.copy()
    # Walk up from the new root to the old one: each joint on the path takes
    # its old child's pivot (the meeting point of the two).
    path = [new_root]
    while rig.joint_parents[path[-1]] >= 0:
        path.append(int(rig.joint_parents[path[-1]]))
    for child, above in zip(path[:-1], path[1:], strict=True):
        pivots[above] = rig.joint_positions[child]
    sel = rig.component_joint == new_root
    w = areas[sel]
    pivots[new_root] = (centroids[sel] * w[:, None]).sum(axis=0) / max(float(w.sum()), 1e-300)
    component_joint = new_index[rig.component_joint]
    names = joint_names(rig.model, component_joint, parents, areas)
    out = Rig(
        model=rig.model,
        joint_names=tuple(names),
        joint_parents=parents,
        joint_positions=pivots[order],
        component_joint=component_joint,
        warnings=rig.warnings,
        info={**rig.info, "rerooted_at": rig.joint_names[new_root]},
    )
    return with_hips_pivot(out)
