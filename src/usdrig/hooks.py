"""Pipeline extensions through Python entry points.

A package extends :func:`usdrig.api.rig` by declaring entry points in two
groups (in its ``pyproject.toml``)::

    [project.entry-points."usdrig.post_rig"]
    check_names = "studio_hooks:check_joint_names"

    [project.entry-points."usdrig.pre_write"]
    asset_info = "studio_hooks:add_asset_info"

``usdrig.post_rig``
    ``hook(result: usdrig.rig.build.RigResult, context: HookContext)``, called
    once the model is rigged, before a stage exists.
``usdrig.pre_write``
    ``hook(stage: pxr.Usd.Stage, context: HookContext)``, called with the
    finished stage before it is validated and saved; it may edit the stage.

A hook returns None or an iterable of warning strings (they join the result's
``warnings``, prefixed with the hook's name). Within a group hooks run in the
order of their entry point names (then values), so the order is the same on
every machine. A hook that cannot be loaded, raises, or returns something
else is a :class:`~usdrig.errors.UsdrigError` naming the entry point and the
distribution it comes from; nothing is written then.

usdrig declares one hook itself: ``provenance`` (``usdrig.pre_write``), which
authors ``UsdrigProvenanceAPI`` on the stage's default prim from what the
caller gave :func:`usdrig.api.rig`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING

from usdrig.errors import UsdrigError

if TYPE_CHECKING:
    from pxr import Usd

__all__ = [
    "GROUPS",
    "POST_RIG",
    "PRE_WRITE",
    "HookContext",
    "discover",
    "load",
    "provenance",
    "run",
]

POST_RIG = "usdrig.post_rig"
PRE_WRITE = "usdrig.pre_write"
GROUPS = (POST_RIG, PRE_WRITE)


@dataclass(frozen=True)
class HookContext:
    """What a hook may want to know about the run (read-only)."""

    model: str  # the model as given: a path, or the root layer identifier of a stage
    motion: str  # the motion file as given, "" for none
    output: Path | None  # where the stage will be written; None: kept in memory
    components: str  # "islands" or "prims"
    component_count: int
    epsilon: float  # contact distance, fraction of the bounding-box diagonal
    as_layer: bool  # the stage is a layer over the USD model (usdrig.usd.layer)
    options: str = ""  # the run's options as compact JSON (usdrig.api.Options.record)


def discover(group: str) -> tuple[metadata.EntryPoint, ...]:
    """Entry points of *group* in every installed distribution, sorted by (name, value)."""
    return tuple(sorted(metadata.entry_points(group=group), key=lambda ep: (ep.name, ep.value)))


def _origin(ep: metadata.EntryPoint) -> str:
    dist = getattr(ep, "dist", None)
    name = getattr(dist, "name", None) if dist is not None else None
    return f"distribution {name}" if name else "an unknown distribution"


def _describe(ep: metadata.EntryPoint) -> str:
    return f"hook {ep.name!r} ({ep.group} = {ep.value!r}, from {_origin(ep)})"


def _reason(exc: BaseException) -> str:
    text = exc.one_line() if isinstance(exc, UsdrigError) else str(exc)
    text = " ".join(text.split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def load(ep: metadata.EntryPoint) -> Callable[..., object]:
    """Import the object an entry point names; a UsdrigError naming it if that fails."""
    try:
        obj = ep.load()
    except Exception as exc:  # ImportError, AttributeError, or whatever the module raises
        raise UsdrigError(
            f"{_describe(ep)} cannot be loaded: {_reason(exc)}",
            hint="fix or uninstall the package that declares it",
        ) from exc
    if not callable(obj):
        raise UsdrigError(
            f"{_describe(ep)} is a {type(obj).__name__}, not a function",
            hint="an entry point of this group must name a callable",
        )
    return obj


def _warnings(ep: metadata.EntryPoint, returned: object) -> list[str]:
    if returned is None:
        return []
    if isinstance(returned, str) or not isinstance(returned, Iterable):
        raise UsdrigError(
            f"{_describe(ep)} returned a {type(returned).__name__}",
            hint="a hook returns None or an iterable of warning strings",
        )
    out = list(returned)
    bad = [w for w in out if not isinstance(w, str)]
    if bad:
        raise UsdrigError(
            f"{_describe(ep)} returned a warning that is a {type(bad[0]).__name__}",
            hint="a hook returns None or an iterable of warning strings",
        )
    return [f"{ep.name}: {w}" for w in out]


def run(
    group: str, subject: object, context: HookContext, timings: dict[str, float]
) -> tuple[str, ...]:
    """Load and call every hook of *group* with ``(subject, context)``, in order.

    Every hook is loaded before the first is called, so a broken installation
    fails before any hook has had an effect. Each hook's time goes into
    *timings* as ``"<group suffix>:<name>"`` (``"pre_write:provenance"``).

    Returns
    -------
    tuple of str
        The hooks' warnings, in order.
    """
    if group not in GROUPS:
        raise ValueError(f"unknown hook group {group!r}; usdrig's groups are {GROUPS}")
    hooks = [(ep, load(ep)) for ep in discover(group)]
    short = group.split(".", 1)[1]
    warnings: list[str] = []
    for ep, fn in hooks:
        t0 = time.perf_counter()
        try:
            returned = fn(subject, context)
        except Exception as exc:  # any failure of third-party code becomes one named error
            raise UsdrigError(
                f"{_describe(ep)} failed: {_reason(exc)}",
                hint="nothing was written; fix or uninstall the package that declares it",
            ) from exc
        timings[f"{short}:{ep.name}"] = time.perf_counter() - t0
        warnings.extend(_warnings(ep, returned))
    return tuple(warnings)


# -- usdrig's own hooks ------------------------------------------------------------------


def provenance(stage: Usd.Stage, context: HookContext) -> None:
    """``usdrig.pre_write`` hook: author ``UsdrigProvenanceAPI`` from the API call.

    The stage builders record what they know (the model file the reader saw,
    the rig's settings); this hook records the run as the caller described it
    (``model`` and ``motion`` as given to :func:`usdrig.api.rig`, and its
    options) on the default prim, so a stage that went through the API says
    how it was asked for, and a re-run (``usdrig batch``) can tell whether it
    would make the same stage.
    """
    from usdrig.core.version import __version__
    from usdrig.usd import schema

    prim = stage.GetDefaultPrim()
    if not prim:
        raise UsdrigError("the stage has no default prim to record provenance on")
    schema.author_provenance(
        stage.GetRootLayer(),
        str(prim.GetPath()),
        schema.Provenance(
            version=__version__,
            source_model=schema.source_path(context.model),
            source_motion=schema.source_path(context.motion or None),
            component_mode=context.components,
            component_count=context.component_count,
            contact_epsilon=context.epsilon,
            options=context.options,
        ),
    )
