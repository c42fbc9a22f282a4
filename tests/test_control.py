"""The paper's controllers: exact linearization, feedforward, errors (Secs. III–IV)."""

import numpy as np
import pinocchio as pin
import pytest
from shared import get_arm

from vsc.control import (
    DynamicFeedbackLinearization,
    FeedforwardController,
    MotorPDController,
    StaticFeedbackLinearization,
    compute_feedforward,
    initial_state,
    paper_gains,
)
from vsc.control.linearization import Linearizer
from vsc.dynamics import dynamics_for
from vsc.exceptions import (
    IncompatibleControllerError,
    NonFiniteError,
    ReferenceSmoothnessError,
    ShapeError,
    SingularDecouplingError,
    StiffnessRangeError,
)
from vsc.model import VariableStiffnessArm, VsaParameters
from vsc.references import Constant, Sinusoid, Stack, Step
from vsc.simulation import simulate
from vsc.stiffness import (
    AntagonisticStiffness,
    ConstantStiffness,
    DirectStiffness,
    PreloadMechanism,
)


def make_plant(arm_name, model_name):
    arm = get_arm(arm_name)
    params = VsaParameters.from_file(arm_name, arm.n)
    B = params.motor_inertia
    if model_name == "direct":
        model = DirectStiffness(params.stiffness_min, params.stiffness_max)
    elif model_name == "preload":
        model = PreloadMechanism(stiffness_min=params.stiffness_min,
                                 stiffness_max=params.stiffness_max)
    elif model_name == "constant":
        model = ConstantStiffness(np.full(arm.n, 150.0))
    else:
        model = AntagonisticStiffness(model_name.split("_")[1], B, params.motor_damping)
    return VariableStiffnessArm(arm, model, params)


def random_state(plant, rng):
    """A state with every joint stiffness well inside the model's range."""
    n = plant.n
    model = plant.stiffness
    low, high = model.stiffness_range
    q = rng.uniform(-1.0, 1.0, n)
    dq = rng.normal(0, 1.0, n)
    if isinstance(model, ConstantStiffness):
        sigma = model.k.copy() * np.ones(n)
    else:
        sigma = low + (high - low) * rng.uniform(0.2, 0.8, n)
    phi = sigma * rng.normal(0, 0.01, n)  # deflections of about 0.01 rad
    theta, s = model.solve_slots(q, phi, sigma)
    dtheta = dq + rng.normal(0, 0.01, n)
    ds = np.zeros(n) if isinstance(model, ConstantStiffness) else rng.normal(0, 0.5, n) * (
        1.0 if not isinstance(model, AntagonisticStiffness) else 0.02)
    return np.concatenate([q, dq, theta, dtheta, s, ds])


def _richardson(fun, h):
    """Central difference of fun at 0 with two Richardson steps (error O(h⁶))."""
    def central(step):
        return (fun(step) - fun(-step)) / (2 * step)
    d1, d2, d3 = central(h), central(h / 2), central(h / 4)
    e1 = (4 * d2 - d1) / 3
    e2 = (4 * d3 - d2) / 3
    return (16 * e2 - e1) / 15


def link_jerk(plant, x):
    """q⁽³⁾ at state x from Pinocchio's analytic ABA derivatives (independent of vsc.control)."""
    n = plant.n
    model = plant.arm.model
    data = model.createData()
    q, dq, th, dth, s, ds = (x[i * n:(i + 1) * n] for i in range(6))
    Dl = plant.params.link_damping
    phi = plant.stiffness.elastic_torque(q, th, s)
    tau_ext = -phi - Dl * dq
    ddq = pin.aba(model, data, q, dq, tau_ext)
    pin.computeABADerivatives(model, data, q, dq, tau_ext)
    f0, f1, _ = plant.stiffness.f(s)
    g0, g1, _, _ = plant.stiffness.g(q - th)
    dphi = f0 * g1 * (dq - dth) + f1 * g0 * ds
    dtau_ext = -dphi - Dl * ddq
    Minv = np.array(data.Minv)
    Minv = np.triu(Minv) + np.triu(Minv, 1).T
    return np.array(data.ddq_dq) @ dq + np.array(data.ddq_dv) @ ddq + Minv @ dtau_ext


