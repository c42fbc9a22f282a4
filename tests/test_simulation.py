"""Tests of vsc.simulation: integrators, closed loop, zero-order hold and the results file.

The plants and controllers here are small exact implementations of the plant / controller
protocol of docs/DESIGN.md (elastic joints with a linear or cubic spring and decoupled
links), whose linear members have closed-form solutions through the matrix exponential.
"""

from __future__ import annotations

import json
import math
import os
import re
import warnings
import zipfile
from collections import namedtuple
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.linalg import expm

import vsc
from vsc.exceptions import (
    InsufficientMemoryError,
    NonFiniteError,
    OutputLocationError,
    ParameterError,
    ResultsFormatError,
    ResultsNotFoundError,
    ShapeError,
    SimulationDivergedError,
    SingularDecouplingError,
    StiffnessRangeError,
    TimeStepWarning,
)
from vsc.simulation import (
    ARRAYS,
    FORMAT_VERSION,
    SCIPY_METHODS,
    ProgressBar,
    Results,
    default_time_step,
    estimate_fastest_mode,
    integrate,
    integrate_rk4,
    integrate_scipy,
    sample_grid,
    simulate,
)

State = namedtuple("State", "q dq theta dtheta s ds")


# --------------------------------------------------------------------------- fixtures


class ConstantSpring:
    """σ = k0 whatever s: f(s) = k0, g(δ) = δ (a linear SEA; s is a free double integrator)."""

    kind = "fixture-constant"
    inertia_factor = 1.0

    def __init__(self, k0):
        self.k0 = np.asarray(k0, dtype=float)
        self.stiffness_range = (self.k0, self.k0)

    def f(self, s):
        """(f, f', f'') of the stiffness coordinate."""
        return self.k0 * np.ones_like(s), np.zeros_like(s), np.zeros_like(s)

    def g(self, d):
        """(g, g', g'', g''') of the deflection."""
        return d, np.ones_like(d), np.zeros_like(d), np.zeros_like(d)

    def joint_stiffness(self, q, theta, s):
        """σ = f(s) g'(q − θ)."""
        return self.f(s)[0] * self.g(q - theta)[1]

    def parameters(self):
        """JSON-able parameters."""
        return {"k": self.k0}


class CubicSpring:
    """φ = s (δ + a δ³): σ = s (1 + 3 a δ²), a nonlinear stiffness to test σ̇."""

    kind = "fixture-cubic"
    inertia_factor = 1.0

    def __init__(self, a, high):
        self.a = float(a)
        self.stiffness_range = (np.zeros_like(high), np.asarray(high, dtype=float))

    def f(self, s):
        """(f, f', f'') of the stiffness coordinate."""
        return s, np.ones_like(s), np.zeros_like(s)

    def g(self, d):
        """(g, g', g'', g''') of the deflection."""
        a = self.a
        return d + a * d**3, 1.0 + 3.0 * a * d**2, 6.0 * a * d, 6.0 * a * np.ones_like(d)

    def joint_stiffness(self, q, theta, s):
        """σ = f(s) g'(q − θ)."""
        return self.f(s)[0] * self.g(q - theta)[1]

    def parameters(self):
        """JSON-able parameters."""
        return {"a": self.a}


class ElasticJoints:
    """n decoupled elastic joints: m q̈ = −φ − D_l q̇, B θ̈ = φ − D_m θ̇ + τ, s̈ = u_k."""

    def __init__(self, stiffness, n=2, link=(0.5, 0.3), motor=(0.02, 0.01),
                 motor_damping=(0.05, 0.02), link_damping=(0.01, 0.03)):
        self.n = n
        self.stiffness = stiffness
        self.link = np.asarray(link[:n], dtype=float)
        self.params = SimpleNamespace(
            motor_inertia=np.asarray(motor[:n], dtype=float),
            motor_damping=np.asarray(motor_damping[:n], dtype=float),
            link_damping=np.asarray(link_damping[:n], dtype=float),
            stiffness_min=np.zeros(n), stiffness_max=np.full(n, np.inf), source="fixture")
        self.arm = SimpleNamespace(name="fixture", source="tests/test_simulation.py",
                                   locked_joints=(), model=SimpleNamespace(
                                       gravity=np.array([0.0, 0.0, -9.81])))
        self.dynamics = SimpleNamespace(mass_matrix=lambda q: np.diag(self.link))

    def split(self, x):
        """State(q, dq, theta, dtheta, s, ds) views of x."""
        n = self.n
        return State(*(x[i * n:(i + 1) * n] for i in range(6)))

    def check_state(self, x, time=None):
        """Only the shape is checked."""
        assert x.shape == (6 * self.n,)

    def derivative(self, t, x, u):
        """dx/dt of the elastic joints."""
        st = self.split(x)
        n = self.n
        p = self.params
        f = self.stiffness.f(st.s)[0]
        phi = f * self.stiffness.g(st.q - st.theta)[0]
        ddq = (-phi - p.link_damping * st.dq) / self.link
        ddtheta = (phi - p.motor_damping * st.dtheta + u[:n]) / p.motor_inertia
        return np.concatenate([st.dq, ddq, st.dtheta, ddtheta, st.ds, u[n:]])


def linear_matrices(plant):
    """A, B of dx/dt = A x + B u for ElasticJoints with ConstantSpring, written out by hand."""
    n = plant.n
    k = plant.stiffness.k0 * np.ones(n)
    p = plant.params
    m, b = plant.link, p.motor_inertia
    A = np.zeros((6 * n, 6 * n))
    B = np.zeros((6 * n, 2 * n))
    for i in range(n):
        q, dq, th, dth, s, ds = (j * n + i for j in range(6))
        A[q, dq] = A[th, dth] = A[s, ds] = 1.0
        A[dq, q], A[dq, th], A[dq, dq] = -k[i] / m[i], k[i] / m[i], -p.link_damping[i] / m[i]
        A[dth, q], A[dth, th] = k[i] / b[i], -k[i] / b[i]
        A[dth, dth] = -p.motor_damping[i] / b[i]
        B[dth, i] = 1.0 / b[i]
        B[ds, n + i] = 1.0
    return A, B


class LinearFeedback:
    """u = −K x + v(t); q_des = sin t on every joint, no stiffness reference (NaN)."""

    def __init__(self, K, v=None, name="LinearFeedback"):
        self.K = np.asarray(K, dtype=float)
        self.n = self.K.shape[0] // 2
        self.v = v if v is not None else (lambda t: np.zeros(2 * self.n))
        self.name = name
        self.calls = 0

    def __call__(self, t, x):
        """The input u = −K x + v(t)."""
        self.calls += 1
        return -self.K @ x + self.v(t)

    def tau_k(self, t, x, u):
        """A made-up physical command, 2 u_k + t."""
        return 2.0 * u[self.n:] + t

    def desired(self, t):
        """(sin t, NaN) on every joint."""
        return np.full(self.n, math.sin(t)), np.full(self.n, np.nan)

    def describe(self):
        """Name and gains."""
        return {"name": self.name, "gains": self.K}


