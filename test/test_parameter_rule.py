"""One rule for every declared parameter of every node: `param set` either takes effect
(the node's value, and for a shared key its settings, follow) or is refused because
the parameter is read-only (read at start-up only). Real nodes, in this process."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from rclpy.parameter import Parameter

from theodolite_comp.config import load_parameters
from theodolite_comp.nodes.calibration_node import CalibrationNode
from theodolite_comp.nodes.compensation_node import CompensationNode
from theodolite_comp.nodes.fusion_node import FusionNode
from theodolite_comp.parameters import NODES, SHARED, ParameterEntry

from conftest import REPO

CONFIG = REPO / "config" / "theodolite_comp.yaml"

#: Read at start-up only, so read-only (written out here: the rule under test).
READ_ONLY = {
    ("calibration_node", "attitude_source"),
    ("calibration_node", "tick_period_s"),
    ("compensation_node", "input_queue_depth"),
    ("compensation_node", "load_calibration_from_database"),
}

#: A valid value other than the shipped one where a rule of thumb cannot find one.
OTHER = {
    "motion_terms": "none",
    "in_mission_terms": "heading:roll",
    "heading_estimator": "rms",
    "estimator": "segmented",
}


def _other_value(entry: ParameterEntry, current: Any, tmp_path: Path) -> Any:  # noqa: PLR0911 (one return per kind)
    """A valid value different from ``current``."""
    if entry.name == "database_url":
        return f"sqlite:///{tmp_path / 'other.db'}"
    if entry.name == "target_ids":
        return [current[0] + "_renamed", *current[1:]]
    if entry.name in OTHER:
        return OTHER[entry.name]
    if entry.choices:
        return next(c for c in entry.choices if c != current)
    if entry.kind == "bool":
        return not current
    if entry.kind == "string":
        return current + "_other"
    if entry.kind == "double_list":
        candidates = [[v * 0.9 + 0.001 for v in current], [v * 1.1 for v in current]]
        return next(c for c in candidates if entry.problem(c) is None and c != list(current))
    if entry.kind in ("double", "integer"):
        bounds = entry.bounds
        low = -1e9 if bounds is None or bounds.low is None else bounds.low
        high = 1e9 if bounds is None or bounds.high is None else bounds.high
        raw = [current * 1.5, current * 0.5, current + 1, current - 1, (low + high) / 2, high, low]
        values = [int(v) for v in raw] if entry.kind == "integer" else [float(v) for v in raw]
        return next(v for v in values if v != current and entry.problem(v) is None)
    raise AssertionError(f"{entry.name}: no rule for kind {entry.kind}")


def _settings_value(settings: Any, name: str) -> Any:
    """A shared key as the node's settings hold it."""
    columns = {"target_latitudes": "latitude", "target_longitudes": "longitude"}
    if name == "target_ids":
        return [t.target_id for t in settings.targets]
    if name in columns or name == "target_heights":
        return [getattr(t, columns.get(name, "height")) for t in settings.targets]
    value = getattr(settings, name)
    return list(value) if isinstance(value, tuple) else value


@pytest.mark.parametrize(
    ("node_name", "factory"),
    [
        ("fusion_node", FusionNode),
        ("calibration_node", CalibrationNode),
        ("compensation_node", CompensationNode),
    ],
)
def test_every_parameter_takes_effect_or_is_read_only(
    node_name: str, factory: Any, tmp_path: Path, rclpy_context: Any
) -> None:
    params = load_parameters(CONFIG, f"/**/{node_name}")
    params["database_url"] = f"sqlite:///{tmp_path / 'r.db'}"
    node = factory(
        context=rclpy_context,
        parameter_overrides=[Parameter(k, value=v) for k, v in params.items()],
    )
    try:
        assert node.settings is not None
        entries = (*SHARED, *NODES[node_name])
        assert {e.name for e in entries} == set(node.params.values)  # every one declared
        for entry in entries:
            before = node.get_parameter(entry.name).value
            new = _other_value(entry, before, tmp_path)
            result = node.set_parameters([Parameter(entry.name, value=new)])[0]
            now = node.get_parameter(entry.name).value
            if (node_name, entry.name) in READ_ONLY:
                assert node.describe_parameter(entry.name).read_only, entry.name
                assert not result.successful and now == before, entry.name
                continue
            assert not node.describe_parameter(entry.name).read_only, entry.name
            assert result.successful, (entry.name, new, result.reason)
            expected = list(new) if isinstance(new, list | tuple) else new
            got = list(now) if not isinstance(now, str | bool | int | float) else now
            assert got == expected or (
                isinstance(got, list)
                and all(math.isclose(a, b) for a, b in zip(got, expected, strict=True))
            ), entry.name
            assert node.params[entry.name] == now or list(node.params[entry.name]) == got
            if entry.name in {e.name for e in SHARED}:
                held = _settings_value(node.settings, entry.name)
                assert held == expected or (
                    isinstance(held, list)
                    and all(math.isclose(a, b) for a, b in zip(held, expected, strict=True))
                ), (entry.name, held, expected)
    finally:
        node.destroy_node()


def test_a_shared_value_that_would_break_the_settings_is_refused(
    tmp_path: Path, rclpy_context: Any
) -> None:
    """Targets are parallel arrays: one more id alone is refused, all four at once taken."""
    params = load_parameters(CONFIG, "/**/compensation_node")
    params["database_url"] = f"sqlite:///{tmp_path / 'r.db'}"
    node = CompensationNode(
        context=rclpy_context,
        parameter_overrides=[Parameter(k, value=v) for k, v in params.items()],
    )
    try:
        ids = list(params["target_ids"])
        alone = node.set_parameters([Parameter("target_ids", value=[*ids, "T_new"])])[0]
        assert not alone.successful and "target_latitudes" in alone.reason, alone.reason
        assert list(node.get_parameter("target_ids").value) == ids
        together = node.set_parameters_atomically(
            [
                Parameter("target_ids", value=[*ids, "T_new"]),
                Parameter("target_latitudes", value=[*params["target_latitudes"], 10.0]),
                Parameter("target_longitudes", value=[*params["target_longitudes"], 20.0]),
                Parameter("target_heights", value=[*params["target_heights"], 5.0]),
            ]
        )
        assert together.successful, together.reason
        assert node.settings is not None and node.settings.target_ids[-1] == "T_new"
    finally:
        node.destroy_node()
