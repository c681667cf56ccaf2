"""Every parameter of the package, once: name, type, default, limits and meaning.

The command line (``config.settings_from_parameters``) and the nodes
(``nodes.ros_support.ParameterSpec``) both validate from this table, so a
value one of them accepts the other accepts too. The keys under ``/**`` are
shared by every node and the command line (CONTRACT.md, "Configuration"); the
others belong to one node's section. ``config/theodolite_comp.yaml`` documents
each of them.

A leaf: it imports nothing of the package but the text rule (`stored_text`),
and no ROS, so that the method, the configuration and the nodes can all read it.
"""

from __future__ import annotations

import math
import reprlib
from dataclasses import dataclass, replace
from typing import Literal

from theodolite_comp.stored_text import NAME_LENGTH, text_problem

#: How much of a bad value a message shows: a file may hold a list of a million lists.
_SHOWN = reprlib.Repr()
_SHOWN.maxlevel = 3
_SHOWN.maxlist = _SHOWN.maxtuple = _SHOWN.maxdict = 10
_SHOWN.maxstring = _SHOWN.maxother = 80


def shown(value: object) -> str:
    """``repr(value)`` cut to a line's worth (nested and long values abridged with ``...``)."""
    return _SHOWN.repr(value)


#: The parameter file's section of the keys every node and the command line share.
SHARED_SECTION = "/**"

#: What a parameter holds: the ROS 2 parameter types this package uses.
Kind = Literal["double", "integer", "string", "bool", "double_list", "string_list"]

#: A parameter's value (lists as tuples here; ROS and YAML give lists).
Value = float | int | str | bool | tuple[float, ...] | tuple[str, ...]

#: The estimator choices (key ``estimator``, option ``--estimator``).
ESTIMATORS: tuple[str, ...] = ("auto", "segmented", "joint")
#: Eq. 7's ErrH estimators (key ``heading_estimator``).
HEADING_ESTIMATORS: tuple[str, ...] = ("mean", "rms")
#: The attitude inputs a node may subscribe to (key ``attitude_source``).
ATTITUDE_SOURCES: tuple[str, ...] = ("attitude", "imu")
#: The attitude rates' local fits (key ``rate_filter``, option ``--rate-filter``): one-sided,
#: from the attitude up to the measurement's bracket, or centred on it.
RATE_FILTERS: tuple[str, ...] = ("causal", "centred")

#: Names a motion term may have: "<axis>:<regressor>" (theodolite_comp.method.motion_terms).
MOTION_AXES: tuple[str, ...] = ("roll", "pitch", "heading")
MOTION_REGRESSORS: tuple[str, ...] = (
    "roll",
    "pitch",
    "abs_roll",
    "abs_pitch",
    "roll_pitch",
    "roll_rate",
    "pitch_rate",
    "heading_rate",
    "roll_accel",
    "pitch_accel",
)


