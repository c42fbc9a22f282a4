"""The per-joint sampled-data controller (``sampled_data_per_joint``) and its numba kernels.

The per-joint design is checked against independent references (scipy's matrix
exponential, ``scipy.signal.place_poles``, ``solve_ivp`` over one hold interval); the
closed loop on short runs of the issue-10 cases (nominal 1 and 4 kHz, motor and link model
error, displaced start, Panda) against bounds consistent with the 12 s targets (the 12 s
numbers are in docs/DESIGN.md); every stiffness model with a stiffness input; the
refusals; both backends.
"""

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.signal

from vsc.control import SampledDataController
from vsc.control import _sampled_data_kernels as K
from vsc.control.sampled_data import PAPER_STIFFNESS_GAINS, SampledDataLaw, delta_coefficients
from vsc.exceptions import ControlModeError, ScenarioError
from vsc.model import VariableStiffnessArm, perturbed_plant
from vsc.references import Sinusoid
from vsc.scenario import Scenario, load_scenario
from vsc.simulation import simulate
from vsc.simulation.compiled import compiled_control_step
from vsc.stiffness import (
    AntagonisticStiffness,
    ConstantStiffness,
    PreloadMechanism,
)

LINK_POLES = (-60.0, -90.0, -500.0, -700.0, -30.0)
#: Table I joint (m about 2.6e-2 kg m² at q = 0 for joint 2), Panda-like joint, stiff joint.
JOINTS = [(100.0, 0.02, 6.6e-5, 0.00462, 0.001, 1e-3),
          (400.0, 0.05, 6.6e-5, 0.00462, 0.001, 2.5e-4),
          (13.2, 0.03, 1.32e-4, 0.00924, 0.001, 1e-3),
          (1500.0, 1.2, 0.5, 0.1, 0.01, 1e-3)]


def continuous_model(k, m, b, dm, dl):
    A = np.array([[0.0, 1.0, 0.0, 0.0], [-k / m, -dl / m, k / m, 0.0],
                  [0.0, 0.0, 0.0, 1.0], [k / b, 0.0, -k / b, -dm / b]])
    return A, np.array([0.0, 0.0, 0.0, 1.0 / b])


def run(plant, controller, duration, x0, dt=2.5e-4, backend="compiled", **kw):
    T = controller.control_period
    return simulate(plant, controller, duration=duration, x0=x0, mode="sampled", control_period=T,
                    dt=dt, sample_period=T, backend=backend, **kw)


def errors(res, after=0.0):
    keep = res.t >= after
    return (float(np.max(np.abs(res.q - res.q_des)[keep])),
            float(np.max(np.abs(res.k - res.k_des)[keep])))


_FIG2 = {}


def fig2(period=1e-3):
    """Plant, per-joint digital controller and x0 of the bundled fig2_digital_per_joint."""
    if period not in _FIG2:
        scen = load_scenario("fig2_digital_per_joint").with_simulation(control_period=period)
        plant, controller, x0, _ = scen.build()
        _FIG2[period] = plant, controller, x0
    return _FIG2[period]


# ------------------------------------------------------------------------------ kernels
@pytest.mark.parametrize("seed", range(4))
def test_expm_matches_scipy(seed):
    """nb_expm (Padé(6), scaling and squaring) equals scipy.linalg.expm to ~1e-13."""
    rng = np.random.default_rng(seed)
    for scale in (0.1, 1.0, 8.0):
        A = rng.standard_normal((6, 6)) * scale
        ref = scipy.linalg.expm(A)
        assert np.max(np.abs(K.nb_expm(A) - ref)) <= 1e-13 * np.max(np.abs(ref)) * max(
            1.0, scale)


