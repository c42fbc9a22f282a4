"""The coupled sampled-data controller (``sampled_data``): design kernels and the bound.

The design's pieces are checked against independent references (``scipy.linalg.expm``,
``scipy.linalg.solve_discrete_are``, central differences of the plant's vector field);
the stability claim on the TRUE plant: the eigenvalues of the linearized one-sample map
(:func:`vsc.simulation.analysis.closed_loop_poles`) at seeded random set-points on the
two-link arm (k at min, mid, max), the Panda and the UR5, outside the stiffness loop
within |z| ≤ e^{−20 T}, the stiffness loop's equal to the designed ones to 1 %; then
short closed-loop runs of the issue-16 table rows.
"""

import numpy as np
import pytest
import scipy.linalg
from shared import direct_plant

from vsc.control import (
    CONTROLLERS,
    CoupledSampledDataController,
    SampledDataController,
    initial_state,
)
from vsc.control import _sampled_data_kernels as K
from vsc.control.coupled_design import design_gains, linearize_chain, zoh_model
from vsc.exceptions import ControlModeError, ParameterError
from vsc.model import VariableStiffnessArm, perturbed_plant
from vsc.references import Sinusoid
from vsc.references.analytic import Constant
from vsc.scenario import Scenario, load_scenario
from vsc.simulation import simulate
from vsc.simulation.analysis import closed_loop_poles
from vsc.simulation.compiled import compiled_control_step, compiled_laws, unsupported_reason
from vsc.stiffness import AntagonisticStiffness, ConstantStiffness, PreloadMechanism

T = 1e-3
BOUND = np.exp(-20.0 * T)
PANDA_POSE = [0.6, -0.3, 0.4, -1.8, 0.3, 1.9, 0.3]


def random_poses(plant, rng, count):
    low = np.maximum(plant.model.lowerPositionLimit, -np.pi)
    high = np.minimum(plant.model.upperPositionLimit, np.pi)
    return [low + (high - low) * rng.random(plant.n) for _ in range(count)]


def check_bound(plant, q, k):
    """Every eigenvalue outside the stiffness loop within e^{−20T}; stiffness ones to 1 %."""
    c = CoupledSampledDataController(plant, Constant(q), Constant(k), T)
    report = closed_loop_poles(plant, c, control_period=T)
    assert np.all(np.abs(report.others) <= BOUND), (q, k, report.slowest_rate)
    assert report.stiffness_mismatch() <= 1e-2, (q, k, report.stiffness_mismatch())
    return report


# ------------------------------------------------------------------------------ design pieces
@pytest.mark.parametrize("seed", range(3))
def test_zoh_model_matches_scipy_expm(seed):
    """Φ, Γ, Γ₁ from the balanced nb_expm equal scipy.linalg.expm of the generator."""
    rng = np.random.default_rng(seed)
    m, k = 8, 2
    A = rng.standard_normal((m, m)) * np.logspace(0, 4, m)[:, None]
    B = rng.standard_normal((m, k)) * 1e3
    Phi, Gam, Gam1 = zoh_model(A, B, T)
    G = np.zeros((m + 2 * k, m + 2 * k))
    G[:m, :m], G[:m, m:m + k], G[m:m + k, m + k:] = A, B, np.eye(k)
    E = scipy.linalg.expm(G * T)
    for got, want in ((Phi, E[:m, :m]), (Gam, E[:m, m:m + k]), (Gam1, E[:m, m + k:])):
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12 * np.abs(want).max())


