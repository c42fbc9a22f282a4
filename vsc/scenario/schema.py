"""The keys each scenario table accepts, and the stiffness models it can name."""

from __future__ import annotations

import functools
import inspect
import math
import re
import textwrap
from collections.abc import Mapping
from typing import Any

from vsc.control import CONTROLLERS
from vsc.stiffness.registry import kinds


def _stiffness_models() -> dict[str, type]:
    """Scenario name → model class of every registered stiffness model (and its aliases)."""
    out: dict[str, type] = {}
    from vsc.stiffness.rigid import RigidJoint  # a joint without spring (no compiled family)

    for kind in kinds():
        for name in (kind.model.kind, *kind.model.scenario_aliases):
            out.setdefault(name, kind.model)
    out.setdefault(RigidJoint.kind, RigidJoint)
    return out


#: The stiffness models a scenario can name (``second_order`` is ``preload``): every model
#: of :mod:`vsc.stiffness.registry`.
STIFFNESS_MODELS: tuple[str, ...] = tuple(_stiffness_models())

#: The ``method`` values of a ``[controller] gains`` table.
CONTROLLER_GAIN_METHODS: tuple[str, ...] = ("care", "poles")

_TOP_KEYS = ("name", "description", "robot", "stiffness", "controller", "references",
             "simulation", "initial", "plant", "actuation", "sensing")
_ROBOT_KEYS = ("source", "lock", "vsa", "allow_external_meshes")
_SIMULATION_KEYS = ("duration", "mode", "control_period", "integrator", "dt", "rtol", "atol",
                    "sample_period")
_INITIAL_KEYS = ("from_reference", "q", "k", "perturbation")
_ACTUATION_KEYS = ("torque_max", "stiffness_input_max", "time_scaling")
_REFERENCE_KEYS = ("q", "k")
_CARE_KEYS = ("method", "w_q", "w_k", "w_tau", "convention")
_POLE_KEYS = ("method", "position", "stiffness")
#: The ``[controller]`` keys of the feedback-linearizing controllers' outer loop.
_GAIN_KEYS = ("gains", "rigid_poles")
# Arguments of the controllers' __init__ that the scenario supplies itself.
_SUPPLIED = ("self", "plant", "q_ref", "k_ref", "gains")


#: Joint kinds a scenario may name that vsc does not model yet (the message says so).
_UNSUPPORTED_MODELS: dict[str, str] = {}



# --------------------------------------------------------------------------------------
# The reference text of the tables whose entries come from a registry.
# --------------------------------------------------------------------------------------


#: The range keys of a ``[stiffness]`` table (their defaults are the VSA file's or the model's).
_RANGE_KEYS = ("stiffness_min", "stiffness_max")


def _first_line(obj: Any) -> str:
    """The first line of an object's docstring ("" without one)."""
    doc = inspect.getdoc(obj) or ""
    return doc.strip().splitlines()[0] if doc.strip() else ""


def _documented_args(*objects: Any) -> dict[str, str]:
    """``name → description`` from the Google-style ``Args:`` sections of the docstrings."""
    out: dict[str, str] = {}
    for obj in objects:
        inside, name = False, None
        for line in (inspect.getdoc(obj) or "").splitlines():
            if line.strip() == "Args:":
                inside, name = True, None
                continue
            entry = re.match(r"^    (\w+)(?: \([^)]*\))?: (.*)$", line) if inside else None
            if entry:
                name = entry.group(1)
                out.setdefault(name, entry.group(2).strip())
            elif inside and name and line.startswith("        "):
                if out[name] and not out[name].endswith(" "):
                    out[name] += " "
                out[name] += line.strip()
            else:
                inside = False
    return out


def _rule_text(rule: Any) -> str:
    """A ``scenario_keys`` rule in words."""
    if isinstance(rule, tuple):
        choices = ", ".join(f'``"{c}"``' for c in rule)
        return f'one of {choices}; default ``"{rule[0]}"``'
    sign = {"positive": ", > 0", "nonnegative": ", >= 0"}.get(rule, "")
    return f"number or per-joint list{sign}"


