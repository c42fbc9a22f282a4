"""Mixed arms (issue 19): a different stiffness device on each joint (PerJointStiffness).

Properties, not snapshots: a composite of one shared model is the single-model arm bit for
bit; on a mixed 7-joint Panda the laws linearize exactly (q⁽⁴⁾ and σ̈ from the plant's own
equations, as in test_control); the inverse dynamics' nominal motion satisfies the plant's
equations; the bundled two_link_mixed tracks; the scenario form's errors name the joint.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest
from shared import get_arm
from test_control import plant_output_derivatives

from vsc.control import (
    DynamicFeedbackLinearization,
    FeedforwardController,
    MotorPDController,
    SampledDataController,
    StaticFeedbackLinearization,
    compute_feedforward,
    initial_state,
)
from vsc.exceptions import (
    IncompatibleControllerError,
    ParameterError,
    ScenarioError,
    StiffnessRangeError,
    UnsupportedBackendError,
)
from vsc.model import VariableStiffnessArm, VsaParameters, perturbed_plant
from vsc.references import Sinusoid, Stack
from vsc.scenario import Scenario, bundled_scenarios, load_scenario
from vsc.simulation import simulate
from vsc.stiffness import (
    AntagonisticStiffness,
    ConstantStiffness,
    DirectStiffness,
    PerJointStiffness,
    SecondOrderStiffness,
)

SEEDS = range(3)


def _params(name: str) -> VsaParameters:
    return VsaParameters.from_file(name, get_arm(name).n)


def _device(kind: str, params: VsaParameters, joints) -> object:
    """One joint group's model of ``kind`` with the VSA file's entries of those joints."""
    joints = np.atleast_1d(joints)
    if kind == "direct":
        return DirectStiffness(params.stiffness_min[joints], params.stiffness_max[joints])
    if kind == "constant":
        return ConstantStiffness(params.stiffness_nominal[joints])
    return AntagonisticStiffness(kind, params.motor_inertia[joints],
                                 params.motor_damping[joints])


def mixed_plant(name: str, kinds: list[str]) -> VariableStiffnessArm:
    """The arm ``name`` with ``kinds[i]`` on joint i (one model per joint)."""
    params = _params(name)
    model = PerJointStiffness([(i, _device(kind, params, i)) for i, kind in enumerate(kinds)])
    return VariableStiffnessArm(get_arm(name), model, params)


def random_state(plant: VariableStiffnessArm, rng) -> np.ndarray:
    """A state with every variable joint's stiffness inside its range, σ = k on constant ones."""
    n = plant.n
    model = plant.stiffness
    low, high = model.stiffness_range
    inputs = model.stiffness_inputs(n)
    q = rng.uniform(-1.0, 1.0, n)
    dq = rng.normal(0.0, 1.0, n)
    sigma = np.where(inputs, low + (high - low) * rng.uniform(0.2, 0.8, n), low)
    sigma = np.where(inputs, sigma, model.joint_stiffness(q, q, model.fixed_slot(n)))
    phi = sigma * rng.normal(0.0, 0.01, n)  # deflections of about 0.01 rad
    theta, s = model.solve_slots(q, phi, sigma)
    dtheta = dq + rng.normal(0.0, 0.01, n)
    factor = np.asarray(model.inertia_factor)
    ds = np.where(inputs, rng.normal(0.0, 0.5, n) * np.where(factor == 2.0, 0.02, 1.0), 0.0)
    return np.concatenate([q, dq, theta, dtheta, s, ds])


def references(plant: VariableStiffnessArm):
    """Smooth q_d and σ_d (inside each joint's valid range) for the plant's joints."""
    low, high = plant.stiffness_bounds()
    q_ref = Stack([Sinusoid(amplitude=0.3, frequency=0.4 + 0.1 * i, offset=0.1 * i)
                   for i in range(plant.n)])
    k_ref = Stack([Sinusoid(amplitude=0.1 * (high[i] - low[i]), frequency=0.3,
                            offset=0.5 * (low[i] + high[i])) for i in range(plant.n)])
    return q_ref, k_ref


