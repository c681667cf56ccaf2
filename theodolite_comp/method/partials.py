"""Partials of the station angles with respect to the attitude (Eq. 4-5) and the
error model built from them (Eq. 6).

With ``w = Rz(P)^T Rx(R)^T d`` the levelled deck direction and
``u = Rx(R)^T d`` the intermediate one (see :mod:`theodolite_comp.method.frames`),
``CA = atan2(w_z, w_x) + H`` and ``CE = atan2(w_y, ρ)`` with
``ρ = sqrt(w_x² + w_z²) = cos CE``. Differentiating::

    dw/dR = [sP·u_z, -cP·u_z, u_y]       dw/dP = [-w_y, w_x, 0]

    dAR = (w_x·u_y - w_z·sP·u_z) / ρ²     dAP = w_y·w_z / ρ²
    dER = -cP·u_z / ρ                     dEP = w_x / ρ
    dAH = 1                               dEH = 0

The heading does not enter any partial: the sectors where a partial vanishes
(METHOD.md §7a) depend on (A, E, R, P) only.

Singularity: at the station zenith (ρ → 0) the azimuth is undefined and the
azimuth partials grow like 1/ρ. ρ² is floored at ``RHO2_FLOOR`` so the result
stays finite; such samples have huge |dAR|, |dAP| and are never selected by the
segmented regression's |d..| ≤ ε tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from theodolite_comp.method.attitude_errors import AttitudeErrors
from theodolite_comp.method.frames import (
    AnglePair,
    Vector3,
    direction_vector,
    level,
    levelled_to_station,
)
from theodolite_comp.method.validation import (
    FloatArray,
    azimuth_array,
    broadcast,
    elevation_array,
    finite_scalar,
    roll_array,
)

#: Floor on ρ² = cos²(CE): keeps the azimuth partials finite within ~0.2 mrad of the zenith.
RHO2_FLOOR: float = 1e-16


@dataclass(frozen=True)
class Partials:
    """The four partials of Eq. 4-5, rad/rad, arrays of one shape.

    Attributes:
        dar: dCA/dR.
        dap: dCA/dP.
        der: dCE/dR.
        dep: dCE/dP.
    """

    dar: FloatArray
    dap: FloatArray
    der: FloatArray
    dep: FloatArray


def _from_levelled(u: Vector3, w: Vector3, P: FloatArray) -> Partials:
    """Eq. 4-5 from the levelled vectors."""
    sp, cp = np.sin(P), np.cos(P)
    rho2 = np.maximum(w.x * w.x + w.z * w.z, RHO2_FLOOR)
    rho = np.sqrt(rho2)
    return Partials(
        dar=(w.x * u.y - w.z * sp * u.z) / rho2,
        dap=w.y * w.z / rho2,
        der=-cp * u.z / rho,
        dep=w.x / rho,
    )


def _partials(A: FloatArray, E: FloatArray, R: FloatArray, P: FloatArray) -> Partials:
    """Eq. 4-5 without input checks (NaN propagates); the hot path."""
    d = direction_vector(A, E)
    u, w = level(d.x, d.y, d.z, R, P)
    return _from_levelled(u, w, P)


def _station_angles_and_partials(
    A: FloatArray, E: FloatArray, R: FloatArray, P: FloatArray, H: FloatArray
) -> tuple[AnglePair, Partials]:
    """Eq. 1-3 and Eq. 4-5 sharing one levelling (no checks): compensation's hot path."""
    d = direction_vector(A, E)
    u, w = level(d.x, d.y, d.z, R, P)
    return levelled_to_station(w, H), _from_levelled(u, w, P)


