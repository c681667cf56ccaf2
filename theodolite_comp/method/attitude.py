"""Ship attitude in ROS terms: REP-103 quaternions, heading wrap, interpolation.

An INS publishing ``sensor_msgs/Imu`` gives the orientation of the body (FLU:
x forward, y left, z up) in the world (ENU). The ship angles of METHOD.md §1
map onto it as intrinsic Z-Y-X Euler angles (METHOD.md §2)::

    yaw = π/2 - H,   pitch = -P,   roll = R

A deck vector ``(x, y, z)`` (bow, up, starboard) is ``(x, -z, y)`` in FLU; an
ENU vector ``(e, n, u)`` has ``CA = atan2(e, n)``, ``CE = asin(u)``. Quaternions
are ``(x, y, z, w)``, the field order of ``geometry_msgs/Quaternion``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import polynomial as npoly
from numpy.typing import ArrayLike

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import wrap_pi, wrap_two_pi
from theodolite_comp.method.frames import AnglePair, Vector3, direction_vector, vector_angles
from theodolite_comp.method.validation import (
    BoolArray,
    FloatArray,
    as_float_array,
    azimuth_array,
    broadcast,
    elevation_array,
    finite_array,
    positive_scalar,
    require_finite,
    roll_array,
    same_length_1d,
)

#: Quaternions whose norm is further than this from 1 are rejected rather than normalised.
QUATERNION_NORM_TOLERANCE: float = 1e-3


@dataclass(frozen=True, init=False)
class Attitude:
    """Ship attitude samples, rad (METHOD.md §1).

    Construct from numbers or arrays (converted to float64 arrays, not
    otherwise checked: functions that take an Attitude check what they use).

    Attributes:
        roll: ``R``, starboard down positive.
        pitch: ``P``, bow up positive.
        heading: ``H``, clockwise from true north.
    """

    roll: FloatArray
    pitch: FloatArray
    heading: FloatArray

    def __init__(self, roll: ArrayLike, pitch: ArrayLike, heading: ArrayLike) -> None:
        """Store the angles as float64 arrays.

        Raises:
            InputError: an angle is missing or not numeric.
        """
        object.__setattr__(self, "roll", as_float_array("roll", roll))
        object.__setattr__(self, "pitch", as_float_array("pitch", pitch))
        object.__setattr__(self, "heading", as_float_array("heading", heading))


@dataclass(frozen=True, init=False)
class InterpolatedAttitude(Attitude):
    """Attitude interpolated to other epochs.

    Attributes:
        valid: True where the epoch lies within the attitude record and no gap
            longer than ``max_gap`` surrounds it; roll, pitch and heading are NaN
            elsewhere (compensation reports those samples as INVALID).
    """

    valid: BoolArray

    def __init__(
        self, roll: ArrayLike, pitch: ArrayLike, heading: ArrayLike, valid: BoolArray
    ) -> None:
        """Store the angles and the validity mask."""
        super().__init__(roll, pitch, heading)
        object.__setattr__(self, "valid", np.asarray(valid, dtype=np.bool_))


def attitude_to_quaternion(R: ArrayLike, P: ArrayLike, H: ArrayLike) -> FloatArray:
    """REP-103 orientation (FLU body in ENU world) of a ship attitude.

    Args:
        R: Roll, rad, in [-π, π].
        P: Pitch, rad, in [-π/2, π/2].
        H: Heading, rad, in [-2π, 2π].

    Returns:
        Unit quaternions ``(x, y, z, w)`` with ``w >= 0``, shape ``broadcast_shape + (4,)``.

    Raises:
        InputError: an angle is missing, not finite or out of range.
    """
    r, p, h = broadcast(R=roll_array("R", R), P=elevation_array("P", P), H=azimuth_array("H", H))
    # Intrinsic Z-Y-X: q = q_z(yaw) ⊗ q_y(pitch) ⊗ q_x(roll), half angles.
    cy, sy = np.cos(0.5 * (0.5 * math.pi - h)), np.sin(0.5 * (0.5 * math.pi - h))
    cp, sp = np.cos(-0.5 * p), np.sin(-0.5 * p)
    cr, sr = np.cos(0.5 * r), np.sin(0.5 * r)
    q = np.stack(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ],
        axis=-1,
    )
    return np.where(q[..., 3:4] < 0.0, -q, q)  # q and -q are one rotation; pick w >= 0


def _unit_quaternion(q: ArrayLike) -> FloatArray:
    arr = require_finite("q", as_float_array("q", q))
    if arr.ndim == 0 or arr.shape[-1] != 4:
        raise InputError(f"q: expected quaternions (x, y, z, w) of shape (..., 4), got {arr.shape}")
    norm = np.linalg.norm(arr, axis=-1, keepdims=True)
    if np.any(np.abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE):
        worst = float(np.max(np.abs(norm - 1.0)))
        raise InputError(
            f"q: expected unit quaternions (norm within {QUATERNION_NORM_TOLERANCE} of 1), "
            f"worst norm deviation {worst:.3g}"
        )
    unit: FloatArray = arr / norm
    return unit


def quaternion_to_attitude(q: ArrayLike) -> Attitude:
    """Ship attitude of a REP-103 orientation (the inverse of :func:`attitude_to_quaternion`).

    Args:
        q: Quaternions ``(x, y, z, w)``, shape ``(..., 4)``, norm within 1e-3 of 1
            (normalised here).

    Returns:
        Roll and pitch in [-π/2, π/2], heading wrapped to [0, 2π).

    Raises:
        InputError: not of shape (..., 4), not finite, or far from unit norm.
    """
    u = _unit_quaternion(q)
    x, y, z, w = u[..., 0], u[..., 1], u[..., 2], u[..., 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return Attitude(roll=roll, pitch=-pitch, heading=wrap_two_pi(0.5 * math.pi - yaw))


def deck_to_flu(v: Vector3) -> Vector3:
    """Deck (bow, up, starboard) components to FLU (forward, left, up)."""
    return Vector3(v.x, -v.z, v.y)


def enu_to_station(e: FloatArray, n: FloatArray, u: FloatArray) -> Vector3:
    """ENU components to station (north, up, east)."""
    return Vector3(n, u, e)


def rotate(q: FloatArray, v: Vector3) -> Vector3:
    """Rotate vectors by unit quaternions ``(x, y, z, w)`` (no checks).

    ``v' = v + 2w (q⃗ × v) + 2 q⃗ × (q⃗ × v)``, vectorised.
    """
    qx, qy, qz, qw = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    tx = 2.0 * (qy * v.z - qz * v.y)
    ty = 2.0 * (qz * v.x - qx * v.z)
    tz = 2.0 * (qx * v.y - qy * v.x)
    return Vector3(
        v.x + qw * tx + (qy * tz - qz * ty),
        v.y + qw * ty + (qz * tx - qx * tz),
        v.z + qw * tz + (qx * ty - qy * tx),
    )


def station_angles_from_quaternion(A: ArrayLike, E: ArrayLike, q: ArrayLike) -> AnglePair:
    """Station angles (CA, CE) of a deck direction, attitude given as an Imu orientation.

    The ROS route to the same numbers as :func:`theodolite_comp.method.frames.deck_to_station`.

    Args:
        A: Deck azimuth, rad.
        E: Deck elevation, rad.
        q: REP-103 orientations ``(x, y, z, w)``, shape ``(..., 4)``.

    Returns:
        ``(CA, CE)``, rad.

    Raises:
        InputError: bad angles or quaternions, or shapes that do not broadcast.
    """
    unit = _unit_quaternion(q)
    a, e = broadcast(A=azimuth_array("A", A), E=elevation_array("E", E))
    try:
        shape = np.broadcast_shapes(a.shape, unit.shape[:-1])
    except ValueError as exc:
        raise InputError(
            f"mismatched array shapes: A {a.shape}, q {unit.shape}; "
            "expected q of shape A.shape + (4,)"
        ) from exc
    unit = np.broadcast_to(unit, (*shape, 4))
    flu = deck_to_flu(direction_vector(a, e))
    enu = rotate(unit, flu)
    s = enu_to_station(enu.x, enu.y, enu.z)
    return vector_angles(s.x, s.y, s.z)


def unwrap_heading(H: ArrayLike) -> FloatArray:
    """Remove the 2π jumps of a heading time series (for interpolation and filtering).

    Args:
        H: Headings in time order, rad.

    Returns:
        A continuous heading series (may leave [0, 2π)); wrap back with
        :func:`theodolite_comp.method.angles.wrap_two_pi`.

    Raises:
        InputError: not finite.
    """
    return np.unwrap(finite_array("H", H))


def within_gap(t_samples: FloatArray, t: FloatArray, max_gap: float) -> BoolArray:
    """Where epochs ``t`` are not inside a gap of the sorted ``t_samples`` longer than ``max_gap``.

    An epoch exactly on a sample is that sample (no interval around it is
    used), so it is never inside a gap: the first sample after a gap counts
    like the last one before it. Epochs outside the samples are not judged here.
    """
    right = np.searchsorted(t_samples, t, side="left")
    inside = np.clip(right, 1, t_samples.size - 1)
    on_sample = t_samples[np.clip(right, 0, t_samples.size - 1)] == t
    ok: BoolArray = on_sample | ((t_samples[inside] - t_samples[inside - 1]) <= max_gap)
    return ok


def _checked_series(
    t: ArrayLike, t_attitude: ArrayLike, R: ArrayLike, P: ArrayLike, H: ArrayLike, *, least: int
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Epochs and an attitude series checked (finite, in range, at least ``least`` samples,
    strictly increasing).

    Raises:
        InputError: naming what is wrong, and where.
    """
    tt = finite_array("t", t, unit="s")
    ta, r, p, h = same_length_1d(
        least,
        t_attitude=finite_array("t_attitude", t_attitude, unit="s"),
        R=roll_array("R", R),
        P=elevation_array("P", P),
        H=azimuth_array("H", H),
    )
    steps = np.diff(ta)
    if np.any(steps <= 0.0):
        i = int(np.flatnonzero(steps <= 0.0)[0])
        raise InputError(
            f"t_attitude: expected strictly increasing epochs, got {ta[i]!r} then {ta[i + 1]!r} "
            f"at index {i}"
        )
    return tt, ta, r, p, h


