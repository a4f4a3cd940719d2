"""What every usdrig check rule is made of: issues, times, the rule classes, shared helpers.

A rule only looks and reports: it yields :class:`Issue` objects and never
changes the stage. The rule families (:mod:`usdrig.checks.skinning`,
``binding``, ``skeleton``, ``animation``, ``stage``) build on these;
:mod:`usdrig.checks.registry` registers them.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdSkel, UsdValidation

__all__ = [
    "WEIGHT_SUM_TOL",
    "GEOM_BIND_REL_TOL",
    "GEOM_BIND_ABS_REL_TOL",
    "Issue",
    "Times",
    "Rule",
    "StageRule",
    "PrimRule",
    "skel_properties",
    "weight_groups",
    "not_normalised",
]

# Influence weights of one point must sum to 1 within this. float32 sums of up to
# 8 normalised weights are within 5e-7 of 1, so this leaves room for rounding
# and still flags anything visible: skinning scales a point by the sum of its
# weights, so at the bind pose a point p lands at most WEIGHT_SUM_TOL * |p| off.
WEIGHT_SUM_TOL = 1e-4

# Bind-pose skinned points may differ from the authored ones by this fraction of
# the mesh's extent diagonal, plus float32 rounding of the coordinates (1e-6 of
# their magnitude: points far from the origin carry that much error).
GEOM_BIND_REL_TOL = 1e-4
GEOM_BIND_ABS_REL_TOL = 1e-6

_SKIN_PRIMVARS = ("primvars:skel:jointIndices", "primvars:skel:jointWeights")
_INDICES, _WEIGHTS = _SKIN_PRIMVARS
_GEOM_BIND = "primvars:skel:geomBindTransform"
_SKELETON_REL = "skel:skeleton"
_JOINTS_ATTR = "skel:joints"
_INTERPOLATIONS = (UsdGeom.Tokens.vertex, UsdGeom.Tokens.constant)


# -- data passed between rules and the registry --------------------------------------------


@dataclass(frozen=True)
class Issue:
    """One problem a rule found.

    ``name`` is the kind of problem inside the rule (the ValidationError's name),
    ``path`` the prim it is on, ``message`` one line saying what is wrong and what
    to do.
    """

    name: str
    severity: str  # "error" or "warning"
    path: str
    message: str


@dataclass(frozen=True)
class Times:
    """Which times a time-dependent rule looks at: an interval, and the default time or not."""

    lo: float = -math.inf
    hi: float = math.inf
    default: bool = True

    @classmethod
    def from_range(cls, time_range: UsdValidation.ValidationTimeRange) -> Times:
        iv = time_range.GetInterval()
        return cls(
            float(iv.GetMin()), float(iv.GetMax()), bool(time_range.IncludesTimeCodeDefault())
        )

    def samples(self, attr: Usd.Attribute) -> list[float]:
        """Authored time samples of *attr* inside the interval."""
        if self.lo == -math.inf and self.hi == math.inf:
            return list(attr.GetTimeSamples())
        return list(attr.GetTimeSamplesInInterval(Gf.Interval(self.lo, self.hi)))


class Rule:
    """A check: a name, a one-line description, and a ``check`` that yields issues.

    Class attributes mirror the validator metadata in ``plugInfo.json``:
    ``keywords``, ``schema_types`` (TfType names of the prims a prim rule runs on;
    empty: every prim) and ``time_dependent``.
    """

    name: ClassVar[str]
    description: ClassVar[str]
    keywords: ClassVar[tuple[str, ...]] = ("usdrig", "UsdSkel")
    schema_types: ClassVar[tuple[str, ...]] = ()
    time_dependent: ClassVar[bool] = False
    kind: ClassVar[str]  # "stage" or "prim"


class StageRule(Rule):
    kind = "stage"
    keywords = ("usdrig",)

    def check(self, stage: Usd.Stage, times: Times) -> Iterator[Issue]:
        raise NotImplementedError


class PrimRule(Rule):
    kind = "prim"

    def check(self, prim: Usd.Prim, times: Times) -> Iterator[Issue]:
        raise NotImplementedError


# -- helpers ------------------------------------------------------------------------------


def _path(prim: Usd.Prim) -> str:
    return str(prim.GetPath())


def _authored(prim: Usd.Prim, name: str) -> Usd.Attribute | None:
    attr = prim.GetAttribute(name)
    return attr if attr and attr.HasAuthoredValue() else None


def skel_properties(prim: Usd.Prim) -> list[str]:
    """Authored skinning properties (``primvars:skel:*``, ``skel:*``) of *prim*, sorted."""
    return sorted(
        n
        for n in prim.GetAuthoredPropertyNames()
        if n.startswith("primvars:skel:") or n.startswith("skel:")
    )


def _is_skinned(prim: Usd.Prim) -> bool:
    """The prim authors joint influences (it wants to be deformed by a skeleton)."""
    return any(_authored(prim, n) for n in _SKIN_PRIMVARS)


def _inherited(prim: Usd.Prim, fn):
    """``fn(p)`` on *prim* and then its ancestors; the first result that is not None."""
    p = prim
    while p and not p.IsPseudoRoot():
        v = fn(p)
        if v is not None:
            return v, p
        p = p.GetParent()
    return None, None


def _skeleton_rel(p: Usd.Prim) -> list[Sdf.Path] | None:
    rel = p.GetRelationship(_SKELETON_REL)
    if rel and rel.HasAuthoredTargets():
        return list(rel.GetForwardedTargets())
    return None


def _bound_skeleton(prim: Usd.Prim) -> UsdSkel.Skeleton | None:
    """The Skeleton that ``skel:skeleton`` (on *prim* or inherited) names, if it is one."""
    targets, _ = _inherited(prim, _skeleton_rel)
    if not targets or len(targets) != 1:
        return None
    target = prim.GetStage().GetPrimAtPath(targets[0])
    return UsdSkel.Skeleton(target) if target and target.IsA(UsdSkel.Skeleton) else None


def _tokens(attr: Usd.Attribute | None) -> list[str]:
    if attr is None:
        return []
    v = attr.Get()
    return [str(t) for t in v] if v is not None else []


def _layout(attr: Usd.Attribute) -> tuple[str, int]:
    """(interpolation, elementSize) of a primvar attribute, with the schema fallbacks."""
    pv = UsdGeom.Primvar(attr)
    return str(pv.GetInterpolation()), int(pv.GetElementSize())


def _n_points(prim: Usd.Prim) -> int | None:
    if not prim.IsA(UsdGeom.PointBased):
        return None
    pts = UsdGeom.PointBased(prim).GetPointsAttr().Get()
    return None if pts is None else len(pts)


def _n(k: int, word: str) -> str:
    """``"1 joint"``, ``"2 joints"``."""
    return f"{k} {word}" if k == 1 else f"{k} {word}s"


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def _few(names: list[str], k: int = 3) -> str:
    shown = ", ".join(repr(n) for n in names[:k])
    return shown + (f" and {len(names) - k} more" if len(names) > k else "")


def weight_groups(prim: Usd.Prim) -> np.ndarray | None:
    """jointWeights as (n, elementSize) float64, or None when its length is not a multiple."""
    attr = _authored(prim, _WEIGHTS)
    if attr is None:
        return None
    w = attr.Get()
    if w is None:
        return None
    _, es = _layout(attr)
    w = np.asarray(w, dtype=np.float64)
    if es < 1 or w.size % es:
        return None
    return w.reshape(-1, es)


def not_normalised(groups: np.ndarray) -> np.ndarray:
    """(n,) bool: influence groups whose weights do not sum to 1 (NaN counts as not)."""
    return ~(np.abs(groups.sum(axis=1) - 1.0) <= WEIGHT_SUM_TOL)


def _times_of(attr: Usd.Attribute, times: Times) -> list[Usd.TimeCode]:
    """The times at which *attr* holds authored values that the rule should look at."""
    out: list[Usd.TimeCode] = []
    if times.default and attr.Get(Usd.TimeCode.Default()) is not None:
        out.append(Usd.TimeCode.Default())
    out.extend(Usd.TimeCode(t) for t in times.samples(attr))
    return out


def _time_text(t: Usd.TimeCode) -> str:
    return "the default time" if t.IsDefault() else f"time {t.GetValue():g}"


def _anim_channels(anim: UsdSkel.Animation) -> list[Usd.Attribute]:
    return [a for a in (anim.GetTranslationsAttr(), anim.GetRotationsAttr(), anim.GetScalesAttr())]


def _is_animated(stage: Usd.Stage) -> bool:
    return any(layer.ListAllTimeSamples() for layer in stage.GetUsedLayers())


def _applies(rule: Rule, prim: Usd.Prim) -> bool:
    """Whether the registry would run prim *rule* on *prim* (its schemaTypes, typed or API)."""
    if not rule.schema_types:
        return True
    types = [Tf.Type.FindByName(t) for t in rule.schema_types]
    return any(prim.IsA(t) or prim.HasAPI(t) for t in types if not t.isUnknown)
