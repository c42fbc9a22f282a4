"""Tests of vsc.arm's URDF reading: yourdfpy's typed model, vsc's filename handler, urdfdom.

The references are independent of vsc: Pinocchio's own model and geometry built from the
same file, and yourdfpy's own filename handler (to show what vsc's rule changes).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from vsc.arm import MeshResolver, RobotInfo, inspect_arm, list_robots, load_arm
from vsc.exceptions import (
    InvalidInertiaError,
    MeshLocationError,
    UnsupportedJointError,
    URDFError,
)

REPO = Path(__file__).resolve().parents[1]
TWO_LINK = (REPO / "robots" / "two_link_planar.urdf").read_text(encoding="utf-8")
ROBOTS = list_robots()
STL = ("solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.1 0 0\n"
       "vertex 0 0.1 0\nendloop\nendfacet\nendsolid t\n")
SPHERE = '<geometry><sphere radius="0.02"/></geometry>'


def _package(tmp_path: Path, uri: str) -> tuple[Path, Path, Path]:
    """<tmp>/pkgs/NAME/urdf/r.urdf (a ROS package) whose tip shows the mesh ``uri``.

    The package holds the real mesh NAME/meshes/x.stl and a decoy NAME/urdf/meshes/x.stl,
    the file a handler dropping NAME from ``package://NAME/meshes/x.stl`` finds.

    Returns:
        (URDF, real mesh, decoy mesh).
    """
    package = tmp_path / "pkgs" / "NAME"
    (package / "meshes").mkdir(parents=True)
    (package / "urdf" / "meshes").mkdir(parents=True)
    (package / "package.xml").write_text("<package/>")
    real, decoy = package / "meshes" / "x.stl", package / "urdf" / "meshes" / "x.stl"
    real.write_text(STL)
    decoy.write_text(STL.replace("solid t", "solid decoy"))
    urdf = package / "urdf" / "r.urdf"
    urdf.write_text(TWO_LINK.replace(SPHERE, f'<geometry><mesh filename="{uri}"/></geometry>',
                                     1))
    return urdf, real, decoy


def _pinocchio_mesh(urdf: Path, package_dirs: tuple[str, ...]) -> str:
    """The mesh file Pinocchio itself resolves for the URDF's only mesh."""
    model = pin.buildModelFromUrdf(str(urdf))
    geom = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.VISUAL,
                                 package_dirs=list(package_dirs))
    meshes = [o.meshPath for o in geom.geometryObjects if o.meshPath.endswith(".stl")]
    assert len(meshes) == 1
    return meshes[0]


@pytest.mark.parametrize("form", ["package", "relative", "parent", "file", "absolute"])
def test_filename_handler_resolves_as_pinocchio_does(tmp_path, form):
    """The handler of vsc names the file Pinocchio loads, for every URI form.

    ``package://NAME/meshes/x.stl`` is ``<dir>/NAME/meshes/x.stl`` (not the decoy
    ``<urdf dir>/meshes/x.stl`` yourdfpy's own handler picks), and the loaded arm's
    geometry holds that file.
    """
    import yourdfpy

    real = tmp_path / "pkgs" / "NAME" / "meshes" / "x.stl"
    uri = {"package": "package://NAME/meshes/x.stl", "relative": "meshes/x.stl",
           "parent": "../meshes/x.stl", "file": f"file://{real}", "absolute": str(real)}[form]
    urdf, real, decoy = _package(tmp_path, uri)
    arm = load_arm(urdf)
    handler = MeshResolver(urdf, arm.package_dirs)
    expected = _pinocchio_mesh(urdf, arm.package_dirs)
    assert Path(handler(uri)).samefile(expected)
    loaded = [o.meshPath for o in arm.visual_model.geometryObjects
              if o.meshPath.endswith(".stl")]
    assert len(loaded) == 1 and Path(loaded[0]).samefile(expected)
    if form == "package":
        assert Path(expected).samefile(real)
        theirs = yourdfpy.filename_handler_magic(uri, dir=str(urdf.parent))
        assert Path(theirs).samefile(decoy)  # the rule vsc's handler replaces


def test_handler_refuses_outside_meshes_when_yourdfpy_loads_them(tmp_path):
    """Given to yourdfpy for a scene with meshes, the confined handler still refuses.

    A mesh outside the robot raises MeshLocationError from inside yourdfpy's loading;
    the same handler lets yourdfpy load the mesh inside the package (Pinocchio's file).
    """
    import yourdfpy

    (tmp_path / "outside").mkdir()
    (tmp_path / "outside" / "secret.stl").write_text(STL)
    uri = "package://NAME/../../outside/secret.stl"
    urdf, _, _ = _package(tmp_path, uri)
    dirs = load_arm(urdf, allow_external_meshes=True).package_dirs
    roots = (str((tmp_path / "pkgs" / "NAME").resolve()),)
    handler = MeshResolver(urdf, dirs, roots)
    with pytest.raises(MeshLocationError, match="outside the robot's folders") as err:
        yourdfpy.URDF.load(str(urdf), filename_handler=handler, build_scene_graph=True,
                           load_meshes=True)
    assert err.value.uri == uri
    assert Path(err.value.resolved).samefile(tmp_path / "outside" / "secret.stl")
    with pytest.raises(MeshLocationError, match="link 'tip'"):
        load_arm(urdf)
    inside, real, _ = _package(tmp_path / "second", "package://NAME/meshes/x.stl")
    handler = MeshResolver(inside, load_arm(inside).package_dirs,
                           (str(real.parent.parent.resolve()),))
    scene = yourdfpy.URDF.load(str(inside), filename_handler=handler,
                               build_scene_graph=True, load_meshes=True).scene
    assert len(scene.geometry) >= 1


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "r.urdf"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("old, new, error, match", [
    ('<joint name="joint2" type="revolute">',
     '<joint name="joint2" type="revolute"><mimic joint="joint1" multiplier="-1"/>',
     UnsupportedJointError, r"'joint2'.*mimic.*it mimics 'joint1'"),
    ('<mass value="0.541"/>', '<mass value="-2"/>', InvalidInertiaError,
     "link 'link1': mass -2 kg is negative"),
    ('<mass value="0.541"/>', "<mass/>", InvalidInertiaError,
     "link 'link1': mass None is not a number"),
    ('<parent link="link1"/>', "", URDFError,
     "Pinocchio cannot build a model from it \\(urdfdom: .*joint2"),
])
def test_errors_keep_their_classes(tmp_path, old, new, error, match):
    """A mimic joint, a negative or missing mass, a joint without parent: same classes.

    What yourdfpy cannot read (a <joint> without <parent>) is a URDFError with urdfdom's
    reason, never yourdfpy's AttributeError.
    """
    assert old in TWO_LINK
    with pytest.raises(error, match=match):
        load_arm(_write(tmp_path, TWO_LINK.replace(old, new, 1)))