def interpolate_attitude(
    t: ArrayLike,
    t_attitude: ArrayLike,
    R: ArrayLike,
    P: ArrayLike,
    H: ArrayLike,
    *,
    max_gap: float | None = None,
    unwrapped: tuple[ArrayLike, ArrayLike] | None = None,
) -> InterpolatedAttitude:
    """Attitude at other epochs (theodolite epochs), linear, heading across 0/2π.

    At 6°/s of roll rate 1 ms of timing is 22″ (METHOD.md §9): interpolate to
    each measurement epoch, never take the latest message.

    Args:
        t: Epochs to interpolate to, s (any clock shared with ``t_attitude``).
        t_attitude: Attitude epochs, s, strictly increasing, at least 2.
        R: Roll at ``t_attitude``, rad.
        P: Pitch at ``t_attitude``, rad.
        H: Heading at ``t_attitude``, rad (any wrap; unwrapped here).
        max_gap: Longest attitude gap, s, to interpolate across; None = no limit.
        unwrapped: R and H unwrapped over the whole record these samples are a
            slice of (:class:`UnwrappedSlice`); None: unwrapped here.

    Returns:
        Interpolated attitude with a ``valid`` mask; epochs outside the attitude
        record or inside a longer gap are NaN and not valid (documented, per
        sample, so a stream keeps going).

    Raises:
        InputError: bad or non-increasing epochs, mismatched lengths, bad angles.
    """
    tt, ta, r, p, h = _checked_series(t, t_attitude, R, P, H, least=2)
    valid = (tt >= ta[0]) & (tt <= ta[-1])
    if max_gap is not None:
        valid &= within_gap(ta, tt, positive_scalar("max_gap", max_gap))
    nan = np.full(tt.shape, np.nan)
    # Roll unwrapped too: an INS mounted on its side reports rolls near ±π.
    ru, hu = _unwrapped(r, h, unwrapped)
    heading = wrap_two_pi(np.interp(tt, ta, hu))
    return InterpolatedAttitude(
        roll=np.where(valid, wrap_pi(np.interp(tt, ta, ru)), nan),
        pitch=np.where(valid, np.interp(tt, ta, p), nan),
        heading=np.where(valid, heading, nan),
        valid=valid,
    )


