"""The authoring stage: the only writer of USD stages.

Takes a :class:`~usdrig.rig.rigged.Rig`, a
:class:`~usdrig.motion.animation.RigAnimation` or a clip
(:class:`~usdrig.io.clip.Motion`) and gives stages: the rigged model as UsdSkel
(:mod:`~usdrig.usd.rig_stage`), the rig as a layer over a USD input
(:mod:`~usdrig.usd.layer`), a clip alone (:mod:`~usdrig.usd.motion_stage`).
Every stage is created and saved one way (:mod:`~usdrig.usd.stage`: metadata,
atomic writes, byte-stable crate files) and carries usdrig's provenance schema
(:mod:`~usdrig.usd.schema`, registered when ``usdrig`` is imported).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from usdrig.core.exports import lazy_exports

if TYPE_CHECKING:
    from usdrig.usd.layer import RigLayer, rig_layer, write_rig_layer
    from usdrig.usd.motion_stage import MotionOptions, write_motion
    from usdrig.usd.rig_stage import rig_to_stage, write_rig
    from usdrig.usd.stage import StageSettings, check_output_path, save_stage

__all__, __getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "StageSettings": "usdrig.usd.stage",
        "check_output_path": "usdrig.usd.stage",
        "save_stage": "usdrig.usd.stage",
        "rig_to_stage": "usdrig.usd.rig_stage",
        "write_rig": "usdrig.usd.rig_stage",
        "RigLayer": "usdrig.usd.layer",
        "rig_layer": "usdrig.usd.layer",
        "write_rig_layer": "usdrig.usd.layer",
        "MotionOptions": "usdrig.usd.motion_stage",
        "write_motion": "usdrig.usd.motion_stage",
    },
)
