"""Compensation of station angles for attitude errors (Eq. 6 and 16).

The single code path of the compensation node and the bag tool: vectorised,
arrays in, arrays out, one status per sample (CONTRACT ``CompensatedAngles``).

* linearized (Eq. 6, 16): ``REA = CA - ErrA``, ``REE = CE - ErrE`` with the
  partials at the measured attitude;
* exact: ``(REA, REE) = deck_to_station(A, E, R - ErrR, P - ErrP, H - ErrH)``.

The two agree to well under 0.1″ for errors within the paper's bounds
(24″, 24″, 72″) below 70° of elevation (METHOD.md §7d); the exact form has
no elevation limit but the station zenith, where the azimuth is undefined.

Status per sample: ``COMPENSATED`` (0), ``UNCOMPENSATED`` (1, no calibration:
raw station angles passed through, correction 0), ``INVALID`` (2, A, E, R, P
or H not finite at that sample: every angle NaN). Finite but impossible values
(an elevation beyond ±90°, degrees passed as radians) are caller errors and
raise InputError.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from theodolite_comp.method.angles import angle_difference, wrap_two_pi
from theodolite_comp.method.frames import _deck_to_station
from theodolite_comp.method.partials import _angle_errors, _station_angles_and_partials
from theodolite_comp.method.validation import (
    AZIMUTH_LIMIT,
    HALF_PI,
    BoolArray,
    FloatArray,
    as_float_array,
    broadcast,
    choice,
    finite_scalar,
    require_range,
)

COMPENSATED: int = 0
UNCOMPENSATED: int = 1
INVALID: int = 2

#: Compensation methods.
METHODS: tuple[str, ...] = ("linearized", "exact")


class Calibration(Protocol):
    """What compensation needs of a calibration (e.g. AttitudeErrorModel)."""

    @property
    def err_roll(self) -> float:
        """ErrR, rad."""
        ...

    @property
    def err_pitch(self) -> float:
        """ErrP, rad."""
        ...

    @property
    def err_heading(self) -> float:
        """ErrH, rad."""
        ...

    @property
    def calibration_id(self) -> str:
        """Id of the calibration in force."""
        ...


@dataclass(frozen=True)
class CompensationResult:
    """Compensated angles, one entry per input sample (CONTRACT CompensatedAngles).

    Attributes:
        azimuth: REA, rad, [0, 2π) (NaN where INVALID).
        elevation: REE, rad.
        raw_azimuth: CA with the measured attitude, rad.
        raw_elevation: CE, rad.
        correction_azimuth: ErrA = raw_azimuth - azimuth, wrapped to (-π, π], rad.
        correction_elevation: ErrE = raw_elevation - elevation, rad.
        status: uint8, COMPENSATED / UNCOMPENSATED / INVALID per sample.
        calibration_id: Id of the calibration used ("" when none).
        method: "linearized" or "exact".
    """

    azimuth: FloatArray
    elevation: FloatArray
    raw_azimuth: FloatArray
    raw_elevation: FloatArray
    correction_azimuth: FloatArray
    correction_elevation: FloatArray
    status: NDArray[np.uint8]
    calibration_id: str
    method: str


def compensate(
    A: ArrayLike,
    E: ArrayLike,
    R: ArrayLike,
    P: ArrayLike,
    H: ArrayLike,
    *,
    calibration: Calibration | None,
    method: str = "linearized",
) -> CompensationResult:
    """Compensate theodolite measurements for the attitude errors of a calibration.

    Args:
        A: Deck azimuth, rad.
        E: Deck elevation, rad.
        R: Measured roll at the measurement epochs, rad (NaN: no attitude).
        P: Measured pitch, rad.
        H: Measured heading, rad.
        calibration: The calibration in force (ErrR, ErrP, ErrH, id); None =
            pass the raw station angles through as UNCOMPENSATED.
        method: "linearized" (Eq. 6, 16; default) or "exact".

    Returns:
        Per sample: REA, REE, raw CA, CE, the correction and the status.

    Raises:
        InputError: unknown method, mismatched shapes, a finite value out of its
            range, or a calibration with non-finite errors.
    """
    choice("method", method, METHODS)
    a, e, r, p, h = broadcast(
        A=as_float_array("A", A),
        E=as_float_array("E", E),
        R=as_float_array("R", R),
        P=as_float_array("P", P),
        H=as_float_array("H", H),
    )
    for name, arr, lim in (
        ("A", a, AZIMUTH_LIMIT),
        ("E", e, HALF_PI),
        ("R", r, math.pi),
        ("P", p, HALF_PI),
        ("H", h, AZIMUTH_LIMIT),
    ):
        # Only finite values are range-checked; non-finite samples become INVALID.
        require_range(name, arr, -lim, lim, finite_only=True)

    valid = np.isfinite(a) & np.isfinite(e) & np.isfinite(r) & np.isfinite(p) & np.isfinite(h)
    with np.errstate(invalid="ignore"):  # non-finite samples are expected: they become INVALID
        return _compensate(a, e, r, p, h, valid, calibration, method)


def _compensate(
    a: FloatArray,
    e: FloatArray,
    r: FloatArray,
    p: FloatArray,
    h: FloatArray,
    valid: BoolArray,
    calibration: Calibration | None,
    method: str,
) -> CompensationResult:
    """The body of :func:`compensate` after the checks."""
    status = np.where(valid, UNCOMPENSATED, INVALID).astype(np.uint8)
    if calibration is None:
        ca, ce = _invalidate(valid, *_deck_to_station(a, e, r, p, h))
        zero = np.where(valid, 0.0, np.nan)
        return CompensationResult(
            azimuth=ca,
            elevation=ce,
            raw_azimuth=ca.copy(),
            raw_elevation=ce.copy(),
            correction_azimuth=zero,
            correction_elevation=zero.copy(),
            status=status,
            calibration_id="",
            method=method,
        )

    er = finite_scalar("calibration.err_roll", calibration.err_roll)
    ep = finite_scalar("calibration.err_pitch", calibration.err_pitch)
    eh = finite_scalar("calibration.err_heading", calibration.err_heading)
    if method == "linearized":
        (ca, ce), partials = _station_angles_and_partials(a, e, r, p, h)
        err_a, err_e = _angle_errors(partials, er, ep, eh)
        rea, ree = wrap_two_pi(ca - err_a), ce - err_e
        corr_a, corr_e = err_a, err_e
    else:
        ca, ce = _deck_to_station(a, e, r, p, h)
        rea, ree = _deck_to_station(a, e, r - er, p - ep, h - eh)
        corr_a, corr_e = angle_difference(ca, rea), ce - ree
    status[valid] = COMPENSATED
    out = _invalidate(valid, rea, ree, ca, ce, corr_a, corr_e)
    return CompensationResult(
        azimuth=out[0],
        elevation=out[1],
        raw_azimuth=out[2],
        raw_elevation=out[3],
        correction_azimuth=out[4],
        correction_elevation=out[5],
        status=status,
        calibration_id=str(calibration.calibration_id),
        method=method,
    )


def _invalidate(valid: BoolArray, *arrays: FloatArray) -> tuple[FloatArray, ...]:
    """NaN at every invalid sample (e.g. CE stays finite with an infinite heading)."""
    out = tuple(np.asarray(a, dtype=np.float64) for a in arrays)
    if not valid.all():
        for a in out:
            a[~valid] = np.nan
    return out
