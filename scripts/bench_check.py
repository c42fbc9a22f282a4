"""Time ``vsc sweep FILE --check`` of a 10^6-run grid (issue 18: at most 10 s).

Writes a study of three 100-point grid axes on ``fig2_sampled`` (10^6 runs) to a temporary
folder and times ``python -m vsc sweep FILE --check`` in a child process (the import of
vsc included), ``--repeat`` times; prints each wall time [s] and the load average.

    python scripts/bench_check.py
    python scripts/bench_check.py --num 200     # 8 x 10^6 runs
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

STUDY = """\
name = "check_bench"
scenario = "fig2_sampled"

[set]
"simulation.duration" = 2.0

[axes]
"plant.motor_inertia" = {{ start = 0.8, stop = 1.2, num = {num} }}
"plant.link_mass" = {{ start = 0.8, stop = 1.2, num = {num} }}
"initial.perturbation" = {{ start = 0.0, stop = 0.01, num = {num} }}
"""


def main(argv: list[str] | None = None) -> int:
    """Time the check; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num", type=int, default=100, help="points per axis")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT),
                                                       os.environ.get("PYTHONPATH", "")]))
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "check_bench.toml"
        path.write_text(STUDY.format(num=args.num), encoding="utf-8")
        for _ in range(args.repeat):
            load = " ".join(f"{v:.1f}" for v in os.getloadavg())
            start = time.perf_counter()
            done = subprocess.run([sys.executable, "-m", "vsc", "sweep", str(path), "--check"],
                                  env=env, capture_output=True, text=True)
            wall = time.perf_counter() - start
            print(f"{args.num ** 3} runs: {wall:.2f} s (exit {done.returncode}, load {load}): "
                  f"{done.stdout.strip() or done.stderr.strip().splitlines()[-1]}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
