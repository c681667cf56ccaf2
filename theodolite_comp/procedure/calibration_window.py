"""The calibration node's observation window: the raw inputs a pre-mission attempt observes.

While a calibration runs, every theodolite measurement with a target id, every
attitude sample and every GPS fix is kept as it arrived (integer ns stamps,
angles in rad, positions in deg and m). A window opens when the procedure
wants observations and closes ``observation_s`` later (the node's clock, s):
it then hands over its measurements (the next window starts without them) and
a copy of the attitude and GPS so far (the regression needs them around the
measurements; collecting goes on). Those become one
:class:`~theodolite_comp.procedure.pre_mission_batches.ObservationBatch`
through the same code as the offline `regress` (:func:`window_batch`), the
sample rule applied as offline.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from theodolite_comp.config import Settings
from theodolite_comp.procedure.pre_mission_batches import ObservationBatch, observation_batch
from theodolite_comp.procedure.sample_validation import verdicts_of_reasons
from theodolite_comp.procedure.series import (
    AttitudeSeries,
    FixSeries,
    TheodoliteSeries,
    sorted_attitude_series,
    sorted_fix_series,
)

#: (stamp ns, target id, azimuth rad, elevation rad, frame id)
Measurement = tuple[int, str, float, float, str]
#: (stamp ns, roll, pitch, heading rad, why an Imu orientation is unusable or "")
AttitudeSample = tuple[int, float, float, float, str]
#: (stamp ns, latitude deg, longitude deg, altitude m, NavSatStatus status)
Fix = tuple[int, float, float, float, int]

ANTENNAS = (1, 2)


@dataclass(frozen=True)
class WindowSamples:
    """What one closed window hands over (see the module docstring)."""

    theodolite: list[Measurement]
    attitude: list[AttitudeSample]
    fixes: dict[int, list[Fix]]
    attitude_topic: str


class CalibrationWindow:
    """The inputs of the running calibration, and its current window's start."""

    def __init__(self, observation_s: float = 0.0) -> None:
        self.observation_s = observation_s
        self.theodolite: list[Measurement] = []
        self.attitude: list[AttitudeSample] = []
        self.fixes: dict[int, list[Fix]] = {a: [] for a in ANTENNAS}
        self.started_at: float | None = None

    def clear(self) -> None:
        """Forget every input, and the window's start."""
        self.theodolite.clear()
        self.attitude.clear()
        for fixes in self.fixes.values():
            fixes.clear()
        self.started_at = None

    def close_if_due(self, now: float, attitude_topic: str) -> WindowSamples | None:
        """Open the window at ``now`` if none is open; its samples once it has lasted
        ``observation_s`` (the window then closes), else None."""
        if self.started_at is None:
            self.started_at = now
            self.theodolite.clear()  # this window's measurements only
        if now - self.started_at < self.observation_s:
            return None
        self.started_at = None
        theodolite, self.theodolite = self.theodolite, []
        fixes = {a: list(f) for a, f in self.fixes.items()}
        return WindowSamples(theodolite, list(self.attitude), fixes, attitude_topic)


def theodolite_series(measurements: list[Measurement]) -> TheodoliteSeries:
    """The window's measurements as a series, in arrival order."""
    return TheodoliteSeries(
        stamp_ns=np.array([m[0] for m in measurements], dtype=np.int64),
        target_id=np.array([m[1] for m in measurements], dtype=np.str_),
        azimuth=np.array([m[2] for m in measurements], dtype=np.float64),
        elevation=np.array([m[3] for m in measurements], dtype=np.float64),
        frame_id=np.array([m[4] for m in measurements], dtype=np.str_),
    )


def attitude_series(samples: list[AttitudeSample], topic: str) -> AttitudeSeries:
    """The buffered samples as a series: the sample rule applied as offline."""
    stamps = np.array([s[0] for s in samples], dtype=np.int64)
    angles = np.array([s[1:4] for s in samples], dtype=np.float64).reshape(-1, 3)
    found = verdicts_of_reasons([s[4] for s in samples])
    return sorted_attitude_series(
        stamps, angles[:, 0], angles[:, 1], angles[:, 2], topic, found=found
    )


def fix_series(fixes: list[Fix], topic: str) -> FixSeries | None:
    """One antenna's fixes as a series (None without any), with a zero covariance
    (a NavSatFix's is not kept)."""
    if not fixes:
        return None
    a = np.array([f[1:] for f in fixes], dtype=np.float64)
    return sorted_fix_series(
        np.array([f[0] for f in fixes], dtype=np.int64),
        a[:, 0],
        a[:, 1],
        a[:, 2],
        np.zeros((len(fixes), 9)),
        a[:, 3].astype(np.int8),
        topic,
    )


def window_batch(samples: WindowSamples, settings: Settings) -> ObservationBatch:
    """A window's measurements, with the attitude (from its topic) and GPS around them."""
    attitude = attitude_series(samples.attitude, samples.attitude_topic)
    gps = [fix_series(samples.fixes[a], f"gps{a}/fix") for a in ANTENNAS]
    return observation_batch(
        theodolite_series(samples.theodolite), attitude, gps[0], gps[1], settings
    )
