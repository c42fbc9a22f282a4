"""The ``vsc sweep`` subcommand (its parser lives in :mod:`vsc.__main__`)."""

from __future__ import annotations

import argparse
import contextlib
import sys
import warnings
from collections.abc import Callable, Iterator

from vsc.exceptions import ParameterError, StudyOutputWarning
from vsc.sweep import load_study, plot_study, read_runs, run_study, study_output
from vsc.sweep.runner import tls_security

__all__ = ["sweep_command"]


def sweep_command(args: argparse.Namespace, out: Callable[[str], None]) -> int:
    """Run ``vsc sweep`` with parsed arguments.

    Args:
        args: ``study, out, workers, scheduler, resume, force, plot, plot_only, metric,
            check, batch, no_progress, retries, retry_errors, run_timeout,
            worker_timeout, allow_version_change, dashboard, tls_ca_file, tls_cert,
            tls_key``.
        out: Prints one line to stdout.

    Returns:
        0 if every run finished (diverged runs are rows, not failures), 1 if some run
        raised an unexpected (non-vsc) exception, 2 if some run got no row because the
        cluster kept failing it (``--resume`` runs it).

    Raises:
        ScenarioError: An invalid study (with the file and line).
        StudyOutputError: An output folder it may not write into (also
            :class:`~vsc.exceptions.StudyLockedError`: another sweep writes into it).
        OutputLocationError: An output folder that cannot be written.
        ClusterError: A scheduler without workers, or lost mid-sweep.
        ParameterError: Bad option values.
    """
    with _warnings_as_lines():
        return _sweep(args, out)


@contextlib.contextmanager
def _warnings_as_lines() -> Iterator[None]:
    """Print :class:`StudyOutputWarning` as one ``vsc: warning: ...`` line on stderr."""
    previous = warnings.showwarning

    def show(message: Warning | str, category: type[Warning], *rest: object,
             **kw: object) -> None:
        if issubclass(category, StudyOutputWarning):
            print(f"vsc: warning: {message}", file=sys.stderr)
        else:
            previous(message, category, *rest, **kw)

    with warnings.catch_warnings():  # restores showwarning and the filters
        warnings.simplefilter("always", StudyOutputWarning)
        warnings.showwarning = show
        yield


def _sweep(args: argparse.Namespace, out: Callable[[str], None]) -> int:
    study = load_study(args.study)
    target = study_output(study, args.out)
    if args.workers is not None and args.workers < 1:
        raise ParameterError("--workers", args.workers, "a whole number >= 1")
    if args.workers is not None and args.scheduler is not None:
        raise ParameterError("--workers", args.workers, "absent with --scheduler (the "
                             "cluster has its own workers)")
    if args.batch < 1:
        raise ParameterError("--batch", args.batch, "a whole number >= 1")
    dashboard = getattr(args, "dashboard", None)
    if dashboard is not None and args.scheduler is not None:
        raise ParameterError("--dashboard", dashboard, "absent with --scheduler (the "
                             "cluster's scheduler serves its own dashboard)")
    tls = [getattr(args, f"tls_{name}", None) for name in ("ca_file", "cert", "key")]
    if any(tls) and args.scheduler is None:
        raise ParameterError("--tls-ca-file/--tls-cert/--tls-key", "given", "used with "
                             "--scheduler tls://... (the local cluster listens on "
                             "127.0.0.1 only)")
    security = tls_security(*tls)
    if args.plot_only:
        for path in plot_study(target, study, metric=args.metric):
            out(f"wrote {path}")
        return 0
    if args.check:
        count = study.validate()
        out(f"study {study.name}: {count} runs, all scenarios valid")
        return 0
    try:
        summary = run_study(study, target, workers=args.workers, scheduler=args.scheduler,
                            resume=args.resume, force=args.force,
                            progress=not args.no_progress, batch_size=args.batch,
                            retries=args.retries, retry_errors=args.retry_errors,
                            run_timeout=args.run_timeout,
                            worker_timeout=args.worker_timeout,
                            allow_version_change=getattr(args, "allow_version_change",
                                                         False),
                            dashboard=dashboard, security=security,
                            compile_first=True if getattr(args, "compile_first", False)
                            else None)
    except KeyboardInterrupt:
        kept = read_runs(target, columns=["run_id"]).num_rows if (
            target / "study.json").is_file() else 0
        print(f"vsc: sweep interrupted: {kept} finished rows kept in {target}; continue "
              "with --resume", file=sys.stderr)
        raise
    out(f"study               {study.name}")
    out(f"runs                {summary.total} ({summary.done} now, {summary.skipped} earlier)")
    out(f"not ok              {summary.failed} (diverged, failed or timeout: rows with "
        "status != ok)")
    if summary.timeouts:
        out(f"timeouts            {summary.timeouts} (stopped after --run-timeout)")
    if summary.retried:
        out(f"resubmitted         {summary.retried} (lost workers or connections: no rows)")
    rate = summary.done / summary.wall_time if summary.wall_time > 0 else float("inf")
    out(f"wall time           {summary.wall_time:.1f} s ({rate:.3g} runs/s)")
    out(f"wrote               {summary.out / 'runs'} (pyarrow.parquet.read_table)")
    if args.plot:
        for path in plot_study(target, study, metric=args.metric):
            out(f"wrote               {path}")
    if summary.errors:
        out(f"{summary.errors} run(s) raised an unexpected error (a bug?): see the rows' "
            "error column")
        return 1
    if summary.lost:
        print(f"vsc: error: {summary.lost} run(s) got no row: the cluster failed them "
              f"{args.retries + 1} times (lost workers or connections, not the runs); "
              "continue with --resume", file=sys.stderr)
        return 2
    return 0
