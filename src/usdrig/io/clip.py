"""The clip model: an animation skeleton and its clip, as arrays.

A :class:`Motion` is what ``usdrig.io.bvh`` reads: a joint forest (parents
before children), each joint's rest offset and channels, and the whole clip as
one ``(frames, channels)`` array. Forward kinematics over it lives in
:mod:`usdrig.motion.kinematics`.

Convention (shared by bvhio, pybvh and bvh-toolbox, and by the expected values
in ``../shared/data/motion/expected.json``): a position channel *replaces* the
matching component of the joint's OFFSET; Euler angles are in degrees and are
applied intrinsically in the order the CHANNELS line lists them; a joint's
local transform is translate * rotate * scale, whatever order its channels
are listed in.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
SCALE_CHANNELS = ("Xscale", "Yscale", "Zscale")


@dataclass(frozen=True)
class Skeleton:
    """A joint forest in parent-first order."""

    names: tuple[str, ...]  # (J,) unique joint names
    parents: np.ndarray  # (J,) int64, -1 for a root; parents[j] < j
    offsets: np.ndarray  # (J, 3) float64 rest translation relative to the parent
    # End sites: BVH leaf markers that carry no channels but give leaf bones a length.
    end_site_parents: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (E,)
    end_site_offsets: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (E, 3)

    def __post_init__(self) -> None:
        j = len(self.names)
        if self.parents.shape != (j,) or self.offsets.shape != (j, 3):
            raise ValueError("Skeleton arrays disagree in length")
        if j and np.any(self.parents >= np.arange(j)):
            raise ValueError("Skeleton joints must be ordered parents first")
        if len(set(self.names)) != j:
            raise ValueError("Skeleton joint names must be unique")
        if self.end_site_offsets.shape != (self.end_site_parents.shape[0], 3):
            raise ValueError("end site arrays disagree in length")

    @property
    def n_joints(self) -> int:
        return len(self.names)

    @property
    def roots(self) -> np.ndarray:
        """(R,) indices of root joints."""
        return np.flatnonzero(self.parents < 0)


@dataclass(frozen=True)
class Motion:
    """A clip: skeleton, channel layout and every frame's channel values."""

    skeleton: Skeleton
    channels: tuple[tuple[str, ...], ...]  # (J,) channel names per joint, file order
    channel_start: np.ndarray  # (J,) int64 column of each joint's first channel in data
    data: np.ndarray  # (F, C) float64 channel values, file order
    frame_time: float  # seconds per frame
    frame_time_text: str = ""  # the Frame Time value exactly as written in the file
    file: str = ""
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        j = self.skeleton.n_joints
        if len(self.channels) != j or self.channel_start.shape != (j,):
            raise ValueError("Motion channel layout disagrees with the skeleton")
        n_ch = sum(len(c) for c in self.channels)
        if self.data.ndim != 2 or self.data.shape[1] != n_ch:
            raise ValueError(f"data must be (F, {n_ch}), got {self.data.shape}")

    @property
    def n_frames(self) -> int:
        return int(self.data.shape[0])

    @property
    def fps(self) -> float:
        """Frames per second: 1 / Frame Time, or the whole rate the file rounded.

        BVH writers print 1/30 s as ``0.03333333`` and 1/120 s as
        ``0.0083333``. When a whole number of frames per second is within the
        rounding of the decimals the file wrote, that number is the rate
        (30, not 30.000003), so stage time codes per second are the clip's
        real rate.
        """
        raw = 1.0 / self.frame_time
        text = self.frame_time_text.strip()
        if "." in text and "e" not in text.lower():
            decimals = len(text.split(".", 1)[1])
            whole = round(raw)
            if whole > 0 and abs(1.0 / whole - self.frame_time) <= 0.5 * 10.0**-decimals:
                return float(whole)
        return raw
