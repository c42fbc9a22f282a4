"""The sample log of both loops (vsc.simulation.sample_log): σ, σ̇ and the rigid blanks."""

from __future__ import annotations

import numpy as np
import pytest
from shared import get_arm

from vsc.model import VariableStiffnessArm, VsaParameters, model_arrays
from vsc.simulation.sample_log import (
    RIGID_BLANK,
    blank_rigid,
    nb_log_row,
    nb_spring_rates,
    spring_rates,
)
from vsc.stiffness.registry import kinds

ARM = get_arm("two_link_planar")
PARAMS = VsaParameters.from_file("two_link_planar", ARM.n)


def _plant(kind):
    return VariableStiffnessArm(ARM, kind.example(PARAMS), PARAMS)


def _state(plant, rng):
    """Random q, q̇, θ̇, ṡ; θ and s solved for a σ well inside the range."""
    n = plant.n
    low, high = plant.stiffness_bounds()
    q = rng.uniform(-0.3, 0.3, n)
    sigma = low + (high - low) * rng.uniform(0.3, 0.7, n)
    theta, s = plant.stiffness.solve_slots(q, sigma * rng.normal(0, 0.01, n), sigma)
    dq = rng.normal(0, 0.5, n)
    ds = (rng.normal(0, 0.05, n) * np.abs(s) if plant.stiffness.has_stiffness_input
          else np.zeros(n))
    return q, dq, theta, dq + rng.normal(0, 0.05, n), s, ds


def _rates(model, q, dq, theta, dtheta, s, ds):
    f, df, _ = model.f(s)
    _, dg, ddg, _ = model.g(q - theta)
    return spring_rates(f, df, dg, ddg, ds, dq - dtheta)


@pytest.mark.parametrize("kind", kinds(), ids=lambda kind: kind.name)
def test_logged_rate_is_the_derivative_of_the_logged_stiffness(kind):
    """σ is the model's joint_stiffness; σ̇ is dσ/dt along (q̇, θ̇, ṡ) by central differences."""
    plant = _plant(kind)
    model = plant.stiffness
    rng = np.random.default_rng([ord(c) for c in kind.name])
    for _ in range(3):
        q, dq, theta, dtheta, s, ds = _state(plant, rng)
        sigma, rate = _rates(model, q, dq, theta, dtheta, s, ds)
        np.testing.assert_allclose(sigma, model.joint_stiffness(q, theta, s), rtol=1e-14)
        eps = 1e-6
        ahead = model.joint_stiffness(q + eps * dq, theta + eps * dtheta, s + eps * ds)
        behind = model.joint_stiffness(q - eps * dq, theta - eps * dtheta, s - eps * ds)
        scale = np.abs(sigma) * (np.abs(dq) + np.abs(dtheta) + 1.0)
        np.testing.assert_allclose(rate, (ahead - behind) / (2 * eps), rtol=0,
                                   atol=1e-6 * scale.max())


def test_compiled_row_is_the_python_row():
    """nb_log_row's σ, σ̇ (scalars in numba) equal spring_rates' (arrays, py_func) to 1e-13."""
    plant = _plant(next(kind for kind in kinds() if kind.name == "direct"))
    sp = model_arrays(plant).stiffness
    rng = np.random.default_rng(7)
    n = plant.n
    rows = 4
    xs, us = np.zeros((rows, 6 * n)), np.zeros((rows, 2 * n))
    sk, sat = np.zeros((rows, 2, n)), np.zeros((rows, 2 * n), dtype=np.bool_)
    for i in range(rows):
        parts = _state(plant, rng)
        x = np.concatenate(parts)
        u = rng.normal(size=2 * n)
        flags = rng.uniform(size=2 * n) < 0.5
        nb_log_row(sp, x, u, flags, i, xs, us, sk, sat)
        sigma, rate = _rates(plant.stiffness, *parts)
        np.testing.assert_allclose(sk[i, 0], sigma, rtol=1e-13)
        np.testing.assert_allclose(sk[i, 1], rate, rtol=1e-13, atol=1e-13 * np.abs(sigma).max())
        np.testing.assert_array_equal(xs[i], x)
        np.testing.assert_array_equal(us[i], u)
        np.testing.assert_array_equal(sat[i], flags)


def test_spring_rates_on_arrays_is_the_scalar_law():
    """The py_func on arrays equals the compiled law joint by joint, bit for bit."""
    rng = np.random.default_rng(11)
    args = [rng.normal(size=5) for _ in range(6)]
    sigma, rate = spring_rates(*args)
    for j in range(5):
        assert nb_spring_rates(*(float(a[j]) for a in args)) == (sigma[j], rate[j])


def test_blank_rigid_blanks_only_the_rigid_columns():
    """NaN in the rigid joints' θ, θ̇, s, ṡ, σ, σ̇ (one row or all); nothing else changes."""
    rng = np.random.default_rng(5)
    names = RIGID_BLANK + ("q", "dq", "tau")
    arrays = {name: rng.normal(size=(3, 4)) for name in names}
    before = {name: a.copy() for name, a in arrays.items()}
    rigid = np.array([False, True, False, True])
    blank_rigid(arrays, rigid, 1)
    for name in names:
        expected = before[name].copy()
        if name in RIGID_BLANK:
            expected[1, rigid] = np.nan
        np.testing.assert_array_equal(arrays[name], expected)
    blank_rigid(arrays, rigid)
    assert all(np.isnan(arrays[name][:, rigid]).all() for name in RIGID_BLANK)
    assert all(np.isfinite(arrays[name][:, ~rigid]).all() for name in names)
    blank_rigid(arrays, None)
    blank_rigid(arrays, np.zeros(4, dtype=bool))
