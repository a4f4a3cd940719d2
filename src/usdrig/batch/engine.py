"""Run a batch's tasks: up-to-date check, a local pool or a Dask cluster, the report.

Both executors go through one task function,
:func:`usdrig.batch.runner.run_isolated`:

- **local pool** (the default): ``concurrent.futures.ThreadPoolExecutor`` with
  ``jobs`` threads, each owning one runner process, so ``jobs`` tasks run at
  once on as many cores; nothing to start or install.
- **Dask distributed** (``scheduler="tcp://HOST:PORT"``, or a
  ``distributed.Client``): ``Client.submit(run_isolated, work, task, timeout)``
  per task and ``distributed.as_completed``; each Dask worker thread owns its
  runner the same way. Workers must have usdrig installed and see the inputs
  and the output folder at the same paths as the caller (a shared file system).

Tasks whose output is up to date are skipped before anything is submitted
(:func:`usdrig.batch.tasks.up_to_date`), unless ``force``.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
import sys
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from typing import IO

from usdrig.batch.report import previous_rows, write_report
from usdrig.batch.runner import close_orphans, close_runners, run_isolated
from usdrig.batch.tasks import SUCCESS, Row, Task, up_to_date
from usdrig.errors import InputError, OutputError

__all__ = ["Progress", "default_jobs", "run_batch"]

ProgressFn = Callable[[Row, int, int], None]
# How long to keep trying to reach a Dask scheduler before calling the address bad.
CONNECT_TIMEOUT = "10s"


def default_jobs() -> int:
    """All the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _lost(task: Task, exc: BaseException) -> Row:
    text = " ".join(str(exc).split())
    return Row(
        task.model,
        task.clip,
        os.path.basename(task.output),
        "failed",
        f"{task.model}: the task was lost: {type(exc).__name__}" + (f": {text}" if text else ""),
    )


class LocalPool:
    """``jobs`` runner processes on this machine, fed by a thread pool."""

    def __init__(self, jobs: int) -> None:
        self.jobs = jobs

    def describe(self) -> str:
        return f"{self.jobs} local worker process{'es' if self.jobs != 1 else ''}"

    def run(
        self, tasks: Sequence[Task], work: Callable[[Task], dict], timeout: float | None
    ) -> Iterator[tuple[Task, Row]]:
        ex = cf.ThreadPoolExecutor(max_workers=max(1, self.jobs), thread_name_prefix="usdrig-batch")
        futures = {ex.submit(run_isolated, work, t, timeout): t for t in tasks}
        try:
            for f in cf.as_completed(futures):
                task = futures[f]
                try:
                    yield task, f.result()
                except Exception as exc:  # a runner that could not start
                    yield task, _lost(task, exc)
        except BaseException:  # interrupted: stop the runners, then the threads
            for f in futures:
                f.cancel()
            close_runners()
            raise
        finally:
            ex.shutdown(wait=True, cancel_futures=True)
            close_orphans()

    def close(self) -> None:
        pass


class DaskPool:
    """The tasks on a Dask distributed cluster, as futures."""

    def __init__(self, scheduler: object) -> None:
        try:
            import distributed
        except ImportError:
            raise InputError(
                "--scheduler needs Dask distributed, which is not installed",
                hint="pip install 'usdrig[cluster]'",
            ) from None
        self._distributed = distributed
        self._own = False
        if isinstance(scheduler, distributed.Client):
            self.client = scheduler
        else:
            address = getattr(scheduler, "scheduler_address", scheduler)  # a LocalCluster too
            if not isinstance(address, str) or not address:
                raise InputError(
                    f"a Dask scheduler is an address such as tcp://HOST:8786, not {address!r}"
                )
            try:
                self.client = distributed.Client(
                    address, timeout=CONNECT_TIMEOUT, set_as_default=False
                )
            except (OSError, TimeoutError, ValueError) as exc:
                why = " ".join(str(exc).split())
                raise InputError(
                    f"cannot reach the Dask scheduler: {why}",
                    file=address,
                    hint="start it (dask scheduler, dask worker ADDRESS) or check the address",
                ) from None
            self._own = True

    def describe(self) -> str:
        info = self.client.scheduler_info()
        workers = info.get("workers", {})
        threads = sum(w.get("nthreads", 1) for w in workers.values())
        where = self.client.scheduler.address
        return f"Dask scheduler {where} ({len(workers)} workers, {threads} threads)"

    def run(
        self, tasks: Sequence[Task], work: Callable[[Task], dict], timeout: float | None
    ) -> Iterator[tuple[Task, Row]]:
        batch = uuid.uuid4().hex[:12]
        futures = {}
        for t in tasks:
            key = f"usdrig-batch-{batch}-{t.index}"
            futures[key] = (
                self.client.submit(run_isolated, work, t, timeout, key=key, pure=False),
                t,
            )
        try:
            pending = [f for f, _ in futures.values()]
            for f in self._distributed.as_completed(pending, loop=self.client.loop):
                task = futures[f.key][1]
                try:
                    yield task, f.result()
                except Exception as exc:  # the cluster gave up on it (KilledWorker, ...)
                    yield task, _lost(task, exc)
                f.release()
        except BaseException:
            self.client.cancel([f for f, _ in futures.values()])
            raise

    def close(self) -> None:
        if self._own:
            self.client.close()


