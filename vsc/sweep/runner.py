"""Running a study on Dask and streaming its rows to a Parquet table.

:func:`run_study` checks every run first (:meth:`Study.validate`), then submits the runs to
a Dask cluster — by default a :class:`distributed.LocalCluster` of one single-threaded
worker process per core, or an existing cluster given by its scheduler address — keeping
only a bounded number of runs in flight (:func:`distributed.as_completed`), and writes the
rows in batches as Parquet part files.

Output folder (``vsc-out/<study name>`` by default)::

    study.json            what vsc wrote here (the marker), the study and its runs count
    study.toml            the study file as it was read
    runs/part-NNNNNN.parquet
                          the rows, one part per batch, each written to a temporary file
                          and renamed (a part is complete or absent, also after SIGKILL)

``pyarrow.parquet.read_table(OUT / "runs")`` (or :func:`read_runs`, or
``pandas.read_parquet``) reads them as one table. ``resume=True`` skips the runs whose
``run_id`` is already there; every run id is written at most once (a run that a killed
worker started is redone by Dask on another worker, and its row is kept once).
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vsc._version import __version__
from vsc.exceptions import ParameterError, ScenarioError, StudyOutputError
from vsc.sweep.study import METRIC_UNITS, METRICS, RunSpec, Study
from vsc.sweep.worker import compile_kernels, execute_run, failure_row

__all__ = ["MARKER_FILE", "RUNS_DIR", "SweepSummary", "provenance", "read_runs",
           "run_study", "study_output"]

#: The file that marks a folder as a study output vsc wrote.
MARKER_FILE = "study.json"
#: The folder of the Parquet part files.
RUNS_DIR = "runs"
#: Format of ``study.json`` and the table: 1 had dotted axis columns
#: (``plant.link_mass``), 2 has ``plant__link_mass``, ``vsc_version`` and schema metadata.
OUTPUT_FORMAT = 2
#: Key of vsc's JSON in each part's Parquet schema metadata.
METADATA_KEY = b"vsc"
#: Units of the columns every row has ("" for identifiers and text).
ROW_UNITS: dict[str, str] = {
    "run_id": "", "run": "", "repeat": "", "seed": "", "controller": "", "status": "",
    "diverged": "", "diverged_time": "s", "error": "", "worker": "", "vsc_version": "",
}
_PART_PREFIX = "part-"


def _pyarrow() -> tuple[Any, Any]:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:  # pragma: no cover - a dependency of vsc
        raise ImportError("vsc sweep needs pyarrow: pip install pyarrow") from exc
    return pa, pq


# --------------------------------------------------------------------------------------
# The table.
# --------------------------------------------------------------------------------------


def _column_type(pa: Any, values: list[Any]) -> Any:
    kinds = {type(v) for v in values}
    if kinds <= {bool}:
        return pa.bool_()
    if kinds <= {int}:
        return pa.int64()
    if kinds <= {int, float}:
        return pa.float64()
    return pa.string()


def _distribution_version(*names: str) -> str | None:
    for name in names:
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
    return None


def provenance(study: Study) -> dict[str, Any]:
    """What every part's schema metadata records (``b"vsc"``, JSON).

    Returns:
        ``output_format``; the versions of vsc (this sweep's), Python, numba, Pinocchio,
        NumPy, pyarrow and distributed; the study's name, fingerprint, base scenario (name,
        path), ``[set]``, repeats and seed; ``columns`` (``{column: dotted scenario key}``
        of the axis columns) and ``units`` (``{column: unit}`` of every column: ``""``
        for identifiers and text, ``"1"`` for a fraction, ``"scenario"`` for an axis
        column: the unit of its scenario key, docs/scenarios.md).
    """
    import platform

    columns = {a.column: a.key for a in study.axes if a.key != "controller"}
    units = dict(ROW_UNITS)
    units.update({c: "scenario" for c in columns})
    units.update({m: METRIC_UNITS[m] for m in study.metrics})
    return {"output_format": OUTPUT_FORMAT, "vsc_version": _version(),
            "python_version": platform.python_version(),
            "numba_version": _distribution_version("numba"),
            "pinocchio_version": _distribution_version("pin", "pinocchio"),
            "numpy_version": _distribution_version("numpy"),
            "pyarrow_version": _distribution_version("pyarrow"),
            "distributed_version": _distribution_version("distributed"),
            "study": study.name, "fingerprint": study.fingerprint,
            "scenario": {"name": study.scenario.name,
                         "path": str(study.scenario.path) if study.scenario.path else None},
            "set": study.fixed, "repeats": study.repeats, "seed": study.seed,
            "columns": columns, "units": units}


def row_schema(study: Study) -> Any:
    """The Parquet schema of a study's rows (identifiers, axes, status, metrics).

    Each field's metadata holds its ``unit`` (and an axis column its scenario ``key``);
    the schema's metadata ``b"vsc"`` is :func:`provenance` as JSON.
    """
    pa, _ = _pyarrow()
    info = provenance(study)
    units = info["units"]

    def field(name: str, kind: Any, key: str | None = None) -> Any:
        meta = {"unit": units.get(name, "")}
        if key is not None:
            meta["key"] = key
        return pa.field(name, kind, metadata=meta)

    fields = [field("run_id", pa.string()), field("run", pa.int64()),
              field("repeat", pa.int64()), field("seed", pa.int64())]
    for axis in study.axes:
        if axis.key == "controller":  # a whole-table axis: the column is the type below
            continue
        if axis.kind == "sample":
            fields.append(field(axis.column, pa.float64(), axis.key))
        else:
            labels = [axis.label(i) for i in range(len(axis.values))]
            fields.append(field(axis.column, _column_type(pa, labels), axis.key))
    fields += [field("controller", pa.string()), field("status", pa.string()),
               field("diverged", pa.bool_()), field("diverged_time", pa.float64()),
               field("error", pa.string()), field("worker", pa.string()),
               field("vsc_version", pa.string())]
    fields += [field(m, pa.float64()) for m in study.metrics]
    return pa.schema(fields, metadata={METADATA_KEY: json.dumps(info, default=str)})


def read_runs(out: str | os.PathLike, columns: list[str] | None = None) -> Any:
    """The rows of a study output folder as one :class:`pyarrow.Table`.

    Args:
        out: The output folder (or its ``runs`` folder).
        columns: Only these columns (default: all).

    Returns:
        The table (no rows if none are written yet).

    Raises:
        ScenarioError: If ``out`` is not a study output vsc wrote.
    """
    pa, pq = _pyarrow()
    folder = Path(out)
    if folder.name != RUNS_DIR:
        if not (folder / MARKER_FILE).is_file():
            raise ScenarioError(folder, f"not a vsc study output (no {MARKER_FILE})")
        folder = folder / RUNS_DIR
    parts = sorted(folder.glob(f"{_PART_PREFIX}*.parquet"))
    if not parts:
        return pa.table({c: [] for c in (columns or ["run_id"])})
    return pa.concat_tables([pq.read_table(p, columns=columns) for p in parts],
                            promote_options="default")


class _PartWriter:
    """Buffers rows and writes them as atomically renamed Parquet part files."""

    def __init__(self, folder: Path, schema: Any, batch_size: int, batch_seconds: float):
        self.folder = folder
        self.schema = schema
        self.batch_size = batch_size
        self.batch_seconds = batch_seconds
        self.rows: list[dict[str, Any]] = []
        self.last = time.monotonic()
        numbers = [int(p.stem[len(_PART_PREFIX):]) for p in
                   folder.glob(f"{_PART_PREFIX}*.parquet")
                   if p.stem[len(_PART_PREFIX):].isdigit()]
        self.next = max(numbers, default=-1) + 1
        self.written = 0

    def add(self, row: dict[str, Any]) -> None:
        self.rows.append(row)
        if (len(self.rows) >= self.batch_size
                or time.monotonic() - self.last >= self.batch_seconds):
            self.flush()

    def flush(self) -> None:
        self.last = time.monotonic()
        if not self.rows:
            return
        pa, pq = _pyarrow()
        names = self.schema.names
        table = pa.Table.from_pylist([{k: r.get(k) for k in names} for r in self.rows],
                                     schema=self.schema)
        final = self.folder / f"{_PART_PREFIX}{self.next:06d}.parquet"
        tmp = self.folder / f".{final.name}.{os.getpid()}.tmp"
        try:
            pq.write_table(table, tmp)
            os.replace(tmp, final)
        except BaseException:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise
        self.next += 1
        self.written += len(self.rows)
        self.rows = []


# --------------------------------------------------------------------------------------
# The output folder.
# --------------------------------------------------------------------------------------


def study_output(study: Study, out: str | os.PathLike | None) -> Path:
    """The output folder of a study: ``out``, or ``vsc-out/<study name>``."""
    return Path(out) if out is not None else Path("vsc-out") / study.name


def _prepare_output(study: Study, out: Path, resume: bool, force: bool,
                    write: bool = True, allow_version_change: bool = False) -> set[str]:
    """Check (and with ``write``, create or clear) the output folder.

    Returns:
        The run ids finished already (``resume``).

    Raises:
        StudyOutputError: ``out`` is a file or holds something vsc did not write, or is
            a study output and neither ``resume`` nor ``force`` is given, or (resume) an
            output of another study, of an older output format, of another vsc version
            (unless ``allow_version_change``) or with other ``[metrics]``.
        ParameterError: ``resume`` and ``force`` are both given.
    """
    if resume and force:
        raise ParameterError("--resume/--force", "both", "one of them: --resume continues "
                             "the existing output, --force starts it over")
    if out.exists() and not out.is_dir():
        raise StudyOutputError(out, "is a file, not a study output folder: vsc does not "
                               "overwrite it; choose another --out")
    marker = out / MARKER_FILE
    done: set[str] = set()
    versions = [_version()]
    if out.is_dir() and any(out.iterdir()):
        if not marker.is_file():  # not written by vsc: never touched
            raise StudyOutputError(out, f"exists and is no vsc study output (no "
                                   f"{MARKER_FILE}): vsc does not write into it, not even "
                                   "with --force; choose another --out")
        if not (resume or force):
            raise StudyOutputError(out, "a study output exists here already: pass --resume "
                                   "to run only the missing runs, or --force to start over")
        if force:
            if write:
                _clear_output(out)
        else:
            try:
                info = json.loads(marker.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise StudyOutputError(out, f"cannot resume: {MARKER_FILE} is not readable "
                                       f"({exc}); use --force to start over") from exc
            _check_resumable(study, out, info, allow_version_change)
            versions = list(dict.fromkeys(
                list(info.get("vsc_versions") or [info["vsc_version"]]) + [_version()]))
            if write:
                for tmp in (out / RUNS_DIR).glob(f".{_PART_PREFIX}*.tmp"):
                    tmp.unlink()
            ids = read_runs(out, columns=["run_id"]).column("run_id").to_pylist()
            done = set(ids)
    if not write:
        return done
    (out / RUNS_DIR).mkdir(parents=True, exist_ok=True)
    # vsc_version: the version that started the output (its run ids hash it);
    # vsc_versions: every version that wrote rows into it (each row has its own).
    info = {"vsc_study_output": OUTPUT_FORMAT, **study.describe(),
            "vsc_version": versions[0], "vsc_versions": versions}
    tmp = out / f".{MARKER_FILE}.tmp"
    tmp.write_text(json.dumps(info, indent=1, default=str), encoding="utf-8")
    os.replace(tmp, marker)
    if study.text is not None:
        (out / "study.toml").write_text(study.text, encoding="utf-8")
    return done


def _check_resumable(study: Study, out: Path, info: dict[str, Any],
                     allow_version_change: bool) -> None:
    """Refuse to resume an output whose rows the sweep would not continue as they are."""
    written = info.get("vsc_study_output")
    if written != OUTPUT_FORMAT:
        raise StudyOutputError(out, f"cannot resume: written by vsc "
                               f"{info.get('vsc_version', '?')} in output format {written} "
                               f"(this vsc writes format {OUTPUT_FORMAT}: other column "
                               "names and run ids); read_runs and --plot-only still read "
                               "it; to run the study, use --force or another --out")
    origin = info.get("vsc_version")
    if origin != _version() and not allow_version_change:
        raise StudyOutputError(out, f"cannot resume: its rows were computed by vsc {origin}, "
                               f"this is vsc {_version()}: pass --allow-version-change to "
                               "add rows of this version (each row keeps its vsc_version), "
                               "or use --force or another --out")
    if info.get("fingerprint") != study.fingerprint:
        raise StudyOutputError(out, "cannot resume: it is the output of another study, or "
                               "its base scenario, [set] or a file they name (URDF, VSA "
                               "file) changed since (use --force to start over, or another "
                               "--out)")
    keep = list(study.metrics)
    if info.get("metrics") != keep or info.get("settling_time") != study.settling_time:
        raise StudyOutputError(out, f"cannot resume: [metrics] changed (keep "
                               f"{info.get('metrics')} -> {keep}, settling_time "
                               f"{info.get('settling_time')} -> {study.settling_time}): the "
                               "rows would have different columns; restore [metrics], or "
                               "use --force or another --out")


def _origin_version(out: Path) -> str:
    """The vsc version that started a study output (its run ids hash it)."""
    try:
        info = json.loads((out / MARKER_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return _version()
    return str(info.get("vsc_version") or _version())


def _clear_output(out: Path) -> None:
    """Remove what vsc writes into a study output (and nothing else)."""
    runs = out / RUNS_DIR
    for part in list(runs.glob(f"{_PART_PREFIX}*.parquet")) + list(
            runs.glob(f".{_PART_PREFIX}*.tmp")):
        part.unlink()
    for name in (MARKER_FILE, "study.toml"):
        with contextlib.suppress(FileNotFoundError):
            (out / name).unlink()
    plots = out / "plots"
    if plots.is_dir():
        for png in plots.glob("*.png"):
            png.unlink()


def _version() -> str:
    return __version__


# --------------------------------------------------------------------------------------
# Progress.
# --------------------------------------------------------------------------------------


class SweepProgress:
    """A one-line progress bar on stderr: runs done, failures, elapsed and time left."""

    def __init__(self, total: int, skipped: int = 0, stream: Any = None, rate: float = 4.0):
        self.total = total
        self.skipped = skipped
        self.done = 0
        self.failed = 0
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        # A terminal gets a redrawn line; a log file a new line every 10 s at most.
        self.interval = 1.0 / rate if self.tty else 10.0
        self.start = time.perf_counter()
        self.last = -math.inf

    def update(self, failed: bool, force: bool = False) -> None:
        self.done += 1
        self.failed += int(failed)
        self.draw(force)

    def draw(self, force: bool = False) -> None:
        now = time.perf_counter()
        if not force and now - self.last < self.interval:
            return
        self.last = now
        todo = self.total - self.skipped
        fraction = self.done / todo if todo else 1.0
        elapsed = now - self.start
        eta = (f"{elapsed * (1 - fraction) / fraction:.0f} s left" if self.done else
               "time left ?")
        width = 24
        bar = "#" * int(round(fraction * width))
        resumed = f" ({self.skipped} earlier)" if self.skipped else ""
        line = (f"vsc sweep [{bar:-<{width}}] {self.skipped + self.done}/{self.total} runs"
                f"{resumed}, {self.failed} failed, {elapsed:.0f} s, {eta}")
        self.stream.write(f"\r{line}   " if self.tty else line + "\n")
        self.stream.flush()

    def close(self) -> None:
        self.draw(force=True)
        if self.tty:
            self.stream.write("\n")
        self.stream.flush()


# --------------------------------------------------------------------------------------
# The sweep.
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepSummary:
    """What a sweep did.

    Attributes:
        out: The output folder.
        total: Runs in the study.
        skipped: Runs found finished (``resume``).
        done: Runs done now (rows written by this sweep).
        failed: Of those, rows whose status is not ``"ok"``.
        errors: Of those, rows with status ``"error"`` (unexpected exceptions).
        wall_time: Duration of the sweep [s] (after validation and cluster start).
        interrupted: Whether it was stopped (Ctrl-C / SIGTERM) before the end.
    """

    out: Path
    total: int
    skipped: int
    done: int
    failed: int
    errors: int
    wall_time: float
    interrupted: bool = False


def _tasks(study: Study, runs: Iterator[RunSpec]) -> Iterator[dict[str, Any]]:
    path = str(study.scenario.path) if study.scenario.path else None
    names = {a.key: a.column for a in study.axes}
    version = _version()
    for run in runs:
        data = study.scenario_data(run)
        controller = data.get("controller", {}).get("type", "dynamic_fl")
        yield {"run_id": run.run_id, "index": run.index, "repeat": run.repeat,
               "seed": run.seed,
               "columns": {names[k]: v for k, v in run.columns.items()},
               "controller": controller, "scenario": data, "scenario_path": path,
               "settling_time": study.settling_time, "vsc_version": version}


def _law_tasks(study: Study, limit: int = 8) -> list[dict[str, Any]]:
    """One task per distinct law of the study (for :func:`compile_kernels`).

    The combinations of the list axes of tables, strings and booleans (controller
    tables, types, stiffness models, modes: what selects kernels), the other axes at
    their first value; at most ``limit``.
    """
    import itertools

    grid_axes = [a for a in study.axes if a.kind != "sample"]
    laws = [a for a in grid_axes if a.kind == "list" and any(
        isinstance(v, (str, bool, dict, list)) for v in a.values)]
    sampled = [a for a in study.axes if a.kind == "sample"]
    first = [0.5 * (a.low + a.high) for a in sampled]
    runs = []
    for point in itertools.islice(itertools.product(*(range(a.size) for a in laws)), limit):
        picked = dict(zip([a.key for a in laws], point))
        runs.append(study._run_at([picked.get(a.key, 0) for a in grid_axes], first))
    return list(_tasks(study, iter(runs)))


def _compile_first(study: Study, progress: bool) -> float:
    """Compile (or load) in this process the kernels of each law of the study.

    Numba writes them into its cache on disk (``NUMBA_CACHE_DIR``, see
    :mod:`vsc._numba_cache`), from which the worker processes then load them instead of
    all compiling the same code at once.

    Returns:
        The time it took [s].
    """
    start = time.perf_counter()
    tasks = _law_tasks(study)
    if progress:
        print(f"vsc sweep: compiling the kernels of {len(tasks)} law(s) once, before the "
              "workers start ...", file=sys.stderr, flush=True)
    for task in tasks:
        compile_kernels(task)
    return time.perf_counter() - start


@contextlib.contextmanager
def _sigterm_interrupts() -> Iterator[None]:
    """Turn SIGTERM into KeyboardInterrupt (main thread only) so that rows are flushed."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


