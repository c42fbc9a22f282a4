"""Studies of many runs: axes over scenario keys, run on Dask, rows in a Parquet table.

``vsc sweep STUDY.toml`` (see docs/studies.md): :func:`load_study` reads a study,
:func:`run_study` runs it (a local cluster by default, or ``scheduler=`` an existing one)
and :func:`read_runs` reads its rows back; :func:`plot_study` draws the error against each
axis and heat maps over pairs of axes, per controller.
"""

from vsc.sweep.metrics import compute_metrics, error_metrics
from vsc.sweep.plots import plot_study
from vsc.sweep.runner import SweepSummary, compile_study, read_runs, run_study, study_output
from vsc.sweep.study import (
    METRICS,
    Axis,
    RunSpec,
    Study,
    bundled_studies,
    bundled_study_path,
    load_study,
    parse_path,
    set_path,
)

__all__ = [
    "METRICS",
    "Axis",
    "RunSpec",
    "Study",
    "SweepSummary",
    "bundled_studies",
    "bundled_study_path",
    "compile_study",
    "compute_metrics",
    "error_metrics",
    "load_study",
    "parse_path",
    "plot_study",
    "read_runs",
    "run_study",
    "set_path",
    "study_output",
]
