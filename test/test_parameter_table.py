"""The one parameter table: the command line, the nodes and the shipped file agree with it.

The limits below are written out by hand (CHANGELOG, "one table for every
parameter"), not read from the table: the table must match them, and a value
just outside each is refused by the command line (settings_from_parameters)
and by the nodes (ParameterSpec's descriptor and check on set).
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import Any

import pytest
import yaml
from rcl_interfaces.msg import ParameterType

from theodolite_comp.config import (
    Settings,
    load_parameters,
    node_section,
    settings_from_parameters,
)
from theodolite_comp.errors import ConfigError
from theodolite_comp.nodes import calibration_node, compensation_node, fusion_node, qos
from theodolite_comp.nodes.ros_support import SHARED_SPECS, ParameterSpec
from theodolite_comp.parameters import NODES, SHARED, ParameterEntry

from conftest import REPO

CONFIG = REPO / "config" / "theodolite_comp.yaml"
NODE_MODULES = {m.NODE_NAME: m for m in (fusion_node, calibration_node, compensation_node)}

#: (low, high, low_open, high_open) of a number, or of each element of a double list.
Limits = tuple[float, float, bool, bool]
REQUIRED = object()

#: Every shared key: type, default, limits, choices (CONTRACT.md and the CHANGELOG).
EXPECTED: dict[str, tuple[str, object, Limits | None, tuple[str, ...]]] = {
    "lever_arm_gps1": ("double_list", REQUIRED, None, ()),
    "lever_arm_gps2": ("double_list", REQUIRED, None, ()),
    "target_ids": ("string_list", REQUIRED, None, ()),
    "target_latitudes": ("double_list", REQUIRED, (-90.0, 90.0, False, False), ()),
    "target_longitudes": ("double_list", REQUIRED, (-180.0, 180.0, False, False), ()),
    "target_heights": ("double_list", REQUIRED, None, ()),
    "database_url": ("string", REQUIRED, None, ()),
    "epsilon_roll": ("double", 0.02, (0.0, 1.0, True, True), ()),
    "epsilon_pitch": ("double", 0.02, (0.0, 1.0, True, True), ()),
    "min_segment_samples": ("integer", 20, (1, 1_000_000, False, False), ()),
    "heading_estimator": ("string", "mean", None, ("mean", "rms")),
    "refraction_coefficient": ("double", 0.0, (-1.0, 1.0, False, False), ()),
    "agreement_tolerance_arcsec": ("double", 6.0, (0.0, 3600.0, True, False), ()),
    "estimator": ("string", "auto", None, ("auto", "segmented", "joint")),
    "max_estimate_sigma_arcsec": ("double", 3.0, (0.0, 3600.0, True, False), ()),
    "error_block_s": ("double", 30.0, (0.0, 86400.0, True, False), ()),
    "theodolite_noise_arcsec": ("double", 2.0, (0.0, 3600.0, False, False), ()),
    "attitude_noise_arcsec": ("double_list", (1.0, 1.0, 2.0), (0.0, 3600.0, False, False), ()),
    "time_offset_s": ("double", 0.0, (-1.0, 1.0, False, False), ()),
    "estimate_time_offset": ("bool", True, None, ()),
    "max_time_offset_s": ("double", 0.05, (0.0, 10.0, True, False), ()),
    "max_time_offset_sigma_s": ("double", 0.0002, (0.0, 10.0, True, False), ()),
    "motion_terms": ("string", "auto", None, ()),
    "motion_min_gain": ("double", 0.01, (0.0, 1.0, False, True), ()),
    "motion_max_terms": ("integer", 6, (0, 30, False, False), ()),
    "in_mission": ("bool", True, None, ()),
    "in_mission_terms": ("string", "auto", None, ()),
    "in_mission_window_s": ("double", 20.0, (5.0, 600.0, False, False), ()),
    "in_mission_forgetting_s": ("double", 180.0, (10.0, 86400.0, False, False), ()),
    "in_mission_prior_arcsec": ("double", 10.0, (0.0, 3600.0, True, False), ()),
    "in_mission_significance": ("double", 4.0, (1.0, 100.0, False, False), ()),
}

#: ROS 2 parameter types by kind (rcl_interfaces/ParameterType).
ROS_TYPES = {
    "double": ParameterType.PARAMETER_DOUBLE,
    "integer": ParameterType.PARAMETER_INTEGER,
    "string": ParameterType.PARAMETER_STRING,
    "bool": ParameterType.PARAMETER_BOOL,
    "double_list": ParameterType.PARAMETER_DOUBLE_ARRAY,
    "string_list": ParameterType.PARAMETER_STRING_ARRAY,
}

#: A valid shared section: the shipped file's required keys only.
BASE: dict[str, Any] = {
    k: v for k, v in load_parameters(CONFIG).items() if k in EXPECTED and EXPECTED[k][1] is REQUIRED
}


def _entry_limits(entry: ParameterEntry) -> Limits | None:
    b = entry.bounds
    if b is None:
        return None
    assert b.low is not None and b.high is not None, f"{entry.name}: a half-open range"
    return (b.low, b.high, b.low_open, b.high_open)


def test_the_table_holds_the_expected_shared_parameters() -> None:
    assert [e.name for e in SHARED] == list(EXPECTED)
    for entry in SHARED:
        kind, default, limits, choices = EXPECTED[entry.name]
        assert entry.kind == kind, entry.name
        assert entry.required == (default is REQUIRED), entry.name
        if default is not REQUIRED:
            assert entry.default == default, entry.name
        assert _entry_limits(entry) == limits, entry.name
        assert entry.choices == choices, entry.name


def test_every_entry_is_a_settings_field_with_its_default() -> None:
    fields = {f.name: f for f in dataclasses.fields(Settings)}
    targets = {"target_ids", "target_latitudes", "target_longitudes", "target_heights"}
    for name, (_, default, _, _) in EXPECTED.items():
        field = fields["targets" if name in targets else name]
        if default is REQUIRED:
            assert field.default is dataclasses.MISSING, name
        else:
            assert field.default == default, name
    # And nothing Settings holds is outside the table.
    assert set(fields) - set(EXPECTED) == {"targets", "source", "parameters"}


def test_the_shared_descriptors_are_the_tables() -> None:
    assert [s.name for s in SHARED_SPECS] == list(EXPECTED)
    for spec in SHARED_SPECS:
        kind, default, limits, choices = EXPECTED[spec.name]
        d = spec.descriptor()
        assert d.name == spec.name and d.type == ROS_TYPES[kind], spec.name
        assert d.description, spec.name
        ranges = list(d.floating_point_range) + list(d.integer_range)
        if limits is not None and kind in ("double", "integer"):
            assert [(r.from_value, r.to_value) for r in ranges] == [limits[:2]], spec.name
        else:
            assert ranges == [], spec.name
        for choice in choices:
            assert choice in d.additional_constraints, spec.name
        if default is REQUIRED:
            assert spec.default is None, spec.name
        else:
            assert spec.default == (list(default) if isinstance(default, tuple) else default)


@pytest.mark.parametrize("node", sorted(NODE_MODULES))
def test_each_node_declares_the_shared_then_its_own(node: str) -> None:
    names = [s.name for s in NODE_MODULES[node].SPECS]
    assert names == [*EXPECTED, *(e.name for e in NODES[node])]
    assert len(set(names)) == len(names)


def test_the_queue_depth_default_is_the_qos_depth() -> None:
    depth = next(e for e in NODES["compensation_node"] if e.name == "input_queue_depth")
    assert depth.default == qos.THEODOLITE_DEPTH


def _outside(limits: Limits, integer: bool) -> list[float]:
    """The values just outside: an open end itself, else the next number beyond it."""
    low, high, low_open, high_open = limits
    step = (lambda v, d: v + d) if integer else (lambda v, d: math.nextafter(v, d * math.inf))
    return [low if low_open else step(low, -1), high if high_open else step(high, +1)]


def _inside(limits: Limits, integer: bool) -> list[float]:
    """The values at the edges that are still allowed."""
    low, high, low_open, high_open = limits
    step = (lambda v, d: v + d) if integer else (lambda v, d: math.nextafter(v, d * math.inf))
    return [step(low, +1) if low_open else low, step(high, -1) if high_open else high]


def _as(kind: str, value: float) -> Any:
    if kind == "integer":
        return int(value)
    return [float(value), 0.0, 0.0] if kind == "double_list" else float(value)


def _cli(name: str, value: Any) -> dict[str, Any]:
    """A shared section with `name` set; the in-mission times kept consistent."""
    params = {**BASE, name: value}
    if name == "in_mission_window_s":
        params["in_mission_forgetting_s"] = 86400.0
    if name == "in_mission_forgetting_s":
        params["in_mission_window_s"] = 5.0
    return params


BOUNDED = [(n, e) for n, e in EXPECTED.items() if e[2] is not None]


@pytest.mark.parametrize(("name", "expected"), BOUNDED, ids=[n for n, _ in BOUNDED])
def test_just_outside_is_refused_by_both_and_the_edges_accepted(
    name: str, expected: tuple[str, object, Limits, tuple[str, ...]]
) -> None:
    kind, _, limits, _ = expected
    spec = next(s for s in SHARED_SPECS if s.name == name)
    integer = kind == "integer"
    for raw in _outside(limits, integer):
        value = _as(kind, raw)
        if name.startswith("target_"):
            value = value[: len(BASE["target_ids"])]
        with pytest.raises(ConfigError, match=re.escape(f"cfg.yaml: {name}")):
            settings_from_parameters(_cli(name, value), "cfg.yaml")
        assert _refused_by_node(spec, value), (name, value)
    for raw in _inside(limits, integer):
        value = _as(kind, raw)
        if name.startswith("target_"):
            value = value[: len(BASE["target_ids"])]
        settings_from_parameters(_cli(name, value), "cfg.yaml")
        assert not _refused_by_node(spec, value), (name, value)


def _refused_by_node(spec: ParameterSpec, value: Any) -> bool:
    """What rclpy does with the descriptor's closed range, then the check on set."""
    d = spec.descriptor()
    for r in list(d.floating_point_range) + list(d.integer_range):
        if not r.from_value <= value <= r.to_value:
            return True
    return spec.check(value) is not None


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("heading_estimator", "median"),
        ("estimator", "robust"),
        ("attitude_noise_arcsec", [1.0, 1.0]),
        ("lever_arm_gps1", [1.0, 2.0, 3.0, 4.0]),
        ("target_ids", [""]),
        ("database_url", ""),
        ("epsilon_roll", math.nan),
    ],
)
def test_choices_lengths_and_emptiness_are_refused_by_both(name: str, value: Any) -> None:
    with pytest.raises(ConfigError, match=re.escape(f"cfg.yaml: {name}")):
        settings_from_parameters(_cli(name, value), "cfg.yaml")
    spec = next(s for s in SHARED_SPECS if s.name == name)
    assert spec.check(value) is not None