def stabilizing_gain(plant, seed=0):
    """A small random-free gain: motor PD on θ and PD on s (the open loop is stable anyway)."""
    n = plant.n
    K = np.zeros((2 * n, 6 * n))
    for i in range(n):
        K[i, 2 * n + i], K[i, 3 * n + i] = 2.0, 0.1
        K[n + i, 4 * n + i], K[n + i, 5 * n + i] = 4.0, 3.0
    return K


def wave(t):
    """A smooth 4-vector input offset used by the two-joint tests."""
    return np.array([0.3 * math.sin(3.0 * t), -0.2 * math.cos(2.0 * t), 1.0, math.sin(t)])


@pytest.fixture
def rng():
    return np.random.default_rng(20080519)


@pytest.fixture
def linear_plant():
    return ElasticJoints(ConstantSpring(40.0))


def random_state(rng, n=2):
    x = rng.normal(scale=0.3, size=6 * n)
    x[4 * n:5 * n] = 30.0 + rng.uniform(size=n)
    return x


# --------------------------------------------------------------------------- integrators

PROBLEMS = {
    # name: (f, x0, exact(t), t_final)
    "damped-oscillator": (
        lambda t, x: np.array([[0.0, 1.0], [-4.0 * math.pi**2, -0.4]]) @ x,
        np.array([1.0, 0.0]),
        lambda t: expm(np.array([[0.0, 1.0], [-4.0 * math.pi**2, -0.4]]) * t) @ [1.0, 0.0],
        1.0),
    "time-varying": (
        lambda t, x: math.cos(t) * x,
        np.array([0.7, -1.3]),
        lambda t: np.exp(math.sin(t)) * np.array([0.7, -1.3]),
        3.0),
    "riccati": (
        lambda t, x: x**2,
        np.array([0.5]),
        lambda t: np.array([1.0 / (2.0 - t)]),
        1.0),
}


@pytest.mark.parametrize("name", PROBLEMS)
def test_rk4_is_fourth_order(name):
    """Halving the RK4 step divides the error at the end by ≈ 16 (order 4)."""
    f, x0, exact, t_final = PROBLEMS[name]
    errors = []
    for substeps in (8, 16, 32):
        traj = integrate_rk4(f, 0.0, x0, t_final, 0.1, substeps=substeps)
        errors.append(np.max(np.abs(traj.x[-1] - exact(t_final))))
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(14.0 < r < 18.0 for r in ratios), (errors, ratios)
    assert errors[-1] < 1e-6


@pytest.mark.parametrize("name", PROBLEMS)
def test_rk4_matches_closed_form_at_every_sample(name):
    """With a fine step RK4 agrees with the closed-form solution at every sample."""
    f, x0, exact, t_final = PROBLEMS[name]
    traj = integrate_rk4(f, 0.0, x0, t_final, 0.05, substeps=40)
    reference = np.array([exact(t) for t in traj.t])
    np.testing.assert_allclose(traj.x, reference, rtol=1e-9, atol=1e-8)


@pytest.mark.parametrize("method", SCIPY_METHODS)
@pytest.mark.parametrize("name", PROBLEMS)
def test_scipy_methods_match_closed_form(method, name):
    """Every scipy method with tight tolerances agrees with the closed form at the samples."""
    f, x0, exact, t_final = PROBLEMS[name]
    explicit = method in ("RK45", "DOP853")
    rtol = 1e-10 if explicit else 1e-8
    traj = integrate_scipy(f, 0.0, x0, t_final, 0.05, method=method, rtol=rtol,
                           atol=rtol * 1e-2)
    reference = np.array([exact(t) for t in traj.t])
    tolerance = 1e-8 if explicit else 1e-6
    np.testing.assert_allclose(traj.x, reference, rtol=tolerance, atol=tolerance)
    np.testing.assert_array_equal(traj.t, sample_grid(0.0, t_final, 0.05))


@pytest.mark.parametrize("t0, t_final, dt, expected", [
    (0.0, 1.0, 0.25, [0.0, 0.25, 0.5, 0.75, 1.0]),
    (2.0, 2.3, 0.1, [2.0, 2.1, 2.2, 2.3]),
    (0.0, 0.55, 0.2, [0.0, 0.2, 0.4, 0.55]),
    (1.0, 1.001, 1e-3, [1.0, 1.001]),
])
def test_sample_grid_is_regular_and_ends_at_t_final(t0, t_final, dt, expected):
    """Samples are t0 + i dt, computed without accumulation, with t_final last."""
    grid = sample_grid(t0, t_final, dt)
    np.testing.assert_allclose(grid, expected, rtol=0, atol=1e-14)
    assert grid[-1] == t_final
    long = sample_grid(0.0, 10.0, 1e-3)
    assert long.size == 10001
    np.testing.assert_allclose(long, np.arange(10001) * 1e-3, rtol=0, atol=1e-15)


def test_on_sample_sees_every_sample_in_order():
    """on_sample(i, t, x) is called once per sample, in order, with the returned states."""
    seen = []
    f = PROBLEMS["time-varying"][0]
    for method in ("rk4", "DOP853"):
        seen.clear()
        traj = integrate(f, 0.0, np.array([1.0, 2.0]), 1.0, 0.1, method=method,
                         on_sample=lambda i, t, x: seen.append((i, t, x.copy())))
        assert [s[0] for s in seen] == list(range(11))
        np.testing.assert_array_equal([s[1] for s in seen], traj.t)
        np.testing.assert_array_equal(np.array([s[2] for s in seen]), traj.x)


@pytest.mark.parametrize("kwargs, match", [
    ({"method": "euler"}, "method = 'euler': must be one of"),
    ({"dt": 0.0}, "dt = 0.0: must be a finite sample interval"),
    ({"substeps": 0}, "substeps = 0: must be an integer >= 1"),
    ({"t_final": -1.0}, "t_final = -1.0: must be a finite time > t0"),
    ({"bound": -2.0}, "bound = -2.0: must be None or a state bound > 0"),
])
def test_integrate_rejects_invalid_arguments(kwargs, match):
    """Invalid integrator arguments raise ParameterError saying what is valid."""
    args = {"f": PROBLEMS["riccati"][0], "t0": 0.0, "x0": np.array([0.5]), "t_final": 1.0,
            "dt": 0.1, "method": "rk4"} | kwargs
    with pytest.raises(ParameterError, match=match):
        integrate(**args)


