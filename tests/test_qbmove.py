"""The qbmove transmission (vsc.stiffness.qbmove), its VSA file and the two_qbmove scenario.

The oracles are independent of the transmission's code: the plugin's own form of the law
(two springs τ_i = k sinh(a (q − θ_i)) on the motor angles θ_1 = θα, θ_2 = −θβ), central
finite differences, and the table of σ values the issue quotes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vsc.arm import load_vsa_file
from vsc.control import initial_state
from vsc.exceptions import ParameterError, StiffnessRangeError
from vsc.scenario import bundled_scenarios, load_scenario
from vsc.simulation import simulate
from vsc.stiffness import AntagonisticStiffness, QbmoveTransmission
from vsc.stiffness.registry import kind_named, kind_of

K, A = 0.022, 6.85  # the open qbmove Gazebo plugin's k [N m] and a [rad⁻¹]
B, D_M = 1e-3, 1e-2  # robots/qbmove.vsa.toml
SEEDS = range(4)


def _model(n: int = 1) -> AntagonisticStiffness:
    return AntagonisticStiffness("qbmove", [B] * n, motor_damping=[D_M] * n)


def _plugin_torques(q, theta_alpha, theta_beta):
    """The plugin's spring torques τ_1, τ_2 [N m] on motors θ_1 = θα, θ_2 = −θβ."""
    tau_1 = K * np.sinh(A * (q - theta_alpha))
    tau_2 = K * np.sinh(A * (q + theta_beta))
    return tau_1, tau_2


def _random_device_state(rng, n):
    """Random (q, p, s) of a qbmove: deflections up to 0.3 rad, presets s/2 in 0.05-0.5 rad."""
    q = rng.uniform(-1.0, 1.0, n)
    delta = rng.uniform(-0.3, 0.3, n)
    s = 2.0 * rng.uniform(0.05, 0.5, n)
    return q, q - delta, s


def test_sigma_table_of_the_issue_to_four_digits():
    """σ at δ = 0, s/2 = 0, 0.1, 0.2, 0.3 rad is 0.3014, 0.3749, 0.6314, 1.1958 N m/rad.

    σ is taken as a central difference of the plugin-form spring torque in q (not the
    model's σ), and the model's own σ agrees with it.
    """
    presets = np.array([0.0, 0.1, 0.2, 0.3])
    model = _model(4)
    s = 2.0 * presets
    p = np.zeros(4)
    theta_alpha, theta_beta = model.to_actuators(p, s)
    h = 1e-6

    def phi_plugin(q):
        return sum(_plugin_torques(q, theta_alpha, theta_beta))

    sigma_fd = (phi_plugin(p + h) - phi_plugin(p - h)) / (2.0 * h)
    np.testing.assert_array_equal(np.round(sigma_fd, 4), [0.3014, 0.3749, 0.6314, 1.1958])
    np.testing.assert_allclose(model.joint_stiffness(p, p, s), sigma_fd, rtol=1e-8)
    np.testing.assert_allclose(sigma_fd, 2 * K * A * np.cosh(A * presets), rtol=1e-8)


