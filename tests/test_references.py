"""Tests of vsc.references: exact derivatives, continuity, errors, the dict schema."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.integrate
import scipy.stats
import sympy

from vsc.exceptions import (
    NonFiniteError,
    ParameterError,
    ReferenceSmoothnessError,
    ShapeError,
)
from vsc.references import (
    ANALYTIC,
    JOIN_CHECK_ORDER,
    REFERENCE_TYPES,
    Constant,
    PerJoint,
    Polynomial,
    Reference,
    Scaled,
    Sequence,
    Sinusoid,
    Stack,
    StateVariableFilter,
    Step,
    Sum,
    Trapezoid,
    reference_from_dict,
    require_smoothness,
    rest_to_rest_coefficients,
)

# ---------------------------------------------------------------------------
# Families: each builder takes a seeded generator and returns the reference
# and its breakpoints (times where some derivative may jump).


def _filter(rng, order, n=2):
    times = np.sort(rng.uniform(0.3, 4.0, size=4))
    steps = [(float(t), rng.uniform(-1.0, 1.0, size=n)) for t in times]
    ref = StateVariableFilter(
        rng.uniform(-1, 1, size=n), steps, bandwidth=rng.uniform(5.0, 30.0, size=n), order=order
    )
    return ref, list(times)


def _sine(rng, n=3):
    ref = Sinusoid(rng.uniform(0.1, 2, n), rng.uniform(0.1, 2, n), rng.uniform(-3, 3, n),
                   rng.uniform(-1, 1, n))
    return ref, []


def _polynomial(rng, r, n=2):
    t0 = rng.uniform(0.0, 1.0)
    t1 = t0 + rng.uniform(0.5, 3.0)
    return Polynomial(rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), t0, t1, smoothness=r), [t0, t1]


def _trapezoid(rng, n=2):
    t0 = rng.uniform(0.0, 1.0)
    t1 = t0 + rng.uniform(1.0, 3.0)
    blend = rng.uniform(0.1, 0.5)
    ta = blend * (t1 - t0)
    ref = Trapezoid(rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), t0, t1, blend=blend)
    return ref, [t0, t0 + ta, t1 - ta, t1]


def _constant(rng, n=2):
    return Constant(rng.uniform(-1, 1, n)), []


def _sum(rng):
    f, bf = _filter(rng, 5, n=3)
    s, _ = _sine(rng, n=3)
    return Sum([f, s]), bf


def _scaled(rng):
    p, bp = _polynomial(rng, 4, n=2)
    delay = rng.uniform(-0.5, 0.5)
    ref = Scaled(p, gain=rng.uniform(-2, 2, 2), offset=rng.uniform(-1, 1, 2), delay=delay)
    return ref, [b + delay for b in bp]


def _stack(rng):
    f, bf = _filter(rng, 6, n=1)
    s, _ = _sine(rng, n=1)
    p, bp = _polynomial(rng, 5, n=1)
    return Stack([f, s, p]), bf + bp


def _sequence(rng):
    p, (t0, t1) = _polynomial(rng, 4, n=2)
    end = p.evaluate(t1 + 1.0, 0)[0]
    f = StateVariableFilter(end, [(t1 + 1.0, end + 0.3)], bandwidth=15.0, order=6)
    return Sequence([p, f], [t1 + 0.5]), [t0, t1, t1 + 0.5, t1 + 1.0]


FAMILIES = {
    "filter_m1": lambda rng: _filter(rng, 1),
    "filter_m2": lambda rng: _filter(rng, 2),
    "filter_m3": lambda rng: _filter(rng, 3),
    "filter_m5": lambda rng: _filter(rng, 5),
    "filter_m7": lambda rng: _filter(rng, 7),
    "sine": _sine,
    "polynomial_r1": lambda rng: _polynomial(rng, 1),
    "polynomial_r4": lambda rng: _polynomial(rng, 4),
    "polynomial_r6": lambda rng: _polynomial(rng, 6),
    "trapezoid": _trapezoid,
    "constant": _constant,
    "sum": _sum,
    "scaled": _scaled,
    "stack": _stack,
    "sequence": _sequence,
}

MAX_CHECKED_ORDER = 6


def _sample_times(rng, breakpoints, count=12, margin=2e-3):
    out = []
    while len(out) < count:
        t = rng.uniform(-0.5, 6.0)
        if all(abs(t - b) > margin for b in breakpoints):
            out.append(t)
    return out


def _central_difference(ref, t, k, h):
    """Five-point central difference of derivative k − 1, in time."""
    def d(s):
        return ref.evaluate(t + s, k - 1)[k - 1]
    return (8 * (d(h) - d(-h)) - (d(2 * h) - d(-2 * h))) / (12 * h)


def _derivative_cases():
    for name, build in FAMILIES.items():
        ref, _ = build(np.random.default_rng(0))
        for k in range(1, min(ref.smoothness, MAX_CHECKED_ORDER) + 1):
            yield pytest.param(name, k, id=f"{name}-d{k}")


@pytest.mark.parametrize(("family", "k"), list(_derivative_cases()))
def test_derivative_matches_finite_difference_of_the_one_below(family, k):
    """Derivative k equals the central difference of derivative k − 1 away from breakpoints."""
    rng = np.random.default_rng(1000 + k)
    ref, breaks = FAMILIES[family](rng)
    times = _sample_times(rng, breaks)
    analytic = np.array([ref.evaluate(t, k)[k] for t in times])
    numeric = np.array([_central_difference(ref, t, k, 1e-4) for t in times])
    scale = max(1.0, float(np.abs(analytic).max()))
    np.testing.assert_allclose(numeric, analytic, rtol=0, atol=2e-7 * scale)


@pytest.mark.parametrize("family", list(FAMILIES))
def test_evaluate_shape_and_fresh_array(family):
    """evaluate(t, k) is a new (k + 1, n) array whose rows 0..j equal evaluate(t, j)."""
    rng = np.random.default_rng(7)
    ref, _ = FAMILIES[family](rng)
    top = min(ref.smoothness, MAX_CHECKED_ORDER)
    for t in (-1.0, 0.7, 2.3, 10.0):
        full = ref.evaluate(t, top)
        assert full.shape == (top + 1, ref.n)
        assert full.dtype == np.float64
        for j in range(top + 1):
            np.testing.assert_allclose(ref.evaluate(t, j), full[: j + 1], rtol=1e-10,
                                       atol=1e-12)
        full[:] = np.nan
        assert np.all(np.isfinite(ref.evaluate(t, top)))
        np.testing.assert_array_equal(ref(t), ref.evaluate(t, 0)[0])


@pytest.mark.parametrize("family", list(FAMILIES))
def test_asking_beyond_smoothness_raises(family):
    """Every reference refuses derivative smoothness + 1 with ReferenceSmoothnessError."""
    ref, _ = FAMILIES[family](np.random.default_rng(3))
    if ref.smoothness >= ANALYTIC:
        assert ref.evaluate(1.0, 12).shape == (13, ref.n)
        return
    k = ref.smoothness + 1
    with pytest.raises(ReferenceSmoothnessError,
                       match=f"up to derivative {ref.smoothness}: derivative {k} is needed"):
        ref.evaluate(1.0, k)
    with pytest.raises(ReferenceSmoothnessError) as info:
        require_smoothness(ref, k, "position reference q_d")
    assert info.value.available == ref.smoothness and info.value.required == k
    assert "position reference q_d" in str(info.value)
    assert require_smoothness(ref, ref.smoothness, "q_d") is ref


@pytest.mark.parametrize("family", list(FAMILIES))
def test_describe_round_trips_through_json_and_the_factory(family):
    """reference_from_dict(json(describe())) rebuilds a reference that evaluates identically."""
    rng = np.random.default_rng(11)
    ref, _ = FAMILIES[family](rng)
    d = json.loads(json.dumps(ref.describe()))
    assert d["type"] == ref.kind and d["n"] == ref.n and d["smoothness"] == ref.smoothness
    again = reference_from_dict(d)
    assert type(again) is type(ref) and again.describe() == d
    top = min(ref.smoothness, MAX_CHECKED_ORDER)
    for t in _sample_times(rng, [], count=5):
        np.testing.assert_array_equal(again.evaluate(t, top), ref.evaluate(t, top))


# ---------------------------------------------------------------------------
# State-variable filter


def _integrate_filter(ref: StateVariableFilter, t_eval: np.ndarray) -> np.ndarray:
    """Integrate (d/dt + ω)^m y = ω^m u from rest with scipy, restarting at each step.

    The state is z_j = y^(j) / ω^j (a scaled companion form, well conditioned):
    ż_j = ω z_(j+1) for j < m − 1 and ż_(m−1) = ω (u − Σ_j C(m, j) z_j).

    Returns:
        Array ``(len(t_eval), m, n)`` of y, ẏ, ..., y^(m−1).
    """
    m, n, omega = ref.order, ref.n, ref.bandwidth
    binom = np.array([math.comb(m, j) for j in range(m)], dtype=float)[:, None]

    def rhs(t, z, u):
        y = z.reshape(m, n)
        dy = np.empty_like(y)
        dy[:-1] = omega * y[1:]
        dy[-1] = omega * (u - np.sum(binom * y, axis=0))
        return dy.ravel()

    switch = [s[0] for s in ref.describe()["steps"]]
    edges = [min(t_eval.min(), min(switch, default=0.0)) - 1.0] + switch + [t_eval.max() + 0.01]
    z = np.zeros((m, n))
    z[0] = ref.input(edges[0])
    out = np.full((len(t_eval), m, n), np.nan)
    for a, b in zip(edges[:-1], edges[1:]):
        if b <= a:
            continue
        inside = (t_eval >= a) & (t_eval < b)
        times = np.append(t_eval[inside], b)
        sol = scipy.integrate.solve_ivp(rhs, (a, b), z.ravel(), method="DOP853",
                                        args=(ref.input(a),), rtol=1e-12, atol=1e-14,
                                        t_eval=times)
        assert sol.success
        out[inside] = sol.y.T[:-1].reshape(-1, m, n)
        z = sol.y[:, -1].reshape(m, n)
    return out * omega ** np.arange(m)[:, None]


@pytest.mark.parametrize("order", [1, 2, 4, 5, 6])
def test_filter_equals_the_integrated_filter_ode(order):
    """The closed form equals scipy's integration of the filter ODE, states 0..m−1."""
    rng = np.random.default_rng(order)
    steps = [(0.2, rng.uniform(-1, 1, 2)), (1.1, rng.uniform(-1, 1, 2)),
             (1.1, rng.uniform(-1, 1, 2)), (2.0, rng.uniform(-1, 1, 2))]
    ref = StateVariableFilter([0.3, -0.4], steps, bandwidth=[40.0, 12.0], order=order)
    t_eval = np.sort(rng.uniform(-0.5, 3.5, 40))
    numeric = _integrate_filter(ref, t_eval)
    analytic = np.array([ref.derivatives(t, order - 1) for t in t_eval])
    scale = np.abs(analytic).max(axis=(0, 2), keepdims=True) + 1e-12
    assert np.all(np.abs(numeric - analytic) <= 1e-8 * scale)


