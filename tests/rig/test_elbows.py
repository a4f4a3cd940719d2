"""Elbows inside one-part arms (usdrig.rig.elbows), on the voxel figure of
tests/rig/test_limbs.py: its T-posed arms are cut out of its torso, and an arm
long enough to bend is cut again at the elbow."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import load_benchmark
from usdrig.io import load_scene
from usdrig.rig.build import RigOptions, _apart_columns, rig_model
from usdrig.rig.components import split
from usdrig.rig.elbows import ELBOW_AT

figure = load_benchmark("bench_limbs").figure


def _x_extent(rig, component: int) -> tuple[float, float]:
    m = rig.model
    p = m.scene.points[m.scene.triangles[m.tri_component == component]].reshape(-1, 3)
    return float(p[:, 0].min()), float(p[:, 0].max())


def test_an_arm_seven_times_as_long_as_thick_bends_at_its_elbow() -> None:
    rig = rig_model(figure(arm=7)).rig
    kinds = sorted(kind for _c, kind, _n in rig.info["limbs"])
    assert kinds == ["arm", "arm", "forearm", "forearm", "leg", "leg"]
    arms = {n for _c, kind, n in rig.info["limbs"] if kind == "arm"}
    for _c, kind, n in rig.info["limbs"]:
        if kind != "forearm":
            continue
        lo, hi = _x_extent(rig, n)
        # the arm runs 7 voxels out from the torso's side (x = 7 or x = 1); the
        # forearm starts on the first voxel with a triangle past 0.42 of it (a
        # voxel face's two triangles have their middles 1/3 and 2/3 across it)
        first = np.ceil(ELBOW_AT * 7.0 - 2.0 / 3.0)
        if lo > 4.0:
            assert lo == pytest.approx(7.0 + first) and hi == pytest.approx(14.0)
        else:
            assert hi == pytest.approx(1.0 - first) and lo == pytest.approx(-6.0)
        # its joint hangs from the upper arm's, the piece left of the arm
        j = rig.component_joint[n]
        parent = rig.joint_parents[j]
        upper = [a for a in arms if rig.component_joint[a] == parent]
        assert len(upper) == 1
        # and pivots where the two meet, at the cut
        assert abs(rig.joint_positions[j][0] - (lo if lo > 4.0 else hi)) <= 1.0


def test_a_stub_arm_does_not_bend_and_the_option_turns_the_cut_off() -> None:
    # four voxels long, two thick: 2.0 times as long as thick, under 2.2
    stub = rig_model(figure(arm=4)).rig
    assert "forearm" not in {kind for _c, kind, _n in stub.info["limbs"]}
    off = rig_model(figure(arm=7), RigOptions(elbows=False)).rig
    assert "forearm" not in {kind for _c, kind, _n in off.info["limbs"]}
    assert off.n_joints == stub.n_joints  # the same figure's joints but the two elbows
    assert rig_model(figure(arm=7)).rig.n_joints == off.n_joints + 2


def test_the_cut_is_the_same_on_the_figure_moved_and_in_another_run() -> None:
    a = rig_model(figure(arm=7)).rig
    b = rig_model(figure(arm=7, offset=(30.0, 5.0, -2.0))).rig
    assert a.joint_names == b.joint_names
    assert np.array_equal(a.component_joint, b.component_joint)
    assert np.allclose(a.joint_positions + np.array([30.0, 5.0, -2.0]), b.joint_positions)
    again = rig_model(figure(arm=7)).rig
    assert np.array_equal(a.joint_positions, again.joint_positions)


def test_each_set_of_apart_groups_keeps_its_own_group_numbers() -> None:
    # two sets that both number their groups from 0: the collapse reads a group
    # by its number, so the second set's groups follow the first's
    first = np.array([0, 1, -1, -1])
    second = np.array([-1, 0, 1, 0])
    both = _apart_columns(first, None, second)
    assert both.shape == (4, 2)
    assert both[:, 0].tolist() == [0, 1, -1, -1]
    assert both[:, 1].tolist() == [-1, 2, 3, 2]
    # a (C, K) set counts as K sets
    three = _apart_columns(np.column_stack([first, second]), first)
    assert three[:, 2].tolist() == [4, 5, -1, -1]
    assert _apart_columns(None, None) is None
    assert _apart_columns(first).tolist() == first.tolist()


@pytest.mark.parametrize(
    ("model", "elbows"),
    [
        ("quaternius-platformer/Character.glb", 2),
        ("kaykit-adventurers/Knight.glb", 2),
        ("kaykit-adventurers/Barbarian.glb", 2),
        ("quaternius-modular-women/Soldier.glb", 2),
        ("quaternius-modular-women/Medieval.glb", 2),
        # block arms, which their artists do not bend (2.07 and 1.62 times as
        # long as thick), and a robot with gun barrels for arms
        ("kenney-mini/character-male-a.glb", 0),
        ("kenney-platformer/character.glb", 0),
        ("quaternius-cyberpunk/Enemy_Large_Gun.glb", 0),
    ],
)
def test_the_shared_characters_whose_artists_bend_their_one_part_arms(
    shared_data, model: str, elbows: int
) -> None:
    rig = rig_model(split(load_scene(shared_data / "meshes" / model))).rig
    forearms = [n for _c, kind, n in rig.info["limbs"] if kind == "forearm"]
    assert len(forearms) == elbows
    for n in forearms:
        # a forearm's joint hangs from its upper arm's, the rest of the part it
        # was cut from (the same prim of the file), which is no root
        j = rig.component_joint[n]
        parent = rig.joint_parents[j]
        assert parent > 0
        same_prim = rig.model.component_prim == rig.model.component_prim[n]
        assert (rig.component_joint[same_prim] == parent).any()


def _elbowed_arms(shared_data, model: str, clip: str) -> list[tuple[str, str]]:
    """The clip joints driving each upper arm and forearm the rig cut at the
    elbow, in the main job's mapping of *model* (under meshes/) onto *clip*."""
    from usdrig.io import load_motion
    from usdrig.motion.animate import animate

    details = rig_model(split(load_scene(shared_data / "meshes" / model)))
    an = animate(details, load_motion(shared_data / "motion" / "clips" / clip))
    rig = an.rig
    src = dict(zip(rig.joint_names, an.mapping.source_names, strict=True))
    out = []
    for _c, kind, n in details.rig.info["limbs"]:
        if kind == "forearm":
            name = details.rig.joint_names[details.rig.component_joint[n]]
            upper = rig.joint_names[rig.joint_parents[rig.joint_names.index(name)]]
            out.append((src[upper], src[name]))
    return out


