"""The registry of stiffness models with a compiled form: name → model class → kernels.

A :class:`StiffnessKind` ties the scenario/CLI name of a model family to its
:class:`~vsc.stiffness.base.StiffnessModel` subclass, its numba parameter NamedTuple class
and its three per-joint njit kernels. The generic entry points of
:mod:`vsc.stiffness.kernels` (``joint_fg``, ``joint_beta_gamma``, ``joint_solve_slots``,
the capability queries) dispatch at compile time on the parameter class through this
registry, so the compiled loop, the controllers and the scenario loader never name a model
class. A new device is one file that defines its model, its parameter class and kernels
and ends with one :func:`register` call (and one import line in
:mod:`vsc.stiffness`).

Kernel contract (``p`` the parameter NamedTuple, every field an ``(n,)`` C-contiguous
float64 array, one of them ``scale``, the map scale c of
:meth:`~vsc.stiffness.base.StiffnessModel.with_map_scale`; ``i`` the joint index):

- ``fg(p, i, s, delta) -> (f, f′, f″, g, g′, g″, g‴)``, the f parts times c;
- ``beta_gamma(p, i, delta, s, ds) -> (β, γ)`` of s̈ = β + γ u_k (eq. (17));
- ``solve_slots(p, i, phi, sigma) -> (status, delta, s, low)``: δ and s with
  c f(s) g(δ) = φ and c f(s) g′(δ) = σ; status :data:`SLOTS_OK` or
  :data:`SLOTS_UNREACHABLE` (then ``low`` is the bound to report, in the terms the
  model's :meth:`~vsc.stiffness.base.StiffnessModel.slots_error` expects).

On the model side (see :class:`~vsc.stiffness.base.StiffnessModel`): the model overrides
``_compiled_params(n)`` to build its parameter NamedTuple for n joints (or None when this
instance has no compiled form, e.g. an antagonistic joint with a user transmission).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from vsc.exceptions import ParameterError

__all__ = ["StiffnessKind", "SLOTS_OK", "SLOTS_UNREACHABLE", "register", "kind_of",
           "kind_named", "kind_for_params", "kind_names", "kinds"]

#: Status of a solved slot pair (``solve_slots`` kernels).
SLOTS_OK = 0
#: Status of an unreachable (φ, σ) pair (``solve_slots`` kernels).
SLOTS_UNREACHABLE = 1


@dataclass(frozen=True)
class StiffnessKind:
    """One compiled stiffness model family.

    Attributes:
        name: The scenario/CLI name ("constant", "direct", "preload",
            "antagonistic/exponential", ...).
        model: The :class:`~vsc.stiffness.base.StiffnessModel` subclass (exact class).
        params: Its numba parameter NamedTuple class (per-joint ``(n,)`` float64 fields,
            ``scale`` among them).
        fg: The njit kernel ``fg(p, i, s, delta)``.
        beta_gamma: The njit kernel ``beta_gamma(p, i, delta, s, ds)``.
        solve_slots: The njit kernel ``solve_slots(p, i, phi, sigma)``.
        example_spec: A ``[stiffness]`` table (without ``model``) that
            :meth:`example` hands to the model's ``from_scenario``: the family's typical
            instance, on which the family tests (tests/test_stiffness_family.py) run.
    """

    name: str
    model: type
    params: type
    fg: Any
    beta_gamma: Any
    solve_slots: Any
    example_spec: Mapping[str, Any] = field(default_factory=dict)

    def example(self, params: Any) -> Any:
        """A typical model of this family for an arm's VSA parameters.

        Args:
            params: The arm's :class:`vsc.model.VsaParameters` (range, B, D_m).

        Returns:
            ``model.from_scenario(example_spec, params)``, of this family
            (:func:`kind_of` gives this kind).
        """
        return self.model.from_scenario(dict(self.example_spec), params)


_KINDS: dict[str, StiffnessKind] = {}
_BY_PARAMS: dict[type, StiffnessKind] = {}
_BY_MODEL: dict[type, list[StiffnessKind]] = {}


def register(kind: StiffnessKind) -> StiffnessKind:
    """Add a compiled model family to the registry.

    Args:
        kind: The family.

    Returns:
        ``kind`` (so a module can write ``KIND = register(StiffnessKind(...))``).

    Raises:
        ParameterError: If the name or the parameter class is already registered, or
            ``kind`` is not a :class:`StiffnessKind`.
    """
    if not isinstance(kind, StiffnessKind):
        raise ParameterError("stiffness kind", kind, "a vsc.stiffness.registry.StiffnessKind")
    if kind.name in _KINDS:
        raise ParameterError("stiffness kind name", kind.name,
                             f"a name not yet registered (taken: {sorted(_KINDS)})")
    if kind.params in _BY_PARAMS:
        raise ParameterError("stiffness kind params", kind.params.__name__,
                             f"a parameter class of its own (already used by "
                             f"{_BY_PARAMS[kind.params].name!r})")
    _KINDS[kind.name] = kind
    _BY_PARAMS[kind.params] = kind
    _BY_MODEL.setdefault(kind.model, []).append(kind)
    return kind


def kind_of(model: Any) -> StiffnessKind | None:
    """The compiled family of a stiffness model instance, or None.

    The lookup is by exact class (a user subclass inherits no compiled form); for a class
    with several families (:class:`~vsc.stiffness.AntagonisticStiffness`, one per built-in
    transmission) the instance's parameter class picks one.

    Args:
        model: A stiffness model (any object).

    Returns:
        Its :class:`StiffnessKind`, or None: no compiled form (user callables of a
        :class:`~vsc.stiffness.SecondOrderStiffness`, a user subclass, a user
        :class:`~vsc.stiffness.antagonistic.Transmission`).
    """
    candidates = _BY_MODEL.get(type(model))
    if not candidates:
        return None
    build = getattr(model, "_compiled_params", None)
    params = build(getattr(model, "n", None) or 1) if build is not None else None
    if params is None:
        return None
    kind = _BY_PARAMS.get(type(params))
    return kind if kind is not None and kind in candidates else None


def kind_named(name: str) -> StiffnessKind | None:
    """The family registered under ``name``, or None."""
    return _KINDS.get(name)


def kind_for_params(params_class: type) -> StiffnessKind | None:
    """The family whose parameter class is ``params_class``, or None."""
    return _BY_PARAMS.get(params_class)


def kinds() -> tuple[StiffnessKind, ...]:
    """Every registered family, in registration order."""
    return tuple(_KINDS.values())


def kind_names() -> str:
    """The registered families' names as one phrase ("constant, direct, ... or lever_arm")."""
    names = [kind.name for kind in _KINDS.values()]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " or " + names[-1]
