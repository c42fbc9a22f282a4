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

Then (issue 10 §3) it measures the paper's law honestly, side by side with the other
controllers (:data:`CONFIGURATIONS`: paper DFL continuous and with a zero-order hold at
1/4/10 kHz, the motor-PD baseline, the per-joint and the coupled sampled-data
controllers at 1/4 kHz: ``fig2_digital_per_joint`` and ``fig2_digital``), each on the
nominal arm, with the plant's motor inertia ×0.9 and ×1.1, its link masses and inertias
×0.9 and ×1.1 (:func:`vsc.model.perturbed_plant`; the controller keeps the nominal
model), and from a start with links and motors displaced by 0.05 rad.
A run that diverges or raises is a cell that says so. Then the robustness margin of the
continuous law: the smallest motor-inertia and link-mass errors, each direction, that
make it lose tracking (max |q − q_d| > 1e-2 rad over the run), by bisection.

Writes ``DIR/results.npz``, ``DIR/fig2.png`` (the four panels of Fig. 2),
``DIR/comparison.png`` (the errors of the displaced start) and ``DIR/robustness.md``
(the robustness tables); exits with status 1 if a check fails.

Usage::

    python scripts/reproduce_fig2.py --out out/fig2 [--duration 12]
    python scripts/reproduce_fig2.py --out out/fig2 --robustness-only   # only the tables