def test_the_quaternius_characters_arms_bend_with_the_kicks_elbows(shared_data) -> None:
    """In the Bandai kick's guard the fists come up: the upper arms take the clip's
    upper arms and the forearms (with the fists) its lower arms."""
    arms = _elbowed_arms(shared_data, "quaternius-platformer/Character.glb", "bandai_kick.bvh")
    assert len(arms) == 2
    for upper, fore in arms:
        assert fore.startswith("LowerArm_"), arms
        assert upper == fore.replace("LowerArm_", "UpperArm_"), arms


@settings(max_examples=6, deadline=None, derandomize=True)
@given(
    arm=st.integers(5, 9),
    gap=st.sampled_from([2, 4]),
    dx=st.floats(-50.0, 50.0),
    dy=st.floats(-50.0, 50.0),
)
def test_any_such_arm_bends_at_the_same_share_of_its_length(
    arm: int, gap: int, dx: float, dy: float
) -> None:
    """Arms 5 to 9 voxels long, two thick (2.5 to 4.5 times as long as thick), on
    figures of either crotch width, anywhere: the forearm is the arm's triangles whose
    middles lie beyond 0.42 of its length, on both sides alike."""
    rig = rig_model(figure(arm=arm, gap=gap, offset=(dx, dy, 0.0))).rig
    forearms = [n for _c, kind, n in rig.info["limbs"] if kind == "forearm"]
    assert len(forearms) == 2
    side = 4 + gap // 2 + 2  # the torso's right side; the plane is x = 4
    # the first voxel with a triangle past the cut: a voxel face's two triangles
    # have their middles a third and two thirds of the way across it
    first = int(np.ceil(ELBOW_AT * arm - 2.0 / 3.0))
    ends = sorted(_x_extent(rig, n) for n in forearms)
    assert ends[1] == pytest.approx((side + first + dx, side + arm + dx), abs=1e-6)
    mirrored = (8 - ends[1][1] + 2 * dx, 8 - ends[1][0] + 2 * dx)
    assert ends[0] == pytest.approx(mirrored, abs=1e-6)


