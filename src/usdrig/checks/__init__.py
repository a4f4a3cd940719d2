"""The checking stage: stages in, findings out (``usdrig check``), and safe repairs.

Reads stages only; nothing of the rigging or the clip. usdrig's UsdSkel rules
are one module per family (:mod:`~usdrig.checks.skinning`,
:mod:`~usdrig.checks.binding`, :mod:`~usdrig.checks.skeleton`,
:mod:`~usdrig.checks.animation`, :mod:`~usdrig.checks.stage`, on
:mod:`~usdrig.checks.base`), registered as ``pxr.UsdValidation`` validators
named ``usdrig.checks:<Rule>`` by :mod:`~usdrig.checks.registry`. This package
is the Python validator plugin ``usdrig.checks`` that
``usdrig/plugins/usdrigValidators/plugInfo.json`` declares: importing it
registers the rules, and OpenUSD's registry imports it itself when the plugin
folder is on ``PXR_PLUGINPATH_NAME``. :func:`validate_stage` runs every
registered validator (:class:`Finding`), :func:`fix_file` repairs what is safe,
:func:`check_file` does both as the command does.
"""

from __future__ import annotations

from usdrig.checks.base import Issue, PrimRule, Rule, StageRule, Times
from usdrig.checks.fix import Change, FixResult, fix_file, fix_stage
from usdrig.checks.registry import (
    PLUGIN_DIR,
    PLUGIN_NAME,
    REGISTRATION,
    RULES,
    check_stage,
    validator_name,
)
from usdrig.checks.run import CheckResult, check_file
from usdrig.checks.validate import Finding, open_stage, validate_file, validate_stage

__all__ = [
    "PLUGIN_DIR",
    "PLUGIN_NAME",
    "REGISTRATION",
    "RULES",
    "Change",
    "CheckResult",
    "Finding",
    "FixResult",
    "Issue",
    "PrimRule",
    "Rule",
    "StageRule",
    "Times",
    "check_file",
    "check_stage",
    "fix_file",
    "fix_stage",
    "open_stage",
    "validate_file",
    "validate_stage",
    "validator_name",
]
