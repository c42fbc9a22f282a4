"""The variable-stiffness arm: state layout and the link, motor and stiffness equations.

State x = [q, q̇, θ, θ̇, s, ṡ] ∈ R^{6n} (eq. (8) of the paper; s = k for linear springs),
input u = [τ, u_k] ∈ R^{2n}. With φ = f(s) g(q − θ) from the stiffness model:

    M(q) q̈ + N(q, q̇) + D_l q̇ + φ = 0        link, eq. (1) with viscous friction
    c B θ̈ + c D_m θ̇ − φ = τ                  motor, eq. (2) (c = inertia_factor)
    s̈ = β(q, θ, s, ṡ) + γ(q, θ, s, ṡ) u_k    stiffness side, eq. (17)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin
from numba import njit

from vsc._rk4 import (
    RK4_NONFINITE_STAGE,
    RK4_NONFINITE_STATE,
    RK4_OK,
    nb_rk4_combine,
    nb_rk4_stage,
)
from vsc._validation import as_float_array, as_vector
from vsc.arm import apply_joint_tables, load_vsa_file
from vsc.dynamics import dynamics_for
from vsc.dynamics.compiled import compiled_model, nb_forward_dynamics
from vsc.exceptions import (
    DeflectionRangeError,
    ModelTypeError,
    NonFiniteError,
    ParameterError,
    ShapeError,
    StiffnessRangeError,
)
from vsc.stiffness.base import StiffnessModel
from vsc.stiffness.kernels import (
    joint_beta_gamma,
    joint_fg,
    joint_flag,
    joint_rigid,
    rigid_flags,
    stiffness_table,
)

__all__ = ["PERTURBATION_KEYS", "ModelArrays", "State", "VsaParameters", "VariableStiffnessArm",
           "check_compatible_models", "describe_model", "model_arrays", "perturbed_plant"]

def _vector(name: str, value: Any, size: int) -> np.ndarray:
    """Fast path of ``as_vector`` for the integrator's hot loop (same errors)."""
    if not (isinstance(value, np.ndarray) and value.dtype.kind == "f"):
        return as_vector(name, value, size)
    arr = np.asarray(value, dtype=float)
    if arr.shape != (size,):
        return as_vector(name, arr, size)
    if not np.isfinite(arr).all():
        raise NonFiniteError(name, np.flatnonzero(~np.isfinite(arr)))
    return arr


@njit(cache=True, error_model="numpy")
def nb_plant_field(cm, x, u, phi, beta, gamma, cB, cDm, Dl, rigid, has_ddq, ddq,
                   dx):  # pragma: no cover - compiled
    """ẋ = [q̇, q̈, θ̇, θ̈, ṡ, s̈] of eqs. (1), (2), (17) into ``dx``, from the joints' φ, β, γ.

    The plant's vector field, written once: :meth:`VariableStiffnessArm.derivative` calls
    it with the stiffness model's values (compiled for the built-in models, Python for
    user callables) and the compiled loops with the compiled kernels' values.

    A rigid joint (:class:`vsc.stiffness.RigidJoint`) has no spring: τ acts on its link
    row, which is written here, once, as φ = −τ on that row (so M q̈ = −N − D_l q̇ + τ
    there); its frozen θ, θ̇, s, ṡ slots get zero derivatives, whatever ``phi``, ``beta``
    and ``gamma`` hold for it.

    Args:
        cm: The arm's :class:`vsc.dynamics.compiled.CompiledModel`.
        x: State ``(6n,)``.
        u: Input [τ; u_k] ``(2n,)``.
        phi: Elastic torque φ = f(s) g(δ) ``(n,)`` [N m].
        beta: β of s̈ = β + γ u_k ``(n,)``.
        gamma: γ ``(n,)``.
        cB: c·B ``(n,)`` [kg m²].
        cDm: c·D_m ``(n,)`` [N m s/rad].
        Dl: D_l ``(n,)`` [N m s/rad].
        rigid: Which joints are rigid: False (none), or one 0/1 or bool per joint ``(n,)``
            (:func:`~vsc.stiffness.kernels.joint_flag`).
        has_ddq: Whether ``ddq`` already holds q̈ at x (the law computed it on the way).
        ddq: q̈ ``(n,)`` [rad/s²] if ``has_ddq`` (else unused): the link equation (1),
            M q̈ = −N − D_l q̇ − φ, is solved otherwise.
        dx: Output ``(6n,)``.
    """
    n = cB.shape[0]
    for i in range(n):
        dx[i] = x[n + i]
        dx[2 * n + i] = x[3 * n + i]
        if joint_flag(rigid, i):  # its θ, θ̇, s, ṡ slots stay at 0
            dx[3 * n + i] = 0.0
            dx[4 * n + i] = x[5 * n + i]
            dx[5 * n + i] = 0.0
            continue
        dx[3 * n + i] = (u[i] + phi[i] - cDm[i] * x[3 * n + i]) / cB[i]
        dx[4 * n + i] = x[5 * n + i]
        dx[5 * n + i] = beta[i] + gamma[i] * u[n + i]
    if not has_ddq:
        tau_ext = np.empty(n)
        for i in range(n):
            link_torque = u[i] if joint_flag(rigid, i) else -phi[i]
            tau_ext[i] = link_torque - Dl[i] * x[n + i]
        ddq = nb_forward_dynamics(cm, x[0:n], x[n:2 * n], tau_ext)
    for i in range(n):
        dx[n + i] = ddq[i]


class ModelArrays(NamedTuple):
    """The arrays of one arm model that the ``nb_*`` functions read (a numba namedtuple).

    The compiled loop holds two: the simulated plant's (its vector field) and the
    controller's own model (its law); they differ when the plant is perturbed (see
    :func:`vsc.model.perturbed_plant`).

    Attributes:
        cm: The arm's :class:`vsc.dynamics.compiled.CompiledModel` (or the same eight
            arrays as a plain tuple).
        stiffness: The stiffness model's parameter NamedTuple
            (:meth:`vsc.stiffness.StiffnessModel.compiled_params`; its class picks the
            kernels of :mod:`vsc.stiffness.kernels` at compile time): a
            :class:`~vsc.stiffness.kernels.StiffnessTable` for a built-in model, a
            :class:`~vsc.stiffness.kernels.MixedStiffnessTable` for a mixed arm.
        cB: c·B ``(n,)`` [kg m²].
        cDm: c·D_m ``(n,)`` [N m s/rad].
        Dl: D_l ``(n,)`` [N m s/rad].
    """

    cm: Any
    stiffness: Any
    cB: np.ndarray
    cDm: np.ndarray
    Dl: np.ndarray