def run_batch(
    tasks: Sequence[Task],
    work: Callable[[Task], dict],
    out_dir: str | os.PathLike[str],
    *,
    version: str,
    options: str,
    jobs: int | None = None,
    scheduler: object = None,
    timeout: float | None = None,
    force: bool = False,
    progress: ProgressFn | None = None,
    started: Callable[[int, int, str], None] | None = None,
) -> list[Row]:
    """Run *tasks* (skipping those up to date) and write the report; the rows, in task order.

    Parameters
    ----------
    work : callable
        ``work(task) -> dict`` of counts (``components``, ``joints``,
        ``mapped``, ``frames``, ``warnings``), run in a runner process; a
        module-level function (it is pickled by reference).
    version, options : str
        The usdrig version and options record an up-to-date output carries.
    jobs : int, optional
        Local worker processes (default: every core). Not with *scheduler*.
    scheduler : str or distributed.Client, optional
        A Dask scheduler address (``tcp://HOST:PORT``), a client or a cluster.
    progress : callable, optional
        ``progress(row, done, total)`` after each task (skipped ones first).
    started : callable, optional
        ``started(to_run, total, where)`` once the up-to-date check is done.
    """
    previous = previous_rows(out_dir)
    rows: list[Row | None] = [None] * len(tasks)
    todo: list[Task] = []
    for t in tasks:
        if not force and up_to_date(t, version):
            rows[t.index] = _skipped(t, previous.get((t.model, t.clip)))
        else:
            todo.append(t)
    pool = (
        (
            DaskPool(scheduler)
            if scheduler is not None
            else LocalPool(min(jobs or default_jobs(), len(todo)))
        )
        if todo
        else None
    )
    try:  # after the pool: an unreachable scheduler leaves nothing behind
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        if pool is not None:
            pool.close()
        raise OutputError(
            f"cannot create the output folder: {exc.strerror}", file=out_dir
        ) from None
    try:
        if started is not None:
            started(len(todo), len(tasks), pool.describe() if pool is not None else "")
        done = 0
        for row in rows:
            if row is not None:
                done += 1
                if progress is not None:
                    progress(row, done, len(tasks))
        if pool is not None:
            for task, row in pool.run(todo, work, timeout):
                rows[task.index] = row
                done += 1
                if progress is not None:
                    progress(row, done, len(tasks))
    finally:
        if pool is not None:
            pool.close()
        finished = [r for r in rows if r is not None]
        write_report(out_dir, finished, version=version, options=options)
    return finished


def _skipped(task: Task, before: Row | None) -> Row:
    row = Row(task.model, task.clip, os.path.basename(task.output), "skipped")
    if before is not None and before.status in SUCCESS and before.output == row.output:
        row = replace(
            before,
            status="skipped",
            seconds=0.0,
            peak_memory_mb=None,
        )
    return row


class Progress:
    """The batch's progress on a stream: a bar on a terminal, one line a task otherwise."""

    def __init__(self, stream: IO[str] | None = None, tty: bool | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.t0 = time.perf_counter()
        self.failed = 0
        self.ran = 0
        self._bar = False

    def started(self, to_run: int, total: int, where: str) -> None:
        self.t0 = time.perf_counter()
        skip = total - to_run
        text = f"usdrig batch: {total} tasks"
        if skip:
            text += f", {skip} up to date"
        if to_run:
            text += f"; running {to_run} on {where}"
        self._line(text)

    def _line(self, text: str) -> None:
        if self._bar:
            self.stream.write("\r\x1b[2K")
            self._bar = False
        self.stream.write(text + "\n")
        self.stream.flush()

    def __call__(self, row: Row, done: int, total: int) -> None:
        if not row.succeeded:
            self.failed += 1
        if row.status != "skipped":
            self.ran += 1
        what = f"{row.model} x {row.clip}" if row.clip else row.model
        if self.tty:
            if not row.succeeded:
                self._line(f"usdrig batch: {row.status}: {what}: {row.error}")
            self._draw(done, total)
            if done == total:
                self.stream.write("\n")
                self.stream.flush()
                self._bar = False
            return
        text = f"usdrig batch: [{done}/{total}] {row.status} {what}"
        if row.status != "skipped":
            text += f" ({row.seconds:.2f} s)"
        if row.error:
            text += f": {row.error}"
        self._line(text)

    def _draw(self, done: int, total: int) -> None:
        elapsed = time.perf_counter() - self.t0
        width = 24
        fill = int(width * done / total) if total else width
        rate = self.ran / elapsed if elapsed > 0 and self.ran else 0.0
        left = (total - done) / rate if rate > 0 else None
        eta = f"{left:.0f} s left" if left is not None and done < total else f"{elapsed:.0f} s"
        bar = "#" * fill + "-" * (width - fill)
        self.stream.write(
            f"\r\x1b[2Kusdrig batch [{bar}] {done}/{total}, {self.failed} failed, "
            f"{rate:.2f} tasks/s, {eta}"
        )
        self.stream.flush()
        self._bar = True
