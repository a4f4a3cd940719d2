"""Resample every component's surface as a point cloud (section 2 of the method).

The contact graph compares components by their surfaces, and a triangle soup's
resolution varies wildly between parts (a bolt with 2,000 triangles, a plate
with 12), so every component is resampled with Hammersley points: a
low-discrepancy, deterministic set that covers the surface evenly.

Sampling one component with ``n`` points:

1. Hammersley points ``(i / n, phi2(i))``, ``i = 0..n-1`` in the unit square
   (``phi2`` the base-2 radical inverse), shifted by a Cranley-Patterson rotation
   (an offset modulo 1 per component) so that components do not all start
   their pattern in the same corner. The offset is a hash of ``seed`` and the
   component's own triangle and sample counts, not of its id: the same part
   is sampled the same way whatever the order of the file's nodes (drawn in
   id order, BrainStem's nodes in reverse order had made 66 joints instead
   of 72, the tank 15 instead of 19, Medieval 6 instead of 7), and mirror
   twins built alike get the same offset.
2. The first coordinate picks a triangle through the component's cumulative
   triangle areas (area-proportional), and is rescaled to ``[0, 1)`` inside that
   triangle's interval; consecutive indices therefore fill a triangle, and the
   radical inverse spreads them over it.
3. ``(u, v)`` maps into the triangle with the square-root warp
   ``p = (1 - sqrt(u)) A + sqrt(u) (1 - v) B + sqrt(u) v C``, which is area
   preserving.

``n`` is area-proportional, ``density`` samples per squared bounding-box
diagonal of surface, so that the sample spacing is a fixed fraction of the
diagonal (about ``diagonal / sqrt(density)``) like the contact distance, which
is relative to the diagonal too. A component never gets fewer than
``min_per_component``: purely area-proportional sampling gives tiny parts no
samples at all, and they then look isolated (the method, section 2). A
component without area (all triangles degenerate) is represented by its
vertices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usdrig import tolerances
from usdrig.rig.components import Model

__all__ = ["Samples", "model_diagonal", "radical_inverse2", "sample_components"]


@dataclass(frozen=True)
class Samples:
    """Surface samples of every component, grouped by component.

    Samples of component ``c`` are ``points[start[c]:start[c + 1]]``.
    """

    points: np.ndarray  # (S, 3) float64 sample positions, model space
    component: np.ndarray  # (S,) int64 component of each sample, sorted ascending
    start: np.ndarray  # (C + 1,) int64 offsets into the sample arrays
    area: np.ndarray  # (C,) float64 surface area of each component
    centroid: np.ndarray  # (C, 3) float64 mean of each component's samples (node centre n_i)
    normals: np.ndarray  # (S, 3) float64 unit normal of the sampled triangle; 0 for vertex samples
    triangle: np.ndarray  # (S,) int64 triangle each sample lies on; -1 for vertex samples
    diagonal: float = 1.0  # bounding-box diagonal of the model, model units
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        s = self.points.shape[0]
        c = self.area.shape[0]
        if self.points.shape != (s, 3) or self.normals.shape != (s, 3):
            raise ValueError("Samples points and normals must be (S, 3)")
        if self.component.shape != (s,) or self.triangle.shape != (s,):
            raise ValueError("Samples component and triangle must be (S,)")
        if self.start.shape != (c + 1,) or self.centroid.shape != (c, 3):
            raise ValueError("Samples start must be (C + 1,) and centroid (C, 3)")
        if c and (self.start[0] != 0 or self.start[-1] != s or np.any(np.diff(self.start) < 1)):
            raise ValueError("every component needs at least one sample")

    @property
    def n_components(self) -> int:
        return int(self.area.shape[0])

    @property
    def n_samples(self) -> int:
        return int(self.points.shape[0])

    @property
    def counts(self) -> np.ndarray:
        """(C,) int64 number of samples of each component."""
        return np.diff(self.start)


def radical_inverse2(i: np.ndarray) -> np.ndarray:
    """Base-2 radical inverse (van der Corput sequence) of non-negative integers.

    Parameters
    ----------
    i : (N,) int
        Indices below 2**32.

    Returns
    -------
    (N,) float64
        The bits of ``i`` mirrored about the binary point, in ``[0, 1)``.
    """
    x = np.asarray(i).astype(np.uint32)
    # Reverse the 32 bits by swapping ever larger halves.
    x = ((x >> np.uint32(1)) & np.uint32(0x55555555)) | (
        (x & np.uint32(0x55555555)) << np.uint32(1)
    )
    x = ((x >> np.uint32(2)) & np.uint32(0x33333333)) | (
        (x & np.uint32(0x33333333)) << np.uint32(2)
    )
    x = ((x >> np.uint32(4)) & np.uint32(0x0F0F0F0F)) | (
        (x & np.uint32(0x0F0F0F0F)) << np.uint32(4)
    )
    x = ((x >> np.uint32(8)) & np.uint32(0x00FF00FF)) | (
        (x & np.uint32(0x00FF00FF)) << np.uint32(8)
    )
    x = (x >> np.uint32(16)) | (x << np.uint32(16))
    return x.astype(np.float64) * 2.0**-32


def model_diagonal(model: Model) -> float:
    """Bounding-box diagonal of the points used by triangles (1.0 for a point-like model)."""
    pts, tris = model.scene.points, model.scene.triangles
    if tris.shape[0] == 0:
        return 1.0
    used = np.zeros(pts.shape[0], bool)
    used[tris.reshape(-1)] = True
    if not used.all():
        pts = pts[used]
    # Per column: numpy reduces a (P, 3) array along axis 0 several times slower.
    d = float(np.linalg.norm([np.ptp(pts[:, k]) for k in range(3)]))
    return d if d > 0 else 1.0


def sample_components(
    model: Model,
    *,
    density: float = tolerances.SAMPLE_DENSITY,
    min_per_component: int = tolerances.SAMPLE_MIN_PER_COMPONENT,
    max_samples: int = tolerances.SAMPLE_MAX,
    budget: int | None = tolerances.SAMPLE_BUDGET,
    seed: int = 0,
) -> Samples:
    """Hammersley samples over every component's surface, area-proportional with a floor.

    Parameters
    ----------
    model : Model
        ``scene.points`` (P, 3), ``scene.triangles`` (T, 3), ``tri_component`` (T,).
    density : float
        Samples per squared bounding-box diagonal of surface area: component
        ``c`` gets ``round(density * area[c] / diagonal**2)``.
    min_per_component : int
        Floor on the samples of a component with area (at least 1).
    max_samples : int
        Cap on the area-proportional samples of the whole model; a model
        with more surface gets a lower density and a warning.
    budget : int, optional
        A fixed number of area-proportional samples for the whole model
        instead of ``density`` (the floor still adds to it). None: use
        ``density``.
    seed : int
        Seed of the per-component Cranley-Patterson rotation; the same seed
        gives the same samples.

    Returns
    -------
    Samples
        ``points`` (S, 3) grouped by component, ``start`` (C + 1,), ``area`` (C,),
        ``centroid`` (C, 3), ``normals`` (S, 3), ``triangle`` (S,), ``diagonal``,
        ``warnings``. A component without area gets one sample per distinct
        vertex index (``triangle`` -1).

    Raises
    ------
    ValueError
        If ``density``, ``budget`` or ``max_samples`` is negative or
        ``min_per_component`` below 1.
    """
    if not density >= 0 or max_samples < 0 or min_per_component < 1:
        raise ValueError("density and max_samples must be >= 0 and min_per_component >= 1")
    if budget is not None and budget < 0:
        raise ValueError("budget must be >= 0")
    pts = model.scene.points
    tris = model.scene.triangles
    n_comp = model.n_components
    if n_comp == 0:
        empty3 = np.zeros((0, 3))
        return Samples(
            points=empty3,
            component=np.zeros(0, np.int64),
            start=np.zeros(1, np.int64),
            area=np.zeros(0),
            centroid=empty3,
            normals=empty3,
            triangle=np.zeros(0, np.int64),
        )
    # np.take: several times faster than fancy indexing for row gathers.
    a, b, c = (np.take(pts, tris[:, k], axis=0) for k in range(3))
    e1, e2 = b - a, c - a
    cross = np.stack(
        [
            e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1],
            e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2],
            e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0],
        ],
        axis=1,
    )
    twice = np.sqrt(np.einsum("ij,ij->i", cross, cross))
    tri_area = 0.5 * twice
    comp_area = np.bincount(model.tri_component, weights=tri_area, minlength=n_comp)
    diag = model_diagonal(model)
    has_area = comp_area > 0.0
    if budget is not None:
        total = float(comp_area.sum())
        density = budget * diag**2 / total if total > 0 else 0.0
    wanted = density * float(comp_area.sum()) / diag**2
    warnings: tuple[str, ...] = ()
    if wanted > max_samples:
        warnings = (
            f"{model.scene.file}: surface needs {wanted:.0f} samples at density {density:g}; "
            f"capped at {max_samples}, so contacts are found less reliably",
        )
        density *= max_samples / wanted
    share = density * comp_area / diag**2
    n = np.where(has_area, np.maximum(min_per_component, np.rint(share)), 0).astype(np.int64)

    ntri = np.bincount(model.tri_component, minlength=n_comp)
    shift = _shifts(seed, ntri, n)
    s_comp, s_tri, s_uv = _hammersley_on_triangles(model.tri_component, tri_area, n, shift)
    root = np.sqrt(s_uv[:, 0])
    wb = root * (1.0 - s_uv[:, 1])
    wc = root * s_uv[:, 1]
    sa = np.take(a, s_tri, axis=0)
    s_pts = sa + wb[:, None] * (np.take(b, s_tri, axis=0) - sa)
    s_pts += wc[:, None] * (np.take(c, s_tri, axis=0) - sa)
    s_twice = np.take(twice, s_tri)
    s_nrm = np.take(cross, s_tri, axis=0) / np.where(s_twice > 0, s_twice, 1.0)[:, None]

    if not has_area.all():
        v_comp, v_idx = _vertices_of(model, ~has_area)
        s_comp = np.concatenate([s_comp, v_comp])
        s_pts = np.concatenate([s_pts, pts[v_idx]])
        s_nrm = np.concatenate([s_nrm, np.zeros((v_idx.shape[0], 3))])
        s_tri = np.concatenate([s_tri, np.full(v_idx.shape[0], -1, np.int64)])
        order = np.argsort(s_comp, kind="stable")
        s_comp, s_pts, s_nrm, s_tri = s_comp[order], s_pts[order], s_nrm[order], s_tri[order]

    counts = np.bincount(s_comp, minlength=n_comp)
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    centroid = np.add.reduceat(s_pts, start[:-1], axis=0) / counts[:, None]
    return Samples(
        points=s_pts,
        component=s_comp,
        start=start,
        area=comp_area,
        centroid=centroid,
        normals=s_nrm,
        triangle=s_tri,
        diagonal=diag,
        warnings=warnings,
    )


def _mix(x: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser (Steele, Lea and Flood 2014), on uint64 arrays."""
    with np.errstate(over="ignore"):
        x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return x ^ (x >> np.uint64(31))


