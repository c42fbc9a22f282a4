"""Tests of a study's provenance, streaming checks, compile-once and cluster security.

Provenance: what every Parquet part and row records (versions, fingerprint, ``[set]``,
units), run ids over the content of the files a scenario names and the vsc version, and
what ``--resume`` refuses. Streaming: ``--check`` of a 10^6-run grid never generates its
runs. Security: a local sweep listens on 127.0.0.1 only, and a sweep through a TLS
scheduler and worker on loopback (a CA made here) gives the rows of the local cluster.
The runs are 0.05 s of the fig2 references under a zero-order hold.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import ipaddress
import json
import keyword
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vsc._version import __version__
from vsc.exceptions import ScenarioError, StudyOutputError
from vsc.sweep import load_study, read_runs, run_study
from vsc.sweep import runner as runner_module
from vsc.sweep.runner import MARKER_FILE, METADATA_KEY, RUNS_DIR
from vsc.sweep.study import CHECK_LIMIT, MAX_RUNS, METRIC_UNITS, column_name

ROOT = Path(__file__).resolve().parents[1]

SMALL = """\
name = "small"
scenario = "fig2_sampled"
repeats = 1
seed = 3

[set]
"simulation.duration" = 0.05

[axes]
controller = [{ type = "dynamic_fl", gains = "paper" }, { type = "motor_pd" }]
"plant.motor_inertia" = [0.9, 1.1]
"plant.link_mass" = { low = 0.9, high = 1.1, samples = 2, method = "lhs" }