@dataclass(frozen=True)
class Bounds:
    """An interval of allowed numbers; either end open (excluded) or absent."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False

    def contains(self, value: float) -> bool:
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        return self.high is None or (value < self.high if self.high_open else value <= self.high)

    def __str__(self) -> str:
        """What a valid value is, as the error messages say it: "in (0, 1)", ">= 0"."""
        if self.low is not None and self.high is not None:
            left, right = "(" if self.low_open else "[", ")" if self.high_open else "]"
            return f"in {left}{_number(self.low)}, {_number(self.high)}{right}"
        if self.low is not None:
            return f"{'>' if self.low_open else '>='} {_number(self.low)}"
        if self.high is not None:
            return f"{'<' if self.high_open else '<='} {_number(self.high)}"
        return "finite"


def _number(value: float) -> str:
    """A limit as people write it: 1000000, not 1e+06; 0.0002, 1e-09."""
    return str(int(value)) if float(value).is_integer() and abs(value) < 1e15 else f"{value:g}"


def closed(low: float, high: float) -> Bounds:
    """[low, high]."""
    return Bounds(low, high)


def above(low: float, high: float) -> Bounds:
    """(low, high]: above `low` (typically 0), at most `high`."""
    return Bounds(low, high, low_open=True)


@dataclass(frozen=True)
class ParameterEntry:
    """One parameter as the file, the command line and the nodes know it.

    ``default=None`` means required: the parameter file must give it. For a
    double list, ``bounds`` holds for each element and ``length`` (if set)
    is the number of elements.
    """

    name: str
    kind: Kind
    default: Value | None
    description: str
    bounds: Bounds | None = None
    choices: tuple[str, ...] = ()
    length: int | None = None
    non_empty: bool = False  # strings, and each string of a list
    #: Text the records carry into the database (a name, or a target id quoted in a
    #: message): the text rule both backends share, `NAME_LENGTH` for a string.
    stored: bool = False
    section: str = SHARED_SECTION
    #: Read when the node starts only (a subscription's type or depth, a timer, a
    #: start-up action): a node declares it read-only, so `param set` is refused.
    read_only: bool = False

    @property
    def required(self) -> bool:
        return self.default is None

    def problem(self, value: object) -> str | None:
        """Why `value` is not valid here ("<name> must be ..., got ..."), or None."""
        if self.kind == "double":
            return _double_problem(self.name, value, self.bounds)
        if self.kind == "integer":
            return self._integer_problem(value)
        if self.kind == "bool":
            return (
                None
                if isinstance(value, bool)
                else f"{self.name} must be true or false, got {shown(value)}"
            )
        if self.kind == "string":
            return self._string_problem(value)
        return self._list_problem(value)

    def _integer_problem(self, value: object) -> str | None:
        if isinstance(value, bool) or not isinstance(value, int):
            return f"{self.name} must be an integer, got {shown(value)}"
        if self.bounds is not None and not self.bounds.contains(value):
            return f"{self.name} must be an integer {self.bounds}, got {shown(value)}"
        return None

    def _list_problem(self, value: object) -> str | None:
        if not isinstance(value, list | tuple):
            return f"{self.name} must be a list of {self._elements()}, got {shown(value)}"
        if self.length is not None and len(value) != self.length:
            return f"{self.name} must have {self.length} elements, got {len(value)}"
        if self.kind == "string_list":
            valid = all(isinstance(v, str) and (v or not self.non_empty) for v in value)
            if not valid:
                return f"{self.name} must be a list of {self._elements()}, got {shown(list(value))}"
            problems = (text_problem(v) if self.stored else None for v in value)
            return next(
                (
                    f"{self.name}[{i}] must be text the database can store: {p}"
                    for i, p in enumerate(problems)
                    if p is not None
                ),
                None,
            )
        reasons = (
            _double_problem(f"{self.name}[{i}]", v, self.bounds) for i, v in enumerate(value)
        )
        return next((r for r in reasons if r is not None), None)

    def _elements(self) -> str:
        if self.kind == "double_list":
            return "doubles"
        return "non-empty strings" if self.non_empty else "strings"

    def _string_problem(self, value: object) -> str | None:
        if not isinstance(value, str):
            return f"{self.name} must be a string, got {shown(value)}"
        if self.choices and value not in self.choices:
            names = [repr(c) for c in self.choices]
            expected = " or ".join(names) if len(names) == 2 else f"one of {', '.join(names)}"
            return f"{self.name} must be {expected}, got {shown(value)}"
        if self.non_empty and not value:
            return f"{self.name} must be a non-empty string, got {shown(value)}"
        if self.stored and (problem := text_problem(value, NAME_LENGTH)) is not None:
            return f"{self.name} must be text the database can store: {problem}"
        return None


def _double_problem(name: str, value: object, bounds: Bounds | None) -> str | None:
    if isinstance(value, bool) or not isinstance(value, float):
        # YAML and ROS read 50 as an integer: say how to write the double.
        hint = (
            f" (write {value}.0)" if isinstance(value, int) and not isinstance(value, bool) else ""
        )
        return f"{name} must be a double, got {shown(value)}{hint}"
    if not math.isfinite(value):
        return f"{name} must be finite, got {shown(value)}"
    if bounds is not None and not bounds.contains(value):
        return f"{name} must be {bounds}, got {shown(value)}"
    return None


def _of(section: str, *parameters: ParameterEntry) -> tuple[ParameterEntry, ...]:
    """Node-specific parameters: the entries, under that node's section."""
    return tuple(replace(p, section=section) for p in parameters)


