"""A simulated scenario as the procedure's inputs, without the bag round trip.

The offline tools read bags into these same series (their equality with a bag
read is tested in test_offline_tools); many-seed statistics use this shortcut
to stay fast. Truth values come from the simulator (never from the code
under test).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from theodolite_comp.config import Settings, settings_from_parameters
from theodolite_comp.method.angles import angle_difference, to_arcsec
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.method.compensation import INVALID, Calibration
from theodolite_comp.procedure.calibration import GpsEpochs, paired_gps_epochs
from theodolite_comp.procedure.compensation_options import CompensationOptions, measurement_noise
from theodolite_comp.procedure.observations import ObservationSet, observe_targets, station_track
from theodolite_comp.procedure.series import (
    AttitudeSeries,
    FixSeries,
    TheodoliteSeries,
    sorted_attitude_series,
    sorted_fix_series,
)
from theodolite_comp.procedure.stream_compensation import (
    CompensatedBatch,
    compensate_measurements,
)
from theodolite_comp.simulation.bag_output import scenario_parameters
from theodolite_comp.simulation.scenario import Scenario
from theodolite_comp.simulation.wire import DECK_FRAME


@dataclass(frozen=True)
class ScenarioInputs:
    """What `regress` and `compensate` read from a scenario's bag, and its settings."""

    scenario: Scenario
    settings: Settings
    theodolite: TheodoliteSeries
    attitude: AttitudeSeries
    gps1: FixSeries
    gps2: FixSeries

    def observations(self) -> ObservationSet:
        track = station_track(self.gps1, self.gps2, self.attitude, self.settings)
        return observe_targets(self.theodolite, self.attitude, track, self.settings)

    def gps_epochs(self) -> GpsEpochs | None:
        return paired_gps_epochs(self.gps1, self.gps2, self.attitude)

    def true_mean_error(self) -> np.ndarray:
        """The true mean attitude error over the measurement epochs (rad): the floor's."""
        th = self.scenario.theodolite
        return np.array([th.err_roll.mean(), th.err_pitch.mean(), th.err_heading.mean()])

    def floor_rms_arcsec(self, time_offset: float = 0.0) -> tuple[float, float]:
        """The true-bias floor (″): compensated with the true mean attitude error (at the true
        epochs: the attitude taken ``time_offset`` after each stamp)."""
        roll, pitch, heading = (float(v) for v in self.true_mean_error())
        floor = AttitudeErrorModel(
            roll, pitch, heading, calibration_id="floor", time_offset=time_offset
        )
        return self.rms_after_arcsec(self.compensate(floor))

    def compensate(self, calibration: Calibration | None) -> CompensatedBatch:
        return compensate_measurements(
            self.theodolite,
            self.attitude,
            calibration,
            CompensationOptions(noise=measurement_noise(self.settings)),
        )

    def rms_after_arcsec(self, batch: CompensatedBatch) -> tuple[float, float]:
        """RMS of compensated minus true station angles (″), valid outputs only."""
        r = batch.result
        ok = r.status != INVALID
        th = self.scenario.theodolite
        da = to_arcsec(angle_difference(r.azimuth[ok], th.ca_true[ok]))
        de = to_arcsec(r.elevation[ok] - th.ce_true[ok])
        return float(np.sqrt(np.mean(da * da))), float(np.sqrt(np.mean(de * de)))


def scenario_inputs(scenario: Scenario) -> ScenarioInputs:
    """The scenario's series (as a bag of it would read) and its parameter file's settings."""
    params = scenario_parameters(scenario)["/**"]["ros__parameters"]
    th = scenario.theodolite
    theodolite = TheodoliteSeries(
        th.stamp_ns, th.target_id, th.azimuth, th.elevation, np.full(len(th), DECK_FRAME)
    )
    a = scenario.attitude
    attitude = sorted_attitude_series(a.stamp_ns, a.roll, a.pitch, a.heading, "attitude")
    fixes = [
        sorted_fix_series(
            g.stamp_ns,
            g.latitude_deg,
            g.longitude_deg,
            g.altitude_m,
            np.tile(g.covariance, (len(g), 1)),
            np.full(len(g), 2, dtype=np.int8),
        )
        for g in (scenario.gps1, scenario.gps2)
    ]
    return ScenarioInputs(
        scenario,
        settings_from_parameters(params),
        theodolite,
        attitude,
        fixes[0],
        fixes[1],
    )
