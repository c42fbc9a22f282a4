"""Fault cases of ``vsc sweep`` at the sizes of issue 18, with real processes (minutes).

1. ``--tries`` times: a clean output of a 300-run study without its last 60 rows, then two
   ``vsc sweep --resume`` processes into it started at the same moment (a real race, no
   help from the script). Prints per try both exit statuses, the refused one's error
   line, the rows, the duplicate run ids and whether the content hash equals that of a
   clean sweep.
2. ``kill -9`` of a real ``dask scheduler`` (127.0.0.1) mid-sweep (resuming a clean
   output without its last 100 rows, 10 rows after it started), then a new scheduler
   and worker and ``--resume``: the first sweep's exit status and error line, its
   ``error`` rows, then the rows, ``error`` rows and hash after the resume.

The content hash is sha256 of the rows sorted by run id, without the columns that name
the worker or time the run. Usage: ``python scripts/sweep_faults.py [--tries 5]``.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT),
                                                   os.environ.get("PYTHONPATH", "")]))
TIMING = {"worker", "run_time", "cpu_time", "wall_time", "compile_time"}
STUDY = """\
name = "many"
scenario = "fig2_sampled"
repeats = 2

[set]
"simulation.duration" = 0.002

[axes]
"plant.motor_inertia" = { low = 0.9, high = 1.1, samples = 150, method = "lhs" }
"""


def content(out: Path) -> tuple[int, int, int, str]:
    """Rows, duplicate run ids, error rows and the content hash of an output."""
    import pyarrow.parquet as pq

    rows = []
    for part in sorted((out / "runs").glob("part-*.parquet")):
        rows += pq.read_table(part).to_pylist()
    ids = [r["run_id"] for r in rows]
    clean = [{k: (None if isinstance(v, float) and math.isnan(v) else v)
              for k, v in sorted(r.items()) if k not in TIMING}
             for r in sorted(rows, key=lambda r: r["run_id"])]
    digest = hashlib.sha256(json.dumps(clean, sort_keys=True).encode()).hexdigest()
    return len(rows), len(ids) - len(set(ids)), sum(r["status"] == "error" for r in rows), \
        digest


def partial(src: Path, dst: Path, drop: int) -> None:
    """A copy of a finished output without the parts of its last ``drop`` rows."""
    shutil.copytree(src, dst)
    parts = sorted((dst / "runs").glob("part-*.parquet"))
    import pyarrow.parquet as pq

    while drop > 0 and parts:
        part = parts.pop()
        drop -= pq.read_metadata(part).num_rows
        part.unlink()


def vsc(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "vsc", *args], env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def first_error(stderr: str) -> str:
    return next((line for line in stderr.splitlines() if line.startswith("vsc: error")), "")


@contextlib.contextmanager
def dask_cluster(folder: Path):
    """A `dask scheduler` and one `dask worker` on 127.0.0.1."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    with open(folder / "dask.log", "a") as log:
        scheduler = subprocess.Popen(["dask", "scheduler", "--host", "127.0.0.1", "--port",
                                      str(port), "--dashboard-address", "127.0.0.1:0"],
                                     env=ENV, stdout=log, stderr=subprocess.STDOUT)
        worker = subprocess.Popen(["dask", "worker", address, "--nthreads", "1",
                                   "--nworkers", "1", "--host", "127.0.0.1",
                                   "--no-dashboard", "--death-timeout", "60"], env=ENV,
                                  stdout=log, stderr=subprocess.STDOUT)
        try:
            yield address, scheduler
        finally:
            for proc in (worker, scheduler):
                if proc.poll() is None:
                    proc.kill()
                proc.wait(timeout=30)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tries", type=int, default=5)
    args = parser.parse_args()
    import logging

    import distributed

    from vsc.sweep import load_study, run_study

    folder = Path(tempfile.mkdtemp(prefix="vsc-sweep-faults-"))
    path = folder / "many.toml"
    path.write_text(STUDY, encoding="utf-8")
    study = load_study(path)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                                  dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR,
                                  env={"PYTHONPATH": ENV["PYTHONPATH"]}) as local, \
            distributed.Client(local) as client:
        run_study(study, folder / "clean", client=client, progress=False, batch_size=10)
        reference = content(folder / "clean")[3]
        print(f"clean sweep: {content(folder / 'clean')[0]} rows")
        print("try | exit A | exit B | refused line | rows | dup | same hash")
        for attempt in range(args.tries):
            out = folder / f"race{attempt}"
            partial(folder / "clean", out, drop=60)
            command = ["sweep", str(path), "--out", str(out), "--scheduler",
                       local.scheduler_address, "--resume", "--batch", "10", "--no-progress"]
            a, b = vsc(*command), vsc(*command)
            (_, err_a), (_, err_b) = a.communicate(timeout=600), b.communicate(timeout=600)
            rows, dup, _, digest = content(out)
            line = first_error(err_a) or first_error(err_b)
            print(f"{attempt} | {a.returncode} | {b.returncode} | {line[:110]} | {rows} | "
                  f"{dup} | {digest == reference}")
    out = folder / "killed"
    partial(folder / "clean", out, drop=100)
    before = len(list((out / "runs").glob("part-*.parquet")))
    with dask_cluster(folder) as (address, scheduler):
        sweep = vsc("sweep", str(path), "--out", str(out), "--scheduler", address, "--batch",
                    "5", "--no-progress", "--worker-timeout", "300", "--resume")
        while (len(list((out / "runs").glob("part-*.parquet"))) < before + 2
               and sweep.poll() is None):
            time.sleep(0.01)
        os.kill(scheduler.pid, signal.SIGKILL)
        _, err = sweep.communicate(timeout=300)
    rows, dup, errors, _ = content(out)
    print(f"kill -9 scheduler: exit {sweep.returncode}, {first_error(err)}")
    print(f"  kept {rows} rows, {errors} error rows, {dup} duplicates")
    with dask_cluster(folder) as (address, _):
        resume = vsc("sweep", str(path), "--out", str(out), "--scheduler", address,
                     "--resume", "--no-progress", "--worker-timeout", "300")
        _, err = resume.communicate(timeout=600)
    rows, dup, errors, digest = content(out)
    print(f"  --resume: exit {resume.returncode}, {rows} rows, {errors} error rows, "
          f"{dup} duplicates, same hash as clean: {digest == reference}")


if __name__ == "__main__":
    main()
