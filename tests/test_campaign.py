"""Property-based campaign over bad input: scenario dictionaries and URDF mutations.

Each case starts from a bundled scenario table (fig2, panda, antagonistic) or from the
bundled two-link URDF and applies one to three random mutations (dropped keys, wrong
types, strings and booleans where numbers belong, NaN/inf/negative/huge values, unknown
keys, wrong list lengths, bad reference types; for URDFs: masses, inertias, joint types,
duplicate names, missing links, axes, limits, origins, mesh URIs).

The property: vsc never ends in a traceback. Every failure is a :class:`VscError`
subclass (any other exception type fails the test) and every success is a finite result
(a scenario builds and a 4 ms closed-loop simulation returns finite arrays; a URDF gives
an arm with a finite, positive definite mass matrix and, when it has meshes, a geometry
model whose meshes lie inside the robot's folders).

Hypothesis runs derandomized with a fixed number of examples (1,100 in all), so a CI run
is reproducible. With the environment variable ``VSC_CAMPAIGN_COUNT_ONLY=1`` the tests
only count outcomes (clear error / ran correctly / other) and never fail, and
``VSC_CAMPAIGN_REPORT=<file>`` writes the totals as JSON: that is how the totals before
and after the fixes of issue 8 were measured (run against the old and the new code).
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import xml.etree.ElementTree as ET
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
import tomllib
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import vsc
from vsc.exceptions import VscError
from vsc.scenario import Scenario, bundled_scenario_path

COUNT_ONLY = os.environ.get("VSC_CAMPAIGN_COUNT_ONLY") == "1"
REPORT = os.environ.get("VSC_CAMPAIGN_REPORT")
#: Simulated time of each successful scenario case [s] (a few control steps).
SIM_TIME = 4e-3
SCENARIO_EXAMPLES = 150  # per base scenario (4 of them)
URDF_EXAMPLES = 500

#: (campaign, outcome) -> count; outcomes "error" (a VscError), "ok" (finite result),
#: "other" (any other exception, or a non-finite result).
OUTCOMES: Counter = Counter()
#: The first few "other" cases of each campaign, for the report.
OTHERS: dict[str, list[str]] = {}
#: Every case with its outcome, kept only when a report is asked for.
ERRORS: list[str] | None = [] if REPORT else None

CAMPAIGN = settings(deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.data_too_large])


def _record(campaign: str, outcome: str, detail: str = "") -> None:
    outcome = outcome.split(":", 1)[0]
    OUTCOMES[(campaign, outcome)] += 1
    if ERRORS is not None:
        ERRORS.append(f"{campaign} {outcome} {detail}")
    if outcome == "other":
        OTHERS.setdefault(campaign, [])
        if len(OTHERS[campaign]) < 20:
            OTHERS[campaign].append(detail)
        if not COUNT_ONLY:
            pytest.fail(f"{campaign}: {detail}")


# --------------------------------------------------------------------------------------
# Values.
# --------------------------------------------------------------------------------------

SPECIAL_NUMBERS = [math.nan, math.inf, -math.inf, -1.0, -1, 0, 0.0, 1e300, -1e300, 10 ** 30,
                   1e-3, 0.5, 2, 7, 1e6]
#: Floats away from the subnormal range, so that a step or sample period never asks for
#: an astronomical number of steps (that is the job of the pre-run checks, not this one).
MODERATE = st.floats(min_value=-1e3, max_value=1e3).filter(lambda v: v == 0 or abs(v) > 1e-3)
BAD_VALUES = st.one_of(
    st.sampled_from(SPECIAL_NUMBERS),
    MODERATE,
    st.sampled_from(["abc", "", "1.0", "nan", "-3+1j", "paper", "care", "rk4", "direct",
                     "two_link_planar", "panda", "../nope.urdf", "sum", "sine"]),
    st.booleans(),
    st.just(None),
    st.lists(st.sampled_from([1.0, -1.0, 0.0, "x", math.nan, 1e300]), max_size=4),
    st.just({}),
    st.just({"type": "constant", "value": 1.0}),
    st.just([[1.0, 0.5]]),
)
UNKNOWN_KEYS = st.sampled_from(["bogus", "durration", "Type", "k_ref", "", "q ", "gain"])


def _walk(obj: Any, out: list[tuple[Any, Any]]) -> list[tuple[Any, Any]]:
    """Every (container, key) pair of a nested dict/list, depth first."""
    if isinstance(obj, dict):
        for key, value in obj.items():
            out.append((obj, key))
            _walk(value, out)
    elif isinstance(obj, list):
        for i, value in enumerate(obj):
            out.append((obj, i))
            _walk(value, out)
    return out


def _containers(obj: Any, kind: type) -> list[Any]:
    found = [obj] if isinstance(obj, kind) else []
    for parent, key in _walk(obj, []):
        if isinstance(parent[key], kind):
            found.append(parent[key])
    return found


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


@st.composite
def scenario_mutations(draw: Any, base: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """A deep copy of ``base`` with one to three mutations, and their descriptions."""
    from vsc.references import REFERENCE_TYPES

    data = copy.deepcopy(base)
    done = []
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["replace", "drop", "unknown", "list", "ref_type",
                                   "string_number", "bool_number", "replace", "tweak",
                                   "tweak", "tweak"]))
        leaves = _walk(data, [])
        if op == "replace" and leaves:
            parent, key = draw(st.sampled_from(leaves))
            parent[key] = copy.deepcopy(draw(BAD_VALUES))
            done.append(f"replace {key!r} by {parent[key]!r}")
        elif op == "drop":
            entries = [(p, k) for p, k in leaves if isinstance(p, dict)]
            if entries:
                parent, key = draw(st.sampled_from(entries))
                del parent[key]
                done.append(f"drop {key!r}")
        elif op == "unknown":
            table = draw(st.sampled_from(_containers(data, dict)))
            key = draw(UNKNOWN_KEYS)
            table[key] = copy.deepcopy(draw(BAD_VALUES))
            done.append(f"add {key!r} = {table[key]!r}")
        elif op == "list":
            lists = _containers(data, list)
            if lists:
                items = draw(st.sampled_from(lists))
                how = draw(st.sampled_from(["append", "pop", "clear"]))
                if how == "append" and items:
                    items.append(copy.deepcopy(items[-1]))
                elif how == "pop" and items:
                    items.pop()
                else:
                    items.clear()
                done.append(f"list {how}")
        elif op == "ref_type":
            typed = [d for d in _containers(data, dict) if "type" in d]
            if typed:
                table = draw(st.sampled_from(typed))
                table["type"] = draw(st.sampled_from(list(REFERENCE_TYPES) + ["bogus", ""]))
                done.append(f"type {table['type']!r}")
        elif op == "tweak":  # a number for a number: valid types, odd values
            numbers = [(p, k) for p, k in leaves if _is_number(p[k])]
            if numbers:
                parent, key = draw(st.sampled_from(numbers))
                factor = draw(st.sampled_from([-1.0, 0.0, 0.5, 2.0, 10.0, 1e3]))
                parent[key] = draw(st.one_of(st.just(parent[key] * factor), MODERATE))
                done.append(f"tweak {key!r} -> {parent[key]!r}")
        elif op in ("string_number", "bool_number"):
            numbers = [(p, k) for p, k in leaves if _is_number(p[k])]
            if numbers:
                parent, key = draw(st.sampled_from(numbers))
                parent[key] = (str(parent[key]) if op == "string_number"
                               else draw(st.booleans()))
                done.append(f"{op} {key!r} -> {parent[key]!r}")
    return data, done


# --------------------------------------------------------------------------------------
# (a) Scenario dictionaries.
# --------------------------------------------------------------------------------------

RESULT_ARRAYS = ("t", "q", "dq", "theta", "dtheta", "s", "ds", "k", "tau", "tau_k", "u_k",
                 "q_des", "k_des")


def _run_scenario_case(name: str, data: dict[str, Any], text: str, path: Path) -> str:
    """Check, build and briefly simulate one scenario table; return the outcome."""
    from vsc.simulation import simulate

    try:
        scenario = Scenario.from_dict(data, path, text)
        plant, controller, x0, options = scenario.build()
        options = dict(options)
        options["duration"] = min(float(options["duration"]), SIM_TIME)
        results = simulate(plant, controller, x0=x0, backend="python", **options)
    except VscError as exc:
        return f"error: {type(exc).__name__}: {exc}"
    except Exception as exc:  # noqa: BLE001 - the campaign classifies every exception
        return f"other: {type(exc).__name__}: {exc}"
    for key in RESULT_ARRAYS:
        value = getattr(results, key, None)
        if value is not None and not np.all(np.isfinite(np.asarray(value, dtype=float))):
            return f"other: results.{key} is not finite"
    if len(results.t) < 2:
        return "other: fewer than two samples"
    return "ok"


def _scenario_base(name: str) -> tuple[dict[str, Any], str, Path]:
    """A bundled scenario's table, or ``fig2_variant``: fig2 with every optional section.

    The variant adds an inline VSA table, pole-placement gains, the sampled mode and an
    ``[initial]`` state at rest, so that their keys are mutated too.
    """
    path = bundled_scenario_path("fig2" if name == "fig2_variant" else name)
    text = path.read_text(encoding="utf-8")
    data = tomllib.loads(text)
    if name == "fig2_variant":
        data["robot"]["vsa"] = vsc.load_vsa_file("two_link_planar")
        data["controller"]["gains"] = {"method": "poles", "position": [-3, -3, -3, -3],
                                       "stiffness": ["-5+1j", "-5-1j"]}
        data["simulation"].update(mode="sampled", control_period=1e-3, sample_period=1e-3,
                                  dt=1e-3)
        data["initial"] = {"from_reference": False, "q": [0.1, -0.2], "k": [50.0, 60.0],
                           "perturbation": [0.01, 0.0]}
    return data, text, path


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # diverging cases overflow first
@pytest.mark.parametrize("name", ["fig2", "panda", "antagonistic", "fig2_variant"])
def test_scenario_campaign(name: str) -> None:
    """Mutated scenario tables end in a VscError or in a finite 4 ms simulation."""
    base, text, path = _scenario_base(name)
    first = _run_scenario_case(name, copy.deepcopy(base), text, path)
    assert first == "ok", first

    @settings(CAMPAIGN, max_examples=SCENARIO_EXAMPLES)
    @given(scenario_mutations(base))
    def campaign(case: tuple[dict[str, Any], list[str]]) -> None:
        data, done = case
        outcome = _run_scenario_case(name, data, text, path)
        _record("scenario", outcome, f"{name} {done}: {outcome}")

    campaign()


# --------------------------------------------------------------------------------------
# (b) URDF mutations.
# --------------------------------------------------------------------------------------

TWO_LINK = Path(str(vsc.arm._bundled_dir() / "two_link_planar.urdf")).read_text(
    encoding="utf-8")
STL = """solid t
facet normal 0 0 1
outer loop
vertex 0 0 0
vertex 0.1 0 0
vertex 0 0.1 0
endloop
endfacet
endsolid t
"""
NUMBER_TEXT = st.sampled_from(["nan", "inf", "-inf", "-1", "0", "1e300", "abc", "", "1e-300",
                               "0.541", "1e-2", "5e-4", "-5e-4", "2", " 1 "])
VECTOR_TEXT = st.sampled_from(["0 0 0", "0 1 0", "1 0 0", "nan 0 1", "1 2", "a b c",
                               "0 0 1e300", "0 0 -1", "0.3 0 0", "inf 0 0", ""])
JOINT_TYPES = st.sampled_from(["revolute", "continuous", "prismatic", "fixed", "floating",
                               "planar", "hinge", ""])
LINKS = ("base_link", "link1", "link2", "tip")
JOINTS = ("joint1", "joint2", "tip_joint")


@pytest.fixture(scope="module")
def robot_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A robot folder ``<root>/robot/urdf`` with a mesh inside and a mesh outside it."""
    root = tmp_path_factory.mktemp("campaign")
    urdf = root / "robot" / "urdf"
    (urdf / "meshes").mkdir(parents=True)
    (urdf / "meshes" / "inside.stl").write_text(STL)
    (root / "robot" / "meshes").mkdir()
    (root / "robot" / "meshes" / "sibling.stl").write_text(STL)
    (root / "outside").mkdir()
    (root / "outside" / "secret.stl").write_text(STL)
    return urdf


