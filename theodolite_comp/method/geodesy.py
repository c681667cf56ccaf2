"""Geodesy of the station and the targets (Eq. 10-11, METHOD.md §5 and §9).

All ellipsoid work is pymap3d's (WGS-84); this module only arranges frames.
Latitudes and longitudes are radians like every other angle of the package
(``sensor_msgs/NavSatFix`` and the parameter file hold degrees: convert with
``numpy.radians`` at the edge). Heights are ellipsoidal, metres.

Frames: the station frame is (north, up, east) (METHOD.md §1); pymap3d's local
frame is ENU. ``T`` is the intersection of the theodolite axes; the lever arm
``c_j`` is T as seen from GPS antenna j, in the deck frame (x bow, y up,
z starboard), metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pymap3d
from numpy.typing import ArrayLike

from theodolite_comp.errors import GeodesyError, InputError
from theodolite_comp.method.angles import wrap_two_pi
from theodolite_comp.method.attitude import Attitude
from theodolite_comp.method.frames import attitude_matrix
from theodolite_comp.method.validation import (
    HALF_PI,
    FloatArray,
    azimuth_array,
    broadcast,
    finite_array,
    lever_arm,
)

#: Mean Earth radius, m, in the refraction correction k·d/(2·R_earth).
EARTH_RADIUS: float = 6371000.0

#: Heights accepted, m: from the deepest ocean floor to well above any surveyed target.
HEIGHT_LIMITS: tuple[float, float] = (-11000.0, 100000.0)

#: Closer than this, m, a target direction is meaningless.
MIN_RANGE: float = 1.0


class Geodetic(NamedTuple):
    """Geodetic positions (WGS-84).

    Attributes:
        lat: Latitude, rad, in [-π/2, π/2].
        lon: Longitude, rad, in [-2π, 2π].
        h: Ellipsoidal height, m.
    """

    lat: ArrayLike
    lon: ArrayLike
    h: ArrayLike


@dataclass(frozen=True)
class TargetDirection:
    """Direction and distance of a target from the station T.

    Attributes:
        azimuth: True azimuth from north, clockwise, rad, [0, 2π).
        elevation: Elevation above the local (ellipsoid-normal) horizon, rad;
            includes ``refraction``.
        slant_range: Straight-line distance, m.
        refraction: Refraction added to the geometric elevation, rad (0 when off).
    """

    azimuth: FloatArray
    elevation: FloatArray
    slant_range: FloatArray
    refraction: FloatArray


def _geodetic(name: str, position: Geodetic) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Check and broadcast a geodetic position."""
    lat = finite_array(f"{name}.lat", position.lat, -HALF_PI, HALF_PI)
    lon = azimuth_array(f"{name}.lon", position.lon)
    h = finite_array(f"{name}.h", position.h, *HEIGHT_LIMITS, unit="m")
    lat_b, lon_b, h_b = broadcast(**{f"{name}.lat": lat, f"{name}.lon": lon, f"{name}.h": h})
    return lat_b, lon_b, h_b


def geodetic_to_ecef(position: Geodetic) -> FloatArray:
    """ECEF coordinates of geodetic positions (WGS-84, pymap3d).

    Args:
        position: Latitude, longitude (rad), ellipsoidal height (m).

    Returns:
        ECEF ``(x, y, z)`` in metres, shape ``broadcast_shape + (3,)``.

    Raises:
        InputError: a coordinate is missing, not finite or out of range.
    """
    return _ecef_of(*_geodetic("position", position))


def _ecef_of(lat: FloatArray, lon: FloatArray, h: FloatArray) -> FloatArray:
    """:func:`geodetic_to_ecef` of checked coordinates."""
    x, y, z = pymap3d.geodetic2ecef(lat, lon, h, deg=False)
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1).astype(np.float64)


def ecef_to_geodetic(ecef: ArrayLike) -> Geodetic:
    """Geodetic positions of ECEF coordinates (WGS-84, pymap3d).

    Args:
        ecef: ``(x, y, z)`` in metres, shape ``(..., 3)``.

    Returns:
        Latitude, longitude (rad, longitude in (-π, π]) and ellipsoidal height (m),
        as float64 arrays.

    Raises:
        InputError: not finite or not of trailing size 3.
        GeodesyError: a point too close to the Earth's centre to have a position.
    """
    xyz = _ecef("ecef", ecef)
    if np.any(np.linalg.norm(xyz, axis=-1) < 1.0e6):
        raise GeodesyError("ecef: a point lies within 1000 km of the Earth's centre")
    lat, lon, h = pymap3d.ecef2geodetic(xyz[..., 0], xyz[..., 1], xyz[..., 2], deg=False)
    return Geodetic(
        np.asarray(lat, dtype=np.float64),
        np.asarray(lon, dtype=np.float64),
        np.asarray(h, dtype=np.float64),
    )


