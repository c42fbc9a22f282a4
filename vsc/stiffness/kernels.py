"""Generic njit entry points to the per-joint stiffness kernels, dispatched by parameter type.

Every compiled stiffness model (see :mod:`vsc.stiffness.registry`) is a numba parameter
NamedTuple plus three per-joint njit kernels in the model's own file. The functions here
are what compiled code calls; numba picks the model's kernel at compile time from the
NamedTuple's class (``numba.extending.overload`` on ``p.instance_class``), so a loop is
compiled, cached and inlined for the one model it runs, with no kind codes:

- :func:`joint_fg` ``(p, i, s, delta) -> (f, f′, f″, g, g′, g″, g‴)`` (f parts times the
  map scale c);
- :func:`joint_beta_gamma` ``(p, i, delta, s, ds) -> (β, γ)`` of s̈ = β + γ u_k;
- :func:`joint_solve_slots` ``(p, i, phi, sigma) -> (status, delta, s, low)``;
- compile-time capability queries: :func:`has_stiffness_input` (False for constant
  stiffness: u_k does not act), :func:`is_linear_spring` (f(s) = c s, g(δ) = δ: the slot
  s is the stiffness σ/c).

Called from plain Python these raise :class:`NotImplementedError`; Python code uses the
vectorised helpers :func:`evaluate_fg`, :func:`evaluate_beta_gamma` and
:func:`evaluate_slots` (one njit call over all joints and rows), which the built-in models'
Python methods wrap.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit, types
from numba.extending import overload

from vsc.stiffness import registry

__all__ = [
    "joint_fg",
    "joint_beta_gamma",
    "joint_solve_slots",
    "has_stiffness_input",
    "is_linear_spring",
    "column",
    "evaluate_fg",
    "evaluate_beta_gamma",
    "evaluate_slots",
]

_JIT = {"cache": True, "error_model": "numpy"}


def column(value: Any, n: int) -> np.ndarray:
    """A fresh writable C-contiguous float64 ``(n,)`` array of a scalar or per-joint value.

    The field type of every parameter NamedTuple (one numba specialization per model).
    """
    return np.array(np.broadcast_to(np.asarray(value, dtype=float), (n,)), order="C",
                    copy=True)


def _kind(p: Any) -> registry.StiffnessKind | None:
    if isinstance(p, types.BaseNamedTuple):
        return registry.kind_for_params(p.instance_class)
    return None


def _python_only(name: str) -> NotImplementedError:
    return NotImplementedError(f"vsc.stiffness.kernels.{name} runs inside numba-compiled code "
                               "only; from Python call the model's methods")


# ------------------------------------------------------------------ the generic kernels
def joint_fg(p: Any, i: int, s: float,
             delta: float) -> tuple[float, float, float, float, float, float, float]:
    """``(f, f′, f″, g, g′, g″, g‴)`` of joint i at slot s and deflection δ [rad] (njit only).

    f, f′, f″ include the map scale c.
    """
    raise _python_only("joint_fg")


def joint_beta_gamma(p: Any, i: int, delta: float, s: float,
                     ds: float) -> tuple[float, float]:
    """Drift β and gain γ of joint i's stiffness side, s̈ = β + γ u_k (njit only)."""
    raise _python_only("joint_beta_gamma")


def joint_solve_slots(p: Any, i: int, phi: float,
                      sigma: float) -> tuple[int, float, float, float]:
    """``(status, delta, s, low)`` with c f(s) g(δ) = φ [N m], c f(s) g′(δ) = σ (njit only).

    θ = q − δ; status :data:`~vsc.stiffness.registry.SLOTS_OK` or
    :data:`~vsc.stiffness.registry.SLOTS_UNREACHABLE` (``low``: the bound to report).
    """
    raise _python_only("joint_solve_slots")


def has_stiffness_input(p: Any) -> bool:
    """Whether the model's stiffness input u_k acts (False for constant stiffness; njit only)."""
    raise _python_only("has_stiffness_input")


def is_linear_spring(p: Any) -> bool:
    """Whether f(s) = c s and g(δ) = δ, so the slot is s = σ/c (njit only)."""
    raise _python_only("is_linear_spring")


@overload(joint_fg, jit_options=_JIT)
def _joint_fg(p, i, s, delta):
    kind = _kind(p)
    if kind is None:
        return None
    fg = kind.fg

    def impl(p, i, s, delta):
        return fg(p, i, s, delta)
    return impl


