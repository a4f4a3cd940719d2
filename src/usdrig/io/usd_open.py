"""Opening a USD input for :mod:`usdrig.io.usd`: a path or an open stage, its format,
and USD's diagnostics turned into one-line errors and warnings.

USD reports problems through Tf (errors raised as ``Tf.ErrorException``, and
warnings and status messages printed by its diagnostic delegate); the readers
trap them so that a bad file is one line naming the file, where and what.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from pxr import Sdf, Tf, Usd

from usdrig.errors import UsdInputError, exception_text
from usdrig.io.usd_confine import confined_layers, refuse_unconfined_layers

USD_EXTENSIONS = (".usd", ".usda", ".usdc", ".usdz")
_DEFAULT = Usd.TimeCode.Default()  # every reader reads authored values at the default time


# --------------------------------------------------------------------------
# 1. Open


def _open(
    source: str | os.PathLike[str] | Usd.Stage,
    warnings: list[str],
    confine: Sequence[str] = (),
) -> tuple:
    if isinstance(source, Usd.Stage):
        if confine:
            refuse_unconfined_layers(source, source.GetRootLayer().identifier, confine)
        layer = source.GetRootLayer()
        loadable = {str(p) for p in source.FindLoadable()}
        loaded = {str(p) for p in source.GetLoadSet()}
        unloaded = sorted(loadable - loaded)
        if unloaded:
            warnings.append(
                f"{len(unloaded)} payloads of the given stage are not loaded and were not read "
                f"(first: <{unloaded[0]}>); load them (stage.Load()) or pass the file path"
            )
        return source, layer.identifier, _format_of(layer)

    path = Path(os.fspath(source))
    if not path.exists():
        raise UsdInputError("file not found", file=path, hint="check the path")
    if path.is_dir():
        raise UsdInputError("is a folder, not a USD file", file=path, hint="give a file path")
    if path.suffix.lower() not in USD_EXTENSIONS:
        raise UsdInputError(
            f"not a USD file extension {path.suffix or '(none)'!r}",
            file=path,
            hint=f"give a {', '.join(USD_EXTENSIONS)} file",
        )
    # With confine, every layer is checked, then opened, before the stage composes them.
    held = confined_layers(path, confine) if confine else []
    try:
        stage = Usd.Stage.Open(str(path), Usd.Stage.LoadAll)
    except Exception as exc:  # pxr raises Tf.ErrorException; nothing from it may escape raw
        raise usd_failed(exc, str(path), "open") from None
    if stage is None:
        raise UsdInputError("USD cannot open it", file=path, hint="check it is a USD file")
    if confine:
        refuse_unconfined_layers(stage, str(path), confine)
    del held  # the stage holds the layers it uses
    return stage, str(path), path.suffix.lower()[1:]


def _format_of(layer: Sdf.Layer) -> str:
    ext = Path(layer.realPath).suffix.lower() if layer.realPath else ""
    if ext in USD_EXTENSIONS:
        return ext[1:]
    # Anonymous (in-memory) layers have no path; their file format says what they are.
    return layer.GetFileFormat().primaryFileExtension


_PXR_NAMESPACE = re.compile(r"pxrInternal_v\w*?__pxrReserved__::")
_POINTER = re.compile(r"\s*<0x[0-9a-fA-F]+>")
_INSTANTIATING = re.compile(r"\s*\(instantiating stage on stage @[^@]*@\s*\)")
_TF_ERROR = re.compile(
    r"Error in '[^']*' at line \d+ in file [^:]* : '(.*?)'\s*(?=Error in '|\Z)", re.S
)
_FILE_LINE = re.compile(r"^(?P<path>.*?):(?P<line>\d+):(?P<col>\d+):\s*")


def _clean(text: str) -> str:
    """One line, without pxr's versioned namespace or memory addresses (not deterministic)."""
    text = _PXR_NAMESPACE.sub("", text)
    text = _POINTER.sub("", text)
    text = _INSTANTIATING.sub("", text)
    return " ".join(text.split())


def usd_failed(exc: Exception, file: str, doing: str) -> UsdInputError:
    """The one-line error of a Tf.ErrorException met while USD *doing* ("open", "read") *file*."""
    where, what = _summarise_tf_error(exc)
    return UsdInputError(
        f"USD cannot {doing} it: {what}",
        file=file,
        where=where,
        hint="fix the file; usdcat or usdview show USD's full diagnostics",
    )


def _summarise_tf_error(exc: Exception) -> tuple[str | None, str]:
    """(where, what) from a Tf.ErrorException: its first, most specific, message."""
    raw = exception_text(exc)
    messages = [m.strip() for m in _TF_ERROR.findall(raw) if m.strip()]
    first = messages[0] if messages else (raw.strip() or type(exc).__name__)
    where = None
    m = _FILE_LINE.match(first)
    if m:
        where = f"line {m['line']}"
        first = first[m.end() :]
    return where, _clean(first)


@contextmanager
def trapped_diagnostics(out: list[str]) -> Iterator[None]:
    """Collect into ``out`` the warnings and errors USD would print on stderr."""
    trap_type = getattr(Tf, "DiagnosticTrap", None)
    if trap_type is None:  # older usd-core: USD prints them itself
        yield
        return
    with trap_type() as trap:
        try:
            yield
        finally:
            for diag in [*trap.GetErrors(), *trap.GetWarnings()]:
                # UsdStage::_ReportErrors repeats the composition errors, which
                # _composition_warnings reports from the stage itself.
                if diag.sourceFunction.endswith("_ReportErrors"):
                    continue
                text = f"USD: {_clean(diag.commentary)}"
                if text not in out:
                    out.append(text)
            trap.Clear()