def model_arrays(plant: Any) -> ModelArrays:
    """The :class:`ModelArrays` of a ``VariableStiffnessArm`` (fresh C-contiguous copies).

    Args:
        plant: A plant whose stiffness model and arm have compiled forms
            (:func:`vsc.simulation.compiled.unsupported_reason`).

    Returns:
        Its compiled model, stiffness parameters, c·B, c·D_m and D_l.
    """
    n = int(plant.n)
    c = np.asarray(plant.stiffness.inertia_factors(n), dtype=float)  # per joint (mixed arm)
    cB = _fresh_row(c * np.asarray(plant.params.motor_inertia, dtype=float), n)
    cDm = _fresh_row(c * np.asarray(plant.params.motor_damping, dtype=float), n)
    Dl = _fresh_row(getattr(plant, "link_friction", plant.params.link_damping), n)
    cm = compiled_model(getattr(plant, "model", None) or plant.arm.model)
    cm = type(cm)(*(np.array(a, order="C", copy=True) for a in cm))
    # one numba type for every built-in model: one compiled loop serves them all
    return ModelArrays(cm, stiffness_table(plant.stiffness.compiled_params(n)), cB, cDm, Dl)


def _fresh_row(value: Any, n: int) -> np.ndarray:
    """A fresh writable C-contiguous float64 ``(n,)`` array (one numba specialization)."""
    return np.array(np.broadcast_to(np.asarray(value, dtype=float), (n,)), order="C",
                    copy=True)


@njit(cache=True, error_model="numpy")
def nb_plant(model, x, u, has_ddq, ddq, dx):  # pragma: no cover - compiled
    """ẋ = [q̇, q̈, θ̇, θ̈, ṡ, s̈] of eqs. (1), (2), (17) into ``dx`` (q̈ reused if given).

    ``model`` is a :class:`vsc.simulation._nb_control.ModelArrays` (the compiled loop's
    plant, or a controller's own model: :mod:`vsc.control._observer_kernels` integrates
    it): its stiffness kernels give φ, β, γ per joint, :func:`nb_plant_field` the field.
    """
    cm, sp, cB, cDm, Dl = model
    n = cB.shape[0]
    pbg = np.empty((3, n))
    for i in range(n):
        if joint_rigid(sp, i):  # no spring: nb_plant_field puts τ on the link row
            pbg[0, i] = 0.0
            pbg[1, i] = 0.0
            pbg[2, i] = 0.0
            continue
        th = x[2 * n + i]
        s = x[4 * n + i]
        delta = x[i] - th
        f0, f1, f2, g0, g1, g2, g3 = joint_fg(sp, i, s, delta)
        pbg[0, i] = f0 * g0
        b, gm = joint_beta_gamma(sp, i, delta, s, x[5 * n + i])
        pbg[1, i] = b
        pbg[2, i] = gm
    nb_plant_field(cm, x, u, pbg[0], pbg[1], pbg[2], cB, cDm, Dl, rigid_flags(sp), has_ddq,
                   ddq, dx)


@njit(cache=True, error_model="numpy")
def nb_rk4_step(model, x, u, h, k1, k2, k3, k4, xt):  # pragma: no cover - compiled
    """One classical RK4 step of size h [s] of :func:`nb_plant` under the held input u.

    The one RK4 of a held interval: the compiled sampled loop integrates the plant with
    it, :func:`nb_rk4_held` (the observer's model, the delay predictor) the controller's
    model. k1 at x, k2 and k3 at the half step, k4 at the full one (the field is
    autonomous under a held input); the stage states and the combination are
    :func:`vsc._rk4.nb_rk4_stage` and :func:`vsc._rk4.nb_rk4_combine` (the tableau of
    every loop, the Python one too).

    Args:
        model: The :class:`ModelArrays` to integrate.
        x: The state ``(6n,)`` (not changed).
        u: The held input ``(2n,)``.
        h: The step [s].
        k1: Scratch ``(6n,)``: the stage derivative at x.
        k2: Scratch ``(6n,)``: the first half-step stage's.
        k3: Scratch ``(6n,)``: the second half-step stage's.
        k4: Scratch ``(6n,)``: the full-step stage's.
        xt: Scratch ``(6n,)``; holds the new state when the result is :data:`vsc._rk4.RK4_OK`
            or :data:`vsc._rk4.RK4_NONFINITE_STATE`.

    Returns:
        :data:`vsc._rk4.RK4_OK`, :data:`vsc._rk4.RK4_NONFINITE_STAGE` or
        :data:`vsc._rk4.RK4_NONFINITE_STATE`.
    """
    empty = np.empty(0)
    nb_plant(model, x, u, False, empty, k1)
    stages = (k2, k3, k4)
    for m in range(3):
        if not nb_rk4_stage(x, h, m, k1, k2, k3, xt):
            return RK4_NONFINITE_STAGE
        nb_plant(model, xt, u, False, empty, stages[m])
    if not nb_rk4_combine(x, h, k1, k2, k3, k4, xt):
        return RK4_NONFINITE_STATE
    return RK4_OK


@njit(cache=True, error_model="numpy")
def nb_rk4_held(model, x, u, h, steps, out):  # pragma: no cover - compiled
    """``steps`` classical RK4 steps of size h [s] of :func:`nb_plant` under the held u.

    The stages are the compiled sampled loop's (k1 at x, k2, k3 at the half step, k4 at
    the full one; the field is autonomous under a held input). ``out`` ``(6n,)`` may be
    ``x`` itself.

    Returns:
        Whether every stage and step stayed finite (else ``out`` holds the last finite
        state).
    """
    n6 = x.shape[0]
    y = x.copy()
    k1 = np.empty(n6)
    k2 = np.empty(n6)
    k3 = np.empty(n6)
    k4 = np.empty(n6)
    yt = np.empty(n6)
    finite = True
    for _ in range(steps):
        if nb_rk4_step(model, y, u, h, k1, k2, k3, k4, yt) != RK4_OK:
            finite = False
            break
        y[:] = yt
    out[:] = y
    return finite


