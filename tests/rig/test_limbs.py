"""Legs and arms inside one connected part (usdrig.rig.limbs).

The figure is built of voxels: every voxel face on the figure's surface is two
triangles over shared lattice corners, so a voxel region is one connected,
welded part. Its trousers hold both legs and the hips, its torso both T-posed
arms and the chest; its boots and head are parts of their own.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import load_benchmark, run_usdrig
from usdrig import api
from usdrig.rig.build import RigOptions, rig_model
from usdrig.rig.components import Model
from usdrig.rig.limbs import split_limbs
from usdrig.rig.sampling import sample_components
from usdrig.rig.symmetry import sides_twins_and_plane

bench = load_benchmark("bench_limbs")
figure = bench.figure


def _split(model: Model, plane: float = 4.0):
    samples = sample_components(model)
    lo, hi = model.scene.bbox
    _s, _t, axis, mid = sides_twins_and_plane(
        samples.centroid, samples.area, float(np.linalg.norm(hi - lo))
    )
    assert axis == 0 and mid == pytest.approx(plane, abs=0.05)
    return split_limbs(model, samples, axis, mid, 1, float(hi[1] - lo[1]))


def _extent(model: Model, component: int) -> tuple[np.ndarray, np.ndarray]:
    scene = model.scene
    p = scene.points[scene.triangles[model.tri_component == component]].reshape(-1, 3)
    return p.min(axis=0), p.max(axis=0)


def test_the_trousers_legs_and_the_torsos_arms_become_parts_of_their_own() -> None:
    model = figure()
    assert model.n_components == 5
    found = _split(model)
    assert found is not None
    assert found.model.n_components == 9
    kinds = sorted(kind for _c, kind, _k in found.limbs)
    assert kinds == ["arm", "arm", "leg", "leg"]
    for _c, kind, k in found.limbs:
        lo, hi = _extent(found.model, k)
        if kind == "leg":
            # up to the crotch (y = 10; the sweep's levels are 2 % of the
            # height apart), on one side of the plane
            assert lo[1] == pytest.approx(3.0) and 9.0 <= hi[1] <= 10.0
            assert hi[0] <= 3.0 or lo[0] >= 5.0
        else:
            # from the shoulder out (the torso is x 1 to 7)
            assert hi[0] <= 1.0 or lo[0] >= 7.0
            assert lo[1] >= 16.0
        # the collapse keeps it apart from the rest of its part
        same = np.flatnonzero(found.source == found.source[k])
        rest = same[found.apart[same] % 2 == 0]
        assert found.apart[k] % 2 == 1 and found.apart[rest].tolist() == [found.apart[k] - 1]
    # every triangle keeps its part or a piece of it
    assert np.array_equal(found.source[found.model.tri_component], model.tri_component)


def test_no_split_without_two_legs_two_arms_or_a_mirror_plane() -> None:
    assert _split(figure(arms=False, legs=False)) is None
    only_legs = _split(figure(arms=False))
    assert only_legs is not None
    assert sorted(kind for _c, kind, _k in only_legs.limbs) == ["leg", "leg"]
    model = figure()
    samples = sample_components(model)
    assert split_limbs(model, samples, -1, 0.0, 1, 21.0) is None


def test_the_rig_gives_each_limb_its_own_joint_off_the_rest() -> None:
    model = figure()
    res = rig_model(model)
    rig = res.rig
    # (the arms are cut again at the elbow: tests/rig/test_elbows.py)
    info = [x for x in rig.info["limbs"] if x[1] != "forearm"]
    assert len(info) == 4
    joints = {rig.component_joint[k] for _c, _kind, k in info}
    assert len(joints) == 4
    rest = {rig.component_joint[k] for k in range(rig.model.n_components)} - joints
    for _c, _kind, k in info:
        j = int(rig.component_joint[k])
        assert rig.joint_parents[j] >= 0 and rig.joint_parents[j] in rest | joints
    # a leg pivots at the crotch, beside the plane; an arm at the shoulder
    for _c, kind, k in info:
        p = rig.joint_positions[int(rig.component_joint[k])]
        if kind == "leg":
            assert 9.0 - 0.1 <= p[1] <= 10.0 and abs(p[0] - 4.0) > 1.0
        else:
            assert p[1] == pytest.approx(16.5, abs=0.6) and abs(p[0] - 4.0) == pytest.approx(
                3.0, abs=0.6
            )
    # without the rule the trousers and the torso are one rigid part each
    plain = rig_model(model, RigOptions(limbs=False)).rig
    assert plain.model.n_components == 5 and plain.info["limbs"] == []


@pytest.mark.parametrize("model", ["Soldier.glb", "Medieval.glb"])
def test_a_modular_woman_walks_with_her_legs_and_arms(
    shared_data: Path, tmp_path: Path, model: str
) -> None:
    # Before: her trousers (both legs and the hips) and her torso (both arms,
    # T-posed) were one part each, driven by the clip's hips and back; only her
    # boots walked, and a holster on the thigh took the clip's thumb.
    src = shared_data / "meshes" / "quaternius-modular-women" / model
    clip = shared_data / "motion" / "clips" / "cmu_12_01_walk.bvh"
    said: list[str] = []
    res = api.rig(src, clip, output=tmp_path / "out.usda", progress=said.append)
    (cut,) = [m for m in said if m.startswith("limbs inside one part")]
    assert "2 arms" in cut and "2 legs" in cut
    rig = res.animated.rig
    mapping = res.animated.mapping
    driven = {}
    for _c, kind, k in rig.info["limbs"]:
        j = int(rig.component_joint[k])
        side = "Left" if rig.joint_positions[j][0] > 0 else "Right"
        src_joint = mapping.source[j]
        assert src_joint >= 0, f"{kind} joint {rig.joint_names[j]} follows its parent"
        driven[(kind, side)] = mapping.motion_joints[src_joint]
    assert {k: v for k, v in driven.items() if k[0] == "leg"} == {
        ("leg", "Left"): "LeftUpLeg",
        ("leg", "Right"): "RightUpLeg",
    }
    # her arms are cut again at the elbow (usdrig.rig.elbows): the upper arm takes
    # the clip's upper arm, or its clavicle where the walk's positions put it there
    # (the Soldier), and the forearm the clip joint below it
    for side in ("Left", "Right"):
        upper, fore = driven[("arm", side)], driven[("forearm", side)]
        assert (upper, fore) in {
            (f"{side}Arm", f"{side}ForeArm"),
            (f"{side}Shoulder", f"{side}Arm"),
        }


@settings(max_examples=12, deadline=None, derandomize=True)
@given(
    leg=st.integers(5, 9),
    arm=st.integers(5, 9),
    gap=st.sampled_from([2, 4]),
    dx=st.floats(-50.0, 50.0),
    dy=st.floats(-50.0, 50.0),
)
def test_any_such_figure_splits_alike_wherever_it_stands(
    leg: int, arm: int, gap: int, dx: float, dy: float
) -> None:
    """Legs up to the crotch and arms from the torso's side, on figures of other
    proportions, and the same triangles moved anywhere."""
    here = _split(figure(leg=leg, arm=arm, gap=gap))
    there = _split(figure(leg=leg, arm=arm, gap=gap, offset=(dx, dy, 0.0)), plane=4.0 + dx)
    assert here is not None and there is not None
    assert sorted(kind for _c, kind, _k in here.limbs) == ["arm", "arm", "leg", "leg"]
    lo, hi = 4 - gap // 2 - 2, 4 + gap // 2 + 2
    for _c, kind, k in here.limbs:
        a, b = _extent(here.model, k)
        if kind == "leg":
            assert a[1] == pytest.approx(3.0) and 3 + leg - 1 <= b[1] <= 3 + leg
        else:
            assert b[0] <= lo or a[0] >= hi
    assert np.array_equal(here.model.tri_component, there.model.tri_component)
    assert [x[1:] for x in here.limbs] == [x[1:] for x in there.limbs]


def test_a_figure_with_one_arm_keeps_it_on_its_torso() -> None:
    """Both sides must narrow: a lone arm is no pair of mirror twins. (This
    figure's torso, the largest part, is so lopsided that the plane search
    finds the front-back plane instead; the arm stays on the torso either way.)"""
    model = figure(one_arm=True)
    samples = sample_components(model)
    lo, hi = model.scene.bbox
    _s, _t, axis, mid = sides_twins_and_plane(
        samples.centroid, samples.area, float(np.linalg.norm(hi - lo))
    )
    found = split_limbs(model, samples, axis, mid, 1, float(hi[1] - lo[1]))
    assert found is None or "arm" not in {kind for _c, kind, _k in found.limbs}
    # on the left-right plane the legs are found and the arm is not
    found = split_limbs(model, samples, 0, 4.0, 1, float(hi[1] - lo[1]))
    assert found is not None
    assert sorted(kind for _c, kind, _k in found.limbs) == ["leg", "leg"]


def test_inspect_says_which_limbs_the_rig_will_cut_out(shared_data: Path) -> None:
    soldier = shared_data / "meshes" / "quaternius-modular-women" / "Soldier.glb"
    george = shared_data / "meshes" / "quaternius-mech" / "George.glb"
    for path, expect in ((soldier, ["arm", "arm", "leg", "leg"]), (george, [])):
        proc = run_usdrig("inspect", path, "--json")
        assert proc.returncode == 0, proc.stderr
        rep = json.loads(proc.stdout)
        assert sorted(x["limb"] for x in rep["limbs"]) == expect
    text = run_usdrig("inspect", soldier).stdout
    (line,) = [ln for ln in text.splitlines() if ln.strip().startswith("limbs to cut")]
    assert "2 arms" in line and "2 legs" in line


def test_every_piece_cut_out_of_a_part_hangs_from_its_rest() -> None:
    """The tree joins each piece to the rest of its part first (build_tree's
    cuts), however many pieces the part lost (a torso its two arms). Tried
    with a head cut off Medieval's torso too (docs/rigging.md), the head had
    hung from her right upper arm, whose shoulder piece her hood rests on."""
    from usdrig.rig.build import _cut_pairs

    # components 0 (the torso's rest), 1 and 2 (arms), 3 (head), 4 (a hood on
    # the head), 5 (a part cut nowhere); clusters: the hood joined the head
    labels = np.array([0, 1, 2, 3, 3, 4])
    apart = np.array([0, 1, 1, 1, -1, -1])
    assert sorted(_cut_pairs(labels, apart)) == [(0, 1), (0, 2), (0, 3)]
    # a piece merged into its rest's cluster pairs with nothing
    assert _cut_pairs(np.array([0, 0, 1]), np.array([0, 1, -1])) == []
