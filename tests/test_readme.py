"""The README's Python quick start runs as printed and does what it says."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_python_quick_start_runs(tmp_path, monkeypatch):
    """The first ```python block of the README runs, tracks exactly and writes its files."""
    text = README.read_text(encoding="utf-8")
    block = re.search(r"```python\n(.*?)```", text, re.S)
    assert block is not None, "the README has no Python quick start"
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(block.group(1), str(README), "exec"), namespace)
    errors = namespace["results"].max_error()
    assert errors["q"] < 1e-8 and errors["k"] < 1e-6
    for name in ("run.npz", "run.png", "run.html"):
        assert (tmp_path / name).stat().st_size > 1000
