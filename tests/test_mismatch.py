"""Model error: a simulated plant whose parameters differ from the controller's model.

:func:`vsc.model.perturbed_plant` builds the true arm; both backends integrate it while the
controller keeps its nominal model (``controller.plant``). Checked here: the perturbed mass
matrix against one assembled by hand from Jacobians and 6×6 spatial inertias, the scaled
VSA and stiffness parameters, bit-identical results without perturbation, the compiled
vector field and trajectories against the Python backend under mismatch, the metadata of
both models, the structural checks and the scenario's ``[plant]`` table.
"""

import numpy as np
import pinocchio as pin
import pytest
from shared import get_arm

import vsc
from vsc.control import (
    DynamicFeedbackLinearization,
    FeedforwardController,
    MotorPDController,
    StaticFeedbackLinearization,
    initial_state,
)
from vsc.exceptions import ParameterError, ScenarioError
from vsc.model import VariableStiffnessArm, VsaParameters, perturbed_plant
from vsc.references import Sinusoid
from vsc.scenario import Scenario, load_scenario
from vsc.simulation import simulate
from vsc.simulation.compiled import build_setup, compiled_closed_loop
from vsc.simulation.results import Results
from vsc.stiffness import (
    AntagonisticStiffness,
    ConstantStiffness,
    DirectStiffness,
    PreloadMechanism,
)
from vsc.stiffness.registry import kind_of


def make_plant(arm_name="two_link_planar", model="direct"):
    arm = get_arm(arm_name)
    params = VsaParameters.from_file(arm_name, arm.n)
    if model == "direct":
        stiffness = DirectStiffness(params.stiffness_min, params.stiffness_max)
    elif model == "constant":
        stiffness = ConstantStiffness(params.stiffness_nominal)
    elif model == "preload":
        stiffness = PreloadMechanism(stiffness_min=params.stiffness_min,
                                     stiffness_max=params.stiffness_max)
    else:
        stiffness = AntagonisticStiffness(model.split("_")[1], params.motor_inertia,
                                          params.motor_damping)
    return VariableStiffnessArm(arm, stiffness, params)


def make_controller(plant, kind):
    n = plant.n
    low, high = plant.stiffness_bounds()
    q_ref = Sinusoid(amplitude=np.linspace(0.05, 0.15, n), frequency=np.linspace(0.3, 0.7, n),
                     phase=np.linspace(0.1, 1.0, n), offset=np.linspace(-0.1, 0.1, n))
    k_ref = Sinusoid(amplitude=0.1 * (high - low), frequency=0.4, offset=0.5 * (low + high))
    constant = isinstance(plant.stiffness, ConstantStiffness)
    k_ref = None if constant else k_ref
    if kind == "fl":
        if isinstance(plant.stiffness, DirectStiffness):
            return DynamicFeedbackLinearization(plant, q_ref, k_ref)
        return StaticFeedbackLinearization(plant, q_ref, k_ref)
    if kind == "feedforward":
        return FeedforwardController(plant, q_ref, k_ref)
    return MotorPDController(plant, q_ref, k_ref)


def skew(c):
    return np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])


def spatial_inertia(mass, com, rotational):
    """The 6×6 [linear; angular] spatial inertia about the frame origin, from its parts."""
    cx = skew(com)
    return np.block([[mass * np.eye(3), -mass * cx],
                     [mass * cx, rotational - mass * cx @ cx]])


def mass_matrix_by_hand(model, bodies, q):
    """M(q) = Σ Jᵢᵀ Gᵢ Jᵢ + diag(armature), Jᵢ the local joint Jacobians of ``model``."""
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    M = np.diag(np.asarray(model.armature, dtype=float))
    for i, G in enumerate(bodies, start=1):
        J = pin.getJointJacobian(model, data, i, pin.ReferenceFrame.LOCAL)
        M += J.T @ G @ J
    return M


