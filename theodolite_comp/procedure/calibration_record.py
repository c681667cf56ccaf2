"""One calibration outcome and the conditions it was measured in.

`CalibrationRecord` carries the fields of `CalibrationResult` (CONTRACT.md)
under the same names, plus what the regression database keeps about it
(METHOD.md §6): the stamp, the standard errors, the four segment estimates of
Eq. 8 with their sample counts, the heading estimator and the `Conditions`
(sea state Ks of Eq. 13, swing amplitudes and period, power-on duration,
source, ship and device).

Unknown values:

* a plain ``float`` field (the CONTRACT ones) that is unknown is NaN: the
  error estimates of a ``"failed"`` attempt, the residual RMS when it was not
  computed, the fusion weights or Ks when there was no observation. The error
  estimates of any other decision must be finite.
* an optional field (``float | None``, ``int | None``) that is unknown is
  ``None``; it is never NaN.

In JSON (`to_json_dict`) NaN is written as ``null``, since JSON has no NaN;
``null`` in a plain float field reads back as NaN. Records compare equal
when every field is equal, NaN counting as equal to NaN.
"""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any, Final, Literal, TypeVar, cast, get_args, get_type_hints

from theodolite_comp.errors import InputError
from theodolite_comp.method.covariance import ParameterCovariance
from theodolite_comp.method.motion_terms import MotionModel
from theodolite_comp.stored_text import NAME_LENGTH, text_problem

T = TypeVar("T")

Decision = Literal["accepted", "blended", "extrapolated", "failed", "in_mission"]
"""How a calibration was decided (CONTRACT.md; METHOD.md §7); "in_mission": the motion
terms a mission measured itself (METHOD.md §10), the constants the calibration's (never
in force, never in Eq. 14's constants)."""

HeadingEstimator = Literal["mean", "rms"]
"""ErrH from the azimuth residuals: their mean (METHOD.md §4) or the paper's RMS."""

Source = Literal["swing_table", "pre_mission", "mission"]
"""Where the data of a calibration came from (METHOD.md §6)."""

DECISIONS: Final[tuple[Decision, ...]] = get_args(Decision)
IN_FORCE_DECISIONS: Final[tuple[Decision, ...]] = ("accepted", "blended", "extrapolated")
HEADING_ESTIMATORS: Final[tuple[HeadingEstimator, ...]] = get_args(HeadingEstimator)
SOURCES: Final[tuple[Source, ...]] = get_args(Source)

SEGMENTS: Final[tuple[str, ...]] = (
    "pitch_from_azimuth",
    "roll_from_azimuth",
    "pitch_from_elevation",
    "roll_from_elevation",
)
"""The four single-parameter regressions of Eq. 8, as field-name suffixes."""

#: Largest count and stamp the database's columns hold (PostgreSQL INTEGER and BIGINT).
_INT_LIMITS: Final[dict[str, int]] = {"stamp_ns": 2**63 - 1}
_COUNT_LIMIT: Final = 2**31 - 1

# Field kinds drive validation, JSON and CSV parsing alike.
_Kind = Literal[
    "str",
    "float",
    "opt_float",
    "int",
    "opt_int",
    "decision",
    "estimator",
    "source",
    "covariance",
    "motion",
    "counts",
]


#: The kind of each field type a record declares (its annotation).
_KIND_OF_TYPE: Final[tuple[tuple[object, _Kind], ...]] = (
    (str, "str"),
    (float, "float"),
    (float | None, "opt_float"),
    (int, "int"),
    (int | None, "opt_int"),
    (Decision, "decision"),
    (HeadingEstimator, "estimator"),
    (Source, "source"),
    (ParameterCovariance | None, "covariance"),
    (MotionModel | None, "motion"),
    (dict[str, int], "counts"),
)


