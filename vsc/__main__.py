"""The ``vsc`` command: simulate scenarios, plot and view results, print gains, list robots.

Run ``vsc --help`` (or ``python -m vsc --help``) for the subcommands. User errors (a bad
scenario file, a missing results file, an unknown robot, ...) print one line
``vsc: error: ...`` on stderr and exit with status 2; ``--verbose`` adds the traceback.
Unexpected failures exit with status 1 and a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import difflib
import os
import re
import signal
import sys
import threading
import time
import traceback
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

import numpy as np

import vsc
from vsc._io import check_output_file
from vsc._output import RunFolder, check_run_folder, check_writable
from vsc.arm import inspect_arm, list_robots
from vsc.control import care_gains, pole_placement_gains
from vsc.control.gains import (
    PAPER_INPUT_WEIGHT_DIVISOR,
    PAPER_WK,
    PAPER_WQ,
    PAPER_WTAU,
)
from vsc.exceptions import OutputLocationError, ParameterError, VscError, VscWarning
from vsc.scenario import bundled_scenarios, load_scenario, run_scenario, time_scaling_of
from vsc.simulation import Results

#: Exit status of a user error (bad input), as argparse uses for usage errors.
EXIT_USER_ERROR = 2
#: Exit status of an unexpected failure.
EXIT_FAILURE = 1

#: Files ``vsc simulate`` writes into its output folder (and ``<scenario name>.png``, see
#: :func:`plot_file_name`; the folder's manifest is :data:`vsc._output.MANIFEST`).
RESULTS_FILE = "results.npz"
ANIMATION_FILE = "animation.html"

_USER_ERRORS = (VscError, FileNotFoundError, tomllib.TOMLDecodeError)


# --------------------------------------------------------------------------------------
# Output helpers.
# --------------------------------------------------------------------------------------


def _out(text: str = "") -> None:
    print(text, file=sys.stdout)


def _fmt_limit(value: float) -> str:
    if value != value:  # NaN: locked
        return "-"
    if value in (float("inf"), float("-inf")):
        return "inf" if value > 0 else "-inf"
    return f"{value:.4g}"


def _report_failure(what: str, exc: BaseException, verbose: bool) -> int:
    """Print the one-line error of an output that failed; return its exit status."""
    user = isinstance(exc, _USER_ERRORS)
    if verbose or not user:
        traceback.print_exception(type(exc), exc, exc.__traceback__)
    print(f"vsc: error: {what}: {_one_line(exc)}", file=sys.stderr)
    return EXIT_USER_ERROR if user else EXIT_FAILURE


def plot_file_name(scenario_name: str) -> str:
    """The name of the tracking plot ``vsc simulate`` writes: ``<scenario name>.png``."""
    return f"{scenario_name}.png"


# --------------------------------------------------------------------------------------
# Subcommands.
# --------------------------------------------------------------------------------------


def cmd_simulate(args: argparse.Namespace) -> int:
    """``vsc simulate``: run a scenario, write results, plot and animation, print a summary.

    What can be checked is checked before the run, in this order: the scenario (robot,
    URDF, references, ...), the output folder (see :mod:`vsc._output`), the meshes of the
    3-D page, then in :func:`vsc.simulation.simulate` the memory, the stiffness
    reference and the step. After the run, results.npz is written first; a failing plot
    or page is reported (exit status 2) but the outputs that succeeded are published.
    """
    scenario = load_scenario(args.scenario)
    if args.duration is not None:
        scenario = scenario.with_simulation(duration=args.duration)
    if args.allow_external_meshes:
        scenario = dataclasses.replace(scenario, allow_external_meshes=True)
    built = scenario.build()

    scaling = time_scaling_of(scenario, built[1])
    if scaling is not None:
        print(f"vsc: time scaling: the references are slowed down by λ = "
              f"{scaling['factor']:.6g} ({scaling['duration']:g} s -> "
              f"{scaling['scaled_duration']:.6g} s) to keep the feedforward within "
              "torque_max / stiffness_input_max", file=sys.stderr)
    out = Path(args.out) if args.out else Path("vsc-out") / scenario.name
    check_run_folder(out, args.force)
    check_writable(out.parent, out.name)
    arm = getattr(built[0], "arm", None)
    if not args.no_html and arm is not None:
        try:
            arm.visual_model  # noqa: B018 - loads the meshes: URDFError now, not after the run
        except VscError as exc:
            if hasattr(exc, "add_note"):  # Python >= 3.11
                exc.add_note("(animation.html needs the meshes: pass --no-html to run "
                             "without it)")
            raise
    plot_name = plot_file_name(scenario.name)

    if not args.no_progress:
        print(f"vsc: simulating {scenario.name!r} ({scenario.simulation['duration']:g} s, "
              f"{scenario.controller}, {scenario.simulation.get('mode', 'continuous')})",
              file=sys.stderr)
    start = time.perf_counter()
    results = run_scenario(scenario, progress=not args.no_progress, built=built)
    wall = time.perf_counter() - start

    failures, written = _write_run_outputs(args, scenario, results, out, arm, plot_name)
    _print_run_summary(scenario, results, out, written, wall)
    status = 0
    for what, exc in failures:
        status = max(status, _report_failure(what, exc, args.verbose))
    return status


def _write_run_outputs(args: argparse.Namespace, scenario: Any, results: Any, out: Path,
                       arm: Any, plot_name: str) -> tuple[list, list[str]]:
    """results.npz, the plot and the page of a run, published together into ``out``.

    Returns:
        The failures ``(what, exception)`` of the plot and the page (the run is kept),
        and the names of the files written.
    """
    failures: list[tuple[str, BaseException]] = []
    with RunFolder(out, args.force, {"scenario": scenario.name}) as run:
        try:
            results.save(run.path(RESULTS_FILE))
        except OutputLocationError as exc:  # name the file asked for, not the staging one
            raise OutputLocationError(out / RESULTS_FILE, exc.reason) from exc
        run.add(RESULTS_FILE)
        if not args.no_plot:
            from vsc.viewer import plot_fig2  # local: meshcat, matplotlib (start-up)

            try:
                plot_fig2(results, run.path(plot_name), title=scenario.name)
                run.add(plot_name)
            except Exception as exc:  # noqa: BLE001 - reported below, the run is kept
                failures.append((f"could not write {out / plot_name}", _reason(exc)))
        if not args.no_html:
            from vsc.viewer import write_animation_html  # local: meshcat, matplotlib (start-up)

            try:
                write_animation_html(results, run.path(ANIMATION_FILE), arm=arm,
                                     title=scenario.name, note=_note)
                run.add(ANIMATION_FILE)
            except Exception as exc:  # noqa: BLE001 - reported below, the run is kept
                failures.append((f"could not write {out / ANIMATION_FILE}", _reason(exc)))
        run.publish()
    return failures, run.files


def _print_run_summary(scenario: Any, results: Any, out: Path, written: list[str],
                       wall: float) -> None:
    """The run's errors [rad, N m/rad], times [s] and files on stdout."""
    errors = results.max_error()
    simulated = results.duration
    _out(f"scenario            {scenario.name}")
    _out(f"max position error  {errors['q']:.3e} rad")
    _out(f"max stiffness error {errors['k']:.3e} N m/rad")
    _out(f"simulated time      {simulated:.3f} s")
    loop = float(results.meta.get("wall_time", wall))
    compile_time = float(results.meta.get("compile_time") or 0.0)
    extra = ""
    if results.meta.get("compiled_now"):
        extra = f", {compile_time:.1f} s compiling (first run only)"
    elif compile_time >= 0.5:
        extra = f", {compile_time:.1f} s loading the compiled kernel"
    _out(f"wall time           {loop:.2f} s simulating ({wall:.2f} s in all{extra})")
    _out(f"real-time factor    {simulated / loop:.3g}" if loop > 0 else
         "real-time factor    inf")
    _out(f"wrote               {', '.join(str(out / name) for name in written)}")


