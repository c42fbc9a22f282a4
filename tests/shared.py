"""Helpers shared by several test modules (fixtures built on them are in conftest.py)."""

from __future__ import annotations

from functools import cache

import numpy as np

import vsc
from vsc.arm import Arm
from vsc.model import VariableStiffnessArm, VsaParameters
from vsc.stiffness import DirectStiffness


@cache
def get_arm(name: str) -> Arm:
    """The bundled (or example-robot-data) arm ``name``, loaded once per test session."""
    return vsc.load_arm(name)


def direct_plant(name: str) -> VariableStiffnessArm:
    """The bundled arm ``name`` with its VSA file and a direct stiffness model over its range."""
    arm = vsc.load_arm(name)
    params = VsaParameters.from_file(name, arm.n)
    return VariableStiffnessArm(arm, DirectStiffness(params.stiffness_min,
                                                     params.stiffness_max), params)


def user_beta(q, theta, k, dk):
    """A user β(q, θ, k, k̇) of a second-order stiffness model (pure Python callable)."""
    return -30.0 * (k - 100.0) - 0.5 * dk + np.sin(q - theta)


def user_gamma(q, theta, k, dk):
    """A user γ(q, θ, k, k̇) > 0 of a second-order stiffness model."""
    return 2.0 + np.cos(q)