def _check_float(owner: str, name: str, value: object) -> float:
    """A real number (int or float, not bool) as float, else InputError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(f"{owner}.{name}: expected a number, got {value!r}")
    try:
        result = float(value)
    except OverflowError:
        raise InputError(f"{owner}.{name}: must be a finite number, got a larger one") from None
    if math.isinf(result):
        raise InputError(f"{owner}.{name}: must not be infinite, got {result}")
    return result


def _check_int(owner: str, name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputError(f"{owner}.{name}: expected an integer, got {value!r}")
    return int(value)


def _check_str(owner: str, name: str, value: object, max_length: int | None = None) -> str:
    """A string both database backends can store (`stored_text`), else InputError."""
    if not isinstance(value, str):
        raise InputError(f"{owner}.{name}: expected a string, got {value!r}")
    problem = text_problem(value, max_length)
    if problem is not None:
        raise InputError(f"{owner}.{name}: {problem}")
    return value


def _nan_key(value: object) -> object:
    """Value for equality and hashing: NaN equals NaN; a dict by its items."""
    if isinstance(value, float) and math.isnan(value):
        return ("<nan>",)
    if isinstance(value, Mapping):
        return tuple(sorted(value.items()))
    return value


def _check_counts(owner: str, name: str, value: object) -> dict[str, int]:
    """A mapping of reasons (str) to counts (int >= 0), as a plain dict."""
    if not isinstance(value, Mapping):
        raise InputError(f"{owner}.{name}: expected an object of reason: count, got {value!r}")
    out: dict[str, int] = {}
    for key, count in value.items():
        if not isinstance(key, str):
            raise InputError(f"{owner}.{name}: expected text keys, got {key!r}")
        _check_str(owner, f"{name} key {key!r}", key)
        number = _check_int(owner, f"{name}[{key!r}]", count)
        if number < 0:
            raise InputError(f"{owner}.{name}[{key!r}]: must be >= 0, got {number}")
        out[key] = number
    return out


@dataclass(frozen=True, eq=False)
class Conditions:
    """The conditions a calibration was measured in (METHOD.md §6).

    Attributes:
        ks: sea-state parameter Ks of Eq. 13 (degrees), None when unknown.
        swing_roll_deg: S_R, largest roll swing amplitude of the segment (deg),
            as defined in `theodolite_comp.method.sea_state`.
        swing_pitch_deg: S_P, the same for pitch (deg).
        swing_period_s: T_per, swing period (s), > 0.
        power_on_s: time since the attitude system was powered on (s).
        source: "swing_table", "pre_mission" or "mission".
        ship_id: the ship ("" when not given).
        device_id: the theodolite ("" when not given).
        sea_state: the observed sea state 1-5, None when not given.
        heading_deg: the ship's mean heading over the data, deg in [0, 360), None
            when not recorded.
        speed_mps: the ship's mean speed over ground, m/s, None when not recorded.
    """

    ks: float | None = None
    swing_roll_deg: float | None = None
    swing_pitch_deg: float | None = None
    swing_period_s: float | None = None
    power_on_s: float | None = None
    source: Source = "pre_mission"
    ship_id: str = ""
    device_id: str = ""
    sea_state: int | None = None
    heading_deg: float | None = None
    speed_mps: float | None = None

    def __post_init__(self) -> None:
        for name in ("ks", "swing_roll_deg", "swing_pitch_deg", "power_on_s", "speed_mps"):
            self._set_optional_float(name, minimum=0.0, strict=False)
        self._set_optional_float("heading_deg", minimum=0.0, strict=False)
        if self.heading_deg is not None and self.heading_deg >= 360.0:
            raise InputError(f"Conditions.heading_deg: must be in [0, 360), got {self.heading_deg}")
        self._set_optional_float("swing_period_s", minimum=0.0, strict=True)
        if self.source not in SOURCES:
            raise InputError(
                f"Conditions.source: expected one of {', '.join(SOURCES)}, got {self.source!r}"
            )
        _check_str("Conditions", "ship_id", self.ship_id, NAME_LENGTH)
        _check_str("Conditions", "device_id", self.device_id, NAME_LENGTH)
        if self.sea_state is not None:
            level = _check_int("Conditions", "sea_state", self.sea_state)
            if not 1 <= level <= 5:
                raise InputError(f"Conditions.sea_state: expected 1-5 or None, got {level}")
            object.__setattr__(self, "sea_state", level)

    def _set_optional_float(self, name: str, *, minimum: float, strict: bool) -> None:
        value = getattr(self, name)
        if value is None:
            return
        number = _check_float("Conditions", name, value)
        if math.isnan(number):
            raise InputError(f"Conditions.{name}: NaN is not allowed, use None for unknown")
        if number < minimum or (strict and number == minimum):
            relation = ">" if strict else ">="
            raise InputError(f"Conditions.{name}: must be {relation} {minimum}, got {number}")
        object.__setattr__(self, name, number)

    def _key(self) -> tuple[object, ...]:
        return tuple(getattr(self, f.name) for f in fields(self))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Conditions):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def to_json_dict(self) -> dict[str, object]:
        """The conditions as a JSON-ready dict (None stays None)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_json_dict(cls, data: Mapping[str, object], *, where: str = "conditions") -> Conditions:
        """Conditions from a dict as written by `to_json_dict`.

        Raises:
            InputError: a field is missing or of the wrong type; the message
                names it (prefixed with ``where``).
        """
        if not isinstance(data, Mapping):
            raise InputError(f"field '{where}': expected an object, got {data!r}")
        values = {
            name: _parse_json(f"{where}.{name}", kind, data, name)
            for name, kind in CONDITION_FIELD_KINDS.items()
        }
        try:
            return cls(**values)  # type: ignore[arg-type]
        except InputError as exc:
            raise InputError(f"field '{where}': {exc}") from None


