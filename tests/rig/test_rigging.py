"""The rigging pipeline (``usdrig.rig.build.rig_model``): structure that holds for any criteria.

The collapse criteria decide how many joints a model gets; these tests check
what every sensible choice must keep: every joint moves a part, the joint
tree follows the contact graph, clusters are unions of whole components,
pivots sit where parts meet, the same input gives the same rig, and a single
shell is refused with a reason.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from conftest import CHARACTERS, load_benchmark
from usdrig.demo import write_demo_inputs
from usdrig.errors import InputError
from usdrig.io import load_scene
from usdrig.rig.build import RigOptions, RigResult, rig_model
from usdrig.rig.clustering import Criteria
from usdrig.rig.components import Model, split
from usdrig.rig.contact import contact_graph
from usdrig.rig.sampling import sample_components

bench = load_benchmark("bench_contact")

# Nothing collapses: every component is its own joint, whatever the defaults are.
NO_COLLAPSE = replace(
    RigOptions(), high=Criteria(branch="", cycle=False, attach=0.0), prim_groups=False
)

# ...and no arm is cut at its elbow (usdrig.rig.elbows).
STRAIGHT_ARMS = replace(NO_COLLAPSE, elbows=False)

TRACTOR = "usd-mini-car-kit/assets/vehicles/tractor/asset/tractorFullAsset.usda"
# (id, path under meshes/, component mode)
SHARED = (
    ("Leela", "quaternius-mech/Leela.glb", "islands"),
    ("kenney-platformer", "kenney-platformer/character.glb", "islands"),
    ("kenney-mini", "kenney-mini/character-male-a.glb", "islands"),
    ("RobotExpressive", "robot-expressive/RobotExpressive.glb", "islands"),
    ("BrainStem", "brainstem/BrainStem.glb", "islands"),
    ("tractor-prims", TRACTOR, "prims"),
)


def boxes(lo, hi) -> Model:
    return bench.boxes_model(np.asarray(lo, float), np.asarray(hi, float))


def demo_model(tmp_path: Path) -> Model:
    robot, _ = write_demo_inputs(tmp_path)
    return split(load_scene(robot))


# -- refusal ------------------------------------------------------------------------------


def test_a_single_component_is_refused_with_the_reason() -> None:
    with pytest.raises(InputError) as exc:
        rig_model(boxes([[0, 0, 0]], [[1, 1, 1]]))
    msg = exc.value.one_line()
    assert exc.value.exit_code == 2
    assert "found 1 component" in msg and "several" in msg
    assert "<boxes>" in msg  # names the file
    assert "\n" not in msg


# -- pivots -------------------------------------------------------------------------------


def test_child_pivot_lies_on_the_shared_face() -> None:
    # A unit cube and a smaller box on its +x face; the shared patch is
    # x = 1, y and z in [0.2, 0.8].
    model = boxes([[0, 0, 0], [1, 0.2, 0.2]], [[1, 1, 1], [2, 0.8, 0.8]])
    res = rig_model(model, NO_COLLAPSE)
    rig = res.rig
    assert rig.n_joints == 2
    (child,) = np.flatnonzero(rig.joint_parents >= 0)
    pivot = rig.joint_positions[child]
    eps = res.graph.epsilon_abs
    assert abs(pivot[0] - 1.0) <= eps
    assert np.all((pivot[1:] >= 0.2 - eps) & (pivot[1:] <= 0.8 + eps))
    # Not at either box's centre.
    for centre in ([0.5, 0.5, 0.5], [1.5, 0.5, 0.5]):
        assert np.linalg.norm(pivot - centre) > 0.4


def test_pivots_of_a_chain_lie_on_the_faces_between_neighbours() -> None:
    n = 5
    lo = np.c_[np.arange(n), np.zeros(n), np.zeros(n)].astype(float)
    res = rig_model(boxes(lo, lo + 1), NO_COLLAPSE)
    rig = res.rig
    assert rig.n_joints == n
    box_of_joint = np.empty(n, np.int64)
    box_of_joint[rig.component_joint] = np.arange(n)  # components are the boxes, in order
    for k in np.flatnonzero(rig.joint_parents >= 0):
        a, b = box_of_joint[k], box_of_joint[rig.joint_parents[k]]
        assert abs(a - b) == 1  # a joint's parent is a box it touches
        face = max(a, b)  # boxes a and b meet at x = max(a, b)
        assert rig.joint_positions[k] == pytest.approx([face, 0.5, 0.5], abs=0.05)
        assert abs(rig.joint_positions[k, 0] - face) <= res.graph.epsilon_abs


def test_the_root_pivots_where_its_legs_meet_it() -> None:
    """A body on two legs, a head on top: the root (the body) pivots between the
    legs' pivots, where an artist puts the hips, not at its centroid."""
    lo = [[0, 2, 0], [0.1, 0, 0.2], [1.3, 0, 0.2], [0.5, 4, 0.2]]
    hi = [[2, 4, 1], [0.7, 2, 0.8], [1.9, 2, 0.8], [1.5, 5, 0.8]]
    rig = rig_model(boxes(lo, hi), NO_COLLAPSE).rig
    assert int(rig.component_joint[0]) == 0  # the body is the root
    legs = [int(rig.component_joint[1]), int(rig.component_joint[2])]
    np.testing.assert_allclose(rig.joint_positions[0], rig.joint_positions[legs].mean(axis=0))
    assert rig.joint_positions[0] == pytest.approx([1.0, 2.0, 0.5], abs=0.05)
    # A body that stands on the ground itself keeps its centroid.
    lo[0][1], hi[0][1] = 0.0, 4.0
    lo[3][1], hi[3][1] = 4.0, 5.0
    lo[1][0], hi[1][0] = -0.6, 0.0  # the legs beside it, touching its sides
    lo[2][0], hi[2][0] = 2.0, 2.6
    rig = rig_model(boxes(lo, hi), NO_COLLAPSE).rig
    assert rig.joint_positions[0][1] > 1.0