@pytest.mark.parametrize("method", ("rk4",) + SCIPY_METHODS)
def test_blow_up_raises_diverged_with_last_good_state(method):
    """A finite-time blow-up (x' = x², x(0) = 1, t* = 1) raises SimulationDivergedError."""
    with pytest.raises(SimulationDivergedError, match="diverged at t = ") as info:
        integrate(lambda t, x: x**2, 0.0, np.array([1.0]), 2.0, 0.01, method=method,
                  substeps=2, rtol=1e-8, atol=1e-8, bound=1e3)
    err = info.value
    assert 0.9 < err.time < 1.0 + 1e-3
    assert np.all(np.isfinite(err.x)) and err.x.shape == (1,) and abs(err.x[0]) <= 1e3 * (1 + 1e-9)
    if method != "rk4":
        # The adaptive methods stop at the bound crossing of the true solution.
        assert err.x[0] == pytest.approx(1e3, rel=1e-6)
        assert err.time == pytest.approx(1.0 - 1e-3, rel=1e-3)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_rk4_overflow_without_bound_reports_last_finite_state():
    """Without a bound, RK4 overflow to inf/NaN raises with the last finite state."""
    with pytest.raises(SimulationDivergedError, match="non-finite") as info:
        integrate_rk4(lambda t, x: 1e3 * x * np.abs(x), 0.0, np.array([1.0]), 1.0, 1e-3)
    assert np.isfinite(info.value.x).all()
    assert 0.0 <= info.value.time < 1.0


# --------------------------------------------------------------------------- closed loop


@pytest.mark.parametrize("integrator", ["rk4", "DOP853"])
def test_continuous_loop_matches_matrix_exponential(linear_plant, rng, integrator):
    """Continuous state feedback u = −Kx + v: x(t) = e^{(A−BK)t} x0 + ∫ e^{(A−BK)s} ds B v."""
    plant = linear_plant
    A, B = linear_matrices(plant)
    K = stabilizing_gain(plant)
    v = np.array([0.3, -0.1, 2.0, -1.0])
    ctrl = LinearFeedback(K, lambda t: v)
    x0 = random_state(rng)
    res = simulate(plant, ctrl, duration=0.1, x0=x0, integrator=integrator, sample_period=0.01,
                   dt=2e-4, rtol=1e-11, atol=1e-12)
    Acl = A - B @ K
    m = Acl.shape[0]
    big = np.zeros((m + 1, m + 1))
    big[:m, :m], big[:m, m] = Acl, B @ v
    tol = 1e-8 if integrator == "rk4" else 1e-9  # RK4 at ω h ≈ 0.013: error ≈ 4e-9
    for i in (0, 7, res.t.size - 1):
        exact = (expm(big * res.t[i]) @ np.append(x0, 1.0))[:m]
        got = np.concatenate([res.q[i], res.dq[i], res.theta[i], res.dtheta[i], res.s[i],
                              res.ds[i]])
        np.testing.assert_allclose(got, exact, rtol=tol, atol=tol)


def zoh_recurrence(A, B, K, v, x0, T, steps, t0=0.0):
    """Sampled-data solution x_{j+1} = Φ x_j + Γ u_j, Φ = e^{AT}, Γ = ∫_0^T e^{As} ds B."""
    m, p = B.shape
    big = np.zeros((m + p, m + p))
    big[:m, :m], big[:m, m:] = A, B
    E = expm(big * T)
    Phi, Gamma = E[:m, :m], E[:m, m:]
    xs, us = [x0], []
    for j in range(steps + 1):
        u = -K @ xs[-1] + v(t0 + j * T)
        us.append(u)
        if j < steps:
            xs.append(Phi @ xs[-1] + Gamma @ u)
    return np.array(xs), np.array(us)


def state_of(res):
    return np.hstack([res.q, res.dq, res.theta, res.dtheta, res.s, res.ds])


@pytest.mark.parametrize("integrator, tol, rtol", [
    ("rk4", 1e-8, None), ("DOP853", 1e-9, 1e-12), ("RK45", 1e-7, 1e-10)])
def test_zero_order_hold_is_the_exact_sampled_data_system(linear_plant, rng, integrator, tol,
                                                          rtol):
    """Sampled mode reproduces x_{j+1} = e^{AT} x_j + ∫e^{As}ds B u_j with u_j held (ZOH)."""
    plant = linear_plant
    A, B = linear_matrices(plant)
    K = 3.0 * stabilizing_gain(plant)
    T = 0.02
    x0 = random_state(rng)
    ctrl = LinearFeedback(K, wave)
    res = simulate(plant, ctrl, duration=0.2, x0=x0, mode="sampled", control_period=T,
                   integrator=integrator, dt=T / 100, rtol=rtol or 1e-10,
                   atol=rtol or 1e-10, t0=0.1)
    xs, us = zoh_recurrence(A, B, K, wave, x0, T, 10, t0=0.1)
    np.testing.assert_allclose(res.t, 0.1 + T * np.arange(11), rtol=0, atol=1e-14)
    np.testing.assert_allclose(state_of(res), xs, rtol=tol, atol=tol)
    # The logged input is the held one, u_j = c(t_j, x_j).
    np.testing.assert_allclose(np.hstack([res.tau, res.u_k]), us, rtol=1e-8, atol=1e-8)
    # ... which is not what the continuous loop does (the hold matters at this period).
    cont = simulate(plant, LinearFeedback(K, wave), duration=0.2, x0=x0, sample_period=T, dt=T / 20,
                    t0=0.1)
    assert np.max(np.abs(state_of(cont) - xs)) > 1e3 * tol


def test_zero_order_hold_with_samples_inside_the_hold(linear_plant, rng):
    """Samples between control instants follow e^{A τ} x_j + ∫_0^τ e^{As} ds B u_j."""
    plant = linear_plant
    A, B = linear_matrices(plant)
    K = stabilizing_gain(plant)
    T = 0.01
    x0 = random_state(rng)
    res = simulate(plant, LinearFeedback(K, wave), duration=0.05, x0=x0, mode="sampled",
                   control_period=T, sample_period=T / 4, dt=T / 100)
    assert res.t.size == 21
    xs, us = zoh_recurrence(A, B, K, wave, x0, T, 5)
    m = A.shape[0]
    for i, t in enumerate(res.t):
        j, r = divmod(i, 4)
        if j == 5:
            j, r = 4, 4
        big = np.zeros((m + 4, m + 4))
        big[:m, :m], big[:m, m:] = A, B
        E = expm(big * (r * T / 4))
        exact = E[:m, :m] @ xs[j] + E[:m, m:] @ us[j]
        np.testing.assert_allclose(state_of(res)[i], exact, rtol=1e-9, atol=1e-9)
        if r < 4:
            np.testing.assert_allclose(res.tau[i], us[j][:2], rtol=1e-9, atol=1e-10)


