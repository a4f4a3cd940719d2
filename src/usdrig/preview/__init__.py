"""The picture stage: stages and models in, contact sheets and image sequences out.

Takes a stage (any UsdSkel stage, usdrig's or not) or a model file and gives
pixels: :func:`preview_stage` draws the stage's geometry, skinned by UsdSkel's
own queries, at frames spread over its time range, one row per view and one
column per frame, coloured by the joint that moves each part
(:mod:`~usdrig.preview.posing`, :mod:`~usdrig.preview.sheet`); :func:`preview_model`
draws a model's components with their contact graph. Triangles are rasterised
with a z-buffer in whole numpy arrays (:mod:`~usdrig.preview.raster`) and the
images written with OpenImageIO (:mod:`~usdrig.preview.image`). Reads stages;
writes only images.
"""

from __future__ import annotations

from usdrig.preview.make import (
    DEFAULT_FRAMES,
    DEFAULT_SIZE,
    DEFAULT_VIEWS,
    PreviewResult,
    preview_model,
    preview_stage,
)
from usdrig.preview.posing import COLOR_MODES
from usdrig.preview.sheet import VIEWS

__all__ = [
    "COLOR_MODES",
    "DEFAULT_FRAMES",
    "DEFAULT_SIZE",
    "DEFAULT_VIEWS",
    "VIEWS",
    "PreviewResult",
    "preview_model",
    "preview_stage",
]
