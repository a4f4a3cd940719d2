"""Run OpenUSD's validation framework (``pxr.UsdValidation``) on a stage.

Every registered validator is run, as ``usdchecker`` does; each validation
error becomes a :class:`Finding`. usdrig's own skinning rules will register
into the same registry, so callers do not change when rules are added.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from pxr import Usd, UsdValidation

from usdrig.errors import UsdInputError

_SEVERITY = {
    UsdValidation.ValidationErrorType.Error: "error",
    UsdValidation.ValidationErrorType.Warn: "warning",
    UsdValidation.ValidationErrorType.Info: "info",
    UsdValidation.ValidationErrorType.None_: "none",
}


@dataclass(frozen=True, order=True)
class Finding:
    """One validation result: severity, rule, prim (or layer) path, message."""

    path: str
    rule: str
    severity: str  # "error", "warning" or "info"
    message: str

    def one_line(self) -> str:
        return f"{self.severity.upper()} {self.rule} {self.path or '-'}: {self.message}"


def validate_stage(stage: Usd.Stage) -> list[Finding]:
    """All findings of every registered ``UsdValidation`` validator, sorted."""
    registry = UsdValidation.ValidationRegistry()
    validators = registry.GetOrLoadAllValidators()
    context = UsdValidation.ValidationContext(validators)
    findings = []
    for err in context.Validate(stage):
        if err.HasNoError():
            continue
        validator = err.GetValidator()
        vname = validator.GetMetadata().name if validator else "usdValidation"
        sites = [str(s.GetPrim().GetPath()) for s in err.GetSites() if s.GetPrim()]
        findings.append(
            Finding(
                path=sites[0] if sites else "",
                rule=f"{vname}.{err.GetName()}" if err.GetName() else vname,
                severity=_SEVERITY.get(err.GetType(), "error"),
                message=" ".join(err.GetMessage().split()),
            )
        )
    return sorted(findings)


def validate_file(path: str | os.PathLike[str]) -> list[Finding]:
    """Open *path* and validate it."""
    try:
        stage = Usd.Stage.Open(str(path))
    except Exception as exc:  # Tf.ErrorException: the message is already one line
        raise UsdInputError(
            f"USD cannot open the file ({' '.join(str(exc).split())[:200]})",
            file=path,
            hint="check that it is a valid .usd/.usda/.usdc/.usdz file",
        ) from exc
    if stage is None:
        raise UsdInputError("USD cannot open the file", file=path)
    return validate_stage(stage)


def errors(findings: list[Finding]) -> list[Finding]:
    return [f for f in findings if f.severity == "error"]
