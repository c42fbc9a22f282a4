"""Fault campaign of ``vsc simulate`` and the commands that write: nothing lost, nothing left.

Real ``python -m vsc`` processes are interrupted (SIGINT, SIGTERM, SIGKILL) while they
simulate and while they write, write into read-only and full file systems (small tmpfs
mounts; skipped where mounting is not permitted), run concurrently into one folder, and
are pointed with ``--force`` at folders and files of the user's. Each case asserts that
the user's files are byte-identical afterwards, that no staging folder or temporary file
stays, and that what is published is a complete run (its manifest lists exactly its
files, its results load).

The moments are reached without hooks in vsc: "during the simulation" is when the
progress bar has started on stderr, "during writing" is when the staging folder holds
results.npz (the plot and the 3-D page, which take far longer to write, follow).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from processes import default_sigint

import vsc
from vsc.__main__ import main
from vsc.scenario import bundled_scenario_path
from vsc.simulation import Results

#: The vsc under test (the subprocesses import the same one).
ROOT = Path(vsc.__file__).resolve().parent.parent

#: Files of the user's, put next to and inside output folders [name -> bytes].
USER_FILES = {"notes.txt": b"my notes\n", "data/raw.bin": bytes(range(256)) * 4}


def scenario_file(folder: Path, name: str = "faulty", duration: float = 0.2) -> Path:
    """The bundled fig2 scenario (two-link arm) renamed and cut to ``duration`` [s]."""
    text = bundled_scenario_path("fig2").read_text(encoding="utf-8")
    text = text.replace('name = "fig2"', f'name = "{name}"')
    text = re.sub(r"(?m)^duration = 12\.0", f"duration = {duration}", text)
    path = folder / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def put_user_files(folder: Path) -> dict[Path, bytes]:
    """Write the user's files into ``folder``; return their paths and contents."""
    files = {}
    for name, data in USER_FILES.items():
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        files[path] = data
    return files


def assert_kept(files: dict[Path, bytes]) -> None:
    """Every user file is still there, byte for byte."""
    for path, data in files.items():
        assert path.is_file(), f"{path} was lost"
        assert path.read_bytes() == data, f"{path} was changed"


def hidden(folder: Path) -> list[str]:
    """Dot entries of ``folder`` (staging folders, temporary files, probes)."""
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def assert_complete_run(out: Path) -> None:
    """``out`` is one whole run: results load, and no temporary file is inside.

    With a manifest, it lists exactly the files present.
    """
    names = sorted(p.name for p in out.iterdir())
    assert "results.npz" in names
    Results.load(out / "results.npz")
    assert not [n for n in names if n.endswith(".tmp") or n.endswith(".part")], names
    manifest = out / ".vsc-run.json"
    if manifest.is_file():
        listed = json.loads(manifest.read_text())["files"]
        assert sorted(listed + [".vsc-run.json"]) == names


class Run:
    """A ``python -m vsc`` subprocess whose stderr is collected in the background."""

    def __init__(self, args: list[str], cwd: Path):
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        self.proc = subprocess.Popen([sys.executable, "-m", "vsc", *args], cwd=cwd, env=env,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     preexec_fn=default_sigint)
        self.err = b""
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for chunk in iter(lambda: self.proc.stderr.read1(4096), b""):
            self.err += chunk

    def wait(self, timeout: float = 240.0) -> int:
        """Wait for the end; return the exit status."""
        rc = self.proc.wait(timeout)
        self._reader.join(10)
        self.proc.stdout.close()
        return rc

    @property
    def stderr(self) -> str:
        """What the process wrote on stderr so far."""
        return self.err.decode("utf-8", "replace")


def run(args: list[str], cwd: Path) -> tuple[int, str]:
    """Run ``python -m vsc args`` to the end; return its status and stderr."""
    proc = Run(args, cwd)
    rc = proc.wait()
    return rc, proc.stderr


def one_error_line(err: str) -> str:
    """The stderr of a user error: no traceback, the last line ``vsc: error: ...``."""
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines and lines[-1].startswith("vsc: error: "), err
    return lines[-1]


def wait_until(condition, proc: Run, timeout: float = 180.0) -> None:
    """Poll ``condition()`` every millisecond until it holds (the process still running)."""
    deadline = time.monotonic() + timeout
    while not condition():
        if proc.proc.poll() is not None:
            pytest.fail(f"the run ended (status {proc.proc.returncode}) before the moment "
                        f"to interrupt it: {proc.stderr[-2000:]}")
        if time.monotonic() > deadline:
            proc.proc.kill()
            pytest.fail("the moment to interrupt the run never came")
        time.sleep(0.001)