def _ecef(name: str, value: ArrayLike) -> FloatArray:
    arr = finite_array(name, value, unit="m")
    if arr.ndim == 0 or arr.shape[-1] != 3:
        raise InputError(f"{name}: expected ECEF (x, y, z) of shape (..., 3), got {arr.shape}")
    return arr


def enu_to_ecef_rotation(vectors_enu: FloatArray, lat: FloatArray, lon: FloatArray) -> FloatArray:
    """Rotate local ENU vectors at (lat, lon) into ECEF axes (no translation, no checks).

    Args:
        vectors_enu: ``(east, north, up)``, shape ``(..., 3)``.
        lat: Latitude of the local frame, rad.
        lon: Longitude of the local frame, rad.

    Returns:
        ECEF-axis components, shape ``(..., 3)``.
    """
    u, v, w = pymap3d.enu2uvw(
        vectors_enu[..., 0], vectors_enu[..., 1], vectors_enu[..., 2], lat, lon, deg=False
    )
    return np.stack(np.broadcast_arrays(u, v, w), axis=-1).astype(np.float64)


def station_to_enu(v_station: FloatArray) -> FloatArray:
    """Station-frame components (north, up, east) as ENU (east, north, up)."""
    return v_station[..., [2, 0, 1]]


def station_position(
    antenna: Geodetic, attitude: Attitude, lever_arm_deck: ArrayLike | None
) -> FloatArray:
    """ECEF position of T from one GPS antenna, Eq. 10-11.

    ``x_s = M(R, P, H) · c`` (station frame, Eq. 10), then
    ``RX = ECEF(antenna) + C_enu→ecef(lat, lon) · x_s`` (Eq. 11), the local
    frame taken at the antenna as in the paper. Pass the corrected attitude
    (R - ErrR, P - ErrP, H - ErrH) when the attitude errors are known.

    Args:
        antenna: Antenna positions (rad, rad, m), one per epoch.
        attitude: Attitude at the same epochs, rad.
        lever_arm_deck: ``c``: T as seen from the antenna, deck frame, m, shape (3,).

    Returns:
        ECEF positions of T, m, shape ``(n, 3)`` (or ``(3,)`` for scalar input).

    Raises:
        InputError: bad coordinates, attitude or lever arm, or mismatched lengths.
    """
    c = lever_arm("lever_arm_deck", lever_arm_deck)
    lat, lon, h = _geodetic("antenna", antenna)
    m = attitude_matrix(attitude.roll, attitude.pitch, attitude.heading)
    x_s = m @ c  # Eq. 10, station frame (N, U, E)
    try:
        origin = _ecef_of(lat, lon, h)  # checked above
        shape = np.broadcast_shapes(origin.shape, x_s.shape)
    except ValueError as exc:
        raise InputError(
            f"mismatched lengths: antenna {lat.shape}, attitude {m.shape[:-2]}; "
            "expected one attitude per antenna epoch"
        ) from exc
    x_s = np.broadcast_to(x_s, shape)
    lat_b = np.broadcast_to(lat, shape[:-1])
    lon_b = np.broadcast_to(lon, shape[:-1])
    out: FloatArray = origin + enu_to_ecef_rotation(station_to_enu(x_s), lat_b, lon_b)
    return out


def refraction_correction(horizontal_distance: ArrayLike, k: float) -> FloatArray:
    """Apparent rise of a target's elevation by atmospheric refraction.

    The standard geodetic formula ``Δε = k · d / (2 · R_earth)`` (rad), with
    ``k`` the refraction coefficient (about 0.13 over land by day, varying
    from about -1 to 1 near the sea surface), ``d`` the horizontal distance and
    ``R_earth`` = 6371 km. It models a ray of constant curvature ``k/R_earth``
    and suits near-horizon targets (METHOD.md §9: about 30″ at 15 km for
    k = 0.13); it is not a model for steep sight lines.

    Args:
        horizontal_distance: ``d``, m (>= 0).
        k: Refraction coefficient; 0 turns the correction off.

    Returns:
        Elevation increment, rad (positive: the target appears higher).

    Raises:
        InputError: negative or non-finite distance, or non-finite k.
    """
    d = finite_array("horizontal_distance", horizontal_distance, 0.0, math.inf, unit="m")
    kk = float(finite_array("k", k, -10.0, 10.0, unit=""))
    out: FloatArray = kk * d / (2.0 * EARTH_RADIUS)
    return out


