"""A compensated bag carries its provenance, and `theodolite-comp provenance` shows it.

The records are checked with the mcap library's own reader and against
hashes computed here, not with the package's reader alone; the extracted
documents reproduce the output bit for bit.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from test_bag_conventions import calibration_json, compensate

from theodolite_comp import __version__
from theodolite_comp.cli import EXIT_BAD_INPUT, main
from theodolite_comp.io.bag_files import BagReader
from theodolite_comp.io.provenance import PROVENANCE_KEY, read_provenance
from theodolite_comp.simulation.bag_output import write_scenario_bag
from theodolite_comp.simulation.scenario import Rates, ScenarioConfig, simulate

from conftest import data_path


@pytest.fixture(scope="module")
def made(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    directory = tmp_path_factory.mktemp("provenance")
    mission = directory / "mission"
    config = ScenarioConfig(
        kind="mission",
        duration_s=30.0,
        seed=9,
        rates=Rates(attitude=25.0, gps=5.0, theodolite=10.0),
    )
    write_scenario_bag(simulate(config), mission)
    calibration = calibration_json(mission, directory / "cal.json")
    out = {"mission": mission, "calibration": calibration}
    for storage in ("mcap", "sqlite3"):
        out[storage] = directory / f"comp_{storage}"
        compensate(mission, out[storage], calibration, "--storage", storage)
    return out


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_mcap_output_carries_the_records_any_mcap_reader_sees(made: dict[str, Path]) -> None:
    bag, mission = made["mcap"], made["mission"]
    config = mission / "simulation" / "theodolite_comp.yaml"
    with next(bag.glob("*.mcap")).open("rb") as handle:
        reader = make_reader(handle)
        records = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = {a.name: (a.media_type, bytes(a.data)) for a in reader.iter_attachments()}
    summary = records[PROVENANCE_KEY]
    assert summary["command"] == "compensate" and summary["package_version"] == __version__
    assert summary["calibration_id"] == "truth"
    assert summary["configuration_sha256"] == sha256(config)
    input_bag = json.loads(summary["input_bag"])
    (data_file,) = [p for p in mission.iterdir() if p.suffix == ".mcap"]
    assert input_bag["path"] == str(mission.absolute())
    assert input_bag["files"] == [
        {"name": data_file.name, "size": data_file.stat().st_size, "sha256": sha256(data_file)}
    ]
    assert attachments["configuration.yaml"] == ("application/yaml", config.read_bytes())
    media, calibration = attachments["calibration.json"]
    assert media == "application/json"
    assert json.loads(calibration) == json.loads(made["calibration"].read_text())
    metadata = (mission / "metadata.yaml").read_bytes()
    assert attachments["input_metadata.yaml"] == ("application/yaml", metadata)
    # The summary is in the bag's custom_data too, for rosbag2 readers.
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert json.loads(info["custom_data"][PROVENANCE_KEY]) == summary


def test_both_storages_read_back_the_same_provenance(made: dict[str, Path]) -> None:
    mcap, sqlite = read_provenance(made["mcap"]), read_provenance(made["sqlite3"])
    assert mcap is not None and sqlite is not None
    assert mcap.documents == sqlite.documents
    assert mcap.input_bag == sqlite.input_bag
    assert mcap.options["storage"] == "mcap" and sqlite.options["storage"] == "sqlite3"
    assert mcap.options["method"] == "linearized" and mcap.options["max_attitude_gap_s"] == 0.2
    assert mcap.options["rate_filter"] == "centred"  # compensate's default
    assert mcap.calibration_source == f"--calibration {made['calibration'].absolute()}"


def test_simulated_bags_carry_their_scenario(made: dict[str, Path]) -> None:
    found = read_provenance(made["mission"])
    assert found is not None and found.command == "simulate" and found.input_bag is None
    assert found.options["seed"] == 9 and found.options["kind"] == "mission"
    config = made["mission"] / "simulation" / "theodolite_comp.yaml"
    assert found.documents["configuration.yaml"] == config.read_text()


def test_command_shows_it_and_extracted_documents_reproduce_the_output(
    made: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    capsys.readouterr()
    assert main(["provenance", str(made["mcap"]), "--extract", str(tmp_path / "docs")]) == 0
    text = capsys.readouterr().out
    assert f"theodolite_comp {__version__} (compensate)" in text
    assert "calibration truth: accepted" in text and str(made["mission"].absolute()) in text
    assert sorted(p.name for p in (tmp_path / "docs").iterdir()) == [
        "calibration.json",
        "configuration.yaml",
        "input_metadata.yaml",
    ]
    # The documents are all it takes to make the same output again.
    again = tmp_path / "again"
    argv = [
        "compensate",
        str(made["mission"]),
        "--config",
        str(tmp_path / "docs/configuration.yaml"),
    ]
    argv += ["--calibration", str(tmp_path / "docs/calibration.json"), "--out", str(again)]
    assert main([*argv, "--quiet"]) == 0
    with BagReader(made["mcap"]) as first, BagReader(again) as second:
        assert list(first.raw_messages()) == list(second.raw_messages())

    assert main(["provenance", str(made["sqlite3"]), "--json", str(tmp_path / "p.json")]) == 0
    document = json.loads((tmp_path / "p.json").read_text())
    assert document["calibration"]["calibration_id"] == "truth"
    assert document["input_bag"]["files"][0]["sha256"] == sha256(
        next(made["mission"].glob("*.mcap"))
    )


def test_a_bag_without_provenance_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = data_path("robot_localization_test1")
    assert read_provenance(bag) is None
    capsys.readouterr()
    assert main(["provenance", str(bag)]) == EXIT_BAD_INPUT
    assert "carries no theodolite_comp provenance" in capsys.readouterr().err
    assert main(["provenance", str(tmp_path / "nothing")]) == EXIT_BAD_INPUT