def stiffness_rate(plant, x):
    """σ̇ = σ_δ δ̇ + σ_s ṡ from the model's f, g (independent of vsc.control)."""
    n = plant.n
    q, dq, th, dth, s, ds = (x[i * n:(i + 1) * n] for i in range(6))
    f0, f1, _ = plant.stiffness.f(s)
    _, g1, g2, _ = plant.stiffness.g(q - th)
    return f0 * g2 * (dq - dth) + f1 * g1 * ds


CASES = [
    ("two_link_planar", "direct", DynamicFeedbackLinearization),
    ("two_link_planar", "preload", StaticFeedbackLinearization),
    ("two_link_planar", "antagonistic_exponential", StaticFeedbackLinearization),
    ("two_link_planar", "antagonistic_quadratic", StaticFeedbackLinearization),
    ("two_link_planar", "antagonistic_cubic", StaticFeedbackLinearization),
    ("two_link_planar", "constant", StaticFeedbackLinearization),
    ("panda", "direct", DynamicFeedbackLinearization),
    ("panda", "preload", StaticFeedbackLinearization),
    ("panda", "antagonistic_exponential", StaticFeedbackLinearization),
]


def plant_output_derivatives(plant, x, xdot):
    """q⁽⁴⁾ and σ̈ of the plant at x moving with ẋ = f(x, u), from the plant's own equations.

    Differentiates the link equation M q̈ + N + D_l q̇ + φ = 0 twice: M q⁽⁴⁾ =
    −(τ̈_rb|_{q⁽⁴⁾=0} + D_l q⁽³⁾ + φ̈), with θ̈, s̈ read from the plant's vector field
    and τ̈_rb from the exact kernel (tested against finite differences elsewhere).
    """
    n = plant.n
    q, dq, th, dth, s, ds = (x[i * n:(i + 1) * n] for i in range(6))
    ddq, ddth, dds = xdot[n:2 * n], xdot[3 * n:4 * n], xdot[5 * n:]
    d3q = link_jerk(plant, x)
    f0, f1, f2 = plant.stiffness.f(s)
    g0, g1, g2, g3 = plant.stiffness.g(q - th)
    dd, ddd = dq - dth, ddq - ddth
    phi_dd = (f0 * g1 * ddd + f1 * g0 * dds + f0 * g2 * dd**2 + 2 * f1 * g1 * dd * ds
              + f2 * g0 * ds**2)
    sig_dd = (f0 * g2 * ddd + f1 * g1 * dds + f0 * g3 * dd**2 + 2 * f1 * g2 * dd * ds
              + f2 * g1 * ds**2)
    oracle = dynamics_for(plant, backend="reference")
    drift = oracle.time_derivatives(q, dq, ddq, d3q, np.zeros(n)).ddtau
    M = oracle.mass_matrix(q)
    q4 = -np.linalg.solve(M, drift + plant.params.link_damping * d3q + phi_dd)
    return q4, sig_dd


