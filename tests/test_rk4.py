"""The one RK4 tableau (vsc._rk4): the Python advance against independent references."""

from __future__ import annotations

import numpy as np
import pytest

from vsc._rk4 import nb_rk4_combine, nb_rk4_stage, rk4_advance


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