def _mesh_uris(urdf_dir: Path) -> list[str]:
    outside = urdf_dir.parent.parent / "outside" / "secret.stl"
    return ["package://../../outside/secret.stl", f"file://{outside}", str(outside),
            "../meshes/sibling.stl", "meshes/inside.stl", "package://robot/urdf/meshes/"
            "inside.stl", "package://robot/meshes/sibling.stl", "missing.stl", "",
            "http://example.com/x.stl", "package://", "file://", "/nonexistent/x.stl",
            "package://urdf/../../outside/secret.stl"]


@st.composite
def urdf_mutations(draw: Any, uris: list[str]) -> tuple[str, list[str]]:
    """The two-link URDF with one to three mutations, and their descriptions."""
    root = ET.fromstring(TWO_LINK)
    links = {e.get("name"): e for e in root.findall("link")}
    joints = {e.get("name"): e for e in root.findall("joint")}
    done = []

    def sub(parent: ET.Element, tag: str) -> ET.Element:
        found = parent.find(tag)
        return found if found is not None else ET.SubElement(parent, tag)

    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["mass", "inertia", "remove", "joint_type", "duplicate",
                                   "missing_link", "axis", "limit", "mesh", "origin",
                                   "robot_name", "mimic", "mass", "mesh"]))
        link = links[draw(st.sampled_from(LINKS))]
        joint = joints[draw(st.sampled_from(JOINTS))]
        if op == "mass":
            inertial = sub(link, "inertial")
            sub(inertial, "mass").set("value", value := draw(NUMBER_TEXT))
            done.append(f"{link.get('name')} mass {value!r}")
        elif op == "inertia":
            inertia = sub(sub(link, "inertial"), "inertia")
            attr = draw(st.sampled_from(["ixx", "ixy", "ixz", "iyy", "iyz", "izz"]))
            inertia.set(attr, value := draw(NUMBER_TEXT))
            done.append(f"{link.get('name')} {attr} {value!r}")
        elif op == "remove":
            owner, tag = draw(st.sampled_from(
                [(link, "inertial"), (link, "inertial/mass"), (link, "inertial/inertia"),
                 (joint, "limit"), (joint, "axis"), (joint, "origin"), (joint, "parent"),
                 (joint, "child")]))
            parent_path, _, leaf = tag.rpartition("/")
            parent = owner.find(parent_path) if parent_path else owner
            if parent is not None and parent.find(leaf) is not None:
                parent.remove(parent.find(leaf))
            done.append(f"remove {owner.get('name')}/{tag}")
        elif op == "joint_type":
            joint.set("type", value := draw(JOINT_TYPES))
            done.append(f"{joint.get('name')} type {value!r}")
        elif op == "duplicate":
            what = draw(st.sampled_from(["joint", "link"]))
            if what == "joint":
                joints["joint2"].set("name", "joint1")
            else:
                links["link2"].set("name", "link1")
            done.append(f"duplicate {what}")
        elif op == "missing_link":
            if link in list(root):
                root.remove(link)
            done.append(f"remove link {link.get('name')}")
        elif op == "axis":
            sub(joint, "axis").set("xyz", value := draw(VECTOR_TEXT))
            done.append(f"{joint.get('name')} axis {value!r}")
        elif op == "limit":
            attr = draw(st.sampled_from(["lower", "upper", "effort", "velocity"]))
            sub(joint, "limit").set(attr, value := draw(NUMBER_TEXT))
            done.append(f"{joint.get('name')} limit {attr} {value!r}")
        elif op == "mesh":
            part = draw(st.sampled_from(["visual", "collision"]))
            element = ET.SubElement(link, part)
            geometry = ET.SubElement(element, "geometry")
            ET.SubElement(geometry, "mesh", {"filename": (uri := draw(st.sampled_from(uris)))})
            done.append(f"{link.get('name')} {part} mesh {uri!r}")
        elif op == "origin":
            owner = draw(st.sampled_from([joint, sub(link, "inertial")]))
            attr = draw(st.sampled_from(["xyz", "rpy"]))
            sub(owner, "origin").set(attr, value := draw(VECTOR_TEXT))
            done.append(f"{owner.tag} origin {attr} {value!r}")
        elif op == "robot_name":
            root.attrib.pop("name", None)
            done.append("no robot name")
        elif op == "mimic":
            ET.SubElement(joints["joint2"], "mimic", {"joint": "joint1"})
            done.append("mimic")
    return ET.tostring(root, encoding="unicode"), done