@pytest.mark.parametrize("seed", range(3))
def test_dare_by_doubling_matches_scipy(seed):
    """nb_dare's X solves the DARE as scipy.linalg.solve_discrete_are does."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((6, 6)) * 0.6
    B = rng.standard_normal((6, 2))
    Q = np.diag(rng.random(6) + 0.1)
    R = np.diag(rng.random(2) + 0.5)
    X, ok = K.nb_dare(A, B @ np.linalg.solve(R, B.T), Q, 1e-14, 60)
    ref = scipy.linalg.solve_discrete_are(A, B, Q, R)
    assert ok
    np.testing.assert_allclose(X, ref, rtol=1e-8, atol=1e-10 * np.abs(ref).max())


@pytest.mark.parametrize("name", ["two_link_planar", "panda"])
def test_chain_linearization_matches_the_vector_field(name):
    """A, B of (q, q̇, θ, θ̇) equal central differences of plant.derivative at random x."""
    plant = direct_plant(name)
    n = plant.n
    rng = np.random.default_rng(3)
    low, high = plant.stiffness_bounds()
    q = rng.uniform(-1.0, 1.0, n)
    x = np.concatenate([q, rng.uniform(-1, 1, n), q + 0.01 * rng.uniform(-1, 1, n),
                        rng.uniform(-1, 1, n), 0.5 * (low + high), np.zeros(n)])
    u = np.concatenate([rng.uniform(-1, 1, n), np.zeros(n)])
    A, B = linearize_chain(plant, x)
    Afd = np.empty((4 * n, 4 * n))
    for j in range(4 * n):
        h = 1e-6
        dx = np.zeros(6 * n)
        dx[j] = h
        diff = plant.derivative(0, x + dx, u) - plant.derivative(0, x - dx, u)
        Afd[:, j] = diff[:4 * n] / (2 * h)
    np.testing.assert_allclose(A, Afd, rtol=1e-6, atol=1e-6 * np.abs(Afd).max())
    du = np.zeros(2 * n)
    du[0] = 1.0
    np.testing.assert_allclose(B[:, 0], (plant.derivative(0, x, u + du)
                                         - plant.derivative(0, x, u))[:4 * n], rtol=1e-9)


def test_prescribed_degree_of_stability_on_the_design_model(two_link):
    """Whatever the weights, the design model's closed loop has |z| < e^{−αT}."""
    c = CoupledSampledDataController(two_link, Constant([0.2, 0.4]), Constant([30.0, 300.0]),
                                     T)
    x = initial_state(two_link, c.q_ref, c.k_ref)
    Phi, Gam, _ = zoh_model(*linearize_chain(two_link, x), T)
    for alpha, scale in ((20.0, 1e-6), (30.0, 1.0), (60.0, 1e3)):
        Q = scale * np.eye(10)
        _, poles = design_gains(Phi, Gam, T, alpha, Q, np.eye(2))
        assert np.max(np.abs(poles)) < np.exp(-alpha * T)


# ------------------------------------------------------------------------------ the bound
@pytest.mark.parametrize("level", ["min", "mid", "max"])
def test_bound_two_link_random_poses(two_link, level):
    """Two-link arm, 10 seeded random poses, k at the range's min / mid / max."""
    low, high = two_link.stiffness_bounds()
    k = {"min": low, "mid": 0.5 * (low + high), "max": high}[level]
    for q in random_poses(two_link, np.random.default_rng(16), 10):
        check_bound(two_link, q, k)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_bound_panda_and_ur5(name):
    """Panda and UR5 (hypothetical VSA files): neutral and 5 seeded random poses."""
    plant = direct_plant(name)
    k = plant.params.stiffness_nominal
    rng = np.random.default_rng(20)
    for q in [np.zeros(plant.n)] + random_poses(plant, rng, 5):
        check_bound(plant, q, k)


def test_bound_at_the_issue_panda_pose_where_the_per_joint_design_is_unstable(panda):
    """At the issue's Panda pose the per-joint design is unstable (+3.6 1/s); this is not."""
    k = [1500.0] * 4 + [500.0] * 3
    report = check_bound(panda, PANDA_POSE, k)
    assert report.slowest_rate <= -40.0
    old = SampledDataController(panda, Constant(PANDA_POSE), Constant(k), T)
    assert closed_loop_poles(panda, old, control_period=T).slowest_rate > 3.0


@pytest.mark.parametrize("name", ["preload", "exponential", "quadratic", "cubic"])
def test_bound_every_stiffness_model(two_link, name):
    """Second-order (preload) and antagonistic joints: the bound at two set-points."""
    params = two_link.params
    if name == "preload":
        model = PreloadMechanism(stiffness_min=params.stiffness_min,
                                 stiffness_max=params.stiffness_max)
    else:
        model = AntagonisticStiffness(name, params.motor_inertia, params.motor_damping)
    plant = VariableStiffnessArm(two_link.arm, model, params)
    low, high = plant.stiffness_bounds()
    for q, a in (([0.0, 0.0], 0.3), ([0.7, -1.1], 0.7)):
        check_bound(plant, q, low + a * (np.minimum(high, 300.0) - low))


# ------------------------------------------------------------------------------ table rows
def _fig2():
    """fig2_digital's plant, its controller (the coupled design at 1 kHz), x_d(0)."""
    plant, controller, x0, options = load_scenario("fig2_digital").build()
    assert isinstance(controller, CoupledSampledDataController)
    assert controller.control_period == options["control_period"] == T
    return plant, controller, x0


def run(plant, controller, duration, x0):
    return simulate(plant, controller, duration=duration, x0=x0, mode="sampled", control_period=T,
                    dt=2.5e-4, sample_period=T)


