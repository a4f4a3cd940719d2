"""Tests of the procedural demo inputs: the multi-part robot GLB and the walk BVH."""

from __future__ import annotations

import io
import json
import re
import struct
from pathlib import Path

import bvhio  # a test dependency: an independent BVH reader
import networkx as nx
import numpy as np
import pygltflib
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from usdrig import demo
from usdrig.errors import OutputError

# Parts that touch, for the centre and the left side; the right side mirrors the left.
CONTACTS_CENTRE_LEFT = {
    ("pelvis", "torso"),
    ("torso", "chest"),
    ("chest", "neck"),
    ("neck", "head"),
    ("head", "visor"),
    ("head", "antenna"),
    ("chest", "l_shoulder"),
    ("l_shoulder", "l_upper_arm"),
    ("l_upper_arm", "l_elbow"),
    ("l_elbow", "l_forearm"),
    ("l_forearm", "l_hand"),
    ("pelvis", "l_thigh"),
    ("l_thigh", "l_knee"),
    ("l_knee", "l_shin"),
    ("l_shin", "l_foot"),
}


def _mirror(name: str) -> str:
    return "r_" + name[2:] if name.startswith("l_") else name


EXPECTED_CONTACTS = {frozenset(e) for e in CONTACTS_CENTRE_LEFT} | {
    frozenset(map(_mirror, e)) for e in CONTACTS_CENTRE_LEFT
}
PART_NAMES = [p.name for p in demo.PARTS]
TOUCH_EPS = 1e-3  # metres: "touching" means closer than 1 mm


# --------------------------------------------------------------------------- robot


@pytest.fixture(scope="module")
def glb() -> bytes:
    return demo.robot_glb_bytes()


@pytest.fixture(scope="module")
def parts(glb: bytes) -> dict[str, trimesh.Trimesh]:
    """Each part node's mesh in world space, welded (box faces duplicate corners)."""
    scene = trimesh.load(io.BytesIO(glb), file_type="glb", force="scene")
    out = {}
    for node in scene.graph.nodes_geometry:
        transform, geometry = scene.graph[node]
        mesh = scene.geometry[geometry].copy()
        mesh.apply_transform(transform)
        mesh.merge_vertices(merge_tex=True, merge_norm=True)
        out[node] = mesh
    return out


def test_robot_bytes_are_identical_on_every_call(glb: bytes) -> None:
    assert demo.robot_glb_bytes() == glb


def test_robot_glb_container_is_well_formed(glb: bytes) -> None:
    magic, version, length = struct.unpack_from("<4sII", glb, 0)
    assert (magic, version, length) == (b"glTF", 2, len(glb))
    json_len, json_type = struct.unpack_from("<I4s", glb, 12)
    assert json_type == b"JSON" and json_len % 4 == 0
    bin_len, bin_type = struct.unpack_from("<I4s", glb, 20 + json_len)
    assert bin_type == b"BIN\0" and bin_len % 4 == 0
    assert 28 + json_len + bin_len == len(glb)
    doc = json.loads(glb[20 : 20 + json_len])
    assert doc["asset"]["version"] == "2.0"
    assert doc["buffers"] == [{"byteLength": bin_len}]


