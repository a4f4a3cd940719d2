"""What a batch is made of: its inputs, its tasks and their outputs, its report rows.

Decisions
---------
* **Inputs as given.** Model and clip paths stay as the caller wrote them
  (after glob and list expansion) and every task runs in the caller's current
  folder, so an output records the same source paths, and has the same bytes,
  as ``usdrig IN MOTION OUT`` run there with those paths.
* **Missing inputs are bad arguments.** A path that does not exist, or a
  pattern that matches nothing, stops the batch before any work (exit 2); a
  file that exists but cannot be rigged is a row (``refused``).
* **Output names** come from the model's and the clip's file names,
  ``MODEL__CLIP.usdc`` (``MODEL.usdc`` without clips); where two inputs share
  a name, their parent folders are prefixed until the names differ.
* **Up to date** means: the output exists, is newer than the model and the
  clip, and its provenance records the same source paths, the same usdrig
  version and the same options (:func:`up_to_date`).
"""

from __future__ import annotations

import glob
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePath

from usdrig.core.paths import refuse_output_over_inputs
from usdrig.errors import InputError

__all__ = [
    "OUTPUT_FORMATS",
    "STATUSES",
    "Row",
    "Task",
    "expand_inputs",
    "make_tasks",
    "output_names",
    "read_list",
    "up_to_date",
]

# A task's status in the report. "skipped": its output was up to date.
STATUSES = ("ok", "skipped", "refused", "failed", "timed out")
SUCCESS = ("ok", "skipped")
OUTPUT_FORMATS = ("usdc", "usda")

_GLOB_CHARS = re.compile(r"[*?[]")
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


@dataclass(frozen=True)
class Task:
    """One model times one clip (or the model alone): what a worker needs to run it."""

    index: int  # position in the batch (the report's order)
    model: str  # the model path as given
    clip: str  # the clip path as given; "" rigs the model alone
    output: str  # the output file, absolute
    cwd: str  # the folder relative input paths are relative to (the caller's)
    options: object = None  # the caller's options object, passed to the work function
    record: str = ""  # the options as recorded in provenance (compact JSON)


@dataclass(frozen=True)
class Row:
    """One task's line in the report."""

    model: str
    clip: str  # "" for a model rigged alone
    output: str  # the output's file name inside the batch folder
    status: str  # one of STATUSES
    error: str = ""  # the one-line error of a task that did not succeed
    components: int | None = None
    joints: int | None = None
    mapped: int | None = None  # rig joints mapped onto the clip's
    frames: int | None = None
    warnings: tuple[str, ...] = field(default_factory=tuple)  # the main job's self-checks
    seconds: float = 0.0  # the task's own time in its worker, reading to writing
    peak_memory_mb: float | None = None  # the worker process's peak resident memory

    @property
    def succeeded(self) -> bool:
        return self.status in SUCCESS


