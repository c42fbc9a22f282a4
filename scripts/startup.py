"""Start-up time of the vsc CLI and of ``import vsc``, for one or more source trees (issue 15).

For each tree (put first on ``PYTHONPATH``), interleaved round by round so that the trees
see the same machine load, it prints the best of ``--repeat`` runs of

- ``help``: ``python -m vsc --help`` (wall time in [s]),
- ``simulate``: ``python -m vsc simulate fig2 --duration 0.01 --no-plot --no-html --out
  <tmp> --force`` (wall time in [s]; one unmeasured run first, so numba's cache is warm),
- ``import``: the cumulative time of ``vsc`` that ``python -X importtime -c "import vsc"``
  reports (in [s]),

and whether yourdfpy was imported by ``import vsc``.

Usage: ``python scripts/startup.py [--repeat 5] TREE [TREE ...]``, e.g.
``python scripts/startup.py /work/main .``.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _env(tree: Path) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(tree)}


def _wall(tree: Path, args: list[str]) -> float:
    """Wall time in [s] of ``python <args>`` with ``tree`` on the path."""
    start = time.perf_counter()
    subprocess.run([sys.executable, *args], env=_env(tree), check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=900)
    return time.perf_counter() - start


def _import_time(tree: Path) -> float:
    """Cumulative import time in [s] of the package ``vsc`` (``-X importtime``)."""
    out = subprocess.run([sys.executable, "-X", "importtime", "-c", "import vsc"],
                         env=_env(tree), check=True, capture_output=True, text=True,
                         timeout=300)
    found = re.search(r"\|\s*(\d+)\s*\|\s*vsc\s*$", out.stderr, re.M)
    if not found:
        raise RuntimeError(f"no 'vsc' line in -X importtime's output of {tree}")
    return int(found.group(1)) * 1e-6


def _imports_yourdfpy(tree: Path) -> bool:
    code = "import sys, vsc; print('yourdfpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], env=_env(tree), check=True,
                         capture_output=True, text=True, timeout=300)
    return out.stdout.strip() == "True"


def main(argv: list[str] | None = None) -> int:
    """Measure and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trees", nargs="+", type=Path)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    trees = [t.resolve() for t in args.trees]
    with tempfile.TemporaryDirectory() as tmp:
        simulate = ["-m", "vsc", "simulate", "fig2", "--duration", "0.01", "--no-plot",
                    "--no-html", "--out", str(Path(tmp) / "x"), "--force"]
        for tree in trees:  # warm numba's cache of each tree
            _wall(tree, simulate)
        best = {t: {"help": float("inf"), "simulate": float("inf"), "import": float("inf")}
                for t in trees}
        for _ in range(args.repeat):
            for tree in trees:
                row = best[tree]
                row["help"] = min(row["help"], _wall(tree, ["-m", "vsc", "--help"]))
                row["simulate"] = min(row["simulate"], _wall(tree, simulate))
                row["import"] = min(row["import"], _import_time(tree))
    print(f"best of {args.repeat}, wall time [s]; load average {os.getloadavg()[0]:.1f}")
    print(f"{'tree':40s} {'--help':>8s} {'simulate':>9s} {'import vsc':>11s}  yourdfpy")
    for tree in trees:
        row = best[tree]
        print(f"{str(tree):40s} {row['help']:8.2f} {row['simulate']:9.2f} "
              f"{row['import']:11.2f}  {_imports_yourdfpy(tree)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