def test_robot_loads_with_pygltflib(glb: bytes) -> None:
    gltf = pygltflib.GLTF2.load_from_bytes(glb)
    blob = gltf.binary_blob()
    by_name = {n.name: n for n in gltf.nodes}
    assert set(PART_NAMES) <= set(by_name)
    assert len(PART_NAMES) >= 15
    for name in PART_NAMES:
        node = by_name[name]
        mesh = gltf.meshes[node.mesh]
        assert mesh.name == name
        assert len(mesh.primitives) == 1
        prim = mesh.primitives[0]
        assert prim.mode == pygltflib.TRIANGLES and prim.material is not None
        acc = gltf.accessors[prim.attributes.POSITION]
        view = gltf.bufferViews[acc.bufferView]
        pts = np.frombuffer(blob, "<f4", acc.count * 3, view.byteOffset).reshape(-1, 3)
        np.testing.assert_array_equal(pts.min(axis=0), np.float32(acc.min))
        np.testing.assert_array_equal(pts.max(axis=0), np.float32(acc.max))
        nacc = gltf.accessors[prim.attributes.NORMAL]
        nview = gltf.bufferViews[nacc.bufferView]
        nrm = np.frombuffer(blob, "<f4", nacc.count * 3, nview.byteOffset).reshape(-1, 3)
        np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-6)
        # Every part is convex and centred on its node's origin, so an outward
        # normal points away from the origin.
        assert np.all(np.einsum("ij,ij->i", nrm, pts) > 0), name
    colours = {tuple(m.pbrMetallicRoughness.baseColorFactor) for m in gltf.materials}
    assert len(colours) >= 3


def test_parts_are_separate_islands(glb: bytes) -> None:
    scene = trimesh.load(io.BytesIO(glb), file_type="glb", force="scene")
    mesh = scene.to_mesh()
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    islands = mesh.split(only_watertight=False)
    assert len(islands) == len(PART_NAMES) >= 15


def test_parts_are_closed_outward_and_sized_as_the_table(
    parts: dict[str, trimesh.Trimesh],
) -> None:
    assert sorted(parts) == sorted(PART_NAMES)
    for part in demo.PARTS:
        mesh = parts[part.name]
        assert mesh.is_watertight, part.name
        assert mesh.is_winding_consistent, part.name
        assert mesh.is_convex, part.name
        size, centre = np.array(part.size), np.array(part.center)
        np.testing.assert_allclose(mesh.bounds, [centre - size / 2, centre + size / 2], atol=1e-6)
        if part.shape == "box":
            expected = np.prod(size)
        else:  # a regular polygon prism inscribed in the cylinder
            axis = "xyz".index(part.shape[-1])
            r = 0.5 * np.delete(size, axis).max()
            n = demo.CYLINDER_SEGMENTS
            expected = 0.5 * n * r**2 * np.sin(2 * np.pi / n) * size[axis]
        assert mesh.volume == pytest.approx(expected, rel=1e-5), part.name


