"""A fixed-base Pinocchio model's constants as arrays, read once: what both dynamics kernels need.

:func:`extract_constants` checks the joints (one-dof revolute or prismatic, numbered in q
order) and copies the model data out of Pinocchio. The compiled kernel
(:mod:`vsc.dynamics.compiled`, the production path) and the numpy reference
(:mod:`vsc.dynamics._reference`, the test oracle) both start from it, so the oracle's
own algebra stays off the production path while the joint checks are written once.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from vsc.exceptions import UnsupportedJointError

__all__ = ["KernelConstants", "SUPPORTED_JOINT_KINDS", "extract_constants"]

#: Pinocchio joint kinds the kernel models, with their axis in the joint frame
#: (``None``: read it from the joint) and whether they are revolute.
_JOINT_KINDS: dict[str, tuple[tuple[float, float, float] | None, bool]] = {
    "JointModelRX": ((1.0, 0.0, 0.0), True),
    "JointModelRY": ((0.0, 1.0, 0.0), True),
    "JointModelRZ": ((0.0, 0.0, 1.0), True),
    "JointModelRevoluteUnaligned": (None, True),
    "JointModelPX": ((1.0, 0.0, 0.0), False),
    "JointModelPY": ((0.0, 1.0, 0.0), False),
    "JointModelPZ": ((0.0, 0.0, 1.0), False),
    "JointModelPrismaticUnaligned": (None, False),
}

SUPPORTED_JOINT_KINDS: tuple[str, ...] = tuple(_JOINT_KINDS)
"""Pinocchio short names of the joints :func:`extract_constants` accepts."""


class KernelConstants(NamedTuple):
    """Model data the kernel needs, as arrays (n = number of joints = bodies).

    Joint/body ``i`` here is Pinocchio joint ``i + 1``; parents precede children.
    """

    parent: np.ndarray
    """Parent body index ``(n,)`` int64, -1 for the fixed base."""
    placement: np.ndarray
    """Joint placement in the parent joint frame as 4x4 homogeneous ``(n, 4, 4)``, [m]."""
    axis: np.ndarray
    """Unit joint axis in the joint frame ``(n, 3)``."""
    axis_skew: np.ndarray
    """Cross-product matrices of ``axis`` for revolute joints, 0 for prismatic ``(n, 3, 3)``."""
    axis_skew2: np.ndarray
    """Their squares ``(n, 3, 3)`` (for Rodrigues' formula)."""
    revolute: np.ndarray
    """1.0 for revolute joints, 0.0 for prismatic ones ``(n,)``."""
    motion_subspace: np.ndarray
    """Joint axis as a spatial motion in the joint frame ``(n, 6, 1)``: ``[0; u]`` revolute,
    ``[u; 0]`` prismatic."""
    spatial_inertia: np.ndarray
    """Body spatial inertia in the joint frame, about its origin, ``(n, 6, 6)`` [kg, kg m, kg m²]
    (Pinocchio's ``Inertia.matrix()``)."""
    ancestors: np.ndarray
    """``A[i, j] = 1`` if body ``j`` is body ``i`` or one of its ancestors ``(n, n)``."""
    gravity: np.ndarray
    """Gravity as a spatial acceleration ``[linear; angular]`` ``(6,)`` in [m/s²]."""
    armature: np.ndarray
    """Rotor inertia added to the diagonal of ``M`` ``(n,)`` in [kg m²] or [kg]."""


def extract_constants(model: pin.Model) -> KernelConstants:
    """Read the kernel's constants from a fixed-base Pinocchio model.

    Args:
        model: A model whose joints are all one-dof revolute or prismatic
            (``SUPPORTED_JOINT_KINDS``), so ``nq == nv == njoints - 1``.

    Returns:
        The constants, copied out of the model.

    Raises:
        UnsupportedJointError: If a joint is of another kind (free flyer,
            spherical, planar, unbounded revolute with ``nq = 2``, mimic, ...).
    """
    n = model.njoints - 1
    for i in range(1, model.njoints):
        kind = model.joints[i].shortname()
        if kind not in _JOINT_KINDS:
            raise UnsupportedJointError(
                model.names[i], kind,
                hint="supported Pinocchio joints: " + ", ".join(SUPPORTED_JOINT_KINDS),
            )
        if model.joints[i].idx_v != i - 1 or model.joints[i].idx_q != i - 1:
            raise UnsupportedJointError(
                model.names[i], kind, hint="joints must be numbered in q order"
            )
    parent = np.array([model.parents[i] - 1 for i in range(1, n + 1)], dtype=np.int64)
    placement = np.array([model.jointPlacements[i].homogeneous for i in range(1, n + 1)],
                         dtype=float).reshape(n, 4, 4)
    axis = np.zeros((n, 3))
    revolute = np.zeros(n)
    for i in range(1, n + 1):
        fixed, is_revolute = _JOINT_KINDS[model.joints[i].shortname()]
        if fixed is None:
            fixed = np.asarray(model.joints[i].extract().axis, dtype=float)
        axis[i - 1] = np.asarray(fixed, dtype=float) / np.linalg.norm(fixed)
        revolute[i - 1] = 1.0 if is_revolute else 0.0
    axis_skew = _skew(axis) * revolute[:, None, None]
    ancestors = np.zeros((n, n))
    for i in range(n):
        j = i
        while j >= 0:
            ancestors[i, j] = 1.0
            j = parent[j]
    return KernelConstants(
        parent=parent,
        placement=placement,
        axis=axis,
        axis_skew=axis_skew,
        axis_skew2=axis_skew @ axis_skew,
        revolute=revolute,
        motion_subspace=np.concatenate(
            (axis * (1.0 - revolute)[:, None], axis * revolute[:, None]), axis=1
        ).reshape(n, 6, 1),
        spatial_inertia=np.array([model.inertias[i].matrix() for i in range(1, n + 1)],
                                 dtype=float).reshape(n, 6, 6),
        ancestors=ancestors,
        gravity=np.array(model.gravity.vector, dtype=float),
        armature=np.array(model.armature, dtype=float).reshape(n),
    )


def _skew(x: np.ndarray) -> np.ndarray:
    """Cross-product matrices ``[x]x`` of a stack of 3-vectors ``(m, 3) -> (m, 3, 3)``."""
    out = np.zeros((x.shape[0], 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -x[:, 2], x[:, 1], -x[:, 0]
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = x[:, 2], -x[:, 1], x[:, 0]
    return out
