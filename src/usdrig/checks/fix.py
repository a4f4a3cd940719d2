"""``usdrig check --fix``: repair what is safe to repair, and say what changed.

Safe means the repair cannot change what a correct reader already sees, or
restores what the author evidently meant:

* missing stage metadata is authored with the value readers already assume
  when it is absent: USD's fallbacks ``upAxis = Y`` and ``metersPerUnit = 0.01``
  (centimetres), and ``timeCodesPerSecond`` as the stage reports it (24, or
  ``framesPerSecond`` where that is authored). Authoring 1 (metres) instead
  would scale the model by 100 for every reader. Start and end time codes are
  the first and last authored time sample, and ``defaultPrim`` the only root
  prim (with several root prims there is no safe choice);
* ``SkelBindingAPI`` is applied to prims that author skinning properties
  without it (UsdSkel ignores those properties until it is applied);
* influence groups whose joint weights are finite, non-negative and sum to
  more than zero, but not to 1, are divided by their sum.

Everything else (joint indices, array lengths, joint order, transforms) needs
the author's knowledge and is left alone; the re-check after the fix lists it.

Edits are authored in the root layer through the Usd API (so a prim defined in
a referenced layer gets an ``over`` in the root layer), and the root layer is
exported to the output atomically. The input file is never written unless
``in_place`` is asked for, and the opened layer is reloaded afterwards, so no
edit lingers in memory either.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel, UsdUtils, Vt

from usdrig.checks.base import _WEIGHTS, _authored, not_normalised, skel_properties, weight_groups
from usdrig.checks.validate import open_stage
from usdrig.core.files import replacing, write_failed
from usdrig.core.paths import refuse_output_over_inputs
from usdrig.errors import OutputError, OutputPathError
from usdrig.usd.stage import check_output_path

__all__ = ["Change", "FixResult", "default_output", "fix_file", "fix_stage"]

# USD's fallbacks, i.e. what every reader assumes when the metadata is absent.
FALLBACK_METERS_PER_UNIT = 0.01  # UsdGeomLinearUnits.centimeters


@dataclass(frozen=True)
class Change:
    """One edit (``fixed``) or one problem seen and deliberately left (``fixed=False``)."""

    path: str  # prim path, "/" for stage metadata
    message: str
    fixed: bool = True

    def one_line(self) -> str:
        return f"{'fixed' if self.fixed else 'not fixed'} {self.path}: {self.message}"


@dataclass(frozen=True)
class FixResult:
    """What :func:`fix_file` did: the file written and every change, in order."""

    source: Path
    output: Path
    changes: tuple[Change, ...]
    written: bool = True  # False: in place with nothing to fix, the file was left alone

    @property
    def n_fixed(self) -> int:
        return sum(c.fixed for c in self.changes)


def default_output(path: str | os.PathLike[str]) -> Path:
    """``<stem>.fixed<ext>`` beside *path*."""
    p = Path(path)
    return p.with_name(f"{p.stem}.fixed{p.suffix}")


# -- the repairs ---------------------------------------------------------------------------


def _fix_metadata(stage: Usd.Stage) -> list[Change]:
    out: list[Change] = []
    if not stage.HasAuthoredMetadata("upAxis"):
        axis = UsdGeom.GetFallbackUpAxis()
        UsdGeom.SetStageUpAxis(stage, axis)
        out.append(
            Change(
                "/",
                f"authored upAxis = {axis}: USD's fallback, the axis readers already assumed; "
                "change it if the model is authored with another axis up",
            )
        )
    if not stage.HasAuthoredMetadata("metersPerUnit"):
        UsdGeom.SetStageMetersPerUnit(stage, FALLBACK_METERS_PER_UNIT)
        out.append(
            Change(
                "/",
                f"authored metersPerUnit = {FALLBACK_METERS_PER_UNIT:g}: USD's fallback "
                "(centimetres), the unit readers already assumed; change it if the model is "
                "in other units",
            )
        )
    if not stage.GetDefaultPrim():
        roots = [p for p in stage.GetPseudoRoot().GetChildren() if p.IsDefined()]
        if len(roots) == 1:
            stage.SetDefaultPrim(roots[0])
            out.append(
                Change("/", f"authored defaultPrim = {roots[0].GetName()!r}, the only root prim")
            )
        else:
            out.append(
                Change(
                    "/",
                    f"defaultPrim: {len(roots)} root prims, no safe choice; set it yourself",
                    fixed=False,
                )
            )
    samples = sorted({t for layer in stage.GetUsedLayers() for t in layer.ListAllTimeSamples()})
    if samples:
        layer = stage.GetRootLayer()
        if not stage.HasAuthoredMetadata("startTimeCode"):
            stage.SetStartTimeCode(samples[0])
            out.append(
                Change("/", f"authored startTimeCode = {samples[0]:g}, the first time sample")
            )
        if not stage.HasAuthoredMetadata("endTimeCode"):
            stage.SetEndTimeCode(samples[-1])
            out.append(Change("/", f"authored endTimeCode = {samples[-1]:g}, the last time sample"))
        if not stage.HasAuthoredMetadata("timeCodesPerSecond"):
            tcps = stage.GetTimeCodesPerSecond()
            layer.timeCodesPerSecond = tcps
            out.append(
                Change(
                    "/",
                    f"authored timeCodesPerSecond = {tcps:g}, the rate readers already assumed",
                )
            )
    return out


def _fix_binding_api(stage: Usd.Stage) -> list[Change]:
    out: list[Change] = []
    for prim in stage.Traverse():
        if prim.HasAPI(UsdSkel.BindingAPI):
            continue
        props = skel_properties(prim)
        if props:
            UsdSkel.BindingAPI.Apply(prim)
            out.append(
                Change(
                    str(prim.GetPath()), f"applied SkelBindingAPI (it authors {', '.join(props)})"
                )
            )
    return out


def _fix_weights(stage: Usd.Stage) -> list[Change]:
    out: list[Change] = []
    for prim in stage.Traverse():
        attr = _authored(prim, _WEIGHTS)
        if attr is None:
            continue
        path = str(prim.GetPath())
        if attr.GetNumTimeSamples():
            out.append(Change(path, "jointWeights are time-sampled: not normalised", fixed=False))
            continue
        groups = weight_groups(prim)
        if groups is None:
            continue  # the length does not fit elementSize: not a weights problem to guess at
        off = not_normalised(groups)
        if not off.any():
            continue
        sums = groups.sum(axis=1)
        safe = off & np.isfinite(groups).all(axis=1) & (groups >= 0).all(axis=1) & (sums > 0)
        if safe.any():
            fixed = groups.copy()
            fixed[safe] /= sums[safe, None]
            attr.Set(Vt.FloatArray.FromNumpy(fixed.reshape(-1).astype(np.float32)))
            out.append(
                Change(
                    path,
                    f"normalised {int(safe.sum())} of {len(groups)} influence groups of "
                    "primvars:skel:jointWeights to sum to 1",
                )
            )
        left = int((off & ~safe).sum())
        if left:
            out.append(
                Change(
                    path,
                    f"{left} of {len(groups)} influence groups sum to 0 or hold negative or "
                    "non-finite weights: "
                    "not normalised (no safe repair)",
                    fixed=False,
                )
            )
    return out


def fix_stage(stage: Usd.Stage) -> list[Change]:
    """Apply the safe repairs to *stage* (in its current edit target); the changes, in order."""
    return [*_fix_metadata(stage), *_fix_binding_api(stage), *_fix_weights(stage)]


# -- files ---------------------------------------------------------------------------------


def _rebase_asset_paths(layer: Sdf.Layer, src_dir: Path, dst_dir: Path) -> None:
    """Keep relative asset paths pointing at the same files from the output's folder."""

    def rebase(asset: str) -> str:
        if not asset or os.path.isabs(asset) or ":" in asset.split("/")[0]:
            return asset  # absolute, or a URI / package path: unchanged
        target = (src_dir / asset).resolve()
        if not target.exists():
            return asset  # a search path the resolver finds elsewhere
        rel = os.path.relpath(target, dst_dir)
        return rel if rel.startswith("..") else f"./{rel}"

    UsdUtils.ModifyAssetPaths(layer, rebase)


