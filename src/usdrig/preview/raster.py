"""A z-buffered triangle rasteriser and line, marker and text drawing, in whole numpy arrays.

Screen coordinates are pixels: x to the right, y down, pixel ``(i, j)`` covers
``[i, i + 1) x [j, j + 1)`` and is sampled at its centre. A triangle covers the
pixels whose centres lie inside it or on its edges.

:func:`rasterize` works on all triangles at once, without a Python loop per
triangle or per pixel: every triangle's bounding box of pixel centres is
enumerated (``np.repeat`` over the box sizes), barycentric coordinates and
depth are evaluated for every candidate from per-triangle plane coefficients,
and the z-buffer is resolved with one ``np.minimum.at`` on a 64-bit key: the
depth quantised to 32 bits in the high word (closer is smaller), the triangle
index in the low word. The nearest triangle wins each pixel, and of two at the
same quantised depth (a shared edge) the lower index, so the picture does not
depend on the order in which candidates are visited. Candidates are processed
in chunks of at most :data:`CHUNK` so that memory stays bounded on large
triangles.
"""

from __future__ import annotations

import numpy as np

from usdrig.preview.font import text_mask

__all__ = ["CHUNK", "draw_markers", "draw_segments", "draw_text", "rasterize"]

# Candidate pixels handled at once: about 40 bytes each in flight, so ~170 MB.
CHUNK = 1 << 22
_EMPTY = np.iinfo(np.uint64).max
_DEPTH_LEVELS = float((1 << 32) - 2)


def rasterize(
    xy: np.ndarray, depth: np.ndarray, width: int, height: int
) -> tuple[np.ndarray, np.ndarray]:
    """The nearest triangle at every pixel.

    Parameters
    ----------
    xy : (T, 3, 2) float
        Vertex positions in pixels.
    depth : (T, 3) float
        Vertex depths, larger is nearer the viewer (view-space z towards the camera).
    width, height : int
        Image size in pixels.

    Returns
    -------
    owner : (height, width) int64
        Index of the triangle seen at each pixel, -1 where none.
    depth : (height, width) float64
        Its depth there (-inf where none).
    """
    xy = np.asarray(xy, np.float64)
    depth = np.asarray(depth, np.float64)
    n = xy.shape[0]
    keys = np.full(width * height, _EMPTY, np.uint64)
    if n == 0 or width <= 0 or height <= 0:
        return np.full((height, width), -1, np.int64), np.full((height, width), -np.inf)
    x0, y0 = xy[:, 0, 0], xy[:, 0, 1]
    x1, y1 = xy[:, 1, 0], xy[:, 1, 1]
    x2, y2 = xy[:, 2, 0], xy[:, 2, 1]
    area2 = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    ok = np.abs(area2) > 1e-12
    # Barycentric b0 (weight of vertex 0) and b1 as planes in (x, y): b = A x + B y + C.
    inv = np.where(ok, 1.0 / np.where(ok, area2, 1.0), 0.0)
    a0, b0c, c0 = (y1 - y2) * inv, (x2 - x1) * inv, (x1 * y2 - x2 * y1) * inv
    a1, b1c, c1 = (y2 - y0) * inv, (x0 - x2) * inv, (x2 * y0 - x0 * y2) * inv
    z0, z1, z2 = depth[:, 0], depth[:, 1], depth[:, 2]
    # Depth plane, z = z2 + (z0 - z2) b0 + (z1 - z2) b1, and its quantisation.
    zmin, zmax = float(depth.min()), float(depth.max())
    zscale = _DEPTH_LEVELS / (zmax - zmin) if zmax > zmin else 0.0
    qa = -((z0 - z2) * a0 + (z1 - z2) * a1) * zscale
    qb = -((z0 - z2) * b0c + (z1 - z2) * b1c) * zscale
    qc = (zmax - (z2 + (z0 - z2) * c0 + (z1 - z2) * c1)) * zscale
    lo_x = np.ceil(np.minimum(np.minimum(x0, x1), x2) - 0.5)
    hi_x = np.floor(np.maximum(np.maximum(x0, x1), x2) - 0.5)
    lo_y = np.ceil(np.minimum(np.minimum(y0, y1), y2) - 0.5)
    hi_y = np.floor(np.maximum(np.maximum(y0, y1), y2) - 0.5)
    lo_x, lo_y = np.maximum(lo_x, 0.0), np.maximum(lo_y, 0.0)
    hi_x, hi_y = np.minimum(hi_x, width - 1.0), np.minimum(hi_y, height - 1.0)
    nx = np.where(ok & (hi_x >= lo_x), hi_x - lo_x + 1, 0).astype(np.int64)
    ny = np.where(ok & (hi_y >= lo_y), hi_y - lo_y + 1, 0).astype(np.int64)
    count = nx * ny
    live = np.flatnonzero(count)
    if live.size:
        ends = np.cumsum(count[live])
        bounds = np.searchsorted(ends, np.arange(CHUNK, int(ends[-1]), CHUNK), side="right")
        for part in np.split(live, bounds):
            if part.size:
                _chunk(
                    part,
                    count,
                    nx,
                    lo_x,
                    lo_y,
                    (a0, b0c, c0, a1, b1c, c1),
                    (qa, qb, qc),
                    width,
                    keys,
                )
    hit = keys != _EMPTY
    owner = np.full(width * height, -1, np.int64)
    owner[hit] = (keys[hit] & np.uint64(0xFFFFFFFF)).astype(np.int64)
    z = np.full(width * height, -np.inf)
    z[hit] = zmax - (keys[hit] >> np.uint64(32)).astype(np.float64) / (zscale or 1.0)
    return owner.reshape(height, width), z.reshape(height, width)


