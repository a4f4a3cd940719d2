"""One exception family for everything usdrig reports to a user.

Every message names the file, where in it (BVH line, glTF mesh/primitive or
accessor, USD prim path), what is wrong and what to do, so that the CLI can
print it as one line and exit non-zero without a traceback.
"""

from __future__ import annotations

from os import PathLike


class UsdrigError(Exception):
    """Base class of every error usdrig raises on purpose.

    Parameters
    ----------
    what : str
        What is wrong, as a short sentence without a final full stop.
    file : path-like, optional
        The file the problem is in.
    where : str, optional
        Where in the file: ``"line 12"``, ``"meshes[3].primitives[0]"``,
        ``"</Root/Body>"``.
    hint : str, optional
        What the user can do about it.
    """

    exit_code = 1

    def __init__(
        self,
        what: str,
        *,
        file: str | PathLike[str] | None = None,
        where: str | None = None,
        hint: str | None = None,
    ) -> None:
        self.what = what
        self.file = None if file is None else str(file)
        self.where = where
        self.hint = hint
        super().__init__(self.one_line())

    def one_line(self) -> str:
        head = ": ".join(p for p in (self.file, self.where) if p)
        text = f"{head}: {self.what}" if head else self.what
        if self.hint:
            text = f"{text}; {self.hint}"
        return text


def exception_text(exc: BaseException) -> str:
    """``str(exc)``, or as much of it as can be told, when its text is not valid UTF-8.

    ``pxr``'s ``Tf.ErrorException`` decodes USD's messages as UTF-8 when it is
    printed, and a message that quotes a corrupt file's bytes raises
    ``UnicodeDecodeError`` instead (found by fuzzing crate files).
    """
    try:
        return str(exc)
    except UnicodeDecodeError:
        parts = []
        for arg in getattr(exc, "args", ()):
            try:
                parts.append(str(arg))
            except UnicodeDecodeError:
                parts.append("(a message quoting bytes that are not UTF-8)")
        return "; ".join(parts) or type(exc).__name__


class InputError(UsdrigError):
    """The input cannot be read: missing, unknown format, malformed or unsupported."""

    exit_code = 2


class BvhError(InputError):
    """A BVH file is malformed."""


class GltfError(InputError):
    """A glTF or GLB file is malformed or uses an unsupported feature."""


class UsdInputError(InputError):
    """A USD stage cannot be opened or holds no usable geometry."""


class OutputError(UsdrigError):
    """An output file cannot be written."""

    exit_code = 1


class OutputPathError(OutputError, InputError):
    """The output cannot be written where it was asked for, for a reason the user can fix.

    A wrong extension, a folder that does not exist or cannot be written, a
    name that is one of the inputs, a full disk: bad input (exit 2), and
    still an :class:`OutputError` for callers that catch that. A stage that
    fails validation is an :class:`OutputError` of its own (exit 1): usdrig's
    fault, not the user's.
    """

    exit_code = 2
