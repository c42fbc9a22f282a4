"""Small input checks shared by every module."""

from __future__ import annotations

import numpy as np

from vsc.exceptions import ArgumentTypeError, NonFiniteError, ParameterError, ShapeError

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


def as_int(name: str, value, low: int) -> int:
    """Return ``value`` as an integer >= ``low``.

    Raises:
        ParameterError: If it is not an integer >= ``low``.
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ParameterError(name, value, f"an integer >= {low}")
    if value < low:
        raise ParameterError(name, value, f"an integer >= {low}")
    return int(value)


# --------------------------------------------------------------------------------------
# Arguments of the public API: plants, controllers, references, options.
# --------------------------------------------------------------------------------------

_PLANT = ("a vsc.VariableStiffnessArm (e.g. VariableStiffnessArm(vsc.load_arm(name), "
          "stiffness_model, VsaParameters.from_file(name)), or Scenario.build())")


def check_plant(value, name: str = "plant") -> None:
    """Refuse what is not a plant (anything with ``n`` and a callable ``derivative``).

    Raises:
        ArgumentTypeError: For None, a robot name, an ``Arm`` and other objects.
    """
    if not (isinstance(getattr(value, "n", None), (int, np.integer))
            and callable(getattr(value, "derivative", None))):
        hint = ""
        if isinstance(value, str):
            hint = f" (a robot name: build the plant from vsc.load_arm({value!r}))"
        elif hasattr(value, "model") and hasattr(value, "joint_names"):
            hint = " (an Arm: wrap it as VariableStiffnessArm(arm, stiffness_model, params))"
        raise ArgumentTypeError(name, value, _PLANT + hint)


def check_reference(name: str, value, optional: bool = False) -> None:
    """Refuse what is not a reference (a ``vsc.references.Reference`` or alike).

    Args:
        name: The argument's name ("q_ref", "k_ref").
        value: The argument.
        optional: Whether None is allowed.

    Raises:
        ArgumentTypeError: If ``value`` has no ``evaluate``, ``n`` and ``smoothness``.
    """
    if value is None and optional:
        return
    if not (callable(getattr(value, "evaluate", None)) and hasattr(value, "n")
            and hasattr(value, "smoothness")):
        expected = ("a vsc.references.Reference (e.g. reference_from_dict({'type': "
                    "'constant', 'value': 0.0}))" + (" or None" if optional else ""))
        raise ArgumentTypeError(name, value, expected)


def check_choice(name: str, value, choices) -> str:
    """Return ``value`` if it is one of the strings ``choices``.

    Raises:
        ParameterError: If it is not (also for a non-string).
    """
    if not isinstance(value, str) or value not in choices:
        raise ParameterError(name, value, f"one of {list(choices)}")
    return value


def check_simulate_arguments(plant, controller, duration, x0, *, mode, control_period,
                             integrator, dt, substeps, rtol, atol, sample_period, t0,
                             bound, backend, progress, modes, methods, backends) -> None:
    """The argument types of :func:`vsc.simulation.simulate` (values are checked there).

    Raises:
        ArgumentTypeError: If the plant or controller is not one (None, a robot name, a
            list, ...), or ``x0`` is None.
        ParameterError: If a number is a string, a boolean or None, or a choice is not
            one of its strings.
        ShapeError: If ``x0`` is not ``(6n,)``.
        NonFiniteError: If ``x0`` is not finite.
    """
    check_plant(plant)
    if not (callable(controller) and all(callable(getattr(controller, attr, None))
                                         for attr in ("tau_k", "desired", "describe"))):
        raise ArgumentTypeError("controller", controller,
                                "a vsc.control.Controller (e.g. DynamicFLController(plant, "
                                "q_ref, k_ref)) or an object with __call__(t, x), tau_k, "
                                "desired and describe")
    if x0 is None:
        raise ArgumentTypeError("x0", x0, f"the initial state, an array of shape "
                                f"({6 * int(plant.n)},) (e.g. vsc.control.initial_state("
                                "plant, q_ref, k_ref))")
    as_vector("x0", x0, 6 * int(plant.n))
    for key, value in (("duration", duration), ("control_period", control_period),
                       ("rtol", rtol), ("atol", atol), ("t0", t0)):
        as_real(key, value, "a finite number" + (" > 0" if key != "t0" else "") +
                (" [s]" if key in ("duration", "control_period", "t0") else ""))
    for key, value in (("dt", dt), ("sample_period", sample_period), ("bound", bound)):
        if value is not None:
            as_real(key, value, "a finite number > 0" + (" [s]" if key != "bound" else "")
                    + " or None")
    if substeps is not None and (isinstance(substeps, bool)
                                 or not isinstance(substeps, (int, np.integer))):
        raise ParameterError("substeps", substeps, "an integer >= 1 or None")
    check_choice("mode", mode, modes)
    check_choice("integrator", integrator, methods)
    check_choice("backend", backend, backends)
    if not isinstance(progress, (bool, np.bool_)):
        raise ParameterError("progress", progress, "True or False")
