"""Compensate a stream of theodolite measurements: the one path of the node and the bag tool.

Each measurement gets the attitude interpolated to its own stamp (plus the
calibration's clock offset: the attitude stamped ``t + time_offset``), then
:func:`theodolite_comp.method.compensation.compensate` (Eq. 6, 16). A measurement
that cannot be computed (no attitude at its epoch, a frame other than the
deck frame, non-finite or impossible angles) is INVALID with its reason
counted; every input leads to exactly one output.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.config import Settings
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.attitude import attitude_derivatives
from theodolite_comp.method.compensation import (
    COMPENSATED,
    INVALID,
    UNCOMPENSATED,
    Calibration,
    CompensationResult,
    MeasurementNoise,
    compensate,
)
from theodolite_comp.method.validation import AZIMUTH_LIMIT, HALF_PI
from theodolite_comp.procedure.observations import (
    DEFAULT_MAX_ATTITUDE_GAP,
    attitude_at,
    seconds,
)
from theodolite_comp.procedure.series import AttitudeSeries, TheodoliteSeries

#: Why a measurement is INVALID (0 = it is not).
REASONS = {
    1: "no attitude at the epoch (gap, stale, or outside the record)",
    2: "frame_id is not the deck frame",
    3: "azimuth or elevation not finite or out of range",
}


@dataclass(frozen=True)
class CompensatedBatch:
    """One output per input measurement."""

    result: CompensationResult
    invalid_reason: NDArray[np.uint8]  # per sample, a key of REASONS or 0
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def status_counts(self) -> dict[str, int]:
        s = self.result.status
        return {
            "compensated": int(np.count_nonzero(s == COMPENSATED)),
            "uncompensated": int(np.count_nonzero(s == UNCOMPENSATED)),
            "invalid": int(np.count_nonzero(s == INVALID)),
        }


def compensate_measurements(
    measurements: TheodoliteSeries,
    attitude: AttitudeSeries,
    calibration: Calibration | None,
    *,
    method: str = "linearized",
    max_attitude_gap: float = DEFAULT_MAX_ATTITUDE_GAP,
    deck_frame_id: str = "",
    noise: MeasurementNoise | None = None,
) -> CompensatedBatch:
    """Compensated station angles of every measurement (see the module docstring).

    Args:
        measurements: Theodolite measurements (deck frame), any order.
        attitude: Measured attitude, sorted by stamp.
        calibration: The calibration in force; None = UNCOMPENSATED pass-through.
        method: "linearized" (Eq. 6, 16) or "exact".
        max_attitude_gap: Longest attitude gap interpolated across, s.
        deck_frame_id: Required frame_id of the measurements; "" accepts any.
        noise: Random errors of one reading (theodolite, attitude) for the
            outputs' standard deviations (:func:`measurement_noise` of the settings).
    """
    a = measurements.azimuth.astype(np.float64, copy=True)
    e = measurements.elevation.astype(np.float64, copy=True)
    reason = np.zeros(a.size, dtype=np.uint8)
    with np.errstate(invalid="ignore"):
        bad_angle = ~(
            np.isfinite(a) & np.isfinite(e) & (np.abs(a) <= AZIMUTH_LIMIT) & (np.abs(e) <= HALF_PI)
        )
    reason[bad_angle] = 3
    if deck_frame_id:
        reason[(measurements.frame_id != deck_frame_id) & (reason == 0)] = 2
    origin = int(attitude.stamp_ns[0]) if len(attitude) else 0
    # The attitude valid at a measurement is the one stamped time_offset later (METHOD.md §9).
    tau = float(getattr(calibration, "time_offset", 0.0)) if calibration is not None else 0.0
    epochs = measurements.stamp_ns + round(tau * 1e9)
    att, ok = attitude_at(attitude, epochs, origin, max_attitude_gap)
    reason[~ok & (reason == 0)] = 1
    bad = reason != 0
    a[bad] = np.nan  # compensate() reports non-finite samples as INVALID
    e[bad] = np.nan
    rates = None
    if len(attitude) >= 3 and calibration is not None and calibration.covariance is not None:
        rates = attitude_derivatives(
            seconds(epochs, origin),
            seconds(attitude.stamp_ns, origin),
            attitude.roll,
            attitude.pitch,
            attitude.heading,
        ).rate
    result = compensate(
        a,
        e,
        att.roll,
        att.pitch,
        att.heading,
        calibration=calibration,
        method=method,
        noise=noise,
        rates=rates,
    )
    counts = Counter(REASONS[int(k)] for k in reason[bad])
    return CompensatedBatch(result, reason, dict(counts))


def measurement_noise(settings: Settings) -> MeasurementNoise:
    """The random errors of one reading that the settings give (arcseconds there, rad here)."""
    roll, pitch, heading = settings.attitude_noise_arcsec
    return MeasurementNoise(
        theodolite=settings.theodolite_noise_arcsec * ARCSEC,
        roll=roll * ARCSEC,
        pitch=pitch * ARCSEC,
        heading=heading * ARCSEC,
    )
