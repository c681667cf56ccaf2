"""The pre-mission state machine's injected work, for real data batches.

:class:`theodolite_comp.procedure.pre_mission.PreMission` depends on no implementation:
it is given a regression, a sea-state estimator and a rescorer over
"batches". Here a batch is what arrives during an observation window: the
usable target observations, the attitude record and the two-antenna GPS
epochs of that window. The calibration node and the demo both use these.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from theodolite_comp.config import Settings
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.attitude import Attitude
from theodolite_comp.method.attitude_error import residual_rms_after
from theodolite_comp.method.attitude_errors import AttitudeErrors
from theodolite_comp.method.geodesy import Geodetic
from theodolite_comp.method.motion_terms import MotionModel
from theodolite_comp.method.sea_state import SeaState
from theodolite_comp.procedure.attempt_records import RegressionEstimate
from theodolite_comp.procedure.calibration import (
    GpsEpochs,
    merge_observations,
    paired_gps_epochs,
    regress,
    sea_state_of,
)
from theodolite_comp.procedure.calibration_record import Source
from theodolite_comp.procedure.observations import ObservationSet, observe_targets, station_track
from theodolite_comp.procedure.pre_mission import (
    Extrapolator,
    PreMission,
    PreMissionClock,
    PreMissionConfig,
    PreMissionWork,
    Store,
    TermHistory,
)
from theodolite_comp.procedure.series import (
    AttitudeSeries,
    FixSeries,
    TheodoliteSeries,
    sorted_attitude_series,
)


@dataclass(frozen=True)
class ObservationBatch:
    """One window of pre-mission data; ``len()`` = usable target observations."""

    observations: ObservationSet
    attitude: AttitudeSeries
    gps: GpsEpochs | None = None

    def __len__(self) -> int:
        return len(self.observations)

    @property
    def received(self) -> int:
        """Theodolite measurements and attitude samples that came in the window, used or
        not: 0 when nothing flows (what `PreMission` fails an attempt at once for)."""
        measurements = len(self.observations) + sum(self.observations.excluded.values())
        return measurements + int(self.attitude.stamp_ns.size) + len(self.attitude.excluded)


BatchPreMission = PreMission[ObservationBatch]
"""The pre-mission procedure over observation batches (what `batch_pre_mission` makes)."""


def observation_batch(
    theodolite: TheodoliteSeries,
    attitude: AttitudeSeries,
    gps1: FixSeries | None,
    gps2: FixSeries | None,
    settings: Settings,
) -> ObservationBatch:
    """The batch of one window's data: T from both antennas, the target observations,
    and the two-antenna epochs of Eq. 12 (as the offline `regress` builds them)."""
    track = station_track(gps1, gps2, attitude, settings)
    observations = observe_targets(theodolite, attitude, track, settings)
    return ObservationBatch(observations, attitude, paired_gps_epochs(gps1, gps2, attitude))


def concat_gps(batches: Sequence[ObservationBatch]) -> GpsEpochs | None:
    """The two-antenna epochs of some batches together (None when none has any)."""
    parts = [b.gps for b in batches if b.gps is not None and len(b.gps) > 0]
    if not parts:
        return None

    def cat(get: str, field: str) -> np.ndarray:
        return np.concatenate([np.atleast_1d(getattr(getattr(p, get), field)) for p in parts])

    return GpsEpochs(
        Geodetic(cat("antenna1", "lat"), cat("antenna1", "lon"), cat("antenna1", "h")),
        Geodetic(cat("antenna2", "lat"), cat("antenna2", "lon"), cat("antenna2", "h")),
        Attitude(cat("attitude", "roll"), cat("attitude", "pitch"), cat("attitude", "heading")),
    )


@dataclass(frozen=True)
class BatchRegressor:
    """Eq. 7-12 over all batches of an attempt (the state machine's `Regressor`)."""

    settings: Settings

    def __call__(self, batches: Sequence[ObservationBatch], /) -> RegressionEstimate:
        outcome = regress([b.observations for b in batches], self.settings, concat_gps(batches))
        return outcome.estimate()


def sea_state_of_batches(batches: Sequence[ObservationBatch], /) -> SeaState:
    """Ks and the swing (Eq. 13) of the attempt's attitude (the state machine's estimator)."""

    def cat(name: str) -> np.ndarray:
        return np.concatenate([getattr(b.attitude, name) for b in batches])

    merged = sorted_attitude_series(
        cat("stamp_ns"), cat("roll"), cat("pitch"), cat("heading"), "attitude"
    )
    return sea_state_of(merged)


def rescore_batches(
    batches: Sequence[ObservationBatch],
    errors: AttitudeErrors,
    /,
    motion: MotionModel | None = None,
) -> tuple[float, float]:
    """Residual RMS (azimuth, elevation) after correcting by the given errors (rad) and
    motion terms."""
    return residual_rms_after(merge_observations([b.observations for b in batches]), errors, motion)


#: Observation windows an attempt may overrun before it fails ("no observation possible").
OBSERVE_SLACK_WINDOWS = 2


@dataclass(frozen=True)
class AttemptSchedule:
    """The procedure's attempts in observation windows of ``window_s`` seconds.

    Attributes:
        warm_up_s: the attitude system's settling time after power-on.
        window_s: one observation window, s.
        min_samples: samples an attempt collects before its regression.
        retry_delay_s: wait between a failed attempt and the next.
        max_attempts: attempts before finalizing (Eq. 15 blend).
        windows_per_attempt: windows an attempt observes; it fails when it has not
            collected ``min_samples`` within `OBSERVE_SLACK_WINDOWS` windows more.
    """

    warm_up_s: float
    window_s: float
    min_samples: int
    retry_delay_s: float
    max_attempts: int
    windows_per_attempt: int = 1

    @property
    def observe_timeout_s(self) -> float:
        """How long an attempt may observe before it fails ("no observation possible")."""
        return (self.windows_per_attempt + OBSERVE_SLACK_WINDOWS) * self.window_s


def pre_mission_config(
    settings: Settings,
    schedule: AttemptSchedule,
    *,
    tolerance_arcsec: float | None = None,
    require_extrapolation: bool = False,
    source: Source = "pre_mission",
    ship_id: str = "",
    device_id: str = "",
    sea_state: int | None = None,
) -> PreMissionConfig:
    """The state machine's thresholds for the attempts of ``schedule``.

    The tolerance is the same on every axis (``tolerance_arcsec``, default the
    settings' ``agreement_tolerance_arcsec``); ``source`` to ``sea_state`` go
    into the records' conditions.

    Raises:
        InputError: a threshold out of range (see `PreMissionConfig`).
    """
    arcsec = settings.agreement_tolerance_arcsec if tolerance_arcsec is None else tolerance_arcsec
    tolerance = arcsec * ARCSEC
    return PreMissionConfig(
        tolerance_roll=tolerance,
        tolerance_pitch=tolerance,
        tolerance_heading=tolerance,
        warm_up_s=schedule.warm_up_s,
        min_samples=schedule.min_samples,
        observe_timeout_s=schedule.observe_timeout_s,
        retry_delay_s=schedule.retry_delay_s,
        max_attempts=schedule.max_attempts,
        require_extrapolation=require_extrapolation,
        source=source,
        ship_id=ship_id,
        device_id=device_id,
        sea_state=sea_state,
    )


def batch_pre_mission(
    settings: Settings,
    config: PreMissionConfig,
    clock: PreMissionClock,
    *,
    extrapolate: Extrapolator,
    store: Store,
    new_id: Callable[[], str] | None = None,
    term_history: TermHistory | None = None,
) -> BatchPreMission:
    """The pre-mission procedure over observation batches, with this module's injected work.

    The regression (`BatchRegressor`), the sea state (`sea_state_of_batches`)
    and the rescoring of a blend (`rescore_batches`) are the same for the
    calibration node and the demo; the database, the clock and the deadline
    are theirs.
    """
    work = PreMissionWork[ObservationBatch](
        regress=BatchRegressor(settings),
        sea_state=sea_state_of_batches,
        extrapolate=extrapolate,
        store=store,
        rescore=rescore_batches,
        term_history=term_history,
    )
    return PreMission(config, work, clock, new_id=new_id)
