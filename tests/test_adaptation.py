"""Online payload estimation ([controller] adapt): the law's parts, convergence, no drift."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from vsc.control import CoupledSampledDataController, initial_state
from vsc.control.adaptation import (
    PayloadEstimator,
    check_adapt,
    payload_jacobian,
    payload_parameters,
    plant_with_payload,
    project_payload,
)
from vsc.exceptions import ParameterError, ScenarioError
from vsc.model import nb_plant, perturbed_plant
from vsc.references.composite import Stack
from vsc.references.factory import reference_from_dict
from vsc.scenario import Scenario, load_scenario
from vsc.simulation import Results, simulate

TIP = [0.3, 0.0, 0.0]  # issue 17's payload on the two-link arm [m], last joint's frame
FLANGE = [0.0, 0.0, 0.107]  # and on the Panda


def _random_payloads(rng, count):
    masses = rng.uniform(0.01, 3.0, count)
    positions = rng.normal(0.0, 0.3, (count, 3))
    return masses, positions


def test_payload_parameters_are_pinocchios_point_mass():
    """ψ(m, m c) is Pinocchio's point-mass inertia (about the frame's origin), random loads."""
    rng = np.random.default_rng(0)
    for m, c in zip(*_random_payloads(rng, 20)):
        expected = pin.Inertia(float(m), c, np.zeros((3, 3))).toDynamicParameters()
        got = payload_parameters(np.concatenate([[m], m * c]))
        assert np.allclose(got, expected, rtol=0, atol=1e-12 * max(1.0, np.abs(expected).max()))


def test_payload_jacobian_matches_finite_differences():
    """∂ψ/∂p equals central differences of ψ at random payloads."""
    rng = np.random.default_rng(1)
    for m, c in zip(*_random_payloads(rng, 10)):
        p = np.concatenate([[m], m * c])
        jac = payload_jacobian(p)
        h = 1e-6
        numeric = np.column_stack([(payload_parameters(p + h * e) - payload_parameters(p - h * e))
                                   / (2 * h) for e in np.eye(4)])
        assert np.allclose(jac, numeric, rtol=1e-6, atol=1e-7)


def test_projection_gives_consistent_nearest_payloads():
    """Projected payloads are consistent (0 ≤ m ≤ m_max, |c| ≤ r), fixed, and nearest."""
    rng = np.random.default_rng(2)
    mass_max, radius = 2.0, 0.5
    for _ in range(200):
        p = rng.normal(0.0, 1.5, 4)
        out = project_payload(p, mass_max, radius)
        assert 0.0 <= out[0] <= mass_max
        assert np.linalg.norm(out[1:]) <= radius * out[0] + 1e-12
        assert np.allclose(project_payload(out, mass_max, radius), out, atol=1e-12)
        if out[0] < mass_max:  # inside the cone's projection: no point of it is nearer
            m = rng.uniform(0, mass_max, 500)
            d = rng.normal(size=(500, 3))
            d *= (radius * m * rng.uniform(0, 1, 500) / np.linalg.norm(d, axis=1))[:, None]
            others = np.column_stack([m, d])
            assert np.linalg.norm(out - p) <= np.min(np.linalg.norm(others - p, axis=1)) + 1e-12
    inside = np.array([1.0, 0.1, -0.2, 0.3])
    assert np.array_equal(project_payload(inside, mass_max, radius), inside)


def test_controller_model_with_payload_is_the_perturbed_plants(panda):
    """The controller's model with an estimate has the M(q), g(q) of perturbed_plant's."""
    rng = np.random.default_rng(3)
    model = plant_with_payload(panda, 1.3, np.array([0.01, -0.02, 0.107]))
    truth = perturbed_plant(panda, payload=1.3, payload_position=[0.01, -0.02, 0.107])
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, panda.n)
        assert np.allclose(model.dynamics.mass_matrix(q), truth.dynamics.mass_matrix(q),
                           atol=1e-12)
        assert np.allclose(model.gravity(q), truth.gravity(q), atol=1e-12)
    assert panda.model.inertias[panda.n].mass == pytest.approx(
        truth.model.inertias[panda.n].mass - 1.3)  # the nominal model is not changed


def test_adapt_names_are_checked():
    """Unknown, repeated or non-string names are refused with the valid names listed."""
    assert check_adapt(["payload"]) == ("payload",)
    assert check_adapt(None) == ()
    for bad in (["paylod"], "payload", ["payload", "payload"], [3]):
        with pytest.raises(ParameterError) as info:
            check_adapt(bad)
        assert "payload" in str(info.value)


def _scenario_with(adapt, **options):
    data = dict(load_scenario("fig2_digital").data)
    data["controller"] = {**data["controller"], "adapt": adapt, **options}
    return Scenario.from_dict(data)


def test_scenario_adapt_key():
    """[controller] adapt builds an estimator; bad values are ScenarioErrors naming the key."""
    sc = _scenario_with(["payload"], adapt_every=5)
    _, controller, _, _ = sc.build()
    assert controller.adaptation is not None and controller.adaptation.update_every == 5
    for bad in (["paylod"], "payload", [1.0]):
        with pytest.raises(ScenarioError) as info:
            _scenario_with(bad)
        assert "'payload'" in str(info.value) and "controller.adapt" in str(info.value)


# ----------------------------------------------------------------------------- runs
def _logged_run(scenario, duration, mass, position, q_ref=None, k_ref=None):
    """A compiled run of the nominal controller on a plant with a payload."""
    _, ctrl, _, opts = load_scenario(scenario).build()
    nominal = ctrl.plant
    q_ref = q_ref or ctrl.q_ref
    k_ref = k_ref or ctrl.k_ref
    law = CoupledSampledDataController(nominal, q_ref, k_ref, 1e-3)
    plant = perturbed_plant(nominal, payload=mass, payload_position=position)
    x0 = initial_state(nominal, q_ref, k_ref, 0.0)
    res = simulate(plant, law, duration=duration, x0=x0, mode="sampled", control_period=1e-3,
                   dt=2.5e-4, sample_period=1e-3)
    return nominal, res


def _feed(estimator, q, dq, theta, s):
    out = np.empty((q.shape[0], 4))
    for i in range(q.shape[0]):
        estimator.update(q[i], dq[i], theta[i], s[i])
        out[i] = estimator.logged
    return out


def test_filtered_momentum_equation_holds_at_the_true_payload():
    """The regression's equation G ψ = y is met by the plant's payload, not the nominal 0."""
    nominal, res = _logged_run("fig2_digital", 1.0, 0.5, TIP)
    est = PayloadEstimator(nominal, 1e-3, dead_zone=1e9)  # never updates
    true_p = np.array([0.5, 0.5 * TIP[0], 0.0, 0.0])
    at_truth, at_nominal = [], []
    for i in range(res.t.size):
        est.p = true_p
        est.update(res.q[i], res.dq[i], res.theta[i], res.s[i])
        at_truth.append(est.last_error.copy())
        # the same filters' prediction at p = 0
        at_nominal.append(est.last_error + est.last_regressor @ payload_parameters(true_p))
    at_truth, at_nominal = np.abs(at_truth), np.abs(at_nominal)
    assert at_truth[100:].max() < 1e-3 * at_nominal[100:].max()


def test_estimate_converges_on_the_panda():
    """On a Panda run with 1 kg at the flange the estimate reaches the mass within 5 %."""
    nominal, res = _logged_run("panda_digital", 1.2, 1.0, FLANGE)
    est = _feed(PayloadEstimator(nominal, 1e-3), res.q, res.dq, res.theta, res.s)
    assert abs(est[-1, 0] - 1.0) < 0.05
    assert abs(est[-1, 3] - FLANGE[2]) < 0.02


HOLD_Q = [{"type": "sum", "terms": [
    {"type": "polynomial", "start": 0.0, "end": 0.6, "t0": 0.0, "t1": 0.6},
    {"type": "polynomial", "start": 0.0, "end": -0.3, "t0": 0.6, "t1": 1.2}]},
    {"type": "sum", "terms": [
        {"type": "polynomial", "start": 0.0, "end": -0.5, "t0": 0.0, "t1": 0.6},
        {"type": "polynomial", "start": 0.0, "end": 0.8, "t0": 0.6, "t1": 1.2}]}]


@pytest.fixture(scope="module")
def hold_run():
    """Two-link: moves for 1.2 s then holds for 2.8 s, 0.5 kg at the tip (compiled)."""
    q_ref = Stack([reference_from_dict(d) for d in HOLD_Q])
    k_ref = reference_from_dict({"type": "constant", "value": [60.0, 60.0]})
    return _logged_run("fig2_digital", 4.0, 0.5, TIP, q_ref, k_ref)


def _encoders(res, counts=2 ** 16):
    """What the controller sees: rounded q, θ and their backward differences."""
    step = 2 * np.pi / counts
    q = np.floor(res.q / step + 0.5) * step
    theta = np.floor(res.theta / step + 0.5) * step
    dq = np.vstack([res.dq[:1], np.diff(q, axis=0) / 1e-3])
    return q, dq, theta


def test_no_drift_while_holding_with_encoders(hold_run):
    """Held pose, 2^16-count encoders, difference velocities: the estimate moves ≤ 1 %."""
    nominal, res = hold_run
    q, dq, theta = _encoders(res)
    est = PayloadEstimator(nominal, 1e-3)
    est.set_sensing(dataclasses.make_dataclass("S", [("encoder_counts", int)])(2 ** 16))
    logged = _feed(est, q, dq, theta, res.s)
    held = logged[res.t >= 1.3, 0]
    assert abs(held[-1] - 0.5) < 0.025
    assert (held.max() - held.min()) <= 0.01 * held[0]
    # without the dead zone the estimate keeps moving with the quantization
    free = _feed(PayloadEstimator(nominal, 1e-3, dead_zone=0.0), q, dq, theta, res.s)
    drift = np.ptp(free[res.t >= 1.3, 0])
    assert drift > 3 * (held.max() - held.min())


def test_estimates_stay_bounded_with_noise(hold_run):
    """With stiffness sensor noise the estimates stay in the projection's set and near."""
    nominal, res = hold_run
    q, dq, theta = _encoders(res)
    rng = np.random.default_rng(4)
    est = PayloadEstimator(nominal, 1e-3)
    logged = _feed(est, q, dq, theta, res.s + rng.normal(0.0, 0.5, res.s.shape))
    assert np.all((logged[:, 0] >= 0) & (logged[:, 0] <= est.mass_max))
    assert np.all(np.linalg.norm(logged[:, 1:], axis=1) <= est.radius_max + 1e-12)
    assert abs(logged[-1, 0] - 0.5) < 0.1


