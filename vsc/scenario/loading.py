"""Reading a scenario file (or a bundled scenario by name) into a :class:`Scenario`."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from vsc.exceptions import (
    ScenarioError,
)
from vsc.scenario.catalogue import bundled_scenario_path, bundled_scenarios
from vsc.scenario.checker import _is_path
from vsc.scenario.scenario import Scenario


def load_scenario(path_or_name: str | os.PathLike) -> Scenario:
    """Read and check a scenario file, or a bundled scenario by name.

    Args:
        path_or_name: A ``.toml`` file, or the name of a bundled scenario (``"fig2"``,
            ``"fig2_sampled"``, ``"fig2_baseline"``, ``"panda"``, ``"antagonistic"``;
            see :func:`bundled_scenarios`).

    Returns:
        The scenario.

    Raises:
        ScenarioError: If the file does not exist and is no bundled name, cannot be read,
            is not valid TOML (with the line), or has an unknown key (with the nearest
            valid key), a missing key or an invalid value (with the dotted key and line).
    """
    if not isinstance(path_or_name, (str, os.PathLike)):
        raise ScenarioError(repr(path_or_name), "not a scenario: give a scenario .toml file or "
                            f"a bundled scenario name ({sorted(bundled_scenarios())})")
    path = Path(path_or_name)
    if not path.is_file():
        text_name = os.fspath(path_or_name)
        if _is_path(text_name) or path.suffix:
            if path.exists():
                raise ScenarioError(path, "not a file: give a scenario .toml file")
            raise ScenarioError(path, "no such file: give a scenario .toml file or a bundled "
                                f"scenario name ({sorted(bundled_scenarios())})")
        path = bundled_scenario_path(text_name)
    text, data = read_toml_file(path)
    return Scenario.from_dict(data, path, text)


def read_toml_file(path: Path) -> tuple[str, dict[str, Any]]:
    """The text and the table of a TOML file (a scenario, a study, ...).

    Args:
        path: The file.

    Returns:
        ``(text, data)``: the file's text (for line numbers in later errors) and its table.

    Raises:
        ScenarioError: If the file cannot be read or is not TOML (with the line).
    """
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(path, f"cannot be read: {exc}") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        found = re.search(r"line (\d+)", str(exc))
        line = int(found.group(1)) if found else None
        raise ScenarioError(path, f"invalid TOML: {exc}", line=line) from exc
    return text, data
