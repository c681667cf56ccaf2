"""`theodolite-comp compensate` with the in-mission estimate, as an analyst runs it (issue 20).

Bags made by `simulate` with a flexure whose phase changes between the pre-mission
recording and the mission (``--motion-error flexure:...:PHASE``); `regress` stores the
calibration, `compensate` measures the mission's own terms, says so, stores them as an
"in_mission" record, and its outputs come closer to the truth than the calibration's
terms do (against the simulator's truth, read here independently).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from cli_runs import run_cli

from theodolite_comp.cli import EXIT_OK, main
from theodolite_comp.database import RegressionDatabase
from theodolite_comp.io.bag_files import BagReader
from theodolite_comp.io.bag_writing import COMPENSATED_TOPIC
from theodolite_comp.io.provenance import read_provenance
from theodolite_comp.method.angles import ARCSEC, wrap_pi
from theodolite_comp.simulation.bag_output import PARAMETERS_FILE, TRUTH_DIR, read_truth
from theodolite_comp.simulation.sea_states import motion_spec

SEA_STATE = 4


def _flexure(phase_deg: float) -> str:
    spec = motion_spec(SEA_STATE)
    r, p = spec.roll_amplitude, spec.pitch_amplitude
    gains = (4 * ARCSEC / r, 3 * ARCSEC / p, 8 * ARCSEC / r)
    return f"flexure:{','.join(f'{g:.6g}' for g in gains)}:{phase_deg}"


@dataclass(frozen=True)
class Bags:
    pre: Path
    mission: Path
    config: Path
    db: str


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> Bags:
    root = tmp_path_factory.mktemp("in_mission")
    db = f"sqlite:///{root / 'regression.db'}"
    common = ["--sea-state", str(SEA_STATE), "--quiet", "--database-url", db]
    pre, mission = root / "pre", root / "mission"

    assert (
        main(
            [
                "simulate",
                str(pre),
                "--kind",
                "pre_mission",
                "--duration",
                "400",
                "--seed",
                "3",
                "--motion-error",
                _flexure(30.0),
                "--errors",
                "none",
                *common,
            ]
        )
        == EXIT_OK
    )
    assert (
        main(
            [
                "simulate",
                str(mission),
                "--kind",
                "mission",
                "--duration",
                "240",
                "--seed",
                "4",
                "--motion-error",
                _flexure(150.0),
                "--errors",
                "none",
                *common,
            ]
        )
        == EXIT_OK
    )
    return Bags(pre, mission, pre / TRUTH_DIR / PARAMETERS_FILE, db)


def _rms_against_truth(out: Path, mission: Path) -> float:
    _, z = read_truth(mission)
    with BagReader(out) as reader:
        az = np.array([m.message.azimuth for m in reader.messages([COMPENSATED_TOPIC])])
    return float(np.sqrt(np.nanmean(wrap_pi(az - z["theodolite.ca_true"]) ** 2))) / ARCSEC


def test_compensate_measures_stores_and_says_so(
    bags: Bags, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    status, _, err = run_cli(capsys, "regress", bags.pre, "--config", bags.config, "--quiet")
    assert status == EXIT_OK, err
    common = ["--config", bags.config, "--database-url", bags.db, "--quiet"]

    # The calibration's terms as they are: the phase changed, they do not fit.
    status, out, err = run_cli(
        capsys,
        "compensate",
        bags.mission,
        *common,
        "--out",
        tmp_path / "off",
        "--in-mission",
        "off",
        "--json",
        "-",
    )
    assert status == EXIT_OK, err
    assert json.loads(out)["in_mission"] == {"mode": "off"}

    # The default: smoothed, stored.
    status, out, err = run_cli(
        capsys, "compensate", bags.mission, *common, "--out", tmp_path / "on", "--json", "-"
    )
    assert status == EXIT_OK, err
    summary = json.loads(out)["in_mission"]
    assert summary["mode"] == "smoothed" and summary["status"] == "in-mission", summary
    assert summary["windows_used"] >= 8 and summary["samples_used"] > 1000
    assert summary["stored"] is True and summary["record_id"].startswith("mission-")
    freed = [t for t in summary["terms"] if t["freed"]]
    assert freed and all(abs(t["moved_sigma"]) > 4.0 for t in freed)
    assert 2.0 < summary["scatter_arcsec"][0] < 5.0  # the sensors' noise, about
    off, on = (
        _rms_against_truth(tmp_path / "off", bags.mission),
        _rms_against_truth(tmp_path / "on", bags.mission),
    )
    assert on < 0.8 * off, (on, off)

    # The human summary says what happened; the record is in the database, never in force.
    status, text, err = run_cli(
        capsys,
        "compensate",
        bags.mission,
        "--config",
        bags.config,
        "--database-url",
        bags.db,
        "--out",
        tmp_path / "again",
    )
    assert status == EXIT_OK, err
    assert "in-mission motion terms: in-mission" in text and "already stored" in text
    with RegressionDatabase(bags.db) as db:
        (record,) = db.list(decision="in_mission")
        in_force = db.latest_in_force()
    assert record.calibration_id == summary["record_id"] and record.conditions.source == "mission"
    assert record.conditions.ks is not None and record.conditions.heading_deg is not None
    assert record.conditions.speed_mps == pytest.approx(5.0, rel=0.1)  # the simulated speed
    assert in_force is not None and in_force.decision == "accepted"
    status, text, err = run_cli(
        capsys, "db", "show", record.calibration_id, "--database-url", bags.db
    )
    assert status == EXIT_OK and "in_mission" in text, err

    # The provenance says which mode made the output.
    provenance = read_provenance(tmp_path / "on")
    assert provenance is not None and provenance.options["in_mission"] == "smoothed"

    # As the node: causal; the same terms, other numbers early on.
    status, out, err = run_cli(
        capsys,
        "compensate",
        bags.mission,
        *common,
        "--out",
        tmp_path / "causal",
        "--in-mission",
        "causal",
        "--no-store-mission",
        "--json",
        "-",
    )
    assert status == EXIT_OK, err
    causal = json.loads(out)["in_mission"]
    assert causal["mode"] == "causal" and "stored" not in causal
    assert _rms_against_truth(tmp_path / "causal", bags.mission) < off


def test_a_calibration_file_stores_nothing_and_a_bag_without_gps_says_why(
    bags: Bags, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    result = tmp_path / "cal.json"
    status, _, err = run_cli(
        capsys,
        "regress",
        bags.pre,
        "--config",
        bags.config,
        "--no-store",
        "--json",
        result,
        "--quiet",
    )
    assert status == EXIT_OK, err
    empty = f"sqlite:///{tmp_path / 'empty.db'}"
    status, out, err = run_cli(
        capsys,
        "compensate",
        bags.mission,
        "--config",
        bags.config,
        "--calibration",
        result,
        "--database-url",
        empty,
        "--out",
        tmp_path / "o",
        "--json",
        "-",
        "--quiet",
    )
    assert status == EXIT_OK, err
    assert "stored" not in json.loads(out)["in_mission"]
    with RegressionDatabase(empty) as db:
        assert db.count() == 0
    # The same mission without its GPS topics: nothing enters, said so, the terms as they are.
    from test_offline_tools import rewrite_bag

    no_gps = tmp_path / "no_gps"
    rewrite_bag(bags.mission, no_gps, keep=lambda topic, stamp: "fix" not in topic)
    status, text, err = run_cli(
        capsys,
        "compensate",
        no_gps,
        "--config",
        bags.config,
        "--calibration",
        result,
        "--out",
        tmp_path / "n",
    )
    assert status == EXIT_OK, err
    assert "prior: not tracked" in text and "no GPS fixes in the bag" in text
    assert math.isfinite(_rms_against_truth(tmp_path / "n", bags.mission))