@pytest.fixture(scope="module")
def adaptive_runs():
    """fig2_digital for 0.6 s on a plant with 0.5 kg at the tip: nominal and adaptive law."""
    base = load_scenario("fig2_digital").with_simulation(duration=0.6).with_plant(
        payload=0.5, payload_position=TIP)
    out = {}
    for adapt in (False, True):
        sc = base
        if adapt:
            sc = dataclasses.replace(base, controller_options={**base.controller_options,
                                                               "adapt": ["payload"]})
        plant, controller, x0, opts = sc.build()
        out[adapt] = simulate(plant, controller, x0=x0, **opts)
    return out


def test_adaptive_controller_learns_the_payload_and_tracks_better(adaptive_runs):
    """In closed loop the estimate converges and the late error is 10x below the nominal's."""
    nominal, adaptive = adaptive_runs[False], adaptive_runs[True]
    assert nominal.estimates is None and "estimates" not in nominal.meta
    est = adaptive.estimates
    assert est.shape == (adaptive.t.size, 4)
    assert est[0, 0] < 0.5 and abs(est[-1, 0] - 0.5) < 0.01 and abs(est[-1, 1] - 0.3) < 0.01
    info = adaptive.meta["estimates"]
    assert info["names"][0] == "payload_mass" and info["units"] == ["kg", "m", "m", "m"]
    assert info["true"] == [0.5, 0.3, 0.0, 0.0]
    assert adaptive.meta["backend"] == "python" and "adapt" in adaptive.meta["backend_note"]
    late = adaptive.t >= 0.4
    err = {k: np.abs(r.q - r.q_des)[late].max() for k, r in adaptive_runs.items()}
    assert err[True] < 0.1 * err[False]


