"""A mixed arm: a different stiffness device on each joint (or group of joints).

The paper's conclusion: "the case of joints with different stiffness variation models can
be easily considered". :class:`PerJointStiffness` composes one
:class:`~vsc.stiffness.base.StiffnessModel` per joint, or per group of joints (a direct
variable-stiffness shoulder, an antagonistic elbow, a series-elastic wrist, ...), into the
arm-level model the plant, the inverse dynamics and the linearizing laws read: every
method splits its joint vectors by group, asks the group's model and puts the answers back
in joint order. The laws themselves are unchanged; they read the per-joint capabilities
(:meth:`~vsc.stiffness.base.StiffnessModel.stiffness_inputs`, ``inertia_factors``,
``joint_linearizations``, ``fixed_slot``) instead of one value for the arm.

**State layout.** A mixed arm keeps the arm's layout x = [q, q̇, θ, θ̇, s, ṡ] ∈ R^{6n}
with every slot meaningful for its joint's device: θ the motor position (p of an
antagonistic joint), s its stiffness-side coordinate (k of a linear spring; s = θα + θβ
of an antagonistic joint). A constant-stiffness (series-elastic) joint has a motor and a
spring, so its θ is physical; its s slot holds its stiffness k with ṡ = 0 (the model keeps
it there: β = γ = 0), so the logged stiffness of that joint is its true k, never a zero
stand-in; its u_k is ignored and its logged τ_k is 0 (it has no stiffness command), as in
the single-model form. One layout for every arm keeps the slices, the results' arrays,
the viewer and the sensing models unchanged, and makes a mixed arm whose joints all share
one model bit-for-bit the single-model arm. A rigid joint
(:class:`~vsc.stiffness.rigid.RigidJoint`: no spring, τ on the link) keeps the layout too:
its θ, θ̇, s, ṡ slots are frozen at 0 (derivative exactly 0) and logged as NaN; the plant
and the laws read :meth:`PerJointStiffness.rigid_joints` (see :mod:`vsc.stiffness.rigid`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from vsc.exceptions import ParameterError, ShapeError, StiffnessRangeError
from vsc.stiffness.base import StiffnessModel
from vsc.stiffness.kernels import broadcast_copies

__all__ = ["PerJointStiffness"]


def _joint_list(joints: Any, group: int) -> np.ndarray:
    """A group's joint indices as an int64 array (an int is one joint)."""
    arr = np.atleast_1d(np.asarray(joints))
    if arr.ndim != 1 or arr.size == 0 or arr.dtype.kind not in "iu":
        raise ParameterError(f"groups[{group}] joints", joints,
                             "a joint index (int) or a non-empty list of them, in q order")
    return arr.astype(np.int64)