@pytest.mark.parametrize("joint", JOINTS)
def test_discretisation_is_exact_zoh(joint):
    """Φ, Γ, Γ₁ from the balanced 6×6 exponential equal the textbook ZOH model."""
    k, m, b, dm, dl, T = joint
    A, bb = continuous_model(k, m, b, dm, dl)
    G = np.zeros((6, 6))
    G[:4, :4], G[:4, 4], G[4, 5] = A, bb, 1.0
    E = scipy.linalg.expm(G * T)
    Phi, Gam, Gam1 = K.nb_joint_model(k, m, b, dm, dl, T)
    np.testing.assert_allclose(Phi, E[:4, :4], rtol=1e-11, atol=1e-12 * np.abs(E).max())
    np.testing.assert_allclose(Gam, E[:4, 4], rtol=1e-10)
    np.testing.assert_allclose(Gam1, E[:4, 5], rtol=1e-10)
    Ad, Bd, *_ = scipy.signal.cont2discrete((A, bb[:, None], np.eye(4), np.zeros((4, 1))),
                                            T, method="zoh")
    np.testing.assert_allclose(Phi, Ad, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(Gam, Bd[:, 0], rtol=1e-9)


@pytest.mark.parametrize("joint", JOINTS)
def test_closed_loop_poles_are_the_designed_ones(joint):
    """eig(Φ_aug − Γ_aug K) = e^{λT}, and K equals scipy.signal.place_poles' gains."""
    k, m, b, dm, dl, T = joint
    K_gain, _, _ = K.nb_joint_design(k, m, b, dm, dl, T, delta_coefficients(LINK_POLES, T),
                                     0.0)
    Phi, Gam, _ = K.nb_joint_model(k, m, b, dm, dl, T)
    Pa, Ga = K.nb_augmented(Phi, Gam, T)
    want = np.sort(np.exp(np.array(LINK_POLES) * T))
    got = np.sort(np.linalg.eigvals(Pa - np.outer(Ga, K_gain)).real)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    placed = scipy.signal.place_poles(Pa, Ga[:, None], want).gain_matrix[0]
    np.testing.assert_allclose(K_gain, placed, rtol=1e-7)


@pytest.mark.parametrize("beta", [(0.0, 0.0), (-3e5, -70.0), (-1.2e3, -20.0)])
def test_stiffness_loop_poles_are_the_papers(beta):
    """Stiffness side: exact ZOH model (vs scipy) with the poles e^{λT} of λ² + 25.1λ + 316.2.

    β = 0 is the direct model's double integrator; the others are linearized antagonistic
    (−h_s/B, −D_m/B) and preload (−ε…/J_k, −c_k/J_k) stiffness sides.
    """
    beta_s, beta_ds = beta
    for T in (1e-3, 2.5e-4):
        A = np.array([[0.0, 1.0], [beta_s, beta_ds]])
        G = np.zeros((4, 4))
        G[:2, :2], G[:2, 2:] = A, np.eye(2)
        Psi = scipy.linalg.expm(G * T)[:2, 2:]
        Phi, Gam, psi = K.nb_stiffness_model(beta_s, beta_ds, T)
        np.testing.assert_allclose(psi, Psi, rtol=1e-10, atol=1e-16)
        Ad, Bd, *_ = scipy.signal.cont2discrete((A, np.array([[0.0], [1.0]]), np.eye(2),
                                                 np.zeros((2, 1))), T, method="zoh")
        np.testing.assert_allclose(Gam, Bd[:, 0], rtol=1e-9)
        poles = np.roots([1.0, PAPER_STIFFNESS_GAINS[1], PAPER_STIFFNESS_GAINS[0]])
        Ks = K.nb_stiffness_gains(beta_s, beta_ds, T, delta_coefficients(poles, T))
        got = np.linalg.eigvals(Phi - np.outer(Gam, Ks))
        want = np.exp(poles * T)
        np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(want), atol=1e-11)


@pytest.mark.parametrize("joint", JOINTS[:3])
def test_ripple_offset_is_the_periodic_solution(joint):
    """From e*, the held τ̄ + μ against a torque ramp returns to e* after T, with e_q = 0.

    Integrated independently (solve_ivp) over one hold interval of the linear model
    ė = A e + b (τ̄ + μ − τ_d(t)), τ_d(t) = τ̄ + τ̇ (t − T/2).
    """
    k, m, b, dm, dl, T = joint
    rate = 37.0
    _, offset, mu = K.nb_joint_design(k, m, b, dm, dl, T, delta_coefficients(LINK_POLES, T),
                                      rate)
    A, bb = continuous_model(k, m, b, dm, dl)
    sol = scipy.integrate.solve_ivp(lambda t, e: A @ e + bb * (mu - rate * (t - 0.5 * T)),
                                    (0.0, T), offset, method="DOP853", rtol=1e-12,
                                    atol=1e-18)
    scale = np.abs(offset) + 1e-3 * np.abs(offset).max()
    assert offset[0] == 0.0
    assert np.all(np.abs(sol.y[:, -1] - offset) <= 1e-6 * scale)
    assert abs(sol.y[0, -1]) <= 1e-9 * np.abs(offset).max()


# ------------------------------------------------------------------------------ closed loop
def test_fig2_nominal_1khz_and_4khz():
    """Fig. 2 references, 2.5 s: 1 kHz within 1e-6 rad / 2e-4 N m/rad, 4 kHz 1e-7 / 1e-5."""
    plant, controller, x0 = fig2(1e-3)
    eq, ek = errors(run(plant, controller, 2.5, x0))
    assert eq <= 1e-6 and ek <= 2e-4, (eq, ek)
    plant, controller, x0 = fig2(2.5e-4)
    eq, ek = errors(run(plant, controller, 2.5, x0, dt=1.25e-4))
    assert eq <= 1e-7 and ek <= 1e-5, (eq, ek)