def test_estimates_are_saved_and_plotted(adaptive_runs, tmp_path):
    """results.npz round-trips the estimates; the plot gains the two estimate panels."""
    from vsc.viewer.plots import fig2_figure

    res = adaptive_runs[True]
    back = Results.load(res.save(tmp_path / "results.npz"))
    assert np.array_equal(back.estimates, res.estimates)
    assert back.meta["estimates"]["names"] == res.meta["estimates"]["names"]
    assert Results.load(adaptive_runs[False].save(tmp_path / "plain.npz")).estimates is None
    fig = fig2_figure(back)
    assert len(fig.axes) == 6
    mass_panel = fig.axes[4]
    dashed = [line for line in mass_panel.get_lines() if line.get_linestyle() == "--"]
    assert dashed and np.allclose(dashed[0].get_ydata(), 0.5)
    assert len(fig2_figure(adaptive_runs[False]).axes) == 4


def test_motor_pd_learns_the_payload_in_sampled_mode():
    """motor_pd with adapt learns the payload (sampled mode) and refuses continuous mode."""
    base = load_scenario("fig2_baseline").with_simulation(duration=0.8).with_plant(
        payload=0.5, payload_position=TIP)
    errors = {}
    for adapt in (False, True):
        sc = dataclasses.replace(base, controller_options={
            **base.controller_options, "adapt": ["payload"] if adapt else []})
        plant, controller, x0, opts = sc.build()
        res = simulate(plant, controller, x0=x0, **opts)
        errors[adapt] = np.abs(res.q - res.q_des)[res.t >= 0.6].max()
    assert abs(res.estimates[-1, 0] - 0.5) < 0.025
    assert errors[True] < 0.5 * errors[False]
    with pytest.raises(ParameterError, match="sampled"):
        simulate(plant, controller, duration=0.01, x0=x0, mode="continuous")


