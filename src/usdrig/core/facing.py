"""Which way a model faces: the signed axes of a file, and the turn to usdrig's canonical frame.

The canonical frame is Y up, facing +Z, the character's left on +X (glTF's
convention for characters). Mapping and retargeting compare the model with
the clip there (:mod:`usdrig.motion.trees`), and ``usdrig preview`` looks at
the model's front from it.
"""

from __future__ import annotations

import numpy as np

from usdrig import tolerances

__all__ = ["FACINGS", "default_facing", "model_facing", "model_to_canonical"]

# How the model faces: "auto" (the main job: the file's convention unless its
# mirror plane and feet say otherwise, model_facing; usdrig preview: what the
# stage records) or a signed axis of the model's file.
FACINGS = ("auto", "+X", "-X", "+Y", "-Y", "+Z", "-Z")


def _axis(name: str) -> np.ndarray:
    """The unit vector of a signed axis name ("+X", "-Z", "Y")."""
    v = np.zeros(3)
    v["XYZ".index(name[-1])] = -1.0 if name[0] == "-" else 1.0
    return v


def default_facing(up_axis: str) -> str:
    """The front of a model by its ecosystem's convention: +Z for a Y-up model
    (glTF 2.0, section 3.4: "the front of a glTF asset faces +Z"), -Y for a
    Z-up one (Blender's: its front view looks along +Y at a character facing it,
    and its glTF exporter turns -Y into +Z)."""
    return "-Y" if up_axis == "Z" else "+Z"


def model_to_canonical(up_axis: str, facing: str = "") -> np.ndarray:
    """(3, 3) rotation from the model's frame to the canonical one: its up axis
    to +Y, *facing* (a signed axis of the model's frame, "" = the convention,
    :func:`default_facing`) to +Z, its left (up x facing) to +X."""
    up = _axis("Z" if up_axis == "Z" else "Y")
    face = _axis(facing or default_facing(up_axis))
    if abs(float(face @ up)) > 0.5:
        raise ValueError(f"the model cannot face {facing}: that is its up axis ({up_axis})")
    return np.stack([np.cross(up, face), up, face])


def model_facing(
    points: np.ndarray,
    triangles: np.ndarray,
    up_axis: str,
    scores: np.ndarray,
) -> tuple[str, str]:
    """Which way a model faces when nobody said: (facing, how it was decided).

    A character's mirror plane runs through its front and back, so it lies
    across its left-right axis; and its feet reach further forward than the
    shins above them (the area-weighted mean of the lowest
    :data:`~usdrig.tolerances.FACING_FEET_BAND` of the height against the band
    above it, up to 0.3), while its left and right feet lean alike and cancel.
    The file's convention (:func:`default_facing`) is kept unless

    - the plane across the conventional front axis maps at least
      :data:`~usdrig.tolerances.FACING_PLANE_MARGIN` more of the surface onto
      twins than the plane across the conventional left-right axis: the model
      faces along that left-right axis, the way its feet lean (+X, or +Y for a
      Z-up model, when they lean by less than
      :data:`~usdrig.tolerances.FACING_FEET_LEAN` of the height); or
    - that plane maps more than the other, though not by the margin, and the
      feet say so too: they lean along the left-right axis by at least
      FACING_FEET_LEAN of the height, and along the front axis by at most half
      as much (a model facing the convention's way has symmetric feet on its
      left-right axis, so they cannot lean along it).

    *scores*: the mirror plane scores of the model's parts per axis
    (:func:`usdrig.rig.symmetry.mirror_plane_scores`).
    """
    conv = default_facing(up_axis)
    m = model_to_canonical(up_axis, conv)
    side_axis = int(np.argmax(np.abs(m[0])))  # the conventional left-right axis
    front_axis = int(np.argmax(np.abs(m[2])))
    name = "XYZ"[side_axis]
    by_plane = scores[front_axis] >= scores[side_axis] + tolerances.FACING_PLANE_MARGIN
    if not scores[front_axis] > scores[side_axis]:
        return conv, "convention"
    side, front, height = _feet_lean(points, triangles, m, side_axis, front_axis)
    leans = abs(side) >= tolerances.FACING_FEET_LEAN * height
    if by_plane:
        if not leans:
            return "+" + name, "mirror plane; its feet do not tell its front from its back"
        return ("-" if side < 0 else "+") + name, "mirror plane and feet"
    if leans and abs(front) <= 0.5 * abs(side):
        return ("-" if side < 0 else "+") + name, "feet, with the mirror plane"
    return conv, "convention"


def _feet_lean(
    points: np.ndarray, triangles: np.ndarray, m: np.ndarray, side_axis: int, front_axis: int
) -> tuple[float, float, float]:
    """How far the feet reach past the shins along the two horizontal axes, and the height."""
    tri = np.asarray(triangles)
    if tri.shape[0] == 0:
        return 0.0, 0.0, 1.0
    a, b, c = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    cen = (a + b + c) / 3.0
    up = cen @ m[1]
    lo, hi = float(up.min()), float(up.max())
    rel = (up - lo) / ((hi - lo) or 1.0)
    feet = rel < tolerances.FACING_FEET_BAND
    shins = (rel >= tolerances.FACING_FEET_BAND) & (rel < 0.3)
    if not (area[feet].sum() > 0 and area[shins].sum() > 0):
        return 0.0, 0.0, (hi - lo) or 1.0
    lean = [
        float(np.average(cen[feet, k], weights=area[feet]))
        - float(np.average(cen[shins, k], weights=area[shins]))
        for k in (side_axis, front_axis)
    ]
    return lean[0], lean[1], (hi - lo) or 1.0