# -- structure on every kind of model -----------------------------------------------------


RIGGED = (*SHARED, ("demo-robot", None, "islands"), ("comb", None, "prims"))


@pytest.fixture(scope="module", params=RIGGED, ids=[r[0] for r in RIGGED])
def rigged(request, tmp_path_factory) -> tuple[Model, RigResult]:
    name, rel, mode = request.param
    if name == "demo-robot":
        model = demo_model(tmp_path_factory.mktemp("demo"))
    elif name == "comb":
        model, _ = bench.comb_model(5, 4, 3, floating=2)
    else:
        data = request.getfixturevalue("shared_data") / "meshes"
        model = split(load_scene(data / rel), mode)
    return model, rig_model(model)


def test_every_joint_moves_at_least_one_component(rigged) -> None:
    model, res = rigged
    rig = res.rig
    assert 1 <= rig.n_joints <= model.n_components
    per_joint = np.bincount(rig.component_joint, minlength=rig.n_joints)
    assert per_joint.shape == (rig.n_joints,) and np.all(per_joint > 0)
    assert len(set(rig.joint_names)) == rig.n_joints
    assert rig.joint_names[0] == "root" and rig.joint_parents[0] == -1


def test_joints_are_the_high_resolution_clusters(rigged) -> None:
    _, res = rigged
    rig, high, low = res.rig, res.high, res.low
    assert high.n_clusters == rig.n_joints
    # One joint per cluster and one cluster per joint.
    pairs = np.unique(np.c_[high.labels, rig.component_joint], axis=0)
    assert pairs.shape[0] == rig.n_joints
    # The low resolution continues from the high: its clusters are unions of them.
    low_of_high = np.unique(np.c_[high.labels, low.labels], axis=0)
    assert low_of_high.shape[0] == high.n_clusters
    assert low.n_clusters <= high.n_clusters


