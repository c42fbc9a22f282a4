"""Tests of the ``vsc`` command: exit codes, printed output and the files it writes."""

from __future__ import annotations

import json
import os
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

import vsc.__main__ as cli
from vsc.__main__ import get_argument_parser, main
from vsc.scenario import bundled_scenario_path
from vsc.simulation import Results

SHORT = 0.1  # [s] of fig2 for the simulate tests


def short_fig2(folder: Path, name: str = "short") -> Path:
    """The bundled fig2 scenario cut to SHORT seconds, written to ``folder``."""
    text = bundled_scenario_path("fig2").read_text(encoding="utf-8")
    text = text.replace('name = "fig2"', f'name = "{name}"')
    text = re.sub(r"(?m)^duration = 12\.0", f"duration = {SHORT}", text)
    assert f"duration = {SHORT}" in text
    path = folder / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def one_error_line(err: str) -> str:
    """The stderr of a user error: exactly one line, 'vsc: error: ...', no traceback."""
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("vsc: error: ")
    return lines[0]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """One `vsc simulate` of the short fig2 scenario, from a fresh working folder."""
    work = tmp_path_factory.mktemp("cli")
    scenario = short_fig2(work)
    out = work / "vsc-out" / "short"
    rc = main(["simulate", str(scenario), "--out", str(out), "--no-progress"])
    assert rc == 0
    return out


# --------------------------------------------------------------------------- simulate


