"""Run OpenUSD's validation framework (``pxr.UsdValidation``) on a stage.

Every registered validator is run, as ``usdchecker`` does; each validation
error becomes a :class:`Finding`. usdrig's own UsdSkel rules
(:mod:`usdrig.checks`) are validators in the same registry, named
``usdrig.checks:<Rule>``: importing this module registers them, so callers do
not change when rules are added.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

from pxr import Usd, UsdValidation

from usdrig.checks import registry as _registry  # noqa: F401  (registers usdrig's rules first)
from usdrig.errors import UsdInputError, exception_text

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


def open_stage(path: str | os.PathLike[str]) -> Usd.Stage:
    """Open *path* as a stage; a file USD cannot read raises a one-line UsdInputError.

    USD's own error text (a parser message with line and column, "crate
    bootstrap section corrupt", ...) is kept, without the C++ function names.
    """
    if not os.path.isfile(path):
        raise UsdInputError("file not found", file=path, hint="check the path")
    try:
        stage = Usd.Stage.Open(str(path))
    except Exception as exc:  # Tf.ErrorException, one "Error in ... : 'message'" per error
        what, where = _usd_error_text(exception_text(exc), str(path))
        raise UsdInputError(
            what, file=path, where=where, hint="check that it is a valid USD file"
        ) from exc
    if stage is None:
        raise UsdInputError("USD cannot open the file", file=path)
    return stage


_TF_MESSAGE = re.compile(r" : '(.*)'\s*$", re.S)
_PARSER_AT = re.compile(r"^(?P<file>.*?):(?P<line>\d+):(?P<col>\d+): (?P<msg>.*)$", re.S)


def _usd_error_text(text: str, path: str) -> tuple[str, str | None]:
    """(what, where) from a Tf.ErrorException text: the first error's own message."""
    messages = []
    for chunk in text.split("Error in ")[1:]:
        m = _TF_MESSAGE.search(chunk.strip())
        if m:
            messages.append(" ".join(m.group(1).split()))
    first = next((m for m in messages if not m.startswith("Failed to open layer")), None)
    if first is None:
        return "USD cannot open the file (unknown format or not a USD file)", None
    at = _PARSER_AT.match(first)
    if at:
        return f"USD cannot parse it: {at['msg']}", f"line {at['line']}, column {at['col']}"
    first = first.replace(f"<{os.path.abspath(path)}>", "the file")
    return f"USD cannot open the file: {first[:300]}", None


def validate_file(path: str | os.PathLike[str]) -> list[Finding]:
    """Open *path* and validate it."""
    return validate_stage(open_stage(path))


def errors(findings: list[Finding]) -> list[Finding]:
    """The findings of severity ``error``."""
    return [f for f in findings if f.severity == "error"]


def warnings(findings: list[Finding]) -> list[Finding]:
    """The findings of severity ``warning``."""
    return [f for f in findings if f.severity == "warning"]


def counts(findings: list[Finding]) -> dict[str, int]:
    """Number of findings per severity: ``{"error": e, "warning": w, "info": i}``."""
    out = {"error": 0, "warning": 0, "info": 0}
    for f in findings:
        out[f.severity] = out.get(f.severity, 0) + 1
    return out