def target_direction(
    station: Geodetic, target: Geodetic, *, refraction_k: float = 0.0
) -> TargetDirection:
    """True azimuth, elevation and range of a surveyed target from T.

    Geometry in ECEF (pymap3d ``geodetic2aer``), so Earth curvature is exact;
    the elevation is relative to the ellipsoid normal at T. With
    ``refraction_k`` ≠ 0 the apparent elevation is returned: the geometric one
    raised by :func:`refraction_correction` of the horizontal distance
    ``slant_range · cos(elevation)``.

    Args:
        station: Position of T (rad, rad, m).
        target: Position of the target (rad, rad, m), broadcastable with ``station``.
        refraction_k: Refraction coefficient k; default 0 = off.

    Returns:
        The target's direction and distance.

    Raises:
        InputError: bad coordinates or k.
        GeodesyError: target and station closer than 1 m (direction undefined).
    """
    lat0, lon0, h0 = _geodetic("station", station)
    lat, lon, h = _geodetic("target", target)
    az, el, rng = pymap3d.geodetic2aer(lat, lon, h, lat0, lon0, h0, deg=False)
    az, el, rng = (np.asarray(v, dtype=np.float64) for v in (az, el, rng))
    if np.any(rng < MIN_RANGE):
        raise GeodesyError(
            f"target: {int(np.sum(rng < MIN_RANGE))} target(s) within {MIN_RANGE} m of the "
            "station; their direction is undefined"
        )
    refr = (
        refraction_correction(rng * np.cos(el), refraction_k)
        if refraction_k != 0.0
        else np.zeros_like(el)
    )
    return TargetDirection(
        azimuth=wrap_two_pi(az), elevation=el + refr, slant_range=rng, refraction=refr
    )


def geodetic_to_enu(point: Geodetic, origin: Geodetic) -> FloatArray:
    """Local ENU coordinates of points relative to an origin (pymap3d ``geodetic2enu``).

    Args:
        point: Positions (rad, rad, m).
        origin: Origin of the local frame (rad, rad, m).

    Returns:
        ``(east, north, up)``, m, shape ``broadcast_shape + (3,)``.

    Raises:
        InputError: bad coordinates.
    """
    lat0, lon0, h0 = _geodetic("origin", origin)
    lat, lon, h = _geodetic("point", point)
    e, n, u = pymap3d.geodetic2enu(lat, lon, h, lat0, lon0, h0, deg=False)
    return np.stack(np.broadcast_arrays(e, n, u), axis=-1).astype(np.float64)


@dataclass(frozen=True)
class LocalFrame:
    """A local ENU frame: its origin in ECEF and the rotation of ECEF axes onto it.

    Attributes:
        origin_ecef: The origin, ECEF, m, shape (3,).
        rotation: Rows ê, n̂, û in ECEF axes, shape (3, 3).
    """

    origin_ecef: FloatArray
    rotation: FloatArray

    @classmethod
    def at(cls, origin: Geodetic) -> LocalFrame:
        """The ENU frame at a geodetic origin (rad, rad, m)."""
        lat, lon, _ = (float(v) for v in _geodetic("origin", origin))
        sl, cl, sp, cp = math.sin(lon), math.cos(lon), math.sin(lat), math.cos(lat)
        rotation = np.array(
            [[-sl, cl, 0.0], [-sp * cl, -sp * sl, cp], [cp * cl, cp * sl, sp]], dtype=np.float64
        )
        return cls(geodetic_to_ecef(origin).reshape(3), rotation)

    def enu(self, ecef: ArrayLike) -> FloatArray:
        """ENU coordinates of ECEF points, m, shape ``(..., 3)`` (no checks: a hot path)."""
        out: FloatArray = (np.asarray(ecef, dtype=np.float64) - self.origin_ecef) @ self.rotation.T
        return out
