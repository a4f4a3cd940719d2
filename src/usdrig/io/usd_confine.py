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
2. **Compose.** The stage is opened while every walked layer is held open,
   so that USD finds them in its layer registry and reads nothing again. Any
   layer the composed stage uses that the walk did not see (value clips, a
   resolver that answers differently at composition time) is then refused
   too, before the reader looks at any prim.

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