def test_fig2_references_track():
    """fig2 references (backend auto: compiled), 0.6 s: ≤ 1e-6 rad, 2e-4 N m/rad."""
    plant, controller, x0 = _fig2()
    res = run(plant, controller, 0.6, x0)
    assert res.meta["backend"] == "compiled" and "backend_note" not in res.meta
    assert np.max(np.abs(res.q - res.q_des)) <= 1e-6
    assert np.max(np.abs(res.k - res.k_des)) <= 2e-4


def test_unmodelled_tip_payload():
    """Two-link, fig2 references, 0.5 kg unmodelled at (0.3, 0, 0): peak ≤ 2e-2 rad (1 s)."""
    plant, controller, x0 = _fig2()
    heavy = perturbed_plant(plant, payload=0.5, payload_position=[0.3, 0.0, 0.0])
    res = run(heavy, controller, 1.0, x0)
    assert np.max(np.abs(res.q - res.q_des)) <= 2e-2


def test_panda_setpoint_from_a_displaced_start(panda):
    """Panda at the issue's pose, 1e-4 rad off: ≤ 1e-6 rad after 0.3 s, never above 1e-3."""
    k = [1500.0] * 4 + [500.0] * 3
    c = CoupledSampledDataController(panda, Constant(PANDA_POSE), Constant(k), T)
    x0 = initial_state(panda, c.q_ref, c.k_ref)
    x0[:7] += 1e-4
    res = run(panda, c, 0.3, x0)
    err = np.max(np.abs(res.q - res.q_des), axis=1)
    assert err.max() <= 1e-3 and err[res.t >= 0.3].max() <= 1e-6


# ------------------------------------------------------------------------------ interface
def test_registry_and_refusals(two_link):
    """'sampled_data' is this design, the old one 'sampled_data_per_joint'; typed errors."""
    assert CONTROLLERS["sampled_data"] is CoupledSampledDataController
    assert CONTROLLERS["sampled_data_per_joint"] is SampledDataController
    q, k = Constant([0.0, 0.0]), Constant([50.0, 60.0])
    with pytest.raises(ParameterError, match="decay_rate"):
        CoupledSampledDataController(two_link, q, k, decay_rate=-1.0)
    with pytest.raises(ParameterError, match="weights"):
        CoupledSampledDataController(two_link, q, k, weights=[1.0, 0.0])
    sea = VariableStiffnessArm(two_link.arm, ConstantStiffness(100.0), two_link.params)
    CoupledSampledDataController(sea, q, None)  # the position chain alone (no stiffness loop)
    with pytest.raises(ParameterError, match="k_ref"):
        CoupledSampledDataController(two_link, q, None)
    data = dict(load_scenario("fig2_digital").data)
    data["controller"] = {"type": "sampled_data", "decay_rate": 40.0}
    built = Scenario.from_dict(data).build()[1]
    assert isinstance(built, CoupledSampledDataController) and built.decay_rate == 40.0
    c = CoupledSampledDataController(two_link, q, k)
    x0 = initial_state(two_link, q, k)
    with pytest.raises(ControlModeError, match="mode 'continuous'"):
        simulate(two_link, c, duration=0.01, x0=x0)


def test_decoupling_from_the_stiffness_reference():
    """Same q_d, another σ_d: q changes by no more than 1e-6 rad (0.3 s)."""
    plant, controller, x0 = _fig2()
    other_k = Sinusoid(amplitude=[20.0, 25.0], frequency=[0.4, 0.2], offset=[70.0, 50.0])
    other = CoupledSampledDataController(plant, controller.q_ref, other_k)
    a = run(plant, controller, 0.3, x0)
    b = run(plant, other, 0.3, initial_state(plant, controller.q_ref, other_k))
    assert np.max(np.abs(a.k_des - b.k_des)) > 5.0
    assert np.max(np.abs(a.q - b.q)) <= 1e-6


def test_anti_windup_freezes_the_integrators_of_saturated_joints(two_link):
    """Far from the reference the torque exceeds a limit: only the free joint integrates."""
    q, k = Constant([0.0, 0.0]), Constant([50.0, 60.0])
    x = initial_state(two_link, q, k)
    x[0] += 0.2  # joint 1 far off: its torque is beyond the limit below
    x[1] += 1e-6
    free = CoupledSampledDataController(two_link, q, k)
    u = free(0.0, x)
    limit = [0.5 * abs(u[0]), 10.0 * abs(u[1]) + 1.0]
    clamped = CoupledSampledDataController(two_link, q, k, torque_max=limit)
    clamped(0.0, x)
    assert clamped.integral[0] == 0.0
    assert clamped.integral[1] == pytest.approx(T * 1e-6, rel=1e-9)
    assert free.integral[0] == pytest.approx(T * 0.2, rel=1e-12)
    with pytest.raises(ParameterError, match="torque_max"):
        CoupledSampledDataController(two_link, q, k, torque_max=[1.0, -1.0])


