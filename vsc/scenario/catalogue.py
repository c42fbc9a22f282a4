"""The scenarios that ship with vsc (``vsc/scenarios/*.toml``), by name."""

from __future__ import annotations

import difflib
import importlib.resources
from pathlib import Path

from vsc.exceptions import (
    ScenarioError,
)


def _bundled_dir() -> Path:
    return Path(str(importlib.resources.files("vsc.scenarios")))


def bundled_scenarios() -> dict[str, Path]:
    """The scenarios that ship with vsc.

    Returns:
        ``{name: path}`` of every ``vsc/scenarios/*.toml``, sorted by name.
    """
    folder = _bundled_dir()
    return {p.stem: p for p in sorted(folder.glob("*.toml"))}


def bundled_scenario_path(name: str) -> Path:
    """The file of the bundled scenario ``name``.

    Args:
        name: A bundled scenario's name, e.g. ``"fig2"``.

    Returns:
        Its path.

    Raises:
        ScenarioError: If there is no such bundled scenario (the error lists them).
    """
    known = bundled_scenarios()
    if name not in known:
        near = difflib.get_close_matches(name, list(known), n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise ScenarioError(name, f"no such file or bundled scenario{hint}: bundled "
                            f"scenarios are {sorted(known)}")
    return known[name]
