"""Attitude extrapolated past its latest sample (X1), its error estimate (X2), and the
compensation that answers at once with it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from theodolite_comp.method.angles import ARCSEC, angle_difference
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.method.compensation import COMPENSATED, INVALID, MeasurementNoise
from theodolite_comp.method.covariance import ATTITUDE_PARAMETERS, ParameterCovariance
from theodolite_comp.method.frames import deck_to_station
from theodolite_comp.method.partials import angle_error_stddev, attitude_partials
from theodolite_comp.procedure.attitude_extrapolation import ERROR_WINDOW_S, extrapolate_attitude
from theodolite_comp.procedure.compensation_options import CompensationOptions
from theodolite_comp.procedure.series import AttitudeSeries, TheodoliteSeries
from theodolite_comp.procedure.stream_compensation import (
    CompensatedBatch,
    compensate_measurements,
)

MS = 1_000_000  # ns
T0 = 1_800_000_000_000_000_000  # an epoch stamp, ns
RATE_HZ = 200.0
# A roll of 10° amplitude and 8 s period (an unstabilised ship in a beam sea; the
# simulator's sea state 5 rolls 4° at 10 s): roll acceleration up to 0.11 rad/s².
AMPLITUDE = math.radians(10.0)
OMEGA = 2.0 * math.pi / 8.0


def roll_at(t: np.ndarray) -> np.ndarray:
    return AMPLITUDE * np.sin(OMEGA * t)


def pitch_at(t: np.ndarray) -> np.ndarray:
    return 0.4 * AMPLITUDE * np.cos(1.3 * OMEGA * t)


def heading_at(t: np.ndarray) -> np.ndarray:
    return np.mod(6.28 + 0.02 * t + 0.01 * np.sin(0.5 * OMEGA * t), 2 * math.pi)


def series(t_end: float, noise: float = 0.0, seed: int = 0) -> AttitudeSeries:
    """Attitude at 200 Hz from 0 to t_end s (stamps from T0)."""
    t = np.arange(0.0, t_end + 1e-9, 1.0 / RATE_HZ)
    rng = np.random.default_rng(seed)
    return AttitudeSeries(
        T0 + np.round(t * 1e9).astype(np.int64),
        roll_at(t) + rng.normal(0.0, noise, t.size),
        pitch_at(t) + rng.normal(0.0, noise, t.size),
        np.mod(heading_at(t) + rng.normal(0.0, noise, t.size), 2 * math.pi),
        "attitude",
    )


def at_true_attitude(
    meas: TheodoliteSeries,
    epochs: np.ndarray,
    cal: AttitudeErrorModel,
    noise: MeasurementNoise | None = None,
) -> CompensatedBatch:
    """The measurements compensated with the true attitude at their epochs (no extrapolation:
    the series holds exactly those epochs, which interpolation returns as they are)."""
    t = (epochs - T0) * 1e-9
    truth = AttitudeSeries(epochs, roll_at(t), pitch_at(t), heading_at(t), "truth")
    return compensate_measurements(
        meas, truth, cal, CompensationOptions(deck_frame_id="deck", noise=noise)
    )


def test_extrapolation_is_linear_from_the_last_two_samples() -> None:
    att = series(3.0)
    stamps = att.stamp_ns[-1] + np.array([1, 3, 5, 10]) * MS
    ext = extrapolate_attitude(att, stamps, max_horizon_s=0.02, max_gap_s=0.2)
    d = np.array([1, 3, 5, 10]) * 1e-3
    h = 1.0 / RATE_HZ
    slope = (att.roll[-1] - att.roll[-2]) / h
    assert np.all(ext.valid)
    np.testing.assert_allclose(ext.roll, att.roll[-1] + slope * d, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ext.horizon_s, d, rtol=0, atol=1e-12)
    # Heading crosses 2π here (6.28 + ...): extrapolated through the wrap, in [0, 2π).
    truth = heading_at(3.0 + d)
    assert np.all((ext.heading >= 0) & (ext.heading < 2 * math.pi))
    assert np.max(np.abs(angle_difference(ext.heading, truth))) < 1 * ARCSEC


def _extrapolations(
    full: AttitudeSeries, d_ms: np.ndarray
) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """Extrapolate from many prefixes of a record: (stamps, extrapolated roll+pitch, σ)."""
    stamps_out, values, sigmas = [], [], []
    for end in range(400, full.stamp_ns.size - 3, 37):
        att = AttitudeSeries(
            full.stamp_ns[:end], full.roll[:end], full.pitch[:end], full.heading[:end], "a"
        )
        stamps = att.stamp_ns[-1] + np.round(d_ms * MS).astype(np.int64)
        ext = extrapolate_attitude(att, stamps, max_horizon_s=0.02, max_gap_s=0.2)
        stamps_out.append(stamps)
        values.append(np.concatenate([ext.roll, ext.pitch]))
        sigmas.append(np.concatenate([ext.err_roll_stddev, ext.err_pitch_stddev]))
    return stamps_out, values, sigmas


def test_error_estimate_matches_the_error_of_the_motion() -> None:
    """σ(d) of (X2) against the true error of (X1) on a noise-free ship motion."""
    d_ms = np.array([1.0, 2.5, 5.0, 10.0])
    stamps, values, sigmas = _extrapolations(series(30.0), d_ms)
    t = [(s - T0) * 1e-9 for s in stamps]
    err = np.array(
        [v - np.concatenate([roll_at(x), pitch_at(x)]) for v, x in zip(values, t, strict=True)]
    )
    rms_error = np.sqrt(np.mean(err**2, axis=0))
    rms_sigma = np.sqrt(np.mean(np.array(sigmas) ** 2, axis=0))
    # The estimate is the error's size, not a loose bound: within 30 % at every horizon.
    np.testing.assert_allclose(rms_sigma / rms_error, 1.0, atol=0.3)
    # And it grows as d(d + h): 10 ms costs (10·15)/(1·6) = 25 times 1 ms.
    assert 20 < rms_sigma[3] / rms_sigma[0] < 30
    # This roll at 10 ms: about 1″ (the parameter file's documentation says so).
    assert 0.5 * ARCSEC < rms_error[3] < 2.0 * ARCSEC


def test_error_estimate_covers_the_attitude_noise() -> None:
    """Noisy samples, slow motion: σ(h) against extrapolation minus the interpolation that
    waiting for the next sample would have given (X2 is exact there for white noise)."""
    noise = 0.5 * ARCSEC
    full = series(30.0, noise=noise, seed=3)
    full = AttitudeSeries(
        full.stamp_ns,
        full.roll - roll_at((full.stamp_ns - T0) * 1e-9),  # motion removed: noise only
        full.pitch - pitch_at((full.stamp_ns - T0) * 1e-9),
        full.heading,
        "a",
    )
    h_ms = np.array([1e3 / RATE_HZ])
    stamps, values, sigmas = _extrapolations(full, h_ms)
    # At d = h the "interpolation" is the next sample itself.
    nxt = [np.searchsorted(full.stamp_ns, s) for s in stamps]
    waited = np.array([np.concatenate([full.roll[i], full.pitch[i]]) for i in nxt])
    ratio = np.sqrt(np.mean(np.array(sigmas) ** 2)) / np.sqrt(np.mean((values - waited) ** 2))
    assert 0.8 < ratio < 1.25


def test_no_extrapolation_where_it_is_not_supported() -> None:
    att = series(1.0)
    last = int(att.stamp_ns[-1])
    stamps = np.array([last - 2 * MS, last, last + 5 * MS, last + 30 * MS])
    ext = extrapolate_attitude(att, stamps, max_horizon_s=0.02, max_gap_s=0.2)
    # At or before the latest sample (interpolation's business), or past the horizon.
    assert ext.valid.tolist() == [False, False, True, False]
    assert np.isnan(ext.roll[[0, 1, 3]]).all() and np.isnan(ext.err_heading_stddev[[0, 1, 3]]).all()
    # A last gap longer than the attitude gap allowed, or too few samples for an error.
    gap = AttitudeSeries(
        np.array([T0, T0 + 5 * MS, T0 + 300 * MS]), np.zeros(3), np.zeros(3), np.zeros(3), "a"
    )
    assert not extrapolate_attitude(
        gap, np.array([T0 + 301 * MS]), max_horizon_s=0.02, max_gap_s=0.2
    ).valid.any()
    two = AttitudeSeries(gap.stamp_ns[:2], np.zeros(2), np.zeros(2), np.zeros(2), "a")
    assert not extrapolate_attitude(
        two, np.array([T0 + 6 * MS]), max_horizon_s=0.02, max_gap_s=0.2
    ).valid.any()


def test_error_window_holds_the_recent_motion_only() -> None:
    """A calm last half second after a violent start: σ from the calm part."""
    att = series(4.0)
    calm = att.stamp_ns >= att.stamp_ns[-1] - int(1.5 * ERROR_WINDOW_S * 1e9)
    roll = np.where(calm, att.roll[calm][0], att.roll + 0.1 * np.sin(50 * np.arange(att.roll.size)))
    quiet = AttitudeSeries(att.stamp_ns, roll, np.zeros(roll.size), np.zeros(roll.size), "a")
    ext = extrapolate_attitude(
        quiet, np.array([att.stamp_ns[-1] + 5 * MS]), max_horizon_s=0.02, max_gap_s=0.2
    )
    assert ext.valid[0] and ext.err_roll_stddev[0] == 0.0


def test_angle_stddev_is_eq6_propagated() -> None:
    """σA, σE from σR, σP, σH against finite differences of the station angles."""
    rng = np.random.default_rng(4)
    A, E = rng.uniform(0, 2 * math.pi, 50), np.radians(rng.uniform(-5, 60, 50))
    R, P, H = np.radians(rng.uniform(-8, 8, 50)), np.radians(rng.uniform(-4, 4, 50)), np.ones(50)
    s = 2 * ARCSEC
    base = deck_to_station(A, E, R, P, H)
    columns = []
    for dR, dP, dH in ((s, 0, 0), (0, s, 0), (0, 0, s)):
        moved = deck_to_station(A, E, R + dR, P + dP, H + dH)
        columns.append(
            (angle_difference(moved.azimuth, base.azimuth), moved.elevation - base.elevation)
        )
    want_a = np.sqrt(sum(c[0] ** 2 for c in columns))
    want_e = np.sqrt(sum(c[1] ** 2 for c in columns))
    got = angle_error_stddev(attitude_partials(A, E, R, P), s, s, s)
    np.testing.assert_allclose(got.azimuth, want_a, rtol=1e-3, atol=1e-4 * ARCSEC)
    np.testing.assert_allclose(got.elevation, want_e, rtol=1e-3, atol=1e-4 * ARCSEC)


@pytest.mark.parametrize("max_extrapolation_s", [0.0, 0.01])
def test_compensation_answers_at_once_when_extrapolating(max_extrapolation_s: float) -> None:
    """Measurements past the latest attitude: INVALID without extrapolation; with it,
    COMPENSATED, near the answer with the true attitude, and their error stated."""
    att = series(2.0)
    last = int(att.stamp_ns[-1])
    stamps = np.concatenate([att.stamp_ns[-200:-1:20] + 2 * MS, last + np.arange(1, 9) * MS])
    n = stamps.size
    rng = np.random.default_rng(5)
    meas = TheodoliteSeries(
        stamps,
        np.full(n, "M1"),
        rng.uniform(0, 2 * math.pi, n),
        np.radians(rng.uniform(0, 40, n)),
        np.full(n, "deck"),
    )
    cal = AttitudeErrorModel(10 * ARCSEC, -6 * ARCSEC, 30 * ARCSEC, calibration_id="c")
    batch = compensate_measurements(
        meas,
        att,
        cal,
        CompensationOptions(deck_frame_id="deck", max_extrapolation_s=max_extrapolation_s),
    )
    past = stamps > last
    status = batch.result.status
    assert np.all(status[~past] == COMPENSATED)
    if max_extrapolation_s == 0.0:
        assert np.all(status[past] == INVALID) and batch.extrapolation is None
        return
    assert np.all(status == COMPENSATED)
    ext = batch.extrapolation
    assert ext is not None
    assert np.array_equal(ext.extrapolated, past)
    assert np.all(ext.azimuth_stddev[~past] == 0.0) and np.all(ext.elevation_stddev[~past] == 0.0)
    np.testing.assert_allclose(ext.horizon_s[past], np.arange(1, 9) * 1e-3, atol=1e-12)
    assert np.all(ext.attitude_stddev.heading[~past] == 0.0)
    assert np.all(ext.attitude_stddev.roll[past] > 0.0)
    # The same measurements with the true attitude at their epochs: the difference is the
    # extrapolation's, and σ states its size (here, well within 4σ + 0.05″).
    truth = at_true_attitude(meas, stamps, cal)
    # (The truth series holds exactly the epochs: interpolation returns them as they are;
    # its last epoch is the newest stamp, so nothing is past it.)
    diff_a = np.abs(angle_difference(batch.result.azimuth, truth.result.azimuth))[past]
    diff_e = np.abs(batch.result.elevation - truth.result.elevation)[past]
    assert np.all(diff_a <= 4 * ext.azimuth_stddev[past] + 0.05 * ARCSEC)
    assert np.all(diff_e <= 4 * ext.elevation_stddev[past] + 0.05 * ARCSEC)
    assert np.max(diff_a) > 0.01 * ARCSEC  # it is an extrapolation, not the truth


def test_extrapolated_outputs_at_the_offset_epochs_carry_both_stddevs() -> None:
    """With a clock offset τ, the attitude is extrapolated to stamp + τ; an extrapolated
    output's σ is the root-sum-square of the calibration-and-noise σ and the extrapolation's;
    the sample rule still applies to it."""
    att = series(2.0)
    last = int(att.stamp_ns[-1])
    tau = 3 * MS
    # Epochs (stamp + τ): inside the record, then 1..8 ms past it (two of them before it
    # by their stamps alone).
    stamps = np.concatenate([att.stamp_ns[-200:-1:20] + 2 * MS, last - tau + np.arange(1, 9) * MS])
    n = stamps.size
    rng = np.random.default_rng(6)
    azimuth = rng.uniform(0, 2 * math.pi, n)
    azimuth[-1] = math.nan  # the sample rule: INVALID, extrapolated or not
    meas = TheodoliteSeries(
        stamps, np.full(n, "M1"), azimuth, np.radians(rng.uniform(0, 40, n)), np.full(n, "deck")
    )
    cal = AttitudeErrorModel(
        10 * ARCSEC,
        -6 * ARCSEC,
        30 * ARCSEC,
        calibration_id="c",
        covariance=ParameterCovariance.of(
            ATTITUDE_PARAMETERS, np.diag([4.0, 9.0, 25.0]) * ARCSEC**2
        ),
        time_offset=tau * 1e-9,
    )
    noise = MeasurementNoise(
        theodolite=2 * ARCSEC, roll=1 * ARCSEC, pitch=1 * ARCSEC, heading=3 * ARCSEC
    )
    batch = compensate_measurements(
        meas,
        att,
        cal,
        CompensationOptions(deck_frame_id="deck", noise=noise, max_extrapolation_s=0.01),
    )
    epochs = stamps + tau
    past = epochs > last
    ext = batch.extrapolation
    assert ext is not None
    status = batch.result.status
    assert np.all(status[:-1] == COMPENSATED) and status[-1] == INVALID
    assert batch.counts == {"azimuth not finite": 1}
    assert np.array_equal(ext.extrapolated[:-1], past[:-1])
    np.testing.assert_allclose(ext.horizon_s[:-1][past[:-1]], np.arange(1, 8) * 1e-3, atol=1e-12)
    # The calibration-and-noise σ alone: the same measurements with the true attitude at
    # their epochs (it differs from the extrapolated one by far less than the σ's scale).
    truth = at_true_attitude(meas, epochs, cal, noise=noise)
    ok = status == COMPENSATED
    for got, alone, added in (
        (batch.result.azimuth_stddev, truth.result.azimuth_stddev, ext.azimuth_stddev),
        (batch.result.elevation_stddev, truth.result.elevation_stddev, ext.elevation_stddev),
    ):
        np.testing.assert_allclose(got[ok], np.hypot(alone[ok], added[ok]), rtol=1e-4)
        assert np.all(got[ok & past] > alone[ok & past])  # the extrapolation adds
        assert np.isnan(got[-1])
