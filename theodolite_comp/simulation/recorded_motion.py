"""A real ship's motion from a Seapath NMEA log, as the simulator's true motion.

The log (``data/nbp1406_seapath.nmea``, see ``data/PROVENANCE.md``) gives the
R/V Nathaniel B. Palmer's roll, pitch, heading and heave at 1 Hz
(``$PSXN,23``) and its position (``$GPGGA``). :class:`RecordedMotion` offers
the same ``at(t)`` / ``track(t)`` / ``origin`` / ``earliest_s`` as the
simulator's sinusoidal :class:`~theodolite_comp.simulation.motion.ShipMotion`:
the angles and heave through cubic splines (scipy) of the 1 Hz samples, so
that the theodolite's and the attitude system's epochs fall between samples
smoothly and the rates and accelerations the error model needs exist (the
splines' first and second derivatives); the track, relative to the first fix,
through the fixes smoothed over ``TRACK_SMOOTHING_S`` (the ship's nominal course
and speed: the fixes' quantisation and noise are not the station's motion, and the
simulator adds the heave itself; a track with a kink at every fix would move the
station, and anything circling it, in steps). Seapath's conventions match
METHOD.md §1 (roll positive starboard down, pitch bow up, heading true).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from datetime import datetime
from importlib import resources
from pathlib import Path

import numpy as np
import pymap3d
from scipy.interpolate import CubicSpline
from scipy.signal import savgol_filter

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import wrap_two_pi
from theodolite_comp.method.attitude import Attitude
from theodolite_comp.method.geodesy import Geodetic
from theodolite_comp.method.validation import FloatArray
from theodolite_comp.simulation.motion import MotionState

#: The recording shipped with the package.
SEAPATH_LOG = "nbp1406_seapath.nmea"

#: Span of the local quadratic fit that smooths the fixes into the nominal track, s.
TRACK_SMOOTHING_S = 31.0

_LINE = re.compile(r"^(?P<time>\S+)Z \$(?P<body>[^*]*)\*[0-9A-Fa-f]{2}\s*$")


@dataclass(frozen=True)
class SeapathLog:
    """The parsed log: attitude samples and fixes on one clock (s from the first sample).

    Attributes:
        t: Epochs of the attitude samples, s.
        roll: Roll, rad.
        pitch: Pitch, rad.
        heading: Heading, rad, unwrapped.
        heave: Heave, m.
        fix_t: Epochs of the fixes, s.
        latitude: Latitude of the fixes, rad.
        longitude: Longitude, rad.
    """

    t: FloatArray
    roll: FloatArray
    pitch: FloatArray
    heading: FloatArray
    heave: FloatArray
    fix_t: FloatArray
    latitude: FloatArray
    longitude: FloatArray

    @property
    def duration_s(self) -> float:
        """Length of the attitude record, s."""
        return float(self.t[-1] - self.t[0])


def _degrees_minutes(text: str, hemisphere: str) -> float:
    """NMEA ``ddmm.mmmm`` / ``dddmm.mmmm`` with N/S/E/W as degrees."""
    value = float(text)
    degrees = math.floor(value / 100.0)
    out = degrees + (value - 100.0 * degrees) / 60.0
    return -out if hemisphere in ("S", "W") else out


def read_seapath_log(path: Path | str | None = None) -> SeapathLog:
    """Parse a Seapath log (default: the shipped NBP1406 recording).

    Args:
        path: The log; None = the package's ``data/nbp1406_seapath.nmea``.

    Returns:
        Its attitude samples and fixes.

    Raises:
        InputError: the file cannot be read or holds too few ``$PSXN,23`` and
            ``$GPGGA`` sentences (the message names the file).
    """
    if path is None:
        text = resources.files("theodolite_comp.simulation").joinpath("data", SEAPATH_LOG)
        source = str(text)
        content = text.read_text(encoding="ascii")
    else:
        source = str(path)
        try:
            content = Path(path).read_text(encoding="ascii", errors="replace")
        except OSError as err:
            raise InputError(f"{source}: cannot read the Seapath log: {err.strerror}") from err
    att: list[tuple[float, float, float, float, float]] = []
    fixes: list[tuple[float, float, float]] = []
    t0: datetime | None = None
    for line in content.splitlines():
        m = _LINE.match(line)
        if m is None:
            continue
        when = datetime.fromisoformat(m["time"])
        t0 = t0 or when
        t = (when - t0).total_seconds()
        fields = m["body"].split(",")
        try:
            if fields[0] == "PSXN" and fields[1] == "23" and len(fields) >= 6:
                roll, pitch, heading, heave = (float(v) for v in fields[2:6])
                att.append((t, roll, pitch, heading, heave))
            elif fields[0] == "GPGGA" and len(fields) >= 6 and fields[2] and fields[4]:
                fixes.append(
                    (
                        t,
                        _degrees_minutes(fields[2], fields[3]),
                        _degrees_minutes(fields[4], fields[5]),
                    )
                )
        except ValueError:
            continue  # a garbled sentence: the log has thousands of good ones
    if len(att) < 10 or len(fixes) < 2:
        raise InputError(
            f"{source}: {len(att)} $PSXN,23 and {len(fixes)} $GPGGA sentences, expected a "
            "Seapath log with at least 10 and 2"
        )
    a = np.array(att)
    f = np.array(fixes)
    origin = a[0, 0]
    return SeapathLog(
        t=a[:, 0] - origin,
        roll=np.radians(a[:, 1]),
        pitch=np.radians(a[:, 2]),
        heading=np.unwrap(np.radians(a[:, 3])),
        heave=a[:, 4],
        fix_t=f[:, 0] - origin,
        latitude=np.radians(f[:, 1]),
        longitude=np.radians(f[:, 2]),
    )


@dataclass(frozen=True)
class RecordedMotion:
    """The true motion of a scenario taken from a recording (the ShipMotion interface).

    Build with :func:`recorded_motion`.

    Attributes:
        origin: Position of T at t = 0 (lat rad, lon rad, h m): the first fix
            at the recording's start, at the configured height.
        start_s: Where in the recording the scenario starts, s.
        duration_s: Scenario length, s.
        mean_roll: Mean roll of the recording (the static list), rad.
        mean_pitch: Mean pitch (the static trim), rad.
    """

    origin: tuple[float, float, float]
    start_s: float
    duration_s: float
    mean_roll: float
    mean_pitch: float
    _roll: CubicSpline
    _pitch: CubicSpline
    _heading: CubicSpline
    _heave: CubicSpline
    _track: CubicSpline

    @property
    def earliest_s(self) -> float:
        """The recording's first sample, s from the scenario start (``-start_s``)."""
        return -self.start_s

    def track(self, t: FloatArray) -> FloatArray:
        """Position of T without heave, ENU about the origin, m, shape (n, 3)."""
        s = np.asarray(t, dtype=np.float64) + self.start_s
        east, north = self._track(s).T
        return np.stack([east, north, np.zeros_like(east)], axis=-1)

    def at(self, t: FloatArray) -> MotionState:
        """The recorded state at epochs ``t`` (s from the scenario start)."""
        s = np.asarray(t, dtype=np.float64) + self.start_s
        roll, pitch = self._roll(s), self._pitch(s)
        enu = self.track(t)
        lat0, lon0, h0 = self.origin
        lat, lon, h = pymap3d.enu2geodetic(
            enu[:, 0], enu[:, 1], self._heave(s), lat0, lon0, h0, deg=False
        )
        return MotionState(
            attitude=Attitude(roll, pitch, wrap_two_pi(self._heading(s))),
            roll_deviation=roll - self.mean_roll,
            pitch_deviation=pitch - self.mean_pitch,
            roll_rate=self._roll(s, 1),
            pitch_rate=self._pitch(s, 1),
            roll_acceleration=self._roll(s, 2),
            pitch_acceleration=self._pitch(s, 2),
            station=Geodetic(
                np.asarray(lat, dtype=np.float64),
                np.asarray(lon, dtype=np.float64),
                np.asarray(h, dtype=np.float64),
            ),
            track_enu=enu,
        )


