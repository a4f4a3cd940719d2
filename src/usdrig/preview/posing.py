"""A stage's geometry posed at given times, as a USD client shows it, ready to draw.

Skinned meshes are posed through UsdSkel's own queries: a ``UsdSkel.Cache``
finds every Skeleton binding under every SkelRoot, the Skeleton's query
computes its skinning transforms at the time, each skinning target's
``ComputeSkinnedPoints`` skins the authored points (giving skeleton-space
points, OpenUSD's ``skinningQuery.h``), and the Skeleton's local-to-world puts
them in the world. Meshes that no Skeleton deforms are placed by their own
world transform at the time. Points are then turned Y up (a Z-up stage's +Z
becomes +Y). Topology is read once, at the default time, and triangulated as
the USD reader does.

Colours (``color``):

- ``joints``: each triangle takes the colour of the joint that moves it (the
  joint of its first vertex's largest weight), the same colour for that joint
  in every frame; meshes no joint moves are grey;
- ``parts``: one colour per Mesh prim;
- ``display``: the colour a renderer shows the prim in, as the USD reader
  takes it: its bound UsdPreviewSurface's constant ``diffuseColor``, else its
  first ``primvars:displayColor``, else white.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

from usdrig.core.facing import FACINGS, default_facing, model_to_canonical
from usdrig.errors import InputError
from usdrig.io.usd_look import display_colors
from usdrig.io.usd_mesh import triangulate
from usdrig.preview.sheet import Frame, Markers, Segments, palette
from usdrig.usd.schema import FACING

__all__ = ["COLOR_MODES", "PosedStage", "pose_stage", "stage_times"]

COLOR_MODES = ("joints", "parts", "display")
GREY = (0.7, 0.7, 0.7)
BONE = (0.12, 0.12, 0.12)
PIVOT = (0.85, 0.1, 0.1)


@dataclass(frozen=True)
class _Mesh:
    prim: Usd.Prim
    triangles: np.ndarray  # (T, 3) point indices
    colors: np.ndarray  # (T, 3), fixed over time
    skinning: UsdSkel.SkinningQuery | None
    skeleton: int  # index into _Skel list, -1: not skinned


@dataclass(frozen=True)
class _Skel:
    query: UsdSkel.SkeletonQuery
    prim: Usd.Prim
    parents: np.ndarray  # (K,)
    joint_offset: int  # first palette index of its joints


@dataclass(frozen=True)
class PosedStage:
    """The frames of a stage and what they show."""

    frames: list[Frame]
    times: list[float | None]  # None: the default time (rest pose)
    meshes: int
    triangles: int
    joints: int
    # The lowest point of the meshes as authored (a skinned Mesh's points are its
    # bind pose), view frame: the ground the model stands on at rest.
    rest_floor: float | None = None


def stage_times(
    stage: Usd.Stage, n_frames: int | None = None, times: list[float] | None = None
) -> list[float | None]:
    """The time codes to show: *times* as given, else *n_frames* spread over the stage's range.

    A stage without a time range (nothing animated) shows its default time, the
    rest pose. ``n_frames=None`` means every whole time code of the range. On a
    range of whole time codes, spread frames are rounded to whole ones (the
    clip's own frames), so there may be fewer than *n_frames* on a short range.
    """
    if times:
        return [float(t) for t in times]
    if not stage.HasAuthoredTimeCodeRange():
        return [None]
    start, end = float(stage.GetStartTimeCode()), float(stage.GetEndTimeCode())
    if end < start:
        return [None]
    if n_frames is None:
        return [float(t) for t in np.arange(np.ceil(start), np.floor(end) + 1)]
    if n_frames == 1 or end == start:
        return [start]
    spread = np.linspace(start, end, n_frames)
    if start.is_integer() and end.is_integer():  # frames are whole time codes: show whole ones
        spread = np.unique(np.round(spread))
    return [float(t) for t in spread]


def stage_facing(stage: Usd.Stage) -> str:
    """The axis the stage's character faces: the first Skeleton's ``usdrig:facing``
    (the main job records the facing it animated the model with), else the
    convention of the stage's up axis (+Z for Y up, -Y for Z up)."""
    for prim in stage.Traverse(Usd.TraverseInstanceProxies()):
        if prim.IsA(UsdSkel.Skeleton):
            attr = prim.GetAttribute(FACING)
            value = attr.Get() if attr and attr.HasAuthoredValue() else None
            if value and str(value) in FACINGS[1:]:
                return str(value)
    return default_facing(_up_axis(stage))


def _up_axis(stage: Usd.Stage) -> str:
    return "Z" if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z else "Y"


def _to_view_frame(stage: Usd.Stage, facing: str) -> np.ndarray:
    """(3, 3) stage -> the views' frame: Y up, the character's front towards +Z."""
    if facing not in FACINGS:
        raise InputError(f"unknown --facing {facing!r}", hint=f"choose {', '.join(FACINGS)}")
    up = _up_axis(stage)
    face = stage_facing(stage) if facing == "auto" else facing
    try:
        return model_to_canonical(up, face)
    except ValueError as exc:
        raise InputError(
            str(exc), file=stage.GetRootLayer().identifier, hint="give a horizontal axis, or auto"
        ) from exc


def _rows(points: object, m: np.ndarray) -> np.ndarray:
    """Row points through a USD (row-vector) 4x4 matrix."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    return p @ m[:3, :3] + m[3, :3]


def _skeletons(
    stage: Usd.Stage,
) -> tuple[list[_Skel], dict[str, tuple[int, UsdSkel.SkinningQuery]]]:
    cache = UsdSkel.Cache()
    skels: list[_Skel] = []
    targets: dict[str, tuple[int, UsdSkel.SkinningQuery]] = {}  # Mesh path -> (skel, query)
    offset = 0
    predicate = Usd.TraverseInstanceProxies()
    for prim in stage.Traverse(predicate):
        if not prim.IsA(UsdSkel.Root):
            continue
        root = UsdSkel.Root(prim)
        cache.Populate(root, predicate)
        for binding in cache.ComputeSkelBindings(root, predicate):
            query = cache.GetSkelQuery(binding.GetSkeleton())
            if not query:
                continue
            parents = np.asarray(query.GetTopology().GetParentIndices(), np.int64)
            skels.append(_Skel(query, binding.GetSkeleton().GetPrim(), parents, offset))
            offset += parents.size
            for target in binding.GetSkinningTargets():
                targets.setdefault(str(target.GetPrim().GetPath()), (len(skels) - 1, target))
    return skels, targets


def _joint_colors(
    target: UsdSkel.SkinningQuery, skel: _Skel, n_points: int, tris: np.ndarray
) -> np.ndarray:
    """(T, 3): each triangle coloured by the joint of its first vertex's largest weight."""
    indices, weights = target.ComputeVaryingJointInfluences(n_points)
    k = max(target.GetNumInfluencesPerComponent(), 1)
    idx = np.asarray(indices, np.int64).reshape(n_points, k) if indices else None
    if idx is None:
        return np.tile(np.asarray(GREY, np.float32), (tris.shape[0], 1))
    w = np.asarray(weights, np.float64).reshape(n_points, k)
    local = idx[np.arange(n_points), np.argmax(w, axis=1)]
    mapper = target.GetJointMapper()
    if mapper is not None and not mapper.IsIdentity():
        order = np.asarray(
            [list(skel.query.GetJointOrder()).index(str(j)) for j in target.GetJointOrder()],
            np.int64,
        )
        local = order[local]
    return palette(skel.joint_offset + local[tris[:, 0]])


def _meshes(stage: Usd.Stage, color: str) -> tuple[list[_Mesh], list[_Skel]]:
    skels, targets = _skeletons(stage)
    meshes: list[_Mesh] = []
    predicate = Usd.TraverseInstanceProxies()
    for prim in stage.Traverse(predicate):
        if not prim.IsA(UsdGeom.Mesh):
            continue
        img = UsdGeom.Imageable(prim)
        if img.ComputeVisibility() == UsdGeom.Tokens.invisible:
            continue
        if img.ComputePurpose() in (UsdGeom.Tokens.guide, UsdGeom.Tokens.proxy):
            continue
        mesh = UsdGeom.Mesh(prim)
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get() or [], np.int64)
        indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get() or [], np.int64)
        n_points = len(mesh.GetPointsAttr().Get() or [])
        if counts.size == 0 or n_points == 0 or counts.sum() != indices.size:
            continue
        tris, _face = triangulate(counts, indices)
        tris = tris[(tris < n_points).all(axis=1)]
        skel_index, target = targets.get(str(prim.GetPath()), (-1, None))
        if color == "joints" and target is not None:
            colors = _joint_colors(target, skels[skel_index], n_points, tris)
        elif color == "parts":
            colors = np.tile(palette(np.array([len(meshes)])), (tris.shape[0], 1))
        elif color == "display":
            rgb = display_colors([prim])[0]
            colors = np.tile(np.asarray(rgb, np.float32), (tris.shape[0], 1))
        else:
            colors = np.tile(np.asarray(GREY, np.float32), (tris.shape[0], 1))
        meshes.append(_Mesh(prim, tris, colors, target, skel_index))
    return meshes, skels