#: Where the local cluster listens: the loopback interface only.
LOCAL_HOST = "127.0.0.1"


def tls_security(ca_file: str | None = None, cert: str | None = None,
                 key: str | None = None) -> Any:
    """A :class:`distributed.Security` for a ``tls://`` scheduler, or None.

    Args:
        ca_file: The CA certificate (PEM) the scheduler's and workers' certificates are
            signed by.
        cert: This client's certificate (PEM; may hold the key too).
        key: This client's private key (PEM), if not in ``cert``.

    Returns:
        None if no file is given (then ``distributed.Client`` takes
        ``distributed.comm.tls.*`` from Dask's configuration), else the security with
        encryption required.

    Raises:
        ParameterError: If a file is missing, or ``ca_file``/``cert`` is given alone.
    """
    if ca_file is None and cert is None and key is None:
        return None
    for option, value in (("--tls-ca-file", ca_file), ("--tls-cert", cert),
                          ("--tls-key", key)):
        if value is not None and not Path(value).is_file():
            raise ParameterError(option, value, "an existing PEM file")
    if ca_file is None or cert is None:
        raise ParameterError("--tls-ca-file/--tls-cert", f"{ca_file}/{cert}", "both (the "
                             "CA that signed the cluster's certificates, and this client's "
                             "certificate; --tls-key if the key is a file of its own)")
    import distributed

    return distributed.Security(tls_ca_file=ca_file, tls_client_cert=cert,
                                tls_client_key=key, require_encryption=True)


