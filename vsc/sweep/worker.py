"""What a Dask worker does for one run of a study: build, simulate, measure, return a row.

:func:`execute_run` is the task a sweep submits. It never raises for a run that fails in
vsc's terms: a :class:`~vsc.exceptions.VscError` (divergence, a stiffness out of range, a
singular decoupling matrix, a scenario the robot cannot build) gives a row with
``diverged = True``, the time and the message; any other exception gives a row with
``status = "error"`` (a bug in vsc, reported by the sweep); a run still going after the
task's ``timeout`` [s] of wall time (not counting numba compiling or loading kernels) is
stopped and gives a row with ``status = "timeout"``.

The timeout is a watchdog thread that raises an exception in the running thread
(:c:func:`PyThreadState_SetAsyncExc`): it takes effect at the next Python instruction,
i.e. between two chunks of a compiled simulation loop (a chunk is a short span of
simulated time) or anywhere in Python code (a Python controller or model); code that
never returns to Python (a single compiled call that hangs) cannot be stopped this way.

Compiled kernels are loaded once per worker process: numba's dispatchers are module-level
objects, so the first run of a process loads them from numba's disk cache (or compiles
them, the first time on a machine; the row's ``compile_time`` says how long) and every
later run in that process reuses them (``compile_time`` 0).
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from vsc._version import __version__
from vsc.exceptions import SimulationDivergedError, VscError
from vsc.scenario import Scenario, run_scenario
from vsc.sweep.metrics import compute_metrics

__all__ = ["compile_kernels", "execute_run", "failure_row", "worker_name"]

#: Runs done by this process (a module-level cache of the worker's state).
_STATE: dict[str, Any] = {"runs": 0}


def worker_name() -> str:
    """``host:pid`` of this process."""
    return f"{socket.gethostname()}:{os.getpid()}"


def failure_row(task: dict[str, Any], status: str, exc: BaseException | str,
                time_s: float = math.nan) -> dict[str, Any]:
    """The row of a run that did not finish.

    Args:
        task: The task (see :func:`execute_run`).
        status: ``"diverged"``, ``"failed"``, ``"timeout"`` or ``"error"``.
        exc: The exception (or a message).
        time_s: Simulated time [s] at which it happened, if known.

    Returns:
        The row (metrics NaN).
    """
    message = (f"{type(exc).__name__}: {' '.join(str(exc).split())}"
               if isinstance(exc, BaseException) else str(exc))
    row = _row_base(task)
    row.update(status=status, diverged=status in ("diverged", "failed"),
               diverged_time=float(time_s) if time_s is not None else math.nan,
               error=message[:2000])
    return row


class _RunTimeout(BaseException):
    """Raised into a run's thread by its watchdog.

    A BaseException, so that no ``except Exception`` inside the run catches it.
    """


def _compiling() -> bool:
    """Whether numba's compiler lock is held (compiling, or loading from its cache)."""
    try:
        from numba.core.compiler_lock import global_compiler_lock

        lock = global_compiler_lock._lock  # an RLock: _is_owned() only sees its own thread
    except (ImportError, AttributeError):  # pragma: no cover - numba is a dependency
        return False
    if lock.acquire(blocking=False):
        lock.release()
        return False
    return True


@contextmanager
def _watchdog(seconds: float | None) -> Iterator[dict[str, bool]]:
    """Raise :class:`_RunTimeout` in this thread after ``seconds`` [s] of running time.

    Time during which numba compiles or loads kernels (its compiler lock is held) does
    not count, so a worker's first run on a busy machine is not stopped for compiling
    (and a compile is never interrupted). Yields a dict whose ``"fired"`` tells whether
    it fired. On exit an exception raised into the thread but not delivered yet is
    withdrawn.
    """
    state = {"fired": False, "active": True}
    if seconds is None or not math.isfinite(seconds):
        yield state
        return
    thread = threading.get_ident()
    guard = threading.Lock()
    stop = threading.Event()
    step = max(0.01, min(0.25, seconds / 10))

    def watch() -> None:
        used = 0.0
        last = time.monotonic()
        while not stop.wait(step):
            now = time.monotonic()
            if not _compiling():
                used += now - last
            last = now
            if used >= seconds:
                with guard:
                    if state["active"]:
                        state["fired"] = True
                        ctypes.pythonapi.PyThreadState_SetAsyncExc(
                            ctypes.c_ulong(thread), ctypes.py_object(_RunTimeout))
                return

    watcher = threading.Thread(target=watch, name="vsc-run-timeout", daemon=True)
    watcher.start()
    try:
        yield state
    finally:
        with guard:
            state["active"] = False
            stop.set()
            if state["fired"]:  # withdraw it if it was not delivered yet
                ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread), None)


