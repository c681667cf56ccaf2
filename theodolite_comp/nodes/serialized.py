"""Measurements in and compensated angles out as CDR bytes, (de)serialized by batch size.

At 1 kHz rclpy's conversion of every message to and from a Python object costs
more than the batch's computation. The nodes take ``theodolite/angles``
serialized (``raw=True``) and publish ``theodolite/compensated`` serialized.
A batch of :data:`VECTOR_BATCH` records or more is decoded and encoded column
by column (:mod:`theodolite_comp.io.cdr_decoding`, and the offline
``compensate``'s writer, :mod:`theodolite_comp.io.bag_writing`: 0.4-3 µs a
record, but some 150 µs of numpy set-up per batch); a smaller one, the usual
batch of a node that keeps up, by rclpy's C typesupport one message at a time
(12-15 µs each). Both give the same values (tested; rclpy leaves the alignment
padding uninitialized where the column-wise encoder writes zeros): a live output
decodes to the bag record of the same compensation.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message

from theodolite_comp.io.bag_writing import compensated_columns, compensated_layout
from theodolite_comp.io.cdr_decoding import Fallback, decode_records
from theodolite_comp.io.cdr_encoding import encode_records
from theodolite_comp.io.cdr_layout import CdrLayout, cdr_layout
from theodolite_comp.io.interfaces import typestore
from theodolite_comp.nodes.ros_support import stamp_ns
from theodolite_comp.procedure.calibration_window import Measurement
from theodolite_comp.procedure.series import TheodoliteSeries
from theodolite_comp.procedure.stream_compensation import CompensatedBatch
from theodolite_comp_msgs.msg import CompensatedAngles, TheodoliteAngles

#: From this many records on, a batch is (de)serialized column-wise with numpy
#: (measured break-even: 15 TheodoliteAngles, 10 CompensatedAngles).
VECTOR_BATCH = 16

THEODOLITE_TYPE = "theodolite_comp_msgs/msg/TheodoliteAngles"
_MEASUREMENT_PATHS = (
    "header.stamp.sec",
    "header.stamp.nanosec",
    "target_id",
    "azimuth",
    "elevation",
    "header.frame_id",
)


@functools.cache
def _theodolite_decoding() -> tuple[CdrLayout, Fallback]:
    store = typestore()
    layout = cdr_layout(store, THEODOLITE_TYPE)
    assert layout is not None, "TheodoliteAngles has only fixed-size fields and strings"
    return layout, lambda raw: store.deserialize_cdr(bytes(raw), THEODOLITE_TYPE)


def _measurement(msg: TheodoliteAngles) -> Measurement:
    return (
        stamp_ns(msg.header.stamp),
        msg.target_id,
        msg.azimuth,
        msg.elevation,
        msg.header.frame_id,
    )


def measurement_rows(records: Sequence[bytes]) -> list[Measurement]:
    """Serialized TheodoliteAngles as (stamp ns, target id, azimuth, elevation, frame id)."""
    if len(records) < VECTOR_BATCH:
        return [_measurement(deserialize_message(r, TheodoliteAngles)) for r in records]
    layout, fallback = _theodolite_decoding()
    c = decode_records(records, layout, _MEASUREMENT_PATHS, fallback).columns
    stamps = c["header.stamp.sec"].astype(np.int64) * 1_000_000_000 + c["header.stamp.nanosec"]
    return list(
        zip(
            stamps.tolist(),
            c["target_id"].tolist(),
            c["azimuth"].tolist(),
            c["elevation"].tolist(),
            c["header.frame_id"].tolist(),
            strict=True,
        )
    )


@functools.cache
def _output_layout() -> CdrLayout:
    return compensated_layout()


def _serialized_messages(columns: Mapping[str, Any], count: int) -> list[bytes]:
    """CompensatedAngles built field by field from the writer's columns, serialized by rclpy."""
    fields = []
    for path, value in columns.items():
        *parents, leaf = path.split(".")
        per_row = np.ndim(value) > 0
        fields.append((parents, leaf, value.tolist() if per_row else value, per_row))
    out = []
    for i in range(count):
        msg = CompensatedAngles()
        for parents, leaf, value, per_row in fields:
            owner = msg
            for name in parents:
                owner = getattr(owner, name)
            setattr(owner, leaf, value[i] if per_row else value)
        out.append(serialize_message(msg))
    return out


def compensated_records(
    measurements: TheodoliteSeries, batch: CompensatedBatch, station_frame_id: str
) -> list[bytes]:
    """One serialized CompensatedAngles per measurement, in order (the bag's values)."""
    layout = _output_layout()
    columns = compensated_columns(layout, measurements, batch, station_frame_id)
    if len(measurements) < VECTOR_BATCH:
        return _serialized_messages(columns, len(measurements))
    return encode_records(layout, columns, len(measurements))
