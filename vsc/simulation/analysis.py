"""Closed-loop eigenvalues of a digital controller on its plant (the one-sample map).

A sampled-data loop is a discrete map: the state x_j at the sample t_j (and the
controller's internal state w_j, e.g. the integrators of the position error) gives the
held input u_j = κ(t_j, x_j, w_j), and the plant integrated over [t_j, t_j + T) under that
input gives x_{j+1}. :func:`closed_loop_poles` linearizes this map of the TRUE nonlinear
plant and the controller by central differences, with the integrator a run uses (RK4 at
its substeps), at a set-point or along the reference at a time t, and returns its
eigenvalues z (|z| < 1: stable) beside the controller's designed ones
(``controller.designed_poles(t)``, when it has that method).

The map is the one the simulation runs (:mod:`vsc.simulation.simulate`, sampled mode,
full state measured, no delay, no saturation). Its eigenvalues at a set-point decide the
local stability there; along a moving reference they are the frozen-time eigenvalues
of the time-varying map (an indicator, not a proof).

A joint without a stiffness input (constant, series-elastic: a mixed arm's elastic
joints) keeps its slot at s = k with ṡ = 0 (β = γ = 0): its two rows of the map are
s⁺ = s + T ṡ, ṡ⁺ = ṡ whatever the rest of the state, so the map is block-triangular and
they only add z = 1 twice, which is no mode of the arm (k is a parameter there, not a
state). A rigid joint's θ, θ̇, s, ṡ slots are frozen at 0 (no spring: its rows are the
identity, and the plant and the laws refuse other values there), so they are not
perturbed: their columns of the Jacobian are the identity's. The eigenvalues are those of
the map without all these rows and columns (:attr:`PoleReport.fixed_states`; the
Jacobian keeps them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vsc.exceptions import ParameterError

__all__ = ["PoleReport", "closed_loop_poles", "fixed_states", "rigid_slots", "one_sample_map",
           "internal_state", "set_internal_state"]

#: Relative step of the central differences (per state component, at least this absolute).
DIFFERENCE_STEP = 1e-6


def internal_state(controller: Any) -> np.ndarray:
    """A copy of a controller's internal state (``controller.internal_state``), or ``(0,)``."""
    value = getattr(controller, "internal_state", None)
    if value is None:
        return np.zeros(0)
    return np.array(value, dtype=float).ravel()


def set_internal_state(controller: Any, value: np.ndarray) -> None:
    """Set a controller's internal state (no-op for a controller without one)."""
    if getattr(controller, "internal_state", None) is None:
        return
    controller.internal_state = np.asarray(value, dtype=float)