def _document() -> dict[str, Any]:
    doc = yaml.safe_load(CONFIG.read_text(encoding="utf-8"))
    assert isinstance(doc, dict)
    return doc


def test_the_shipped_file_lists_every_parameter_with_a_valid_value() -> None:
    doc = _document()
    sections = {"/**": SHARED, **{node_section(n): e for n, e in NODES.items()}}
    assert set(doc) == set(sections)
    for section, entries in sections.items():
        values = doc[section]["ros__parameters"]
        assert set(values) == {e.name for e in entries}, section
        for entry in entries:
            assert entry.problem(values[entry.name]) is None, (section, entry.name)
            if not entry.required:  # the file shows the defaults
                default = entry.default
                expected = list(default) if isinstance(default, tuple) else default
                assert values[entry.name] == expected, (section, entry.name)
    settings_from_parameters(doc["/**"]["ros__parameters"], str(CONFIG))


def _comment_blocks() -> dict[tuple[str, str], str]:
    """(section, key) → the comment lines above the key and the keys right before it."""
    blocks: dict[tuple[str, str], str] = {}
    section, comment, run = "", list[str](), False
    for line in CONFIG.read_text(encoding="utf-8").splitlines():
        text = line.strip()
        if not line.startswith(" ") and text.endswith(":"):
            section, comment, run = text[:-1], [], False
        elif text.startswith("#"):
            comment = [*comment, text] if not run else [text]
            run = False
        elif ":" in text and text != "ros__parameters:":
            blocks[(section, text.split(":")[0])] = "\n".join(comment)
            run = True
    return blocks


