"""Tests of vsc.viewer.plots: the Fig. 2 panels and run comparisons, written headless."""

from __future__ import annotations

import re

import numpy as np
import pytest
from matplotlib import image as mpimg

from vsc._labels import joint_label
from vsc.exceptions import OutputExistsError, ParameterError
from vsc.simulation import Results
from vsc.viewer.plots import (
    comparison_figure,
    fig2_figure,
    plot_comparison,
    plot_fig2,
)


def make_results(n: int = 2, error: float = 1e-3, samples: int = 201, seed: int = 0,
                 nan_reference: bool = False) -> Results:
    """A run of n joints whose errors from the references have amplitude `error`."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 2.0, samples)
    q_des = 0.5 * np.sin(2 * np.pi * 0.5 * t[:, None] + rng.uniform(0, 6, n))
    k_des = 100.0 + 50.0 * np.cos(2 * np.pi * 0.25 * t[:, None] + rng.uniform(0, 6, n))
    q = q_des + error * np.sin(7 * t[:, None])
    k = k_des + 100 * error * np.cos(5 * t[:, None])
    if nan_reference:
        q_des[: samples // 4] = np.nan
        k_des[: samples // 4] = np.nan
    zeros = np.zeros_like(q)
    return Results(t=t, q=q, dq=zeros, theta=q, dtheta=zeros, k=k, dk=zeros, s=k, ds=zeros,
                   tau=zeros, tau_k=k, u_k=zeros, q_des=q_des, k_des=k_des, meta={})


def image_spread(path) -> float:
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    return float(np.var(img[..., :3]))


@pytest.mark.parametrize("n", [1, 2, 7])
@pytest.mark.parametrize("nan_reference", [False, True])
def test_fig2_has_the_papers_four_panels_with_units(n, nan_reference):
    """Fig. 2 has panels (a)–(d) with unit labels and one curve per joint (two for (a), (c))."""
    results = make_results(n, nan_reference=nan_reference)
    fig = fig2_figure(results)
    axes = fig.axes
    assert len(axes) == 4
    titles = [ax.get_title() for ax in axes]
    for letter, ax, unit in zip("abcd", axes, ("[rad]", "[rad]", "[N m/rad]", "[N m/rad]")):
        assert ax.get_title().startswith(f"({letter})") and unit in ax.get_ylabel()
    assert "positions" in titles[0] and "stiffness" in titles[2].lower()
    assert all(ax.get_xlabel() == "time [s]" for ax in axes[2:])
    assert [len(ax.lines) for ax in axes] == [2 * n, n, 2 * n, n]
    # Panel (b) draws exactly q − q_des (NaN where there is no reference).
    np.testing.assert_array_equal(axes[1].lines[0].get_ydata(),
                                  results.q[:, 0] - results.q_des[:, 0])


def _overlaps(a, b) -> bool:
    return not (a.x1 <= b.x0 or b.x1 <= a.x0 or a.y1 <= b.y0 or b.y1 <= a.y0)


@pytest.mark.parametrize("n", [2, 7])
def test_fig2_legend_covers_no_panel(n):
    """One legend names every joint and lies outside all four panels (it hides no curve)."""
    fig = fig2_figure(make_results(n))
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    assert all(ax.get_legend() is None for ax in fig.axes)
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == [f"joint {i + 1}" for i in range(n)]
    box = legend.get_window_extent(renderer)
    for ax in fig.axes:
        assert not _overlaps(box, ax.get_window_extent(renderer))
        assert not _overlaps(box, ax.title.get_window_extent(renderer))


@pytest.mark.parametrize("suffix, magic", [(".png", b"\x89PNG"), (".svg", b"<?xml")])
def test_plot_fig2_writes_a_non_blank_file(tmp_path, suffix, magic):
    """With overwrite=True plot_fig2 replaces a file atomically (nothing else left)."""
    target = tmp_path / f"fig2{suffix}"
    target.write_bytes(b"old")
    path = plot_fig2(make_results(), target, dpi=50, overwrite=True)
    assert path == target and path.read_bytes().startswith(magic)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]
    if suffix == ".png":
        assert image_spread(path) > 1e-3


def test_unknown_format_and_bad_joints_are_refused(tmp_path):
    """An unknown suffix or joint index raises ParameterError saying what is valid."""
    with pytest.raises(ParameterError, match=r"\.png"):
        plot_fig2(make_results(), tmp_path / "fig2.nope")
    with pytest.raises(ParameterError, match="joints"):
        fig2_figure(make_results(2), joints=[5])
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("scale", ["log", "linear"])
def test_comparison_draws_every_run_on_shared_axes(tmp_path, scale):
    """Each run is drawn on both panels; log scale shows max |error| per run, ≥ the floor."""
    runs = [make_results(2, error=e, seed=i) for i, e in enumerate((1e-10, 1e-6, 1e-2))]
    labels = ["FL continuous", "FL sampled", "baseline PD"]
    fig = comparison_figure(runs, labels, scale=scale)
    assert len(fig.axes) == 2
    per_run = 1 if scale == "log" else 2
    for ax in fig.axes:
        assert len(ax.lines) == per_run * len(runs)
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert all(any(lab in entry for entry in legend) for lab in labels)
    assert "[rad]" in fig.axes[0].get_ylabel() and "[N m/rad]" in fig.axes[1].get_ylabel()
    if scale == "log":
        assert fig.axes[0].get_yscale() == "log"
        worst = fig.axes[0].lines[2].get_ydata()
        expected = np.max(np.abs(runs[2].q - runs[2].q_des), axis=1)
        np.testing.assert_allclose(worst, np.maximum(expected, 1e-16))
    path = plot_comparison(runs, labels, tmp_path / f"cmp_{scale}.png", scale=scale, dpi=50)
    assert image_spread(path) > 1e-3


def test_comparison_checks_labels_and_joint_counts(tmp_path):
    """Mismatched labels, joint counts, empty input or unknown scale raise ParameterError."""
    a, b = make_results(2), make_results(3)
    with pytest.raises(ParameterError, match="labels"):
        comparison_figure([a, a], ["one"])
    with pytest.raises(ParameterError, match="same number of joints"):
        comparison_figure([a, b], ["a", "b"])
    with pytest.raises(ParameterError, match="at least one"):
        comparison_figure([], [])
    with pytest.raises(ParameterError, match="log"):
        comparison_figure([a], ["a"], scale="cubic")


def test_plots_need_no_display(tmp_path, monkeypatch):
    """Without DISPLAY the figure is still drawn (an Agg canvas, no pyplot window)."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    fig = fig2_figure(make_results())
    assert type(fig.canvas).__name__ == "FigureCanvasAgg"
    assert image_spread(plot_fig2(make_results(), tmp_path / "x.png", dpi=50)) > 1e-3