def _toml(value: Any) -> str:
    """A default value as a scenario file writes it."""
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return f"{value!r}"


@functools.lru_cache(maxsize=None)
def _parameters(cls: type) -> Mapping[str, inspect.Parameter]:
    """The parameters of ``cls.__init__``."""
    return inspect.signature(cls.__init__).parameters


def _default(cls: type, key: str) -> str:
    """``", default X"`` of a keyword argument of ``cls`` (or "" without a default)."""
    parameter = _parameters(cls).get(key)
    if parameter is None or parameter.default in (inspect.Parameter.empty, None):
        return ""
    return f", default ``{_toml(parameter.default)}``"


def _bullet(text: str, indent: int) -> list[str]:
    """``text`` as a bullet wrapped to 88 columns at ``indent`` spaces."""
    return textwrap.wrap(text, 88, initial_indent=" " * indent + "- ",
                         subsequent_indent=" " * (indent + 2), break_on_hyphens=False,
                         break_long_words=False)


def _stiffness_model_text(name: str, model: type) -> list[str]:
    """One bullet (and its keys) of ``[stiffness] model = name``."""
    aliases = [a for a in model.scenario_aliases if a != name]
    also = f" (also ``{'``, ``'.join(aliases)}``)" if aliases else ""
    lines = _bullet(f"``{name}``{also}, :class:`~{model.__module__}.{model.__name__}`: "
                    f"{_first_line(model)} {_first_line(model.from_scenario)}", 0)
    args = _documented_args(model, model.__init__)
    keys = model.scenario_keys({})
    choices = {key: rule for key, rule in keys.items() if isinstance(rule, tuple)}
    by_choice = {(key, c): model.scenario_keys({key: c}) for key, rule in choices.items()
                 for c in rule}
    common = [k for k in keys if all(k in found for found in by_choice.values())]
    for key in common:
        about = args.get(key, "")
        default = "" if key in _RANGE_KEYS else _default(model, key)
        lines += _bullet(f"``{key}`` ({_rule_text(keys[key])}{default})"
                         + (f": {about}" if about else ""), 2)
        for choice in choices.get(key, ()):
            extra = [k for k in by_choice[key, choice] if k not in common]
            if extra:
                lines += _bullet(f'``{key} = "{choice}"`` adds '
                                 + ", ".join(f"``{k}``" for k in extra), 4)
    return lines


def stiffness_models_text() -> str:
    """The ``[stiffness] model`` values and each model's keys, from the stiffness registry.

    Returns:
        Bullets in reStructuredText: every name of :data:`STIFFNESS_MODELS` (aliases
        together), its model class and what its table's keys mean (the class's ``Args:``).
    """
    lines: list[str] = []
    seen: set[type] = set()
    for name, model in _stiffness_models().items():
        if model in seen:
            continue
        seen.add(model)
        lines += _stiffness_model_text(name, model)
    return "\n".join(lines)


def controllers_text() -> str:
    """The ``[controller] type`` values and each one's options, from the controller table.

    Returns:
        Bullets in reStructuredText: every key of :data:`vsc.control.CONTROLLERS`, its
        class, whether it takes outer-loop ``gains``, and each option a scenario may set
        (a keyword argument of the class) with its default and meaning (the ``Args:``).
    """
    lines: list[str] = []
    for kind, cls in CONTROLLERS.items():
        parameters = _parameters(cls)
        gains = " Takes ``gains``." if "gains" in parameters else ""
        lines += _bullet(f"``{kind}``, :class:`~{cls.__module__}.{cls.__name__}`: "
                         f"{_first_line(cls)}{gains}", 0)
        args = _documented_args(cls, cls.__init__)
        for key, parameter in parameters.items():
            if key in _SUPPLIED:
                continue
            about = args.get(key, "")
            lines += _bullet(f"``{key}``{_default(cls, key)}" + (f": {about}" if about else ""),
                             2)
    return "\n".join(lines)