def test_sampled_mode_evaluates_controller_once_per_period(linear_plant, rng):
    """In sampled mode the controller runs once per control period (plus the first check)."""
    ctrl = LinearFeedback(stabilizing_gain(linear_plant))
    simulate(linear_plant, ctrl, duration=0.1, x0=random_state(rng), mode="sampled",
             control_period=0.01, dt=1e-3)
    assert ctrl.calls == 11


@pytest.mark.parametrize("mode, kwargs, expected", [
    ("continuous", {}, np.arange(51) * 1e-3),
    ("continuous", {"sample_period": 0.01}, np.arange(6) * 0.01),
    ("continuous", {"sample_period": 0.02}, [0.0, 0.02, 0.04, 0.05]),
    ("sampled", {"control_period": 0.005}, np.arange(11) * 0.005),
    ("sampled", {"control_period": 0.005, "sample_period": 0.01}, np.arange(6) * 0.01),
])
def test_default_and_custom_sample_grid(linear_plant, rng, mode, kwargs, expected):
    """Samples every ms (continuous) or every control period (sampled), or as configured."""
    res = simulate(linear_plant, LinearFeedback(stabilizing_gain(linear_plant)), duration=0.05,
                   x0=random_state(rng), mode=mode, **kwargs)
    np.testing.assert_allclose(res.t, expected, rtol=0, atol=1e-14)
    assert res.q.shape == (len(expected), 2)
    assert res.duration == pytest.approx(0.05, abs=1e-14)


def test_logged_signals_follow_the_protocol(rng):
    """Logged k = σ, τ = u[:n], u_k = u[n:], τ_k and (q_des, k_des) from the controller."""
    plant = ElasticJoints(CubicSpring(2.0, high=np.full(2, 80.0)))
    ctrl = LinearFeedback(stabilizing_gain(plant), wave)
    x0 = random_state(rng)
    res = simulate(plant, ctrl, duration=0.05, x0=x0, dt=2e-4)
    for i in (0, 17, 50):
        x = state_of(res)[i]
        u = ctrl(res.t[i], x)
        np.testing.assert_allclose(res.tau[i], u[:2], rtol=1e-12)
        np.testing.assert_allclose(res.u_k[i], u[2:], rtol=1e-12)
        np.testing.assert_allclose(res.tau_k[i], 2.0 * u[2:] + res.t[i], rtol=1e-12)
        delta = res.q[i] - res.theta[i]
        np.testing.assert_allclose(res.k[i], res.s[i] * (1.0 + 6.0 * delta**2), rtol=1e-12)
        np.testing.assert_allclose(res.q_des[i], math.sin(res.t[i]))
    assert np.isnan(res.k_des).all()


@pytest.mark.parametrize("stiffness", [CubicSpring(2.0, np.full(2, 80.0)), ConstantSpring(40)],
                         ids=["cubic", "constant"])
def test_stiffness_rate_is_the_time_derivative_of_stiffness(rng, stiffness):
    """Logged σ̇ (chain rule through f and g) equals the central difference of logged σ."""
    plant = ElasticJoints(stiffness)
    ctrl = LinearFeedback(stabilizing_gain(plant), wave)
    h = 1e-4
    res = simulate(plant, ctrl, duration=0.01, x0=random_state(rng), sample_period=h, dt=h / 4)
    k = res.k
    five_point = (k[:-4] - 8.0 * k[1:-3] + 8.0 * k[3:-1] - k[4:]) / (12.0 * h)
    scale = max(1.0, np.max(np.abs(res.dk)))
    np.testing.assert_allclose(res.dk[2:-2], five_point, rtol=0, atol=1e-7 * scale)
    if isinstance(stiffness, CubicSpring):
        assert np.max(np.abs(res.dk)) > 1.0


def test_default_time_step_resolves_the_fastest_mode():
    """The default step is 0.25/ω_max with ω_max² = k (1/B + 1/m), and divides 1 ms."""
    plant = ElasticJoints(ConstantSpring(400.0), motor=(6.6e-5, 6.6e-5))
    x0 = np.zeros(12)
    omega = estimate_fastest_mode(plant, x0)
    assert omega == pytest.approx(math.sqrt(400.0 * (1 / 6.6e-5 + 1 / 0.3)), rel=1e-12)
    dt, m = default_time_step(plant, x0, 1e-3)
    assert dt * m == pytest.approx(1e-3, rel=1e-14)
    assert dt <= 0.25 / omega < dt * m / (m - 1)
    assert (dt, m) == (pytest.approx(1e-4), 10)


def test_default_time_step_is_accurate_on_a_stiff_joint(rng):
    """With the default step, RK4 agrees with a tight DOP853 run on k = 400, B = 6.6e-5."""
    plant = ElasticJoints(ConstantSpring(400.0), motor=(6.6e-5, 6.6e-5),
                          motor_damping=(1e-4, 1e-4))
    ctrl = LinearFeedback(np.zeros((4, 12)), wave)
    x0 = random_state(rng) * 0.1
    fast = simulate(plant, ctrl, duration=0.02, x0=x0)
    ref = simulate(plant, ctrl, duration=0.02, x0=x0, integrator="DOP853", rtol=1e-9, atol=1e-10)
    assert fast.meta["integrator"]["dt"] == pytest.approx(1e-4)
    err = np.max(np.abs(fast.q - ref.q)) / np.max(np.abs(ref.q))
    assert err < 1e-3


def test_controller_errors_propagate_with_time(linear_plant, rng):
    """A controller's SingularDecouplingError reaches the caller with the simulation time."""
    class Singular(LinearFeedback):
        def __call__(self, t, x):
            if t > 0.0123:
                raise SingularDecouplingError(x, [1], "test singularity")
            return super().__call__(t, x)

    for mode in ("continuous", "sampled"):
        with pytest.raises(SingularDecouplingError, match="test singularity") as info:
            simulate(linear_plant, Singular(stabilizing_gain(linear_plant)), duration=0.05,
                     x0=random_state(rng), mode=mode, dt=1e-4)
        assert 0.0123 < info.value.time < 0.0123 + 1e-3
        assert any("vsc.simulate at t = " in note for note in info.value.__notes__)


