"""Stiffness models: the elastic transmission and stiffness-side dynamics of each joint.

One model per file under the abstract :class:`~vsc.stiffness.base.StiffnessModel`:
constant (SEA), direct (k = τ_k, eq. (6)), second order (eq. (17)) with the built-in
preload mechanism, antagonistic devices (appendix, eqs. (36)–(41)) with the transmissions
of the appendix and, in its own file, the qbmove's (:mod:`vsc.stiffness.qbmove`), and a
variable lever arm; and :class:`PerJointStiffness` (:mod:`vsc.stiffness.per_joint`), a
mixed arm composed of one such model per joint or group of joints.

**One implementation of each law.** Every built-in model's laws — f, g and their
derivatives, the stiffness side (β, γ) and the closed-form slot solve — are written once,
as per-joint njit kernels in the model's own file, with a numba parameter NamedTuple (its
constants as ``(n,)`` arrays and the map scale ``scale``). :mod:`vsc.stiffness.registry`
ties each family's name to its model class, parameter class and kernels;
:mod:`vsc.stiffness.kernels` holds the generic entry points the compiled loop calls
(``joint_fg``, ``joint_beta_gamma``, ``joint_solve_slots``, ``has_stiffness_input``,
``is_linear_spring``), dispatched at compile time on the parameter class, so a loop compiles
only the model it runs. The models' Python methods (``f``, ``g``, ``dynamics``,
``solve_slots``, and ``f``, ``g``, ``h``, ``solve`` of the built-in transmissions) are thin
wrappers: they validate, call the same kernels (vectorised over joints and rows by one njit
helper) and raise vsc's errors.

**What runs compiled and what does not.**

- Compiled (kernels, and the compiled simulation backend): every family in
  :func:`vsc.stiffness.registry.kinds` — exact classes; an :class:`AntagonisticStiffness`
  has one family per built-in transmission (``"antagonistic/exponential"``, ...), the
  model asks its transmission for the parameter NamedTuple
  (:meth:`Transmission.compiled_params`). :func:`vsc.stiffness.registry.kind_names` lists
  them (the compiled backend's messages use it); a model registered later (one new file
  with its kernels and a :func:`~vsc.stiffness.registry.register` call, with an
  ``example_spec`` for the family tests) joins them.
- Python (the "user path", the base classes' numpy code): a
  :class:`SecondOrderStiffness` with user callables β, γ (its f, g are the linear
  spring's kernel), a user subclass of any model (it inherits the kernel-backed methods it
  does not override, but :func:`~vsc.stiffness.registry.kind_of` gives None, so
  simulations of it use the Python backend), and an antagonistic joint with a user
  :class:`Transmission` (or a subclass of a built-in one): its f, g, h, solve are the
  user's, composed in Python with eq. (41)'s stiffness side (the same njit
  ``stiffness_side`` the kernels use). ``StiffnessModel.compiled_params(n)`` is None for
  all of these.

Derived quantities that have no compiled twin (energies, the decoupling determinant,
range checks) stay numpy methods of the base classes.

**Capabilities** the controllers, the simulation and the scenario loader read instead of
the model's class: ``has_stiffness_input`` (False for constant stiffness),
``linearization`` ("dynamic" for k = τ_k, else "static"), ``stiffness_command(x, u)``
(the logged τ_k), ``slots_error(...)``, ``with_actuator_scale(...)`` (a perturbed plant),
``uses_vsa_range``, and the scenario hooks ``scenario_keys(table)``, ``from_scenario(spec,
params)``, ``scenario_aliases``.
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
from vsc.stiffness.per_joint import PerJointStiffness
from vsc.stiffness.preload import PreloadMechanism
from vsc.stiffness.qbmove import QbmoveTransmission
from vsc.stiffness.rigid import RigidJoint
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
    "QbmoveTransmission",
    "TRANSMISSIONS",
    "LeverArmStiffness",
    "PerJointStiffness",
    "RigidJoint",
]
