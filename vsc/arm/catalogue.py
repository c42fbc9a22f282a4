"""The robots vsc knows by name, and where a source (path or name) leads to.

Bundled robots live in ``robots/`` (the package ``vsc.robots`` once installed);
example-robot-data arms are read from its installed distribution.
"""

from __future__ import annotations

import functools
import importlib.metadata
import importlib.resources
import os
from dataclasses import dataclass
from pathlib import Path

from vsc.exceptions import ParameterError, RobotNotFoundError, URDFError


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


#: The bundled robots of a source checkout run without installing (``PYTHONPATH=<checkout>``):
#: the top-level ``robots/`` folder, which an install ships as the package ``vsc.robots``.
_CHECKOUT_ROBOTS = Path(__file__).resolve().parents[2] / "robots"


def _bundled_dir():
    """The folder of the bundled robots: ``vsc.robots``, or a source checkout's ``robots/``."""
    try:
        return importlib.resources.files("vsc.robots")
    except ModuleNotFoundError:
        if (_CHECKOUT_ROBOTS / "__init__.py").is_file():
            return _CHECKOUT_ROBOTS
        raise


def _bundled_names() -> list[str]:
    names = []
    for entry in _bundled_dir().iterdir():
        if entry.name.endswith(".urdf") and entry.is_file():
            names.append(entry.name[: -len(".urdf")])
    return sorted(names)


def robot_names() -> list[str]:
    """Every robot name :func:`vsc.arm.load_arm` accepts: bundled first, then example-robot-data.

    Returns:
        The names, without duplicates.
    """
    names = _bundled_names()
    names += [n for n in erd_arms() if n not in names]
    return names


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
    """The URDF a source names: its text, package folders and default locks."""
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
