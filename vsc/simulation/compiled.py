"""The compiled closed-loop simulation: RK4, plant, controller and logging inside numba.

:func:`vsc.simulation.simulate` runs here with ``backend="compiled"`` (or ``"auto"``, when
:func:`unsupported_reason` finds nothing missing). The loop reproduces the Python path step
by step: the same sample grid, the same RK4 stage times (``t_i + j h``, ``+ h/2``, ``+ h``),
continuous mode (the controller inside every RK4 stage) or sampled mode (zero-order hold
over each control period, a whole number of RK4 steps per hold interval), and the same
logged arrays, so its :class:`~vsc.simulation.results.Results` are interchangeable with
the Python ones (``meta["backend"]`` says which ran).

What compiles:

- plants: :class:`vsc.model.VariableStiffnessArm` with any stiffness model of
  :mod:`vsc.stiffness.registry` (constant, direct, preload, antagonistic with the
  exponential, quadratic or cubic transmission, and any model registered later) — not a
  ``SecondOrderStiffness`` with user callables, a user subclass or a user transmission;
- controllers (each supplies its law's constants as a bundle,
  :meth:`~vsc.control.Controller.compiled_law`, whose type selects the compiled law, so a
  run compiles only its own law and only the loop of its mode):
  :class:`~vsc.control.DynamicFeedbackLinearization`,
  :class:`~vsc.control.StaticFeedbackLinearization` (law (23)/(30) with the outer loop
  (35)), :class:`~vsc.control.FeedforwardController` (Sec. III) and
  :class:`~vsc.control.MotorPDController` and the sampled-data
  :class:`~vsc.control.SampledDataController` and
  :class:`~vsc.control.CoupledSampledDataController` (sampled mode at their period; their
  integrator states live in the loop; the coupled one's gain schedule, designed in Python
  for the run's span by ``prepare_run``/``compiled_law``, is an array of the law bundle,
  read at the sample time ``ReferenceRows.t``; with ``[sensing] velocity = "none"`` or a
  delay its observer and delay predictor run in the loop too, their state after the
  integrators, ``CompiledSetup.state_size``, and the references are tabled d + 2 periods
  ahead) (exact classes);
- the integrator ``"rk4"``.

Plant and controller models may differ: the loop integrates the simulated plant's vector
field with its own :class:`~vsc.simulation._nb_control.ModelArrays`
(``CompiledSetup.plant_model``) while the law uses the arrays of ``controller.plant``
(``CompiledSetup.controller_model``), e.g. a controller designed on the nominal arm driving
a :func:`vsc.model.perturbed_plant`. Both must have the same joints (n, names, order) and
stiffness kind (:func:`vsc.model.check_compatible_models`).

References depend on time only, so they are evaluated before each chunk of the loop, at
every time the loop will need (vectorized for the built-in kinds, see
:mod:`vsc.references._grid`): the controller sees exact values, no interpolation.
The rigid-body terms come from :mod:`vsc.dynamics.compiled`.

Failures inside the loop come back as a status and are raised as the Python path raises
them: :class:`~vsc.exceptions.SimulationDivergedError` (last good time and state),
:class:`~vsc.exceptions.SingularDecouplingError` (state and time of the stage),
:class:`~vsc.exceptions.StiffnessRangeError` (the feedforward's range check, and the
plant's range at every logged sample, checked on the logged rows after each chunk), each
with the note "(raised during vsc.simulate at t = … s)".

One control step, for benchmarks (``scripts/bench.py``)::

    step = compiled_control_step(plant, controller)
    u = step(t, x)                 # references evaluated in Python at t, then one njit call
    u = step.evaluate(x, qd, kd)   # qd (5, n), kd (3, n) given: only the njit call
    step.function(*step.arguments(x, qd, kd))  # the bare njit call (the status)

``step.function`` is :func:`vsc.simulation._nb_control.nb_control_packed` (the law bundle
and the controller's model packed in two arrays); ``step.evaluate`` has a small Python
overhead on top of it.

Every njit function is ``cache=True`` and uses numba's ``error_model="numpy"`` (a division
by zero gives inf/NaN, which the status checks catch, instead of raising): the first use
compiles (tens of seconds) and later processes load the machine code from numba's cache
(:mod:`vsc._numba_cache`: keyed on the content of all of vsc's sources, so a change to a
file the loops inline recompiles them, and a reinstall of the same sources does not).
``simulate(..., progress=True)`` prints "compiling ..." once while that happens; the run's
``wall_time`` and ``real_time_factor`` exclude it (``meta["compile_time"]`` has it).
"""

from __future__ import annotations

import math
import time
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from vsc import _numba_cache  # noqa: F401 - vsc's numba cache locator, before any @njit
from vsc._rk4 import (
    RK4_NONFINITE_STAGE,
    RK4_NONFINITE_STATE,
    nb_over_bound,
    nb_rk4_combine,
    nb_rk4_stage,
)
from vsc.control._setup import (
    CompiledSetup,
    build_setup,
    compiled_laws,
    supported,
    unsupported_reason,
)
from vsc.control._status_errors import kernel_error
from vsc.exceptions import ParameterError
from vsc.model import (
    ModelArrays,
    model_arrays,
    nb_rk4_step,
)
from vsc.simulation import _nb_control as C
from vsc.simulation._failures import stiffness_range_error
from vsc.simulation.integrators import HoldGrid, hold_grid
from vsc.simulation.sample_log import blank_rigid, nb_log_row
from vsc.simulation.sensing import nb_delay_input, nb_measure, sensing_arrays

