"""The controller interface every vsc controller implements."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from vsc._validation import as_array, check_plant, check_reference
from vsc.exceptions import ArgumentTypeError, ParameterError, ReferenceSmoothnessError


def _reference_n(ref) -> int:
    return int(getattr(ref, "n"))


def check_controller_arguments(plant, q_ref, k_ref, needs_q_ref: bool = True) -> None:
    """The kinds of a controller's (or the feedforward's) plant and references.

    Raises:
        ArgumentTypeError: If ``plant`` is not a plant (None, a robot name, an Arm), a
            reference is not a Reference, ``q_ref`` is None (when needed), or ``k_ref``
            is None while the plant's stiffness is variable.
    """
    check_plant(plant)
    check_reference("q_ref", q_ref, optional=not needs_q_ref)
    check_reference("k_ref", k_ref, optional=True)
    stiffness = getattr(plant, "stiffness", None)
    if (k_ref is None and stiffness is not None
            and getattr(stiffness, "has_stiffness_input", True)):
        raise ArgumentTypeError("k_ref", k_ref, f"a stiffness reference σ_d(t) [N m/rad]: "
                                f"the plant's {type(stiffness).__name__} has variable "
                                "stiffness (None is only for ConstantStiffness)")


def law_array(value, shape: tuple[int, ...]) -> np.ndarray:
    """A fresh writable C-contiguous float64 array of ``shape`` (one numba specialization).

    Args:
        value: A scalar or an array that broadcasts to ``shape``.
        shape: The shape.

    Returns:
        The copy, for a compiled law's bundle (:meth:`Controller.compiled_law`).
    """
    return np.array(np.broadcast_to(np.asarray(value, dtype=float), shape), order="C",
                    copy=True)


def stiffness_range_arrays(plant) -> tuple[np.ndarray, np.ndarray]:
    """The ends of the plant's stiffness range per joint, ``(n,)`` each [N m/rad].

    The feedforward's range check (``check_stiffness``) in a compiled law's bundle.
    """
    low, high = plant.stiffness.stiffness_range
    return law_array(low, (plant.n,)), law_array(high, (plant.n,))


def stiffness_command(plant, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The physical stiffness command τ_k of the arm at state x under input u.

    Args:
        plant: The arm.
        x: The state, ``(6n,)``.
        u: The input [τ; u_k], ``(2n,)``.

    Returns:
        The stiffness model's :meth:`~vsc.stiffness.StiffnessModel.stiffness_command`:
        for the direct model k = τ_k (eq. (6)) the k slot of x, since the dynamic
        extension's integrators hold τ_k there; for a constant stiffness zeros;
        otherwise u_k (the second-order model's τ_k, or τ_α + τ_β of an antagonistic
        joint), shape ``(n,)``.
    """
    command = getattr(plant.stiffness, "stiffness_command", None)
    if command is None:  # a duck-typed model without the capability: u_k
        return np.array(u[plant.n:], dtype=float)
    return command(x, u)