@pytest.mark.parametrize("scale", [0.9, 1.1])
def test_motor_inertia_error(scale):
    """Plant motor inertia ×0.9 / ×1.1, controller nominal: within 2e-6 rad, 2e-4 N m/rad."""
    plant, controller, x0 = fig2()
    eq, ek = errors(run(perturbed_plant(plant, motor_inertia=scale), controller, 2.5, x0))
    assert eq <= 2e-6 and ek <= 2e-4, (eq, ek)


@pytest.mark.parametrize("scale", [0.9, 1.1])
def test_link_mass_error(scale):
    """Link masses and inertias ×0.9 / ×1.1: ≤ 2e-3 rad peak, ≤ 5e-4 rad after 2 s."""
    plant, controller, x0 = fig2()
    res = run(perturbed_plant(plant, link_mass=scale), controller, 3.0, x0)
    eq, ek = errors(res)
    late, _ = errors(res, after=2.0)
    assert eq <= 2e-3 and late <= 5e-4 and ek <= 2e-4, (eq, late, ek)
    assert res.meta["plant"] != res.meta["controller_model"]


def test_displaced_start():
    """Links and motors displaced 0.05 rad at t = 0: within 1e-5 rad after 2 s."""
    plant, controller, x0 = fig2()
    n = plant.n
    x = x0.copy()
    x[:n] += 0.05
    x[2 * n:3 * n] += 0.05
    res = run(plant, controller, 2.5, x)
    late, ek = errors(res, after=2.0)
    assert late <= 1e-5 and ek <= 2e-4, (late, ek)


def test_decoupling_from_the_stiffness_reference():
    """Same q_d, another σ_d: q changes by no more than the nominal tracking bound 1e-6."""
    plant, controller, x0 = fig2()
    other_k = Sinusoid(amplitude=[20.0, 25.0], frequency=[0.4, 0.2], offset=[70.0, 50.0])
    other = SampledDataController(plant, controller.q_ref, other_k)
    from vsc.control import initial_state

    a = run(plant, controller, 2.5, x0)
    b = run(plant, other, 2.5, initial_state(plant, controller.q_ref, other_k))
    assert np.max(np.abs(a.k_des - b.k_des)) > 10.0
    assert np.max(np.abs(a.q - b.q)) <= 1e-6


def test_panda_digital_per_joint_short():
    """Panda (hypothetical VSA), 1 kHz, first 1.5 s: within 1e-5 rad and 1e-3 N m/rad."""
    plant, controller, x0, kw = load_scenario("panda_digital_per_joint").build()
    kw.pop("duration")
    res = simulate(plant, controller, duration=1.5, x0=x0, backend="compiled", **kw)
    eq, ek = errors(res)
    assert eq <= 1e-5 and ek <= 1e-3, (eq, ek)


def _model_plant(name):
    plant = fig2()[0]
    params = plant.params
    if name == "preload":
        model = PreloadMechanism(stiffness_min=params.stiffness_min,
                                 stiffness_max=params.stiffness_max)
    else:
        model = AntagonisticStiffness(name, params.motor_inertia, params.motor_damping)
    return VariableStiffnessArm(plant.arm, model, params)


#: Bounds [rad], [N m/rad] on 1.5 s runs (measured: preload 5.6e-7, 3.3e-6; exponential
#: 9.4e-6, 8.3e-2; quadratic 5.6e-7, 1.1e-2; cubic 1.4e-6, 1.7e-2).
MODEL_BOUNDS = {"preload": (2e-6, 2e-5), "exponential": (3e-5, 0.25),
                "quadratic": (3e-6, 0.05), "cubic": (5e-6, 0.05)}


@pytest.mark.parametrize("model_name", list(MODEL_BOUNDS))
def test_every_model_with_a_stiffness_input_tracks(model_name):
    """Second-order (preload) and antagonistic joints: the law runs and tracks q and σ."""
    from vsc.control import initial_state

    plant = _model_plant(model_name)
    low, high = plant.stiffness_bounds()
    lo, hi = np.maximum(low, 20.0), np.minimum(high, 150.0)
    q_ref = fig2()[1].q_ref
    k_ref = Sinusoid(amplitude=0.3 * (hi - lo), frequency=[0.3, 0.5], offset=0.5 * (lo + hi))
    controller = SampledDataController(plant, q_ref, k_ref)
    res = run(plant, controller, 1.5, initial_state(plant, q_ref, k_ref))
    eq, ek = errors(res)
    bound_q, bound_k = MODEL_BOUNDS[model_name]
    assert eq <= bound_q and ek <= bound_k, (eq, ek)


