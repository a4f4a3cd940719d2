"""Reads stay where they are allowed, and declared sizes cannot exhaust memory.

glTF buffer and image URIs are confined to the model's folder (plus
``--allow-path`` folders); USD stages, with ``--confine``, to the given folders,
checked before a layer is read; file size, triangles, joints and frames are
capped with options to raise them. Fixtures are built in code. See
docs/reliability.md.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import pytest

from usdrig.cli import main
from usdrig.errors import GltfError, InputError, UsdInputError
from usdrig.io import ReadOptions, load_scene
from usdrig.io.bvh import parse_bvh

TRIANGLE = struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0)


def gltf(folder: Path, uri: str, *, image: str | None = None, name: str = "m.gltf") -> Path:
    """A one-triangle glTF in *folder* whose buffer is at *uri*."""
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": 3,
                "type": "VEC3",
                "min": [0, 0, 0],
                "max": [1, 1, 0],
            }
        ],
        "bufferViews": [{"buffer": 0, "byteLength": 36}],
        "buffers": [{"uri": uri, "byteLength": 36}],
    }
    if image is not None:
        doc["images"] = [{"uri": image}]
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(json.dumps(doc))
    return path


@pytest.fixture
def outside(tmp_path: Path) -> Path:
    """A buffer file outside the model's folder."""
    d = tmp_path / "elsewhere"
    d.mkdir()
    (d / "tri.bin").write_bytes(TRIANGLE)
    return d / "tri.bin"


def test_a_buffer_beside_the_model_and_in_a_subfolder_is_read(tmp_path: Path) -> None:
    model = tmp_path / "model"
    (model / "data").mkdir(parents=True)
    (model / "data" / "tri.bin").write_bytes(TRIANGLE)
    scene = load_scene(gltf(model, "data/tri.bin"))
    assert scene.triangles.shape == (1, 3)
    assert load_scene(gltf(model, "./data/../data/tri%2Ebin", name="n.gltf")).triangles.size == 3


@pytest.mark.parametrize(
    ("uri", "words"),
    [
        ("/etc/hostname", "buffer uri '/etc/hostname' is an absolute path"),
        ("../../../../etc/hostname", "points outside the model's folder"),
        ("%2Fetc%2Fhostname", "is an absolute path"),
        ("..%2Felsewhere%2Ftri.bin", "points outside the model's folder"),
        ("C:/Windows/win.ini", "is an absolute path"),
    ],
)
def test_a_buffer_outside_the_folder_is_refused(
    tmp_path: Path, outside: Path, uri: str, words: str, capsys
) -> None:
    path = gltf(tmp_path / "model", uri)
    with pytest.raises(GltfError) as err:
        load_scene(path)
    line = err.value.one_line()
    assert words in line and "buffers[0].uri" in line and "--allow-path" in line
    assert "bytes" not in line  # nothing about the outside file's size is revealed
    # Through the command line: one line, exit 2.
    assert main(["inspect", str(path)]) == 2
    err_text = capsys.readouterr().err
    assert len(err_text.strip().splitlines()) == 1 and words in err_text


def test_a_symlink_out_of_the_folder_is_refused(tmp_path: Path, outside: Path) -> None:
    model = tmp_path / "model"
    model.mkdir()
    (model / "tri.bin").symlink_to(outside)
    with pytest.raises(GltfError, match="points outside the model's folder"):
        load_scene(gltf(model, "tri.bin"))


