"""Issue 17's rows of the online payload estimation (``[controller] adapt = ["payload"]``).

Each row runs the coupled digital controller (``sampled_data``) on the nominal model of a
bundled scenario while the simulated plant carries a payload, once without and once with
the online estimator; it prints the estimated mass against the truth, the largest
position error over the row's tail and the wall time (the adaptive runs take the Python
loop, the nominal ones the compiled one).

Usage: ``python scripts/adaptive_numbers.py ROW [--duration S]`` with ROW one of

- ``fig2_payload``: fig2_digital (12 s), 0.5 kg at (0.3, 0, 0) of the last joint's frame;
  bound: mass within 2 %, max |q − q_d| ≤ 1e-5 rad over t ≥ 6 s;
- ``panda_payload``: panda_digital (5 s), 1 kg at (0, 0, 0.107); bound: mass within 5 %,
  ≤ 1e-4 rad over t ≥ 3 s;
- ``encoders``: the ``fig2_payload`` row with 2^16-count encoders, velocity "none" (the
  controller's observer estimates q̇, θ̇, ṡ) and one sample of delay; bound: mass within
  5 %, ≤ 3e-4 rad over t ≥ 6 s;
- ``hold``: the two-link arm moves for 2 s (rest-to-rest polynomials), then holds a
  constant reference (60 s by default) with 2^16-count encoders and difference
  velocities, 0.5 kg payload: the estimate's change over the hold (bound ≤ 1 %);
- ``hold_nominal``: a constant reference from the start (the hold's pose, 60 s), the
  same encoders, no payload and no model error: the estimated mass's range (relative to
  the last link's mass);
- ``noise``: the hold with a stiffness sensor noise of 0.5 N m/rad: the estimates' range;
- ``fig2_links_0.9``, ``fig2_links_1.1``: fig2_digital (12 s) on links whose masses and
  inertias are ×0.9 / ×1.1 (``[plant] link_mass``), ``adapt = ["link_inertia"]``; bound
  max |q − q_d| ≤ 1e-5 rad over t ≥ 6 s;
- ``fig2_motor``: fig2_digital (12 s), motor inertia ×1.1, ``adapt = ["motor_inertia"]``:
  B within 1 %, the tail error against the nominal model's;
- ``panda_links``: panda_digital (3 s), link factors ×1.1 ×0.9 ×1.05 ×0.95 ×1.1 ×0.9 ×1.2,
  ``adapt = ["link_inertia"]``;
- ``fig2_payload_links``: fig2_digital (12 s), 0.5 kg at (0.3, 0, 0) on ×1.1 links,
  ``adapt = ["payload", "link_inertia"]``; ``fig2_nopayload_links``: the same without
  the payload (the estimator looks for one that is not there);
- ``hold_all``: the ``hold_nominal`` run with ``adapt = ["link_inertia",
  "motor_inertia"]``: each estimate's change over the 60 s (bound ≤ 1 %);
- ``study_light``, ``study_light_0.25``: the ``adaptive`` study's ×0.8 cells (links
  ×0.8 unloaded / with 0.25 kg at the tip, 4 s), both arms with the study's controller
  settings (its weights; the adaptive one its ``adapt_*``): the tail error over t ≥ 2 s
  (the study's q_settled) and the estimates;
- ``study_poles``: the ``adaptive`` study's grid (link mass ×0.8/1/1.2 × payload
  0/0.25/0.5 kg at (0.3, 0, 0)): the eigenvalues of the closed loop (the true, perturbed
  plant and the coupled digital controller, :func:`vsc.simulation.analysis.closed_loop_poles`)
  at 5 instants of the fig2 references and 5 random ones in [0, 4] s, for the study's
  weights and the default ones, each designed on the nominal model and on the converged
  estimate (the model with the plant's link factors and payload); prints the largest
  real part s = ln z / T [1/s] per cell and the smallest damping ratio of the
  motor–spring modes (|Im s| > 500 1/s);
- ``cost``: the Python cost of one control step on the Panda (panda_digital's states, 1 kg
  at the flange), with and without the estimator: the estimator's update, the model
  rebuild and the whole law (its on-demand grid designs included).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from vsc.control import CoupledSampledDataController, initial_state
from vsc.model import perturbed_plant
from vsc.references.factory import reference_from_dict
from vsc.scenario import load_scenario
from vsc.simulation import simulate

ROWS = {
    "fig2_payload": dict(scenario="fig2_digital", duration=12.0, payload=0.5,
                         position=[0.3, 0.0, 0.0], tail=6.0, mass_tol=0.02, q_tol=1e-5),
    "panda_payload": dict(scenario="panda_digital", duration=5.0, payload=1.0,
                          position=[0.0, 0.0, 0.107], tail=3.0, mass_tol=0.05, q_tol=1e-4),
    "encoders": dict(scenario="fig2_digital", duration=12.0, payload=0.5,
                     position=[0.3, 0.0, 0.0], tail=6.0, mass_tol=0.05, q_tol=3e-4,
                     sensing={"encoder_counts": 2 ** 16, "velocity": "none", "delay": 1}),
    "hold": dict(scenario="fig2_digital", duration=62.0, payload=0.5,
                 position=[0.3, 0.0, 0.0], tail=2.0, hold=True,
                 sensing={"encoder_counts": 2 ** 16, "velocity": "difference"}),
    "hold_nominal": dict(scenario="fig2_digital", duration=60.0, payload=0.0,
                         position=None, tail=0.0, hold=True, constant=True,
                         sensing={"encoder_counts": 2 ** 16, "velocity": "difference"}),
    # issue 17's link_inertia / motor_inertia rows (adapt names the estimated groups)
    "fig2_links_0.9": dict(scenario="fig2_digital", duration=12.0, payload=0.0, position=None,
                           plant={"link_mass": 0.9}, adapt=["link_inertia"], tail=6.0,
                           q_tol=1e-5),
    "fig2_links_1.1": dict(scenario="fig2_digital", duration=12.0, payload=0.0, position=None,
                           plant={"link_mass": 1.1}, adapt=["link_inertia"], tail=6.0,
                           q_tol=1e-5),
    "fig2_motor": dict(scenario="fig2_digital", duration=12.0, payload=0.0, position=None,
                       plant={"motor_inertia": 1.1}, adapt=["motor_inertia"], tail=6.0),
    "panda_links": dict(scenario="panda_digital", duration=3.0, payload=0.0, position=None,
                        plant={"link_mass": [1.1, 0.9, 1.05, 0.95, 1.1, 0.9, 1.2]},
                        adapt=["link_inertia"], tail=2.0),
    "fig2_payload_links": dict(scenario="fig2_digital", duration=12.0, payload=0.5,
                               position=[0.3, 0.0, 0.0], plant={"link_mass": 1.1},
                               adapt=["payload", "link_inertia"], tail=6.0, q_tol=1e-5),
    "fig2_nopayload_links": dict(scenario="fig2_digital", duration=12.0, payload=0.0,
                                 position=None, plant={"link_mass": 1.1},
                                 adapt=["payload", "link_inertia"], tail=6.0, q_tol=1e-5),
    "hold_all": dict(scenario="fig2_digital", duration=60.0, payload=0.0, position=None,
                     tail=0.0, hold=True, constant=True, adapt=["link_inertia",
                                                              "motor_inertia"],
                     sensing={"encoder_counts": 2 ** 16, "velocity": "difference"}),
    # the adaptive study's critical cells (vsc/studies/adaptive.toml: both arms with the
    # motor angle weighted, the adaptive one with the study's adapt_* settings)
    "study_light": dict(scenario="fig2_digital", duration=4.0, payload=0.0, position=None,
                        plant={"link_mass": 0.8}, adapt=["payload", "link_inertia"],
                        tail=2.0, study=True),
    "study_light_0.25": dict(scenario="fig2_digital", duration=4.0, payload=0.25,
                             position=[0.3, 0.0, 0.0], plant={"link_mass": 0.8},
                             adapt=["payload", "link_inertia"], tail=2.0, study=True),
    "noise": dict(scenario="fig2_digital", duration=22.0, payload=0.5,
                  position=[0.3, 0.0, 0.0], tail=2.0, hold=True,
                  sensing={"encoder_counts": 2 ** 16, "velocity": "difference",
                           "stiffness_noise": 0.5, "seed": 1}),
}

#: The hold rows' reference: two rest-to-rest moves in [0, 2] s, then constant.
HOLD_Q = [{"type": "sum", "terms": [
    {"type": "polynomial", "start": 0.0, "end": 0.6, "t0": 0.0, "t1": 1.0},
    {"type": "polynomial", "start": 0.0, "end": -0.3, "t0": 1.0, "t1": 2.0}]},
    {"type": "sum", "terms": [
        {"type": "polynomial", "start": 0.0, "end": -0.5, "t0": 0.0, "t1": 1.0},
        {"type": "polynomial", "start": 0.0, "end": 0.8, "t0": 1.0, "t1": 2.0}]}]
HOLD_K = {"type": "constant", "value": [60.0, 60.0]}


def run(row: str, duration: float | None = None, adapt: bool = True) -> dict:
    """One run of a row: the errors, the estimates and the wall time."""
    spec = ROWS[row]
    _, ctrl, _, opts = load_scenario(spec["scenario"]).build()
    nominal = ctrl.plant
    q_ref, k_ref = ctrl.q_ref, ctrl.k_ref
    if spec.get("hold"):
        from vsc.references.composite import Stack

        q_ref = Stack([reference_from_dict(d) for d in HOLD_Q])
        k_ref = reference_from_dict(HOLD_K)
        if spec.get("constant"):
            q_ref = reference_from_dict({"type": "constant", "value": [0.3, 0.3]})
    T = opts.get("control_period", 1e-3)
    options: dict = {}
    if spec.get("study"):  # the study's arms: its weights, and its adapt_* settings
        nominal_arm, adaptive_arm = study_arms()
        options = dict(adaptive_arm if adapt else nominal_arm)
        for key in ("type", "adapt", "decay_rate", "stiffness_gains"):
            options.pop(key, None)
    law = CoupledSampledDataController(nominal, q_ref, k_ref, T,
                                       adapt=spec.get("adapt", ["payload"]) if adapt else (),
                                       **options)
    plant = (perturbed_plant(nominal, payload=spec["payload"],
                             payload_position=spec["position"], **spec.get("plant", {}))
             if spec["payload"] > 0 else perturbed_plant(nominal, **spec.get("plant", {})))
    x0 = initial_state(nominal, q_ref, k_ref, 0.0)
    start = time.perf_counter()
    res = simulate(plant, law, duration=duration or spec["duration"], x0=x0, mode="sampled",
                   control_period=T, dt=2.5e-4, sample_period=T, backend="auto",
                   sensing=spec.get("sensing"))
    wall = time.perf_counter() - start
    err = np.max(np.abs(res.q - res.q_des), axis=1)
    tail = res.t >= spec["tail"]
    tail_err = float(err[tail].max()) if tail.any() else math.nan
    out = {"t": res.t, "err": err, "tail_err": tail_err, "wall": wall,
           "backend": res.meta["backend"], "samples": res.t.size, "estimates": res.estimates,
           "results": res}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("row", choices=sorted(ROWS) + ["cost", "study_poles"])
    parser.add_argument("--duration", type=float, default=None)
    parser.add_argument("--no-baseline", action="store_true",
                        help="skip the non-adaptive run")
    parser.add_argument("--plot", default=None,
                        help="write the adaptive run's Fig. 2 panels with the estimates here")
    args = parser.parse_args()
    if args.row == "cost":
        cost(args.duration or 1.0)
        return
    if args.row == "study_poles":
        study_poles()
        return
    spec = ROWS[args.row]
    if not spec.get("hold") and not args.no_baseline:
        base = run(args.row, args.duration, adapt=False)
        print(f"{args.row} nominal model: max |q - q_d| over t >= {spec['tail']} s = "
              f"{base['tail_err']:.2e} rad (peak {base['err'].max():.2e}; "
              f"{base['backend']}, {base['wall']:.1f} s)")
    res = run(args.row, args.duration)
    est = res["estimates"]
    if args.plot:
        from vsc.viewer.plots import plot_fig2

        plot_fig2(res["results"], args.plot, title=f"{args.row}: adaptive (adapt = "
                  f"{spec.get('adapt', ['payload'])})", overwrite=True)
    print(f"{args.row} adaptive: max |q - q_d| over t >= {spec['tail']} s = "
          f"{res['tail_err']:.2e} rad (peak {res['err'].max():.2e}; {res['backend']}, "
          f"{res['wall']:.1f} s, {1e3 * res['wall'] / res['samples']:.2f} ms per sample)")
    t = res["t"]
    for when in (() if "adapt" in spec else (0.5, 1.0, 2.0, 3.0, 6.0, t[-1])):
        i = min(int(np.searchsorted(t, when - 1e-9)), t.size - 1)
        print(f"  t = {t[i]:6.2f} s: m = {est[i, 0]:.6f} kg, c = {np.round(est[i, 1:], 6)} m,"
              f" |q - q_d| = {res['err'][i]:.2e} rad")
    truth = spec["payload"]
    if "adapt" in spec:
        groups_report(spec, res, base if not spec.get("hold") and not args.no_baseline
                      else None)
        return
    if spec.get("hold"):
        hold = t >= spec["tail"]
        m = est[hold, 0]
        ref = m[0] if truth > 0 else nominal_last_mass(spec["scenario"])
        print(f"  hold ({t[-1] - spec['tail']:.0f} s): m in [{m.min():.6f}, {m.max():.6f}] "
              f"kg, change {(m.max() - m.min()) / ref:.2e} of "
              f"{'the estimate' if truth > 0 else 'the last link mass'}; "
              f"c in [{est[hold, 1:].min(axis=0)}, {est[hold, 1:].max(axis=0)}] m")
    else:
        rel = abs(est[-1, 0] - truth) / truth
        ok = rel <= spec["mass_tol"] and res["tail_err"] <= spec["q_tol"]
        print(f"  mass error {rel:.2e} (bound {spec['mass_tol']}), tail error "
              f"{res['tail_err']:.2e} rad (bound {spec['q_tol']:g}): "
              f"{'PASS' if ok else 'FAIL'}")


def groups_report(spec: dict, res: dict, base: dict | None) -> None:
    """The link_inertia / motor_inertia rows: each estimate against the plant's value."""
    results = res["results"]
    info = results.meta["estimates"]
    est, t = res["estimates"], res["t"]
    true = info.get("true") or info["nominal"]
    for i, name in enumerate(info["names"]):
        ref = true[i] if true[i] is not None else info["nominal"][i]
        rel = abs(est[-1, i] - ref) / abs(ref) if ref else abs(est[-1, i])
        line = (f"  {name}: {est[-1, i]:.7g} {info['units'][i]} (plant {ref:.7g}, "
                f"rel. error {rel:.1e})")
        if spec.get("hold"):
            held = est[t >= spec["tail"], i]
            line += f"; change over the hold {np.ptp(held) / abs(held[0]):.1e} of it"
        print(line)
    if base is not None:
        print(f"  tail error {res['tail_err']:.2e} rad (nominal model {base['tail_err']:.2e})"
              + (f", bound {spec['q_tol']:g}: "
                 f"{'PASS' if res['tail_err'] <= spec['q_tol'] else 'FAIL'}"
                 if "q_tol" in spec else ""))


