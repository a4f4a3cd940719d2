"""Rotation conversions the retargeting needs many of at once (vectorised, no scipy objects)."""

from __future__ import annotations

import numpy as np

__all__ = ["axis_angle_matrices", "matrix_to_quaternion"]


def matrix_to_quaternion(m: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions (x, y, z, w) of rotation matrices m (N, 3, 3), w >= 0.

    Branch-free: each component's magnitude from the diagonal, its sign from
    the off-diagonal differences (exact for rotation matrices, which is all
    the retargeting makes). Measured 0.07 s against scipy's
    ``Rotation.from_matrix`` 0.28 s on 320,000 matrices (4511 frames x 71
    joints); scipy also re-orthonormalises, which is not needed here.
    """
    m00, m11, m22 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    q = np.empty((m.shape[0], 4))
    q[:, 3] = 0.5 * np.sqrt(np.maximum(1.0 + m00 + m11 + m22, 0.0))
    q[:, 0] = 0.5 * np.sqrt(np.maximum(1.0 + m00 - m11 - m22, 0.0))
    q[:, 1] = 0.5 * np.sqrt(np.maximum(1.0 - m00 + m11 - m22, 0.0))
    q[:, 2] = 0.5 * np.sqrt(np.maximum(1.0 - m00 - m11 + m22, 0.0))
    # Signs relative to w >= 0; when w is ~0 the largest of x, y, z sets them.
    sx = np.sign(m[:, 2, 1] - m[:, 1, 2])
    sy = np.sign(m[:, 0, 2] - m[:, 2, 0])
    sz = np.sign(m[:, 1, 0] - m[:, 0, 1])
    small = q[:, 3] < 1e-6
    if small.any():
        # w ~ 0 (half-turns): signs from the symmetric parts, relative to the largest.
        a = m[small]
        qs = q[small]
        big = np.argmax(qs[:, :3], axis=1)
        signs = np.ones((a.shape[0], 3))
        for u, v in ((0, 1), (0, 2), (1, 2)):
            prod = np.sign(a[:, u, v] + a[:, v, u])  # sign of q_u * q_v
            signs[:, v] = np.where(big == u, prod, signs[:, v])
            signs[:, u] = np.where(big == v, prod, signs[:, u])
        sx[small], sy[small], sz[small] = signs[:, 0], signs[:, 1], signs[:, 2]
    q[:, 0] *= np.where(sx == 0, 1.0, sx)
    q[:, 1] *= np.where(sy == 0, 1.0, sy)
    q[:, 2] *= np.where(sz == 0, 1.0, sz)
    q /= np.sqrt(np.einsum("ni,ni->n", q, q))[:, None]
    return q


def axis_angle_matrices(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations by *angle* (N,) radians about unit *axis* (N, 3) (Rodrigues)."""
    c, s = np.cos(angle), np.sin(angle)
    x, y, z = axis[:, 0], axis[:, 1], axis[:, 2]
    t = 1.0 - c
    m = np.empty((axis.shape[0], 3, 3))
    m[:, 0, 0] = c + t * x * x
    m[:, 0, 1] = t * x * y - s * z
    m[:, 0, 2] = t * x * z + s * y
    m[:, 1, 0] = t * x * y + s * z
    m[:, 1, 1] = c + t * y * y
    m[:, 1, 2] = t * y * z - s * x
    m[:, 2, 0] = t * x * z - s * y
    m[:, 2, 1] = t * y * z + s * x
    m[:, 2, 2] = c + t * z * z
    return m


def mul33(a: np.ndarray, b: np.ndarray, transpose_a: bool = False) -> np.ndarray:
    """Stacks of 3 x 3 products ``a @ b`` (or ``a^T @ b``), written out element by element.

    Broadcasts like ``@``. Measured on 4511 matrices: 0.38 ms, against 0.33 ms
    (numpy 2.4) and 0.90 ms (numpy 1.26, which the Blender test pins) for
    ``a @ b``; numpy 1.26's stacked matmul made retargeting twice as slow.
    """
    if transpose_a:
        a = np.swapaxes(a, -1, -2)
    shape = np.broadcast_shapes(a.shape, b.shape)
    c = np.empty(shape, dtype=np.result_type(a, b))
    for i in range(3):
        for j in range(3):
            c[..., i, j] = (
                a[..., i, 0] * b[..., 0, j]
                + a[..., i, 1] * b[..., 1, j]
                + a[..., i, 2] * b[..., 2, j]
            )
    return c