# --------------------------------------------------------------------------------------
# The schema text.
# --------------------------------------------------------------------------------------

#: The reference of every table; the two marked lists are written from the registries.
_SCHEMA_TEMPLATE = """Schema (every key, its type, default and units)
-----------------------------------------------

Top level:

- ``name`` (string, default: the file's stem): short name, used for the default output
  folder of ``vsc simulate``.
- ``description`` (string, default ``""``): one line shown by ``vsc scenarios``.

``[robot]``:

- ``source`` (string, required): a bundled robot name (``two_link_planar``), an
  example-robot-data arm (``panda``, ``ur5``, ... see ``vsc robots``) or a URDF path
  (relative paths are relative to the scenario file).
- ``lock`` (list of strings, default: the robot's default locks, e.g. Panda's fingers):
  joints to lock at their neutral position.
- ``vsa`` (string or table, default: the robot's own ``robots/<name>.vsa.toml``): the
  variable-stiffness parameters (motor inertia B [kg m²], motor damping D_m and link
  damping D_l [N m s/rad], stiffness range [N m/rad]); a bundled name, a path to a
  ``.vsa.toml`` file (relative to the scenario file), or an inline table with the keys of
  such a file.
- ``allow_external_meshes`` (bool, default false): read mesh files outside the URDF's
  folder tree and its package folders (see :func:`vsc.arm.load_arm`); meshes are
  embedded into the shareable ``animation.html``.

``[stiffness]`` (the stiffness model of every joint, see :mod:`vsc.stiffness`):

- ``model`` (string, default ``"direct"``): one of the registered models below
  (:mod:`vsc.stiffness.registry`), each with the keys of its table (numbers or per-joint
  lists; a key left out takes the model's default, as each model says).
- ``stiffness_min``, ``stiffness_max`` (number or per-joint list [N m/rad], for the models
  that list them; default: the VSA file's range, or the model's own for a model that has
  one, ``uses_vsa_range`` False): the valid joint stiffness.

@STIFFNESS_MODELS@

- ``joints`` (a mixed arm, :class:`~vsc.stiffness.PerJointStiffness`): one table per
  joint, ``[stiffness.joints.<URDF joint name>]`` (or the joint's index in q order,
  ``[stiffness.joints.0]``; a name wins), each with its own ``model`` and that model's
  keys above (numbers for its one joint; VSA defaults are that joint's entries). The
  other keys of ``[stiffness]``, if any, are the model of the joints not listed (its
  ``model`` is then required); without them every joint must be listed.
  ``references.k`` still has one entry per joint: those of constant-stiffness joints are
  not used (their stiffness is their ``k``; their ``k_des`` is logged as NaN). A rigid
  joint, ``model = "rigid"`` (no keys; :class:`~vsc.stiffness.RigidJoint`: no spring, τ
  on the link, its VSA ``motor_inertia`` as armature and ``motor_damping`` as link
  friction), has no stiffness either (its ``k_des``, θ, k are logged as NaN).

``[controller]``:

- ``type`` (string, default ``"dynamic_fl"``): a key of :data:`vsc.control.CONTROLLERS`
  (listed below). ``dynamic_fl`` needs the ``direct`` model; the sampled-data controllers
  run with ``mode = "sampled"`` only and are designed for ``[simulation] control_period``.
- ``gains`` (feedback-linearizing controllers only; default ``"paper"``): ``"paper"``
  (the Sec. V gains, CARE with Table I's weights), or a table
  ``{method = "care", w_q = 1e6, w_k = 1e4, w_tau = 1.0, convention = "paper"}``
  (weights in [rad⁻¹], [rad N⁻¹ m⁻¹], [N⁻¹ m⁻¹]; ``convention`` ``"paper"`` or
  ``"standard"``, see :mod:`vsc.control.gains`), or
  ``{method = "poles", position = [4 poles], stiffness = [2 poles]}`` (poles in [rad/s]:
  numbers or strings such as ``"-3+1j"``; complex ones in conjugate pairs; a list of n
  such lists gives per-joint poles).
- ``rigid_poles`` (feedback-linearizing controllers on an arm with rigid joints only;
  default: each rigid joint's two dominant position poles of ``gains``): the two poles
  [1/s] of the rigid joints' order-2 error dynamics ë + K_d ė + K_p e = 0 (q̈ = v on a
  ``model = "rigid"`` joint), e.g. ``rigid_poles = [-8, -8]`` for every rigid joint, or a
  list of n such lists (one per joint, in q order; the other joints' rows unused). Exactly
  2 numbers or strings such as ``"-3+1j"`` each, real parts < 0, complex ones a conjugate
  pair (:attr:`vsc.control.OuterLoopGains.rigid`).
- Any other key is one of the controller's options below (a keyword argument of its
  class; numbers or per-joint lists, ``adapt`` a list of names), with its default:

@CONTROLLERS@

``[references]`` (tables of :func:`vsc.references.reference_from_dict`, e.g.
``{type = "filtered_steps", initial = 0.0, steps = [[1.0, 0.5]], bandwidth = 10.0,
order = 5}``; see :mod:`vsc.references.factory` for every type):

- ``q`` (required): desired link positions q_d(t) [rad], C⁴ (4 derivatives); either a
  list of per-joint tables (``[[references.q]]`` blocks, stacked in joint order; a table
  may also cover several joints) or one table for all joints (a one-component table is
  repeated for every joint).
- ``k`` (required unless the model is ``constant``, where it must be absent): desired
  joint stiffness σ_d(t) [N m/rad], C² (2 derivatives); same forms.

``[simulation]`` (the arguments of :func:`vsc.simulation.simulate`):

- ``duration`` (number [s], required, > 0).
- ``mode`` (``"continuous"`` (default) or ``"sampled"``: zero-order hold).
- ``control_period`` (number [s], default 1e-3): hold interval of sampled mode.
- ``integrator`` (``"rk4"`` (default) or a scipy method ``"RK45"``, ``"DOP853"``,
  ``"Radau"``, ``"LSODA"``).
- ``dt`` (number [s], default: chosen from the plant's fastest mode): RK4 step.
- ``rtol``, ``atol`` (numbers, default 1e-10): tolerances of the scipy methods.
- ``sample_period`` (number [s], default 1e-3 s, or ``control_period`` when sampled):
  logging interval.

``[initial]``:

- ``from_reference`` (bool, default true): start at x_d(0), the state from which the
  feedforward reproduces the references exactly (:func:`vsc.control.initial_state`).
  With false, start at rest in the static equilibrium of ``q`` and ``k``.
- ``q`` (number or list [rad]; required when ``from_reference = false``): initial link
  positions.
- ``k`` (number or list [N m/rad], default: the VSA file's ``stiffness_nominal``; only
  with ``from_reference = false``): initial joint stiffness.
- ``perturbation`` (number or list [rad], default 0): added to the initial link
  positions q (θ, s and all rates unchanged), to show the error decay of eqs. (33)–(34).

``[plant]`` (optional: model error; the simulated arm differs from the controller's model,
see :func:`vsc.model.perturbed_plant`). The controller is designed on the nominal arm
(``[robot]``, ``[stiffness]``); the simulation integrates a copy with these scale factors
(numbers for every joint/link, or per-joint lists), and the initial state is computed on
that simulated arm (x_d(0) of its own feedforward, or its own static equilibrium):

- ``link_mass`` (default 1, > 0): scales each link's mass and its whole inertia.
- ``link_inertia`` (default 1, > 0): scales each link's rotational inertia about its
  centre of mass once more.
- ``motor_inertia``, ``motor_damping``, ``link_damping`` (default 1; > 0, >= 0, >= 0):
  scale B, D_m, D_l of the VSA parameters.
- ``payload`` (number [kg], default 0): a point mass on the last link, at
  ``payload_position`` (3 numbers [m] in the last joint's frame; default: the last link's
  centre of mass).
- ``com_shift`` (3 numbers [m], or a list of n such lists; default 0): displacement of
  each link's centre of mass in its joint's frame.
- ``stiffness`` (default 1, > 0): scales the device's stiffness map f(s) (springs whose
  stiffness constant differs from the data sheet, the mechanism as modelled): the true
  elastic torque is c φ and the true joint stiffness c σ; its valid range scales too.

``[actuation]`` (optional: what the motors can do, see :mod:`vsc.simulation.actuation`;
both modes). The applied input is saturated; the results log where (``tau_saturated``,
``u_k_saturated``) and ``meta["actuation"]`` how long:

- ``torque_max`` (number or list [N m], > 0, ``inf`` unlimited; default: the VSA file's
  ``torque_max``, else unlimited): |τ| limit of each motor.
- ``stiffness_input_max`` (number or list in the units of u_k, > 0; default: the VSA
  file's, else unlimited): |u_k| limit.
- ``time_scaling`` (boolean, default false): slow the references uniformly,
  q_d(t/λ) and σ_d(t/λ) (:class:`vsc.references.TimeScaled`), by the smallest λ >= 1
  that keeps the Sec. III feedforward within the limits on the run's sample grid
  (:func:`vsc.simulation.time_scaling.find_time_scale`); the duration becomes λ times
  ``[simulation] duration``. ``meta["time_scaling"]`` records λ;
  :class:`~vsc.exceptions.TimeScalingError` if λ = 100 does not suffice.

``[sensing]`` (optional, ``mode = "sampled"`` only: what the controller sees at its
control instants, see :mod:`vsc.simulation.sensing`; the plant integrates the true state):

- ``encoder_counts`` (integer >= 256, default: exact): counts per revolution of the q and
  θ encoders (positions quantised to 2π/counts [rad]; fewer counts are refused: the
  quantum would exceed the tracking errors, see
  :data:`vsc.simulation.sensing.MIN_ENCODER_COUNTS`).
- ``stiffness_noise`` (number >= 0, default 0): standard deviation of Gaussian noise on
  the measured stiffness slot s [N m/rad for linear springs].
- ``velocity`` (``"true"`` (default), ``"difference"`` or ``"none"``): velocities as
  they are, a backward difference of the measured positions through a first-order
  low-pass, or none at all (positions only: the ``sampled_data`` controller's observer
  estimates the rest, :mod:`vsc.control.observer`; other controllers refuse it).
- ``velocity_filter`` (number [rad/s] > 0, default inf: no filter): that low-pass's
  cut-off.
- ``delay`` (integer >= 0, default 0): computation delay in control periods; it must be
  shorter than the run (fewer periods than ``duration / control_period``). The
  ``sampled_data`` controller compensates it (it predicts its state over the inputs
  already sent); the others only endure it.
- ``seed`` (integer >= 0, default 0): seed of the noise.
"""


def schema_text() -> str:
    """The reference of a scenario file: every table and key, with type, default and units.

    The fixed tables are :data:`_SCHEMA_TEMPLATE`; the ``[stiffness]`` models and the
    ``[controller]`` types with their keys are :func:`stiffness_models_text` and
    :func:`controllers_text`, from the registries. ``vsc.scenario``'s docstring ends with it.

    Returns:
        The text, in reStructuredText.
    """
    return (_SCHEMA_TEMPLATE.replace("@STIFFNESS_MODELS@", stiffness_models_text())
            .replace("@CONTROLLERS@", controllers_text()))
