"""Check rules for the stage: metadata and time codes.

Each rule is one class (see :mod:`usdrig.checks.base`); the registry runs them in
the order of :data:`usdrig.checks.registry.RULES`.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

from pxr import Usd, UsdGeom

from usdrig.checks.base import (
    Issue,
    StageRule,
    Times,
)

__all__ = ["StageMetadata", "StageTimeCodes"]


class StageMetadata(StageRule):
    name = "StageMetadata"
    description = (
        "The stage must author upAxis (Y or Z), a positive metersPerUnit and a defaultPrim "
        "that names a root prim."
    )

    def check(self, stage: Usd.Stage, times: Times) -> Iterator[Issue]:
        if not stage.HasAuthoredMetadata("upAxis"):
            yield Issue(
                "MissingUpAxis",
                "error",
                "/",
                f"upAxis is not authored (readers assume {UsdGeom.GetFallbackUpAxis()}); "
                "author the model's up axis",
            )
        elif UsdGeom.GetStageUpAxis(stage) not in (UsdGeom.Tokens.y, UsdGeom.Tokens.z):
            yield Issue(
                "BadUpAxis",
                "error",
                "/",
                f"upAxis is {UsdGeom.GetStageUpAxis(stage)!r}; it must be 'Y' or 'Z'",
            )
        mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
        if not stage.HasAuthoredMetadata("metersPerUnit"):
            yield Issue(
                "MissingMetersPerUnit",
                "error",
                "/",
                f"metersPerUnit is not authored (readers assume {mpu:g}, centimetres); "
                "author the model's unit",
            )
        elif not (math.isfinite(mpu) and mpu > 0):
            yield Issue(
                "BadMetersPerUnit", "error", "/", f"metersPerUnit is {mpu:g}; it must be > 0"
            )
        if not stage.GetDefaultPrim():
            name = stage.GetRootLayer().defaultPrim
            roots = [p.GetName() for p in stage.GetPseudoRoot().GetChildren()]
            what = (
                f"defaultPrim {name!r} names no root prim"
                if name
                else "defaultPrim is not authored"
            )
            hint = (
                f"set it to {roots[0]!r}, the only root prim ('usdrig check --fix' does)"
                if len(roots) == 1
                else f"set it to one of the {len(roots)} root prims"
            )
            yield Issue("MissingDefaultPrim", "error", "/", f"{what}; {hint}")


class StageTimeCodes(StageRule):
    name = "StageTimeCodes"
    description = (
        "An animated stage must author startTimeCode <= endTimeCode and timeCodesPerSecond, "
        "and its time samples should lie between start and end."
    )

    def check(self, stage: Usd.Stage, times: Times) -> Iterator[Issue]:
        samples = sorted({t for layer in stage.GetUsedLayers() for t in layer.ListAllTimeSamples()})
        if not samples:
            return
        lo, hi = samples[0], samples[-1]
        missing = [
            k
            for k in ("startTimeCode", "endTimeCode", "timeCodesPerSecond")
            if not stage.HasAuthoredMetadata(k)
        ]
        if missing:
            yield Issue(
                "MissingTimeCodes",
                "error",
                "/",
                f"the stage is animated (time samples {lo:g}..{hi:g}) but {', '.join(missing)} "
                f"{'is' if len(missing) == 1 else 'are'} not authored; author them "
                "('usdrig check --fix' does, from the samples and the rate readers assume)",
            )
        tcps = stage.GetTimeCodesPerSecond()
        if not (math.isfinite(tcps) and tcps > 0):
            yield Issue(
                "BadTimeCodesPerSecond",
                "error",
                "/",
                f"timeCodesPerSecond is {tcps:g}; it must be > 0",
            )
        if stage.HasAuthoredTimeCodeRange():
            start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
            if start > end:
                yield Issue(
                    "StartAfterEnd",
                    "error",
                    "/",
                    f"startTimeCode {start:g} is after endTimeCode {end:g}",
                )
            elif lo < start or hi > end:
                yield Issue(
                    "SamplesOutsideRange",
                    "warning",
                    "/",
                    f"time samples span {lo:g}..{hi:g} but the stage plays {start:g}..{end:g}; "
                    "players will not show the rest",
                )
