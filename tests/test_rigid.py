"""Rigid joints in a mixed arm (issue 19): vsc.stiffness.RigidJoint.

Properties, not snapshots: on the 7-joint Panda with joints 1–4 direct and 5–7 rigid the
dynamic FL gives q̈_r = v_r and q⁽⁴⁾_e = v_e (the oracle differentiates the plant's own
link equation with the numpy reference dynamics, and a finite difference along the closed
loop checks its q⁽³⁾); an all-rigid arm's law is Pinocchio's computed torque and its
plant is ``pin.aba``; the rigid joints' slots stay frozen and are logged as NaN; every
controller either handles a rigid joint or refuses it by name.
"""

from __future__ import annotations

import textwrap

import numpy as np
import pinocchio as pin
import pytest
from shared import get_arm

from vsc.control import (
    CoupledSampledDataController,
    DynamicFeedbackLinearization,
    FeedforwardController,
    MotorPDController,
    SampledDataController,
    StaticFeedbackLinearization,
    compute_feedforward,
    initial_state,
)
from vsc.dynamics import dynamics_for
from vsc.exceptions import (
    IncompatibleControllerError,
    ParameterError,
    ScenarioError,
)
from vsc.model import VariableStiffnessArm, VsaParameters, perturbed_plant
from vsc.references import Sinusoid, Stack
from vsc.scenario import Scenario, bundled_scenarios, load_scenario
from vsc.scenario.poles import scenario_poles
from vsc.simulation import simulate
from vsc.simulation.compiled import compiled_control_step
from vsc.stiffness import (
    AntagonisticStiffness,
    ConstantStiffness,
    DirectStiffness,
    PerJointStiffness,
    RigidJoint,
)


def _params(name: str) -> VsaParameters:
    return VsaParameters.from_file(name, get_arm(name).n)


def _device(kind: str, params: VsaParameters, i: int):
    if kind == "rigid":
        return RigidJoint()
    if kind == "direct":
        return DirectStiffness(params.stiffness_min[i], params.stiffness_max[i])
    if kind == "constant":
        return ConstantStiffness(params.stiffness_nominal[i])
    return AntagonisticStiffness(kind, params.motor_inertia[i], params.motor_damping[i])


def mixed_plant(name: str, kinds: list[str], damping: bool = True) -> VariableStiffnessArm:
    params = _params(name)
    model = PerJointStiffness.of([_device(k, params, i) for i, k in enumerate(kinds)])
    return VariableStiffnessArm(get_arm(name), model, params)


PANDA_MIXED = ["direct"] * 4 + ["rigid"] * 3


def references(plant, q0=None):
    low, high = plant.stiffness_bounds()
    q0 = np.zeros(plant.n) if q0 is None else q0
    q_ref = Stack([Sinusoid(amplitude=0.3, frequency=0.5 + 0.1 * i, offset=q0[i] + 0.1 * i)
                   for i in range(plant.n)])
    k_ref = Stack([Sinusoid(amplitude=0.1 * (high[i] - low[i]), frequency=0.3,
                            offset=0.5 * (low[i] + high[i])) for i in range(plant.n)])
    return q_ref, k_ref


def random_state(plant, rng) -> np.ndarray:
    """Random q, q̇; each spring joint's σ inside its range; the rigid slots 0."""
    n = plant.n
    model = plant.stiffness
    rigid = plant.rigid
    low, high = plant.stiffness_bounds()
    q = rng.uniform(-1.0, 1.0, n)
    dq = rng.normal(0.0, 1.0, n)
    inputs = model.stiffness_inputs(n)
    sigma = np.where(inputs, low + (high - low) * rng.uniform(0.2, 0.8, n), 1.0)
    sigma = np.where(inputs | rigid, sigma,
                     model.joint_stiffness(q, q, np.where(rigid, 0.0, model.fixed_slot(n))))
    phi = sigma * rng.normal(0.0, 0.01, n)
    theta, s = model.solve_slots(q, phi, sigma)
    dtheta = np.where(rigid, 0.0, dq + rng.normal(0.0, 0.01, n))
    ds = np.where(inputs, rng.normal(0.0, 0.5, n), 0.0)
    return np.concatenate([q, dq, theta, dtheta, s, ds])


