"""Tests of vsc.scenario: reading, checking and building TOML scenario files."""

from __future__ import annotations

import math
import shutil
import textwrap
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from vsc.control import CONTROLLERS, care_gains, paper_gains, pole_placement_gains
from vsc.exceptions import RobotNotFoundError, ScenarioError, StiffnessRangeError
from vsc.scenario import Scenario, bundled_scenarios, load_scenario, run_scenario

BUNDLED = sorted(bundled_scenarios())
REPO = Path(__file__).resolve().parent.parent

# A small valid scenario; tests replace parts of it.
MINIMAL = """\
name = "mini"
description = "a small test scenario"

[robot]
source = "two_link_planar"

[stiffness]
model = "direct"

[controller]
type = "dynamic_fl"

[references]
q = { type = "sine", amplitude = 0.2, frequency = 0.5, n = 2 }
k = { type = "constant", value = 60.0 }

[simulation]
duration = 0.05
dt = 5e-3
sample_period = 5e-3
"""


def write(tmp_path: Path, text: str, name: str = "scenario.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def line_of(text: str, fragment: str) -> int:
    """1-based number of the first line of ``text`` containing ``fragment``."""
    for number, line in enumerate(textwrap.dedent(text).splitlines(), start=1):
        if fragment in line:
            return number
    raise AssertionError(f"{fragment!r} not in text")


@pytest.fixture(scope="module")
def built() -> dict[str, tuple]:
    """Every bundled scenario, loaded and built once for the module."""
    out = {}
    for name in BUNDLED:
        scenario = load_scenario(name)
        out[name] = (scenario, *scenario.build())
    return out


# --------------------------------------------------------------------------- bundled


def test_the_required_scenarios_are_bundled():
    """The five scenarios of the issue ship in vsc/scenarios."""
    assert {"fig2", "fig2_sampled", "fig2_baseline", "panda", "antagonistic"} <= set(BUNDLED)


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_scenario_builds(built, name):
    """Each bundled scenario builds a plant, the named controller, x0 = x_d(0) and options."""
    scenario, plant, controller, x0, options = built[name]
    n = plant.n
    assert scenario.name == name
    assert scenario.description
    assert isinstance(controller, CONTROLLERS[scenario.controller])
    assert x0.shape == (6 * n,)
    plant.check_state(x0, 0.0)
    assert options["duration"] > 0
    q_des, k_des = controller.desired(0.0)
    perturbation = np.asarray(scenario.initial.get("perturbation", 0.0))
    np.testing.assert_allclose(x0[:n], q_des + perturbation, atol=1e-12)
    sigma0 = plant.stiffness.joint_stiffness(x0[:n], x0[2 * n:3 * n], x0[4 * n:5 * n])
    # a mixed arm's constant-stiffness joints have no σ_d (NaN): their σ is their k
    tracked = plant.stiffness.stiffness_inputs(n)
    assert np.array_equal(np.isnan(k_des), ~tracked)
    np.testing.assert_allclose(sigma0[tracked], k_des[tracked], rtol=1e-9)


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_references_are_smooth_and_inside_the_limits(built, name):
    """q_d is C^4, σ_d is C^2 (Sec. III), q_d stays in the joint limits, σ_d in the range."""
    scenario, plant, controller, _, options = built[name]
    assert controller.q_ref.smoothness >= 4
    assert controller.k_ref.smoothness >= 2
    low, high = plant.stiffness_bounds()
    for t in np.linspace(0.0, options["duration"], 241):
        q = controller.q_ref.evaluate(t, 0)[0]
        k = controller.k_ref.evaluate(t, 0)[0]
        assert np.all(q >= plant.arm.lower) and np.all(q <= plant.arm.upper), t
        assert np.all(k >= low) and np.all(k <= high), (t, k)


def test_fig2_is_the_papers_setting(built):
    """fig2: Table I arm, k = τ_k, dynamic FL with the Sec. V gains, 12 s, continuous."""
    scenario, plant, controller, _, options = built["fig2"]
    assert plant.arm.name == "two_link_planar"
    assert plant.stiffness.kind == "direct"
    assert type(controller).__name__ == "DynamicFeedbackLinearization"
    np.testing.assert_allclose(controller.gains.position, paper_gains(2).position)
    np.testing.assert_allclose(controller.gains.stiffness, paper_gains(2).stiffness)
    assert options["duration"] == 12.0
    assert options.get("mode", "continuous") == "continuous"
    np.testing.assert_allclose(plant.params.motor_inertia, 6.6e-5)
    sampled = built["fig2_sampled"][4]
    assert sampled["mode"] == "sampled" and sampled["control_period"] == 1e-3
    baseline = built["fig2_baseline"][2]
    assert type(baseline).__name__ == "MotorPDController"
    assert built["fig2_baseline"][0].q_reference == scenario.q_reference


def test_short_fig2_run_tracks_the_references():
    """0.1 s of fig2 from x_d(0): errors at the integrator's level, scenario in meta."""
    scenario = load_scenario("fig2").with_simulation(duration=0.1)
    results = run_scenario(scenario)
    errors = results.max_error()
    assert errors["q"] < 1e-9
    assert errors["k"] < 1e-7
    assert results.meta["scenario"]["name"] == "fig2"
    assert results.meta["scenario"]["data"]["simulation"]["duration"] == 0.1
    assert results.t[-1] == pytest.approx(0.1)


# --------------------------------------------------------------------------- errors


@pytest.mark.parametrize(("old", "new", "key", "suggestion"), [
    ('description = "a small', 'descripton = "a small', "descripton", "description"),
    ('source = "two_link_planar"', 'sorce = "two_link_planar"', "robot.sorce", "source"),
    ("duration = 0.05", "duraton = 0.05", "simulation.duraton", "duration"),
    ('model = "direct"', 'modle = "direct"', "stiffness.modle", "model"),
    ('type = "dynamic_fl"', 'typ = "dynamic_fl"', "controller.typ", "type"),
    ("sample_period = 5e-3", "sample_periode = 5e-3", "simulation.sample_periode",
     "sample_period"),
    ("frequency = 0.5", "frequncy = 0.5", "references.q.frequncy", "frequency"),
])
def test_typo_suggests_the_nearest_key(tmp_path, old, new, key, suggestion):
    """An unknown key is a ScenarioError naming it, its line and the nearest valid key."""
    text = MINIMAL.replace(old, new)
    assert text != MINIMAL
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError, match=f"did you mean '{suggestion}'") as info:
        load_scenario(path)
    err = info.value
    assert err.key == key
    assert err.path == str(path)
    assert err.line == line_of(text, new.split(" =")[0].strip())
    assert f"{path}:{err.line}" in str(err)


