"""Benchmark of vsc's hot path against the Pinocchio floor and a Pinocchio-only peer (issue 5).

For each arm (two_link_planar, panda, ur5, random 12- and 30-joint chains) it prints the
median time per call in [µs] (warm, ``time.perf_counter_ns`` loops, median of many repeats) of

- ``floor``: ``pin.crba + pin.computeRNEADerivatives`` (what any exact law needs at least),
- ``peer``: a "Pinocchio-only" dynamic-FL control step written here: ``pin.aba`` for q'',
  ``pin.crba`` for M, ``pin.computeRNEADerivatives`` for dtau, central differences of
  ``pin.rnea`` along the motion for ddtau, then the same outer loop (35) and 2x2 solve as
  :mod:`vsc.control.linearization` (law (30), k = tau_k),
- ``td``: vsc's ``time_derivatives`` (tau, dtau, ddtau), compiled
  (:class:`vsc.dynamics.compiled.CompiledDynamics`) and the numpy reference
  (:class:`vsc.dynamics.RigidBodyDynamics`),
- ``SD``: one step of the sampled-data controller of issue 10 at 1 kHz (compiled; the
  feedforward at t, t + T, t + 2T, M(q̄_d), per joint a 6×6 matrix exponential and a 5×5
  pole placement),
- ``cSD``: one step of the coupled sampled-data controller of issue 16 (the gain-scheduled
  discrete LQR, ``sampled_data``) at 1 kHz, compiled: the same three feedforwards, the
  schedule's gains interpolated between two grid designs (designed in Python before, not
  timed), the n × 5n feedback with anti-windup and the stiffness loop (arms up to 7
  joints; the design's Riccati equation on 5n states makes the random chains' set-up
  slow),
- ``cSD+obs``: the same step with the law's state estimator of ``[sensing] velocity =
  "none"``, ``delay = 1`` (compiled, :mod:`vsc.control._observer_kernels`): the correction
  with the scheduled observer gain (6n × 3n), the controller model's RK4 over the one
  input already sent and over the interval (2 × substeps × 4 evaluations of the forward
  dynamics), the law at t + T; printed as its ratio to ``cSD`` and to the floor (the
  same process),
- ``static FL`` / ``dynamic FL``: one control step (law (23) with the second-order
  preload mechanism, eq. (17) / law (30) with k = tau_k, both with the outer loop (35)), compiled
  (``vsc.simulation.compiled.compiled_control_step``, references given) when that module
  exists, and the Python controllers,
- ``RTF``: the real-time factor of a closed-loop dynamic-FL simulation (continuous mode,
  RK4, dt = 1 ms; the bundled ``fig2`` and ``panda`` scenarios, a sine-tracking one for the
  others), with ``backend="compiled"`` when available,

with the ratios to the floor and the peer; then the cost against the joint count
n = 2..30 (random chains; plotted to ``docs/perf_scaling.png``), and on the two-link arm a
sympy-derived closed form of the same dynamic-FL law, lambdified, checked against vsc's
law to 1e-10 before it is timed.

Usage: ``python scripts/bench.py [--json FILE] [--quick] [--plot PATH] [--cold-start]
[--arms ARM ...]`` (``--arms panda --no-scaling --no-cold-start``: the Panda's row only).

``--cold-start`` runs only the start-up measurement, which the full run also ends with
(``--no-cold-start`` skips it): ``python -m vsc simulate --out <tmp> --force`` (the README's
first command, the bundled fig2 scenario) in a subprocess with an empty numba cache
(``NUMBA_CACHE_DIR`` a new temporary folder: cold, everything compiles) and then again with
that cache (warm); it prints both wall times and the share of each spent compiling or
loading the compiled kernels (the results' ``meta["compile_time"]``).

``--sweep`` runs only the study benchmarks of issue 11 §5 instead (minutes): runs per
second of the 12 s ``fig2`` scenario on a Dask ``LocalCluster`` of 1 and of 2 worker
processes (and the scaling efficiency, rate(2) / (2 rate(1))), the per-run overhead (sweep
time per run and worker minus the bare ``simulate`` time, and its part inside the worker:
building the scenario and the metrics), and the peak memory of a ``--sweep-runs``-run
(default 10,000) sweep of ``fig2`` with ``duration = 0.01``, run as ``vsc sweep`` in a
subprocess: its peak RSS (parent only, and its largest worker), the RSS after a tenth of
the runs, and the Parquet size.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pinocchio as pin

import vsc
from vsc.control.linearization import Linearizer
from vsc.control.outer_loop import outer_loop
from vsc.dynamics import RigidBodyDynamics
from vsc.dynamics.compiled import CompiledDynamics
from vsc.scenario import Scenario, load_scenario
from vsc.simulation.sensing import SensingSettings

try:  # the compiled closed loop (issue 5, part B)
    from vsc.simulation.compiled import compiled_control_step
except ImportError:  # pragma: no cover - older checkouts
    compiled_control_step = None
try:  # the sampled-data controller (issue 10)
    from vsc.control import SampledDataController
except ImportError:  # pragma: no cover - older checkouts
    SampledDataController = None
try:  # the coupled sampled-data controller (issue 16)
    from vsc.control import CoupledSampledDataController
except ImportError:  # pragma: no cover - older checkouts
    CoupledSampledDataController = None

ROOT = Path(__file__).resolve().parents[1]
FD_STEP = 1e-4  # [s] central-difference step of the peer's ddtau (about eps^(1/4))


# ------------------------------------------------------------------------------ timing
def median_us(f: Callable[[], Any], repeats: int, target_s: float) -> float:
    """Median over ``repeats`` loops of the time per call [µs]; each loop lasts ~target_s."""
    return group_us({"f": f}, repeats, target_s)["f"]


def group_us(functions: dict[str, Callable[[], Any]], repeats: int,
             target_s: float) -> dict[str, float]:
    """Median time per call [µs] of each function, measured interleaved.

    Each round times one loop (~``target_s`` long, warm, ``time.perf_counter_ns``) of every
    function in turn, so slow drifts of the machine's load hit all of them alike and the
    ratios between them stay meaningful on a shared machine; the median over ``repeats``
    rounds drops loops that were preempted.
    """
    numbers = {}
    for key, f in functions.items():
        f()
        t = time.perf_counter_ns()
        for _ in range(3):
            f()
        one = max((time.perf_counter_ns() - t) / 3, 1.0)
        numbers[key] = max(1, int(target_s * 1e9 / one))
    samples: dict[str, list[float]] = {key: [] for key in functions}
    for _ in range(repeats):
        for key, f in functions.items():
            number = numbers[key]
            t = time.perf_counter_ns()
            for _ in range(number):
                f()
            samples[key].append((time.perf_counter_ns() - t) / number / 1e3)
    return {key: statistics.median(v) for key, v in samples.items()}


# ------------------------------------------------------------------------------ machine
def machine() -> dict[str, Any]:
    """CPU model, cores, load, library versions and the BLAS thread variables."""
    cpu = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba
    import scipy
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "load_average": list(os.getloadavg()),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "pinocchio": pin.__version__,
        "numba": numba.__version__,
        "vsc": getattr(vsc, "__version__", "?"),
        "env": {k: v for k, v in os.environ.items()
                if k.startswith(("OPENBLAS", "OMP_", "MKL_", "NUMBA_"))},
    }


# ------------------------------------------------------------------------------ arms
def random_chain_urdf(n: int, seed: int, directory: Path) -> Path:
    """A URDF of a random n-joint chain: revolute and prismatic joints on random axes.

    Random joint origins (xyz, rpy), masses 0.2-3 kg, centres of mass and rotated
    physically valid inertias.
    """
    rng = np.random.default_rng(seed)
    links = ['<link name="base"/>']
    joints = []
    for i in range(n):
        rot = pin.exp3(rng.standard_normal(3))
        # principal moments of a real body (I1 + I2 >= I3, as load_arm requires): pairwise
        # sums of three positive second moments, one draw each as before
        second = rng.uniform(0.0025, 0.05, 3)
        diag = np.array([second[1] + second[2], second[0] + second[2], second[0] + second[1]])
        inertia = rot @ np.diag(diag) @ rot.T
        com = rng.uniform(-0.2, 0.2, 3)
        links.append(
            f'<link name="l{i}"><inertial><origin xyz="{com[0]} {com[1]} {com[2]}"/>'
            f'<mass value="{rng.uniform(0.2, 3.0)}"/>'
            f'<inertia ixx="{inertia[0, 0]}" ixy="{inertia[0, 1]}" ixz="{inertia[0, 2]}" '
            f'iyy="{inertia[1, 1]}" iyz="{inertia[1, 2]}" izz="{inertia[2, 2]}"/>'
            f'</inertial></link>')
        axis = rng.standard_normal(3)
        axis /= np.linalg.norm(axis)
        kind = "prismatic" if rng.uniform() < 0.2 else "revolute"
        xyz = rng.uniform(-0.3, 0.3, 3)
        rpy = rng.uniform(-np.pi, np.pi, 3)
        parent = "base" if i == 0 else f"l{i - 1}"
        joints.append(
            f'<joint name="j{i}" type="{kind}"><parent link="{parent}"/><child link="l{i}"/>'
            f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>'
            f'<axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>'
            f'<limit lower="-1e9" upper="1e9" effort="1e9" velocity="1e9"/></joint>')
    path = directory / f"random_chain_{n}.urdf"
    path.write_text(f'<robot name="random_chain_{n}">' + "".join(links + joints) + "</robot>")
    return path


def vsa_table(n: int) -> dict[str, Any]:
    """Panda-class hypothetical VSA parameters for n joints (the bundled panda file's)."""
    return {"source": "bench: Panda-class hypothetical values", "motor_inertia": 0.4,
            "motor_damping": 0.1, "link_damping": 0.01, "stiffness_min": 100.0,
            "stiffness_max": 3000.0, "stiffness_nominal": 1000.0}


def scenario_for(source: str, n: int, controller: str, duration: float) -> Scenario:
    """A sine-tracking scenario (dynamic FL, k = tau_k; or static FL, preload mechanism)."""
    data: dict[str, Any] = {
        "name": f"bench_{controller}", "description": "bench",
        "robot": {"source": source, "vsa": vsa_table(n)},
        "controller": {"type": controller, "gains": "paper"},
        "references": {"q": {"type": "sine", "amplitude": 0.2, "frequency": 0.25}},
        "simulation": {"duration": duration, "integrator": "rk4", "dt": 1e-3},
    }
    if controller == "dynamic_fl":
        data["stiffness"] = {"model": "direct"}
        data["references"]["k"] = {"type": "sine", "amplitude": 200.0, "frequency": 0.5,
                                   "offset": 1000.0}
    else:
        data["stiffness"] = {"model": "preload"}
        data["references"]["k"] = {"type": "sine", "amplitude": 200.0, "frequency": 0.5,
                                   "offset": 1000.0}
    return Scenario.from_dict(data)


# ------------------------------------------------------------------------------ the peer
class PinocchioPeer:
    """A Pinocchio-only dynamic-FL step (law (30), k = tau_k, outer loop (35)).

    ddtau by the central second difference of ``pin.rnea`` along the Taylor polynomial
    ``q(t) = q + t q' + t² q''/2 + t³ q'''/6`` (q'''' = 0), with step ``FD_STEP``.
    """

    def __init__(self, plant: Any, controller: Any):
        self.model = plant.arm.model
        self.data = self.model.createData()
        c = float(plant.stiffness.inertia_factor)
        self.cB = c * np.asarray(plant.params.motor_inertia, dtype=float)
        self.cDm = c * np.asarray(plant.params.motor_damping, dtype=float)
        self.Dl = np.asarray(plant.params.link_damping, dtype=float)
        self.gains = controller.gains
        self.n = plant.n

    def __call__(self, x: np.ndarray, qd: np.ndarray, kd: np.ndarray) -> np.ndarray:
        """U = [tau; u_k] at state x for reference rows qd (5, n), kd (3, n)."""
        model, data, n, Dl = self.model, self.data, self.n, self.Dl
        q, dq, th, dth, k, dk = (x[i * n:(i + 1) * n] for i in range(6))
        delta = q - th
        dd = dq - dth
        phi = k * delta
        ddq = pin.aba(model, data, q, dq, -phi - Dl * dq).copy()
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        dtau_dq, dtau_dv, _ = pin.computeRNEADerivatives(model, data, q, dq, ddq)
        dtau0 = dtau_dq @ dq + dtau_dv @ ddq
        d3q = -np.linalg.solve(M, dtau0 + Dl * ddq + k * dd + dk * delta)
        h = FD_STEP
        tau_p = pin.rnea(model, data, q + h * dq + h * h / 2 * ddq + h**3 / 6 * d3q,
                         dq + h * ddq + h * h / 2 * d3q, ddq + h * d3q).copy()
        tau_m = pin.rnea(model, data, q - h * dq + h * h / 2 * ddq - h**3 / 6 * d3q,
                         dq - h * ddq + h * h / 2 * d3q, ddq - h * d3q).copy()
        tau_0 = pin.rnea(model, data, q, dq, ddq)
        ddtau0 = (tau_p - 2.0 * tau_0 + tau_m) / (h * h)
        thdd0 = (phi - self.cDm * dth) / self.cB
        r0 = ddtau0 + Dl * d3q + k * (ddq - thdd0) + 2.0 * dd * dk
        v_q, v_k = outer_loop(self.gains, np.stack([q, dq, ddq, d3q]), np.stack([k, dk]),
                              qd, kd)
        A = k / self.cB  # phi_delta/(cB); C = phi_s = delta; E = 0; F = 1
        rhs_q = M @ v_q + r0
        return np.concatenate([(rhs_q + delta * v_k) / A, v_k])


# ------------------------------------------------------------------------------ sympy
def sympy_two_link_law(model: pin.Model, plant: Any) -> Callable[..., np.ndarray]:
    """The dynamic-FL law of the two-link arm by hand: sympy M, N, dtau, ddtau, lambdified.

    Lagrangian of the Table I arm (links along x, joints about y, gravity -z), with the
    masses, centres of mass, inertias and link length read from ``model``; dtau and ddtau
    by symbolic total time derivatives; then the law of
    :mod:`vsc.control.linearization` for k = tau_k (law (30)) in numpy.

    Returns:
        ``law(x, v_q, v_k) -> u`` ``(4,)``.
    """
    import sympy as sp

    m1, m2 = (float(model.inertias[i].mass) for i in (1, 2))
    c1, c2 = (float(model.inertias[i].lever[0]) for i in (1, 2))
    J1, J2 = (float(model.inertias[i].inertia[1, 1]) for i in (1, 2))
    length = float(model.jointPlacements[2].translation[0])
    g = float(-model.gravity.linear[2])
    x = [sp.symbols(f"q{k}_1:3") for k in range(5)]  # k-th derivative of q1, q2

    def total_derivative(expr):
        if isinstance(expr, sp.MatrixBase):
            return expr.applyfunc(total_derivative)
        return sum(sp.diff(expr, x[k][i]) * x[k + 1][i] for k in range(4) for i in range(2))

    (q1, q2), (dq1, dq2) = x[0], x[1]
    p1 = sp.Matrix([c1 * sp.cos(q1), -c1 * sp.sin(q1)])
    p2 = sp.Matrix([length * sp.cos(q1) + c2 * sp.cos(q1 + q2),
                    -length * sp.sin(q1) - c2 * sp.sin(q1 + q2)])
    v1, v2 = total_derivative(p1), total_derivative(p2)
    kinetic = (m1 * (v1.T * v1)[0] + J1 * dq1**2 + m2 * (v2.T * v2)[0]
               + J2 * (dq1 + dq2)**2) / 2
    potential = g * (m1 * p1[1] + m2 * p2[1])
    lagrangian = kinetic - potential
    tau = [sp.expand(total_derivative(sp.diff(lagrangian, x[1][i])) - sp.diff(lagrangian, x[0][i]))
           for i in range(2)]
    M = sp.Matrix(2, 2, lambda i, j: sp.diff(tau[i], x[2][j]))
    N = sp.Matrix([tau[i].subs({x[2][0]: 0, x[2][1]: 0}) for i in range(2)])
    dtau = [total_derivative(t) for t in tau]
    ddtau = [total_derivative(t) for t in dtau]
    zero4 = {x[4][0]: 0, x[4][1]: 0}
    dtau0 = [t.subs({x[3][0]: 0, x[3][1]: 0}) for t in dtau]
    ddtau0 = [t.subs(zero4) for t in ddtau]
    arg = [*x[0], *x[1], *x[2], *x[3]]
    f_M = sp.lambdify([*x[0]], M, "numpy", cse=True)
    f_N = sp.lambdify([*x[0], *x[1]], list(N), "numpy", cse=True)
    f_dtau0 = sp.lambdify(arg[:6], dtau0, "numpy", cse=True)
    f_ddtau0 = sp.lambdify(arg, ddtau0, "numpy", cse=True)
    arm = np.asarray(model.armature, dtype=float)
    c = float(plant.stiffness.inertia_factor)
    cB = c * np.asarray(plant.params.motor_inertia, dtype=float)
    cDm = c * np.asarray(plant.params.motor_damping, dtype=float)
    Dl = np.asarray(plant.params.link_damping, dtype=float)

    def law(xs: np.ndarray, v_q: np.ndarray, v_k: np.ndarray) -> np.ndarray:
        q, dq, th, dth, k, dk = xs[0:2], xs[2:4], xs[4:6], xs[6:8], xs[8:10], xs[10:12]
        delta, dd = q - th, dq - dth
        phi = k * delta
        M = np.asarray(f_M(q[0], q[1]), dtype=float) + np.diag(arm)
        N = np.asarray(f_N(q[0], q[1], dq[0], dq[1]), dtype=float)
        ddq = np.linalg.solve(M, -phi - Dl * dq - N)
        dtau0 = np.asarray(f_dtau0(q[0], q[1], dq[0], dq[1], ddq[0], ddq[1]), dtype=float)
        d3q = -np.linalg.solve(M, dtau0 + Dl * ddq + k * dd + dk * delta)
        ddtau0 = np.asarray(f_ddtau0(q[0], q[1], dq[0], dq[1], ddq[0], ddq[1], d3q[0], d3q[1]),
                            dtype=float)
        thdd0 = (phi - cDm * dth) / cB
        r0 = ddtau0 + Dl * d3q + k * (ddq - thdd0) + 2.0 * dd * dk
        A = k / cB
        return np.concatenate([(M @ v_q + r0 + delta * v_k) / A, v_k])

    return law


# ------------------------------------------------------------------------------ per arm
def bench_arm(name: str, source: str, n: int, repeats: int, target: float,
              sim_duration: float, bundled: str | None) -> dict[str, Any]:
    """All measurements of one arm (see the module docstring)."""
    row: dict[str, Any] = {"arm": name, "n": n}
    if bundled is not None:
        scen = load_scenario(bundled).with_simulation(
            duration=sim_duration)
    else:
        scen = scenario_for(source, n, "dynamic_fl", sim_duration)
    plant, controller, x0, sim_kwargs = scen.build()
    model = plant.arm.model
    data = model.createData()
    rng = np.random.default_rng(n)
    q, dq, ddq, d3q, d4q = rng.standard_normal((5, n))
    compiled = CompiledDynamics(model)
    reference = RigidBodyDynamics(model)
    # one control step at a state of the run
    t = 0.3
    x = np.array(x0, dtype=float)
    x[:n] += 0.05 * rng.standard_normal(n)
    qd, kd = controller.reference_derivatives(t)
    peer = PinocchioPeer(plant, controller)
    u_vsc = controller(t, x)
    row["peer_vs_vsc_rel_err"] = float(np.max(np.abs(peer(x, qd, kd) - u_vsc))
                                       / max(1.0, np.max(np.abs(u_vsc))))
    s_plant, s_ctrl, s_x0, _ = scenario_for(source, n, "static_fl", 1.0).build()
    s_qd, s_kd = s_ctrl.reference_derivatives(t)
    group: dict[str, Callable[[], Any]] = {
        "floor": lambda: (pin.crba(model, data, q),
                          pin.computeRNEADerivatives(model, data, q, dq, ddq)),
        "peer": lambda: peer(x, qd, kd),
        "td_compiled": lambda: compiled.time_derivatives(q, dq, ddq, d3q, d4q),
    }
    if compiled_control_step is not None:
        step = compiled_control_step(plant, controller)
        u_c = step.evaluate(x, qd, kd)
        row["dyn_fl_compiled_rel_err"] = float(np.max(np.abs(u_c - u_vsc))
                                               / max(1.0, np.max(np.abs(u_vsc))))
        s_step = compiled_control_step(s_plant, s_ctrl)
        group["dyn_fl_compiled"] = lambda: step.evaluate(x, qd, kd)
        group["static_fl_compiled"] = lambda: s_step.evaluate(s_x0, s_qd, s_kd)
        if SampledDataController is not None:
            # the sampled-data law at 1 kHz on the same arm and references (issue 10): two
            # extra feedforwards (t + T, t + 2T), M(q̄_d), a 6×6 exponential and a 5×5 pole
            # placement per joint
            sd = SampledDataController(plant, controller.q_ref, controller.k_ref)
            sd_step = compiled_control_step(plant, sd)
            sd_ahead = tuple(a[0] for a in sd_step.setup.references_ahead(np.array([t])))
            u_sd = sd_step.evaluate(x, qd, kd, ahead=sd_ahead)
            sd.reset()
            row["sampled_data_vs_python_rel_err"] = float(
                np.max(np.abs(u_sd - sd(t, x))) / max(1.0, np.max(np.abs(u_sd))))
            group["sampled_data_compiled"] = lambda: sd_step.evaluate(x, qd, kd,
                                                                      ahead=sd_ahead)
        if CoupledSampledDataController is not None and n <= 7:
            # the coupled law of issue 16 at 1 kHz on the same arm and references, its
            # schedule's grid points at t ∓ half a grid step (the step interpolates)
            cs = CoupledSampledDataController(plant, controller.q_ref, controller.k_ref)
            cs.prepare_run(mode="sampled", control_period=cs.control_period,
                           t0=t - 0.5 * cs.schedule_step, t_final=t)
            cs.design(t)  # the design's kernels loaded (or compiled) before the timing
            start = time.perf_counter()
            cs.compiled_law()  # the schedule: the two grid designs around t
            row["coupled_design_ms"] = 1e3 * (time.perf_counter() - start) / 2
            cs_step = compiled_control_step(plant, cs)
            cs_ahead = tuple(a[0] for a in cs_step.setup.references_ahead(np.array([t])))
            u_cs = cs_step.evaluate(x, qd, kd, t=t, ahead=cs_ahead)
            cs.reset()
            row["coupled_sampled_data_vs_python_rel_err"] = float(
                np.max(np.abs(u_cs - cs(t, x))) / max(1.0, np.max(np.abs(u_cs))))
            group["coupled_sampled_data_compiled"] = lambda: cs_step.evaluate(
                x, qd, kd, t=t, ahead=cs_ahead)
            # the same law with its observer and delay predictor (encoders only, one
            # sample of delay): the correction with the scheduled observer gain, the
            # model's RK4 over the delay and over the interval, and the law at t + T
            co = CoupledSampledDataController(plant, controller.q_ref, controller.k_ref)
            co.prepare_run(mode="sampled", control_period=co.control_period,
                           t0=t - 0.5 * co.schedule_step, t_final=t,
                           sensing=SensingSettings(velocity="none", delay=1))
            co_step = compiled_control_step(plant, co)
            co_ahead = tuple(a[0] for a in co_step.setup.references_ahead(np.array([t])))
            x_enc = x.copy()
            x_enc[[*range(n, 2 * n), *range(3 * n, 4 * n), *range(5 * n, 6 * n)]] = np.nan
            errs = []
            for _ in range(3):  # the first sample starts the estimate, then it runs
                u_co = co_step.evaluate(x_enc, qd, kd, t=t, ahead=co_ahead)
                errs.append(np.max(np.abs(u_co - co(t, x_enc))) / max(1.0, np.max(np.abs(u_co))))
            row["coupled_observer_vs_python_rel_err"] = float(max(errs))
            row["observer_substeps"] = co.estimator.substeps
            group["coupled_observer_compiled"] = lambda: co_step.evaluate(
                x_enc, qd, kd, t=t, ahead=co_ahead)
    row.update(group_us(group, repeats, target))
    # the slow Python paths: fewer rounds
    row.update(group_us({
        "td_numpy": lambda: reference.time_derivatives(q, dq, ddq, d3q, d4q),
        "dyn_fl_python": lambda: controller(t, x),
        "static_fl_python": lambda: s_ctrl(t, s_x0),
    }, max(5, repeats // 3), target))
    # closed-loop simulation
    if sim_duration > 0:
        from vsc.simulation import simulate
        sim_kwargs = dict(sim_kwargs)
        duration = sim_kwargs.pop("duration")
        backend = "compiled" if compiled_control_step is not None else "python"
        try:
            simulate(plant, controller, duration=min(duration, 0.01), x0=x0, backend=backend,
                     **sim_kwargs)
        except TypeError:  # no backend argument yet
            backend = None
        kwargs = {} if backend is None else {"backend": backend}
        res = simulate(plant, controller, duration=duration, x0=x0, **kwargs, **sim_kwargs)
        row["sim_backend"] = res.meta.get("backend", "python")
        row["sim_duration"] = duration
        row["sim_dt"] = res.meta["integrator"]["dt"]
        row["rtf"] = float(res.meta["real_time_factor"])
        row["sim_max_error_q"] = float(np.max(res.max_error()["q"]))
    return row


def scaling(ns: list[int], repeats: int, target: float, directory: Path) -> dict[str, list]:
    """Cost of td (compiled), the floor and the compiled dynamic-FL step against n."""
    out: dict[str, list] = {"n": [], "floor": [], "td_compiled": [], "dyn_fl_compiled": [],
                            "peer": []}
    for n in ns:
        path = random_chain_urdf(n, seed=100 + n, directory=directory)
        plant, controller, x0, _ = scenario_for(str(path), n, "dynamic_fl", 1.0).build()
        model = plant.arm.model
        data = model.createData()
        q, dq, ddq, d3q, d4q = np.random.default_rng(n).standard_normal((5, n))
        dyn = CompiledDynamics(model)
        qd, kd = controller.reference_derivatives(0.3)
        peer = PinocchioPeer(plant, controller)
        group: dict[str, Callable[[], Any]] = {
            "floor": lambda: (pin.crba(model, data, q),
                              pin.computeRNEADerivatives(model, data, q, dq, ddq)),
            "td_compiled": lambda: dyn.time_derivatives(q, dq, ddq, d3q, d4q),
            "peer": lambda: peer(x0, qd, kd),
        }
        if compiled_control_step is not None:
            step = compiled_control_step(plant, controller)
            group["dyn_fl_compiled"] = lambda: step.evaluate(x0, qd, kd)
        else:
            group["dyn_fl_compiled"] = lambda: controller(0.3, x0)
        times = group_us(group, repeats, target)
        out["n"].append(n)
        for key in group:
            out[key].append(times[key])
        print(f"  n = {n:2d}: floor {out['floor'][-1]:7.1f}  td {out['td_compiled'][-1]:7.1f}"
              f"  FL step {out['dyn_fl_compiled'][-1]:7.1f}  peer {out['peer'][-1]:7.1f} µs",
              flush=True)
    return out


def plot_scaling(data: dict[str, list], path: Path, machine_line: str) -> None:
    """Log-log plot of the scaling data (matplotlib Agg, written atomically)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    n = np.array(data["n"])
    styles = {"floor": ("floor: pin.crba + computeRNEADerivatives", "k--"),
              "td_compiled": ("vsc time_derivatives (compiled)", "C0-o"),
              "dyn_fl_compiled": ("vsc dynamic-FL step (compiled)", "C1-s"),
              "peer": ("peer: Pinocchio + FD of rnea", "C2-^")}
    for key, (label, style) in styles.items():
        ax.plot(n, data[key], style, label=label, markersize=3)
    ax.set_xscale("log")
    ax.set_yscale("log")
    from matplotlib.ticker import NullFormatter

    ax.set_xticks([2, 3, 5, 7, 10, 15, 20, 30])
    ax.set_xticklabels(["2", "3", "5", "7", "10", "15", "20", "30"])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("joints n (random chains)")
    ax.set_ylabel("time per call [µs] (median)")
    ax.set_title("Cost against joint count", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.text(0.01, 0.01, machine_line, fontsize=6)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=120)
    os.replace(tmp, path)


def fit_slope(n: list[int], y: list[float], low: int) -> float:
    """Log-log slope of y(n) for n >= low."""
    n_arr, y_arr = np.array(n, dtype=float), np.array(y, dtype=float)
    keep = n_arr >= low
    return float(np.polyfit(np.log(n_arr[keep]), np.log(y_arr[keep]), 1)[0])


# ------------------------------------------------------------------------------ main
def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the table, optionally write JSON and the plot."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="write the results as JSON to this file")
    parser.add_argument("--plot", type=Path, default=ROOT / "docs" / "perf_scaling.png",
                        help="scaling plot path (default docs/perf_scaling.png)")
    parser.add_argument("--quick", action="store_true", help="fewer repeats, shorter runs")
    parser.add_argument("--no-scaling", action="store_true", help="skip the n = 2..30 sweep")
    parser.add_argument("--arms", nargs="+", metavar="ARM",
                        help="only these arms of the table (e.g. panda; default all)")
    parser.add_argument("--sweep", action="store_true",
                        help="only the study (Dask sweep) benchmarks of issue 11 §5")
    parser.add_argument("--cold-start", action="store_true",
                        help="only the cold/warm start of `vsc simulate` (subprocesses)")
    parser.add_argument("--no-cold-start", action="store_true",
                        help="skip the cold/warm start measurement at the end")
    parser.add_argument("--sweep-runs", type=int, default=10_000,
                        help="runs of the memory sweep (default 10000)")
    args = parser.parse_args(argv)
    if args.sweep:
        return bench_sweep_main(args)
    if args.cold_start:
        start = bench_cold_start()
        print_cold_start(start)
        if args.json:
            args.json.write_text(json.dumps({"machine": machine(), "cold_start": start},
                                            indent=2))
        return 0
    repeats, target = (9, 0.005) if args.quick else (41, 0.004)
    sim_duration = 0.5 if args.quick else 2.0
    info = machine()
    print(f"machine: {info['cpu']}, {info['cores']} cores, load {info['load_average'][0]:.1f}; "
          f"python {info['python']}, numpy {info['numpy']}, pinocchio {info['pinocchio']}, "
          f"numba {info['numba']}; env {info['env'] or '{}'}", flush=True)
    t_start = time.perf_counter()
    CompiledDynamics(pin.buildSampleModelManipulator())  # imports, cache load
    with tempfile.TemporaryDirectory() as tmp:
        directory = Path(tmp)
        arms = [("two_link_planar", "two_link_planar", 2, "fig2"),
                ("panda", "panda", 7, "panda"),
                ("ur5", "ur5", 6, None),
                ("random_chain_12", str(random_chain_urdf(12, 12, directory)), 12, None),
                ("random_chain_30", str(random_chain_urdf(30, 30, directory)), 30, None)]
        if args.arms:
            arms = [arm for arm in arms if arm[0] in args.arms]
        rows = []
        for name, source, n, bundled in arms:
            print(f"{name} ...", flush=True)
            rows.append(bench_arm(name, source, n, repeats, target, sim_duration, bundled))
        sym = bench_sympy(repeats, target)
        sweep = None
        if not args.no_scaling:
            print("scaling (random chains):", flush=True)
            ns = [2, 3, 4, 5, 6, 7, 8, 10, 12, 15, 18, 21, 25, 30]
            sweep = scaling(ns, repeats, target, directory)
    print_table(rows)
    print_sympy(sym)
    text = None
    if sweep is not None:
        text = explain_scaling(sweep)
        print(text)
        args.plot.parent.mkdir(parents=True, exist_ok=True)
        plot_scaling(sweep, args.plot,
                     f"{info['cpu']}, {info['cores']} cores; pinocchio {info['pinocchio']}, "
                     f"numba {info['numba']}")
        print(f"plot: {args.plot}")
    start = None
    if not args.no_cold_start:
        print("cold/warm start of `vsc simulate` ...", flush=True)
        start = bench_cold_start()
        print_cold_start(start)
    print(f"benchmark wall time {time.perf_counter() - t_start:.0f} s")
    if args.json:
        args.json.write_text(json.dumps({"machine": info, "arms": rows, "sympy_two_link": sym,
                                         "scaling": sweep, "scaling_text": text,
                                         "cold_start": start}, indent=2))
        print(f"json: {args.json}")
    return 0


def bench_cold_start(timeout: float = 900.0) -> dict[str, Any]:
    """Wall times of ``python -m vsc simulate --out <tmp> --force``, empty cache then warm.

    Each run is a new process (the same interpreter and vsc as this script); the numba
    cache is a new temporary ``NUMBA_CACHE_DIR``, shared by the two runs. ``compile_s`` is
    the results' ``meta["compile_time"]``: compiling (cold) or loading (warm) the kernels.

    Returns:
        ``{"command": [...], "cold": run, "warm": run}``, each run ``{"wall_s",
        "compile_s", "compiled_now", "numba_share"}`` (times in [s]).
    """
    import subprocess

    from vsc.simulation import Results

    package_root = str(Path(vsc.__file__).resolve().parents[1])
    with tempfile.TemporaryDirectory(prefix="vsc-cold-start-") as tmp:
        out = Path(tmp) / "fig2"
        env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "numba-cache"))
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (package_root, os.environ.get("PYTHONPATH")) if p)
        command = [sys.executable, "-m", "vsc", "simulate", "--out", str(out), "--force"]
        runs = {}
        for name in ("cold", "warm"):
            t0 = time.perf_counter()
            subprocess.run(command, env=env, check=True, timeout=timeout,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            wall = time.perf_counter() - t0
            meta = Results.load(out / "results.npz").meta
            compile_s = float(meta.get("compile_time") or 0.0)
            runs[name] = {"wall_s": wall, "compile_s": compile_s,
                          "compiled_now": bool(meta.get("compiled_now")),
                          "numba_share": compile_s / wall}
    return {"command": ["python", "-m", "vsc", "simulate", "--out", "<tmp>", "--force"],
            **runs}


def print_cold_start(start: dict[str, Any]) -> None:
    """Print the cold/warm start lines."""
    print("\nstart of `python -m vsc simulate --out <tmp> --force` (fig2, new process each):")
    for name, cache, what in (("cold", "empty numba cache", "compiling"),
                              ("warm", "same cache", "loading the compiled kernels")):
        r = start[name]
        print(f"  {name} ({cache}): {r['wall_s']:6.1f} s wall, {r['compile_s']:6.1f} s {what} "
              f"({100 * r['numba_share']:.0f} % of it)")


def bench_sympy(repeats: int, target: float) -> dict[str, Any]:
    """Time the lambdified closed-form law beside vsc's on the two-link arm (fig2 plant)."""
    plant, controller, x0, _ = load_scenario("fig2").build()
    t0 = time.perf_counter()
    law = sympy_two_link_law(plant.arm.model, plant)
    derive = time.perf_counter() - t0
    lin = Linearizer(plant)
    rng = np.random.default_rng(4)
    worst = 0.0
    for _ in range(5):
        x = np.array(x0, dtype=float) + 0.1 * rng.standard_normal(12) * np.r_[np.ones(8),
                                                                             np.zeros(4)]
        x[8:10] = rng.uniform(50, 300, 2)
        x[10:12] = rng.standard_normal(2) * 10
        v_q, v_k = rng.standard_normal((2, 2)) * 10
        u_ref = lin.solve(lin.terms(x), v_q, v_k, x)
        u_sym = law(x, v_q, v_k)
        worst = max(worst, float(np.max(np.abs(u_sym - u_ref)) / max(1.0, np.max(np.abs(u_ref)))))
    if not worst <= 1e-10:
        raise SystemExit(f"sympy closed form disagrees with vsc's law: {worst:.2e} > 1e-10")
    x = np.array(x0, dtype=float)
    v_q, v_k = np.ones(2), np.ones(2)
    out = {"derive_s": derive, "max_rel_err_vs_vsc": worst,
           "sympy_law": median_us(lambda: law(x, v_q, v_k), repeats, target),
           "vsc_law_python": median_us(lambda: lin.solve(lin.terms(x), v_q, v_k, x), repeats,
                                       target)}
    if compiled_control_step is not None:
        step = compiled_control_step(plant, controller)
        qd, kd = controller.reference_derivatives(0.3)
        out["vsc_step_compiled"] = median_us(lambda: step.evaluate(x, qd, kd), repeats, target)
    return out


def print_table(rows: list[dict[str, Any]]) -> None:
    """The one table: µs per call and the ratios."""
    def f(v: Any, fmt: str = "8.1f") -> str:
        return format(v, fmt) if isinstance(v, (int, float)) else f"{'—':>8}"

    head = (f"{'arm':16s} {'n':>3s} {'floor':>8s} {'peer':>8s} {'td nb':>8s} {'td np':>8s} "
            f"{'sFL nb':>8s} {'sFL py':>8s} {'dFL nb':>8s} {'dFL py':>8s} {'SD nb':>8s} "
            f"{'cSD nb':>8s} {'td/fl':>6s} {'dFL/fl':>6s} {'dFL/peer':>8s} {'RTF':>7s}")
    print("\nµs per call (median, warm); td = time_derivatives, sFL/dFL = static/dynamic FL step,"
          " SD = sampled-data step (1 kHz), cSD = coupled sampled-data step (1 kHz), "
          "nb = compiled, py/np = Python/numpy")
    print(head)
    for r in rows:
        dfl = r.get("dyn_fl_compiled", r["dyn_fl_python"])
        print(f"{r['arm']:16s} {r['n']:3d} {f(r['floor'])} {f(r['peer'])} "
              f"{f(r['td_compiled'])} {f(r['td_numpy'])} {f(r.get('static_fl_compiled'))} "
              f"{f(r['static_fl_python'])} {f(r.get('dyn_fl_compiled'))} "
              f"{f(r['dyn_fl_python'])} {f(r.get('sampled_data_compiled'))} "
              f"{f(r.get('coupled_sampled_data_compiled'))} "
              f"{r['td_compiled'] / r['floor']:6.2f} "
              f"{dfl / r['floor']:6.2f} {dfl / r['peer']:8.3f} {f(r.get('rtf'), '7.1f')}")
    print("peer's u vs vsc's exact u (rel. error, FD of rnea): "
          + ", ".join(f"{r['arm']} {r['peer_vs_vsc_rel_err']:.1e}" for r in rows))
    if any("sampled_data_vs_python_rel_err" in r for r in rows):
        print("sampled-data step, compiled vs the Python wrapper (rel. error): " + ", ".join(
            f"{r['arm']} {r['sampled_data_vs_python_rel_err']:.1e}" for r in rows
            if "sampled_data_vs_python_rel_err" in r))
    coupled = []
    for r in rows:
        if "coupled_sampled_data_compiled" not in r:
            continue
        us = r["coupled_sampled_data_compiled"]
        coupled.append(
            f"{r['arm']} {us:.1f} µs = {us / r['floor']:.1f}x the floor, "
            f"{us / r['sampled_data_compiled']:.2f}x the per-joint SD step, vs the Python "
            f"wrapper {r['coupled_sampled_data_vs_python_rel_err']:.1e} (design "
            f"{r['coupled_design_ms']:.1f} ms per grid point, before the loop)")
    if coupled:
        print("coupled sampled-data step (compiled; issue 16: <= 100 µs on the Panda): "
              + "; ".join(coupled))
    observed = [
        f"{r['arm']} {r['coupled_observer_compiled']:.1f} µs = "
        f"{r['coupled_observer_compiled'] / r['coupled_sampled_data_compiled']:.2f}x the "
        f"step without it, {r['coupled_observer_compiled'] / r['floor']:.1f}x the floor "
        f"({r['observer_substeps']} RK4 substeps per interval; vs the Python wrapper "
        f"{r['coupled_observer_vs_python_rel_err']:.1e})"
        for r in rows if "coupled_observer_compiled" in r]
    if observed:
        print("coupled step with its observer and delay predictor (velocity 'none', delay "
              "1; issue 16: <= 100 µs on the Panda): " + "; ".join(observed))
    sims = [r for r in rows if "rtf" in r]
    if sims:
        print("simulations: " + "; ".join(
            f"{r['arm']} {r['sim_duration']} s, dt {r['sim_dt']:.0e} s, {r['sim_backend']}, "
            f"RTF {r['rtf']:.1f}, max |q - q_d| {r['sim_max_error_q']:.1e} rad" for r in sims))


def print_sympy(s: dict[str, Any]) -> None:
    """The two-link closed form beside vsc."""
    line = (f"two-link dynamic-FL law: sympy closed form (lambdified, derived in "
            f"{s['derive_s']:.1f} s, agrees with vsc to {s['max_rel_err_vs_vsc']:.1e}) "
            f"{s['sympy_law']:.1f} µs; vsc Python Linearizer {s['vsc_law_python']:.1f} µs")
    if "vsc_step_compiled" in s:
        line += (f"; vsc compiled step (with outer loop) {s['vsc_step_compiled']:.1f} µs "
                 f"= {s['vsc_step_compiled'] / s['sympy_law']:.2f}x the closed form")
    print(line)


def linear_fit(n: list[int], y: list[float]) -> tuple[float, float]:
    """Least-squares ``y = fixed + per_joint * n`` [µs, µs/joint]."""
    per_joint, fixed = np.polyfit(np.array(n, dtype=float), np.array(y, dtype=float), 1)
    return float(fixed), float(per_joint)


def explain_scaling(d: dict[str, list]) -> str:
    """One paragraph on the measured cost against n (numbers from this run)."""
    fits = {key: linear_fit(d["n"], d[key])
            for key in ("floor", "td_compiled", "dyn_fl_compiled", "peer")}
    slopes = {key: fit_slope(d["n"], d[key], 10) for key in fits}
    last = len(d["n"]) - 1

    def desc(key: str) -> str:
        fixed, per = fits[key]
        return (f"{d[key][0]:.1f} -> {d[key][last]:.1f} µs, ~{fixed:.1f} µs fixed + "
                f"{per:.2f} µs/joint, log-log slope {slopes[key]:.2f} for n >= 10")

    return (
        f"Scaling (random chains, n = {d['n'][0]}..{d['n'][-1]}). time_derivatives: "
        f"{desc('td_compiled')}. One Taylor-series Newton-Euler pass does a fixed amount of "
        f"series arithmetic per body, so it is O(n); its fixed part is the Python call "
        f"(argument checks, numba dispatch of 9 arrays, one boxed result), which dominates "
        f"for small n, so vsc's ratio to the floor falls as n grows. Floor (pin.crba + "
        f"pin.computeRNEADerivatives): {desc('floor')}; both are O(n d) for depth d (= n on "
        f"a chain), i.e. O(n^2) asymptotically, but their quadratic terms are still small "
        f"at n <= 30. Compiled dynamic-FL step: {desc('dyn_fl_compiled')}: CRBA + RNEA, two "
        f"series passes (degree 1, then 2) and two Cholesky solves (O(n^3) with a tiny "
        f"constant), plus the fixed cost of its ~20-argument call. Peer: "
        f"{desc('peer')}: its fixed part is Python glue and nine Pinocchio calls; it grows "
        f"slowest, so its advantage factor shrinks with n (measured ratio in the table)."
    )


# ------------------------------------------------------------------------------ sweeps


def _sweep_study(repeats: int, duration: float | None = None, samples: int | None = None):
    """fig2 repeated (distinct seeds), optionally shorter and over two sampled axes."""
    from vsc.sweep import Study

    data: dict[str, Any] = {"name": "bench", "scenario": "fig2", "repeats": repeats}
    if duration is not None:
        data["set"] = {"simulation.duration": duration}
    if samples is not None:
        data["axes"] = {
            "plant.motor_inertia": {"low": 0.8, "high": 1.2, "samples": samples,
                                    "method": "lhs"},
            "plant.link_mass": {"low": 0.8, "high": 1.2, "samples": samples,
                                "method": "lhs"}}
    return Study.from_dict(data)


def bench_sweep_throughput(workers: int, runs: int, directory: Path) -> dict[str, Any]:
    """Runs per second of the 12 s fig2 scenario on a LocalCluster of ``workers`` processes.

    The cluster is started and every worker warmed (one short run each, kernels loaded)
    before the timed sweep, so the rate is the steady state.
    """
    import logging

    import distributed

    from vsc.sweep import read_runs, run_study

    with distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                  dashboard_address=":0", silence_logs=logging.ERROR) as c:
        with distributed.Client(c) as client:
            run_study(_sweep_study(2 * workers, duration=0.05), directory / f"warm{workers}",
                      client=client, progress=False)
            out = directory / f"rate{workers}"
            summary = run_study(_sweep_study(runs), out, client=client, progress=False)
    rows = read_runs(out).to_pylist()
    assert summary.done == runs and all(r["status"] == "ok" for r in rows)
    inside = [r["run_time"] - r["wall_time"] for r in rows]
    per_run = workers * summary.wall_time / runs
    simulate = statistics.fmean(r["wall_time"] for r in rows)
    return {"workers": workers, "runs": runs, "sweep_s": summary.wall_time,
            "runs_per_s": runs / summary.wall_time, "per_run_and_worker_s": per_run,
            "simulate_s": simulate, "overhead_s": per_run - simulate,
            "in_worker_overhead_s": statistics.fmean(inside),
            # The share of a core each worker got: < 1 when other processes compete.
            "cpu_share": sum(r["cpu_time"] for r in rows) / (workers * summary.wall_time)}


def bench_sweep_memory(runs: int, directory: Path) -> dict[str, Any]:
    """Peak RSS of ``vsc sweep`` (a subprocess) over ``runs`` runs of fig2 for 0.01 s."""
    import subprocess

    import psutil

    from vsc.sweep import read_runs

    samples = runs // 10
    study = directory / "memory.toml"
    study.write_text(
        'name = "memory"\nscenario = "fig2"\nrepeats = 10\n[set]\n'
        '"simulation.duration" = 0.01\n[axes]\n'
        f'"plant.motor_inertia" = {{low = 0.8, high = 1.2, samples = {samples}, '
        'method = "lhs"}\n'
        f'"plant.link_mass" = {{low = 0.8, high = 1.2, samples = {samples}, '
        'method = "lhs"}\n')
    out = directory / "memory_out"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT),
                                                       os.environ.get("PYTHONPATH", "")]))
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "vsc", "sweep", str(study), "--out",
                             str(out), "--workers", "2", "--no-progress"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    parent = psutil.Process(proc.pid)
    peak = peak_worker = 0
    tenth = None
    while proc.poll() is None:
        try:
            rss = parent.memory_info().rss
            kids = [k.memory_info().rss for k in parent.children(recursive=True)]
        except psutil.Error:
            break
        peak = max(peak, rss)
        peak_worker = max([peak_worker, *kids])
        if tenth is None and len(list((out / "runs").glob("part-*.parquet"))) * 100 >= runs / 10:
            tenth = rss
        time.sleep(0.2)
    stdout, stderr = proc.communicate()
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"vsc sweep failed ({proc.returncode}): {stderr[-2000:]}")
    table = read_runs(out)
    size = sum(p.stat().st_size for p in (out / "runs").glob("*.parquet"))
    return {"runs": runs, "rows": table.num_rows,
            "unique_run_ids": len(set(table.column("run_id").to_pylist())),
            "wall_s": wall, "parent_peak_rss_mb": peak / 2**20,
            "parent_rss_after_tenth_mb": (tenth or 0) / 2**20,
            "worker_peak_rss_mb": peak_worker / 2**20, "parquet_mb": size / 2**20,
            "parts": len(list((out / "runs").glob("*.parquet")))}


