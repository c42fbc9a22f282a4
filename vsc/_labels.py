"""How vsc names a joint to people: in plot legends and in error messages alike."""

from __future__ import annotations

import re


def joint_label(index: int, name: str | None = None) -> str:
    """The label of a joint: its 1-based number and, if it has one, its own name.

    Args:
        index: The joint's 0-based index in q.
        name: Its name in the URDF (None or "" if unknown). A name that only repeats the
            number (``joint3``, ``Joint_3``) is left out.

    Returns:
        ``"joint 3 (panda_joint3)"``, or ``"joint 3"``.
    """
    number = f"joint {int(index) + 1}"
    if not name or re.sub(r"[^a-z0-9]", "", str(name).lower()) == f"joint{int(index) + 1}":
        return number
    return f"{number} ({name})"