def read_list(path: str | os.PathLike[str]) -> list[str]:
    """The paths (or patterns) of a list file: one a line, ``#`` comments and blanks skipped.

    A relative line is relative to the list file's folder.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("list file not found", file=p, hint="check the path") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the list file: {exc}", file=p) from None
    base = os.path.dirname(os.fspath(path))
    out = []
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        out.append(line if os.path.isabs(line) else os.path.normpath(os.path.join(base, line)))
    return out


def expand_inputs(items: Iterable[str | os.PathLike[str]], what: str) -> list[str]:
    """Paths and glob patterns (``**`` too) to existing paths, in order, without repeats.

    Raises
    ------
    InputError
        A path that does not exist, or a pattern that matches no file.
    """
    out: list[str] = []
    seen: set[str] = set()
    for item in items:
        text = os.fspath(item)
        if _GLOB_CHARS.search(text) and not os.path.exists(text):
            matches = sorted(m for m in glob.glob(text, recursive=True) if not os.path.isdir(m))
            if not matches:
                raise InputError(
                    f"the {what} pattern matches no file", file=text, hint="check the pattern"
                )
        else:
            if not os.path.exists(text):
                raise InputError(
                    f"{what} file not found",
                    file=text,
                    hint="check the path and the current folder",
                )
            if os.path.isdir(text):
                raise InputError(
                    f"is a folder, not a {what} file",
                    file=text,
                    hint=f"give the files, or a pattern such as {os.path.join(text, '*.glb')}",
                )
            matches = [text]
        for m in matches:
            key = os.path.normcase(os.path.abspath(m))
            if key not in seen:
                seen.add(key)
                out.append(m)
    return out


def _clean(text: str) -> str:
    return _UNSAFE.sub("_", text).strip("._") or "unnamed"


def output_names(paths: Sequence[str]) -> list[str]:
    """A distinct, file-name-safe name per path: its stem, with parent folders where needed."""
    parts = [PurePath(os.path.abspath(p)).parts for p in paths]
    depth = [1] * len(paths)

    def name(i: int) -> str:
        ps = parts[i]
        tail = [*ps[len(ps) - depth[i] : -1], PurePath(ps[-1]).stem]
        return _clean("_".join(_clean(t) for t in tail))

    for _ in range(max((len(p) for p in parts), default=0)):
        names = [name(i) for i in range(len(paths))]
        clash = {n for n in names if names.count(n) > 1}
        if not clash:
            return names
        for i, n in enumerate(names):
            if n in clash and depth[i] < len(parts[i]) - 1:
                depth[i] += 1
    names = [name(i) for i in range(len(paths))]
    return [f"{n}_{i}" if names.count(n) > 1 else n for i, n in enumerate(names)]


def make_tasks(
    models: Sequence[str],
    clips: Sequence[str],
    out_dir: str | os.PathLike[str],
    *,
    fmt: str = "usdc",
    options: object = None,
    record: str = "",
) -> list[Task]:
    """Every model times every clip (each model alone without clips), model-major.

    Raises
    ------
    InputError
        An unknown output format; an output that would be one of the inputs.
    """
    if fmt not in OUTPUT_FORMATS:
        raise InputError(f"unknown output format {fmt!r}", hint=f"use one of {OUTPUT_FORMATS}")
    out = os.path.abspath(os.fspath(out_dir))
    cwd = os.getcwd()
    mnames, cnames = output_names(models), output_names(clips)
    inputs = (*models, *clips)
    tasks = []
    for m, mname in zip(models, mnames, strict=True):
        for c, cname in zip(clips, cnames, strict=True) if clips else [("", "")]:
            name = f"{mname}__{cname}.{fmt}" if c else f"{mname}.{fmt}"
            target = os.path.join(out, name)
            # By any name: the same text, a symlink or a hard link (docs/reliability.md).
            refuse_output_over_inputs(
                target, inputs, hint="give the batch an output folder of its own"
            )
            tasks.append(Task(len(tasks), m, c, target, cwd, options, record))
    return tasks


def up_to_date(task: Task, version: str) -> bool:
    """True if *task*'s output is newer than its inputs and was made as *task* would make it.

    Same source paths, usdrig *version* and options (``task.record``), read
    from the output's provenance (:func:`usdrig.usd.schema.read_file_provenance`).
    """
    from usdrig.usd.schema import read_file_provenance, source_path

    try:
        made = os.stat(task.output).st_mtime_ns
        inputs = [os.stat(os.path.join(task.cwd, task.model)).st_mtime_ns]
        if task.clip:
            inputs.append(os.stat(os.path.join(task.cwd, task.clip)).st_mtime_ns)
    except OSError:
        return False
    if made <= max(inputs):
        return False
    prov = read_file_provenance(task.output)
    return (
        prov is not None
        and prov.version == version
        and prov.options == task.record
        and prov.source_model == source_path(task.model)
        and prov.source_motion == source_path(task.clip or None)
    )
