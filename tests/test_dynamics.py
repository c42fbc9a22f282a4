"""Tests of vsc.dynamics: exact tau, dtau/dt, d2tau/dt2 against independent references."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest
from dynamics_models import MODELS, model_of, random_joint, random_model, rel_err  # noqa: I001
from dynamics_models import random_state as _random_state

import vsc
from vsc.dynamics import (
    BACKENDS,
    RigidBodyDynamics,
    TimeDerivatives,
    _reference,
    dynamics_for,
    time_derivatives,
)
from vsc.dynamics.compiled import CompiledDynamics
from vsc.exceptions import (
    ModelTypeError,
    NonFiniteError,
    ParameterError,
    ShapeError,
    UnsupportedJointError,
    VscError,
)

# ---------------------------------------------------------------------------------------
# Models
# ---------------------------------------------------------------------------------------

#: Table I of the paper: the two identical links of the planar arm.
LINK_LENGTH = 0.3  # [m]
LINK_MASS = 0.541  # [kg]
LINK_COM = 0.085  # [m]
LINK_INERTIA = 1.15e-2  # [kg m^2] about the centre of mass
GRAVITY = 9.81  # [m/s^2]


SEEDS = [0, 1, 2]


def random_state(model: pin.Model, seed: int) -> np.ndarray:
    """Rows q, dq, ddq, d3q, d4q ~ N(0, 1)."""
    return _random_state(model, seed, 1000)



# ---------------------------------------------------------------------------------------
# Independent references
# ---------------------------------------------------------------------------------------

def _symmetric(M: np.ndarray) -> np.ndarray:
    upper = np.triu(M)
    return upper + np.triu(upper, 1).T


def polynomial_motion(x: np.ndarray, t: float) -> tuple[np.ndarray, ...]:
    """q(t) and its first three derivatives for the quartic with Taylor coefficients x."""
    q, dq, ddq, d3q, d4q = x
    return (q + t * dq + t**2 / 2 * ddq + t**3 / 6 * d3q + t**4 / 24 * d4q,
            dq + t * ddq + t**2 / 2 * d3q + t**3 / 6 * d4q,
            ddq + t * d3q + t**2 / 2 * d4q,
            d3q + t * d4q)


def pinocchio_dtau(model: pin.Model, data: pin.Data, q, dq, ddq, d3q) -> np.ndarray:
    """dtau/dt = dtau/dq dq + dtau/ddq ddq + M d3q, from pin.computeRNEADerivatives."""
    dtau_dq, dtau_dv, M = pin.computeRNEADerivatives(model, data, q, dq, ddq)
    return dtau_dq @ dq + dtau_dv @ ddq + _symmetric(M) @ d3q


def richardson_ddtau(model: pin.Model, x: np.ndarray, levels: int = 4) -> np.ndarray:
    """d2tau/dt2 at t = 0: Richardson-extrapolated central differences of Pinocchio's dtau/dt."""
    data = model.createData()
    speed = (1.0 + np.abs(x[1]).sum() + np.sqrt(np.abs(x[2]).sum())
             + np.cbrt(np.abs(x[3]).sum()) + np.abs(x[4]).sum() ** 0.25)
    h = 0.2 / speed
    table: list[list[np.ndarray]] = []
    for j in range(levels):
        hj = h / 2**j
        row = [(pinocchio_dtau(model, data, *polynomial_motion(x, hj))
                - pinocchio_dtau(model, data, *polynomial_motion(x, -hj))) / (2 * hj)]
        for m in range(1, j + 1):
            row.append(row[m - 1] + (row[m - 1] - table[j - 1][m - 1]) / (4**m - 1))
        table.append(row)
    return table[-1][-1]