def _row_base(task: dict[str, Any]) -> dict[str, Any]:
    row = {"run_id": task["run_id"], "run": task["index"], "repeat": task["repeat"],
           "seed": task["seed"], **task["columns"], "controller": task.get("controller"),
           "status": "ok", "diverged": False, "diverged_time": math.nan, "error": None,
           "worker": worker_name(), "vsc_version": task.get("vsc_version", __version__)}
    return row


def compile_kernels(task: dict[str, Any]) -> bool:
    """Run a few steps of a task's scenario, so that numba compiles (or loads) its kernels.

    The simulated time is cut to ``max(0.01 s, 10 control or sample periods)`` (at most
    the run's own duration): the same functions run, so the same kernels are compiled
    and written to numba's disk cache, where every later process finds them. For a
    compiled run it also compiles (or loads) the kernel that reports a diverged run
    (:func:`vsc.simulation.compiled.warm_up_report`), which a study's diverging runs
    would otherwise compile in every worker.

    Args:
        task: A task (see :func:`execute_run`).

    Returns:
        Whether the short run finished; a run that fails here is left to the worker,
        which reports it as its row.
    """
    data = dict(task["scenario"])
    simulation = dict(data.get("simulation", {}))
    periods = [simulation.get(k) for k in ("control_period", "sample_period", "dt")]
    longest = max([p for p in periods if isinstance(p, (int, float))] + [0.0])
    duration = simulation.get("duration")
    if isinstance(duration, (int, float)):
        simulation["duration"] = min(float(duration), max(0.01, 10.0 * longest))
    data["simulation"] = simulation
    try:
        scenario = Scenario.from_dict(data, task.get("scenario_path"))
        built = scenario.build()
        results = run_scenario(scenario, built=built)
    except Exception:  # noqa: BLE001 - the worker runs it again and reports the failure
        return False
    if results.meta.get("backend") == "compiled":
        from vsc.simulation import compiled

        plant, controller, x0, _ = built
        with contextlib.suppress(Exception):  # only a report's kernel: never the run's
            compiled.warm_up_report(compiled.build_setup(plant, controller), x0)
    return True


def execute_run(task: dict[str, Any]) -> dict[str, Any]:
    """Run one scenario of a study and return its row.

    Args:
        task: ``{"run_id", "index", "repeat", "seed", "columns" (axis column values),
            "controller", "scenario" (the scenario table), "scenario_path" (the base
            scenario file, for relative paths; or None), "settling_time" ([s] or None),
            "timeout" (wall time [s] before the run is stopped; absent or None: none),
            "vsc_version" (of the sweep; the row's ``vsc_version``)}``.

    Returns:
        The row: the task's identifiers and columns, ``status`` (``"ok"``,
        ``"diverged"`` (:class:`~vsc.exceptions.SimulationDivergedError`), ``"failed"``
        (another :class:`~vsc.exceptions.VscError`), ``"timeout"`` (stopped after
        ``timeout``) or ``"error"``), ``diverged``,
        ``diverged_time`` [s], ``error``, ``worker``, ``vsc_version`` and the metrics of
        :mod:`vsc.sweep.metrics`.
    """
    start = time.perf_counter()
    cpu = time.process_time()
    _STATE["runs"] += 1
    timeout = task.get("timeout")
    try:
        with _watchdog(timeout):
            try:
                scenario = Scenario.from_dict(task["scenario"], task.get("scenario_path"))
                results = run_scenario(scenario)
            except SimulationDivergedError as exc:
                row = failure_row(task, "diverged", exc, exc.time)
            except VscError as exc:
                row = failure_row(task, "failed", exc, getattr(exc, "time", None))
            except Exception as exc:  # a bug: still a row, the sweep reports it
                row = failure_row(task, "error", exc)
            else:
                row = _row_base(task)
                row.update(compute_metrics(results, task.get("settling_time")))
    except _RunTimeout:
        row = failure_row(task, "timeout", f"RunTimeout: the run took more than "
                          f"{timeout:g} s of wall time besides compiling (--run-timeout) "
                          "and was stopped")
    row["run_time"] = time.perf_counter() - start
    row["cpu_time"] = time.process_time() - cpu
    return row
