"""The family suite: invariants every registered stiffness model must satisfy.

Parametrized over :func:`vsc.stiffness.registry.kinds` with each family's
:meth:`~vsc.stiffness.registry.StiffnessKind.example`, so a new device gets the whole suite
the moment its file registers. The references are independent of the model's code: central
finite differences and the definitions of Sec. II (φ = f(s) g(q − θ), σ = ∂φ/∂q, U with
∂U/∂q = φ, s̈ = β + γ u_k).
"""

from __future__ import annotations

import numpy as np
import pytest
from shared import get_arm

from vsc.model import VariableStiffnessArm, VsaParameters
from vsc.simulation import compiled
from vsc.stiffness import registry
from vsc.stiffness.registry import kind_of, kinds

KINDS = kinds()
IDS = [k.name for k in KINDS]
N = 2
SEEDS = range(5)


def _params() -> VsaParameters:
    return VsaParameters.from_file("two_link_planar", N)


def _model(kind):
    return kind.example(_params())


def _state(model, seed: int):
    """A state drawn through the inverse map: σ inside the range, a small spring torque φ."""
    rng = np.random.default_rng(seed)
    low, high = (np.broadcast_to(np.asarray(b, dtype=float), (N,)) for b in
                 model.stiffness_range)
    high = np.minimum(high, 1e4)
    sigma = low + (high - low) * rng.uniform(0.2, 0.8, N)
    phi = sigma * rng.uniform(-0.04, 0.04, N)
    q = rng.uniform(-1.0, 1.0, N)
    theta, s = model.solve_slots(q, phi, sigma)
    return q, theta, s, phi, sigma


def _central(fun, x, h):
    return (np.asarray(fun(x + h)) - np.asarray(fun(x - h))) / (2.0 * h)


def test_every_family_has_an_example_of_its_own_kind():
    """Each registered kind builds a typical model whose compiled family is that kind."""
    assert KINDS, "no stiffness family registered"
    for kind in KINDS:
        assert kind_of(_model(kind)) is kind, kind.name


@pytest.mark.parametrize("kind", KINDS, ids=IDS)
@pytest.mark.parametrize("seed", SEEDS)
def test_inverse_map_reproduces_torque_and_stiffness(kind, seed):
    """solve_slots(q, φ, σ) gives θ, s whose φ = f(s) g(q − θ) and σ are the asked ones."""
    model = _model(kind)
    q, theta, s, phi, sigma = _state(model, seed)
    np.testing.assert_allclose(model.elastic_torque(q, theta, s), phi,
                               rtol=1e-9, atol=1e-9 * np.max(sigma))
    np.testing.assert_allclose(model.joint_stiffness(q, theta, s), sigma, rtol=1e-9)


@pytest.mark.parametrize("kind", KINDS, ids=IDS)
@pytest.mark.parametrize("seed", SEEDS)
def test_stiffness_is_the_derivative_of_the_spring_torque(kind, seed):
    """σ = ∂φ/∂q (eq. (3)'s K generalised), against central differences of φ in q."""
    model = _model(kind)
    q, theta, s, _, sigma = _state(model, seed)
    fd = _central(lambda x: model.elastic_torque(x, theta, s), q, 1e-6)
    np.testing.assert_allclose(fd, model.joint_stiffness(q, theta, s), rtol=1e-6)


@pytest.mark.parametrize("kind", KINDS, ids=IDS)
@pytest.mark.parametrize("seed", SEEDS)
def test_f_and_g_derivatives_match_finite_differences(kind, seed):
    """f′, f″ and g′, g″, g‴ equal central differences of f and of the lower derivative."""
    model = _model(kind)
    q, theta, s, _, _ = _state(model, seed)
    delta = q - theta
    hs = 1e-6 * max(1.0, float(np.max(np.abs(s))))
    f = model.f(s)
    for order in (1, 2):
        fd = _central(lambda x, o=order: model.f(x)[o - 1], s, hs)
        np.testing.assert_allclose(fd, f[order], rtol=1e-5, atol=1e-7 * np.max(np.abs(f[0])))
    g = model.g(delta)
    for order in (1, 2, 3):
        fd = _central(lambda x, o=order: model.g(x)[o - 1], delta, 1e-6)
        np.testing.assert_allclose(fd, g[order], rtol=1e-5, atol=1e-6 * np.max(np.abs(g[1])))


@pytest.mark.parametrize("kind", KINDS, ids=IDS)
@pytest.mark.parametrize("seed", SEEDS)
def test_elastic_potential_is_the_spring_torques_primitive(kind, seed):
    """∂U/∂q = φ: the spring stores what it does on the links (energy balance of Sec. II)."""
    model = _model(kind)
    q, theta, s, phi, sigma = _state(model, seed)
    fd = _central(lambda x: model.elastic_potential(x, theta, s), q, 1e-6)
    np.testing.assert_allclose(fd, model.elastic_torque(q, theta, s),
                               rtol=1e-6, atol=1e-8 * np.max(sigma))


@pytest.mark.parametrize("kind", KINDS, ids=IDS)
@pytest.mark.parametrize("seed", SEEDS)
def test_stiffness_input_acts_where_the_model_says(kind, seed):
    """With a stiffness input γ ≠ 0 (eq. (22)); without one (constant stiffness) β = γ = 0."""
    model = _model(kind)
    q, theta, s, _, _ = _state(model, seed)
    ds = np.random.default_rng(seed).normal(0.0, 1e-3, N) * (s if model.has_stiffness_input
                                                              else 0.0)
    beta, gamma = model.dynamics(q, theta, s, ds)
    assert np.all(np.isfinite(beta)) and np.all(np.isfinite(gamma))
    if model.has_stiffness_input:
        assert np.all(np.abs(gamma) > 0.0)
    else:
        np.testing.assert_array_equal(gamma, 0.0)
        np.testing.assert_array_equal(beta, 0.0)


@pytest.mark.parametrize("kind", KINDS, ids=IDS)
def test_family_is_listed_where_users_look(kind):
    """The compiled backend's support text and docs/scenarios.md name every family."""
    from pathlib import Path

    assert kind.name in compiled.supported()
    assert kind.name in registry.kind_names()
    model_name = kind.name.split("/")[0]
    docs = (Path(__file__).resolve().parents[1] / "docs" / "scenarios.md").read_text(
        encoding="utf-8")
    assert f'"{model_name}"' in docs or f"`{model_name}`" in docs, model_name


@pytest.mark.parametrize("kind", KINDS, ids=IDS)
def test_example_runs_on_a_plant(kind):
    """The example model makes a valid plant whose initial state passes the plant's checks."""
    arm = get_arm("two_link_planar")
    plant = VariableStiffnessArm(arm, _model(kind), _params())
    q, theta, s, _, _ = _state(plant.stiffness, 0)
    x0 = plant.join(q, np.zeros(N), theta, np.zeros(N), s, np.zeros(N))
    plant.check_state(x0, 0.0)
    assert np.all(np.isfinite(plant.derivative(0.0, x0, np.zeros(2 * N))))
