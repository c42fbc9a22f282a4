"""The issue-10 §2 numbers of the per-joint sampled-data controller (SampledDataController).

Table I arm with the fig2 references (the bundled ``fig2_digital_per_joint`` scenario),
12 s, zero-order hold on τ and u_k, RK4 with 4 substeps per hold interval, compiled backend:

- 1 kHz and 4 kHz nominal;
- 1 kHz with the plant's motor inertia ×0.9 and ×1.1, and link masses and inertias ×0.9
  and ×1.1 (:func:`vsc.model.perturbed_plant`; the controller keeps the nominal model);
- 1 kHz with links and motors displaced 0.05 rad at the start;
- the Panda with its hypothetical VSA (``panda_digital_per_joint``), 1 kHz;
- decoupling: the same q_d with another σ_d (max |q − q'| against the nominal bound);
- checks: RK4 step halved, logging between the control instants;
- the direct model's strictly held stiffness command: k = τ_k held over each interval,
  computed from the references (k is algebraic in τ_k, so no simulation is needed).

Usage: ``python scripts/sampled_data_numbers.py [--duration 12]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from vsc.control import SampledDataController, initial_state
from vsc.model import perturbed_plant
from vsc.references import Sinusoid
from vsc.scenario import load_scenario
from vsc.simulation import simulate


def errors(res, after: float = 0.0) -> tuple[float, float]:
    """Max |q − q_d| [rad] and max |k − k_d| [N m/rad] over the samples at t ≥ after."""
    keep = res.t >= after
    return (float(np.max(np.abs(res.q - res.q_des)[keep])),
            float(np.max(np.abs(res.k - res.k_des)[keep])))


def run(plant, controller, x0, duration, substeps=4, sample_period=None):
    """A sampled run at the controller's period (compiled backend)."""
    T = controller.control_period
    return simulate(plant, controller, duration=duration, x0=x0, mode="sampled", control_period=T,
                    substeps=substeps, sample_period=T if sample_period is None else
                    sample_period, backend="compiled")


def held_stiffness_error(k_ref, duration: float, period: float) -> dict[str, float]:
    """Error of a strictly held k = τ_k against σ_d on a fine grid, and the lower bound.

    Two holds: the sample k_d(t_j), and the best constant (the interval's mid-range).
    """
    fine = 64
    t = np.arange(0.0, duration, period / fine)
    kd = np.array([k_ref.evaluate(ti, 1) for ti in t])  # (T, 2, n)
    j = np.floor(t / period + 1e-9).astype(int)
    start = kd[::fine, 0][j]
    sample_hold = float(np.max(np.abs(kd[:, 0] - start)))
    # best constant per interval: the mid-range of σ_d over it (both ends included)
    count = t.size // fine - 1
    index = np.arange(count)[:, None] * fine + np.arange(fine + 1)[None, :]
    blocks = kd[:, 0][index]  # (count, fine + 1, n)
    mid = 0.5 * (blocks.max(axis=1) + blocks.min(axis=1))
    best = float(np.max(np.abs(blocks - mid[:, None, :])))
    bound = float(np.max(np.abs(kd[:, 1]))) * period / 2.0
    return {"sample_hold": sample_hold, "best_hold": best, "bound": bound}


def main() -> None:
    """Run every case and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=12.0)
    args = parser.parse_args()
    D = args.duration
    rows = []

    def row(name, res, after=None, limits=""):
        eq, ek = errors(res)
        late = errors(res, after)[0] if after is not None else None
        rows.append((name, eq, late, ek, limits))
        late_s = f"{late:9.2e}" if late is not None else "        -"
        print(f"{name:46s} {eq:9.2e} {late_s} {ek:9.2e}   {limits}", flush=True)

    print(f"{'case (fig2 references, ' + str(D) + ' s)':46s} {'max|dq|':>9s} {'>2 s':>9s} "
          f"{'max|dk|':>9s}   target", flush=True)
    start = time.perf_counter()
    scen = load_scenario("fig2_digital_per_joint").with_simulation(duration=D)
    plant, controller, x0, _ = scen.build()
    nominal = run(plant, controller, x0, D)
    row("1 kHz, nominal", nominal, limits="<= 1e-6, 2e-4")
    row("1 kHz, nominal, RK4 step halved", run(plant, controller, x0, D, substeps=8))
    row("1 kHz, nominal, logged every T/4", run(plant, controller, x0, D,
                                                 sample_period=2.5e-4))
    p4, c4, x4, _ = scen.with_simulation(control_period=2.5e-4).build()
    row("4 kHz, nominal", run(p4, c4, x4, D), limits="<= 1e-7, 1e-5")
    row("4 kHz, nominal, RK4 step halved", run(p4, c4, x4, D, substeps=8))
    for scale in (0.9, 1.1):
        row(f"1 kHz, plant motor inertia x{scale}",
            run(perturbed_plant(plant, motor_inertia=scale), controller, x0, D),
            limits="<= 2e-6, 2e-4")
    for scale in (0.9, 1.1):
        row(f"1 kHz, plant link masses and inertias x{scale}",
            run(perturbed_plant(plant, link_mass=scale), controller, x0, D), after=2.0,
            limits="<= 2e-3 peak, 5e-4 after 2 s; 2e-4")
    n = plant.n
    x_displaced = x0.copy()
    x_displaced[:n] += 0.05
    x_displaced[2 * n:3 * n] += 0.05
    row("1 kHz, links and motors displaced 0.05 rad",
        run(plant, controller, x_displaced, D), after=2.0, limits="<= 1e-5 after 2 s; 2e-4")
    pp, pc, px, pkw = load_scenario("panda_digital_per_joint").build()
    row(f"Panda (hypothetical VSA), 1 kHz, {pkw['duration']:g} s",
        run(pp, pc, px, pkw["duration"]), limits="<= 1e-5, 1e-3")
    other_k = Sinusoid(amplitude=[20.0, 25.0], frequency=[0.4, 0.2], offset=[70.0, 50.0])
    other = SampledDataController(plant, controller.q_ref, other_k)
    decoupled = run(plant, other, initial_state(plant, controller.q_ref, other_k), D)
    dq = float(np.max(np.abs(decoupled.q - nominal.q)))
    print(f"decoupling: same q_d, another k_d (max |k_d - k_d'| = "
          f"{np.max(np.abs(decoupled.k_des - nominal.k_des)):.1f} N m/rad): "
          f"max |q - q'| = {dq:.2e} rad (nominal bound 1e-6)")
    for period in (1e-3, 2.5e-4):
        held = held_stiffness_error(controller.k_ref, D, period)
        print(f"strictly held k = tau_k at {1e-3 / period:g} kHz: max |k - k_d| = "
              f"{held['sample_hold']:.3g} (hold of the sample), {held['best_hold']:.3g} "
              f"(best constant per interval); max|dk_d/dt| T/2 = {held['bound']:.3g} "
              "N m/rad")
    print(f"({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
