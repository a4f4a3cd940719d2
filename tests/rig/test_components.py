"""Tests of component labelling: small scenes built in code, and every glTF of the manifest."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from conftest import shared_data_dir
from usdrig import tolerances
from usdrig.errors import UsdrigError
from usdrig.io.gltf import read_gltf
from usdrig.io.scene import PrimInfo, Scene
from usdrig.rig import components


def make_scene(points, triangles, tri_prim=None, n_prims=None) -> Scene:
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    triangles = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    tri_prim = np.zeros(len(triangles), np.int64) if tri_prim is None else np.asarray(tri_prim)
    m = n_prims if n_prims is not None else (int(tri_prim.max()) + 1 if tri_prim.size else 0)
    return Scene(
        points=points,
        triangles=triangles,
        tri_prim=tri_prim.astype(np.int64),
        prims=PrimInfo(
            paths=tuple(f"p{i}" for i in range(m)),
            materials=tuple(f"m{i}" for i in range(m)),
            colors=np.ones((m, 4)),
        ),
        up_axis="Y",
        meters_per_unit=1.0,
        file="test",
        format="gltf",
    )


def quad_as_two_islands(offset=(0.0, 0.0, 0.0), shift=0.0) -> Scene:
    """Two triangles of a unit quad, each with its own copy of the shared edge.

    ``shift`` moves the second copy of the shared edge by that fraction of the
    weld tolerance, along x.
    """
    o = np.asarray(offset)
    diag = np.sqrt(2.0)
    tol = tolerances.WELD_RELATIVE * diag
    a = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0]], float)
    b = np.array([[0, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    b[:2, 0] += shift * tol
    return make_scene(np.concatenate([a, b]) + o, [[0, 1, 2], [3, 4, 5]])


# -- welding ---------------------------------------------------------------------------


def test_seam_copies_of_a_vertex_weld():
    model = components.split(quad_as_two_islands())
    assert model.n_components == 1
    assert model.mode == "islands"
    assert np.array_equal(model.tri_component, [0, 0])


def test_weld_tolerance_is_relative_to_the_bounding_box():
    assert components.split(quad_as_two_islands(shift=0.5)).n_components == 1
    assert components.split(quad_as_two_islands(shift=2.0)).n_components == 2
    # Scaling the model scales the tolerance with it.
    big = quad_as_two_islands(shift=0.5)
    big = make_scene(big.points * 1000.0, big.triangles)
    assert components.split(big).n_components == 1


def test_no_grid_boundary_between_nearly_identical_points():
    """Points a hair apart weld wherever they sit; rounding to a grid would split some."""
    tol = tolerances.WELD_RELATIVE * np.sqrt(2.0)
    split_by_grid = 0
    for k in range(200):
        # Offsets chosen so that the shared edge crosses cell boundaries of a
        # tol-sized grid in many of the cases.
        scene = quad_as_two_islands(offset=(k * 0.37 * tol, 0.0, 0.0), shift=0.2)
        assert components.split(scene, weld_method="distance").n_components == 1, k
        cells = np.round(scene.points / tol).astype(np.int64)
        split_by_grid += int(not np.array_equal(cells[3:5], cells[[0, 2]]))
    assert split_by_grid > 0  # the boundary case really was exercised


def test_negative_zero_welds_with_zero():
    points = np.array([[0.0, 1.0, 2.0], [-0.0, 1.0, 2.0], [0.0, 1.0, 2.5]])
    group = components.weld(points, 0.0)
    assert group[0] == group[1] != group[2]


def test_weld_is_transitive():
    points = np.array([[0.0, 0, 0], [0.8, 0, 0], [1.6, 0, 0], [5.0, 0, 0]])
    group = components.weld(points, 1.0)
    assert group[0] == group[1] == group[2] != group[3]


# -- labelling -------------------------------------------------------------------------


def test_component_ids_follow_first_triangle():
    # Three separate triangles, listed island 2, 0, 2, 1 by position.
    base = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    pts = np.concatenate([base + [10 * i, 0, 0] for i in (2, 0, 2, 1)])
    scene = make_scene(pts, np.arange(12).reshape(4, 3))
    model = components.split(scene)
    assert model.tri_component.tolist() == [0, 1, 0, 2]
    again = components.split(scene)
    assert np.array_equal(model.tri_component, again.tri_component)


def test_degenerate_triangles_are_kept_and_connect():
    base = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    pts = np.concatenate([base, base + [3, 0, 0], [[9, 9, 9]]])
    tris = [[0, 1, 2], [3, 4, 5]]
    assert components.split(make_scene(pts, tris)).n_components == 2
    # A zero-area sliver from (1,0,0) to (3,0,0) joins the two triangles...
    sliver = [[1, 3, 3]]
    # ...and a triangle that is a single point is a component of its own.
    point = [[6, 6, 6]]
    model = components.split(make_scene(pts, tris + sliver + point))
    assert model.tri_component.tolist() == [0, 0, 0, 1]
    assert model.scene.triangles.shape[0] == 4


def test_component_prim_is_the_majority_prim():
    base = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    pts = np.concatenate([base, base, base, base + [5, 0, 0], base + [5, 0, 0]])
    # Island 0: one triangle of prim 0, two of prim 1. Island 1: a tie of prims 3 and 2.
    scene = make_scene(pts, np.arange(15).reshape(5, 3), tri_prim=[0, 1, 1, 3, 2], n_prims=4)
    model = components.split(scene)
    assert model.tri_component.tolist() == [0, 0, 0, 1, 1]
    assert model.component_prim.tolist() == [1, 2]
    assert model.component_source == ("p1", "p2")
    assert model.component_material == ("m1", "m2")


def test_prims_mode_gives_one_component_per_prim_with_triangles():
    base = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    pts = np.concatenate([base] * 4)
    # Prim 1 has no triangles; prims listed 2, 0, 2, 3.
    scene = make_scene(pts, np.arange(12).reshape(4, 3), tri_prim=[2, 0, 2, 3], n_prims=4)
    model = components.split(scene, mode="prims")
    assert model.mode == "prims"
    assert model.tri_component.tolist() == [0, 1, 0, 2]
    assert model.component_prim.tolist() == [2, 0, 3]
    # Same positions everywhere: islands welds them all into one.
    assert components.split(scene).n_components == 1


def test_empty_scene():
    model = components.split(make_scene(np.zeros((0, 3)), np.zeros((0, 3))))
    assert model.n_components == 0 and model.tri_component.shape == (0,)


def test_unknown_mode():
    with pytest.raises(UsdrigError) as err:
        components.split(quad_as_two_islands(), mode="nodes")
    assert str(err.value) == "unknown component mode 'nodes'; use one of islands, prims"


# -- every glTF of the shared manifest -------------------------------------------------


def _gltf_models() -> list[dict]:
    manifest = shared_data_dir() / "meshes" / "manifest.json"
    if not manifest.is_file():
        return [{"file": "(shared data absent)"}]
    models = json.loads(manifest.read_text())["models"]
    return [m for m in models if m["file"].endswith((".glb", ".gltf"))]


GLTF_MODELS = _gltf_models()
# Models whose parts are closed prims that touch: the manifest's count welds them.
CLOSED_BOXES = {"meshes/kenney-blocky/character-a.glb": 6}


@pytest.mark.parametrize("entry", GLTF_MODELS, ids=[m["file"] for m in GLTF_MODELS])
def test_manifest_counts(shared_data, entry):
    scene = read_gltf(shared_data / entry["file"])
    model = components.split(scene)
    assert scene.triangles.shape[0] == entry["tris"]
    # The manifest welds across prims; closed prims weld only among themselves
    # (usdrig.rig.components), which splits character-a.glb's touching boxes.
    parts = CLOSED_BOXES.get(entry["file"], entry["parts"])
    assert model.n_components == parts
    assert scene.info["mesh_nodes"] == entry["mesh_nodes"]
    for key, info_key in (("skins", "skins"), ("artist_joints", "joints")):
        if entry.get(key) is not None:
            assert scene.info[info_key] == entry[key], key
    if entry.get("animations") is not None:
        assert scene.info["animations"] == entry["animations"]
    lo, hi = scene.bbox
    assert np.allclose(hi - lo, entry["bbox_size"], rtol=1e-3, atol=0)
    # Every component has a source prim and ids are dense.
    assert model.component_prim.shape == (parts,)
    assert np.array_equal(np.unique(model.tri_component), np.arange(parts))
    # Missing textures are warnings, never failures.
    assert all("not found" in w for w in scene.warnings if w.startswith("images["))


def _grid_parts(scene: Scene) -> int:
    """Parts as the manifest measured them: weld by np.round(p / tol), then connect."""
    used, corner = np.unique(scene.triangles, return_inverse=True)
    p = scene.points[used]
    tol = tolerances.WELD_RELATIVE * np.linalg.norm(p.max(axis=0) - p.min(axis=0))
    _, cell = np.unique(np.round(p / tol).astype(np.int64), axis=0, return_inverse=True)
    v = cell.reshape(-1)[corner.reshape(-1, 3)]
    n = int(v.max()) + 1
    graph = coo_matrix(
        (np.ones(2 * len(v)), (np.r_[v[:, 0], v[:, 1]], np.r_[v[:, 1], v[:, 2]])), (n, n)
    )
    return int(connected_components(graph, directed=False)[0])


def test_touching_closed_boxes_stay_apart(shared_data):
    """character-a.glb is six closed boxes, one glTF node each, touching face to
    face. Welded across prims (the manifest's count) its legs were one part and
    its right arm part of its torso: 4 parts by the grid weld (the left arm's
    contact vertices, x = 0.39999986, and the torso's, 0.40000001, straddle a
    cell edge) and 3 by the distance weld. A closed prim welds only among its
    own vertices: its six nodes are its six parts by either weld, as by prim."""
    scene = read_gltf(shared_data / "meshes/kenney-blocky/character-a.glb")
    assert _grid_parts(scene) == 4  # the manifest's method, across prims
    assert components.closed_prims(
        components.welded_corners(scene.points, scene.triangles)[0], scene.tri_prim
    ).all()
    grid = components.split(scene, weld_method="grid")
    distance = components.split(scene, weld_method="distance")
    prims = components.split(scene, mode="prims")
    assert grid.n_components == distance.n_components == prims.n_components == 6
    assert np.array_equal(grid.tri_component, prims.tri_component)


def unit_box(x0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A closed unit cube from x = x0: 8 corners, 12 triangles."""
    p = np.array([[x, y, z] for x in (x0, x0 + 1) for y in (0, 1) for z in (0, 1)], float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    return p, np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])


