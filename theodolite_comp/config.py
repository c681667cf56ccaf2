"""The parameter file shared by the nodes and the command line (CONTRACT.md, "Configuration").

A ROS 2 parameter file: ``node_name: ros__parameters: {...}``, with ``/**`` for
keys every node shares. The command line reads the ``/**`` section (plus one
node's section when asked), with the same typing rules as ROS 2 parameters:
a double must be written as a double (``50.0``, not ``50``), lists are of one
type. A bad file is refused with the file, the key and what was expected.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from theodolite_comp.bounded_yaml import load_bounded_yaml
from theodolite_comp.errors import ConfigError
from theodolite_comp.parameters import (
    MOTION_AXES,
    MOTION_REGRESSORS,
    SHARED,
    SHARED_SECTION,
    shown,
)

__all__ = [
    "MOTION_AXES",
    "MOTION_REGRESSORS",
    "SHARED_SECTION",
    "Settings",
    "Target",
    "load_parameters",
    "load_settings",
    "motion_term_names",
    "settings_from_parameters",
    "with_motion_terms",
]

#: The keys whose value is a list of motion terms (grammar: :func:`_motion_terms`).
MOTION_TERM_KEYS: tuple[str, ...] = ("motion_terms", "in_mission_terms")
#: The targets' parallel arrays besides target_ids, in Target's field order.
TARGET_COLUMNS: tuple[str, ...] = ("target_latitudes", "target_longitudes", "target_heights")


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


def node_section(node_name: str) -> str:
    """The section of a node's own parameters, matching the node under any namespace.

    ``fusion_node:`` alone matches only ``/fusion_node``: started with
    ``-r __ns:=/ship2`` the node would silently take its defaults. rcl reads
    ``/**/fusion_node`` as that node name in any namespace.
    """
    return f"{SHARED_SECTION}/{node_name}"


def load_parameters(path: Path | str, node_name: str | None = None) -> dict[str, Any]:
    """The ``/**`` parameters of a ROS 2 parameter file, overlaid by `node_name`'s own.

    Raises:
        ConfigError: Unreadable file (or not a regular one, too large, expanding
            too far: `bounded_yaml`), not a parameter file, or no such section.
    """
    path = Path(path)
    document = load_bounded_yaml(path, "parameter file")
    if not isinstance(document, dict):
        msg = f"{path}: expected a ROS 2 parameter file (node_name: ros__parameters: ...)"
        raise ConfigError(msg)
    merged: dict[str, Any] = {}
    wanted = [SHARED_SECTION] + ([node_name] if node_name else [])
    for section in wanted:
        name = section.lstrip("/")
        candidates = [section, name, "/" + name]
        if section != SHARED_SECTION:
            candidates.append(node_section(name))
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
        msg = f"{source}: {key} must be {words} or a list of terms, got {shown(value)}"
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


def _validated(source: str, params: Mapping[str, Any]) -> dict[str, Any]:
    """The shared keys given, each checked by its table entry; every required one must be."""
    values: dict[str, Any] = {}
    for entry in SHARED:
        if entry.name not in params:
            if entry.required:
                msg = f"{source}: missing required parameter {entry.name!r} under '/**'"
                raise ConfigError(msg)
            continue
        value = params[entry.name]
        if entry.name in MOTION_TERM_KEYS:
            values[entry.name] = _motion_terms(source, value, entry.name)
            continue
        reason = entry.problem(value)
        if reason is not None:
            msg = f"{source}: {reason}"
            raise ConfigError(msg)
        values[entry.name] = tuple(value) if isinstance(value, list) else value
    return values


def _targets(source: str, values: dict[str, Any]) -> tuple[Target, ...]:
    """The targets from their parallel arrays (taken out of `values`), one per id."""
    ids = values.pop("target_ids")
    if len(set(ids)) != len(ids):
        duplicates = sorted({i for i in ids if ids.count(i) > 1})
        msg = f"{source}: target_ids repeats {', '.join(duplicates)}"
        raise ConfigError(msg)
    columns = [values.pop(key) for key in TARGET_COLUMNS]
    for key, column in zip(TARGET_COLUMNS, columns, strict=True):
        if len(column) != len(ids):
            msg = (
                f"{source}: {key} must have {len(ids)} elements (one per target), got {len(column)}"
            )
            raise ConfigError(msg)
    return tuple(Target(*row) for row in zip(ids, *columns, strict=True))


def settings_from_parameters(params: Mapping[str, Any], source: str = "<parameters>") -> Settings:
    """Validate merged parameters into :class:`Settings` (the table: parameters.SHARED).

    Raises:
        ConfigError: A key is missing, of the wrong type, or out of range.
    """
    values = _validated(source, params)
    _check_in_mission_times(source, values)
    targets = _targets(source, values)
    return Settings(targets=targets, source=source, parameters=dict(params), **values)


def load_settings(path: Path | str, node_name: str | None = None) -> Settings:
    """Read and validate a parameter file (the ``--config FILE`` of the command line)."""
    return settings_from_parameters(load_parameters(path, node_name), source=str(path))
