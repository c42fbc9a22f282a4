"""3-D views (meshcat, live and offline HTML) and plots of simulation results.

The names below are imported on first use, so ``import vsc.viewer.plots`` does not load
meshcat and ``import vsc.viewer`` stays cheap. meshcat is used without its package
``__init__`` (which imports IPython), see :func:`vsc.viewer._light.light_import`.
"""

from __future__ import annotations

import importlib
from typing import Any

from vsc.viewer._light import light_import

# meshcat's submodules without IPython (see vsc.viewer._light).
light_import()

_EXPORTS = {
    "LiveViewer": "vsc.viewer.live",
    "view_results": "vsc.viewer.live",
    "RobotScene": "vsc.viewer.scene",
    "SceneRecorder": "vsc.viewer.recorder",
    "static_html": "vsc.viewer.recorder",
    "StiffnessScale": "vsc.viewer.markers",
    "build_animation": "vsc.viewer.animation",
    "write_animation_html": "vsc.viewer.animation",
    "fig2_figure": "vsc.viewer.plots",
    "comparison_figure": "vsc.viewer.plots",
    "plot_fig2": "vsc.viewer.plots",
    "plot_comparison": "vsc.viewer.plots",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'vsc.viewer' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