def staging_with_results(parent: Path, name: str) -> bool:
    """Whether a staging folder of ``name`` in ``parent`` holds results.npz already."""
    try:
        entries = list(parent.iterdir())
    except OSError:
        return False
    return any(p.name.startswith(f".{name}.") and p.is_dir() and (p / "results.npz").exists()
               for p in entries)


SIGNALS = {"SIGINT": (signal.SIGINT, 130), "SIGTERM": (signal.SIGTERM, 143),
           "SIGKILL": (signal.SIGKILL, -signal.SIGKILL)}


# ------------------------------------------------------------------- signals


@pytest.mark.parametrize("name", list(SIGNALS))
def test_signal_during_the_simulation(tmp_path, name):
    """A run interrupted while it simulates writes nothing and leaves nothing."""
    sig, status = SIGNALS[name]
    scenario = scenario_file(tmp_path, duration=120.0)
    files = put_user_files(tmp_path)
    proc = Run(["simulate", str(scenario), "--out", "out", "--no-html"], tmp_path)
    wait_until(lambda: "vsc [" in proc.stderr, proc)
    proc.proc.send_signal(sig)
    assert proc.wait() == status
    assert not (tmp_path / "out").exists()
    assert_kept(files)
    assert hidden(tmp_path) == []
    if sig != signal.SIGKILL:
        assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("name", list(SIGNALS))
def test_signal_while_writing(tmp_path, name):
    """A run interrupted while it writes publishes nothing and loses nothing.

    SIGINT/SIGTERM leave no staging folder; after SIGKILL the next run into the same place
    clears the killed run's staging folder and publishes a complete run.
    """
    sig, status = SIGNALS[name]
    scenario = scenario_file(tmp_path)
    files = put_user_files(tmp_path)
    proc = Run(["simulate", str(scenario), "--out", "out", "--no-progress"], tmp_path)
    wait_until(lambda: staging_with_results(tmp_path, "out"), proc)
    proc.proc.send_signal(sig)
    assert proc.wait() == status
    assert not (tmp_path / "out").exists()
    assert_kept(files)
    if sig != signal.SIGKILL:
        assert hidden(tmp_path) == []
        assert "Traceback" not in proc.stderr
    assert main(["simulate", str(scenario), "--out", str(tmp_path / "out"), "--no-progress",
                 "--no-html", "--no-plot"]) == 0
    assert_complete_run(tmp_path / "out")
    assert hidden(tmp_path) == []
    assert_kept(files)


def test_leftovers_that_are_not_provably_vsc_are_kept(tmp_path):
    """Folders that only look like a killed run's staging folder survive the next run.

    No manifest, a live owner, or a file the manifest does not list: not provably vsc's.
    """
    scenario = scenario_file(tmp_path)
    lookalike = tmp_path / ".out.vsc-staging-1-abc"
    lookalike.mkdir()
    (lookalike / "mine.txt").write_text("not vsc's")
    alive = tmp_path / f".out.vsc-staging-{os.getpid()}-abc"
    alive.mkdir()
    (alive / ".vsc-run.json").write_text(json.dumps({"files": [], "pid": os.getpid()}))
    extra = tmp_path / ".out.vsc-staging-2-abc"
    extra.mkdir()
    (extra / ".vsc-run.json").write_text(json.dumps({"files": ["results.npz"], "pid": 2}))
    (extra / "diary.txt").write_text("mine")
    assert main(["simulate", str(scenario), "--out", str(tmp_path / "out"), "--no-html",
                 "--no-plot", "--no-progress"]) == 0
    assert (lookalike / "mine.txt").read_text() == "not vsc's"
    assert alive.is_dir() and (extra / "diary.txt").read_text() == "mine"


# ------------------------------------------------------------------- file systems


@pytest.fixture
def mount(tmp_path):
    """Mount a tmpfs (``mount(options)``), unmounted afterwards; skip if not permitted."""
    point = tmp_path / "mnt"
    point.mkdir()
    mounted = []

    def do(options: str) -> Path:
        cmd = ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(point)]
        if mounted:
            cmd = ["mount", "-o", f"remount,{options}", str(point)]
        try:
            done = subprocess.run(cmd, capture_output=True, timeout=10)
        except (OSError, subprocess.TimeoutExpired) as exc:
            pytest.skip(f"cannot mount a tmpfs here: {exc}")
        if done.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
        mounted.append(point)
        return point

    yield do
    if mounted:
        subprocess.run(["umount", "-l", str(point)], capture_output=True, timeout=10)


