"""The batch's report: ``report.csv`` and ``report.json`` in the output folder, one row a task.

Both list the tasks in the batch's order (models in the order given, each
times every clip), whatever order they finished in, and are written
atomically. The JSON also carries the usdrig version, the options and the
count of each status; its rows keep every warning, the CSV's their number and
the first one.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

from usdrig.batch.tasks import STATUSES, Row
from usdrig.core.files import write_text_atomic

__all__ = ["CSV_COLUMNS", "previous_rows", "write_report"]

CSV_COLUMNS = (
    "model",
    "clip",
    "output",
    "status",
    "error",
    "components",
    "joints",
    "mapped",
    "frames",
    "warnings",
    "first_warning",
    "seconds",
    "peak_memory_mb",
)


def _csv_text(rows: Sequence[Row]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in rows:
        d = asdict(r)
        d["first_warning"] = r.warnings[0] if r.warnings else ""
        d["warnings"] = len(r.warnings)
        w.writerow(["" if d[c] is None else d[c] for c in CSV_COLUMNS])
    return buf.getvalue()


def counts(rows: Sequence[Row]) -> dict[str, int]:
    """Tasks per status, every status listed."""
    return {s: sum(r.status == s for r in rows) for s in STATUSES}


def write_report(
    out_dir: str | os.PathLike[str], rows: Sequence[Row], *, version: str, options: str
) -> tuple[Path, Path]:
    """Write ``report.csv`` and ``report.json`` into *out_dir*; their paths."""
    folder = Path(out_dir)
    doc = {
        "usdrig": version,
        "options": json.loads(options) if options else {},
        "counts": counts(rows),
        "rows": [{**asdict(r), "warnings": list(r.warnings)} for r in rows],
    }
    js = write_text_atomic(folder / "report.json", json.dumps(doc, indent=1) + "\n")
    cs = write_text_atomic(folder / "report.csv", _csv_text(rows))
    return cs, js


def previous_rows(out_dir: str | os.PathLike[str]) -> dict[tuple[str, str], Row]:
    """The rows of the folder's last ``report.json`` by (model, clip); empty if none is readable.

    A re-run copies a skipped task's counts and warnings from here.
    """
    try:
        doc = json.loads((Path(out_dir) / "report.json").read_text(encoding="utf-8"))
        out = {}
        for d in doc["rows"]:
            d = {**d, "warnings": tuple(d.get("warnings") or ())}
            row = Row(**d)
            out[(row.model, row.clip)] = row
        return out
    except (OSError, ValueError, KeyError, TypeError):
        return {}
