"""Check rules for skinning primvars: joint indices, weights, their layout and length.

Each rule is one class (see :mod:`usdrig.checks.base`); the registry runs them in
the order of :data:`usdrig.checks.registry.RULES`.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from pxr import Usd, UsdGeom

from usdrig.checks.base import (
    _INDICES,
    _INTERPOLATIONS,
    _JOINTS_ATTR,
    _SKIN_PRIMVARS,
    _WEIGHTS,
    Issue,
    PrimRule,
    Times,
    _authored,
    _bound_skeleton,
    _few,
    _first,
    _inherited,
    _layout,
    _n,
    _n_points,
    _path,
    _tokens,
    not_normalised,
    weight_groups,
)

__all__ = ["SkinJointIndices", "SkinWeights", "SkinPrimvarLayout", "SkinPrimvarLength"]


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