def closed_loop_outputs(plant, controller, t, x):
    """q̈, q⁽³⁾, q⁽⁴⁾ of the plant under the law at (t, x), from the plant's own equations.

    q̈ is the plant's field. Rigid rows: q̈_r = v_r holds identically along the closed loop
    (checked by the caller), so q⁽³⁾_r = v̇_r and q⁽⁴⁾_r = v̈_r, the rates of the outer
    loop's explicit formula. Spring rows: the link equation M q̈ + N + D q̇ + φ = 0,
    differentiated once and twice with the numpy reference dynamics (not the compiled
    series the law uses), with θ̈, s̈ from the plant's field, solved for q⁽³⁾_e, q⁽⁴⁾_e.
    """
    n = plant.n
    rigid, e = plant.rigid, ~plant.rigid
    u = controller(t, x)
    xdot = plant.derivative(t, x, u)
    q, dq, th, dth, s, ds = (x[i * n:(i + 1) * n] for i in range(6))
    ddq, ddth, dds = xdot[n:2 * n], xdot[3 * n:4 * n], xdot[5 * n:]
    qd = controller.q_ref.evaluate(t, 4)
    kp, kd = controller.gains.rigid_position().T
    v = qd[2] + kd * (qd[1] - dq) + kp * (qd[0] - q)
    dv = qd[3] + kd * (qd[2] - v) + kp * (qd[1] - dq)
    ddv = qd[4] + kd * (qd[3] - dv) + kp * (qd[2] - v)
    D = plant.link_friction
    f0, f1, f2 = plant.stiffness.f(np.where(rigid, 1.0, s))
    g0, g1, g2, _ = plant.stiffness.g(q - th)
    dd, ddd = dq - dth, ddq - ddth
    dphi = f0 * g1 * dd + f1 * g0 * ds
    phi_dd = (f0 * g1 * ddd + f1 * g0 * dds + f0 * g2 * dd**2 + 2 * f1 * g1 * dd * ds
              + f2 * g0 * ds**2)
    oracle = dynamics_for(plant.model, backend="reference")
    M = oracle.mass_matrix(q)
    Mee = M[np.ix_(e, e)]
    d3q = np.where(rigid, dv, 0.0)
    d4q = np.where(rigid, ddv, 0.0)
    drift = oracle.time_derivatives(q, dq, ddq, d3q, d4q)
    d3q[e] = np.linalg.solve(Mee, -(drift.dtau[e] + D[e] * ddq[e] + dphi[e]))
    drift = oracle.time_derivatives(q, dq, ddq, d3q, d4q)
    d4q[e] = np.linalg.solve(Mee, -(drift.ddtau[e] + D[e] * d3q[e] + phi_dd[e]))
    return u, xdot, v, ddq, d3q, d4q


def test_panda_mixed_dynamic_fl_linearizes_exactly():
    """q̈_r − v_r and q⁽⁴⁾_e − v_e ≤ 1e-8 relative at random states and times (Panda)."""
    plant = mixed_plant("panda", PANDA_MIXED)
    q_ref, k_ref = references(plant)
    controller = DynamicFeedbackLinearization(plant, q_ref, k_ref)
    rigid = plant.rigid
    rng = np.random.default_rng(3)
    for _ in range(3):
        x = random_state(plant, rng)
        t = float(rng.uniform(0.0, 3.0))
        u, xdot, v, ddq, d3q, d4q = closed_loop_outputs(plant, controller, t, x)
        assert np.max(np.abs(ddq[rigid] - v[rigid])) <= 1e-8 * max(1.0, np.abs(v).max())
        # the spring joints' v_e: the outer loop (35) on the oracle's z = [q, q̇, q̈, q⁽³⁾]
        qd = q_ref.evaluate(t, 4)
        z = np.stack([x[:7], x[7:14], ddq, d3q])
        v_e = qd[4] + np.einsum("ij,ji->i", controller.gains.position, qd[:4] - z)
        scale = max(1.0, np.abs(v_e).max())
        assert np.max(np.abs(d4q - v_e)[~rigid]) <= 1e-8 * scale, (d4q, v_e)
        # the law's own Ψ: its q⁽³⁾ is the closed loop's (finite difference along the flow)
        flow = xdot

        def jerk(h):
            a = plant.derivative(t + h, x + h * flow, controller(t + h, x + h * flow))
            b = plant.derivative(t - h, x - h * flow, controller(t - h, x - h * flow))
            return (a[7:14] - b[7:14]) / (2 * h)

        fd = (4 * jerk(5e-5) - jerk(1e-4)) / 3
        assert np.max(np.abs(fd - d3q)) <= 1e-5 * max(1.0, np.abs(d3q).max()), (fd, d3q)
        assert np.all(xdot[14:][np.tile(rigid, 4)] == 0.0)  # θ, θ̇, s, ṡ frozen
        assert np.all(u[7:][rigid] == 0.0)


