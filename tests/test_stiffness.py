"""Tests of the stiffness models: transmission derivatives, stiffness, dynamics, inverse maps."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Callable

import numpy as np
import pytest
from shared import user_beta as _user_beta
from shared import user_gamma as _user_gamma

from vsc.exceptions import NonFiniteError, ParameterError, ShapeError, StiffnessRangeError
from vsc.stiffness import (
    AntagonisticStiffness,
    ConstantStiffness,
    CubicTransmission,
    DirectStiffness,
    ExponentialTransmission,
    PreloadMechanism,
    QuadraticTransmission,
    SecondOrderStiffness,
    StiffnessModel,
)

N = 3
B = 6.6e-5  # Table I motor inertia [kg m²]
DM = 0.00462  # Table I motor damping [N m s/rad]


@dataclass
class Case:
    """A stiffness model with an independent closed form of φ and s̈ and a sampler of s."""

    name: str
    make: Callable[[], StiffnessModel]
    phi: Callable  # (delta, s) -> φ
    sdd: Callable  # (q, theta, s, ds, u_k) -> s̈
    s_range: tuple[float, float]


def _exp_phi(d, s):
    return np.exp(1.7 * s) * 2.64 * np.sinh(5.0 * d)


def _exp_h(d, s):
    return (2 * 1.7 * 2.64 / 5.0) * (np.cosh(5.0 * d) * np.exp(1.7 * s) - 1.0)


def _quad_h(d, s):
    return 1.0 * s ** 2 + 193.4 * d ** 2


def _cubic_h(d, s):
    return 1.0 * s ** 3 + 2 * 96.7 * d ** 2 * s + 1.0 * s


def _qbmove_h(d, s):  # τ_2 − τ_1 of the plugin's two springs, k = 0.022 N m, a = 6.85 rad⁻¹
    return 0.022 * (np.sinh(6.85 * (d + s / 2)) - np.sinh(6.85 * (d - s / 2)))


CASES = [
    Case("constant", lambda: ConstantStiffness([50.0, 120.0, 300.0]),
         lambda d, s: s * d, lambda q, t, s, ds, u: 0.0 * s, (50.0, 50.0)),
    Case("direct", lambda: DirectStiffness(),
         lambda d, s: s * d, lambda q, t, s, ds, u: u, (20.0, 350.0)),
    Case("second_order", lambda: SecondOrderStiffness(_user_beta, _user_gamma),
         lambda d, s: s * d,
         lambda q, t, s, ds, u: -30.0 * (s - 100.0) - 0.5 * ds + np.sin(q - t)
         + (2.0 + np.cos(q)) * u, (20.0, 350.0)),
    Case("preload", lambda: PreloadMechanism(inertia=1e-6, damping=2e-5, reaction=0.5),
         lambda d, s: s * d,
         lambda q, t, s, ds, u: (u - 2e-5 * ds - 0.5 * (q - t) ** 2) / 1e-6, (20.0, 350.0)),
    Case("exponential", lambda: AntagonisticStiffness("exponential", B, DM),
         _exp_phi, lambda q, t, s, ds, u: (u - _exp_h(q - t, s) - DM * ds) / B, (0.1, 1.9)),
    Case("quadratic", lambda: AntagonisticStiffness("quadratic", B, DM),
         lambda d, s: (193.4 * s + 13.2) * d,
         lambda q, t, s, ds, u: (u - _quad_h(q - t, s) - DM * ds) / B, (0.1, 1.9)),
    Case("cubic", lambda: AntagonisticStiffness("cubic", B, DM),
         lambda d, s: (96.7 * s ** 2 + 13.2) * d,
         lambda q, t, s, ds, u: (u - _cubic_h(q - t, s) - DM * ds) / B, (0.2, 1.9)),
    Case("qbmove", lambda: AntagonisticStiffness("qbmove", B, DM),
         lambda d, s: 0.022 * (np.sinh(6.85 * (d - s / 2)) + np.sinh(6.85 * (d + s / 2))),
         lambda q, t, s, ds, u: (u - _qbmove_h(q - t, s) - DM * ds) / B, (0.1, 1.0)),
]
IDS = [c.name for c in CASES]
ANTAGONISTIC = [c for c in CASES if c.name in ("exponential", "quadratic", "cubic", "qbmove")]


def _sample(case: Case, seed: int):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1.5, 1.5, N)
    theta = q - rng.uniform(-0.15, 0.15, N)
    if case.name == "constant":
        s = np.array([50.0, 120.0, 300.0])
    else:
        s = rng.uniform(*case.s_range, N)
    ds = rng.uniform(-5.0, 5.0, N)
    return q, theta, s, ds


def _fd(fun, x, h):
    return (fun(x + h) - fun(x - h)) / (2.0 * h)


@pytest.mark.parametrize("case", CASES, ids=IDS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_f_derivatives_match_finite_differences(case, seed):
    """f′ and f″ equal central differences of f and f′ at random s."""
    model = case.make()
    _, _, s, _ = _sample(case, seed)
    h = 1e-6 * max(1.0, float(np.max(np.abs(s))))
    f, fp, fpp = model.f(s)
    np.testing.assert_allclose(fp, _fd(lambda x: model.f(x)[0], s, h), rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(fpp, _fd(lambda x: model.f(x)[1], s, h), rtol=1e-7, atol=1e-6)


@pytest.mark.parametrize("case", CASES, ids=IDS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_g_derivatives_match_finite_differences(case, seed):
    """g′, g″ and g‴ equal central differences of g, g′ and g″ at random deflections."""
    model = case.make()
    q, theta, _, _ = _sample(case, seed)
    d = q - theta
    h = 1e-6
    g = model.g(d)
    for order in range(3):
        np.testing.assert_allclose(g[order + 1], _fd(lambda x: model.g(x)[order], d, h),
                                   rtol=1e-7, atol=1e-6)


@pytest.mark.parametrize("case", CASES, ids=IDS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_elastic_torque_matches_closed_form(case, seed):
    """φ equals the paper's closed form f(s) g(q − θ) written out independently."""
    model = case.make()
    q, theta, s, _ = _sample(case, seed)
    np.testing.assert_allclose(model.elastic_torque(q, theta, s), case.phi(q - theta, s),
                               rtol=1e-13, atol=1e-12)
    f = model.f(s)[0]
    g = model.g(q - theta)[0]
    np.testing.assert_allclose(model.elastic_torque(q, theta, s), f * g, rtol=1e-14)


