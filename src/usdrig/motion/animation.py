"""What the motion stage gives: a clip of the rig's joints (:class:`RigAnimation`).

Retargeting (:mod:`usdrig.motion.retarget`) makes one; :mod:`usdrig.usd`
writes it as a UsdSkel SkelAnimation.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

__all__ = ["RigAnimation"]

# A rotation further than this from unit length is a bug upstream, not float
# drift (the writer normalises closer ones so that float32 storage stays unit).
_QUAT_NOT_UNIT = 1e-3


@dataclass(frozen=True)
class RigAnimation:
    """A clip of the rig's joints: local (parent-space) transforms at every frame.

    Joint order is the rig's (``Rig.joint_names``). A joint's local transform is
    translate * rotate * scale, as UsdSkel composes it; roots are relative to the
    Skeleton, i.e. to model space.
    """

    translations: np.ndarray  # (F, K, 3) float
    rotations: np.ndarray  # (F, K, 4) float unit quaternions (x, y, z, w)
    scales: np.ndarray  # (F, K, 3) float
    fps: float  # frames per second
    source_joints: tuple[str, ...] = ()  # (K,) source joint driving each joint, "" = none
    # The axis of the model's file its front faces ("+X", "-Z", ...), "" = not known.
    facing: str = ""

    def __post_init__(self) -> None:
        t, r, s = self.translations, self.rotations, self.scales
        if t.ndim != 3 or t.shape[2] != 3:
            raise ValueError(f"translations must be (F, K, 3), got {t.shape}")
        f, k = t.shape[:2]
        if r.shape != (f, k, 4):
            raise ValueError(f"rotations must be {(f, k, 4)}, got {r.shape}")
        if s.shape != (f, k, 3):
            raise ValueError(f"scales must be {(f, k, 3)}, got {s.shape}")
        if not (np.isfinite(t).all() and np.isfinite(r).all() and np.isfinite(s).all()):
            raise ValueError("animation values must be finite")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"fps must be positive, got {self.fps}")
        if self.source_joints and len(self.source_joints) != k:
            raise ValueError(f"source_joints must have {k} entries, got {len(self.source_joints)}")
        if r.size and np.abs(np.linalg.norm(r, axis=-1) - 1.0).max() > _QUAT_NOT_UNIT:
            raise ValueError("rotations must be unit quaternions")

    @property
    def n_frames(self) -> int:
        return int(self.translations.shape[0])

    @property
    def n_joints(self) -> int:
        return int(self.translations.shape[1])


def with_still_joint(animation: RigAnimation, parent: int, pivot: np.ndarray) -> RigAnimation:
    """*animation* with one more joint, a child of the root *parent*, whose
    world transform at every frame is its rest pose: the translation to
    *pivot* (model space). Its local transform undoes the root's (a root's
    local transform is its world transform): rotation R^-1, scale 1/s,
    translation R^-1 (pivot - t) / s, for the root's translation t, rotation R
    and uniform scale s (a rigid rig's scales are 1). The floor under a model
    (:mod:`usdrig.rig.ground`) is bound to such a joint."""
    from scipy.spatial.transform import Rotation

    t = animation.translations[:, parent]
    r = Rotation.from_quat(animation.rotations[:, parent])
    s = animation.scales[:, parent]
    inv = r.inv()
    local_t = inv.apply(np.asarray(pivot, np.float64)[None] - t) / s
    trans = np.concatenate([animation.translations, local_t[:, None]], axis=1)
    rots = np.concatenate([animation.rotations, inv.as_quat()[:, None]], axis=1)
    scales = np.concatenate([animation.scales, (1.0 / s)[:, None]], axis=1)
    sources = (*animation.source_joints, "") if animation.source_joints else ()
    return replace(
        animation, translations=trans, rotations=rots, scales=scales, source_joints=sources
    )
