"""Core types: discrete models, frequency response data, filters, loops, shared numerics.

Nothing here knows about learning filter designs, H-infinity or the case studies.
"""

from mimoilc.core.closedloop import ClosedLoop, closed_loop
from mimoilc.core.feedback import LoopProperties, lead_controller, lead_filter, loop_properties
from mimoilc.core.filters import PreviewFilter, ZeroPhaseFilter, butterworth_gain
from mimoilc.core.frf import FRF, response_on
from mimoilc.core.linalg import default_grid, enriched_grid, sigma_max
from mimoilc.core.reference import FourthOrderProfile, design_fourth_order, fourth_order_profile
from mimoilc.core.systems import StateSpaceModel, as_model, check_same_ts, check_signal

__all__ = [
    "ClosedLoop", "closed_loop", "LoopProperties", "lead_controller", "lead_filter",
    "loop_properties", "PreviewFilter", "ZeroPhaseFilter", "butterworth_gain", "FRF",
    "response_on", "default_grid", "enriched_grid", "sigma_max", "FourthOrderProfile",
    "design_fourth_order", "fourth_order_profile", "StateSpaceModel", "as_model",
    "check_same_ts", "check_signal",
]