def test_the_joint_tree_follows_the_contact_graph(rigged) -> None:
    model, res = rigged
    rig, g = res.rig, res.graph
    assert nx.is_connected(g.to_networkx())
    ja, jb = rig.component_joint[g.edges[:, 0]], rig.component_joint[g.edges[:, 1]]
    linked = {(int(min(a, b)), int(max(a, b))) for a, b in zip(ja, jb, strict=True) if a != b}
    for k in np.flatnonzero(rig.joint_parents >= 0):
        p = int(rig.joint_parents[k])
        assert (min(p, int(k)), max(p, int(k))) in linked, rig.joint_names[k]
    # The root holds the component the tree was first rooted at (the highest
    # betweenness), or the tree was rooted again where its grounded joints meet.
    assert rig.component_joint[rig.info["root_component"]] == 0 or "rerooted_at" in rig.info


def test_a_rig_is_rooted_between_its_feet(tmp_path: Path) -> None:
    """A body on two legs, a head of many parts on top (the betweenness centre):
    the rig is rooted at the body, where the legs meet, its pivot between them."""
    lo = [[0, 2, 0], [0.1, 0, 0.2], [1.3, 0, 0.2], [0.5, 4, 0.2], [0.2, 5, 0.2], [1.2, 5, 0.2]]
    hi = [[2, 4, 1], [0.7, 2, 0.8], [1.9, 2, 0.8], [1.5, 5, 0.8], [0.8, 6, 0.8], [1.8, 6, 0.8]]
    lo += [[0.0, 5.2, 0.2], [1.8, 5.2, 0.2]]  # ears on the head's sides
    hi += [[0.2, 5.8, 0.8], [2.0, 5.8, 0.8]]
    rig = rig_model(boxes(lo, hi), NO_COLLAPSE).rig
    assert int(rig.component_joint[0]) == 0, rig.info  # the body is the root
    legs = [int(rig.component_joint[1]), int(rig.component_joint[2])]
    np.testing.assert_allclose(rig.joint_positions[0], rig.joint_positions[legs].mean(axis=0))


def test_pivots_are_finite_and_near_the_model(rigged) -> None:
    model, res = rigged
    pos = res.rig.joint_positions
    lo, hi = model.scene.bbox
    eps = res.graph.epsilon_abs
    assert np.isfinite(pos).all()
    assert np.all(pos >= lo - eps) and np.all(pos <= hi + eps)


def test_parts_of_one_rigid_group_share_a_joint(rigged) -> None:
    model, res = rigged
    group = model.scene.prims.groups[model.component_prim]
    cj = res.rig.component_joint
    for g in np.unique(group[group >= 0]):
        assert np.unique(cj[group == g]).size == 1, f"rigid group {g} split across joints"


def test_info_and_timings(rigged) -> None:
    model, res = rigged
    info = res.rig.info
    assert info["components"] == model.n_components
    assert info["joints"] == res.rig.n_joints
    assert info["contact_edges"] == res.graph.n_contact
    assert info["proximity_edges"] == res.graph.n_proximity
    assert info["pieces_before_repair"] == res.graph.pieces_before_repair
    assert set(res.timings) == {
        "sampling",
        "limbs",
        "contact_graph",
        "clustering",
        "tree",
        "elbows",
    }
    assert all(v >= 0 for v in res.timings.values())
    json.dumps(info)  # JSON-able, for reports


def test_clusters_are_connected_without_file_groups(shared_data: Path) -> None:
    # Edge collapse merges along edges only: each cluster is a connected part
    # of the contact graph (file groups may join parts that do not touch).
    model = split(load_scene(shared_data / "meshes" / "brainstem" / "BrainStem.glb"))
    res = rig_model(model, replace(RigOptions(), prim_groups=False))
    h = res.graph.to_networkx()
    cj = res.rig.component_joint
    for j in range(res.rig.n_joints):
        members = np.flatnonzero(cj == j).tolist()
        assert nx.is_connected(h.subgraph(members)), res.rig.joint_names[j]


# -- determinism --------------------------------------------------------------------------


def _same_rig(a: RigResult, b: RigResult) -> None:
    assert a.rig.joint_names == b.rig.joint_names
    assert np.array_equal(a.rig.joint_parents, b.rig.joint_parents)
    assert np.array_equal(a.rig.joint_positions, b.rig.joint_positions)
    assert np.array_equal(a.rig.component_joint, b.rig.component_joint)


