"""BVH reader and forward kinematics.

Real files: every entry of ``motion/expected.json`` and the walk01 CSV of all
frames. World positions are compared to 1e-4 of the skeleton's *height*,
defined here as the diagonal of the bounding box of the rest-pose world
positions (joints and end sites): it needs no up axis (clips here are Y-up and
Z-up) and is never smaller than the extent along any axis.
"""

from __future__ import annotations

import csv
import json
import random
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import FIXTURES, shared_data_dir
from usdrig.errors import BvhError
from usdrig.io.bvh import parse_bvh, read_bvh
from usdrig.motion.kinematics import (
    end_site_names,
    local_transforms,
    rest_world_positions,
    world_matrices,
    world_positions,
)

REL_TOL = 1e-4  # of the skeleton height, as required


def _expected_entries() -> list[str]:
    path = shared_data_dir() / "motion" / "expected.json"
    if not path.is_file():
        # One placeholder keeps the test, so that the shared_data fixture skips
        # it visibly (or fails it in CI) instead of an empty, silent parameter set.
        return ["<no data>"]
    return sorted(json.loads(path.read_text())["files"])


def _height(motion) -> float:
    rest = rest_world_positions(motion.skeleton, end_sites=True)
    return float(np.linalg.norm(rest.max(axis=0) - rest.min(axis=0)))


# ----------------------------------------------------------------------------- real files


@pytest.fixture(scope="module")
def expected(shared_data: Path) -> dict:
    return json.loads((shared_data / "motion" / "expected.json").read_text())["files"]


@pytest.mark.parametrize("entry", _expected_entries())
def test_expected_file(entry: str, shared_data: Path, expected: dict) -> None:
    exp = expected[entry]
    m = read_bvh(shared_data / "motion" / entry)
    sk = m.skeleton
    if "roots" in exp:  # two_roots.bvh: only the forest is specified
        assert [sk.names[r] for r in sk.roots] == exp["roots"]
        assert any("ROOT blocks" in w and all(r in w for r in exp["roots"]) for w in m.warnings)
        return
    joints = exp["joints"]
    assert list(sk.names) == [j["name"] for j in joints]
    assert [None if p < 0 else sk.names[p] for p in sk.parents] == [j["parent"] for j in joints]
    # expected.json rounds offsets to 6 decimals
    np.testing.assert_allclose(sk.offsets, [j["offset"] for j in joints], rtol=0, atol=1e-6)
    assert [list(c) for c in m.channels] == [j["channels"] for j in joints]
    assert m.n_frames == exp["frames"]
    assert m.data.shape == (exp["frames"], exp["channels_per_frame"])
    assert m.frame_time_text == exp["frame_time_text"]
    assert m.frame_time == float(exp["frame_time_text"]) == exp["frame_time"]
    assert [sk.names[p] for p in sk.end_site_parents] == [e["parent"] for e in exp["end_sites"]]
    np.testing.assert_allclose(
        sk.end_site_offsets.reshape(-1, 3),
        np.array([e["offset"] for e in exp["end_sites"]]).reshape(-1, 3),
        rtol=0,
        atol=1e-6,
    )
    wp = world_positions(m)
    assert wp.shape == (exp["frames"], sk.n_joints, 3)
    tol = REL_TOL * _height(m)
    for frame, positions in exp.get("world_positions", {}).items():
        want = np.array([positions[n] for n in sk.names])
        np.testing.assert_allclose(wp[int(frame)], want, rtol=0, atol=tol, err_msg=frame)


