"""Compensate a stream of theodolite measurements: the one path of the node and the bag tool.

Each measurement gets the attitude interpolated to its own stamp, then
:func:`theodolite_comp.method.compensation.compensate` (Eq. 6, 16). A measurement
that cannot be computed (no attitude at its epoch, a frame other than the
deck frame, non-finite or impossible angles) is INVALID with its reason
counted; every input leads to exactly one output.

With ``max_extrapolation_s`` > 0, a measurement newer than the latest attitude
sample by at most that much gets the attitude extrapolated to its stamp
(:mod:`theodolite_comp.procedure.attitude_extrapolation`) instead of being
INVALID, and the batch carries, per measurement, the horizon and the standard
deviation the extrapolation adds to the azimuth and elevation
(:class:`ExtrapolationError`).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.method.attitude import Attitude
from theodolite_comp.method.compensation import (
    COMPENSATED,
    INVALID,
    UNCOMPENSATED,
    Calibration,
    CompensationResult,
    compensate,
)
from theodolite_comp.method.partials import _partials, angle_error_stddev
from theodolite_comp.method.validation import AZIMUTH_LIMIT, HALF_PI
from theodolite_comp.procedure.attitude_extrapolation import extrapolate_attitude
from theodolite_comp.procedure.observations import DEFAULT_MAX_ATTITUDE_GAP, attitude_at
from theodolite_comp.procedure.series import AttitudeSeries, TheodoliteSeries

#: Why a measurement is INVALID (0 = it is not).
REASONS = {
    1: "no attitude at the epoch (gap, stale, or outside the record)",
    2: "frame_id is not the deck frame",
    3: "azimuth or elevation not finite or out of range",
}


@dataclass(frozen=True)
class ExtrapolationError:
    """What extrapolating the attitude adds to each output, per measurement.

    0 where the attitude was interpolated, NaN where the output is INVALID.

    Attributes:
        horizon_s: Measurement stamp minus the latest attitude sample, s.
        azimuth_stddev, elevation_stddev: σA, σE of the extrapolated attitude's
            σ(d) (attitude_extrapolation (X2)) through Eq. 6, rad.
        attitude_stddev: That σ(d) itself per axis, rad, for adding to other
            attitude uncertainties before Eq. 6 (``partials.angle_error_stddev``).
    """

    horizon_s: NDArray[np.float64]
    azimuth_stddev: NDArray[np.float64]
    elevation_stddev: NDArray[np.float64]
    attitude_stddev: Attitude

    @property
    def extrapolated(self) -> NDArray[np.bool_]:
        """Where the attitude was extrapolated."""
        return np.asarray(self.horizon_s > 0.0)


@dataclass(frozen=True)
class CompensatedBatch:
    """One output per input measurement."""

    result: CompensationResult
    invalid_reason: NDArray[np.uint8]  # per sample, a key of REASONS or 0
    counts: dict[str, int] = field(default_factory=dict)
    extrapolation: ExtrapolationError | None = None  # None: no attitude was extrapolated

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
    max_extrapolation_s: float = 0.0,
) -> CompensatedBatch:
    """Compensated station angles of every measurement (see the module docstring).

    Args:
        measurements: Theodolite measurements (deck frame), any order.
        attitude: Measured attitude, sorted by stamp.
        calibration: The calibration in force; None = UNCOMPENSATED pass-through.
        method: "linearized" (Eq. 6, 16) or "exact".
        max_attitude_gap: Longest attitude gap interpolated across, s.
        deck_frame_id: Required frame_id of the measurements; "" accepts any.
        max_extrapolation_s: Longest extrapolation past the latest attitude sample, s
            (0: none, such measurements are INVALID).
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
    att, ok, horizon, sigma = _attitude_at_measurements(
        attitude, measurements.stamp_ns, max_attitude_gap, max_extrapolation_s
    )
    reason[~ok & (reason == 0)] = 1
    bad = reason != 0
    a[bad] = np.nan  # compensate() reports non-finite samples as INVALID
    e[bad] = np.nan
    result = compensate(
        a, e, att.roll, att.pitch, att.heading, calibration=calibration, method=method
    )
    counts = Counter(REASONS[int(k)] for k in reason[bad])
    extrapolation = None
    if sigma is not None:
        extrapolation = _extrapolation_error(a, e, att, horizon, sigma, bad)
    return CompensatedBatch(result, reason, dict(counts), extrapolation)


def _attitude_at_measurements(
    attitude: AttitudeSeries,
    stamp_ns: NDArray[np.int64],
    max_attitude_gap: float,
    max_extrapolation_s: float,
) -> tuple[Attitude, NDArray[np.bool_], NDArray[np.float64], Attitude | None]:
    """Attitude at each stamp: interpolated, or extrapolated past the latest sample.

    Returns:
        The attitude, where it exists, the horizon (s, 0 when interpolated) and,
        if any was extrapolated, the σ of each axis (0 when interpolated).
    """
    n = stamp_ns.size
    beyond = np.zeros(n, dtype=bool)
    if max_extrapolation_s > 0.0 and len(attitude):
        beyond = stamp_ns > attitude.stamp_ns[-1]
    horizon = np.zeros(n)
    if bool(beyond.all()) and n:  # the live case: skip the interpolation
        nan = np.full(n, np.nan)
        att, ok = Attitude(nan, nan.copy(), nan.copy()), np.zeros(n, dtype=bool)
    else:
        origin = int(attitude.stamp_ns[0]) if len(attitude) else 0
        att, ok = attitude_at(attitude, stamp_ns, origin, max_attitude_gap)
    if not bool(beyond.any()):
        return att, ok, horizon, None
    ext = extrapolate_attitude(
        attitude, stamp_ns[beyond], max_horizon_s=max_extrapolation_s, max_gap_s=max_attitude_gap
    )
    att.roll[beyond], att.pitch[beyond], att.heading[beyond] = ext.roll, ext.pitch, ext.heading
    ok[beyond] = ext.valid
    horizon[beyond] = ext.horizon_s
    sigma = Attitude(np.zeros(n), np.zeros(n), np.zeros(n))
    sigma.roll[beyond], sigma.pitch[beyond] = ext.sigma_roll, ext.sigma_pitch
    sigma.heading[beyond] = ext.sigma_heading
    return att, ok, horizon, sigma


def _extrapolation_error(
    a: NDArray[np.float64],
    e: NDArray[np.float64],
    att: Attitude,
    horizon: NDArray[np.float64],
    sigma: Attitude,
    bad: NDArray[np.bool_],
) -> ExtrapolationError:
    """σA, σE that the extrapolated attitude adds (Eq. 6 in variance form), NaN where INVALID."""
    good = ~bad
    sa, se = np.full(a.size, np.nan), np.full(a.size, np.nan)
    partials = _partials(a[good], e[good], att.roll[good], att.pitch[good])  # checked already
    sa[good], se[good] = angle_error_stddev(
        partials, sigma.roll[good], sigma.pitch[good], sigma.heading[good]
    )
    per_axis = Attitude(
        *(np.where(good, x, np.nan) for x in (sigma.roll, sigma.pitch, sigma.heading))
    )
    return ExtrapolationError(np.where(good, horizon, np.nan), sa, se, per_axis)
