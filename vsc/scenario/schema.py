"""The keys each scenario table accepts, and the stiffness models it can name."""

from __future__ import annotations

from vsc.stiffness.registry import kinds


def _stiffness_models() -> dict[str, type]:
    """Scenario name → model class of every registered stiffness model (and its aliases)."""
    out: dict[str, type] = {}
    for kind in kinds():
        for name in (kind.model.kind, *kind.model.scenario_aliases):
            out.setdefault(name, kind.model)
    return out


#: The stiffness models a scenario can name (``second_order`` is ``preload``): every model
#: of :mod:`vsc.stiffness.registry`.
STIFFNESS_MODELS: tuple[str, ...] = tuple(_stiffness_models())

#: The ``method`` values of a ``[controller] gains`` table.
CONTROLLER_GAIN_METHODS: tuple[str, ...] = ("care", "poles")

_TOP_KEYS = ("name", "description", "robot", "stiffness", "controller", "references",
             "simulation", "initial", "plant", "actuation", "sensing")
_ROBOT_KEYS = ("source", "lock", "vsa", "allow_external_meshes")
_SIMULATION_KEYS = ("duration", "mode", "control_period", "integrator", "dt", "rtol", "atol",
                    "sample_period")
_INITIAL_KEYS = ("from_reference", "q", "k", "perturbation")
_ACTUATION_KEYS = ("torque_max", "stiffness_input_max", "time_scaling")
_REFERENCE_KEYS = ("q", "k")
_CARE_KEYS = ("method", "w_q", "w_k", "w_tau", "convention")
_POLE_KEYS = ("method", "position", "stiffness")
# Arguments of the controllers' __init__ that the scenario supplies itself.
_SUPPLIED = ("self", "plant", "q_ref", "k_ref", "gains")


#: Joint kinds a scenario may name that vsc does not model yet (the message says so).
_UNSUPPORTED_MODELS = {
    "rigid": "rigid joints (no motor, no spring: the state would hold no θ, s for them) are "
             "not supported yet; model the joint as 'constant' with a stiff spring, or lock "
             "it ([robot] lock)",
}

