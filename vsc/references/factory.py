"""Build references from plain dicts (scenario files, results meta).

Schema (one dict per reference; vector values are a number, broadcast to all
components, or a list of n numbers; every ``describe()`` output is accepted
back):

=================  ==============================================================
``type``           keys (defaults in parentheses)
=================  ==============================================================
``constant``       ``value``
``filtered_steps`` ``initial``, ``steps`` (``[]``: list of ``[time, value]``),
                   ``bandwidth`` (pole frequency ω [rad/s]), ``order`` (5)
``sine``           ``amplitude``, ``frequency`` [Hz], ``phase`` (0) [rad], ``offset`` (0)
``polynomial``     ``start``, ``end``, ``t0``, ``t1`` [s], ``smoothness`` (4: degree 9)
``step``           ``initial``, ``steps`` (``[]``)
``trapezoid``      ``start``, ``end``, ``t0``, ``t1`` [s], ``blend`` (0.25)
``sum``            ``terms``: list of reference dicts
``scaled``         ``reference``: a reference dict, ``gain`` (1), ``offset`` (0),
                   ``delay`` (0) [s]
``stack``          ``components``: list of reference dicts, concatenated (per joint)
``sequence``       ``segments``: list of reference dicts, ``switch_times``: list of
                   len(segments) − 1 increasing times [s], ``tol`` (1e-9)
``time_scaled``    ``reference``: a reference dict, ``factor`` λ > 0: reference(t/λ)
=================  ==============================================================

Every leaf type also takes ``n`` (broadcast scalars to n components). The keys
``smoothness`` (except for ``polynomial``, where it is the parameter),
``join_continuity`` (``sequence``) and ``n`` of composite types are derived
values written by ``describe()``; when present they must match what the
parameters give. Example::

    {"type": "filtered_steps", "order": 5, "bandwidth": 20.0, "initial": 0.0,
     "steps": [[1.0, 0.5], [3.0, -0.2]]}
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from vsc.exceptions import NonFiniteError, ParameterError, ShapeError
from vsc.references.analytic import Constant, Sinusoid
from vsc.references.base import Reference
from vsc.references.composite import Scaled, Sequence, Stack, Sum, TimeScaled
from vsc.references.filters import StateVariableFilter
from vsc.references.polynomial import Polynomial
from vsc.references.profiles import Step, Trapezoid

_MISSING = object()

# type -> (class, required keys, optional keys with their defaults)
_LEAVES: dict[str, tuple[type[Reference], tuple[str, ...], dict[str, Any]]] = {
    "constant": (Constant, ("value",), {}),
    "filtered_steps": (
        StateVariableFilter, ("initial", "bandwidth"), {"steps": (), "order": 5},
    ),
    "sine": (Sinusoid, ("amplitude", "frequency"), {"phase": 0.0, "offset": 0.0}),
    "polynomial": (Polynomial, ("start", "end", "t0", "t1"), {"smoothness": 4}),
    "step": (Step, ("initial",), {"steps": ()}),
    "trapezoid": (Trapezoid, ("start", "end", "t0", "t1"), {"blend": 0.25}),
}

_COMPOSITES = ("sum", "scaled", "stack", "sequence", "time_scaled")

#: Every ``type`` the factory knows.
REFERENCE_TYPES: tuple[str, ...] = tuple(_LEAVES) + _COMPOSITES


def _check_keys(d: Mapping[str, Any], allowed: set[str], path: str) -> None:
    for key in d:
        if key not in allowed:
            raise ParameterError(
                f"{path}.{key}", d[key],
                f"absent: {d.get('type')!r} references take the keys {sorted(allowed)}",
            )


def _get(d: Mapping[str, Any], key: str, path: str, default: Any = _MISSING) -> Any:
    if key in d:
        return d[key]
    if default is _MISSING:
        raise ParameterError(f"{path}.{key}", None, "given (a required key)")
    return default


def _list_of_dicts(d: Mapping[str, Any], key: str, path: str) -> list[Reference]:
    items = _get(d, key, path)
    if isinstance(items, (str, bytes, Mapping)) or not hasattr(items, "__iter__"):
        raise ParameterError(f"{path}.{key}", items, "a list of reference tables")
    return [reference_from_dict(item, f"{path}.{key}[{i}]") for i, item in enumerate(items)]


def _build_composite(kind: str, d: Mapping[str, Any], path: str) -> Reference:
    if kind == "sum":
        _check_keys(d, {"type", "terms", "n", "smoothness"}, path)
        return Sum(_list_of_dicts(d, "terms", path))
    if kind == "stack":
        _check_keys(d, {"type", "components", "n", "smoothness"}, path)
        return Stack(_list_of_dicts(d, "components", path))
    if kind == "scaled":
        _check_keys(d, {"type", "reference", "gain", "offset", "delay", "n", "smoothness"}, path)
        inner = reference_from_dict(_get(d, "reference", path), f"{path}.reference")
        return Scaled(inner, gain=d.get("gain", 1.0), offset=d.get("offset", 0.0),
                      delay=d.get("delay", 0.0))
    if kind == "time_scaled":
        _check_keys(d, {"type", "reference", "factor", "n", "smoothness"}, path)
        inner = reference_from_dict(_get(d, "reference", path), f"{path}.reference")
        return TimeScaled(inner, _get(d, "factor", path))
    _check_keys(d, {"type", "segments", "switch_times", "tol", "n", "smoothness",
                    "join_continuity"}, path)
    ref = Sequence(_list_of_dicts(d, "segments", path), _get(d, "switch_times", path),
                   tol=d.get("tol", 1e-9))
    if "join_continuity" in d and list(d["join_continuity"]) != list(ref.join_continuity):
        raise ParameterError(
            f"{path}.join_continuity", d["join_continuity"],
            f"{list(ref.join_continuity)} (what the segments give; it is derived, not set)",
        )
    return ref


def reference_from_dict(d: Mapping[str, Any], path: str = "reference") -> Reference:
    """Build a reference from a dict of the schema in this module's docstring.

    Args:
        d: The description, e.g. a TOML table or the output of ``describe()``.
        path: Dotted name of ``d`` for error messages (e.g. ``"q_ref"``).

    Returns:
        The reference.

    Raises:
        ParameterError: If the type is unknown, a key is missing or unknown, a
            derived key does not match, or a value is invalid; its ``name`` is
            the dotted key (e.g. ``"q_ref.terms[1].bandwidth"``).
        ShapeError: If vector values do not share one length.
        NonFiniteError: If a value is NaN or infinite.
    """
    if not isinstance(d, Mapping):
        raise ParameterError(path, d, "a table (dict) with a 'type' key")
    kind = _get(d, "type", path)
    if not isinstance(kind, str):
        raise ParameterError(f"{path}.type", kind, f"one of {list(REFERENCE_TYPES)}")
    if kind in _LEAVES:
        cls, required, optional = _LEAVES[kind]
        informational = {"smoothness"} if kind != "polynomial" else set()
        _check_keys(d, {"type", "n"} | set(required) | set(optional) | informational, path)
        kwargs = {key: _get(d, key, path) for key in required}
        kwargs.update({key: d.get(key, default) for key, default in optional.items()})
        if "n" in d:
            kwargs["n"] = d["n"]
        try:
            ref = cls(**kwargs)
        except ParameterError as err:
            raise ParameterError(f"{path}.{err.name}", err.value, err.valid) from err
        except ShapeError as err:
            raise ShapeError(f"{path}.{err.name}", err.shape, err.expected) from err
        except NonFiniteError as err:
            raise NonFiniteError(f"{path}.{err.name}", err.indices) from err
    elif kind in _COMPOSITES:
        ref = _build_composite(kind, d, path)
        if "n" in d and d["n"] != ref.n:
            raise ParameterError(f"{path}.n", d["n"], f"{ref.n} (what the members give)")
    else:
        raise ParameterError(f"{path}.type", kind, f"one of {list(REFERENCE_TYPES)}")
    if "smoothness" in d and d["smoothness"] != ref.smoothness:
        raise ParameterError(
            f"{path}.smoothness", d["smoothness"],
            f"{ref.smoothness} (what the parameters give; it is derived, not set)",
        )
    return ref