def test_walk01_every_frame_with_end_sites(shared_data: Path) -> None:
    d = shared_data / "motion" / "clips"
    m = read_bvh(d / "walk01.bvh")
    with open(d / "walk01_world_positions.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    header, values = rows[0], np.array(rows[1:], np.float64)
    names = list(m.skeleton.names) + list(end_site_names(m.skeleton))
    columns = [h.rsplit(".", 1)[0] for h in header[1::3]]
    assert "RightFoot_End" in columns
    wp = world_positions(m, end_sites=True)
    assert wp.shape[0] == values.shape[0] == 101
    got = wp[:, [names.index(c) for c in columns]].reshape(len(wp), -1)
    np.testing.assert_allclose(got, values[:, 1:], rtol=0, atol=REL_TOL * _height(m))
    np.testing.assert_allclose(values[:, 0], np.arange(101) * m.frame_time, atol=1e-4)


def test_extra_data_line_warns_with_both_counts(shared_data: Path) -> None:
    m = read_bvh(shared_data / "motion" / "edge" / "boxing_toes_extra_line.bvh")
    assert m.n_frames == 3069
    (w,) = m.warnings
    assert "3070 data lines" in w and "Frames: 3069" in w and "first 3069" in w
    assert "boxing_toes_extra_line.bvh" in w


def test_nonstandard_formatting_joint_named_end(shared_data: Path) -> None:
    m = read_bvh(shared_data / "motion" / "edge" / "nonstandard_formatting.bvh")
    assert m.skeleton.names == ("Base", "End", "End2")
    assert m.skeleton.end_site_parents.tolist() == [1, 2]
    assert m.frame_time_text == "0.0333333333333333333"
    assert m.warnings == ()


# ----------------------------------------------------------------------------- in-code fixtures

SIMPLE = """\
HIERARCHY
ROOT Hips
{
  OFFSET 1 2 3
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: .0083333
0 0 0 0 0 0 0 0 0
1 -0.000000 1e-5 90 0 0 0 0 0
"""


def test_simple_values_and_layout() -> None:
    m = parse_bvh(SIMPLE, "simple.bvh")
    assert m.file == "simple.bvh"
    assert m.skeleton.names == ("Hips", "Spine")
    assert m.skeleton.parents.tolist() == [-1, 0]
    assert m.channel_start.tolist() == [0, 6]
    assert m.data.shape == (2, 9) and m.data.dtype == np.float64
    assert m.data[1, 2] == 1e-5 and m.frame_time == 0.0083333
    assert m.frame_time_text == ".0083333"
    wp = world_positions(m, end_sites=True)
    # frame 0: positions replace the OFFSET, so the root is at the origin
    np.testing.assert_allclose(wp[0], [[0, 0, 0], [0, 10, 0], [0, 15, 0]], atol=1e-12)
    # frame 1: root at (1, 0, 1e-5), turned 90 degrees about Z: +Y maps to -X
    np.testing.assert_allclose(wp[1], [[1, 0, 1e-5], [-9, 0, 1e-5], [-14, 0, 1e-5]], atol=1e-12)
    np.testing.assert_allclose(rest_world_positions(m.skeleton), [[1, 2, 3], [1, 12, 3]])
    assert end_site_names(m.skeleton) == ("Spine_End",)


def _variant(text: str) -> str:
    """SIMPLE in odd case, tabs, CRLF, blank lines and statements split over lines."""
    t = text.replace("ROOT", "root").replace("JOINT", "Joint").replace("OFFSET", "Offset")
    t = t.replace("CHANNELS", "channels").replace("End Site", "END\n\n\tsite").replace("  ", "\t")
    t = t.replace("Frames: 2", "frames :\n2").replace("Frame Time:", "FRAME\n\ntime\n:\n")
    t = t.replace("MOTION", "\n\nmotion")
    return t.replace("\n", "\r\n")


def test_formatting_variants_read_the_same() -> None:
    ref = parse_bvh(SIMPLE)
    for text in (_variant(SIMPLE), SIMPLE.replace("\n", "\r"), "\ufeff" + SIMPLE):
        m = parse_bvh(text)
        assert m.skeleton.names == ref.skeleton.names
        assert m.channels == ref.channels
        np.testing.assert_array_equal(m.data, ref.data)
        assert m.frame_time_text == ".0083333"
        assert m.warnings == ()


def test_line_numbers_with_crlf_and_lone_cr() -> None:
    bad = SIMPLE.replace("OFFSET 0 10 0", "OFFSET 0 ten 0")
    for eol in ("\r\n", "\r"):
        with pytest.raises(BvhError, match=r"^x\.bvh: line 8: "):
            parse_bvh(bad.replace("\n", eol), "x.bvh")


def test_all_on_few_lines_and_several_frames_per_line() -> None:
    text = (
        "HIERARCHY ROOT A { OFFSET 0 0 0 CHANNELS 3 Xposition Yposition Zposition "
        "End Site { OFFSET 0 1 0 } } MOTION Frames: 3 Frame Time: 0.1\n"
        "0 0 0 1 1 1\n2 2 2\n"
    )
    m = parse_bvh(text)
    np.testing.assert_array_equal(m.data, [[0, 0, 0], [1, 1, 1], [2, 2, 2]])
    assert m.warnings == ()


def test_braces_glued_and_names_with_colons() -> None:
    text = SIMPLE.replace("ROOT Hips\n{", "ROOT mixamorig:Hips{").replace("  }\n}", "  }}")
    m = parse_bvh(text)
    assert m.skeleton.names == ("mixamorig:Hips", "Spine")


def test_position_after_rotation_partial_channels_and_scale() -> None:
    text = """HIERARCHY
ROOT R
{
  OFFSET 5 6 7
  CHANNELS 3 Zrotation Yposition Xscale
  JOINT C
  {
    OFFSET 1 0 0
    CHANNELS 2 Yrotation Xposition
  }
}
MOTION
Frames: 1
Frame Time: 0.04
90 100 2 -90 3
"""
    m = parse_bvh(text)
    t, q, s = local_transforms(m)
    np.testing.assert_allclose(t[0], [[5, 100, 7], [3, 0, 0]])  # only the axes present
    np.testing.assert_allclose(s[0], [[2, 1, 1], [1, 1, 1]])
    want = Rotation.from_euler("Z", 90, degrees=True).as_quat()
    assert abs(np.dot(q[0, 0], want)) == pytest.approx(1.0)
    # child: T(root) R(root) S(root) applied to (3, 0, 0): scale x2, turn +X to +Y
    np.testing.assert_allclose(world_positions(m)[0, 1], [5, 106, 7], atol=1e-12)
    # the leaf joint without End Site has no end site
    assert m.skeleton.end_site_parents.size == 0


HIERARCHY_ONLY = SIMPLE.split("MOTION")[0]


def test_zero_frames() -> None:
    m = parse_bvh(HIERARCHY_ONLY + "MOTION\nFrames: 0\nFrame Time: 0.041667\n")
    assert m.data.shape == (0, 9) and m.n_frames == 0
    assert world_positions(m).shape == (0, 2, 3)
    assert world_positions(m, end_sites=True).shape == (0, 3, 3)
    assert world_matrices(m).shape == (0, 2, 4, 4)
    assert [a.shape for a in local_transforms(m)] == [(0, 2, 3), (0, 2, 4), (0, 2, 3)]


def test_one_frame() -> None:
    m = parse_bvh(HIERARCHY_ONLY + "MOTION\nFrames: 1\nFrame Time: 0.1\n" + "0 " * 9)
    assert m.data.shape == (1, 9)
    np.testing.assert_allclose(world_positions(m)[0], [[0, 0, 0], [0, 10, 0]])


def test_deep_chain_does_not_exhaust_the_stack() -> None:
    n = 3000  # deeper than Python's default recursion limit
    text = "HIERARCHY\nROOT j0 { OFFSET 0 0 0 CHANNELS 1 Zrotation\n"
    text += "".join(f"JOINT j{k} {{ OFFSET 1 0 0 CHANNELS 1 Zrotation\n" for k in range(1, n))
    text += "}" * n + "\nMOTION\nFrames: 1\nFrame Time: 0.1\n" + "0 " * n + "\n"
    m = parse_bvh(text)
    assert m.skeleton.parents[-1] == n - 2
    np.testing.assert_allclose(world_positions(m)[0, -1], [n - 1, 0, 0])


def test_more_data_lines_than_frames_warns() -> None:
    m = parse_bvh(SIMPLE.replace("Frames: 2", "Frames: 1"), "x.bvh")
    assert m.n_frames == 1
    assert m.warnings == (
        "x.bvh: line 17: MOTION: 2 data lines but Frames: 1 declares; using the first 1",
    )


def test_junk_after_the_declared_frames_warns() -> None:
    m = parse_bvh(SIMPLE + "1 2 3\n}\n", "j.bvh")
    assert m.n_frames == 2
    assert m.warnings == (
        "j.bvh: line 21: MOTION: data after the 2 frames that Frames: declares is not whole "
        "frames of numbers; ignored from here",
    )


def test_no_channels_at_all() -> None:
    m = parse_bvh("HIERARCHY ROOT a { OFFSET 1 2 3 } MOTION Frames: 3 Frame Time: 0.1\n")
    assert m.data.shape == (3, 0) and m.channels == ((),)
    np.testing.assert_allclose(world_positions(m), np.full((3, 1, 3), [1, 2, 3]))


def test_two_roots_forest_and_warning() -> None:
    body = SIMPLE.split("MOTION")[0].removeprefix("HIERARCHY\n")
    second = body.replace("Hips", "Hips2").replace("Spine", "Spine2")
    motion = "MOTION\nFrames: 1\nFrame Time: 0.1\n" + " ".join(["0"] * 18) + "\n"
    m = parse_bvh("HIERARCHY\n" + body + second + motion, "t.bvh")
    assert m.skeleton.parents.tolist() == [-1, 0, -1, 2]
    assert m.channel_start.tolist() == [0, 6, 9, 15]
    (w,) = m.warnings
    assert "2 ROOT blocks" in w and "'Hips' (line 2)" in w and "'Hips2' (line 16)" in w
    np.testing.assert_allclose(world_positions(m)[0, 3], [0, 10, 0])


def test_duplicate_joint_name_renamed_like_blender() -> None:
    text = SIMPLE.replace("JOINT Spine", "JOINT Hips")
    m = parse_bvh(text, "d.bvh")
    assert m.skeleton.names == ("Hips", "Hips.001")
    (w,) = m.warnings
    assert "line 6" in w and "line 2" in w and "'Hips.001'" in w


def test_multi_word_name_and_end_site_label() -> None:
    text = SIMPLE.replace("JOINT Spine", "JOINT Left Spine").replace("End Site", "End Site tip")
    m = parse_bvh(text, "n.bvh")
    assert m.skeleton.names == ("Hips", "Left_Spine")
    (w,) = m.warnings
    assert "line 6" in w and "'Left Spine'" in w and "'Left_Spine'" in w


def test_latin1_file(tmp_path: Path) -> None:
    p = tmp_path / "latin.bvh"
    p.write_bytes(SIMPLE.replace("Spine", "Épine").encode("latin-1"))
    m = read_bvh(p)
    assert m.skeleton.names[1] == "Épine"
    assert m.warnings == (f"{p}: file is not UTF-8; decoded as Latin-1",)


def test_read_missing_file_and_folder(tmp_path: Path) -> None:
    with pytest.raises(BvhError, match="file not found"):
        read_bvh(tmp_path / "nope.bvh")
    with pytest.raises(BvhError, match="folder"):
        read_bvh(tmp_path)


# ----------------------------------------------------------------------------- bad files

# file, line, words the message must contain
BAD = [
    ("bvh_unexpected_token.bvh", 8, ["unexpected 'OFSET'", "Spine", "expected OFFSET"]),
    ("bvh_missing_open_brace.bvh", 7, ["missing '{'", "JOINT 'Spine'"]),
    ("bvh_missing_close_brace.bvh", 15, ["missing '}'", "ROOT 'Hips'", "line 2", "MOTION"]),
    ("bvh_truncated_hierarchy.bvh", 9, ["missing '}'", "end of file", "truncated"]),
    ("bvh_missing_motion.bvh", 15, ["missing MOTION"]),
    ("bvh_no_root.bvh", 2, ["no ROOT"]),
    ("bvh_no_hierarchy.bvh", 1, ["expected HIERARCHY", "HIERARCHIE"]),
    ("bvh_channels_count.bvh", 5, ["declares 7 channels but lists 6", "Hips"]),
    ("bvh_unknown_channel.bvh", 9, ["unknown channel name 'Xrot'", "Xrotation"]),
    ("bvh_offset_not_number.bvh", 8, ["'1O' is not a number", "OFFSET"]),
    ("bvh_offset_short.bvh", 13, ["2 numbers", "needs 3", "End Site"]),
    ("bvh_inf_offset.bvh", 8, ["OFFSET", "inf", "finite"]),
    ("bvh_end_without_site.bvh", 11, ["expected 'Site' after 'End'"]),
    ("bvh_frames_missing.bvh", 17, ["expected 'Frames:'"]),
    ("bvh_frames_not_integer.bvh", 17, ["Frames:", "'two'", "whole number"]),
    ("bvh_frame_time_zero.bvh", 18, ["Frame Time", "> 0"]),
    ("bvh_non_numeric.bvh", 20, ["non-numeric value 'x1'"]),
    ("bvh_nan_data.bvh", 20, ["nan", "frame 1", "Spine", "Yrotation"]),
    ("bvh_row_count.bvh", 19, ["10 values", "9 channels"]),
    ("bvh_truncated_row.bvh", 20, ["5 of 9 values", "truncated"]),
    ("bvh_truncated_frames.bvh", 20, ["2 of the 3 frames", "line 17", "truncated"]),
]


def test_every_bad_fixture_is_listed() -> None:
    on_disk = {p.name for p in (FIXTURES / "bad").glob("bvh_*.bvh")}
    assert on_disk == {name for name, _, _ in BAD}


@pytest.mark.parametrize(("name", "line", "words"), BAD, ids=[b[0] for b in BAD])
def test_bad_file_message(name: str, line: int, words: list[str]) -> None:
    path = FIXTURES / "bad" / name
    with pytest.raises(BvhError) as info:
        read_bvh(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: line {line}: "), msg
    assert "\n" not in msg and info.value.hint, msg
    for word in words:
        assert word in msg, msg


def test_mutated_input_raises_only_bvh_errors() -> None:
    """Seeded random edits of a valid file: a Motion or a BvhError, never anything else."""
    rng = random.Random(7)
    pieces = ["{", "}", "End", "Site", "JOINT", "OFFSET", "CHANNELS", "3", "nan", "\n", ":", "x"]
    outcomes = set()
    for _ in range(300):
        t = SIMPLE
        for _ in range(rng.randint(1, 3)):
            p = rng.randrange(len(t) + 1)
            op = rng.random()
            if op < 0.3:
                t = t[:p]
            elif op < 0.7:
                t = t[:p] + " " + rng.choice(pieces) + " " + t[p:]
            else:
                t = t[:p] + t[p + rng.randint(1, 12) :]
        try:
            world_positions(parse_bvh(t, "m.bvh"), end_sites=True)
            outcomes.add("ok")
        except BvhError as e:
            assert str(e).startswith("m.bvh: line "), str(e)
            outcomes.add("error")
    assert outcomes == {"ok", "error"}


# ----------------------------------------------------------------------------- kinematics


def _random_clip(rng: np.random.Generator, n_joints: int = 9, n_frames: int = 6):
    """A random forest with random channel subsets and orders, as BVH text and as records."""
    axes = ["X", "Y", "Z"]
    parents = [-1] + [int(rng.integers(0, j)) for j in range(1, n_joints)]
    parents[5] = -1  # a second root
    joints = []
    for j in range(n_joints):
        rot = [f"{a}rotation" for a in rng.permutation(axes)[: rng.integers(1, 4)]]
        pos = [f"{a}position" for a in axes if rng.random() < 0.4]
        scl = [f"{a}scale" for a in axes if rng.random() < 0.2]
        chans = rot + pos + scl
        chans = [chans[i] for i in rng.permutation(len(chans))]  # any listing order
        joints.append((f"j{j}", parents[j], rng.uniform(-5, 5, 3), chans))
    children = {j: [k for k in range(n_joints) if parents[k] == j] for j in range(n_joints)}
    lines = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        name, p, off, chans = joints[j]
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if p < 0 else 'JOINT'} {name}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET {off[0]:.17g} {off[1]:.17g} {off[2]:.17g}")
        lines.append(f"{pad}  CHANNELS {len(chans)} {' '.join(chans)}")
        for c in children[j]:
            emit(c, depth + 1)
        if not children[j]:
            lines.append(f"{pad}  End Site {{ OFFSET 0 1.5 0 }}")
        lines.append(pad + "}")

    # parents first, as the file lists them: depth-first from each root
    order: list[int] = []

    def walk(j: int) -> None:
        order.append(j)
        for c in children[j]:
            walk(c)

    for r in (j for j in range(n_joints) if parents[j] < 0):
        walk(r)
        emit(r, 0)
    n_ch = sum(len(joints[j][3]) for j in order)
    data = rng.uniform(-180, 180, (n_frames, n_ch))
    lines += ["MOTION", f"Frames: {n_frames}", "Frame Time: 0.1"]
    lines += [" ".join(f"{v:.17g}" for v in row) for row in data]
    # records in file order, parents as file-order indices
    where = {orig: i for i, orig in enumerate(order)}
    records = [
        (name, -1 if p < 0 else where[p], off, chans)
        for name, p, off, chans in (joints[j] for j in order)
    ]
    return "\n".join(lines) + "\n", records, data


def _naive_world(records, data) -> np.ndarray:
    """Per-frame, per-joint 4x4 matrices: T(offset with positions replaced) R S."""
    out = np.zeros((len(data), len(records), 3))
    for f, row in enumerate(data):
        col = 0
        world = []
        for parent, off, chans in (r[1:] for r in records):
            vals = dict(zip(chans, row[col : col + len(chans)], strict=True))
            col += len(chans)
            t = np.array(off, float)
            s = np.ones(3)
            for k, a in enumerate("XYZ"):
                t[k] = vals.get(f"{a}position", t[k])
                s[k] = vals.get(f"{a}scale", 1.0)
            rot = [c for c in chans if c.endswith("rotation")]
            r = Rotation.from_euler(
                "".join(c[0] for c in rot), [vals[c] for c in rot], degrees=True
            )
            m = np.eye(4)
            m[:3, :3] = r.as_matrix() @ np.diag(s)
            m[:3, 3] = t
            world.append(m if parent < 0 else world[parent] @ m)
            out[f, len(world) - 1] = world[-1][:3, 3]
    return out


def test_fk_matches_naive_per_frame_matrices() -> None:
    rng = np.random.default_rng(3)
    for _ in range(3):
        text, records, data = _random_clip(rng)
        m = parse_bvh(text)
        assert [r[0] for r in records] == list(m.skeleton.names)
        assert m.skeleton.parents.tolist() == [r[1] for r in records]
        want = _naive_world(records, data)
        got = world_positions(m)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
        mats = world_matrices(m)
        np.testing.assert_allclose(mats[..., :3, 3], got, atol=1e-12)
        np.testing.assert_allclose(
            mats[..., 3, :], np.broadcast_to([0, 0, 0, 1], got.shape[:2] + (4,))
        )


def test_local_rotations_match_scipy_intrinsic_euler() -> None:
    rng = np.random.default_rng(11)
    text, records, data = _random_clip(rng, n_frames=20)
    m = parse_bvh(text)
    _, q, _ = local_transforms(m)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-12)
    for j, (_, _, _, chans) in enumerate(records):
        cols = [int(m.channel_start[j]) + k for k, c in enumerate(chans) if c.endswith("rotation")]
        order = "".join(chans[c - int(m.channel_start[j])][0] for c in cols)
        want = Rotation.from_euler(order, data[:, cols], degrees=True).as_quat()
        np.testing.assert_allclose(np.abs(np.sum(q[:, j] * want, axis=-1)), 1.0, atol=1e-12)


@pytest.mark.parametrize(
    ("text", "fps"),
    [
        ("0.0333333", 30.0),
        ("0.03333333", 30.0),
        (".0083333", 120.0),
        ("0.0416667", 24.0),
        ("0.04", 25.0),
        ("0.010000", 100.0),
        ("0.1234", 1 / 0.1234),  # no whole rate within the text's rounding
        ("0.033", 30.0),  # 1/30 written to three decimals
        ("0.0330", 1 / 0.033),  # four decimals: 1/30 would be 0.0333
        ("3.3333333e-02", 1 / 0.033333333),  # exponent form: taken as written
    ],
)
def test_frame_rate_is_the_whole_rate_the_text_rounds(text: str, fps: float) -> None:
    clip = (
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xrotation Yrotation Zrotation\n"
        f" End Site\n {{\n  OFFSET 0 1 0\n }}\n}}\nMOTION\nFrames: 1\nFrame Time: {text}\n0 0 0\n"
    )
    assert parse_bvh(clip).fps == pytest.approx(fps, rel=1e-12)