def _row(value: Any, n: int) -> np.ndarray:
    """A writable C-contiguous float64 ``(n,)`` array (the kernels' one specialization)."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,) or not (arr.flags.c_contiguous and arr.flags.writeable):
        arr = np.array(np.broadcast_to(arr, (n,)), order="C")
    return arr


class State(NamedTuple):
    """The six joint vectors of a state x = [q, q̇, θ, θ̇, s, ṡ], each of shape ``(n,)``.

    Attributes:
        q: Link positions in [rad].
        dq: Link velocities in [rad/s].
        theta: Motor-side coordinates in [rad] (p for antagonistic devices).
        dtheta: Their rates in [rad/s].
        s: Stiffness-side coordinates (k in [N m/rad] for linear springs).
        ds: Their rates.
    """

    q: np.ndarray
    dq: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    s: np.ndarray
    ds: np.ndarray


#: Largest spring deflection |q − θ| of a physical state [rad] (half a turn): checked on
#: initial states (:meth:`VariableStiffnessArm.check_state`).
MAX_DEFLECTION: float = float(np.pi)

_KEYS = ("motor_inertia", "motor_damping", "link_damping", "stiffness_min", "stiffness_max")
#: Optional actuator limits of a VSA file: |τ| <= torque_max [N m] and
#: |u_k| <= stiffness_input_max (units of u_k); absent means unlimited.
LIMIT_KEYS = ("torque_max", "stiffness_input_max")


@dataclass(frozen=True, eq=False)
class VsaParameters:
    """Actuator and friction parameters of a variable-stiffness arm, one value per joint.

    Attributes:
        motor_inertia: B, motor inertia in [kg m²], > 0.
        motor_damping: D_m, motor viscous friction in [N m s/rad], >= 0.
        link_damping: D_l, link-side viscous friction in [N m s/rad], >= 0.
        stiffness_min: Lowest joint stiffness in [N m/rad], > 0.
        stiffness_max: Highest joint stiffness in [N m/rad], > stiffness_min.
        stiffness_nominal: A nominal joint stiffness in [N m/rad] inside the range
            (None: the geometric mean of the bounds).
        source: Where the numbers come from.
        torque_max: Motor torque limit |τ| <= torque_max in [N m], > 0 (None: unlimited;
            ``inf`` entries too). The simulation saturates the applied τ to it.
        stiffness_input_max: Limit |u_k| <= stiffness_input_max of the stiffness-side
            input, in the units of u_k, > 0 (None: unlimited).

    Raises:
        ParameterError: If a value breaks the requirements above or the arrays differ
            in length.
    """

    motor_inertia: np.ndarray
    motor_damping: np.ndarray
    link_damping: np.ndarray
    stiffness_min: np.ndarray
    stiffness_max: np.ndarray
    stiffness_nominal: np.ndarray | None = None
    source: str = ""
    torque_max: np.ndarray | None = None
    stiffness_input_max: np.ndarray | None = None
    n: int = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        arrays = {}
        for name in (*_KEYS, "stiffness_nominal", *LIMIT_KEYS):
            value = getattr(self, name)
            if value is None:
                continue
            arr = np.atleast_1d(as_float_array(name, value))
            finite = np.isfinite(arr) | ((arr == np.inf) if name in LIMIT_KEYS else False)
            if arr.ndim != 1 or arr.size == 0 or not np.all(finite):
                raise ParameterError(name, value, "a finite 1-D array, one value per joint")
            arrays[name] = arr
        n = max(a.size for a in arrays.values())
        for name, arr in arrays.items():
            if arr.size == 1:
                arr = np.full(n, arr[0])
            if arr.size != n:
                raise ParameterError(name, arr.tolist(), f"{n} values (one per joint) or one")
            arr = arr.copy()
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "n", n)
        checks = (("motor_inertia", self.motor_inertia > 0, "> 0"),
                  ("motor_damping", self.motor_damping >= 0, ">= 0"),
                  ("link_damping", self.link_damping >= 0, ">= 0"),
                  ("stiffness_min", self.stiffness_min > 0, "> 0"),
                  ("stiffness_max", self.stiffness_max > self.stiffness_min,
                   "> stiffness_min"),
                  *((name, getattr(self, name) > 0, "> 0 (or inf: unlimited)")
                    for name in LIMIT_KEYS if getattr(self, name) is not None))
        for name, ok, valid in checks:
            if not np.all(ok):
                raise ParameterError(name, getattr(self, name).tolist(),
                                     f"{valid} for every joint")
        if self.stiffness_nominal is None:
            nominal = np.sqrt(self.stiffness_min * self.stiffness_max)
            nominal.setflags(write=False)
            object.__setattr__(self, "stiffness_nominal", nominal)
        elif not np.all((self.stiffness_nominal >= self.stiffness_min)
                        & (self.stiffness_nominal <= self.stiffness_max)):
            raise ParameterError("stiffness_nominal", self.stiffness_nominal.tolist(),
                                 "inside [stiffness_min, stiffness_max] for every joint")

    @classmethod
    def from_dict(cls, data: dict[str, Any], n: int | None = None,
                  joint_names: Any = None) -> VsaParameters:
        """Parameters from a dict with the keys of a ``.vsa.toml`` file.

        Args:
            data: Keys ``motor_inertia``, ``motor_damping``, ``link_damping``,
                ``stiffness_min``, ``stiffness_max`` (required), ``stiffness_nominal``,
                ``source`` (optional); scalars are broadcast to n; ``joints``: per-joint
                tables by URDF joint name (:func:`vsc.arm.apply_joint_tables`). Other keys
                are ignored.
            n: The number of joints (checked, and used to broadcast scalars).
            joint_names: The arm's joints in q order (needed if ``data`` has ``joints``).

        Returns:
            The validated parameters.

        Raises:
            ParameterError: If a key is missing, a value is invalid, the length is not n,
                or ``data`` has ``joints`` tables but no joint names are given.
            VsaFileError: If a ``joints`` table names no joint of the arm or is invalid.
        """
        if not isinstance(data, dict):
            raise ParameterError("VSA parameters", data, f"a table with the keys {list(_KEYS)}")
        if "joints" in data:
            if joint_names is None:
                raise ParameterError("VSA parameters joints", sorted(data["joints"]),
                                     "given with the arm's joint names (from_dict(..., "
                                     "joint_names=arm.joint_names) or from_file(arm))")
            data = apply_joint_tables(data, joint_names, "the VSA table")
        missing = [k for k in _KEYS if k not in data]
        if missing:
            raise ParameterError("VSA parameters", sorted(data),
                                 f"a table with the keys {list(_KEYS)} (missing {missing})")
        values = {}
        for key in (*_KEYS, "stiffness_nominal", *LIMIT_KEYS):
            if key not in data or (key in LIMIT_KEYS and data[key] is None):
                continue
            arr = np.atleast_1d(as_float_array(key, data[key]))
            if n is not None:
                if arr.size == 1:
                    arr = np.full(n, arr[0])
                elif arr.shape != (n,):
                    raise ParameterError(key, data[key], f"a number or a list of {n} numbers")
            values[key] = arr
        return cls(**values, source=str(data.get("source", "")))

    @classmethod
    def from_file(cls, path_or_name: str | Path | Any, n: int | None = None,
                  joint_names: Any = None) -> VsaParameters:
        """Parameters from a ``.vsa.toml`` file, a bundled robot's name or an ``Arm``.

        The file is read by :func:`vsc.arm.load_vsa_file` (which validates its keys) and
        turned into parameters by :meth:`from_dict`.

        Args:
            path_or_name: A path to a TOML file, a bundled name like ``"two_link_planar"``
                (``robots/<name>.vsa.toml``), or a :class:`vsc.arm.Arm`.
            n: The number of joints (defaults to ``arm.n`` for an Arm).
            joint_names: The arm's joints in q order, for the file's ``[joints.<name>]``
                tables (an Arm gives its own).

        Returns:
            The validated parameters.

        Raises:
            VsaFileError: If the file is missing or malformed (from ``load_vsa_file``).
            RobotNotFoundError: If a name has no bundled VSA file.
            ParameterError: If the values do not fit n joints.
        """
        if n is None and hasattr(path_or_name, "model"):
            n = int(path_or_name.model.nv)
        return cls.from_dict(load_vsa_file(path_or_name, joint_names), n)

    def to_dict(self) -> dict[str, Any]:
        """The parameters as a JSON-able dict (the keys of a ``.vsa.toml`` file)."""
        out: dict[str, Any] = {k: getattr(self, k).tolist() for k in _KEYS}
        out["stiffness_nominal"] = self.stiffness_nominal.tolist()
        out["source"] = self.source
        for key in LIMIT_KEYS:
            if getattr(self, key) is not None:
                out[key] = getattr(self, key).tolist()
        return out


class VariableStiffnessArm:
    """A rigid arm with variable-stiffness joints: the plant that controllers drive.

    State layout (use :meth:`split`, :meth:`join` or the slices):
    ``x[0:n]`` q, ``x[n:2n]`` q̇, ``x[2n:3n]`` θ, ``x[3n:4n]`` θ̇, ``x[4n:5n]`` s,
    ``x[5n:6n]`` ṡ; input ``u[0:n]`` τ [N m], ``u[n:2n]`` u_k.

    Args:
        arm: A :class:`vsc.arm.Arm` (anything with ``.model``, a ``pin.Model`` with
            nq == nv == n, and optionally ``.joint_names``).
        stiffness: The joints' stiffness model.
        params: Actuator and friction parameters (n values each).

    Attributes:
        arm: The arm.
        stiffness: The stiffness model.
        params: The parameters.
        dynamics: The compiled dynamics of the arm's model
            (:class:`vsc.dynamics.compiled.CompiledDynamics`: M(q), N(q, q̇) and the exact
            τ, τ̇, τ̈; built on first use). The numpy reference, the tests' oracle, is
            ``vsc.dynamics.RigidBodyDynamics(plant.model)``.
        n: The number of joints.
        joint_names: The joint names in q order.

    Raises:
        ModelTypeError: If ``arm`` is not an Arm (e.g. a robot name: load it first with
            :func:`vsc.load_arm`) or has no ``pin.Model``.
        ShapeError: If the model has nq != nv or the parameters have the wrong length.
        ParameterError: If ``stiffness`` or ``params`` has the wrong type, the stiffness
            model's per-joint parameters have the wrong length, or its stiffness range
            does not overlap the params' range.
    """

    def __init__(self, arm: Any, stiffness: StiffnessModel, params: VsaParameters):
        model = getattr(arm, "model", None)
        if not isinstance(model, pin.Model):
            raise ModelTypeError(arm)
        if model.nq != model.nv:
            raise ShapeError("arm.model configuration (nq, nv)", (model.nq, model.nv),
                             (model.nv, model.nv))
        n = int(model.nv)
        if not isinstance(stiffness, StiffnessModel):
            raise ParameterError("stiffness", stiffness, "a vsc.stiffness.StiffnessModel")
        if not isinstance(params, VsaParameters):
            raise ParameterError("params", params, "a vsc.model.VsaParameters")
        if params.n != n:
            raise ShapeError("params", (params.n,), (n,))
        if stiffness.n is not None and stiffness.n != n:
            raise ParameterError("stiffness model per-joint parameters", stiffness.n,
                                 f"scalars or arrays of length n = {n}")
        self.arm = arm
        #: The factors this plant was made with by :func:`perturbed_plant` (None: nominal).
        self.perturbation: dict[str, Any] | None = None
        #: Which joints are rigid (:class:`vsc.stiffness.RigidJoint`), ``(n,)`` bool.
        self.rigid = np.array(stiffness.rigid_joints(n), dtype=bool)
        self.rigid.flags.writeable = False
        #: :func:`nb_plant_field`'s ``rigid`` flag: the mask, or False on an arm without one
        self._rigid_flag = self.rigid.copy() if self.rigid.any() else False
        if self.rigid.any():
            # a rigid joint's rotor is armature on its row: the plant's own model copy
            model = model.copy()
            armature = np.array(model.armature, dtype=float)
            armature[self.rigid] += (stiffness.inertia_factors(n)
                                     * np.asarray(params.motor_inertia))[self.rigid]
            model.armature = armature
        self.model = model
        self.data = model.createData()
        self.stiffness = stiffness
        self.params = params
        self.n = n
        names = getattr(arm, "joint_names", None)
        self.joint_names = (tuple(names) if names is not None
                            else tuple(model.names[1:1 + n]))
        # c per joint: 2 on antagonistic joints, 1 elsewhere (a mixed arm has both)
        self.c = stiffness.inertia_factors(n)
        self._cB = self.c * params.motor_inertia
        self._cDm = self.c * params.motor_damping
        #: The links' viscous friction D_l [N m s/rad], plus c·D_m on rigid joints (their
        #: motor turns with the link): the D of M q̈ + N + D q̇ = −φ (τ on rigid rows).
        self.link_friction = np.array(np.asarray(params.link_damping, dtype=float)
                                      + np.where(self.rigid, self._cDm, 0.0))
        self.link_friction.flags.writeable = False
        self._Dl = self.link_friction
        low, high = stiffness.stiffness_range
        self._low = np.maximum(np.broadcast_to(low, (n,)), params.stiffness_min)
        self._high = np.minimum(np.broadcast_to(high, (n,)), params.stiffness_max)
        if np.any(self._low > self._high):
            raise ParameterError(
                "stiffness model range", [np.broadcast_to(low, (n,)).tolist(),
                                          np.broadcast_to(high, (n,)).tolist()],
                f"overlapping params' range [{params.stiffness_min.tolist()}, "
                f"{params.stiffness_max.tolist()}] N m/rad")
        self.slices = State(*(slice(i * n, (i + 1) * n) for i in range(6)))
        self._consts: tuple = ()  # c·B, c·D_m, D_l for nb_plant_field (on first use)
        self._no_ddq = np.empty(0)

    @property
    def dynamics(self) -> Any:
        """The compiled dynamics of the arm's model (cached per model; see the class doc)."""
        return dynamics_for(self.model)

    # ------------------------------------------------------------------ layout
    def split(self, x: np.ndarray) -> State:
        """Split a state into its six joint vectors (copies).

        Raises:
            ShapeError: If x is not of shape ``(6n,)``.
            NonFiniteError: If x has NaN or infinite entries.
        """
        x = _vector("x", x, 6 * self.n)
        return State(*(x[sl].copy() for sl in self.slices))

    def join(self, q: np.ndarray, dq: np.ndarray, theta: np.ndarray, dtheta: np.ndarray,
             s: np.ndarray, ds: np.ndarray) -> np.ndarray:
        """Assemble a state x = [q, q̇, θ, θ̇, s, ṡ] of shape ``(6n,)``.

        Raises:
            ShapeError: If a part is not of shape ``(n,)`` (scalars are broadcast).
            NonFiniteError: If a part has NaN or infinite entries.
        """
        parts = dict(q=q, dq=dq, theta=theta, dtheta=dtheta, s=s, ds=ds)
        return np.concatenate([as_vector(k, v, self.n) for k, v in parts.items()])

    # ------------------------------------------------------------------ dynamics
    def _field(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """ẋ by :func:`nb_plant_field` (x and u validated here)."""
        n = self.n
        x = _row(_vector("x", x, 6 * n), 6 * n)
        u = _row(_vector("u", u, 2 * n), 2 * n)
        q, th, s, ds = x[:n], x[2 * n:3 * n], x[4 * n:5 * n], x[5 * n:]
        phi = self.stiffness.elastic_torque(q, th, s)
        beta, gamma = self.stiffness.dynamics(q, th, s, ds)
        if not self._consts:
            self._consts = (_row(self._cB, n), _row(self._cDm, n), _row(self._Dl, n))
        dx = np.empty(6 * n)
        # compiled_model follows changes of the model's gravity and armature
        nb_plant_field(compiled_model(self.model), x, u, _row(phi, n), _row(beta, n),
                       _row(gamma, n), *self._consts, self._rigid_flag, False, self._no_ddq,
                       dx)
        return dx

    def derivative(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Time derivative ẋ of the state under input u.

        Args:
            t: Time in [s] (the plant is time-invariant; kept for integrators).
            x: State, shape ``(6n,)``.
            u: Input [τ, u_k], shape ``(2n,)``.

        Returns:
            ẋ = [q̇, q̈, θ̇, θ̈, ṡ, s̈], shape ``(6n,)``.

        Raises:
            ShapeError: If x or u has the wrong shape.
            NonFiniteError: If x or u has NaN or infinite entries.
        """
        return self._field(x, u)

    def link_acceleration(self, x: np.ndarray) -> np.ndarray:
        """Link acceleration q̈ = M⁻¹(−N − D_l q̇ − φ) in [rad/s²] (independent of u).

        Raises:
            ShapeError: If x has the wrong shape.
            NonFiniteError: If x has NaN or infinite entries.
        """
        return self._field(x, np.zeros(2 * self.n))[self.n:2 * self.n]

    def input_for_equilibrium(self, x: np.ndarray) -> np.ndarray:
        """The input u that keeps θ̈ = 0 and s̈ = 0 at state x.

        τ = c D_m θ̇ − φ and u_k = −β/γ (u_k = 0 where γ = 0). At a static equilibrium
        (see :meth:`equilibrium_state`) this input makes ẋ = 0.

        Raises:
            ShapeError: If x has the wrong shape.
            ParameterError: If γ = 0 but β ≠ 0 at some joint (no u_k can hold s).
        """
        st = self.split(x)
        phi = self.stiffness.elastic_torque(st.q, st.theta, st.s)
        beta, gamma = self.stiffness.dynamics(st.q, st.theta, st.s, st.ds)
        held = gamma != 0.0
        if np.any(~held & (beta != 0.0)):
            raise ParameterError("stiffness model", self.stiffness.kind,
                                 "a model whose s can be held (γ ≠ 0 or β = 0)")
        u_k = np.where(held, -beta / np.where(held, gamma, 1.0), 0.0)
        tau = self._cDm * st.dtheta - phi
        if self.rigid.any():  # a rigid joint holds its link: gravity plus friction
            tau = np.where(self.rigid, self.gravity(st.q) + self._Dl * st.dq, tau)
        return np.concatenate([tau, u_k])

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Generalized gravity torque g(q) in [N m] (Pinocchio)."""
        q = as_vector("q", q, self.n)
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, q))

    # ------------------------------------------------------------------ energy
    def energy(self, x: np.ndarray) -> float:
        """Total mechanical energy in [J].

        Sum of the link kinetic energy ½ q̇ᵀM q̇, the motor kinetic energy c·½ B θ̇²,
        the stiffness-side kinetic energy of the model (¼ B ṡ² antagonistic, ½ J_k k̇²
        preload, 0 otherwise), the elastic potential of the model (½ k δ² for linear
        springs; U(δ, s) for conservative antagonistic transmissions) and the gravity
        potential (Pinocchio, ∂V/∂q = g(q)). Without friction and inputs it is conserved
        for the constant spring, the preload mechanism with ε = ½ and the conservative
        antagonistic transmissions.

        Raises:
            ShapeError: If x has the wrong shape.
            ParameterError: If the stiffness model has no elastic potential (a
                non-conservative antagonistic transmission).
        """
        st = self.split(x)
        kin = float(pin.computeKineticEnergy(self.model, self.data, st.q, st.dq))
        pot = float(pin.computePotentialEnergy(self.model, self.data, st.q))
        motor = float(np.sum(0.5 * self._cB * st.dtheta ** 2))
        side = float(np.sum(self.stiffness.stiffness_kinetic_energy(st.s, st.ds)))
        elastic = float(np.sum(self.stiffness.elastic_potential(st.q, st.theta, st.s)))
        return kin + pot + motor + side + elastic

    # ------------------------------------------------------------------ equilibrium
    def equilibrium_state(self, q: np.ndarray, k: np.ndarray) -> np.ndarray:
        """The static equilibrium at link position q with joint stiffness k.

        The link equation with q̇ = q̈ = 0 needs φ = −g(q); the stiffness model's
        :meth:`~vsc.stiffness.base.StiffnessModel.solve_slots` gives the θ and s that
        produce it with σ = k (linear springs: θ = q + K⁻¹ g(q), s = k). All rates are
        zero; :meth:`input_for_equilibrium` gives the input that holds it.

        Args:
            q: Link positions in [rad], shape ``(n,)``.
            k: Joint stiffness in [N m/rad], shape ``(n,)`` or a scalar.

        Returns:
            The state x, shape ``(6n,)``.

        Raises:
            ShapeError: If q or k has the wrong shape.
            NonFiniteError: If q or k is not finite.
            StiffnessRangeError: If the model cannot produce (−g(q), k).
        """
        q = as_vector("q", q, self.n)
        k = as_vector("k", k, self.n)
        phi = -self.gravity(q)
        theta, s = self.stiffness.solve_slots(q, phi, k)
        zero = np.zeros(self.n)
        return self.join(q, zero, theta, zero, s, zero)

    # ------------------------------------------------------------------ checks
    def stiffness_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The valid σ ``(low, high)`` in [N m/rad]: the model's range within the params'."""
        return self._low.copy(), self._high.copy()

    def check_state(self, x: np.ndarray, time: float | None = None) -> None:
        """Raise if a state is not finite, not physical or its stiffness leaves the range.

        A state is not physical when a joint spring is deflected by more than
        :data:`MAX_DEFLECTION` (half a turn); the arm then starts far outside any range
        a device can reach, which no step or gain can fix.

        Args:
            x: State, shape ``(6n,)``.
            time: Time in [s], reported in the error.

        Raises:
            ShapeError: If x has the wrong shape.
            NonFiniteError: If x has NaN or infinite entries.
            DeflectionRangeError: If some |q − θ| exceeds :data:`MAX_DEFLECTION`.
            StiffnessRangeError: If some σ ≤ 0 or σ is outside :meth:`stiffness_bounds`.
        """
        arr = as_float_array("x", x)
        if arr.shape != (6 * self.n,):
            raise ShapeError("x", arr.shape, (6 * self.n,))
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            name = "x" if time is None else f"x at t = {time:.6g} s"
            raise NonFiniteError(name, bad)
        st = self.split(arr)
        rigid = self.rigid
        if rigid.any():
            frozen = rigid & ((st.theta != 0.0) | (st.dtheta != 0.0) | (st.s != 0.0)
                              | (st.ds != 0.0))
            if frozen.any():
                i = int(np.flatnonzero(frozen)[0])
                raise ParameterError(
                    "x" if time is None else f"x at t = {time:.6g} s",
                    f"joint {self.joint_names[i]!r}: θ, θ̇, s, ṡ = "
                    f"{[float(st.theta[i]), float(st.dtheta[i]), float(st.s[i]), float(st.ds[i])]}",
                    "0 in the θ, θ̇, s, ṡ slots of a rigid joint (it has no motor position "
                    "apart from q and no stiffness state)")
        deflection = np.where(rigid, 0.0, st.q - st.theta)
        beyond = np.flatnonzero(np.abs(deflection) > MAX_DEFLECTION)
        if beyond.size:
            i = int(beyond[0])
            raise DeflectionRangeError(self.joint_names[i], deflection[i], MAX_DEFLECTION,
                                       time=time)
        sigma = self.stiffness.joint_stiffness(st.q, st.theta, st.s)
        low, high = self.stiffness_bounds()
        out = (~(sigma > 0.0) | (sigma < low) | (sigma > high)) & ~rigid
        if np.any(out):
            i = int(np.flatnonzero(out)[0])
            raise StiffnessRangeError(self.joint_names[i], sigma[i], low[i], high[i],
                                      time=time)

    def describe(self) -> dict[str, Any]:
        """A JSON-able description for results' meta (see :func:`describe_model`)."""
        return describe_model(self)

    def __repr__(self) -> str:
        name = getattr(self.arm, "name", self.model.name)
        return f"VariableStiffnessArm({name!r}, n={self.n}, {self.stiffness!r})"