_URDF_CACHE: dict[str, str] = {}


def _run_urdf_case(xml: str, urdf_dir: Path) -> str:
    """Load one URDF text; on success check the mass matrix and the meshes."""
    if xml in _URDF_CACHE:
        return _URDF_CACHE[xml]
    digest = hashlib.sha1(xml.encode()).hexdigest()[:16]
    path = urdf_dir / f"case_{digest}.urdf"
    path.write_text(xml, encoding="utf-8")
    try:
        outcome = _check_urdf(path, urdf_dir)
    finally:
        path.unlink()
    _URDF_CACHE[xml] = outcome
    return outcome


def _check_urdf(path: Path, urdf_dir: Path) -> str:
    try:
        arm = vsc.load_arm(path)
        model = arm.model
        data = model.createData()
        q = pin.neutral(model)
        M = np.array(pin.crba(model, data, q))
        M = np.triu(M) + np.triu(M, 1).T
        g = np.array(pin.computeGeneralizedGravity(model, data, q))
        has_meshes = "<mesh" in path.read_text(encoding="utf-8")
        mesh_paths = ([str(o.meshPath) for o in arm.visual_model.geometryObjects]
                      + [str(o.meshPath) for o in arm.collision_model.geometryObjects]
                      if has_meshes else [])
    except VscError as exc:
        return f"error: {type(exc).__name__}: {exc}"
    except Exception as exc:  # noqa: BLE001 - the campaign classifies every exception
        return f"other: {type(exc).__name__}: {exc}"
    if not (np.all(np.isfinite(M)) and np.all(np.isfinite(g))):
        return "other: non-finite M(q) or g(q)"
    if np.linalg.eigvalsh(M)[0] <= 0.0:
        return f"other: M(q) not positive definite, eigenvalues {np.linalg.eigvalsh(M)}"
    allowed = os.path.realpath(urdf_dir.parent)  # the robot folder (with sibling meshes)
    for mesh in mesh_paths:
        if os.path.isfile(mesh) and not os.path.realpath(mesh).startswith(allowed + os.sep):
            return f"other: mesh {mesh} outside the robot's folders was loaded"
    return "ok"