def _about(comment: str, name: str, names: set[str]) -> str:
    """The part of a comment on `name`: from "# name:" to the next key so introduced, if any."""
    lines = comment.splitlines()
    start = next((i for i, line in enumerate(lines) if line.startswith(f"# {name}:")), None)
    if start is not None:
        introduces = re.compile(rf"# ({'|'.join(names)}):")
        end = next(
            (i for i in range(start + 1, len(lines)) if introduces.match(lines[i])), len(lines)
        )
        lines = lines[start:end]
    return " ".join(line.lstrip("#").strip() for line in lines)


def test_every_key_of_the_shipped_file_is_documented_with_its_default() -> None:
    blocks = _comment_blocks()
    for section, entries in {
        "/**": SHARED,
        **{node_section(n): e for n, e in NODES.items()},
    }.items():
        names = {e.name for e in entries}
        for entry in entries:
            comment = blocks[(section, entry.name)]
            assert comment, f"{section} {entry.name}: no comment above it"
            # A block above several keys names each of them.
            first = next(k for (s, k), c in blocks.items() if s == section and c == comment)
            assert first == entry.name or entry.name in comment, f"{entry.name} is not named"
            text = _about(comment, entry.name, names)
            for said in re.findall(r"[Dd]efault:? (\"[^\"]*\"|-?\d[\d.]*)", text):
                assert yaml.safe_load(said.rstrip(".")) == entry.default, (entry.name, said)