@dataclass(frozen=True, kw_only=True)
class EstimateDetails:
    """What a regression knows beyond the three errors (shared by record and estimate).

    Attributes:
        heading_estimator: "mean" (METHOD.md §4) or "rms" (the paper's).
        err_*_se: standard errors (rad) of the error estimates.
        fusion_*_se: standard errors of ∂R, ∂P.
        err_*_from_*: the Eq. 8 segment estimates (rad), None when not estimated.
        samples_*_from_*: the samples selected for each segment.
        estimator: which estimator gave each parameter
            (:attr:`theodolite_comp.method.estimator_choice.AttitudeEstimate.estimator`):
            "segmented", "joint", or e.g. "roll=segmented pitch=one-sided:E heading=segmented";
            "" when not estimated (an extrapolation, a failure).
        condition_number: of the Eq. 6 design of the data, None when unknown.
        covariance: of the estimated parameters, None when unknown.
        time_offset: clock offset in force, attitude stamp minus measurement
            epoch, s (CONTRACT; applied as attitude(t + time_offset)); 0 when
            neither known nor estimated.
        time_offset_stddev: its standard error, s; NaN when not estimated.
        excluded: "topic: reason" → samples not used (the sample rule of
            `sample_validation`, unknown targets, no attitude ...).
        motion: the motion terms of the attitude error (M1) with their
            coefficients, centres and reference; None: the constants only.
        motion_selection: the selection's verdict on every candidate term, one
            line each ("" when no selection was made).
    """

    heading_estimator: HeadingEstimator = "mean"
    # Three fields, not one AttitudeErrors: the record's (CONTRACT.md) names, each may be unknown.
    err_roll_stddev: float | None = None
    err_pitch_stddev: float | None = None
    err_heading_stddev: float | None = None
    fusion_roll_stddev: float | None = None
    fusion_pitch_stddev: float | None = None
    err_pitch_from_azimuth: float | None = None
    err_roll_from_azimuth: float | None = None
    err_pitch_from_elevation: float | None = None
    err_roll_from_elevation: float | None = None
    samples_pitch_from_azimuth: int = 0
    samples_roll_from_azimuth: int = 0
    samples_pitch_from_elevation: int = 0
    samples_roll_from_elevation: int = 0
    estimator: str = ""
    condition_number: float | None = None
    covariance: ParameterCovariance | None = None
    time_offset: float = 0.0
    time_offset_stddev: float = math.nan
    excluded: dict[str, int] = field(default_factory=dict)
    motion: MotionModel | None = None
    motion_selection: str = ""


