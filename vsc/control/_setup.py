"""The arrays of a plant/controller pair that the compiled kernels read, and who has them.

:func:`build_setup` checks that a pair has a compiled form (:func:`unsupported_reason`) and
bundles both models' :class:`~vsc.model.ModelArrays`, the law's constants
(``controller.compiled_law()``) and the references' vectorized evaluators into a
:class:`CompiledSetup`. The compiled loop (:mod:`vsc.simulation.compiled`) runs on it, and a
controller whose Python call runs its kernel (:class:`vsc.control.SampledDataController`)
builds its own.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from vsc.exceptions import UnsupportedBackendError
from vsc.model import ModelArrays, model_arrays
from vsc.references._grid import grid_evaluator
from vsc.stiffness.kernels import table_kinds
from vsc.stiffness.registry import kind_names, kind_of
from vsc.stiffness.rigid import RigidJoint


class Models(NamedTuple):
    """The two models of a closed loop (a numba namedtuple).

    Attributes:
        plant: The simulated plant's :class:`ModelArrays` (the vector field F).
        controller: The controller's own :class:`ModelArrays` (the law κ).
        same: Whether both hold equal arrays (then the q̈ the law computed on the way is
            the plant's and is reused).
    """

    plant: ModelArrays
    controller: ModelArrays
    same: bool


def compiled_laws() -> list[str]:
    """The names of vsc's controller classes whose law runs compiled (from the classes)."""
    from vsc.control.base import Controller

    found, todo = set(), [Controller]
    while todo:
        cls = todo.pop()
        todo.extend(cls.__subclasses__())
        if cls.__module__.startswith("vsc.") and _has_compiled_law(cls):
            found.add(cls.__name__)
    return sorted(found)


def supported() -> str:
    """What the compiled backend runs (for error messages), read from the registries.

    The stiffness families come from :func:`vsc.stiffness.registry.kinds`, the laws from
    the controller classes with a compiled law (:func:`compiled_laws`), so a new device or
    law is listed the moment it exists.
    """
    laws = compiled_laws()
    return (f"VariableStiffnessArm with {kind_names()} stiffness, under "
            f"{', '.join(laws[:-1])} or {laws[-1]}, integrated with 'rk4'")


class CompiledSetup(NamedTuple):
    """Everything the compiled loop needs, as arrays.

    Attributes:
        n: Number of joints.
        models: The :class:`Models`: the simulated plant's
            :class:`ModelArrays` (``cm, stiffness, cB, cDm, Dl``: the ``CompiledModel``, the
            stiffness parameter NamedTuple, c·B, c·D_m, D_l; the loop integrates its vector
            field), the :class:`ModelArrays` of ``controller.plant`` (the model
            the law uses; the same object when the controller was built for the simulated
            plant) and whether both hold equal arrays (then the law's q̈ is reused by the
            plant).
        law: The controller's law bundle (``controller.compiled_law()``, e.g.
            :class:`~vsc.control.feedback_linearization.FeedbackLinearizationLaw`): its
            class selects the compiled law (:func:`~vsc.simulation._nb_control.nb_control`).
        q_ref: The controller's q_d reference.
        k_ref: Its σ_d reference, or None.
        q_order: Derivatives of q_d the law uses.
        k_order: Derivatives of σ_d the law uses (the tables have 3 rows regardless).
        evaluators: Vectorized evaluators ``(q_d to q_order, σ_d to k_order, q_d value,
            σ_d value)`` of :mod:`vsc.references._grid` (None without reference).
        k_fixed: ``(n,)`` bool, the constant-stiffness joints of a mixed arm (their logged
            σ_d is NaN, as :meth:`vsc.control.Controller.desired` shows it), or None.
    """

    n: int
    models: Models
    law: Any
    q_ref: Any
    k_ref: Any
    q_order: int
    k_order: int
    evaluators: tuple
    k_fixed: Any = None

    @property
    def plant_model(self) -> ModelArrays:
        """The simulated plant's :class:`ModelArrays`."""
        return self.models.plant

    @property
    def controller_model(self) -> ModelArrays:
        """The controller's own :class:`ModelArrays`."""
        return self.models.controller

    @property
    def same_model(self) -> bool:
        """Whether plant and controller models hold equal arrays (q̈ is reused)."""
        return self.models.same

    @property
    def lookahead(self) -> float | None:
        """The period T [s] of a law that reads the references at t + T and t + 2T, or None."""
        return getattr(self.law, "lookahead", None)

    @property
    def lookahead_steps(self) -> int:
        """How many rows ahead the law reads, at t + iT, i = 1 … this.

        2, or d + 2 for the coupled law with a delay d (it acts at t + dT).
        """
        return int(getattr(self.law, "lookahead_steps", 2))

    @property
    def state_size(self) -> int:
        """Entries of the controller's state in the loop.

        The law bundle's ``state_size``; n otherwise (the sampled-data integrators).
        """
        return int(getattr(self.law, "state_size", self.n))

    def references(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """q_d ``(T, 5, n)`` and σ_d ``(T, 3, n)`` tables at ``times`` (zeros where unused)."""
        times = np.ascontiguousarray(times, dtype=float)
        qd = np.zeros((times.size, 5, self.n))
        kd = np.zeros((times.size, 3, self.n))
        q_eval, k_eval = self.evaluators[:2]
        if q_eval is not None:
            qd[:, :self.q_order + 1] = q_eval(times)
        if k_eval is not None:
            kd[:, :self.k_order + 1] = k_eval(times)
        return qd, kd

    def references_ahead(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The tables at ``times`` + iT, i = 1 … L (L = :attr:`lookahead_steps`).

        Shapes ``(T, L, 5, n)`` and ``(T, L, 3, n)``. Only the sampled-data laws read them
        (T their design period); for the other laws they are zeros ``(T, 2, ·, n)``
        (nothing is evaluated).
        """
        times = np.ascontiguousarray(times, dtype=float)
        period = self.lookahead
        if period is None:
            return np.zeros((times.size, 2, 5, self.n)), np.zeros((times.size, 2, 3, self.n))
        count = self.lookahead_steps
        ahead = np.stack([times + i * period for i in range(1, count + 1)],
                         axis=1).reshape(-1)
        qd, kd = self.references(ahead)
        return (np.ascontiguousarray(qd.reshape(times.size, count, 5, self.n)),
                np.ascontiguousarray(kd.reshape(times.size, count, 3, self.n)))

    def desired(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Desired q_d and σ_d values ``(T, n)`` (NaN where there is no reference)."""
        times = np.ascontiguousarray(times, dtype=float)
        out = []
        for evaluator in self.evaluators[2:]:
            if evaluator is None:
                out.append(np.full((times.size, self.n), np.nan))
            else:
                out.append(evaluator(times)[:, 0])
        if self.k_fixed is not None:  # a mixed arm's constant joints: σ = k, no σ_d
            out[1] = np.where(self.k_fixed, np.nan, out[1])
        return out[0], out[1]


def unsupported_reason(plant: Any, controller: Any, integrator: str = "rk4") -> str | None:
    """Why the compiled backend cannot run this combination, or None if it can.

    Args:
        plant: The plant.
        controller: The controller.
        integrator: The integrator name.

    Returns:
        A sentence naming what is unsupported, or None.
    """
    from vsc.model import VariableStiffnessArm

    if integrator != "rk4":
        return f"integrator {integrator!r} (the compiled loop integrates with 'rk4' only)"
    if type(plant) is not VariableStiffnessArm:
        return f"plant of type {type(plant).__name__} (only vsc.model.VariableStiffnessArm)"
    if not _has_compiled_law(type(controller)):
        return (f"controller of type {type(controller).__name__} (its law has no compiled "
                f"form: only {', '.join(compiled_laws())}, or a subclass that keeps their "
                "__call__)")
    if getattr(controller, "adaptation", None) is not None:
        return "the controller's online estimation ([controller] adapt: it runs in Python)"
    model = getattr(controller, "plant", None)
    if type(model) is not VariableStiffnessArm:
        return (f"the controller's model of type {type(model).__name__} (only "
                "vsc.model.VariableStiffnessArm)")
    for who, arm in (("", plant), ("the controller's model: ", model)):
        stiffness = arm.stiffness
        if isinstance(stiffness, RigidJoint):  # an all-rigid arm: a mixed table
            continue
        if hasattr(stiffness, "joint_kinds"):  # PerJointStiffness: each group's own form
            families = table_kinds()
            for joints, group_model in stiffness.groups:
                if isinstance(group_model, RigidJoint):  # the table's rigid column
                    continue
                if kind_of(group_model) not in families:
                    return (f"{who}the model of joints {joints.tolist()} of a mixed arm "
                            f"({type(group_model).__name__}, kind "
                            f"{getattr(group_model, 'kind', '?')!r}) has no built-in "
                            "compiled form (user callables, a user subclass or family)")
            continue
        if kind_of(stiffness) is None:
            what = type(stiffness).__name__
            if hasattr(stiffness, "transmission"):
                what += f" with transmission {type(stiffness.transmission).__name__}"
            return (f"{who}stiffness model {what} (kind {getattr(stiffness, 'kind', '?')!r}) "
                    "has no compiled form (user callables or a user subclass)")
    if controller.q_ref is None:
        return "the controller has no position reference"
    try:
        from vsc.dynamics.compiled import compiled_model
        for arm in (plant, model):
            compiled_model(arm.model)
    except Exception as exc:  # noqa: BLE001 - any failure means: not compilable
        return f"the arm's model has no compiled form ({type(exc).__name__}: {exc})"
    return None


def _has_compiled_law(cls: type) -> bool:
    """Whether the class's ``compiled_law`` is the law its ``__call__`` runs.

    The law is compiled when the class that supplies ``compiled_law`` (not the base
    class's None) is the one that supplies ``__call__``, or derives from it: a subclass
    that changes ``__call__`` alone runs on the Python backend.
    """
    from vsc.control.base import Controller

    def owner(name: str) -> type | None:
        return next((k for k in cls.__mro__ if name in vars(k)), None)

    law, call = owner("compiled_law"), owner("__call__")
    return (law is not None and law is not Controller and call is not None
            and issubclass(law, call))


def _equal_arrays(a: ModelArrays, b: ModelArrays) -> bool:
    """Whether two models hold the same numbers (bit for bit)."""
    if type(a.stiffness) is not type(b.stiffness):
        return False
    pairs = list(zip(a.cm, b.cm)) + list(zip(a.stiffness, b.stiffness)) + [
        (a.cB, b.cB), (a.cDm, b.cDm), (a.Dl, b.Dl)]
    return all(x.shape == y.shape and np.array_equal(x, y) for x, y in pairs)


def build_setup(plant: Any, controller: Any) -> CompiledSetup:
    """The arrays of a supported plant/controller pair.

    The plant's arrays come from ``plant`` (the simulated arm), the law's from
    ``controller.plant`` (its own model); they may differ (a perturbed plant). The law's
    constants are the controller's :meth:`~vsc.control.Controller.compiled_law`.

    Raises:
        UnsupportedBackendError: If :func:`unsupported_reason` finds something.
        ParameterError: If the controller's model has other joints or another stiffness
            kind than the plant (:func:`vsc.model.check_compatible_models`).
    """
    from vsc.model import check_compatible_models

    reason = unsupported_reason(plant, controller)
    if reason is not None:
        raise UnsupportedBackendError("compiled", reason, supported())
    model = controller.plant
    check_compatible_models(plant, model)
    n = int(plant.n)
    plant_model = model_arrays(plant)
    if model is plant:
        controller_model, same = plant_model, True
    else:
        controller_model = model_arrays(model)
        same = _equal_arrays(plant_model, controller_model)
    k_ref = controller.k_ref if model.stiffness.has_stiffness_input else None
    q_order = int(controller.position_order)
    k_order = int(controller.stiffness_order) if k_ref is not None else 0
    q_ref = controller.q_ref
    # desired(t) shows the reference even where the law ignores it (constant stiffness)
    k_shown = controller.k_ref
    evaluators = (grid_evaluator(q_ref, q_order),
                  grid_evaluator(k_ref, k_order) if k_ref is not None else None,
                  grid_evaluator(q_ref, 0),
                  grid_evaluator(k_shown, 0) if k_shown is not None else None)
    fixed = ~np.asarray(model.stiffness.stiffness_inputs(n), dtype=bool)
    return CompiledSetup(n, Models(plant_model, controller_model, bool(same)),
                         controller.compiled_law(), q_ref, k_ref, q_order, k_order,
                         evaluators, fixed if fixed.any() else None)


def _array(value: Any, n: int) -> np.ndarray:
    """A fresh writable C-contiguous float64 ``(n,)`` array (one numba specialization)."""
    return np.array(np.broadcast_to(np.asarray(value, dtype=float), (n,)), order="C", copy=True)
