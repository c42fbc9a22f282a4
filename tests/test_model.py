"""Tests of the variable-stiffness arm: equations of motion, energy, equilibria, checks."""

from __future__ import annotations

import dataclasses
from functools import lru_cache
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp
from shared import user_beta as _user_beta
from shared import user_gamma as _user_gamma

import vsc
from vsc.exceptions import (
    NonFiniteError,
    ParameterError,
    RobotNotFoundError,
    ShapeError,
    StiffnessRangeError,
    VsaFileError,
)
from vsc.model import State, VariableStiffnessArm, VsaParameters
from vsc.stiffness import (
    AntagonisticStiffness,
    ConstantStiffness,
    DirectStiffness,
    PreloadMechanism,
    QuadraticTransmission,
    SecondOrderStiffness,
)


def table1_arm() -> SimpleNamespace:
    """The Table I two-link arm built directly with Pinocchio (independent of robots/)."""
    model = pin.Model()
    mass, lc, length, inertia = 0.541, 0.085, 0.3, 1.15e-2
    parent = 0
    for i in range(2):
        place = pin.SE3(np.eye(3), np.array([length if i else 0.0, 0.0, 0.0]))
        jid = model.addJoint(parent, pin.JointModelRY(), place, f"joint{i + 1}")
        body = pin.Inertia(mass, np.array([lc, 0.0, 0.0]), np.diag([5e-4, inertia, inertia]))
        model.appendBodyToJoint(jid, body, pin.SE3.Identity())
        parent = jid
    return SimpleNamespace(model=model, joint_names=("joint1", "joint2"), name="table1")


@lru_cache(maxsize=None)
def _arm(name: str):
    if name == "table1":
        return table1_arm()
    if name == "sample6":
        model = pin.buildSampleModelManipulator()
        return SimpleNamespace(model=model, joint_names=tuple(model.names[1:]), name=name)
    return vsc.load_arm(name)


ARMS = ["two_link_planar", "table1", "sample6"]


def _params(n: int, **over) -> VsaParameters:
    values = dict(motor_inertia=6.6e-5, motor_damping=0.00462, link_damping=0.001,
                  stiffness_min=13.2, stiffness_max=400.0, source="Table I")
    values.update(over)
    return VsaParameters.from_dict(values, n)


MODELS = {
    "constant": (lambda n: ConstantStiffness(np.linspace(50.0, 150.0, n)), (50.0, 150.0)),
    "direct": (lambda n: DirectStiffness(), (20.0, 350.0)),
    "second_order": (lambda n: SecondOrderStiffness(_user_beta, _user_gamma), (20.0, 350.0)),
    "preload": (lambda n: PreloadMechanism(), (20.0, 350.0)),
    "exponential": (lambda n: AntagonisticStiffness("exponential", 6.6e-5, 0.00462),
                    (0.2, 1.8)),
    "quadratic": (lambda n: AntagonisticStiffness("quadratic", 6.6e-5, 0.00462), (0.2, 1.8)),
    "cubic": (lambda n: AntagonisticStiffness("cubic", 6.6e-5, 0.00462), (0.3, 1.8)),
}


def _plant(arm_name: str, model_name: str, **over) -> VariableStiffnessArm:
    arm = _arm(arm_name)
    n = arm.model.nv
    return VariableStiffnessArm(arm, MODELS[model_name][0](n), _params(n, **over))


