"""vsc: model, simulate and feedback-linearize robot arms with variable joint stiffness."""

from vsc import _numba_cache  # noqa: F401 - numba cache locator, before any @njit
from vsc._version import __version__
from vsc.arm import Arm, RobotInfo, inspect_arm, list_robots, load_arm, load_vsa_file
from vsc.exceptions import VscError
from vsc.identification import Identification, identify
from vsc.model import State, VariableStiffnessArm, VsaParameters
from vsc.scenario import Scenario, load_scenario, run_scenario
from vsc.simulation import Results, simulate

__all__ = [
    "Arm",
    "Identification",
    "Results",
    "RobotInfo",
    "Scenario",
    "State",
    "VariableStiffnessArm",
    "VsaParameters",
    "VscError",
    "__version__",
    "identify",
    "inspect_arm",
    "list_robots",
    "load_arm",
    "load_scenario",
    "load_vsa_file",
    "run_scenario",
    "simulate",
]
