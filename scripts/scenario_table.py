"""Run every bundled scenario and print (or write) the table of docs/scenarios.md.

The table between the markers ``<!-- scenario-table:start -->`` and
``<!-- scenario-table:end -->`` in docs/scenarios.md is this script's output, and
``tests/test_docs_numbers.py`` runs the scenarios again and checks every number in it
except the wall time (the one column that depends on the machine).

Usage::

    python scripts/scenario_table.py            # print the table
    python scripts/scenario_table.py --write    # replace the table in docs/scenarios.md
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from vsc.scenario import bundled_scenarios, run_scenario

DOC = Path(__file__).resolve().parent.parent / "docs" / "scenarios.md"
START = "<!-- scenario-table:start -->"
END = "<!-- scenario-table:end -->"
HEADER = ("| name | controller | control | RK4 dt [s] | simulated [s] "
          "| max position error [rad] | max stiffness error [N m/rad] | wall [s] |")
RULE = "|---|---|---|---|---|---|---|---|"


def format_error(value: float) -> str:
    """An error in two significant digits (``0`` for an exact zero, ``-`` for NaN)."""
    if math.isnan(value):
        return "-"
    if value == 0.0:
        return "0"
    if 1e-3 <= value < 1e3:
        return f"{value:.2g}"
    mantissa, exponent = f"{value:.1e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def measure(name: str) -> dict:
    """Run the bundled scenario ``name`` and return its row's values."""
    start = time.perf_counter()
    results = run_scenario(name)
    elapsed = time.perf_counter() - start
    meta = results.meta
    control = meta["control"]
    mode = control["mode"]
    errors = results.max_error()
    return {
        "name": name,
        "controller": meta["controller"].get("name", "?"),
        "control": "continuous" if mode == "continuous"
        else f"{1.0 / control['period']:g} Hz hold",
        "dt": f"{meta['integrator']['dt']:.3g}",
        "simulated": f"{results.duration:g}",
        "q": format_error(errors["q"]),
        "k": format_error(errors["k"]),
        "wall": f"{meta.get('wall_time', elapsed):.2f}",
    }


def row(values: dict) -> str:
    """One markdown row."""
    keys = ("name", "controller", "control", "dt", "simulated", "q", "k", "wall")
    cells = [f"`{values['name']}`"] + [values[k] for k in keys[1:]]
    return "| " + " | ".join(cells) + " |"


def table(rows: list[dict]) -> str:
    """The whole markdown table."""
    return "\n".join([HEADER, RULE, *(row(values) for values in rows)])


def replace_table(text: str, new_table: str) -> str:
    """``text`` with the part between the markers replaced by ``new_table``."""
    if START not in text or END not in text:
        raise SystemExit(f"{DOC}: the markers {START} / {END} are missing")
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{START}\n{new_table}\n{END}{tail}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true",
                        help=f"replace the table in {DOC.relative_to(DOC.parent.parent)}")
    args = parser.parse_args(argv)
    rows = []
    for name in bundled_scenarios():
        print(f"running {name} ...", file=sys.stderr)
        rows.append(measure(name))
    text = table(rows)
    print(text)
    if args.write:
        DOC.write_text(replace_table(DOC.read_text(encoding="utf-8"), text), encoding="utf-8")
        print(f"wrote {DOC}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
