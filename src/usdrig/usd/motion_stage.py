"""BVH clip to UsdSkel: the ``usdrig motion`` job.

Writes a SkelRoot (the default prim) holding a Skeleton (joints as parent-first
paths, bind and rest transforms from the BVH rest pose) and a SkelAnimation
bound to it, with translations, rotations and scales at every frame. Time codes
are frames ``0 .. N-1`` and ``timeCodesPerSecond = framesPerSecond = 1 / frame
time``, so a player shows the clip at its recorded rate.

Units and axes: BVH files carry neither. The clip's units (``motion_meters_per_unit``,
default 0.01: centimetres, as in most capture libraries) and up axis
(``motion_up_axis``, default Y as the format's convention) are stated by the
caller; the stage is authored in ``meters_per_unit`` and ``up_axis``, which
default to the clip's own so that nothing is rescaled unless asked.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from usdrig.core.names import valid_identifier
from usdrig.io.clip import Motion
from usdrig.io.options import ReadOptions
from usdrig.motion.kinematics import local_transforms
from usdrig.usd import schema
from usdrig.usd import skel as usdskel
from usdrig.usd.stage import StageSettings, create_stage, save_stage


@dataclass(frozen=True)
class MotionOptions:
    """How a clip is placed on the stage."""

    motion_up_axis: str = "Y"  # up axis the clip was recorded in; "auto": detected
    motion_meters_per_unit: float = 0.01  # size of one clip unit in metres
    up_axis: str | None = None  # stage up axis; None: the clip's
    meters_per_unit: float | None = None  # stage units; None: the clip's
    root_name: str = ""  # SkelRoot prim name; "" derives it from the file name


@dataclass(frozen=True)
class MotionStageResult:
    stage: object  # pxr.Usd.Stage
    root_path: str
    skeleton_path: str
    animation_path: str
    joints: list[str]
    frames: int
    fps: float
    warnings: tuple[str, ...] = field(default_factory=tuple)


def axis_conversion(src_up: str, dst_up: str) -> Rotation:
    """The rotation that takes a *src_up* frame to a *dst_up* frame (Y and Z up, right-handed).

    Y-up to Z-up is +90 degrees about X (Y goes to Z, Z goes to -Y), the
    convention of Blender's and Maya's exporters.
    """
    if src_up == dst_up:
        return Rotation.identity()
    angle = 90.0 if (src_up, dst_up) == ("Y", "Z") else -90.0
    return Rotation.from_euler("x", angle, degrees=True)


def retime_and_place(
    motion: Motion, options: MotionOptions
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Local joint transforms of *motion* in stage axes and units.

    Returns
    -------
    translations : (F, J, 3), rotations : (F, J, 4) (x, y, z, w), scales : (F, J, 3),
    rest_translations : (J, 3)
    """
    up = options.up_axis or options.motion_up_axis
    mpu = options.meters_per_unit or options.motion_meters_per_unit
    k = options.motion_meters_per_unit / mpu
    t, q, s = local_transforms(motion)
    rest_t = motion.skeleton.offsets * k
    t = t * k
    conv = axis_conversion(options.motion_up_axis, up)
    roots = motion.skeleton.roots
    if up != options.motion_up_axis and roots.size:
        # Only roots change: their parent space is the stage, every other
        # joint's parent space is its parent joint.
        f = t.shape[0]
        rt = t[:, roots].reshape(-1, 3)
        rq = q[:, roots].reshape(-1, 4)
        t[:, roots] = conv.apply(rt).reshape(f, roots.size, 3)
        q[:, roots] = (conv * Rotation.from_quat(rq)).as_quat().reshape(f, roots.size, 4)
        rest_t = rest_t.copy()
        rest_t[roots] = conv.apply(rest_t[roots])
    return t, q, s, rest_t


def rest_pose_matrices(
    parents: np.ndarray, rest_t: np.ndarray, root_rotation: Rotation
) -> tuple[np.ndarray, np.ndarray]:
    """Bind (skeleton-space) and rest (parent-space) matrices of a BVH rest pose.

    The BVH rest pose has every rotation zero, so a joint's rest matrix is its
    offset; roots also carry the axis conversion.
    """
    n = parents.shape[0]
    rest = usdskel.translation_matrices(rest_t)
    rot = np.eye(4)
    rot[:3, :3] = root_rotation.as_matrix().T  # USD matrices act on row vectors
    roots = parents < 0
    rest[roots] = rot @ rest[roots]
    bind = np.empty_like(rest)
    for j in range(n):
        p = parents[j]
        bind[j] = rest[j] if p < 0 else rest[j] @ bind[p]
    return bind, rest


