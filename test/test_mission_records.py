"""A mission's own motion terms in the regression database (issue 20), on both backends.

Stored as decision "in_mission" with their conditions (Ks, heading, speed): never in
force, never in Eq. 14's constants, in Eq. 14's motion trend; migration 7 lets an
older database take them (SQLite rebuilds its table, PostgreSQL swaps the CHECK);
a new calibration whose term disagrees with the stored ones is flagged by the
pre-mission check.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sqlalchemy import MetaData, Table, create_engine, inspect
from test_database import db_url, make_record  # noqa: F401 (the fixture)

from theodolite_comp.database import SCHEMA_VERSION, RegressionDatabase, migrations
from theodolite_comp.errors import DatabaseError, EstimationError, InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.attitude_errors import AttitudeErrors
from theodolite_comp.method.covariance import ParameterCovariance
from theodolite_comp.method.extrapolation import ExtrapolatedErrors
from theodolite_comp.method.motion_terms import MotionModel
from theodolite_comp.method.sea_state import SeaState
from theodolite_comp.procedure.attempt_records import RegressionEstimate
from theodolite_comp.procedure.calibration_record import CalibrationRecord, Conditions
from theodolite_comp.procedure.pre_mission import (
    Observation,
    PreMission,
    PreMissionClock,
    PreMissionConfig,
    PreMissionWork,
    Start,
    State,
    Tick,
)
from theodolite_comp.procedure.regression_history import (
    fit_extrapolation,
    stored_terms,
    term_disagreements,
)

TERM = "heading:roll"


def _mission(
    calibration_id: str, c: float, sigma: float, ks: float, stamp_ns: int
) -> CalibrationRecord:
    """An in_mission record: the calibration's constants carried, its own term measured."""
    base = make_record(calibration_id, ks=ks, stamp_ns=stamp_ns, source="mission")
    return dataclasses.replace(
        base,
        decision="in_mission",
        fusion_roll=math.nan,
        fusion_pitch=math.nan,
        estimator="in-mission",
        motion=MotionModel((TERM,), (c,), (0.0,), (0.0, 0.0)),
        covariance=ParameterCovariance.of((TERM,), np.array([[sigma**2]])),
        conditions=dataclasses.replace(base.conditions, heading_deg=123.4, speed_mps=5.2),
    )


def test_in_mission_records_are_stored_never_in_force_and_round_trip(
    db_url: str,  # noqa: F811
    tmp_path: Path,
) -> None:
    record = _mission("mission-1", 3e-4, 1e-5, 2.0, 900)
    with RegressionDatabase(db_url) as db:
        db.store(make_record("pm-ok", stamp_ns=100))
        db.store(record, campaign="missions", run="mission-1")
        assert db.get("mission-1") == record
        assert db.get("mission-1").conditions.heading_deg == 123.4
        # Newer, but not a calibration to compensate with.
        latest = db.latest_in_force()
        assert latest is not None and latest.calibration_id == "pm-ok"
        assert [r.calibration_id for r in db.list(decision="in_mission")] == ["mission-1"]
        for fmt in ("json", "csv"):
            path = tmp_path / f"m.{fmt}"
            db.export_json(path) if fmt == "json" else db.export_csv(path)
            with RegressionDatabase(f"sqlite:///{tmp_path / f'{fmt}.db'}") as other:
                other.import_json(path) if fmt == "json" else other.import_csv(path)
                assert other.get("mission-1") == record
    assert not record.in_force


