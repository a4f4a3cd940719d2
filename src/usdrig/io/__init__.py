"""The reading stage: files in, a Scene or a Motion out.

Takes a glTF/GLB or USD model, or a BVH clip, and gives the two types every
later stage starts from: :class:`~usdrig.io.scene.Scene` (a world-space
triangle soup with its prims) and :class:`~usdrig.io.clip.Motion` (a joint
forest and its clip as arrays). One entry point per kind of input
(:func:`load_scene`, :func:`load_motion`) dispatches on the file extension to
the format readers (:mod:`~usdrig.io.gltf`, :mod:`~usdrig.io.usd`,
:mod:`~usdrig.io.bvh`), which know nothing of rigging and author nothing.
"""

from __future__ import annotations

import os
from pathlib import Path

from usdrig.errors import InputError
from usdrig.io.clip import Motion
from usdrig.io.options import DEFAULT_READ, ReadOptions, file_size_checked
from usdrig.io.scene import Scene

__all__ = [
    "MODEL_EXTENSIONS",
    "MOTION_EXTENSIONS",
    "Motion",
    "ReadOptions",
    "Scene",
    "load_motion",
    "load_scene",
]

MODEL_EXTENSIONS = (".gltf", ".glb", ".usd", ".usda", ".usdc", ".usdz")
MOTION_EXTENSIONS = (".bvh",)


def _existing(path: str | os.PathLike[str], kinds: tuple[str, ...], what: str) -> Path:
    p = Path(path)
    if not p.exists():
        raise InputError("file not found", file=p, hint="check the path and the current folder")
    if p.is_dir():
        raise InputError(f"is a folder, not a {what} file", file=p, hint="give a file path")
    if p.suffix.lower() not in kinds:
        raise InputError(
            f"unknown {what} file extension {p.suffix or '(none)'!r}",
            file=p,
            hint=f"usdrig reads {', '.join(kinds)} {what} files",
        )
    return p


def load_scene(path: str | os.PathLike[str], read: ReadOptions = DEFAULT_READ) -> Scene:
    """Read a glTF/GLB or USD model into a :class:`usdrig.io.scene.Scene`.

    *read* says where the reader may go and how big the model may be
    (:mod:`usdrig.io.options`).
    """
    p = file_size_checked(_existing(path, MODEL_EXTENSIONS, "model"), read)
    if p.suffix.lower() in (".gltf", ".glb"):
        from usdrig.io.gltf import read_gltf

        return read_gltf(p, read)
    from usdrig.io.usd import read_usd

    return read_usd(p, read)


def load_motion(path: str | os.PathLike[str], read: ReadOptions = DEFAULT_READ) -> Motion:
    """Read a BVH clip into a :class:`usdrig.io.clip.Motion` (within *read*'s limits)."""
    p = _existing(path, MOTION_EXTENSIONS, "motion")
    from usdrig.io.bvh import read_bvh

    return read_bvh(p, read)
