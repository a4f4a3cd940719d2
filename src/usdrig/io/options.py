"""What a read may touch and how big it may be: confinement and limits, for files from anyone.

usdrig runs in pipelines and services that take files from anyone, so every
reader takes a :class:`ReadOptions`:

* **Confinement.** A glTF file's buffer and image URIs are references
  relative to the asset (glTF 2.0 section 3.3.4, RFC 3986): they are read
  only when they resolve, symlinks followed, inside the model's folder.
  An absolute path, a path that leaves the folder with ``..``, or a symlink
  out of it is refused, unless it lands inside a folder of ``allow_paths``
  (``--allow-path DIR``). A USD stage's references may legitimately point
  elsewhere, so they are free by default; with ``confine`` (``--confine
  DIR``) every layer the stage composes must resolve inside one of those
  folders, checked before the layer is read (:mod:`usdrig.io.usd_confine`).
* **Limits.** A crafted file can declare sizes it does not have; every count
  and offset is checked against the bytes that exist, and the totals that
  cost memory and time are capped: the input file's size, the triangles of a
  model, the joints and frames of a clip. A file over a limit is one line,
  exit 2, naming the option that raises it.

The defaults are far above every real file usdrig is tested with (in the
shared test data on 2026-12-17: the largest file 3.7 MB, the most triangles
121k, the most joints 60, the longest clip 4511 frames), and low enough that
one read cannot exhaust a service's memory.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from usdrig.errors import InputError

__all__ = ["DEFAULT_READ", "ReadOptions", "file_size_checked"]

_MB = 1 << 20


@dataclass(frozen=True)
class ReadOptions:
    """Confinement and size limits of one read (see the module docstring)."""

    allow_paths: tuple[str, ...] = ()  # folders glTF URIs may reach besides the model's own
    confine: tuple[str, ...] = ()  # folders every layer of a USD stage must lie in; () = free
    max_file_mb: float = 1024.0  # one input file (model, buffer, layer, clip), megabytes
    max_triangles: int = 20_000_000  # a model's triangles, after triangulation and instancing
    max_joints: int = 10_000  # a clip's joints
    max_frames: int = 1_000_000  # a clip's frames
    # Read materials, textures, UV sets and vertex colours (usdrig.io.look);
    # False reads the geometry alone, as before the look was carried.
    look: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "allow_paths", tuple(os.fspath(p) for p in self.allow_paths))
        object.__setattr__(self, "confine", tuple(os.fspath(p) for p in self.confine))
        for name in ("max_file_mb", "max_triangles", "max_joints", "max_frames"):
            value = getattr(self, name)
            if not (value > 0):
                raise ValueError(f"{name} must be positive, got {value!r}")

    def over(
        self,
        what: str,
        value: int,
        limit: str,
        *,
        file: str | os.PathLike[str] | None,
        where: str | None = None,
    ) -> None:
        """Raise an InputError when *value* exceeds the limit named *limit* (a field).

        *what* is the plural noun: ``"triangles"`` gives "30000000 triangles,
        over the limit of 20000000".
        """
        cap = getattr(self, limit)
        if value > cap:
            option = "--" + limit.replace("_", "-")
            raise InputError(
                f"{value} {what}, over the limit of {cap}",
                file=file,
                where=where,
                hint=f"raise it with {option} N (ReadOptions.{limit}) if the file is trusted",
            )


DEFAULT_READ = ReadOptions()


def file_size_checked(
    path: str | os.PathLike[str], read: ReadOptions, where: str | None = None
) -> Path:
    """*path*, after checking its size against ``read.max_file_mb`` (a missing file passes)."""
    p = Path(path)
    try:
        size = p.stat().st_size
    except OSError:
        return p  # the reader reports a missing file in its own words
    if size > read.max_file_mb * _MB:
        raise InputError(
            f"the file has {size / _MB:.1f} MB, over the limit of {read.max_file_mb:g} MB",
            file=p,
            where=where,
            hint="raise it with --max-file-mb N (ReadOptions.max_file_mb) if the file is trusted",
        )
    return p
