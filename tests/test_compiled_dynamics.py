"""Tests of vsc.dynamics.compiled: the numba kernel against the numpy reference and Pinocchio."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

# ---------------------------------------------------------------------------------------
# Models: the dynamics test set (every supported joint kind, chains and a tree)
# ---------------------------------------------------------------------------------------
from dynamics_models import MODELS, model_of, random_model, rel_err  # noqa: E402
from dynamics_models import random_state as _random_state  # noqa: E402

import vsc
from vsc import dynamics
from vsc.dynamics import RigidBodyDynamics, TimeDerivatives, _reference
from vsc.dynamics import compiled as cd
from vsc.exceptions import (
    ModelTypeError,
    NonFiniteError,
    NotPositiveDefiniteError,
    ShapeError,
    UnsupportedJointError,
)

SEEDS = [0, 1, 2]
RTOL = 1e-12


def random_state(model: pin.Model, seed: int) -> np.ndarray:
    """Rows q, dq, ddq, d3q, d4q ~ N(0, 1)."""
    return _random_state(model, seed, 2000)



def symmetric(M: np.ndarray) -> np.ndarray:
    upper = np.triu(M)
    return upper + np.triu(upper, 1).T


# ---------------------------------------------------------------------------------------
# Exactness against the numpy reference and Pinocchio
# ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", MODELS)
def test_time_derivatives_match_numpy_reference(name, seed):
    """nb_time_derivatives and CompiledDynamics equal RigidBodyDynamics to 1e-12 relative."""
    model = model_of(name)
    x = random_state(model, seed)
    ref = RigidBodyDynamics(model).time_derivatives(*x)
    raw = cd.nb_time_derivatives(cd.compiled_model(model), *x)
    wrapped = cd.CompiledDynamics(model).time_derivatives(*x)
    assert isinstance(wrapped, TimeDerivatives)
    for got in (raw, wrapped):
        for a, b in zip(got, ref):
            assert a.shape == (model.nv,)
            assert rel_err(a, b) <= RTOL


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", MODELS)
def test_tau_and_dtau_match_pinocchio(name, seed):
    """Tau is pin.rnea; dtau is dtau/dq q' + dtau/dv q'' + M q''' (computeRNEADerivatives)."""
    model = model_of(name)
    data = model.createData()
    q, dq, ddq, d3q, d4q = random_state(model, seed)
    tau, dtau, _ = cd.nb_time_derivatives(cd.compiled_model(model), q, dq, ddq, d3q, d4q)
    assert rel_err(tau, pin.rnea(model, data, q, dq, ddq)) <= RTOL
    dtau_dq, dtau_dv, M = pin.computeRNEADerivatives(model, data, q, dq, ddq)
    assert rel_err(dtau, dtau_dq @ dq + dtau_dv @ ddq + symmetric(M) @ d3q) <= RTOL


def _pin_dtau(model, data, x, t):
    """Pinocchio's exact dtau/dt at time t along the quartic with Taylor coefficients x."""
    q, dq, ddq, d3q, d4q = x
    qt = q + t * dq + t**2 / 2 * ddq + t**3 / 6 * d3q + t**4 / 24 * d4q
    dqt = dq + t * ddq + t**2 / 2 * d3q + t**3 / 6 * d4q
    ddqt = ddq + t * d3q + t**2 / 2 * d4q
    d3qt = d3q + t * d4q
    dtau_dq, dtau_dv, M = pin.computeRNEADerivatives(model, data, qt, dqt, ddqt)
    return dtau_dq @ dqt + dtau_dv @ ddqt + symmetric(M) @ d3qt


