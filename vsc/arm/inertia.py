"""Physical validity of a URDF's masses and inertias, and of the arm's mass matrix M(q)."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from vsc.exceptions import InvalidInertiaError

#: Relative tolerance on the principal moments (eigenvalues >= 0, triangle inequality):
#: URDF exporters round, and a slender rod (I1 = 0, I2 = I3) is on the boundary.
_INERTIA_RTOL = 1e-6
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
#: Where each key sits in the 3×3 rotational inertia.
_INERTIA_INDEX = {"ixx": (0, 0), "ixy": (0, 1), "ixz": (0, 2), "iyy": (1, 1),
                  "iyz": (1, 2), "izz": (2, 2)}
#: Position limits of at least this magnitude [rad or m] are read as "unbounded".
_UNBOUNDED_POSITION = 1e6


def _number(path: Path, link: str, what: str, text: str | None) -> None:
    try:
        float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InvalidInertiaError(path, link, f"{what} {text!r} is not a number: give a "
                                  "finite number") from None


def check_inertial_numbers(root: ET.Element, path: Path) -> None:
    """Refuse an ``<inertial>`` whose mass or inertia attributes are missing or no numbers.

    yourdfpy fills a missing attribute with a default (``ixx``/``iyy``/``izz`` = 1 kg m²,
    the others 0, a ``<mass>`` without ``value`` = 0 kg) and fails on a non-number without
    saying where, so this one check reads the attributes as written, before yourdfpy.

    Args:
        root: The URDF's ``<robot>`` element.
        path: The URDF file (for the error).

    Raises:
        InvalidInertiaError: Naming the link and the attribute.
    """
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        name = link.get("name", "?")
        mass = inertial.find("mass")
        if mass is not None:
            _number(path, name, "mass", mass.get("value"))
        inertia = inertial.find("inertia")
        if inertia is not None:
            for key in _INERTIA_KEYS:
                _number(path, name, f"inertia {key}", inertia.get(key))


def _check_inertial(path: Path, link: str, mass: float | None, tensor: Any) -> None:
    if mass is None:
        raise InvalidInertiaError(path, link, "its <inertial> has no <mass value=...>: "
                                  "give a mass >= 0 [kg]")
    if not math.isfinite(mass):
        raise InvalidInertiaError(path, link, f"mass '{mass}' is not finite: give a finite "
                                  "number")
    if mass < 0.0:
        raise InvalidInertiaError(path, link, f"mass {mass:g} kg is negative: a mass "
                                  "must be >= 0 kg")
    if tensor is None:
        raise InvalidInertiaError(path, link, "its <inertial> has no <inertia .../>: "
                                  f"give {', '.join(_INERTIA_KEYS)} [kg m^2]")
    tensor = np.asarray(tensor, dtype=float)
    for key, index in _INERTIA_INDEX.items():
        if not math.isfinite(tensor[index]):
            raise InvalidInertiaError(path, link, f"inertia {key} '{tensor[index]}' is not "
                                      "finite: give a finite number")
    moments = np.linalg.eigvalsh(tensor)
    tol = _INERTIA_RTOL * float(np.max(np.abs(moments)))
    shown = ", ".join(f"{m:.6g}" for m in moments)
    if moments[0] < -tol:
        raise InvalidInertiaError(path, link, f"inertia is not positive semi-definite "
                                  f"(principal moments {shown} kg m^2): every principal "
                                  "moment must be >= 0")
    if moments[0] + moments[1] < moments[2] - tol:
        raise InvalidInertiaError(path, link, f"principal moments {shown} kg m^2 break "
                                  "the triangle inequality: I1 + I2 >= I3 must hold for "
                                  "a real body")
    if mass == 0.0 and moments[2] > 0.0:
        raise InvalidInertiaError(path, link, f"mass 0 kg with principal moments {shown} "
                                  "kg m^2: a massless link has no rotational inertia "
                                  "(give it a mass > 0, or zero inertia)")


def check_inertials(links: Sequence[Any], path: Path) -> None:
    """Refuse a link whose ``<inertial>`` is not physical, read from yourdfpy's links.

    Valid: mass >= 0 and finite; the rotational inertia about the centre of mass
    symmetric positive semi-definite with principal moments I1 <= I2 <= I3 satisfying
    I1 + I2 >= I3 (triangle inequality); a massless link has no rotational inertia.

    Args:
        links: ``yourdfpy.Link`` objects (``name``, ``inertial.mass`` in [kg],
            ``inertial.inertia`` a 3×3 array in [kg m²]).
        path: The URDF file (for the error).

    Raises:
        InvalidInertiaError: Naming the first invalid link.
    """
    for link in links:
        if link.inertial is not None:
            _check_inertial(path, link.name, link.inertial.mass, link.inertial.inertia)


def check_mass_matrix(model: pin.Model, joint_child: Mapping[str, str], path: Path) -> None:
    """Refuse an arm whose joint-space inertia matrix M(q) is singular.

    A joint that moves no mass (its child link and everything it carries are massless)
    makes M(q) singular at every q; other singular arrangements are found by evaluating
    M at the neutral configuration and at a few fixed configurations within the limits.

    Args:
        model: The arm's model (locked joints removed).
        joint_child: Joint name → its child link (for the error).
        path: The URDF file (for the error).

    Raises:
        InvalidInertiaError: Naming the joint's child link.
    """
    def child_link(jid: int) -> str:
        name = model.names[jid]
        return joint_child.get(name, name)

    for jid in range(1, model.njoints):
        if sum(model.inertias[k].mass for k in model.subtrees[jid]) <= 0.0:
            raise InvalidInertiaError(
                path, child_link(jid),
                f"joint {model.names[jid]!r} moves no mass (this link and every link it "
                "carries have mass 0 kg), so the mass matrix M(q) is singular: give it (or "
                "a link it carries) a mass > 0 kg and a valid inertia")
    for q in _test_configurations(model):
        M = np.array(pin.crba(model, model.createData(), q))
        M = np.triu(M) + np.triu(M, 1).T
        if not np.all(np.isfinite(M)):
            raise InvalidInertiaError(path, child_link(1), "the mass matrix M(q) has "
                                      "non-finite entries: check the links' <origin> and "
                                      "<inertial> values")
        values, vectors = np.linalg.eigh(M)
        if values[0] <= 1e-12 * max(float(values[-1]), 1e-300):
            jid = int(np.argmax(np.abs(vectors[:, 0]))) + 1 if model.nv else 1
            with np.printoptions(precision=4):
                raise InvalidInertiaError(
                    path, child_link(jid),
                    f"the mass matrix M(q) is singular (or numerically so) at q = {q}: "
                    f"eigenvalues from {values[0]:.3g} to {values[-1]:.3g}; joint "
                    f"{model.names[jid]!r} moves (almost) no inertia about its axis compared "
                    "with the others: give the links it moves mass and rotational inertia")


def _test_configurations(model: pin.Model) -> list[np.ndarray]:
    """The neutral configuration (clipped to the limits) and 3 seeded ones within them."""
    rng = np.random.default_rng(20080519)
    low, high = model.lowerPositionLimit, model.upperPositionLimit
    lo = np.where(np.isfinite(low) & (np.abs(low) < _UNBOUNDED_POSITION), low, -math.pi)
    hi = np.where(np.isfinite(high) & (np.abs(high) < _UNBOUNDED_POSITION), high, math.pi)
    hi = np.maximum(lo, hi)
    configurations = [np.clip(pin.neutral(model), lo, hi)]
    configurations += [rng.uniform(lo, hi) for _ in range(3)]
    return configurations
