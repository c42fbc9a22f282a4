"""A rigid joint: the motor drives the link directly (no spring, no stiffness state).

The mixed case of the paper's conclusion ("both rigid and elastic joints are present").
:class:`RigidJoint` is not a transmission: the plant (:class:`vsc.model.VariableStiffnessArm`)
and the laws read its capability :meth:`RigidJoint.rigid_joints` and treat the joint apart.

**Physics.** A rigid joint is the limit K → ∞ of a series-elastic joint (θ = q): adding
the motor equation B θ̈ + D_m θ̇ − φ = τ to the link equation gives
(M + B) q̈ + N + (D_l + D_m) q̇ = τ on that row. So the joint's motor inertia B_i (the VSA
file's ``motor_inertia``) is its reflected rotor inertia, added to M_ii (Pinocchio's
``model.armature``; the plant keeps its own copy of the arm's model with it), and its motor
damping D_m,i adds to the link's viscous friction D_l,i. τ_i is the torque on the link.

**State.** The arm keeps the 6n layout x = [q, q̇, θ, θ̇, s, ṡ] (every kernel's shapes,
the slices and the sensing models unchanged); a rigid joint's θ, θ̇, s, ṡ slots hold 0 and
stay there (their derivatives are exactly 0). The plant refuses any other value in them
(naming the joint), and the results log NaN for them (θ, θ̇, k, k̇, s, ṡ, τ_k, k_des):
a rigid joint has no motor position apart from q and no stiffness, never a zero stand-in.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from vsc.stiffness.base import StiffnessModel

__all__ = ["RigidJoint"]


class RigidJoint(StiffnessModel):
    """Joints without spring: τ acts on the link, B is armature, D_m is link friction.

    Use it as one group's (or one joint's) model of a
    :class:`~vsc.stiffness.PerJointStiffness`, or alone for an all-rigid arm (then the
    feedback linearization is the computed-torque law). It has no parameters: the motor
    inertia and damping are the VSA file's ``motor_inertia`` and ``motor_damping``.
    """

    kind: ClassVar[str] = "rigid"
    has_stiffness_input: ClassVar[bool] = False
    #: No stiffness range of its own (its σ does not exist): the VSA file's is not read.
    uses_vsa_range: ClassVar[bool] = False

    def compiled_params(self, n: int) -> Any:
        """The compiled loop's form: an all-rigid ``MixedStiffnessTable``.

        A :class:`~vsc.stiffness.kernels.MixedStiffnessTable` whose every joint is rigid
        (the loops branch on its rigid row, ``codes[2]``).
        """
        from vsc.stiffness.kernels import mixed_stiffness_table

        return mixed_stiffness_table([(np.arange(n), self)], n)

    def rigid_joints(self, n: int) -> np.ndarray:
        """Every joint is rigid, ``(n,)`` True."""
        return np.ones(n, dtype=bool)

    def joint_stiffness_kinds(self, n: int) -> tuple[str, ...]:
        """``("rigid",) * n``."""
        return ("rigid",) * n

    def fixed_slot(self, n: int) -> np.ndarray:
        """0: the frozen s slot of a rigid joint."""
        return np.zeros(n)

    # the transmission of a joint without one: no torque, NaN stiffness
    def f(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Zeros (no spring)."""
        z = np.zeros(np.shape(s))
        return z, z.copy(), z.copy()

    def g(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Zeros (no spring)."""
        z = np.zeros(np.shape(delta))
        return z, z.copy(), z.copy(), z.copy()

    def elastic_torque(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """0 [N m]: no spring (the plant puts τ on the link row instead)."""
        q, theta, s = self._same_shape(q=q, theta=theta, s=s)
        return np.zeros(q.shape)

    def joint_stiffness(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """NaN: a rigid joint has no stiffness (never a zero or infinite stand-in)."""
        q, theta, s = self._same_shape(q=q, theta=theta, s=s)
        return np.full(q.shape, np.nan)

    def dynamics(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray,
                 ds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """β = γ = 0: the frozen s slot does not move."""
        q, theta, s, ds = self._same_shape(q=q, theta=theta, s=s, ds=ds)
        return np.zeros(q.shape), np.zeros(q.shape)

    @property
    def stiffness_range(self) -> tuple[np.ndarray, np.ndarray]:
        """``(0, inf)``: no range (the range checks skip rigid joints)."""
        return np.zeros(1), np.full(1, np.inf)

    def check_stiffness(self, sigma: np.ndarray, time: float | None = None,
                        joint_names: tuple[str, ...] | None = None) -> None:
        """Nothing to check: a rigid joint has no stiffness."""

    def solve_slots(self, q: np.ndarray, phi: np.ndarray,
                    sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """θ = 0, s = 0: the frozen slots (φ and σ are not read)."""
        q, phi, sigma = self._same_shape(q=q, phi=phi, sigma=sigma)
        return np.zeros(q.shape), np.zeros(q.shape)

    def stiffness_command(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """NaN ``(..., n)``: a rigid joint has no stiffness command."""
        u = np.asarray(u, dtype=float)
        return np.full((*u.shape[:-1], u.shape[-1] // 2), np.nan)

    def elastic_potential(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """0 [J]: no spring."""
        q, theta, s = self._same_shape(q=q, theta=theta, s=s)
        return np.zeros(q.shape)

    def with_map_scale(self, scale: Any) -> RigidJoint:
        """Itself: no stiffness map to scale."""
        return self

    @classmethod
    def scenario_keys(cls, table: dict[str, Any]) -> dict[str, Any]:
        """None: ``model = "rigid"`` alone."""
        return {}

    @classmethod
    def from_scenario(cls, spec: dict[str, Any], params: Any) -> RigidJoint:
        """A rigid joint (B and D_m are the VSA file's)."""
        return cls()

    def parameters(self) -> dict[str, Any]:
        """``{"kind": "rigid"}``."""
        return {"kind": self.kind}
