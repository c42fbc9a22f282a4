"""Running a study on Dask and streaming its rows to a Parquet table.

:func:`run_study` checks every run first (:meth:`Study.validate`), then submits the runs to
a Dask cluster — by default a :class:`distributed.LocalCluster` of one single-threaded
worker process per core, or an existing cluster given by its scheduler address — keeping
only a bounded number of runs in flight (:func:`distributed.as_completed`), and writes the
rows in batches as Parquet part files.

Output folder (``vsc-out/<study name>`` by default)::

    study.json            what vsc wrote here (the marker), the study and its runs count
    study.toml            the study file as it was read
    .vsc-sweep.lock       the running sweep's host and pid (see :mod:`vsc.sweep.lock`)
    runs/part-NNNNNN-TOKEN.parquet
                          the rows, one part per batch, each written to a temporary file
                          and renamed (a part is complete or absent, also after SIGKILL);
                          TOKEN is the writing sweep's own, so names cannot collide

``pyarrow.parquet.read_table(OUT / "runs")`` (or :func:`read_runs`, or
``pandas.read_parquet``) reads them as one table. ``resume=True`` skips the runs whose
``run_id`` has a result row (``ok``, ``diverged``, ``failed``, ``timeout``, and ``error``
unless ``retry_errors``); one sweep at a time writes into a folder (:class:`OutputLock`),
and every run id is written once (a run that a killed worker started is redone by Dask on
another worker, and its row is kept once; a row that a rerun replaces is removed from its
old part when the sweep ends, and :func:`read_runs` drops any duplicate with a warning).

Infrastructure failures are not results: a run whose future is cancelled, whose worker
dies (``KilledWorker``) or whose connection closes is submitted again, at most
``retries`` times, and never becomes a row; if the scheduler is gone the sweep stops with
:class:`~vsc.exceptions.ClusterError`, every finished row written.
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
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from vsc._io import describe_os_error, written_by_vsc
from vsc._version import __version__
from vsc.exceptions import (
    ClusterError,
    OutputLocationError,
    ParameterError,
    ScenarioError,
    StudyOutputError,
    StudyOutputWarning,
)
from vsc.sweep.lock import LOCK_FILE, OutputLock
from vsc.sweep.study import METRIC_UNITS, METRICS, RunSpec, Study
from vsc.sweep.worker import compile_kernels, execute_run, failure_row

__all__ = ["DEFAULT_RETRIES", "MARKER_FILE", "RESULT_STATUSES", "RUNS_DIR", "SweepSummary",
           "compile_study", "default_run_timeout", "provenance", "read_runs", "run_study",
           "study_output"]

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
#: Suffix given to a part file that cannot be read (set aside by ``--resume``, never
#: deleted).
CORRUPT_SUFFIX = ".corrupt"
#: Row statuses that are results of the run (``--resume`` skips these runs).
RESULT_STATUSES: tuple[str, ...] = ("ok", "diverged", "failed", "timeout")
#: Times a run is submitted again after an infrastructure failure (``--retries``).
DEFAULT_RETRIES = 3
#: Wall time [s] a run may take before it is a ``timeout`` row, besides
#: :data:`TIMEOUT_PER_SECOND` per simulated second (room for the first run's compiling).
TIMEOUT_BASE = 600.0
#: Wall time [s] allowed per simulated second of a run by the default ``--run-timeout``.
TIMEOUT_PER_SECOND = 300.0
#: Seconds to wait for a scheduler's first worker before saying it has none.
WORKER_TIMEOUT = 60.0
#: Bytes written (and removed) to check that the output folder takes data.
_PROBE_BYTES = 1 << 20
#: Messages of ``error`` rows that older vsc versions wrote for infrastructure failures
#: (they are no results: ``--resume`` runs those runs again).
_INFRA_ERRORS = ("KilledWorker", "CommClosedError", "FutureCancelledError",
                 "CancelledError", "ClosedClientError", "StreamClosedError")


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
    units.update({a.label_column: "" for a in study.axes if a.tabular})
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
        if axis.kind == "sample":
            fields.append(field(axis.column, pa.float64(), axis.key))
            continue
        if axis.key != "controller":  # a whole-table axis: the column is the type below
            values = [axis.column_value(i) for i in range(len(axis.values))]
            fields.append(field(axis.column, _column_type(pa, values), axis.key))
        if axis.tabular:
            fields.append(field(axis.label_column, pa.string(), axis.key))
    fields += [field("controller", pa.string()), field("status", pa.string()),
               field("diverged", pa.bool_()), field("diverged_time", pa.float64()),
               field("error", pa.string()), field("worker", pa.string()),
               field("vsc_version", pa.string())]
    fields += [field(m, pa.float64()) for m in study.metrics]
    return pa.schema(fields, metadata={METADATA_KEY: json.dumps(info, default=str)})


def _part_files(folder: Path) -> list[Path]:
    """The part files of a ``runs`` folder, in the order they were written."""
    def order(path: Path) -> tuple[int, str]:
        number = path.stem[len(_PART_PREFIX):].split("-", 1)[0]
        return (int(number) if number.isdigit() else -1, path.name)

    return sorted(folder.glob(f"{_PART_PREFIX}*.parquet"), key=order)


def _read_part(pq: Any, path: Path, columns: list[str] | None) -> Any:
    """One part as a table, or None (with a warning naming it) if it cannot be read."""
    try:
        return pq.read_table(path, columns=columns)
    except Exception as exc:  # ArrowInvalid, OSError, ...: a truncated or foreign file
        warnings.warn(f"{path}: not a readable Parquet part ({type(exc).__name__}: "
                      f"{' '.join(str(exc).split())[:200]}): skipped (not deleted)",
                      StudyOutputWarning, stacklevel=3)
        return None


def _preferred(statuses: list[Any]) -> int:
    """Of the rows of one run id (in write order), the one to keep.

    The first result row (:data:`RESULT_STATUSES`: a run is deterministic, a later
    duplicate is the same run written twice), else the last row (a rerun error).
    """
    for i, status in enumerate(statuses):
        if status in RESULT_STATUSES:
            return i
    return len(statuses) - 1


def _duplicates(ids: list[str], statuses: list[Any]) -> tuple[list[int], int]:
    """Row indices to keep (one per run id, in row order) and how many run ids repeat."""
    where: dict[str, list[int]] = {}
    for i, run_id in enumerate(ids):
        where.setdefault(run_id, []).append(i)
    keep = []
    repeated = 0
    for rows in where.values():
        if len(rows) > 1:
            repeated += 1
            keep.append(rows[_preferred([statuses[i] for i in rows])])
        else:
            keep.append(rows[0])
    return sorted(keep), repeated


def read_runs(out: str | os.PathLike, columns: list[str] | None = None) -> Any:
    """The rows of a study output folder as one :class:`pyarrow.Table`, one per run id.

    A part that cannot be read (truncated, empty, not Parquet) is skipped with a
    :class:`~vsc.exceptions.StudyOutputWarning` naming it (never deleted; ``--resume``
    sets it aside and runs its runs again). A run id found in several rows (left by a
    sweep of vsc before the output lock, or by a rerun killed before it removed the row
    it replaces) is kept once, with a warning: its first result row, else its last row.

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
    wanted = None if columns is None else list(dict.fromkeys(["run_id", "status", *columns]))
    tables = [t for t in (_read_part(pq, p, wanted) for p in _part_files(folder))
              if t is not None]
    if not tables:
        return pa.table({c: [] for c in (columns or ["run_id"])})
    table = pa.concat_tables(tables, promote_options="default")
    ids = table.column("run_id").to_pylist()
    if len(set(ids)) != len(ids):
        statuses = (table.column("status").to_pylist() if "status" in table.column_names
                    else [None] * len(ids))
        keep, repeated = _duplicates(ids, statuses)
        warnings.warn(f"{folder}: {repeated} run id(s) appear in more than one row "
                      f"({len(ids) - len(keep)} extra rows): each is read once (its first "
                      "result row); `vsc sweep --resume` removes the extra rows",
                      StudyOutputWarning, stacklevel=2)
        table = table.take(pa.array(keep, type=pa.int64()))
    return table if columns is None else table.select(columns)


