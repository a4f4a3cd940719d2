"""usdrig preview: pixels where the projection says, in the joint's colour; errors; files."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt

from usdrig.cli import main
from usdrig.preview import preview_stage
from usdrig.preview.raster import draw_segments, rasterize
from usdrig.preview.sheet import BACKGROUND, VIEWS, palette, to_screen

# -- stages built in code ------------------------------------------------------------------


def skinned_stage(
    path: Path,
    points: list[tuple[float, float, float]],
    faces: list[list[int]],
    joint_of_mesh: int = 1,
    animate: dict[float, tuple[Gf.Vec3f, Gf.Quatf]] | None = None,
) -> Path:
    """A SkelRoot with a two-joint Skeleton and one Mesh bound rigidly to *joint_of_mesh*.

    *animate*: time -> (translation, rotation) of joint 1 relative to joint 0.
    """
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    root = UsdSkel.Root.Define(stage, "/Root")
    stage.SetDefaultPrim(root.GetPrim())
    skel = UsdSkel.Skeleton.Define(stage, "/Root/Skel")
    skel.CreateJointsAttr(Vt.TokenArray(["a", "a/b"]))
    ident = Gf.Matrix4d(1.0)
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray([ident, ident]))
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray([ident, ident]))
    mesh = UsdGeom.Mesh.Define(stage, "/Root/Mesh")
    mesh.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*p) for p in points]))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([len(f) for f in faces]))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([i for f in faces for i in f]))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(True, 1).Set(Vt.IntArray([joint_of_mesh]))
    binding.CreateJointWeightsPrimvar(True, 1).Set(Vt.FloatArray([1.0]))
    binding.CreateGeomBindTransformAttr(ident)
    if animate:
        anim = UsdSkel.Animation.Define(stage, "/Root/Skel/Anim")
        anim.CreateJointsAttr(Vt.TokenArray(["a", "a/b"]))
        tr, rot, sc = (
            anim.CreateTranslationsAttr(),
            anim.CreateRotationsAttr(),
            anim.CreateScalesAttr(),
        )
        for t, (move, turn) in animate.items():
            tr.Set(Vt.Vec3fArray([Gf.Vec3f(0), move]), t)
            rot.Set(Vt.QuatfArray([Gf.Quatf(1), turn]), t)
            sc.Set(Vt.Vec3hArray([Gf.Vec3h(1), Gf.Vec3h(1)]), t)
        UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets(
            [anim.GetPath()]
        )
        stage.SetStartTimeCode(min(animate))
        stage.SetEndTimeCode(max(animate))
    stage.GetRootLayer().Save()
    return path


BOX_CORNERS = [(x, y, z) for x in (-0.3, 0.3) for y in (0.0, 1.0) for z in (-0.2, 0.2)]
BOX_FACES = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]


def inside_triangle(xy: np.ndarray, width: int, height: int) -> np.ndarray:
    """(height, width) bool: pixel centres inside or on triangle *xy* (3, 2), brute force."""
    jj, ii = np.mgrid[0:height, 0:width]
    p = np.stack([ii + 0.5, jj + 0.5], axis=-1)
    signs = []
    for k in range(3):
        a, b = xy[k], xy[(k + 1) % 3]
        signs.append((b[0] - a[0]) * (p[..., 1] - a[1]) - (b[1] - a[1]) * (p[..., 0] - a[0]))
    s = np.stack(signs)
    return (s >= -1e-9).all(axis=0) | (s <= 1e-9).all(axis=0)


def hull_mask(points: np.ndarray, width: int, height: int) -> np.ndarray:
    """Pixel centres inside the convex hull of 2-D *points*."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(points)
    jj, ii = np.mgrid[0:height, 0:width]
    p = np.stack([ii.ravel() + 0.5, jj.ravel() + 0.5, np.ones(ii.size)], axis=1)
    return ((p @ hull.equations.T) <= 1e-9).all(axis=1).reshape(height, width)


def colored(pixels: np.ndarray) -> np.ndarray:
    """Pixels of saturated colour: parts, not the grey floor, labels, borders or background."""
    return (pixels.max(axis=2) - pixels.min(axis=2)) > 0.08


# -- the rasteriser --------------------------------------------------------------------------


def test_rasterize_covers_exactly_the_pixel_centres_inside() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        xy = rng.uniform(-5, 45, (1, 3, 2))
        owner, _ = rasterize(xy, np.zeros((1, 3)), 40, 30)
        expected = inside_triangle(xy[0], 40, 30)
        assert np.array_equal(owner >= 0, expected)


