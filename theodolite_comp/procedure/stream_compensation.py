"""Compensate a stream of theodolite measurements: the one path of the node and the bag tool.

Each measurement gets the attitude interpolated to its own stamp (plus the
calibration's clock offset: the attitude stamped ``t + time_offset``), then
:func:`theodolite_comp.method.compensation.compensate` (Eq. 6, 16). A measurement
that cannot be computed is INVALID with its reason counted; every input leads
to exactly one output. The reasons, the first that applies:

* its azimuth or elevation fails the sample rule
  (:mod:`theodolite_comp.procedure.sample_validation`: not finite, out of range);
* its frame is not the deck frame;
* it is interpolated from an excluded attitude sample (one the rule refused,
  or a stamp with conflicting values), named with that sample's topic and reason;
* there is no attitude at its epoch (a gap, stale, or outside the record).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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
from theodolite_comp.procedure.observations import (
    DEFAULT_MAX_ATTITUDE_GAP,
    attitude_at,
    excluded_attitude_reason,
    seconds,
)
from theodolite_comp.procedure.sample_validation import Codes, Tally
from theodolite_comp.procedure.series import AttitudeSeries, TheodoliteSeries

NO_ATTITUDE = "no attitude at the epoch (gap, stale, or outside the record)"
WRONG_FRAME = "frame_id is not the deck frame"


@dataclass(frozen=True)
class CompensatedBatch:
    """One output per input measurement.

    Attributes:
        result: The compensated angles and statuses.
        invalid_reason: Per measurement, 0 or 1 + the index of its reason in `reasons`.
        reasons: The reasons of the INVALID measurements.
    """

    result: CompensationResult
    invalid_reason: Codes
    reasons: tuple[str, ...] = ()

    @property
    def counts(self) -> dict[str, int]:
        """Reason → INVALID measurements."""
        tally = np.bincount(self.invalid_reason, minlength=len(self.reasons) + 1)
        return {r: int(tally[k]) for k, r in enumerate(self.reasons, 1) if tally[k]}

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
    tally = Tally(a.size)
    tally.add_verdicts(measurements.verdicts())
    if deck_frame_id:
        tally.add(WRONG_FRAME, measurements.frame_id != deck_frame_id)
    # The attitude valid at a measurement is the one stamped time_offset later (METHOD.md §9).
    tau = float(getattr(calibration, "time_offset", 0.0)) if calibration is not None else 0.0
    epochs = measurements.stamp_ns + round(tau * 1e9)
    tally.add_verdicts(
        attitude.excluded_near(epochs),
        lambda reason: excluded_attitude_reason(attitude, reason),
    )
    origin = int(attitude.stamp_ns[0]) if len(attitude) else 0
    att, ok = attitude_at(attitude, epochs, origin, max_attitude_gap)
    tally.add(NO_ATTITUDE, ~ok)
    found = tally.verdicts()
    bad = ~found.usable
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
    return CompensatedBatch(result, found.code, found.reasons)


def measurement_noise(settings: Settings) -> MeasurementNoise:
    """The random errors of one reading that the settings give (arcseconds there, rad here)."""
    roll, pitch, heading = settings.attitude_noise_arcsec
    return MeasurementNoise(
        theodolite=settings.theodolite_noise_arcsec * ARCSEC,
        roll=roll * ARCSEC,
        pitch=pitch * ARCSEC,
        heading=heading * ARCSEC,
    )
