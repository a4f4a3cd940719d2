"""usdrig's codeless USD schemas: registration, and provenance authoring.

Two single-apply API schemas, declared in the package's
``schemas/usdrigSchemas/plugInfo.json`` and ``generatedSchema.usda`` (written
by hand: the usd-core wheel has no ``usdGenSchema``):

``UsdrigProvenanceAPI``, on the default prim of every stage usdrig writes
    ``uniform string usdrig:version``, ``uniform string usdrig:sourceModel``,
    ``uniform string usdrig:sourceMotion``, ``uniform token usdrig:componentMode``
    (``islands`` or ``prims``), ``uniform int usdrig:componentCount``,
    ``uniform double usdrig:contactEpsilon``, ``uniform string usdrig:options``
    (the run's options as compact JSON, so that a re-run can tell whether an
    output was made as it would make it now).
``UsdrigSkeletonMappingAPI``, on a Skeleton only
    ``uniform token[] usdrig:sourceJoints``: parallel to ``joints``, the source
    joint that drives each joint ("" where none does); ``uniform token
    usdrig:facing``: the axis of the stage the character's front faces
    (``+X``, ``-Z``, ...: the main job's facing), so that a viewer (``usdrig
    preview``) can look at its front.

Decisions
---------
* **Registration at import.** ``import usdrig`` calls :func:`register`. USD
  builds its schema registry once, at the first schema lookup, and never
  rereads plugins; so usdrig must be imported before anything asks pxr for a
  schema (creating or opening a stage does). :func:`prim_definition` says so
  in its error when that order was broken.
* **Source paths are strings, not assets.** An ``asset`` attribute is a
  dependency to USD's tools: ``usdchecker`` (``MissingReferenceValidator``)
  reports an error whenever the model is not found relative to the output
  layer, and ``usdzip`` / ``UsdUtils.ComputeAllDependencies`` would pack a
  ``.glb`` or ``.bvh`` into the asset. Provenance is a record, so it is a
  ``string``: the path exactly as it was given (forward slashes), never made
  absolute or resolved, so that the same file given by the same path gives a
  byte-identical output wherever the command runs.
* **Authored through Sdf.** The specs (``apiSchemas`` and the attributes, not
  ``custom``) are written straight into a layer, so the output does not depend
  on the schema registry of the running process and matches what
  ``Usd.Prim.ApplyAPI`` and ``CreateAttribute`` would write.
* Values that do not apply are not authored (a motion stage has no component
  count; a model read from an in-memory stage has no file).
"""

from __future__ import annotations

import atexit
import contextlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path, PurePath
from typing import TYPE_CHECKING

from pxr import Plug

from usdrig.errors import UsdrigError

if TYPE_CHECKING:  # pxr.Sdf and pxr.Usd are imported where used: `import usdrig` stays light
    from pxr import Sdf, Usd

    from usdrig.io.clip import Motion
    from usdrig.rig.rigged import Rig

__all__ = [
    "MAPPING_API",
    "PLUGIN_NAME",
    "PROPERTIES",
    "PROVENANCE_API",
    "Provenance",
    "author_provenance",
    "author_source_joints",
    "plugin_folder",
    "prim_definition",
    "provenance_of_motion",
    "provenance_of_rig",
    "read_file_provenance",
    "read_provenance",
    "register",
    "source_path",
]

PLUGIN_NAME = "usdrigSchemas"
PROVENANCE_API = "UsdrigProvenanceAPI"
MAPPING_API = "UsdrigSkeletonMappingAPI"

VERSION = "usdrig:version"
SOURCE_MODEL = "usdrig:sourceModel"
SOURCE_MOTION = "usdrig:sourceMotion"
COMPONENT_MODE = "usdrig:componentMode"
COMPONENT_COUNT = "usdrig:componentCount"
CONTACT_EPSILON = "usdrig:contactEpsilon"
OPTIONS = "usdrig:options"
SOURCE_JOINTS = "usdrig:sourceJoints"
FACING = "usdrig:facing"

# Every property of each schema: name -> Sdf value type name. All are uniform
# (provenance does not change over time). generatedSchema.usda must say the
# same; tests/usd/test_schema.py compares them through the schema registry.
PROPERTIES: dict[str, dict[str, str]] = {
    PROVENANCE_API: {
        COMPONENT_COUNT: "int",
        COMPONENT_MODE: "token",
        CONTACT_EPSILON: "double",
        OPTIONS: "string",
        SOURCE_MODEL: "string",
        SOURCE_MOTION: "string",
        VERSION: "string",
    },
    MAPPING_API: {FACING: "token", SOURCE_JOINTS: "token[]"},
}