def test_a_material_seam_between_two_open_prims_still_welds():
    """Two closed boxes sharing a face, one prim each, stay two parts; one box
    whose top and sides are two prims (two materials, each open along the seam)
    is one part, as is a prim of two boxes sharing a face (a prim's own vertices
    weld)."""
    (a, ta), (b, tb) = unit_box(0.0), unit_box(1.0)
    pts, tris = np.concatenate([a, b]), np.concatenate([ta, tb + len(a)])
    prim = np.repeat([0, 1], len(ta))
    assert components.split(make_scene(pts, tris, prim)).n_components == 2
    assert components.split(make_scene(pts, tris)).n_components == 1
    top = np.isclose(a[ta][:, :, 1], 1.0).all(axis=1)
    halves = make_scene(a, ta, top.astype(np.int64))
    assert not components.closed_prims(ta, halves.tri_prim).any()
    assert components.split(halves).n_components == 1


@pytest.mark.parametrize("entry", GLTF_MODELS, ids=[m["file"] for m in GLTF_MODELS])
def test_distance_weld_agrees_elsewhere(shared_data, entry):
    scene = read_gltf(shared_data / entry["file"])
    parts = CLOSED_BOXES.get(entry["file"], entry["parts"])
    assert components.split(scene, weld_method="distance").n_components == parts


