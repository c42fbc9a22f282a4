"""Loading a URDF arm into Pinocchio: :func:`load_arm` and the :class:`Arm` it returns."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from vsc.arm.catalogue import _resolve, _Resolved
from vsc.arm.inertia import check_inertials, check_mass_matrix
from vsc.arm.meshes import MeshResolver, _inside, _mesh_loader, mesh_roots
from vsc.arm.urdf import (
    ParsedUrdf,
    build_full_model,
    check_joints,
    joint_limits,
    joint_type,
    parse_urdf,
)
from vsc.exceptions import (
    JointNotFoundError,
    MeshLocationError,
    ParameterError,
    ShapeError,
    URDFError,
)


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
# Building an arm from a resolved source.
# --------------------------------------------------------------------------------------


def _parse(res: _Resolved, allow_external_meshes: bool
           ) -> tuple[ParsedUrdf, tuple[str, ...] | None]:
    """Parse and check a URDF up to Pinocchio's model: (parsed, mesh roots or None).

    The mesh roots are ``None`` when external meshes are allowed.
    """
    resolver = MeshResolver(res.path, res.package_dirs)
    parsed = parse_urdf(res.xml, res.path, resolver)
    check_inertials(parsed.links, res.path)
    if allow_external_meshes:
        return parsed, None
    roots = mesh_roots(res.path, res.package_dirs, (uri for _, uri in parsed.meshes))
    confined = MeshResolver(res.path, res.package_dirs, roots)
    for link, uri in parsed.meshes:
        confined(uri, link=link)
    return parsed, roots


def _locks(lock: Sequence[str] | None, default: tuple[str, ...], full: pin.Model
           ) -> tuple[str, ...]:
    """The joints to lock, checked against the model, without duplicates."""
    known = [full.names[j] for j in range(1, full.njoints)]
    if isinstance(lock, str):
        lock = (lock,)
    if lock is not None and (not isinstance(lock, Sequence)
                             or not all(isinstance(j, str) for j in lock)):
        raise ParameterError("lock", lock, "None or a list of joint names (strings)")
    locks = tuple(default if lock is None else lock)
    for name in locks:
        if name not in known:
            raise JointNotFoundError(name, known)
    return tuple(dict.fromkeys(locks))


def _build(res: _Resolved, lock: Sequence[str] | None, source: str,
           allow_external_meshes: bool = False) -> Arm:
    parsed, roots = _parse(res, allow_external_meshes)
    full = build_full_model(parsed, res.path)
    locks = _locks(lock, res.default_locks, full)
    check_joints(full, parsed, locks)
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
    check_mass_matrix(model, parsed.joint_child, res.path)
    names, types = [], []
    lower, upper, vel, eff = (np.empty(n) for _ in range(4))
    for jid in range(1, model.njoints):
        name = model.names[jid]
        idx = model.joints[jid].idx_q
        names.append(name)
        continuous = name in parsed.continuous
        types.append("continuous" if continuous
                     else joint_type(model.joints[jid].shortname()))
        lower[idx], upper[idx], vel[idx], eff[idx] = joint_limits(parsed.joints[name],
                                                                  continuous)
    geometry = _GeometryLoader(parsed.xml, full, lock_ids, q_lock, res.package_dirs, res.path,
                               roots)
    return Arm(model=model, name=res.name, source=source, urdf_path=res.path,
               package_dirs=res.package_dirs, locked_joints=locks,
               joint_names=tuple(names), joint_types=tuple(types), lower=lower, upper=upper,
               velocity_limit=vel, effort_limit=eff, _geometry=geometry)


def load_arm(source: str | os.PathLike, lock: Sequence[str] | None = None, *,
             allow_external_meshes: bool = False) -> Arm:
    """Load an arm whose joints are all one-dof, so that ``nq == nv == n``.

    The URDF is read by yourdfpy for vsc's checks and built by Pinocchio (urdfdom), see
    :mod:`vsc.arm.urdf`. Continuous joints (``nq = 2`` in Pinocchio) are rewritten as
    unbounded revolute joints before Pinocchio builds the model (their angle is then one
    coordinate, and ``joint_types`` records "continuous" with ±inf limits). Nothing is
    written to disk.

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
