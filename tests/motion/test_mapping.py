"""Joint mapping (usdrig.motion.mapping): the trellis DP, centralities, branches, files."""

from __future__ import annotations

import itertools
import json
from dataclasses import replace

import networkx as nx
import numpy as np
import pytest

from conftest import CHARACTERS
from usdrig.errors import InputError
from usdrig.io import load_motion, load_scene
from usdrig.motion.animate import animate
from usdrig.motion.frame import joint_side
from usdrig.motion.mapping import (
    JointMapping,
    _anchor_limb,
    branches,
    map_skeletons,
    match_branch,
    tree_centralities,
)
from usdrig.motion.mapping_file import apply_overrides, mapping_to_json, read_mapping_file
from usdrig.motion.trees import _DIRECTIONS, MapTree, RigFrame, rig_sides, subtree_elongation
from usdrig.rig.build import rig_model
from usdrig.rig.components import split


def brute_force(cost: np.ndarray) -> float:
    n, m = cost.shape
    return min(
        sum(cost[s, t] for s, t in enumerate(cols)) for cols in itertools.combinations(range(m), n)
    )


@pytest.mark.parametrize("shape", [(1, 1), (1, 5), (3, 3), (3, 6), (4, 7), (5, 5)])
def test_match_branch_equals_brute_force(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(sum(shape))
    for _ in range(20):
        cost = rng.random(shape)
        total, pairs = match_branch(cost)
        assert total == pytest.approx(brute_force(cost))
        rows = [s for s, _ in pairs]
        cols = [t for _, t in pairs]
        assert rows == list(range(shape[0]))
        assert all(b > a for a, b in zip(cols[:-1], cols[1:], strict=True))  # strictly increasing
        assert total == pytest.approx(sum(cost[s, t] for s, t in pairs))


def test_match_branch_needs_rows_le_columns() -> None:
    with pytest.raises(ValueError):
        match_branch(np.zeros((3, 2)))


def random_tree(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.array([-1] + [int(rng.integers(0, i)) for i in range(1, n)], np.int64)


@pytest.mark.parametrize("n", [2, 3, 7, 20])
def test_tree_centralities_match_networkx(n: int) -> None:
    parents = random_tree(n, n)
    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_edges_from((i, int(p)) for i, p in enumerate(parents) if p >= 0)
    deg, bet = tree_centralities(parents)
    ref_deg = nx.degree_centrality(g)
    ref_bet = nx.betweenness_centrality(g, normalized=True)
    np.testing.assert_allclose(deg, [ref_deg[i] for i in range(n)], atol=1e-12)
    np.testing.assert_allclose(bet, [ref_bet[i] for i in range(n)], atol=1e-12)


def test_branches_are_root_to_leaf_paths() -> None:
    parents = np.array([-1, 0, 1, 0, 3, 3], np.int64)
    got = [b.tolist() for b in branches(parents)]
    assert got == [[0, 1, 2], [0, 3, 4], [0, 3, 5]]


def biped(scale: float = 1.0, arm_joints: int = 2) -> MapTree:
    """A stick biped, unit height: hips, spine, head, two arms, two legs."""
    names = ["hips", "spine", "head"]
    parents = [-1, 0, 1]
    pos = [[0, 0.5, 0], [0, 0.75, 0], [0, 0.95, 0]]
    for side, x in (("L", 1.0), ("R", -1.0)):
        prev = 1
        for k in range(arm_joints):
            names.append(f"arm{k}{side}")
            parents.append(prev)
            prev = len(names) - 1
            pos.append([x * (0.15 + 0.3 * (k + 1) / arm_joints), 0.78, 0])
        names.append(f"thigh{side}")
        parents.append(0)
        pos.append([x * 0.1, 0.45, 0])
        names.append(f"foot{side}")
        parents.append(len(names) - 2)
        pos.append([x * 0.1, 0.05, 0.02])
    n = len(names)
    return MapTree(
        tuple(names),
        np.array(parents, np.int64),
        np.array(pos, float) * scale,
        np.full(n, 1.0 / n),
    )


def grounded(tree: MapTree, below: float = 0.06) -> MapTree:
    """*tree* with the nodes lower than *below* (unit height) marked as reaching the ground."""
    return replace(tree, grounded=tree.positions[:, 1] < below)


def one_limb_per_joint(tree: MapTree) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Low-resolution tree equal to the high one, one component per joint."""
    n = tree.n
    return np.arange(n), tree.parents.copy(), [np.array([i]) for i in range(n)]


def test_same_skeleton_maps_onto_itself() -> None:
    a = biped()
    low, low_parents, comps = one_limb_per_joint(a)
    m = map_skeletons(a, low, low_parents, comps, biped())
    assert m.source_names == a.names
    assert m.n_mapped == a.n


def test_left_limbs_go_to_left_limbs_with_more_clip_joints() -> None:
    rig = biped(arm_joints=1)
    clip = biped(arm_joints=3)
    low, low_parents, comps = one_limb_per_joint(rig)
    m = map_skeletons(rig, low, low_parents, comps, clip)
    got = dict(zip(m.rig_joints, m.source_names, strict=True))
    assert got["hips"] == "hips"
    assert got["arm0L"].endswith("L") and got["arm0L"].startswith("arm")
    assert got["arm0R"].endswith("R")
    assert got["footL"] == "footL" and got["footR"] == "footR"


def test_extra_rig_limbs_share_a_clip_limb() -> None:
    """Four legs on a two-legged clip: every leg is driven, two per clip leg."""
    clip = biped()
    names = ["body"]
    parents = [-1]
    pos = [[0, 0.5, 0]]
    for x, z in ((1, 1), (-1, 1), (1, -1), (-1, -1)):
        names += [f"leg{x}{z}", f"paw{x}{z}"]
        parents += [0, len(names) - 2]
        pos += [[0.1 * x, 0.45, 0.2 * z], [0.1 * x, 0.05, 0.2 * z]]
    rig = MapTree(tuple(names), np.array(parents), np.array(pos, float), np.full(9, 1 / 9))
    low, low_parents, comps = one_limb_per_joint(rig)
    m = map_skeletons(rig, low, low_parents, comps, clip)
    got = dict(zip(m.rig_joints, m.source_names, strict=True))
    for x in (1, -1):
        side = "L" if x > 0 else "R"
        for z in (1, -1):
            assert got[f"paw{x}{z}"] == f"foot{side}"


def test_grounded_extra_legs_share_a_clip_leg() -> None:
    """With ground facts: every paw reaches the ground, so all four walk with the clip's feet."""
    clip = grounded(biped())
    names, parents, pos = ["body"], [-1], [[0, 0.5, 0]]
    for x, z in ((1, 1), (-1, 1), (1, -1), (-1, -1)):
        names += [f"leg{x}{z}", f"paw{x}{z}"]
        parents += [0, len(names) - 2]
        pos += [[0.1 * x, 0.45, 0.2 * z], [0.1 * x, 0.05, 0.2 * z]]
    rig = grounded(
        MapTree(tuple(names), np.array(parents), np.array(pos, float), np.full(9, 1 / 9))
    )
    low, low_parents, comps = one_limb_per_joint(rig)
    got = dict(
        zip(rig.names, map_skeletons(rig, low, low_parents, comps, clip).source_names, strict=True)
    )
    assert all(got[f"paw{x}{z}"] for x in (1, -1) for z in (1, -1))


def toy(arm_height: float = 0.4) -> MapTree:
    """A big-headed toy: one part for body and legs on the ground, a head on it, short
    arms hanging low (where a human knee is), ears on top of the head."""
    names = ["body", "head", "armL", "armR", "earL", "earR"]
    parents = [-1, 0, 1, 1, 1, 1]
    pos = [
        [0, 0.25, 0],
        [0, 0.45, 0],
        [0.15, arm_height, 0],
        [-0.15, arm_height, 0],
        [0.15, 0.95, 0],
        [-0.15, 0.95, 0],
    ]
    tips = np.array(pos, float)
    tips[0, 1] = 0.0  # the body's part reaches the ground
    tips[2:4, 0] *= 2.0
    tips[2:4, 1] = arm_height - 0.15
    tips[4:, 1] = 1.0
    tree = MapTree(tuple(names), np.array(parents), np.array(pos, float), np.full(6, 1 / 6), tips)
    return replace(tree, grounded=np.array([True, False, False, False, False, False]))


def test_a_toys_low_arms_are_arms_and_its_ears_follow_the_head() -> None:
    clip = biped(arm_joints=2)
    clip = replace(clip, tips=clip.positions.copy(), grounded=clip.positions[:, 1] < 0.06)
    rig = toy()
    low, low_parents, comps = one_limb_per_joint(rig)
    got = dict(
        zip(rig.names, map_skeletons(rig, low, low_parents, comps, clip).source_names, strict=True)
    )
    assert got["armL"].startswith("arm") and got["armL"].endswith("L"), got
    assert got["armR"].startswith("arm") and got["armR"].endswith("R"), got
    assert got["earL"] == "" and got["earR"] == "", got  # no counterpart: they follow the head


def test_limb_roots_start_at_the_first_joint_off_the_mirror_plane() -> None:
    from usdrig.motion.mapping import _limb_roots

    clip = biped(arm_joints=2)
    roots = dict(
        zip(clip.names, (clip.names[r] if r >= 0 else "" for r in _limb_roots(clip)), strict=True)
    )
    assert roots["hips"] == roots["spine"] == roots["head"] == ""
    assert roots["arm1L"] == "arm0L" and roots["footR"] == "thighR"


def test_reduction_keeps_one_mapping_per_low_resolution_limb() -> None:
    """Two rig fingers in one low-resolution limb: only the cheaper is mapped."""
    clip = biped()
    rig = MapTree(
        ("body", "f1", "f2"),
        np.array([-1, 0, 0]),
        np.array([[0, 0.5, 0], [0.1, 0.05, 0.02], [0.12, 0.3, 0.0]]),
        np.full(3, 1 / 3),
    )
    m = map_skeletons(
        rig,
        np.array([0, 1, 1]),
        np.array([-1, 0]),
        [np.array([0]), np.array([1]), np.array([2])],
        clip,
    )
    kept = [b for b in m.branches if b.kept]
    assert len(kept) == 1
    assert (m.source[1] >= 0) != (m.source[2] >= 0)


def test_mapping_file_round_trip_and_override(tmp_path) -> None:
    a = biped()
    low, low_parents, comps = one_limb_per_joint(a)
    m = map_skeletons(a, low, low_parents, comps, biped())
    path = tmp_path / "map.json"
    path.write_text(mapping_to_json(m, model="m.glb", motion="c.bvh"))
    doc = json.loads(path.read_text())
    assert doc["joints"]["footL"] == "footL"
    back = apply_overrides(m, read_mapping_file(path, a.names, m.motion_joints).joints)
    np.testing.assert_array_equal(back.source, m.source)
    assert set(back.origin) == {"file"} and back.notes == ()
    doc["joints"] = {"footL": "footR", "head": ""}
    path.write_text(json.dumps(doc))
    edited = apply_overrides(m, read_mapping_file(path, a.names, m.motion_joints).joints)
    got = dict(zip(edited.rig_joints, edited.source_names, strict=True))
    assert got["footL"] == "footR" and got["head"] == "" and got["footR"] == "footR"
    assert len(edited.notes) == 1 and "2 of" in edited.notes[0]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("{", "not JSON"),
        ('{"format": "other"}', "not a usdrig mapping file"),
        ('{"format": "usdrig-mapping", "version": 9, "joints": {}}', "version 9"),
        ('{"format": "usdrig-mapping", "version": 1, "joints": []}', '"joints" must be'),
        ('{"format": "usdrig-mapping", "version": 1, "joints": {"nope": ""}}', "'nope' is not"),
        ('{"format": "usdrig-mapping", "version": 1, "joints": {"hips": "x"}}', "'x' is not"),
        (
            '{"format": "usdrig-mapping", "version": 1, "joints": {}, "joint_limits": []}',
            '"joint_limits" must be',
        ),
        (
            '{"format": "usdrig-mapping", "version": 1, "joints": {}, '
            '"joint_limits": {"nope": "none"}}',
            "'nope' is not",
        ),
        (
            '{"format": "usdrig-mapping", "version": 1, "joints": {}, '
            '"joint_limits": {"hips": "soft"}}',
            "'soft' is not geometry, meeting-points or none",
        ),
        (
            '{"format": "usdrig-mapping", "version": 1, "joints": {}, "limbs": {}}',
            '"limbs" must be a list',
        ),
        (
            '{"format": "usdrig-mapping", "version": 1, "joints": {}, '
            '"limbs": [{"rig_leaf": "footL"}]}',
            'a limb needs "rig_leaf" and "motion_leaf"',
        ),
        (
            '{"format": "usdrig-mapping", "version": 1, "joints": {}, '
            '"limbs": [{"rig_leaf": "spine", "motion_leaf": "tail"}]}',
            "'tail' is not in the motion",
        ),
    ],
)
def test_bad_mapping_files(tmp_path, text: str, message: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(InputError, match=message) as err:
        read_mapping_file(path, ("hips", "spine"), ("hips", "spine"))
    assert str(path) in err.value.one_line()


def test_joint_limits_in_mapping_files(tmp_path) -> None:
    path = tmp_path / "map.json"
    path.write_text('{"format": "usdrig-mapping", "version": 1, "joints": {}}')
    assert read_mapping_file(path, ("hips",), ("hips",)).joint_limits == {}
    path.write_text(
        '{"format": "usdrig-mapping", "version": 1, "joints": {}, '
        '"joint_limits": {"hips": "none", "spine": "geometry"}}'
    )
    got = read_mapping_file(path, ("hips", "spine"), ("hips",)).joint_limits
    assert got == {"hips": "none", "spine": "geometry"}


def test_mapping_arrays_checked() -> None:
    with pytest.raises(ValueError):
        JointMapping(("a",), ("x",), np.array([1]), ("auto",))


def test_limbs_list_ranked_alternatives_and_take_one_back(tmp_path) -> None:
    """--mapping-out lists the next best clip limbs; editing one line picks one."""
    from usdrig.api import rig
    from usdrig.demo import write_demo_inputs

    robot, walk = write_demo_inputs(tmp_path)
    out = tmp_path / "map.json"
    first = rig(robot, walk, mapping_output=out)
    doc = json.loads(out.read_text())
    limbs = {entry["rig_leaf"]: entry for entry in doc["limbs"]}
    kept = [e for e in limbs.values() if e["kept"] and e["alternatives"]]
    assert kept and all(len(e["alternatives"]) <= 3 for e in limbs.values())
    for e in kept:  # cheapest first, none the chosen one
        costs = [a["cost"] for a in e["alternatives"]]
        assert costs == sorted(costs) and costs[0] >= e["cost"] - 1e-9
        assert e["motion_leaf"] not in [a["motion_leaf"] for a in e["alternatives"]]
    # The file as written reproduces the mapping.
    same = rig(robot, walk, mapping=out)
    assert same.mapping.source_names == first.mapping.source_names
    # One line edited: a leg takes its second choice, the rest stays.
    leg = next(e for e in kept if "Toe" in e["motion_leaf"] or "Foot" in e["motion_leaf"])
    leg["motion_leaf"] = leg["alternatives"][0]["motion_leaf"]
    out.write_text(json.dumps(doc))
    edited = rig(robot, walk, mapping=out)
    before = dict(zip(first.mapping.rig_joints, first.mapping.source_names, strict=True))
    after = dict(zip(edited.mapping.rig_joints, edited.mapping.source_names, strict=True))
    changed = {j for j in before if before[j] != after[j]}
    assert changed, "the edited limb follows its alternative"
    assert after[leg["rig_leaf"]] != before[leg["rig_leaf"]]
    assert not edited.mapping.notes  # every joint listed: no note about missing ones
    # A limb pointed at a joint that ends no clip branch is refused, not dropped.
    leg["motion_leaf"] = first.mapping.motion_joints[0]  # the clip's root
    out.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="is not a leaf joint of the clip's tree"):
        rig(robot, walk, mapping=out)