@pytest.mark.parametrize("seed", SEEDS)
def test_spring_torque_and_load_are_the_plugins_two_springs(seed):
    """φ = τ_1 + τ_2 (the link gets −φ = τ_link), h = τ_2 − τ_1, ηα = −τ_1, ηβ = τ_2."""
    rng = np.random.default_rng(seed)
    model = _model(3)
    q, p, s = _random_device_state(rng, 3)
    tau_1, tau_2 = _plugin_torques(q, *model.to_actuators(p, s))
    np.testing.assert_allclose(model.elastic_torque(q, p, s), tau_1 + tau_2, rtol=1e-12)
    np.testing.assert_allclose(model.h(q, p, s), tau_2 - tau_1, rtol=1e-12)
    eta_alpha, eta_beta = model.coupling_torques(q, p, s)
    np.testing.assert_allclose(eta_alpha, -tau_1, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(eta_beta, tau_2, rtol=1e-12, atol=1e-15)


def test_coordinates_are_the_plugins_equilibrium_and_preset():
    """θ_1 = q_e + q_p, θ_2 = q_e − q_p (the plugin's commands) is p = q_e, s = 2 q_p."""
    q_e, q_p = np.array([0.3, -0.7]), np.array([0.1, 0.45])
    p, s = AntagonisticStiffness.from_actuators(q_e + q_p, -(q_e - q_p))
    np.testing.assert_allclose(p, q_e, rtol=1e-15)
    np.testing.assert_allclose(s, 2.0 * q_p, rtol=1e-15)


@pytest.mark.parametrize("seed", SEEDS)
def test_phi_sigma_and_derivatives_match_finite_differences(seed):
    """σ = ∂φ/∂δ, f′, f″ of f and g′, g″, g‴ of g, and ∂U/∂δ = φ, ∂U/∂s = h/2 (FD)."""
    rng = np.random.default_rng(100 + seed)
    n = 4
    model = _model(n)
    q, p, s = _random_device_state(rng, n)
    delta = q - p
    h = 1e-5

    def central(fun, x):
        return (np.asarray(fun(x + h)) - np.asarray(fun(x - h))) / (2.0 * h)

    sigma = model.joint_stiffness(q, p, s)
    np.testing.assert_allclose(sigma, central(lambda x: model.elastic_torque(x, p, s), q),
                               rtol=1e-8)
    f = model.f(s)
    for order in (1, 2):
        np.testing.assert_allclose(f[order], central(lambda x: model.f(x)[order - 1], s),
                                   rtol=1e-7)
    g = model.g(delta)
    for order in (1, 2, 3):
        np.testing.assert_allclose(g[order], central(lambda x: model.g(x)[order - 1], delta),
                                   rtol=1e-7)
    np.testing.assert_allclose(f[0] * g[0], model.elastic_torque(q, p, s), rtol=1e-14)
    U = model.elastic_potential
    np.testing.assert_allclose(central(lambda x: U(x, p, s), q),
                               model.elastic_torque(q, p, s), rtol=1e-8)
    np.testing.assert_allclose(central(lambda x: U(q, p, x), s), 0.5 * model.h(q, p, s),
                               rtol=1e-8)
    ds = rng.normal(0.0, 1.0, n)
    beta, gamma = model.dynamics(q, p, s, ds)
    np.testing.assert_allclose(beta, -(model.h(q, p, s) + D_M * ds) / B, rtol=1e-12)
    np.testing.assert_allclose(gamma, 1.0 / B, rtol=1e-15)


@pytest.mark.parametrize("seed", SEEDS)
def test_solve_slots_inverts_the_map_on_the_branch_of_positive_preset(seed):
    """solve_slots gives (p, s ≥ 0) with φ(q, p, s) = φ and σ(q, p, s) = σ."""
    rng = np.random.default_rng(200 + seed)
    n = 5
    model = _model(n)
    low, high = model.stiffness_range
    sigma = rng.uniform(low, high, n)
    phi = sigma / A * rng.uniform(-0.9, 0.9, n)  # |φ| < σ/a
    phi = np.where(np.sqrt((2 * K * A) ** 2 + (A * phi) ** 2) < sigma, phi, 0.0)
    q = rng.uniform(-1.0, 1.0, n)
    p, s = model.solve_slots(q, phi, sigma)
    assert np.all(s >= 0.0)
    np.testing.assert_allclose(model.elastic_torque(q, p, s), phi, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(model.joint_stiffness(q, p, s), sigma, rtol=1e-10)


def test_unreachable_pair_names_the_least_stiffness_that_carries_it():
    """σ below √((2ka)² + (aφ)²) is refused with that bound (StiffnessRangeError)."""
    model = _model()
    phi = 0.5  # [N m]: needs σ ≥ √(0.3014² + 3.425²) ≈ 3.438 N m/rad
    bound = math.hypot(2 * K * A, A * phi)
    with pytest.raises(StiffnessRangeError, match="qbmove transmission") as err:
        model.solve_slots(np.zeros(1), np.array([phi]), np.array([0.99 * bound]))
    assert err.value.low == pytest.approx(bound, rel=1e-12)
    p, s = model.solve_slots(np.zeros(1), np.array([phi]), np.array([1.01 * bound]))
    assert model.elastic_torque(np.zeros(1), p, s)[0] == pytest.approx(phi, rel=1e-10)


def test_default_range_avoids_the_singular_zero_preset_and_is_the_vsa_files():
    """The default range lies above σ(s = 0) = 2ka, where f′ = 0, and equals qbmove.vsa.toml."""
    model = _model()
    low, high = (float(v[0]) for v in model.stiffness_range)
    assert model.transmission.singular_s()[0] == 0.0
    assert model.f(np.zeros(1))[1][0] == 0.0
    assert 2 * K * A < low < high
    np.testing.assert_allclose([low, high], [2 * K * A * math.cosh(A * 0.05),
                                             2 * K * A * math.cosh(A * 0.5)], rtol=1e-15)
    vsa = load_vsa_file("qbmove")
    assert "qbmove" in vsa["source"] and "chosen" in vsa["source"]
    assert (vsa["stiffness_min"], vsa["stiffness_max"]) == pytest.approx((low, high), rel=1e-12)
    assert (vsa["motor_inertia"], vsa["motor_damping"]) == (B, D_M)
    assert vsa["stiffness_min"] <= vsa["stiffness_nominal"] <= vsa["stiffness_max"]


def test_constants_are_validated_and_scenario_keys_list_them():
    """k, a must be > 0; the scenario table takes them by name (ParameterError otherwise)."""
    with pytest.raises(ParameterError, match="k"):
        QbmoveTransmission(k=0.0)
    with pytest.raises(ParameterError, match="a"):
        QbmoveTransmission(a=-1.0)
    keys = AntagonisticStiffness.scenario_keys({"transmission": "qbmove"})
    assert "qbmove" in keys["transmission"] and {"k", "a"} <= set(keys)
    model = AntagonisticStiffness.from_scenario(
        {"transmission": "qbmove", "k": 0.03}, load_scenario("two_qbmove").build()[0].params)
    assert model.transmission.k[0] == 0.03 and model.transmission.a[0] == A
    assert kind_of(model) is kind_named("antagonistic/qbmove")


def test_register_transmission_refuses_a_taken_name_or_a_non_transmission():
    """register_transmission raises ParameterError and leaves the registry as it was."""
    from vsc.stiffness import TRANSMISSIONS
    from vsc.stiffness.antagonistic import register_transmission
    from vsc.stiffness.qbmove import qbmove_beta_gamma, qbmove_fg, qbmove_solve_slots
    from vsc.stiffness.registry import kinds

    before = (dict(TRANSMISSIONS), kinds())
    kernels = (qbmove_fg, qbmove_beta_gamma, qbmove_solve_slots)
    with pytest.raises(ParameterError, match="not yet taken"):
        register_transmission(QbmoveTransmission, *kernels)
    with pytest.raises(ParameterError, match="own _params_class"):
        register_transmission(type("Plain", (QbmoveTransmission,), {}), *kernels)
    with pytest.raises(ParameterError, match="Transmission subclass"):
        register_transmission(int, *kernels)
    assert (dict(TRANSMISSIONS), kinds()) == before
    assert TRANSMISSIONS["qbmove"] is QbmoveTransmission


# ---------------------------------------------------------------------- the scenario
@pytest.fixture(scope="module")
def two_qbmove():
    scenario = load_scenario("two_qbmove")
    return scenario, *scenario.build()


def test_two_qbmove_is_two_qbmove_joints_under_static_fl(two_qbmove):
    """The bundled scenario: the two-link arm, qbmove joints with the plugin's k, a, static FL."""
    scenario, plant, controller, _, options = two_qbmove
    assert "two_qbmove" in bundled_scenarios()
    assert plant.arm.name == "two_link_planar" and plant.n == 2
    assert type(plant.stiffness.transmission) is QbmoveTransmission
    np.testing.assert_array_equal(plant.stiffness.transmission.k, K)
    np.testing.assert_array_equal(plant.stiffness.transmission.a, A)
    np.testing.assert_array_equal(plant.params.motor_inertia, B)
    assert type(controller).__name__ == "StaticFeedbackLinearization"
    assert options.get("mode", "continuous") == "continuous"


def test_two_qbmove_references_stay_within_the_devices_torque(two_qbmove):
    """Along x_d(t), a|φ_d| <= 0.8 σ_d and σ_d is inside the device's range.

    |φ| < σ/a is the most a qbmove carries at stiffness σ.
    """
    _, plant, controller, _, options = two_qbmove
    model = plant.stiffness
    low, high = plant.stiffness_bounds()
    for t in np.linspace(0.0, options["duration"], 61):
        x = initial_state(plant, controller.q_ref, controller.k_ref, t0=float(t))
        q, p, s = x[:2], x[4:6], x[8:10]
        sigma = model.joint_stiffness(q, p, s)
        assert np.all(A * np.abs(model.elastic_torque(q, p, s)) <= 0.8 * sigma), t
        assert np.all(sigma >= low) and np.all(sigma <= high), (t, sigma)


def test_two_qbmove_tracks_and_both_backends_agree(two_qbmove):
    """From x_d(0): q tracks to <= 1e-8 rad and σ to <= 1e-6 N m/rad, both backends alike.

    Compiled for 2 s (the first position and stiffness steps); the Python backend gives the
    same run to 1e-10 over 0.6 s (across the first step).
    """
    _, plant, controller, x0, options = two_qbmove
    options = {**options, "duration": 2.0}
    fast = simulate(plant, controller, x0=x0, backend="compiled", **options)
    assert fast.meta["backend"] == "compiled"
    errors = fast.max_error()
    assert errors["q"] <= 1e-8 and errors["k"] <= 1e-6, errors
    short = {**options, "duration": 0.6}
    fast = simulate(plant, controller, x0=x0, backend="compiled", **short)
    slow = simulate(plant, controller, x0=x0, backend="python", **short)
    for name in ("q", "theta", "s", "tau", "tau_k", "k"):
        a, b = getattr(fast, name), getattr(slow, name)
        assert np.max(np.abs(a - b)) <= 1e-10 * np.max(np.abs(b)), name


def test_two_qbmove_recovers_from_a_perturbed_start(two_qbmove):
    """Links displaced by 5 mrad: the static-FL loop brings the error down by 100x in 3 s."""
    _, plant, controller, x0, options = two_qbmove
    x0 = x0.copy()
    x0[:2] += 0.005
    run = simulate(plant, controller, x0=x0, backend="compiled", **{**options, "duration": 3.0})
    error = np.abs(run.q - run.q_des)
    assert np.max(error[0]) == pytest.approx(0.005, rel=1e-9)
    assert np.max(error[run.t >= 2.5]) <= 5e-5
