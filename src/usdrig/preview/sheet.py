"""Contact sheets: posed frames drawn from fixed views, one row per view, one column per frame.

A :class:`Frame` is what one column shows: world-space triangles (Y up) with a
base colour each, and overlays (segments, markers) drawn on top. Every cell is
an orthographic view through one camera of :data:`VIEWS`, all cells at one
scale (pixels per scene unit) so that size and travel read true, each view
centred on what its frames cover. Triangles are shaded by Lambert's law from a
light fixed to the camera (upper left, in front), two-sided, with an ambient
term so that faces turned away stay readable. The floor (the model's lowest
point at rest, where it stands; without one, the lowest point of all frames)
is drawn as the outline of the ground the frames cover: a line in the front
and side views. A part a pose takes below it (a sword the clip's hanging
arms lower past the feet) shows below the line.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from usdrig.errors import InputError
from usdrig.preview.font import GLYPH_HEIGHT
from usdrig.preview.raster import draw_markers, draw_segments, draw_text, rasterize

__all__ = [
    "VIEWS",
    "Frame",
    "Framing",
    "Markers",
    "Segments",
    "View",
    "framing",
    "palette",
    "parse_size",
    "parse_views",
    "join_cells",
    "render_cells",
    "to_screen",
]

BACKGROUND = np.array([0.96, 0.96, 0.95], np.float32)
FLOOR = np.array([0.55, 0.55, 0.55], np.float32)
LABEL = np.array([0.2, 0.2, 0.2], np.float32)
BORDER = np.array([0.82, 0.82, 0.82], np.float32)
_LIGHT = np.array([-0.35, 0.55, 0.75]) / np.linalg.norm([-0.35, 0.55, 0.75])
_AMBIENT = 0.3
_MARGIN = 0.06  # of the cell, on every side


@dataclass(frozen=True)
class View:
    """An orthographic camera: where it looks from and which way is up on the screen."""

    name: str
    direction: tuple[float, float, float]  # from the subject towards the camera (Y up)
    up: tuple[float, float, float]

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) rows: screen right, screen up, towards the camera."""
        d = np.asarray(self.direction, float)
        d = d / np.linalg.norm(d)
        right = np.cross(np.asarray(self.up, float), d)
        right /= np.linalg.norm(right)
        return np.stack([right, np.cross(d, right), d])