def _unwrapped(
    r: FloatArray, h: FloatArray, given: tuple[ArrayLike, ArrayLike] | None
) -> tuple[FloatArray, FloatArray]:
    """R and H unwrapped: here, or over the whole record when given (a slice of it)."""
    if given is None:
        return np.unwrap(r), np.unwrap(h)
    ru, hu = (as_float_array(name, v) for name, v in zip(("R", "H"), given, strict=True))
    if ru.shape != r.shape or hu.shape != h.shape:
        msg = f"unwrapped: expected R and H of {r.size} samples, got {ru.size} and {hu.size}"
        raise InputError(msg)
    return ru, hu


#: Window of the local polynomial fit behind the attitude rates, s: short against the
#: swing (5-12 s) so that the fit follows it, long enough to average the sample noise.
DEFAULT_DERIVATIVE_WINDOW_S: float = 0.5


@dataclass(frozen=True)
class AttitudeDerivatives:
    """Rates and accelerations of roll, pitch and heading at some epochs.

    Attributes:
        rate: (Ṙ, Ṗ, Ḣ), rad/s, each an array of the epochs' shape.
        acceleration: (R̈, P̈, Ḧ), rad/s².
    """

    rate: tuple[FloatArray, FloatArray, FloatArray]
    acceleration: tuple[FloatArray, FloatArray, FloatArray]

    @classmethod
    def of(
        cls,
        rate: tuple[ArrayLike, ArrayLike, ArrayLike],
        acceleration: tuple[ArrayLike, ArrayLike, ArrayLike] | None = None,
    ) -> AttitudeDerivatives:
        """From array-likes; without accelerations, zero ones (for terms in the rates alone)."""
        r, p, h = (np.asarray(v, dtype=np.float64) for v in rate)
        if acceleration is None:
            zero = np.zeros(np.broadcast(r, p, h).shape)
            return cls((r, p, h), (zero, zero, zero))
        ar, ap, ah = (np.asarray(v, dtype=np.float64) for v in acceleration)
        return cls((r, p, h), (ar, ap, ah))


