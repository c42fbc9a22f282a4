"""The :class:`Reference` base class (a desired signal with its time derivatives) and :class:`Sum`.

The paper (Sec. III, after eq. (16)) requires the desired link motion to be
``q_d(t) ∈ C^4`` and the desired stiffness ``k_d(t) ∈ C^2`` for exact
reproducibility. Every reference therefore says how smooth it is
(:attr:`Reference.smoothness`) and refuses to hand out derivatives beyond that
order with a :class:`~vsc.exceptions.ReferenceSmoothnessError`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from collections.abc import Sequence as SequenceABC
from typing import Any, ClassVar

import numpy as np

from vsc._validation import as_float_array, as_int, as_real  # noqa: F401 (as_int re-exported)
from vsc.exceptions import NonFiniteError, ParameterError, ReferenceSmoothnessError, ShapeError

#: Smoothness reported by analytic (C^∞) references.
ANALYTIC = 10**6


class Reference(ABC):
    """A desired trajectory in R^n with its time derivatives.

    Subclasses set :attr:`kind` (the ``"type"`` key of :meth:`describe`) and
    implement :meth:`_evaluate`, :attr:`n`, :attr:`smoothness` and
    :meth:`_parameters`.

    The value (order 0) is always available, even for a discontinuous
    reference (smoothness −1); derivative ``k >= 1`` is available only when
    ``k <= smoothness``.
    """

    kind: ClassVar[str] = "reference"

    @property
    @abstractmethod
    def n(self) -> int:
        """Number of components (joints)."""

    @property
    @abstractmethod
    def smoothness(self) -> int:
        """Highest derivative that is continuous in time (−1: the value jumps).

        :data:`ANALYTIC` (10**6) for analytic signals.
        """

    @abstractmethod
    def _evaluate(self, t: float, order: int) -> np.ndarray:
        """Return the ``(order + 1, n)`` derivatives; ``order`` is already checked."""

    @abstractmethod
    def _parameters(self) -> dict[str, Any]:
        """Return the JSON-able parameters (the keys of the factory schema)."""

    @property
    def max_order(self) -> int:
        """Highest order :meth:`evaluate` accepts: ``max(smoothness, 0)``."""
        return max(self.smoothness, 0)

    @property
    def label(self) -> str:
        """A short description for error messages, e.g. ``"'sine' (n=2)"``."""
        return f"{self.kind!r} (n={self.n})"

    def evaluate(self, t: float, order: int) -> np.ndarray:
        """Value and time derivatives 0..order at time ``t``.

        Args:
            t: Time in [s].
            order: Highest derivative wanted (>= 0).

        Returns:
            A new array of shape ``(order + 1, n)``; row ``k`` is the k-th time
            derivative in [unit/s^k].

        Raises:
            ParameterError: If ``order`` is not an integer >= 0.
            NonFiniteError: If ``t`` is NaN or infinite.
            ReferenceSmoothnessError: If ``order > max(smoothness, 0)``.
        """
        if not isinstance(order, (int, np.integer)) or isinstance(order, bool) or order < 0:
            raise ParameterError("order", order, "an integer >= 0")
        if order > self.max_order:
            raise ReferenceSmoothnessError(self.label, self.smoothness, int(order))
        t = float(t)
        if not math.isfinite(t):
            raise NonFiniteError("t", [0])
        return self._evaluate(t, int(order))

    def __call__(self, t: float) -> np.ndarray:
        """Value at time ``t`` [s], shape ``(n,)``."""
        return self.evaluate(t, 0)[0]

    def describe(self) -> dict[str, Any]:
        """JSON-able description; :func:`vsc.references.reference_from_dict` rebuilds it.

        Returns:
            ``{"type": kind, <parameters>..., "n": n, "smoothness": smoothness}``.
        """
        d: dict[str, Any] = {"type": self.kind}
        d.update(self._parameters())
        d["n"] = self.n
        d["smoothness"] = self.smoothness
        return d

    def __add__(self, other: Reference) -> Reference:
        """Sum of two references (a :class:`~vsc.references.Sum`)."""
        if not isinstance(other, Reference):
            return NotImplemented
        return Sum([self, other])

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in self._parameters().items())
        return f"{type(self).__name__}({params})"


def _references(name: str, refs: Any, minimum: int = 1) -> tuple[Reference, ...]:
    try:
        refs = tuple(refs)
    except TypeError:
        raise ParameterError(name, refs, "a sequence of vsc.references.Reference") from None
    if len(refs) < minimum:
        raise ParameterError(name, len(refs), f"at least {minimum} reference(s)")
    for i, r in enumerate(refs):
        if not isinstance(r, Reference):
            raise ParameterError(f"{name}[{i}]", type(r).__name__, "a vsc.references.Reference")
    return refs


def _same_n(name: str, refs: tuple[Reference, ...]) -> int:
    n = refs[0].n
    for i, r in enumerate(refs):
        if r.n != n:
            raise ParameterError(
                f"{name}[{i}].n", r.n, f"{n}, the n of {name}[0] (all must have the same n)"
            )
    return n


class Sum(Reference):
    """The sum of references of equal n; smoothness is the members' minimum.

    Args:
        terms: The references to add (at least one).

    Raises:
        ParameterError: If a term is not a Reference or the n differ.
    """

    kind = "sum"

    def __init__(self, terms: SequenceABC[Reference]):
        self._terms = _references("terms", terms)
        self._n = _same_n("terms", self._terms)
        self._smoothness = min(r.smoothness for r in self._terms)

    @property
    def terms(self) -> tuple[Reference, ...]:
        """The summed references."""
        return self._terms

    @property
    def n(self) -> int:
        """Number of components."""
        return self._n

    @property
    def smoothness(self) -> int:
        """The lowest smoothness of the terms."""
        return self._smoothness

    def _evaluate(self, t: float, order: int) -> np.ndarray:
        out = self._terms[0]._evaluate(t, order)
        for r in self._terms[1:]:
            out += r._evaluate(t, order)
        return out

    def _parameters(self) -> dict[str, Any]:
        return {"terms": [r.describe() for r in self._terms]}


def require_smoothness(ref: Reference, order: int, what: str = "reference") -> Reference:
    """Check that ``ref`` is continuous up to derivative ``order``.

    Controllers call this once at construction: positions need C^4 and the
    stiffness C^2 (the paper, Sec. III, after eq. (16)).

    Args:
        ref: The reference to check.
        order: The highest derivative that must be continuous.
        what: What the reference is for, e.g. ``"position reference q_d"``.

    Returns:
        ``ref`` itself, so the call can be used inline.

    Raises:
        ParameterError: If ``ref`` is not a :class:`Reference`.
        ReferenceSmoothnessError: If ``ref.smoothness < order``.
    """
    if not isinstance(ref, Reference):
        raise ParameterError(what, type(ref).__name__, "a vsc.references.Reference")
    if ref.smoothness < order:
        raise ReferenceSmoothnessError(f"{what} {ref.label}", ref.smoothness, order)
    return ref


def broadcast_parameters(
    values: Mapping[str, Any], n: int | None = None
) -> tuple[int, dict[str, np.ndarray]]:
    """Turn scalar or ``(n,)`` parameters into float vectors of one common length.

    Args:
        values: Parameter name -> scalar or 1-D array-like.
        n: The required length; ``None`` infers it (1 when all are scalars).

    Returns:
        ``(n, {name: array (n,)})``.

    Raises:
        ShapeError: If a parameter is not a scalar or a vector of length n.
        NonFiniteError: If an entry is NaN or infinite.
    """
    arrays = {}
    for name, value in values.items():
        arr = as_float_array(name, value)
        if arr.ndim > 1:
            raise ShapeError(name, arr.shape, (n if n is not None else "n",))
        arrays[name] = arr
    if n is not None:
        n = as_int("n", n, 1)
    else:
        sizes = {a.size for a in arrays.values() if a.ndim == 1}
        n = max(sizes) if sizes else 1
    if n < 1:
        raise ParameterError("n", n, "an integer >= 1")
    out = {}
    for name, arr in arrays.items():
        if arr.ndim == 0:
            arr = np.full(n, float(arr))
        if arr.shape != (n,):
            raise ShapeError(name, arr.shape, (n,))
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise NonFiniteError(name, bad)
        out[name] = np.array(arr, dtype=float)
    return n, out


def as_time(name: str, value: Any) -> float:
    """Return ``value`` as a finite float time in [s].

    Raises:
        ParameterError: If it is not a finite real number.
    """
    return as_real(name, value, "a finite time in [s]")




def to_json(arr: np.ndarray) -> list[float]:
    """A float array as a (nested) list of Python floats."""
    return np.asarray(arr, dtype=float).tolist()


def parse_steps(
    initial: Any, steps: Any, n: int | None = None, name: str = "steps"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate a piecewise-constant signal given as an initial value and steps.

    Args:
        initial: Value before the first step, scalar or ``(n,)``.
        steps: Sequence of ``(time [s], value)`` pairs, times non-decreasing;
            each value a scalar or ``(n,)``; the value holds from its time on.
        n: Required number of components; ``None`` infers it.
        name: Argument name for error messages.

    Returns:
        ``(initial (n,), times (S,), values (S, n))``.

    Raises:
        ParameterError: If a step is not a pair or the times decrease.
        ShapeError: If values do not share one length n.
        NonFiniteError: If an entry is NaN or infinite.
    """
    if isinstance(steps, (str, bytes, Mapping)):
        raise ParameterError(name, steps, "a sequence of (time, value) pairs")
    try:
        items = list(steps)
        pairs = [tuple(p) for p in items]
    except TypeError:
        raise ParameterError(name, steps, "a sequence of (time, value) pairs") from None
    for i, p in enumerate(pairs):
        if len(p) != 2 or isinstance(items[i], (str, bytes, Mapping)):
            raise ParameterError(f"{name}[{i}]", p, "a (time, value) pair")
    values = {"initial": initial}
    values.update({f"{name}[{i}].value": p[1] for i, p in enumerate(pairs)})
    n, arrays = broadcast_parameters(values, n)
    times = np.array([as_time(f"{name}[{i}].time", p[0]) for i, p in enumerate(pairs)])
    if times.size > 1 and np.any(np.diff(times) < 0):
        i = int(np.flatnonzero(np.diff(times) < 0)[0]) + 1
        raise ParameterError(
            f"{name}[{i}].time", float(times[i]),
            f"a time >= the previous step's time {float(times[i - 1])} s (non-decreasing)",
        )
    vals = np.array([arrays[f"{name}[{i}].value"] for i in range(len(pairs))]).reshape(-1, n)
    return arrays["initial"], times.reshape(-1), vals
