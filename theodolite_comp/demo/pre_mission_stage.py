"""Step 2: the pre-mission calibration (paper §4 a-c) on a simulated clock.

The ship is moored; the attitude system was powered on at clock 0 and the
clock counts seconds since. The pre-mission scenario records from the end of
the warm-up to the mission start (the deadline). Whenever the
:class:`~theodolite_comp.procedure.pre_mission.PreMission` machine wants observations it
gets the next window of one target cycle (attitude, both GPS antennas and
theodolite measurements stamped in that window only, as they would arrive on
board), and the clock advances by the window; otherwise it gets a `Tick` and
the clock advances by `TICK_S`. Its regression, sea state and rescoring are
:mod:`theodolite_comp.procedure.pre_mission_batches`; its extrapolation is the database's
Eq. 14 fit over what the swing-table campaign stored; every attempt is stored.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from theodolite_comp.database import RegressionDatabase
from theodolite_comp.demo.campaign import ReferenceFits, paper_fit, reference_fits
from theodolite_comp.demo.options import DemoOptions
from theodolite_comp.demo.runs import (
    NS,
    SimulatedRun,
    attitude_window,
    fix_window,
    simulate_run,
    theodolite_window,
)
from theodolite_comp.errors import EstimationError, TheodoliteCompError
from theodolite_comp.method.compensation import Calibration
from theodolite_comp.method.extrapolation import ExtrapolatedErrors, Extrapolation
from theodolite_comp.procedure.calibration import merge_observations
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.pre_mission import Observation, PreMissionClock, Start, State, Tick
from theodolite_comp.procedure.pre_mission_batches import (
    AttemptSchedule,
    BatchPreMission,
    ObservationBatch,
    batch_pre_mission,
    concat_gps,
    observation_batch,
    pre_mission_config,
)
from theodolite_comp.simulation.scenario import Scenario, simulate

#: Clock step of a Tick, s.
TICK_S = 10.0
#: Database campaign and run of the pre-mission attempts.
CAMPAIGN = "demo-pre-mission"
RUN = "pre-mission"
#: Share of a cycle's nominal samples an attempt must collect per cycle (edges, gaps).
SAMPLE_SHARE = 0.9
#: Most events handed to the machine (a guard; the procedure needs a few hundred).
MAX_EVENTS = 100_000


@dataclass
class ExtrapolationCall:
    """One Eq. 14 evaluation the machine asked for."""

    ks: float
    power_on_s: float | None
    fit: Extrapolation | None
    value: ExtrapolatedErrors | None
    error: str = ""


@dataclass
class PreMissionResult:
    """What the pre-mission calibration did.

    Attributes:
        run: The pre-mission scenario and its bag.
        machine: The state machine after the procedure (history, records, failures).
        decision: Its final state ("accepted", "blended", "extrapolated", "failed").
        outcome: The final record (the calibration in force unless "failed").
        window_s: Length of one observation window (one target cycle), s.
        min_samples: Samples an attempt collects before its regression.
        decisive_batches: The batches of the regression behind the outcome.
        calibrations: The three estimators' calibrations from those batches
            (segmented: the outcome; the two references fitted on the same data).
        references: The reference fits (condition number, failures).
        extrapolations: Every Eq. 14 evaluation, in order.
        attempt_batches: Batches observed by each attempt number.
    """

    run: SimulatedRun
    machine: BatchPreMission
    decision: str
    outcome: CalibrationRecord | None
    window_s: float
    min_samples: int
    decisive_batches: list[ObservationBatch]
    calibrations: dict[str, Calibration | None]
    references: ReferenceFits
    extrapolations: list[ExtrapolationCall] = field(default_factory=list)
    attempt_batches: dict[int, list[ObservationBatch]] = field(default_factory=dict)


def cycle_seconds(scenario: Scenario) -> float:
    """Time the theodolite takes to visit every target once, s."""
    cfg = scenario.config
    return len(scenario.targets) * (cfg.dwell_s + cfg.slew_s)


def premission_duration(options: DemoOptions, cycle_s: float) -> float:
    """Recording long enough for every attempt, its retry waits, and one spare window."""
    attempts = options.max_attempts
    return (
        attempts * options.cycles_per_attempt * cycle_s
        + (attempts - 1) * (options.retry_delay_s + TICK_S)
        + cycle_s
    )


def make_batch(run: SimulatedRun, lo_ns: int, hi_ns: int) -> ObservationBatch:
    """The observation batch of the window [lo_ns, hi_ns): only data stamped in it."""
    data, settings = run.data, run.settings
    attitude = attitude_window(data.attitude, lo_ns, hi_ns)
    gps1 = fix_window(data.gps1, lo_ns, hi_ns)
    gps2 = fix_window(data.gps2, lo_ns, hi_ns)
    theodolite = theodolite_window(data.theodolite, lo_ns, hi_ns)
    return observation_batch(theodolite, attitude, gps1, gps2, settings)


def drive(
    machine: BatchPreMission,
    run: SimulatedRun,
    clock: list[float],
    start: float,
    duration: float,
    cycle_s: float,
) -> tuple[dict[int, list[ObservationBatch]], int]:
    """Hand the machine events until it decides (see the module docstring).

    Args:
        machine: The machine, not started.
        run: The pre-mission recording.
        clock: The simulated clock (s since power-on), advanced in place.
        start: Clock time of the recording's first sample.
        duration: Length of the recording, s.
        cycle_s: Length of one observation window, s.

    Returns:
        The batches each attempt observed, and the last attempt whose regression succeeded.
    """
    attempt_batches: dict[int, list[ObservationBatch]] = {}
    last_success = 0
    machine.handle(Start())
    for _ in range(MAX_EVENTS):
        if machine.state.terminal:
            return attempt_batches, last_success
        t_rel = clock[0] - start
        if machine.wants_observations and t_rel >= 0.0 and t_rel + cycle_s <= duration:
            lo = run.start_ns + round(t_rel * NS)
            batch = make_batch(run, lo, lo + round(cycle_s * NS))
            clock[0] += cycle_s
            attempt_batches.setdefault(machine.attempt, []).append(batch)
            machine.handle(Observation(batch))
            continue
        before = machine.state
        if before not in (State.REGRESS, State.CHECK):
            clock[0] += TICK_S
        after = machine.handle(Tick())
        if before is State.REGRESS and after is State.CHECK:
            last_success = machine.attempt
    msg = f"pre-mission procedure did not finish in {MAX_EVENTS} events ({machine.message})"
    raise TheodoliteCompError(msg)


def simulate_pre_mission(options: DemoOptions, index: int, bag_dir: Path) -> SimulatedRun:
    """The moored recording from the end of the warm-up to the mission start."""
    config: dict[str, Any] = {
        "kind": "pre_mission",
        "sea_state": options.premission_sea_state,
        "seed": options.scenario_seed(index),
        "power_on_s": options.warm_up_s,
    }
    # The cycle (hence the recording's length) depends on the planned targets: probe them.
    cycle_s = cycle_seconds(simulate(duration_s=1.0, **config))
    return simulate_run(RUN, bag_dir, duration_s=premission_duration(options, cycle_s), **config)


def run_pre_mission(
    options: DemoOptions, index: int, bag_dir: Path, db: RegressionDatabase
) -> PreMissionResult:
    """Simulate the pre-mission recording and run the procedure to its decision."""
    return calibrate(options, simulate_pre_mission(options, index, bag_dir), db)


def calibrate(options: DemoOptions, run: SimulatedRun, db: RegressionDatabase) -> PreMissionResult:
    """Run the procedure on a pre-mission recording (:func:`simulate_pre_mission`).

    The recording must start ``options.warm_up_s`` after power-on (its power-on
    duration); the thresholds and tolerance come from ``options``.
    """
    cfg = run.scenario.config
    if cfg.power_on_s != options.warm_up_s:
        msg = (
            f"pre-mission recording powered on {cfg.power_on_s:g} s at its start, "
            f"expected the warm-up {options.warm_up_s:g} s"
        )
        raise TheodoliteCompError(msg)
    cycle_s = cycle_seconds(run.scenario)
    duration = cfg.duration_s
    per_cycle = len(run.scenario.targets) * cfg.dwell_s * cfg.rates.theodolite
    min_samples = max(1, int(SAMPLE_SHARE * options.cycles_per_attempt * per_cycle))
    calls: list[ExtrapolationCall] = []

    def extrapolate(ks: float, power_on_s: float | None) -> ExtrapolatedErrors:
        try:
            fit = db.extrapolate(ks, power_on_s)
        except EstimationError as err:
            calls.append(ExtrapolationCall(ks, power_on_s, None, None, str(err)))
            raise
        value = fit.at(ks)
        calls.append(ExtrapolationCall(ks, power_on_s, fit, value))
        return value

    def store(record: CalibrationRecord) -> None:
        db.store(record, campaign=CAMPAIGN, run=RUN)

    clock = [0.0]
    start = options.warm_up_s  # the recording starts when the warm-up ends
    machine = batch_pre_mission(
        run.settings,
        pre_mission_config(
            run.settings,
            AttemptSchedule(
                warm_up_s=options.warm_up_s,
                window_s=cycle_s,
                min_samples=min_samples,
                retry_delay_s=options.retry_delay_s,
                max_attempts=options.max_attempts,
                windows_per_attempt=options.cycles_per_attempt,
            ),
            tolerance_arcsec=options.tolerance_arcsec,
            sea_state=options.premission_sea_state,
        ),
        PreMissionClock(lambda: clock[0], power_on_at=0.0, deadline=start + duration),
        extrapolate=extrapolate,
        store=store,
        term_history=db.stored_terms,
    )
    attempt_batches, last_success = drive(machine, run, clock, start, duration, cycle_s)
    decisive = attempt_batches.get(last_success, [])
    obs = merge_observations([b.observations for b in decisive]) if decisive else None
    paper = (
        paper_fit(
            [b.observations for b in decisive], run.settings, concat_gps(decisive), "pre-mission"
        )
        if decisive
        else None
    )
    references = reference_fits(obs, "pre-mission", paper)
    calibrations = dict(references.calibrations)
    outcome = machine.outcome
    in_force = outcome is not None and outcome.in_force
    calibrations["motion_model"] = outcome if in_force else None
    return PreMissionResult(
        run=run,
        machine=machine,
        decision=machine.state.value,
        outcome=outcome,
        window_s=cycle_s,
        min_samples=min_samples,
        decisive_batches=decisive,
        calibrations=calibrations,
        references=references,
        extrapolations=calls,
        attempt_batches=attempt_batches,
    )
