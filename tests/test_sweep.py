"""Tests of vsc.sweep: study files, their validation, and sweeps on a real LocalCluster.

One module-wide ``distributed.LocalCluster`` of two single-threaded worker processes runs
every sweep (in-process through ``client=``, in a subprocess through ``--scheduler``).
The runs are 0.1 s of the fig2 references under a zero-order hold.
"""

from __future__ import annotations

import copy
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from processes import default_sigint

from vsc.exceptions import ScenarioError, StudyOutputError
from vsc.scenario import Scenario, load_scenario, run_scenario
from vsc.sweep import load_study, read_runs, run_study
from vsc.sweep.runner import MARKER_FILE, RUNS_DIR
from vsc.sweep.study import Study, bundled_studies

ROOT = Path(__file__).resolve().parents[1]

TINY = """\
name = "tiny"
scenario = "fig2_sampled"
repeats = 2
seed = 7

[set]
"simulation.duration" = 0.1

[axes]
controller = [{ type = "dynamic_fl", gains = "paper" }, { type = "motor_pd" }]
"simulation.control_period" = [5e-4, 1e-3]
"plant.motor_inertia" = { low = 0.9, high = 1.1, samples = 2, method = "lhs" }

[metrics]
settling_time = 0.05
"""


def write(tmp_path: Path, text: str, name: str = "study.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    import logging

    env = {"PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0", silence_logs=logging.ERROR,
                                  env=env) as local:
        with distributed.Client(local) as client:
            yield local, client


def rows_of(out: Path) -> list[dict]:
    return sorted(read_runs(out).to_pylist(), key=lambda r: r["run"])


# --------------------------------------------------------------------------------------
# Study files (no cluster).
# --------------------------------------------------------------------------------------


def test_runs_are_the_product_of_axes_times_joint_samples_times_repeats(tmp_path):
    """2 controllers x 2 periods x 2 joint LHS samples x 2 repeats = 16 distinct runs."""
    study = load_study(write(tmp_path, TINY))
    runs = list(study.runs())
    assert study.run_count == len(runs) == 16 == study.validate()
    assert len({r.run_id for r in runs}) == 16
    assert [r.index for r in runs] == list(range(16))
    assert {r.seed for r in runs} == {7, 8} and {r.repeat for r in runs} == {0, 1}
    inertia = sorted({r.values["plant.motor_inertia"] for r in runs})
    assert len(inertia) == 2 and all(0.9 <= v <= 1.1 for v in inertia)
    # Latin hypercube: one sample in each half of the range.
    assert inertia[0] < 1.0 < inertia[1]
    again = [r.run_id for r in load_study(write(tmp_path, TINY, "b.toml")).runs()]
    assert again == [r.run_id for r in runs]  # ids are stable: --resume relies on it


def test_lhs_puts_one_sample_in_each_stratum_and_random_is_seeded():
    """LHS of n samples has exactly one sample in each of the n equal strata per axis."""
    base = {"scenario": "fig2", "seed": 3, "axes": {
        "plant.motor_inertia": {"low": 0.5, "high": 1.5, "samples": 20, "method": "lhs"},
        "plant.link_mass": {"low": 1.0, "high": 100.0, "samples": 20, "method": "lhs",
                            "scale": "log"}}}
    runs = list(Study.from_dict(base).runs())
    b = np.array([r.values["plant.motor_inertia"] for r in runs])
    m = np.array([r.values["plant.link_mass"] for r in runs])
    assert sorted(np.floor((b - 0.5) * 20).astype(int)) == list(range(20))
    assert sorted(np.floor(np.log10(m) / 2 * 20).astype(int)) == list(range(20))
    rnd = copy.deepcopy(base)
    for spec in rnd["axes"].values():
        spec["method"] = "random"
    first = [r.values for r in Study.from_dict(rnd).runs()]
    assert first == [r.values for r in Study.from_dict(rnd).runs()]
    rnd["seed"] = 4
    assert first != [r.values for r in Study.from_dict(rnd).runs()]


def test_grid_axis_linear_and_log():
    """{start, stop, num} is numpy's linspace, scale = "log" its geomspace."""
    study = Study.from_dict({"scenario": "fig2", "axes": {
        "simulation.dt": {"start": 1e-4, "stop": 1e-2, "num": 3, "scale": "log"},
        "initial.perturbation": {"start": 0.0, "stop": 0.1, "num": 5}}})
    assert study.axes[0].values == pytest.approx((1e-4, 1e-3, 1e-2), rel=1e-12)
    assert study.axes[1].values == tuple(np.linspace(0.0, 0.1, 5))
    assert study.run_count == 15


@pytest.mark.parametrize("line, key, match, lineno", [
    ('"simulation.contrl_period" = [1e-3]', "axes.simulation.contrl_period",
     "did you mean 'control_period'", 6),
    ('"references.k[1].amplitud" = [1.0]', "axes.references.k[1].amplitud",
     "did you mean 'amplitude'", 6),
    ('"references.k[5].amplitude" = [1.0]', "axes.references.k[5].amplitude",
     "index 5 is out of range", 6),
    ('"plant.motor_inerta" = {low = 0.9, high = 1.1, samples = 3}',
     "axes.plant.motor_inerta", "did you mean 'motor_inertia'", 6),
    ('"simulation.dt" = {start = 1e-4, stop = 1e-3, nm = 3}', "axes.simulation.dt.nm",
     "did you mean 'num'", 6),
    ('"plant.link_mass" = {low = 1.2, high = 0.8, samples = 3}', "axes.plant.link_mass",
     "must be < high", 6),
    ('"simulation.dt" = {start = -1e-4, stop = 1e-3, num = 3}', "axes.simulation.dt",
     "must be > 0", 6),
    ('"simulation.dt" = {start = 0, stop = 1e-3, num = 3, scale = "log"}',
     "axes.simulation.dt", "log grid needs start > 0", 6),
    ('"plant.link_mass" = {low = 0.8, high = 1.2, samples = 3, method = "lsh"}',
     "axes.plant.link_mass.method", "did you mean 'lhs'", 6),
])
def test_bad_key_or_range_is_a_file_line_error_with_a_suggestion(tmp_path, line, key, match,
                                                                   lineno):
    """Unknown dotted keys and bad ranges raise ScenarioError(path, key, line) before runs."""
    text = f'scenario = "fig2"\n\n[set]\n"simulation.duration" = 0.1\n[axes]\n{line}\n'
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError, match=match) as info:
        load_study(path).validate()
    assert info.value.key == key
    assert info.value.line == lineno
    assert info.value.path == str(path)
    assert f"{path}:{lineno}" in str(info.value)


