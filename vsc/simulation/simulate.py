"""Closed-loop simulation of a variable-stiffness arm under a controller.

Two ways of closing the loop:

- ``mode="continuous"`` (the paper's setting, Sec. V): the controller is evaluated inside
  every derivative evaluation, ``dx/dt = F(t, x, c(t, x))`` with ``F`` = eqs. (1), (2) and
  the stiffness dynamics.
- ``mode="sampled"``: zero-order hold. The controller is evaluated at ``t0 + j T``
  (``T = control_period``) and its output is held constant until the next instant. Every
  hold interval is integrated on its own (RK4 with a whole number of steps per interval,
  scipy methods restarted per interval), so the input discontinuities are exact.

The default RK4 step is chosen from the plant (see :func:`default_time_step`).

Every logged sample's joint stiffness σ is checked against the plant's range
(``plant.stiffness_bounds()``, within :data:`RANGE_SLACK`): a state that leaves it ends the
run with :class:`~vsc.exceptions.StiffnessRangeError` (time, joint and state), on both
backends.

The simulated ``plant`` and the controller's own model (``controller.plant``) may differ in
their numbers (model error: build the plant with :func:`vsc.model.perturbed_plant`), not
in their structure (:func:`vsc.model.check_compatible_models`); ``meta["plant"]`` and
``meta["controller_model"]`` describe both.
"""

from __future__ import annotations

import math
import os
import sys
import time
import warnings
from typing import Any, NamedTuple, Protocol

import numpy as np

from vsc._rk4 import (  # noqa: F401 - re-exported: the step a plant needs, documented here
    STEP_FACTOR,
    default_time_step,
    estimate_fastest_mode,
)
from vsc._validation import as_vector, check_simulate_arguments
from vsc._version import __version__
from vsc.control.sampling import check_sampling
from vsc.exceptions import (
    InsufficientMemoryError,
    NonFiniteError,
    ParameterError,
    SensingModeError,
    SimulationDivergedError,
    StiffnessRangeError,
    TimeStepWarning,
    UnsupportedBackendError,
)
from vsc.model import check_compatible_models, describe_model
from vsc.references._grid import grid_evaluator
from vsc.simulation._failures import (  # noqa: F401 - RANGE_SLACK: documented here
    RANGE_SLACK,
    annotate_time,
    nonfinite_input_error,
    nonfinite_law_reason,
    nonfinite_state_reason,
    stiffness_range_error,
)
from vsc.simulation.actuation import actuation_limits, saturate, saturation_summary
from vsc.simulation.integrators import (
    METHODS,
    hold_grid,
    integrate_rk4,
    integrate_scipy,
    rk4_advance,
    sample_grid,
)
from vsc.simulation.progress import ProgressBar
from vsc.simulation.results import FORMAT_VERSION, Results, to_jsonable
from vsc.simulation.sample_log import blank_rigid, spring_rates
from vsc.simulation.sensing import (
    check_delay,
    delay_input,
    measure,
    sensing_arrays,
    sensing_settings,
)

#: Most RK4 steps a run may take (``dt`` or ``substeps`` asking for more is refused before
#: the run, with the valid range): beyond that a run is hours of computing, and a step
#: that short resolves no mode of a physical arm.
MAX_RK4_STEPS: int = 10**9
#: Most RK4 steps per sample period (continuous) or control period (sampled): the
#: compiled loop tabulates the references at every stage time of an interval at once.
MAX_STEPS_PER_INTERVAL: int = 10**5

#: Sample interval used when ``sample_period`` is not given, continuous mode [s].
DEFAULT_SAMPLE_PERIOD: float = 1e-3

MODES: tuple[str, ...] = ("continuous", "sampled")

#: Simulation backends: ``"auto"`` picks ``"compiled"`` when supported, else ``"python"``.
BACKENDS: tuple[str, ...] = ("auto", "python", "compiled")


class ControllerProtocol(Protocol):
    """What :func:`simulate` needs from a controller (see docs/DESIGN.md, control/)."""

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        """Input ``u = [τ, u_k]`` (2n) at time ``t`` [s] and state ``x`` (6n)."""

    def tau_k(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Physical stiffness command (n,) for logging."""

    def desired(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Desired ``(q_des, k_des)`` (n,) each, NaN where there is no reference."""

    def describe(self) -> dict:
        """JSON-able description (name, gains)."""


#: Fraction of the memory available when a run starts that its logged samples may take.
MEMORY_FRACTION: float = 0.5

#: Bytes a run holds per logged sample and joint: the 13 joint arrays of :class:`Results`
#: and the compiled loop's logs of state (6), input (2) and stiffness (2), float64 each.
BYTES_PER_SAMPLE_AND_JOINT: int = 8 * (13 + 10)

#: Sample times whose stiffness reference is evaluated at once by the pre-run check.
_REFERENCE_CHUNK = 100_000


def check_before_running(plant: Any, controller: Any, x0: np.ndarray, u0: np.ndarray, *,
                         mode: str, integrator: str, step: float | None, dt: float | None,
                         substeps: int | None, t0: float, duration: float,
                         sample_period: float, control_period: float) -> None:
    """Refuse a run that cannot succeed, before it starts (called by :func:`simulate`).

    Three checks, cheapest first:

    1. the logged samples fit in memory: their size (:data:`BYTES_PER_SAMPLE_AND_JOINT`
       per sample and joint) must stay below :data:`MEMORY_FRACTION` of the memory
       available now (``/proc/meminfo``'s MemAvailable, within a cgroup's limit);
    2. the stiffness reference σ_d stays inside the device's range at every sample time
       of the whole run (not only at ``t0``);
    3. the RK4 step is inside RK4's stability region for every mode of the linearized
       loop at the start (the closed loop ``x ↦ F(t, x, c(t, x))`` in continuous mode,
       the plant under the held input in sampled mode): ``|R(h λ)| ≤ 1``, with
       ``R(z) = 1 + z + z²/2 + z³/6 + z⁴/24`` (≈ ``h |λ| ≤ 2.78`` for a real λ, 2.83 for
       an undamped mode). Physically growing modes (Re λ > 0) need only ``|R| ≤ |e^(hλ)|``.

    Args:
        plant: The plant.
        controller: The controller.
        x0: Initial state (6n), checked.
        u0: The controller's output at ``(t0, x0)``, checked (2n).
        mode: ``"continuous"`` or ``"sampled"``.
        integrator: The integrator (only ``"rk4"`` has its step checked).
        step: The RK4 step the run will use in [s] (None for scipy methods).
        dt: The ``dt`` asked for in [s] (None: the default step or ``substeps``).
        substeps: The ``substeps`` asked for (None: ``dt`` or the default step).
        t0: Start time in [s].
        duration: Simulated time in [s].
        sample_period: Logging interval in [s].
        control_period: Hold interval of sampled mode in [s].

    Raises:
        InsufficientMemoryError: If the logged samples would not fit.
        StiffnessRangeError: At the first sample time and joint where σ_d leaves the range.
        ParameterError: If the step is beyond RK4's stability limit (the message gives the
            largest stable ``dt``).
    """
    n = int(plant.n)
    _check_memory(n, duration, sample_period, mode, control_period)
    _check_stiffness_reference(plant, controller, t0, t0 + duration, sample_period)
    if integrator == "rk4" and step is not None:
        _check_step(plant, controller, x0, u0, t0, mode, step, dt, substeps)


def _available_memory() -> float | None:
    """Bytes of memory available to this process now, or None if unknown."""
    available = None
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    available = float(line.split()[1]) * 1024.0
                    break
    except OSError:
        pass
    if available is None:
        try:
            available = float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):
            return None
    try:  # a cgroup v2 limit (containers)
        limit = open("/sys/fs/cgroup/memory.max", encoding="ascii").read().strip()
        used = open("/sys/fs/cgroup/memory.current", encoding="ascii").read().strip()
        if limit != "max":
            available = min(available, max(0.0, float(limit) - float(used)))
    except (OSError, ValueError):
        pass
    return available


