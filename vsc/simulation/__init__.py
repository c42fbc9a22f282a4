"""Integration, closed-loop simulation and the results file."""

from vsc.simulation.actuation import ActuationLimits, actuation_limits
from vsc.simulation.integrators import (
    METHODS,
    SCIPY_METHODS,
    Trajectory,
    integrate,
    integrate_rk4,
    integrate_scipy,
    rk4_advance,
    sample_grid,
)
from vsc.simulation.progress import ProgressBar
from vsc.simulation.results import ARRAYS, FLAG_ARRAYS, FORMAT_VERSION, JOINT_ARRAYS, Results
from vsc.simulation.sensing import SensingSettings
from vsc.simulation.simulate import (
    DEFAULT_SAMPLE_PERIOD,
    MODES,
    STEP_FACTOR,
    ControllerProtocol,
    default_time_step,
    estimate_fastest_mode,
    simulate,
)

__all__ = [
    "ARRAYS",
    "DEFAULT_SAMPLE_PERIOD",
    "FLAG_ARRAYS",
    "FORMAT_VERSION",
    "JOINT_ARRAYS",
    "METHODS",
    "MODES",
    "SCIPY_METHODS",
    "STEP_FACTOR",
    "ActuationLimits",
    "ControllerProtocol",
    "ProgressBar",
    "Results",
    "SensingSettings",
    "Trajectory",
    "actuation_limits",
    "default_time_step",
    "estimate_fastest_mode",
    "integrate",
    "integrate_rk4",
    "integrate_scipy",
    "rk4_advance",
    "sample_grid",
    "simulate",
]