# ------------------------------------------------------------------ bit for bit
def _all_direct(name: str, form: str) -> VariableStiffnessArm:
    params = _params(name)
    n = params.n
    if form == "single":
        model = DirectStiffness(params.stiffness_min, params.stiffness_max)
    elif form == "one group":
        model = PerJointStiffness([(list(range(n)), DirectStiffness(params.stiffness_min,
                                                                    params.stiffness_max))])
    else:
        model = PerJointStiffness([(i, _device("direct", params, i)) for i in range(n)])
    return VariableStiffnessArm(get_arm(name), model, params)


@pytest.mark.parametrize("form", ["one group", "per joint"])
def test_all_direct_mixed_arm_is_the_single_model_arm_bit_for_bit(form):
    """Dynamic FL from a perturbed start: every logged array equal to the last bit."""
    runs = []
    for which in ("single", form):
        plant = _all_direct("two_link_planar", which)
        q_ref, k_ref = references(plant)
        x0 = initial_state(plant, q_ref, k_ref)
        x0[:plant.n] += [0.02, -0.01]
        controller = DynamicFeedbackLinearization(plant, q_ref, k_ref)
        runs.append(simulate(plant, controller, duration=0.15, x0=x0, dt=1e-3, backend="python"))
    single, mixed = runs
    for name in ("q", "dq", "theta", "dtheta", "k", "dk", "s", "ds", "tau", "tau_k", "u_k",
                 "q_des", "k_des"):
        np.testing.assert_array_equal(getattr(mixed, name), getattr(single, name),
                                      err_msg=name, strict=True)


@pytest.mark.parametrize("seed", SEEDS)
def test_all_direct_panda_terms_and_feedforward_are_bit_for_bit(seed):
    """On the 7-joint Panda: the law's input and the Sec. III feedforward, bit for bit."""
    rng = np.random.default_rng(seed)
    single = _all_direct("panda", "single")
    mixed = _all_direct("panda", "per joint")
    q_ref, k_ref = references(single)
    x = random_state(single, rng)
    v_q, v_k = rng.normal(0.0, 50.0, 7), rng.normal(0.0, 50.0, 7)
    laws = [DynamicFeedbackLinearization(p, q_ref, k_ref) for p in (single, mixed)]
    u = [law.linearizing_input(x, v_q, v_k) for law in laws]
    np.testing.assert_array_equal(u[1], u[0], strict=True)
    assert np.array_equal(mixed.derivative(0.0, x, u[0]), single.derivative(0.0, x, u[0]))
    t = float(rng.uniform(0.0, 2.0))
    qd, kd = q_ref.evaluate(t, 4), k_ref.evaluate(t, 2)
    for a, b in zip(compute_feedforward(mixed, qd, kd), compute_feedforward(single, qd, kd)):
        np.testing.assert_array_equal(a, b, strict=True)


def test_all_direct_scenario_forms_give_the_same_run(tmp_path):
    """[stiffness.joints.*] tables that all say "direct" run fig2 exactly as model = "direct"."""
    fig2 = load_scenario("fig2").with_simulation(duration=0.2)
    data = dict(fig2.data)
    data["stiffness"] = {"joints": {"joint1": {"model": "direct"}, "1": {"model": "direct"}}}
    mixed = Scenario.from_dict(data)
    runs = []
    for scenario in (fig2, mixed):
        plant, controller, x0, options = scenario.build()
        runs.append(simulate(plant, controller, x0=x0, **{**options, "backend": "python"}))
    assert isinstance(mixed.build_plant().stiffness, PerJointStiffness)
    for name in ("q", "theta", "k", "tau", "u_k"):
        np.testing.assert_array_equal(getattr(runs[1], name), getattr(runs[0], name))


# ------------------------------------------------------------------ exact linearization
MIXED_PANDAS = [
    (["direct"] * 4 + ["exponential"] * 3, DynamicFeedbackLinearization),
    (["direct"] * 4 + ["constant"] * 3, DynamicFeedbackLinearization),
    (["exponential", "quadratic", "cubic", "exponential"] + ["constant"] * 3,
     StaticFeedbackLinearization),
]


