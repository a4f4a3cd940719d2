"""``--confine DIR``: every layer a USD stage composes lies inside DIR, checked before it is read.

USD's references, payloads and sublayers may point anywhere the asset
resolver can reach, which a pipeline that takes files from anyone may not
want. OpenUSD has no hook to veto a layer from Python (an ``ArResolver``
that refuses is a C++ plugin, and a resolver context only adds search
paths), so the stage is opened in two steps:

1. **Walk.** The root layer's path is checked, then the layer is opened
   alone (``Sdf.Layer.FindOrOpen``, which composes nothing) and each asset
   path of its composition arcs (``GetCompositionAssetDependencies``:
   sublayers, references and payloads, in every variant) is anchored to the
   layer (``Sdf.ComputeAssetPathRelativeToLayer``), resolved by the asset
   resolver, and checked, symlinks followed, to lie inside a confining
   folder *before* that layer is opened in turn. A package-relative path
   (``pkg.usdz[inner.usda]``) is checked by its package. An asset that does
   not resolve is not read; USD reports it as a composition error.
   Value clips are not composition arcs, and USD opens their layers itself:
   at composition, to generate a manifest when a clip set names none, and
   otherwise lazily, when a value is first read. So the walk also reads the
   ``clips`` metadata of every prim spec of every walked layer and checks
   each clip asset and manifest (anchored to that layer, resolved) and each
   template's folder, before the stage is composed.
2. **Compose.** The stage is opened while every walked layer is held open,
   so that USD finds them in its layer registry and reads nothing again. Any
   layer the composed stage uses that the walk did not see (a resolver that
   answers differently at composition time) is then refused too, and so is
   any clip asset of the composed stage's prims that resolves outside, before
   the reader looks at any value.

The walk holds the layers it opened; callers keep the returned list alive
while the stage is opened (``usdrig check --confine`` does so around the
whole check).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from pxr import Ar, Sdf, Usd

from usdrig.core.paths import inside
from usdrig.errors import UsdInputError

__all__ = ["confined_layers", "refuse_unconfined_layers"]

_HINT = (
    "the stage may only use layers inside {dirs} (--confine); move the asset there, or "
    "confine to a folder that holds it"
)


def _outer(path: str) -> str:
    """The file of a resolved path: a package-relative path's package, else the path."""
    while Ar.IsPackageRelativePath(path):
        path = Ar.SplitPackageRelativePathOuter(path)[0]
    return path


def _refuse(file: str, what: str, folders: Sequence[str]) -> UsdInputError:
    return UsdInputError(what, file=file, hint=_HINT.format(dirs=", ".join(folders)))


def _asset_text(value: object) -> str:
    """The authored path of an asset value (``Sdf.AssetPath`` or a string), else ""."""
    if isinstance(value, Sdf.AssetPath):
        return value.path
    return value if isinstance(value, str) else ""


def _clip_assets(layer: Sdf.Layer) -> list[tuple[str, str, bool]]:
    """(authored, anchored, is_template) for every clip asset, manifest and template of *layer*.

    A template (``clip.###.usda``) is given by its folder, where USD looks
    for the files it matches.
    """
    found: list[tuple[str, str, bool]] = []

    def visit(path: Sdf.Path) -> None:
        if not path.IsPrimPath() and not path.IsPrimVariantSelectionPath():
            return
        spec = layer.GetPrimAtPath(path)
        if spec is None or not spec.HasInfo("clips"):
            return
        for clip_set in dict(spec.GetInfo("clips")).values():
            if not isinstance(clip_set, dict):
                continue
            values = clip_set.get("assetPaths", ())
            listed = list(values) if isinstance(values, (list, tuple, Sdf.AssetPathArray)) else []
            listed.append(clip_set.get("manifestAssetPath"))
            # Authored as assets, or (a file that breaks the schema) as strings: both checked.
            for value in listed:
                asset = _asset_text(value)
                if asset:
                    anchored = Sdf.ComputeAssetPathRelativeToLayer(layer, asset)
                    found.append((asset, anchored, False))
            template = _asset_text(clip_set.get("templateAssetPath"))
            if template:
                anchored = Sdf.ComputeAssetPathRelativeToLayer(layer, template)
                found.append((template, os.path.dirname(anchored) or ".", True))

    layer.Traverse(Sdf.Path.absoluteRootPath, visit)
    return found


