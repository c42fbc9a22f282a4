"""vsc: model, simulate and feedback-linearize robot arms with variable joint stiffness."""

__version__ = "0.1.0"

from vsc import _numba_cache  # noqa: E402, F401 - numba cache locator, before any @njit
from vsc.arm import Arm, RobotInfo, inspect_arm, list_robots, load_arm, load_vsa_file  # noqa: E402
from vsc.exceptions import VscError  # noqa: E402
from vsc.model import State, VariableStiffnessArm, VsaParameters  # noqa: E402
from vsc.scenario import Scenario, load_scenario, run_scenario  # noqa: E402
from vsc.simulation import Results, simulate  # noqa: E402

__all__ = [
    "Arm",
    "Results",
    "RobotInfo",
    "Scenario",
    "State",
    "VariableStiffnessArm",
    "VsaParameters",
    "VscError",
    "__version__",
    "inspect_arm",
    "list_robots",
    "load_arm",
    "load_scenario",
    "load_vsa_file",
    "run_scenario",
    "simulate",
]