def test_urdf_campaign(robot_dir: Path) -> None:
    """Mutated two-link URDFs end in a VscError or a finite, positive definite arm."""
    first = _run_urdf_case(TWO_LINK, robot_dir)
    assert first == "ok", first

    @settings(CAMPAIGN, max_examples=URDF_EXAMPLES)
    @given(urdf_mutations(_mesh_uris(robot_dir)))
    def campaign(case: tuple[str, list[str]]) -> None:
        xml, done = case
        outcome = _run_urdf_case(xml, robot_dir)
        _record("urdf", outcome, f"{done}: {outcome}")

    campaign()


def test_campaign_totals() -> None:
    """The totals by outcome (printed, and written as JSON to ``VSC_CAMPAIGN_REPORT``)."""
    totals = {f"{campaign}/{outcome}": count
              for (campaign, outcome), count in sorted(OUTCOMES.items())}
    totals["all"] = sum(OUTCOMES.values())
    print("campaign totals:", json.dumps(totals))
    if REPORT:
        Path(REPORT).write_text(json.dumps({"totals": totals, "others": OTHERS,
                                                  "errors": ERRORS}, indent=1))
    if OUTCOMES:
        assert COUNT_ONLY or OUTCOMES.get(("scenario", "other"), 0) + OUTCOMES.get(
            ("urdf", "other"), 0) == 0