def confined_layers(
    path: str | os.PathLike[str], folders: Sequence[str | os.PathLike[str]]
) -> list[Sdf.Layer]:
    """Open *path* and every layer it composes, each checked to lie inside *folders* first.

    Returns the opened layers (root first); hold them while the stage is opened.

    Raises
    ------
    UsdInputError
        A layer, or the root file itself, resolves outside every folder.
    """
    dirs = [os.fspath(f) for f in folders]
    root = os.path.abspath(os.fspath(path))
    if not inside(_outer(root), dirs):
        raise _refuse(root, "the file is outside the confining folders", dirs)
    resolver = Ar.GetResolver()
    held: list[Sdf.Layer] = []
    seen: set[str] = set()
    queue = [root]
    while queue:
        ident = queue.pop(0)
        if ident in seen:
            continue
        seen.add(ident)
        try:
            layer = Sdf.Layer.FindOrOpen(ident)
        except Exception:  # Tf.ErrorException: a broken layer; USD reports it when composing
            layer = None
        if layer is None:
            continue
        held.append(layer)
        for asset in layer.GetCompositionAssetDependencies():
            anchored = Sdf.ComputeAssetPathRelativeToLayer(layer, asset)
            resolved = str(resolver.Resolve(anchored))
            if not resolved:
                continue  # not found: nothing is read, USD reports the missing layer
            if not inside(_outer(resolved), dirs):
                raise _refuse(
                    layer.realPath or layer.identifier,
                    f"@{asset}@ resolves to {resolved}, outside the confining folders",
                    dirs,
                )
            queue.append(anchored)
        for asset, anchored, template in _clip_assets(layer):
            resolved = os.path.abspath(anchored) if template else str(resolver.Resolve(anchored))
            if resolved and not inside(_outer(resolved), dirs):
                kind = "value clip template" if template else "value clip"
                verb = "looks in" if template else "resolves to"
                raise _refuse(
                    layer.realPath or layer.identifier,
                    f"{kind} @{asset}@ {verb} {resolved}, outside the confining folders",
                    dirs,
                )
    return held


def refuse_unconfined_layers(
    stage: Usd.Stage, file: str, folders: Sequence[str | os.PathLike[str]]
) -> None:
    """Raise when a layer *stage* uses lies outside *folders* (anonymous layers are in memory)."""
    dirs = [os.fspath(f) for f in folders]
    for layer in stage.GetUsedLayers():
        if layer.anonymous or not layer.realPath:
            continue
        if not inside(_outer(layer.realPath), dirs):
            raise _refuse(
                file, f"the stage uses {layer.realPath}, outside the confining folders", dirs
            )
    # Clip layers with a manifest are opened only when a value is read: check them now.
    for prim in stage.Traverse(Usd.PrimAllPrimsPredicate):
        if not prim.HasMetadata("clips"):
            continue
        clips = Usd.ClipsAPI(prim)
        for name in clips.GetClips():
            try:
                assets = list(clips.ComputeClipAssetPaths(name))
                assets.append(clips.GetClipManifestAssetPath(name))
            except Exception:  # Tf.ErrorException: clips USD cannot use; it reads none of them
                continue
            for asset in assets:
                resolved = asset.resolvedPath
                if resolved and not inside(_outer(resolved), dirs):
                    raise _refuse(
                        file,
                        f"<{prim.GetPath()}> uses the value clip {resolved}, outside the "
                        "confining folders",
                        dirs,
                    )