@functools.cache
def two_link_closed_form():
    """tau, dtau, ddtau of the Table I two-link planar arm from its Lagrangian, by sympy.

    Returns a function of (q, dq, ddq, d3q, d4q) giving three (2,) arrays.
    """
    import sympy as sp

    m, lc, l, J, g = sp.symbols("m l_c l J g", positive=True)
    # x[k][i]: k-th time derivative of q_i, as plain symbols.
    x = [sp.symbols(f"q{k}_1:3") for k in range(5)]

    def total_derivative(expr):
        """d/dt of an expression in q, dq, ..., along the motion (chain rule)."""
        return sum(sp.diff(expr, x[k][i]) * x[k + 1][i] for k in range(4) for i in range(2))

    (q1, q2), (dq1, dq2) = x[0], x[1]
    # Rotation about +y maps (x, 0, 0) to (x cos q, 0, -x sin q): positions in the (x, z) plane.
    p1 = sp.Matrix([lc * sp.cos(q1), -lc * sp.sin(q1)])
    p2 = sp.Matrix([l * sp.cos(q1) + lc * sp.cos(q1 + q2), -l * sp.sin(q1) - lc * sp.sin(q1 + q2)])
    v1, v2 = (pc.applyfunc(total_derivative) for pc in (p1, p2))
    kinetic = m * (v1.dot(v1) + v2.dot(v2)) / 2 + J * (dq1**2 + (dq1 + dq2) ** 2) / 2
    lagrangian = kinetic - m * g * (p1[1] + p2[1])
    tau = sp.Matrix([sp.expand(total_derivative(sp.diff(lagrangian, x[1][i]))
                               - sp.diff(lagrangian, x[0][i])) for i in range(2)])
    dtau = tau.applyfunc(total_derivative)
    ddtau = dtau.applyfunc(total_derivative)
    params = (m, lc, l, J, g)
    symbols = params + tuple(s for order in x for s in order)
    func = sp.lambdify(symbols, [tau, dtau, ddtau], "numpy")
    values = (LINK_MASS, LINK_COM, LINK_LENGTH, LINK_INERTIA, GRAVITY)

    def evaluate(q, dq, ddq, d3q, d4q):
        out = func(*values, *np.concatenate([q, dq, ddq, d3q, d4q]))
        return tuple(np.asarray(e, dtype=float).reshape(2) for e in out)

    return evaluate


@pytest.mark.parametrize("backend", BACKENDS)
# ---------------------------------------------------------------------------------------
# Exactness
# ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", MODELS)
def test_tau_matches_rnea(name, seed, backend):
    """The torque equals pin.rnea(q, dq, ddq) to 1e-12 relative."""
    model = model_of(name)
    x = random_state(model, seed)
    result = time_derivatives(model, *x, backend=backend)
    assert isinstance(result, TimeDerivatives)
    assert rel_err(result.tau, pin.rnea(model, model.createData(), *x[:3])) < 1e-12


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", MODELS)
def test_dtau_matches_rnea_derivatives(name, seed, backend):
    """The torque rate equals dtau/dq dq + dtau/ddq ddq + M d3q (computeRNEADerivatives), 1e-12."""
    model = model_of(name)
    x = random_state(model, seed)
    reference = pinocchio_dtau(model, model.createData(), *x[:4])
    assert rel_err(time_derivatives(model, *x, backend=backend).dtau, reference) < 1e-12


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", MODELS)
def test_ddtau_matches_richardson_finite_differences(name, seed, backend):
    """The torque's 2nd derivative equals Richardson-extrapolated FD of Pinocchio's dtau, 1e-9."""
    model = model_of(name)
    x = random_state(model, seed)
    ddtau = time_derivatives(model, *x, backend=backend).ddtau
    assert rel_err(ddtau, richardson_ddtau(model, x)) < 1e-9


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("seed", SEEDS + [3, 4])
def test_two_link_matches_sympy_lagrangian(seed, backend):
    """On the Table I two-link arm, tau, dtau, ddtau equal the symbolic Lagrangian's, 1e-12."""
    model = model_of("two_link_planar")
    x = random_state(model, seed)
    result = time_derivatives(model, *x, backend=backend)
    for ours, exact in zip(result, two_link_closed_form()(*x)):
        assert rel_err(ours, exact) < 1e-12


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", MODELS)
def test_snap_enters_only_ddtau_and_linearly_through_mass_matrix(name, backend):
    """ddtau(d4q) - ddtau(0) = M d4q, and tau, dtau do not depend on d4q (eq. (11))."""
    model = model_of(name)
    dynamics = dynamics_for(model, backend)
    x = random_state(model, 5)
    with_snap = dynamics.time_derivatives(*x)
    without = dynamics.time_derivatives(*x[:4], np.zeros(model.nv))
    M = dynamics.mass_matrix(x[0])
    assert rel_err(with_snap.ddtau - without.ddtau, M @ x[4]) < 1e-12
    np.testing.assert_array_equal(with_snap.tau, without.tau)
    np.testing.assert_array_equal(with_snap.dtau, without.dtau)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", MODELS)
def test_motion_at_rest_has_zero_torque_derivatives(name, backend):
    """At rest (dq = ddq = d3q = d4q = 0) tau is gravity and both derivatives vanish."""
    model = model_of(name)
    dynamics = dynamics_for(model, backend)
    q = random_state(model, 6)[0]
    zero = np.zeros(model.nv)
    result = dynamics.time_derivatives(q, zero, zero, zero, zero)
    assert rel_err(result.tau, pin.rnea(model, model.createData(), q, zero, zero)) < 1e-12
    assert np.max(np.abs(result.dtau)) < 1e-12
    assert np.max(np.abs(result.ddtau)) < 1e-12


