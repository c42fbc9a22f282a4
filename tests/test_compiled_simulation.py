"""The compiled closed loop (vsc.simulation.compiled) against the Python path it replaces.

Every compiled quantity is checked against the Python classes at seeded random states:
the stiffness functions, the vectorized references, the closed-loop vector field
F(t, x) = plant.derivative(t, x, controller(t, x)) for every supported stiffness model ×
controller pair on the two-link arm and the Panda, whole trajectories (continuous and
sampled), and the errors (divergence, singular decoupling, stiffness range).
"""

import math

import numpy as np
import pytest
from shared import get_arm

from vsc.control import (
    DynamicFeedbackLinearization,
    FeedforwardController,
    MotorPDController,
    StaticFeedbackLinearization,
    initial_state,
)
from vsc.exceptions import (
    ParameterError,
    SimulationDivergedError,
    SingularDecouplingError,
    StiffnessRangeError,
    UnsupportedBackendError,
)
from vsc.model import VariableStiffnessArm, VsaParameters
from vsc.references import (
    Constant,
    Polynomial,
    Scaled,
    Sequence,
    Sinusoid,
    Stack,
    StateVariableFilter,
    Step,
    Sum,
    Trapezoid,
)
from vsc.references._grid import evaluate_on_grid
from vsc.simulation import _nb_control as C
from vsc.simulation import simulate
from vsc.simulation.compiled import (
    compiled_closed_loop,
    compiled_control_step,
    unsupported_reason,
)
from vsc.stiffness import (
    AntagonisticStiffness,
    ConstantStiffness,
    PreloadMechanism,
    SecondOrderStiffness,
)
from vsc.stiffness.registry import SLOTS_OK, kind_named, kind_of, kinds

#: Every registered stiffness family (a new device joins these tests by registering).
MODELS = [kind.name for kind in kinds()]
CONTROLLERS = ["fl", "feedforward", "motor_pd"]
ARMS = ["two_link_planar", "panda"]


def make_model(name, params, n):
    return kind_named(name).example(params)


def make_plant(arm_name, model_name):
    arm = get_arm(arm_name)
    params = VsaParameters.from_file(arm_name, arm.n)
    return VariableStiffnessArm(arm, make_model(model_name, params, arm.n), params)


def references(plant):
    """Smooth q_d (small motions about the upright pose) and σ_d (inside the range)."""
    n = plant.n
    low, high = plant.stiffness_bounds()
    mid = 0.5 * (low + high)
    q_ref = Sinusoid(amplitude=np.linspace(0.05, 0.15, n), frequency=np.linspace(0.3, 0.7, n),
                     phase=np.linspace(0.1, 1.0, n), offset=np.linspace(-0.1, 0.1, n))
    k_ref = Sinusoid(amplitude=0.1 * (high - low), frequency=0.4, offset=mid)
    return q_ref, k_ref


def make_controller(plant, kind):
    q_ref, k_ref = references(plant)
    constant = not plant.stiffness.has_stiffness_input
    if kind == "fl":
        if plant.stiffness.linearization == "dynamic":
            return DynamicFeedbackLinearization(plant, q_ref, k_ref)
        return StaticFeedbackLinearization(plant, q_ref, None if constant else k_ref)
    if kind == "feedforward":
        return FeedforwardController(plant, q_ref, None if constant else k_ref)
    return MotorPDController(plant, q_ref, None if constant else k_ref)


def random_state(plant, rng):
    """A state with every joint stiffness well inside the plant's bounds.

    The stiffness-side rates are about 1 % of the slot's size per second (s is a stiffness
    in [N m/rad], an actuator angle in [rad] or a lever length in [m], by model).
    """
    n = plant.n
    model = plant.stiffness
    low, high = plant.stiffness_bounds()
    q = rng.uniform(-0.3, 0.3, n)
    dq = rng.normal(0, 0.5, n)
    sigma = low + (high - low) * rng.uniform(0.3, 0.7, n)
    phi = sigma * rng.normal(0, 0.01, n)
    theta, s = model.solve_slots(q, phi, sigma)
    dtheta = dq + rng.normal(0, 0.01, n)
    ds = (rng.normal(0, 0.01, n) * np.abs(s) if model.has_stiffness_input
          else np.zeros(n))
    return np.concatenate([q, dq, theta, dtheta, s, ds])