class _PartWriter:
    """Buffers rows and writes them as atomically renamed Parquet part files.

    Parts are named ``part-NNNNNN-TOKEN.parquet``: ``NNNNNN`` continues the numbers in
    the folder (the order of writing), ``TOKEN`` is the writing sweep's lock token, so
    two writers cannot make the same name even if they ran at once.
    """

    def __init__(self, folder: Path, schema: Any, batch_size: int, batch_seconds: float,
                 token: str = "0"):
        self.folder = folder
        self.schema = schema
        self.batch_size = batch_size
        self.batch_seconds = batch_seconds
        self.token = token
        self.rows: list[dict[str, Any]] = []
        self.last = time.monotonic()
        numbers = [int(n) for n in (p.stem[len(_PART_PREFIX):].split("-", 1)[0]
                                    for p in folder.glob(f"{_PART_PREFIX}*.parquet*"))
                   if n.isdigit()]
        self.next = max(numbers, default=-1) + 1
        self.written = 0
        self.ids: set[str] = set()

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
        final = self.folder / f"{_PART_PREFIX}{self.next:06d}-{self.token}.parquet"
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
        self.ids.update(r["run_id"] for r in self.rows)
        self.rows = []


# --------------------------------------------------------------------------------------
# The output folder.
# --------------------------------------------------------------------------------------