def _check_memory(n: int, duration: float, sample_period: float, mode: str,
                  control_period: float) -> None:
    samples = duration / sample_period + 2.0
    needed = samples * (BYTES_PER_SAMPLE_AND_JOINT * n + 8.0)
    if mode == "sampled":  # the merged control and sample instants and their masks
        needed += (duration / control_period + samples) * 10.0
    available = _available_memory()
    if available is None:
        return
    limit = MEMORY_FRACTION * available
    if needed > limit:
        longest = limit / (BYTES_PER_SAMPLE_AND_JOINT * n + 8.0) * sample_period
        raise InsufficientMemoryError(
            needed, limit, samples,
            f"shorten the duration (at most about {longest:.3g} s at this sample period) "
            f"or log less often (a longer sample_period than {sample_period:g} s)")


def _reference_values(ref: Any, times: np.ndarray) -> np.ndarray:
    """A reference's values ``(m, n)`` at the times, vectorized (:func:`grid_evaluator`)."""
    return grid_evaluator(ref, 0)(np.ascontiguousarray(times, dtype=float))[:, 0, :]


def _check_stiffness_reference(plant: Any, controller: Any, t0: float, t_final: float,
                               sample_period: float) -> None:
    k_ref = getattr(controller, "k_ref", None)
    bounds = getattr(plant, "stiffness_bounds", None)
    if k_ref is None or bounds is None:
        return
    low, high = (np.broadcast_to(np.asarray(b, dtype=float), (plant.n,)) for b in bounds())
    evaluate = grid_evaluator(k_ref, 0)
    times = sample_grid(t0, t_final, sample_period)
    names = tuple(getattr(plant, "joint_names", ()) or range(plant.n))
    inputs = getattr(getattr(plant, "stiffness", None), "stiffness_inputs", None)
    # a mixed arm's constant-stiffness joints do not read their k_ref entries
    used = (np.asarray(inputs(plant.n), dtype=bool) if inputs is not None
            else np.ones(plant.n, dtype=bool))
    for start in range(0, times.size, _REFERENCE_CHUNK):
        chunk = times[start:start + _REFERENCE_CHUNK]
        sigma = evaluate(chunk)[:, 0, :]
        if sigma.shape[1] != plant.n:
            return  # the controller's own checks report the shape
        bad = ~np.isfinite(sigma) | ~(sigma > 0.0) | (sigma < low) | (sigma > high)
        bad &= used
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise StiffnessRangeError(names[j], sigma[i, j], low[j], high[j],
                                      time=float(chunk[i]), what="stiffness reference")


def rk4_amplification(z: np.ndarray) -> np.ndarray:
    """RK4's amplification factor ``R(z) = 1 + z + z²/2 + z³/6 + z⁴/24`` on ``ẋ = λ x``."""
    z = np.asarray(z, dtype=complex)
    return 1.0 + z * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z / 24.0)))


def largest_stable_step(eigenvalues: np.ndarray) -> float:
    """The largest RK4 step in [s] for which every mode λ keeps ``|R(hλ)| ≤ max(1, |e^(hλ)|)``.

    Args:
        eigenvalues: The modes λ in [1/s] (complex).

    Returns:
        The step in [s] (inf when no mode limits it).
    """
    best = math.inf
    for lam in np.asarray(eigenvalues, dtype=complex).ravel():
        size = abs(lam)
        if not np.isfinite(size) or size == 0.0:
            continue

        def stable(h: np.ndarray, lam: complex = lam) -> np.ndarray:
            z = h * lam
            return (np.abs(rk4_amplification(z))
                    <= np.maximum(1.0, np.exp(z.real)) * (1.0 + 1e-9))

        grid = np.linspace(0.0, 4.0 / size, 4001)[1:]
        ok = stable(grid)
        if ok.all():
            continue
        first = int(np.argmin(ok))
        lo = 0.0 if first == 0 else float(grid[first - 1])
        hi = float(grid[first])
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if stable(np.array([mid]))[0]:
                lo = mid
            else:
                hi = mid
        best = min(best, lo)
    return best