@functools.lru_cache(maxsize=32)
def _savgol_rows(length: int, order: int, deriv: int) -> FloatArray:
    """Row j: the weights of a window's samples giving the ``deriv``-th derivative, at the
    window's j-th sample, of their least-squares polynomial of ``order`` (unit spacing)."""
    # Imported here: scipy.signal costs 0.3-1 s of start-up to every node importing this module.
    from scipy.signal import savgol_coeffs  # noqa: PLC0415

    rows = [savgol_coeffs(length, order, deriv=deriv, pos=j, use="dot") for j in range(length)]
    out = np.array(rows, dtype=np.float64)
    out.setflags(write=False)
    return out


def savgol_derivative(x: FloatArray, length: int, order: int, deriv: int, dt: float) -> FloatArray:
    """A Savitzky-Golay derivative of uniformly sampled ``x`` (scipy's ``mode="interp"``).

    The same values as ``scipy.signal.savgol_filter(x, length, order, deriv, delta=dt,
    mode="interp")`` (within rounding), from weights computed once per window shape: the
    filter's own set-up (a least-squares solve per call and per edge) cost a node about
    0.4 ms per series for a batch of a few measurements.
    """
    out, _ = _savgol_span(x, length, order, deriv, dt, (True, True))
    return out


def _savgol_span(
    x: FloatArray, length: int, order: int, deriv: int, dt: float, ends: tuple[bool, bool]
) -> tuple[FloatArray, int]:
    """`savgol_derivative` of a stretch of a longer series: the values where the stretch
    alone decides them (each end's first ``length // 2`` only where ``ends`` says it is
    the series' own), and the index in ``x`` of the first. Each value is the same dot
    product of the same samples wherever the stretch starts."""
    rows = _savgol_rows(length, order, deriv)
    half = length // 2
    first, last = ends
    head, tail = (half if first else 0), (half if last else 0)
    out = np.empty(x.size - 2 * half + head + tail)
    out[head : out.size - tail] = np.correlate(x, rows[half], mode="valid")
    if first:
        out[:half] = rows[:half] @ x[:length]  # the first window's fit at its first samples
    if last:
        out[out.size - half :] = rows[half + 1 :] @ x[-length:]
    out /= dt**deriv
    return out, half - head