[metrics]
keep = ["q_max", "k_max", "compile_time"]
"""


def write(folder: Path, text: str, name: str = "study.toml") -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def child_env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT), os.environ.get("PYTHONPATH", "")]))


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    import logging

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                  silence_logs=logging.ERROR, env=child_env()) as local:
        with distributed.Client(local) as client:
            yield local, client


def rows_of(out: Path) -> list[dict]:
    return sorted(read_runs(out).to_pylist(), key=lambda r: r["run"])


def part_files(out: Path) -> list[Path]:
    return sorted((out / RUNS_DIR).glob("part-*.parquet"))


# --------------------------------------------------------------------------------------
# Provenance.
# --------------------------------------------------------------------------------------


def test_every_part_records_versions_units_and_the_study(tmp_path, cluster):
    """Every part records the versions, the study and units; every row its vsc_version.

    Column names are Python identifiers (pandas attribute access and query).
    """
    import pyarrow.parquet as pq

    _, client = cluster
    study = load_study(write(tmp_path, SMALL))
    out = tmp_path / "out"
    run_study(study, out, client=client, progress=False, batch_size=3,
              batch_seconds=3600)
    parts = part_files(out)
    assert len(parts) == 3  # 8 runs in parts of 3
    for part in parts:
        schema = pq.read_schema(part)
        info = json.loads(schema.metadata[METADATA_KEY])
        assert info["vsc_version"] == __version__
        for name, dist in (("numba", "numba"), ("numpy", "numpy"), ("pyarrow", "pyarrow"),
                           ("pinocchio", "pin")):
            assert info[f"{name}_version"] == importlib.metadata.version(dist)
        assert info["fingerprint"] == study.fingerprint
        assert info["set"] == {"simulation.duration": 0.05}
        assert info["scenario"]["name"] == "fig2_sampled"
        assert info["columns"] == {"plant__motor_inertia": "plant.motor_inertia",
                                   "plant__link_mass": "plant.link_mass"}
        assert set(info["units"]) == set(schema.names)  # a unit for every column
        for metric in study.metrics:
            assert info["units"][metric] == METRIC_UNITS[metric]
            assert schema.field(metric).metadata[b"unit"] == METRIC_UNITS[metric].encode()
        assert schema.field("plant__link_mass").metadata[b"key"] == b"plant.link_mass"
    rows = rows_of(out)
    assert len(rows) == 8 and {r["vsc_version"] for r in rows} == {__version__}
    for name in rows[0]:
        assert name.isidentifier() and not keyword.iskeyword(name), name
    info = json.loads((out / MARKER_FILE).read_text())
    assert info["vsc_version"] == __version__ and info["vsc_versions"] == [__version__]


def test_column_names_map_dotted_keys():
    """Dots and list indices become double underscores; the mapping is the documented one."""
    assert column_name("plant.link_mass") == "plant__link_mass"
    assert column_name("references.k[0].amplitude") == "references__k__0__amplitude"
    assert column_name("plant.motor_inertia[1]") == "plant__motor_inertia__1"


def test_an_axis_whose_column_collides_is_refused(tmp_path):
    """Two keys mapping to one column (or onto a row column) are refused at their line."""
    text = ('scenario = "fig2"\n[axes]\n"plant.link_mass" = [1.0, 1.1]\n'
            '"plant.link-mass" = [1.0, 1.2]\n')
    with pytest.raises(ScenarioError, match="would be the column 'plant__link_mass'") as info:
        load_study(write(tmp_path, text))
    assert info.value.line == 4


def test_run_ids_hash_the_content_of_the_named_files_and_the_vsc_version(tmp_path):
    """Run ids change with the bytes of the URDF and VSA file and with the vsc version.

    Touching the files with the same bytes changes nothing.
    """
    robots = ROOT / "robots"
    shutil.copy(robots / "two_link_planar.urdf", tmp_path / "arm.urdf")
    shutil.copy(robots / "two_link_planar.vsa.toml", tmp_path / "arm.vsa.toml")
    scenario = (ROOT / "vsc" / "scenarios" / "fig2_sampled.toml").read_text(encoding="utf-8")
    scenario = scenario.replace('source = "two_link_planar"', 'source = "arm.urdf"')
    assert 'source = "arm.urdf"' in scenario
    write(tmp_path, scenario, "arm.toml")
    path = write(tmp_path, SMALL.replace('"fig2_sampled"', '"arm.toml"'))

    def ids() -> tuple[str, list[str]]:
        study = load_study(path)
        return study.fingerprint, [r.run_id for r in study.runs()]

    first = ids()
    assert len(set(first[1])) == 8
    os.utime(tmp_path / "arm.urdf", ns=(1, 1))  # same bytes, other mtime
    assert ids() == first
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(urdf.read_text() + "\n<!-- edited -->\n")
    edited = ids()
    assert edited[0] != first[0] and not set(edited[1]) & set(first[1])
    vsa = tmp_path / "arm.vsa.toml"  # the default VSA file next to the URDF
    vsa.write_text(vsa.read_text() + "\n# edited\n")
    again = ids()
    assert again[0] != edited[0] and not set(again[1]) & set(edited[1])
    study = load_study(path)
    other = [r.run_id for r in study.runs(vsc_version="0.0.1")]
    assert not set(other) & set(again[1])


def test_resume_refuses_another_vsc_version_unless_allowed(tmp_path, cluster, monkeypatch,
                                                          capsys):
    """--resume of another version's output is refused unless --allow-version-change.

    Refused: one line, exit 2. Allowed: the missing rows are added, old rows keep
    0.0.1, study.json lists both versions, every run is there once.
    """
    from vsc.__main__ import main

    local, client = cluster
    path = write(tmp_path, SMALL)
    study = load_study(path)
    out = tmp_path / "out"
    monkeypatch.setattr(runner_module, "_version", lambda: "0.0.1")
    run_study(study, out, client=client, progress=False, batch_size=3,
              batch_seconds=3600)
    monkeypatch.undo()
    part_files(out)[-1].unlink()  # the last 2 rows are missing now
    old = {r["run_id"] for r in rows_of(out)}
    assert len(old) == 6
    args = ["sweep", str(path), "--out", str(out), "--scheduler", local.scheduler_address,
            "--resume", "--no-progress"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "computed by vsc 0.0.1" in err[0]
    assert "--allow-version-change" in err[0]
    assert main(args + ["--allow-version-change"]) == 0
    rows = rows_of(out)
    assert sorted(r["run_id"] for r in rows) == sorted(r.run_id for r in
                                                      study.runs(vsc_version="0.0.1"))
    assert {r["vsc_version"] for r in rows if r["run_id"] in old} == {"0.0.1"}
    assert {r["vsc_version"] for r in rows if r["run_id"] not in old} == {__version__}
    info = json.loads((out / MARKER_FILE).read_text())
    assert info["vsc_version"] == "0.0.1" and info["vsc_versions"] == ["0.0.1", __version__]


def test_workers_of_another_vsc_version_are_refused(cluster, monkeypatch):
    """A cluster whose workers run another vsc than the sweep is refused, naming both."""
    from vsc.exceptions import ParameterError

    _, client = cluster
    runner_module._check_worker_versions(client, "tcp://here")  # the same vsc: fine
    monkeypatch.setattr(runner_module, "__version__", "9.9.9")
    with pytest.raises(ParameterError, match=f"runs vsc {__version__} .*install the same"):
        runner_module._check_worker_versions(client, "tcp://here")


def test_resume_refuses_changed_metrics(tmp_path, cluster):
    """A changed [metrics] keep would leave columns half null: --resume refuses it."""
    _, client = cluster
    text = SMALL.replace('"plant.motor_inertia" = [0.9, 1.1]\n', "")
    out = tmp_path / "out"
    run_study(load_study(write(tmp_path, text)), out, client=client, progress=False)
    changed = load_study(write(tmp_path, text.replace('"k_max", ', ''), "b.toml"))
    with pytest.raises(StudyOutputError, match=r"\[metrics\] changed \(keep \['q_max', "
                       r"'k_max', 'compile_time'\] -> \['q_max', 'compile_time'\]"):
        run_study(changed, out, client=client, progress=False, resume=True)


def test_output_of_format_1_is_read_and_plotted_but_not_resumed(tmp_path):
    """An output of format 1 (dotted columns) still reads and plots; --resume refuses it."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from vsc.sweep import plot_study

    study = load_study(write(tmp_path, SMALL))
    out = tmp_path / "old"
    (out / RUNS_DIR).mkdir(parents=True)
    rows = [{"run_id": r.run_id, "run": r.index, "repeat": r.repeat, "seed": r.seed,
             "plant.motor_inertia": r.values["plant.motor_inertia"],
             "plant.link_mass": r.values["plant.link_mass"],
             "controller": r.values["controller"]["type"], "status": "ok",
             "diverged": False, "diverged_time": float("nan"), "error": None,
             "worker": "h:1", "q_max": 1e-3 * (1 + r.index), "k_max": 1e-2,
             "compile_time": 0.0} for r in study.runs()]
    pq.write_table(pa.Table.from_pylist(rows), out / RUNS_DIR / "part-000000.parquet")
    marker = {"vsc_study_output": 1, **study.describe(), "vsc_version": "0.5.0"}
    (out / MARKER_FILE).write_text(json.dumps(marker))
    (out / "study.toml").write_text(SMALL)
    assert read_runs(out).num_rows == 8
    assert read_runs(out).column("plant.link_mass").to_pylist()[0] == rows[0][
        "plant.link_mass"]
    written = plot_study(out, study)
    assert {p.name for p in written} >= {"q_max_vs_axes.png"}
    with pytest.raises(StudyOutputError, match="output format 1"):
        run_study(study, out, resume=True, progress=False, client=object())


