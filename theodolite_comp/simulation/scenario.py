"""A whole scenario: configuration, generation, and the in-memory result with its truth.

:func:`simulate` turns a :class:`ScenarioConfig` into a :class:`Scenario`:
the published data (attitude, two GPS fixes, theodolite angles) as they go on
the wire, and the truth they were made from (true attitude and station, the
injected errors per sample, the true station angles of every observation).
Everything is drawn from one ``numpy.random.Generator`` seeded by
``config.seed``; the same config gives the same scenario, bit for bit.

Time: ``stamp_ns`` arrays are absolute ROS times (ns) on the attitude
system's clock (GPS time), starting at ``config.start_time_ns``; the
theodolite's stamps are on its own clock, ``true epoch + clock_offset_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
import pymap3d
from numpy.typing import NDArray

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC, wrap_two_pi
from theodolite_comp.method.attitude import Attitude
from theodolite_comp.method.geodesy import Geodetic, target_direction
from theodolite_comp.method.sea_state import SeaState, estimate_sea_state
from theodolite_comp.method.validation import FloatArray, lever_arm
from theodolite_comp.simulation.error_model import ErrorModel, Swing
from theodolite_comp.simulation.motion import KINDS, Motion, MotionState, Route, build_motion
from theodolite_comp.simulation.recorded_motion import recorded_motion
from theodolite_comp.simulation.sea_states import (
    MotionSpec,
    ShipResponse,
    motion_spec,
    sea_state_row,
)
from theodolite_comp.simulation.sensors import (
    add_angle_noise,
    add_enu_noise,
    antenna_positions,
    deck_angles,
    epochs_ns,
    mission_schedule,
    observation_schedule,
)
from theodolite_comp.simulation.start_pose import StartPose
from theodolite_comp.simulation.targets import (
    LAYOUTS,
    AircraftTrack,
    PlannedLayout,
    SimTarget,
    coastal_targets,
    plan_targets,
)

IntArray = NDArray[np.int64]
StrArray = NDArray[np.str_]

#: Default start of the scenarios' clock: 2024-01-01T00:00:00Z, ns.
DEFAULT_START_NS: int = 1_704_067_200_000_000_000

#: Ks is estimated from the true motion over at least this long a window, s.
KS_WINDOW_S: float = 300.0

#: Sampling of the Ks window, Hz.
KS_RATE_HZ: float = 10.0

#: NavSatFix constants (sensor_msgs): differential fix, GPS service, diagonal covariance.
STATUS_GBAS_FIX: int = 2
SERVICE_GPS: int = 1
COVARIANCE_TYPE_DIAGONAL_KNOWN: int = 2

#: Where the true motion comes from.
MOTION_SOURCES: tuple[str, ...] = ("simulated", "recorded")

#: Mission target id on the wire (CONTRACT: "" = not a cooperative target).
MISSION_TARGET_ID: str = ""


@dataclass(frozen=True)
class Rates:
    """Sampling rates, Hz.

    Attributes:
        attitude: Attitude (and Imu) messages.
        gps: Fixes of each antenna (the paper steps 200 ms: 5 Hz).
        theodolite: Theodolite measurements.
    """

    attitude: float = 50.0
    gps: float = 5.0
    theodolite: float = 10.0

    def __post_init__(self) -> None:
        """Check every rate is a finite positive number of at most 1 kHz."""
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise InputError(f"{f.name} rate: expected a number in Hz, got {value!r}")
            if not (math.isfinite(value) and 0.0 < value <= 1000.0):
                raise InputError(f"{f.name} rate: expected a rate in (0, 1000] Hz, got {value!r}")


def _number(name: str, value: Any, low: float = -math.inf, high: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{name}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or not low <= v <= high:
        expected = f">= {low:g}" if math.isinf(high) else f"in [{low:g}, {high:g}]"
        raise InputError(f"{name}: expected a finite number {expected}, got {value!r}")
    return v


#: (name in messages, field, low, high) of the numeric fields of ScenarioConfig.
_NUMBER_RANGES: tuple[tuple[str, str, float, float], ...] = (
    ("power_on", "power_on_s", 0.0, math.inf),
    ("clock_offset", "clock_offset_s", -60.0, 60.0),
    ("theodolite_noise", "theodolite_noise", 0.0, 1e-2),
    ("origin_latitude_deg", "origin_latitude_deg", -89.0, 89.0),
    ("origin_longitude_deg", "origin_longitude_deg", -180.0, 360.0),
    ("origin_height_m", "origin_height_m", -500.0, 9000.0),
    ("heading_deg", "heading_deg", -360.0, 360.0),
    ("mean_roll_deg", "mean_roll_deg", -20.0, 20.0),
    ("mean_pitch_deg", "mean_pitch_deg", -20.0, 20.0),
    ("speed_mps", "speed_mps", 0.0, 30.0),
    ("leg_duration_s", "leg_duration_s", 1.0, math.inf),
    ("turn_deg", "turn_deg", -180.0, 180.0),
    ("marker_range_m", "marker_range_m", 10.0, 1e6),
    ("marker_elevation_deg", "marker_elevation_deg", -10.0, 80.0),
    ("gps_target_range_m", "gps_target_range_m", 10.0, 1e6),
    ("gps_target_elevation_deg", "gps_target_elevation_deg", -10.0, 80.0),
    ("dwell", "dwell_s", 0.0, math.inf),
    ("slew", "slew_s", 0.0, math.inf),
    ("refraction_k", "refraction_k", -10.0, 10.0),
)


@dataclass(frozen=True)
class ScenarioConfig:
    """Everything that defines a scenario. Angles in degrees here are marked ``_deg``.

    Attributes:
        kind: "swing_table", "pre_mission" or "mission".
        sea_state: WMO code 1-5 (:mod:`.sea_states`).
        duration_s: Length, s (> 0).
        seed: Seed of the scenario's generator.
        rates: Sampling rates.
        power_on_s: Time the attitude system has been on at the start, s (>= 0).
        clock_offset_s: Theodolite clock minus attitude clock, s.
        errors: Attitude-system error model (its ``motion``: the motion-correlated part).
        noise: False turns off every noise (attitude, GPS, theodolite).
        theodolite_noise: Encoder noise of A and E, rad.
        gps_noise_m: Differential-GPS noise (east, north, up), m.
        lever_arm_gps1: T as seen from antenna 1, deck frame, m.
        lever_arm_gps2: T as seen from antenna 2, deck frame, m.
        origin_latitude_deg: Latitude of T at the start, deg.
        origin_longitude_deg: Longitude of T at the start, deg.
        origin_height_m: Ellipsoidal height of T at the start, m.
        heading_deg: Heading at the start, deg.
        mean_roll_deg: Static list, deg.
        mean_pitch_deg: Static trim, deg.
        speed_mps: Speed over ground when underway (mission), m/s.
        leg_duration_s: Straight leg between turns (mission), s.
        turn_deg: Heading change of each turn (mission), deg.
        response: Ship-response assumption (:class:`.ShipResponse`).
        targets: Cooperative targets; None = generated by ``layout``.
        layout: "planned" (:func:`.plan_targets`: every Eq. 8 segment filled at the
            start attitude) or "coastal" (:func:`.coastal_targets`: markers low on
            the coast and GPS targets about 10° up, wherever they fall).
        underway: Observe the cooperative targets steaming (legs and turns at
            ``speed_mps``) instead of moored (kind "pre_mission" only).
        motion_source: "simulated" (sea-state sinusoids) or "recorded" (the
            R/V Palmer's Seapath log, :mod:`.recorded_motion`: its roll, pitch,
            heading, heave and track; ``origin_*`` and ``heading_deg`` are then
            the recording's).
        recording_start_s: Where in the recording the scenario starts, s.
        marker_range_m: Slant range of planned markers, m.
        marker_elevation_deg: Deck elevation of planned markers, deg.
        gps_target_range_m: Slant range of planned GPS targets, m.
        gps_target_elevation_deg: Deck elevation of planned GPS targets, deg.
        dwell_s: Time on each cooperative target, s.
        slew_s: Time between two targets (no measurements), s.
        aircraft: Mission target track.
        mission_segments: Number of mission segments (tracking windows).
        refraction_k: Refraction coefficient of the true (apparent) elevations (0: none).
        start_time_ns: Absolute time of the start, ns.
        database_url: ``database_url`` written to the parameter file.
    """

    kind: str = "pre_mission"
    sea_state: int = 3
    duration_s: float = 600.0
    seed: int = 0
    rates: Rates = field(default_factory=Rates)
    power_on_s: float = 1800.0
    clock_offset_s: float = 0.0
    errors: ErrorModel = field(default_factory=ErrorModel)
    noise: bool = True
    theodolite_noise: float = 2.0 * ARCSEC
    gps_noise_m: tuple[float, float, float] = (0.05, 0.05, 0.05)
    lever_arm_gps1: tuple[float, float, float] = (12.0, 4.0, -1.5)
    lever_arm_gps2: tuple[float, float, float] = (-18.0, 4.5, 2.0)
    origin_latitude_deg: float = 30.0
    origin_longitude_deg: float = 122.0
    origin_height_m: float = 15.0
    heading_deg: float = 45.0
    mean_roll_deg: float = 0.0
    mean_pitch_deg: float = 0.0
    speed_mps: float = 5.0
    leg_duration_s: float = 600.0
    turn_deg: float = 60.0
    response: ShipResponse = field(default_factory=ShipResponse)
    targets: tuple[SimTarget, ...] | None = None
    layout: str = "planned"
    underway: bool = False
    motion_source: str = "simulated"
    recording_start_s: float = 0.0
    marker_range_m: float = 15000.0
    marker_elevation_deg: float = 0.5
    gps_target_range_m: float = 5000.0
    gps_target_elevation_deg: float = 35.0
    dwell_s: float = 20.0
    slew_s: float = 4.0
    aircraft: AircraftTrack = field(default_factory=AircraftTrack)
    mission_segments: int = 3
    refraction_k: float = 0.0
    start_time_ns: int = DEFAULT_START_NS
    database_url: str = "sqlite:///regression.db"

    def __post_init__(self) -> None:
        """Check every field; the message names the field and what was expected."""
        if self.kind not in KINDS:
            raise InputError(f"kind: expected one of {', '.join(KINDS)}, got {self.kind!r}")
        sea_state_row(self.sea_state)
        duration = _number("duration", self.duration_s)
        if not 0.0 < duration <= 86400.0:
            raise InputError(f"duration: expected a time in (0, 86400] s, got {self.duration_s!r}")
        parts: tuple[tuple[str, object, type], ...] = (
            ("rates", self.rates, Rates),
            ("errors", self.errors, ErrorModel),
            ("response", self.response, ShipResponse),
            ("aircraft", self.aircraft, AircraftTrack),
        )
        for name, part, kind in parts:
            if not isinstance(part, kind):
                raise InputError(f"{name}: expected a {kind.__name__}, got {part!r}")
        integers: tuple[tuple[str, object, int], ...] = (
            ("seed", self.seed, 0),
            ("mission_segments", self.mission_segments, 1),
            ("start_time_ns", self.start_time_ns, 0),
        )
        for name, integer, least in integers:
            if isinstance(integer, bool) or not isinstance(integer, int) or integer < least:
                raise InputError(f"{name}: expected an integer >= {least}, got {integer!r}")
        for label, attribute, low, high in _NUMBER_RANGES:
            _number(label, getattr(self, attribute), low, high)
        for i, v in enumerate(self.gps_noise_m):
            _number(f"gps_noise_m[{i}]", v, 0.0, 100.0)
        lever_arm("lever_arm_gps1", self.lever_arm_gps1)
        lever_arm("lever_arm_gps2", self.lever_arm_gps2)
        self._check_rest()

    def _check_rest(self) -> None:
        """The checks that relate fields to each other."""
        if self.layout not in LAYOUTS:
            raise InputError(f"layout: expected one of {', '.join(LAYOUTS)}, got {self.layout!r}")
        if self.motion_source not in MOTION_SOURCES:
            raise InputError(
                f"motion_source: expected one of {', '.join(MOTION_SOURCES)}, "
                f"got {self.motion_source!r}"
            )
        if not isinstance(self.underway, bool):
            raise InputError(f"underway: expected true or false, got {self.underway!r}")
        if self.underway and self.kind != "pre_mission":
            raise InputError("underway: only for kind 'pre_mission' (the mission is underway)")
        _number("recording_start", self.recording_start_s, 0.0)
        if self.dwell_s <= 0.0:
            raise InputError(f"dwell: expected a time > 0 s, got {self.dwell_s!r}")
        if self.start_time_ns + round(min(self.clock_offset_s, 0.0) * 1e9) < 0:
            raise InputError("start_time_ns: the theodolite's stamps would be negative")
        if self.targets is not None:
            ids = [t.target_id for t in self.targets]
            if not ids or len(set(ids)) != len(ids):
                raise InputError(f"targets: expected at least one target, ids unique, got {ids}")
        if not isinstance(self.database_url, str) or not self.database_url:
            raise InputError("database_url: expected a non-empty string")

    def replace(self, **changes: Any) -> ScenarioConfig:
        """A copy with some fields changed (checked again)."""
        return replace(self, **changes)


def _frozen(arr: np.ndarray) -> Any:
    out = np.ascontiguousarray(arr)
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class AttitudeData:
    """Attitude samples: published (measured) and true, rad; arrays of one length.

    Attributes:
        stamp_ns: Epochs, ns (attitude clock).
        roll: Published roll = true + error.
        pitch: Published pitch.
        heading: Published heading, [0, 2π).
        true_roll: True roll.
        true_pitch: True pitch.
        true_heading: True heading, [0, 2π).
        err_roll: Total roll error of each sample (bias + settling + periodic +
            motion-correlated + noise).
        err_pitch: Total pitch error.
        err_heading: Total heading error.
    """

    stamp_ns: IntArray
    roll: FloatArray
    pitch: FloatArray
    heading: FloatArray
    true_roll: FloatArray
    true_pitch: FloatArray
    true_heading: FloatArray
    # Arrays over the samples, not one AttitudeErrors (a value of three floats).
    err_roll: FloatArray
    err_pitch: FloatArray
    err_heading: FloatArray

    def __len__(self) -> int:
        return int(self.stamp_ns.size)


@dataclass(frozen=True)
class FixData:
    """Fixes of one GPS antenna, as published (NavSatFix), with the truth.

    Attributes:
        stamp_ns: Epochs, ns.
        latitude_deg: Published latitude, deg.
        longitude_deg: Published longitude, deg.
        altitude_m: Published ellipsoidal height, m.
        covariance: Position covariance, ENU, row-major, m², shape (9,), the same for all.
        true_latitude_deg: True antenna latitude, deg.
        true_longitude_deg: True antenna longitude, deg.
        true_altitude_m: True antenna height, m.
        lever_arm: T as seen from this antenna, deck frame, m.
    """

    stamp_ns: IntArray
    latitude_deg: FloatArray
    longitude_deg: FloatArray
    altitude_m: FloatArray
    covariance: FloatArray
    true_latitude_deg: FloatArray
    true_longitude_deg: FloatArray
    true_altitude_m: FloatArray
    lever_arm: FloatArray

    def __len__(self) -> int:
        return int(self.stamp_ns.size)


@dataclass(frozen=True)
class TheodoliteData:
    """Theodolite measurements, as published, with the truth at each epoch.

    Attributes:
        stamp_ns: Stamps on the theodolite's clock, ns.
        true_time_ns: The same epochs on the attitude clock, ns.
        target_id: Target id of each sample ("" = mission target).
        azimuth: Measured deck azimuth A, rad, [0, 2π).
        elevation: Measured deck elevation E, rad.
        true_azimuth: Noise-free deck azimuth (true attitude), rad.
        true_elevation: Noise-free deck elevation, rad.
        ca_true: True station azimuth CA of the target, rad.
        ce_true: True (apparent) station elevation CE, rad.
        slant_range_m: Distance T to target, m.
        true_roll: True roll at the epoch, rad.
        true_pitch: True pitch, rad.
        true_heading: True heading, rad.
        err_roll: Attitude-system roll error at the epoch (bias + settling +
            periodic + motion-correlated), without the white noise (which
            exists only on published samples), rad.
        err_pitch: Pitch error, rad.
        err_heading: Heading error, rad.
    """

    stamp_ns: IntArray
    true_time_ns: IntArray
    target_id: StrArray
    azimuth: FloatArray
    elevation: FloatArray
    true_azimuth: FloatArray
    true_elevation: FloatArray
    ca_true: FloatArray
    ce_true: FloatArray
    slant_range_m: FloatArray
    true_roll: FloatArray
    true_pitch: FloatArray
    true_heading: FloatArray
    # Arrays over the samples, not one AttitudeErrors (a value of three floats).
    err_roll: FloatArray
    err_pitch: FloatArray
    err_heading: FloatArray

    def __len__(self) -> int:
        return int(self.stamp_ns.size)

    @property
    def measured_attitude(self) -> Attitude:
        """True attitude + error at each epoch (what the attitude system reports, noise aside)."""
        return Attitude(
            self.true_roll + self.err_roll,
            self.true_pitch + self.err_pitch,
            wrap_two_pi(self.true_heading + self.err_heading),
        )


@dataclass(frozen=True)
class Truth:
    """What was injected, for tests and reports.

    Attributes:
        constant_bias: (ErrR, ErrP, ErrH) constant part at this Ks, rad.
        settling_bias_start: Settling term at the start, rad.
        settling_bias_end: Settling term at the end, rad.
        mean_error: Mean total error over the attitude samples, rad.
        ks: Eq. 13 of the true motion
            (:func:`theodolite_comp.method.sea_state.estimate_sea_state`).
        sea_state: The full estimate behind ``ks``.
        nominal_ks: Ks of the motion spec (:attr:`.MotionSpec.nominal_ks`).
        station_stamp_ns: Epochs of the station track (the attitude epochs), ns.
        station_latitude_deg: True latitude of T, deg.
        station_longitude_deg: True longitude of T, deg.
        station_height_m: True ellipsoidal height of T, m.
    """

    constant_bias: tuple[float, float, float]
    settling_bias_start: tuple[float, float, float]
    settling_bias_end: tuple[float, float, float]
    mean_error: tuple[float, float, float]
    ks: float
    sea_state: SeaState
    nominal_ks: float
    station_stamp_ns: IntArray
    station_latitude_deg: FloatArray
    station_longitude_deg: FloatArray
    station_height_m: FloatArray


@dataclass(frozen=True)
class Scenario:
    """A simulated scenario: what goes on the wire, and the truth.

    Attributes:
        config: The configuration it was made from.
        spec: Frequency content of the motion.
        targets: Cooperative targets.
        attitude: Attitude samples.
        gps1: Fixes of antenna 1.
        gps2: Fixes of antenna 2.
        theodolite: Theodolite measurements.
        truth: Injected errors and true station.
    """

    config: ScenarioConfig
    spec: MotionSpec
    targets: tuple[SimTarget, ...]
    attitude: AttitudeData
    gps1: FixData
    gps2: FixData
    theodolite: TheodoliteData
    truth: Truth

    def target(self, target_id: str) -> SimTarget:
        """The cooperative target of that id.

        Raises:
            KeyError: no such target.
        """
        for t in self.targets:
            if t.target_id == target_id:
                return t
        raise KeyError(target_id)


def _seconds(stamp_ns: IntArray) -> FloatArray:
    out: FloatArray = stamp_ns.astype(np.float64) * 1e-9
    return out


def _ks(motion: Motion, duration_s: float) -> SeaState:
    """Eq. 13 of the true roll and pitch over the scenario (at least KS_WINDOW_S)."""
    t = _seconds(epochs_ns(max(duration_s, KS_WINDOW_S), KS_RATE_HZ))
    state = motion.at(t)
    return estimate_sea_state(t, state.attitude.roll, state.attitude.pitch)


def _fixes(
    config: ScenarioConfig,
    motion: Motion,
    stamp_ns: IntArray,
    arm: tuple[float, float, float],
    rng: np.random.Generator,
) -> FixData:
    state = motion.at(_seconds(stamp_ns))
    c = np.array(arm, dtype=np.float64)
    true = antenna_positions(state.station, state.attitude, c)
    sigma = np.array(config.gps_noise_m) if config.noise else np.zeros(3)
    noise = rng.standard_normal((stamp_ns.size, 3)) * sigma
    published = add_enu_noise(true, noise) if config.noise else true
    return FixData(
        stamp_ns=_frozen(stamp_ns + config.start_time_ns),
        latitude_deg=_frozen(np.degrees(published.lat)),
        longitude_deg=_frozen(np.degrees(published.lon)),
        altitude_m=_frozen(np.asarray(published.h, dtype=np.float64)),
        covariance=_frozen(np.diag(sigma**2).ravel()),
        true_latitude_deg=_frozen(np.degrees(true.lat)),
        true_longitude_deg=_frozen(np.degrees(true.lon)),
        true_altitude_m=_frozen(np.asarray(true.h, dtype=np.float64)),
        lever_arm=_frozen(c),
    )


def _observations(
    config: ScenarioConfig,
    motion: Motion,
    targets: tuple[SimTarget, ...],
) -> tuple[IntArray, StrArray, Geodetic, FloatArray]:
    """Epochs (ns from start), target ids and target positions of the theodolite's samples."""
    t_ns = epochs_ns(config.duration_s, config.rates.theodolite)
    t = _seconds(t_ns)
    if config.kind == "mission":
        keep = mission_schedule(t, config.duration_s, config.mission_segments)
        t_ns, t = t_ns[keep], t[keep]
        enu = config.aircraft.enu(t, motion.track(t))
        lat0, lon0, h0 = motion.origin
        lat, lon, h = pymap3d.enu2geodetic(
            enu[:, 0], enu[:, 1], enu[:, 2], lat0, lon0, h0, deg=False
        )
        ids = np.full(t.size, MISSION_TARGET_ID, dtype="<U16")
        position = Geodetic(np.asarray(lat), np.asarray(lon), np.asarray(h))
        return t_ns, ids, position, t
    keep, index = observation_schedule(t, len(targets), config.dwell_s, config.slew_s)
    t_ns, t = t_ns[keep], t[keep]
    lat = np.radians([tg.latitude_deg for tg in targets])[index]
    lon = np.radians([tg.longitude_deg for tg in targets])[index]
    h = np.array([tg.height_m for tg in targets], dtype=np.float64)[index]
    width = max(16, *(len(tg.target_id) for tg in targets))
    ids = np.array([tg.target_id for tg in targets], dtype=f"<U{width}")[index]
    return t_ns, ids, Geodetic(lat, lon, h), t


def _start_and_motion(
    cfg: ScenarioConfig, spec: MotionSpec, rng: np.random.Generator
) -> tuple[StartPose, Motion]:
    """The true motion and its start: the config's, or the recording's (``origin_height_m``
    aside) for a recorded motion; the sea-state sinusoids underway with legs and turns when
    asked."""
    if cfg.motion_source == "recorded":
        recorded = recorded_motion(
            cfg.duration_s, start_s=cfg.recording_start_s, height_m=cfg.origin_height_m
        )
        heading0 = float(recorded.at(np.zeros(1)).attitude.heading[0])
        start = StartPose(recorded.origin, heading0, recorded.mean_roll, recorded.mean_pitch)
        return start, recorded
    start = StartPose(
        origin=(
            math.radians(cfg.origin_latitude_deg),
            math.radians(cfg.origin_longitude_deg),
            cfg.origin_height_m,
        ),
        heading=math.radians(cfg.heading_deg) % (2.0 * math.pi),
        mean_roll=math.radians(cfg.mean_roll_deg),
        mean_pitch=math.radians(cfg.mean_pitch_deg),
    )
    motion = build_motion(
        kind="mission" if cfg.underway else cfg.kind,
        spec=spec,
        duration_s=cfg.duration_s,
        rng=rng,
        start=start,
        route=Route(cfg.speed_mps, leg_duration_s=cfg.leg_duration_s, turn_deg=cfg.turn_deg),
    )
    return start, motion


def _targets(cfg: ScenarioConfig, start: StartPose) -> tuple[SimTarget, ...]:
    """The config's targets, or those of its layout."""
    if cfg.targets is not None:
        return cfg.targets
    if cfg.layout == "coastal":
        layout_rng = np.random.default_rng([cfg.seed, 1])  # apart: a layout does not move the noise
        return coastal_targets(layout_rng, origin=start.origin)
    return plan_targets(
        start=start,
        layout=PlannedLayout(
            marker_elevation=math.radians(cfg.marker_elevation_deg),
            marker_range_m=cfg.marker_range_m,
            gps_elevation=math.radians(cfg.gps_target_elevation_deg),
            gps_range_m=cfg.gps_target_range_m,
        ),
    )


def _deterministic_error(
    cfg: ScenarioConfig, motion: Motion, ks: float, t: FloatArray, state: MotionState
) -> FloatArray:
    """The attitude system's error without noise at epochs ``t`` (of ``state``), shape (n, 3).

    For the motion form "delayed" the motion is evaluated ``delay_s`` earlier,
    clamped to the earliest epoch the motion can give (:attr:`.Motion.earliest_s`).
    """
    model = cfg.errors
    delayed: MotionState | None = None
    if model.motion.delayed:
        delayed = motion.at(np.maximum(t - model.motion.delay_s, motion.earliest_s))
    return model.deterministic(t, ks=ks, power_on_s=cfg.power_on_s, swing=Swing.of(state, delayed))


def _with_motion_error_resolved(cfg: ScenarioConfig, sea: SeaState) -> ScenarioConfig:
    """A flexure's phase drawn for this run (apart, like the layout: the other draws do not
    move) and its period the roll's; the scenario's config records both."""
    if not cfg.errors.motion.unresolved:
        return cfg
    period = sea.roll_period_s
    if not math.isfinite(period):
        period = cfg.response.roll_natural_period_s
    drawn = cfg.errors.motion.resolved(np.random.default_rng([cfg.seed, 2]), period)
    return cfg.replace(errors=replace(cfg.errors, motion=drawn))


def _attitude(
    cfg: ScenarioConfig, motion: Motion, ks: float, rng: np.random.Generator
) -> tuple[AttitudeData, MotionState, FloatArray]:
    """The attitude samples (truth, errors, published values), the true state at their
    epochs, and their total errors, shape (n, 3)."""
    att_ns = epochs_ns(cfg.duration_s, cfg.rates.attitude)
    t_att = _seconds(att_ns)
    state = motion.at(t_att)
    err = _deterministic_error(cfg, motion, ks, t_att, state)
    if cfg.noise:
        err = err + cfg.errors.draw_noise(att_ns.size, rng)
    true_att = state.attitude
    attitude = AttitudeData(
        stamp_ns=_frozen(att_ns + cfg.start_time_ns),
        roll=_frozen(true_att.roll + err[:, 0]),
        pitch=_frozen(true_att.pitch + err[:, 1]),
        heading=_frozen(wrap_two_pi(true_att.heading + err[:, 2])),
        true_roll=_frozen(true_att.roll),
        true_pitch=_frozen(true_att.pitch),
        true_heading=_frozen(true_att.heading),
        err_roll=_frozen(err[:, 0]),
        err_pitch=_frozen(err[:, 1]),
        err_heading=_frozen(err[:, 2]),
    )
    return attitude, state, err


def _theodolite(
    cfg: ScenarioConfig,
    motion: Motion,
    targets: tuple[SimTarget, ...],
    ks: float,
    rng: np.random.Generator,
) -> TheodoliteData:
    """The theodolite's samples: true direction from the true T, deck angles at the true
    attitude, encoder noise; stamped on the theodolite's clock."""
    obs_ns, ids, target_pos, t_obs = _observations(cfg, motion, targets)
    obs_state = motion.at(t_obs)
    direction = target_direction(obs_state.station, target_pos, refraction_k=cfg.refraction_k)
    true_deck = deck_angles(direction.azimuth, direction.elevation, obs_state.attitude)
    sigma = cfg.theodolite_noise if cfg.noise else 0.0
    measured = add_angle_noise(true_deck, sigma, rng)
    obs_err = _deterministic_error(cfg, motion, ks, t_obs, obs_state)
    offset_ns = round(cfg.clock_offset_s * 1e9)
    return TheodoliteData(
        stamp_ns=_frozen(obs_ns + cfg.start_time_ns + offset_ns),
        true_time_ns=_frozen(obs_ns + cfg.start_time_ns),
        target_id=_frozen(ids),
        azimuth=_frozen(measured.azimuth),
        elevation=_frozen(measured.elevation),
        true_azimuth=_frozen(true_deck.azimuth),
        true_elevation=_frozen(true_deck.elevation),
        ca_true=_frozen(direction.azimuth),
        ce_true=_frozen(direction.elevation),
        slant_range_m=_frozen(direction.slant_range),
        true_roll=_frozen(obs_state.attitude.roll),
        true_pitch=_frozen(obs_state.attitude.pitch),
        true_heading=_frozen(obs_state.attitude.heading),
        err_roll=_frozen(obs_err[:, 0]),
        err_pitch=_frozen(obs_err[:, 1]),
        err_heading=_frozen(obs_err[:, 2]),
    )


def _truth(
    cfg: ScenarioConfig,
    sea: SeaState,
    spec: MotionSpec,
    attitude: AttitudeData,
    state: MotionState,
    err: FloatArray,
) -> Truth:
    """What was injected: the error's parts, its mean over the attitude samples (``err``),
    Ks, and the true station at the attitude epochs (``state``)."""
    model = cfg.errors
    settle = model.settling_bias(np.array([0.0, cfg.duration_s]), cfg.power_on_s)
    return Truth(
        constant_bias=_triple(model.constant_bias(sea.ks)),
        settling_bias_start=_triple(settle[0]),
        settling_bias_end=_triple(settle[1]),
        mean_error=_triple(err.mean(axis=0)),
        ks=sea.ks,
        sea_state=sea,
        nominal_ks=spec.nominal_ks,
        station_stamp_ns=attitude.stamp_ns,
        station_latitude_deg=_frozen(np.degrees(state.station.lat)),
        station_longitude_deg=_frozen(np.degrees(state.station.lon)),
        station_height_m=_frozen(np.asarray(state.station.h, dtype=np.float64)),
    )


def simulate(config: ScenarioConfig | None = None, **overrides: Any) -> Scenario:
    """Simulate a scenario.

    Every draw of the scenario's generator comes in one order: the motion's
    phases, the attitude noise, the two antennas' noise, the theodolite's.

    Args:
        config: The configuration (default :class:`ScenarioConfig`).
        **overrides: Fields of the config to change, e.g. ``sea_state=5``.

    Returns:
        The scenario with its truth.

    Raises:
        InputError: a bad configuration value (named).
    """
    cfg = config or ScenarioConfig()
    if overrides:
        cfg = cfg.replace(**overrides)
    rng = np.random.default_rng(cfg.seed)
    spec = motion_spec(cfg.sea_state, cfg.response)
    start, motion = _start_and_motion(cfg, spec, rng)
    targets = _targets(cfg, start)
    sea = _ks(motion, cfg.duration_s)
    cfg = _with_motion_error_resolved(cfg, sea)
    attitude, state, err = _attitude(cfg, motion, sea.ks, rng)
    gps_ns = epochs_ns(cfg.duration_s, cfg.rates.gps)
    gps1 = _fixes(cfg, motion, gps_ns, cfg.lever_arm_gps1, rng)
    gps2 = _fixes(cfg, motion, gps_ns, cfg.lever_arm_gps2, rng)
    theodolite = _theodolite(cfg, motion, targets, sea.ks, rng)
    return Scenario(
        config=cfg,
        spec=spec,
        targets=targets,
        attitude=attitude,
        gps1=gps1,
        gps2=gps2,
        theodolite=theodolite,
        truth=_truth(cfg, sea, spec, attitude, state, err),
    )


def _triple(v: FloatArray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))
