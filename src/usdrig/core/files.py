"""Writing files atomically: a temporary file beside the target, renamed over it.

A failure leaves no partial file and leaves an existing output untouched;
every error is one line (:class:`~usdrig.errors.OutputPathError`, exit 2).
Every writer of usdrig goes through :func:`replacing` (the USD stages and
packages of :mod:`usdrig.usd.stage`, images, mapping files, reports, the demo's
inputs).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from usdrig.errors import OutputError, OutputPathError

__all__ = [
    "remove_quietly",
    "replacing",
    "temp_beside",
    "write_bytes_atomic",
    "write_failed",
    "write_text_atomic",
]


def temp_beside(target: Path) -> str:
    """A new empty temporary file in *target*'s folder (for an atomic rename over *target*).

    A folder that cannot be written is an :class:`~usdrig.errors.OutputPathError`
    (exit 2): nothing was written and an existing *target* is untouched.
    """
    folder = target.parent if str(target.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=target.suffix, dir=folder)
    except OSError as exc:
        raise OutputPathError(
            f"cannot write in the output folder ({exc.strerror or exc})",
            file=target,
            hint="write to a folder you may write to",
        ) from None
    os.close(fd)
    return tmp


@contextmanager
def replacing(
    target: Path,
    *,
    mode: int = 0o644,
    catch: type[Exception] | tuple[type[Exception], ...] = Exception,
) -> Iterator[str]:
    """A temporary file beside *target* for the ``with`` body to write; then renamed over it.

    After the body the file gets *mode* (``mkstemp`` made it private) and
    replaces *target* in one rename. If anything fails the temporary file is
    removed and *target* is untouched: an :class:`~usdrig.errors.OutputError`
    passes through, an error of a *catch* type (an Sdf/Tf or OS error
    mid-write) becomes :func:`write_failed`'s one line, anything else
    (an interrupt) is raised as it is.
    """
    tmp = temp_beside(target)
    try:
        yield tmp
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except OutputError:
        remove_quietly(tmp)
        raise
    except catch as exc:
        remove_quietly(tmp)
        raise write_failed(target, exc) from None
    except BaseException:
        remove_quietly(tmp)
        raise


def write_failed(target: Path, exc: BaseException | str) -> OutputPathError:
    """The one-line error of a write that failed midway (full disk, quota, I/O error)."""
    what = exc if isinstance(exc, str) else (getattr(exc, "strerror", None) or str(exc))
    what = " ".join(str(what).split())
    return OutputPathError(
        f"writing failed: {what}",
        file=target,
        hint="check the free disk space and quota; an existing file there is unchanged",
    )


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write *data* to *path* through a temporary file in the same folder."""
    target = Path(path)
    with replacing(target, catch=OSError) as tmp, open(tmp, "wb") as fh:
        fh.write(data)
    return target


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write *text* (UTF-8) to *path* through a temporary file in the same folder."""
    target = Path(path)
    with (
        replacing(target, catch=OSError) as tmp,
        open(tmp, "w", encoding="utf-8", newline="\n") as fh,
    ):
        fh.write(text)
    return target


def remove_quietly(path: str) -> None:
    """Remove *path* if it is there (a temporary file on the way out of a failure)."""
    try:
        os.unlink(path)
    except OSError:
        pass
