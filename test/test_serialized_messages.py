"""The nodes' serialized inputs and outputs agree with rclpy's own (de)serialization.

Measurements serialized by rclpy decode to the messages' values, and compensated
results encode to records of the length rclpy serializes for the same
CompensatedAngles, built here field by field, that decode to the same values:
below and above the batch size where the nodes switch from rclpy's typesupport
to the column-wise numpy code.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from theodolite_comp.method.compensation import INVALID, compensate
from theodolite_comp.nodes.serialized import (
    VECTOR_BATCH,
    compensated_records,
    measurement_rows,
)
from theodolite_comp.procedure.series import TheodoliteSeries
from theodolite_comp.procedure.stream_compensation import CompensatedBatch
from theodolite_comp_msgs.msg import CompensatedAngles, TheodoliteAngles

SIZES = [1, VECTOR_BATCH - 1, VECTOR_BATCH, 3 * VECTOR_BATCH + 1]
IDS = ["T1", "", "Ω-mast", "a" * 37, "buoy 7"]


def _measurements(n: int, rng: np.random.Generator) -> list[TheodoliteAngles]:
    out = []
    for i in range(n):
        m = TheodoliteAngles(
            target_id=IDS[i % len(IDS)],
            azimuth=float(rng.uniform(-6.3, 6.3)),
            elevation=float(rng.uniform(-1.5, 1.5)),
        )
        m.header.stamp.sec = int(rng.integers(0, 2**31 - 1))
        m.header.stamp.nanosec = int(rng.integers(0, 10**9))
        m.header.frame_id = ("deck", "", "théodolite")[i % 3]
        out.append(m)
    return out


@pytest.mark.parametrize("n", SIZES)
def test_measurements_decode_to_the_messages_values(n: int) -> None:
    msgs = _measurements(n, np.random.default_rng(n))
    rows = measurement_rows([serialize_message(m) for m in msgs])
    expected = [
        (
            m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec,
            m.target_id,
            m.azimuth,
            m.elevation,
            m.header.frame_id,
        )
        for m in msgs
    ]
    assert rows == expected


@pytest.mark.parametrize("n", SIZES)
def test_outputs_are_the_bytes_rclpy_serializes(n: int) -> None:
    rng = np.random.default_rng(100 + n)
    msgs = _measurements(n, rng)
    stamps = np.array(
        [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in msgs], np.int64
    )
    a = np.array([m.azimuth for m in msgs])
    e = np.array([m.elevation for m in msgs])
    roll, pitch, heading = (rng.normal(0.0, 0.05, n) for _ in range(3))
    result = compensate(a, e, roll, pitch, heading % (2 * np.pi), calibration=None)
    status = result.status.copy()
    status[::4] = INVALID  # some of each
    result = type(result)(**{**result.__dict__, "status": status})
    series = TheodoliteSeries(
        stamps,
        np.array([m.target_id for m in msgs], dtype=np.str_),
        a,
        e,
        np.array([m.header.frame_id for m in msgs], dtype=np.str_),
    )
    batch = CompensatedBatch(result, np.zeros(n, np.uint8), ())
    got = compensated_records(series, batch, "station")

    expected = []
    for i, m in enumerate(msgs):
        out = CompensatedAngles()
        out.header.stamp = m.header.stamp
        out.header.frame_id = "station"
        out.target_id = m.target_id
        out.azimuth = float(result.azimuth[i])
        out.elevation = float(result.elevation[i])
        out.raw_azimuth = float(result.raw_azimuth[i])
        out.raw_elevation = float(result.raw_elevation[i])
        out.correction_azimuth = float(result.correction_azimuth[i])
        out.correction_elevation = float(result.correction_elevation[i])
        out.calibration_id = result.calibration_id
        out.status = int(status[i])
        out.azimuth_stddev = float(result.azimuth_stddev[i])
        out.elevation_stddev = float(result.elevation_stddev[i])
        expected.append(serialize_message(out))
    # rclpy's serializer leaves the alignment padding uninitialized: compare the lengths
    # and every field of what each decodes to.
    assert [len(g) for g in got] == [len(x) for x in expected]
    assert [_fields(g) for g in got] == [_fields(x) for x in expected]


def _fields(record: bytes) -> tuple[object, ...]:
    m = deserialize_message(record, CompensatedAngles)
    floats = [
        m.azimuth,
        m.elevation,
        m.raw_azimuth,
        m.raw_elevation,
        m.correction_azimuth,
        m.correction_elevation,
        m.azimuth_stddev,
        m.elevation_stddev,
    ]
    return (
        m.header.stamp.sec,
        m.header.stamp.nanosec,
        m.header.frame_id,
        m.target_id,
        m.calibration_id,
        m.status,
        *("nan" if math.isnan(f) else f for f in floats),
    )
