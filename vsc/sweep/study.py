"""Study files: a base scenario, axes over its keys, repeats and the metrics to keep.

A study is a TOML file read by :func:`load_study` (or a bundled study by name, see
:func:`bundled_studies`); :meth:`Study.runs` lists its runs (the product of the list and
grid axes, times the jointly drawn samples of the sampled axes, times the repeats) and
:meth:`Study.scenario_data` gives the scenario table of one run. Every run's scenario is
checked with :meth:`vsc.scenario.Scenario.from_dict` by :meth:`Study.validate` before
anything is simulated. The schema (every key, its type, default and units) is in
docs/studies.md.

Dotted keys
-----------
An axis (or a ``[set]`` entry) names a scenario key by its dotted path: table names joined
by ``.`` (``simulation.control_period``, ``plant.motor_inertia``, ``controller.type``) and
list items by a zero-based index in brackets (``references.k[0].amplitude`` is the
``amplitude`` of the first ``[[references.k]]`` table, ``references.q[1].terms[0].end``
the first term of the second one; ``plant.motor_inertia[1]`` the second item of a per-joint
list). An index needs the base scenario to hold a list long enough there; a missing table
on the way is created (``plant.link_mass`` on a scenario without ``[plant]``). The value
replaces what the base scenario has at that key, so an axis over a whole table
(``controller = [{type = "dynamic_fl", gains = "paper"}, {type = "motor_pd"}]``) swaps
the table.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import hashlib
import importlib.resources
import itertools
import json
import math
import os
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vsc.exceptions import ScenarioError
from vsc.scenario import Scenario, load_scenario, read_toml_file

__all__ = [
    "AXIS_METHODS",
    "CHECK_LIMIT",
    "MAX_RUNS",
    "METRICS",
    "METRIC_UNITS",
    "Axis",
    "RunSpec",
    "Study",
    "bundled_studies",
    "bundled_study_path",
    "column_name",
    "get_path",
    "load_study",
    "parse_path",
    "scenario_files",
    "set_path",
]

#: Metrics a study can keep (``[metrics] keep``); see :mod:`vsc.sweep.metrics`.
METRICS: tuple[str, ...] = (
    "q_max", "q_rms", "k_max", "k_rms", "q_settled", "k_settled", "saturation",
    "wall_time", "run_time", "cpu_time", "compile_time",
)
#: Unit of each metric column ("1": a fraction); see :mod:`vsc.sweep.metrics`.
METRIC_UNITS: dict[str, str] = {
    "q_max": "rad", "q_rms": "rad", "q_settled": "rad", "k_max": "N m/rad",
    "k_rms": "N m/rad", "k_settled": "N m/rad", "saturation": "1", "wall_time": "s",
    "run_time": "s", "cpu_time": "s", "compile_time": "s",
}
#: Most runs a study may have (axis sizes × samples × repeats); a larger study is refused
#: when it is read, before any value is generated.
MAX_RUNS = 10_000_000
#: Most scenarios :meth:`Study.validate` builds for the combinations of axis values (each
#: costs a few ms); past it, each axis value is checked on its own (see docs/studies.md).
CHECK_LIMIT = 1000
#: Columns of every row (an axis column may not take these names).
ROW_COLUMNS: tuple[str, ...] = (
    "run_id", "run", "repeat", "seed", "controller", "controller_label", "status",
    "diverged", "diverged_time", "error", "worker", "vsc_version")
#: ``method`` values of a sampled axis.
AXIS_METHODS: tuple[str, ...] = ("random", "lhs")
#: ``scale`` values of a grid or sampled axis.
AXIS_SCALES: tuple[str, ...] = ("linear", "log")

_TOP_KEYS = ("name", "description", "scenario", "repeats", "seed", "seed_key", "set", "axes",
             "metrics")
_METRIC_KEYS = ("keep", "settling_time")
_LIST_KEYS = ("values", "labels")
_GRID_KEYS = ("start", "stop", "num", "scale")
_SAMPLE_KEYS = ("low", "high", "samples", "method", "scale")
_SPEC_KEYS = tuple(dict.fromkeys(_LIST_KEYS + _GRID_KEYS + _SAMPLE_KEYS))
_PART = re.compile(r"([A-Za-z_][\w-]*)((?:\[\d+\])*)")


# --------------------------------------------------------------------------------------
# Dotted paths.
# --------------------------------------------------------------------------------------


def parse_path(key: str) -> tuple[str | int, ...]:
    """Split a dotted key into table names (str) and list indices (int).

    Args:
        key: E.g. ``"references.k[0].amplitude"``.

    Returns:
        E.g. ``("references", "k", 0, "amplitude")``.

    Raises:
        ValueError: If the key is not of the form ``name(.name|[index])*``.
    """
    if not isinstance(key, str) or not key:
        raise ValueError(f"{key!r} is not a dotted key")
    out: list[str | int] = []
    for part in key.split("."):
        found = _PART.fullmatch(part)
        if not found:
            raise ValueError(f"{key!r} is not a dotted key: {part!r} must be a name "
                             "(letters, digits, _ -) optionally followed by [index]")
        out.append(found.group(1))
        out.extend(int(i) for i in re.findall(r"\[(\d+)\]", found.group(2)))
    return tuple(out)


def _show(path: tuple[str | int, ...]) -> str:
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (("." if text else "") + part)
    return text


def column_name(key: str) -> str:
    """The table column of an axis: its dotted key with ``.`` and ``[i]`` as ``__``.

    ``plant.link_mass`` -> ``plant__link_mass``, ``references.k[0].amplitude`` ->
    ``references__k__0__amplitude``, ``-`` -> ``_``: names that pandas attribute access
    (``df.plant__link_mass``) and ``DataFrame.query`` accept. The schema metadata maps each
    column back to its key (docs/studies.md).

    Raises:
        ValueError: If the key is not a dotted key (see :func:`parse_path`).
    """
    return "__".join(str(part) for part in parse_path(key)).replace("-", "_")


def get_path(data: Mapping[str, Any], path: tuple[str | int, ...]) -> Any:
    """The value at ``path`` in a nested table (KeyError/IndexError if absent)."""
    value: Any = data
    for part in path:
        value = value[part]
    return value


def set_path(data: dict[str, Any], path: tuple[str | int, ...], value: Any) -> None:
    """Put ``value`` at ``path`` in a nested table, creating missing tables on the way.

    Args:
        data: The table (modified in place).
        path: From :func:`parse_path`.
        value: The new value (deep-copied).

    Raises:
        ValueError: If an index meets something that is not a list, or is out of range,
            or a name meets something that is not a table.
    """
    node: Any = data
    for i, part in enumerate(path):
        last = i == len(path) - 1
        where = _show(path[:i]) or "the top level"
        if isinstance(part, int):
            if not isinstance(node, list):
                raise ValueError(f"{where} is {_kind(node)}, not a list: {_show(path)} cannot "
                                 f"index it (drop the [{part}])")
            if part >= len(node):
                raise ValueError(f"index {part} is out of range: {where} has {len(node)} "
                                 f"item(s) (indices 0..{len(node) - 1})")
        elif not isinstance(node, dict):
            raise ValueError(f"{where} is {_kind(node)}, not a table: {_show(path)} cannot "
                             f"name a key {part!r} in it")
        if last:
            node[part] = copy.deepcopy(value)
        else:
            if isinstance(part, str) and part not in node:
                node[part] = [] if isinstance(path[i + 1], int) else {}
            node = node[part]


def _kind(value: Any) -> str:
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    return f"{type(value).__name__} {value!r}"


# --------------------------------------------------------------------------------------
# Line numbers in the study file.
# --------------------------------------------------------------------------------------


def _key_line(text: str | None, section: str, key: str | None = None) -> int | None:
    """1-based line of ``key`` (quoted or bare) in ``[section]``, else of the header."""
    if not text:
        return None
    lines = text.splitlines()
    header = re.compile(rf"^\s*\[\s*{re.escape(section)}(\s*\]|\.)") if section else None
    inside = section == ""
    first = None
    for number, line in enumerate(lines, start=1):
        stripped = line.strip()
        if stripped.startswith("["):
            inside = bool(header and header.match(line))
            if inside and first is None:
                first = number
            continue
        if not inside or key is None:
            continue
        escaped = re.escape(key)
        if re.match(rf"^\s*(\"{escaped}\"|'{escaped}'|{escaped})\s*=", line):
            return number
    if section == "" or key is None:
        return first
    # A key given as "section.key = ..." at the top level.
    for number, line in enumerate(lines, start=1):
        if re.match(rf"^\s*{re.escape(section)}\s*\.\s*[\"']?{re.escape(key)}[\"']?\s*=",
                    line):
            return number
    return first


# --------------------------------------------------------------------------------------
# Axes.
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Axis:
    """One axis of a study: a scenario key and its values (or how to draw them).

    Attributes:
        key: The dotted scenario key, e.g. ``"simulation.control_period"``.
        path: ``parse_path(key)``.
        kind: ``"list"`` (values given), ``"grid"`` (``start``/``stop``/``num``) or
            ``"sample"`` (``low``/``high``/``samples``, drawn jointly with the other
            sampled axes).
        values: The values of a list or grid axis (empty for a sampled axis).
        labels: The label of each list value (given, or made for tables and lists: the
            table's ``type`` where it tells the values apart, else its JSON), or empty.
        low: Lower end of a sampled axis.
        high: Upper end of a sampled axis.
        samples: Number of samples of a sampled axis.
        method: ``"random"`` (independent uniform) or ``"lhs"`` (Latin hypercube).
        scale: ``"linear"`` or ``"log"`` (grid points / samples uniform in log).
        line: The line of the axis in the study file, if known.
    """

    key: str
    path: tuple[str | int, ...]
    kind: str
    values: tuple[Any, ...] = ()
    labels: tuple[Any, ...] = ()
    low: float = math.nan
    high: float = math.nan
    samples: int = 0
    method: str = ""
    scale: str = "linear"
    line: int | None = None

    @property
    def column(self) -> str:
        """The axis's column in the table (:func:`column_name` of its key)."""
        return column_name(self.key)

    @property
    def size(self) -> int:
        """Number of values (samples for a sampled axis)."""
        return self.samples if self.kind == "sample" else len(self.values)

    def label(self, index: int) -> Any:
        """The column value of list value ``index`` (the value itself for scalars)."""
        if self.labels:
            return self.labels[index]
        return self.values[index]

    @property
    def tabular(self) -> bool:
        """Whether its values are tables or lists (its rows get a ``<key>_label`` column)."""
        return any(isinstance(v, (Mapping, list)) for v in self.values)

    @property
    def label_column(self) -> str:
        """The column of the labels of a tabular axis: ``<column>_label``."""
        return f"{self.column}_label"

    def column_value(self, index: int) -> Any:
        """The ``<key>`` column value of list value ``index``.

        A table's ``type`` (or its JSON if it has none), a list's JSON; scalars as they
        are (or their label, when labels are given).
        """
        value = self.values[index]
        if isinstance(value, Mapping):
            kind = value.get("type")
            return kind if isinstance(kind, str) else _canonical(value)
        if isinstance(value, list):
            return json.dumps(value)
        return self.label(index)


def _axis_label(value: Any, key: str) -> Any:
    if isinstance(value, Mapping):
        kind = value.get("type")
        return kind if isinstance(kind, str) else json.dumps(value, sort_keys=True)
    if isinstance(value, list):
        return json.dumps(value)
    return value


class _StudyChecker:
    def __init__(self, path: str, text: str | None):
        self.path = path
        self.text = text

    def error(self, reason: str, section: str = "", key: str | None = None,
              dotted: str | None = None) -> ScenarioError:
        line = _key_line(self.text, section, key)
        if dotted is None:
            dotted = (f"{section}.{key}" if section and key else section or key)
        return ScenarioError(self.path, reason, key=dotted, line=line)

    def keys(self, table: Mapping[str, Any], allowed: tuple[str, ...], section: str,
             key: str | None = None) -> None:
        for name in table:
            if name in allowed:
                continue
            near = difflib.get_close_matches(name, allowed, n=1, cutoff=0.6)
            hint = f"did you mean {near[0]!r}? " if near else ""
            where = (f"axis {key!r}" if key else f"[{section}]" if section
                     else "the top level of a study")
            raise self.error(f"unknown key {name!r}: {hint}valid keys in {where} are "
                             f"{list(allowed)}", section, key or name,
                             dotted=(f"{section}.{key}.{name}" if key else
                                     f"{section}.{name}" if section else name))


def _flatten(table: Mapping[str, Any], prefix: str = "") -> Iterator[tuple[str, Any]]:
    """Dotted keys of an ``[axes]``/``[set]`` table (bare dotted TOML keys nest tables)."""
    for name, value in table.items():
        key = f"{prefix}.{name}" if prefix else name
        if isinstance(value, Mapping) and value and not set(value) & set(_SPEC_KEYS):
            yield from _flatten(value, key)
        else:
            yield key, value


def _number(check: _StudyChecker, value: Any, key: str, name: str,
            integer: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise check.error(f"{name} must be a number, got {type(value).__name__} {value!r}",
                          "axes", key, dotted=f"axes.{key}.{name}")
    if integer and not (isinstance(value, int) and value >= 1):
        raise check.error(f"{name} = {value!r} must be a whole number >= 1", "axes", key,
                          dotted=f"axes.{key}.{name}")
    if integer and value > MAX_RUNS:
        raise check.error(f"{name} = {value!r} is more than the {MAX_RUNS} runs a study may "
                          "have (vsc.sweep.MAX_RUNS)", "axes", key,
                          dotted=f"axes.{key}.{name}")
    if not math.isfinite(value):
        raise check.error(f"{name} = {value!r} must be finite", "axes", key,
                          dotted=f"axes.{key}.{name}")
    return value


def _place(check: _StudyChecker, data: dict[str, Any], key: str, value: Any,
           section: str) -> None:
    """Put ``value`` at the dotted ``key`` of a scenario table (an error at the key's line)."""
    try:
        set_path(data, parse_path(key), value)
    except ValueError as exc:
        raise check.error(f"{exc}", section, key) from None


def _check_header(check: _StudyChecker, data: Mapping[str, Any],
                  path: str | os.PathLike | None) -> tuple:
    """A study's name, description, base scenario, repeats, seed and seed_key, checked."""
    base_dir = Path(path).resolve().parent if path is not None else Path.cwd()
    default_name = Path(path).stem if path is not None else "study"
    name = data.get("name", default_name)
    if not isinstance(name, str) or not re.fullmatch(r"[\w.+-]+", name):
        raise check.error(f"name = {name!r} must be a non-empty name of letters, digits "
                          "and _ . + - (it names the output folder)", "", "name")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise check.error(f"description must be a string, got {description!r}", "",
                          "description")
    if "scenario" not in data:
        raise check.error("missing key 'scenario': a bundled scenario name (see `vsc "
                          "scenarios`) or a scenario .toml path (relative to the study)")
    source = data["scenario"]
    if not isinstance(source, str):
        raise check.error(f"scenario must be a string, got {source!r}", "", "scenario")
    candidate = base_dir / source
    try:
        scenario = load_scenario(candidate if candidate.is_file() else source)
    except ScenarioError as exc:
        raise check.error(f"base scenario: {exc}", "", "scenario") from exc
    repeats = data.get("repeats", 1)
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise check.error(f"repeats = {repeats!r} must be a whole number >= 1", "",
                          "repeats")
    if repeats > MAX_RUNS:
        raise check.error(f"repeats = {repeats!r} is more than the {MAX_RUNS} runs a "
                          "study may have (vsc.sweep.MAX_RUNS)", "", "repeats")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise check.error(f"seed = {seed!r} must be a whole number >= 0", "", "seed")
    seed_key = data.get("seed_key")
    if seed_key is not None:
        try:
            parse_path(seed_key)
        except ValueError as exc:
            raise check.error(str(exc), "", "seed_key") from None
    return name, description, scenario, repeats, seed, seed_key


def _check_set(check: _StudyChecker, data: Mapping[str, Any]) -> dict[str, Any]:
    """The ``[set]`` table as flat dotted keys, checked."""
    set_table = data.get("set", {})
    if not isinstance(set_table, Mapping):
        raise check.error(f"[set] must be a table of dotted keys, got {set_table!r}", "set")
    fixed = dict(_flatten(set_table))
    for key in fixed:
        try:
            parse_path(key)
        except ValueError as exc:
            raise check.error(str(exc), "set", key) from None
    return fixed


def _check_axes(check: _StudyChecker, data: Mapping[str, Any], fixed: dict[str, Any],
                seed_key: str | None, repeats: int) -> list[Axis]:
    """The ``[axes]`` table: each axis, their overlaps, the run count and the columns."""
    axes_table = data.get("axes", {})
    if not isinstance(axes_table, Mapping):
        raise check.error(f"[axes] must be a table of dotted keys, got {axes_table!r}",
                          "axes")
    axes = [_parse_axis(check, key, spec) for key, spec in _flatten(axes_table)]
    for axis in axes:
        if axis.key in fixed:
            raise check.error(f"{axis.key!r} is both an axis and in [set]: keep one",
                              "axes", axis.key)
        if seed_key is not None and axis.key == seed_key:
            raise check.error(f"{axis.key!r} is the seed_key: it cannot be an axis too",
                              "axes", axis.key)
    for a, b in itertools.combinations(axes, 2):
        shorter, longer = sorted((a.path, b.path), key=len)
        if longer[:len(shorter)] == shorter:
            raise check.error(f"axes {a.key!r} and {b.key!r} overlap (one is inside the "
                              "other)", "axes", b.key)
    sampled = [a for a in axes if a.kind == "sample"]
    if len({a.samples for a in sampled}) > 1:
        counts = {a.key: a.samples for a in sampled}
        raise check.error(f"sampled axes are drawn jointly and need the same number of "
                          f"samples, got {counts}", "axes", sampled[-1].key)
    count = _run_count(axes, repeats)
    if count > MAX_RUNS:
        sizes = " x ".join(f"{a.size} ({a.key})" for a in axes
                           if a.kind != "sample" or a is sampled[0])
        raise check.error(f"the study has {count} runs ({sizes or '1'} x {repeats} "
                          f"repeats), more than the {MAX_RUNS} a study may have "
                          "(vsc.sweep.MAX_RUNS): split it into several studies", "axes"
                          if axes else "", None if axes else "repeats")
    columns: dict[str, str] = {}
    for axis in axes:
        if axis.key == "controller":  # its column is the row's controller type
            continue
        column = axis.column
        if column in ROW_COLUMNS or column in METRICS or column in columns:
            other = columns.get(column, "a column of every row")
            raise check.error(f"axis {axis.key!r} would be the column {column!r}, which "
                              f"is {other if other.startswith('a ') else repr(other)}: "
                              "rename one", "axes", axis.key)
        columns[column] = axis.key
    return axes


def _check_metrics(check: _StudyChecker, data: Mapping[str, Any]
                   ) -> tuple[tuple[str, ...], float | None]:
    """The ``[metrics]`` table: the metrics kept and the settling time [s] (None: default)."""
    metrics_t = data.get("metrics", {})
    if not isinstance(metrics_t, Mapping):
        raise check.error(f"[metrics] must be a table, got {metrics_t!r}", "metrics")
    check.keys(metrics_t, _METRIC_KEYS, "metrics")
    keep = metrics_t.get("keep", list(METRICS))
    if not isinstance(keep, list) or not all(isinstance(k, str) for k in keep):
        raise check.error(f"keep must be a list of metric names, got {keep!r}", "metrics",
                          "keep")
    for metric in keep:
        if metric not in METRICS:
            near = difflib.get_close_matches(metric, METRICS, n=1, cutoff=0.6)
            hint = f"did you mean {near[0]!r}? " if near else ""
            raise check.error(f"unknown metric {metric!r}: {hint}metrics are "
                              f"{list(METRICS)}", "metrics", "keep")
    settling = metrics_t.get("settling_time")
    if settling is not None and (isinstance(settling, bool)
                                 or not isinstance(settling, (int, float))
                                 or not math.isfinite(settling) or settling < 0):
        raise check.error(f"settling_time = {settling!r} must be a number >= 0 [s]",
                          "metrics", "settling_time")
    return tuple(dict.fromkeys(keep)), None if settling is None else float(settling)



def _parse_axis(check: _StudyChecker, key: str, spec: Any) -> Axis:
    line = _key_line(check.text, "axes", key)
    try:
        path = parse_path(key)
    except ValueError as exc:
        raise check.error(str(exc), "axes", key, dotted=f"axes.{key}") from None
    if isinstance(spec, list):
        spec = {"values": spec}
    if not isinstance(spec, Mapping):
        raise check.error(f"must be a list of values, a grid {{start, stop, num}} or samples "
                          f"{{low, high, samples, method}}, got {type(spec).__name__} "
                          f"{spec!r}", "axes", key, dotted=f"axes.{key}")
    spec = dict(spec)
    scale = spec.get("scale", "linear")
    if scale not in AXIS_SCALES:
        raise check.error(f"scale = {scale!r} must be one of {list(AXIS_SCALES)}", "axes", key,
                          dotted=f"axes.{key}.scale")
    if "values" in spec:
        return _list_axis(check, key, path, spec, line)
    if "start" in spec or "stop" in spec or "num" in spec:
        return _grid_axis(check, key, path, spec, scale, line)
    if "low" in spec or "high" in spec or "samples" in spec:
        return _sample_axis(check, key, path, spec, scale, line)
    near = difflib.get_close_matches(next(iter(spec), ""), _SPEC_KEYS, n=1, cutoff=0.6)
    hint = f" (did you mean {near[0]!r}?)" if near else ""
    raise check.error(f"an axis table needs values, or start/stop/num (a grid), or "
                      f"low/high/samples (random or lhs samples); got keys {list(spec)}{hint}",
                      "axes", key, dotted=f"axes.{key}")


def _list_axis(check: _StudyChecker, key: str, path: Any, spec: dict[str, Any],
               line: int | None) -> Axis:
    """An axis of listed ``values`` (optional ``labels``), checked."""
    check.keys(spec, _LIST_KEYS, "axes", key)
    values = spec["values"]
    if not isinstance(values, list) or not values:
        raise check.error(f"values must be a non-empty list, got {values!r}", "axes", key,
                          dotted=f"axes.{key}.values")
    labels = spec.get("labels")
    if labels is None:
        labels = [_axis_label(v, key) for v in values]
        # Tables of one type: the type alone would merge them, their JSON does not.
        labels = [_canonical(v) if isinstance(v, Mapping) and labels.count(lab) > 1
                  else lab for v, lab in zip(values, labels)]
        if all(a is b for a, b in zip(labels, values)):
            labels = []
    elif not (isinstance(labels, list) and len(labels) == len(values)
              and all(isinstance(s, str) for s in labels)):
        raise check.error(f"labels must be a list of {len(values)} strings (one per "
                          f"value), got {labels!r}", "axes", key,
                          dotted=f"axes.{key}.labels")
    elif len(set(labels)) != len(labels):
        raise check.error(f"labels {labels!r} repeat a label: give each value its own "
                          "(rows and plots tell values apart by it)", "axes", key,
                          dotted=f"axes.{key}.labels")
    if len(set(map(_canonical, values))) != len(values):
        raise check.error(f"values {values!r} repeat a value: each run would be done "
                          "twice (use repeats for that)", "axes", key,
                          dotted=f"axes.{key}.values")
    kinds = {_value_type(v) for v in values}
    if not labels and len(kinds) > 1 and kinds != {"int", "float"}:
        raise check.error(f"values {values!r} mix types {sorted(kinds)}: give values of "
                          "one type (or labels)", "axes", key, dotted=f"axes.{key}.values")
    return Axis(key, path, "list", values=tuple(values), labels=tuple(labels), line=line)


def _grid_axis(check: _StudyChecker, key: str, path: Any, spec: dict[str, Any], scale: str,
               line: int | None) -> Axis:
    """A grid axis ``{start, stop, num}`` (linear or log), checked."""
    check.keys(spec, _GRID_KEYS, "axes", key)
    for name in ("start", "stop", "num"):
        if name not in spec:
            raise check.error(f"a grid axis needs start, stop and num: {name!r} is "
                              "missing", "axes", key, dotted=f"axes.{key}")
    start = _number(check, spec["start"], key, "start")
    stop = _number(check, spec["stop"], key, "stop")
    num = int(_number(check, spec["num"], key, "num", integer=True))
    if scale == "log":
        if not (start > 0 and stop > 0):
            raise check.error(f"a log grid needs start > 0 and stop > 0, got start = "
                              f"{start!r}, stop = {stop!r}", "axes", key,
                              dotted=f"axes.{key}")
        values = np.geomspace(start, stop, num)
    else:
        values = np.linspace(start, stop, num)
    if num > 1 and start == stop:
        raise check.error(f"start = stop = {start!r} with num = {num}: every grid point "
                          "is the same value", "axes", key, dotted=f"axes.{key}")
    return Axis(key, path, "grid", values=tuple(float(v) for v in values), scale=scale,
                line=line)


def _sample_axis(check: _StudyChecker, key: str, path: Any, spec: dict[str, Any], scale: str,
                 line: int | None) -> Axis:
    """A sampled axis ``{low, high, samples, method}``, checked."""
    check.keys(spec, _SAMPLE_KEYS, "axes", key)
    for name in ("low", "high", "samples"):
        if name not in spec:
            raise check.error(f"a sampled axis needs low, high and samples: {name!r} is "
                              "missing", "axes", key, dotted=f"axes.{key}")
    low = _number(check, spec["low"], key, "low")
    high = _number(check, spec["high"], key, "high")
    samples = int(_number(check, spec["samples"], key, "samples", integer=True))
    if not low < high:
        raise check.error(f"low = {low!r} must be < high = {high!r}", "axes", key,
                          dotted=f"axes.{key}")
    if scale == "log" and not low > 0:
        raise check.error(f"log-uniform samples need low > 0, got {low!r}", "axes", key,
                          dotted=f"axes.{key}.low")
    method = spec.get("method", "random")
    if method not in AXIS_METHODS:
        near = difflib.get_close_matches(str(method), AXIS_METHODS, n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise check.error(f"method = {method!r} must be one of {list(AXIS_METHODS)}"
                          f"{hint}", "axes", key, dotted=f"axes.{key}.method")
    return Axis(key, path, "sample", low=float(low), high=float(high), samples=samples,
                method=method, scale=scale, line=line)


def _value_type(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    if isinstance(value, str):
        return "str"
    return "table" if isinstance(value, Mapping) else "list"


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def _alone_values(axis: Axis) -> list[Any]:
    """The values :meth:`Study.validate` places alone.

    Every list value, every grid point (at most :data:`CHECK_LIMIT`, evenly spread, ends
    included), the ends of a sampled axis.
    """
    if axis.kind == "sample":
        return [axis.low, float(np.nextafter(axis.high, axis.low))]
    if axis.kind == "grid" and len(axis.values) > CHECK_LIMIT:
        picks = np.unique(np.linspace(0, len(axis.values) - 1, CHECK_LIMIT).round())
        return [axis.values[int(i)] for i in picks]
    return list(axis.values)


def _run_count(axes: Any, repeats: int) -> int:
    count = repeats
    for axis in axes:
        if axis.kind != "sample":
            count *= axis.size
    sampled = [a for a in axes if a.kind == "sample"]
    return count * (sampled[0].samples if sampled else 1)


#: ``(path, size, mtime_ns) -> sha256`` of files already read by this process.
_FILE_HASHES: dict[tuple[str, int, int], str] = {}


def _file_hash(path: Path) -> str:
    try:
        stat = path.stat()
    except OSError:
        return "missing"
    key = (str(path), stat.st_size, stat.st_mtime_ns)
    if key not in _FILE_HASHES:
        try:
            _FILE_HASHES[key] = hashlib.sha256(path.read_bytes()).hexdigest()
        except OSError as exc:
            return f"unreadable: {type(exc).__name__}"
    return _FILE_HASHES[key]


def scenario_files(robot: Mapping[str, Any], base: Path) -> list[Path]:
    """The files a scenario's ``[robot]`` table names: its URDF and its VSA file.

    The same lookup as :func:`vsc.arm.load_arm` and :func:`vsc.arm.load_vsa_file`: a path
    (relative to ``base``, the scenario's folder), a bundled robot, an example-robot-data
    arm; the VSA file given, else the bundled ``<name>.vsa.toml``, else the one next to
    the URDF. Meshes are not included. Names that are no robot give no file (the run
    reports them).

    Args:
        robot: The ``[robot]`` table (``source``, ``vsa``).
        base: The folder relative paths start from.

    Returns:
        The files, URDF first (they may not exist).
    """
    from vsc import arm as arm_module
    from vsc.scenario import _is_path

    files: list[Path] = []
    source = robot.get("source")
    bundled = Path(str(arm_module._bundled_dir()))
    name = None
    urdf = None
    if isinstance(source, str) and source:
        if _is_path(source) or (base / source).is_file():
            urdf = (base / source).resolve()
            name = urdf.stem
        elif (bundled / f"{source}.urdf").is_file():
            urdf, name = bundled / f"{source}.urdf", source
        else:
            erd = arm_module.erd_arms().get(source)
            if erd is not None:
                urdf = arm_module.example_robot_data_dirs()[0] / erd.relpath
                name = source
    if urdf is not None:
        files.append(urdf)
    vsa = robot.get("vsa")
    if isinstance(vsa, str) and vsa:
        files.append((base / vsa).resolve() if _is_path(vsa)
                     else bundled / f"{vsa}.vsa.toml")
    elif vsa is None and urdf is not None:
        own = bundled / f"{name}.vsa.toml"
        files.append(own if own.is_file() else urdf.with_name(f"{urdf.stem}.vsa.toml"))
    return files


def _draw(axes: list[Axis], seed: int) -> np.ndarray:
    """Joint samples ``(samples, len(axes))`` of the sampled axes, in their ranges."""
    count = axes[0].samples
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5A3D]))
    unit = np.empty((count, len(axes)))
    for j, axis in enumerate(axes):
        if axis.method == "lhs":  # one sample in each of `count` equal strata, shuffled
            unit[:, j] = (rng.permutation(count) + rng.random(count)) / count
        else:
            unit[:, j] = rng.random(count)
    out = np.empty_like(unit)
    for j, axis in enumerate(axes):
        if axis.scale == "log":
            out[:, j] = np.exp(np.log(axis.low) + unit[:, j] * (np.log(axis.high)
                                                                  - np.log(axis.low)))
        else:
            out[:, j] = axis.low + unit[:, j] * (axis.high - axis.low)
    return out


# --------------------------------------------------------------------------------------
# The study.
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunSpec:
    """One run of a study.

    Attributes:
        index: Position in :meth:`Study.runs` (0-based).
        run_id: Stable id (a hash of the base scenario, the ``[set]`` values, this run's
            axis values and seed): the key by which ``--resume`` skips finished runs.
        repeat: Repeat number, 0 .. ``repeats - 1``.
        seed: The run's seed (``seed + repeat``).
        values: ``{axis key: value}`` put into the scenario.
        columns: ``{axis key: column value}`` (see :meth:`Axis.column_value`), and
            ``{"<key>_label": label}`` for each tabular axis.
    """

    index: int
    run_id: str
    repeat: int
    seed: int
    values: dict[str, Any]
    columns: dict[str, Any]


@dataclass(frozen=True)
class Study:
    """A checked study: base scenario, fixed overrides, axes, repeats, metrics.

    Attributes:
        name: Short name (the default output folder ``vsc-out/<name>``).
        description: One line about it.
        scenario: The base :class:`vsc.scenario.Scenario`.
        fixed: ``{dotted key: value}`` of ``[set]``, applied to every run.
        axes: The axes, in file order.
        repeats: Runs per point, with seeds ``seed``, ``seed + 1``, ...
        seed: Base seed (sampled axes are drawn with it; run seeds start at it).
        seed_key: A dotted scenario key that receives each run's seed, or None.
        metrics: The metric columns kept (subset of :data:`METRICS`).
        settling_time: Start [s] of the window of the ``*_settled`` metrics, or None for
            half of each run's duration.
        path: The study file (None if built from a dict).
        text: The file's text (for line numbers).
    """

    name: str
    description: str
    scenario: Any
    fixed: dict[str, Any]
    axes: tuple[Axis, ...]
    repeats: int = 1
    seed: int = 0
    seed_key: str | None = None
    metrics: tuple[str, ...] = METRICS
    settling_time: float | None = None
    path: Path | None = None
    text: str | None = field(default=None, repr=False)

    # ---------------------------------------------------------------- reading
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], path: str | os.PathLike | None = None,
                  text: str | None = None) -> Study:
        """Check a study table (a parsed TOML file).

        Args:
            data: The table.
            path: The file it came from (messages; the base of a relative scenario path).
            text: The file's text, for line numbers.

        Returns:
            The study (not yet :meth:`validate`-d run by run).

        Raises:
            ScenarioError: If a key is unknown (with the nearest valid key), a value or
                range is invalid, or the base scenario cannot be loaded; with the line.
        """
        where = str(path) if path is not None else "<study>"
        check = _StudyChecker(where, text)
        if not isinstance(data, Mapping):
            raise check.error("a study must be a table")
        check.keys(data, _TOP_KEYS, "")
        name, description, scenario, repeats, seed, seed_key = _check_header(check, data, path)
        fixed = _check_set(check, data)
        axes = _check_axes(check, data, fixed, seed_key, repeats)
        keep, settling = _check_metrics(check, data)
        return cls(name=name, description=description, scenario=scenario, fixed=fixed,
                   axes=tuple(axes), repeats=repeats, seed=seed, seed_key=seed_key,
                   metrics=keep, settling_time=settling,
                   path=Path(path).resolve() if path is not None else None, text=text)

    # ---------------------------------------------------------------- runs
    @property
    def run_count(self) -> int:
        """Number of runs: product of list/grid sizes × samples × repeats (not generated)."""
        return _run_count(self.axes, self.repeats)

    @property
    def fingerprint(self) -> str:
        """A hash of the base scenario, ``[set]`` and the files they name (run ids use it).

        The files (URDF, VSA file) count by their content.
        """
        return _hash({"scenario": self.scenario.data, "set": self.fixed,
                      "files": self.files_digest({})})[:16]

    def files_digest(self, values: Mapping[str, Any]) -> str:
        """A hash of the content of the files a run's ``[robot]`` table names.

        Args:
            values: The run's ``{axis key: value}`` (only ``robot...`` keys matter).

        Returns:
            The hash of the files' names and bytes ("missing" for a file that is not
            there); not of their folders.
        """
        robot: dict[str, Any] = {"robot": copy.deepcopy(self.scenario.data.get("robot", {}))}
        for key, value in list(self.fixed.items()) + list(values.items()):
            path = parse_path(key)
            if path[0] == "robot":
                set_path(robot, path, value)
        base = self.scenario.path.parent if self.scenario.path is not None else Path.cwd()
        table = robot["robot"] if isinstance(robot["robot"], Mapping) else {}
        files = scenario_files(table, base)
        # The files' names and bytes, not where they lie: the same robot read from an
        # installed vsc or from a source checkout (or another machine) is the same run.
        return _hash([[f.name, _file_hash(f)] for f in files])

    def runs(self, vsc_version: str | None = None) -> Iterator[RunSpec]:
        """The runs, in order, generated one at a time.

        The list/grid axes as a product (the last axis fastest), then the joint samples
        of the sampled axes, then the repeats (fastest).

        Args:
            vsc_version: The vsc version hashed into the run ids (default: this one; a
                resumed output passes the version it was started with).
        """
        if vsc_version is None:
            from vsc._version import __version__ as vsc_version
        grid_axes = [a for a in self.axes if a.kind != "sample"]
        sampled = [a for a in self.axes if a.kind == "sample"]
        draws = _draw(sampled, self.seed) if sampled else np.empty((1, 0))
        fingerprint = self.fingerprint
        robot_axes = [a.key for a in self.axes if a.path[0] == "robot"]
        digests: dict[str, str] = {}
        constant = self.files_digest({})
        index = 0
        for point in itertools.product(*(range(len(a.values)) for a in grid_axes)):
            for row in draws:
                values: dict[str, Any] = {}
                columns: dict[str, Any] = {}
                picked = dict(zip([a.key for a in grid_axes], point))
                drawn = dict(zip([a.key for a in sampled], row))
                for axis in self.axes:
                    if axis.kind == "sample":
                        values[axis.key] = columns[axis.key] = float(drawn[axis.key])
                    else:
                        values[axis.key] = axis.values[picked[axis.key]]
                        columns[axis.key] = axis.column_value(picked[axis.key])
                        if axis.tabular:
                            columns[axis.label_column] = axis.label(picked[axis.key])
                files = constant
                if robot_axes:
                    token = _canonical([values[k] for k in robot_axes])
                    if token not in digests:
                        digests[token] = self.files_digest(values)
                    files = digests[token]
                for repeat in range(self.repeats):
                    seed = self.seed + repeat
                    run_id = _hash({"base": fingerprint, "values": values, "seed": seed,
                                    "files": files, "vsc": vsc_version})[:16]
                    yield RunSpec(index, run_id, repeat, seed, values, columns)
                    index += 1

    def scenario_data(self, run: RunSpec) -> dict[str, Any]:
        """The scenario table of one run: the base table with ``[set]`` and the run's values.

        Raises:
            ValueError: If a dotted key cannot be placed (see :func:`set_path`).
        """
        data = copy.deepcopy(self.scenario.data)
        for key, value in self.fixed.items():
            set_path(data, parse_path(key), value)
        for key, value in run.values.items():
            set_path(data, parse_path(key), value)
        if self.seed_key is not None:
            set_path(data, parse_path(self.seed_key), run.seed)
        return data

    def run_scenario(self, run: RunSpec) -> Any:
        """The checked :class:`~vsc.scenario.Scenario` of one run.

        Raises:
            ScenarioError: If its scenario is invalid (in the base scenario's terms).
        """
        try:
            data = self.scenario_data(run)
        except ValueError as exc:
            raise ScenarioError(self.scenario.path or "<scenario>", str(exc)) from exc
        return Scenario.from_dict(data, self.scenario.path)

    # ---------------------------------------------------------------- validation
    def validate(self) -> int:
        """Check every dotted key, then every run's scenario, before anything runs.

        Each ``[set]`` entry and axis is first placed alone into the base scenario (so
        that an unknown key is reported at its own line, with the scenario's nearest-key
        suggestion); then, for a study of at most :data:`CHECK_LIMIT` runs, every
        distinct combination of axis values is checked with
        :meth:`vsc.scenario.Scenario.from_dict` (repeats share their point's check unless
        ``seed_key`` puts the seed into the scenario). A larger study is never generated
        here: each distinct value of each axis is checked alone (see
        :func:`_alone_values`), then the combinations of the list and grid axes if there
        are at most :data:`CHECK_LIMIT`, else those of the axes of tables, strings and
        booleans if there are at most that many; a run that fails to build later is a
        ``failed`` row.

        Returns:
            The number of runs.

        Raises:
            ScenarioError: At the study file's line of the key at fault, naming the first
                invalid run's axis values.
        """
        check = _StudyChecker(str(self.path) if self.path else "<study>", self.text)
        where = self.scenario.path
        fixed_data = copy.deepcopy(self.scenario.data)
        for key, value in self.fixed.items():
            _place(check, fixed_data, key, value, "set")
        if self.seed_key is not None:
            _place(check, fixed_data, self.seed_key, self.seed, "")
        try:
            Scenario.from_dict(fixed_data, where)
        except ScenarioError as exc:
            raise self._scenario_error(check, exc, "with [set]: ") from None
        count = self.run_count
        small = count <= CHECK_LIMIT
        for axis in self.axes:  # each key on its own: its first value, or (large) each
            for value in (_alone_values(axis)[:1] if small else _alone_values(axis)):
                data = copy.deepcopy(fixed_data)
                _place(check, data, axis.key, value, "axes")
                try:
                    Scenario.from_dict(data, where)
                except ScenarioError as exc:
                    if exc.key and (exc.key == axis.key or axis.key.startswith(exc.key)
                                    or exc.key.startswith(axis.key)):
                        raise check.error(f"{axis.key} = {value!r}: {exc.reason}", "axes",
                                          axis.key) from None
        if small:  # every distinct run
            checked: set[str] = set()
            for run in self.runs():
                token = _canonical(run.values) + (f"|{run.seed}" if self.seed_key else "")
                if token not in checked:
                    checked.add(token)
                    self._check_run(check, run)
            return count
        self._check_large(check)
        return count

    def _scenario_error(self, check: _StudyChecker, exc: ScenarioError,
                        run: str) -> ScenarioError:
        """A run's scenario error at the study's line of the axis or ``[set]`` key at fault.

        That is the key sharing the longest leading part of its dotted path with the
        scenario's key at fault; ``run`` prefixes the message.
        """
        best, where, common = None, "", 0
        try:
            fault = parse_path(exc.key) if exc.key else ()
        except ValueError:
            fault = ()
        for section, keys in (("axes", [a.key for a in self.axes]),
                              ("set", list(self.fixed))):
            for key in keys:
                size = 0
                for a, b in zip(parse_path(key), fault):
                    if a != b:
                        break
                    size += 1
                if size > common:
                    best, where, common = key, section, size
        if best is None:
            return check.error(f"{run}{exc}", "axes" if self.axes else "")
        return check.error(f"{run}{exc.reason}", where, best)

    def _check_run(self, check: _StudyChecker, run: RunSpec) -> None:
        """One run's scenario built from the study's data and checked."""
        try:
            data = self.scenario_data(run)
        except ValueError as exc:
            raise check.error(f"run {run.index} ({_describe(run)}): {exc}", "axes") from None
        try:
            Scenario.from_dict(data, self.scenario.path)
        except ScenarioError as exc:
            raise self._scenario_error(check, exc,
                                       f"run {run.index} ({_describe(run)}): ") from None

    def _check_large(self, check: _StudyChecker) -> None:
        """A large study's runs checked without generating them all.

        The combinations of the list/grid axes if they are few, else those of the axes of
        tables, strings and booleans (where values conflict); the other axes at their
        first value, the first sample, the first repeat.
        """
        grid_axes = [a for a in self.axes if a.kind != "sample"]
        chosen = grid_axes
        if math.prod(a.size for a in chosen) > CHECK_LIMIT:
            chosen = [a for a in grid_axes if a.kind == "list" and any(
                _value_type(v) not in ("int", "float") for v in a.values)]
            if math.prod(a.size for a in chosen) > CHECK_LIMIT:
                chosen = []
        sampled = [a for a in self.axes if a.kind == "sample"]
        first = _draw(sampled, self.seed)[0] if sampled else ()
        for point in itertools.product(*(range(a.size) for a in chosen)):
            picked = dict(zip([a.key for a in chosen], point))
            self._check_run(check, self._run_at([picked.get(a.key, 0) for a in grid_axes],
                                                first))

    def _run_at(self, point: list[int], drawn: Any = (), sample: int = 0,
                repeat: int = 0) -> RunSpec:
        """The run at list/grid indices ``point``, without its run id (for messages).

        Args:
            point: One index per list/grid axis.
            drawn: Row ``sample`` of the sampled axes' draws.
            sample: The sample's number.
            repeat: The repeat.
        """
        grid_axes = [a for a in self.axes if a.kind != "sample"]
        sampled = [a for a in self.axes if a.kind == "sample"]
        flat = 0
        for axis, i in zip(grid_axes, point):
            flat = flat * axis.size + i
        samples = sampled[0].samples if sampled else 1
        values: dict[str, Any] = {}
        columns: dict[str, Any] = {}
        picked = dict(zip([a.key for a in grid_axes], point))
        ranks = {a.key: j for j, a in enumerate(sampled)}
        for axis in self.axes:
            if axis.kind == "sample":
                values[axis.key] = columns[axis.key] = float(drawn[ranks[axis.key]])
            else:
                values[axis.key] = axis.values[picked[axis.key]]
                columns[axis.key] = axis.column_value(picked[axis.key])
                if axis.tabular:
                    columns[axis.label_column] = axis.label(picked[axis.key])
        index = (flat * samples + sample) * self.repeats + repeat
        return RunSpec(index, "", repeat, self.seed + repeat, values, columns)

    def describe(self) -> dict[str, Any]:
        """JSON-able summary (for the output folder's ``study.json``)."""
        return {"name": self.name, "description": self.description,
                "path": str(self.path) if self.path else None,
                "scenario": {"name": self.scenario.name,
                             "path": str(self.scenario.path) if self.scenario.path else None},
                "set": self.fixed,
                "axes": [{"key": a.key, "kind": a.kind,
                          **({"values": list(a.values)} if a.kind != "sample" else
                             {"low": a.low, "high": a.high, "samples": a.samples,
                              "method": a.method}),
                          "scale": a.scale} for a in self.axes],
                "repeats": self.repeats, "seed": self.seed, "seed_key": self.seed_key,
                "metrics": list(self.metrics), "settling_time": self.settling_time,
                "runs": self.run_count, "fingerprint": self.fingerprint}

    def with_overrides(self, **changes: Any) -> Study:
        """A copy with some fields replaced (e.g. ``repeats=2``)."""
        return dataclasses.replace(self, **changes)