@overload(joint_beta_gamma, jit_options=_JIT)
def _joint_beta_gamma(p, i, delta, s, ds):
    kind = _kind(p)
    if kind is None:
        return None
    beta_gamma = kind.beta_gamma

    def impl(p, i, delta, s, ds):
        return beta_gamma(p, i, delta, s, ds)
    return impl


@overload(joint_solve_slots, jit_options=_JIT)
def _joint_solve_slots(p, i, phi, sigma):
    kind = _kind(p)
    if kind is None:
        return None
    solve_slots = kind.solve_slots

    def impl(p, i, phi, sigma):
        return solve_slots(p, i, phi, sigma)
    return impl


@overload(has_stiffness_input, jit_options=_JIT)
def _has_stiffness_input(p):
    kind = _kind(p)
    if kind is None:
        return None
    value = bool(kind.model.has_stiffness_input)

    def impl(p):
        return value
    return impl


@overload(is_linear_spring, jit_options=_JIT)
def _is_linear_spring(p):
    kind = _kind(p)
    if kind is None:
        return None
    from vsc.stiffness.base import LinearSpringModel

    value = issubclass(kind.model, LinearSpringModel)

    def impl(p):
        return value
    return impl


# ------------------------------------------------------------------ vectorised (Python side)
@njit(**_JIT)
def _fg_rows(p, s, delta, out):  # pragma: no cover - compiled
    for r in range(s.shape[0]):
        for j in range(s.shape[1]):
            v = joint_fg(p, j, s[r, j], delta[r, j])
            for c in range(7):
                out[c, r, j] = v[c]


@njit(**_JIT)
def _beta_gamma_rows(p, delta, s, ds, out):  # pragma: no cover - compiled
    for r in range(s.shape[0]):
        for j in range(s.shape[1]):
            out[0, r, j], out[1, r, j] = joint_beta_gamma(p, j, delta[r, j], s[r, j], ds[r, j])


@njit(**_JIT)
def _slots_rows(p, phi, sigma, status, out):  # pragma: no cover - compiled
    for r in range(phi.shape[0]):
        for j in range(phi.shape[1]):
            st, d, si, low = joint_solve_slots(p, j, phi[r, j], sigma[r, j])
            status[r, j] = st
            out[0, r, j] = d
            out[1, r, j] = si
            out[2, r, j] = low


def _rows(*arrays: Any) -> tuple[tuple[int, ...], int, list[np.ndarray]]:
    """Broadcast to one shape and view as C-contiguous ``(rows, n)`` (n = last axis)."""
    out = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in arrays))
    shape = out[0].shape
    n = shape[-1] if shape else 1
    return shape, n, [np.ascontiguousarray(a).reshape(-1, n) for a in out]


def evaluate_fg(params_for: Any, s: Any, delta: Any) -> np.ndarray:
    """``(f, f′, f″, g, g′, g″, g‴)`` elementwise, stacked on a new first axis.

    Args:
        params_for: ``n -> parameter NamedTuple`` for n joints (the last axis is the
            joint; a 0-d input is one joint).
        s: Stiffness-side coordinates.
        delta: Deflections [rad] (broadcast against s).

    Returns:
        Array of shape ``(7, *shape)``.
    """
    shape, n, (s2, d2) = _rows(s, delta)
    out = np.empty((7, *s2.shape))
    _fg_rows(params_for(n), s2, d2, out)
    return out.reshape((7, *shape))


def evaluate_beta_gamma(params_for: Any, delta: Any, s: Any, ds: Any) -> np.ndarray:
    """``(β, γ)`` elementwise, stacked on a new first axis, shape ``(2, *shape)``."""
    shape, n, (d2, s2, ds2) = _rows(delta, s, ds)
    out = np.empty((2, *s2.shape))
    _beta_gamma_rows(params_for(n), d2, s2, ds2, out)
    return out.reshape((2, *shape))


def evaluate_slots(params_for: Any, phi: Any, sigma: Any) -> tuple[np.ndarray, np.ndarray]:
    """Statuses and ``(delta, s, low)`` of the slot solve elementwise.

    Returns:
        ``(status, values)``: int64 statuses of shape ``shape`` and the three results
        stacked, shape ``(3, *shape)``.
    """
    shape, n, (p2, s2) = _rows(phi, sigma)
    status = np.empty(s2.shape, dtype=np.int64)
    out = np.empty((3, *s2.shape))
    _slots_rows(params_for(n), p2, s2, status, out)
    return status.reshape(shape), out.reshape((3, *shape))
