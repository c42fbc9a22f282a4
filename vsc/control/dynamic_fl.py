"""Dynamic feedback linearization, Sec. IV-B of the paper."""

from __future__ import annotations

from vsc.control.feedback_linearization import FeedbackLinearizationController


class DynamicFeedbackLinearization(FeedbackLinearizationController):
    """Law (30) for the direct stiffness model k = τ_k, eq. (24).

    With k = τ_k the stiffness has relative degree 0 and the decoupling matrix
    (25) is singular, so no static law exists. Two integrators τ̈_k = u_k on the
    stiffness input (the dynamic extension of Fig. 1) give k relative degree 2
    and q relative degree 4; then Q(x_e) of eq. (28), α(x_e) of eq. (29) and
    [τ; u_k] = Q⁻¹(−[α; 0] + [v_q; v_k]) yield q⁽⁴⁾ = v_q, k̈ = v_k whenever k > 0.

    The integrators' states τ_k, τ̇_k equal k, k̇, so vsc keeps them in the k, k̇
    slots of the state (see :class:`vsc.stiffness.DirectStiffness`): the plant's
    input u_k is τ̈_k and the logged τ_k is the k slot.

    Args:
        plant: The arm (DirectStiffness).
        q_ref: Desired link positions q_d(t) [rad], C⁴.
        k_ref: Desired joint stiffness k_d(t) [N m/rad], C².
        gains: Outer-loop gains (default: the paper's Sec. V gains).

    Raises:
        IncompatibleControllerError: For any other stiffness model (use
            StaticFeedbackLinearization).
        SingularDecouplingError: When called at a state with some k = 0.
    """

    name = "dynamic_fl"

    linearization = "dynamic"
