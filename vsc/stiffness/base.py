"""The stiffness-model base: a diagonal elastic transmission with a stiffness-side state.

Every joint i couples the link coordinate q_i to a motor-side coordinate θ_i through the
elastic torque φ_i = f(s_i) g(δ_i), δ_i = q_i − θ_i, where s_i is the stiffness-side
coordinate (the "k slot" of the state, eq. (8) of the paper). The controlled output is the
joint stiffness σ_i = ∂φ_i/∂q_i = f(s_i) g′(δ_i), and the stiffness side obeys
s̈ = β(q, θ, s, ṡ) + γ(q, θ, s, ṡ) u_k (eq. (17) of the paper, generalized as in eq. (41)).

Linear-spring models (:class:`LinearSpringModel`) have f(s) = s, g(δ) = δ, so s = k and
φ = K(q − θ) = Φk, eqs. (3)–(4).

All methods work elementwise on joint vectors of shape ``(n,)``; model parameters are
scalars (shared by every joint) or ``(n,)`` arrays (one per joint).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numba import njit

from vsc.exceptions import ParameterError, ShapeError, StiffnessRangeError
from vsc.stiffness.kernels import (
    broadcast_copies,
    column,
    evaluate_beta_gamma,
    evaluate_fg,
    evaluate_slots,
)
from vsc.stiffness.registry import SLOTS_OK, SLOTS_UNREACHABLE, kind_of

__all__ = ["StiffnessModel", "LinearSpringModel", "LinearSpringParams", "as_parameter",
           "linear_spring_fg", "linear_spring_solve_slots"]


def as_parameter(name: str, value: Any, *, positive: bool = False,
                 nonnegative: bool = False) -> np.ndarray:
    """Return a model parameter as a float64 array of shape ``(1,)`` or ``(n,)``.

    Args:
        name: The parameter's name, for the error message.
        value: A scalar or a 1-D sequence (one value per joint).
        positive: Whether every entry must be > 0.
        nonnegative: Whether every entry must be >= 0.

    Returns:
        A new 1-D float64 array (length 1 for a scalar).

    Raises:
        ParameterError: If the value is not a finite scalar or 1-D array, or breaks the sign
            requirement.
    """
    try:
        arr = np.atleast_1d(np.asarray(value, dtype=float)).copy()
    except (TypeError, ValueError) as exc:
        raise ParameterError(name, value, "a finite number or a 1-D array of them") from exc
    if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ParameterError(name, value, "a finite number or a non-empty 1-D array of them")
    if positive and np.any(arr <= 0.0):
        raise ParameterError(name, value, "> 0 for every joint")
    if nonnegative and np.any(arr < 0.0):
        raise ParameterError(name, value, ">= 0 for every joint")
    return arr


def _jsonable(arr: np.ndarray) -> float | list[float]:
    return float(arr[0]) if arr.size == 1 else [float(v) for v in arr]


class StiffnessModel(ABC):
    """A diagonal variable-stiffness transmission, one independent copy per joint.

    Subclasses implement :meth:`f`, :meth:`g`, :meth:`dynamics`, :meth:`solve_slots`,
    :meth:`parameters` and the range bounds; everything else follows from them.

    Attributes:
        kind: A short name of the model family (class attribute).
        inertia_factor: The factor c of the motor equation c B θ̈ + c D_m θ̇ − φ = τ
            (1 for one motor per joint; 2 for the antagonistic p-coordinate, eq. (40)).
    """

    kind: ClassVar[str] = "abstract"
    inertia_factor: ClassVar[float] = 1.0
    #: Whether the stiffness input u_k acts on the model (False for constant stiffness).
    has_stiffness_input: ClassVar[bool] = True
    #: Whether φ = s δ (a linear spring whose slot is the stiffness: s_d = σ_d, ṡ_d = σ̇_d).
    linear_spring: ClassVar[bool] = False
    #: The map scale c of every model built by its constructor (see :meth:`with_map_scale`).
    _map_scale: Any = 1.0

    # ------------------------------------------------------------------ compiled form
    def compiled_params(self, n: int) -> Any:
        """The numba parameter NamedTuple of this model for n joints, or None.

        None means the model has no compiled form (user callables, a user subclass, a
        user transmission; see :func:`vsc.stiffness.registry.kind_of`): simulations of
        it run on the Python path.

        Args:
            n: Number of joints (scalar parameters are broadcast to it).

        Returns:
            The parameter NamedTuple of the model's :class:`~vsc.stiffness.registry.
            StiffnessKind` (fresh ``(n,)`` float64 arrays), or None.
        """
        return None if kind_of(self) is None else self._compiled_params(n)

    def _compiled_params(self, n: int) -> Any:
        """The parameter NamedTuple for n joints, or None (override with a compiled form).

        Also used by the built-in models' own Python methods, which call their kernels;
        unlike :meth:`compiled_params` it does not ask the registry whether the instance's
        exact class is registered.
        """
        return None

    # ------------------------------------------------------------------ kernel calls
    # The built-in models' Python methods are thin wrappers around their njit kernels
    # (vectorised over joints and rows by vsc.stiffness.kernels); these helpers do the
    # shapes. A model whose _compiled_params is None (a user model) never reaches them.
    def _kernel_params(self, n: int) -> Any:
        """:meth:`_compiled_params` for n joints, built once per n (the constants are fixed)."""
        cache = self.__dict__.get("_kernel_cache")
        if cache is None or cache[0] != n:
            cache = (n, self._compiled_params(n))
            self.__dict__["_kernel_cache"] = cache
        return cache[1]

    def _joint_arrays(self, *arrays: Any) -> list[np.ndarray]:
        """The arguments broadcast together and against the per-joint parameters."""
        n = self.n
        first = arrays[0]
        if (isinstance(first, np.ndarray) and first.ndim == 1 and (n is None or first.shape
                                                                    == (n,))
                and all(isinstance(a, np.ndarray) and a.shape == first.shape
                        and a.dtype == np.float64 and a.flags.c_contiguous for a in arrays)):
            return list(arrays)  # already joint vectors of one shape (the kernels only read)
        extra = (np.empty(n),) if n is not None else ()
        return broadcast_copies(*arrays, *extra)[1][:len(arrays)]

    def _kernel_fg(self, s: Any, delta: Any) -> np.ndarray:
        """``(f, f′, f″, g, g′, g″, g‴)`` stacked, shape ``(7, *shape)``, from the kernel.

        A scalar ``s`` or ``delta`` (0, for f or g alone) is broadcast against the other.
        """
        s = np.asarray(s, dtype=float)
        delta = np.asarray(delta, dtype=float)
        if s.ndim == 1 and s.shape[0] > 1 and delta.ndim == 0:
            delta = np.full(s.shape, float(delta))
        elif delta.ndim == 1 and delta.shape[0] > 1 and s.ndim == 0:
            s = np.full(delta.shape, float(s))
        if s.ndim == 1 and s.shape == delta.shape and s.shape[0] > 1:
            return evaluate_fg(self._kernel_params, s, delta)  # one joint vector
        return evaluate_fg(self._kernel_params, *self._joint_arrays(s, delta))

    def _kernel_beta_gamma(self, delta: Any, s: Any, ds: Any) -> np.ndarray:
        """``(β, γ)`` stacked, shape ``(2, *shape)``, from the kernel."""
        delta = np.asarray(delta, dtype=float)
        s = np.asarray(s, dtype=float)
        ds = np.asarray(ds, dtype=float)
        if s.ndim == 1 and s.shape[0] > 1 and s.shape == delta.shape == ds.shape:
            return evaluate_beta_gamma(self._kernel_params, delta, s, ds)
        return evaluate_beta_gamma(self._kernel_params, *self._joint_arrays(delta, s, ds))

    def _kernel_slots(self, q: np.ndarray, phi: np.ndarray,
                      sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(θ, s)`` from the kernel's slot solve; :meth:`slots_error` for the first failure."""
        status, (delta, s, low) = evaluate_slots(self._kernel_params,
                                                 *self._joint_arrays(phi, sigma))
        bad = np.flatnonzero(status)
        if bad.size:
            i = int(bad[0])
            raise self.slots_error(i, float(sigma[i]), float(low.flat[i]), float(phi[i]))
        return q - delta, s

    # ------------------------------------------------------------------ capabilities
    #: Which exact linearization applies to the arm (Table II of the paper): "static"
    #: (u_k enters s̈ directly, law (23)) or "dynamic" (k = τ_k is algebraic and needs the
    #: dynamic extension of Sec. IV-B, law (30); :class:`~vsc.stiffness.DirectStiffness`).
    linearization: ClassVar[str] = "static"

    # per-joint views of the capabilities (one model: the same on every joint; a mixed arm,
    # vsc.stiffness.PerJointStiffness, answers joint by joint)
    def stiffness_inputs(self, n: int) -> np.ndarray:
        """Which joints' stiffness input u_k acts, ``(n,)`` bool (:attr:`has_stiffness_input`).

        Args:
            n: Number of joints.
        """
        return np.full(n, bool(self.has_stiffness_input))

    def rigid_joints(self, n: int) -> np.ndarray:
        """Which joints are rigid (no spring: :class:`~vsc.stiffness.rigid.RigidJoint`), ``(n,)``.

        Args:
            n: Number of joints.
        """
        return np.zeros(n, dtype=bool)

    def joint_stiffness_kinds(self, n: int) -> tuple[str, ...]:
        """Per joint, what its stiffness is: "variable" (u_k acts on it) or "elastic".

        An "elastic" joint has a spring whose stiffness no input changes (series-elastic,
        :class:`~vsc.stiffness.ConstantStiffness`). The results' meta records this list
        (``meta["plant"]["joint_stiffness_kinds"]``) and the 3-D viewer draws the two kinds
        apart; a third kind, "rigid" (no spring), is accepted there for arms that have one.

        Args:
            n: Number of joints.
        """
        return tuple("variable" if acts else "elastic" for acts in self.stiffness_inputs(n))

    def inertia_factors(self, n: int) -> np.ndarray:
        """The factor c of each joint's motor equation c B θ̈ + c D_m θ̇ − φ = τ, ``(n,)``.

        Args:
            n: Number of joints.
        """
        return column(self.inertia_factor, n)

    def joint_linearizations(self, n: int) -> tuple[str, ...]:
        """Each joint's :attr:`linearization` ("static" or "dynamic"), length n.

        Args:
            n: Number of joints.
        """
        return (str(self.linearization),) * n

    def fixed_slot(self, n: int) -> np.ndarray:
        """The s slot of the joints whose stiffness is fixed, NaN where u_k acts, ``(n,)``.

        A joint without stiffness input (constant stiffness) keeps its slot at this value
        (k for :class:`~vsc.stiffness.ConstantStiffness`); the inverse dynamics read it
        instead of a stiffness reference.

        Args:
            n: Number of joints.
        """
        return np.full(n, np.nan)

    def stiffness_command(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The physical stiffness command τ_k at state x under input u, for logging.

        The default is u_k itself (the second-order model's τ_k, or τ_α + τ_β of an
        antagonistic joint).

        Args:
            x: The state ``(..., 6n)`` (rows of states allowed).
            u: The input [τ; u_k] ``(..., 2n)``.

        Returns:
            τ_k, shape ``(..., n)`` (a new array).
        """
        u = np.asarray(u, dtype=float)
        n = u.shape[-1] // 2
        return np.array(u[..., n:], dtype=float)

    def slots_error(self, joint: int, sigma: float, low: float,
                    phi: float) -> StiffnessRangeError:
        """The error of an unreachable (φ, σ) in :meth:`solve_slots` (and its compiled form).

        Args:
            joint: The joint's index.
            sigma: The stiffness asked for [N m/rad].
            low: The bound the ``solve_slots`` kernel reported.
            phi: The elastic torque asked for [N m].

        Returns:
            A :class:`~vsc.exceptions.StiffnessRangeError` with the model's valid range.
        """
        lo, hi = (np.atleast_1d(np.asarray(b, dtype=float)) for b in self.stiffness_range)
        return StiffnessRangeError(joint, sigma, lo[joint if lo.size > 1 else 0],
                                   hi[joint if hi.size > 1 else 0])

    def with_actuator_scale(self, inertia: Any, damping: Any) -> StiffnessModel:
        """This model with its own actuators' inertia and damping scaled (a perturbed plant).

        The default returns the model itself: it holds no actuator constants (the motors'
        are in :class:`vsc.model.VsaParameters`). A model that does (an antagonistic
        joint's B and D_m) rebuilds itself with them times the factors.

        Args:
            inertia: Factor of the actuator inertia, per joint ``(n,)``.
            damping: Factor of the actuator damping, per joint ``(n,)``.

        Returns:
            A model (possibly ``self``).
        """
        return self

    # ------------------------------------------------------------------ scenarios
    #: Whether the model's stiffness range defaults to the arm's VSA file's; a scenario's
    #: ``stiffness_min``/``stiffness_max`` then narrow the arm's range as well.
    uses_vsa_range: ClassVar[bool] = True
    #: Other names a scenario's ``[stiffness] model`` may use for this model.
    scenario_aliases: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def scenario_keys(cls, table: dict[str, Any]) -> dict[str, Any]:
        """The keys of a scenario's ``[stiffness]`` table (besides ``model``) and their rules.

        Args:
            table: The table as read (a rule may depend on another key, e.g. the
                antagonistic joint's transmission).

        Returns:
            key → ``"positive"``, ``"nonnegative"`` or ``"number"`` (a finite number or a
            per-joint list of them with that sign), or a tuple of valid strings (its first
            entry is the default).
        """
        return {}

    @classmethod
    def from_scenario(cls, spec: dict[str, Any], params: Any) -> StiffnessModel:
        """The model of a checked scenario ``[stiffness]`` table.

        Args:
            spec: The table's values (without ``model``), checked by :meth:`scenario_keys`.
            params: The arm's :class:`vsc.model.VsaParameters` (the defaults).

        Raises:
            ParameterError: If the model cannot be built from a scenario, or a value is
                invalid.
        """
        raise ParameterError("stiffness.model", cls.kind, "a model with scenario support")

    # ------------------------------------------------------------------ map scale
    @property
    def map_scale(self) -> np.ndarray:
        """The factor c of the stiffness map, shape ``(1,)`` or ``(n,)`` (a read-only copy).

        The model's f(s) is c times the one its constants describe, so φ = c f g and
        σ = c f g′; g and the stiffness-side dynamics (β, γ) are unchanged. It is 1 unless
        the model was made by :meth:`with_map_scale`.
        """
        out = np.atleast_1d(np.array(self._map_scale, dtype=float))
        out.flags.writeable = False
        return out

    def with_map_scale(self, scale: Any) -> StiffnessModel:
        """A copy of this model whose stiffness map is scaled by c (springs off the data sheet).

        The copy models springs whose stiffness constant differs from the data sheet while
        the stiffness mechanism is as modelled: its f(s), f′(s), f″(s) are c times this
        model's, so the elastic torque is c φ(δ, s) and the joint stiffness c σ(δ, s); g
        and the stiffness-side dynamics β, γ (a preload mechanism's reaction, an
        antagonistic joint's load h) are unchanged, and so the scaled model is in general
        no longer conservative. Its valid stiffness range is c times this one's (the
        device's true σ = c σ); :meth:`solve_slots` inverts the scaled maps (it solves the
        nominal maps for φ/c and σ/c). Scales compose: ``m.with_map_scale(a)
        .with_map_scale(b)`` has c = a b.

        Args:
            scale: c, a number (every joint) or one number per joint, finite and > 0.

        Returns:
            A shallow copy of this model (same class, shared constants) with the new scale.

        Raises:
            ParameterError: If c is not finite and > 0, or its length differs from the
                model's per-joint parameters.
        """
        import copy

        c = as_parameter("stiffness", scale, positive=True) * self._map_scale
        n = self.n
        if c.size > 1 and n is not None and c.size != n:
            raise ParameterError("stiffness", _jsonable(c),
                                 f"a number or {n} numbers (one per joint)")
        out = copy.copy(self)
        out._map_scale = c
        out.__dict__.pop("_kernel_cache", None)
        return out

    def _scaled(self, fv: np.ndarray, fp: np.ndarray,
                fpp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = self._map_scale
        return fv * c, fp * c, fpp * c

    # ------------------------------------------------------------------ transmission
    @abstractmethod
    def f(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stiffness factor and its first two derivatives at s.

        Args:
            s: Stiffness-side coordinates, shape ``(n,)``.

        Returns:
            ``(f, f′, f″)``, each of shape ``(n,)``.
        """

    @abstractmethod
    def g(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Deflection function and its first three derivatives at δ.

        Args:
            delta: Deflections δ = q − θ in [rad], shape ``(n,)``.

        Returns:
            ``(g, g′, g″, g‴)``, each of shape ``(n,)``.
        """

    def elastic_torque(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Elastic torque φ = f(s) g(q − θ) acting on the links in [N m], eqs. (3), (39).

        Args:
            q: Link positions in [rad], shape ``(n,)``.
            theta: Motor-side coordinates in [rad], shape ``(n,)``.
            s: Stiffness-side coordinates, shape ``(n,)``.

        Returns:
            φ, shape ``(n,)``.
        """
        q, theta, s = self._same_shape(q=q, theta=theta, s=s)
        return self.f(s)[0] * self.g(q - theta)[0]

    def joint_stiffness(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Joint stiffness σ = ∂φ/∂q = f(s) g′(q − θ) in [N m/rad].

        Args:
            q: Link positions in [rad], shape ``(n,)``.
            theta: Motor-side coordinates in [rad], shape ``(n,)``.
            s: Stiffness-side coordinates, shape ``(n,)``.

        Returns:
            σ, shape ``(n,)``.
        """
        q, theta, s = self._same_shape(q=q, theta=theta, s=s)
        return self.f(s)[0] * self.g(q - theta)[1]

    # ------------------------------------------------------------------ stiffness side
    @abstractmethod
    def dynamics(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray,
                 ds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Drift and input gain of the stiffness side, s̈ = β + γ u_k (eq. (17)).

        Args:
            q: Link positions in [rad], shape ``(n,)``.
            theta: Motor-side coordinates in [rad], shape ``(n,)``.
            s: Stiffness-side coordinates, shape ``(n,)``.
            ds: Their rates, shape ``(n,)``.

        Returns:
            ``(beta, gamma)``, each of shape ``(n,)``.
        """

    # ------------------------------------------------------------------ range
    @property
    @abstractmethod
    def stiffness_range(self) -> tuple[np.ndarray, np.ndarray]:
        """The valid joint stiffness ``(low, high)`` in [N m/rad], arrays broadcastable to (n,)."""

    def check_stiffness(self, sigma: np.ndarray, time: float | None = None,
                        joint_names: tuple[str, ...] | None = None) -> None:
        """Raise if a joint stiffness is not positive or leaves :attr:`stiffness_range`.

        Args:
            sigma: Joint stiffness in [N m/rad], shape ``(n,)``.
            time: The time in [s], reported in the error.
            joint_names: Names to report instead of joint indices.

        Raises:
            StiffnessRangeError: For the first joint whose stiffness is ≤ 0, non-finite or
                outside ``[low, high]``.
        """
        sigma = np.atleast_1d(np.asarray(sigma, dtype=float))
        low, high = self.stiffness_range
        low = np.broadcast_to(low, sigma.shape)
        high = np.broadcast_to(high, sigma.shape)
        bad = ~np.isfinite(sigma) | (sigma <= 0.0) | (sigma < low) | (sigma > high)
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            joint = joint_names[i] if joint_names is not None else i
            raise StiffnessRangeError(joint, sigma[i], low[i], high[i], time=time)

    # ------------------------------------------------------------------ inverse map
    @abstractmethod
    def solve_slots(self, q: np.ndarray, phi: np.ndarray,
                    sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The θ and s that give elastic torque φ and joint stiffness σ at link position q.

        Args:
            q: Link positions in [rad], shape ``(n,)``.
            phi: Desired elastic torques in [N m], shape ``(n,)``.
            sigma: Desired joint stiffness in [N m/rad], shape ``(n,)``.

        Returns:
            ``(theta, s)``, each of shape ``(n,)``.

        Raises:
            StiffnessRangeError: If some (φ, σ) cannot be produced by the transmission.
        """

    # ------------------------------------------------------------------ energy
    def elastic_potential(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Elastic potential U(δ, s) per joint in [J], with ∂U/∂q = φ.

        Args:
            q: Link positions in [rad], shape ``(n,)``.
            theta: Motor-side coordinates in [rad], shape ``(n,)``.
            s: Stiffness-side coordinates, shape ``(n,)``.

        Returns:
            U per joint, shape ``(n,)``.
        """
        raise NotImplementedError(f"{type(self).__name__} defines no elastic potential")

    def stiffness_kinetic_energy(self, s: np.ndarray, ds: np.ndarray) -> np.ndarray:
        """Kinetic energy of the stiffness-adjusting side per joint in [J].

        The default is zero: the model carries no inertia on the stiffness side.

        Args:
            s: Stiffness-side coordinates, shape ``(n,)``.
            ds: Their rates, shape ``(n,)``.

        Returns:
            Kinetic energy per joint, shape ``(n,)``.
        """
        return np.zeros(np.shape(ds))

    # ------------------------------------------------------------------ decoupling
    def decoupling_determinant(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray,
                               ds: np.ndarray | None = None) -> np.ndarray:
        """Per-joint factor of the determinant of the decoupling matrix of (q, σ).

        Differentiating φ and σ twice, the inputs enter as
        φ̈ ∋ −σ τ/(cB) + f′ g γ u_k and σ̈ ∋ −f g″ τ/(cB) + f′ g′ γ u_k, so the 2×2 block
        of joint i has determinant −γ f f′ (g′² − g g″)/(cB). This method returns
        γ f f′ (g′² − g g″) (the part that does not depend on the motor inertia);
        the decoupling matrix is singular where it vanishes.

        Args:
            q: Link positions in [rad], shape ``(n,)``.
            theta: Motor-side coordinates in [rad], shape ``(n,)``.
            s: Stiffness-side coordinates, shape ``(n,)``.
            ds: Their rates (zeros if omitted), shape ``(n,)``.

        Returns:
            γ f f′ (g′² − g g″), shape ``(n,)``.
        """
        q, theta, s = self._same_shape(q=q, theta=theta, s=s)
        ds = np.zeros_like(s) if ds is None else np.asarray(ds, dtype=float)
        fv, fp, _ = self.f(s)
        gv, gp, gpp, _ = self.g(q - theta)
        _, gamma = self.dynamics(q, theta, s, ds)
        return gamma * fv * fp * (gp * gp - gv * gpp)

    def decoupling_singular(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray,
                            ds: np.ndarray | None = None, rtol: float = 1e-9) -> np.ndarray:
        """Which joints have a singular position/stiffness decoupling block.

        A joint is singular where ``|γ f f′ (g′² − g g″)|`` is below ``rtol`` times the
        scale ``|γ| f² g′² / max(|s|, 1)`` of its terms (and wherever γ = 0, since then u_k
        cannot act on the stiffness).

        Args:
            q: Link positions in [rad], shape ``(n,)``.
            theta: Motor-side coordinates in [rad], shape ``(n,)``.
            s: Stiffness-side coordinates, shape ``(n,)``.
            ds: Their rates (zeros if omitted), shape ``(n,)``.
            rtol: Relative threshold.

        Returns:
            Boolean array, shape ``(n,)``.
        """
        q, theta, s = self._same_shape(q=q, theta=theta, s=s)
        ds = np.zeros_like(s) if ds is None else np.asarray(ds, dtype=float)
        det = self.decoupling_determinant(q, theta, s, ds)
        fv = self.f(s)[0]
        gp = self.g(q - theta)[1]
        _, gamma = self.dynamics(q, theta, s, ds)
        scale = np.abs(gamma) * fv * fv * gp * gp / np.maximum(np.abs(s), 1.0)
        return (np.abs(det) <= rtol * scale) | (gamma == 0.0)

    # ------------------------------------------------------------------ meta
    @property
    def n(self) -> int | None:
        """Number of joints fixed by per-joint parameters, or None if all are scalars."""
        sizes = {v.size for v in vars(self).values()
                 if isinstance(v, np.ndarray) and v.ndim == 1 and v.size > 1}
        return sizes.pop() if len(sizes) == 1 else None

    @abstractmethod
    def parameters(self) -> dict[str, Any]:
        """The model's kind and parameters as a JSON-able dict."""

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.parameters().items() if k != "kind")
        return f"{type(self).__name__}({args})"

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _same_shape(**arrays: Any) -> tuple[np.ndarray, ...]:
        out = tuple(np.asarray(a, dtype=float) for a in arrays.values())
        shape = out[0].shape
        for name, arr in zip(arrays, out):
            if arr.shape != shape:
                raise ShapeError(name, arr.shape, shape)
        return out

    def _check_sizes(self, *params: np.ndarray) -> None:
        sizes = {p.size for p in params if p.size > 1}
        if len(sizes) > 1:
            raise ParameterError("per-joint parameters", sorted(sizes),
                                 "arrays of one common length n (or scalars)")


class LinearSpringParams(NamedTuple):
    """Compiled parameters of a plain linear spring (f = c s, g = δ), per joint ``(n,)``.

    The parameters of :class:`~vsc.stiffness.DirectStiffness`; every
    :class:`LinearSpringModel` evaluates its f and g with them.

    Attributes:
        scale: Map scale c.
    """

    scale: np.ndarray


@njit(cache=True, error_model="numpy")
def linear_spring_fg(p: Any, i: int, s: float,
                     delta: float) -> tuple[float, float, float, float, float, float, float]:
    """Kernel ``fg`` of a linear spring: f = c s, f′ = c, f″ = 0; g = δ, g′ = 1, g″ = g‴ = 0.

    ``p`` is any parameter NamedTuple with the map scale c in its field ``scale``.
    """
    m = p.scale[i]
    return (s * m, m, 0.0, delta, 1.0, 0.0, 0.0)


@njit(cache=True, error_model="numpy")
def linear_spring_solve_slots(p: Any, i: int, phi: float,
                              sigma: float) -> tuple[int, float, float, float]:
    """Kernel ``solve_slots`` of a linear spring: δ = φ/σ, s = σ/c (unreachable if σ ≤ 0)."""
    if not sigma > 0.0:
        return SLOTS_UNREACHABLE, 0.0, 0.0, 0.0
    return SLOTS_OK, phi / sigma, sigma / p.scale[i], 0.0


class LinearSpringModel(StiffnessModel):
    """A linear spring of variable stiffness: f(s) = s, g(δ) = δ, so s = k and φ = Φk.

    Eqs. (3)–(4) of the paper. The joint stiffness σ equals the slot value k.

    Args:
        stiffness_min: Lowest valid stiffness in [N m/rad] (scalar or per joint).
        stiffness_max: Highest valid stiffness in [N m/rad] (scalar or per joint).

    Raises:
        ParameterError: Unless 0 < stiffness_min <= stiffness_max.
    """

    linear_spring: ClassVar[bool] = True

    def __init__(self, stiffness_min: Any = 13.2, stiffness_max: Any = 400.0):
        self.stiffness_min = as_parameter("stiffness_min", stiffness_min, positive=True)
        self.stiffness_max = as_parameter("stiffness_max", stiffness_max, positive=True)
        self._check_sizes(self.stiffness_min, self.stiffness_max)
        if np.any(self.stiffness_min > self.stiffness_max):
            raise ParameterError("stiffness_max", _jsonable(self.stiffness_max),
                                 f">= stiffness_min = {_jsonable(self.stiffness_min)}")

    def f(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stiffness factor c s (so s = k; c = :attr:`map_scale`), with f′ = c, f″ = 0."""
        out = self._kernel_fg(s, 0.0)
        return out[0], out[1], out[2]

    def g(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Deflection function δ, with g′ = 1, g″ = g‴ = 0."""
        out = self._kernel_fg(0.0, delta)
        return out[3], out[4], out[5], out[6]

    def _compiled_params(self, n: int) -> Any:
        return LinearSpringParams(column(self._map_scale, n))

    def elastic_torque(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Elastic torque φ = k (q − θ) in [N m], eqs. (3)–(4)."""
        q, theta, s = self._same_shape(q=q, theta=theta, s=s)
        return self.f(s)[0] * (q - theta)

    def joint_stiffness(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Joint stiffness σ = k in [N m/rad] (c k for a scaled map)."""
        q, theta, s = self._same_shape(q=q, theta=theta, s=s)
        return self.f(s)[0]

    @property
    def stiffness_range(self) -> tuple[np.ndarray, np.ndarray]:
        """``(stiffness_min, stiffness_max)`` in [N m/rad] (times the map scale c)."""
        return self.stiffness_min * self._map_scale, self.stiffness_max * self._map_scale

    def solve_slots(self, q: np.ndarray, phi: np.ndarray,
                    sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """θ = q − φ/σ, s = σ/c (closed form; c = :attr:`map_scale`).

        Args:
            q: Link positions in [rad], shape ``(n,)``.
            phi: Desired elastic torques in [N m], shape ``(n,)``.
            sigma: Desired joint stiffness in [N m/rad], shape ``(n,)``.

        Returns:
            ``(theta, s)``.

        Raises:
            StiffnessRangeError: If some σ ≤ 0.
        """
        q, phi, sigma = self._same_shape(q=q, phi=phi, sigma=sigma)
        return self._kernel_slots(q, phi, sigma)

    def elastic_potential(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """U = ½ c k δ² in [J] (at fixed k; the potential of a constant spring)."""
        q, theta, s = self._same_shape(q=q, theta=theta, s=s)
        delta = q - theta
        return 0.5 * self.f(s)[0] * delta * delta

    def _range_parameters(self) -> dict[str, Any]:
        return {"stiffness_min": _jsonable(self.stiffness_min),
                "stiffness_max": _jsonable(self.stiffness_max)}
