"""Rigid-arm dynamics: ``tau = M(q) q'' + N(q, q')`` (eq. (1)) and its exact time derivatives.

:func:`dynamics_for` and :func:`time_derivatives` run the compiled kernel
(:mod:`vsc.dynamics.compiled`) by default; ``backend="reference"`` gives the numpy
reference :class:`RigidBodyDynamics`, the test oracle.
"""

from vsc.dynamics._constants import SUPPORTED_JOINT_KINDS
from vsc.dynamics.rigid_body import (
    BACKENDS,
    RigidBodyDynamics,
    TimeDerivatives,
    dynamics_for,
    time_derivatives,
)

__all__ = [
    "BACKENDS",
    "SUPPORTED_JOINT_KINDS",
    "CompiledDynamics",
    "RigidBodyDynamics",
    "TimeDerivatives",
    "compiled_dynamics_for",
    "compiled_model",
    "dynamics_for",
    "time_derivatives",
]

#: Names served lazily from :mod:`vsc.dynamics.compiled` (importing numba costs ~0.5 s).
_COMPILED = ("CompiledDynamics", "compiled_dynamics_for", "compiled_model")


def __getattr__(name: str):
    """The compiled kernel's public names, imported on first use."""
    if name in _COMPILED:
        from vsc.dynamics import compiled

        return getattr(compiled, name)
    raise AttributeError(f"module 'vsc.dynamics' has no attribute {name!r}")