@pytest.mark.parametrize("arm_name,model_name,controller", CASES)
def test_law_linearizes_exactly(arm_name, model_name, controller):
    """Under the law, the plant's q⁽⁴⁾ equals v_q and its σ̈ equals v_k (to 1e-8 relative).

    q⁽⁴⁾ and σ̈ are computed without the controller's formulas, twice: from the
    plant's vector field and the differentiated link equation (exact, 1e-8), and
    as the derivative along the closed-loop vector field of q⁽³⁾(x), taken from
    Pinocchio's analytic ABA derivatives, by Richardson finite differences (1e-6).
    """
    plant = make_plant(arm_name, model_name)
    rng = np.random.default_rng(7)
    lin = Linearizer(plant)
    constant = model_name == "constant"
    for _ in range(3):
        x = random_state(plant, rng)
        v_q = rng.normal(0, 50.0, plant.n)
        v_k = np.zeros(plant.n) if constant else rng.normal(0, 50.0, plant.n)
        terms = lin.terms(x)
        u = lin.solve(terms, v_q, v_k, x, stiffness_output=not constant)
        xdot = plant.derivative(0.0, x, u)
        q4, ddsigma = plant_output_derivatives(plant, x, xdot)
        scale_q = max(1.0, np.max(np.abs(v_q)))
        assert np.max(np.abs(q4 - v_q)) <= 1e-8 * scale_q, (q4, v_q)
        q4_fd = _richardson(lambda h: link_jerk(plant, x + h * xdot), 1e-3)
        assert np.max(np.abs(q4_fd - v_q)) <= 1e-6 * scale_q, (q4_fd, v_q)
        # the state map Ψ: q⁽³⁾ and σ̇ of the controller are those of the plant
        np.testing.assert_allclose(terms.d3q, link_jerk(plant, x), rtol=1e-9, atol=1e-9)
        if not constant:
            scale_k = max(1.0, np.max(np.abs(v_k)))
            assert np.max(np.abs(ddsigma - v_k)) <= 1e-8 * scale_k, (ddsigma, v_k)
            np.testing.assert_allclose(terms.dsigma, stiffness_rate(plant, x), rtol=1e-10,
                                       atol=1e-10)
            ddsigma_fd = _richardson(lambda h: stiffness_rate(plant, x + h * xdot), 1e-3)
            assert np.max(np.abs(ddsigma_fd - v_k)) <= 1e-6 * scale_k


@pytest.mark.parametrize("arm_name,model_name,controller", CASES[:3])
def test_decoupling_matrix_matches_paper_structure(arm_name, model_name, controller):
    """Q(x_e) has the block structure of eq. (28)/(21): [[M⁻¹KB⁻¹, −M⁻¹Φγ], [0, γ]] for springs."""
    plant = make_plant(arm_name, model_name)
    x = random_state(plant, np.random.default_rng(3))
    terms = Linearizer(plant).terms(x)
    Q = terms.decoupling_matrix()
    n = plant.n
    q, th, s = x[:n], x[2 * n:3 * n], x[4 * n:5 * n]
    Minv = np.linalg.inv(plant.dynamics.mass_matrix(q))
    if model_name in ("direct", "preload"):
        _, gamma = plant.stiffness.dynamics(q, th, s, x[5 * n:])
        B = plant.params.motor_inertia
        np.testing.assert_allclose(Q[:n, :n], Minv @ np.diag(s / B), rtol=1e-10)
        np.testing.assert_allclose(Q[:n, n:], -Minv @ np.diag((q - th) * gamma), rtol=1e-10,
                                   atol=1e-14)
        np.testing.assert_allclose(Q[n:, :n], 0.0, atol=0.0)
        np.testing.assert_allclose(Q[n:, n:], np.diag(gamma), rtol=1e-12)
    assert np.linalg.matrix_rank(Q) == 2 * n


def test_controller_output_matches_full_matrix_law():
    """Law (30): u = Q⁻¹(v − α) with the full decoupling matrix gives the same input."""
    plant = make_plant("panda", "direct")
    rng = np.random.default_rng(11)
    x = random_state(plant, rng)
    lin = Linearizer(plant)
    terms = lin.terms(x)
    v = rng.normal(0, 10.0, 2 * plant.n)
    u = lin.solve(terms, v[:plant.n], v[plant.n:], x)
    u_full = np.linalg.solve(terms.decoupling_matrix(), v - terms.alpha())
    np.testing.assert_allclose(u, u_full, rtol=1e-8, atol=1e-8)


def two_link_refs():
    q_ref = Stack([Sinusoid(0.3, 0.5, 0.0, 0.2), Sinusoid(-0.2, 0.8, 1.0, -0.1)])
    k_ref = Stack([Sinusoid(20.0, 0.4, 0.0, 60.0), Sinusoid(-15.0, 0.7, 0.5, 50.0)])
    return q_ref, k_ref