def attitude_partials(A: ArrayLike, E: ArrayLike, R: ArrayLike, P: ArrayLike) -> Partials:
    """The partials dAR, dAP, dER, dEP of (CA, CE) at deck direction (A, E), Eq. 4-5.

    The heading is not an argument: dAH = 1 and dEH = 0 whatever it is.

    Args:
        A: Deck azimuth, rad, in [-2π, 2π].
        E: Deck elevation, rad, in [-π/2, π/2].
        R: Roll, rad, in [-π, π].
        P: Pitch, rad, in [-π/2, π/2].

    Returns:
        The four partials, arrays of the broadcast shape.

    Raises:
        InputError: an argument is missing, not finite, out of range, or the
            shapes do not broadcast.
    """
    a, e, r, p = broadcast(
        A=azimuth_array("A", A),
        E=elevation_array("E", E),
        R=roll_array("R", R),
        P=elevation_array("P", P),
    )
    return _partials(a, e, r, p)


def eq6_rows(partials: Partials) -> tuple[FloatArray, FloatArray]:
    """The rows of Eq. 6 at each sample: ``[dAR, dAP, 1]`` (ErrA) and ``[dER, dEP, 0]`` (ErrE).

    ``ErrA = [dAR, dAP, 1]·(ErrR, ErrP, ErrH)`` and ``ErrE = [dER, dEP, 0]·(...)``:
    the design of every fit of Eq. 6 and the gradient every propagation of a
    parameter covariance takes.

    Returns:
        (azimuth rows, elevation rows), each of the partials' shape + (3,).
    """
    azimuth = np.stack((partials.dar, partials.dap, np.ones_like(partials.dar)), axis=-1)
    elevation = np.stack((partials.der, partials.dep, np.zeros_like(partials.der)), axis=-1)
    return azimuth, elevation


def _angle_errors(
    partials: Partials,
    err_roll: float | FloatArray,
    err_pitch: float | FloatArray,
    err_heading: float | FloatArray,
) -> AnglePair:
    """Eq. 6 from precomputed partials (no checks); the errors may differ per sample."""
    return AnglePair(
        partials.dar * err_roll + partials.dap * err_pitch + err_heading,
        partials.der * err_roll + partials.dep * err_pitch,
    )


def angle_errors(
    A: ArrayLike,
    E: ArrayLike,
    R: ArrayLike,
    P: ArrayLike,
    errors: AttitudeErrors,
) -> AnglePair:
    """Station-angle errors caused by attitude errors, Eq. 6 (first order).

    ``ErrA = dAR·ErrR + dAP·ErrP + ErrH``, ``ErrE = dER·ErrR + dEP·ErrP``,
    where an attitude error is measured minus true.

    Args:
        A: Deck azimuth, rad.
        E: Deck elevation, rad.
        R: Roll (measured), rad.
        P: Pitch (measured), rad.
        errors: ErrR, ErrP, ErrH, rad.

    Returns:
        ``(ErrA, ErrE)``, rad: what the measured attitude adds to (CA, CE).

    Raises:
        InputError: bad angles (see :func:`attitude_partials`) or non-finite errors.
    """
    return _angle_errors(
        attitude_partials(A, E, R, P),
        finite_scalar("errors.roll", errors.roll),
        finite_scalar("errors.pitch", errors.pitch),
        finite_scalar("errors.heading", errors.heading),
    )


def angle_error_stddev(
    partials: Partials,
    err_roll_stddev: ArrayLike,
    err_pitch_stddev: ArrayLike,
    err_heading_stddev: ArrayLike,
) -> AnglePair:
    """Standard deviations of (CA, CE) from independent attitude errors, Eq. 6 in variance form.

    ``σA² = (dAR·σR)² + (dAP·σP)² + σH²``, ``σE² = (dER·σR)² + (dEP·σP)²``: the
    first-order propagation of Eq. 6 when ErrR, ErrP, ErrH are independent with
    standard deviations σR, σP, σH (arrays broadcast against the partials).

    Returns:
        ``(σA, σE)``, rad.
    """
    sr, sp, sh = (
        np.asarray(s, dtype=np.float64)
        for s in (err_roll_stddev, err_pitch_stddev, err_heading_stddev)
    )
    return AnglePair(
        np.sqrt((partials.dar * sr) ** 2 + (partials.dap * sp) ** 2 + sh**2),
        np.sqrt((partials.der * sr) ** 2 + (partials.dep * sp) ** 2),
    )