def _reason(exc: BaseException) -> BaseException:
    """An output's failure without the staging folder's path (the reason of a write error)."""
    if isinstance(exc, OutputLocationError):
        plain = VscError(exc.reason)
        plain.__traceback__ = exc.__traceback__
        return plain
    return exc


def _note(text: str) -> None:
    print(f"vsc: note: {text}", file=sys.stderr)


def cmd_plot(args: argparse.Namespace) -> int:
    """``vsc plot``: a Fig. 2 style plot of one run, or a comparison of several."""
    results = Results.load(args.results)
    src = Path(args.results)
    others = [Results.load(p) for p in args.compare or ()]
    if args.compare:
        out = Path(args.out) if args.out else src.with_name(f"{src.stem}_comparison.png")
    else:
        out = Path(args.out) if args.out else src.with_suffix(".png")
    # the --force rule (a file vsc wrote, with --force) decides; the write then may replace
    _check_output_file(out, args.force, [src, *map(Path, args.compare or ())])
    if args.compare:
        from vsc.viewer import plot_comparison  # local: meshcat, matplotlib (start-up)

        labels = [_label(src, results)] + [_label(Path(p), r)
                                           for p, r in zip(args.compare, others)]
        plot_comparison([results, *others], labels, out, overwrite=args.force)
    else:
        from vsc.viewer import plot_fig2  # local: meshcat, matplotlib (start-up)

        plot_fig2(results, out, title=_label(src, results), overwrite=args.force)
    _out(f"wrote {out}")
    return 0


def _check_output_file(out: Path, force: bool, inputs: Sequence[Path]) -> None:
    """The rule for a file a command writes (see :func:`vsc._io.check_output_file`)."""
    for source in inputs:
        if out.exists() and source.exists() and os.path.samefile(out, source):
            raise ParameterError("--out", str(out), "a new file, not one of the files read")
    check_output_file(out, force)


