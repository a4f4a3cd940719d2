"""The glTF document and its binary data, for :mod:`usdrig.io.gltf`.

:class:`_Document` loads a ``.gltf`` (JSON with external or data-URI buffers)
or ``.glb`` (the binary container: header, JSON chunk, BIN chunk), gives typed
access to the JSON with errors that name the location (``accessors[5]``), and
decodes buffers, buffer views and accessors with numpy (component type,
``normalized``, ``byteStride``, sparse substitution), checking every count,
length and offset against the bytes that exist. It knows nothing of nodes,
meshes or materials: the scene reader (:class:`usdrig.io.gltf._Reader`) builds
on it.
"""

from __future__ import annotations

import base64
import binascii
import json
import math
import os
import re
import struct
from pathlib import Path
from typing import Any
from urllib.parse import unquote, unquote_to_bytes

import numpy as np

from usdrig.core.paths import inside
from usdrig.errors import GltfError
from usdrig.io.options import DEFAULT_READ, ReadOptions, file_size_checked

_GLB_MAGIC = b"glTF"
_GLB_HEADER = 12
_CHUNK_HEADER = 8
_CHUNK_JSON = 0x4E4F534A
_CHUNK_BIN = 0x004E4942


_COMPONENT_DTYPES: dict[int, np.dtype] = {
    5120: np.dtype("i1"),
    5121: np.dtype("u1"),
    5122: np.dtype("<i2"),
    5123: np.dtype("<u2"),
    5125: np.dtype("<u4"),
    5126: np.dtype("<f4"),
}
# Matrix types never hold anything this reader needs, and their column padding
# for 1- and 2-byte components would need its own decoder, so they are refused.
_TYPE_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}
# glTF 2.0 section 3.11: normalized integers map c to max(c / (2^(b-1) - 1), -1)
# for signed and c / (2^b - 1) for unsigned b-bit components.
_NORMALIZE_DIVISOR = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}
_INDEX_TYPES = (5121, 5123, 5125)
# 2^24 elements: far beyond any sparse-only accessor in real files (the
# largest test model has 61k vertices), yet small enough to allocate.
_MAX_DATALESS_COUNT = 1 << 24
_MESHOPT = ("EXT_meshopt_compression", "KHR_meshopt_compression")
_MESHOPT_HINT = (
    "decompress it first, e.g. gltfpack -i in.glb -o out.glb -noq, "
    "or gltf-transform copy in.glb out.glb"
)

# "C:/x", "C:\\x": a drive letter, absolute on Windows; "\\\\host\\share": a UNC path.
_WINDOWS_ABSOLUTE = re.compile(r"^(?:[A-Za-z]:|[\\/]{2})")
_CONFINE_HINT = (
    "glTF URIs are relative to the asset: put the file in the model's folder, "
    "or allow its folder with --allow-path DIR (ReadOptions.allow_paths) if it is trusted"
)

_MISSING: Any = object()
_EXPECTED = {
    int: "a non-negative integer",
    str: "a string",
    dict: "a JSON object",
    list: "an array",
    bool: "a boolean",
}


def _finite_number(value: Any) -> bool:
    """Whether a JSON value is a finite number (not a bool, not beyond float range)."""
    if type(value) not in (int, float):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


