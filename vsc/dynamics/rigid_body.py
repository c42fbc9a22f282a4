"""The rigid arm's inverse dynamics and its exact time derivatives: the public entry points.

The link equation of the paper, eq. (1), is ``M(q) q'' + N(q, q') + K (q - theta) = 0``.
Its rigid part ``tau(t) = M(q) q'' + N(q, q')`` (Pinocchio's ``rnea``: rigid bodies,
gravity and armature, no friction) and the two time derivatives that eqs. (10)-(11)
and (26)-(29) need,

- ``dtau  = M q''' + dM q'' + dN``,
- ``ddtau = M q'''' + 2 dM q''' + ddM q'' + ddN``,

are computed exactly (no finite differences) by :func:`time_derivatives`.

Two implementations of the same quantities exist, on purpose:

- the compiled kernel (:mod:`vsc.dynamics.compiled`, numba; about 20 µs per call on
  Panda), what :func:`dynamics_for` and :func:`time_derivatives` use by default;
- :class:`RigidBodyDynamics`, the independent numpy **reference** (the test oracle:
  world-frame spatial algebra in :mod:`vsc.dynamics._reference`, Pinocchio's ``crba`` and
  ``rnea`` for ``M`` and ``N``; about 400 µs per call), asked for with
  ``backend="reference"``. The tests hold the compiled kernel to it (1e-12) and both to
  Pinocchio.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from vsc._validation import as_vector
from vsc.dynamics._constants import KernelConstants, extract_constants
from vsc.dynamics._types import TimeDerivatives
from vsc.dynamics._types import model_of as _model_of
from vsc.exceptions import ModelTypeError, ParameterError

if TYPE_CHECKING:
    from vsc.dynamics.compiled import CompiledDynamics

__all__ = ["BACKENDS", "RigidBodyDynamics", "TimeDerivatives", "dynamics_for",
           "time_derivatives"]

BACKENDS: tuple[str, ...] = ("compiled", "reference")
"""The values of ``backend`` in :func:`dynamics_for` and :func:`time_derivatives`."""


class RigidBodyDynamics:
    """The numpy reference (test oracle): inverse dynamics of the arm with exact derivatives.

    Independent of the compiled kernel (:class:`vsc.dynamics.compiled.CompiledDynamics`, the
    fast path that :func:`dynamics_for` returns by default), which the tests hold to it.
    Fixed-base arms of one-dof joints.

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
        self._constants = extract_constants(model)
        self.model = model
        self.data = model.createData()
        self.n = int(model.nv)
        self._zeros = np.zeros(self.n)

    def _current_constants(self) -> KernelConstants:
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
        # The oracle's module is imported on first use only: no production path needs it
        # (tests/test_imports.py checks that a simulation never loads it).
        from vsc.dynamics import _reference

        n = self.n
        tau, dtau, ddtau = _reference.kernel(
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


def dynamics_for(arm_or_model: Any,
                 backend: str = "compiled") -> CompiledDynamics | RigidBodyDynamics:
    """The cached dynamics of a model or of an arm: the compiled kernel, or the reference.

    Args:
        arm_or_model: A ``pin.Model``, or an object whose ``.model`` is one
            (``vsc.arm.Arm``, ``VariableStiffnessArm.arm``, ...).
        backend: ``"compiled"`` (default): a
            :class:`vsc.dynamics.compiled.CompiledDynamics` (numba; the first use in a
            fresh install compiles, later processes load the cache); ``"reference"``: the
            numpy :class:`RigidBodyDynamics` (the test oracle, ~20x slower). Both have the
            same methods, checks and errors and agree to ~1e-12.

    Returns:
        The same instance for the same model object and backend (the last 32 models are
        kept).

    Raises:
        ParameterError: If ``backend`` is not one of :data:`BACKENDS` (a ``ValueError``).
        ModelTypeError: If neither ``arm_or_model`` nor its ``.model`` is a ``pin.Model``.
        UnsupportedJointError: If the model has a joint that is not one-dof
            revolute or prismatic.
    """
    if backend == "compiled":
        # imported here: numba costs ~0.5 s at start-up, and vsc.dynamics does not need it
        from vsc.dynamics.compiled import compiled_dynamics_for

        return compiled_dynamics_for(arm_or_model)
    if backend != "reference":
        raise ParameterError("backend", backend, " or ".join(repr(b) for b in BACKENDS))
    model = _model_of(arm_or_model)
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


def time_derivatives(arm_or_model: Any, q: Any, dq: Any, ddq: Any, d3q: Any, d4q: Any,
                     backend: str = "compiled") -> TimeDerivatives:
    """Torque ``tau = rnea(q, q', q'')`` along a motion and its first two time derivatives.

    Module-level shortcut for ``dynamics_for(arm_or_model, backend).time_derivatives(...)``:
    the compiled kernel by default, the numpy reference with ``backend="reference"``.

    Args:
        arm_or_model: A ``pin.Model`` or an object whose ``.model`` is one.
        q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).
        dq: Velocities ``(n,)`` in [rad/s].
        ddq: Accelerations ``(n,)`` in [rad/s²].
        d3q: Jerks ``(n,)`` in [rad/s³].
        d4q: Snaps ``(n,)`` in [rad/s⁴].
        backend: ``"compiled"`` (default) or ``"reference"`` (see :func:`dynamics_for`).

    Returns:
        ``TimeDerivatives(tau, dtau, ddtau)``, eqs. (1), (10) and (11) of the paper
        (rigid part, exact up to rounding).

    Raises:
        ParameterError: If ``backend`` is not one of :data:`BACKENDS`.
        ModelTypeError: If no ``pin.Model`` is given.
        UnsupportedJointError: If the model has an unsupported joint.
        ShapeError: If an argument is not of shape ``(n,)`` (or a scalar).
        NonFiniteError: If an argument has NaN or infinite entries.
    """
    return dynamics_for(arm_or_model, backend).time_derivatives(q, dq, ddq, d3q, d4q)
