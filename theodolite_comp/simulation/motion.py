"""True motion of the ship (or swing table): attitude and position of T at any epochs.

Roll, pitch, yaw and heave are sums of sinusoids (:mod:`.sea_states`) with
phases drawn from the scenario's generator; they are evaluated analytically at
any epoch, so the theodolite sees the attitude at its own epochs, not an
interpolation. The nominal heading is piecewise linear (straight legs joined
by turns at a constant rate); the ship's track (east, north) is its integral
at the given speed, tabulated on a fine grid and interpolated.

Kinds:

* ``swing_table``: fixed position and heading, roll and pitch only.
* ``pre_mission``: ship moored in port: sea-state motion with yaw and heave,
  and a slow heading wander (swinging at the mooring), no translation.
* ``mission``: ship underway at ``speed_mps`` on legs of ``leg_duration_s``
  joined by turns of ``turn_deg`` (alternating sides) at ``turn_rate_deg_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pymap3d

from theodolite_comp.method.angles import wrap_two_pi
from theodolite_comp.method.attitude import Attitude
from theodolite_comp.method.geodesy import Geodetic
from theodolite_comp.method.validation import FloatArray
from theodolite_comp.simulation.sea_states import Component, MotionSpec
from theodolite_comp.simulation.start_pose import StartPose

#: Scenario kinds.
KINDS: tuple[str, ...] = ("swing_table", "pre_mission", "mission")

#: Step of the tabulated track, s (interpolation error ~v·ω·dt²/8, far below a millimetre).
TRACK_STEP_S: float = 0.1

#: Heading wander of a moored ship: amplitude (rad) and period (s). Assumed.
MOORING_WANDER: tuple[float, float] = (math.radians(0.5), 600.0)


@dataclass(frozen=True)
class Sinusoids:
    """A sum of sinusoids ``Σ a_i·sin(ω_i·t + φ_i)`` with fixed phases.

    Attributes:
        amplitude: a_i (rad or m).
        omega: ω_i, rad/s.
        phase: φ_i, rad.
    """

    amplitude: FloatArray
    omega: FloatArray
    phase: FloatArray

    @classmethod
    def from_components(
        cls, components: tuple[Component, ...], rng: np.random.Generator
    ) -> Sinusoids:
        """Sinusoids of the given components with phases uniform in [0, 2π)."""
        amp = np.array([c.amplitude for c in components], dtype=np.float64)
        omega = np.array([2.0 * math.pi / c.period_s for c in components], dtype=np.float64)
        return cls(amp, omega, rng.uniform(0.0, 2.0 * math.pi, amp.size))

    @classmethod
    def none(cls) -> Sinusoids:
        """No motion."""
        empty = np.zeros(0, dtype=np.float64)
        return cls(empty, empty, empty)

    def value(self, t: FloatArray) -> FloatArray:
        """The sum at epochs ``t`` (s)."""
        arg = np.multiply.outer(t, self.omega) + self.phase
        out: FloatArray = np.sin(arg) @ self.amplitude
        return out

    def derivative(self, t: FloatArray) -> FloatArray:
        """d/dt of the sum at epochs ``t`` (unit/s)."""
        arg = np.multiply.outer(t, self.omega) + self.phase
        out: FloatArray = np.cos(arg) @ (self.amplitude * self.omega)
        return out

    def second_derivative(self, t: FloatArray) -> FloatArray:
        """d²/dt² of the sum at epochs ``t`` (unit/s²)."""
        arg = np.multiply.outer(t, self.omega) + self.phase
        out: FloatArray = np.sin(arg) @ (-self.amplitude * self.omega**2)
        return out


@dataclass(frozen=True)
class MotionState:
    """True state at a set of epochs.

    Attributes:
        attitude: True roll, pitch, heading (heading in [0, 2π)), rad.
        roll_deviation: Roll minus its static mean, rad (the swing).
        pitch_deviation: Pitch minus its static mean, rad.
        roll_rate: dR/dt, rad/s.
        pitch_rate: dP/dt, rad/s.
        roll_acceleration: d²R/dt², rad/s².
        pitch_acceleration: d²P/dt², rad/s².
        station: Geodetic position of T (rad, rad, m), arrays.
        track_enu: Nominal (heave-free) position of T, ENU about the origin, m, shape (n, 3).
    """

    attitude: Attitude
    roll_deviation: FloatArray
    pitch_deviation: FloatArray
    roll_rate: FloatArray
    pitch_rate: FloatArray
    roll_acceleration: FloatArray
    pitch_acceleration: FloatArray
    station: Geodetic
    track_enu: FloatArray


class Motion(Protocol):
    """What a scenario needs of its true motion (simulated or recorded)."""

    @property
    def origin(self) -> tuple[float, float, float]:
        """Position of T at t = 0 (lat rad, lon rad, h m)."""
        ...

    @property
    def earliest_s(self) -> float:
        """The earliest epoch :meth:`at` can evaluate, s from the start (-inf: any)."""
        ...

    def track(self, t: FloatArray) -> FloatArray:
        """Nominal position of T (no heave), ENU about the origin, m, shape (n, 3)."""
        ...

    def at(self, t: FloatArray) -> MotionState:
        """The true state at epochs ``t`` (s from the scenario start)."""
        ...


@dataclass(frozen=True)
class ShipMotion:
    """The true motion of one scenario.

    Build with :func:`build_motion`.

    Attributes:
        kind: Scenario kind.
        spec: The sea state's frequency content.
        roll: Roll sinusoids.
        pitch: Pitch sinusoids.
        yaw: Yaw sinusoids (added to the nominal heading).
        heave: Heave sinusoids, m.
        mean_roll: Static list, rad.
        mean_pitch: Static trim, rad.
        heading_knots_t: Epochs of the nominal heading's knots, s.
        heading_knots: Nominal heading at the knots (unwrapped), rad.
        speed_mps: Speed over ground, m/s.
        origin: Geodetic position of T at t = 0 (rad, rad, m), floats.
        track_t: Epochs of the tabulated track, s.
        track_east: East of the tabulated track, m.
        track_north: North of the tabulated track, m.
    """

    kind: str
    spec: MotionSpec
    roll: Sinusoids
    pitch: Sinusoids
    yaw: Sinusoids
    heave: Sinusoids
    mean_roll: float
    mean_pitch: float
    heading_knots_t: FloatArray
    heading_knots: FloatArray
    speed_mps: float
    origin: tuple[float, float, float]
    track_t: FloatArray
    track_east: FloatArray
    track_north: FloatArray

    @property
    def earliest_s(self) -> float:
        """-inf: the sinusoids hold before the start too (heading and track clamp there)."""
        return -math.inf

    def nominal_heading(self, t: FloatArray) -> FloatArray:
        """Heading without the yaw oscillation (unwrapped), rad."""
        out: FloatArray = np.interp(t, self.heading_knots_t, self.heading_knots)
        return out

    def track(self, t: FloatArray) -> FloatArray:
        """Nominal position of T (no heave), ENU about the origin, m, shape (n, 3)."""
        east = np.interp(t, self.track_t, self.track_east)
        north = np.interp(t, self.track_t, self.track_north)
        return np.stack([east, north, np.zeros_like(east)], axis=-1)

    def at(self, t: FloatArray) -> MotionState:
        """The true state at epochs ``t`` (s from the scenario start)."""
        dev_r, dev_p = self.roll.value(t), self.pitch.value(t)
        heading = wrap_two_pi(self.nominal_heading(t) + self.yaw.value(t))
        enu = self.track(t)
        lat0, lon0, h0 = self.origin
        lat, lon, h = pymap3d.enu2geodetic(
            enu[:, 0], enu[:, 1], self.heave.value(t), lat0, lon0, h0, deg=False
        )
        return MotionState(
            attitude=Attitude(self.mean_roll + dev_r, self.mean_pitch + dev_p, heading),
            roll_deviation=dev_r,
            pitch_deviation=dev_p,
            roll_rate=self.roll.derivative(t),
            pitch_rate=self.pitch.derivative(t),
            roll_acceleration=self.roll.second_derivative(t),
            pitch_acceleration=self.pitch.second_derivative(t),
            station=Geodetic(
                np.asarray(lat, dtype=np.float64),
                np.asarray(lon, dtype=np.float64),
                np.asarray(h, dtype=np.float64),
            ),
            track_enu=enu,
        )


@dataclass(frozen=True)
class Route:
    """How the ship steams when underway (kind "mission"): straight legs joined by turns.

    Attributes:
        speed_mps: Speed over ground, m/s.
        leg_duration_s: Length of a straight leg, s.
        turn_deg: Heading change between legs (alternating sides), degrees.
        turn_rate_deg_s: Rate of turn, degrees/s.
    """

    speed_mps: float
    leg_duration_s: float = 600.0
    turn_deg: float = 60.0
    turn_rate_deg_s: float = 1.0


def _heading_knots(
    kind: str, duration_s: float, heading0: float, route: Route
) -> tuple[FloatArray, FloatArray]:
    """Knots of the nominal heading: constant, or legs joined by alternating turns."""
    turn = math.radians(route.turn_deg)
    if kind != "mission" or turn == 0.0:
        return np.array([0.0, duration_s]), np.array([heading0, heading0])
    leg_duration_s = route.leg_duration_s
    turn_time = abs(turn) / math.radians(route.turn_rate_deg_s)
    times, values = [0.0], [heading0]
    t, h, side = 0.0, heading0, 1.0
    while t + leg_duration_s < duration_s:  # one iteration per leg, not per sample
        t += leg_duration_s
        times.append(t)
        values.append(h)
        t += turn_time
        h += side * turn
        side = -side
        times.append(t)
        values.append(h)
    times.append(max(duration_s, t))
    values.append(h)
    return np.array(times), np.array(values)


def _track(
    speed: float, duration_s: float, knots_t: FloatArray, knots_h: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Epochs, east and north of the tabulated track (m) at ``speed`` along the nominal heading."""
    n = math.ceil(duration_s / TRACK_STEP_S) + 2
    track_t = np.arange(n, dtype=np.float64) * TRACK_STEP_S
    course = np.interp(track_t, knots_t, knots_h)
    # Trapezoidal integral of the velocity along the nominal heading (course).
    ve, vn = speed * np.sin(course), speed * np.cos(course)
    east = np.concatenate(([0.0], np.cumsum(0.5 * (ve[1:] + ve[:-1]) * TRACK_STEP_S)))
    north = np.concatenate(([0.0], np.cumsum(0.5 * (vn[1:] + vn[:-1]) * TRACK_STEP_S)))
    return track_t, east, north


