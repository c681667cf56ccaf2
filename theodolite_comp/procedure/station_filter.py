"""Position of the station T from two GPS antennas, Kalman-filtered (filterpy).

Each fix of antenna j gives T through its lever arm and the attitude at the
fix's epoch (Eq. 10-11, :func:`theodolite_comp.method.geodesy.station_position`).
A constant-velocity Kalman filter in a local ENU frame (origin: the first T)
fuses both antennas, each fix weighted by its NavSatFix covariance. With one
antenna silent for longer than ``antenna_timeout`` the filter goes on with the
other and says so; with none, the estimate is not valid.

The two antennas' disagreement ``|T_1 - T_2|`` is the paper's consistency check
(Eq. 12): the older of the two latest T's is carried to the newer epoch with
the filter's velocity before they are compared.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymap3d
from filterpy.kalman import KalmanFilter

from theodolite_comp.errors import InputError
from theodolite_comp.method.attitude import Attitude
from theodolite_comp.method.geodesy import Geodetic, station_position
from theodolite_comp.method.validation import FloatArray, lever_arm, positive_scalar

#: NavSatFix.position_covariance_type: 0 unknown (use the default sigma).
COVARIANCE_TYPE_UNKNOWN = 0

#: Step of the finite differences behind the local ENU → geodetic Jacobian, m.
JACOBIAN_STEP_M = 1.0

_EYE3 = np.eye(3)


@dataclass(frozen=True)
class _Anchor:
    """The filter's T after its last update, in geodetic coordinates, and the local
    Jacobian d(lat, lon, h)/d(e, n, u) there: what the predictions between fixes
    (at most some metres away) are converted with."""

    geodetic: FloatArray  # lat, lon (deg), h (m)
    jacobian: FloatArray  # (3, 3): deg/m, deg/m, m/m


@dataclass(frozen=True)
class _Prediction:
    """What every estimate until the next fix is predicted from (made once per update:
    the estimates, one per attitude sample, are ten times as many as the fixes).

    T at ``dt`` after the update is ``geodetic + rate * dt`` (the velocity through the
    anchor's Jacobian) and its ENU covariance the position block of ``F P Fᵀ + Q``,
    with ``F = [[I, dt I], [0, I]]``: ``P_pp + dt (P_pv + P_vp) + dt² P_vv`` plus the
    process noise's position block (:func:`_noise_blocks`).
    """

    geodetic: tuple[float, float, float]
    rate: tuple[float, float, float]  # deg/s, deg/s, m/s
    p_pp: FloatArray  # (3, 3) m²
    p_cross: FloatArray  # P_pv + P_vp, m²/s
    p_vv: FloatArray  # m²/s²
    disagreement: float  # m; NaN unless both antennas have a fix


def _noise_blocks(dt: float, var: float) -> tuple[float, float, float]:
    """The process noise over ``dt`` (s) per axis, white acceleration of variance ``var``:
    the position, position-velocity and velocity entries of filterpy's
    ``Q_discrete_white_noise(dim=2, dt, var)`` (Bar-Shalom p. 274), the same floats."""
    return 0.25 * dt**4 * var, 0.5 * dt**3 * var, dt**2 * var


def _process_noise(dt: float, var: float) -> FloatArray:
    """Q (6, 6) over ``dt`` for the state (e, n, u, ve, vn, vu): the blocks times I₃."""
    pp, pv, vv = _noise_blocks(dt, var)
    return np.kron(np.array([[pp, pv], [pv, vv]]), np.eye(3))


def _anchor(enu: FloatArray, origin: tuple[float, float, float]) -> _Anchor:
    """T at ``enu`` (about ``origin``) and its Jacobian, from one vectorized pymap3d call.

    pymap3d's enu2geodetic costs some 0.3 ms per call on a scalar; at 200 Hz of
    attitude (one estimate each) that was a third of the fusion node's CPU. Between
    two fixes the prediction moves T by the velocity times at most the fix period
    (under a metre at 20 Hz and 10 m/s): linear through the Jacobian, the error is
    of second order, below 1e-6 m for 1 m (curvature radius over 6e6 m).
    """
    points = enu[:, None] + np.hstack([np.zeros((3, 1)), np.eye(3) * JACOBIAN_STEP_M])
    lat, lon, h = pymap3d.enu2geodetic(points[0], points[1], points[2], *origin)
    values = np.vstack([lat, lon, h])
    return _Anchor(values[:, 0].copy(), (values[:, 1:] - values[:, :1]) / JACOBIAN_STEP_M)


@dataclass(frozen=True)
class StationEstimate:
    """The filter's T at one epoch."""

    latitude: float  # deg
    longitude: float  # deg
    height: float  # m, ellipsoidal
    covariance_enu: FloatArray  # (3, 3) m^2
    antennas_in_use: int
    gps_ok: tuple[bool, bool]
    disagreement: float  # m; NaN with fewer than two antennas in use
    valid: bool
    message: str


@dataclass
class _Antenna:
    lever_arm: FloatArray
    last_time: float = -math.inf
    last_enu: FloatArray | None = None


class StationFilter:
    """Kalman filter of T's position from GPS antennas 1 and 2.

    Args:
        lever_arm_gps1: T as seen from antenna 1, deck frame (x bow, y up, z starboard), m.
        lever_arm_gps2: The same from antenna 2.
        acceleration_sigma: White-noise acceleration of the ship, m/s² (process noise).
        default_fix_sigma: Per-axis fix sigma, m, when a fix carries no covariance.
        antenna_timeout: An antenna silent longer than this, s, is out of use.
    """

    def __init__(
        self,
        lever_arm_gps1: FloatArray | tuple[float, float, float],
        lever_arm_gps2: FloatArray | tuple[float, float, float],
        *,
        acceleration_sigma: float = 0.5,
        default_fix_sigma: float = 0.05,
        antenna_timeout: float = 1.0,
    ) -> None:
        self._antennas = (
            _Antenna(lever_arm("lever_arm_gps1", lever_arm_gps1)),
            _Antenna(lever_arm("lever_arm_gps2", lever_arm_gps2)),
        )
        self._accel_var = positive_scalar("acceleration_sigma", acceleration_sigma) ** 2
        self._default_var = positive_scalar("default_fix_sigma", default_fix_sigma) ** 2
        self.antenna_timeout = positive_scalar("antenna_timeout", antenna_timeout)
        self._origin: tuple[float, float, float] | None = None  # lat, lon (deg), h
        self._kf = KalmanFilter(dim_x=6, dim_z=3)  # state: e, n, u, ve, vn, vu
        self._kf.H = np.hstack([np.eye(3), np.zeros((3, 3))])
        self._time: float | None = None
        self._predicted: _Prediction | None = None  # from the state after the last update

    def _predict_to(self, t: float) -> None:
        assert self._time is not None
        dt = t - self._time
        if dt <= 0.0:
            return  # a late fix updates the current state; no backwards prediction
        f = np.eye(6)
        f[:3, 3:] = np.eye(3) * dt
        self._kf.F = f
        self._kf.Q = _process_noise(dt, self._accel_var)
        self._kf.predict()
        self._time = t

    def _fix_covariance(self, covariance: FloatArray | None, covariance_type: int) -> FloatArray:
        if covariance is None or covariance_type == COVARIANCE_TYPE_UNKNOWN:
            return np.eye(3) * self._default_var
        cov = np.asarray(covariance, dtype=np.float64).reshape(3, 3)
        if not np.all(np.isfinite(cov)) or np.any(np.diag(cov) <= 0.0):
            return np.eye(3) * self._default_var
        return cov

    def update_fix(
        self,
        antenna: int,
        t: float,
        latitude_deg: float,
        longitude_deg: float,
        height: float,
        attitude: Attitude,
        covariance: FloatArray | None = None,
        covariance_type: int = COVARIANCE_TYPE_UNKNOWN,
    ) -> None:
        """Fuse one fix of antenna 1 or 2 taken at epoch `t` (s) with the attitude at `t`.

        Raises:
            InputError: antenna not 1 or 2, or a non-finite position or attitude.
        """
        if antenna not in (1, 2):
            msg = f"antenna: expected 1 or 2, got {antenna!r}"
            raise InputError(msg)
        if not all(math.isfinite(v) for v in (t, latitude_deg, longitude_deg, height)):
            msg = (
                f"gps{antenna}: non-finite fix ({latitude_deg}, {longitude_deg}, {height}) at t={t}"
            )
            raise InputError(msg)
        state = self._antennas[antenna - 1]
        ecef = station_position(
            Geodetic(math.radians(latitude_deg), math.radians(longitude_deg), height),
            attitude,
            state.lever_arm,
        )
        if self._origin is None:
            lat, lon, h = pymap3d.ecef2geodetic(*ecef)
            self._origin = (float(lat), float(lon), float(h))
            self._kf.x = np.zeros(6)
            self._kf.P = np.diag([1.0, 1.0, 1.0, 100.0, 100.0, 100.0])
            self._time = t
        enu = np.array(pymap3d.ecef2enu(*ecef, *self._origin), dtype=np.float64)
        self._predict_to(t)
        self._kf.update(enu, R=self._fix_covariance(covariance, covariance_type))
        self._predicted = None
        state.last_time = t
        state.last_enu = enu

    def _prediction(self) -> _Prediction:
        """The state after the last update, as the estimates use it (made on first use)."""
        if self._predicted is None:
            assert self._origin is not None
            x, p = self._kf.x.reshape(6), self._kf.P
            anchor = _anchor(x[:3].copy(), self._origin)
            disagreement = math.nan
            a1, a2 = self._antennas
            if a1.last_enu is not None and a2.last_enu is not None:
                older, newer = sorted((a1, a2), key=lambda a: a.last_time)
                assert older.last_enu is not None and newer.last_enu is not None
                carried = older.last_enu + x[3:] * (newer.last_time - older.last_time)
                disagreement = float(np.linalg.norm(newer.last_enu - carried))
            g = anchor.geodetic.tolist()
            r = (anchor.jacobian @ x[3:]).tolist()
            self._predicted = _Prediction(
                (g[0], g[1], g[2]),
                (r[0], r[1], r[2]),
                p[:3, :3].copy(),
                p[:3, 3:] + p[3:, :3],
                p[3:, 3:].copy(),
                disagreement,
            )
        return self._predicted

    def estimate(self, t: float) -> StationEstimate:
        """T at epoch `t`, s (predicted from the last fix; the filter itself is not advanced)."""
        ok = (
            t - self._antennas[0].last_time <= self.antenna_timeout,
            t - self._antennas[1].last_time <= self.antenna_timeout,
        )
        in_use = int(ok[0]) + int(ok[1])
        if self._origin is None or self._time is None:
            return StationEstimate(
                math.nan,
                math.nan,
                math.nan,
                np.full((3, 3), np.nan),
                0,
                (False, False),
                math.nan,
                False,
                "no GPS fix yet",
            )
        dt = max(t - self._time, 0.0)
        pred = self._prediction()
        pp, _, _ = _noise_blocks(max(dt, 1e-9), self._accel_var)
        cov = pred.p_pp + dt * pred.p_cross + (dt * dt) * pred.p_vv + pp * _EYE3
        (g0, g1, g2), (r0, r1, r2) = pred.geodetic, pred.rate
        disagreement = pred.disagreement if in_use == 2 else math.nan
        if in_use == 0:
            message = f"no GPS fix within {self.antenna_timeout:g} s"
        elif in_use == 1:
            lost = 2 if ok[0] else 1
            message = f"gps{lost} lost: one-antenna mode on gps{3 - lost}"
        else:
            message = "both antennas in use"
        return StationEstimate(
            g0 + r0 * dt,
            g1 + r1 * dt,
            g2 + r2 * dt,
            cov,
            in_use,
            ok,
            disagreement,
            in_use > 0,
            message,
        )