def _describe(run: RunSpec) -> str:
    parts = [f"{k} = {v!r}" for k, v in run.columns.items()]
    return ", ".join(parts + [f"seed = {run.seed}"])


def _hash(value: Any) -> str:
    return hashlib.sha1(_canonical(value).encode()).hexdigest()


# --------------------------------------------------------------------------------------
# Files and bundled studies.
# --------------------------------------------------------------------------------------


def bundled_studies() -> dict[str, Path]:
    """The studies that ship with vsc: ``{name: path}`` of ``vsc/studies/*.toml``."""
    folder = Path(str(importlib.resources.files("vsc.studies")))
    return {p.stem: p for p in sorted(folder.glob("*.toml"))}


def bundled_study_path(name: str) -> Path:
    """The file of the bundled study ``name``.

    Raises:
        ScenarioError: If there is no such study (the error lists them).
    """
    known = bundled_studies()
    if name not in known:
        near = difflib.get_close_matches(name, list(known), n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise ScenarioError(name, f"no such study file or bundled study{hint}: bundled "
                            f"studies are {sorted(known)}")
    return known[name]


def load_study(path_or_name: str | os.PathLike) -> Study:
    """Read and check a study file, or a bundled study by name.

    Args:
        path_or_name: A study ``.toml`` file or a bundled study's name (``"control_rate"``).

    Returns:
        The study (call :meth:`Study.validate` to check every run).

    Raises:
        ScenarioError: If the file is missing, not TOML (with the line), or has an unknown
            key or invalid value (with the line and the nearest valid key).
    """
    path = Path(path_or_name)
    if not path.is_file():
        text_name = os.fspath(path_or_name)
        if "/" in text_name or os.sep in text_name or path.suffix:
            raise ScenarioError(path, "no such study file: give a study .toml file or a "
                                f"bundled study name ({sorted(bundled_studies())})")
        path = bundled_study_path(text_name)
    text, data = read_toml_file(path)
    return Study.from_dict(data, path, text)
