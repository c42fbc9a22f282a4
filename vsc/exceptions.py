"""Every error vsc raises on purpose.

Each class derives from :class:`VscError` and from the builtin exception that
fits (``ValueError``, ``LookupError``, ...), so ``except ValueError`` keeps
working for callers that do not know vsc. Each carries the data of the failure
as attributes and its message says what would have been valid.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


class VscError(Exception):
    """Base class of all vsc errors."""


class VscWarning(UserWarning):
    """Base class of vsc's warnings: vsc did something other than literally asked.

    The ``vsc`` command prints each as one line ``vsc: warning: ...`` on stderr.
    """


class TimeStepWarning(VscWarning):
    """An RK4 step ``dt`` longer than the interval it must divide, so it was shortened.

    Attributes:
        dt: The step asked for in [s].
        step: The step taken in [s] (one per interval).
        interval: What ``dt`` must divide: ``"control period"`` (sampled mode),
            ``"sample period"`` (continuous: the logging interval) or ``"duration"``.
    """

    def __init__(self, dt: float, step: float, interval: str):
        self.dt = float(dt)
        self.step = float(step)
        self.interval = interval
        hint = {"control period": "the controller is held over it",
                "sample period": "the log is written at its ends; a longer sample_period "
                                 "allows a longer step",
                }.get(interval, "the run is shorter than dt")
        super().__init__(
            f"RK4 step dt = {self.dt:g} s is longer than the {interval} {self.step:g} s: "
            f"taking steps of {self.step:g} s instead ({hint}); give dt <= {self.step:g} s "
            "to silence this")


def _list(values: Sequence[str], limit: int = 40) -> str:
    values = list(values)
    shown = ", ".join(repr(v) for v in values[:limit])
    if len(values) > limit:
        shown += f", ... ({len(values) - limit} more)"
    return shown


class RobotNotFoundError(VscError, LookupError):
    """A robot name that is neither a file, a bundled robot nor an example-robot-data arm.

    Attributes:
        name: The name that was asked for.
        known: The names that would have been valid.
    """

    def __init__(self, name: str, known: Sequence[str]):
        self.name = name
        self.known = tuple(known)
        super().__init__(f"unknown robot {name!r}: known robots are {_list(self.known)}")


class URDFError(VscError, ValueError):
    """A URDF file that is missing, unreadable or malformed.

    Attributes:
        path: The file.
        reason: What is wrong with it.
    """

    def __init__(self, path: Any, reason: str):
        self.path = str(path)
        self.reason = reason
        super().__init__(f"URDF {self.path}: {reason}")


class InvalidInertiaError(URDFError):
    """A link whose mass or inertia is not physical, or that leaves M(q) singular.

    Attributes:
        path: The URDF file.
        link: The link's name.
        reason: What is wrong and what would be valid.
    """

    def __init__(self, path: Any, link: str, reason: str):
        self.link = link
        super().__init__(path, f"link {link!r}: {reason}")


class MeshLocationError(URDFError):
    """A mesh URI that resolves outside the robot's own folders.

    Meshes are embedded into shareable files (``animation.html``), so by default they
    are read only inside the URDF's folder tree and its package folders.

    Attributes:
        path: The URDF file.
        link: The link whose visual or collision element names the mesh.
        uri: The mesh URI as written in the URDF.
        resolved: The file it resolves to.
        roots: The folders meshes may come from.
    """

    def __init__(self, path: Any, link: str, uri: str, resolved: str,
                 roots: Sequence[str]):
        self.link = link
        self.uri = uri
        self.resolved = str(resolved)
        self.roots = tuple(str(r) for r in roots)
        super().__init__(
            path,
            f"link {link!r}: mesh {uri!r} resolves to {self.resolved}, outside the "
            f"robot's folders {list(self.roots)}; meshes are embedded into shareable "
            "files, so only these folders are read: move the mesh there, or allow it "
            "explicitly (load_arm(..., allow_external_meshes=True), [robot] "
            "allow_external_meshes = true, or --allow-external-meshes)")


class UnsupportedJointError(VscError, ValueError):
    """A joint vsc cannot model as a variable-stiffness joint.

    Attributes:
        joint: The joint's name.
        kind: Its kind (Pinocchio's short name, or the URDF type).
    """

    def __init__(self, joint: str, kind: str, hint: str = ""):
        self.joint = joint
        self.kind = kind
        msg = (
            f"joint {joint!r} of kind {kind!r} is not supported: vsc models arms whose "
            f"joints are all one-dof revolute, prismatic or continuous; "
            f"lock it (vsc inspect --lock {joint}; in a scenario [robot] lock = "
            f"[\"{joint}\"]; in Python load_arm(..., lock=[{joint!r}]))"
        )
        if hint:
            msg += f" ({hint})"
        super().__init__(msg)


class JointNotFoundError(VscError, LookupError):
    """A joint name (e.g. in ``lock=``) that the model does not have.

    Attributes:
        joint: The name asked for.
        known: The model's joint names.
    """

    def __init__(self, joint: str, known: Sequence[str]):
        self.joint = joint
        self.known = tuple(known)
        super().__init__(f"no joint {joint!r}: the joints are {_list(self.known)}")


class ShapeError(VscError, ValueError):
    """An array of the wrong shape.

    Attributes:
        name: The argument's name.
        shape: The shape received.
        expected: The shape that would be valid.
    """

    def __init__(self, name: str, shape: tuple, expected: tuple):
        self.name = name
        self.shape = tuple(shape)
        self.expected = tuple(expected)
        super().__init__(f"{name} has shape {self.shape}: expected {self.expected}")


class ArgumentTypeError(VscError, TypeError):
    """An argument of the wrong kind (e.g. a robot name where an ``Arm`` belongs, or None).

    Attributes:
        name: The argument's name.
        received: The type name of the object received.
        expected: What would be valid.
    """

    def __init__(self, name: str, value: Any, expected: str):
        self.name = name
        self.received = type(value).__name__
        self.expected = expected
        shown = repr(value)
        if len(shown) > 80:
            shown = shown[:77] + "..."
        super().__init__(f"{name}: got {self.received} {shown}: expected {expected}")


class NonFiniteError(VscError, ValueError):
    """An array with NaN or infinite entries where finite numbers are needed.

    Attributes:
        name: The argument's name.
        indices: The indices of the offending entries.
    """

    def __init__(self, name: str, indices: Sequence[int]):
        self.name = name
        self.indices = tuple(int(i) for i in indices)
        super().__init__(
            f"{name} has non-finite entries at indices {list(self.indices)}: "
            "all entries must be finite numbers"
        )


class ParameterError(VscError, ValueError):
    """A model or controller parameter out of its valid range.

    Attributes:
        name: The parameter's name.
        value: The value received.
        valid: A description of the valid values.
    """

    def __init__(self, name: str, value: Any, valid: str):
        self.name = name
        self.value = value
        self.valid = valid
        super().__init__(f"{name} = {value!r}: must be {valid}")


class StiffnessRangeError(VscError, ValueError):
    """A joint stiffness that is not positive or leaves the model's range.

    Attributes:
        joint: The joint's index or name.
        value: The stiffness in [N m/rad].
        low: The lowest valid stiffness in [N m/rad].
        high: The highest valid stiffness in [N m/rad].
        time: The time in [s] at which it happened, if known.
        what: What left the range (``"stiffness"``, ``"stiffness reference"``, ...).
        x: The state at which it happened (a copy), if known (a simulation's state).
    """

    def __init__(self, joint: Any, value: float, low: float, high: float,
                 time: float | None = None, what: str = "stiffness",
                 x: np.ndarray | None = None):
        self.joint = joint
        self.what = what
        self.value = float(value)
        self.low = float(low)
        self.high = float(high)
        self.time = time
        self.x = None if x is None else np.array(x, dtype=float, copy=True)
        when = f" at t = {time:.6g} s" if time is not None else ""
        state = ""
        if self.x is not None:
            with np.printoptions(precision=4, threshold=60):
                state = f"; state {np.array2string(self.x)}"
        super().__init__(
            f"joint {joint!r} {what} {self.value:.6g} N m/rad{when}: must be in "
            f"[{self.low:.6g}, {self.high:.6g}] N m/rad (and > 0){state}"
        )


class DeflectionRangeError(VscError, ValueError):
    """A state whose joint spring is deflected further than any physical spring can be.

    Attributes:
        joint: The joint's index or name.
        deflection: The spring deflection q − θ in [rad].
        limit: The largest valid |q − θ| in [rad].
        time: The time in [s] of the state, if known.
    """

    def __init__(self, joint: Any, deflection: float, limit: float,
                 time: float | None = None):
        self.joint = joint
        self.deflection = float(deflection)
        self.limit = float(limit)
        self.time = time
        when = f" at t = {time:.6g} s" if time is not None else ""
        super().__init__(
            f"joint {joint!r} spring deflection q - theta = {self.deflection:.6g} rad{when}: "
            f"must be within +-{self.limit:.4g} rad (half a turn); the state is outside "
            "the device's range, physically impossible for its spring")


class ReferenceSmoothnessError(VscError, ValueError):
    """A reference that cannot supply the derivatives a controller needs.

    Attributes:
        reference: A description of the reference.
        available: The highest derivative it has.
        required: The highest derivative that is needed.
    """

    def __init__(self, reference: str, available: int, required: int):
        self.reference = reference
        self.available = int(available)
        self.required = int(required)
        super().__init__(
            f"reference {reference} is continuous only up to derivative {available}: "
            f"derivative {required} is needed (positions must be C^4 and stiffness C^2; "
            "smooth it with a state-variable filter or a polynomial of higher order)"
        )


class GainError(VscError, ValueError):
    """Gains whose closed-loop error dynamics are not asymptotically stable.

    Attributes:
        which: Which gain set ("position" or "stiffness", with the joint).
        poles: The closed-loop poles the gains give.
    """

    def __init__(self, which: str, poles: Sequence[complex], reason: str = ""):
        self.which = which
        self.poles = tuple(complex(p) for p in poles)
        shown = ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" for p in self.poles)
        super().__init__(
            f"{which} gains are not Hurwitz: closed-loop poles {shown}; every pole "
            f"must have a negative real part{(': ' + reason) if reason else ''}"
        )


class IncompatibleControllerError(VscError, TypeError):
    """A controller paired with a stiffness model it cannot linearize.

    Attributes:
        controller: The controller's class name.
        stiffness_model: The stiffness model's class name.
        suggestion: The controller(s) that can.
    """

    def __init__(self, controller: str, stiffness_model: str, suggestion: str):
        self.controller = controller
        self.stiffness_model = stiffness_model
        self.suggestion = suggestion
        super().__init__(
            f"{controller} cannot linearize an arm with {stiffness_model}: "
            f"use {suggestion}"
        )


class SingularDecouplingError(VscError, np.linalg.LinAlgError):
    """The decoupling matrix is singular at a state, so the control law is undefined.

    Attributes:
        x: The state at which it happened (copy).
        joints: Indices of the joints whose block is singular.
        time: The time in [s], if known.
    """

    def __init__(self, x: np.ndarray, joints: Sequence[int], reason: str,
                 time: float | None = None):
        self.x = np.array(x, dtype=float, copy=True)
        self.joints = tuple(int(j) for j in joints)
        self.time = time
        when = f" at t = {time:.6g} s" if time is not None else ""
        super().__init__(
            f"decoupling matrix singular{when} for joints {list(self.joints)}: {reason}"
        )


class SimulationDivergedError(VscError, RuntimeError):
    """An integration that produced non-finite or runaway states.

    Attributes:
        time: The time in [s] at which it was detected.
        x: The last state (copy).
        reason: What was detected.
    """

    def __init__(self, time: float, x: np.ndarray, reason: str):
        self.time = float(time)
        self.x = np.array(x, dtype=float, copy=True)
        self.reason = reason
        with np.printoptions(precision=4, threshold=60):
            state = np.array2string(self.x)
        super().__init__(f"simulation diverged at t = {self.time:.6g} s: {reason}; state {state}")


class ScenarioError(VscError, ValueError):
    """A scenario file that is missing, malformed or has invalid keys or values.

    Attributes:
        path: The file.
        key: The dotted key at fault, if any.
        reason: What is wrong.
        line: The line number, if known.
    """

    def __init__(self, path: Any, reason: str, key: str | None = None,
                 line: int | None = None):
        self.path = str(path)
        self.key = key
        self.reason = reason
        self.line = line
        where = self.path + (f":{line}" if line is not None else "")
        at = f" [{key}]" if key else ""
        super().__init__(f"{where}{at}: {reason}")


class ResultsFormatError(VscError, ValueError):
    """A results file of the wrong schema or of a newer format version.

    Attributes:
        path: The file.
        reason: What is wrong.
    """

    def __init__(self, path: Any, reason: str):
        self.path = str(path)
        self.reason = reason
        super().__init__(f"results file {self.path}: {reason}")


class OutputExistsError(VscError, FileExistsError):
    """An output that exists already and would be overwritten.

    Attributes:
        path: The existing file or folder.
        reason: Why it is refused and what to do.
    """

    def __init__(self, path: Any, reason: str | None = None):
        self.path = str(path)
        self.reason = reason or ("vsc wrote it: pass --force to replace it, or choose "
                                 "another output")
        super().__init__(f"{self.path} exists already: {self.reason}")


class OutputNotOursError(OutputExistsError):
    """An existing output that vsc did not write, so it never replaces it (even with --force).

    Attributes:
        path: The existing file or folder.
        foreign: The entries vsc did not write (names inside a folder, or the file itself).
    """

    def __init__(self, path: Any, foreign: Sequence[str], what: str = "folder"):
        self.foreign = tuple(str(f) for f in foreign)
        if what == "folder":
            reason = (f"the folder holds files vsc did not write ({_list(self.foreign, 8)}): "
                      "vsc never replaces them, not even with --force; choose another "
                      "output folder, or move those files away")
        else:
            reason = (f"the {what} was not written by vsc: vsc never replaces it, not even "
                      "with --force; choose another output file, or move it away")
        super().__init__(path, reason)


class OutputLocationError(VscError, OSError):
    """An output place that cannot or must not be written (read-only, full, missing, unsafe).

    Attributes:
        path: The file or folder asked for.
        reason: What is wrong and what would be valid.
    """

    def __init__(self, path: Any, reason: str):
        self.path = str(path)
        self.reason = reason
        super().__init__(f"cannot write {self.path}: {reason}")


class InsufficientMemoryError(VscError, MemoryError):
    """A run whose logged samples would not fit in the memory available to it.

    Attributes:
        needed: Bytes the logged arrays would take.
        limit: Bytes the run may use.
        samples: Number of logged samples.
    """

    def __init__(self, needed: float, limit: float, samples: float, hint: str):
        self.needed = float(needed)
        self.limit = float(limit)
        self.samples = float(samples)
        super().__init__(
            f"the run would log {self.samples:.4g} samples taking {format_bytes(needed)}, "
            f"more than the {format_bytes(limit)} it may use (half of the memory available "
            f"now): {hint}")


def format_bytes(count: float) -> str:
    """A byte count in binary units, e.g. ``1.46 TiB``."""
    value = float(count)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(value) < 1024.0 or unit == "PiB":
            return f"{value:.3g} {unit}" if unit != "B" else f"{value:.0f} B"
        value /= 1024.0
    return f"{value:.3g} EiB"  # pragma: no cover


class ResultsNotFoundError(ResultsFormatError, FileNotFoundError):
    """A results file that does not exist.

    Attributes:
        path: The file asked for.
    """

    def __init__(self, path: Any):
        super().__init__(path, "no such file: give the path of an .npz file written by "
                         "Results.save or `vsc simulate`")


class ModelTypeError(VscError, TypeError):
    """An object given where a Pinocchio model (or an arm holding one) is needed.

    Attributes:
        received: The type name of the object received.
    """

    def __init__(self, received: Any):
        self.received = type(received).__name__
        hint = (f"; for a robot name, load it first: vsc.load_arm({received!r})"
                if isinstance(received, str) else "")
        super().__init__(
            f"got a {self.received}: expected a pinocchio.Model or an object with a "
            f"`.model` attribute that is one (e.g. vsc.arm.Arm from vsc.load_arm){hint}"
        )


class VsaFileError(VscError, ValueError):
    """A variable-stiffness parameter file (``<name>.vsa.toml``) missing or invalid.

    Attributes:
        path: The file.
        reason: What is wrong and what would be valid.
        key: The key at fault, if any.
    """

    def __init__(self, path: Any, reason: str, key: str | None = None):
        self.path = str(path)
        self.reason = reason
        self.key = key
        at = f" [{key}]" if key else ""
        super().__init__(f"VSA file {self.path}{at}: {reason}")


class ViewerError(VscError, RuntimeError):
    """The live meshcat viewer could not start, answer or be used.

    Attributes:
        reason: What went wrong.
        server_log: The end of the meshcat server's log ("" if not relevant).
    """

    def __init__(self, reason: str, server_log: str = ""):
        self.reason = reason
        self.server_log = server_log
        msg = f"viewer: {reason}"
        if server_log.strip():
            msg += f"; server log: {server_log.strip()[-500:]}"
        super().__init__(msg)


class NotPositiveDefiniteError(VscError, np.linalg.LinAlgError):
    """A matrix that must be symmetric positive definite (a mass matrix) is not.

    Attributes:
        name: What the matrix is ("mass matrix").
        q: The joint positions [rad] at which it was evaluated.
    """

    def __init__(self, name: str, q: Any):
        self.name = name
        self.q = np.array(q, dtype=float, copy=True)
        super().__init__(
            f"{name} at q = {np.array2string(self.q, precision=6)} is not positive definite: "
            "a mass matrix must be, so check the model's inertias (every body needs mass > 0 "
            "and a positive definite rotational inertia)")


class UnsupportedBackendError(VscError, ValueError):
    """A simulation backend asked for that cannot run the given plant/controller/integrator.

    Attributes:
        backend: The backend asked for (e.g. ``"compiled"``).
        reason: What is not supported.
        supported: A description of what the backend supports.
    """

    def __init__(self, backend: str, reason: str, supported: str = ""):
        self.backend = backend
        self.reason = reason
        self.supported = supported
        msg = f"backend {backend!r} cannot run this simulation: {reason}"
        if supported:
            msg += f"; it supports {supported}"
        msg += " (use backend='python' or 'auto')"
        super().__init__(msg)


class StudyOutputError(VscError, FileExistsError):
    """A study output folder that a sweep may not write into as asked.

    Attributes:
        path: The folder (or file).
        reason: Why, and what would be valid (``--resume``, ``--force``, another ``--out``).
    """

    def __init__(self, path: Any, reason: str):
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


class ControlModeError(VscError, ValueError):
    """A controller run in a simulation mode or at a control period it was not designed for.

    Attributes:
        controller: The controller's class name.
        mode: The simulation mode asked for (``"continuous"`` or ``"sampled"``).
        control_period: The control period asked for in [s].
        design_period: The period the controller was designed for in [s].
    """

    def __init__(self, controller: str, mode: str, control_period: float,
                 design_period: float):
        self.controller = controller
        self.mode = mode
        self.control_period = float(control_period)
        self.design_period = float(design_period)
        if mode != "sampled":
            what = f"mode {mode!r}"
        else:
            what = f"control_period = {self.control_period:g} s"
        super().__init__(
            f"{controller} is a sampled-data law designed for a zero-order hold at "
            f"T = {self.design_period:g} s; it cannot run with {what}: simulate with "
            f"mode='sampled' and control_period={self.design_period:g}")


def format_periods(windows: Sequence[tuple[float, float]], limit: int = 4) -> str:
    """``"T < 4.48 ms or 10.9..12.1 ms"``: intervals (lo, hi) of periods [s], in [ms]."""
    parts = []
    for lo, hi in list(windows)[:limit]:
        parts.append(f"T < {hi * 1e3:.3g} ms" if lo == 0.0
                     else f"{lo * 1e3:.3g}..{hi * 1e3:.3g} ms")
    if len(windows) > limit:
        parts.append("...")
    return " or ".join(parts) if parts else "none below the alias bands"


class _AliasData:
    """The data of an aliasing period (:class:`SamplingAliasError` and its warning)."""

    def _alias_text(self, controller: str, control_period: float, joint: str,
                    stiffness: Sequence[float], frequency: Sequence[float], harmonic: int,
                    working_periods: Sequence[tuple[float, float]]) -> tuple[str, str]:
        self.controller = str(controller)
        self.control_period = float(control_period)
        self.joint = str(joint)
        self.stiffness = tuple(float(v) for v in stiffness)
        self.frequency = tuple(float(v) for v in frequency)
        self.harmonic = int(harmonic)
        self.working_periods = tuple((float(a), float(b)) for a, b in working_periods)
        head = (f"{self.controller} at T = {self.control_period * 1e3:.4g} ms: joint "
                f"{self.joint!r} at stiffness {self.stiffness[0]:.4g}..{self.stiffness[1]:.4g}"
                f" N m/rad has its elastic mode at {self.frequency[0]:.4g}.."
                f"{self.frequency[1]:.4g} rad/s, aliased onto the link modes "
                f"(|ω T − 2π·{self.harmonic}| < π/3)")
        return head, format_periods(self.working_periods)


class SamplingAliasError(_AliasData, VscError, ValueError):
    """A sampled-data design asked for at a period that aliases an elastic mode.

    Raised before the run (:func:`vsc.control.sampling.check_sampling`): ωT is within
    π/3 of 2πj for a motor–spring (or link–spring) mode the design's gains must move,
    where the exact ZOH model is near its pathological point and the gains blow up.

    Attributes:
        controller: The controller's name.
        control_period: T [s].
        joint: The joint's name.
        stiffness: (low, high) σ_d band that aliases [N m/rad].
        frequency: (low, high) band of its mode there [rad/s].
        harmonic: The alias index j (ωT ≈ 2πj).
        working_periods: Intervals (lo, hi) of T [s] that keep every mode out of the margin.
    """

    def __init__(self, controller: str, control_period: float, joint: str,
                 stiffness: Sequence[float], frequency: Sequence[float], harmonic: int,
                 working_periods: Sequence[tuple[float, float]]):
        head, periods = self._alias_text(controller, control_period, joint, stiffness,
                                         frequency, harmonic, working_periods)
        super().__init__(f"{head}: its ZOH design's gains blow up there; periods that work "
                         f"for these references: {periods}")


class SamplingAliasWarning(_AliasData, VscWarning):
    """A continuous law held at a period that aliases an elastic mode (it still runs).

    The attributes are those of :class:`SamplingAliasError`.
    """

    def __init__(self, controller: str, control_period: float, joint: str,
                 stiffness: Sequence[float], frequency: Sequence[float], harmonic: int,
                 working_periods: Sequence[tuple[float, float]]):
        head, periods = self._alias_text(controller, control_period, joint, stiffness,
                                         frequency, harmonic, working_periods)
        super().__init__(f"{head}: the held continuous law may lose it; periods that keep "
                         f"the modes out: {periods}")


class SensingModeError(VscError, ValueError):
    """Sensing (quantised, noisy, estimated or delayed measurements) asked for outside sampled mode.

    The controller sees measurements only at its sampling instants: ``[sensing]`` needs
    ``mode = "sampled"``.

    Attributes:
        mode: The simulation mode asked for.
    """

    def __init__(self, mode: str):
        self.mode = mode
        super().__init__(
            f"sensing needs mode 'sampled' (measurements at the control instants), got mode "
            f"{mode!r}: simulate with mode='sampled' (and a control_period), or drop the "
            "sensing settings")


class TimeScalingError(VscError, ValueError):
    """No slow-down up to the cap keeps the feedforward within the actuator limits.

    Attributes:
        cap: The largest slow-down tried.
        torque_max: The torque limits ``(n,)`` [N m].
        peak_tau: max |τ_d| per joint at the cap [N m].
        stiffness_input_max: The stiffness-input limits ``(n,)``.
        peak_u_k: max |u_k,d| per joint at the cap.
    """

    def __init__(self, cap: float, torque_max: Any, peak_tau: Any,
                 stiffness_input_max: Any, peak_u_k: Any):
        self.cap = float(cap)
        self.torque_max = np.asarray(torque_max, dtype=float)
        self.peak_tau = np.asarray(peak_tau, dtype=float)
        self.stiffness_input_max = np.asarray(stiffness_input_max, dtype=float)
        self.peak_u_k = np.asarray(peak_u_k, dtype=float)
        super().__init__(
            f"even slowed down {self.cap:g} times the feedforward needs max |τ_d| = "
            f"{np.round(self.peak_tau, 6).tolist()} N m (limit "
            f"{self.torque_max.tolist()}) and max |u_k,d| = "
            f"{np.round(self.peak_u_k, 6).tolist()} (limit "
            f"{self.stiffness_input_max.tolist()}): the static load (gravity, spring "
            "preload) alone exceeds a limit; raise torque_max / stiffness_input_max or "
            "change the trajectory")


class StudyLockedError(StudyOutputError):
    """A study output folder that another sweep is writing into (its lock is held).

    Attributes:
        path: The folder.
        reason: Who holds it and what to do.
        holder: The holder's record ``{"host", "pid", "token", "started"}`` (may be empty).
    """

    def __init__(self, path: Any, reason: str, holder: dict | None = None):
        self.holder = dict(holder or {})
        super().__init__(path, reason)


class ClusterError(VscError, ConnectionError):
    """A Dask cluster that is gone, or has no workers, during a sweep.

    Attributes:
        address: The scheduler's address (or ``"local cluster"``).
        reason: What happened and what to do.
        kept: Rows of the study output when the sweep stopped (all finished rows are kept).
        lost: Runs that were in flight and got no row (``--resume`` runs them).
    """

    def __init__(self, address: str, reason: str, kept: int = 0, lost: int = 0):
        self.address = str(address)
        self.reason = reason
        self.kept = int(kept)
        self.lost = int(lost)
        super().__init__(f"cluster {self.address}: {reason}")


class StudyOutputWarning(VscWarning):
    """Something read from a study output was set aside: a duplicate row, a corrupt part."""


class IdentificationError(VscError, ValueError):
    """A run from which :func:`vsc.identify` cannot estimate parameters.

    Attributes:
        path: The results file (or ``"<results>"`` in memory).
        reason: What is missing or wrong, and what would do.
    """

    def __init__(self, path: Any, reason: str):
        self.path = str(path)
        self.reason = reason
        super().__init__(f"cannot identify from {self.path}: {reason}")


class ExcitationWarning(VscWarning):
    """A parameter the run's motion does not excite: it is not (or poorly) determined.

    Attributes:
        parameters: The names of the parameters concerned.
        reason: Why (no effect on the measured torques, or a large standard error).
    """

    def __init__(self, parameters: Sequence[str], reason: str):
        self.parameters = list(parameters)
        self.reason = reason
        super().__init__(f"{', '.join(self.parameters)}: {reason}")