# ---------------------------------------------------------------------- the perturbed arm
@pytest.mark.parametrize("arm_name", ["two_link_planar", "panda"])
def test_perturbed_mass_matrix_equals_hand_scaled_reference(arm_name):
    """M(q) of the perturbed arm equals Σ JᵀGJ with G built by hand from the scaled parts."""
    plant = make_plant(arm_name)
    n = plant.n
    rng = np.random.default_rng(3)
    mass = rng.uniform(0.8, 1.2, n)
    inertia = rng.uniform(0.8, 1.2, n)
    shift = rng.normal(0.0, 0.01, (n, 3))
    where = np.array([0.02, -0.01, 0.05])
    true = perturbed_plant(plant, link_mass=mass.tolist(), link_inertia=inertia.tolist(),
                           com_shift=shift.tolist(), payload=0.7, payload_position=where)
    bodies = []
    for i in range(n):
        body = plant.model.inertias[i + 1]
        c = np.array(body.lever) + shift[i]
        G = spatial_inertia(body.mass * mass[i], c, np.array(body.inertia) * mass[i]
                            * inertia[i])
        if i == n - 1:
            G = G + spatial_inertia(0.7, where, np.zeros((3, 3)))
        bodies.append(G)
    for _ in range(3):
        q = rng.uniform(-1.0, 1.0, n)
        want = mass_matrix_by_hand(plant.model, bodies, q)
        got = pin.crba(true.model, true.model.createData(), q)
        got = np.triu(got) + np.triu(got, 1).T
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
        np.testing.assert_allclose(true.dynamics.mass_matrix(q), want, rtol=1e-12,
                                   atol=1e-12 * np.abs(want).max())
    # the nominal arm is untouched
    q = rng.uniform(-1.0, 1.0, n)
    nominal = [spatial_inertia(b.mass, np.array(b.lever), np.array(b.inertia))
               for b in list(plant.model.inertias)[1:]]
    np.testing.assert_allclose(plant.dynamics.mass_matrix(q),
                               mass_matrix_by_hand(plant.model, nominal, q), rtol=1e-12,
                               atol=1e-12)


def test_uniform_link_mass_scales_the_rigid_mass_matrix():
    """link_mass = λ for every link gives M'(q) = λ (M(q) − A) + A (A the armature)."""
    plant = make_plant("panda")
    true = perturbed_plant(plant, link_mass=0.9)
    A = np.diag(np.asarray(plant.model.armature, dtype=float))
    rng = np.random.default_rng(4)
    for _ in range(3):
        q = rng.uniform(-1.0, 1.0, plant.n)
        M = plant.dynamics.mass_matrix(q)
        np.testing.assert_allclose(true.dynamics.mass_matrix(q), 0.9 * (M - A) + A,
                                   rtol=1e-12, atol=1e-14)


def test_perturbed_parameters_are_scaled():
    """B, D_m, D_l are scaled per joint; the range and the nominal plant are unchanged."""
    plant = make_plant("two_link_planar", "antagonistic_exponential")
    true = perturbed_plant(plant, motor_inertia=[0.9, 1.1], motor_damping=0.5,
                           link_damping=2.0)
    p, t = plant.params, true.params
    np.testing.assert_array_equal(t.motor_inertia, p.motor_inertia * [0.9, 1.1])
    np.testing.assert_array_equal(t.motor_damping, p.motor_damping * 0.5)
    np.testing.assert_array_equal(t.link_damping, p.link_damping * 2.0)
    np.testing.assert_array_equal(t.stiffness_min, p.stiffness_min)
    np.testing.assert_array_equal(t.stiffness_max, p.stiffness_max)
    # the antagonistic model carries B and D_m itself: γ = 1/B follows the true B
    x = np.concatenate([np.zeros(4), [0.01, -0.02], np.zeros(2), [0.3, 0.4], [0.1, 0.2]])
    n = plant.n
    _, gamma = true.stiffness.dynamics(x[:n], x[2 * n:3 * n], x[4 * n:5 * n], x[5 * n:])
    np.testing.assert_allclose(gamma, 1.0 / (p.motor_inertia * [0.9, 1.1]), rtol=1e-15)
    assert plant.stiffness.motor_inertia[0] == p.motor_inertia[0]
    assert plant.perturbation is None
    assert true.perturbation["motor_inertia"] == [0.9, 1.1]
    assert true.model is not plant.model


@pytest.mark.parametrize("key,value,match", [
    ("link_mass", 0.0, "link_mass"),
    ("link_mass", -1.0, "link_mass"),
    ("link_inertia", [1.0, 1.0, 1.0], "2 numbers"),
    ("motor_inertia", float("nan"), "motor_inertia"),
    ("motor_damping", -0.1, ">= 0"),
    ("link_damping", "abc", "link_damping"),
    ("payload", -1.0, "payload"),
    ("payload", [1.0], "payload"),
    ("com_shift", 0.1, "3-vector"),
    ("com_shift", [[0.0, 0.0]], "3-vector"),
    ("payload_position", [0.0, 1.0], "payload_position"),
    ("motor_inertia", True, "motor_inertia"),
    ("stiffness", 0.0, "stiffness"),
    ("stiffness", -1.1, "stiffness"),
    ("stiffness", float("nan"), "stiffness"),
    ("stiffness", float("inf"), "stiffness"),
    ("stiffness", "stiff", "stiffness"),
    ("stiffness", [1.0, 1.0, 1.0], "2 numbers"),
])
def test_perturbed_plant_refuses_bad_values(key, value, match):
    """Every invalid factor, mass or displacement is a ParameterError naming it."""
    plant = make_plant()
    with pytest.raises(ParameterError, match=match):
        perturbed_plant(plant, **{key: value})