# ---------------------------------------------------------------------------------------
# Model error: a plant whose parameters differ from the controller's model
# ---------------------------------------------------------------------------------------

#: The keyword arguments of :func:`perturbed_plant` (and keys of a scenario's ``[plant]``).
PERTURBATION_KEYS: tuple[str, ...] = (
    "link_mass", "link_inertia", "motor_inertia", "motor_damping", "link_damping",
    "payload", "payload_position", "com_shift", "stiffness")


def _factors(name: str, value: Any, n: int, positive: bool) -> np.ndarray:
    """A scale factor: a number for every joint/link or one per joint/link, ``(n,)``."""
    if isinstance(value, bool):
        raise ParameterError(name, value, f"a number or a list of {n} numbers")
    try:
        arr = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        raise ParameterError(name, value, f"a number or a list of {n} numbers") from None
    if arr.ndim != 1 or arr.size not in (1, n):
        raise ParameterError(name, value, f"a number or a list of {n} numbers (one per "
                             "joint, in q order)")
    ok = np.isfinite(arr) & ((arr > 0) if positive else (arr >= 0))
    if not np.all(ok):
        raise ParameterError(name, value, "finite scale factors " + ("> 0" if positive
                                                                      else ">= 0"))
    return np.array(np.broadcast_to(arr, (n,)), dtype=float)