# --------------------------------------------------------------------------------------
# Streaming checks.
# --------------------------------------------------------------------------------------

MILLION = """\
name = "million"
scenario = "fig2_sampled"

[set]
"simulation.duration" = 0.05

[axes]
"plant.motor_inertia" = { start = 0.8, stop = 1.2, num = 100 }
"plant.link_mass" = { start = 0.8, stop = 1.2, num = 100 }
"initial.perturbation" = { start = 0.0, stop = 0.01, num = 100 }
"""


def test_check_of_a_million_run_grid_counts_without_generating(tmp_path, capsys,
                                                              monkeypatch):
    """--check of 100 x 100 x 100 runs counts them and never generates a run.

    What it validates is bounded by the distinct values, not the runs: one scenario per
    value of each axis (300, all different), the ``[set]`` base and one combination.
    (``python scripts/bench_check.py`` times it: the issue's bound is 10 s.)
    """
    from vsc.__main__ import main
    from vsc.scenario import Scenario
    from vsc.sweep.study import Study

    def forbidden(self, *args, **kwargs):
        raise AssertionError("--check generated the runs")

    built = []
    from_dict = Scenario.from_dict.__func__

    def counted(cls, data, *args, **kwargs):
        built.append(json.dumps(data, sort_keys=True, default=str))
        return from_dict(cls, data, *args, **kwargs)

    monkeypatch.setattr(Study, "runs", forbidden)
    monkeypatch.setattr(Scenario, "from_dict", classmethod(counted))
    path = write(tmp_path, MILLION)
    study = load_study(path)
    built.clear()  # loading the study builds its base scenario once
    assert main(["sweep", str(path), "--check"]) == 0
    assert "1000000 runs, all scenarios valid" in capsys.readouterr().out
    distinct = sum(axis.size for axis in study.axes)
    assert study.run_count == 10**6 and distinct == 300
    # + the base scenario read by `vsc sweep`, the base with [set], one combination
    assert distinct <= len(built) <= distinct + 3
    assert len(set(built)) >= distinct  # each value of each axis placed on its own


