"""The issue-16 table rows of the coupled sampled-data controller (``sampled_data``).

Each row is one run with ``backend="auto"``: compiled (both laws have a compiled form,
the coupled law's observer and delay predictor included; the output names the backend
that ran and the wall time, the gain schedule's design before the loop included). The
controller is built on the nominal model of a bundled scenario (its plant and references;
the law is the one ``--controller`` names, whatever the scenario's own), the simulated
plant may carry a model error or payload, and the start may be displaced.

Usage: ``python scripts/coupled_sampled_data_numbers.py ROW [--controller NAME]`` with
ROW one of ``fig2``, ``panda_setpoint``, ``panda_digital``, ``payload``,
``panda_payload``, ``period5ms``, ``encoders16`` (2^16 counts, velocity "none", delay 1),
``encoders14_error`` (2^14 counts, velocity "none", delay 1, B and link masses ×1.1) or
``poles`` (the eigenvalue row); NAME ``sampled_data``
or ``sampled_data_per_joint``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from vsc.control import CONTROLLERS, initial_state
from vsc.exceptions import SamplingAliasError
from vsc.model import perturbed_plant
from vsc.references.analytic import Constant
from vsc.scenario import load_scenario
from vsc.simulation import simulate

PANDA_POSE = [0.6, -0.3, 0.4, -1.8, 0.3, 1.9, 0.3]
PANDA_K = [1500.0] * 4 + [500.0] * 3


def _run(scenario: str, controller: str, *, duration: float, offset: float = 0.0,
         plant_changes: dict | None = None, setpoint: bool = False,
         period: float | None = None, sensing: dict | None = None
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    nominal, ctrl, _, opts = load_scenario(scenario).build()
    nominal = ctrl.plant
    q_ref, k_ref = ctrl.q_ref, ctrl.k_ref
    if setpoint:
        q_ref, k_ref = Constant(PANDA_POSE), Constant(PANDA_K)
    T = period or opts.get("control_period", 1e-3)
    law = CONTROLLERS[controller](nominal, q_ref, k_ref, T)
    plant = perturbed_plant(nominal, **plant_changes) if plant_changes else nominal
    x0 = initial_state(plant if not plant_changes else nominal, q_ref, k_ref, 0.0)
    x0[:plant.n] += offset
    res = simulate(plant, law, duration=duration, x0=x0, mode="sampled", control_period=T,
                   dt=min(2.5e-4, T / 4), sample_period=T, backend="auto", sensing=sensing)
    return res.t, np.max(np.abs(res.q - res.q_des), axis=1), np.max(
        np.abs(res.k - res.k_des), axis=1), str(res.meta.get("backend"))


ROWS = {
    "fig2": dict(scenario="fig2_digital", duration=12.0),
    "panda_setpoint": dict(scenario="panda_digital", duration=4.0, offset=1e-4,
                           setpoint=True),
    "panda_digital": dict(scenario="panda_digital", duration=5.0, offset=1e-4),
    "payload": dict(scenario="fig2_digital", duration=12.0,
                    plant_changes=dict(payload=0.5, payload_position=[0.3, 0.0, 0.0])),
    "panda_payload": dict(scenario="panda_digital", duration=5.0,
                          plant_changes=dict(payload=1.0,
                                             payload_position=[0.0, 0.0, 0.107])),
    "period5ms": dict(scenario="fig2_digital", duration=12.0, period=5e-3),
    "encoders16": dict(scenario="fig2_digital", duration=12.0,
                       sensing=dict(encoder_counts=2**16, velocity="none", delay=1)),
    "encoders14_error": dict(scenario="fig2_digital", duration=12.0,
                             sensing=dict(encoder_counts=2**14, velocity="none", delay=1),
                             plant_changes=dict(motor_inertia=1.1, link_mass=1.1)),
}


def eigenvalue_bound(controller: str) -> None:
    """The eigenvalue row: two-link 10 poses x k min/mid/max, Panda and UR5 neutral + 20."""
    from vsc.arm import load_arm
    from vsc.model import VariableStiffnessArm, VsaParameters
    from vsc.simulation.analysis import closed_loop_poles
    from vsc.stiffness import DirectStiffness

    rng = np.random.default_rng(16)
    for name in ("two_link_planar", "panda", "ur5"):
        arm = load_arm(name)
        params = VsaParameters.from_file(name, arm.n)
        plant = VariableStiffnessArm(arm, DirectStiffness(params.stiffness_min,
                                                          params.stiffness_max), params)
        low = np.maximum(plant.model.lowerPositionLimit, -np.pi)
        high = np.minimum(plant.model.upperPositionLimit, np.pi)
        if name == "two_link_planar":
            lo, hi = plant.stiffness_bounds()
            cases = [(low + (high - low) * rng.random(plant.n), k)
                     for _ in range(10) for k in (lo, 0.5 * (lo + hi), hi)]
        else:
            k = params.stiffness_nominal
            cases = [(np.zeros(plant.n), k)] + [(low + (high - low) * rng.random(plant.n), k)
                                                for _ in range(20)]
        worst, mismatch = -np.inf, 0.0
        for q, k in cases:
            law = CONTROLLERS[controller](plant, Constant(q), Constant(k), 1e-3)
            report = closed_loop_poles(plant, law, control_period=1e-3)
            worst = max(worst, report.slowest_rate)
            mismatch = max(mismatch, report.stiffness_mismatch())
        print(f"{name}: {len(cases)} set-points, max Re lambda outside the stiffness loop "
              f"= {worst:.2f} 1/s (bound -20), stiffness loop vs designed {mismatch:.1e}")


def main() -> None:
    """Run one row and print its numbers."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("row", choices=sorted(ROWS) + ["poles"])
    parser.add_argument("--controller", default="sampled_data",
                        choices=["sampled_data", "sampled_data_per_joint"])
    parser.add_argument("--duration", type=float)
    args = parser.parse_args()
    if args.row == "poles":
        eigenvalue_bound(args.controller)
        return
    row = dict(ROWS[args.row])
    if args.duration:
        row["duration"] = args.duration
    start = time.perf_counter()
    try:
        t, eq, ek, backend = _run(row.pop("scenario"), args.controller, **row)
    except SamplingAliasError as exc:  # the pre-flight (e.g. period5ms, per-joint design)
        print(f"{args.row} ({args.controller}): refused before the run: {exc}")
        return
    wall = time.perf_counter() - start
    print(f"{args.row} ({args.controller}, {backend}, {t[-1]:g} s, wall {wall:.0f} s): "
          f"max |q - q_d| = {eq.max():.2e} rad, max |k - k_d| = {ek.max():.2e} N m/rad")
    for after in (1.0, 2.0, 3.0, 4.0):
        if after <= t[-1]:
            print(f"  after {after:g} s: {eq[t >= after].max():.2e} rad; at the end "
                  f"{eq[-1]:.2e} rad")


if __name__ == "__main__":
    main()