def study_output(study: Study, out: str | os.PathLike | None) -> Path:
    """The output folder of a study: ``out``, or ``vsc-out/<study name>``."""
    return Path(out) if out is not None else Path("vsc-out") / study.name


def _scan_rows(folder: Path) -> tuple[list[str], list[Any], list[Any], list[Path]]:
    """Run ids, statuses and errors of every row in write order, and the unreadable parts."""
    _, pq = _pyarrow()
    ids: list[str] = []
    statuses: list[Any] = []
    errors: list[Any] = []
    corrupt: list[Path] = []
    for part in _part_files(folder):
        try:
            table = pq.read_table(part, columns=["run_id", "status", "error"])
        except Exception:  # noqa: BLE001 - any unreadable part is set aside, not fatal
            corrupt.append(part)
            continue
        ids += table.column("run_id").to_pylist()
        statuses += table.column("status").to_pylist()
        errors += table.column("error").to_pylist()
    return ids, statuses, errors, corrupt


def _infra_error(message: Any) -> bool:
    """Whether an ``error`` row's message is an infrastructure failure (no result)."""
    return isinstance(message, str) and message.split(":", 1)[0] in _INFRA_ERRORS


def _finished(ids: list[str], statuses: list[Any], errors: list[Any],
              retry_errors: bool) -> tuple[set[str], set[str]]:
    """Run ids to skip and run ids whose (error) row a rerun replaces."""
    results: set[str] = set()
    bugs: set[str] = set()
    infra: set[str] = set()
    for run_id, status, error in zip(ids, statuses, errors):
        if status in RESULT_STATUSES:
            results.add(run_id)
        elif _infra_error(error):
            infra.add(run_id)
        else:
            bugs.add(run_id)
    redo = (infra | bugs) - results if retry_errors else infra - results - bugs
    return set(ids) - redo, redo


def _is_empty(out: Path) -> bool:
    return not any(entry.name != LOCK_FILE for entry in out.iterdir())


