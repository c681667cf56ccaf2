"""Station T from two GPS antennas: accuracy, disagreement, one-antenna mode."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest

from theodolite_comp.method.attitude import Attitude
from theodolite_comp.method.frames import attitude_matrix
from theodolite_comp.procedure.station_filter import StationFilter

ARM1 = np.array([12.0, 4.0, -1.5])
ARM2 = np.array([-18.0, 4.5, 2.0])
T0 = (30.0, 122.0, 10.0)  # deg, deg, m


def _antenna_fix(
    t_enu: np.ndarray, r: float, p: float, h: float, arm: np.ndarray
) -> tuple[float, ...]:
    """Antenna geodetic position such that T = antenna + M·arm (built in ENU at T0)."""
    n, u, e = attitude_matrix(r, p, h) @ arm  # station frame (N, U, E)
    east, north, up = t_enu - np.array([e, n, u])
    lat, lon, alt = pymap3d.enu2geodetic(east, north, up, *T0)
    return float(lat), float(lon), float(alt)


def _run(
    filt: StationFilter,
    seconds: float,
    *,
    sigma: float,
    skip: int | None = None,
    arm2_error: float = 0.0,
) -> tuple[np.ndarray, float]:
    rng = np.random.default_rng(4)
    velocity = np.array([3.0, 4.0, 0.0])  # m/s, ENU
    errors = []
    for k in range(int(seconds * 10)):
        t = 0.1 * k
        truth = velocity * t
        r, p, h = 0.05 * math.sin(0.8 * t), 0.02 * math.cos(0.5 * t), 0.6435
        att = Attitude(np.array(r), np.array(p), np.array(h))
        for antenna, arm in ((1, ARM1), (2, ARM2 + np.array([0.0, 0.0, arm2_error]))):
            if antenna == skip and t > 5.0:
                continue
            lat, lon, alt = _antenna_fix(truth, r, p, h, arm)
            dn, de, du = rng.normal(0.0, sigma, 3)
            lat += math.degrees(dn / 6.37e6)
            lon += math.degrees(de / (6.37e6 * math.cos(math.radians(lat))))
            filt.update_fix(
                antenna,
                t + 0.001 * antenna,
                lat,
                lon,
                alt + du,
                att,
                covariance=np.eye(3).ravel() * sigma**2,
                covariance_type=2,
            )
        est = filt.estimate(t + 0.002)
        e, n, u = pymap3d.geodetic2enu(est.latitude, est.longitude, est.height, *T0)
        errors.append(np.array([e, n, u]) - (truth + velocity * 0.002))
    return np.array(errors), t


def test_fused_station_is_accurate_and_consistent() -> None:
    filt = StationFilter(ARM1, ARM2)
    errors, t = _run(filt, 30.0, sigma=0.05)
    settled = np.linalg.norm(errors[100:], axis=1)
    assert np.sqrt(np.mean(settled**2)) < 0.05  # better than one 5 cm fix
    est = filt.estimate(t)
    assert est.antennas_in_use == 2 and est.valid and est.gps_ok == (True, True)
    assert est.disagreement < 0.3
    assert np.all(np.diag(est.covariance_enu) < 0.05**2)


def test_wrong_lever_arm_shows_as_disagreement() -> None:
    filt = StationFilter(ARM1, ARM2)
    _, t = _run(filt, 10.0, sigma=0.01, arm2_error=1.0)  # antenna 2 surveyed 1 m off
    assert filt.estimate(t).disagreement == pytest.approx(1.0, abs=0.1)


def test_one_antenna_lost_keeps_going() -> None:
    filt = StationFilter(ARM1, ARM2)
    errors, t = _run(filt, 20.0, sigma=0.05, skip=2)
    est = filt.estimate(t)
    assert (est.antennas_in_use, est.gps_ok, est.valid) == (1, (True, False), True)
    assert "gps2 lost" in est.message and math.isnan(est.disagreement)
    assert np.sqrt(np.mean(np.sum(errors[-50:] ** 2, axis=1))) < 0.1


def test_no_fix_is_invalid() -> None:
    filt = StationFilter(ARM1, ARM2)
    assert not filt.estimate(0.0).valid
    _run(filt, 2.0, sigma=0.05)
    late = filt.estimate(10.0)
    assert (late.valid, late.antennas_in_use) == (False, 0)
    assert "no GPS fix within 1 s" in late.message


@pytest.mark.parametrize("ahead_s", [0.002, 0.05, 1.0])
def test_prediction_between_fixes_is_pymap3d_s_geodetic(ahead_s: float) -> None:
    """The estimate between fixes converts the filter's predicted ENU position as
    pymap3d's enu2geodetic does, to 0.1 mm up to 1 s (10 m) past the last fix."""
    filt = StationFilter(ARM1, ARM2)
    _run(filt, 3.0, sigma=0.02)
    t_last = 0.1 * 29 + 0.002  # the last fix of antenna 2
    est = filt.estimate(t_last + ahead_s)
    kf, origin, t_filter = filt._kf, filt._origin, filt._time
    assert origin is not None and t_filter is not None
    predicted = kf.x[:3] + kf.x[3:] * (t_last + ahead_s - t_filter)
    lat, lon, h = pymap3d.enu2geodetic(*predicted, *origin)
    # Back to metres about the truth: the two positions' distance.
    e, n, u = pymap3d.geodetic2enu(est.latitude, est.longitude, est.height, lat, lon, h)
    assert math.hypot(e, n, u) < 1e-4, (e, n, u)
    assert math.hypot(*(kf.x[3:] * ahead_s)) > 0.9 * 5.0 * ahead_s  # it moved (5 m/s)