@pytest.mark.parametrize("form", ["per joint", "single"])
def test_all_rigid_panda_is_computed_torque_and_aba(form):
    """Every joint rigid: static FL = rnea(q, q̇, q̈_d + K_d ė + K_p e) + D q̇, plant = aba."""
    params = _params("panda")
    model = (RigidJoint() if form == "single"
             else PerJointStiffness.of([RigidJoint() for _ in range(7)]))
    plant = VariableStiffnessArm(get_arm("panda"), model, params)
    assert plant.rigid.all()
    q_ref, _ = references(plant)
    controller = StaticFeedbackLinearization(plant, q_ref, None)
    pm = get_arm("panda").model.copy()
    pm.armature = np.array(pm.armature) + params.motor_inertia
    data = pm.createData()
    D = params.link_damping + params.motor_damping
    kp, kd = controller.gains.rigid_position().T
    rng = np.random.default_rng(5)
    for _ in range(3):
        x = np.concatenate([rng.uniform(-1, 1, 7), rng.normal(0, 1, 7), np.zeros(28)])
        t = float(rng.uniform(0.0, 3.0))
        q, dq = x[:7], x[7:14]
        qd = q_ref.evaluate(t, 2)
        a = qd[2] + kd * (qd[1] - dq) + kp * (qd[0] - q)
        tau = pin.rnea(pm, data, q, dq, a) + D * dq
        u = controller(t, x)
        np.testing.assert_allclose(u[:7], tau, rtol=1e-12, atol=1e-12 * np.abs(tau).max())
        assert np.all(u[7:] == 0.0)
        xdot = plant.derivative(t, x, u)
        ddq = pin.aba(pm, data, q, dq, u[:7] - D * dq)
        np.testing.assert_allclose(xdot[7:14], ddq, rtol=1e-12, atol=1e-12 * np.abs(ddq).max())
        np.testing.assert_allclose(xdot[7:14], a, rtol=1e-9, atol=1e-9 * np.abs(a).max())
        assert np.all(xdot[14:] == 0.0)


def _short_run(plant, controller, x0, duration=0.06, **kw):
    return simulate(plant, controller, duration=duration, x0=x0, dt=1e-3, **kw)


def test_panda_mixed_tracks_and_logs_nan_for_the_rigid_joints():
    """From x_d(0): ≤ 1e-8 rad and ≤ 1e-6 N m/rad; θ, k, τ_k, k_des of rigid joints NaN."""
    plant = mixed_plant("panda", PANDA_MIXED)
    q_ref, k_ref = references(plant, np.array([0, -0.785, 0, -2.356, 0, 1.571, 0.785]))
    controller = DynamicFeedbackLinearization(plant, q_ref, k_ref)
    run = _short_run(plant, controller, initial_state(plant, q_ref, k_ref))
    rigid = plant.rigid
    assert np.max(np.abs(run.q - run.q_des)) <= 1e-8
    assert np.max(np.abs(run.k - run.k_des)[:, ~rigid]) <= 1e-6
    for name in ("theta", "dtheta", "k", "dk", "s", "ds", "tau_k", "k_des"):
        arr = getattr(run, name)
        assert np.all(np.isnan(arr[:, rigid])), name
        assert np.all(np.isfinite(arr[:, ~rigid])), name
    assert np.all(run.u_k[:, rigid] == 0.0) and np.all(np.isfinite(run.tau))
    assert run.meta["plant"]["joint_stiffness_kinds"] == ["variable"] * 4 + ["rigid"] * 3
    assert run.meta["backend"] == "compiled"