def _prepare_output(study: Study, out: Path, resume: bool, force: bool,
                    write: bool = True, retry_errors: bool = False,
                    note: Callable[[str], None] | None = None,
                    allow_version_change: bool = False) -> tuple[set[str], set[str]]:
    """Check (and with ``write``, create or clear) the output folder.

    Returns:
        The run ids to skip (``resume``: those with a result row, see
        :data:`RESULT_STATUSES`, or an ``error`` row unless ``retry_errors``), and the run
        ids whose rows this sweep replaces (``error`` rows with ``retry_errors``, and rows
        of older vsc versions that recorded an infrastructure failure as an error).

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
    redo: set[str] = set()
    versions = [_version()]
    if out.is_dir() and not _is_empty(out):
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
            runs = out / RUNS_DIR
            if write:
                for tmp in runs.glob(f".{_PART_PREFIX}*.tmp"):
                    tmp.unlink()
            ids, statuses, errors, corrupt = _scan_rows(runs)
            if write:
                for part in corrupt:
                    aside = part.with_name(part.name + CORRUPT_SUFFIX)
                    os.replace(part, aside)
                    if note is not None:
                        note(f"{part} is not a readable Parquet part: set aside as "
                             f"{aside.name} (not deleted); its runs are run again")
            done, redo = _finished(ids, statuses, errors, retry_errors)
    if not write:
        return done, redo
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
    return done, redo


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
    """Remove what vsc writes into a study output (and nothing else).

    Parts (also set-aside corrupt ones), ``study.json``, ``study.toml`` and the plots
    that carry vsc's mark (:func:`vsc._io.written_by_vsc`); any other file in ``plots/``
    stays.
    """
    runs = out / RUNS_DIR
    for part in (list(runs.glob(f"{_PART_PREFIX}*.parquet"))
                 + list(runs.glob(f"{_PART_PREFIX}*.parquet{CORRUPT_SUFFIX}"))
                 + list(runs.glob(f".{_PART_PREFIX}*.tmp"))):
        part.unlink()
    for name in (MARKER_FILE, "study.toml"):
        with contextlib.suppress(FileNotFoundError):
            (out / name).unlink()
    plots = out / "plots"
    if plots.is_dir():
        for png in plots.glob("*.png"):
            if png.is_file() and not png.is_symlink() and written_by_vsc(png):
                png.unlink()


def _compact(folder: Path, note: Callable[[str], None] | None = None) -> int:
    """Remove the extra rows of run ids that appear more than once; return how many.

    Keeps the row :func:`read_runs` reads (the first result row, else the last); each
    part that loses rows is rewritten atomically (or removed if none is left).
    """
    pa, pq = _pyarrow()
    parts = _part_files(folder)
    where: list[tuple[int, int]] = []  # (part, row) of every row, in write order
    ids: list[str] = []
    statuses: list[Any] = []
    for p, part in enumerate(parts):
        try:
            table = pq.read_table(part, columns=["run_id", "status"])
        except Exception:  # noqa: BLE001 - unreadable: read_runs skips it anyway
            continue
        ids += table.column("run_id").to_pylist()
        statuses += table.column("status").to_pylist()
        where += [(p, r) for r in range(table.num_rows)]
    if len(set(ids)) == len(ids):
        return 0
    keep, _ = _duplicates(ids, statuses)
    kept = {where[i] for i in keep}
    dropped = 0
    for p, part in enumerate(parts):
        rows = [r for (q, r) in where if q == p]
        stay = [r for r in rows if (p, r) in kept]
        if len(stay) == len(rows):
            continue
        dropped += len(rows) - len(stay)
        if not stay:
            part.unlink()
            continue
        table = pq.read_table(part).take(pa.array(stay, type=pa.int64()))
        tmp = folder / f".{part.name}.{os.getpid()}.tmp"
        pq.write_table(table, tmp)
        os.replace(tmp, part)
    if note is not None and dropped:
        note(f"removed {dropped} superseded or duplicate row(s) from {folder}")
    return dropped


def _check_space(out: Path) -> None:
    """Write and remove a probe of :data:`_PROBE_BYTES` in ``out`` (a full disk fails).

    Raises:
        OutputLocationError: If it cannot be written.
    """
    probe = out / f".vsc-probe-{os.getpid()}"
    try:
        with open(probe, "wb") as handle:
            handle.write(b"\0" * _PROBE_BYTES)
            handle.flush()
            os.fsync(handle.fileno())
    except OSError as exc:
        raise OutputLocationError(out, describe_os_error(exc)) from exc
    finally:
        with contextlib.suppress(OSError):
            probe.unlink()


def _version() -> str:
    return __version__


# --------------------------------------------------------------------------------------
# Progress.
# --------------------------------------------------------------------------------------


class SweepProgress:
    """A one-line progress bar on stderr: runs done, failures, elapsed and time left.

    Until the first row arrives the line says ``compiling ...`` (the workers' first runs
    compile or load the kernels); the time left comes from the rows finished since the
    first one only (``remaining × (t_last - t_first) / (done - 1)``), so a compile stall
    does not enter it; while no row arrives for a while the line says for how long. A
    background thread redraws the line, so it moves while no row arrives.
    """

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
        self.first_row = math.nan
        self.last_row = math.nan
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start_ticking(self) -> None:
        """Redraw the line from a background thread until :meth:`close`."""
        def tick() -> None:
            while not self._stop.wait(max(self.interval, 1.0)):
                with contextlib.suppress(Exception):
                    self.draw()

        self._thread = threading.Thread(target=tick, name="vsc-sweep-progress", daemon=True)
        self._thread.start()

    def update(self, failed: bool, force: bool = False) -> None:
        now = time.perf_counter()
        with self._lock:
            self.done += 1
            self.failed += int(failed)
            if self.done == 1:
                self.first_row = now
            self.last_row = now
        self.draw(force)

    def eta(self, now: float) -> str:
        """The time-left text."""
        todo = self.total - self.skipped - self.done
        if self.done == 0:
            return "compiling ..."
        if self.done < 2 or self.last_row <= self.first_row:
            text = "time left ?"
        else:
            per_row = (self.last_row - self.first_row) / (self.done - 1)
            text = f"{todo * per_row:.0f} s left"
            if now - self.last_row > max(10.0, 5 * per_row):
                text += f", no row for {now - self.last_row:.0f} s (compiling?)"
        return text

    def draw(self, force: bool = False) -> None:
        with self._lock:
            now = time.perf_counter()
            if not force and now - self.last < self.interval:
                return
            self.last = now
            todo = self.total - self.skipped
            fraction = self.done / todo if todo else 1.0
            elapsed = now - self.start
            width = 24
            bar = "#" * int(round(fraction * width))
            resumed = f" ({self.skipped} earlier)" if self.skipped else ""
            line = (f"vsc sweep [{bar:-<{width}}] {self.skipped + self.done}/{self.total} "
                    f"runs{resumed}, {self.failed} failed, {elapsed:.0f} s, "
                    f"{self.eta(now)}")
            self.stream.write(f"\r{line}   " if self.tty else line + "\n")
            self.stream.flush()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self.draw(force=True)
        with self._lock:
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
        retried: Submissions again after an infrastructure failure.
        lost: Runs that got no row: still failing for the infrastructure after
            ``retries`` new submissions (``--resume`` runs them).
        timeouts: Of the rows written, those with status ``"timeout"``.
    """

    out: Path
    total: int
    skipped: int
    done: int
    failed: int
    errors: int
    wall_time: float
    interrupted: bool = False
    retried: int = 0
    lost: int = 0
    timeouts: int = 0