def test_a_limb_on_a_side_maps_to_the_clips_limb_on_that_side() -> None:
    """A T-posed rig against a clip pose whose hands reach forward and low: by cost
    alone (the side penalty included) the rig's long arms went to the clip's head, as
    George's did against the first frame of a dance; the side is structure and decides."""
    clip = biped(arm_joints=2)
    pos = clip.positions.copy()
    for side, x in (("L", 1.0), ("R", -1.0)):
        for k in range(2):
            pos[clip.names.index(f"arm{k}{side}")] = [x * (0.1 - 0.05 * k), 0.45 - 0.1 * k, 0.3]
            pos[clip.names.index(f"arm{k}{side}"), 2] += 0.15 * k
    tips = pos.copy()
    tips[clip.names.index("head"), 1] = 1.0
    clip = replace(clip, positions=pos, tips=tips, grounded=pos[:, 1] < 0.06)
    names, parents = ["hips", "chest", "head"], [-1, 0, 1]
    rpos = [[0, 0.5, 0], [0, 0.75, 0], [0, 0.9, 0]]
    for s, x in (("L", 1.0), ("R", -1.0)):
        prev = 1
        for k in range(4):
            names.append(f"arm{k}{s}")
            parents.append(prev)
            prev = len(names) - 1
            rpos.append([x * (0.1 + 0.12 * k), 0.8, 0])
    for s, x in (("L", 1.0), ("R", -1.0)):
        names += [f"thigh{s}", f"foot{s}"]
        parents += [0, len(names) - 2]
        rpos += [[x * 0.1, 0.45, 0], [x * 0.1, 0.05, 0]]
    rpos = np.array(rpos, float)
    rtips = rpos.copy()
    rtips[2, 1] = 1.0
    for s, x in (("L", 1.0), ("R", -1.0)):
        rtips[names.index(f"arm3{s}"), 0] = x * 0.55
    n = len(names)
    rig = MapTree(tuple(names), np.array(parents), rpos, np.full(n, 1 / n), rtips)
    rig = replace(rig, grounded=rpos[:, 1] < 0.06)
    low, low_parents, comps = one_limb_per_joint(rig)
    m = map_skeletons(rig, low, low_parents, comps, clip)
    got = dict(zip(m.rig_joints, m.source_names, strict=True))
    for s in ("L", "R"):
        arm = [got[f"arm{k}{s}"] for k in range(4)]
        assert "head" not in arm and any(a.startswith("arm") and a.endswith(s) for a in arm), got
        branch = next(b for b in m.branches if b.rig_leaf == f"arm3{s}")
        assert branch.motion_leaf == f"arm1{s}"
        # The head stays among the ranked alternatives, for a person to choose.
        assert any(a == "head" for a, _q in branch.alternatives)


