"""Plots of a study's rows: the error against each axis, heat maps over pairs of axes.

Drawn with matplotlib's object API on an Agg canvas (as :mod:`vsc.viewer.plots`), written
atomically into ``OUT/plots/``:

- ``<metric>_vs_axes.png``: one panel per axis; per controller, every run as a dot and
  the worst (largest) value at each axis value as a line (for list and grid axes);
  runs that diverged or failed are crosses at the top edge of the panel.
- ``<metric>_heatmap_<controller>.png``: one panel per pair of list/grid axes, the
  worst value over the other axes in each cell (a cell where some run failed is hatched
  and labelled "x"); a pair with a sampled axis is a scatter coloured by the metric.

The metric is on a log colour/y scale (values below 1e-16 are drawn at 1e-16).
"""

from __future__ import annotations

import itertools
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from vsc.exceptions import ParameterError
from vsc.sweep.runner import read_runs
from vsc.sweep.study import METRICS, Study, load_study
from vsc.viewer.plots import save_figure

__all__ = ["plot_study"]

FLOOR = 1e-16


def _column(rows: list[dict[str, Any]], name: str) -> np.ndarray:
    out = []
    for row in rows:
        value = row.get(name)
        out.append(math.nan if value is None else value)
    return np.asarray(out, dtype=object if any(isinstance(v, str) for v in out) else float)


def _positions(values: list[Any]) -> tuple[list[Any], bool]:
    """Distinct axis values in order, and whether they are numbers (else categories)."""
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    distinct = sorted(set(values)) if numeric else list(dict.fromkeys(values))
    return distinct, numeric


def _log_axis(values: list[float]) -> bool:
    positive = [v for v in values if v > 0]
    return len(positive) == len(values) and len(values) > 2 and max(positive) / min(
        positive) > 20


