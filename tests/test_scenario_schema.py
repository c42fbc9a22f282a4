"""Tests of vsc.scenario.schema: the reference text names every key a scenario accepts.

The lists of stiffness models and controllers are written from their registries, the fixed
tables by hand beside the key tuples the checks use: each test draws the keys from what the
checks accept, so a key added to a table without a line of reference fails here.
"""

from __future__ import annotations

import re

import pytest

import vsc.scenario
from vsc.control import CONTROLLERS
from vsc.model import PERTURBATION_KEYS
from vsc.scenario import STIFFNESS_MODELS, schema
from vsc.scenario.schema import _stiffness_models
from vsc.scenario.tables import _controller_options
from vsc.simulation.sensing import SENSING_KEYS

TEXT = schema.schema_text()

#: The keys each fixed table accepts (what the checks of vsc.scenario.tables allow).
TABLE_KEYS = {
    "": schema._TOP_KEYS,
    "robot": schema._ROBOT_KEYS,
    "references": schema._REFERENCE_KEYS,
    "simulation": schema._SIMULATION_KEYS,
    "initial": schema._INITIAL_KEYS,
    "plant": PERTURBATION_KEYS,
    "actuation": schema._ACTUATION_KEYS,
    "sensing": SENSING_KEYS,
}


def sections(text: str) -> dict[str, str]:
    """The text of each table's part, by table name ("" for the top level)."""
    out: dict[str, str] = {}
    name, lines = None, []
    for line in text.splitlines():
        header = re.match(r"^``\[(\w+)\]``", line)
        if header or line == "Top level:":
            if name is not None:
                out[name] = "\n".join(lines)
            name, lines = (header.group(1) if header else ""), []
        lines.append(line)
    out[name] = "\n".join(lines)
    return out


SECTIONS = sections(TEXT)


def test_every_table_has_a_part():
    """The text has a part for the top level and for every table the top level accepts."""
    tables = [k for k in schema._TOP_KEYS if k not in ("name", "description")]
    assert sorted(SECTIONS) == sorted(["", *tables])


@pytest.mark.parametrize("table", sorted(TABLE_KEYS))
def test_every_key_of_a_fixed_table_is_described(table):
    """Each key the table's check accepts stands as ``key`` in that table's part.

    A top-level key that is a table has its own part, headed ``[key]``.
    """
    missing = [k for k in TABLE_KEYS[table] if f"``{k}``" not in SECTIONS[table]
               and not (table == "" and f"``[{k}]``" in TEXT)]
    assert missing == []


@pytest.mark.parametrize("name", STIFFNESS_MODELS)
def test_every_stiffness_model_and_its_keys_are_described(name):
    """Each registered model, and every key of its table, stands in the [stiffness] part.

    Every choice of a choice key counts (e.g. each transmission's constants).
    """
    part = SECTIONS["stiffness"]
    model = _stiffness_models()[name]
    assert f"``{name}``" in part
    keys = dict(model.scenario_keys({}))
    for key, rule in list(keys.items()):
        if isinstance(rule, tuple):
            for choice in rule:
                assert f'``{key} = "{choice}"``' in part or choice == rule[0]
                keys.update(model.scenario_keys({key: choice}))
    assert [k for k in keys if f"``{k}``" not in part] == []


@pytest.mark.parametrize("kind", sorted(CONTROLLERS))
def test_every_controller_and_its_options_are_described(kind):
    """Each controller type, and every option it takes, stands in the [controller] part.

    The options stand under the type's own bullet (before the next type's).
    """
    part = SECTIONS["controller"]
    start = part.index(f"- ``{kind}``,")
    following = [part.index(f"- ``{k}``,") for k in CONTROLLERS if k != kind
                 and part.index(f"- ``{k}``,") > start]
    own = part[start:min(following, default=len(part))]
    options, _ = _controller_options(kind)
    assert [k for k in options if f"``{k}``" not in own] == []


def test_the_outer_loop_keys_of_the_controller_table_are_described():
    """The outer-loop keys of every gain-taking controller stand in the [controller] part.

    ``gains`` and ``rigid_poles`` have their own bullets, ahead of the controller list.
    """
    part = SECTIONS["controller"]
    first = min(part.index(f"- ``{k}``,") for k in CONTROLLERS)
    assert [k for k in schema._GAIN_KEYS if f"- ``{k}``" not in part[:first]] == []


def test_the_package_docstring_ends_with_the_schema():
    """help(vsc.scenario) shows the generated reference (unless docstrings are stripped)."""
    if vsc.scenario.__doc__ is None:
        pytest.skip("python -OO strips docstrings")
    assert vsc.scenario.__doc__.endswith(TEXT)


def test_an_args_entry_over_several_lines_is_read_whole():
    """The ``Args:`` reader joins continuation lines and stops at the next section."""

    class Device:
        """A device.

        Args:
            stiffness: The spring's stiffness in [N/m],
                per joint.
            damping: Its damping.

        Raises:
            ValueError: Never read as an argument.
        """

    found = schema._documented_args(Device)
    assert found == {"stiffness": "The spring's stiffness in [N/m], per joint.",
                     "damping": "Its damping."}
