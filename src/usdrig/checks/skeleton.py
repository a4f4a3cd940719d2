"""Check rules for Skeletons: joint topology and transforms.

Each rule is one class (see :mod:`usdrig.checks.base`); the registry runs them in
the order of :data:`usdrig.checks.registry.RULES`.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from pxr import Sdf, Usd, UsdSkel, Vt

from usdrig.checks.base import (
    Issue,
    PrimRule,
    Times,
    _few,
    _first,
    _n,
    _path,
    _tokens,
)

__all__ = ["SkelJointTopology", "SkelTransforms"]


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
