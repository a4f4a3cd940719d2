"""The header of a Draco bitstream, read before the payload reaches the decoder.

A ``KHR_draco_mesh_compression`` primitive is decoded by DracoPy (Google's C++
decoder). A crafted payload can declare any number of faces and points, and
the decoder sizes its tables from those counts before it finds out the bytes
are missing. :func:`parse_header` reads what the payload declares (a few
bytes, no allocation that depends on them) so that the glTF reader can refuse
counts over its limits, or over what the primitive's accessors declare,
*before* calling the decoder.

Byte layout, from the Draco Bitstream Specification (google/draco
``docs/spec``: ``DecodeHeader``, ``DecodeMetadata``,
``ParseSequentialConnectivityData``, ``ParseEdgebreakerConnectivityData``)
and, where the specification describes one version only, the reference
decoder (``src/draco/compression/mesh/mesh_sequential_decoder.cc`` and
``mesh_edgebreaker_decoder_impl.cc``, ``DecodeConnectivity``)::

    header    "DRACO"  UI8[5]
              major, minor, encoder_type, encoder_method   UI8 each
              flags    UI16 little-endian (0x8000: a metadata section follows)
    metadata  varUI32 num_att_metadata
              num_att_metadata x (varUI32 id, element)
              element (the file's)
              element = varUI32 n, n x (UI8 size, key, UI8 size, value),
                        varUI32 m, m x (UI8 size, key, element)
    then, for a triangular mesh (encoder_type 1):
    sequential (method 0)
              num_faces, num_points: UI32 each before version 2.2, varUI32 from 2.2
    edgebreaker (method 1)
              edgebreaker_decoder_type UI8 (0 standard, 1 predictive, 2 valence)
              before 2.2: num_new_vertices (UI32 before 2.0, varUI32 from 2.0)
              num_encoded_vertices, num_faces (UI32 before 2.0, varUI32 from 2.0)

The specification's ``ParseEdgebreakerConnectivityData`` still lists
``num_new_vertices`` unconditionally; the reference decoder reads it only
before version 2.2, and payloads DracoPy writes (version 2.2) do not hold it.
varUI32 is LEB128: 7 bits a byte, low first, at most 5 bytes.

Only what the reader can use is accepted: a triangular mesh (a point cloud
has no faces), sequential or edgebreaker, mesh bitstream versions 2.0 to 2.2
(the versions the KHR_draco_mesh_compression extension was written for and
the decoder writes; earlier ones predate the extension), flags with no bit
but the metadata bit.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

__all__ = ["DracoHeader", "DracoHeaderError", "parse_header"]

MAGIC = b"DRACO"
MESH = 1  # encoder_type: 0 is a point cloud
SEQUENTIAL, EDGEBREAKER = 0, 1
METADATA_FLAG = 0x8000
VERSIONS = ((2, 0), (2, 1), (2, 2))
EDGEBREAKER_TYPES = (0, 1, 2)  # standard, predictive (old encoders), valence
_MAX_DEPTH = 1000  # nested metadata, as the reference decoder allows


class DracoHeaderError(ValueError):
    """The payload is not a Draco mesh this reader accepts; the message is one line."""


@dataclass(frozen=True)
class DracoHeader:
    version: tuple[int, int]
    method: str  # "sequential" or "edgebreaker"
    faces: int  # declared faces
    points: int  # declared points (sequential) or encoded vertices (edgebreaker)


class _Bytes:
    def __init__(self, data: bytes) -> None:
        self.data, self.pos = data, 0

    def take(self, n: int, what: str) -> bytes:
        if n > len(self.data) - self.pos:
            raise DracoHeaderError(
                f"the payload ends inside its header ({what} at byte {self.pos}, "
                f"{len(self.data)} bytes)"
            )
        out = self.data[self.pos : self.pos + n]
        self.pos += n
        return out

    def u8(self, what: str) -> int:
        return self.take(1, what)[0]

    def u32(self, what: str) -> int:
        return int(struct.unpack("<I", self.take(4, what))[0])

    def var(self, what: str) -> int:
        value = 0
        for i in range(5):
            b = self.u8(what)
            value |= (b & 0x7F) << (7 * i)
            if not b & 0x80:
                return value
        raise DracoHeaderError(f"{what} at byte {self.pos - 5} is a varint longer than 5 bytes")


def _skip_metadata(buf: _Bytes) -> None:
    """Step over the metadata section (DecodeMetadata), checking every length against bytes."""

    def element(depth: int) -> None:
        if depth > _MAX_DEPTH:
            raise DracoHeaderError(f"metadata nested deeper than {_MAX_DEPTH} levels")
        entries = buf.var("metadata num_entries")
        if entries > len(buf.data) - buf.pos:  # every entry takes two bytes at least
            raise DracoHeaderError(f"metadata declares {entries} entries in fewer bytes")
        for _ in range(entries):
            buf.take(buf.u8("metadata key_size"), "metadata key")
            buf.take(buf.u8("metadata value_size"), "metadata value")
        subs = buf.var("metadata num_sub_metadata")
        if subs > len(buf.data) - buf.pos:
            raise DracoHeaderError(f"metadata declares {subs} sub-metadata in fewer bytes")
        for _ in range(subs):
            buf.take(buf.u8("sub-metadata key_size"), "sub-metadata key")
            element(depth + 1)

    n = buf.var("num_att_metadata")
    if n > len(buf.data) - buf.pos:
        raise DracoHeaderError(f"metadata declares {n} attribute entries in fewer bytes")
    for _ in range(n):
        buf.var("att_metadata_id")
        element(1)
    element(1)


def parse_header(data: bytes) -> DracoHeader:
    """The version, method and declared counts of a Draco mesh payload.

    Raises
    ------
    DracoHeaderError
        Not a Draco bitstream, a kind or version this reader does not accept,
        or bytes that end inside the header.
    """
    buf = _Bytes(bytes(data))
    if buf.take(min(5, len(data)), "magic") != MAGIC:
        raise DracoHeaderError("not a Draco bitstream (no 'DRACO' magic)")
    major, minor = buf.u8("major_version"), buf.u8("minor_version")
    encoder_type, method = buf.u8("encoder_type"), buf.u8("encoder_method")
    flags = int(struct.unpack("<H", buf.take(2, "flags"))[0])
    if (major, minor) not in VERSIONS:
        raise DracoHeaderError(
            f"Draco bitstream version {major}.{minor} is not supported (2.0 to 2.2 are)"
        )
    if encoder_type != MESH:
        kind = "a point cloud" if encoder_type == 0 else f"encoder type {encoder_type}"
        raise DracoHeaderError(f"the payload is {kind}, not a triangular mesh")
    if method not in (SEQUENTIAL, EDGEBREAKER):
        raise DracoHeaderError(f"unknown Draco encoder method {method}")
    if flags & ~METADATA_FLAG:
        raise DracoHeaderError(f"unknown Draco header flags 0x{flags:04x}")
    if flags & METADATA_FLAG:
        _skip_metadata(buf)
    version = (major, minor)
    if method == SEQUENTIAL:
        read = buf.u32 if version < (2, 2) else buf.var
        faces = read("num_faces")
        points = read("num_points")
        return DracoHeader(version, "sequential", faces, points)
    kind = buf.u8("edgebreaker_decoder_type")
    if kind not in EDGEBREAKER_TYPES:
        raise DracoHeaderError(f"unknown edgebreaker decoder type {kind}")
    if version < (2, 2):  # varUI32 from 2.0 on, and versions before 2.0 are refused above
        buf.var("num_new_vertices")
    points = buf.var("num_encoded_vertices")
    faces = buf.var("num_faces")
    return DracoHeader(version, "edgebreaker", faces, points)
