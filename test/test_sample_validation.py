"""The sample rule: one text, applied alike to arrays and to single messages, offline and live.

Properties (hypothesis): the per-message check of the nodes and the array
check of the tools agree on any value; an epoch is excluded exactly when it
is interpolated from an excluded attitude sample (the rule written plainly
here); and random sprinkles of bad samples in a simulated bag never change
the number of outputs, never abort a run with enough valid data, and cost
exactly the measurements the rule says.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from theodolite_comp.config import Settings, load_settings
from theodolite_comp.io.bag_reading import BagData, read_bag_data
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.method.compensation import COMPENSATED, INVALID
from theodolite_comp.procedure import sample_validation as rule
from theodolite_comp.procedure.calibration import regress
from theodolite_comp.procedure.compensation_options import CompensationOptions
from theodolite_comp.procedure.observations import (
    ObservationSet,
    merged_exclusions,
    observe_targets,
    station_track,
)
from theodolite_comp.procedure.series import (
    CONFLICTING_STAMP,
    attitude_series_from_quaternions,
    require_plausible_units,
    sorted_attitude_series,
    sorted_fix_series,
)
from theodolite_comp.procedure.stream_compensation import compensate_measurements
from theodolite_comp.simulation.bag_output import PARAMETERS_FILE, TRUTH_DIR, write_scenario_bag
from theodolite_comp.simulation.scenario import simulate

CAL = AttitudeErrorModel(
    err_roll=11.0 * ARCSEC, err_pitch=-9.0 * ARCSEC, err_heading=40.0 * ARCSEC, calibration_id="c"
)

special = st.sampled_from(
    [math.nan, math.inf, -math.inf, 0.0, math.pi, -math.pi, math.pi / 2, 2 * math.pi, 7.0, 91.0]
)
value = st.one_of(special, st.floats(-400.0, 400.0), st.floats(allow_nan=True))


# -- one rule, two forms --------------------------------------------------------------------


@pytest.mark.parametrize("bounds", [rule.THEODOLITE, rule.ATTITUDE, rule.FIX])
@given(data=st.data())
def test_message_check_equals_array_check(bounds: Sequence[rule.Bound], data: Any) -> None:
    values = [data.draw(value) for _ in bounds]
    found = rule.verdicts(bounds, [np.array([v]) for v in values])
    assert rule.fault(bounds, values) == found.reason_of(0)


@given(q=st.lists(st.one_of(special, st.floats(-1.1, 1.1)), min_size=4, max_size=4))
def test_orientation_check_equals_array_check(q: list[float]) -> None:
    found = rule.quaternion_verdicts(np.array([q]))
    assert rule.quaternion_fault(*q) == found.reason_of(0)


def test_the_rule_as_documented() -> None:
    assert rule.fault(rule.THEODOLITE, (2 * math.pi, math.pi / 2)) == ""
    assert rule.fault(rule.THEODOLITE, (2 * math.pi + 1e-9, 0.0)) == (
        "azimuth outside [-2π, 2π] rad"
    )
    assert rule.fault(rule.ATTITUDE, (math.pi, -math.pi / 2, -2 * math.pi)) == ""
    assert rule.fault(rule.ATTITUDE, (0.0, math.nan, 99.0)) == "pitch not finite"  # first value
    assert rule.fault(rule.FIX, (45.0, 181.0, 0.0)) == "longitude outside [-180, 180] deg"
    assert rule.fault(rule.FIX, (45.0, 10.0, -2e4)) == "altitude outside [-10 000, 100 000] m"
    assert rule.quaternion_fault(0.0, 0.0, 0.0, 1.0005) == ""
    assert rule.quaternion_fault(0.0, 0.0, 0.0, 1.002).startswith("orientation not a unit")


def test_wrong_units_are_told_from_glitches() -> None:
    n = 100
    stamps = np.arange(n, dtype=np.int64) * 10_000_000
    zeros = np.zeros(n)
    glitches = np.full(n, 1.0)
    glitches[:50] = 7.0  # half out of range: glitches, however many
    att = sorted_attitude_series(stamps, zeros, zeros, glitches, "ins/attitude")
    assert att.wrong_unit == () and len(att.excluded) == 50
    degrees = np.degrees(np.linspace(0.1, 6.0, n))  # most beyond 2π: a unit
    att = sorted_attitude_series(stamps, zeros, zeros, degrees, "ins/attitude")
    (message,) = att.wrong_unit
    assert message.startswith("ins/attitude: ") and "heading outside [-2π, 2π] rad" in message
    assert message.endswith("degrees passed as radians?")
    fixes = sorted_fix_series(
        stamps, np.full(n, 3000.0), zeros, zeros, np.zeros((n, 9)), np.zeros(n, np.int8), "gps1/fix"
    )
    assert len(fixes) == 0 and fixes.exclusion_counts() == {
        "gps1/fix: latitude outside [-90, 90] deg": n
    }
    assert fixes.wrong_unit and "radians" not in fixes.wrong_unit[0]  # degrees are its unit


def test_imu_orientations_that_are_no_rotation_are_excluded() -> None:
    stamps = np.array([0, 10, 20, 30], dtype=np.int64)
    q = np.array([[0, 0, 0, 1], [0, 0, 0, math.nan], [0, 0, 0, 2.0], [0, 0, 0, 1]], float)
    att = attitude_series_from_quaternions(stamps, q, "imu")
    assert att.stamp_ns.tolist() == [0, 30]
    assert att.exclusion_counts() == {
        "imu: orientation not finite": 1,
        "imu: orientation not a unit quaternion (norm off 1 by more than 0.001)": 1,
    }


# -- which epochs an excluded attitude sample costs ------------------------------------------


def depends_on(samples: Sequence[int], epoch: int) -> set[int]:
    """The samples an epoch is interpolated from: the one at it, else those either side."""
    i = bisect.bisect_left(samples, epoch)
    if i < len(samples) and samples[i] == epoch:
        return {epoch}
    if i == 0 or i == len(samples):
        return set()
    return {samples[i - 1], samples[i]}


@given(
    gaps=st.lists(st.integers(1, 50), min_size=2, max_size=40),
    bad=st.sets(st.integers(0, 39), max_size=10),
    epochs=st.lists(st.integers(-10, 1500), max_size=40),
)
def test_excluded_near_is_the_documented_rule(
    gaps: list[int], bad: set[int], epochs: list[int]
) -> None:
    stamps = np.cumsum(gaps).astype(np.int64)
    roll = np.zeros(stamps.size)
    bad = {i for i in bad if i < stamps.size}
    roll[list(bad)] = math.nan
    att = sorted_attitude_series(stamps, roll, roll * 0, roll * 0, "a")
    got = ~att.excluded_near(np.array(epochs, dtype=np.int64)).usable
    bad_stamps = {int(stamps[i]) for i in bad}
    samples = stamps.tolist()
    assert got.tolist() == [bool(depends_on(samples, t) & bad_stamps) for t in epochs]


def test_repeats_and_conflicts() -> None:
    stamps = np.array([30, 10, 20, 20, 40, 40, 40], dtype=np.int64)
    roll = np.array([0.3, 0.1, 0.2, 0.2, 0.4, 0.5, 0.4])
    att = sorted_attitude_series(stamps, roll, roll, roll, "a")
    assert att.stamp_ns.tolist() == [10, 20, 30]
    assert (att.out_of_order, att.duplicates_dropped, att.conflicts) == (1, 2, 2)
    assert att.excluded.stamp_ns.tolist() == [40, 40]
    assert att.excluded.verdicts.counts() == {CONFLICTING_STAMP: 2}


# -- random sprinkles on a simulated bag -------------------------------------------------------


@dataclass(frozen=True)
class Recording:
    data: BagData
    settings: Settings


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Recording:
    bag = tmp_path_factory.mktemp("sprinkles") / "pre"
    write_scenario_bag(simulate(kind="pre_mission", duration_s=200.0, sea_state=3, seed=5), bag)
    return Recording(
        read_bag_data(bag, need_gps=True), load_settings(bag / TRUTH_DIR / PARAMETERS_FILE)
    )


FIELDS = ("azimuth", "elevation", "roll", "pitch", "heading", "repeat", "conflict")
LIMITS = {"azimuth": 2 * math.pi, "elevation": math.pi / 2, "roll": math.pi}
LIMITS.update(pitch=math.pi / 2, heading=2 * math.pi)
BAD = st.sampled_from(["nan", "inf", "-inf", "over", "under", "far"])
sprinkle = st.lists(st.tuples(st.sampled_from(FIELDS), st.integers(0, 10**6), BAD), max_size=12)


def _bad_value(name: str, kind: str) -> float:
    limit = LIMITS.get(name, 1.0)
    return {
        "nan": math.nan,
        "inf": math.inf,
        "-inf": -math.inf,
        "over": limit + 1e-6,
        "under": -limit - 1e-6,
        "far": 57.3 * limit,
    }[kind]


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(faults=sprinkle)
def test_random_bad_samples_never_change_the_outputs_nor_abort(
    recording: Recording, faults: list[tuple[str, int, str]]
) -> None:
    theo, att = recording.data.theodolite, recording.data.attitude
    columns = {n: getattr(theo, n).copy() for n in ("azimuth", "elevation")}
    columns.update({n: getattr(att, n).copy() for n in ("roll", "pitch", "heading")})
    stamps = att.stamp_ns.copy()
    extra: list[tuple[int, float, float, float]] = []  # repeats, appended out of order
    bad_measurements: set[int] = set()
    bad_stamps: set[int] = set()
    for name, where, kind in faults:
        if name in ("azimuth", "elevation"):
            k = where % len(theo)
            columns[name][k] = _bad_value(name, kind)
            bad_measurements.add(k)
        elif name in ("roll", "pitch", "heading"):
            k = where % len(att)
            columns[name][k] = _bad_value(name, kind)
            bad_stamps.add(int(stamps[k]))
        else:
            k = where % len(att)
            change = 1e-4 if name == "conflict" else 0.0
            extra.append(
                (
                    int(stamps[k]),
                    columns["roll"][k] + change,
                    columns["pitch"][k],
                    columns["heading"][k],
                )
            )
    for t, r, p, h in extra:  # a conflict excludes that stamp, whatever the order of faults
        k = int(np.searchsorted(stamps, t))
        if (r, p, h) != (columns["roll"][k], columns["pitch"][k], columns["heading"][k]):
            bad_stamps.add(t)
    merged = {
        n: np.concatenate([columns[n], [e[i] for e in extra]])
        for i, n in enumerate(("roll", "pitch", "heading"), 1)
    }
    sprinkled = sorted_attitude_series(
        np.concatenate([stamps, [e[0] for e in extra]]).astype(np.int64),
        merged["roll"],
        merged["pitch"],
        merged["heading"],
        "attitude",
    )
    measurements = replace(theo, azimuth=columns["azimuth"], elevation=columns["elevation"])
    require_plausible_units(measurements, sprinkled)  # a few are glitches, not a unit

    samples = stamps.tolist()
    expected = [
        k in bad_measurements or bool(depends_on(samples, int(t)) & bad_stamps)
        for k, t in enumerate(theo.stamp_ns)
    ]
    batch = compensate_measurements(
        measurements, sprinkled, CAL, CompensationOptions(deck_frame_id="deck")
    )
    assert batch.result.status.size == len(theo)  # one output per measurement
    assert batch.result.status.tolist() == [INVALID if e else COMPENSATED for e in expected]
    assert sum(batch.counts.values()) == sum(expected)

    # T needs a fix of some antenna whose attitude is usable, around the epoch (2 s gaps).
    fixes = [
        [int(f) for f in gps.stamp_ns if not depends_on(samples, int(f)) & bad_stamps]
        for gps in (recording.data.gps1, recording.data.gps2)
        if gps is not None
    ]
    used = [
        not e and any(_within(f, int(t), 2_000_000_000) for f in fixes)
        for e, t in zip(expected, theo.stamp_ns, strict=True)
    ]
    track = station_track(recording.data.gps1, recording.data.gps2, sprinkled, recording.settings)
    observations = observe_targets(measurements, sprinkled, track, recording.settings)
    outcome = regress(observations, recording.settings)  # enough valid data: never aborts
    assert outcome.result.n_samples == sum(used)


def _within(stamps: Sequence[int], t: int, max_gap: int) -> bool:
    """t on a stamp, or between two no further apart than max_gap."""
    i = bisect.bisect_left(stamps, t)
    if i < len(stamps) and stamps[i] == t:
        return True
    return 0 < i < len(stamps) and stamps[i] - stamps[i - 1] <= max_gap


def test_counts_over_batches_sum_measurements_and_count_shared_samples_once() -> None:
    empty = np.empty(0, dtype=np.int64)

    def batch(measurements: int, samples: int) -> ObservationSet:
        return ObservationSet(
            None,
            empty,
            empty,
            np.empty(0, dtype=np.str_),
            {"azimuth not finite": measurements},
            "theo",
            {"attitude: roll not finite": samples},
        )

    # The calibration node's windows share one growing attitude record.
    assert merged_exclusions([batch(2, 1), batch(3, 4)]) == {
        "theo: azimuth not finite": 5,
        "attitude: roll not finite": 4,
    }


def test_verdicts_of_reasons_number_the_reasons_in_order() -> None:
    from theodolite_comp.procedure.sample_validation import verdicts_of_reasons

    found = verdicts_of_reasons(["", "b", "a", "", "b"])
    assert found.reasons == ("b", "a")
    assert found.code.tolist() == [0, 1, 2, 0, 1]
    assert found.counts() == {"b": 2, "a": 1}
    assert len(verdicts_of_reasons([])) == 0
