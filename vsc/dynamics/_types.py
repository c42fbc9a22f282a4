"""Small types the rigid-body modules share (the reference and the compiled kernel)."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from vsc.exceptions import ModelTypeError

__all__ = ["TimeDerivatives", "model_of"]


class TimeDerivatives(NamedTuple):
    """Rigid-body joint torque along a motion and its first two time derivatives."""

    tau: np.ndarray
    """``M q'' + N`` ``(n,)`` in [N m] (prismatic joints: [N])."""
    dtau: np.ndarray
    """Its first time derivative ``(n,)`` in [N m/s]."""
    ddtau: np.ndarray
    """Its second time derivative ``(n,)`` in [N m/s²]."""


def model_of(arm_or_model: Any) -> pin.Model:
    """The ``pin.Model`` itself, or the ``.model`` of an arm; else ModelTypeError."""
    model = arm_or_model if isinstance(arm_or_model, pin.Model) else getattr(
        arm_or_model, "model", None)
    if not isinstance(model, pin.Model):
        raise ModelTypeError(arm_or_model)
    return model
