"""Deck and station frames, and the attitude transform between them (Eq. 1-3).

Frames (METHOD.md §1):

* deck (ship body): x to the bow, y up (deck normal), z to starboard. The
  theodolite measures azimuth ``A`` from the bow line, clockwise seen from
  above, and elevation ``E`` above the deck plane.
* station (local level at T): x north, y up, z east. ``CA`` from true north,
  clockwise; ``CE`` above the local horizon.

Attitude: roll ``R`` starboard-down positive, pitch ``P`` bow-up positive,
heading ``H`` clockwise from true north.

Eq. 3 reads ``M = (Rx(R) · Rz(P) · Ry(H))^-1 = Ry(H)^T · Rz(P)^T · Rx(R)^T``
(the inverse applies to the whole product, METHOD.md §2), with::

    Rx(R) = [[1, 0, 0], [0, cR, sR], [0, -sR, cR]]
    Rz(P) = [[cP, sP, 0], [-sP, cP, 0], [0, 0, 1]]
    Ry(H) = [[cH, 0, sH], [0, 1, 0], [-sH, 0, cH]]

A deck vector is first levelled (roll, then pitch undone: ``w = Rz^T Rx^T d``)
and then turned about the vertical by the heading. That last rotation only adds
``H`` to the azimuth, which is why ``dCA/dH = 1`` and ``dCE/dH = 0`` (Eq. 4-5),
and why the code computes ``CA = atan2(w_z, w_x) + H`` rather than a third
matrix product.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import wrap_two_pi
from theodolite_comp.method.validation import (
    FloatArray,
    azimuth_array,
    broadcast,
    elevation_array,
    finite_array,
    roll_array,
)


class AnglePair(NamedTuple):
    """An (azimuth, elevation) pair of arrays, radians."""

    azimuth: FloatArray
    elevation: FloatArray


class Vector3(NamedTuple):
    """The three components of a batch of vectors, each an array."""

    x: FloatArray
    y: FloatArray
    z: FloatArray


def direction_vector(azimuth: FloatArray, elevation: FloatArray) -> Vector3:
    """Unit vector of a direction, Eq. 1: ``[cos E cos A, sin E, cos E sin A]``.

    The same formula serves both frames (deck: x bow, y up, z starboard;
    station: x north, y up, z east).

    Args:
        azimuth: ``A`` (or ``CA``), rad.
        elevation: ``E`` (or ``CE``), rad.

    Returns:
        The unit vector components.
    """
    cos_e = np.cos(elevation)
    return Vector3(cos_e * np.cos(azimuth), np.sin(elevation), cos_e * np.sin(azimuth))


def vector_angles(x: FloatArray, y: FloatArray, z: FloatArray) -> AnglePair:
    """Azimuth and elevation of a vector, Eq. 2.

    ``atan2`` for both angles (rather than ``asin(y)``) keeps full precision
    near the zenith and does not need a unit vector.

    Args:
        x: Forward (bow / north) component.
        y: Up component.
        z: Right (starboard / east) component.

    Returns:
        Azimuth in [0, 2π) and elevation in [-π/2, π/2], rad.
    """
    return AnglePair(wrap_two_pi(np.arctan2(z, x)), np.arctan2(y, np.hypot(x, z)))


def level(
    x: FloatArray, y: FloatArray, z: FloatArray, roll: FloatArray, pitch: FloatArray
) -> tuple[Vector3, Vector3]:
    """Undo roll then pitch: ``u = Rx(R)^T d``, ``w = Rz(P)^T u`` (Eq. 3 without heading).

    Args:
        x: Deck x component.
        y: Deck y component.
        z: Deck z component.
        roll: ``R``, rad.
        pitch: ``P``, rad.

    Returns:
        ``(u, w)``: the vector after the roll step and after the pitch step; the
        partials (Eq. 4-5) need both.
    """
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    u = Vector3(x, cr * y - sr * z, sr * y + cr * z)
    w = Vector3(cp * u.x - sp * u.y, sp * u.x + cp * u.y, u.z)
    return u, w


def unlevel(
    x: FloatArray, y: FloatArray, z: FloatArray, roll: FloatArray, pitch: FloatArray
) -> Vector3:
    """Inverse of :func:`level`: ``d = Rx(R) · Rz(P) · w``.

    Args:
        x: Levelled x component (north-ish, heading removed).
        y: Levelled y component (up).
        z: Levelled z component.
        roll: ``R``, rad.
        pitch: ``P``, rad.

    Returns:
        The deck-frame vector.
    """
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    ux, uy = cp * x + sp * y, -sp * x + cp * y
    return Vector3(ux, cr * uy + sr * z, -sr * uy + cr * z)


def levelled_to_station(w: Vector3, H: FloatArray) -> AnglePair:
    """Station angles of a levelled deck vector ``w`` (Eq. 2 after the Ry(H)^T step of Eq. 3).

    ``Ry(H)^T`` turns ``w`` about the vertical by the heading, which only adds
    ``H`` to its azimuth: ``CA = atan2(w_z, w_x) + H``, ``CE = atan2(w_y, ρ)``
    with ``ρ = hypot(w_x, w_z)`` (no checks; NaN propagates).
    """
    return AnglePair(
        wrap_two_pi(np.arctan2(w.z, w.x) + H),
        np.arctan2(w.y, np.hypot(w.x, w.z)),
    )


def _deck_to_station(
    A: FloatArray, E: FloatArray, R: FloatArray, P: FloatArray, H: FloatArray
) -> AnglePair:
    """Eq. 1-3 without input checks (NaN propagates); the hot path."""
    d = direction_vector(A, E)
    _, w = level(d.x, d.y, d.z, R, P)
    return levelled_to_station(w, H)


def _station_to_deck(
    CA: FloatArray, CE: FloatArray, R: FloatArray, P: FloatArray, H: FloatArray
) -> AnglePair:
    """Inverse of Eq. 1-3 without input checks."""
    w = direction_vector(CA - H, CE)  # Ry(H) takes the heading off the azimuth
    d = unlevel(w.x, w.y, w.z, R, P)
    return vector_angles(d.x, d.y, d.z)


def deck_to_station(
    A: ArrayLike, E: ArrayLike, R: ArrayLike, P: ArrayLike, H: ArrayLike
) -> AnglePair:
    """Station angles (CA, CE) of a deck direction (A, E) at attitude (R, P, H), Eq. 1-3.

    Args:
        A: Deck azimuth from the bow line, clockwise, rad, in [-2π, 2π].
        E: Deck elevation, rad, in [-π/2, π/2].
        R: Roll, starboard down positive, rad, in [-π/2, π/2].
        P: Pitch, bow up positive, rad, in [-π/2, π/2].
        H: Heading, clockwise from true north, rad, in [-2π, 2π].

    Returns:
        ``(CA, CE)``: azimuth from true north in [0, 2π) and elevation above the
        local horizon, rad; arrays of the broadcast shape.

    Raises:
        InputError: an argument is missing, not finite, out of range, or the
            shapes do not broadcast.
    """
    a, e, r, p, h = broadcast(
        A=azimuth_array("A", A),
        E=elevation_array("E", E),
        R=roll_array("R", R),
        P=elevation_array("P", P),
        H=azimuth_array("H", H),
    )
    return _deck_to_station(a, e, r, p, h)


def station_to_deck(
    CA: ArrayLike, CE: ArrayLike, R: ArrayLike, P: ArrayLike, H: ArrayLike
) -> AnglePair:
    """Deck angles (A, E) of a station direction (CA, CE) at attitude (R, P, H).

    The inverse of :func:`deck_to_station`: ``d = Rx(R) · Rz(P) · Ry(H) · s``.

    Args:
        CA: Azimuth from true north, rad, in [-2π, 2π].
        CE: Elevation above the local horizon, rad, in [-π/2, π/2].
        R: Roll, rad.
        P: Pitch, rad.
        H: Heading, rad.

    Returns:
        ``(A, E)``: deck azimuth in [0, 2π) and deck elevation, rad.

    Raises:
        InputError: as for :func:`deck_to_station`.
    """
    ca, ce, r, p, h = broadcast(
        CA=azimuth_array("CA", CA),
        CE=elevation_array("CE", CE),
        R=roll_array("R", R),
        P=elevation_array("P", P),
        H=azimuth_array("H", H),
    )
    return _station_to_deck(ca, ce, r, p, h)


def attitude_matrix(R: ArrayLike, P: ArrayLike, H: ArrayLike) -> FloatArray:
    """The matrix M of Eq. 3 (deck vector → station vector), one per attitude.

    Used for vectors that are not directions, e.g. the GPS lever arms (Eq. 10).

    Args:
        R: Roll, rad.
        P: Pitch, rad.
        H: Heading, rad.

    Returns:
        Array of shape ``broadcast_shape + (3, 3)``; ``M @ v_deck = v_station``.

    Raises:
        InputError: an argument is missing, not finite, out of range, or the
            shapes do not broadcast.
    """
    r, p, h = broadcast(R=roll_array("R", R), P=elevation_array("P", P), H=azimuth_array("H", H))
    return _matrix(_t(_ry(h)), _t(_rz(p)), _t(_rx(r)))


def _rx(a: FloatArray, derivative: bool = False) -> FloatArray:
    """Rx of Eq. 3 (or its derivative), shape ``a.shape + (3, 3)``."""
    c, s = np.cos(a), np.sin(a)
    o, i = np.zeros_like(a), np.ones_like(a)
    if derivative:
        c, s, i = -s, c, o
    return np.stack([i, o, o, o, c, s, o, -s, c], axis=-1).reshape(*a.shape, 3, 3)


def _rz(a: FloatArray, derivative: bool = False) -> FloatArray:
    """Rz of Eq. 3 (or its derivative)."""
    c, s = np.cos(a), np.sin(a)
    o, i = np.zeros_like(a), np.ones_like(a)
    if derivative:
        c, s, i = -s, c, o
    return np.stack([c, s, o, -s, c, o, o, o, i], axis=-1).reshape(*a.shape, 3, 3)


def _ry(a: FloatArray, derivative: bool = False) -> FloatArray:
    """Ry of Eq. 3 (or its derivative)."""
    c, s = np.cos(a), np.sin(a)
    o, i = np.zeros_like(a), np.ones_like(a)
    if derivative:
        c, s, i = -s, c, o
    return np.stack([c, o, s, o, i, o, -s, o, c], axis=-1).reshape(*a.shape, 3, 3)


def _t(m: FloatArray) -> FloatArray:
    return np.swapaxes(m, -1, -2)


def _matrix(ry: FloatArray, rz: FloatArray, rx: FloatArray) -> FloatArray:
    """M of Eq. 3 from its three rotations (transposed), or a derivative of M with one
    of them replaced by its derivative: ``(ry @ rz) @ rx``, left to right."""
    return ry @ rz @ rx


def _attitude_matrices(
    R: FloatArray, P: FloatArray, H: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """M of Eq. 3 and its derivatives dM/dR, dM/dP, dM/dH (no input checks)."""
    rx, rz, ry = _t(_rx(R)), _t(_rz(P)), _t(_ry(H))
    drx, drz, dry = _t(_rx(R, True)), _t(_rz(P, True)), _t(_ry(H, True))
    return _matrix(ry, rz, rx), _matrix(ry, rz, drx), _matrix(ry, drz, rx), _matrix(dry, rz, rx)


def attitude_matrix_derivatives(
    R: ArrayLike, P: ArrayLike, H: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Derivatives of M (Eq. 3) with respect to R, P and H.

    Args:
        R: Roll, rad.
        P: Pitch, rad.
        H: Heading, rad.

    Returns:
        ``(dM/dR, dM/dP, dM/dH)``, each of shape ``broadcast_shape + (3, 3)``.

    Raises:
        InputError: as for :func:`attitude_matrix`.
    """
    r, p, h = broadcast(R=roll_array("R", R), P=elevation_array("P", P), H=azimuth_array("H", H))
    _, dr, dp, dh = _attitude_matrices(r, p, h)
    return dr, dp, dh


def deck_vector_to_station(
    v_deck: ArrayLike, R: ArrayLike, P: ArrayLike, H: ArrayLike
) -> FloatArray:
    """Rotate deck-frame vectors into the station frame: ``M · v`` (Eq. 10).

    Args:
        v_deck: Vectors, shape ``(..., 3)`` (x bow, y up, z starboard), any unit.
        R: Roll, rad.
        P: Pitch, rad.
        H: Heading, rad.

    Returns:
        Station-frame vectors (x north, y up, z east), shape ``(..., 3)``.

    Raises:
        InputError: bad attitude, or ``v_deck`` not finite or not of trailing size 3.
    """
    v = finite_array("v_deck", v_deck, unit="m")
    if v.ndim == 0 or v.shape[-1] != 3:
        raise InputError(f"v_deck: expected shape (..., 3), got {v.shape}")
    m = attitude_matrix(R, P, H)
    out: FloatArray = np.einsum("...ij,...j->...i", m, v)
    return out
