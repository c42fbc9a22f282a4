"""The digital controllers on mixed arms (issue 19): the numbers of docs/DESIGN.md.

Rows (``python scripts/mixed_digital_numbers.py ROW``):

- ``poles``: the coupled design on a mixed Panda (joints 1–4 direct, 5–7 antagonistic
  exponential or constant) at seeded random set-points: the eigenvalues of the linearized
  one-sample map on the TRUE plant (:func:`vsc.simulation.analysis.closed_loop_poles`):
  max Re λ outside the stiffness loop, the spectral radius, the stiffness loop's
  relative mismatch with its designed poles;
- ``two_link``: ``two_link_mixed_digital`` (12 s) beside the same references on the
  all-antagonistic two-link arm and ``fig2_digital`` (direct joints): max errors per joint;
- ``panda``: the coupled law on the Panda (all direct, joints 5–7 exponential, joints 5–7
  constant), smooth references, 2 s, from x_d(0) and with the links 1e-3 rad off;
- ``backends``: compiled against Python (both designs, ``two_link_mixed_digital`` from a
  perturbed start, 0.2 s): the largest relative difference over the logged arrays.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from vsc.arm import load_arm
from vsc.control import CoupledSampledDataController, SampledDataController, initial_state
from vsc.model import VariableStiffnessArm, VsaParameters
from vsc.references import Sinusoid, Stack
from vsc.references.analytic import Constant
from vsc.scenario import load_scenario
from vsc.simulation import simulate
from vsc.simulation.analysis import closed_loop_poles
from vsc.stiffness import (
    AntagonisticStiffness,
    ConstantStiffness,
    DirectStiffness,
    PerJointStiffness,
)

T = 1e-3
SAMPLED = {"mode": "sampled", "control_period": T, "dt": 2.5e-4, "sample_period": T}
PANDA = {"direct": ["direct"] * 7, "exponential": ["direct"] * 4 + ["exponential"] * 3,
         "constant": ["direct"] * 4 + ["constant"] * 3}


def mixed_panda(kinds: list[str]) -> VariableStiffnessArm:
    """The Panda with ``kinds[i]`` on joint i, each from the VSA file's entries of joint i."""
    arm = load_arm("panda")
    params = VsaParameters.from_file("panda", arm.n)
    groups = []
    for i, kind in enumerate(kinds):
        if kind == "direct":
            model = DirectStiffness(params.stiffness_min[i], params.stiffness_max[i])
        elif kind == "constant":
            model = ConstantStiffness(params.stiffness_nominal[i])
        else:
            model = AntagonisticStiffness(kind, params.motor_inertia[i], params.motor_damping[i])
        groups.append((i, model))
    return VariableStiffnessArm(arm, PerJointStiffness(groups), params)


def smooth_references(plant: VariableStiffnessArm):
    """Sinusoids in q and in σ (inside each joint's range)."""
    low, high = plant.stiffness_bounds()
    q_ref = Stack([Sinusoid(amplitude=0.3, frequency=0.4 + 0.1 * i, offset=0.1 * i)
                   for i in range(plant.n)])
    k_ref = Stack([Sinusoid(amplitude=0.1 * (high[i] - low[i]), frequency=0.3,
                            offset=0.5 * (low[i] + high[i])) for i in range(plant.n)])
    return q_ref, k_ref


def row_poles(count: int) -> None:
    for label in ("exponential", "constant"):
        plant = mixed_panda(PANDA[label])
        rng = np.random.default_rng(19)
        lo = np.maximum(plant.model.lowerPositionLimit, -np.pi)
        hi = np.minimum(plant.model.upperPositionLimit, np.pi)
        k_lo, k_hi = plant.stiffness_bounds()
        for trial in range(count):
            q = lo + (hi - lo) * rng.random(plant.n)
            k = k_lo + (np.minimum(k_hi, 3000.0) - k_lo) * rng.uniform(0.2, 0.8, plant.n)
            c = CoupledSampledDataController(plant, Constant(q), Constant(k), T)
            r = closed_loop_poles(plant, c, control_period=T)
            print(f"panda joints 5-7 {label}, set-point {trial}: max Re lambda outside the "
                  f"stiffness loop {r.slowest_rate:.2f} 1/s, spectral radius "
                  f"{r.spectral_radius:.6f}, stiffness-loop mismatch "
                  f"{r.stiffness_mismatch():.2e}, {r.eigenvalues.size} eigenvalues "
                  f"({r.fixed_states.size} fixed slots left out)")


