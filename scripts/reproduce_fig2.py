"""Reproduce Section V / Fig. 2 of the paper and check its claims.

Runs the bundled ``fig2`` scenario (Table I two-link arm, k = τ_k, dynamic
feedback linearization, the Sec. V gains) and prints, side by side, the
maximum tracking errors of

- the paper's setting: the law evaluated continuously (in every RK4 stage),
- the same law sampled at 1 kHz and 10 kHz with a zero-order hold (``fig2_sampled``),
- the practitioner's baseline, motor PD + feedforward at 1 kHz (``fig2_baseline``),

once from the exact initial state x_d(0) and once with links and motors displaced by
0.05 rad,

then checks the paper's properties:

- exact tracking: max |q − q_d| ≤ 1e-7 rad, max |k − k_d| ≤ 1e-6 N m/rad;
- decoupling: the same q_d with two different k_d gives the same q (≤ 1e-8 rad),
  the same k_d with two different q_d gives the same k (≤ 1e-8 N m/rad);
- designed error dynamics: from a perturbed initial state the errors follow
  the linear system (33)–(34) with the same gains (≤ 1e-6).

Writes ``DIR/results.npz``, ``DIR/fig2.png`` (the four panels of Fig. 2) and
``DIR/comparison.png`` (the errors of the displaced start); exits with status 1 if a check fails.

Usage::

    python scripts/reproduce_fig2.py --out out/fig2 [--duration 12] [--backend auto]
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path

import numpy as np

from vsc.control.error_dynamics import predicted_errors
from vsc.control.linearization import Linearizer
from vsc.scenario import Scenario, load_scenario
from vsc.simulation import simulate
from vsc.viewer.plots import plot_comparison, plot_fig2

TRACK_Q = 1e-7
TRACK_K = 1e-6
DECOUPLE = 1e-8
LINEAR = 1e-6


def scenario_variant(base: Scenario, duration: float | None = None, **references) -> Scenario:
    """A copy of ``base`` with other references (``q=``, ``k=`` tables) or duration [s]."""
    data = copy.deepcopy(base.data)
    for key, value in references.items():
        data.setdefault("references", {})[key] = value
    if duration is not None:
        data.setdefault("simulation", {})["duration"] = float(duration)
    return Scenario.from_dict(data, path=base.path)


def run(scenario: Scenario, x0: np.ndarray | None = None, progress: bool = True,
        **options):
    """Simulate a scenario (optionally from another x0); return (results, plant, ctrl)."""
    plant, controller, x0_default, sim = scenario.build()
    sim.update(options)
    start = time.perf_counter()
    results = simulate(plant, controller, x0=x0_default if x0 is None else x0,
                       progress=progress, **sim)
    results.meta["wall_time_script"] = time.perf_counter() - start
    return results, plant, controller


def max_errors(results) -> tuple[float, float]:
    """Largest |q − q_d| [rad] and |k − k_d| [N m/rad] over the run."""
    return (float(np.nanmax(np.abs(results.q - results.q_des))),
            float(np.nanmax(np.abs(results.k - results.k_des))))


def linear_error_check(scenario: Scenario, progress: bool, **options) -> float:
    """Max deviation of the errors from the designed linear error dynamics."""
    plant, controller, x0, sim = scenario.build()
    n = plant.n
    x0 = x0.copy()
    x0[:n] += 0.02           # link positions [rad]
    x0[2 * n:3 * n] += 0.02  # motor positions, so the spring deflection is unchanged
    x0[n:2 * n] += 0.05      # link velocities [rad/s]
    x0[4 * n:5 * n] += 5.0   # stiffness [N m/rad]
    sim.update(options)
    results = simulate(plant, controller, x0=x0, progress=progress, **sim)
    terms = Linearizer(plant).terms(x0)
    qd, kd = controller.reference_derivatives(float(results.t[0]))
    e0_q = qd[:4] - np.stack([terms.q, terms.dq, terms.ddq, terms.d3q])
    e0_k = kd[:2] - np.stack([terms.sigma, terms.dsigma])
    e_q, e_k = predicted_errors(controller.gains, e0_q, e0_k, results.t)
    dev_q = np.max(np.abs((results.q_des - results.q) - e_q))
    dev_k = np.max(np.abs((results.k_des - results.k) - e_k))
    scale_q = max(1e-300, np.max(np.abs(e_q)))
    scale_k = max(1e-300, np.max(np.abs(e_k)))
    print(f"  perturbed start: peak error {scale_q:.3g} rad, {scale_k:.3g} N m/rad; "
          f"deviation from the linear error dynamics {dev_q:.3g} rad, {dev_k:.3g} N m/rad")
    return float(max(dev_q, dev_k))


def main(argv: list[str] | None = None) -> int:
    """Run the reproduction; return 0 if every check passes."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated time [s] (default: the scenario's, 12 s)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    args = parser.parse_args(argv)
    progress = not args.no_progress
    args.out.mkdir(parents=True, exist_ok=True)

    fig2 = scenario_variant(load_scenario("fig2"), args.duration)
    print(f"Fig. 2 scenario: {fig2.description}")
    results, plant, ctrl = run(fig2, progress=progress)
    results.save(args.out / "results.npz")
    plot_fig2(results, args.out / "fig2.png")
    eq, ek = max_errors(results)

    n = plant.n
    x_exact = fig2.build()[2]
    x_perturbed = x_exact.copy()
    x_perturbed[:n] += 0.05  # links and motors displaced by 0.05 rad (same spring
    x_perturbed[2 * n:3 * n] += 0.05  # deflection), velocities and stiffness exact
    sampled = scenario_variant(load_scenario("fig2_sampled"), args.duration)
    baseline = scenario_variant(load_scenario("fig2_baseline"), args.duration)
    variants = [
        ("dynamic FL, continuous", fig2, {}),
        ("dynamic FL, sampled 1 kHz", sampled, {}),
        ("dynamic FL, sampled 10 kHz", sampled, {"control_period": 1e-4}),
        ("motor PD + feedforward, 1 kHz", baseline, {}),
    ]
    tables = {}
    for start_label, x0 in (("exact initial state x_d(0)", x_exact),
                            ("links and motors displaced by 0.05 rad", x_perturbed)):
        rows = []
        for label, scenario, options in variants:
            if label == "dynamic FL, continuous" and x0 is x_exact:
                res = results
            else:
                res, _, _ = run(scenario, x0=x0, progress=progress, **options)
            rows.append((label, *max_errors(res), res))
        tables[start_label] = rows
    comparison = tables["links and motors displaced by 0.05 rad"]
    plot_comparison([r[3] for r in comparison], [r[0] for r in comparison],
                    args.out / "comparison.png")

    for start_label, rows in tables.items():
        print(f"\nmax tracking errors, from {start_label}")
        print(f"  {'controller':32s} {'|q - q_d| [rad]':>16s} {'|k - k_d| [N m/rad]':>20s}"
              f" {'wall [s]':>9s}")
        for label, eq_, ek_, res in rows:
            wall = res.meta.get("wall_time_script", float("nan"))
            print(f"  {label:32s} {eq_:16.3e} {ek_:20.3e} {wall:9.1f}")

    checks = [("tracking q (continuous)", eq, TRACK_Q), ("tracking k (continuous)", ek, TRACK_K)]

    # decoupling: same q_d, another k_d; same k_d, another q_d
    k_other = [{"type": "sine", "offset": 70.0, "amplitude": 25.0, "frequency": 0.45},
               {"type": "filtered_steps", "initial": 40.0, "steps": [[1.0, 85.0], [4.0, 25.0]],
                "bandwidth": 8.0, "order": 3}]
    q_other = [{"type": "sine", "amplitude": 0.5, "frequency": 0.3, "offset": 0.1},
               {"type": "filtered_steps", "initial": 0.0, "steps": [[1.5, -0.7], [5.0, 0.4]],
                "bandwidth": 6.0, "order": 5}]
    res_k, _, _ = run(scenario_variant(fig2, k=k_other), progress=progress)
    res_q, _, _ = run(scenario_variant(fig2, q=q_other), progress=progress)
    dq = float(np.max(np.abs(res_k.q - results.q)))
    dk = float(np.max(np.abs(res_q.k - results.k)))
    print("\ndecoupling")
    print(f"  same q_d, other k_d: max |q_a - q_b| = {dq:.3e} rad "
          f"(k differs by up to {np.max(np.abs(res_k.k - results.k)):.3g} N m/rad)")
    print(f"  same k_d, other q_d: max |k_a - k_b| = {dk:.3e} N m/rad "
          f"(q differs by up to {np.max(np.abs(res_q.q - results.q)):.3g} rad)")
    checks += [("decoupling: q independent of k_d", dq, DECOUPLE),
               ("decoupling: k independent of q_d", dk, DECOUPLE)]

    print("\ndesigned error dynamics")
    dev = linear_error_check(fig2, progress)
    checks.append(("errors follow the designed poles", dev, LINEAR))

    print("\nchecks")
    ok = True
    for label, value, bound in checks:
        passed = value <= bound
        ok &= passed
        print(f"  {'PASS' if passed else 'FAIL'}  {label:36s} {value:10.3e} <= {bound:.0e}")
    print(f"\nwrote {args.out / 'results.npz'}, {args.out / 'fig2.png'}, "
          f"{args.out / 'comparison.png'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
