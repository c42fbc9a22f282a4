"""Gains of the outer linear loop (Sec. IV-C and Sec. V of the paper).

After feedback linearization every joint is two chains of integrators,
q⁽⁴⁾ = v_q and σ̈ = v_k. The outer loop (31)–(32) closes each chain with a
static feedback, so the tracking error e = y_d − y obeys

    e⁽⁴⁾ + P_q3 e⁽³⁾ + P_q2 ë + P_q1 ė + P_q0 e = 0        (33)
    ë + P_k1 ė + P_k0 e = 0                                  (34)

Gains come either from poles (pole placement) or from a continuous algebraic
Riccati equation (CARE, i.e. LQR) with a diagonal state weight, as in Sec. V.

The CARE weight convention
--------------------------
With Q = diag(w, 0, ..., 0) on a chain of m integrators and input weight R,
the LQR gains are those of a Butterworth polynomial of radius (w/R)^(1/2m):
P_0 = sqrt(w/R). The paper's Sec. V gains (P_q0..P_q3 = 3162.3, 1101.9,
192.0, 19.6; P_k0, P_k1 = 316.2, 25.1) are exactly the LQR gains for
w/R = 1e7 (position) and 1e5 (stiffness), ten times the ratios of Table I
(w_q = 1e6, w_k = 1e4, w_τ = 1). Read literally (``convention="standard"``,
Q = diag(w), R = w_τ), Table I gives 1000, 464.7, 108.0, 14.7 and 100, 14.1.
``convention="paper"`` uses R = w_τ / 10, the one reading that reproduces
every printed gain to its last digit; the paper prints no reason for the
factor, so vsc names it rather than hiding it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from vsc._validation import as_int, as_real
from vsc.exceptions import GainError, ParameterError

#: Table I of the paper: position error weight w_q [rad⁻¹].
PAPER_WQ = 1e6
#: Table I of the paper: stiffness error weight w_k [rad N⁻¹ m⁻¹].
PAPER_WK = 1e4
#: Table I of the paper: actuator torque weight w_τ [N⁻¹ m⁻¹].
PAPER_WTAU = 1.0
#: The input-weight divisor that the "paper" convention applies (see module docstring).
PAPER_INPUT_WEIGHT_DIVISOR = 10.0

CONVENTIONS = ("paper", "standard")


def _chain_poles(coefficients: np.ndarray) -> np.ndarray:
    """Closed-loop poles of e⁽ᵐ⁾ + c_{m-1} e⁽ᵐ⁻¹⁾ + ... + c_0 e = 0."""
    return np.roots(np.concatenate(([1.0], coefficients[::-1])))


@dataclass(frozen=True)
class OuterLoopGains:
    """Diagonal gains of the outer loop, eqs. (31)–(35).

    Attributes:
        position: Shape ``(n, 4)``; row j is [P_q0, P_q1, P_q2, P_q3] of joint j,
            in [s⁻⁴], [s⁻³], [s⁻²], [s⁻¹].
        stiffness: Shape ``(n, 2)``; row j is [P_k0, P_k1] of joint j, in [s⁻²], [s⁻¹].
        method: How the gains were obtained (free text, for the results file).
        rigid: Shape ``(n, 2)``: row j is [K_p, K_d] of joint j if it is rigid (its output
            has relative degree 2: ë + K_d ė + K_p e = 0), in [s⁻²], [s⁻¹]; None: each
            joint's two dominant position poles (:meth:`rigid_position`).
    """

    position: np.ndarray
    stiffness: np.ndarray
    method: str = "given"
    rigid: np.ndarray | None = None

    def __post_init__(self):
        pos = np.atleast_2d(np.asarray(self.position, dtype=float))
        stf = np.atleast_2d(np.asarray(self.stiffness, dtype=float))
        if pos.ndim != 2 or pos.shape[1] != 4:
            raise ParameterError("position gains", pos.shape, "an array of shape (n, 4)")
        if stf.ndim != 2 or stf.shape[1] != 2:
            raise ParameterError("stiffness gains", stf.shape, "an array of shape (n, 2)")
        if pos.shape[0] != stf.shape[0]:
            raise ParameterError(
                "gains", (pos.shape, stf.shape), "position and stiffness gains for the same n"
            )
        for name, gains in (("position", pos), ("stiffness", stf)):
            if not np.all(np.isfinite(gains)):
                raise ParameterError(f"{name} gains", gains.tolist(), "finite numbers")
            for j, row in enumerate(gains):
                poles = _chain_poles(row)
                if not np.all(poles.real < 0.0):
                    raise GainError(f"{name} (joint {j})", poles)
        pos.setflags(write=False)
        stf.setflags(write=False)
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "stiffness", stf)
        if self.rigid is not None:
            rig = np.atleast_2d(np.asarray(self.rigid, dtype=float))
            if rig.shape != (pos.shape[0], 2) or not np.all(np.isfinite(rig)):
                raise ParameterError("rigid gains", rig.tolist(),
                                     f"finite numbers of shape ({pos.shape[0]}, 2)")
            for j, row in enumerate(rig):
                poles = _chain_poles(row)
                if not np.all(poles.real < 0.0):
                    raise GainError(f"rigid (joint {j})", poles)
            rig.setflags(write=False)
            object.__setattr__(self, "rigid", rig)

    def rigid_position(self) -> np.ndarray:
        """[K_p, K_d] per joint for a rigid joint's order-2 error chain, ``(n, 2)``.

        :attr:`rigid` if given; else each joint's two dominant position poles (smallest
        magnitude; among equal magnitudes the best damped, a conjugate pair kept
        together): a rigid joint's error has the slow part of the poles its elastic
        neighbours' errors have (the paper's Butterworth gains give the pair at ±22.5°).
        """
        if self.rigid is not None:
            return np.array(self.rigid)
        out = np.empty((self.n, 2))
        for j, row in enumerate(self.position):
            poles = _chain_poles(row)
            order = sorted(poles, key=lambda p: (round(abs(p), 9), abs(p.imag)))
            first = order[0]
            tol = 1e-9 * max(1.0, abs(first))
            if abs(first.imag) > tol:
                pair = [first, np.conj(first)]
            else:
                pair = [first, next(p for p in order[1:] if abs(p.imag) <= tol)]
            out[j] = gains_from_poles(pair)
        return out

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.position.shape[0]

    def poles(self) -> tuple[np.ndarray, np.ndarray]:
        """Closed-loop error poles [rad/s]: arrays ``(n, 4)`` and ``(n, 2)``."""
        return (
            np.array([_chain_poles(row) for row in self.position]),
            np.array([_chain_poles(row) for row in self.stiffness]),
        )

    def for_joints(self, n: int) -> OuterLoopGains:
        """The same gains for ``n`` joints (broadcast from one row if there is one)."""
        if self.n == n:
            return self
        if self.n != 1:
            raise ParameterError("gains", f"for {self.n} joints", f"gains for 1 or {n} joints")
        return OuterLoopGains(
            np.repeat(self.position, n, axis=0), np.repeat(self.stiffness, n, axis=0), self.method,
            None if self.rigid is None else np.repeat(self.rigid, n, axis=0)
        )

    def describe(self) -> dict:
        """JSON-able description for the results file."""
        return {
            "method": self.method,
            "position": self.position.tolist(),
            "stiffness": self.stiffness.tolist(),
        }


def gains_from_poles(poles: Sequence[complex]) -> np.ndarray:
    """Coefficients [c_0, ..., c_{m-1}] of the monic polynomial with these roots.

    Args:
        poles: The m desired closed-loop poles [rad/s]; complex ones must come in
            conjugate pairs.

    Returns:
        The gains, lowest order first (P_0 multiplies the error itself).

    Raises:
        GainError: If a pole has a real part ≥ 0.
        ParameterError: If complex poles are not in conjugate pairs.
    """
    p = np.asarray(poles, dtype=complex).ravel()
    if p.size == 0:
        raise ParameterError("poles", list(poles), "a non-empty list")
    if not np.all(p.real < 0):
        raise GainError("requested", p)
    coeffs = np.poly(p)
    if np.max(np.abs(coeffs.imag)) > 1e-9 * max(1.0, np.max(np.abs(coeffs.real))):
        raise ParameterError("poles", p.tolist(), "real, or complex in conjugate pairs")
    return coeffs.real[1:][::-1].copy()


def pole_placement_gains(
    n: int,
    position_poles: Sequence[complex] | np.ndarray,
    stiffness_poles: Sequence[complex] | np.ndarray,
) -> OuterLoopGains:
    """Gains that put the tracking-error poles where asked, eqs. (33)–(34).

    Args:
        n: Number of joints.
        position_poles: Four poles [rad/s] for every joint, or shape ``(n, 4)`` per joint.
        stiffness_poles: Two poles [rad/s] for every joint, or shape ``(n, 2)`` per joint.

    Returns:
        The gains.

    Raises:
        GainError: If a pole is not in the open left half plane.
        ParameterError: If the number of poles is wrong.
    """
    n = as_int("n", n, 1)
    poles = {}
    for name, value in (("position_poles", position_poles), ("stiffness_poles", stiffness_poles)):
        try:
            poles[name] = np.atleast_2d(np.asarray(value, dtype=complex))
        except (TypeError, ValueError):
            raise ParameterError(name, value, "numbers (complex poles in [rad/s])") from None
    pos, stf = poles["position_poles"], poles["stiffness_poles"]
    if pos.shape[-1] != 4 or pos.shape[0] not in (1, n):
        raise ParameterError("position_poles", pos.shape, f"4 poles, or shape ({n}, 4)")
    if stf.shape[-1] != 2 or stf.shape[0] not in (1, n):
        raise ParameterError("stiffness_poles", stf.shape, f"2 poles, or shape ({n}, 2)")
    pos = np.broadcast_to(pos, (n, 4))
    stf = np.broadcast_to(stf, (n, 2))
    return OuterLoopGains(
        np.array([gains_from_poles(row) for row in pos]),
        np.array([gains_from_poles(row) for row in stf]),
        method="pole placement",
    )


def lqr_chain_gains(order: int, state_weight: float, input_weight: float) -> np.ndarray:
    """LQR gains of a chain of ``order`` integrators, weight on the first state only.

    Solves the CARE for A = shift matrix, B = e_m, Q = diag(w, 0, ..., 0), R = r.

    Args:
        order: Length m of the integrator chain (4 for positions, 2 for stiffness).
        state_weight: w > 0, the weight on the error itself.
        input_weight: r > 0, the weight on the chain's input.

    Returns:
        Gains [P_0, ..., P_{m-1}], lowest order first.

    Raises:
        ParameterError: If a weight is not positive and finite.
    """
    for name, w in (("state weight", state_weight), ("input weight", input_weight)):
        w = as_real(name, w, "a finite number > 0")
        if not w > 0:
            raise ParameterError(name, w, "a finite number > 0")
    A = np.eye(order, k=1)
    B = np.zeros((order, 1))
    B[-1, 0] = 1.0
    Q = np.zeros((order, order))
    Q[0, 0] = state_weight
    R = np.array([[input_weight]])
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    return (B.T @ P / input_weight).ravel()


def care_gains(
    n: int,
    w_q: float = PAPER_WQ,
    w_k: float = PAPER_WK,
    w_tau: float = PAPER_WTAU,
    convention: str = "paper",
) -> OuterLoopGains:
    """Outer-loop gains from the CARE with diagonal weights, as in Sec. V.

    Args:
        n: Number of joints.
        w_q: Position error weight [rad⁻¹] (Table I: 1e6).
        w_k: Stiffness error weight [rad N⁻¹ m⁻¹] (Table I: 1e4).
        w_tau: Actuator torque weight [N⁻¹ m⁻¹] (Table I: 1).
        convention: ``"paper"`` (input weight w_τ/10, reproduces the printed gains)
            or ``"standard"`` (input weight w_τ); see the module docstring.

    Returns:
        Identical gains for every joint.

    Raises:
        ParameterError: If a weight is not positive or the convention is unknown.
    """
    n = as_int("n", n, 1)
    if convention not in CONVENTIONS:
        raise ParameterError("convention", convention, f"one of {CONVENTIONS}")
    w_q, w_k, w_tau = (as_real(name, w, "a finite number > 0")
                       for name, w in (("w_q", w_q), ("w_k", w_k), ("w_tau", w_tau)))
    r = w_tau / PAPER_INPUT_WEIGHT_DIVISOR if convention == "paper" else w_tau
    pos = lqr_chain_gains(4, w_q, r)
    stf = lqr_chain_gains(2, w_k, r)
    return OuterLoopGains(
        np.tile(pos, (n, 1)),
        np.tile(stf, (n, 1)),
        method=f"CARE (w_q={w_q:g}, w_k={w_k:g}, w_tau={w_tau:g}, convention={convention})",
    )


def paper_gains(n: int = 2) -> OuterLoopGains:
    """The Sec. V gains: CARE with Table I's weights in the ``"paper"`` convention.

    Args:
        n: Number of joints.

    Returns:
        P_q0..P_q3 ≈ 3162.3, 1101.9, 192.0, 19.6 and P_k0, P_k1 ≈ 316.2, 25.1 per joint.
    """
    return care_gains(n, PAPER_WQ, PAPER_WK, PAPER_WTAU, convention="paper")
