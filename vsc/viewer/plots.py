"""Plots of simulation results: the paper's Fig. 2 and comparisons of several runs.

The figures are drawn with matplotlib's object API on an Agg canvas (no pyplot, no display
needed, no global figure state), so they work headless and in threads.

Fig. 2 of the paper ("Full state linearization via dynamic feedback") has four panels:
(a) joint positions, (b) position errors, (c) joint stiffness and (d) stiffness errors.
"""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vsc._io import MARK, write_atomic
from vsc._labels import joint_label
from vsc._version import __version__
from vsc.exceptions import ParameterError
from vsc.viewer._data import trajectory

#: Smallest value drawn on logarithmic error axes (exact zeros are drawn here).
LOG_FLOOR: float = 1e-16
#: Most entries per row of a figure's legend (it sits below the panels).
LEGEND_COLUMNS: int = 7


def _new_figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _joint_names(results: Any, n: int) -> list[str]:
    """The legend label of each joint (:func:`vsc._labels.joint_label`, as errors name it)."""
    meta = getattr(results, "meta", None) or {}
    names = meta.get("joint_names")
    robot = meta.get("robot")
    if names is None and isinstance(robot, dict):
        names = robot.get("joint_names")
    if not (isinstance(names, (list, tuple)) and len(names) == n):
        names = [None] * n
    return [joint_label(i, None if name is None else str(name)) for i, name in enumerate(names)]


def _joints(joints: Sequence[int] | None, n: int) -> list[int]:
    if joints is None:
        return list(range(n))
    out = [int(j) for j in joints]
    bad = [j for j in out if not 0 <= j < n]
    if bad or not out:
        raise ParameterError("joints", list(joints), f"indices in [0, {n - 1}], at least one")
    return out


def fig2_figure(results: Any, *, joints: Sequence[int] | None = None,
                title: str | None = None):
    """The paper's Fig. 2 for a run, as a matplotlib ``Figure`` with four axes.

    Panels: (a) q and q_des [rad], (b) q − q_des [rad], (c) σ and σ_des [N m/rad],
    (d) σ − σ_des [N m/rad], all against time [s]. Desired values are dashed; NaN (no
    reference) is left blank. A run whose controller estimated parameters online
    (``results.estimates``, ``[controller] adapt``) has a third row: (e) the estimated
    masses [kg] and factors (link factors, motor inertia and damping over their nominal
    values) and (f) the other estimates (the centre of mass [m]), each with the
    plant's true value dashed when the run had a ``[plant]`` table
    (``meta["estimates"]["true"]``).

    Args:
        results: A :class:`vsc.simulation.Results`.
        joints: Joint indices to draw (default all).
        title: Figure title (default none).

    Returns:
        The ``matplotlib.figure.Figure``; ``fig.axes`` are panels (a)–(d), then (e), (f)
        with estimates.

    Raises:
        ParameterError: If a joint index is out of range.
    """
    traj = trajectory(results)
    n = traj.q.shape[1]
    picked = _joints(joints, n)
    names = _joint_names(results, n)
    estimates = getattr(results, "estimates", None)
    fig = _new_figure(11.0, 7.0 if estimates is None else 10.0)
    axes = fig.subplots(2 if estimates is None else 3, 2, sharex=True)
    (ax_q, ax_eq), (ax_k, ax_ek) = axes[:2]
    colors = [f"C{i % 10}" for i in range(n)]
    for j in picked:
        c = colors[j]
        ax_q.plot(traj.t, traj.q[:, j], color=c, label=names[j])
        ax_q.plot(traj.t, traj.q_des[:, j], color=c, linestyle="--", linewidth=1.0)
        ax_eq.plot(traj.t, traj.q[:, j] - traj.q_des[:, j], color=c, label=names[j])
        ax_k.plot(traj.t, traj.k[:, j], color=c, label=names[j])
        ax_k.plot(traj.t, traj.k_des[:, j], color=c, linestyle="--", linewidth=1.0)
        ax_ek.plot(traj.t, traj.k[:, j] - traj.k_des[:, j], color=c, label=names[j])
    ax_q.set_title("(a) Joint positions (solid q, dashed q$_{des}$)")
    ax_q.set_ylabel("q [rad]")
    ax_eq.set_title("(b) Position errors")
    ax_eq.set_ylabel("q − q$_{des}$ [rad]")
    ax_k.set_title("(c) Joint stiffness (solid σ, dashed σ$_{des}$)")
    ax_k.set_ylabel("σ [N m/rad]")
    ax_ek.set_title("(d) Stiffness errors")
    ax_ek.set_ylabel("σ − σ$_{des}$ [N m/rad]")
    if estimates is not None:
        _estimate_panels(axes[2], traj.t, np.asarray(estimates, dtype=float),
                         (getattr(results, "meta", None) or {}).get("estimates") or {})
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    handles, labels = ax_q.get_legend_handles_labels()
    _figure_legend(fig, handles, labels)
    if title:
        fig.suptitle(title)
    return fig