def test_adaptation_runs_with_the_observer_and_a_delay():
    """Encoders only, velocity "none", delay 1: the estimate moves to the tip's 0.5 kg.

    The observer and the delay predictor run on the estimated model (the controller's),
    the estimator reads the observer's rates from ``adapt_start`` on.
    """
    sc = _scenario_with(["payload"]).with_simulation(duration=0.4).with_plant(
        payload=0.5, payload_position=TIP)
    plant, controller, x0, opts = sc.build()
    res = simulate(plant, controller, x0=x0, sensing={"encoder_counts": 2 ** 16,
                                                      "velocity": "none", "delay": 1}, **opts)
    assert res.meta["backend"] == "python"
    start = 5.0 / controller.observer_decay_rate  # the default adapt_start
    assert np.all(res.estimates[res.t < start - 1e-9, 0] == 0.0)
    assert abs(res.estimates[-1, 0] - 0.5) < 0.25  # from 0 kg, toward the truth
    assert controller.plant is not controller.nominal_plant  # the model took an estimate
    assert controller.estimator.plant is controller.plant  # and the observer follows it
    x = np.concatenate([res.q[-1], res.dq[-1], res.theta[-1], res.dtheta[-1], res.s[-1],
                        res.ds[-1]])
    u = np.array([0.3, -0.2, 0.0, 0.0])
    dx = np.empty(x.size)
    nb_plant(controller.estimator.model, x, u, False, np.empty(2), dx)  # its compiled model
    assert np.allclose(dx, controller.plant.derivative(0.0, x, u), rtol=1e-9, atol=1e-9)
    assert not np.allclose(dx, controller.nominal_plant.derivative(0.0, x, u), rtol=1e-6)
    assert np.all(np.isfinite(res.q)) and np.abs(res.q - res.q_des).max() < 0.05


def test_adapt_start_is_checked():
    """adapt_start must be a finite number >= 0 [s] (or None)."""
    for bad in (-1.0, float("nan"), "soon", True):
        with pytest.raises(ScenarioError, match="adapt_start"):
            _scenario_with(["payload"], adapt_start=bad).build()


# ----------------------------------------------------------------------------- link, motor
def _random_states(rng, n, count):
    return [(rng.uniform(-1.5, 1.5, n), rng.normal(0.0, 1.0, n), rng.normal(0.0, 2.0, n))
            for _ in range(count)]