def _errors(res) -> str:
    q = np.max(np.abs(res.q - res.q_des), axis=0)
    k = np.abs(res.k - res.k_des)
    k = [float(np.max(col)) if np.all(np.isfinite(col)) else float("nan") for col in k.T]
    def show(values):
        return "[" + " ".join(f"{v:.2e}" for v in values) + "]"

    return (f"max |q - q_d| per joint {show(q)} rad, max |sigma - sigma_d| per joint "
            f"{show(k)} N m/rad (nan: a constant joint)")


def row_two_link() -> None:
    base = load_scenario("two_link_mixed_digital")
    cases = {"two_link_mixed_digital": base,
             "all antagonistic": dataclasses.replace(
                 base, stiffness={"model": "antagonistic", "transmission": "exponential"}),
             "fig2_digital": load_scenario("fig2_digital")}
    for name, scenario in cases.items():
        plant, controller, x0, options = scenario.build()
        start = time.perf_counter()
        res = simulate(plant, controller, x0=x0, **options)
        print(f"{name} ({res.meta['backend']}, {time.perf_counter() - start:.1f} s): "
              f"{_errors(res)}")


def row_panda(duration: float) -> None:
    for label, kinds in PANDA.items():
        plant = mixed_panda(kinds)
        q_ref, k_ref = smooth_references(plant)
        c = CoupledSampledDataController(plant, q_ref, k_ref, T)
        x0 = initial_state(plant, q_ref, k_ref)
        off = x0.copy()
        off[:plant.n] += 1e-3 * np.random.default_rng(5).choice([-1.0, 1.0], plant.n)
        for start_label, start in (("x_d(0)", x0), ("links 1e-3 rad off", off)):
            res = simulate(plant, c, x0=start, duration=duration, **SAMPLED)
            late = np.max(np.abs(res.q - res.q_des)[res.t >= duration - 0.2])
            print(f"panda joints 5-7 {label}, from {start_label} ({res.meta['backend']}): "
                  f"{_errors(res)}; last 0.2 s {late:.2e} rad")


def row_backends(duration: float) -> None:
    plant, coupled, x0, _ = load_scenario("two_link_mixed_digital").build()
    x0 = np.array(x0)
    x0[:plant.n] += 1e-3 * np.random.default_rng(7).choice([-1.0, 1.0], plant.n)
    per_joint = SampledDataController(plant, coupled.q_ref, coupled.k_ref, T)
    for controller in (coupled, per_joint):
        runs = [simulate(plant, controller, x0=x0, duration=duration, backend=b, **SAMPLED)
                for b in ("compiled", "python")]
        worst = max(np.max(np.abs(getattr(runs[0], a) - getattr(runs[1], a)))
                    / max(np.max(np.abs(getattr(runs[1], a))), 1e-300)
                    for a in ("q", "dq", "theta", "dtheta", "s", "ds", "tau", "u_k"))
        print(f"{controller.name}: compiled vs python, largest relative difference {worst:.1e}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("row", choices=["poles", "two_link", "panda", "backends"])
    parser.add_argument("--count", type=int, default=5, help="set-points of 'poles'")
    parser.add_argument("--duration", type=float, default=None)
    args = parser.parse_args()
    if args.row == "poles":
        row_poles(args.count)
    elif args.row == "two_link":
        row_two_link()
    elif args.row == "panda":
        row_panda(args.duration or 2.0)
    else:
        row_backends(args.duration or 0.2)


if __name__ == "__main__":
    main()