@dataclass(frozen=True)
class DerivativeGrid:
    """The uniform grid a whole attitude record's rates are computed on (`attitude_derivatives`).

    Attributes:
        start: The record's first epoch, s.
        step: Its median sample step, s.
        size: Points of the grid over the record.
        window_s: Length of the local fit, s.
    """

    start: float
    end: float
    step: float
    size: int
    window_s: float = DEFAULT_DERIVATIVE_WINDOW_S

    @classmethod
    def spanning(
        cls, start: float, end: float, step: float, window_s: float = DEFAULT_DERIVATIVE_WINDOW_S
    ) -> DerivativeGrid:
        """The grid from `start` to `end` (the record's first and last epochs, s) at `step`."""
        # The tolerance keeps the last sample on the grid when rounding puts the span a hair
        # short.
        size = int(np.floor((end - start) / step + 1e-6)) + 1
        return cls(start, end, step, size, positive_scalar("window_s", window_s))

    @classmethod
    def of(
        cls, t_attitude: FloatArray, window_s: float = DEFAULT_DERIVATIVE_WINDOW_S
    ) -> DerivativeGrid:
        """The grid of a whole record (epochs strictly increasing, s)."""
        return cls.of_steps(
            float(t_attitude[0]), float(t_attitude[-1]), np.diff(t_attitude), window_s
        )

    @classmethod
    def of_steps(
        cls,
        start: float,
        end: float,
        steps: FloatArray,
        window_s: float = DEFAULT_DERIVATIVE_WINDOW_S,
    ) -> DerivativeGrid:
        """:meth:`of` a record from its first and last epochs and its steps (``np.diff`` of
        its epochs; a temporary the caller gives up: reordered in place)."""
        step = float(np.median(steps, overwrite_input=True))
        return cls.spanning(start, end, step, window_s)

    @property
    def length(self) -> int:
        """The Savitzky-Golay window, points: odd, at least 5 (fewer on a shorter grid)."""
        # Half a window in samples, rounded half up: at 50 Hz a 0.5 s window is 12.5 samples,
        # and a step read as 0.0199999999999996 s or 0.02 s must give the same window
        # (round() would give 13 for one and 12 for the other: live slices and a whole record
        # would differ).
        half = math.floor(0.5 * self.window_s / self.step + 0.5 + 1e-9)
        return min(max(5, 2 * half + 1), self.size - 1 + self.size % 2)

    def points(self, k0: int, k1: int) -> FloatArray:
        """The grid's epochs of indices k0 to k1 - 1, s."""
        out: FloatArray = self.start + self.step * np.arange(k0, k1, dtype=np.float64)
        return out

    def within(self, ta: FloatArray) -> tuple[int, int]:
        """Indices [k0, k1) of the grid's points within a slice's span (to the grid's end
        where the slice reaches the record's: its last point may pass it by a hair)."""
        k0, k1 = 0, self.size
        if ta[0] > self.start:
            k0 = max(0, int(np.ceil((ta[0] - self.start) / self.step)) - 1)
            while self.start + self.step * k0 < ta[0]:
                k0 += 1
        if ta[-1] < self.end:
            k1 = min(self.size, int(np.floor((ta[-1] - self.start) / self.step)) + 2)
            while k1 > k0 and self.start + self.step * (k1 - 1) > ta[-1]:
                k1 -= 1
        return k0, k1


@dataclass(frozen=True)
class _GriddedAttitude:
    """The epochs and the attitude on the derivative fits' uniform grid."""

    epochs: FloatArray
    samples: FloatArray  # the attitude's epochs
    dt: float  # the grid's step: the attitude's median one
    grid: FloatArray
    length: int  # samples of the fits' window
    series: tuple[FloatArray, FloatArray, FloatArray]  # R, P, unwrapped H on the grid


def _gridded(
    t: ArrayLike, t_attitude: ArrayLike, R: ArrayLike, P: ArrayLike, H: ArrayLike, window_s: float
) -> _GriddedAttitude:
    """Checked epochs and attitude, resampled (linearly) onto the grid the fits take (that of
    :meth:`DerivativeGrid.of`, as the centred fit's)."""
    tt, ta, r, p, h = _checked_series(t, t_attitude, R, P, H, least=3)
    g = DerivativeGrid.of(ta, window_s)
    grid = g.points(0, g.size)
    # A roll within ±π never jumps by 2π: no unwrap.
    on_grid = tuple(np.interp(grid, ta, x) for x in (r, p, np.unwrap(h)))
    return _GriddedAttitude(tt, ta, g.step, grid, g.length, (on_grid[0], on_grid[1], on_grid[2]))