@pytest.mark.parametrize("model_name", ["direct", "preload", "antagonistic_exponential"])
def test_feedforward_reproduces_references_open_loop(model_name):
    """Sec. III: the feedforward alone, from x_d(0), reproduces q_d and σ_d (1 s, ≤ 1e-6)."""
    plant = make_plant("two_link_planar", model_name)
    q_ref, k_ref = two_link_refs()
    ctrl = FeedforwardController(plant, q_ref, k_ref)
    x0 = initial_state(plant, q_ref, k_ref, 0.0)
    res = simulate(plant, ctrl, duration=1.0, x0=x0, dt=1e-4)
    assert np.max(np.abs(res.q - res.q_des)) <= 1e-6
    assert np.max(np.abs(res.k - res.k_des)) <= 1e-6


def test_feedforward_matches_paper_equations_12_to_16():
    """For k = τ_k the generic inverse dynamics equal eqs. (12), (13), (15), (16) written out."""
    plant = make_plant("two_link_planar", "direct")
    rng = np.random.default_rng(5)
    qd = rng.normal(0, 1, (5, 2))
    kd = np.array([[60.0, 80.0], rng.normal(0, 5, 2), rng.normal(0, 20, 2)])
    ff = compute_feedforward(plant, qd, kd)
    dyn = dynamics_for(plant, backend="reference")
    B = plant.params.motor_inertia
    Dm = plant.params.motor_damping
    Dl = plant.params.link_damping
    q, dq, ddq, d3q, d4q = qd
    # with link friction, "M q̈ + N" below is the link-side torque τ_rb + D_l q̇
    t0 = dyn.time_derivatives(q, dq, ddq, d3q, d4q)
    T0 = t0.tau + Dl * dq                      # M q̈ + N
    T1 = t0.dtau + Dl * ddq                    # M q⁽³⁾ + Ṁ q̈ + Ṅ
    T2 = t0.ddtau - dyn.mass_matrix(q) @ d4q + Dl * d3q   # 2Ṁq⁽³⁾ + M̈q̈ + N̈
    M = dyn.mass_matrix(q)
    K, dK, ddK = kd
    theta = q + T0 / K                                                  # (12)
    dtheta = dq + (T1 - dK / K * T0) / K                                # (13)
    alpha = (M @ d4q + T2 + K * ddq - 2 * dK / K * T1
             - (ddK / K - 2 * dK * dK / K**2) * T0)                     # (16)
    tau = T0 + B / K * alpha + Dm * dtheta                              # (15) + motor friction
    np.testing.assert_allclose(ff.theta, theta, rtol=1e-12)
    np.testing.assert_allclose(ff.dtheta, dtheta, rtol=1e-12)
    np.testing.assert_allclose(ff.tau, tau, rtol=1e-10)
    np.testing.assert_allclose(ff.s, K)
    np.testing.assert_allclose(ff.u_k, ddK)
    np.testing.assert_allclose(ff.tau_k, K)


def test_incompatible_pairs_are_refused():
    """Each FL law names the controller that can linearize the model it cannot."""
    q_ref, k_ref = two_link_refs()
    with pytest.raises(IncompatibleControllerError, match="DynamicFeedbackLinearization"):
        StaticFeedbackLinearization(make_plant("two_link_planar", "direct"), q_ref, k_ref)
    with pytest.raises(IncompatibleControllerError, match="StaticFeedbackLinearization"):
        DynamicFeedbackLinearization(make_plant("two_link_planar", "preload"), q_ref, k_ref)


def test_non_smooth_reference_is_refused():
    """A raw step cannot feed a law that needs q_d⁽⁴⁾."""
    plant = make_plant("two_link_planar", "direct")
    step = Stack([Step(0.0, [(1.0, 0.5)]), Constant(0.0)])
    _, k_ref = two_link_refs()
    with pytest.raises(ReferenceSmoothnessError, match="derivative 4 is needed"):
        DynamicFeedbackLinearization(plant, step, k_ref)


def test_singular_decoupling_raises_with_state():
    """At k = 0 the decoupling matrix (28) is singular: a typed error carrying the state."""
    plant = make_plant("two_link_planar", "direct")
    x = random_state(plant, np.random.default_rng(1))
    x[8:10] = [0.0, 80.0]
    lin = Linearizer(plant)
    with pytest.raises(SingularDecouplingError, match=r"joints \[0\]") as err:
        lin.solve(lin.terms(x), np.zeros(2), np.zeros(2), x, time=0.25)
    np.testing.assert_array_equal(err.value.x, x)
    assert err.value.time == 0.25


