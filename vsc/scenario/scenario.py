"""The :class:`Scenario`: a checked scenario file, and how it builds its run."""

from __future__ import annotations

import copy
import dataclasses
import difflib
import inspect
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vsc._validation import as_vector
from vsc.arm import load_arm, load_vsa_file
from vsc.control import CONTROLLERS, care_gains, initial_state, paper_gains, pole_placement_gains
from vsc.control.gains import gains_from_poles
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
from vsc.model import VariableStiffnessArm, VsaParameters, perturbed_plant
from vsc.references import Stack, TimeScaled, reference_from_dict
from vsc.scenario.checker import (
    _Checker,
    _joint_index,
    _message,
    _range_reason,
)
from vsc.scenario.schema import _TOP_KEYS, _stiffness_models
from vsc.scenario.tables import (
    _check_actuation,
    _check_controller,
    _check_initial,
    _check_plant,
    _check_references,
    _check_robot,
    _check_sensing,
    _check_simulation,
    _check_stiffness,
    _reference_error,
)
from vsc.simulation.simulate import DEFAULT_SAMPLE_PERIOD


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
        rigid_poles: ``[controller] rigid_poles``: the rigid joints' two error poles
            [1/s] (one list of 2, or one per joint), or None (from ``gains``).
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
    rigid_poles: list | None = None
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

        source, lock, vsa, allow_external = _check_robot(
            check, check.table(data, "robot", ""), base)

        stiffness = _check_stiffness(check, check.table(data, "stiffness", ""))
        controller, gains, options, rigid_poles = _check_controller(
            check, check.table(data, "controller", ""))
        q_ref, k_ref, built = _check_references(check, check.table(data, "references", ""),
                                                stiffness)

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
                   allow_external_meshes=allow_external, built_references=built,
                   rigid_poles=rigid_poles)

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
            TimeScalingError: If no λ <= :data:`vsc.simulation.time_scaling.MAX_TIME_SCALE`
                keeps the feedforward within the limits.
        """
        # local: time_scaling imports the compiled loop (numba kernels), ~0.5 s at import
        from vsc.simulation.time_scaling import find_time_scale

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
            if self.rigid_poles is not None:
                kwargs["gains"] = self._with_rigid_poles(check, kwargs["gains"], plant, n)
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

    def _with_rigid_poles(self, check: _Checker, gains: Any, plant: Any, n: int) -> Any:
        """``gains`` with the rigid joints' [K_p, K_d] from ``[controller] rigid_poles``."""
        key = "controller.rigid_poles"
        if not np.any(getattr(plant, "rigid", False)):
            raise check.error(key, f"{self.rigid_poles!r}: robot {self.robot!r} has no rigid "
                              "joint here (the key sets the order-2 loop of joints with "
                              "model = \"rigid\"); remove it")
        rows = self.rigid_poles if isinstance(self.rigid_poles[0], list) else [
            self.rigid_poles] * n
        if len(rows) != n:
            raise check.error(key, f"{len(rows)} lists of poles but robot {self.robot!r} has "
                              f"{n} joints: give one list of 2 poles for every rigid joint, "
                              "or one list per joint")
        rigid = np.array([gains_from_poles(row) for row in rows])
        return dataclasses.replace(gains, rigid=rigid)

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


def _joint_params(params: Any, joints: np.ndarray) -> Any:
    """The VSA parameters of some joints (their entries of every per-joint array)."""
    values = {}
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if f.init and isinstance(value, np.ndarray):
            values[f.name] = value[joints]
    return dataclasses.replace(params, **values)
