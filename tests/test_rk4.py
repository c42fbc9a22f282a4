"""The one RK4 tableau and its failures (vsc._rk4): the Python advance against references."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from vsc._rk4 import (
    RK4_NONFINITE_STAGE,
    nb_rk4_combine,
    nb_rk4_stage,
    rk4_advance,
    rk4_failure,
)
from vsc.exceptions import ParameterError, SimulationDivergedError


def _rk4_polynomial(A: np.ndarray, h: float) -> np.ndarray:
    """RK4's one-step map of ẋ = A x: I + hA + (hA)²/2 + (hA)³/6 + (hA)⁴/24."""
    Z = h * A
    eye = np.eye(A.shape[0])
    return eye + Z @ (eye + Z @ (eye / 2.0 + Z @ (eye / 6.0 + Z / 24.0)))


@pytest.mark.parametrize("seed", range(5))
def test_advance_is_the_rk4_polynomial_on_linear_systems(seed):
    """On ẋ = A x, ``steps`` steps are R(hA)^steps x0 (the Butcher tableau's map) to 1e-12."""
    rng = np.random.default_rng(seed)
    m = int(rng.integers(2, 9))
    A = rng.standard_normal((m, m)) - 2.0 * np.eye(m)
    x0 = rng.standard_normal(m)
    h, steps = float(rng.uniform(1e-3, 5e-2)), int(rng.integers(1, 30))
    expected = np.linalg.matrix_power(_rk4_polynomial(A, h), steps) @ x0
    got = rk4_advance(lambda t, x: A @ x, 0.7, x0, h, steps)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12 * np.abs(x0).max())


def test_stage_times_are_the_tableau_nodes():
    """The derivative is evaluated at t_i, t_i + h/2 (twice), t_i + h; t_i = t + i h."""
    calls = []

    def f(t, x):
        calls.append(t)
        return np.ones_like(x)

    rk4_advance(f, 1.0, np.zeros(3), 0.1, 3)
    expected = [t + c for t in (1.0, 1.0 + 0.1, 1.0 + 2 * 0.1) for c in (0.0, 0.05, 0.05, 0.1)]
    assert calls == expected
    np.testing.assert_allclose(rk4_advance(f, 1.0, np.zeros(3), 0.1, 3), 0.3, rtol=1e-15)


def test_njit_tableau_from_python_is_the_textbook_formula():
    """nb_rk4_stage / nb_rk4_combine give x + c k and x + h/6 (k1 + 2 k2 + 2 k3 + k4)."""
    rng = np.random.default_rng(3)
    x, k1, k2, k3, k4 = (rng.standard_normal(7) for _ in range(5))
    h = 0.013
    out = np.empty(7)
    for m, (c, k) in enumerate(((h / 2, k1), (h / 2, k2), (h, k3))):
        assert nb_rk4_stage(x, h, m, k1, k2, k3, out)
        np.testing.assert_array_equal(out, x + c * k)
    assert nb_rk4_combine(x, h, k1, k2, k3, k4, out)
    np.testing.assert_array_equal(out, x + h / 6.0 * (k1 + 2.0 * (k2 + k3) + k4))
    k4[2] = np.inf
    assert not nb_rk4_combine(x, h, k1, k2, k3, k4, out)


def test_matrix_states_and_broadcast_derivatives_keep_their_shape():
    """A (2, 3) state stays (2, 3); a scalar derivative broadcasts over the state."""
    x0 = np.arange(6.0).reshape(2, 3)
    got = rk4_advance(lambda t, x: -x, 0.0, x0, 0.01, 4)
    assert got.shape == (2, 3)
    np.testing.assert_allclose(got, x0 * _rk4_polynomial(-np.eye(1), 0.01)[0, 0] ** 4,
                               rtol=1e-14)
    np.testing.assert_allclose(rk4_advance(lambda t, x: 2.0, 0.0, np.zeros(4), 0.5, 2), 2.0,
                               rtol=1e-15)


def _kernel_reason(status, t, x, h, info, bound):
    """The compiled loop's message for ``status`` (kernel_error, one joint)."""
    from vsc.control._status_errors import kernel_error

    return kernel_error(SimpleNamespace(n=1), None, status, t, h, x, np.zeros(6), info,
                        np.zeros(2, dtype=np.int64), bound, False)


def test_bound_failure_is_the_compiled_loops_text():
    """Crossing the bound: the last good time and state, and the compiled loop's very text."""
    from vsc.control._status import BOUND

    with pytest.raises(SimulationDivergedError) as info:
        rk4_advance(lambda t, x: x, 0.0, np.ones(6), 0.1, 20, bound=2.0)
    err = info.value
    steps = int(round(err.time / 0.1))
    assert 0.1 * steps == pytest.approx(err.time, abs=1e-15)
    growth = _rk4_polynomial(np.eye(1), 0.1)[0, 0]
    np.testing.assert_allclose(err.x, growth ** steps, rtol=1e-14)  # last good: <= 2
    assert growth ** steps <= 2.0 < growth ** (steps + 1)
    peak = np.array([growth ** steps * growth, 0.0, 0.0, 0.0])
    same = _kernel_reason(BOUND, err.time, err.x, 0.1, peak, 2.0)
    assert err.reason == same.reason
    assert str(err) == str(same)


def test_nonfinite_failures_are_the_compiled_loops_text():
    """A non-finite new state, or f failing on a non-finite stage: the shared RK4 reasons."""
    from vsc.control._status import DIVERGED, NONFINITE_STAGE

    def overflow(t, x):
        return np.full_like(x, np.inf) if t > 0.22 else -x

    with pytest.raises(SimulationDivergedError) as info:
        rk4_advance(overflow, 0.0, np.ones(6), 0.1, 10)
    err = info.value
    assert err.time == pytest.approx(0.2) and np.isfinite(err.x).all()
    assert err.reason == _kernel_reason(DIVERGED, err.time, err.x, 0.1, np.zeros(4),
                                        None).reason

    def refuses_nonfinite(t, x):
        if not np.isfinite(x).all():
            raise ValueError("no")
        return np.full_like(x, np.inf) if t > 0.22 else -x

    with pytest.raises(SimulationDivergedError) as info:
        rk4_advance(refuses_nonfinite, 0.0, np.ones(6), 0.1, 10)
    stage = _kernel_reason(NONFINITE_STAGE, 0.2, info.value.x, 0.1, np.zeros(4), None)
    assert info.value.reason == stage.reason.replace("compiled backend", "ValueError: no")
    assert rk4_failure(RK4_NONFINITE_STAGE, 0.2, info.value.x, 0.1,
                       detail="ValueError: no").reason == info.value.reason


def test_an_error_on_finite_stages_propagates_and_a_bound_must_be_positive():
    """The derivative's own error at finite stages propagates; a bound <= 0 is refused."""
    def broken(t, x):
        raise KeyError("mine")

    with pytest.raises(KeyError, match="mine"):
        rk4_advance(broken, 0.0, np.ones(3), 0.1, 2)
    with pytest.raises(ParameterError, match="bound"):
        rk4_advance(lambda t, x: -x, 0.0, np.ones(3), 0.1, 2, bound=0.0)
