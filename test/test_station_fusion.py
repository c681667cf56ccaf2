"""StationFusion: the fusion node's attitude history and waiting fixes, without DDS."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from theodolite_comp.method.attitude import Attitude
from theodolite_comp.procedure.station_filter import StationFilter
from theodolite_comp.procedure.station_fusion import MAX_WAITING_FIXES, GpsFix, StationFusion

T0 = 1_700_000_000.0


class _Filter(StationFilter):
    """Records the fixes fused (antenna, t, attitude) instead of filtering them."""

    def __init__(self) -> None:
        self.fused: list[tuple[int, float, Attitude]] = []

    def update_fix(self, *args: Any, **kwargs: Any) -> None:
        self.fused.append((args[0], args[1], args[5]))


def _fix(antenna: int, t: float) -> GpsFix:
    return GpsFix(antenna, t, 30.0, 122.0, 5.0, np.zeros(9), 0)


def _fusion(times: np.ndarray, heading: np.ndarray) -> StationFusion:
    fusion = StationFusion()
    for t, h in zip(times.tolist(), heading.tolist(), strict=True):
        assert fusion.add_attitude(t, (0.01 * (t - T0), 0.0, h), history_s=10.0)
    return fusion


def test_fixes_get_the_attitude_interpolated_to_their_stamps() -> None:
    times = T0 + 0.1 * np.arange(20)
    heading = 1.0 + 0.05 * np.arange(20)
    fusion = _fusion(times, heading)
    fusion.waiting += [_fix(2, T0 + 1.234), _fix(1, T0 + 0.55), _fix(1, T0 + 5.0)]
    station = _Filter()
    assert fusion.fuse(lambda: station, max_gap=0.5) == 0
    assert [(a, t) for a, t, _ in station.fused] == [(1, T0 + 0.55), (2, T0 + 1.234)]
    for _, t, att in station.fused:  # in stamp order, each at its own stamp
        expected = np.interp(t - T0, times - T0, heading)
        assert math.isclose(float(att.heading), expected, abs_tol=1e-9)
        assert math.isclose(float(att.roll), 0.01 * (t - T0), abs_tol=1e-9)
    assert [f.t for f in fusion.waiting] == [T0 + 5.0]  # newer than the attitude: waits
    fusion.add_attitude(T0 + 5.1, (0.0, 0.0, 1.0), history_s=10.0)
    assert fusion.fuse(lambda: station, max_gap=0.5) == 1  # inside a 3.2 s gap: no attitude
    assert not fusion.waiting and len(station.fused) == 2


def test_attitude_is_increasing_wrapped_and_kept_for_its_history() -> None:
    assert StationFusion().latest is None
    fusion = StationFusion()
    assert fusion.attitude_at([T0], max_gap=1.0) is None
    assert fusion.add_attitude(T0, (0.0, 0.0, -0.5), history_s=1.0)
    assert not fusion.add_attitude(T0, (0.0, 0.0, 1.0), history_s=1.0)  # not after: refused
    assert not fusion.add_attitude(T0 - 1.0, (0.0, 0.0, 1.0), history_s=1.0)
    assert math.isclose(fusion.attitude[0][3], 2 * math.pi - 0.5)
    for k in range(1, 31):
        fusion.add_attitude(T0 + 0.1 * k, (0.0, 0.0, 1.0), history_s=1.0)
    assert fusion.attitude[-1][0] == T0 + 3.0
    assert fusion.attitude[0][0] >= T0 + 2.0 - 1e-9 and len(fusion.attitude) in (10, 11)


def test_waiting_is_bounded_and_dropped_without_a_filter() -> None:
    fusion = _fusion(T0 + np.array([0.0, 0.1]), np.array([1.0, 1.0]))
    fusion.waiting += [_fix(1, T0 + 1.0 + k) for k in range(MAX_WAITING_FIXES + 5)]
    assert fusion.fuse(_Filter, max_gap=0.5) == 0
    assert len(fusion.waiting) == MAX_WAITING_FIXES
    assert fusion.waiting[0].t == T0 + 6.0  # the newest kept
    assert fusion.fuse(lambda: None, max_gap=0.5) == 0 and not fusion.waiting


def test_a_fix_on_an_attitude_sample_gets_that_sample() -> None:
    """A fix stamped at the latest sample, at the first or at one between: that sample's
    attitude (the fix is covered: its stamp is not after the latest)."""
    times = T0 + 0.1 * np.arange(20)
    heading = 1.0 + 0.05 * np.arange(20)
    fusion = _fusion(times, heading)
    for k in (19, 0, 7):
        fusion.waiting.append(_fix(1, float(times[k])))
    station = _Filter()
    assert fusion.fuse(lambda: station, max_gap=0.5) == 0
    assert [t for _, t, _ in station.fused] == sorted(float(times[k]) for k in (19, 0, 7))
    for _, t, att in station.fused:
        k = int(np.flatnonzero(times == t)[0])
        assert math.isclose(float(att.heading), float(heading[k]), abs_tol=1e-12)
