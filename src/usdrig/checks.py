"""usdrig's UsdSkel rules, registered as ``pxr.UsdValidation`` validators.

One rule is one small class with a ``name`` and a one-line ``description``
(OpenUSD's complianceChecker style). A rule only looks and reports: it yields
:class:`Issue` objects and never changes the stage. The rules are registered in
OpenUSD's validation registry as validators named ``usdrig.checks:<name>``, so
``usdrig check``, ``usdrig.validate`` and any other consumer of the registry
(``usdchecker``, a DCC's validation panel) run the same code.

Registration follows OpenUSD's Python validator plugins: the plugin
``usdrig.checks`` is declared in ``usdrig/plugins/usdrigValidators/plugInfo.json``
(``"Type": "python"``, one ``Validators`` entry per rule), and importing this
module registers each rule's task function with
``RegisterPluginStageValidator`` / ``RegisterPluginPrimValidator``. With that
folder on ``PXR_PLUGINPATH_NAME``, the registry imports this module itself the
first time a usdrig validator is asked for. Importing this module without the
environment variable registers the plugin folder with ``Plug`` first, which
works when no ``UsdValidation.ValidationRegistry`` exists yet in the process
(the registry reads plugin metadata only once, when it is created); when one
does exist already, the rules are registered with explicit metadata instead
(``RegisterStageValidator`` / ``RegisterPrimValidator``), under the same names
and docs. :data:`REGISTRATION` says which of the two happened.
"""

from __future__ import annotations

import importlib.resources
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
from pxr import Gf, Plug, Sdf, Tf, Usd, UsdGeom, UsdSkel, UsdValidation, Vt

from usdrig.tolerances import QUAT_UNIT_TOL

__all__ = [
    "PLUGIN_DIR",
    "PLUGIN_NAME",
    "REGISTRATION",
    "RULES",
    "Issue",
    "PrimRule",
    "Rule",
    "StageRule",
    "Times",
    "check_stage",
    "not_normalised",
    "skel_properties",
    "validator_name",
    "weight_groups",
]

PLUGIN_NAME = "usdrig.checks"  # the plugin's Name in plugInfo.json = the module Plug imports

# The plugin folder inside the installed package (package data, not only the source tree).
PLUGIN_DIR: Path = Path(str(importlib.resources.files("usdrig") / "plugins" / "usdrigValidators"))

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


# -- skinning primvars ---------------------------------------------------------------------


class SkinJointIndices(PrimRule):
    name = "SkinJointIndices"
    description = (
        "Joint indices must address the bound Skeleton's joints (or the prim's skel:joints): "
        "0 <= index < number of joints, and skel:joints names must be Skeleton joints."
    )
    schema_types = ("UsdSkelBindingAPI",)

    def check(self, prim: Usd.Prim, times: Times) -> Iterator[Issue]:
        attr = _authored(prim, _INDICES)
        skel = _bound_skeleton(prim)
        if attr is None or skel is None:
            return  # no influences, or no skeleton: SkinSkeleton reports the latter
        skel_joints = _tokens(skel.GetJointsAttr())
        order, _ = _inherited(prim, lambda p: _tokens(_authored(p, _JOINTS_ATTR)) or None)
        if order:
            unknown = sorted(set(order) - set(skel_joints))
            if unknown:
                yield Issue(
                    "UnknownJoint",
                    "error",
                    _path(prim),
                    f"skel:joints names {_few(unknown)}, not joints of <{skel.GetPath()}>; "
                    "use the Skeleton's joint paths",
                )
        n = len(order) if order else len(skel_joints)
        idx = np.asarray(attr.Get() or [], dtype=np.int64)
        bad = (idx < 0) | (idx >= n)
        if bad.any():
            i = _first(bad)
            yield Issue(
                "IndexOutOfRange",
                "error",
                _path(prim),
                f"{int(bad.sum())} of {idx.size} primvars:skel:jointIndices are outside "
                f"0..{n - 1} (first: element {i} = {int(idx[i])}); "
                f"indices address the {_n(n, 'joint')} of "
                f"{'skel:joints' if order else f'<{skel.GetPath()}>'}",
            )


