"""Check rules for bindings: SkelBindingAPI, SkelRoot, the bound Skeleton,
geomBindTransform, meshes left unbound under a SkelRoot.

Each rule is one class (see :mod:`usdrig.checks.base`); the registry runs them in
the order of :data:`usdrig.checks.registry.RULES`.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel, Vt

from usdrig.checks.animation import AnimJoints
from usdrig.checks.base import (
    _GEOM_BIND,
    _INDICES,
    GEOM_BIND_ABS_REL_TOL,
    GEOM_BIND_REL_TOL,
    Issue,
    PrimRule,
    Times,
    _applies,
    _authored,
    _bound_skeleton,
    _few,
    _inherited,
    _is_skinned,
    _layout,
    _path,
    _skeleton_rel,
    _tokens,
    skel_properties,
)
from usdrig.checks.skeleton import SkelJointTopology, SkelTransforms
from usdrig.checks.skinning import (
    SkinJointIndices,
    SkinPrimvarLayout,
    SkinPrimvarLength,
    SkinWeights,
)

__all__ = [
    "SkinBindingAPI",
    "SkinUnderSkelRoot",
    "SkinSkeleton",
    "SkelRootUnboundMesh",
    "SkinGeomBindTransform",
]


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


# The rules whose errors make skinning at the bind pose meaningless, in registry order.
_PREREQUISITES: tuple[PrimRule, ...] = (
    SkinSkeleton(),
    SkinPrimvarLayout(),
    SkinPrimvarLength(),
    SkinJointIndices(),
    SkinWeights(),
    SkelJointTopology(),
    SkelTransforms(),
    AnimJoints(),
)


def _skinning_data_valid(root: Usd.Prim, predicate) -> bool:
    """No influence or skeleton rule finds an error under *root*.

    Only then is skinning at the bind pose meaningful (unnormalised weights scale
    points, for one), and only then does UsdSkel.Cache populate without warnings.
    """
    times = Times()
    for p in Usd.PrimRange(root, predicate):
        for r in _PREREQUISITES:
            if _applies(r, p) and any(i.severity == "error" for i in r.check(p, times)):
                return False
    return True
