"""Which way the model faces: the convention, --facing, and the mirror plane's say."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdSkel

from conftest import load_benchmark, run_usdrig, wrapped_glb
from usdrig import api, demo
from usdrig.cli import FACING_CHOICES
from usdrig.motion.trees import FACINGS, default_facing, model_facing, model_to_canonical


def turn(deg: float) -> np.ndarray:
    """4x4 turn about +Y (column vectors)."""
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    m = np.eye(4)
    m[0, 0], m[0, 2], m[2, 0], m[2, 2] = c, s, -s, c
    return m


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> tuple[Path, Path]:
    robot, walk = demo.write_demo_inputs(tmp_path_factory.mktemp("inputs"))
    return Path(robot), Path(walk)


def joint_world(stage_path: Path, times: list[float]) -> np.ndarray:
    """(T, K, 3) world positions of the Skeleton's joints at *times*."""
    stage = Usd.Stage.Open(str(stage_path))
    skel = next(UsdSkel.Skeleton(p) for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton))
    query = UsdSkel.Cache().GetSkelQuery(skel)
    out = []
    for t in times:
        xf = np.array(query.ComputeJointSkelTransforms(Usd.TimeCode(t))).reshape(-1, 4, 4)
        out.append(xf[:, 3, :3])  # row vectors: translation in the last row
    return np.array(out)


@pytest.mark.parametrize("facing", [f for f in FACINGS if f != "auto"])
@pytest.mark.parametrize("up", ["Y", "Z"])
def test_model_to_canonical_turns_front_to_z_and_up_to_y(up: str, facing: str) -> None:
    if facing[-1] == up:
        with pytest.raises(ValueError, match="up axis"):
            model_to_canonical(up, facing)
        return
    m = model_to_canonical(up, facing)
    assert np.allclose(m @ m.T, np.eye(3)) and np.linalg.det(m) == pytest.approx(1.0)
    axis = {"X": 0, "Y": 1, "Z": 2}
    front, upv = np.zeros(3), np.zeros(3)
    front[axis[facing[-1]]] = -1.0 if facing[0] == "-" else 1.0
    upv[axis[up]] = 1.0
    assert np.allclose(m @ front, [0, 0, 1]) and np.allclose(m @ upv, [0, 1, 0])


def test_the_command_line_offers_every_facing() -> None:
    assert FACING_CHOICES == FACINGS


def test_the_conventions() -> None:
    # glTF's front is +Z; a Z-up stage's front is -Y (as before: +Y became -Z)
    assert default_facing("Y") == "+Z" and default_facing("Z") == "-Y"
    assert np.allclose(model_to_canonical("Y"), np.eye(3))
    assert np.allclose(model_to_canonical("Z"), [[1, 0, 0], [0, 0, 1], [0, -1, 0]])


def boxes(parts: list[tuple[tuple[float, float, float], tuple[float, float, float]]]):
    """Points and triangles of axis-aligned boxes (size, centre)."""
    size = np.array([p[0] for p in parts], float)
    centre = np.array([p[1] for p in parts], float)
    scene = load_benchmark("bench_contact").boxes_model(centre - size / 2, centre + size / 2).scene
    return scene.points, scene.triangles


def figure(foot_reach: float) -> tuple[np.ndarray, np.ndarray]:
    """A box figure facing +X (Y up): its feet reach *foot_reach* ahead of its legs."""
    return boxes(
        [
            ((0.3, 0.8, 0.6), (0.0, 1.2, 0.0)),  # torso
            ((0.35, 0.4, 0.4), (0.0, 1.8, 0.0)),  # head
            *[((0.2, 0.7, 0.2), (0.0, 0.45, z)) for z in (-0.15, 0.15)],  # legs
            *[((0.2 + foot_reach, 0.1, 0.2), (foot_reach / 2, 0.05, z)) for z in (-0.15, 0.15)],
        ]
    )


@pytest.mark.parametrize(
    ("scores", "reach", "expect", "how"),
    [
        ((1.0, 0.0, 0.9), 0.2, "+Z", "convention"),  # the plane across X wins: as glTF says
        # across Z, but not by the margin: the feet, leaning along X, decide
        ((0.8, 0.0, 1.0), 0.2, "+X", "feet, with the mirror plane"),
        ((0.8, 0.0, 1.0), -0.2, "-X", "feet, with the mirror plane"),
        ((0.8, 0.0, 1.0), 0.0, "+Z", "convention"),  # ... and feet that do not lean
        ((0.5, 0.0, 1.0), 0.2, "+X", "mirror plane and feet"),
        ((0.5, 0.0, 1.0), -0.2, "-X", "mirror plane and feet"),
        ((0.5, 0.0, 1.0), 0.0, "+X", "mirror plane; its feet do not tell its front from its back"),
    ],
)
def test_the_mirror_plane_says_along_which_axis_and_the_feet_which_way(
    scores: tuple[float, float, float], reach: float, expect: str, how: str
) -> None:
    pts, tris = figure(reach)
    assert model_facing(pts, tris, "Y", np.array(scores)) == (expect, how)


def test_feet_leaning_forward_on_the_conventions_axis_keep_it() -> None:
    # The same figure facing +Z, with planes that would let the feet decide:
    # its feet lean along Z, not X, so it keeps the convention.
    pts, tris = figure(0.2)
    pts = pts @ turn(-90)[:3, :3].T
    assert model_facing(pts, tris, "Y", np.array([0.8, 0.0, 1.0])) == ("+Z", "convention")


