"""Encoders only and a sample of delay: the coupled controller's observer and predictor.

The claims of :mod:`vsc.control.observer` checked on the true plant: the observer's
estimation error of the nonlinear model decays at its designed rate from a wrong start
(the 7-joint Panda, random poses); the closed loop with the observer and the actuator's
delay line in the one-sample map has every eigenvalue outside the stiffness loop within
|z| ≤ e^{−20 T} (two-link random poses and k, Panda random poses); the delay predictor
makes a delayed run track as the undelayed one; the refusals. The estimator is one set of
numba kernels (:mod:`vsc.control._observer_kernels`): the Python loop and the compiled
loop run it alike and agree to rounding, on a controller model equal to the plant and on
one that is not.
"""

import math

import numpy as np
import pytest

from vsc.control import CONTROLLERS, CoupledSampledDataController, initial_state
from vsc.control.observer import StateEstimator, design_observer, measured_positions
from vsc.exceptions import ParameterError
from vsc.model import perturbed_plant
from vsc.references.analytic import Constant
from vsc.scenario import load_scenario
from vsc.simulation import simulate
from vsc.simulation.analysis import closed_loop_poles
from vsc.simulation.sensing import SensingSettings, measure, sensing_arrays

T = 1e-3
BOUND = math.exp(-20.0 * T)


def random_pose(plant, rng):
    low = np.maximum(plant.model.lowerPositionLimit, -np.pi)
    high = np.minimum(plant.model.upperPositionLimit, np.pi)
    return low + (high - low) * rng.random(plant.n)


def setpoint(plant, q, k, **options):
    return CoupledSampledDataController(plant, Constant(list(q)), Constant(list(k)), T,
                                        **options)


# ------------------------------------------------------------------------------ the observer
@pytest.mark.parametrize("seed", range(2))
def test_design_has_the_prescribed_degree_of_stability(panda, seed):
    """On the design model every estimation-error eigenvalue has |z| < e^{−α_o T}."""
    rng = np.random.default_rng(seed)
    low, high = panda.stiffness_bounds()
    k = low + (high - low) * (0.05 + 0.9 * rng.random(7))
    c = setpoint(panda, random_pose(panda, rng), k)
    x, ff, _ = c._feedforward(0.0, cache=False)
    for rate in (60.0, 150.0):
        design = design_observer(panda, x, np.concatenate([ff[4], ff[5]]), T, rate, 1e-4)
        assert design.gain.shape == (42, 21)
        assert np.max(np.abs(design.poles)) < math.exp(-rate * T)


def test_estimation_error_decays_at_the_designed_rate(panda):
    """Nonlinear Panda, exact encoders, a held input: the error of a wrong start decays.

    The estimate starts with every velocity wrong (the truth moves at 0.05–0.3 rad/s, the
    estimate at rest); after m samples its error is at most C e^{−α_o m T} with C from
    the first samples, as the observer's design says.
    """
    rng = np.random.default_rng(7)
    k = np.array([1500.0] * 4 + [500.0] * 3)
    q = random_pose(panda, rng)
    rate = 100.0
    c = setpoint(panda, q, k, observer_decay_rate=rate)
    c.prepare_run("sampled", T, 0.0, sensing=SensingSettings(velocity="none"))
    estimator = c.estimator
    x = initial_state(panda, c.q_ref, c.k_ref)
    x[7:14] = 0.05 + 0.25 * rng.random(7)
    x[21:28] = x[7:14]
    u = panda.input_for_equilibrium(x)
    est = estimator.estimate(0.0, x, initial_state(panda, c.q_ref, c.k_ref))
    errors = []
    for j in range(60):
        t = j * T
        if j:
            est = estimator.estimate(t, x, x)
        errors.append(np.max(np.abs(est - x)))
        estimator.record(t, est, u)
        x = estimator.advance(t, x, u)  # the truth: the same model, the same held input
    errors = np.array(errors)
    assert errors[0] > 0.04
    envelope = errors[:5].max() * np.exp(-rate * T * (np.arange(60) - 4)) * 3.0
    assert np.all(errors[5:] <= np.maximum(envelope[5:], 1e-9)), errors
    assert errors[-1] <= 1e-3 * errors[0]