@pytest.mark.parametrize("integrator", ["rk4", "RK45", "LSODA"])
@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_unstable_loop_raises_diverged(linear_plant, rng, integrator, mode):
    """Huge positive feedback blows up: SimulationDivergedError with a finite last state."""
    K = -1e4 * stabilizing_gain(linear_plant)
    with pytest.raises(SimulationDivergedError, match="diverged at t = ") as info:
        simulate(linear_plant, LinearFeedback(K), duration=5.0, x0=random_state(rng), mode=mode,
                 integrator=integrator, dt=1e-3, bound=1e8, control_period=1e-3)
    err = info.value
    assert 0.0 <= err.time < 5.0
    assert err.x.shape == (12,) and np.isfinite(err.x).all()
    assert np.abs(err.x).max() <= 1e8 * (1 + 1e-6)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_unstable_loop_without_bound_raises_on_overflow(linear_plant, rng):
    """Without a bound the overflow to non-finite numbers is caught after a step."""
    K = -1e6 * stabilizing_gain(linear_plant)
    with pytest.raises(SimulationDivergedError, match="non-finite") as info:
        simulate(linear_plant, LinearFeedback(K), duration=100.0, x0=random_state(rng), dt=1e-3)
    assert np.isfinite(info.value.x).all()


@pytest.mark.parametrize("kwargs, error, match", [
    ({"mode": "hybrid"}, ParameterError, "mode = 'hybrid': must be one of"),
    ({"integrator": "euler"}, ParameterError, "integrator = 'euler': must be one of"),
    ({"duration": 0.0}, ParameterError, "duration = 0.0: must be a finite number > 0"),
    ({"control_period": -1.0}, ParameterError, "control_period = -1.0"),
    ({"dt": 1e-4, "substeps": 3}, ParameterError, "substeps = 3: must be None when dt"),
    ({"substeps": 0}, ParameterError, "substeps = 0: must be an integer >= 1"),
    ({"x0": np.zeros(5)}, ShapeError, r"x0 has shape \(5,\): expected \(12,\)"),
    ({"x0": np.full(12, np.nan)}, NonFiniteError, "x0 has non-finite entries"),
])
def test_simulate_rejects_invalid_options(linear_plant, kwargs, error, match):
    """Invalid simulate options raise typed errors that say what is valid."""
    args = {"duration": 0.01, "x0": np.zeros(12)} | kwargs
    with pytest.raises(error, match=match):
        simulate(linear_plant, LinearFeedback(stabilizing_gain(linear_plant)), **args)


def test_controller_output_of_wrong_shape_is_refused(linear_plant):
    """A controller returning other than 2n inputs raises ShapeError before integrating."""
    ctrl = LinearFeedback(np.zeros((3, 12)), v=lambda t: np.zeros(3))
    with pytest.raises(ShapeError, match=r"controller output u at t = 0 s has shape \(3,\)"):
        simulate(linear_plant, ctrl, duration=0.01, x0=np.zeros(12))


@pytest.mark.parametrize("integrator", ["rk4", "RK45"])
def test_progress_bar_goes_to_stderr_only_when_asked(linear_plant, rng, capsys, integrator):
    """progress=True draws the bar on stderr (ending at 100%); progress=False prints nothing."""
    ctrl = LinearFeedback(stabilizing_gain(linear_plant))
    x0 = random_state(rng)
    simulate(linear_plant, ctrl, duration=0.02, x0=x0, integrator=integrator)
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""
    simulate(linear_plant, ctrl, duration=0.02, x0=x0, progress=True, integrator=integrator)
    out = capsys.readouterr()
    assert out.out == ""
    assert "100.0%" in out.err and out.err.endswith("\n") and "[" + "#" * 30 + "]" in out.err


def test_progress_bar_line_is_ended_on_failure(linear_plant, rng, capsys):
    """A run that diverges ends the bar's line without claiming 100 %."""
    K = -1e4 * stabilizing_gain(linear_plant)
    with pytest.raises(SimulationDivergedError):
        simulate(linear_plant, LinearFeedback(K), duration=5.0, x0=random_state(rng), dt=1e-3,
                 bound=1e6, progress=True)
    err = capsys.readouterr().err
    assert err.endswith("\n") and "100.0%" not in err and "  0.0%" in err


def test_progress_bar_redraws_at_most_at_its_rate():
    """Updates closer together than 1/rate are skipped; close() always draws the end."""
    import io

    stream = io.StringIO()
    bar = ProgressBar(0.0, 2.0, stream=stream, rate=1e-6, width=10)
    for t in np.linspace(0.0, 1.0, 1000):
        bar.update(t)
    assert stream.getvalue().count("\r") == 1 and "  0.0%" in stream.getvalue()
    bar.close()
    assert stream.getvalue().count("\r") == 2
    assert "[##########] 100.0% t = 2.000/2.000 s" in stream.getvalue()


# --------------------------------------------------------------------------- results


@pytest.fixture
def results(linear_plant, rng):
    return simulate(linear_plant, LinearFeedback(stabilizing_gain(linear_plant), wave),
                    duration=0.02,
                    x0=random_state(rng), sample_period=2e-3, dt=5e-4)


def test_meta_describes_the_run(results):
    """The meta holds robot, VSA parameters, stiffness model, controller, run and versions."""
    meta = results.meta
    assert meta["format_version"] == FORMAT_VERSION == 1
    assert meta["vsc_version"] == vsc.__version__
    assert meta["robot"] == {"name": "fixture", "source": "tests/test_simulation.py",
                             "locked_joints": [], "gravity": [0.0, 0.0, -9.81]}
    assert meta["vsa"]["motor_inertia"] == [0.02, 0.01]
    assert meta["vsa"]["stiffness_max"] == [math.inf, math.inf]
    assert meta["stiffness"]["kind"] == "fixture-constant"
    assert meta["stiffness"]["parameters"] == {"k": 40.0}
    assert meta["controller"]["name"] == "LinearFeedback"
    assert np.shape(meta["controller"]["gains"]) == (4, 12)
    assert meta["control"] == {"mode": "continuous", "period": 1e-3}
    assert meta["integrator"]["method"] == "rk4"
    assert meta["integrator"]["dt"] == pytest.approx(5e-4)
    assert meta["integrator"]["steps_per_interval"] == 4
    assert meta["sample_period"] == 2e-3 and meta["duration"] == 0.02
    assert meta["wall_time"] > 0.0
    assert meta["real_time_factor"] == pytest.approx(0.02 / meta["wall_time"])
    json.dumps(meta, allow_nan=True)
    assert results.n == 2


def test_save_load_round_trip(results, tmp_path):
    """Every array and the whole meta survive save/load unchanged (NaN included)."""
    path = results.save(tmp_path / "run.npz")
    back = Results.load(path)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(results, name))
        assert getattr(back, name).dtype == np.float64
    assert np.isnan(back.k_des).all()
    assert back.meta == results.meta
    assert sorted(os.listdir(tmp_path)) == ["run.npz"]


