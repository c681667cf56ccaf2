"""The regression database's tables as typed SQLAlchemy 2 ORM classes.

This is the schema of the newest migration (`migrations.SCHEMA_VERSION`);
the migrations create it step by step, and a test checks that a migrated
database and these classes agree.

Angles are radians, times ns since the epoch (UTC), amplitudes degrees,
durations seconds. A NULL in a plain float column of `results` is NaN in the
record (SQLite cannot store NaN); a NULL in an optional column is None.
"""

from __future__ import annotations

from sqlalchemy import (
    BigInteger,
    CheckConstraint,
    Double,
    ForeignKey,
    Integer,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

from theodolite_comp.stored_text import NAME_LENGTH


class Base(DeclarativeBase):
    """Declarative base of the regression database."""


class SchemaVersionRow(Base):
    """One applied migration; the schema version is the largest `version`."""

    __tablename__ = "schema_version"

    version: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=False)
    description: Mapped[str] = mapped_column(String(200))
    applied_at_ns: Mapped[int] = mapped_column(BigInteger)


class CampaignRow(Base):
    """A campaign: a swing-table series, a voyage, a trial."""

    __tablename__ = "campaigns"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(NAME_LENGTH), unique=True)
    created_at_ns: Mapped[int] = mapped_column(BigInteger)

    runs: Mapped[list[RunRow]] = relationship(back_populates="campaign")


class RunRow(Base):
    """A run inside a campaign: one bag, one pre-mission procedure, one table session."""

    __tablename__ = "runs"
    __table_args__ = (UniqueConstraint("campaign_id", "name", name="uq_runs_campaign_name"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id", ondelete="RESTRICT"))
    name: Mapped[str] = mapped_column(String(NAME_LENGTH))
    created_at_ns: Mapped[int] = mapped_column(BigInteger)

    campaign: Mapped[CampaignRow] = relationship(back_populates="runs")


class ConditionsRow(Base):
    """The conditions of one result (`calibration_record.Conditions`)."""

    __tablename__ = "conditions"
    __table_args__ = (
        CheckConstraint(
            "source IN ('swing_table', 'pre_mission', 'mission')", name="ck_conditions_source"
        ),
        CheckConstraint(
            "sea_state IS NULL OR (sea_state >= 1 AND sea_state <= 5)",
            name="ck_conditions_sea_state",
        ),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    ks: Mapped[float | None] = mapped_column(Double, index=True)
    swing_roll_deg: Mapped[float | None] = mapped_column(Double)
    swing_pitch_deg: Mapped[float | None] = mapped_column(Double)
    swing_period_s: Mapped[float | None] = mapped_column(Double)
    power_on_s: Mapped[float | None] = mapped_column(Double)
    source: Mapped[str] = mapped_column(String(16))
    ship_id: Mapped[str] = mapped_column(String(NAME_LENGTH))
    device_id: Mapped[str] = mapped_column(String(NAME_LENGTH))
    sea_state: Mapped[int | None] = mapped_column(Integer)
    heading_deg: Mapped[float | None] = mapped_column(Double)
    speed_mps: Mapped[float | None] = mapped_column(Double)


class ResultRow(Base):
    """One calibration result (`calibration_record.CalibrationRecord`)."""

    __tablename__ = "results"
    __table_args__ = (
        CheckConstraint(
            "decision IN ('accepted', 'blended', 'extrapolated', 'failed', 'in_mission')",
            name="ck_results_decision",
        ),
        CheckConstraint("heading_estimator IN ('mean', 'rms')", name="ck_results_heading"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    calibration_id: Mapped[str] = mapped_column(String(NAME_LENGTH), unique=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="RESTRICT"))
    conditions_id: Mapped[int] = mapped_column(
        ForeignKey("conditions.id", ondelete="RESTRICT"), unique=True
    )
    stamp_ns: Mapped[int] = mapped_column(BigInteger, index=True)
    stored_at_ns: Mapped[int] = mapped_column(BigInteger)
    decision: Mapped[str] = mapped_column(String(16), index=True)
    message: Mapped[str] = mapped_column(Text)
    samples: Mapped[int] = mapped_column(Integer)
    heading_estimator: Mapped[str] = mapped_column(String(8))
    # CalibrationResult's floats: NULL is NaN (one column each, not one AttitudeErrors).
    err_roll: Mapped[float | None] = mapped_column(Double)
    err_pitch: Mapped[float | None] = mapped_column(Double)
    err_heading: Mapped[float | None] = mapped_column(Double)
    fusion_roll: Mapped[float | None] = mapped_column(Double)
    fusion_pitch: Mapped[float | None] = mapped_column(Double)
    sea_state_ks: Mapped[float | None] = mapped_column(Double)
    rms_azimuth_before: Mapped[float | None] = mapped_column(Double)
    rms_elevation_before: Mapped[float | None] = mapped_column(Double)
    rms_azimuth_after: Mapped[float | None] = mapped_column(Double)
    rms_elevation_after: Mapped[float | None] = mapped_column(Double)
    # Standard errors: NULL is "not estimated". The columns keep the first schema's
    # names (``_se``); the records call them ``_stddev``, as CalibrationResult does.
    err_roll_stddev: Mapped[float | None] = mapped_column("err_roll_se", Double)
    err_pitch_stddev: Mapped[float | None] = mapped_column("err_pitch_se", Double)
    err_heading_stddev: Mapped[float | None] = mapped_column("err_heading_se", Double)
    fusion_roll_stddev: Mapped[float | None] = mapped_column("fusion_roll_se", Double)
    fusion_pitch_stddev: Mapped[float | None] = mapped_column("fusion_pitch_se", Double)
    # The four segment regressions of Eq. 8 and their sample counts.
    err_pitch_from_azimuth: Mapped[float | None] = mapped_column(Double)
    err_roll_from_azimuth: Mapped[float | None] = mapped_column(Double)
    err_pitch_from_elevation: Mapped[float | None] = mapped_column(Double)
    err_roll_from_elevation: Mapped[float | None] = mapped_column(Double)
    samples_pitch_from_azimuth: Mapped[int] = mapped_column(Integer)
    samples_roll_from_azimuth: Mapped[int] = mapped_column(Integer)
    samples_pitch_from_elevation: Mapped[int] = mapped_column(Integer)
    samples_roll_from_elevation: Mapped[int] = mapped_column(Integer)
    # Which estimator gave each parameter, the design's condition number, and the
    # covariance of the parameters as JSON (``ParameterCovariance.to_json_dict``).
    estimator: Mapped[str] = mapped_column(String(NAME_LENGTH), server_default="")
    condition_number: Mapped[float | None] = mapped_column(Double)
    covariance: Mapped[str | None] = mapped_column(Text)
    # The clock offset in force (s) and its standard error (NULL: not estimated).
    time_offset: Mapped[float] = mapped_column(Double, server_default="0")
    time_offset_stddev: Mapped[float | None] = mapped_column(Double)
    # "topic: reason" → samples not used, JSON text (migration 5).
    excluded: Mapped[str] = mapped_column(Text, server_default="{}")
    # The motion terms (JSON, NULL: constants only) and the selection's verdicts (migration 6).
    motion: Mapped[str | None] = mapped_column(Text)
    motion_selection: Mapped[str] = mapped_column(Text, server_default="")

    run: Mapped[RunRow] = relationship()
    conditions: Mapped[ConditionsRow] = relationship()
