"""The main job on characters nobody tuned for: a zoo of procedural multi-part toys.

The shared characters are few, and a rule can fit them and no other. This
builds characters from a seed, each with the rig an artist would give it, and
measures them as ``quality_main.py`` and ``quality_rig.py`` measure the shared
ones (``../shared/tools/rigeval.py --gt [--motion]``), with the same targets.

A character is a trunk (a torso, with or without a pelvis under it), a head
(a box or a ball, 0.3 to 2.2 times the torso's height: big-headed toys
included), two arms (one to three segments; held out in a T-pose, in an
A-pose or hanging at the sides; flush against the torso or on shoulder
balls) and two legs (one to three segments, from stubs to long legs), plus
some of: a neck, ears, eyes, an antenna, a hat, a backpack, a belt, a tail, a
weapon in the right hand. Parts reach 2 % of the torso's height into the
parts they meet, as modelled parts do. Y is up, the character faces +Z, its
left is +X, its feet are on y = 0.

Its artist rig: one joint per body segment, pivoting where the segment meets
its parent (the shoulder ball's centre, the top of a thigh), named as
rigeval's classes read them (``Hips``, ``Spine``, ``Neck``, ``Head``,
``UpperArm.L``, ``LowerArm.L``, ``Hand.L``, ``UpperLeg.L``, ``LowerLeg.L``,
``Foot.L``, ``Tail1``); ears, eyes, hat and antenna are bound to the head,
the backpack and belt to the torso's joint, the weapon to the right hand,
the shoulder balls to the upper arms. That is how the shared artist rigs of
the Kenney, KayKit and Quaternius toys bind such parts.

Run: ``python benchmarks/quality_zoo.py [--data DIR] [--count N] [--first S]
[--clips A.bvh ...] [--json FILE] [--keep DIR]``. It prints one row per
character and clip and, per character, the targets met and missed, with the
character's description (so a failing one can be rebuilt from its seed with
``--first S --count 1 --keep DIR``).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh
from benchdata import default_data_dir

OVERLAP = 0.02  # how far a part reaches into the part it meets, in torso heights


@dataclass
class Piece:
    """One rigid part: a closed mesh in world coordinates and the artist joint moving it."""

    name: str
    mesh: trimesh.Trimesh
    joint: str


@dataclass
class Character:
    seed: int
    description: dict
    pieces: list[Piece] = field(default_factory=list)
    # name -> (parent name or "", pivot)
    joints: dict[str, tuple[str, np.ndarray]] = field(default_factory=dict)

    def joint(self, name: str, parent: str, pivot) -> None:
        self.joints[name] = (parent, np.asarray(pivot, np.float64))

    def part(self, name: str, mesh: trimesh.Trimesh, joint: str) -> None:
        self.pieces.append(Piece(name, mesh, joint))


def _box(extents, centre, rot: np.ndarray | None = None) -> trimesh.Trimesh:
    t = np.eye(4)
    if rot is not None:
        t[:3, :3] = rot
    t[:3, 3] = centre
    return trimesh.creation.box(extents=extents, transform=t)


def _cyl(radius: float, length: float, centre, axis) -> trimesh.Trimesh:
    """A cylinder of *length* along unit *axis*, centred on *centre*."""
    axis = np.asarray(axis, np.float64)
    axis = axis / np.linalg.norm(axis)
    t = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], axis)
    t[:3, 3] = centre
    return trimesh.creation.cylinder(radius=radius, height=length, sections=16, transform=t)


def _ball(radius: float, centre) -> trimesh.Trimesh:
    m = trimesh.creation.icosphere(subdivisions=2, radius=radius)
    m.apply_translation(centre)
    return m


def _rot_z(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def zoo_character(seed: int) -> Character:
    """The character of *seed*: the same parts, joints and bytes on every call."""
    rng = np.random.default_rng(seed)
    ov = OVERLAP
    d = {
        "torso": [float(rng.uniform(0.7, 1.4)), 1.0, float(rng.uniform(0.45, 0.9))],
        "pelvis": bool(rng.random() < 0.5),
        "head": str(rng.choice(["box", "ball"])),
        "head_size": float(rng.uniform(0.3, 2.2)),
        "neck": bool(rng.random() < 0.35),
        "legs": int(rng.integers(1, 4)),
        "leg_length": float(rng.uniform(0.35, 2.6)),
        "arms": int(rng.integers(1, 4)),
        "arm_length": float(rng.uniform(0.6, 2.2)),
        "pose": str(rng.choice(["T", "A", "down"])),
        "shoulder": str(rng.choice(["flush", "ball"])),
        "ears": bool(rng.random() < 0.4),
        "eyes": bool(rng.random() < 0.4),
        "antenna": bool(rng.random() < 0.3),
        "hat": bool(rng.random() < 0.3),
        "backpack": bool(rng.random() < 0.3),
        "belt": bool(rng.random() < 0.3),
        "tail": int(rng.choice([0, 0, 0, 1, 2])),
        "weapon": bool(rng.random() < 0.3),
    }
    ch = Character(seed, d)
    tw, th, td = d["torso"]
    leg_w = min(0.42 * tw, 0.45)
    leg_d = min(0.8 * td, 0.45)
    pelvis_h = 0.35 if d["pelvis"] else 0.0
    leg_top = d["leg_length"]
    # Legs, bottom-up: the foot reaches forward when the leg has one.
    base = leg_top + pelvis_h
    ch.joint("Hips", "", [0.0, leg_top + 0.5 * pelvis_h if pelvis_h else leg_top, 0.0])
    if d["pelvis"]:
        ch.part(
            "pelvis",
            _box([0.92 * tw, pelvis_h + ov, 0.9 * td], [0, leg_top + pelvis_h / 2, 0]),
            "Hips",
        )
        ch.joint("Spine", "Hips", [0.0, base, 0.0])
        trunk = "Spine"
    else:
        trunk = "Hips"
    ch.part("torso", _box([tw, th, td], [0, base + th / 2, 0]), trunk)
    top = base + th
    for side, sx in (("L", 1.0), ("R", -1.0)):
        x = sx * (0.5 * tw - 0.5 * leg_w - 0.02)
        n = d["legs"]
        if n == 1:
            ch.joint(f"Leg.{side}", "Hips", [x, leg_top, 0.0])
            # its sole on y = 0, its top into the hips
            leg = _box([leg_w, leg_top + ov / 2, leg_d], [x, (leg_top + ov / 2) / 2, 0])
            ch.part(f"leg_{side}", leg, f"Leg.{side}")
            continue
        foot_h = 0.12 * leg_top + 0.05 if n == 3 else 0.0
        knee = foot_h + 0.5 * (leg_top - foot_h)
        shin_lo = foot_h - ov / 2 if n == 3 else 0.0
        ch.joint(f"UpperLeg.{side}", "Hips", [x, leg_top, 0.0])
        ch.part(
            f"thigh_{side}",
            _box([leg_w, leg_top - knee + ov, leg_d], [x, (leg_top + knee) / 2, 0]),
            f"UpperLeg.{side}",
        )
        ch.joint(f"LowerLeg.{side}", f"UpperLeg.{side}", [x, knee, 0.0])
        ch.part(
            f"shin_{side}",
            # into the foot by half the overlap, or with its sole on y = 0
            _box(
                [0.9 * leg_w, knee - shin_lo + ov / 2, 0.9 * leg_d],
                [x, (knee + ov / 2 + shin_lo) / 2, 0],
            ),
            f"LowerLeg.{side}",
        )
        if n == 3:
            ch.joint(f"Foot.{side}", f"LowerLeg.{side}", [x, foot_h, 0.0])
            ch.part(
                f"foot_{side}",
                _box([leg_w, foot_h, 1.6 * leg_d], [x, foot_h / 2, 0.3 * leg_d]),
                f"Foot.{side}",
            )
    # Neck and head.
    hs = d["head_size"]
    head_parent = trunk
    if d["neck"]:
        nh = 0.18
        ch.joint("Neck", trunk, [0.0, top, 0.0])
        ch.part("neck", _cyl(0.15 * tw, nh + 2 * ov, [0, top + nh / 2, 0], [0, 1, 0]), "Neck")
        top += nh
        head_parent = "Neck"
    ch.joint("Head", head_parent, [0.0, top, 0.0])
    if d["head"] == "box":
        hw, hd = max(hs * 1.1, 0.4), max(hs, 0.4)
        ch.part("head", _box([hw, hs, hd], [0, top + hs / 2 - ov, 0]), "Head")
        half_w, half_d = hw / 2, hd / 2
        head_c = np.array([0.0, top + hs / 2 - ov, 0.0])
    else:
        r = 0.5 * hs
        head_c = np.array([0.0, top + r - 2 * ov, 0.0])
        ch.part("head", _ball(r, head_c), "Head")
        half_w = half_d = r
    head_top = head_c[1] + hs / 2
    if d["ears"]:
        for side, sx in (("L", 1.0), ("R", -1.0)):
            e = 0.25 * hs
            inset = ov if d["head"] == "box" else ov + 0.05 * half_w  # a ball curves away
            ch.part(
                f"ear_{side}",
                _box([e, 1.4 * e, 0.5 * e], head_c + [sx * (half_w + e / 2 - inset), 0.1 * hs, 0]),
                "Head",
            )
    if d["eyes"]:
        for side, sx in (("L", 1.0), ("R", -1.0)):
            e = 0.09 * hs
            ch.part(
                f"eye_{side}", _ball(e, head_c + [sx * 0.22 * hs, 0.08 * hs, half_d * 0.97]), "Head"
            )
    if d["antenna"]:
        ch.part(
            "antenna",
            _cyl(0.03 * hs + 0.01, 0.4 * hs, [0, head_top + 0.2 * hs - ov, 0], [0, 1, 0]),
            "Head",
        )
    if d["hat"]:
        ch.part(
            "hat",
            _box(
                [1.25 * 2 * half_w, 0.15 * hs, 1.25 * 2 * half_d],
                [0, head_top + 0.075 * hs - ov, 0],
            ),
            "Head",
        )
    if d["backpack"]:
        ch.part(
            "backpack",
            _box(
                [0.7 * tw, 0.7 * th, 0.35 * td], [0, base + 0.5 * th, -(td / 2 + 0.175 * td - ov)]
            ),
            trunk,
        )
    if d["belt"]:
        ch.part(
            "belt", _box([tw + 2 * ov, 0.12 * th, td + 2 * ov], [0, base + 0.08 * th, 0]), trunk
        )
    if d["tail"]:
        tail_parent, start = "Hips", np.array([0.0, leg_top + 0.3 * (pelvis_h or th), -td / 2])
        seg = 0.5
        direction = np.array([0.0, -0.5, -1.0]) / np.sqrt(1.25)
        for k in range(d["tail"]):
            name = f"Tail{k + 1}"
            ch.joint(name, tail_parent, start)
            ch.part(
                f"tail{k + 1}",
                _cyl(0.08, seg + 2 * ov, start + direction * seg / 2, direction),
                name,
            )
            start = start + direction * seg
            tail_parent = name
    # Arms: from the shoulder, along the pose's direction.
    arm_w = min(0.3 * tw, 0.32)
    arm_d = min(0.6 * td, 0.35)
    ball_r = 0.75 * max(arm_w, arm_d)  # a shoulder ball's radius
    shoulder_y = top - 0.2 * th - (0.18 if d["neck"] else 0.0)
    angle = {"T": 0.0, "A": 40.0, "down": 90.0}[d["pose"]]
    n = d["arms"]
    if d["pose"] == "down":
        # hanging hands end above the knees (half the leg's length up)
        hang_top = shoulder_y + 0.1
        if d["shoulder"] == "ball":
            hang_top = shoulder_y - 0.6 * ball_r  # below the ball's centre
        d["arm_length"] = min(d["arm_length"], hang_top - 0.5 * leg_top)
    la = d["arm_length"]
    lengths = {1: [la], 2: [0.5 * la, 0.5 * la], 3: [0.4 * la, 0.37 * la, 0.23 * la]}[n]
    names = {1: ["Arm"], 2: ["UpperArm", "LowerArm"], 3: ["UpperArm", "LowerArm", "Hand"]}[n]
    for side, sx in (("L", 1.0), ("R", -1.0)):
        rot = _rot_z(-sx * angle)  # the left arm turns clockwise seen from the front
        out = rot @ np.array([sx, 0.0, 0.0])
        if d["pose"] == "down":
            # hanging beside the torso, its inner face sunk into the torso's side
            origin = np.array([sx * (tw / 2 + arm_w / 2 - ov), shoulder_y + 0.1, 0.0])
        else:
            origin = np.array([sx * (tw / 2 - ov), shoulder_y, 0.0])
        parent = trunk
        if d["shoulder"] == "ball":
            r = ball_r
            # a hanging arm touches the leg below it at most (its inner face
            # flush with the torso's side), as a flush arm does
            reach = max(0.5 * r, 0.5 * arm_w - ov) if d["pose"] == "down" else 0.3 * r
            centre = np.array([sx * (tw / 2 + reach), shoulder_y, 0.0])
            ch.joint(f"{names[0]}.{side}", parent, centre)
            ch.part(f"shoulder_{side}", _ball(r, centre), f"{names[0]}.{side}")
            origin = centre + out * (0.6 * r)
            if d["pose"] == "down":
                origin = centre + np.array([0.0, -0.6 * r, 0.0])
        else:
            ch.joint(f"{names[0]}.{side}", parent, origin)
        pos = origin
        for k, (length, nm) in enumerate(zip(lengths, names, strict=True)):
            jn = f"{nm}.{side}"
            if k:
                ch.joint(jn, f"{names[k - 1]}.{side}", pos)
            w = arm_w * (1.0 - 0.08 * k)
            ext = np.array([length + ov, w, arm_d * (1.0 - 0.08 * k)])
            ch.part(f"{nm.lower()}_{side}", _box(ext, pos + out * (length / 2), rot), jn)
            pos = pos + out * length
        if d["weapon"] and side == "R":
            hand = pos - out * (0.5 * lengths[-1])
            ch.part(
                "weapon",
                _box([0.08, 1.6, 0.08], hand + np.array([0.0, 0.3, 0.0])),
                f"{names[-1]}.R",
            )
    return ch


def character_glb(ch: Character) -> bytes:
    """The character as a GLB: one node and mesh per part, in world coordinates."""
    scene = trimesh.Scene()
    for p in ch.pieces:
        scene.add_geometry(p.mesh.copy(), node_name=p.name, geom_name=p.name)
    return scene.export(file_type="glb")


def character_gt(ch: Character) -> dict:
    """The artist rig in the shared ``gt/*.gt.json`` form rigeval reads."""
    names = list(ch.joints)
    node = {n: i + 1 for i, n in enumerate(names)}
    joints = [
        {
            "node": node[n],
            "name": n,
            "parent_node": node[par] if par else None,
            "bind_pos": [round(float(x), 6) for x in pos],
            "animated": True,
        }
        for n, (par, pos) in ch.joints.items()
    ]
    parts = []
    for p in ch.pieces:
        v = np.asarray(p.mesh.vertices)
        parts.append(
            {
                "n_tris": int(len(p.mesh.faces)),
                "centroid": [round(float(x), 6) for x in v.mean(axis=0)],
                "bbox_min": [round(float(x), 6) for x in v.min(axis=0)],
                "bbox_max": [round(float(x), 6) for x in v.max(axis=0)],
                "dominant_node": node[p.joint],
                "dominant_name": p.joint,
                "rigid": True,
            }
        )
    return {
        "source": f"benchmarks/quality_zoo.py seed {ch.seed}",
        "frame": "Y up, metres",
        "joints": joints,
        "parts": parts,
    }


def write_character(seed: int, folder: Path) -> tuple[Path, Path, Character]:
    ch = zoo_character(seed)
    folder.mkdir(parents=True, exist_ok=True)
    glb = folder / f"zoo_{seed:03d}.glb"
    gt = folder / f"zoo_{seed:03d}.gt.json"
    glb.write_bytes(character_glb(ch))
    gt.write_text(json.dumps(character_gt(ch), indent=1))
    return glb, gt, ch


def describe(d: dict) -> str:
    bits = [
        f"head {d['head']} {d['head_size']:.2f}",
        f"legs {d['legs']}x{d['leg_length']:.2f}",
        f"arms {d['arms']}x{d['arm_length']:.2f} {d['pose']} {d['shoulder']}",
    ]
    bits += [
        k
        for k in ("pelvis", "neck", "ears", "eyes", "antenna", "hat", "backpack", "belt", "weapon")
        if d[k]
    ]
    if d["tail"]:
        bits.append(f"tail {d['tail']}")
    return ", ".join(bits)


def main() -> int:
    import quality_main
    import quality_rig

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(default_data_dir()))
    ap.add_argument("--count", type=int, default=24)
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--clips", nargs="*", default=None)
    ap.add_argument("--json", default=None)
    ap.add_argument("--keep", default=None, help="keep models, gt files and stages in this folder")
    args = ap.parse_args()
    data = Path(args.data)
    rigeval = data.parent / "tools" / "rigeval.py"
    clips = [data / "motion" / "clips" / c for c in (args.clips or quality_main.CLIPS)]
    rows, rigs = [], []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.keep) if args.keep else Path(tmp)
        for seed in range(args.first, args.first + args.count):
            glb, gt, ch = write_character(seed, out)
            r = quality_rig.measure(glb, gt, out, rigeval, "islands")
            r["description"] = describe(ch.description)
            rigs.append(r)
            for clip in clips:
                m = quality_main.measure(glb, gt, clip, out, rigeval)
                m["misses"] = quality_main._misses(m)
                rows.append(m)
            print(f"measured zoo_{seed:03d}: {r['description']}", file=sys.stderr)
    print(
        "| character | clip | semantic | angle median | within 30 deg | worst chunk "
        "| dislocation median / p95 % | biped | misses |"
    )
    print("|" + " --- |" * 9)
    for m in rows:
        checks = f"{m['biped_correct']}/{m['biped_checks']}" if m["biped_checks"] else "-"
        print(
            f"| {m['model']} | {m['clip']} | {m['semantic_agreement']} | {m['angle_median_deg']} "
            f"| {m['within_30deg']} | {m['worst_chunk']} | {m['dislocation_median_pct']} / "
            f"{m['dislocation_p95_pct']} | {checks} | {'; '.join(m['misses'])} |"
        )
    print()
    print(
        "| character | description | rig: joints / artist, recall, ARI, moving-joint error % "
        "| runs meeting every target |"
    )
    print("| --- | --- | --- | --- |")
    for r in rigs:
        mine = [m for m in rows if m["model"] == r["model"]]
        ok = sum(not m["misses"] for m in mine)
        print(
            f"| {r['model']} | {r['description']} | {r['rig_joints']} / {r['gt_joints']}, "
            f"{r['cut_recall']}, {r['ari']}, {r['joint_err_moving_pct']} | {ok}/{len(mine)} |"
        )
    n_rig = sum(quality_rig._meets(r) for r in rigs)
    n_ok = sum(not m["misses"] for m in rows)
    print()
    print(
        f"runs meeting every target: {n_ok} of {len(rows)}; "
        f"rigs meeting the rig targets: {n_rig} of {len(rigs)}"
    )
    counts = {}
    for m in rows:
        for miss in m["misses"]:
            key = miss.split()[0]
            counts[key] = counts.get(key, 0) + 1
    print("misses by target: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    if args.json:
        Path(args.json).write_text(json.dumps({"runs": rows, "rigs": rigs}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