def test_perturbed_plant_refuses_other_objects():
    """Only a VariableStiffnessArm can be perturbed."""
    with pytest.raises(ParameterError, match="VariableStiffnessArm"):
        perturbed_plant(get_arm("two_link_planar"), motor_inertia=0.9)


# ---------------------------------------------------------------------- simulation
def fig2_parts(duration=0.2):
    scenario = load_scenario("fig2").with_simulation(duration=duration)
    return scenario.build()


def test_unperturbed_copy_gives_bit_identical_results():
    """A perturbed_plant with every factor 1 runs exactly as the nominal plant (both backends)."""
    plant, controller, x0, options = fig2_parts()
    same = perturbed_plant(plant, stiffness=[1.0, 1.0])
    assert build_setup(same, controller).same_model
    assert same.stiffness.map_scale.tolist() == [1.0]
    assert same.stiffness.compiled_params(2).scale.tolist() == [1.0, 1.0]
    for backend in ("compiled", "python"):
        a = simulate(plant, controller, x0=x0, backend=backend, **options)
        b = simulate(same, controller, x0=x0, backend=backend, **options)
        for name in ("q", "dq", "theta", "dtheta", "k", "tau", "u_k"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("model,kind,stiffness", [
    ("direct", "fl", 1.0), ("direct", "motor_pd", 1.0),
    ("antagonistic_exponential", "fl", 1.0), ("antagonistic_cubic", "feedforward", 1.0),
    ("constant", "fl", 1.0),
    # a scaled stiffness map (f, f′, f″ times c), alone and with the other factors
    ("direct", "fl", [1.1, 0.9]), ("preload", "fl", 0.9), ("constant", "fl", 1.1),
    ("antagonistic_exponential", "fl", [0.9, 1.1]),
    ("antagonistic_quadratic", "fl", 1.1), ("antagonistic_cubic", "feedforward", 0.9)])
def test_mismatched_field_matches_python(model, kind, stiffness):
    """F(t, x) of the compiled loop under model error equals true.derivative(t, x, κ(t, x))."""
    plant = make_plant("two_link_planar", model)
    controller = make_controller(plant, kind)
    true = perturbed_plant(plant, link_mass=[1.1, 0.9], link_inertia=1.05,
                           motor_inertia=[0.9, 1.1], motor_damping=1.3, link_damping=0.7,
                           payload=0.2, stiffness=stiffness)
    assert not build_setup(true, controller).same_model
    field = compiled_closed_loop(true, controller)
    rng = np.random.default_rng(8)
    n = plant.n
    for _ in range(3):
        t = float(rng.uniform(0.0, 2.0))
        x = initial_state(plant, controller.q_ref, controller.k_ref, t)
        x = x + rng.normal(0.0, 1e-3, x.size) * (np.arange(x.size) < 4 * n)
        u = controller(t, x)
        want = true.derivative(t, x, u)
        got = field(t, x)
        nominal = plant.derivative(t, x, u)
        beta, _ = true.stiffness.dynamics(x[:n], x[2 * n:3 * n], x[4 * n:5 * n], x[5 * n:])
        for i in range(6):
            block = slice(i * n, (i + 1) * n)
            scale = max(np.abs(want[block]).max(), 1e-300)
            if i == 5:  # s̈ = β + γ u_k: the terms cancel to a small sum (antagonistic)
                scale = max(scale, np.abs(beta).max())
            assert np.abs(got[block] - want[block]).max() <= 1e-11 * scale, i
        assert np.abs(nominal - want).max() > 1e-6  # the mismatch is seen


@pytest.mark.parametrize("mode,stiffness", [("continuous", 1.0), ("sampled", 1.0),
                                            ("continuous", [1.05, 1.02]), ("sampled", 0.98)])
def test_mismatched_trajectory_matches_python(mode, stiffness):
    """0.2 s of fig2 on a perturbed plant: both backends agree to 1e-10 (as for nominal runs)."""
    plant, controller, x0, options = fig2_parts()
    true = perturbed_plant(plant, motor_inertia=0.98, link_mass=1.05, stiffness=stiffness)
    x0 = initial_state(true, controller.q_ref, controller.k_ref)
    if mode == "sampled":
        options.update(mode="sampled", control_period=1e-3, dt=2.5e-4, sample_period=1e-3)
    fast = simulate(true, controller, x0=x0, backend="compiled", **options)
    slow = simulate(true, controller, x0=x0, backend="python", **options)
    for name in ("q", "dq", "theta", "dtheta", "k", "dk", "s", "ds", "tau", "tau_k", "u_k"):
        a, b = getattr(fast, name), getattr(slow, name)
        scale = max(np.abs(b).max(), 1e-300)
        assert np.abs(a - b).max() <= 1e-10 * scale, name
    nominal = simulate(plant, controller, x0=x0, backend="compiled", **options)
    assert np.abs(fast.q - nominal.q).max() > 1e-6  # the plant really differs


def test_meta_records_both_models(tmp_path):
    """meta["plant"] is the simulated model, meta["controller_model"] the controller's."""
    plant, controller, x0, options = fig2_parts(0.01)
    true = perturbed_plant(plant, motor_inertia=0.9, link_mass=1.1)
    res = simulate(true, controller, x0=x0, **options)
    res.save(tmp_path / "r.npz")
    meta = Results.load(tmp_path / "r.npz").meta
    assert meta["plant"]["perturbation"]["motor_inertia"] == [0.9, 0.9]
    assert meta["plant"]["perturbation"]["link_mass"] == [1.1, 1.1]
    assert meta["controller_model"]["perturbation"] is None
    np.testing.assert_allclose(meta["plant"]["params"]["motor_inertia"],
                               0.9 * np.asarray(plant.params.motor_inertia), rtol=1e-15)
    np.testing.assert_allclose(meta["controller_model"]["params"]["motor_inertia"],
                               plant.params.motor_inertia, rtol=1e-15)
    masses = [b.mass for b in list(plant.model.inertias)[1:]]
    np.testing.assert_allclose(meta["plant"]["link_mass"], 1.1 * np.asarray(masses))
    np.testing.assert_allclose(meta["controller_model"]["link_mass"], masses)
    np.testing.assert_allclose(meta["vsa"]["motor_inertia"], meta["plant"]["params"][
        "motor_inertia"])  # the old key still describes the simulated arm


@pytest.mark.parametrize("backend", ["compiled", "python"])
def test_structurally_different_model_is_refused(backend):
    """A controller whose model has another stiffness model is a ParameterError naming both."""
    plant = make_plant("two_link_planar", "antagonistic_exponential")
    other = make_plant("two_link_planar", "antagonistic_cubic")
    controller = make_controller(other, "fl")
    x0 = initial_state(plant, controller.q_ref, controller.k_ref)
    with pytest.raises(ParameterError, match="CubicTransmission.*ExponentialTransmission"):
        simulate(plant, controller, duration=0.01, x0=x0, dt=1e-3, backend=backend)


# ---------------------------------------------------------------------- scenarios
def test_scenario_plant_table_builds_the_true_arm():
    """[plant] perturbs the simulated arm; the controller keeps the nominal model."""
    data = load_scenario("fig2").data
    data["plant"] = {"motor_inertia": 0.9, "link_mass": [1.1, 1.0]}
    scenario = Scenario.from_dict(data)
    plant, controller, x0, _ = scenario.build()
    nominal = controller.plant
    assert plant is not nominal and nominal.perturbation is None
    np.testing.assert_allclose(plant.params.motor_inertia, 0.9 * nominal.params.motor_inertia)
    assert plant.model.inertias[1].mass == pytest.approx(1.1 * nominal.model.inertias[1].mass)
    assert plant.model.inertias[2].mass == nominal.model.inertias[2].mass
    # x0 is x_d(0) of the simulated arm
    np.testing.assert_array_equal(x0, initial_state(plant, controller.q_ref,
                                                    controller.k_ref))
    again = load_scenario("fig2").with_plant(motor_inertia=0.9, link_mass=[1.1, 1.0])
    assert again.plant == scenario.plant
    assert load_scenario("fig2").with_plant().plant == {}


@pytest.mark.parametrize("table,match", [
    ({"motor_inertai": 0.9}, "did you mean 'motor_inertia'"),
    ({"link_mass": -1.0}, "link_mass"),
    ({"payload": "heavy"}, "payload"),
    ({"com_shift": 0.2}, "com_shift"),
    ({"link_mass": [1.0, 1.0, 1.0]}, "plant.link_mass"),
    ({"stiffness": 0.0}, "plant.stiffness"),
    ({"stiffness": -1.0}, "plant.stiffness"),
    ({"stiffness": "soft"}, "plant.stiffness"),
    ({"stiffness": [1.1, 1.0, 0.9]}, "plant.stiffness"),
    ({"stifness": 1.1}, "did you mean 'stiffness'"),
])
def test_scenario_plant_table_errors(table, match):
    """Unknown keys and bad values in [plant] are ScenarioErrors with the key."""
    data = load_scenario("fig2").data
    data["plant"] = table
    with pytest.raises(ScenarioError, match=match):
        Scenario.from_dict(data).build()


def test_results_without_model_meta_still_load(tmp_path):
    """A results file written before meta had "plant"/"controller_model" loads unchanged."""
    plant, controller, x0, options = fig2_parts(0.01)
    res = simulate(plant, controller, x0=x0, **options)
    del res.meta["plant"], res.meta["controller_model"]
    res.save(tmp_path / "old.npz")
    back = Results.load(tmp_path / "old.npz")
    assert "plant" not in back.meta and back.meta["vsa"] == res.meta["vsa"]
    np.testing.assert_array_equal(back.q, res.q)


# ---------------------------------------------------------------------- stiffness map scale
_SCALED_MODELS = {
    "direct": lambda: DirectStiffness(13.2, 400.0),
    "constant": lambda: ConstantStiffness([80.0, 120.0, 150.0]),
    "preload": lambda: PreloadMechanism(stiffness_min=13.2, stiffness_max=400.0),
    "exponential": lambda: AntagonisticStiffness("exponential", 0.01, 0.1),
    "quadratic": lambda: AntagonisticStiffness("quadratic", 0.01, 0.1),
    "cubic": lambda: AntagonisticStiffness("cubic", 0.01, 0.1),
}


def _random_slots(name, model, rng, n):
    q = rng.uniform(-1.0, 1.0, n)
    theta = q - rng.uniform(-0.05, 0.05, n)
    if name == "constant":
        return q, theta, np.broadcast_to(model.k, (n,)).copy()
    if name in ("direct", "preload"):
        return q, theta, rng.uniform(20.0, 300.0, n)
    return q, theta, rng.uniform(0.3, 1.0, n)


@pytest.mark.parametrize("name", sorted(_SCALED_MODELS))
@pytest.mark.parametrize("c", [1.1, [0.9, 1.2, 0.7]])
def test_scaled_map_is_c_times_the_nominal_one(name, c):
    """φ, σ, f, f′, f″ are c times the nominal ones; g, β, γ are unchanged; solve_slots inverts."""
    nominal = _SCALED_MODELS[name]()
    scaled = nominal.with_map_scale(c)
    assert type(scaled) is type(nominal) and nominal.map_scale.tolist() == [1.0]
    cv = np.broadcast_to(np.asarray(c, dtype=float), (3,))
    with pytest.raises(ValueError):
        scaled.map_scale[0] = 2.0  # read-only
    rng = np.random.default_rng(11)
    for _ in range(5):
        q, theta, s = _random_slots(name, nominal, rng, 3)
        ds = rng.normal(0.0, 1.0, 3)
        phi = nominal.elastic_torque(q, theta, s)
        sigma = nominal.joint_stiffness(q, theta, s)
        np.testing.assert_allclose(scaled.elastic_torque(q, theta, s), cv * phi,
                                   rtol=1e-14, atol=1e-300)
        np.testing.assert_allclose(scaled.joint_stiffness(q, theta, s), cv * sigma,
                                   rtol=1e-14)
        for a, b in zip(scaled.f(s), nominal.f(s)):
            np.testing.assert_allclose(a, cv * b, rtol=1e-14, atol=1e-300)
        for a, b in zip(scaled.g(q - theta), nominal.g(q - theta)):
            np.testing.assert_array_equal(a, b)
        for a, b in zip(scaled.dynamics(q, theta, s, ds), nominal.dynamics(q, theta, s, ds)):
            np.testing.assert_array_equal(a, b)
        theta2, s2 = scaled.solve_slots(q, cv * phi, cv * sigma)
        np.testing.assert_allclose(theta2, theta, rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(s2, s, rtol=1e-12)
        scaled.check_stiffness(cv * sigma)
        # the compiled kernels evaluate the same scaled maps and inverse
        kind, table = kind_of(scaled), scaled.compiled_params(3)
        np.testing.assert_array_equal(table.scale, cv)
        for i in range(3):
            fg = kind.fg(table, i, s[i], q[i] - theta[i])
            want = (*(v[i] for v in scaled.f(s)), *(v[i] for v in scaled.g(q - theta)))
            np.testing.assert_allclose(fg, want, rtol=1e-14, atol=1e-300)
            beta, gamma = kind.beta_gamma(table, i, q[i] - theta[i], s[i], ds[i])
            want_b, want_g = nominal.dynamics(q, theta, s, ds)
            np.testing.assert_allclose([beta, gamma], [want_b[i], want_g[i]], rtol=1e-13)
            if name != "constant":
                status, delta, si, _ = kind.solve_slots(table, i, cv[i] * phi[i],
                                                        cv[i] * sigma[i])
                assert status == 0
                assert delta == pytest.approx(q[i] - theta[i], abs=1e-12)
                assert si == pytest.approx(s[i], rel=1e-12)
    low, high = nominal.stiffness_range
    slow, shigh = scaled.stiffness_range
    np.testing.assert_allclose(np.broadcast_to(slow, (3,)), cv * low, rtol=1e-15)
    np.testing.assert_allclose(np.broadcast_to(shigh, (3,)), cv * high, rtol=1e-15)
    twice = scaled.with_map_scale(2.0)
    np.testing.assert_allclose(np.broadcast_to(twice.map_scale, (3,)), 2.0 * cv, rtol=1e-15)


@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), "c", [1.0, 2.0]])
def test_with_map_scale_refuses_bad_values(value):
    """A scale that is not finite and > 0, or of the wrong length, is a ParameterError."""
    with pytest.raises(ParameterError, match="stiffness"):
        ConstantStiffness([80.0, 120.0, 150.0]).with_map_scale(value)


