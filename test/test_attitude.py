"""Ship attitude ↔ REP-103 quaternions, the Imu route to the station angles, heading wrap."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.attitude import (
    AttitudeDerivatives,
    attitude_derivatives,
    attitude_to_quaternion,
    causal_attitude_derivatives,
    interpolate_attitude,
    quaternion_to_attitude,
    station_angles_from_quaternion,
    unwrap_heading,
)
from theodolite_comp.method.frames import deck_to_station, direction_vector
from theodolite_comp.method.validation import FloatArray

D = math.radians

full_attitude = st.tuples(
    st.floats(0.0, 2 * math.pi),  # A
    st.floats(-D(89.9), D(89.9)),  # E
    st.floats(-D(89.0), D(89.0)),  # R
    st.floats(-D(89.0), D(89.0)),  # P
    st.floats(0.0, 2 * math.pi),  # H
)


def scipy_rotation(R: float, P: float, H: float) -> Rotation:
    """Independent route: intrinsic Z-Y-X, yaw = π/2 - H, pitch = -P, roll = R (METHOD.md)."""
    return Rotation.from_euler("ZYX", [math.pi / 2 - H, -P, R])


def enu_of_deck(rot: Rotation, A: float, E: float) -> FloatArray:
    # Deck (bow, up, starboard) → FLU (x, -z, y).
    x, y, z = (math.cos(E) * math.cos(A), math.sin(E), math.cos(E) * math.sin(A))
    out: FloatArray = rot.apply([x, -z, y])
    return out


def test_test_vector_via_imu() -> None:
    q = attitude_to_quaternion(D(3.0), D(-3.0), D(198.0))
    ca, ce = station_angles_from_quaternion(D(100.0), D(10.0), q)
    assert abs(float(ca) - D(297.54341308)) < 1e-7
    assert abs(float(ce) - D(7.55247998)) < 1e-7


@settings(max_examples=200, deadline=None)
@given(full_attitude)
def test_scipy_route_equals_matrix_route(x: tuple[float, ...]) -> None:
    A, E, R, P, H = x
    e, n, u = enu_of_deck(scipy_rotation(R, P, H), A, E)
    ca, ce = deck_to_station(A, E, R, P, H)
    s = np.array(direction_vector(ca, ce))  # station (N, U, E)
    assert np.allclose(s, [n, u, e], atol=1e-12)
    if abs(float(ce)) < D(89.0):
        ca_ref = math.atan2(e, n) % (2 * math.pi)
        d = (float(ca) - ca_ref + math.pi) % (2 * math.pi) - math.pi
        assert abs(d) < 1e-12 / math.cos(float(ce))
        assert abs(float(ce) - math.atan2(u, math.hypot(e, n))) < 1e-12


@settings(max_examples=200, deadline=None)
@given(full_attitude)
def test_our_quaternion_equals_scipy(x: tuple[float, ...]) -> None:
    _, _, R, P, H = x
    q = attitude_to_quaternion(R, P, H)
    q_ref = scipy_rotation(R, P, H).as_quat()  # (x, y, z, w)
    assert min(np.abs(q - q_ref).max(), np.abs(q + q_ref).max()) < 1e-12
    assert q[3] >= 0.0


@settings(max_examples=200, deadline=None)
@given(full_attitude)
def test_imu_route_equals_matrix_route(x: tuple[float, ...]) -> None:
    A, E, R, P, H = x
    q = attitude_to_quaternion(R, P, H)
    ca_q, ce_q = station_angles_from_quaternion(A, E, q)
    ca, ce = deck_to_station(A, E, R, P, H)
    assert np.allclose(direction_vector(ca_q, ce_q), direction_vector(ca, ce), atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(full_attitude)
def test_quaternion_round_trip(x: tuple[float, ...]) -> None:
    _, _, R, P, H = x
    att = quaternion_to_attitude(attitude_to_quaternion(R, P, H))
    assert abs(float(att.roll) - R) < 1e-9
    assert abs(float(att.pitch) - P) < 1e-9
    dh = (float(att.heading) - H + math.pi) % (2 * math.pi) - math.pi
    assert abs(dh) < 1e-9
    assert 0.0 <= float(att.heading) < 2 * math.pi


def test_quaternion_sign_does_not_matter() -> None:
    q = attitude_to_quaternion(D(3.0), D(-3.0), D(198.0))
    a, b = quaternion_to_attitude(q), quaternion_to_attitude(-q)
    assert np.allclose([a.roll, a.pitch, a.heading], [b.roll, b.pitch, b.heading], atol=1e-14)


def test_heading_north_is_yaw_ninety() -> None:
    # H = 0 (bow north): FLU x points to ENU north, i.e. yaw = +90° about up.
    q = attitude_to_quaternion(0.0, 0.0, 0.0)
    assert np.allclose(q, [0, 0, math.sin(math.pi / 4), math.cos(math.pi / 4)], atol=1e-15)


def test_vectorised_quaternions() -> None:
    R = np.linspace(-0.1, 0.1, 5)
    q = attitude_to_quaternion(R, 0.02, 1.0)
    assert q.shape == (5, 4)
    ca, _ = station_angles_from_quaternion(np.zeros(5), 0.1, q)
    assert ca.shape == (5,)


@pytest.mark.parametrize(
    ("q", "match"),
    [
        ([0.0, 0.0, 0.0, 2.0], "unit quaternions"),
        ([0.0, 0.0, 1.0], "shape"),
        ([0.0, 0.0, math.nan, 1.0], "finite"),
    ],
)
def test_bad_quaternion(q: list[float], match: str) -> None:
    with pytest.raises(InputError, match=rf"^q: .*{match}"):
        quaternion_to_attitude(q)


def test_interpolation_across_north() -> None:
    t_att = np.array([0.0, 1.0, 2.0])
    H = np.array([D(358.0), D(0.5), D(3.0)])  # crosses 0/2π
    att = interpolate_attitude(np.array([0.5, 1.5]), t_att, 0.0, 0.0, H)
    assert np.allclose(np.degrees(att.heading), [359.25, 1.75], atol=1e-9)
    assert att.valid.all()


def test_interpolation_outside_and_gaps_are_flagged() -> None:
    t_att = np.array([0.0, 1.0, 5.0])
    att = interpolate_attitude(np.array([-0.1, 0.5, 3.0, 6.0]), t_att, 0.01, 0.02, 1.0, max_gap=2.0)
    assert att.valid.tolist() == [False, True, False, False]
    assert np.isnan(att.roll[[0, 2, 3]]).all()
    assert math.isclose(float(att.pitch[1]), 0.02)


def test_epochs_on_the_samples_around_a_gap_are_alike() -> None:
    """The last sample before a gap and the first after it are both that sample itself.

    searchsorted(side="left") used to put an epoch exactly on the first sample
    after a gap into the gap: INVALID there, compensated on the last one before.
    """
    t_att = np.array([0.0, 0.1, 0.2, 5.0, 5.1])
    roll = np.array([0.01, 0.02, 0.03, 0.04, 0.05])
    epochs = np.array([0.2, 5.0, 0.2 + 1e-9, 5.0 - 1e-9, 0.0, 5.1])
    att = interpolate_attitude(epochs, t_att, roll, 0.0, 1.0, max_gap=0.5)
    assert att.valid.tolist() == [True, True, False, False, True, True]
    np.testing.assert_allclose(att.roll[[0, 1, 4, 5]], [0.03, 0.04, 0.01, 0.05], atol=1e-12)


def test_interpolation_needs_increasing_epochs() -> None:
    with pytest.raises(InputError, match="t_attitude: expected strictly increasing"):
        interpolate_attitude(0.5, [0.0, 1.0, 1.0], 0.0, 0.0, 0.0)


def test_unwrap_heading() -> None:
    h = unwrap_heading([D(359.0), D(1.0), D(3.0)])
    assert np.allclose(np.degrees(h), [359.0, 361.0, 363.0])


@pytest.mark.parametrize(("n", "length"), [(240, 25), (60, 51), (1000, 51), (5, 5)])
def test_savgol_derivative_equals_scipys_filter(n: int, length: int) -> None:
    from scipy.signal import savgol_filter

    from theodolite_comp.method.attitude import savgol_derivative

    x = np.cumsum(np.random.default_rng(n).normal(size=n)) * 1e-3
    for deriv in (1, 2):
        expected = savgol_filter(x, length, 3, deriv=deriv, delta=0.005, mode="interp")
        got = savgol_derivative(x, length, 3, deriv, 0.005)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9 * np.max(np.abs(expected)))


def _swing(t: FloatArray) -> tuple[list[FloatArray], list[FloatArray], list[FloatArray]]:
    """Roll, pitch and heading (across north) of a two-period swing and a slow turn, with
    their exact rates and accelerations."""
    w1, w2, w3 = 2 * np.pi / 8.0, 2 * np.pi / 11.0, 2 * np.pi / 6.3
    a, b, c = D(5.0), D(2.0), D(1.0)
    values = [
        a * np.sin(w1 * t) + 0.4 * a * np.sin(w2 * t + 1.0),
        b * np.cos(w3 * t),
        np.mod(D(359.0) + 0.002 * t + c * np.sin(w2 * t), 2 * np.pi),
    ]
    rates = [
        a * w1 * np.cos(w1 * t) + 0.4 * a * w2 * np.cos(w2 * t + 1.0),
        -b * w3 * np.sin(w3 * t),
        0.002 + c * w2 * np.cos(w2 * t),
    ]
    accels = [
        -a * w1**2 * np.sin(w1 * t) - 0.4 * a * w2**2 * np.sin(w2 * t + 1.0),
        -b * w3**2 * np.cos(w3 * t),
        -c * w2**2 * np.sin(w2 * t),
    ]
    return values, rates, accels


def _relative_rms(got: FloatArray, want: FloatArray) -> float:
    return float(np.sqrt(np.mean((got - want) ** 2)) / np.sqrt(np.mean(want**2)))


def test_causal_rates_follow_an_analytic_swing_and_the_centred_fit() -> None:
    """50 Hz attitude with the simulator's noise (1″, 1″, 2″): the one-sided fit within the
    bounds docs/method.md states (here 0.12 % and 0.24 % of the roll and pitch rates, 2 %
    and 3 % of their accelerations). A fit lagged by one sample (1.6 % and 1.9 % of the
    rates) or the bracket's backward difference (0.8 %, 1.5 %) is outside them."""
    t = np.arange(0.0, 60.0, 0.02)
    values, _, _ = _swing(t)
    rng = np.random.default_rng(7)
    noisy = [
        v + rng.normal(0.0, s * ARCSEC, t.size) for v, s in zip(values, (1, 1, 2), strict=True)
    ]
    tq = np.sort(rng.uniform(1.0, 59.0, 2000))
    _, rates, accels = _swing(tq)
    causal = causal_attitude_derivatives(tq, t, *noisy)
    centred = attitude_derivatives(tq, t, *noisy)
    for axis in range(2):
        assert _relative_rms(causal.rate[axis], rates[axis]) < 5e-3, axis
        assert _relative_rms(causal.rate[axis], centred.rate[axis]) < 5e-3, axis
        assert _relative_rms(causal.acceleration[axis], accels[axis]) < 5e-2, axis
        assert _relative_rms(causal.acceleration[axis], centred.acceleration[axis]) < 5e-2, axis
    # The heading across north (unwrapped): its rate is small against its 2″ noise.
    assert _relative_rms(causal.rate[2], rates[2]) < 3e-2
    assert _relative_rms(causal.acceleration[2], accels[2]) < 0.5