def test_eq14_takes_a_missions_terms_but_not_its_constants() -> None:
    calibrations = [
        dataclasses.replace(
            make_record(f"cal-{k}", ks=ks, stamp_ns=k, errors=(ks * ARCSEC, 0.0, 2 * ks * ARCSEC)),
            motion=MotionModel((TERM,), (1e-4,), (0.0,), (0.0, 0.0)),
        )
        for k, ks in enumerate((1.0, 2.0, 3.0))
    ]
    # A mission whose constants are absurd (carried, not measured): Eq. 14 must not see them.
    mission = dataclasses.replace(
        _mission("mission-1", 5e-4, 1e-5, 2.0, 10), err_roll=900 * ARCSEC, err_heading=900 * ARCSEC
    )
    with_mission = fit_extrapolation([*calibrations, mission], 2.0)
    without = fit_extrapolation(calibrations, 2.0)
    at = with_mission.at(2.0)
    assert at.errors.roll == pytest.approx(without.at(2.0).errors.roll, rel=1e-12)
    assert at.errors.heading == pytest.approx(without.at(2.0).errors.heading, rel=1e-12)
    assert with_mission.motion is not None and "mission-1" in with_mission.motion.calibration_ids


def _key(result: Any) -> int:
    """The primary key an insert made."""
    key = result.inserted_primary_key
    assert key is not None
    return int(key[0])


def _version_6_row(url: str) -> None:
    """A database of version 6 holding one accepted result (inserted as that version's)."""
    engine = create_engine(url)
    try:
        migrations.upgrade(engine, engine, "test db", target=6)
        with engine.begin() as conn:
            md = MetaData()
            table = {
                n: Table(n, md, autoload_with=conn)
                for n in ("campaigns", "runs", "conditions", "results")
            }
            campaign = conn.execute(table["campaigns"].insert().values(name="c", created_at_ns=1))
            run = conn.execute(
                table["runs"].insert().values(campaign_id=_key(campaign), name="r", created_at_ns=1)
            )
            cond = conn.execute(
                table["conditions"]
                .insert()
                .values(ks=0.5, source="pre_mission", ship_id="s", device_id="d")
            )
            conn.execute(
                table["results"]
                .insert()
                .values(
                    calibration_id="v6",
                    run_id=_key(run),
                    conditions_id=_key(cond),
                    stamp_ns=5,
                    stored_at_ns=6,
                    decision="accepted",
                    message="m",
                    samples=3,
                    heading_estimator="mean",
                    sea_state_ks=0.5,
                    err_roll=1e-5,
                    err_pitch=2e-5,
                    err_heading=3e-5,
                    samples_pitch_from_azimuth=0,
                    samples_roll_from_azimuth=0,
                    samples_pitch_from_elevation=0,
                    samples_roll_from_elevation=0,
                    estimator="joint",
                    time_offset=0.001,
                    excluded="{}",
                    motion_selection="",
                )
            )
    finally:
        engine.dispose()


def test_migration_7_takes_in_mission_records_into_an_older_database(
    db_url: str,  # noqa: F811
) -> None:
    _version_6_row(db_url)
    with RegressionDatabase(db_url) as db:
        assert db.schema_version == SCHEMA_VERSION == 7
        old = db.get("v6")  # the row kept, as it was
        assert (old.err_heading, old.time_offset, old.estimator) == (3e-5, 0.001, "joint")
        assert old.conditions.heading_deg is None and old.conditions.speed_mps is None
        db.store(_mission("mission-2", 1e-4, 1e-5, 1.0, 5))
        assert db.get("mission-2").decision == "in_mission"
        with pytest.raises(DatabaseError, match="v6"):
            db.store(dataclasses.replace(old, stamp_ns=9))  # the unique id still holds
    engine = create_engine(db_url)
    try:
        indexes = {i["name"] for i in inspect(engine).get_indexes("results")}
        columns = {c["name"] for c in inspect(engine).get_columns("conditions")}
    finally:
        engine.dispose()
    assert {"ix_results_stamp_ns", "ix_results_decision"} <= indexes
    assert {"heading_deg", "speed_mps"} <= columns


