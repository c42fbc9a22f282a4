"""Variable-stiffness parameter files ``<name>.vsa.toml``: :func:`load_vsa_file`."""

from __future__ import annotations

import copy
import math
import os
from pathlib import Path
from typing import Any

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from vsc.arm.catalogue import _bundled_dir, _looks_like_path, robot_names
from vsc.arm.loading import Arm
from vsc.exceptions import ParameterError, RobotNotFoundError, VsaFileError

#: Keys of a ``<name>.vsa.toml`` file (all required). Numbers are scalars (same for every
#: joint) or per-joint lists: motor_inertia B in [kg m²], motor_damping D_m and
#: link_damping D_l in [N m s/rad], stiffness_min/max/nominal in [N m/rad].
VSA_KEYS: tuple[str, ...] = (
    "source", "motor_inertia", "motor_damping", "link_damping",
    "stiffness_min", "stiffness_max", "stiffness_nominal",
)
#: Optional keys of a VSA file: the actuator limits torque_max [N m] (|τ|) and
#: stiffness_input_max (|u_k|, in the units of u_k), > 0; absent means unlimited.
VSA_OPTIONAL_KEYS: tuple[str, ...] = ("torque_max", "stiffness_input_max")
_VSA_POSITIVE = ("motor_inertia", "stiffness_min", "stiffness_max", "stiffness_nominal",
                 *VSA_OPTIONAL_KEYS)
_VSA_NONNEGATIVE = ("motor_damping", "link_damping")
#: The table of per-joint device parameters: ``[joints.<URDF joint name>]``, each with some
#: of :data:`VSA_JOINT_KEYS` (one number each) overriding the arm-level value for that
#: joint (:func:`apply_joint_tables`).
VSA_JOINTS_KEY = "joints"
#: Keys a ``[joints.<name>]`` table may hold: every number of the file (not ``source``).
VSA_JOINT_KEYS: tuple[str, ...] = (*VSA_KEYS[1:], *VSA_OPTIONAL_KEYS)


def _vsa_numbers(path: Path, key: str, value: Any) -> list[float]:
    values = value if isinstance(value, list) else [value]
    if not values:
        raise VsaFileError(path, "must be a number or a non-empty list of numbers", key)
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise VsaFileError(path, f"{v!r} is not a finite number", key)
        out.append(float(v))
    return out


def _joint_tables(where: Any, tables: Any) -> dict[str, dict[str, float]]:
    """The ``[joints.<name>]`` tables checked alone: known keys, one valid number each."""
    if not isinstance(tables, dict) or not all(isinstance(t, dict) for t in tables.values()):
        raise VsaFileError(where, "must be tables [joints.<URDF joint name>] of device "
                           f"parameters (keys {list(VSA_JOINT_KEYS)})", VSA_JOINTS_KEY)
    out: dict[str, dict[str, float]] = {}
    for name, table in tables.items():
        key = f"{VSA_JOINTS_KEY}.{name}"
        extra = [k for k in table if k not in VSA_JOINT_KEYS]
        if extra:
            raise VsaFileError(where, f"joint {name!r}: unknown keys {extra}; a joint's table "
                               f"has keys {list(VSA_JOINT_KEYS)}", key)
        values = {}
        for k, v in table.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise VsaFileError(where, f"joint {name!r}: {k} = {v!r} is not a finite "
                                   "number (one value: the joint's own)", f"{key}.{k}")
            if (k in _VSA_POSITIVE and v <= 0.0) or (k in _VSA_NONNEGATIVE and v < 0.0):
                sign = "> 0" if k in _VSA_POSITIVE else ">= 0"
                raise VsaFileError(where, f"joint {name!r}: {k} = {v!r} must be {sign}",
                                   f"{key}.{k}")
            values[k] = float(v)
        out[str(name)] = values
    return out


