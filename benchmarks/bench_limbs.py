"""Limbs inside one part (usdrig.rig.limbs): a voxel figure, and how long the cut takes.

``figure()`` builds a figure of unit voxels (each surface face two triangles
over shared lattice corners, so each region is one connected, welded part):
trousers holding both legs and the hips, a torso holding both T-posed arms,
boots and a head of their own. The tests use it; run as a script, it times
``split_limbs`` on the figure subdivided to about 16 thousand, 250 thousand
and a million triangles, against the islands split of the same scene, and
the whole ``rig_model`` with and without the elbows (usdrig.rig.elbows, which
rig the figure twice) (medians of three, this process).

Run: ``python benchmarks/bench_limbs.py``.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from usdrig.io.scene import PrimInfo, Scene
from usdrig.rig.build import RigOptions, rig_model
from usdrig.rig.components import Model, split
from usdrig.rig.limbs import split_limbs
from usdrig.rig.sampling import sample_components
from usdrig.rig.symmetry import sides_twins_and_plane

# the six faces of a unit voxel: (axis, +1/-1), each as a quad of corner offsets
_FACES = []
for _axis in range(3):
    _u, _v = [a for a in range(3) if a != _axis]
    for _sign in (0, 1):
        quad = []
        for du, dv in ((0, 0), (1, 0), (1, 1), (0, 1)):
            c = [0, 0, 0]
            c[_axis], c[_u], c[_v] = _sign, du, dv
            quad.append(c)
        _FACES.append((_axis, 1 if _sign else -1, np.array(quad)))


def voxel_surface(occupied: set[tuple[int, int, int]], shift=(0.0, 0.0, 0.0)):
    """Points and triangles of the surface of a set of unit voxels, corners shared."""
    corner_id: dict[tuple[int, int, int], int] = {}
    tris = []
    for x, y, z in sorted(occupied):
        for axis, sign, quad in _FACES:
            n = [x, y, z]
            n[axis] += sign
            if tuple(n) in occupied:
                continue
            ids = []
            for c in quad:
                key = (x + int(c[0]), y + int(c[1]), z + int(c[2]))
                ids.append(corner_id.setdefault(key, len(corner_id)))
            tris += [(ids[0], ids[1], ids[2]), (ids[0], ids[2], ids[3])]
    pts = np.array(sorted(corner_id, key=corner_id.get), np.float64) + np.asarray(shift)
    return pts, np.array(tris, np.int64)


def box(x0: int, x1: int, y0: int, y1: int, z0: int = 0, z1: int = 2) -> set:
    return {(x, y, z) for x in range(x0, x1) for y in range(y0, y1) for z in range(z0, z1)}


def figure(
    arms: bool = True,
    legs: bool = True,
    leg: int = 7,
    arm: int = 7,
    gap: int = 2,
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
    one_arm: bool = False,
) -> Model:
    """A figure 21 voxels tall (with the default *leg*), its mirror plane x = 4.

    *leg* and *arm* are the lengths of the legs below the hips and of the arms
    out from the torso, *gap* the crotch's width; the whole figure is moved by
    *offset*; *one_arm* leaves out the right arm."""
    lo, hi = 4 - gap // 2 - 2, 4 + gap // 2 + 2  # the trousers' and torso's extent in x
    y0 = 3 + leg  # the crotch
    if legs:
        trousers = box(lo, lo + 2, 3, y0) | box(hi - 2, hi, 3, y0) | box(lo, hi, y0, y0 + 2)
    else:
        trousers = box(lo, hi, 3, y0 + 2)  # a skirt: no gap between the legs
    torso = box(lo, hi, y0 + 2, y0 + 8)
    if arms:
        torso |= box(hi, hi + arm, y0 + 6, y0 + 7)
        if not one_arm:
            torso |= box(lo - arm, lo, y0 + 6, y0 + 7)
    # each region apart from the next by a hair, so that it is a part of its own
    regions = [
        (box(lo, lo + 2, 0, 3), (0, -0.02, 0)),  # boots
        (box(hi - 2, hi, 0, 3), (0, -0.02, 0)),
        (trousers, (0, 0, 0)),
        (torso, (0, 0.02, 0)),
        (box(2, 6, y0 + 8, y0 + 11), (0, 0.04, 0)),  # head
    ]
    return voxel_model([(vox, np.asarray(shift) + np.asarray(offset)) for vox, shift in regions])


def voxel_model(regions: list[tuple[set, object]]) -> Model:
    """A model of voxel regions, each (voxels, shift) a prim and a welded part of its own."""
    points, tris, prim = [], [], []
    for k, (vox, shift) in enumerate(regions):
        p, t = voxel_surface(vox, shift)
        tris.append(t + sum(len(q) for q in points))
        points.append(p)
        prim.append(np.full(len(t), k, np.int64))
    n = len(regions)
    scene = Scene(
        points=np.concatenate(points),
        triangles=np.concatenate(tris),
        tri_prim=np.concatenate(prim),
        prims=PrimInfo(
            paths=tuple(f"/figure/part{k}" for k in range(n)),
            materials=("",) * n,
            colors=np.ones((n, 4)),
        ),
        up_axis="Y",
        meters_per_unit=1.0,
        file="<figure>",
        format="usda",
    )
    return split(scene)


def subdivided(model: Model, times: int) -> Scene:
    """The model's scene with every triangle cut in four, *times* times over."""
    import trimesh

    sc = model.scene
    pts, tris, prim = sc.points, sc.triangles, sc.tri_prim
    for _ in range(times):
        pts, tris = trimesh.remesh.subdivide(pts, tris)
        prim = np.repeat(prim, 4)  # subdivide keeps each face's four in place
    return Scene(
        points=pts,
        triangles=tris,
        tri_prim=prim,
        prims=sc.prims,
        up_axis="Y",
        meters_per_unit=1.0,
        file="<figure>",
        format="usda",
    )