# The package folder of the plugin (plugInfo.json, generatedSchema.usda).
_RESOURCE = ("schemas", PLUGIN_NAME)
# Keeps a folder extracted from a zipped install alive until exit (see plugin_folder).
_EXTRACTED = contextlib.ExitStack()
atexit.register(_EXTRACTED.close)


def plugin_folder() -> Path:
    """The folder holding ``plugInfo.json`` and ``generatedSchema.usda``, from package data.

    An installed wheel or a source tree gives a real folder. A zipped install
    gets a temporary copy that lives until the interpreter exits, because USD
    reads ``generatedSchema.usda`` only when it builds its schema registry,
    long after registration.
    """
    res = resources.files("usdrig").joinpath(*_RESOURCE)
    if isinstance(res, Path):
        return res
    return Path(_EXTRACTED.enter_context(resources.as_file(res)))


def register() -> bool:
    """Register usdrig's schema plugin with USD, once; True if this call registered it.

    Cheap and idempotent: a plugin of the same name that is already known (a
    second import, or the plugin found through ``PXR_PLUGINPATH_NAME``) is
    left alone.

    Raises
    ------
    UsdrigError
        The package data is missing (an install without ``plugInfo.json``) or
        USD does not accept it.
    """
    registry = Plug.Registry()
    if registry.GetPluginWithName(PLUGIN_NAME) is not None:
        return False
    folder = plugin_folder()
    info = folder / "plugInfo.json"
    if not info.is_file():
        raise UsdrigError(
            "usdrig's USD schema plugin is missing from the installed package",
            file=info,
            hint="reinstall usdrig; the wheel must contain usdrig/schemas/usdrigSchemas/",
        )
    registry.RegisterPlugins(str(folder))
    if registry.GetPluginWithName(PLUGIN_NAME) is None:
        raise UsdrigError(
            f"USD did not register the plugin {PLUGIN_NAME!r}",
            file=info,
            hint="the file is malformed; reinstall usdrig",
        )
    return True


def prim_definition(api: str) -> Usd.PrimDefinition:
    """The registered prim definition of one of usdrig's API schemas.

    Raises
    ------
    UsdrigError
        The schema registry does not know *api*: it was built before usdrig
        registered its plugin.
    """
    from pxr import Usd

    definition = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(api)
    if definition is None:
        raise UsdrigError(
            f"USD's schema registry has no {api}",
            hint="import usdrig before anything uses pxr's schemas (opening or creating a "
            "stage does): USD reads schema plugins only once",
        )
    return definition


@dataclass(frozen=True)
class Provenance:
    """What made a stage; ``""`` and ``None`` mean "does not apply" and are not authored."""

    version: str = ""
    source_model: str = ""
    source_motion: str = ""
    component_mode: str = ""  # "islands" or "prims"
    component_count: int | None = None
    contact_epsilon: float | None = None
    options: str = ""  # the run's options, compact JSON with sorted keys (usdrig.api.Options)

    def values(self) -> dict[str, object]:
        """The attributes to author: property name -> value, in name order."""
        out = {
            COMPONENT_COUNT: self.component_count,
            COMPONENT_MODE: self.component_mode,
            CONTACT_EPSILON: self.contact_epsilon,
            OPTIONS: self.options,
            SOURCE_MODEL: self.source_model,
            SOURCE_MOTION: self.source_motion,
            VERSION: self.version,
        }
        return {k: v for k, v in out.items() if v is not None and v != ""}


def source_path(path: str | os.PathLike[str] | None) -> str:
    """A source file path as recorded: as given, with forward slashes; "" for none.

    USD identifiers of in-memory layers (``anon:0x7f...``) name no file and
    differ on every run, so they give "".
    """
    if path is None:
        return ""
    text = os.fspath(path)
    if not text or text.startswith("anon:"):
        return ""
    return PurePath(text).as_posix()


def _version() -> str:
    from usdrig.core.version import __version__

    return __version__


def provenance_of_rig(rig: Rig, source_motion: str | os.PathLike[str] | None = None) -> Provenance:
    """Provenance of a rig: its model file, component mode and count, contact epsilon."""
    eps = rig.info.get("epsilon")
    return Provenance(
        version=_version(),
        source_model=source_path(rig.model.scene.file),
        source_motion=source_path(source_motion),
        component_mode=rig.model.mode,
        component_count=rig.model.n_components,
        contact_epsilon=None if eps is None else float(eps),
    )


def provenance_of_motion(motion: Motion) -> Provenance:
    """Provenance of a clip converted alone: the usdrig version and the clip's file."""
    return Provenance(version=_version(), source_motion=source_path(motion.file))