def _offsets(name: str, value: Any, n: int) -> np.ndarray:
    """A displacement [m]: 0, a 3-vector for every link or one 3-vector per link, ``(n, 3)``."""
    if isinstance(value, bool):
        raise ParameterError(name, value, f"0, a 3-vector [m] or {n} 3-vectors")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(name, value, f"0, a 3-vector [m] or {n} 3-vectors") from None
    if arr.ndim == 0 and arr == 0.0:
        arr = np.zeros(3)
    if arr.shape not in ((3,), (n, 3)) or not np.all(np.isfinite(arr)):
        raise ParameterError(name, value, f"0, a finite 3-vector [m] (every link) or {n} "
                             "3-vectors (one per link, in q order), in each joint's frame")
    return np.array(np.broadcast_to(arr, (n, 3)), dtype=float)


def perturbed_plant(plant: VariableStiffnessArm, link_mass: Any = 1.0,
                    link_inertia: Any = 1.0, motor_inertia: Any = 1.0,
                    motor_damping: Any = 1.0, link_damping: Any = 1.0, payload: float = 0.0,
                    payload_position: Any = None,
                    com_shift: Any = 0.0, stiffness: Any = 1.0) -> VariableStiffnessArm:
    """A copy of ``plant`` whose physical parameters differ from the nominal model.

    Use it as the simulated plant while the controller keeps the nominal model
    (``simulate(perturbed_plant(plant, motor_inertia=0.9), controller_built_on_plant,
    ...)``): a measure of model error. The nominal plant is not changed.

    The link of joint i (Pinocchio body i + 1) with mass m, centre of mass c (in the
    joint's frame) and rotational inertia I_c about c becomes
    ``m' = λ_m m``, ``c' = c + Δc``, ``I_c' = λ_m λ_I I_c``: ``link_mass`` scales the
    whole spatial inertia (as a change of density would: "masses and inertias × 0.9" is
    ``link_mass=0.9``), ``link_inertia`` scales the rotational part once more (a mass
    redistributed about the same centre). A payload is a point mass added to the last
    link. The motor inertia B, motor damping D_m and link damping D_l of
    :class:`VsaParameters` are scaled (and those of an antagonistic stiffness model,
    which carries B and D_m itself); the stiffness model's other constants are kept.

    ``stiffness`` scales the device's stiffness map (models springs whose stiffness
    constant differs from the data sheet while the stiffness mechanism is as modelled):
    with factor c_i the true elastic torque is c φ(δ, s) and the true joint stiffness
    c σ(δ, s), i.e. f(s) (and f′, f″) is scaled by c while g and the stiffness-side
    dynamics β, γ (the preload reaction, the antagonistic load h) are unchanged
    (:meth:`vsc.stiffness.StiffnessModel.with_map_scale`). The device's valid stiffness
    range scales with it: the model's range and the parameters' ``stiffness_min``,
    ``stiffness_max``, ``stiffness_nominal`` are multiplied by c. The controller keeps its
    nominal model.

    Args:
        plant: The nominal plant.
        link_mass: λ_m, scale of each link's mass and inertia: a number (every link) or
            n numbers (one per joint, q order), > 0.
        link_inertia: λ_I, further scale of each link's rotational inertia about its
            centre of mass, > 0 (number or n numbers).
        motor_inertia: Scale of B, > 0 (number or n numbers).
        motor_damping: Scale of D_m, >= 0 (number or n numbers).
        link_damping: Scale of D_l, >= 0 (number or n numbers).
        payload: Mass added to the last link in [kg], >= 0.
        payload_position: Where the payload sits, a 3-vector in [m] in the last joint's
            frame (default: the last link's centre of mass, after ``com_shift``).
        com_shift: Δc in [m]: 0, a 3-vector (every link) or n 3-vectors (one per link),
            in each joint's frame.
        stiffness: c, scale of the stiffness map f(s): a number (every joint) or n
            numbers (one per joint, q order), finite and > 0.

    Returns:
        A new :class:`VariableStiffnessArm` (its own ``pin.Model`` copy, arm, parameters
        and stiffness model) with ``perturbation`` holding the factors given.

    Raises:
        ParameterError: If ``plant`` is not a :class:`VariableStiffnessArm` or a value is
            not a valid factor, mass or displacement (the message names it and the
            valid values).
    """
    if not isinstance(plant, VariableStiffnessArm):
        raise ParameterError("plant", plant, "a vsc.model.VariableStiffnessArm")
    n = plant.n
    mass_f = _factors("link_mass", link_mass, n, positive=True)
    inertia_f = _factors("link_inertia", link_inertia, n, positive=True)
    motor_f = _factors("motor_inertia", motor_inertia, n, positive=True)
    damping_f = _factors("motor_damping", motor_damping, n, positive=False)
    link_damping_f = _factors("link_damping", link_damping, n, positive=False)
    stiffness_f = _factors("stiffness", stiffness, n, positive=True)
    if isinstance(payload, bool) or not isinstance(payload, (int, float, np.floating,
                                                             np.integer)):
        raise ParameterError("payload", payload, "a number >= 0 [kg]")
    payload = float(payload)
    if not (np.isfinite(payload) and payload >= 0.0):
        raise ParameterError("payload", payload, "a finite number >= 0 [kg]")
    shift = _offsets("com_shift", com_shift, n)
    position = None
    if payload_position is not None:
        position = _offsets("payload_position", payload_position, 1)[0]

    model = plant.arm.model.copy()  # the arm's own (a rigid joint's armature is the plant's)
    for i in range(n):
        body = model.inertias[i + 1]
        lever = np.array(body.lever, dtype=float) + shift[i]
        rotational = np.array(body.inertia, dtype=float) * (mass_f[i] * inertia_f[i])
        model.inertias[i + 1] = pin.Inertia(float(body.mass) * mass_f[i], lever, rotational)
    if payload > 0.0:
        last = model.inertias[n]
        where = np.array(last.lever, dtype=float) if position is None else position
        model.inertias[n] = last + pin.Inertia(payload, where, np.zeros((3, 3)))

    arm = plant.arm
    if dataclasses.is_dataclass(arm):
        arm = dataclasses.replace(arm, model=model)
    else:
        import copy

        arm = copy.copy(arm)
        object.__setattr__(arm, "model", model)
    params = plant.params
    params = dataclasses.replace(
        params, motor_inertia=params.motor_inertia * motor_f,
        motor_damping=params.motor_damping * damping_f,
        link_damping=params.link_damping * link_damping_f)
    # a model with actuator constants of its own (an antagonistic joint's B, D_m) scales them
    model_stiffness = plant.stiffness.with_actuator_scale(motor_f, damping_f)
    if np.any(stiffness_f != 1.0):
        model_stiffness = model_stiffness.with_map_scale(stiffness_f)
        params = dataclasses.replace(
            params, stiffness_min=params.stiffness_min * stiffness_f,
            stiffness_max=params.stiffness_max * stiffness_f,
            stiffness_nominal=params.stiffness_nominal * stiffness_f)
    out = VariableStiffnessArm(arm, model_stiffness, params)
    out.perturbation = {
        "link_mass": mass_f.tolist(), "link_inertia": inertia_f.tolist(),
        "motor_inertia": motor_f.tolist(), "motor_damping": damping_f.tolist(),
        "link_damping": link_damping_f.tolist(), "payload": payload,
        "payload_position": None if position is None else position.tolist(),
        "com_shift": shift.tolist(), "stiffness": stiffness_f.tolist()}
    return out