@pytest.mark.parametrize("kinds,law", MIXED_PANDAS)
def test_mixed_panda_law_linearizes_exactly(kinds, law):
    """q⁽⁴⁾ − v_q and σ̈ − v_k (joints with a stiffness input) ≤ 1e-8 relative; σ̈ = 0 else."""
    plant = mixed_plant("panda", kinds)
    q_ref, k_ref = references(plant)
    controller = law(plant, q_ref, k_ref)
    inputs = plant.stiffness.stiffness_inputs(7)
    rng = np.random.default_rng(11)
    for _ in range(3):
        x = random_state(plant, rng)
        v_q, v_k = rng.normal(0.0, 50.0, 7), rng.normal(0.0, 50.0, 7)
        u = controller.linearizing_input(x, v_q, v_k)
        assert np.all(u[7:][~inputs] == 0.0)
        xdot = plant.derivative(0.0, x, u)
        q4, ddsigma = plant_output_derivatives(plant, x, xdot)
        assert np.max(np.abs(q4 - v_q)) <= 1e-8 * max(1.0, np.max(np.abs(v_q))), (q4, v_q)
        scale_k = max(1.0, np.max(np.abs(v_k)))
        assert np.max(np.abs(ddsigma - v_k)[inputs]) <= 1e-8 * scale_k
        assert np.all(xdot[4 * 7:][np.tile(~inputs, 2)] == 0.0)  # k stays on constant joints


@pytest.mark.parametrize("kinds", [["exponential", "constant"], ["direct", "constant"],
                                   ["constant", "quadratic"]])
def test_inverse_dynamics_per_joint_kind_satisfy_the_plant(kinds):
    """ẋ_d = f(x_d, u_d): the Sec. III nominal state and input, against the plant's field."""
    plant = mixed_plant("two_link_planar", kinds)
    q_ref, k_ref = references(plant)
    fixed = ~plant.stiffness.stiffness_inputs(2)

    def nominal(t):
        return compute_feedforward(plant, q_ref.evaluate(t, 4), k_ref.evaluate(t, 2))

    for t in (0.3, 1.1):
        ff = nominal(t)
        h = 1e-5
        rate = (nominal(t + h).state() - nominal(t - h).state()) / (2 * h)
        xdot = plant.derivative(t, ff.state(), ff.input())
        np.testing.assert_allclose(xdot, rate, rtol=1e-6, atol=1e-6 * np.abs(rate).max())
        sigma = plant.stiffness.joint_stiffness(ff.q, ff.theta, ff.s)
        np.testing.assert_allclose(sigma[~fixed], k_ref.evaluate(t, 0)[0][~fixed], rtol=1e-12)
        k = plant.params.stiffness_nominal[fixed]
        np.testing.assert_allclose(sigma[fixed], k, rtol=1e-12)  # k, not σ_d


def test_mixed_panda_by_joint_names_tracks_under_dynamic_fl():
    """Panda joints 1–4 direct, 5–7 antagonistic (named by URDF joint name): ≤ 1e-8 rad."""
    data = dict(load_scenario("panda").data)
    antagonistic = {"model": "antagonistic", "stiffness_max": 1000.0}
    data["stiffness"] = {"model": "direct",
                         "joints": {f"panda_joint{j}": dict(antagonistic) for j in (5, 6, 7)}}
    plant = Scenario.from_dict(data).build_plant()
    assert plant.stiffness.joint_kinds() == ("direct",) * 4 + ("antagonistic/exponential",) * 3
    low, high = plant.stiffness_bounds()
    ready = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    q_ref = Stack([Sinusoid(amplitude=0.2, frequency=1.0 + 0.1 * i, offset=ready[i])
                   for i in range(7)])
    k_ref = Stack([Sinusoid(amplitude=0.1 * (high[i] - low[i]), frequency=2.0,
                            offset=0.5 * (low[i] + high[i])) for i in range(7)])
    controller = DynamicFeedbackLinearization(plant, q_ref, k_ref)
    run = simulate(plant, controller, duration=0.12, x0=initial_state(plant, q_ref, k_ref), dt=1e-3)
    assert np.max(np.abs(run.q - run.q_des)) <= 1e-8
    assert np.max(np.abs(run.k - run.k_des)) <= 1e-6
    assert np.max(np.abs(run.q[-1] - run.q[0])) > 0.05  # the arm did move


