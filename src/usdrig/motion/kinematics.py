"""Vectorised forward kinematics of a clip (:class:`usdrig.io.clip.Motion`).

Local transforms and world positions are computed for all frames at once, with
the conventions of :mod:`usdrig.io.clip`: position channels replace the OFFSET,
Euler angles in degrees applied intrinsically in the CHANNELS order, a local
transform is translate * rotate * scale.
"""

from __future__ import annotations

import numpy as np

from usdrig.io.clip import (
    POSITION_CHANNELS,
    ROTATION_CHANNELS,
    SCALE_CHANNELS,
    Motion,
    Skeleton,
)

# --------------------------------------------------------------------------- kinematics
#
# Internally every per-frame array is joint-major and component-major,
# ``(J, 3|4, F)``: each joint's channel is then a contiguous run of frames, so
# the Euler conversion works on whole rows and forward kinematics indexes a
# joint without copying. The public functions return frame-major arrays.


def _channel_columns(motion: Motion, names: tuple[str, ...]) -> tuple[np.ndarray, ...]:
    """Joint, axis and data column of every channel in ``names`` (one per axis).

    Returns
    -------
    joints, axes, columns : (K,) int64
    """
    joints, axes, columns = [], [], []
    for j, (chans, start) in enumerate(zip(motion.channels, motion.channel_start, strict=True)):
        for k, ch in enumerate(chans):
            if ch in names:
                joints.append(j)
                axes.append(names.index(ch))
                columns.append(int(start) + k)
    return tuple(np.asarray(a, np.int64) for a in (joints, axes, columns))


def _rotation_groups(motion: Motion) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Joints grouped by Euler order, e.g. ``"ZXY"`` -> (joints (G,), columns (G, len(order)))."""
    groups: dict[str, tuple[list[int], list[list[int]]]] = {}
    for j, (chans, start) in enumerate(zip(motion.channels, motion.channel_start, strict=True)):
        cols = [int(start) + k for k, ch in enumerate(chans) if ch in ROTATION_CHANNELS]
        if cols:
            order = "".join(chans[c - int(start)][0] for c in cols)
            joint_list, col_list = groups.setdefault(order, ([], []))
            joint_list.append(j)
            col_list.append(cols)
    return {
        order: (np.asarray(js, np.int64), np.asarray(cs, np.int64).reshape(len(js), len(order)))
        for order, (js, cs) in sorted(groups.items())
    }


def _euler_to_quat(order: str, degrees: np.ndarray) -> np.ndarray:
    """Intrinsic Euler angles to unit quaternions, equal to scipy's ``from_euler(order)``.

    Written in numpy because scipy 1.17's ``Rotation.from_euler`` takes 0.2 s
    for the 140k angle triples of a 4511-frame, 31-joint clip (measured), more
    than the whole parse; this takes a few milliseconds. Intrinsic means each
    elemental rotation is about the already rotated axes, i.e. the elemental
    quaternions are right-multiplied in the listed order.

    Parameters
    ----------
    order : str
        One to three uppercase axes, e.g. ``"ZXY"``, ``"X"``.
    degrees : (len(order), ...) float64
        Angles, component first.

    Returns
    -------
    (4, ...) float64
        Components x, y, z, w first.
    """
    half = np.radians(degrees) * 0.5
    sin, cos = np.sin(half), np.cos(half)
    zero = np.zeros_like(half[0])
    first = "XYZ".index(order[0])
    q = [zero, zero, zero, cos[0]]
    q[first] = sin[0]
    x, y, z, w = q
    for k, axis in enumerate(order[1:], start=1):
        s, c = sin[k], cos[k]
        # (x, y, z, w) * elemental rotation about one axis, written out so
        # that the two zero components cost nothing.
        if axis == "X":
            x, y, z, w = w * s + x * c, y * c + z * s, z * c - y * s, w * c - x * s
        elif axis == "Y":
            x, y, z, w = x * c - z * s, w * s + y * c, x * s + z * c, w * c - y * s
        else:
            x, y, z, w = x * c + y * s, y * c - x * s, w * s + z * c, w * c - z * s
    return np.stack([x, y, z, w])


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(J, 4, F) unit quaternions (x, y, z, w) to (J, 3, 3, F) rotation matrices."""
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    m = np.stack(
        [
            1 - 2 * (yy + zz),
            2 * (xy - wz),
            2 * (xz + wy),
            2 * (xy + wz),
            1 - 2 * (xx + zz),
            2 * (yz - wx),
            2 * (xz - wy),
            2 * (yz + wx),
            1 - 2 * (xx + yy),
        ],
        axis=1,
    )
    return m.reshape(q.shape[0], 3, 3, q.shape[2])


