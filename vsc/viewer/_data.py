"""Reading what the viewer needs from a :class:`vsc.simulation.Results`, and atomic writes."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, NamedTuple

import numpy as np

from vsc.arm import load_arm
from vsc.exceptions import ParameterError, ShapeError
from vsc.viewer.markers import check_joint_kinds


class Trajectory(NamedTuple):
    """The arrays of a results object the viewer draws.

    Attributes:
        t: Times in [s], shape ``(N,)``.
        q: Link positions in [rad], ``(N, n)``.
        k: Joint stiffness σ in [N m/rad], ``(N, n)``.
        q_des: Desired positions, ``(N, n)``, NaN where there is no reference.
        k_des: Desired stiffness, ``(N, n)``, NaN where there is no reference.
    """

    t: np.ndarray
    q: np.ndarray
    k: np.ndarray
    q_des: np.ndarray
    k_des: np.ndarray


def trajectory(results: Any) -> Trajectory:
    """The checked arrays ``t, q, k, q_des, k_des`` of a results object.

    Args:
        results: A :class:`vsc.simulation.Results` (anything with those attributes; missing
            ``q_des`` / ``k_des`` count as all-NaN).

    Returns:
        The arrays as float64.

    Raises:
        ShapeError: If ``t`` is not 1-D with at least one sample, or a joint array is not
            ``(N, n)``.
        ParameterError: If ``t`` is not increasing or ``t``/``q`` are not finite.
    """
    t = np.asarray(results.t, dtype=float)
    if t.ndim != 1 or t.size < 1:
        raise ShapeError("results.t", t.shape, ("N >= 1",))
    q = np.asarray(results.q, dtype=float)
    if q.ndim != 2 or q.shape[0] != t.size:
        raise ShapeError("results.q", q.shape, (t.size, "n"))
    shape = q.shape
    arrays = {}
    for name in ("k", "q_des", "k_des"):
        value = getattr(results, name, None)
        arr = np.full(shape, np.nan) if value is None else np.asarray(value, dtype=float)
        if arr.shape != shape:
            raise ShapeError(f"results.{name}", arr.shape, shape)
        arrays[name] = arr
    if not np.all(np.isfinite(t)) or not np.all(np.isfinite(q)):
        raise ParameterError("results.t / results.q", "non-finite entries", "finite numbers")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise ParameterError("results.t", "not increasing", "strictly increasing times in [s]")
    return Trajectory(t, q, arrays["k"], arrays["q_des"], arrays["k_des"])


def _walk(value: Any) -> Iterator[tuple[str, Any]]:
    if isinstance(value, dict):
        for key, item in value.items():
            yield str(key), item
            yield from _walk(item)
    elif isinstance(value, (list, tuple)):
        for item in value:
            yield from _walk(item)


def stiffness_range(results: Any) -> tuple[float, float] | None:
    """The model's stiffness range from ``results.meta`` (keys ``stiffness_min``/``_max``).

    Returns:
        ``(low, high)`` in [N m/rad] (the smallest minimum and largest maximum over the
        joints), or None if the metadata does not say or the range is empty.
    """
    meta = getattr(results, "meta", None) or {}
    low = high = None
    for key, value in _walk(meta):
        if key == "stiffness_min" and low is None:
            low = value
        elif key == "stiffness_max" and high is None:
            high = value
    if low is None or high is None:
        return None
    try:
        lo = float(np.min(np.asarray(low, dtype=float)))
        hi = float(np.max(np.asarray(high, dtype=float)))
    except (TypeError, ValueError):
        return None
    if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
        return None
    return lo, hi


def joint_kinds(results: Any, n: int) -> tuple[str, ...]:
    """Each joint's kind from ``results.meta["plant"]["joint_stiffness_kinds"]``.

    A results object (or file) written before the kinds were recorded, or without a plant
    description, has every joint "variable" (what every single-model arm is).

    Args:
        results: A :class:`vsc.simulation.Results` (its ``meta`` is read).
        n: Number of joints of the arm drawn.

    Returns:
        n entries of :data:`vsc.viewer.markers.JOINT_KINDS`, in q order.

    Raises:
        ParameterError: If the recorded list has another length than n or an unknown kind.
    """
    meta = getattr(results, "meta", None) or {}
    plant = meta.get("plant") if isinstance(meta, dict) else None
    kinds = plant.get("joint_stiffness_kinds") if isinstance(plant, dict) else None
    if kinds is None:
        return ("variable",) * n
    return check_joint_kinds(kinds, n, 'results.meta["plant"]["joint_stiffness_kinds"]')


def robot_source(results: Any) -> tuple[str, tuple[str, ...] | None] | None:
    """The ``load_arm`` source and locked joints recorded in ``results.meta["robot"]``.

    Accepts ``meta["robot"]`` as a string (the source) or a dict with ``source`` (or
    ``name``, ``urdf_path``) and ``locked_joints`` (or ``lock``).

    Returns:
        ``(source, locked joints)`` (None for the locks when not recorded: ``load_arm``'s
        default set), or None when the metadata has no robot.
    """
    meta = getattr(results, "meta", None) or {}
    robot = meta.get("robot")
    if isinstance(robot, str) and robot:
        return robot, None
    if isinstance(robot, dict):
        source = robot.get("source") or robot.get("name") or robot.get("urdf_path")
        lock = robot.get("locked_joints", robot.get("lock"))
        if source:
            return str(source), None if lock is None else tuple(str(j) for j in lock)
    return None


def resolve_arm(results: Any, arm: Any = None, *, allow_external_meshes: bool = False) -> Any:
    """The arm to draw: ``arm`` if given, else the one named in ``results.meta["robot"]``.

    ``allow_external_meshes`` is passed to :func:`vsc.arm.load_arm` (a results file's
    own metadata never grants it).

    Raises:
        ParameterError: If no arm is given and the metadata does not name one.
    """
    if arm is not None:
        return arm
    found = robot_source(results)
    if found is None:
        raise ParameterError("arm", None, "an Arm (vsc.load_arm(...)), since results.meta "
                             "has no 'robot' entry naming the load_arm source")

    source, lock = found
    # An empty recorded list means "nothing locked", not load_arm's default set.
    return load_arm(source, lock=None if lock is None else list(lock),
                    allow_external_meshes=allow_external_meshes)