@pytest.mark.parametrize("order", [1, 3, 5, 8])
def test_filter_highest_derivative_satisfies_the_filter_equation(order):
    """Row m of derivatives() equals ω^m u − Σ C(m, j) ω^(m−j) y^(j)."""
    rng = np.random.default_rng(20 + order)
    ref, _ = _filter(rng, order, n=3)
    for t in _sample_times(rng, []):
        d = ref.derivatives(t, order)
        scale = ref.bandwidth**order * (1.0 + np.abs(d[0]) + np.abs(ref.input(t)))
        assert np.all(np.abs(d[order] - ref.filter_rate(t)) <= 1e-12 * scale)


@pytest.mark.parametrize("order", [1, 2, 4, 5])
def test_filter_step_response_is_the_erlang_distribution(order):
    """A unit step gives h = Erlang(m, ω) CDF and ḣ its density (scipy.stats.gamma)."""
    omega = 7.5
    ref = StateVariableFilter(0.0, [(1.0, 1.0)], bandwidth=omega, order=order)
    for tau in (0.01, 0.1, 0.5, 1.3, 4.0):
        d = ref.derivatives(1.0 + tau, 1)
        dist = scipy.stats.gamma(a=order, scale=1.0 / omega)
        assert d[0, 0] == pytest.approx(dist.cdf(tau), abs=1e-13)
        assert d[1, 0] == pytest.approx(dist.pdf(tau), rel=1e-11)