def test_a_z_up_figure_faces_minus_y_or_along_x() -> None:
    pts, tris = figure(0.2)
    zup = pts[:, [0, 2, 1]] * np.array([1.0, -1.0, 1.0])  # (x, y, z) -> (x, -z, y)
    assert model_facing(zup, tris, "Z", np.array([1.0, 0.9, 0.0])) == ("-Y", "convention")
    assert model_facing(zup, tris, "Z", np.array([0.5, 1.0, 0.0])) == (
        "+X",
        "mirror plane and feet",
    )


def test_a_turned_model_walks_as_the_original_turned(inputs, tmp_path: Path) -> None:
    robot, walk = inputs
    base = api.rig(robot, walk, output=tmp_path / "base.usdc")
    times = [0.0, 15.0, 30.0, 45.0]
    ref = joint_world(tmp_path / "base.usdc", times)
    for deg, facing in ((90, "+X"), (-90, "-X"), (180, "-Z")):
        m = turn(deg)
        glb = wrapped_glb(robot, m, tmp_path / f"robot_{deg}.glb")
        out = tmp_path / f"turned_{deg}.usdc"
        res = api.rig(glb, walk, output=out, options=api.Options(facing=facing))
        assert res.animated is not None and res.animated.rig_frame.facing_source == "given"
        assert res.mapping.source_names == base.mapping.source_names
        got = joint_world(out, times)
        assert np.allclose(got, ref @ m[:3, :3].T, atol=1e-4 * float(np.ptp(ref)))
        assert not any("taken to face" in w for w in res.warnings)


@pytest.mark.parametrize(("deg", "expect"), [(90, "+X"), (-90, "-X")])
def test_a_turned_character_is_found_turned(
    shared_data: Path, tmp_path: Path, deg: int, expect: str
) -> None:
    # George's mirror plane runs across X (1.0 of its area; 0.1 across Z): turned
    # a quarter, it runs across Z, and its feet point along +X or -X.
    george = shared_data / "meshes" / "quaternius-mech" / "George.glb"
    walk = shared_data / "motion" / "clips" / "cmu_12_01_walk.bvh"
    base = api.rig(george, walk)
    res = api.rig(wrapped_glb(george, turn(deg), tmp_path / "george.glb"), walk)
    assert res.animated is not None
    assert res.animated.rig_frame.facing == expect
    assert res.animated.rig_frame.facing_source == "mirror plane and feet"
    assert res.mapping.source_names == base.mapping.source_names
    assert any(f"taken to face {expect}" in w for w in res.warnings)


def test_a_half_turned_model_without_facing_swaps_its_sides(inputs, tmp_path: Path) -> None:
    # The convention cannot see a half turn: the mirror plane is the same. The
    # left limbs then take the clip's right ones, which --facing -Z undoes (above).
    robot, walk = inputs
    base = api.rig(robot, walk)
    glb = wrapped_glb(robot, turn(180), tmp_path / "robot_180.glb")
    res = api.rig(glb, walk)
    swapped = [
        s.replace("Left", "#").replace("Right", "Left").replace("#", "Right")
        for s in base.mapping.source_names
    ]
    assert res.mapping.source_names == tuple(swapped)
    assert res.mapping.source_names != base.mapping.source_names


def test_facing_the_up_axis_is_refused_in_one_line(inputs, tmp_path: Path) -> None:
    robot, walk = inputs
    out = tmp_path / "o.usda"
    proc = run_usdrig(robot, walk, out, "--facing", "+Y")
    assert proc.returncode != 0 and not out.exists()
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.startswith("usdrig: error")]
    assert len(lines) == 1 and "cannot face +Y" in lines[0], proc.stderr
    with pytest.raises(ValueError, match="facing"):
        api.Options(facing="forward")


def test_the_stage_records_the_facing_and_the_preview_looks_at_the_front(
    inputs, tmp_path: Path
) -> None:
    robot, walk = inputs
    base, turned = tmp_path / "base.usda", tmp_path / "turned.usda"
    api.rig(robot, walk, output=base)
    glb = wrapped_glb(robot, turn(90), tmp_path / "robot_90.glb")
    api.rig(glb, walk, output=turned, options=api.Options(facing="+X"))
    for path, expect in ((base, "+Z"), (turned, "+X")):
        stage = Usd.Stage.Open(str(path))
        skel = next(p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton))
        assert skel.GetAttribute("usdrig:facing").Get() == expect
    # The turned model's sheet is the original's: the views turn with its front.
    a = api.preview(base, frames=3, size=96).pixels.astype(np.float64)
    b = api.preview(turned, frames=3, size=96).pixels.astype(np.float64)
    assert a.shape == b.shape and np.abs(a - b).mean() < 1e-4  # pixels in [0, 1]
    # Told the file's convention instead, the front view sees the turned model's side.
    c = api.preview(turned, frames=3, size=96, facing="+Z").pixels.astype(np.float64)
    assert np.abs(a - c).mean() > 0.01


def test_inspect_says_which_way_the_model_faces(shared_data: Path, tmp_path: Path) -> None:
    george = shared_data / "meshes" / "quaternius-mech" / "George.glb"
    glb = wrapped_glb(george, turn(-90), tmp_path / "george.glb")
    for path, expect in ((george, ("+Z", "convention")), (glb, ("-X", "mirror plane and feet"))):
        proc = run_usdrig("inspect", path, "--json")
        assert proc.returncode == 0, proc.stderr
        rep = json.loads(proc.stdout)
        assert (rep["facing"]["axis"], rep["facing"]["from"]) == expect
