"""Label the triangles of a Scene with component ids: the parts the rig moves.

Two modes:

``islands`` (default)
    Connected sets of triangles after welding vertices at identical positions.
    Seams (UV, normal or material breaks) duplicate vertices at one position,
    so without welding a part falls apart into its seam patches. The weld
    tolerance is ``tolerances.WELD_RELATIVE`` times the bounding-box diagonal.
    Islands may cross prims: a part whose materials are two meshes is cut
    open along the seam between them, and the weld closes it. A *closed* prim
    (every edge of its welded surface run once each way by its own
    triangles) has no seam to close: it is a whole surface, and a vertex it
    shares with another prim is a touch, not a seam, so its vertices weld
    only among themselves. kenney-blocky's character-a.glb is six boxes, one
    glTF node each, touching face to face: welded across prims, its two legs
    were one part (the character walked on one rigid block of legs) and its
    right arm was part of its torso. Of the shared models only it changes
    (4 -> 6 parts; the manifest and ``rigeval.py`` weld across prims and
    count 4). Two weld methods:

    ``grid`` (default)
        Positions rounded to a grid of the tolerance, ``round(p / tol)``, equal
        cells weld. This is the definition the shared test manifest's ``parts``
        counts and ``rigeval.py``'s part split use, so a rig's components line
        up with how it is measured.
    ``distance``
        Points within the tolerance of each other weld, transitively (a KD-tree
        radius query). It has no cell boundaries: two points a hair apart on
        either side of a cell edge still weld, so it is translation invariant.
        Across prims they would differ on one shared model, kenney-blocky's
        character-a.glb, whose boxes share vertices: the contact vertices of
        ``arm-left`` and the torso (x = 0.39999986 and 0.40000001) straddle a
        cell edge, so ``grid`` welds 4 parts and ``distance`` 3. Its boxes are
        closed prims, which weld only among themselves: 6 parts either way.
``prims``
    One component per prim (``Scene.tri_prim``), for models whose parts are
    separate meshes that touch.

Degenerate triangles (zero area, or repeating a vertex) are kept: they count
in the triangle total, get a component like any other triangle, and join the
vertices they have, so a sliver between two islands joins them just as a
proper triangle would.

Component ids are deterministic: components are numbered in the order of
their first triangle. ``Model.component_prim`` is the prim holding most of a
component's triangles, the lowest prim index on a tie.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from usdrig import tolerances
from usdrig.errors import UsdrigError
from usdrig.io.scene import Scene

__all__ = ["MODES", "WELD_METHODS", "Model", "split", "weld", "welded_corners"]

MODES = ("islands", "prims")
WELD_METHODS = ("grid", "distance")


@dataclass(frozen=True)
class Model:
    """A scene split into components: what the rigging method works on."""

    scene: Scene
    mode: str  # "islands" or "prims"
    tri_component: np.ndarray  # (T,) int64 component id per triangle, ids 0..C-1
    component_prim: np.ndarray  # (C,) int64 the prim each component came from

    def __post_init__(self) -> None:
        if self.tri_component.shape != (self.scene.triangles.shape[0],):
            raise ValueError("tri_component must have one entry per triangle")

    @property
    def n_components(self) -> int:
        return int(self.component_prim.shape[0])

    @property
    def component_source(self) -> tuple[str, ...]:
        """(C,) source prim or node path per component."""
        paths = self.scene.prims.paths
        return tuple(paths[i] for i in self.component_prim)

    @property
    def component_material(self) -> tuple[str, ...]:
        """(C,) material name per component."""
        mats = self.scene.prims.materials
        return tuple(mats[i] for i in self.component_prim)


def split(scene: Scene, mode: str = "islands", weld_method: str = "grid") -> Model:
    """Split a scene into components.

    Parameters
    ----------
    scene : Scene
        ``triangles`` (T, 3) into ``points`` (P, 3), ``tri_prim`` (T,).
    mode : {"islands", "prims"}
        ``islands``: connected triangles after welding identical positions;
        ``prims``: one component per prim that has triangles.
    weld_method : {"grid", "distance"}
        How ``islands`` welds vertices (see the module docstring).

    Returns
    -------
    Model
        ``tri_component`` (T,) int64 ids 0..C-1 numbered by first triangle,
        ``component_prim`` (C,) int64 majority prim of each component.

    Raises
    ------
    UsdrigError
        If ``mode`` is not one of :data:`MODES` or ``weld_method`` not one of
        :data:`WELD_METHODS`.
    """
    if weld_method not in WELD_METHODS:
        raise UsdrigError(
            f"unknown weld method {weld_method!r}", hint=f"use one of {', '.join(WELD_METHODS)}"
        )
    if mode == "islands":
        labels = _islands(scene.points, scene.triangles, weld_method, scene.tri_prim)
    elif mode == "prims":
        labels = scene.tri_prim
    else:
        raise UsdrigError(f"unknown component mode {mode!r}", hint=f"use one of {', '.join(MODES)}")
    tri_component = _number_by_first(labels)
    n = int(tri_component.max()) + 1 if tri_component.size else 0
    return Model(
        scene=scene,
        mode=mode,
        tri_component=tri_component,
        component_prim=_majority(tri_component, scene.tri_prim, n),
    )


def weld(points: np.ndarray, tol: float, method: str = "distance") -> np.ndarray:
    """Group points that weld at tolerance ``tol``.

    Parameters
    ----------
    points : (P, 3) float
        Positions.
    tol : float
        Absolute weld distance; 0 welds exactly identical positions only.
    method : {"distance", "grid"}
        ``distance``: points within ``tol`` of each other, transitively;
        ``grid``: points in the same cell of ``round(p / tol)``.

    Returns
    -------
    (P,) int64
        Group id per point; equal ids mean welded. Ids are 0..G-1 in no
        particular order.
    """
    if points.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    if method == "grid" and tol > 0:
        # + 0.0 turns -0.0 into 0.0 after rounding, so both land in one cell.
        _, cell = _unique_rows(np.round(points / tol) + 0.0)
        return cell
    unique, exact = _unique_rows(points)
    if tol <= 0 or unique.shape[0] < 2:
        return exact.astype(np.int64)
    pairs = cKDTree(unique).query_pairs(tol, output_type="ndarray")
    if pairs.shape[0] == 0:
        return exact.astype(np.int64)
    n = unique.shape[0]
    graph = coo_matrix((np.ones(pairs.shape[0], np.int8), (pairs[:, 0], pairs[:, 1])), (n, n))
    _, group = connected_components(graph, directed=False)
    return group[exact].astype(np.int64)


def _unique_rows(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(U, 3) distinct rows and (P,) int64 row of each point (a faster ``np.unique(axis=0)``)."""
    order = np.lexsort(points.T[::-1])
    ordered = points[order]
    # Comparing values (not bytes) makes -0.0 and 0.0 one position.
    new = np.r_[True, (ordered[1:] != ordered[:-1]).any(axis=1)]
    rank = np.cumsum(new) - 1
    inverse = np.empty(points.shape[0], dtype=np.int64)
    inverse[order] = rank
    return ordered[new], inverse


