"""One task in a worker process of its own, so that a hang or a crash costs one row.

:func:`run_isolated` is the one task function of a batch: the local pool and a
Dask cluster both call it (in a thread of the batch's process, or in a Dask
worker). It hands the task to a *runner*, a long-lived ``python -m
usdrig.batch.runner`` process owned by the calling thread, and waits for the
answer:

- the task's work raises a :class:`~usdrig.errors.InputError`: ``refused``,
  another error: ``failed``, each with its one-line message;
- the runner does not answer within the timeout: it is killed (``timed out``);
- the runner dies (a crash, the OOM killer, a ``kill``): ``failed``, naming
  the signal or exit code and the last line it wrote to stderr.

A killed or dead runner is replaced at the thread's next task; whatever temporary
file it was writing (``usd.stage.save_stage`` writes ``.NAME.*`` beside the
output, then renames it) is removed, so no partial output remains.

The runner keeps its imports between tasks (``import usdrig.api`` is about a
second), so a task costs its own work plus a pickle round trip. Messages on
its stdin and stdout are pickles, each after an 8-byte length; the runner
sends its own stdout to stderr so that nothing else reaches the channel.

Runners run side by side, so each gets ``OMP_NUM_THREADS``,
``OPENBLAS_NUM_THREADS`` and ``MKL_NUM_THREADS`` of 1 unless the environment
sets them (Dask's nanny does the same for its workers).

Peak memory: on Linux the runner resets its resident high-water mark
(``/proc/self/clear_refs``) before each task and reads ``VmHWM`` after it;
elsewhere it reports ``ru_maxrss``, the process's peak so far.
"""

from __future__ import annotations

import atexit
import contextlib
import glob
import os
import pickle
import queue
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import IO

from usdrig.batch.tasks import Row, Task
from usdrig.errors import InputError, UsdrigError

__all__ = ["Runner", "close_orphans", "close_runners", "run_isolated", "runner_pids"]

_HEADER = struct.Struct("<Q")
# How long a fresh runner may take to start and import the work's module.
STARTUP_SECONDS = 300.0
_READY = "ready"
# Runners work side by side, one a core: numerical libraries get one thread each
# instead of a pool per core in every runner.
ONE_THREAD = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _send(stream: IO[bytes], obj: object) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_HEADER.pack(len(data)) + data)
    stream.flush()


def _receive(stream: IO[bytes]) -> object | None:
    head = stream.read(_HEADER.size)
    if len(head) < _HEADER.size:
        return None
    (n,) = _HEADER.unpack(head)
    data = stream.read(n)
    if len(data) < n:
        return None
    return pickle.loads(data)


# -- inside the runner process ------------------------------------------------------------


def _reset_peak() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def _peak_mb(reset: bool) -> float | None:
    if reset:
        try:
            with open("/proc/self/status") as fh:
                for line in fh:
                    if line.startswith("VmHWM:"):
                        return round(int(line.split()[1]) / 1024.0, 1)
        except (OSError, ValueError, IndexError):
            pass
    try:
        import resource
    except ImportError:  # Windows
        return None
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return round(peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0, 1)


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, UsdrigError):
        return exc.one_line()
    text = " ".join(str(exc).split())
    return f"internal error: {type(exc).__name__}: {text}" if text else type(exc).__name__


def execute(work: Callable[[Task], dict], task: Task) -> Row:
    """Run *work* on *task* here, in this process; the row it makes (never raises)."""
    name = os.path.basename(task.output)
    reset = _reset_peak()
    t0 = time.perf_counter()
    try:
        os.chdir(task.cwd)
    except OSError:
        row = Row(
            task.model,
            task.clip,
            name,
            "refused",
            f"{task.cwd}: the batch's folder is not visible to this worker; "
            "give absolute paths on a file system every worker shares",
        )
        return replace(row, peak_memory_mb=_peak_mb(reset))
    try:
        counts = work(task)
    except InputError as exc:
        row = Row(task.model, task.clip, name, "refused", exc.one_line())
    except Exception as exc:  # every other failure is a row, never the batch's end
        row = Row(task.model, task.clip, name, "failed", _one_line(exc))
    else:
        row = Row(
            task.model,
            task.clip,
            name,
            "ok",
            components=counts.get("components"),
            joints=counts.get("joints"),
            mapped=counts.get("mapped"),
            frames=counts.get("frames"),
            warnings=tuple(counts.get("warnings", ())),
        )
    seconds = round(time.perf_counter() - t0, 3)
    return replace(row, seconds=seconds, peak_memory_mb=_peak_mb(reset))


def main(argv: list[str] | None = None) -> int:
    """The runner: import the modules named in *argv*, then run tasks until stdin closes."""
    channel = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything printed, from Python or from C, goes to stderr
    sys.stdout = sys.stderr
    requests = sys.stdin.buffer
    for module in argv if argv is not None else sys.argv[1:]:
        __import__(module)
    _send(channel, _READY)
    while True:
        msg = _receive(requests)
        if msg is None:
            return 0
        work, task = msg
        _send(channel, execute(work, task))


# -- in the process that owns the runner --------------------------------------------------


def _package_root() -> str:
    """The folder this usdrig is imported from, so that a runner runs the same code."""
    return str(Path(__file__).resolve().parent.parent.parent)