def _jacobian(f: Any, x: np.ndarray) -> np.ndarray:
    """Central finite differences of ``f`` at ``x``."""
    columns = []
    for j in range(x.size):
        h = 1e-6 * max(1.0, abs(float(x[j])))
        e = np.zeros_like(x)
        e[j] = h
        columns.append((np.asarray(f(x + e), dtype=float) - np.asarray(f(x - e), dtype=float))
                       / (2.0 * h))
    return np.column_stack(columns)


def _check_step(plant: Any, controller: Any, x0: np.ndarray, u0: np.ndarray, t0: float,
                mode: str, step: float, dt: float | None, substeps: int | None) -> None:
    derivative = plant.derivative
    try:
        if mode == "continuous":
            def loop(x: np.ndarray) -> np.ndarray:
                return derivative(t0, x, controller(t0, x))
        else:
            def loop(x: np.ndarray) -> np.ndarray:
                return derivative(t0, x, u0)
        J = _jacobian(loop, x0)
    except Exception:  # noqa: BLE001 - a check, not a run: the run reports what is wrong
        return
    if not np.all(np.isfinite(J)):
        return
    eigenvalues = np.linalg.eigvals(J)
    limit = largest_stable_step(eigenvalues)
    if step <= limit:
        return
    fastest = float(np.max(np.abs(eigenvalues)))
    which = ("closed-loop mode" if mode == "continuous"
             else "mode of the plant under the held input (sampled mode)")
    if dt is not None:
        name, value = "dt", dt
        given = (f" (dt = {dt:g} s gives RK4 steps of {step:.3g} s)"
                 if not math.isclose(dt, step) else "")
    elif substeps is not None:
        name, value, given = "substeps", substeps, f" (RK4 steps of {step:.3g} s)"
    else:
        name, value, given = "dt", None, f" (the default step is {step:.3g} s)"
    limit_text = (f"an RK4 step of at most {limit:.4g} s{given}" if name == "substeps"
                  else f"at most {limit:.4g} s{given}")
    raise ParameterError(
        name, value,
        f"{limit_text}: with a longer step RK4 is unstable for the fastest {which} of this "
        f"arm, |λ| = {fastest:.4g} rad/s (RK4 needs h |λ| below about 2.8; a few times "
        "shorter is also accurate)")


def simulate(plant: Any, controller: ControllerProtocol, *, duration: float,
             x0: np.ndarray, mode: str = "continuous", control_period: float = 1e-3,
             integrator: str = "rk4", dt: float | None = None, substeps: int | None = None,
             rtol: float = 1e-10, atol: float = 1e-10, sample_period: float | None = None,
             progress: bool = False, t0: float = 0.0,
             bound: float | None = None, backend: str = "auto",
             torque_max: Any = None, stiffness_input_max: Any = None,
             sensing: Any = None) -> Results:
    """Simulate ``plant`` in closed loop with ``controller`` and log the trajectory.

    Every argument after ``controller`` is keyword-only.

    Args:
        plant: A ``vsc.model.VariableStiffnessArm`` (state ``[q, q̇, θ, θ̇, s, ṡ]``, eq. (8);
            input ``[τ, u_k]``).
        controller: A callable ``controller(t, x) -> u`` with ``tau_k``, ``desired`` and
            ``describe`` (see :class:`ControllerProtocol`).
        duration: Simulated time in [s], ``> 0``.
        x0: Initial state, shape ``(6n,)``.
        mode: ``"continuous"`` or ``"sampled"`` (zero-order hold, see the module doc).
        control_period: Hold interval T of sampled mode in [s] (recorded, unused otherwise).
        integrator: ``"rk4"`` or one of ``"RK45"``, ``"DOP853"``, ``"Radau"``, ``"LSODA"``.
        dt: RK4 step in [s]; shortened to divide the sample period (continuous) or the
            control period (sampled), with a :class:`~vsc.exceptions.TimeStepWarning` when
            it is longer than that period. Default: :func:`default_time_step`.
        substeps: Alternatively to ``dt``, the number of RK4 steps per sample period
            (continuous) or per control period (sampled).
        rtol: Relative tolerance of the scipy methods.
        atol: Absolute tolerance of the scipy methods.
        sample_period: Logging interval in [s]; default 1e-3 s (continuous) or
            ``control_period`` (sampled). A last shorter interval ends at ``t0 + duration``.
        progress: Whether to draw a progress bar on stderr.
        t0: Start time in [s].
        bound: Optional bound on ``max |x|``; exceeding it counts as divergence.
        backend: ``"python"`` (this module's loop), ``"compiled"`` (the numba loop of
            :mod:`vsc.simulation.compiled`: same grid, stages and logs, much faster) or
            ``"auto"`` (compiled when the plant, controller and integrator are supported,
            else python). ``meta["backend"]`` records which ran.
        torque_max: Motor torque limit in [N m] (a number or one per joint, inf:
            unlimited); the applied τ is saturated to it (see
            :mod:`vsc.simulation.actuation`). Default: the plant's
            ``params.torque_max`` (the VSA file's), else unlimited.
        stiffness_input_max: Limit of |u_k| (units of u_k), likewise.
        sensing: What the controller sees (sampled mode only): a
            :class:`vsc.simulation.sensing.SensingSettings` or a dict of its keys
            (encoders, stiffness noise, velocity estimator, delay, seed); None: the true
            state. ``meta["sensing"]`` records it.

    Returns:
        The logged :class:`~vsc.simulation.results.Results` (samples at ``t0``, every
        sample period, and ``t0 + duration``), with the run described in ``meta``.

    Raises:
        ParameterError: If an option is invalid (unknown mode, integrator or backend,
            non-positive periods or duration, both ``dt`` and ``substeps`` given, a
            string or boolean where a number belongs), or the controller's model
            (``controller.plant``) has other joints or another stiffness model than
            ``plant``.
        ArgumentTypeError: If ``plant`` or ``controller`` is not one (None, a robot name,
            an ``Arm`` instead of a plant, ...) or ``x0`` is None.
        InsufficientMemoryError: If the logged samples would not fit in memory.
        StiffnessRangeError: If the stiffness reference leaves the device's range at some
            sample time (checked before the run), or the state leaves it.
        SensingModeError: If ``sensing`` is given in continuous mode.
        SamplingAliasError: In sampled mode, if the controller is designed on the exact
            ZOH model and the period aliases an elastic mode along its references
            (:func:`vsc.control.sampling.check_sampling`, before the first law
            evaluation); a continuous law held there gets a
            :class:`~vsc.exceptions.SamplingAliasWarning` instead.
        ParameterError: If the sensing delay is as long as the run or longer
            (``sensing.delay``), or ``dt``/``substeps`` ask for more than
            :data:`MAX_STEPS_PER_INTERVAL` steps per interval or :data:`MAX_RK4_STEPS`
            in the run.
        UnsupportedBackendError: If ``backend="compiled"`` and the combination is not
            supported (the message says what is not).
        ShapeError: If ``x0`` is not ``(6n,)`` or the controller's output is not ``(2n,)``.
        NonFiniteError: If ``x0`` or the controller's first output is not finite.
        SimulationDivergedError: If the state becomes non-finite or exceeds ``bound``
            (with the last good time and state).
        StiffnessRangeError: If a logged state's joint stiffness leaves the plant's range
            (with the time and the state).
        SingularDecouplingError: If a feedback-linearizing law reaches (or steps across)
            its singular set (with the time, state and joints).
        VscError: Whatever the controller or plant raise (e.g. ``SingularDecouplingError``)
            propagates, with its ``time`` attribute set when it was None and a note with
            the simulation time.
    """
    run = _checked_run(plant, controller, duration, x0, mode=mode,
                       control_period=control_period, integrator=integrator, dt=dt,
                       substeps=substeps, rtol=rtol, atol=atol, sample_period=sample_period,
                       progress=progress, t0=t0, bound=bound, backend=backend,
                       torque_max=torque_max, stiffness_input_max=stiffness_input_max,
                       sensing=sensing)
    prepare_controller(controller, run.mode, run.control_period, run.t0, run.sensing,
                       run.limits.u_max, run.t_final)
    # the pre-flight of the sampling: before the first law evaluation (a design at an
    # aliasing period may fail there with a less telling error) and any integration
    aliased = check_sampling(plant, controller, run.mode, run.control_period, run.t0,
                             run.duration, evaluate=_reference_values)
    run = run._replace(**_rk4_steps(plant, run))

    compiled = _compiled_backend(plant, controller, run.integrator, run.backend) \
        if run.backend != "python" else None
    # The first evaluations below (u0, the step check) run the laws' compiled kernels: on a
    # first use that is where most of the compiling happens, so it is announced (and timed
    # into meta["compile_time"]) here, not only when the loop itself is compiled.
    first_compile = compiled is not None and _first_compile(compiled, run.mode)
    setup_start = time.perf_counter()
    if first_compile and run.progress:
        from vsc.simulation.compiled import COMPILING_NOTICE  # loaded by _first_compile

        sys.stderr.write(COMPILING_NOTICE)
        sys.stderr.flush()
    u0 = _controller_output(controller, run.t0, run.x0, run.n)
    check_before_running(plant, controller, run.x0, u0, mode=run.mode,
                         integrator=run.integrator, step=run.step, dt=run.dt,
                         substeps=run.substeps, t0=run.t0, duration=run.duration,
                         sample_period=run.sample_period, control_period=run.control_period)
    if run.shortened is not None:  # after the checks: a step they refuse is an error, not this
        warnings.warn(run.shortened, stacklevel=2)
    if aliased is not None:  # a held continuous law at an aliasing period: it still runs
        warnings.warn(aliased, stacklevel=2)
    if compiled is not None:
        setup_time = time.perf_counter() - setup_start if first_compile else 0.0
        return _simulate_compiled(compiled, plant, controller, run, setup_time=setup_time,
                                  announced=first_compile)
    return _simulate_python(plant, controller, run, u0)