def _chunk(
    tris: np.ndarray,
    count: np.ndarray,
    nx: np.ndarray,
    lo_x: np.ndarray,
    lo_y: np.ndarray,
    bary: tuple[np.ndarray, ...],
    plane: tuple[np.ndarray, np.ndarray, np.ndarray],
    width: int,
    keys: np.ndarray,
) -> None:
    """Test the candidate pixels of triangles *tris* and fold the winners into *keys*."""
    c = count[tris]
    tri = np.repeat(tris, c)
    first = np.cumsum(c) - c
    off = np.arange(tri.size, dtype=np.int64) - np.repeat(first, c)
    w = nx[tri]
    ix = lo_x[tri] + (off % w)
    iy = lo_y[tri] + (off // w)
    px, py = ix + 0.5, iy + 0.5
    a0, b0, c0, a1, b1, c1 = bary
    w0 = a0[tri] * px + b0[tri] * py + c0[tri]
    w1 = a1[tri] * px + b1[tri] * py + c1[tri]
    eps = -1e-9
    inside = (w0 >= eps) & (w1 >= eps) & (1.0 - w0 - w1 >= eps)
    tri, px, py, ix, iy = tri[inside], px[inside], py[inside], ix[inside], iy[inside]
    qa, qb, qc = plane
    q = np.clip(qa[tri] * px + qb[tri] * py + qc[tri], 0.0, _DEPTH_LEVELS)
    key = (q.astype(np.uint64) << np.uint64(32)) | tri.astype(np.uint64)
    pix = iy.astype(np.int64) * width + ix.astype(np.int64)
    np.minimum.at(keys, pix, key)


def _put(image: np.ndarray, x: np.ndarray, y: np.ndarray, color: np.ndarray) -> None:
    h, w = image.shape[:2]
    ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
    image[y[ok], x[ok]] = color


def draw_segments(
    image: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    color: np.ndarray,
    width: int = 1,
    dash: int = 0,
) -> None:
    """Draw the segments ``a[i] -> b[i]`` ((S, 2) pixels) in place.

    *width* is the line's thickness in pixels; *dash* > 0 draws dashes of that
    many pixels with gaps as long.
    """
    a = np.asarray(a, np.float64).reshape(-1, 2)
    b = np.asarray(b, np.float64).reshape(-1, 2)
    if a.shape[0] == 0:
        return
    n = np.ceil(np.abs(b - a).max(axis=1)).astype(np.int64) + 1
    seg = np.repeat(np.arange(a.shape[0]), n)
    step = np.arange(seg.size) - np.repeat(np.cumsum(n) - n, n)
    t = step / np.maximum(n[seg] - 1, 1)
    p = a[seg] + (b[seg] - a[seg]) * t[:, None]
    if dash > 0:
        keep = (step // dash) % 2 == 0
        p = p[keep]
    x = np.floor(p[:, 0]).astype(np.int64)
    y = np.floor(p[:, 1]).astype(np.int64)
    for dx in range(width):
        for dy in range(width):
            _put(image, x + dx - width // 2, y + dy - width // 2, color)


def draw_markers(image: np.ndarray, points: np.ndarray, color: np.ndarray, size: int = 5) -> None:
    """Draw a filled square of *size* pixels centred on each point ((M, 2) pixels), in place."""
    p = np.floor(np.asarray(points, np.float64).reshape(-1, 2)).astype(np.int64)
    r = np.arange(size) - size // 2
    dx, dy = np.meshgrid(r, r)
    x = (p[:, 0, None] + dx.reshape(1, -1)).reshape(-1)
    y = (p[:, 1, None] + dy.reshape(1, -1)).reshape(-1)
    _put(image, x, y, color)


def draw_text(
    image: np.ndarray, text: str, x: int, y: int, color: np.ndarray, scale: int = 1
) -> None:
    """Write *text* with its top-left corner at pixel (x, y), in place (clipped to the image)."""
    mask = text_mask(text, scale)
    yy, xx = np.nonzero(mask)
    _put(image, xx + x, yy + y, color)