def describe_model(plant: Any) -> dict[str, Any]:
    """A JSON-able description of a plant's model for results' meta.

    Args:
        plant: A :class:`VariableStiffnessArm` (other objects: what they have of it).

    Returns:
        ``{"n", "joint_names", "perturbation", "stiffness", "joint_stiffness_kinds",
        "params", "link_mass", "link_com", "link_inertia"}``: the :func:`perturbed_plant`
        factors (None for a nominal plant), the stiffness model's parameters (with
        ``"map_scale"``, one per joint, when its stiffness map is scaled), each joint's
        "variable" / "elastic" kind (``StiffnessModel.joint_stiffness_kinds``), the VSA
        parameters, and per
        link the mass [kg], centre of mass [m] (joint frame) and rotational inertia about
        it [kg m²] (3×3).
    """
    n = int(plant.n)
    out: dict[str, Any] = {
        "n": n,
        "joint_names": list(getattr(plant, "joint_names", ()) or ()),
        "perturbation": getattr(plant, "perturbation", None),
    }
    stiffness = getattr(plant, "stiffness", None)
    parameters = getattr(stiffness, "parameters", None)
    out["stiffness"] = parameters() if callable(parameters) else None
    scale = getattr(stiffness, "map_scale", None)
    if out["stiffness"] is not None and scale is not None and np.any(scale != 1.0):
        out["stiffness"]["map_scale"] = np.broadcast_to(scale, (n,)).tolist()
    kinds = getattr(stiffness, "joint_stiffness_kinds", None)
    out["joint_stiffness_kinds"] = list(kinds(n)) if callable(kinds) else None
    params = getattr(plant, "params", None)
    out["params"] = params.to_dict() if hasattr(params, "to_dict") else None
    model = getattr(plant, "model", None)
    if isinstance(model, pin.Model) and model.njoints == n + 1:
        bodies = [model.inertias[i + 1] for i in range(n)]
        out["link_mass"] = [float(b.mass) for b in bodies]
        out["link_com"] = [np.asarray(b.lever, dtype=float).tolist() for b in bodies]
        out["link_inertia"] = [np.asarray(b.inertia, dtype=float).tolist() for b in bodies]
    return out


