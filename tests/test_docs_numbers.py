"""The numbers that docs/scenarios.md quotes are what the bundled scenarios produce.

The table between ``<!-- scenario-table:start -->`` and ``<!-- scenario-table:end -->`` is
written by ``scripts/scenario_table.py``; here every bundled scenario runs again and each
cell but the wall time is compared with the document.
"""

from __future__ import annotations

import importlib.util
import math
import re
from pathlib import Path

import pytest

from vsc.scenario import bundled_scenarios

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "scenarios.md"


def _script():
    spec = importlib.util.spec_from_file_location("scenario_table",
                                                  ROOT / "scripts" / "scenario_table.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


TABLE = _script()


def documented_rows() -> dict[str, dict[str, str]]:
    """The rows of the documented table, by scenario name."""
    text = DOC.read_text(encoding="utf-8")
    assert TABLE.START in text and TABLE.END in text, "docs/scenarios.md lost its table markers"
    body = text.split(TABLE.START, 1)[1].split(TABLE.END, 1)[0].strip().splitlines()
    assert body[0] == TABLE.HEADER and body[1] == TABLE.RULE
    keys = ("name", "controller", "control", "dt", "simulated", "q", "k", "wall")
    rows = {}
    for line in body[2:]:
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        values = dict(zip(keys, cells))
        values["name"] = values["name"].strip("`")
        rows[values["name"]] = values
    return rows


def _same_error(documented: str, measured: str) -> bool:
    """Two printed errors agree to their printed precision (10 % for numerical noise)."""
    if documented in ("-", "0") or measured in ("-", "0"):
        return documented == measured
    a, b = float(documented), float(measured)
    return math.isclose(a, b, rel_tol=0.1)


def test_every_bundled_scenario_has_a_row():
    """The table lists exactly the bundled scenarios."""
    assert sorted(documented_rows()) == sorted(bundled_scenarios())


@pytest.mark.parametrize("name", sorted(bundled_scenarios()))
def test_documented_numbers_match_a_fresh_run(name):
    """Controller, control mode, step, duration and both errors are what a run gives."""
    documented = documented_rows()[name]
    measured = TABLE.measure(name)
    for key in ("controller", "control", "dt", "simulated"):
        assert documented[key] == measured[key], (name, key, documented[key], measured[key])
    for key in ("q", "k"):
        assert _same_error(documented[key], measured[key]), (
            f"{name}: documented {key} error {documented[key]}, a run gives {measured[key]}; "
            "rerun python scripts/scenario_table.py --write")


README = ROOT / "README.md"
ROBUSTNESS = ROOT / "docs" / "robustness.md"


def _numbers(text: str) -> list[float]:
    return [float(x) for x in re.findall(r"(?<![\w.])-?\d+(?:\.\d+)?(?:e[-+]?\d+)?", text)]


def _table_after(text: str, header_start: str) -> list[str]:
    """The rows of the first Markdown table whose header starts with ``header_start``."""
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.startswith(header_start):
            rows = []
            for row in lines[i:]:
                if not row.startswith("|"):
                    break
                rows.append(row)
            return rows
    raise AssertionError(f"no table starting with {header_start!r}")


def test_readme_robustness_tables_are_the_generated_ones():
    """README's side-by-side and margin tables are those of docs/robustness.md (the script's)."""
    readme = README.read_text(encoding="utf-8")
    doc = ROBUSTNESS.read_text(encoding="utf-8")
    for header in ("| controller | nominal | motor inertia", "| plant parameter |"):
        assert _table_after(readme, header) == _table_after(doc, header)


def test_readme_scenario_numbers_match_the_tested_table():
    """The errors README quotes for bundled scenarios are those of the checked docs table."""
    rows = documented_rows()
    readme = README.read_text(encoding="utf-8")
    quoted = {
        "fig2": next(line for line in readme.splitlines()
                     if line.startswith("| dynamic FL, continuous (the paper's case")),
        "fig2_sampled": next(line for line in readme.splitlines()
                             if line.startswith("| dynamic FL, sampled 1 kHz")),
        "fig2_digital": next(line for line in readme.splitlines()
                             if line.startswith("$ vsc simulate fig2_digital")),
    }
    for name, line in quoted.items():
        numbers = _numbers(line.split("|", 2)[-1] if line.startswith("|") else
                           line.split("#", 1)[1])
        expected = [float(rows[name]["q"]), float(rows[name]["k"])]
        assert any(math.isclose(a, expected[0], rel_tol=0.1) for a in numbers), (name, line)
        assert any(math.isclose(a, expected[1], rel_tol=0.1) for a in numbers), (name, line)