# ------------------------------------------------------------------------------ eigenvalues
def check(plant, controller, velocity, delay):
    report = closed_loop_poles(plant, controller, control_period=T,
                               sensing={"velocity": velocity, "delay": delay})
    assert np.all(np.abs(report.others) <= BOUND), report.slowest_rate
    assert report.stiffness_mismatch() <= 1e-2
    return report


@pytest.mark.parametrize("velocity,delay", [("none", 1), ("true", 2)])
def test_bound_two_link_random_poses(two_link, velocity, delay):
    """Two-link, 2 random poses × k at min, mid and max of the range."""
    rng = np.random.default_rng(hash((velocity, delay)) % 2**32)
    low, high = two_link.stiffness_bounds()
    for _ in range(2):
        q = random_pose(two_link, rng)
        for a in (0.02, 0.5, 0.98):
            report = check(two_link, setpoint(two_link, q, low + a * (high - low)),
                           velocity, delay)
    # x, the integrators, the estimator's prior and sent inputs, the actuator's line
    assert report.eigenvalues.size == 12 + 2 + 12 + 2 * (4 * delay)


def test_bound_panda_random_poses_encoders_and_a_sample_of_delay(panda):
    """Panda, 2 random poses and the issue's pose, velocity 'none', delay 1."""
    rng = np.random.default_rng(16)
    k = [1500.0] * 4 + [500.0] * 3
    for q in (random_pose(panda, rng), random_pose(panda, rng),
              [0.6, -0.3, 0.4, -1.8, 0.3, 1.9, 0.3]):
        check(panda, setpoint(panda, q, k), "none", 1)


# ------------------------------------------------------------------------------ runs
def _fig2_run(sensing, duration=0.4):
    plant, bundled, x0, _ = load_scenario("fig2_digital").build()
    c = CONTROLLERS["sampled_data"](plant, bundled.q_ref, bundled.k_ref, T)
    x0 = x0.copy()
    x0[:2] += 1e-4
    res = simulate(plant, c, duration=duration, x0=x0, mode="sampled", control_period=T, dt=2.5e-4,
                   sample_period=T, sensing=sensing)
    return res, np.max(np.abs(res.q - res.q_des), axis=1)


def test_delay_predictor_tracks_as_without_delay():
    """fig2 references from 1e-4 rad off: delay 2 (predicted) follows the undelayed run."""
    plain, e0 = _fig2_run(None)
    delayed, e2 = _fig2_run({"delay": 2})
    assert delayed.meta["sensing"]["delay"] == 2
    late = plain.t >= 0.25
    assert np.max(e2[late]) <= 1e-6
    assert np.max(np.abs(e2[late] - e0[late])) <= 1e-6


def test_encoders_only_tracks():
    """Positions only, exact encoders, from 1e-4 rad off: the observer carries the rest."""
    res, e = _fig2_run({"velocity": "none"})
    assert res.meta["sensing"]["velocity"] == "none"
    # backend "auto": the observer has a compiled form, no Python fallback
    assert res.meta["backend"] == "compiled" and "backend_note" not in res.meta
    assert np.max(e[res.t >= 0.25]) <= 1e-6


def test_velocity_none_refused_for_a_law_that_reads_velocities():
    plant, controller, x0, _ = load_scenario("fig2_digital_per_joint").build()
    with pytest.raises(ParameterError, match=r"sensing\.velocity.*sampled_data"):
        simulate(plant, controller, duration=0.01, x0=x0, mode="sampled", control_period=T,
                 sensing={"velocity": "none"})


