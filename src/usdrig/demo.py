"""Procedural demo inputs: a multi-part robot (GLB) and a walk cycle (BVH) that fit it.

Everything is generated from two tables in this module, so the demo needs no
downloaded data and gives byte-identical files on every run:

- :data:`PARTS`: the robot's rigid parts (boxes and cylinders), one row each:
  name, shape, bounding-box size, centre and material. Neighbouring parts
  overlap by :data:`OVERLAP` (5 mm, 1-2 % of a part's size) where they meet, so
  the contact graph is connected, and is a tree: parts that are not neighbours
  are at least 3 cm apart.
- :data:`JOINTS`: the walk skeleton's joints at their rest positions, placed
  where the robot's parts meet, so the clip's proportions match the robot.

Conventions of both files: Y up, metres in the GLB and centimetres in the BVH
(as in CMU and Bandai Namco captures), the character faces +Z with its left
side at +X, feet on y = 0, about 1.8 m tall.
"""

from __future__ import annotations

import json
import os
from io import StringIO
from pathlib import Path
from typing import NamedTuple

import numpy as np

from usdrig.core.files import write_bytes_atomic
from usdrig.core.glb import glb_container
from usdrig.errors import OutputPathError

# Where neighbouring parts meet, each reaches this far into the other (metres).
# 5 mm is 1-2 % of a limb part: enough for any contact epsilon to see the
# contact, too little to be visible.
OVERLAP: float = 0.005

# Segments around a cylinder. A multiple of 4 puts vertices at the four
# extremes, so a cylinder's bounding box is exactly its table size and a box
# resting on a cylinder's rim really reaches OVERLAP into it.
CYLINDER_SEGMENTS: int = 24


class Part(NamedTuple):
    """One rigid part of the robot: a closed box or cylinder."""

    name: str
    shape: str  # "box", or "cyl_x"/"cyl_y": a cylinder with its axis along X or Y
    size: tuple[float, float, float]  # bounding-box extents (x, y, z), metres
    center: tuple[float, float, float]  # bounding-box centre in the world, metres
    material: str  # a key of MATERIALS


# Base colours (linear RGBA) so that the rig output can keep the look.
MATERIALS: dict[str, tuple[float, float, float, float]] = {
    "shell": (0.86, 0.87, 0.89, 1.0),
    "frame": (0.33, 0.36, 0.40, 1.0),
    "joint": (0.10, 0.10, 0.12, 1.0),
    "accent": (0.95, 0.45, 0.10, 1.0),
    "visor": (0.10, 0.60, 0.95, 1.0),
}

# The robot, bottom-up per chain. Rows named "l_*" are the robot's left side
# (+X); the right side is their mirror image (see `_all_parts`). The comment of
# each row gives the y range and what the part reaches into by OVERLAP.
_TABLE: tuple[Part, ...] = (
    # Trunk and head.
    Part("pelvis", "box", (0.34, 0.16, 0.20), (0.0, 0.96, 0.0), "frame"),  # y 0.88-1.04
    Part("torso", "box", (0.26, 0.19, 0.16), (0.0, 1.13, 0.0), "frame"),  # pelvis, chest
    Part("chest", "box", (0.40, 0.28, 0.22), (0.0, 1.36, 0.0), "shell"),  # y 1.22-1.50
    Part("neck", "cyl_y", (0.09, 0.08, 0.09), (0.0, 1.535, 0.0), "joint"),  # chest, head
    Part("head", "box", (0.20, 0.20, 0.22), (0.0, 1.67, 0.0), "shell"),  # y 1.57-1.77
    Part("visor", "box", (0.16, 0.05, 0.02), (0.0, 1.69, 0.115), "visor"),  # head front (+Z)
    Part("antenna", "cyl_y", (0.02, 0.035, 0.02), (0.0, 1.7825, 0.0), "accent"),  # top 1.80
    # Left arm, hanging at the side, 3 cm clear of the chest.
    Part("l_shoulder", "cyl_x", (0.13, 0.11, 0.11), (0.26, 1.44, 0.0), "joint"),  # chest side
    Part("l_upper_arm", "box", (0.07, 0.20, 0.08), (0.265, 1.29, 0.0), "shell"),  # shoulder
    Part("l_elbow", "cyl_x", (0.09, 0.09, 0.09), (0.265, 1.15, 0.0), "joint"),  # upper arm
    Part("l_forearm", "box", (0.065, 0.20, 0.075), (0.265, 1.01, 0.0), "shell"),  # elbow
    Part("l_hand", "box", (0.05, 0.12, 0.09), (0.265, 0.855, 0.0), "frame"),  # forearm
    # Left leg; the foot reaches forward (+Z) from the ankle.
    Part("l_thigh", "box", (0.10, 0.34, 0.11), (0.11, 0.715, 0.0), "shell"),  # pelvis, knee
    Part("l_knee", "cyl_x", (0.12, 0.10, 0.10), (0.11, 0.50, 0.0), "joint"),  # y 0.45-0.55
    Part("l_shin", "box", (0.08, 0.38, 0.09), (0.11, 0.265, 0.0), "shell"),  # knee, foot
    Part("l_foot", "box", (0.11, 0.08, 0.26), (0.11, 0.04, 0.05), "accent"),  # y 0-0.08
)


