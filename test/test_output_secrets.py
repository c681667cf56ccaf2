"""No database password in any output (issue 24, item 11).

A password in a parameter file's ``database_url`` or in ``--database-url`` is
masked (``***``) wherever the package writes a URL or a text that holds one:
the bags `simulate` and `compensate` write (MCAP attachments and metadata,
sqlite3's metadata.yaml and .db3), the simulation's truth and parameter file,
what `provenance` prints and extracts (also from a bag written before the
rule). A masked URL used again is refused in one line. Every check searches
the bytes of every file written, for the password as written and decoded.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import pytest
import yaml
from rclpy.parameter import Parameter

from theodolite_comp.cli import EXIT_BAD_INPUT, EXIT_OK, main
from theodolite_comp.config import load_parameters
from theodolite_comp.credentials import mask_credentials
from theodolite_comp.io.bag_files import BagWriter
from theodolite_comp.io.mcap_storage import Attachment
from theodolite_comp.io.provenance import (
    CONFIGURATION_DOCUMENT,
    PROVENANCE_KEY,
    Provenance,
)
from theodolite_comp.nodes.fusion_node import FusionNode
from theodolite_comp.simulation.bag_output import PARAMETERS_FILE, TRUTH_DIR, TRUTH_JSON

from conftest import REPO

#: A password as written in the URL (an '@' percent-encoded) and as the server reads it.
WRITTEN, DECODED = "Tr0ub4dor%40x", "Tr0ub4dor@x"
URL = f"postgresql+psycopg://surveyor:{WRITTEN}@127.0.0.1:1/ship"
MASKED = "postgresql+psycopg://surveyor:***@127.0.0.1:1/ship"


def leaks(root: Path) -> list[str]:
    """Every file below ``root`` (or ``root`` itself) holding the password, either form."""
    files = [root] if root.is_file() else [p for p in root.rglob("*") if p.is_file()]
    return [
        str(p)
        for p in files
        if WRITTEN.encode() in p.read_bytes() or DECODED.encode() in p.read_bytes()
    ]


def run(capsys: pytest.CaptureFixture[str], *argv: object) -> tuple[int, str, str]:
    capsys.readouterr()
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("secrets") / "sim"
    argv = ["simulate", bag, "--kind", "mission", "--duration", "30", "--quiet"]
    assert main([str(a) for a in (*argv, "--database-url", URL)]) == EXIT_OK
    return bag


def test_simulate_writes_the_url_masked(
    simulated: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert leaks(simulated) == []
    parameters = yaml.safe_load((simulated / TRUTH_DIR / PARAMETERS_FILE).read_text())
    assert parameters["/**"]["ros__parameters"]["database_url"] == MASKED
    truth = json.loads((simulated / TRUTH_DIR / TRUTH_JSON).read_text())
    assert truth["config"]["database_url"] == MASKED
    status, out, err = run(
        capsys, "provenance", simulated, "--json", tmp_path / "p.json", "--extract", tmp_path / "x"
    )
    assert status == EXIT_OK, err
    assert WRITTEN not in out + err and DECODED not in out + err
    assert leaks(tmp_path) == []
    assert json.loads((tmp_path / "p.json").read_text())["options"]["database_url"] == MASKED


def test_a_masked_url_used_again_is_refused_in_one_line(
    simulated: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = simulated / TRUTH_DIR / PARAMETERS_FILE
    status, _, err = run(capsys, "regress", simulated, "--config", config, "--quiet")
    assert status == EXIT_BAD_INPUT
    (line,) = err.strip().splitlines()
    assert "the password is masked (***)" in line and "--database-url" in line


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_compensate_writes_the_parameter_file_masked(
    simulated: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], storage: str
) -> None:
    config = tmp_path / "cfg.yaml"
    text = (simulated / TRUTH_DIR / PARAMETERS_FILE).read_text().replace(MASKED, URL)
    config.write_text(text, encoding="utf-8")
    assert URL in config.read_text()
    out_bag = tmp_path / "out"
    status, out, err = run(
        capsys,
        "compensate",
        simulated,
        "--config",
        config,
        "--database-url",
        f"sqlite:///{tmp_path / 'empty.db'}",  # nothing in force: passed through
        "--out",
        out_bag,
        "--storage",
        storage,
        "--quiet",
    )
    assert status == EXIT_OK, err
    assert leaks(out_bag) == []
    status, out, err = run(
        capsys, "provenance", out_bag, "--json", tmp_path / "p.json", "--extract", tmp_path / "x"
    )
    assert status == EXIT_OK, err
    assert WRITTEN not in out + err and DECODED not in out + err
    assert leaks(tmp_path / "x") == [] and leaks(tmp_path / "p.json") == []
    kept = (tmp_path / "x" / CONFIGURATION_DOCUMENT).read_text()
    assert kept == text.replace(URL, MASKED)
    # The SHA-256 recorded is the kept text's: no check value of the password either.
    summary = json.loads((tmp_path / "p.json").read_text())
    assert summary["configuration_sha256"] == hashlib.sha256(kept.encode()).hexdigest()


def test_provenance_masks_a_bag_written_before_the_rule(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "old"
    config_text = f"/**:\n  ros__parameters:\n    database_url: {URL}\n"
    provenance = Provenance(command="compensate").with_configuration_text("cfg.yaml", config_text)
    provenance = provenance.with_calibration(None, f"none in force in {URL}: uncompensated")
    with BagWriter(bag) as writer:  # as attach_provenance wrote it: nothing masked
        writer.add_topic("/theodolite/compensated", "std_msgs/msg/String")
        writer.set_custom_data(PROVENANCE_KEY, json.dumps(provenance.summary()))
        writer.add_metadata(PROVENANCE_KEY, provenance.summary())
        writer.attach(Attachment(CONFIGURATION_DOCUMENT, "application/yaml", config_text.encode()))
    assert leaks(bag) != []  # the old bag does hold it
    status, out, err = run(capsys, "provenance", bag, "--json", "-", "--extract", tmp_path / "x")
    assert status == EXIT_OK, err
    assert WRITTEN not in out + err and DECODED not in out + err
    assert leaks(tmp_path / "x") == []
    assert (tmp_path / "x" / CONFIGURATION_DOCUMENT).read_text() == config_text.replace(URL, MASKED)


@pytest.mark.parametrize(
    ("text", "urls", "expected"),
    [
        (
            "database_url: postgresql://u:pw@h:5432/db # and sqlite:///r.db\n",
            (),
            "database_url: postgresql://u:***@h:5432/db # and sqlite:///r.db\n",
        ),
        (  # an unencoded '@' and '/' in the password, a query credential
            '{"a": "postgresql://u:p@ss/w@h/db?sslpassword=k3y&x=1"}',
            (),
            '{"a": "postgresql://u:***@h/db?sslpassword=***&x=1"}',
        ),
        (  # a quote in the password: found whole only as a known URL
            'url: "postgresql://u:it\'s@h/db"',
            ("postgresql://u:it's@h/db",),
            'url: "postgresql://u:***@h/db"',
        ),
        ("no url here: user:pw@host", (), "no url here: user:pw@host"),
    ],
)
def test_every_url_in_a_text_is_masked(text: str, urls: tuple[str, ...], expected: str) -> None:
    assert mask_credentials(text, urls) == expected


def test_a_refused_parameter_logs_no_password(
    rclpy_context: Any, capfd: pytest.CaptureFixture[str]
) -> None:
    """The parameter table's warning quotes the value it keeps: database_url's, masked."""
    params = load_parameters(REPO / "config" / "theodolite_comp.yaml", "/**/fusion_node")
    params["database_url"] = URL
    node = FusionNode(
        context=rclpy_context,
        parameter_overrides=[Parameter(k, value=v) for k, v in params.items()],
    )
    try:
        capfd.readouterr()
        refused = node.set_parameters([Parameter("database_url", value="")])[0]
        assert not refused.successful
    finally:
        node.destroy_node()
    err = capfd.readouterr().err
    assert "refused" in err and MASKED in err, err
    assert WRITTEN not in err and DECODED not in err