class SkinWeights(PrimRule):
    name = "SkinWeights"
    description = (
        "Joint weights must be finite and non-negative, and each point's influence group "
        "(elementSize weights) must sum to 1."
    )
    schema_types = ("UsdSkelBindingAPI",)

    def check(self, prim: Usd.Prim, times: Times) -> Iterator[Issue]:
        attr = _authored(prim, _WEIGHTS)
        if attr is None:
            return
        w = np.asarray(attr.Get() or [], dtype=np.float64)
        finite = np.isfinite(w)
        if not finite.all():
            yield Issue(
                "NonFiniteWeight",
                "error",
                _path(prim),
                f"{int((~finite).sum())} primvars:skel:jointWeights are NaN or infinite "
                f"(first: element {_first(~finite)}); write finite weights",
            )
            return
        neg = w < 0
        if neg.any():
            i = _first(neg)
            yield Issue(
                "NegativeWeight",
                "error",
                _path(prim),
                f"{int(neg.sum())} primvars:skel:jointWeights are negative "
                f"(first: element {i} = {w[i]:g}); weights must be >= 0",
            )
        groups = weight_groups(prim)
        if groups is None:
            return  # length not a multiple of elementSize: SkinPrimvarLength reports it
        off = not_normalised(groups)
        if off.any():
            i = _first(off)
            yield Issue(
                "NotNormalized",
                "error",
                _path(prim),
                f"{int(off.sum())} of {len(groups)} influence groups of "
                f"primvars:skel:jointWeights do not sum to 1 (first: group {i} sums to "
                f"{groups[i].sum():.6g}); normalise them ('usdrig check --fix' does)",
            )


class SkinPrimvarLayout(PrimRule):
    name = "SkinPrimvarLayout"
    description = (
        "jointIndices and jointWeights must both be authored, with the same elementSize "
        "(>= 1) and the same interpolation, vertex or constant."
    )
    schema_types = ("UsdSkelBindingAPI",)

    def check(self, prim: Usd.Prim, times: Times) -> Iterator[Issue]:
        attrs = [_authored(prim, n) for n in _SKIN_PRIMVARS]
        if not any(attrs):
            return
        if not all(attrs):
            have, miss = (_INDICES, _WEIGHTS) if attrs[0] else (_WEIGHTS, _INDICES)
            yield Issue(
                "MissingPrimvar",
                "error",
                _path(prim),
                f"{have} is authored but {miss} is not; author both, one value per influence",
            )
            return
        (ii, ie), (wi, we) = (_layout(a) for a in attrs)
        for label, interp, es in (("jointIndices", ii, ie), ("jointWeights", wi, we)):
            if interp not in _INTERPOLATIONS:
                yield Issue(
                    "BadInterpolation",
                    "error",
                    _path(prim),
                    f"primvars:skel:{label} has interpolation {interp!r}; "
                    "UsdSkel takes 'vertex' or 'constant'",
                )
            if es < 1:
                yield Issue(
                    "BadElementSize",
                    "error",
                    _path(prim),
                    f"primvars:skel:{label} has elementSize {es}; it must be >= 1",
                )
        if ie != we:
            yield Issue(
                "ElementSizeMismatch",
                "error",
                _path(prim),
                f"primvars:skel:jointWeights elementSize {we} differs from jointIndices "
                f"elementSize {ie}; both give the number of influences per point",
            )
        if ii != wi:
            yield Issue(
                "InterpolationMismatch",
                "error",
                _path(prim),
                f"primvars:skel:jointWeights interpolation {wi!r} differs from jointIndices "
                f"interpolation {ii!r}; author the same on both",
            )


class SkinPrimvarLength(PrimRule):
    name = "SkinPrimvarLength"
    description = (
        "jointIndices and jointWeights must hold points x elementSize values (vertex) or "
        "elementSize values (constant)."
    )
    schema_types = ("UsdSkelBindingAPI",)

    def check(self, prim: Usd.Prim, times: Times) -> Iterator[Issue]:
        for name in _SKIN_PRIMVARS:
            attr = _authored(prim, name)
            if attr is None:
                continue
            interp, es = _layout(attr)
            if es < 1:
                continue  # SkinPrimvarLayout reports it
            v = attr.Get()
            n = 0 if v is None else len(v)
            if interp == UsdGeom.Tokens.constant:
                want, why = es, f"elementSize {es}, constant"
            elif interp == UsdGeom.Tokens.vertex:
                pts = _n_points(prim)
                if pts is None:
                    yield Issue(
                        "NoPoints",
                        "error",
                        _path(prim),
                        f"{name} has vertex interpolation but the prim has no points; "
                        "use constant interpolation on a non-point-based prim",
                    )
                    continue
                want, why = pts * es, f"{pts} points x elementSize {es}"
            else:
                continue  # SkinPrimvarLayout reports it
            if n != want:
                yield Issue(
                    "LengthMismatch",
                    "error",
                    _path(prim),
                    f"{name} has {n} values, expected {want} ({why})",
                )