def test_decoupling_other_stiffness_reference_leaves_q_unchanged():
    """Same q_d, another σ_d, from a perturbed start: q differs by ≤ 1e-8 rad.

    The start moves q, q̇ of every joint and θ, θ̇ of the spring joints by as much, so the
    elastic torque φ = k (q − θ) and its rate, hence q̈ and q⁽³⁾, are those of the nominal
    start for either stiffness: both runs begin with the same output error.
    """
    plant = mixed_plant("panda", PANDA_MIXED)
    q_ref, k_ref = references(plant, np.array([0, -0.785, 0, -2.356, 0, 1.571, 0.785]))
    low, high = plant.stiffness_bounds()
    other = Stack([Sinusoid(amplitude=0.2 * (high[i] - low[i]), frequency=1.3,
                            offset=0.4 * (low[i] + high[i])) for i in range(7)])
    runs = []
    for ref in (k_ref, other):
        x0 = initial_state(plant, q_ref, ref)
        dq0, ddq0 = 0.003 * np.arange(1, 8) / 7, np.full(7, -0.01)
        x0[:7] += dq0
        x0[7:14] += ddq0
        x0[14:21] += np.where(plant.rigid, 0.0, dq0)
        x0[21:28] += np.where(plant.rigid, 0.0, ddq0)
        runs.append(_short_run(plant, DynamicFeedbackLinearization(plant, q_ref, ref), x0,
                               duration=0.05))
    assert np.max(np.abs(runs[0].k - runs[1].k)[:, :4]) > 10.0  # the stiffness did differ
    assert np.max(np.abs(runs[0].q - runs[1].q)) <= 1e-8


# ------------------------------------------------------------------ the controller matrix
TWO_LINK = {
    "rigid+direct": ["rigid", "direct"],
    "rigid+exponential": ["exponential", "rigid"],
    "rigid+constant": ["rigid", "constant"],
    "rigid+rigid": ["rigid", "rigid"],
}
#: (arm, controller) → None (runs and tracks) or the text of the refusal.
MATRIX = [
    ("rigid+direct", DynamicFeedbackLinearization, None),
    ("rigid+direct", StaticFeedbackLinearization, "DynamicFeedbackLinearization"),
    ("rigid+exponential", StaticFeedbackLinearization, None),
    ("rigid+exponential", DynamicFeedbackLinearization, "StaticFeedbackLinearization"),
    ("rigid+constant", StaticFeedbackLinearization, None),
    ("rigid+rigid", StaticFeedbackLinearization, None),
    ("rigid+rigid", DynamicFeedbackLinearization, "StaticFeedbackLinearization"),
    ("rigid+direct", FeedforwardController, None),
    ("rigid+exponential", MotorPDController, None),
    ("rigid+constant", MotorPDController, None),
    ("rigid+direct", SampledDataController, "rigid joints"),
    ("rigid+exponential", CoupledSampledDataController, "rigid joints"),
]


@pytest.mark.parametrize("arm,law,refusal", MATRIX,
                         ids=[f"{a}-{law.__name__}" for a, law, _ in MATRIX])
def test_every_controller_runs_or_refuses_a_rigid_joint(arm, law, refusal):
    plant = mixed_plant("two_link_planar", TWO_LINK[arm])
    q_ref, k_ref = references(plant)
    k_ref = k_ref if plant.stiffness.has_stiffness_input else None
    kwargs = {"control_period": 1e-3} if "Sampled" in law.__name__ else {}
    if refusal is not None:
        with pytest.raises(IncompatibleControllerError, match=refusal):
            law(plant, q_ref, k_ref, **kwargs)
        return
    controller = law(plant, q_ref, k_ref, **kwargs)
    x0 = initial_state(plant, q_ref, k_ref)
    run = _short_run(plant, controller, x0, duration=0.1)
    assert np.max(np.abs(run.q - run.q_des)) <= 1e-8
    rigid = plant.rigid
    assert np.all(np.isnan(run.theta[:, rigid])) and np.all(np.isnan(run.k[:, rigid]))
    if plant.stiffness.has_stiffness_input:
        variable = plant.stiffness.stiffness_inputs(2)
        assert np.max(np.abs(run.k - run.k_des)[:, variable]) <= 1e-4


def test_feedforward_of_a_rigid_joint_is_its_rnea_row_and_satisfies_the_plant():
    """τ_d = rnea(q_d, q̇_d, q̈_d)_r + (D_l + D_m) q̇_d,r; ẋ_d = f(x_d, u_d)."""
    plant = mixed_plant("panda", PANDA_MIXED)
    q_ref, k_ref = references(plant)
    params = plant.params
    pm = get_arm("panda").model.copy()
    pm.armature = np.array(pm.armature) + np.where(plant.rigid, params.motor_inertia, 0.0)
    rigid = plant.rigid

    def nominal(t):
        return compute_feedforward(plant, q_ref.evaluate(t, 4), k_ref.evaluate(t, 2))

    t, h = 0.7, 1e-5
    ff = nominal(t)
    qd = q_ref.evaluate(t, 2)
    tau = pin.rnea(pm, pm.createData(), qd[0], qd[1], qd[2]) + (
        params.link_damping + params.motor_damping) * qd[1]
    np.testing.assert_allclose(ff.tau[rigid], tau[rigid], rtol=1e-12)
    assert np.all(ff.state()[14:][np.tile(rigid, 4)] == 0.0) and np.all(ff.u_k[rigid] == 0)
    rate = (nominal(t + h).state() - nominal(t - h).state()) / (2 * h)
    xdot = plant.derivative(t, ff.state(), ff.input())
    np.testing.assert_allclose(xdot, rate, rtol=1e-6, atol=1e-6 * np.abs(rate).max())


