"""Running a scenario: build it, simulate it, record what it chose."""

from __future__ import annotations

import os
from typing import Any

from vsc.exceptions import (
    StiffnessRangeError,
)
from vsc.references import TimeScaled
from vsc.scenario.checker import _range_label
from vsc.scenario.loading import load_scenario
from vsc.scenario.scenario import Scenario
from vsc.simulation import simulate


def run_scenario(scenario: Scenario | str | os.PathLike, progress: bool = False,
                 built: tuple | None = None) -> Any:
    """Build and simulate a scenario.

    Args:
        scenario: A :class:`Scenario`, a scenario file or a bundled scenario's name.
        progress: Whether to draw a progress bar on stderr.
        built: What ``scenario.build()`` returned, when the caller built it already.

    Returns:
        The :class:`vsc.simulation.Results`; ``meta["scenario"]`` holds
        :meth:`Scenario.describe`.

    Raises:
        ScenarioError: If the scenario is invalid (see :func:`load_scenario`,
            :meth:`Scenario.build`).
        VscError: Whatever the simulation raises (e.g.
            :class:`~vsc.exceptions.SimulationDivergedError`,
            :class:`~vsc.exceptions.StiffnessRangeError`), with the time.
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    plant, controller, x0, options = scenario.build() if built is None else built
    try:
        results = simulate(plant, controller, x0=x0, progress=progress, **options)
    except StiffnessRangeError as exc:
        # the check of σ_d over the whole run, before it starts: say where σ_d is written
        if (exc.what == "stiffness reference" and exc.x is None and scenario.k_reference
                and hasattr(exc, "add_note")):  # Python >= 3.11
            located = scenario.locate_stiffness_reference(exc, plant)
            where = located.path + (f":{located.line}" if located.line is not None else "")
            exc.add_note(f"({_range_label(exc, plant)}: the stiffness reference [{located.key}] "
                         f"at {where})")
        raise
    results.meta["scenario"] = scenario.describe()
    results.meta["time_scaling"] = time_scaling_of(scenario, controller)
    return results


def time_scaling_of(scenario: Scenario, controller: Any) -> dict[str, Any] | None:
    """What ``[actuation] time_scaling`` chose for a built scenario (None: not asked).

    Returns:
        ``{"factor": λ, "duration": the file's duration [s], "scaled_duration": λ times
        it [s]}``.
    """
    q_ref = getattr(controller, "q_ref", None)
    if not scenario.actuation.get("time_scaling") or not isinstance(q_ref, TimeScaled):
        return None
    duration = float(scenario.simulation["duration"])
    return {"factor": q_ref.factor, "duration": duration,
            "scaled_duration": q_ref.factor * duration}
