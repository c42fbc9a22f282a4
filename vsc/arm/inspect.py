"""Listing the robots vsc knows and describing one: :func:`list_robots`, :func:`inspect_arm`."""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pinocchio as pin

from vsc.arm.catalogue import _bundled_dir, _resolve, _Resolved, erd_arms, robot_names
from vsc.arm.loading import _build, _check_flag, load_arm
from vsc.arm.meshes import MeshResolver
from vsc.arm.urdf import ParsedUrdf, build_full_model, joint_limits, joint_type, parse_urdf
from vsc.exceptions import (
    InvalidInertiaError,
    JointNotFoundError,
    MeshLocationError,
    ParameterError,
    UnsupportedJointError,
    URDFError,
)


@dataclass(frozen=True)
class RobotInfo:
    """A robot :func:`vsc.arm.load_arm` knows by name.

    Attributes:
        name: The name to pass to :func:`vsc.arm.load_arm`.
        origin: "bundled" or "example-robot-data".
        n: Number of joints after the default locks.
        joint_types: Per joint "revolute", "prismatic" or "continuous".
        path: The URDF file.
        default_locks: The joints locked by default.
        description: One line about the robot.
        has_vsa_file: Whether a bundled ``<name>.vsa.toml`` exists.
    """

    name: str
    origin: str
    n: int
    joint_types: tuple[str, ...]
    path: Path
    default_locks: tuple[str, ...] = ()
    description: str = ""
    has_vsa_file: bool = False

    def __post_init__(self):
        if self.origin not in ("bundled", "example-robot-data"):
            raise ParameterError("origin", self.origin, "'bundled' or 'example-robot-data'")
        if self.n != len(self.joint_types):
            raise ParameterError("n", self.n, f"the number of joint types, {len(self.joint_types)}")


def _bundled_description(path: Path) -> str:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError:
        return ""
    found = re.search(r"<!--\s*Description:\s*(.*?)\s*-->", text, re.S)
    return found.group(1) if found else ""


def list_robots() -> list[RobotInfo]:
    """Every robot known by name, with its joint count after the default locks.

    Robots that cannot be loaded here (a broken installed file) are left out.

    Returns:
        Bundled robots first, then example-robot-data arms.
    """
    infos = []
    erd = erd_arms()
    for name in robot_names():
        try:
            arm = load_arm(name)
        except (URDFError, UnsupportedJointError, JointNotFoundError):
            continue
        bundled = arm.urdf_path.parent == Path(str(_bundled_dir()))
        if bundled:
            origin, desc = "bundled", _bundled_description(arm.urdf_path)
        else:
            origin, desc = "example-robot-data", erd[name].description
        infos.append(RobotInfo(
            name=name, origin=origin, n=arm.n, joint_types=arm.joint_types,
            path=arm.urdf_path, default_locks=arm.locked_joints, description=desc,
            has_vsa_file=(_bundled_dir() / f"{name}.vsa.toml").is_file()))
    return infos


@dataclass(frozen=True)
class JointInfo:
    """One joint of a URDF as :func:`inspect_arm` reports it.

    Attributes:
        name: The joint's name.
        kind: "revolute", "prismatic", "continuous", or the unsupported kind.
        locked: Whether it is locked.
        lower: Lower position limit in [rad] or [m] (−inf if unbounded, NaN if locked).
        upper: Upper position limit in [rad] or [m] (+inf if unbounded, NaN if locked).
        velocity_limit: In [rad/s] or [m/s] (+inf if unspecified, NaN if locked).
        effort_limit: In [N m] or [N] (+inf if unspecified, NaN if locked).
    """

    name: str
    kind: str
    locked: bool
    lower: float
    upper: float
    velocity_limit: float
    effort_limit: float


