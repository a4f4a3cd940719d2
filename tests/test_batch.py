"""``usdrig batch`` and ``usdrig.api.batch``: a library at once, on a local pool and on Dask.

The batches here are small (a few models, at most two clips) and run real
worker processes: the local pool's runners are children of this process; the
Dask tests start a two-worker ``dask.distributed.LocalCluster``. A model that
hangs is a named pipe nobody writes to (reading it blocks), generated here;
a worker killed mid-task is the runner blocked on another named pipe, killed
with SIGKILL by the test.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import shutil
import signal
import threading
import time
from dataclasses import asdict, replace
from pathlib import Path

import pytest

from conftest import in_ci
from usdrig import api
from usdrig.batch import engine
from usdrig.batch.engine import Progress
from usdrig.batch.report import CSV_COLUMNS
from usdrig.batch.runner import runner_pids
from usdrig.batch.tasks import Row, expand_inputs, make_tasks, output_names, read_list, up_to_date
from usdrig.cli import main
from usdrig.core.version import __version__
from usdrig.demo import write_demo_inputs
from usdrig.errors import InputError
from usdrig.usd.schema import read_file_provenance

SHARED_MODELS = (
    "kenney-blocky/character-a.glb",
    "kenney-mini/character-male-a.glb",
    "quaternius-platformer/Bee.glb",
    "quaternius-mech/Leela.glb",
)
SHARED_CLIPS = ("cmu_12_01_walk.bvh", "bandai_kick.bvh")
# What may differ between two runs of the same task: how long it took, how much memory.
MEASURED = ("seconds", "peak_memory_mb")
POSIX_ONLY = pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="named pipes are POSIX")


def run_cli(*args: object) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    return code, out.getvalue(), err.getvalue()


def comparable(rows) -> list[dict]:
    return [{k: v for k, v in asdict(r).items() if k not in MEASURED} for r in rows]


def outputs(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.glob("*.usd*"))}


def distributed_or_skip():
    try:
        import distributed
    except ImportError:
        if in_ci():
            pytest.fail("dask.distributed is not installed; CI=true requires it (test extra)")
        pytest.skip("dask.distributed is not installed (pip install 'usdrig[cluster]')")
    return distributed


@contextlib.contextmanager
def local_cluster():
    distributed = distributed_or_skip()
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        yield cluster


@pytest.fixture(scope="module")
def demo_inputs(tmp_path_factory) -> tuple[Path, Path]:
    robot, walk = write_demo_inputs(tmp_path_factory.mktemp("demo"))
    return Path(robot), Path(walk)


@pytest.fixture()
def library(tmp_path: Path, demo_inputs, monkeypatch) -> Path:
    """A folder with robot.glb, robot2.glb (a copy), bad.glb (not a GLB) and walk.bvh; the cwd."""
    robot, walk = demo_inputs
    lib = tmp_path / "lib"
    lib.mkdir()
    shutil.copy(robot, lib / "robot.glb")
    shutil.copy(robot, lib / "robot2.glb")
    shutil.copy(walk, lib / "walk.bvh")
    (lib / "bad.glb").write_bytes(b"this is not a GLB file")
    monkeypatch.chdir(tmp_path)
    return lib


# -- units: inputs, names, report, progress ------------------------------------------------


def test_output_names_follow_the_files_and_stay_distinct(tmp_path: Path) -> None:
    names = output_names(["a/robot.glb", "b/robot.glb", "c/kick walk.bvh", "x/y/z.usda"])
    assert names == ["a_robot", "b_robot", "kick_walk", "z"]
    assert output_names(["robot.glb", "robot.usda"]) != ["robot", "robot"]
    assert len(set(output_names(["robot.glb", "robot.usda"]))) == 2


def test_inputs_expand_patterns_keep_order_and_drop_repeats(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    for name in ("b.glb", "a.glb", "sub/c.glb"):
        Path(name).parent.mkdir(exist_ok=True)
        Path(name).write_bytes(b"")
    got = expand_inputs(["b.glb", "*.glb", "**/*.glb"], "model")
    assert got == ["b.glb", "a.glb", "sub/c.glb"]
    with pytest.raises(InputError, match="matches no file"):
        expand_inputs(["*.usdz"], "model")
    with pytest.raises(InputError, match="not found"):
        expand_inputs(["nope.glb"], "model")
    with pytest.raises(InputError, match="is a folder"):
        expand_inputs(["sub"], "model")


def test_a_list_file_is_relative_to_its_folder(tmp_path: Path) -> None:
    (tmp_path / "lists").mkdir()
    lst = tmp_path / "lists" / "models.txt"
    lst.write_text("# the library\n../a.glb\n\n  /abs/b.glb  \n")
    assert read_list(lst) == [str(tmp_path / "a.glb"), "/abs/b.glb"]
    with pytest.raises(InputError, match="list file not found"):
        read_list(tmp_path / "missing.txt")


def test_an_output_that_would_be_an_input_is_refused(tmp_path: Path) -> None:
    model = tmp_path / "robot.usdc"
    model.write_bytes(b"")
    with pytest.raises(InputError, match="the output is an input file"):
        make_tasks([str(model)], [], tmp_path, fmt="usdc")
    # By another name too: the output folder holds a hard link to the model.
    (tmp_path / "out").mkdir()
    os.link(model, tmp_path / "out" / "robot.usdc")
    with pytest.raises(InputError, match="the output is an input file"):
        make_tasks([str(model)], [], tmp_path / "out", fmt="usdc")


def test_options_record_is_stable_and_tells_options_apart() -> None:
    rec = api.Options().record()
    assert json.loads(rec)["rig"]["epsilon"] == pytest.approx(0.005)
    assert api.Options(epsilon=0.005).record() == rec  # the default, given explicitly
    assert api.Options(root_motion="in-place").record() != rec
    assert api.Options(components="prims").record() != rec


def test_progress_is_a_bar_on_a_terminal_and_lines_in_a_log() -> None:
    ok = Row("a.glb", "walk.bvh", "a__walk.usdc", "ok", seconds=1.5)
    bad = Row("b.glb", "walk.bvh", "b__walk.usdc", "refused", "b.glb: not a GLB")
    log = io.StringIO()
    p = Progress(log, tty=False)
    p.started(2, 2, "2 local worker processes")
    p(ok, 1, 2)
    p(bad, 2, 2)
    lines = log.getvalue().splitlines()
    assert lines[0] == "usdrig batch: 2 tasks; running 2 on 2 local worker processes"
    assert lines[1] == "usdrig batch: [1/2] ok a.glb x walk.bvh (1.50 s)"
    assert lines[2].startswith("usdrig batch: [2/2] refused b.glb x walk.bvh")
    assert lines[2].endswith(": b.glb: not a GLB")
    term = io.StringIO()
    p = Progress(term, tty=True)
    p(ok, 1, 2)
    assert "\r" in term.getvalue() and "1/2, 0 failed" in term.getvalue()
    p(bad, 2, 2)
    text = term.getvalue()
    assert "usdrig batch: refused: b.glb x walk.bvh: b.glb: not a GLB\n" in text
    assert "2/2, 1 failed" in text and text.endswith("\n")


# -- the batch on the procedural robot --------------------------------------------------------


def test_batch_rows_report_and_provenance(library: Path) -> None:
    rows = api.batch(["lib/robot*.glb", "lib/bad.glb"], ["lib/walk.bvh"], "out", jobs=2)
    assert [(r.model, r.clip, r.output, r.status) for r in rows] == [
        ("lib/robot.glb", "lib/walk.bvh", "robot__walk.usdc", "ok"),
        ("lib/robot2.glb", "lib/walk.bvh", "robot2__walk.usdc", "ok"),
        ("lib/bad.glb", "lib/walk.bvh", "bad__walk.usdc", "refused"),
    ]
    ok = rows[0]
    assert (ok.components, ok.joints, ok.mapped, ok.frames) == (25, 23, 19, 60)
    assert ok.seconds > 0 and ok.peak_memory_mb > 50
    assert rows[2].error.startswith("lib/bad.glb: ") and "GLB" in rows[2].error
    assert sorted(p.name for p in Path("out").iterdir()) == [
        "report.csv",
        "report.json",
        "robot2__walk.usdc",
        "robot__walk.usdc",
    ]
    with open("out/report.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert tuple(table[0]) == CSV_COLUMNS
    assert [t["status"] for t in table] == ["ok", "ok", "refused"]
    assert table[0]["joints"] == "23" and table[2]["joints"] == ""
    doc = json.loads(Path("out/report.json").read_text())
    assert doc["usdrig"] == __version__
    assert doc["counts"] == {"ok": 2, "skipped": 0, "refused": 1, "failed": 0, "timed out": 0}
    assert doc["options"] == json.loads(api.Options().record())
    assert [r["status"] for r in doc["rows"]] == ["ok", "ok", "refused"]
    prov = read_file_provenance("out/robot__walk.usdc")
    assert prov.version == __version__
    assert prov.options == api.Options().record()
    assert (prov.source_model, prov.source_motion) == ("lib/robot.glb", "lib/walk.bvh")


def test_batch_output_equals_the_main_job(library: Path) -> None:
    """A batch task is the main job: same bytes as ``usdrig IN MOTION OUT`` given the same paths."""
    api.batch(["lib/robot.glb"], ["lib/walk.bvh"], "out", jobs=1, fmt="usda")
    Path("single").mkdir()
    assert run_cli("lib/robot.glb", "lib/walk.bvh", "single/robot__walk.usda", "--quiet")[0] == 0
    assert Path("out/robot__walk.usda").read_bytes() == Path("single/robot__walk.usda").read_bytes()


def test_second_run_skips_and_touching_an_input_reruns_only_its_tasks(library: Path) -> None:
    models = ["lib/robot.glb", "lib/robot2.glb"]
    first = api.batch(models, ["lib/walk.bvh"], "out", jobs=2)
    assert [r.status for r in first] == ["ok", "ok"]
    made = {p.name: p.stat().st_mtime_ns for p in Path("out").glob("*.usdc")}

    again = api.batch(models, ["lib/walk.bvh"], "out", jobs=2)
    assert [r.status for r in again] == ["skipped", "skipped"]
    assert {p.name: p.stat().st_mtime_ns for p in Path("out").glob("*.usdc")} == made
    # A skipped row keeps the counts and warnings of the run that made the output.
    assert comparable([replace(r, status="ok") for r in again]) == comparable(first)
    assert json.loads(Path("out/report.json").read_text())["counts"]["skipped"] == 2

    time.sleep(0.05)  # past the timestamp granularity of the file system
    os.utime("lib/robot2.glb")  # touched now: newer than its output
    third = api.batch(models, ["lib/walk.bvh"], "out", jobs=2)
    assert [r.status for r in third] == ["skipped", "ok"]
    assert Path("out/robot__walk.usdc").stat().st_mtime_ns == made["robot__walk.usdc"]

    # Other options: every output is out of date; --force runs everything.
    other = api.batch(models, ["lib/walk.bvh"], "out", options=api.Options(root_motion="none"))
    assert [r.status for r in other] == ["ok", "ok"]
    same = api.batch(models, ["lib/walk.bvh"], "out", options=api.Options(root_motion="none"))
    assert [r.status for r in same] == ["skipped", "skipped"]
    forced = api.batch(
        models, ["lib/walk.bvh"], "out", options=api.Options(root_motion="none"), force=True
    )
    assert [r.status for r in forced] == ["ok", "ok"]


def test_up_to_date_checks_version_options_and_sources(library: Path) -> None:
    api.batch(["lib/robot.glb"], [], "out", jobs=1)
    rec = api.Options().record()
    (task,) = make_tasks(["lib/robot.glb"], [], "out", record=rec)
    assert up_to_date(task, __version__)
    assert not up_to_date(task, "0.0.0-other")
    assert not up_to_date(
        replace(task, record=api.Options(components="prims").record()), __version__
    )
    assert not up_to_date(replace(task, model="lib/robot2.glb"), __version__)
    os.unlink(task.output)
    assert not up_to_date(task, __version__)


def _readers_of(path: Path) -> list[int]:
    """The processes (of this user) that have *path* open."""
    found = []
    for pid in (int(p) for p in os.listdir("/proc") if p.isdigit()):
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
        except OSError:
            continue
        for fd in fds:
            with contextlib.suppress(OSError):
                if os.readlink(f"/proc/{pid}/fd/{fd}") == str(path):
                    found.append(pid)
                    break
    return found


def kill_its_reader(victim: Path) -> threading.Thread:
    """Open the named pipe *victim* for writing, then SIGKILL the worker that opened it."""

    def kill() -> None:
        with open(victim, "wb"):  # returns once a worker has opened it for reading
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                pids = [p for p in _readers_of(victim.resolve()) if p != os.getpid()]
                if pids:
                    os.kill(pids[0], signal.SIGKILL)
                    return
                time.sleep(0.05)

    killer = threading.Thread(target=kill, daemon=True)
    killer.start()
    return killer


NEEDS_PROC = pytest.mark.skipif(
    not Path("/proc/self/fd").is_dir(), reason="needs /proc to find the worker"
)


@POSIX_ONLY
@NEEDS_PROC
def test_refused_hanging_and_killed_tasks_are_rows_and_the_rest_finishes(library: Path) -> None:
    hang, victim = library / "hang.glb", library / "victim.glb"
    os.mkfifo(hang)  # nobody writes: reading it blocks forever
    os.mkfifo(victim)  # the test opens it, then kills the worker reading it

    killer = kill_its_reader(victim)
    models = ["lib/victim.glb", "lib/hang.glb", "lib/robot.glb", "lib/bad.glb"]
    t0 = time.monotonic()
    code, _, err = run_cli("batch", *models, "--out", "out", "--jobs", "2", "--timeout", "8")
    took = time.monotonic() - t0
    killer.join(10)
    rows = json.loads(Path("out/report.json").read_text())["rows"]
    assert [(r["model"], r["status"]) for r in rows] == [
        ("lib/victim.glb", "failed"),
        ("lib/hang.glb", "timed out"),
        ("lib/robot.glb", "ok"),
        ("lib/bad.glb", "refused"),
    ]
    assert "killed by SIGKILL" in rows[0]["error"]
    assert rows[1]["error"] == "lib/hang.glb: no result after 8 s; the worker process was killed"
    assert code == 1
    assert "4 tasks: 1 ok, 1 refused, 1 failed, 1 timed out" in err
    assert sorted(p.name for p in Path("out").iterdir()) == [
        "report.csv",
        "report.json",
        "robot.usdc",
    ]
    assert took < 60, f"the batch took {took:.0f} s"
    assert runner_pids() == []  # the pool's workers are gone


def test_cli_exit_codes_and_bad_arguments(library: Path) -> None:
    code, _, err = run_cli("batch", "lib/robot.glb", "--out", "out", "--quiet")
    assert (code, err) == (0, "")
    assert Path("out/robot.usdc").is_file()
    code, _, err = run_cli("batch", "lib/robot.glb", "lib/bad.glb", "--out", "out", "--quiet")
    assert code == 1
    for args, message in [
        (("lib/*.usdz", "--out", "o2"), "lib/*.usdz: the model pattern matches no file"),
        (("lib/robot.glb", "--motion", "nope.bvh", "--out", "o2"), "nope.bvh: motion file not"),
        (("--out", "o2"), "no models to rig"),
        (("--list", "none.txt", "--out", "o2"), "none.txt: list file not found"),
        (("lib/robot.glb", "--out", "lib/walk.bvh"), "the output folder is a file"),
    ]:
        code, out, err = run_cli("batch", *args)
        assert code == 2, args
        assert err.count("\n") == 1 and message in err, err
        assert "Traceback" not in err
    for args in [("--jobs", "0"), ("--timeout", "-1"), ("--jobs", "2", "--scheduler", "tcp://h:1")]:
        with pytest.raises(SystemExit) as exc:
            run_cli("batch", "lib/robot.glb", "--out", "o2", *args)
        assert exc.value.code == 2
    assert not Path("o2").exists()
    assert sorted(p.name for p in library.iterdir()) == [
        "bad.glb",
        "robot.glb",
        "robot2.glb",
        "walk.bvh",
    ]


def test_api_arguments_are_checked_before_any_work(library: Path) -> None:
    for kwargs, message in [
        ({"jobs": 0}, "jobs must be"),
        ({"jobs": True}, "jobs must be"),
        ({"timeout": 0}, "timeout must be"),
        ({"jobs": 2, "scheduler": "tcp://h:1"}, "--jobs sets the local pool"),
        ({"fmt": "obj"}, "unknown output format"),
    ]:
        with pytest.raises(InputError, match=message):
            api.batch(["lib/robot.glb"], [], "o2", **kwargs)
    assert not Path("o2").exists()


def test_one_path_is_one_model_not_its_characters(library: Path) -> None:
    rows = api.batch("lib/robot.glb", "lib/walk.bvh", "out", jobs=1)
    assert [(r.model, r.clip, r.status) for r in rows] == [("lib/robot.glb", "lib/walk.bvh", "ok")]


def test_a_list_file_feeds_the_batch(library: Path) -> None:
    Path("models.txt").write_text("# robots\nlib/robot.glb\nlib/robot2.glb\n")
    code, _, _ = run_cli("batch", "--list", "models.txt", "--out", "out", "--quiet")
    assert code == 0
    assert sorted(p.name for p in Path("out").glob("*.usdc")) == ["robot.usdc", "robot2.usdc"]


# -- Dask ---------------------------------------------------------------------------------------


def test_unreachable_scheduler_is_a_bad_argument(library: Path, monkeypatch) -> None:
    distributed_or_skip()
    monkeypatch.setattr(engine, "CONNECT_TIMEOUT", "1s")
    code, _, err = run_cli(
        "batch", "lib/robot.glb", "--out", "o2", "--scheduler", "tcp://127.0.0.1:9"
    )
    assert code == 2
    assert "cannot reach the Dask scheduler" in err and err.count("\n") == 1
    assert not Path("o2").exists()


@POSIX_ONLY
@NEEDS_PROC
def test_local_cluster_gives_the_local_pools_rows_and_bytes(library: Path) -> None:
    os.mkfifo(library / "hang.glb")
    os.mkfifo(library / "victim.glb")
    models = ["lib/robot.glb", "lib/bad.glb", "lib/hang.glb", "lib/victim.glb"]
    killer = kill_its_reader(library / "victim.glb")
    local = api.batch(models, ["lib/walk.bvh"], "local", jobs=2, timeout=6)
    killer.join(10)
    with local_cluster() as cluster:
        killer = kill_its_reader(library / "victim.glb")
        code, _, err = run_cli(
            "batch", *models, "--motion", "lib/walk.bvh", "--out", "dask", "--timeout", "6",
            "--scheduler", cluster.scheduler_address,
        )  # fmt: skip
        assert code == 1, err
        assert f"on Dask scheduler {cluster.scheduler_address} (2 workers, 2 threads)" in err
    killer.join(10)
    on_dask = json.loads(Path("dask/report.json").read_text())["rows"]
    assert [r["status"] for r in on_dask] == ["ok", "refused", "timed out", "failed"]
    assert "killed by SIGKILL" in on_dask[3]["error"]
    assert comparable(local) == [
        {k: v for k, v in r.items() if k not in MEASURED} | {"warnings": tuple(r["warnings"])}
        for r in on_dask
    ]
    assert outputs(Path("local")) == outputs(Path("dask"))
    assert list(outputs(Path("local"))) == ["robot__walk.usdc"]


# -- shared models ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def shared_batches(shared_data: Path, tmp_path_factory) -> dict:
    """The same batch of shared models times two clips on the local pool and on a LocalCluster."""
    meshes, clips = shared_data / "meshes", shared_data / "motion" / "clips"
    models = [str(meshes / m) for m in SHARED_MODELS]
    motions = [str(clips / c) for c in SHARED_CLIPS]
    root = tmp_path_factory.mktemp("shared-batch")
    local = api.batch(models, motions, root / "local", jobs=2)
    with local_cluster() as cluster:
        on_dask = api.batch(models, motions, root / "dask", scheduler=cluster)
    return {"root": root, "local": local, "dask": on_dask, "models": models, "clips": motions}


def test_shared_models_on_a_local_pool(shared_batches: dict) -> None:
    rows = shared_batches["local"]
    assert len(rows) == len(SHARED_MODELS) * len(SHARED_CLIPS)
    assert [r.status for r in rows] == ["ok"] * len(rows), [r.error for r in rows]
    assert [(r.model, r.clip) for r in rows] == [
        (m, c) for m in shared_batches["models"] for c in shared_batches["clips"]
    ]
    assert all(r.joints > 1 and r.mapped > 1 and r.frames > 1 for r in rows)
    assert len(outputs(shared_batches["root"] / "local")) == len(rows)


def test_shared_models_on_a_local_cluster_are_identical(shared_batches: dict) -> None:
    root = shared_batches["root"]
    assert comparable(shared_batches["dask"]) == comparable(shared_batches["local"])
    assert outputs(root / "dask") == outputs(root / "local")
    rerun = api.batch(shared_batches["models"], shared_batches["clips"], root / "local", jobs=2)
    assert {r.status for r in rerun} == {"skipped"}


def test_read_limits_and_confinement_reach_every_task(tmp_path: Path, demo_inputs) -> None:
    """The batch reads as the main job does: its limits apply in each worker."""
    from usdrig.io.options import ReadOptions

    robot, walk = demo_inputs
    opts = api.Options(read=ReadOptions(max_triangles=10))
    rows = api.batch([robot], [walk], tmp_path / "out", options=opts, jobs=1)
    assert [r.status for r in rows] == ["refused"]
    assert "over the limit of 10" in rows[0].error
    assert not (tmp_path / "out" / "robot__walk.usdc").exists()
