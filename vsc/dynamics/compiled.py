"""The compiled (numba) rigid-body kernel: tau, dtau, ddtau, M, N and q'' with no Python per call.

The public face of the fast path. :func:`compiled_model` reads the constants of a Pinocchio
model once (parents, joint placements, joint axes, body inertias, gravity, armature) into a
:class:`CompiledModel`, a NamedTuple of plain arrays that numba functions take as their
first argument. The ``nb_*`` functions are ``@njit(cache=True)`` (fastmath off), never call
Pinocchio, and are re-exported here from the private modules that hold them:

- :func:`nb_time_derivatives` (:mod:`vsc.dynamics._series`, the series Newton-Euler pass,
  whose docstring gives the method) -- ``(tau, dtau, ddtau)`` of
  ``tau(t) = rnea(q(t), q'(t), q''(t))`` (eqs. (1), (10), (11) of the paper; rigid bodies,
  gravity, armature, no friction);
- :func:`nb_mass_matrix` (``pin.crba``, full symmetric), :func:`nb_bias` (``rnea(q, q', 0)``),
  :func:`nb_mass_and_bias` (both in one pass), :func:`nb_gravity`,
  :func:`nb_forward_dynamics` (``pin.aba`` as a Cholesky solve of ``M q'' = tau - N``) and
  :func:`nb_fl_rigid_terms`, the whole rigid-body part of one feedback-linearization step
  (q'', q''' and the drift ``ddtau - M q''''`` of eqs. (26)-(29)) as
  :class:`vsc.control.linearization.Linearizer` computes it (:mod:`vsc.dynamics._composite`).

The spatial algebra they share is :mod:`vsc.dynamics._spatial`; every array layout (the
constants tuple, the packed constants, the workspaces) is :mod:`vsc.dynamics._layout`.
:class:`CompiledDynamics` wraps the kernels (through :mod:`vsc.dynamics._checked`) with the
methods of the numpy reference :class:`vsc.dynamics.RigidBodyDynamics`; it is what
:func:`vsc.dynamics.dynamics_for` returns by default.

Numba caches the machine code where :mod:`vsc._numba_cache` says (a user cache
directory keyed on the content of vsc's sources). The first call
of each entry point compiles (tens of seconds on a small machine, all of them about a
minute; ``scripts/bench.py`` notes), later processes load the cache (~0.5 s).
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from vsc import _numba_cache  # noqa: F401 - vsc's numba cache locator, before any @njit
from vsc._validation import as_vector
from vsc.dynamics._checked import (
    _checked_forward_dynamics,
    _checked_mass_and_bias,
    _checked_time_derivatives,
)
from vsc.dynamics._composite import (
    nb_bias,
    nb_fl_rigid_terms,
    nb_fl_rigid_terms_mixed,
    nb_forward_dynamics,
    nb_gravity,
    nb_mass_and_bias,
    nb_mass_matrix,
)
from vsc.dynamics._constants import KernelConstants, extract_constants
from vsc.dynamics._layout import pack as _pack
from vsc.dynamics._series import nb_time_derivatives
from vsc.dynamics._types import TimeDerivatives
from vsc.dynamics._types import model_of as _model_of
from vsc.exceptions import ModelTypeError, NotPositiveDefiniteError

__all__ = [
    "CompiledDynamics",
    "CompiledModel",
    "compiled_dynamics_for",
    "compiled_model",
    "kernel",
    "nb_bias",
    "nb_fl_rigid_terms",
    "nb_fl_rigid_terms_mixed",
    "nb_forward_dynamics",
    "nb_gravity",
    "nb_mass_and_bias",
    "nb_mass_matrix",
    "nb_time_derivatives",
]




class CompiledModel(NamedTuple):
    """Model constants for the ``nb_*`` functions (n joints = n bodies, numba-passable).

    Body ``i`` here is Pinocchio joint ``i + 1``; parents precede children.
    """

    parent: np.ndarray
    """Parent body index ``(n,)`` int64, -1 for the fixed base."""
    revolute: np.ndarray
    """1 for revolute joints, 0 for prismatic ones ``(n,)`` int64."""
    axis: np.ndarray
    """Unit joint axis ``u`` in the joint frame ``(n, 3)``."""
    rotation: np.ndarray
    """Rotation of the joint placement (joint frame at q = 0 in the parent frame) ``(n, 3, 3)``."""
    translation: np.ndarray
    """Origin of the joint frame at q = 0 in the parent frame ``(n, 3)`` in [m]."""
    inertia: np.ndarray
    """Body spatial inertia in the joint frame about its origin ``(n, 6, 6)``
    [kg, kg m, kg m²] (Pinocchio's ``Inertia.matrix()``, ``[linear; angular]``)."""
    gravity: np.ndarray
    """``model.gravity`` as a spatial acceleration ``[linear; angular]`` ``(6,)`` in [m/s²]."""
    armature: np.ndarray
    """``model.armature`` ``(n,)`` in [kg m²] (prismatic: [kg])."""


def _extract(model: pin.Model) -> CompiledModel:
    """Read a fixed-base model's constants (the joints checked as the numpy kernel does)."""
    c = extract_constants(model)  # validates the joint kinds and numbering
    n = int(model.nv)
    rotation = np.ascontiguousarray(c.placement[:, :3, :3])
    translation = np.ascontiguousarray(c.placement[:, :3, 3])
    return CompiledModel(
        parent=np.ascontiguousarray(c.parent, dtype=np.int64),
        revolute=np.ascontiguousarray(c.revolute.astype(np.int64)),
        axis=np.ascontiguousarray(c.axis, dtype=np.float64),
        rotation=rotation,
        translation=translation,
        inertia=np.ascontiguousarray(c.spatial_inertia, dtype=np.float64),
        gravity=np.ascontiguousarray(c.gravity, dtype=np.float64),
        armature=np.ascontiguousarray(c.armature, dtype=np.float64).reshape(n),
    )


#: Most recently used CompiledModel per model (keyed by ``id``; the entry keeps its model
#: alive, so an ``id`` cannot be reused while cached).
_CACHE: OrderedDict[int, tuple[pin.Model, CompiledModel]] = OrderedDict()
_CACHE_SIZE = 32


def compiled_model(model: pin.Model) -> CompiledModel:
    """The constants of a Pinocchio model for the ``nb_*`` functions, cached per model.

    ``model.gravity`` and ``model.armature`` are compared on every call and the cached
    constants refreshed if they changed; any other change to a model after its first use
    is not seen (build a new model).

    Args:
        model: A fixed-base model whose joints are all one-dof revolute or prismatic
            (``vsc.dynamics.SUPPORTED_JOINT_KINDS``).

    Returns:
        The :class:`CompiledModel` (the same object while the model is unchanged).

    Raises:
        ModelTypeError: If ``model`` is not a ``pin.Model``.
        UnsupportedJointError: If a joint is of another kind (free flyer, spherical, ...).
    """
    if not isinstance(model, pin.Model):
        raise ModelTypeError(model)
    key = id(model)
    entry = _CACHE.get(key)
    if entry is not None and entry[0] is model:
        _CACHE.move_to_end(key)
        cm = entry[1]
        gravity = model.gravity.vector
        armature = model.armature
        if (gravity != cm.gravity).any() or (armature != cm.armature).any():
            cm = cm._replace(gravity=np.array(gravity, dtype=np.float64),
                             armature=np.array(armature, dtype=np.float64).reshape(model.nv))
            _CACHE[key] = (model, cm)
        return cm
    cm = _extract(model)
    _CACHE[key] = (model, cm)
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return cm


_F64 = np.dtype(np.float64)
_NEW_TUPLE = tuple.__new__
_STRIDES = (8,)


def _vector(name: str, value: Any, n: int) -> np.ndarray:
    """``value`` itself if it is a C-contiguous float64 ``(n,)`` array, else ``as_vector``'s copy.

    Finiteness is checked by the compiled callers.
    """
    if (type(value) is np.ndarray and value.dtype is _F64 and value.shape == (n,)
            and value.strides == _STRIDES):
        return value
    return as_vector(name, value, n)


#: CompiledModel fields per KernelConstants object (the entry keeps it alive).
_FROM_CONSTANTS: OrderedDict[int, tuple[Any, tuple[np.ndarray, ...]]] = OrderedDict()


def kernel(c: KernelConstants, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray,
           d3q: np.ndarray, d4q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`vsc.dynamics._reference.kernel` on the compiled kernel (same signature and result).

    ``vsc.dynamics._reference.kernel = kernel`` swaps it into every ``RigidBodyDynamics``
    (the swap point of DESIGN.md). The constants are converted once per object.

    Args:
        c: The numpy kernel's constants (``extract_constants(model)``).
        q: Joint positions ``(n,)`` in [rad] or [m].
        dq: Velocities ``(n,)`` in [rad/s].
        ddq: Accelerations ``(n,)`` in [rad/s²].
        d3q: Jerks ``(n,)`` in [rad/s³].
        d4q: Snaps ``(n,)`` in [rad/s⁴].

    Returns:
        ``(tau, dtau, ddtau)``, each ``(n,)``, eqs. (1), (10), (11).
    """
    entry = _FROM_CONSTANTS.get(id(c))
    if entry is None or entry[0] is not c:
        cm = CompiledModel(
            parent=np.ascontiguousarray(c.parent, dtype=np.int64),
            revolute=np.ascontiguousarray(c.revolute.astype(np.int64)),
            axis=np.ascontiguousarray(c.axis, dtype=np.float64),
            rotation=np.ascontiguousarray(c.placement[:, :3, :3]),
            translation=np.ascontiguousarray(c.placement[:, :3, 3]),
            inertia=np.ascontiguousarray(c.spatial_inertia, dtype=np.float64),
            gravity=np.ascontiguousarray(c.gravity, dtype=np.float64),
            armature=np.ascontiguousarray(c.armature, dtype=np.float64),
        )
        entry = _FROM_CONSTANTS[id(c)] = (c, (*_pack(cm), cm.gravity, cm.armature))
        while len(_FROM_CONSTANTS) > _CACHE_SIZE:
            _FROM_CONSTANTS.popitem(last=False)
    out = _checked_time_derivatives(*entry[1], np.ascontiguousarray(q), np.ascontiguousarray(dq),
                                    np.ascontiguousarray(ddq), np.ascontiguousarray(d3q),
                                    np.ascontiguousarray(d4q))
    if out.shape[0] == 0:
        nan = np.full(q.shape[0], np.nan)
        return nan, nan.copy(), nan.copy()
    return out[0], out[1], out[2]


class CompiledDynamics:
    """Drop-in :class:`vsc.dynamics.RigidBodyDynamics` on the compiled kernel.

    Same methods, arguments, checks and return types; ``model.gravity`` and
    ``model.armature`` are re-read on every call. Plus :meth:`forward_dynamics`.

    Args:
        model: A fixed-base Pinocchio model of one-dof revolute/prismatic joints.

    Attributes:
        model: The Pinocchio model.
        constants: Its :class:`CompiledModel` at construction (gravity and armature are
            read from the model on every call).
        n: Number of joints.

    Raises:
        ModelTypeError: If ``model`` is not a ``pin.Model``.
        UnsupportedJointError: If a joint is not one-dof revolute or prismatic.
    """

    def __init__(self, model: pin.Model) -> None:
        self.constants = compiled_model(model)
        self.model = model
        self.n = int(model.nv)
        self._floats, self._ints = _pack(self.constants)
        self._shape = (self.n,)
        # A view of the model's own gravity (a fixed-size member: its address never
        # changes while self.model lives), so assignments to model.gravity show through.
        # model.armature is re-read per call: a resize could move its storage.
        self._gravity = model.gravity.vector

    def _call(self, function: Any, *args: Any) -> np.ndarray:
        """``function(packed constants, model.gravity, model.armature, *args)``."""
        return function(self._floats, self._ints, self._gravity, self.model.armature, *args)

    def _check(self, **arrays: np.ndarray) -> None:
        """Raise the reference path's error for the first non-finite argument."""
        for name, value in arrays.items():
            as_vector(name, value, self.n)

    def time_derivatives(self, q: Any, dq: Any, ddq: Any, d3q: Any,
                         d4q: Any) -> TimeDerivatives:
        """Torque ``tau = rnea(q, q', q'')`` along a motion and its first two time derivatives.

        Args:
            q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).
            dq: Velocities ``(n,)`` in [rad/s].
            ddq: Accelerations ``(n,)`` in [rad/s²].
            d3q: Jerks ``(n,)`` in [rad/s³].
            d4q: Snaps ``(n,)`` in [rad/s⁴].

        Returns:
            ``TimeDerivatives(tau, dtau, ddtau)`` of eqs. (1), (10), (11), exact up to rounding.

        Raises:
            ShapeError: If an argument is not of shape ``(n,)`` (or a scalar).
            NonFiniteError: If an argument has NaN or infinite entries.
        """
        shape = self._shape
        nd = np.ndarray
        if not (type(q) is nd and type(dq) is nd and type(ddq) is nd and type(d3q) is nd
                and type(d4q) is nd and q.shape == shape and dq.shape == shape
                and ddq.shape == shape and d3q.shape == shape and d4q.shape == shape
                and q.dtype is _F64 and dq.dtype is _F64 and ddq.dtype is _F64
                and d3q.dtype is _F64 and d4q.dtype is _F64 and q.strides == _STRIDES
                and dq.strides == _STRIDES and ddq.strides == _STRIDES
                and d3q.strides == _STRIDES and d4q.strides == _STRIDES):
            n = self.n
            q, dq, ddq = _vector("q", q, n), _vector("dq", dq, n), _vector("ddq", ddq, n)
            d3q, d4q = _vector("d3q", d3q, n), _vector("d4q", d4q, n)
        # gravity (a view of the model's fixed-size storage) and armature as they are now
        out = _checked_time_derivatives(self._floats, self._ints, self._gravity,
                                        self.model.armature, q, dq, ddq, d3q, d4q)
        if out.shape[0] == 0:
            self._check(q=q, dq=dq, ddq=ddq, d3q=d3q, d4q=d4q)
        return _NEW_TUPLE(TimeDerivatives, out)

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
        q = _vector("q", q, self.n)
        M = self._call(_checked_mass_and_bias, q, q, 0)
        if M.shape[0] == 0:
            self._check(q=q)
        return M

    def bias(self, q: Any, dq: Any) -> np.ndarray:
        """Centrifugal, Coriolis and gravity torques ``N(q, q') = rnea(q, q', 0)`` of eq. (1).

        Args:
            q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).
            dq: Velocities ``(n,)`` in [rad/s].

        Returns:
            ``N`` ``(n,)`` in [N m].

        Raises:
            ShapeError: If an argument is not of shape ``(n,)``.
            NonFiniteError: If an argument has NaN or infinite entries.
        """
        n = self.n
        q, dq = _vector("q", q, n), _vector("dq", dq, n)
        N = self._call(_checked_mass_and_bias, q, dq, 1)
        if N.shape[0] == 0:
            self._check(q=q, dq=dq)
        return N[0]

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
        q = _vector("q", q, self.n)
        g = self._call(_checked_mass_and_bias, q, q, 2)
        if g.shape[0] == 0:
            self._check(q=q)
        return g[0]

    def forward_dynamics(self, q: Any, dq: Any, tau: Any) -> np.ndarray:
        """Joint accelerations ``q'' = M^-1 (tau - N)`` of eq. (1) (``pin.aba``).

        Args:
            q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).
            dq: Velocities ``(n,)`` in [rad/s].
            tau: Joint torques ``(n,)`` in [N m].

        Returns:
            ``q''`` ``(n,)`` in [rad/s²].

        Raises:
            ShapeError: If an argument is not of shape ``(n,)``.
            NonFiniteError: If an argument has NaN or infinite entries.
            NotPositiveDefiniteError: If ``M(q)`` is not positive definite.
        """
        n = self.n
        q, dq, tau = _vector("q", q, n), _vector("dq", dq, n), _vector("tau", tau, n)
        out = self._call(_checked_forward_dynamics, q, dq, tau)
        if out.shape[0] == 0:
            self._check(q=q, dq=dq, tau=tau)
        if not np.isfinite(out).all():
            raise NotPositiveDefiniteError("mass matrix", q)
        return out[0]

    def __repr__(self) -> str:
        return f"CompiledDynamics({self.model.name!r}, n={self.n})"


#: Most recently used CompiledDynamics per model (keyed by ``id``, keeps its model alive).
_DYNAMICS: OrderedDict[int, CompiledDynamics] = OrderedDict()


def compiled_dynamics_for(arm_or_model: Any) -> CompiledDynamics:
    """The cached :class:`CompiledDynamics` of a model or of an arm (last 32 models).

    Args:
        arm_or_model: A ``pin.Model``, or an object whose ``.model`` is one.

    Returns:
        The same instance for the same model object.

    Raises:
        ModelTypeError: If neither ``arm_or_model`` nor its ``.model`` is a ``pin.Model``.
        UnsupportedJointError: If the model has an unsupported joint.
    """
    model = _model_of(arm_or_model)
    key = id(model)
    dynamics = _DYNAMICS.get(key)
    if dynamics is not None and dynamics.model is model:
        _DYNAMICS.move_to_end(key)
        return dynamics
    dynamics = _DYNAMICS[key] = CompiledDynamics(model)
    while len(_DYNAMICS) > _CACHE_SIZE:
        _DYNAMICS.popitem(last=False)
    return dynamics