def test_save_replaces_atomically_and_cleans_up_on_failure(results, tmp_path):
    """A failing save leaves the previous file intact and no temporary file behind."""
    path = tmp_path / "run.npz"
    results.save(path)
    before = path.read_bytes()
    broken = Results(**{name: getattr(results, name) for name in ARRAYS},
                     meta=results.meta)
    broken.dk = np.array([lambda: 0], dtype=object)  # fails in the middle of the archive
    with pytest.raises(Exception):
        broken.save(path, overwrite=True)
    assert path.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["run.npz"]
    with pytest.raises(Exception):
        broken.save(tmp_path / "fresh.npz")
    assert sorted(os.listdir(tmp_path)) == ["run.npz"]  # no partial new file either
    broken = Results(**{name: getattr(results, name) for name in ARRAYS},
                     meta={"bad": object()})
    with pytest.raises(TypeError, match="is not JSON-able"):
        broken.save(tmp_path / "other.npz")
    assert sorted(os.listdir(tmp_path)) == ["run.npz"]
    Results.load(path)


def test_save_requires_npz_suffix(results, tmp_path):
    """Paths not ending in .npz are refused (numpy would silently append the suffix)."""
    with pytest.raises(ParameterError, match="must be a file name ending in '.npz'"):
        results.save(tmp_path / "run.dat")


def write_npz(path, arrays, meta):
    np.savez_compressed(path, meta=np.array(json.dumps(meta)), **arrays)


@pytest.mark.parametrize("change, match", [
    (lambda a, m: a.pop("dk"), r"missing arrays \['dk'\]"),
    (lambda a, m: m.update(format_version=FORMAT_VERSION + 1),
     "format version 2 is newer than the supported version 1: upgrade vsc"),
    (lambda a, m: m.update(format_version="1"), "format_version '1' is not an integer"),
    (lambda a, m: a.update(tau=a["tau"][:, :1]), r"array 'tau' has shape \(11, 1\): must be "
     r"\(11, 2\)"),
    (lambda a, m: a.update(t=a["t"][:, None]), r"array 't' has shape \(11, 1\): must be \(N,\)"),
    (lambda a, m: a.update(q=a["q"][:-1]), r"array 'q' has shape \(10, 2\)"),
    (lambda a, m: a.update(k=a["k"].astype(str)), "array 'k' has dtype <U"),
])
def test_load_refuses_bad_schema(results, tmp_path, change, match):
    """Missing arrays, wrong shapes, non-numeric arrays and newer versions are refused."""
    arrays = {name: getattr(results, name) for name in ARRAYS}
    meta = dict(results.meta)
    change(arrays, meta)
    path = tmp_path / "bad.npz"
    write_npz(path, arrays, meta)
    with pytest.raises(ResultsFormatError, match=match):
        Results.load(path)


def test_load_refuses_files_that_are_not_results(tmp_path):
    """Missing files, non-archives, archives without meta or with bad JSON are refused."""
    with pytest.raises(ResultsNotFoundError, match="no such file") as info:
        Results.load(tmp_path / "absent.npz")
    assert isinstance(info.value, FileNotFoundError)
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip file at all")
    with pytest.raises(ResultsFormatError, match="not a readable .npz archive"):
        Results.load(garbage)
    plain = tmp_path / "plain.npz"
    np.savez(plain, t=np.zeros(3))
    with pytest.raises(ResultsFormatError, match="no 'meta' array"):
        Results.load(plain)
    badjson = tmp_path / "badjson.npz"
    np.savez(badjson, meta=np.array("{not json"))
    with pytest.raises(ResultsFormatError, match="'meta' is not valid JSON"):
        Results.load(badjson)
    assert zipfile.is_zipfile(badjson)


def test_max_error_ignores_missing_references():
    """max_error gives max |q − q_des| and max |k − k_des| over finite entries, NaN if none."""
    t = np.linspace(0.0, 1.0, 4)
    zeros = np.zeros((4, 2))
    q = np.array([[0.0, 1.0], [2.0, -3.0], [0.5, 0.5], [0.0, 0.0]])
    q_des = np.array([[0.1, 1.0], [np.nan, np.nan], [0.0, 0.5], [0.0, 0.2]])
    fields = {name: zeros for name in ARRAYS[1:]} | {"q": q, "q_des": q_des,
                                                     "k_des": np.full((4, 2), np.nan)}
    res = Results(t=t, **fields)
    err = res.max_error()
    assert err["q"] == pytest.approx(0.5)
    assert math.isnan(err["k"])
    assert res.duration == 1.0 and res.n == 2


def test_results_refuse_inconsistent_arrays():
    """Building Results from arrays of mismatched shapes raises ResultsFormatError."""
    fields = {name: np.zeros((3, 2)) for name in ARRAYS[1:]}
    fields["ds"] = np.zeros((3, 1))
    with pytest.raises(ResultsFormatError, match=r"array 'ds' has shape \(3, 1\)"):
        Results(t=np.zeros(3), **fields)


# --------------------------------------------------------------------------- real plant


class HoldInput:
    """A constant input u (with protocol logging methods): the open-loop arm."""

    def __init__(self, u):
        self.u = np.asarray(u, dtype=float)
        self.n = self.u.size // 2

    def __call__(self, t, x):
        """The held input."""
        return self.u

    def tau_k(self, t, x, u):
        """The stiffness-side input itself."""
        return u[self.n:]

    def desired(self, t):
        """No reference."""
        return np.full(self.n, np.nan), np.full(self.n, np.nan)

    def describe(self):
        """Name and input."""
        return {"name": "hold", "u": self.u}


def two_link(stiffness_name, damping=True):
    """The bundled two-link arm (Table I parameters) with a real stiffness model."""
    from vsc.arm import load_arm
    from vsc.model import VariableStiffnessArm, VsaParameters
    from vsc.stiffness import AntagonisticStiffness, ConstantStiffness

    params = VsaParameters.from_file("two_link_planar", n=2)
    if not damping:
        params = VsaParameters(params.motor_inertia, np.zeros(2), np.zeros(2),
                               params.stiffness_min, params.stiffness_max,
                               source="Table I without friction")
    if stiffness_name == "constant":
        stiffness = ConstantStiffness(400.0)
    else:
        stiffness = AntagonisticStiffness(stiffness_name, params.motor_inertia,
                                          params.motor_damping if damping else 0.0)
    return VariableStiffnessArm(load_arm("two_link_planar"), stiffness, params)


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
@pytest.mark.parametrize("stiffness_name, k", [("constant", 400.0), ("exponential", 100.0)])
def test_real_arm_stays_at_its_static_equilibrium(stiffness_name, k, mode):
    """Under the holding input the real two-link arm stays at equilibrium (σ = k, σ̇ = 0)."""
    plant = two_link(stiffness_name)
    x_eq = plant.equilibrium_state(np.array([0.4, -0.7]), k)
    res = simulate(plant, HoldInput(plant.input_for_equilibrium(x_eq)), duration=0.03, x0=x_eq,
                   mode=mode)
    np.testing.assert_allclose(state_of(res), np.tile(x_eq, (res.t.size, 1)),
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.k, k, rtol=1e-9)
    np.testing.assert_allclose(res.dk, 0.0, atol=1e-6)
    assert res.meta["robot"]["name"] == plant.arm.name
    assert res.meta["robot"]["gravity"] == pytest.approx([0.0, 0.0, -9.81])
    assert res.meta["stiffness"]["kind"] == plant.stiffness.kind
    assert res.meta["vsa"]["motor_inertia"] == [6.6e-5, 6.6e-5]


