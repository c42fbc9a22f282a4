"""Scenario files: one TOML file describes a whole closed-loop run.

A scenario names the robot, its stiffness model, the controller and its gains, the
references and the simulation settings. :func:`load_scenario` reads and checks a file
(or a bundled scenario by name, see :func:`bundled_scenarios`), :meth:`Scenario.build`
turns it into a plant, a controller, an initial state and the keyword arguments of
:func:`vsc.simulation.simulate`, and :func:`run_scenario` runs it.

Every unknown key is refused with the nearest valid key suggested, every wrong type or
value names the file and the dotted key (and its line where it can be found), and a TOML
syntax error reports the file and line. docs/scenarios.md holds the same reference with
examples.

The schema (every key, its type, default and units) follows below, in the text that
:func:`vsc.scenario.schema.schema_text` writes: its lists of stiffness models and
controllers, and each one's keys, come from their registries
(:mod:`vsc.stiffness.registry`, :data:`vsc.control.CONTROLLERS`), so a new device or law
is documented here by its own docstrings.
"""

from __future__ import annotations

from vsc.scenario.catalogue import bundled_scenario_path, bundled_scenarios
from vsc.scenario.checker import _is_path  # noqa: F401 - used by vsc.sweep.study
from vsc.scenario.loading import load_scenario, read_toml_file  # noqa: F401 - vsc.sweep.study
from vsc.scenario.run import run_scenario, time_scaling_of  # noqa: F401 - vsc.__main__
from vsc.scenario.scenario import Scenario
from vsc.scenario.schema import CONTROLLER_GAIN_METHODS, STIFFNESS_MODELS, schema_text

__all__ = [
    "CONTROLLER_GAIN_METHODS",
    "STIFFNESS_MODELS",
    "Scenario",
    "bundled_scenario_path",
    "bundled_scenarios",
    "load_scenario",
    "run_scenario",
]

if __doc__ is not None:  # None under python -OO
    __doc__ += "\n" + schema_text()
