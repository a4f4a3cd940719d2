"""The principal axes of a point set: how long a part is, and which way."""

from __future__ import annotations

import numpy as np

__all__ = ["principal_extents"]


def principal_extents(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mean of (N, 3) *points*, their principal axes (the columns of a 3x3
    matrix, by ascending variance) and the points' extent along each (3,)."""
    mean = points.mean(axis=0)
    c = points - mean
    _w, v = np.linalg.eigh(c.T @ c)
    return mean, v, np.ptp(c @ v, axis=0)
