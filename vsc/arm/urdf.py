"""Reading a URDF: yourdfpy's typed model for vsc's checks, urdfdom (Pinocchio) for the model.

Who reports what:

- urdfdom, the parser inside Pinocchio, builds the model and gives the reasons of every
  malformed file: XML that is not well-formed ("malformed XML (urdfdom: ...)") and a URDF
  it refuses (a duplicate joint, a missing link, an unknown joint type, a revolute joint
  without ``<limit>``: "Pinocchio cannot build a model from it (urdfdom: ...)");
- yourdfpy (``URDF.load(..., load_meshes=False, build_scene_graph=False)``) gives the
  typed links and joints vsc checks: joint kinds, mimic joints, axes, limits, masses and
  inertias, mesh URIs. Where yourdfpy cannot read a file urdfdom's reason is reported;
  only if urdfdom accepts it is yourdfpy's own message shown;
- vsc's checks say what is wrong with a well-formed URDF and what would be valid
  (:mod:`vsc.arm.inertia`, :mod:`vsc.arm.meshes`, :func:`check_joints`).

The XML handed to Pinocchio is the file's, with two edits made on its element tree: a
nameless ``<robot>`` gets the file's stem as name (urdfdom refuses nameless robots) and a
continuous joint becomes a revolute one with limits ±float max, so that its angle is one
coordinate (``nq == 1``).
"""

from __future__ import annotations

import contextlib
import copy
import io
import math
import os
import re
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from vsc.arm.inertia import check_inertial_numbers
from vsc.arm.meshes import MeshResolver
from vsc.exceptions import UnsupportedJointError, URDFError

#: Pinocchio's stand-in for "no limit" (what it stores for an unbounded joint).
_PIN_UNBOUNDED = float(np.finfo(float).max)
#: Position limits of at least this magnitude [rad or m] are read as "unbounded".
_UNBOUNDED_POSITION = 1e6
#: Velocity/effort limits of at least this magnitude are read as "unbounded".
_UNBOUNDED_RATE = 1e300