@dataclass(frozen=True, eq=False)
class CalibrationRecord(EstimateDetails):
    """The outcome of one calibration attempt, as CONTRACT.md's CalibrationResult.

    Angles are radians. `err_roll`, `err_pitch`, `err_heading` are ErrR,
    ErrP, ErrH (Eq. 9); the segment estimates are Eq. 8's ErrP_A, ErrR_A,
    ErrP_E, ErrR_E, None when that segment was not estimated.

    Attributes:
        calibration_id: unique id (non-empty, at most 128 characters).
        decision: "accepted", "blended" (Eq. 15), "extrapolated" or "failed".
        err_roll, err_pitch, err_heading: the attitude errors (rad); finite
            unless the decision is "failed".
        fusion_roll, fusion_pitch: ∂R, ∂P of Eq. 9 in [0, 1], NaN if unknown.
        sea_state_ks: Ks (Eq. 13), equal to ``conditions.ks`` (NaN if None).
        rms_azimuth_before ... rms_elevation_after: residual RMS (rad) before
            and after compensation, NaN if not computed.
        samples: number of observations used.
        message: human-readable reason; never empty for "failed".
        stamp_ns: when the calibration was made, UTC, ns since the epoch.
        conditions: the measurement conditions.
        heading_estimator: "mean" (METHOD.md §4) or "rms" (the paper's).
        err_*_se: standard errors (rad) of the error estimates.
        fusion_*_se: standard errors of ∂R, ∂P.
        err_*_from_*: the Eq. 8 segment estimates (rad).
        samples_*_from_*: the samples selected for each segment.
        estimator, condition_number, covariance: see `EstimateDetails`.
    """

    calibration_id: str
    decision: Decision
    # Three fields, not one AttitudeErrors: CONTRACT.md's CalibrationResult names, serialised
    # field by field.
    err_roll: float
    err_pitch: float
    err_heading: float
    fusion_roll: float
    fusion_pitch: float
    sea_state_ks: float
    rms_azimuth_before: float
    rms_elevation_before: float
    rms_azimuth_after: float
    rms_elevation_after: float
    samples: int
    message: str
    stamp_ns: int
    conditions: Conditions

    def __post_init__(self) -> None:
        self._validate_identity()
        self._validate_estimates()
        self._validate_conditions()
        self._validate_extras()

    def _validate_identity(self) -> None:
        owner = "CalibrationRecord"
        cid = _check_str(owner, "calibration_id", self.calibration_id, NAME_LENGTH)
        if not cid.strip():
            raise InputError(
                f"{owner}.calibration_id: expected 1-{NAME_LENGTH} characters, got {cid!r}"
            )
        if self.decision not in DECISIONS:
            raise InputError(
                f"{owner}.decision: expected one of {', '.join(DECISIONS)}, got {self.decision!r}"
            )
        message = _check_str(owner, "message", self.message)
        if self.decision == "failed" and not message.strip():
            raise InputError(f"{owner}.message: must give the reason for decision 'failed'")
        self._set_count("stamp_ns")
        self._set_count("samples")

    def _validate_estimates(self) -> None:
        owner = "CalibrationRecord"
        failed = self.decision == "failed"
        for name in ("err_roll", "err_pitch", "err_heading"):
            value = self._set_float(name)
            if math.isnan(value) and not failed:
                raise InputError(
                    f"{owner}.{name}: must be finite for decision {self.decision!r}, got NaN"
                )
        for name in ("fusion_roll", "fusion_pitch"):
            value = self._set_float(name)
            if not (math.isnan(value) or 0.0 <= value <= 1.0):
                raise InputError(f"{owner}.{name}: must be in [0, 1] or NaN, got {value}")
        for name in (
            "sea_state_ks",
            "rms_azimuth_before",
            "rms_elevation_before",
            "rms_azimuth_after",
            "rms_elevation_after",
        ):
            value = self._set_float(name)
            if value < 0.0:
                raise InputError(f"{owner}.{name}: must be >= 0 or NaN, got {value}")

    def _validate_conditions(self) -> None:
        owner = "CalibrationRecord"
        if not isinstance(self.conditions, Conditions):
            raise InputError(f"{owner}.conditions: expected Conditions, got {self.conditions!r}")
        ks_known = self.conditions.ks
        if ks_known is None:
            if not math.isnan(self.sea_state_ks):
                raise InputError(
                    f"{owner}.sea_state_ks: is {self.sea_state_ks} but conditions.ks is None"
                )
        elif self.sea_state_ks != ks_known:
            raise InputError(
                f"{owner}.sea_state_ks: {self.sea_state_ks} differs from conditions.ks {ks_known}"
            )

    def _validate_extras(self) -> None:
        owner = "CalibrationRecord"
        if self.heading_estimator not in HEADING_ESTIMATORS:
            raise InputError(
                f"{owner}.heading_estimator: expected 'mean' or 'rms', "
                f"got {self.heading_estimator!r}"
            )
        for name in (
            "err_roll_stddev",
            "err_pitch_stddev",
            "err_heading_stddev",
            "fusion_roll_stddev",
            "fusion_pitch_stddev",
        ):
            self._set_optional_float(name, nonnegative=True)
        for segment in SEGMENTS:
            self._set_optional_float(f"err_{segment}", nonnegative=False)
            self._set_count(f"samples_{segment}")
        _check_str(owner, "estimator", self.estimator, NAME_LENGTH)
        self._set_optional_float("condition_number", nonnegative=True)
        if not math.isfinite(self._set_float("time_offset")):
            raise InputError(f"{owner}.time_offset: must be finite (0 when unknown)")
        if self._set_float("time_offset_stddev") < 0.0:
            raise InputError(f"{owner}.time_offset_stddev: must be >= 0 or NaN")
        if self.covariance is not None and not isinstance(self.covariance, ParameterCovariance):
            raise InputError(
                f"{owner}.covariance: expected a ParameterCovariance or None, "
                f"got {self.covariance!r}"
            )
        object.__setattr__(self, "excluded", _check_counts(owner, "excluded", self.excluded))
        if self.motion is not None and not isinstance(self.motion, MotionModel):
            raise InputError(f"{owner}.motion: expected a MotionModel or None, got {self.motion!r}")
        if self.motion is not None and not self.motion.terms:
            object.__setattr__(self, "motion", None)
        _check_str(owner, "motion_selection", self.motion_selection)

    def _set_float(self, name: str) -> float:
        value = _check_float("CalibrationRecord", name, getattr(self, name))
        object.__setattr__(self, name, value)
        return value

    def _set_optional_float(self, name: str, *, nonnegative: bool) -> None:
        raw = getattr(self, name)
        if raw is None:
            return
        value = _check_float("CalibrationRecord", name, raw)
        if math.isnan(value):
            raise InputError(f"CalibrationRecord.{name}: NaN is not allowed, use None")
        if nonnegative and value < 0.0:
            raise InputError(f"CalibrationRecord.{name}: must be >= 0, got {value}")
        object.__setattr__(self, name, value)

    def _set_count(self, name: str) -> None:
        value = _check_int("CalibrationRecord", name, getattr(self, name))
        largest = _INT_LIMITS.get(name, _COUNT_LIMIT)
        if not 0 <= value <= largest:
            shown = value if abs(value) < 10**30 else f"an integer of {len(str(abs(value)))} digits"
            raise InputError(f"CalibrationRecord.{name}: must be in [0, {largest}], got {shown}")
        object.__setattr__(self, name, value)

    def _key(self) -> tuple[object, ...]:
        return tuple(_nan_key(getattr(self, f.name)) for f in fields(self))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CalibrationRecord):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    @property
    def in_force(self) -> bool:
        """True when this result may be used to compensate (not "failed")."""
        return self.decision in IN_FORCE_DECISIONS

    def to_json_dict(self) -> dict[str, object]:
        """The record as a JSON-ready dict.

        The CalibrationResult fields sit at the top level under their CONTRACT
        names, the extras beside them, the conditions under ``"conditions"``.
        NaN becomes None (JSON ``null``).
        """
        out: dict[str, object] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "conditions":
                out[f.name] = cast(Conditions, value).to_json_dict()
            elif isinstance(value, ParameterCovariance | MotionModel):
                out[f.name] = value.to_json_dict()
            elif isinstance(value, dict):
                out[f.name] = dict(value)
            elif isinstance(value, float) and math.isnan(value):
                out[f.name] = None
            else:
                out[f.name] = value
        return out

    @classmethod
    def from_json_dict(cls, data: Mapping[str, object]) -> CalibrationRecord:
        """A record from a dict as written by `to_json_dict`; unknown keys are ignored.

        Raises:
            InputError: a field is missing, of the wrong type or out of range;
                the message names the field.
        """
        if not isinstance(data, Mapping):
            raise InputError(f"a calibration result must be a JSON object, got {data!r}")
        data = current_names(data)
        values: dict[str, object] = {
            name: _parse_json(name, kind, data, name) for name, kind in RECORD_FIELD_KINDS.items()
        }
        if "conditions" not in data:
            raise InputError("field 'conditions' is missing")
        values["conditions"] = Conditions.from_json_dict(
            cast(Mapping[str, object], data["conditions"])
        )
        try:
            return cls(**values)  # type: ignore[arg-type]
        except InputError as exc:
            raise InputError(f"field '{_field_of(exc)}': {exc}") from None

    def to_flat_dict(self) -> dict[str, object]:
        """The record as one flat row, keys in `FLAT_FIELDS` order; NaN stays NaN.

        The conditions come last, as ``conditions.<name>``; `excluded` is JSON text.
        """
        out: dict[str, object] = {name: getattr(self, name) for name in RECORD_FIELD_KINDS}
        if self.covariance is not None:
            out["covariance"] = json.dumps(self.covariance.to_json_dict())
        out["motion"] = "" if self.motion is None else json.dumps(self.motion.to_json_dict())
        out["excluded"] = json.dumps(self.excluded)
        for key, inner in self.conditions.to_json_dict().items():
            out[f"conditions.{key}"] = inner
        return out

    @classmethod
    def from_text_row(cls, row: Mapping[str, str | None]) -> CalibrationRecord:
        """A record from a flat row of strings (CSV), keys as in `to_flat_dict`.

        Empty text is None for optional fields and NaN for plain float fields.

        Raises:
            InputError: naming the field that is missing or malformed.
        """
        row = current_names(row)
        values: dict[str, object] = {
            name: _parse_text(name, kind, row) for name, kind in RECORD_FIELD_KINDS.items()
        }
        cond = {
            name: _parse_text(f"conditions.{name}", kind, row)
            for name, kind in CONDITION_FIELD_KINDS.items()
        }
        try:
            values["conditions"] = Conditions(**cond)  # type: ignore[arg-type]
            return cls(**values)  # type: ignore[arg-type]
        except InputError as exc:
            raise InputError(f"field '{_field_of(exc)}': {exc}") from None