def default_run_timeout(duration: float) -> float:
    """The default ``--run-timeout`` of a run of ``duration`` simulated seconds [s].

    :data:`TIMEOUT_BASE` (room for compiling the kernels in the worker's first run) plus
    :data:`TIMEOUT_PER_SECOND` per simulated second: 600 s + 300 × duration.
    """
    return TIMEOUT_BASE + TIMEOUT_PER_SECOND * max(float(duration), 0.0)


def _duration(study: Study, data: dict[str, Any]) -> float:
    simulation = data.get("simulation")
    value = simulation.get("duration") if isinstance(simulation, dict) else None
    if value is None:
        value = study.scenario.simulation.get("duration", 0.0)
    try:
        return float(value)
    except (TypeError, ValueError):
        return 0.0


def _tasks(study: Study, runs: Iterator[RunSpec],
           run_timeout: float | None = None) -> Iterator[dict[str, Any]]:
    path = str(study.scenario.path) if study.scenario.path else None
    names = {a.key: a.column for a in study.axes}
    version = _version()
    for run in runs:
        data = study.scenario_data(run)
        controller = data.get("controller", {}).get("type", "dynamic_fl")
        timeout = (run_timeout if run_timeout is not None
                   else default_run_timeout(_duration(study, data)))
        yield {"run_id": run.run_id, "index": run.index, "repeat": run.repeat,
               "seed": run.seed,
               "columns": {names.get(k, k): v for k, v in run.columns.items()},
               "controller": controller, "scenario": data, "scenario_path": path,
               "settling_time": study.settling_time, "vsc_version": version,
               "timeout": timeout}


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