class _Run(NamedTuple):
    """A run's settings as :func:`simulate` checked them, before its loop starts.

    Attributes:
        n: Number of joints.
        x0: Initial state ``(6n,)``.
        t0: Start time [s].
        duration: Simulated time [s].
        t_final: ``t0 + duration`` [s].
        mode: ``"continuous"`` or ``"sampled"``.
        control_period: Hold interval T [s].
        integrator: ``"rk4"`` or a scipy method.
        dt: The ``dt`` asked for [s] (None: the default).
        substeps: The ``substeps`` asked for (None: not given).
        rtol: Relative tolerance of the scipy methods.
        atol: Absolute tolerance of the scipy methods.
        sample_period: Logging interval [s].
        bound: Bound on max |x| (None: none).
        backend: ``"auto"``, ``"python"`` or ``"compiled"``.
        progress: Whether a progress bar is drawn.
        limits: The actuator limits (:func:`~vsc.simulation.actuation.actuation_limits`).
        sensing: The :class:`~vsc.simulation.sensing.SensingSettings`, or None.
        step: The RK4 step [s] (None: a scipy method, or not chosen yet).
        steps: RK4 steps per interval (None likewise).
        shortened: The :class:`~vsc.exceptions.TimeStepWarning` of a ``dt`` longer than
            the interval, warned once the run is checked (None: none).
    """

    n: int
    x0: np.ndarray
    t0: float
    duration: float
    t_final: float
    mode: str
    control_period: float
    integrator: str
    dt: float | None
    substeps: int | None
    rtol: float
    atol: float
    sample_period: float
    bound: float | None
    backend: str
    progress: bool
    limits: Any
    sensing: Any
    step: float | None = None
    steps: int | None = None
    shortened: TimeStepWarning | None = None


