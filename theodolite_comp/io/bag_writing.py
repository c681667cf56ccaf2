"""Compensated measurements as `theodolite/compensated` messages in a bag (CONTRACT)."""

from __future__ import annotations

from collections.abc import Callable

from theodolite_comp.io.bag_files import BagWriter
from theodolite_comp.io.interfaces import typestore
from theodolite_comp.procedure.series import TheodoliteSeries
from theodolite_comp.procedure.stream_compensation import CompensatedBatch

COMPENSATED_TOPIC = "/theodolite/compensated"
COMPENSATED_TYPE = "theodolite_comp_msgs/msg/CompensatedAngles"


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

    Returns:
        The number of messages written (= the number of measurements).
    """
    store = typestore()
    cls = store.types[COMPENSATED_TYPE]
    header_cls = store.types["std_msgs/msg/Header"]
    time_cls = store.types["builtin_interfaces/msg/Time"]
    r = batch.result
    columns = zip(
        measurements.stamp_ns.tolist(),
        measurements.target_id.tolist(),
        r.azimuth.tolist(),
        r.elevation.tolist(),
        r.raw_azimuth.tolist(),
        r.raw_elevation.tolist(),
        r.correction_azimuth.tolist(),
        r.correction_elevation.tolist(),
        r.status.tolist(),
        r.azimuth_stddev.tolist(),
        r.elevation_stddev.tolist(),
        strict=True,
    )
    total = len(measurements)
    writer.add_topic(topic, COMPENSATED_TYPE)
    # One message per iteration: the writer's API is per message; the math is done.
    for n, (stamp, target, az, el, raw_az, raw_el, c_az, c_el, status, s_az, s_el) in enumerate(
        columns
    ):
        header = header_cls(
            stamp=time_cls(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000),
            frame_id=station_frame_id,
        )
        msg = cls(
            header=header,
            target_id=target,
            azimuth=az,
            elevation=el,
            raw_azimuth=raw_az,
            raw_elevation=raw_el,
            correction_azimuth=c_az,
            correction_elevation=c_el,
            calibration_id=r.calibration_id,
            status=status,
            azimuth_stddev=s_az,
            elevation_stddev=s_el,
        )
        writer.write(topic, COMPENSATED_TYPE, stamp, msg)
        if progress is not None and n % 20000 == 0:
            progress(n, total)
    if progress is not None:
        progress(total, total)
    return total
