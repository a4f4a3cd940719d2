"""Tests of surface sampling: boxes built in code, and BrainStem from the shared data."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import load_benchmark
from usdrig import tolerances
from usdrig.io import load_scene
from usdrig.io.scene import PrimInfo, Scene
from usdrig.rig.components import split
from usdrig.rig.sampling import Samples, model_diagonal, radical_inverse2, sample_components

bench = load_benchmark("bench_contact")


def boxes(lo, hi):
    return bench.boxes_model(np.asarray(lo, float), np.asarray(hi, float))


# -- the sequence -----------------------------------------------------------------------


def test_radical_inverse_mirrors_the_bits():
    got = radical_inverse2(np.arange(8))
    assert np.allclose(got, [0, 0.5, 0.25, 0.75, 0.125, 0.625, 0.375, 0.875])
    assert radical_inverse2(np.array([2**31]))[0] == 2**-32 * 1


# -- layout and invariants --------------------------------------------------------------


def test_samples_are_grouped_by_component_with_offsets():
    m = boxes([[0, 0, 0], [3, 0, 0], [6, 0, 0]], [[1, 1, 1], [5, 2, 2], [6.5, 0.5, 0.5]])
    s = sample_components(m)
    assert isinstance(s, Samples)
    assert np.all(np.diff(s.component) >= 0)
    assert s.start[0] == 0 and s.start[-1] == s.n_samples
    assert np.array_equal(np.diff(s.start), np.bincount(s.component))
    for c in range(3):
        block = s.points[s.start[c] : s.start[c + 1]]
        assert np.allclose(s.centroid[c], block.mean(axis=0))
    assert np.allclose(s.area, [6.0, 2 * (4 + 4 + 4), 6 * 0.25])


def test_samples_lie_on_their_triangles_with_outward_normals():
    m = boxes([[0, 0, 0]], [[1, 2, 3]])
    s = sample_components(m)
    p = s.points
    on_face = np.isclose(p, 0.0, atol=1e-12) | np.isclose(p, [1, 2, 3], atol=1e-12)
    assert np.all(on_face.any(axis=1))
    assert np.all((p >= -1e-12) & (p <= np.array([1, 2, 3]) + 1e-12))
    tri = m.scene.points[m.scene.triangles[s.triangle]]
    # Each sample is a convex combination of its triangle's corners.
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.allclose(np.einsum("ij,ij->i", n, p - tri[:, 0]), 0.0, atol=1e-9)
    assert np.allclose(np.linalg.norm(s.normals, axis=1), 1.0)
    assert np.all(np.einsum("ij,ij->i", s.normals, p - [0.5, 1.0, 1.5]) > 0)


def test_area_proportional_with_a_floor_for_tiny_parts():
    # A 10-unit box and a tiny box touching it: area ratio 40,000.
    m = boxes([[0, 0, 0], [10, 5, 5]], [[10, 10, 10], [10.05, 5.05, 5.05]])
    s = sample_components(m, density=20_000, min_per_component=64)
    counts = s.counts
    assert counts[1] == 64
    expected_big = 20_000 * s.area[0] / s.diagonal**2
    assert abs(counts[0] - expected_big) <= 1
    tiny = s.points[s.start[1] : s.start[2]]
    assert np.all((tiny >= [10, 5, 5]) & (tiny <= [10.05, 5.05, 5.05]))


def test_density_is_per_squared_diagonal():
    m = boxes([[0, 0, 0], [2, 0, 0]], [[1, 1, 1], [3, 1, 1]])
    s = sample_components(m, density=10_000, min_per_component=1)
    diag = np.sqrt(9 + 1 + 1)
    assert s.diagonal == pytest.approx(diag)
    assert model_diagonal(m) == pytest.approx(diag)
    assert s.n_samples == pytest.approx(10_000 * 12 / diag**2, abs=2)


def test_a_fixed_budget_replaces_the_density():
    m = boxes([[0, 0, 0], [2, 0, 0]], [[1, 1, 1], [3, 3, 3]])
    s = sample_components(m, budget=5000, min_per_component=1)
    assert s.n_samples == pytest.approx(5000, abs=2)
    assert s.counts[1] / s.counts[0] == pytest.approx(5.0, rel=0.01)  # area 30 : 6
    with pytest.raises(ValueError):
        sample_components(m, budget=-1)


def test_max_samples_caps_with_a_warning():
    m = boxes([[0, 0, 0]], [[1, 1, 1]])
    s = sample_components(m, density=1e6, max_samples=5000, min_per_component=1)
    assert s.n_samples == pytest.approx(5000, abs=1)
    assert len(s.warnings) == 1 and "capped at 5000" in s.warnings[0]
    assert sample_components(m).warnings == ()


def test_hammersley_covers_a_face_evenly():
    m = boxes([[0, 0, 0]], [[1, 1, 1]])
    s = sample_components(m, density=3000, min_per_component=1)  # 6000 samples, 1000 a face
    face = s.points[np.isclose(s.points[:, 2], 0.0)][:, :2]
    h, _, _ = np.histogram2d(face[:, 0], face[:, 1], bins=4, range=[[0, 1], [0, 1]])
    # Independent random points would scatter cell counts by about
    # sqrt(n p (1 - p)) = 7.6; low discrepancy keeps them within a few.
    assert h.sum() == pytest.approx(1000, abs=2)
    assert h.std() < 2.5


def test_same_seed_same_samples_other_seed_other_points():
    m = boxes([[0, 0, 0], [1, 0, 0]], [[1, 1, 1], [2, 1, 1]])
    a = sample_components(m, seed=3)
    b = sample_components(m, seed=3)
    c = sample_components(m, seed=4)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.triangle, b.triangle)
    assert np.array_equal(a.counts, c.counts)
    assert not np.allclose(a.points, c.points)


def test_a_part_is_sampled_alike_whatever_its_id():
    # The same boxes listed in another order (another exporter's node order):
    # each box gets the same samples; two like boxes (mirror twins) get the
    # same pattern, moved.
    lo = np.array([[0, 0, 0], [3, 0, 0], [-4, 0, 0], [6, 0, 0]], float)
    hi = np.array([[1, 1, 1], [4, 2, 1], [-3, 2, 1], [6.5, 0.5, 0.5]], float)
    a = sample_components(boxes(lo, hi))
    order = [3, 1, 0, 2]
    b = sample_components(boxes(lo[order], hi[order]))
    for new, old in enumerate(order):
        pa = a.points[a.start[old] : a.start[old + 1]]
        pb = b.points[b.start[new] : b.start[new + 1]]
        # (equal but for the last bits: the triangle search keys add the id)
        assert pa.shape == pb.shape and np.allclose(pa, pb, rtol=0, atol=1e-9)
    twin1 = a.points[a.start[1] : a.start[2]]
    twin2 = a.points[a.start[2] : a.start[3]]
    assert np.allclose(twin1 - lo[1], twin2 - lo[2])


def test_component_without_area_is_sampled_at_its_vertices():
    box = boxes([[0, 0, 0]], [[1, 1, 1]]).scene
    # Add a degenerate component: two zero-area triangles on a line.
    line = np.array([[5, 0, 0], [6, 0, 0], [7, 0, 0]], float)
    points = np.concatenate([box.points, line])
    o = box.points.shape[0]
    tris = np.concatenate([box.triangles, [[o, o + 1, o + 2], [o + 2, o + 1, o]]])
    scene = Scene(
        points=points,
        triangles=tris,
        tri_prim=np.r_[np.zeros(12, np.int64), 1, 1],
        prims=PrimInfo(paths=("a", "b"), materials=("", ""), colors=np.ones((2, 4))),
        up_axis="Y",
        meters_per_unit=1.0,
        file="test",
        format="gltf",
    )
    m = split(scene)
    s = sample_components(m)
    assert m.n_components == 2
    assert s.area[1] == 0.0
    deg = slice(s.start[1], s.start[2])
    assert np.array_equal(s.points[deg], line)
    assert np.all(s.triangle[deg] == -1) and np.all(s.normals[deg] == 0)
    assert s.counts[0] >= tolerances.SAMPLE_MIN_PER_COMPONENT


def test_empty_model_gives_empty_samples():
    m = boxes(np.zeros((0, 3)), np.zeros((0, 3)))
    s = sample_components(m)
    assert s.n_samples == 0 and s.n_components == 0 and s.start.tolist() == [0]


def test_bad_parameters_raise():
    m = boxes([[0, 0, 0]], [[1, 1, 1]])
    with pytest.raises(ValueError):
        sample_components(m, min_per_component=0)
    with pytest.raises(ValueError):
        sample_components(m, density=-1.0)


def test_ten_thousand_components_each_get_their_floor():
    model, _ = bench.comb_model(25, 20, 20)
    s = sample_components(model)
    assert model.n_components == 10_023
    assert s.counts.min() >= tolerances.SAMPLE_MIN_PER_COMPONENT


# -- shared data ------------------------------------------------------------------------


def test_brainstem_every_part_has_samples(shared_data):
    model = split(load_scene(shared_data / "meshes" / "brainstem" / "BrainStem.glb"))
    s = sample_components(model)
    assert model.n_components == 391
    assert s.counts.min() == tolerances.SAMPLE_MIN_PER_COMPONENT
    # density * area / diagonal^2 plus the floor; recorded in docs/contact.md
    assert 60_000 < s.n_samples < 70_000