@pytest.mark.parametrize("order", [1, 2, 5, 7])
def test_filter_is_continuous_up_to_m_minus_1_and_jumps_at_m(order):
    """At a step, derivatives 0..m−1 are continuous and y^(m) jumps by ω^m Δ."""
    omega = np.array([9.0, 25.0])
    delta = np.array([0.7, -1.2])
    ref = StateVariableFilter([0.1, 0.2], [(1.0, [0.8, -1.0])], bandwidth=omega, order=order)
    eps = 1e-9
    before = ref.derivatives(1.0 - eps, order)
    after = ref.derivatives(1.0 + eps, order)
    scale = omega[None, :] ** np.arange(order + 1)[:, None]
    np.testing.assert_allclose(after[:order] / scale[:order], before[:order] / scale[:order],
                               atol=1e-7)
    np.testing.assert_allclose(after[order] - before[order], omega**order * delta, rtol=1e-6)
    assert ref.smoothness == order - 1


def test_filter_settles_to_the_final_value_and_rest():
    """Long after the last step the output is the last input, all derivatives zero."""
    ref = StateVariableFilter(0.0, [(0.0, 2.0), (1.0, -3.0)], bandwidth=10.0, order=5)
    d = ref.evaluate(50.0, 4)
    assert d[0, 0] == -3.0
    np.testing.assert_array_equal(d[1:], 0.0)
    before = ref.evaluate(-1.0, 4)
    assert before[0, 0] == 0.0 and np.all(before[1:] == 0.0)