def test_measurement_without_velocities_is_nan():
    """Velocity 'none': the velocity slots are NaN (nothing silently zero), positions kept."""
    n = 2
    sensing = SensingSettings(velocity="none", encoder_counts=4096)
    sense, _, estimate, *_ = sensing_arrays(sensing, n, 1)
    x = np.arange(1.0, 13.0) * 0.1
    out = np.empty(12)
    measure(x, sense, np.zeros(n), estimate, T, True, out)
    positions = measured_positions(n)
    rates = np.setdiff1d(np.arange(12), positions)
    assert np.all(np.isnan(out[rates]))
    assert np.max(np.abs(out[positions] - x[positions])) <= sensing.quantum


def test_estimator_state_round_trip(two_link):
    """The analysis reads and sets the estimator's state; a setting survives a copy."""
    c = setpoint(two_link, [0.1, 0.2], [100.0, 100.0])
    c.prepare_run("sampled", T, 0.0, sensing=SensingSettings(velocity="none", delay=2))
    assert isinstance(c.estimator, StateEstimator)
    state = np.arange(c.internal_state.size, dtype=float)
    c.internal_state = state
    np.testing.assert_array_equal(c.internal_state, state)
    c.prepare_run("sampled", T, 0.0, sensing=None)
    assert c.estimator is None and c.internal_state.size == 2
    with pytest.raises(ParameterError, match="observer_substeps"):
        setpoint(two_link, [0.1, 0.2], [100.0, 100.0], observer_substeps=0)
    with pytest.raises(ParameterError, match="observer_trust"):
        setpoint(two_link, [0.1, 0.2], [100.0, 100.0], observer_trust=-1.0)


# ------------------------------------------------------------------------------ backends
def _both_backends(plant, controller_model, q_ref, k_ref, x0, duration, sensing):
    """The same run on the Python and the compiled loop (a fresh controller each)."""
    out = {}
    for backend in ("python", "compiled"):
        c = CONTROLLERS["sampled_data"](controller_model, q_ref, k_ref, T)
        out[backend] = simulate(plant, c, duration=duration, x0=x0, mode="sampled",
                                control_period=T,
                                dt=2.5e-4, sample_period=T, sensing=sensing,
                                backend=backend)
        assert out[backend].meta["backend"] == backend
    return out["python"], out["compiled"]


def _assert_agree(a, b, tol):
    scale = {"q": 1.0, "theta": 1.0, "s": 1.0, "tau": max(1.0, np.max(np.abs(a.tau))),
             "u_k": max(1.0, np.max(np.abs(a.u_k)))}
    for name, ref in scale.items():
        diff = np.max(np.abs(getattr(a, name) - getattr(b, name))) / ref
        assert diff <= tol, (name, diff)


@pytest.mark.parametrize("velocity,delay,perturbed", [
    ("none", 1, False), ("none", 2, False), ("true", 2, True), ("none", 1, True)])
def test_backends_agree_two_link(two_link, velocity, delay, perturbed):
    """Two-link, fig2 references, 1e-3 rad off: the two loops agree to rounding.

    ``perturbed``: the simulated plant's motor inertia ×1.1 and link masses ×0.9, the
    controller's model nominal (its observer integrates its own model, not the plant's).
    """
    _, bundled, x0, _ = load_scenario("fig2_digital").build()
    x0 = x0.copy()
    x0[:2] += 1e-3
    x0[2:4] -= 5e-4
    plant = (perturbed_plant(two_link, motor_inertia=1.1, link_mass=0.9) if perturbed
             else two_link)
    sensing = {"velocity": velocity, "delay": delay}
    a, b = _both_backends(plant, two_link, bundled.q_ref, bundled.k_ref, x0, 0.05, sensing)
    assert "backend_note" not in b.meta
    _assert_agree(a, b, 1e-12)
    # the estimator acts: the run differs from one without it
    c = CONTROLLERS["sampled_data"](two_link, bundled.q_ref, bundled.k_ref, T)
    plain = simulate(plant, c, duration=0.05, x0=x0, mode="sampled", control_period=T, dt=2.5e-4,
                     sample_period=T)
    assert np.max(np.abs(plain.tau - b.tau)) > 1e-9


