"""Attitude a few milliseconds past its latest sample, and the error that costs.

A live measurement is usually newer than the latest attitude sample: at 200 Hz
the sample after it comes up to 5 ms later, plus the fusion node's delay.
Interpolating (METHOD.md §9) means waiting for that sample. Extrapolating the
attitude linearly from its last two samples answers at once; this module does
that and says, per measurement, how wrong the extrapolated attitude may be.

Extrapolation, per axis y ∈ {roll, pitch, heading}, from the last two samples
(t₋₁, y₋₁), (t₀, y₀), h = t₀ − t₋₁, to the epoch t₀ + d::

    y(t₀ + d) ≈ y₀ + (y₀ − y₋₁) · d / h                                  (X1)

(the difference wrapped to (−π, π], as the interpolation unwraps heading and
roll). Its error, for a signal of second derivative a, is ½ · a · d · (d + h).
The standard deviation given for each measurement is that with the RMS second
derivative of the recent attitude::

    σ(d) = ½ · a_rms · d · (d + h)                                        (X2)
    a_k  = 2 r_k / (h_k₊₁ (h_k₊₁ + h_k)),   r_k = y_k₊₁ − y_k − (y_k − y_k₋₁) · h_k₊₁ / h_k

over the samples of the last :data:`ERROR_WINDOW_S`. r_k is the error of (X1)
predicting each recent sample from the two before it, so a_rms holds the ship's
motion and the samples' noise alike, and σ(h) is the RMS one-step prediction
error actually seen: measured, not assumed. For d → 0 the extrapolated
attitude is the latest sample and σ → 0: (X2) is the error beyond that of the
measured attitude itself (which interpolation has too).

The samples' white noise σn is amplified by extrapolation: (X1) weighs the
last two samples by 1 + d/h and -d/h, so past d = h the noise, not the motion,
dominates on a quiet sea (2″ of heading noise at 200 Hz becomes about 7″ at
d = 10 ms). (X2) counts it: exactly at d = h (where waiting would have given
the next sample), conservatively beyond (by (d + h) / 2h), optimistically
below. Keep ``max_extrapolation_s`` near one attitude period.

The compensation node's ``max_extrapolation_s`` bounds d; beyond it (or with
fewer than three samples in the window, or a last gap longer than the
attitude gap allowed) the epoch has no extrapolated attitude and waits, as
before, for the sample after it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.method.angles import wrap_pi, wrap_two_pi
from theodolite_comp.procedure.series import AttitudeSeries

FloatArray = NDArray[np.float64]

#: Recent attitude whose motion sets the error estimate (X2), s.
ERROR_WINDOW_S = 0.5

_NS = 1e-9


@dataclass(frozen=True)
class ExtrapolatedAttitude:
    """The attitude at epochs past the latest sample (X1) and its standard deviation (X2).

    Every array has one entry per epoch; where ``valid`` is False the angles and
    sigmas are NaN (the epoch is not past the latest sample, is too far past it,
    or the record cannot support an extrapolation).

    Attributes:
        roll, pitch, heading: Extrapolated attitude, rad (heading in [0, 2π)).
        valid: Where the extrapolation exists.
        horizon_s: d, the epoch minus the latest attitude sample, s.
        err_roll_stddev, err_pitch_stddev, err_heading_stddev: σ(d) of (X2), rad.
    """

    roll: FloatArray
    pitch: FloatArray
    heading: FloatArray
    valid: NDArray[np.bool_]
    horizon_s: FloatArray
    # Arrays over the epochs, not one AttitudeErrors (a value of three floats).
    err_roll_stddev: FloatArray
    err_pitch_stddev: FloatArray
    err_heading_stddev: FloatArray


def _rms_second_derivative(t: FloatArray, y: FloatArray) -> FloatArray:
    """a_rms of (X2) per row of ``y`` (axes × samples, continuous) at epochs ``t``, >= 3 samples."""
    h = np.diff(t)
    dy = np.diff(y, axis=1)
    residual = dy[:, 1:] - dy[:, :-1] * (h[1:] / h[:-1])
    a = 2.0 * residual / (h[1:] * (h[1:] + h[:-1]))
    return np.asarray(np.sqrt(np.mean(a * a, axis=1)), dtype=np.float64)


def extrapolate_attitude(
    attitude: AttitudeSeries,
    stamp_ns: NDArray[np.int64],
    *,
    max_horizon_s: float,
    max_gap_s: float,
) -> ExtrapolatedAttitude:
    """The attitude at epochs past its latest sample, (X1), with σ(d) of (X2).

    Args:
        attitude: Measured attitude, sorted by stamp; the samples of the last
            :data:`ERROR_WINDOW_S` set the error estimate.
        stamp_ns: Epochs, ns (any order).
        max_horizon_s: Longest d extrapolated, s.
        max_gap_s: Longest spacing h of the last two samples, s (the gap
            interpolation would refuse to bridge is not extrapolated from either).

    Returns:
        The extrapolated attitude; epochs at or before the latest sample are not valid.
    """
    n = stamp_ns.size
    nan = np.full(n, np.nan)
    if len(attitude) < 3:
        invalid = np.zeros(n, dtype=bool)
        return ExtrapolatedAttitude(
            nan, nan.copy(), nan.copy(), invalid, nan.copy(), nan.copy(), nan.copy(), nan.copy()
        )
    last = int(attitude.stamp_ns[-1])
    window = attitude.stamp_ns >= last - int(ERROR_WINDOW_S / _NS)
    window[-3:] = True  # at least three samples, whatever the rate
    t = (attitude.stamp_ns[window] - last).astype(np.float64) * _NS
    h = float(t[-1] - t[-2])
    d = (stamp_ns - last).astype(np.float64) * _NS
    valid = (d > 0.0) & (d <= max_horizon_s) & (h <= max_gap_s)
    # Roll, pitch, heading as rows, unwrapped as the interpolation does (an INS on its
    # side reports rolls near ±π; headings cross 0/2π; pitch never jumps by π).
    rows = (attitude.roll[window], attitude.pitch[window], attitude.heading[window])
    y = np.unwrap(np.vstack(rows))
    slope = (y[:, -1] - y[:, -2]) / h
    value = y[:, -1:] + slope[:, None] * d  # (X1), axes × epochs
    sigma = 0.5 * _rms_second_derivative(t, y)[:, None] * (d * (d + h))  # (X2)
    valid &= np.all(np.isfinite(sigma), axis=0)
    value[:, ~valid] = np.nan
    sigma[:, ~valid] = np.nan
    return ExtrapolatedAttitude(
        roll=wrap_pi(value[0]),
        pitch=value[1],
        heading=wrap_two_pi(value[2]),
        valid=valid,
        horizon_s=np.where(valid, d, np.nan),
        err_roll_stddev=sigma[0],
        err_pitch_stddev=sigma[1],
        err_heading_stddev=sigma[2],
    )