"""

from __future__ import annotations

import argparse
import copy
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vsc.control import initial_state
from vsc.control.error_dynamics import predicted_errors
from vsc.control.linearization import Linearizer
from vsc.exceptions import ScenarioError, SimulationDivergedError, VscError
from vsc.scenario import Scenario, bundled_scenarios, load_scenario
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


# ------------------------------------------------------------------ robustness (issue 10)
#: Tracking is lost when max |q − q_d| over the run exceeds this [rad] (the margin search).
LOST = 1e-2
#: Control is lost when max |q − q_d| exceeds this [rad] or the run diverges.
OUT_OF_CONTROL = 1.0
#: RK4 step of every robustness run [s]: resolves the elastic modes (~1200 rad/s) that
#: model error leaves uncancelled, also for the continuous law.
ROBUST_DT = 2.5e-4
#: RK4 step of the margin search [s] (continuous law; its final bracket is re-checked
#: with :data:`ROBUST_DT`).
SEARCH_DT = 1e-3
#: Logging interval of the robustness runs [s].
ROBUST_SAMPLE = 1e-3
#: A state beyond this bound counts as diverged (the run stops there).
ROBUST_BOUND = 1e6
#: The displaced start: links and motors moved by this much [rad] (same spring deflection).
DISPLACEMENT = 0.05


@dataclass(frozen=True)
class Configuration:
    """One controller setting of the robustness table.

    Attributes:
        label: The row's name.
        scenario: The bundled scenario it starts from (the fig2 references).
        simulation: ``[simulation]`` values replaced (e.g. ``control_period``).
        controller: With the fallback, a ``[controller]`` table replacing its own
            (e.g. ``{"type": "sampled_data"}`` on ``fig2_sampled``).
        fallback: A bundled scenario to use instead when ``scenario`` does not exist.
    """

    label: str
    scenario: str
    simulation: dict[str, Any] = field(default_factory=dict)
    controller: dict[str, Any] | None = None
    fallback: str | None = None


#: The rows of the table: adding a controller is one entry.
CONFIGURATIONS: tuple[Configuration, ...] = (
    Configuration("paper DFL, continuous", "fig2"),
    Configuration("paper DFL, ZOH 1 kHz", "fig2_sampled", {"control_period": 1e-3}),
    Configuration("paper DFL, ZOH 4 kHz", "fig2_sampled", {"control_period": 2.5e-4}),
    Configuration("paper DFL, ZOH 10 kHz", "fig2_sampled", {"control_period": 1e-4}),
    Configuration("motor PD + feedforward, 1 kHz", "fig2_baseline", {"control_period": 1e-3}),
    Configuration("sampled-data per joint, 1 kHz", "fig2_digital_per_joint",
                  {"control_period": 1e-3}, {"type": "sampled_data_per_joint"},
                  fallback="fig2_sampled"),
    Configuration("sampled-data per joint, 4 kHz", "fig2_digital_per_joint",
                  {"control_period": 2.5e-4}, {"type": "sampled_data_per_joint"},
                  fallback="fig2_sampled"),
    Configuration("sampled-data coupled, 1 kHz", "fig2_digital", {"control_period": 1e-3},
                  {"type": "sampled_data"}, fallback="fig2_sampled"),
    Configuration("sampled-data coupled, 4 kHz", "fig2_digital", {"control_period": 2.5e-4},
                  {"type": "sampled_data"}, fallback="fig2_sampled"),
)

#: The columns: ``(label, [plant] factors, displaced start)``.
CASES: tuple[tuple[str, dict[str, Any], bool], ...] = (
    ("nominal", {}, False),
    ("motor inertia ×0.9", {"motor_inertia": 0.9}, False),
    ("motor inertia ×1.1", {"motor_inertia": 1.1}, False),
    ("link masses ×0.9", {"link_mass": 0.9}, False),
    ("link masses ×1.1", {"link_mass": 1.1}, False),
    ("displaced 0.05 rad", {}, True),
)


@dataclass
class Cell:
    """One run of the table: its errors, or why there are none.

    Attributes:
        q: max |q − q_d| [rad] over the run (NaN on failure).
        k: max |k − k_d| [N m/rad] (NaN on failure).
        q_late: max |q − q_d| [rad] after 2 s.
        failure: What stopped the run ("diverged at 4.1 s", ...), or "".
        wall: Wall time [s].
    """

    q: float = math.nan
    k: float = math.nan
    q_late: float = math.nan
    failure: str = ""
    wall: float = 0.0

    def text(self) -> str:
        """The cell of the side-by-side table."""
        if self.failure:
            return self.failure
        return f"{self.q:.2e} / {self.k:.2e}"


def configuration_scenario(config: Configuration, duration: float | None) -> Scenario:
    """The scenario of a configuration (raises ScenarioError if vsc cannot build it)."""
    name, controller = config.scenario, None
    if name not in bundled_scenarios():
        if config.fallback is None:
            raise ScenarioError(name, "no such bundled scenario")
        name, controller = config.fallback, config.controller
    data = copy.deepcopy(load_scenario(name).data)
    if controller is not None:
        data["controller"] = dict(controller)
    data.setdefault("simulation", {}).update(config.simulation)
    data["simulation"].update(dt=ROBUST_DT, sample_period=ROBUST_SAMPLE)
    if duration is not None:
        data["simulation"]["duration"] = float(duration)
    data.get("initial", {}).pop("perturbation", None)  # every start is chosen below
    return Scenario.from_dict(data, path=bundled_scenarios()[name])


def _simulate_until(plant: Any, controller: Any, x0: np.ndarray, sim: dict[str, Any],
                    stop_above: float | None) -> Any:
    """simulate(); with ``stop_above``, in 1 s pieces, stopping once max |q − q_d| exceeds it.

    The pieces continue from the last logged state at the next start time: the same RK4
    grid and control instants as one run, so the errors are the same as far as it goes.
    """
    if stop_above is None:
        return simulate(plant, controller, x0=x0, bound=ROBUST_BOUND, backend="compiled",
                        **sim)
    duration = float(sim.pop("duration"))
    t0, x, pieces = 0.0, x0, []
    while t0 < duration - 1e-12:
        piece = min(1.0, duration - t0)
        res = simulate(plant, controller, duration=piece, x0=x, t0=t0, bound=ROBUST_BOUND,
                       backend="compiled", **sim)
        pieces.append(res)
        if max_errors(res)[0] > stop_above:
            break
        x = np.concatenate([getattr(res, name)[-1] for name in (
            "q", "dq", "theta", "dtheta", "s", "ds")])
        t0 += piece
    return _Joined(pieces)


class _Joined:
    """The logged q, q_d, k, k_d, t of consecutive pieces of a run."""

    def __init__(self, pieces: list[Any]):
        for name in ("t", "q", "q_des", "k", "k_des"):
            setattr(self, name, np.concatenate([getattr(p, name) for p in pieces]))


def measure(scenario: Scenario, factors: dict[str, Any], displaced: bool,
            stop_above: float | None = None) -> Cell:
    """Run one cell: the scenario's controller on its arm perturbed by ``factors``.

    The start is x_d(0) of the simulated arm (the exact tracking state), or the nominal
    x_d(0) with links and motors displaced by :data:`DISPLACEMENT`. With ``stop_above``
    the run stops once max |q − q_d| exceeds it [rad] (for the margin search).
    """
    start = time.perf_counter()
    cell = Cell()
    try:
        plant, controller, _, sim = scenario.with_plant(**factors).build()
        x0 = initial_state(plant, controller.q_ref, controller.k_ref, 0.0)
        if displaced:
            n = plant.n
            x0[:n] += DISPLACEMENT
            x0[2 * n:3 * n] += DISPLACEMENT
        res = _simulate_until(plant, controller, x0, sim, stop_above)
    except SimulationDivergedError as exc:
        cell.failure = f"diverged at {exc.time:.3g} s"
    except VscError as exc:
        when = getattr(exc, "time", None)
        at = f" at {when:.3g} s" if isinstance(when, float) and math.isfinite(when) else ""
        cell.failure = f"{type(exc).__name__}{at}"
    else:
        eq, ek = max_errors(res)
        late = res.t >= 2.0
        cell.q, cell.k = eq, ek
        if late.any():
            cell.q_late = float(np.nanmax(np.abs(res.q[late] - res.q_des[late])))
    cell.wall = time.perf_counter() - start
    return cell


def robustness_table(duration: float | None) -> tuple[list[str], list[list[Cell]]]:
    """Every configuration × case; rows whose controller vsc lacks are marked n/a."""
    labels, rows = [], []
    for config in CONFIGURATIONS:
        labels.append(config.label)
        try:
            scenario = configuration_scenario(config, duration)
        except ScenarioError as exc:
            reason = "n/a (not in this vsc)" if "controller.type" in str(exc) else "n/a"
            rows.append([Cell(failure=reason) for _ in CASES])
            continue
        rows.append([measure(scenario, factors, displaced)
                     for _, factors, displaced in CASES])
    return labels, rows


def loses_tracking(scenario: Scenario, key: str, factor: float, threshold: float = LOST
                   ) -> bool:
    """Whether the plant with ``key`` scaled by ``factor`` loses tracking (> threshold)."""
    cell = measure(scenario, {key: factor}, False, stop_above=threshold)
    return bool(cell.failure) or not cell.q <= threshold


def margin(scenario: Scenario, key: str, sign: float, threshold: float = LOST,
           smallest: float = 1e-6, largest: float = 0.5,
           ratio: float = 1.02) -> tuple[float, float]:
    """Bisection for the smallest relative error e with ``key`` ×(1 + sign e) losing tracking.

    The search is geometric (the margins span decades): it keeps tracking at ``low``,
    losing it at ``high``, and halves log(high/low) until high/low < ``ratio``.

    Returns:
        ``(low, high)``; ``(largest, inf)`` when even ``largest`` keeps tracking,
        ``(0, smallest)`` when ``smallest`` already loses it.
    """
    low, high = smallest, largest
    if not loses_tracking(scenario, key, 1.0 + sign * high, threshold):
        return largest, math.inf
    if loses_tracking(scenario, key, 1.0 + sign * low, threshold):
        return 0.0, smallest
    while high / low > ratio:
        middle = math.sqrt(low * high)
        if loses_tracking(scenario, key, 1.0 + sign * middle, threshold):
            high = middle
        else:
            low = middle
    return low, high


def _percent(value: float) -> str:
    """A relative error as a signed percentage with 2 significant digits."""
    return f"{value * 100:+.3g} %".replace("-", "−")


def robustness_markdown(labels: list[str], rows: list[list[Cell]],
                        margins: list[tuple[str, float, list[tuple[float, float]]]],
                        duration: float) -> str:
    """The tables as Markdown (for README / docs/robustness.md)."""
    lines = [f"Table I arm, fig2 references, {duration:g} s, compiled backend, RK4 step "
             f"{ROBUST_DT:g} s. Each cell: max |q − q_d| [rad] / max |k − k_d| [N m/rad] "
             "over the run; the controller always keeps the nominal model.", "",
             "| controller | " + " | ".join(c[0] for c in CASES) + " |",
             "|---|" + "---|" * len(CASES)]
    for label, cells in zip(labels, rows):
        lines.append(f"| {label} | " + " | ".join(c.text() for c in cells) + " |")
    lines += ["", "max |q − q_d| [rad] after 2 s:", "",
              "| controller | " + " | ".join(c[0] for c in CASES) + " |",
              "|---|" + "---|" * len(CASES)]
    for label, cells in zip(labels, rows):
        lines.append(f"| {label} | " + " | ".join(
            c.failure if c.failure else f"{c.q_late:.2e}" for c in cells) + " |")
    lines += ["", "Robustness margin of the paper's continuous DFL: the smallest plant error "
              f"(the model nominal) that loses tracking (max |q − q_d| > {LOST:g} rad over "
              f"{duration:g} s) and control (> {OUT_OF_CONTROL:g} rad, or divergence), by "
              "bisection to 2 %:", "",
              f"| plant parameter | tracks (≤ {LOST:g} rad) at | loses tracking at | "
              f"in control (≤ {OUT_OF_CONTROL:g} rad) at | loses control at |",
              "|---|---|---|---|---|"]
    for label, sign, found in margins:
        cells = []
        for low, high in found:
            cells += [_percent(sign * low),
                      "not within 50 %" if math.isinf(high) else _percent(sign * high)]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def run_robustness(out: Path, duration: float | None) -> None:
    """Measure the tables and the margins, print them and write ``out/robustness.md``."""
    start = time.perf_counter()
    labels, rows = robustness_table(duration)
    continuous = configuration_scenario(CONFIGURATIONS[0], duration)
    search = continuous.with_simulation(dt=SEARCH_DT)
    margins, unconfirmed = [], []
    for label, key, sign in (("motor inertia, below", "motor_inertia", -1.0),
                             ("motor inertia, above", "motor_inertia", 1.0),
                             ("link masses and inertias, below", "link_mass", -1.0),
                             ("link masses and inertias, above", "link_mass", 1.0)):
        found = []
        for threshold in (LOST, OUT_OF_CONTROL):
            low, high = margin(search, key, sign, threshold)
            # the bracket must hold with the table's finer step too
            for e, lost in ((low, False), (high, True)):
                if 0.0 < e < math.inf and loses_tracking(
                        continuous, key, 1.0 + sign * e, threshold) != lost:
                    unconfirmed.append(f"{label}, {threshold:g} rad, {sign * e:+.3g}")
            found.append((low, high))
        margins.append((label, sign, found))
    text = robustness_markdown(labels, rows, margins,
                               float(continuous.simulation["duration"]))
    if unconfirmed:
        text += ("\nNot confirmed with the step " f"{ROBUST_DT:g} s: "
                 + "; ".join(unconfirmed) + "\n")
    print("\nrobustness (issue 10 §3)\n")
    print(text)
    print(f"(robustness runs: {time.perf_counter() - start:.0f} s wall)")
    (out / "robustness.md").write_text(text, encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    """Run the reproduction; return 0 if every check passes."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True,
                        help="output folder (a rerun replaces the files this script writes "
                             "there)")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated time [s] (default: the scenario's, 12 s)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--robustness-only", action="store_true",
                        help="only the robustness tables and margins")
    parser.add_argument("--no-robustness", action="store_true",
                        help="skip the robustness tables and margins")
    args = parser.parse_args(argv)
    progress = not args.no_progress
    args.out.mkdir(parents=True, exist_ok=True)
    if args.robustness_only:
        run_robustness(args.out, args.duration)
        return 0

    fig2 = scenario_variant(load_scenario("fig2"), args.duration)
    print(f"Fig. 2 scenario: {fig2.description}")
    results, plant, ctrl = run(fig2, progress=progress)
    results.save(args.out / "results.npz", overwrite=True)  # --out is this script's folder
    plot_fig2(results, args.out / "fig2.png", overwrite=True)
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
                    args.out / "comparison.png", overwrite=True)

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
    if not args.no_robustness:
        run_robustness(args.out, args.duration)
    print(f"\nwrote {args.out / 'results.npz'}, {args.out / 'fig2.png'}, "
          f"{args.out / 'comparison.png'}"
          + ("" if args.no_robustness else f", {args.out / 'robustness.md'}"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