def test_large_study_still_finds_a_bad_value_and_a_conflicting_combination(tmp_path):
    """Past CHECK_LIMIT runs, bad values and conflicting combinations are still found.

    A bad grid value is found alone; a controller type that conflicts with the base's
    gains is named with the index of its first run.
    """
    bad = MILLION.replace('"plant.link_mass" = { start = 0.8',
                          '"plant.link_mass" = { start = -0.2')
    study = load_study(write(tmp_path, bad))
    with pytest.raises(ScenarioError, match=r"plant.link_mass = -0.2: -0.2 must be > 0"
                       ) as info:
        study.validate()
    assert info.value.line == 9 and info.value.key == "axes.plant.link_mass"
    text = ('scenario = "fig2_sampled"\n[set]\n"simulation.duration" = 0.05\n[axes]\n'
            '"controller.type" = ["dynamic_fl", "motor_pd"]\n'
            '"plant.motor_inertia" = { start = 0.8, stop = 1.2, num = 40 }\n'
            '"plant.link_mass" = { start = 0.8, stop = 1.2, num = 40 }\n')
    study = load_study(write(tmp_path, text, "conflict.toml"))
    assert study.run_count == 3200 > CHECK_LIMIT
    with pytest.raises(ScenarioError, match=r"run 1600 \(controller.type = 'motor_pd', "
                       r"plant.motor_inertia = 0.8, plant.link_mass = 0.8") as info:
        study.validate()
    assert info.value.line == 5
    assert list(study.runs())[1600].values["controller.type"] == "motor_pd"


@pytest.mark.parametrize("line, match", [
    ("repeats = 1000000000", r"repeats = 1000000000 is more than the 10000000 runs"),
    ("repeats = 1e9", r"repeats = 1000000000.0 must be a whole number"),
])
def test_huge_repeats_are_refused_at_once(tmp_path, line, match):
    """A study of 10^9 repeats is refused when the file is read (nothing generated)."""
    with pytest.raises(ScenarioError, match=match):
        load_study(write(tmp_path, f'scenario = "fig2"\n{line}\n'))


def test_a_grid_past_the_limit_is_refused_with_its_size(tmp_path):
    """Past MAX_RUNS: a product of axes is refused with its size, a huge grid at once."""
    text = MILLION.replace("num = 100 }", "num = 1000 }")
    with pytest.raises(ScenarioError, match=f"the study has 1000000000 runs .*more than the "
                       f"{MAX_RUNS}"):
        load_study(write(tmp_path, text))
    text = 'scenario = "fig2"\n[axes]\n"simulation.dt" = {start = 1e-4, stop = 1e-3, '
    with pytest.raises(ScenarioError, match="num = 100000000000 is more than"):
        load_study(write(tmp_path, text + "num = 100000000000}\n"))


# --------------------------------------------------------------------------------------
# Compile once, security.
# --------------------------------------------------------------------------------------


def listening(pids: set[int]) -> list[tuple[str, int]]:
    import psutil

    return [(c.laddr.ip, c.laddr.port) for c in psutil.net_connections("inet")
            if c.status == psutil.CONN_LISTEN and c.pid in pids]


def test_local_sweep_listens_on_loopback_only_and_compiles_first(tmp_path, capsys):
    """A local sweep listens on 127.0.0.1 only and compiles its laws before the workers.

    Every listening socket of the sweep's process and its workers, seen while rows
    arrive, is on 127.0.0.1.
    """
    import psutil

    seen: list[tuple[str, int]] = []

    def look(row):
        me = psutil.Process()
        pids = {me.pid} | {p.pid for p in me.children(recursive=True)}
        seen.extend(listening(pids))

    study = load_study(write(tmp_path, SMALL)).with_overrides(repeats=1)
    summary = run_study(study, tmp_path / "out", workers=1, progress=True, on_row=look,
                        dashboard="127.0.0.1:0")
    assert summary.done == 8
    assert len(seen) >= 3 * 8  # scheduler, its HTTP server, worker, nanny ...
    assert {ip for ip, _ in seen} == {"127.0.0.1"}, seen
    err = capsys.readouterr().err
    assert "compiling the kernels of 2 law(s) once" in err
    assert "vsc sweep: dashboard at http://127.0.0.1:" in err  # the announced one
    # The first row of each law in the worker found the kernels compiled: it loaded
    # them from the disk cache (the compile_time column is that load).
    assert all(r["status"] == "ok" for r in rows_of(tmp_path / "out"))