__all__ = [
    "CompiledControlStep",
    "CompiledSetup",
    "ModelArrays",
    "compiled_laws",
    "build_setup",
    "compiled_closed_loop",
    "compiled_control_step",
    "model_arrays",
    "run_compiled",
    "supported",
    "unsupported_reason",
]


#: Simulated time per call of the compiled loop [s] (the progress bar moves between calls).
CHUNK_DURATION = 0.25
#: RK4 steps whose reference tables are evaluated at once (bounds their memory).
CHUNK_STEPS = 20000


# ------------------------------------------------------------------------------- loops
@njit(cache=True, error_model="numpy")
def _or_flags(sat, row, saturated):  # pragma: no cover - compiled
    """sat[row] |= saturated: a stage of the interval after sample ``row`` saturated."""
    for j in range(saturated.shape[0]):
        if saturated[j]:
            sat[row, j] = True


class StageReferences(NamedTuple):
    """The reference tables of the continuous loop (a numba namedtuple).

    Attributes:
        qd_sample: q_d rows at the sample times ``(S + 1, 5, n)``.
        kd_sample: σ_d rows there ``(S + 1, 3, n)``.
        qd_stage: q_d rows at the RK4 stage times ``(3 S steps, 5, n)`` (per step: its
            start, middle and end).
        kd_stage: σ_d rows there ``(3 S steps, 3, n)``.
    """

    qd_sample: np.ndarray
    kd_sample: np.ndarray
    qd_stage: np.ndarray
    kd_stage: np.ndarray


class LogArrays(NamedTuple):
    """The logged rows the loops write (a numba namedtuple).

    Attributes:
        xs: States ``(T, 6n)``.
        us: Applied inputs ``(T, 2n)``.
        sk: σ and σ̇ ``(T, 2, n)``.
        sat: Saturation flags ``(T, 2n)`` bool.
    """

    xs: np.ndarray
    us: np.ndarray
    sk: np.ndarray
    sat: np.ndarray


class HoldState(NamedTuple):
    """What the sampled loop carries from one chunk to the next (a numba namedtuple).

    Attributes:
        u_held: The held input ``(2n,)``.
        sat_held: Its saturation flags ``(2n,)`` bool.
        cstate: The controller's internal state ``(CompiledSetup.state_size,)`` (the
            sampled-data integrators; the coupled law's estimator state after them).
    """

    u_held: np.ndarray
    sat_held: np.ndarray
    cstate: np.ndarray


class SensingState(NamedTuple):
    """The sensing of the sampled loop (:mod:`vsc.simulation.sensing`; a numba namedtuple).

    Attributes:
        sense: :meth:`~vsc.simulation.sensing.SensingSettings.array` ``(4,)``.
        noise: The normal draws of each point ``(P, n)``.
        estimate: The estimator state ``(6n + 1,)`` (updated across chunks; its last entry
            the previous control instant's time).
        delay_u: The input delay buffer ``(d + 1, 2n)``.
        delay_sat: Its flags ``(d + 1, 2n)`` bool.
        counter: ``(1,)`` int64: control instants so far.
    """

    sense: np.ndarray
    noise: np.ndarray
    estimate: np.ndarray
    delay_u: np.ndarray
    delay_sat: np.ndarray
    counter: np.ndarray


@njit(cache=True, error_model="numpy")
def _continuous_step(law, models, u_max, refs, base, ti, h, x, cstate, ahead, saturated, u,
                     ks, xt, sat, row, fail, x_out):  # pragma: no cover - compiled
    """One RK4 step from x at ti with the controller in each stage (k1 given in ``ks[0]``).

    The stage states and the combination are :func:`vsc._rk4.nb_rk4_stage` and
    :func:`vsc._rk4.nb_rk4_combine` (the sampled loop's :func:`~vsc.model.nb_rk4_step`
    shares them); the stage references are rows ``base + 1`` (half step) and ``base + 2``
    (full step) of the :class:`StageReferences` ``refs``; a stage's saturation flags are
    or-ed into ``sat[row]``. Returns ``(status, time)``: on OK ``xt`` holds the new
    state, else ``x_out`` the state to report.
    """
    k1, k2, k3, k4 = ks
    qd_next, kd_next = ahead
    stages = (k2, k3, k4)
    for m in range(3):
        if not nb_rk4_stage(x, h, m, k1, k2, k3, xt):
            x_out[:] = x
            return C.NONFINITE_STAGE, ti
        r = base + (2 if m == 2 else 1)
        tm = ti + (h if m == 2 else 0.5 * h)
        rows = C.ReferenceRows(refs.qd_stage[r], refs.kd_stage[r], qd_next, kd_next, tm)
        st = C.nb_closed_loop(law, models, xt, rows, cstate, u_max, saturated, u, stages[m],
                              fail)
        if st != C.OK:
            x_out[:] = xt
            return st, tm
        _or_flags(sat, row, saturated)
    if not nb_rk4_combine(x, h, k1, k2, k3, k4, xt):
        x_out[:] = x
        return C.DIVERGED, ti
    return C.OK, ti