def test_read_only_folder(tmp_path, mount):
    """Writing into a read-only file system: one error line before the run, files kept."""
    scenario = scenario_file(tmp_path)
    folder = mount("size=1m")
    files = put_user_files(folder)
    mount("ro")
    rc, err = run(["simulate", str(scenario), "--out", str(folder / "out"), "--no-progress"],
                  tmp_path)
    assert rc == 2
    line = one_error_line(err)
    assert "Read-only" in line
    assert "max position error" not in err
    assert_kept(files)
    assert hidden(folder) == [] and not (folder / "out").exists()


def test_full_disk_keeps_what_was_written(tmp_path, mount):
    """A disk too small for the 3-D page: results and plot are still published.

    The page's failure is one error line (exit 2); no temporary file stays.
    """
    scenario = scenario_file(tmp_path)
    folder = mount("size=200k")
    files = put_user_files(folder)
    rc, err = run(["simulate", str(scenario), "--out", str(folder / "out"), "--no-progress"],
                  tmp_path)
    assert rc == 2
    line = one_error_line(err)
    assert "animation.html" in line and "No space left" in line
    out = folder / "out"
    assert_complete_run(out)
    assert (out / "faulty.png").is_file() or (out / "fig2.png").is_file()
    assert not (out / "animation.html").exists()
    assert_kept(files)
    assert hidden(folder) == []


def test_disk_too_full_for_the_results(tmp_path, mount):
    """A disk too small for results.npz: one error line naming the file, nothing left."""
    scenario = scenario_file(tmp_path)
    folder = mount("size=8k")
    rc, err = run(["simulate", str(scenario), "--out", str(folder / "out"), "--no-progress"],
                  tmp_path)
    assert rc == 2
    line = one_error_line(err)
    assert f"{folder / 'out' / 'results.npz'}: No space left" in line
    assert sorted(p.name for p in folder.iterdir()) == []


def test_force_onto_a_read_only_run_folder(tmp_path, capsys):
    """--force onto a vsc run that is read-only: one line before the run, nothing moved.

    The run folder is made read-only by a read-only bind mount of itself (skipped where
    mounting is not permitted); the earlier run stays byte for byte and no
    ``.<out>.vsc-old-*`` or staging folder is left next to it.
    """
    scenario = scenario_file(tmp_path)
    out = tmp_path / "out"
    fast = ["--no-html", "--no-plot", "--no-progress"]
    assert main(["simulate", str(scenario), "--out", str(out), *fast]) == 0
    capsys.readouterr()
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    for cmd in (["mount", "--bind", str(out), str(out)],
                ["mount", "-o", "remount,bind,ro", str(out)]):
        done = subprocess.run(cmd, capture_output=True, timeout=10)
        if done.returncode != 0:
            subprocess.run(["umount", str(out)], capture_output=True, timeout=10)
            pytest.skip(f"cannot bind-mount read-only here: {done.stderr.decode().strip()}")
    try:
        rc = main(["simulate", str(scenario), "--out", str(out), "--force", *fast])
        captured = capsys.readouterr()
        assert rc == 2
        line = one_error_line(captured.err)
        assert "read-only" in line and "nothing was moved" in line, line
        assert "max position error" not in captured.out  # refused before the run
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before
        assert hidden(tmp_path) == []
    finally:
        subprocess.run(["umount", str(out)], capture_output=True, timeout=10)


# ------------------------------------------------------------------- concurrency


@pytest.mark.parametrize("force", [False, True])
def test_concurrent_runs_into_one_folder(tmp_path, force):
    """Two runs into one folder: one complete run is published, never a mix.

    At least one succeeds, a failing one says so in one line, nothing else is left.
    """
    scenario = scenario_file(tmp_path)
    args = ["simulate", str(scenario), "--out", "out", "--no-progress", "--no-html"]
    if force:
        args.append("--force")
    procs = [Run(args, tmp_path) for _ in range(2)]
    statuses = [p.wait() for p in procs]
    assert 0 in statuses, [p.stderr for p in procs]
    for status, proc in zip(statuses, procs):
        if status != 0:
            assert status == 2
            assert "exists already" in one_error_line(proc.stderr)
    assert_complete_run(tmp_path / "out")
    assert hidden(tmp_path) == []