def test_rig_model_is_deterministic(shared_data: Path) -> None:
    path = shared_data / "meshes" / "brainstem" / "BrainStem.glb"
    a = rig_model(split(load_scene(path)))
    b = rig_model(split(load_scene(path)))  # read again: nothing shared between the runs
    assert a.rig.n_joints > 1
    _same_rig(a, b)


def test_rig_model_is_deterministic_on_the_demo_robot(tmp_path: Path) -> None:
    model = demo_model(tmp_path)
    _same_rig(rig_model(model), rig_model(model))


# -- contact graph on every multi-part shared model ---------------------------------------


def _multi_part_models() -> list[tuple[str, str]]:
    from conftest import shared_data_dir

    manifest = shared_data_dir() / "meshes" / "manifest.json"
    if not manifest.is_file():
        return [("no-shared-data", "")]  # the shared_data fixture skips (or fails in CI)
    entries = json.loads(manifest.read_text())["models"]
    return [(Path(e["file"]).name, e["file"]) for e in entries if e["parts"] > 1]


@pytest.mark.parametrize(("name", "rel"), _multi_part_models())
def test_contact_graph_is_connected_after_repair(shared_data: Path, name: str, rel: str) -> None:
    model = split(load_scene(shared_data / rel))
    assert model.n_components > 1
    g = contact_graph(model, sample_components(model))
    assert g.n_nodes == model.n_components
    assert nx.is_connected(g.to_networkx()), f"{name}: not connected after repair"
    # Repair adds at least one edge per extra piece, and only where there were pieces.
    assert g.n_proximity >= g.pieces_before_repair - 1
    assert (g.n_proximity == 0) == (g.pieces_before_repair == 1)


# -- the head's parts ---------------------------------------------------------------------


# (model, height above which every part is the head's, at least that many parts):
# the Quaternius Soldier's helmet plates and locks of hair sit on its head (a
# part of the mirror plane) and touch each other (they had made four joints);
# Kenney mini female-b's buns and side locks sit on its head, and a band across
# the head touches only them (they had made five joints). Their artists rig one
# head joint.
HEADS = (
    ("quaternius-modular-women/Soldier.glb", 0.85, 20),
    ("kenney-mini/character-female-b.glb", 0.5, 8),
)


@pytest.mark.parametrize("model, above, parts", HEADS, ids=[h[0].split("/")[1] for h in HEADS])
def test_hair_and_helmets_are_one_joint_with_the_head(
    shared_data: Path, model: str, above: float, parts: int
) -> None:
    res = rig_model(split(load_scene(shared_data / "meshes" / model)))
    lo, hi = res.rig.model.scene.bbox
    y = (res.samples.centroid[:, 1] - lo[1]) / (hi[1] - lo[1])
    head = np.flatnonzero(y > above)
    assert head.size >= parts
    assert len(set(res.rig.component_joint[head].tolist())) == 1


# BrainStem and Medieval are left out (see the test's docstring).
TWIN_CHARACTERS = tuple(
    m for m in CHARACTERS if m.split("/")[1] not in ("BrainStem.glb", "Medieval.glb")
)


@pytest.mark.parametrize("model", TWIN_CHARACTERS, ids=[m.split("/")[1] for m in TWIN_CHARACTERS])
def test_mirror_twins_get_mirrored_joints(shared_data: Path, model: str) -> None:
    """For every pair of mirror-twin parts, the twins of the parts sharing one
    twin's joint are the parts sharing the other's (Leela, Enemy_Large_Gun and
    the flying robot had 6, 4 and 9 twin pairs without: greedy collapse order
    and the sampling of twin contacts had decided each side on its own).
    Left out: BrainStem, whose chest halves are split from its arms by two
    narrowings that do not mirror exactly (1 of 146 pairs differs), and
    Medieval, whose left shoulder pad shares a joint with the ponytail, a part
    without a twin."""
    from usdrig.rig.symmetry import mirror_twins, twin_asymmetry

    res = rig_model(split(load_scene(shared_data / "meshes" / model)))
    lo, hi = res.rig.model.scene.bbox
    twins = mirror_twins(res.samples.centroid, res.samples.area, float(np.linalg.norm(hi - lo)))
    pairs, differ = twin_asymmetry(res.rig.component_joint, twins)
    assert differ == 0, (pairs, differ)
    assert pairs >= 3