def test_unknown_study_key_and_set_key(tmp_path):
    """A misspelt top-level or [set] key is refused with the nearest valid one and line."""
    with pytest.raises(ScenarioError, match="did you mean 'repeats'") as info:
        load_study(write(tmp_path, 'scenario = "fig2"\nrepeat = 2\n'))
    assert info.value.line == 2
    text = 'scenario = "fig2"\n[set]\n"simulation.durration" = 0.1\n'
    with pytest.raises(ScenarioError, match="did you mean 'duration'") as info:
        load_study(write(tmp_path, text)).validate()
    assert info.value.line == 3 and info.value.key == "set.simulation.durration"


def test_first_invalid_generated_scenario_is_named_with_its_axis_values(tmp_path):
    """fig2 has gains = "paper": its motor_pd run is invalid, reported before any run."""
    text = ('scenario = "fig2"\n[axes]\n"simulation.dt" = [1e-3, 2e-3]\n'
            '"controller.type" = ["dynamic_fl", "motor_pd"]\n')
    with pytest.raises(ScenarioError, match=r"run 1 \(simulation.dt = 0.001, "
                       r"controller.type = 'motor_pd', seed = 0\).*no outer-loop gains"
                       ) as info:
        load_study(write(tmp_path, text)).validate()
    assert info.value.line == 4


