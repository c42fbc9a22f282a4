"""The issue-17 numbers of ``vsc identify`` (batch least squares from a logged run).

The Table I arm with the fig2 references under the 1 kHz sampled-data controller (the
bundled ``fig2_digital_per_joint`` scenario), 12 s, on a plant whose links are ×1.1 heavier
(``[plant] link_mass = 1.1``; the controller keeps the nominal model), logged at the
control instants (1 ms):

- noise-free, RK4 at 62.5 µs (16 steps per sample), identified from the logged states;
- the same with the bundled RK4 step (0.25 ms): the simulation's own error is then
  what limits the motor inertia;
- with 2^16-count encoders in the loop (``[sensing] encoder_counts = 65536``), identified
  from the quantised positions only (velocities estimated, no logged velocity used);
- the noise-free run with a ×0.9 motor inertia, ×1.2 motor damping and ×0.8 link damping
  as well (the estimates are absolute, not pulled to the nominal values);
- a 0.5 kg payload at (0.3, 0, 0) of the last joint's frame (issue 17's payload row),
  identified with the link factors (its position given);
- the 7-joint Panda (``panda_digital_per_joint``, 5 s), every link with its own factor.

On the first, also the lower-degree Hermite rules (1: the trapezoid rule). For each: the
largest relative error of the link-mass factors, of the motor inertia and
of the motor damping, the condition number, and the wall time of the identification.

Usage: ``python scripts/identify_numbers.py [--duration 12]``.
"""

from __future__ import annotations

import argparse
import copy
import time
import warnings

import numpy as np

import vsc
from vsc.exceptions import ExcitationWarning
from vsc.scenario import Scenario, load_scenario, run_scenario


def scenario(duration: float, plant: dict, sensing: dict | None = None,
             dt: float | None = None, name: str = "fig2_digital_per_joint") -> Scenario:
    """The bundled scenario ``name`` for ``duration`` seconds on the plant ``plant``."""
    base = load_scenario(name)
    data = copy.deepcopy(base.data)
    data["simulation"]["duration"] = duration
    if dt is not None:
        data["simulation"]["dt"] = dt
    data["plant"] = plant
    if sensing:
        data["sensing"] = sensing
    return Scenario.from_dict(data, path=base.path)


def row(label: str, results, **options) -> str:
    """One table row: the largest relative errors of each group against the true plant."""
    truth = results.meta["plant"]
    true = {"link_mass": truth["perturbation"]["link_mass"],
            **{k: truth["params"][k] for k in ("motor_inertia", "motor_damping",
                                               "link_damping")}}
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ExcitationWarning)
        result = vsc.identify(results, **options)
    wall = time.perf_counter() - start
    worst = {}
    for p in result.group("payload"):
        print(f"payload: {p.value!r} kg against {truth['perturbation']['payload']!r} kg "
              f"(relative error {abs(p.value / truth['perturbation']['payload'] - 1):.1e})")
    for group in ("link_mass", "motor_inertia", "motor_damping", "link_damping"):
        errors = [abs(p.value / true[group][p.joint] - 1.0) for p in result.group(group)]
        worst[group] = max(errors)
        worst[group + "_se"] = max(p.std_error / abs(p.value) for p in result.group(group))
    flagged = sorted({n for w in caught for n in w.message.parameters})
    print(result.table(), flush=True)
    return (f"| {label} | {result.signals} | {worst['link_mass']:.1e} | "
            f"{worst['motor_inertia']:.1e} (se {worst['motor_inertia_se']:.1e}) | "
            f"{worst['motor_damping']:.1e} | {worst['link_damping']:.1e} | "
            f"{result.condition_number:.3g} | {wall:.1f} | {', '.join(flagged) or '-'} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=12.0)
    args = parser.parse_args()
    heavy = {"link_mass": 1.1}
    cases = [
        ("x1.1 links, noise-free, RK4 62.5 us", scenario(args.duration, heavy, dt=6.25e-5), {}),
        ("x1.1 links, noise-free, RK4 0.25 ms (bundled)", scenario(args.duration, heavy), {}),
        ("x1.1 links, 2^16-count encoders in the loop",
         scenario(args.duration, heavy, {"encoder_counts": 65536}), {}),
        ("x1.1 links, x0.9 B, x1.2 D_m, x0.8 D_l, noise-free, RK4 62.5 us",
         scenario(args.duration, {"link_mass": 1.1, "motor_inertia": 0.9,
                                  "motor_damping": 1.2, "link_damping": 0.8}, dt=6.25e-5), {}),
        ("0.5 kg payload at (0.3, 0, 0), noise-free, RK4 62.5 us",
         scenario(args.duration, {"payload": 0.5, "payload_position": [0.3, 0.0, 0.0]},
                  dt=6.25e-5),
         {"parameters": "link_mass,payload,motor_inertia,motor_damping,link_damping",
          "payload_position": [0.3, 0.0, 0.0]}),
        ("Panda (panda_digital_per_joint, 5 s), links x1.1 x0.9 x1.05 x0.95 x1.1 x0.9 x1.2, "
         "x0.9 B, "
         "noise-free, RK4 62.5 us",
         scenario(min(args.duration, 5.0), {"link_mass": [1.1, 0.9, 1.05, 0.95, 1.1, 0.9, 1.2],
                                            "motor_inertia": 0.9}, dt=6.25e-5,
                  name="panda_digital_per_joint"), {}),
    ]
    lines = ["| run (fig2_digital_per_joint unless said, 1 kHz, %g s) | signals "
             "| link-mass factors | motor "
             "inertia | motor damping | link damping | condition | identify [s] | "
             "ExcitationWarning |" % args.duration, "|---|---|---|---|---|---|---|---|---|"]
    for label, case, options in cases:
        results = run_scenario(case)
        lines.append(row(label, results, **options))
        if label.startswith("x1.1 links, noise-free, RK4 62.5"):
            for m in (1, 2, 3):  # what each degree of the quadrature gives on this run
                lines.append(row(f"the same, Hermite degree {2 * m - 1}", results,
                                 hermite_order=m))
    print("\nlargest relative errors against the simulated plant:")
    print("\n".join(lines))


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
