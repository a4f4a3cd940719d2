"""The principal axes of a point set: how long a part is, and which way."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usdrig import tolerances

__all__ = ["LimbAxis", "in_middle", "limb_axis", "principal_extents"]


def principal_extents(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mean of (N, 3) *points*, their principal axes (the columns of a 3x3
    matrix, by ascending variance) and the points' extent along each (3,)."""
    mean = points.mean(axis=0)
    c = points - mean
    _w, v = np.linalg.eigh(c.T @ c)
    return mean, v, np.ptp(c @ v, axis=0)


@dataclass(frozen=True)
class LimbAxis:
    """A limb's long axis: its points' mean, the unit axis, and the points'
    extent along it (measured from the mean)."""

    mean: np.ndarray
    axis: np.ndarray
    lo: float
    hi: float

    def along(self, x: np.ndarray) -> np.ndarray:
        """Where points lie along the axis, in model units from the mean."""
        return (x - self.mean) @ self.axis

    def at(self, x: np.ndarray) -> np.ndarray:
        """Where points lie along the axis: 0 at one end of the limb, 1 at the other."""
        return (self.along(x) - self.lo) / (self.hi - self.lo)


def limb_axis(points: np.ndarray) -> LimbAxis | None:
    """The long axis of a part or cluster's (N, 3) surface points, or None when
    it is not at least ``LIMB_ALONG_ELONGATION`` times as long as thick."""
    if points.shape[0] < 4:
        return None
    mean, v, ext = principal_extents(points)
    if ext[1] <= 0 or ext[2] < tolerances.LIMB_ALONG_ELONGATION * ext[1]:
        return None
    t = (points - mean) @ v[:, 2]
    return LimbAxis(mean, v[:, 2], float(t.min()), float(t.max()))


def in_middle(x: float) -> bool:
    """In the middle half of a limb's length (see :meth:`LimbAxis.at`)."""
    return 0.25 <= x <= 0.75