# ---------------------------------------------------------------------------
# Polynomial


@pytest.mark.parametrize("r", [0, 1, 2, 3, 4, 6])
def test_rest_to_rest_coefficients_match_a_sympy_solve(r):
    """The closed-form coefficients solve p(0)=0, p(1)=1, p^(k)(0)=p^(k)(1)=0 for k ≤ r."""
    s = sympy.symbols("s")
    a = sympy.symbols(f"a0:{2 * r + 2}")
    p = sum(a[j] * s**j for j in range(2 * r + 2))
    eqs = [p.subs(s, 0), p.subs(s, 1) - 1]
    for k in range(1, r + 1):
        dk = sympy.diff(p, s, k)
        eqs += [dk.subs(s, 0), dk.subs(s, 1)]
    sol = sympy.solve(eqs, a)
    expected = np.array([float(sol[c]) for c in a])
    np.testing.assert_allclose(rest_to_rest_coefficients(r), expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("r", [1, 2, 4, 6])
def test_polynomial_boundary_conditions(r):
    """At t0 and t1 the value is start / end and derivatives 1..r vanish, from inside too."""
    rng = np.random.default_rng(r)
    start, end = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
    ref = Polynomial(start, end, 0.5, 2.0, smoothness=r)
    assert ref.degree == 2 * r + 1 and ref.smoothness == r
    # Derivative j vanishes at the ends like ε^(r + 1 − j): halving ε divides it by 2^(r+1−j).
    for edge, value, sign in ((0.5, start, 1.0), (2.0, end, -1.0)):
        near = ref.evaluate(edge + sign * 1e-5, r)
        nearer = ref.evaluate(edge + sign * 0.5e-5, r)
        np.testing.assert_allclose(nearer[0], value, atol=1e-9)
        for j in range(1, r + 1):
            np.testing.assert_allclose(near[j] / nearer[j], 2.0 ** (r + 1 - j), rtol=1e-4)
        exact = ref.evaluate(edge, r)
        np.testing.assert_array_equal(exact[0], value)
        np.testing.assert_array_equal(exact[1:], 0.0)
    np.testing.assert_array_equal(ref(0.0), start)
    np.testing.assert_array_equal(ref(3.0), end)
    np.testing.assert_allclose(ref(1.25), 0.5 * (start + end), atol=1e-12)  # symmetric profile
    # Derivative r + 1 of the unit profile jumps from 0 at s = 0 (C^r, not C^(r+1)).
    poly = np.polynomial.Polynomial(rest_to_rest_coefficients(r))
    assert abs(poly.deriv(r + 1)(0.0)) > 1.0


def test_polynomial_nine_is_c4_with_zero_snap_at_the_ends():
    """The default polynomial is the 9th-order rest-to-rest one (C^4)."""
    ref = Polynomial(0.0, 1.0, 0.0, 1.0)
    assert ref.degree == 9 and ref.smoothness == 4
    require_smoothness(ref, 4, "q_d")


# ---------------------------------------------------------------------------
# Sequence continuity detection


def _sines_with_zero_derivatives(k, tau, phase=0.3):
    """Sum of sines d(t) with d^(j)(tau) = 0 for j ≤ k and d^(k+1)(tau) = 1."""
    w = 2.0 * np.pi * np.linspace(0.4, 1.2, k + 2)
    A = np.array([[wi**j * np.sin(phase + j * np.pi / 2) for wi in w] for j in range(k + 2)])
    rhs = np.zeros(k + 2)
    rhs[-1] = 1.0
    c = np.linalg.solve(A, rhs)
    return Sum([Sinusoid(ci, wi / (2 * np.pi), phase - wi * tau) for ci, wi in zip(c, w)])


@pytest.mark.parametrize("k", [0, 1, 2, 3, 4, 5])
def test_sequence_detects_the_continuity_order_at_a_join(k):
    """Joining a sine to itself plus a bump flat to order k gives join continuity exactly k."""
    tau = 1.7
    left = Sinusoid(0.8, 0.5, 0.1)
    bump = _sines_with_zero_derivatives(k, tau)
    np.testing.assert_allclose(bump.evaluate(tau, k + 1)[:, 0], np.eye(k + 2)[-1], atol=1e-9)
    seq = Sequence([left, Sum([left, bump])], [tau])
    assert seq.join_continuity == (k,)
    assert seq.smoothness == k
    with pytest.raises(ReferenceSmoothnessError, match=f"up to derivative {k}"):
        seq.evaluate(2.0, k + 1)


def test_sequence_value_jump_and_identical_members():
    """A value jump gives −1; identical analytic members give JOIN_CHECK_ORDER."""
    s = Sinusoid(1.0, 1.0)
    assert Sequence([s, Sum([s, Constant(0.1)])], [0.3]).join_continuity == (-1,)
    same = Sequence([s, Sinusoid(1.0, 1.0)], [0.3])
    assert same.join_continuity == (JOIN_CHECK_ORDER,) and same.smoothness == JOIN_CHECK_ORDER
    # Smoothness is also capped by the members.
    p = Polynomial(0.0, 1.0, 0.0, 1.0, smoothness=3)
    assert Sequence([p, Constant(1.0)], [2.0]).smoothness == 3


def test_sequence_uses_each_segment_on_its_interval():
    """Before the first switch the first segment, from a switch on the next one."""
    a, b, c = Constant(1.0), Constant(2.0), Constant(3.0)
    seq = Sequence([a, b, c], [1.0, 2.0])
    assert [float(seq(t)[0]) for t in (0.0, 1.0, 1.5, 2.0, 9.0)] == [1.0, 2.0, 2.0, 3.0, 3.0]
    assert seq.join_continuity == (-1, -1) and seq.smoothness == -1


# ---------------------------------------------------------------------------
# Composites and simple types against closed forms


def test_sum_scaled_stack_closed_forms():
    """Sum adds, Scaled is gain ⊙ r(t − delay) + offset, Stack concatenates."""
    rng = np.random.default_rng(5)
    f, _ = _filter(rng, 5, n=2)
    s, _ = _sine(rng, n=2)
    gain, offset, delay = np.array([2.0, -0.5]), np.array([0.1, 0.2]), 0.35
    for t in (0.4, 1.9, 3.3):
        np.testing.assert_allclose((f + s).evaluate(t, 4), f.evaluate(t, 4) + s.evaluate(t, 4))
        sc = Scaled(f, gain, offset, delay).evaluate(t, 4)
        expected = f.evaluate(t - delay, 4) * gain
        expected[0] += offset
        np.testing.assert_allclose(sc, expected)
        st = PerJoint([Scaled(f, 1.0), Constant([5.0, 6.0, 7.0])]).evaluate(t, 3)
        assert st.shape == (4, 5)
        np.testing.assert_allclose(st[:, :2], f.evaluate(t, 3))
        np.testing.assert_allclose(st[0, 2:], [5.0, 6.0, 7.0])
    assert Stack([f, Trapezoid(0, 1, 0, 1)]).smoothness == 1


def test_sine_value_and_step_values():
    """Sinusoid is offset + A sin(2πft + φ); Step is right-continuous piecewise constant."""
    s = Sinusoid([1.0, 2.0], [0.5, 3.0], [0.1, -1.0], [0.0, 4.0])
    t = 0.37
    expected = np.array([0.0, 4.0]) + np.array([1.0, 2.0]) * np.sin(
        2 * np.pi * np.array([0.5, 3.0]) * t + np.array([0.1, -1.0]))
    np.testing.assert_allclose(s(t), expected, rtol=1e-14)
    step = Step(0.0, [(1.0, 2.0), (2.0, -1.0)], n=2)
    assert step.n == 2 and step.smoothness == -1
    np.testing.assert_array_equal([step(t)[0] for t in (0.5, 1.0, 1.5, 2.0, 3.0)],
                                  [0.0, 2.0, 2.0, -1.0, -1.0])
    with pytest.raises(ReferenceSmoothnessError, match="up to derivative -1: derivative 1"):
        step.evaluate(0.5, 1)
    with pytest.raises(ReferenceSmoothnessError, match="stiffness reference k_d"):
        require_smoothness(step, 2, "stiffness reference k_d")


def test_trapezoid_profile():
    """The trapezoid reaches the end, cruises at D/(T − ta), and is C^1 (not C^4)."""
    ref = Trapezoid(0.0, 3.0, 1.0, 3.0, blend=0.25)
    assert ref(1.0)[0] == 0.0 and ref(3.0)[0] == 3.0
    assert ref.evaluate(2.0, 1)[1, 0] == pytest.approx(3.0 / 1.5)
    assert ref(2.0)[0] == pytest.approx(1.5)
    for ta in (1.5, 2.5):  # velocity continuous at the blend edges
        a, b = ref.evaluate(ta - 1e-9, 1)[1, 0], ref.evaluate(ta + 1e-9, 1)[1, 0]
        assert a == pytest.approx(b, abs=1e-6)
    with pytest.raises(ReferenceSmoothnessError, match="q_d .* derivative 4 is needed"):
        require_smoothness(ref, 4, "q_d")


def test_filter_order_four_is_not_c4():
    """An order-4 filter is C^3: feeding it to a C^4 requirement raises."""
    ref = StateVariableFilter(0.0, [(1.0, 1.0)], bandwidth=20.0, order=4)
    with pytest.raises(ReferenceSmoothnessError, match="derivative 4 is needed"):
        require_smoothness(ref, 4, "position reference")
    assert ref.derivatives(1.5, 4).shape == (5, 1)


# ---------------------------------------------------------------------------
# Validation


@pytest.mark.parametrize(
    ("build", "error", "match"),
    [
        (lambda: StateVariableFilter(0.0, bandwidth=-1.0), ParameterError, "bandwidth.*> 0"),
        (lambda: StateVariableFilter(0.0, bandwidth=1.0, order=0), ParameterError,
         "order = 0: must be an integer >= 1"),
        (lambda: StateVariableFilter(0.0, [(2.0, 1.0), (1.0, 0.0)], bandwidth=1.0),
         ParameterError, r"steps\[1\].time.*non-decreasing"),
        (lambda: StateVariableFilter(0.0, [(1.0, [1.0, 2.0, 3.0])], bandwidth=[1.0, 2.0]),
         ShapeError, "bandwidth has shape"),
        (lambda: StateVariableFilter(0.0, [(1.0,)], bandwidth=1.0), ParameterError,
         r"steps\[0\].*pair"),
        (lambda: Sinusoid(1.0, -2.0), ParameterError, "frequency.*>= 0 Hz"),
        (lambda: Sinusoid([1.0, 2.0], [1.0, 2.0, 3.0]), ShapeError, "expected"),
        (lambda: Sinusoid(np.nan, 1.0), NonFiniteError, "amplitude"),
        (lambda: Polynomial(0.0, 1.0, 2.0, 1.0), ParameterError, r"t1 = 1.0: must be > t0"),
        (lambda: Polynomial(0.0, 1.0, 0.0, 1.0, smoothness=-1), ParameterError, "smoothness"),
        (lambda: Trapezoid(0.0, 1.0, 0.0, 1.0, blend=0.7), ParameterError, r"\(0, 0.5\]"),
        (lambda: Sum([Constant(1.0), Constant([1.0, 2.0])]), ParameterError,
         r"terms\[1\].n = 2: must be 1"),
        (lambda: Sum([]), ParameterError, "at least 1"),
        (lambda: Sequence([Constant(1.0), Constant(2.0)], []), ParameterError,
         "switch_times.*1 time"),
        (lambda: Sequence([Constant(1.0)] * 3, [2.0, 1.0]), ParameterError,
         r"switch_times\[1\] = 1.0: must be > switch_times\[0\]"),
        (lambda: Constant(1.0).evaluate(0.0, -1), ParameterError, "order"),
        (lambda: Constant(1.0).evaluate(0.0, 1.5), ParameterError, "order"),
        (lambda: Constant(1.0).evaluate(float("nan"), 0), NonFiniteError, "t has"),
        (lambda: Stack([Constant(1.0), "x"]), ParameterError, r"components\[1\]"),
    ],
)
def test_invalid_parameters_raise_typed_errors(build, error, match):
    """Invalid parameters raise the documented typed error saying what is valid."""
    with pytest.raises(error, match=match):
        build()


# ---------------------------------------------------------------------------
# Dict factory


def test_factory_builds_the_documented_examples():
    """The schema examples build the right types with defaults filled in."""
    f = reference_from_dict({"type": "filtered_steps", "order": 4, "bandwidth": 20.0,
                             "initial": 0.0, "steps": [[1.0, 0.5], [3.0, -0.2]]})
    assert isinstance(f, StateVariableFilter) and f.order == 4 and f.n == 1
    assert f(10.0)[0] == pytest.approx(-0.2)
    two = reference_from_dict({"type": "constant", "value": 100.0, "n": 2})
    np.testing.assert_array_equal(two(0.0), [100.0, 100.0])
    tree = reference_from_dict({
        "type": "sum",
        "terms": [
            {"type": "sine", "amplitude": [0.1, 0.2], "frequency": 0.5},
            {"type": "sequence",
             "segments": [{"type": "polynomial", "start": 0.0, "end": 1.0, "t0": 0.0,
                           "t1": 1.0, "n": 2},
                          {"type": "constant", "value": [1.0, 1.0]}],
             "switch_times": [1.5]},
        ],
    })
    assert tree.n == 2 and tree.smoothness == 4
    assert set(REFERENCE_TYPES) >= {"constant", "filtered_steps", "sine", "polynomial", "sum",
                                    "sequence", "stack", "scaled", "step", "trapezoid"}


@pytest.mark.parametrize(
    ("d", "match"),
    [
        ({"type": "spline"}, r"q_ref.type = 'spline': must be one of"),
        ({"value": 1.0}, r"q_ref.type = None: must be given"),
        ({"type": "constant"}, r"q_ref.value = None: must be given"),
        ({"type": "sine", "amplitude": 1.0, "frequency": 1.0, "freq": 2.0},
         r"q_ref.freq = 2.0: must be absent"),
        ({"type": "filtered_steps", "initial": 0.0, "bandwidth": -3.0},
         r"q_ref.bandwidth"),
        ({"type": "sum", "terms": [{"type": "constant", "value": 1.0},
                                   {"type": "sine", "amplitude": 1.0}]},
         r"q_ref.terms\[1\].frequency = None"),
        ({"type": "constant", "value": 1.0, "smoothness": 4},
         r"q_ref.smoothness = 4: must be 1000000"),
        ({"type": "sum", "terms": {"type": "constant", "value": 1.0}},
         r"q_ref.terms = .*: must be a list"),
        ("sine", r"q_ref = 'sine': must be a table"),
    ],
)
def test_factory_errors_name_the_dotted_key(d, match):
    """Malformed dicts raise ParameterError naming the dotted key and what is valid."""
    with pytest.raises(ParameterError, match=match):
        reference_from_dict(d, "q_ref")


def test_reference_is_abstract():
    """Reference cannot be instantiated; concrete references are Reference instances."""
    with pytest.raises(TypeError):
        Reference()
    assert isinstance(Constant(0.0), Reference)
