"""The motion stage: a Rig and a clip in, an Animation of the rig's joints out.

Takes a :class:`~usdrig.rig.rigged.Rig` (and the rigging's details) and a
:class:`~usdrig.io.clip.Motion` (from :mod:`usdrig.io`). In order:
forward kinematics (:mod:`~usdrig.motion.kinematics`), the clip's canonical
frame (:mod:`~usdrig.motion.frame`), the two trees the mapping compares
(:mod:`~usdrig.motion.trees`), the joint mapping (:mod:`~usdrig.motion.mapping`,
a :class:`~usdrig.motion.mapping.JointMapping`; mapping files in
:mod:`~usdrig.motion.mapping_file`), retargeting
(:mod:`~usdrig.motion.retarget`); :func:`usdrig.motion.animate.animate` runs the
whole stage. Gives a :class:`~usdrig.motion.animation.RigAnimation` (inside an
:class:`~usdrig.motion.animate.Animated`). numpy and scipy only: no ``pxr``.

A package attribute named like a submodule would be replaced by that module
once it is imported, so the functions ``animate`` and ``retarget`` are
imported from their modules, not from the package.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from usdrig.core.exports import lazy_exports

if TYPE_CHECKING:
    from usdrig.motion.animate import Animated
    from usdrig.motion.animation import RigAnimation
    from usdrig.motion.frame import MotionFrame, motion_frame
    from usdrig.motion.mapping import JointMapping, map_skeletons
    from usdrig.motion.retarget import JOINT_LIMIT_MODES, ROOT_MOTION_MODES

__all__, __getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "MotionFrame": "usdrig.motion.frame",
        "motion_frame": "usdrig.motion.frame",
        "JointMapping": "usdrig.motion.mapping",
        "map_skeletons": "usdrig.motion.mapping",
        "RigAnimation": "usdrig.motion.animation",
        "JOINT_LIMIT_MODES": "usdrig.motion.retarget",
        "ROOT_MOTION_MODES": "usdrig.motion.retarget",
        "Animated": "usdrig.motion.animate",
    },
)
