"""The import graph of vsc has no circles (read from the sources with ast, nothing imported)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "vsc"

#: Function-level imports that still close a circle, as (importer, module imported).
#: Empty: remove an entry when its import is gone; add none.
KNOWN_CIRCLES: frozenset[tuple[str, str]] = frozenset()

#: Packages that sit below others and must import none of them (not even inside a
#: function): control/ runs under simulation/, which runs under scenario/ (a scenario builds
#: a plant and a controller and simulates them).
LAYERS: dict[str, tuple[str, ...]] = {
    "vsc.control": ("vsc.simulation", "vsc.scenario", "vsc.sweep", "vsc.viewer"),
    "vsc.simulation": ("vsc.scenario", "vsc.sweep", "vsc.viewer"),
}


def _modules() -> dict[str, tuple[Path, bool]]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        out[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return out


def _targets(node: ast.Import | ast.ImportFrom, module: str, is_package: bool,
             modules: dict) -> list[str]:
    """The vsc modules an import statement loads (the module named, not its parents)."""
    if isinstance(node, ast.Import):
        names = [alias.name for alias in node.names]
    else:
        base = node.module or ""
        if node.level:
            parent = module.split(".")[: None if is_package else -1]
            parent = parent[: len(parent) - (node.level - 1)]
            base = ".".join(parent + ([node.module] if node.module else []))
        names = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                 for a in node.names]
    found = []
    for name in names:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        if name.startswith("vsc"):
            found.append(name)
    return found


def import_graph(function_level: bool) -> dict[str, set[str]]:
    """Edges importer → imported over vsc's modules (an import also loads the parents).

    Args:
        function_level: Also count the imports inside functions (those run later, but a
            circle through them is still a circle).
    """
    modules = _modules()
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, (path, is_package) in modules.items():
        todo: list[tuple[ast.AST, bool]] = [(ast.parse(path.read_text()), False)]
        while todo:
            node, inside = todo.pop()
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                    continue
                if isinstance(child, (ast.Import, ast.ImportFrom)):
                    if inside and not function_level:
                        continue
                    for target in _targets(child, module, is_package, modules):
                        if (module, target) in KNOWN_CIRCLES:
                            continue
                        parts = target.split(".")
                        for i in range(1, len(parts) + 1):
                            name = ".".join(parts[:i])
                            if name in modules and not (module + ".").startswith(name + "."):
                                graph[module].add(name)
                else:
                    todo.append((child, inside or isinstance(
                        child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))))
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected sets of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_graph_is_read():
    """The reader sees known edges (so an empty list of circles means something)."""
    graph = import_graph(function_level=False)
    assert "vsc.references.base" in graph["vsc.references.composite"]
    assert "vsc.simulation._failures" in graph["vsc.simulation.compiled"]
    assert "vsc.simulation.compiled" not in graph["vsc.simulation.simulate"]
    assert "vsc.simulation.compiled" in import_graph(True)["vsc.simulation.simulate"]
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_circle_at_module_level():
    """No vsc module imports (at import time) one that imports it back, directly or not."""
    assert circles(import_graph(function_level=False)) == []


def test_no_circle_through_function_level_imports():
    """Counting the imports inside functions too, only the listed KNOWN_CIRCLES remain."""
    assert circles(import_graph(function_level=True)) == []


@pytest.mark.parametrize("lower", sorted(LAYERS))
def test_no_import_runs_back_up(lower):
    """No module of a lower package imports a higher one (module- or function-level)."""
    graph = import_graph(function_level=True)
    up = sorted((module, target) for module, targets in graph.items()
                if module == lower or module.startswith(lower + ".")
                for target in targets
                if any(target == h or target.startswith(h + ".") for h in LAYERS[lower]))
    assert up == []


def test_every_package_ships_in_the_wheel():
    """Each folder of vsc/ with an __init__.py is listed in pyproject's packages.

    setuptools ships only the listed packages: a new subpackage left out installs a vsc
    whose ``import vsc`` fails (the source checkout still works, so only a wheel shows it).
    """
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib

    config = tomllib.loads((PACKAGE.parent / "pyproject.toml").read_text())
    listed = set(config["tool"]["setuptools"]["packages"])
    found = {".".join(path.parent.relative_to(PACKAGE.parent).parts)
             for path in PACKAGE.rglob("__init__.py")
             if "_precompiled" not in path.parts}
    assert found - listed == set()


def test_a_simulation_never_loads_the_oracle():
    """The numpy reference (vsc.dynamics._reference) is the tests' oracle only.

    A fresh interpreter runs a short scenario (the Sec. III feedforward, the controller and
    the plant's dynamics all on their production path) and reports whether the oracle's
    module was imported.
    """
    import subprocess
    import sys

    code = ("import sys, vsc\n"
            "s = vsc.load_scenario('fig2').with_simulation(duration=0.05)\n"
            "r = vsc.run_scenario(s)\n"
            "assert r.t[-1] > 0.04\n"
            "s.build_plant().dynamics.mass_matrix([0.1, 0.2])\n"
            "print('vsc.dynamics._reference' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
