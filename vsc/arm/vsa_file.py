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


def _validate_vsa(path: Path, data: dict[str, Any]) -> dict[str, Any]:
    missing = [k for k in VSA_KEYS if k not in data]
    if missing:
        raise VsaFileError(path, f"missing keys {missing}; a VSA file has keys {list(VSA_KEYS)}")
    extra = [k for k in data if k not in VSA_KEYS + VSA_OPTIONAL_KEYS]
    if extra:
        raise VsaFileError(path, f"unknown keys {extra}; valid keys are "
                           f"{list(VSA_KEYS + VSA_OPTIONAL_KEYS)}")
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
    return {k: data[k] for k in VSA_KEYS + VSA_OPTIONAL_KEYS if k in data}


def _missing_vsa(name: str, also: list[Path], with_file: list[str], bundled: Path) -> str:
    """The reason of a robot without a VSA parameter file, with an installed example.

    The error names the file looked for first; ``also`` lists the other places looked.
    """
    nor = f" (nor {' nor '.join(str(p) for p in also)})" if also else ""
    return (f"not found{nor}: robot {name!r} has no variable-stiffness parameters (bundled "
            f"for: {', '.join(with_file)}); write a <name>.vsa.toml with the keys "
            f"{', '.join(VSA_KEYS)} (e.g. a copy of {bundled / 'two_link_planar.vsa.toml'}) "
            "and pass its path, or give those keys inline in a scenario's [robot] vsa table")


def load_vsa_file(source_or_path: str | os.PathLike | Arm) -> dict[str, Any]:
    """Read and validate a variable-stiffness parameter file ``<name>.vsa.toml``.

    Args:
        source_or_path: A path to a ``.toml`` file; a robot name (looks for the bundled
            ``robots/<name>.vsa.toml``); or an :class:`Arm` (its name's bundled file, else
            ``<urdf stem>.vsa.toml`` next to its URDF).

    Returns:
        The file's table: the keys :data:`VSA_KEYS` and those of :data:`VSA_OPTIONAL_KEYS`
        it has, values as written (numbers
        or per-joint lists, ``source`` a string).

    Raises:
        RobotNotFoundError: If a name is no robot vsc knows (lists those with a VSA file).
        VsaFileError: If a known robot or an arm has no VSA file (says where vsc looked
            and how to give one), if the file is missing or malformed, or a key or value is invalid
            (positive inertia and stiffness, non-negative damping, equal list lengths,
            stiffness_min < stiffness_max, nominal within the range).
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
    return copy.deepcopy(_validate_vsa(path, data))
