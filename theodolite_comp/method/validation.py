"""Shared input checks: every public function of the method goes through these.

Each check raises :class:`~theodolite_comp.errors.InputError` whose message names
the argument and says what was expected, so that a caller (node, command line,
test) can pass the message on unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from theodolite_comp.errors import InputError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Half a turn: elevations, roll and pitch live in [-π/2, π/2].
HALF_PI: float = 0.5 * math.pi

#: Azimuths and headings are accepted in [-2π, 2π] and wrapped; anything larger is
#: far more likely to be degrees passed by mistake than a legitimately unwrapped angle.
AZIMUTH_LIMIT: float = 2.0 * math.pi


def as_float_array(name: str, value: ArrayLike | None) -> FloatArray:
    """Convert an argument to a float64 array.

    Args:
        name: The argument's name, used in the error message.
        value: Anything numpy can turn into a real-valued array.

    Returns:
        The value as a float64 array (a view where possible).

    Raises:
        InputError: ``value`` is None, not numeric, or complex.
    """
    if value is None:
        raise InputError(f"{name}: missing (got None), expected a real number or array")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged sequences and the like
        raise InputError(f"{name}: expected a real number or array, got {value!r}") from exc
    if arr.dtype.kind not in "biuf":
        raise InputError(
            f"{name}: expected real numbers, got an array of dtype {arr.dtype} "
            f"(first value {arr.flat[0]!r})"
            if arr.size
            else f"{name}: expected real numbers, got an empty array of dtype {arr.dtype}"
        )
    return arr.astype(np.float64, copy=False)


def require_finite(name: str, arr: FloatArray) -> FloatArray:
    """Reject NaN and ±inf.

    Args:
        name: The argument's name.
        arr: The values.

    Returns:
        ``arr`` unchanged.

    Raises:
        InputError: some value is not finite; the message gives how many and the first index.
    """
    finite = np.isfinite(arr)
    if not finite.all():
        bad = np.flatnonzero(~finite.ravel())
        first = int(bad[0])
        raise InputError(
            f"{name}: expected finite values, got {bad.size} non-finite "
            f"(first at index {first}: {arr.ravel()[first]!r})"
        )
    return arr


def require_range(
    name: str,
    arr: FloatArray,
    low: float,
    high: float,
    unit: str = "rad",
    *,
    finite_only: bool = False,
) -> FloatArray:
    """Require every value within [low, high].

    Args:
        name: The argument's name.
        arr: The values. NaN compares false and passes; so does ±inf with
            ``finite_only`` (for callers that flag non-finite samples themselves).
        low: Smallest allowed value.
        high: Largest allowed value.
        unit: Unit named in the message.
        finite_only: Check finite values only.

    Returns:
        ``arr`` unchanged.

    Raises:
        InputError: a value lies outside the range; the message gives the first one.
    """
    outside = (arr < low) | (arr > high)
    if outside.any() and finite_only:
        outside &= np.isfinite(arr)
    if outside.any():
        idx = int(np.flatnonzero(outside.ravel())[0])
        value = float(arr.ravel()[idx])
        hint = " - degrees passed as radians?" if unit == "rad" and abs(value) > 2 * math.pi else ""
        raise InputError(
            f"{name}: expected values in [{low:.6g}, {high:.6g}] {unit}, got "
            f"{value!r} at index {idx} ({int(outside.sum())} out of range){hint}"
        )
    return arr


def finite_array(
    name: str,
    value: ArrayLike | None,
    low: float = -math.inf,
    high: float = math.inf,
    unit: str = "rad",
) -> FloatArray:
    """Convert, require finite, require within [low, high] in one call.

    Args:
        name: The argument's name.
        value: The argument.
        low: Smallest allowed value.
        high: Largest allowed value.
        unit: Unit named in the message.

    Returns:
        The value as a finite float64 array.

    Raises:
        InputError: missing, not numeric, not finite or out of range.
    """
    arr = require_finite(name, as_float_array(name, value))
    if math.isfinite(low) or math.isfinite(high):
        require_range(name, arr, low, high, unit)
    return arr


def azimuth_array(name: str, value: ArrayLike | None) -> FloatArray:
    """An azimuth or heading: finite, within [-2π, 2π] (wrapped by the caller)."""
    return finite_array(name, value, -AZIMUTH_LIMIT, AZIMUTH_LIMIT)


def elevation_array(name: str, value: ArrayLike | None) -> FloatArray:
    """An elevation or pitch: finite, within [-π/2, π/2]."""
    return finite_array(name, value, -HALF_PI, HALF_PI)


def roll_array(name: str, value: ArrayLike | None) -> FloatArray:
    """A roll: finite, within [-π, π].

    Ships never roll past 90°, but the roll of a Z-Y-X Euler attitude is
    defined on (-π, π], and an INS mounted rolled (e.g. on its side, as in the
    robot_localization recording in test/data) reports rolls near ±π/2 and beyond.
    The rotation formulas hold for any roll; only pitch must stay within ±π/2.
    """
    return finite_array(name, value, -math.pi, math.pi)


def broadcast(**arrays: FloatArray) -> tuple[FloatArray, ...]:
    """Broadcast arrays against each other, naming them when they do not fit.

    Args:
        **arrays: The arrays by argument name (order kept).

    Returns:
        The broadcast arrays, in the order given.

    Raises:
        InputError: the shapes are incompatible (e.g. arrays of different lengths).
    """
    try:
        out = np.broadcast_arrays(*arrays.values())
    except ValueError as exc:
        shapes = ", ".join(f"{k} {v.shape}" for k, v in arrays.items())
        raise InputError(
            f"mismatched array shapes: {shapes}; expected equal lengths (or scalars)"
        ) from exc
    return tuple(out)


def same_length_1d(min_length: int = 1, **arrays: FloatArray) -> tuple[FloatArray, ...]:
    """Broadcast to one 1-D length and require at least ``min_length`` samples.

    Scalars broadcast (e.g. one attitude for all samples of a static test).

    Args:
        min_length: Fewest samples accepted.
        **arrays: The arrays by argument name.

    Returns:
        1-D arrays of one common length, in the order given.

    Raises:
        InputError: mismatched shapes, more than one dimension, or too few samples.
    """
    out = broadcast(**arrays)
    first = out[0]
    if first.ndim == 0:
        out = tuple(np.atleast_1d(a) for a in out)
        first = out[0]
    if first.ndim != 1:
        raise InputError(
            f"{', '.join(arrays)}: expected 1-D arrays of samples, got shape {first.shape}"
        )
    if first.size < min_length:
        raise InputError(
            f"{', '.join(arrays)}: expected at least {min_length} samples, got {first.size}"
        )
    return out


def lever_arm(name: str, value: Sequence[float] | ArrayLike | None) -> FloatArray:
    """A deck-frame lever arm: three finite numbers (metres, x bow, y up, z starboard).

    Args:
        name: The argument's name (e.g. ``lever_arm_gps1``).
        value: The lever arm.

    Returns:
        A float64 array of shape (3,).

    Raises:
        InputError: missing, not three numbers, or not finite.
    """
    if value is None:
        raise InputError(
            f"{name}: lever arm missing, expected [x, y, z] in metres "
            "(deck frame: x bow, y up, z starboard; T as seen from the antenna)"
        )
    arr = as_float_array(name, value)
    if arr.shape != (3,):
        raise InputError(f"{name}: expected 3 numbers [x, y, z] in metres, got shape {arr.shape}")
    return require_finite(name, arr)


def positive_scalar(name: str, value: float, allow_zero: bool = False) -> float:
    """A finite positive (or non-negative) number.

    Args:
        name: The argument's name.
        value: The number.
        allow_zero: Accept 0.

    Returns:
        ``value`` as a float.

    Raises:
        InputError: not a finite number, or not positive.
    """
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected a number, got {value!r}") from exc
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        expected = "a finite number >= 0" if allow_zero else "a finite number > 0"
        raise InputError(f"{name}: expected {expected}, got {value!r}")
    return v


def choice(name: str, value: str, allowed: Sequence[str]) -> str:
    """One of a fixed set of strings.

    Args:
        name: The argument's name.
        value: The given string.
        allowed: The accepted strings.

    Returns:
        ``value``.

    Raises:
        InputError: ``value`` is not one of ``allowed``.
    """
    if value not in allowed:
        raise InputError(f"{name}: expected one of {', '.join(map(repr, allowed))}, got {value!r}")
    return value


def finite_scalar(name: str, value: float, low: float = -math.inf, high: float = math.inf) -> float:
    """One finite real number within [low, high].

    Args:
        name: The argument's name.
        value: The number.
        low: Smallest allowed value.
        high: Largest allowed value.

    Returns:
        ``value`` as a float.

    Raises:
        InputError: not a single real number, not finite, or out of range.
    """
    arr = as_float_array(name, value)
    if arr.ndim != 0 and arr.size != 1:
        raise InputError(f"{name}: expected a single number, got shape {arr.shape}")
    v = float(arr.reshape(()))
    if not math.isfinite(v):
        raise InputError(f"{name}: expected a finite number, got {v!r}")
    if not low <= v <= high:
        raise InputError(f"{name}: expected a value in [{low:.6g}, {high:.6g}], got {v!r}")
    return v
