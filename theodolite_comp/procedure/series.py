"""Time series of samples, as every layer above the method handles them.

Integer nanosecond stamps (the messages' header stamps: measurement epochs),
one array per field. The offline tools read them from bags
(:mod:`theodolite_comp.io.bag_reading`), the nodes build them from their
buffers, the simulator writes them; the procedure consumes them.
Attitude is sorted by stamp and exact duplicates are dropped (counted), so it
can be interpolated to each theodolite epoch; theodolite measurements keep
their order, since each one must lead to one output.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TheodoliteSeries:
    """Theodolite measurements in bag order."""

    stamp_ns: IntArray
    target_id: NDArray[np.str_]
    azimuth: FloatArray
    elevation: FloatArray
    frame_id: NDArray[np.str_]

    def __len__(self) -> int:
        return int(self.stamp_ns.size)


@dataclass(frozen=True)
class AttitudeSeries:
    """Attitude samples sorted by stamp, duplicates removed."""

    stamp_ns: IntArray
    roll: FloatArray
    pitch: FloatArray
    heading: FloatArray
    source_topic: str
    duplicates_dropped: int = 0
    out_of_order: int = 0

    def __len__(self) -> int:
        return int(self.stamp_ns.size)


@dataclass(frozen=True)
class FixSeries:
    """GPS fixes sorted by stamp (sensor_msgs/NavSatFix)."""

    stamp_ns: IntArray
    latitude: FloatArray  # deg
    longitude: FloatArray  # deg
    altitude: FloatArray  # m, ellipsoidal (NavSatFix convention)
    covariance: FloatArray  # (n, 9) m^2, ENU
    status: NDArray[np.int8]

    def __len__(self) -> int:
        return int(self.stamp_ns.size)


def sorted_attitude_series(
    stamps: IntArray, r: FloatArray, p: FloatArray, h: FloatArray, topic: str
) -> AttitudeSeries:
    """Attitude samples sorted by stamp, repeated stamps dropped (both counted)."""
    out_of_order = int(np.count_nonzero(np.diff(stamps) < 0)) if stamps.size > 1 else 0
    if out_of_order:
        order = np.argsort(stamps, kind="stable")
        stamps, r, p, h = stamps[order], r[order], p[order], h[order]
    keep = np.ones(stamps.size, dtype=bool)
    keep[1:] = np.diff(stamps) != 0
    dropped = int(np.count_nonzero(~keep))
    if dropped:
        stamps, r, p, h = stamps[keep], r[keep], p[keep], h[keep]
    return AttitudeSeries(
        stamps, r, p, h, topic, duplicates_dropped=dropped, out_of_order=out_of_order
    )


def sorted_fix_series(
    stamps: IntArray,
    latitude: FloatArray,
    longitude: FloatArray,
    altitude: FloatArray,
    covariance: FloatArray,
    status: NDArray[np.int8],
) -> FixSeries:
    """GPS fixes sorted by stamp."""
    order = np.argsort(stamps, kind="stable")
    return FixSeries(
        stamp_ns=stamps[order],
        latitude=latitude[order],
        longitude=longitude[order],
        altitude=altitude[order],
        covariance=covariance[order],
        status=status[order],
    )
