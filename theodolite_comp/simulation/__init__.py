"""Scenario simulator: ship or swing-table motion, attitude-system errors, GPS, theodolite.

Pure Python and numpy, seeded, vectorized; see ``docs/simulation.md``. The
live publisher (rclpy) is :mod:`theodolite_comp.simulation.live`, imported
on demand.
"""

from theodolite_comp.simulation.bag_output import BagSummary, read_truth, write_scenario_bag
from theodolite_comp.simulation.error_model import MOTION_ERROR_FORMS, ErrorModel, MotionError
from theodolite_comp.simulation.scenario import Rates, Scenario, ScenarioConfig, simulate
from theodolite_comp.simulation.sea_states import SEA_STATE_TABLE, ShipResponse, motion_spec
from theodolite_comp.simulation.targets import AircraftTrack, SimTarget, plan_targets

__all__ = [
    "MOTION_ERROR_FORMS",
    "SEA_STATE_TABLE",
    "AircraftTrack",
    "BagSummary",
    "ErrorModel",
    "MotionError",
    "Rates",
    "Scenario",
    "ScenarioConfig",
    "ShipResponse",
    "SimTarget",
    "motion_spec",
    "plan_targets",
    "read_truth",
    "simulate",
    "write_scenario_bag",
]