def apply_joint_tables(data: dict[str, Any], joint_names: Any,
                       where: Any = "VSA parameters") -> dict[str, Any]:
    """The VSA table with its ``[joints.<name>]`` tables applied: per-joint lists.

    A joint's table overrides the arm-level value of each key it holds for that joint
    only; the arm-level values (a number for every joint, or a per-joint list) are the
    defaults of the joints it does not name. A table without ``joints`` is returned
    unchanged (the single form, bit for bit).

    Args:
        data: A VSA table (:func:`load_vsa_file`'s, or a scenario's inline one).
        joint_names: The arm's joints in q order (URDF names).
        where: The file (or what stands for it) named in errors.

    Returns:
        A new table without ``joints``: every key a joint names as a list of n values
        (optional limits a joint does not give: inf, unlimited; ``stiffness_nominal``:
        √(min·max) where nothing gives it).

    Raises:
        VsaFileError: If a table names no joint of the arm (the arm's joints listed, the
            nearest suggested), holds an unknown key or an invalid value, or a joint's
            merged values are inconsistent (stiffness_min ≥ stiffness_max, nominal outside
            the range); each names the joint.
    """
    if VSA_JOINTS_KEY not in data:
        return data
    import difflib

    names = [str(v) for v in joint_names]
    n = len(names)
    tables = _joint_tables(where, data[VSA_JOINTS_KEY])
    for name in tables:
        if name not in names:
            near = difflib.get_close_matches(name, names, n=1, cutoff=0.6)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise VsaFileError(where, f"no joint {name!r} in the arm{hint}: its joints are "
                               f"{names}", f"{VSA_JOINTS_KEY}.{name}")
    out = {k: v for k, v in data.items() if k != VSA_JOINTS_KEY}
    given = {k for table in tables.values() for k in table}
    for key in given:
        value = out.get(key)
        if value is None:
            column = [math.inf] * n if key in VSA_OPTIONAL_KEYS else [math.nan] * n
        elif isinstance(value, list):
            if len(value) != n:
                raise VsaFileError(where, f"{len(value)} values beside [joints.*] tables: a "
                                   f"number or one value per joint of {names}", key)
            column = [float(v) for v in value]
        else:
            column = [float(value)] * n
        for name, table in tables.items():
            if key in table:
                column[names.index(name)] = table[key]
        lacking = [name for name, v in zip(names, column) if math.isnan(v)]
        if lacking and key != "stiffness_nominal":
            raise VsaFileError(where, f"joints {lacking} have no {key}: give it at the top "
                               "level (the default of every joint) or in their "
                               "[joints.<name>] tables", key)
        out[key] = column
    if any(k in given for k in ("stiffness_min", "stiffness_max", "stiffness_nominal")):
        _check_joint_ranges(where, out, names, tables)
    return out


def _check_joint_ranges(where: Any, out: dict[str, Any], names: list[str],
                        tables: dict[str, dict[str, float]]) -> None:
    """stiffness_min < stiffness_max and the nominal inside, per joint (named)."""
    n = len(names)

    def column(key: str) -> list[float] | None:
        value = out.get(key)
        if value is None:
            return None
        return [float(v) for v in value] if isinstance(value, list) else [float(value)] * n

    lo, hi, nom = column("stiffness_min"), column("stiffness_max"), column("stiffness_nominal")
    if lo is None or hi is None:
        return  # a missing key is reported where the table is read
    for i, name in enumerate(names):
        key = f"{VSA_JOINTS_KEY}.{name}" if name in tables else None
        if not lo[i] < hi[i]:
            raise VsaFileError(where, f"joint {name!r}: stiffness_min {lo[i]} must be < "
                               f"stiffness_max {hi[i]}", key)
        if nom is not None and math.isnan(nom[i]):
            nom[i] = math.sqrt(lo[i] * hi[i])
        if nom is not None and not lo[i] <= nom[i] <= hi[i]:
            raise VsaFileError(where, f"joint {name!r}: stiffness_nominal {nom[i]} must be in "
                               f"[{lo[i]}, {hi[i]}]", key)
    if nom is not None:
        out["stiffness_nominal"] = nom


def _validate_vsa(path: Path, data: dict[str, Any]) -> dict[str, Any]:
    missing = [k for k in VSA_KEYS if k not in data]
    if missing:
        raise VsaFileError(path, f"missing keys {missing}; a VSA file has keys {list(VSA_KEYS)}")
    extra = [k for k in data if k not in VSA_KEYS + VSA_OPTIONAL_KEYS + (VSA_JOINTS_KEY,)]
    if extra:
        raise VsaFileError(path, f"unknown keys {extra}; valid keys are "
                           f"{list(VSA_KEYS + VSA_OPTIONAL_KEYS + (VSA_JOINTS_KEY,))}")
    if VSA_JOINTS_KEY in data:
        _joint_tables(path, data[VSA_JOINTS_KEY])
    if not isinstance(data["source"], str) or not data["source"].strip():
        raise VsaFileError(path, "must be a non-empty string saying where the numbers come "
                           "from", "source")
    present = VSA_KEYS[1:] + tuple(k for k in VSA_OPTIONAL_KEYS if k in data)
    numbers = {k: _vsa_numbers(path, k, data[k]) for k in present}
    for key in _VSA_POSITIVE:
        if key in numbers and min(numbers[key]) <= 0.0:
            raise VsaFileError(path, f"{data[key]!r}: must be > 0", key)
    for key in _VSA_NONNEGATIVE:
        if min(numbers[key]) < 0.0:
            raise VsaFileError(path, f"{data[key]!r}: must be >= 0", key)
    lengths = {k: len(v) for k, v in numbers.items() if isinstance(data[k], list)}
    if len(set(lengths.values())) > 1:
        raise VsaFileError(path, f"per-joint lists of different lengths {lengths}: every "
                           "list must have one entry per joint")
    n = max(lengths.values(), default=1)
    full = {k: v if len(v) == n else v * n for k, v in numbers.items()}
    for i in range(n):
        lo, hi, nom = (full[k][i] for k in ("stiffness_min", "stiffness_max",
                                            "stiffness_nominal"))
        if not lo < hi:
            raise VsaFileError(path, f"joint {i}: stiffness_min {lo} must be < stiffness_max "
                               f"{hi}", "stiffness_min")
        if not lo <= nom <= hi:
            raise VsaFileError(path, f"joint {i}: {nom} must be in [{lo}, {hi}]",
                               "stiffness_nominal")
    return {k: data[k] for k in VSA_KEYS + VSA_OPTIONAL_KEYS + (VSA_JOINTS_KEY,) if k in data}


