"""UsdSkel authoring: Skeleton, SkelAnimation and their binding, written through Sdf.

Follows OpenUSD's UsdSkel best practices (``usdSkel/doxygen/bestPractices.dox``):
joints are parent-first paths validated with ``UsdSkel.Topology``; bind
transforms are world-space (skeleton-space) rest matrices and rest transforms
local ones; animation arrays are checked for shape before
``Vt.*Array.FromNumpy`` (which would silently regroup a flat array), and all
time samples are authored through Sdf inside one ``Sdf.ChangeBlock``.
"""

from __future__ import annotations

import numpy as np
from pxr import Sdf, Usd, UsdSkel, Vt

from usdrig.core.names import unique_identifiers


def joint_paths(names: tuple[str, ...] | list[str], parents: np.ndarray) -> list[str]:
    """UsdSkel joint tokens (``Hips/Spine/Chest``) for a parent-first joint forest.

    Parameters
    ----------
    names : (J,) str
        Joint names as in the source; they are made valid USD identifiers and
        unique among siblings (UsdSkel requires unique paths, not unique names).
    parents : (J,) int
        Parent index per joint, -1 for roots, parents before children.

    Returns
    -------
    paths : list of J str
    """
    parents = np.asarray(parents)
    n = len(names)
    paths: list[str] = [""] * n
    # Sanitise per sibling group so that "Arm" under two parents stays "Arm".
    groups: dict[int, list[int]] = {}
    for j in range(n):
        groups.setdefault(int(parents[j]), []).append(j)
    leaf: list[str] = [""] * n
    for members in groups.values():
        for j, ident in zip(members, unique_identifiers([names[j] for j in members]), strict=True):
            leaf[j] = ident
    for j in range(n):
        p = int(parents[j])
        paths[j] = leaf[j] if p < 0 else f"{paths[p]}/{leaf[j]}"
    topo = UsdSkel.Topology(Vt.TokenArray(paths))
    ok, why = topo.Validate()
    if not ok:  # pragma: no cover - guarded by construction
        raise ValueError(f"invalid joint topology: {why}")
    return paths


def translation_matrices(translations: np.ndarray) -> np.ndarray:
    """(N, 4, 4) row-major USD matrices (translation in the last row) for (N, 3) offsets."""
    n = translations.shape[0]
    m = np.tile(np.eye(4), (n, 1, 1))
    m[:, 3, :3] = translations
    return m


def _check(name: str, arr: np.ndarray, shape: tuple[int, ...]) -> None:
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")


def author_skeleton(
    stage: Usd.Stage,
    path: str,
    joints: list[str],
    bind_transforms: np.ndarray,
    rest_transforms: np.ndarray,
    joint_names: list[str] | None = None,
) -> UsdSkel.Skeleton:
    """Define a Skeleton at *path*.

    Parameters
    ----------
    joints : (J,) joint path tokens, parent first
    bind_transforms : (J, 4, 4) float64 skeleton-space bind matrices (USD row-vector convention)
    rest_transforms : (J, 4, 4) float64 parent-space rest matrices
    joint_names : (J,) optional original joint names, authored as ``jointNames``
    """
    n = len(joints)
    _check("bind_transforms", bind_transforms, (n, 4, 4))
    _check("rest_transforms", rest_transforms, (n, 4, 4))
    skel = UsdSkel.Skeleton.Define(stage, path)
    skel.CreateJointsAttr(Vt.TokenArray(joints))
    if joint_names is not None:
        skel.CreateJointNamesAttr(Vt.TokenArray(list(joint_names)))
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray.FromNumpy(np.ascontiguousarray(bind_transforms)))
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray.FromNumpy(np.ascontiguousarray(rest_transforms)))
    return skel


def author_animation(
    stage: Usd.Stage,
    path: str,
    joints: list[str],
    translations: np.ndarray,
    rotations: np.ndarray,
    scales: np.ndarray,
    times: np.ndarray,
    rest: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> UsdSkel.Animation:
    """Define a SkelAnimation at *path* with one time sample per frame.

    Parameters
    ----------
    joints : (J,) joint tokens the animation drives (a subset or all of the Skeleton's)
    translations : (F, J, 3) float
    rotations : (F, J, 4) float unit quaternions, (x, y, z, w)
    scales : (F, J, 3) float
    times : (F,) time codes
    rest : optional ((J, 3), (J, 4), (J, 3)) default values, authored when F == 0 so
        that an animation of a clip without frames still poses the skeleton.
    """
    f = times.shape[0]
    n = len(joints)
    _check("translations", translations, (f, n, 3))
    _check("rotations", rotations, (f, n, 4))
    _check("scales", scales, (f, n, 3))
    anim = UsdSkel.Animation.Define(stage, path)
    anim.CreateJointsAttr(Vt.TokenArray(joints))
    t_attr = anim.CreateTranslationsAttr()
    r_attr = anim.CreateRotationsAttr()
    s_attr = anim.CreateScalesAttr()
    if f == 0 and rest is not None:
        t_attr.Set(Vt.Vec3fArray.FromNumpy(np.asarray(rest[0], np.float32)))
        r_attr.Set(Vt.QuatfArray.FromNumpy(np.asarray(rest[1], np.float32)))
        s_attr.Set(Vt.Vec3hArray.FromNumpy(np.asarray(rest[2], np.float16)))
        return anim
    layer = stage.GetEditTarget().GetLayer()
    t32 = np.ascontiguousarray(translations, np.float32)
    r32 = np.ascontiguousarray(rotations, np.float32)
    s16 = np.ascontiguousarray(scales, np.float16)
    # Constant channels (scales are almost always 1) get one default value, not F samples.
    s_const = bool(np.all(s16 == s16[:1]))
    tpaths = [a.GetPath() for a in (t_attr, r_attr, s_attr)]
    with Sdf.ChangeBlock():
        for i in range(f):
            tc = float(times[i])
            layer.SetTimeSample(tpaths[0], tc, Vt.Vec3fArray.FromNumpy(t32[i]))
            layer.SetTimeSample(tpaths[1], tc, Vt.QuatfArray.FromNumpy(r32[i]))
            if not s_const:
                layer.SetTimeSample(tpaths[2], tc, Vt.Vec3hArray.FromNumpy(s16[i]))
    if s_const:
        s_attr.Set(Vt.Vec3hArray.FromNumpy(s16[0]))
    return anim


def bind_animation(skel: UsdSkel.Skeleton, anim_path: str) -> None:
    """Bind *anim_path* as the Skeleton's ``skel:animationSource``."""
    binding = UsdSkel.BindingAPI.Apply(skel.GetPrim())
    binding.CreateAnimationSourceRel().SetTargets([Sdf.Path(anim_path)])


def identity_quaternions(n: int) -> np.ndarray:
    """(n, 4) identity quaternions, (x, y, z, w)."""
    q = np.zeros((n, 4))
    q[:, 3] = 1.0
    return q


__all__ = [
    "author_animation",
    "author_skeleton",
    "bind_animation",
    "identity_quaternions",
    "joint_paths",
    "translation_matrices",
]