@njit(cache=True, error_model="numpy")
def _run_continuous(law, models, u_max, x0, grid, steps, refs, log_end, bound, row0, log,
                    x_out, fail):  # pragma: no cover
    """RK4 with the controller in every stage over the sample intervals of ``grid``.

    ``law`` is the controller's bundle and ``models`` the
    :class:`~vsc.simulation._nb_control.Models` (:attr:`CompiledSetup.models`); ``u_max``
    the actuator limits ``(2n,)`` (:func:`~vsc.simulation._nb_control.nb_saturate`);
    ``refs`` the :class:`StageReferences`; ``log`` the :class:`LogArrays`, where
    ``sat[row]`` flags a joint whose law output was clipped at the sample or at any RK4
    stage of the interval after it; ``fail`` the
    :class:`~vsc.simulation._nb_control.Failure` arrays.
    Logs samples ``grid[0..S-1]`` (and ``grid[S]`` if ``log_end``) at rows ``row0 + i``.
    Each RK4 step is :func:`_continuous_step`.
    Returns ``(status, time, h)``; ``x_out`` holds the final state, or on failure the
    state to report (last good state for divergence, the stage state for a controller
    error).
    """
    xs, us, sk, sat = log
    n6 = x0.shape[0]
    n = n6 // 6
    x = x0.copy()
    u = np.empty(n6 // 3)
    ks = (np.empty(n6), np.empty(n6), np.empty(n6), np.empty(n6))
    k1 = ks[0]
    xt = np.empty(n6)
    saturated = np.zeros(n6 // 3, dtype=np.bool_)
    # continuous mode: no sampled-data law here (simulate refuses it), so no look-ahead
    ahead = (np.zeros((2, 5, n)), np.zeros((2, 3, n)))
    cstate = np.zeros(n)
    S = grid.shape[0] - 1
    for i in range(S + 1):
        if i == S and not log_end:
            break
        rows = C.ReferenceRows(refs.qd_sample[i], refs.kd_sample[i], ahead[0], ahead[1],
                               grid[i])
        st = C.nb_closed_loop(law, models, x, rows, cstate, u_max, saturated, u, k1, fail)
        if st != C.OK:
            x_out[:] = x
            return st, grid[i], 0.0
        nb_log_row(models.plant.stiffness, x, u, saturated, row0 + i, xs, us, sk, sat)
        if i == S:
            break
        t = grid[i]
        h = (grid[i + 1] - t) / steps
        for j in range(steps):
            ti = t + j * h
            base = (i * steps + j) * 3
            if j > 0:  # k1 of the first step is the sample's evaluation above
                rows = C.ReferenceRows(refs.qd_stage[base], refs.kd_stage[base], ahead[0],
                                       ahead[1], ti)
                st = C.nb_closed_loop(law, models, x, rows, cstate, u_max, saturated, u, k1,
                                      fail)
                if st != C.OK:
                    x_out[:] = x
                    return st, ti, h
                _or_flags(sat, row0 + i, saturated)
            st, t_st = _continuous_step(law, models, u_max, refs, base, ti, h, x, cstate,
                                        ahead, saturated, u, ks, xt, sat, row0 + i, fail,
                                        x_out)
            if st != C.OK:
                return st, t_st, h
            if nb_over_bound(xt, bound, fail.info):
                x_out[:] = x
                return C.BOUND, ti, h
            x[:] = xt
    x_out[:] = x
    return C.OK, grid[S], 0.0


@njit(cache=True, error_model="numpy")
def _run_sampled(law, models, u_max, sensing, x0, hold, grid, refs, last, bound, row0, log,
                 x_out, fail):  # pragma: no cover
    """Zero-order hold over the intervals between the points (the last one only ends one).

    ``grid`` is the :class:`~vsc.simulation.integrators.HoldGrid` (the Python loop's too):
    at a control point the controller is evaluated and held; at a sample point the state and
    the held input are logged (rows ``row0, row0 + 1, ...`` of the :class:`LogArrays`
    ``log``). The controller's output is saturated to ``u_max``
    (:func:`~vsc.simulation._nb_control.nb_saturate`) when it is computed, so the held input
    is the applied one; the :class:`HoldState` ``hold`` (held input, its flags, the
    controller's internal state: the sampled-data law's integrators) is updated in place and
    lives across chunks. ``refs`` is a :class:`~vsc.simulation._nb_control.ReferenceRows` of
    tables, one row per point: q_d ``(P, 5, n)``, σ_d ``(P, 3, n)``, and the same at each
    point + T and + 2T ``(P, 2, 5, n)``, ``(P, 2, 3, n)`` (read by the sampled-data law
    only). The final point is processed (control, log) only if ``last``. The controller sees
    the measured state of :func:`vsc.simulation.sensing.measure` (the :class:`SensingState`
    ``sensing``: its constants, the normal draws of each point, the estimator state) and its
    output goes through :func:`~vsc.simulation.sensing.delay_input`; the counter holds the
    control instants so far (``estimate`` is updated across chunks). Returns ``(status,
    time, h, rows_logged)``.
    """
    plant = models.plant
    model = models.controller
    xs, us, sk, sat = log
    points, is_sample, is_control, counts = grid
    sense, noise, estimate, delay_u, delay_sat, counter = sensing
    u_held, sat_held, cstate = hold
    info = fail.info
    n6 = x0.shape[0]
    x = x0.copy()
    k1 = np.empty(n6)
    k2 = np.empty(n6)
    k3 = np.empty(n6)
    k4 = np.empty(n6)
    xt = np.empty(n6)
    u = np.empty(n6 // 3)
    xm = np.empty(n6)
    P = points.shape[0]
    row = row0
    for i in range(P):
        t = points[i]
        if i == P - 1 and not last:
            break
        if is_control[i]:
            nb_measure(x, sense, noise[i], estimate, t - estimate[n6], counter[0] == 0, xm)
            estimate[n6] = t
            rows = C.ReferenceRows(refs.qd[i], refs.kd[i], refs.qd_next[i], refs.kd_next[i],
                                   t)
            st = C.nb_control(law, model, xm, rows, cstate, u, fail)[0]
            if st == C.OK and not C._all_finite(u):
                st = C.NONFINITE_INPUT
            if st != C.OK:
                x_out[:] = x
                return st, t, 0.0, row - row0
            C.nb_saturate(u, u_max, sat_held)
            nb_delay_input(delay_u, delay_sat, counter[0], u, sat_held)
            counter[0] += 1
            u_held[:] = u
        if is_sample[i]:
            nb_log_row(plant.stiffness, x, u_held, sat_held, row, xs, us, sk, sat)
            row += 1
        if i == P - 1:
            break
        count = counts[i]
        h = (points[i + 1] - t) / count
        for j in range(count):
            ti = t + j * h
            step = nb_rk4_step(plant, x, u_held, h, k1, k2, k3, k4, xt)
            if step == RK4_NONFINITE_STAGE:
                x_out[:] = x
                return C.NONFINITE_STAGE, ti, h, row - row0
            if step == RK4_NONFINITE_STATE:
                x_out[:] = x
                return C.DIVERGED, ti, h, row - row0
            if nb_over_bound(xt, bound, info):
                x_out[:] = x
                return C.BOUND, ti, h, row - row0
            x[:] = xt
    x_out[:] = x
    return C.OK, points[P - 1], 0.0, row - row0


# ------------------------------------------------------------------------------- driver
def _failure(setup: CompiledSetup, plant: Any, status: int, t: float, h: float,
             x: np.ndarray, err_x: np.ndarray, info: np.ndarray, bad: np.ndarray,
             bound: float | None, sampled: bool) -> BaseException:
    """The exception the Python path raises for a status of the compiled loop.

    :func:`vsc.control._status_errors.kernel_error`, with this loop's law evaluation for a
    non-finite input.
    """
    return kernel_error(setup, plant, status, t, h, x, err_x, info, bad, bound, sampled,
                        _evaluate_input)


def _check_range(plant: Any, bounds: tuple, samples: np.ndarray, sk: np.ndarray,
                 xs: np.ndarray, start: int, end: int) -> None:
    """Raise the StiffnessRangeError of the first logged row in [start, end) out of range."""
    if end <= start:
        return
    exc = stiffness_range_error(plant, bounds, samples[start:end], sk[start:end, 0],
                                xs[start:end])
    if exc is not None:
        raise exc


def _evaluate_input(setup: CompiledSetup, t: float, x: np.ndarray) -> np.ndarray:
    qd, kd = setup.references(np.array([t]))
    qd_next, kd_next = setup.references_ahead(np.array([t]))
    u = np.empty(2 * setup.n)
    # a copy of a zero controller state: reporting must not advance the law's integrators
    C.nb_evaluate_law(setup.law, setup.models.controller, x,
                      C.ReferenceRows(qd[0], kd[0], qd_next[0], kd_next[0], float(t)),
                      np.zeros(setup.state_size), u, _scratch(setup.n))
    return u


def _scratch(n: int) -> C.Failure:
    return C.Failure(np.zeros(6 * n), np.zeros(4), np.zeros(2 * n, dtype=np.int64))


def _warm_up_call(setup: CompiledSetup, mode: str) -> tuple[Any, tuple]:
    """The loop of ``mode`` and arguments of a tiny run with the setup's types."""
    n = setup.n
    x = np.zeros(6 * n)
    x[4 * n:5 * n] = 1.0
    grid = np.array([0.0, 1e-6])
    log = LogArrays(np.zeros((2, 6 * n)), np.zeros((2, 2 * n)), np.zeros((2, 2, n)),
                    np.zeros((2, 2 * n), dtype=np.bool_))
    u_max = np.full(2 * n, np.inf)
    if mode == "continuous":
        refs = StageReferences(np.zeros((1, 5, n)), np.ones((1, 3, n)), np.zeros((3, 5, n)),
                               np.ones((3, 3, n)))
        return _run_continuous, (setup.law, setup.models, u_max, x, grid, 1, refs, False,
                                 -1.0, 0, log, np.zeros(6 * n), _scratch(n))
    flags = np.array([True, True])
    sense, noise, estimate, delay_u, delay_sat, counter = sensing_arrays(None, n, 2)
    hold = HoldState(np.zeros(2 * n), np.zeros(2 * n, dtype=np.bool_),
                     np.zeros(setup.state_size))
    ahead = setup.lookahead_steps if setup.lookahead is not None else 2
    refs = C.ReferenceRows(np.zeros((2, 5, n)), np.ones((2, 3, n)),
                           np.zeros((2, ahead, 5, n)), np.ones((2, ahead, 3, n)), grid.copy())
    return _run_sampled, (setup.law, setup.models, u_max,
                          SensingState(sense, noise, estimate, delay_u, delay_sat, counter),
                          x, hold, HoldGrid(grid, flags, flags, np.array([1, 1], np.int64)),
                          refs, False, -1.0, 0, log, np.zeros(6 * n), _scratch(n))


def _signature(args: tuple) -> tuple:
    from numba import typeof

    return tuple(typeof(a) for a in args)


#: What ``progress=True`` prints before numba compiles the kernels of a run (first use).
COMPILING_NOTICE = "vsc: compiling the simulation kernel (first use; cached afterwards) ...\n"


def is_compiled(setup: CompiledSetup, mode: str = "continuous") -> bool:
    """Whether the loop of ``mode`` is compiled (or loaded) for this setup's law and types."""
    loop, args = _warm_up_call(setup, mode)
    return _signature(args) in loop.overloads


def compiled_in_this_process() -> bool:
    """Whether numba compiled a loop in this process (False: none, or loaded from cache)."""
    try:
        return any(sum(d.stats.cache_misses.values()) > 0
                   for d in (_run_continuous, _run_sampled))
    except AttributeError:  # pragma: no cover - a numba without stats
        return bool(_run_continuous.signatures or _run_sampled.signatures)


def _cached(setup: CompiledSetup, mode: str = "continuous") -> bool:
    """Whether numba's cache holds this setup's loop of ``mode`` (warm_up only loads it)."""
    try:
        loop, args = _warm_up_call(setup, mode)
        signature = _signature(args)
        return any(key[0] == signature for key in loop._cache._cache_file._load_index())
    except Exception:  # noqa: BLE001 - numba internals: unknown counts as not cached
        return False


def warm_up(setup: CompiledSetup, stream: Any = None, mode: str = "continuous") -> float:
    """Compile (or load from the cache) the loop of ``mode`` for this setup's law and types.

    Only the run's loop is compiled (continuous or sampled), and in it only the setup's
    law (:func:`~vsc.simulation._nb_control.nb_control` dispatches on the law's type).

    Args:
        setup: A setup (its law and array types select the specialization).
        stream: Where to print "compiling ..." when the cache does not have the loop
            (None: print nothing).
        mode: ``"continuous"`` or ``"sampled"``.

    Returns:
        The time it took in [s] (0 if nothing was to be done);
        :func:`compiled_in_this_process` says whether it compiled or loaded.
    """
    loop, args = _warm_up_call(setup, mode)
    if _signature(args) in loop.overloads:
        return 0.0
    if stream is not None and not _cached(setup, mode):
        stream.write(COMPILING_NOTICE)
        stream.flush()
    start = time.perf_counter()
    loop(*args)
    return time.perf_counter() - start


def warm_up_report(setup: CompiledSetup, x: np.ndarray) -> float:
    """Compile (or load) the kernel that reports a run's non-finite input mid-run.

    When a compiled run stops at a non-finite input, the report evaluates the law once
    from Python (:func:`_evaluate_input`, ``nb_evaluate_law`` for this setup's types):
    code no successful run needs. :func:`vsc.sweep.worker.compile_kernels` calls this so
    that a study's diverging runs load it from the cache instead of every worker
    compiling it at its first diverged run.

    Args:
        setup: A setup (its law and array types select the specialization).
        x: A state ``(6n,)`` to evaluate the law at (the run's initial state).

    Returns:
        The time it took [s].
    """
    start = time.perf_counter()
    _evaluate_input(setup, 0.0, np.ascontiguousarray(x, dtype=float))
    return time.perf_counter() - start


def run_compiled(plant: Any, controller: Any, x0: np.ndarray, t0: float, t_final: float,
                 mode: str, control_period: float, samples: np.ndarray, steps: int,
                 step: float, bound: float | None, bar: Any = None,
                 setup: CompiledSetup | None = None,
                 sample_period: float | None = None,
                 u_max: np.ndarray | None = None,
                 sensing: Any = None) -> dict[str, np.ndarray]:
    """Run the closed loop in numba and return the logged arrays of :class:`Results`.

    Args:
        plant: The plant.
        controller: The controller.
        x0: Initial state ``(6n,)`` (checked by the caller).
        t0: Start time in [s].
        t_final: End time in [s].
        mode: ``"continuous"`` or ``"sampled"``.
        control_period: Hold interval of sampled mode in [s].
        samples: The sample times (``sample_grid``) in [s].
        steps: RK4 steps per sample interval (continuous) or per control period (sampled).
        step: The RK4 step in [s] (sampled mode: the upper bound per hold interval).
        bound: Optional bound on ``max |x|``.
        bar: Optional progress bar (``update(t)`` between chunks).
        setup: A prepared :func:`build_setup` (built here if None).
        sample_period: The nominal sample interval in [s] (sampled mode merges control
            and sample instants closer than 1e-9 of the shorter period); default: the first
            interval of ``samples``.
        u_max: The actuator limits ``(2n,)`` [torque_max; stiffness_input_max] (inf or
            None: unlimited); the applied input is saturated to them.
        sensing: A :class:`vsc.simulation.sensing.SensingSettings` (sampled mode; None:
            the controller sees the true state).

    Returns:
        ``{"q", "dq", "theta", "dtheta", "k", "dk", "s", "ds", "tau", "tau_k", "u_k",
        "q_des", "k_des"}``, each ``(len(samples), n)`` (τ and u_k as applied), and
        ``"tau_saturated"``, ``"u_k_saturated"`` (bool, whether the law's output exceeded
        the limit at that sample; the held input's in sampled mode).

    Raises:
        UnsupportedBackendError: If the combination is not supported.
        SimulationDivergedError: If the state becomes non-finite or exceeds ``bound``.
        SingularDecouplingError: If the law is undefined at a state reached.
        StiffnessRangeError: If a feedforward-based law gets σ_d outside the model's range,
            or a logged state's σ leaves the plant's range (checked after each chunk, on
            the rows logged before any failure).
    """
    setup = build_setup(plant, controller) if setup is None else setup
    n = setup.n
    count = samples.size
    log = LogArrays(np.empty((count, 6 * n)), np.empty((count, 2 * n)),
                    np.empty((count, 2, n)), np.zeros((count, 2 * n), dtype=np.bool_))
    u_max = (np.full(2 * n, np.inf) if u_max is None
             else np.ascontiguousarray(u_max, dtype=float).copy())
    run = _Run(setup, plant, controller.plant, u_max, -1.0 if bound is None else float(bound),
               bound, log, _scratch(n), np.empty(6 * n), plant.stiffness_bounds(), bar)
    x = np.ascontiguousarray(x0, dtype=float).copy()
    if mode == "continuous":
        _continuous_chunks(run, x, samples, steps)
    else:
        grid = hold_grid(t0, t_final, control_period, samples, step, sample_period)
        _sampled_chunks(run, x, samples, grid, control_period, sensing)
    return _outputs(plant, setup, samples, log)


class _Run(NamedTuple):
    """What the chunk loops of :func:`run_compiled` share (Python side).

    Attributes:
        setup: The :class:`CompiledSetup`.
        plant: The simulated plant (its stiffness range is checked on the logged rows).
        law_plant: The controller's model (failures name it).
        u_max: The actuator limits ``(2n,)``.
        b: The bound on ``max |x|`` for the loops (-1: none).
        bound: The bound as given (None: none), for the messages.
        log: The :class:`LogArrays` of the whole run.
        fail: The :class:`~vsc.simulation._nb_control.Failure` arrays.
        x_out: The loops' final (or failure) state ``(6n,)``.
        bounds: The plant's stiffness bounds.
        bar: The progress bar or None.
    """

    setup: CompiledSetup
    plant: Any
    law_plant: Any
    u_max: np.ndarray
    b: float
    bound: float | None
    log: LogArrays
    fail: Any
    x_out: np.ndarray
    bounds: tuple
    bar: Any


def _after_chunk(run: _Run, samples: np.ndarray, start: int, end: int, status: int,
                 t_fail: float, h_fail: float, sampled: bool, t_bar: float) -> np.ndarray:
    """Check the rows [start, end) logged by a chunk, raise its failure, move the bar.

    Returns:
        A copy of the chunk's final state.

    Raises:
        StiffnessRangeError: If a logged row's σ leaves the plant's range.
        VscError: The exception of a failed chunk's status (:func:`_failure`).
    """
    _check_range(run.plant, run.bounds, samples, run.log.sk, run.log.xs, start, end)
    if status != C.OK:
        err_x, info, bad = run.fail
        raise _failure(run.setup, run.law_plant, status, t_fail, h_fail, run.x_out.copy(),
                       err_x, info, bad, run.bound, sampled)
    if run.bar is not None:
        run.bar.update(t_bar)
    return run.x_out.copy()


def _stage_references(setup: CompiledSetup, block: np.ndarray,
                      steps: int) -> tuple[np.ndarray, ...]:
    """q_d, σ_d at the samples ``block`` and at every RK4 stage time between them.

    Returns:
        ``(qd_sample, kd_sample, qd_stage, kd_stage)`` (see :class:`StageReferences`).
    """
    starts = block[:-1]
    h = (block[1:] - starts) / steps
    j = np.arange(steps, dtype=float)
    ti = starts[:, None] + j[None, :] * h[:, None]
    stage_times = np.stack([ti, ti + 0.5 * h[:, None], ti + h[:, None]], axis=2)
    qd_stage, kd_stage = setup.references(stage_times.reshape(-1))
    qd_sample, kd_sample = setup.references(block)
    return qd_sample, kd_sample, qd_stage, kd_stage


def _continuous_chunks(run: _Run, x: np.ndarray, samples: np.ndarray, steps: int) -> None:
    """The continuous loop over the samples, in chunks (reference tables per block)."""
    S = samples.size - 1
    per_chunk = max(1, min(int(round(CHUNK_DURATION / max(samples[1] - samples[0],
                                                            1e-300))),
                           CHUNK_STEPS // steps))  # bounds the stage tables' memory
    per_block = max(per_chunk, CHUNK_STEPS // steps)
    b0 = 0
    while b0 < S:
        b1 = min(S, b0 + per_block)
        qd_sample, kd_sample, qd_stage, kd_stage = _stage_references(
            run.setup, samples[b0:b1 + 1], steps)
        i0 = b0
        while i0 < b1:
            i1 = min(b1, i0 + per_chunk)
            a, z = i0 - b0, i1 - b0
            refs = StageReferences(qd_sample[a:z + 1], kd_sample[a:z + 1],
                                   qd_stage[3 * steps * a:3 * steps * z],
                                   kd_stage[3 * steps * a:3 * steps * z])
            status, t_fail, h_fail = _run_continuous(
                run.setup.law, run.setup.models, run.u_max, x,
                np.ascontiguousarray(samples[i0:i1 + 1]), steps, refs, i1 == S, run.b, i0,
                run.log, run.x_out, run.fail)
            end = i1 + 1 if i1 == S else i1
            if status != C.OK:  # the rows logged before the failure
                end = i0 + int(np.searchsorted(samples[i0:end], t_fail, side="left"))
            x = _after_chunk(run, samples, i0, end, status, t_fail, h_fail, False,
                             float(samples[i1]))
            i0 = i1
        b0 = b1


def _sampled_chunks(run: _Run, x: np.ndarray, samples: np.ndarray, grid: HoldGrid,
                    control_period: float, sensing: Any) -> None:
    """The sampled loop over the points of ``grid``, in chunks of about CHUNK_DURATION."""
    setup = run.setup
    n = setup.n
    points, is_sample, is_control, counts = grid
    # the held input, its flags and the controller's internal state (sampled-data
    # integrators)
    hold = HoldState(np.zeros(2 * n), np.zeros(2 * n, dtype=np.bool_),
                     np.zeros(setup.state_size))
    P = points.size
    sense, _, estimate, delay_u, delay_sat, counter = sensing_arrays(sensing, n, 0)
    rng = None
    if sensing is not None and sensing.stiffness_noise > 0.0:
        rng = np.random.default_rng(sensing.seed)
    per_chunk = max(1, int(round(CHUNK_DURATION / control_period)))
    p0 = 0
    row = 0
    while p0 < P - 1:
        p1 = min(P - 1, p0 + per_chunk)
        sl = slice(p0, p1 + 1)
        pts = np.ascontiguousarray(points[sl])
        qd_c, kd_c = setup.references(pts)
        qd_n, kd_n = setup.references_ahead(pts)
        last = p1 == P - 1
        cnt = np.ascontiguousarray(np.append(counts[p0:p1], 1))
        noise = np.zeros((pts.size, n))
        if rng is not None:  # n normals per control instant, in order (as the Python loop)
            rows = np.flatnonzero(is_control[p0:p1 + 1] if last else is_control[p0:p1])
            noise[rows] = rng.standard_normal((rows.size, n))
        chunk = HoldGrid(pts, np.ascontiguousarray(is_sample[sl]),
                         np.ascontiguousarray(is_control[sl]), cnt)
        state = SensingState(sense, noise, estimate, delay_u, delay_sat, counter)
        status, t_fail, h_fail, logged = _run_sampled(
            setup.law, setup.models, run.u_max, state, x, hold, chunk,
            C.ReferenceRows(qd_c, kd_c, qd_n, kd_n, pts), last, run.b, row, run.log,
            run.x_out, run.fail)
        x = _after_chunk(run, samples, row, row + logged, status, t_fail, h_fail, True,
                         float(pts[-1]))
        row += logged
        p0 = p1


def _outputs(plant: Any, setup: CompiledSetup, samples: np.ndarray,
             log: LogArrays) -> dict[str, np.ndarray]:
    """The logged arrays of :class:`Results` (see :func:`run_compiled`)."""
    xs, us, sk, sat = log
    n = setup.n
    out = {name: np.ascontiguousarray(xs[:, i * n:(i + 1) * n]) for i, name in
           enumerate(("q", "dq", "theta", "dtheta", "s", "ds"))}
    out["k"] = np.ascontiguousarray(sk[:, 0])
    out["dk"] = np.ascontiguousarray(sk[:, 1])
    blank_rigid(out, getattr(plant, "rigid", None))  # as the Python loop's rows
    out["tau"] = np.ascontiguousarray(us[:, :n])
    out["u_k"] = np.ascontiguousarray(us[:, n:])
    out["tau_k"] = np.ascontiguousarray(plant.stiffness.stiffness_command(xs, us))
    out["q_des"], out["k_des"] = setup.desired(samples)
    out["tau_saturated"] = np.ascontiguousarray(sat[:, :n])
    out["u_k_saturated"] = np.ascontiguousarray(sat[:, n:])
    return out


# ------------------------------------------------------------------------- single steps
class CompiledControlStep:
    """One compiled evaluation of a controller's law u = κ(t, x).

    Args:
        plant: The plant.
        controller: A supported controller for it.

    Attributes:
        function: The njit function (:func:`vsc.simulation._nb_control.nb_control_packed`:
            :func:`~vsc.simulation._nb_control.nb_control` of the law bundle on the
            packed model).
        setup: The :class:`CompiledSetup`.

    Raises:
        UnsupportedBackendError: If the pair is not supported.
    """

    def __init__(self, plant: Any, controller: Any):
        self.setup = build_setup(plant, controller)
        self.function = C.nb_control_packed
        self.plant = controller.plant  # the law's model (range errors name its bounds)
        n = self.setup.n
        self._ints, self._floats = C.pack_model(self.setup.models.controller)
        self._stiffness = self.setup.models.controller.stiffness
        # u, err_x and info in one array; bad beside it (C.nb_control_packed)
        self._out = np.zeros(8 * n + 4)
        self._bad = np.zeros(2 * n, dtype=np.int64)
        self._u = self._out[:2 * n]
        self._scratch = (self._out[2 * n:8 * n], self._out[8 * n:], self._bad)
        #: The controller's internal state (the sampled-data law's integrators; advanced
        #: by every evaluation of that law, as in the loop).
        self.state = np.zeros(self.setup.state_size)
        self._no_ahead = (np.zeros((2, 5, n)), np.zeros((2, 3, n)))
        self._entry: Any = None
        self._looks_ahead = self.setup.lookahead is not None
        self._scheduled = hasattr(self.setup.law, "schedule")

    def arguments(self, x: np.ndarray, qd: np.ndarray, kd: np.ndarray,
                  ahead: tuple[np.ndarray, np.ndarray] | None = None,
                  t: float = 0.0) -> tuple:
        """The positional arguments of :attr:`function` for state x and reference rows.

        ``ahead`` = (q_d rows ``(2, 5, n)``, σ_d rows ``(2, 3, n)``) at t + T and t + 2T:
        the sampled-data laws need them (zeros otherwise); ``t`` [s] is the rows' time
        (the gain-scheduled coupled law reads its schedule there).
        """
        qd_next, kd_next = self._no_ahead if ahead is None else ahead
        return (self.setup.law, self._ints, self._floats, self._stiffness, x, qd, kd, qd_next,
                kd_next, self.state, self._out, self._bad, float(t))

    def _call(self, x: Any, qd: Any, kd: Any, ahead: Any, t: float = 0.0) -> int:
        """The status of :attr:`function` on the arguments (u and failures in scratch).

        C-contiguous float arrays of the expected dimensions go straight to the compiled
        entry point of their types (no type dispatch per call).
        """
        x = np.ascontiguousarray(x, dtype=float)
        qd = np.ascontiguousarray(qd, dtype=float)
        kd = np.ascontiguousarray(kd, dtype=float)
        if ahead is not None:
            ahead = tuple(np.ascontiguousarray(a, dtype=float) for a in ahead)
        args = self.arguments(x, qd, kd, ahead, t)
        if x.ndim != 1 or qd.ndim != 2 or kd.ndim != 2 or (
                ahead is not None and (ahead[0].ndim, ahead[1].ndim) != (3, 3)):
            return self.function(*args)  # numba's dispatcher says what is wrong
        if self._entry is None:
            status = self.function(*args)
            try:  # the machine code of exactly these types (numba's Dispatcher.overloads)
                from numba import typeof

                self._entry = self.function.overloads[
                    tuple(typeof(a) for a in args)].entry_point
            except Exception:  # noqa: BLE001 - numba internals: keep the dispatcher
                self._entry = self.function
            return status
        return self._entry(*args)

    def evaluate(self, x: np.ndarray, qd: np.ndarray, kd: np.ndarray,
                 t: float | None = None,
                 ahead: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """U ``(2n,)`` at state x ``(6n,)`` for q_d rows ``(5, n)`` and σ_d rows ``(3, n)``.

        ``ahead``: see :meth:`arguments` (required by the sampled-data laws); ``t`` [s]
        the rows' time (required by the gain-scheduled coupled law, else for messages).

        Raises:
            SingularDecouplingError: If the law is undefined at x.
            StiffnessRangeError: If σ_d is outside the model's range (feedforward laws).
            ParameterError: If a sampled-data law is evaluated without ``ahead``, the
                gain-scheduled law without ``t`` or at a t outside its schedule.
        """
        if ahead is None and self._looks_ahead:
            raise ParameterError("ahead", None, "the references at t + T and t + 2T (the "
                                 "sampled-data law looks ahead): pass ahead=(qd, kd)")
        if t is None and self._scheduled:
            raise ParameterError("t", None, "the rows' time [s] (the law's gains are "
                                 "scheduled in time): pass t=...")
        status = self._call(x, qd, kd, ahead, 0.0 if t is None else float(t))
        if status != C.OK:
            err_x, info, bad = self._scratch
            raise _failure(self.setup, self.plant, status, math.nan if t is None else t, 0.0,
                           np.asarray(x, dtype=float), err_x, info, bad, None, False)
        return self._u.copy()

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        """U ``(2n,)`` at time t [s] and state x (references evaluated in Python)."""
        qd, kd = self.setup.references(np.array([float(t)]))
        qd_next, kd_next = self.setup.references_ahead(np.array([float(t)]))
        return self.evaluate(x, qd[0], kd[0], float(t), (qd_next[0], kd_next[0]))


def compiled_control_step(plant: Any, controller: Any) -> CompiledControlStep:
    """The compiled law of ``controller`` as a callable (see :class:`CompiledControlStep`).

    Raises:
        UnsupportedBackendError: If the pair is not supported.
    """
    return CompiledControlStep(plant, controller)


def compiled_closed_loop(plant: Any, controller: Any) -> Any:
    """The compiled closed-loop vector field ``F(t, x) = plant.derivative(t, x, κ(t, x))``.

    Args:
        plant: The plant.
        controller: A supported controller for it.

    Returns:
        A callable ``(t, x) -> dx`` ``(6n,)`` (references evaluated in Python at t).

    Raises:
        UnsupportedBackendError: If the pair is not supported.
    """
    setup = build_setup(plant, controller)
    n = setup.n
    no_ahead = (np.zeros((2, 5, n)), np.zeros((2, 3, n)))
    u_max = np.full(2 * n, np.inf)  # the field of the unlimited plant
    saturated = np.zeros(2 * n, dtype=np.bool_)

    def field(t: float, x: np.ndarray) -> np.ndarray:
        qd, kd = setup.references(np.array([float(t)]))
        x = np.ascontiguousarray(x, dtype=float)
        u = np.empty(2 * n)
        dx = np.empty(6 * n)
        fail = _scratch(n)
        status = C.nb_closed_loop(setup.law, setup.models, x,
                                  C.ReferenceRows(qd[0], kd[0], *no_ahead, float(t)),
                                  np.zeros(n),
                                  u_max, saturated, u, dx, fail)
        if status != C.OK:
            raise _failure(setup, controller.plant, status, float(t), 0.0, x, *fail, None,
                           False)
        return dx

    return field