def _estimate_panels(axes: Any, t: np.ndarray, estimates: np.ndarray,
                     info: dict[str, Any]) -> None:
    """(e) masses [kg] and factors (× nominal), (f) the others; true values dashed.

    An estimate with a nonzero nominal value that is not a mass (a link factor, a motor
    inertia or damping) is drawn divided by its nominal value (``info["nominal"]``).
    """
    count = estimates.shape[1]
    names = list(info.get("names") or [f"estimate {i}" for i in range(count)])
    units = list(info.get("units") or [""] * count)
    nominal = list(info.get("nominal") or [None] * count)
    true = info.get("true")
    ax_m, ax_o = axes
    others, ratios, masses = [], False, False
    for i in range(count):
        scale = nominal[i] if units[i] != "kg" and nominal[i] else None
        ax = ax_m if units[i] == "kg" or scale else ax_o
        if ax is ax_o:
            others.append(units[i])
        ratios |= scale is not None
        masses |= units[i] == "kg"
        scale = scale or 1.0
        color = f"C{i % 10}"
        label = names[i] if scale == 1.0 or units[i] == "x nominal" else f"{names[i]} / nominal"
        ax.plot(t, estimates[:, i] / scale, color=color, label=label)
        if true is not None and i < len(true) and true[i] is not None:
            ax.axhline(float(true[i]) / scale, color=color, linestyle="--", linewidth=1.0)
    what = " and ".join(w for w, on in (("mass", masses), ("factors", ratios)) if on)
    ax_m.set_title(f"(e) Estimated {what or 'mass'} (dashed: the plant's)")
    ax_m.set_ylabel(", ".join(u for u, on in (("[kg]", masses), ("[× nominal]", ratios))
                              if on) or "[kg]")
    ax_o.set_title("(f) Other estimates (dashed: the plant's)")
    ax_o.set_ylabel(f"[{', '.join(sorted(set(others)))}]" if others else "")
    for ax in axes:
        if ax.get_lines():
            ax.legend(fontsize="small", loc="best")


def _figure_legend(fig: Any, handles: list, labels: list[str]) -> None:
    """One legend for the whole figure, below the panels, so that it covers no curve.

    Its columns grow with the entries (at most :data:`LEGEND_COLUMNS` per row).
    """
    if not handles:
        return
    fig.legend(handles, labels, loc="outside lower center", fontsize="small",
               ncol=min(len(handles), LEGEND_COLUMNS), frameon=False)


def comparison_figure(results: Sequence[Any], labels: Sequence[str], *,
                      scale: str = "log", joints: Sequence[int] | None = None):
    """Tracking errors of several runs on shared axes, as a matplotlib ``Figure``.

    With ``scale="log"`` each run is one curve per panel: the largest error over the chosen
    joints, max_i |q_i − q_des,i| and max_i |σ_i − σ_des,i|, on a logarithmic axis (so
    errors of 1e-12 and 1e-2 can be compared). With ``scale="linear"`` the signed error of
    every joint is drawn (colour = run, line style = joint).

    Args:
        results: The runs (same number of joints; time grids may differ).
        labels: One legend label per run.
        scale: ``"log"`` or ``"linear"``.
        joints: Joint indices to include (default all).

    Returns:
        The ``Figure``; ``fig.axes`` are (a) position errors and (b) stiffness errors.

    Raises:
        ParameterError: If there is no run, labels do not match the runs, the runs have
            different numbers of joints, ``scale`` is unknown or a joint is out of range.
    """
    runs = list(results)
    labels = [str(x) for x in labels]
    if not runs:
        raise ParameterError("results", [], "at least one Results")
    if len(labels) != len(runs):
        raise ParameterError("labels", labels, f"{len(runs)} labels, one per run")
    if scale not in ("log", "linear"):
        raise ParameterError("scale", scale, "'log' or 'linear'")
    trajs = [trajectory(r) for r in runs]
    n = trajs[0].q.shape[1]
    if any(tr.q.shape[1] != n for tr in trajs):
        raise ParameterError("results", [tr.q.shape[1] for tr in trajs],
                             "runs with the same number of joints")
    picked = _joints(joints, n)
    names = _joint_names(runs[0], n)
    fig = _new_figure(10.0, 6.5)
    ax_q, ax_k = fig.subplots(2, 1, sharex=True)
    styles = ["-", "--", ":", "-."]
    for r, (tr, label) in enumerate(zip(trajs, labels)):
        color = f"C{r % 10}"
        eq = (tr.q - tr.q_des)[:, picked]
        ek = (tr.k - tr.k_des)[:, picked]
        if scale == "log":
            for ax, err in ((ax_q, eq), (ax_k, ek)):
                with np.errstate(invalid="ignore"):
                    worst = np.max(np.abs(np.nan_to_num(err, nan=-np.inf)), axis=1)
                worst = np.where(np.isfinite(worst), np.maximum(worst, LOG_FLOOR), np.nan)
                ax.semilogy(tr.t, worst, color=color, label=label)
        else:
            for c, j in enumerate(picked):
                style = styles[c % len(styles)]
                ax_q.plot(tr.t, eq[:, c], color=color, linestyle=style,
                          label=f"{label}, {names[j]}")
                ax_k.plot(tr.t, ek[:, c], color=color, linestyle=style,
                          label=f"{label}, {names[j]}")
    if scale == "log":
        ax_q.set_ylabel("max$_i$ |q$_i$ − q$_{des,i}$| [rad]")
        ax_k.set_ylabel("max$_i$ |σ$_i$ − σ$_{des,i}$| [N m/rad]")
    else:
        ax_q.set_ylabel("q − q$_{des}$ [rad]")
        ax_k.set_ylabel("σ − σ$_{des}$ [N m/rad]")
    ax_q.set_title("(a) Position errors")
    ax_k.set_title("(b) Stiffness errors")
    ax_k.set_xlabel("time [s]")
    for ax in (ax_q, ax_k):
        ax.grid(True, alpha=0.3, which="both")
    handles, entries = ax_q.get_legend_handles_labels()
    _figure_legend(fig, handles, entries)
    return fig


