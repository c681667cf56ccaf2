"""Measurements in and compensated angles out as CDR bytes, (de)serialized by batch size.

At 1 kHz rclpy's conversion of every message to and from a Python object costs
more than the batch's computation. The nodes take ``theodolite/angles``
serialized (``raw=True``) and publish ``theodolite/compensated`` serialized.
A batch of :data:`VECTOR_BATCH` records or more is decoded and encoded column
by column (:mod:`theodolite_comp.io.cdr_decoding`, and the offline
``compensate``'s writer, :mod:`theodolite_comp.io.bag_writing`: 0.4-3 µs a
record, but some 150 µs of numpy set-up per batch); a smaller one, the usual
batch of a node that keeps up, one record at a time with :mod:`struct`
(:mod:`theodolite_comp.io.cdr_struct`, as the fusion node's states; rclpy's
deserializer for a record it would not take as it is). Both give the same values
and rosbags' bytes (tested against rclpy's: its serializer leaves the alignment
padding uninitialized where these write zeros): a live output decodes to the bag
record of the same compensation.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from rclpy.serialization import deserialize_message

from theodolite_comp.io.bag_writing import compensated_columns, compensated_layout
from theodolite_comp.io.cdr_decoding import Fallback, decode_records
from theodolite_comp.io.cdr_encoding import encode_records
from theodolite_comp.io.cdr_layout import CdrLayout, cdr_layout
from theodolite_comp.io.cdr_struct import RecordDecoder, RecordEncoder, path_picker, values_of
from theodolite_comp.io.interfaces import typestore
from theodolite_comp.procedure.calibration_window import Measurement
from theodolite_comp.procedure.series import TheodoliteSeries
from theodolite_comp.procedure.stream_compensation import CompensatedBatch
from theodolite_comp_msgs.msg import TheodoliteAngles

#: From this many records on, a batch is (de)serialized column-wise with numpy
#: (measured break-even against struct one record at a time: about 60 TheodoliteAngles,
#: 50 CompensatedAngles; against rclpy's typesupport it was 15 and 10).
VECTOR_BATCH = 48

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


@functools.cache
def _measurement_decoder() -> tuple[RecordDecoder, Callable[[tuple[Any, ...]], Any]]:
    """One TheodoliteAngles record's values (rclpy's deserializer for one it would not take
    as it is), and the measurement's among them."""
    layout, _ = _theodolite_decoding()
    decoder = RecordDecoder(
        layout, lambda raw: values_of(layout, deserialize_message(raw, TheodoliteAngles))
    )
    return decoder, path_picker(layout, _MEASUREMENT_PATHS)


def _measurement(values: tuple[Any, ...]) -> Measurement:
    sec, nanosec, target_id, azimuth, elevation, frame_id = values
    return (sec * 1_000_000_000 + nanosec, target_id, azimuth, elevation, frame_id)


def measurement_rows(records: Sequence[bytes]) -> list[Measurement]:
    """Serialized TheodoliteAngles as (stamp ns, target id, azimuth, elevation, frame id)."""
    if len(records) < VECTOR_BATCH:
        decoder, pick = _measurement_decoder()
        return [_measurement(pick(decoder.decode(r))) for r in records]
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


@functools.cache
def _output_encoder() -> RecordEncoder:
    return RecordEncoder(_output_layout())


def _serialized_messages(columns: Mapping[str, Any], count: int) -> list[bytes]:
    """CompensatedAngles one record at a time (struct) from the writer's columns."""
    layout = _output_layout()
    per_field = [
        (v.tolist(), True) if np.ndim(v := columns[p]) > 0 else (v, False) for p in layout.paths
    ]
    encode = _output_encoder().encode
    return [encode([v[i] if per_row else v for v, per_row in per_field]) for i in range(count)]


def compensated_records(
    measurements: TheodoliteSeries, batch: CompensatedBatch, station_frame_id: str
) -> list[bytes]:
    """One serialized CompensatedAngles per measurement, in order (the bag's values)."""
    layout = _output_layout()
    columns = compensated_columns(layout, measurements, batch, station_frame_id)
    if len(measurements) < VECTOR_BATCH:
        return _serialized_messages(columns, len(measurements))
    return encode_records(layout, columns, len(measurements))