#: The keys under ``/**``, in the order the nodes declare them.
SHARED: tuple[ParameterEntry, ...] = (
    # --- CONTRACT keys: the station, the targets (parallel arrays), the database
    ParameterEntry(
        "lever_arm_gps1",
        "double_list",
        None,
        "T as seen from GPS antenna 1, deck frame [x bow, y up, z starboard], m.",
        length=3,
    ),
    ParameterEntry(
        "lever_arm_gps2",
        "double_list",
        None,
        "T as seen from GPS antenna 2, deck frame, m.",
        length=3,
    ),
    ParameterEntry(
        "target_ids",
        "string_list",
        None,
        "Cooperative target ids (parallel arrays).",
        non_empty=True,
        stored=True,
    ),
    ParameterEntry(
        "target_latitudes",
        "double_list",
        None,
        "Target latitudes, deg, WGS-84.",
        bounds=closed(-90.0, 90.0),
    ),
    ParameterEntry(
        "target_longitudes",
        "double_list",
        None,
        "Target longitudes, deg, WGS-84.",
        bounds=closed(-180.0, 180.0),
    ),
    ParameterEntry("target_heights", "double_list", None, "Target ellipsoidal heights, m."),
    ParameterEntry(
        "database_url",
        "string",
        None,
        "Regression database URL (sqlite:///file.db or postgresql+psycopg://...).",
        non_empty=True,
    ),
    # --- method thresholds (METHOD.md §4-10)
    ParameterEntry(
        "epsilon_roll",
        "double",
        0.02,
        "Eq. 8 selection threshold on |dAR|, |dER|.",
        bounds=Bounds(0.0, 1.0, low_open=True, high_open=True),
    ),
    ParameterEntry(
        "epsilon_pitch",
        "double",
        0.02,
        "Eq. 8 selection threshold on |dAP|, |dEP|.",
        bounds=Bounds(0.0, 1.0, low_open=True, high_open=True),
    ),
    ParameterEntry(
        "min_segment_samples",
        "integer",
        20,
        "Fewest samples per Eq. 8 segment.",
        bounds=closed(1, 1_000_000),
    ),
    ParameterEntry(
        "heading_estimator",
        "string",
        "mean",
        "ErrH estimator of Eq. 7.",
        choices=HEADING_ESTIMATORS,
    ),
    ParameterEntry(
        "refraction_coefficient",
        "double",
        0.0,
        "Refraction coefficient k (0 = off; about -1 to 1 near the sea surface).",
        bounds=closed(-1.0, 1.0),
    ),
    ParameterEntry(
        "agreement_tolerance_arcsec",
        "double",
        6.0,
        "Pre-mission agreement tolerance, ″.",
        bounds=above(0.0, 3600.0),
    ),
    ParameterEntry(
        "estimator",
        "string",
        "auto",
        "How a calibration is computed: 'auto' (what the geometry determines), "
        "'segmented' (the paper's Eq. 7-9 only) or 'joint'.",
        choices=ESTIMATORS,
    ),
    ParameterEntry(
        "max_estimate_sigma_arcsec",
        "double",
        3.0,
        "Largest standard error of a determined attitude error, ″; beyond it a calibration "
        "is refused.",
        bounds=above(0.0, 3600.0),
    ),
    ParameterEntry(
        "error_block_s",
        "double",
        30.0,
        "Window of possibly correlated residuals for the standard errors, s.",
        bounds=above(0.0, 86400.0),
    ),
    ParameterEntry(
        "theodolite_noise_arcsec",
        "double",
        2.0,
        "Random error of one theodolite azimuth/elevation reading, ″ (1σ).",
        bounds=closed(0.0, 3600.0),
    ),
    ParameterEntry(
        "attitude_noise_arcsec",
        "double_list",
        (1.0, 1.0, 2.0),
        "Random error of one attitude sample [roll, pitch, heading], ″ (1σ).",
        bounds=closed(0.0, 3600.0),
        length=3,
    ),
    ParameterEntry(
        "time_offset_s",
        "double",
        0.0,
        "Known clock offset, attitude stamp minus measurement epoch, s (applied before any "
        "estimate).",
        bounds=closed(-1.0, 1.0),
    ),
    ParameterEntry(
        "estimate_time_offset",
        "bool",
        True,
        "Estimate the clock offset with the attitude errors (from the ship's motion).",
    ),
    ParameterEntry(
        "max_time_offset_s",
        "double",
        0.05,
        "Largest |clock offset| accepted, s; beyond it a calibration is refused (clock fault).",
        bounds=above(0.0, 10.0),
    ),
    ParameterEntry(
        "max_time_offset_sigma_s",
        "double",
        0.0002,
        "Largest standard error of a determined clock offset, s; beyond it the offset is "
        "not applied.",
        bounds=above(0.0, 10.0),
    ),
    ParameterEntry(
        "motion_terms",
        "string",
        "auto",
        "Motion-correlated attitude-error terms a calibration may keep: 'auto' (the "
        "default candidates), 'none' (constants only) or the candidates, "
        "'<axis>:<regressor>' separated by commas.",
    ),
    ParameterEntry(
        "motion_min_gain",
        "double",
        0.01,
        "Least fall of the held-out residual RMS for a motion term to be kept (fraction).",
        bounds=Bounds(0.0, 1.0, high_open=True),
    ),
    ParameterEntry(
        "motion_max_terms",
        "integer",
        6,
        "Most motion terms a calibration keeps.",
        # At most every term there is: more can never apply.
        bounds=closed(0, len(MOTION_AXES) * len(MOTION_REGRESSORS)),
    ),
    ParameterEntry(
        "in_mission",
        "bool",
        True,
        "Measure the motion part of the attitude error in the mission itself (from the "
        "tracked object's smooth track), the calibration's terms as the prior.",
    ),
    ParameterEntry(
        "in_mission_terms",
        "string",
        "auto",
        "Terms a mission estimates: 'auto' (the calibration's and the wave-band terms) or "
        "'<axis>:<regressor>' separated by commas.",
    ),
    ParameterEntry(
        "in_mission_window_s",
        "double",
        20.0,
        "Trend window of the tracked object's direction, s (several wave periods).",
        bounds=closed(5.0, 600.0),
    ),
    ParameterEntry(
        "in_mission_forgetting_s",
        "double",
        180.0,
        "Forgetting time of the in-mission estimate, s (at least in_mission_window_s).",
        bounds=closed(10.0, 86400.0),
    ),
    ParameterEntry(
        "in_mission_prior_arcsec",
        "double",
        10.0,
        "How far a term may move from the calibration's, ″ of error at a working motion.",
        bounds=above(0.0, 3600.0),
    ),
    ParameterEntry(
        "in_mission_significance",
        "double",
        4.0,
        "Least fall of χ² (in σ) for the mission to free a term from the calibration's.",
        bounds=closed(1.0, 100.0),
    ),
)

