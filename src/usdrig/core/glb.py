"""The GLB container of glTF 2.0: a 12-byte header, a JSON chunk and a BIN chunk.

Packed here for the glTF output (:mod:`usdrig.usd.to_gltf`) and the demo's robot;
:mod:`usdrig.io.gltf_document` reads it.
"""

from __future__ import annotations

import struct

__all__ = ["glb_container"]


def glb_container(text: bytes, binary: bytes) -> bytes:
    """A GLB file (glTF 2.0's binary container) of a JSON document's bytes and its buffer 0.

    The header, the JSON chunk padded to 4 bytes with spaces and, unless
    *binary* is empty, the BIN chunk padded with zeros.
    """
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    total = 12 + 8 + len(text) + (8 + len(binary) if binary else 0)
    parts = [
        struct.pack("<4sII", b"glTF", 2, total),
        struct.pack("<I4s", len(text), b"JSON"),
        text,
    ]
    if binary:
        parts += [struct.pack("<I4s", len(binary), b"BIN\0"), binary]
    return b"".join(parts)
