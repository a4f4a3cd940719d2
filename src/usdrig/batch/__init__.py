"""A library at once: every model times every clip, in parallel, resumable.

The engine behind ``usdrig batch`` and :func:`usdrig.api.batch`. It knows
nothing of rigging: the caller (``usdrig.api``) gives it the tasks and the
function that runs one (pickled by reference), and it

- names the outputs and tells which are up to date (:mod:`usdrig.batch.tasks`),
- runs each task in a worker process of its own that a timeout or a crash can
  take down without touching the others (:mod:`usdrig.batch.runner`),
- spreads the tasks over a local pool of such processes or over a Dask
  distributed cluster, through one task function (:mod:`usdrig.batch.engine`),
- and writes the report (:mod:`usdrig.batch.report`).

It sits below ``usdrig.api`` (which offers it as ``api.batch``) and above the
stages it needs to read provenance (``usdrig.usd``).
"""

from __future__ import annotations

from usdrig.batch.tasks import STATUSES, Row, Task

__all__ = ["STATUSES", "Row", "Task"]