@pytest.mark.parametrize(("section", "typo", "suggestion"), [
    ('[stiffness]\nmodel = "antagonistic"\ntransmision = "cubic"\n', "transmision",
     "transmission"),
    ('[stiffness]\nmodel = "preload"\ninertai = 1e-6\n', "inertai", "inertia"),
    ('[stiffness]\nmodel = "antagonistic"\ntransmission = "quadratic"\na11 = 190.0\n', "a11",
     "a1"),
    ('[initial]\nperturbaton = 0.01\n', "perturbaton", "perturbation"),
])
def test_typo_in_model_specific_keys(tmp_path, section, typo, suggestion):
    """Keys that depend on the stiffness model (and [initial]) are checked the same way."""
    header = section.splitlines()[0]
    if header in MINIMAL:
        start = MINIMAL.index(header)
        end = MINIMAL.index("\n[", start + 1)
        text = MINIMAL[:start] + section + MINIMAL[end:]
    else:
        text = MINIMAL + "\n" + section
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError, match=f"unknown key '{typo}': did you mean "
                       f"'{suggestion}'"):
        load_scenario(path)


def test_motor_pd_options_are_checked_against_its_signature(tmp_path):
    """motor_pd takes its own keyword arguments; a misspelt one suggests the right one."""
    text = MINIMAL.replace('type = "dynamic_fl"',
                           'type = "motor_pd"\nmotor_bandwith = 200.0')
    with pytest.raises(ScenarioError, match="did you mean 'motor_bandwidth'"):
        load_scenario(write(tmp_path, text))
    text = MINIMAL.replace('type = "dynamic_fl"', 'type = "motor_pd"\ngains = "paper"')
    with pytest.raises(ScenarioError, match="has no outer-loop gains"):
        load_scenario(write(tmp_path, text))
    text = MINIMAL.replace('type = "dynamic_fl"', 'type = "motor_pd"\nmotor_bandwidth = 200.0')
    _, controller, _, _ = load_scenario(write(tmp_path, text)).build()
    cB = controller.plant.params.motor_inertia
    np.testing.assert_allclose(controller.kp, cB * 200.0**2)


