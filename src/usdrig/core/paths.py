"""Path safety shared by every command: outputs never overwrite inputs, reads stay in folders.

Plain functions over paths (no ``pxr``), so that the readers (``io``), the
writers (``usd``), the validator (``checks``) and the front (``api``,
``cli``) all apply the same rules:

* :func:`refuse_output_over_inputs` is called by every command that writes,
  before any work, with every file the command reads: an output that names
  an input by any path (relative, ``./``, ``..``, a symlink or a hard link to
  it) is refused, because the atomic rename that saves the output would
  replace the input and lose it. A command that writes several files (the
  main job with ``--mapping-out``, ``demo``) passes them as ``outputs`` too,
  so that no output replaces another.
* :func:`inside` says whether a path resolves (symlinks followed) inside one
  of a set of folders: the glTF reader confines buffer and image URIs to the
  asset's folder with it, and ``--confine`` confines a USD stage's layers.

See ``docs/reliability.md`` for what is promised and how it is tested.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from usdrig.errors import OutputPathError

__all__ = ["inside", "refuse_output_over_inputs", "same_file"]

PathLike = str | os.PathLike[str]


def same_file(a: PathLike, b: PathLike) -> bool:
    """Whether *a* and *b* name the same file: same inode when both exist, else same real path.

    Hard links and symlinks to one file are the same file; so are ``x``,
    ``./x`` and ``d/../x``.
    """
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet)
        return os.path.realpath(a) == os.path.realpath(b)


def refuse_output_over_inputs(
    output: PathLike,
    inputs: Iterable[PathLike | None],
    *,
    outputs: Iterable[PathLike | None] = (),
    hint: str = "write to another file name; usdrig never overwrites its inputs",
) -> Path:
    """Raise :class:`~usdrig.errors.OutputPathError` (exit 2) when *output* names an input.

    Parameters
    ----------
    output : path-like
        The file a command is about to write.
    inputs : iterable of path-like or None
        Every file the command reads (None entries are skipped).
    outputs : iterable of path-like or None
        The command's other outputs: *output* may not name one of them either.
    hint : str
        What to do instead (``check --fix`` points at ``--in-place``).

    Returns
    -------
    Path
        *output*, as a Path.
    """
    out = Path(output)
    for src in inputs:
        if src is not None and same_file(out, src):
            how = "" if os.fspath(src) == os.fspath(out) else f" ({os.fspath(src)})"
            raise OutputPathError(
                f"the output is an input file{how}; writing it would replace the input",
                file=out,
                hint=hint,
            )
    for other in outputs:
        if other is not None and same_file(out, other):
            raise OutputPathError(
                f"the output is also another output of the same command ({os.fspath(other)})",
                file=out,
                hint="give each output its own file name",
            )
    return out


def inside(path: PathLike, folders: Iterable[PathLike]) -> bool:
    """Whether *path* resolves, symlinks followed, to a place inside one of *folders*.

    A folder is inside itself. ``..`` components and symlinks are resolved
    before the comparison, so ``dir/link`` where ``link`` points outside
    ``dir`` is outside.
    """
    real = os.path.realpath(path)
    for folder in folders:
        base = os.path.realpath(folder)
        try:
            if os.path.commonpath([real, base]) == base:
                return True
        except ValueError:  # different drives on Windows
            continue
    return False