def test_stored_terms_and_their_disagreement() -> None:
    records = [_mission(f"m-{k}", c, 1e-5, 2.0, k) for k, c in enumerate((3e-4, 3.1e-4, 2.9e-4))]
    stored = stored_terms(records, 2.0)
    s = stored[TERM]
    assert s.mean == pytest.approx(3e-4, rel=1e-9)
    assert s.sigma == pytest.approx(1e-5 / math.sqrt(3), rel=1e-9)
    assert s.spread == pytest.approx(math.sqrt(2e-10 / 3), rel=1e-6)
    agreeing = MotionModel((TERM,), (3.02e-4,), (0.0,), (0.0, 0.0))
    cov = ParameterCovariance.of((TERM,), np.array([[1e-10]]))
    assert term_disagreements(agreeing, cov, stored) == []
    disagreeing = MotionModel((TERM,), (-3e-4,), (0.0,), (0.0, 0.0))
    lines = term_disagreements(disagreeing, cov, stored)
    assert len(lines) == 1 and TERM in lines[0] and "may not carry into the mission" in lines[0]


def _estimate(c: float) -> RegressionEstimate:
    cov = ParameterCovariance.of(
        ("err_roll", "err_pitch", "err_heading", TERM), np.diag([ARCSEC**2] * 3 + [1e-10])
    )
    return RegressionEstimate(
        errors=AttitudeErrors(10 * ARCSEC, -8 * ARCSEC, 40 * ARCSEC),
        samples=500,
        fusion_roll=0.5,
        fusion_pitch=0.5,
        rms_azimuth_before=30 * ARCSEC,
        rms_elevation_before=20 * ARCSEC,
        rms_azimuth_after=3 * ARCSEC,
        rms_elevation_after=2 * ARCSEC,
        covariance=cov,
        motion=MotionModel((TERM,), (c,), (0.0,), (0.0, 0.0)),
    )


def _run_pre_mission(c: float, history: Any) -> PreMission[list[int]]:
    now = [0.0]

    def extrapolate(ks: float, power_on_s: float | None) -> ExtrapolatedErrors:
        raise EstimationError("no extrapolation here")

    machine = PreMission[list[int]](
        PreMissionConfig(5 * ARCSEC, 5 * ARCSEC, 5 * ARCSEC, warm_up_s=0.0, min_samples=1),
        PreMissionWork(
            regress=lambda batches: _estimate(c),
            sea_state=lambda batches: SeaState(2.0, 1.0, 0.5, 9.0, 9.0, 8.0, "periodogram", 500),
            extrapolate=extrapolate,
            store=lambda record: None,
            term_history=history,
        ),
        PreMissionClock(lambda: now[0], power_on_at=0.0),
    )
    machine.handle(Start())
    machine.handle(Tick())
    machine.handle(Observation([1, 2, 3]))
    while not machine.state.terminal:
        machine.handle(Tick())
    return machine


def test_the_pre_mission_check_flags_a_term_the_missions_contradict() -> None:
    records = [_mission(f"m-{k}", c, 1e-5, 2.0, k) for k, c in enumerate((3e-4, 3.1e-4, 2.9e-4))]
    history = lambda ks, power_on_s: stored_terms(records, ks, power_on_s)  # noqa: E731
    agreeing = _run_pre_mission(3e-4, history)
    assert agreeing.state == State.ACCEPTED and agreeing.motion_warnings == []
    flagged = _run_pre_mission(-3e-4, history)
    assert flagged.state == State.ACCEPTED  # flagged, not refused
    assert len(flagged.motion_warnings) == 1 and TERM in flagged.motion_warnings[0]
    assert flagged.outcome is not None and "disagrees with the 3 stored" in flagged.outcome.message

    def broken(ks: float, power_on_s: float | None) -> dict[str, Any]:
        raise DatabaseError("database unreachable")

    unchecked = _run_pre_mission(-3e-4, broken)
    assert unchecked.outcome is not None and "not checked" in unchecked.outcome.message
    with pytest.raises(InputError):
        Conditions(heading_deg=360.0)