def compile_study(study: Study, progress: bool = False) -> float:
    """Compile (or load) in this process the kernels of each law of the study.

    Runs a few steps of one run per law (:func:`vsc.sweep.worker.compile_kernels` on the
    tasks the sweep would submit), so numba writes the kernels into its cache on disk
    (``NUMBA_CACHE_DIR``, see :mod:`vsc._numba_cache`), from which worker processes then
    load them instead of all compiling the same code at once. ``vsc sweep`` calls it
    before the workers start (``--compile-first``); the wheel's build calls it for every
    bundled study (``setup.py``), so their kernels ship precompiled.

    Args:
        study: The study.
        progress: Print one line on stderr first.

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
        # A lost scheduler is reported as one line (ClusterError), not by Dask's loggers.
        quiet = logging.getLogger("distributed")
        level = quiet.level
        quiet.setLevel(logging.CRITICAL)
        try:
            try:
                client = distributed.Client(scheduler, timeout="15s", security=security)
            except TypeError as exc:  # a tls:// address without certificates
                raise ParameterError("--scheduler", scheduler, "a scheduler this client can "
                                     "reach: a tls:// address needs --tls-ca-file and "
                                     "--tls-cert (or Dask's distributed.comm.tls "
                                     f"configuration) ({' '.join(str(exc).split())})"
                                     ) from exc
            except (OSError, TimeoutError, ValueError) as exc:
                raise ParameterError("--scheduler", scheduler, "the address of a running "
                                     f"Dask scheduler, e.g. tls://host:8786 ({exc})") from exc
            try:
                _check_worker_versions(client, scheduler)
                yield client
            finally:
                with contextlib.suppress(Exception):  # a scheduler that is gone
                    client.close(timeout=5)
        finally:
            quiet.setLevel(level)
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


def _infrastructure_errors() -> tuple[type[BaseException], ...]:
    """Exceptions of a future that say the cluster failed, not the run."""
    import asyncio
    import concurrent.futures

    from distributed.client import ClosedClientError
    from distributed.scheduler import KilledWorker

    return (KilledWorker, concurrent.futures.CancelledError, asyncio.CancelledError,
            ClosedClientError, OSError, TimeoutError)


def _address(client: Any) -> str:
    try:
        return str(client.scheduler.address)
    except Exception:  # noqa: BLE001 - only for messages
        return "the scheduler"


def _wait_for_workers(client: Any, timeout: float) -> None:
    """Return once the cluster has a worker.

    Raises:
        ClusterError: If it has none after ``timeout`` [s].
    """
    deadline = time.monotonic() + timeout
    while True:
        try:
            if client.scheduler_info().get("workers"):
                return
        except Exception as exc:  # noqa: BLE001 - the scheduler went away
            raise ClusterError(_address(client), f"the scheduler does not answer ({exc})"
                               ) from exc
        if time.monotonic() >= deadline:
            address = _address(client)
            raise ClusterError(address, f"the scheduler has no workers after {timeout:g} s: "
                               f"start some (`dask worker {address} --nthreads 1`) or check "
                               "that they can reach it; nothing was run")
        time.sleep(0.25)


def _alive(client: Any, wait: float = 20.0) -> bool:
    """Whether the client is (or within ``wait`` [s] is again) connected to a scheduler."""
    deadline = time.monotonic() + wait
    while True:
        status = getattr(client, "status", "running")
        if status == "running":
            return True
        if status in ("closing", "closed") or time.monotonic() >= deadline:
            return False
        time.sleep(0.2)


def _check_retries(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ParameterError(name, value, "a whole number >= 0")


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


class _ClusterOptions(NamedTuple):
    """The options of :func:`run_study` about versions, compiling and the cluster."""

    allow_version_change: bool
    compile_first: bool | None
    dashboard: str | None
    security: Any


def run_study(study: Study, out: str | os.PathLike | None = None, *,
              workers: int | None = None, scheduler: str | None = None,
              client: Any = None, resume: bool = False, force: bool = False,
              progress: bool = True, batch_size: int = 100, batch_seconds: float = 10.0,
              in_flight: int | None = None,
              on_row: Callable[[dict[str, Any]], None] | None = None,
              retries: int = DEFAULT_RETRIES, retry_errors: bool = False,
              run_timeout: float | None = None, worker_timeout: float = WORKER_TIMEOUT,
              note: Callable[[str], None] | None = None,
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
        retries: New submissions of a run after an infrastructure failure (a lost
            worker, a cancelled future, a closed connection) before it is given up
            (no row; ``--resume`` runs it).
        retry_errors: With ``resume``, run again the runs whose row has status
            ``"error"`` (their old row is replaced).
        run_timeout: Wall time [s] after which a run is stopped and becomes a
            ``"timeout"`` row (default: :func:`default_run_timeout` of each run's
            duration).
        worker_timeout: How long [s] to wait for a scheduler's first worker.
        note: Called with one line for things the user should know (a stale lock
            taken over, a corrupt part set aside, rows removed); default: stderr.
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
        StudyLockedError: If another sweep writes into ``out`` (before the cluster starts).
        OutputLocationError: If ``out`` cannot be created or written (read-only, full
            disk), before the cluster starts.
        ClusterError: If the scheduler has no worker after ``worker_timeout``, or is lost
            mid-sweep (every finished row is written first).
        ParameterError: Bad option values.
        KeyboardInterrupt: On Ctrl-C or SIGTERM, after writing every collected row.
    """
    _check_retries("--retries", retries)
    if run_timeout is not None and not (isinstance(run_timeout, (int, float))
                                        and not isinstance(run_timeout, bool)
                                        and math.isfinite(run_timeout) and run_timeout > 0):
        raise ParameterError("--run-timeout", run_timeout, "a number of seconds > 0")
    if isinstance(worker_timeout, bool) or not (isinstance(worker_timeout, (int, float))
                                                and worker_timeout > 0):
        raise ParameterError("--worker-timeout", worker_timeout, "a number of seconds > 0")
    if retry_errors and not resume:
        raise ParameterError("--retry-errors", True, "given with --resume (it reruns the "
                             "rows of an existing output whose status is 'error')")
    if note is None:
        def note(text: str) -> None:
            print(f"vsc: note: {text}", file=sys.stderr)
    total = study.validate()
    out = study_output(study, out)
    _prepare_output(study, out, resume, force, write=False,  # refuse early, before locking
                    allow_version_change=allow_version_change)
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputLocationError(out, describe_os_error(exc)) from exc
    try:
        return _run(study, out, total, client, workers, scheduler, resume, force, progress,
                    batch_size, batch_seconds, in_flight, on_row, retries, retry_errors,
                    run_timeout, worker_timeout, note, _ClusterOptions(
                        allow_version_change, compile_first, dashboard, security))
    except BaseException:
        if created:  # nothing was written: leave no empty folder behind
            with contextlib.suppress(OSError):
                out.rmdir()
        raise


