"""The compensation node's waiting rule (Readiness, PendingMeasurements), without DDS."""

from __future__ import annotations

from theodolite_comp.procedure.attitude_buffer import AttitudeBuffer
from theodolite_comp.procedure.measurement_readiness import (
    PendingMeasurements,
    Readiness,
    readiness,
)

MS = 1_000_000
T0 = 1_700_000_000 * 10**9


def _buffer(*offsets_ms: int) -> AttitudeBuffer:
    buffer = AttitudeBuffer()
    for d in offsets_ms:
        buffer.take(T0 + d * MS, (0.0, 0.0, 1.0))
    return buffer


def test_waiting_for_the_sample_after_the_epoch() -> None:
    rule = readiness(_buffer(0, 5, 10), offset_s=0.0, max_extrapolation_s=0.0, lead_s=0.0)
    assert rule.ready(T0 + 9 * MS) and rule.ready(T0 + 10 * MS)  # before, at the latest
    assert not rule.ready(T0 + 10 * MS + 1)
    # One sample: an epoch on it has no bracket.
    alone = readiness(_buffer(0), offset_s=0.0, max_extrapolation_s=0.0, lead_s=0.0)
    assert alone.ready(T0 - 1) and not alone.ready(T0)


def test_the_clock_offset_moves_the_epoch() -> None:
    rule = readiness(_buffer(0, 5, 10), offset_s=0.003, max_extrapolation_s=0.0, lead_s=0.0)
    assert rule.offset_ns == 3 * MS
    assert rule.ready(T0 + 7 * MS) and not rule.ready(T0 + 7 * MS + 1)


def test_extrapolation_answers_up_to_the_horizon_with_three_samples() -> None:
    rule = readiness(_buffer(0, 5, 10), offset_s=0.001, max_extrapolation_s=0.005, lead_s=0.25)
    assert rule.horizon_ns == 5 * MS and rule.lead_ns == 0  # no lead when extrapolating
    assert rule.ready(T0 + 14 * MS) and not rule.ready(T0 + 14 * MS + 1)
    two = readiness(_buffer(0, 5), offset_s=0.0, max_extrapolation_s=0.005, lead_s=0.0)
    assert two.horizon_ns == 0 and not two.ready(T0 + 6 * MS)


def test_the_rates_lead_waits_for_attitude_after_the_epoch_and_a_whole_window() -> None:
    rule = Readiness(
        latest_ns=T0 + 1000 * MS, oldest_ns=T0, samples=201, lead_ns=300 * MS, span_ns=600 * MS
    )
    assert rule.ready(T0 + 699 * MS) and not rule.ready(T0 + 701 * MS)
    short = Readiness(
        latest_ns=T0 + 500 * MS, oldest_ns=T0, samples=101, lead_ns=300 * MS, span_ns=600 * MS
    )
    assert not short.ready(T0)  # 0.5 s of attitude: less than the 0.6 s window


def test_causal_rates_wait_only_for_the_next_sample_once_the_window_is_there() -> None:
    """The causal fit (lead 0): the bracket alone, after the record's first window."""
    causal = Readiness(latest_ns=T0 + 1000 * MS, oldest_ns=T0, samples=201, span_ns=600 * MS)
    assert causal.ready(T0 + 999 * MS) and causal.ready(T0 + 1000 * MS)
    assert not causal.ready(T0 + 1000 * MS + 1)
    start = Readiness(latest_ns=T0 + 500 * MS, oldest_ns=T0, samples=101, span_ns=600 * MS)
    assert not start.ready(T0)  # the first window is not in the buffer yet


def test_answers_keep_the_arrival_order_and_expire() -> None:
    rule = Readiness(latest_ns=T0 + 10 * MS, oldest_ns=T0, samples=3)
    pending = PendingMeasurements[str]()
    pending.add(1.0, [(T0 + 1 * MS, "a"), (T0 + 20 * MS, "b")])
    pending.add(2.0, [(T0 + 2 * MS, "c")])
    assert pending.take_ready(rule) == ["a"]  # "c" is ready but behind "b"
    assert len(pending) == 2
    assert pending.take_ready(rule, expire_before=0.5) == []
    assert pending.take_ready(rule, expire_before=1.0) == ["b", "c"]
    assert len(pending) == 0
    # Counted: "b" went because it waited out max_wait_s; "a" and "c" were ready.
    assert pending.waited_out == 1