def motion_to_stage(motion: Motion, options: MotionOptions | None = None) -> MotionStageResult:
    """Build an in-memory UsdSkel stage for *motion*.

    ``options.motion_up_axis = "auto"`` detects the clip's up axis as the main
    job does (:func:`usdrig.motion.frame.motion_frame`: feet to hips); a clip
    that stands along X or upside down is taken as Y-up, with a warning.
    """
    options = options or MotionOptions()
    notes: list[str] = []
    if options.motion_up_axis == "auto":
        from usdrig.motion.frame import motion_frame

        found = motion_frame(motion).up_axis
        if found not in ("Y", "Z"):
            notes.append(
                f"{motion.file}: the clip stands along {found}; converted as Y-up "
                "(give --motion-up-axis Y or Z)"
            )
            found = "Y"
        options = replace(options, motion_up_axis=found)
    up = options.up_axis or options.motion_up_axis
    mpu = options.meters_per_unit or options.motion_meters_per_unit
    f = motion.n_frames
    settings = StageSettings(
        up_axis=up,
        meters_per_unit=mpu,
        time_codes_per_second=motion.fps,
        start_time_code=0.0,
        end_time_code=float(max(f - 1, 0)),
        comment=f"motion from {Path(motion.file).name}" if motion.file else "",
    )
    root_name = options.root_name or valid_identifier(Path(motion.file).stem or "Motion")
    root = f"/{root_name}"
    stage = create_stage(settings, default_prim=root_name)
    from pxr import UsdSkel  # local: keeps module import light for the CLI's --help

    UsdSkel.Root.Define(stage, root)
    schema.author_provenance(stage.GetRootLayer(), root, schema.provenance_of_motion(motion))
    sk = motion.skeleton
    joints = usdskel.joint_paths(sk.names, sk.parents)
    t, q, s, rest_t = retime_and_place(motion, options)
    bind, rest = rest_pose_matrices(sk.parents, rest_t, axis_conversion(options.motion_up_axis, up))
    skel_path = f"{root}/Skeleton"
    anim_path = f"{skel_path}/Animation"
    skel = usdskel.author_skeleton(stage, skel_path, joints, bind, rest, list(sk.names))
    rest_q = usdskel.identity_quaternions(sk.n_joints)
    conv_q = axis_conversion(options.motion_up_axis, up).as_quat()
    rest_q[sk.parents < 0] = conv_q
    usdskel.author_animation(
        stage,
        anim_path,
        joints,
        t,
        q,
        s,
        np.arange(f, dtype=np.float64),
        rest=(rest_t, rest_q, np.ones((sk.n_joints, 3))),
    )
    usdskel.bind_animation(skel, anim_path)
    return MotionStageResult(
        stage=stage,
        root_path=root,
        skeleton_path=skel_path,
        animation_path=anim_path,
        joints=joints,
        frames=f,
        fps=motion.fps,
        warnings=(*motion.warnings, *notes),
    )


def write_motion(
    bvh_path: str | os.PathLike[str],
    out_path: str | os.PathLike[str],
    options: MotionOptions | None = None,
    progress: Callable[[str], None] | None = None,
    read: ReadOptions | None = None,
) -> MotionStageResult:
    """Read *bvh_path*, convert it and save it atomically to *out_path*.

    *progress*, if given, receives one short message per stage of the work;
    *read* holds the limits on the clip (:mod:`usdrig.io.options`).
    """
    from usdrig.core.paths import refuse_output_over_inputs
    from usdrig.io import load_motion
    from usdrig.usd.stage import check_output_path

    say = progress or (lambda _msg: None)
    check_output_path(out_path)  # fail on a bad target before parsing a long clip
    refuse_output_over_inputs(out_path, [bvh_path])
    motion = load_motion(bvh_path, read or ReadOptions())
    say(f"read {bvh_path}: {motion.skeleton.n_joints} joints, {motion.n_frames} frames")
    result = motion_to_stage(motion, options)
    say("authored Skeleton and SkelAnimation")
    save_stage(result.stage, out_path)
    return result
