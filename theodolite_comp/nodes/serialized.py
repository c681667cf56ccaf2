"""Measurements in and compensated angles out as CDR bytes, decoded and encoded in batches.

At 1 kHz rclpy's conversion of every message to and from a Python object (its
header, its stamp, every field set one by one) costs more than the batch's
computation. The nodes take ``theodolite/angles`` serialized
(``raw=True``) and decode a whole batch with :mod:`theodolite_comp.io.cdr_decoding`,
and publish ``theodolite/compensated`` serialized, encoded by the writer of the
offline ``compensate`` (:mod:`theodolite_comp.io.bag_writing`): a live output
and the bag record of the same compensation are the same bytes.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np

from theodolite_comp.io.bag_writing import compensated_columns, compensated_layout
from theodolite_comp.io.cdr_decoding import Fallback, Record, decode_records
from theodolite_comp.io.cdr_encoding import encode_records
from theodolite_comp.io.cdr_layout import CdrLayout, cdr_layout
from theodolite_comp.io.interfaces import typestore
from theodolite_comp.procedure.calibration_window import Measurement
from theodolite_comp.procedure.series import TheodoliteSeries
from theodolite_comp.procedure.stream_compensation import CompensatedBatch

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


def measurement_rows(records: Sequence[Record]) -> list[Measurement]:
    """Serialized TheodoliteAngles as (stamp ns, target id, azimuth, elevation, frame id)."""
    if not records:
        return []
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


def compensated_records(
    measurements: TheodoliteSeries, batch: CompensatedBatch, station_frame_id: str
) -> list[bytes]:
    """One serialized CompensatedAngles per measurement, in order (the bag's bytes)."""
    layout = _output_layout()
    columns = compensated_columns(layout, measurements, batch, station_frame_id)
    return encode_records(layout, columns, len(measurements))