def _checked_run(plant: Any, controller: Any, duration: Any, x0: Any, *, mode: Any,
                 control_period: Any, integrator: Any, dt: Any, substeps: Any, rtol: Any,
                 atol: Any, sample_period: Any, progress: Any, t0: Any, bound: Any,
                 backend: Any, torque_max: Any, stiffness_input_max: Any,
                 sensing: Any) -> _Run:
    """:func:`simulate`'s arguments checked and normalised (its errors, nothing run yet)."""
    check_simulate_arguments(plant, controller, duration, x0, mode=mode,
                             control_period=control_period, integrator=integrator, dt=dt,
                             substeps=substeps, rtol=rtol, atol=atol,
                             sample_period=sample_period, t0=t0, bound=bound, backend=backend,
                             progress=progress, modes=MODES, methods=METHODS,
                             backends=BACKENDS)
    n = int(plant.n)
    x0 = as_vector("x0", x0, 6 * n)
    t0 = float(t0)
    duration = _positive("duration", duration)
    control_period = _positive("control_period", control_period)
    for name, value, valid in (("mode", mode, MODES), ("integrator", integrator, METHODS),
                               ("backend", backend, BACKENDS)):
        if value not in valid:
            raise ParameterError(name, value, f"one of {list(valid)}")
    if sample_period is None:
        sample_period = DEFAULT_SAMPLE_PERIOD if mode == "continuous" else control_period
    sample_period = _positive("sample_period", sample_period)
    if dt is not None and substeps is not None:
        raise ParameterError("substeps", substeps, "None when dt is given (give one of them)")
    limits = actuation_limits(plant, torque_max, stiffness_input_max)
    sensing = sensing_settings(sensing)
    if sensing is not None and mode != "sampled":
        raise SensingModeError(mode)
    check_delay(sensing, duration, control_period)
    _check_controller_model(plant, controller)
    check_state = getattr(plant, "check_state", None)
    if check_state is not None:
        check_state(x0, t0)
    return _Run(n=n, x0=x0, t0=t0, duration=duration, t_final=t0 + duration, mode=mode,
                control_period=control_period, integrator=integrator, dt=dt,
                substeps=substeps, rtol=rtol, atol=atol, sample_period=sample_period,
                bound=bound, backend=backend, progress=progress, limits=limits,
                sensing=sensing)


def _rk4_steps(plant: Any, run: _Run) -> dict[str, Any]:
    """The RK4 step of a run: ``step`` [s], ``steps`` per interval, and ``shortened``.

    Nothing for a scipy method. Raises what ``substeps``, ``dt`` and the memory and
    step-count checks raise.
    """
    if run.integrator != "rk4":
        return {}
    interval = run.sample_period if run.mode == "continuous" else run.control_period
    interval = min(interval, run.duration)
    shortened = None
    if run.substeps is not None:
        substeps = run.substeps
        if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
            raise ParameterError("substeps", substeps, "an integer >= 1")
        steps = int(substeps)
    elif run.dt is not None:
        dt = _positive("dt", run.dt)
        steps = max(1, math.ceil(min(interval / dt, 2.0 * MAX_RK4_STEPS) - 1e-9))
        if dt > interval * (1.0 + 1e-9):  # not only rounded to divide it: say so
            period = "control period" if run.mode == "sampled" else "sample period"
            period_length = (run.sample_period if run.mode == "continuous"
                             else run.control_period)
            shortened = TimeStepWarning(dt, interval, period if period_length <= run.duration
                                        else "duration")
    else:
        _, steps = default_time_step(plant, run.x0, interval)
    _check_memory(run.n, run.duration, run.sample_period, run.mode, run.control_period)
    _check_step_count(steps, interval, run.duration, run.dt, run.substeps)
    return {"step": interval / steps, "steps": steps, "shortened": shortened}


def _simulate_python(plant: Any, controller: Any, run: _Run, u0: np.ndarray) -> Results:
    """This module's loop (continuous or sampled) over a checked run, with its meta."""
    recorder = _Recorder(plant, controller, sample_grid(run.t0, run.t_final,
                                                        run.sample_period), run.n)
    bar = ProgressBar(run.t0, run.t_final) if run.progress else None
    wall_start = time.perf_counter()
    try:
        if run.mode == "continuous":
            _run_continuous(plant, controller, recorder, bar, run, u0)
        else:
            _run_sampled(plant, controller, recorder, bar, run.x0, u0, run.t0, run.t_final,
                         run.control_period, run.sample_period, run.integrator, run.step,
                         run.rtol, run.atol, run.bound, run.n, run.limits.u_max,
                         run.sensing)
    except BaseException:
        if bar is not None:
            bar.abort()
        raise
    wall = time.perf_counter() - wall_start
    if bar is not None:
        bar.close()
    meta = _meta(plant, controller, wall=wall, **_meta_run(run))
    meta["backend"] = "python"
    note = getattr(controller, "backend_note", None)
    if run.backend == "auto" and not note and (
            hasattr(getattr(plant, "stiffness", None), "joint_kinds")
            or np.any(getattr(plant, "rigid", False))):
        from vsc.simulation import compiled  # a mixed arm: the compiled loop's reason

        note = compiled.unsupported_reason(plant, controller, run.integrator)
    if run.backend == "auto" and note:  # a law without a compiled form says why it ran here
        meta["backend_note"] = str(note)
    results = recorder.results(meta)
    _actuation_meta(results, run.limits, run.sensing)
    return results


def _meta_run(run: _Run) -> dict[str, Any]:
    """The settings of a run that :func:`_meta` records."""
    return {"mode": run.mode, "control_period": run.control_period,
            "integrator": run.integrator, "step": run.step, "steps": run.steps,
            "rtol": run.rtol, "atol": run.atol, "sample_period": run.sample_period,
            "t0": run.t0, "duration": run.duration, "bound": run.bound}


def _run_continuous(plant: Any, controller: Any, recorder: _Recorder,
                    bar: ProgressBar | None, run: _Run, u0: np.ndarray) -> None:
    """The continuous loop: the law inside every derivative evaluation, logged per sample."""
    n, u_max, derivative = run.n, run.limits.u_max, plant.derivative
    stage_flags = [np.zeros(2 * n, dtype=bool)]  # the interval's stages' clips

    def closed_loop(t: float, x: np.ndarray) -> np.ndarray:
        u = _input_during_run(controller, t, x, n)
        if run.limits.limited:
            u, flags = saturate(u, u_max)
            stage_flags[0] |= flags
        return derivative(t, x, u)

    def on_sample(i: int, t: float, x: np.ndarray) -> None:
        if i > 0 and run.integrator == "rk4":  # [t_(i−1), t_i)'s stages: sample i − 1
            recorder.merge_flags(i - 1, stage_flags[0])
            stage_flags[0] = np.zeros(2 * n, dtype=bool)
        u = u0 if i == 0 else _input_during_run(controller, t, x, n)
        recorder.record(i, x, *saturate(u, u_max))
        if bar is not None:
            bar.update(t)

    if run.integrator == "rk4":
        integrate_rk4(closed_loop, run.t0, run.x0, run.t_final, run.sample_period, run.steps,
                      on_sample, run.bound)
        return
    rhs = closed_loop
    if bar is not None:
        # scipy reports the samples only at the end: follow its evaluations instead.
        def rhs(t: float, x: np.ndarray) -> np.ndarray:
            bar.update(t)
            return closed_loop(t, x)
    integrate_scipy(rhs, run.t0, run.x0, run.t_final, run.sample_period, run.integrator,
                    run.rtol, run.atol, on_sample=on_sample, bound=run.bound)


