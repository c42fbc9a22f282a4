"""Benchmark vsc.dynamics.time_derivatives against Pinocchio calls and finite differences.

For each arm, prints the median time per call in [us] of

- ``vsc``: ``vsc.dynamics.time_derivatives`` (tau, dtau, ddtau, exact),
- ``rnea``: ``pin.rnea`` (tau only),
- ``rnead``: ``pin.computeRNEADerivatives`` (what an exact dtau needs from Pinocchio),
- ``fd_rnead``: ddtau by a central difference of the exact Pinocchio dtau
  (``dtau/dq dq + dtau/dv ddq + M d3q``) at t = +-h along the Taylor polynomial motion,
- ``fd_rnea5``: ddtau by the 5-point second difference of ``pin.rnea`` along it,

with the ratios vsc / rnead and vsc / fd_rnead, and the relative error
``|fd - exact|_inf / max(1, |exact|_inf)`` of the two finite differences.

Usage: ``python scripts/bench_dynamics.py [--repeat 7] [--timer cpu|wall]``.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import statistics
import time
import timeit

import numpy as np
import pinocchio as pin

import vsc
import vsc.dynamics as dynamics

FD_STEP = 1e-4  # [s] step of the first-derivative central difference
FD5_STEP = 1e-3  # [s] step of the 5-point second difference


def _robots_dir():
    return importlib.metadata.distribution("example-robot-data").locate_file(
        "cmeel.prefix/share/example-robot-data/robots")


def two_link_planar() -> pin.Model:
    """Table I of the paper: two links of 0.3 m, 0.541 kg, com 0.085 m, 1.15e-2 kg m²."""
    if hasattr(vsc, "load_arm"):
        return vsc.load_arm("two_link_planar").model
    model = pin.Model()
    inertia = pin.Inertia(0.541, np.array([0.085, 0.0, 0.0]), np.diag([1e-4, 1.15e-2, 1.15e-2]))
    parent = 0
    for i, offset in enumerate((0.0, 0.3)):
        parent = model.addJoint(parent, pin.JointModelRY(),
                                pin.SE3(np.eye(3), np.array([offset, 0.0, 0.0])), f"joint{i + 1}")
        model.appendBodyToJoint(parent, inertia, pin.SE3.Identity())
    return model


def panda() -> pin.Model:
    """Franka Panda from example-robot-data, fingers locked (7 joints)."""
    model = pin.buildModelFromUrdf(str(_robots_dir() / "panda_description/urdf/panda.urdf"))
    locked = [model.getJointId(f"panda_finger_joint{i}") for i in (1, 2)]
    return pin.buildReducedModel(model, locked, pin.neutral(model))


def ur5() -> pin.Model:
    """UR5 from example-robot-data (6 joints)."""
    return pin.buildModelFromUrdf(str(_robots_dir() / "ur_description/urdf/ur5_robot.urdf"))


def random_chain(n: int, seed: int) -> pin.Model:
    """A serial chain of random one-dof joints, placements and bodies."""
    rng = np.random.default_rng(seed)
    model = pin.Model()
    parent = 0
    for i in range(n):
        axis = rng.standard_normal(3)
        axis /= np.linalg.norm(axis)
        joint = [pin.JointModelRevoluteUnaligned(axis), pin.JointModelRX(), pin.JointModelRY(),
                 pin.JointModelRZ(), pin.JointModelPrismaticUnaligned(axis)][i % 5]
        placement = pin.SE3(pin.exp3(rng.standard_normal(3)), rng.uniform(-0.3, 0.3, 3))
        parent = model.addJoint(parent, joint, placement, f"j{i}")
        rot = pin.exp3(rng.standard_normal(3))
        model.appendBodyToJoint(
            parent, pin.Inertia(rng.uniform(0.2, 3.0), rng.uniform(-0.2, 0.2, 3),
                                rot @ np.diag(rng.uniform(0.005, 0.1, 3)) @ rot.T),
            pin.SE3.Identity())
    return model


ARMS = {
    "two_link_planar": two_link_planar,
    "panda": panda,
    "ur5": ur5,
    "random_chain_12": lambda: random_chain(12, 12),
    "random_chain_30": lambda: random_chain(30, 30),
}


def motion(x: np.ndarray, t: float) -> tuple[np.ndarray, ...]:
    """q, dq, ddq, d3q at time t of the quartic whose Taylor coefficients are x."""
    q, dq, ddq, d3q, d4q = x
    return (q + t * dq + t * t / 2 * ddq + t**3 / 6 * d3q + t**4 / 24 * d4q,
            dq + t * ddq + t * t / 2 * d3q + t**3 / 6 * d4q,
            ddq + t * d3q + t * t / 2 * d4q,
            d3q + t * d4q)


def pinocchio_dtau(model, data, q, dq, ddq, d3q) -> np.ndarray:
    """Exact dtau/dt from pin.computeRNEADerivatives."""
    dtau_dq, dtau_dv, M = pin.computeRNEADerivatives(model, data, q, dq, ddq)
    M = np.triu(M)
    return dtau_dq @ dq + dtau_dv @ ddq + (M + np.triu(M, 1).T) @ d3q


def fd_rnead(model, data, x) -> np.ndarray:
    """The torque's 2nd derivative by a central difference of Pinocchio's exact dtau."""
    return (pinocchio_dtau(model, data, *motion(x, FD_STEP))
            - pinocchio_dtau(model, data, *motion(x, -FD_STEP))) / (2 * FD_STEP)


def fd_rnea5(model, data, x) -> np.ndarray:
    """The torque's 2nd derivative by the 5-point second difference of pin.rnea."""
    h = FD5_STEP
    tau = [pin.rnea(model, data, *motion(x, k * h)[:3]) for k in (-2, -1, 0, 1, 2)]
    return (-tau[0] + 16 * tau[1] - 30 * tau[2] + 16 * tau[3] - tau[4]) / (12 * h * h)