# -- binding -------------------------------------------------------------------------------


class SkinBindingAPI(PrimRule):
    name = "SkinBindingAPI"
    description = (
        "A prim with skinning properties (primvars:skel:*, skel:*) must have SkelBindingAPI "
        "applied, or UsdSkel ignores them."
    )

    def check(self, prim: Usd.Prim, times: Times) -> Iterator[Issue]:
        if prim.IsPseudoRoot() or prim.HasAPI(UsdSkel.BindingAPI):
            return
        props = skel_properties(prim)
        if props:
            yield Issue(
                "MissingSkelBindingAPI",
                "error",
                _path(prim),
                f"{_few(props)} authored without SkelBindingAPI, so UsdSkel ignores them; "
                "apply SkelBindingAPI ('usdrig check --fix' does)",
            )


class SkinUnderSkelRoot(PrimRule):
    name = "SkinUnderSkelRoot"
    description = "A prim with joint influences must be a SkelRoot or be under one."

    def check(self, prim: Usd.Prim, times: Times) -> Iterator[Issue]:
        if prim.IsPseudoRoot() or not _is_skinned(prim):
            return
        if not UsdSkel.Root.Find(prim):
            yield Issue(
                "NotUnderSkelRoot",
                "error",
                _path(prim),
                "joint influences on a prim outside any SkelRoot are never skinned; "
                "put the prim and its Skeleton under a SkelRoot",
            )


class SkinSkeleton(PrimRule):
    name = "SkinSkeleton"
    description = (
        "A prim with joint influences must be bound (skel:skeleton, on it or an ancestor) to "
        "exactly one prim that is a Skeleton."
    )

    def check(self, prim: Usd.Prim, times: Times) -> Iterator[Issue]:
        if prim.IsPseudoRoot():
            return
        own = _skeleton_rel(prim)
        if own is not None:
            yield from self._targets(prim, own)
            return
        if not _is_skinned(prim):
            return
        targets, where = _inherited(prim, _skeleton_rel)
        if targets is None:
            yield Issue(
                "MissingSkeleton",
                "error",
                _path(prim),
                "joint influences but no skel:skeleton on the prim or its ancestors; "
                "bind a Skeleton with skel:skeleton",
            )
        # An inherited binding is checked on the ancestor that authors it.

    def _targets(self, prim: Usd.Prim, targets: list[Sdf.Path]) -> Iterator[Issue]:
        if len(targets) != 1:
            yield Issue(
                "SkeletonTargetCount",
                "error",
                _path(prim),
                f"skel:skeleton has {len(targets)} targets; it must name exactly one Skeleton",
            )
            return
        target = prim.GetStage().GetPrimAtPath(targets[0])
        if not target:
            yield Issue(
                "SkeletonMissingPrim",
                "error",
                _path(prim),
                f"skel:skeleton targets <{targets[0]}>, which does not exist",
            )
        elif not target.IsA(UsdSkel.Skeleton):
            yield Issue(
                "NotASkeleton",
                "error",
                _path(prim),
                f"skel:skeleton targets <{targets[0]}>, a {target.GetTypeName() or 'typeless'} "
                "prim, not a Skeleton",
            )


class SkelRootUnboundMesh(PrimRule):
    name = "SkelRootUnboundMesh"
    description = (
        "Every point-based prim (Mesh, ...) under a SkelRoot should be skinned by a Skeleton; "
        "one that is not stays still while the skeleton moves."
    )
    schema_types = ("UsdSkelRoot",)

    def check(self, prim: Usd.Prim, times: Times) -> Iterator[Issue]:
        predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
        for p in Usd.PrimRange(prim, predicate):
            if not p.IsA(UsdGeom.PointBased) or p.IsA(UsdSkel.Skeleton):
                continue
            # Prims that author skinning properties are the binding rules' business.
            if skel_properties(p) or self._inherits_binding(p):
                continue
            yield Issue(
                "UnboundMesh",
                "warning",
                _path(p),
                f"{p.GetTypeName()} under SkelRoot <{prim.GetPath()}> is not skinned by any "
                "Skeleton, so it does not move with it; bind it (jointIndices, jointWeights, "
                "skel:skeleton) or move it out of the SkelRoot",
            )

    @staticmethod
    def _inherits_binding(p: Usd.Prim) -> bool:
        """Rigid binding from an ancestor: constant influences and a skeleton, inherited.

        (Not UsdSkel.Cache: populating it prints warnings for every broken binding,
        which the other rules report as findings.)
        """
        influences, _ = _inherited(p, lambda a: _authored(a, _INDICES))
        return (
            influences is not None
            and _layout(influences)[0] == UsdGeom.Tokens.constant
            and _bound_skeleton(p) is not None
        )