def _label(path: Path, results: Any) -> str:
    scenario = results.meta.get("scenario") if isinstance(results.meta, dict) else None
    if isinstance(scenario, dict) and scenario.get("name"):
        return str(scenario["name"])
    return path.parent.name if path.stem == "results" and path.parent.name else path.stem


def cmd_view(args: argparse.Namespace) -> int:
    """``vsc view``: live Meshcat replay (prints the URL), or an offline HTML file."""
    from vsc.viewer._data import resolve_arm  # local: meshcat, matplotlib (start-up)
    from vsc.viewer.animation import check_fps  # local: meshcat, matplotlib (start-up)

    try:
        check_fps(args.fps)
    except ParameterError as exc:
        raise ParameterError("--fps", args.fps, exc.valid) from None
    results = Results.load(args.results)
    arm = resolve_arm(results, allow_external_meshes=args.allow_external_meshes)
    if args.html:
        from vsc.viewer import write_animation_html  # local: meshcat, matplotlib (start-up)

        _check_output_file(Path(args.html), args.force, [Path(args.results)])
        path = write_animation_html(results, args.html, arm, fps=args.fps, note=_note,
                                    overwrite=args.force)
        _out(f"wrote {path}")
        return 0
    from vsc.viewer import view_results  # local: meshcat, matplotlib (start-up)

    def show_url(url: str) -> None:
        _out(f"meshcat viewer: {url}")
        sys.stdout.flush()

    browser = not args.no_browser and _browser_available()
    if not args.no_browser and not browser:
        _out("no web browser available here: open the URL in a browser")
    if args.no_block:
        viewer = view_results(results, arm, open_browser=browser, block=False, speed=args.speed,
                              on_url=show_url)
        try:
            viewer.play(results, speed=args.speed, max_time=args.duration)
        finally:
            viewer.close()
    else:
        if args.duration is None:
            _out("press Ctrl-C to stop the viewer")
        view_results(results, arm, open_browser=browser, block=True, speed=args.speed,
                     duration=args.duration, on_url=show_url)
    return 0


def _browser_available() -> bool:
    """Whether a graphical web browser can be opened from this process."""
    import webbrowser

    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                 or os.environ.get("WAYLAND_DISPLAY")):
        return False
    try:
        webbrowser.get()
    except webbrowser.Error:
        return False
    return True


def cmd_gains(args: argparse.Namespace) -> int:
    """``vsc gains``: the outer-loop gains (Sec. IV-C) from CARE weights or from poles."""
    weights = (args.wq, args.wk, args.wtau)
    if args.poles is not None or args.stiffness_poles is not None:
        if any(w is not None for w in weights) or args.convention is not None:
            raise ParameterError("--poles", args.poles, "used without --wq/--wk/--wtau/"
                                 "--convention (give either poles or CARE weights)")
        if args.poles is None or args.stiffness_poles is None:
            raise ParameterError("--poles/--stiffness-poles",
                                 [args.poles, args.stiffness_poles],
                                 "both given: 4 position poles and 2 stiffness poles")
        position = [_parse_pole(p) for p in args.poles]
        stiffness = [_parse_pole(p) for p in args.stiffness_poles]
        gains = pole_placement_gains(1, position, stiffness)
        _out("Outer-loop gains by pole placement, eqs. (33)-(34):")
        _out(f"  position poles  {', '.join(_fmt_complex(p) for p in position)} rad/s")
        _out(f"  stiffness poles {', '.join(_fmt_complex(p) for p in stiffness)} rad/s")
    else:
        w_q = PAPER_WQ if args.wq is None else args.wq
        w_k = PAPER_WK if args.wk is None else args.wk
        w_tau = PAPER_WTAU if args.wtau is None else args.wtau
        convention = args.convention or "paper"
        gains = care_gains(1, w_q, w_k, w_tau, convention=convention)
        paper = all(w is None for w in weights) and convention == "paper"
        title = ("Sec. V gains of the paper (CARE with the Table I weights)" if paper
                 else "Outer-loop gains from the CARE (LQR on each integrator chain)")
        _out(f"{title}:")
        _out(f"  w_q = {w_q:g} rad^-1, w_k = {w_k:g} rad N^-1 m^-1, w_tau = {w_tau:g} "
             "N^-1 m^-1")
        if convention == "paper":
            _out(f"  convention \"paper\": Q = diag(w), R = w_tau/{PAPER_INPUT_WEIGHT_DIVISOR:g}"
                 " (the one reading that reproduces the printed gains;")
            _out("  --convention standard uses R = w_tau, see vsc.control.gains)")
        else:
            _out("  convention \"standard\": Q = diag(w), R = w_tau (--convention paper uses "
                 f"R = w_tau/{PAPER_INPUT_WEIGHT_DIVISOR:g}, which reproduces the paper)")
    pos, stf = gains.position[0], gains.stiffness[0]
    pos_poles, stf_poles = (p[0] for p in gains.poles())
    _out("  " + "  ".join(f"P_q{i} = {v:.1f}" for i, v in enumerate(pos)))
    _out("  " + "  ".join(f"P_k{i} = {v:.1f}" for i, v in enumerate(stf)))
    _out(f"  closed-loop poles: position {', '.join(_fmt_complex(p) for p in pos_poles)}; "
         f"stiffness {', '.join(_fmt_complex(p) for p in stf_poles)} rad/s")
    return 0