# ------------------------------------------------------------------------------ interface
def test_constant_stiffness_needs_no_stiffness_reference():
    """Series-elastic joints: the position chain alone, no k_ref, no stiffness poles."""
    plant = fig2()[0]
    sea = VariableStiffnessArm(plant.arm, ConstantStiffness(100.0), plant.params)
    controller = SampledDataController(sea, fig2()[1].q_ref, None)
    assert controller.designed_poles()[1].size == 0


def test_continuous_mode_and_other_periods_are_refused():
    """The law only runs sampled at its design period (ControlModeError, both backends)."""
    plant, controller, x0 = fig2()
    for backend in ("python", "compiled"):
        with pytest.raises(ControlModeError, match="mode 'continuous'"):
            simulate(plant, controller, duration=0.01, x0=x0, backend=backend)
        with pytest.raises(ControlModeError, match="control_period = 0.0005 s"):
            simulate(plant, controller, duration=0.01, x0=x0, mode="sampled", control_period=5e-4,
                     backend=backend)


def test_bad_poles_are_refused():
    """Poles must be negative reals (ParameterError names the argument)."""
    plant, controller, _ = fig2()
    with pytest.raises(ValueError, match="link_poles"):
        SampledDataController(plant, controller.q_ref, controller.k_ref, link_poles=[-1, 2])


def test_both_backends_agree_also_under_model_error():
    """Python and compiled backends give the same trajectory (the same kernel), 0.2 s."""
    plant, controller, x0 = fig2()
    for sim_plant in (plant, perturbed_plant(plant, motor_inertia=1.1, link_mass=0.9)):
        a = run(sim_plant, controller, 0.2, x0, backend="python")
        b = run(sim_plant, controller, 0.2, x0, backend="compiled")
        assert a.meta["backend"] == "python" and b.meta["backend"] == "compiled"
        for name in ("q", "theta", "k", "tau", "u_k"):
            scale = max(1.0, np.max(np.abs(getattr(a, name))))
            assert np.max(np.abs(getattr(a, name) - getattr(b, name))) <= 1e-12 * scale


def test_single_compiled_step_equals_the_controller():
    """compiled_control_step's packed step gives the Python wrapper's u bit for bit."""
    plant, controller, x0 = fig2()
    step = compiled_control_step(plant, controller)
    controller.reset()
    for t in (0.0, 0.7, 2.3):
        x = x0 + 1e-3 * np.sin(np.arange(x0.size) + t)
        u_step = step(t, x)
        u_ctrl = controller(t, x)
        np.testing.assert_array_equal(u_step, u_ctrl)
    np.testing.assert_array_equal(step.state, controller.integral)
    with pytest.raises(ValueError, match="ahead"):
        qd, kd = step.setup.references(np.array([0.0]))
        step.evaluate(x0, qd[0], kd[0])
    assert isinstance(step.setup.law, SampledDataLaw)
    assert step.setup.lookahead == controller.control_period


def test_scenario_defaults_and_errors():
    """'sampled_data_per_joint' builds this law at the [simulation] period; bad poles refused."""
    scen = load_scenario("fig2_digital_per_joint")
    data = dict(scen.data)
    data["controller"] = {"type": "sampled_data_per_joint"}
    _, controller, _, kw = Scenario.from_dict(data).build()
    assert isinstance(controller, SampledDataController)
    assert controller.control_period == kw["control_period"] == 1e-3
    assert controller.describe()["link_poles"] == [-60.0, -90.0]
    assert controller.describe()["name"] == "sampled_data_per_joint"
    data["controller"] = {"type": "sampled_data_per_joint", "motor_poles": [-500.0]}
    with pytest.raises(ScenarioError, match="motor_poles"):
        Scenario.from_dict(data).build()


def test_cli_simulates_fig2_digital_per_joint(tmp_path, capsys):
    """`vsc simulate fig2_digital_per_joint` runs the per-joint law (compiled), prints errors."""
    from vsc.__main__ import main

    out = tmp_path / "run"
    code = main(["simulate", "fig2_digital_per_joint", "--duration", "0.3", "--out", str(out),
                 "--no-html", "--no-plot", "--no-progress"])
    text = capsys.readouterr().out
    assert code == 0 and "max position error" in text and "max stiffness error" in text
    from vsc.simulation import Results

    res = Results.load(out / "results.npz")
    assert res.meta["controller"]["name"] == "sampled_data_per_joint"
    assert res.meta["backend"] == "compiled"
    assert errors(res)[0] <= 1e-6


def test_missing_reference_is_refused():
    """The law tracks q_d and σ_d: a missing one is a ParameterError naming it."""
    plant, controller, _ = fig2()
    with pytest.raises(ValueError, match="k_ref"):
        SampledDataController(plant, controller.q_ref, None)