def test_bundled_study_is_valid():
    """Every bundled study loads and all its scenarios pass Scenario.from_dict."""
    assert "control_rate" in bundled_studies()
    for name in bundled_studies():
        study = load_study(name)
        assert study.validate() == study.run_count > 0


# --------------------------------------------------------------------------------------
# Sweeps on the cluster.
# --------------------------------------------------------------------------------------


def test_rows_equal_direct_runs(tmp_path, cluster):
    """One row per run; its axis values and metrics equal a direct run_scenario."""
    _, client = cluster
    study = load_study(write(tmp_path, TINY))
    out = tmp_path / "out"
    # batch_seconds: a part is written per 5 rows only (not also after 10 s, which a loaded
    # machine reaches between rows)
    summary = run_study(study, out, client=client, progress=False, batch_size=5,
                        batch_seconds=3600.0)
    assert summary.done == summary.total == 16 and summary.errors == 0
    assert len(list((out / RUNS_DIR).glob("part-*.parquet"))) == 4
    rows = rows_of(out)
    assert [r["run"] for r in rows] == list(range(16))
    assert {r["run_id"] for r in rows} == {r.run_id for r in study.runs()}
    assert len({r["worker"] for r in rows}) == 2  # both worker processes did runs
    for row in rows:
        assert row["status"] == "ok" and not row["diverged"]
        assert row["controller"] in ("dynamic_fl", "motor_pd")
        assert row["saturation"] == 0.0  # no actuation limits: never saturated
    # Recompute one row without the study machinery.
    row = next(r for r in rows if r["controller"] == "dynamic_fl" and r["repeat"] == 1
               and r["simulation__control_period"] == 1e-3)
    scenario = (load_scenario("fig2_sampled")
                .with_simulation(duration=0.1, control_period=1e-3)
                .with_plant(motor_inertia=row["plant__motor_inertia"]))
    results = run_scenario(scenario)
    errors = results.max_error()
    assert row["q_max"] == errors["q"] and row["k_max"] == errors["k"]
    e_q = np.abs(results.q - results.q_des)
    assert row["q_rms"] == pytest.approx(np.sqrt(np.mean(e_q ** 2)), rel=1e-12)
    assert row["q_settled"] == pytest.approx(e_q[results.t >= 0.05].max(), rel=1e-12)
    assert row["q_settled"] <= row["q_max"]
    # Repeats are the same run with another seed: deterministic today.
    twin = next(r for r in rows if r["run"] == row["run"] - 1)
    assert twin["seed"] == row["seed"] - 1 and twin["q_max"] == row["q_max"]
    # Worker processes load each law's kernels once (a run compiles only its own law):
    # per worker and controller, only a first run paid for it.
    by_worker: dict[tuple, list] = {}
    for r in sorted(rows, key=lambda r: r["run"]):
        by_worker.setdefault((r["worker"], r["controller"]), []).append(r["compile_time"])
    for times in by_worker.values():
        assert sum(t > 0 for t in times) <= 1


def test_diverging_run_is_a_row_not_a_failed_sweep(tmp_path, cluster):
    """A motor PD far too fast for its 1 ms hold diverges: diverged=True, time, message."""
    _, client = cluster
    text = ('scenario = "fig2_sampled"\n[set]\n"simulation.duration" = 0.1\n[axes]\n'
            '"controller" = [{type = "motor_pd"}, '
            '{type = "motor_pd", motor_bandwidth = 1e4}]\n')
    out = tmp_path / "out"
    summary = run_study(load_study(write(tmp_path, text)), out, client=client, progress=False)
    assert summary.done == 2 and summary.failed == 1 and summary.errors == 0
    ok, bad = rows_of(out)
    assert ok["status"] == "ok" and not ok["diverged"] and ok["q_max"] < 1e-3
    assert bad["status"] == "diverged" and bad["diverged"]
    assert 0 < bad["diverged_time"] < 0.1
    assert bad["error"].startswith("SimulationDivergedError: simulation diverged at t =")
    assert bad["q_max"] is None


