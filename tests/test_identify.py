"""vsc identify: regressors against Pinocchio, recovery of a perturbed plant, refusals, CLI."""

from __future__ import annotations

import copy
import math
import warnings

import numpy as np
import pinocchio as pin
import pytest
from shared import get_arm

import vsc
from vsc.__main__ import main
from vsc.exceptions import (
    ExcitationWarning,
    IdentificationError,
    OutputExistsError,
    ParameterError,
)
from vsc.identification import (
    inertial_parameters,
    momentum_regressors,
    torque_regressor,
)
from vsc.identification.quadrature import hermite_coefficients, hermite_increments
from vsc.model import VsaParameters
from vsc.scenario import Scenario, load_scenario, run_scenario
from vsc.simulation import Results

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

#: The plant of the recovery tests: links heavier (×1.1 and ×1.05), motors 10 % lighter,
#: motor damping 20 % more, link damping 20 % less than the nominal model.
PLANT = {"link_mass": [1.1, 1.05], "motor_inertia": 0.9, "motor_damping": 1.2,
         "link_damping": 0.8}


def _true_values(results: Results) -> dict[str, np.ndarray]:
    plant = results.meta["plant"]
    return {"link_mass": np.asarray(plant["perturbation"]["link_mass"]),
            **{k: np.asarray(plant["params"][k]) for k in
               ("link_damping", "motor_inertia", "motor_damping")}}


def _fig2_digital(duration: float, plant: dict | None = None, sensing: dict | None = None,
                  **simulation) -> Scenario:
    base = load_scenario("fig2_digital_per_joint")
    data = copy.deepcopy(base.data)
    data["simulation"].update(duration=duration, **simulation)
    if plant:
        data["plant"] = plant
    if sensing:
        data["sensing"] = sensing
    return Scenario.from_dict(data, path=base.path)


@pytest.fixture(scope="module")
def exact_run() -> Results:
    """2 s of fig2_digital_per_joint on the perturbed plant, RK4 at 62.5 µs (16 per sample)."""
    return run_scenario(_fig2_digital(2.0, PLANT, dt=6.25e-5))


@pytest.fixture(scope="module")
def encoder_run() -> Results:
    """The same with 2^16-count encoders in the loop (the bundled RK4 step)."""
    return run_scenario(_fig2_digital(2.0, PLANT, {"encoder_counts": 65536}))


@pytest.mark.parametrize("name", ["two_link_planar", "panda"])
def test_regressors_match_pinocchio(name):
    """Y π = rnea, Y_p π = M q̇, Y_T π = Cᵀ q̇, Y_g π = g on random states (1e-12 relative)."""
    model = get_arm(name).model
    data = model.createData()
    pi = inertial_parameters(model)
    rng = np.random.default_rng(7)
    n = model.nv
    for _ in range(5):
        q = rng.uniform(-2.5, 2.5, n)
        v = rng.normal(size=n) * 2.0
        a = rng.normal(size=n) * 5.0
        tau = pin.rnea(model, data, q, v, a)
        scale = max(1.0, np.abs(tau).max())
        assert np.abs(torque_regressor(model, data, q, v, a) @ pi - tau).max() < 1e-12 * scale
        y_p, y_t, y_g = momentum_regressors(model, data, q, v)
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        coriolis = pin.computeCoriolisMatrix(model, data, q, v)
        gravity = pin.computeGeneralizedGravity(model, data, q)
        assert np.abs(y_p @ pi - mass @ v).max() < 1e-12 * scale
        assert np.abs(y_t @ pi - coriolis.T @ v).max() < 1e-12 * scale
        assert np.abs(y_g @ pi - gravity).max() < 1e-12 * scale
        # the momentum form is the same law: d/dt(M q̇) − Cᵀq̇ + g = M q̈ + C q̇ + g
        eps = 1e-6
        later = momentum_regressors(model, data, q + eps * v, v + eps * a)[0] @ pi
        earlier = momentum_regressors(model, data, q - eps * v, v - eps * a)[0] @ pi
        rate = (later - earlier) / (2 * eps)
        assert np.abs(rate - coriolis.T @ v + gravity - tau).max() < 1e-6 * scale


@pytest.mark.parametrize("m", [1, 2, 3, 4])
def test_hermite_rule_is_exact_to_its_degree(m):
    assert hermite_coefficients(2) == (0.5, 1.0 / 12.0)
    h = 0.3
    rng = np.random.default_rng(m)
    for degree in (2 * m - 1, 2 * m):
        coeffs = rng.normal(size=degree + 1)
        poly = np.polynomial.Polynomial(coeffs)
        start = [np.array([poly.deriv(k)(0.0)]) if k else np.array([poly(0.0)])
                 for k in range(m)]
        end = [np.array([poly.deriv(k)(h)]) if k else np.array([poly(h)]) for k in range(m)]
        exact = poly.integ()(h) - poly.integ()(0.0)
        error = abs(hermite_increments(h, start, end)[0] - exact)
        if degree == 2 * m - 1:
            assert error < 1e-14
        else:
            assert error > 1e-10


