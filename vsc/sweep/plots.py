"""Plots of a study's rows: the error against each axis, heat maps over pairs of axes.

Drawn with matplotlib's object API on an Agg canvas (as :mod:`vsc.viewer.plots`), written
atomically into ``OUT/plots/``:

- ``<metric>_vs_axes.png``: one panel per axis; per controller, every finished run as a
  dot and the worst (largest) value at each axis value as a line (for list and grid axes).
  Runs that diverged, failed or timed out are no data: they are counted in the legend and
  marked with crosses in a shaded strip at the top of each panel, above every value.
- ``<metric>_heatmap_<controller>.png``: one panel per pair of list/grid axes, the
  worst value over the other axes in each cell; a cell where some run did not finish is
  grey and hatched, labelled with the count ("2 failed"), never coloured by the runs that
  did finish. A pair with a sampled axis is a scatter coloured by the metric.

Runs are grouped by controller: by the ``controller_label`` column when the study has a
table-valued ``controller`` axis (so two tables of one type stay apart), else by the
``controller`` column; a table-valued axis is drawn at its labels (``<key>_label``). A plot
is never written over a file vsc did not write.

The metric is on a log colour/y scale (values below :data:`FLOOR` are drawn at it). Every
heat map of a study shares one colour scale (the range of the metric over all finished
runs and controllers, at least :data:`MIN_DECADES` decades wide), so a 0.1 % spread does
not look like a dramatic one and two controllers' maps can be compared by colour. Axes
whose values are positive and span a ratio of :data:`LOG_RATIO` or more (a control period
of 0.25–4 ms, encoder counts) are drawn on a log scale.
"""

from __future__ import annotations

import itertools
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from vsc._io import check_output_file
from vsc.exceptions import ParameterError
from vsc.sweep.runner import read_runs
from vsc.sweep.study import METRIC_UNITS, METRICS, Study, load_study

__all__ = ["plot_study"]

#: Smallest value drawn on the log scales (exact zeros are drawn here).
FLOOR = 1e-16
#: Narrowest colour scale of the heat maps, in decades of the metric.
MIN_DECADES = 1.0
#: Where the strip of unfinished runs starts on an axis panel (fraction of its height, from
#: the bottom; the strip holds no data).
STRIP: tuple[float] = (0.88,)
#: An axis of positive numbers spanning at least this ratio is drawn on a log scale.
LOG_RATIO = 5.0


def _positions(values: list[Any]) -> tuple[list[Any], bool]:
    """Distinct axis values in order, and whether they are numbers (else categories)."""
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    distinct = sorted(set(values)) if numeric else list(dict.fromkeys(values))
    return distinct, numeric


def _log_axis(values: list[float]) -> bool:
    positive = [v for v in values if v > 0]
    return (len(positive) == len(values) and len(set(values)) > 2
            and max(positive) / min(positive) >= LOG_RATIO)


def _label(metric: str) -> str:
    return f"{metric} [{METRIC_UNITS.get(metric, '?')}]"


def _finished(row: dict[str, Any], metric: str) -> bool:
    value = row.get(metric)
    return (row.get("status") == "ok" and isinstance(value, (int, float))
            and math.isfinite(value))