def test_estimated_parameters_regressor_is_the_estimated_models_rnea(panda):
    """Y(q, q̇, q̈) π(θ̂) = rnea of the estimated model to 1e-12, random Panda estimates."""
    from vsc.control.adaptation import ModelEstimator, estimated_plant
    from vsc.dynamics.regressor import torque_regressor

    rng = np.random.default_rng(5)
    est = ModelEstimator(panda, 1e-3, ("payload", "link_inertia"))
    data = panda.model.createData()
    for q, v, a in _random_states(rng, panda.n, 6):
        values = est.project(np.concatenate([[rng.uniform(0.1, 2.0)],
                                             rng.normal(0.0, 0.1, 3),
                                             rng.uniform(0.5, 1.5, panda.n)]))
        model = estimated_plant(panda, link_factors=values[4:], payload=values[:4]).model
        tau = pin.rnea(model, model.createData(), q, v, a)
        got = torque_regressor(panda.model, data, q, v, a) @ est.inertial_parameters(values)
        assert np.allclose(got, tau, rtol=0.0, atol=1e-12 * max(1.0, np.abs(tau).max()))


def test_estimated_model_is_perturbed_plants(two_link):
    """The model built from link factors and motor constants is perturbed_plant's."""
    from vsc.control.adaptation import estimated_plant

    factors = np.array([1.1, 0.9])
    B = two_link.params.motor_inertia * 1.1
    D = two_link.params.motor_damping * 0.8
    model = estimated_plant(two_link, link_factors=factors, motor=np.concatenate([B, D]))
    truth = perturbed_plant(two_link, link_mass=factors, motor_inertia=1.1, motor_damping=0.8)
    rng = np.random.default_rng(6)
    for q, v, a in _random_states(rng, 2, 4):
        x = np.concatenate([q, v, q + 0.01, v, [0.5, 0.5], [0.0, 0.0]])
        u = np.concatenate([a, [0.0, 0.0]])
        assert np.allclose(model.derivative(0.0, x, u), truth.derivative(0.0, x, u),
                           rtol=1e-12, atol=1e-12)


def test_is_physically_consistent_rejects_unphysical_inertias():
    """The check accepts real bodies and rejects m ≤ 0, I_c not ≻ 0, a broken triangle."""
    from vsc.control.adaptation import is_physically_consistent

    assert is_physically_consistent(pin.Inertia.FromBox(2.0, 0.1, 0.2, 0.3))
    unphysical = [[-1.0, 0, 0, 0, 1, 0, 1, 0, 0, 1], [1.0, 0, 0, 0, -1, 0, -1, 0, 0, -1]]
    for params in unphysical:  # (Pinocchio's constructor refuses the second one)
        assert not is_physically_consistent(
            pin.Inertia.FromDynamicParameters(np.array(params, dtype=float)))
    assert not is_physically_consistent(
        pin.Inertia(1.0, np.zeros(3), np.diag([1.0, 1.0, 3.0])))  # 3 > 1 + 1


@pytest.mark.parametrize("arm", ["two_link", "panda"])
def test_projection_keeps_random_estimates_physically_consistent(arm, request):
    """Random estimate vectors (far outside the set) project to a physical arm, idempotently."""
    from vsc.control.adaptation import ModelEstimator, estimated_plant, is_physically_consistent

    plant = request.getfixturevalue(arm)
    n = plant.n
    est = ModelEstimator(plant, 1e-3, ("payload", "link_inertia", "motor_inertia"))
    rng = np.random.default_rng(7)
    for _ in range(30):
        values = est.project(rng.normal(0.0, 3.0, est.values.size) * np.concatenate(
            [[1.0, 1.0, 1.0, 1.0], np.ones(n), est.motor_inertia_nominal,
             est.motor_damping_nominal + 1e-3]))
        assert np.allclose(est.project(values), values, rtol=1e-12, atol=1e-15)
        model = estimated_plant(plant, link_factors=values[4:4 + n], payload=values[:4],
                                motor=values[4 + n:]).model
        for j in range(1, model.njoints):
            assert is_physically_consistent(model.inertias[j])
        motor = values[4 + n:]
        assert np.all(motor[:n] > 0.0) and np.all(motor[n:] >= 0.0)


