"""Step 6: the attitude system's clock 5 ms late, with and without the estimate of it.

A shipboard theodolite and the INS rarely share a perfect clock (METHOD.md §9).
The pre-mission recording and a mission segment here have their attitude
stamped ``CLOCK_OFFSET_S`` late (the simulator's ``clock_offset_s`` is its
negative: the theodolite's clock ahead). The paper's constant model is
calibrated twice, with the clock offset estimated (the default) and with it
ignored, and once more as configured (the offset with the motion terms that
earn their place: a term in a rate could stand in for an offset, so the
constants-only pair shows the offset's own effect); the mission is compensated
with each and held against its synchronised floor: the true mean attitude
error at the true epochs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from theodolite_comp.demo.evaluate import Residuals, compensate_run, floor_model, truth_residuals
from theodolite_comp.demo.options import DemoOptions
from theodolite_comp.demo.runs import SimulatedRun, simulate_run
from theodolite_comp.errors import EstimationError
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.procedure.calibration import RegressionOutcome, paired_gps_epochs, regress
from theodolite_comp.procedure.observations import observe_targets, station_track

#: The attitude stamps' lateness, s (CONTRACT time_offset).
CLOCK_OFFSET_S = 0.005


@dataclass(frozen=True)
class ClockOffsetCase:
    """One way of calibrating, and the mission compensated with it.

    Attributes:
        outcome: The calibration (None when it failed).
        refusal: Why it failed ("" when it did not).
        after: The mission's residuals after compensation.
    """

    outcome: RegressionOutcome | None
    refusal: str
    after: Residuals


@dataclass(frozen=True)
class ClockOffsetResult:
    """Step 6's result.

    Attributes:
        run: The pre-mission recording with the late attitude stamps.
        mission: The mission segment with them too.
        time_offset: The true clock offset, s.
        estimated: The constants calibrated with the offset estimated.
        ignored: The constants calibrated with it ignored (``estimate_time_offset: false``).
        configured: As configured: the offset estimated, with the motion terms.
        floor: The mission compensated with its true mean error at the true epochs.
        before: The mission without compensation.
    """

    run: SimulatedRun
    mission: SimulatedRun
    time_offset: float
    estimated: ClockOffsetCase
    ignored: ClockOffsetCase
    configured: ClockOffsetCase
    floor: Residuals
    before: Residuals


def _case(
    run: SimulatedRun, mission: SimulatedRun, *, estimate: bool, motion: bool = False
) -> ClockOffsetCase:
    data = run.data
    settings = dataclasses.replace(run.settings, estimate_time_offset=estimate)
    if not motion:
        settings = dataclasses.replace(settings, motion_terms="none")
    observations = observe_targets(
        data.theodolite,
        data.attitude,
        station_track(data.gps1, data.gps2, data.attitude, settings),
        settings,
    )
    try:
        outcome = regress(
            observations, settings, paired_gps_epochs(data.gps1, data.gps2, data.attitude)
        )
    except EstimationError as err:
        empty = Residuals.pooled([])
        return ClockOffsetCase(None, str(err), empty)
    model = dataclasses.replace(
        AttitudeErrorModel.from_estimate(outcome.result, "clock-offset"),
        time_offset=outcome.time_offset,
    )
    after = truth_residuals(mission, compensate_run(mission, model), raw=False)
    return ClockOffsetCase(outcome, "", after)


def run_clock_offset(options: DemoOptions, index: int, bag_dir: Path) -> ClockOffsetResult:
    """Simulate the late-stamped recording and mission, calibrate both ways, compare."""
    common = {
        "sea_state": options.mission_sea_state + 1,  # enough motion for the offset to matter
        "clock_offset_s": -CLOCK_OFFSET_S,
        "power_on_s": options.warm_up_s,
    }
    run = simulate_run(
        "clock-offset-pre-mission",
        bag_dir,
        kind="pre_mission",
        duration_s=options.coastal_duration_s,
        seed=options.scenario_seed(index),
        **common,
    )
    mission = simulate_run(
        "clock-offset-mission",
        bag_dir,
        kind="mission",
        duration_s=options.mission_duration_s,
        seed=options.scenario_seed(index + 1),
        mission_segments=1,
        **common,
    )
    truth = floor_model(mission)
    synchronised = dataclasses.replace(truth, time_offset=CLOCK_OFFSET_S)
    return ClockOffsetResult(
        run=run,
        mission=mission,
        time_offset=CLOCK_OFFSET_S,
        estimated=_case(run, mission, estimate=True),
        ignored=_case(run, mission, estimate=False),
        configured=_case(run, mission, estimate=True, motion=True),
        floor=truth_residuals(mission, compensate_run(mission, synchronised), raw=False),
        before=truth_residuals(mission, compensate_run(mission, None), raw=True),
    )