@dataclass(frozen=True)
class ArmReport:
    """What :func:`inspect_arm` finds out about a robot.

    Attributes:
        name: The robot's name.
        path: The URDF file.
        supported: Whether :func:`vsc.arm.load_arm` accepts it with the given locks.
        reason: Why not (the error message), or "".
        n: Number of joints of the loaded arm (0 if unsupported).
        joints: Every movable joint of the URDF, locked ones included.
        masses: (joint name, mass in [kg] of the body that joint moves, locked
            bodies included) for the loaded model (the full model if unsupported).
        total_mass: Sum of all body masses in [kg].
        locked_joints: The joints locked.
    """

    name: str
    path: Path
    supported: bool
    reason: str
    n: int
    joints: tuple[JointInfo, ...]
    masses: tuple[tuple[str, float], ...]
    total_mass: float
    locked_joints: tuple[str, ...]


def _masses(model: pin.Model) -> tuple[tuple[tuple[str, float], ...], float]:
    masses = tuple((model.names[j], float(model.inertias[j].mass))
                   for j in range(1, model.njoints))
    return masses, float(sum(i.mass for i in model.inertias))


def _unsupported_report(res: _Resolved, lock: Sequence[str] | None, reason: str
                        ) -> ArmReport:
    """The report of an arm :func:`vsc.arm.load_arm` refuses: the full model's joints."""
    parsed = parse_urdf(res.xml, res.path, MeshResolver(res.path, res.package_dirs),
                        inertials=False)
    full = build_full_model(parsed, res.path, echo=False)
    locks = tuple(res.default_locks if lock is None else lock)
    joints = []
    for jid in range(1, full.njoints):
        name = full.names[jid]
        kind = full.joints[jid].shortname()
        jtype = "continuous" if name in parsed.continuous else joint_type(kind)
        if name in parsed.mimic:
            jtype = "mimic"
        limits = (math.nan,) * 4
        if full.joints[jid].nq == 1 and full.joints[jid].nv == 1 and name not in locks:
            limits = joint_limits(parsed.joints[name], name in parsed.continuous)
        joints.append(JointInfo(name, jtype or parsed.kind(name, kind), name in locks,
                                *limits))
    masses, total = _masses(full)
    return ArmReport(res.name, res.path, False, reason, 0, tuple(joints), masses, total, locks)


def _locked_kind(parsed: ParsedUrdf, name: str) -> str:
    return "continuous" if name in parsed.continuous else parsed.kind(name)


def inspect_arm(source: str | os.PathLike, lock: Sequence[str] | None = None, *,
                allow_external_meshes: bool = False) -> ArmReport:
    """Describe a robot: its joints, limits, masses, and whether vsc supports it.

    A robot is supported when :func:`vsc.arm.load_arm` accepts it: an unsupported joint,
    an invalid inertia (or a singular mass matrix) or a mesh outside the robot's folders
    gives ``supported=False`` with the reason.

    Args:
        source: As for :func:`vsc.arm.load_arm`.
        lock: As for :func:`vsc.arm.load_arm`.
        allow_external_meshes: As for :func:`vsc.arm.load_arm`.

    Returns:
        The :class:`ArmReport` (also for an unsupported robot, with the reason).

    Raises:
        RobotNotFoundError: If ``source`` is not a file or a known name.
        URDFError: If the file is missing or malformed.
        JointNotFoundError: If ``lock`` names a joint the model does not have.
    """
    _check_flag("allow_external_meshes", allow_external_meshes)
    res = _resolve(source)
    try:
        arm = _build(res, lock, os.fspath(source), allow_external_meshes)
    except (UnsupportedJointError, InvalidInertiaError, MeshLocationError) as exc:
        return _unsupported_report(res, lock, str(exc))
    joints = [JointInfo(name, t, False, float(lo), float(hi), float(v), float(e))
              for name, t, lo, hi, v, e in zip(arm.joint_names, arm.joint_types, arm.lower,
                                                arm.upper, arm.velocity_limit,
                                                arm.effort_limit)]
    parsed = parse_urdf(res.xml, res.path, MeshResolver(res.path, res.package_dirs))
    for name in arm.locked_joints:
        joints.append(JointInfo(name, _locked_kind(parsed, name), True, math.nan, math.nan,
                                math.nan, math.nan))
    masses, total = _masses(arm.model)
    return ArmReport(arm.name, arm.urdf_path, True, "", arm.n, tuple(joints), masses, total,
                     arm.locked_joints)