def build_motion(
    *,
    kind: str,
    spec: MotionSpec,
    duration_s: float,
    rng: np.random.Generator,
    start: StartPose,
    route: Route,
) -> ShipMotion:
    """The true motion of a scenario (arguments checked by the scenario config).

    Args:
        kind: "swing_table", "pre_mission" or "mission".
        spec: Frequency content of the sea state.
        duration_s: Scenario length, s.
        rng: The scenario's generator (draws the phases).
        start: Position of T, heading, static list and trim at t = 0.
        route: Speed, legs and turns (mission only).

    Returns:
        The motion.
    """
    roll = Sinusoids.from_components(spec.roll, rng)
    pitch = Sinusoids.from_components(spec.pitch, rng)
    if kind == "swing_table":
        yaw, heave = Sinusoids.none(), Sinusoids.none()
    else:
        yaw_c = spec.yaw
        if kind == "pre_mission":
            yaw_c = (*yaw_c, Component(MOORING_WANDER[0], MOORING_WANDER[1]))
        yaw = Sinusoids.from_components(yaw_c, rng)
        heave = Sinusoids.from_components(spec.heave, rng)
    knots_t, knots_h = _heading_knots(kind, duration_s, start.heading, route)
    speed = route.speed_mps if kind == "mission" else 0.0
    track_t, east, north = _track(speed, duration_s, knots_t, knots_h)
    return ShipMotion(
        kind=kind,
        spec=spec,
        roll=roll,
        pitch=pitch,
        yaw=yaw,
        heave=heave,
        mean_roll=start.mean_roll,
        mean_pitch=start.mean_pitch,
        heading_knots_t=knots_t,
        heading_knots=knots_h,
        speed_mps=speed,
        origin=start.origin,
        track_t=track_t,
        track_east=east,
        track_north=north,
    )