def _outside(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """(N,) how far each point is outside a convex mesh's face planes (<= 0: inside).

    A lower bound of the distance to the mesh, exact where the nearest feature is a face.
    """
    normals = mesh.face_normals
    planes = np.einsum("ij,ij->i", normals, mesh.triangles[:, 0])
    return (points @ normals.T - planes).max(axis=1)


def _touch(a: trimesh.Trimesh, b: trimesh.Trimesh) -> bool:
    if np.any(a.bounds[0] > b.bounds[1] + TOUCH_EPS) or np.any(
        b.bounds[0] > a.bounds[1] + TOUCH_EPS
    ):
        return False
    pa = np.vstack([a.vertices, trimesh.sample.sample_surface(a, 4000, seed=0)[0]])
    pb = np.vstack([b.vertices, trimesh.sample.sample_surface(b, 4000, seed=0)[0]])
    return bool(min(_outside(b, pa).min(), _outside(a, pb).min()) < TOUCH_EPS)


def test_parts_touch_their_neighbours_in_one_contact_tree(
    parts: dict[str, trimesh.Trimesh],
) -> None:
    graph = nx.Graph()
    graph.add_nodes_from(PART_NAMES)
    for i, a in enumerate(PART_NAMES):
        for b in PART_NAMES[i + 1 :]:
            if _touch(parts[a], parts[b]):
                graph.add_edge(a, b)
    assert min(d for _, d in graph.degree) >= 1  # every part touches another
    assert nx.is_connected(graph)
    assert {frozenset(e) for e in graph.edges} == EXPECTED_CONTACTS
    assert nx.is_tree(graph)  # no contact between parts that are not neighbours


def test_robot_size_orientation_and_sides(parts: dict[str, trimesh.Trimesh]) -> None:
    lo = np.min([m.bounds[0] for m in parts.values()], axis=0)
    hi = np.max([m.bounds[1] for m in parts.values()], axis=0)
    assert lo[1] == pytest.approx(0.0, abs=1e-6)  # feet on the floor
    assert 1.75 <= hi[1] <= 1.85
    # Facing +Z: toes and visor in front.
    for foot in ("l_foot", "r_foot"):
        zmin, zmax = parts[foot].bounds[:, 2]
        assert zmax > 2 * -zmin > 0
    assert parts["visor"].bounds[0, 2] > 0.1
    # The robot's left is +X.
    for name, mesh in parts.items():
        if name.startswith(("l_", "r_")):
            assert np.sign(mesh.centroid[0]) == (1 if name[0] == "l" else -1), name


def test_robot_reads_into_one_component_per_part(tmp_path: Path, glb: bytes) -> None:
    from usdrig.io import gltf as gltf_reader
    from usdrig.rig import components

    path = tmp_path / "robot.glb"
    path.write_bytes(glb)
    model = components.split(gltf_reader.read_gltf(path), mode="islands")
    assert model.n_components == len(PART_NAMES)
    # Each component comes from a different part node, whatever the path syntax.
    named = [set(re.split(r"\W+", s)) & set(PART_NAMES) for s in model.component_source]
    assert sorted(n for names in named for n in names) == sorted(PART_NAMES)
    assert len({tuple(c) for c in model.scene.prims.colors}) >= 3


# --------------------------------------------------------------------------- walk


def _data(text: str) -> np.ndarray:
    """(F, C) the motion section's numbers."""
    lines = text.splitlines()
    start = next(i for i, s in enumerate(lines) if s.startswith("Frame Time:")) + 1
    return np.array([[float(v) for v in s.split()] for s in lines[start:]])


def _walk_fk(path: Path) -> tuple[list[str], np.ndarray, dict[str, np.ndarray]]:
    """World positions by our own FK over bvhio's per-frame local poses.

    Returns joint names (file order), (F, J, 3) joint positions and, per joint
    with an End Site, its (F, 3) End Site position, in centimetres.
    """
    bvh = bvhio.readAsBvh(str(path))
    layout = [j for j, _, _ in bvh.Root.layout()]
    names = [j.Name for j in layout]
    parent = {c.Name: j.Name for j in layout for c in j.Children}
    rot: dict[str, Rotation] = {}
    pos: dict[str, np.ndarray] = {}
    ends: dict[str, np.ndarray] = {}
    for j in layout:
        q = np.array(
            [[k.Rotation.x, k.Rotation.y, k.Rotation.z, k.Rotation.w] for k in j.Keyframes]
        )
        t = np.array([[k.Position.x, k.Position.y, k.Position.z] for k in j.Keyframes])
        local = Rotation.from_quat(q)
        if j.Name in parent:
            p = parent[j.Name]
            pos[j.Name] = pos[p] + rot[p].apply(t)
            rot[j.Name] = rot[p] * local
        else:
            pos[j.Name], rot[j.Name] = t, local
        if not j.Children:
            ends[j.Name] = pos[j.Name] + rot[j.Name].apply(np.array(j.EndSite))
    return names, np.stack([pos[n] for n in names], axis=1), ends


@pytest.fixture(scope="module")
def walk_text() -> str:
    return demo.walk_bvh_text()


@pytest.fixture(scope="module")
def walk(tmp_path_factory: pytest.TempPathFactory, walk_text: str):
    path = tmp_path_factory.mktemp("walk") / "walk.bvh"
    path.write_text(walk_text)
    return path, *_walk_fk(path)


def test_walk_text_is_identical_on_every_call(walk_text: str) -> None:
    assert demo.walk_bvh_text() == walk_text
    assert demo.walk_bvh_text(frames=60, fps=30.0) == walk_text
    assert demo.walk_bvh_text(frames=90) != walk_text


def test_walk_parses_with_bvhio(walk) -> None:
    path, names, _, _ = walk
    bvh = bvhio.readAsBvh(str(path))
    assert bvh.FrameCount == 60
    assert bvh.FrameTime == pytest.approx(1 / 30, rel=1e-6)
    assert "Frame Time: 0.03333333\n" in path.read_text()
    assert names == [j.name for j in demo.JOINTS]
    assert list(bvh.Root.Channels) == list(demo.ROOT_CHANNELS)
    assert all(list(j.Channels) == list(demo.JOINT_CHANNELS) for j, _, _ in bvh.Root.layout()[1:])
    # Centimetres: the hips about a metre up.
    assert 90 <= bvh.Root.Offset.y <= 100


@pytest.mark.parametrize(("frames", "fps"), [(1, 30.0), (45, 24.0), (121, 60.0)])
def test_walk_frame_count_and_time(frames: int, fps: float) -> None:
    text = demo.walk_bvh_text(frames, fps)
    assert f"Frames: {frames}\n" in text
    assert f"Frame Time: {1 / fps:.8f}\n" in text
    data = _data(text)
    assert data.shape == (frames, 6 + 3 * (len(demo.JOINTS) - 1))


def test_our_fk_agrees_with_bvhio_hierarchy(walk) -> None:
    path, names, joints, _ = walk
    root = bvhio.readAsHierarchy(str(path))
    by_name = {j.Name: j for j, _, _ in root.layout()}
    for frame in (0, 17, 59):
        root.loadPose(frame)
        for name in ("LeftFoot", "RightHand", "Head"):
            p = by_name[name].PositionWorld
            np.testing.assert_allclose(joints[frame, names.index(name)], [p.x, p.y, p.z], atol=1e-3)


def test_walk_proportions_match_the_robot(walk) -> None:
    _, _, _, ends = walk
    rest = {j.name: np.array(j.position) for j in demo.JOINTS}
    part = {p.name: p for p in demo.PARTS}
    # Pivots where the parts meet: at the cylinders' axes.
    for joint, cylinder in (("LeftArm", "l_shoulder"), ("LeftForeArm", "l_elbow")):
        np.testing.assert_allclose(rest[joint][1:], part[cylinder].center[1:], atol=1e-9)
    np.testing.assert_allclose(rest["LeftLeg"], part["l_knee"].center, atol=1e-9)
    # The rest skeleton (offsets summed up the spine, End Site on top) is as tall
    # as the robot, in centimetres.
    bvh = bvhio.readAsBvh(str(walk[0]))
    joint = {j.Name: j for j, *_ in bvh.Root.layout()}
    spine = ("Hips", "Spine", "Chest", "Neck", "Head")
    top = sum(joint[n].Offset.y for n in spine) + joint["Head"].EndSite.y
    robot_top = max(p.center[1] + p.size[1] / 2 for p in demo.PARTS)
    assert top == pytest.approx(100 * robot_top, abs=1e-4)
    assert ends["Head"][:, 1].max() == pytest.approx(100 * robot_top, abs=2.0)


def test_walk_feet_plant_on_the_floor_and_lift(walk) -> None:
    _, _, _, ends = walk
    toes = np.stack([ends["LeftFoot"], ends["RightFoot"]])  # (2, F, 3) cm
    y = toes[:, :, 1]
    assert y.min() > -1e-3  # never below the floor
    on_floor = y < 1e-3
    assert on_floor.any(axis=1).all()  # each foot lands
    assert on_floor.any(axis=0).all()  # walking: always a foot on the ground
    assert (y.max(axis=1) > 4.0).all()  # each foot lifts in the swing
    # A planted foot does not slide.
    planted = on_floor[:, 1:] & on_floor[:, :-1]
    slide = np.linalg.norm(np.diff(toes[:, :, [0, 2]], axis=1), axis=2)
    assert planted.sum() > 20
    assert slide[planted].max() < 1e-3


def test_walk_moves_forward_with_a_bob_and_opposite_swings(walk) -> None:
    _, names, joints, ends = walk
    hips = joints[:, 0]
    assert np.all(np.diff(hips[:, 2]) > 0)
    speed = (hips[-1, 2] - hips[0, 2]) / (59 / 30)  # cm/s
    assert 70 <= speed <= 150
    assert 2 <= np.ptp(hips[:, 1]) <= 8
    np.testing.assert_allclose(hips[:, 0], 0, atol=1e-9)
    rel = joints[:, :, 2] - hips[:, None, 2]  # (F, J) z relative to the hips
    for side in ("Left", "Right"):
        foot, hand = rel[:, names.index(f"{side}Foot")], rel[:, names.index(f"{side}Hand")]
        assert np.ptp(foot) > 40  # the leg swings
        assert np.corrcoef(foot, hand)[0, 1] < -0.8  # the arm of the same side swings against it
    data = _data(demo.walk_bvh_text())
    knee = data[:, 6 + 3 * (names.index("LeftLeg") - 1) + 1]  # Xrotation
    assert knee.min() >= 0 and knee.max() > 30  # bends forward only, more in the swing


def test_walk_loops(walk_text: str) -> None:
    # 60 frames at 30 fps hold two whole 1 s cycles: frame 30 repeats frame 0,
    # i.e. the frame after each cycle's last one is its first again.
    data = _data(walk_text)
    np.testing.assert_allclose(data[30:, 3:], data[:30, 3:], atol=2e-6)
    np.testing.assert_allclose(data[30:, :2], data[:30, :2], atol=2e-6)
    np.testing.assert_allclose(data[30:, 2] - data[:30, 2], data[30, 2] - data[0, 2], atol=2e-6)
    assert data[30, 2] - data[0, 2] > 50


def test_walk_parses_with_usdrig_reader(walk_text: str, walk) -> None:
    from usdrig import motion as motion_mod
    from usdrig.io import bvh

    motion = bvh.parse_bvh(walk_text, "walk.bvh")
    assert motion.n_frames == 60
    assert motion.frame_time == pytest.approx(1 / 30, rel=1e-6)
    assert motion.skeleton.names == tuple(j.name for j in demo.JOINTS)
    if hasattr(motion_mod, "world_positions"):
        np.testing.assert_allclose(motion_mod.world_positions(motion), walk[2], atol=1e-3)


def test_walk_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="frames"):
        demo.walk_bvh_text(frames=0)
    with pytest.raises(ValueError, match="fps"):
        demo.walk_bvh_text(fps=0.0)