def test_existing_outputs_are_protected(tmp_path, cluster):
    """A non-vsc folder/file is refused even with force; a study output needs resume/force."""
    _, client = cluster
    study = load_study(write(tmp_path, TINY)).with_overrides(repeats=1)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "data.csv").write_text("mine")
    for force in (False, True):
        with pytest.raises(StudyOutputError, match="no vsc study output"):
            run_study(study, foreign, client=client, progress=False, force=force)
    assert [p.name for p in foreign.iterdir()] == ["data.csv"]
    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(StudyOutputError, match="is a file"):
        run_study(study, afile, client=client, progress=False)
    out = tmp_path / "out"
    run_study(study, out, client=client, progress=False)
    assert (out / MARKER_FILE).is_file()
    with pytest.raises(StudyOutputError, match="--resume"):
        run_study(study, out, client=client, progress=False)
    summary = run_study(study, out, client=client, progress=False, resume=True)
    assert summary.done == 0 and summary.skipped == 8
    summary = run_study(study, out, client=client, progress=False, force=True)
    assert summary.done == 8 and len(rows_of(out)) == 8
    other = load_study(write(tmp_path, TINY.replace("0.1\n", "0.05\n"), "other.toml"))
    with pytest.raises(StudyOutputError, match="another study"):
        run_study(other, out, client=client, progress=False, resume=True)


def test_worker_killed_mid_sweep_has_its_runs_redone(tmp_path, cluster):
    """SIGKILL of a worker process mid-sweep: every row is there exactly once."""
    _, client = cluster
    study = load_study(write(tmp_path, TINY.replace("repeats = 2", "repeats = 3")))
    killed: list[int] = []
    busy: list[int] = []

    def kill_one(row):
        if not killed:  # kill the worker with the most runs in progress
            pids = client.run(os.getpid)
            processing = client.processing()
            address = max(pids, key=lambda a: len(processing.get(a, ())))
            busy.append(len(processing.get(address, ())))
            killed.append(pids[address])
            os.kill(pids[address], signal.SIGKILL)

    out = tmp_path / "out"
    summary = run_study(study, out, client=client, progress=False, batch_size=4,
                        in_flight=12, on_row=kill_one)
    assert killed and busy[0] >= 1  # it had runs in progress: they must be redone
    rows = rows_of(out)
    assert summary.total == 24 and len(rows) == 24
    assert sorted(r["run_id"] for r in rows) == sorted(r.run_id for r in study.runs())
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    with pytest.raises(ProcessLookupError):
        os.kill(killed[0], 0)
    client.wait_for_workers(2, timeout=60)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_sweep_keeps_rows_and_resume_completes(tmp_path, cluster, signum):
    """Ctrl-C/SIGTERM of `vsc sweep` keeps every finished row; --resume adds the rest once."""
    local, client = cluster
    text = TINY.replace("repeats = 2", "repeats = 4").replace("0.1\n", "0.2\n")
    path = write(tmp_path, text)
    study = load_study(path)
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT),
                                                       os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, "-m", "vsc", "sweep", str(path), "--out",
                             str(out), "--scheduler", local.scheduler_address, "--batch", "2",
                             "--no-progress"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if len(list((out / RUNS_DIR).glob("part-*.parquet"))) >= 2:
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signum)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr and "--resume" in stderr
    kept = rows_of(out)
    assert 4 <= len(kept) < study.run_count
    assert len({r["run_id"] for r in kept}) == len(kept)
    summary = run_study(study, out, client=client, progress=False, resume=True)
    assert summary.skipped == len(kept) and summary.done == study.run_count - len(kept)
    rows = rows_of(out)
    assert sorted(r["run_id"] for r in rows) == sorted(r.run_id for r in study.runs())
    assert [r["run"] for r in rows] == list(range(study.run_count))