def _missing_vsa(name: str, also: list[Path], with_file: list[str], bundled: Path) -> str:
    """The reason of a robot without a VSA parameter file, with an installed example.

    The error names the file looked for first; ``also`` lists the other places looked.
    """
    nor = f" (nor {' nor '.join(str(p) for p in also)})" if also else ""
    return (f"not found{nor}: robot {name!r} has no variable-stiffness parameters (bundled "
            f"for: {', '.join(with_file)}); write a <name>.vsa.toml with the keys "
            f"{', '.join(VSA_KEYS)} (e.g. a copy of {bundled / 'two_link_planar.vsa.toml'}) "
            "and pass its path, or give those keys inline in a scenario's [robot] vsa table")


def load_vsa_file(source_or_path: str | os.PathLike | Arm,
                  joint_names: Any = None) -> dict[str, Any]:
    """Read and validate a variable-stiffness parameter file ``<name>.vsa.toml``.

    Args:
        source_or_path: A path to a ``.toml`` file; a robot name (looks for the bundled
            ``robots/<name>.vsa.toml``); or an :class:`Arm` (its name's bundled file, else
            ``<urdf stem>.vsa.toml`` next to its URDF).
        joint_names: The arm's joints (URDF names, q order): the file's
            ``[joints.<name>]`` tables are applied (:func:`apply_joint_tables`). None:
            they are returned as written (an Arm gives its own names).

    Returns:
        The file's table: the keys :data:`VSA_KEYS` and those of :data:`VSA_OPTIONAL_KEYS`
        it has, values as written (numbers
        or per-joint lists, ``source`` a string), and ``joints`` if it has one and no
        joint names were given.

    Raises:
        RobotNotFoundError: If a name is no robot vsc knows (lists those with a VSA file).
        VsaFileError: If a known robot or an arm has no VSA file (says where vsc looked
            and how to give one), if the file is missing or malformed, or a key or value is invalid
            (positive inertia and stiffness, non-negative damping, equal list lengths,
            stiffness_min < stiffness_max, nominal within the range), or a
            ``[joints.<name>]`` table names no joint of the arm or is invalid (the error
            names the joint).
    """
    bundled = _bundled_dir()
    if not isinstance(source_or_path, (str, os.PathLike, Arm)):
        raise ParameterError("source_or_path", source_or_path, "a .vsa.toml path, a robot "
                             "name or an Arm")
    with_file = sorted(e.name[: -len(".vsa.toml")] for e in bundled.iterdir()
                       if e.name.endswith(".vsa.toml"))
    if isinstance(source_or_path, Arm):
        arm = source_or_path
        entry = bundled / f"{arm.name}.vsa.toml"
        if entry.is_file():
            path = Path(str(entry))
        else:
            path = arm.urdf_path.with_name(f"{arm.urdf_path.stem}.vsa.toml")
            if not path.is_file():
                raise VsaFileError(path, _missing_vsa(arm.name, [Path(str(entry))],
                                                      with_file, Path(str(bundled))))
    elif isinstance(source_or_path, os.PathLike) or _looks_like_path(source_or_path) or (
            source_or_path.endswith(".toml")):
        path = Path(source_or_path)
    else:
        entry = bundled / f"{source_or_path}.vsa.toml"
        if not entry.is_file():
            if source_or_path in robot_names():  # a robot vsc knows, without parameters
                raise VsaFileError(entry, _missing_vsa(source_or_path, [], with_file,
                                                       Path(str(bundled))))
            raise RobotNotFoundError(source_or_path, with_file)
        path = Path(str(entry))
    if not path.is_file():
        raise VsaFileError(path, "file not found")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise VsaFileError(path, f"malformed TOML: {exc}") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise VsaFileError(path, f"cannot be read: {exc}") from exc
    table = copy.deepcopy(_validate_vsa(path, data))
    if joint_names is None and isinstance(source_or_path, Arm):
        joint_names = source_or_path.joint_names
    return table if joint_names is None else apply_joint_tables(table, joint_names, path)