@contextlib.contextmanager
def _client(workers: int | None, scheduler: str | None, dashboard: str | None = None,
            security: Any = None) -> Iterator[Any]:
    try:
        import distributed
    except ImportError as exc:  # pragma: no cover - a dependency of vsc
        raise ImportError("vsc sweep needs dask.distributed: pip install distributed") from exc
    import logging

    if scheduler is not None:
        if security is not None and not scheduler.startswith("tls://"):
            raise ParameterError("--scheduler", scheduler, "a tls:// address with the "
                                 "--tls-* options")
        try:
            client = distributed.Client(scheduler, timeout="15s", security=security)
        except TypeError as exc:  # a tls:// address without certificates
            raise ParameterError("--scheduler", scheduler, "a scheduler this client can "
                                 "reach: a tls:// address needs --tls-ca-file and "
                                 "--tls-cert (or Dask's distributed.comm.tls "
                                 f"configuration) ({' '.join(str(exc).split())})") from exc
        except (OSError, TimeoutError, ValueError) as exc:
            raise ParameterError("--scheduler", scheduler, "the address of a running Dask "
                                 f"scheduler, e.g. tls://host:8786 ({exc})") from exc
        try:
            _check_worker_versions(client, scheduler)
            yield client
        finally:
            client.close()
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    # Scheduler, workers, nannies and the scheduler's HTTP server (dashboard) on the
    # loopback interface only, on free ports: nothing of a local sweep is reachable from
    # another machine (its scheduler runs any code it is sent). `--dashboard` asks for
    # an announced dashboard (127.0.0.1:8787 by default).
    cluster = distributed.LocalCluster(
        n_workers=n, threads_per_worker=1, processes=True, host=LOCAL_HOST,
        dashboard_address=dashboard if dashboard is not None else f"{LOCAL_HOST}:0",
        worker_dashboard_address=f"{LOCAL_HOST}:0", silence_logs=logging.ERROR)
    try:
        client = distributed.Client(cluster)
        if dashboard is not None:
            print(f"vsc sweep: dashboard at {cluster.dashboard_link}", file=sys.stderr,
                  flush=True)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def _vsc_version() -> str:
    return __version__


