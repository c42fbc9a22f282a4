"""The closed-loop poles of a sampled scenario's controller on its (true) plant."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vsc.exceptions import ParameterError
from vsc.simulation.analysis import PoleReport, closed_loop_poles


def scenario_poles(scenario: Any, *, at: float | None = None, pose: Any = None,
                   stiffness: Any = None) -> PoleReport:
    """:func:`closed_loop_poles` of a sampled scenario's controller on its (true) plant.

    Args:
        scenario: A :class:`vsc.scenario.Scenario`, a bundled name or a file path.
        at: The time [s] on the scenario's references (default 0).
        pose: A set-point q [rad] ``(n,)`` instead: the references are replaced by the
            constants q and ``stiffness`` (default σ_d of the scenario at ``at``).
        stiffness: The set-point's joint stiffness [N m/rad] (a number or ``(n,)``).

    Returns:
        The report (at the state x_d of the references on the simulated plant, the
        controller's internal state zero; RK4 at the scenario's substeps).

    Raises:
        ParameterError: If the scenario is not in sampled mode, or ``stiffness`` is given
            without ``pose``.
    """
    import dataclasses

    from vsc.scenario import Scenario, load_scenario

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    sim = scenario.simulation
    if sim.get("mode", "continuous") != "sampled":
        raise ParameterError("simulation.mode", sim.get("mode", "continuous"),
                             "'sampled' (the poles of a one-sample map need a control "
                             "period)")
    if stiffness is not None and pose is None:
        raise ParameterError("stiffness", stiffness, "given together with a pose")
    t = 0.0 if at is None else float(at)
    plant, controller, _, _ = scenario.build()
    if pose is not None:
        n = plant.n
        q = np.broadcast_to(np.asarray(pose, dtype=float), (n,))
        if stiffness is None:
            k = controller.k_ref.evaluate(t, 0)[0] if controller.k_ref is not None else None
        else:
            k = np.broadcast_to(np.asarray(stiffness, dtype=float), (n,))
        refs = {"q_reference": {"type": "constant", "value": [float(v) for v in q]},
                "k_reference": (None if k is None else
                                {"type": "constant", "value": [float(v) for v in k]}),
                "built_references": {}}
        plant, controller, _, _ = dataclasses.replace(scenario, **refs).build()
        t = 0.0
    period = float(sim.get("control_period", 1e-3))
    substeps = None
    if sim.get("dt") is not None:
        substeps = max(1, math.ceil(period / float(sim["dt"]) - 1e-9))
    return closed_loop_poles(plant, controller, t=t, control_period=period,
                             substeps=substeps)
