"""Smooth desired trajectories with exact time derivatives.

Every reference is a :class:`Reference`: ``evaluate(t, order)`` returns the
value and derivatives 0..order, shape ``(order + 1, n)``, and ``smoothness`` is
the highest continuous derivative. The paper needs q_d ∈ C^4 and k_d ∈ C^2
(Sec. III, after eq. (16)); :func:`require_smoothness` checks that. The dict
schema of :func:`reference_from_dict` is documented in
:mod:`vsc.references.factory`.
"""

from vsc.references.analytic import Constant, Sinusoid
from vsc.references.base import ANALYTIC, Reference, require_smoothness
from vsc.references.composite import (
    JOIN_CHECK_ORDER,
    PerJoint,
    Scaled,
    Sequence,
    Stack,
    Sum,
    TimeScaled,
)
from vsc.references.factory import REFERENCE_TYPES, reference_from_dict
from vsc.references.filters import StateVariableFilter
from vsc.references.polynomial import Polynomial, rest_to_rest_coefficients
from vsc.references.profiles import Step, Trapezoid

__all__ = [
    "ANALYTIC",
    "JOIN_CHECK_ORDER",
    "REFERENCE_TYPES",
    "Constant",
    "PerJoint",
    "Polynomial",
    "Reference",
    "Scaled",
    "Sequence",
    "Sinusoid",
    "Stack",
    "StateVariableFilter",
    "Step",
    "Sum",
    "TimeScaled",
    "Trapezoid",
    "reference_from_dict",
    "require_smoothness",
    "rest_to_rest_coefficients",
]
