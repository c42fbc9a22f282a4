"""Stiffness models: the elastic transmission and stiffness-side dynamics of each joint.

One model per file under the abstract :class:`~vsc.stiffness.base.StiffnessModel`:
constant (SEA), direct (k = τ_k, eq. (6)), second order (eq. (17)) with the built-in
preload mechanism, antagonistic devices (appendix, eqs. (36)–(41)) and a variable
lever-arm device (AwAS style, k = k_s r²).
"""

from vsc.stiffness.antagonistic import (
    TRANSMISSIONS,
    AntagonisticStiffness,
    CubicTransmission,
    ExponentialTransmission,
    QuadraticTransmission,
    Transmission,
)
from vsc.stiffness.base import LinearSpringModel, StiffnessModel
from vsc.stiffness.constant import ConstantStiffness
from vsc.stiffness.direct import DirectStiffness
from vsc.stiffness.lever_arm import LeverArmStiffness
from vsc.stiffness.preload import PreloadMechanism
from vsc.stiffness.second_order import SecondOrderStiffness

__all__ = [
    "StiffnessModel",
    "LinearSpringModel",
    "ConstantStiffness",
    "DirectStiffness",
    "SecondOrderStiffness",
    "PreloadMechanism",
    "AntagonisticStiffness",
    "Transmission",
    "ExponentialTransmission",
    "QuadraticTransmission",
    "CubicTransmission",
    "TRANSMISSIONS",
    "LeverArmStiffness",
]