def pose_stage(
    stage: Usd.Stage,
    times: list[float | None],
    color: str = "joints",
    skeleton: bool = False,
    facing: str = "auto",
) -> PosedStage:
    """Every visible Mesh of *stage* posed at each of *times* (None: default time),
    Y up, turned so that the character's front (*facing*, an axis of the stage, or
    "auto": :func:`stage_facing`) looks towards +Z, where the front view is."""
    if color not in COLOR_MODES:
        raise InputError(f"unknown --color {color!r}", hint=f"choose {', '.join(COLOR_MODES)}")
    meshes, skels = _meshes(stage, color)
    if not meshes:
        raise InputError(
            "the stage has no visible Mesh prim with faces to draw",
            file=stage.GetRootLayer().identifier,
            hint="preview draws Mesh prims; give a stage that has some (a rig usdrig wrote, say)",
        )
    up = _to_view_frame(stage, facing)
    frames: list[Frame] = []
    for t in times:
        time = Usd.TimeCode.Default() if t is None else Usd.TimeCode(t)
        xf_cache = UsdGeom.XformCache(time)
        skin_xforms = [s.query.ComputeSkinningTransforms(time) for s in skels]
        skel_world = [np.array(xf_cache.GetLocalToWorldTransform(s.prim)) for s in skels]
        tris, cols = [], []
        for m in meshes:
            points = UsdGeom.Mesh(m.prim).GetPointsAttr().Get(time)
            if m.skinning is not None and m.skinning.ComputeSkinnedPoints(
                skin_xforms[m.skeleton], points, time
            ):
                world = _rows(points, skel_world[m.skeleton])
            else:
                world = _rows(points, np.array(xf_cache.GetLocalToWorldTransform(m.prim)))
            tris.append((world @ up.T)[m.triangles])
            cols.append(m.colors)
        segments, markers = (), ()
        if skeleton and skels:
            starts, ends, pivots = [], [], []
            for s, world in zip(skels, skel_world, strict=True):
                jt = s.query.ComputeJointSkelTransforms(time)
                pos = _rows(np.array([np.array(m)[3, :3] for m in jt]), world) @ up.T
                child = np.flatnonzero(s.parents >= 0)
                starts.append(pos[s.parents[child]])
                ends.append(pos[child])
                pivots.append(pos)
            segments = (Segments(np.concatenate(starts), np.concatenate(ends), BONE, width=2),)
            markers = (Markers(np.concatenate(pivots), PIVOT, size=5),)
        label = "rest" if t is None else f"t={t:g}"
        frames.append(Frame(label, np.concatenate(tris), np.concatenate(cols), segments, markers))
    n_joints = sum(s.parents.size for s in skels)
    xf_rest = UsdGeom.XformCache(Usd.TimeCode.Default())
    rest = [
        _rows(
            UsdGeom.Mesh(m.prim).GetPointsAttr().Get(Usd.TimeCode.Default()),
            np.array(
                xf_rest.GetLocalToWorldTransform(
                    skels[m.skeleton].prim if m.skinning is not None else m.prim
                )
            ),
        )
        @ up.T
        for m in meshes
    ]
    floor = float(min(r[:, 1].min() for r in rest if r.size)) if any(r.size for r in rest) else None
    return PosedStage(
        frames, list(times), len(meshes), int(frames[0].triangles.shape[0]), n_joints, floor
    )