def one_sample_map(plant: Any, controller: Any, t: float, x: np.ndarray, w: np.ndarray,
                   control_period: float, substeps: int, delay: int = 0
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(x_{j+1}, w_{j+1}) from (x_j, w_j) at the sample t_j = t: one hold interval.

    Args:
        plant: The simulated (true) plant.
        controller: The controller (its internal state is set to ``w`` and left advanced).
        t: The sample time t_j [s].
        x: The plant state at t_j ``(6n,)``.
        w: The controller's internal state at t_j, then (with ``delay``) the actuator's
            delay line: the d inputs computed before, oldest first ``(d·2n,)``.
        control_period: The hold interval T [s].
        substeps: RK4 steps over the interval.
        delay: d, whole periods between a measurement and the input it gives (the
            plant is driven by the oldest input of the line, the new one enters it).

    Returns:
        The state at t_j + T and the internal state (controller's, then the line's)
        after the sample.
    """
    from vsc._rk4 import rk4_advance

    w = np.asarray(w, dtype=float)
    m = 2 * np.asarray(x).size // 6
    own, line = w[:w.size - delay * m], w[w.size - delay * m:].reshape(delay, m)
    set_internal_state(controller, own)
    u = np.array(controller(float(t), np.array(x, dtype=float)), dtype=float)
    w_next = internal_state(controller)
    if delay:
        applied = line[0].copy()
        line = np.vstack([line[1:], u])
        w_next = np.concatenate([w_next, line.ravel()])
    else:
        applied = u
    x_next = rk4_advance(lambda s, y: plant.derivative(s, y, applied), float(t),
                         np.array(x, dtype=float), control_period / substeps, substeps)
    return x_next, w_next


@dataclass(frozen=True)
class PoleReport:
    """The discrete closed-loop eigenvalues at one sample, and the designed ones.

    Attributes:
        time: The sample time t [s] of the linearization.
        control_period: The hold interval T [s].
        eigenvalues: Eigenvalues z of the linearized one-sample map of the true plant and
            the controller (with its internal state), largest |z| first.
        designed: The controller's designed discrete poles (None if it states none).
        designed_stiffness: Of those, the stiffness loop's (empty if none).
        stiffness: The eigenvalues matched one to one to ``designed_stiffness`` (nearest
            first); ``others`` are the rest.
        others: The eigenvalues outside the stiffness loop.
        jacobian: The linearized map ``(m, m)`` over (x, w).
        fixed_states: The indices in (x, w) of the s and ṡ of the joints without a
            stiffness input and of a rigid joint's θ, θ̇, left out of ``eigenvalues``
            (see the module doc).
    """

    time: float
    control_period: float
    eigenvalues: np.ndarray
    designed: np.ndarray | None
    designed_stiffness: np.ndarray
    stiffness: np.ndarray
    others: np.ndarray
    jacobian: np.ndarray
    fixed_states: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def __post_init__(self) -> None:
        if not (math.isfinite(self.control_period) and self.control_period > 0.0):
            raise ParameterError("control_period", self.control_period, "a period > 0 [s]")

    def rates(self, z: np.ndarray) -> np.ndarray:
        """Continuous equivalents λ = ln(z)/T [1/s] of discrete eigenvalues z."""
        z = np.asarray(z, dtype=complex)
        with np.errstate(divide="ignore"):
            return np.log(z) / self.control_period

    @property
    def slowest_rate(self) -> float:
        """Max Re λ [1/s] over the eigenvalues outside the stiffness loop."""
        if self.others.size == 0:
            return -math.inf
        return float(np.max(np.log(np.abs(self.others))) / self.control_period)

    @property
    def spectral_radius(self) -> float:
        """Max |z| over all eigenvalues (< 1: locally stable)."""
        return float(np.max(np.abs(self.eigenvalues))) if self.eigenvalues.size else 0.0

    def stiffness_mismatch(self) -> float:
        """Max |z − z_designed| / |z_designed| over the stiffness loop's eigenvalues."""
        if self.designed_stiffness.size == 0:
            return 0.0
        return float(np.max(np.abs(self.stiffness - self.designed_stiffness)
                            / np.abs(self.designed_stiffness)))


def _match(values: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Greedy nearest matching of ``targets`` into ``values``: (matched, the rest)."""
    free = list(range(values.size))
    matched = np.empty(targets.size, dtype=complex)
    for k, target in enumerate(targets):
        best = min(free, key=lambda i: abs(values[i] - target))
        matched[k] = values[best]
        free.remove(best)
    return matched, values[free]


def fixed_states(plant: Any) -> np.ndarray:
    """Indices in x ``(6n,)`` of the slots that are parameters, not modes of the arm.

    s and ṡ of the joints without a stiffness input (s = k, ṡ = 0 of a constant joint),
    and θ, θ̇ of the rigid joints (:func:`rigid_slots`; the module doc); ascending, empty
    when every joint's u_k acts.
    """
    n = int(plant.n)
    inputs = getattr(plant.stiffness, "stiffness_inputs", None)
    joints = (np.zeros(0, dtype=np.int64) if not callable(inputs)
              else np.flatnonzero(~np.asarray(inputs(n), dtype=bool)))
    slots = np.concatenate([4 * n + joints, 5 * n + joints, rigid_slots(plant)])
    return np.unique(slots.astype(np.int64))


def rigid_slots(plant: Any) -> np.ndarray:
    """Indices in x ``(6n,)`` of the rigid joints' θ, θ̇, s, ṡ (frozen at 0), ascending."""
    n = int(plant.n)
    rigid = np.flatnonzero(np.asarray(getattr(plant, "rigid", np.zeros(n, dtype=bool)),
                                      dtype=bool))
    return np.sort(np.concatenate([k * n + rigid for k in (2, 3, 4, 5)])).astype(np.int64)


def closed_loop_poles(plant: Any, controller: Any, *, t: float | None = None,
                      x: np.ndarray | None = None, control_period: float,
                      substeps: int | None = None, w: np.ndarray | None = None,
                      step: float = DIFFERENCE_STEP, sensing: Any = None) -> PoleReport:
    """Eigenvalues of the linearized one-sample map of (true plant + controller) at t.

    Args:
        plant: The simulated plant (a :class:`vsc.model.VariableStiffnessArm`; it may
            differ from ``controller.plant``, the controller's model).
        controller: A controller called once per sample (``controller(t, x) -> u``), with
            optional ``internal_state`` (get/set) and ``designed_poles(t)``.
        t: The sample time [s] (default 0): the controller's references are read there
            (a set-point if they are constant).
        x: The state to linearize at ``(6n,)`` (default: the plant's nominal state
            x_d(t) of the controller's references, :func:`vsc.control.initial_state`).
        control_period: The hold interval T [s].
        substeps: RK4 steps per interval (default: the run's,
            :func:`vsc.simulation.simulate.default_time_step`).
        w: The controller's internal state at t (default: its
            ``equilibrium_internal_state(t, x)`` if it has one, else zeros).
        step: Relative central-difference step (of max(|x_i|, 1)).
        sensing: The run's ``[sensing]`` (a :class:`vsc.simulation.sensing.SensingSettings`
            or a dict): ``velocity`` ``"true"`` or ``"none"`` (the controller then reads
            only the positions; quantisation and noise are not linearized and must be
            off) and ``delay`` d. The controller is prepared for it (``prepare_run``)
            and the map's state holds the d inputs of the actuator's delay line too.

    Returns:
        The :class:`PoleReport`.

    Raises:
        ParameterError: For a non-positive period, substeps < 1, a step outside
            (0, 1e-2), or sensing with encoders, noise or ``"difference"`` velocities.
    """
    from vsc.control.feedforward import initial_state
    from vsc.simulation.sensing import sensing_settings
    from vsc.simulation.simulate import default_time_step, prepare_controller

    period = float(control_period)
    if not (math.isfinite(period) and period > 0.0):
        raise ParameterError("control_period", control_period, "a finite period > 0 [s]")
    if not (0.0 < float(step) < 1e-2):
        raise ParameterError("step", step, "a relative step in (0, 1e-2)")
    t = 0.0 if t is None else float(t)
    if x is None:
        x = initial_state(plant, controller.q_ref, controller.k_ref, t)
    x = np.array(x, dtype=float)
    if substeps is None:
        substeps = default_time_step(plant, x, period)[1]
    if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
        raise ParameterError("substeps", substeps, "an integer >= 1")
    sensing = sensing_settings(sensing)
    delay = 0
    if sensing is not None:
        if (sensing.encoder_counts is not None or sensing.stiffness_noise != 0.0
                or sensing.velocity == "difference"):
            raise ParameterError("sensing", sensing.describe(), (
                "no encoders (encoder_counts = none), no stiffness noise and velocity "
                "'true' or 'none': a linearization cannot hold quantisation, noise or "
                "the difference filter's state"))
        prepare_controller(controller, "sampled", period, t, sensing)
        delay = sensing.delay
    saved = internal_state(controller)
    if w is None:
        rest = getattr(controller, "equilibrium_internal_state", None)
        w = np.asarray(rest(t, x), dtype=float) if callable(rest) else np.zeros_like(saved)
        if delay:
            u_rest = np.array(controller(t, x), dtype=float)
            set_internal_state(controller, w)
            w = np.concatenate([w, np.tile(u_rest, delay)])
    w = np.array(w, dtype=float).ravel()
    nx, nw = x.size, w.size
    base = np.concatenate([x, w])
    J = np.empty((nx + nw, nx + nw))
    frozen = set(rigid_slots(plant).tolist())
    try:
        for i in range(nx + nw):
            if i in frozen:  # a rigid joint's slot: x⁺_i = x_i = 0, nothing else reads it
                J[:, i] = 0.0
                J[i, i] = 1.0
                continue
            h = step * max(abs(base[i]), 1.0)
            cols = []
            for sign in (1.0, -1.0):
                z = base.copy()
                z[i] += sign * h
                xn, wn = one_sample_map(plant, controller, t, z[:nx], z[nx:], period,
                                        int(substeps), delay)
                cols.append(np.concatenate([xn, wn]))
            J[:, i] = (cols[0] - cols[1]) / (2.0 * h)
    finally:
        set_internal_state(controller, saved)
    fixed = fixed_states(plant)
    keep = np.setdiff1d(np.arange(nx + nw), fixed)
    eig = np.linalg.eigvals(J[np.ix_(keep, keep)])
    eig = eig[np.argsort(-np.abs(eig), kind="stable")]
    designed = designed_stiffness = None
    poles = getattr(controller, "designed_poles", None)
    if callable(poles):
        designed, designed_stiffness = poles(t)
        designed = np.asarray(designed, dtype=complex)
    designed_stiffness = (np.zeros(0, complex) if designed_stiffness is None
                          else np.asarray(designed_stiffness, dtype=complex))
    stiff, others = _match(eig, designed_stiffness)
    return PoleReport(t, period, eig, designed, designed_stiffness, stiff, others, J, fixed)