def test_nearer_triangle_wins_whatever_the_order() -> None:
    a = np.array([[[2.0, 2.0], [30.0, 2.0], [2.0, 30.0]]])
    b = a + 3.0
    for order in ((0, 1), (1, 0)):
        xy = np.concatenate([a, b])[list(order)]
        depth = np.array([[0.0] * 3, [1.0] * 3])[list(order)]  # b is nearer
        owner, _ = rasterize(xy, depth, 40, 40)
        near = order.index(1)
        both = inside_triangle(a[0], 40, 40) & inside_triangle(b[0], 40, 40)
        assert (owner[both] == near).all()


def test_large_triangles_are_split_into_bounded_chunks(monkeypatch) -> None:
    from usdrig.preview import raster

    xy = np.array([[[0.0, 0.0], [200.0, 0.0], [0.0, 200.0]], [[5.0, 5.0], [150.0, 9.0], [9, 150]]])
    depth = np.array([[0.0] * 3, [1.0] * 3])
    whole, _ = rasterize(xy, depth, 200, 200)
    monkeypatch.setattr(raster, "CHUNK", 997)
    chunked, _ = rasterize(xy, depth, 200, 200)
    assert np.array_equal(whole, chunked)


def test_dashed_segments_leave_gaps() -> None:
    img = np.zeros((10, 40, 3), np.float32)
    draw_segments(img, np.array([[0.5, 5.5]]), np.array([[39.5, 5.5]]), np.ones(3), dash=4)
    row = img[5, :, 0] > 0
    assert row[:4].all() and not row[4:8].any() and row[8:12].all()


# -- stages ----------------------------------------------------------------------------------


def test_a_triangle_lands_where_its_projection_says_in_its_joints_colour(tmp_path: Path) -> None:
    path = skinned_stage(tmp_path / "tri.usda", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [[0, 1, 2]])
    res = preview_stage(path, views="front", size=64)
    fr = res.framing
    xy, _ = to_screen(np.array([(0, 0, 0), (1, 0, 0), (0, 1, 0)], float), 0, fr)
    expected = inside_triangle(xy, fr.width, fr.height)
    got = colored(res.pixels)
    assert expected.sum() > 500
    assert np.array_equal(got, expected)
    # The colour is joint 1's, shaded (the same factor on every channel).
    ratio = res.pixels[got] / palette(np.array([1]))[0]
    assert np.allclose(ratio, ratio[:, :1], atol=0.01)


def test_joint_colours_are_the_same_in_every_cell_and_differ_by_joint(tmp_path: Path) -> None:
    a = skinned_stage(tmp_path / "a.usda", BOX_CORNERS, BOX_FACES, joint_of_mesh=0)
    b = skinned_stage(tmp_path / "b.usda", BOX_CORNERS, BOX_FACES, joint_of_mesh=1)
    pa = preview_stage(a, views="front", size=64).pixels
    pb = preview_stage(b, views="front", size=64).pixels
    assert np.array_equal(colored(pa), colored(pb))
    assert not np.allclose(pa[colored(pa)], pb[colored(pb)])


def test_the_silhouette_of_a_posed_box_matches_its_projected_corners(tmp_path: Path) -> None:
    turn = Gf.Rotation(Gf.Vec3d(0, 0, 1), 30.0).GetQuat()
    anim = {
        0.0: (Gf.Vec3f(0), Gf.Quatf(1)),
        10.0: (
            Gf.Vec3f(0.5, 0.25, 0.0),
            Gf.Quatf(float(turn.GetReal()), Gf.Vec3f(turn.GetImaginary())),
        ),
    }
    path = skinned_stage(tmp_path / "box.usda", BOX_CORNERS, BOX_FACES, animate=anim)
    res = preview_stage(path, times="0,10", views="front,three-quarter", size=120)
    assert res.times == (0.0, 10.0)
    fr = res.framing
    r = np.array(Gf.Matrix4d(Gf.Rotation(Gf.Vec3d(0, 0, 1), 30.0), Gf.Vec3d(0.5, 0.25, 0.0)))
    posed = np.array(BOX_CORNERS) @ r[:3, :3] + r[3, :3]
    for k in range(2):
        for col, corners in enumerate((np.array(BOX_CORNERS, float), posed)):
            cell = res.pixels[
                k * fr.height : (k + 1) * fr.height, col * fr.width : (col + 1) * fr.width
            ]
            xy, _ = to_screen(corners, k, fr)
            expected = hull_mask(xy, fr.width, fr.height)
            got = colored(cell)
            # Equal but for pixel centres within a hair of the outline.
            assert (got ^ expected).sum() <= 0.01 * expected.sum(), (k, col)


