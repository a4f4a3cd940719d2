"""Check rule for geometry: every geometric value is a finite number.

A NaN or an infinity in a point, a normal, an extent or a transform is not
visible in the file's text as a problem, yet it poisons everything computed
from it: bounds, skinning, the rig usdrig would build. UsdSkel's own values
are checked by the skeletal rules (``SkelTransforms`` for bind and rest
transforms, ``SkinWeights`` for weights, ``AnimFiniteValues`` for animation
samples); this rule covers the rest of what UsdGeom draws with.

Each rule is one class (see :mod:`usdrig.checks.base`); the registry runs them in
the order of :data:`usdrig.checks.registry.RULES`.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from pxr import Gf, Usd

from usdrig.checks.base import Issue, PrimRule, Times, _path, _time_text, _times_of

__all__ = ["GeomFiniteValues"]

# UsdGeom's geometric attributes (PointBased, Boundable, PointInstancer, Points,
# Curves) and the skinned mesh's geomBindTransform.
GEOMETRIC_ATTRIBUTES = (
    "points",
    "normals",
    "primvars:normals",
    "velocities",
    "accelerations",
    "extent",
    "extentsHint",
    "widths",
    "positions",
    "orientations",
    "scales",
    "angularVelocities",
    "primvars:skel:geomBindTransform",
)
_QUATS = (Gf.Quatd, Gf.Quatf, Gf.Quath)


def _numbers(value: object) -> np.ndarray:
    """Every number of an attribute value as float64 (quaternions: real then imaginary)."""
    if isinstance(value, _QUATS):
        return np.array([value.GetReal(), *value.GetImaginary()], dtype=np.float64)
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return np.zeros(0)  # not numeric (a token, an asset path): nothing to check


class GeomFiniteValues(PrimRule):
    name = "GeomFiniteValues"
    description = (
        "Points, normals, velocities, extents, widths, instancer positions, orientations and "
        "scales, transform ops and geomBindTransform must be finite (no NaN or infinity) at "
        "every time sample."
    )
    keywords = ("usdrig", "UsdGeom")
    schema_types = ("UsdGeomImageable",)
    time_dependent = True

    def check(self, prim: Usd.Prim, times: Times) -> Iterator[Issue]:
        names = [
            n
            for n in prim.GetAuthoredPropertyNames()
            if n in GEOMETRIC_ATTRIBUTES or n.startswith("xformOp:")
        ]
        for name in sorted(names):
            attr = prim.GetAttribute(name)
            if not attr or not attr.HasAuthoredValue():
                continue
            bad = []
            count = 0
            for t in _times_of(attr, times):
                v = _numbers(attr.Get(t))
                finite = np.isfinite(v)
                if not finite.all():
                    if not bad:
                        count = int((~finite).sum())
                    bad.append(t)
            if bad:
                yield Issue(
                    "NonFinite",
                    "error",
                    _path(prim),
                    f"{name} holds NaN or infinite values at {len(bad)} time(s) (first: "
                    f"{count} number{'' if count == 1 else 's'} at {_time_text(bad[0])}); "
                    "fix or remove the broken values in the authoring tool",
                )