class Controller(ABC):
    """A state-feedback law u = κ(t, x) for a :class:`vsc.model.VariableStiffnessArm`.

    The input is u = [τ; u_k] (motor torques [N m] and the stiffness model's input,
    see :mod:`vsc.stiffness`), the state x = [q, q̇, θ, θ̇, s, ṡ].

    Args:
        plant: The arm to control.
        q_ref: Desired link positions q_d(t) [rad] (a :class:`vsc.references.Reference`
            with ``n`` components), or None for a controller that needs none.
        k_ref: Desired joint stiffness σ_d(t) [N m/rad], or None.

    Raises:
        ReferenceSmoothnessError: If a reference has fewer derivatives than the
            controller needs (``position_order``, ``stiffness_order``).
        ParameterError: If a reference has the wrong number of joints.
        ArgumentTypeError: If the plant is not one (None, a robot name, an Arm), a
            reference is not a Reference, q_ref is None, or k_ref is None for a plant
            of variable stiffness.
    """

    #: Highest derivative of q_d the law uses.
    position_order: int = 4
    #: Highest derivative of σ_d the law uses.
    stiffness_order: int = 2
    #: Short name, for the results file and the CLI.
    name: str = "controller"

    #: Whether the law needs a position reference (every controller of vsc does).
    needs_q_ref: bool = True

    def __init__(self, plant, q_ref=None, k_ref=None):
        check_controller_arguments(plant, q_ref, k_ref, self.needs_q_ref)
        self.plant = plant
        self.n = plant.n
        self.q_ref = q_ref
        self.k_ref = k_ref
        for label, ref, order in (("q_ref", q_ref, self.position_order),
                                  ("k_ref", k_ref, self.stiffness_order)):
            if ref is None:
                continue
            if _reference_n(ref) != self.n:
                raise ParameterError(label, f"a reference for {_reference_n(ref)} joints",
                                     f"a reference for the arm's {self.n} joints")
            have = int(getattr(ref, "smoothness"))
            if have < order:
                raise ReferenceSmoothnessError(
                    f"{label} ({type(ref).__name__}) for {type(self).__name__}", have, order)
        self._nan = np.full(self.n, np.nan)
        # a mixed arm's constant-stiffness joints have no stiffness reference (σ = k)
        inputs = getattr(getattr(plant, "stiffness", None), "stiffness_inputs", None)
        fixed = ~np.asarray(inputs(self.n), dtype=bool) if inputs is not None else None
        self._fixed = fixed if fixed is not None and fixed.any() else None

    def reference_derivatives(self, t: float) -> tuple[np.ndarray | None, np.ndarray | None]:
        """q_d and its derivatives ``(position_order+1, n)`` and σ_d likewise, at t [s]."""
        qd = self.q_ref.evaluate(t, self.position_order) if self.q_ref is not None else None
        kd = self.k_ref.evaluate(t, self.stiffness_order) if self.k_ref is not None else None
        return qd, kd

    def desired(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Desired q_d(t) [rad] and σ_d(t) [N m/rad]; NaN where there is no reference.

        On a mixed arm σ_d is NaN on the constant-stiffness joints (their k_ref entries are
        not used: their stiffness is their k).
        """
        qd = self.q_ref.evaluate(t, 0)[0] if self.q_ref is not None else self._nan
        kd = self.k_ref.evaluate(t, 0)[0] if self.k_ref is not None else self._nan
        if self._fixed is not None and self.k_ref is not None:
            kd = np.where(self._fixed, np.nan, kd)
        return qd, kd

    @abstractmethod
    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        """The input u = [τ; u_k] at time t [s] and state x, shape ``(2n,)``."""

    def checked_state(self, t: float, x: np.ndarray) -> np.ndarray:
        """The state a law is evaluated at, as a new float64 ``(6n,)`` array.

        Every ``__call__`` starts with it, so a wrong-length or non-finite state is named
        as such (not as a reshape error or a singular decoupling matrix).

        Args:
            t: Time in [s] (for the message).
            x: State ``[q, q̇, θ, θ̇, s, ṡ]``, shape ``(6n,)``.

        Raises:
            ShapeError: If x is not ``(6n,)``.
            NonFiniteError: If x has NaN or infinite entries.
            ParameterError: If x is not made of real numbers.
        """
        return as_array(f"state x at t = {float(t):.9g} s", x, (6 * self.n,))

    def compiled_law(self):
        """The constants of this law for the compiled loop (a numba NamedTuple), or None.

        Each controller with a compiled form returns its own bundle class;
        :func:`vsc.simulation._nb_control.nb_control` picks the law's kernel by that class
        (so numba compiles only the laws a run uses). The default, None, means the law
        has no compiled form (it runs on the Python backend only).
        """
        return None

    def tau_k(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The physical stiffness command τ_k for logging, shape ``(n,)``.

        For the direct model k = τ_k it is the k slot of the state (the output of
        the dynamic extension); otherwise it is u_k itself.
        """
        return stiffness_command(self.plant, x, u)

    def describe(self) -> dict:
        """JSON-able description for the results file."""
        out = {"name": self.name, "class": type(self).__name__}
        if self.q_ref is not None and hasattr(self.q_ref, "describe"):
            out["q_ref"] = self.q_ref.describe()
        if self.k_ref is not None and hasattr(self.k_ref, "describe"):
            out["k_ref"] = self.k_ref.describe()
        return out