def test_time_scaling_of_a_mixed_panda_uses_the_rigid_joints_rnea_torque():
    """λ on panda_mixed: the smallest that fits, its rigid peaks those of pin.rnea.

    The limit lies between the static (gravity) peak and the λ = 1 peak, so λ > 1 binds;
    λ (1 − 1e-3) exceeds it; the compiled peaks of the rigid joints are the maxima over the
    slowed grid of rnea(q_d, q̇_d, q̈_d)_r + (D_l + D_m) q̇_d,r with the rotors as armature.
    """
    from vsc.references import TimeScaled
    from vsc.simulation.integrators import sample_grid
    from vsc.simulation.time_scaling import feedforward_peaks, find_time_scale

    plant = mixed_plant("panda", PANDA_MIXED)
    q_ref, k_ref = references(plant)
    duration, period = 0.5, 2e-3
    fast = feedforward_peaks(plant, q_ref, k_ref, sample_grid(0.0, duration, period))[0]
    slow = feedforward_peaks(plant, q_ref, k_ref, sample_grid(0.0, 50 * duration, period),
                             50.0)[0]
    assert fast.max() > 1.01 * slow.max()  # the motion adds torque beyond gravity's
    limit = 0.5 * (fast.max() + slow.max())
    scale = find_time_scale(plant, q_ref, k_ref, duration, period, limit)
    assert scale.factor > 1.0 and scale.peak_tau.max() <= limit
    slower = scale.factor * (1 - 1e-3)
    grid = sample_grid(0.0, slower * duration, period)
    assert feedforward_peaks(plant, q_ref, k_ref, grid, slower)[0].max() > limit
    params, rigid = plant.params, plant.rigid
    pm = get_arm("panda").model.copy()
    pm.armature = np.array(pm.armature) + np.where(rigid, params.motor_inertia, 0.0)
    data = pm.createData()
    q_s = TimeScaled(q_ref, scale.factor)
    grid = sample_grid(0.0, scale.factor * duration, period)
    torque = np.array([pin.rnea(pm, data, qd[0], qd[1], qd[2])
                       + (params.link_damping + params.motor_damping) * qd[1]
                       for qd in (q_s.evaluate(t, 2) for t in grid)])
    np.testing.assert_allclose(scale.peak_tau[rigid], np.abs(torque[:, rigid]).max(axis=0),
                               rtol=1e-12)


# ------------------------------------------------------------------ plant and backends
def test_rigid_slots_must_be_zero_and_the_error_names_the_joint():
    plant = mixed_plant("panda", PANDA_MIXED)
    q_ref, k_ref = references(plant)
    x0 = initial_state(plant, q_ref, k_ref)
    x0[2 * 7 + 5] = 0.1  # θ of panda_joint6
    with pytest.raises(ParameterError, match="panda_joint6"):
        plant.check_state(x0)
    with pytest.raises(ParameterError, match="panda_joint6"):
        simulate(plant, DynamicFeedbackLinearization(plant, q_ref, k_ref), duration=0.01,
                 x0=x0, dt=1e-3)


def _assert_backends_agree(fast, slow, rtol=1e-12):
    """Every logged array of the compiled run equals the Python run's to rtol (NaN alike)."""
    np.testing.assert_array_equal(fast.t, slow.t)
    for name in ("q", "dq", "theta", "dtheta", "k", "dk", "s", "ds", "tau", "tau_k", "u_k",
                 "q_des", "k_des"):
        a, b = getattr(fast, name), getattr(slow, name)
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=name)
        if np.isnan(b).all():
            continue
        scale = max(np.nanmax(np.abs(b)), 1e-300)
        assert np.nanmax(np.abs(a - b)) <= rtol * scale, (name, np.nanmax(np.abs(a - b)))