@pytest.mark.parametrize("name", MODELS)
def test_ddtau_matches_richardson_differences_of_pinocchio(name):
    """The second derivative is d/dt of Pinocchio's exact dtau (Richardson-extrapolated)."""
    model = model_of(name)
    data = model.createData()
    x = random_state(model, 0)
    h = 0.05 / (1.0 + np.abs(x).sum() ** 0.5)
    table = []
    for j in range(4):
        hj = h / 2**j
        row = [(_pin_dtau(model, data, x, hj) - _pin_dtau(model, data, x, -hj)) / (2 * hj)]
        for m in range(1, j + 1):
            row.append(row[m - 1] + (row[m - 1] - table[j - 1][m - 1]) / (4**m - 1))
        table.append(row)
    _, _, ddtau = cd.nb_time_derivatives(cd.compiled_model(model), *x)
    assert rel_err(ddtau, table[-1][-1]) <= 1e-7


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", MODELS)
def test_mass_bias_gravity_match_pinocchio(name, seed):
    """M = pin.crba (symmetric, exactly), N = rnea(q, q', 0), g = computeGeneralizedGravity."""
    model = model_of(name)
    data = model.createData()
    q, dq = random_state(model, seed)[:2]
    cm = cd.compiled_model(model)
    M = cd.nb_mass_matrix(cm, q)
    assert np.array_equal(M, M.T)
    assert rel_err(M, symmetric(pin.crba(model, data, q))) <= RTOL
    N = cd.nb_bias(cm, q, dq)
    assert rel_err(N, pin.rnea(model, data, q, dq, np.zeros(model.nv))) <= RTOL
    g = cd.nb_gravity(cm, q)
    assert rel_err(g, pin.computeGeneralizedGravity(model, data, q)) <= RTOL
    M2, N2 = cd.nb_mass_and_bias(cm, q, dq)
    assert np.array_equal(M2, M) and np.array_equal(N2, N)
    dyn = cd.CompiledDynamics(model)
    assert np.array_equal(dyn.mass_matrix(q), M)
    assert np.array_equal(dyn.bias(q, dq), N)
    assert np.array_equal(dyn.gravity(q), g)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", MODELS)
def test_forward_dynamics_matches_aba(name, seed):
    """nb_forward_dynamics = pin.aba, to 1e-12 relative times the condition number of M."""
    model = model_of(name)
    data = model.createData()
    q, dq, tau = random_state(model, seed)[:3]
    ref = pin.aba(model, data, q, dq, tau)
    cond = np.linalg.cond(symmetric(pin.crba(model, data, q)))
    ddq = cd.nb_forward_dynamics(cd.compiled_model(model), q, dq, tau)
    assert rel_err(ddq, ref) <= RTOL * max(1.0, cond)
    # and it solves M q'' + N = tau to rounding
    M, N = cd.nb_mass_and_bias(cd.compiled_model(model), q, dq)
    assert rel_err(M @ ddq + N, tau) <= RTOL * 10
    assert np.array_equal(cd.CompiledDynamics(model).forward_dynamics(q, dq, tau), ddq)


@pytest.mark.parametrize("name", MODELS)
def test_fl_rigid_terms_match_the_linearizer_recipe(name):
    """nb_fl_rigid_terms = (M, aba q'', q''' from the derived link equation, ddtau(d4q = 0))."""
    model = model_of(name)
    data = model.createData()
    rng = np.random.default_rng(5)
    q, dq, tau, damping, dphi = rng.standard_normal((5, model.nv))
    damping = np.abs(damping)
    ref = RigidBodyDynamics(model)
    ddq = pin.aba(model, data, q, dq, tau)
    M = ref.mass_matrix(q)
    zeros = np.zeros(model.nv)
    dtau0 = ref.time_derivatives(q, dq, ddq, zeros, zeros).dtau
    d3q = -np.linalg.solve(M, dtau0 + damping * ddq + dphi)
    ddtau0 = ref.time_derivatives(q, dq, ddq, d3q, zeros).ddtau
    got = cd.nb_fl_rigid_terms(cd.compiled_model(model), q, dq, tau, damping, dphi)
    cond = np.linalg.cond(M)
    assert rel_err(got[0], M) <= RTOL
    for a, b in zip(got[1:], (ddq, d3q, ddtau0)):
        assert rel_err(a, b) <= RTOL * max(1.0, cond)


def test_plain_tuple_and_named_tuple_give_identical_results():
    """The kernels accept the CompiledModel or a plain tuple of its fields, bit for bit."""
    model = model_of("panda")
    cm = cd.compiled_model(model)
    x = random_state(model, 0)
    for a, b in zip(cd.nb_time_derivatives(cm, *x), cd.nb_time_derivatives(tuple(cm), *x)):
        assert np.array_equal(a, b)


def test_armature_enters_tau_and_mass_matrix():
    """Armature a adds a q'' to tau, a q''' to dtau, a q'''' to ddtau and diag(a) to M."""
    model = random_model(6, seed=3)
    x = random_state(model, 0)
    before = cd.CompiledDynamics(model).time_derivatives(*x)
    M0 = cd.nb_mass_matrix(cd.compiled_model(model), x[0])
    armature = np.linspace(0.1, 0.6, 6)
    model.armature = armature
    after = cd.CompiledDynamics(model).time_derivatives(*x)
    for k in range(3):
        assert rel_err(after[k] - before[k], armature * x[k + 2]) <= RTOL
    assert rel_err(cd.nb_mass_matrix(cd.compiled_model(model), x[0]) - M0,
                   np.diag(armature)) <= RTOL


