"""The bundled ``adaptive`` study: nominal vs adaptive coupled sampled data (issue 17)."""

from __future__ import annotations

import copy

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