def short_legged(root_x: float = 0.0) -> tuple[MapTree, MapTree]:
    """RobotExpressive's legs (rig) against the CMU walker's (clip): the rig's knee at
    18 % of its height, the clip's at 34 %. *root_x* moves the rig's root part sideways."""
    cn = ["hips", "hipL", "uplegL", "kneeL", "footL", "toeL", "hipR", "uplegR", "kneeR"]
    cn += ["footR", "toeR", "spine", "head"]
    cp = np.array([-1, 0, 1, 2, 3, 4, 0, 6, 7, 8, 9, 0, 11])
    cpos = [[0, 0.62, 0]]
    for x in (1.0, -1.0):
        cpos += [[0, 0.62, 0], [x * 0.09, 0.59, 0], [x * 0.09, 0.34, 0]]
        cpos += [[x * 0.08, 0.011, 0], [x * 0.08, 0.0, 0.08]]
    cpos += [[0, 0.8, 0], [0, 0.95, 0]]
    cpos = np.array(cpos, float)
    ctips = cpos.copy()
    ctips[[5, 10], 2] = 0.12
    ctips[12, 1] = 1.0
    sides = np.array([0, 1, 1, 1, 1, 1, -1, -1, -1, -1, -1, 0, 0], float)
    clip = MapTree(tuple(cn), cp, cpos, np.full(13, 1 / 13), ctips, sides=sides)
    clip = replace(clip, grounded=np.isin(np.arange(13), [5, 10]))
    rn = ["root", "legL", "shinL", "footL", "legR", "shinR", "footR", "head"]
    rp = np.array([-1, 0, 1, 2, 0, 4, 5, 0])
    rpos = [[root_x, 0.44, 0]]
    for x in (1.0, -1.0):
        rpos += [[x * 0.14, 0.31, 0], [x * 0.15, 0.18, 0], [x * 0.15, 0.047, 0]]
    rpos += [[0, 0.63, 0]]
    rpos = np.array(rpos, float)
    rtips = rpos.copy()
    rtips[[3, 6], 1], rtips[[3, 6], 2] = 0.0, 0.075
    rtips[7, 1] = 1.0
    rig = MapTree(tuple(rn), rp, rpos, np.full(8, 1 / 8), rtips)
    return replace(rig, grounded=np.isin(np.arange(8), [3, 6])), clip