def _all_parts(table: tuple[Part, ...]) -> tuple[Part, ...]:
    """The table plus the mirror image (x -> -x) of every left part, named "r_*"."""
    right = tuple(
        p._replace(name="r_" + p.name[2:], center=(-p.center[0], p.center[1], p.center[2]))
        for p in table
        if p.name.startswith("l_")
    )
    return table + right


PARTS: tuple[Part, ...] = _all_parts(_TABLE)


class Joint(NamedTuple):
    """One joint of the walk skeleton at its rest position."""

    name: str
    parent: str  # "" for the root
    position: tuple[float, float, float]  # world rest position, metres


# The skeleton of the walk, parents first, each joint where two robot parts
# meet (the pivot a rig of the robot would use) and arms hanging down as in the
# robot. Names follow the CMU/Bandai convention.
JOINTS: tuple[Joint, ...] = (
    Joint("Hips", "", (0.0, 0.96, 0.0)),  # pelvis centre
    Joint("Spine", "Hips", (0.0, 1.04, 0.0)),  # pelvis | torso
    Joint("Chest", "Spine", (0.0, 1.22, 0.0)),  # torso | chest
    Joint("Neck", "Chest", (0.0, 1.50, 0.0)),  # chest | neck
    Joint("Head", "Neck", (0.0, 1.57, 0.0)),  # neck | head
    Joint("LeftShoulder", "Chest", (0.05, 1.44, 0.0)),  # clavicle, inside the chest
    Joint("LeftArm", "LeftShoulder", (0.265, 1.44, 0.0)),  # shoulder cylinder axis
    Joint("LeftForeArm", "LeftArm", (0.265, 1.15, 0.0)),  # elbow cylinder axis
    Joint("LeftHand", "LeftForeArm", (0.265, 0.91, 0.0)),  # forearm | hand
    Joint("RightShoulder", "Chest", (-0.05, 1.44, 0.0)),
    Joint("RightArm", "RightShoulder", (-0.265, 1.44, 0.0)),
    Joint("RightForeArm", "RightArm", (-0.265, 1.15, 0.0)),
    Joint("RightHand", "RightForeArm", (-0.265, 0.91, 0.0)),
    Joint("LeftUpLeg", "Hips", (0.11, 0.88, 0.0)),  # pelvis | thigh
    Joint("LeftLeg", "LeftUpLeg", (0.11, 0.50, 0.0)),  # knee cylinder axis
    Joint("LeftFoot", "LeftLeg", (0.11, 0.08, 0.0)),  # shin | foot
    Joint("RightUpLeg", "Hips", (-0.11, 0.88, 0.0)),
    Joint("RightLeg", "RightUpLeg", (-0.11, 0.50, 0.0)),
    Joint("RightFoot", "RightLeg", (-0.11, 0.08, 0.0)),
)