@pytest.mark.parametrize("delay", [1, 2])
def test_backends_agree_panda(panda, delay):
    """Panda, panda_digital references from a perturbed start, encoders only + delay."""
    _, bundled, x0, _ = load_scenario("panda_digital").build()
    rng = np.random.default_rng(delay)
    x0 = x0.copy()
    x0[:7] += 1e-3 * rng.standard_normal(7)
    x0[14:21] += 5e-4 * rng.standard_normal(7)
    a, b = _both_backends(panda, panda, bundled.q_ref, bundled.k_ref, x0, 0.02,
                          {"velocity": "none", "delay": delay})
    _assert_agree(a, b, 1e-12)


def test_compiled_step_with_the_observer_is_the_python_step(panda):
    """One compiled control step (scripts/bench.py's) = the Python __call__, sample by sample."""
    from vsc.simulation.compiled import compiled_control_step

    _, bundled, x0, _ = load_scenario("panda_digital").build()
    sensing = SensingSettings(velocity="none", delay=1)
    py = CONTROLLERS["sampled_data"](panda, bundled.q_ref, bundled.k_ref, T)
    nb = CONTROLLERS["sampled_data"](panda, bundled.q_ref, bundled.k_ref, T)
    for c in (py, nb):
        c.prepare_run("sampled", T, 0.0, t_final=0.01, sensing=sensing)
    step = compiled_control_step(panda, nb)
    assert step.state.size == 7 + 42 + 14 + 1  # integrators, prior, sent input, flag
    rng = np.random.default_rng(3)
    for j in range(4):
        t = j * T
        x = x0.copy()
        x[:7] += 1e-3 * rng.standard_normal(7)
        x[[*range(7, 14), *range(21, 28), *range(35, 42)]] = np.nan  # encoders only
        qd, kd = step.setup.references(np.array([t]))
        ahead = tuple(a[0] for a in step.setup.references_ahead(np.array([t])))
        u_nb = step.evaluate(x, qd[0], kd[0], t=t, ahead=ahead)
        u_py = py(t, x)
        assert np.max(np.abs(u_nb - u_py)) <= 1e-10 * max(1.0, np.max(np.abs(u_py)))
    np.testing.assert_allclose(step.state[7:], py.estimator.buffer, rtol=0, atol=1e-10)


@pytest.mark.parametrize("delay", [0, 1, 2])
def test_call_is_the_estimator_steps(two_link, delay):
    """__call__'s one kernel = StateEstimator.estimate, predict, the law, record, in turn.

    The kernel reuses the prediction's first interval as the next prior; the steps
    integrate it again: both give the same input and estimator state.
    """
    _, bundled, x0, _ = load_scenario("fig2_digital").build()
    sensing = SensingSettings(velocity="none", delay=delay)
    one = CONTROLLERS["sampled_data"](two_link, bundled.q_ref, bundled.k_ref, T)
    steps = CONTROLLERS["sampled_data"](two_link, bundled.q_ref, bundled.k_ref, T)
    for c in (one, steps):
        c.prepare_run("sampled", T, 0.0, t_final=0.02, sensing=sensing)
    est = steps.estimator
    rng = np.random.default_rng(delay)
    for j in range(6):
        t = j * T
        x = x0.copy()
        x[:2] += 1e-3 * rng.standard_normal(2)
        x[[2, 3, 6, 7, 10, 11]] = np.nan
        t_law = t + (delay * T if est.started else 0.0)
        x_hat = est.estimate(t, x, steps._feedforward(t)[0])
        u_steps = steps._evaluate(t_law, est.predict(t, x_hat))
        est.record(t, x_hat, u_steps)
        u_one = one(t, x)
        np.testing.assert_allclose(u_one, u_steps, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(one.estimator.buffer, est.buffer, rtol=1e-12, atol=1e-12)
    assert est.started and np.all(np.isfinite(est.buffer))