def test_stiffness_reference_outside_range_raises():
    """A stiffness reference leaving the model's range is refused by the feedforward."""
    plant = make_plant("two_link_planar", "direct")
    q_ref, _ = two_link_refs()
    k_ref = Stack([Constant(5.0), Constant(50.0)])
    with pytest.raises(StiffnessRangeError, match="must be in"):
        initial_state(plant, q_ref, k_ref)


def test_baseline_tracks_roughly():
    """The motor PD + feedforward baseline tracks (not exactly) and reports its gains."""
    plant = make_plant("two_link_planar", "direct")
    q_ref, k_ref = two_link_refs()
    ctrl = MotorPDController(plant, q_ref, k_ref)
    x0 = initial_state(plant, q_ref, k_ref)
    x0[0] += 0.01
    res = simulate(plant, ctrl, duration=0.5, x0=x0, dt=1e-4)
    assert np.all(np.isfinite(res.q))
    assert np.max(np.abs(res.q[-1] - res.q_des[-1])) < 0.01
    assert ctrl.describe()["kp"] == pytest.approx(list(ctrl.kp))


def test_paper_gains_are_default():
    """Without gains the FL controllers use the Sec. V gains."""
    plant = make_plant("two_link_planar", "direct")
    q_ref, k_ref = two_link_refs()
    ctrl = DynamicFeedbackLinearization(plant, q_ref, k_ref)
    np.testing.assert_allclose(ctrl.gains.position, paper_gains(2).position)


# --------------------------------------------------------------------------------------
# The state a law is called at: a wrong length or a non-finite entry is named as such.
# --------------------------------------------------------------------------------------

#: A bundled scenario (and a controller table replacing its own) for every registered law.
_LAW_SCENARIOS = {"dynamic_fl": ("fig2", None), "static_fl": ("antagonistic", None),
                  "motor_pd": ("fig2_baseline", None),
                  "sampled_data_per_joint": ("fig2_digital_per_joint", None),
                  "sampled_data": ("fig2_digital", None),
                  "feedforward": ("fig2", {"type": "feedforward"})}


def _built_controller(kind: str):
    """The controller of kind ``kind`` and the initial state of its scenario."""
    from vsc.scenario import Scenario, bundled_scenario_path

    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    name, table = _LAW_SCENARIOS[kind]
    data = tomllib.loads(bundled_scenario_path(name).read_text(encoding="utf-8"))
    if table is not None:
        data["controller"] = table
    _, controller, x0, _ = Scenario.from_dict(data).build()
    return controller, x0


def test_every_law_is_covered_by_the_state_checks():
    """The table below names a scenario for each registered controller."""
    from vsc.control import CONTROLLERS

    assert set(_LAW_SCENARIOS) == set(CONTROLLERS)


@pytest.mark.parametrize("kind", sorted(_LAW_SCENARIOS))
def test_a_law_called_at_a_wrong_length_state_names_the_expected_shape(kind):
    """ctrl(t, x0[:4]) raises ShapeError naming the (6n,) length, not a reshape error."""
    controller, x0 = _built_controller(kind)
    n = controller.n
    assert type(controller).name == kind
    for bad in (x0[:4], np.append(x0, 0.0), x0.reshape(6, n)):
        with pytest.raises(ShapeError, match=rf"state x at t = 0.5 s .*expected \({6 * n},\)"):
            controller(0.5, bad)


@pytest.mark.parametrize("kind", sorted(_LAW_SCENARIOS))
def test_a_law_called_at_a_non_finite_state_says_so(kind):
    """A NaN or infinite state entry is a NonFiniteError naming it (not a singular matrix)."""
    controller, x0 = _built_controller(kind)
    for index, value in ((1, np.nan), (len(x0) - 1, np.inf)):
        x = x0.copy()
        x[index] = value
        with pytest.raises(NonFiniteError, match=rf"state x at t = 0 s .*\[{index}\]"):
            controller(0.0, x)
