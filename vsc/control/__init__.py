"""Controllers: feedforward (Sec. III), feedback linearization (Sec. IV), baseline, digital."""

from vsc.control.base import Controller, stiffness_command
from vsc.control.baseline import MotorPDController
from vsc.control.coupled_sampled_data import CoupledSampledDataController
from vsc.control.dynamic_fl import DynamicFeedbackLinearization
from vsc.control.feedforward import (
    Feedforward,
    FeedforwardController,
    compute_feedforward,
    initial_state,
)
from vsc.control.gains import (
    OuterLoopGains,
    care_gains,
    gains_from_poles,
    lqr_chain_gains,
    paper_gains,
    pole_placement_gains,
)
from vsc.control.linearization import LinearizationTerms, Linearizer
from vsc.control.outer_loop import outer_loop
from vsc.control.sampled_data import SampledDataController
from vsc.control.static_fl import StaticFeedbackLinearization

CONTROLLERS = {
    "dynamic_fl": DynamicFeedbackLinearization,
    "static_fl": StaticFeedbackLinearization,
    "motor_pd": MotorPDController,
    "feedforward": FeedforwardController,
    "sampled_data": CoupledSampledDataController,
    "sampled_data_per_joint": SampledDataController,
}

__all__ = [
    "CONTROLLERS",
    "Controller",
    "CoupledSampledDataController",
    "DynamicFeedbackLinearization",
    "Feedforward",
    "FeedforwardController",
    "LinearizationTerms",
    "Linearizer",
    "MotorPDController",
    "OuterLoopGains",
    "SampledDataController",
    "StaticFeedbackLinearization",
    "care_gains",
    "compute_feedforward",
    "gains_from_poles",
    "initial_state",
    "lqr_chain_gains",
    "outer_loop",
    "paper_gains",
    "pole_placement_gains",
    "stiffness_command",
]