# ------------------------------------------------------------------ the bundled scenario
def test_two_link_mixed_tracks_and_logs_each_joints_own_stiffness():
    """Static FL on the bundled mixed arm: ≤ 1e-8 rad, σ₁ ≤ 1e-6 N m/rad, k₂ = 60 exactly."""
    assert "two_link_mixed" in bundled_scenarios()
    scenario = load_scenario("two_link_mixed").with_simulation(duration=1.0)
    plant, controller, x0, options = scenario.build()
    kinds = plant.stiffness.joint_kinds()
    assert kinds == ("antagonistic/exponential", "constant")
    assert plant.stiffness.inertia_factor.tolist() == [2.0, 1.0]
    results = simulate(plant, controller, x0=x0, **options)
    assert results.meta["backend"] == "compiled"
    assert np.max(np.abs(results.q - results.q_des)) <= 1e-8
    assert np.max(np.abs(results.k[:, 0] - results.k_des[:, 0])) <= 1e-6
    assert np.all(results.k[:, 1] == 60.0) and np.all(np.isnan(results.k_des[:, 1]))
    assert np.all(results.u_k[:, 1] == 0.0) and np.all(results.tau_k[:, 1] == 0.0)
    assert results.meta["stiffness"]["inertia_factor"] == [2.0, 1.0]


@pytest.mark.parametrize("law", [FeedforwardController, MotorPDController])
def test_feedforward_and_motor_pd_on_the_mixed_arm(law):
    """From x_d(0) both follow the references to the integrator's accuracy (u_k₂ = 0)."""
    scenario = load_scenario("two_link_mixed").with_simulation(duration=0.3)
    plant, fl, x0, options = scenario.build()
    controller = law(plant, fl.q_ref, fl.k_ref)
    exact = simulate(plant, controller, x0=x0, **options)
    assert np.max(np.abs(exact.q - exact.q_des)) <= 1e-8
    assert np.max(np.abs(exact.k[:, 0] - exact.k_des[:, 0])) <= 1e-4
    assert np.all(exact.k[:, 1] == 60.0) and np.all(exact.u_k[:, 1] == 0.0)


def _assert_backends_agree(fast, slow, rtol=1e-12):
    """Every logged array of the compiled run equals the Python run's to rtol (NaN alike)."""
    np.testing.assert_array_equal(fast.t, slow.t)
    for name in ("q", "dq", "theta", "dtheta", "k", "dk", "s", "ds", "tau", "tau_k", "u_k",
                 "q_des", "k_des"):
        a, b = getattr(fast, name), getattr(slow, name)
        assert a.shape == b.shape, name
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=name)
        if np.isnan(b).all():
            continue
        scale = max(np.nanmax(np.abs(b)), 1e-300)
        assert np.nanmax(np.abs(a - b)) <= rtol * scale, (name, np.nanmax(np.abs(a - b)))


def _perturbed_start(plant, q_ref, k_ref, rng) -> np.ndarray:
    """x_d(0) with q, q̇ and θ moved (σ of the constant joints stays k: s is untouched)."""
    n = plant.n
    x0 = initial_state(plant, q_ref, k_ref)
    x0[:n] += rng.normal(0.0, 0.005, n)
    x0[n:2 * n] += rng.normal(0.0, 0.01, n)
    x0[2 * n:3 * n] += rng.normal(0.0, 0.0005, n)
    return x0


def test_compiled_backend_runs_the_two_link_mixed_arm_as_python_does():
    """two_link_mixed, static FL from a perturbed start: compiled = Python to 1e-12."""
    scenario = load_scenario("two_link_mixed").with_simulation(duration=0.2)
    plant, controller, x0, options = scenario.build()
    from vsc.simulation.compiled import unsupported_reason

    assert unsupported_reason(plant, controller) is None
    x0 = _perturbed_start(plant, controller.q_ref, controller.k_ref, np.random.default_rng(3))
    options = {**options, "backend": "python"}
    slow = simulate(plant, controller, x0=x0, **options)
    fast = simulate(plant, controller, x0=x0, **{**options, "backend": "compiled"})
    assert fast.meta["backend"] == "compiled"
    assert np.max(np.abs(slow.q - slow.q_des)) > 1e-4  # the start is off the reference
    _assert_backends_agree(fast, slow)
    auto = simulate(plant, controller, x0=x0, **{**options, "backend": "auto"})
    assert auto.meta["backend"] == "compiled"
    np.testing.assert_array_equal(auto.q, fast.q)


