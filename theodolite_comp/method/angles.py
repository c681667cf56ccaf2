"""Angle units and wrapping.

Every angle in this package is in radians (REP-103); arcseconds are for people
only (reports, error messages, test tolerances). 1″ = π / 648000 rad ≈ 4.8481e-6 rad.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: One arcsecond in radians.
ARCSEC: float = math.pi / 648000.0

#: 2π, the full circle.
TWO_PI: float = 2.0 * math.pi


def wrap_two_pi(angle: ArrayLike) -> NDArray[np.float64]:
    """Wrap angles into [0, 2π), the range of azimuths and headings.

    Args:
        angle: Angles in radians, any shape.

    Returns:
        The same angles in [0, 2π). NaN and ±inf give NaN.
    """
    with np.errstate(invalid="ignore"):  # ±inf becomes NaN, documented, not a warning
        wrapped = np.mod(np.asarray(angle, dtype=np.float64), TWO_PI)
    # np.mod of a tiny negative number rounds to exactly 2π; fold it back to 0.
    return np.where(wrapped >= TWO_PI, 0.0, wrapped)


def wrap_pi(angle: ArrayLike) -> NDArray[np.float64]:
    """Wrap angles into (-π, π], the range of angle differences (residuals).

    Args:
        angle: Angles in radians, any shape.

    Returns:
        The same angles in (-π, π]; +π stays +π and -π becomes +π. NaN and ±inf give NaN.
    """
    a = np.asarray(angle, dtype=np.float64)
    # π - ((π - a) mod 2π) maps onto (-π, π] with the closed end at +π.
    with np.errstate(invalid="ignore"):
        return math.pi - np.mod(math.pi - a, TWO_PI)


def angle_difference(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Signed difference a - b of two angles, wrapped into (-π, π].

    Args:
        a: Angles in radians.
        b: Angles in radians, broadcastable with ``a``.

    Returns:
        ``wrap_pi(a - b)``: the shortest signed rotation from ``b`` to ``a``.
    """
    return wrap_pi(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64))


def to_arcsec(angle: ArrayLike) -> NDArray[np.float64]:
    """Convert radians to arcseconds (for display only).

    Args:
        angle: Angles in radians.

    Returns:
        The angles in arcseconds.
    """
    return np.asarray(angle, dtype=np.float64) / ARCSEC


def from_arcsec(arcsec: ArrayLike) -> NDArray[np.float64]:
    """Convert arcseconds to radians.

    Args:
        arcsec: Angles in arcseconds.

    Returns:
        The angles in radians.
    """
    return np.asarray(arcsec, dtype=np.float64) * ARCSEC
