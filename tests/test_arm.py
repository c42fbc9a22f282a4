"""Tests of vsc.arm: loading URDF arms, locking, continuous joints, limits, VSA files."""

from __future__ import annotations

import fnmatch
import importlib.resources
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import tomllib

from vsc.arm import (
    Arm,
    RobotInfo,
    example_robot_data_dirs,
    inspect_arm,
    list_robots,
    load_arm,
    load_vsa_file,
    robot_names,
)
from vsc.exceptions import (
    JointNotFoundError,
    ParameterError,
    RobotNotFoundError,
    ShapeError,
    UnsupportedJointError,
    URDFError,
    VsaFileError,
    VscError,
)
from vsc.model import VsaParameters

REPO = Path(__file__).resolve().parents[1]
ROBOTS = list_robots()
G = 9.81

# Table I of the paper.
M_LINK, LC, L, J_LINK = 0.541, 0.085, 0.3, 1.15e-2


def _original_config(original: pin.Model, arm: Arm, q: np.ndarray) -> np.ndarray:
    """Configuration of the unmodified model for the arm's q.

    Continuous joints become (cos, sin), locked joints stay at their neutral value.
    """
    q_full = pin.neutral(original)
    for i, name in enumerate(arm.joint_names):
        joint = original.joints[original.getJointId(name)]
        if joint.nq == 2:
            q_full[joint.idx_q:joint.idx_q + 2] = np.cos(q[i]), np.sin(q[i])
        else:
            q_full[joint.idx_q] = q[i]
    return q_full


def _original_velocity(original: pin.Model, arm: Arm, v: np.ndarray) -> np.ndarray:
    v_full = np.zeros(original.nv)
    for i, name in enumerate(arm.joint_names):
        v_full[original.joints[original.getJointId(name)].idx_v] = v[i]
    return v_full


def _random_q(arm: Arm, rng: np.random.Generator) -> np.ndarray:
    lo = np.where(np.isfinite(arm.lower), arm.lower, -4.0)
    hi = np.where(np.isfinite(arm.upper), arm.upper, 4.0)
    return rng.uniform(lo, hi)


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


_INERTIAL = ('<inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" '
             'ixz="0" iyz="0"/></inertial>')


def _chain_urdf(first_joint: str, extra: str = "") -> str:
    """A two-body URDF whose first joint has the given type, then one revolute joint."""
    return f"""<?xml version="1.0"?>
<robot name="chain">
  <link name="base"/>
  <link name="a">{_INERTIAL}</link>
  <link name="b">{_INERTIAL}</link>
  <joint name="first" type="{first_joint}">
    <parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="5" velocity="2"/>{extra}
  </joint>
  <joint name="second" type="revolute">
    <parent link="a"/><child link="b"/><origin xyz="0.2 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="3" velocity="1"/>
  </joint>
</robot>
"""


# --------------------------------------------------------------------------------------
# The bundled two-link planar arm (paper Sec. V, Table I).
# --------------------------------------------------------------------------------------


def _closed_form_two_link(q, dq, ddq):
    """M, c, g of the planar two-link arm with joint axes along y and gravity along −z."""
    c2 = math.cos(q[1])
    h = M_LINK * L * LC
    M = np.array([
        [2 * J_LINK + M_LINK * (LC**2 + L**2 + LC**2 + 2 * L * LC * c2),
         J_LINK + M_LINK * (LC**2 + L * LC * c2)],
        [J_LINK + M_LINK * (LC**2 + L * LC * c2), J_LINK + M_LINK * LC**2],
    ])
    s2 = math.sin(q[1])
    c = np.array([-h * s2 * (2 * dq[0] * dq[1] + dq[1] ** 2), h * s2 * dq[0] ** 2])
    # Positive angles turn +x towards −z, so the links' heights are −l sin(.).
    g = -G * np.array([
        M_LINK * LC * math.cos(q[0])
        + M_LINK * (L * math.cos(q[0]) + LC * math.cos(q[0] + q[1])),
        M_LINK * LC * math.cos(q[0] + q[1]),
    ])
    return M, c, g, M @ ddq + c + g


def test_two_link_planar_table_one_numbers():
    """The bundled arm's masses, centres of mass, inertias and link length are Table I's."""
    arm = load_arm("two_link_planar")
    assert arm.n == 2 and arm.model.nq == arm.model.nv == 2
    assert arm.joint_names == ("joint1", "joint2")
    assert arm.joint_types == ("revolute", "revolute")
    assert arm.locked_joints == ()
    for jid in (1, 2):
        inertia = arm.model.inertias[jid]
        assert inertia.mass == pytest.approx(M_LINK, abs=0)
        np.testing.assert_allclose(inertia.lever, [LC, 0.0, 0.0], atol=0)
        assert inertia.inertia[1, 1] == pytest.approx(J_LINK, abs=0)
        assert arm.model.joints[jid].shortname() == "JointModelRY"
    np.testing.assert_allclose(arm.model.jointPlacements[2].translation, [L, 0, 0], atol=0)
    np.testing.assert_allclose(arm.model.gravity.linear, [0, 0, -G])
    # No limits in the paper: unbounded, unspecified rates.
    assert np.all(arm.lower == -np.inf) and np.all(arm.upper == np.inf)
    assert np.all(arm.velocity_limit == np.inf) and np.all(arm.effort_limit == np.inf)