def test_a_short_legs_joints_below_its_hip_match_the_clips_by_the_trellis() -> None:
    """The leg's first joint goes to the clip leg's head and the joints below are
    matched again below it: shin to knee, foot to foot (not foot to toes)."""
    rig, clip = short_legged()
    low, low_parents, comps = one_limb_per_joint(rig)
    got = dict(
        zip(rig.names, map_skeletons(rig, low, low_parents, comps, clip).source_names, strict=True)
    )
    for s in ("L", "R"):
        assert got[f"leg{s}"] in (f"hip{s}", f"upleg{s}"), got
        assert got[f"shin{s}"] == f"knee{s}", got
        assert got[f"foot{s}"] == f"foot{s}", got


def test_a_root_part_off_the_mirror_plane_stays_the_hips() -> None:
    """BrainStem's root part is its right thigh: the root is no limb's first joint
    to anchor (driven by the clip's thigh, the whole body swung with the leg)."""
    rig, clip = short_legged(root_x=-0.05)
    low, low_parents, comps = one_limb_per_joint(rig)
    m = map_skeletons(rig, low, low_parents, comps, clip)
    assert dict(zip(rig.names, m.source_names, strict=True))["root"] == "hips"
    for b in m.branches:  # on every branch, the right leg's too
        assert clip.names[dict(b.pairs)[0]] == "hips", (b.rig_leaf, b.pairs)


@pytest.mark.parametrize("clip", ["bandai_kick.bvh", "jesse_dance.bvh"])
def test_an_eye_is_not_an_arm(shared_data, clip: str) -> None:
    """The KayKit Knight's eyes (Knight_Head_1..4, 0.1 to 0.3 % of its surface,
    inside its helmet) are short branches off its head; in the kick and the dance
    they had taken the clip's arms (cheaper per node) and its arms, with the shield
    and the swords, followed the hips (semantic agreement 0.49 and 0.80). An
    attachment that small is no limb: the arms take the arms."""

    model = shared_data / "meshes" / "kaykit-adventurers" / "Knight.glb"
    details = rig_model(split(load_scene(model), "islands"))
    an = animate(details, load_motion(shared_data / "motion" / "clips" / clip))
    src = dict(zip(an.rig.joint_names, an.mapping.source_names, strict=True))
    assert joint_side(src["Spike_Shield"]) == "L", src
    assert joint_side(src["Knight_ArmRight"]) == "R", src
    # the eyes are no arms: joints of their own (before mirrored satellites
    # joined them to the helmet) follow it, and no joint but the limbs and the
    # weapons they hold has a clip joint with a side
    for eye in ("Knight_Head_1", "Knight_Head_2", "Knight_Head_3", "Knight_Head_4"):
        assert src.get(eye, "") == "", src
    limbs = ("Knight_Arm", "Spike_Shield", "_2H_Sword", "_1H_Sword", "Knight_Leg")
    for joint, driver in src.items():
        assert joint_side(driver) is None or joint.startswith(limbs), (joint, driver)


def test_a_part_straddling_the_mirror_plane_is_on_it() -> None:
    """A torso whose centroid an antenna puts off the plane is on the plane; a leg
    part that crosses it a little is on its side (rig_sides)."""

    def box(x0: float, x1: float) -> np.ndarray:
        return np.array([[x0, 0.0, 0.0], [x1, 1.0, 0.0]])

    frame = RigFrame(
        to_canonical=np.eye(3),
        pivots=np.zeros((3, 3)),
        centroids=np.zeros((3, 3)),
        area=np.ones(3),
        height=1.0,
        ground=0.0,
        centre=np.zeros(3),
        support=(box(-0.15, 0.2), box(-0.01, 0.15), box(0.05, 0.2)),
    )
    tip_x = np.array([0.04, 0.08, 0.12])  # all beyond the side margin
    np.testing.assert_array_equal(rig_sides(frame, tip_x), [0.0, 1.0, 1.0])
    np.testing.assert_array_equal(rig_sides(frame, -tip_x), [0.0, -1.0, -1.0])


