"""AttitudeBuffer: the compensation node's attitude history, without DDS."""

from __future__ import annotations

import math

import numpy as np

from theodolite_comp.method.attitude import DEFAULT_DERIVATIVE_WINDOW_S
from theodolite_comp.procedure.attitude_buffer import (
    LATE_SAMPLE,
    STALE_STATE,
    TRIM_CHUNK,
    AttitudeBuffer,
    placed_position,
)
from theodolite_comp.procedure.observations import attitude_at
from theodolite_comp.procedure.series import CONFLICTING_STAMP, REPEATED_SAMPLE

T0 = 1_700_000_000 * 10**9
STEP = 5_000_000  # 200 Hz
NOWHERE = (math.nan, math.nan, math.nan)


def _filled(n: int) -> tuple[AttitudeBuffer, np.ndarray, np.ndarray]:
    """A buffer of n samples of a known slow swing, and the swing's stamps and rolls."""
    stamps = T0 + STEP * np.arange(n, dtype=np.int64)
    roll = 0.05 * np.sin(2 * np.pi * 0.1 * (stamps - T0) * 1e-9)
    buffer = AttitudeBuffer()
    for t, r in zip(stamps.tolist(), roll.tolist(), strict=True):
        assert buffer.take(t, (r, 0.01, 1.0), NOWHERE) is None
    return buffer, stamps, roll


def test_the_slice_around_epochs_interpolates_as_the_whole_series() -> None:
    buffer, stamps, roll = _filled(4000)  # 20 s
    epochs = T0 + np.array([5_000_000_000, 5_001_234_567, 7_500_000_000], dtype=np.int64)
    series, rows = buffer.around(int(epochs.min()), int(epochs.max()))
    # The slice keeps the rates' window each side, and only that (one sample more).
    margin = round(DEFAULT_DERIVATIVE_WINDOW_S * 1e9)
    assert series.stamp_ns[0] < epochs.min() - margin <= series.stamp_ns[1]
    assert series.stamp_ns[-2] <= epochs.max() + margin < series.stamp_ns[-1]
    assert np.array_equal(np.array(buffer.stamps[rows]), series.stamp_ns)
    att, ok = attitude_at(series, epochs, T0)
    expected = np.interp((epochs - T0) * 1e-9, (stamps - T0) * 1e-9, roll)
    assert ok.all()
    np.testing.assert_allclose(att.roll, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(att.heading, 1.0)


def test_repeats_conflicts_late_and_stale_samples_as_offline() -> None:
    buffer = AttitudeBuffer("ship_state")
    buffer.take(T0, (0.0, 0.0, 1.0))
    buffer.take(T0 + STEP, (0.1, 0.0, 1.0))
    buffer.take(T0 + STEP, (0.1, 0.0, 1.0))  # the same again: dropped
    buffer.take(T0 + 2 * STEP, (0.2, 0.0, 1.0))
    buffer.take(T0 + 2 * STEP, (0.3, 0.0, 1.0))  # other values: both excluded
    buffer.take(T0 + 2 * STEP, (0.4, 0.0, 1.0))  # a third of the conflicting stamp
    buffer.take(T0 + STEP // 2, (0.5, 0.0, 1.0))  # before its predecessor
    buffer.take(T0 + 3 * STEP, (math.nan, 0.0, 1.0))
    buffer.take(0, NOWHERE, valid=False)  # the fusion node's stale state
    buffer.take(T0 + 4 * STEP, (0.6, 0.0, 1.0))
    assert buffer.stamps == [T0, T0 + STEP, T0 + 4 * STEP]
    assert [a[0] for a in buffer.angles] == [0.0, 0.1, 0.6]
    assert buffer.samples == 4  # the conflict's first sample was taken, then removed
    assert dict(buffer.excluded) == {
        f"ship_state: {REPEATED_SAMPLE}": 1,
        f"ship_state: {CONFLICTING_STAMP}": 3,
        f"ship_state: {LATE_SAMPLE}": 1,
        "ship_state: roll not finite": 1,
        f"ship_state: {STALE_STATE}": 1,
    }
    # The excluded samples ride along in the series: the epochs near them are not usable.
    series, _ = buffer.around(T0, T0 + 4 * STEP)
    assert series.excluded.stamp_ns.tolist() == [T0 + 2 * STEP] * 3 + [T0 + 3 * STEP]
    assert series.excluded.verdicts.reasons == (CONFLICTING_STAMP, "roll not finite")
    near = series.excluded_near(np.array([T0 + STEP // 2, T0 + 2 * STEP, T0 + 3 * STEP + 1]))
    assert near.code.tolist() == [0, 1, 2]


def test_a_long_gap_is_reported_with_its_length() -> None:
    buffer = AttitudeBuffer()
    assert buffer.take(T0, (0.0, 0.0, 1.0), max_gap_s=0.2) is None
    assert buffer.take(T0 + 100_000_000, (0.0, 0.0, 1.0), max_gap_s=0.2) is None
    gap = buffer.take(T0 + 400_000_000, (0.0, 0.0, 1.0), max_gap_s=0.2)
    assert gap is not None and abs(gap - 0.3) < 1e-12
    assert buffer.gaps == 1 and len(buffer) == 3


def test_history_is_trimmed_in_chunks() -> None:
    buffer, _, _ = _filled(2 * TRIM_CHUNK)  # stamps 0 .. 511 steps
    history_s = 255.1 * STEP * 1e-9  # samples 0 .. 255 are older
    buffer.trim(history_s)
    assert len(buffer) == 2 * TRIM_CHUNK  # TRIM_CHUNK samples too old: not yet a chunk
    buffer.take(buffer.latest + STEP, (0.0, 0.0, 1.0))
    buffer.take(buffer.latest + STEP, (0.0, 0.0, 1.0))
    buffer.trim(history_s)  # now 258 too old: gone
    assert len(buffer) == 2 * TRIM_CHUNK + 2 - 258
    assert buffer.oldest == T0 + 258 * STEP


def test_positions_only_where_an_antenna_placed_the_station() -> None:
    assert placed_position(1, 54.0, 10.0, 20.0) == (54.0, 10.0, 20.0)
    assert all(math.isnan(v) for v in placed_position(0, 54.0, 10.0, 20.0))
    assert all(math.isnan(v) for v in placed_position(2, math.nan, 10.0, 20.0))
    buffer = AttitudeBuffer()
    for k, where in enumerate([(54.0, 10.0, 0.0), NOWHERE, (54.0, 10.0, 0.0)]):
        buffer.take(T0 + k * STEP, (0.0, 0.0, 1.0), where)
    track = buffer.station_track(slice(0, 3))
    assert track.origin_ns == T0
    assert track.t[0].tolist() == [0.0, 2 * STEP * 1e-9]
    assert track.ecef[0].shape == (2, 3) and track.t[1].size == 0
    # 54° N, 10° E on the ellipsoid: |ECEF| between the polar and equatorial radii.
    radius = np.linalg.norm(track.ecef[0], axis=1)
    assert np.all((radius > 6_356_752) & (radius < 6_378_137))