# ------------------------------------------------------------------------------ compiled form
def _agree(plant, controller, x0, t0, duration):
    """Both backends from the same start: the same run to 1e-12 relative, per signal."""
    runs = {}
    for backend in ("compiled", "python"):
        runs[backend] = simulate(plant, controller, duration=duration, x0=x0, mode="sampled",
                                 control_period=T, dt=2.5e-4, sample_period=T, t0=t0,
                                 backend=backend)
        assert runs[backend].meta["backend"] == backend
    a, b = runs["compiled"], runs["python"]
    for name in ("q", "dq", "theta", "dtheta", "s", "ds", "tau", "u_k"):
        x, y = getattr(a, name), getattr(b, name)
        assert np.max(np.abs(x - y)) <= 1e-12 * np.max(np.abs(y)), name
    return a


def test_backends_agree_on_the_panda_from_a_perturbed_start():
    """panda_digital (the coupled law), 1e-4 rad off, as the motion starts: same run."""
    plant, controller, x0, _ = load_scenario("panda_digital").build()
    assert isinstance(controller, CoupledSampledDataController)
    x0 = np.array(x0)
    x0[:plant.n] += 1e-4 * np.random.default_rng(7).choice([-1.0, 1.0], plant.n)
    res = _agree(plant, controller, x0, 0.45, 0.15)  # q_d moves from 0.5 s on
    assert np.max(np.abs(res.q[-1] - res.q_des[-1])) < 1e-4  # and it converges


def test_backends_agree_on_the_two_link_arm():
    """fig2_digital's plant and references under the coupled law, displaced start."""
    plant, controller, x0 = _fig2()
    x0 = np.array(x0)
    x0[:2] += [1e-3, -2e-3]
    _agree(plant, controller, x0, 0.0, 0.3)


def test_backend_auto_and_compiled_run_the_coupled_law(two_link):
    """The compiled backend supports the law (no refusal); auto picks it, meta records it."""
    assert "CoupledSampledDataController" in compiled_laws()
    q, k = Constant([0.3, -0.2]), Constant([50.0, 60.0])
    c = CoupledSampledDataController(two_link, q, k)
    assert unsupported_reason(two_link, c) is None
    x0 = initial_state(two_link, q, k)
    for backend in ("compiled", "auto"):
        res = simulate(two_link, c, duration=0.02, x0=x0, mode="sampled", control_period=T,
                       backend=backend)
        assert res.meta["backend"] == "compiled" and "backend_note" not in res.meta


def test_the_schedule_interpolates_between_grid_designs(two_link):
    """Between grid points the law's K is the linear blend of the two designs there."""
    q = Sinusoid(amplitude=[0.4, 0.3], frequency=[0.5, 0.7], offset=[0.1, -0.2])
    k = Sinusoid(amplitude=[10.0, 15.0], frequency=[0.3, 0.4], offset=[60.0, 50.0])
    c = CoupledSampledDataController(two_link, q, k, schedule_step=0.02)
    lo, hi = c.design(0.04), c.design(0.06)
    assert np.max(np.abs(lo.gain - hi.gain)) > 1e-6 * np.max(np.abs(lo.gain))
    for a in (0.0, 0.25, 0.7):
        K, offset = c.scheduled_gains(0.04 + a * 0.02)
        np.testing.assert_allclose(K, (1 - a) * lo.gain + a * hi.gain, rtol=1e-12, atol=0)
        np.testing.assert_allclose(offset, (1 - a) * lo.offset + a * hi.offset, rtol=1e-12,
                                   atol=1e-300)


def test_compiled_step_reads_the_prepared_span_only(two_link):
    """compiled_law carries the designs of [t0, t_final]; a step outside is refused."""
    q, k = Constant([0.3, -0.2]), Constant([50.0, 60.0])
    c = CoupledSampledDataController(two_link, q, k, schedule_step=0.01)
    c.prepare_run(mode="sampled", control_period=T, t0=0.0, t_final=0.025)
    law = c.compiled_law()
    assert law.schedule.gains.shape[0] == 4 and law.schedule.span == (0.0, 0.03)
    step = compiled_control_step(two_link, c)
    x = initial_state(two_link, q, k)
    x[:2] += 1e-3
    u = step(0.012, x)
    c.reset()
    np.testing.assert_allclose(u, c(0.012, x), rtol=1e-13, atol=0)
    with pytest.raises(ParameterError, match="gain schedule"):
        step(0.05, x)