def _parse_pole(text: str) -> complex:
    try:
        return complex(text.replace(" ", "").replace("i", "j"))
    except ValueError:
        raise ParameterError("pole", text, "a number such as -3 or -3+1j") from None


def _fmt_complex(p: complex) -> str:
    p = complex(p)
    if abs(p.imag) < 1e-6 * max(1.0, abs(p.real)):
        return f"{p.real:.4g}"
    return f"{p.real:.4g}{p.imag:+.4g}j"


def cmd_poles(args: argparse.Namespace) -> int:
    """``vsc poles``: closed-loop eigenvalues of a sampled scenario, beside the designed ones."""
    from vsc.scenario.poles import scenario_poles  # local: the compiled kernels (start-up)

    report = scenario_poles(args.scenario, at=args.at, pose=args.pose,
                            stiffness=args.stiffness)
    T = report.control_period
    where = (f"set-point q = {list(args.pose)}" if args.pose is not None
             else f"the reference at t = {report.time:g} s")
    _out(f"one-sample map of {args.scenario} at {where}, T = {T:g} s "
         f"({report.eigenvalues.size} eigenvalues, |z| < 1 is stable)")
    _out(f"  {'true z':>26}  {'|z|':>9}  {'lambda = ln(z)/T [1/s]':>24}    loop")
    stiff = set(complex(z) for z in report.stiffness)
    for z, lam in zip(report.eigenvalues, report.rates(report.eigenvalues)):
        loop = "stiffness" if complex(z) in stiff else ""
        _out(f"  {_fmt_complex(z):>26}  {abs(z):9.6f}  {_fmt_complex(lam):>24}    {loop}")
    if report.designed is not None:
        designed = report.designed[np.argsort(-np.abs(report.designed), kind="stable")]
        _out(f"  {'designed z':>26}  {'|z|':>9}  {'lambda [1/s]':>24}")
        for z, lam in zip(designed, report.rates(designed)):
            _out(f"  {_fmt_complex(z):>26}  {abs(z):9.6f}  {_fmt_complex(lam):>24}")
    else:
        _out("  the controller states no designed poles")
    _out(f"slowest outside the stiffness loop: max Re lambda = {report.slowest_rate:.4g} 1/s; "
         f"spectral radius {report.spectral_radius:.6f}"
         + (f"; stiffness loop vs designed: {report.stiffness_mismatch():.2e} relative"
            if report.designed_stiffness.size else ""))
    return 0


def cmd_robots(args: argparse.Namespace) -> int:
    """``vsc robots``: the bundled and example-robot-data arms vsc can load by name."""
    robots = list_robots()
    width = max([len(r.name) for r in robots] + [5])
    _out(f"{'name':<{width}}  {'origin':<18}  {'n':>2}  {'vsa':<3}  joint types")
    for r in robots:
        counts: dict[str, int] = {}
        for kind in r.joint_types:
            counts[kind] = counts.get(kind, 0) + 1
        kinds = ", ".join(f"{c} {k}" for k, c in counts.items())
        locks = f" (locked: {', '.join(r.default_locks)})" if r.default_locks else ""
        _out(f"{r.name:<{width}}  {r.origin:<18}  {r.n:>2}  "
             f"{'yes' if r.has_vsa_file else 'no':<3}  {kinds}{locks}")
    _out("vsa: whether a bundled <name>.vsa.toml gives the variable-stiffness parameters")
    return 0