def _stiffness_signature(stiffness: Any) -> tuple[str, ...]:
    """What must agree between two stiffness models for one law to drive the other."""
    out = (type(stiffness).__name__, str(getattr(stiffness, "kind", "")))
    for joints, model in getattr(stiffness, "groups", ()):  # a mixed arm: joint by joint
        out += (f"{joints.tolist()}:" + "/".join(s for s in _stiffness_signature(model) if s),)
    transmission = getattr(stiffness, "transmission", None)
    if transmission is not None:
        out += (type(transmission).__name__,)
    return out


def check_compatible_models(plant: Any, model: Any) -> None:
    """Check that a controller's model describes the simulated plant's structure.

    The numbers may differ (model error, :func:`perturbed_plant`); the structure may not:
    the same number of joints, the same joint names in the same order and the same
    stiffness model class, kind and transmission.

    Args:
        plant: The simulated plant.
        model: The controller's model (``controller.plant``).

    Raises:
        ParameterError: If they differ (the message names both).
    """
    if model is plant:
        return
    problems = []
    n_p, n_m = int(plant.n), int(getattr(model, "n", -1))
    if n_p != n_m:
        problems.append(f"{n_m} joints vs the plant's {n_p}")
    names_p = tuple(getattr(plant, "joint_names", ()) or ())
    names_m = tuple(getattr(model, "joint_names", ()) or ())
    if n_p == n_m and names_p and names_m and names_p != names_m:
        problems.append(f"joints {list(names_m)} vs the plant's {list(names_p)}")
    sig_p = _stiffness_signature(getattr(plant, "stiffness", None))
    sig_m = _stiffness_signature(getattr(model, "stiffness", None))
    if sig_p != sig_m:
        problems.append(f"stiffness model {'/'.join(s for s in sig_m if s)} vs the plant's "
                        f"{'/'.join(s for s in sig_p if s)}")
    if problems:
        raise ParameterError(
            "controller.plant", repr(model),
            f"a model of the simulated plant {plant!r} (same joints in the same order and "
            f"the same stiffness model; only the numbers may differ): it has "
            + "; ".join(problems))
