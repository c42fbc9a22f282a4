"""Errors at the file's line: locating a dotted key in the text, checking values."""

from __future__ import annotations

import difflib
import math
import os
import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from vsc._labels import joint_label
from vsc.exceptions import (
    ScenarioError,
    StiffnessRangeError,
)

_HEADER = re.compile(r"^\s*\[\[?\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")


def _assignment(name: str) -> re.Pattern:
    """``name =`` at the start of a line (possibly dotted) or inside an inline table."""
    leaf = re.escape(name)
    return re.compile(rf"(^\s*(?:[\w\"'-]+\s*\.\s*)*|[{{,]\s*)[\"']?{leaf}[\"']?\s*=")


def _blocks(lines: list[str]) -> list[tuple[str, int, int, int]]:
    """Table blocks ``(header, occurrence, first line, last line)`` (1-based, inclusive).

    The top level is the block ``("", 0, 1, ...)``; ``occurrence`` counts repeated
    ``[[array]]`` headers from 0.
    """
    out = []
    seen: dict[str, int] = {}
    header, occurrence, first = "", 0, 1
    for number, line in enumerate(lines, start=1):
        found = _HEADER.match(line)
        if found:
            out.append((header, occurrence, first, number - 1))
            header = re.sub(r"\s+", "", found.group(1))
            occurrence = seen.get(header, 0)
            seen[header] = occurrence + 1
            first = number
    out.append((header, occurrence, first, len(lines)))
    return out


def _find_line(text: str | None, key: str) -> int | None:
    """Best-effort 1-based line of the dotted ``key`` (e.g. ``"references.q[1].order"``).

    The longest prefix of the key that names a table block (``[simulation]``, the second
    ``[[references.q]]``, ...) selects the block; in it the key's last component is looked
    for as an assignment (also inside inline tables), else the next component; without a
    matching block the last component is looked for anywhere.
    """
    if not text or not key:
        return None
    segments = []
    for part in key.split("."):
        found = re.fullmatch(r"([^\[\]]*)((?:\[\d+\])*)", part)
        if not found or not found.group(1):
            return None
        indices = re.findall(r"\[(\d+)\]", found.group(2))
        segments.append((found.group(1), int(indices[0]) if indices else None))
    lines = text.splitlines()
    blocks = _blocks(lines)
    for size in range(len(segments), -1, -1):
        header = ".".join(name for name, _ in segments[:size])
        index = segments[size - 1][1] if size else None
        matches = [b for b in blocks if b[0] == header]
        if not matches:
            continue
        if index is not None:
            matches = [b for b in matches if b[1] == index]
            if not matches:
                continue
        _, _, first, last = matches[0]
        rest = [name for name, _ in segments[size:]]
        if not rest:
            return first
        for name in (rest[-1], rest[0]):
            pattern = _assignment(name)
            for number in range(first, last + 1):
                if pattern.search(lines[number - 1]):
                    return number
        if size:
            return first
    pattern = _assignment(segments[-1][0])
    for number, line in enumerate(lines, start=1):
        if pattern.search(line):
            return number
    return None


# --------------------------------------------------------------------------------------
# Value checks.
# --------------------------------------------------------------------------------------


class _Checker:
    """Raises :class:`ScenarioError` for one file, with the key's line."""

    def __init__(self, path: str, text: str | None):
        self.path = path
        self.text = text

    def error(self, key: str | None, reason: str) -> ScenarioError:
        line = _find_line(self.text, key) if key else None
        return ScenarioError(self.path, reason, key=key, line=line)

    def keys(self, table: Mapping[str, Any], allowed: tuple[str, ...], where: str) -> None:
        for key in table:
            if key in allowed:
                continue
            dotted = f"{where}.{key}" if where else key
            near = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
            hint = f"did you mean {near[0]!r}? " if near else ""
            scope = f"[{where}]" if where else "the top level"
            raise self.error(dotted, f"unknown key {key!r}: {hint}valid keys in {scope} are "
                             f"{list(allowed)}")

    def table(self, data: Mapping[str, Any], key: str, where: str) -> dict[str, Any]:
        value = data.get(key, {})
        if not isinstance(value, Mapping):
            dotted = f"{where}.{key}" if where else key
            raise self.error(dotted, f"must be a table ([{dotted}]), got "
                             f"{type(value).__name__} {value!r}")
        return dict(value)

    def string(self, value: Any, key: str, choices: tuple[str, ...] | None = None) -> str:
        if not isinstance(value, str):
            valid = f"one of {list(choices)}" if choices else "a string"
            raise self.error(key, f"must be {valid}, got {type(value).__name__} {value!r}")
        if choices is not None and value not in choices:
            near = difflib.get_close_matches(value, choices, n=1, cutoff=0.6)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise self.error(key, f"{value!r} is not valid{hint}: must be one of "
                             f"{list(choices)}")
        return value

    def number(self, value: Any, key: str, positive: bool = False,
               nonnegative: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, f"must be a number, got {type(value).__name__} {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(key, f"{value!r} must be a finite number")
        if positive and not value > 0:
            raise self.error(key, f"{value!r} must be > 0")
        if nonnegative and not value >= 0:
            raise self.error(key, f"{value!r} must be >= 0")
        return value

    def numbers(self, value: Any, key: str, **kwargs: Any) -> float | list[float]:
        """A number or a non-empty list of numbers (per joint)."""
        if isinstance(value, list):
            if not value:
                raise self.error(key, "must be a number or a non-empty list of numbers")
            return [self.number(v, f"{key}", **kwargs) for v in value]
        return self.number(value, key, **kwargs)

    def boolean(self, value: Any, key: str) -> bool:
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false, got {type(value).__name__} "
                             f"{value!r}")
        return value


def _is_path(source: str) -> bool:
    return ("/" in source or os.sep in source or source.endswith((".urdf", ".toml"))
            or source.startswith("."))


def _message(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _joint_index(joint: Any, plant: Any) -> int | None:
    """The 0-based index of a joint given by index or by name (None if not found)."""
    if isinstance(joint, (int, np.integer)) and not isinstance(joint, bool):
        return int(joint)
    names = list(getattr(plant, "joint_names", ()) or ())
    return names.index(joint) if joint in names else None


def _range_label(exc: StiffnessRangeError, plant: Any) -> str:
    """The joint of a stiffness range error, named as the plots name it."""
    index = _joint_index(exc.joint, plant)
    names = list(getattr(plant, "joint_names", ()) or ())
    if index is None:
        return f"joint {exc.joint!r}"
    return joint_label(index, names[index] if index < len(names) else None)


def _range_reason(exc: StiffnessRangeError, plant: Any, what: str | None = None) -> str:
    """A stiffness range error's reason, the joint named as the plots name it."""
    label = _range_label(exc, plant)
    when = f" at t = {exc.time:.6g} s" if exc.time is not None else ""
    return (f"{label}: {what or exc.what} {exc.value:.6g} N m/rad{when} is outside the "
            f"range [{exc.low:.6g}, {exc.high:.6g}] N m/rad of the stiffness model "
            "(and must be > 0)")