#: A value in the docs' words: unit → factor to the table's unit.
UNITS = {"": 1.0, "s": 1.0, "ms": 1e-3, "%": 1e-2, "″": 1.0, "σ": 1.0}


def _docs() -> list[Path]:
    return [*sorted((REPO / "docs").glob("*.md")), REPO / "README.md"]


def test_the_docs_quote_valid_values_and_the_defaults() -> None:
    """`key: value` in the docs is a valid value; "`key` (30 s)" is its default."""
    entries: dict[str, list[ParameterEntry]] = {}
    for entry in (*SHARED, *(e for node in NODES.values() for e in node)):
        entries.setdefault(entry.name, []).append(entry)
    quoted = defaults = 0
    for path in _docs():
        text = path.read_text(encoding="utf-8")
        for name, value in re.findall(r"`([a-z_0-9]+): ([^`]+)`", text):
            if name in entries:
                quoted += 1
                parsed = yaml.safe_load(value)
                assert any(e.problem(parsed) is None for e in entries[name]), (path, name, value)
        for name, number, unit in re.findall(
            r"`([a-z_0-9]+)`(?: \(|, )(\d+(?:\.\d+)?) ?(ms|s|%|″|σ)?[),]", text
        ):
            if name in entries:
                defaults += 1
                said = float(number) * UNITS[unit]
                for entry in entries[name]:
                    assert isinstance(entry.default, int | float), (path, name)
                    assert said == pytest.approx(entry.default), (path, name, number, unit)
    assert quoted >= 10 and defaults >= 10, (quoted, defaults)


def test_a_node_refuses_just_outside_on_set(rclpy_context: Any) -> None:
    """rclpy with the descriptors and the check on set: each value refused, the old one kept."""
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from theodolite_comp.nodes.ros_support import NodeParameters

    overrides = [Parameter(k, value=v) for k, v in BASE.items()]
    node = Node("parameter_table", context=rclpy_context, parameter_overrides=overrides)
    try:
        params = NodeParameters(node, SHARED_SPECS)
        assert params.problems == []
        for name, (kind, _, limits, _) in BOUNDED:
            assert limits is not None
            before = params[name]
            for raw in _outside(limits, kind == "integer"):
                value = _as(kind, raw)
                if name.startswith("target_"):
                    value = value[: len(BASE["target_ids"])]
                result = node.set_parameters([Parameter(name, value=value)])[0]
                assert not result.successful, (name, value)
                assert params[name] == before, name
        result = node.set_parameters([Parameter("estimator", value="robust")])[0]
        assert not result.successful and "estimator must be one of" in result.reason
    finally:
        node.destroy_node()
