"""Loading a URDF arm into Pinocchio: from a path, a bundled name or an example-robot-data name.

:func:`load_arm` turns a URDF into an :class:`Arm` whose joints are all one-dof
(revolute, prismatic, or continuous rewritten as an unbounded revolute angle), so that
``nq == nv == n`` as the variable-stiffness model of the paper needs: eqs. (1)–(2) of
the paper are written for n one-dof elastic joints with link angles ``q`` in R^n.

Grippers and fingers of the known arms are locked by default (they are not part of the
serial chain the paper controls); ``lock=`` names the joints to lock explicitly.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import importlib.metadata
import importlib.resources
import math
import os
import re
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from vsc.exceptions import (
    InvalidInertiaError,
    JointNotFoundError,
    MeshLocationError,
    ParameterError,
    RobotNotFoundError,
    ShapeError,
    UnsupportedJointError,
    URDFError,
    VsaFileError,
)

__all__ = [
    "Arm",
    "ArmReport",
    "ErdArm",
    "JointInfo",
    "RobotInfo",
    "VSA_KEYS",
    "VSA_OPTIONAL_KEYS",
    "erd_arms",
    "example_robot_data_dirs",
    "inspect_arm",
    "list_robots",
    "load_arm",
    "load_vsa_file",
    "robot_names",
]

#: Pinocchio's stand-in for "no limit" (what it stores for an unbounded joint).
_PIN_UNBOUNDED = float(np.finfo(float).max)
#: Position limits of at least this magnitude [rad or m] are read as "unbounded".
_UNBOUNDED_POSITION = 1e6
#: Velocity/effort limits of at least this magnitude are read as "unbounded".
_UNBOUNDED_RATE = 1e300

_REVOLUTE_KINDS = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
_PRISMATIC_KINDS = {"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}


# --------------------------------------------------------------------------------------
# The example-robot-data table.
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ErdArm:
    """One fixed-base serial arm of example-robot-data.

    Attributes:
        name: The name vsc knows it by.
        relpath: The URDF's path relative to erd's ``share/example-robot-data/robots``.
        default_locks: Joints (grippers, fingers) locked when ``lock=None``.
        description: One line about the robot.
    """

    name: str
    relpath: str
    default_locks: tuple[str, ...] = ()
    description: str = ""


#: Candidate arms. Chosen by reading the URDFs of example-robot-data 6.0: only fixed-base
#: serial chains; each gripper/finger joint is listed in ``default_locks``. Entries whose
#: file is missing in the installed data are dropped by :func:`erd_arms`. Left out:
#: so100.urdf (its joint and link "gripper" share a name, which Pinocchio 4.1's
#: buildReducedModel refuses), ur3.urdf (nameless robot), baxter (two arms and a head).
_ERD_CANDIDATES: tuple[ErdArm, ...] = (
    ErdArm("panda", "panda_description/urdf/panda.urdf",
           ("panda_finger_joint1", "panda_finger_joint2"),
           "Franka Emika Panda, 7 revolute joints (two prismatic fingers locked)"),
    ErdArm("ur3", "ur_description/urdf/ur3_robot.urdf", (),
           "Universal Robots UR3, 6 revolute joints"),
    ErdArm("ur5", "ur_description/urdf/ur5_robot.urdf", (),
           "Universal Robots UR5, 6 revolute joints"),
    ErdArm("ur10", "ur_description/urdf/ur10_robot.urdf", (),
           "Universal Robots UR10, 6 revolute joints"),
    ErdArm("kinova", "kinova_description/robots/kinova.urdf", (),
           "Kinova Jaco2 j2s6s200, 6 joints (joints 1, 4, 6 continuous)"),
    ErdArm("z1", "z1_description/urdf/z1.urdf", ("jointGripper",),
           "Unitree Z1, 6 revolute joints (gripper locked)"),
    ErdArm("xarm7", "xarm_description/urdf/xarm7.urdf", (),
           "UFactory xArm7, 7 revolute joints"),
    ErdArm("talos_arm", "talos_data/robots/talos_left_arm.urdf", ("gripper_left_joint",),
           "PAL TALOS left arm, 6 revolute joints (gripper locked)"),
    ErdArm("double_pendulum", "double_pendulum_description/urdf/double_pendulum.urdf", (),
           "Double pendulum, 2 revolute joints"),
    ErdArm("double_pendulum_continuous",
           "double_pendulum_description/urdf/double_pendulum_continuous.urdf", (),
           "Double pendulum, 2 continuous joints"),
    ErdArm("double_pendulum_simple",
           "double_pendulum_description/urdf/double_pendulum_simple.urdf", (),
           "Double pendulum with primitive geometry, 2 revolute joints"),
    ErdArm("so_arm101", "so_arm_description/urdf/so101.urdf", ("gripper",),
           "SO-ARM101, 5 revolute joints (gripper locked)"),
    ErdArm("asr_twodof", "asr_twodof_description/urdf/TwoDofs.urdf", (),
           "ASR two-dof planar arm with qb actuators, 2 revolute joints"),
    ErdArm("finger_edu", "finger_edu_description/robots/finger_edu.urdf", (),
           "TriFinger edu finger, 3 revolute joints"),
)

#: Default locks of the bundled robots (none has a gripper).
_BUNDLED_LOCKS: dict[str, tuple[str, ...]] = {}


@functools.lru_cache(maxsize=1)
def example_robot_data_dirs() -> tuple[Path, ...]:
    """Find the installed example-robot-data folders.

    example-robot-data 6.0 ships no Python module; its files live in the distribution
    under ``cmeel.prefix/share/example-robot-data/robots``.

    Returns:
        ``(robots, share)``: the ``robots`` folder and the ``share`` folder (the one that
        resolves ``package://example-robot-data/...`` URIs), or ``()`` if the distribution
        is not installed.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return ()
    robots = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    if not robots.is_dir():
        return ()
    return robots, robots.parent.parent


@functools.lru_cache(maxsize=1)
def erd_arms() -> dict[str, ErdArm]:
    """The example-robot-data arms whose URDF really exists in the installed data.

    Returns:
        A dict name → :class:`ErdArm`, in table order.
    """
    dirs = example_robot_data_dirs()
    if not dirs:
        return {}
    return {a.name: a for a in _ERD_CANDIDATES if (dirs[0] / a.relpath).is_file()}


def _bundled_dir():
    return importlib.resources.files("vsc.robots")


def _bundled_names() -> list[str]:
    names = []
    for entry in _bundled_dir().iterdir():
        if entry.name.endswith(".urdf") and entry.is_file():
            names.append(entry.name[: -len(".urdf")])
    return sorted(names)


def robot_names() -> list[str]:
    """Every robot name :func:`load_arm` accepts: bundled first, then example-robot-data.

    Returns:
        The names, without duplicates.
    """
    names = _bundled_names()
    names += [n for n in erd_arms() if n not in names]
    return names


# --------------------------------------------------------------------------------------
# Arm.
# --------------------------------------------------------------------------------------


class _GeometryLoader:
    """Builds the visual and collision models on first use and keeps them.

    Parsing meshes takes seconds for some arms (and dynamics never needs them), so the
    geometry models are built when :attr:`Arm.visual_model` / :attr:`Arm.collision_model`
    is first read: from the full model, then reduced with the same locked joints and
    configuration as the kinematic model (``pin.buildReducedModel``).
    """

    def __init__(self, xml: str, full_model: pin.Model, lock_ids: Sequence[int],
                 q_lock: np.ndarray, package_dirs: Sequence[str], path: Path,
                 mesh_roots: Sequence[str] | None = None):
        self._xml = xml
        self._mesh_roots = None if mesh_roots is None else tuple(mesh_roots)
        self._full_model = full_model
        self._lock_ids = list(lock_ids)
        self._q_lock = np.array(q_lock, dtype=float)
        self._package_dirs = list(package_dirs)
        self._path = path
        self._models: dict[str, pin.GeometryModel] | None = None

    def get(self, kind: str) -> pin.GeometryModel:
        if self._models is None:
            self._models = self._build()
        return self._models[kind]

    def _build(self) -> dict[str, pin.GeometryModel]:
        geoms = []
        for gtype in (pin.GeometryType.VISUAL, pin.GeometryType.COLLISION):
            try:
                geoms.append(pin.buildGeomFromUrdfString(
                    self._full_model, self._xml, gtype, package_dirs=self._package_dirs,
                    mesh_loader=_mesh_loader()))
            except (ValueError, RuntimeError, OSError) as exc:
                raise URDFError(self._path, f"cannot load its geometry: {exc}") from exc
        if self._mesh_roots is not None:  # what Pinocchio really resolved, checked again
            for geom in geoms:
                for obj in geom.geometryObjects:
                    mesh = str(obj.meshPath)
                    if mesh and os.path.isfile(mesh) and not _inside(mesh, self._mesh_roots):
                        raise MeshLocationError(self._path, str(obj.name), mesh,
                                                os.path.realpath(mesh), self._mesh_roots)
        if self._lock_ids:
            _, geoms = pin.buildReducedModel(self._full_model, geoms, self._lock_ids,
                                             self._q_lock)
        return {"visual": geoms[0], "collision": geoms[1]}


@functools.lru_cache(maxsize=1)
def _mesh_loader():
    import coal  # shipped with Pinocchio

    return coal.CachedMeshLoader()


@dataclass(frozen=True, eq=False)
class Arm:
    """A fixed-base arm with n one-dof joints, ``model.nq == model.nv == n``.

    Attributes:
        model: The Pinocchio model (locked joints removed, continuous joints as
            unbounded revolute joints). Gravity is ``model.gravity`` (−9.81 m/s² along
            world z by default).
        name: The robot's name (the bundled/example-robot-data name, or the URDF stem).
        source: What was passed to :func:`load_arm`.
        urdf_path: The URDF file.
        package_dirs: Folders used to resolve ``package://`` URIs.
        locked_joints: The joints that were locked at their neutral (zero) position.
        joint_names: The joints in ``q`` order.
        joint_types: Per joint "revolute", "prismatic" or "continuous".
        lower: Lower position limits in [rad] or [m], −inf where unbounded.
        upper: Upper position limits in [rad] or [m], +inf where unbounded.
        velocity_limit: Velocity limits in [rad/s] or [m/s], +inf where unspecified.
        effort_limit: Effort limits in [N m] or [N], +inf where unspecified.
    """

    model: pin.Model
    name: str
    source: str
    urdf_path: Path
    package_dirs: tuple[str, ...]
    locked_joints: tuple[str, ...]
    joint_names: tuple[str, ...]
    joint_types: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity_limit: np.ndarray
    effort_limit: np.ndarray
    _geometry: _GeometryLoader | None = field(default=None, repr=False)

    def __post_init__(self):
        n = self.model.nv
        if self.model.nq != n:
            raise ParameterError("model.nq", self.model.nq, f"equal to model.nv = {n}")
        if len(self.joint_names) != n or len(self.joint_types) != n:
            raise ParameterError("joint_names/joint_types", (self.joint_names, self.joint_types),
                                 f"{n} names and {n} types (one per joint)")
        for t in self.joint_types:
            if t not in ("revolute", "prismatic", "continuous"):
                raise ParameterError("joint_types", t, "'revolute', 'prismatic' or 'continuous'")
        for attr in ("lower", "upper", "velocity_limit", "effort_limit"):
            arr = np.array(getattr(self, attr), dtype=float)
            if arr.shape != (n,):
                raise ShapeError(attr, arr.shape, (n,))
            arr.setflags(write=False)
            object.__setattr__(self, attr, arr)
        object.__setattr__(self, "urdf_path", Path(self.urdf_path))

    def __repr__(self) -> str:
        return (f"Arm(name={self.name!r}, n={self.n}, joints={list(self.joint_names)}, "
                f"locked={list(self.locked_joints)}, urdf={str(self.urdf_path)!r})")

    @property
    def n(self) -> int:
        """Number of joints n."""
        return self.model.nv

    @property
    def visual_model(self) -> pin.GeometryModel:
        """Visual geometry (built on first access; meshes are parsed then).

        Raises:
            URDFError: If a mesh cannot be found or read.
        """
        if self._geometry is None:
            return pin.GeometryModel()
        return self._geometry.get("visual")

    @property
    def collision_model(self) -> pin.GeometryModel:
        """Collision geometry (built on first access; meshes are parsed then).

        Raises:
            URDFError: If a mesh cannot be found or read.
        """
        if self._geometry is None:
            return pin.GeometryModel()
        return self._geometry.get("collision")

    def joint_index(self, joint: str) -> int:
        """Index of a joint in ``q``.

        Args:
            joint: The joint's name.

        Returns:
            Its index in 0..n−1.

        Raises:
            JointNotFoundError: If the arm has no such joint.
        """
        try:
            return self.joint_names.index(joint)
        except ValueError:
            raise JointNotFoundError(joint, self.joint_names) from None


# --------------------------------------------------------------------------------------
# Resolving a source.
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Resolved:
    name: str
    origin: str  # "bundled" | "example-robot-data" | "file"
    path: Path
    xml: str
    package_dirs: tuple[str, ...]
    default_locks: tuple[str, ...]


def _looks_like_path(source: str) -> bool:
    return (
        source.lower().endswith((".urdf", ".xml"))
        or os.sep in source
        or (os.altsep is not None and os.altsep in source)
    )


def _read_text(path: Path) -> str:
    if not path.exists():
        raise URDFError(path, "file not found")
    if not path.is_file():
        raise URDFError(path, "not a file")
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise URDFError(path, f"cannot be read: {exc}") from exc


def _file_package_dirs(path: Path) -> tuple[str, ...]:
    dirs = []
    folder = path.resolve().parent
    for _ in range(3):  # the URDF's folder and two ancestors: <dir>/pkg/urdf/x.urdf
        dirs.append(str(folder))
        if folder.parent == folder:
            break
        folder = folder.parent
    dirs += [str(d) for d in example_robot_data_dirs()]
    return tuple(dict.fromkeys(dirs))


def _resolve(source: str | os.PathLike) -> _Resolved:
    if isinstance(source, os.PathLike) or (
        isinstance(source, str) and (_looks_like_path(source) or Path(source).is_file())
    ):
        path = Path(source)
        xml = _read_text(path)
        return _Resolved(path.stem, "file", path, xml, _file_package_dirs(path), ())
    if not isinstance(source, str):
        raise ParameterError("source", source, "a URDF path (str or os.PathLike) or a robot name")
    if source in _bundled_names():
        entry = _bundled_dir() / f"{source}.urdf"
        path = Path(str(entry))
        xml = entry.read_text(encoding="utf-8")
        dirs = (str(path.parent), str(path.parent.parent))
        return _Resolved(source, "bundled", path, xml, dirs,
                         _BUNDLED_LOCKS.get(source, ()))
    arms = erd_arms()
    if source in arms:
        robots, share = example_robot_data_dirs()
        arm = arms[source]
        path = robots / arm.relpath
        xml = _read_text(path)
        dirs = (str(robots), str(robots.parent), str(share))
        return _Resolved(source, "example-robot-data", path, xml, dirs, arm.default_locks)
    raise RobotNotFoundError(source, robot_names())


# --------------------------------------------------------------------------------------
# URDF preprocessing and model building.
# --------------------------------------------------------------------------------------


@dataclass
class _Parsed:
    xml: str
    joint_kinds: dict[str, str]  # URDF type of every joint (before rewriting)
    mimic: dict[str, str]  # movable mimic joint → joint it mimics
    continuous: set[str]
    no_limit_tag: set[str]
    joint_child: dict[str, str] = field(default_factory=dict)  # joint → its child link
    inertials: dict[str, ET.Element] = field(default_factory=dict)  # link → <inertial>
    meshes: list[tuple[str, str]] = field(default_factory=list)  # (link, mesh URI)


def _preprocess(xml: str, path: Path) -> _Parsed:
    """Parse the URDF and rewrite continuous joints as unbounded revolute ones."""
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise URDFError(path, f"malformed XML: {exc}") from exc
    if root.tag != "robot":
        raise URDFError(path, f"root element is <{root.tag}>: a URDF's root must be <robot>")
    kinds: dict[str, str] = {}
    mimic: dict[str, str] = {}
    continuous: set[str] = set()
    no_limit: set[str] = set()
    joint_child: dict[str, str] = {}
    inertials: dict[str, ET.Element] = {}
    meshes: list[tuple[str, str]] = []
    for link in root.findall("link"):
        lname = link.get("name", "?")
        inertial = link.find("inertial")
        if inertial is not None:
            inertials[lname] = inertial
        for part in ("visual", "collision"):
            for element in link.findall(part):
                for mesh in element.findall("geometry/mesh"):
                    if mesh.get("filename") is not None:
                        meshes.append((lname, mesh.get("filename")))
    for joint in root.findall("joint"):
        name = joint.get("name")
        kind = joint.get("type")
        if name is None or kind is None:
            raise URDFError(path, "a <joint> lacks its name or type attribute")
        kinds[name] = kind
        child = joint.find("child")
        if child is not None and child.get("link") is not None:
            joint_child[name] = child.get("link")
        axis = joint.find("axis")
        if axis is not None and kind in ("revolute", "continuous", "prismatic"):
            text = axis.get("xyz", "1 0 0")
            try:
                values = [float(v) for v in text.split()]
            except ValueError:
                values = []
            if len(values) != 3 or not math.isfinite(sum(v * v for v in values)) or not any(
                    values):
                raise URDFError(path, f"joint {name!r}: axis xyz={text!r} must be three "
                                "finite numbers, not all zero, whose norm is finite (e.g. "
                                "\"0 0 1\")")
        m = joint.find("mimic")
        if m is not None and kind != "fixed":
            mimic[name] = m.get("joint", "?")
        if kind == "continuous":
            continuous.add(name)
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                no_limit.add(name)
                limit = ET.SubElement(joint, "limit", {"effort": "0", "velocity": "0"})
            limit.set("lower", repr(-_PIN_UNBOUNDED))
            limit.set("upper", repr(_PIN_UNBOUNDED))
    if root.get("name") is None:  # urdfdom refuses nameless robots
        root.set("name", path.stem)
    return _Parsed(ET.tostring(root, encoding="unicode"), kinds, mimic, continuous, no_limit,
                   joint_child, inertials, meshes)


@contextlib.contextmanager
def _native_stderr():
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


def _build_full_model(parsed: _Parsed, path: Path, echo: bool = True) -> pin.Model:
    """Pinocchio's model of the whole URDF; a parse failure carries urdfdom's reason."""
    with _native_stderr() as log:
        try:
            model = pin.buildModelFromXML(parsed.xml)
        except (ValueError, RuntimeError) as exc:
            failure: Exception | None = exc
        else:
            failure = None
    text = "".join(log)
    if failure is not None:
        reasons = _urdfdom_reasons(text)
        detail = f"urdfdom: {reasons}" if reasons else str(failure)
        raise URDFError(path, f"Pinocchio cannot build a model from it ({detail})") from failure
    if echo and text.strip():  # urdfdom's warnings on a model it built: keep them visible
        sys.stderr.write(text)
    return model


# --------------------------------------------------------------------------------------
# Physical validity of the inertias.
# --------------------------------------------------------------------------------------

#: Relative tolerance on the principal moments (eigenvalues >= 0, triangle inequality):
#: URDF exporters round, and a slender rod (I1 = 0, I2 = I3) is on the boundary.
_INERTIA_RTOL = 1e-6
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _urdf_float(path: Path, link: str, what: str, text: str | None) -> float:
    try:
        value = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InvalidInertiaError(path, link, f"{what} {text!r} is not a number: give a "
                                  "finite number") from None
    if not math.isfinite(value):
        raise InvalidInertiaError(path, link, f"{what} {text!r} is not finite: give a "
                                  "finite number")
    return value


def _check_inertials(parsed: _Parsed, path: Path) -> None:
    """Refuse a link whose ``<inertial>`` is not physical.

    Valid: mass >= 0 and finite; the rotational inertia about the centre of mass
    symmetric positive semi-definite with principal moments I1 <= I2 <= I3 satisfying
    I1 + I2 >= I3 (triangle inequality); a massless link has no rotational inertia.

    Raises:
        InvalidInertiaError: Naming the first invalid link.
    """
    for link, inertial in parsed.inertials.items():
        mass_el = inertial.find("mass")
        if mass_el is None:
            raise InvalidInertiaError(path, link, "its <inertial> has no <mass value=...>: "
                                      "give a mass >= 0 [kg]")
        mass = _urdf_float(path, link, "mass", mass_el.get("value"))
        if mass < 0.0:
            raise InvalidInertiaError(path, link, f"mass {mass:g} kg is negative: a mass "
                                      "must be >= 0 kg")
        inertia_el = inertial.find("inertia")
        if inertia_el is None:
            raise InvalidInertiaError(path, link, "its <inertial> has no <inertia .../>: "
                                      f"give {', '.join(_INERTIA_KEYS)} [kg m^2]")
        c = {k: _urdf_float(path, link, f"inertia {k}", inertia_el.get(k))
             for k in _INERTIA_KEYS}
        tensor = np.array([[c["ixx"], c["ixy"], c["ixz"]],
                           [c["ixy"], c["iyy"], c["iyz"]],
                           [c["ixz"], c["iyz"], c["izz"]]])
        moments = np.linalg.eigvalsh(tensor)
        tol = _INERTIA_RTOL * float(np.max(np.abs(moments)))
        shown = ", ".join(f"{m:.6g}" for m in moments)
        if moments[0] < -tol:
            raise InvalidInertiaError(path, link, f"inertia is not positive semi-definite "
                                      f"(principal moments {shown} kg m^2): every principal "
                                      "moment must be >= 0")
        if moments[0] + moments[1] < moments[2] - tol:
            raise InvalidInertiaError(path, link, f"principal moments {shown} kg m^2 break "
                                      "the triangle inequality: I1 + I2 >= I3 must hold for "
                                      "a real body")
        if mass == 0.0 and moments[2] > 0.0:
            raise InvalidInertiaError(path, link, f"mass 0 kg with principal moments {shown} "
                                      "kg m^2: a massless link has no rotational inertia "
                                      "(give it a mass > 0, or zero inertia)")


def _check_mass_matrix(model: pin.Model, parsed: _Parsed, path: Path) -> None:
    """Refuse an arm whose joint-space inertia matrix M(q) is singular.

    A joint that moves no mass (its child link and everything it carries are massless)
    makes M(q) singular at every q; other singular arrangements are found by evaluating
    M at the neutral configuration and at a few fixed configurations within the limits.

    Raises:
        InvalidInertiaError: Naming the joint's child link.
    """
    def child_link(jid: int) -> str:
        name = model.names[jid]
        return parsed.joint_child.get(name, name)

    for jid in range(1, model.njoints):
        if sum(model.inertias[k].mass for k in model.subtrees[jid]) <= 0.0:
            raise InvalidInertiaError(
                path, child_link(jid),
                f"joint {model.names[jid]!r} moves no mass (this link and every link it "
                "carries have mass 0 kg), so the mass matrix M(q) is singular: give it (or "
                "a link it carries) a mass > 0 kg and a valid inertia")
    n = model.nv
    data = model.createData()
    rng = np.random.default_rng(20080519)
    lo = np.where(np.isfinite(model.lowerPositionLimit) & (np.abs(model.lowerPositionLimit)
                                                           < _UNBOUNDED_POSITION),
                  model.lowerPositionLimit, -math.pi)
    hi = np.where(np.isfinite(model.upperPositionLimit) & (np.abs(model.upperPositionLimit)
                                                           < _UNBOUNDED_POSITION),
                  model.upperPositionLimit, math.pi)
    hi = np.maximum(lo, hi)
    configurations = [np.clip(pin.neutral(model), lo, hi)]
    configurations += [rng.uniform(lo, hi) for _ in range(3)]
    for q in configurations:
        M = np.array(pin.crba(model, data, q))
        M = np.triu(M) + np.triu(M, 1).T
        if not np.all(np.isfinite(M)):
            raise InvalidInertiaError(path, child_link(1), "the mass matrix M(q) has "
                                      "non-finite entries: check the links' <origin> and "
                                      "<inertial> values")
        values, vectors = np.linalg.eigh(M)
        if values[0] <= 1e-12 * max(float(values[-1]), 1e-300):
            jid = int(np.argmax(np.abs(vectors[:, 0]))) + 1 if n else 1
            with np.printoptions(precision=4):
                raise InvalidInertiaError(
                    path, child_link(jid),
                    f"the mass matrix M(q) is singular (or numerically so) at q = {q}: "
                    f"eigenvalues from {values[0]:.3g} to {values[-1]:.3g}; joint "
                    f"{model.names[jid]!r} moves (almost) no inertia about its axis compared "
                    "with the others: give the links it moves mass and rotational inertia")


# --------------------------------------------------------------------------------------
# Where meshes may come from.
# --------------------------------------------------------------------------------------


def _inside(path: str, roots: Sequence[str]) -> bool:
    real = os.path.realpath(path)
    for root in roots:
        try:
            if os.path.commonpath([real, root]) == root:
                return True
        except ValueError:  # different drives
            continue
    return False


def _mesh_roots(res: _Resolved, parsed: _Parsed) -> tuple[str, ...]:
    """The folders whose files a URDF's meshes may be: its own tree and its packages.

    These are the URDF's folder; example-robot-data's ``share`` folder; an ancestor of
    the URDF among the package search folders that holds a ``package.xml`` (a ROS
    package); and for each ``package://NAME/...`` URI the folder ``<dir>/NAME`` it is
    resolved in, when that folder holds the URDF or a ``package.xml``.
    """
    urdf_dir = os.path.realpath(res.path.parent)
    roots = [urdf_dir]
    erd = example_robot_data_dirs()
    if erd:
        roots.append(os.path.realpath(erd[1]))
    for folder in res.package_dirs:
        real = os.path.realpath(folder)
        if _inside(urdf_dir, [real]) and os.path.isfile(os.path.join(real, "package.xml")):
            roots.append(real)
    for _, uri in parsed.meshes:
        if not uri.startswith("package://"):
            continue
        name = uri[len("package://"):].split("/", 1)[0]
        if name in ("", ".", ".."):
            continue
        for folder in res.package_dirs:
            candidate = os.path.realpath(os.path.join(folder, name))
            if os.path.isdir(candidate) and (
                    _inside(urdf_dir, [candidate])
                    or os.path.isfile(os.path.join(candidate, "package.xml"))):
                roots.append(candidate)
    return tuple(dict.fromkeys(roots))


def _resolve_mesh(uri: str, package_dirs: Sequence[str]) -> str:
    """The file a mesh URI names, resolved as Pinocchio does (first existing candidate)."""
    if uri.startswith("package://"):
        rest = uri[len("package://"):]
    elif uri.startswith("file://"):
        return os.path.abspath(uri[len("file://"):])
    elif os.path.isabs(uri):
        return uri
    else:
        rest = uri
    candidates = [os.path.join(folder, rest) for folder in package_dirs]
    for candidate in candidates:
        if os.path.isfile(candidate):
            return candidate
    return os.path.normpath(candidates[0]) if candidates else os.path.abspath(rest)


def _check_meshes(parsed: _Parsed, res: _Resolved, roots: Sequence[str]) -> None:
    """Refuse a mesh URI that resolves outside ``roots``.

    Raises:
        MeshLocationError: Naming the link, the URI and the allowed folders.
    """
    for link, uri in parsed.meshes:
        resolved = _resolve_mesh(uri, res.package_dirs)
        if not _inside(resolved, roots):
            raise MeshLocationError(res.path, link, uri, os.path.realpath(resolved), roots)


def _joint_type(kind: str) -> str | None:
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


def _cleaned_limits(model: pin.Model, jid: int, continuous: bool
                    ) -> tuple[float, float, float, float]:
    """(lower, upper, velocity, effort) of a one-dof joint, ±inf where unbounded."""
    idx = model.joints[jid].idx_q
    idx_v = model.joints[jid].idx_v  # rates are indexed in the tangent space
    lo = float(model.lowerPositionLimit[idx])
    hi = float(model.upperPositionLimit[idx])
    if continuous or lo == hi:
        # Continuous joints are unbounded; lower == upper (usually 0/0) is an exporter's
        # placeholder for "no limit" on a joint that is not locked.
        lo, hi = -math.inf, math.inf
    return (_clean_position(lo, -1.0), _clean_position(hi, 1.0),
            _clean_rate(float(model.velocityLimit[idx_v])),
            _clean_rate(float(model.effortLimit[idx_v])))


def _check_joints(model: pin.Model, parsed: _Parsed, lock: Sequence[str]) -> None:
    """Raise UnsupportedJointError for the first unlocked joint vsc cannot model."""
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
        if joint.nq != 1 or joint.nv != 1 or _joint_type(kind) is None:
            urdf_kind = parsed.joint_kinds.get(name)
            shown = f"{urdf_kind} ({kind})" if urdf_kind else kind
            hint = hint_locked
            if kind == "JointModelFreeFlyer" or urdf_kind == "floating":
                hint = "; ".join(h for h in ("a floating base: vsc models fixed-base arms, "
                                             "remove the floating joint or lock it",
                                             hint_locked) if h)
            raise UnsupportedJointError(name, shown, hint)


def _build(res: _Resolved, lock: Sequence[str] | None, source: str,
           allow_external_meshes: bool = False) -> Arm:
    parsed = _preprocess(res.xml, res.path)
    _check_inertials(parsed, res.path)
    mesh_roots = None if allow_external_meshes else _mesh_roots(res, parsed)
    if mesh_roots is not None:
        _check_meshes(parsed, res, mesh_roots)
    full = _build_full_model(parsed, res.path)
    known = [full.names[j] for j in range(1, full.njoints)]
    if isinstance(lock, str):
        lock = (lock,)
    if lock is not None and (not isinstance(lock, Sequence)
                             or not all(isinstance(j, str) for j in lock)):
        raise ParameterError("lock", lock, "None or a list of joint names (strings)")
    locks = tuple(res.default_locks if lock is None else lock)
    for name in locks:
        if name not in known:
            raise JointNotFoundError(name, known)
    locks = tuple(dict.fromkeys(locks))
    _check_joints(full, parsed, locks)
    q_lock = pin.neutral(full)
    lock_ids = [full.getJointId(name) for name in locks]
    try:
        model = pin.buildReducedModel(full, lock_ids, q_lock) if lock_ids else full
    except (ValueError, RuntimeError) as exc:
        raise URDFError(res.path, f"Pinocchio cannot lock {list(locks)}: {exc}") from exc
    n = model.nv
    if n == 0:
        raise URDFError(res.path, "no movable joint is left (locked: "
                        f"{list(locks)}); vsc needs at least one revolute or prismatic joint")
    _check_mass_matrix(model, parsed, res.path)
    names, types = [], []
    lower, upper, vel, eff = (np.empty(n) for _ in range(4))
    for jid in range(1, model.njoints):
        name = model.names[jid]
        idx = model.joints[jid].idx_q
        names.append(name)
        types.append("continuous" if name in parsed.continuous
                     else _joint_type(model.joints[jid].shortname()))
        lower[idx], upper[idx], vel[idx], eff[idx] = _cleaned_limits(
            model, jid, name in parsed.continuous)
    geometry = _GeometryLoader(parsed.xml, full, lock_ids, q_lock, res.package_dirs, res.path,
                               mesh_roots)
    return Arm(model=model, name=res.name, source=source, urdf_path=res.path,
               package_dirs=res.package_dirs, locked_joints=locks,
               joint_names=tuple(names), joint_types=tuple(types), lower=lower, upper=upper,
               velocity_limit=vel, effort_limit=eff, _geometry=geometry)


def load_arm(source: str | os.PathLike, lock: Sequence[str] | None = None, *,
             allow_external_meshes: bool = False) -> Arm:
    """Load an arm whose joints are all one-dof, so that ``nq == nv == n``.

    Continuous joints (``nq = 2`` in Pinocchio) are rewritten as unbounded revolute
    joints before Pinocchio builds the model (their angle is then one coordinate, and
    ``joint_types`` records "continuous" with ±inf limits). Nothing is written to disk.

    Args:
        source: A URDF path (``package://`` mesh URIs are resolved against the URDF's
            folder and its ancestors and example-robot-data), the name of a bundled
            robot (``robots/<name>.urdf``, e.g. "two_link_planar"), or the name of an
            example-robot-data arm (e.g. "panda", "ur5", "kinova"); see
            :func:`robot_names`.
        lock: Joints to lock at their neutral (zero) position. ``None`` locks the
            robot's default set (the grippers and fingers of the known arms, e.g. the
            Panda's ``panda_finger_joint1/2``); a sequence replaces that set (``[]``
            locks nothing; ``[*info.default_locks, "j"]`` adds to it).
        allow_external_meshes: Read mesh files wherever the URDF points. By default a
            mesh URI (``package://``, ``file://``, absolute or relative) must resolve
            inside the URDF's folder tree, its ROS package (an ancestor holding a
            ``package.xml``), the package folder a ``package://NAME`` URI names (when it
            holds the URDF or a ``package.xml``) or example-robot-data's folders, since
            meshes are embedded into shareable files such as ``animation.html``.

    Returns:
        The :class:`Arm`.

    Raises:
        RobotNotFoundError: If ``source`` is neither a file nor a known robot name (the
            error lists the known names).
        URDFError: If the file is missing, is not well-formed XML, or Pinocchio cannot
            build a model from it (with urdfdom's reason, e.g. "joint 'joint1' is not
            unique").
        InvalidInertiaError: If a link's mass is negative, NaN or not a number, its
            rotational inertia is not positive semi-definite or breaks the triangle
            inequality, or a joint moves no mass so that M(q) is singular (names the link).
        MeshLocationError: If a mesh resolves outside the robot's folders (see
            ``allow_external_meshes``).
        JointNotFoundError: If ``lock`` names a joint the model does not have.
        UnsupportedJointError: If a joint that is not locked is not one-dof revolute,
            prismatic or continuous (floating, planar, ...), or mimics another joint.
    """
    _check_flag("allow_external_meshes", allow_external_meshes)
    res = _resolve(source)
    return _build(res, lock, os.fspath(source), allow_external_meshes)


def _check_flag(name: str, value: Any) -> None:
    if not isinstance(value, bool):
        raise ParameterError(name, value, "True or False")


# --------------------------------------------------------------------------------------
# Listing and inspecting.
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RobotInfo:
    """A robot :func:`load_arm` knows by name.

    Attributes:
        name: The name to pass to :func:`load_arm`.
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
        supported: Whether :func:`load_arm` accepts it with the given locks.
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


def inspect_arm(source: str | os.PathLike, lock: Sequence[str] | None = None, *,
                allow_external_meshes: bool = False) -> ArmReport:
    """Describe a robot: its joints, limits, masses, and whether vsc supports it.

    A robot is supported when :func:`load_arm` accepts it: an unsupported joint, an
    invalid inertia (or a singular mass matrix) or a mesh outside the robot's folders
    gives ``supported=False`` with the reason.

    Args:
        source: As for :func:`load_arm`.
        lock: As for :func:`load_arm`.
        allow_external_meshes: As for :func:`load_arm`.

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
        parsed = _preprocess(res.xml, res.path)
        full = _build_full_model(parsed, res.path, echo=False)
        locks = tuple(res.default_locks if lock is None else lock)
        joints = []
        for jid in range(1, full.njoints):
            name = full.names[jid]
            kind = full.joints[jid].shortname()
            jtype = "continuous" if name in parsed.continuous else _joint_type(kind)
            if name in parsed.mimic:
                jtype = "mimic"
            limits = (math.nan,) * 4
            if full.joints[jid].nq == 1 and full.joints[jid].nv == 1 and name not in locks:
                limits = _cleaned_limits(full, jid, name in parsed.continuous)
            joints.append(JointInfo(name, jtype or parsed.joint_kinds.get(name, kind),
                                    name in locks, *limits))
        masses = tuple((full.names[j], float(full.inertias[j].mass))
                       for j in range(1, full.njoints))
        total = float(sum(i.mass for i in full.inertias))
        return ArmReport(res.name, res.path, False, str(exc), 0, tuple(joints), masses,
                         total, locks)
    joints = [JointInfo(name, t, False, float(lo), float(hi), float(v), float(e))
              for name, t, lo, hi, v, e in zip(arm.joint_names, arm.joint_types, arm.lower,
                                                arm.upper, arm.velocity_limit,
                                                arm.effort_limit)]
    parsed = _preprocess(res.xml, res.path)
    for name in arm.locked_joints:
        kind = "continuous" if name in parsed.continuous else parsed.joint_kinds.get(name, "?")
        joints.append(JointInfo(name, kind, True, math.nan, math.nan, math.nan, math.nan))
    model = arm.model
    masses = tuple((model.names[j], float(model.inertias[j].mass))
                   for j in range(1, model.njoints))
    total = float(sum(i.mass for i in model.inertias))
    return ArmReport(arm.name, arm.urdf_path, True, "", arm.n, tuple(joints), masses, total,
                     arm.locked_joints)


# --------------------------------------------------------------------------------------
# Variable-stiffness parameter files.
# --------------------------------------------------------------------------------------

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