def _actuation_meta(results: Results, limits: Any, sensing: Any) -> None:
    """``meta["actuation"]`` (limits, each joint's saturated time) and ``meta["sensing"]``."""
    summary = saturation_summary(results.t, results.tau_saturated, results.u_k_saturated,
                                 limits)
    results.meta["actuation"] = to_jsonable(summary)
    # the sweep's `saturation` metric (vsc.sweep.metrics)
    results.meta["saturation_fraction"] = summary["saturation_fraction"]
    results.meta["sensing"] = None if sensing is None else to_jsonable(sensing.describe())


def prepare_controller(controller: Any, mode: str, control_period: float, t0: float,
                       sensing: Any = None, u_max: Any = None,
                       t_final: float | None = None) -> None:
    """Tell a controller the run's settings before its first sample (``prepare_run``).

    A controller with a design period or internal state has ``prepare_run(mode,
    control_period, t0)``; each of ``t_final`` (the run's end [s]: the span a gain
    schedule is designed over), ``sensing`` and ``u_max`` (the run's
    :class:`~vsc.simulation.sensing.SensingSettings` and actuator limits ``(2n,)``: to
    compensate the delay or observe what is not measured) that its ``prepare_run``
    accepts by name is passed too.

    Raises:
        ParameterError: Named ``sensing.velocity``, for ``"none"`` with a controller that
            reads velocities (one without ``observes_velocities``).
    """
    if (sensing is not None and sensing.velocity == "none"
            and not getattr(controller, "observes_velocities", False)):
        raise ParameterError("sensing.velocity", "none", (
            f"'true' or 'difference' for {type(controller).__name__}, which reads the "
            "velocities; 'none' (positions only) needs a controller with its own observer: "
            "[controller] type = \"sampled_data\""))
    prepare = getattr(controller, "prepare_run", None)
    if prepare is None:
        return
    import inspect

    try:
        names = inspect.signature(prepare).parameters
    except (TypeError, ValueError):  # pragma: no cover - builtins without a signature
        names = {}
    extra = {"t_final": t_final, "sensing": sensing, "u_max": u_max}
    prepare(mode=mode, control_period=control_period, t0=t0,
            **{key: value for key, value in extra.items() if key in names})


def _check_controller_model(plant: Any, controller: Any) -> None:
    """The controller's model must have the plant's joints and stiffness model."""
    model = getattr(controller, "plant", None)
    if model is None or model is plant or not hasattr(model, "stiffness"):
        return

    check_compatible_models(plant, model)


def _first_compile(setup: Any, mode: str) -> bool:
    """Whether this run's loop is neither compiled in this process nor in numba's cache."""
    from vsc.simulation import compiled  # local: see _compiled_backend (optional, start-up)

    return not compiled.is_compiled(setup, mode) and not compiled._cached(setup, mode)


def _compiled_backend(plant: Any, controller: Any, integrator: str, backend: str) -> Any:
    """The compiled setup when the compiled loop runs, None for the Python loop."""
    try:  # local: numba is optional for the Python loop, and the kernels cost ~0.5 s to import
        from vsc.simulation import compiled
    except ImportError as exc:  # numba or the compiled kernel missing
        if backend == "compiled":
            raise UnsupportedBackendError(
                "compiled", f"it cannot be imported ({exc}); install numba "
                "(pip install numba)") from exc
        return None
    reason = compiled.unsupported_reason(plant, controller, integrator)
    if reason is None:
        return compiled.build_setup(plant, controller)
    if backend == "compiled":
        raise UnsupportedBackendError("compiled", reason, compiled.supported())
    return None


def _simulate_compiled(setup: Any, plant: Any, controller: Any, run: _Run, *,
                       setup_time: float, announced: bool) -> Results:
    """The compiled loop (vsc.simulation.compiled) with this module's grid and meta.

    ``setup_time`` [s] is the compiling already done (announced on stderr when
    ``announced``) and goes into ``meta["compile_time"]``.
    """
    from vsc.simulation import compiled  # local: see _compiled_backend (optional, start-up)

    samples = sample_grid(run.t0, run.t_final, run.sample_period)
    stream = sys.stderr if run.progress and not announced else None
    compile_time = setup_time + compiled.warm_up(setup, stream, run.mode)
    bar = ProgressBar(run.t0, run.t_final) if run.progress else None
    wall_start = time.perf_counter()
    try:
        arrays = compiled.run_compiled(plant, controller, run.x0, run.t0, run.t_final,
                                       run.mode, run.control_period, samples, run.steps,
                                       run.step, run.bound, bar, setup, run.sample_period,
                                       run.limits.u_max, run.sensing)
    except BaseException:
        if bar is not None:
            bar.abort()
        raise
    wall = time.perf_counter() - wall_start
    if bar is not None:
        bar.close()
    meta = _meta(plant, controller, wall=wall, **_meta_run(run))
    meta["backend"] = "compiled"
    meta["compile_time"] = compile_time
    meta["compiled_now"] = compile_time > 0.0 and compiled.compiled_in_this_process()
    results = Results(t=samples.copy(), meta=meta, **arrays)
    _actuation_meta(results, run.limits, run.sensing)
    return results


