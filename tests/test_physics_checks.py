"""What the physics allows, checked during a run (issue 8 §3), on both backends.

- A logged state whose joint stiffness leaves the plant's range ends the run with
  StiffnessRangeError carrying the time, the joint and the state.
- A feedback-linearizing law that reaches or steps across its singular set (k through 0 on
  a linear spring, s through −a2/(2 a1) on the cubic antagonistic joint) ends the run with
  SingularDecouplingError (time, state, joints), not a NonFiniteError about u or d3q.
- The sign rule behind it (det·sign(γ) > 0) holds on the valid set of every built-in model,
  and a reference that touches a bound exactly does not trip the range check.
"""

import dataclasses

import numpy as np
import pytest

import vsc
from vsc.control import DynamicFeedbackLinearization, StaticFeedbackLinearization, initial_state
from vsc.control.linearization import Linearizer
from vsc.exceptions import SingularDecouplingError, StiffnessRangeError
from vsc.model import VariableStiffnessArm, VsaParameters
from vsc.references import Constant, Polynomial, Sinusoid, Stack
from vsc.simulation import simulate
from vsc.simulation.simulate import stiffness_range_error
from vsc.stiffness import AntagonisticStiffness, DirectStiffness, PreloadMechanism

BACKENDS = ["python", "compiled"]
Q_REF = Sinusoid(amplitude=[0.1, 0.15], frequency=[0.3, 0.5], phase=[0.1, 0.5],
                 offset=[0.0, 0.1])


def arm_and_params():
    return vsc.load_arm("two_link_planar"), VsaParameters.from_file("two_link_planar", 2)


def direct_plant(low):
    arm, params = arm_and_params()
    params = dataclasses.replace(params, stiffness_min=np.full(2, low), stiffness_nominal=None)
    return VariableStiffnessArm(arm, DirectStiffness(low, 400.0), params)


def kicked_run(low, k0, dk0, mode, backend):
    """Dynamic FL holding k_d = k0 from k = k0 with k̇ = dk0 on joint 1 (the k loop dips)."""
    plant = direct_plant(low)
    k_ref = Stack([Constant(k0), Constant(60.0)])
    controller = DynamicFeedbackLinearization(plant, Q_REF, k_ref)
    x0 = initial_state(plant, Q_REF, k_ref)
    x0[5 * plant.n] = dk0
    kwargs = dict(dt=1e-3) if mode == "continuous" else dict(mode="sampled", dt=2.5e-4)
    return simulate(plant, controller, duration=0.1, x0=x0, backend=backend, **kwargs)


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_state_leaving_the_range_raises_with_time_and_state(mode):
    """σ below 13.2 N m/rad mid-run: StiffnessRangeError, same time on both backends."""
    found = []
    for backend in BACKENDS:
        with pytest.raises(StiffnessRangeError, match="joint1.*must be in") as info:
            kicked_run(13.2, 20.0, -300.0, mode, backend)
        exc = info.value
        assert exc.joint == "joint1" and exc.value < exc.low == 13.2
        assert 0.0 < exc.time < 0.1
        assert exc.x.shape == (12,) and exc.x[8] == pytest.approx(exc.value, rel=1e-12)
        found.append((exc.time, exc.value))
    assert found[0][0] == found[1][0]
    assert found[0][1] == pytest.approx(found[1][1], rel=1e-9)


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_stiffness_through_zero_is_singular_decoupling(mode):
    """The stiffness driven through 0 (direct model): SingularDecouplingError, both backends."""
    times = []
    for backend in BACKENDS:
        with pytest.raises(SingularDecouplingError, match="wrong sign") as info:
            kicked_run(1e-9, 1.0, -100.0, mode, backend)
        exc = info.value
        assert exc.joints == (0,)
        assert exc.x.shape == (12,) and np.all(np.isfinite(exc.x))
        times.append(exc.time)
    assert 0.0 < times[0] == times[1] < 0.1


def test_cubic_singular_set_is_singular_decoupling():
    """σ_d → a3 on the cubic joint (s → 0, f′ → 0): SingularDecouplingError on both backends."""
    arm, params = arm_and_params()
    stiffness = AntagonisticStiffness("cubic", params.motor_inertia, params.motor_damping,
                                      stiffness_min=13.2)
    params = dataclasses.replace(params, stiffness_min=np.full(2, 13.2), stiffness_nominal=None)
    plant = VariableStiffnessArm(arm, stiffness, params)
    k_ref = Stack([Polynomial(30.0, 13.2, 0.0, 0.2, smoothness=2), Constant(60.0)])
    controller = StaticFeedbackLinearization(plant, Q_REF, k_ref)
    x0 = initial_state(plant, Q_REF, k_ref)
    times = []
    for backend in BACKENDS:
        with pytest.raises(SingularDecouplingError) as info:
            simulate(plant, controller, duration=0.25, x0=x0, dt=1e-4, backend=backend)
        assert info.value.joints == (0,)
        assert info.value.x[4] <= 0.0  # s reached or crossed the singular point 0
        times.append(info.value.time)
    assert times[0] == pytest.approx(times[1], abs=1e-9)
    assert 0.15 < times[0] <= 0.25


