"""Check rules for SkelAnimations: joints, sample lengths, unit quaternions, finite values.

Each rule is one class (see :mod:`usdrig.checks.base`); the registry runs them in
the order of :data:`usdrig.checks.registry.RULES`.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from pxr import Usd, UsdSkel

from usdrig.checks.base import (
    Issue,
    PrimRule,
    Times,
    _anim_channels,
    _few,
    _first,
    _inherited,
    _n,
    _path,
    _time_text,
    _times_of,
    _tokens,
)
from usdrig.tolerances import QUAT_UNIT_TOL

__all__ = ["AnimJoints", "AnimSampleLengths", "AnimUnitQuaternions", "AnimFiniteValues"]


class AnimJoints(PrimRule):
    name = "AnimJoints"
    description = (
        "A Skeleton's animation source must be a SkelAnimation whose joints are unique "
        "joints of that Skeleton."
    )
    schema_types = ("UsdSkelSkeleton",)

    def check(self, prim: Usd.Prim, times: Times) -> Iterator[Issue]:
        rel, _ = _inherited(
            prim,
            lambda p: (
                list(p.GetRelationship("skel:animationSource").GetForwardedTargets())
                if p.GetRelationship("skel:animationSource")
                and p.GetRelationship("skel:animationSource").HasAuthoredTargets()
                else None
            ),
        )
        if not rel:
            return
        target = prim.GetStage().GetPrimAtPath(rel[0])
        if len(rel) != 1 or not target or not target.IsA(UsdSkel.Animation):
            yield Issue(
                "NotAnAnimation",
                "error",
                _path(prim),
                f"skel:animationSource targets {', '.join(f'<{r}>' for r in rel)}; it must name "
                "exactly one SkelAnimation",
            )
            return
        anim_joints = _tokens(UsdSkel.Animation(target).GetJointsAttr())
        skel_joints = set(_tokens(UsdSkel.Skeleton(prim).GetJointsAttr()))
        unknown = [j for j in anim_joints if j not in skel_joints]
        if unknown:
            yield Issue(
                "UnknownJoint",
                "error",
                str(target.GetPath()),
                f"{_n(len(unknown), 'animation joint')} not in Skeleton <{prim.GetPath()}> "
                f"({_few(unknown)}): UsdSkel ignores them; use the Skeleton's joint paths",
            )
        if len(set(anim_joints)) != len(anim_joints):
            seen: set[str] = set()
            dup = sorted({j for j in anim_joints if j in seen or seen.add(j)})
            yield Issue(
                "DuplicateJoint",
                "error",
                str(target.GetPath()),
                f"animation joints list {_few(dup)} more than once",
            )


class AnimSampleLengths(PrimRule):
    name = "AnimSampleLengths"
    description = (
        "SkelAnimation translations, rotations and scales must hold one value per animation "
        "joint at every time sample."
    )
    schema_types = ("UsdSkelAnimation",)
    time_dependent = True

    def check(self, prim: Usd.Prim, times: Times) -> Iterator[Issue]:
        anim = UsdSkel.Animation(prim)
        n = len(_tokens(anim.GetJointsAttr()))
        for attr in _anim_channels(anim):
            # One Get per authored sample: USD reads samples one at a time.
            wrong = [
                (t, len(v))
                for t in _times_of(attr, times)
                if (v := attr.Get(t)) is not None and len(v) != n
            ]
            if wrong:
                t, k = wrong[0]
                yield Issue(
                    "LengthMismatch",
                    "error",
                    _path(prim),
                    f"{attr.GetName()} has the wrong length at {len(wrong)} time(s) (first: "
                    f"{_n(k, 'value')} at {_time_text(t)}); the animation has {_n(n, 'joint')}",
                )


class AnimUnitQuaternions(PrimRule):
    name = "AnimUnitQuaternions"
    description = "SkelAnimation rotations must be unit quaternions at every time sample."
    schema_types = ("UsdSkelAnimation",)
    time_dependent = True

    def check(self, prim: Usd.Prim, times: Times) -> Iterator[Issue]:
        anim = UsdSkel.Animation(prim)
        attr = anim.GetRotationsAttr()
        joints = _tokens(anim.GetJointsAttr())
        bad_times, worst = 0, None
        for t in _times_of(attr, times):
            q = np.asarray(attr.Get(t), dtype=np.float64).reshape(-1, 4)
            off = ~(np.abs(np.linalg.norm(q, axis=1) - 1.0) <= QUAT_UNIT_TOL)
            off &= np.isfinite(q).all(axis=1)  # NaN is AnimFiniteValues' business
            if off.any():
                bad_times += 1
                if worst is None:
                    j = _first(off)
                    worst = (t, j, float(np.linalg.norm(q[j])))
        if worst is not None:
            t, j, norm = worst
            name = joints[j] if j < len(joints) else f"#{j}"
            yield Issue(
                "NotUnit",
                "error",
                _path(prim),
                f"rotations are not unit quaternions at {bad_times} time(s) (first: joint "
                f"{name!r} at {_time_text(t)}, length {norm:.6g}); normalise them",
            )


class AnimFiniteValues(PrimRule):
    name = "AnimFiniteValues"
    description = (
        "SkelAnimation translations, rotations, scales and blendShapeWeights must be finite "
        "(no NaN or infinity) at every time sample."
    )
    schema_types = ("UsdSkelAnimation",)
    time_dependent = True

    def check(self, prim: Usd.Prim, times: Times) -> Iterator[Issue]:
        anim = UsdSkel.Animation(prim)
        for attr in [*_anim_channels(anim), anim.GetBlendShapeWeightsAttr()]:
            bad = [
                t
                for t in _times_of(attr, times)
                if not np.isfinite(np.asarray(attr.Get(t), dtype=np.float64)).all()
            ]
            if bad:
                yield Issue(
                    "NonFinite",
                    "error",
                    _path(prim),
                    f"{attr.GetName()} holds NaN or infinite values at {len(bad)} time(s) "
                    f"(first: {_time_text(bad[0])})",
                )
