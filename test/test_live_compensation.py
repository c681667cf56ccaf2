"""LiveCompensation: the compensation node's stream without DDS, against the offline path."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from theodolite_comp.config import load_settings
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.attitude import Attitude
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.method.motion_terms import MotionModel
from theodolite_comp.procedure.compensation_options import CompensationOptions, measurement_noise
from theodolite_comp.procedure.extrapolation_summary import ExtrapolationSummary
from theodolite_comp.procedure.live_compensation import LiveCompensation
from theodolite_comp.procedure.series import AttitudeSeries, TheodoliteSeries
from theodolite_comp.procedure.stream_compensation import (
    ExtrapolationError,
    compensate_measurements,
)

PARAMS = Path(__file__).resolve().parents[1] / "config" / "theodolite_comp.yaml"
OPTIONS = {
    "method": "linearized",
    "max_attitude_gap": 0.2,
    "deck_frame_id": "deck",
    "max_extrapolation_s": 0.0,
    "rate_filter": "causal",
    "attitude_buffer_s": 10.0,
}
T0 = 1_700_000_000 * 10**9
SERIES_FIELDS = ("stamp_ns", "target_id", "azimuth", "elevation", "frame_id")
MS = 1_000_000
NOWHERE = (math.nan, math.nan, math.nan)


def _data() -> tuple[AttitudeSeries, TheodoliteSeries]:
    """3 s of 200 Hz attitude and 100 Hz measurements (one unknown target, one wrong frame)."""
    t_att = T0 + 5 * MS * np.arange(600, dtype=np.int64)
    s = ((t_att - T0) * 1e-9).astype(np.float64)
    attitude = AttitudeSeries(
        t_att, 0.03 * np.sin(1.3 * s), 0.01 * np.cos(0.7 * s), 1.0 + 0.002 * s, "ship_state"
    )
    n = 300
    t_m = T0 + 3 * MS + 10 * MS * np.arange(n, dtype=np.int64)
    targets = np.array(["M1", "M2", "X9"] * (n // 3), dtype=np.str_)
    frames = np.array(["deck"] * n, dtype=np.str_)
    frames[7] = "mast"
    theodolite = TheodoliteSeries(
        t_m, targets, 0.5 + 0.001 * np.arange(n, dtype=np.float64), np.full(n, 0.05), frames
    )
    return attitude, theodolite


def test_the_stream_answers_as_the_offline_compensation() -> None:
    settings = replace(load_settings(PARAMS), in_mission=False)
    calibration = AttitudeErrorModel(2e-4, -1e-4, 3e-4, calibration_id="c1", time_offset=0.003)
    live = LiveCompensation[int](settings, OPTIONS)
    live.put_in_force(calibration, "test")
    assert live.time_offset_ns == 3 * MS and live.stream is None
    attitude, theodolite = _data()
    answered: list[int] = []
    results = []

    def answer(expire_before: float | None = None) -> None:
        rows = live.take_ready(expire_before)
        if rows:
            idx = np.array(rows)
            part = TheodoliteSeries(
                theodolite.stamp_ns[idx],
                theodolite.target_id[idx],
                theodolite.azimuth[idx],
                theodolite.elevation[idx],
                theodolite.frame_id[idx],
            )
            results.append(live.compensate(part).result)
            answered.extend(rows)

    # 50 ms of each, attitude first: the measurements then wait for the next chunk's.
    for chunk in range(60):
        att = range(10 * chunk, 10 * chunk + 10)
        for k in att:
            angles = (attitude.roll[k], attitude.pitch[k], attitude.heading[k])
            live.take_state(int(attitude.stamp_ns[k]), angles, NOWHERE, valid=True)
        live.trim()
        answer()
        mine = range(5 * chunk, 5 * chunk + 5)
        live.pending.add(float(chunk), ((int(theodolite.stamp_ns[i]), i) for i in mine))
        answer()
    assert len(live.pending) == 1  # the last one's epoch is past the attitude
    answer(expire_before=math.inf)
    assert answered == list(range(len(theodolite)))

    offline = compensate_measurements(
        theodolite,
        attitude,
        calibration,
        CompensationOptions(deck_frame_id="deck", noise=measurement_noise(settings)),
    ).result
    status = np.concatenate([r.status for r in results])
    assert np.array_equal(status, offline.status)
    for name in ("azimuth", "elevation", "azimuth_stddev", "correction_elevation"):
        got = np.concatenate([getattr(r, name) for r in results])
        np.testing.assert_allclose(got, getattr(offline, name), rtol=0, atol=1e-12)
    assert live.unknown_targets == {"X9": 100}
    assert live.invalid == {
        "frame_id is not the deck frame": 1,
        "no attitude at the epoch (gap, stale, or outside the record)": 1,
    }
    values = live.values()
    assert values["ship_state attitude samples"] == 600
    assert values["outputs compensated"] == 298 and values["outputs invalid"] == 2
    assert live.take_mission_record() is None  # no in-mission estimate


#: Terms in a rate and an acceleration (the node's test calibration's, issue 15).
RATE_TERMS = MotionModel(("roll:roll_accel", "heading:roll_rate"), (-9e-4, 3e-4), (0.0, 0.0))


@pytest.mark.parametrize(("rate_filter", "lead_ms"), [("causal", 0), ("centred", 300)])
def test_with_terms_in_rates_the_wait_is_the_filters_lead(rate_filter: str, lead_ms: int) -> None:
    """Attitude arriving sample by sample: under terms in rates a measurement is answered
    once the attitude reaches its epoch plus the filter's lead (causal: the next sample;
    centred: 0.3 s), after the stream's first 0.6 s; the answers are the offline ones with
    the same filter, and the other filter's differ."""
    settings = replace(load_settings(PARAMS), in_mission=False)
    calibration = AttitudeErrorModel(
        2e-4, -1e-4, 3e-4, calibration_id="c1", time_offset=0.003, motion=RATE_TERMS
    )
    live = LiveCompensation[int](settings, {**OPTIONS, "rate_filter": rate_filter})
    live.put_in_force(calibration, "test")
    attitude, theodolite = _data()
    epochs = theodolite.stamp_ns + 3 * MS
    live.pending.add(0.0, ((int(s), i) for i, s in enumerate(theodolite.stamp_ns)))
    latest_when_answered = np.full(len(theodolite), -1, dtype=np.int64)
    results: dict[int, float] = {}
    for k in range(len(attitude)):
        angles = (attitude.roll[k], attitude.pitch[k], attitude.heading[k])
        live.take_state(int(attitude.stamp_ns[k]), angles, NOWHERE, valid=True)
        rows = live.take_ready()
        if rows:
            idx = np.array(rows)
            latest_when_answered[idx] = attitude.stamp_ns[k]
            part = TheodoliteSeries(*(getattr(theodolite, f)[idx] for f in SERIES_FIELDS))
            results.update(zip(rows, live.compensate(part).result.azimuth, strict=True))
    answered = latest_when_answered >= 0
    span_ns = T0 + 600 * MS
    # The latest sample when answered: the first one at or after epoch + lead (or the
    # stream's first 0.6 s, whichever is later); never later.
    need = np.maximum(epochs + lead_ms * MS, span_ns)
    first_after = attitude.stamp_ns[np.searchsorted(attitude.stamp_ns, need[answered])]
    assert np.array_equal(latest_when_answered[answered], first_after)
    last = int(attitude.stamp_ns[-1])
    assert np.array_equal(answered, need <= last)  # the rest waits for attitude to come

    idx = np.flatnonzero(answered)
    live_az = np.array([results[int(i)] for i in idx])
    for name in ("centred", "causal"):
        offline = compensate_measurements(
            theodolite,
            attitude,
            calibration,
            CompensationOptions(deck_frame_id="deck", rate_filter=name),
        ).result.azimuth[idx]
        ok = np.isfinite(offline)
        assert ok.mean() > 0.99
        diff = np.max(np.abs(live_az[ok] - offline[ok]))
        if name == rate_filter:
            assert diff < 1e-12
        else:
            assert diff > 1e-3 * ARCSEC  # the two filters do differ


def test_extrapolation_summary_counts_and_keeps_the_maxima_per_report() -> None:
    summary = ExtrapolationSummary()
    zero = np.zeros(3)
    summary.add(ExtrapolationError(zero, zero, zero, Attitude(zero, zero, zero)))
    horizon = np.array([0.0, 0.004, 0.002])
    sigma_a = np.array([9.0, 2.0, 3.0]) * ARCSEC  # 9″ where not extrapolated: not counted
    summary.add(ExtrapolationError(horizon, sigma_a, sigma_a / 2, Attitude(zero, zero, zero)))
    first = summary.report()
    assert first["outputs extrapolated"] == 2
    assert math.isclose(first["extrapolation horizon max (ms)"], 4.0)
    assert math.isclose(first["extrapolation azimuth stddev max (arcsec)"], 3.0)
    assert math.isclose(first["extrapolation elevation stddev max (arcsec)"], 1.5)
    again = summary.report()
    assert again["outputs extrapolated"] == 2 and again["extrapolation horizon max (ms)"] == 0.0