def median_us(func, repeat: int, timer) -> float:
    """Median over ``repeat`` runs of the time per call in [us] (each run lasts ~20 ms)."""
    timer_obj = timeit.Timer(func, timer=timer)
    number, _ = timer_obj.autorange()
    number = max(1, number // 10)
    return statistics.median(timer_obj.repeat(repeat=repeat, number=number)) / number * 1e6


def main(argv: list[str] | None = None) -> None:
    """Run the benchmark and print a Markdown table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7, help="timing repeats (median)")
    parser.add_argument("--timer", choices=("cpu", "wall"), default="cpu",
                        help="thread CPU time (robust on a shared machine) or wall clock")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    timer = time.thread_time if args.timer == "cpu" else time.perf_counter

    print(f"pinocchio {pin.__version__}, numpy {np.__version__}, timer: {args.timer}, "
          f"median of {args.repeat}; times in us per call")
    print()
    print("| arm | n | vsc | rnea | rnead | fd_rnead | fd_rnea5 | vsc/rnead | vsc/fd_rnead "
          "| err fd_rnead | err fd_rnea5 |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    rng = np.random.default_rng(args.seed)
    for name, build in ARMS.items():
        model = build()
        data = model.createData()
        x = rng.standard_normal((5, model.nv))
        exact = dynamics.time_derivatives(model, *x)
        t_vsc = median_us(lambda: dynamics.time_derivatives(model, *x), args.repeat, timer)
        t_rnea = median_us(lambda: pin.rnea(model, data, *x[:3]), args.repeat, timer)
        t_rnead = median_us(lambda: pin.computeRNEADerivatives(model, data, *x[:3]),
                            args.repeat, timer)
        t_fd = median_us(lambda: fd_rnead(model, data, x), args.repeat, timer)
        t_fd5 = median_us(lambda: fd_rnea5(model, data, x), args.repeat, timer)
        scale = max(1.0, float(np.max(np.abs(exact.ddtau))))
        err_fd = float(np.max(np.abs(fd_rnead(model, data, x) - exact.ddtau))) / scale
        err_fd5 = float(np.max(np.abs(fd_rnea5(model, data, x) - exact.ddtau))) / scale
        print(f"| {name} | {model.nv} | {t_vsc:.1f} | {t_rnea:.1f} | {t_rnead:.1f} | {t_fd:.1f} "
              f"| {t_fd5:.1f} | {t_vsc / t_rnead:.1f} | {t_vsc / t_fd:.2f} "
              f"| {err_fd:.1e} | {err_fd5:.1e} |")


if __name__ == "__main__":
    main()