FUSION_NODE: tuple[ParameterEntry, ...] = _of(
    "fusion_node",
    ParameterEntry(
        "attitude_source",
        "string",
        "attitude",
        "Attitude input: the ShipAttitude topic "
        "'attitude' or the REP-103 sensor_msgs/Imu topic 'imu'.",
        choices=ATTITUDE_SOURCES,
    ),
    ParameterEntry(
        "attitude_timeout",
        "double",
        0.5,
        "Attitude older than this (s) makes the state invalid.",
        bounds=closed(0.001, 60.0),
    ),
    ParameterEntry(
        "gps_timeout",
        "double",
        1.0,
        "An antenna silent longer than this (s) is out of use.",
        bounds=closed(0.01, 600.0),
    ),
    ParameterEntry(
        "acceleration_sigma",
        "double",
        0.5,
        "Ship acceleration noise of the T filter, m/s^2.",
        bounds=closed(1e-4, 100.0),
    ),
    ParameterEntry(
        "default_fix_sigma",
        "double",
        0.05,
        "Fix sigma (m) when NavSatFix has no covariance.",
        bounds=closed(1e-4, 1000.0),
    ),
    ParameterEntry(
        "attitude_buffer_s",
        "double",
        10.0,
        "Attitude history kept for interpolation, s.",
        bounds=closed(0.1, 600.0),
    ),
    ParameterEntry("station_frame_id", "string", "station", "frame_id of the published state."),
)