def _run_state(scenario, duration, **plant):
    """A compiled run of the nominal digital controller on a perturbed plant."""
    _, ctrl, _, opts = load_scenario(scenario).build()
    nominal = ctrl.plant
    law = CoupledSampledDataController(nominal, ctrl.q_ref, ctrl.k_ref, 1e-3)
    x0 = initial_state(nominal, ctrl.q_ref, ctrl.k_ref, 0.0)
    res = simulate(perturbed_plant(nominal, **plant), law, duration=duration, x0=x0,
                   mode="sampled", control_period=1e-3, dt=2.5e-4, sample_period=1e-3)
    return nominal, res


def _feed_all(est, res, q=None, dq=None, theta=None, dtheta=None):
    q = res.q if q is None else q
    dq = res.dq if dq is None else dq
    theta = res.theta if theta is None else theta
    dtheta = res.dtheta if dtheta is None else dtheta
    out = np.empty((res.t.size, est.values.size))
    for i in range(res.t.size):
        est.update(q[i], dq[i], theta[i], res.s[i], dtheta=dtheta[i], ds=res.ds[i],
                   tau=None if i == 0 else res.tau[i - 1])
        out[i] = est.logged
    return out


def test_link_and_motor_estimates_converge_on_a_logged_run():
    """Fed a ×1.1/×0.9-link, ×1.1-B, ×0.9-D_m run, the factors and B, D_m converge."""
    from vsc.control.adaptation import ModelEstimator

    nominal, res = _run_state("fig2_digital", 1.0, link_mass=[1.1, 0.9], motor_inertia=1.1,
                              motor_damping=0.9)
    est = ModelEstimator(nominal, 1e-3, ("link_inertia", "motor_inertia"))
    logged = _feed_all(est, res)
    assert np.allclose(logged[-1, :2], [1.1, 0.9], rtol=1e-3)
    B, D = logged[-1, 2:4], logged[-1, 4:]
    assert np.allclose(B, 1.1 * nominal.params.motor_inertia, rtol=0.03)
    assert np.allclose(D, 0.9 * nominal.params.motor_damping, rtol=0.01)
    assert est.confident_group("link_inertia")


def test_link_and_motor_estimates_do_not_drift_while_holding_with_encoders():
    """Constant reference, no model error, 2^16 encoders: the estimates change ≤ 1 %."""
    from vsc.control.adaptation import ModelEstimator

    _, ctrl, _, _ = load_scenario("fig2_digital").build()
    nominal = ctrl.plant
    q_ref = reference_from_dict({"type": "constant", "value": [0.3, 0.3]})
    k_ref = reference_from_dict({"type": "constant", "value": [60.0, 60.0]})
    law = CoupledSampledDataController(nominal, q_ref, k_ref, 1e-3)
    res = simulate(perturbed_plant(nominal), law, duration=2.0,
                   x0=initial_state(nominal, q_ref, k_ref, 0.0), mode="sampled",
                   control_period=1e-3, dt=2.5e-4, sample_period=1e-3,
                   sensing={"encoder_counts": 2 ** 16, "velocity": "difference"})
    q, dq, theta = _encoders(res)
    dtheta = np.vstack([res.dtheta[:1], np.diff(theta, axis=0) / 1e-3])
    est = ModelEstimator(nominal, 1e-3, ("link_inertia", "motor_inertia"))
    est.set_sensing(dataclasses.make_dataclass("S", [("encoder_counts", int)])(2 ** 16))
    logged = _feed_all(est, res, q, dq, theta, dtheta)
    change = np.ptp(logged, axis=0) / np.abs(logged[0])
    assert np.all(change <= 0.01), change


def _adaptive_run(scenario, duration, adapt, **plant):
    base = load_scenario(scenario).with_simulation(duration=duration).with_plant(**plant)
    sc = dataclasses.replace(base, controller_options={**base.controller_options,
                                                       "adapt": adapt})
    plant_, controller, x0, opts = sc.build()
    return simulate(plant_, controller, x0=x0, **opts), base