def save_figure(fig: Any, path: str | os.PathLike, dpi: int = 120, *,
                overwrite: bool = True) -> Path:
    """Write a figure atomically; the format follows the suffix (.png, .pdf, .svg, ...).

    Args:
        fig: A matplotlib ``Figure``.
        path: Image file.
        dpi: Resolution of raster formats [dots per inch].
        overwrite: Whether an existing file may be replaced (the internal default: callers
            that write into a folder of their own, e.g. a study's plots; the public
            :func:`plot_fig2` and :func:`plot_comparison` default to ``False``).

    Raises:
        ParameterError: If the suffix is not a format matplotlib writes.
        OutputExistsError: If ``overwrite`` is false and ``path`` exists.
    """
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    supported = fig.canvas.get_supported_filetypes()
    if fmt not in supported:
        raise ParameterError("path", str(path),
                             "a file name ending in one of " +
                             ", ".join("." + s for s in sorted(supported)))
    buffer = io.BytesIO()
    fig.savefig(buffer, format=fmt, dpi=dpi, metadata=_metadata(fmt))
    return write_atomic(path, buffer.getvalue(), overwrite=overwrite)


def _metadata(fmt: str) -> dict[str, str] | None:
    """Metadata carrying vsc's mark (:data:`vsc._io.MARK`) where the format has a field."""
    text = f"vsc {__version__} {MARK}"
    if fmt == "png":
        return {"Software": text}
    if fmt in ("pdf", "svg", "ps", "eps"):
        return {"Creator": text}
    return None


def plot_fig2(results: Any, path: str | os.PathLike, *, joints: Sequence[int] | None = None,
              title: str | None = None, dpi: int = 120, overwrite: bool = False) -> Path:
    """Draw the paper's Fig. 2 for a run (see :func:`fig2_figure`) and write it atomically.

    Args:
        results: A :class:`vsc.simulation.Results`.
        path: Image file (.png, .pdf, .svg, ...).
        joints: Joint indices to draw (default all).
        title: Figure title.
        dpi: Resolution of raster formats [dots per inch].
        overwrite: Whether an existing file at ``path`` may be replaced.

    Returns:
        The path written.

    Raises:
        ParameterError: If the suffix is unknown or a joint index is out of range.
        OutputExistsError: If ``path`` exists and ``overwrite`` is false.
    """
    return save_figure(fig2_figure(results, joints=joints, title=title), path, dpi=dpi,
                       overwrite=overwrite)


def plot_comparison(results: Sequence[Any], labels: Sequence[str], path: str | os.PathLike,
                    *, scale: str = "log", joints: Sequence[int] | None = None,
                    dpi: int = 120, overwrite: bool = False) -> Path:
    """Draw the errors of several runs on shared axes (see :func:`comparison_figure`).

    Args:
        results: The runs, e.g. FL continuous, FL sampled and a baseline PD.
        labels: One label per run.
        path: Image file (.png, .pdf, .svg, ...).
        scale: ``"log"`` (largest error per run) or ``"linear"`` (signed, every joint).
        joints: Joint indices to include.
        dpi: Resolution of raster formats [dots per inch].
        overwrite: Whether an existing file at ``path`` may be replaced.

    Returns:
        The path written.

    Raises:
        ParameterError: As :func:`comparison_figure`, or for an unknown suffix.
        OutputExistsError: If ``path`` exists and ``overwrite`` is false.
    """
    fig = comparison_figure(results, labels, scale=scale, joints=joints)
    return save_figure(fig, path, dpi=dpi, overwrite=overwrite)
