"""Importing meshcat's submodules without its IPython-importing ``__init__`` (stdlib only).

This file is imported by ``vsc/viewer/__init__.py`` and, as a plain module, by the
stand-alone server script ``_server.py``.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from typing import Any


def light_import() -> None:
    """Make ``import meshcat.<submodule>`` work without running meshcat's ``__init__``.

    ``import meshcat`` runs ``meshcat/__init__.py``, which imports ``meshcat.visualizer``
    and through it IPython and PIL: seconds of start-up that building scenes and running the
    server do not need. This registers the ``meshcat`` package so that its submodules
    (``meshcat.geometry``, ``meshcat.commands``, ``meshcat.animation``, ``meshcat.servers``)
    import alone; the package's own ``__init__`` still runs on first access to a name it
    defines (e.g. ``meshcat.Visualizer``), so other code using meshcat is unaffected. Does
    nothing if meshcat is imported already.

    Raises:
        ImportError: If meshcat is not installed.
    """
    if "meshcat" in sys.modules:
        return
    spec = importlib.util.find_spec("meshcat")
    if spec is None or spec.loader is None:
        raise ImportError("meshcat is not installed: pip install 'meshcat>=0.3.2'")
    module = importlib.util.module_from_spec(spec)

    def __getattr__(name: str) -> Any:
        namespace = module.__dict__
        if not name.startswith("_") and importlib.util.find_spec(f"meshcat.{name}"):
            return importlib.import_module(f"meshcat.{name}")  # a submodule: import it alone
        if namespace.pop("__getattr__", None) is not None:
            spec.loader.exec_module(module)
        if name in namespace:
            return namespace[name]
        raise AttributeError(f"module 'meshcat' has no attribute {name!r}")

    module.__getattr__ = __getattr__
    sys.modules["meshcat"] = module