def _run_sampled(plant: Any, controller: Any, recorder: _Recorder, bar: ProgressBar | None,
                 x0: np.ndarray, u0: np.ndarray, t0: float, t_final: float, period: float,
                 sample_period: float, integrator: str, step: float | None, rtol: float,
                 atol: float, bound: float | None, n: int, u_max: np.ndarray,
                 sensing: Any = None) -> None:
    """Zero-order hold: integrate each hold interval with its own constant input.

    The held input is the law's output saturated to ``u_max`` (the applied one). With
    ``sensing`` the law sees the measured state (:mod:`vsc.simulation.sensing`) and its
    output is delayed; the first instant is then evaluated again at the measured x0
    (after ``prepare_run``, so a controller's internal state starts as in the compiled
    loop).
    """
    points, is_sample, is_control, counts = hold_grid(
        t0, t_final, period, recorder.t, step if integrator == "rk4" else None, sample_period)
    derivative = plant.derivative
    x = x0
    u, flags = saturate(u0, u_max)
    sample_index = 0
    held = [u]
    if sensing is not None:
        sense, _, estimate, delay_u, delay_sat, _ = sensing_arrays(sensing, n, 0)
        rng = (np.random.default_rng(sensing.seed) if sensing.stiffness_noise > 0.0
               else None)
        zeros = np.zeros(n)
        measured = np.empty(6 * n)
        instants = 0  # control instants so far
        prepare_controller(controller, "sampled", period, t0, sensing, u_max, t_final)

    def hold(t: float, state: np.ndarray) -> np.ndarray:
        return derivative(t, state, held[0])

    for i, t in enumerate(points):
        t = float(t)
        if sensing is not None and is_control[i]:
            noise = zeros if rng is None else rng.standard_normal(n)
            measure(x, sense, noise, estimate, t - estimate[6 * n], instants == 0, measured)
            estimate[6 * n] = t
            u, flags = saturate(_input_during_run(controller, t, measured, n,
                                                  sensing.velocity == "none"), u_max)
            u, flags = u.copy(), flags.copy()
            delay_input(delay_u, delay_sat, instants, u, flags)
            instants += 1
            held[0] = u
        elif is_control[i] and i > 0:
            u, flags = saturate(_input_during_run(controller, t, x, n), u_max)
            held[0] = u
        if is_sample[i]:
            recorder.record(sample_index, x, u, flags)
            sample_index += 1
            if bar is not None:
                bar.update(t)
        if i + 1 == points.size:
            break
        t_next = float(points[i + 1])
        if integrator == "rk4":
            count = int(counts[i])
            x = rk4_advance(hold, t, x, (t_next - t) / count, count, bound)
        else:
            x = integrate_scipy(hold, t, x, t_next, t_next - t, integrator, rtol, atol,
                                bound=bound, sample_times=np.array([t, t_next])).x[-1]


class _Recorder:
    """Preallocated per-sample log of everything :class:`Results` holds."""

    def __init__(self, plant: Any, controller: Any, t: np.ndarray, n: int):
        self.plant = plant
        self.controller = controller
        self.stiffness = plant.stiffness
        bounds = getattr(plant, "stiffness_bounds", None)
        self.bounds = bounds() if callable(bounds) else None
        self.n = n
        self.t = t
        count = t.size
        self.arrays = {name: np.empty((count, n)) for name in (
            "q", "dq", "theta", "dtheta", "k", "dk", "s", "ds", "tau", "tau_k", "u_k",
            "q_des", "k_des")}
        self.flags = {name: np.zeros((count, n), dtype=bool) for name in (
            "tau_saturated", "u_k_saturated")}
        # the controller's online estimates (``adapt``), logged after each sample's update
        self.adaptation = getattr(controller, "adaptation", None)
        self.estimates = (None if self.adaptation is None
                          else np.full((count, len(self.adaptation.names)), np.nan))

    def record(self, i: int, x: np.ndarray, u: np.ndarray,
               saturated: np.ndarray | None = None) -> None:
        """Log sample ``i`` (at ``self.t[i]``) of state ``x`` with the applied input ``u``.

        ``saturated`` ``(2n,)`` bool: where the law's output was beyond its limit.
        """
        if saturated is not None:
            self.flags["tau_saturated"][i] = saturated[:self.n]
            self.flags["u_k_saturated"][i] = saturated[self.n:]
        t = float(self.t[i])
        a = self.arrays
        state = self.plant.split(x)
        q, dq, theta, dtheta, s, ds = (state.q, state.dq, state.theta, state.dtheta,
                                       state.s, state.ds)
        a["q"][i] = q
        a["dq"][i] = dq
        a["theta"][i] = theta
        a["dtheta"][i] = dtheta
        a["s"][i] = s
        a["ds"][i] = ds
        f, df, _ = self.stiffness.f(s)
        _, dg, ddg, _ = self.stiffness.g(q - theta)
        # σ = f(s) g'(δ) and σ̇ = f'(s) ṡ g'(δ) + f(s) g''(δ) δ̇: the compiled log's law
        a["k"][i], a["dk"][i] = spring_rates(f, df, dg, ddg, ds, dq - dtheta)
        if self.bounds is not None:
            exc = stiffness_range_error(self.plant, self.bounds, self.t[i:i + 1],
                                        a["k"][i:i + 1], x[None, :])
            if exc is not None:
                raise exc
        blank_rigid(a, getattr(self.plant, "rigid", None), i)  # as the compiled log
        a["tau"][i] = u[:self.n]
        a["u_k"][i] = u[self.n:]
        try:
            a["tau_k"][i] = self.controller.tau_k(t, x, u)
            q_des, k_des = self.controller.desired(t)
        except Exception as exc:
            annotate_time(exc, t)
            raise
        a["q_des"][i] = q_des
        a["k_des"][i] = k_des
        if self.estimates is not None:
            self.estimates[i] = self.adaptation.logged

    def merge_flags(self, i: int, saturated: np.ndarray) -> None:
        """OR the clips of the integrator stages after sample ``i`` into its flags."""
        self.flags["tau_saturated"][i] |= saturated[:self.n]
        self.flags["u_k_saturated"][i] |= saturated[self.n:]

    def results(self, meta: dict) -> Results:
        """Bundle the log into :class:`Results`."""
        if self.estimates is not None:
            from vsc.control.adaptation import estimates_meta

            meta["estimates"] = estimates_meta(self.controller, self.plant)
        return Results(t=self.t.copy(), meta=meta, **self.arrays, **self.flags,
                       estimates=self.estimates)