# Characters face +Z with their left on +X (usdrig's canonical frame), so the
# front view sees the face, the side view the left side.
_Q = np.radians(25.0)
VIEWS: dict[str, View] = {
    "front": View("front", (0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    "side": View("side", (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "top": View("top", (0.0, 1.0, 0.0), (0.0, 0.0, -1.0)),
    "three-quarter": View(
        "three-quarter",
        (float(np.cos(_Q) * np.sqrt(0.5)), float(np.sin(_Q)), float(np.cos(_Q) * np.sqrt(0.5))),
        (0.0, 1.0, 0.0),
    ),
}


@dataclass(frozen=True)
class Segments:
    """Line segments drawn over the geometry (bones, contact edges), world space."""

    starts: np.ndarray  # (S, 3)
    ends: np.ndarray  # (S, 3)
    color: tuple[float, float, float]
    width: int = 1
    dash: int = 0  # > 0: dashed, dashes of this many pixels


@dataclass(frozen=True)
class Markers:
    """Filled squares drawn over everything (pivots, graph nodes), world space."""

    points: np.ndarray  # (M, 3)
    color: tuple[float, float, float]
    size: int = 5


@dataclass(frozen=True)
class Frame:
    """One column of a sheet: triangles and what is drawn over them."""

    label: str
    triangles: np.ndarray  # (T, 3, 3) world space, Y up
    colors: np.ndarray  # (T, 3) base colour in [0, 1]
    segments: tuple[Segments, ...] = ()
    markers: tuple[Markers, ...] = ()


@dataclass(frozen=True)
class Framing:
    """Where every cell looks and at what scale: the same for every frame of a view."""

    views: tuple[View, ...]
    width: int
    height: int
    scale: float  # pixels per scene unit, every cell
    centres: np.ndarray  # (V, 2) screen-space centre of each view
    floor: float  # world Y of the floor
    footprint: np.ndarray  # (4, 3) corners of the ground the frames cover
    label_height: int = field(default=0)


def palette(index: np.ndarray) -> np.ndarray:
    """(N, 3) distinct colours for integer ids: hues a golden angle apart, two saturations."""
    i = np.asarray(index, np.int64)
    h = (i * 0.6180339887498949 + 0.08) % 1.0
    s = np.where((i // 5) % 2 == 0, 0.55, 0.75)
    v = np.where((i // 3) % 2 == 0, 0.92, 0.78)
    k = (np.array([5.0, 3.0, 1.0])[None, :] + h[:, None] * 6.0) % 6.0
    rgb = v[:, None] - v[:, None] * s[:, None] * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)
    return rgb.astype(np.float32)


def parse_size(text: str | tuple[int, int] | int) -> tuple[int, int]:
    """``"W"`` or ``"WxH"`` (pixels per cell, 16 to 4096) as (width, height)."""
    if isinstance(text, int):
        text = str(text)
    if isinstance(text, tuple):
        w, h = text
    else:
        parts = str(text).lower().split("x")
        try:
            w = int(parts[0])
            h = int(parts[1]) if len(parts) == 2 else w
        except ValueError:
            w = h = -1
        if len(parts) > 2:
            w = -1
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise InputError(
            f"bad --size {text!r}",
            hint="give pixels per cell as W or WxH, each 16 to 4096 (e.g. 512 or 640x480)",
        )
    return int(w), int(h)


def parse_views(text: str | list[str] | tuple[str, ...]) -> tuple[View, ...]:
    """``"front,side"`` (names of :data:`VIEWS`) as views, in the order given."""
    names = text.split(",") if isinstance(text, str) else list(text)
    names = [n.strip().lower() for n in names if n.strip()]
    bad = [n for n in names if n not in VIEWS]
    if bad or not names:
        raise InputError(
            f"unknown view {bad[0]!r}" if bad else "no view given",
            hint=f"choose from {', '.join(VIEWS)}, separated by commas",
        )
    return tuple(VIEWS[n] for n in names)


def _all_points(frames: list[Frame]) -> np.ndarray:
    pts = [f.triangles.reshape(-1, 3) for f in frames]
    pts += [s.starts for f in frames for s in f.segments] + [
        s.ends for f in frames for s in f.segments
    ]
    pts += [m.points for f in frames for m in f.markers]
    pts = [p for p in pts if p.size]
    return np.concatenate(pts) if pts else np.zeros((0, 3))


def framing(
    frames: list[Frame],
    views: tuple[View, ...],
    width: int,
    height: int,
    floor: float | None = None,
) -> Framing:
    """One scale for every cell (the largest at which every view of every frame fits).

    *floor*: the height of the ground drawn under the frames (the model's
    lowest point at rest); None: the lowest point of all frames."""
    pts = _all_points(frames)
    if pts.shape[0] == 0:
        raise InputError("nothing to draw: no triangles", hint="give a stage with Mesh prims")
    label_h = _label_scale(width) * (GLYPH_HEIGHT + 3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.05 * float(np.linalg.norm(hi - lo) or 1.0)
    if floor is None:
        floor = float(min(f.triangles[..., 1].min() for f in frames if f.triangles.size))
    x0, x1, z0, z1 = lo[0] - pad, hi[0] + pad, lo[2] - pad, hi[2] + pad
    footprint = np.array([[x0, floor, z0], [x1, floor, z0], [x1, floor, z1], [x0, floor, z1]])
    avail_w = width * (1 - 2 * _MARGIN)
    avail_h = (height - label_h) * (1 - 2 * _MARGIN)
    scale, centres = np.inf, []
    for v in views:
        xy = np.concatenate([pts, footprint]) @ v.rotation[:2].T
        a, b = xy.min(axis=0), xy.max(axis=0)
        centres.append((a + b) / 2)
        ext = np.maximum(b - a, 1e-12)
        scale = min(scale, avail_w / ext[0], avail_h / ext[1])
    return Framing(views, width, height, float(scale), np.array(centres), floor, footprint, label_h)


def _label_scale(width: int) -> int:
    return 2 if width >= 256 else 1


def to_screen(p: np.ndarray, k: int, fr: Framing) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) pixels (in the cell) and (N,) depth of world points *p* (Y up) in view *k*."""
    v = p @ fr.views[k].rotation.T
    cx, cy = fr.centres[k]
    mid_y = fr.label_height + (fr.height - fr.label_height) / 2.0
    x = fr.width / 2.0 + (v[:, 0] - cx) * fr.scale
    y = mid_y - (v[:, 1] - cy) * fr.scale
    return np.stack([x, y], axis=1), v[:, 2]


def _cell(frame: Frame, normals: np.ndarray, k: int, fr: Framing, label: str) -> np.ndarray:
    """One cell: (height, width, 3) float32."""
    img = np.empty((fr.height, fr.width, 3), np.float32)
    img[:] = BACKGROUND
    corners, _ = to_screen(fr.footprint, k, fr)
    draw_segments(img, corners, np.roll(corners, -1, axis=0), FLOOR, width=2)
    tris = frame.triangles
    if tris.size:
        xy, z = to_screen(tris.reshape(-1, 3), k, fr)
        owner, _ = rasterize(xy.reshape(-1, 3, 2), z.reshape(-1, 3), fr.width, fr.height)
        lit = _AMBIENT + (1 - _AMBIENT) * np.abs((normals @ fr.views[k].rotation.T) @ _LIGHT)
        shaded = (frame.colors * lit[:, None]).astype(np.float32)
        seen = owner >= 0
        img[seen] = shaded[owner[seen]]
    for s in frame.segments:
        a, _ = to_screen(s.starts, k, fr)
        b, _ = to_screen(s.ends, k, fr)
        draw_segments(img, a, b, np.asarray(s.color, np.float32), width=s.width, dash=s.dash)
    for m in frame.markers:
        p, _ = to_screen(m.points, k, fr)
        draw_markers(img, p, np.asarray(m.color, np.float32), size=m.size)
    scale = _label_scale(fr.width)
    draw_text(img, label, 3 * scale, 2 * scale, LABEL, scale)
    img[0, :] = img[-1, :] = BORDER
    img[:, 0] = img[:, -1] = BORDER
    return img


def _normals(tris: np.ndarray) -> np.ndarray:
    """(T, 3) unit normals of world triangles (T, 3, 3); zero-area ones give zero."""
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def render_cells(frames: list[Frame], fr: Framing) -> list[list[np.ndarray]]:
    """``cells[view][frame]``, each (height, width, 3) float32, framed by *fr*."""
    normals = [_normals(f.triangles) for f in frames]  # once per frame, for every view
    return [
        [_cell(f, n, k, fr, f"{v.name} {f.label}") for f, n in zip(frames, normals, strict=True)]
        for k, v in enumerate(fr.views)
    ]


def join_cells(cells: list[list[np.ndarray]]) -> np.ndarray:
    """The sheet: rows of cells side by side, (rows * height, columns * width, 3)."""
    return np.concatenate([np.concatenate(row, axis=1) for row in cells], axis=0)
