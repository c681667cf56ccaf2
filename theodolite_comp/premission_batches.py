"""The pre-mission state machine's injected work, for real data batches.

:class:`theodolite_comp.premission.PreMission` depends on no implementation:
it is given a regression, a sea-state estimator and a rescorer over
"batches". Here a batch is what arrives during an observation window: the
usable target observations, the attitude record and the two-antenna GPS
epochs of that window. The calibration node and the demo both use these.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from theodolite_comp.attitude import Attitude
from theodolite_comp.bag_data import AttitudeSeries, sorted_attitude_series
from theodolite_comp.calibration import (
    GpsEpochs,
    merge_observations,
    regress,
    residual_rms_after,
    sea_state_of,
)
from theodolite_comp.config import Settings
from theodolite_comp.geodesy import Geodetic
from theodolite_comp.premission import RegressionEstimate
from theodolite_comp.sea_state import SeaState
from theodolite_comp.target_observations import ObservationSet


@dataclass(frozen=True)
class ObservationBatch:
    """One window of pre-mission data; ``len()`` = usable target observations."""

    observations: ObservationSet
    attitude: AttitudeSeries
    gps: GpsEpochs | None = None

    def __len__(self) -> int:
        return len(self.observations)


def _concat_gps(batches: Sequence[ObservationBatch]) -> GpsEpochs | None:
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
        outcome = regress([b.observations for b in batches], self.settings, _concat_gps(batches))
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
    batches: Sequence[ObservationBatch], err_roll: float, err_pitch: float, err_heading: float, /
) -> tuple[float, float]:
    """Residual RMS (azimuth, elevation) after correcting by the given errors (rad)."""
    return residual_rms_after(
        merge_observations([b.observations for b in batches]), err_roll, err_pitch, err_heading
    )