def test_a_robot_whose_torso_leans_off_the_plane_maps_symmetrically(shared_data) -> None:
    """RobotExpressive's head and torso are one part whose centroid is 2 % of its
    height right of the mirror plane; as a right-side limb it made the right arm (a
    child of it) part of that limb, and the rule for ears then left the arm to
    follow the trunk while the left arm took the clip's (semantic agreement 0.774,
    0.832 then, 0.859 with its forearms as arms). Its mirror twins map alike: a joint
    named _L is driven iff its _R twin is, each by the clip's joint on its side and
    the same joint of the two clip limbs, in all three clips."""

    model = shared_data / "meshes" / "robot-expressive" / "RobotExpressive.glb"
    details = rig_model(split(load_scene(model), "islands"))
    for clip in ("cmu_12_01_walk.bvh", "bandai_kick.bvh", "jesse_dance.bvh"):
        an = animate(details, load_motion(shared_data / "motion" / "clips" / clip))
        src = dict(zip(an.rig.joint_names, an.mapping.source_names, strict=True))
        twins = [n[:-2] for n in src if n.endswith("_L")]
        assert len(twins) == 6, src
        for base in twins:
            left, right = src[base + "_L"], src[base + "_R"]
            assert bool(left) == bool(right), (clip, base, src)
            assert not left or (joint_side(left), joint_side(right)) == ("L", "R"), (clip, src)
            # and by the same joint of the clip's two limbs (in the dance its left
            # leg had left the trunk at the clip's knee, its right at the thigh)
            unsided = [n.replace("Left", "").replace("Right", "") for n in (left, right)]
            unsided = [n[:-2] if n.endswith(("_L", "_R")) else n for n in unsided]
            assert unsided[0] == unsided[1], (clip, base, left, right)
        # its forearms (Hand_*), six times the surface of its shoulder balls and
        # upper arms, are its arms: they had stayed T-posed while the balls swung
        assert "Arm" in src["Hand_L"] and "Arm" in src["Hand_R"], (clip, src)
        # and the balls with the upper arms below them are pieces of those arms:
        # they turn with the clip arm's first joint on their side, as a whole
        # (they had stood still, semantic agreement 0.859, 1.0 now)
        for side in "LR":
            ball = src["Shoulder_" + side]
            assert "Arm" in ball and joint_side(ball) == side, (clip, src)
            assert src["Arm_" + side] == "", (clip, src)


def test_elongation_of_a_ball_and_a_rod() -> None:
    """subtree_elongation: a ball's 26 extreme points measure about 1, a rod 4 times
    longer than thick about 4, and a joint counts its whole subtree."""

    unit = _DIRECTIONS / np.linalg.norm(_DIRECTIONS, axis=1, keepdims=True)
    ball = unit * 0.5
    rod = np.concatenate([unit * 0.5 + [0.0, 0.0, z] for z in (0.0, 1.0, 2.0, 3.0)])
    parents = np.array([-1, 0, 1])
    got = subtree_elongation(parents, (ball, ball + [0.0, 0.0, 1.0], ball + [0.0, 0.0, 2.0]))
    assert got[2] == pytest.approx(1.0, abs=0.05)  # one ball
    assert got[0] > got[1] > 1.5  # three balls in a row, two balls in a row
    assert subtree_elongation(np.array([-1]), (rod,))[0] == pytest.approx(4.0, rel=0.1)


def test_balls_on_the_body_are_no_arms(shared_data) -> None:
    """The cyberpunk walker has two spheres on its front (its artist keeps them rigid
    with the body); by position they had taken the clip's arms (semantic agreement
    0.751 in all three clips, 0.916 now): a ball is no limb and follows the body."""

    model = shared_data / "meshes" / "quaternius-cyberpunk" / "Enemy_Large.glb"
    details = rig_model(split(load_scene(model), "islands"))
    for clip in ("cmu_12_01_walk.bvh", "bandai_kick.bvh", "jesse_dance.bvh"):
        an = animate(details, load_motion(shared_data / "motion" / "clips" / clip))
        src = dict(zip(an.rig.joint_names, an.mapping.source_names, strict=True))
        assert src["Sphere_1"] == "" and src["Sphere_2"] == "", (clip, src)
        # the body they sit on is still the clip's trunk, not its shoulder
        assert joint_side(src["Sphere"]) is None, (clip, src)


def test_the_limb_that_fits_best_takes_the_clip_arm(shared_data) -> None:
    """Enemy_Large_Gun's back plates hang along its body and leave the trunk
    lower than its gun arms; in the dance they fit the clip's arms twice as
    badly (6.3 against 3.0 per node) but, attached lower, had taken them
    (semantic agreement 0.711, 0.938 now). The gun arms are its arms."""
    model = shared_data / "meshes" / "quaternius-cyberpunk" / "Enemy_Large_Gun.glb"
    details = rig_model(split(load_scene(model), "islands"))
    an = animate(details, load_motion(shared_data / "motion" / "clips" / "jesse_dance.bvh"))
    src = dict(zip(an.rig.joint_names, an.mapping.source_names, strict=True))
    # joint names follow the tree order (the hip sockets hang from the body since
    # the legs join the tree after the trunk: usdrig.rig.tree.build_tree legs)
    pairs = (("Cylinder_001_19", "Cylinder_001_6", "R"), ("Cylinder_001_20", "Cylinder_001_7", "L"))
    for gun, plate, side in pairs:
        assert joint_side(src[gun]) == side, src  # a gun arm, driven by the clip's arm
        assert joint_side(src[plate]) is None, src  # a plate, with the body


def test_one_clip_limb_per_rig_limb(shared_data) -> None:
    """The Kenney mini's left leg has a side part at its knee (body_mesh_6); in a
    frame of the dance the mapping chose it for the clip's left hand and, the leg
    leaving the trunk lower than the arm, it took the hand from the arm (semantic
    agreement 0.798, 1.0 now). A rig limb is one limb: its shoe has the clip's
    foot, so its knee part follows the leg, and the arm has the clip's arm."""
    model = shared_data / "meshes" / "kenney-mini" / "character-male-a.glb"
    details = rig_model(split(load_scene(model), "islands"))
    an = animate(details, load_motion(shared_data / "motion" / "clips" / "jesse_dance.bvh"))
    src = dict(zip(an.rig.joint_names, an.mapping.source_names, strict=True))
    assert src["body_mesh_6"] == "", src
    assert "Arm" in src["body_mesh_3"] and joint_side(src["body_mesh_3"]) == "L", src
    assert "Arm" in src["body_mesh_4"] and joint_side(src["body_mesh_4"]) == "R", src


