"""The numbers of issue 19 for rigid joints (panda_mixed), one row per case.

Usage: ``PYTHONPATH=. python scripts/mixed_numbers.py [ROW ...]`` with ROW among
``linearization computed_torque runs step`` (default: all; about a minute warm; the first
run after an edit of vsc/ compiles the kernels).

Rows (each with its bound; the script exits 1 if one is missed):

- ``linearization``: panda_mixed's dynamic FL at 20 random states and times: the largest
  |q̈_r − v_r| (rigid joints) and |q⁽⁴⁾_e − v_e| (the others), relative to max(1, |v|),
  from the plant's own equations (the oracle of tests/test_rigid.py);
- ``runs``: tracking: the bundled 5 s panda_mixed run (compiled) from x_d(0): max |q − q_d| and
  max |σ − σ_d| on the variable joints;
  decoupling: the same run with other stiffness steps (σ_d of joints 1–4 moved by
  −300 N m/rad at every level): max |Δq| between the two runs;
- ``computed_torque``: an all-rigid Panda under static FL at 20 random states: max relative
  error of the law against ``pin.rnea(q, q̇, q̈_d + K_d ė + K_p e) + D q̇`` and of the
  plant's q̈ against ``pin.aba``;
- ``step``: the compiled dynamic-FL control step (``CompiledControlStep.evaluate``) of
  panda_mixed against the all-variable panda scenario's: the median over 61 interleaved
  rounds of 2,000 warm calls each of the per-round time ratio, in thread CPU time, with
  its 10th-90th percentiles (:func:`step_ratio`). (``runs`` prints the two 5 s runs' wall
  time.)
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from test_rigid import closed_loop_outputs, random_state  # noqa: E402

from vsc.control import StaticFeedbackLinearization  # noqa: E402
from vsc.model import VariableStiffnessArm  # noqa: E402
from vsc.scenario import Scenario, load_scenario  # noqa: E402
from vsc.simulation import simulate  # noqa: E402
from vsc.simulation.compiled import compiled_control_step  # noqa: E402
from vsc.stiffness import PerJointStiffness, RigidJoint  # noqa: E402

ROWS: list[tuple[str, str, float, float]] = []


def row(case: str, what: str, value: float, bound: float) -> None:
    ROWS.append((case, what, value, bound))
    ok = "ok" if value <= bound else "MISSED"
    print(f"| {case} | {what} | {value:.3g} | ≤ {bound:g} | {ok} |", flush=True)


def linearization() -> None:
    plant, controller, _, _ = load_scenario("panda_mixed").build()
    rng = np.random.default_rng(0)
    rigid = plant.rigid
    worst_r = worst_e = 0.0
    for _ in range(20):
        x = random_state(plant, rng)
        t = float(rng.uniform(0.0, 5.0))
        _, _, v, ddq, d3q, d4q = closed_loop_outputs(plant, controller, t, x)
        qd = controller.q_ref.evaluate(t, 4)
        z = np.stack([x[:7], x[7:14], ddq, d3q])
        v_e = qd[4] + np.einsum("ij,ji->i", controller.gains.position, qd[:4] - z)
        worst_r = max(worst_r, np.max(np.abs(ddq - v)[rigid]) / max(1.0, np.abs(v).max()))
        worst_e = max(worst_e, np.max(np.abs(d4q - v_e)[~rigid]) / max(1.0, np.abs(v_e).max()))
    row("panda_mixed, dynamic FL", "q̈_r − v_r (rigid), relative", worst_r, 1e-8)
    row("panda_mixed, dynamic FL", "q⁽⁴⁾_e − v_e (others), relative", worst_e, 1e-8)


def runs() -> None:
    scenario = load_scenario("panda_mixed")
    plant, controller, x0, options = scenario.build()
    start = time.perf_counter()
    run = simulate(plant, controller, x0=x0, **options)
    wall_mixed = time.perf_counter() - start
    variable = ~plant.rigid
    row("panda_mixed tracking (5 s, compiled)", "max |q − q_d| [rad]",
        float(np.max(np.abs(run.q - run.q_des))), 1e-8)
    row("panda_mixed tracking (5 s, compiled)", "max |σ − σ_d| [N m/rad], joints 1-4",
        float(np.max(np.abs(run.k - run.k_des)[:, variable])), 1e-6)
    data = dict(scenario.data)
    k = dict(data["references"]["k"])
    k["initial"] = [v - 300.0 if i < 4 else v for i, v in enumerate(k["initial"])]
    k["steps"] = [[t, [v - 300.0 if i < 4 else v for i, v in enumerate(level)]]
                  for t, level in k["steps"]]
    data["references"] = {**data["references"], "k": k}
    other = Scenario.from_dict(data)
    plant2, controller2, x02, options2 = other.build()
    run2 = simulate(plant2, controller2, x0=x02, **options2)
    assert np.max(np.abs(run2.k_des - run.k_des)[:, variable]) > 299.0
    row("decoupling on panda_mixed (5 s)", "max |Δq| for σ_d − 300 N m/rad [rad]",
        float(np.max(np.abs(run2.q - run.q))), 1e-8)
    panda = load_scenario("panda")
    p_plant, p_controller, p_x0, p_options = panda.build()
    start = time.perf_counter()
    simulate(p_plant, p_controller, x0=p_x0, **p_options)
    wall_panda = time.perf_counter() - start
    print(f"5 s runs (compiled, wall incl. the Python logging): panda {wall_panda:.3f} s, "
          f"panda_mixed {wall_mixed:.3f} s")


def step() -> None:
    steps = []
    for name in ("panda", "panda_mixed"):
        plant_, controller_, x0_, _ = load_scenario(name).build()
        step_ = compiled_control_step(plant_, controller_)
        qd, kd = controller_.reference_derivatives(1.3)
        step_.evaluate(x0_, qd, kd)
        steps.append((step_, x0_, qd, kd))
    ratio, spread, times = step_ratio(steps)
    print(f"compiled dynamic-FL step (evaluate, thread CPU time, median of {ROUNDS} interleaved "
          f"rounds x {CALLS} calls): panda {times[0]:.2f} µs, panda_mixed {times[1]:.2f} µs; "
          f"ratio per round p10-p90 {spread[0]:.3f}-{spread[1]:.3f}")
    row("compiled step, panda_mixed vs panda", "time ratio (mixed / all-variable), median",
        ratio, 1.0)


#: Rounds and calls per round of :func:`step_ratio`.
ROUNDS, CALLS = 61, 2000


def step_ratio(steps: list) -> tuple[float, tuple[float, float], tuple[float, float]]:
    """The median time ratio of two compiled steps, with its spread (as scripts/bench.py).

    Each round times ``CALLS`` warm calls of each step back to back (alternating which goes
    first), so both see the same load; the time is the thread's CPU time
    (``time.thread_time_ns``: a shared machine's other processes do not count, only what
    they do to the caches). The ratio of each round is one sample; the row reports their
    median and the 10th-90th percentiles.

    Returns:
        ``(median ratio, (p10, p90), (median µs of step 0, of step 1))``.
    """
    samples: list[list[float]] = [[], []]
    for r in range(ROUNDS):
        for j in ((0, 1) if r % 2 == 0 else (1, 0)):  # alternate which goes first
            step, x0_, qd, kd = steps[j]
            t0 = time.thread_time_ns()
            for _ in range(CALLS):
                step.evaluate(x0_, qd, kd)
            samples[j].append((time.thread_time_ns() - t0) / CALLS / 1000)
    ratios = np.array(samples[1]) / np.array(samples[0])
    p10, p50, p90 = np.quantile(ratios, [0.1, 0.5, 0.9])
    return float(p50), (float(p10), float(p90)), (float(np.median(samples[0])),
                                                  float(np.median(samples[1])))


def computed_torque() -> None:
    plant = load_scenario("panda").build_plant()
    params = plant.params
    rigid = VariableStiffnessArm(plant.arm, PerJointStiffness.of([RigidJoint()] * 7), params)
    q_ref = load_scenario("panda").build()[1].q_ref
    controller = StaticFeedbackLinearization(rigid, q_ref, None)
    pm = plant.arm.model.copy()
    pm.armature = np.array(pm.armature) + params.motor_inertia
    data = pm.createData()
    D = params.link_damping + params.motor_damping
    kp, kd = controller.gains.rigid_position().T
    rng = np.random.default_rng(1)
    err_law = err_aba = 0.0
    for _ in range(20):
        x = np.concatenate([rng.uniform(-1.5, 1.5, 7), rng.normal(0, 1, 7), np.zeros(28)])
        t = float(rng.uniform(0.0, 5.0))
        q, dq = x[:7], x[7:14]
        qd = q_ref.evaluate(t, 2)
        tau = pin.rnea(pm, data, q, dq, qd[2] + kd * (qd[1] - dq) + kp * (qd[0] - q)) + D * dq
        u = controller(t, x)
        err_law = max(err_law, np.max(np.abs(u[:7] - tau)) / np.max(np.abs(tau)))
        ddq = pin.aba(pm, data, q, dq, u[:7] - D * dq)
        field = rigid.derivative(t, x, u)[7:14]
        err_aba = max(err_aba, np.max(np.abs(field - ddq)) / max(1.0, np.max(np.abs(ddq))))
    row("all-rigid Panda, static FL", "law vs pin.rnea computed torque, relative", err_law,
        1e-12)
    row("all-rigid Panda", "plant q̈ vs pin.aba, relative", err_aba, 1e-12)


#: The rows by name (``python scripts/mixed_numbers.py [ROW ...]``; default: all).
SECTIONS = {"linearization": linearization, "computed_torque": computed_torque,
            "runs": runs, "step": step}


def main(argv: list[str] | None = None) -> int:
    names = list(SECTIONS) if not argv else argv
    unknown = [name for name in names if name not in SECTIONS]
    if unknown:
        print(f"mixed_numbers: unknown row(s) {unknown}: choose from {list(SECTIONS)}",
              file=sys.stderr)
        return 2
    print("| case | quantity | value | bound | |\n|---|---|---|---|---|")
    for name in names:
        SECTIONS[name]()
    return 0 if all(v <= b for _, _, v, b in ROWS) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