BACKEND_CASES = [
    ("panda", PANDA_MIXED, DynamicFeedbackLinearization),
    ("two_link_planar", ["exponential", "rigid"], StaticFeedbackLinearization),
    ("two_link_planar", ["rigid", "constant"], MotorPDController),
    ("two_link_planar", ["rigid", "direct"], FeedforwardController),
    ("two_link_planar", ["rigid", "rigid"], StaticFeedbackLinearization),
]


@pytest.mark.parametrize("name,kinds,law", BACKEND_CASES,
                         ids=[f"{n}-{'+'.join(k)}-{law.__name__}" for n, k, law in BACKEND_CASES])
def test_compiled_backend_runs_rigid_joints_as_python_does(name, kinds, law):
    """From a perturbed start (q, q̇ of every joint, θ of the springs): ≤ 1e-12 relative."""
    plant = mixed_plant(name, kinds)
    q_ref, k_ref = references(plant)
    k_ref = k_ref if plant.stiffness.has_stiffness_input else None
    controller = law(plant, q_ref, k_ref)
    rng = np.random.default_rng(2)
    n = plant.n
    x0 = initial_state(plant, q_ref, k_ref)
    x0[:n] += rng.normal(0.0, 0.005, n)
    x0[n:2 * n] += rng.normal(0.0, 0.01, n)
    x0[2 * n:3 * n] += np.where(plant.rigid, 0.0, rng.normal(0.0, 0.0005, n))
    runs = [_short_run(plant, controller, x0, duration=0.04, backend=b)
            for b in ("compiled", "python")]
    assert runs[0].meta["backend"] == "compiled"
    _assert_backends_agree(*runs)


def test_an_all_rigid_arm_of_one_model_runs_compiled():
    plant = VariableStiffnessArm(get_arm("two_link_planar"), RigidJoint(),
                                 _params("two_link_planar"))
    q_ref, _ = references(plant)
    controller = StaticFeedbackLinearization(plant, q_ref, None)
    x0 = initial_state(plant, q_ref, None)
    x0[:2] += 0.01
    runs = [_short_run(plant, controller, x0, duration=0.04, backend=b)
            for b in ("compiled", "python")]
    _assert_backends_agree(*runs)


def test_rigid_armature_and_friction_and_perturbed_copy():
    """B_r is armature (once, also in a perturbed copy); D_m,r adds to the link friction."""
    plant = mixed_plant("panda", PANDA_MIXED)
    params = plant.params
    base = np.array(get_arm("panda").model.armature)
    np.testing.assert_array_equal(np.array(plant.model.armature),
                                  base + np.where(plant.rigid, params.motor_inertia, 0.0))
    np.testing.assert_array_equal(np.array(get_arm("panda").model.armature), base)
    np.testing.assert_array_equal(plant.link_friction, params.link_damping
                                  + np.where(plant.rigid, params.motor_damping, 0.0))
    scaled = perturbed_plant(plant, motor_inertia=2.0)
    np.testing.assert_allclose(np.array(scaled.model.armature),
                               base + np.where(plant.rigid, 2.0 * params.motor_inertia, 0.0))


def test_energy_of_an_all_rigid_arm_without_friction_is_conserved():
    """ẋ of an all-rigid arm with τ = 0, no friction: the energy (½ B q̇² included) holds."""
    params = _params("two_link_planar")
    import dataclasses

    params = dataclasses.replace(params, link_damping=np.zeros(2), motor_damping=np.zeros(2))
    plant = VariableStiffnessArm(get_arm("two_link_planar"), RigidJoint(), params)
    x = np.concatenate([[0.3, -0.5], [1.0, -0.7], np.zeros(8)])
    xdot = plant.derivative(0.0, x, np.zeros(4))
    h = 1e-6
    rate = (plant.energy(x + h * xdot) - plant.energy(x - h * xdot)) / (2 * h)
    assert abs(rate) <= 1e-6 * max(1.0, plant.energy(x))


# ------------------------------------------------------------------ scenarios
def test_panda_mixed_is_bundled_with_rigid_wrist():
    assert "panda_mixed" in bundled_scenarios()
    plant = load_scenario("panda_mixed").build_plant()
    assert plant.stiffness.joint_stiffness_kinds(7) == ("variable",) * 4 + ("rigid",) * 3
    assert plant.rigid.tolist() == [False] * 4 + [True] * 3