def welded_corners(
    points: np.ndarray, triangles: np.ndarray, weld_method: str = "grid"
) -> tuple[np.ndarray, np.ndarray]:
    """(T, 3) welded vertex of every triangle corner, and (P,) the scene point
    whose position stands for each welded vertex (the islands' weld: tolerance
    ``WELD_RELATIVE`` of the used points' diagonal)."""
    used, corner = np.unique(triangles, return_inverse=True)
    lo, hi = points[used].min(axis=0), points[used].max(axis=0)
    tol = tolerances.WELD_RELATIVE * float(np.linalg.norm(hi - lo))
    group = weld(points[used], tol, weld_method)
    point = np.empty(int(group.max()) + 1 if group.size else 0, np.int64)
    point[group] = used
    return group[corner.reshape(-1, 3)], point


def closed_prims(welded: np.ndarray, tri_prim: np.ndarray) -> np.ndarray:
    """(P,) bool: the prims whose welded surface is closed and oriented: each edge
    of it runs once in each direction among the prim's own triangles (*welded*:
    (T, 3) welded corners). A triangle repeated in one winding, or a sheet's
    edge, leaves the prim open."""
    n_prims = int(tri_prim.max()) + 1 if tri_prim.size else 0
    closed = np.zeros(n_prims, bool)
    if welded.shape[0] == 0:
        return closed
    tail = welded.ravel().astype(np.int64)
    head = welded[:, [1, 2, 0]].ravel().astype(np.int64)
    prim = np.repeat(tri_prim.astype(np.int64), 3)
    n_v = int(welded.max()) + 1
    ordered = np.sort((prim * n_v + tail) * n_v + head)
    backs = np.sort((prim * n_v + head) * n_v + tail)
    twice = ordered[1:] == ordered[:-1]  # an edge run twice the same way
    # an edge no triangle runs back: a boundary (both sorted: a merge, not a search)
    at = np.minimum(np.searchsorted(backs, ordered), backs.shape[0] - 1)
    bad = backs[at] != ordered
    closed[tri_prim] = True
    closed[ordered[bad] // n_v // n_v] = False
    closed[ordered[1:][twice] // n_v // n_v] = False
    return closed


def _islands(
    points: np.ndarray, triangles: np.ndarray, weld_method: str, tri_prim: np.ndarray
) -> np.ndarray:
    """(T,) island label per triangle, labels in no particular order."""
    if triangles.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    v, point = welded_corners(points, triangles, weld_method)
    corners = v
    n = point.shape[0]
    # A closed prim's corners are its own, (welded vertex, prim), where it
    # shares a vertex with another prim; elsewhere the welded vertex is enough.
    n_prims = int(tri_prim.max()) + 1
    flat, prim = v.ravel(), np.repeat(tri_prim, 3)
    some = np.empty(n, np.int64)
    some[flat] = prim  # one prim of each welded vertex
    shared = np.zeros(n, bool)
    shared[flat[prim != some[flat]]] = True  # vertices of two prims or more
    if shared.any():
        touching = np.zeros(n_prims, bool)
        touching[prim[shared[flat]]] = True
        sel = touching[tri_prim]
        closed = np.zeros(n_prims, bool)
        found = closed_prims(v[sel], tri_prim[sel])
        closed[: found.shape[0]] = found & touching[: found.shape[0]]
        if closed.any():
            own = np.where(closed[tri_prim], tri_prim, -1).astype(np.int64) + 1
            key = v.astype(np.int64) * (n_prims + 1) + own[:, None]
            _, corners = np.unique(key, return_inverse=True)
            corners = corners.reshape(-1, 3)
            n = int(corners.max()) + 1
    # Two edges per triangle connect all three corners.
    rows = np.concatenate([corners[:, 0], corners[:, 1]])
    cols = np.concatenate([corners[:, 1], corners[:, 2]])
    graph = coo_matrix((np.ones(rows.shape[0], np.int8), (rows, cols)), (n, n))
    _, label = connected_components(graph, directed=False)
    return label[corners[:, 0]].astype(np.int64)


def _number_by_first(labels: np.ndarray) -> np.ndarray:
    """(T,) labels renumbered 0..C-1 in the order of their first occurrence."""
    if labels.size == 0:
        return np.zeros(0, dtype=np.int64)
    unique, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.empty(unique.shape[0], dtype=np.int64)
    rank[np.argsort(first)] = np.arange(unique.shape[0])
    return rank[inverse.reshape(-1)]


def _majority(tri_component: np.ndarray, tri_prim: np.ndarray, n: int) -> np.ndarray:
    """(C,) the prim holding most triangles of each component, lowest index on ties."""
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    n_prims = int(tri_prim.max()) + 1
    keys, counts = np.unique(tri_component * n_prims + tri_prim, return_counts=True)
    comp, prim = np.divmod(keys, n_prims)
    # Sort by component, then most triangles first, then lowest prim.
    order = np.lexsort((prim, -counts, comp))
    comp, prim = comp[order], prim[order]
    first = np.flatnonzero(np.r_[True, comp[1:] != comp[:-1]])
    return prim[first].astype(np.int64)