def test_a_box_character_gets_legs_and_arms_held_at_their_tops(shared_data, tmp_path) -> None:
    """Kenney blocky character-a: six closed boxes pressed face to face. Welded
    across its nodes its legs had been one part; apart, its box arms had joined
    the legs they hang against (the branch criterion) and the legs had hung from
    each other. Now the torso carries two legs, two arms and the head, and the
    main job drives them as the clip's legs, arms and neck. Its box arms, twelve
    triangles each, are not cut at the elbow (the cut had stretched them into
    spikes), and hanging along the torso they pivot at their tops."""
    from usdrig.api import rig

    model = shared_data / "meshes" / "kenney-blocky" / "character-a.glb"
    details = rig_model(split(load_scene(model)))
    r = details.rig
    names = [n.rsplit("/", 1)[-1] for n in r.joint_names]
    parent = {names[k]: names[p] if p >= 0 else None for k, p in enumerate(r.joint_parents)}
    # the glTF node each joint's box came from
    node = {
        names[int(j)]: src.split(":")[1].split("/")[0]
        for j, src in zip(r.component_joint, r.model.component_source, strict=True)
    }
    torso = next(n for n, box in node.items() if box == "torso")
    assert parent[torso] is None  # the root
    for limb in ("leg_left", "leg_right", "arm_left", "arm_right", "head"):
        assert parent[limb] == torso, (limb, parent)
    assert node["leg_left"] == "leg-left" and node["arm_left"] == "arm-left"
    assert "forearm" not in {kind for _c, kind, _n in r.info["limbs"]}
    # every box its own joint
    assert len(set(r.component_joint.tolist())) == r.model.n_components == 6
    for arm in ("arm_left", "arm_right"):
        comp = np.flatnonzero(r.component_joint == names.index(arm))
        box = r.model.scene.points[
            np.unique(r.model.scene.triangles[np.isin(r.model.tri_component, comp)])
        ]
        top = box[:, 1].max()
        assert r.joint_positions[names.index(arm)][1] == pytest.approx(
            top, abs=0.05 * np.ptp(box[:, 1])
        )
    clip = shared_data / "motion" / "clips" / "cmu_12_01_walk.bvh"
    res = rig(model, clip, output=tmp_path / "walk.usdc")
    got = {
        n.rsplit("/", 1)[-1]: s
        for n, s in zip(res.animated.rig.joint_names, res.mapping.source_names, strict=True)
    }
    assert (got["leg_left"], got["leg_right"]) == ("LeftUpLeg", "RightUpLeg"), got
    assert (got["arm_left"], got["arm_right"]) == ("LeftArm", "RightArm"), got


def test_an_arm_pressed_along_a_thigh_hangs_from_the_trunk() -> None:
    # A box torso on legs of three pieces (thigh, shin, foot), each arm
    # hanging beside its thigh and pressed against it along its length: the
    # arm touches the thigh more than the torso it leaves. The thigh reaches
    # no lower than the arm, but its leg carries the body to the ground
    # (usdrig.rig.clustering.carries_to_ground): the arm had merged with the
    # thigh, or carried the whole leg in the tree.
    leg = [
        ([0.05, 0.6, -0.2], [0.45, 1.02, 0.2]),  # thigh
        ([0.07, 0.2, -0.18], [0.43, 0.62, 0.18]),  # shin
        ([0.05, 0.0, -0.2], [0.45, 0.22, 0.4]),  # foot
        ([0.45, 0.35, -0.15], [0.75, 1.15, 0.15]),  # arm, along the thigh
    ]
    lo, hi = [[-0.5, 1.0, -0.3]], [[0.5, 2.0, 0.3]]  # torso
    for a, b in leg:
        lo.append(a)
        hi.append(b)
    for a, b in leg:
        lo.append([-b[0], a[1], a[2]])
        hi.append([-a[0], b[1], b[2]])
    rig = rig_model(boxes(lo, hi)).rig
    parents, cj, model = rig.joint_parents, rig.component_joint, rig.model
    # whatever pieces the arms are cut into (usdrig.rig.elbows), no arm joint
    # is a leg joint's descendant, no leg joint an arm joint's, none both
    tri = model.scene.points[model.scene.triangles].mean(axis=1)
    centre = np.array([tri[model.tri_component == c].mean(0) for c in range(model.n_components)])
    is_arm = np.abs(centre[:, 0]) > 0.46
    is_leg = (np.abs(centre[:, 0]) < 0.46) & (centre[:, 1] < 1.0)
    arm_joints = set(cj[is_arm].tolist())
    leg_joints = set(cj[is_leg].tolist())
    assert not arm_joints & leg_joints

    def ancestors(k: int) -> set[int]:
        out = set()
        while parents[k] >= 0:
            k = int(parents[k])
            out.add(k)
        return out

    for j in arm_joints:
        assert not ancestors(j) & leg_joints
    for j in leg_joints:
        assert not ancestors(j) & arm_joints