@pytest.mark.parametrize(("old", "new", "key", "match"), [
    ("duration = 0.05", 'duration = "long"', "simulation.duration", "must be a number"),
    ("duration = 0.05", "duration = -1.0", "simulation.duration", "must be > 0"),
    ("duration = 0.05", "duration = 0.05\nmode = \"sampeld\"", "simulation.mode",
     "did you mean 'sampled'"),
    ("duration = 0.05", "duration = 0.05\nintegrator = \"rk5\"", "simulation.integrator",
     "must be one of"),
    ('model = "direct"', 'model = "linear"', "stiffness.model", "must be one of"),
    ('type = "dynamic_fl"', 'type = "dynamic-fl"', "controller.type",
     "did you mean 'dynamic_fl'"),
    ('type = "dynamic_fl"', 'type = "dynamic_fl"\ngains = "lqr"', "controller.gains",
     "is not valid"),
    ('type = "dynamic_fl"', 'type = "dynamic_fl"\ngains = { method = "care", w_q = -1.0 }',
     "controller.gains.w_q", "must be > 0"),
    ('type = "dynamic_fl"',
     'type = "dynamic_fl"\ngains = { method = "poles", position = [-1, -2], stiffness = [-1, -2] }',
     "controller.gains.position", "4 poles"),
    ('source = "two_link_planar"', 'source = "two_link_planar"\nlock = "joint1"', "robot.lock",
     "list of joint names"),
    ('source = "two_link_planar"', "source = 3", "robot.source", "must be a string"),
    ('k = { type = "constant", value = 60.0 }', 'k = { type = "constnt", value = 60.0 }',
     "references.k.type", "did you mean 'constant'"),
    ('k = { type = "constant", value = 60.0 }', "k = 60.0", "references.k",
     "must be a reference table"),
])
def test_wrong_types_and_values_name_the_file_and_key(tmp_path, old, new, key, match):
    """A value of the wrong type or out of range is a ScenarioError with file and key."""
    text = MINIMAL.replace(old, new)
    assert text != MINIMAL
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError, match=match) as info:
        load_scenario(path)
    assert info.value.key == key
    assert str(path) in str(info.value)


def test_initial_from_reference_must_be_a_boolean(tmp_path):
    """from_reference = 1 is refused (TOML has true/false)."""
    path = write(tmp_path, MINIMAL + "\n[initial]\nfrom_reference = 1\n")
    with pytest.raises(ScenarioError, match="must be true or false") as info:
        load_scenario(path)
    assert info.value.key == "initial.from_reference"
    assert info.value.line == MINIMAL.count("\n") + 3


def test_toml_syntax_error_reports_the_line(tmp_path):
    """Broken TOML is a ScenarioError with the file and the parser's line number."""
    text = MINIMAL.replace("duration = 0.05", "duration = = 0.05")
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError, match="invalid TOML") as info:
        load_scenario(path)
    assert info.value.line == line_of(text, "duration = =")
    assert str(info.value).startswith(f"{path}:{info.value.line}")


def test_missing_required_keys(tmp_path):
    """Missing robot source, references.q, references.k or duration are named."""
    cases = [
        (MINIMAL.replace('source = "two_link_planar"\n', ""), "missing key 'source'"),
        (MINIMAL.replace('q = { type = "sine", amplitude = 0.2, frequency = 0.5, n = 2 }\n', ""),
         "missing key 'q'"),
        (MINIMAL.replace('k = { type = "constant", value = 60.0 }\n', ""), "missing key 'k'"),
        (MINIMAL.replace("duration = 0.05\n", ""), "missing key 'duration'"),
    ]
    for text, match in cases:
        with pytest.raises(ScenarioError, match=match):
            load_scenario(write(tmp_path, text))