@pytest.mark.parametrize("ahead_s", [0.0, 0.002, 0.05, 1.0])
def test_estimate_is_the_filters_prediction(ahead_s: float) -> None:
    """The estimate's covariance is the position block of F P Fᵀ + Q (filterpy's Q), its
    position x + v dt through the anchor, its disagreement the latest fixes' (the blocks
    made once per update give the floats of the full matrices to 1e-12)."""
    from filterpy.common import Q_discrete_white_noise

    from theodolite_comp.procedure.station_filter import _anchor, _process_noise

    filt = StationFilter(ARM1, ARM2, acceleration_sigma=0.7)
    _run(filt, 3.0, sigma=0.02)
    kf, t_filter = filt._kf, filt._time
    assert t_filter is not None and filt._origin is not None
    for dt in (0.013, 0.05, 0.1):
        q = Q_discrete_white_noise(dim=2, dt=dt, var=0.49, block_size=3, order_by_dim=False)
        assert np.array_equal(_process_noise(dt, 0.49), q)
    est = filt.estimate(t_filter + ahead_s)
    f = np.eye(6)
    f[:3, 3:] = np.eye(3) * ahead_s
    q = Q_discrete_white_noise(
        dim=2, dt=max(ahead_s, 1e-9), var=0.49, block_size=3, order_by_dim=False
    )
    expected = (f @ kf.P @ f.T + q)[:3, :3]
    np.testing.assert_allclose(est.covariance_enu, expected, rtol=1e-12, atol=0.0)
    x = kf.x.reshape(6)
    anchor = _anchor(x[:3].copy(), filt._origin)
    position = anchor.geodetic + anchor.jacobian @ (x[3:] * ahead_s)
    np.testing.assert_allclose(
        [est.latitude, est.longitude, est.height], position, rtol=1e-12, atol=0.0
    )
    a1, a2 = filt._antennas
    assert a1.last_enu is not None and a2.last_enu is not None
    carried = a1.last_enu + x[3:] * (a2.last_time - a1.last_time)
    if est.antennas_in_use < 2:  # 1 s on: antenna 1's fix is older than the timeout
        assert math.isnan(est.disagreement) and ahead_s == 1.0
    else:
        disagreement = float(np.linalg.norm(a2.last_enu - carried))
        assert est.disagreement == pytest.approx(disagreement, rel=1e-12)