def _controller_output(controller: Any, t: float, x: np.ndarray, n: int) -> np.ndarray:
    """Evaluate the controller once, checking its output is a finite (2n,) vector."""
    u = _guarded(controller, t, x)
    return as_vector(f"controller output u at t = {t:.9g} s", u, 2 * n)


def _input_during_run(controller: Any, t: float, x: np.ndarray, n: int,
                      positions_only: bool = False) -> np.ndarray:
    """The controller's output at a time after the start: a non-finite u is a divergence.

    With ``positions_only`` (``[sensing] velocity = "none"``) the velocity slots of the
    measured x are NaN by design and only the positions are checked.

    Raises:
        SimulationDivergedError: If x is non-finite (an RK4 stage overflowed: the law is
            not evaluated there), or u has non-finite entries, or the law raises
            NonFiniteError, while x is finite (with the time and the state).
        ShapeError: If u is not a (2n,) vector.
    """
    bad = np.flatnonzero(~np.isfinite(x))
    if positions_only:
        bad = bad[(bad // n) % 2 == 0]
    if bad.size:
        raise SimulationDivergedError(t, x, nonfinite_state_reason(bad))
    try:
        u = _guarded(controller, t, x)
    except NonFiniteError as exc:  # an intermediate of the law overflowed at this state
        raise SimulationDivergedError(t, x, nonfinite_law_reason(exc)) from exc
    values = np.asarray(u, dtype=float)
    if values.shape == (2 * n,) and not np.all(np.isfinite(values)) and np.all(np.isfinite(x)):
        raise nonfinite_input_error(t, x, values)
    return as_vector(f"controller output u at t = {t:.9g} s", u, 2 * n)


def _guarded(controller: Any, t: float, x: np.ndarray) -> np.ndarray:
    try:
        return controller(t, x)
    except Exception as exc:
        annotate_time(exc, t)
        raise


def _check_step_count(steps: int, interval: float, duration: float, dt: float | None,
                      substeps: int | None) -> None:
    """Refuse an RK4 step beyond :data:`MAX_STEPS_PER_INTERVAL` or :data:`MAX_RK4_STEPS`.

    Args:
        steps: RK4 steps per interval.
        interval: The sample period (continuous) or control period (sampled) in [s].
        duration: Simulated time in [s].
        dt: The ``dt`` asked for in [s], or None.
        substeps: The ``substeps`` asked for, or None.

    Raises:
        ParameterError: Naming ``dt`` (or ``substeps``) with the valid range (one step
            per interval is always allowed: longer runs are bounded by their memory).
    """
    intervals = max(1, math.ceil(duration / interval - 1e-9))
    most = max(1, min(MAX_STEPS_PER_INTERVAL, MAX_RK4_STEPS // intervals))
    if steps <= most:
        return
    limit = (f"at most {MAX_STEPS_PER_INTERVAL:.0e} RK4 steps per {interval:.6g} s interval "
             f"and {MAX_RK4_STEPS:.0e} in the run")
    if substeps is not None:
        raise ParameterError("substeps", substeps, f"an integer in [1, {most}] for this "
                             f"{duration:.6g} s run of {intervals} intervals ({limit})")
    raise ParameterError("dt", dt, f"in [{interval / most:.3g}, {interval:.6g}] s for this "
                         f"{duration:.6g} s run ({limit}; a shorter step is below any mode "
                         "of a physical arm)")


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ParameterError(name, value, "a finite number > 0 (seconds)")
    return value


def _describe_model(plant: Any) -> dict[str, Any] | None:
    """:func:`vsc.model.describe_model` of a plant (None if there is none)."""
    if plant is None or not hasattr(plant, "n"):
        return None

    return describe_model(plant)


def _meta(plant: Any, controller: Any, **run: Any) -> dict[str, Any]:
    """The results' metadata: robot, VSA parameters, stiffness model, controller, run."""
    arm = getattr(plant, "arm", None)
    gravity = getattr(getattr(arm, "model", None), "gravity", None)
    if gravity is not None and hasattr(gravity, "linear"):
        gravity = np.asarray(gravity.linear, dtype=float)
    params = getattr(plant, "params", None)
    stiffness = plant.stiffness
    parameters = getattr(stiffness, "parameters", None)
    wall = run["wall"]
    meta = {
        "format_version": FORMAT_VERSION,
        "vsc_version": __version__,
        "n": int(plant.n),
        "robot": {
            "name": getattr(arm, "name", None),
            "source": getattr(arm, "source", None),
            "locked_joints": list(getattr(arm, "locked_joints", ()) or ()),
            "gravity": gravity,
        },
        "vsa": {name: getattr(params, name, None) for name in (
            "motor_inertia", "motor_damping", "link_damping", "stiffness_min",
            "stiffness_max", "source")},
        "stiffness": {
            "kind": getattr(stiffness, "kind", type(stiffness).__name__),
            "parameters": parameters() if callable(parameters) else None,
            "inertia_factor": _jsonable_factor(getattr(stiffness, "inertia_factor", None)),
        },
        "controller": controller.describe(),
        "plant": _describe_model(plant),
        "controller_model": _describe_model(getattr(controller, "plant", None)),
        "control": {"mode": run["mode"], "period": run["control_period"]},
        "integrator": {
            "method": run["integrator"],
            "dt": run["step"],
            "steps_per_interval": run["steps"],
            "rtol": None if run["integrator"] == "rk4" else run["rtol"],
            "atol": None if run["integrator"] == "rk4" else run["atol"],
            "bound": run["bound"],
        },
        "sample_period": run["sample_period"],
        "t0": run["t0"],
        "duration": run["duration"],
        "wall_time": wall,
        "real_time_factor": run["duration"] / wall if wall > 0.0 else None,
    }
    return to_jsonable(meta)




def _jsonable_factor(value: Any) -> Any:
    """The stiffness model's inertia factor c for the meta: a number, or one per joint."""
    if value is None or np.ndim(value) == 0:
        return None if value is None else float(value)
    return np.asarray(value, dtype=float).tolist()