class Runner:
    """A runner process and the thread that reads its answers."""

    def __init__(self) -> None:
        self.proc: subprocess.Popen[bytes] | None = None
        self._answers: queue.Queue[object] = queue.Queue()
        self._log: IO[bytes] | None = None
        self._modules: tuple[str, ...] = ()
        self.owner = threading.current_thread()

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    def _start(self, modules: tuple[str, ...]) -> None:
        env = dict(os.environ)
        root = _package_root()
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        for name in ONE_THREAD:  # as Dask's nanny does for its workers, unless set already
            env.setdefault(name, "1")
        self._log = tempfile.TemporaryFile()
        self._answers = queue.Queue()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "usdrig.batch.runner", *modules],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._log,
            env=env,
        )
        self._modules = modules
        with _ALL_LOCK:
            _ALL.add(self)
        answers, out = self._answers, self.proc.stdout

        def read() -> None:
            while True:
                try:
                    msg = _receive(out)
                except Exception:  # a torn pickle: the process is going down
                    msg = None
                answers.put(msg)
                if msg is None:
                    return

        threading.Thread(target=read, name=f"usdrig-runner-{self.proc.pid}", daemon=True).start()
        ready = self._wait(STARTUP_SECONDS)
        if ready != _READY:
            why = self._death() if ready is None else "it did not start in time"
            self.stop()
            raise RuntimeError(f"a batch worker process could not start: {why}")

    def _wait(self, timeout: float | None) -> object:
        try:
            return self._answers.get(timeout=timeout)
        except queue.Empty:
            return _TIMEOUT

    def _death(self) -> str:
        """Why the runner died: its signal or exit code and its last line on stderr."""
        assert self.proc is not None
        try:
            code = self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            code = None
        if code is None:
            how = "stopped answering"
        elif code < 0:
            try:
                how = f"was killed by {signal.Signals(-code).name}"
            except ValueError:
                how = f"was killed by signal {-code}"
        else:
            how = f"exited with code {code}"
        last = ""
        if self._log is not None:
            self._log.seek(0, os.SEEK_END)
            size = self._log.tell()
            self._log.seek(max(0, size - 4096))
            lines = self._log.read().decode("utf-8", "replace").strip().splitlines()
            last = lines[-1].strip() if lines else ""
        return f"the worker process {how}" + (f" (last words: {last})" if last else "")

    def stop(self) -> None:
        """End the runner: close its stdin (it exits), kill it if it does not."""
        proc, self.proc = self.proc, None
        with _ALL_LOCK:
            _ALL.discard(self)
        if proc is not None:
            with contextlib.suppress(OSError):
                proc.stdin.close()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if self._log is not None:
            self._log.close()
            self._log = None

    def _kill(self) -> None:
        if self.proc is not None:
            with contextlib.suppress(OSError):
                self.proc.kill()
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(timeout=10)
        self.stop()

    def run(self, work: Callable[[Task], dict], task: Task, timeout: float | None) -> Row:
        """Run *task* in the runner (started if needed); the row, whatever happens."""
        name = os.path.basename(task.output)
        modules = (work.__module__,)
        if self.proc is not None and (self.proc.poll() is not None or modules != self._modules):
            self.stop()
        if self.proc is None:
            self._start(modules)
        assert self.proc is not None
        t0 = time.perf_counter()
        try:
            _send(self.proc.stdin, (work, task))
            answer = self._wait(timeout)
        except (BrokenPipeError, OSError):
            answer = None
        seconds = round(time.perf_counter() - t0, 3)
        if isinstance(answer, Row):
            return answer
        if answer is _TIMEOUT:
            self._kill()
            _remove_partial(task.output)
            return Row(
                task.model,
                task.clip,
                name,
                "timed out",
                f"{task.model}: no result after {timeout:g} s; the worker process was killed",
                seconds=seconds,
            )
        why = self._death()
        self.stop()
        _remove_partial(task.output)
        return Row(task.model, task.clip, name, "failed", f"{task.model}: {why}", seconds=seconds)


_TIMEOUT = object()


def _remove_partial(output: str) -> None:
    """Remove the temporary files a killed writer of *output* may have left beside it."""
    p = Path(output)
    for tmp in glob.glob(os.path.join(glob.escape(str(p.parent)), f".{glob.escape(p.stem)}.*")):
        if tmp.endswith(p.suffix):
            with contextlib.suppress(OSError):
                os.unlink(tmp)


_LOCAL = threading.local()
_ALL: set[Runner] = set()  # the runners with a live process
_ALL_LOCK = threading.Lock()


def _thread_runner() -> Runner:
    runner = getattr(_LOCAL, "runner", None)
    if runner is None:
        runner = _LOCAL.runner = Runner()
    return runner


def run_isolated(work: Callable[[Task], dict], task: Task, timeout: float | None = None) -> Row:
    """The batch's task function: *work* on *task* in this thread's runner process.

    *work* must be importable by name (a module-level function): it travels
    as a pickle. Never raises for what happens in the task; the row says.
    """
    return _thread_runner().run(work, task, timeout)


def runner_pids() -> list[int]:
    """The process ids of this process's live runners (for tests and diagnostics)."""
    with _ALL_LOCK:
        return [r.pid for r in _ALL if r.pid is not None]


def close_runners() -> None:
    """Stop every runner this process started (the local pool does at the end of a batch)."""
    with _ALL_LOCK:
        runners = list(_ALL)
    for r in runners:
        r.stop()


def close_orphans() -> None:
    """Stop the runners whose thread has ended (a local pool's, once it is shut down)."""
    with _ALL_LOCK:
        runners = [r for r in _ALL if not r.owner.is_alive()]
    for r in runners:
        r.stop()


atexit.register(close_runners)


if __name__ == "__main__":
    sys.exit(main())