def test_a_mixed_arm_with_a_user_model_runs_on_python_and_says_why():
    """A group without a built-in compiled form: "compiled" refuses naming its joints."""
    params = _params("two_link_planar")
    user = SecondOrderStiffness(lambda q, th, k, dk: -10.0 * dk,
                                lambda q, th, k, dk: 1.0 + 0.0 * k, 10.0, 200.0)
    model = PerJointStiffness([(0, user), (1, _device("exponential", params, 1))])
    plant = VariableStiffnessArm(get_arm("two_link_planar"), model, params)
    q_ref, k_ref = references(plant)
    controller = MotorPDController(plant, q_ref, k_ref)
    x0 = initial_state(plant, q_ref, k_ref)
    with pytest.raises(UnsupportedBackendError, match=r"joints \[0\] of a mixed arm"):
        simulate(plant, controller, duration=0.01, x0=x0, backend="compiled")
    meta = simulate(plant, controller, duration=0.01, x0=x0).meta
    assert meta["backend"] == "python" and "joints [0]" in meta["backend_note"]


PANDA_MIXED = ["direct"] * 4 + ["exponential"] * 3


@pytest.mark.parametrize("law", [DynamicFeedbackLinearization, MotorPDController,
                                 FeedforwardController])
def test_compiled_backend_runs_a_mixed_panda_as_python_does(law):
    """Panda, joints 1–4 direct, 5–7 antagonistic exponential, perturbed start: 1e-12."""
    plant = mixed_plant("panda", PANDA_MIXED)
    q_ref, k_ref = references(plant)
    controller = law(plant, q_ref, k_ref)
    from vsc.simulation.compiled import unsupported_reason

    assert unsupported_reason(plant, controller) is None
    x0 = _perturbed_start(plant, q_ref, k_ref, np.random.default_rng(7))
    options = {"duration": 0.1, "dt": 1e-3}
    slow = simulate(plant, controller, x0=x0, backend="python", **options)
    fast = simulate(plant, controller, x0=x0, backend="compiled", **options)
    assert fast.meta["backend"] == "compiled"
    _assert_backends_agree(fast, slow)
    assert simulate(plant, controller, x0=x0, **options).meta["backend"] == "compiled"


def test_compiled_backend_runs_a_mixed_arm_with_a_constant_joint_under_motor_pd():
    """A constant joint beside antagonistic ones (u_k ignored there) under motor PD: 1e-12."""
    plant = mixed_plant("panda", ["exponential"] * 3 + ["constant"] + ["exponential"] * 3)
    q_ref, k_ref = references(plant)
    controller = MotorPDController(plant, q_ref, k_ref)
    x0 = _perturbed_start(plant, q_ref, k_ref, np.random.default_rng(11))
    options = {"duration": 0.05, "dt": 1e-3}
    slow = simulate(plant, controller, x0=x0, backend="python", **options)
    fast = simulate(plant, controller, x0=x0, backend="compiled", **options)
    _assert_backends_agree(fast, slow)
    assert np.all(fast.u_k[:, 3] == 0.0)


# ------------------------------------------------------------------ refusals
def test_static_fl_refuses_direct_joints_naming_them():
    """Static FL on an arm with a direct joint: refused, naming each joint's family."""
    plant = mixed_plant("two_link_planar", ["direct", "exponential"])
    q_ref, k_ref = references(plant)
    with pytest.raises(IncompatibleControllerError,
                       match=r"'joint1': direct \(dynamic linearization\).*Dynamic"):
        StaticFeedbackLinearization(plant, q_ref, k_ref)
    DynamicFeedbackLinearization(plant, q_ref, k_ref)  # the extension on joint 1 alone