def test_a_leg_is_not_anchored_on_the_clip_pelvis_bone() -> None:
    """_anchor_limb with the bones' directions: a rig leg (hips 0, thigh 1, shin 2)
    whose thigh the matching put on the clip's hip joint (a pelvis bone leaving the
    hips 42 degrees off the leg, as CMU's LHipJoint) moves to the clip's thigh; when
    the two clip bones lie alike (a thigh and a shin), the matching's choice stays."""
    rb = np.array([0, 1, 2])
    mb = np.array([0, 1, 2, 3])  # clip: hips, hip joint, thigh, shin
    r_limb = np.array([-1, 1, 1])
    m_limb = np.array([-1, 1, 1, 1])
    rig_pos = np.array([[0.0, 0.5, 0], [0.02, 0.48, 0], [0.03, 0.25, 0]])
    trellis = np.ones((3, 4))
    choice = (1.0, 0, [(0, 0), (1, 1), (2, 2)])
    hip_out = np.array([[0.0, 0.5, 0], [0.0, 0.5, 0], [0.09, 0.4, 0], [0.1, 0.25, 0]])
    moved = _anchor_limb(choice, rb, mb, r_limb, m_limb, trellis, (rig_pos, hip_out))
    assert dict(moved[2])[1] == 2
    assert _anchor_limb(choice, rb, mb, r_limb, m_limb, trellis) == choice  # no directions
    alike = np.array([[0.0, 0.5, 0], [0.0, 0.5, 0], [0.01, 0.4, 0], [0.02, 0.25, 0]])
    assert _anchor_limb(choice, rb, mb, r_limb, m_limb, trellis, (rig_pos, alike)) == choice


@pytest.mark.parametrize("clip", ["cmu_12_01_walk.bvh", "bandai_kick.bvh", "jesse_dance.bvh"])
def test_brainstem_swings_its_arms(shared_data, clip: str) -> None:
    """BrainStem's 391 interpenetrating parts had put each upper arm on one joint
    with half of its chest: the arms stayed T-posed in every clip (semantic
    agreement 0.68 to 0.69; 0.86 to 0.93 now). The rig splits each arm off where
    the chest narrows into it (usdrig.rig.narrowing), the chest halves stay the
    trunk, and every part beyond the shoulders (a third of the height out) moves
    with a clip arm joint on its side; no half of the chest takes a limb joint.
    The mapping roots it at hips on the mirror plane (semantic agreement in the
    dance 0.855 with its right thigh as the hips, 0.932 now)."""
    model = shared_data / "meshes" / "brainstem" / "BrainStem.glb"
    details = rig_model(split(load_scene(model), "islands"))
    an = animate(details, load_motion(shared_data / "motion" / "clips" / clip))
    rig, src = an.rig, an.mapping.source_names
    lo, hi = rig.model.scene.bbox
    height = float(hi[1] - lo[1])
    x = details.samples.centroid[:, 0]
    mid = 0.5 * float(lo[0] + hi[0])
    checked = set()
    for c in np.flatnonzero(np.abs(x - mid) > height / 3).tolist():
        j = int(rig.component_joint[c])
        while j >= 0 and not src[j]:
            j = int(rig.joint_parents[j])
        driver = src[j] if j >= 0 else ""
        side = "L" if x[c] > mid else "R"
        arm = not any(w in driver for w in ("Leg", "Foot", "Toe", "Hip"))
        assert joint_side(driver) == side and arm, (rig.joint_names[rig.component_joint[c]], driver)
        checked.add(side)
    assert checked == {"L", "R"}
    # the mapping is rooted at hips on the mirror plane: in the dance, its right
    # thigh with half its hips (nearest the clip's hips) had been the root
    root = rig.component_joint == 0
    area = details.samples.area
    assert abs(float(np.average(x[root], weights=area[root])) - mid) < 0.03 * height
    pieces = np.unique(rig.component_joint[np.asarray(rig.info["trunk_components"])])
    assert pieces.size >= 2
    for j in pieces.tolist():
        assert src[j] == "" or joint_side(src[j]) is None, (rig.joint_names[j], src[j])


@pytest.mark.parametrize("clip", ["bandai_kick.bvh", "jesse_dance.bvh"])
def test_a_model_without_legs_maps_its_limbs_to_arms(shared_data, clip: str) -> None:
    """The flying cyberpunk robot's body is its lowest part and no limb reaches the
    ground: it has no legs. Its eight-part arms, a height and a half wide, had cost
    less on the clip's five-joint legs in the kick and the dance (semantic agreement
    0.633, 1.0 now): no limb of it takes a clip limb that reaches the ground."""
    model = shared_data / "meshes" / "quaternius-cyberpunk" / "Enemy_Flying_Gun.glb"
    details = rig_model(split(load_scene(model), "islands"))
    an = animate(details, load_motion(shared_data / "motion" / "clips" / clip))
    driven = [s for s in an.mapping.source_names if s and joint_side(s)]
    assert driven, an.mapping.source_names
    legs = ("Leg", "Foot", "Toe", "Hip")
    assert not [s for s in driven if any(w in s for w in legs)], driven


def _limb_class(name: str) -> str:
    low = name.lower()
    if any(w in low for w in ("arm", "hand", "shoulder", "thumb", "finger")):
        return "arm"
    if any(w in low for w in ("leg", "foot", "toe", "hip")) and low != "hips":
        return "leg"
    return ""


@pytest.mark.parametrize("model", CHARACTERS, ids=[m.split("/")[1] for m in CHARACTERS])
def test_no_arm_joint_hangs_below_a_leg_joint(shared_data, model: str) -> None:
    """Limbs are chains from the trunk: on every shared character walking, no rig
    joint the clip's arm drives has an ancestor the clip's leg drives (BrainStem's
    left hand had hung below a hip cluster)."""
    details = rig_model(split(load_scene(shared_data / "meshes" / model), "islands"))
    an = animate(details, load_motion(shared_data / "motion" / "clips" / "cmu_12_01_walk.bvh"))
    src, par = an.mapping.source_names, an.rig.joint_parents
    for t, s in enumerate(src):
        if _limb_class(s) != "arm":
            continue
        p = int(par[t])
        while p >= 0:
            assert _limb_class(src[p]) != "leg", (an.rig.joint_names[t], s, src[p])
            p = int(par[p])