def test_adaptive_controller_learns_the_link_masses_and_tracks_better():
    """Closed loop, links ×1.1: the factors converge, the late error drops ≥ 10x; logged."""
    res, base = _adaptive_run("fig2_digital", 0.8, ["link_inertia"], link_mass=1.1)
    plant, controller, x0, opts = base.build()
    nominal = simulate(plant, controller, x0=x0, **opts)
    assert np.allclose(res.estimates[-1], [1.1, 1.1], rtol=2e-3)
    info = res.meta["estimates"]
    assert len(info["names"]) == 2 and all(n.startswith("link_mass[") for n in info["names"])
    assert info["units"] == ["x nominal"] * 2 and info["true"] == [1.1, 1.1]
    late = res.t >= 0.6
    err = [np.abs(r.q - r.q_des)[late].max() for r in (res, nominal)]
    assert err[0] < 0.1 * err[1]
    from vsc.viewer.plots import fig2_figure

    panel = fig2_figure(res).axes[4]  # (e): the factors, the plant's dashed at 1.1
    dashed = [line for line in panel.get_lines() if line.get_linestyle() == "--"]
    assert len(dashed) == 2 and all(np.allclose(d.get_ydata(), 1.1) for d in dashed)


def test_motor_pd_learns_the_motor_inertia():
    """motor_pd with adapt = ["motor_inertia"] on a ×1.1-B plant: B within 3 %."""
    res, _ = _adaptive_run("fig2_baseline", 0.5, ["motor_inertia"], motor_inertia=1.1)
    info = res.meta["estimates"]
    n = 2
    B_true = np.asarray(info["true"][:n])
    assert np.allclose(res.estimates[-1, :n], B_true, rtol=0.03)
    assert info["units"][:n] == ["kg m^2"] * n


# ----------------------------------------------------------------------------- gate, range
def test_scenario_confidence_and_factor_range_keys():
    """adapt_confidence / _factor_range / _dead_zone reach the estimator; bad ones: named."""
    sc = _scenario_with(["payload", "link_inertia"], adapt_confidence=0.002,
                        adapt_factor_range=[0.5, 2.0], adapt_dead_zone=1e-6)
    _, controller, _, _ = sc.build()
    est = controller.adaptation
    assert est.confidence == 0.002 and est.factor_range == (0.5, 2.0)
    assert est.describe()["factor_range"] == [0.5, 2.0] and est.dead_zone == 1e-6
    _, default, _, _ = _scenario_with(["payload"]).build()
    assert default.adaptation.dead_zone > 1e-6 and default.adaptation.confidence == 0.01
    bad = {"adapt_confidence": (0.0, -0.1, 1.5, float("nan"), [0.1, 0.2]),
           "adapt_factor_range": ([0.5], [1.2, 2.0], [0.5, 0.9], [2.0, 0.5], [0.0, 2.0],
                                  [0.5, float("inf")], 3.0),
           "adapt_dead_zone": (-1e-6, float("nan"), float("inf"))}
    for key, values in bad.items():
        for value in values:
            with pytest.raises(ScenarioError, match=key):
                _scenario_with(["payload"], **{key: value}).build()
    with pytest.raises(ScenarioError, match="adapt_factor_range"):
        _scenario_with(["payload"], adapt_factor_range="wide")
    from vsc.control import MotorPDController

    _, ctrl, _, _ = load_scenario("fig2_baseline").build()
    pd = MotorPDController(ctrl.plant, ctrl.q_ref, ctrl.k_ref, adapt=["link_inertia"],
                           adapt_confidence=0.02, adapt_factor_range=[0.8, 1.25])
    pd.prepare_run("sampled", 1e-3)
    assert pd.adaptation.confidence == 0.02 and pd.adaptation.factor_range == (0.8, 1.25)


def test_factor_range_bounds_the_projection(two_link):
    """Random estimates project into the given range (factors and B / B_nom), idempotently."""
    from vsc.control.adaptation import ModelEstimator

    n = two_link.n
    est = ModelEstimator(two_link, 1e-3, ("link_inertia", "motor_inertia"),
                         factor_range=(0.5, 2.0))
    rng = np.random.default_rng(3)
    for _ in range(20):
        values = est.project(np.concatenate([rng.uniform(-5.0, 5.0, n),
                                             rng.uniform(-5.0, 5.0, n)
                                             * est.motor_inertia_nominal,
                                             rng.uniform(-1.0, 1.0, n)]))
        assert np.all((values[:n] >= 0.5) & (values[:n] <= 2.0))
        ratio = values[n:2 * n] / est.motor_inertia_nominal
        assert np.all((ratio >= 0.5 - 1e-12) & (ratio <= 2.0 + 1e-12))
        assert np.array_equal(est.project(values), values)


