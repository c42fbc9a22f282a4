"""The first sweep after an install: a cold numba cache against a warm one.

Runs a study in child processes, each with ``NUMBA_CACHE_DIR`` set to a fresh temporary
folder (cold), then again on the cache the first run filled (warm); with
``--no-compile-first`` the cold run is repeated with the kernels compiled by the workers
themselves (the behaviour before compile-first). Prints the wall times [s] and the load
average before and after each run (the machine may be shared).

    python scripts/bench_first_sweep.py control_rate --workers 2
    python scripts/bench_first_sweep.py robustness --workers 2 --no-compile-first
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = """
import sys
from vsc.sweep import load_study, run_study
summary = run_study(load_study(sys.argv[1]), sys.argv[2], workers=int(sys.argv[3]),
                    force=True, progress=False, compile_first=sys.argv[4] == "1")
assert summary.done == summary.total, summary
"""


def load() -> str:
    """The 1, 5 and 15 minute load averages."""
    return " ".join(f"{v:.1f}" for v in os.getloadavg())


def timed(label: str, study: str, workers: int, cache: Path, out: Path,
          compile_first: bool) -> float:
    """Run the study in a child process on ``cache``; print and return its wall time [s]."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache),
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    before = load()
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", CHILD, study, str(out), str(workers),
                    "1" if compile_first else "0"], env=env, check=True)
    wall = time.perf_counter() - start
    print(f"{label:<28} {wall:8.1f} s   load {before} -> {load()}", flush=True)
    return wall


def main(argv: list[str] | None = None) -> int:
    """Measure a cold and a warm first sweep; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("study", help="a bundled study name or a study file")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--no-compile-first", action="store_true",
                        help="also time a cold run whose workers compile for themselves")
    args = parser.parse_args(argv)
    folder = Path(tempfile.mkdtemp(prefix="vsc-first-sweep-"))
    try:
        cold = timed("cold, compile first", args.study, args.workers, folder / "cache1",
                     folder / "out", True)
        warm = timed("warm", args.study, args.workers, folder / "cache1", folder / "out",
                     True)
        print(f"cold / warm = {cold / warm:.2f}")
        if args.no_compile_first:
            timed("cold, workers compile", args.study, args.workers, folder / "cache2",
                  folder / "out", False)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