def cmd_inspect(args: argparse.Namespace) -> int:
    """``vsc inspect``: joints, types, limits and masses of a robot, and whether it is usable."""
    report = inspect_arm(args.source, lock=args.lock,
                         allow_external_meshes=args.allow_external_meshes)
    _out(f"robot {report.name}  ({report.path})")
    width = max([len(j.name) for j in report.joints] + [5])
    _out(f"  {'joint':<{width}}  {'type':<10}  {'lower':>8}  {'upper':>8}  {'velocity':>8}  "
         f"{'effort':>8}")
    for j in report.joints:
        kind = j.kind + (" (locked)" if j.locked else "")
        _out(f"  {j.name:<{width}}  {kind:<10}  {_fmt_limit(j.lower):>8}  "
             f"{_fmt_limit(j.upper):>8}  {_fmt_limit(j.velocity_limit):>8}  "
             f"{_fmt_limit(j.effort_limit):>8}")
    _out("  limits in rad (m), rad/s (m/s), N m (N)")
    _out("  body masses [kg]: " + ", ".join(f"{name} {mass:.4g}" for name, mass in report.masses))
    moving = sum(mass for _, mass in report.masses)
    base = report.total_mass - moving
    carried = "links on fixed joints"
    if report.supported and report.locked_joints:
        carried += " and the locked links"
    _out(f"  total mass {report.total_mass:.4g} kg: the moving bodies above {moving:.4g} kg "
         f"({carried} counted in the body that carries them) + the fixed base "
         f"{base:.4g} kg")
    if report.supported:
        locks = (f" with {', '.join(report.locked_joints)} locked" if report.locked_joints
                 else " as it is")
        _out(f"supported: yes, {report.n} joints{locks}")
    else:
        _out(f"supported: no: {report.reason}")
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    """``vsc scenarios``: the bundled scenarios with their one-line descriptions."""
    found = bundled_scenarios()
    width = max([len(n) for n in found] + [4])
    for name in found:
        scenario = load_scenario(name)
        _out(f"{name:<{width}}  {scenario.description}")
    _out("run one with `vsc simulate NAME`; copy its file from "
         f"{Path(next(iter(found.values()))).parent if found else '?'} to make your own")
    return 0


def cmd_identify(args: argparse.Namespace) -> int:
    """``vsc identify``: least squares of a run's link masses, motor inertia and damping."""
    from vsc.identification import identify  # local: scipy's filters (start-up)

    src = Path(args.results)
    out = Path(args.out) if args.out else src.with_name(f"{src.stem}_plant.toml")
    outputs = [out] + ([Path(args.vsa)] if args.vsa else [])
    if args.vsa and Path(args.vsa).absolute() == out.absolute():
        raise ParameterError("--vsa", args.vsa, "another file than --out")
    results = Results.load(src)
    for path in outputs:  # before the work: a file vsc may not replace is refused now
        _check_output_file(path, args.force, [src])
    result = identify(results, parameters=args.parameters, signals=args.signals,
                      encoder_counts=args.encoder_counts, window=args.window, source=str(src),
                      payload_position=args.payload_position)
    _out(result.table())
    result.write_plant_table(out, overwrite=args.force)
    _out(f"wrote {out}")
    if args.vsa:
        result.write_vsa_file(args.vsa, overwrite=args.force)
        _out(f"wrote {args.vsa}")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    """``vsc sweep``: run a study on Dask (or only plot it); see :mod:`vsc.sweep.cli`."""
    from vsc.sweep.cli import sweep_command  # local: dask, pyarrow (start-up)

    return sweep_command(args, _out)


# --------------------------------------------------------------------------------------
# Parser and entry point.
# --------------------------------------------------------------------------------------


def _add_mesh_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--allow-external-meshes", action="store_true",
                        help="read URDF meshes outside the robot's own folders (they are "
                             "embedded into the shareable animation.html)")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors suggest the nearest valid word."""

    def error(self, message: str) -> None:  # noqa: D102 - argparse's, plus "did you mean"
        found = re.search(r"invalid choice: '?([^'\s]+)'?", message)
        if found:
            choices = [str(c) for a in self._actions for c in (a.choices or ())]
            message += _did_you_mean(found.group(1), choices)
        super().error(message)


def _did_you_mean(word: str, valid: Sequence[str]) -> str:
    near = difflib.get_close_matches(word, list(valid), n=1, cutoff=0.6)
    return f" (did you mean {near[0]}?)" if near else ""


def _options(parser: argparse.ArgumentParser) -> list[str]:
    return [o for a in parser._actions for o in a.option_strings]


def _subcommand(parser: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser:
    for action in parser._actions:
        if isinstance(getattr(action, "choices", None), dict) and name in action.choices:
            return action.choices[name]
    return parser


def _refuse_unknown(parser: argparse.ArgumentParser, command: str | None,
                    extra: Sequence[str]) -> None:
    """Report arguments no parser took with the subcommand's usage (exits with status 2)."""
    target = _subcommand(parser, command) if command else parser
    valid = _options(target) + _options(parser)
    words = []
    for arg in extra:
        arg = arg.strip()
        words.append(arg + (_did_you_mean(arg.split("=", 1)[0], valid)
                            if arg.startswith("-") else ""))
    target.error(f"unrecognized arguments: {' '.join(words)}")