def test_causal_rates_take_no_attitude_after_the_bracket() -> None:
    """Each epoch's causal rates from the record cut just after its bracket's later sample
    (as a live buffer holds it) are the whole record's; the centred ones are not."""
    t = np.arange(0.0, 20.0, 0.005)
    values, _, _ = _swing(t)
    rng = np.random.default_rng(3)
    tq = np.concatenate([rng.uniform(2.0, 18.0, 12), t[[900, 1700]]])  # two on a sample
    whole = causal_attitude_derivatives(tq, t, *values)
    centred_whole = attitude_derivatives(tq, t, *values)
    for i, epoch in enumerate(tq):
        later = int(np.searchsorted(t, epoch, side="left"))
        kept = slice(later - 300, later + 1)  # 1.5 s up to the later sample
        cut = causal_attitude_derivatives([epoch], t[kept], *(v[kept] for v in values))
        # Within rounding (the grid's float steps from another first sample).
        for got, want, atol in (
            (cut.rate, whole.rate, 1e-8),
            (cut.acceleration, whole.acceleration, 1e-6),
        ):
            np.testing.assert_allclose([g[0] for g in got], [w[i] for w in want], atol=atol)
        centred = attitude_derivatives([epoch], t[kept], *(v[kept] for v in values))
        assert abs(centred.rate[0][0] - centred_whole.rate[0][i]) > 1e-6


def test_causal_rates_outside_the_record_are_the_nearest_end_ones() -> None:
    t = np.arange(0.0, 5.0, 0.02)
    values, _, _ = _swing(t)
    d = causal_attitude_derivatives([-1.0, t[0], t[-1], 6.0], t, *values)
    assert isinstance(d, AttitudeDerivatives)
    for axis in range(3):
        assert d.rate[axis][0] == d.rate[axis][1] and d.rate[axis][2] == d.rate[axis][3]
        assert d.acceleration[axis][2] == d.acceleration[axis][3]