def _scenario(tmp_path, stiffness: str, refs_k: bool = True) -> Scenario:
    k = "\n[references.k]\ntype = \"constant\"\nvalue = 300.0\n" if refs_k else ""
    text = textwrap.dedent("""
        name = "t"
        [robot]
        source = "two_link_planar"
        [controller]
        type = "motor_pd"
        [references.q]
        type = "constant"
        value = 0.1
        [simulation]
        duration = 0.01
        """) + stiffness + k
    path = tmp_path / "t.toml"
    path.write_text(text)
    return load_scenario(path)


def test_scenario_rigid_by_urdf_name_by_index_and_alone(tmp_path):
    names = get_arm("two_link_planar").joint_names
    by_name = _scenario(tmp_path, f"[stiffness]\nmodel = \"direct\"\n"
                        f"[stiffness.joints.{names[1]}]\nmodel = \"rigid\"\n")
    assert by_name.build_plant().rigid.tolist() == [False, True]
    by_index = _scenario(tmp_path, "[stiffness]\nmodel = \"direct\"\n"
                         "[stiffness.joints.0]\nmodel = \"rigid\"\n")
    assert by_index.build_plant().rigid.tolist() == [True, False]
    alone = _scenario(tmp_path, "[stiffness]\nmodel = \"rigid\"\n", refs_k=False)
    alone = alone.with_simulation(dt=1e-3)  # no spring: no fastest elastic mode to pick dt
    plant, controller, x0, options = alone.build()
    assert plant.rigid.all()
    run = simulate(plant, controller, x0=x0, **options)
    assert np.max(np.abs(run.q - run.q_des)) <= 1e-8


def test_scenario_errors_name_the_joint(tmp_path):
    with pytest.raises(ScenarioError, match=r"no joint 'wrist'.*\['"):
        _scenario(tmp_path, "[stiffness]\nmodel = \"direct\"\n"
                  "[stiffness.joints.wrist]\nmodel = \"rigid\"\n").build_plant()
    with pytest.raises(ScenarioError, match=r"stiffness\.joints\.0\.k\]: unknown key 'k'"):
        _scenario(tmp_path, "[stiffness]\nmodel = \"direct\"\n[stiffness.joints.0]\n"
                  "model = \"rigid\"\nk = 3.0\n").build_plant()


def test_the_3d_view_draws_panda_mixed_with_rigid_cubes():
    """A short panda_mixed run: cubes at joints 5–7, spheres coloured by σ at joints 1–4."""
    from vsc.viewer.animation import build_recorded_scene

    plant, controller, x0, options = load_scenario("panda_mixed").with_simulation(
        duration=0.02).build()
    run = simulate(plant, controller, x0=x0, **options)
    scene, vis = build_recorded_scene(run, fps=100.0)
    paths = {it.path: it.kind for it in scene.items}
    names = scene.joint_names
    assert all(paths.get(f"rigid/{names[i]}") == "rigid" for i in (4, 5, 6))
    assert not any(f"stiffness/{names[i]}" in paths for i in (4, 5, 6))
    assert all(f"stiffness/{names[i]}" in paths for i in range(4))
    radii = scene.marker_radii(run.k[-1])
    assert np.all(radii[4:] == 0.0) and np.all(radii[:4] > 0.0)
    assert "panda_joint5, panda_joint6, panda_joint7" in vis.window.overlay_html



def _panda_mixed_with(controller: dict) -> Scenario:
    data = dict(load_scenario("panda_mixed").data)
    data["controller"] = {**data["controller"], **controller}
    return Scenario.from_dict(data)


RIGID_POLES = {
    "one pair for all": (["-6+3j", "-6-3j"], [[-6 + 3j, -6 - 3j]] * 3),
    "per joint": ([[-8.0, -8.0]] * 4 + [[-10.0, -20.0], ["-5+4j", "-5-4j"], [-3.0, -30.0]],
                  [[-10, -20], [-5 + 4j, -5 - 4j], [-3, -30]]),
}