def test_the_skeleton_overlay_passes_through_the_projected_pivots(tmp_path: Path) -> None:
    anim = {
        0.0: (Gf.Vec3f(0.0, 0.6, 0.0), Gf.Quatf(1)),
        5.0: (Gf.Vec3f(0.3, 0.6, 0.0), Gf.Quatf(1)),
    }
    path = skinned_stage(tmp_path / "box.usda", BOX_CORNERS, BOX_FACES, animate=anim)
    res = preview_stage(path, times="5", views="side,front", size=100, skeleton=True)
    fr = res.framing
    pivots = np.array([(0.0, 0.0, 0.0), (0.3, 0.6, 0.0)])
    for k in range(2):
        cell = res.pixels[k * fr.height : (k + 1) * fr.height]
        xy, _ = to_screen(pivots, k, fr)
        for x, y in np.floor(xy).astype(int):
            assert np.allclose(cell[y, x], (0.85, 0.1, 0.1), atol=1e-3), (k, x, y)
        if k == 1:  # the bone between them, in the front view where it has length
            mid = np.floor((xy[0] + xy[1]) / 2).astype(int)
            assert cell[mid[1], mid[0]].max() < 0.2


def test_a_stage_without_animation_shows_its_rest_pose(tmp_path: Path) -> None:
    path = skinned_stage(tmp_path / "rest.usda", BOX_CORNERS, BOX_FACES)
    res = preview_stage(path, size=64)
    assert res.times == (None,) and res.pixels.shape == (128, 64, 3)


def test_same_input_same_bytes_and_metadata(tmp_path: Path) -> None:
    path = skinned_stage(tmp_path / "box.usda", BOX_CORNERS, BOX_FACES)
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    assert main(["preview", str(path), str(a), "--size", "48", "--quiet"]) == 0
    assert main(["preview", str(path), str(b), "--size", "48", "--quiet"]) == 0
    assert a.read_bytes() == b.read_bytes()
    img = oiio.ImageInput.open(str(a))
    spec = img.spec()
    img.close()
    assert spec.width == 48 and spec.height == 96
    assert spec.getattribute("Software").startswith("usdrig ")
    assert spec.getattribute("usdrig:source") == str(path)
    assert spec.getattribute("usdrig:frames") == "rest"
    assert spec.getattribute("usdrig:views") == "front,side"


def test_sequence_writes_one_image_per_frame_png_or_exr(tmp_path: Path) -> None:
    anim = {float(t): (Gf.Vec3f(0.1 * t, 0, 0), Gf.Quatf(1)) for t in range(4)}
    path = skinned_stage(tmp_path / "box.usda", BOX_CORNERS, BOX_FACES, animate=anim)
    for ext in (".png", ".exr"):
        folder = tmp_path / f"frames{ext}"
        code = main(["preview", str(path), f"walk{ext}", "--sequence", str(folder), "--quiet"])
        assert code == 0
        names = sorted(p.name for p in folder.iterdir())
        assert names == [f"walk.{i:04d}{ext}" for i in range(4)]
        img = oiio.ImageInput.open(str(folder / names[2]))
        assert img.spec().getattribute("usdrig:frames") == "2"
        img.close()