def _local_joint_major(motion: Motion) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local translation (J, 3, F), quaternion (J, 4, F) and scale (J, 3, F)."""
    sk = motion.skeleton
    f, j = motion.n_frames, sk.n_joints
    d = np.ascontiguousarray(motion.data.T)  # (C, F): one channel's frames contiguous
    t = np.empty((j, 3, f))
    t[:] = sk.offsets[:, :, None]
    js, axes, cols = _channel_columns(motion, POSITION_CHANNELS)
    t[js, axes] = d[cols]  # position channels replace the OFFSET component
    s = np.ones((j, 3, f))
    js, axes, cols = _channel_columns(motion, SCALE_CHANNELS)
    s[js, axes] = d[cols]
    q = np.zeros((j, 4, f))
    q[:, 3] = 1.0
    # One vectorised conversion per distinct Euler order (usually one or two per file).
    for order, (js, cols) in _rotation_groups(motion).items():
        q[js] = np.moveaxis(_euler_to_quat(order, np.moveaxis(d[cols], 1, 0)), 0, 1)
    return t, q, s


def local_transforms(motion: Motion) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every joint's local translation, rotation and scale at every frame.

    A position channel replaces the matching OFFSET component (only the axes
    present); Euler angles are degrees applied intrinsically in the order the
    joint's CHANNELS list them (only the rotation channels present); scale
    channels default to 1. The local transform is ``T @ R @ S`` whatever order
    the channels are listed in.

    Parameters
    ----------
    motion : Motion
        F frames, J joints.

    Returns
    -------
    translations : (F, J, 3) float64
    rotations : (F, J, 4) float64
        Unit quaternions, (x, y, z, w) order (scipy convention).
    scales : (F, J, 3) float64
    """
    t, q, s = _local_joint_major(motion)
    return tuple(np.ascontiguousarray(a.transpose(2, 0, 1)) for a in (t, q, s))


def world_joint_major(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """World linear part (J, 3, 3, F) and translation (J, 3, F) of every joint."""
    t, q, s = _local_joint_major(motion)
    lin = _quat_to_matrix(q) * s[:, None]  # R @ diag(s): scale the matrix columns
    w_lin = np.empty_like(lin)
    w_t = np.empty_like(t)
    # Parents come first, so one pass in joint order sees every parent done.
    # The 3x3 products are written out over whole frame rows: measured 3x
    # faster than batched ``matmul`` on (F, 3, 3) stacks for this layout.
    for j, p in enumerate(motion.skeleton.parents):
        if p < 0:
            w_lin[j] = lin[j]
            w_t[j] = t[j]
            continue
        a, b, tj = w_lin[p], lin[j], t[j]
        w_lin[j] = a[:, 0, None] * b[None, 0] + a[:, 1, None] * b[None, 1] + a[:, 2, None] * b[2]
        w_t[j] = w_t[p] + a[:, 0] * tj[0] + a[:, 1] * tj[1] + a[:, 2] * tj[2]
    return w_lin, w_t


def world_matrices(motion: Motion) -> np.ndarray:
    """World transform of every joint at every frame.

    Parameters
    ----------
    motion : Motion
        F frames, J joints.

    Returns
    -------
    (F, J, 4, 4) float64
        Column-vector convention: ``world @ [x, y, z, 1]`` maps joint-local
        points to world space; translation in ``[..., :3, 3]``.
    """
    w_lin, w_t = world_joint_major(motion)
    j, f = w_t.shape[0], w_t.shape[2]
    out = np.zeros((f, j, 4, 4))
    out[..., :3, :3] = w_lin.transpose(3, 0, 1, 2)
    out[..., :3, 3] = w_t.transpose(2, 0, 1)
    out[..., 3, 3] = 1.0
    return out


def world_positions(motion: Motion, end_sites: bool = False) -> np.ndarray:
    """World position of every joint (and optionally end site) at every frame.

    Parameters
    ----------
    motion : Motion
        F frames, J joints, E end sites.
    end_sites : bool
        Append the E end sites after the joints (names: :func:`end_site_names`).

    Returns
    -------
    (F, J, 3) or (F, J + E, 3) float64
        In file units; ``(0, J, 3)`` or ``(0, J + E, 3)`` for a clip without frames.
    """
    w_lin, w_t = world_joint_major(motion)
    if end_sites:
        sk = motion.skeleton
        p = sk.end_site_parents
        # (E, 3, 3, F) @ offsets (E, 3): sum over the matrix column index
        ends = w_t[p] + (w_lin[p] * sk.end_site_offsets[:, None, :, None]).sum(axis=2)
        w_t = np.concatenate([w_t, ends], axis=0)
    return np.ascontiguousarray(w_t.transpose(2, 0, 1))


def rest_world_positions(skeleton: Skeleton, end_sites: bool = False) -> np.ndarray:
    """World positions of the rest pose: offsets accumulated along the hierarchy.

    Parameters
    ----------
    skeleton : Skeleton
        J joints, E end sites.
    end_sites : bool
        Append the E end sites after the joints.

    Returns
    -------
    (J, 3) or (J + E, 3) float64
    """
    pos = np.zeros((skeleton.n_joints, 3))
    for j, p in enumerate(skeleton.parents):
        pos[j] = skeleton.offsets[j] + (pos[p] if p >= 0 else 0.0)
    if not end_sites:
        return pos
    ends = pos[skeleton.end_site_parents] + skeleton.end_site_offsets
    return np.concatenate([pos, ends], axis=0)


def end_site_names(skeleton: Skeleton) -> tuple[str, ...]:
    """Names for the end sites: ``<parent>_End`` (bvh-toolbox's naming), made unique.

    Returns
    -------
    (E,) tuple of str
        A second end site of the same parent, or a clash with a joint name,
        gets a number: ``<parent>_End2``.
    """
    used = set(skeleton.names)
    out = []
    for p in skeleton.end_site_parents:
        base = f"{skeleton.names[p]}_End"
        name, k = base, 1
        while name in used:
            k += 1
            name = f"{base}{k}"
        used.add(name)
        out.append(name)
    return tuple(out)