CALIBRATION_NODE: tuple[ParameterEntry, ...] = _of(
    "calibration_node",
    ParameterEntry(
        "attitude_source",
        "string",
        "attitude",
        "Attitude input: 'attitude' (ShipAttitude) or 'imu' (REP-103 sensor_msgs/Imu).",
        choices=ATTITUDE_SOURCES,
        read_only=True,
    ),
    ParameterEntry(
        "warm_up_s",
        "double",
        1800.0,
        "Settling time of the attitude system after power-on, s (the default of "
        "calibration/start; a request's own value >= 0 overrides it, 0 = no warm-up).",
        bounds=closed(0.0, 86400.0),
    ),
    ParameterEntry(
        "power_on_stamp",
        "double",
        0.0,
        "ROS time (s) the attitude system was powered on; 0 = when this node started.",
        bounds=closed(0.0, 1e10),
    ),
    ParameterEntry(
        "observation_s",
        "double",
        600.0,
        "Observation window of one attempt, s.",
        bounds=closed(1.0, 86400.0),
    ),
    ParameterEntry(
        "min_samples",
        "integer",
        200,
        "Target observations an attempt needs.",
        bounds=closed(1, 10_000_000),
    ),
    ParameterEntry(
        "retry_delay_s",
        "double",
        600.0,
        "Wait between attempts, s.",
        bounds=closed(0.0, 86400.0),
    ),
    ParameterEntry(
        "max_attempts",
        "integer",
        3,
        "Attempts before the Eq. 15 blend.",
        bounds=closed(1, 100),
    ),
    ParameterEntry(
        "require_extrapolation",
        "bool",
        False,
        "Fail an attempt that cannot be checked "
        "against the extrapolation (fewer than 3 Ks stored) instead of accepting it.",
    ),
    ParameterEntry(
        "mission_start_stamp",
        "double",
        0.0,
        "ROS time (s) of the mission start: the procedure finalizes by then (0 = no deadline).",
        bounds=closed(0.0, 1e10),
    ),
    ParameterEntry(
        "campaign",
        "string",
        "pre_mission",
        "Database campaign of the records.",
        non_empty=True,
        stored=True,
    ),
    ParameterEntry(
        "run",
        "string",
        "",
        "Database run of the records ('' = the calibration id).",
        stored=True,
    ),
    ParameterEntry("ship_id", "string", "", "Ship id stored with the records.", stored=True),
    ParameterEntry(
        "device_id", "string", "", "Theodolite id stored with the records.", stored=True
    ),
    ParameterEntry(
        "tick_period_s",
        "double",
        1.0,
        "Period of the procedure's clock ticks, s.",
        bounds=closed(0.01, 60.0),
        read_only=True,
    ),
)

COMPENSATION_NODE: tuple[ParameterEntry, ...] = _of(
    "compensation_node",
    ParameterEntry(
        "method",
        "string",
        "linearized",
        "Compensation: Eq. 6/16 'linearized' or 'exact' (recomputed with the corrected attitude).",
        choices=("linearized", "exact"),
    ),
    ParameterEntry(
        "max_wait_s",
        "double",
        1.0,
        "Longest wait (s, wall clock) for attitude newer than a "
        "measurement before answering it anyway.",
        bounds=closed(0.0, 10.0),
    ),
    ParameterEntry(
        "max_extrapolation_s",
        "double",
        0.0,
        "Answer a measurement newer than the latest attitude at once, extrapolating the "
        "attitude up to this far (s; 0 = wait for the attitude sample after it).",
        bounds=closed(0.0, 0.1),
    ),
    ParameterEntry(
        "rate_filter",
        "string",
        "causal",
        "Attitude rates and accelerations for motion terms in them: 'causal' (a one-sided fit "
        "up to the attitude sample after the measurement: no wait) or 'centred' (the offline "
        "fit: waits 0.3 s of attitude after each measurement).",
        choices=RATE_FILTERS,
    ),
    ParameterEntry(
        "max_attitude_gap",
        "double",
        0.2,
        "Longest attitude gap interpolated across, s.",
        bounds=closed(0.001, 10.0),
    ),
    ParameterEntry(
        "attitude_buffer_s",
        "double",
        10.0,
        "Attitude history kept, s.",
        bounds=closed(0.5, 600.0),
    ),
    ParameterEntry(
        "deck_frame_id",
        "string",
        "deck",
        "Required frame_id of theodolite/angles ('' = any).",
    ),
    ParameterEntry("station_frame_id", "string", "station", "frame_id of theodolite/compensated."),
    ParameterEntry(
        "input_queue_depth",
        "integer",
        5000,  # nodes.qos.THEODOLITE_DEPTH: 5 s at 1 kHz
        "Depth of the best-effort theodolite input "
        "queue (sensor-data QoS with a deeper history for kHz rates).",
        bounds=closed(1, 100000),
        read_only=True,
    ),
    ParameterEntry(
        "load_calibration_from_database",
        "bool",
        True,
        "At start-up, use the database's result in force until calibration/result brings one.",
        read_only=True,
    ),
    ParameterEntry(
        "store_mission_terms",
        "bool",
        True,
        "Store the in-mission motion terms in the database (database_url) as 'in_mission' records.",
    ),
    ParameterEntry(
        "mission_record_interval_s",
        "double",
        3600.0,
        "Store the in-mission motion terms in the database this often, s (0: only when the "
        "calibration changes and at shutdown).",
        bounds=closed(0.0, 86400.0),
    ),
)

#: Each node's own parameters, by node name (its section of the parameter file).
NODES: dict[str, tuple[ParameterEntry, ...]] = {
    "fusion_node": FUSION_NODE,
    "calibration_node": CALIBRATION_NODE,
    "compensation_node": COMPENSATION_NODE,
}