def test_real_arm_default_step_conserves_energy():
    """Without friction or input the energy drift of RK4 is small and of order 5 in dt.

    RK4 dissipates an undamped mode's energy by ≈ (ω h)⁶/72 per step, so the drift over a
    fixed time shrinks ≈ 32 times when the step is halved.
    """
    plant = two_link("constant", damping=False)
    x0 = plant.equilibrium_state(np.array([0.4, -0.7]), 400.0)
    x0[2:4] += [0.02, -0.03]  # a motor-side deflection: the fast motor modes ring
    x0[:2] += [0.1, 0.05]
    drift = []
    for dt in (None, 5e-5):
        res = simulate(plant, HoldInput(np.zeros(4)), duration=0.03, x0=x0, dt=dt,
                       sample_period=3e-3)
        energy = np.array([plant.energy(x) for x in state_of(res)])
        drift.append(np.max(np.abs(energy - energy[0])) / energy[0])
    assert drift[0] < 3e-3
    assert 20.0 < drift[0] / drift[1] < 45.0
    assert np.max(np.abs(res.q - res.q[0])) > 1e-3  # it did move


@pytest.mark.parametrize("stiffness_name", ["exponential", "quadratic"])
def test_real_arm_stiffness_rate_matches_differences(stiffness_name):
    """For antagonistic joints the logged σ̇ equals the 5-point difference of the logged σ."""
    plant = two_link(stiffness_name)
    x_eq = plant.equilibrium_state(np.array([0.4, -0.7]), 100.0)
    u = plant.input_for_equilibrium(x_eq) + np.array([0.05, -0.03, 0.5, 0.4])
    h = 1e-4
    res = simulate(plant, HoldInput(u), duration=0.006, x0=x_eq, sample_period=h)
    k = res.k
    five_point = (k[:-4] - 8.0 * k[1:-3] + 8.0 * k[3:-1] - k[4:]) / (12.0 * h)
    scale = np.max(np.abs(res.dk))
    assert scale > 10.0  # the stiffness really changes
    np.testing.assert_allclose(res.dk[2:-2], five_point, rtol=0, atol=1e-4 * scale)


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_real_controller_closed_loop_logs_and_round_trips(mode, tmp_path):
    """A real controller (motor PD + feedforward) runs, logs its references and τ_k, saves."""
    from vsc.control import MotorPDController
    from vsc.references import Sinusoid

    plant = two_link("constant")
    q_ref = Sinusoid(0.1, 1.0, offset=[0.4, -0.7])
    ctrl = MotorPDController(plant, q_ref)
    x0 = plant.equilibrium_state(q_ref.evaluate(0.0, 0)[0], 400.0)
    res = simulate(plant, ctrl, duration=0.005, x0=x0, mode=mode)
    for i in (0, 3, res.t.size - 1):
        np.testing.assert_allclose(res.q_des[i], q_ref.evaluate(res.t[i], 0)[0], rtol=1e-12)
        x = state_of(res)[i]
        u = np.concatenate([res.tau[i], res.u_k[i]])
        np.testing.assert_allclose(res.tau_k[i], ctrl.tau_k(res.t[i], x, u), rtol=1e-12)
        if mode == "continuous":
            np.testing.assert_allclose(u, ctrl(res.t[i], x), rtol=1e-12, atol=1e-12)
    assert np.isnan(res.k_des).all()
    assert res.max_error()["q"] < 0.05
    assert res.meta["controller"]["name"] == "motor_pd"
    back = Results.load(res.save(tmp_path / "pd.npz"))
    assert back.meta == res.meta
    np.testing.assert_array_equal(back.q, res.q)


# --------------------------------------------------------------------------- pre-run checks


def _fig2_built(**changes):
    """The bundled fig2 scenario, built (plant, controller, x0, options), with changes."""
    from vsc.scenario import load_scenario

    scenario = load_scenario("fig2")
    if changes:
        scenario = scenario.with_simulation(**changes)
    return scenario.build()


def test_rk4_stability_limits_are_the_known_ones():
    """RK4's largest stable step is 2.7853/|λ| on the real axis and 2√2/|λ| on the imaginary.

    The real one is the real root of (R(x) − 1)/x = 1 + x/2 + x²/6 + x³/24; the imaginary
    one follows from |R(iy)|² = 1 − y⁶/72 + y⁸/576.
    """
    from vsc.simulation.simulate import largest_stable_step

    roots = np.roots([1 / 24, 1 / 6, 1 / 2, 1.0])
    real_limit = -min(r.real for r in roots if abs(r.imag) < 1e-12)
    for scale in (1.0, 2500.0):
        assert largest_stable_step(np.array([-scale])) == pytest.approx(real_limit / scale,
                                                                         rel=1e-9)
        assert largest_stable_step(np.array([1j * scale])) == pytest.approx(
            2 * math.sqrt(2) / scale, rel=1e-9)
    assert largest_stable_step(np.array([-1.0, -1000.0])) == pytest.approx(real_limit / 1000)
    assert largest_stable_step(np.array([0.0, 3.0])) == math.inf  # growing modes: no limit


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_step_beyond_rk4_stability_is_refused_before_the_run(backend):
    """A 5 s step with 1 s samples is refused before the run with the largest stable step.

    That step is the one of the feedback-linearized loop's poles (the outer-loop gains'
    poles, Sec. IV-C); a step just inside it runs.
    """
    from vsc.simulation.simulate import largest_stable_step

    plant, controller, x0, options = _fig2_built(sample_period=1.0, dt=5.0, duration=2.0)
    options["backend"] = backend
    with pytest.raises(ParameterError, match=r"dt = 5\.0: must be at most .* RK4") as info:
        simulate(plant, controller, x0=x0, **options)
    limit = float(re.search(r"at most (\S+) s", str(info.value)).group(1))
    poles = np.concatenate([np.ravel(p) for p in controller.gains.poles()])
    assert limit == pytest.approx(largest_stable_step(poles), rel=1e-3)
    options.update(dt=0.9 * limit, sample_period=0.9 * limit, duration=10 * limit)
    results = simulate(plant, controller, x0=x0, **options)
    assert np.all(np.isfinite(results.q))


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_stiffness_reference_is_checked_over_the_whole_run(backend):
    """A σ_d that leaves the device's range at t > 0 is refused before the run.

    The error has the first sample time and the joint (joint1's filtered step to 1000).
    """
    from vsc.control import DynamicFeedbackLinearization
    from vsc.references import Stack, StateVariableFilter

    plant, controller, x0, options = _fig2_built(duration=4.0)
    k_ref = Stack([StateVariableFilter(initial=50.0, steps=[(2.0, 1000.0)], bandwidth=10.0,
                                       order=3),
                   StateVariableFilter(initial=50.0, steps=[], bandwidth=10.0, order=3)])
    controller = DynamicFeedbackLinearization(plant, controller.q_ref, k_ref)
    with pytest.raises(StiffnessRangeError, match="stiffness reference") as info:
        simulate(plant, controller, x0=x0, backend=backend, **options)
    times = sample_grid(0.0, 4.0, options["sample_period"])
    first = next(t for t in times if k_ref.evaluate(float(t), 0)[0, 0] > 400.0)
    assert info.value.time == pytest.approx(first)
    assert info.value.joint == "joint1" and info.value.high == 400.0


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_a_run_too_long_for_memory_is_refused(backend):
    """A 1e9 s run would log 2e11 samples: InsufficientMemoryError with the sizes."""
    from vsc.simulation.simulate import BYTES_PER_SAMPLE_AND_JOINT

    plant, controller, x0, options = _fig2_built(duration=1e9)
    with pytest.raises(InsufficientMemoryError, match=r"2e\+11 samples .* TiB") as info:
        simulate(plant, controller, x0=x0, backend=backend, **options)
    assert info.value.needed == pytest.approx(2e11 * (2 * BYTES_PER_SAMPLE_AND_JOINT + 8),
                                              rel=1e-6)
    assert info.value.needed > info.value.limit > 0