def bench_sweep_main(args: argparse.Namespace) -> int:
    """``--sweep``: throughput with 1 and 2 workers, overhead, memory of a big sweep."""
    from vsc.scenario import run_scenario

    info = machine()
    print(f"machine: {info['cpu']}, {info['cores']} cores, load "
          f"{', '.join(f'{v:.2f}' for v in info['load_average'])}", flush=True)
    scenario = load_scenario("fig2")
    run_scenario(scenario.with_simulation(duration=0.05))  # kernels
    bare = statistics.median(run_scenario(scenario).meta["wall_time"] for _ in range(5))
    runs = 12 if args.quick else 40
    out: dict[str, Any] = {"machine": info, "bare_simulate_s": bare}
    with tempfile.TemporaryDirectory() as tmp:
        directory = Path(tmp)
        one = bench_sweep_throughput(1, runs, directory)
        print(f"1 worker:  {one['runs_per_s']:.2f} runs/s", flush=True)
        two = bench_sweep_throughput(2, 2 * runs, directory)
        print(f"2 workers: {two['runs_per_s']:.2f} runs/s", flush=True)
        load_mid = os.getloadavg()
        memory = bench_sweep_memory(args.sweep_runs, directory)
    efficiency = two["runs_per_s"] / (2 * one["runs_per_s"])
    overhead = {w["workers"]: w["overhead_s"] for w in (one, two)}
    out.update(one_worker=one, two_workers=two, scaling_efficiency=efficiency,
               scaling_efficiency_per_cpu=efficiency * one["cpu_share"] / two["cpu_share"],
               per_run_overhead_s=overhead, memory=memory, load_after=list(os.getloadavg()),
               load_before_memory=list(load_mid))
    print()
    print("sweep (issue 11 §5), fig2 12 s, Dask LocalCluster, 1 thread per worker process")
    print(f"  bare simulate (in-process, warm)     {bare * 1e3:8.1f} ms per run")
    for w in (one, two):
        print(f"  {w['workers']} worker(s): {w['runs']:4d} runs in {w['sweep_s']:6.1f} s = "
              f"{w['runs_per_s']:6.2f} runs/s; per run and worker "
              f"{w['per_run_and_worker_s'] * 1e3:6.1f} ms (its simulate "
              f"{w['simulate_s'] * 1e3:.1f} ms, build + metrics in the worker "
              f"{w['in_worker_overhead_s'] * 1e3:.1f} ms); each worker had "
              f"{100 * w['cpu_share']:.0f} % of a core")
    cpu_eff = efficiency * one["cpu_share"] / two["cpu_share"]
    print(f"  scaling efficiency 2 vs 1 worker     {100 * efficiency:8.1f} % of linear "
          f"({100 * cpu_eff:.1f} % per unit of CPU the workers got)")
    print(f"  per-run overhead (per run and worker - its simulate): 1 worker "
          f"{overhead[1] * 1e3:.1f} ms, 2 workers {overhead[2] * 1e3:.1f} ms")
    m = memory
    print(f"memory: {m['runs']} runs of fig2 for 0.01 s (vsc sweep --workers 2): "
          f"{m['rows']} rows ({m['unique_run_ids']} distinct ids) in {m['wall_s']:.0f} s, "
          f"{m['runs'] / m['wall_s']:.1f} runs/s")
    print(f"  parent peak RSS {m['parent_peak_rss_mb']:.0f} MB (after a tenth of the runs "
          f"{m['parent_rss_after_tenth_mb']:.0f} MB); largest worker "
          f"{m['worker_peak_rss_mb']:.0f} MB; Parquet {m['parquet_mb']:.2f} MB in "
          f"{m['parts']} parts")
    print(f"load average before/after: {', '.join(f'{v:.2f}' for v in info['load_average'])}"
          f" / {', '.join(f'{v:.2f}' for v in out['load_after'])}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2, default=str))
        print(f"json: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
