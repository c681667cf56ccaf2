"""Compensated measurements as `/theodolite/compensated` messages in a bag (CONTRACT)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from theodolite_comp.io.bag_files import BagWriter
from theodolite_comp.io.cdr_encoding import encode_records
from theodolite_comp.io.cdr_layout import CdrLayout, cdr_layout
from theodolite_comp.io.interfaces import typestore
from theodolite_comp.procedure.series import TheodoliteSeries
from theodolite_comp.procedure.stream_compensation import CompensatedBatch

COMPENSATED_TOPIC = "/theodolite/compensated"
COMPENSATED_TYPE = "theodolite_comp_msgs/msg/CompensatedAngles"

#: Messages encoded and written at once: bounds the output bytes held in memory.
CHUNK_MESSAGES = 65536


def compensated_layout() -> CdrLayout:
    """The CDR layout of CompensatedAngles as this package defines it (io/interfaces.py)."""
    layout = cdr_layout(typestore(), COMPENSATED_TYPE)
    assert layout is not None, "CompensatedAngles has only fixed-size fields and strings"
    return layout


def compensated_columns(
    layout: CdrLayout,
    measurements: TheodoliteSeries,
    batch: CompensatedBatch,
    station_frame_id: str,
) -> dict[str, Any]:
    """A value (or a column) for every field of CompensatedAngles.

    The header carries the measurement's stamp and the station frame, target_id
    the measurement's; every other field is the compensation result's attribute
    of the same name, so a field added to both the `.msg` and the result is
    written without code here. A field of the message that the result lacks is
    left out: :func:`encode_records` then refuses it by name.
    """
    stamps = measurements.stamp_ns
    sec, nanosec = np.divmod(stamps, 1_000_000_000)
    columns: dict[str, Any] = {
        "header.stamp.sec": sec,
        "header.stamp.nanosec": nanosec,
        "header.frame_id": station_frame_id,
        "target_id": measurements.target_id,
    }
    for path in layout.paths:
        if path not in columns and hasattr(batch.result, path):
            columns[path] = getattr(batch.result, path)
    return columns


def _rows(columns: dict[str, Any], start: int, stop: int, total: int) -> dict[str, Any]:
    """Messages `start` to `stop` of every per-message column; single values kept."""
    return {
        path: value[start:stop] if np.ndim(value) and len(value) == total else value
        for path, value in columns.items()
    }


def write_compensated(
    writer: BagWriter,
    measurements: TheodoliteSeries,
    batch: CompensatedBatch,
    *,
    station_frame_id: str = "station",
    topic: str = COMPENSATED_TOPIC,
    progress: Callable[[int, int], None] | None = None,
) -> int:
    """Write one CompensatedAngles per measurement, stamped with the measurement's epoch.

    Encoded CHUNK_MESSAGES at a time with :func:`encode_records` (bytes equal
    to rosbags' serializer), so memory does not grow with the bag's length.

    Returns:
        The number of messages written (= the number of measurements).

    Raises:
        InputError: A field of the message has no value in the result, or a
            value its type cannot hold (e.g. a stamp beyond int32 seconds).
    """
    layout = compensated_layout()
    columns = compensated_columns(layout, measurements, batch, station_frame_id)
    # A bag's log time is uint64 ns: a measurement stamped before 1970 is logged at 0, its
    # header keeping its own stamp (and INVALID: stamp_range.STAMP_FAR).
    stamps = np.maximum(measurements.stamp_ns, 0)
    total = len(measurements)
    writer.add_topic(topic, COMPENSATED_TYPE)
    for start in range(0, total, CHUNK_MESSAGES):
        stop = min(start + CHUNK_MESSAGES, total)
        records = encode_records(layout, _rows(columns, start, stop, total), stop - start)
        writer.write_raw_many(topic, COMPENSATED_TYPE, stamps[start:stop].tolist(), records)
        if progress is not None:
            progress(stop, total)
    if progress is not None:
        progress(total, total)
    return total
