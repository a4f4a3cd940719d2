"""Writing preview images with OpenImageIO: PNG (8-bit) or OpenEXR (half float), atomically.

The format follows the extension, as OpenImageIO chooses its writer. Every
image carries its provenance as metadata: ``Software`` (usdrig and its
version), ``ImageDescription``, and ``usdrig:source``, ``usdrig:frames`` and
``usdrig:views`` (PNG text chunks, EXR string attributes). Nothing that
changes from run to run (no date, no path of a temporary file) is written, so
the same input gives the same bytes. The image is written to a temporary file
beside the target and renamed over it, so a failure leaves no partial image.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from usdrig.core.files import replacing, write_failed
from usdrig.core.version import __version__
from usdrig.errors import OutputPathError

__all__ = ["IMAGE_EXTENSIONS", "check_image_path", "write_image"]

IMAGE_EXTENSIONS = (".png", ".exr")


def check_image_path(path: str | os.PathLike[str]) -> Path:
    """*path* as a Path if its extension is one usdrig writes and its folder can hold it."""
    p = Path(path)
    if p.suffix.lower() not in IMAGE_EXTENSIONS:  # a wrong name is bad input: exit 2
        raise OutputPathError(
            f"unknown image extension {p.suffix or '(none)'!r}",
            file=p,
            hint="write .png (8-bit) or .exr (half float)",
        )
    if p.is_dir():
        raise OutputPathError("is a folder, not an image file", file=p, hint="give a file name")
    return p


def write_image(
    path: str | os.PathLike[str], pixels: np.ndarray, metadata: dict[str, str] | None = None
) -> Path:
    """Write (H, W, 3) pixels in [0, 1] to *path* (PNG or EXR by extension), atomically."""
    import OpenImageIO as oiio

    p = check_image_path(path)
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        raise OutputPathError("the output folder does not exist", file=p, hint="create it first")
    exr = p.suffix.lower() == ".exr"
    h, w = pixels.shape[:2]
    spec = oiio.ImageSpec(w, h, pixels.shape[2], "half" if exr else "uint8")
    spec.attribute("Software", f"usdrig {__version__}")
    for key, value in (metadata or {}).items():
        spec.attribute(key, str(value))
    if exr:
        data = np.ascontiguousarray(pixels, np.float32)
        spec.attribute("compression", "zip")
    else:
        data = np.ascontiguousarray(np.round(np.clip(pixels, 0.0, 1.0) * 255.0).astype(np.uint8))
    with replacing(p, catch=OSError) as tmp:  # an image is for everyone to open: 0644
        out = oiio.ImageOutput.create(tmp)
        if out is None or not out.open(tmp, spec) or not out.write_image(data) or not out.close():
            message = oiio.geterror() if out is None else out.geterror()
            raise OutputPathError(
                "OpenImageIO could not write the image: "
                + " ".join(message.replace(tmp, str(p)).split()),
                file=p,
                hint="check the free disk space and quota; an existing file there is unchanged",
            )
        if not _whole(tmp, exr):
            raise write_failed(p, "the image was cut short")
    return p


_PNG_END = b"\x00\x00\x00\x00IEND\xaeB`\x82"  # the IEND chunk: length 0, type, CRC


def _whole(path: str, exr: bool) -> bool:
    """Whether the image file at *path* is whole (a PNG ends with its IEND chunk).

    OpenImageIO's PNG writer reports success when the disk fills up midway
    (measured with a 2 kB file size limit: a 2048-byte PNG cut before its end,
    ``close()`` true), so a PNG is checked to end as PNGs end before it
    replaces anything. Its EXR writer reports the failure itself.
    """
    if exr:
        return True
    with open(path, "rb") as fh:
        fh.seek(0, os.SEEK_END)
        if fh.tell() < len(_PNG_END):
            return False
        fh.seek(-len(_PNG_END), os.SEEK_END)
        return fh.read() == _PNG_END