@pytest.mark.parametrize("clip", ["cmu_12_01_walk.bvh", "bandai_kick.bvh", "jesse_dance.bvh"])
def test_an_elbowed_arm_takes_the_clips_upper_arm_and_forearm(shared_data, clip: str) -> None:
    """By position the KayKit Knight's shoulders, under its big helmet, had taken
    the clip's clavicles in all three clips (its forearms the clip's forearms). The
    rig cut its arms at the elbow, so the forearm takes the clip joint its name
    calls the forearm and the upper arm the joint above it."""
    arms = _elbowed_arms(shared_data, "kaykit-adventurers/Knight.glb", clip)
    assert len(arms) == 2
    for upper, fore in arms:
        assert re.search("ForeArm|LowerArm", fore), arms
        assert re.search("(Left|Right)Arm$|UpperArm_", upper), arms


def _two_part_arms(forearm: int) -> object:
    """A voxel figure whose T-posed arms are an upper arm 6 voxels long and two
    thick (3 times as long as thick) and, with *forearm* > 0, a forearm of that
    many voxels continuing it outwards, each a part of its own; legs, torso and
    head of their own too. Its mirror plane is x = 4."""
    bench = load_benchmark("bench_limbs")
    box = bench.box
    regions = [box(1, 3, 0, 8), box(5, 7, 0, 8), box(1, 7, 8, 16), box(2, 6, 16, 19)]
    regions += [box(7, 13, 13, 15), box(-5, 1, 13, 15)]  # upper arms
    if forearm:
        regions += [box(13, 13 + forearm, 13, 15), box(1 - 6 - forearm, -5, 13, 15)]
    # each region apart from the next by a hair
    return bench.voxel_model([(vox, (0.0, 0.02 * k, 0.0)) for k, vox in enumerate(regions)])


def test_an_upper_arm_with_a_forearm_of_its_own_is_not_cut_again() -> None:
    """The arm already bends where its forearm meets it. Cutting the upper arm at
    0.42 of its own length had put a second elbow in mid upper arm (a procedural
    toy of benchmarks/quality_zoo.py, seed 17, whose halves of the upper arms then
    joined the torso on one side and stayed a limb on the other)."""
    rig = rig_model(_two_part_arms(forearm=6)).rig
    assert "forearm" not in {kind for _c, kind, _n in rig.info["limbs"]}
    model = rig.model
    for upper, fore in ((4, 6), (5, 7)):
        comps_u = np.flatnonzero(model.component_prim == upper)
        comps_f = np.flatnonzero(model.component_prim == fore)
        ju = np.unique(rig.component_joint[comps_u])
        jf = np.unique(rig.component_joint[comps_f])
        assert ju.size == 1 and jf.size == 1 and ju[0] != jf[0]
        assert rig.joint_parents[jf[0]] == ju[0]  # the forearm hangs from the upper arm
        assert (
            rig.joint_parents[ju[0]]
            == rig.component_joint[np.flatnonzero(model.component_prim == 2)[0]]
        )
    # the same upper arms without forearms are whole arms, and bend
    alone = rig_model(_two_part_arms(forearm=0)).rig
    assert sorted(kind for _c, kind, _n in alone.info["limbs"]).count("forearm") == 2


def test_a_box_arm_of_twelve_triangles_has_no_elbow_to_bend_at() -> None:
    """Each long face of a box arm is two triangles from shoulder to hand: cut at
    the elbow they would stretch across it as it bends (the Kenney blocky
    character's arms bent as fans of spikes). The same arms built of voxels,
    with corners all along them, bend."""
    lo = [[-1, 2, -0.5], [0.2, 0, -0.3], [-0.8, 0, -0.3], [-0.6, 5, -0.5]]
    hi = [[1, 5, 0.5], [0.8, 2, 0.3], [-0.2, 2, 0.3], [0.6, 6.2, 0.5]]
    lo += [[1, 4.2, -0.25], [-3, 4.2, -0.25]]  # T-posed arms 2 long, 0.5 thick
    hi += [[3, 4.7, 0.25], [-1, 4.7, 0.25]]
    boxes = load_benchmark("bench_contact").boxes_model(np.array(lo, float), np.array(hi, float))
    rig = rig_model(boxes).rig
    assert "forearm" not in {kind for _c, kind, _n in rig.info["limbs"]}
    assert "forearm" in {kind for _c, kind, _n in rig_model(figure(arm=7)).rig.info["limbs"]}