class SkinGeomBindTransform(PrimRule):
    name = "SkinGeomBindTransform"
    description = (
        "At the bind pose, skinning must leave every point where it is authored: "
        "primvars:skel:geomBindTransform must not move the mesh away from its skeleton."
    )
    schema_types = ("UsdSkelRoot",)

    def check(self, prim: Usd.Prim, times: Times) -> Iterator[Issue]:
        predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
        if not _skinning_data_valid(prim, predicate):
            return  # UsdSkel cannot skin it (and would print warnings); other rules report why
        root = UsdSkel.Root(prim)
        cache = UsdSkel.Cache()
        cache.Populate(root, predicate)
        t = Usd.TimeCode.Default()
        for binding in cache.ComputeSkelBindings(root, predicate):
            skel = binding.GetSkeleton()
            n = len(_tokens(skel.GetJointsAttr()))
            # At the bind pose every joint's world transform is its bind transform, so
            # every skinning transform (inverse bind * world) is the identity.
            identity = Vt.Matrix4dArray.FromNumpy(np.tile(np.eye(4), (max(n, 1), 1, 1))[:n])
            skel_world = np.asarray(
                UsdGeom.Imageable(skel.GetPrim()).ComputeLocalToWorldTransform(t)
            )
            for query in binding.GetSkinningTargets():
                issue = self._compare(query, identity, skel_world, t)
                if issue is not None:
                    yield issue

    def _compare(self, query, identity, skel_world: np.ndarray, t) -> Issue | None:
        mesh = query.GetPrim()
        if not mesh.IsA(UsdGeom.PointBased):
            return None
        pts = UsdGeom.PointBased(mesh).GetPointsAttr().Get(t)
        if pts is None or len(pts) == 0:
            return None
        skinned = Vt.Vec3fArray(pts)
        try:
            ok = query.ComputeSkinnedPoints(identity, skinned, t)
        except Exception:  # Tf errors: bad influences, which other rules report
            return None
        if not ok:
            return None
        # Skinned points are in skeleton space; UsdSkel ignores the mesh's own transform
        # and places them with the skeleton's. Unskinned, the mesh sits at its own.
        mesh_world = np.asarray(UsdGeom.Imageable(mesh).ComputeLocalToWorldTransform(t))
        p = np.asarray(pts, dtype=np.float64)
        ph = np.hstack([p, np.ones((len(p), 1))])
        want = (ph @ mesh_world)[:, :3]
        got = (np.hstack([np.asarray(skinned, np.float64), ph[:, 3:]]) @ skel_world)[:, :3]
        dist = np.linalg.norm(got - want, axis=1)
        diag = float(np.linalg.norm(want.max(axis=0) - want.min(axis=0)))
        tol = GEOM_BIND_REL_TOL * diag + GEOM_BIND_ABS_REL_TOL * float(np.abs(want).max())
        worst = int(np.argmax(dist))
        if not (dist[worst] > tol):
            return None
        rel = f" ({100 * dist[worst] / diag:.3g} % of the mesh's size)" if diag > 0 else ""
        return Issue(
            "BindPoseMoved",
            "error",
            str(mesh.GetPath()),
            f"at the bind pose skinning moves {int((dist > tol).sum())} of {len(p)} points "
            f"away from where they are authored, up to {dist[worst]:.6g}{rel} (point {worst}); "
            f"{_GEOM_BIND} must be the mesh's world transform at bind time",
        )


def _skinning_data_valid(root: Usd.Prim, predicate) -> bool:
    """No influence or skeleton rule finds an error under *root*.

    Only then is skinning at the bind pose meaningful (unnormalised weights scale
    points, for one), and only then does UsdSkel.Cache populate without warnings.
    """
    rules = [
        r
        for r in RULES
        if isinstance(
            r,
            SkinSkeleton
            | SkinPrimvarLayout
            | SkinPrimvarLength
            | SkinJointIndices
            | SkinWeights
            | SkelTransforms
            | SkelJointTopology
            | AnimJoints,
        )
    ]
    times = Times()
    for p in Usd.PrimRange(root, predicate):
        for r in rules:
            if _applies(r, p) and any(i.severity == "error" for i in r.check(p, times)):
                return False
    return True


