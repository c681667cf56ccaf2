"""The parameter file: the shipped example, and bad files refused with the key named."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from theodolite_comp.config import load_parameters, load_settings
from theodolite_comp.errors import ConfigError

from conftest import REPO

SHIPPED = REPO / "config" / "theodolite_comp.yaml"


def test_shipped_config_holds_the_contract_keys() -> None:
    s = load_settings(SHIPPED)
    assert s.lever_arm_gps1 == (12.0, 4.0, -1.5)
    assert s.lever_arm_gps2 == (-18.0, 4.5, 2.0)
    assert s.target_ids == ("M1", "M2", "G1")
    assert s.target("M2").latitude == 29.95
    assert s.target("G1").longitude == 121.98
    assert s.target("M1").height == 35.0
    assert s.database_url == "sqlite:///regression.db"
    assert (s.epsilon_roll, s.epsilon_pitch, s.heading_estimator) == (0.02, 0.02, "mean")


def _write(tmp_path: Path, **changes: object) -> Path:
    doc = yaml.safe_load(SHIPPED.read_text())
    params = doc["/**"]["ros__parameters"]
    for key, value in changes.items():
        if value is None:
            del params[key]
        else:
            params[key] = value
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({"lever_arm_gps1": None}, "missing required parameter 'lever_arm_gps1'"),
        ({"lever_arm_gps2": [1.0, 2.0]}, "lever_arm_gps2 must have 3 elements"),
        ({"epsilon_roll": 50}, r"epsilon_roll must be a double, got 50 \(write 50.0\)"),
        ({"target_heights": [1.0, 2.0]}, "target_heights must have 3 elements"),
        (
            {"target_latitudes": [30.0, 95.0, 1.0]},
            r"target_latitudes\[1\] must be in \[-90, 90\], got 95.0",
        ),
        ({"target_ids": ["M1", "M1", "G1"]}, "target_ids repeats M1"),
        ({"database_url": ""}, "database_url must be a non-empty string"),
        ({"heading_estimator": "median"}, "heading_estimator must be 'mean' or 'rms'"),
        (
            {"min_segment_samples": 0},
            r"min_segment_samples must be an integer in \[1, 1000000\], got 0",
        ),
    ],
)
def test_bad_parameters_are_named(
    tmp_path: Path, changes: dict[str, object], expected: str
) -> None:
    path = _write(tmp_path, **changes)
    with pytest.raises(ConfigError, match=expected) as info:
        load_settings(path)
    assert str(path) in str(info.value)


def test_unknown_target_is_named(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no target 'X9'"):
        load_settings(SHIPPED).target("X9")


def test_node_section_overlays_shared(tmp_path: Path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text(
        "/**:\n  ros__parameters:\n    a: 1.0\n    b: x\n"
        "compensation_node:\n  ros__parameters:\n    a: 2.0\n"
    )
    assert load_parameters(path) == {"a": 1.0, "b": "x"}
    assert load_parameters(path, "compensation_node") == {"a": 2.0, "b": "x"}


def test_not_a_parameter_file(tmp_path: Path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text("- just\n- a list\n")
    with pytest.raises(ConfigError, match="expected a ROS 2 parameter file"):
        load_parameters(path)
    with pytest.raises(ConfigError, match="cannot read parameter file"):
        load_parameters(tmp_path / "missing.yaml")
