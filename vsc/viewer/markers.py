"""How a joint stiffness σ is drawn: the colour and radius of a sphere at the joint.

The joint stiffness σ = ∂φ/∂q (the controlled output of the paper, eqs. (3)–(4) and the
stiffness models of Sec. II) is mapped linearly over a range ``[low, high]`` in [N m/rad]:
``low`` (soft) is blue and small, ``high`` (stiff) is red and large. Values outside the range
are clipped to its ends.

Only *variable* joints (a stiffness input acts on them) are drawn that way. On a mixed arm
(:class:`vsc.stiffness.PerJointStiffness`) an *elastic* joint, a series-elastic spring of
fixed stiffness, gets a grey sphere of fixed size (:data:`ELASTIC_COLOR`), and a *rigid*
joint, no spring at all, a small dark cube (:data:`RIGID_COLOR`) instead of a sphere; the
colour range spans the variable joints' σ only (:data:`JOINT_KINDS`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vsc.exceptions import ParameterError

#: Colour of the softest joint, RGB in [0, 1] (blue).
SOFT_COLOR: tuple[float, float, float] = (0.12, 0.35, 0.95)
#: Colour of the stiffest joint, RGB in [0, 1] (red).
STIFF_COLOR: tuple[float, float, float] = (0.92, 0.10, 0.08)
#: Colour of an elastic (fixed-stiffness) joint's sphere, RGB in [0, 1] (neutral grey: no
#: colour of the blue-to-red map).
ELASTIC_COLOR: tuple[float, float, float] = (0.60, 0.60, 0.60)
#: Colour of a rigid joint's cube, RGB in [0, 1] (near black).
RIGID_COLOR: tuple[float, float, float] = (0.13, 0.13, 0.15)

#: The joint kinds drawn apart: "variable" (a sphere coloured and sized by σ), "elastic"
#: (a spring of fixed stiffness: a grey sphere of fixed size) and "rigid" (no spring: a
#: small dark cube, no sphere).
JOINT_KINDS: tuple[str, ...] = ("variable", "elastic", "rigid")


def _check_color(name: str, color: Sequence[float]) -> tuple[float, float, float]:
    arr = np.asarray(color, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr > 1):
        raise ParameterError(name, tuple(np.ravel(arr).tolist()), "an RGB triple in [0, 1]")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def check_joint_kinds(kinds: Any, n: int, name: str = "joint_kinds") -> tuple[str, ...]:
    """``kinds`` as a tuple of n entries of :data:`JOINT_KINDS` (None: all "variable").

    Args:
        kinds: One kind per joint, in q order, or None.
        n: Number of joints.
        name: The argument's name in the error.

    Raises:
        ParameterError: If it has another length than n or an unknown entry.
    """
    if kinds is None:
        return ("variable",) * n
    if isinstance(kinds, str) or not isinstance(kinds, (list, tuple)) or len(kinds) != n:
        raise ParameterError(name, kinds, f"a list of {n} joint kinds, each one of "
                             f"{', '.join(JOINT_KINDS)}")
    out = tuple(str(k) for k in kinds)
    for j, kind in enumerate(out):
        if kind not in JOINT_KINDS:
            raise ParameterError(f"{name}[{j}]", kind, "one of " + ", ".join(JOINT_KINDS))
    return out


@dataclass(frozen=True)
class StiffnessScale:
    """Linear map from joint stiffness to marker colour and radius.

    Attributes:
        low: Stiffness drawn softest (blue, smallest) in [N m/rad].
        high: Stiffness drawn stiffest (red, largest) in [N m/rad]; ``high > low``.
        radius_min: Marker radius at ``low`` in [m].
        radius_max: Marker radius at ``high`` in [m]; ``radius_max > radius_min > 0``.
        soft_color: RGB in [0, 1] at ``low``.
        stiff_color: RGB in [0, 1] at ``high``.
    """

    low: float
    high: float
    radius_min: float = 0.03
    radius_max: float = 0.08
    soft_color: tuple[float, float, float] = SOFT_COLOR
    stiff_color: tuple[float, float, float] = STIFF_COLOR

    def __post_init__(self) -> None:
        for name in ("low", "high", "radius_min", "radius_max"):
            value = float(getattr(self, name))
            if not np.isfinite(value):
                raise ParameterError(name, value, "a finite number")
            object.__setattr__(self, name, value)
        if not self.high > self.low:
            raise ParameterError("high", self.high, f"> low = {self.low:.6g} N m/rad")
        if not self.radius_min > 0:
            raise ParameterError("radius_min", self.radius_min, "> 0 m")
        if not self.radius_max > self.radius_min:
            raise ParameterError("radius_max", self.radius_max,
                                 f"> radius_min = {self.radius_min:.6g} m")
        object.__setattr__(self, "soft_color", _check_color("soft_color", self.soft_color))
        object.__setattr__(self, "stiff_color", _check_color("stiff_color", self.stiff_color))

    @classmethod
    def from_values(cls, *arrays: np.ndarray, radius_min: float = 0.03,
                    radius_max: float = 0.08) -> StiffnessScale:
        """The scale spanning the finite entries of the given stiffness arrays.

        A constant stiffness (all entries equal) gets a range of ±10 % (at least ±1 N m/rad)
        around its value so that the map stays defined.

        Args:
            *arrays: Stiffness values in [N m/rad] of any shape; NaN entries are ignored.
            radius_min: Marker radius at the softest value in [m].
            radius_max: Marker radius at the stiffest value in [m].

        Returns:
            The scale.

        Raises:
            ParameterError: If no array has a finite entry.
        """
        values = np.concatenate([np.ravel(np.asarray(a, dtype=float)) for a in arrays]
                                if arrays else [np.empty(0)])
        values = values[np.isfinite(values)]
        if values.size == 0:
            raise ParameterError("stiffness", "no finite values",
                                 "at least one finite stiffness in [N m/rad]")
        low, high = float(values.min()), float(values.max())
        if high - low <= 1e-12 * max(1.0, abs(high)):
            pad = max(0.1 * abs(high), 1.0)
            low, high = low - pad, high + pad
        return cls(low, high, radius_min=radius_min, radius_max=radius_max)

    def fraction(self, k: np.ndarray | float) -> np.ndarray:
        """Position of ``k`` in the range: 0 at ``low``, 1 at ``high``, clipped to [0, 1].

        Args:
            k: Stiffness in [N m/rad], any shape; NaN maps to 0 (drawn soft).

        Returns:
            Array of the shape of ``k``.
        """
        k = np.asarray(k, dtype=float)
        x = (k - self.low) / (self.high - self.low)
        return np.clip(np.nan_to_num(x, nan=0.0), 0.0, 1.0)

    def color(self, k: np.ndarray | float) -> np.ndarray:
        """Marker colour of stiffness ``k``: linear from blue (soft) to red (stiff).

        Args:
            k: Stiffness in [N m/rad], shape ``S``.

        Returns:
            RGB in [0, 1], shape ``S + (3,)``. Its red channel grows and its blue channel
            shrinks monotonically with ``k``.
        """
        x = self.fraction(k)[..., None]
        soft = np.asarray(self.soft_color)
        stiff = np.asarray(self.stiff_color)
        return soft + x * (stiff - soft)

    def radius(self, k: np.ndarray | float) -> np.ndarray:
        """Marker radius of stiffness ``k`` in [m], linear from ``radius_min`` to ``radius_max``.

        Args:
            k: Stiffness in [N m/rad], any shape.

        Returns:
            Radii in [m], shape of ``k``.
        """
        return self.radius_min + self.fraction(k) * (self.radius_max - self.radius_min)

    def hex_color(self, k: float) -> int:
        """Marker colour of a scalar stiffness as a 0xRRGGBB integer (three.js style)."""
        r, g, b = (int(round(255 * c)) for c in self.color(float(k)))
        return (r << 16) | (g << 8) | b

    def css_gradient(self) -> str:
        """A CSS ``linear-gradient`` from the soft to the stiff colour (for HTML legends)."""
        stops = []
        for x in np.linspace(0.0, 1.0, 5):
            k = self.low + x * (self.high - self.low)
            r, g, b = (int(round(255 * c)) for c in self.color(k))
            stops.append(f"rgb({r},{g},{b}) {100 * x:.0f}%")
        return "linear-gradient(to right, " + ", ".join(stops) + ")"
