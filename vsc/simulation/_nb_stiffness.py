"""The stiffness models of :mod:`vsc.stiffness` as numba functions of one joint.

Each compilable model is reduced to an integer kind code and a per-joint parameter table
``params`` of shape ``(n, PARAMETER_COLUMNS)`` (:func:`stiffness_tables`); the njit
functions below evaluate, for one joint, exactly the formulas of the Python classes:
φ = f(s) g(δ), σ = f(s) g′(δ) (with the derivatives of f and g), the stiffness side
s̈ = β + γ u_k (eq. (17), and eq. (41) for antagonistic joints) and the closed-form
inverse map (θ, s) from (φ, σ) of ``solve_slots``.

Kinds and parameter columns:

- ``CONSTANT`` (:class:`~vsc.stiffness.ConstantStiffness`): ``[k]``; β = γ = 0.
- ``DIRECT`` (:class:`~vsc.stiffness.DirectStiffness`): none; β = 0, γ = 1.
- ``PRELOAD`` (:class:`~vsc.stiffness.PreloadMechanism`): ``[J_k, c_k, ε]``.
- ``EXPONENTIAL`` / ``QUADRATIC`` / ``CUBIC`` (:class:`~vsc.stiffness.AntagonisticStiffness`
  with a built-in transmission, appendix eqs. (36)–(41)): the transmission constants
  ``[a, b, c, d]``, ``[a1, a2, b1, b2]`` or ``[a1, a2, a3, b1, b2, b3]``, and the actuator
  inertia B and damping D_m in columns :data:`MOTOR_INERTIA_COLUMN`,
  :data:`MOTOR_DAMPING_COLUMN`.

Every kind has the map scale c of the model (:meth:`~vsc.stiffness.StiffnessModel.
with_map_scale`, 1 by default) in column :data:`SCALE_COLUMN`: :func:`nb_fg` returns
c f, c f′, c f″ and :func:`nb_solve_slots` solves the nominal map for φ/c, σ/c.

A :class:`~vsc.stiffness.SecondOrderStiffness` with user callables, a user subclass of any
model, or a user :class:`~vsc.stiffness.antagonistic.Transmission` has no code here:
:func:`stiffness_tables` returns None for them and the simulation uses the Python path.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from vsc import _numba_cache  # noqa: F401 - vsc's numba cache locator, before any @njit

CONSTANT = 0
DIRECT = 1
PRELOAD = 2
EXPONENTIAL = 3
QUADRATIC = 4
CUBIC = 5

#: Kind code -> a readable name (for messages).
KIND_NAMES: dict[int, str] = {CONSTANT: "constant", DIRECT: "direct", PRELOAD: "preload",
                              EXPONENTIAL: "antagonistic/exponential",
                              QUADRATIC: "antagonistic/quadratic", CUBIC: "antagonistic/cubic"}

#: Column of an antagonistic joint's actuator inertia B [kg m²].
MOTOR_INERTIA_COLUMN = 6
#: Column of an antagonistic joint's actuator damping D_m [N m s/rad].
MOTOR_DAMPING_COLUMN = 7
#: Column of the stiffness-map scale c (f, f′, f″ are multiplied by it).
SCALE_COLUMN = 8
#: Columns of the per-joint parameter table.
PARAMETER_COLUMNS = 9

#: Status codes of :func:`nb_solve_slots`.
SLOTS_OK = 0
SLOTS_UNREACHABLE = 1


def _column(value: Any, n: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, dtype=float), (n,))


def stiffness_tables(model: Any, n: int) -> tuple[int, np.ndarray] | None:
    """The kind code and per-joint parameter table of a stiffness model, or None.

    Args:
        model: A :class:`vsc.stiffness.StiffnessModel`.
        n: The number of joints.

    Returns:
        ``(kind, params)`` with ``params`` of shape ``(n, PARAMETER_COLUMNS)``, or None if
        the model (its exact class, or its transmission's) has no compiled counterpart.
    """
    from vsc.stiffness import (
        AntagonisticStiffness,
        ConstantStiffness,
        CubicTransmission,
        DirectStiffness,
        ExponentialTransmission,
        PreloadMechanism,
        QuadraticTransmission,
    )

    table = np.zeros((n, PARAMETER_COLUMNS))
    table[:, SCALE_COLUMN] = _column(getattr(model, "map_scale", 1.0), n)
    kind_of = type(model)
    if kind_of is ConstantStiffness:
        table[:, 0] = _column(model.k, n)
        return CONSTANT, table
    if kind_of is DirectStiffness:
        return DIRECT, table
    if kind_of is PreloadMechanism:
        for j, value in enumerate((model.inertia, model.damping, model.reaction)):
            table[:, j] = _column(value, n)
        return PRELOAD, table
    if kind_of is AntagonisticStiffness:
        tr = model.transmission
        if type(tr) is ExponentialTransmission:
            kind, values = EXPONENTIAL, (tr.a, tr.b, tr.c, tr.d)
        elif type(tr) is QuadraticTransmission:
            kind, values = QUADRATIC, (tr.a1, tr.a2, tr.b1, tr.b2)
        elif type(tr) is CubicTransmission:
            kind, values = CUBIC, (tr.a1, tr.a2, tr.a3, tr.b1, tr.b2, tr.b3)
        else:
            return None
        for j, value in enumerate(values):
            table[:, j] = _column(value, n)
        table[:, MOTOR_INERTIA_COLUMN] = _column(model.motor_inertia, n)
        table[:, MOTOR_DAMPING_COLUMN] = _column(model.motor_damping, n)
        return kind, table
    return None


@njit(cache=True, error_model="numpy")
def nb_fg(kind: int, p: np.ndarray, s: float,
          delta: float) -> tuple[float, float, float, float, float, float, float]:
    """``(f, f′, f″, g, g′, g″, g‴)`` of one joint at stiffness slot s and deflection δ.

    f, f′, f″ include the map scale c of column :data:`SCALE_COLUMN`.
    """
    m = p[SCALE_COLUMN]
    if kind == EXPONENTIAL:
        a, b, c = p[0], p[1], p[2]
        e = math.exp(a * s)
        sh = math.sinh(c * delta)
        ch = math.cosh(c * delta)
        return (e * m, a * e * m, a * a * e * m, b * sh, b * c * ch, b * c * c * sh,
                b * c * c * c * ch)
    if kind == QUADRATIC:
        return ((p[0] * s + p[1]) * m, p[0] * m, 0.0, delta, 1.0, 0.0, 0.0)
    if kind == CUBIC:
        a1, a2, a3 = p[0], p[1], p[2]
        return ((a1 * s * s + a2 * s + a3) * m, (2.0 * a1 * s + a2) * m, 2.0 * a1 * m,
                delta, 1.0, 0.0, 0.0)
    # linear springs: f(s) = s, g(δ) = δ
    return (s * m, m, 0.0, delta, 1.0, 0.0, 0.0)


@njit(cache=True, error_model="numpy")
def nb_beta_gamma(kind: int, p: np.ndarray, delta: float, s: float,
                  ds: float) -> tuple[float, float]:
    """Drift β and gain γ of one joint's stiffness side, s̈ = β + γ u_k (eqs. (17), (41))."""
    if kind == DIRECT:
        return 0.0, 1.0
    if kind == PRELOAD:
        return -(p[1] * ds + p[2] * delta * delta) / p[0], 1.0 / p[0]
    if kind == EXPONENTIAL:
        h = p[3] * (math.cosh(p[2] * delta) * math.exp(p[0] * s) - 1.0)
    elif kind == QUADRATIC:
        h = p[2] * s * s + p[3] * delta * delta
    elif kind == CUBIC:
        h = p[3] * s ** 3 + p[4] * delta * delta * s + p[5] * s
    else:  # constant
        return 0.0, 0.0
    B = p[MOTOR_INERTIA_COLUMN]
    return -(h + p[MOTOR_DAMPING_COLUMN] * ds) / B, 1.0 / B


@njit(cache=True, error_model="numpy")
def nb_solve_slots(kind: int, p: np.ndarray, phi: float,
                   sigma: float) -> tuple[int, float, float, float]:
    """Deflection δ and slot s with f(s) g(δ) = φ and f(s) g′(δ) = σ, in closed form.

    The map scale m of column :data:`SCALE_COLUMN` is divided out first (the nominal map
    is solved for φ/m, σ/m, as the Python models do).

    Returns:
        ``(status, delta, s, low)``: status :data:`SLOTS_OK`, or :data:`SLOTS_UNREACHABLE`
        with ``low`` the bound the model's ``solve`` reports (c|φ| exponential, the
        minimum of f cubic, 0 otherwise; in the nominal terms). θ = q − δ.
    """
    m = p[SCALE_COLUMN]
    phi = phi / m
    sigma = sigma / m
    if not sigma > 0.0:
        low = 0.0
        if kind == EXPONENTIAL:
            low = p[2] * abs(phi)
        elif kind == CUBIC:
            low = max(p[2] - p[1] * p[1] / (4.0 * p[0]), 0.0)
        return SLOTS_UNREACHABLE, 0.0, 0.0, low
    if kind == EXPONENTIAL:
        a, b, c = p[0], p[1], p[2]
        ratio = c * phi / sigma
        if not abs(ratio) < 1.0:
            return SLOTS_UNREACHABLE, 0.0, 0.0, c * abs(phi)
        delta = math.atanh(ratio) / c
        return SLOTS_OK, delta, math.log(sigma / (b * c * math.cosh(c * delta))) / a, 0.0
    if kind == QUADRATIC:
        return SLOTS_OK, phi / sigma, (sigma - p[1]) / p[0], 0.0
    if kind == CUBIC:
        a1, a2, a3 = p[0], p[1], p[2]
        disc = a2 * a2 - 4.0 * a1 * (a3 - sigma)
        if not disc >= 0.0:
            return SLOTS_UNREACHABLE, 0.0, 0.0, max(a3 - a2 * a2 / (4.0 * a1), 0.0)
        return SLOTS_OK, phi / sigma, (-a2 + math.sqrt(disc)) / (2.0 * a1), 0.0
    # linear springs: θ = q − φ/σ, s = σ/m
    return SLOTS_OK, phi / sigma, sigma, 0.0