def _field_of(exc: InputError) -> str:
    """The field named by a validation message 'Owner.field: ...'."""
    head = str(exc).split(":", 1)[0]
    owner, _, name = head.partition(".")
    return f"conditions.{name}" if owner == "Conditions" else name or head


def _field_kinds(owner: type) -> dict[str, _Kind]:
    """Each field of a record class (but ``conditions``) with its kind, read from its annotation.

    The annotations are the one declaration of a field's type; validation, JSON
    and CSV parsing read the kind from here. The class's own fields come before
    the inherited ones, so that the CSV header starts with CalibrationResult's.
    """
    hints = get_type_hints(owner)
    names = [f.name for f in fields(owner) if f.name != "conditions"]
    own = [n for n in vars(owner).get("__annotations__", {}) if n in names]
    kinds: dict[str, _Kind] = {}
    for name in own + [n for n in names if n not in own]:
        kind = next((k for t, k in _KIND_OF_TYPE if hints[name] == t), None)
        if kind is None:
            msg = f"{owner.__name__}.{name}: no field kind for {hints[name]!r}"
            raise TypeError(msg)
        kinds[name] = kind
    return kinds


RECORD_FIELD_KINDS: Final[dict[str, _Kind]] = _field_kinds(CalibrationRecord)
"""Every CalibrationRecord field except ``conditions``, with its kind."""

