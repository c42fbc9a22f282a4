"""Static feedback linearization, Sec. IV-A of the paper."""

from __future__ import annotations

import numpy as np

from vsc._validation import check_plant
from vsc.control.feedback_linearization import FeedbackLinearizationController


class StaticFeedbackLinearization(FeedbackLinearizationController):
    """Law (23) for stiffness models with a physical second-order input.

    For k̈ = β(q, θ) + γ(q, θ) τ_k, eq. (17), the outputs q and k have relative
    degrees 4 and 2, the decoupling matrix is eq. (21) and the static law
    [τ; τ_k] = Q⁻¹(−[α; β] + [v_q; v_k]) gives q⁽⁴⁾ = v_q, k̈ = v_k, provided
    condition (22) holds (k > 0, γ ≠ 0). The same law covers antagonistic joints
    (appendix, ref. [17]) with the joint stiffness σ = ∂φ/∂q as the output; its
    singular set is where f(s) f′(s) (g′² − g g″) = 0. With a constant stiffness
    it reduces to the classic elastic-joint linearization of q alone (Spong 1987).

    Args:
        plant: The arm (a stiffness model whose ``linearization`` is "static": second
            order, antagonistic, constant, ...).
        q_ref: Desired link positions q_d(t) [rad], C⁴.
        k_ref: Desired joint stiffness σ_d(t) [N m/rad], C² (None for constant stiffness).
        gains: Outer-loop gains (default: the paper's Sec. V gains).

    Raises:
        IncompatibleControllerError: For the direct model k = τ_k (linearization
            "dynamic": use DynamicFeedbackLinearization).
        SingularDecouplingError: When called at a state where Q is singular.
    """

    name = "static_fl"

    def __init__(self, plant, q_ref, k_ref=None, gains=None):
        check_plant(plant)
        if not getattr(plant.stiffness, "has_stiffness_input", True):
            self.stiffness_order = 0
            k_ref = None
        super().__init__(plant, q_ref, k_ref, gains)

    linearization = "static"

    def _has_stiffness_output(self) -> bool | np.ndarray:
        """False without a stiffness input, else per joint (a mixed arm) or True."""
        if not self.plant.stiffness.has_stiffness_input:
            return False
        return super()._has_stiffness_output()
