"""ServiceConnection: the calibration node's database, without DDS (SQLite; a closed port)."""

from __future__ import annotations

from pathlib import Path

import pytest

from theodolite_comp.database.service_connection import ServiceConnection
from theodolite_comp.errors import DatabaseError, EstimationError
from theodolite_comp.simulation.load_run import calibration_in_force

NOWHERE = "postgresql+psycopg://user:secret@127.0.0.1:1/nowhere"


def test_records_stored_and_the_result_in_force_read(tmp_path: Path) -> None:
    said: list[str] = []
    db = ServiceConnection(lambda: f"sqlite:///{tmp_path / 'r.db'}", said.append)
    assert db.latest_in_force() is None  # not connected yet: nothing read
    assert db.connect() and db.problem == "" and not said
    db.store(calibration_in_force("cal-1"), campaign="pre_mission", run="pm-1")
    record = db.latest_in_force()
    assert record is not None and record.calibration_id == "cal-1"
    assert db.stored_terms(0.8, None) == {}
    with pytest.raises(EstimationError):  # one stored result: no Eq. 14 fit
        db.extrapolate(0.8, None)
    db.close()


def test_an_unreachable_database_is_said_without_its_credentials() -> None:
    said: list[str] = []
    urls = [NOWHERE]
    db = ServiceConnection(lambda: urls[0], said.append)
    assert not db.connect()
    assert db.problem and "secret" not in db.problem
    assert said == [f"regression database unreachable: {db.problem}"]
    with pytest.raises(DatabaseError, match=r"^database unreachable: "):
        db.store(calibration_in_force("cal-1"), campaign="c", run="r")
    with pytest.raises(EstimationError, match=r"^no extrapolation: database unreachable: "):
        db.extrapolate(0.8, None)
    with pytest.raises(EstimationError, match=r"^database unreachable: "):
        db.stored_terms(0.8, None)
    assert len(said) == 4  # each use tried again
    urls[0] = "sqlite://"  # the URL read again at each try
    assert db.connect() and db.problem == ""
    db.close()
