"""The sample log of both loops: σ, σ̇ and the blanks of rigid joints, each written once.

Every logged sample holds the joint stiffness σ = f(s) g′(δ) and its rate
σ̇ = f′(s) ṡ g′(δ) + f(s) g″(δ) δ̇ (δ = q − θ; eq. (39) of the paper and its time
derivative). :func:`nb_spring_rates` is that law: the compiled loops' row logger
:func:`nb_log_row` calls it on one joint's scalars inside numba, and the Python loop's
recorder (:class:`vsc.simulation.simulate._Recorder`) runs the same function on the
joints' arrays (:func:`spring_rates`, its ``py_func``) with the values of any stiffness
model, a user's Python one included. A rigid joint has no motor position apart from q and
no stiffness: :func:`blank_rigid` puts NaN in its :data:`RIGID_BLANK` columns, for a row of
the Python log and for the whole compiled log alike.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from vsc import _numba_cache  # noqa: F401 - vsc's numba cache locator, before any @njit
from vsc.stiffness.kernels import joint_fg

__all__ = ["RIGID_BLANK", "blank_rigid", "nb_log_row", "nb_spring_rates", "spring_rates"]

#: The logged joint arrays a rigid joint has no value in (NaN): θ, θ̇, s, ṡ, σ, σ̇.
RIGID_BLANK: tuple[str, ...] = ("theta", "dtheta", "s", "ds", "k", "dk")


@njit(cache=True, error_model="numpy")
def nb_spring_rates(f, df, dg, ddg, ds, ddelta):  # pragma: no cover - compiled
    """σ = f g′ [N m/rad] and σ̇ = f′ ṡ g′ + f g″ δ̇ [N m/(rad s)] of a spring.

    The one place of the logged stiffness law: on one joint's floats in numba
    (:func:`nb_log_row`) and on ``(n,)`` arrays as plain numpy (:func:`spring_rates`).

    Args:
        f: The stiffness factor f(s).
        df: Its derivative f′(s).
        dg: The deflection function's derivative g′(δ).
        ddg: Its second derivative g″(δ).
        ds: The stiffness-side rate ṡ.
        ddelta: The deflection rate δ̇ = q̇ − θ̇ in [rad/s].

    Returns:
        ``(σ, σ̇)``.
    """
    return f * dg, df * ds * dg + f * ddg * ddelta


def spring_rates(f: np.ndarray, df: np.ndarray, dg: np.ndarray, ddg: np.ndarray,
                 ds: np.ndarray, ddelta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`nb_spring_rates` on the joints' arrays ``(n,)``, as plain numpy (its py_func).

    Returns:
        ``(σ, σ̇)`` ``(n,)`` in [N m/rad] and [N m/(rad s)].
    """
    return nb_spring_rates.py_func(f, df, dg, ddg, ds, ddelta)


@njit(cache=True, error_model="numpy")
def nb_log_row(sp, x, u, saturated, i, xs, us, sk, sat):  # pragma: no cover - compiled
    """Log state, input, saturation flags, σ and σ̇ (:func:`nb_spring_rates`) at row i.

    Args:
        sp: The stiffness model's compiled parameters (:mod:`vsc.stiffness.kernels`).
        x: The state ``(6n,)``.
        u: The applied input ``(2n,)``.
        saturated: Its saturation flags ``(2n,)`` bool.
        i: The row.
        xs: Logged states ``(T, 6n)``, row i written.
        us: Logged inputs ``(T, 2n)``, likewise.
        sk: Logged σ and σ̇ ``(T, 2, n)``, likewise.
        sat: Logged flags ``(T, 2n)`` bool, likewise.
    """
    n = x.shape[0] // 6
    for j in range(6 * n):
        xs[i, j] = x[j]
    for j in range(2 * n):
        us[i, j] = u[j]
        sat[i, j] = saturated[j]
    for j in range(n):
        f0, f1, f2, g0, g1, g2, g3 = joint_fg(sp, j, x[4 * n + j], x[j] - x[2 * n + j])
        sigma, rate = nb_spring_rates(f0, f1, g1, g2, x[5 * n + j], x[n + j] - x[3 * n + j])
        sk[i, 0, j] = sigma
        sk[i, 1, j] = rate


def blank_rigid(arrays: dict[str, np.ndarray], rigid: Any, rows: Any = slice(None)) -> None:
    """NaN in the :data:`RIGID_BLANK` columns of the rigid joints, in place.

    Args:
        arrays: The logged joint arrays by name, each ``(T, n)``.
        rigid: ``(n,)`` bool (None or all False: nothing to do).
        rows: The rows to blank (an index or a slice; default all).
    """
    if rigid is None:
        return
    rigid = np.asarray(rigid, dtype=bool)
    if not rigid.any():
        return
    for name in RIGID_BLANK:
        arrays[name][rows, rigid] = np.nan
