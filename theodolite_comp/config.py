"""The parameter file shared by the nodes and the command line (CONTRACT.md, "Configuration").

A ROS 2 parameter file: ``node_name: ros__parameters: {...}``, with ``/**`` for
keys every node shares. The command line reads the ``/**`` section (plus one
node's section when asked), with the same typing rules as ROS 2 parameters:
a double must be written as a double (``50.0``, not ``50``), lists are of one
type. A bad file is refused with the file, the key and what was expected.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from theodolite_comp.errors import ConfigError

SHARED_SECTION = "/**"

#: The estimator choices (theodolite_comp.method.estimator_choice.ESTIMATORS).
ESTIMATORS: tuple[str, ...] = ("auto", "segmented", "joint")


@dataclass(frozen=True)
class Target:
    """A cooperative target surveyed in WGS-84."""

    target_id: str
    latitude: float  # deg
    longitude: float  # deg
    height: float  # m, ellipsoidal


@dataclass(frozen=True)
class Settings:
    """The validated shared parameters (METHOD.md thresholds with their defaults)."""

    lever_arm_gps1: tuple[float, float, float]  # m, deck frame: T as seen from antenna 1
    lever_arm_gps2: tuple[float, float, float]
    targets: tuple[Target, ...]
    database_url: str
    epsilon_roll: float = 0.02
    epsilon_pitch: float = 0.02
    min_segment_samples: int = 20
    heading_estimator: str = "mean"
    refraction_coefficient: float = 0.0
    agreement_tolerance_arcsec: float = 6.0
    estimator: str = "auto"
    max_estimate_sigma_arcsec: float = 3.0
    error_block_s: float = 30.0
    theodolite_noise_arcsec: float = 2.0
    attitude_noise_arcsec: tuple[float, float, float] = (1.0, 1.0, 2.0)
    time_offset_s: float = 0.0
    estimate_time_offset: bool = True
    max_time_offset_s: float = 0.05
    max_time_offset_sigma_s: float = 0.0002
    motion_terms: str = "auto"
    motion_min_gain: float = 0.01
    motion_max_terms: int = 6
    in_mission: bool = True
    in_mission_terms: str = "auto"
    in_mission_window_s: float = 20.0
    in_mission_forgetting_s: float = 180.0
    in_mission_prior_arcsec: float = 10.0
    in_mission_significance: float = 4.0
    source: str = "<parameters>"
    #: Every parameter of the merged sections, including ones not modelled above.
    parameters: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def target(self, target_id: str) -> Target:
        """The target of that id; ConfigError when the file does not define it."""
        for target in self.targets:
            if target.target_id == target_id:
                return target
        msg = f"{self.source}: no target {target_id!r} (targets: {', '.join(self.target_ids)})"
        raise ConfigError(msg)

    @property
    def target_ids(self) -> tuple[str, ...]:
        return tuple(t.target_id for t in self.targets)


def load_parameters(path: Path | str, node_name: str | None = None) -> dict[str, Any]:
    """The ``/**`` parameters of a ROS 2 parameter file, overlaid by `node_name`'s own.

    Raises:
        ConfigError: Unreadable file, not a parameter file, or no such section.
    """
    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as err:
        msg = f"cannot read parameter file {path}: {err.strerror}"
        raise ConfigError(msg) from err
    except yaml.YAMLError as err:
        msg = f"{path} is not valid YAML: {err}"
        raise ConfigError(msg) from err
    if not isinstance(document, dict):
        msg = f"{path}: expected a ROS 2 parameter file (node_name: ros__parameters: ...)"
        raise ConfigError(msg)
    merged: dict[str, Any] = {}
    wanted = [SHARED_SECTION] + ([node_name] if node_name else [])
    for section in wanted:
        candidates = [section, section.lstrip("/"), "/" + section.lstrip("/")]
        body = next((document[c] for c in candidates if c in document), None)
        if body is None:
            if section == SHARED_SECTION:
                msg = f"{path}: no '/**' section with the shared parameters"
                raise ConfigError(msg)
            continue
        params = body.get("ros__parameters") if isinstance(body, dict) else None
        if not isinstance(params, dict):
            msg = f"{path}: section {section!r} has no 'ros__parameters' mapping"
            raise ConfigError(msg)
        merged.update(params)
    return merged


def _double(source: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, float):
        hint = (
            f" (write {value}.0)" if isinstance(value, int) and not isinstance(value, bool) else ""
        )
        msg = f"{source}: {key} must be a double, got {value!r}{hint}"
        raise ConfigError(msg)
    if not math.isfinite(value):
        msg = f"{source}: {key} must be finite, got {value!r}"
        raise ConfigError(msg)
    return value


def _doubles(source: str, key: str, value: Any, length: int | None = None) -> list[float]:
    if not isinstance(value, list):
        msg = f"{source}: {key} must be a list of doubles, got {value!r}"
        raise ConfigError(msg)
    if length is not None and len(value) != length:
        msg = f"{source}: {key} must have {length} elements, got {len(value)}"
        raise ConfigError(msg)
    return [_double(source, f"{key}[{i}]", v) for i, v in enumerate(value)]


def _required(source: str, params: Mapping[str, Any], key: str) -> Any:
    if key not in params:
        msg = f"{source}: missing required parameter {key!r} under '/**'"
        raise ConfigError(msg)
    return params[key]


def _in_range(source: str, key: str, values: list[float], low: float, high: float) -> None:
    for i, v in enumerate(values):
        if not low <= v <= high:
            msg = f"{source}: {key}[{i}] = {v} is outside [{low}, {high}]"
            raise ConfigError(msg)


def _choice(source: str, key: str, value: Any, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        names = [repr(a) for a in allowed]
        expected = " or ".join(names) if len(names) == 2 else f"one of {', '.join(names)}"
        msg = f"{source}: {key} must be {expected}, got {value!r}"
        raise ConfigError(msg)
    return str(value)


#: Optional doubles of the shared section: (key, what a valid value is, test).
_DOUBLE_RULES: tuple[tuple[str, str, Callable[[float], bool]], ...] = (
    ("epsilon_roll", "in (0, 1)", lambda v: 0.0 < v < 1.0),
    ("epsilon_pitch", "in (0, 1)", lambda v: 0.0 < v < 1.0),
    ("refraction_coefficient", "finite", lambda v: True),
    ("agreement_tolerance_arcsec", "> 0", lambda v: v > 0.0),
    ("max_estimate_sigma_arcsec", "> 0", lambda v: v > 0.0),
    ("error_block_s", "> 0", lambda v: v > 0.0),
    ("theodolite_noise_arcsec", ">= 0", lambda v: v >= 0.0),
    ("time_offset_s", "within ±1 s", lambda v: abs(v) <= 1.0),
    ("max_time_offset_s", "> 0", lambda v: v > 0.0),
    ("max_time_offset_sigma_s", "> 0", lambda v: v > 0.0),
    ("motion_min_gain", "a fraction in [0, 1)", lambda v: 0.0 <= v < 1.0),
    ("in_mission_window_s", "in [5, 600] s", lambda v: 5.0 <= v <= 600.0),
    ("in_mission_forgetting_s", "in [10, 86400] s", lambda v: 10.0 <= v <= 86400.0),
    ("in_mission_prior_arcsec", "in (0, 3600] ″", lambda v: 0.0 < v <= 3600.0),
    ("in_mission_significance", "in [1, 100] σ", lambda v: 1.0 <= v <= 100.0),
)

#: Optional integers of the shared section: (key, least value).
_INTEGER_RULES: tuple[tuple[str, int], ...] = (
    ("min_segment_samples", 1),
    ("motion_max_terms", 0),
)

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


def motion_term_names(value: str) -> tuple[str, ...]:
    """The candidates a ``motion_terms`` value lists (separated by commas or spaces)."""
    return tuple(t for t in value.replace(",", " ").split() if t)


def with_motion_terms(settings: Settings, value: str, source: str = "--motion-terms") -> Settings:
    """The settings with another ``motion_terms`` value, checked as the file's would be.

    Raises:
        ConfigError: not 'auto', 'none' or a list of terms.
    """
    return replace(settings, motion_terms=_motion_terms(source, value))


def _motion_terms(source: str, value: Any, key: str = "motion_terms") -> str:
    words = "'auto', 'none'" if key == "motion_terms" else "'auto'"
    if not isinstance(value, str) or not value.strip():
        msg = f"{source}: {key} must be {words} or a list of terms, got {value!r}"
        raise ConfigError(msg)
    if value.strip() == "auto" or (key == "motion_terms" and value.strip() == "none"):
        return value.strip()
    for name in motion_term_names(value):
        axis, _, regressor = name.partition(":")
        if axis not in MOTION_AXES or regressor not in MOTION_REGRESSORS:
            msg = (
                f"{source}: {key}: {name!r} is not a term; expected {words} or "
                f"terms '<axis>:<regressor>' (axis {', '.join(MOTION_AXES)}; regressor "
                f"{', '.join(MOTION_REGRESSORS)})"
            )
            raise ConfigError(msg)
    return value.strip()


def _integer(source: str, key: str, value: Any, least: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        msg = f"{source}: {key} must be an integer >= {least}, got {value!r}"
        raise ConfigError(msg)
    return value


def _bool(source: str, key: str, value: Any) -> bool:
    if not isinstance(value, bool):
        msg = f"{source}: {key} must be true or false, got {value!r}"
        raise ConfigError(msg)
    return value


def _check_in_mission_times(source: str, optional: Mapping[str, Any]) -> None:
    """The in-mission estimate forgets over at least one trend window."""
    window = optional.get("in_mission_window_s", Settings.in_mission_window_s)
    forgetting = optional.get("in_mission_forgetting_s", Settings.in_mission_forgetting_s)
    if forgetting < window:
        msg = (
            f"{source}: in_mission_forgetting_s ({forgetting:g} s) must be at least "
            f"in_mission_window_s ({window:g} s)"
        )
        raise ConfigError(msg)


def _optional_settings(source: str, params: Mapping[str, Any]) -> dict[str, Any]:
    """The optional keys of the shared section that are given, validated."""
    optional: dict[str, Any] = {}
    for key, expected, valid in _DOUBLE_RULES:
        if key in params:
            value = _double(source, key, params[key])
            if not valid(value):
                msg = f"{source}: {key} must be {expected}, got {value}"
                raise ConfigError(msg)
            optional[key] = value
    if "attitude_noise_arcsec" in params:
        noise = _doubles(source, "attitude_noise_arcsec", params["attitude_noise_arcsec"], 3)
        _in_range(source, "attitude_noise_arcsec", noise, 0.0, 3600.0)
        optional["attitude_noise_arcsec"] = tuple(noise)
    for key, least in _INTEGER_RULES:
        if key in params:
            optional[key] = _integer(source, key, params[key], least)
    for key in ("motion_terms", "in_mission_terms"):
        if key in params:
            optional[key] = _motion_terms(source, params[key], key)
    for key in ("estimate_time_offset", "in_mission"):
        if key in params:
            optional[key] = _bool(source, key, params[key])
    _check_in_mission_times(source, optional)
    for key, allowed in (("heading_estimator", ("mean", "rms")), ("estimator", ESTIMATORS)):
        if key in params:
            optional[key] = _choice(source, key, params[key], allowed)
    return optional


def settings_from_parameters(params: Mapping[str, Any], source: str = "<parameters>") -> Settings:
    """Validate merged parameters into :class:`Settings`.

    Raises:
        ConfigError: A key is missing, of the wrong type, or out of range.
    """
    arms = [
        tuple(_doubles(source, k, _required(source, params, k), 3))
        for k in ("lever_arm_gps1", "lever_arm_gps2")
    ]
    ids = _required(source, params, "target_ids")
    if not isinstance(ids, list) or not all(isinstance(i, str) and i for i in ids):
        msg = f"{source}: target_ids must be a list of non-empty strings, got {ids!r}"
        raise ConfigError(msg)
    if len(set(ids)) != len(ids):
        duplicates = sorted({i for i in ids if ids.count(i) > 1})
        msg = f"{source}: target_ids repeats {', '.join(duplicates)}"
        raise ConfigError(msg)
    columns = {
        k: _doubles(source, k, _required(source, params, k), len(ids))
        for k in ("target_latitudes", "target_longitudes", "target_heights")
    }
    _in_range(source, "target_latitudes", columns["target_latitudes"], -90.0, 90.0)
    _in_range(source, "target_longitudes", columns["target_longitudes"], -180.0, 180.0)
    targets = tuple(
        Target(i, lat, lon, h)
        for i, lat, lon, h in zip(
            ids,
            columns["target_latitudes"],
            columns["target_longitudes"],
            columns["target_heights"],
            strict=True,
        )
    )
    url = _required(source, params, "database_url")
    if not isinstance(url, str) or not url:
        msg = f"{source}: database_url must be a non-empty string (sqlite:///file.db or postgresql+psycopg://...)"
        raise ConfigError(msg)

    optional = _optional_settings(source, params)
    return Settings(
        lever_arm_gps1=arms[0],  # type: ignore[arg-type]
        lever_arm_gps2=arms[1],  # type: ignore[arg-type]
        targets=targets,
        database_url=url,
        source=source,
        parameters=dict(params),
        **optional,
    )


def load_settings(path: Path | str, node_name: str | None = None) -> Settings:
    """Read and validate a parameter file (the ``--config FILE`` of the command line)."""
    return settings_from_parameters(load_parameters(path, node_name), source=str(path))
