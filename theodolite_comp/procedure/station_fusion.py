"""GPS fixes fused with the attitude at their own stamps: the fusion node's stream, without ROS.

Each fix of an antenna gives the station T through its lever arm and the
attitude at the fix's epoch (``station_filter.StationFilter``).
The attitude is kept for a while (stamps in s, strictly increasing; heading in
[0, 2π)) and interpolated to each fix's stamp; a fix newer than the latest
attitude waits for it (a bounded number wait, so that a dead attitude input
cannot grow the queue). Fixes are fused in stamp order.
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.method.attitude import Attitude, interpolate_attitude

if TYPE_CHECKING:  # (it imports filterpy and scipy: the node imports it in the background)
    from theodolite_comp.procedure.station_filter import StationFilter

#: Fixes newer than the latest attitude kept waiting for it, at most.
MAX_WAITING_FIXES = 100


@dataclass(frozen=True)
class GpsFix:
    """One antenna's fix (sensor_msgs/NavSatFix's values): stamp s, deg, deg, m, ENU m²."""

    antenna: int
    t: float
    latitude: float
    longitude: float
    altitude: float
    covariance: NDArray[np.float64]
    covariance_type: int


class StationFusion:
    """The recent attitude, and the fixes waiting to be fused with it."""

    def __init__(self) -> None:
        self.attitude: deque[tuple[float, float, float, float]] = deque()
        self.waiting: list[GpsFix] = []

    @property
    def latest(self) -> float | None:
        """Stamp of the latest attitude sample, s (None before any)."""
        return self.attitude[-1][0] if self.attitude else None

    def add_attitude(self, t: float, angles: tuple[float, float, float], history_s: float) -> bool:
        """Keep an attitude sample stamped ``t`` (s), forgetting those ``history_s`` older.

        Returns:
            False (and the sample is not kept) when it is not after the latest one.
        """
        if self.attitude and t <= self.attitude[-1][0]:
            return False
        roll, pitch, heading = angles
        self.attitude.append((t, roll, pitch, heading % (2 * math.pi)))
        while self.attitude and self.attitude[0][0] < t - history_s:
            self.attitude.popleft()
        return True

    def attitude_at(self, times: list[float], max_gap: float) -> Attitude | None:
        """The attitude interpolated to ``times`` (s); None unless valid at all of them
        (fewer than two samples, outside them or in a gap longer than ``max_gap``)."""
        if len(self.attitude) < 2:
            return None
        # Only the samples from the one before the earliest time on: the fixes are recent,
        # and converting the whole buffer (seconds of 200 Hz) cost more than the fusion.
        start = len(self.attitude)
        earliest = min(times)
        while start > 0 and self.attitude[start - 1][0] > earliest:
            start -= 1
        # The sample at or before it, and one more when that is the last (a fix at it).
        start = max(min(start - 1, len(self.attitude) - 2), 0)
        buf = np.array(list(itertools.islice(self.attitude, start, None)))
        interp = interpolate_attitude(
            np.array(times), buf[:, 0], buf[:, 1], buf[:, 2], buf[:, 3], max_gap=max_gap
        )
        return interp if bool(np.all(interp.valid)) else None

    def fuse(self, station_filter: Callable[[], StationFilter | None], max_gap: float) -> int:
        """Fuse the waiting fixes the attitude covers now, in stamp order.

        Args:
            station_filter: The filter, made when a fix is to be fused (None without
                usable settings: the waiting fixes are dropped).
            max_gap: Longest attitude gap interpolated across, s.

        Returns:
            How many fixes were dropped for want of an attitude at their stamp.
        """
        latest = self.latest
        if not self.waiting or latest is None:
            return 0
        station = station_filter()
        if station is None:
            self.waiting.clear()
            return 0
        ready = sorted((f for f in self.waiting if f.t <= latest), key=lambda f: f.t)
        self.waiting = [f for f in self.waiting if f.t > latest][-MAX_WAITING_FIXES:]
        without_attitude = 0
        for fix in ready:
            attitude = self.attitude_at([fix.t], max_gap)
            if attitude is None:
                without_attitude += 1
                continue
            station.update_fix(
                fix.antenna,
                fix.t,
                fix.latitude,
                fix.longitude,
                fix.altitude,
                Attitude(attitude.roll[0], attitude.pitch[0], attitude.heading[0]),
                covariance=fix.covariance,
                covariance_type=fix.covariance_type,
            )
        return without_attitude