# --------------------------------------------------------------------------- files


def test_write_demo_inputs(tmp_path: Path) -> None:
    folder = tmp_path / "new" / "demo"
    robot, walk = demo.write_demo_inputs(folder)
    assert (robot, walk) == (folder / "robot.glb", folder / "walk.bvh")
    assert robot.read_bytes() == demo.robot_glb_bytes()
    assert walk.read_text() == demo.walk_bvh_text()
    assert sorted(p.name for p in folder.iterdir()) == ["robot.glb", "walk.bvh"]  # no temp left
    demo.write_demo_inputs(folder)  # overwrites in place
    assert sorted(p.name for p in folder.iterdir()) == ["robot.glb", "walk.bvh"]


def test_write_demo_inputs_reports_an_unusable_folder(tmp_path: Path) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    with pytest.raises(OutputError) as err:
        demo.write_demo_inputs(blocker)
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(f"{blocker}: cannot create the folder")
    assert "give a folder you can write to" in msg


def test_demo_inputs_are_readable_by_all(tmp_path: Path) -> None:
    """Like every output, the demo's inputs are 0644 (a private temporary file renamed was 0600)."""
    import os
    import stat

    from usdrig.demo import write_demo_inputs

    old = os.umask(0o022)
    try:
        for f in write_demo_inputs(tmp_path):
            assert stat.S_IMODE(f.stat().st_mode) == 0o644
    finally:
        os.umask(old)