def test_recovers_a_perturbed_plant_from_exact_states(exact_run):
    """Link-mass factors and motor inertia to 1e-6, from states logged at 1 kHz."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", ExcitationWarning)
        result = vsc.identify(exact_run)
    true = _true_values(exact_run)
    assert result.signals == "state" and result.hermite_degree == 7
    for group, bound in (("link_mass", 1e-6), ("motor_inertia", 1e-6),
                         ("motor_damping", 1e-6), ("link_damping", 1e-4)):
        estimates = np.array([p.value for p in result.group(group)])
        assert np.all(np.abs(estimates / true[group] - 1.0) < bound), (group, estimates)
    factors = result.factors()
    assert np.allclose(factors["link_mass"], PLANT["link_mass"], rtol=1e-6)
    assert np.allclose(factors["motor_inertia"], 0.9, rtol=1e-6)
    assert math.isfinite(result.condition_number) and result.condition_number < 1e3
    assert all(p.std_error > 0 for p in result.parameters)
    # the rule's degree is what makes the motor inertia exact at 1 ms samples
    trapezoid = vsc.identify(exact_run, hermite_order=1)
    worst = max(abs(p.value / true["motor_inertia"][p.joint] - 1.0)
                for p in trapezoid.group("motor_inertia"))
    assert worst > 1e-4
    # the same run read as a nominal plant's: the factors are relative to the model given
    heavier = vsc.identify(exact_run, parameters=["link_mass"], plant=_perturbed_nominal())
    assert np.allclose(heavier.factors()["link_mass"], np.array(PLANT["link_mass"]) / 1.1,
                       rtol=1e-5)


def _perturbed_nominal():
    from vsc.model import perturbed_plant

    return perturbed_plant(load_scenario("fig2_digital_per_joint").build_plant(), link_mass=1.1,
                           motor_inertia=0.9, motor_damping=1.2, link_damping=0.8)


def test_recovers_seven_different_link_factors_on_the_panda():
    """Every Panda link scaled by its own factor: each recovered from 0.5 s of motion."""
    base = load_scenario("panda_digital_per_joint")
    data = copy.deepcopy(base.data)
    data["simulation"].update(duration=0.5, dt=6.25e-5)
    factors = [1.1, 0.9, 1.05, 0.95, 1.1, 0.9, 1.2]
    data["plant"] = {"link_mass": factors, "motor_inertia": 0.9}
    run = run_scenario(Scenario.from_dict(data, path=base.path))
    result = vsc.identify(run, parameters="link_mass,motor_inertia,motor_damping,link_damping")
    true = _true_values(run)
    assert len(result.group("link_mass")) == 7
    for p in result.parameters:  # link damping, the smallest torque, less well
        bound = 1e-3 if p.group == "link_damping" else 1e-4
        assert abs(p.value / true[p.group][p.joint] - 1.0) < bound, p


def test_recovers_a_continuous_mode_run_logged_finely():
    """Motor PD in continuous mode (τ a smooth function, not held), logged at 125 µs."""
    base = load_scenario("fig2_baseline")
    data = copy.deepcopy(base.data)
    data["simulation"].update(duration=1.0, mode="continuous", dt=1.25e-4,
                              sample_period=1.25e-4)
    data["plant"] = PLANT
    run = run_scenario(Scenario.from_dict(data, path=base.path))
    result = vsc.identify(run)
    true = _true_values(run)
    for p in result.group("link_mass") + result.group("motor_inertia"):
        assert abs(p.value / true[p.group][p.joint] - 1.0) < 1e-3, p


def test_recovers_a_payload_at_the_tip():
    """0.5 kg at (0.3, 0, 0) of the last joint's frame (issue 17's payload row), with the links."""
    run = run_scenario(_fig2_digital(2.0, {"payload": 0.5, "payload_position": [0.3, 0.0, 0.0]},
                                     dt=6.25e-5))
    groups = "link_mass,payload,motor_inertia,motor_damping,link_damping"
    result = vsc.identify(run, parameters=groups, payload_position=[0.3, 0.0, 0.0])
    payload = result["payload[joint2]"]
    assert payload.value == pytest.approx(0.5, rel=1e-5)
    assert np.allclose(result.factors()["link_mass"], 1.0, atol=1e-5)
    table = tomllib.loads(result.plant_toml())["plant"]
    assert table["payload"] == pytest.approx(0.5, rel=1e-5)
    assert table["payload_position"] == [0.3, 0.0, 0.0]
    load_scenario("fig2_digital_per_joint").with_plant(**table)  # a valid [plant] table
    with pytest.raises(ParameterError, match="payload_position"):
        vsc.identify(run, parameters="payload", payload_position=[0.3, 0.0])


def test_encoder_run_identifies_link_masses_to_one_percent(encoder_run):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = vsc.identify(encoder_run)
    assert result.signals == "encoders"
    assert result.quantum == pytest.approx(2 * math.pi / 65536)
    true = _true_values(encoder_run)
    for p in result.group("link_mass"):
        assert abs(p.value / true[p.group][p.joint] - 1.0) < 0.01, p
    # what the motion determines poorly is flagged, and its error is within its error bars
    flagged = {name for w in caught if issubclass(w.category, ExcitationWarning)
               for name in w.message.parameters}
    for p in result.parameters:
        error = abs(p.value - true[p.group][p.joint])
        assert error < 5.0 * p.std_error or error < 1e-3 * abs(p.nominal), p
        if p.std_error > 0.1 * abs(p.value):
            assert p.name in flagged
    # the run's logged (true) states are still exact: read as such, they give B to 1e-4
    exact = vsc.identify(encoder_run, signals="state")
    for p in exact.group("motor_inertia"):
        assert abs(p.value / true["motor_inertia"][p.joint] - 1.0) < 1e-4, p


def test_a_run_without_motion_warns_that_parameters_are_not_excited():
    data = copy.deepcopy(load_scenario("fig2_digital_per_joint").data)
    data["references"] = {"q": {"type": "constant", "value": [0.3, -0.2]},
                          "k": {"type": "constant", "value": [60.0, 60.0]}}
    data["simulation"]["duration"] = 0.5
    base = load_scenario("fig2_digital_per_joint")
    still = run_scenario(Scenario.from_dict(data, path=base.path))
    with pytest.warns(ExcitationWarning) as caught:
        result = vsc.identify(still)
    names = {n for w in caught for n in w.message.parameters}
    for joint in ("joint1", "joint2"):
        assert f"motor_inertia[{joint}]" in names
        assert not result[f"motor_inertia[{joint}]"].excited
        assert math.isnan(result[f"motor_inertia[{joint}]"].value)
        assert result[f"motor_inertia[{joint}]"].factor == 1.0
    assert "not excited" in result.table()


def test_plant_table_and_vsa_file_are_usable(exact_run, tmp_path):
    result = vsc.identify(exact_run, source="run.npz")
    table = result.write_plant_table(tmp_path / "plant.toml")
    with pytest.raises(OutputExistsError):
        result.write_plant_table(table)
    factors = tomllib.loads(table.read_text())["plant"]
    assert factors["link_mass"] == pytest.approx(PLANT["link_mass"], rel=1e-6)
    scenario = load_scenario("fig2_digital_per_joint").with_plant(**factors)
    plant = scenario.build()[0]
    assert plant.perturbation["motor_inertia"] == pytest.approx([0.9, 0.9], rel=1e-6)
    vsa = result.write_vsa_file(tmp_path / "identified.vsa.toml")
    params = VsaParameters.from_file(vsa, 2)
    assert params.motor_inertia == pytest.approx(_true_values(exact_run)["motor_inertia"],
                                                 rel=1e-6)


def test_refusals(exact_run, tmp_path):
    with pytest.raises(ParameterError, match="parameters"):
        vsc.identify(exact_run, parameters=["link_masses"])
    with pytest.raises(ParameterError, match="signals"):
        vsc.identify(exact_run, signals="camera")
    with pytest.raises(IdentificationError, match="encoder count"):
        vsc.identify(exact_run, signals="encoders")
    bare = copy.copy(exact_run)
    bare.meta = {k: v for k, v in exact_run.meta.items() if k != "scenario"}
    with pytest.raises(IdentificationError, match="no scenario"):
        vsc.identify(bare)
    with pytest.raises(ParameterError, match="hermite_order"):
        vsc.identify(exact_run, hermite_order=5)
    with pytest.raises(IdentificationError, match="two windows"):
        vsc.identify(exact_run, window=5.0)
    coarse = run_scenario(_fig2_digital(0.1, sample_period=2e-3))
    with pytest.raises(IdentificationError, match="control period"):
        vsc.identify(coarse)


def test_cli_prints_the_table_and_writes_the_plant_table(exact_run, tmp_path, capsys):
    run = exact_run.save(tmp_path / "results.npz")
    assert main(["identify", str(run), "--vsa", str(tmp_path / "id.vsa.toml")]) == 0
    out = capsys.readouterr().out
    assert "link_mass[joint1]" in out and "condition number" in out
    assert (tmp_path / "results_plant.toml").is_file()
    # an earlier output is replaced only with --force; a file of the user's never
    assert main(["identify", str(run)]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["identify", str(run), "--force", "--parameters", "link_mass"]) == 0
    mine = tmp_path / "mine.toml"
    mine.write_text("x = 1\n")
    assert main(["identify", str(run), "--out", str(mine), "--force"]) == 2
    assert mine.read_text() == "x = 1\n"


@pytest.mark.parametrize("argv, match", [
    (["identify", "missing.npz"], "no such file"),
    (["identify", "{bad}"], "not a readable"),
    (["identify", "{run}", "--parameters", "mass"], "link_mass"),
    (["identify", "{bare}"], "no scenario"),
])
def test_cli_errors_are_one_line(exact_run, tmp_path, capsys, argv, match):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    run = exact_run.save(tmp_path / "run.npz")
    bare = copy.copy(exact_run)
    bare.meta = {k: v for k, v in exact_run.meta.items() if k != "scenario"}
    bare_path = bare.save(tmp_path / "bare.npz")
    argv = [a.format(bad=bad, run=run, bare=bare_path) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("vsc: error: ") and match in err[0]