def _tick(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def colour_norm(rows: list[dict[str, Any]], metric: str) -> Any:
    """The one log colour scale of a study's heat maps (every finished run, all controllers).

    Args:
        rows: The study's rows.
        metric: The metric column.

    Returns:
        A ``matplotlib.colors.LogNorm`` spanning the finished runs' values, widened
        symmetrically (in decades) to at least :data:`MIN_DECADES`.
    """
    from matplotlib.colors import LogNorm

    values = [max(r[metric], FLOOR) for r in rows if _finished(r, metric)] or [1.0]
    low, high = math.log10(min(values)), math.log10(max(values))
    if high - low < MIN_DECADES:
        middle = 0.5 * (low + high)
        low, high = middle - 0.5 * MIN_DECADES, middle + 0.5 * MIN_DECADES
    return LogNorm(vmin=10.0 ** low, vmax=10.0 ** high)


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
        OutputNotOursError: If ``plots/`` holds a file of a plot's name that vsc did not
            write (it is never replaced).
    """
    from vsc.viewer.plots import save_figure  # here: the viewer package needs meshcat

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
    group = ("controller_label" if any(a.key == "controller" and a.tabular
                                       for a in study.axes) else "controller")
    for row in rows:  # draw table-valued axes at their labels
        row["controller"] = row.get(group, row.get("controller"))
        for axis in axes:
            if axis.tabular and axis.label_column in row:
                row[axis.key] = row[axis.label_column]
    written: list[Path] = []
    if axes:
        fig = axes_figure(study.name, rows, axes, metric)
        written.append(save_figure(fig, _target(folder / f"{metric}_vs_axes.png"), dpi=dpi))
    if len(axes) >= 2:
        norm = colour_norm(rows, metric)
        for name in _controllers(rows):
            fig = heatmap_figure(study.name, name, [r for r in rows if r["controller"] == name],
                                 axes, metric, norm)
            safe = "".join(ch if ch.isalnum() or ch in "_-" else "_" for ch in str(name))
            written.append(save_figure(fig, _target(folder / f"{metric}_heatmap_{safe}.png"),
                                       dpi=dpi))
    return written


def _target(path: Path) -> Path:
    """``path`` if vsc may write it: absent, or a plot vsc wrote (never a user's file).

    Raises:
        OutputNotOursError: If a file vsc did not write is there.
    """
    return check_output_file(path, force=True)


def _controllers(rows: list[dict[str, Any]]) -> list[Any]:
    return list(dict.fromkeys(r["controller"] for r in rows)) or ["?"]


def _figure(panels: int, width: float, height: float) -> tuple[Any, list]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cols = min(3, max(panels, 1))
    lines = math.ceil(max(panels, 1) / cols)
    fig = Figure(figsize=(width * cols, height * lines + 0.6), layout="constrained")
    FigureCanvasAgg(fig)
    flat = list(fig.subplots(lines, cols, squeeze=False).ravel())
    for extra in flat[panels:]:
        extra.set_visible(False)
    return fig, flat[:panels]


def axes_figure(name: str, rows: list[dict[str, Any]], axes: list, metric: str) -> Any:
    """The metric against each axis, per controller (see the module doc).

    Args:
        name: The study's name (for the title).
        rows: The study's rows (``controller``, ``status``, the axis keys, ``metric``).
        axes: The study's axes to draw (no ``controller`` axis).
        metric: The metric column.

    Returns:
        The ``Figure``: one panel per axis, one legend below them.
    """
    from vsc.viewer.plots import LEGEND_COLUMNS

    fig, panels = _figure(len(axes), 4.2, 3.2)
    controllers = _controllers(rows)
    for ax, axis in zip(panels, axes):
        distinct, numeric = _positions([r[axis.key] for r in rows])
        place = (lambda v: v) if numeric else distinct.index
        for c, controller in enumerate(controllers):
            _draw_controller(ax, axis, [r for r in rows if r["controller"] == controller],
                             controller, f"C{c % 10}", metric, place, distinct)
        ax.set_yscale("log")
        _strip(ax, rows, metric)
        ax.set_xlabel(axis.key)
        ax.set_ylabel(_label(metric))
        if numeric and _log_axis([float(v) for v in distinct]):
            ax.set_xscale("log")
            ax.set_xticks(distinct, [_tick(v) for v in distinct])
            ax.minorticks_off()
        if not numeric:
            ax.set_xticks(range(len(distinct)), [str(v) for v in distinct])
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = panels[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", fontsize="small",
               ncol=min(len(handles), LEGEND_COLUMNS), frameon=False)
    fig.suptitle(f"{name}: {metric} against each axis")
    return fig


def _draw_controller(ax: Any, axis: Any, mine: list[dict[str, Any]], controller: Any,
                     colour: str, metric: str, place: Any, distinct: list[Any]) -> None:
    """One controller's dots, worst line and unfinished runs on one axis panel."""
    ok = [r for r in mine if _finished(r, metric)]
    bad = [r for r in mine if r.get("status") != "ok"]
    ax.scatter([place(r[axis.key]) for r in ok], [max(r[metric], FLOOR) for r in ok],
               s=10, alpha=0.5, color=colour)
    if axis.kind != "sample":
        worst = []
        for v in distinct:
            vals = [max(r[metric], FLOOR) for r in ok if r[axis.key] == v]
            worst.append(max(vals) if vals else math.nan)
        ax.plot([place(v) for v in distinct], worst, "-", color=colour,
                label=f"{controller} (worst)")
    else:
        ax.plot([], [], "o", color=colour, label=str(controller))
    if bad:  # in the strip at the top of the panel: x in data, y in axes coordinates
        ax.scatter([place(r[axis.key]) for r in bad], [STRIP[0] + 0.5 * (1.0 - STRIP[0])]
                   * len(bad), marker="x", color=colour, s=30,
                   transform=ax.get_xaxis_transform(),
                   label=f"{controller}: {len(bad)} did not finish")


def _strip(ax: Any, rows: list[dict[str, Any]], metric: str) -> None:
    """Keep the top :data:`STRIP` of a log panel free of data, shaded, for unfinished runs."""
    from matplotlib.patches import Rectangle

    values = [max(r[metric], FLOOR) for r in rows if _finished(r, metric)] or [1.0]
    low, high = math.log10(min(values)), math.log10(max(values))
    span = max(high - low, 1.0)
    low, high = low - 0.05 * span, high + 0.05 * span
    top = low + (high - low) / STRIP[0]
    ax.set_ylim(10.0 ** low, 10.0 ** top)
    ax.add_patch(Rectangle((0.0, STRIP[0]), 1.0, 1.0 - STRIP[0], transform=ax.transAxes,
                           facecolor="0.92", edgecolor="none", zorder=0))
    ax.text(0.01, 0.5 * (1.0 + STRIP[0]), "did not finish", transform=ax.transAxes,
            fontsize="x-small", color="0.4", va="center")


def heatmap_figure(name: str, controller: Any, mine: list[dict[str, Any]], axes: list,
                   metric: str, norm: Any) -> Any:
    """One controller's worst metric over each pair of axes, on the study's colour scale.

    Args:
        name: The study's name (for the title).
        controller: The controller's name or label.
        mine: That controller's rows.
        axes: The study's axes (no ``controller`` axis).
        metric: The metric column.
        norm: The shared colour scale (:func:`colour_norm`).

    Returns:
        The ``Figure``: one panel per pair of axes and one colour bar for all of them.
    """
    pairs = list(itertools.combinations(axes, 2))
    fig, panels = _figure(len(pairs), 4.0, 3.4)
    art = None
    for ax, (a, b) in zip(panels, pairs):
        if a.kind == "sample" or b.kind == "sample":
            art = _scatter_panel(ax, a, b, mine, metric, norm)
        else:
            art = _cell_panel(ax, a, b, mine, metric, norm)
        ax.set_xlabel(a.key)
        ax.set_ylabel(b.key)
    if art is not None:
        fig.colorbar(art, ax=panels, label=f"worst {_label(metric)}", shrink=0.9)
    fig.suptitle(f"{name}, {controller}: worst {metric} over the other axes (grey, "
                 "hatched: some run did not finish)")
    return fig


def _scatter_panel(ax: Any, a: Any, b: Any, mine: list[dict[str, Any]], metric: str,
                   norm: Any) -> Any:
    ok = [r for r in mine if _finished(r, metric)]
    art = ax.scatter([r[a.key] for r in ok], [r[b.key] for r in ok],
                     c=[max(r[metric], FLOOR) for r in ok], s=14, cmap="viridis", norm=norm)
    bad = [r for r in mine if r.get("status") != "ok"]
    ax.scatter([r[a.key] for r in bad], [r[b.key] for r in bad], marker="x", color="0.3",
               s=20)
    return art


def _cell_panel(ax: Any, a: Any, b: Any, mine: list[dict[str, Any]], metric: str,
                norm: Any) -> Any:
    from matplotlib.patches import Rectangle

    xa, _ = _positions([r[a.key] for r in mine])
    xb, _ = _positions([r[b.key] for r in mine])
    cell = np.full((len(xb), len(xa)), math.nan)
    failed = np.zeros((len(xb), len(xa)), dtype=int)
    for r in mine:
        i, j = xb.index(r[b.key]), xa.index(r[a.key])
        if r.get("status") != "ok":
            failed[i, j] += 1
        elif _finished(r, metric):
            cell[i, j] = np.fmax(cell[i, j], max(r[metric], FLOOR))
    art = ax.imshow(np.ma.masked_where(failed > 0, cell), origin="lower", aspect="auto",
                    cmap="viridis", norm=norm)
    for i, j in zip(*np.nonzero(failed)):
        ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1.0, 1.0, facecolor="0.8",
                               edgecolor="0.4", hatch="//", linewidth=0.5))
        ax.text(j, i, f"{failed[i, j]} failed", ha="center", va="center", color="0.1",
                fontsize="small", bbox={"facecolor": "white", "alpha": 0.7, "pad": 1,
                                        "linewidth": 0})
    ax.set_xticks(range(len(xa)), [_tick(v) for v in xa], rotation=30)
    ax.set_yticks(range(len(xb)), [_tick(v) for v in xb])
    return art
