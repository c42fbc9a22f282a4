"""Reading and checking each table of a scenario file ([stiffness], [controller], ...)."""

from __future__ import annotations

import ast
import difflib
import inspect
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from vsc.control import CONTROLLERS
from vsc.control.gains import CONVENTIONS, gains_from_poles
from vsc.exceptions import (
    GainError,
    ParameterError,
    ScenarioError,
    VscError,
)
from vsc.model import PERTURBATION_KEYS
from vsc.references import REFERENCE_TYPES, reference_from_dict
from vsc.scenario.checker import _Checker, _is_path, _message
from vsc.scenario.schema import (
    _ACTUATION_KEYS,
    _CARE_KEYS,
    _GAIN_KEYS,
    _INITIAL_KEYS,
    _POLE_KEYS,
    _REFERENCE_KEYS,
    _ROBOT_KEYS,
    _SIMULATION_KEYS,
    _SUPPLIED,
    _UNSUPPORTED_MODELS,
    CONTROLLER_GAIN_METHODS,
    _stiffness_models,
)
from vsc.simulation import METHODS, MODES
from vsc.simulation.sensing import (
    ENCODER_COUNTS_REASON,
    MIN_ENCODER_COUNTS,
    SENSING_KEYS,
    VELOCITY_ESTIMATORS,
)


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


def _controller_options(kind: str) -> tuple[tuple[str, ...], bool]:
    params = inspect.signature(CONTROLLERS[kind].__init__).parameters
    options = tuple(p for p in params if p not in _SUPPLIED)
    return options, "gains" in params


def _check_controller(check: _Checker, table: dict[str, Any]
                      ) -> tuple[str, str | dict[str, Any] | None, dict[str, Any], list | None]:
    """``(type, gains, options, rigid_poles)`` of the ``[controller]`` table."""
    kind = check.string(table.get("type", "dynamic_fl"), "controller.type",
                        tuple(CONTROLLERS))
    options, has_gains = _controller_options(kind)
    allowed = ("type",) + (_GAIN_KEYS if has_gains else ()) + options
    for key in _GAIN_KEYS:
        if key in table and not has_gains:
            raise check.error(f"controller.{key}", f"controller {kind!r} has no outer-loop "
                              f"gains: its options are {list(options)} ({key} belongs to "
                              "'dynamic_fl' and 'static_fl')")
    check.keys(table, allowed, "controller")
    gains: str | dict[str, Any] | None = None
    rigid_poles = None
    if has_gains:
        gains = _check_gains(check, table.get("gains", "paper"))
        if "rigid_poles" in table:
            rigid_poles = _check_rigid_poles(check, table["rigid_poles"])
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
    return kind, gains, out, rigid_poles


def _check_rigid_poles(check: _Checker, value: Any) -> list:
    """``[controller] rigid_poles``: 2 stable poles [1/s] (conjugate if complex), or n lists.

    Returns:
        The poles as complex numbers: one list of 2, or a list of such lists.
    """
    key = "controller.rigid_poles"
    poles = _poles(check, value, 2, key)
    for row in (poles if isinstance(poles[0], list) else [poles]):
        try:
            gains_from_poles(row)
        except GainError:
            raise check.error(key, f"{value!r}: every pole [1/s] must have a negative real "
                              "part (a stable error ë + K_d ė + K_p e = 0)") from None
        except ParameterError:
            raise check.error(key, f"{value!r}: two real poles [1/s] or a complex pair "
                              "a ± bj (conjugates, e.g. [\"-6+3j\", \"-6-3j\"])") from None
    return poles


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


def _check_robot(check: _Checker, robot_t: dict[str, Any], base: Path
                 ) -> tuple[str, tuple[str, ...] | None, str | dict[str, Any] | None, bool]:
    """``[robot]``: the source, the locked joints, the VSA parameters, external meshes.

    Relative paths (of the URDF, of the VSA file) are resolved against ``base``.
    """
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
    return source, lock, vsa, allow_external


def _check_references(check: _Checker, refs: dict[str, Any], stiffness: dict[str, Any]
                      ) -> tuple[Any, Any, dict[str, list[Any]]]:
    """``[references]``: the q (and k) tables, and the references already built from them."""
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
    return q_ref, k_ref, built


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
