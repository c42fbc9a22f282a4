"""Scenario files: one TOML file describes a whole closed-loop run.

A scenario names the robot, its stiffness model, the controller and its gains, the
references and the simulation settings. :func:`load_scenario` reads and checks a file
(or a bundled scenario by name, see :func:`bundled_scenarios`), :meth:`Scenario.build`
turns it into a plant, a controller, an initial state and the keyword arguments of
:func:`vsc.simulation.simulate`, and :func:`run_scenario` runs it.

Every unknown key is refused with the nearest valid key suggested, every wrong type or
value names the file and the dotted key (and its line where it can be found), and a TOML
syntax error reports the file and line. docs/scenarios.md holds the same reference with
examples.

Schema (every key, its type, default and units)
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

- ``model`` (string, default ``"direct"``): ``"constant"`` (SEA, eqs. (1)–(2)),
  ``"direct"`` (k = τ_k, eq. (6)), ``"second_order"`` or its synonym ``"preload"``
  (eq. (17) with the built-in :class:`~vsc.stiffness.PreloadMechanism`) or
  ``"antagonistic"`` (appendix, eqs. (36)–(41)).
- ``stiffness_min``, ``stiffness_max`` (number or per-joint list [N m/rad], default: the
  VSA file's range; for ``antagonistic`` the transmission's own range): the valid joint
  stiffness (not for ``constant``).
- ``constant``: ``k`` (number or list [N m/rad], default: the VSA file's
  ``stiffness_nominal``).
- ``second_order``/``preload``: ``inertia`` J_k (1e-6), ``damping`` c_k (2e-5),
  ``reaction`` ε (0.5), numbers or per-joint lists in the k coordinate's units (see
  :class:`~vsc.stiffness.PreloadMechanism`).
- ``antagonistic``: ``transmission`` (``"exponential"`` (default), ``"quadratic"``,
  ``"cubic"`` or ``"qbmove"``) and that transmission's constants (numbers or per-joint
  lists; defaults of :mod:`vsc.stiffness.antagonistic` and :mod:`vsc.stiffness.qbmove`):
  exponential ``a, b, c, d``; quadratic ``a1, a2, b1, b2``; cubic
  ``a1, a2, a3, b1, b2, b3``; qbmove ``k, a`` (the qbmove's sinh springs, use with
  ``[robot] vsa = "qbmove"``). The actuators' inertia and
  damping are the VSA file's ``motor_inertia`` and ``motor_damping``.
- ``joints`` (a mixed arm, :class:`~vsc.stiffness.PerJointStiffness`): one table per
  joint, ``[stiffness.joints.<URDF joint name>]`` (or the joint's index in q order,
  ``[stiffness.joints.0]``; a name wins), each with its own ``model`` and that model's
  keys above (numbers for its one joint; VSA defaults are that joint's entries). The
  other keys of ``[stiffness]``, if any, are the model of the joints not listed (its
  ``model`` is then required); without them every joint must be listed.
  ``references.k`` still has one entry per joint: those of constant-stiffness joints are
  not used (their stiffness is their ``k``; their ``k_des`` is logged as NaN). Rigid
  joints (no motor, no spring) are not supported yet.

``[controller]``:

- ``type`` (string, default ``"dynamic_fl"``): a key of :data:`vsc.control.CONTROLLERS`:
  ``"dynamic_fl"`` (Sec. IV-B, needs ``direct``), ``"static_fl"`` (Sec. IV-A: constant,
  second-order and antagonistic models), ``"motor_pd"`` (motor PD + feedforward
  baseline), ``"feedforward"`` (Sec. III, open loop), ``"sampled_data"`` (the digital
  controller of :class:`vsc.control.CoupledSampledDataController`, designed on the
  coupled arm; the ``fig2_digital`` and ``panda_digital`` scenarios) and
  ``"sampled_data_per_joint"`` (:class:`vsc.control.SampledDataController`, per joint;
  the ``*_digital_per_joint`` scenarios): every model with a stiffness
  input, ``mode = "sampled"`` only, designed for ``[simulation] control_period``.
- ``gains`` (feedback-linearizing controllers only; default ``"paper"``): ``"paper"``
  (the Sec. V gains, CARE with Table I's weights), or a table
  ``{method = "care", w_q = 1e6, w_k = 1e4, w_tau = 1.0, convention = "paper"}``
  (weights in [rad⁻¹], [rad N⁻¹ m⁻¹], [N⁻¹ m⁻¹]; ``convention`` ``"paper"`` or
  ``"standard"``, see :mod:`vsc.control.gains`), or
  ``{method = "poles", position = [4 poles], stiffness = [2 poles]}`` (poles in [rad/s]:
  numbers or strings such as ``"-3+1j"``; complex ones in conjugate pairs; a list of n
  such lists gives per-joint poles).
- Any other key is passed to the controller as a keyword argument; ``motor_pd`` takes
  ``kp`` [N m/rad], ``kd`` [N m s/rad] (numbers or per-joint lists),
  ``motor_bandwidth`` [rad/s] (300), ``motor_damping_ratio`` (1),
  ``stiffness_bandwidth`` [rad/s] (50), ``stiffness_damping_ratio`` (1), and ``adapt``
  (as ``sampled_data``'s below, sampled mode only: the feedforward's model carries the
  estimate);
  ``sampled_data`` takes ``decay_rate`` [1/s] (30), ``weights`` (five LQR weights,
  default [1, 0, 0, 0, 10]), ``schedule_step`` [s] (0.01), ``stiffness_gains`` and
  ``control_period``, and ``adapt`` (a list of names: ``["payload"]`` estimates a payload's
  mass and centre of mass on the last link online and the controller's model follows
  it, :mod:`vsc.control.adaptation`; with ``adapt_every`` [samples] (10),
  ``adapt_filter_bandwidth`` [1/s] (5), ``adapt_forgetting_time`` [s] (none) and
  ``adapt_mass_max`` [kg]; docs/adaptive.md); ``sampled_data_per_joint`` takes
  ``link_poles`` (two poles [1/s], default [-60, -90]),
  ``motor_poles`` ([-500, -700]), ``integrator_pole`` (-30), ``stiffness_gains``
  ([P_k0, P_k1] = [316.2, 25.1], the paper's) and ``control_period`` [s] (default: the
  ``[simulation]`` one; another value is refused when the run starts).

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
  (:func:`vsc.control.time_scaling.find_time_scale`); the duration becomes λ times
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

from __future__ import annotations

import ast
import copy
import dataclasses
import difflib
import importlib.resources
import inspect
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from vsc._labels import joint_label
from vsc._validation import as_vector
from vsc.arm import load_arm, load_vsa_file
from vsc.control import CONTROLLERS, care_gains, initial_state, paper_gains, pole_placement_gains
from vsc.control.gains import CONVENTIONS
from vsc.exceptions import (
    DeflectionRangeError,
    GainError,
    NonFiniteError,
    ParameterError,
    ScenarioError,
    ShapeError,
    StiffnessRangeError,
    VscError,
)
from vsc.model import PERTURBATION_KEYS, VariableStiffnessArm, VsaParameters, perturbed_plant
from vsc.references import REFERENCE_TYPES, Stack, TimeScaled, reference_from_dict
from vsc.simulation import METHODS, MODES, simulate
from vsc.simulation.sensing import (
    ENCODER_COUNTS_REASON,
    MIN_ENCODER_COUNTS,
    SENSING_KEYS,
    VELOCITY_ESTIMATORS,
)
from vsc.simulation.simulate import DEFAULT_SAMPLE_PERIOD
from vsc.stiffness.registry import kinds

__all__ = [
    "CONTROLLER_GAIN_METHODS",
    "STIFFNESS_MODELS",
    "Scenario",
    "bundled_scenario_path",
    "bundled_scenarios",
    "load_scenario",
    "run_scenario",
]


def _stiffness_models() -> dict[str, type]:
    """Scenario name → model class of every registered stiffness model (and its aliases)."""
    out: dict[str, type] = {}
    for kind in kinds():
        for name in (kind.model.kind, *kind.model.scenario_aliases):
            out.setdefault(name, kind.model)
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
# Arguments of the controllers' __init__ that the scenario supplies itself.
_SUPPLIED = ("self", "plant", "q_ref", "k_ref", "gains")


# --------------------------------------------------------------------------------------
# Bundled scenarios.
# --------------------------------------------------------------------------------------


def _bundled_dir() -> Path:
    return Path(str(importlib.resources.files("vsc.scenarios")))


def bundled_scenarios() -> dict[str, Path]:
    """The scenarios that ship with vsc.

    Returns:
        ``{name: path}`` of every ``vsc/scenarios/*.toml``, sorted by name.
    """
    folder = _bundled_dir()
    return {p.stem: p for p in sorted(folder.glob("*.toml"))}


def bundled_scenario_path(name: str) -> Path:
    """The file of the bundled scenario ``name``.

    Args:
        name: A bundled scenario's name, e.g. ``"fig2"``.

    Returns:
        Its path.

    Raises:
        ScenarioError: If there is no such bundled scenario (the error lists them).
    """
    known = bundled_scenarios()
    if name not in known:
        near = difflib.get_close_matches(name, list(known), n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise ScenarioError(name, f"no such file or bundled scenario{hint}: bundled "
                            f"scenarios are {sorted(known)}")
    return known[name]


# --------------------------------------------------------------------------------------
# Locating keys in the file text, for line numbers.
# --------------------------------------------------------------------------------------

_HEADER = re.compile(r"^\s*\[\[?\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")


def _assignment(name: str) -> re.Pattern:
    """``name =`` at the start of a line (possibly dotted) or inside an inline table."""
    leaf = re.escape(name)
    return re.compile(rf"(^\s*(?:[\w\"'-]+\s*\.\s*)*|[{{,]\s*)[\"']?{leaf}[\"']?\s*=")


def _blocks(lines: list[str]) -> list[tuple[str, int, int, int]]:
    """Table blocks ``(header, occurrence, first line, last line)`` (1-based, inclusive).

    The top level is the block ``("", 0, 1, ...)``; ``occurrence`` counts repeated
    ``[[array]]`` headers from 0.
    """
    out = []
    seen: dict[str, int] = {}
    header, occurrence, first = "", 0, 1
    for number, line in enumerate(lines, start=1):
        found = _HEADER.match(line)
        if found:
            out.append((header, occurrence, first, number - 1))
            header = re.sub(r"\s+", "", found.group(1))
            occurrence = seen.get(header, 0)
            seen[header] = occurrence + 1
            first = number
    out.append((header, occurrence, first, len(lines)))
    return out


def _find_line(text: str | None, key: str) -> int | None:
    """Best-effort 1-based line of the dotted ``key`` (e.g. ``"references.q[1].order"``).

    The longest prefix of the key that names a table block (``[simulation]``, the second
    ``[[references.q]]``, ...) selects the block; in it the key's last component is looked
    for as an assignment (also inside inline tables), else the next component; without a
    matching block the last component is looked for anywhere.
    """
    if not text or not key:
        return None
    segments = []
    for part in key.split("."):
        found = re.fullmatch(r"([^\[\]]*)((?:\[\d+\])*)", part)
        if not found or not found.group(1):
            return None
        indices = re.findall(r"\[(\d+)\]", found.group(2))
        segments.append((found.group(1), int(indices[0]) if indices else None))
    lines = text.splitlines()
    blocks = _blocks(lines)
    for size in range(len(segments), -1, -1):
        header = ".".join(name for name, _ in segments[:size])
        index = segments[size - 1][1] if size else None
        matches = [b for b in blocks if b[0] == header]
        if not matches:
            continue
        if index is not None:
            matches = [b for b in matches if b[1] == index]
            if not matches:
                continue
        _, _, first, last = matches[0]
        rest = [name for name, _ in segments[size:]]
        if not rest:
            return first
        for name in (rest[-1], rest[0]):
            pattern = _assignment(name)
            for number in range(first, last + 1):
                if pattern.search(lines[number - 1]):
                    return number
        if size:
            return first
    pattern = _assignment(segments[-1][0])
    for number, line in enumerate(lines, start=1):
        if pattern.search(line):
            return number
    return None


# --------------------------------------------------------------------------------------
# Value checks.
# --------------------------------------------------------------------------------------


class _Checker:
    """Raises :class:`ScenarioError` for one file, with the key's line."""

    def __init__(self, path: str, text: str | None):
        self.path = path
        self.text = text

    def error(self, key: str | None, reason: str) -> ScenarioError:
        line = _find_line(self.text, key) if key else None
        return ScenarioError(self.path, reason, key=key, line=line)

    def keys(self, table: Mapping[str, Any], allowed: tuple[str, ...], where: str) -> None:
        for key in table:
            if key in allowed:
                continue
            dotted = f"{where}.{key}" if where else key
            near = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
            hint = f"did you mean {near[0]!r}? " if near else ""
            scope = f"[{where}]" if where else "the top level"
            raise self.error(dotted, f"unknown key {key!r}: {hint}valid keys in {scope} are "
                             f"{list(allowed)}")

    def table(self, data: Mapping[str, Any], key: str, where: str) -> dict[str, Any]:
        value = data.get(key, {})
        if not isinstance(value, Mapping):
            dotted = f"{where}.{key}" if where else key
            raise self.error(dotted, f"must be a table ([{dotted}]), got "
                             f"{type(value).__name__} {value!r}")
        return dict(value)

    def string(self, value: Any, key: str, choices: tuple[str, ...] | None = None) -> str:
        if not isinstance(value, str):
            valid = f"one of {list(choices)}" if choices else "a string"
            raise self.error(key, f"must be {valid}, got {type(value).__name__} {value!r}")
        if choices is not None and value not in choices:
            near = difflib.get_close_matches(value, choices, n=1, cutoff=0.6)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise self.error(key, f"{value!r} is not valid{hint}: must be one of "
                             f"{list(choices)}")
        return value

    def number(self, value: Any, key: str, positive: bool = False,
               nonnegative: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, f"must be a number, got {type(value).__name__} {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(key, f"{value!r} must be a finite number")
        if positive and not value > 0:
            raise self.error(key, f"{value!r} must be > 0")
        if nonnegative and not value >= 0:
            raise self.error(key, f"{value!r} must be >= 0")
        return value

    def numbers(self, value: Any, key: str, **kwargs: Any) -> float | list[float]:
        """A number or a non-empty list of numbers (per joint)."""
        if isinstance(value, list):
            if not value:
                raise self.error(key, "must be a number or a non-empty list of numbers")
            return [self.number(v, f"{key}", **kwargs) for v in value]
        return self.number(value, key, **kwargs)

    def boolean(self, value: Any, key: str) -> bool:
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false, got {type(value).__name__} "
                             f"{value!r}")
        return value


# --------------------------------------------------------------------------------------
# The scenario.
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Scenario:
    """A checked scenario: everything a closed-loop run needs, as plain data.

    Build one with :func:`load_scenario` (or :meth:`from_dict`); the fields hold the
    file's values with defaults filled in. See the module docstring for the schema.

    Attributes:
        name: Short name (the output folder of ``vsc simulate``).
        description: One line about it.
        robot: The ``load_arm`` source (a name, or an absolute URDF path).
        lock: Joints to lock, or None for the robot's default locks.
        vsa: VSA parameters: a bundled name, an absolute file path, a table, or None
            for the robot's own file.
        stiffness: ``{"model": ..., **parameters}`` of the stiffness model.
        controller: The :data:`vsc.control.CONTROLLERS` key.
        gains: ``"paper"``, a ``care``/``poles`` table, or None (no outer loop).
        controller_options: Further keyword arguments of the controller.
        q_reference: The ``references.q`` table(s).
        k_reference: The ``references.k`` table(s), or None (constant stiffness).
        simulation: The ``[simulation]`` table (``duration`` [s] and the options given).
        initial: The ``[initial]`` table with ``from_reference`` filled in.
        plant: The ``[plant]`` table: :func:`vsc.model.perturbed_plant` factors of the
            simulated arm (empty: the controller's model is the plant).
        actuation: The ``[actuation]`` table: actuator limits overriding the VSA file's
            (:mod:`vsc.simulation.actuation`), passed to ``simulate``.
        sensing: The ``[sensing]`` table (:mod:`vsc.simulation.sensing`; sampled mode),
            passed to ``simulate`` as ``sensing``.
        path: The file it was read from (None if built from a dict).
        data: The file's raw table (for the results' metadata).
        allow_external_meshes: ``[robot] allow_external_meshes``: whether the arm may
            read meshes outside its own folders.
    """

    name: str
    description: str
    robot: str
    lock: tuple[str, ...] | None
    vsa: str | dict[str, Any] | None
    stiffness: dict[str, Any]
    controller: str
    gains: str | dict[str, Any] | None
    controller_options: dict[str, Any]
    q_reference: list[dict[str, Any]] | dict[str, Any]
    k_reference: list[dict[str, Any]] | dict[str, Any] | None
    simulation: dict[str, Any]
    initial: dict[str, Any]
    plant: dict[str, Any] = field(default_factory=dict)
    actuation: dict[str, Any] = field(default_factory=dict)
    sensing: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None
    data: dict[str, Any] = field(default_factory=dict, repr=False)
    allow_external_meshes: bool = False
    #: References already built from the tables (filled by :meth:`from_dict`).
    built_references: dict[str, list[Any]] = field(default_factory=dict, repr=False,
                                                   compare=False)

    # ---------------------------------------------------------------- reading
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], path: str | os.PathLike | None = None,
                  text: str | None = None) -> Scenario:
        """Check a scenario table (a parsed TOML file) and fill in the defaults.

        Args:
            data: The table.
            path: The file it came from (for messages, relative paths and the default
                name); None for an in-memory table.
            text: The file's text, used to find line numbers for errors.

        Returns:
            The scenario.

        Raises:
            ScenarioError: If a key is unknown (with the nearest valid key), missing, of
                the wrong type or has an invalid value.
        """
        where = str(path) if path is not None else "<scenario>"
        check = _Checker(where, text)
        if not isinstance(data, Mapping):
            raise check.error(None, "a scenario must be a table")
        data = copy.deepcopy(dict(data))
        check.keys(data, _TOP_KEYS, "")
        base = Path(path).resolve().parent if path is not None else Path.cwd()

        default_name = Path(path).stem if path is not None else "scenario"
        name = check.string(data.get("name", default_name), "name")
        if not name or not re.fullmatch(r"[\w.+-]+", name):
            raise check.error("name", f"{name!r} must be a non-empty name of letters, digits "
                              "and _ . + - (it names the output folder)")
        description = check.string(data.get("description", ""), "description")

        robot_t = check.table(data, "robot", "")
        check.keys(robot_t, _ROBOT_KEYS, "robot")
        if "source" not in robot_t:
            raise check.error("robot", "missing key 'source': a bundled robot name, an "
                              "example-robot-data name (see `vsc robots`) or a URDF path")
        source = check.string(robot_t["source"], "robot.source")
        if _is_path(source):
            source = str((base / source).resolve())
        lock = None
        if "lock" in robot_t:
            lock_v = robot_t["lock"]
            if not isinstance(lock_v, list) or not all(isinstance(j, str) for j in lock_v):
                raise check.error("robot.lock", f"must be a list of joint names, got {lock_v!r}")
            lock = tuple(lock_v)
        allow_external = check.boolean(robot_t.get("allow_external_meshes", False),
                                       "robot.allow_external_meshes")
        vsa = robot_t.get("vsa")
        if vsa is not None:
            if isinstance(vsa, Mapping):
                vsa = dict(vsa)
            elif isinstance(vsa, str):
                if _is_path(vsa):
                    vsa = str((base / vsa).resolve())
            else:
                raise check.error("robot.vsa", "must be a bundled name, a path to a .vsa.toml "
                                  f"file or a table, got {type(vsa).__name__} {vsa!r}")

        stiffness = _check_stiffness(check, check.table(data, "stiffness", ""))
        controller, gains, options = _check_controller(check,
                                                       check.table(data, "controller", ""))
        refs = check.table(data, "references", "")
        check.keys(refs, _REFERENCE_KEYS, "references")
        if "q" not in refs:
            raise check.error("references", "missing key 'q': the desired link positions "
                              "(a list of per-joint reference tables, or one table)")
        built: dict[str, list[Any]] = {}
        q_ref = _check_reference(check, refs["q"], "references.q", built)
        constant = not _stiffness_has_input(stiffness)
        if constant and "k" in refs:
            raise check.error("references.k", "a constant-stiffness model has no stiffness "
                              "reference: remove references.k (or choose another model)")
        if not constant and "k" not in refs:
            raise check.error("references", "missing key 'k': the desired joint stiffness "
                              "[N m/rad] (required by stiffness model "
                              f"{stiffness.get('model') or 'of the joints'!r})")
        k_ref = (_check_reference(check, refs["k"], "references.k", built)
                 if "k" in refs else None)

        simulation = _check_simulation(check, check.table(data, "simulation", ""))
        initial = _check_initial(check, check.table(data, "initial", ""))
        plant = _check_plant(check, check.table(data, "plant", ""))
        actuation = _check_actuation(check, check.table(data, "actuation", ""))
        sensing = _check_sensing(check, check.table(data, "sensing", ""),
                                 simulation.get("mode", "continuous"))
        return cls(name=name, description=description, robot=source, lock=lock, vsa=vsa,
                   stiffness=stiffness, controller=controller, gains=gains,
                   controller_options=options, q_reference=q_ref, k_reference=k_ref,
                   simulation=simulation, initial=initial, plant=plant, actuation=actuation,
                   sensing=sensing,
                   path=Path(path).resolve() if path is not None else None, data=data,
                   allow_external_meshes=allow_external, built_references=built)

    def with_simulation(self, **options: Any) -> Scenario:
        """A copy with some ``[simulation]`` values replaced (e.g. ``duration=0.2``).

        Raises:
            ScenarioError: If a key or value is invalid.
        """
        check = _Checker(str(self.path) if self.path else "<scenario>", None)
        merged = _check_simulation(check, {**self.simulation, **options})
        data = copy.deepcopy(self.data)
        data.setdefault("simulation", {}).update(options)
        return dataclasses.replace(self, simulation=merged, data=data)

    def with_plant(self, **factors: Any) -> Scenario:
        """A copy whose simulated arm has these ``[plant]`` values (replacing the table).

        Args:
            **factors: Keys of ``[plant]`` (:data:`vsc.model.PERTURBATION_KEYS`), e.g.
                ``motor_inertia=0.9``; none gives back the nominal plant.

        Raises:
            ScenarioError: If a key or value is invalid.
        """
        check = _Checker(str(self.path) if self.path else "<scenario>", None)
        plant = _check_plant(check, dict(factors))
        data = copy.deepcopy(self.data)
        if plant:
            data["plant"] = dict(factors)
        else:
            data.pop("plant", None)
        return dataclasses.replace(self, plant=plant, data=data)

    def describe(self) -> dict[str, Any]:
        """JSON-able description for the results' metadata: name, file and raw table."""
        return {"name": self.name, "description": self.description,
                "path": str(self.path) if self.path else None, "data": self.data}

    # ---------------------------------------------------------------- building
    def _check(self) -> _Checker:
        text = None
        if self.path is not None:
            try:
                text = self.path.read_text(encoding="utf-8")
            except OSError:
                text = None
        return _Checker(str(self.path) if self.path else "<scenario>", text)

    def build(self) -> tuple[Any, Any, np.ndarray, dict[str, Any]]:
        """Make the plant, the controller, the initial state and the simulate options.

        Returns:
            ``(plant, controller, x0, sim_kwargs)``: a
            :class:`vsc.model.VariableStiffnessArm` (with a ``[plant]`` table the
            perturbed arm that is simulated; the controller keeps the nominal one as
            ``controller.plant``), a :class:`vsc.control.Controller`,
            the initial state (6n,) and the keyword arguments of
            :func:`vsc.simulation.simulate` (``duration`` and the ``[simulation]``
            options given), so that ``simulate(plant, controller, x0=x0, **sim_kwargs)``
            runs the scenario.

        Raises:
            ScenarioError: If the robot, VSA file, stiffness model, references, gains,
                controller or initial state cannot be made from the values (the cause,
                e.g. :class:`~vsc.exceptions.RobotNotFoundError`, is chained).
        """
        check = self._check()
        plant, params = self._nominal_plant(check)
        n = plant.n

        q_ref = self._build_reference(check, self.q_reference, "references.q", n)
        k_ref = (self._build_reference(check, self.k_reference, "references.k", n)
                 if self.k_reference is not None else None)
        options = {**self.simulation, **self.actuation}
        if options.pop("time_scaling", False):
            q_ref, k_ref, options["duration"] = self._time_scaled(plant, q_ref, k_ref, options)
        controller = self._build_controller(check, plant, q_ref, k_ref, n)
        if self.plant:
            try:
                plant = perturbed_plant(plant, **self.plant)
            except VscError as exc:
                name = getattr(exc, "name", None)
                key = f"plant.{name}" if name in self.plant else "plant"
                raise check.error(key, _message(exc)) from exc
            params = plant.params
        x0 = self._build_initial(check, plant, q_ref, k_ref, params, n)
        if self.sensing:
            options["sensing"] = dict(self.sensing)
        return plant, controller, x0, options

    def build_plant(self) -> Any:
        """The arm the controller is designed on: ``[robot]`` and ``[stiffness]``, no ``[plant]``.

        Returns:
            The nominal :class:`vsc.model.VariableStiffnessArm` (what ``build()`` gives the
            controller as its model).

        Raises:
            ScenarioError: If the robot, VSA file or stiffness model cannot be made.
        """
        return self._nominal_plant(self._check())[0]

    def _nominal_plant(self, check: _Checker) -> tuple[Any, Any]:
        """The nominal plant and its VSA parameters (see :meth:`build_plant`)."""
        try:
            arm = load_arm(self.robot, lock=list(self.lock) if self.lock is not None else None,
                           allow_external_meshes=self.allow_external_meshes)
        except (VscError, OSError) as exc:
            raise check.error("robot.source", _message(exc)) from exc
        n = arm.n

        key = "robot.vsa"
        try:
            if isinstance(self.vsa, dict):
                params = VsaParameters.from_dict(self.vsa, n, arm.joint_names)
            elif self.vsa is None:
                params = VsaParameters.from_dict(load_vsa_file(arm), n)
            else:
                params = VsaParameters.from_dict(load_vsa_file(self.vsa, arm.joint_names), n)
        except (VscError, OSError) as exc:
            hint = ("" if self.vsa is not None else
                    f"; robot {arm.name!r} has no VSA file of its own: give [robot] vsa = "
                    "a .vsa.toml file, a bundled name or a table")
            raise check.error(key, _message(exc) + hint) from exc

        if "joints" in self.stiffness:
            stiffness, low, high = self._build_mixed_stiffness(check, arm, params, n)
        else:
            stiffness = self._build_stiffness(check, params, n)
            low, high = self._range_overrides(self.stiffness, type(stiffness), params,
                                              np.arange(n), params.stiffness_min,
                                              params.stiffness_max)
        if low is not None:
            low = np.broadcast_to(low, (n,))
            high = np.broadcast_to(high, (n,))
            nominal = params.stiffness_nominal
            if np.any(nominal < low) or np.any(nominal > high):
                nominal = None
            try:
                params = dataclasses.replace(params, stiffness_min=low, stiffness_max=high,
                                             stiffness_nominal=nominal)
            except VscError as exc:
                raise check.error("stiffness", _message(exc)) from exc
        try:
            plant = VariableStiffnessArm(arm, stiffness, params)
        except VscError as exc:
            raise check.error("stiffness", _message(exc)) from exc

        return plant, params

    def _time_scaled(self, plant: Any, q_ref: Any, k_ref: Any,
                     options: dict[str, Any]) -> tuple[Any, Any, float]:
        """``[actuation] time_scaling``: the references slowed by the smallest λ that fits.

        Raises:
            ScenarioError: If no limit is finite (nothing to scale for).
            TimeScalingError: If no λ <= :data:`vsc.control.time_scaling.MAX_TIME_SCALE`
                keeps the feedforward within the limits.
        """
        # local: time_scaling imports the compiled loop (numba kernels), ~0.5 s at import
        from vsc.control.time_scaling import find_time_scale

        sampled = options.get("mode", "continuous") == "sampled"
        period = options.get("sample_period", options.get("control_period", 1e-3)
                             if sampled else DEFAULT_SAMPLE_PERIOD)
        duration = float(options["duration"])
        try:
            scale = find_time_scale(plant, q_ref, k_ref, duration, float(period),
                                    options.get("torque_max"),
                                    options.get("stiffness_input_max"))
        except ParameterError as exc:  # no finite limit to scale for
            raise self._check().error("actuation.time_scaling", _message(exc) + ": set "
                                      "[actuation] torque_max (or the VSA file's)") from exc
        except VscError as exc:
            if hasattr(exc, "add_note"):
                exc.add_note(f"(while choosing [actuation] time_scaling of {self.name!r})")
            raise
        k_scaled = TimeScaled(k_ref, scale.factor) if k_ref is not None else None
        return TimeScaled(q_ref, scale.factor), k_scaled, scale.factor * duration

    def _build_stiffness(self, check: _Checker, params: Any, n: int,
                         table: dict[str, Any] | None = None,
                         where: str = "stiffness") -> Any:
        table = self.stiffness if table is None else table
        spec = {k: v for k, v in table.items() if k != "joints"}
        model = _stiffness_models()[spec.pop("model")]
        try:
            return model.from_scenario(spec, params)
        except VscError as exc:
            key = f"{where}.{exc.name}" if isinstance(exc, ParameterError) else where
            if key != where and key.split(".")[-1] not in table:
                key = where
            raise check.error(key, _message(exc)) from exc

    @staticmethod
    def _range_overrides(table: dict[str, Any], model: type, params: Any,
                         joints: np.ndarray, low: np.ndarray,
                         high: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The arm's range with a ``[stiffness]`` table's ``stiffness_min/max`` on ``joints``.

        Returns ``(None, None)`` when the table narrows nothing (no keys, or a model with a
        range of its own, ``uses_vsa_range`` False).
        """
        keys = [k for k in ("stiffness_min", "stiffness_max") if k in table]
        if not keys or not model.uses_vsa_range:
            return None, None
        low, high = np.array(low, dtype=float), np.array(high, dtype=float)
        if "stiffness_min" in table:
            low[joints] = np.broadcast_to(np.asarray(table["stiffness_min"], float),
                                          joints.shape)
        if "stiffness_max" in table:
            high[joints] = np.broadcast_to(np.asarray(table["stiffness_max"], float),
                                           joints.shape)
        return low, high

    def _build_mixed_stiffness(self, check: _Checker, arm: Any, params: Any,
                               n: int) -> tuple[Any, np.ndarray | None, np.ndarray | None]:
        """The :class:`~vsc.stiffness.PerJointStiffness` of ``[stiffness.joints.*]``.

        Returns:
            The model and the arm's range narrowed by the tables' ``stiffness_min/max``
            (``(None, None)`` if none narrows it).

        Raises:
            ScenarioError: If a table names no joint of the arm, two tables name one
                joint, or a joint has no model (the message lists the arm's joints).
        """
        from vsc.stiffness import PerJointStiffness

        names = tuple(arm.joint_names)
        listed: dict[int, str] = {}
        for key in self.stiffness["joints"]:
            where = f"stiffness.joints.{key}"
            if key in names:
                index = names.index(key)
            elif re.fullmatch(r"\d+", key) and int(key) < n:
                index = int(key)
            else:
                near = difflib.get_close_matches(key, names, n=1, cutoff=0.6)
                hint = f" (did you mean {near[0]!r}?)" if near else ""
                raise check.error(where, f"robot {arm.name!r} has no joint {key!r}{hint}: "
                                  f"name a joint of {list(names)} or give its index "
                                  f"0..{n - 1} in q order")
            if index in listed:
                raise check.error(where, f"joint {names[index]!r} has two tables: "
                                  f"[stiffness.joints.{listed[index]}] and [{where}]")
            listed[index] = key
        rest = np.array([i for i in range(n) if i not in listed], dtype=np.int64)
        default = {k: v for k, v in self.stiffness.items() if k != "joints"}
        if rest.size and "model" not in default:
            raise check.error("stiffness.joints", "joints "
                              f"{[names[i] for i in rest]} have no stiffness model: add a "
                              "[stiffness.joints.<name>] table for each, or a default "
                              "[stiffness] model for the joints not listed")
        groups = []
        low, high = params.stiffness_min, params.stiffness_max
        narrowed = False
        if rest.size:
            model = self._build_stiffness(check, _joint_params(params, rest), rest.size,
                                          default, "stiffness")
            groups.append((rest, model))
            lo, hi = self._range_overrides(default, type(model), params, rest, low, high)
            if lo is not None:
                low, high, narrowed = lo, hi, True
        for index, key in sorted(listed.items()):
            table = self.stiffness["joints"][key]
            joints = np.array([index], dtype=np.int64)
            model = self._build_stiffness(check, _joint_params(params, joints), 1, table,
                                          f"stiffness.joints.{key}")
            groups.append((joints, model))
            lo, hi = self._range_overrides(table, type(model), params, joints, low, high)
            if lo is not None:
                low, high, narrowed = lo, hi, True
        try:
            model = PerJointStiffness(groups)
        except VscError as exc:
            raise check.error("stiffness.joints", _message(exc)) from exc
        return (model, low, high) if narrowed else (model, None, None)

    def _build_reference(self, check: _Checker, spec: Any, key: str, n: int) -> Any:
        try:
            parts = self.built_references.get(key)
            if parts is None:
                items = spec if isinstance(spec, list) else [spec]
                parts = [reference_from_dict(d, f"{key}[{i}]" if isinstance(spec, list)
                                             else key) for i, d in enumerate(items)]
            if isinstance(spec, list):
                ref = parts[0] if len(parts) == 1 else Stack(parts)
            else:
                ref = parts[0]
                if ref.n == 1 and n > 1:
                    ref = Stack([ref] * n)
        except VscError as exc:
            raise _reference_error(check, exc, key) from exc
        if ref.n != n:
            count = len(spec) if isinstance(spec, list) else 1
            raise check.error(key, f"the reference has {ref.n} components ({count} "
                              f"table(s)) but robot {self.robot!r} has {n} joints: give one "
                              "table per joint, or one table for all joints")
        return ref

    def _build_controller(self, check: _Checker, plant: Any, q_ref: Any, k_ref: Any,
                          n: int) -> Any:
        cls = CONTROLLERS[self.controller]
        kwargs = dict(self.controller_options)
        if self.gains is not None:
            kwargs["gains"] = self._build_gains(check, n)
        if ("control_period" in inspect.signature(cls.__init__).parameters
                and "control_period" not in kwargs):
            # a sampled-data law is designed for the run's hold interval
            kwargs["control_period"] = self.simulation.get("control_period", 1e-3)
        try:
            return cls(plant, q_ref, k_ref, **kwargs)
        except VscError as exc:
            key = "controller"
            if isinstance(exc, (ParameterError, ShapeError, NonFiniteError)):
                name = getattr(exc, "name", "")
                if name in self.controller_options:
                    key = f"controller.{name}"
                elif name in ("q_ref", "k_ref"):
                    key = "references." + name[0]
            raise check.error(key, _message(exc)) from exc

    def _build_gains(self, check: _Checker, n: int) -> Any:
        spec = self.gains
        try:
            if spec == "paper":
                return paper_gains(n)
            if spec["method"] == "care":
                return care_gains(n, spec.get("w_q", 1e6), spec.get("w_k", 1e4),
                                  spec.get("w_tau", 1.0), spec.get("convention", "paper"))
            return pole_placement_gains(n, spec["position"], spec["stiffness"])
        except (GainError, ParameterError) as exc:
            raise check.error("controller.gains", _message(exc)) from exc

    def _build_initial(self, check: _Checker, plant: Any, q_ref: Any, k_ref: Any,
                       params: Any, n: int) -> np.ndarray:
        init = self.initial
        try:
            if init["from_reference"]:
                x0 = initial_state(plant, q_ref, k_ref, 0.0)
            else:
                q = as_vector("initial.q", init["q"], n)
                k = as_vector("initial.k", init.get("k", params.stiffness_nominal), n)
                if "k" not in init:  # a constant-stiffness joint's σ is its own k
                    model = plant.stiffness
                    fixed = ~model.stiffness_inputs(n)
                    if fixed.any():
                        own = model.joint_stiffness(q, q, np.where(fixed, model.fixed_slot(n),
                                                                   1.0))
                        k = np.where(fixed, own, k)
                x0 = plant.equilibrium_state(q, k)
            if "perturbation" in init:
                x0 = np.array(x0, dtype=float)
                x0[:n] += as_vector("initial.perturbation", init["perturbation"], n)
            plant.check_state(x0, 0.0)
        except StiffnessRangeError as exc:
            if "stiffness" in self.plant:  # the scaled range, not the initial state, is off
                raise check.error("plant.stiffness", self._stiffness_factor_reason(
                    plant, k_ref, params, exc)) from exc
            if init["from_reference"] and k_ref is not None:  # σ_d(0) is at fault
                raise self.locate_stiffness_reference(exc, plant, check) from exc
            key = "initial.k" if "k" in init else "initial"
            raise check.error(key, _range_reason(exc, plant)) from exc
        except DeflectionRangeError as exc:
            key = "initial.perturbation" if "perturbation" in init else "initial"
            raise check.error(key, f"the initial state is not physical: {_message(exc)}"
                              + ("; [initial] perturbation is added to the link positions "
                                 "q (in [rad]) with the motors where they are" if
                                 "perturbation" in init else "")) from exc
        except VscError as exc:
            raise check.error("initial", _message(exc)) from exc
        return x0

    def _stiffness_factor_reason(self, plant: Any, k_ref: Any, params: Any,
                                 exc: StiffnessRangeError) -> str:
        """Why ``[plant] stiffness`` leaves the initial stiffness outside the device's range.

        The factor c scales each joint's range [σ_min, σ_max] to [c σ_min, c σ_max]; its
        initial stiffness σ₀ (σ_d(0), or ``[initial] k``) is inside for c in
        [σ₀ / σ_max, σ₀ / σ_min], and every joint's for the intersection.
        """
        n = plant.n
        factor = np.broadcast_to(np.asarray(self.plant["stiffness"], float), (n,))
        low, high = (np.asarray(b, float) / factor for b in plant.stiffness_bounds())
        if self.initial["from_reference"] and k_ref is not None:
            sigma0 = np.asarray(k_ref.evaluate(0.0, 0)[0], float)
        else:
            sigma0 = np.broadcast_to(np.asarray(self.initial.get(
                "k", params.stiffness_nominal), float), (n,))
        lowest, highest = sigma0 / high, sigma0 / low
        valid = (f"a factor in [{lowest.max():.4g}, {highest.min():.4g}] keeps every "
                 "joint's inside" if lowest.max() <= highest.min() else
                 "no single factor keeps every joint's inside; per joint: " + ", ".join(
                     f"[{a:.4g}, {b:.4g}]" for a, b in zip(lowest, highest)))
        names = list(plant.joint_names)
        i = names.index(exc.joint) if exc.joint in names else int(exc.joint)
        return (f"[plant] stiffness = {self.plant['stiffness']!r} scales the device's "
                f"stiffness range, here joint {exc.joint!r}'s [{low[i]:.6g}, "
                f"{high[i]:.6g}] N m/rad, to [{exc.low:.6g}, {exc.high:.6g}] "
                f"N m/rad, which leaves out its initial stiffness {exc.value:.6g} N m/rad; "
                f"{valid} (initial stiffness {np.round(sigma0, 6).tolist()} N m/rad)")

    def locate_stiffness_reference(self, exc: StiffnessRangeError, plant: Any,
                                   check: _Checker | None = None) -> ScenarioError:
        """The error of a stiffness reference out of range, at its own table and line.

        Args:
            exc: The range error (its ``joint`` an index or a name of ``plant``'s joints).
            plant: The plant the scenario built.
            check: The file's checker (default: a new one of :attr:`path`).

        Returns:
            A :class:`ScenarioError` at the ``references.k`` table that gives the joint,
            naming the joint as the plots do (:func:`vsc._labels.joint_label`).
        """
        check = self._check() if check is None else check
        index = _joint_index(exc.joint, plant)
        key = "references.k"
        spec = self.k_reference
        if isinstance(spec, list) and index is not None:
            parts = self.built_references.get(key) or [
                reference_from_dict(d, f"{key}[{i}]") for i, d in enumerate(spec)]
            start = 0
            for i, part in enumerate(parts):
                if start <= index < start + part.n:
                    key = f"{key}[{i}]"
                    break
                start += part.n
        return check.error(key, _range_reason(exc, plant, "stiffness reference"))


# --------------------------------------------------------------------------------------
# Section checks.
# --------------------------------------------------------------------------------------


def _is_path(source: str) -> bool:
    return ("/" in source or os.sep in source or source.endswith((".urdf", ".toml"))
            or source.startswith("."))


def _message(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _joint_index(joint: Any, plant: Any) -> int | None:
    """The 0-based index of a joint given by index or by name (None if not found)."""
    if isinstance(joint, (int, np.integer)) and not isinstance(joint, bool):
        return int(joint)
    names = list(getattr(plant, "joint_names", ()) or ())
    return names.index(joint) if joint in names else None


def _range_label(exc: StiffnessRangeError, plant: Any) -> str:
    """The joint of a stiffness range error, named as the plots name it."""
    index = _joint_index(exc.joint, plant)
    names = list(getattr(plant, "joint_names", ()) or ())
    if index is None:
        return f"joint {exc.joint!r}"
    return joint_label(index, names[index] if index < len(names) else None)


def _range_reason(exc: StiffnessRangeError, plant: Any, what: str | None = None) -> str:
    """A stiffness range error's reason, the joint named as the plots name it."""
    label = _range_label(exc, plant)
    when = f" at t = {exc.time:.6g} s" if exc.time is not None else ""
    return (f"{label}: {what or exc.what} {exc.value:.6g} N m/rad{when} is outside the "
            f"range [{exc.low:.6g}, {exc.high:.6g}] N m/rad of the stiffness model "
            "(and must be > 0)")


#: Joint kinds a scenario may name that vsc does not model yet (the message says so).
_UNSUPPORTED_MODELS = {
    "rigid": "rigid joints (no motor, no spring: the state would hold no θ, s for them) are "
             "not supported yet; model the joint as 'constant' with a stiff spring, or lock "
             "it ([robot] lock)",
}


def _stiffness_has_input(stiffness: dict[str, Any]) -> bool:
    """Whether some model a checked ``[stiffness]`` names has a stiffness input."""
    models = _stiffness_models()
    named = [stiffness["model"]] if stiffness.get("model") else []
    named += [t["model"] for t in stiffness.get("joints", {}).values()]
    return any(models[name].has_stiffness_input for name in named)


def _check_stiffness(check: _Checker, table: dict[str, Any]) -> dict[str, Any]:
    if "joints" not in table:
        return _check_one_stiffness(check, table, "stiffness")
    joints = table["joints"]
    if not isinstance(joints, Mapping) or not joints:
        raise check.error("stiffness.joints", "must be one table per joint, "
                          "[stiffness.joints.<URDF joint name>] with its 'model' and keys, "
                          f"got {type(joints).__name__} {joints!r}")
    rest = {k: v for k, v in table.items() if k != "joints"}
    out: dict[str, Any] = {}
    if rest:
        if "model" not in rest:
            raise check.error("stiffness", "with [stiffness.joints.*] tables the other keys "
                              f"of [stiffness] ({sorted(rest)}) are the model of the joints "
                              "not listed: give its 'model'")
        out = _check_one_stiffness(check, rest, "stiffness")
    per_joint: dict[str, Any] = {}
    for name, spec in joints.items():
        where = f"stiffness.joints.{name}"
        if not isinstance(spec, Mapping):
            raise check.error(where, f"must be a table ([{where}]) with the joint's 'model', "
                              f"got {type(spec).__name__} {spec!r}")
        if "model" not in spec:
            raise check.error(where, f"missing key 'model': joint {name!r}'s stiffness "
                              f"model, one of {list(_stiffness_models())}")
        per_joint[str(name)] = _check_one_stiffness(check, dict(spec), where)
    out["joints"] = per_joint
    return out


def _check_one_stiffness(check: _Checker, table: dict[str, Any], where: str) -> dict[str, Any]:
    models = _stiffness_models()
    name = table.get("model", "direct")
    if isinstance(name, str) and name in _UNSUPPORTED_MODELS:
        raise check.error(f"{where}.model", f"{name!r}: {_UNSUPPORTED_MODELS[name]}; valid "
                          f"models are {list(models)}")
    name = check.string(name, f"{where}.model", tuple(models))
    model = models[name]
    out: dict[str, Any] = {"model": name}
    # choices first (the other keys may depend on them: a transmission's constants)
    for key, rule in model.scenario_keys(table).items():
        if isinstance(rule, tuple):
            out[key] = check.string(table.get(key, rule[0]), f"{where}.{key}", rule)
    rules = model.scenario_keys({**table, **out})
    check.keys(table, ("model", *rules), where)
    signs = {"positive": {"positive": True}, "nonnegative": {"nonnegative": True}}
    for key, value in table.items():
        if key == "model" or isinstance(rules[key], tuple):
            continue
        out[key] = check.numbers(value, f"{where}.{key}", **signs.get(rules[key], {}))
    return out


def _joint_params(params: Any, joints: np.ndarray) -> Any:
    """The VSA parameters of some joints (their entries of every per-joint array)."""
    values = {}
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if f.init and isinstance(value, np.ndarray):
            values[f.name] = value[joints]
    return dataclasses.replace(params, **values)


def _controller_options(kind: str) -> tuple[tuple[str, ...], bool]:
    params = inspect.signature(CONTROLLERS[kind].__init__).parameters
    options = tuple(p for p in params if p not in _SUPPLIED)
    return options, "gains" in params


def _check_controller(check: _Checker, table: dict[str, Any]
                      ) -> tuple[str, str | dict[str, Any] | None, dict[str, Any]]:
    kind = check.string(table.get("type", "dynamic_fl"), "controller.type",
                        tuple(CONTROLLERS))
    options, has_gains = _controller_options(kind)
    allowed = ("type",) + (("gains",) if has_gains else ()) + options
    if "gains" in table and not has_gains:
        raise check.error("controller.gains", f"controller {kind!r} has no outer-loop gains: "
                          f"its options are {list(options)} (gains belong to 'dynamic_fl' "
                          "and 'static_fl')")
    check.keys(table, allowed, "controller")
    gains: str | dict[str, Any] | None = None
    if has_gains:
        gains = _check_gains(check, table.get("gains", "paper"))
    out = {}
    for key in options:
        if key not in table:
            continue
        value = table[key]
        if key == "adapt":  # names of what the controller estimates online
            out[key] = _check_adapt(check, value)
        elif isinstance(value, (list, int, float)) and not isinstance(value, bool):
            out[key] = check.numbers(value, f"controller.{key}")
        else:
            raise check.error(f"controller.{key}", f"must be a number or a list of numbers, "
                              f"got {type(value).__name__} {value!r}")
    return kind, gains, out


def _check_adapt(check: _Checker, value: Any) -> list[str]:
    """``[controller] adapt``: a list of :data:`vsc.control.adaptation.ADAPT_PARAMETERS`."""
    from vsc.control.adaptation import ADAPT_PARAMETERS

    if not isinstance(value, list):
        raise check.error("controller.adapt", f"must be a list of names from "
                          f"{list(ADAPT_PARAMETERS)}, got {type(value).__name__} {value!r}")
    names = [check.string(v, "controller.adapt", ADAPT_PARAMETERS) for v in value]
    if len(set(names)) != len(names):
        raise check.error("controller.adapt", f"{value!r} names a parameter twice")
    return names


def _pole(value: Any, key: str, check: _Checker) -> complex:
    if isinstance(value, bool):
        raise check.error(key, f"pole {value!r} must be a number or a string like '-3+1j'")
    if isinstance(value, (int, float)):
        return complex(value)
    if isinstance(value, str):
        try:
            return complex(value.replace(" ", "").replace("i", "j"))
        except ValueError:
            pass
    raise check.error(key, f"pole {value!r} must be a number or a string like '-3+1j'")


def _poles(check: _Checker, value: Any, count: int, key: str) -> list:
    if not isinstance(value, list) or not value:
        raise check.error(key, f"must be a list of {count} poles [rad/s] (or one such list "
                          f"per joint), got {value!r}")
    if all(isinstance(v, list) for v in value):
        rows = value
    else:
        rows = [value]
    out = []
    for row in rows:
        if not isinstance(row, list) or len(row) != count:
            raise check.error(key, f"must be a list of {count} poles [rad/s] (or one such "
                              f"list per joint), got {value!r}")
        out.append([_pole(p, key, check) for p in row])
    return out[0] if len(out) == 1 and not isinstance(value[0], list) else out


def _check_gains(check: _Checker, value: Any) -> str | dict[str, Any]:
    if isinstance(value, str):
        if value != "paper":
            raise check.error("controller.gains", f"{value!r} is not valid: gains are "
                              "\"paper\", {method = \"care\", ...} or {method = \"poles\", ...}")
        return value
    if not isinstance(value, Mapping):
        raise check.error("controller.gains", "must be \"paper\" or a table with method = "
                          f"\"care\" or \"poles\", got {type(value).__name__} {value!r}")
    value = dict(value)
    if "method" not in value:
        raise check.error("controller.gains", "missing key 'method': \"care\" or \"poles\"")
    method = check.string(value["method"], "controller.gains.method", CONTROLLER_GAIN_METHODS)
    if method == "care":
        check.keys(value, _CARE_KEYS, "controller.gains")
        out: dict[str, Any] = {"method": method}
        for key in ("w_q", "w_k", "w_tau"):
            if key in value:
                out[key] = check.number(value[key], f"controller.gains.{key}", positive=True)
        if "convention" in value:
            out["convention"] = check.string(value["convention"], "controller.gains.convention",
                                             CONVENTIONS)
        return out
    check.keys(value, _POLE_KEYS, "controller.gains")
    for key in ("position", "stiffness"):
        if key not in value:
            raise check.error("controller.gains", f"missing key {key!r}: the "
                              f"{'4 position' if key == 'position' else '2 stiffness'} poles")
    return {"method": method,
            "position": _poles(check, value["position"], 4, "controller.gains.position"),
            "stiffness": _poles(check, value["stiffness"], 2, "controller.gains.stiffness")}


def _reference_error(check: _Checker, exc: VscError, key: str) -> ScenarioError:
    name = getattr(exc, "name", None)
    dotted = name if isinstance(name, str) and name.startswith(key) else key
    reason = _message(exc)
    valid = getattr(exc, "valid", "")
    if isinstance(exc, ParameterError) and isinstance(valid, str) and valid.startswith(
            "absent"):
        found = re.search(r"\[(.*)\]", valid)
        if found:
            try:
                allowed = [str(k) for k in ast.literal_eval("[" + found.group(1) + "]")]
            except (ValueError, SyntaxError):
                allowed = []
            leaf = dotted.rsplit(".", 1)[-1]
            near = difflib.get_close_matches(leaf, allowed, n=1, cutoff=0.6)
            reason = (f"unknown key {leaf!r}: "
                      + (f"did you mean {near[0]!r}? " if near else "")
                      + f"valid keys are {allowed}")
    elif isinstance(exc, ParameterError) and dotted.endswith(".type"):
        near = difflib.get_close_matches(str(exc.value), REFERENCE_TYPES, n=1, cutoff=0.6)
        if near:
            reason += f" (did you mean {near[0]!r}?)"
    return check.error(dotted, reason)


def _check_reference(check: _Checker, value: Any, key: str,
                     built: dict[str, list[Any]]) -> Any:
    if isinstance(value, list):
        if not value:
            raise check.error(key, "must be a non-empty list of reference tables (one per "
                              "joint) or one table")
        for i, item in enumerate(value):
            if not isinstance(item, Mapping):
                raise check.error(key, f"item {i} must be a reference table with a 'type' "
                                  f"key, got {type(item).__name__} {item!r}")
        items = [dict(v) for v in value]
    elif isinstance(value, Mapping):
        items = [dict(value)]
    else:
        raise check.error(key, "must be a reference table or a list of them (one per joint), "
                          f"got {type(value).__name__} {value!r}")
    parts = []
    for i, item in enumerate(items):
        where = f"{key}[{i}]" if isinstance(value, list) else key
        try:
            parts.append(reference_from_dict(item, where))
        except VscError as exc:
            raise _reference_error(check, exc, where) from exc
    built[key] = parts
    return items if isinstance(value, list) else items[0]


def _check_simulation(check: _Checker, table: dict[str, Any]) -> dict[str, Any]:
    check.keys(table, _SIMULATION_KEYS, "simulation")
    if "duration" not in table:
        raise check.error("simulation", "missing key 'duration': the simulated time [s]")
    out: dict[str, Any] = {}
    for key, value in table.items():
        dotted = f"simulation.{key}"
        if key == "mode":
            out[key] = check.string(value, dotted, tuple(MODES))
        elif key == "integrator":
            out[key] = check.string(value, dotted, tuple(METHODS))
        else:
            out[key] = check.number(value, dotted, positive=True)
    return out


def _check_plant(check: _Checker, table: dict[str, Any]) -> dict[str, Any]:
    check.keys(table, PERTURBATION_KEYS, "plant")
    out: dict[str, Any] = {}
    for key, value in table.items():
        dotted = f"plant.{key}"
        if key in ("link_mass", "link_inertia", "motor_inertia", "stiffness"):
            out[key] = check.numbers(value, dotted, positive=True)
        elif key in ("motor_damping", "link_damping"):
            out[key] = check.numbers(value, dotted, nonnegative=True)
        elif key == "payload":
            out[key] = check.number(value, dotted, nonnegative=True)
        elif key == "payload_position" or (key == "com_shift" and not (
                isinstance(value, list) and value and isinstance(value[0], list))):
            if key == "com_shift" and not isinstance(value, list):
                if check.number(value, dotted) != 0.0:
                    raise check.error(dotted, f"{value!r}: must be 0, a list of 3 numbers "
                                      "[m] or one such list per link")
                out[key] = 0.0
                continue
            if not isinstance(value, list) or len(value) != 3:
                raise check.error(dotted, f"must be a list of 3 numbers [m], got {value!r}")
            out[key] = [check.number(v, dotted) for v in value]
        else:  # com_shift per link
            rows = []
            for row in value:
                if not isinstance(row, list) or len(row) != 3:
                    raise check.error(dotted, "must be a list of 3 numbers [m] or one such "
                                      f"list per link, got {value!r}")
                rows.append([check.number(v, dotted) for v in row])
            out[key] = rows
    return out


def _check_actuation(check: _Checker, table: dict[str, Any]) -> dict[str, Any]:
    check.keys(table, _ACTUATION_KEYS, "actuation")
    out: dict[str, Any] = {}
    for key, value in table.items():
        dotted = f"actuation.{key}"
        if key == "time_scaling":
            out[key] = check.boolean(value, dotted)
            continue
        values = value if isinstance(value, list) else [value]
        if not values:
            raise check.error(dotted, "must be a number > 0 or a non-empty list (inf: "
                              "unlimited)")
        for v in values:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise check.error(dotted, f"{v!r} must be a number > 0 (inf: unlimited)")
        out[key] = [float(v) for v in value] if isinstance(value, list) else float(value)
    return out


def _check_sensing(check: _Checker, table: dict[str, Any], mode: str) -> dict[str, Any]:
    check.keys(table, SENSING_KEYS, "sensing")
    if table and mode != "sampled":
        raise check.error("sensing", f"sensing needs [simulation] mode = \"sampled\" (the "
                          f"controller reads its sensors at the control instants), got "
                          f"{mode!r}")
    out: dict[str, Any] = {}
    for key, value in table.items():
        dotted = f"sensing.{key}"
        if key == "velocity":
            out[key] = check.string(value, dotted, VELOCITY_ESTIMATORS)
        elif key == "encoder_counts":
            if (isinstance(value, bool) or not isinstance(value, int)
                    or value < MIN_ENCODER_COUNTS):
                raise check.error(dotted, f"{value!r} must be {ENCODER_COUNTS_REASON}")
            out[key] = value
        elif key in ("delay", "seed"):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise check.error(dotted, f"{value!r} must be an integer >= 0")
            out[key] = value
        elif key == "stiffness_noise":
            out[key] = check.number(value, dotted, nonnegative=True)
        else:  # velocity_filter
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise check.error(dotted, f"{value!r} must be a cut-off > 0 [rad/s] (inf: "
                                  "none)")
            out[key] = float(value)
    return out


def _check_initial(check: _Checker, table: dict[str, Any]) -> dict[str, Any]:
    check.keys(table, _INITIAL_KEYS, "initial")
    out: dict[str, Any] = {"from_reference": check.boolean(table.get("from_reference", True),
                                                           "initial.from_reference")}
    if out["from_reference"]:
        for key in ("q", "k"):
            if key in table:
                raise check.error(f"initial.{key}", "only used with from_reference = false "
                                  "(the initial state is otherwise x_d(0) of the references)")
    elif "q" not in table:
        raise check.error("initial", "missing key 'q': the initial link positions [rad] "
                          "(required with from_reference = false)")
    for key in ("q", "k", "perturbation"):
        if key in table:
            out[key] = check.numbers(table[key], f"initial.{key}",
                                     positive=(key == "k"))
    return out


# --------------------------------------------------------------------------------------
# Entry points.
# --------------------------------------------------------------------------------------


def load_scenario(path_or_name: str | os.PathLike) -> Scenario:
    """Read and check a scenario file, or a bundled scenario by name.

    Args:
        path_or_name: A ``.toml`` file, or the name of a bundled scenario (``"fig2"``,
            ``"fig2_sampled"``, ``"fig2_baseline"``, ``"panda"``, ``"antagonistic"``;
            see :func:`bundled_scenarios`).

    Returns:
        The scenario.

    Raises:
        ScenarioError: If the file does not exist and is no bundled name, cannot be read,
            is not valid TOML (with the line), or has an unknown key (with the nearest
            valid key), a missing key or an invalid value (with the dotted key and line).
    """
    if not isinstance(path_or_name, (str, os.PathLike)):
        raise ScenarioError(repr(path_or_name), "not a scenario: give a scenario .toml file or "
                            f"a bundled scenario name ({sorted(bundled_scenarios())})")
    path = Path(path_or_name)
    if not path.is_file():
        text_name = os.fspath(path_or_name)
        if _is_path(text_name) or path.suffix:
            if path.exists():
                raise ScenarioError(path, "not a file: give a scenario .toml file")
            raise ScenarioError(path, "no such file: give a scenario .toml file or a bundled "
                                f"scenario name ({sorted(bundled_scenarios())})")
        path = bundled_scenario_path(text_name)
    text, data = read_toml_file(path)
    return Scenario.from_dict(data, path, text)


def read_toml_file(path: Path) -> tuple[str, dict[str, Any]]:
    """The text and the table of a TOML file (a scenario, a study, ...).

    Args:
        path: The file.

    Returns:
        ``(text, data)``: the file's text (for line numbers in later errors) and its table.

    Raises:
        ScenarioError: If the file cannot be read or is not TOML (with the line).
    """
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(path, f"cannot be read: {exc}") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        found = re.search(r"line (\d+)", str(exc))
        line = int(found.group(1)) if found else None
        raise ScenarioError(path, f"invalid TOML: {exc}", line=line) from exc
    return text, data


def run_scenario(scenario: Scenario | str | os.PathLike, progress: bool = False,
                 built: tuple | None = None) -> Any:
    """Build and simulate a scenario.

    Args:
        scenario: A :class:`Scenario`, a scenario file or a bundled scenario's name.
        progress: Whether to draw a progress bar on stderr.
        built: What ``scenario.build()`` returned, when the caller built it already.

    Returns:
        The :class:`vsc.simulation.Results`; ``meta["scenario"]`` holds
        :meth:`Scenario.describe`.

    Raises:
        ScenarioError: If the scenario is invalid (see :func:`load_scenario`,
            :meth:`Scenario.build`).
        VscError: Whatever the simulation raises (e.g.
            :class:`~vsc.exceptions.SimulationDivergedError`,
            :class:`~vsc.exceptions.StiffnessRangeError`), with the time.
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    plant, controller, x0, options = scenario.build() if built is None else built
    try:
        results = simulate(plant, controller, x0=x0, progress=progress, **options)
    except StiffnessRangeError as exc:
        # the check of σ_d over the whole run, before it starts: say where σ_d is written
        if (exc.what == "stiffness reference" and exc.x is None and scenario.k_reference
                and hasattr(exc, "add_note")):  # Python >= 3.11
            located = scenario.locate_stiffness_reference(exc, plant)
            where = located.path + (f":{located.line}" if located.line is not None else "")
            exc.add_note(f"({_range_label(exc, plant)}: the stiffness reference [{located.key}] "
                         f"at {where})")
        raise
    results.meta["scenario"] = scenario.describe()
    results.meta["time_scaling"] = time_scaling_of(scenario, controller)
    return results


def time_scaling_of(scenario: Scenario, controller: Any) -> dict[str, Any] | None:
    """What ``[actuation] time_scaling`` chose for a built scenario (None: not asked).

    Returns:
        ``{"factor": λ, "duration": the file's duration [s], "scaled_duration": λ times
        it [s]}``.
    """
    q_ref = getattr(controller, "q_ref", None)
    if not scenario.actuation.get("time_scaling") or not isinstance(q_ref, TimeScaled):
        return None
    duration = float(scenario.simulation["duration"])
    return {"factor": q_ref.factor, "duration": duration,
            "scaled_duration": q_ref.factor * duration}