def test_constant_stiffness_takes_no_stiffness_reference(tmp_path):
    """With model = "constant" a references.k is an error; without it the run builds."""
    text = MINIMAL.replace('model = "direct"', 'model = "constant"\nk = 80.0')
    text = text.replace('type = "dynamic_fl"', 'type = "static_fl"')
    with pytest.raises(ScenarioError, match="constant-stiffness model has no stiffness"):
        load_scenario(write(tmp_path, text))
    text = text.replace('k = { type = "constant", value = 60.0 }\n', "")
    plant, controller, x0, _ = load_scenario(write(tmp_path, text)).build()
    np.testing.assert_allclose(plant.stiffness.k, 80.0)
    np.testing.assert_allclose(x0[8:10], 80.0)


def test_unknown_robot_lists_the_known_ones(tmp_path):
    """An unknown robot fails at build with the known robots listed, the cause chained."""
    path = write(tmp_path, MINIMAL.replace('"two_link_planar"', '"two_link_plana"'))
    scenario = load_scenario(path)
    with pytest.raises(ScenarioError, match="known robots are .*'two_link_planar'.*'panda'"
                       ) as info:
        scenario.build()
    assert info.value.key == "robot.source"
    assert info.value.line == line_of(MINIMAL, "source =")
    assert isinstance(info.value.__cause__, RobotNotFoundError)


def test_robot_without_vsa_file_asks_for_one(tmp_path):
    """An arm with no VSA file of its own needs [robot] vsa; an inline table works."""
    text = MINIMAL.replace('"two_link_planar"', '"double_pendulum"')
    with pytest.raises(ScenarioError, match="give \\[robot\\] vsa") as info:
        load_scenario(write(tmp_path, text)).build()
    assert info.value.key == "robot.vsa"
    text = text.replace('source = "double_pendulum"', textwrap.dedent("""\
        source = "double_pendulum"
        vsa = { motor_inertia = 1e-3, motor_damping = 0.01, link_damping = 0.001, \
stiffness_min = 20.0, stiffness_max = 200.0 }"""))
    plant, _, _, _ = load_scenario(write(tmp_path, text)).build()
    assert plant.arm.name == "double_pendulum"
    np.testing.assert_allclose(plant.params.motor_inertia, [1e-3, 1e-3])


def test_missing_file_and_unknown_bundled_name():
    """A missing path and an unknown bundled name are ScenarioErrors listing the bundled."""
    with pytest.raises(ScenarioError, match="no such file"):
        load_scenario("does/not/exist.toml")
    with pytest.raises(ScenarioError, match="did you mean 'fig2'.*bundled scenarios are"):
        load_scenario("fig3")


# --------------------------------------------------------------------------- building


def test_relative_urdf_and_vsa_paths_are_relative_to_the_file(tmp_path):
    """robot.source and robot.vsa paths are read relative to the scenario file."""
    folder = tmp_path / "robots"
    folder.mkdir()
    shutil.copy(REPO / "robots" / "two_link_planar.urdf", folder / "arm.urdf")
    shutil.copy(REPO / "robots" / "two_link_planar.vsa.toml", folder / "arm.vsa.toml")
    text = MINIMAL.replace('source = "two_link_planar"',
                           'source = "robots/arm.urdf"\nvsa = "robots/arm.vsa.toml"')
    sub = tmp_path / "elsewhere"
    sub.mkdir()
    scenario = load_scenario(write(tmp_path, text))
    assert scenario.robot == str((folder / "arm.urdf").resolve())
    plant, _, _, _ = scenario.build()
    assert plant.arm.urdf_path.resolve() == (folder / "arm.urdf").resolve()
    np.testing.assert_allclose(plant.params.motor_inertia, 6.6e-5)


@pytest.mark.parametrize(("gains", "expected"), [
    ('"paper"', lambda: paper_gains(2)),
    ('{ method = "care", w_q = 1e6, w_k = 1e4, w_tau = 1.0, convention = "standard" }',
     lambda: care_gains(2, 1e6, 1e4, 1.0, convention="standard")),
    ('{ method = "poles", position = [-3, -3, "-3+1j", "-3-1j"], stiffness = [-5, -6] }',
     lambda: pole_placement_gains(2, [-3, -3, -3 + 1j, -3 - 1j], [-5, -6])),
])
def test_gains_tables(tmp_path, gains, expected):
    """Each gains form gives the controller exactly the gains of the matching function."""
    text = MINIMAL.replace('type = "dynamic_fl"', f'type = "dynamic_fl"\ngains = {gains}')
    _, controller, _, _ = load_scenario(write(tmp_path, text)).build()
    want = expected()
    np.testing.assert_allclose(controller.gains.position, want.position, rtol=1e-12)
    np.testing.assert_allclose(controller.gains.stiffness, want.stiffness, rtol=1e-12)


