"""The grid of sampled mode (integrators.hold_grid), walked by the Python and compiled loops."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vsc.simulation.integrators import hold_grid, sample_grid


@pytest.mark.parametrize(("period", "sample_period", "duration", "step"), [
    (1e-3, 1e-3, 0.05, 1e-4),    # control and sample instants coincide
    (2e-3, 5e-4, 0.0503, 3e-4),  # samples between control instants; a short last interval
    (1e-3, 3e-3, 0.02, None),    # fewer samples than control instants; scipy (no RK4 step)
])
def test_hold_grid_merges_the_instants_and_divides_each_interval(period, sample_period,
                                                                 duration, step):
    """Every control and sample instant is one point; each interval gets whole RK4 steps."""
    t0 = 0.25
    samples = sample_grid(t0, t0 + duration, sample_period)
    controls = sample_grid(t0, t0 + duration, period)
    points, is_sample, is_control, counts = hold_grid(t0, t0 + duration, period, samples,
                                                      step, sample_period)
    assert np.all(np.diff(points) > 0.0)
    assert is_sample.sum() == samples.size and is_control.sum() == controls.size
    np.testing.assert_allclose(points[is_sample], samples, rtol=0, atol=1e-12)
    np.testing.assert_allclose(points[is_control], controls, rtol=0, atol=1e-12)
    assert points[0] == t0 and points[-1] == t0 + duration
    assert counts.shape == (points.size - 1,) and counts.dtype == np.int64
    if step is None:
        assert np.all(counts == 1)
        return
    gaps = np.diff(points)
    h = gaps / counts
    assert np.all(h <= step * (1.0 + 1e-9))  # never longer than the step asked for
    assert np.all((counts == 1) | (gaps > (counts - 1) * step))  # and no more steps
    assert all(c == max(1, math.ceil(g / step - 1e-9)) for g, c in zip(gaps, counts))
