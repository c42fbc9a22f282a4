"""The numbers of docs/robustness.md's "Pre-flight check of the sampling" section.

Rows (``python scripts/sampling_check_numbers.py ROW``):

- ``setpoint``: the per-joint design on the two-link arm at q = (0.3, 0.5), T = 5 ms,
  σ swept on both joints: spectral radius and slowest rate of the one-sample map
  (:func:`vsc.scenario.poles.scenario_poles`) beside ωT/π;
- ``fig2``: the fig2 references (12 s) at T = 4.4 ... 5 ms, and the fig2 q_d with σ_d
  scaled to 132..395 N m/rad at T = 2 ... 3 ms, per-joint design, with the check and
  without it (``--unchecked``: the pre-flight replaced by nothing);
- ``coupled``: the coupled design (``sampled_data``) on the same cases (4 s for the scaled
  σ_d, 12 s at 5 ms);
- ``panda``: the coupled design on the Panda set-point at periods around joint 1's alias.
"""

from __future__ import annotations

import argparse
import copy
import importlib
import math
import sys
from pathlib import Path

import numpy as np
import tomllib

import vsc
from vsc.exceptions import VscError
from vsc.scenario import Scenario, run_scenario

FIG2 = Path(vsc.__file__).parent / "scenarios" / "fig2_digital.toml"
B = 6.6e-5  # Table I motor inertia [kg m²]


def fig2_scenario(controller: str, T: float, duration: float, k_max: float = 90.0,
                  **options) -> Scenario:
    """fig2_digital with another controller and period, σ_d scaled to reach k_max."""
    data = tomllib.loads(FIG2.read_text())
    data["controller"] = {"type": controller, **options}
    data["simulation"].update(control_period=T, sample_period=T, duration=duration)
    f = k_max / 90.0
    k1, k2 = copy.deepcopy(data["references"]["k"])
    k1["initial"] *= f
    k1["steps"] = [[t, v * f] for t, v in k1["steps"]]
    k2["offset"] *= f
    k2["amplitude"] *= f
    data["references"]["k"] = [k1, k2]
    return Scenario.from_dict(data)


def run(scenario: Scenario, label: str) -> None:
    try:
        res = run_scenario(scenario)
    except VscError as exc:
        print(f"{label}: {type(exc).__name__}: {' '.join(str(exc).split())[:260]}")
        return
    err = res.max_error()
    print(f"{label}: max |q - q_d| = {err['q']:.3g} rad, max |k - k_d| = {err['k']:.3g} N m/rad")


def setpoint() -> None:
    from vsc.scenario.poles import scenario_poles

    T = 5e-3
    sc = fig2_scenario("sampled_data_per_joint", T, 1.0)
    for k in (14, 18, 22, 26, 30, 40, 50, 60, 70, 80, 90, 100, 104, 110, 120, 140, 170,
              200, 234, 260, 300, 350, 400):
        r = scenario_poles(sc, pose=[0.3, 0.5], stiffness=float(k))
        print(f"sigma = {k:5.1f} N m/rad  wT/pi ~ {math.sqrt(k / B) * T / math.pi:5.3f}  "
              f"spectral radius {r.spectral_radius:.4f}  slowest {r.slowest_rate:8.2f} 1/s")


def fig2(controller: str, unchecked: bool) -> None:
    if unchecked:
        module = importlib.import_module("vsc.simulation.simulate")
        module.check_sampling = lambda *args, **kwargs: None
    short = 4.0 if controller == "sampled_data" else 12.0
    for T in (4.4e-3, 4.6e-3, 4.8e-3, 5e-3):
        run(fig2_scenario(controller, T, 12.0), f"{controller} fig2, T = {T * 1e3:g} ms")
    for T in (2e-3, 2.25e-3, 2.5e-3, 2.75e-3, 3e-3):
        run(fig2_scenario(controller, T, short, k_max=395.0),
            f"{controller} fig2 q_d, sigma_d 132..395, T = {T * 1e3:g} ms, {short:g} s")


def panda() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from shared import direct_plant

    from vsc.control import CoupledSampledDataController
    from vsc.control.sampling import compute_elastic_modes
    from vsc.references.analytic import Constant
    from vsc.simulation.analysis import closed_loop_poles

    plant = direct_plant("panda")
    q = [0.6, -0.3, 0.4, -1.8, 0.3, 1.9, 0.3]
    k = [1500.0] * 4 + [500.0] * 3
    modes = compute_elastic_modes(plant, q, k)
    print("omega [rad/s]", np.round(modes.frequencies[0], 1), "decay [1/s]",
          np.round(modes.decay_rates[0], 3))
    w = modes.frequencies[0, 0]
    for frac in (0.5, 0.8, 0.95, 1.0, 1.05):
        T = 2 * math.pi * frac / w
        law = CoupledSampledDataController(plant, Constant(q), Constant(k), T)
        r = closed_loop_poles(plant, law, control_period=T, substeps=max(4, int(T / 2.5e-4)))
        print(f"wT/2pi = {frac:.2f} (T = {T * 1e3:.2f} ms): max |K| "
              f"{np.abs(law.design(0.0).gain).max():.3g}, slowest {r.slowest_rate:.2f} 1/s")


def main() -> None:
    """Run one row."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("row", choices=["setpoint", "fig2", "coupled", "panda"])
    parser.add_argument("--unchecked", action="store_true",
                        help="run without the pre-flight check (what it refuses)")
    args = parser.parse_args()
    if args.row == "setpoint":
        setpoint()
    elif args.row == "fig2":
        fig2("sampled_data_per_joint", args.unchecked)
    elif args.row == "coupled":
        fig2("sampled_data", args.unchecked)
    else:
        panda()


if __name__ == "__main__":
    main()
