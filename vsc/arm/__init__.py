"""Loading a URDF arm into Pinocchio: from a path, a bundled name or an example-robot-data name.

:func:`load_arm` turns a URDF into an :class:`Arm` whose joints are all one-dof
(revolute, prismatic, or continuous rewritten as an unbounded revolute angle), so that
``nq == nv == n`` as the variable-stiffness model of the paper needs: eqs. (1)–(2) of
the paper are written for n one-dof elastic joints with link angles ``q`` in R^n.

Grippers and fingers of the known arms are locked by default (they are not part of the
serial chain the paper controls); ``lock=`` names the joints to lock explicitly.

The package, by concern: :mod:`~vsc.arm.catalogue` (robot names, example-robot-data,
where a source leads), :mod:`~vsc.arm.urdf` (yourdfpy's typed model, urdfdom's model and
reasons, joint kinds and limits), :mod:`~vsc.arm.meshes` (vsc's filename handler, mesh
confinement), :mod:`~vsc.arm.inertia` (physical masses and inertias, regular M(q)),
:mod:`~vsc.arm.loading` (:func:`load_arm`, :class:`Arm`), :mod:`~vsc.arm.inspect`
(:func:`list_robots`, :func:`inspect_arm`), :mod:`~vsc.arm.vsa_file`
(:func:`load_vsa_file`).
"""

from vsc.arm.catalogue import (
    ErdArm,
    erd_arms,
    example_robot_data_dirs,
    robot_names,
)
from vsc.arm.catalogue import _bundled_dir as _bundled_dir  # used by tests
from vsc.arm.inspect import ArmReport, JointInfo, RobotInfo, inspect_arm, list_robots
from vsc.arm.loading import Arm, load_arm
from vsc.arm.meshes import MeshResolver
from vsc.arm.vsa_file import (
    VSA_JOINT_KEYS,
    VSA_KEYS,
    VSA_OPTIONAL_KEYS,
    apply_joint_tables,
    load_vsa_file,
)

__all__ = [
    "Arm",
    "ArmReport",
    "ErdArm",
    "JointInfo",
    "MeshResolver",
    "RobotInfo",
    "VSA_JOINT_KEYS",
    "VSA_KEYS",
    "VSA_OPTIONAL_KEYS",
    "apply_joint_tables",
    "erd_arms",
    "example_robot_data_dirs",
    "inspect_arm",
    "list_robots",
    "load_arm",
    "load_vsa_file",
    "robot_names",
]