class _Document:
    """State of one read: the document, its buffers and decoded accessors."""

    def __init__(self, path: Path, read: ReadOptions = DEFAULT_READ) -> None:
        self.path = path
        self.file = str(path)
        self.read_options = read
        self.doc: dict = {}
        self.glb_bin: memoryview | None = None
        self.format = "gltf"
        self.warnings: list[str] = []
        self._tables: dict[str, list[dict]] = {}
        self._buffers: dict[int, memoryview] = {}
        self._accessors: dict[int, np.ndarray] = {}
        self._finite_checked: set[int] = set()
        self._geometry: dict[tuple[int, int], tuple[np.ndarray, np.ndarray] | None] = {}

    # -- errors and typed JSON access ------------------------------------------------

    def error(self, what: str, where: str | None = None, hint: str | None = None) -> GltfError:
        return GltfError(what, file=self.file, where=where, hint=hint)

    def field(self, obj: dict, key: str, where: str, kind: type, default: Any = _MISSING) -> Any:
        """``obj[key]`` checked to be of JSON type ``kind`` (int means a non-negative int)."""
        if key not in obj:
            if default is _MISSING:
                raise self.error(f"required property {key!r} is missing", where)
            return default
        value = obj[key]
        if kind is int:
            # type() rather than isinstance(): JSON true is not an index.
            ok = type(value) is int and value >= 0
        else:
            ok = isinstance(value, kind)
        if not ok:
            expected = _EXPECTED[kind]
            raise self.error(f"{key} must be {expected}, got {json.dumps(value)[:40]}", where)
        return value

    def numbers(self, obj: dict, key: str, where: str, n: int, default: Any) -> np.ndarray:
        """(n,) float64 from an array of n finite numbers, or ``default``."""
        values = self.field(obj, key, where, list, None)
        if values is None:
            return np.asarray(default, dtype=np.float64)
        if len(values) != n or not all(_finite_number(v) for v in values):
            raise self.error(f"{key} must be an array of {n} finite numbers", where)
        return np.asarray(values, dtype=np.float64)

    def table(self, name: str) -> list[dict]:
        """A top-level array of objects (``accessors``, ``nodes``...), empty if absent."""
        if name not in self._tables:
            items = self.field(self.doc, name, name, list, [])
            for i, item in enumerate(items):
                if not isinstance(item, dict):
                    raise self.error("is not a JSON object", f"{name}[{i}]")
            self._tables[name] = items
        return self._tables[name]

    def index(self, obj: dict, key: str, where: str, table: str) -> int:
        """``obj[key]`` checked to be a valid index into the top-level array ``table``."""
        if key not in obj:
            raise self.error(f"required property {key!r} is missing", where)
        return self.index_value(obj[key], f"{where}.{key}", table)

    def index_value(self, i: Any, where: str, table: str) -> int:
        """``i`` checked to be a valid index into the top-level array ``table``."""
        if type(i) is not int or i < 0:
            raise self.error(f"must be an index into {table}, got {json.dumps(i)[:40]}", where)
        n = len(self.table(table))
        if i >= n:
            raise self.error(f"{table} index {i} out of range (the file has {n} {table})", where)
        return i

    def extensions(self, obj: dict, where: str) -> dict:
        return self.field(obj, "extensions", where, dict, {})

    # -- pass 1: document ------------------------------------------------------------

    def local_file(self, uri: str, where: str, what: str) -> Path:
        """The file a relative URI names, refused when it resolves outside the allowed folders.

        The URI is percent-decoded and resolved against the model's folder,
        symlinks followed; it must land inside that folder or inside one of
        ``ReadOptions.allow_paths``. Absolute paths are refused unless they
        land inside an allowed folder: they are not references relative to
        the asset. The check comes before anything is read or even stat'ed.
        """
        rel = unquote(uri)
        allowed = self.read_options.allow_paths
        if os.path.isabs(rel) or _WINDOWS_ABSOLUTE.match(rel):
            file = Path(rel)
            if not (allowed and inside(file, allowed)):
                raise self.error(f"{what} uri {uri!r} is an absolute path", where, _CONFINE_HINT)
            return file
        file = self.path.parent / rel
        if not inside(file, [self.path.parent, *allowed]):
            raise self.error(
                f"{what} uri {uri!r} points outside the model's folder", where, _CONFINE_HINT
            )
        return file

    def load_document(self) -> None:
        file_size_checked(self.path, self.read_options)
        try:
            raw = self.path.read_bytes()
        except FileNotFoundError:
            raise self.error("file not found", hint="check the path") from None
        except OSError as e:
            raise self.error(f"cannot read the file ({e.strerror or e})") from None
        if raw[:4] == _GLB_MAGIC:
            self.format = "glb"
            text, where = self.split_glb(raw), "JSON chunk"
        elif self.path.suffix.lower() == ".glb":
            raise self.error(
                f"bad GLB magic {raw[:4]!r}, expected b'glTF'",
                hint="the file is not a GLB; check that it is not truncated or another format",
            )
        else:
            text, where = raw, None
        try:
            self.doc = json.loads(text.decode("utf-8-sig"))
        except UnicodeDecodeError as e:
            raise self.error(f"JSON is not UTF-8 (byte {e.start})", where) from None
        except RecursionError:
            raise self.error("JSON nested too deeply", where) from None
        except json.JSONDecodeError as e:
            at = f"line {e.lineno} column {e.colno}"
            raise self.error(
                f"broken JSON: {e.msg}",
                f"{where} {at}" if where else at,
                hint="the file is truncated or hand-edited; re-export it",
            ) from None
        if not isinstance(self.doc, dict):
            raise self.error("the JSON top level is not an object", where)
        asset = self.field(self.doc, "asset", "asset", dict)
        version = self.field(asset, "version", "asset", str)
        if version.split(".")[0] != "2":
            raise self.error(
                f"glTF version {version} is not supported, only 2.x",
                "asset.version",
                hint="convert the file to glTF 2.0 (e.g. with gltf-pipeline or Blender)",
            )
        min_version = self.field(asset, "minVersion", "asset", str, "2.0")
        if min_version not in ("2", "2.0"):
            raise self.error(
                f"the file needs a glTF {min_version} reader, this one reads 2.0",
                "asset.minVersion",
            )

    def split_glb(self, raw: bytes) -> bytes:
        """Return the JSON chunk of a GLB container and keep its BIN chunk."""
        size = len(raw)
        if size < _GLB_HEADER:
            raise self.error(f"truncated GLB: {size} bytes, the header alone needs 12")
        _, version, length = struct.unpack_from("<4sII", raw)
        if version != 2:
            raise self.error(
                f"GLB container version {version} is not supported, only 2",
                hint="convert the file to glTF 2.0 (e.g. with gltf-pipeline or Blender)",
            )
        if length > size:
            raise self.error(
                f"truncated GLB: header declares {length} bytes, the file has {size}",
                hint="the download or copy was cut short; fetch the file again",
            )
        if length < size:
            self.warnings.append(f"GLB: {size - length} bytes after the declared end ignored")
        json_chunk: bytes | None = None
        offset, n_chunk = _GLB_HEADER, 0
        # Every pass consumes at least the 8-byte chunk header, so this ends.
        while offset < length:
            where = f"GLB chunk {n_chunk} at byte {offset}"
            if offset + _CHUNK_HEADER > length:
                raise self.error("truncated GLB: chunk header cut off", where)
            chunk_len, chunk_type = struct.unpack_from("<II", raw, offset)
            start = offset + _CHUNK_HEADER
            if start + chunk_len > length:
                raise self.error(
                    f"truncated GLB: chunk declares {chunk_len} bytes, "
                    f"only {length - start} remain",
                    where,
                )
            if n_chunk == 0 and chunk_type != _CHUNK_JSON:
                raise self.error("the first GLB chunk is not JSON", where)
            if n_chunk == 0:
                json_chunk = raw[start : start + chunk_len]
            elif n_chunk == 1 and chunk_type == _CHUNK_BIN:
                self.glb_bin = memoryview(raw)[start : start + chunk_len]
            # Chunks of other types are to be ignored (glTF 2.0 section 4.4.3.3).
            offset, n_chunk = start + chunk_len, n_chunk + 1
        if json_chunk is None:
            raise self.error("GLB has no JSON chunk")
        return json_chunk

    # -- buffers and accessors -------------------------------------------------------

    def buffer(self, i: int) -> memoryview:
        if i in self._buffers:
            return self._buffers[i]
        where = f"buffers[{i}]"
        buf = self.table("buffers")[i]
        length = self.field(buf, "byteLength", where, int)
        uri = self.field(buf, "uri", where, str, None)
        if uri is None:
            if i != 0 or self.glb_bin is None:
                raise self.error("buffer has no uri and there is no GLB binary chunk", where)
            data: bytes | memoryview = self.glb_bin
        elif uri.startswith("data:"):
            head, comma, payload = uri.partition(",")
            if not comma:
                raise self.error("malformed data URI (no comma)", f"{where}.uri")
            try:
                if head.endswith(";base64"):
                    data = base64.b64decode(payload, validate=True)
                else:
                    data = unquote_to_bytes(payload)
            except (binascii.Error, ValueError):
                raise self.error("data URI is not valid base64", f"{where}.uri") from None
        elif "://" in uri:
            raise self.error(
                f"remote buffer {uri!r} is not fetched",
                f"{where}.uri",
                hint="download it and refer to it by a relative path",
            )
        else:
            file = file_size_checked(
                self.local_file(uri, f"{where}.uri", "buffer"), self.read_options, where
            )
            try:
                data = file.read_bytes()
            except FileNotFoundError:
                raise self.error(
                    f"buffer file {uri!r} not found next to the glTF file",
                    f"{where}.uri",
                    hint="put the .bin file next to the .gltf, or use a .glb",
                ) from None
            except OSError as e:
                raise self.error(
                    f"cannot read buffer file {uri!r} ({e.strerror or e})", f"{where}.uri"
                ) from None
        if len(data) < length:
            raise self.error(
                f"buffer holds {len(data)} bytes but byteLength declares {length}",
                where,
                hint="the file is truncated; fetch or export it again",
            )
        view = memoryview(data)[:length]
        self._buffers[i] = view
        return view

    def buffer_view(self, i: int) -> tuple[memoryview, int | None]:
        """Bytes of ``bufferViews[i]`` and its byteStride (None if tightly packed)."""
        where = f"bufferViews[{i}]"
        bv = self.table("bufferViews")[i]
        for name in _MESHOPT:
            if name in self.extensions(bv, where):
                raise self.error(
                    f"{name} is not supported (meshopt-compressed buffer view)",
                    where,
                    hint=_MESHOPT_HINT,
                )
        b = self.index(bv, "buffer", where, "buffers")
        offset = self.field(bv, "byteOffset", where, int, 0)
        length = self.field(bv, "byteLength", where, int)
        stride = self.field(bv, "byteStride", where, int, None)
        if stride == 0:
            raise self.error("byteStride must be at least 4", where)
        data = self.buffer(b)
        if offset + length > len(data):
            raise self.error(
                f"bytes {offset}..{offset + length} are outside buffers[{b}] ({len(data)} bytes)",
                where,
            )
        return data[offset : offset + length], stride

    def block(
        self,
        bv: int,
        offset: int,
        count: int,
        dtype: np.dtype,
        width: int,
        stride: int | None,
        where: str,
    ) -> np.ndarray:
        """(count, width) elements read from a buffer view, range-checked."""
        data, view_stride = self.buffer_view(bv)
        elem = dtype.itemsize * width
        step = stride or view_stride or elem
        if step < elem:
            raise self.error(
                f"bufferViews[{bv}].byteStride {step} is smaller than one element ({elem} bytes)",
                where,
            )
        end = offset + step * (count - 1) + elem if count else offset
        if end > len(data):
            raise self.error(
                f"needs bytes {offset}..{end} of bufferViews[{bv}], which has {len(data)} bytes",
                where,
            )
        arr = np.ndarray(
            (count, width), dtype=dtype, buffer=data, offset=offset, strides=(step, dtype.itemsize)
        )
        return arr.astype(dtype.newbyteorder("="), copy=True)

    def accessor(self, i: int) -> np.ndarray:
        """(count, width) values of ``accessors[i]``; float64 where normalized."""
        if i in self._accessors:
            return self._accessors[i]
        where = f"accessors[{i}]"
        acc = self.table("accessors")[i]
        ctype = self.field(acc, "componentType", where, int)
        if ctype not in _COMPONENT_DTYPES:
            raise self.error(f"unknown componentType {ctype}", where)
        kind = self.field(acc, "type", where, str)
        if kind not in _TYPE_WIDTH:
            raise self.error(f"type {kind!r} cannot hold geometry (expected SCALAR or VECn)", where)
        count = self.field(acc, "count", where, int)
        normalized = self.field(acc, "normalized", where, bool, False)
        dtype, width = _COMPONENT_DTYPES[ctype], _TYPE_WIDTH[kind]
        if "bufferView" in acc:
            bv = self.index(acc, "bufferView", where, "bufferViews")
            offset = self.field(acc, "byteOffset", where, int, 0)
            values = self.block(bv, offset, count, dtype, width, None, where)
        else:
            # An accessor without a bufferView is all zeros (section 3.6.2.3),
            # which costs memory but no file bytes: cap it so that a corrupt
            # count cannot exhaust memory.
            if count > _MAX_DATALESS_COUNT:
                raise self.error(
                    f"count {count} without a bufferView exceeds {_MAX_DATALESS_COUNT}", where
                )
            values = np.zeros((count, width), dtype=dtype)
        if "sparse" in acc:
            values = self.apply_sparse(acc, values, dtype, width, where)
        if normalized:
            if ctype not in _NORMALIZE_DIVISOR:
                raise self.error("normalized is only allowed for 8- and 16-bit integers", where)
            values = np.maximum(values / _NORMALIZE_DIVISOR[ctype], -1.0)
        self._accessors[i] = values
        return values

    def apply_sparse(
        self, acc: dict, values: np.ndarray, dtype: np.dtype, width: int, where: str
    ) -> np.ndarray:
        sw = f"{where}.sparse"
        sparse = self.field(acc, "sparse", where, dict)
        n = self.field(sparse, "count", sw, int)
        if n > values.shape[0]:
            raise self.error(f"count {n} exceeds the accessor count {values.shape[0]}", sw)
        iw, vw = f"{sw}.indices", f"{sw}.values"
        ind = self.field(sparse, "indices", sw, dict)
        val = self.field(sparse, "values", sw, dict)
        ictype = self.field(ind, "componentType", iw, int)
        if ictype not in _INDEX_TYPES:
            raise self.error(f"componentType {ictype} is not an unsigned integer type", iw)
        idx = self.block(
            self.index(ind, "bufferView", iw, "bufferViews"),
            self.field(ind, "byteOffset", iw, int, 0),
            n,
            _COMPONENT_DTYPES[ictype],
            1,
            _COMPONENT_DTYPES[ictype].itemsize,
            iw,
        )[:, 0].astype(np.int64)
        if n and idx.max() >= values.shape[0]:
            raise self.error(
                f"index {idx.max()} out of range of the accessor count {values.shape[0]}", iw
            )
        subst = self.block(
            self.index(val, "bufferView", vw, "bufferViews"),
            self.field(val, "byteOffset", vw, int, 0),
            n,
            dtype,
            width,
            dtype.itemsize * width,
            vw,
        )
        values = values.copy()
        values[idx] = subst
        return values
