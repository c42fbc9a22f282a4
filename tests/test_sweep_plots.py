"""The study pictures (vsc.sweep.plots) drawn from rows made here, on a bundled study's axes."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from vsc.sweep.plots import (
    FLOOR,
    MIN_DECADES,
    STRIP,
    axes_figure,
    colour_norm,
    heatmap_figure,
)
from vsc.sweep.study import load_study

STUDY = load_study("control_rate")
AXES = [a for a in STUDY.axes if a.key != "controller"]
FAILED_CELL = {"simulation.control_period": 4e-3, "plant.motor_inertia": 1.2}


def make_rows(spread: float = 1e-3) -> list[dict]:
    """Two controllers over the study's grid; motor PD 1e4 × worse; one cell of DFL fails."""
    rows = []
    rng = np.random.default_rng(0)
    grid = itertools.product(*(a.values for a in AXES))
    for values in grid:
        point = dict(zip((a.key for a in AXES), values))
        for controller, level in (("dynamic_fl", 1e-6), ("motor_pd", 1e-2)):
            failed = controller == "dynamic_fl" and all(
                point[k] == v for k, v in FAILED_CELL.items()) and point[
                "plant.link_mass"] == 1.0
            value = level * (1.0 + spread * rng.uniform())
            rows.append({**point, "controller": controller,
                         "status": "diverged" if failed else "ok",
                         "q_max": float("nan") if failed else value})
    return rows


def _overlaps(a, b) -> bool:
    return not (a.x1 <= b.x0 or b.x1 <= a.x0 or a.y1 <= b.y0 or b.y1 <= a.y0)


def test_heat_maps_share_one_scale_at_least_a_decade_wide():
    """Both controllers' maps use one colour scale; a 0.1 % spread is not stretched to it."""
    rows = make_rows()
    norm = colour_norm(rows, "q_max")
    assert norm.vmin == pytest.approx(1e-6, rel=1e-2) and norm.vmax == pytest.approx(
        1e-2, rel=1e-2)
    narrow = [r for r in rows if r["controller"] == "motor_pd"]
    tight = colour_norm(narrow, "q_max")
    assert np.log10(tight.vmax / tight.vmin) == pytest.approx(MIN_DECADES)
    for name in ("dynamic_fl", "motor_pd"):
        mine = [r for r in rows if r["controller"] == name]
        fig = heatmap_figure("control_rate", name, mine, AXES, "q_max", norm)
        images = [im for ax in fig.axes for im in ax.get_images()]
        assert len(images) == 3  # one per pair of the three axes
        assert all(im.norm is norm for im in images)
        bars = [ax for ax in fig.axes if ax.get_ylabel().startswith("worst q_max [rad]")]
        assert len(bars) == 1  # one colour bar for the figure, with the unit


def test_a_cell_with_a_failed_run_is_not_coloured_by_the_others():
    """The cell where a run diverged is masked (grey, hatched) and says how many failed."""
    rows = make_rows()
    mine = [r for r in rows if r["controller"] == "dynamic_fl"]
    fig = heatmap_figure("control_rate", "dynamic_fl", mine, AXES, "q_max", colour_norm(
        rows, "q_max"))
    panel = fig.axes[0]  # control period × motor inertia
    (image,) = panel.get_images()
    data = image.get_array()
    periods = list(AXES[0].values)
    inertias = list(AXES[1].values)
    i, j = inertias.index(1.2), periods.index(4e-3)
    assert data.mask[i, j] and data.mask.sum() == 1
    assert [t.get_text() for t in panel.texts] == ["1 failed"]
    assert len(panel.patches) == 1 and panel.patches[0].get_hatch() == "//"


def test_failed_runs_are_not_drawn_as_data_and_axes_have_units():
    """Crosses of unfinished runs sit above the panel; the y axis names the metric's unit."""
    rows = make_rows()
    fig = axes_figure("control_rate", rows, AXES, "q_max")
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert len(panels) == len(AXES)
    for ax in panels:
        assert ax.get_ylabel() == "q_max [rad]"
        low, high = ax.get_ylim()
        assert high < 1.0  # no point was placed near 1e2 for a failed run
        strip = low * (high / low) ** STRIP[0]  # the value at the strip's lower edge
        crosses = 0
        for coll in ax.collections:
            y = coll.get_offsets()[:, 1]
            if "did not finish" in coll.get_label():
                crosses += len(y)
                assert np.all(y > STRIP[0]) and np.all(y < 1.0)  # in the strip
            else:
                assert np.all(y < strip)  # every value below the strip
        assert crosses == 1
    period = panels[0]
    assert period.get_xscale() == "log"  # 0.25–4 ms spans a factor 16
    assert panels[1].get_xscale() == "linear"
    (legend,) = fig.legends
    texts = [t.get_text() for t in legend.get_texts()]
    assert texts == ["dynamic_fl (worst)", "dynamic_fl: 1 did not finish", "motor_pd (worst)"]
    box = legend.get_window_extent(renderer)
    assert not any(_overlaps(box, ax.get_window_extent(renderer)) for ax in panels)


def test_the_floor_keeps_exact_zeros_on_the_log_scales():
    """An exact zero is drawn at the floor, not dropped."""
    rows = make_rows()
    rows[0]["q_max"] = 0.0
    assert colour_norm(rows, "q_max").vmin == pytest.approx(FLOOR)