# -- skeleton ------------------------------------------------------------------------------


class SkelJointTopology(PrimRule):
    name = "SkelJointTopology"
    description = "Skeleton joints must be unique, valid paths, listed parent first."
    schema_types = ("UsdSkelSkeleton",)

    def check(self, prim: Usd.Prim, times: Times) -> Iterator[Issue]:
        joints = _tokens(UsdSkel.Skeleton(prim).GetJointsAttr())
        if not joints:
            yield Issue(
                "NoJoints", "error", _path(prim), "the Skeleton has no joints; author joints"
            )
            return
        uniq, counts = np.unique(np.asarray(joints, dtype=object), return_counts=True)
        dup = [str(u) for u in uniq[counts > 1]]
        if dup:
            yield Issue(
                "DuplicateJoint",
                "error",
                _path(prim),
                f"joints lists {_few(dup)} more than once; every joint path must be unique",
            )
        bad = [
            j for j in joints if not Sdf.Path.IsValidPathString(j) or Sdf.Path(j).IsAbsolutePath()
        ]
        if bad:
            yield Issue(
                "InvalidJointPath",
                "error",
                _path(prim),
                f"joints {_few(bad)} are not relative prim paths",
            )
            return
        topology = UsdSkel.Topology(Vt.TokenArray(joints))
        ok, why = topology.Validate()
        if not ok:
            parents = np.asarray(topology.GetParentIndices(), dtype=np.int64)
            late = parents > np.arange(len(parents))
            if late.any():
                i = _first(late)
                why = f"joint {joints[i]!r} ({i}) comes before its parent {joints[parents[i]]!r}"
            yield Issue(
                "NotParentFirst",
                "error",
                _path(prim),
                f"{' '.join(why.split()).rstrip('.')}; list every joint after its parent",
            )


class SkelTransforms(PrimRule):
    name = "SkelTransforms"
    description = (
        "A Skeleton needs one finite bindTransform per joint, and restTransforms and "
        "jointNames, where authored, one per joint."
    )
    schema_types = ("UsdSkelSkeleton",)

    def check(self, prim: Usd.Prim, times: Times) -> Iterator[Issue]:
        skel = UsdSkel.Skeleton(prim)
        n = len(_tokens(skel.GetJointsAttr()))
        for attr, required in (
            (skel.GetBindTransformsAttr(), True),
            (skel.GetRestTransformsAttr(), False),
            (skel.GetJointNamesAttr(), False),
        ):
            label = attr.GetName()
            value = attr.Get() if attr.HasAuthoredValue() else None
            if value is None:
                if required:
                    yield Issue(
                        "MissingBindTransforms",
                        "error",
                        _path(prim),
                        f"{label} is not authored; UsdSkel cannot skin without one bind "
                        "matrix per joint",
                    )
                continue
            if len(value) != n:
                yield Issue(
                    "CountMismatch",
                    "error",
                    _path(prim),
                    f"{label} has {len(value)} {'entry' if len(value) == 1 else 'entries'} but the "
                    f"Skeleton has {_n(n, 'joint')}; "
                    "author one per joint, in joint order",
                )
            elif label != "jointNames" and not np.isfinite(np.asarray(value)).all():
                yield Issue(
                    "NonFiniteTransform",
                    "error",
                    _path(prim),
                    f"{label} holds NaN or infinite values",
                )


# -- animation -----------------------------------------------------------------------------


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


# -- stage ---------------------------------------------------------------------------------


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


RULES: tuple[Rule, ...] = (
    StageMetadata(),
    StageTimeCodes(),
    SkinBindingAPI(),
    SkinUnderSkelRoot(),
    SkinSkeleton(),
    SkinPrimvarLayout(),
    SkinPrimvarLength(),
    SkinJointIndices(),
    SkinWeights(),
    SkinGeomBindTransform(),
    SkelRootUnboundMesh(),
    SkelJointTopology(),
    SkelTransforms(),
    AnimJoints(),
    AnimSampleLengths(),
    AnimUnitQuaternions(),
    AnimFiniteValues(),
)


def validator_name(rule: Rule) -> str:
    """The rule's name in the validation registry: ``usdrig.checks:<name>``."""
    return f"{PLUGIN_NAME}:{rule.name}"


