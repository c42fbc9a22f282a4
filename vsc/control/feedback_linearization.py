"""Shared machinery of the static (IV-A) and dynamic (IV-B) linearizing controllers."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from vsc._validation import check_plant
from vsc.control.base import Controller, law_array
from vsc.control.gains import OuterLoopGains, paper_gains
from vsc.control.linearization import LinearizationTerms, Linearizer
from vsc.control.outer_loop import outer_loop
from vsc.exceptions import ArgumentTypeError, IncompatibleControllerError


def _model_name(plant) -> str:
    """The stiffness model's class, with each joint's model on a mixed arm."""
    model = plant.stiffness
    name = type(model).__name__
    if not hasattr(model, "joint_kinds"):
        return name
    lins = model.joint_linearizations(plant.n)
    names = tuple(getattr(plant, "joint_names", ()) or range(plant.n))
    joints = ", ".join(f"{names[i]!r}: {kind} ({lin} linearization)"
                       for i, (kind, lin) in enumerate(zip(model.joint_kinds(), lins)))
    return f"{name} ({joints})"


class FeedbackLinearizationLaw(NamedTuple):
    """The constants of the compiled law (23)/(30) with the outer loop (35).

    Attributes:
        Pq: Position gains ``(n, 4)`` of eq. (35) [s⁻⁴, s⁻³, s⁻², s⁻¹].
        Pk: Stiffness gains ``(n, 2)`` of eq. (35) [s⁻², s⁻¹].
        stiffness_output: False for constant stiffness (only q is linearized, u_k = 0);
            on a mixed arm one 0/1 per joint ``(n,)`` (0 on its constant joints), or one
            bool when the arm's spring joints all agree (the law reads it on them only).
        Pr: The rigid joints' gains [K_p, K_d] ``(n, 2)`` [s⁻², s⁻¹] (0 elsewhere).
    """

    Pq: np.ndarray
    Pk: np.ndarray
    stiffness_output: bool | np.ndarray
    Pr: np.ndarray


class FeedbackLinearizationController(Controller):
    """Exact linearization plus the outer loop (35): q⁽⁴⁾ = v_q, σ̈ = v_k.

    Subclasses say which linearization they implement (:attr:`linearization`); a stiffness
    model is accepted when its own ``linearization`` capability names the same one
    (:attr:`vsc.stiffness.StiffnessModel.linearization`).

    Args:
        plant: The arm.
        q_ref: Desired link positions q_d(t) [rad], C⁴ (4 derivatives).
        k_ref: Desired joint stiffness σ_d(t) [N m/rad], C² (2 derivatives).
        gains: Outer-loop gains (default: the paper's Sec. V gains).

    Raises:
        IncompatibleControllerError: If the arm's stiffness model is not one the
            law can linearize.
    """

    #: The linearization the law implements ("static" or "dynamic").
    linearization: str = ""

    def __init__(self, plant, q_ref, k_ref, gains: OuterLoopGains | None = None):
        check_plant(plant)
        if gains is not None and not isinstance(gains, OuterLoopGains):
            raise ArgumentTypeError("gains", gains, "an OuterLoopGains (vsc.control."
                                    "paper_gains(n), care_gains(n, ...) or "
                                    "pole_placement_gains(n, ...)) or None")
        if getattr(plant.stiffness, "linearization", None) != self.linearization:
            raise IncompatibleControllerError(
                type(self).__name__, _model_name(plant), self._suggest(plant.stiffness))
        super().__init__(plant, q_ref, k_ref)
        self.gains = (gains if gains is not None else paper_gains(plant.n)).for_joints(plant.n)
        self.linearizer = Linearizer(plant)
        self._stiffness_output = self._has_stiffness_output()
        #: Which joints are rigid ``(n,)`` (their outputs: q̈_i = v_i, order-2 gains).
        self.rigid = self.linearizer.rigid
        self._rigid_gains = self.gains.rigid_position() if self.rigid.any() else None

    @staticmethod
    def _suggest(model) -> str:
        if getattr(model, "linearization", None) == "dynamic":
            return "DynamicFeedbackLinearization (Sec. IV-B), which adds the double integrator"
        return ("StaticFeedbackLinearization (Sec. IV-A), which handles second-order, "
                "antagonistic and constant stiffness models")

    def _has_stiffness_output(self) -> bool | np.ndarray:
        """Which joints have the stiffness output σ: True (all), or per joint on a mixed arm."""
        inputs = self.plant.stiffness.stiffness_inputs(self.n)
        return True if inputs.all() else inputs

    def terms(self, x: np.ndarray) -> LinearizationTerms:
        """The linearization terms (Ψ(x_e), α, Q) at state x."""
        return self.linearizer.terms(x)

    def linearizing_input(self, x: np.ndarray, v_q: np.ndarray, v_k: np.ndarray,
                          t: float | None = None, dv_q: np.ndarray | None = None,
                          ddv_q: np.ndarray | None = None) -> np.ndarray:
        """The input [τ; u_k] that makes q⁽⁴⁾ = v_q and σ̈ = v_k at state x.

        On a rigid joint v_q is its q̈ and ``dv_q``, ``ddv_q`` (default 0) the rates of that
        command along the closed loop (the elastic joints' q⁽⁴⁾ = v_q holds with them).
        """
        motion = None
        if self._rigid_gains is not None:
            n = self.n
            motion = np.stack([np.asarray(v_q, dtype=float),
                               np.zeros(n) if dv_q is None else np.asarray(dv_q, float),
                               np.zeros(n) if ddv_q is None else np.asarray(ddv_q, float)])
        terms = self.linearizer.terms(x, motion)
        return self.linearizer.solve(terms, v_q, v_k, x, t, self._stiffness_output)

    def rigid_motion(self, qd: np.ndarray, x: np.ndarray) -> np.ndarray:
        """The rigid joints' outer loop v_r = q̈_d + K_d ė + K_p e and its rates, ``(3, n)``.

        Along the closed loop q̈_r = v_r, so v̇_r = q_d⁽³⁾ + K_d (q̈_d − v_r) + K_p ė and
        v̈_r = q_d⁽⁴⁾ + K_d (q_d⁽³⁾ − v̇_r) + K_p (q̈_d − v_r): explicit in the state and the
        references (to the 4th derivative). Columns of the other joints: 0.

        Args:
            qd: q_d and derivatives 0..4 ``(5, n)``.
            x: The state ``(6n,)``.
        """
        n = self.n
        kp, kd = self._rigid_gains[:, 0], self._rigid_gains[:, 1]
        e, de = qd[0] - x[:n], qd[1] - x[n:2 * n]
        v = qd[2] + kd * de + kp * e
        dv = qd[3] + kd * (qd[2] - v) + kp * de
        ddv = qd[4] + kd * (qd[3] - dv) + kp * (qd[2] - v)
        return np.where(self.rigid, np.stack([v, dv, ddv]), 0.0)

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        """Law (23)/(30) with the outer loop (35), at time t [s] and state x."""
        x = self.checked_state(t, x)
        qd, kd = self.reference_derivatives(t)
        motion = None if self._rigid_gains is None else self.rigid_motion(qd, x)
        terms = self.linearizer.terms(x, motion)
        z_q = np.stack([terms.q, terms.dq, terms.ddq, terms.d3q])
        z_k = np.stack([terms.sigma, terms.dsigma])
        per_joint = np.ndim(self._stiffness_output) > 0
        v_q, v_k = outer_loop(self.gains, z_q, z_k, qd,
                              kd if np.any(self._stiffness_output) else None,
                              self._stiffness_output if per_joint else None)
        return self.linearizer.solve(terms, v_q, v_k, x, t, self._stiffness_output)

    def compiled_law(self) -> FeedbackLinearizationLaw:
        """The gains of this law for the compiled loop."""
        n = self.n
        flag = self._stiffness_output
        if np.ndim(flag) and self._rigid_gains is not None:
            # the compiled law reads the flag on the spring joints only: one value there
            # is a bool (one array fewer to unbox per call)
            spring = np.asarray(flag)[~self.rigid]
            if spring.size and np.all(spring == spring[0]):
                flag = bool(spring[0])
        rigid = (np.zeros((n, 2)) if self._rigid_gains is None
                 else np.where(self.rigid[:, None], self._rigid_gains, 0.0))
        return FeedbackLinearizationLaw(law_array(self.gains.position, (n, 4)),
                                        law_array(self.gains.stiffness, (n, 2)),
                                        np.ascontiguousarray(flag, dtype=np.int64)
                                        if np.ndim(flag) else bool(flag),
                                        law_array(rigid, (n, 2)))

    def describe(self) -> dict:
        """JSON-able description, with the gains."""
        out = super().describe()
        out["gains"] = self.gains.describe()
        if self._rigid_gains is not None:  # [K_p, K_d] of the rigid joints' order-2 loop
            out["gains"]["rigid"] = [row.tolist() if rigid else None
                                     for row, rigid in zip(self._rigid_gains, self.rigid)]
        return out