def test_simulate_writes_results_plot_and_animation(run_dir):
    """`vsc simulate` writes results.npz, <scenario>.png, animation.html and a manifest."""
    assert sorted(p.name for p in run_dir.iterdir()) == [".vsc-run.json", "animation.html",
                                                          "results.npz", "short.png"]
    manifest = json.loads((run_dir / ".vsc-run.json").read_text())
    assert manifest["files"] == ["results.npz", "short.png", "animation.html"]
    assert manifest["staging"] is False
    results = Results.load(run_dir / "results.npz")
    assert results.t[0] == 0.0 and results.t[-1] == pytest.approx(SHORT)
    assert results.meta["scenario"]["name"] == "short"
    assert results.meta["robot"]["name"] == "two_link_planar"
    errors = results.max_error()
    assert errors["q"] < 1e-8 and errors["k"] < 1e-6
    assert (run_dir / "short.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    page = (run_dir / "animation.html").read_text(encoding="utf-8")
    assert "<html" in page.lower()
    assert not re.search(r"<script[^>]+src=[\"']https?://", page)
    assert not [p for p in run_dir.parent.iterdir() if p.name.startswith(".")]


def test_simulate_output_has_the_umask_modes(run_dir):
    """The published folder and files get the umask's modes, not the private temp ones."""
    mask = os.umask(0)
    os.umask(mask)
    assert run_dir.stat().st_mode & 0o777 == 0o777 & ~mask
    for path in run_dir.iterdir():
        assert path.stat().st_mode & 0o777 == 0o666 & ~mask, path


def test_simulate_prints_the_summary_and_default_folder(tmp_path, monkeypatch, capsys):
    """Without --out the run goes to ./vsc-out/<name>; the summary has errors and timing."""
    scenario = short_fig2(tmp_path, "tiny")
    monkeypatch.chdir(tmp_path)
    rc = main(["simulate", str(scenario), "--no-html", "--no-plot", "--duration", "0.02"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert (tmp_path / "vsc-out" / "tiny" / "results.npz").is_file()
    assert not (tmp_path / "vsc-out" / "tiny" / "tiny.png").exists()
    assert "vsc [" in err  # the progress bar
    for label in ("max position error", "max stiffness error", "simulated time",
                  "wall time", "real-time factor"):
        assert label in out
    results = Results.load(tmp_path / "vsc-out" / "tiny" / "results.npz")
    shown = float(re.search(r"max position error\s+(\S+) rad", out).group(1))
    assert shown == pytest.approx(results.max_error()["q"], rel=1e-3)
    assert re.search(r"simulated time\s+0\.020 s", out)


def test_existing_output_needs_force(tmp_path, capsys):
    """An earlier run needs --force; a folder with a user's file is kept even with --force."""
    scenario = short_fig2(tmp_path, "again")
    out = tmp_path / "out"
    fast = ["--no-html", "--no-plot", "--no-progress", "--duration", "0.01"]
    assert main(["simulate", str(scenario), "--out", str(out), *fast]) == 0
    capsys.readouterr()
    first = (out / "results.npz").read_bytes()
    rc = main(["simulate", str(scenario), "--out", str(out), *fast])
    _, err = capsys.readouterr()
    assert rc == 2
    line = one_error_line(err)
    assert str(out) in line and "--force" in line
    assert (out / "results.npz").read_bytes() == first
    rc = main(["simulate", str(scenario), "--out", str(out), "--force", *fast])
    capsys.readouterr()
    assert rc == 0
    assert sorted(p.name for p in out.iterdir()) == [".vsc-run.json", "results.npz"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["again.toml", "out"]
    (out / "old.txt").write_text("keep me")
    rc = main(["simulate", str(scenario), "--out", str(out), "--force", *fast])
    _, err = capsys.readouterr()
    assert rc == 2
    line = one_error_line(err)
    assert "old.txt" in line and "not even with --force" in line
    assert (out / "old.txt").read_text() == "keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["again.toml", "out"]


def test_failed_simulation_writes_nothing(tmp_path, capsys):
    """A run that fails part-way (σ_d leaves the range) leaves no output folder behind."""
    text = textwrap.dedent("""\
        name = "fails"
        [robot]
        source = "two_link_planar"
        [controller]
        type = "feedforward"
        [references]
        q = { type = "constant", value = 0.1, n = 2 }
        k = { type = "filtered_steps", initial = 60.0, steps = [[0.002, 1.0]], \
bandwidth = 150.0, order = 3 }
        [simulation]
        duration = 0.3
        dt = 1e-3
        sample_period = 1e-3
        """)
    scenario = tmp_path / "fails.toml"
    scenario.write_text(text)
    out = tmp_path / "out"
    rc = main(["simulate", str(scenario), "--out", str(out), "--no-progress"])
    _, err = capsys.readouterr()
    assert rc == 2
    line = one_error_line(err)
    assert "stiffness" in line and "13.2" in line
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fails.toml"]


# --------------------------------------------------------------------------- errors


@pytest.mark.parametrize(("argv", "match"), [
    (["plot", "missing.npz"], "no such file"),
    (["view", "missing.npz", "--html", "x.html"], "no such file"),
    (["simulate", "fig3"], "did you mean 'fig2'"),
    (["inspect", "no_such_robot"], "known robots are"),
    (["gains", "--poles", "-1", "2", "-3", "-4", "--stiffness-poles", "-1", "-2"],
     "not Hurwitz"),
    (["gains", "--poles", "-1", "-2", "-3", "-4"], "both given"),
])
def test_user_errors_exit_2_with_one_line(tmp_path, monkeypatch, capsys, argv, match):
    """A user error prints one 'vsc: error:' line (no traceback) and exits with 2."""
    monkeypatch.chdir(tmp_path)
    rc = main(argv)
    _, err = capsys.readouterr()
    assert rc == 2
    assert re.search(match, one_error_line(err))


def test_scenario_typo_reports_file_line_and_suggestion(tmp_path, capsys):
    """A typo in a scenario file gives the file:line and the nearest key on one line."""
    path = short_fig2(tmp_path)
    text = re.sub(r"(?m)^sample_period =", "sample_perod =", path.read_text())
    assert "sample_perod =" in text
    path.write_text(text)
    line_no = next(i for i, line in enumerate(text.splitlines(), 1)
                   if line.startswith("sample_perod"))
    rc = main(["simulate", str(path), "--out", str(tmp_path / "o")])
    _, err = capsys.readouterr()
    assert rc == 2
    line = one_error_line(err)
    assert f"{path}:{line_no}" in line
    assert "did you mean 'sample_period'" in line


def test_verbose_prints_the_traceback(tmp_path, capsys):
    """With --verbose a user error also prints the traceback (still exit 2)."""
    rc = main(["--verbose", "plot", str(tmp_path / "missing.npz")])
    _, err = capsys.readouterr()
    assert rc == 2
    assert "Traceback" in err
    assert err.strip().splitlines()[-1].startswith("vsc: error: ")


def test_unexpected_error_exits_1_with_traceback(monkeypatch, capsys):
    """A failure that is not a user error (a bug) exits with 1 and shows the traceback."""
    def broken(args):
        raise RuntimeError("boom")

    monkeypatch.setattr(cli, "cmd_robots", broken)
    rc = main(["robots"])
    _, err = capsys.readouterr()
    assert rc == 1
    assert "Traceback" in err and "RuntimeError: boom" in err


def test_usage_errors_and_help(capsys):
    """Usage errors exit 2; --help and --version exit 0."""
    assert main([]) == 2
    assert main(["frobnicate"]) == 2
    assert main(["gains", "--convention", "odd"]) == 2
    capsys.readouterr()
    assert main(["--help"]) == 0
    assert "simulate" in capsys.readouterr().out
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("vsc ")


def test_parser_has_one_function_per_subcommand():
    """Every subcommand maps to its own cmd_* function."""
    parser = get_argument_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    funcs = {name: p.get_default("func") for name, p in sub.choices.items()}
    assert set(funcs) == {"simulate", "plot", "view", "gains", "poles", "robots", "inspect",
                          "scenarios", "sweep", "identify"}
    assert len(set(funcs.values())) == len(funcs)


# --------------------------------------------------------------------------- gains


def test_gains_default_prints_the_paper_gains(capsys):
    """`vsc gains` prints the Sec. V gains and names the "paper" convention."""
    assert main(["gains"]) == 0
    out = capsys.readouterr().out
    for text in ("P_q0 = 3162.3", "P_q1 = 1101.9", "P_q2 = 192.0", "P_q3 = 19.6",
                 "P_k0 = 316.2", "P_k1 = 25.1"):
        assert text in out
    assert 'convention "paper"' in out and "w_tau/10" in out


def test_gains_standard_convention(capsys):
    """Table I read literally (R = w_τ) gives the smaller gains 1000, 464.7, ..., 100, 14.1."""
    assert main(["gains", "--wq", "1e6", "--wk", "1e4", "--wtau", "1",
                 "--convention", "standard"]) == 0
    out = capsys.readouterr().out
    for text in ("P_q0 = 1000.0", "P_q1 = 464.7", "P_q2 = 108.0", "P_q3 = 14.7",
                 "P_k0 = 100.0", "P_k1 = 14.1"):
        assert text in out


@pytest.mark.parametrize(("poles", "stiffness", "position_gains", "stiffness_gains"), [
    # (s+1)(s+2)(s+3)(s+4) = s⁴ + 10 s³ + 35 s² + 50 s + 24;  (s+5)(s+6) = s² + 11 s + 30
    (["-1", "-2", "-3", "-4"], ["-5", "-6"], [24, 50, 35, 10], [30, 11]),
    # (s² + 6 s + 10)(s² + 3 s + 2) = s⁴ + 9 s³ + 30 s² + 42 s + 20;  (s+2)² = s² + 4 s + 4
    (["-3+1j", "-3-1j", "-1", "-2"], ["-2", "-2"], [20, 42, 30, 9], [4, 4]),
])
def test_gains_from_poles(capsys, poles, stiffness, position_gains, stiffness_gains):
    """--poles/--stiffness-poles print the coefficients of the polynomials with those roots."""
    assert main(["gains", "--poles", *poles, "--stiffness-poles", *stiffness]) == 0
    out = capsys.readouterr().out
    for i, value in enumerate(position_gains):
        assert f"P_q{i} = {value:.1f}" in out
    for i, value in enumerate(stiffness_gains):
        assert f"P_k{i} = {value:.1f}" in out


# --------------------------------------------------------------------------- robots


def test_robots_lists_bundled_and_example_robot_data_arms(capsys):
    """`vsc robots` lists two_link_planar (2 revolute, bundled) and panda (7 revolute)."""
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line for line in out.splitlines()[1:] if line.strip()}
    assert re.search(r"two_link_planar\s+bundled\s+2\s+yes\s+2 revolute", rows["two_link_planar"])
    assert re.search(r"panda\s+example-robot-data\s+7\s+yes\s+7 revolute", rows["panda"])
    assert "panda_finger_joint1" in rows["panda"]


def test_inspect_panda(capsys):
    """`vsc inspect panda`: 7 revolute joints with limits, locked fingers, masses, supported."""
    assert main(["inspect", "panda"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"panda_joint1\s+revolute\s+-2\.897\s+2\.897\s+2\.175\s+87", out)
    assert re.search(r"panda_joint4\s+revolute\s+-3\.072\s+-0\.0698", out)
    assert re.search(r"panda_finger_joint1\s+prismatic \(locked\)", out)
    assert "total mass" in out
    assert "supported: yes, 7 joints with panda_finger_joint1, panda_finger_joint2 locked" in out


def test_inspect_unsupported_urdf_says_what_to_lock(tmp_path, capsys):
    """A URDF with a planar joint is reported unsupported, naming the joint to lock."""
    urdf = tmp_path / "slider.urdf"
    urdf.write_text(textwrap.dedent("""\
        <?xml version="1.0"?>
        <robot name="slider">
          <link name="base"/>
          <link name="a"><inertial><mass value="1.0"/><origin xyz="0 0 0"/>
            <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
          <link name="b"><inertial><mass value="0.5"/><origin xyz="0 0 0"/>
            <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
          <joint name="hinge" type="revolute"><parent link="base"/><child link="a"/>
            <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="2"/></joint>
          <joint name="table" type="planar"><parent link="a"/><child link="b"/>
            <axis xyz="0 0 1"/></joint>
        </robot>
        """))
    assert main(["inspect", str(urdf)]) == 0
    out = capsys.readouterr().out
    assert "supported: no" in out
    assert "--lock table" in out and '[robot] lock = ["table"]' in out
    assert main(["inspect", str(urdf), "--lock", "table"]) == 0
    assert "supported: yes, 1 joints with table locked" in capsys.readouterr().out


def test_scenarios_lists_the_bundled_ones(capsys):
    """`vsc scenarios` lists every bundled scenario with its description."""
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for name in ("fig2", "fig2_sampled", "fig2_baseline", "panda", "antagonistic"):
        assert re.search(rf"(?m)^{name}\s+\S", out)
    assert "Fig. 2" in out


# --------------------------------------------------------------------------- plot, view


def test_plot_default_out_and_compare(run_dir, tmp_path, capsys):
    """`vsc plot` writes <stem>.png next to the results; --compare overlays runs into --out."""
    results = run_dir / "results.npz"
    assert main(["plot", str(results)]) == 0
    assert (run_dir / "results.png").read_bytes()[:4] == b"\x89PNG"
    (run_dir / "results.png").unlink()
    cmp = tmp_path / "cmp.png"
    assert main(["plot", str(results), "--compare", str(results), "--out", str(cmp)]) == 0
    assert cmp.read_bytes()[:4] == b"\x89PNG"
    assert f"wrote {cmp}" in capsys.readouterr().out


def test_view_html_writes_an_offline_animation(run_dir, tmp_path, capsys):
    """`vsc view --html FILE` writes a self-contained animation page of the run."""
    page = tmp_path / "anim.html"
    assert main(["view", str(run_dir / "results.npz"), "--html", str(page), "--fps", "20"]) == 0
    text = page.read_text(encoding="utf-8")
    assert "<html" in text.lower()
    assert not re.search(r"<script[^>]+src=[\"']https?://", text)
    assert f"wrote {page}" in capsys.readouterr().out


def test_view_live_prints_a_loopback_url(run_dir, capsys):
    """`vsc view` serves on 127.0.0.1 and prints the URL (no browser here)."""
    assert main(["view", str(run_dir / "results.npz"), "--no-block", "--no-browser",
                 "--duration", "0.5"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"meshcat viewer: http://127\.0\.0\.1:\d+", out)


def test_results_meta_is_json(run_dir):
    """The scenario recorded in the results is the file's table, JSON round-trippable."""
    results = Results.load(run_dir / "results.npz")
    data = results.meta["scenario"]["data"]
    assert json.loads(json.dumps(data)) == data
    assert data["controller"]["type"] == "dynamic_fl"
    assert np.isfinite(results.q).all()


def test_simulate_without_scenario_runs_fig2(tmp_path, monkeypatch, capsys):
    """`vsc simulate` with no scenario runs the bundled fig2 into ./vsc-out/fig2."""
    monkeypatch.chdir(tmp_path)
    rc = main(["simulate", "--duration", "0.01", "--no-html", "--no-plot", "--no-progress"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    results = Results.load(tmp_path / "vsc-out" / "fig2" / "results.npz")
    assert results.meta["scenario"]["name"] == "fig2"
    assert results.t[-1] == pytest.approx(0.01)
    assert "scenario            fig2" in out


def test_python_dash_m_vsc_runs_main(tmp_path):
    """`python -m vsc` runs main() and exits with its status."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "vsc", "gains"], capture_output=True,
                          text=True, cwd=tmp_path, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "P_q0 = 3162.3" in done.stdout
    done = subprocess.run([sys.executable, "-m", "vsc", "plot", "missing.npz"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert done.returncode == 2
    assert done.stderr.startswith("vsc: error: ") and "Traceback" not in done.stderr


# --------------------------------------------------------------------------- checks before the run


def mesh_arm(folder: Path) -> Path:
    """A scenario on a copy of the two-link URDF whose base is drawn by a missing mesh."""
    from vsc.arm import load_arm

    urdf = Path(load_arm("two_link_planar").urdf_path).read_text(encoding="utf-8")
    box = '<geometry><box size="0.08 0.08 0.12"/></geometry>'
    assert box in urdf
    (folder / "arm.urdf").write_text(
        urdf.replace(box, '<geometry><mesh filename="meshes/base.stl"/></geometry>', 1))
    text = short_fig2(folder, "meshy").read_text(encoding="utf-8")
    text = text.replace('source = "two_link_planar"',
                        'source = "arm.urdf"\nvsa = "two_link_planar"')
    path = folder / "meshy.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_missing_mesh_is_reported_before_the_run(tmp_path, capsys):
    """A mesh the 3-D page needs is missing: one error line before simulating.

    The line names the way out (--no-html), which then runs.
    """
    scenario = mesh_arm(tmp_path)
    out = tmp_path / "out"
    rc = main(["simulate", str(scenario), "--out", str(out), "--no-progress"])
    captured = capsys.readouterr()
    assert rc == 2
    line = one_error_line(captured.err)
    assert "meshes/base.stl" in line and "--no-html" in line
    assert "max position error" not in captured.out and not out.exists()
    assert main(["simulate", str(scenario), "--out", str(out), "--no-progress",
                 "--no-html"]) == 0
    assert sorted(p.name for p in out.iterdir()) == [".vsc-run.json", "meshy.png",
                                                      "results.npz"]


def test_a_failing_output_keeps_the_others(tmp_path, monkeypatch, capsys):
    """When the 3-D page fails after the run, results.npz and the plot are still published.

    The failure (an injected full disk) is one error line, exit status 2.
    """
    import vsc.viewer
    from vsc.exceptions import OutputLocationError

    def full_disk(results, path, **kwargs):
        raise OutputLocationError(path, "No space left on device (injected)")

    monkeypatch.setattr(vsc.viewer, "write_animation_html", full_disk)
    scenario = short_fig2(tmp_path, "partial")
    out = tmp_path / "out"
    rc = main(["simulate", str(scenario), "--out", str(out), "--no-progress",
               "--duration", "0.02"])
    captured = capsys.readouterr()
    assert rc == 2
    line = one_error_line(captured.err)
    assert "animation.html" in line and "No space left" in line
    assert sorted(p.name for p in out.iterdir()) == [".vsc-run.json", "partial.png",
                                                      "results.npz"]
    assert f"wrote               {out / 'results.npz'}, {out / 'partial.png'}" in captured.out
    Results.load(out / "results.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "partial.toml"]


def test_real_errors_come_before_the_folder_check(tmp_path, capsys):
    """An unknown robot is reported even when the output folder exists already."""
    scenario = short_fig2(tmp_path, "norobot")
    scenario.write_text(scenario.read_text().replace('source = "two_link_planar"',
                                                     'source = "no_such_robot"'))
    out = tmp_path / "out"
    out.mkdir()
    (out / "x.txt").write_text("x")
    assert main(["simulate", str(scenario), "--out", str(out)]) == 2
    assert "no_such_robot" in one_error_line(capsys.readouterr().err)


@pytest.mark.parametrize(("setting", "match"), [
    ("duration = 2.0\ndt = 5.0\nsample_period = 1.0", r"dt = 5\.0: must be at most .* RK4"),
    ("duration = 1e9", r"samples taking .* TiB"),
])
def test_impossible_runs_are_refused_before_they_start(tmp_path, capsys, setting, match):
    """A step RK4 cannot take and a run too large for memory: one line, nothing written."""
    scenario = short_fig2(tmp_path, "impossible")
    text = re.sub(r"(?m)^(dt|sample_period|duration) = .*\n", "", scenario.read_text())
    scenario.write_text(text.replace("[simulation]\n", f"[simulation]\n{setting}\n"))
    rc = main(["simulate", str(scenario), "--out", str(tmp_path / "out"), "--no-progress"])
    assert rc == 2
    assert re.search(match, one_error_line(capsys.readouterr().err))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["impossible.toml"]


def test_verbose_after_the_subcommand(tmp_path, capsys):
    """`vsc plot X --verbose` prints the traceback like `vsc --verbose plot X`."""
    rc = main(["plot", str(tmp_path / "missing.npz"), "--verbose"])
    _, err = capsys.readouterr()
    assert rc == 2 and "Traceback" in err
    assert main(["plot", str(tmp_path / "missing.npz")]) == 2
    assert "Traceback" not in capsys.readouterr().err


def test_messages_speak_cli():
    """No message of vsc's CLI path tells the user about Python keyword arguments."""
    import inspect

    from vsc import _io, _output, exceptions

    for module in (cli, _io, _output, exceptions):
        assert "force=True" not in inspect.getsource(module)


def test_compiling_is_announced_only_when_it_happens(run_dir, capsys):
    """The summary says "compiling" only when numba compiled in this run."""
    scenario = short_fig2(run_dir.parent.parent, "again2")
    rc = main(["simulate", str(scenario), "--out", str(run_dir.parent / "again2"),
               "--no-progress", "--no-html", "--no-plot", "--duration", "0.01"])
    out = capsys.readouterr().out
    assert rc == 0
    results = Results.load(run_dir.parent / "again2" / "results.npz")
    assert ("compiling" in out) == bool(results.meta.get("compiled_now"))
    assert not results.meta.get("compiled_now")  # compiled or loaded earlier in this process


def test_inspect_total_mass_says_what_it_includes(capsys):
    """The total mass is the moving bodies plus the fixed base, both printed."""
    assert main(["inspect", "panda"]) == 0
    out = capsys.readouterr().out
    masses = re.search(r"body masses \[kg\]: (.*)", out).group(1)
    moving = sum(float(part.split()[-1]) for part in masses.split(", "))
    found = re.search(r"total mass (\S+) kg: the moving bodies above (\S+) kg \(links on "
                      r"fixed joints and the locked links counted in the body that carries "
                      r"them\) \+ the fixed base (\S+) kg", out)
    total, shown, base = (float(g) for g in found.groups())
    assert shown == pytest.approx(moving, rel=1e-3)
    assert total == pytest.approx(moving + base, rel=1e-3) and base > 0


@pytest.mark.parametrize("fps", ["0", "-1", "1e9", "nan"])
def test_view_fps_out_of_range(run_dir, tmp_path, capsys, fps):
    """An absurd --fps is one error line giving the valid range, nothing written."""
    rc = main(["view", str(run_dir / "results.npz"), "--html", str(tmp_path / "a.html"),
               "--fps", fps])
    assert rc == 2
    assert "--fps" in (line := one_error_line(capsys.readouterr().err)) and "[0.01, 240]" in line
    assert list(tmp_path.iterdir()) == []


def test_force_replaces_a_run_of_an_older_vsc(tmp_path, run_dir, capsys):
    """A run folder of a vsc without manifests counts as vsc's: --force replaces it.

    Such a folder holds only results.npz (a vsc results file), fig2.png, animation.html.
    """
    import shutil

    old = tmp_path / "old"
    old.mkdir()
    shutil.copy(run_dir / "results.npz", old / "results.npz")
    shutil.copy(run_dir / "short.png", old / "fig2.png")
    scenario = short_fig2(tmp_path, "newer")
    fast = ["--no-html", "--no-plot", "--no-progress", "--duration", "0.01"]
    assert main(["simulate", str(scenario), "--out", str(old), *fast]) == 2
    assert "--force" in one_error_line(capsys.readouterr().err)
    assert main(["simulate", str(scenario), "--out", str(old), "--force", *fast]) == 0
    assert sorted(p.name for p in old.iterdir()) == [".vsc-run.json", "results.npz"]


@pytest.mark.parametrize("argv, usage, hint", [
    (["simulate", "--frce"], "usage: vsc simulate", "unrecognized arguments: --frce (did you "
                                                    "mean --force?)"),
    (["plot", "r.npz", "--outt=x.png"], "usage: vsc plot", "--outt=x.png (did you mean --out?)"),
    (["simulat"], "usage: vsc [", "invalid choice: 'simulat'"),
    (["gains", "--convention", "papr"], "usage: vsc gains", "(did you mean paper?)"),
])
def test_usage_errors_show_the_subcommands_usage_and_the_nearest_word(capsys, argv, usage,
                                                                      hint):
    """An unknown flag gets the usage of its subcommand and the nearest valid option.

    Not the top-level usage; an unknown choice (subcommand, --convention) gets the nearest
    valid word too.
    """
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(usage) and hint in err, err
    if argv == ["simulat"]:
        assert "(did you mean simulate?)" in err


def test_a_shortened_rk4_step_is_one_warning_line(tmp_path, capsys):
    """An RK4 dt longer than the sample period: one `vsc: warning:` line on stderr.

    The run takes steps of the sample period and still succeeds.
    """
    scenario = short_fig2(tmp_path, "coarse")
    text = scenario.read_text(encoding="utf-8")
    text = re.sub(r"(?m)^sample_period = 5e-3", "sample_period = 1e-3", text)
    scenario.write_text(text, encoding="utf-8")
    assert "dt = 2.5e-3" in text and "sample_period = 1e-3" in text
    out = tmp_path / "out"
    assert main(["simulate", str(scenario), "--out", str(out), "--no-html", "--no-plot",
                 "--no-progress", "--duration", "0.01"]) == 0
    err = capsys.readouterr().err
    warned = [line for line in err.splitlines() if line.startswith("vsc: warning:")]
    assert warned == ["vsc: warning: RK4 step dt = 0.0025 s is longer than the sample period "
                      "0.001 s: taking steps of 0.001 s instead (the log is written at its "
                      "ends; a longer sample_period allows a longer step); give dt <= 0.001 s "
                      "to silence this"], err
    meta = Results.load(out / "results.npz").meta
    assert meta["integrator"]["steps_per_interval"] == 1