def _hanging_arms(shoulders: bool) -> Model:
    """A box figure (Y up, mirror plane x = 0) whose arms hang flush against its
    torso's sides, from the torso's top down to its hips, with (*shoulders*) a
    cube above each arm that both the arm and the torso's side touch."""
    lo = [[-1, 2, -0.5], [0.2, 0, -0.3], [-0.8, 0, -0.3], [-0.6, 5, -0.5]]
    hi = [[1, 5, 0.5], [0.8, 2, 0.3], [-0.2, 2, 0.3], [0.6, 6.2, 0.5]]
    lo += [[1, 2.2, -0.25], [-1.5, 2.2, -0.25]]  # the arms, 2.2 long, 0.5 thick
    hi += [[1.5, 4.4, 0.25], [-1, 4.4, 0.25]]
    if shoulders:
        lo += [[1, 4.4, -0.3], [-1.6, 4.4, -0.3]]
        hi += [[1.6, 5.0, 0.3], [-1, 5.0, 0.3]]
    return boxes(lo, hi)


def test_an_arm_hangs_from_the_shoulder_at_its_end_not_the_torso_it_lies_along() -> None:
    """Each arm touches the torso along its whole length and its shoulder only at
    its top, so the maximum-contact tree had hung it from the torso, pivoting in
    the middle of its side (the arm swung about its middle: a procedural toy of
    benchmarks/quality_zoo.py, seed 20, whose arms then took the clip's spine)."""
    rig = rig_model(_hanging_arms(shoulders=True), STRAIGHT_ARMS).rig
    joint = rig.component_joint  # components are the boxes, in order
    for arm, shoulder in ((4, 6), (5, 7)):
        assert rig.joint_parents[joint[arm]] == joint[shoulder]
        assert rig.joint_parents[joint[shoulder]] == joint[0]
        assert rig.joint_positions[joint[arm]][1] == pytest.approx(4.4, abs=0.05)
    # without the shoulders the arm's end meets nothing of its own: it hangs
    # from the torso, as before, but held at its top
    plain = rig_model(_hanging_arms(shoulders=False), STRAIGHT_ARMS).rig
    for arm in (4, 5):
        j = plain.component_joint[arm]
        assert plain.joint_parents[j] == plain.component_joint[0]
        assert plain.joint_positions[j][1] == pytest.approx(4.4, abs=0.05)
        assert abs(plain.joint_positions[j][0]) == pytest.approx(1.0, abs=0.05)