@pytest.mark.parametrize("name", MODELS)
def test_forward_kinematics_matches_pinocchio(name):
    """The kernel's own forward kinematics equals data.oMi from pin.forwardKinematics."""
    model = model_of(name)
    data = model.createData()
    q = random_state(model, 7)[0]
    pin.forwardKinematics(model, data, q)
    R, p = _reference.forward_kinematics(_reference.extract_constants(model), q)
    for i in range(model.nv):
        np.testing.assert_allclose(R[i], data.oMi[i + 1].rotation, rtol=0, atol=1e-12)
        np.testing.assert_allclose(p[i], data.oMi[i + 1].translation, rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------------------
# M, N, g
# ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", MODELS)
def test_mass_bias_gravity_match_rnea(name):
    """M is symmetric with columns rnea(q, 0, e_j) - g(q); N = rnea(q, dq, 0); g = rnea(q, 0, 0)."""
    model = model_of(name)
    data = model.createData()
    dynamics = RigidBodyDynamics(model)
    x = random_state(model, 8)
    q, dq = x[0], x[1]
    zero = np.zeros(model.nv)
    g = pin.rnea(model, data, q, zero, zero)
    columns = np.column_stack([pin.rnea(model, data, q, zero, e) - g for e in np.eye(model.nv)])
    M = dynamics.mass_matrix(q)
    np.testing.assert_array_equal(M, M.T)
    assert rel_err(M, columns) < 1e-12
    assert rel_err(dynamics.gravity(q), g) < 1e-12
    assert rel_err(dynamics.bias(q, dq), pin.rnea(model, data, q, dq, zero)) < 1e-12
    tau = dynamics.time_derivatives(*x).tau
    assert rel_err(tau, M @ x[2] + dynamics.bias(q, dq)) < 1e-12


@pytest.mark.parametrize("backend", BACKENDS)
def test_gravity_and_armature_changes_are_picked_up(backend):
    """Changing model.gravity or model.armature after first use changes the result to match."""
    model = random_model(6, seed=3)
    dynamics = dynamics_for(model, backend)
    x = random_state(model, 9)
    before = dynamics.time_derivatives(*x).tau
    model.gravity = pin.Motion(np.array([1.0, -2.0, 3.0, 0.0, 0.0, 0.0]))
    model.armature = np.linspace(0.1, 0.6, model.nv)
    after = dynamics_for(model, backend).time_derivatives(*x)
    reference = pin.rnea(model, model.createData(), *x[:3])
    assert rel_err(after.tau, reference) < 1e-12
    assert rel_err(before, reference) > 1e-6
    assert rel_err(after.dtau, pinocchio_dtau(model, model.createData(), *x[:4])) < 1e-12


# ---------------------------------------------------------------------------------------
# Arms, caching, errors
# ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Holder:
    """Anything with a ``.model``, like vsc.arm.Arm."""

    model: object


def test_arm_like_objects_and_models_share_one_cached_dynamics():
    """An object with .model and the model itself give the same cached dynamics (each backend)."""
    model = model_of("ur5")
    for backend in BACKENDS:
        assert dynamics_for(_Holder(model), backend) is dynamics_for(model, backend)
        assert dynamics_for(model.copy(), backend) is not dynamics_for(model, backend)
    x = random_state(model, 10)
    np.testing.assert_array_equal(time_derivatives(_Holder(model), *x, backend="reference").ddtau,
                                  RigidBodyDynamics(model).time_derivatives(*x).ddtau)
    np.testing.assert_array_equal(time_derivatives(_Holder(model), *x).ddtau,
                                  CompiledDynamics(model).time_derivatives(*x).ddtau)


@pytest.mark.parametrize("name", MODELS)
def test_compiled_is_the_default_and_agrees_with_the_reference(name):
    """dynamics_for/time_derivatives default to the compiled kernel; it equals the oracle, 1e-12."""
    model = model_of(name)
    assert isinstance(dynamics_for(model), CompiledDynamics)
    assert isinstance(dynamics_for(model, "reference"), RigidBodyDynamics)
    x = random_state(model, 15)
    fast, reference = time_derivatives(model, *x), time_derivatives(model, *x, backend="reference")
    assert isinstance(fast, TimeDerivatives)
    for ours, oracle in zip(fast, reference):
        assert rel_err(ours, oracle) < 1e-12
    assert rel_err(dynamics_for(model).mass_matrix(x[0]),
                   dynamics_for(model, "reference").mass_matrix(x[0])) < 1e-12


@pytest.mark.parametrize("backend", ["numba", "Compiled", "", None, 1])
def test_unknown_backend_raises_parameter_error(backend):
    """A backend other than 'compiled'/'reference' raises ParameterError naming both."""
    model = model_of("two_link_planar")
    with pytest.raises(ParameterError, match="backend = .*'compiled' or 'reference'") as info:
        dynamics_for(model, backend)
    assert info.value.value == backend and isinstance(info.value, ValueError)
    with pytest.raises(ParameterError):
        time_derivatives(model, *np.zeros((5, 2)), backend=backend)


@pytest.mark.parametrize("bad", ["panda", None, 3.0, _Holder("not a model"), _Holder(None)])
def test_non_models_raise_model_type_error(bad):
    """Anything that is not a pin.Model nor holds one raises ModelTypeError (a TypeError)."""
    with pytest.raises(ModelTypeError, match="expected a pinocchio.Model"):
        time_derivatives(bad, 0.0, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(TypeError):
        RigidBodyDynamics(bad)


ARGUMENTS = ["q", "dq", "ddq", "d3q", "d4q"]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("index", range(5))
@pytest.mark.parametrize("shape", [(5,), (7,), (6, 1), (1, 6)])
def test_wrong_shapes_raise_shape_error(index, shape, backend):
    """An argument that is not (n,) raises ShapeError naming it and the valid shape."""
    model = model_of("sample_manipulator")
    args = list(random_state(model, 11))
    args[index] = np.ones(shape)
    with pytest.raises(ShapeError, match=rf"{ARGUMENTS[index]} has shape .*expected \(6,\)"):
        time_derivatives(model, *args, backend=backend)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("index", range(5))
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_arguments_raise_non_finite_error(index, bad, backend):
    """NaN or infinite entries raise NonFiniteError naming the argument and the entries."""
    model = model_of("sample_manipulator")
    args = list(random_state(model, 12))
    args[index][[1, 4]] = bad
    with pytest.raises(NonFiniteError, match=rf"{ARGUMENTS[index]} .*indices \[1, 4\]") as info:
        time_derivatives(model, *args, backend=backend)
    assert info.value.indices == (1, 4)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("method, nargs", [("mass_matrix", 1), ("gravity", 1), ("bias", 2)])
def test_mass_bias_gravity_validate_inputs(method, nargs, backend):
    """mass_matrix, bias and gravity raise ShapeError / NonFiniteError like time_derivatives."""
    model = model_of("sample_manipulator")
    dynamics = dynamics_for(model, backend)
    good = list(random_state(model, 13)[:nargs])
    with pytest.raises(ShapeError):
        getattr(dynamics, method)(*([np.zeros(3)] + good[1:]))
    with pytest.raises(NonFiniteError):
        getattr(dynamics, method)(*(good[:-1] + [np.full(6, np.nan)]))


def _model_with(joint, name: str = "bad") -> pin.Model:
    model = pin.Model()
    jid = model.addJoint(0, pin.JointModelRY(), pin.SE3.Identity(), "good")
    model.appendBodyToJoint(jid, pin.Inertia.FromSphere(1.0, 0.1), pin.SE3.Identity())
    jid = model.addJoint(jid, joint, pin.SE3(np.eye(3), np.array([0.3, 0, 0])), name)
    model.appendBodyToJoint(jid, pin.Inertia.FromSphere(1.0, 0.1), pin.SE3.Identity())
    return model


@pytest.mark.parametrize("joint", [pin.JointModelFreeFlyer(), pin.JointModelSpherical(),
                                   pin.JointModelRUBZ(), pin.JointModelPlanar(),
                                   pin.JointModelTranslation(),
                                   pin.JointModelSphericalZYX()])
def test_unsupported_joints_raise(joint):
    """A joint that is not one-dof revolute/prismatic raises UnsupportedJointError with its data."""
    model = _model_with(joint)
    with pytest.raises(UnsupportedJointError, match="joint 'bad' of kind") as info:
        RigidBodyDynamics(model)
    assert info.value.joint == "bad"
    assert info.value.kind == joint.shortname()
    assert isinstance(info.value, (VscError, ValueError))
    with pytest.raises(UnsupportedJointError):
        time_derivatives(model, *np.zeros((5, model.nv)))


def test_supported_joint_kinds_are_exactly_the_one_dof_ones():
    """Every advertised joint kind is accepted, and the list names the eight one-dof kinds."""
    assert set(vsc.dynamics.SUPPORTED_JOINT_KINDS) == {
        "JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
        "JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}
    rng = np.random.default_rng(0)
    for kind in range(8):
        model = _model_with(random_joint(rng, kind))
        x = random_state(model, 14)
        assert rel_err(time_derivatives(model, *x).tau,
                       pin.rnea(model, model.createData(), *x[:3])) < 1e-12