def test_pole_placement_gains_put_the_error_poles_where_asked(tmp_path):
    """The closed-loop error polynomial (33) of the built gains has the requested roots."""
    text = MINIMAL.replace('type = "dynamic_fl"', 'type = "dynamic_fl"\ngains = { method = '
                           '"poles", position = [-2, -4, "-3+2j", "-3-2j"], stiffness = [-7, -9] }')
    _, controller, _, _ = load_scenario(write(tmp_path, text)).build()
    for row in controller.gains.position:
        roots = np.roots(np.concatenate(([1.0], row[::-1])))
        np.testing.assert_allclose(np.sort_complex(roots),
                                   np.sort_complex([-4, -3 - 2j, -3 + 2j, -2]), atol=1e-8)
    for row in controller.gains.stiffness:
        np.testing.assert_allclose(np.sort(np.roots([1.0, row[1], row[0]]).real), [-9, -7])


def test_one_table_is_repeated_for_every_joint_and_lists_are_stacked(tmp_path):
    """A one-component table covers all joints; a list of tables gives one per joint."""
    text = MINIMAL.replace('k = { type = "constant", value = 60.0 }',
                           'k = [{ type = "constant", value = 40.0 }, '
                           '{ type = "sine", offset = 70.0, amplitude = 10.0, frequency = 1.0 }]')
    _, controller, _, _ = load_scenario(write(tmp_path, text)).build()
    for t in (0.0, 0.13, 0.4):
        k = controller.k_ref.evaluate(t, 2)
        np.testing.assert_allclose(k[:, 0], [40.0, 0.0, 0.0])
        w = 2 * np.pi
        np.testing.assert_allclose(k[:, 1], [70 + 10 * np.sin(w * t), 10 * w * np.cos(w * t),
                                             -10 * w * w * np.sin(w * t)], rtol=1e-12, atol=1e-9)
    _, controller, _, _ = load_scenario(write(tmp_path, MINIMAL)).build()
    np.testing.assert_allclose(controller.k_ref.evaluate(0.3, 0)[0], [60.0, 60.0])
    text = MINIMAL.replace('k = { type = "constant", value = 60.0 }',
                           'k = [{ type = "constant", value = 40.0 }]')
    scenario = load_scenario(write(tmp_path, text))
    with pytest.raises(ScenarioError, match="1 components .* has 2 joints"):
        scenario.build()