def test_an_arm_that_does_not_reach_the_ground_is_no_leg(shared_data) -> None:
    """The KayKit Barbarian's right arm, its two-handed axe hanging at its side,
    bends at its elbow since one-part arms are cut there (usdrig.rig.elbows); in
    the kick's chosen pose its branch then cost less on the clip's raised right
    leg (33.4) than on its arm (36.4), and the arm followed the hips (semantic
    agreement 0.734). A model that stands on legs has them among its limbs that
    reach the ground: the arm takes the clip's right arm."""
    model = shared_data / "meshes" / "kaykit-adventurers" / "Barbarian.glb"
    details = rig_model(split(load_scene(model), "islands"))
    an = animate(details, load_motion(shared_data / "motion" / "clips" / "bandai_kick.bvh"))
    src = dict(zip(an.rig.joint_names, an.mapping.source_names, strict=True))
    arm = [n for n in an.rig.joint_names if "ArmRight" in n or "2H_Axe" in n]
    assert len(arm) >= 3, an.rig.joint_names  # the arm, its forearm, the axe
    driven = [src[n] for n in arm if src[n]]
    assert driven, src
    for name in driven:
        assert joint_side(name) == "R" and "Leg" not in name and "Toe" not in name, src


def stick_tree(
    names: list[str],
    parents: list[int],
    pos: list[list[float]],
    tips: list[list[float]],
    share: list[float] | None = None,
) -> MapTree:
    """A MapTree of unit height from lists: each node's pivot and tip, its share
    of the surface (equal by default); the nodes whose tips come within 6 % of
    the ground reach it."""
    tips_a = np.array(tips, float)
    shares = np.full(len(names), 1.0 / len(names)) if share is None else np.array(share)
    return MapTree(
        tuple(names),
        np.array(parents, np.int64),
        np.array(pos, float),
        shares / shares.sum(),
        tips_a,
        grounded=tips_a[:, 1] < 0.06,
    )


def person() -> MapTree:
    """A clip's stick person, unit height: hips, waist, chest (the arms hang from
    it), neck, head; two-joint arms and legs; its feet and hands end at end sites."""
    names = ["hips", "waist", "chest", "neck", "head"]
    parents = [-1, 0, 1, 2, 3]
    pos = [[0, 0.5, 0], [0, 0.6, 0], [0, 0.72, 0], [0, 0.82, 0], [0, 0.9, 0]]
    tips = [[0, 0.6, 0], [0, 0.72, 0], [0, 0.82, 0], [0, 0.9, 0], [0, 1.0, 0]]
    for side, x in (("L", 1.0), ("R", -1.0)):
        names += [f"arm{side}", f"hand{side}"]
        parents += [2, len(names) - 2]
        pos += [[0.15 * x, 0.75, 0], [0.45 * x, 0.75, 0]]
        tips += [[0.45 * x, 0.75, 0], [0.55 * x, 0.75, 0]]
        names += [f"thigh{side}", f"foot{side}"]
        parents += [0, len(names) - 2]
        pos += [[0.1 * x, 0.48, 0], [0.1 * x, 0.05, 0]]
        tips += [[0.1 * x, 0.05, 0], [0.1 * x, 0.0, 0.1]]
    return stick_tree(names, parents, pos, tips)


def big_headed_toy(hat: bool = False) -> MapTree:
    """A toy whose head is half its height: hips with two short legs on the ground,
    a torso the arms hang from, and a head whose pivot is where a person's waist is;
    optionally a hat on the head."""
    names = ["hips", "torso", "head"]
    parents = [-1, 0, 1]
    pos = [[0, 0.2, 0], [0, 0.25, 0], [0, 0.45, 0]]
    tips = [[0, 0.25, 0], [0, 0.45, 0], [0, 0.9 if hat else 1.0, 0]]
    if hat:
        names.append("hat")
        parents.append(2)
        pos.append([0, 0.9, 0])
        tips.append([0, 1.0, 0])
    for side, x in (("L", 1.0), ("R", -1.0)):
        names.append(f"arm{side}")
        parents.append(1)
        pos.append([0.15 * x, 0.4, 0])
        tips.append([0.3 * x, 0.25, 0])
        names.append(f"leg{side}")
        parents.append(0)
        pos.append([0.08 * x, 0.18, 0])
        tips.append([0.08 * x, 0.0, 0.05])
    return stick_tree(names, parents, pos, tips)


@pytest.mark.parametrize("hat", [False, True])
def test_a_big_head_takes_the_clips_head(hat: bool) -> None:
    """By height a big head's pivot is at a person's waist: the head had taken
    the clip's chest, and a hat on it the clip's head, turning on the head. The
    head is the trunk above the joint the arms hang from, in the rig as in the
    clip: it takes the clip's neck or head, and the hat follows it."""
    rig, clip = big_headed_toy(hat), person()
    low, low_parents, comps = one_limb_per_joint(rig)
    got = dict(
        zip(rig.names, map_skeletons(rig, low, low_parents, comps, clip).source_names, strict=True)
    )
    assert got["hips"] == "hips", got
    assert got["armL"] == "armL" and got["armR"] == "armR", got
    assert got["torso"] in ("waist", "chest"), got
    assert got["head"] in ("neck", "head"), got
    if hat:
        assert got["hat"] == "", got


@pytest.mark.parametrize("clip", ["cmu_12_01_walk.bvh", "bandai_kick.bvh", "jesse_dance.bvh"])
@pytest.mark.parametrize(
    ("model", "head", "riders"),
    [
        ("kenney-mini/character-male-a.glb", "head_mesh", ()),
        (
            "kaykit-adventurers/Barbarian.glb",
            "Barbarian_Head",
            ("Barbarian_Hat", "Barbarian_Head_1"),
        ),
    ],
)
def test_a_toys_head_turns_as_the_clips_head(
    shared_data, model: str, head: str, riders: tuple[str, ...], clip: str
) -> None:
    """The Kenney mini's head had taken the clip's spine, the Barbarian's its
    lower back, and the Barbarian's hat the clip's neck (it slid on the head,
    rigeval's dislocation 4 % of the height walking). The head takes a clip
    joint of the neck or head, and what sits on it follows it."""
    details = rig_model(split(load_scene(shared_data / "meshes" / model), "islands"))
    an = animate(details, load_motion(shared_data / "motion" / "clips" / clip))
    src = dict(zip(an.rig.joint_names, an.mapping.source_names, strict=True))
    assert "neck" in src[head].lower() or "head" in src[head].lower(), src
    for name in riders:
        assert src[name] == "", src


