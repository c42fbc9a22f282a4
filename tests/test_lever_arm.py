"""The variable lever-arm device (vsc.stiffness.lever_arm): maps, inverse, energy, closed loop.

The independent references are the closed forms of the module docstring written here in
numpy, and central finite differences of the elastic potential U(δ, r) = k_s r² sin²δ.
"""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

import vsc
from vsc.control import (
    DynamicFeedbackLinearization,
    FeedforwardController,
    MotorPDController,
    StaticFeedbackLinearization,
    initial_state,
)
from vsc.control.error_dynamics import predicted_errors
from vsc.control.linearization import Linearizer
from vsc.exceptions import (
    IncompatibleControllerError,
    ParameterError,
    ScenarioError,
    StiffnessRangeError,
)
from vsc.model import VariableStiffnessArm, VsaParameters, perturbed_plant
from vsc.references import Polynomial, Sinusoid, Stack, StateVariableFilter, Sum
from vsc.scenario import load_scenario, run_scenario
from vsc.simulation import simulate
from vsc.stiffness import LeverArmStiffness
from vsc.stiffness.lever_arm import (
    LeverArmParams,
    lever_arm_beta_gamma,
    lever_arm_fg,
    lever_arm_solve_slots,
)
from vsc.stiffness.registry import kind_named, kind_of, kinds

KS = np.array([2.0e4, 3.5e4])
R_MIN = np.array([0.018, 0.02])
R_MAX = np.array([0.1, 0.09])
B_R = np.array([10.0, 4.0])
D_R = np.array([200.0, 35.0])
SCALES = [1.0, 0.87]


def model(scale: float = 1.0) -> LeverArmStiffness:
    out = LeverArmStiffness(KS, R_MIN, R_MAX, B_R, D_R)
    return out if scale == 1.0 else out.with_map_scale(scale)


def states(seed: int, count: int = 20) -> tuple[np.ndarray, ...]:
    """Random (δ, r, ṙ) per joint with |δ| < π/4 and r inside the lever's range."""
    rng = np.random.default_rng(seed)
    delta = rng.uniform(-0.7, 0.7, (count, 2))
    r = rng.uniform(R_MIN, R_MAX, (count, 2))
    dr = rng.normal(0.0, 0.3, (count, 2))
    return delta, r, dr


def potential(delta: np.ndarray, r: np.ndarray, c: float = 1.0) -> np.ndarray:
    """The reference U = c k_s r² sin²δ [J] of two springs compressed by r sin δ each."""
    return c * 2.0 * 0.5 * KS * (r * np.sin(delta)) ** 2


def fd(fun, x: np.ndarray, h: float) -> np.ndarray:
    return (fun(x + h) - fun(x - h)) / (2.0 * h)


# ---------------------------------------------------------------------- kernels vs references
@pytest.mark.parametrize("scale", SCALES)
@pytest.mark.parametrize("seed", [0, 1])
def test_kernels_equal_the_closed_forms(scale, seed):
    """fg, β, γ of the njit kernels equal the numpy closed forms per joint (1e-14)."""
    m = model(scale)
    p = m.compiled_params(2)
    for delta, r, dr in zip(*states(seed)):
        for i in range(2):
            got = np.array(lever_arm_fg(p, i, r[i], delta[i]))
            ks = KS[i] * scale
            ref = [ks * r[i] ** 2, 2 * ks * r[i], 2 * ks, np.sin(2 * delta[i]),
                   2 * np.cos(2 * delta[i]), -4 * np.sin(2 * delta[i]),
                   -8 * np.cos(2 * delta[i])]
            np.testing.assert_allclose(got, ref, rtol=1e-14, atol=1e-14)
            beta, gamma = lever_arm_beta_gamma(p, i, delta[i], r[i], dr[i])
            ref_beta = -(2 * KS[i] * r[i] * np.sin(delta[i]) ** 2 + D_R[i] * dr[i]) / B_R[i]
            assert beta == pytest.approx(ref_beta, rel=1e-14, abs=1e-14)
            assert gamma == pytest.approx(1.0 / B_R[i], rel=1e-15)