def get_argument_parser() -> argparse.ArgumentParser:
    """The parser of the ``vsc`` command and its subcommands."""
    parser = _Parser(
        prog="vsc",
        description="Robots with variable joint stiffness: simulation and feedback "
                    "linearization (Palli, Melchiorri, De Luca, ICRA 2008).")
    parser.add_argument("--version", action="version", version=f"vsc {vsc.__version__}")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="print the traceback of errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    _add_simulate_command(sub)
    _add_plot_command(sub)
    _add_view_command(sub)
    _add_gains_command(sub)
    _add_poles_command(sub)
    _add_robots_command(sub)
    _add_inspect_command(sub)
    _add_scenarios_command(sub)
    _add_identify_command(sub)
    _add_sweep_command(sub)
    for command in sub.choices.values():  # `vsc simulate --verbose` as `vsc --verbose simulate`
        command.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                             help="print the traceback of errors")
    return parser



def _add_simulate_command(sub: Any) -> None:
    """The ``vsc simulate`` subcommand's arguments."""
    p = sub.add_parser("simulate", help="run a scenario (default: the paper's fig2)",
                       description="Run a scenario file (or a bundled scenario) and write "
                       "DIR/results.npz, DIR/<scenario>.png (the tracking plot, Fig. 2 style) and "
                       "DIR/animation.html.")
    p.add_argument("scenario", nargs="?", default="fig2",
                   help="a scenario .toml file or a bundled scenario name (default: fig2; "
                        "see `vsc scenarios`)")
    p.add_argument("--out", metavar="DIR", help="output folder (default: vsc-out/<name>)")
    p.add_argument("--force", action="store_true",
                   help="replace an earlier vsc run in DIR (a folder with files vsc did not "
                        "write is never replaced)")
    p.add_argument("--no-html", action="store_true", help="do not write animation.html")
    p.add_argument("--no-plot", action="store_true", help="do not write <scenario>.png")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--duration", type=float, metavar="SECONDS",
                   help="override [simulation] duration [s]")
    _add_mesh_flag(p)
    p.set_defaults(func=cmd_simulate)


def _add_plot_command(sub: Any) -> None:
    """The ``vsc plot`` subcommand's arguments."""
    p = sub.add_parser("plot", help="plot results (Fig. 2 style) or compare runs")
    p.add_argument("results", metavar="RESULTS.npz")
    p.add_argument("--out", metavar="PNG",
                   help="image file (default: next to RESULTS, .png)")
    p.add_argument("--compare", nargs="+", metavar="OTHER.npz",
                   help="other results to overlay")
    p.add_argument("--force", action="store_true",
                   help="replace an image vsc wrote earlier (never a file of yours)")
    p.set_defaults(func=cmd_plot)


def _add_view_command(sub: Any) -> None:
    """The ``vsc view`` subcommand's arguments."""
    p = sub.add_parser("view", help="replay results in 3-D (live Meshcat or an HTML file)")
    p.add_argument("results", metavar="RESULTS.npz")
    p.add_argument("--html", metavar="FILE", help="write an offline animation instead")
    p.add_argument("--fps", type=float, default=30.0,
                   help="animation frames per second (0.01 to 240; a long run gets at most "
                        "3600 frames)")
    p.add_argument("--force", action="store_true",
                   help="replace an HTML file vsc wrote earlier (never a file of yours)")
    p.add_argument("--no-block", action="store_true",
                   help="return after the replay instead of waiting for Ctrl-C")
    p.add_argument("--duration", type=float, metavar="SECONDS",
                   help="stop the live viewer after this many seconds")
    p.add_argument("--no-browser", action="store_true", help="only print the URL")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed (1 = real time)")
    _add_mesh_flag(p)
    p.set_defaults(func=cmd_view)


def _add_gains_command(sub: Any) -> None:
    """The ``vsc gains`` subcommand's arguments."""
    p = sub.add_parser("gains", help="outer-loop gains (default: the paper's Sec. V gains)",
                       description="Without options: the Sec. V gains from Table I's weights.")
    p.add_argument("--wq", type=float, help="position error weight w_q [rad^-1]")
    p.add_argument("--wk", type=float, help="stiffness error weight w_k [rad N^-1 m^-1]")
    p.add_argument("--wtau", type=float, help="actuator torque weight w_tau [N^-1 m^-1]")
    p.add_argument("--convention", choices=("paper", "standard"),
                   help="CARE input weight: paper (w_tau/10) or standard (w_tau)")
    p.add_argument("--poles", nargs=4, metavar="P",
                   help="4 position-error poles [rad/s], e.g. -3 -3 -3+1j -3-1j")
    p.add_argument("--stiffness-poles", nargs=2, metavar="P",
                   help="2 stiffness-error poles [rad/s]")
    p.set_defaults(func=cmd_gains)