def test_a_head_on_a_neck_keeps_both() -> None:
    """A robot whose head (a third of its surface) stands on a small neck piece:
    the neck takes the clip's neck and the head the clip's head, where a hat
    on a head follows the head."""
    clip = person()
    names = ["hips", "chest", "neck", "head"]
    parents = [-1, 0, 1, 2]
    pos = [[0, 0.5, 0], [0, 0.6, 0], [0, 0.8, 0], [0, 0.86, 0]]
    tips = [[0, 0.6, 0], [0, 0.8, 0], [0, 0.86, 0], [0, 1.0, 0]]
    share = [0.15, 0.2, 0.02, 0.3]
    for side, x in (("L", 1.0), ("R", -1.0)):
        names += [f"arm{side}", f"leg{side}"]
        parents += [1, 0]
        pos += [[0.15 * x, 0.75, 0], [0.1 * x, 0.48, 0]]
        tips += [[0.5 * x, 0.75, 0], [0.1 * x, 0.0, 0.05]]
        share += [0.0825, 0.0825]
    rig = stick_tree(names, parents, pos, tips, share)
    low, low_parents, comps = one_limb_per_joint(rig)
    got = dict(
        zip(rig.names, map_skeletons(rig, low, low_parents, comps, clip).source_names, strict=True)
    )
    assert got["neck"] == "neck" and got["head"] == "head", got


def test_mirror_twins_win_or_give_way_together(shared_data) -> None:
    """In walk01's chosen pose (mid-stride, off its mirror) the Enemy_Large_Gun's
    left back plate fitted the clip's left arm better per node than its left gun
    pod, and its right gun pod the right arm better than its right back plate:
    one side's arm was a plate, the other's a pod (semantic agreement 0.824).
    Twins are ranked by their mean cost: the clip's arms drive two rig limbs
    that mirror each other."""
    model = shared_data / "meshes" / "quaternius-cyberpunk" / "Enemy_Large_Gun.glb"
    details = rig_model(split(load_scene(model), "islands"))
    an = animate(details, load_motion(shared_data / "motion" / "clips" / "walk01.bvh"))
    src = an.mapping.source_names
    pos = an.rig.joint_positions
    lo, hi = details.rig.model.scene.bbox
    height = float(hi[1] - lo[1])
    left, right = src.index("LeftArm"), src.index("RightArm")
    mirrored = pos[right] * np.array([-1.0, 1.0, 1.0])
    assert np.abs(pos[left] - mirrored).max() < 0.02 * height, (pos[left], pos[right])


@pytest.mark.parametrize("seed", [6, 8])
def test_ears_under_a_hat_are_no_arms(shared_data, tmp_path, seed) -> None:
    """The zoo's seeds 6 and 8: a ball head about twice the torso's height
    with ears on its sides and an antenna (and, seed 8, a hat) above it, the
    arms leaving the torso below. In the kick the ears fit the clip's raised
    arms better than the arms do (16.1 against 23.0 on seed 8), and the rule
    that gives the head's limbs no clip limb read the antenna or hat as the
    trunk's top. The arms leave the trunk at the torso, the ears above it at
    the head: the ears follow the head and the arms take the clip's arms."""
    from conftest import load_benchmark

    zoo = load_benchmark("quality_zoo")
    glb, _gt, ch = zoo.write_character(seed, tmp_path)
    assert ch.description["ears"] and ch.description["antenna"]
    details = rig_model(split(load_scene(glb), "islands"))
    an = animate(details, load_motion(shared_data / "motion" / "clips" / "bandai_kick.bvh"))
    src = dict(zip(an.rig.joint_names, an.mapping.source_names, strict=True))
    ears = [n for n in src if n.startswith("ear_")]
    arms = [n for n in src if n.startswith(("upperarm_", "lowerarm_", "hand_"))]
    assert ears and arms
    assert all(src[n] == "" for n in ears), src
    for side in ("L", "R"):
        driven = [src[n] for n in arms if n.endswith(side) and src[n]]
        assert driven and all(joint_side(s) == side and "Leg" not in s for s in driven), src


def test_a_tail_is_no_spine(shared_data, tmp_path) -> None:
    """The zoo's seed 10 has a tail of two pieces behind its hips and a neck
    under its ball head. Both are branches on the mirror plane; the tail had
    taken the clip's lower back and neck. The clip's trunk rises from its
    hips to its head, and only the rig's branch through its top follows it."""
    from conftest import load_benchmark

    zoo = load_benchmark("quality_zoo")
    glb, _gt, ch = zoo.write_character(10, tmp_path)
    assert ch.description["tail"] == 2 and ch.description["neck"]
    details = rig_model(split(load_scene(glb), "islands"))
    an = animate(details, load_motion(shared_data / "motion" / "clips" / "cmu_12_01_walk.bvh"))
    src = dict(zip(an.rig.joint_names, an.mapping.source_names, strict=True))
    assert src["tail1"] == "" and src["tail2"] == "", src
    assert src["neck"] == "Neck", src


def test_a_head_on_a_neck_of_its_own_turns_on_it(shared_data, tmp_path) -> None:
    """The zoo's seed 10: a ball head on a neck cylinder an eighth of its
    surface. The branch matching gave both the clip's neck, so the head
    followed the neck; a head that stands on a neck takes a clip joint of the
    clip's head below the neck's."""
    from conftest import load_benchmark

    zoo = load_benchmark("quality_zoo")
    glb, _gt, _ch = zoo.write_character(10, tmp_path)
    details = rig_model(split(load_scene(glb), "islands"))
    an = animate(details, load_motion(shared_data / "motion" / "clips" / "cmu_12_01_walk.bvh"))
    src = dict(zip(an.rig.joint_names, an.mapping.source_names, strict=True))
    assert src["neck"] == "Neck", src
    assert src["head"] in ("Neck1", "Head"), src


@pytest.mark.parametrize("name", ["Knight", "Barbarian"])
def test_what_a_forearm_holds_turns_as_the_clip_hand(shared_data, name) -> None:
    """The KayKit adventurers' shields hang from the forearm as joints of their
    own (usdrig.rig.clustering: an object in one hand). The joint below the
    forearm is a hand or held in one: in a clip with fingers it takes the
    clip's hand, not a finger (the shields had taken the dance's pinky and
    turned with its curl)."""
    model = shared_data / "meshes" / "kaykit-adventurers" / f"{name}.glb"
    details = rig_model(split(load_scene(model), "islands"))
    an = animate(details, load_motion(shared_data / "motion" / "clips" / "jesse_dance.bvh"))
    src = dict(zip(an.rig.joint_names, an.mapping.source_names, strict=True))
    held = [n for n in src if n.rsplit("/", 1)[-1] in ("Spike_Shield", "Barbarian_Round_Shield")]
    assert held, sorted(src)
    for n in held:
        assert src[n] == "LeftHand", (n, src[n])
