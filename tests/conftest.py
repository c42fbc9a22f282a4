"""Fixtures shared by several test modules (plain helpers: tests/shared.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from shared import direct_plant

sys.path.insert(0, str(Path(__file__).parent / "browser"))
import vsc_browser  # noqa: E402


@pytest.fixture(scope="module")
def two_link():
    """The bundled two-link arm, Table I parameters, direct stiffness (one per module)."""
    return direct_plant("two_link_planar")


@pytest.fixture(scope="module")
def panda():
    """The bundled Panda with its VSA file, direct stiffness (one per module)."""
    return direct_plant("panda")


@pytest.fixture(scope="module")
def chromium():
    """One headless chromium for the browser tests of a module."""
    with vsc_browser.launch() as browser:
        yield browser