@pytest.mark.parametrize("scale", SCALES)
@pytest.mark.parametrize("seed", [0, 1])
def test_torque_and_stiffness_are_derivatives_of_the_potential(scale, seed):
    """φ = ∂U/∂δ and σ = ∂φ/∂δ = ∂²U/∂δ² (central differences, rtol 1e-7)."""
    m = model(scale)
    delta, r, _ = states(seed)
    zero = np.zeros(2)
    for d, s in zip(delta, r):
        phi = m.elastic_torque(d, zero, s)
        sigma = m.joint_stiffness(d, zero, s)
        np.testing.assert_allclose(phi, fd(lambda x: potential(x, s, scale), d, 1e-6),
                                   rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(sigma, fd(lambda x: m.elastic_torque(x, zero, s), d, 1e-6),
                                   rtol=1e-7, atol=1e-7)
        np.testing.assert_allclose(m.elastic_potential(d, zero, s), potential(d, s, scale),
                                   rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("seed", [0, 1])
def test_carriage_drift_is_the_potential_reaction(seed):
    """−B_r β − D_r ṙ = ∂U/∂r (central differences) and γ = 1/B_r: B_r r̈ + D_r ṙ + ∂U/∂r = u_k."""
    m = model()
    delta, r, dr = states(seed)
    zero = np.zeros(2)
    for d, s, ds in zip(delta, r, dr):
        beta, gamma = m.dynamics(d, zero, s, ds)
        dU_dr = fd(lambda x: potential(d, x), s, 1e-7)
        np.testing.assert_allclose(-B_R * beta - D_R * ds, dU_dr, rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(gamma, 1.0 / B_R, rtol=1e-15)


@pytest.mark.parametrize("seed", [0, 1])
def test_f_and_g_derivatives_match_finite_differences(seed):
    """f′, f″ and g′, g″, g‴ of the Python methods are the derivatives of f and g."""
    m = model()
    delta, r, _ = states(seed)
    for d, s in zip(delta, r):
        f0, f1, f2 = m.f(s)
        np.testing.assert_allclose(f1, fd(lambda x: m.f(x)[0], s, 1e-6), rtol=1e-8)
        np.testing.assert_allclose(f2, fd(lambda x: m.f(x)[1], s, 1e-6), rtol=1e-8)
        gs = m.g(d)
        for k in range(3):
            np.testing.assert_allclose(gs[k + 1], fd(lambda x, k=k: m.g(x)[k], d, 1e-6),
                                       rtol=1e-7, atol=1e-7)


def test_decoupling_determinant_has_the_sign_of_gamma():
    """g′² − g g″ = 4 and γ f f′ (g′² − g g″) = 8 k_s² r³/B_r > 0 on the valid set."""
    m = model()
    delta, r, dr = states(3, 50)
    zero = np.zeros(2)
    for d, s, ds in zip(delta, r, dr):
        g0, g1, g2, _ = m.g(d)
        np.testing.assert_allclose(g1 * g1 - g0 * g2, 4.0, rtol=1e-14)
        det = m.decoupling_determinant(d, zero, s, ds)
        np.testing.assert_allclose(det, 8.0 * KS ** 2 * s ** 3 / B_R, rtol=1e-13)
        assert np.all(det > 0.0)
        assert not np.any(m.decoupling_singular(d, zero, s, ds))


# ---------------------------------------------------------------------- inverse map
@pytest.mark.parametrize("scale", SCALES)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_solve_slots_round_trip(scale, seed):
    """solve_slots then φ(θ, r), σ(θ, r) gives back (φ, σ) (1e-12), r in [r_min, r_max]."""
    m = model(scale)
    delta, r, _ = states(seed)
    rng = np.random.default_rng(seed + 10)
    for d, s in zip(delta, r):
        q = rng.uniform(-1.0, 1.0, 2)
        theta0 = q - d
        phi = m.elastic_torque(q, theta0, s)
        sigma = m.joint_stiffness(q, theta0, s)
        theta, s_out = m.solve_slots(q, phi, sigma)
        np.testing.assert_allclose(theta, theta0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(s_out, s, rtol=1e-12)
        np.testing.assert_allclose(m.elastic_torque(q, theta, s_out), phi, rtol=1e-12,
                                   atol=1e-12)
        np.testing.assert_allclose(m.joint_stiffness(q, theta, s_out), sigma, rtol=1e-12)


def test_solve_slots_closed_form_at_zero_torque():
    """At φ = 0: δ = 0 and r = √(σ/(2 k_s)); the range ends are reached exactly."""
    m = model()
    low, high = m.stiffness_range
    np.testing.assert_allclose(low, 2 * KS * R_MIN ** 2, rtol=1e-15)
    np.testing.assert_allclose(high, 2 * KS * R_MAX ** 2, rtol=1e-15)
    for sigma in (low, high, np.array([100.0, 150.0])):
        theta, r = m.solve_slots(np.zeros(2), np.zeros(2), sigma)
        np.testing.assert_array_equal(theta, 0.0)
        np.testing.assert_allclose(r, np.sqrt(sigma / (2 * KS)), rtol=1e-15)


def test_default_range_covers_the_papers_range():
    """Defaults: σ(δ = 0) spans [12.96, 400] N m/rad ⊇ the paper's 13.2–400 (ref. [8])."""
    low, high = LeverArmStiffness().stiffness_range
    assert low[0] == pytest.approx(12.96, rel=1e-12) and low[0] <= 13.2
    assert high[0] == pytest.approx(400.0, rel=1e-12)
    params = VsaParameters.from_file("two_link_planar", 2)
    assert np.all(low <= params.stiffness_min) and np.all(high >= params.stiffness_max)


@pytest.mark.parametrize("phi, sigma, low, high, needed", [
    (0.0, 500.0, 12.96, 400.0, np.sqrt(500.0 / 4e4)),         # lever longer than r_max
    (0.0, 5.0, 12.96, 400.0, np.sqrt(5.0 / 4e4)),             # shorter than r_min
    (150.0, 300.0, 0.0, 2 * np.sqrt(200.0 ** 2 - 150.0 ** 2),  # σ too high at this φ
     np.sqrt(np.hypot(150.0, 150.0) / 2e4)),
    (250.0, 10.0, 0.0, 0.0, np.sqrt(np.hypot(250.0, 5.0) / 2e4)),  # |φ| > f_max
    (1.0, 0.0, 2 * np.sqrt(6.48 ** 2 - 1.0), 2 * np.sqrt(200.0 ** 2 - 1.0), np.nan),
    (1.0, -3.0, 2 * np.sqrt(6.48 ** 2 - 1.0), 2 * np.sqrt(200.0 ** 2 - 1.0), np.nan),
])
def test_unreachable_pairs_raise_with_the_reachable_range(phi, sigma, low, high, needed):
    """(φ, σ) the lever cannot produce: StiffnessRangeError with the σ reachable at φ."""
    m = LeverArmStiffness()
    with pytest.raises(StiffnessRangeError, match=r"joint 0 stiffness .*lever arm") as info:
        m.solve_slots(np.zeros(1), np.array([phi]), np.array([sigma]))
    exc = info.value
    assert exc.joint == 0 and exc.value == sigma
    assert exc.low == pytest.approx(low, rel=1e-12, abs=1e-12)
    assert exc.high == pytest.approx(high, rel=1e-12, abs=1e-12)
    assert not (exc.low <= sigma <= exc.high) or sigma <= 0.0
    if np.isfinite(needed):
        assert f"{needed:.6g} m" in str(exc)


def test_unreachable_reports_the_failing_joint_in_device_terms():
    """The second joint fails: its index, and a range scaled by the map scale c."""
    m = model(0.5)
    sigma = np.array([50.0, 0.5 * 2 * KS[1] * R_MAX[1] ** 2 * 1.01])
    with pytest.raises(StiffnessRangeError) as info:
        m.solve_slots(np.zeros(2), np.zeros(2), sigma)
    assert info.value.joint == 1
    assert info.value.high == pytest.approx(0.5 * 2 * KS[1] * R_MAX[1] ** 2, rel=1e-12)


def test_solve_slots_kernel_status():
    """The kernel's status/low convention: 0 with (δ, r), or 1 with the lowest σ at φ."""
    p = LeverArmStiffness().compiled_params(1)
    st, delta, r, low = lever_arm_solve_slots(p, 0, 3.0, 100.0)
    assert st == 0 and low == 0.0
    assert delta == pytest.approx(0.5 * np.arctan(6.0 / 100.0), rel=1e-15)
    assert r == pytest.approx(np.sqrt(np.hypot(3.0, 50.0) / 2e4), rel=1e-15)
    st, *_, low = lever_arm_solve_slots(p, 0, 3.0, 1000.0)
    assert st == 1 and low == pytest.approx(2 * np.sqrt(6.48 ** 2 - 9.0), rel=1e-12)


# ---------------------------------------------------------------------- validation, meta
@pytest.mark.parametrize("kwargs, name, match", [
    (dict(spring_stiffness=-1.0), "spring_stiffness", "> 0"),
    (dict(spring_stiffness=float("nan")), "spring_stiffness", "finite"),
    (dict(lever_min=0.0), "lever_min", "> 0"),
    (dict(lever_min=0.2), "lever_max", ">= lever_min = 0.2"),
    (dict(carriage_mass=0.0), "carriage_mass", "> 0"),
    (dict(carriage_damping=-1.0), "carriage_damping", ">= 0"),
    (dict(spring_stiffness="stiff"), "spring_stiffness", "finite number"),
    (dict(lever_min=[0.01, 0.02], lever_max=[0.1, 0.1, 0.1]), "per-joint parameters",
     "one common length"),
])
def test_constructor_errors(kwargs, name, match):
    """Bad constants: ParameterError naming the parameter and what would be valid."""
    with pytest.raises(ParameterError, match=match) as info:
        LeverArmStiffness(**kwargs)
    assert info.value.name == name


def test_registry_entry_and_compiled_params():
    """The device is registered under "lever_arm"; compiled_params(n) broadcasts to (n,)."""
    kind = kind_of(LeverArmStiffness())
    assert kind is not None and kind.name == "lever_arm" and kind.params is LeverArmParams
    assert kind_named("lever_arm") is kind and kind in kinds()
    assert (kind.fg, kind.beta_gamma, kind.solve_slots) == (
        lever_arm_fg, lever_arm_beta_gamma, lever_arm_solve_slots)
    p = LeverArmStiffness().compiled_params(3)
    assert isinstance(p, LeverArmParams)
    for field in p:
        assert field.shape == (3,) and field.dtype == np.float64 and field.flags.c_contiguous
    np.testing.assert_array_equal(p.scale, 1.0)
    assert model(0.5).compiled_params(2).scale.tolist() == [0.5, 0.5]
    m = LeverArmStiffness()
    assert m.has_stiffness_input and m.linearization == "static" and m.inertia_factor == 1.0
    u = np.arange(4.0)
    np.testing.assert_array_equal(m.stiffness_command(np.zeros(12), u), u[2:])


def test_parameters_are_json_and_repr():
    """parameters() round-trips through JSON and names the kind; repr shows the constants."""
    m = model()
    d = json.loads(json.dumps(m.parameters()))
    assert d["kind"] == "lever_arm" and d["spring_stiffness"] == KS.tolist()
    assert LeverArmStiffness(**{k: v for k, v in d.items() if k != "kind"}).parameters() == d
    assert "LeverArmStiffness(spring_stiffness=" in repr(m)


def test_map_scale_scales_f_and_the_range_only():
    """with_map_scale(c): f, f′, f″ and the range times c; g, β, γ unchanged."""
    a, b = model(), model(1.3)
    delta, r, dr = states(4, 5)
    zero = np.zeros(2)
    for d, s, ds in zip(delta, r, dr):
        np.testing.assert_allclose(np.array(b.f(s)), 1.3 * np.array(a.f(s)), rtol=1e-15)
        np.testing.assert_array_equal(np.array(b.g(d)), np.array(a.g(d)))
        np.testing.assert_array_equal(np.array(b.dynamics(d, zero, s, ds)),
                                      np.array(a.dynamics(d, zero, s, ds)))
    np.testing.assert_allclose(np.array(b.stiffness_range), 1.3 * np.array(a.stiffness_range),
                               rtol=1e-15)


# ---------------------------------------------------------------------- energy
def table1_arm():
    """The Table I two-link arm built directly with Pinocchio (as tests/test_model.py)."""
    from types import SimpleNamespace

    m = pin.Model()
    parent = 0
    for i in range(2):
        place = pin.SE3(np.eye(3), np.array([0.3 if i else 0.0, 0.0, 0.0]))
        jid = m.addJoint(parent, pin.JointModelRY(), place, f"joint{i + 1}")
        body = pin.Inertia(0.541, np.array([0.085, 0.0, 0.0]), np.diag([5e-4, 1.15e-2, 1.15e-2]))
        m.appendBodyToJoint(jid, body, pin.SE3.Identity())
        parent = jid
    return SimpleNamespace(model=m, joint_names=("joint1", "joint2"), name="table1")


def free_plant(damping: float) -> VariableStiffnessArm:
    params = VsaParameters(motor_inertia=np.full(2, 1e-2), motor_damping=np.full(2, damping),
                           link_damping=np.full(2, damping), stiffness_min=np.full(2, 13.2),
                           stiffness_max=np.full(2, 400.0))
    stiffness = LeverArmStiffness(carriage_mass=0.5, carriage_damping=100.0 * damping)
    return VariableStiffnessArm(table1_arm(), stiffness, params)


def energies(plant: VariableStiffnessArm, duration: float) -> np.ndarray:
    x0 = plant.join([0.3, -0.5], [0.5, 0.2], [0.25, -0.42], [0.1, -0.2], [0.05, 0.07],
                    [0.1, -0.05])
    u = np.zeros(4)
    sol = solve_ivp(lambda t, x: plant.derivative(t, x, u), (0.0, duration), x0,
                    method="DOP853", rtol=1e-12, atol=1e-12, t_eval=np.linspace(0, duration, 26))
    assert sol.success
    return np.array([plant.energy(x) for x in sol.y.T])


def test_passive_lever_arm_conserves_energy():
    """No friction, no input: ½q̇ᵀMq̇ + ½Bθ̇² + ½B_rṙ² + k_s r² sin²δ + V stays to 1e-9."""
    e = energies(free_plant(0.0), 0.3)
    assert np.max(np.abs(e - e[0])) / abs(e[0]) < 1e-9
    assert np.ptp(e) >= 0.0


def test_damped_lever_arm_dissipates_energy():
    """With friction on links, motors and carriage the total energy never increases."""
    e = energies(free_plant(0.05), 0.3)
    assert np.all(np.diff(e) < 1e-12) and e[-1] < e[0] * 0.999


# ---------------------------------------------------------------------- closed loop
DURATION = 0.5


def table1_plant() -> VariableStiffnessArm:
    """The bundled Table I two-link arm with lever-arm joints (default constants)."""
    arm = vsc.load_arm("two_link_planar")
    return VariableStiffnessArm(arm, LeverArmStiffness(),
                                VsaParameters.from_file("two_link_planar", arm.n))


def references():
    q_ref = Stack([
        Sum([StateVariableFilter(0.0, [(0.1, 0.5)], bandwidth=12.0, order=5),
             Polynomial(0.0, 0.3, 0.5, 0.9)]),
        Sinusoid(0.4, 0.5, 0.0, 0.0),
    ])
    k_ref = Stack([StateVariableFilter(50.0, [(0.1, 90.0)], bandwidth=10.0, order=3),
                   Sinusoid(30.0, 0.6, 0.0, 60.0)])
    return q_ref, k_ref


def perturbed_start(plant, q_ref, k_ref) -> np.ndarray:
    x0 = initial_state(plant, q_ref, k_ref)
    x0[0:2] += [0.02, -0.01]
    x0[4:6] += [0.05, 0.0]
    x0[2:4] += [0.02, -0.01]
    x0[8:10] += [0.004, -0.003]  # lever arms [m]: σ off by ≈ 20 N m/rad
    return x0


@pytest.fixture(scope="module")
def perturbed_runs():
    """Static FL from a perturbed state, on both backends (the compiled one first)."""
    plant = table1_plant()
    q_ref, k_ref = references()
    controller = StaticFeedbackLinearization(plant, q_ref, k_ref)
    x0 = perturbed_start(plant, q_ref, k_ref)
    runs = {backend: simulate(plant, controller, duration=DURATION, x0=x0, dt=1e-3, backend=backend)
            for backend in ("compiled", "python")}
    return plant, controller, x0, runs


def test_static_fl_tracks_exactly_from_the_matching_state():
    """Static FL (Sec. IV-A) on the Table I arm: |q − q_d| ≤ 1e-7 rad, |σ − σ_d| ≤ 1e-6."""
    plant = table1_plant()
    q_ref, k_ref = references()
    controller = StaticFeedbackLinearization(plant, q_ref, k_ref)
    res = simulate(plant, controller, duration=DURATION, x0=initial_state(plant, q_ref, k_ref),
                   dt=1e-3,
                   backend="compiled")
    assert np.max(np.abs(res.q - res.q_des)) <= 1e-7
    assert np.max(np.abs(res.k - res.k_des)) <= 1e-6
    assert np.ptp(res.q_des[:, 0]) > 0.1 and np.ptp(res.k_des[:, 0]) > 20.0
    assert np.ptp(res.s[:, 0]) > 5e-3  # the carriage really moves [m]
    assert res.meta["backend"] == "compiled"
    lever = plant.stiffness
    assert np.all(res.s >= lever.lever_min) and np.all(res.s <= lever.lever_max)


@pytest.mark.parametrize("backend", ["compiled", "python"])
def test_errors_follow_the_designed_poles(perturbed_runs, backend):
    """From a perturbed state the errors equal the linear system (33)–(34)'s (≤ 1e-6)."""
    plant, controller, x0, runs = perturbed_runs
    res = runs[backend]
    terms = Linearizer(plant).terms(x0)
    qd, kd = controller.reference_derivatives(0.0)
    e0_q = qd[:4] - np.stack([terms.q, terms.dq, terms.ddq, terms.d3q])
    e0_k = kd[:2] - np.stack([terms.sigma, terms.dsigma])
    e_q, e_k = predicted_errors(controller.gains, e0_q, e0_k, res.t)
    assert np.max(np.abs(e_q)) > 1e-2 and np.max(np.abs(e_k)) > 10.0  # a real transient
    assert np.max(np.abs((res.q_des - res.q) - e_q)) <= 1e-6
    assert np.max(np.abs((res.k_des - res.k) - e_k)) <= 1e-6


def test_compiled_backend_equals_python_backend(perturbed_runs):
    """The compiled loop runs the lever's kernels: every logged signal equals Python's (1e-9)."""
    _, _, _, runs = perturbed_runs
    a, b = runs["compiled"], runs["python"]
    assert a.meta["backend"] == "compiled" and b.meta["backend"] == "python"
    for name in ("q", "dq", "theta", "dtheta", "s", "ds", "k", "tau", "u_k"):
        x, y = getattr(a, name), getattr(b, name)
        scale = max(1.0, float(np.max(np.abs(y))))
        assert np.max(np.abs(x - y)) <= 1e-9 * scale, name


# ---------------------------------------------------------------------- scenario
SCENARIO = """
name = "lever_arm"
description = "Two-link arm (Table I) with lever-arm joints, static FL"

[robot]
source = "two_link_planar"

[stiffness]
model = "lever_arm"
spring_stiffness = [20000.0, 25000.0]
lever_max = 0.1
carriage_damping = 150.0

[controller]
type = "static_fl"

[references.q]
type = "sine"
amplitude = 0.3
frequency = 0.5

[references.k]
type = "sine"
offset = 60.0
amplitude = 20.0
frequency = 0.3

[simulation]
duration = 0.05
dt = 1e-3
"""


def test_scenario_with_the_lever_arm_loads_and_runs(tmp_path):
    """[stiffness] model = "lever_arm" builds the device from the table and runs static FL."""
    path = tmp_path / "lever.toml"
    path.write_text(SCENARIO)
    scenario = load_scenario(path)
    plant, controller, x0, options = scenario.build()
    assert isinstance(plant.stiffness, LeverArmStiffness)
    assert plant.stiffness.parameters() == {
        "kind": "lever_arm", "spring_stiffness": [20000.0, 25000.0], "lever_min": 0.018,
        "lever_max": 0.1, "carriage_mass": 10.0, "carriage_damping": 150.0}
    res = run_scenario(scenario, built=(plant, controller, x0, options))
    assert res.meta["backend"] == "compiled"
    assert np.max(np.abs(res.q - res.q_des)) <= 1e-7
    assert np.max(np.abs(res.k - res.k_des)) <= 1e-6


@pytest.mark.parametrize("entry, match", [
    ("lever_min = -0.01", "stiffness.lever_min"),
    ("lever_min = 0.2", "lever_max"),
    ("carriage_mass = \"heavy\"", "stiffness.carriage_mass"),
    ("lever_length = 0.05", "stiffness.lever_length"),
])
def test_scenario_errors_name_the_key(tmp_path, entry, match):
    """A bad [stiffness] value of the lever gives a ScenarioError naming its key."""
    path = tmp_path / "lever.toml"
    path.write_text(SCENARIO.replace('model = "lever_arm"', f'model = "lever_arm"\n{entry}'))
    with pytest.raises(ScenarioError, match=match):
        load_scenario(path).build()


# ---------------------------------------------------------------------- other controllers
def test_dynamic_fl_is_refused_with_the_static_law_suggested():
    """The lever has a second-order stiffness input: dynamic FL (Sec. IV-B) is refused."""
    plant = table1_plant()
    q_ref, k_ref = references()
    with pytest.raises(IncompatibleControllerError, match="StaticFeedbackLinearization"):
        DynamicFeedbackLinearization(plant, q_ref, k_ref)


@pytest.mark.parametrize("controller", [FeedforwardController, MotorPDController])
def test_sec3_feedforward_reproduces_the_references(controller):
    """Sec. III feedforward (alone, or under the motor PD) reproduces q_d and σ_d exactly.

    From the matching state, over 0.05 s on the Python backend: ≤ 1e-9 rad, 1e-7 N m/rad.
    """
    plant = table1_plant()
    q_ref, k_ref = references()
    res = simulate(plant, controller(plant, q_ref, k_ref), duration=0.05,
                   x0=initial_state(plant, q_ref, k_ref), dt=1e-4, backend="python")
    assert np.max(np.abs(res.q - res.q_des)) <= 1e-9
    assert np.max(np.abs(res.k - res.k_des)) <= 1e-7


def test_perturbed_plant_scales_the_map_not_the_carriage():
    """perturbed_plant: stiffness = c scales f (and the range); motor factors leave B_r, D_r."""
    plant = table1_plant()
    other = perturbed_plant(plant, motor_inertia=1.2, motor_damping=0.5, stiffness=0.9)
    lever = other.stiffness
    assert isinstance(lever, LeverArmStiffness)
    np.testing.assert_array_equal(lever.map_scale, [0.9, 0.9])
    assert lever.parameters() == plant.stiffness.parameters()
    for got, nominal in zip(lever.stiffness_range, plant.stiffness.stiffness_range):
        np.testing.assert_allclose(got, np.full(2, 0.9 * nominal[0]), rtol=1e-15)
    np.testing.assert_allclose(other.params.motor_inertia, 1.2 * plant.params.motor_inertia)