def cost(duration: float = 1.0) -> None:
    """Time the law's steps along a logged Panda run (the ``cost`` row)."""
    spec = ROWS["panda_payload"]
    _, ctrl, _, opts = load_scenario(spec["scenario"]).build()
    nominal = ctrl.plant
    T = opts.get("control_period", 1e-3)
    plant = perturbed_plant(nominal, payload=spec["payload"], payload_position=spec["position"])
    x0 = initial_state(nominal, ctrl.q_ref, ctrl.k_ref, 0.0)
    res = simulate(plant, CoupledSampledDataController(nominal, ctrl.q_ref, ctrl.k_ref, T),
                   duration=duration, x0=x0, mode="sampled", control_period=T, dt=2.5e-4,
                   sample_period=T)
    states = np.column_stack([res.q, res.dq, res.theta, res.dtheta, res.s, res.ds])
    for adapt in (False, True):
        law = CoupledSampledDataController(nominal, ctrl.q_ref, ctrl.k_ref, T,
                                           adapt=["payload"] if adapt else ())
        law.prepare_run("sampled", T, 0.0, t_final=float(res.t[-1]))
        law(0.0, states[0])  # the first designs (the nominal law designs its whole span)
        start = time.perf_counter()
        for t, x in zip(res.t[1:], states[1:]):
            law(float(t), x)
        step = (time.perf_counter() - start) / (res.t.size - 1)
        print(f"panda law step, {'adaptive' if adapt else 'nominal '}: {1e6 * step:.0f} us "
              "per sample (Python)")
    est = law.adaptation
    est.reset()
    start = time.perf_counter()
    n = nominal.n
    for x in states:
        est.update(x[:n], x[n:2 * n], x[2 * n:3 * n], x[4 * n:5 * n])
    update = (time.perf_counter() - start) / states.shape[0]
    start = time.perf_counter()
    for _ in range(20):
        est.plant()
    rebuild = (time.perf_counter() - start) / 20
    start = time.perf_counter()
    for j in range(5):
        law.design(0.5 + 0.01 * j)
    design = (time.perf_counter() - start) / 5
    print(f"  estimator update {1e6 * update:.0f} us per sample; model rebuild "
          f"{1e6 * rebuild:.0f} us (every {est.update_every} samples); a grid design "
          f"{1e3 * design:.1f} ms (every {law.schedule_step * 1e3:g} ms of the run)")


