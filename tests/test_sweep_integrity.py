"""Data integrity and faults of vsc sweep.

The output lock, exactly-once rows, lost clusters, run timeouts, labels of table axes,
corrupt parts, unwritable outputs. Sweeps run on a module-wide real
``distributed.LocalCluster`` (two single-threaded worker processes) or on real
``dask scheduler`` / ``dask worker`` processes on 127.0.0.1; every ``vsc sweep`` that must
be a separate process is a real ``python -m vsc`` subprocess. The runs are a few ms of
the fig2 references under a zero-order hold, so that hundreds of them take seconds.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from vsc.exceptions import (
    ClusterError,
    OutputLocationError,
    OutputNotOursError,
    ScenarioError,
    StudyLockedError,
    StudyOutputWarning,
)
from vsc.scenario import Scenario, run_scenario
from vsc.sweep import load_study, plot_study, read_runs, run_study
from vsc.sweep.lock import LOCK_FILE, OutputLock, read_lock
from vsc.sweep.runner import (
    CORRUPT_SUFFIX,
    RUNS_DIR,
    SweepProgress,
    _tasks,
    default_run_timeout,
    row_schema,
)
from vsc.sweep.worker import execute_run

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT),
                                                   os.environ.get("PYTHONPATH", "")]))
#: Columns that differ between two correct sweeps of one study (who and how fast).
TIMING = {"worker", "run_time", "cpu_time", "wall_time", "compile_time"}

SMALL = """\
name = "small"
scenario = "fig2_sampled"
repeats = 2

[set]
"simulation.duration" = 0.004

[axes]
controller = [{ type = "dynamic_fl", gains = "paper" }, { type = "motor_pd" }]
"plant.motor_inertia" = { low = 0.9, high = 1.1, samples = 4, method = "lhs" }
"""

#: Runs of MANY: 50 joint samples x 2 repeats (scripts/sweep_faults.py runs the 300-run
#: study of the issue, 5 tries; the properties here hold at any count that leaves parts to
#: write after the resume starts).
MANY_RUNS = 100
MANY = f"""\
name = "many"
scenario = "fig2_sampled"
repeats = 2

[set]
"simulation.duration" = 0.002