def test_confidence_gates_the_controllers_model(two_link):
    """The same covariance passes the default gate and not a stricter adapt_confidence."""
    from vsc.control.adaptation import ModelEstimator

    n = two_link.n
    loose = ModelEstimator(two_link, 1e-3, ("payload", "link_inertia"), mass_max=2.0)
    strict = ModelEstimator(two_link, 1e-3, ("payload", "link_inertia"), mass_max=2.0,
                            confidence=0.002)
    sd = np.concatenate([[0.005 * 2.0], np.full(3, 0.01), np.full(n, 0.03)])
    for est in (loose, strict):  # standard errors: 0.5 % of m_max, 3 % of a factor
        est.cov = np.diag(sd ** 2)
        est.values = est.project(np.concatenate([[0.4, 0.12, 0.0, 0.0], np.full(n, 1.1)]))
    assert loose.confident_group("payload") and loose.confident_group("link_inertia")
    assert set(loose.used()) == {"payload", "link_inertia"}
    assert not strict.confident_group("payload") and not strict.confident_group("link_inertia")
    assert strict.used() == {}


def test_projection_in_the_covariance_metric(two_link):
    """The held estimates at the bound, the free ones at the P⁻¹-nearest point (lstsq)."""
    from vsc.control.adaptation import ModelEstimator

    n = two_link.n
    est = ModelEstimator(two_link, 1e-3, ("payload", "link_inertia"), mass_max=2.0)
    rng = np.random.default_rng(11)
    for _ in range(20):
        A = rng.normal(size=(4 + n, 4 + n))
        P = A @ A.T + 0.1 * np.eye(4 + n)
        raw = np.concatenate([[-0.3], rng.normal(0.0, 0.01, 3),  # a negative mass
                              rng.uniform(0.9, 1.1, n)])
        out = est.project_in_metric(raw, P)
        assert np.array_equal(est.project(out), out)  # in the consistent set
        held = np.zeros(4 + n, dtype=bool)
        held[:4] = True
        held[4:] = (out[4:] == est.factor_range[0]) | (out[4:] == est.factor_range[1])
        assert np.array_equal(out[:4], np.zeros(4))  # the payload at the apex
        # independent reference: min |L^T (x - raw)|, P^-1 = L L^T, x_held fixed
        L = np.linalg.cholesky(np.linalg.inv(P))
        fixed = out.copy()
        rhs = -L.T[:, held] @ (fixed[held] - raw[held])
        x_free, *_ = np.linalg.lstsq(L.T[:, ~held], rhs, rcond=None)
        assert np.allclose(out[~held], raw[~held] + x_free, rtol=0.0, atol=1e-10)
    assert np.array_equal(est.project_in_metric(np.array([0.2, 0.01, 0, 0, 1.0, 0.9]),
                                                np.eye(4 + n)),
                          np.array([0.2, 0.01, 0, 0, 1.0, 0.9]))  # inside: unchanged


def test_unloaded_light_arm_estimates_do_not_swing_to_their_bounds():
    """Links ×0.8, no payload, payload + link factors estimated: λ near 0.8 within 0.1 s."""
    from vsc.control.adaptation import ModelEstimator

    nominal, res = _run_state("fig2_digital", 0.1, link_mass=0.8)
    est = ModelEstimator(nominal, 1e-3, ("payload", "link_inertia"), mass_max=5.0)
    logged = _feed_all(est, res)
    assert np.all(np.abs(logged[-1, 4:] - 0.8) < 0.04)  # not at 0.1 or 10
    assert logged[-1, 0] < 0.02  # [kg]: no payload found
    assert np.all(logged[:, 4:] > 0.5) and np.all(logged[:, 4:] < 1.5)