def attitude_derivatives(
    t: ArrayLike,
    t_attitude: ArrayLike,
    R: ArrayLike,
    P: ArrayLike,
    H: ArrayLike,
    *,
    window_s: float = DEFAULT_DERIVATIVE_WINDOW_S,
    grid: DerivativeGrid | None = None,
    heading_unwrapped: ArrayLike | None = None,
) -> AttitudeDerivatives:
    """First and second time derivatives of the attitude, at other epochs (centred fit).

    The attitude is resampled onto a uniform grid at its median sample step,
    differentiated by a Savitzky-Golay filter (scipy; a local cubic fit of
    ``window_s``, symmetric, so it adds no lag) and interpolated to ``t``.
    The heading is unwrapped first. Epochs outside the record get the nearest
    end's value (they are not valid epochs for the attitude anyway). The fit
    takes half a window of attitude after each epoch: a live answer waits for it
    (:func:`causal_attitude_derivatives` does not).

    Args:
        t: Epochs to evaluate at, s.
        t_attitude: Attitude epochs, s, strictly increasing, at least 3.
        R: Roll at ``t_attitude``, rad.
        P: Pitch, rad.
        H: Heading, rad (any wrap).
        window_s: Length of the local fit, s.
        grid: The grid of the whole record when these samples are a slice of it
            (with ``heading_unwrapped``, H unwrapped over that record): the
            values are the whole record's at epochs more than half a window
            (plus a step) inside the slice, or at its ends where they are the
            record's. None: the record is these samples.

    Returns:
        The rates and accelerations at ``t``.

    Raises:
        InputError: bad or non-increasing epochs, mismatched lengths, bad angles.
    """
    tt, ta, r, p, h = _checked_series(t, t_attitude, R, P, H, least=3)
    g = grid if grid is not None else DerivativeGrid.of(ta, window_s)
    _, hu = _unwrapped(r, h, None if heading_unwrapped is None else (r, heading_unwrapped))
    k0, k1 = g.within(ta) if grid is not None else (0, g.size)
    points = g.points(k0, k1)
    dt, length = g.step, g.length
    ends = (k0 == 0, k1 == g.size)
    rates: list[FloatArray] = []
    accels: list[FloatArray] = []
    for series in (r, p, hu):  # a roll within ±π never jumps by 2π: no unwrap
        on_grid = np.interp(points, ta, series)
        if g.size < 5:
            slope = np.gradient(on_grid, dt) if points.size > 1 else np.zeros(1)
            rates.append(np.interp(tt, points, slope))
            accels.append(np.zeros_like(tt))
            continue
        order = min(3, length - 1)
        first, at = _savgol_span(on_grid, length, order, 1, dt, ends)
        second, _ = _savgol_span(on_grid, length, order, 2, dt, ends)
        where = points[at : at + first.size]
        rates.append(np.interp(tt, where, first))
        accels.append(np.interp(tt, where, second))
    return AttitudeDerivatives(
        rate=(rates[0], rates[1], rates[2]), acceleration=(accels[0], accels[1], accels[2])
    )


#: Polynomial order of the causal fit: a cubic, as the centred one's (see
#: :func:`causal_attitude_derivatives` for the choice).
CAUSAL_DERIVATIVE_ORDER: int = 3


@functools.lru_cache(maxsize=32)
def _end_fit_rows(length: int, order: int, deriv: int) -> FloatArray:
    """Row m: the weights of a window's samples giving the m-th coefficient of the
    ``deriv``-th derivative of their least-squares polynomial of ``order``, in the sample
    index counted from the window's last sample (unit spacing)."""
    from scipy.signal import savgol_coeffs  # noqa: PLC0415  (start-up cost: _savgol_rows)

    # savgol_coeffs at the last sample gives the j-th derivative there: j! times coefficient j.
    rows = [
        savgol_coeffs(length, order, deriv=deriv + m, pos=length - 1, use="dot") / math.factorial(m)
        for m in range(order + 1 - deriv)
    ]
    out = np.array(rows, dtype=np.float64)
    out.setflags(write=False)
    return out


