"""Which way a model faces: the signed axes of a file, and the turn to usdrig's canonical frame.

The canonical frame is Y up, facing +Z, the character's left on +X (glTF's
convention for characters). Mapping and retargeting compare the model with
the clip there (:mod:`usdrig.motion.trees`), and ``usdrig preview`` looks at
the model's front from it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["FACINGS", "default_facing", "model_to_canonical"]

# How the model faces: "auto" (the main job: the file's convention unless its
# symmetry says otherwise, usdrig.motion.trees.model_facing; usdrig preview:
# what the stage records) or a signed axis of the model's file.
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