def check_stage(stage: Usd.Stage, times: Times | None = None) -> list[Issue]:
    """Run every rule directly (without the registry) on *stage*; issues in rule order.

    ``usdrig check`` goes through the registry; this is for callers that want
    usdrig's rules alone.
    """
    times = times or Times()
    out: list[Issue] = []
    for rule in RULES:
        if isinstance(rule, StageRule):
            out.extend(rule.check(stage, times))
            continue
        for prim in stage.Traverse():
            if _applies(rule, prim):
                out.extend(rule.check(prim, times))
    return out


# -- registration --------------------------------------------------------------------------

_ERROR_TYPE = {
    "error": UsdValidation.ValidationErrorType.Error,
    "warning": UsdValidation.ValidationErrorType.Warn,
}


def _applies(rule: Rule, prim: Usd.Prim) -> bool:
    """Whether the registry would run prim *rule* on *prim* (its schemaTypes, typed or API)."""
    if not rule.schema_types:
        return True
    types = [Tf.Type.FindByName(t) for t in rule.schema_types]
    return any(prim.IsA(t) or prim.HasAPI(t) for t in types if not t.isUnknown)


def _to_errors(stage: Usd.Stage, issues: Iterator[Issue], rule: Rule) -> list:
    out = []
    try:
        for i in issues:
            site = UsdValidation.ValidationErrorSite(stage, Sdf.Path(i.path))
            out.append(
                UsdValidation.ValidationError(i.name, _ERROR_TYPE[i.severity], [site], i.message)
            )
    except Exception as exc:  # a bug in a rule must not stop other validators
        site = UsdValidation.ValidationErrorSite(stage, Sdf.Path.absoluteRootPath)
        out.append(
            UsdValidation.ValidationError(
                "InternalError",
                UsdValidation.ValidationErrorType.Error,
                [site],
                f"usdrig rule {rule.name} failed ({type(exc).__name__}: {exc}); please report it",
            )
        )
    return out


def _stage_task(rule: StageRule):
    def task(stage: Usd.Stage, time_range: UsdValidation.ValidationTimeRange) -> list:
        return _to_errors(stage, rule.check(stage, Times.from_range(time_range)), rule)

    return task


def _prim_task(rule: PrimRule):
    def task(prim: Usd.Prim, time_range: UsdValidation.ValidationTimeRange) -> list:
        if not prim:
            return []
        return _to_errors(prim.GetStage(), rule.check(prim, Times.from_range(time_range)), rule)

    return task


def _metadata(rule: Rule) -> UsdValidation.ValidatorMetadata:
    return UsdValidation.ValidatorMetadata(
        name=validator_name(rule),
        doc=rule.description,
        keywords=list(rule.keywords),
        schemaTypes=list(rule.schema_types),
        isTimeDependent=rule.time_dependent,
    )


def _register() -> str:
    """Register every rule in the validation registry; say how.

    ``"plugin"``: with the metadata plugInfo.json declared; ``"explicit"``: with
    metadata built from the rule classes, because the registry was created
    before the plugin was known; ``"mixed"``: a stale plugInfo.json on
    PXR_PLUGINPATH_NAME declared only some rules.
    """
    plug = Plug.Registry()
    # Found through PXR_PLUGINPATH_NAME (maybe another copy), or this is a re-import.
    if plug.GetPluginWithName(PLUGIN_NAME) is None and (PLUGIN_DIR / "plugInfo.json").is_file():
        plug.RegisterPlugins(str(PLUGIN_DIR))
    registry = UsdValidation.ValidationRegistry()
    how = set()
    for rule in RULES:
        name = validator_name(rule)
        declared = registry.GetValidatorMetadata(name) is not None
        how.add("plugin" if declared else "explicit")
        if registry.HasValidator(name):
            continue
        if isinstance(rule, StageRule):
            if declared:
                registry.RegisterPluginStageValidator(name, _stage_task(rule))
            else:
                registry.RegisterStageValidator(_metadata(rule), _stage_task(rule))
        elif isinstance(rule, PrimRule):
            if declared:
                registry.RegisterPluginPrimValidator(name, _prim_task(rule))
            else:
                registry.RegisterPrimValidator(_metadata(rule), _prim_task(rule))
    return how.pop() if len(how) == 1 else "mixed"


# Importing this module registers the rules, as a C++ plugin's TF_REGISTRY_FUNCTION
# does when its library loads: Plug imports it for that purpose.
REGISTRATION: str = _register()
