"""CalibrationWindow and its series: the calibration node's window buffers, without DDS."""

from __future__ import annotations

import math

import numpy as np

from theodolite_comp.procedure.calibration_window import (
    CalibrationWindow,
    attitude_series,
    fix_series,
    theodolite_series,
)

T0 = 1_700_000_000 * 10**9
STEP = 5_000_000


def _opened(window: CalibrationWindow) -> float | None:
    """When the window opened (a call: the value changes under the window's methods)."""
    return window.started_at


def test_a_window_hands_over_its_measurements_and_a_copy_of_the_rest() -> None:
    window = CalibrationWindow(observation_s=10.0)
    window.theodolite.append((T0, "M1", 1.0, 0.1, "deck"))  # before the window: not its own
    window.attitude.append((T0, 0.0, 0.0, 1.0, ""))
    assert window.close_if_due(100.0, "attitude") is None  # opens it
    assert _opened(window) == 100.0 and window.theodolite == []
    window.theodolite.append((T0 + STEP, "M2", 1.1, 0.2, "deck"))
    window.fixes[2].append((T0, 30.0, 122.0, 5.0, 0))
    assert window.close_if_due(109.999, "attitude") is None
    samples = window.close_if_due(110.0, "imu")
    assert samples is not None and _opened(window) is None
    assert samples.theodolite == [(T0 + STEP, "M2", 1.1, 0.2, "deck")]
    assert samples.attitude == [(T0, 0.0, 0.0, 1.0, "")] and samples.attitude_topic == "imu"
    assert samples.fixes == {1: [], 2: [(T0, 30.0, 122.0, 5.0, 0)]}
    # Collecting goes on: the next window starts without the measurements, with the rest.
    window.attitude.append((T0 + STEP, 0.0, 0.0, 1.0, ""))
    assert len(samples.attitude) == 1 and window.theodolite == []
    assert len(window.attitude) == 2 and len(window.fixes[2]) == 1
    window.clear()
    assert window.attitude == [] and window.fixes == {1: [], 2: []}


def test_the_series_keep_the_order_and_values_of_the_inputs() -> None:
    theo = theodolite_series([(T0 + STEP, "M2", 1.1, 0.2, "deck"), (T0, "M1", 1.0, 0.1, "x")])
    assert theo.stamp_ns.tolist() == [T0 + STEP, T0]  # arrival order: one output per input
    assert theo.target_id.tolist() == ["M2", "M1"] and theo.frame_id.tolist() == ["deck", "x"]
    assert theo.azimuth.tolist() == [1.1, 1.0] and theo.elevation.tolist() == [0.2, 0.1]
    assert fix_series([], "gps1/fix") is None
    fixes = fix_series(
        [(T0 + STEP, 30.0, 122.0, 5.0, 0), (T0, 30.1, 122.1, 6.0, -1), (T0, 91.0, 0.0, 0.0, 0)],
        "gps1/fix",
    )
    assert fixes is not None
    assert fixes.stamp_ns.tolist() == [T0, T0 + STEP]  # sorted, latitude 91 dropped
    assert fixes.latitude.tolist() == [30.1, 30.0] and fixes.status.tolist() == [-1, 0]
    assert fixes.excluded == {"latitude outside [-90, 90] deg": 1}
    assert np.all(fixes.covariance == 0.0)


def test_attitude_series_sorts_and_applies_the_rule() -> None:
    nan = math.nan
    att = attitude_series(
        [
            (T0 + 2 * STEP, 0.2, 0.0, 1.0, ""),
            (T0, 0.0, 0.0, 1.0, ""),
            (T0 + STEP, nan, nan, nan, "orientation not finite"),
            (T0 + 3 * STEP, 0.0, 2.0, 1.0, ""),  # pitch beyond π/2
        ],
        "imu",
    )
    assert att.stamp_ns.tolist() == [T0, T0 + 2 * STEP] and att.roll.tolist() == [0.0, 0.2]
    assert att.out_of_order == 1
    assert att.exclusion_counts() == {
        "imu: orientation not finite": 1,
        "imu: pitch outside [-π/2, π/2] rad": 1,
    }
    assert att.excluded.stamp_ns.tolist() == [T0 + STEP, T0 + 3 * STEP]