@pytest.mark.parametrize(
    ("make", "args", "says"),
    [
        ("empty", [], "no visible Mesh"),
        ("garbage", [], "USD"),
        ("box", ["--size", "10x"], "bad --size"),
        ("box", ["--size", "9"], "bad --size"),
        ("box", ["--views", "front,back"], "unknown view"),
        ("box", ["--times", "1,x"], "bad --times"),
        ("box", ["--frames", "0"], "bad --frames"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_no_image(tmp_path: Path, make: str, args, says) -> None:
    if make == "empty":
        stage = Usd.Stage.CreateNew(str(tmp_path / "in.usda"))
        UsdGeom.Xform.Define(stage, "/World")
        stage.GetRootLayer().Save()
    elif make == "garbage":
        (tmp_path / "in.usda").write_text("#usda 1.0\n(\n not usd at all\n")
    else:
        skinned_stage(tmp_path / "in.usda", BOX_CORNERS, BOX_FACES)
    out = tmp_path / "out.png"
    run = subprocess.run(
        [sys.executable, "-m", "usdrig", "preview", str(tmp_path / "in.usda"), str(out), *args],
        capture_output=True,
        text=True,
        check=False,
    )
    assert run.returncode == 2, run.stderr
    # One line says what is wrong; progress lines ("usdrig [ 0.02s] ...") may precede it.
    lines = [ln for ln in run.stderr.splitlines() if ln.strip() and not ln.startswith("usdrig [")]
    assert len(lines) == 1 and lines[0].startswith("usdrig: error:") and says in lines[0], (
        run.stderr
    )
    assert not out.exists() and not list(tmp_path.glob("*.png"))


def test_a_bad_image_extension_is_refused_before_any_work(tmp_path: Path) -> None:
    path = skinned_stage(tmp_path / "box.usda", BOX_CORNERS, BOX_FACES)
    assert main(["preview", str(path), str(tmp_path / "out.jpg")]) == 2
    assert not (tmp_path / "out.jpg").exists()


def test_every_view_has_a_name_the_cli_takes() -> None:
    assert set(VIEWS) == {"front", "side", "top", "three-quarter"}


def test_background_is_what_an_empty_cell_shows(tmp_path: Path) -> None:
    path = skinned_stage(tmp_path / "tri.usda", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [[0, 1, 2]])
    px = preview_stage(path, views="front", size=64).pixels
    assert np.allclose(px[40, 2], BACKGROUND)


# -- the main job and inspect ----------------------------------------------------------------


@pytest.fixture(scope="module")
def demo_inputs(tmp_path_factory) -> tuple[Path, Path]:
    from usdrig.demo import write_demo_inputs

    return write_demo_inputs(tmp_path_factory.mktemp("demo"))


def test_main_job_writes_a_sheet_of_its_output(demo_inputs, tmp_path: Path) -> None:
    robot, walk = demo_inputs
    out, sheet = tmp_path / "walk.usda", tmp_path / "walk.png"
    assert main([str(robot), str(walk), str(out), "--preview", str(sheet), "--quiet"]) == 0
    img = oiio.ImageInput.open(str(sheet))
    spec = img.spec()
    pixels = img.read_image("uint8")
    img.close()
    assert (spec.width, spec.height) == (8 * 256, 2 * 256)
    assert spec.getattribute("usdrig:source") == str(out)
    assert spec.getattribute("usdrig:frames") == "0,8,17,25,34,42,51,59"
    # The walk moves the robot: the side view's first and last cells differ.
    side = pixels[256:]
    assert not np.array_equal(side[:, :256], side[:, -256:])


def test_main_job_refuses_a_bad_preview_name_before_writing(demo_inputs, tmp_path: Path) -> None:
    robot, walk = demo_inputs
    out = tmp_path / "walk.usda"
    assert main([str(robot), str(walk), str(out), "--preview", str(tmp_path / "w.gif")]) == 2
    assert not out.exists()


def test_inspect_draws_components_and_contact_graph(demo_inputs, tmp_path: Path) -> None:
    robot, _walk = demo_inputs
    sheet = tmp_path / "graph.png"
    assert main(["inspect", str(robot), "--preview", str(sheet)]) == 0
    img = oiio.ImageInput.open(str(sheet))
    spec = img.spec()
    pixels = img.read_image("float")
    img.close()
    assert "25 components" in spec.getattribute("ImageDescription")
    assert colored(pixels).sum() > 1000  # the parts, in colour
    assert (np.abs(pixels - 0.1).max(axis=2) < 0.02).sum() > 50  # nodes and contact edges


def test_images_are_readable_by_everyone(tmp_path: Path) -> None:
    path = skinned_stage(tmp_path / "box.usda", BOX_CORNERS, BOX_FACES)
    out = tmp_path / "box.png"
    assert main(["preview", str(path), str(out), "--size", "32", "--quiet"]) == 0
    assert out.stat().st_mode & 0o777 == 0o644


def test_the_floor_is_where_the_model_stands_at_rest(tmp_path: Path) -> None:
    """A frame that lowers a part below the rest pose's lowest point shows it
    below the floor line, not a floor moved down to it (the Knight's sword,
    lowered by the walk's arms past its feet, had drawn the floor under the
    sword and the Knight floating above it)."""
    down = Gf.Vec3f(0.0, -0.5, 0.0)
    path = skinned_stage(
        tmp_path / "sink.usda",
        BOX_CORNERS,
        BOX_FACES,
        animate={0.0: (Gf.Vec3f(0.0), Gf.Quatf(1)), 1.0: (down, Gf.Quatf(1))},
    )
    res = preview_stage(path, frames=2, views="front", size=64)
    assert res.framing.floor == pytest.approx(0.0, abs=1e-6)
