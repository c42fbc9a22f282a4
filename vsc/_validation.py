"""Small input checks shared by every module."""

from __future__ import annotations

import numpy as np

from vsc.exceptions import NonFiniteError, ParameterError, ShapeError

_NUMBERS = "a number or an array of numbers (not a string, boolean or None)"


def _has_non_number(value) -> bool:
    """Whether a (nested) list/tuple holds a bool, str, None, dict or other non-number."""
    if isinstance(value, (list, tuple)):
        return any(_has_non_number(v) for v in value)
    if isinstance(value, (bool, np.bool_)):
        return True
    return not isinstance(value, (int, float, np.integer, np.floating, np.ndarray))


def as_float_array(name: str, value) -> np.ndarray:
    """Return ``value`` as a float64 array, refusing what is not made of real numbers.

    Unlike ``np.asarray(value, dtype=float)`` it refuses strings (``"1.0"``), booleans,
    None, tables and complex numbers instead of converting them or raising a bare
    ``ValueError``/``TypeError``.

    Args:
        name: The argument's name, for the error message.
        value: A number, a (nested) list of numbers or a real numpy array.

    Returns:
        A float64 array (not necessarily a copy).

    Raises:
        ParameterError: If ``value`` is or holds anything but real numbers.
    """
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "iuf":
            raise ParameterError(name, value, _NUMBERS)
        return value.astype(float, copy=False)
    if _has_non_number(value):
        raise ParameterError(name, value, _NUMBERS)
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):  # ragged nested lists
        raise ParameterError(name, value, _NUMBERS + " of one rectangular shape") from None


def as_real(name: str, value, valid: str = "a finite number") -> float:
    """Return ``value`` as a finite Python float, refusing strings, booleans and None.

    Args:
        name: The argument's name, for the error message.
        value: A real number.
        valid: What would be valid, for the error message.

    Raises:
        ParameterError: If ``value`` is not a finite real number.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(
            value, (int, float, np.integer, np.floating)):
        raise ParameterError(name, value, valid)
    out = float(value)
    if not np.isfinite(out):
        raise ParameterError(name, value, valid)
    return out


def as_vector(name: str, value, n: int) -> np.ndarray:
    """Return ``value`` as a finite float64 vector of length ``n``.

    Args:
        name: The argument's name, for the error message.
        value: Anything numpy turns into an array; a scalar is broadcast to ``(n,)``.
        n: The required length.

    Returns:
        A new float64 array of shape ``(n,)``.

    Raises:
        ParameterError: If ``value`` is not made of real numbers (a string, a bool, None).
        ShapeError: If the array does not have shape ``(n,)`` (or is not a scalar).
        NonFiniteError: If an entry is NaN or infinite.
    """
    arr = as_float_array(name, value)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ShapeError(name, arr.shape, (n,))
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise NonFiniteError(name, bad)
    return np.array(arr, dtype=float, copy=True)


def as_array(name: str, value, shape: tuple[int, ...], finite: bool = True) -> np.ndarray:
    """Return ``value`` as a float64 array of exactly ``shape``.

    Args:
        name: The argument's name, for the error message.
        value: Anything numpy turns into an array.
        shape: The required shape.
        finite: Whether NaN and infinite entries are refused.

    Returns:
        A new float64 array.

    Raises:
        ParameterError: If ``value`` is not made of real numbers (a string, a bool, None).
        ShapeError: If the shape differs.
        NonFiniteError: If ``finite`` and an entry is NaN or infinite.
    """
    arr = as_float_array(name, value)
    if arr.shape != tuple(shape):
        raise ShapeError(name, arr.shape, tuple(shape))
    if finite:
        bad = np.flatnonzero(~np.isfinite(arr.ravel()))
        if bad.size:
            raise NonFiniteError(name, bad)
    return np.array(arr, dtype=float, copy=True)