# ------------------------------------------------------------------- --force


def test_force_never_replaces_a_users_folder(tmp_path, capsys):
    """--force over a folder of the user's: refused before the run, every file kept."""
    scenario = scenario_file(tmp_path)
    out = tmp_path / "mine"
    files = put_user_files(out)
    rc = main(["simulate", str(scenario), "--out", str(out), "--force", "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "not even with --force" in one_error_line(err)
    assert_kept(files)
    assert sorted(p.name for p in out.iterdir()) == ["data", "notes.txt"]
    assert hidden(tmp_path) == []


def test_force_over_a_vsc_run_with_a_users_file(tmp_path, capsys):
    """A vsc run folder to which the user added a file is no longer replaced."""
    scenario = scenario_file(tmp_path)
    out = tmp_path / "out"
    fast = ["--no-html", "--no-plot", "--no-progress"]
    assert main(["simulate", str(scenario), "--out", str(out), *fast]) == 0
    (out / "analysis.txt").write_text("mine")
    before = (out / "results.npz").read_bytes()
    rc = main(["simulate", str(scenario), "--out", str(out), "--force", *fast])
    assert rc == 2
    assert "analysis.txt" in one_error_line(capsys.readouterr().err)
    assert (out / "analysis.txt").read_text() == "mine"
    assert (out / "results.npz").read_bytes() == before


@pytest.mark.parametrize("target", [".", "..", "~"])
def test_force_over_the_current_parent_or_home_folder(tmp_path, monkeypatch, capsys, target):
    """--out . / .. / ~ with --force: one error line before the run, nothing touched."""
    work = tmp_path / "work"
    scenario = scenario_file(tmp_path)
    files = put_user_files(work)
    files.update(put_user_files(tmp_path))
    monkeypatch.chdir(work)
    monkeypatch.setenv("HOME", str(tmp_path))
    out = str(tmp_path) if target == "~" else target
    rc = main(["simulate", str(scenario), "--out", out, "--force", "--no-progress"])
    captured = capsys.readouterr()
    assert rc == 2
    one_error_line(captured.err)
    assert "max position error" not in captured.out
    assert_kept(files)
    assert hidden(work) == [] and hidden(tmp_path) == []


def test_force_over_a_file(tmp_path, capsys):
    """--out naming an existing file: refused, the file kept."""
    scenario = scenario_file(tmp_path)
    out = tmp_path / "report.txt"
    out.write_bytes(b"my report")
    rc = main(["simulate", str(scenario), "--out", str(out), "--force", "--no-progress"])
    assert rc == 2
    one_error_line(capsys.readouterr().err)
    assert out.read_bytes() == b"my report"


@pytest.mark.parametrize("command", ["plot", "view"])
def test_plot_and_page_never_replace_a_users_file(tmp_path, capsys, command):
    """`vsc plot --out` / `vsc view --html` never replace a file of the user's.

    Refused even with --force, the file kept; vsc's own earlier output only with --force.
    """
    scenario = scenario_file(tmp_path)
    out = tmp_path / "run"
    assert main(["simulate", str(scenario), "--out", str(out), "--no-html", "--no-plot",
                 "--no-progress"]) == 0
    capsys.readouterr()
    suffix, option = (".png", "--out") if command == "plot" else (".html", "--html")
    mine = tmp_path / f"mine{suffix}"
    mine.write_bytes(b"the user's own file")
    argv = [command, str(out / "results.npz"), option, str(mine), "--force"]
    rc = main(argv)
    assert rc == 2
    assert "not written by vsc" in one_error_line(capsys.readouterr().err)
    assert mine.read_bytes() == b"the user's own file"
    ours = tmp_path / f"ours{suffix}"
    argv = [command, str(out / "results.npz"), option, str(ours)]
    assert main(argv) == 0
    assert main(argv) == 2
    assert "--force" in one_error_line(capsys.readouterr().err)
    assert main(argv + ["--force"]) == 0
    assert hidden(tmp_path) == []


# ------------------------------------------------------------------- single runs

def _variant(folder: Path, base: str, name: str, edit) -> Path:
    """A bundled scenario cut to 0.05 s, renamed and changed by ``edit(text) -> text``."""
    text = bundled_scenario_path(base).read_text(encoding="utf-8")
    text = text.replace(f'name = "{base}"', f'name = "{name}"')
    text = re.sub(r"(?m)^duration = 12\.0", "duration = 0.05", text)
    path = folder / f"{name}.toml"
    path.write_text(edit(text), encoding="utf-8")
    return path


#: Single-run faults of the fault campaign: (bundled base, edit, what the one line says).
SINGLE_RUN_CASES = {
    "dt_1e-300": ("fig2", lambda t: re.sub(r"(?m)^dt = 2\.5e-3", "dt = 1e-300", t),
                  [r"dt = 1e-300: must be in \[5e-08, 0\.005\] s", "RK4 steps"]),
    "perturbation_1e6": ("fig2", lambda t: t + "perturbation = 1e6\n",
                         [r"\[initial\.perturbation\]", "not physical",
                          r"deflection q - theta = 1e\+06 rad", "outside the device's range"]),
    "plant_stiffness_1e-6": ("fig2", lambda t: t + "\n[plant]\nstiffness = 1e-6\n",
                             [r"\[plant\.stiffness\]", r"\[1\.32e-05, 0\.0004\]",
                              r"a factor in \[0\.15, 3\.788\] keeps every joint's"]),
    "encoder_counts_1": ("fig2_digital", lambda t: t + "\n[sensing]\nencoder_counts = 1\n",
                         [r"\[sensing\.encoder_counts\]", ">= 256", "quantum"]),
    "delay_1000": ("fig2_digital", lambda t: t + "\n[sensing]\ndelay = 1000\n",
                   [r"sensing\.delay = 1000: must be an integer in \[0, 49\]",
                    "50 periods"]),
}


@pytest.mark.parametrize("case", list(SINGLE_RUN_CASES))
def test_a_single_run_fault_is_one_clear_line_before_the_run(tmp_path, capsys, case):
    """Each case ends in exit 2 and one line naming the key and what is valid; no output."""
    base, edit, says = SINGLE_RUN_CASES[case]
    scenario = _variant(tmp_path, base, case.replace(".", "_"), edit)
    out = tmp_path / "out"
    rc = main(["simulate", str(scenario), "--out", str(out), "--no-progress", "--no-html",
               "--no-plot"])
    captured = capsys.readouterr()
    assert rc == 2, captured.err
    line = one_error_line(captured.err)
    for pattern in says:
        assert re.search(pattern, line), (pattern, line)
    assert "max position error" not in captured.out
    assert not out.exists() and hidden(tmp_path) == []


def test_the_valid_stiffness_factors_named_are_valid(tmp_path):
    """The [plant] stiffness range the error names is the range that builds (edges inside)."""
    from vsc.scenario import load_scenario

    def build(factor: float):
        return load_scenario(_variant(tmp_path, "fig2", "factor", lambda t: t + (
            f"\n[plant]\nstiffness = {factor!r}\n"))).build()

    for factor in (0.151, 3.78):
        build(factor)
    for factor in (0.149, 3.79):
        with pytest.raises(vsc.exceptions.ScenarioError, match=r"\[plant\.stiffness\]"):
            build(factor)


def test_the_step_count_bound_of_the_api(tmp_path):
    """simulate() refuses dt or substeps beyond the step bound, with the valid range.

    All before any work (no law is evaluated, nothing compiles); a run that would not fit
    in memory is refused for that first (tests/test_simulation.py).
    """
    from vsc.exceptions import ParameterError
    from vsc.scenario import load_scenario
    from vsc.simulation import simulate

    plant, controller, x0, _ = load_scenario("fig2").build()
    with pytest.raises(ParameterError, match=r"dt = 1e-12: must be in \[1\.2e-08, 0\.001\] s "
                       r"for this 12 s run"):
        simulate(plant, controller, duration=12.0, x0=x0, dt=1e-12, sample_period=1e-3)
    with pytest.raises(ParameterError, match=r"substeps = 1000000: must be an integer in "
                       r"\[1, 100000\]"):
        simulate(plant, controller, duration=1.0, x0=x0, substeps=10**6)
    with pytest.raises(ParameterError, match="sensing.delay = 5: must be an integer in "
                       r"\[0, 4\]"):
        simulate(plant, controller, duration=0.005, x0=x0, mode="sampled", control_period=1e-3,
                 sensing={"delay": 5})