def study_arms() -> tuple[dict, dict]:
    """The ``[controller]`` tables of the bundled ``adaptive`` study's two arms."""
    from vsc.sweep import load_study

    arms = {a.key: a for a in load_study("adaptive").axes}["controller"]
    labels = [arms.label(i) for i in range(arms.size)]
    values = [dict(v) for v in arms.values]
    return values[labels.index("nominal")], values[labels.index("adaptive")]


def study_weights() -> tuple[float, ...]:
    """The LQR weights of the bundled ``adaptive`` study's arms (both use the same)."""
    weights = {tuple(arm.get("weights", ())) for arm in study_arms()}
    assert len(weights) == 1, weights
    return tuple(float(w) for w in weights.pop())


def study_poles(seed: int = 0) -> None:
    """The ``study_poles`` row: closed-loop eigenvalues over the study's grid."""
    from vsc.control.adaptation import estimated_plant
    from vsc.control.coupled_sampled_data import DEFAULT_WEIGHTS
    from vsc.simulation.analysis import closed_loop_poles

    _, ctrl, _, opts = load_scenario("fig2_digital").build()
    nominal = ctrl.plant
    T = opts.get("control_period", 1e-3)
    rng = np.random.default_rng(seed)
    times = [0.0, 0.3, 1.0, 2.0, 3.5] + sorted(float(t) for t in rng.uniform(0.0, 4.0, 5))
    tip = np.array([0.3, 0.0, 0.0])
    for weights in (study_weights(), DEFAULT_WEIGHTS):
        for model_name in ("nominal", "converged"):
            worst_all = -math.inf
            print(f"weights {list(weights)}, designed on the {model_name} model "
                  f"(times {np.round(times, 2).tolist()} s):")
            for factor in (0.8, 1.0, 1.2):
                for mass in (0.0, 0.25, 0.5):
                    kw = {"payload": mass, "payload_position": tip} if mass > 0 else {}
                    plant = perturbed_plant(nominal, link_mass=factor, **kw)
                    model = nominal if model_name == "nominal" else estimated_plant(
                        nominal, link_factors=np.full(nominal.n, factor),
                        payload=np.concatenate([[mass], mass * tip]))
                    law = CoupledSampledDataController(model, ctrl.q_ref, ctrl.k_ref, T,
                                                       weights=weights)
                    worst, zeta = -math.inf, math.inf
                    for t in times:
                        rep = closed_loop_poles(plant, law, t=t, control_period=T)
                        s = np.log(rep.others.astype(complex)) / T
                        worst = max(worst, float(s.real.max()))
                        fast = s[np.abs(s.imag) > 500.0]
                        if fast.size:
                            zeta = min(zeta, float(np.min(-fast.real / np.abs(fast))))
                    worst_all = max(worst_all, worst)
                    print(f"  links x{factor}, payload {mass} kg: max Re s = {worst:+7.1f} 1/s,"
                          f" motor-spring damping ratio >= {zeta:.3f}")
            print(f"  worst over the grid: {worst_all:+.1f} 1/s "
                  f"({'stable' if worst_all < 0 else 'UNSTABLE'})")


def nominal_last_mass(scenario: str) -> float:
    """The nominal last link's mass [kg]."""
    _, ctrl, _, _ = load_scenario(scenario).build()
    model = ctrl.plant.model
    return float(model.inertias[model.njoints - 1].mass)


if __name__ == "__main__":
    main()