def _add_poles_command(sub: Any) -> None:
    """The ``vsc poles`` subcommand's arguments."""
    p = sub.add_parser("poles", help="closed-loop eigenvalues of a sampled scenario (and the "
                       "designed ones)",
                       description="Linearize the one-sample map of a sampled scenario's "
                       "controller on its plant (central differences, the run's RK4) at a time "
                       "on its references or at a set-point, and print its eigenvalues beside "
                       "the controller's designed poles.")
    p.add_argument("scenario", help="a sampled scenario .toml file or bundled name")
    p.add_argument("--at", type=float, metavar="T_S", help="time on the references [s] "
                   "(default 0)")
    p.add_argument("--pose", type=float, nargs="+", metavar="Q",
                   help="a set-point q [rad] (one per joint) instead of the references")
    p.add_argument("--stiffness", type=float, nargs="+", metavar="K",
                   help="the set-point's stiffness [N m/rad] (one, or one per joint; "
                        "default: the references' at --at)")
    p.set_defaults(func=cmd_poles)


def _add_robots_command(sub: Any) -> None:
    """The ``vsc robots`` subcommand's arguments."""
    p = sub.add_parser("robots", help="arms vsc can load by name")
    p.set_defaults(func=cmd_robots)


def _add_inspect_command(sub: Any) -> None:
    """The ``vsc inspect`` subcommand's arguments."""
    p = sub.add_parser("inspect", help="joints, limits and masses of a robot; is it usable?")
    p.add_argument("source", help="a robot name or a URDF file")
    p.add_argument("--lock", nargs="+", metavar="JOINT", help="joints to lock")
    _add_mesh_flag(p)
    p.set_defaults(func=cmd_inspect)


def _add_scenarios_command(sub: Any) -> None:
    """The ``vsc scenarios`` subcommand's arguments."""
    p = sub.add_parser("scenarios", help="list the bundled scenarios")
    p.set_defaults(func=cmd_scenarios)


def _add_identify_command(sub: Any) -> None:
    """The ``vsc identify`` subcommand's arguments."""
    p = sub.add_parser("identify", help="estimate link masses, motor inertia and damping "
                       "from a run (batch least squares)",
                       description="Identify the link-mass factors, link damping, motor "
                       "inertia and motor damping of a run's arm from its results.npz (batch "
                       "least squares of the integrated link and motor equations, with "
                       "Pinocchio's regressors; see docs/adaptive.md). Prints each parameter "
                       "with its standard error and the regressor's condition number, warns "
                       "about parameters the motion does not excite, and writes the factors "
                       "as a scenario's [plant] table.")
    p.add_argument("results", metavar="RUN.npz", help="a results file of `vsc simulate`")
    p.add_argument("--out", metavar="FILE",
                   help="the [plant] table to write (default: RUN_plant.toml beside RUN.npz)")
    p.add_argument("--vsa", metavar="FILE",
                   help="also write a .vsa.toml file with the identified motor inertia, "
                        "motor damping and link damping")
    p.add_argument("--force", action="store_true",
                   help="replace files an earlier vsc identify wrote")
    p.add_argument("--parameters", metavar="LIST",
                   help="comma-separated groups to estimate (default: link_mass, "
                        "link_damping, motor_inertia, motor_damping; also: payload, the mass of "
                        "a point load on the last link)")
    p.add_argument("--payload-position", type=float, nargs=3, metavar=("X", "Y", "Z"),
                   help="where the payload sits [m], in the last joint's frame (default: the "
                        "last link's centre of mass)")
    p.add_argument("--signals", choices=("auto", "state", "encoders"), default="auto",
                   help="what to read: the logged states, or encoder positions only "
                        "(default auto: encoders when the run had [sensing] encoder_counts)")
    p.add_argument("--encoder-counts", type=int, metavar="COUNTS",
                   help="quantise q and theta with this many counts per revolution")
    p.add_argument("--window", type=float, default=0.05, metavar="SECONDS",
                   help="window of the integrated equations [s] (default 0.05)")
    p.set_defaults(func=cmd_identify)