def test_dynamic_fl_refuses_an_arm_without_direct_joints():
    """Dynamic FL needs a direct joint to extend: refused, pointing at static FL."""
    plant = mixed_plant("two_link_planar", ["exponential", "constant"])
    q_ref, k_ref = references(plant)
    with pytest.raises(IncompatibleControllerError, match="StaticFeedbackLinearization"):
        DynamicFeedbackLinearization(plant, q_ref, k_ref)


def test_sampled_data_design_takes_a_mixed_arm():
    """The sampled-data designs take mixed arms (tests/test_mixed_digital.py checks them)."""
    plant = mixed_plant("two_link_planar", ["direct", "exponential"])
    q_ref, k_ref = references(plant)
    controller = SampledDataController(plant, q_ref, k_ref, control_period=1e-3)
    assert controller.designed_poles()[1].size == 4  # a stiffness loop on both joints


def test_composite_construction_errors():
    """Groups must cover every joint once, hold one family each, fit their parameters."""
    d = DirectStiffness()
    with pytest.raises(ParameterError, match="missing"):
        PerJointStiffness([(0, d), (2, d)])
    with pytest.raises(ParameterError, match="joint 1 is in groups"):
        PerJointStiffness([([0, 1], d), (1, d)])
    with pytest.raises(ParameterError, match="one device family"):
        PerJointStiffness([(0, PerJointStiffness.of([d]))])
    with pytest.raises(ParameterError, match="2 values"):
        PerJointStiffness([([0, 1], DirectStiffness([1.0, 2.0, 3.0], [5.0, 6.0, 7.0]))])


def test_slot_error_names_the_joint_of_the_arm():
    """An unreachable (φ, σ) in a group reports the joint's index in the arm, not the group's."""
    plant = mixed_plant("two_link_planar", ["constant", "exponential"])
    with pytest.raises(StiffnessRangeError) as info:
        plant.stiffness.solve_slots(np.zeros(2), np.array([0.0, 100.0]),  # σ < c|φ|
                                    np.array([plant.params.stiffness_nominal[0], 50.0]))
    assert info.value.joint == 1


def test_perturbed_mixed_plant_scales_each_group():
    """[plant] factors reach each joint's model: the antagonistic actuators' B, the maps' c."""
    plant = mixed_plant("two_link_planar", ["exponential", "constant"])
    other = perturbed_plant(plant, motor_inertia=[0.9, 0.8], stiffness=[1.1, 1.2])
    ant, const = (model for _, model in other.stiffness.groups)
    np.testing.assert_allclose(ant.motor_inertia, 0.9 * plant.params.motor_inertia[0])
    np.testing.assert_allclose(other.stiffness.map_scale, [1.1, 1.2])
    k = plant.params.stiffness_nominal[1]
    np.testing.assert_allclose(const.stiffness_range[0], k * 1.2 * (1 - 1e-9))
    # the nominal law drives the perturbed plant (same structure), not a reordered one
    q_ref, k_ref = references(plant)
    law = StaticFeedbackLinearization(plant, q_ref, k_ref)
    x0 = initial_state(plant, q_ref, k_ref)
    nominal = perturbed_plant(plant, motor_inertia=[0.9, 0.8])
    assert simulate(nominal, law, duration=0.01, x0=x0).meta["backend"] == "compiled"
    swapped = mixed_plant("two_link_planar", ["constant", "exponential"])
    with pytest.raises(ParameterError, match="stiffness model"):
        simulate(swapped, law, duration=0.01, x0=initial_state(swapped, *references(swapped)))


# ------------------------------------------------------------------ scenario form
BASE = """\
name = "mixed"

[robot]
source = "two_link_planar"

{stiffness}

[controller]
type = "static_fl"

[references]
q = {{ type = "sine", amplitude = 0.2, frequency = 0.5, n = 2 }}
{k}
[simulation]
duration = 0.05
"""
K_REF = 'k = { type = "constant", value = 80.0, n = 2 }\n'


def write(tmp_path: Path, stiffness: str, k: str = K_REF) -> Path:
    path = tmp_path / "mixed.toml"
    path.write_text(BASE.format(stiffness=textwrap.dedent(stiffness), k=k), encoding="utf-8")
    return path


