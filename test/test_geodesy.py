"""Geodesy checked against published third-party values, not against pymap3d itself.

Sources:
* MathWorks Mapping Toolbox, ``geodetic2aer`` documentation example "Find the AER
  coordinates of the Matterhorn with respect to Zermatt" (WGS 84): Zermatt
  lat0 = 46.017, lon0 = 7.750, h0 = 1673; Matterhorn lat = 45.977 (note: 45.977,
  not 45.976), lon = 7.658, h = 4531 → az = 238.08, elev = 18.744,
  slantRange = 8876.8 (shortG display, so asserted to those digits).
* GeographicLib ``CartConvert(1)`` manual, EXAMPLES:
  ``echo 33.3 44.4 6000 | CartConvert`` → ``3816209.60 3737108.55 3485109.57``;
  ``echo 33.3 44.4 6000 | CartConvert -l 33 44 20`` → ``37288.97 33374.29 5783.64``.
  (Its third example, ``-r`` of 30000 30000 0, is a point 6336 km below the
  surface with several solutions; not used.)
* WGS-84 defining constants (NIMA TR8350.2): a = 6378137 m, 1/f = 298.257223563,
  with the closed-form geodetic → ECEF formula evaluated in the test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from theodolite_comp.errors import GeodesyError, InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.attitude import Attitude
from theodolite_comp.method.geodesy import (
    Geodetic,
    ecef_to_geodetic,
    geodetic_to_ecef,
    geodetic_to_enu,
    refraction_correction,
    station_position,
    target_direction,
)
from theodolite_comp.method.validation import FloatArray

D = math.radians
WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563


def closed_form_ecef(lat: float, lon: float, h: float) -> FloatArray:
    e2 = WGS84_F * (2.0 - WGS84_F)
    n = WGS84_A / math.sqrt(1.0 - e2 * math.sin(lat) ** 2)
    return np.array(
        [
            (n + h) * math.cos(lat) * math.cos(lon),
            (n + h) * math.cos(lat) * math.sin(lon),
            (n * (1.0 - e2) + h) * math.sin(lat),
        ]
    )


def test_matterhorn_from_zermatt_mathworks() -> None:
    zermatt = Geodetic(D(46.017), D(7.750), 1673.0)
    matterhorn = Geodetic(D(45.977), D(7.658), 4531.0)
    t = target_direction(zermatt, matterhorn)
    assert round(math.degrees(float(t.azimuth)), 2) == 238.08
    assert round(math.degrees(float(t.elevation)), 3) == 18.744
    assert round(float(t.slant_range), 1) == 8876.8
    assert float(t.refraction) == 0.0


def test_cartconvert_geocentric_example() -> None:
    xyz = geodetic_to_ecef(Geodetic(D(33.3), D(44.4), 6000.0))
    assert np.allclose(xyz, [3816209.60, 3737108.55, 3485109.57], atol=0.005)


def test_cartconvert_local_example() -> None:
    enu = geodetic_to_enu(Geodetic(D(33.3), D(44.4), 6000.0), Geodetic(D(33.0), D(44.0), 20.0))
    assert np.allclose(enu, [37288.97, 33374.29, 5783.64], atol=0.005)


@pytest.mark.parametrize(
    ("lat", "lon", "h"),
    [(0.0, 0.0, 0.0), (90.0, 0.0, 0.0), (45.0, 120.0, 100.0), (-33.9, 18.4, 12.0)],
)
def test_wgs84_closed_form(lat: float, lon: float, h: float) -> None:
    xyz = geodetic_to_ecef(Geodetic(D(lat), D(lon), h))
    assert np.allclose(xyz, closed_form_ecef(D(lat), D(lon), h), atol=1e-6)


def test_ecef_round_trip() -> None:
    g = ecef_to_geodetic(geodetic_to_ecef(Geodetic(D(30.12), D(122.05), 35.0)))
    lat, lon, h = (float(np.asarray(v)) for v in g)
    assert math.isclose(lat, D(30.12), abs_tol=1e-12)
    assert math.isclose(lon, D(122.05), abs_tol=1e-12)
    assert math.isclose(h, 35.0, abs_tol=1e-6)


def _offset_enu(attitude: Attitude, lever: list[float]) -> FloatArray:
    antenna = Geodetic(D(30.0), D(122.0), 10.0)
    t = station_position(antenna, attitude, lever)
    return geodetic_to_enu(Geodetic(*ecef_to_geodetic(t)), antenna)


def test_station_position_signs() -> None:
    """Eq. 10-11 with simple geometry: the sign conventions of METHOD.md §1."""
    # Level, bow north, T 10 m ahead of the antenna: 10 m north.
    enu = _offset_enu(Attitude(0.0, 0.0, 0.0), [10.0, 0.0, 0.0])
    assert np.allclose(enu, [0.0, 10.0, 0.0], atol=1e-6)
    # Bow east: 10 m east.
    enu = _offset_enu(Attitude(0.0, 0.0, D(90.0)), [10.0, 0.0, 0.0])
    assert np.allclose(enu, [10.0, 0.0, 0.0], atol=1e-6)
    # Roll starboard down (R > 0), bow north, T 10 m up the mast: leans to starboard (east).
    enu = _offset_enu(Attitude(D(5.0), 0.0, 0.0), [0.0, 10.0, 0.0])
    assert np.allclose(enu, [10 * math.sin(D(5.0)), 0.0, 10 * math.cos(D(5.0))], atol=1e-6)
    # Pitch bow up (P > 0), T 10 m forward: rises.
    enu = _offset_enu(Attitude(0.0, D(5.0), 0.0), [10.0, 0.0, 0.0])
    assert np.allclose(enu, [0.0, 10 * math.cos(D(5.0)), 10 * math.sin(D(5.0))], atol=1e-6)


def test_station_position_vectorised_and_lengths() -> None:
    n = 4
    antenna = Geodetic(np.full(n, D(30.0)), np.full(n, D(122.0)), np.zeros(n))
    att = Attitude(np.zeros(n), np.zeros(n), np.linspace(0, 1, n))
    assert station_position(antenna, att, [1.0, 2.0, 3.0]).shape == (n, 3)
    with pytest.raises(InputError, match="mismatched"):
        station_position(antenna, Attitude(np.zeros(3), 0.0, 0.0), [1.0, 2.0, 3.0])


def test_lever_arm_missing() -> None:
    with pytest.raises(InputError, match="lever_arm_deck: lever arm missing"):
        station_position(Geodetic(0.5, 2.0, 0.0), Attitude(0.0, 0.0, 0.0), None)
    with pytest.raises(InputError, match=r"lever_arm_deck: expected 3 numbers"):
        station_position(Geodetic(0.5, 2.0, 0.0), Attitude(0.0, 0.0, 0.0), [1.0, 2.0])


def test_refraction_formula() -> None:
    # k·d/(2R): 0.13 · 15 km / (2 · 6371 km) = 1.5304e-4 rad ≈ 31.6″ (METHOD.md §9: "about 30″").
    dz = float(refraction_correction(15000.0, 0.13))
    assert math.isclose(dz, 0.13 * 15000.0 / (2 * 6371000.0), rel_tol=1e-15)
    assert 30.0 < dz / ARCSEC < 33.0
    assert float(refraction_correction(15000.0, 0.0)) == 0.0


def test_target_direction_with_refraction() -> None:
    station = Geodetic(D(30.0), D(122.0), 10.0)
    target = Geodetic(D(30.1), D(122.05), 10.0)
    geo = target_direction(station, target)
    app = target_direction(station, target, refraction_k=0.13)
    d = float(geo.slant_range) * math.cos(float(geo.elevation))
    assert math.isclose(float(app.refraction), 0.13 * d / (2 * 6371000.0), rel_tol=1e-12)
    assert math.isclose(float(app.elevation - geo.elevation), float(app.refraction), rel_tol=1e-9)
    assert float(app.azimuth) == float(geo.azimuth)


def test_coincident_target_is_a_geodesy_error() -> None:
    p = Geodetic(D(30.0), D(122.0), 10.0)
    with pytest.raises(GeodesyError, match=r"within 1\.0 m"):
        target_direction(p, p)


@pytest.mark.parametrize(
    ("target", "name"),
    [
        (Geodetic(46.0, 0.1, 0.0), "target.lat"),  # degrees passed as radians
        (Geodetic(0.8, math.nan, 0.0), "target.lon"),
        (Geodetic(0.8, 0.1, 1e7), "target.h"),
    ],
)
def test_bad_coordinates(target: Geodetic, name: str) -> None:
    with pytest.raises(InputError, match=rf"^{name}:"):
        target_direction(Geodetic(D(30.0), D(122.0), 0.0), target)
