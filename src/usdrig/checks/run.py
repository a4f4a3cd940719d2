"""``usdrig check`` on one file: validate it, or repair it first and validate the repair.

The validation (:mod:`usdrig.checks.validate`) and the repair
(:mod:`usdrig.checks.fix`) know nothing of each other; this module runs them in
that order.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from usdrig.checks.fix import FixResult, fix_file
from usdrig.checks.validate import Finding, counts, validate_file

__all__ = ["CheckResult", "check_file"]


@dataclass(frozen=True)
class CheckResult:
    """``usdrig check`` on one file: its findings (of the fixed file, with a fix) and the fix."""

    file: str
    findings: tuple[Finding, ...]
    fix: FixResult | None = None

    def failed(self, strict: bool = False) -> bool:
        """Any error; with *strict*, any warning too."""
        bad = ("error", "warning") if strict else ("error",)
        return any(f.severity in bad for f in self.findings)

    def to_json(self) -> dict:
        out: dict = {
            "file": self.file,
            "findings": [
                {"severity": f.severity, "rule": f.rule, "path": f.path, "message": f.message}
                for f in self.findings
            ],
            "counts": counts(list(self.findings)),
        }
        if self.fix is not None:
            out["fix"] = {
                "output": str(self.fix.output),
                "written": self.fix.written,
                "changes": [
                    {"path": c.path, "message": c.message, "fixed": c.fixed}
                    for c in self.fix.changes
                ],
            }
        return out


def check_file(
    path: str | os.PathLike[str],
    *,
    fix: bool = False,
    in_place: bool = False,
    out: str | os.PathLike[str] | None = None,
) -> CheckResult:
    """Validate *path*; with *fix*, repair it first (:func:`usdrig.checks.fix.fix_file`) and
    validate the repaired file.

    Raises
    ------
    UsdInputError
        The file cannot be opened.
    OutputError
        The fixed file cannot be written.
    """
    if not fix:
        return CheckResult(str(path), tuple(validate_file(path)))
    res = fix_file(path, out, in_place=in_place)
    return CheckResult(str(path), tuple(validate_file(res.output)), res)