def test_cli_sweep_and_plots(tmp_path, cluster, capsys):
    """`vsc sweep --plot` on an existing cluster writes rows and the per-controller maps."""
    from vsc.__main__ import main

    local, _ = cluster
    path = write(tmp_path, TINY.replace("repeats = 2", "repeats = 1"))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--scheduler",
                 local.scheduler_address, "--plot", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "8 now, 0 earlier" in text
    names = sorted(p.name for p in (out / "plots").iterdir())
    assert names == ["q_max_heatmap_dynamic_fl.png", "q_max_heatmap_motor_pd.png",
                     "q_max_vs_axes.png"]
    assert main(["sweep", str(path), "--out", str(out), "--plot-only", "--metric",
                 "k_rms"]) == 0
    assert (out / "plots" / "k_rms_vs_axes.png").stat().st_size > 1000
    assert main(["sweep", str(path), "--out", str(out), "--scheduler",
                 local.scheduler_address]) == 2
    assert "--resume" in capsys.readouterr().err


def test_from_dict_is_checked_for_every_run():
    """Every generated scenario table passes Scenario.from_dict (the sweep's precondition)."""
    study = load_study("control_rate")
    for run in study.runs():
        Scenario.from_dict(study.scenario_data(run), study.scenario.path)


def test_default_local_cluster_runs_the_study(tmp_path, capsys):
    """Without a scheduler, vsc sweep starts (and stops) its own LocalCluster."""
    from vsc.__main__ import main

    text = TINY.replace("repeats = 2", "repeats = 1").replace(
        '"simulation.control_period" = [5e-4, 1e-3]', '"simulation.control_period" = [1e-3]')
    path = write(tmp_path, text)
    assert main(["sweep", str(path), "--check"]) == 0
    assert "4 runs, all scenarios valid" in capsys.readouterr().out
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1",
                 "--no-progress"]) == 0
    rows = rows_of(out)
    assert len(rows) == 4 and len({r["worker"] for r in rows}) == 1
    assert all(r["status"] == "ok" for r in rows)


#: Imports vsc.sweep with the packages the wheel's build environment lacks made
#: unimportable, and lists each bundled study's law tasks (what setup.py's child compiles).
_WITHOUT_EXTRAS = """
import importlib.abc, json, sys
BLOCKED = ("meshcat", "matplotlib", "pyarrow", "dask", "distributed", "tomli_w")
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"{name} is not in the build environment")
        return None
sys.meta_path.insert(0, Block())
from vsc.sweep import bundled_studies, compile_study, load_study
from vsc.sweep.runner import _law_tasks
print(json.dumps({n: [t["controller"] for t in _law_tasks(load_study(n))]
                  for n in sorted(bundled_studies())}))
print(json.dumps(sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED)))
"""


def test_the_build_can_compile_the_studies_without_the_runtime_extras():
    """setup.py's study child needs only `vsc simulate`'s packages (its build requirements).

    `vsc.sweep` (and `compile_study`) import without meshcat, matplotlib, pyarrow, dask,
    distributed or tomli_w, and every bundled study yields one task per law.
    """
    import json

    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT),
                                                       os.environ.get("PYTHONPATH", "")]))
    done = subprocess.run([sys.executable, "-c", _WITHOUT_EXTRAS], env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    laws, extras = (json.loads(line) for line in done.stdout.strip().splitlines()[-2:])
    assert extras == []
    assert sorted(laws) == sorted(bundled_studies())
    assert laws["robustness"] == ["dynamic_fl", "motor_pd", "sampled_data_per_joint"]
    assert all(laws.values())