# BVH End Sites: (parent joint, world rest position in metres). The toe sits on
# the floor, so a flat foot on the ground has its End Site at y = 0.
END_SITES: tuple[tuple[str, tuple[float, float, float]], ...] = (
    ("Head", (0.0, 1.80, 0.0)),  # antenna tip
    ("LeftHand", (0.265, 0.795, 0.0)),  # finger tips
    ("RightHand", (-0.265, 0.795, 0.0)),
    ("LeftFoot", (0.11, 0.0, 0.17)),  # toe tip on the floor
    ("RightFoot", (-0.11, 0.0, 0.17)),
)

ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
JOINT_CHANNELS = ("Zrotation", "Xrotation", "Yrotation")

# Gait of the walk. A gait cycle (two steps) of 1 s is an ordinary adult
# cadence of 120 steps a minute, and 60 % of it on the ground per foot is the
# usual stance share. The feet stay level (a robot does not roll heel to toe),
# which limits the step: at 0.9 m/s the planted foot is at most 27 cm ahead of
# or behind the hip, and the knees stay bent by 16 degrees or more.
CYCLE_SECONDS: float = 1.0
WALK_SPEED: float = 0.9  # m/s along +Z
STANCE_FRACTION: float = 0.6  # share of the cycle each foot is planted
STEP_HEIGHT: float = 0.06  # m, how high the ankle lifts in mid swing
# The hips never get further from an ankle than this share of the leg length,
# so the knee never locks straight (where the leg IK has no unique answer).
LEG_REACH: float = 0.99
ARM_SWING: float = 15.0  # degrees of upper arm pitch, opposite to the leg of its side
ELBOW_BEND: float = 15.0  # degrees, +-ELBOW_SWING: more bent while the arm is forward
ELBOW_SWING: float = 10.0
CHEST_YAW: float = 4.0  # degrees the chest turns with the arms; the neck turns it back

CM_PER_M: float = 100.0


# --------------------------------------------------------------------------- robot