WRITERS = {
    "plot_fig2": lambda r, path, **kw: plot_fig2(r, path, dpi=30, **kw),
    "plot_comparison": lambda r, path, **kw: plot_comparison([r, r], ["a", "b"], path, dpi=30,
                                                             **kw),
    "Results.save": lambda r, path, **kw: r.save(path, **kw),
}


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_python_writers_keep_an_existing_file_unless_overwrite(tmp_path, writer):
    """An existing file is refused by name (OutputExistsError) and kept byte for byte.

    overwrite=True replaces it, and a new path needs no flag.
    """
    write = WRITERS[writer]
    suffix = ".npz" if writer == "Results.save" else ".png"
    mine = tmp_path / f"mine{suffix}"
    mine.write_bytes(b"the user's own file")
    with pytest.raises(OutputExistsError, match=re.escape(str(mine)) + ".*overwrite=True"):
        write(make_results(), mine)
    assert mine.read_bytes() == b"the user's own file"
    assert sorted(p.name for p in tmp_path.iterdir()) == [mine.name], "no temporary file"
    write(make_results(), mine, overwrite=True)
    assert mine.read_bytes() != b"the user's own file"
    fresh = write(make_results(), tmp_path / f"fresh{suffix}")
    assert fresh.stat().st_size > 0


@pytest.mark.parametrize("names, expected", [
    (None, ["joint 1", "joint 2", "joint 3"]),
    (["joint1", "Joint_2", "elbow"], ["joint 1", "joint 2", "joint 3 (elbow)"]),
    (["panda_joint1", "panda_joint2", "panda_joint3"],
     ["joint 1 (panda_joint1)", "joint 2 (panda_joint2)", "joint 3 (panda_joint3)"]),
])
def test_legends_name_joints_by_number_and_name_as_errors_do(names, expected):
    """Each curve's legend label is joint_label(i, name), as the range errors name joints.

    The 1-based number, then the URDF name unless it only repeats the number.
    """
    results = make_results(3)
    if names is not None:
        results.meta = {"robot": {"joint_names": names}}
    fig = fig2_figure(results)
    assert [line.get_label() for line in fig.axes[1].lines] == expected
    assert [joint_label(i, None if names is None else names[i]) for i in range(3)] == expected
