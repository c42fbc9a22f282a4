"""The bundled ``adaptive`` study: nominal vs adaptive coupled sampled data (issue 17)."""

from __future__ import annotations

import copy
import math

import numpy as np

from vsc.control.adaptation import ADAPT_PARAMETERS
from vsc.sweep import load_study
from vsc.sweep.runner import _tasks
from vsc.sweep.worker import execute_run


def test_adaptive_study_declaration():
    """18 valid runs; the arms differ only in ``adapt`` and its settings, link mass x payload."""
    study = load_study("adaptive")
    assert study.validate() == study.run_count == 18
    axes = {a.key: a for a in study.axes}
    assert set(axes) == {"controller", "plant.link_mass", "plant.payload"}
    arms = axes["controller"]
    assert [arms.label(i) for i in range(arms.size)] == ["nominal", "adaptive"]
    nominal, adaptive = (dict(v) for v in arms.values)
    adapt = adaptive.pop("adapt")
    assert {"payload", "link_inertia"} <= set(adapt) <= set(ADAPT_PARAMETERS)
    settings = [key for key in adaptive if key.startswith("adapt_")]
    for key in settings:
        adaptive.pop(key)
    assert not any(key.startswith("adapt") for key in nominal)
    assert nominal == adaptive and nominal["type"] == "sampled_data"
    masses, payloads = axes["plant.link_mass"].values, axes["plant.payload"].values
    assert min(masses) == 0.8 and max(masses) == 1.2 and 1.0 in masses
    assert min(payloads) == 0.0 and max(payloads) == 0.5
    assert study.fixed["plant.payload_position"] == [0.3, 0.0, 0.0]


def test_adaptive_study_slice_runs():
    """Both arms at (link mass 1, 0.5 kg) for 1.2 s: rows ok, the adaptive one settles lower."""
    study = load_study("adaptive")
    runs = [r for r in study.runs() if r.values["plant.link_mass"] == 1.0
            and r.values["plant.payload"] == 0.5]
    assert len(runs) == 2
    rows = {}
    for task in _tasks(study, iter(runs)):
        task = copy.deepcopy(task)
        task["scenario"]["simulation"]["duration"] = 1.2
        task["settling_time"] = 1.0  # the estimates enter the model at about 0.8 s
        row = execute_run(task)
        assert row["status"] == "ok", row["error"]
        rows[row["controller_label"]] = row
    assert rows["adaptive"]["q_settled"] < 0.5 * rows["nominal"]["q_settled"]


def _study_weights():
    arms = {a.key: a for a in load_study("adaptive").axes}["controller"]
    weights = {tuple(dict(v)["weights"]) for v in arms.values}
    assert len(weights) == 1  # the nominal and adaptive arms share the design
    return weights.pop()


def test_study_design_is_stable_on_the_lighter_arm():
    """Links x0.8, no payload: the study's weights are stable where the default ones are not.

    The default weights' motor-spring mode is unstable on the true plant; the study's
    weights damp it (eigenvalues at random instants), and a run started perturbed settles.
    """
    from vsc.control import CoupledSampledDataController, initial_state
    from vsc.control.coupled_sampled_data import DEFAULT_WEIGHTS
    from vsc.model import perturbed_plant
    from vsc.scenario import load_scenario
    from vsc.simulation import simulate
    from vsc.simulation.analysis import closed_loop_poles

    _, ctrl, _, _ = load_scenario("fig2_digital").build()
    nominal, T = ctrl.plant, 1e-3
    plant = perturbed_plant(nominal, link_mass=0.8)
    times = [0.3, *np.random.default_rng(5).uniform(0.0, 4.0, 2)]

    def worst(weights):
        law = CoupledSampledDataController(nominal, ctrl.q_ref, ctrl.k_ref, T, weights=weights)
        return max(float(np.max(np.abs(closed_loop_poles(plant, law, t=t, control_period=T,
                                                         substeps=4).others)))
                   for t in times), law

    default, _ = worst(DEFAULT_WEIGHTS)
    damped, law = worst(_study_weights())
    assert default > 1.0  # the finding: unstable on the lighter arm
    assert damped < math.exp(-5.0 * T)  # every mode decays faster than 5 1/s
    x0 = initial_state(plant, ctrl.q_ref, ctrl.k_ref, 0.0)
    x0[:2] += [0.02, -0.02]  # [rad]: started perturbed
    res = simulate(plant, law, duration=0.4, x0=x0, mode="sampled", control_period=T, dt=2.5e-4,
                   sample_period=T)
    err = np.max(np.abs(res.q - res.q_des), axis=1)
    assert err[res.t >= 0.3].max() < 0.02 * err[0]