TRIMESH_MODELS = [
    "meshes/brainstem/BrainStem.glb",
    "meshes/quaternius-tank/Tank.glb",
    "meshes/robot-expressive/RobotExpressive.glb",
    "meshes/two-cylinder-engine/2CylinderEngine.gltf",
    "meshes/stained-glass-lamp/StainedGlassLamp.gltf",
]


@pytest.mark.parametrize("file", TRIMESH_MODELS)
def test_world_soup_matches_trimesh(shared_data, file):
    import trimesh

    loaded = trimesh.load(shared_data / file, force="scene")
    mesh = loaded.to_geometry() if hasattr(loaded, "to_geometry") else loaded.dump(True)
    scene = read_gltf(shared_data / file)
    assert scene.triangles.shape[0] == len(mesh.faces)
    lo, hi = scene.bbox
    size = np.linalg.norm(hi - lo)
    assert np.allclose(lo, mesh.bounds[0], atol=1e-9 * size)
    assert np.allclose(hi, mesh.bounds[1], atol=1e-9 * size)
    # Same triangles in the same place: every centroid has a twin in the other soup.
    ours = scene.points[scene.triangles]
    theirs = np.asarray(mesh.vertices)[np.asarray(mesh.faces)]
    c_ours, c_theirs = ours.mean(axis=1), theirs.mean(axis=1)
    assert cKDTree(c_theirs).query(c_ours)[0].max() < 1e-6 * size
    assert cKDTree(c_ours).query(c_theirs)[0].max() < 1e-6 * size

    # Same winding: the signed volume (sum of a . (b x c) / 6) changes sign
    # with every flipped triangle; compare it with the unsigned total.
    def volumes(t):
        v = np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])) / 6.0
        return v.sum(), np.abs(v).sum()

    (v_ours, scale), (v_theirs, _) = volumes(ours), volumes(theirs)
    assert abs(v_ours - v_theirs) < 1e-6 * scale