def main() -> int:
    print("| triangles | islands split | split_limbs | ratio | limbs |")
    print("| ---: | ---: | ---: | ---: | --- |")
    for times in (2, 4, 5):
        scene = subdivided(figure(), times)
        t_split, t_limbs, found = [], [], None
        for _ in range(3):
            t0 = time.perf_counter()
            model = split(scene)
            t_split.append(time.perf_counter() - t0)
            samples = sample_components(model)
            lo, hi = scene.bbox
            diagonal = float(np.linalg.norm(hi - lo))
            _s, _t, axis, mid = sides_twins_and_plane(samples.centroid, samples.area, diagonal)
            t0 = time.perf_counter()
            found = split_limbs(model, samples, axis, mid, 1, float(hi[1] - lo[1]))
            t_limbs.append(time.perf_counter() - t0)
        a, b = statistics.median(t_split), statistics.median(t_limbs)
        kinds = "none" if found is None else ", ".join(k for _c, k, _n in found.limbs)
        print(f"| {scene.triangles.shape[0]:,} | {a:.2f} s | {b:.2f} s | {b / a:.1f} | {kinds} |")
    # The elbows (usdrig.rig.elbows) rig the figure twice: the whole rig with and
    # without them, in the same process.
    print()
    print("| triangles | rig_model | without the elbows | ratio | joints |")
    print("| ---: | ---: | ---: | ---: | --- |")
    for times in (2, 4, 5):
        model = split(subdivided(figure(), times))
        with_, without, joints = [], [], ""
        for _ in range(3):
            t0 = time.perf_counter()
            a_rig = rig_model(model).rig
            with_.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            b_rig = rig_model(model, RigOptions(elbows=False)).rig
            without.append(time.perf_counter() - t0)
            joints = f"{a_rig.n_joints} / {b_rig.n_joints}"
        a, b = statistics.median(with_), statistics.median(without)
        n = model.scene.triangles.shape[0]
        print(f"| {n:,} | {a:.2f} s | {b:.2f} s | {a / b:.2f} | {joints} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