def _run(study: Study, out: Path, total: int, client: Any, workers: int | None,
         scheduler: str | None, resume: bool, force: bool, progress: bool, batch_size: int,
         batch_seconds: float, in_flight: int | None,
         on_row: Callable[[dict[str, Any]], None] | None, retries: int, retry_errors: bool,
         run_timeout: float | None, worker_timeout: float,
         note: Callable[[str], None], options: _ClusterOptions) -> SweepSummary:
    """:func:`run_study` once the output folder exists (same arguments)."""
    dispatch = None
    start = time.perf_counter()
    with contextlib.ExitStack() as stack:
        _check_space(out)
        lock = stack.enter_context(OutputLock(out, note=note))
        stack.enter_context(_sigterm_interrupts())
        done_ids, redo = _prepare_output(study, out, resume, force, write=False,
                                         retry_errors=retry_errors,
                                         allow_version_change=options.allow_version_change)
        origin = _origin_version(out) if resume else _version()
        _check_rows_are_runs(study, out, done_ids, origin)
        try:
            if (options.compile_first if options.compile_first is not None
                    else client is None and scheduler is None):
                compile_study(study, progress)
            if client is None:
                client = stack.enter_context(_client(workers, scheduler, options.dashboard,
                                                     options.security))
                if scheduler is not None:
                    _wait_for_workers(client, worker_timeout)
            else:
                _wait_for_workers(client, worker_timeout)
            done_ids, redo = _prepare_output(
                study, out, resume, force, retry_errors=retry_errors, note=note,
                allow_version_change=options.allow_version_change)
            writer = _PartWriter(out / RUNS_DIR, row_schema(study), batch_size,
                                 batch_seconds, token=lock.token)
            dispatch = _Dispatch(client, writer, lock.token, out, len(done_ids), retries,
                                 on_row, note)
            dispatch.seen.update(done_ids)
            start = time.perf_counter()
            todo = (run for run in study.runs(origin) if run.run_id not in done_ids)
            dispatch.drain(_tasks(study, todo, run_timeout), in_flight,
                           SweepProgress(total, len(done_ids)) if progress else None)
        except KeyboardInterrupt:
            if dispatch is not None:
                dispatch.interrupted = True
            raise
        finally:
            if dispatch is not None:
                dispatch.close()
                _compact(out / RUNS_DIR, note)
    return SweepSummary(out=out, total=total, skipped=dispatch.skipped,
                        done=dispatch.writer.written, failed=dispatch.failed,
                        errors=dispatch.errors, wall_time=time.perf_counter() - start,
                        interrupted=dispatch.interrupted, retried=dispatch.retried,
                        lost=len(dispatch.lost), timeouts=dispatch.timeouts)


def _check_rows_are_runs(study: Study, out: Path, done_ids: Any, origin: str) -> None:
    """Refuse to resume a folder whose rows are no runs of the study as it is now.

    Raises:
        StudyOutputError: If some finished row's run id is not generated by the study.
    """
    if not done_ids:  # streamed: the run ids are generated, never held
        return
    stale = len(done_ids) - sum(run.run_id in done_ids for run in study.runs(origin))
    if stale:
        raise StudyOutputError(out, f"cannot resume: {stale} of its rows are no run "
                               "of the study as it is now (axes changed?): use "
                               "--force to start over, or another --out")


