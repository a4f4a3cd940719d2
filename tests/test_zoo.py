"""benchmarks/quality_zoo.py builds procedural toys with the rigs an artist would give them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from conftest import load_benchmark
from usdrig.io import load_scene
from usdrig.rig.build import rig_model
from usdrig.rig.components import split

zoo = load_benchmark("quality_zoo")


def test_a_seed_gives_the_same_character_and_bytes() -> None:
    a, b = zoo.zoo_character(5), zoo.zoo_character(5)
    assert a.description == b.description
    assert zoo.character_glb(a) == zoo.character_glb(b)
    assert json.dumps(zoo.character_gt(a)) == json.dumps(zoo.character_gt(b))
    assert zoo.zoo_character(6).description != a.description


def test_the_artist_rig_names_every_part_and_joint(tmp_path: Path) -> None:
    for seed in range(8):
        glb, gt_path, ch = zoo.write_character(seed, tmp_path)
        gt = json.loads(gt_path.read_text())
        nodes = {j["node"]: j for j in gt["joints"]}
        assert len(gt["parts"]) == len(ch.pieces)
        assert {p["dominant_node"] for p in gt["parts"]} <= set(nodes)
        roots = [j for j in gt["joints"] if j["parent_node"] is None]
        assert [j["name"] for j in roots] == ["Hips"]
        assert all(j["parent_node"] is None or j["parent_node"] in nodes for j in gt["joints"])
        # one component per part, standing on the floor, facing +Z with its left at +X
        scene = load_scene(glb)
        assert split(scene, "islands").n_components == len(ch.pieces)
        lo, hi = scene.bbox
        assert abs(lo[1]) < 1e-6 and hi[1] > 1.0
        names = [j["name"] for j in gt["joints"]]
        for j in gt["joints"]:
            if j["name"].endswith(".L"):
                assert j["bind_pos"][0] > 0 and j["name"][:-2] + ".R" in names


def test_the_shoulders_of_a_big_headed_toy_stay_with_their_arms(tmp_path: Path) -> None:
    # seed 21: a box head 1.5 torsos tall over T-posed arms on shoulder balls,
    # a weapon in the right hand; one upper arm grazes the head. One ball had
    # joined the head (a satellite) and the rig had found the front-back plane.
    glb, _gt, ch = zoo.write_character(21, tmp_path)
    assert ch.description["shoulder"] == "ball" and ch.description["pose"] == "T"
    rig = rig_model(split(load_scene(glb), "islands")).rig
    model = rig.model
    tri = model.scene.points[model.scene.triangles].mean(axis=1)
    centre = np.array([tri[model.tri_component == c].mean(0) for c in range(model.n_components)])
    pieces = [p.name for p in ch.pieces]
    joint = {name: int(rig.component_joint[i]) for i, name in enumerate(pieces)}
    assert np.allclose(centre[pieces.index("head")][0], 0.0, atol=1e-6)
    for side in ("L", "R"):
        assert joint[f"shoulder_{side}"] == joint[f"upperarm_{side}"]
        assert joint[f"shoulder_{side}"] != joint["head"]