def test_gravity_and_armature_changes_are_picked_up():
    """compiled_model and CompiledDynamics re-read model.gravity and model.armature."""
    model = random_model(5, seed=11)
    dyn = cd.CompiledDynamics(model)
    data = model.createData()
    q = random_state(model, 1)[0]
    first = cd.compiled_model(model)
    assert cd.compiled_model(model) is first
    model.gravity = pin.Motion(np.array([1.0, -2.0, 3.0, 0.0, 0.0, 0.0]))
    model.armature = np.full(5, 0.25)
    assert cd.compiled_model(model) is not first
    assert rel_err(dyn.gravity(q), pin.computeGeneralizedGravity(model, data, q)) <= RTOL
    assert rel_err(dyn.mass_matrix(q), symmetric(pin.crba(model, data, q))) <= RTOL


def test_compiled_kernel_swaps_into_the_reference_path(monkeypatch):
    """cd.kernel has _reference.kernel's signature: assigned there, RigidBodyDynamics uses it."""
    model = model_of("random_tree_12_extras")
    x = random_state(model, 2)
    ref = RigidBodyDynamics(model).time_derivatives(*x)
    monkeypatch.setattr(_reference, "kernel", cd.kernel)
    swapped = RigidBodyDynamics(model).time_derivatives(*x)
    for a, b in zip(swapped, ref):
        assert rel_err(a, b) <= RTOL


def test_compiled_dynamics_for_caches_per_model():
    """compiled_dynamics_for returns one instance per model object, also via an Arm.

    vsc.dynamics re-exports the compiled names (lazily).
    """
    arm = vsc.load_arm("two_link_planar")
    assert cd.compiled_dynamics_for(arm) is cd.compiled_dynamics_for(arm.model)
    assert cd.compiled_dynamics_for(arm).n == 2
    assert dynamics.CompiledDynamics is cd.CompiledDynamics  # lazy re-export
    assert dynamics.compiled_model(arm.model) is cd.compiled_model(arm.model)


# ---------------------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------------------

def test_bad_inputs_raise_the_reference_errors():
    """Wrong shapes raise ShapeError, NaN/inf raise NonFiniteError naming the argument."""
    dyn = cd.CompiledDynamics(model_of("ur5"))
    x = random_state(dyn.model, 0)
    with pytest.raises(ShapeError, match="dq has shape"):
        dyn.time_derivatives(x[0], x[1][:3], x[2], x[3], x[4])
    bad = x[3].copy()
    bad[2] = np.nan
    with pytest.raises(NonFiniteError, match="d3q has non-finite entries at indices \\[2\\]"):
        dyn.time_derivatives(x[0], x[1], x[2], bad, x[4])
    with pytest.raises(NonFiniteError, match="q has non-finite"):
        dyn.mass_matrix(np.full(6, np.inf))
    with pytest.raises(NonFiniteError, match="tau has non-finite"):
        dyn.forward_dynamics(x[0], x[1], np.full(6, np.nan))
    # scalars broadcast and lists are accepted, as in the reference path
    got = dyn.time_derivatives(list(x[0]), 0.0, x[2], x[3], x[4])
    ref = RigidBodyDynamics(dyn.model).time_derivatives(x[0], 0.0, x[2], x[3], x[4])
    assert rel_err(got.ddtau, ref.ddtau) <= RTOL


def test_unsupported_models_raise():
    """A non-model raises ModelTypeError, a free-flyer joint UnsupportedJointError."""
    with pytest.raises(ModelTypeError):
        cd.compiled_model("panda")
    model = pin.Model()
    model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    with pytest.raises(UnsupportedJointError, match="free|FreeFlyer"):
        cd.CompiledDynamics(model)


def test_massless_arm_is_not_positive_definite():
    """forward_dynamics raises NotPositiveDefiniteError (with q) when M is singular."""
    model = pin.Model()
    jid = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "j")
    model.appendBodyToJoint(jid, pin.Inertia.Zero(), pin.SE3.Identity())
    with pytest.raises(NotPositiveDefiniteError, match="not positive definite") as info:
        cd.CompiledDynamics(model).forward_dynamics([0.3], [0.0], [1.0])
    assert info.value.q.tolist() == [0.3]