@pytest.mark.parametrize("backend", BACKENDS)
def test_reference_on_the_bound_does_not_trip(backend):
    """k_d exactly at the range's lower end, tracked exactly: no error (RANGE_SLACK)."""
    plant = direct_plant(13.2)
    k_ref = Stack([Constant(13.2), Sinusoid(amplitude=10.0, frequency=0.5, offset=60.0)])
    controller = DynamicFeedbackLinearization(plant, Q_REF, k_ref)
    x0 = initial_state(plant, Q_REF, k_ref)
    res = simulate(plant, controller, duration=0.2, x0=x0, dt=1e-3, backend=backend)
    assert np.abs(res.k[:, 0] - 13.2).max() < 1e-9


def test_range_error_names_the_first_violation():
    """stiffness_range_error: None inside the range, else the earliest row, then lowest joint."""
    plant = direct_plant(13.2)
    bounds = plant.stiffness_bounds()
    t = np.array([0.0, 0.1, 0.2])
    x = np.arange(36.0).reshape(3, 12)
    inside = np.array([[20.0, 30.0], [20.0, 400.0], [13.2, 50.0]])
    assert stiffness_range_error(plant, bounds, t, inside, x) is None
    sigma = np.array([[20.0, 30.0], [20.0, 401.0], [1.0, 50.0]])
    exc = stiffness_range_error(plant, bounds, t, sigma, x)
    assert isinstance(exc, StiffnessRangeError)
    assert (exc.joint, exc.value, exc.time) == ("joint2", 401.0, 0.1)
    np.testing.assert_array_equal(exc.x, x[1])
    exc = stiffness_range_error(plant, bounds, t, np.array([[np.nan, 30.0]] * 3), x)
    assert exc.joint == "joint1" and exc.time == 0.0


def _models(params):
    yield DirectStiffness(params.stiffness_min, params.stiffness_max)
    yield PreloadMechanism(stiffness_min=params.stiffness_min,
                           stiffness_max=params.stiffness_max)
    for name in ("exponential", "quadratic", "cubic"):
        yield AntagonisticStiffness(name, params.motor_inertia, params.motor_damping)


@pytest.mark.parametrize("index", range(5))
def test_determinant_has_the_sign_of_gamma_on_the_valid_set(index):
    """det·sign(γ) > 0 at random valid states of every built-in model (the singular rule)."""
    arm, params = arm_and_params()
    model = list(_models(params))[index]
    plant = VariableStiffnessArm(arm, model, params)
    lin = Linearizer(plant)
    low, high = plant.stiffness_bounds()
    rng = np.random.default_rng(index)
    for _ in range(50):
        q = rng.uniform(-1.0, 1.0, 2)
        sigma = low + (high - low) * rng.uniform(0.0, 1.0, 2)
        phi = sigma * rng.uniform(-0.05, 0.05, 2)
        theta, s = model.solve_slots(q, phi, sigma)
        x = np.concatenate([q, rng.normal(0, 0.5, 2), theta, rng.normal(0, 0.5, 2), s,
                            rng.normal(0, 0.02, 2)])
        terms = lin.terms(x)
        assert np.all(terms.det * np.sign(terms.gamma) > 0.0)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_blow_up_mid_run_is_divergence_with_time_and_state():
    """A closed loop that blows up mid-run ends in SimulationDivergedError on both backends.

    fig2's law on springs 10 % softer than its model diverges within 0.05 s; the input or an
    intermediate of the law overflows while the state is still finite. Both backends stop
    at the same time with that (finite) state, not with a NonFiniteError about u or d3q.
    """
    from vsc.exceptions import SimulationDivergedError
    from vsc.scenario import load_scenario
    from vsc.simulation import simulate

    times = []
    for backend in ("compiled", "python"):
        scenario = load_scenario("fig2").with_plant(stiffness=0.9).with_simulation(
            duration=0.1)
        plant, controller, x0, options = scenario.build()
        with pytest.raises(SimulationDivergedError, match="non-finite .*at this finite state"
                           ) as info:
            simulate(plant, controller, x0=x0, backend=backend, **options)
        assert np.all(np.isfinite(info.value.x)) and 0.0 < info.value.time < 0.1
        times.append(info.value.time)
    assert times[0] == pytest.approx(times[1], abs=1e-12)
