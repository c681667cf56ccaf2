"""The in-mission estimate over a stream (procedure/in_mission.py): the same numbers however
the measurements come, the windows on the clock's grid, every measurement accounted for."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from in_mission_scenarios import flexure_errors
from scenario_series import ScenarioInputs, scenario_inputs

from theodolite_comp.method.mission_motion import IN_MISSION, PRIOR_NOT_TRACKED
from theodolite_comp.procedure.calibration import (
    conditions_of,
    record_from_outcome,
    regress,
    sea_state_of,
)
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.compensation_options import (
    CompensationOptions,
    InMissionEstimation,
    measurement_noise,
)
from theodolite_comp.procedure.in_mission import (
    CAUSAL,
    LATE,
    NO_STATION,
    SMOOTHED,
    InMissionStream,
    settings_stream,
)
from theodolite_comp.procedure.observations import StationTrack, station_track
from theodolite_comp.procedure.series import TheodoliteSeries
from theodolite_comp.procedure.stream_compensation import compensate_measurements
from theodolite_comp.simulation.scenario import simulate


@pytest.fixture(scope="module")
def case() -> tuple[ScenarioInputs, CalibrationRecord, StationTrack]:
    errors = flexure_errors(4)
    pre = scenario_inputs(
        simulate(kind="pre_mission", sea_state=4, duration_s=300.0, seed=3, errors=errors)
    )
    outcome = regress(pre.observations(), pre.settings, pre.gps_epochs())
    calibration = record_from_outcome(
        outcome,
        decision="accepted",
        conditions=conditions_of(sea_state_of(pre.attitude), source="pre_mission"),
    )
    mission = scenario_inputs(
        simulate(
            kind="mission", sea_state=4, duration_s=150.0, seed=4, errors=errors, mission_segments=1
        )
    )
    track = station_track(mission.gps1, mission.gps2, mission.attitude, mission.settings)
    return mission, calibration, track


def _stream(mission: ScenarioInputs, calibration: CalibrationRecord) -> InMissionStream:
    stream = settings_stream(calibration, mission.settings, keep_windows=True)
    assert stream is not None
    return stream


def _run(
    mission: ScenarioInputs,
    calibration: CalibrationRecord,
    track: StationTrack | None,
    sizes: list[int] | None,
    mode: str = CAUSAL,
) -> tuple[np.ndarray, InMissionStream]:
    """Compensate in batches of the given sizes (None: all at once); the azimuths."""
    stream = _stream(mission, calibration)
    th = mission.theodolite
    noise = measurement_noise(mission.settings)
    if sizes is None:
        batch = compensate_measurements(
            th,
            mission.attitude,
            calibration,
            CompensationOptions(noise=noise),
            InMissionEstimation(stream, track, mode),
        )
        return batch.result.azimuth, stream
    out, start = [], 0
    for size in sizes:
        rows = slice(start, start + size)
        part = TheodoliteSeries(
            th.stamp_ns[rows],
            th.target_id[rows],
            th.azimuth[rows],
            th.elevation[rows],
            th.frame_id[rows],
        )
        batch = compensate_measurements(
            part,
            mission.attitude,
            calibration,
            CompensationOptions(noise=noise),
            InMissionEstimation(stream, track, mode),
        )
        out.append(batch.result.azimuth)
        start += size
    return np.concatenate(out), stream


def test_batches_of_any_size_give_the_same_numbers(
    case: tuple[ScenarioInputs, CalibrationRecord, StationTrack],
) -> None:
    mission, calibration, track = case
    whole, stream = _run(mission, calibration, track, None)
    assert stream.report(CAUSAL).estimate.status == IN_MISSION
    rng = np.random.default_rng(1)
    n = len(mission.theodolite)
    sizes: list[int] = []
    while sum(sizes) < n:
        sizes.append(int(rng.integers(1, 400)))
    sizes[-1] -= sum(sizes) - n
    batched, other = _run(mission, calibration, track, sizes)
    np.testing.assert_allclose(batched, whole, rtol=0, atol=1e-12)
    assert other.report(CAUSAL).samples_used == stream.report(CAUSAL).samples_used


def test_windows_sit_on_the_clocks_grid(
    case: tuple[ScenarioInputs, CalibrationRecord, StationTrack],
) -> None:
    mission, calibration, track = case
    _, stream = _run(mission, calibration, track, None)
    window_ns = round(stream.options.window_s * 1e9)
    first = int(mission.theodolite.stamp_ns.min())
    # The measurements' windows, from the epoch: not from the first measurement.
    assert set(stream._windows.windows) <= set(
        np.unique(mission.theodolite.stamp_ns // window_ns).tolist()
    )
    assert stream._windows.windows[0] == first // window_ns


def test_the_causal_estimate_of_a_window_knows_only_the_windows_before(
    case: tuple[ScenarioInputs, CalibrationRecord, StationTrack],
) -> None:
    mission, calibration, track = case
    _, stream = _run(mission, calibration, track, None)
    stamps = mission.theodolite.stamp_ns
    which, estimates = stream.estimates_for(stamps, CAUSAL)
    first = stamps // round(stream.options.window_s * 1e9) == stamps.min() // round(
        stream.options.window_s * 1e9
    )
    # The first window's measurements: nothing before them, the calibration's terms.
    assert {estimates[j].status for j in np.unique(which[first])} == {PRIOR_NOT_TRACKED}
    later = [estimates[j] for j in np.unique(which[~first])]
    assert any(e.status == IN_MISSION for e in later)
    smoothed_which, smoothed = stream.estimates_for(stamps, SMOOTHED)
    assert all(smoothed[j].status == IN_MISSION for j in np.unique(smoothed_which))


def test_every_measurement_is_accounted_for(
    case: tuple[ScenarioInputs, CalibrationRecord, StationTrack],
) -> None:
    mission, calibration, track = case
    azimuth, stream = _run(mission, calibration, None, None)  # no station: none enters
    report = stream.report(CAUSAL)
    assert report.samples_used == 0 and report.estimate.status == PRIOR_NOT_TRACKED
    # Every measurement with an attitude (the one before the first attitude sample is INVALID).
    assert report.samples_not_used == {NO_STATION: int(np.count_nonzero(np.isfinite(azimuth)))}
    # A late batch (its window closed) is compensated, counted, not used.
    th = mission.theodolite
    late = _stream(mission, calibration)
    noise = measurement_noise(mission.settings)
    order = np.argsort(th.stamp_ns)
    tail, head = order[len(order) // 2 :], order[: len(order) // 2]
    for rows in (tail, head):
        part = TheodoliteSeries(
            th.stamp_ns[rows],
            th.target_id[rows],
            th.azimuth[rows],
            th.elevation[rows],
            th.frame_id[rows],
        )
        batch = compensate_measurements(
            part,
            mission.attitude,
            calibration,
            CompensationOptions(noise=noise),
            InMissionEstimation(late, track),
        )
        # Late or not, each is answered (the first measurement has no attitude yet).
        assert batch.status_counts["compensated"] + batch.status_counts["invalid"] == len(rows)
        assert batch.status_counts["invalid"] <= 1
        if rows is head:
            late_ones = batch.status_counts["compensated"]
    counts = late.report(CAUSAL).samples_not_used
    assert counts[LATE] == late_ones


def test_a_periodic_record_takes_what_came_since_the_last(
    case: tuple[ScenarioInputs, CalibrationRecord, StationTrack],
) -> None:
    mission, calibration, track = case
    _, stream = _run(mission, calibration, track, None, SMOOTHED)
    report, first, last = stream.take_total()
    assert report.windows_used >= 5 and report.estimate.status == IN_MISSION
    # The epochs (stamp + clock offset) of the first and last measurement that entered.
    tau = round(calibration.time_offset * 1e9)
    stamps = mission.theodolite.stamp_ns + tau
    assert stamps.min() <= first < stamps.min() + 200_000_000
    assert stamps.max() - 200_000_000 < last <= stamps.max()
    again, _, _ = stream.take_total()
    assert again.windows_used == 0 and again.estimate.status == PRIOR_NOT_TRACKED


def test_the_constants_and_the_clock_offset_stay_the_calibrations(
    case: tuple[ScenarioInputs, CalibrationRecord, StationTrack],
) -> None:
    mission, calibration, _ = case
    stream = _stream(mission, calibration)
    assert stream.constants is not None
    assert (stream.constants.err_roll, stream.constants.err_heading) == (
        calibration.err_roll,
        calibration.err_heading,
    )
    assert (
        stream.constants.time_offset == calibration.time_offset and stream.constants.motion is None
    )
    # Its motion terms are the prior, with their centres: nothing else of it changes.
    motion = calibration.motion
    assert motion is not None
    for name, c, centre in zip(motion.terms, motion.coefficients, motion.centres, strict=True):
        k = stream.prior.terms.index(name)
        assert stream.prior.mean[k] == c and stream.prior.centres[k] == centre
    off = dataclasses.replace(mission.settings, in_mission=False)
    assert settings_stream(calibration, off, keep_windows=True) is None
    assert settings_stream(None, mission.settings, keep_windows=True) is None