def test_missing_limits(tmp_path):
    """A revolute joint without <limit> is urdfdom's refusal; a continuous one is unbounded."""
    text = TWO_LINK
    start = text.index("<limit", text.index('<joint name="joint2"'))
    without = text[:start] + text[text.index("/>", start) + 2:]
    assert "<limit" not in without[without.index('<joint name="joint2"'):]
    with pytest.raises(URDFError, match="Pinocchio cannot build a model from it"):
        load_arm(_write(tmp_path, without))
    continuous = without.replace('<joint name="joint2" type="revolute">',
                                 '<joint name="joint2" type="continuous">')
    arm = load_arm(_write(tmp_path, continuous))
    assert arm.joint_types[1] == "continuous"
    assert (arm.lower[1], arm.upper[1], arm.velocity_limit[1], arm.effort_limit[1]) == (
        -math.inf, math.inf, math.inf, math.inf)


def _kind(joint: pin.JointModel) -> str:
    """Pinocchio's joint model as a URDF kind (RUB* is a continuous joint, nq = 2)."""
    name = joint.shortname()
    if name.startswith("JointModelRUB"):
        return "continuous"
    return "revolute" if name.startswith("JointModelR") else "prismatic"


def _clean(lo: float, hi: float, velocity: float, effort: float, continuous: bool):
    """Pinocchio's limits with the rules docs/DESIGN.md states, written out here."""
    if continuous or lo == hi:
        lo, hi = -math.inf, math.inf
    lo = -math.inf if abs(lo) >= 1e6 else lo
    hi = math.inf if abs(hi) >= 1e6 else hi
    rate = [math.inf if not (0 < r < 1e300) else r for r in (velocity, effort)]
    return lo, hi, *rate


@pytest.mark.parametrize("info", ROBOTS, ids=[r.name for r in ROBOTS])
def test_joints_limits_and_masses_match_pinocchio(info: RobotInfo):
    """Joints, kinds, limits and masses vsc reports equal Pinocchio's model of the file.

    Pinocchio builds the unmodified file (continuous joints with nq = 2); vsc's kinds and
    limits come from yourdfpy's typed model, its masses from the model it built.
    """
    original = pin.buildModelFromUrdf(str(info.path))
    arm, report = load_arm(info.name), inspect_arm(info.name)
    names = [original.names[j] for j in range(1, original.njoints)]
    assert [n for n in names if n not in arm.locked_joints] == list(arm.joint_names)
    assert {j.name for j in report.joints} == set(names)
    for i, name in enumerate(arm.joint_names):
        jid = original.getJointId(name)
        joint = original.joints[jid]
        kind = _kind(joint)
        assert arm.joint_types[i] == kind
        expected = _clean(original.lowerPositionLimit[joint.idx_q],
                          original.upperPositionLimit[joint.idx_q],
                          original.velocityLimit[joint.idx_v], original.effortLimit[joint.idx_v],
                          kind == "continuous")
        got = (arm.lower[i], arm.upper[i], arm.velocity_limit[i], arm.effort_limit[i])
        assert got == expected, name
        sub = sum(original.inertias[k].mass for k in original.subtrees[jid])
        assert sum(arm.model.inertias[k].mass for k in arm.model.subtrees[i + 1]) == (
            pytest.approx(sub, rel=1e-13))
    assert report.total_mass == pytest.approx(sum(i.mass for i in original.inertias),
                                              rel=1e-13)


def test_yourdfpy_is_imported_only_to_parse_a_urdf():
    """`import vsc` and the CLI module do not import yourdfpy (nor trimesh); load_arm does."""
    code = ("import sys, vsc, vsc.__main__\n"
            "before = {'yourdfpy', 'trimesh'} & set(sys.modules)\n"
            "vsc.load_arm('two_link_planar')\n"
            "print(sorted(before), 'yourdfpy' in sys.modules)\n")
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["[]", "True"]


def test_unreadable_inertials_are_still_inspected(tmp_path):
    """inspect_arm describes an arm whose <inertial> yourdfpy cannot read (no number).

    Its joints and limits come from yourdfpy without the inertials, its masses from
    Pinocchio; the reason is load_arm's error.
    """
    path = _write(tmp_path, TWO_LINK.replace('<mass value="0.541"/>', '<mass value="x"/>', 1))
    with pytest.raises(InvalidInertiaError) as err:
        load_arm(path)
    report = inspect_arm(path)
    assert not report.supported and report.reason == str(err.value)
    assert [j.name for j in report.joints] == ["joint1", "joint2"]
    assert all(j.upper == math.inf and j.kind == "revolute" for j in report.joints)
    assert np.isfinite(report.total_mass)
