"""The results of a simulation and its file format (a compressed ``.npz``).

The file holds one float64 array per field of :class:`Results` and an array ``meta`` with
the metadata as a JSON string. Its schema is versioned by ``meta["format_version"]``
(:data:`FORMAT_VERSION`); files of a newer version are refused.
"""

from __future__ import annotations

import io
import json
import math
import os
import struct
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vsc._io import write_atomic
from vsc.exceptions import ParameterError, ResultsFormatError, ResultsNotFoundError

#: The results file format this version of vsc writes and the newest it reads.
FORMAT_VERSION: int = 1

#: Arrays of shape ``(N, n)``, in file order (``t`` of shape ``(N,)`` comes first).
JOINT_ARRAYS: tuple[str, ...] = (
    "q", "dq", "theta", "dtheta", "k", "dk", "s", "ds", "tau", "tau_k", "u_k", "q_des", "k_des",
)

#: Every array of a results file.
ARRAYS: tuple[str, ...] = ("t",) + JOINT_ARRAYS

#: Optional float array ``(N, p)``: the controller's online estimates of p parameters at
#: each sample (``[controller] adapt``), named with their units in ``meta["estimates"]``
#: (:func:`vsc.control.adaptation.estimates_meta`); files without it read as None.
ESTIMATE_ARRAY: str = "estimates"

#: Optional bool arrays ``(N, n)``: whether the law's τ / u_k exceeded the actuator limit
#: at that sample (:mod:`vsc.simulation.actuation`); files without them read as None.
FLAG_ARRAYS: tuple[str, ...] = ("tau_saturated", "u_k_saturated")


