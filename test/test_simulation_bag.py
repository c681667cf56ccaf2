"""Simulated scenarios as rosbag2: exact round trip, truth and parameter file, CLI, no debris."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from theodolite_comp.cli import EXIT_BAD_INPUT, EXIT_OK, main
from theodolite_comp.config import load_settings
from theodolite_comp.errors import InputError
from theodolite_comp.io.bag_files import BagReader
from theodolite_comp.method.attitude import attitude_to_quaternion
from theodolite_comp.simulation import bag_output
from theodolite_comp.simulation.bag_output import read_truth, truth_arrays, write_scenario_bag
from theodolite_comp.simulation.scenario import Rates, Scenario, simulate


def _stamp(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _read(path: Path) -> dict[str, list[tuple[int, Any]]]:
    out: dict[str, list[tuple[int, Any]]] = {}
    with BagReader(path) as reader:
        for m in reader.messages():
            assert m.timestamp_ns == _stamp(m.message), "bag log time must equal the header stamp"
            out.setdefault(m.topic, []).append((m.timestamp_ns, m.message))
    return out


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    # Clock offset, every kind of value, short enough for seconds.
    return simulate(
        kind="pre_mission",
        sea_state=4,
        duration_s=40.0,
        clock_offset_s=-0.0031,
        rates=Rates(attitude=25.0, gps=5.0, theodolite=10.0),
        seed=11,
    )


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_round_trip_is_exact(tmp_path: Path, scenario: Scenario, storage: str) -> None:
    path = tmp_path / "scenario"
    summary = write_scenario_bag(scenario, path, storage=storage, imu=True)  # type: ignore[arg-type]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scenario"], "staging debris left"
    got = _read(path)
    a, th = scenario.attitude, scenario.theodolite
    assert (
        {k: len(v) for k, v in got.items()}
        == summary.counts
        == {
            "/attitude": len(a),
            "/imu": len(a),
            "/gps1/fix": len(scenario.gps1),
            "/gps2/fix": len(scenario.gps2),
            "/theodolite/angles": len(th),
        }
    )
    att = got["/attitude"]
    np.testing.assert_array_equal([s for s, _ in att], a.stamp_ns)
    for name in ("roll", "pitch", "heading"):
        np.testing.assert_array_equal([getattr(m, name) for _, m in att], getattr(a, name))
    assert {m.header.frame_id for _, m in att} == {"deck"}
    imu = got["/imu"]
    np.testing.assert_array_equal([s for s, _ in imu], a.stamp_ns)
    q = np.array(
        [[m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w] for _, m in imu]
    )
    np.testing.assert_array_equal(q, attitude_to_quaternion(a.roll, a.pitch, a.heading))
    assert imu[0][1].angular_velocity_covariance[0] == -1.0
    for topic, fix in (("/gps1/fix", scenario.gps1), ("/gps2/fix", scenario.gps2)):
        msgs = got[topic]
        np.testing.assert_array_equal([s for s, _ in msgs], fix.stamp_ns)
        np.testing.assert_array_equal([m.latitude for _, m in msgs], fix.latitude_deg)
        np.testing.assert_array_equal([m.longitude for _, m in msgs], fix.longitude_deg)
        np.testing.assert_array_equal([m.altitude for _, m in msgs], fix.altitude_m)
        np.testing.assert_array_equal(msgs[0][1].position_covariance, fix.covariance)
        assert {
            (m.status.status, m.status.service, m.position_covariance_type) for _, m in msgs
        } == {(2, 1, 2)}
    angles = got["/theodolite/angles"]
    np.testing.assert_array_equal([s for s, _ in angles], th.stamp_ns)
    assert np.all(th.stamp_ns - th.true_time_ns == -3_100_000)
    assert [m.target_id for _, m in angles] == th.target_id.tolist()
    np.testing.assert_array_equal([m.azimuth for _, m in angles], th.azimuth)
    np.testing.assert_array_equal([m.elevation for _, m in angles], th.elevation)


def test_truth_and_parameter_file_beside_the_bag(tmp_path: Path, scenario: Scenario) -> None:
    path = tmp_path / "bag"
    summary = write_scenario_bag(scenario, path)
    doc, arrays = read_truth(path)
    expected = truth_arrays(scenario)
    assert arrays.keys() == expected.keys()
    for key, value in expected.items():
        np.testing.assert_array_equal(arrays[key], value, err_msg=key)
    assert doc["truth"]["constant_bias"] == list(scenario.truth.constant_bias)
    assert doc["truth"]["ks"] == scenario.truth.ks
    assert doc["config"]["sea_state"] == 4 and doc["counts"] == summary.counts
    settings = load_settings(summary.parameters_file)
    assert settings.lever_arm_gps1 == scenario.config.lever_arm_gps1
    assert settings.lever_arm_gps2 == scenario.config.lever_arm_gps2
    assert settings.database_url == scenario.config.database_url
    assert [(t.target_id, t.latitude, t.longitude, t.height) for t in settings.targets] == [
        (t.target_id, t.latitude_deg, t.longitude_deg, t.height_m) for t in scenario.targets
    ]
    # The cooperative targets of the bag are all in the parameter file.
    assert set(scenario.theodolite.target_id.tolist()) <= set(settings.target_ids)


def test_a_failure_while_writing_leaves_nothing(
    tmp_path: Path, scenario: Scenario, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(*_: object, **__: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(bag_output, "write_truth", broken)
    with pytest.raises(Exception, match="No space left"):
        write_scenario_bag(scenario, tmp_path / "bag")
    assert list(tmp_path.iterdir()) == []


def test_existing_or_misplaced_output_is_refused(tmp_path: Path, scenario: Scenario) -> None:
    (tmp_path / "taken").mkdir()
    with pytest.raises(InputError, match="exists already"):
        write_scenario_bag(scenario, tmp_path / "taken")
    with pytest.raises(InputError, match="does not exist"):
        write_scenario_bag(scenario, tmp_path / "no" / "bag")
    with pytest.raises(InputError, match="storage"):
        write_scenario_bag(scenario, tmp_path / "bag", storage="rosbag1")  # type: ignore[arg-type]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]


def test_cli_simulate_writes_a_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    code = main(
        [
            "simulate",
            str(out),
            "--kind",
            "swing_table",
            "--sea-state",
            "2",
            "--duration",
            "12",
            "--seed",
            "3",
            "--storage",
            "sqlite3",
            "--rates",
            "attitude=20,theodolite=5",
            "--clock-offset",
            "0.002",
            "--power-on",
            "60",
            "--bias",
            "10,-5,30",
            "--imu",
            "--quiet",
        ]
    )
    assert code == EXIT_OK
    printed = capsys.readouterr().out
    assert "+10.00, -5.00, +30.00 arcsec" in printed
    with BagReader(out) as reader:
        topics = reader.topics()
    assert topics["/attitude"][1] == 241 and topics["/theodolite/angles"][1] > 0
    assert next(out.glob("*.db3"))
    doc, _ = read_truth(out)
    assert doc["config"]["kind"] == "swing_table" and doc["config"]["rates"]["attitude"] == 20.0


@pytest.mark.parametrize(
    ("argv", "reason"),
    [
        (["--sea-state", "0"], "sea_state"),
        (["--sea-state", "6"], "sea_state"),
        (["--duration", "-5"], "duration"),
        (["--rates", "gps=-1"], "gps rate"),
        (["--rates", "theodolite=0"], "theodolite rate"),
        (["--rates", "speed=3"], "--rates"),
        (["--power-on", "-1"], "power_on"),
        (["--bias", "1,2"], "--bias"),
        (["--no-attitude"], "--no-attitude"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], reason: str
) -> None:
    assert main(["simulate", str(tmp_path / "bag"), *argv, "--quiet"]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert reason in err and "\n" not in err, err
    assert list(tmp_path.iterdir()) == []


def test_cli_existing_output_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "keep.txt").write_text("mine")
    assert main(["simulate", str(tmp_path / "bag"), "--duration", "5", "--quiet"]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert "exists already" in err and "\n" not in err
    assert [p.name for p in (tmp_path / "bag").iterdir()] == ["keep.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]