class _Dispatch:
    """The runs of one sweep in flight on a Dask client, and the rows they come back as.

    At most ``in_flight`` runs are submitted at once; each finished future's row is
    written once (by run id), a run whose worker died is sent again up to ``retries``
    times (infrastructure, not the run), and a cluster that is gone ends the sweep with
    a :class:`~vsc.exceptions.ClusterError` that says what was kept.

    Attributes:
        writer: The rows' :class:`_PartWriter`.
        seen: Run ids with a row (finished before, or written now).
        skipped: Rows already in the folder when the sweep started.
        failed, errors, timeouts: Rows written with a status other than ``"ok"``, of
            them ``"error"``, and ``"timeout"``.
        retried: Runs sent again after an infrastructure error.
        lost: Run ids that got no row (infrastructure errors beyond ``retries``).
        interrupted: Whether the sweep was interrupted (Ctrl-C, SIGTERM).
    """

    def __init__(self, client: Any, writer: _PartWriter, token: str, out: Path,
                 skipped: int, retries: int,
                 on_row: Callable[[dict[str, Any]], None] | None,
                 note: Callable[[str], None]) -> None:
        from distributed import as_completed

        self.client, self.writer, self.token, self.out = client, writer, token, out
        self.skipped, self.retries, self.on_row, self.note = skipped, retries, on_row, note
        self.seen: set[str] = set()
        self.failed = self.errors = self.timeouts = self.retried = 0
        self.lost: list[str] = []
        self.interrupted = False
        self.bar: SweepProgress | None = None
        self.futures: dict[str, Any] = {}
        self.pending: dict[str, dict[str, Any]] = {}
        self.attempts: dict[str, int] = {}
        self.queue = as_completed()
        self.infrastructure = _infrastructure_errors()
        self.address = _address(client)  # for messages, while the scheduler is there
        self.tasks: Any = iter(())

    def lost_cluster(self, exc: BaseException | None) -> ClusterError:
        """The error of a cluster that is gone, with what was kept and what was in flight."""
        kept = self.skipped + self.writer.written + len(self.writer.rows)
        reason = "the scheduler is gone" + (f" ({type(exc).__name__})" if exc else "")
        in_flight = len(self.pending) + len(self.lost)
        return ClusterError(self.address, f"{reason}: {kept} finished rows kept in "
                            f"{self.out}, {in_flight} runs in flight got no row; start the "
                            "cluster again and continue with --resume", kept=kept,
                            lost=in_flight)

    def send(self, task: dict[str, Any]) -> None:
        """Submit one run (a fresh key per attempt)."""
        attempt = self.attempts.get(task["run_id"], 0)
        try:
            future = self.client.submit(execute_run, task, pure=False,
                                        key=f"vsc-run-{task['run_id']}-{self.token}"
                                            f"-{attempt}")
        except Exception as exc:  # noqa: BLE001 - a closed client
            self.pending[task["run_id"]] = task
            raise self.lost_cluster(exc) from exc
        self.pending[future.key] = task
        self.futures[future.key] = future
        self.queue.add(future)

    def submit(self) -> bool:
        """Submit the next run; False when none is left."""
        task = next(self.tasks, None)
        if task is None:
            return False
        self.send(task)
        return True

    def drain(self, tasks: Any, in_flight: int | None, bar: SweepProgress | None) -> None:
        """Run every task, ``in_flight`` at a time (default: 4 per worker thread, >= 8)."""
        self.tasks, self.bar = tasks, bar
        threads = sum(w.get("nthreads", 1) for w in
                      self.client.scheduler_info().get("workers", {}).values()) or 1
        for _ in range(in_flight if in_flight is not None else max(8, 4 * threads)):
            if not self.submit():
                break
        if bar is not None:
            bar.draw(force=True)
            bar.start_ticking()
        for future in self.queue:
            task = self.pending.pop(future.key, None)
            self.futures.pop(future.key, None)
            if task is not None:
                self.collect(future, task)

    def collect(self, future: Any, task: dict[str, Any]) -> None:
        """One finished future: its row written (or the run sent again), the next sent."""
        try:
            row = future.result()
        except self.infrastructure as exc:
            with contextlib.suppress(Exception):
                future.release()
            if not _alive(self.client):
                self.pending[future.key] = task
                raise self.lost_cluster(exc) from exc
            self.attempts[task["run_id"]] = self.attempts.get(task["run_id"], 0) + 1
            if self.attempts[task["run_id"]] <= self.retries:
                self.retried += 1
                self.send(task)
                return
            self.lost.append(task["run_id"])
            self.note(f"run {task['index']} ({task['run_id']}) got no row: "
                      f"{type(exc).__name__} {self.retries + 1} times (infrastructure, not "
                      "the run); --resume runs it again")
            self.submit()
            return
        except Exception as exc:  # not the cluster: execute_run itself failed
            row = failure_row(task, "error", exc)
        with contextlib.suppress(Exception):
            future.release()
        if row["run_id"] not in self.seen:
            self.seen.add(row["run_id"])
            self.writer.add(row)
            self.failed += row["status"] != "ok"
            self.errors += row["status"] == "error"
            self.timeouts += row["status"] == "timeout"
            if self.on_row is not None:
                self.on_row(row)
            if self.bar is not None:
                self.bar.update(row["status"] != "ok")
        self.submit()

    def close(self) -> None:
        """Cancel the runs nobody will collect, close the bar, write the rows held."""
        if self.futures and getattr(self.client, "status", None) == "running":
            with contextlib.suppress(Exception):
                self.client.cancel(list(self.futures.values()))
        if self.bar is not None:
            self.bar.close()
        self.writer.flush()


def missing_metrics(study: Study) -> list[str]:
    """Metrics of :data:`METRICS` the study does not keep."""
    return [m for m in METRICS if m not in study.metrics]
