"""``usdrig preview`` and ``usdrig inspect --preview``: contact sheets of stages and models.

:func:`preview_stage` poses a stage's geometry at frames spread over its time
range (:mod:`usdrig.preview.posing`), draws one row per view and one column
per frame (:mod:`usdrig.preview.sheet`) and writes the sheet, or one image per
frame, with OpenImageIO (:mod:`usdrig.preview.image`). :func:`preview_model`
draws a model's components in distinct colours with its contact graph over
them: nodes at the components' centres, contact edges solid, proximity edges
(the repair's) dashed.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Usd

from usdrig.core.paths import refuse_output_over_inputs
from usdrig.errors import InputError, OutputPathError
from usdrig.io.options import ReadOptions
from usdrig.preview.image import check_image_path, write_image
from usdrig.preview.posing import pose_stage, stage_times
from usdrig.preview.sheet import (
    Frame,
    Framing,
    Markers,
    Segments,
    framing,
    join_cells,
    palette,
    parse_size,
    parse_views,
    render_cells,
)

__all__ = [
    "DEFAULT_FRAMES",
    "DEFAULT_SIZE",
    "DEFAULT_VIEWS",
    "PreviewResult",
    "preview_model",
    "preview_stage",
]

DEFAULT_FRAMES = 8
DEFAULT_VIEWS = "front,side"
DEFAULT_SIZE = 256
NODE = (0.1, 0.1, 0.1)
CONTACT_EDGE = (0.1, 0.1, 0.1)
PROXIMITY_EDGE = (0.8, 0.1, 0.1)


@dataclass(frozen=True)
class PreviewResult:
    """What a preview drew: the pixels, the files written and the time codes shown."""

    pixels: np.ndarray  # (H, W, 3) float32 in [0, 1]: the sheet (a sequence: its first image)
    outputs: tuple[Path, ...]
    times: tuple[float | None, ...]
    views: tuple[str, ...]
    framing: Framing  # the cells' size, scale and centres: where a world point lands


def _open(stage: Usd.Stage | str | os.PathLike[str]) -> tuple[Usd.Stage, str]:
    if isinstance(stage, Usd.Stage):
        return stage, stage.GetRootLayer().identifier
    from usdrig.checks.validate import open_stage

    return open_stage(stage), str(stage)


def _parse_times(times: str | Sequence[float] | None) -> list[float] | None:
    if times is None or (isinstance(times, str) and not times.strip()):
        return None
    items = times.split(",") if isinstance(times, str) else list(times)
    try:
        out = [float(t) for t in items]
    except (TypeError, ValueError):
        raise InputError(
            f"bad --times {times!r}", hint="give time codes separated by commas, e.g. 0,12,24"
        ) from None
    if not all(np.isfinite(out)):
        raise InputError(f"bad --times {times!r}", hint="time codes must be finite numbers")
    return out


def _metadata(source: str, times: Sequence[float | None], views: Sequence[str]) -> dict[str, str]:
    shown = ",".join("rest" if t is None else f"{t:g}" for t in times)
    return {
        "ImageDescription": f"usdrig preview of {Path(source).name}: {', '.join(views)} at {shown}",
        "usdrig:source": source,
        "usdrig:frames": shown,
        "usdrig:views": ",".join(views),
    }


def preview_stage(
    stage: Usd.Stage | str | os.PathLike[str],
    output: str | os.PathLike[str] | None = None,
    *,
    frames: int | None = None,
    times: str | Sequence[float] | None = None,
    views: str | Sequence[str] = DEFAULT_VIEWS,
    size: str | int | tuple[int, int] = DEFAULT_SIZE,
    skeleton: bool = False,
    color: str = "joints",
    sequence: str | os.PathLike[str] | None = None,
    progress: Callable[[str], None] | None = None,
    facing: str = "auto",
) -> PreviewResult:
    """Draw *stage* posed at *frames* time codes spread over its range (or at *times*).

    The views look at the character's front (*facing*: the axis of the stage it
    faces, or "auto": its Skeleton's ``usdrig:facing``, else the convention of
    the stage's up axis, +Z or -Y).

    *frames* defaults to :data:`DEFAULT_FRAMES` for a sheet and to every whole
    time code of the range for a sequence; a stage without a time range shows
    its rest pose (the default time).

    With *output*, the sheet is written there (``.png`` or ``.exr``). With
    *sequence* (a folder), one image per frame is written instead, named from
    *output* (``DIR/<stem>.<frame>.<ext>``; every whole time code of the range
    unless *frames* or *times* say otherwise). Returns the pixels too.
    """
    say = progress or (lambda _msg: None)
    width, height = parse_size(size)
    view_list = parse_views(views)
    if frames is not None and not (isinstance(frames, int) and 1 <= frames <= 1000):
        raise InputError(f"bad --frames {frames!r}", hint="give a whole number from 1 to 1000")
    out = check_image_path(output) if output is not None else None
    if sequence is not None and out is None:
        raise InputError(
            "--sequence needs OUT to name the images", hint="e.g. walk.png --sequence frames/"
        )
    if out is not None and sequence is None and not out.parent.is_dir():
        raise OutputPathError("the output folder does not exist", file=out, hint="create it first")
    if out is not None and not isinstance(stage, Usd.Stage):
        refuse_output_over_inputs(out, [stage])
    st, source = _open(stage)
    wanted = _parse_times(times)
    # A sheet shows DEFAULT_FRAMES frames unless told; a sequence every whole time code.
    n = frames if frames is not None else (None if sequence is not None else DEFAULT_FRAMES)
    shown = stage_times(st, n, wanted)
    say(f"posing {len(shown)} frame{'s' if len(shown) != 1 else ''} of {source}")
    posed = pose_stage(st, shown, color=color, skeleton=skeleton, facing=facing)
    say(f"drawing {posed.triangles} triangles x {len(shown)} frames x {len(view_list)} views")
    fr = framing(posed.frames, view_list, width, height, posed.rest_floor)
    names = tuple(v.name for v in view_list)
    written: list[Path] = []
    if sequence is None:
        pixels = join_cells(render_cells(posed.frames, fr))
        if out is not None:
            written.append(write_image(out, pixels, _metadata(source, shown, names)))
        return PreviewResult(pixels, tuple(written), tuple(shown), names, fr)
    folder = Path(sequence)
    if not folder.is_dir():
        folder.mkdir(parents=True, exist_ok=True)
    first = np.empty(0)  # the first image is returned; the others are not kept in memory
    for i, (frame, t) in enumerate(zip(posed.frames, shown, strict=True)):
        pixels = join_cells(render_cells([frame], fr))
        first = pixels if i == 0 else first
        name = f"{out.stem}.{i:04d}{out.suffix}"
        written.append(write_image(folder / name, pixels, _metadata(source, [t], names)))
    say(f"wrote {len(written)} images in {folder}")
    return PreviewResult(first, tuple(written), tuple(shown), names, fr)


def preview_model(
    model: str | os.PathLike[str],
    output: str | os.PathLike[str] | None = None,
    *,
    components: str = "islands",
    views: str | Sequence[str] = DEFAULT_VIEWS,
    size: str | int | tuple[int, int] = 400,
    read: ReadOptions | None = None,
) -> PreviewResult:
    """Draw a model's components in distinct colours with its contact graph over them.

    *read*: where the reader may go and how big the model may be
    (:mod:`usdrig.io.options`).
    """
    from usdrig.io import load_scene
    from usdrig.rig.components import split
    from usdrig.rig.contact import CONTACT, PROXIMITY, contact_graph
    from usdrig.rig.sampling import sample_components

    width, height = parse_size(size)
    view_list = parse_views(views)
    out = check_image_path(output) if output is not None else None
    scene = load_scene(model, read or ReadOptions())
    parts = split(scene, components)
    samples = sample_components(parts)
    graph = contact_graph(parts, samples)
    up = (
        np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
        if scene.up_axis == "Z"
        else np.eye(3)
    )
    tris = (scene.points @ up.T)[scene.triangles]
    colors = palette(parts.tri_component)
    centres = samples.centroid @ up.T
    edges = np.asarray(graph.edges, np.int64).reshape(-1, 2)
    kind = np.asarray(graph.kind)
    segs = []
    for which, color, dash in ((CONTACT, CONTACT_EDGE, 0), (PROXIMITY, PROXIMITY_EDGE, 6)):
        e = edges[kind == which]
        if e.size:
            segs.append(Segments(centres[e[:, 0]], centres[e[:, 1]], color, width=2, dash=dash))
    frame = Frame(
        f"{parts.n_components} parts",
        tris,
        colors,
        tuple(segs),
        (Markers(centres, NODE, size=5),),
    )
    fr = framing([frame], view_list, width, height)
    pixels = join_cells(render_cells([frame], fr))
    names = tuple(v.name for v in view_list)
    written = ()
    if out is not None:
        meta = _metadata(str(model), [None], names)
        n_contact = int((kind == CONTACT).sum())
        meta["ImageDescription"] = (
            f"usdrig contact graph of {Path(str(model)).name}: {parts.n_components} components, "
            f"{n_contact} contact and {kind.size - n_contact} proximity edges"
        )
        written = (write_image(out, pixels, meta),)
    return PreviewResult(pixels, written, (None,), names, fr)