def test_allow_path_lets_a_trusted_folder_in(tmp_path: Path, outside: Path, capsys) -> None:
    rel = gltf(tmp_path / "model", "../elsewhere/tri.bin")
    absolute = gltf(tmp_path / "model", str(outside), name="abs.gltf")
    read = ReadOptions(allow_paths=(outside.parent,))
    assert load_scene(rel, read).triangles.shape == (1, 3)
    assert load_scene(absolute, read).triangles.shape == (1, 3)
    other = ReadOptions(allow_paths=(tmp_path / "model",))
    with pytest.raises(GltfError, match="is an absolute path"):
        load_scene(absolute, other)
    assert main(["inspect", str(rel), "--allow-path", str(outside.parent), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["triangles"] == 1


def test_an_image_outside_the_folder_is_refused(tmp_path: Path) -> None:
    model = tmp_path / "model"
    model.mkdir()
    (model / "tri.bin").write_bytes(TRIANGLE)
    with pytest.raises(GltfError, match=r"images\[0\].uri: image uri '/etc/hostname'"):
        load_scene(gltf(model, "tri.bin", image="/etc/hostname"))
    with pytest.raises(GltfError, match="image uri '../x.png' points outside"):
        load_scene(gltf(model, "tri.bin", image="../x.png"))
    # A missing image inside the folder is still only a warning.
    scene = load_scene(gltf(model, "tri.bin", image="missing.png"))
    assert any("missing.png" in w for w in scene.warnings)


# -- USD: --confine ---------------------------------------------------------------------

PART = """#usda 1.0
(
    defaultPrim = "Part"
    metersPerUnit = 1
    upAxis = "Y"
)
def Mesh "Part"
{
    int[] faceVertexCounts = [3]
    int[] faceVertexIndices = [0, 1, 2]
    point3f[] points = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]
}
"""


def usd_asset(tmp_path: Path, ref: str) -> Path:
    (tmp_path / "lib").mkdir(exist_ok=True)
    (tmp_path / "lib" / "part.usda").write_text(PART)
    (tmp_path / "asset").mkdir(exist_ok=True)
    root = tmp_path / "asset" / "root.usda"
    root.write_text(
        '#usda 1.0\n(\n    defaultPrim = "Root"\n    metersPerUnit = 1\n    upAxis = "Y"\n)\n'
        f'def Xform "Root"\n{{\n    def "A" (\n        references = @{ref}@\n    )\n'
        "    {\n    }\n"
        f'    def "B" (\n        references = @{ref}@\n    )\n    {{\n        double3 '
        "xformOp:translate = (3, 0, 0)\n        uniform token[] xformOpOrder = "
        '["xformOp:translate"]\n    }\n}\n'
    )
    return root


def test_usd_references_are_free_by_default_and_confined_on_request(tmp_path: Path) -> None:
    root = usd_asset(tmp_path, "../lib/part.usda")
    assert load_scene(root).triangles.shape == (2, 3)
    assert load_scene(root, ReadOptions(confine=(tmp_path,))).triangles.shape == (2, 3)
    with pytest.raises(UsdInputError) as err:
        load_scene(root, ReadOptions(confine=(tmp_path / "asset",)))
    line = err.value.one_line()
    assert "@../lib/part.usda@ resolves to" in line and "outside the confining folders" in line
    assert "\n" not in line


def test_confine_checks_before_reading(tmp_path: Path, monkeypatch) -> None:
    """The layer outside is never opened: Sdf.Layer.FindOrOpen is never asked for it."""
    from pxr import Sdf

    root = usd_asset(tmp_path, "../lib/part.usda")
    opened: list[str] = []
    real = Sdf.Layer.FindOrOpen

    def spy(path, *args, **kwargs):
        opened.append(str(path))
        return real(path, *args, **kwargs)

    monkeypatch.setattr(Sdf.Layer, "FindOrOpen", staticmethod(spy))
    with pytest.raises(UsdInputError):
        load_scene(root, ReadOptions(confine=(tmp_path / "asset",)))
    assert opened and not [p for p in opened if "part.usda" in p]


def test_confine_refuses_a_root_file_outside(tmp_path: Path) -> None:
    root = usd_asset(tmp_path, "../lib/part.usda")
    with pytest.raises(UsdInputError, match="the file is outside the confining folders"):
        load_scene(root, ReadOptions(confine=(tmp_path / "lib",)))


def test_confine_through_the_commands(tmp_path: Path, capsys) -> None:
    root = usd_asset(tmp_path, "../lib/part.usda")
    asset = str(tmp_path / "asset")
    for argv in (
        ["inspect", str(root), "--confine", asset],
        ["check", str(root), "--confine", asset],
        ["rig", str(root), str(tmp_path / "out.usda"), "--confine", asset],
        ["preview", str(root), str(tmp_path / "out.png"), "--confine", asset],
    ):
        code = main(argv)
        err = capsys.readouterr().err
        assert code == 2, (argv, err)
        assert len(err.strip().splitlines()) == 1, err
        assert "outside the confining folders" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["asset", "lib"]
    assert main(["check", str(root), "--confine", str(tmp_path)]) == 0


CLIP_LAYER = """#usda 1.0
def Mesh "Part"
{
    point3f[] points.timeSamples = {
        0: [(0, 0, 0), (1, 0, 0), (0, 1, 0), (3, 0, 0), (4, 0, 0), (3, 1, 0)],
        1: [(0, 0, 0), (2, 0, 0), (0, 1, 0), (3, 0, 0), (4, 0, 0), (3, 1, 0)]
    }
}
"""


def clipped_asset(tmp_path: Path, manifest: bool = True, template: bool = False) -> Path:
    """asset/root.usda: two triangles whose points come from value clips in lib/."""
    (tmp_path / "lib").mkdir(exist_ok=True)
    for name in ("clip.usda", "clip.001.usda", "clip.002.usda"):
        (tmp_path / "lib" / name).write_text(CLIP_LAYER)
    (tmp_path / "asset").mkdir(exist_ok=True)
    if template:
        clips = (
            '            string templateAssetPath = "../lib/clip.###.usda"\n'
            "            double templateStartTime = 1\n"
            "            double templateEndTime = 2\n"
            "            double templateStride = 1\n"
        )
    else:
        clips = (
            "            asset[] assetPaths = [@../lib/clip.usda@]\n"
            "            double2[] active = [(0, 0)]\n"
            "            double2[] times = [(0, 0), (1, 1)]\n"
        )
    if manifest:
        clips += "            asset manifestAssetPath = @../lib/clip.usda@\n"
    root = tmp_path / "asset" / "root.usda"
    root.write_text(
        '#usda 1.0\n(\n    defaultPrim = "Part"\n    metersPerUnit = 1\n    upAxis = "Y"\n'
        "    startTimeCode = 0\n    endTimeCode = 1\n)\n"
        'def Mesh "Part" (\n    clips = {\n        dictionary default = {\n'
        f'{clips}            string primPath = "/Part"\n        }}\n    }}\n)\n{{\n'
        "    int[] faceVertexCounts = [3, 3]\n    int[] faceVertexIndices = [0, 1, 2, 3, 4, 5]\n"
        "    point3f[] points = [(0, 0, 0), (1, 0, 0), (0, 1, 0),\n"
        "                        (3, 0, 0), (4, 0, 0), (3, 1, 0)]\n}\n"
    )
    return root


COMMANDS = ("inspect", "check", "rig", "preview")


def _argv(command: str, root: Path, tmp_path: Path, folder: Path) -> list[str]:
    out = {"rig": ["out.usda"], "preview": ["out.png"]}.get(command, [])
    return [command, str(root), *[str(tmp_path / o) for o in out], "--confine", str(folder)]


@pytest.mark.parametrize(
    ("manifest", "template", "message"),
    [
        (True, False, "value clip @../lib/clip.usda@ resolves to"),  # opened when read
        (False, False, "value clip @../lib/clip.usda@ resolves to"),  # opened when composed
        (False, True, "value clip template @../lib/clip.###.usda@ looks in"),
    ],
)
def test_confine_refuses_value_clips_outside(
    tmp_path: Path, capsys, manifest: bool, template: bool, message: str
) -> None:
    """USD opens clip layers itself (no composition arc names them): they are checked first."""
    root = clipped_asset(tmp_path, manifest, template)
    for command in COMMANDS:
        code = main(_argv(command, root, tmp_path, tmp_path / "asset"))
        err = capsys.readouterr().err
        assert code == 2, (command, err)
        assert len(err.strip().splitlines()) == 1 and message in err, (command, err)
        assert "outside the confining folders" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["asset", "lib"]
    # Confined to a folder that holds the clips, every command reads them.
    for command in COMMANDS:
        assert main(_argv(command, root, tmp_path, tmp_path)) in (0, 1), command
        assert "outside" not in capsys.readouterr().err


def test_clip_paths_authored_as_strings_are_checked_without_a_crash(tmp_path: Path, capsys):
    """USD ignores clip paths authored as strings; the walk checks them all the same."""
    root = clipped_asset(tmp_path)
    text = root.read_text()
    text = text.replace("asset[] assetPaths = [@../lib/clip.usda@]", "int assetPaths = 1")
    text = text.replace(
        "asset manifestAssetPath = @../lib/clip.usda@",
        'string manifestAssetPath = "../lib/clip.usda"',
    )
    root.write_text(text)
    for command in ("inspect", "check"):
        assert main(_argv(command, root, tmp_path, tmp_path / "asset")) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1, err
        assert "value clip @../lib/clip.usda@ resolves to" in err


@pytest.mark.parametrize("command", COMMANDS)
def test_the_second_check_after_the_stage_opens(
    tmp_path: Path, capsys, monkeypatch, command: str
) -> None:
    """A layer or clip the walk did not see is still refused once the stage is composed.

    The walk is made blind (as a resolver that answers differently when
    composing would make it); the check of the composed stage must catch
    what it missed, in the readers and in check and preview alike.
    """
    from usdrig.io import usd_confine, usd_open

    monkeypatch.setattr(usd_confine, "_clip_assets", lambda layer: [])
    root = clipped_asset(tmp_path, manifest=True)  # the clip layer is not open after composing
    assert main(_argv(command, root, tmp_path, tmp_path / "asset")) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "</Part> uses the value clip" in err and "outside the confining folders" in err

    for module in (usd_confine, usd_open):  # the readers' name and the commands'
        monkeypatch.setattr(module, "confined_layers", lambda path, folders: [])
    root = usd_asset(tmp_path, "../lib/part.usda")
    assert main(_argv(command, root, tmp_path, tmp_path / "asset")) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "the stage uses " in err and "part.usda, outside the confining folders" in err


def test_confine_on_the_shared_usd_kit(shared_data: Path) -> None:
    kit = shared_data / "meshes" / "usd-mini-car-kit"
    sedan = kit / "assets" / "vehicles" / "sedan" / "asset" / "sedanFullAsset.usda"
    free = load_scene(sedan)
    assert load_scene(sedan, ReadOptions(confine=(kit,))).triangles.shape == free.triangles.shape
    with pytest.raises(UsdInputError, match="wheelVariants.usda, outside the confining"):
        load_scene(sedan, ReadOptions(confine=(sedan.parent,)))


# -- limits -------------------------------------------------------------------------------


def test_file_size_limit(tmp_path: Path, capsys) -> None:
    (tmp_path / "tri.bin").write_bytes(TRIANGLE)
    path = gltf(tmp_path, "tri.bin")
    with pytest.raises(InputError, match="over the limit of 0.0001 MB.*--max-file-mb"):
        load_scene(path, ReadOptions(max_file_mb=0.0001))
    assert main(["inspect", str(path), "--max-file-mb", "0.0001"]) == 2
    assert "--max-file-mb" in capsys.readouterr().err


def test_triangle_limit_gltf_and_usd(tmp_path: Path) -> None:
    (tmp_path / "tri.bin").write_bytes(TRIANGLE)
    path = gltf(tmp_path, "tri.bin")
    doc = json.loads(path.read_text())
    doc["nodes"].append({"mesh": 0})  # the mesh used twice: two triangles
    doc["scenes"][0]["nodes"].append(1)
    path.write_text(json.dumps(doc))
    assert load_scene(path, ReadOptions(max_triangles=2)).triangles.shape == (2, 3)
    with pytest.raises(InputError, match=r"nodes\[1\]|primitives\[0\]: 2 triangles, over the"):
        load_scene(path, ReadOptions(max_triangles=1))
    root = usd_asset(tmp_path, "../lib/part.usda")
    with pytest.raises(InputError, match="2 triangles, over the limit of 1; raise it with"):
        load_scene(root, ReadOptions(max_triangles=1))


def test_instancing_counts_against_the_triangle_limit(tmp_path: Path) -> None:
    """EXT_mesh_gpu_instancing multiplies triangles without bytes: the count is capped first."""
    (tmp_path / "tri.bin").write_bytes(TRIANGLE)
    path = gltf(tmp_path, "tri.bin")
    doc = json.loads(path.read_text())
    doc["accessors"].append({"componentType": 5126, "count": 1 << 24, "type": "VEC3"})
    doc["nodes"][0]["extensions"] = {"EXT_mesh_gpu_instancing": {"attributes": {"TRANSLATION": 1}}}
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="16777216 instances, over the limit of 1000"):
        load_scene(path, ReadOptions(max_triangles=1000))


CLIP = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 3 Xposition Yposition Zposition
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 0
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: FRAMES
Frame Time: 0.04
0 0 0
"""


def test_bvh_frame_and_joint_limits(tmp_path: Path, capsys) -> None:
    with pytest.raises(InputError, match="2 joints, over the limit of 1.*--max-joints"):
        parse_bvh(CLIP.replace("FRAMES", "1"), "c.bvh", ReadOptions(max_joints=1))
    huge = CLIP.replace("FRAMES", str(10**15))
    with pytest.raises(InputError, match="line 17: 1000000000000000 frames, over the limit"):
        parse_bvh(huge, "c.bvh")
    path = tmp_path / "c.bvh"
    path.write_text(CLIP.replace("FRAMES", "5"))
    code = main(["motion", str(path), str(tmp_path / "o.usda"), "--max-frames", "4"])
    err = capsys.readouterr().err
    assert code == 2 and "5 frames, over the limit of 4" in err and "--max-frames" in err


def test_a_zero_channel_clip_cannot_declare_endless_frames(tmp_path: Path, capsys) -> None:
    """With no channels only Frames: says how many frames there are: it is capped."""
    text = "HIERARCHY\nROOT A\n{\n  OFFSET 0 0 0\n  CHANNELS 0\n}\nMOTION\nFrames: 999999999999\n"
    path = tmp_path / "z.bvh"
    path.write_text(text + "Frame Time: 0.04\n")
    code = main(["motion", str(path), str(tmp_path / "o.usda")])
    err = capsys.readouterr().err
    assert code == 2 and "999999999999 frames, over the limit of 1000000" in err
    assert not (tmp_path / "o.usda").exists()