def test_two_link_planar_dynamics_match_closed_form():
    """Mass matrix and rnea of the bundled arm equal the textbook two-link planar model.

    M11 = 2I + m(lc² + l² + lc² + 2 l lc cos q2), ..., at seeded random states.
    """
    arm = load_arm("two_link_planar")
    data = arm.model.createData()
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, dq, ddq = rng.uniform(-3, 3, (3, 2))
        M, c, g, tau = _closed_form_two_link(q, dq, ddq)
        M_pin = pin.crba(arm.model, data, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        np.testing.assert_allclose(M_pin, M, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(pin.computeGeneralizedGravity(arm.model, data, q), g,
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(pin.rnea(arm.model, data, q, dq, np.zeros(2)), c + g,
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(pin.rnea(arm.model, data, q, dq, ddq), tau,
                                   rtol=1e-12, atol=1e-12)
    # At q2 = 0: M11 = 2I + m(lc² + (l + lc)²).
    M0 = pin.crba(arm.model, data, np.zeros(2))
    assert M0[0, 0] == pytest.approx(2 * J_LINK + M_LINK * (LC**2 + (L + LC) ** 2), rel=1e-14)


def test_two_link_planar_moves_in_vertical_xz_plane():
    """Every frame stays in the x–z plane, which contains gravity.

    The tip frame is at (l(cos q1 + cos(q1+q2)), 0, −l(sin q1 + sin(q1+q2))).
    """
    arm = load_arm("two_link_planar")
    data = arm.model.createData()
    tip = arm.model.getFrameId("tip")
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = rng.uniform(-3, 3, 2)
        pin.framesForwardKinematics(arm.model, data, q)
        for frame in data.oMf:
            assert abs(frame.translation[1]) < 1e-15
        expected = [L * (math.cos(q[0]) + math.cos(q[0] + q[1])), 0.0,
                    -L * (math.sin(q[0]) + math.sin(q[0] + q[1]))]
        np.testing.assert_allclose(data.oMf[tip].translation, expected, atol=1e-14)


def test_two_link_planar_visual_geometry_is_primitive():
    """The bundled arm draws with primitive shapes only (no mesh files are needed)."""
    arm = load_arm("two_link_planar")
    vis = arm.visual_model
    assert vis.ngeoms >= 5
    for geom in vis.geometryObjects:
        assert geom.meshPath in ("BOX", "CYLINDER", "SPHERE")
        assert geom.parentJoint < arm.model.njoints


def test_urdf_numbers_cite_table_one():
    """Each inertial number of the bundled URDF has an XML comment citing Table I."""
    text = (REPO / "robots" / "two_link_planar.urdf").read_text()
    for number in ("0.541", "0.085", "1.15e-2", "0.3"):
        assert number in text
    assert text.count("(Table I)") >= 6


# --------------------------------------------------------------------------------------
# example-robot-data arms.
# --------------------------------------------------------------------------------------


def _original_and_check_rnea(arm: Arm, seed: int, n_states: int = 5):
    """Check that rnea and crba of the arm equal those of the unmodified Pinocchio model.

    Continuous joints are mapped to cos/sin, locked joints are at zero.
    """
    original = pin.buildModelFromUrdf(str(arm.urdf_path))
    d_arm, d_orig = arm.model.createData(), original.createData()
    rng = np.random.default_rng(seed)
    locked_v = []
    for name in arm.locked_joints:
        joint = original.joints[original.getJointId(name)]
        locked_v += range(joint.idx_v, joint.idx_v + joint.nv)
    keep = [i for i in range(original.nv) if i not in locked_v]
    for _ in range(n_states):
        q = _random_q(arm, rng)
        dq, ddq = rng.standard_normal((2, arm.n))
        q_full = _original_config(original, arm, q)
        tau = pin.rnea(arm.model, d_arm, q, dq, ddq)
        tau_full = pin.rnea(original, d_orig, q_full, _original_velocity(original, arm, dq),
                            _original_velocity(original, arm, ddq))
        order = [original.joints[original.getJointId(j)].idx_v for j in arm.joint_names]
        assert sorted(order) == keep
        np.testing.assert_allclose(tau, tau_full[order], rtol=1e-10, atol=1e-10)
        M = pin.crba(arm.model, d_arm, q)
        M_full = pin.crba(original, d_orig, q_full)
        np.testing.assert_allclose(np.triu(M), np.triu(M_full[np.ix_(order, order)]),
                                   rtol=1e-10, atol=1e-12)


def test_panda_has_seven_joints_fingers_locked():
    """The Panda loads with 7 revolute joints and its two fingers locked at zero opening."""
    arm = load_arm("panda")
    assert arm.n == 7 and arm.model.nq == arm.model.nv == 7
    assert arm.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert arm.locked_joints == ("panda_finger_joint1", "panda_finger_joint2")
    assert set(arm.joint_types) == {"revolute"}
    np.testing.assert_allclose(arm.effort_limit, [87, 87, 87, 87, 12, 12, 12])
    np.testing.assert_allclose(arm.lower[3], -3.0718)
    # The locked fingers' mass still counts.
    total = sum(i.mass for i in arm.model.inertias)
    original = pin.buildModelFromUrdf(str(arm.urdf_path))
    assert total == pytest.approx(sum(i.mass for i in original.inertias), rel=1e-14)
    _original_and_check_rnea(arm, seed=2)


def test_ur5_has_six_revolute_joints():
    """UR5 loads with 6 revolute joints and its URDF limits (±2π, elbow ±π)."""
    arm = load_arm("ur5")
    assert arm.n == 6 and arm.locked_joints == ()
    assert arm.joint_types == ("revolute",) * 6
    np.testing.assert_allclose(arm.upper, [2 * np.pi] * 2 + [np.pi] + [2 * np.pi] * 3)
    np.testing.assert_allclose(arm.effort_limit, [150, 150, 150, 28, 28, 28])
    _original_and_check_rnea(arm, seed=3)


def test_kinova_continuous_joints_become_unbounded_angles():
    """Kinova's continuous joints are one angle each, with ±inf limits.

    rnea at q equals rnea of the original (nq = 9) model at the cos/sin configuration,
    also for angles beyond 2π.
    """
    arm = load_arm("kinova")
    assert arm.n == 6 and arm.model.nq == arm.model.nv == 6
    assert arm.joint_types == ("continuous", "revolute", "revolute", "continuous",
                               "revolute", "continuous")
    cont = np.array([t == "continuous" for t in arm.joint_types])
    assert np.all(arm.lower[cont] == -np.inf) and np.all(arm.upper[cont] == np.inf)
    assert np.all(np.isfinite(arm.lower[~cont])) and np.all(np.isfinite(arm.upper[~cont]))
    assert np.all(np.isfinite(arm.velocity_limit)) and np.all(np.isfinite(arm.effort_limit))
    original = pin.buildModelFromUrdf(str(arm.urdf_path))
    assert original.nq == 9 and original.nv == 6
    _original_and_check_rnea(arm, seed=4)
    # An angle of 2π + a is the same configuration as a.
    data = arm.model.createData()
    rng = np.random.default_rng(5)
    q = _random_q(arm, rng)
    dq, ddq = rng.standard_normal((2, 6))
    q_wrapped = q + 2 * np.pi * cont
    np.testing.assert_allclose(pin.rnea(arm.model, data, q_wrapped, dq, ddq),
                               pin.rnea(arm.model, data, q, dq, ddq), rtol=1e-9, atol=1e-9)


def test_geometry_is_locked_consistently():
    """Locked geometry sits where the full model's does with the locked joint at zero.

    TALOS arm (gripper locked): visual and collision objects, package:// meshes resolved.
    """
    arm = load_arm("talos_arm")
    assert arm.locked_joints == ("gripper_left_joint",)
    original = pin.buildModelFromUrdf(str(arm.urdf_path))
    rng = np.random.default_rng(6)
    q = _random_q(arm, rng)
    q_full = _original_config(original, arm, q)
    for kind, gtype in (("visual", pin.GeometryType.VISUAL),
                        ("collision", pin.GeometryType.COLLISION)):
        reduced = getattr(arm, f"{kind}_model")
        full = pin.buildGeomFromUrdf(original, str(arm.urdf_path), gtype,
                                     package_dirs=list(arm.package_dirs))
        assert reduced.ngeoms == full.ngeoms > 0
        d_r, d_f = arm.model.createData(), original.createData()
        gd_r, gd_f = reduced.createData(), full.createData()
        pin.updateGeometryPlacements(arm.model, d_r, reduced, gd_r, q)
        pin.updateGeometryPlacements(original, d_f, full, gd_f, q_full)
        for i in range(reduced.ngeoms):
            mesh = reduced.geometryObjects[i].meshPath
            assert mesh in ("BOX", "CYLINDER", "SPHERE", "CAPSULE") or Path(mesh).is_file()
            np.testing.assert_allclose(gd_r.oMg[i].homogeneous, gd_f.oMg[i].homogeneous,
                                       atol=1e-12)


# --------------------------------------------------------------------------------------
# Locking.
# --------------------------------------------------------------------------------------


def test_explicit_lock_replaces_defaults():
    """An explicit lock= names exactly the joints to lock, replacing the defaults.

    UR5 without its last wrist joint has n = 5, the Z1 with lock=[] keeps its gripper
    (n = 7), and the dynamics match the original model.
    """
    ur5 = load_arm("ur5", lock=["wrist_3_joint"])
    assert ur5.n == 5 and "wrist_3_joint" not in ur5.joint_names
    assert ur5.locked_joints == ("wrist_3_joint",)
    _original_and_check_rnea(ur5, seed=7)
    z1 = load_arm("z1", lock=[])
    assert z1.n == 7 and z1.joint_names[-1] == "jointGripper"
    assert load_arm("z1").n == 6
    info = {r.name: r for r in ROBOTS}["panda"]
    panda6 = load_arm("panda", lock=[*info.default_locks, "panda_joint7"])
    assert panda6.n == 6
    _original_and_check_rnea(panda6, seed=8)


def test_lock_unknown_joint_lists_joints():
    """Locking a joint the model lacks raises JointNotFoundError listing the real joints."""
    with pytest.raises(JointNotFoundError, match=r"no joint 'elbow'.*'panda_joint1'") as err:
        load_arm("panda", lock=["elbow"])
    assert "panda_finger_joint2" in err.value.known
    assert isinstance(err.value, LookupError)


def test_unlocked_mimic_joint_is_refused():
    """An unlocked mimic joint raises UnsupportedJointError naming it and suggesting lock=."""
    with pytest.raises(UnsupportedJointError,
                       match=r"'panda_finger_joint2'.*mimic.*lock=\['panda_finger_joint2'\]"):
        load_arm("panda", lock=[])
    arm = load_arm("panda", lock=["panda_finger_joint2"])
    assert arm.n == 8 and arm.joint_types[-1] == "prismatic"


@pytest.mark.parametrize("kind", ["floating", "planar"])
def test_multi_dof_joints_are_refused_unless_locked(tmp_path, kind):
    """A floating or planar joint raises UnsupportedJointError naming it.

    Locking it gives a one-joint arm whose dynamics equal the original's at neutral.
    """
    path = _write(tmp_path, f"{kind}.urdf", _chain_urdf(kind))
    with pytest.raises(UnsupportedJointError, match=rf"'first'.*{kind}.*lock=\['first'\]") as e:
        load_arm(path)
    assert e.value.joint == "first"
    arm = load_arm(path, lock=["first"])
    assert arm.n == 1 and arm.joint_names == ("second",)
    _original_and_check_rnea(arm, seed=9)


def test_floating_base_solo_via_free_flyer_joint(tmp_path):
    """A floating-base URDF (solo on a floating joint to the world) is refused by name."""
    robots = example_robot_data_dirs()[0]
    text = (robots / "solo_description/robots/solo.urdf").read_text()
    root = text.index("<link")
    text = (text[:root] + '<link name="world"/><joint name="root_joint" type="floating">'
            '<parent link="world"/><child link="base_link"/></joint>' + text[root:])
    path = _write(tmp_path, "solo_floating.urdf", text)
    with pytest.raises(UnsupportedJointError, match="'root_joint'.*floating"):
        load_arm(path)


# --------------------------------------------------------------------------------------
# Files and errors.
# --------------------------------------------------------------------------------------


def test_unknown_name_lists_known_robots():
    """An unknown name raises RobotNotFoundError listing every known robot."""
    with pytest.raises(RobotNotFoundError, match=r"'no_such_arm'.*'two_link_planar'.*'panda'"
                       ) as err:
        load_arm("no_such_arm")
    assert err.value.known == tuple(robot_names())
    assert {"two_link_planar", "panda", "ur5", "kinova"} <= set(err.value.known)


def test_missing_file_raises_urdf_error(tmp_path):
    """A missing URDF path raises URDFError carrying the path."""
    path = tmp_path / "nothere.urdf"
    with pytest.raises(URDFError, match="file not found") as err:
        load_arm(path)
    assert err.value.path == str(path)
    with pytest.raises(URDFError, match="file not found"):
        load_arm(str(path))


@pytest.mark.parametrize("text, reason", [
    ("<robot name='x'><link name='a'></robot>", "malformed XML"),
    ("not xml at all", "malformed XML"),
    ("<sdf><model/></sdf>", "root element is <sdf>"),
    ("<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='revolute'>"
     "<parent link='a'/><child link='b'/></joint></robot>", "Pinocchio cannot build"),
    ("<robot name='x'><link name='a'/></robot>", "no movable joint"),
])
def test_malformed_urdf_raises_urdf_error(tmp_path, text, reason):
    """Bad URDFs raise URDFError with the path and the reason.

    Malformed XML, a non-URDF root, a URDF Pinocchio refuses (revolute joint without
    limits) and a URDF without movable joints.
    """
    path = _write(tmp_path, "bad.urdf", text)
    with pytest.raises(URDFError, match=reason) as err:
        load_arm(path)
    assert err.value.path == str(path)


def test_nothing_written_next_to_the_urdf(tmp_path):
    """Loading a URDF with continuous joints leaves its folder unchanged (no temp files)."""
    path = _write(tmp_path, "c.urdf", _chain_urdf("continuous"))
    before = sorted(tmp_path.iterdir())
    arm = load_arm(path)
    assert sorted(tmp_path.iterdir()) == before
    assert path.read_text() == _chain_urdf("continuous")
    assert arm.joint_types == ("continuous", "revolute")


def test_limits_are_cleaned(tmp_path):
    """Limits are cleaned: unbounded or unspecified become ±inf, given limits are kept.

    A continuous joint without <limit> has ±inf position and +inf velocity/effort; a
    0/0 placeholder range is unbounded.
    """
    text = _chain_urdf("continuous").replace(
        '<limit lower="-1" upper="1" effort="5" velocity="2"/>', "").replace(
        'lower="-2" upper="2" effort="3" velocity="1"',
        'lower="0" upper="0" effort="3" velocity="1"')
    arm = load_arm(_write(tmp_path, "l.urdf", text))
    np.testing.assert_array_equal(arm.lower, [-np.inf, -np.inf])
    np.testing.assert_array_equal(arm.upper, [np.inf, np.inf])
    np.testing.assert_array_equal(arm.velocity_limit, [np.inf, 1.0])
    np.testing.assert_array_equal(arm.effort_limit, [np.inf, 3.0])
    arm = load_arm(_write(tmp_path, "r.urdf", _chain_urdf("revolute")))
    np.testing.assert_array_equal(arm.lower, [-1, -2])
    np.testing.assert_array_equal(arm.velocity_limit, [2, 1])
    assert not arm.lower.flags.writeable


def test_package_uris_resolve_from_the_urdf_folder(tmp_path):
    """Mesh URIs package://<pkg>/... of a URDF in <dir>/<pkg>/urdf/ resolve.

    A missing mesh raises URDFError when the geometry is first read.
    """
    robots = example_robot_data_dirs()[0]
    (tmp_path / "mypkg" / "meshes").mkdir(parents=True)
    (tmp_path / "mypkg" / "urdf").mkdir()
    shutil.copy(robots / "double_pendulum_description/meshes/link1.stl",
                tmp_path / "mypkg" / "meshes" / "link.stl")
    mesh = '<visual><geometry><mesh filename="package://mypkg/meshes/{}"/></geometry></visual>'
    text = _chain_urdf("revolute").replace(
        f'<link name="b">{_INERTIAL}', f'<link name="b">{_INERTIAL}{mesh.format("link.stl")}')
    arm = load_arm(_write(tmp_path / "mypkg" / "urdf", "m.urdf", text))
    assert arm.visual_model.ngeoms == 1
    assert Path(arm.visual_model.geometryObjects[0].meshPath).samefile(
        tmp_path / "mypkg" / "meshes" / "link.stl")
    broken = load_arm(_write(tmp_path / "mypkg" / "urdf", "b.urdf",
                             text.replace("link.stl", "missing.stl")))
    assert broken.n == 2
    with pytest.raises(URDFError, match="missing.stl"):
        broken.visual_model


# --------------------------------------------------------------------------------------
# list_robots and inspect_arm.
# --------------------------------------------------------------------------------------


def test_list_robots_has_bundled_and_erd_arms():
    """list_robots lists the bundled arm first and the example-robot-data arms."""
    names = [r.name for r in ROBOTS]
    assert names[0] == "two_link_planar" and ROBOTS[0].origin == "bundled"
    assert {"panda", "ur3", "ur5", "ur10", "kinova", "z1", "xarm7", "talos_arm"} <= set(names)
    assert names == robot_names()
    assert {r.name for r in ROBOTS if r.has_vsa_file} == {"two_link_planar", "panda", "ur5"}


@pytest.mark.parametrize("info", ROBOTS, ids=[r.name for r in ROBOTS])
def test_every_listed_robot_loads(info: RobotInfo):
    """Every listed robot loads with nq == nv == n and its listed joint types.

    Limits are consistent and the dynamics equal the unmodified Pinocchio model's.
    """
    arm = load_arm(info.name)
    assert arm.n == info.n == len(arm.joint_names) == arm.model.nq == arm.model.nv
    assert arm.joint_types == info.joint_types
    assert arm.urdf_path == info.path and info.path.is_file()
    assert arm.locked_joints == info.default_locks
    assert np.all(arm.lower < arm.upper)
    assert np.all(arm.velocity_limit > 0) and np.all(arm.effort_limit > 0)
    assert not np.any(np.isnan(np.concatenate([arm.lower, arm.upper])))
    _original_and_check_rnea(arm, seed=10, n_states=2)


def test_inspect_arm_reports_joints_masses_and_support():
    """Function inspect_arm reports joints, limits, masses and why a robot is unsupported."""
    report = inspect_arm("panda")
    assert report.supported and report.n == 7 and report.reason == ""
    assert [j.name for j in report.joints if j.locked] == ["panda_finger_joint1",
                                                          "panda_finger_joint2"]
    original = pin.buildModelFromUrdf(str(report.path))
    assert report.total_mass == pytest.approx(sum(i.mass for i in original.inertias))
    bad = inspect_arm("panda", lock=[])
    assert not bad.supported and "mimic" in bad.reason and bad.n == 0
    assert {j.kind for j in bad.joints} == {"revolute", "prismatic", "mimic"}


# --------------------------------------------------------------------------------------
# Packaging and VSA parameter files.
# --------------------------------------------------------------------------------------


def test_bundled_files_ship_as_package_data():
    """The robots are found through importlib.resources and ship as package data.

    pyproject's package-data patterns cover every file in robots/, so `pip install .`
    ships them.
    """
    files = importlib.resources.files("vsc.robots")
    for name in ("two_link_planar.urdf", "two_link_planar.vsa.toml", "panda.vsa.toml"):
        assert (files / name).is_file()
    config = tomllib.loads((REPO / "pyproject.toml").read_text())
    patterns = config["tool"]["setuptools"]["package-data"]["vsc.robots"]
    assert config["tool"]["setuptools"]["package-dir"]["vsc.robots"] == "robots"
    for path in (REPO / "robots").rglob("*"):
        rel = path.relative_to(REPO / "robots").as_posix()
        if path.is_file() and path.suffix != ".py" and "__pycache__" not in rel:
            assert any(fnmatch.fnmatch(rel, p) for p in patterns), rel


def test_two_link_vsa_file_holds_table_one_values():
    """The two-link VSA file holds Table I's values and the 13.2–400 N m/rad range of [8]."""
    data = load_vsa_file("two_link_planar")
    assert data == {
        "source": data["source"], "motor_inertia": 6.6e-5, "motor_damping": 0.00462,
        "link_damping": 0.001, "stiffness_min": 13.2, "stiffness_max": 400.0,
        "stiffness_nominal": data["stiffness_nominal"],
    }
    assert "Table I" in data["source"]
    assert 13.2 <= data["stiffness_nominal"] <= 400.0
    assert load_vsa_file(load_arm("two_link_planar")) == data


def test_panda_vsa_file_has_seven_joints():
    """panda.vsa.toml gives 7 per-joint values per key within plausible ranges."""
    data = load_vsa_file(load_arm("panda"))
    for key in ("motor_inertia", "motor_damping", "link_damping", "stiffness_min",
                "stiffness_max", "stiffness_nominal"):
        assert len(data[key]) == 7
    assert all(0.1 <= b <= 0.6 for b in data["motor_inertia"])
    assert all(lo < nom < hi for lo, nom, hi in zip(
        data["stiffness_min"], data["stiffness_nominal"], data["stiffness_max"]))


_VALID_VSA = """source = "test"
motor_inertia = 0.1
motor_damping = 0.01
link_damping = 0.0
stiffness_min = 10.0
stiffness_max = 100.0
stiffness_nominal = [50.0, 60.0]
"""


@pytest.mark.parametrize("edit, match", [
    (("motor_inertia = 0.1\n", ""), "missing keys.*motor_inertia"),
    (("source", "colour = 1\nsource"), "unknown keys.*colour"),
    (("motor_inertia = 0.1", "motor_inertia = -0.1"), r"\[motor_inertia\].*must be > 0"),
    (("motor_damping = 0.01", "motor_damping = -1"), r"\[motor_damping\].*>= 0"),
    (("stiffness_max = 100.0", "stiffness_max = 5.0"), "stiffness_min 10.0 must be <"),
    (("[50.0, 60.0]", "[50.0, 600.0]"), r"\[stiffness_nominal\].*600.0 must be in"),
    (("stiffness_min = 10.0", "stiffness_min = [1.0, 2.0, 3.0]"), "different lengths"),
    (("motor_inertia = 0.1", 'motor_inertia = "big"'), r"'big' is not a finite number"),
    (("motor_inertia = 0.1", 'motor_inertia = "0.1"'), r"\[motor_inertia\]: '0.1' is not a fin"),
    (("motor_damping = 0.01", "motor_damping = true"), r"\[motor_damping\]: True is not a fin"),
    (("[50.0, 60.0]", '[50.0, "60.0"]'), r"\[stiffness_nominal\]: '60.0' is not a fin"),
    (('source = "test"', "source = "), "malformed TOML"),
    (('source = "test"', 'source = ""'), r"\[source\].*non-empty string"),
])
def test_invalid_vsa_files_raise(tmp_path, edit, match):
    """Each invalid VSA file raises VsaFileError saying what is wrong and what is valid."""
    path = _write(tmp_path, "x.vsa.toml", _VALID_VSA.replace(*edit))
    with pytest.raises(VsaFileError, match=match) as err:
        load_vsa_file(path)
    assert err.value.path == str(path)
    assert load_vsa_file(_write(tmp_path, "ok.vsa.toml", _VALID_VSA))["stiffness_nominal"] == [
        50.0, 60.0]


def test_vsa_lookup_errors(tmp_path):
    """A robot or arm without a VSA file says so; unknown names and missing paths too.

    Unknown names raise RobotNotFoundError; a known robot or a loaded arm without a VSA file
    says that the VSA file is missing (where vsc looked, how to give one); a missing path
    raises VsaFileError.
    """
    with pytest.raises(RobotNotFoundError, match=r"'no_such_arm'.*'panda'.*'two_link_planar'"):
        load_vsa_file("no_such_arm")
    with pytest.raises(VsaFileError, match=r"ur10\.vsa\.toml: not found: robot 'ur10' has "
                       r"no variable-stiffness parameters .*\[robot\] vsa") as by_name:
        load_vsa_file("ur10")  # a robot vsc knows, without a bundled VSA file
    with pytest.raises(VsaFileError, match="file not found"):
        load_vsa_file(tmp_path / "none.vsa.toml")
    arm = load_arm("ur10")
    stem = re.escape(arm.urdf_path.stem)
    with pytest.raises(VsaFileError, match=stem + r"\.vsa\.toml: not found \(nor .*ur10\."
                       r"vsa\.toml\): robot 'ur10' has no variable-stiffness") as by_arm:
        load_vsa_file(arm)
    for info in (by_name, by_arm):  # each place once; the example is the installed file
        text = str(info.value)
        paths = re.findall(r"(/\S+?\.vsa\.toml)", text)
        assert len(paths) == len(set(paths)) == (2 if info is by_name else 3), text
        assert Path(paths[-1]).name == "two_link_planar.vsa.toml" and Path(paths[-1]).is_file()
        assert Path(paths[-1]).parent == Path(str(importlib.resources.files("vsc.robots")))
    with pytest.raises(VsaFileError, match="no variable-stiffness parameters"):
        VsaParameters.from_file(arm, arm.n)


def test_installed_layout_finds_bundled_robots(tmp_path):
    """In the wheel's layout (robots/ copied to vsc/robots) the bundled robot still loads.

    A subprocess imports a copy of the package laid out as `pip install .` lays it out and
    loads the bundled arm and its VSA file from there.
    """
    site = tmp_path / "site"
    shutil.copytree(REPO / "vsc", site / "vsc", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(REPO / "robots", site / "vsc" / "robots",
                    ignore=shutil.ignore_patterns("__pycache__"))
    code = (
        "import vsc.arm as a, pathlib, sys\n"
        "arm = a.load_arm('two_link_planar')\n"
        "assert arm.n == 2, arm.n\n"
        "assert a.load_vsa_file('two_link_planar')['motor_inertia'] == 6.6e-5\n"
        "print(pathlib.Path(a.__file__).resolve()); print(arm.urdf_path.resolve())\n"
    )
    env = {**os.environ, "PYTHONPATH": str(site)}
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    module, urdf = out.stdout.split()
    assert Path(module) == (site / "vsc" / "arm" / "__init__.py").resolve()
    assert Path(urdf) == (site / "vsc" / "robots" / "two_link_planar.urdf").resolve()


def test_arm_validates_its_fields():
    """Arm refuses limits of the wrong shape and unknown joint types; its arrays are frozen."""
    arm = load_arm("two_link_planar")
    fields = dict(model=arm.model, name="x", source="x", urdf_path=arm.urdf_path,
                  package_dirs=(), locked_joints=(), joint_names=arm.joint_names,
                  joint_types=arm.joint_types, lower=arm.lower, upper=arm.upper,
                  velocity_limit=arm.velocity_limit, effort_limit=arm.effort_limit)
    with pytest.raises(ShapeError, match=r"lower has shape \(3,\): expected \(2,\)"):
        Arm(**{**fields, "lower": np.zeros(3)})
    with pytest.raises(ParameterError, match="'revolute', 'prismatic' or 'continuous'"):
        Arm(**{**fields, "joint_types": ("revolute", "spherical")})
    plain = Arm(**fields)
    assert plain.n == 2 and plain.visual_model.ngeoms == 0
    assert arm.joint_index("joint2") == 1
    with pytest.raises(JointNotFoundError, match="'joint1', 'joint2'"):
        arm.joint_index("joint3")
    with pytest.raises(ParameterError, match="a URDF path"):
        load_arm(42)


# --------------------------------------------------------------------------------------
# Physical validity of masses and inertias (issue 8, section 3).
# --------------------------------------------------------------------------------------

_TWO_LINK = (REPO / "robots" / "two_link_planar.urdf").read_text(encoding="utf-8")
_LINK1_MASS = '<mass value="0.541"/>'
_LINK1_INERTIA = '<inertia ixx="5e-4" ixy="0" ixz="0" iyy="1.15e-2" iyz="0" izz="1.15e-2"/>'


def _two_link_with(link1_mass: str = "0.541", link1_inertia: str = _LINK1_INERTIA,
                   link2_mass: str = "0.541", link2_inertia: str = _LINK1_INERTIA) -> str:
    """The bundled two-link URDF with the inertials of link1 and link2 replaced."""
    first = _TWO_LINK.index(_LINK1_MASS)
    second = _TWO_LINK.index(_LINK1_MASS, first + 1)
    parts = [_TWO_LINK[:first], _TWO_LINK[first:second], _TWO_LINK[second:]]
    parts[1] = parts[1].replace(_LINK1_MASS, f'<mass value="{link1_mass}"/>', 1).replace(
        _LINK1_INERTIA, link1_inertia, 1)
    parts[2] = parts[2].replace(_LINK1_MASS, f'<mass value="{link2_mass}"/>', 1).replace(
        _LINK1_INERTIA, link2_inertia, 1)
    return "".join(parts)


def _inertia(ixx, iyy, izz, ixy=0.0, ixz=0.0, iyz=0.0) -> str:
    return (f'<inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" iyz="{iyz}" '
            f'izz="{izz}"/>')


_ZERO_INERTIA = _inertia(0, 0, 0)


@pytest.mark.parametrize("edit, link, match", [
    ({"link1_mass": "0"}, "link1", "mass 0 kg with principal moments"),
    ({"link2_mass": "0", "link2_inertia": _ZERO_INERTIA}, "link2",
     "joint 'joint2' moves no mass.*singular"),
    ({"link1_mass": "-0.5"}, "link1", "mass -0.5 kg is negative: a mass must be >= 0"),
    ({"link2_mass": "nan"}, "link2", "mass 'nan' is not finite"),
    ({"link2_mass": "inf"}, "link2", "mass 'inf' is not finite"),
    ({"link1_mass": "heavy"}, "link1", "mass 'heavy' is not a number"),
    ({"link1_inertia": _inertia(1.0, 0.01, 0.01)}, "link1",
     "break the triangle inequality: I1 \\+ I2 >= I3"),
    ({"link2_inertia": _inertia(0.01, 0.01, 0.01, ixy=0.5)}, "link2",
     "not positive semi-definite"),
    ({"link2_inertia": _inertia(-0.01, 0.01, 0.01)}, "link2", "not positive semi-definite"),
    ({"link1_inertia": _inertia("nan", 0.01, 0.01)}, "link1", "inertia ixx 'nan' is not finite"),
    ({"link1_inertia": '<inertia ixx="0.01" iyy="0.01" izz="0.01"/>'}, "link1",
     "inertia ixy None is not a number"),
])
def test_invalid_inertias_are_refused_with_the_link(tmp_path, edit, link, match):
    """Zero, negative, NaN or non-numeric masses and non-physical inertias are refused.

    The error is an InvalidInertiaError (a URDFError) naming the link and what is valid;
    inspect_arm reports the arm as unsupported with the same reason.
    """
    from vsc.exceptions import InvalidInertiaError

    path = _write(tmp_path, "bad.urdf", _two_link_with(**edit))
    with pytest.raises(InvalidInertiaError, match=match) as err:
        load_arm(path)
    assert err.value.link == link and f"link {link!r}" in str(err.value)
    assert isinstance(err.value, URDFError) and isinstance(err.value, ValueError)
    report = inspect_arm(path)
    assert not report.supported and report.reason == str(err.value)


@pytest.mark.parametrize("edit", [
    {"link2_inertia": _ZERO_INERTIA},  # a point mass off the joint axis
    {"link1_inertia": _inertia(0.0, 0.01, 0.01)},  # a slender rod: I1 + I2 = I3
    {"link2_mass": "1e-9"},  # tiny but positive (SO-ARM101's gripper frame)
])
def test_physical_boundary_inertias_are_accepted(tmp_path, edit):
    """Point masses, slender rods and tiny masses are physical and M(q) stays regular."""
    arm = load_arm(_write(tmp_path, "ok.urdf", _two_link_with(**edit)))
    M = pin.crba(arm.model, arm.model.createData(), np.array([0.3, -0.7]))
    assert np.all(np.linalg.eigvalsh(np.triu(M) + np.triu(M, 1).T) > 0)


def test_massless_leaf_links_are_accepted(tmp_path):
    """A massless link on a fixed joint (the tip frame) is merged and changes nothing."""
    text = _TWO_LINK.replace('<link name="tip">', '<link name="tip"><inertial><mass value="0"/>'
                             + _ZERO_INERTIA + '</inertial>')
    arm = load_arm(_write(tmp_path, "tip.urdf", text))
    q = np.array([0.4, 1.1])
    np.testing.assert_allclose(pin.crba(arm.model, arm.model.createData(), q),
                               pin.crba(load_arm("two_link_planar").model,
                                        load_arm("two_link_planar").model.createData(), q))


def test_zero_axis_is_refused(tmp_path):
    """A joint axis of zero length (or with NaN) is a URDFError naming the joint."""
    path = _write(tmp_path, "axis.urdf", _TWO_LINK.replace('<axis xyz="0 1 0"/>',
                                                           '<axis xyz="0 0 0"/>', 1))
    with pytest.raises(URDFError, match="joint 'joint1': axis xyz='0 0 0'"):
        load_arm(path)


@pytest.mark.parametrize("old, new, reason", [
    ('name="joint2"', 'name="joint1"', "joint 'joint1' is not unique"),
    ('<link name="link2">', '<link name="linkX">',
     r"child link \[link2\] of joint \[joint2\] not found"),
    ('type="revolute"', 'type="hinge"', r"Joint \[joint1\] has no known type \[hinge\]"),
])
def test_urdf_errors_carry_urdfdom_reason(tmp_path, old, new, reason):
    """The URDFError carries urdfdom's own reason (printed on the C++ stderr)."""
    path = _write(tmp_path, "bad.urdf", _TWO_LINK.replace(old, new, 1))
    with pytest.raises(URDFError, match=f"urdfdom: .*{reason}"):
        load_arm(path)


def test_inspect_floating_base_says_unsupported(tmp_path, capsys):
    """`vsc inspect` of a floating-base URDF reports it unsupported (no IndexError)."""
    from vsc.__main__ import main

    path = _write(tmp_path, "float.urdf", _TWO_LINK.replace(
        '<joint name="joint1" type="revolute">', '<joint name="joint1" type="floating">'))
    report = inspect_arm(path)
    assert not report.supported and "floating base" in report.reason
    joint2 = next(j for j in report.joints if j.name == "joint2")
    assert joint2.kind == "revolute" and joint2.upper == math.inf
    assert main(["inspect", str(path)]) == 0
    assert "supported: no: joint 'joint1'" in capsys.readouterr().out


def test_inspect_cli_reports_invalid_inertia(tmp_path, capsys):
    """`vsc inspect` never calls an arm with a negative mass supported."""
    from vsc.__main__ import main

    path = _write(tmp_path, "neg.urdf", _two_link_with(link2_mass="-1"))
    assert main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert "supported: no: " in out and "link 'link2': mass -1 kg is negative" in out


# --------------------------------------------------------------------------------------
# Meshes stay inside their robot (issue 8, section 5).
# --------------------------------------------------------------------------------------

_STL = ("solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.1 0 0\n"
        "vertex 0 0.1 0\nendloop\nendfacet\nendsolid t\n")


def _robot_with_mesh(tmp_path: Path, uri: str) -> Path:
    """<tmp>/robot/urdf/r.urdf whose tip link shows the mesh ``uri``; outside/secret.stl."""
    (tmp_path / "outside").mkdir(exist_ok=True)
    (tmp_path / "outside" / "secret.stl").write_text(_STL)
    folder = tmp_path / "robot" / "urdf"
    (folder / "meshes").mkdir(parents=True, exist_ok=True)
    (folder / "meshes" / "tip.stl").write_text(_STL)
    text = _TWO_LINK.replace('<geometry><sphere radius="0.02"/></geometry>',
                             f'<geometry><mesh filename="{uri}"/></geometry>')
    return _write(folder, "r.urdf", text)


@pytest.mark.parametrize("form", ["package", "file", "absolute"])
def test_meshes_outside_the_robot_are_refused(tmp_path, form):
    """package://../.., file:// and absolute mesh URIs outside the robot are refused.

    The MeshLocationError names the link, the URI and the allowed folders; with
    allow_external_meshes=True the arm loads and its geometry holds that mesh.
    """
    from vsc.exceptions import MeshLocationError

    secret = tmp_path / "outside" / "secret.stl"
    uri = {"package": "package://../../outside/secret.stl", "file": f"file://{secret}",
           "absolute": str(secret)}[form]
    path = _robot_with_mesh(tmp_path, uri)
    with pytest.raises(MeshLocationError, match="link 'tip': mesh .*outside the robot's "
                       "folders.*allow_external_meshes") as err:
        load_arm(path)
    assert err.value.uri == uri and err.value.link == "tip"
    assert Path(err.value.resolved).samefile(secret)
    assert str((tmp_path / "robot" / "urdf").resolve()) in err.value.roots
    report = inspect_arm(path)
    assert not report.supported and "outside the robot's folders" in report.reason
    arm = load_arm(path, allow_external_meshes=True)
    meshes = [o.meshPath for o in arm.visual_model.geometryObjects if o.meshPath.endswith(
        ".stl")]
    assert len(meshes) == 1 and Path(meshes[0]).samefile(secret)


@pytest.mark.parametrize("uri", ["meshes/tip.stl", "package://urdf/meshes/tip.stl",
                                 "package://robot/urdf/meshes/tip.stl"])
def test_meshes_inside_the_robot_load(tmp_path, uri):
    """Relative and package:// URIs inside the URDF's own folder tree load by default."""
    arm = load_arm(_robot_with_mesh(tmp_path, uri))
    meshes = [o.meshPath for o in arm.visual_model.geometryObjects if o.meshPath.endswith(
        ".stl")]
    assert len(meshes) == 1 and Path(meshes[0]).samefile(
        tmp_path / "robot" / "urdf" / "meshes" / "tip.stl")


def test_ros_package_folder_is_a_mesh_root(tmp_path):
    """A mesh in the URDF's ROS package (an ancestor with package.xml) loads by default."""
    from vsc.exceptions import MeshLocationError

    path = _robot_with_mesh(tmp_path, "../meshes/tip.stl")
    (tmp_path / "robot" / "meshes").mkdir()
    (tmp_path / "robot" / "meshes" / "tip.stl").write_text(_STL)
    with pytest.raises(MeshLocationError):
        load_arm(path)
    (tmp_path / "robot" / "package.xml").write_text("<package/>")
    assert load_arm(path).visual_model.ngeoms >= 1


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_example_robot_data_meshes_still_load(name):
    """The meshes of example-robot-data arms resolve inside its folders and load."""
    arm = load_arm(name)
    share = os.path.realpath(example_robot_data_dirs()[1])
    meshes = [o.meshPath for o in arm.visual_model.geometryObjects
              if os.path.isfile(o.meshPath)]
    assert meshes and all(os.path.realpath(m).startswith(share + os.sep) for m in meshes)


def test_scenario_and_cli_opt_in_to_external_meshes(tmp_path, capsys):
    """[robot] allow_external_meshes and --allow-external-meshes let outside meshes load."""
    from vsc.__main__ import main
    from vsc.scenario import Scenario

    path = _robot_with_mesh(tmp_path, "package://../../outside/secret.stl")
    assert main(["inspect", str(path)]) == 0
    assert "supported: no" in capsys.readouterr().out
    assert main(["inspect", str(path), "--allow-external-meshes"]) == 0
    assert "supported: yes" in capsys.readouterr().out
    data = tomllib.loads((REPO / "vsc" / "scenarios" / "fig2.toml").read_text())
    data["robot"] = {"source": str(path), "vsa": "two_link_planar"}
    with pytest.raises(VscError, match="outside the robot's folders"):
        Scenario.from_dict(data).build()
    data["robot"]["allow_external_meshes"] = True
    plant = Scenario.from_dict(data).build()[0]
    assert plant.arm.visual_model.ngeoms >= 1
    data["robot"]["allow_external_meshes"] = "yes"
    with pytest.raises(VscError, match=r"robot.allow_external_meshes.*true or false"):
        Scenario.from_dict(data)


def test_symlinked_mesh_pointing_outside_is_refused(tmp_path):
    """A mesh inside the folder that is a symlink to a file outside it is refused too."""
    from vsc.exceptions import MeshLocationError

    path = _robot_with_mesh(tmp_path, "meshes/link.stl")
    (path.parent / "meshes" / "link.stl").symlink_to(tmp_path / "outside" / "secret.stl")
    with pytest.raises(MeshLocationError, match="link 'tip'"):
        load_arm(path)