def test_equilibrium_start_and_perturbation(tmp_path):
    """from_reference = false starts at rest where the spring holds gravity: K(θ − q) = g(q)."""
    text = MINIMAL + "\n[initial]\nfrom_reference = false\nq = [0.3, -0.5]\nk = [50.0, 70.0]\n" \
        "perturbation = [0.01, 0.02]\n"
    scenario = load_scenario(write(tmp_path, text))
    plant, _, x0, _ = scenario.build()
    q, theta, k = np.array([0.3, -0.5]), x0[4:6], x0[8:10]
    np.testing.assert_allclose(x0[:2], q + [0.01, 0.02])
    np.testing.assert_allclose(k, [50.0, 70.0])
    g = pin.computeGeneralizedGravity(plant.arm.model, plant.arm.model.createData(), q)
    np.testing.assert_allclose(k * (theta - q), g, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(x0[[2, 3, 6, 7, 10, 11]], 0.0)


def test_perturbation_shifts_x0_from_the_reference(tmp_path):
    """With from_reference the perturbation is added to q_d(0) only."""
    base = load_scenario(write(tmp_path, MINIMAL)).build()[2]
    text = MINIMAL + "\n[initial]\nperturbation = 0.02\n"
    x0 = load_scenario(write(tmp_path, text)).build()[2]
    np.testing.assert_allclose(x0[:2] - base[:2], 0.02, rtol=1e-12)
    np.testing.assert_array_equal(x0[2:], base[2:])


def test_stiffness_range_override_reaches_the_plant(tmp_path):
    """[stiffness] stiffness_min/max narrow the plant's valid range."""
    text = MINIMAL.replace('model = "direct"',
                           'model = "direct"\nstiffness_min = 30.0\nstiffness_max = 90.0')
    plant, _, _, _ = load_scenario(write(tmp_path, text)).build()
    low, high = plant.stiffness_bounds()
    np.testing.assert_allclose(low, 30.0)
    np.testing.assert_allclose(high, 90.0)


def test_antagonistic_transmission_constants_are_passed(tmp_path):
    """Transmission constants in [stiffness] reach the antagonistic model."""
    text = MINIMAL.replace('model = "direct"', 'model = "antagonistic"\n'
                           'transmission = "exponential"\na = 2.0\nc = 4.0')
    text = text.replace('type = "dynamic_fl"', 'type = "static_fl"')
    plant, _, _, _ = load_scenario(write(tmp_path, text)).build()
    params = plant.stiffness.parameters()["transmission"]
    assert params["name"] == "exponential"
    assert params["a"] == 2.0 and params["c"] == 4.0


def test_controller_that_cannot_linearize_the_model(tmp_path):
    """dynamic_fl on an antagonistic arm fails at build with the controller to use."""
    text = MINIMAL.replace('model = "direct"', 'model = "antagonistic"')
    with pytest.raises(ScenarioError, match="StaticFeedbackLinearization") as info:
        load_scenario(write(tmp_path, text)).build()
    assert info.value.key == "controller"


def test_from_dict_and_with_simulation():
    """Scenario.from_dict accepts a plain table; with_simulation re-checks the values."""
    import tomllib

    data = tomllib.loads(MINIMAL)
    scenario = Scenario.from_dict(data)
    assert scenario.name == "mini" and scenario.path is None
    assert scenario.with_simulation(duration=1.5).simulation["duration"] == 1.5
    with pytest.raises(ScenarioError, match="must be > 0"):
        scenario.with_simulation(duration=0.0)
    with pytest.raises(ScenarioError, match="did you mean 'duration'"):
        scenario.with_simulation(duraton=1.0)


def test_error_in_the_second_array_table_reports_its_own_line(tmp_path):
    """A bad value in the second [[references.q]] block points at that block's line."""
    text = MINIMAL.replace('q = { type = "sine", amplitude = 0.2, frequency = 0.5, n = 2 }\n', "")
    text += textwrap.dedent("""
        [[references.q]]
        type = "filtered_steps"
        initial = 0.0
        bandwidth = 10.0
        order = 5

        [[references.q]]
        type = "filtered_steps"
        initial = 0.0
        bandwidth = 10.0
        order = 0
        """)
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError, match="order") as info:
        load_scenario(path)
    assert info.value.key == "references.q[1].order"
    assert info.value.line == line_of(text, "order = 0")


# --------------------------------------------------------------------------------------
# Strings and booleans where numbers belong (issue 8, section 4).
# --------------------------------------------------------------------------------------


def _every_section_table() -> dict:
    """fig2 with an inline VSA table, pole gains, the sampled mode and an [initial] state."""
    import tomllib

    from vsc.arm import load_vsa_file
    from vsc.scenario import bundled_scenario_path

    data = tomllib.loads(bundled_scenario_path("fig2").read_text())
    data["robot"]["vsa"] = load_vsa_file("two_link_planar")
    data["controller"]["gains"] = {"method": "poles", "position": [-3, -3, -3, -3],
                                   "stiffness": [-5, -5]}
    data["simulation"].update(mode="sampled", control_period=1e-3, dt=1e-3, rtol=1e-8,
                              atol=1e-8)
    data["initial"] = {"from_reference": False, "q": [0.1, -0.2], "k": [50.0, 60.0],
                       "perturbation": [0.01, 0.0]}
    return data


def _numeric_leaves(obj, path=()):
    if isinstance(obj, dict):
        items = obj.items()
    elif isinstance(obj, list):
        items = enumerate(obj)
    else:
        if isinstance(obj, (int, float)) and not isinstance(obj, bool):
            yield path
        return
    for key, value in items:
        yield from _numeric_leaves(value, (*path, key))


_TABLE = _every_section_table()
_LEAVES = list(_numeric_leaves(_TABLE))