def test_default_model_and_index_keys(tmp_path):
    """Top-level keys are the model of the joints not listed; a table may name an index."""
    path = write(tmp_path, """\
        [stiffness]
        model = "antagonistic"
        [stiffness.joints.1]
        model = "constant"
        k = 70.0
        """)
    plant = load_scenario(path).build_plant()
    assert plant.stiffness.joint_kinds() == ("antagonistic/exponential", "constant")
    assert plant.stiffness.fixed_slot(2)[1] == 70.0


@pytest.mark.parametrize("stiffness,key,message", [
    ("[stiffness.joints.elbow]\nmodel = 'constant'\n[stiffness.joints.joint1]\n"
     "model = 'antagonistic'\n", "stiffness.joints.elbow",
     r"no joint 'elbow'.*\['joint1', 'joint2'\]"),
    ("[stiffness.joints.joint1]\nmodel = 'antagonistic'\n", "stiffness.joints",
     r"joints \['joint2'\] have no stiffness model"),
    ("[stiffness.joints.joint1]\nmodel = 'antagonistic'\n[stiffness.joints.0]\n"
     "model = 'antagonistic'\n[stiffness.joints.joint2]\nmodel = 'constant'\n",
     "stiffness.joints.0", "joint 'joint1' has two tables"),
])
def test_build_errors_name_the_joint(tmp_path, stiffness, key, message):
    """Unknown, doubly listed or uncovered joints: errors at their table, listing the joints."""
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(write(tmp_path, stiffness)).build()
    assert info.value.key == key


@pytest.mark.parametrize("stiffness,key,message", [
    ("[stiffness.joints.joint2]\nk = 50.0\n", "stiffness.joints.joint2", "missing key 'model'"),
    ("[stiffness.joints.joint2]\nmodel = 'rigid'\nk = 5.0\n", "stiffness.joints.joint2.k",
     r"unknown key 'k': valid keys in \[stiffness.joints.joint2\] are \['model'\]"),
    ("[stiffness.joints.joint2]\nmodel = 'constant'\nkk = 50.0\n",
     "stiffness.joints.joint2.kk", r"unknown key 'kk': did you mean 'k'"),
    ("[stiffness.joints.joint2]\nmodel = 'constant'\nk = -5.0\n",
     "stiffness.joints.joint2.k", "must be > 0"),
    ("[stiffness]\ntransmission = 'cubic'\n[stiffness.joints.joint2]\nmodel = 'constant'\n",
     "stiffness", "give its 'model'"),
])
def test_load_errors_name_the_joint_table(tmp_path, stiffness, key, message):
    """Errors inside a joint's table (or the default's) name that table's key."""
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(write(tmp_path, stiffness))
    assert info.value.key == key


def test_equilibrium_start_takes_each_constant_joints_own_k(tmp_path):
    """[initial] from_reference = false without k: σ₀ is the nominal, k on constant joints."""
    path = write(tmp_path, """\
        [stiffness.joints.joint1]
        model = "antagonistic"
        [stiffness.joints.joint2]
        model = "constant"
        k = 70.0
        """)
    text = path.read_text(encoding="utf-8")
    path.write_text(text + "\n[initial]\nfrom_reference = false\nq = [0.1, -0.2]\n",
                    encoding="utf-8")
    plant, _, x0, _ = load_scenario(path).build()
    sigma = plant.stiffness.joint_stiffness(x0[:2], x0[4:6], x0[8:10])
    np.testing.assert_allclose(sigma, [plant.params.stiffness_nominal[0], 70.0], rtol=1e-12)


def test_stiffness_reference_rules_of_the_per_joint_form(tmp_path):
    """references.k: required if some joint has a stiffness input, refused if none has."""
    both_constant = ("[stiffness.joints.joint1]\nmodel = 'constant'\n"
                     "[stiffness.joints.joint2]\nmodel = 'constant'\n")
    with pytest.raises(ScenarioError, match="no stiffness reference"):
        load_scenario(write(tmp_path, both_constant))
    load_scenario(write(tmp_path, both_constant, k=""))
    one_variable = both_constant.replace("model = 'constant'", "model = 'antagonistic'", 1)
    with pytest.raises(ScenarioError, match="missing key 'k'"):
        load_scenario(write(tmp_path, one_variable, k=""))