[axes]
"plant.motor_inertia" = {{ low = 0.9, high = 1.1, samples = {MANY_RUNS // 2}, method = "lhs" }}
"""

LABELS = """\
name = "labels"
scenario = "fig2_sampled"

[set]
"simulation.duration" = 0.004

[axes]
controller = { values = [{ type = "dynamic_fl", gains = "paper" }, { type = "dynamic_fl", \
gains = { method = "care", convention = "standard" } }], labels = ["paper", "care_standard"] }
"plant.link_mass" = [0.9, 1.1]
"plant.motor_inertia" = [1.0]
"""


def write(folder: Path, text: str, name: str = "study.toml") -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def content_hash(out: Path) -> str:
    """sha256 of the rows sorted by run id, without the columns of who and how fast."""
    rows = sorted(read_runs(out).to_pylist(), key=lambda r: r["run_id"])
    clean = [{k: (None if isinstance(v, float) and math.isnan(v) else v)
              for k, v in sorted(r.items()) if k not in TIMING} for r in rows]
    return hashlib.sha256(json.dumps(clean, sort_keys=True).encode()).hexdigest()


def raw_ids(out: Path) -> list[str]:
    """Every run id in every part (duplicates included)."""
    ids: list[str] = []
    for part in sorted((out / RUNS_DIR).glob("part-*.parquet")):
        ids += pq.read_table(part, columns=["run_id"]).column("run_id").to_pylist()
    return ids


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    import logging

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address="127.0.0.1:0", host="127.0.0.1",
                                  silence_logs=logging.ERROR,
                                  env={"PYTHONPATH": ENV["PYTHONPATH"]}) as local:
        with distributed.Client(local) as client:
            yield local, client


def _clean(client, folder: Path, text: str):
    study = load_study(write(folder, text))
    out = folder / "out"
    summary = run_study(study, out, client=client, progress=False, batch_size=4)
    assert summary.done == study.run_count and summary.errors == 0
    return out, study, content_hash(out)


@pytest.fixture(scope="module")
def clean_small(cluster, tmp_path_factory):
    """A clean sweep of SMALL: its folder, study and content hash."""
    return _clean(cluster[1], tmp_path_factory.mktemp("clean_small"), SMALL)


@pytest.fixture(scope="module")
def clean_many(cluster, tmp_path_factory):
    """A clean sweep of MANY (:data:`MANY_RUNS` runs): its folder, study and content hash."""
    return _clean(cluster[1], tmp_path_factory.mktemp("clean_many"), MANY)


def copy_output(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def partial_output(src: Path, dst: Path, drop: int) -> Path:
    """A copy of a finished output without its last parts of >= ``drop`` rows in all."""
    copy_output(src, dst)
    parts = sorted((dst / RUNS_DIR).glob("part-*.parquet"))
    while drop > 0:
        part = parts.pop()
        drop -= pq.read_metadata(part).num_rows
        part.unlink()
    return dst


def vsc(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "vsc", *args], env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


#: ``python -m vsc ARGS`` that imports vsc first, writes ``<argv[1]>.ready`` and waits for
#: the file argv[1] before it runs (so that its start-up overlaps other work); the file
#: holds a JSON list of further arguments (known only then, e.g. a scheduler's address).
_AT_START = """
import json, os, sys, time
from vsc.__main__ import main
import vsc.sweep.cli, distributed
start = sys.argv[1]
open(start + ".ready", "w").close()
while not os.path.exists(start):
    time.sleep(0.005)
with open(start) as f:
    sys.exit(main(sys.argv[2:] + json.load(f)))
"""


def vsc_at_start(start: Path, *args: str) -> subprocess.Popen:
    """A ``vsc ARGS`` process started now that runs once ``start`` exists (see _AT_START)."""
    return subprocess.Popen([sys.executable, "-c", _AT_START, str(start), *args], env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def go(start: Path, process: subprocess.Popen, args: tuple[str, ...] = (),
       timeout: float = 120) -> None:
    """Let a :func:`vsc_at_start` process run, with ``args`` more, once it is ready."""
    deadline = time.monotonic() + timeout
    while not Path(f"{start}.ready").exists():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.01)
    partial = start.with_name(start.name + ".tmp")
    partial.write_text(json.dumps(list(args)))
    partial.replace(start)


def error_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("vsc: error:")]


# --------------------------------------------------------------------------------------
# The lock and exactly-once rows.
# --------------------------------------------------------------------------------------


def test_two_concurrent_resumes_give_each_row_once(tmp_path, cluster, clean_many):
    """Two `vsc sweep --resume` into one folder at once (:data:`MANY_RUNS` runs, two tries).

    The second is refused with one line naming the first (exit 2); the first ends with
    every row, no duplicate, and the content hash of a clean sweep. The output to resume
    is a clean one without its last 20 rows (two batches of 10 at least).
    """
    local, _ = cluster
    src, _, reference = clean_many
    path = write(tmp_path, MANY)
    for attempt in range(2):
        out = partial_output(src, tmp_path / f"out{attempt}", drop=20)
        assert len(raw_ids(out)) <= MANY_RUNS - 20
        args = ["sweep", str(path), "--out", str(out), "--scheduler",
                local.scheduler_address, "--resume", "--batch", "10", "--no-progress"]
        start = tmp_path / f"start{attempt}"
        second = vsc_at_start(start, *args)  # imports while the first starts
        first = vsc(*args)
        deadline = time.monotonic() + 120
        while (read_lock(out) or {}).get("pid") != first.pid:
            assert first.poll() is None, first.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.02)
        os.kill(first.pid, signal.SIGSTOP)  # it holds the lock while the second runs
        try:
            go(start, second)
            _, stderr = second.communicate(timeout=120)
        finally:
            os.kill(first.pid, signal.SIGCONT)
        assert second.returncode == 2, stderr
        assert stderr.strip().splitlines() == error_lines(stderr)
        assert len(error_lines(stderr)) == 1
        assert f"pid {first.pid} on host {socket.gethostname()}" in stderr
        assert "another sweep writes into it" in stderr
        _, stderr = first.communicate(timeout=300)
        assert first.returncode == 0, stderr
        ids = raw_ids(out)
        assert len(ids) == MANY_RUNS and len(set(ids)) == MANY_RUNS
        assert content_hash(out) == reference
        assert not (out / LOCK_FILE).exists()  # released at the end


def test_stale_lock_of_a_dead_sweep_is_taken_over_with_a_note(tmp_path, clean_small, cluster):
    """A lock of a process that no longer runs on this host is taken over, with a note.

    A lock naming another host is refused, with the file to remove.
    """
    _, client = cluster
    src, study, reference = clean_small
    out = copy_output(src, tmp_path / "out")
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (out / LOCK_FILE).write_text(json.dumps({"host": socket.gethostname(), "pid": dead.pid,
                                             "token": "dead", "started": 0}))
    notes: list[str] = []
    summary = run_study(study, out, client=client, progress=False, resume=True,
                        note=notes.append)
    assert summary.done == 0 and summary.skipped == 16
    assert any(f"took over the stale lock of pid {dead.pid}" in n for n in notes), notes
    assert not (out / LOCK_FILE).exists()
    (out / LOCK_FILE).write_text(json.dumps({"host": "elsewhere.example", "pid": 1,
                                             "token": "x", "started": 0}))
    with pytest.raises(StudyLockedError, match="elsewhere.example.*remove the file") as info:
        run_study(study, out, client=client, progress=False, resume=True)
    assert info.value.holder["host"] == "elsewhere.example"
    assert content_hash(out) == reference


def test_a_held_lock_refuses_resume_and_force_before_touching_rows(tmp_path, clean_small,
                                                                  cluster):
    """While a lock is held (here by this process), --resume and --force are refused."""
    _, client = cluster
    src, study, reference = clean_small
    out = copy_output(src, tmp_path / "out")
    before = sorted(p.name for p in (out / RUNS_DIR).iterdir())
    with OutputLock(out):
        for kw in ({"resume": True}, {"force": True}):
            with pytest.raises(StudyLockedError, match=f"pid {os.getpid()}"):
                run_study(study, out, client=client, progress=False, **kw)
    assert sorted(p.name for p in (out / RUNS_DIR).iterdir()) == before
    assert content_hash(out) == reference


def test_duplicate_rows_are_read_once_with_a_warning_and_resume_removes_them(
        tmp_path, clean_small, cluster):
    """Duplicate run ids are read once with a StudyOutputWarning; --resume removes them.

    The duplicates are a part copied under another name, as an unlocked writer left them.
    """
    _, client = cluster
    src, study, reference = clean_small
    out = copy_output(src, tmp_path / "out")
    first = sorted((out / RUNS_DIR).glob("part-*.parquet"))[0]
    shutil.copy(first, out / RUNS_DIR / "part-000099.parquet")
    with pytest.warns(StudyOutputWarning, match="appear in more than one row"):
        assert read_runs(out).num_rows == 16
    assert len(raw_ids(out)) > 16
    notes: list[str] = []
    run_study(study, out, client=client, progress=False, resume=True, note=notes.append)
    assert len(raw_ids(out)) == 16 and any("removed" in n for n in notes)
    assert content_hash(out) == reference


# --------------------------------------------------------------------------------------
# Infrastructure failures are not results.
# --------------------------------------------------------------------------------------


def _rewrite_rows(part: Path, status: str, error: str) -> int:
    """Turn the rows of a part into rows of another status (as an older vsc wrote them)."""
    table = pq.read_table(part)
    rows = table.to_pylist()
    for row in rows:
        row.update(status=status, error=error, q_max=None)
    pq.write_table(pa.Table.from_pylist(rows, schema=table.schema), part)
    return len(rows)


def test_infrastructure_error_rows_are_rerun_and_bug_rows_only_with_retry_errors(
        tmp_path, clean_small, cluster):
    """`error` rows of a lost connection are rerun by --resume; others by --retry-errors.

    Such rows are what older vsc versions wrote for a lost scheduler. Each rerun row
    replaces the old one (no duplicate), and the table then equals a clean one.
    """
    _, client = cluster
    src, study, reference = clean_small
    out = copy_output(src, tmp_path / "out")
    parts = sorted((out / RUNS_DIR).glob("part-*.parquet"))
    infra = _rewrite_rows(parts[0], "error", "CommClosedError: in <TCP (closed)>: Stream "
                          "is closed")
    bugs = _rewrite_rows(parts[1], "error", "RuntimeError: a bug")
    summary = run_study(study, out, client=client, progress=False, resume=True)
    assert summary.done == infra and summary.skipped == 16 - infra
    rows = read_runs(out).to_pylist()
    assert sum(r["status"] == "error" for r in rows) == bugs
    summary = run_study(study, out, client=client, progress=False, resume=True,
                        retry_errors=True)
    assert summary.done == bugs
    ids = raw_ids(out)
    assert len(ids) == len(set(ids)) == 16
    assert content_hash(out) == reference


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@contextlib.contextmanager
def dask_cluster(folder: Path, env: dict[str, str] | None = None):
    """A real `dask scheduler` and one `dask worker` on 127.0.0.1 (their processes).

    ``env``: the environment of both (default :data:`ENV`).
    """
    env = ENV if env is None else env
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    with open(folder / "scheduler.log", "a") as slog, open(folder / "worker.log", "a") as wlog:
        scheduler = subprocess.Popen(["dask", "scheduler", "--host", "127.0.0.1", "--port",
                                      str(port), "--dashboard-address", "127.0.0.1:0"],
                                     env=env, stdout=slog, stderr=subprocess.STDOUT)
        worker = subprocess.Popen(["dask", "worker", address, "--nthreads", "1",
                                   "--nworkers", "1", "--host", "127.0.0.1",
                                   "--no-dashboard", "--death-timeout", "60"], env=env,
                                  stdout=wlog, stderr=subprocess.STDOUT)
        try:
            yield address, scheduler, worker
        finally:
            for proc in (worker, scheduler):
                if proc.poll() is None:
                    proc.kill()
                proc.wait(timeout=30)


def test_kill_9_of_the_scheduler_stops_the_sweep_and_resume_completes(tmp_path, clean_many):
    """A kill -9 of a real `dask scheduler` mid-sweep: one line, exit 2, no `error` row.

    After a restart of the cluster, --resume ends with every run ok and the content
    hash of a clean sweep. The sweep killed is the resume of a clean output without its
    last 40 rows (8 parts of 5: it is killed after 2).
    """
    src, _, reference = clean_many
    path = write(tmp_path, MANY)
    out = partial_output(src, tmp_path / "out", drop=40)
    before = len(list((out / RUNS_DIR).glob("part-*.parquet")))
    start = tmp_path / "start-sweep"
    sweep = vsc_at_start(start, "sweep", str(path), "--out", str(out), "--batch", "5",
                         "--no-progress", "--worker-timeout", "300", "--resume")
    with dask_cluster(tmp_path) as (address, scheduler, _):
        go(start, sweep, ("--scheduler", address))
        deadline = time.monotonic() + 300
        while len(list((out / RUNS_DIR).glob("part-*.parquet"))) < before + 2:
            assert sweep.poll() is None, sweep.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.01)
        os.kill(scheduler.pid, signal.SIGKILL)
        _, stderr = sweep.communicate(timeout=120)
    assert sweep.returncode == 2, stderr
    assert len(error_lines(stderr)) == 1 and "Traceback" not in stderr, stderr
    assert f"cluster {address}: the scheduler is gone" in stderr and "--resume" in stderr
    kept = read_runs(out).to_pylist()
    assert MANY_RUNS - 40 < len(kept) < MANY_RUNS and all(r["status"] == "ok" for r in kept)
    start = tmp_path / "start-resume"
    resume = vsc_at_start(start, "sweep", str(path), "--out", str(out), "--resume",
                          "--no-progress", "--worker-timeout", "300")
    with dask_cluster(tmp_path) as (address, _, _):
        go(start, resume, ("--scheduler", address))
        _, stderr = resume.communicate(timeout=300)
    assert resume.returncode == 0, stderr
    rows = read_runs(out).to_pylist()
    assert len(rows) == MANY_RUNS and all(r["status"] == "ok" for r in rows)
    assert len(raw_ids(out)) == MANY_RUNS
    assert content_hash(out) == reference


def _cache_files(folder: Path) -> dict[str, int]:
    """Every numba index and data file under ``folder``: relative path -> mtime [ns]."""
    return {p.relative_to(folder).as_posix(): p.stat().st_mtime_ns
            for p in folder.rglob("*") if p.suffix in (".nbi", ".nbc")}


def test_remote_worker_loads_the_kernels_the_client_put_in_a_shared_cache(tmp_path):
    """The cluster route of docs/studies.md: one NUMBA_CACHE_DIR for the client and workers.

    The client's compile-first fills a shared cache folder (here: the kernels the test
    process compiled or loaded for the study's law, copied there, then `vsc sweep
    --compile-first` with NUMBA_CACHE_DIR = that folder); a `dask worker` process
    started with the same NUMBA_CACHE_DIR then runs the study and compiles nothing: numba
    counts only cache loads in it, and no cache file is added or rewritten.
    """
    distributed = pytest.importorskip("distributed")
    from vsc import _numba_cache as nc
    from vsc.sweep import compile_study

    text = SMALL.replace("repeats = 2", "repeats = 1").replace(
        ', { type = "motor_pd" }', "").replace("samples = 4", "samples = 2")
    path = write(tmp_path, text)
    study = load_study(path)
    assert study.run_count == 2
    compile_study(study)  # this process: compiles or loads the law's kernels
    shared = tmp_path / "shared-cache"
    shutil.copytree(nc._root(), shared / "vsc" / nc.source_key(),
                    ignore=shutil.ignore_patterns(nc.MARKER))
    env = dict(ENV, NUMBA_CACHE_DIR=str(shared), VSC_NO_PRECOMPILE="1")
    before = _cache_files(shared)
    assert before
    out = tmp_path / "out"
    with dask_cluster(tmp_path, env) as (address, _, worker):
        sweep = subprocess.run([sys.executable, "-m", "vsc", "sweep", str(path), "--out",
                                str(out), "--scheduler", address, "--compile-first",
                                "--no-progress", "--worker-timeout", "120"], env=env,
                               capture_output=True, text=True, timeout=600)
        assert sweep.returncode == 0, sweep.stderr
        with distributed.Client(address, timeout=60) as client:
            counts = client.run(nc.cache_counts)
        assert worker.poll() is None
    rows = read_runs(out).to_pylist()
    assert len(rows) == 2 and all(r["status"] == "ok" for r in rows)
    assert len({r["worker"] for r in rows}) == 1
    [(_, count)] = counts.items()
    assert count["compiled"] == 0 and count["loaded"] > 0, count
    assert _cache_files(shared) == before  # neither the client nor the worker compiled


def test_a_scheduler_without_workers_is_reported_after_the_timeout(tmp_path, capsys):
    """A scheduler with no workers: one line after --worker-timeout, exit 2, no output."""
    distributed = pytest.importorskip("distributed")
    from vsc.__main__ import main

    path = write(tmp_path, SMALL)
    out = tmp_path / "out"
    with distributed.LocalCluster(n_workers=0, host="127.0.0.1",
                                  dashboard_address="127.0.0.1:0") as empty:
        assert main(["sweep", str(path), "--out", str(out), "--scheduler",
                     empty.scheduler_address, "--worker-timeout", "1", "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert "has no workers after 1 s" in err and len(error_lines(err)) == 1
        assert not out.exists()
        with pytest.raises(ClusterError) as info:
            run_study(load_study(path), out, scheduler=empty.scheduler_address,
                      worker_timeout=0.5, progress=False)
    assert info.value.address.startswith("tcp://127.0.0.1:")


# --------------------------------------------------------------------------------------
# Per-run timeout.
# --------------------------------------------------------------------------------------


def test_a_run_longer_than_its_timeout_is_a_timeout_row():
    """A run still going after its timeout [s] of wall time is a `timeout` row.

    The row says why and has no metrics; a run within its timeout is unaffected.
    """
    study = load_study("control_rate")
    task = next(_tasks(study, iter(study.runs())))
    task["scenario"]["simulation"]["duration"] = 0.01
    task["timeout"] = None
    warm = execute_run(task)  # compiles (or loads) the kernels
    assert warm["status"] == "ok"
    task["scenario"]["simulation"]["duration"] = 60.0
    task["timeout"] = 0.3
    row = execute_run(task)
    assert row["status"] == "timeout", row["error"]
    assert "--run-timeout" in row["error"] and row.get("q_max") is None
    assert not row["diverged"]
    task["scenario"]["simulation"]["duration"] = 0.01
    task["timeout"] = 600.0
    assert execute_run(task)["q_max"] == warm["q_max"]


def test_default_run_timeout_grows_with_the_duration(tmp_path):
    """The default timeout is 600 s + 300 s per simulated second of each run."""
    assert default_run_timeout(2.0) == 1200.0
    study = load_study(write(tmp_path, SMALL))
    task = next(_tasks(study, iter(study.runs())))
    assert task["timeout"] == default_run_timeout(0.004)
    assert next(_tasks(study, iter(study.runs()), 5.0))["timeout"] == 5.0


# --------------------------------------------------------------------------------------
# Labels of table-valued axes.
# --------------------------------------------------------------------------------------


def test_table_axis_keeps_type_and_label_and_plots_by_label(tmp_path, cluster):
    """Two dynamic_fl tables with labels: `controller` the type, `controller_label` the label.

    Each row's metrics are those of a direct run of its label's scenario, and the plots
    draw one heat map per label.
    """
    _, client = cluster
    study = load_study(write(tmp_path, LABELS))
    out = tmp_path / "out"
    run_study(study, out, client=client, progress=False)
    rows = read_runs(out).to_pylist()
    assert {r["controller"] for r in rows} == {"dynamic_fl"}
    assert sorted(r["controller_label"] for r in rows) == ["care_standard"] * 2 + ["paper"] * 2
    run = next(r for r in study.runs() if r.columns["controller_label"] == "care_standard")
    direct = run_scenario(Scenario.from_dict(study.scenario_data(run), study.scenario.path))
    row = next(r for r in rows if r["run_id"] == run.run_id)
    assert row["controller_label"] == "care_standard"
    assert row["q_max"] == direct.max_error()["q"]
    names = sorted(p.name for p in plot_study(out, study))
    assert names == ["q_max_heatmap_care_standard.png", "q_max_heatmap_paper.png",
                     "q_max_vs_axes.png"]


def test_tables_of_one_type_without_labels_stay_apart_and_repeated_labels_are_refused(
        tmp_path):
    """Unlabelled tables of one type get distinct labels (their JSON); repeated labels fail."""
    text = LABELS.replace(', labels = ["paper", "care_standard"]', "")
    study = load_study(write(tmp_path, text))
    labels = {r.columns["controller_label"] for r in study.runs()}
    assert len(labels) == 2 and all(label.startswith("{") for label in labels)
    assert {r.columns["controller"] for r in study.runs()} == {"dynamic_fl"}
    assert row_schema(study).field("controller_label").type == pa.string()
    bad = LABELS.replace('"care_standard"]', '"paper"]')
    with pytest.raises(ScenarioError, match="repeat a label") as info:
        load_study(write(tmp_path, bad, "bad.toml"))
    assert info.value.line == 8


# --------------------------------------------------------------------------------------
# The fault list.
# --------------------------------------------------------------------------------------


def test_force_keeps_a_users_own_file_in_plots(tmp_path, clean_small, cluster):
    """--force deletes only the plots vsc wrote; a user's file of a plot's name stays."""
    _, client = cluster
    src, study, _ = clean_small
    out = copy_output(src, tmp_path / "out")
    written = plot_study(out, study)
    mine = out / "plots" / "my_notes.png"
    mine.write_bytes(b"\x89PNG my own figure")
    run_study(study, out, client=client, progress=False, force=True)
    assert mine.read_bytes() == b"\x89PNG my own figure"
    assert not any(p.exists() for p in written)
    written[0].write_bytes(b"mine too")
    with pytest.raises(OutputNotOursError):
        plot_study(out, study)
    assert written[0].read_bytes() == b"mine too"


def test_corrupt_part_is_skipped_by_readers_and_set_aside_by_resume(tmp_path, clean_small,
                                                                    cluster, capsys):
    """A truncated part: readers warn with its name; --resume sets it aside and reruns it.

    --plot-only and read_runs go on without it; --resume renames it (never deletes it),
    runs its runs again, and the table then equals a clean one.
    """
    from vsc.__main__ import main

    local, _ = cluster
    src, study, reference = clean_small
    out = copy_output(src, tmp_path / "out")
    part = sorted((out / RUNS_DIR).glob("part-*.parquet"))[1]
    data = part.read_bytes()
    part.write_bytes(data[: len(data) // 2])
    with pytest.warns(StudyOutputWarning, match=part.name):
        assert read_runs(out).num_rows == 12
    path = write(tmp_path, SMALL)
    assert main(["sweep", str(path), "--out", str(out), "--plot-only"]) == 0
    err = capsys.readouterr().err
    assert f"vsc: warning: {part}" in err and "Traceback" not in err
    assert main(["sweep", str(path), "--out", str(out), "--scheduler",
                 local.scheduler_address, "--resume", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "set aside" in err
    aside = part.with_name(part.name + CORRUPT_SUFFIX)
    assert aside.read_bytes() == data[: len(data) // 2]
    assert content_hash(out) == reference


@contextlib.contextmanager
def small_filesystem(size: str, read_only: bool = False):
    """A real tmpfs of ``size`` (root only), read-only if asked."""
    if os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip("mounting a tmpfs needs root")
    folder = Path(tempfile.mkdtemp(prefix="vsc-fs-"))
    options = f"size={size}" + (",ro" if read_only else "")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        folder.rmdir()
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=False)
        folder.rmdir()


@pytest.mark.parametrize("case", ["read_only", "full"])
def test_unwritable_output_is_refused_before_the_cluster_starts(tmp_path, capsys, case):
    """A read-only parent or a full disk: one line naming the folder, exit 2, no cluster.

    The scheduler address given is not even tried (it would be an error of its own).
    """
    from vsc.__main__ import main

    path = write(tmp_path, SMALL)
    size = "64k" if case == "full" else "1m"
    with small_filesystem(size, read_only=case == "read_only") as fs:
        if case == "full":
            with contextlib.suppress(OSError), open(fs / "filler", "wb") as handle:
                while True:
                    handle.write(b"\0" * 4096)
                    handle.flush()
        out = fs / "study_out"
        status = main(["sweep", str(path), "--out", str(out), "--scheduler",
                       "tcp://127.0.0.1:9", "--no-progress"])
        err = capsys.readouterr().err
        assert status == 2, err
        assert len(error_lines(err)) == 1 and str(out) in err
        assert ("Read-only" in err) if case == "read_only" else ("disk is full" in err)
        assert not out.exists()
    with pytest.raises(OutputLocationError):
        with small_filesystem("1m", read_only=True) as fs:
            run_study(load_study(path), fs / "x", scheduler="tcp://127.0.0.1:9",
                      progress=False)


def test_sweep_into_a_closed_pipe_ends_without_a_traceback(tmp_path):
    """`vsc sweep ... | head`: stdout closed by the reader gives no BrokenPipe traceback."""
    path = write(tmp_path, SMALL)
    proc = vsc("sweep", str(path), "--check")
    proc.stdout.close()
    stderr = proc.stderr.read()
    proc.wait(timeout=120)
    assert "Traceback" not in stderr and "a bug" not in stderr, stderr
    assert proc.returncode == 128 + signal.SIGPIPE


def test_progress_says_compiling_until_a_row_and_its_eta_uses_rows_only():
    """No row yet: "compiling ..."; the time left comes from the finished rows only.

    It is the remaining runs times the mean interval between finished rows, however long
    the wait before the first row was.
    """
    stream = io.StringIO()
    bar = SweepProgress(total=110, stream=stream)
    bar.draw(force=True)
    assert "0/110 runs" in stream.getvalue() and "compiling ..." in stream.getvalue()
    bar.start -= 100.0  # a 100 s compile before the first row
    for _ in range(10):
        bar.update(False)
    now = bar.last_row
    bar.first_row = now - 9.0  # 10 rows, one per second
    assert bar.eta(now) == "100 s left"
    assert "no row for 30 s" in bar.eta(now + 30.0)
    bar.close()