def plot_study(out: str | os.PathLike, study: Study | None = None, metric: str = "q_max",
               dpi: int = 110) -> list[Path]:
    """Draw the plots of a study output folder.

    Args:
        out: The output folder of :func:`vsc.sweep.run_study`.
        study: The study (default: the study file named in the folder's ``study.json``,
            else the folder's copy ``study.toml``).
        metric: The metric to draw (a column of :data:`vsc.sweep.METRICS`).
        dpi: Resolution of the PNG files.

    Returns:
        The files written.

    Raises:
        ParameterError: If the metric is unknown or not kept by the study.
        ScenarioError: If ``out`` is not a study output.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure


    out = Path(out)
    rows = read_runs(out).to_pylist()
    if study is None:  # the study file it was run from, else the copy in the folder
        info = json.loads((out / "study.json").read_text(encoding="utf-8"))
        source = info.get("path")
        study = load_study(source if source and Path(source).is_file()
                           else out / "study.toml")
    if metric not in METRICS or metric not in study.metrics:
        raise ParameterError("--metric", metric, f"one of the study's metrics "
                             f"{list(study.metrics)}")
    folder = out / "plots"
    folder.mkdir(exist_ok=True)
    axes = [a for a in study.axes if a.key != "controller"]
    for row in rows:  # the rows by dotted key (a format-1 output's columns are dotted)
        for axis in axes:
            if axis.key not in row and axis.column in row:
                row[axis.key] = row[axis.column]
    controllers = list(dict.fromkeys(r["controller"] for r in rows)) or ["?"]
    written: list[Path] = []
    colours = [f"C{i}" for i in range(10)]

    def figure(panels: int, width: float = 4.2, height: float = 3.2) -> tuple[Any, list]:
        cols = min(3, max(panels, 1))
        lines = math.ceil(max(panels, 1) / cols)
        fig = Figure(figsize=(width * cols, height * lines), layout="constrained")
        FigureCanvasAgg(fig)
        grid = fig.subplots(lines, cols, squeeze=False)
        flat = list(grid.ravel())
        for extra in flat[panels:]:
            extra.set_visible(False)
        return fig, flat[:panels]

    # ---------------------------------------------------------- metric vs each axis
    if axes:
        fig, panels = figure(len(axes))
        for ax, axis in zip(panels, axes):
            xs_all = [r[axis.key] for r in rows]
            distinct, numeric = _positions(xs_all)
            place = (lambda v: v) if numeric else (lambda v: distinct.index(v))
            top = max([r[metric] for r in rows if r.get(metric) is not None
                       and math.isfinite(r[metric])] or [1.0])
            for c, name in enumerate(controllers):
                mine = [r for r in rows if r["controller"] == name]
                ok = [r for r in mine if r["status"] == "ok" and r.get(metric) is not None]
                bad = [r for r in mine if r["status"] != "ok"]
                colour = colours[c % len(colours)]
                ax.scatter([place(r[axis.key]) for r in ok],
                           [max(r[metric], FLOOR) for r in ok], s=10, alpha=0.5,
                           color=colour)
                if axis.kind != "sample":
                    worst = []
                    for v in distinct:
                        vals = [max(r[metric], FLOOR) for r in ok if r[axis.key] == v]
                        worst.append(max(vals) if vals else math.nan)
                    ax.plot([place(v) for v in distinct], worst, "-", color=colour,
                            label=f"{name} (worst)")
                else:
                    ax.plot([], [], "o", color=colour, label=name)
                if bad:
                    ax.scatter([place(r[axis.key]) for r in bad], [max(top, FLOOR) * 2] *
                               len(bad), marker="x", color=colour, s=30,
                               label=f"{name}: {len(bad)} failed")
            ax.set_yscale("log")
            ax.set_xlabel(axis.key)
            ax.set_ylabel(metric)
            if numeric and _log_axis([float(v) for v in distinct]):
                ax.set_xscale("log")
            if not numeric:
                ax.set_xticks(range(len(distinct)), [str(v) for v in distinct])
            ax.grid(True, which="both", alpha=0.3)
        panels[0].legend(fontsize="small")
        fig.suptitle(f"{study.name}: {metric} against each axis")
        written.append(save_figure(fig, folder / f"{metric}_vs_axes.png", dpi=dpi))

    # ---------------------------------------------------------- heat maps
    pairs = list(itertools.combinations(axes, 2))
    if pairs:
        for name in controllers:
            mine = [r for r in rows if r["controller"] == name]
            fig, panels = figure(len(pairs), 4.4, 3.6)
            for ax, (a, b) in zip(panels, pairs):
                if a.kind == "sample" or b.kind == "sample":
                    ok = [r for r in mine if r["status"] == "ok" and r.get(metric) is not None]
                    art = ax.scatter([r[a.key] for r in ok], [r[b.key] for r in ok],
                                     c=np.log10([max(r[metric], FLOOR) for r in ok]),
                                     s=14, cmap="viridis")
                    bad = [r for r in mine if r["status"] != "ok"]
                    ax.scatter([r[a.key] for r in bad], [r[b.key] for r in bad],
                               marker="x", color="red", s=20)
                    fig.colorbar(art, ax=ax, label=f"log10 {metric}")
                    ax.set_xlabel(a.key)
                    ax.set_ylabel(b.key)
                    continue
                xa, _ = _positions([r[a.key] for r in rows])
                xb, _ = _positions([r[b.key] for r in rows])
                cell = np.full((len(xb), len(xa)), math.nan)
                failed = np.zeros((len(xb), len(xa)), dtype=bool)
                for r in mine:
                    i, j = xb.index(r[b.key]), xa.index(r[a.key])
                    if r["status"] != "ok":
                        failed[i, j] = True
                    elif r.get(metric) is not None:
                        value = max(r[metric], FLOOR)
                        cell[i, j] = value if math.isnan(cell[i, j]) else max(cell[i, j],
                                                                              value)
                art = ax.imshow(np.log10(cell), origin="lower", aspect="auto",
                                cmap="viridis")
                for i, j in zip(*np.nonzero(failed)):
                    ax.text(j, i, "x", ha="center", va="center", color="red",
                            fontsize="large", fontweight="bold")
                ax.set_xticks(range(len(xa)), [f"{v:g}" if isinstance(v, float) else str(v)
                                               for v in xa], rotation=30)
                ax.set_yticks(range(len(xb)), [f"{v:g}" if isinstance(v, float) else str(v)
                                               for v in xb])
                ax.set_xlabel(a.key)
                ax.set_ylabel(b.key)
                fig.colorbar(art, ax=ax, label=f"log10 worst {metric}")
            fig.suptitle(f"{study.name}, {name}: worst {metric} over the other axes "
                         "(x: some run failed)")
            safe = "".join(ch if ch.isalnum() or ch in "_-" else "_" for ch in str(name))
            written.append(save_figure(fig, folder / f"{metric}_heatmap_{safe}.png",
                                       dpi=dpi))
    return written