def recorded_motion(
    duration_s: float,
    *,
    start_s: float = 0.0,
    height_m: float = 15.0,
    log: SeapathLog | None = None,
) -> RecordedMotion:
    """The recorded motion from ``start_s`` for ``duration_s`` seconds.

    Args:
        duration_s: Scenario length, s.
        start_s: Offset into the recording, s.
        height_m: Ellipsoidal height of T (the log's fixes are at sea level), m.
        log: The parsed log; None = the shipped recording.

    Returns:
        The motion.

    Raises:
        InputError: the scenario does not fit in the recording.
    """
    rec = log or read_seapath_log()
    if not (start_s >= 0.0 and start_s + duration_s <= rec.duration_s):
        raise InputError(
            f"recorded motion: start {start_s:g} s + duration {duration_s:g} s does not fit in "
            f"the recording's {rec.duration_s:.0f} s"
        )
    lat0 = float(np.interp(start_s, rec.fix_t, rec.latitude))
    lon0 = float(np.interp(start_s, rec.fix_t, rec.longitude))
    east, north, _ = pymap3d.geodetic2enu(
        rec.latitude, rec.longitude, np.zeros_like(rec.latitude), lat0, lon0, 0.0, deg=False
    )
    step = float(np.median(np.diff(rec.fix_t)))
    span = 2 * int(TRACK_SMOOTHING_S / step / 2) + 1
    track = savgol_filter(
        np.column_stack([east, north]), min(span, 2 * (east.size // 2) - 1), 2, axis=0
    )
    return RecordedMotion(
        origin=(lat0, lon0, height_m),
        start_s=start_s,
        duration_s=duration_s,
        mean_roll=float(np.mean(rec.roll)),
        mean_pitch=float(np.mean(rec.pitch)),
        _roll=CubicSpline(rec.t, rec.roll),
        _pitch=CubicSpline(rec.t, rec.pitch),
        _heading=CubicSpline(rec.t, rec.heading),
        _heave=CubicSpline(rec.t, rec.heave),
        _track=CubicSpline(rec.fix_t, track),
    )
