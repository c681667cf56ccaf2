"""rosbags (from msg_defs' .msg text) and rclpy (rosidl-generated) agree byte for byte.

"Byte for byte" outside CDR alignment padding: Fast CDR leaves padding bytes
uninitialised (seen: fragments of "rtps" in them), rosbags writes zeros.
"""

from __future__ import annotations

import pytest
from rclpy.serialization import deserialize_message, serialize_message

from theodolite_comp.io.interfaces import MESSAGE_TYPES, typestore

from message_values import (
    as_values,
    assert_cdr_equal,
    rclpy_class,
    rclpy_message,
    rosbags_message,
    values_for,
)


@pytest.mark.parametrize("typename", MESSAGE_TYPES)
def test_rclpy_bytes_decode_in_rosbags(typename: str) -> None:
    store = typestore()
    values = values_for(store, typename)
    raw = bytes(serialize_message(rclpy_message(store, typename, values)))
    decoded = store.deserialize_cdr(raw, typename)
    assert as_values(store, typename, decoded) == values
    assert_cdr_equal(store, typename, bytes(store.serialize_cdr(decoded, typename)), raw)


@pytest.mark.parametrize("typename", MESSAGE_TYPES)
def test_rosbags_bytes_decode_in_rclpy(typename: str) -> None:
    store = typestore()
    values = values_for(store, typename, seed=7)
    raw = bytes(store.serialize_cdr(rosbags_message(store, typename, values), typename))
    decoded = deserialize_message(raw, rclpy_class(typename))
    assert as_values(store, typename, decoded) == values
    assert_cdr_equal(store, typename, bytes(serialize_message(decoded)), raw)


def test_constants_match() -> None:
    from theodolite_comp_msgs.msg import CompensatedAngles

    consts, _ = typestore().fielddefs["theodolite_comp_msgs/msg/CompensatedAngles"]
    assert (
        {name: value for name, _, value in consts}
        == {
            "COMPENSATED": CompensatedAngles.COMPENSATED,
            "UNCOMPENSATED": CompensatedAngles.UNCOMPENSATED,
            "INVALID": CompensatedAngles.INVALID,
        }
        == {"COMPENSATED": 0, "UNCOMPENSATED": 1, "INVALID": 2}
    )


def test_contract_fields_present() -> None:
    """Every field CONTRACT.md promises, with its type, in order."""
    contract = {
        "TheodoliteAngles": [
            ("header", "std_msgs/Header"),
            ("target_id", "string"),
            ("azimuth", "double"),
            ("elevation", "double"),
        ],
        "ShipAttitude": [
            ("header", "std_msgs/Header"),
            ("roll", "double"),
            ("pitch", "double"),
            ("heading", "double"),
        ],
        "CompensatedAngles": [
            ("header", "std_msgs/Header"),
            ("target_id", "string"),
            ("azimuth", "double"),
            ("elevation", "double"),
            ("raw_azimuth", "double"),
            ("raw_elevation", "double"),
            ("correction_azimuth", "double"),
            ("correction_elevation", "double"),
            ("calibration_id", "string"),
            ("status", "uint8"),
        ],
        "CalibrationResult": [
            ("header", "std_msgs/Header"),
            ("calibration_id", "string"),
            ("decision", "string"),
            ("err_roll", "double"),
            ("err_pitch", "double"),
            ("err_heading", "double"),
            ("fusion_roll", "double"),
            ("fusion_pitch", "double"),
            ("sea_state_ks", "double"),
            ("rms_azimuth_before", "double"),
            ("rms_elevation_before", "double"),
            ("rms_azimuth_after", "double"),
            ("rms_elevation_after", "double"),
            ("samples", "uint32"),
            ("message", "string"),
        ],
    }
    for name, fields in contract.items():
        actual = list(
            rclpy_class(f"theodolite_comp_msgs/msg/{name}").get_fields_and_field_types().items()
        )
        assert actual[: len(fields)] == fields, name
