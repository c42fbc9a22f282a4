"""The rigid arm's inverse dynamics and its exact time derivatives.

The link equation of the paper, eq. (1), is ``M(q) q'' + N(q, q') + K (q - theta) = 0``.
Its rigid part ``tau(t) = M(q) q'' + N(q, q')`` (Pinocchio's ``rnea``: rigid bodies,
gravity and armature, no friction) and the two time derivatives that eqs. (10)-(11)
and (26)-(29) need,

- ``dtau  = M q''' + dM q'' + dN``,
- ``ddtau = M q'''' + 2 dM q''' + ddM q'' + ddN``,

are computed exactly (no finite differences) by :func:`time_derivatives`.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from vsc._validation import as_vector
from vsc.dynamics import _kernel
from vsc.exceptions import ModelTypeError

__all__ = ["RigidBodyDynamics", "TimeDerivatives", "dynamics_for", "time_derivatives"]


class TimeDerivatives(NamedTuple):
    """Rigid-body joint torque along a motion and its first two time derivatives."""

    tau: np.ndarray
    """``M q'' + N`` ``(n,)`` in [N m] (prismatic joints: [N])."""
    dtau: np.ndarray
    """Its first time derivative ``(n,)`` in [N m/s]."""
    ddtau: np.ndarray
    """Its second time derivative ``(n,)`` in [N m/s²]."""


class RigidBodyDynamics:
    """Inverse dynamics of a fixed-base arm of one-dof joints, with exact time derivatives.

    Holds a ``pin.Data`` and the model constants read once at construction. The
    model must not be changed afterwards, except ``model.gravity`` and
    ``model.armature``, which are re-read on every call.

    Attributes:
        model: The Pinocchio model.
        data: Its data (scratch space; not thread-safe).
        n: Number of joints (``nq == nv == n``).

    Raises:
        ModelTypeError: If ``model`` is not a ``pin.Model``.
        UnsupportedJointError: If a joint is not one-dof revolute or prismatic
            (``RX``, ``RY``, ``RZ``, ``RevoluteUnaligned``, ``PX``, ``PY``, ``PZ``,
            ``PrismaticUnaligned``).
    """

    def __init__(self, model: pin.Model) -> None:
        if not isinstance(model, pin.Model):
            raise ModelTypeError(model)
        self._constants = _kernel.extract_constants(model)
        self.model = model
        self.data = model.createData()
        self.n = int(model.nv)
        self._zeros = np.zeros(self.n)

    def _current_constants(self) -> _kernel.KernelConstants:
        """The kernel constants, with gravity and armature as the model has them now."""
        c = self._constants
        gravity = self.model.gravity.vector
        armature = self.model.armature
        if (gravity != c.gravity).any() or (armature != c.armature).any():
            c = c._replace(gravity=np.array(gravity, dtype=float),
                           armature=np.array(armature, dtype=float).reshape(self.n))
            self._constants = c
        return c

    def time_derivatives(self, q: Any, dq: Any, ddq: Any, d3q: Any,
                         d4q: Any) -> TimeDerivatives:
        """Torque ``tau = rnea(q, q', q'')`` along a motion and its first two time derivatives.

        The motion is any smooth ``q(t)`` whose derivatives at the instant are the
        arguments. Controllers pass ``d4q = 0`` to get the drift ``ddtau - M q''''``
        of eqs. (26) and (29).

        Args:
            q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).
            dq: Velocities ``(n,)`` in [rad/s].
            ddq: Accelerations ``(n,)`` in [rad/s²].
            d3q: Jerks ``(n,)`` in [rad/s³].
            d4q: Snaps ``(n,)`` in [rad/s⁴].

        Returns:
            ``TimeDerivatives(tau, dtau, ddtau)``: ``tau = M q'' + N`` (eq. (1) without
            the elastic term), ``dtau = M q''' + dM q'' + dN`` (eq. (10)) and
            ``ddtau = M q'''' + 2 dM q''' + ddM q'' + ddN`` (eq. (11)), exact up to rounding.

        Raises:
            ShapeError: If an argument is not of shape ``(n,)`` (or a scalar).
            NonFiniteError: If an argument has NaN or infinite entries.
        """
        n = self.n
        tau, dtau, ddtau = _kernel.kernel(
            self._current_constants(),
            as_vector("q", q, n), as_vector("dq", dq, n), as_vector("ddq", ddq, n),
            as_vector("d3q", d3q, n), as_vector("d4q", d4q, n),
        )
        return TimeDerivatives(tau, dtau, ddtau)

    def mass_matrix(self, q: Any) -> np.ndarray:
        """Joint-space inertia matrix ``M(q)`` of eq. (1), full and symmetric.

        Args:
            q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).

        Returns:
            ``M`` ``(n, n)`` in [kg m²] (including ``model.armature`` on the diagonal).

        Raises:
            ShapeError: If ``q`` is not of shape ``(n,)``.
            NonFiniteError: If ``q`` has NaN or infinite entries.
        """
        M = np.array(pin.crba(self.model, self.data, as_vector("q", q, self.n)), copy=True)
        upper = np.triu(M)
        return upper + np.triu(upper, 1).T

    def bias(self, q: Any, dq: Any) -> np.ndarray:
        """Centrifugal, Coriolis and gravity torques ``N(q, q')`` of eq. (1).

        Args:
            q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).
            dq: Velocities ``(n,)`` in [rad/s].

        Returns:
            ``N = rnea(q, q', 0)`` ``(n,)`` in [N m].

        Raises:
            ShapeError: If an argument is not of shape ``(n,)``.
            NonFiniteError: If an argument has NaN or infinite entries.
        """
        n = self.n
        return np.array(pin.rnea(self.model, self.data, as_vector("q", q, n),
                                 as_vector("dq", dq, n), self._zeros), copy=True)

    def gravity(self, q: Any) -> np.ndarray:
        """Gravity torques ``g(q) = rnea(q, 0, 0)``, the static part of ``N`` in eq. (1).

        Args:
            q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).

        Returns:
            ``g`` ``(n,)`` in [N m].

        Raises:
            ShapeError: If ``q`` is not of shape ``(n,)``.
            NonFiniteError: If ``q`` has NaN or infinite entries.
        """
        return np.array(pin.computeGeneralizedGravity(self.model, self.data,
                                                      as_vector("q", q, self.n)), copy=True)

    def __repr__(self) -> str:
        return f"RigidBodyDynamics({self.model.name!r}, n={self.n})"


#: Most recently used RigidBodyDynamics per model (keyed by ``id``; the entry keeps
#: its model alive, so an ``id`` cannot be reused while it is cached).
_CACHE: OrderedDict[int, RigidBodyDynamics] = OrderedDict()
_CACHE_SIZE = 32


def dynamics_for(arm_or_model: Any) -> RigidBodyDynamics:
    """The cached :class:`RigidBodyDynamics` of a model or of an arm.

    Args:
        arm_or_model: A ``pin.Model``, or an object whose ``.model`` is one
            (``vsc.arm.Arm``, ``VariableStiffnessArm.arm``, ...).

    Returns:
        The same instance for the same model object (the last 32 models are kept).

    Raises:
        ModelTypeError: If neither ``arm_or_model`` nor its ``.model`` is a ``pin.Model``.
        UnsupportedJointError: If the model has a joint that is not one-dof
            revolute or prismatic.
    """
    model = arm_or_model if isinstance(arm_or_model, pin.Model) else getattr(
        arm_or_model, "model", None)
    if not isinstance(model, pin.Model):
        raise ModelTypeError(arm_or_model)
    key = id(model)
    dynamics = _CACHE.get(key)
    if dynamics is not None and dynamics.model is model:
        _CACHE.move_to_end(key)
        return dynamics
    dynamics = RigidBodyDynamics(model)
    _CACHE[key] = dynamics
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return dynamics


def time_derivatives(arm_or_model: Any, q: Any, dq: Any, ddq: Any, d3q: Any,
                     d4q: Any) -> TimeDerivatives:
    """Torque ``tau = rnea(q, q', q'')`` along a motion and its first two time derivatives.

    Module-level shortcut for ``dynamics_for(arm_or_model).time_derivatives(...)``.

    Args:
        arm_or_model: A ``pin.Model`` or an object whose ``.model`` is one.
        q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).
        dq: Velocities ``(n,)`` in [rad/s].
        ddq: Accelerations ``(n,)`` in [rad/s²].
        d3q: Jerks ``(n,)`` in [rad/s³].
        d4q: Snaps ``(n,)`` in [rad/s⁴].

    Returns:
        ``TimeDerivatives(tau, dtau, ddtau)``, eqs. (1), (10) and (11) of the paper
        (rigid part, exact up to rounding).

    Raises:
        ModelTypeError: If no ``pin.Model`` is given.
        UnsupportedJointError: If the model has an unsupported joint.
        ShapeError: If an argument is not of shape ``(n,)`` (or a scalar).
        NonFiniteError: If an argument has NaN or infinite entries.
    """
    return dynamics_for(arm_or_model).time_derivatives(q, dq, ddq, d3q, d4q)
