"""Per-joint device parameters in VSA files: ``[joints.<URDF joint name>]`` (issue 19).

A joint's table overrides the arm-level values for that joint alone; the single form
(no ``joints``) is read bit for bit as before; errors name the joint and list the arm's.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest
from shared import get_arm

from vsc.arm import apply_joint_tables, load_vsa_file
from vsc.exceptions import ParameterError, ScenarioError, VsaFileError
from vsc.model import VsaParameters
from vsc.scenario import load_scenario

HEAD = """\
source = "test"
motor_inertia = 6.6e-5
motor_damping = 0.00462
link_damping = 0.001
stiffness_min = 13.2
stiffness_max = 400.0
stiffness_nominal = 100.0
"""


def vsa_file(tmp_path: Path, tail: str = "", head: str = HEAD) -> Path:
    path = tmp_path / "arm.vsa.toml"
    path.write_text(head + textwrap.dedent(tail), encoding="utf-8")
    return path


def test_joint_tables_override_their_joint_only(tmp_path):
    """joint2's B and range are its own; joint1 keeps the arm-level values."""
    path = vsa_file(tmp_path, """
        [joints.joint2]
        motor_inertia = 1e-4
        stiffness_max = 300.0
        torque_max = 2.0
        """)
    arm = get_arm("two_link_planar")
    for params in (VsaParameters.from_file(path, arm.n, arm.joint_names),
                   VsaParameters.from_dict(load_vsa_file(path), arm.n, arm.joint_names)):
        np.testing.assert_array_equal(params.motor_inertia, [6.6e-5, 1e-4])
        np.testing.assert_array_equal(params.stiffness_max, [400.0, 300.0])
        np.testing.assert_array_equal(params.stiffness_min, [13.2, 13.2])
        np.testing.assert_array_equal(params.torque_max, [np.inf, 2.0])  # joint 1: unlimited
        assert params.stiffness_input_max is None


def test_the_single_form_is_read_bit_for_bit(tmp_path):
    """Without joint tables: the same parameters whether joint names are given or not."""
    arm = get_arm("panda")
    for name in ("two_link_planar", "panda", "qbmove"):
        n = get_arm(name).n if name != "qbmove" else arm.n
        plain = VsaParameters.from_dict(load_vsa_file(name), n)
        named = VsaParameters.from_file(name, n, [f"j{i}" for i in range(n)])
        for key, value in plain.to_dict().items():
            assert named.to_dict()[key] == value, (name, key)
    data = load_vsa_file("panda")
    assert apply_joint_tables(data, arm.joint_names) is data


def test_a_per_joint_list_is_the_default_of_the_joints_not_named(tmp_path):
    """Arm-level per-joint lists stay per joint; a table replaces its joint's entry."""
    head = HEAD.replace("motor_inertia = 6.6e-5", "motor_inertia = [1e-4, 2e-4]")
    path = vsa_file(tmp_path, """
        [joints.joint1]
        motor_inertia = 5e-5
        """, head=head)
    params = VsaParameters.from_file(path, 2, ["joint1", "joint2"])
    np.testing.assert_array_equal(params.motor_inertia, [5e-5, 2e-4])


def test_the_scenario_reads_joint_tables_of_a_file_and_of_an_inline_table(tmp_path):
    """[robot] vsa = a file with joint tables, or an inline [robot.vsa.joints.*] table."""
    path = vsa_file(tmp_path, """
        [joints.joint1]
        motor_damping = 0.01
        """)
    inline = "\n".join(f"{line.split('=')[0].strip()} = {line.split('=', 1)[1].strip()}"
                       for line in HEAD.strip().splitlines())
    for robot in (f'vsa = "{path.name}"', "[robot.vsa]\n" + inline
                  + "\n[robot.vsa.joints.joint1]\nmotor_damping = 0.01"):
        scenario = tmp_path / "s.toml"
        scenario.write_text(textwrap.dedent(f"""\
            name = "s"
            [robot]
            source = "two_link_planar"
            {robot}
            [stiffness]
            model = "direct"
            [controller]
            type = "dynamic_fl"
            [references.q]
            type = "constant"
            value = [0.1, 0.2]
            [references.k]
            type = "constant"
            value = [50.0, 60.0]
            [simulation]
            duration = 0.01
            """), encoding="utf-8")
        plant = load_scenario(scenario).build()[0]
        np.testing.assert_array_equal(plant.params.motor_damping, [0.01, 0.00462])


@pytest.mark.parametrize("tail, match", [
    ("[joints.joint3]\nmotor_inertia = 1e-4\n",
     r"\[joints.joint3\]: no joint 'joint3' in the arm \(did you mean 'joint[12]'\?\): its "
     r"joints are \['joint1', 'joint2'\]"),
    ("[joints.joint2]\nstiffness_max = 10.0\n",
     r"joint 'joint2': stiffness_min 13.2 must be < stiffness_max 10.0"),
    ("[joints.joint1]\nstiffness_nominal = 500.0\n",
     r"joint 'joint1': stiffness_nominal 500.0 must be in \[13.2, 400.0\]"),
])
def test_errors_name_the_joint(tmp_path, tail, match):
    path = vsa_file(tmp_path, tail)
    with pytest.raises(VsaFileError, match=match):
        VsaParameters.from_file(path, 2, ["joint1", "joint2"])


@pytest.mark.parametrize("tail, match", [
    ("[joints.joint2]\nmotor_inertai = 1e-4\n",
     r"joint 'joint2': unknown keys \['motor_inertai'\]"),
    ("[joints.joint2]\nmotor_inertia = -1.0\n",
     r"joint 'joint2': motor_inertia = -1.0 must be > 0"),
    ("[joints.joint2]\nlink_damping = [0.1, 0.2]\n",
     r"joint 'joint2': link_damping = \[0.1, 0.2\] is not a finite number \(one value"),
    ("[joints.joint2]\nsource = 'x'\n", r"joint 'joint2': unknown keys \['source'\]"),
    ("joints = 3\n", r"must be tables \[joints.<URDF joint name>\]"),
])
def test_a_malformed_joint_table_is_refused_when_the_file_is_read(tmp_path, tail, match):
    """Keys and values are checked at load, before any arm is known."""
    with pytest.raises(VsaFileError, match=match):
        load_vsa_file(vsa_file(tmp_path, tail))


def test_joint_tables_need_the_arms_joint_names(tmp_path):
    """from_dict of a table with joint tables but no names: says what to pass."""
    data = load_vsa_file(vsa_file(tmp_path, "[joints.joint1]\nmotor_inertia = 1e-4\n"))
    assert "joints" in data
    with pytest.raises(ParameterError, match="joint_names=arm.joint_names"):
        VsaParameters.from_dict(data, 2)


def test_a_scenario_error_names_the_key_and_the_joint(tmp_path):
    """A scenario whose VSA file names a joint the arm lacks: a ScenarioError at robot.vsa."""
    path = vsa_file(tmp_path, "[joints.elbow]\nmotor_inertia = 1e-4\n")
    scenario = tmp_path / "s.toml"
    scenario.write_text(textwrap.dedent(f"""\
        name = "s"
        [robot]
        source = "two_link_planar"
        vsa = "{path.name}"
        [stiffness]
        model = "direct"
        [controller]
        type = "dynamic_fl"
        [references.q]
        type = "constant"
        value = [0.1, 0.2]
        [references.k]
        type = "constant"
        value = [50.0, 60.0]
        [simulation]
        duration = 0.01
        """), encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"robot.vsa.*elbow.*\['joint1', 'joint2'\]"):
        load_scenario(scenario).build()