def make_certificates(folder: Path) -> dict[str, Path]:
    """A self-signed CA and a certificate for 127.0.0.1 signed by it (PEM files)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    now = datetime.datetime.now(datetime.timezone.utc)

    def name(text: str) -> x509.Name:
        return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, text)])

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (x509.CertificateBuilder().subject_name(name("vsc test CA"))
          .issuer_name(name("vsc test CA")).public_key(ca_key.public_key())
          .serial_number(x509.random_serial_number())
          .not_valid_before(now - datetime.timedelta(minutes=5))
          .not_valid_after(now + datetime.timedelta(days=1))
          .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
          .sign(ca_key, hashes.SHA256()))
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (x509.CertificateBuilder().subject_name(name("127.0.0.1"))
            .issuer_name(ca.subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.SubjectAlternativeName(
                [x509.IPAddress(ipaddress.ip_address("127.0.0.1")),
                 x509.DNSName("localhost")]), critical=False)
            .sign(ca_key, hashes.SHA256()))
    files = {"ca": folder / "ca.pem", "cert": folder / "cert.pem", "key": folder / "key.pem"}
    files["ca"].write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    files["cert"].write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    files["key"].write_bytes(key.private_bytes(serialization.Encoding.PEM,
                                               serialization.PrivateFormat.PKCS8,
                                               serialization.NoEncryption()))
    return files


def test_tls_scheduler_and_worker_give_the_rows_of_the_local_cluster(tmp_path, cluster,
                                                                    capsys):
    """A TLS scheduler and worker on loopback give the rows of the local cluster.

    Without a client certificate the sweep is refused in one line.
    """
    pytest.importorskip("cryptography")
    from vsc.__main__ import main

    _, client = cluster
    tls = make_certificates(tmp_path)
    options = ["--tls-ca-file", str(tls["ca"]), "--tls-cert", str(tls["cert"]),
               "--tls-key", str(tls["key"])]
    info = tmp_path / "scheduler.json"
    procs = [subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--protocol", "tls",
         "--host", "127.0.0.1", "--port", "0", "--dashboard-address", "127.0.0.1:0",
         "--scheduler-file", str(info), *options], env=child_env(),
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not info.is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(info.read_text())["address"]
        assert address.startswith("tls://127.0.0.1:")
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads",
             "1", "--host", "127.0.0.1", "--no-dashboard", *options], env=child_env(),
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        path = write(tmp_path, SMALL)
        out = tmp_path / "tls"
        assert main(["sweep", str(path), "--out", str(out), "--scheduler", address,
                     "--no-progress", *options]) == 0
        local = tmp_path / "local"
        run_study(load_study(path), local, client=client, progress=False)
        keep = ["run_id", "run", "plant__motor_inertia", "plant__link_mass", "controller",
                "status", "q_max", "k_max", "vsc_version"]
        assert ([{k: r[k] for k in keep} for r in rows_of(out)]
                == [{k: r[k] for k in keep} for r in rows_of(local)])
        capsys.readouterr()
        assert main(["sweep", str(path), "--out", str(tmp_path / "half"), "--scheduler",
                     address, "--no-progress", "--tls-ca-file", str(tls["ca"])]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--tls-cert" in err[0]
        # No certificate at all (and none in Dask's configuration): no connection. (In a
        # child process: a failed distributed.Client breaks later clients of its process.)
        plain = subprocess.run(
            [sys.executable, "-m", "vsc", "sweep", str(path), "--out", str(tmp_path / "p"),
             "--scheduler", address, "--no-progress"], env=child_env(), text=True,
            capture_output=True, timeout=300)
        err = plain.stderr.strip().splitlines()
        assert plain.returncode == 2 and len(err) == 1, plain.stderr
        assert err[0].startswith("vsc: error: ") and "--tls-cert" in err[0]
        assert not (tmp_path / "p" / RUNS_DIR).exists()
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in reversed(procs):
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