def causal_attitude_derivatives(
    t: ArrayLike,
    t_attitude: ArrayLike,
    R: ArrayLike,
    P: ArrayLike,
    H: ArrayLike,
    *,
    window_s: float = DEFAULT_DERIVATIVE_WINDOW_S,
) -> AttitudeDerivatives:
    """First and second time derivatives of the attitude at other epochs, from the attitude
    up to each epoch's interpolation bracket only (a one-sided fit: no waiting live).

    The grid, its step, the window's length and the heading unwrap are those of
    :func:`attitude_derivatives`. For an epoch, the window ends at the last grid
    point not after the first attitude sample at or after the epoch (the later
    sample of its interpolation bracket): a cubic least-squares fit over the
    window's grid values, its derivatives evaluated at the epoch itself (between
    the window's last two points, or up to a step past the last where the samples
    jitter). So it takes no attitude that interpolating the epoch does not; a node
    answers once the next sample is there. Epochs in the record's first window
    take the first window's fit (as the centred filter does); epochs outside the
    record get the nearest end's value.

    Accuracy (``docs/method.md``, "Rates at the measurement"; the window and order
    chosen for it): against a sinusoidal swing's exact derivatives with the
    simulator's 1″ of white attitude noise, over periods 5-12 s, amplitudes 1-10°
    and 20-200 Hz attitude, the RMS error of the rate is 0.05-0.9 % of the RMS
    rate (at most 0.3 % from 5° up; the centred fit: 0.006-0.3 %) and of the
    acceleration 1-19 % of the RMS acceleration (at most 4 % from 5° up; centred:
    0.2-3.5 %): the attitude noise, which a fit ending at the epoch averages less
    than a centred one, the larger figures at 1° and 12 s (0.005 rad/s²). The
    0.5 s window is the centred fit's (so the attitude a node keeps around a
    batch holds it): 0.4 s raises the acceleration's error by half, 0.3 s up to
    threefold; 0.6-0.7 s gain 25-40 % on it at 20 Hz in sea state 3 but lose on
    the recorded motion at 200 Hz; a quadratic errs by 3-4 % of the rate at a
    5 s swing, a quartic triples the acceleration's error at 12 s.

    Args, returns and errors: as :func:`attitude_derivatives`.
    """
    g = _gridded(t, t_attitude, R, P, H, window_s)
    ta, dt, grid, length = g.samples, g.dt, g.grid, g.length
    te = np.clip(g.epochs, ta[0], ta[-1])
    later = ta[np.minimum(np.searchsorted(ta, te, side="left"), ta.size - 1)]
    # The last grid point not after the later sample (the tolerance: one that rounding puts
    # a hair past it is that sample).
    end = np.clip(np.floor((later - ta[0]) / dt + 1e-6).astype(np.intp), 0, grid.size - 1)
    rates: list[FloatArray] = []
    accels: list[FloatArray] = []
    if grid.size < 5:  # too short for a fit: the slope of the bracket itself
        k = np.maximum(end, 1)
        for on_grid in g.series:
            rates.append((on_grid[k] - on_grid[k - 1]) / dt)
            accels.append(np.zeros_like(te))
    else:
        order = min(CAUSAL_DERIVATIVE_ORDER, length - 1)
        k = np.maximum(end, length - 1)  # the record's first window: its own fit
        x = (te - grid[k]) / dt
        # Only the windows of the epochs' ends are fitted (a live batch's few, not its slice).
        first, last = int(k.min()) - (length - 1), int(k.max()) + 1
        at = k - (first + length - 1)
        for on_grid in g.series:
            window = on_grid[first:last]
            for deriv, out in ((1, rates), (2, accels)):
                # c[m, i]: coefficient m of the derivative of the fit ending at grid point
                # first + length - 1 + i.
                rows = _end_fit_rows(length, order, deriv)
                c = np.array([np.correlate(window, row, mode="valid") for row in rows])
                out.append(npoly.polyval(x, c[:, at], tensor=False) / dt**deriv)
    return AttitudeDerivatives(
        rate=(rates[0], rates[1], rates[2]), acceleration=(accels[0], accels[1], accels[2])
    )