_REVOLUTE_KINDS = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
_PRISMATIC_KINDS = {"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}
#: What yourdfpy raises on a well-formed file it cannot read (a joint without <parent>,
#: a number that is none, a <geometry> without a shape).
_YOURDFPY_FAILURES = (KeyError, AttributeError, ValueError, IndexError, TypeError)


@dataclass(frozen=True)
class ParsedUrdf:
    """What vsc reads from a URDF before Pinocchio builds the model.

    Attributes:
        xml: The XML handed to Pinocchio (named robot, continuous joints rewritten).
        links: yourdfpy's links (``name``, ``inertial``, ``visuals``, ``collisions``).
        joints: yourdfpy's joints by name (``type``, ``limit``, ``mimic``, ``child``, ...).
        mimic: Movable mimic joint → the joint it mimics.
        continuous: The continuous joints.
        meshes: (link, mesh URI) of every visual and collision mesh, in file order.
    """

    xml: str
    links: tuple[Any, ...]
    joints: dict[str, Any]
    mimic: dict[str, str]
    continuous: frozenset[str]
    meshes: tuple[tuple[str, str], ...]

    @property
    def joint_child(self) -> dict[str, str]:
        """Joint name → its child link."""
        return {name: j.child for name, j in self.joints.items() if j.child is not None}

    def kind(self, joint: str, default: str = "?") -> str:
        """The URDF type of a joint (before rewriting), or ``default``."""
        found = self.joints.get(joint)
        return found.type if found is not None else default


def _xml_root(xml: str, path: Path) -> ET.Element:
    """The ``<robot>`` element, named; malformed XML carries urdfdom's reason."""
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        reasons = _urdfdom_refusal(xml)
        raise URDFError(path, f"malformed XML (urdfdom: {reasons})" if reasons
                        else f"malformed XML: {exc}") from exc
    if root.tag != "robot":
        raise URDFError(path, f"root element is <{root.tag}>: a URDF's root must be <robot>")
    if root.get("name") is None:  # urdfdom (and yourdfpy) refuse nameless robots
        root.set("name", path.stem)
    return root


def _load_robot(root: ET.Element, path: Path, resolver: MeshResolver, inertials: bool
                ) -> Any:
    """The typed ``yourdfpy.Robot`` of the URDF (no meshes read, no scene built)."""
    # yourdfpy imports trimesh, seconds of import on a busy machine: imported here, when
    # a URDF is parsed, so that `vsc --help` and runs that parse none do not pay it.
    import yourdfpy

    if not inertials:
        root = copy.deepcopy(root)
        for link in root.findall("link"):
            for inertial in link.findall("inertial"):
                link.remove(inertial)
    data = ET.tostring(root, encoding="utf-8")
    try:
        with np.errstate(all="ignore"):  # yourdfpy's origin matrices of NaN/inf (unused)
            urdf = yourdfpy.URDF.load(io.BytesIO(data), load_meshes=False,
                                      build_scene_graph=False,
                                      build_collision_scene_graph=False,
                                      load_collision_meshes=False, filename_handler=resolver)
    except _YOURDFPY_FAILURES as exc:
        reasons = _urdfdom_refusal(data.decode("utf-8"))
        if reasons:
            raise URDFError(path, "Pinocchio cannot build a model from it (urdfdom: "
                            f"{reasons})") from exc
        raise URDFError(path, f"yourdfpy cannot read it ({type(exc).__name__}: {exc})"
                        ) from exc
    return urdf.robot


def _check_axis(joint: Any, path: Path) -> None:
    axis = np.asarray(joint.axis, dtype=float).ravel()
    with np.errstate(over="ignore", invalid="ignore"):  # an inf norm is refused below
        norm2 = float(axis @ axis)
    if axis.shape != (3,) or not math.isfinite(norm2) or not np.any(axis):
        text = " ".join(f"{v:g}" for v in axis)
        raise URDFError(path, f"joint {joint.name!r}: axis xyz={text!r} must be three "
                        "finite numbers, not all zero, whose norm is finite (e.g. \"0 0 1\")")


def _rewrite_continuous(root: ET.Element, continuous: frozenset[str]) -> None:
    """Make each continuous joint a revolute one with limits ±float max (in place)."""
    for joint in root.findall("joint"):
        if joint.get("name") not in continuous or joint.get("type") != "continuous":
            continue
        joint.set("type", "revolute")
        limit = joint.find("limit")
        if limit is None:
            limit = ET.SubElement(joint, "limit", {"effort": "0", "velocity": "0"})
        limit.set("lower", repr(-_PIN_UNBOUNDED))
        limit.set("upper", repr(_PIN_UNBOUNDED))


def parse_urdf(xml: str, path: Path, resolver: MeshResolver, *, inertials: bool = True
               ) -> ParsedUrdf:
    """Read a URDF with yourdfpy and check what needs no model: numbers, joints, axes.

    Args:
        xml: The URDF's text.
        path: The URDF file (for the errors).
        resolver: vsc's filename handler (given to yourdfpy).
        inertials: Read and check the ``<inertial>`` elements. ``False`` leaves them out
            of yourdfpy's reading (the links have no ``inertial``; Pinocchio's XML keeps
            them): what :func:`vsc.arm.inspect_arm` needs to describe an arm whose
            inertials are refused.

    Returns:
        The :class:`ParsedUrdf`.

    Raises:
        URDFError: If the XML is malformed (urdfdom's reason), its root is no ``<robot>``,
            a joint lacks its type or has an invalid axis, or yourdfpy cannot read it.
        InvalidInertiaError: If a mass or inertia attribute is missing or no number.
    """
    root = _xml_root(xml, path)
    if inertials:
        check_inertial_numbers(root, path)
    robot = _load_robot(root, path, resolver, inertials)
    joints: dict[str, Any] = {}
    mimic: dict[str, str] = {}
    for joint in robot.joints:
        if joint.type is None:
            raise URDFError(path, "a <joint> lacks its name or type attribute")
        joints[joint.name] = joint
        if joint.type in ("revolute", "continuous", "prismatic"):
            _check_axis(joint, path)
        if joint.mimic is not None and joint.type != "fixed":
            mimic[joint.name] = joint.mimic.joint or "?"
    continuous = frozenset(j.name for j in robot.joints if j.type == "continuous")
    meshes = tuple((link.name, element.geometry.mesh.filename)
                   for link in robot.links for element in (*link.visuals, *link.collisions)
                   if element.geometry is not None and element.geometry.mesh is not None
                   and element.geometry.mesh.filename is not None)
    _rewrite_continuous(root, continuous)
    return ParsedUrdf(ET.tostring(root, encoding="unicode"), tuple(robot.links), joints,
                      mimic, continuous, meshes)


# --------------------------------------------------------------------------------------
# urdfdom: Pinocchio's model, with urdfdom's reasons.
# --------------------------------------------------------------------------------------


@contextlib.contextmanager
def _native_stderr() -> Iterator[list[str]]:
    """Capture what C++ code (urdfdom's console_bridge) writes on file descriptor 2.

    Yields a list that holds the captured text once the block has ended (empty if fd 2
    cannot be redirected here).
    """
    captured: list[str] = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):
        yield captured
        return
    try:
        with tempfile.TemporaryFile() as tmp:
            os.dup2(tmp.fileno(), 2)
            try:
                yield captured
            finally:
                os.dup2(saved, 2)
                tmp.seek(0)
                captured.append(tmp.read().decode("utf-8", errors="replace"))
    finally:
        os.close(saved)


def _urdfdom_reasons(text: str) -> str:
    """The messages of urdfdom's log ("Error:   joint 'j' is not unique." lines), joined."""
    reasons = []
    for line in text.splitlines():
        found = re.match(r"\s*(?:Error|Warning):\s*(.*?)\.?\s*$", line)
        if found and found.group(1):
            reasons.append(found.group(1))
    return "; ".join(dict.fromkeys(reasons))