def _add_sweep_command(sub: Any) -> None:
    """The ``vsc sweep`` subcommand's arguments."""
    p = sub.add_parser("sweep", help="run a study of many runs on Dask (see docs/studies.md)",
                       description="Run every run of a study file (or a bundled study) on a "
                       "local Dask cluster (one single-threaded worker process per core) or "
                       "an existing one, writing one row per run to DIR/runs/*.parquet.")
    p.add_argument("study", help="a study .toml file or a bundled study name (e.g. "
                                 "control_rate)")
    p.add_argument("--out", metavar="DIR", help="output folder (default: vsc-out/<name>)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="use an existing Dask cluster, e.g. tcp://host:8786")
    p.add_argument("--resume", action="store_true",
                   help="continue an existing output: only the runs not finished yet")
    p.add_argument("--force", action="store_true",
                   help="start an existing output of a study over (deletes its rows)")
    p.add_argument("--plot", action="store_true", help="draw DIR/plots/*.png at the end")
    p.add_argument("--plot-only", action="store_true",
                   help="only draw the plots of an existing output")
    p.add_argument("--metric", default="q_max", help="metric of the plots (default: q_max)")
    p.add_argument("--check", action="store_true",
                   help="only validate the study and print its number of runs")
    p.add_argument("--batch", type=int, default=100, metavar="ROWS",
                   help="rows per Parquet part file (default: 100; a part is also written "
                        "after 10 s)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--retries", type=int, default=3, metavar="N",
                   help="new submissions of a run whose worker, future or connection was "
                        "lost (infrastructure, never a row; default: 3)")
    p.add_argument("--retry-errors", action="store_true",
                   help="with --resume: run again the runs whose row has status 'error'")
    p.add_argument("--run-timeout", type=float, metavar="SECONDS",
                   help="stop a run after this wall time, compiling not counted: a "
                        "'timeout' row (default: 600 s + 300 s per simulated second)")
    p.add_argument("--worker-timeout", type=float, default=60.0, metavar="SECONDS",
                   help="with --scheduler: how long to wait for a first worker (default: "
                        "60)")
    p.add_argument("--allow-version-change", action="store_true",
                   help="with --resume: add rows of this vsc version to an output another "
                        "version started (each row keeps its vsc_version)")
    p.add_argument("--dashboard", action="store_const", const="127.0.0.1:8787",
                   help="announce the local cluster's Dask dashboard, on 127.0.0.1:8787 "
                        "(or a free port; without this option it listens on a free "
                        "127.0.0.1 port and is not announced)")
    p.add_argument("--compile-first", action="store_true",
                   help="with --scheduler: compile the study's kernels here first, for "
                        "workers that share this machine's NUMBA_CACHE_DIR (the local "
                        "cluster always does)")
    p.add_argument("--tls-ca-file", metavar="PEM",
                   help="with --scheduler tls://...: the CA that signed the cluster's "
                        "certificates (default: Dask's distributed.comm.tls config)")
    p.add_argument("--tls-cert", metavar="PEM", help="with --tls-ca-file: this client's "
                                                      "certificate")
    p.add_argument("--tls-key", metavar="PEM",
                   help="this client's private key (if not in --tls-cert)")
    p.set_defaults(func=cmd_sweep)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    notes = getattr(exc, "__notes__", None) or []
    for note in notes:
        note = " ".join(str(note).split())
        if note and note not in text:
            text += " " + note
    return text


def _protect_number(arg: str) -> str:
    """Keep argparse from reading a negative (complex) number such as ``-3+1j`` as an option.

    argparse only recognizes plain negative numbers; a leading space makes any other
    numeric token a value (``complex()`` and ``float()`` ignore the space).
    """
    if arg.startswith("-") and len(arg) > 1 and not arg.startswith("--"):
        try:
            complex(arg.replace("i", "j"))
        except ValueError:
            return arg
        return " " + arg
    return arg


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``vsc`` command.

    Args:
        argv: The arguments (default: ``sys.argv[1:]``).

    Returns:
        The exit status: 0 on success, 2 on a user error (one line on stderr), 1 on an
        unexpected failure (with a traceback).
    """
    parser = get_argument_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args, extra = parser.parse_known_args([_protect_number(a) for a in argv])
        if extra:
            _refuse_unknown(parser, getattr(args, "command", None), extra)
    except SystemExit as exc:  # --help, --version, usage errors
        return int(exc.code) if isinstance(exc.code, int) else EXIT_USER_ERROR
    previous = _terminate_on_sigterm()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", VscWarning)
            warnings.showwarning = _show_warning
            status = int(args.func(args))
        sys.stdout.flush()  # a closed pipe (`| head`) fails here, not at exit
        return status
    except KeyboardInterrupt:
        print("vsc: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `vsc ... | head`: the reader left early, nothing is wrong
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE
    except _Terminated:
        print("vsc: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    except _USER_ERRORS as exc:
        if args.verbose:
            traceback.print_exc()
        print(f"vsc: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USER_ERROR
    except Exception:
        traceback.print_exc()
        print("vsc: unexpected error (a bug?): the traceback is above", file=sys.stderr)
        return EXIT_FAILURE
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _show_warning(message: Warning | str, category: type[Warning], filename: str,
                  lineno: int, file: Any = None, line: str | None = None) -> None:
    """Print a vsc warning as one line ``vsc: warning: ...``; others as Python does."""
    if issubclass(category, VscWarning):
        print(f"vsc: warning: {' '.join(str(message).split())}", file=sys.stderr)
    else:
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


class _Terminated(BaseException):
    """Raised by the SIGTERM handler, so that ``finally`` blocks remove staging files."""


def _raise_terminated(signum: int, frame: Any) -> None:
    raise _Terminated()


def _terminate_on_sigterm() -> Any:
    """Make SIGTERM raise :class:`_Terminated` (in the main thread); return the old handler."""
    if threading.current_thread() is not threading.main_thread():
        return None
    try:
        return signal.signal(signal.SIGTERM, _raise_terminated)
    except (ValueError, OSError):  # pragma: no cover - no signals here
        return None


if __name__ == "__main__":
    sys.exit(main())