class PerJointStiffness(StiffnessModel):
    """One stiffness model per joint or group of joints, as one arm-level model.

    Args:
        groups: ``(joints, model)`` pairs: the joint indices (q order; an int or a list)
            and the :class:`~vsc.stiffness.base.StiffnessModel` of those joints (per-joint
            parameters of length ``len(joints)``, or scalars). Together the groups cover
            joints 0..n−1 exactly once. Use :meth:`of` for one model per joint.

    Attributes:
        groups: The ``(joints, model)`` pairs (joints an int64 array).
        joint_models: The model of each joint, in q order (a model serving a group
            appears once per joint).
        inertia_factor: The factor c of each joint's motor equation, ``(n,)``.
        has_stiffness_input: Whether u_k acts on some joint.
        linearization: "dynamic" if some joint is a direct model (k = τ_k: the dynamic
            extension of Sec. IV-B on those joints), else "static".

    Raises:
        ParameterError: If a group is malformed, a joint is missing or listed twice, a
            model is not a StiffnessModel (or is itself a PerJointStiffness), or its
            per-joint parameters do not match its group's size.
    """

    kind: ClassVar[str] = "per_joint"

    def __init__(self, groups: Sequence[tuple[Any, StiffnessModel]]):
        if isinstance(groups, (str, bytes)) or not isinstance(groups, Sequence) or not groups:
            raise ParameterError("groups", groups, "a non-empty list of (joints, model) pairs")
        checked: list[tuple[np.ndarray, StiffnessModel]] = []
        owner: dict[int, int] = {}
        for g, pair in enumerate(groups):
            if not (isinstance(pair, Sequence) and len(pair) == 2):
                raise ParameterError(f"groups[{g}]", pair, "a (joints, model) pair")
            joints, model = _joint_list(pair[0], g), pair[1]
            if not isinstance(model, StiffnessModel) or isinstance(model, PerJointStiffness):
                raise ParameterError(f"groups[{g}] model", model,
                                     "a vsc.stiffness.StiffnessModel of one device family")
            if model.n is not None and model.n != joints.size:
                raise ParameterError(f"groups[{g}] model per-joint parameters", model.n,
                                     f"scalars or {joints.size} values (its joints "
                                     f"{joints.tolist()})")
            for j in joints.tolist():
                if j in owner:
                    raise ParameterError(f"groups[{g}] joints", joints.tolist(),
                                         f"joints not in another group (joint {j} is in "
                                         f"groups[{owner[j]}])")
                owner[j] = g
            checked.append((joints, model))
        n = len(owner)
        if sorted(owner) != list(range(n)):
            missing = sorted(set(range(max(owner) + 1)) - set(owner))
            raise ParameterError("groups joints", sorted(owner),
                                 f"the joints 0..n-1, each once (missing {missing})")
        self.groups: tuple[tuple[np.ndarray, StiffnessModel], ...] = tuple(checked)
        self._n = n
        models: list[Any] = [None] * n
        for joints, model in self.groups:
            for j in joints.tolist():
                models[j] = model
        self.joint_models: tuple[StiffnessModel, ...] = tuple(models)
        factor = np.empty(n)
        for joints, model in self.groups:
            factor[joints] = model.inertia_factors(joints.size)
        factor.flags.writeable = False
        self.inertia_factor = factor
        self.has_stiffness_input = bool(self.stiffness_inputs(n).any())
        self.linearization = ("dynamic" if "dynamic" in self.joint_linearizations(n)
                              else "static")
        self.linear_spring = all(m.linear_spring for _, m in self.groups)

    @classmethod
    def of(cls, models: Sequence[StiffnessModel]) -> PerJointStiffness:
        """One model per joint: ``models[i]`` serves joint i.

        Args:
            models: n stiffness models (scalar parameters), in q order.

        Returns:
            The composite.
        """
        if isinstance(models, StiffnessModel) or not isinstance(models, Sequence):
            raise ParameterError("models", models, "a list of stiffness models, one per joint")
        return cls([(i, m) for i, m in enumerate(models)])

    # ------------------------------------------------------------------ dispatch
    @property
    def n(self) -> int:
        """The number of joints."""
        return self._n

    def _apply(self, method: str, outputs: int, *arrays: Any) -> Any:
        """``method`` of each group's model on its joints' columns (last axis), reassembled."""
        n = self._n
        if all(isinstance(a, np.ndarray) and a.shape == (n,) and a.dtype == np.float64
               for a in arrays):  # the common case: joint vectors (the columns are copies)
            shape = (n,)
        else:
            shape, arrays = broadcast_copies(*arrays)
        if not shape or shape[-1] != n:
            raise ShapeError(f"{method} arguments", shape, (self._n,))
        outs = [np.empty(shape) for _ in range(outputs)]
        for joints, model in self.groups:
            values = getattr(model, method)(*(a[..., joints] for a in arrays))
            if outputs == 1:
                values = (values,)
            for out, value in zip(outs, values):
                out[..., joints] = value
        return outs[0] if outputs == 1 else tuple(outs)

    def _columns(self, x: np.ndarray, blocks: int, joints: np.ndarray) -> np.ndarray:
        """The columns of ``joints`` in every one of the ``blocks`` n-blocks of x."""
        cols = np.concatenate([b * self._n + joints for b in range(blocks)])
        return x[..., cols]

    def group_of(self, joint: int) -> tuple[int, int]:
        """``(group, index within it)`` of a joint."""
        for g, (joints, _) in enumerate(self.groups):
            hit = np.flatnonzero(joints == joint)
            if hit.size:
                return g, int(hit[0])
        raise ParameterError("joint", joint, f"a joint index in 0..{self._n - 1}")

    # ------------------------------------------------------------------ compiled form
    def compiled_params(self, n: int) -> Any:
        """The compiled loop's form of the arm, or None.

        A :class:`~vsc.stiffness.kernels.MixedStiffnessTable`: each joint's column from its
        own model's compiled parameters and its family's code; None if some group's model
        has no built-in compiled family.

        Args:
            n: The number of joints (must be :attr:`n`).

        Returns:
            The table, or None (then simulations run on the Python path).
        """
        from vsc.stiffness.kernels import mixed_stiffness_table

        self._check_n(n)
        return mixed_stiffness_table(self.groups, n)

    # ------------------------------------------------------------------ capabilities
    def stiffness_inputs(self, n: int) -> np.ndarray:
        """Per joint, whether its model's u_k acts (False on constant-stiffness joints)."""
        self._check_n(n)
        out = np.zeros(n, dtype=bool)
        for joints, model in self.groups:
            out[joints] = model.stiffness_inputs(joints.size)
        return out

    def rigid_joints(self, n: int) -> np.ndarray:
        """Per joint, whether its model is :class:`~vsc.stiffness.rigid.RigidJoint`."""
        self._check_n(n)
        out = np.zeros(n, dtype=bool)
        for joints, model in self.groups:
            out[joints] = model.rigid_joints(joints.size)
        return out

    def joint_stiffness_kinds(self, n: int) -> tuple[str, ...]:
        """Per joint, "variable", "elastic" or "rigid" (its model's answer)."""
        self._check_n(n)
        out = [""] * n
        for joints, model in self.groups:
            for j, kind in zip(joints.tolist(), model.joint_stiffness_kinds(joints.size)):
                out[j] = kind
        return tuple(out)

    def inertia_factors(self, n: int) -> np.ndarray:
        """Per joint, the c of its model (2 on antagonistic joints, else 1)."""
        self._check_n(n)
        return np.array(self.inertia_factor)

    def joint_linearizations(self, n: int) -> tuple[str, ...]:
        """Per joint, its model's linearization ("dynamic" on direct joints)."""
        self._check_n(n)
        out = [""] * n
        for joints, model in self.groups:
            for j, lin in zip(joints.tolist(), model.joint_linearizations(joints.size)):
                out[j] = lin
        return tuple(out)

    def fixed_slot(self, n: int) -> np.ndarray:
        """Per joint, the fixed slot (k of a constant-stiffness joint), NaN elsewhere."""
        self._check_n(n)
        out = np.empty(n)
        for joints, model in self.groups:
            out[joints] = model.fixed_slot(joints.size)
        return out

    def joint_kinds(self) -> tuple[str, ...]:
        """Per joint, its model's family name ("direct", "antagonistic/exponential", ...)."""
        from vsc.stiffness.registry import kind_of

        out = []
        for model in self.joint_models:
            family = kind_of(model)
            out.append(family.name if family is not None else str(model.kind))
        return tuple(out)

    def _check_n(self, n: int) -> None:
        if n != self._n:
            raise ShapeError("number of joints", (n,), (self._n,))

    # ------------------------------------------------------------------ transmission
    def f(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(f, f′, f″)`` of each joint's model at its slot s."""
        return self._apply("f", 3, s)

    def g(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(g, g′, g″, g‴)`` of each joint's model at its deflection δ [rad]."""
        return self._apply("g", 4, delta)

    def elastic_torque(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """φ of each joint's model [N m]."""
        q, theta, s = self._same_shape(q=q, theta=theta, s=s)
        return self._apply("elastic_torque", 1, q, theta, s)

    def joint_stiffness(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """σ of each joint's model [N m/rad]."""
        q, theta, s = self._same_shape(q=q, theta=theta, s=s)
        return self._apply("joint_stiffness", 1, q, theta, s)

    def dynamics(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray,
                 ds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(β, γ)`` of each joint's stiffness side (β = γ = 0 on constant joints)."""
        q, theta, s, ds = self._same_shape(q=q, theta=theta, s=s, ds=ds)
        return self._apply("dynamics", 2, q, theta, s, ds)

    def stiffness_command(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Each joint's logged τ_k (the k slot on direct joints, 0 on constant ones)."""
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        out = np.empty((*u.shape[:-1], self._n))
        for joints, model in self.groups:
            out[..., joints] = model.stiffness_command(self._columns(x, 6, joints),
                                                       self._columns(u, 2, joints))
        return out

    # ------------------------------------------------------------------ range
    @property
    def stiffness_range(self) -> tuple[np.ndarray, np.ndarray]:
        """Each joint's model's ``(low, high)`` [N m/rad], ``(n,)`` each."""
        low, high = np.empty(self._n), np.empty(self._n)
        for joints, model in self.groups:
            lo, hi = model.stiffness_range
            low[joints] = np.broadcast_to(lo, joints.shape)
            high[joints] = np.broadcast_to(hi, joints.shape)
        return low, high

    def solve_slots(self, q: np.ndarray, phi: np.ndarray,
                    sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """θ and s of each joint's model for (φ, σ) at q.

        Raises:
            StiffnessRangeError: For the first joint whose model cannot produce (φ, σ);
                its ``joint`` is the joint's index in the arm.
        """
        q, phi, sigma = self._same_shape(q=q, phi=phi, sigma=sigma)
        theta, s = np.empty(q.shape), np.empty(q.shape)
        for joints, model in self.groups:
            try:
                th, sv = model.solve_slots(q[..., joints], phi[..., joints],
                                           sigma[..., joints])
            except StiffnessRangeError as exc:
                raise self._global_error(exc, joints) from None
            theta[..., joints] = th
            s[..., joints] = sv
        return theta, s

    @staticmethod
    def _global_error(exc: StiffnessRangeError, joints: np.ndarray) -> StiffnessRangeError:
        joint = exc.joint
        if isinstance(joint, (int, np.integer)) and 0 <= int(joint) < joints.size:
            joint = int(joints[int(joint)])
        return StiffnessRangeError(joint, exc.value, exc.low, exc.high, time=exc.time,
                                   what=exc.what, x=exc.x)

    def slots_error(self, joint: int, sigma: float, low: float,
                    phi: float) -> StiffnessRangeError:
        """The error of joint ``joint``'s model, naming the joint's index in the arm."""
        g, local = self.group_of(joint)
        joints, model = self.groups[g]
        return self._global_error(model.slots_error(local, sigma, low, phi), joints)

    # ------------------------------------------------------------------ energy
    def elastic_potential(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """U of each joint's model [J].

        Raises:
            NotImplementedError: If some joint's model defines no elastic potential.
        """
        q, theta, s = self._same_shape(q=q, theta=theta, s=s)
        return self._apply("elastic_potential", 1, q, theta, s)

    def stiffness_kinetic_energy(self, s: np.ndarray, ds: np.ndarray) -> np.ndarray:
        """Each joint's stiffness-side kinetic energy [J]."""
        return self._apply("stiffness_kinetic_energy", 1, s, ds)

    # ------------------------------------------------------------------ perturbed copies
    def with_actuator_scale(self, inertia: Any, damping: Any) -> PerJointStiffness:
        """Each group's model with its own actuators' B and D_m scaled (per joint)."""
        inertia = np.broadcast_to(np.asarray(inertia, dtype=float), (self._n,))
        damping = np.broadcast_to(np.asarray(damping, dtype=float), (self._n,))
        return PerJointStiffness([(joints, model.with_actuator_scale(inertia[joints],
                                                                     damping[joints]))
                                  for joints, model in self.groups])

    def with_map_scale(self, scale: Any) -> PerJointStiffness:
        """Each group's model with its stiffness map scaled by c (one number or n)."""
        from vsc.stiffness.base import as_parameter

        c = as_parameter("stiffness", scale, positive=True)
        if c.size not in (1, self._n):
            raise ParameterError("stiffness", c.tolist(),
                                 f"a number or {self._n} numbers (one per joint)")
        c = np.broadcast_to(c, (self._n,))
        return PerJointStiffness([(joints, model.with_map_scale(c[joints]))
                                  for joints, model in self.groups])

    @property
    def map_scale(self) -> np.ndarray:
        """Each joint's map scale c, ``(n,)`` (a read-only copy)."""
        out = np.empty(self._n)
        for joints, model in self.groups:
            out[joints] = np.broadcast_to(model.map_scale, joints.shape)
        out.flags.writeable = False
        return out

    # ------------------------------------------------------------------ meta
    def parameters(self) -> dict[str, Any]:
        """``{"kind": "per_joint", "groups": [{"joints": [...], **model.parameters()}]}``."""
        return {"kind": self.kind,
                "groups": [{"joints": joints.tolist(), **model.parameters()}
                           for joints, model in self.groups]}

    def __repr__(self) -> str:
        parts = ", ".join(f"{joints.tolist()}: {model!r}" for joints, model in self.groups)
        return f"PerJointStiffness({parts})"