def _build_with_log(xml: str) -> tuple[pin.Model | None, Exception | None, str]:
    """``pin.buildModelFromXML`` with urdfdom's log: (model, failure, log text)."""
    with _native_stderr() as log:
        try:
            model = pin.buildModelFromXML(xml)
        except (ValueError, RuntimeError) as exc:
            model, failure = None, exc
        else:
            failure = None
    return model, failure, "".join(log)


def _urdfdom_refusal(xml: str) -> str:
    """The reasons urdfdom gives if Pinocchio refuses the XML, else ""."""
    _, failure, text = _build_with_log(xml)
    if failure is None:
        return ""
    return _urdfdom_reasons(text) or str(failure)


def build_full_model(parsed: ParsedUrdf, path: Path, echo: bool = True) -> pin.Model:
    """Pinocchio's model of the whole URDF; a parse failure carries urdfdom's reason.

    Args:
        parsed: The parsed URDF (its :attr:`ParsedUrdf.xml` is built).
        path: The URDF file (for the error).
        echo: Write urdfdom's warnings on a model it built to stderr.

    Returns:
        The model, every joint of the file in it.

    Raises:
        URDFError: If Pinocchio cannot build it (with urdfdom's reason).
    """
    model, failure, text = _build_with_log(parsed.xml)
    if failure is not None:
        reasons = _urdfdom_reasons(text)
        detail = f"urdfdom: {reasons}" if reasons else str(failure)
        raise URDFError(path, f"Pinocchio cannot build a model from it ({detail})") from failure
    if echo and text.strip():  # urdfdom's warnings on a model it built: keep them visible
        sys.stderr.write(text)
    return model


# --------------------------------------------------------------------------------------
# Joints: kinds and limits.
# --------------------------------------------------------------------------------------


def joint_type(kind: str) -> str | None:
    """"revolute" or "prismatic" for a Pinocchio one-dof joint model name, else None."""
    if kind in _REVOLUTE_KINDS:
        return "revolute"
    if kind in _PRISMATIC_KINDS:
        return "prismatic"
    return None


def _clean_position(value: float, sign: float) -> float:
    if math.isnan(value) or abs(value) >= _UNBOUNDED_POSITION:
        return sign * math.inf
    return float(value)


def _clean_rate(value: float) -> float:
    if math.isnan(value) or value <= 0.0 or value >= _UNBOUNDED_RATE:
        return math.inf
    return float(value)


def joint_limits(joint: Any, continuous: bool) -> tuple[float, float, float, float]:
    """(lower, upper, velocity, effort) of a one-dof joint, ±inf where unbounded.

    Read from yourdfpy's ``<limit>``; an attribute it lacks is 0, urdfdom's default (so
    the numbers are those of Pinocchio's model). Continuous joints, and lower == upper
    (usually 0/0, an exporter's placeholder for "no limit" on a joint that is not
    locked), are unbounded; |x| >= 1e6 reads as unbounded; a velocity or effort <= 0 is
    unspecified (+inf).

    Args:
        joint: A ``yourdfpy.Joint``.
        continuous: Whether the joint is continuous.

    Returns:
        Position limits in [rad] or [m], velocity in [rad/s] or [m/s], effort in [N m]
        or [N].
    """
    limit = joint.limit

    def value(name: str) -> float:
        found = None if limit is None else getattr(limit, name)
        return 0.0 if found is None else float(found)

    lo, hi = value("lower"), value("upper")
    if continuous or lo == hi:
        lo, hi = -math.inf, math.inf
    return (_clean_position(lo, -1.0), _clean_position(hi, 1.0), _clean_rate(value("velocity")),
            _clean_rate(value("effort")))


def check_joints(model: pin.Model, parsed: ParsedUrdf, lock: Sequence[str]) -> None:
    """Refuse the first unlocked joint vsc cannot model.

    Args:
        model: Pinocchio's model of the whole URDF.
        parsed: The parsed URDF.
        lock: The joints that will be locked.

    Raises:
        UnsupportedJointError: For a mimic joint, or one that is not one-dof revolute,
            prismatic or continuous (naming it, with a hint).
    """
    hint_locked = f"already locked: {list(lock)}" if lock else ""
    for jid in range(1, model.njoints):
        name = model.names[jid]
        if name in lock:
            continue
        joint = model.joints[jid]
        kind = joint.shortname()
        if name in parsed.mimic:
            hint = f"it mimics {parsed.mimic[name]!r}"
            raise UnsupportedJointError(name, "mimic", "; ".join(
                h for h in (hint, hint_locked) if h))
        if joint.nq != 1 or joint.nv != 1 or joint_type(kind) is None:
            urdf_kind = parsed.kind(name, "")
            shown = f"{urdf_kind} ({kind})" if urdf_kind else kind
            hint = hint_locked
            if kind == "JointModelFreeFlyer" or urdf_kind == "floating":
                hint = "; ".join(h for h in ("a floating base: vsc models fixed-base arms, "
                                             "remove the floating joint or lock it",
                                             hint_locked) if h)
            raise UnsupportedJointError(name, shown, hint)
