"""Batch least squares of a run's link-mass factors, link damping, motor inertia and damping.

The run's two equations, integrated over windows [a, b] of the samples (no accelerations):

    link j:   Σ_i λ_i (ΔP_ji − ∫ F_ji dt) + D_l,j Δq_j = −∫ φ_j dt − b_a,j Δq̇_j
    motor j:  c B_j Δθ̇_j + c D_m,j Δθ_j = ∫ τ_j dt + ∫ φ_j dt

with P_ji, F_ji link i's columns of the momentum form at its nominal inertial parameters
(:func:`vsc.dynamics.regressor.link_factor_columns`: the momentum M q̇ and
∂T/∂q − g), φ the spring torque of the device model at the measured q, θ, s, b_a
Pinocchio's armature (known) and c the stiffness model's inertia factor. λ_i scales link
i's mass and whole inertia together (a ``[plant] link_mass`` factor). Every unknown
enters linearly; the few that enter the quadrature of ∫ φ (θ̈ and θ⃛ at the ends of each
interval, from the motor equation) are updated by a fixed-point iteration that
contracts by about (ω h)²/100 per pass (ω the motor–spring mode).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vsc.dynamics.regressor import link_factor_columns, point_mass_parameters
from vsc.exceptions import ExcitationWarning, IdentificationError, ParameterError
from vsc.identification.quadrature import cumulative, hermite_increments
from vsc.identification.signals import SMOOTHING_HALF_WIDTH, Signals, run_signals
from vsc.identification.spring import spring_torque_derivatives

__all__ = ["DEFAULT_GROUPS", "PARAMETER_GROUPS", "Identification", "ParameterEstimate",
           "identify", "nominal_plant_of"]

#: The parameters :func:`identify` can estimate: one per joint (link) each, but
#: ``payload``, the mass [kg] of a point load on the last link at a given position.
PARAMETER_GROUPS: tuple[str, ...] = ("link_mass", "link_damping", "motor_inertia",
                                     "motor_damping", "payload")

#: What :func:`identify` estimates by default (a payload at the last link's centre of
#: mass is nearly the same column as that link's mass factor: ask for one of them).
DEFAULT_GROUPS: tuple[str, ...] = PARAMETER_GROUPS[:4]

_UNITS = {"link_mass": "x nominal", "link_damping": "N m s/rad",
          "motor_inertia": "kg m^2", "motor_damping": "N m s/rad", "payload": "kg"}

#: Window length of the integrated equations [s].
DEFAULT_WINDOW: float = 0.05

#: A parameter whose nominal effect on its equations is below this fraction of the
#: measured torque impulses is not excited (it is left at its nominal value).
EXCITATION_THRESHOLD: float = 1e-7

#: Relative standard error above which a parameter is reported as poorly excited.
POOR_EXCITATION: float = 0.1

#: Passes of the fixed-point iteration on the motor parameters (state signals).
ITERATIONS: int = 8


@dataclass(frozen=True)
class ParameterEstimate:
    """One identified parameter.

    Attributes:
        group: One of :data:`PARAMETER_GROUPS`.
        joint: The joint's (link's) index in q order.
        name: ``"group[joint name]"``.
        value: The estimate (a factor for ``link_mass``; NaN if not excited).
        std_error: Its standard error (NaN if not excited).
        nominal: The nominal model's value (1 for ``link_mass``).
        unit: The unit of ``value``.
        excited: Whether the motion determines it.
    """

    group: str
    joint: int
    name: str
    value: float
    std_error: float
    nominal: float
    unit: str
    excited: bool

    @property
    def factor(self) -> float:
        """``value / nominal``: the ``[plant]`` factor (1 when not excited)."""
        if not self.excited or not math.isfinite(self.value) or self.nominal == 0.0:
            return 1.0
        return self.value / self.nominal


@dataclass(eq=False)
class Identification:
    """What :func:`identify` found.

    Attributes:
        parameters: The estimates, group by group, joint by joint.
        condition_number: Of the weighted regressor with unit-norm columns.
        signals: ``"state"`` or ``"encoders"``.
        quantum: The encoder quantum [rad] (0 for state signals).
        samples: Samples used; ``windows`` the windows of ``window`` [s] each.
        window: Window length [s].
        hermite_degree: Degree of the Hermite rule of the integrals.
        residual_rms: RMS residual of each equation block (``"link j"``, ``"motor j"``) in
            [N m s].
        source: The results file, if read from one.
        joint_names: The joints in q order.
        nominal_params: The nominal VSA parameters (a dict of ``.vsa.toml`` keys).
        payload_position: Where the payload was placed [m], in the last joint's frame
            (None when it was not estimated).
    """

    parameters: list[ParameterEstimate]
    condition_number: float
    signals: str
    quantum: float
    samples: int
    windows: int
    window: float
    hermite_degree: int
    residual_rms: dict[str, float]
    joint_names: tuple[str, ...]
    nominal_params: dict[str, Any] = field(default_factory=dict)
    source: str | None = None
    payload_position: list[float] | None = None

    def __getitem__(self, name: str) -> ParameterEstimate:
        for p in self.parameters:
            if p.name == name:
                return p
        raise KeyError(f"{name!r}: the parameters are {[p.name for p in self.parameters]}")

    def group(self, group: str) -> list[ParameterEstimate]:
        """The estimates of one group, joint by joint."""
        return [p for p in self.parameters if p.group == group]

    def factors(self) -> dict[str, list[float]]:
        """``{group: [factor per joint]}`` of the estimated groups (1 where not excited)."""
        out: dict[str, list[float]] = {}
        for group in DEFAULT_GROUPS:
            items = self.group(group)
            if items:
                out[group] = [p.factor for p in items]
        return out

    def table(self) -> str:
        """The estimates as a text table, with the condition number."""
        where = f" from {self.source}" if self.source else ""
        quantum = (f", encoders of {2 * math.pi / self.quantum:.0f} counts/rev"
                   if self.quantum else "")
        lines = [f"identified{where}: {self.signals} signals{quantum}, {self.samples} samples,"
                 f" {self.windows} windows of {self.window:g} s, Hermite rule of degree "
                 f"{self.hermite_degree}",
                 f"{'parameter':<28}{'estimate':>16}{'std. error':>12}{'nominal':>13}"
                 f"{'factor':>13}  unit"]
        for p in self.parameters:
            if p.excited and p.group == "payload":
                where = ", ".join(f"{v:g}" for v in self.payload_position or ())
                lines.append(f"{p.name:<28}{p.value:>16.9g}{p.std_error:>12.2g}"
                             f"{p.nominal:>13.6g}{'-':>13}  {p.unit} at ({where}) m")
            elif p.excited:
                lines.append(f"{p.name:<28}{p.value:>16.9g}{p.std_error:>12.2g}"
                             f"{p.nominal:>13.6g}{p.factor:>13.9g}  {p.unit}")
            else:
                lines.append(f"{p.name:<28}{'not excited':>16}{'':>12}{p.nominal:>13.6g}"
                             f"{'(1)':>13}  {p.unit}")
        lines.append(f"condition number of the regressor (unit columns): "
                     f"{self.condition_number:.3g}")
        return "\n".join(lines)

    def plant_toml(self) -> str:
        """A ``[plant]`` table of the factors, as TOML text a scenario can use."""
        from vsc._io import MARK
        from vsc._version import __version__

        lines = [f"# {MARK} written by vsc identify (vsc {__version__})"
                 + (f" from {self.source}" if self.source else ""),
                 "# Factors of the run's nominal model (its controller's model) that the run's",
                 "# motion identified: use it as a scenario's [plant] table. A factor the",
                 "# motion did not excite is 1 (the nominal value).", "[plant]"]
        for group, values in self.factors().items():
            lines.append(f"{group} = [{', '.join(repr(float(v)) for v in values)}]")
            poor = [p.name for p in self.group(group) if not p.excited]
            if poor:
                lines[-1] += f"  # not excited: {', '.join(poor)}"
        for p in self.group("payload"):
            if p.excited and self.payload_position is not None:
                note = "" if p.value >= 0.0 else f"  # the estimate was {p.value!r} kg"
                lines.append(f"payload = {max(p.value, 0.0)!r}{note}")
                lines.append("payload_position = ["
                             + ", ".join(repr(float(v)) for v in self.payload_position) + "]")
        return "\n".join(lines) + "\n"

    def vsa_toml(self) -> str:
        """A ``.vsa.toml`` file with the identified motor and link constants."""
        from vsc._io import MARK
        from vsc._version import __version__

        nominal = dict(self.nominal_params)
        values = {key: list(np.broadcast_to(np.asarray(nominal[key], dtype=float),
                                            (len(self.joint_names),)))
                  for key in ("motor_inertia", "motor_damping", "link_damping")}
        for group in ("motor_inertia", "motor_damping", "link_damping"):
            for p in self.group(group):
                if p.excited:
                    values[group][p.joint] = p.value
        lines = [f"# {MARK} written by vsc identify (vsc {__version__})"
                 + (f" from {self.source}" if self.source else ""),
                 "# The run's nominal VSA parameters with the identified motor inertia, motor",
                 "# damping and link damping (those the motion did not excite are nominal).",
                 "source = " + _toml_string("identified by vsc identify"
                                            + (f" from {self.source}" if self.source else ""))]
        for key in ("motor_inertia", "motor_damping", "link_damping"):
            lines.append(f"{key} = [{', '.join(repr(float(v)) for v in values[key])}]")
        for key in ("stiffness_min", "stiffness_max", "stiffness_nominal", "torque_max",
                    "stiffness_input_max"):
            value = nominal.get(key)
            if value is None:
                continue
            arr = np.atleast_1d(np.asarray(value, dtype=float))
            if np.all(np.isfinite(arr)):
                lines.append(f"{key} = [{', '.join(repr(float(v)) for v in arr)}]")
        return "\n".join(lines) + "\n"

    def write_plant_table(self, path: str | Path, *, overwrite: bool = False) -> Path:
        """Write :meth:`plant_toml` to ``path`` atomically.

        Raises:
            OutputExistsError: If ``path`` exists and ``overwrite`` is false.
            OutputLocationError: If its folder does not exist or cannot be written.
        """
        from vsc._io import write_atomic

        return write_atomic(path, self.plant_toml().encode("utf-8"), overwrite=overwrite)

    def write_vsa_file(self, path: str | Path, *, overwrite: bool = False) -> Path:
        """Write :meth:`vsa_toml` to ``path`` atomically (same errors as above)."""
        from vsc._io import write_atomic

        return write_atomic(path, self.vsa_toml().encode("utf-8"), overwrite=overwrite)


def _toml_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def nominal_plant_of(results: Any, where: str = "<results>") -> Any:
    """The nominal (controller's) plant of a run made by a scenario.

    Raises:
        IdentificationError: If the run has no scenario in its metadata.
    """
    from vsc.exceptions import VscError
    from vsc.scenario import Scenario

    meta = results.meta if isinstance(results.meta, dict) else {}
    scenario = meta.get("scenario")
    if not isinstance(scenario, dict) or not isinstance(scenario.get("data"), dict):
        raise IdentificationError(where, "its metadata has no scenario (a run of `vsc "
                                  "simulate` or run_scenario has one): pass the nominal "
                                  "plant from Python, vsc.identify(results, plant=...)")
    try:
        return Scenario.from_dict(scenario["data"], path=scenario.get("path")).build_plant()
    except VscError as exc:
        raise IdentificationError(where, f"its scenario cannot be rebuilt: {exc}") from exc


def _selected(parameters: Any) -> tuple[str, ...]:
    if parameters is None:
        return DEFAULT_GROUPS
    if isinstance(parameters, str):
        parameters = [p.strip() for p in parameters.split(",") if p.strip()]
    chosen = tuple(parameters)
    bad = [p for p in chosen if p not in PARAMETER_GROUPS]
    if bad or not chosen:
        raise ParameterError("parameters", list(chosen),
                             f"a non-empty subset of {list(PARAMETER_GROUPS)}")
    return tuple(g for g in PARAMETER_GROUPS if g in chosen)


def _input_integral(sig: Signals, values: np.ndarray, order: int) -> np.ndarray:
    """∫ of τ or u_k from the first sample: exact for a held input, else Hermite."""
    if sig.held:
        return cumulative(sig.h * values[:-1])
    d = sig.derivatives(values, order - 1)
    return cumulative(hermite_increments(sig.h, [x[:-1] for x in d], [x[1:] for x in d]))


def _stiffness_accelerations(stiffness: Any, sig: Signals) -> tuple[np.ndarray, np.ndarray]:
    """s̈ at the start and at the end of each interval (one-sided for a held u_k)."""
    count, n = sig.q.shape
    beta = np.empty((count, n))
    gamma = np.empty((count, n))
    for k in range(count):
        beta[k], gamma[k] = stiffness.dynamics(sig.q[k], sig.theta[k], sig.s[k], sig.ds[k])
    u = sig.u_k
    start = beta[:-1] + gamma[:-1] * u[:-1]
    end = beta[1:] + gamma[1:] * (u[:-1] if sig.held else u[1:])
    return start, end


def identify(results: Any, parameters: Any = None, plant: Any = None, signals: str = "auto",
             encoder_counts: int | None = None, window: float = DEFAULT_WINDOW,
             half_width: int = SMOOTHING_HALF_WIDTH,
             source: str | None = None, payload_position: Any = None,
             hermite_order: int | None = None) -> Identification:
    """Identify a run's link-mass factors, link damping, motor inertia and motor damping.

    Batch least squares of the integrated link and motor equations (module docstring)
    over windows of ``window`` seconds, weighted by the residual of each equation, with
    standard errors from the weighted residuals. On ``"state"`` signals every interval's
    integral uses the degree-7 Hermite rule (exact one-sided derivatives of φ from the
    state and the motor equation; q̈, q⃛ and those of the link columns by central
    differences); on ``"encoders"`` signals the degree-3 rule on smoothed positions. A
    held input (sampled mode) is integrated exactly; a continuous one from its samples
    (derivatives by differences), so a continuous-mode run needs a sample period that
    resolves its input (docs/adaptive.md).

    Args:
        results: A :class:`vsc.simulation.Results` or the path of a results file.
        parameters: The groups to estimate (a subset of :data:`PARAMETER_GROUPS`, or a
            comma-separated string; default :data:`DEFAULT_GROUPS`); the others are held
            at their nominal values (no payload).
        plant: The nominal plant (default: rebuilt from the run's scenario).
        signals: ``"auto"``, ``"state"`` or ``"encoders"`` (see
            :func:`vsc.identification.signals.run_signals`).
        encoder_counts: Quantise with this many counts per revolution (default: the
            run's ``[sensing] encoder_counts``).
        window: Window length [s], at least two samples.
        half_width: Half-width of the encoders' smoothing filter [samples].
        source: The name of the run's file, for messages and the written files (default:
            the path, when ``results`` is one).
        payload_position: Where the ``payload`` point mass sits [m], in the last joint's
            frame (default: the last link's centre of mass, as in ``[plant]``).
        hermite_order: m of the Hermite rule (degree 2m − 1), 1 to 4 (default: 4 on state
            signals, 2 on encoder signals; a lower one shows what the rule buys).

    Returns:
        The :class:`Identification`.

    Raises:
        IdentificationError: If the run cannot be identified (no scenario and no
            ``plant``, too short, uneven samples, an input not known between samples).
        ResultsFormatError: If ``results`` is a path to a file that is not a results file.
        ParameterError: If ``parameters``, ``signals`` or ``window`` is invalid.

    Warns:
        ExcitationWarning: For the parameters the motion does not excite (left nominal)
            or determines poorly (relative standard error above 10 %).
    """
    from vsc.simulation import Results

    if isinstance(results, (str, Path)):
        source = str(results) if source is None else source
        results = Results.load(results)
    where = source or "<results>"
    groups = _selected(parameters)
    if plant is None:
        plant = nominal_plant_of(results, where)
    if int(plant.n) != results.n:
        raise IdentificationError(where, f"the run has {results.n} joints and the plant "
                                  f"{plant.n}")
    sig = run_signals(results, signals, encoder_counts, half_width, where)
    if isinstance(window, bool) or not (isinstance(window, (int, float)) and window > 0):
        raise ParameterError("window", window, "a duration > 0 [s]")
    order = 4 if sig.source == "state" else 2
    if hermite_order is not None:
        if isinstance(hermite_order, bool) or hermite_order not in (1, 2, 3, 4):
            raise ParameterError("hermite_order", hermite_order, "1, 2, 3 or 4")
        order = int(hermite_order)
    problem = _Problem.build(plant, sig, groups, window, order, payload_position, where)

    cB, cDm = problem.nominal["motor_inertia"].copy(), problem.nominal["motor_damping"].copy()
    passes = ITERATIONS if order > 2 and ("motor_inertia" in groups
                                          or "motor_damping" in groups) else 1
    for _ in range(passes):
        blocks, rhs, names, scales = problem.equations(problem.spring_integral(cB, cDm),
                                                       cB, cDm)
        solution = _weighted_least_squares(blocks, rhs, scales, problem.columns,
                                           problem.nominal, problem.reference)
        new_cB, new_cDm = problem.motor_update(solution, cB, cDm)
        if np.any(new_cB <= 0.0) or np.any(new_cDm < 0.0):
            break  # no physical correction from this estimate: keep the last one
        cB, cDm = new_cB, new_cDm
    out = problem.result(solution, names, plant, source)
    c = problem.c
    columns, reference = problem.columns, problem.reference
    # poorly determined: a standard error above 10 % of the estimate, or of the nominal
    # size (the last link's mass for a payload, whose nominal value is 0)
    def reference_size(group: str, j: int) -> float:
        return abs(reference[group][j]) / (c[j] if group.startswith("motor") else 1.0)

    poor = [p.name for i, p in enumerate(out.parameters) if p.excited and not (
        p.std_error <= POOR_EXCITATION * max(abs(p.value), abs(p.nominal),
                                             reference_size(*columns[i])))]
    _warn_excitation(out, poor)
    return out


@dataclass
class _Problem:
    """The integrated equations of one run, set up once for every pass of :func:`identify`.

    Attributes:
        sig: The run's signals.
        stiffness: The plant's stiffness model.
        c: Its inertia factor per joint ``(n,)``.
        order: m of the Hermite rule.
        a, b: Each window's first and last sample index.
        links: Number of links.
        columns: The unknowns ``(group, joint)`` in column order; ``index`` their columns.
        nominal: The nominal value of each group per joint (c·B, c·D_m for the motors).
        reference: The size of each parameter's effect, for the excitation check.
        armature: Pinocchio's armature b_a [kg m²].
        p_cols, int_f: The momentum columns P and ∫F of the link equations.
        int_tau: ∫τ per joint, cumulative [N m s].
        delta, ddelta: q − θ [rad] and its rate [rad/s].
        phi, dphi: φ [N m] and φ̇ [N m/s] at the samples.
        ends: For the order > 2 rules, q̈, q⃛, s̈ and s⃛ at both ends of every interval
            and τ there (None otherwise).
        position: The payload's position [m] (None without a payload).
        window: The windows' length [s].
    """

    sig: Signals
    stiffness: Any
    c: np.ndarray
    order: int
    a: np.ndarray
    b: np.ndarray
    links: int
    columns: list
    index: dict
    nominal: dict
    reference: dict
    armature: np.ndarray
    p_cols: np.ndarray
    int_f: np.ndarray
    int_tau: np.ndarray
    delta: np.ndarray
    ddelta: np.ndarray
    phi: np.ndarray
    dphi: np.ndarray
    ends: dict | None
    position: np.ndarray | None
    window: float

    @classmethod
    def build(cls, plant: Any, sig: Signals, groups: tuple[str, ...], window: float,
              order: int, payload_position: Any, where: str) -> _Problem:
        """Set up the equations (raises what :func:`identify` documents)."""
        step = max(1, int(round(window / sig.h)))
        count, n = sig.q.shape
        edges = np.arange(0, count, step)
        if edges.size < 2:
            raise IdentificationError(where, f"it lasts {sig.t[-1] - sig.t[0]:g} s: fewer "
                                      f"than two windows of {window:g} s")
        model, stiffness, params = plant.model, plant.stiffness, plant.params
        c = stiffness.inertia_factors(n)  # per joint (a mixed arm)
        nominal = {"link_mass": np.ones(n),
                   "link_damping": np.asarray(params.link_damping, float),
                   "motor_inertia": c * np.asarray(params.motor_inertia, float),
                   "motor_damping": c * np.asarray(params.motor_damping, float)}
        links = model.njoints - 1
        extra, position = [], None
        if "payload" in groups:
            position = (np.asarray(model.inertias[links].lever, dtype=float)
                        if payload_position is None
                        else np.asarray(payload_position, dtype=float))
            if position.shape != (3,) or not np.all(np.isfinite(position)):
                raise ParameterError("payload_position", payload_position,
                                     "a finite 3-vector [m] in the last joint's frame")
            extra.append((links - 1, point_mass_parameters(1.0, position)))
        p_cols, f_cols = link_factor_columns(model, sig.q, sig.dq, extra)
        f_d = sig.derivatives(f_cols, order - 1)
        int_f = cumulative(hermite_increments(sig.h, [x[:-1] for x in f_d],
                                              [x[1:] for x in f_d]))
        delta, ddelta = sig.q - sig.theta, sig.dq - sig.dtheta
        phi, dphi = spring_torque_derivatives(stiffness, [delta, ddelta], [sig.s, sig.ds])
        columns = [(g, j) for g in groups
                   for j in ((links - 1,) if g == "payload" else range(n))]
        nominal["payload"] = np.zeros(n)
        return cls(sig=sig, stiffness=stiffness, c=c, order=order, a=edges[:-1],
                   b=edges[1:], links=links, columns=columns,
                   index={col: i for i, col in enumerate(columns)}, nominal=nominal,
                   reference={**nominal,
                              "payload": np.full(n, float(model.inertias[links].mass))},
                   armature=np.asarray(model.armature, dtype=float), p_cols=p_cols,
                   int_f=int_f, int_tau=_input_integral(sig, sig.tau, order), delta=delta,
                   ddelta=ddelta, phi=phi, dphi=dphi,
                   ends=_interval_ends(stiffness, sig) if order > 2 else None,
                   position=position, window=step * sig.h)

    def spring_integral(self, cB: np.ndarray, cDm: np.ndarray) -> np.ndarray:
        """∫φ dt per joint, cumulative [N m s], with θ̈, θ⃛ from the motor equation at c·B, c·D_m."""
        sig, h, order = self.sig, self.sig.h, self.order
        phi, dphi = self.phi, self.dphi
        if order <= 2:
            return cumulative(hermite_increments(h, [phi[:-1], dphi[:-1]][:order],
                                                 [phi[1:], dphi[1:]][:order]))
        e = self.ends
        sides = []
        for sl, tau_side, s2, s3 in ((slice(0, -1), e["tau_start"], e["s2_start"],
                                      e["s3_start"]),
                                     (slice(1, None), e["tau_end"], e["s2_end"], e["s3_end"])):
            th2 = (tau_side + phi[sl] - cDm * sig.dtheta[sl]) / cB
            th3 = (dphi[sl] - cDm * th2) / cB
            d_side = [self.delta[sl], self.ddelta[sl], e["ddq"][sl] - th2,
                      e["d3q"][sl] - th3][:order]
            s_side = [sig.s[sl], sig.ds[sl], s2, s3][:order]
            sides.append(spring_torque_derivatives(self.stiffness, d_side, s_side))
        return cumulative(hermite_increments(h, sides[0], sides[1]))

    def equations(self, int_phi: np.ndarray, cB: np.ndarray, cDm: np.ndarray) -> tuple:
        """The link and motor equations of every joint over the windows.

        Returns:
            ``(blocks, rhs, names, scales)``: each equation's rows (one per window, one
            column per unknown), right-hand sides, name and size (for the weights).
        """
        sig, a, b, index, links = self.sig, self.a, self.b, self.index, self.links
        blocks, rhs, names, scales = [], [], [], []
        for j in range(sig.q.shape[1]):
            link = np.zeros((a.size, len(self.columns)))
            y = (-(int_phi[b, j] - int_phi[a, j])
                 - self.armature[j] * (sig.dq[b, j] - sig.dq[a, j]))
            mass = ((self.p_cols[b, j, :] - self.p_cols[a, j, :])
                    - (self.int_f[b, j, :] - self.int_f[a, j, :]))
            if ("payload", links - 1) in index:
                link[:, index[("payload", links - 1)]] = mass[:, links]
            for i in range(links):
                if ("link_mass", i) in index:
                    link[:, index[("link_mass", i)]] = mass[:, i]
                else:
                    y = y - mass[:, i]
            dq_win = sig.q[b, j] - sig.q[a, j]
            if ("link_damping", j) in index:
                link[:, index[("link_damping", j)]] = dq_win
            else:
                y = y - self.nominal["link_damping"][j] * dq_win
            blocks.append(link)
            rhs.append(y)
            names.append(f"link {j + 1}")
            scales.append(np.linalg.norm(int_phi[b, j] - int_phi[a, j])
                          + np.linalg.norm(mass.sum(axis=1)))
            motor = np.zeros((a.size, len(self.columns)))
            y = (self.int_tau[b, j] - self.int_tau[a, j]) + (int_phi[b, j] - int_phi[a, j])
            for group, values in (("motor_inertia", sig.dtheta), ("motor_damping", sig.theta)):
                win = values[b, j] - values[a, j]
                if (group, j) in index:
                    motor[:, index[(group, j)]] = win
                else:
                    y = y - (cB if group == "motor_inertia" else cDm)[j] * win
            blocks.append(motor)
            rhs.append(y)
            names.append(f"motor {j + 1}")
            scales.append(np.linalg.norm(self.int_tau[b, j] - self.int_tau[a, j])
                          + np.linalg.norm(int_phi[b, j] - int_phi[a, j]))
        return blocks, rhs, names, scales

    def motor_update(self, solution: dict[str, Any], cB: np.ndarray,
                     cDm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """c·B and c·D_m with the excited, finite estimates of this pass put in."""
        x = solution["x"]
        new_cB, new_cDm = cB.copy(), cDm.copy()
        for j in range(cB.shape[0]):
            for group, target in (("motor_inertia", new_cB), ("motor_damping", new_cDm)):
                col = self.index.get((group, j))
                if col is not None and solution["excited"][col] and np.isfinite(x[col]):
                    target[j] = x[col]
        return new_cB, new_cDm

    def result(self, solution: dict[str, Any], names: list[str], plant: Any,
               source: str | None) -> Identification:
        """The :class:`Identification` of a solution (motor values divided by c)."""
        x, c, names_j = solution["x"], self.c, tuple(plant.joint_names)
        estimates = []
        for i, (group, j) in enumerate(self.columns):
            scale = c[j] if group in ("motor_inertia", "motor_damping") else 1.0
            excited = bool(solution["excited"][i])
            estimates.append(ParameterEstimate(
                group=group, joint=j, name=f"{group}[{names_j[j]}]",
                value=float(x[i] / scale) if excited else math.nan,
                std_error=float(solution["std"][i] / scale) if excited else math.nan,
                nominal=float(self.nominal[group][j] / scale), unit=_UNITS[group],
                excited=excited))
        return Identification(
            parameters=estimates, condition_number=solution["cond"],
            signals=self.sig.source, quantum=self.sig.quantum, samples=self.sig.q.shape[0],
            windows=int(self.a.size), window=self.window, hermite_degree=2 * self.order - 1,
            residual_rms=dict(zip(names, solution["rms"])), joint_names=names_j,
            nominal_params=plant.params.to_dict(), source=source,
            payload_position=None if self.position is None else self.position.tolist())


def _interval_ends(stiffness: Any, sig: Signals) -> dict[str, np.ndarray]:
    """q̈, q⃛ at the samples and s̈, s⃛, τ at both ends of every interval (order > 2 rules)."""
    _, ddq, d3q = sig.derivatives(sig.dq, 2)
    s2_start, s2_end = _stiffness_accelerations(stiffness, sig)
    if sig.held:  # s⃛ inside each interval, from its two one-sided s̈
        s3_start = s3_end = (s2_end - s2_start) / sig.h
    else:
        s3_all = np.gradient(np.vstack([s2_start, s2_end[-1:]]), sig.h, axis=0)
        s3_start, s3_end = s3_all[:-1], s3_all[1:]
    return {"ddq": ddq, "d3q": d3q, "s2_start": s2_start, "s2_end": s2_end,
            "s3_start": s3_start, "s3_end": s3_end, "tau_start": sig.tau[:-1],
            "tau_end": sig.tau[:-1] if sig.held else sig.tau[1:]}


def _weighted_least_squares(blocks: list[np.ndarray], rhs: list[np.ndarray],
                            scales: list[float], columns: list[tuple[str, int]],
                            nominal: dict[str, np.ndarray],
                            reference: dict[str, np.ndarray]) -> dict[str, Any]:
    """Least squares with one weight per equation block (1/its residual RMS).

    A column whose nominal effect is below :data:`EXCITATION_THRESHOLD` of the torque
    impulses of its equations (``scales``: the norms of their measured terms, ∫ τ, ∫ φ and
    the links' own) is not excited: held at its nominal value, not estimated.
    """
    a_full = np.vstack(blocks)
    y = np.concatenate(rhs)
    sizes = [blk.shape[0] for blk in blocks]
    starts = np.cumsum([0] + sizes)
    excited = np.ones(len(columns), dtype=bool)
    for i, (group, j) in enumerate(columns):
        rows = np.flatnonzero(a_full[:, i] != 0.0)
        used = np.unique(np.searchsorted(starts, rows, side="right") - 1)
        scale = max(scales[u] for u in used) if used.size else 0.0
        effect = np.linalg.norm(a_full[:, i]) * abs(reference[group][j])
        if not (scale > 0.0) or effect < EXCITATION_THRESHOLD * scale:
            excited[i] = False
    y = y - a_full[:, ~excited] @ np.array([nominal[g][j] for (g, j), e in
                                            zip(columns, excited) if not e])
    a_exc = a_full[:, excited]
    x = np.full(len(columns), np.nan)
    std = np.full(len(columns), np.nan)
    weights = np.ones(y.size)
    rms = [math.nan] * len(blocks)
    cond = math.nan
    if a_exc.shape[1]:
        for _ in range(2):  # ordinary, then weighted by the blocks' residuals
            aw = a_exc * weights[:, None]
            norms = np.linalg.norm(aw, axis=0)
            norms[norms == 0.0] = 1.0
            sol = np.linalg.lstsq(aw / norms, y * weights, rcond=None)[0] / norms
            residual = y - a_exc @ sol
            for k in range(len(blocks)):
                part = residual[starts[k]:starts[k + 1]]
                rms[k] = float(np.sqrt(np.mean(part ** 2)))
                weights[starts[k]:starts[k + 1]] = 1.0 / rms[k] if rms[k] > 0.0 else 1.0
        aw = a_exc * weights[:, None]
        norms = np.linalg.norm(aw, axis=0)
        norms[norms == 0.0] = 1.0
        scaled = aw / norms
        singular = np.linalg.svd(scaled, compute_uv=False)
        cond = float(singular[0] / singular[-1]) if singular[-1] > 0 else math.inf
        dof = max(1, y.size - a_exc.shape[1])
        sigma2 = float(np.sum((weights * (y - a_exc @ sol)) ** 2) / dof)
        with np.errstate(all="ignore"):
            cov = np.linalg.pinv(scaled.T @ scaled) * sigma2
        x[excited] = sol
        std[excited] = np.sqrt(np.maximum(np.diag(cov), 0.0)) / norms
    return {"x": x, "std": std, "excited": excited, "rms": rms, "cond": cond}


def _warn_excitation(result: Identification, poor: list[str]) -> None:
    """ExcitationWarning for parameters that are not excited, and for the ``poor`` ones."""
    absent = [p.name for p in result.parameters if not p.excited]
    if absent:
        warnings.warn(ExcitationWarning(
            absent, "the run's motion does not excite them (their effect on the measured "
            "torques is below 1e-7 of them): left at the nominal values; identify from a "
            "run that moves these joints"), stacklevel=3)
    if poor:
        warnings.warn(ExcitationWarning(
            poor, f"poorly excited: standard error above {POOR_EXCITATION:.0%} of the "
            "estimate (or of the nominal size; a richer or longer motion, or finer encoders, "
            "would determine them)"),
            stacklevel=3)
