"""CalibrationRecord and Conditions: validation, JSON and flat-row round trips."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import pytest

from theodolite_comp.errors import InputError
from theodolite_comp.procedure.calibration_record import (
    CONDITION_FIELD_KINDS,
    FLAT_FIELDS,
    RECORD_FIELD_KINDS,
    CalibrationRecord,
    Conditions,
)

# CONTRACT.md, msg/CalibrationResult.msg, without the header.
CONTRACT_FIELDS = (
    "calibration_id",
    "decision",
    "err_roll",
    "err_pitch",
    "err_heading",
    "fusion_roll",
    "fusion_pitch",
    "sea_state_ks",
    "rms_azimuth_before",
    "rms_elevation_before",
    "rms_azimuth_after",
    "rms_elevation_after",
    "samples",
    "message",
)


def make_conditions(**overrides: Any) -> Conditions:
    values: dict[str, Any] = {
        "ks": 0.76,
        "swing_roll_deg": 1.2,
        "swing_pitch_deg": 0.4,
        "swing_period_s": 9.5,
        "power_on_s": 5400.0,
        "source": "pre_mission",
        "ship_id": "ship-1",
        "device_id": "theo-A",
        "sea_state": 1,
    }
    values.update(overrides)
    return Conditions(**values)


def make_record(**overrides: Any) -> CalibrationRecord:
    conditions = overrides.pop("conditions", None) or make_conditions()
    values: dict[str, Any] = {
        "calibration_id": "cal-001",
        "decision": "accepted",
        "err_roll": 1.1e-4,
        "err_pitch": -0.9e-4,
        "err_heading": 3.3e-4,
        "fusion_roll": 0.55,
        "fusion_pitch": 0.45,
        "sea_state_ks": (
            conditions.ks
            if isinstance(conditions, Conditions) and conditions.ks is not None
            else math.nan
        ),
        "rms_azimuth_before": 2.0e-4,
        "rms_elevation_before": 1.4e-4,
        "rms_azimuth_after": 0.5e-4,
        "rms_elevation_after": 0.2e-4,
        "samples": 1234,
        "message": "agrees with the extrapolation",
        "stamp_ns": 1_700_000_000_123_456_789,
        "conditions": conditions,
        "heading_estimator": "mean",
        "err_roll_stddev": 1e-6,
        "err_pitch_stddev": 2e-6,
        "err_heading_stddev": 3e-6,
        "fusion_roll_stddev": 0.05,
        "fusion_pitch_stddev": None,
        "err_pitch_from_azimuth": -0.8e-4,
        "err_roll_from_azimuth": 1.0e-4,
        "err_pitch_from_elevation": -1.0e-4,
        "err_roll_from_elevation": None,
        "samples_pitch_from_azimuth": 40,
        "samples_roll_from_azimuth": 35,
        "samples_pitch_from_elevation": 50,
        "samples_roll_from_elevation": 0,
    }
    values.update(overrides)
    return CalibrationRecord(**values)


def failed_record() -> CalibrationRecord:
    return make_record(
        calibration_id="cal-failed",
        decision="failed",
        err_roll=math.nan,
        err_pitch=math.nan,
        err_heading=math.nan,
        fusion_roll=math.nan,
        fusion_pitch=math.nan,
        sea_state_ks=math.nan,
        rms_azimuth_after=math.nan,
        rms_elevation_after=math.nan,
        message="no observation possible",
        conditions=make_conditions(ks=None, swing_period_s=None),
    )


def test_json_dict_has_every_contract_field_at_top_level() -> None:
    data = make_record().to_json_dict()
    for name in CONTRACT_FIELDS:
        assert name in data, name
    assert data["decision"] == "accepted"
    assert isinstance(data["conditions"], dict)
    assert data["conditions"]["ks"] == 0.76


@pytest.mark.parametrize("record", [make_record(), failed_record()], ids=["accepted", "failed"])
def test_json_round_trip_is_equal(record: CalibrationRecord) -> None:
    text = json.dumps(record.to_json_dict(), allow_nan=False)  # strict JSON: NaN is null
    back = CalibrationRecord.from_json_dict(json.loads(text))
    assert back == record
    assert hash(back) == hash(record)


def test_failed_record_writes_nan_as_null() -> None:
    data = failed_record().to_json_dict()
    assert data["err_roll"] is None
    assert data["sea_state_ks"] is None
    back = CalibrationRecord.from_json_dict(data)
    assert math.isnan(back.err_roll)


def test_extra_json_keys_are_ignored() -> None:
    data = make_record().to_json_dict()
    data["header"] = {"stamp": 1}
    data["campaign"] = "x"
    assert CalibrationRecord.from_json_dict(data) == make_record()


@pytest.mark.parametrize("field", ["err_roll", "samples", "message", "stamp_ns", "conditions"])
def test_missing_json_field_is_named(field: str) -> None:
    data = make_record().to_json_dict()
    del data[field]
    with pytest.raises(InputError, match=f"field '{field}' is missing"):
        CalibrationRecord.from_json_dict(data)


def test_missing_conditions_field_is_named() -> None:
    data = make_record().to_json_dict()
    conditions = data["conditions"]
    assert isinstance(conditions, dict)
    del conditions["power_on_s"]
    with pytest.raises(InputError, match=r"field 'conditions\.power_on_s' is missing"):
        CalibrationRecord.from_json_dict(data)


@pytest.mark.parametrize(
    ("field", "value", "expected"),
    [
        ("err_roll", "0.1", "a number"),
        ("err_roll", True, "a number"),
        ("samples", 12.0, "an integer"),
        ("samples", "12", "an integer"),
        ("message", 3, "a string"),
        ("decision", None, "a string"),
        ("stamp_ns", None, "an integer"),
        ("err_roll_stddev", [1.0], "a number"),
    ],
)
def test_wrong_typed_json_field_is_named(field: str, value: object, expected: str) -> None:
    data = make_record().to_json_dict()
    data[field] = value
    with pytest.raises(InputError, match=f"field '{field}'.*{expected}"):
        CalibrationRecord.from_json_dict(data)


def test_out_of_range_json_value_is_named() -> None:
    data = make_record().to_json_dict()
    data["fusion_roll"] = 1.5
    with pytest.raises(InputError, match=r"field 'fusion_roll'.*\[0, 1\]"):
        CalibrationRecord.from_json_dict(data)


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"calibration_id": ""}, "calibration_id"),
        ({"calibration_id": "x" * 129}, "calibration_id"),
        ({"decision": "maybe"}, "decision"),
        ({"err_pitch": math.nan}, "err_pitch"),
        ({"err_heading": math.inf}, "err_heading"),
        ({"fusion_pitch": -0.1}, "fusion_pitch"),
        ({"rms_azimuth_before": -1e-6}, "rms_azimuth_before"),
        ({"samples": -1}, "samples"),
        ({"samples": 1.0}, "samples"),
        ({"stamp_ns": -5}, "stamp_ns"),
        ({"heading_estimator": "median"}, "heading_estimator"),
        ({"err_roll_stddev": -1e-7}, "err_roll_stddev"),
        ({"err_roll_stddev": math.nan}, "err_roll_stddev"),
        ({"err_pitch_from_azimuth": math.nan}, "err_pitch_from_azimuth"),
        ({"samples_roll_from_elevation": -3}, "samples_roll_from_elevation"),
        ({"sea_state_ks": 0.9}, "sea_state_ks"),
        ({"sea_state_ks": math.nan}, "sea_state_ks"),
        ({"conditions": "calm"}, "conditions"),
    ],
)
def test_record_validation_names_the_field(overrides: dict[str, Any], field: str) -> None:
    with pytest.raises(InputError, match=rf"CalibrationRecord\.{field}:"):
        make_record(**overrides)


def test_failed_needs_a_message() -> None:
    with pytest.raises(InputError, match=r"CalibrationRecord\.message"):
        dataclasses.replace(failed_record(), message="  ")


def test_ks_must_match_conditions() -> None:
    with pytest.raises(InputError, match="sea_state_ks"):
        make_record(conditions=make_conditions(ks=None), sea_state_ks=0.76)
    record = make_record(conditions=make_conditions(ks=None), sea_state_ks=math.nan)
    assert math.isnan(record.sea_state_ks)


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"ks": -0.1}, "ks"),
        ({"ks": math.nan}, "ks"),
        ({"swing_roll_deg": -1.0}, "swing_roll_deg"),
        ({"swing_period_s": 0.0}, "swing_period_s"),
        ({"power_on_s": -1.0}, "power_on_s"),
        ({"source": "dock"}, "source"),
        ({"ship_id": 5}, "ship_id"),
        ({"sea_state": 0}, "sea_state"),
        ({"sea_state": 6}, "sea_state"),
        ({"sea_state": 2.0}, "sea_state"),
    ],
)
def test_conditions_validation_names_the_field(overrides: dict[str, Any], field: str) -> None:
    with pytest.raises(InputError, match=rf"Conditions\.{field}:"):
        make_conditions(**overrides)


def test_numbers_are_normalized_to_float() -> None:
    record = make_record(err_roll=1, fusion_roll=1)
    assert isinstance(record.err_roll, float)
    assert isinstance(record.fusion_roll, float)


def test_flat_text_round_trip() -> None:
    for record in (make_record(), failed_record()):
        flat = record.to_flat_dict()
        assert tuple(flat) == FLAT_FIELDS
        text = {
            k: ""
            if v is None
            else (repr(v) if isinstance(v, float) and not math.isnan(v) else str(v))
            for k, v in flat.items()
        }
        assert CalibrationRecord.from_text_row(text) == record


def test_text_row_errors_name_the_field() -> None:
    text = {k: "" if v is None else str(v) for k, v in make_record().to_flat_dict().items()}
    bad = dict(text, samples="many")
    with pytest.raises(InputError, match="field 'samples': expected an integer"):
        CalibrationRecord.from_text_row(bad)
    bad = dict(text, **{"conditions.sea_state": "9"})
    with pytest.raises(InputError, match=r"field 'conditions\.sea_state'"):
        CalibrationRecord.from_text_row(bad)
    missing = dict(text)
    del missing["err_heading"]
    with pytest.raises(InputError, match="field 'err_heading' is missing"):
        CalibrationRecord.from_text_row(missing)


def test_equality_counts_nan_as_equal_and_sees_differences() -> None:
    assert failed_record() == failed_record()
    assert make_record() != make_record(err_roll=1.2e-4)
    assert make_record() != make_record(conditions=make_conditions(ship_id="other"))
    assert len({failed_record(), failed_record()}) == 1


def test_in_force() -> None:
    assert make_record().in_force
    assert make_record(decision="blended").in_force
    assert not failed_record().in_force


def test_the_csv_header_keeps_its_columns_in_order() -> None:
    # The export's header (db export, CSV): CalibrationResult's fields, the
    # extras, the conditions; written out here, not derived, so that a field
    # added, renamed or moved in a dataclass shows as a changed export format.
    segments = "pitch_from_azimuth roll_from_azimuth pitch_from_elevation roll_from_elevation"
    result = "calibration_id decision err_roll err_pitch err_heading fusion_roll fusion_pitch"
    result += " sea_state_ks rms_azimuth_before rms_elevation_before rms_azimuth_after"
    result += " rms_elevation_after samples message stamp_ns"
    extras = (
        "heading_estimator err_roll_stddev err_pitch_stddev err_heading_stddev fusion_roll_stddev"
    )
    extras += " fusion_pitch_stddev"
    later = "estimator condition_number covariance time_offset time_offset_stddev excluded"
    later += " motion motion_selection"
    conditions = "ks swing_roll_deg swing_pitch_deg swing_period_s power_on_s source ship_id"
    conditions += " device_id sea_state heading_deg speed_mps"
    expected = (
        *result.split(),
        *extras.split(),
        *(f"err_{s}" for s in segments.split()),
        *(f"samples_{s}" for s in segments.split()),
        *later.split(),
        *(f"conditions.{c}" for c in conditions.split()),
    )
    assert expected == FLAT_FIELDS
    assert RECORD_FIELD_KINDS["covariance"] == "covariance"
    assert RECORD_FIELD_KINDS["err_roll_stddev"] == "opt_float"
    assert RECORD_FIELD_KINDS["samples_roll_from_elevation"] == "int"
    assert CONDITION_FIELD_KINDS["sea_state"] == "opt_int"
    assert CONDITION_FIELD_KINDS["source"] == "source"


def test_an_export_with_the_earlier_field_names_reads_the_same() -> None:
    # Exports written before the standard errors were called *_stddev named them *_se.
    record = make_record()
    assert record.err_roll_stddev is not None
    old = {"err_roll_stddev": "err_roll_se", "fusion_pitch_stddev": "fusion_pitch_se"}
    document = {old.get(k, k): v for k, v in record.to_json_dict().items()}
    assert "err_roll_se" in document and "err_roll_stddev" not in document
    assert CalibrationRecord.from_json_dict(document) == record
    flat = record.to_flat_dict()
    text = {
        old.get(k, k): "" if v is None else (repr(v) if isinstance(v, float) else str(v))
        for k, v in flat.items()
    }
    back = CalibrationRecord.from_text_row(text)
    assert back.err_roll_stddev == record.err_roll_stddev
    assert back.fusion_pitch_stddev == record.fusion_pitch_stddev


def test_a_csv_export_with_a_long_excluded_field_imports(tmp_path: Any) -> None:
    """760 distinct unknown target ids made an `excluded` field over csv's 128 KB limit."""
    from theodolite_comp.database.exchange import StoredResult, read_csv, write_csv

    excluded = {f"theodolite: unknown target id {'T' * 160}{i:04d}": 1 for i in range(760)}
    record = make_record(excluded=excluded)
    path = tmp_path / "x.csv"
    write_csv([StoredResult(record=record, campaign="c", run="r")], path)
    assert max(len(line) for line in path.read_text(encoding="utf-8").splitlines()) > 131072
    (back,) = read_csv(path, default_campaign="d", default_run="d")
    assert back.record == record and back.record.excluded == excluded