@pytest.mark.parametrize("backend", ["python", "compiled"])
@pytest.mark.parametrize("form", sorted(RIGID_POLES))
def test_rigid_poles_key_sets_the_rigid_joints_error_dynamics(form, backend):
    """``[controller] rigid_poles``: the closed loop's rigid error has exactly those poles.

    At random perturbed states and times of panda_mixed, the true plant's q̈ under the law
    gives each rigid joint's ë, e, ė; a least-squares fit ë = −K_p e − K_d ė over the
    states and the eigenvalues of [[0, 1], [−K_p, −K_d]] recover the given poles.
    """
    value, expected = RIGID_POLES[form]
    plant, controller, _, _ = _panda_mixed_with({"rigid_poles": value}).build()
    step = compiled_control_step(plant, controller) if backend == "compiled" else None
    rng = np.random.default_rng(7)
    n, rigid = plant.n, np.flatnonzero(plant.rigid)
    rows = []
    for _ in range(6):
        x = random_state(plant, rng)
        t = float(rng.uniform(0.0, 5.0))
        qd, kd = controller.reference_derivatives(t)
        u = controller(t, x) if step is None else step.evaluate(x, qd, kd)
        ddq = plant.derivative(t, x, u)[n:2 * n]
        rows.append(np.stack([qd[0] - x[:n], qd[1] - x[n:2 * n], qd[2] - ddq]))
    e, de, dde = np.moveaxis(np.array(rows), 1, 0)
    for k, j in enumerate(rigid):
        (kp, kv), *_ = np.linalg.lstsq(np.stack([e[:, j], de[:, j]], axis=1), -dde[:, j],
                                       rcond=None)
        poles = np.sort_complex(np.linalg.eigvals([[0.0, 1.0], [-kp, -kv]]))
        want = np.sort_complex(np.asarray(expected[k], dtype=complex))
        assert np.max(np.abs(poles - want)) <= 1e-6 * np.max(np.abs(want))


@pytest.mark.parametrize("controller,match", [
    ({"rigid_poles": [-8.0]}, r"list of 2 poles"),
    ({"rigid_poles": [8.0, -8.0]}, r"\[8\.0, -8\.0\]: every pole .* negative real part"),
    ({"rigid_poles": ["-3+1j", "-3+2j"]}, r"'-3\+2j'\]: two real poles .*conjugates"),
    ({"rigid_poles": "fast"}, r"list of 2 poles .* got 'fast'"),
    ({"type": "motor_pd", "gains": None, "rigid_poles": [-8.0, -8.0]},
     r"'motor_pd' has no outer-loop gains"),
])
def test_rigid_poles_key_refuses_bad_values_naming_key_and_value(controller, match):
    """A bad ``rigid_poles`` is a ScenarioError at ``controller.rigid_poles`` with the value."""
    controller = {k: v for k, v in controller.items() if v is not None}
    data = dict(load_scenario("panda_mixed").data)
    table = {k: v for k, v in data["controller"].items()
             if not (controller.get("type") == "motor_pd" and k == "gains")}
    data["controller"] = {**table, **controller}
    with pytest.raises(ScenarioError, match=match) as info:
        Scenario.from_dict(data)
    assert info.value.key == "controller.rigid_poles"


def test_rigid_poles_key_needs_a_rigid_joint_and_n_rows():
    """On an arm without rigid joints, or with a wrong number of rows, the build refuses."""
    data = dict(load_scenario("panda").data)
    data["controller"] = {**data["controller"], "rigid_poles": [-8.0, -8.0]}
    with pytest.raises(ScenarioError, match=r"no rigid joint") as info:
        Scenario.from_dict(data).build()
    assert info.value.key == "controller.rigid_poles"
    with pytest.raises(ScenarioError, match=r"3 lists of poles .* 7 joints"):
        _panda_mixed_with({"rigid_poles": [[-8.0, -8.0]] * 3}).build()


def test_poles_of_panda_mixed_leave_out_the_frozen_rigid_slots():
    """``vsc poles`` on an arm with rigid joints: their θ, θ̇, s, ṡ are no modes.

    Those 12 slots of panda_mixed (sampled, 1 ms) are left out of the eigenvalues and
    their Jacobian columns are the identity's (not a perturbation the plant would
    refuse): no eigenvalue sits at |z| = 1, where the frozen slots put some before (a
    spectral radius of exactly 1), and the loop is locally stable.
    """
    scenario = load_scenario("panda_mixed").with_simulation(mode="sampled",
                                                            control_period=1e-3)
    report = scenario_poles(scenario, at=0.0)
    n = 7
    rigid = np.arange(4, 7)
    slots = np.concatenate([k * n + rigid for k in (2, 3, 4, 5)])
    assert set(slots.tolist()) <= set(report.fixed_states.tolist())
    assert np.array_equal(report.jacobian[:, slots], np.eye(report.jacobian.shape[0])[:, slots])
    assert report.eigenvalues.size == 6 * n - slots.size
    assert np.count_nonzero(np.abs(np.abs(report.eigenvalues) - 1.0) <= 1e-6) == 0
    assert report.spectral_radius < 1.0