@pytest.mark.parametrize("bad", ["1.0", True, None], ids=["string", "bool", "none"])
@pytest.mark.parametrize("leaf", _LEAVES, ids=[".".join(map(str, p)) for p in _LEAVES])
def test_every_numeric_key_refuses_non_numbers(leaf, bad):
    """A string, boolean or None in place of any number is a ScenarioError with its key.

    Covers every numeric key of a table using every section: gains, poles, references'
    parameters, simulation settings, [initial] and the inline VSA table.
    """
    import copy

    data = copy.deepcopy(_TABLE)
    parent = data
    for key in leaf[:-1]:
        parent = parent[key]
    parent[leaf[-1]] = bad
    with pytest.raises(ScenarioError) as err:
        Scenario.from_dict(data, "every.toml").build()
    assert err.value.key, str(err.value)
    assert err.value.key.split(".")[0].split("[")[0] == leaf[0], str(err.value)


def test_the_every_section_table_runs():
    """The unmutated table of the test above builds and runs (so each refusal is real)."""
    from vsc.simulation import simulate

    plant, controller, x0, options = Scenario.from_dict(_TABLE, "every.toml").build()
    results = simulate(plant, controller, x0=x0, **{**options, "duration": 0.004},
                       backend="python")
    assert np.all(np.isfinite(results.q))


RANGE = """\
name = "range"
description = "a stiffness reference below the range of the third joint"

[robot]
source = "panda"

[robot.vsa]
motor_inertia = 0.5
motor_damping = 0.0
link_damping = 0.0
stiffness_min = 10.0
stiffness_max = 3000.0

[stiffness]
model = "direct"

[controller]
type = "dynamic_fl"

[[references.q]]
type = "filtered_steps"
initial = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
steps = []
bandwidth = 10.0

[[references.k]]
type = "constant"
value = [100.0, 100.0]

[[references.k]]
type = "constant"
value = [5.0, 100.0, 100.0, 100.0, 100.0]

[simulation]
duration = 0.01
"""


def test_stiffness_reference_out_of_range_names_its_table_and_the_joint(tmp_path):
    """σ_d(0) below the range on the third joint is reported where σ_d is written.

    The error is at that joint's own [[references.k]] table and line (not [initial]) and
    names the joint as the plots do: 1-based number and name.
    """
    path = write(tmp_path, RANGE)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path).build()
    error = info.value
    assert error.key == "references.k[1]"
    second = [i for i, line in enumerate(RANGE.splitlines(), 1) if line == "[[references.k]]"][1]
    assert error.line == second
    assert str(error).startswith(f"{path}:{second} [references.k[1]]: joint 3 (panda_joint3)")
    assert "stiffness reference 5 N m/rad" in str(error) and "[10, 3000]" in str(error)
    assert isinstance(error.__cause__, StiffnessRangeError) and error.__cause__.joint == 2


def test_stiffness_reference_leaving_the_range_later_keeps_its_error_and_says_where(tmp_path):
    """σ_d inside the range at t = 0 but below it later: the error says where σ_d is.

    simulate's check before the run raises StiffnessRangeError (time kept), and its note
    names the reference's table and line and the joint as the plots do.
    """
    text = MINIMAL.replace('k = { type = "constant", value = 60.0 }\n', "").replace(
        "[simulation]", textwrap.dedent("""\
            [[references.k]]
            type = "constant"
            value = 60.0

            [[references.k]]
            type = "sine"
            offset = 20.0
            amplitude = 15.0
            frequency = 10.0

            [simulation]"""))
    text = text.replace("duration = 0.05", "duration = 0.1")
    path = write(tmp_path, text)
    with pytest.raises(StiffnessRangeError) as info:
        run_scenario(load_scenario(path))
    error = info.value
    crossing = (math.pi + math.asin((20.0 - 13.2) / 15.0)) / (2 * math.pi * 10.0)  # [s]
    assert error.what == "stiffness reference" and crossing <= error.time < crossing + 5e-3
    assert error.value == pytest.approx(20.0 + 15.0 * math.sin(2 * math.pi * 10.0 * error.time))
    assert error.value < 13.2 and error.joint == "joint2"
    line = [i for i, s in enumerate(text.splitlines(), 1) if s == "[[references.k]]"][1]
    assert error.__notes__ == [f"(joint 2: the stiffness reference [references.k[1]] at "
                               f"{path}:{line})"]