def assert_blocks_close(a, b, n, rtol):
    """Each of the six n-blocks agrees to rtol relative to the block's largest entry."""
    for i in range(len(a) // n):
        block_a, block_b = a[i * n:(i + 1) * n], b[i * n:(i + 1) * n]
        scale = max(np.max(np.abs(block_b)), 1e-300)
        assert np.max(np.abs(block_a - block_b)) <= rtol * scale, (i, block_a, block_b)


# ---------------------------------------------------------------------- stiffness
@pytest.mark.parametrize("model_name", MODELS)
def test_stiffness_functions_match_python(model_name):
    """The registered kernels equal the Python model's f, g, β, γ, solve_slots."""
    plant = make_plant("two_link_planar", model_name)
    model = plant.stiffness
    kind, table = kind_of(model), model.compiled_params(2)
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = random_state(plant, rng)
        q, th, s, ds = x[0:2], x[4:6], x[8:10], x[10:12]
        delta = q - th
        f = model.f(s)
        g = model.g(delta)
        beta, gamma = model.dynamics(q, th, s, ds)
        sigma = model.joint_stiffness(q, th, s)
        phi = model.elastic_torque(q, th, s)
        for j in range(2):
            got = kind.fg(table, j, s[j], delta[j])
            want = [f[0][j], f[1][j], f[2][j], g[0][j], g[1][j], g[2][j], g[3][j]]
            np.testing.assert_allclose(got, want, rtol=1e-14, atol=0)
            np.testing.assert_allclose(kind.beta_gamma(table, j, delta[j], s[j], ds[j]),
                                       [beta[j], gamma[j]], rtol=1e-14, atol=1e-300)
            if model_name != "constant":
                status, d, s_j, _ = kind.solve_slots(table, j, phi[j], sigma[j])
                theta_py, s_py = model.solve_slots(q, phi, sigma)
                assert status == SLOTS_OK
                np.testing.assert_allclose([q[j] - d, s_j], [theta_py[j], s_py[j]],
                                           rtol=1e-12, atol=1e-14)


def test_user_callables_have_no_compiled_form():
    """A SecondOrderStiffness with user callables, or a user transmission, is not compiled."""
    model = SecondOrderStiffness(lambda q, th, k, dk: 0.0 * k, lambda q, th, k, dk: 1.0 + 0 * k)
    assert kind_of(model) is None and model.compiled_params(2) is None

    class MyPreload(PreloadMechanism):
        pass

    assert kind_of(MyPreload()) is None and MyPreload().compiled_params(2) is None


# ---------------------------------------------------------------------- references
REFERENCES = {
    "sine": Sinusoid(amplitude=[0.4, 1.0], frequency=[0.25, 2.0], phase=[0.1, -1.0],
                     offset=[0.0, 3.0]),
    "polynomial": Polynomial(start=[0.0, 1.0], end=[0.8, -0.6], t0=0.3, t1=1.1),
    "filter": StateVariableFilter([0.0, 50.0], [[0.2, [0.6, 90.0]], [0.7, [-0.3, 30.0]]],
                                  bandwidth=[10.0, 25.0], order=5),
    "sum_stack": Stack([Sum([StateVariableFilter(0.0, [[0.1, 1.0]], bandwidth=8.0),
                             Sinusoid(0.2, 1.0)]),
                        Scaled(Polynomial(0.0, 1.0, 0.2, 0.9), gain=2.0, offset=0.5,
                               delay=0.1)]),
    "sequence": Sequence([Constant([1.0, 2.0]),
                          Sinusoid(amplitude=0.0, frequency=1.0, offset=[1.0, 2.0])],
                         switch_times=[0.5]),
}


@pytest.mark.parametrize("name", sorted(REFERENCES))
def test_reference_grid_matches_evaluate(name):
    """The vectorized tables equal ref.evaluate(t, order) at every time (exact closed forms)."""
    ref = REFERENCES[name]
    t = np.sort(np.random.default_rng(5).uniform(-0.5, 1.5, 200))
    t[:3] = [0.2, 0.3, 0.7]
    order = min(4, ref.max_order)
    got = evaluate_on_grid(ref, t, order)
    want = np.array([ref.evaluate(ti, order) for ti in t])
    scale = np.max(np.abs(want), axis=0, keepdims=True) + 1e-300
    assert np.max(np.abs(got - want) / scale) <= 1e-12


@pytest.mark.parametrize("ref", [Step([0.0, 1.0], [[0.4, [1.0, 2.0]]]),
                                 Trapezoid(0.0, [1.0, 2.0], 0.1, 0.9)])
def test_reference_grid_low_smoothness(ref):
    """Steps (vectorized) and trapezoids (time-by-time fallback) agree with evaluate."""
    t = np.linspace(-0.2, 1.2, 57)
    got = evaluate_on_grid(ref, t, ref.max_order)
    want = np.array([ref.evaluate(ti, ref.max_order) for ti in t])
    np.testing.assert_array_equal(got, want)


# ---------------------------------------------------------------------- vector field
@pytest.mark.parametrize("arm_name", ARMS)
@pytest.mark.parametrize("model_name", MODELS)
@pytest.mark.parametrize("controller_kind", CONTROLLERS)
def test_closed_loop_field_matches_python(arm_name, model_name, controller_kind):
    """F(t, x) of the compiled loop equals plant.derivative(t, x, controller(t, x)) to 1e-11."""
    plant = make_plant(arm_name, model_name)
    controller = make_controller(plant, controller_kind)
    assert unsupported_reason(plant, controller) is None
    field = compiled_closed_loop(plant, controller)
    step = compiled_control_step(plant, controller)
    rng = np.random.default_rng(11)
    for _ in range(3):
        x = random_state(plant, rng)
        t = float(rng.uniform(0.0, 3.0))
        u = controller(t, x)
        want = plant.derivative(t, x, u)
        got = field(t, x)
        assert_blocks_close(got, want, plant.n, 1e-11)
        assert_blocks_close(step(t, x), u, plant.n, 1e-11)


# ---------------------------------------------------------------------- trajectories
def run_both(plant, controller, x0, **kwargs):
    fast = simulate(plant, controller, x0=x0, backend="compiled", **kwargs)
    slow = simulate(plant, controller, x0=x0, backend="python", **kwargs)
    return fast, slow


def assert_results_close(fast, slow, rtol=1e-10):
    np.testing.assert_array_equal(fast.t, slow.t)
    for name in ("q", "dq", "theta", "dtheta", "k", "dk", "s", "ds", "tau", "tau_k", "u_k",
                 "q_des", "k_des"):
        a, b = getattr(fast, name), getattr(slow, name)
        assert a.shape == b.shape
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
        if np.isnan(b).all():
            continue
        scale = np.nanmax(np.abs(b))
        assert np.nanmax(np.abs(a - b)) <= rtol * max(scale, 1e-300), name


TRAJECTORIES = [
    ("direct", "fl", "continuous"),
    ("direct", "fl", "sampled"),
    ("antagonistic/exponential", "fl", "continuous"),
    ("preload", "motor_pd", "sampled"),
    ("constant", "feedforward", "continuous"),
]


@pytest.mark.parametrize("model_name,controller_kind,mode", TRAJECTORIES)
def test_trajectory_matches_python(model_name, controller_kind, mode):
    """0.2 s of closed loop: every logged array equals the Python backend's to 1e-10."""
    plant = make_plant("two_link_planar", model_name)
    controller = make_controller(plant, controller_kind)
    q_ref, k_ref = controller.q_ref, controller.k_ref
    x0 = initial_state(plant, q_ref, k_ref)
    x0[:2] += 0.01  # a tracking error for the feedback to correct
    if isinstance(plant.stiffness, ConstantStiffness):
        x0 = initial_state(plant, q_ref, None)
    kwargs = dict(duration=0.2, mode=mode, dt=1e-3, sample_period=2e-3)
    if mode == "sampled":
        kwargs.update(control_period=1e-3, dt=2.5e-4, sample_period=1e-3)
    fast, slow = run_both(plant, controller, x0, **kwargs)
    assert fast.meta["backend"] == "compiled" and slow.meta["backend"] == "python"
    assert fast.meta["integrator"] == slow.meta["integrator"]
    assert_results_close(fast, slow)


def test_panda_trajectory_matches_python():
    """A short Panda run under dynamic FL agrees with the Python backend to 1e-10."""
    plant = make_plant("panda", "direct")
    controller = make_controller(plant, "fl")
    x0 = initial_state(plant, controller.q_ref, controller.k_ref)
    x0[:7] += 0.005
    fast, slow = run_both(plant, controller, x0, duration=0.01, dt=1e-3, sample_period=2e-3)
    assert_results_close(fast, slow)


def test_auto_uses_compiled_and_falls_back():
    """backend='auto' runs the compiled loop when supported and the Python loop otherwise."""
    plant = make_plant("two_link_planar", "direct")
    controller = make_controller(plant, "fl")
    x0 = initial_state(plant, controller.q_ref, controller.k_ref)
    res = simulate(plant, controller, duration=0.01, x0=x0, dt=1e-3)
    assert res.meta["backend"] == "compiled"
    assert "compile_time" in res.meta
    res = simulate(plant, controller, duration=0.01, x0=x0, dt=1e-3, integrator="RK45")
    assert res.meta["backend"] == "python"

    arm = get_arm("two_link_planar")
    params = VsaParameters.from_file("two_link_planar", 2)
    model = SecondOrderStiffness(lambda q, th, k, dk: -10.0 * dk,
                                 lambda q, th, k, dk: np.ones_like(k),
                                 params.stiffness_min, params.stiffness_max, name="user")
    user = VariableStiffnessArm(arm, model, params)
    q_ref, k_ref = references(user)
    ctrl = StaticFeedbackLinearization(user, q_ref, k_ref)
    x0 = initial_state(user, q_ref, k_ref)
    res = simulate(user, ctrl, duration=0.01, x0=x0, dt=1e-3)
    assert res.meta["backend"] == "python"


@pytest.mark.parametrize("case", ["callables", "DOP853"])
def test_compiled_backend_refuses_unsupported(case):
    """backend='compiled' with user callables or a scipy integrator raises the typed error."""
    params = VsaParameters.from_file("two_link_planar", 2)
    arm = get_arm("two_link_planar")
    if case == "callables":
        model = SecondOrderStiffness(lambda q, th, k, dk: 0.0 * k,
                                     lambda q, th, k, dk: 1.0 + 0.0 * k,
                                     params.stiffness_min, params.stiffness_max)
        plant = VariableStiffnessArm(arm, model, params)
        q_ref, k_ref = references(plant)
        controller = StaticFeedbackLinearization(plant, q_ref, k_ref)
        x0 = initial_state(plant, q_ref, k_ref)
        with pytest.raises(UnsupportedBackendError, match="SecondOrderStiffness") as info:
            simulate(plant, controller, duration=0.01, x0=x0, backend="compiled")
    else:
        plant = make_plant("two_link_planar", "direct")
        controller = make_controller(plant, "fl")
        x0 = initial_state(plant, controller.q_ref, controller.k_ref)
        with pytest.raises(UnsupportedBackendError, match="DOP853") as info:
            simulate(plant, controller, duration=0.01, x0=x0, integrator="DOP853",
                     backend="compiled")
    assert info.value.backend == "compiled"
    assert isinstance(info.value, ValueError)


# ---------------------------------------------------------------------- errors
@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_divergence_carries_time_and_state(mode):
    """Crossing the bound raises SimulationDivergedError with the Python path's time and state."""
    plant = make_plant("two_link_planar", "direct")
    controller = make_controller(plant, "fl")
    x0 = initial_state(plant, controller.q_ref, controller.k_ref)
    x0[:2] += 0.2
    bound = float(np.abs(x0).max()) * 1.05
    errors = []
    for backend in ("compiled", "python"):
        with pytest.raises(SimulationDivergedError) as info:
            simulate(plant, controller, duration=0.5, x0=x0, mode=mode, dt=1e-3, bound=bound,
                     backend=backend)
        errors.append(info.value)
    fast, slow = errors
    assert fast.time == pytest.approx(slow.time, abs=1e-12)
    assert_blocks_close(fast.x, slow.x, 2, 1e-10)
    assert "bound" in fast.reason


def test_nonfinite_state_is_divergence():
    """A too-large step with a held input gives a non-finite state: divergence, with time.

    simulate refuses such a step before the run (RK4's stability limit); the compiled loop
    itself, given the step, reports the non-finite state it reaches.
    """
    from vsc.simulation import compiled
    from vsc.simulation.integrators import sample_grid

    plant = make_plant("two_link_planar", "direct")
    controller = make_controller(plant, "motor_pd")
    x0 = initial_state(plant, controller.q_ref, controller.k_ref)
    with pytest.raises(ParameterError, match=r"dt = 0\.1: must be at most .* RK4 is unstable"):
        simulate(plant, controller, duration=20.0, x0=x0, mode="sampled", control_period=0.1,
                 dt=0.1, backend="compiled")
    with pytest.raises(SimulationDivergedError, match="non-finite") as info:
        compiled.run_compiled(plant, controller, x0, 0.0, 20.0, "sampled", 0.1,
                              sample_grid(0.0, 20.0, 0.1), 1, 0.1, None)
    assert math.isfinite(info.value.time) and np.isfinite(info.value.x).all()


def test_singular_decoupling_carries_time_and_state():
    """f′(s) = 0 (cubic VSA at s = 0) raises SingularDecouplingError with state and time."""
    arm = get_arm("two_link_planar")
    params = VsaParameters.from_file("two_link_planar", 2)
    model = AntagonisticStiffness("cubic", params.motor_inertia, params.motor_damping,
                                  stiffness_min=13.2)
    plant = VariableStiffnessArm(arm, model, params)
    q_ref, k_ref = references(plant)
    controller = StaticFeedbackLinearization(plant, q_ref, k_ref)
    x0 = plant.equilibrium_state(np.array([0.1, -0.2]), np.array([13.2, 100.0]))
    errors = []
    for backend in ("compiled", "python"):
        with pytest.raises(SingularDecouplingError) as info:
            simulate(plant, controller, duration=0.1, x0=x0, t0=0.25, dt=1e-3, backend=backend)
        errors.append(info.value)
    fast, slow = errors
    assert fast.joints == slow.joints == (0,)
    assert fast.time == slow.time == 0.25
    np.testing.assert_allclose(fast.x, x0, rtol=1e-15)


def test_feedforward_range_error_carries_time():
    """σ_d leaving the model's range stops the run with the Python path's error and time."""
    plant = make_plant("two_link_planar", "direct")
    q_ref, _ = references(plant)
    k_ref = Sinusoid(amplitude=50.0, frequency=1.0, offset=370.0, n=2)  # > 400 after 0.1 s
    controller = MotorPDController(plant, q_ref, k_ref)
    x0 = initial_state(plant, q_ref, Constant([370.0, 370.0]))
    errors = []
    for backend in ("compiled", "python"):
        with pytest.raises(StiffnessRangeError) as info:
            simulate(plant, controller, duration=0.5, x0=x0, dt=1e-3, backend=backend)
        errors.append(info.value)
    fast, slow = errors
    assert (fast.joint, fast.time) == (slow.joint, slow.time)
    assert fast.value == pytest.approx(slow.value, rel=1e-13)
    assert str(fast) == str(slow)


def test_control_step_singular_state():
    """The single compiled step raises SingularDecouplingError where k = 0 (dynamic FL)."""
    plant = make_plant("two_link_planar", "direct")
    controller = make_controller(plant, "fl")
    step = compiled_control_step(plant, controller)
    x = random_state(plant, np.random.default_rng(2))
    x[8] = 0.0
    with pytest.raises(SingularDecouplingError) as info:
        step(0.5, x)
    assert info.value.joints == (0,) and info.value.time == 0.5
    np.testing.assert_array_equal(info.value.x, x)


def test_progress_prints_compiling_at_most_once(capsys, tmp_path):
    """Once compiled in this process, progress=True shows the bar and no "compiling" line."""
    plant = make_plant("two_link_planar", "direct")
    controller = make_controller(plant, "fl")
    x0 = initial_state(plant, controller.q_ref, controller.k_ref)
    simulate(plant, controller, duration=0.01, x0=x0, dt=1e-3, backend="compiled", progress=True)
    capsys.readouterr()
    res = simulate(plant, controller, duration=0.02, x0=x0, dt=1e-3, backend="compiled",
                   progress=True)
    err = capsys.readouterr().err
    assert "compiling" not in err and "vsc [" in err
    assert res.meta["compile_time"] == 0.0
    res.save(tmp_path / "run.npz")
    assert type(res).load(tmp_path / "run.npz").meta["backend"] == "compiled"


@pytest.mark.parametrize("arm_name", ARMS)
@pytest.mark.parametrize("model_name", ["constant", "direct", "antagonistic/cubic"])
@pytest.mark.parametrize("controller_kind", CONTROLLERS)
def test_packed_step_equals_unpacked_law_bit_for_bit(arm_name, model_name, controller_kind):
    """The single step's packed entry (two model arrays) gives nb_control's u exactly."""
    plant = make_plant(arm_name, model_name)
    controller = make_controller(plant, controller_kind)
    step = compiled_control_step(plant, controller)
    n = plant.n
    model = step.setup.models.controller
    rng = np.random.default_rng(23)
    for _ in range(2):
        x = random_state(plant, rng)
        qd, kd = step.setup.references(np.array([float(rng.uniform(0.0, 3.0))]))
        u = np.empty(2 * n)
        fail = C.Failure(np.zeros(6 * n), np.zeros(4), np.zeros(2 * n, dtype=np.int64))
        rows = C.ReferenceRows(qd[0], kd[0], np.zeros((2, 5, n)), np.zeros((2, 3, n)))
        status = C.nb_evaluate_law(step.setup.law, model, x, rows, np.zeros(n), u, fail)
        assert step.function(*step.arguments(x, qd[0], kd[0])) == status == C.OK
        np.testing.assert_array_equal(step.evaluate(x, qd[0], kd[0]), u)
