"""Stage hygiene: every stage usdrig writes is created and saved one way.

A stage gets its up axis, metres per unit, default prim, time-code metadata and a
``creator`` entry in ``customLayerData`` (the convention of NVIDIA's
usd-exchange). It is saved atomically (:func:`usdrig.core.files.replacing`):
exported to a temporary file beside the target, then renamed over it, so a
failure leaves no partial file and leaves an existing output untouched.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pxr import Sdf, Usd, UsdGeom

from usdrig.core.files import (
    remove_quietly,
    replacing,
    temp_beside,
    write_bytes_atomic,
    write_failed,
)
from usdrig.core.version import __version__
from usdrig.errors import OutputError, OutputPathError

USD_EXTENSIONS = (".usda", ".usdc", ".usd", ".usdz")
GLTF_EXTENSIONS = (".glb", ".gltf")  # written by usdrig.usd.to_gltf


@dataclass(frozen=True)
class StageSettings:
    """Stage-level metadata authored on every stage usdrig writes."""

    up_axis: str = "Y"  # "Y" or "Z"
    meters_per_unit: float = 1.0
    time_codes_per_second: float | None = None  # None: static stage, no time metadata
    start_time_code: float | None = None
    end_time_code: float | None = None
    comment: str = ""


def check_output_path(path: str | os.PathLike[str], *, gltf: bool = False) -> Path:
    """Validate an output path's extension and folder before any work is done.

    *gltf* also allows ``.glb`` and ``.gltf`` (the commands that write a rig
    can write it as glTF; a bare motion or a repaired stage cannot).
    Every failure is an :class:`~usdrig.errors.OutputPathError` (bad input, exit 2).
    """
    p = Path(path)
    allowed = USD_EXTENSIONS + (GLTF_EXTENSIONS if gltf else ())
    if p.suffix.lower() not in allowed:
        hint = "use .usda (text), .usdc or .usd (binary), or .usdz (package with textures)"
        if gltf:
            hint += ", or .glb / .gltf (glTF 2.0)"
        raise OutputPathError(
            f"unknown output extension {p.suffix or '(none)'!r}", file=p, hint=hint
        )
    if p.is_dir():
        raise OutputPathError("is a folder, not a file name", file=p, hint="give a file name")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise OutputPathError("output folder does not exist", file=p, hint=f"create {parent} first")
    return p


def create_stage(settings: StageSettings, default_prim: str) -> Usd.Stage:
    """An in-memory stage with usdrig's stage metadata; the caller defines *default_prim*.

    The root layer is anonymous; :func:`save_stage` exports it to its target.
    """
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if settings.up_axis == "Y" else UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, float(settings.meters_per_unit))
    layer = stage.GetRootLayer()
    if settings.time_codes_per_second is not None:
        stage.SetTimeCodesPerSecond(float(settings.time_codes_per_second))
        stage.SetFramesPerSecond(float(settings.time_codes_per_second))
        stage.SetStartTimeCode(float(settings.start_time_code or 0.0))
        stage.SetEndTimeCode(float(settings.end_time_code or 0.0))
    layer.customLayerData = {"creator": f"usdrig {__version__}"}
    if settings.comment:
        layer.comment = settings.comment
    layer.defaultPrim = default_prim
    return stage


def texture_folder(path: str | os.PathLike[str]) -> str:
    """The folder, relative to an output stage, that its textures are written to."""
    return f"{Path(path).stem}_textures"


def save_stage(
    stage: Usd.Stage, path: str | os.PathLike[str], files: dict[str, bytes] | None = None
) -> Path:
    """Export *stage*'s root layer to *path* atomically; return the path.

    The format follows the extension (``.usda`` text; ``.usdc`` and ``.usd``
    binary crate; ``.usdz`` a package). The temporary file keeps the extension
    so that Sdf picks the same file format, and sits in the target folder so
    the rename is atomic.

    *files* are ``{path relative to the stage: bytes}`` the stage refers to
    (its textures): written next to the target, each atomically and before the
    stage, or into the ``.usdz`` package after the stage's crate layer.
    """
    target = check_output_path(path)
    if target.suffix.lower() == ".usdz":
        return _save_usdz(stage, target, files or {})
    save_files(target, files or {}, lambda: _export_layer(stage, target))
    return target


def save_files(target: Path, files: dict[str, bytes], write_main: Callable[[], object]) -> None:
    """Write *files* (``{path relative to target's folder: bytes}``) then call *write_main*.

    Each file is written atomically, and only where its bytes differ. If a
    later write fails, files that did not exist before are removed again and
    files that were replaced get their previous bytes back (from a copy made
    beside them first), so a failure leaves the folder as it was: an earlier
    output and the files it refers to still belong together. *write_main*
    writes *target* itself, last, so that a reader of *target* never sees it
    before the files it refers to.
    """
    created: list[Path] = []  # removed again if the main file cannot be written
    backups: list[tuple[Path, str]] = []  # (file, copy of its previous bytes)
    try:
        for rel, data in sorted(files.items()):
            file = target.parent / rel
            try:
                file.parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise write_failed(file, exc) from None
            if file.is_file() and file.read_bytes() == data:
                continue
            if file.exists():
                backup = temp_beside(file)
                backups.append((file, backup))
                try:
                    shutil.copyfile(file, backup)
                except OSError as exc:
                    raise write_failed(file, exc) from None
            else:
                created.append(file)
            write_bytes_atomic(file, data)
        write_main()
    except BaseException:
        for file in created:
            remove_quietly(str(file))
        for file, backup in backups:
            try:
                os.replace(backup, file)
            except OSError:
                remove_quietly(backup)
        raise
    for _file, backup in backups:
        remove_quietly(backup)


def _export_layer(stage: Usd.Stage, target: Path) -> None:
    with replacing(target) as tmp:
        # Only the generic .usd format takes a "format" argument (text or crate).
        args = {"format": "usdc"} if target.suffix.lower() == ".usd" else {}
        layer = stage.GetRootLayer()
        if target.suffix.lower() != ".usda":
            layer = canonical_layer(layer)
        if not layer.Export(tmp, args=args):
            raise write_failed(target, "USD could not write the file")


def _save_usdz(stage: Usd.Stage, target: Path, files: dict[str, bytes]) -> Path:
    """Package the stage (as crate, first entry) and *files* into *target* atomically.

    ``Sdf.ZipFileWriter`` stores the files uncompressed and 64-byte aligned,
    as the usdz specification asks, with each file's modification time: every
    file is dated ``_PACKAGE_TIME`` first, so the same stage and files give the
    same bytes.
    """
    # The temporary package first: an unwritable folder is then its one-line error.
    with replacing(target) as tmp:
        folder = Path(tempfile.mkdtemp(prefix=f".{target.stem}.", dir=target.parent))
        try:
            layer_name = f"{target.stem}.usdc"
            layer_file = folder / layer_name
            if not canonical_layer(stage.GetRootLayer()).Export(str(layer_file)):
                raise write_failed(target, "USD could not write the file")
            writer = Sdf.ZipFileWriter.CreateNew(tmp)
            _fix_time(layer_file)
            writer.AddFile(str(layer_file), layer_name)
            for rel, data in sorted(files.items()):
                file = folder / rel
                file.parent.mkdir(parents=True, exist_ok=True)
                file.write_bytes(data)
                _fix_time(file)
                writer.AddFile(str(file), rel)
            if not writer.Save():
                raise write_failed(target, "USD could not write the package")
            del writer
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    return target


# The time every file of a package is dated: Sdf.ZipFileWriter stores each
# file's modification time (as a local DOS date and time), so files written a
# second apart made packages that differed in those bytes alone. Local noon on
# 1980-01-02, the start of DOS time, reads back as the same fields in any time
# zone.
_PACKAGE_TIME = time.mktime((1980, 1, 2, 12, 0, 0, 0, 0, -1))


def _fix_time(file: Path) -> None:
    os.utime(file, (_PACKAGE_TIME, _PACKAGE_TIME))


def canonical_layer(layer: Sdf.Layer) -> Sdf.Layer:
    """A copy of *layer* rebuilt from its text, so that a crate file of it is reproducible.

    The crate writer orders specs as they sit in the layer's hash table, whose
    order follows the history of edits (and of the process). Parsing the text
    form inserts the specs in text order, which is the same in every process:
    measured on Leela's rig, crate bytes differed between PYTHONHASHSEED values
    before this and agree after.
    """
    copy = Sdf.Layer.CreateAnonymous(".usda")
    if not copy.ImportFromString(layer.ExportToString()):
        raise OutputError("USD could not re-read its own text export", file=layer.identifier)
    return copy


def new_layer_prim(layer: Sdf.Layer, path: str, type_name: str) -> Sdf.PrimSpec:
    """Define a prim spec of *type_name* at *path* in *layer* (parents as plain defs)."""
    spec = Sdf.CreatePrimInLayer(layer, path)
    spec.specifier = Sdf.SpecifierDef
    spec.typeName = type_name
    return spec