#: Fields renamed since: an export written under the old name reads as the new one.
RENAMED_FIELDS: Final[dict[str, str]] = {
    "err_roll_se": "err_roll_stddev",
    "err_pitch_se": "err_pitch_stddev",
    "err_heading_se": "err_heading_stddev",
    "fusion_roll_se": "fusion_roll_stddev",
    "fusion_pitch_se": "fusion_pitch_stddev",
}


def current_names(data: Mapping[str, T]) -> dict[str, T]:
    """``data`` with fields under an earlier name (`RENAMED_FIELDS`) under today's."""
    return {RENAMED_FIELDS.get(key, key): value for key, value in data.items()}


#: Fields added after the first schema: a JSON or CSV export without them reads as unknown
#: (``excluded``, of kind "counts", reads as empty).
LATER_FIELDS: Final[dict[str, object]] = {
    "estimator": "",
    "condition_number": None,
    "covariance": None,
    "time_offset": 0.0,
    "time_offset_stddev": math.nan,
    "motion": None,
    "motion_selection": "",
    "conditions.heading_deg": None,
    "conditions.speed_mps": None,
}

OPTIONAL_FIELDS: Final[tuple[str, ...]] = ("excluded", *LATER_FIELDS)
"""Fields that results written before them lack: absent on reading means unknown or empty."""

CONDITION_FIELD_KINDS: Final[dict[str, _Kind]] = _field_kinds(Conditions)

FLAT_FIELDS: Final[tuple[str, ...]] = (
    *RECORD_FIELD_KINDS,
    *(f"conditions.{name}" for name in CONDITION_FIELD_KINDS),
)
"""The columns of `CalibrationRecord.to_flat_dict`, in order (CSV header)."""