def _box(size: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A closed box centred on the origin, 4 vertices per face for flat normals.

    Parameters
    ----------
    size : (3,) float
        Extents along x, y, z.

    Returns
    -------
    points : (24, 3) float
    normals : (24, 3) float
    triangles : (12, 3) int
        Counter-clockwise seen from outside.
    """
    eye = np.eye(3)
    # Per face: outward normal n and in-plane axes u, v with u x v = n, so the
    # corners (-1,-1), (1,-1), (1,1), (-1,1) in (u, v) run counter-clockwise.
    n = np.array([eye[0], -eye[0], eye[1], -eye[1], eye[2], -eye[2]])
    u = np.array([eye[1], eye[2], eye[2], eye[0], eye[0], eye[1]])
    v = np.cross(n, u)
    corners = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])  # (4, 2)
    unit = (
        n[:, None, :]
        + corners[None, :, 0, None] * u[:, None, :]
        + corners[None, :, 1, None] * v[:, None, :]
    )  # (6, 4, 3) corners of the cube [-1, 1]^3
    points = (unit * (0.5 * size)).reshape(-1, 3)
    normals = np.repeat(n, 4, axis=0)
    quad = np.array([[0, 1, 2], [0, 2, 3]])
    triangles = (4 * np.arange(6)[:, None, None] + quad[None]).reshape(-1, 3)
    return points, normals, triangles


def _cylinder(
    size: np.ndarray, axis: int, segments: int = CYLINDER_SEGMENTS
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A closed cylinder centred on the origin: smooth side, flat caps.

    Parameters
    ----------
    size : (3,) float
        Bounding-box extents; ``size[axis]`` is the length, the diameter is the
        larger of the other two.
    axis : int
        0, 1 or 2: the cylinder's axis.
    segments : int
        Vertices around the rim.

    Returns
    -------
    points : (4 * segments + 2, 3) float
        Bottom side ring, top side ring, bottom cap (centre, ring), top cap.
    normals : (4 * segments + 2, 3) float
    triangles : (4 * segments, 3) int
        Counter-clockwise seen from outside.
    """
    eye = np.eye(3)
    a, b, c = eye[axis], eye[(axis + 1) % 3], eye[(axis + 2) % 3]  # b x c = a
    radius = 0.5 * max(size[(axis + 1) % 3], size[(axis + 2) % 3])
    half = 0.5 * size[axis] * a
    theta = 2.0 * np.pi * np.arange(segments) / segments
    radial = np.cos(theta)[:, None] * b + np.sin(theta)[:, None] * c  # (S, 3)
    rim = radius * radial
    k = np.arange(segments)
    k1 = (k + 1) % segments

    bottom, top = rim - half, rim + half
    cap_bottom = np.vstack([-half, bottom])  # centre first
    cap_top = np.vstack([half, top])
    points = np.vstack([bottom, top, cap_bottom, cap_top])
    normals = np.vstack(
        [radial, radial, np.tile(-a, (segments + 1, 1)), np.tile(a, (segments + 1, 1))]
    )

    s = segments
    cb, ct = 2 * s, 3 * s + 1  # index of each cap's centre
    side = np.concatenate(
        [np.stack([k, k1, s + k1], axis=1), np.stack([k, s + k1, s + k], axis=1)]
    )  # the rim runs b -> c, so (along rim) x (up the axis) points outward
    fan_bottom = np.stack([np.full(s, cb), cb + 1 + k1, cb + 1 + k], axis=1)
    fan_top = np.stack([np.full(s, ct), ct + 1 + k, ct + 1 + k1], axis=1)
    triangles = np.concatenate([side, fan_bottom, fan_top])
    return points, normals, triangles


def part_mesh(part: Part) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The triangle mesh of one part in its own frame (centred on the origin).

    Returns
    -------
    points : (P, 3) float64
    normals : (P, 3) float64, unit length
    triangles : (T, 3) int64, counter-clockwise seen from outside
    """
    size = np.asarray(part.size, dtype=np.float64)
    if part.shape == "box":
        return _box(size)
    if part.shape in ("cyl_x", "cyl_y"):
        return _cylinder(size, axis="xy".index(part.shape[-1]))
    raise ValueError(f"part {part.name!r}: unknown shape {part.shape!r}")


def _pad4(data: bytes, fill: bytes) -> bytes:
    """`data` padded with `fill` to a multiple of 4 bytes (glTF alignment)."""
    return data + fill * (-len(data) % 4)


def robot_glb_bytes() -> bytes:
    """The demo robot as a binary glTF 2.0 file.

    One node per part of :data:`PARTS` (named after it, translated to its
    centre) under a root node ``"robot"``; each node has its own mesh with one
    indexed triangle primitive (POSITION, NORMAL, uint16 indices) and one of
    the :data:`MATERIALS`. The bytes are identical on every call.

    Returns
    -------
    bytes
        The GLB file.
    """
    material_names = list(MATERIALS)
    chunks: list[bytes] = []
    offset = 0
    accessors: list[dict] = []
    views: list[dict] = []
    meshes: list[dict] = []
    nodes: list[dict] = [{"name": "robot", "children": list(range(1, len(PARTS) + 1))}]

    def add(array: np.ndarray, target: int, accessor: dict) -> int:
        nonlocal offset
        data = _pad4(array.tobytes(), b"\0")
        views.append(
            {"buffer": 0, "byteOffset": offset, "byteLength": array.nbytes, "target": target}
        )
        accessors.append({"bufferView": len(views) - 1, **accessor})
        chunks.append(data)
        offset += len(data)
        return len(accessors) - 1

    for i, part in enumerate(PARTS):
        points, normals, triangles = part_mesh(part)
        p32 = points.astype("<f4")
        count = int(p32.shape[0])
        position = add(
            p32,
            34962,  # ARRAY_BUFFER
            {
                "componentType": 5126,  # FLOAT
                "count": count,
                "type": "VEC3",
                # The exact float32 extremes, as the glTF validator compares them.
                "min": [float(x) for x in p32.min(axis=0)],
                "max": [float(x) for x in p32.max(axis=0)],
            },
        )
        normal = add(
            normals.astype("<f4"),
            34962,
            {"componentType": 5126, "count": count, "type": "VEC3"},
        )
        indices = add(
            triangles.astype("<u2").ravel(),
            34963,  # ELEMENT_ARRAY_BUFFER
            {"componentType": 5123, "count": int(triangles.size), "type": "SCALAR"},
        )
        meshes.append(
            {
                "name": part.name,
                "primitives": [
                    {
                        "attributes": {"POSITION": position, "NORMAL": normal},
                        "indices": indices,
                        "material": material_names.index(part.material),
                        "mode": 4,  # TRIANGLES
                    }
                ],
            }
        )
        nodes.append({"name": part.name, "mesh": i, "translation": [float(x) for x in part.center]})

    binary = b"".join(chunks)
    gltf = {
        "asset": {"version": "2.0", "generator": "usdrig demo"},
        "scene": 0,
        "scenes": [{"name": "robot", "nodes": [0]}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": [
            {
                "name": name,
                "pbrMetallicRoughness": {
                    "baseColorFactor": list(rgba),
                    "metallicFactor": 0.2,
                    "roughnessFactor": 0.6,
                },
            }
            for name, rgba in MATERIALS.items()
        ],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(binary)}],
    }
    text = json.dumps(gltf, separators=(",", ":"), ensure_ascii=True).encode("ascii")
    return glb_container(text, binary)


# --------------------------------------------------------------------------- walk


def _leg_ik(
    hip: np.ndarray, ankle: np.ndarray, thigh: float, shin: float
) -> tuple[np.ndarray, np.ndarray]:
    """Two-bone IK of a leg in its sagittal (Y-Z) plane, for all frames at once.

    Parameters
    ----------
    hip, ankle : (F, 3) float
        Hip joint and ankle target, same frame, metres; only y and z are used.
    thigh, shin : float
        Bone lengths, metres.

    Returns
    -------
    pitch : (F,) float
        Thigh rotation about X in degrees; negative swings the leg forward (+Z).
    knee : (F,) float
        Shin rotation about X relative to the thigh in degrees, >= 0 (the knee
        points forward).
    """
    dy, dz = ankle[:, 1] - hip[:, 1], ankle[:, 2] - hip[:, 2]
    dist = np.hypot(dy, dz)
    # Rotating the straight-down bone (0, -1, 0) about X by a gives
    # (0, -cos a, -sin a): the angle of the hip-ankle line is atan2(-dz, -dy).
    line = np.arctan2(-dz, -dy)
    # Law of cosines: the inner knee angle, and the thigh's angle off the line.
    inner = np.arccos(np.clip((thigh**2 + shin**2 - dist**2) / (2 * thigh * shin), -1, 1))
    off = np.arccos(np.clip((thigh**2 + dist**2 - shin**2) / (2 * thigh * dist), -1, 1))
    return np.degrees(line - off), np.degrees(np.pi - inner)


def walk_channels(frames: int = 60, fps: float = 30.0) -> tuple[np.ndarray, np.ndarray]:
    """Channel values of the procedural walk, for all frames at once.

    The clip holds a whole number of gait cycles (the number nearest to
    ``frames / fps / CYCLE_SECONDS``, at least one), so it loops: the frame
    after the last has the pose of the first, moved forward by the distance
    walked. The hips move forward (+Z) at a constant speed; each foot is
    planted for :data:`STANCE_FRACTION` of the cycle (it does not slide) and
    swings to the next footprint in an arc, the right foot half a cycle after
    the left. The hips ride as high as the legs reach (this gives the vertical
    bob), the legs follow the feet by IK, the ankles keep the feet level, and
    the arms swing against the legs.

    Parameters
    ----------
    frames : int
        Number of frames, >= 1.
    fps : float
        Frames per second, > 0.

    Returns
    -------
    root_position : (F, 3) float
        Hips position in centimetres.
    rotations : (F, J, 3) float
        Euler angles in degrees per joint of :data:`JOINTS`, in the order of
        :data:`JOINT_CHANNELS` (Z, X, Y).
    """
    if int(frames) != frames or frames < 1:
        raise ValueError(f"frames must be a positive whole number, got {frames!r}")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps!r}")
    cycles = max(1, round(frames / fps / CYCLE_SECONDS))
    stride = WALK_SPEED * frames / (cycles * fps)  # metres per cycle
    time = cycles * np.arange(frames) / frames  # (F,) in cycles
    names = [j.name for j in JOINTS]
    rest = {j.name: np.array(j.position) for j in JOINTS}
    thigh = rest["LeftUpLeg"][1] - rest["LeftLeg"][1]
    shin = rest["LeftLeg"][1] - rest["LeftFoot"][1]
    rot = np.zeros((frames, len(JOINTS), 3))  # (F, J, [Z, X, Y])

    def set_angle(joint: str, axis: str, value: np.ndarray) -> None:
        rot[:, names.index(joint), "ZXY".index(axis)] = value

    # 1. Feet: planted from heel strike (u = 0) for STANCE_FRACTION of the
    #    cycle, centred under the hips, then an eased arc to the next footprint.
    sides = (("Left", 0.0), ("Right", 0.5))
    ankles = np.zeros((len(sides), frames, 3))  # (2, F, 3) world, metres
    for i, (side, lag) in enumerate(sides):
        cycle, u = np.divmod(time + lag, 1.0)
        swing = np.clip((u - STANCE_FRACTION) / (1.0 - STANCE_FRACTION), 0.0, 1.0)
        ease = 0.5 - 0.5 * np.cos(np.pi * swing)  # zero speed at lift-off and landing
        ankles[i, :, 0] = rest[f"{side}Foot"][0]
        ankles[i, :, 1] = rest[f"{side}Foot"][1] + STEP_HEIGHT * np.sin(np.pi * swing)
        ankles[i, :, 2] = stride * (cycle - lag + 0.5 * STANCE_FRACTION + ease)

    # 2. Hips: constant speed; as high as both legs reach, at most LEG_REACH.
    hip_z = stride * time
    reach = LEG_REACH * (thigh + shin)
    dz = ankles[:, :, 2] - hip_z
    hip_y = np.min(ankles[:, :, 1] + np.sqrt(np.maximum(reach**2 - dz**2, 0.0)), axis=0)
    hip_drop = rest["Hips"][1] - rest["LeftUpLeg"][1]  # Hips joint above the hip joints
    root = np.stack([np.zeros(frames), hip_y + hip_drop, hip_z], axis=1)

    # 3. Legs by IK (the pelvis does not turn, so each leg stays in its Y-Z
    #    plane), ankles against the leg so the foot stays level; arms against
    #    the legs, the chest with the arms and the head looking ahead.
    for i, (side, lag) in enumerate(sides):
        hip = np.stack([ankles[i, :, 0], hip_y, hip_z], axis=1)
        pitch, knee = _leg_ik(hip, ankles[i], thigh, shin)
        set_angle(f"{side}UpLeg", "X", pitch)
        set_angle(f"{side}Leg", "X", knee)
        set_angle(f"{side}Foot", "X", -(pitch + knee))
        # cos is 1 at this side's heel strike, where this leg is furthest
        # forward and so this arm furthest back (positive pitch swings it back).
        arm = np.cos(2.0 * np.pi * (time + lag))
        set_angle(f"{side}Arm", "X", ARM_SWING * arm)
        set_angle(f"{side}ForeArm", "X", -(ELBOW_BEND - ELBOW_SWING * arm))
    # The left shoulder (+X) comes forward with the left arm; yaw about +Y
    # moves +X towards -Z, so the chest yaw has the sign of the left arm pitch.
    chest_yaw = CHEST_YAW * np.cos(2.0 * np.pi * time)
    set_angle("Chest", "Y", chest_yaw)
    set_angle("Neck", "Y", -chest_yaw)
    return root * CM_PER_M, rot


def _hierarchy() -> tuple[list[str], list[int]]:
    """The HIERARCHY section of the BVH (offsets in centimetres) and its joint order.

    Returns
    -------
    lines : list of str
        The section's lines, tab-indented.
    order : (J,) list of int
        Indices into :data:`JOINTS` in the depth-first order the section lists
        the joints, which is the order of the channel columns.
    """
    names = [j.name for j in JOINTS]
    rest = {j.name: np.array(j.position) for j in JOINTS}
    children: dict[str, list[str]] = {n: [] for n in names}
    for j in JOINTS[1:]:
        children[j.parent].append(j.name)
    ends = dict(END_SITES)
    lines = ["HIERARCHY"]
    order: list[int] = []

    def fmt(v: np.ndarray) -> str:
        return " ".join(f"{x:.6f}" for x in np.round(v * CM_PER_M, 6) + 0.0)

    def emit(name: str, depth: int) -> None:
        tab = "\t" * depth
        index = names.index(name)
        parent = JOINTS[index].parent
        order.append(index)
        if parent:
            lines.append(f"{tab}JOINT {name}")
            offset, channels = rest[name] - rest[parent], JOINT_CHANNELS
        else:
            lines.append(f"{tab}ROOT {name}")
            offset, channels = rest[name], ROOT_CHANNELS
        lines.append(f"{tab}{{")
        lines.append(f"{tab}\tOFFSET {fmt(offset)}")
        lines.append(f"{tab}\tCHANNELS {len(channels)} {' '.join(channels)}")
        for child in children[name]:
            emit(child, depth + 1)
        if name in ends:
            lines.append(f"{tab}\tEnd Site")
            lines.append(f"{tab}\t{{")
            lines.append(f"{tab}\t\tOFFSET {fmt(np.array(ends[name]) - rest[name])}")
            lines.append(f"{tab}\t}}")
        lines.append(f"{tab}}}")

    emit(JOINTS[0].name, 0)
    return lines, order


def walk_bvh_text(frames: int = 60, fps: float = 30.0) -> str:
    """The procedural walk of :func:`walk_channels` as BVH text.

    The skeleton is :data:`JOINTS` with :data:`END_SITES`, offsets in
    centimetres; the root has the channels :data:`ROOT_CHANNELS`, every other
    joint :data:`JOINT_CHANNELS`. Channel values are written ``"%.6f"`` and the
    Frame Time ``1 / fps`` as ``"%.8f"``, so the text is the same on every call.

    Parameters
    ----------
    frames : int
        Number of frames, >= 1.
    fps : float
        Frames per second, > 0.

    Returns
    -------
    str
        The BVH file, ``"\\n"`` line ends, ending with a newline.
    """
    root, rot = walk_channels(frames, fps)
    lines, order = _hierarchy()
    data = np.concatenate([root, rot[:, order].reshape(frames, -1)], axis=1)
    data = np.round(data, 6) + 0.0  # + 0.0 turns -0.0 into 0.0
    body = StringIO()
    np.savetxt(body, data, fmt="%.6f", delimiter=" ")
    lines += ["MOTION", f"Frames: {frames}", f"Frame Time: {1.0 / fps:.8f}"]
    return "\n".join(lines) + "\n" + body.getvalue()


# --------------------------------------------------------------------------- files


def write_demo_inputs(
    folder: str | os.PathLike[str], *, frames: int = 60, fps: float = 30.0
) -> tuple[Path, Path]:
    """Write ``robot.glb`` and ``walk.bvh`` into ``folder`` (created if missing).

    Each file is written to a temporary file in ``folder`` and then renamed, so
    a reader never sees half a file; like every output, readable by all (0644).

    Parameters
    ----------
    folder : path-like
        Destination folder.
    frames, fps : int, float
        Length and rate of the walk, see :func:`walk_bvh_text`.

    Returns
    -------
    (Path, Path)
        The paths of the robot and of the walk.
    """
    out = Path(folder)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputPathError(
            f"cannot create the folder: {err.strerror or err}",
            file=out,
            hint="give a folder you can write to",
        ) from err
    robot, walk = out / "robot.glb", out / "walk.bvh"
    write_bytes_atomic(robot, robot_glb_bytes())
    write_bytes_atomic(walk, walk_bvh_text(frames, fps).encode("ascii"))
    return robot, walk