def _shifts(seed: int, n_triangles: np.ndarray, n_samples: np.ndarray) -> np.ndarray:
    """(C, 2) Cranley-Patterson offsets in [0, 1), from each component's own
    triangle and sample counts: a component gets the same offset whatever its
    id (the order of the file's nodes) and wherever it stands, and like parts
    (mirror twins) get the same one."""
    with np.errstate(over="ignore"):
        key = _mix(np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15) + n_triangles.astype(np.uint64))
        key = _mix(key ^ n_samples.astype(np.uint64))
        a = _mix(key)
        b = _mix(a ^ np.uint64(0x632BE59BD9B4E019))
    scale = 1.0 / float(2**53)
    return np.stack([(a >> np.uint64(11)) * scale, (b >> np.uint64(11)) * scale], axis=1).astype(
        np.float64
    )


def _hammersley_on_triangles(
    tri_component: np.ndarray, tri_area: np.ndarray, n: np.ndarray, shift: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rotated Hammersley points of every component, each assigned to a triangle.

    Parameters
    ----------
    tri_component : (T,) int64
    tri_area : (T,) float64
    n : (C,) int64 samples per component (0 for components without area)
    shift : (C, 2) float64 Cranley-Patterson offsets in [0, 1)

    Returns
    -------
    comp : (S,) int64 component of each sample, ascending
    tri : (S,) int64 triangle of each sample
    uv : (S, 2) float64 coordinates in the unit square for the triangle warp
    """
    total = int(n.sum())
    comp = np.repeat(np.arange(n.shape[0], dtype=np.int64), n)
    first = np.concatenate([[0], np.cumsum(n)[:-1]])
    idx = np.arange(total, dtype=np.int64) - first[comp]
    x = np.mod(idx / n[comp] + shift[comp, 0], 1.0)
    y = np.mod(radical_inverse2(idx) + shift[comp, 1], 1.0)

    # Cumulative area of each component's triangles, normalised to end at 1, as
    # keys ``component + fraction`` so one searchsorted serves every component.
    # Areas are normalised per component before the running sum, so that a tiny
    # part after big ones does not lose its digits to the big parts' total.
    c = n.shape[0]
    order = np.argsort(tri_component, kind="stable")
    t_comp = tri_component[order]
    comp_total = np.bincount(tri_component, weights=tri_area, minlength=c)
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(comp_total[t_comp] > 0, tri_area[order] / comp_total[t_comp], 0.0)
    c_first = np.searchsorted(t_comp, np.arange(c), side="left")
    c_last = np.searchsorted(t_comp, np.arange(c), side="right") - 1
    run = np.cumsum(frac)
    before = np.where(c_first > 0, run[c_first - 1], 0.0)
    end = np.clip(run - before[t_comp], 0.0, 1.0)
    end[c_last[comp_total > 0]] = 1.0  # exact end, whatever the rounding of the sum
    key = t_comp + end
    pos = np.searchsorted(key, comp + x, side="right")
    pos = np.clip(pos, c_first[comp], c_last[comp])
    # The interval of the picked triangle starts where the previous one ends
    # (0 for a component's first triangle; pos - 1 wraps harmlessly at 0).
    lo = np.where(pos > c_first[comp], end[pos - 1], 0.0)
    width = end[pos] - lo
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.clip((x - lo) / width, 0.0, 1.0)
    u = np.where(np.isfinite(u), u, 0.5)
    return comp, order[pos].astype(np.int64), np.stack([u, y], axis=1)


def _vertices_of(model: Model, which: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(comp, vertex) of every distinct vertex index of the components in ``which`` (C,) bool."""
    tris = model.scene.triangles
    sel = which[model.tri_component]
    comp = np.repeat(model.tri_component[sel], 3)
    vert = tris[sel].reshape(-1)
    n_pts = model.scene.points.shape[0]
    key = np.unique(comp * n_pts + vert)
    return (key // n_pts).astype(np.int64), (key % n_pts).astype(np.int64)