def _check_worker_versions(client: Any, scheduler: str) -> None:
    """Refuse a cluster whose workers run another vsc version than this sweep."""
    try:
        found = client.run(_vsc_version)
    except Exception:  # noqa: BLE001 - a worker without vsc fails the check below
        found = {}
    other = {address: v for address, v in found.items() if v != __version__}
    if other:
        address, version = next(iter(other.items()))
        raise ParameterError("--scheduler", scheduler, f"a cluster whose workers run vsc "
                             f"{__version__} like this sweep; worker {address} runs vsc "
                             f"{version} ({len(other)} of {len(found)} differ): install the "
                             "same vsc on every machine (docs/studies.md)")


def run_study(study: Study, out: str | os.PathLike | None = None, *,
              workers: int | None = None, scheduler: str | None = None,
              client: Any = None, resume: bool = False, force: bool = False,
              progress: bool = True, batch_size: int = 100, batch_seconds: float = 10.0,
              in_flight: int | None = None,
              on_row: Callable[[dict[str, Any]], None] | None = None,
              allow_version_change: bool = False, compile_first: bool | None = None,
              dashboard: str | None = None, security: Any = None) -> SweepSummary:
    """Validate a study, run every run not finished yet on Dask, and write the rows.

    Args:
        study: The study.
        out: The output folder (default ``vsc-out/<study name>``).
        workers: Worker processes of the local cluster (default: one per core);
            ignored with ``scheduler`` or ``client``.
        scheduler: Address of an existing Dask scheduler (``tcp://host:8786``).
        client: An existing :class:`distributed.Client` to use (not closed).
        resume: Continue an existing output of this study, skipping finished runs.
        force: Start an existing output of this study over (deletes its rows).
        progress: Draw a progress bar on stderr.
        batch_size: Rows per Parquet part file.
        batch_seconds: Longest time [s] a finished row waits in memory before its part
            is written.
        in_flight: Most runs submitted and not yet collected (default: 4 per worker
            thread, at least 8).
        on_row: Called with each row as it is collected (tests, custom progress).
        allow_version_change: Resume an output that another vsc version started (each
            row keeps its ``vsc_version``; ``study.json`` lists every version).
        compile_first: Compile (or load) the kernels of each of the study's laws in this
            process before the workers start, so that they load them from numba's disk
            cache (default: when vsc starts the local cluster; with ``scheduler`` it
            helps if the workers share the cache folder, docs/studies.md).
        dashboard: The local cluster's dashboard address to announce (e.g.
            ``127.0.0.1:8787``); default: an unannounced one on 127.0.0.1.
        security: A :class:`distributed.Security` for a ``tls://`` scheduler (see
            :func:`tls_security`); default: Dask's configuration.

    Returns:
        A :class:`SweepSummary`.

    Raises:
        ScenarioError: If a dotted key, a range or a run's scenario is invalid (before
            anything runs).
        StudyOutputError: If ``out`` holds a non-vsc file or folder, or a study output
            without ``resume``/``force`` (or, resuming, of another study).
        KeyboardInterrupt: On Ctrl-C or SIGTERM, after writing every collected row.
    """
    total = study.validate()
    out = study_output(study, out)
    done_ids = _prepare_output(study, out, resume, force, write=False,
                               allow_version_change=allow_version_change)
    origin = _origin_version(out) if resume else _version()
    if done_ids:  # streamed: the run ids are generated, never held
        stale = len(done_ids) - sum(run.run_id in done_ids for run in study.runs(origin))
        if stale:
            raise StudyOutputError(out, f"cannot resume: {stale} of its rows are no run "
                                   "of the study as it is now (axes changed?): use --force "
                                   "to start over, or another --out")
    skipped = len(done_ids)
    bar = None
    writer = None
    failed = errors = 0
    interrupted = False
    seen = set(done_ids)
    with contextlib.ExitStack() as stack:
        stack.enter_context(_sigterm_interrupts())
        try:
            if (compile_first if compile_first is not None
                    else client is None and scheduler is None):
                _compile_first(study, progress)
            if client is None:
                client = stack.enter_context(_client(workers, scheduler, dashboard,
                                                     security))
            from distributed import as_completed

            done_ids = _prepare_output(study, out, resume, force,
                                       allow_version_change=allow_version_change)
            seen = set(done_ids)
            skipped = len(done_ids)
            writer = _PartWriter(out / RUNS_DIR, row_schema(study), batch_size,
                                 batch_seconds)
            bar = SweepProgress(total, skipped) if progress else None
            start = time.perf_counter()

            threads = sum(w.get("nthreads", 1) for w in
                          client.scheduler_info().get("workers", {}).values()) or 1
            limit = in_flight if in_flight is not None else max(8, 4 * threads)
            todo = (run for run in study.runs(origin) if run.run_id not in done_ids)
            tasks = _tasks(study, todo)
            pending: dict[str, dict[str, Any]] = {}
            queue = as_completed()

            def submit() -> bool:
                task = next(tasks, None)
                if task is None:
                    return False
                future = client.submit(execute_run, task, key=f"vsc-run-{task['run_id']}",
                                       pure=False)
                pending[future.key] = task
                queue.add(future)
                return True

            for _ in range(limit):
                if not submit():
                    break
            if bar is not None:
                bar.draw(force=True)
            for future in queue:
                task = pending.pop(future.key)
                try:
                    row = future.result()
                except Exception as exc:  # KilledWorker etc.: the run, not the sweep
                    row = failure_row(task, "error", exc)
                future.release()
                if row["run_id"] not in seen:
                    seen.add(row["run_id"])
                    writer.add(row)
                    failed += row["status"] != "ok"
                    errors += row["status"] == "error"
                    if on_row is not None:
                        on_row(row)
                    if bar is not None:
                        bar.update(row["status"] != "ok")
                submit()
        except KeyboardInterrupt:
            interrupted = True
            raise
        finally:
            if writer is not None:
                writer.flush()
            if bar is not None:
                bar.close()
    return SweepSummary(out=out, total=total, skipped=skipped, done=writer.written,
                        failed=failed, errors=errors, wall_time=time.perf_counter() - start,
                        interrupted=interrupted)


def missing_metrics(study: Study) -> list[str]:
    """Metrics of :data:`METRICS` the study does not keep."""
    return [m for m in METRICS if m not in study.metrics]