@pytest.mark.parametrize("case", CASES, ids=IDS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_joint_stiffness_is_the_derivative_of_the_torque(case, seed):
    """σ equals ∂φ/∂q by central differences of φ (each joint independently)."""
    model = case.make()
    q, theta, s, _ = _sample(case, seed)
    h = 1e-6
    fd = _fd(lambda x: model.elastic_torque(x, theta, s), q, h)
    np.testing.assert_allclose(model.joint_stiffness(q, theta, s), fd, rtol=1e-7)


@pytest.mark.parametrize("case", CASES, ids=IDS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_stiffness_dynamics_match_their_definition(case, seed):
    """β + γ u_k equals s̈ from the model's own equation; γ is its u_k-derivative."""
    model = case.make()
    q, theta, s, ds = _sample(case, seed)
    u = np.random.default_rng(seed + 10).uniform(-2.0, 2.0, N) * 1e-3
    beta, gamma = model.dynamics(q, theta, s, ds)
    ref = case.sdd(q, theta, s, ds, u)
    np.testing.assert_allclose(beta + gamma * u, ref, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(beta, case.sdd(q, theta, s, ds, 0.0 * u), rtol=1e-12,
                               atol=1e-9)
    h = 1e-4
    fd = _fd(lambda x: case.sdd(q, theta, s, ds, x), u, h)
    np.testing.assert_allclose(gamma, fd, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("case", CASES, ids=IDS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_solve_slots_round_trip(case, seed):
    """solve_slots(q, φ(q, θ, s), σ(q, θ, s)) gives back θ and s."""
    model = case.make()
    q, theta, s, _ = _sample(case, seed)
    phi = model.elastic_torque(q, theta, s)
    sigma = model.joint_stiffness(q, theta, s)
    theta2, s2 = model.solve_slots(q, phi, sigma)
    np.testing.assert_allclose(theta2, theta, rtol=0, atol=1e-11)
    np.testing.assert_allclose(s2, s, rtol=1e-11, atol=1e-12)


@pytest.mark.parametrize("case", CASES, ids=IDS)
@pytest.mark.parametrize("seed", [0, 1])
def test_decoupling_determinant_matches_the_input_jacobian(case, seed):
    """γ f f′ (g′² − g g″) equals −γ (∂φ/∂θ ∂σ/∂s − ∂φ/∂s ∂σ/∂θ) by finite differences.

    The inputs enter φ̈, σ̈ only through θ̈ (τ/(cB)) and s̈ (γ u_k), so this is the
    determinant of the per-joint decoupling block times cB.
    """
    model = case.make()
    q, theta, s, ds = _sample(case, seed)
    h_t, h_s = 1e-6, 1e-6 * max(1.0, float(np.max(s)))
    phi_t = _fd(lambda x: model.elastic_torque(q, x, s), theta, h_t)
    phi_s = _fd(lambda x: model.elastic_torque(q, theta, x), s, h_s)
    sig_t = _fd(lambda x: model.joint_stiffness(q, x, s), theta, h_t)
    sig_s = _fd(lambda x: model.joint_stiffness(q, theta, x), s, h_s)
    _, gamma = model.dynamics(q, theta, s, ds)
    ref = -gamma * (phi_t * sig_s - phi_s * sig_t)
    det = model.decoupling_determinant(q, theta, s, ds)
    scale = np.max(np.abs(gamma * model.f(s)[0] ** 2)) + 1e-300
    np.testing.assert_allclose(det / scale, ref / scale, atol=1e-6)


def test_decoupling_singular_sets():
    """Cubic VSA is singular exactly at f′(s) = 0; exponential/quadratic never; SEA always."""
    q = np.zeros(N)
    theta = np.full(N, -0.05)
    cubic = AntagonisticStiffness("cubic", B)
    s_star = float(cubic.transmission.singular_s()[0])
    assert s_star == 0.0
    flags = cubic.decoupling_singular(q, theta, np.array([s_star, 0.5, 1.5]))
    assert flags.tolist() == [True, False, False]
    for name in ("exponential", "quadratic"):
        model = AntagonisticStiffness(name, B)
        assert not model.decoupling_singular(q, theta, np.array([0.0, 1.0, 2.0])).any()
        assert model.transmission.singular_s().size == 0
    assert ConstantStiffness(50.0).decoupling_singular(q, theta, np.full(N, 50.0)).all()
    assert not DirectStiffness().decoupling_singular(q, theta, np.full(N, 50.0)).any()


# ----------------------------------------------------------------- antagonistic devices
def test_actuator_coordinates_round_trip():
    """(θα, θβ) -> (p, s) -> (θα, θβ) is the identity, with p = (θα − θβ)/2, s = θα + θβ."""
    rng = np.random.default_rng(3)
    ta, tb = rng.normal(size=N), rng.normal(size=N)
    p, s = AntagonisticStiffness.from_actuators(ta, tb)
    np.testing.assert_allclose(p, (ta - tb) / 2, rtol=1e-15)
    np.testing.assert_allclose(s, ta + tb, rtol=1e-15)
    ta2, tb2 = AntagonisticStiffness.to_actuators(p, s)
    np.testing.assert_allclose(ta2, ta, atol=1e-15)
    np.testing.assert_allclose(tb2, tb, atol=1e-15)


def test_torque_maps_round_trip():
    """τ = τα − τβ and τ_k = τα + τβ, and the inverse map gives back (τα, τβ)."""
    rng = np.random.default_rng(4)
    tau_a, tau_b = rng.normal(size=N), rng.normal(size=N)
    tau, tau_k = AntagonisticStiffness.from_actuator_torques(tau_a, tau_b)
    np.testing.assert_allclose(tau, tau_a - tau_b, rtol=1e-15)
    np.testing.assert_allclose(tau_k, tau_a + tau_b, rtol=1e-15)
    a2, b2 = AntagonisticStiffness.to_actuator_torques(tau, tau_k)
    np.testing.assert_allclose(a2, tau_a, atol=1e-15)
    np.testing.assert_allclose(b2, tau_b, atol=1e-15)


@pytest.mark.parametrize("case", ANTAGONISTIC, ids=[c.name for c in ANTAGONISTIC])
@pytest.mark.parametrize("seed", [0, 1])
def test_per_actuator_equations_reproduce_p_and_s_dynamics(case, seed):
    """Eqs. (37)–(38) with the coupling torques ηα, ηβ give the (p, s) dynamics (40)–(41).

    Also h = ηα + ηβ and the link torque ηβ − ηα = φ = f g.
    """
    model = case.make()
    q, p, s, ds = _sample(case, seed)
    rng = np.random.default_rng(seed + 20)
    dp = rng.normal(size=N)
    tau_a, tau_b = rng.normal(size=N) * 0.1, rng.normal(size=N) * 0.1
    eta_a, eta_b = model.coupling_torques(q, p, s)
    phi = model.elastic_torque(q, p, s)
    np.testing.assert_allclose(eta_b - eta_a, phi, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(eta_a + eta_b, model.h(q, p, s), rtol=1e-13, atol=1e-13)
    dta, dtb = AntagonisticStiffness.to_actuators(dp, ds)
    dd_a = (tau_a - DM * dta - eta_a) / B
    dd_b = (tau_b - DM * dtb - eta_b) / B
    ddp, dds = AntagonisticStiffness.from_actuators(dd_a, dd_b)
    tau, tau_k = AntagonisticStiffness.from_actuator_torques(tau_a, tau_b)
    c = model.inertia_factor
    assert c == 2.0
    np.testing.assert_allclose(ddp, (tau + phi - c * DM * dp) / (c * B), rtol=1e-11)
    beta, gamma = model.dynamics(q, p, s, ds)
    np.testing.assert_allclose(dds, beta + gamma * tau_k, rtol=1e-11)


@pytest.mark.parametrize("case", ANTAGONISTIC, ids=[c.name for c in ANTAGONISTIC])
@pytest.mark.parametrize("seed", [0, 1])
def test_elastic_potential_gradients(case, seed):
    """The default transmissions are conservative: ∂U/∂q = φ and ∂U/∂s = h/2."""
    model = case.make()
    q, theta, s, _ = _sample(case, seed)
    h = 1e-6
    dU_dq = _fd(lambda x: model.elastic_potential(x, theta, s), q, h)
    dU_ds = _fd(lambda x: model.elastic_potential(q, theta, x), s, h)
    np.testing.assert_allclose(dU_dq, model.elastic_torque(q, theta, s), rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(dU_ds, 0.5 * model.h(q, theta, s), rtol=1e-7, atol=1e-8)
    zero = np.zeros(N)
    np.testing.assert_allclose(model.elastic_potential(zero, zero, zero), 0.0, atol=1e-15)


@pytest.mark.parametrize("transmission", [
    ExponentialTransmission(d=1.0), QuadraticTransmission(b2=10.0), CubicTransmission(a2=1.0)])
def test_non_conservative_transmission_has_no_potential(transmission):
    """Constants that break ∂φ/∂s = ½ ∂h/∂δ make elastic_potential raise ParameterError."""
    model = AntagonisticStiffness(transmission, B)
    with pytest.raises(ParameterError, match="conservative"):
        model.elastic_potential(np.zeros(N), np.zeros(N), np.ones(N))


@pytest.mark.parametrize("name", ["exponential", "quadratic", "cubic"])
def test_default_stiffness_span_matches_reference_8(name):
    """At zero deflection σ spans about 13–400 N m/rad over s in [0, 2] rad (ref. [8])."""
    model = AntagonisticStiffness(name, B)
    s = np.linspace(0.0, 2.0, 201)
    sigma = model.joint_stiffness(np.zeros_like(s), np.zeros_like(s), s)
    assert 13.0 <= sigma.min() <= 14.0
    assert 390.0 <= sigma.max() <= 420.0
    low, high = model.stiffness_range
    assert 13.0 <= low[0] <= 15.0 and high[0] == 400.0


def test_unreachable_slots_raise():
    """(φ, σ) outside the transmission's reach raises StiffnessRangeError naming the limit."""
    q = np.zeros(2)
    exp = AntagonisticStiffness("exponential", B)
    with pytest.raises(StiffnessRangeError, match=r"exponential.*must be in \[25"):
        exp.solve_slots(q, np.array([5.0, 0.0]), np.array([20.0, 50.0]))
    cubic = AntagonisticStiffness("cubic", B)
    with pytest.raises(StiffnessRangeError, match="cubic"):
        cubic.solve_slots(q, np.zeros(2), np.array([50.0, 10.0]))
    with pytest.raises(StiffnessRangeError, match=r"joint 0 stiffness -1"):
        DirectStiffness().solve_slots(q, np.zeros(2), np.array([-1.0, 10.0]))
    with pytest.raises(StiffnessRangeError, match=r"must be in \[50"):
        ConstantStiffness(50.0).solve_slots(q, np.zeros(2), np.array([50.0, 60.0]))


# ----------------------------------------------------------------- range and errors
@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_check_stiffness(case):
    """check_stiffness accepts σ in range and raises for σ ≤ 0, NaN and out of range."""
    model = case.make()
    low, high = (np.broadcast_to(b, (N,)) for b in model.stiffness_range)
    model.check_stiffness(0.5 * (low + high))
    for bad, pattern in ((-3.0, r"-3 N m/rad"), (0.0, r"stiffness 0 N m/rad"),
                         (high[1] * 1.5 + 1.0, "must be in"), (np.nan, "nan")):
        sigma = 0.5 * (low + high)
        sigma[1] = bad
        with pytest.raises(StiffnessRangeError, match=pattern) as info:
            model.check_stiffness(sigma, time=0.25, joint_names=("a", "b", "c"))
        assert info.value.joint == "b" and info.value.time == 0.25
        assert "t = 0.25 s" in str(info.value)


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_parameters_are_json(case):
    """parameters() is JSON-able and names the model's kind."""
    model = case.make()
    params = model.parameters()
    assert params["kind"] == type(model).kind
    assert json.loads(json.dumps(params)) == params
    assert type(model).__name__ in repr(model)


def test_constructor_errors():
    """Invalid parameters raise ParameterError saying what is valid."""
    with pytest.raises(ParameterError, match=r"k = -1.0: must be > 0"):
        ConstantStiffness(-1.0)
    with pytest.raises(ParameterError, match="finite"):
        ConstantStiffness(np.nan)
    with pytest.raises(ParameterError, match=">= stiffness_min"):
        DirectStiffness(stiffness_min=100.0, stiffness_max=50.0)
    with pytest.raises(ParameterError, match="one common length"):
        DirectStiffness(stiffness_min=[10.0, 20.0], stiffness_max=[100.0, 200.0, 300.0])
    with pytest.raises(ParameterError, match="transmission"):
        AntagonisticStiffness("linear", B)
    with pytest.raises(ParameterError, match="motor_inertia"):
        AntagonisticStiffness("cubic", 0.0)
    with pytest.raises(ParameterError, match="callable"):
        SecondOrderStiffness(1.0, _user_gamma)
    with pytest.raises(ParameterError, match="damping"):
        PreloadMechanism(damping=-1.0)


def test_second_order_callables_are_validated():
    """β/γ callables returning a wrong shape or NaN raise ShapeError / NonFiniteError."""
    q = np.zeros(N)
    ok = SecondOrderStiffness(lambda *a: 0.0, lambda *a: 1.0)
    beta, gamma = ok.dynamics(q, q, np.full(N, 50.0), q)
    assert beta.shape == gamma.shape == (N,)
    bad_shape = SecondOrderStiffness(lambda *a: np.zeros(N + 1), _user_gamma)
    with pytest.raises(ShapeError, match=r"beta.*expected \(3,\)"):
        bad_shape.dynamics(q, q, np.full(N, 50.0), q)
    bad_value = SecondOrderStiffness(_user_beta, lambda *a: np.full(N, np.nan))
    with pytest.raises(NonFiniteError, match="gamma"):
        bad_value.dynamics(q, q, np.full(N, 50.0), q)
    with pytest.raises(ShapeError, match="theta"):
        ok.elastic_torque(q, np.zeros(N + 1), q)


def test_per_joint_parameter_count():
    """Per-joint parameter arrays fix the model's n; scalars leave it open."""
    assert ConstantStiffness([1.0, 2.0, 3.0]).n == 3
    assert DirectStiffness().n is None
    assert AntagonisticStiffness("exponential", [B, B]).n == 2


# ---------------------------------------------------------------------- registry and kernels
def test_registry_holds_every_built_in_family():
    """kinds() lists the six built-in families; kind_of is by exact class (and transmission)."""
    from vsc.stiffness import registry

    names = {k.name for k in registry.kinds()}
    assert {"constant", "direct", "preload", "antagonistic/exponential",
            "antagonistic/quadratic", "antagonistic/cubic"} <= names
    for case in CASES:
        model = case.make()
        kind = registry.kind_of(model)
        if case.name == "second_order":  # user callables: no compiled form
            assert kind is None and model.compiled_params(N) is None
            continue
        assert kind is registry.kind_named(kind.name)
        assert kind.model is type(model)
        params = model.compiled_params(N)
        assert type(params) is kind.params and registry.kind_for_params(kind.params) is kind
        assert "scale" in kind.params._fields
        for value in params:
            assert value.shape == (N,) and value.dtype == np.float64
            assert value.flags.c_contiguous and value.flags.writeable
    assert registry.kind_of(AntagonisticStiffness("cubic", B)).name == "antagonistic/cubic"
    assert registry.kind_of("not a model") is None


def test_register_refuses_a_taken_name_or_parameter_class():
    """The registry refuses a duplicate name or parameter class (ParameterError), and non-kinds."""
    from vsc.stiffness import registry

    direct = registry.kind_named("direct")
    with pytest.raises(ParameterError, match="name not yet registered"):
        registry.register(registry.StiffnessKind("direct", DirectStiffness, tuple, direct.fg,
                                                 direct.beta_gamma, direct.solve_slots))
    with pytest.raises(ParameterError, match="parameter class of its own"):
        registry.register(registry.StiffnessKind("direct-2", DirectStiffness, direct.params,
                                                 direct.fg, direct.beta_gamma,
                                                 direct.solve_slots))
    with pytest.raises(ParameterError, match="StiffnessKind"):
        registry.register("direct")
    assert registry.kind_named("direct-2") is None


def test_user_subclasses_and_transmissions_take_the_python_path():
    """A user subclass or user transmission has no compiled form; its own laws are used."""
    from vsc.stiffness.registry import kind_of

    class TwiceTheLoad(ExponentialTransmission):
        def h(self, delta, s):
            return 2.0 * super().h(delta, s)

    class MyDirect(DirectStiffness):
        pass

    user = AntagonisticStiffness(TwiceTheLoad(), B, DM)
    built_in = AntagonisticStiffness("exponential", B, DM)
    for model in (user, MyDirect()):
        assert kind_of(model) is None and model.compiled_params(N) is None
    q, theta, s, ds = _sample(ANTAGONISTIC[0], 5)
    beta, gamma = user.dynamics(q, theta, s, ds)
    np.testing.assert_allclose(beta, -(2.0 * _exp_h(q - theta, s) + DM * ds) / B, rtol=1e-12)
    np.testing.assert_allclose(gamma, np.full(N, 1.0 / B), rtol=1e-15)
    np.testing.assert_array_equal(user.f(s)[0], built_in.f(s)[0])
    np.testing.assert_allclose(MyDirect().f(s)[0], s, rtol=0)


def test_generic_kernels_are_compiled_only_and_capabilities_are_compile_time():
    """joint_* raise from Python; has_stiffness_input / is_linear_spring match the model."""
    from numba import njit

    from vsc.stiffness import kernels
    from vsc.stiffness.base import LinearSpringModel
    from vsc.stiffness.registry import kind_of

    with pytest.raises(NotImplementedError, match="numba-compiled code only"):
        kernels.joint_fg(None, 0, 1.0, 0.0)

    @njit
    def capabilities(p):
        return kernels.has_stiffness_input(p), kernels.is_linear_spring(p)

    @njit
    def first_joint(p, s, delta, ds):
        return (kernels.joint_fg(p, 0, s, delta), kernels.joint_beta_gamma(p, 0, delta, s, ds))

    for case in CASES:
        model = case.make()
        if kind_of(model) is None:
            continue
        p = model.compiled_params(N)
        assert capabilities(p) == (model.has_stiffness_input,
                                   isinstance(model, LinearSpringModel))
        q, theta, s, ds = _sample(case, 2)
        fg, bg = first_joint(p, s[0], q[0] - theta[0], ds[0])
        want = [v[0] for v in (*model.f(s), *model.g(q - theta))]
        np.testing.assert_array_equal(fg, want)
        np.testing.assert_array_equal(bg, [v[0] for v in model.dynamics(q, theta, s, ds)])


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_python_methods_keep_row_shapes(case):
    """f, g accept rows of joint vectors (..., n) elementwise, as the numpy formulas did."""
    model = case.make()
    q, theta, s, _ = _sample(case, 7)
    rows_s = np.stack([s, s, s])
    rows_d = np.stack([q - theta] * 3)
    for got, want in zip(model.f(rows_s), model.f(s)):
        assert got.shape == (3, N)
        np.testing.assert_array_equal(got, np.broadcast_to(want, (3, N)))
    for got, want in zip(model.g(rows_d), model.g(q - theta)):
        assert got.shape == (3, N)
        np.testing.assert_array_equal(got, np.broadcast_to(want, (3, N)))


def test_stiffness_command_and_capabilities():
    """τ_k: the k slot for direct, zeros for constant, u_k otherwise (rows too)."""
    n = 2
    x = np.arange(12.0)
    u = np.arange(4.0) + 100.0
    np.testing.assert_array_equal(DirectStiffness().stiffness_command(x, u), x[8:10])
    np.testing.assert_array_equal(ConstantStiffness(50.0).stiffness_command(x, u), np.zeros(n))
    np.testing.assert_array_equal(PreloadMechanism().stiffness_command(x, u), u[2:])
    rows = DirectStiffness().stiffness_command(np.stack([x, 2 * x]), np.stack([u, u]))
    np.testing.assert_array_equal(rows, [x[8:10], 2 * x[8:10]])
    assert DirectStiffness.linearization == "dynamic"
    for model in (ConstantStiffness(5.0), PreloadMechanism(), AntagonisticStiffness("cubic", B)):
        assert model.linearization == "static"
    assert not ConstantStiffness(5.0).has_stiffness_input
    assert DirectStiffness().has_stiffness_input


def test_with_actuator_scale_rebuilds_only_models_with_actuators():
    """Antagonistic joints scale B and D_m (map scale kept); linear springs are unchanged."""
    model = AntagonisticStiffness("quadratic", [B, 2 * B], [DM, DM]).with_map_scale(1.5)
    scaled = model.with_actuator_scale(np.array([2.0, 3.0]), np.array([0.5, 1.0]))
    np.testing.assert_array_equal(scaled.motor_inertia, [2 * B, 6 * B])
    np.testing.assert_array_equal(scaled.motor_damping, [0.5 * DM, DM])
    np.testing.assert_array_equal(scaled.map_scale, [1.5])
    np.testing.assert_array_equal(scaled.compiled_params(2).motor_inertia, [2 * B, 6 * B])
    direct = DirectStiffness()
    assert direct.with_actuator_scale(np.ones(2), np.ones(2)) is direct


def test_scenario_names_and_builders_come_from_the_registry():
    """Every registered model has a scenario name; from_scenario builds the same model."""
    from vsc.model import VsaParameters
    from vsc.scenario import STIFFNESS_MODELS
    from vsc.stiffness.registry import kinds

    assert {"constant", "direct", "second_order", "preload", "antagonistic"} <= set(
        STIFFNESS_MODELS)
    assert {k.model.kind for k in kinds()} <= set(STIFFNESS_MODELS)
    params = VsaParameters(B, DM, 0.01, 13.2, 400.0, stiffness_nominal=100.0)
    assert ConstantStiffness.from_scenario({}, params).k.tolist() == [100.0]
    direct = DirectStiffness.from_scenario({"stiffness_max": 300.0}, params)
    assert (direct.stiffness_min.tolist(), direct.stiffness_max.tolist()) == ([13.2], [300.0])
    preload = PreloadMechanism.from_scenario({"inertia": 2e-6}, params)
    assert preload.inertia.tolist() == [2e-6] and preload.stiffness_max.tolist() == [400.0]
    cubic = AntagonisticStiffness.from_scenario({"transmission": "cubic", "a1": 90.0}, params)
    assert type(cubic.transmission) is CubicTransmission and cubic.transmission.a1[0] == 90.0
    assert cubic.motor_inertia.tolist() == [B]
    keys = AntagonisticStiffness.scenario_keys({"transmission": "quadratic"})
    assert {"a1", "a2", "b1", "b2", "transmission"} <= set(keys)
    assert keys["transmission"][0] == "exponential"


def test_stiffness_table_dispatches_to_each_models_own_kernels():
    """The loops' StiffnessTable gives, bit for bit, what each model's parameter type gives."""
    from numba import njit

    from vsc.stiffness import LeverArmStiffness, kernels
    from vsc.stiffness.registry import kind_of, kinds

    @njit
    def probe(p, n, s, delta, ds, phi, sigma):
        out = np.empty((n, 13))
        for i in range(n):
            v = kernels.joint_fg(p, i, s[i], delta[i])
            b = kernels.joint_beta_gamma(p, i, delta[i], s[i], ds[i])
            st, d, si, low = kernels.joint_solve_slots(p, i, phi[i], sigma[i])
            for c in range(7):
                out[i, c] = v[c]
            out[i, 7], out[i, 8] = b
            out[i, 9], out[i, 10], out[i, 11], out[i, 12] = st, d, si, low
        return out, kernels.has_stiffness_input(p), kernels.is_linear_spring(p)

    built_in = {k.name for k in kinds() if (k.model.__module__ or "").startswith("vsc.")}
    assert {k.name for k in kernels.table_kinds()} == built_in
    seen = set()
    models = [case.make() for case in CASES] + [LeverArmStiffness()]
    for model in models:
        kind = kind_of(model)
        if kind is None:
            continue
        seen.add(kind.name)
        p = model.compiled_params(N)
        table = kernels.stiffness_table(p)
        assert isinstance(table, kernels.StiffnessTable)
        assert kernels.table_kinds()[int(table.kind)] is kind
        s = np.linspace(0.2, 0.4, N) if not model.linear_spring else np.linspace(40, 60, N)
        args = (N, s, np.linspace(-0.02, 0.03, N), np.linspace(-0.1, 0.1, N),
                np.linspace(-2.0, 3.0, N), np.linspace(30.0, 80.0, N))
        want, *flags = probe(p, *args)
        got, *table_flags = probe(table, *args)
        np.testing.assert_array_equal(got, want)
        assert table_flags == flags
    assert seen == built_in  # every built-in family went through the table