@dataclass(eq=False)
class Results:
    """Sampled closed-loop trajectory of a variable-stiffness arm, with its metadata.

    All joint arrays have shape ``(N, n)``: sample ``i`` is at time ``t[i]``.

    Attributes:
        t: Sample times in [s], shape ``(N,)``, increasing.
        q: Link positions in [rad] (or [m] for prismatic joints).
        dq: Link velocities in [rad/s].
        theta: Motor-side positions in [rad] (the θ slot of the state, eq. (8)).
        dtheta: Motor-side velocities in [rad/s].
        k: Joint stiffness σ = ∂φ/∂q = f(s) g′(q − θ) in [N m/rad] (= s for linear springs).
        dk: Its time derivative σ̇ in [N m/(rad s)].
        s: Stiffness-side coordinate (the k slot of the state; = k for linear springs).
        ds: Its time derivative.
        tau: Motor torque command τ in [N m] (eq. (2)).
        tau_k: Physical stiffness command τ_k as reported by the controller.
        u_k: Stiffness-side input u_k of the model (s̈ = β + γ u_k).
        q_des: Desired link positions in [rad], NaN where there is no reference.
        k_des: Desired joint stiffness in [N m/rad], NaN where there is no reference.
        meta: JSON-able metadata (robot, parameters, controller, integrator, timing,
            ``vsc_version``, ``format_version``).
        tau_saturated: Bool ``(N, n)``: the law's τ was beyond ``torque_max`` (so ``tau``
            is the clipped, applied torque), or None.
        u_k_saturated: Bool ``(N, n)``: the same for u_k and ``stiffness_input_max``.
        estimates: ``(N, p)``: the controller's online estimates after each sample's
            update (``meta["estimates"]`` has their ``names``, ``units`` and the plant's
            ``true`` values when known), or None.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    k: np.ndarray
    dk: np.ndarray
    s: np.ndarray
    ds: np.ndarray
    tau: np.ndarray
    tau_k: np.ndarray
    u_k: np.ndarray
    q_des: np.ndarray
    k_des: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)
    tau_saturated: np.ndarray | None = None
    u_k_saturated: np.ndarray | None = None
    estimates: np.ndarray | None = None

    def __post_init__(self) -> None:
        arrays = {name: np.asarray(getattr(self, name), dtype=float) for name in ARRAYS}
        _check_arrays(arrays, "<in memory>")
        for name, value in arrays.items():
            setattr(self, name, value)
        for name in FLAG_ARRAYS:
            value = getattr(self, name)
            if value is not None:
                value = np.asarray(value, dtype=bool)
                if value.shape != self.q.shape:
                    raise ResultsFormatError("<in memory>", f"array {name!r} has shape "
                                             f"{value.shape}: must be {self.q.shape}")
                setattr(self, name, value)
        if self.estimates is not None:
            self.estimates = np.asarray(self.estimates, dtype=float)
            if self.estimates.ndim != 2 or self.estimates.shape[0] != self.t.size:
                raise ResultsFormatError("<in memory>", f"array 'estimates' has shape "
                                         f"{self.estimates.shape}: must be "
                                         f"({self.t.size}, p)")
        self.meta = dict(self.meta)
        self.meta.setdefault("format_version", FORMAT_VERSION)

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.q.shape[1])

    @property
    def duration(self) -> float:
        """Simulated time span ``t[-1] − t[0]`` in [s]."""
        return float(self.t[-1] - self.t[0])

    def max_error(self) -> dict[str, float]:
        """Largest tracking errors over all samples and joints, ignoring NaN references.

        Returns:
            ``{"q": max |q − q_des| [rad], "k": max |k − k_des| [N m/rad]}``; an entry is
            NaN when there is no reference at all for it.
        """
        out = {}
        for key, value, desired in (("q", self.q, self.q_des), ("k", self.k, self.k_des)):
            err = np.abs(value - desired)
            err = err[np.isfinite(err)]
            out[key] = float(err.max()) if err.size else math.nan
        return out

    def save(self, path: str | os.PathLike, *, overwrite: bool = False) -> Path:
        """Write the results to ``path`` atomically (a temporary file, then a rename).

        Either the complete new file is at ``path`` afterwards, or (on failure) whatever was
        there before is untouched and no temporary file is left behind.

        Args:
            path: Destination, ending in ``.npz``; its folder must exist.
            overwrite: Whether an existing file at ``path`` may be replaced.

        Returns:
            The path written.

        Raises:
            ParameterError: If ``path`` does not end in ``.npz``.
            OutputExistsError: If ``path`` exists and ``overwrite`` is false.
            TypeError: If ``meta`` is not JSON-able.
            OutputLocationError: If the folder does not exist or the file cannot be written
                (read-only or full disk); the message names ``path``.
        """
        path = Path(path)
        if path.suffix != ".npz":
            raise ParameterError("path", str(path), "a file name ending in '.npz'")
        meta = dict(self.meta)
        meta.setdefault("format_version", FORMAT_VERSION)
        text = json.dumps(to_jsonable(meta), allow_nan=True)
        arrays = {name: getattr(self, name) for name in ARRAYS}
        arrays.update({name: getattr(self, name) for name in FLAG_ARRAYS
                       if getattr(self, name) is not None})
        if self.estimates is not None:
            arrays[ESTIMATE_ARRAY] = self.estimates
        buffer = io.BytesIO()
        np.savez_compressed(buffer, meta=np.array(text), **arrays)
        return write_atomic(path, buffer.getvalue(), overwrite=overwrite)

    @classmethod
    def load(cls, path: str | os.PathLike) -> Results:
        """Read results written by :meth:`save`, checking the schema.

        Args:
            path: A ``.npz`` results file.

        Returns:
            The results.

        Raises:
            ResultsNotFoundError: If the file does not exist (a ``FileNotFoundError``).
            ResultsFormatError: If it is not a results file: not an ``.npz`` archive,
                ``meta`` missing or not JSON, a ``format_version`` newer than
                :data:`FORMAT_VERSION`, an array missing, of the wrong shape or not numeric.
        """
        path = Path(path)
        if not path.is_file():
            raise ResultsNotFoundError(path)
        try:
            loaded = np.load(path, allow_pickle=False)
            if not isinstance(loaded, np.lib.npyio.NpzFile):
                raise ResultsFormatError(path, "a single .npy array, not an .npz archive of "
                                         "a vsc results file")
            with loaded as archive:
                names = set(archive.files)
                if "meta" not in names:
                    raise ResultsFormatError(path, "no 'meta' array: not a vsc results file")
                text = archive["meta"]
                data = {name: archive[name] for name in ARRAYS if name in names}
                flags = {name: archive[name] for name in FLAG_ARRAYS if name in names}
                estimates = archive[ESTIMATE_ARRAY] if ESTIMATE_ARRAY in names else None
        except ResultsFormatError:
            raise
        except MemoryError as exc:
            raise ResultsFormatError(path, "an array in it is too large to read (a corrupt "
                                     "header?)") from exc
        except (OSError, ValueError, zipfile.BadZipFile, EOFError, zlib.error, KeyError,
                TypeError, AttributeError, IndexError, struct.error,
                NotImplementedError, UnicodeError) as exc:
            reason = " ".join(str(exc).split())[:200] or type(exc).__name__
            raise ResultsFormatError(path, f"not a readable .npz archive, truncated or "
                                     f"corrupt ({reason})") from exc
        if text.shape != () or text.dtype.kind != "U":
            raise ResultsFormatError(path, "'meta' must be a JSON string")
        try:
            meta = json.loads(str(text))
        except json.JSONDecodeError as exc:
            raise ResultsFormatError(path, f"'meta' is not valid JSON ({exc})") from exc
        if not isinstance(meta, dict):
            raise ResultsFormatError(path, "'meta' must be a JSON object")
        version = meta.get("format_version")
        if isinstance(version, bool) or not isinstance(version, int):
            raise ResultsFormatError(path, f"format_version {version!r} is not an integer")
        if version > FORMAT_VERSION:
            raise ResultsFormatError(
                path, f"format version {version} is newer than the supported version "
                f"{FORMAT_VERSION}: upgrade vsc to read it")
        if version < 1:
            raise ResultsFormatError(path, f"format version {version} is invalid: must be >= 1")
        missing = [name for name in ARRAYS if name not in data]
        if missing:
            raise ResultsFormatError(path, f"missing arrays {missing}: a results file has "
                                     f"{list(ARRAYS)}")
        for name, value in data.items():
            if value.dtype.kind not in "fiu":
                raise ResultsFormatError(path, f"array {name!r} has dtype {value.dtype}: "
                                         "must be numeric (float64)")
        arrays = {name: np.asarray(value, dtype=float) for name, value in data.items()}
        _check_arrays(arrays, path)
        for name, value in flags.items():
            if value.dtype.kind not in "biu" or value.shape != arrays["q"].shape:
                raise ResultsFormatError(path, f"array {name!r} has dtype {value.dtype} and "
                                         f"shape {value.shape}: must be bool "
                                         f"{arrays['q'].shape}")
        if estimates is not None and (estimates.dtype.kind not in "fiu" or estimates.ndim != 2
                                      or estimates.shape[0] != arrays["t"].size):
            raise ResultsFormatError(path, f"array 'estimates' has dtype {estimates.dtype} "
                                     f"and shape {estimates.shape}: must be float "
                                     f"({arrays['t'].size}, p)")
        return cls(**arrays, meta=meta, **{k: v.astype(bool) for k, v in flags.items()},
                   estimates=None if estimates is None else estimates.astype(float))


def _check_arrays(arrays: dict[str, np.ndarray], where: Any) -> None:
    """Raise ResultsFormatError unless ``t`` is (N,) and every joint array is (N, n)."""
    t = arrays["t"]
    if t.ndim != 1 or t.size < 1:
        raise ResultsFormatError(where, f"array 't' has shape {t.shape}: must be (N,), N >= 1")
    q = arrays["q"]
    if q.ndim != 2 or q.shape[0] != t.size or q.shape[1] < 1:
        raise ResultsFormatError(where, f"array 'q' has shape {q.shape}: must be "
                                 f"({t.size}, n) with n >= 1, as 't' has {t.size} samples")
    expected = (t.size, q.shape[1])
    for name in JOINT_ARRAYS:
        if arrays[name].shape != expected:
            raise ResultsFormatError(where, f"array {name!r} has shape {arrays[name].shape}: "
                                     f"must be {expected} (N samples, n joints)")


def to_jsonable(value: Any) -> Any:
    """Return ``value`` with numpy arrays, numpy scalars, tuples and paths made JSON-able.

    Args:
        value: A nest of dicts, lists, tuples, numbers, strings, numpy values, paths;
            a complex number becomes ``[real, imag]``.

    Returns:
        The same data as dicts, lists, floats, ints, bools, strings and None.

    Raises:
        TypeError: If some value has no JSON form.
    """
    if isinstance(value, dict):
        return {str(key): to_jsonable(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(item) for item in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.generic):
        return to_jsonable(value.item())
    if isinstance(value, complex):
        return [value.real, value.imag]
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"{type(value).__name__} {value!r} in results meta is not JSON-able: "
                    "use numbers, strings, lists and dicts")