def _random_state(plant: VariableStiffnessArm, model_name: str, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = plant.n
    q = rng.uniform(-1.2, 1.2, n)
    theta = q - rng.uniform(-0.1, 0.1, n)
    if model_name == "constant":
        s = np.linspace(50.0, 150.0, n)
        ds = np.zeros(n)
    else:
        s = rng.uniform(*MODELS[model_name][1], n)
        ds = rng.uniform(-1.0, 1.0, n)
    return plant.join(q, rng.normal(size=n), theta, rng.normal(size=n), s, ds)


# ----------------------------------------------------------------- parameters
def test_vsa_parameters_from_bundled_file():
    """The bundled two_link_planar file gives Table I's numbers broadcast to both joints."""
    params = VsaParameters.from_file("two_link_planar", 2)
    np.testing.assert_array_equal(params.motor_inertia, [6.6e-5, 6.6e-5])
    np.testing.assert_array_equal(params.link_damping, [0.001, 0.001])
    assert params.n == 2 and "Table I" in params.source
    assert VsaParameters.from_file(vsc.load_arm("two_link_planar")).n == 2
    assert VsaParameters.from_dict(params.to_dict(), 2).to_dict() == params.to_dict()


def test_vsa_parameters_from_a_toml_path(tmp_path):
    """from_file reads a TOML file given by path, with per-joint lists."""
    path = tmp_path / "three.vsa.toml"
    path.write_text('source = "test"\nmotor_inertia = [1e-3, 2e-3, 3e-3]\n'
                    "motor_damping = 0.0\nlink_damping = 0.0\nstiffness_min = 10.0\n"
                    "stiffness_max = 100.0\nstiffness_nominal = 50.0\n")
    params = VsaParameters.from_file(path, 3)
    np.testing.assert_array_equal(params.motor_inertia, [1e-3, 2e-3, 3e-3])
    np.testing.assert_array_equal(params.stiffness_nominal, [50.0] * 3)
    with pytest.raises(ParameterError, match="a number or a list of 2 numbers"):
        VsaParameters.from_file(path, 2)


def test_vsa_parameters_file_errors(tmp_path):
    """Missing files and unknown names raise the arm module's typed errors."""
    with pytest.raises(VsaFileError):
        VsaParameters.from_file(tmp_path / "missing.vsa.toml", 2)
    with pytest.raises(RobotNotFoundError):
        VsaParameters.from_file("no_such_robot", 2)


@pytest.mark.parametrize("field, value, pattern", [
    ("motor_inertia", 0.0, "motor_inertia.*> 0"),
    ("motor_inertia", -1.0, "motor_inertia.*> 0"),
    ("motor_damping", -0.1, "motor_damping.*>= 0"),
    ("link_damping", -0.1, "link_damping.*>= 0"),
    ("stiffness_min", 0.0, "stiffness_min.*> 0"),
    ("stiffness_max", 13.2, "stiffness_max.*> stiffness_min"),
    ("stiffness_max", 5.0, "stiffness_max.*> stiffness_min"),
    ("motor_inertia", np.nan, "motor_inertia.*finite"),
    ("motor_damping", [0.0, 0.0, 0.0], r"3 values \(one per joint\) or one"),
    ("stiffness_nominal", 500.0, "stiffness_nominal.*inside"),
])
def test_vsa_parameters_validation(field, value, pattern):
    """Invalid inertia, damping or stiffness bounds raise ParameterError saying what is valid."""
    values = dict(motor_inertia=[1e-3, 1e-3], motor_damping=0.0, link_damping=0.0,
                  stiffness_min=13.2, stiffness_max=400.0)
    values[field] = value
    with pytest.raises(ParameterError, match=pattern):
        VsaParameters(**values)


def test_vsa_parameters_missing_key_and_frozen():
    """from_dict names missing keys; the dataclass is frozen and its arrays read-only."""
    with pytest.raises(ParameterError, match="missing.*link_damping"):
        VsaParameters.from_dict(dict(motor_inertia=1.0, motor_damping=0.0,
                                     stiffness_min=1.0, stiffness_max=2.0))
    params = _params(2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.motor_inertia = np.ones(2)
    with pytest.raises(ValueError):
        params.motor_inertia[0] = 1.0
    np.testing.assert_allclose(params.stiffness_nominal, np.sqrt(13.2 * 400.0))


# ----------------------------------------------------------------- layout
def test_split_join_round_trip():
    """join(*split(x)) == x and the slices follow the layout [q, q̇, θ, θ̇, s, ṡ]."""
    plant = _plant("table1", "direct")
    x = np.arange(12.0)
    st = plant.split(x)
    assert isinstance(st, State)
    np.testing.assert_array_equal(st.theta, [4.0, 5.0])
    np.testing.assert_array_equal(x[plant.slices.ds], [10.0, 11.0])
    np.testing.assert_array_equal(plant.join(*st), x)
    np.testing.assert_array_equal(plant.join(0.0, 1.0, 2.0, 3.0, 4.0, 5.0),
                                  np.repeat(np.arange(6.0), 2))


def test_shape_and_finiteness_errors():
    """Wrong shapes and NaN in x or u raise ShapeError / NonFiniteError naming the argument."""
    plant = _plant("table1", "direct")
    x = plant.equilibrium_state([0.1, 0.2], 100.0)
    with pytest.raises(ShapeError, match=r"x has shape \(11,\): expected \(12,\)"):
        plant.derivative(0.0, x[:-1], np.zeros(4))
    with pytest.raises(ShapeError, match=r"u has shape \(3,\)"):
        plant.derivative(0.0, x, np.zeros(3))
    bad = x.copy()
    bad[3] = np.nan
    with pytest.raises(NonFiniteError, match=r"x has non-finite entries at indices \[3\]"):
        plant.derivative(0.0, bad, np.zeros(4))
    with pytest.raises(NonFiniteError, match="u"):
        plant.derivative(0.0, x, [0.0, np.inf, 0.0, 0.0])
    with pytest.raises(ShapeError, match="theta"):
        plant.join(np.zeros(2), np.zeros(2), np.zeros(3), np.zeros(2), np.zeros(2), np.zeros(2))


def test_construction_errors():
    """Mismatched joint counts are refused at construction."""
    arm = _arm("table1")
    with pytest.raises(ShapeError, match="params"):
        VariableStiffnessArm(arm, DirectStiffness(), _params(3))
    with pytest.raises(ParameterError, match="length n = 2"):
        VariableStiffnessArm(arm, ConstantStiffness([50.0, 60.0, 70.0]), _params(2))
    with pytest.raises(ParameterError, match="overlapping"):
        VariableStiffnessArm(arm, ConstantStiffness(1000.0), _params(2))
    with pytest.raises(ParameterError, match="StiffnessModel"):
        VariableStiffnessArm(arm, "constant", _params(2))


# ----------------------------------------------------------------- equations of motion
@pytest.mark.parametrize("model_name", list(MODELS))
@pytest.mark.parametrize("arm_name", ARMS)
def test_derivative_matches_independent_assembly(arm_name, model_name):
    """ẋ equals the equations assembled by hand: M from crba, N from rnea, linear solves."""
    plant = _plant(arm_name, model_name)
    model, data = plant.model, pin.Data(plant.model)
    n = plant.n
    for seed in range(2):
        x = _random_state(plant, model_name, seed)
        u = np.random.default_rng(seed + 7).normal(size=2 * n) * 1e-2
        q, dq, th, dth, s, ds = (x[i * n:(i + 1) * n] for i in range(6))
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        N = pin.rnea(model, data, q, dq, np.zeros(n))
        fval = plant.stiffness.f(s)[0]
        gval = plant.stiffness.g(q - th)[0]
        phi = fval * gval
        ddq = np.linalg.solve(M, -N - 0.001 * dq - phi)
        c = plant.stiffness.inertia_factor
        ddth = (u[:n] + phi - c * 0.00462 * dth) / (c * 6.6e-5)
        beta, gamma = plant.stiffness.dynamics(q, th, s, ds)
        dds = beta + gamma * u[n:]
        dx = plant.derivative(0.0, x, u)
        scale = np.abs(ddq).max() + 1.0
        np.testing.assert_allclose(dx[:n], dq, rtol=0, atol=0)
        np.testing.assert_allclose(dx[n:2 * n], ddq, rtol=1e-10, atol=1e-10 * scale)
        np.testing.assert_allclose(dx[2 * n:3 * n], dth, rtol=0, atol=0)
        np.testing.assert_allclose(dx[3 * n:4 * n], ddth, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(dx[4 * n:5 * n], ds, rtol=0, atol=0)
        np.testing.assert_allclose(dx[5 * n:], dds, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(plant.link_acceleration(x), dx[n:2 * n], rtol=1e-14,
                                   atol=1e-14 * scale)


def test_motor_equation_sign_without_gravity():
    """A stretched spring (θ > q) accelerates the motor backwards and the link forwards."""
    arm = table1_arm()
    arm.model.gravity = pin.Motion.Zero()
    plant = VariableStiffnessArm(arm, ConstantStiffness([50.0, 100.0]),
                                 _params(2, link_damping=0.0, motor_damping=0.0))
    x = plant.join(0.0, 0.0, [0.1, 0.0], 0.0, [50.0, 100.0], 0.0)
    dx = plant.derivative(0.0, x, np.zeros(4))
    np.testing.assert_allclose(dx[6:8], [-50.0 * 0.1 / 6.6e-5, 0.0], rtol=1e-12)
    M = pin.crba(plant.model, plant.data, np.zeros(2))
    M = np.triu(M) + np.triu(M, 1).T
    np.testing.assert_allclose(dx[2:4], np.linalg.solve(M, [5.0, 0.0]), rtol=1e-12)
    assert dx[2] > 0.0


# ----------------------------------------------------------------- energy
def test_gravity_potential_gradient_is_pinocchio_gravity():
    """∂V/∂q of Pinocchio's potential energy equals g(q), the sign energy() relies on."""
    plant = _plant("sample6", "direct")
    q = np.random.default_rng(1).uniform(-1, 1, plant.n)
    h = 1e-6
    grad = np.array([
        (pin.computePotentialEnergy(plant.model, plant.data, q + h * e)
         - pin.computePotentialEnergy(plant.model, plant.data, q - h * e)) / (2 * h)
        for e in np.eye(plant.n)])
    np.testing.assert_allclose(grad, plant.gravity(q), rtol=1e-6, atol=1e-8)


def _energy_drift(plant: VariableStiffnessArm, x0: np.ndarray, duration: float) -> float:
    u = np.zeros(2 * plant.n)
    sol = solve_ivp(lambda t, x: plant.derivative(t, x, u), (0.0, duration), x0,
                    method="DOP853", rtol=1e-12, atol=1e-12, dense_output=False,
                    t_eval=np.linspace(0.0, duration, 26))
    assert sol.success
    energies = np.array([plant.energy(x) for x in sol.y.T])
    return float(np.max(np.abs(energies - energies[0])) / abs(energies[0]))


def test_energy_conserved_two_link_constant_stiffness():
    """Frictionless free motion of the two-link SEA arm keeps the total energy to 1e-9.

    Motor inertia 1e-2 kg m² (instead of Table I's 6.6e-5) keeps the motor-spring
    frequency near 70 rad/s so a 5 s run stays cheap; the property does not depend on it.
    """
    plant = VariableStiffnessArm(_arm("two_link_planar"), ConstantStiffness(50.0),
                                 _params(2, motor_inertia=1e-2, motor_damping=0.0,
                                         link_damping=0.0))
    x0 = plant.join([0.3, -0.5], [0.5, 0.2], [0.35, -0.45], [0.0, 0.3], 50.0, 0.0)
    assert _energy_drift(plant, x0, 5.0) < 1e-9


def test_energy_conserved_six_joint_arm():
    """Frictionless free motion of a six-joint SEA arm keeps the total energy to 1e-9."""
    arm = _arm("sample6")
    plant = VariableStiffnessArm(arm, ConstantStiffness(300.0),
                                 _params(6, motor_inertia=0.05, motor_damping=0.0,
                                         link_damping=0.0, stiffness_max=1000.0))
    rng = np.random.default_rng(5)
    q = rng.uniform(-1, 1, 6)
    x0 = plant.join(q, rng.normal(size=6) * 0.3, q + rng.uniform(-0.05, 0.05, 6), 0.0,
                    300.0, 0.0)
    assert _energy_drift(plant, x0, 0.5) < 1e-9


@pytest.mark.parametrize("stiffness", [
    PreloadMechanism(inertia=1e-3, damping=0.0, reaction=0.5),
    AntagonisticStiffness("exponential", 1e-2),
    AntagonisticStiffness(QuadraticTransmission(b1=0.0), 1e-2),
    AntagonisticStiffness("cubic", 1e-2),
], ids=["preload", "exponential", "quadratic", "cubic"])
def test_energy_conserved_with_stiffness_dynamics(stiffness):
    """Conservative stiffness mechanisms keep the total energy (incl. their own) to 1e-9.

    Free motion lets s drift (h > 0 pushes it down), so the run is short (0.3 s) and the
    quadratic device has b1 = 0 to keep f(s) > 0 throughout.
    """
    plant = VariableStiffnessArm(_arm("table1"), stiffness,
                                 _params(2, motor_inertia=1e-2, motor_damping=0.0,
                                         link_damping=0.0))
    s0 = [100.0, 150.0] if stiffness.kind == "preload" else [1.0, 1.3]
    x0 = plant.join([0.3, -0.5], [0.5, 0.2], [0.33, -0.46], [0.1, -0.2], s0, [0.2, -0.1])
    assert _energy_drift(plant, x0, 0.3) < 1e-9


def test_energy_parts():
    """energy() is ½q̇ᵀMq̇ + V(q) + c·½Bθ̇² + ½kδ² for a linear spring at a random state."""
    plant = _plant("table1", "constant")
    x = _random_state(plant, "constant", 3)
    q, dq, th, dth, s, _ = plant.split(x)
    M = pin.crba(plant.model, plant.data, q)
    M = np.triu(M) + np.triu(M, 1).T
    V = pin.computePotentialEnergy(plant.model, plant.data, q)
    ref = 0.5 * dq @ M @ dq + V + 0.5 * 6.6e-5 * dth @ dth + 0.5 * np.sum(s * (q - th) ** 2)
    assert plant.energy(x) == pytest.approx(ref, rel=1e-13)


def test_energy_of_non_conservative_antagonistic_raises():
    """An antagonistic transmission without a potential makes energy() raise ParameterError."""
    from vsc.stiffness import ExponentialTransmission

    plant = VariableStiffnessArm(_arm("table1"),
                                 AntagonisticStiffness(ExponentialTransmission(d=1.0), 6.6e-5),
                                 _params(2))
    with pytest.raises(ParameterError, match="d = 2 a b / c"):
        plant.energy(plant.join(0.0, 0.0, 0.0, 0.0, 1.0, 0.0))


# ----------------------------------------------------------------- equilibria
@pytest.mark.parametrize("model_name", list(MODELS))
@pytest.mark.parametrize("arm_name", ARMS)
def test_equilibrium_is_a_fixed_point(arm_name, model_name):
    """equilibrium_state(q, k) with its holding input has ẋ = 0 and σ = k."""
    plant = _plant(arm_name, model_name)
    n = plant.n
    rng = np.random.default_rng(11)
    q = rng.uniform(-1.0, 1.0, n)
    # the six-joint arm's gravity torques (up to ≈ 26 N m) need σ > c|φ| ≈ 130 N m/rad
    # with the exponential transmission
    span = (200.0, 390.0) if arm_name == "sample6" else (40.0, 300.0)
    k = np.linspace(50.0, 150.0, n) if model_name == "constant" else rng.uniform(*span, n)
    x = plant.equilibrium_state(q, k)
    st = plant.split(x)
    np.testing.assert_allclose(plant.stiffness.joint_stiffness(st.q, st.theta, st.s), k,
                               rtol=1e-12)
    u = plant.input_for_equilibrium(x)
    dx = plant.derivative(0.0, x, u)
    np.testing.assert_allclose(dx, 0.0, atol=1e-9)
    np.testing.assert_allclose(u[:n], plant.gravity(q), rtol=1e-12, atol=1e-12)
    plant.check_state(x)


@pytest.mark.parametrize("arm_name", ARMS)
def test_linear_equilibrium_closed_form(arm_name):
    """For linear springs the equilibrium is θ − q = K⁻¹ g(q), s = k, rates zero."""
    plant = _plant(arm_name, "direct")
    n = plant.n
    q = np.random.default_rng(2).uniform(-1.0, 1.0, n)
    k = np.linspace(30.0, 300.0, n)
    x = plant.equilibrium_state(q, k)
    g = pin.computeGeneralizedGravity(plant.model, pin.Data(plant.model), q)
    np.testing.assert_allclose(x[plant.slices.theta] - q, g / k, rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(x[plant.slices.s], k)
    np.testing.assert_array_equal(x[plant.slices.dq], 0.0)
    np.testing.assert_allclose(plant.derivative(0.0, x, np.concatenate([g, np.zeros(n)])),
                               0.0, atol=1e-10)


# ----------------------------------------------------------------- checks
def test_check_state_errors():
    """check_state raises for non-finite x and for σ outside the range, with name and time."""
    plant = _plant("table1", "direct")
    x = plant.equilibrium_state([0.1, 0.2], [100.0, 200.0])
    plant.check_state(x, time=0.0)
    bad = x.copy()
    bad[1] = np.inf
    with pytest.raises(NonFiniteError, match=r"at t = 1.5 s.*\[1\]"):
        plant.check_state(bad, time=1.5)
    low = x.copy()
    low[plant.slices.s] = [100.0, -3.0]
    with pytest.raises(StiffnessRangeError, match=r"'joint2' stiffness -3 N m/rad at t = 2 s"):
        plant.check_state(low, time=2.0)
    high = x.copy()
    high[plant.slices.s] = [500.0, 100.0]
    with pytest.raises(StiffnessRangeError, match=r"'joint1'.*must be in \[13.2, 400\]") as e:
        plant.check_state(high)
    assert e.value.joint == "joint1" and e.value.value == 500.0
    with pytest.raises(ShapeError):
        plant.check_state(x[:5])


def test_check_state_uses_model_and_params_ranges():
    """The valid range is the stiffness model's range within the parameters' range."""
    plant = VariableStiffnessArm(_arm("table1"), DirectStiffness(20.0, 1000.0), _params(2))
    low, high = plant.stiffness_bounds()
    np.testing.assert_array_equal(low, [20.0, 20.0])
    np.testing.assert_array_equal(high, [400.0, 400.0])
    x = plant.equilibrium_state([0.0, 0.0], [15.0, 100.0])
    with pytest.raises(StiffnessRangeError, match="joint1"):
        plant.check_state(x)


def test_unreachable_equilibrium_raises():
    """An equilibrium the antagonistic transmission cannot produce raises StiffnessRangeError."""
    plant = _plant("table1", "exponential")
    q = np.array([0.0, 0.0])  # gravity torque ≈ 2.2 N m on joint 1: σ must exceed c|φ| ≈ 11
    with pytest.raises(StiffnessRangeError, match="exponential"):
        plant.equilibrium_state(q, [5.0, 100.0])


def test_attributes_and_description():
    """The plant exposes arm, stiffness, params, n, dynamics and a JSON-able description."""
    import json

    from vsc.dynamics import RigidBodyDynamics
    from vsc.dynamics.compiled import CompiledDynamics

    plant = _plant("two_link_planar", "cubic")
    assert plant.n == 2 and plant.joint_names == ("joint1", "joint2")
    # the production dynamics is the compiled kernel; the oracle agrees with it
    assert isinstance(plant.dynamics, CompiledDynamics) and plant.dynamics.model is plant.model
    q = np.array([0.3, -0.7])
    np.testing.assert_allclose(plant.dynamics.mass_matrix(q),
                               RigidBodyDynamics(plant.model).mass_matrix(q), rtol=1e-13)
    desc = plant.describe()
    assert json.loads(json.dumps(desc)) == desc
    assert desc["stiffness"]["kind"] == "antagonistic"
    assert "VariableStiffnessArm" in repr(plant)
