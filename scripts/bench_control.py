"""µs per control-law evaluation on the two-link arm and Panda (issue 3, §9).

Times one static-FL step (law (23), second-order preload stiffness) and one dynamic-FL
step (law (30), k = τ_k), both exact and compiled, and the Python controllers, beside a
"Pinocchio-only" dynamic-FL step whose τ̈ comes from finite differences of ``pin.rnea``
and the floor ``pin.crba + pin.computeRNEADerivatives``, all in the same process. It is
the control rows of ``scripts/bench.py`` (which also covers UR5, long chains, simulations
and the scaling sweep) for these two arms.

Usage: ``python scripts/bench_control.py [--quick]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench  # noqa: E402  (scripts/bench.py, the shared measuring code)

ARMS = (("two_link_planar", "two_link_planar", 2), ("panda", "panda", 7))


def main(argv: list[str] | None = None) -> int:
    """Measure and print the table; return 0."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    args = parser.parse_args(argv)
    repeats, target = (20, 0.05) if args.quick else (60, 0.2)
    info = bench.machine()
    print(f"machine: {info['cpu']}, {info['cores']} cores, load {info['load_average'][0]:.1f}")
    print(f"{'arm':16s} {'floor':>7s} {'peer':>7s} {'sFL nb':>7s} {'dFL nb':>7s} "
          f"{'sFL py':>8s} {'dFL py':>8s} {'dFL/floor':>9s} {'dFL/peer':>8s}  [µs]")
    for name, source, n in ARMS:
        row = bench.bench_arm(name, source, n, repeats, target, 0.05, None)
        print(f"{name:16s} {row['floor']:7.1f} {row['peer']:7.1f} "
              f"{row.get('static_fl_compiled', float('nan')):7.1f} "
              f"{row.get('dyn_fl_compiled', float('nan')):7.1f} {row['static_fl_python']:8.1f} "
              f"{row['dyn_fl_python']:8.1f} "
              f"{row.get('dyn_fl_compiled', float('nan')) / row['floor']:9.2f} "
              f"{row.get('dyn_fl_compiled', float('nan')) / row['peer']:8.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