def test_results_save_into_a_missing_folder_names_the_file(tmp_path, linear_plant, rng):
    """Results.save into a folder that does not exist: OutputLocationError naming the file."""
    results = simulate(linear_plant, LinearFeedback(stabilizing_gain(linear_plant)), duration=0.01,
                       x0=random_state(rng))
    target = tmp_path / "missing" / "run.npz"
    with pytest.raises(OutputLocationError, match=re.escape(str(target))) as info:
        results.save(target)
    assert "does not exist" in str(info.value) and ".tmp" not in str(info.value)
    assert list(tmp_path.iterdir()) == []


def _corrupt_variants(data: bytes) -> dict[str, bytes]:
    """Damaged copies of a results file: truncated, bit flips in a member, foreign files."""
    import io
    import random

    out = {"empty": b"", "ten bytes": data[:10], "half": data[: len(data) // 2],
           "text": b"hello\n", "npy": b""}
    buffer = io.BytesIO()
    np.save(buffer, np.arange(3.0))
    out["npy"] = buffer.getvalue()
    buffer = io.BytesIO()
    np.savez(buffer, a=np.arange(3))
    out["foreign npz"] = buffer.getvalue()
    info = zipfile.ZipFile(io.BytesIO(data)).getinfo("q.npy")
    start = info.header_offset + 30 + len(info.filename) + len(info.extra)
    rng = random.Random(0)
    for k in range(4):
        damaged = bytearray(data)
        for _ in range(4):
            damaged[start + rng.randrange(info.compress_size)] ^= rng.randrange(1, 256)
        out[f"flipped {k}"] = bytes(damaged)
    return out


def test_corrupt_or_foreign_results_files_are_format_errors(tmp_path, linear_plant, rng):
    """Every damaged or foreign file gives ResultsFormatError naming it (never zlib/zip)."""
    path = tmp_path / "good.npz"
    simulate(linear_plant, LinearFeedback(stabilizing_gain(linear_plant)), duration=0.05,
             x0=random_state(rng)).save(path)
    for name, data in _corrupt_variants(path.read_bytes()).items():
        bad = tmp_path / f"{name.replace(' ', '_')}.npz"
        bad.write_bytes(data)
        with pytest.raises(ResultsFormatError, match=re.escape(str(bad))):
            Results.load(bad)


def test_a_stage_state_that_overflowed_is_a_divergence_not_a_singular_law():
    """A stage at a non-finite state stops the run as diverged, with a time and a state.

    The law is not evaluated there (a feedback-linearizing law would report a singular
    decoupling matrix at a NaN state). Here the input jumps to 1e300 N m at 2 ms, so the
    next stage's state overflows; RK4 reports the step's start and its finite state.
    """
    from vsc.control import DynamicFeedbackLinearization
    from vsc.scenario import load_scenario

    plant, nominal, x0, _ = load_scenario("fig2").build()

    class Runaway(DynamicFeedbackLinearization):
        def __call__(self, t, x):
            u = super().__call__(t, x)
            return u if t < 2e-3 else np.full_like(u, 1e300)

    controller = Runaway(nominal.plant, nominal.q_ref, nominal.k_ref, gains=nominal.gains)
    with pytest.raises(SimulationDivergedError, match="non-finite") as info:
        with np.errstate(over="ignore", invalid="ignore"):
            vsc.simulate(plant, controller, duration=0.01, x0=x0, dt=2.5e-3, sample_period=5e-3,
                         backend="python")
    assert "decoupling" not in str(info.value)
    assert 2e-3 - 2.5e-3 <= info.value.time <= 5e-3 + 1e-12
    assert np.all(np.isfinite(info.value.x))  # the last good state


def test_rk4_dt_longer_than_the_control_period_warns(linear_plant, rng):
    """An RK4 dt above the control period gives one TimeStepWarning with dt and the step.

    The run is the one with dt = the control period. A dt that only rounds to divide the
    period is not warned about.
    """
    x0 = random_state(rng)
    controller = LinearFeedback(stabilizing_gain(linear_plant))
    options = dict(mode="sampled", control_period=1e-3, backend="python")
    with pytest.warns(TimeStepWarning, match=r"dt = 0\.004 s is longer than the control "
                      r"period 0\.001 s: taking steps of 0\.001 s") as caught:
        coarse = simulate(linear_plant, controller, duration=0.01, x0=x0, dt=4e-3, **options)
    assert len(caught) == 1
    warning = caught[0].message
    assert (warning.dt, warning.step, warning.interval) == (4e-3, 1e-3, "control period")
    assert caught[0].filename == __file__, "the warning points at the caller's line"
    exact = simulate(linear_plant, controller, duration=0.01, x0=x0, dt=1e-3, **options)
    np.testing.assert_array_equal(coarse.q, exact.q)
    with warnings.catch_warnings():
        warnings.simplefilter("error", TimeStepWarning)
        simulate(linear_plant, controller, duration=0.01, x0=x0, dt=0.7e-3, **options)
