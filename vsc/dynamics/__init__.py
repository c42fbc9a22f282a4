"""Rigid-arm dynamics: ``tau = M(q) q'' + N(q, q')`` (eq. (1)) and its exact time derivatives."""

from vsc.dynamics._kernel import SUPPORTED_JOINT_KINDS
from vsc.dynamics.rigid_body import (
    RigidBodyDynamics,
    TimeDerivatives,
    dynamics_for,
    time_derivatives,
)

__all__ = [
    "SUPPORTED_JOINT_KINDS",
    "RigidBodyDynamics",
    "TimeDerivatives",
    "dynamics_for",
    "time_derivatives",
]
