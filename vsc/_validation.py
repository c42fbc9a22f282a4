"""Small input checks shared by every module."""

from __future__ import annotations

import numpy as np

from vsc.exceptions import NonFiniteError, ShapeError


def as_vector(name: str, value, n: int) -> np.ndarray:
    """Return ``value`` as a finite float64 vector of length ``n``.

    Args:
        name: The argument's name, for the error message.
        value: Anything numpy turns into an array; a scalar is broadcast to ``(n,)``.
        n: The required length.

    Returns:
        A new float64 array of shape ``(n,)``.

    Raises:
        ShapeError: If the array does not have shape ``(n,)`` (or is not a scalar).
        NonFiniteError: If an entry is NaN or infinite.
    """
    arr = np.asarray(value, dtype=float)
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
        ShapeError: If the shape differs.
        NonFiniteError: If ``finite`` and an entry is NaN or infinite.
    """
    arr = np.asarray(value, dtype=float)
    if arr.shape != tuple(shape):
        raise ShapeError(name, arr.shape, tuple(shape))
    if finite:
        bad = np.flatnonzero(~np.isfinite(arr.ravel()))
        if bad.size:
            raise NonFiniteError(name, bad)
    return np.array(arr, dtype=float, copy=True)
