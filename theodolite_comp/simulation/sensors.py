"""The simulated sensors: two GPS antennas on lever arms, and the theodolite.

GPS: antenna j sits at ``T - M(true attitude)·c_j`` (c_j: T as seen from the
antenna, deck frame), the exact inverse of
:func:`theodolite_comp.method.geodesy.station_position` (Eq. 10-11, local frame at the
antenna): with noise off, ``station_position(fix_j, true attitude, c_j)``
returns T to well under a micrometre. Differential-GPS noise is white, in the
antenna's local east/north/up, and the fix carries its diagonal covariance.

Theodolite: the deck-frame direction of each target is computed from the TRUE
attitude at the measurement epoch (``station_to_deck`` of the true station
angles); encoder noise is added to A and E. The measurement is stamped on the
theodolite's clock, ``true epoch + clock offset``.
"""

from __future__ import annotations

import math

import numpy as np

from theodolite_comp.method.angles import wrap_two_pi
from theodolite_comp.method.attitude import Attitude
from theodolite_comp.method.frames import AnglePair, attitude_matrix, station_to_deck
from theodolite_comp.method.geodesy import (
    Geodetic,
    ecef_to_geodetic,
    enu_to_ecef_rotation,
    geodetic_to_ecef,
    station_to_enu,
)
from theodolite_comp.method.validation import HALF_PI, FloatArray

#: Fixed-point iterations of the antenna position (the local frame is taken at the antenna).
ANTENNA_ITERATIONS: int = 3


def antenna_positions(station: Geodetic, attitude: Attitude, lever_arm: FloatArray) -> Geodetic:
    """True geodetic positions of a GPS antenna whose lever arm to T is ``lever_arm``.

    Solves ``T = ECEF(antenna) + C_enu→ecef(antenna) · M(R, P, H) · c`` for the
    antenna (Eq. 10-11 backwards) by fixed-point iteration on the local frame.

    Args:
        station: True positions of T (rad, rad, m), arrays of n.
        attitude: True attitude at the same epochs, rad.
        lever_arm: ``c``: T as seen from the antenna, deck frame, m, shape (3,).

    Returns:
        Antenna positions (rad, rad, m), arrays of n.
    """
    t_ecef = geodetic_to_ecef(station)
    m = attitude_matrix(attitude.roll, attitude.pitch, attitude.heading)
    x_enu = station_to_enu(m @ lever_arm)  # Eq. 10 in the station frame, as E, N, U
    lat, lon = np.asarray(station.lat, dtype=np.float64), np.asarray(station.lon, dtype=np.float64)
    antenna = t_ecef
    for _ in range(ANTENNA_ITERATIONS):
        antenna = t_ecef - enu_to_ecef_rotation(x_enu, lat, lon)
        position = ecef_to_geodetic(antenna)
        lat, lon = np.asarray(position.lat), np.asarray(position.lon)
    return ecef_to_geodetic(antenna)


def add_enu_noise(position: Geodetic, noise_enu: FloatArray) -> Geodetic:
    """Displace geodetic positions by local (east, north, up) offsets, m, shape (n, 3)."""
    lat, lon = (
        np.asarray(position.lat, dtype=np.float64),
        np.asarray(position.lon, dtype=np.float64),
    )
    ecef = geodetic_to_ecef(position) + enu_to_ecef_rotation(noise_enu, lat, lon)
    return ecef_to_geodetic(ecef)


def deck_angles(ca: FloatArray, ce: FloatArray, attitude: Attitude) -> AnglePair:
    """Deck-frame (A, E) of station directions at the true attitude (inverse of Eq. 1-3)."""
    return station_to_deck(ca, ce, attitude.roll, attitude.pitch, attitude.heading)


def add_angle_noise(angles: AnglePair, sigma: float, rng: np.random.Generator) -> AnglePair:
    """Encoder noise of standard deviation ``sigma`` (rad) on A and E; A wrapped, E clipped."""
    n = angles.azimuth.shape
    if sigma == 0.0:
        return AnglePair(angles.azimuth.copy(), angles.elevation.copy())
    noise = rng.standard_normal((2, *n)) * sigma
    return AnglePair(
        wrap_two_pi(angles.azimuth + noise[0]),
        np.clip(angles.elevation + noise[1], -HALF_PI, HALF_PI),
    )


def epochs_ns(duration_s: float, rate_hz: float) -> np.ndarray:
    """Sample epochs ``k·period`` (ns from the start) within ``[0, duration]``.

    The period is rounded to whole nanoseconds, so rates that divide each
    other (50 Hz attitude, 10 Hz theodolite) share epochs exactly.
    """
    period_ns = max(1, round(1e9 / rate_hz))
    n = math.floor(duration_s * 1e9 / period_ns + 1e-9) + 1
    return np.arange(n, dtype=np.int64) * np.int64(period_ns)


def observation_schedule(
    t: FloatArray, n_targets: int, dwell_s: float, slew_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Which cooperative target the theodolite looks at, cycling, at epochs ``t``.

    Each target is observed for ``dwell_s``, then the theodolite slews for
    ``slew_s`` (no measurements) to the next; the cycle repeats.

    Returns:
        ``(keep, index)``: a mask of the epochs with a measurement and the
        target index at those epochs.
    """
    slot = dwell_s + slew_s
    k = np.floor(t / slot).astype(np.int64)
    keep = (t - k * slot) < dwell_s
    return keep, (k % n_targets)[keep]


def mission_schedule(t: FloatArray, duration_s: float, segments: int) -> np.ndarray:
    """Mask of the epochs inside the mission segments (85 % of each of ``segments`` equal slots)."""
    slot = duration_s / segments
    k = np.floor(t / slot)
    keep: np.ndarray = ((t - k * slot) < 0.85 * slot) & (k < segments)
    return keep