def test_perturbed_stiffness_scales_the_range_and_is_recorded():
    """[plant] stiffness scales the device's map and range; the nominal model is untouched."""
    plant = make_plant("two_link_planar", "antagonistic_exponential")
    true = perturbed_plant(plant, stiffness=[1.1, 0.9], motor_inertia=0.9)
    c = np.array([1.1, 0.9])
    np.testing.assert_array_equal(true.stiffness.map_scale, c)
    assert plant.stiffness.map_scale.tolist() == [1.0]
    low, high = plant.stiffness_bounds()
    tlow, thigh = true.stiffness_bounds()
    np.testing.assert_allclose(tlow, c * low, rtol=1e-15)
    np.testing.assert_allclose(thigh, c * high, rtol=1e-15)
    np.testing.assert_allclose(true.params.stiffness_nominal,
                               c * plant.params.stiffness_nominal, rtol=1e-15)
    assert true.perturbation["stiffness"] == [1.1, 0.9]
    assert plant.perturbation is None
    q, theta, s = np.array([0.1, -0.2]), np.array([0.09, -0.19]), np.array([0.5, 0.6])
    np.testing.assert_allclose(true.stiffness.joint_stiffness(q, theta, s),
                               c * plant.stiffness.joint_stiffness(q, theta, s), rtol=1e-14)


def test_scenario_plant_stiffness_runs_and_is_recorded():
    """fig2_digital with [plant] stiffness = 1.1 runs; meta records the factor and the range."""
    scenario = load_scenario("fig2_digital").with_simulation(duration=0.05)
    scaled = scenario.with_plant(stiffness=1.1)
    results = vsc.scenario.run_scenario(scaled)
    nominal = vsc.scenario.run_scenario(scenario)
    assert results.meta["plant"]["perturbation"]["stiffness"] == [1.1, 1.1]
    assert results.meta["controller_model"]["perturbation"] is None
    assert results.meta["plant"]["stiffness"]["map_scale"] == [1.1, 1.1]
    assert "map_scale" not in results.meta["controller_model"]["stiffness"]
    np.testing.assert_allclose(results.meta["plant"]["params"]["stiffness_max"],
                               1.1 * np.asarray(nominal.meta["plant"]["params"]
                                                ["stiffness_max"]), rtol=1e-15)
    assert np.all(np.isfinite(results.q))
    assert np.abs(results.k - nominal.k).max() > 1e-3  # the true stiffness differs