def _export_atomic(layer: Sdf.Layer, target: Path) -> None:
    """Export *layer* to *target* through a temporary file in the same folder."""
    mode = target.stat().st_mode & 0o777 if target.exists() else 0o644  # --in-place keeps it
    with replacing(target, mode=mode) as tmp:
        args = {}
        if target.suffix.lower() == ".usd":
            # Keep the flavour of a generic .usd file: text stays text, crate stays crate.
            fmt = Sdf.UsdFileFormat.GetUnderlyingFormatForLayer(layer) or "usdc"
            args = {"format": fmt}
        if not layer.Export(tmp, args=args):
            raise write_failed(target, "USD could not write the file")


def fix_file(
    path: str | os.PathLike[str],
    out: str | os.PathLike[str] | None = None,
    *,
    in_place: bool = False,
) -> FixResult:
    """Repair *path* into *out* (default ``<stem>.fixed<ext>``), or into itself with *in_place*.

    Raises
    ------
    UsdInputError
        The input cannot be opened.
    OutputError
        The output is the input without *in_place*, is a .usdz, or cannot be written.
    """
    src = Path(path)
    if in_place and out is not None:
        raise OutputPathError("give either an output file or in_place, not both", file=src)
    target = src if in_place else Path(out) if out is not None else default_output(src)
    if target.suffix.lower() == ".usdz" or src.suffix.lower() == ".usdz":
        raise OutputPathError(
            "--fix cannot rewrite a .usdz package",
            file=src,
            hint="unpack it, fix the root layer, and package it again",
        )
    check_output_path(target)
    if not in_place:  # by any name: ./x, a symlink or a hard link to it
        refuse_output_over_inputs(
            target, [src], hint="write to another file name, or use --in-place to overwrite it"
        )
    stage = open_stage(src)
    layer = stage.GetRootLayer()
    if layer.dirty:
        raise OutputError(
            "the file is open with unsaved edits in this process", file=src, hint="save them first"
        )
    try:
        stage.SetEditTarget(Usd.EditTarget(layer))
        changes = fix_stage(stage)
        src_dir, dst_dir = src.resolve().parent, target.resolve().parent
        if src_dir != dst_dir:
            _rebase_asset_paths(layer, src_dir, dst_dir)
        if in_place and not any(c.fixed for c in changes):
            return FixResult(src, target, tuple(changes), written=False)
        _export_atomic(layer, target)
    finally:
        # The layer object is shared by every stage of this process that opens the file:
        # drop the edits from memory so that only the output has them.
        layer.Reload(force=True)
    return FixResult(src, target, tuple(changes))