def _apply(spec: Sdf.PrimSpec, api: str) -> None:
    """Prepend *api* to the spec's ``apiSchemas``, keeping what is there."""
    from pxr import Sdf

    ops = spec.GetInfo("apiSchemas") if spec.HasInfo("apiSchemas") else Sdf.TokenListOp()
    if api in ops.GetAddedOrExplicitItems():
        return
    if ops.isExplicit:
        ops.explicitItems = [*ops.explicitItems, api]
    else:
        ops.prependedItems = [*ops.prependedItems, api]
    spec.SetInfo("apiSchemas", ops)


def _set(spec: Sdf.PrimSpec, api: str, name: str, value: object) -> None:
    from pxr import Sdf

    type_name = Sdf.ValueTypeNames.Find(PROPERTIES[api][name])
    attr = spec.attributes.get(name)
    if attr is None:
        attr = Sdf.AttributeSpec(spec, name, type_name, Sdf.VariabilityUniform, False)
    attr.default = value


def author_provenance(layer: Sdf.Layer, prim_path: str, provenance: Provenance) -> None:
    """Apply ``UsdrigProvenanceAPI`` to the prim spec at *prim_path* and set its values.

    The prim spec is created (as an ``over``) if *layer* has none.
    """
    from pxr import Sdf

    spec = layer.GetPrimAtPath(prim_path) or Sdf.CreatePrimInLayer(layer, prim_path)
    _apply(spec, PROVENANCE_API)
    for name, value in provenance.values().items():
        _set(spec, PROVENANCE_API, name, value)


def author_source_joints(
    layer: Sdf.Layer,
    skeleton_path: str,
    source_joints: tuple[str, ...] | list[str],
    facing: str = "",
) -> None:
    """Apply ``UsdrigSkeletonMappingAPI`` to a Skeleton spec and set ``usdrig:sourceJoints``
    (and ``usdrig:facing`` when *facing* is given).

    Parameters
    ----------
    source_joints : (K,) str
        Per joint of the Skeleton, in the order of its ``joints``, the source
        joint that drives it, "" where none does.
    facing : str
        The axis of the stage the character's front faces ("+X", "-Z", ...).
    """
    from pxr import Sdf, Vt

    spec = layer.GetPrimAtPath(skeleton_path) or Sdf.CreatePrimInLayer(layer, skeleton_path)
    _apply(spec, MAPPING_API)
    _set(spec, MAPPING_API, SOURCE_JOINTS, Vt.TokenArray(list(source_joints)))
    if facing:
        _set(spec, MAPPING_API, FACING, facing)


def read_provenance(prim: Usd.Prim) -> Provenance | None:
    """The provenance authored on *prim*, or None if it does not carry the API."""
    from pxr import Usd

    api_schemas = prim.GetPrimTypeInfo().GetAppliedAPISchemas()
    if PROVENANCE_API not in api_schemas:
        return None

    def get(name: str) -> object:
        attr = prim.GetAttribute(name)
        return attr.Get(Usd.TimeCode.Default()) if attr and attr.HasAuthoredValue() else None

    return _provenance(get)


def _provenance(get: Callable[[str], object]) -> Provenance:
    """A Provenance from *get* (attribute name -> authored value or None)."""
    count, eps = get(COMPONENT_COUNT), get(CONTACT_EPSILON)
    return Provenance(
        version=str(get(VERSION) or ""),
        source_model=str(get(SOURCE_MODEL) or ""),
        source_motion=str(get(SOURCE_MOTION) or ""),
        component_mode=str(get(COMPONENT_MODE) or ""),
        component_count=None if count is None else int(count),
        contact_epsilon=None if eps is None else float(eps),
        options=str(get(OPTIONS) or ""),
    )


def read_file_provenance(path: str | os.PathLike[str]) -> Provenance | None:
    """The provenance on the default prim of the layer file at *path*, read through Sdf.

    No stage is composed (nothing the layer references is opened), so this is
    cheap enough to run on every output of a library. None when the file
    cannot be opened as a layer, has no default prim, or carries no
    ``UsdrigProvenanceAPI``.
    """
    from pxr import Sdf, Tf

    try:
        layer = Sdf.Layer.OpenAsAnonymous(os.fspath(path))
    except Tf.ErrorException:
        return None
    if layer is None or not layer.defaultPrim:
        return None
    spec = layer.GetPrimAtPath(Sdf.Path.absoluteRootPath.AppendChild(layer.defaultPrim))
    if spec is None or not spec.HasInfo("apiSchemas"):
        return None
    if PROVENANCE_API not in spec.GetInfo("apiSchemas").GetAddedOrExplicitItems():
        return None

    def get(name: str) -> object:
        attr = spec.attributes.get(name)
        return attr.default if attr is not None and attr.HasDefaultValue() else None

    return _provenance(get)