def _parse_json(label: str, kind: _Kind, data: Mapping[str, object], key: str) -> object:
    if kind == "counts":
        return _parse_counts(label, data.get(key, {}))
    if key not in data and label in LATER_FIELDS:
        return LATER_FIELDS[label]
    if kind == "covariance":
        return _parse_covariance(label, data[key])
    if kind == "motion":
        return _parse_motion(label, data[key])
    return _json_value(label, kind, data, key)


def _json_value(label: str, kind: _Kind, data: Mapping[str, object], key: str) -> object:
    if key not in data:
        raise InputError(f"field '{label}' is missing")
    value = data[key]
    if kind == "float":
        if value is None:
            return math.nan
        return _typed_number(label, value, integer=False)
    if kind == "opt_float":
        return None if value is None else _typed_number(label, value, integer=False)
    if kind == "int":
        return _typed_number(label, value, integer=True)
    if kind == "opt_int":
        return None if value is None else _typed_number(label, value, integer=True)
    if not isinstance(value, str):
        raise InputError(f"field '{label}': expected a string, got {value!r}")
    return value


def _typed_number(label: str, value: object, *, integer: bool) -> object:
    if isinstance(value, bool):
        raise InputError(f"field '{label}': expected a number, got {value!r}")
    if integer:
        if not isinstance(value, int):
            raise InputError(f"field '{label}': expected an integer, got {value!r}")
        return value
    if not isinstance(value, int | float):
        raise InputError(f"field '{label}': expected a number, got {value!r}")
    try:
        return float(value)
    except OverflowError:
        raise InputError(f"field '{label}': expected a finite number, got a larger one") from None


def _parse_json_object(
    label: str, value: object, of: Callable[[Mapping[str, object]], T]
) -> T | None:
    """A field holding a JSON object (or its text): None when empty, else ``of`` it."""
    if value is None or value == "":
        return None
    if isinstance(value, str):
        value = json_text(f"field '{label}'", value)
    if not isinstance(value, Mapping):
        raise InputError(f"field '{label}': expected an object, got {value!r}")
    try:
        return of(value)
    except InputError as exc:
        raise InputError(f"field '{label}': {exc}") from None


def json_text(where: str, text: str) -> Any:
    """The JSON of a text cell or column, or InputError starting with ``where`` (JSON nested
    too deeply and integers of over 4300 digits included, which json raises otherwise)."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{where}: not JSON ({exc.msg})") from None
    except RecursionError:
        raise InputError(f"{where}: JSON nested too deeply to read") from None
    except ValueError as exc:
        raise InputError(f"{where}: not JSON ({exc})") from None


def _parse_covariance(label: str, value: object) -> ParameterCovariance | None:
    return _parse_json_object(label, value, ParameterCovariance.from_json_dict)


def _parse_motion(label: str, value: object) -> MotionModel | None:
    return _parse_json_object(label, value, MotionModel.from_json_dict)


def _parse_counts(label: str, value: object) -> dict[str, int]:
    if value is None:
        return {}
    try:
        return _check_counts("CalibrationRecord", label, value)
    except InputError as exc:
        raise InputError(f"field '{label}': {exc}") from None


def _parse_text(label: str, kind: _Kind, row: Mapping[str, str | None]) -> object:
    if kind == "counts":
        cell = (row.get(label) or "").strip()
        return _parse_counts(label, json_text(f"field '{label}'", cell) if cell else {})
    if label not in row and label in LATER_FIELDS:
        return LATER_FIELDS[label]
    if kind == "covariance":
        return _parse_covariance(label, row[label])
    if kind == "motion":
        return _parse_motion(label, row[label])
    return _text_value(label, kind, row)


def _text_value(label: str, kind: _Kind, row: Mapping[str, str | None]) -> object:
    if label not in row:
        raise InputError(f"field '{label}' is missing")
    text = row[label]
    text = "" if text is None else text
    if kind in ("str", "decision", "estimator", "source"):
        return text
    stripped = text.strip()
    if not stripped:
        if kind == "float":
            return math.nan
        if kind in ("opt_float", "opt_int"):
            return None
        raise InputError(f"field '{label}': expected an integer, got an empty value")
    try:
        if kind in ("int", "opt_int"):
            return int(stripped)
        return float(stripped)
    except ValueError:
        expected = "an integer" if kind in ("int", "opt_int") else "a number"
        raise InputError(f"field '{label}': expected {expected}, got {text!r}") from None
