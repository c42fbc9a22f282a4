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
                             if line.startswith("$ vsc simulate fig2_digital ")),
        "fig2_digital_per_joint": next(
            line for line in readme.splitlines()
            if line.startswith("$ vsc simulate fig2_digital_per_joint ")),
        "panda_digital": next(line for line in readme.splitlines()
                              if line.startswith("$ vsc simulate panda_digital ")),
    }
    for name, line in quoted.items():
        numbers = _numbers(line.split("|", 2)[-1] if line.startswith("|") else
                           line.split("#", 1)[1])
        expected = [float(rows[name]["q"]), float(rows[name]["k"])]
        assert any(math.isclose(a, expected[0], rel_tol=0.1) for a in numbers), (name, line)
        assert any(math.isclose(a, expected[1], rel_tol=0.1) for a in numbers), (name, line)


def _python_quick_start() -> str:
    """The code of README's "Quick start: Python" block."""
    text = README.read_text(encoding="utf-8").split("## Quick start: Python", 1)[1]
    return text.split("```python\n", 1)[1].split("```", 1)[0]


def test_readme_python_quick_start_prints_the_errors_it_quotes(tmp_path, monkeypatch):
    """The Python quick start runs as written (in an empty folder: nothing to overwrite).

    The largest errors it prints are those its comment quotes ("~4e-9": within a factor 2
    of the one digit quoted).
    """
    code = _python_quick_start()
    line = next(s for s in code.splitlines() if s.startswith("print(results.max_error())"))
    quoted = dict(re.findall(r"'(q|k)': ~([0-9.]+e[-+]?\d+)", line))
    assert sorted(quoted) == ["k", "q"], line
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(code, str(README), "exec"), namespace)  # noqa: S102 - the README's own code
    errors = namespace["results"].max_error()
    for key, value in quoted.items():
        assert 0.5 <= errors[key] / float(value) <= 2.0, (key, errors[key], value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.html", "run.npz", "run.png"]


@pytest.mark.parametrize("study, pattern", [
    ("control_rate", r"Bundled: `control_rate`[^)]*?(\d+) runs"),
    ("robustness", r"\(`vsc sweep robustness --plot`, bundled\)[^`]*?(\d+) runs"),
    ("robustness_continuous", r"companion `robustness_continuous`[^)]*?\((\d+) runs"),
    ("adaptive", r"\(`vsc sweep adaptive --workers 1 --plot`, bundled; (\d+) runs"),
])
def test_readme_study_run_counts_are_the_studies(study, pattern):
    """The run counts README quotes for the bundled studies are what the study files expand to."""
    from vsc.sweep.study import load_study

    found = re.search(pattern, README.read_text(encoding="utf-8"))
    assert found, f"README no longer quotes the run count of {study}"
    assert int(found.group(1)) == load_study(study).run_count


@pytest.mark.parametrize("name, compiles", [("antagonistic", False),
                                            ("fig2_digital_per_joint", True)])
def test_readme_which_runs_compile_after_the_wheel(name, compiles):
    """README: after the wheel, antagonistic compiles nothing, fig2_digital_per_joint its loop.

    The wheel ships the default fig2 run's kernels; a run needs no compiling when its
    compiled loop is fig2's loop with the same argument types (numba's cache key).
    """
    from vsc.scenario import load_scenario
    from vsc.simulation import compiled

    def loop_key(scenario_name):
        plant, controller, _, options = load_scenario(scenario_name).build()
        setup = compiled.build_setup(plant, controller)
        loop, args = compiled._warm_up_call(setup, options.get("mode", "continuous"))
        return loop, compiled._signature(args)

    assert (loop_key(name) != loop_key("fig2")) is compiles
    readme = " ".join(README.read_text(encoding="utf-8").split())
    assert f"`vsc simulate {name}`" in readme