def test_an_arm_on_a_shoulder_ball_does_not_hang_from_a_belt_at_its_lower_end() -> None:
    """With its edge to the torso joining late, an arm whose lower end rests on
    a belt round the torso had hung from the belt (held-out zoo seed 42): a limb
    with a root piece of its own takes none of its edges to the trunk first."""
    box_lo = [[-1, 2, -0.5], [0.2, 0, -0.3], [-0.8, 0, -0.3], [-0.6, 5, -0.5]]
    box_hi = [[1, 5, 0.5], [0.8, 2, 0.3], [-0.2, 2, 0.3], [0.6, 6.2, 0.5]]
    box_lo += [[1, 2.2, -0.25], [-1.5, 2.2, -0.25], [1, 4.4, -0.3], [-1.6, 4.4, -0.3]]
    box_hi += [[1.5, 4.4, 0.25], [-1, 4.4, 0.25], [1.6, 5.0, 0.3], [-1, 5.0, 0.3]]
    # a belt round the torso's waist, as wide as the arms' outer faces, round
    # the arms' lower ends
    box_lo += [[-1.5, 1.8, -0.55]]
    box_hi += [[1.5, 2.6, 0.55]]
    rig = rig_model(boxes(box_lo, box_hi), STRAIGHT_ARMS).rig
    joint = rig.component_joint
    for arm, shoulder in ((4, 6), (5, 7)):
        assert rig.joint_parents[joint[arm]] == joint[shoulder], rig.joint_names


def test_a_limb_lying_along_the_trunk_pivots_at_its_higher_end() -> None:
    """A hanging arm whose hand hangs below it: the arm is held at its top and
    the hand where it meets the arm."""
    lo = [[-1, 2, -0.5], [0.2, 0, -0.3], [-0.8, 0, -0.3], [-0.6, 5, -0.5]]
    hi = [[1, 5, 0.5], [0.8, 2, 0.3], [-0.2, 2, 0.3], [0.6, 6.2, 0.5]]
    # arms along the torso's sides, hands below them clear of the torso
    lo += [[1, 2.0, -0.25], [-1.5, 2.0, -0.25], [1.1, 1.0, -0.2], [-1.4, 1.0, -0.2]]
    hi += [[1.5, 4.8, 0.25], [-1, 4.8, 0.25], [1.4, 2.0, 0.2], [-1.1, 2.0, 0.2]]
    rig = rig_model(boxes(lo, hi), STRAIGHT_ARMS).rig
    joint = rig.component_joint
    for arm, hand in ((4, 6), (5, 7)):
        assert rig.joint_parents[joint[hand]] == joint[arm]
        assert rig.joint_positions[joint[arm]][1] == pytest.approx(4.8, abs=0.05)
        assert rig.joint_positions[joint[hand]][1] == pytest.approx(2.0, abs=0.05)


@pytest.mark.parametrize("name", ["Knight", "Barbarian"])
def test_a_shield_in_one_hand_hangs_from_the_forearm(shared_data, name) -> None:
    """The KayKit adventurers hold a shield and a weapon in the left hand, which
    touch each other and the forearm; the cycle had merged the forearm into the
    shield, and the shield then bent at the elbow. The shield has no mirror
    twin: it is a joint of its own below the forearm, as the artist's
    ``handslot`` is, and the elbow stays."""
    model = shared_data / "meshes" / "kaykit-adventurers" / f"{name}.glb"
    details = rig_model(split(load_scene(model)))
    r, centroid = details.rig, details.samples.centroid
    src = r.model.component_source
    arm = [c for c, s in enumerate(src) if f"{name}_ArmLeft/" in s]
    upper, forearm = sorted(arm, key=lambda c: abs(centroid[c, 0]))
    shield = [c for c, s in enumerate(src) if "Round_Shield" in s or "Spike_Shield" in s]
    fj, uj = int(r.component_joint[forearm]), int(r.component_joint[upper])
    assert fj != uj and r.joint_parents[fj] == uj
    for c in shield:
        j = int(r.component_joint[c])
        assert j != fj and r.joint_parents[j] == fj, (c, r.joint_names[j])


def test_the_barbarians_arms_hang_from_one_trunk_joint(shared_data) -> None:
    """Its upper arms are not mirror twins (the left one is strapped), its
    forearms are: both arms hang from the same trunk joint (the right one had
    hung from the hips and stayed behind when the spine bent)."""
    model = shared_data / "meshes" / "kaykit-adventurers" / "Barbarian.glb"
    r = rig_model(split(load_scene(model))).rig
    names = [n.rsplit("/", 1)[-1] for n in r.joint_names]
    parent = {names[k]: names[p] if p >= 0 else None for k, p in enumerate(r.joint_parents)}
    assert parent["Barbarian_ArmLeft"] == parent["Barbarian_ArmRight"] == "Barbarian_Body"
