"""usdrig's UsdSkel rules, registered as ``pxr.UsdValidation`` validators.

One rule is one small class with a ``name`` and a one-line ``description``
(OpenUSD's complianceChecker style). A rule only looks and reports: it yields
:class:`Issue` objects and never changes the stage. The rules are registered in
OpenUSD's validation registry as validators named ``usdrig.checks:<name>``, so
``usdrig check``, ``usdrig.checks.validate`` and any other consumer of the registry
(``usdchecker``, a DCC's validation panel) run the same code.

Registration follows OpenUSD's Python validator plugins: the plugin
``usdrig.checks`` is declared in ``usdrig/plugins/usdrigValidators/plugInfo.json``
(``"Type": "python"``, one ``Validators`` entry per rule), and importing this
module registers each rule's task function with
``RegisterPluginStageValidator`` / ``RegisterPluginPrimValidator``. With that
folder on ``PXR_PLUGINPATH_NAME``, the registry imports this module itself the
first time a usdrig validator is asked for. Importing this module without the
environment variable registers the plugin folder with ``Plug`` first, which
works when no ``UsdValidation.ValidationRegistry`` exists yet in the process
(the registry reads plugin metadata only once, when it is created); when one
does exist already, the rules are registered with explicit metadata instead
(``RegisterStageValidator`` / ``RegisterPrimValidator``), under the same names
and docs. :data:`REGISTRATION` says which of the two happened.
"""

from __future__ import annotations

import importlib.resources
from collections.abc import Iterator
from pathlib import Path

from pxr import Plug, Sdf, Usd, UsdValidation

from usdrig.checks.animation import (
    AnimFiniteValues,
    AnimJoints,
    AnimSampleLengths,
    AnimUnitQuaternions,
)
from usdrig.checks.base import Issue, PrimRule, Rule, StageRule, Times, _applies
from usdrig.checks.binding import (
    SkelRootUnboundMesh,
    SkinBindingAPI,
    SkinGeomBindTransform,
    SkinSkeleton,
    SkinUnderSkelRoot,
)
from usdrig.checks.geometry import GeomFiniteValues
from usdrig.checks.skeleton import SkelJointTopology, SkelTransforms
from usdrig.checks.skinning import (
    SkinJointIndices,
    SkinPrimvarLayout,
    SkinPrimvarLength,
    SkinWeights,
)
from usdrig.checks.stage import StageMetadata, StageTimeCodes

PLUGIN_NAME = "usdrig.checks"  # the plugin's Name in plugInfo.json = the module Plug imports

# The plugin folder inside the installed package (package data, not only the source tree).
PLUGIN_DIR: Path = Path(str(importlib.resources.files("usdrig") / "plugins" / "usdrigValidators"))


RULES: tuple[Rule, ...] = (
    StageMetadata(),
    StageTimeCodes(),
    SkinBindingAPI(),
    SkinUnderSkelRoot(),
    SkinSkeleton(),
    SkinPrimvarLayout(),
    SkinPrimvarLength(),
    SkinJointIndices(),
    SkinWeights(),
    SkinGeomBindTransform(),
    SkelRootUnboundMesh(),
    SkelJointTopology(),
    SkelTransforms(),
    AnimJoints(),
    AnimSampleLengths(),
    AnimUnitQuaternions(),
    AnimFiniteValues(),
    GeomFiniteValues(),
)


def validator_name(rule: Rule) -> str:
    """The rule's name in the validation registry: ``usdrig.checks:<name>``."""
    return f"{PLUGIN_NAME}:{rule.name}"


def check_stage(stage: Usd.Stage, times: Times | None = None) -> list[Issue]:
    """Run every rule directly (without the registry) on *stage*; issues in rule order.

    ``usdrig check`` goes through the registry; this is for callers that want
    usdrig's rules alone.
    """
    times = times or Times()
    out: list[Issue] = []
    for rule in RULES:
        if isinstance(rule, StageRule):
            out.extend(rule.check(stage, times))
            continue
        for prim in stage.Traverse():
            if _applies(rule, prim):
                out.extend(rule.check(prim, times))
    return out


# -- registration --------------------------------------------------------------------------

_ERROR_TYPE = {
    "error": UsdValidation.ValidationErrorType.Error,
    "warning": UsdValidation.ValidationErrorType.Warn,
}


def _to_errors(stage: Usd.Stage, issues: Iterator[Issue], rule: Rule) -> list:
    out = []
    try:
        for i in issues:
            site = UsdValidation.ValidationErrorSite(stage, Sdf.Path(i.path))
            out.append(
                UsdValidation.ValidationError(i.name, _ERROR_TYPE[i.severity], [site], i.message)
            )
    except Exception as exc:  # a bug in a rule must not stop other validators
        site = UsdValidation.ValidationErrorSite(stage, Sdf.Path.absoluteRootPath)
        out.append(
            UsdValidation.ValidationError(
                "InternalError",
                UsdValidation.ValidationErrorType.Error,
                [site],
                f"usdrig rule {rule.name} failed ({type(exc).__name__}: {exc}); please report it",
            )
        )
    return out


def _stage_task(rule: StageRule):
    def task(stage: Usd.Stage, time_range: UsdValidation.ValidationTimeRange) -> list:
        return _to_errors(stage, rule.check(stage, Times.from_range(time_range)), rule)

    return task


def _prim_task(rule: PrimRule):
    def task(prim: Usd.Prim, time_range: UsdValidation.ValidationTimeRange) -> list:
        if not prim:
            return []
        return _to_errors(prim.GetStage(), rule.check(prim, Times.from_range(time_range)), rule)

    return task


def _metadata(rule: Rule) -> UsdValidation.ValidatorMetadata:
    return UsdValidation.ValidatorMetadata(
        name=validator_name(rule),
        doc=rule.description,
        keywords=list(rule.keywords),
        schemaTypes=list(rule.schema_types),
        isTimeDependent=rule.time_dependent,
    )


def _register() -> str:
    """Register every rule in the validation registry; say how.

    ``"plugin"``: with the metadata plugInfo.json declared; ``"explicit"``: with
    metadata built from the rule classes, because the registry was created
    before the plugin was known; ``"mixed"``: a stale plugInfo.json on
    PXR_PLUGINPATH_NAME declared only some rules.
    """
    plug = Plug.Registry()
    # Found through PXR_PLUGINPATH_NAME (maybe another copy), or this is a re-import.
    if plug.GetPluginWithName(PLUGIN_NAME) is None and (PLUGIN_DIR / "plugInfo.json").is_file():
        plug.RegisterPlugins(str(PLUGIN_DIR))
    registry = UsdValidation.ValidationRegistry()
    how = set()
    for rule in RULES:
        name = validator_name(rule)
        declared = registry.GetValidatorMetadata(name) is not None
        how.add("plugin" if declared else "explicit")
        if registry.HasValidator(name):
            continue
        if isinstance(rule, StageRule):
            if declared:
                registry.RegisterPluginStageValidator(name, _stage_task(rule))
            else:
                registry.RegisterStageValidator(_metadata(rule), _stage_task(rule))
        elif isinstance(rule, PrimRule):
            if declared:
                registry.RegisterPluginPrimValidator(name, _prim_task(rule))
            else:
                registry.RegisterPrimValidator(_metadata(rule), _prim_task(rule))
    return how.pop() if len(how) == 1 else "mixed"


# Importing this module registers the rules, as a C++ plugin's TF_REGISTRY_FUNCTION
# does when its library loads: Plug imports it for that purpose.
REGISTRATION: str = _register()
