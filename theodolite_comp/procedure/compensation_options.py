"""What the one compensation path (:mod:`~theodolite_comp.procedure.stream_compensation`)
is told: how to compensate, and whether the mission estimates its own motion part.

The compensation node and the ``compensate`` command give the same options
(`CompensationOptions`), so that live and offline outputs agree; the
in-mission estimate (`InMissionEstimation`) travels as one: its stream, the
station's positions and whether it answers causally or smoothed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.config import Settings
from theodolite_comp.errors import InputError
from theodolite_comp.method.compensation import MeasurementNoise
from theodolite_comp.method.validation import FloatArray
from theodolite_comp.parameters import RATE_FILTERS
from theodolite_comp.procedure.in_mission import CAUSAL, InMissionStream
from theodolite_comp.procedure.observations import DEFAULT_MAX_ATTITUDE_GAP


@dataclass(frozen=True)
class CompensationOptions:
    """How measurements are compensated.

    Attributes:
        method: "linearized" (Eq. 6, 16) or "exact".
        max_attitude_gap: Longest attitude gap interpolated across, s.
        deck_frame_id: Required frame_id of the measurements; "" accepts any.
        noise: Random errors of one reading (theodolite, attitude) for the
            outputs' standard deviations (`measurement_noise` of the settings);
            None: none.
        max_extrapolation_s: Longest extrapolation of the attitude past its latest
            sample, s (0: none, such measurements are INVALID).
        rate_filter: The attitude rates' local fit (motion terms in them, and the
            outputs' σ): "centred" (symmetric, the offline default) or "causal"
            (one-sided, from the attitude up to the measurement's bracket: what a
            node answering without waiting computes; the node's default).
    """

    method: str = "linearized"
    max_attitude_gap: float = DEFAULT_MAX_ATTITUDE_GAP
    deck_frame_id: str = ""
    noise: MeasurementNoise | None = None
    max_extrapolation_s: float = 0.0
    rate_filter: str = "centred"

    def __post_init__(self) -> None:
        """Refuse a rate filter there is none of.

        Raises:
            InputError: naming the value and the choices.
        """
        if self.rate_filter not in RATE_FILTERS:
            choices = ", ".join(RATE_FILTERS)
            msg = f"rate_filter: expected one of {choices}, got {self.rate_filter!r}"
            raise InputError(msg)

    @classmethod
    def from_settings(cls, settings: Settings) -> CompensationOptions:
        """The settings' deck frame and measurement noise, the other options' defaults."""
        return cls(
            deck_frame_id=str(settings.parameters.get("deck_frame_id", "")),
            noise=measurement_noise(settings),
        )


class StationPositions(Protocol):
    """The station's positions over time (``observations.StationTrack`` is one)."""

    def at(
        self, stamp_ns: NDArray[np.int64], max_gap: float = ...
    ) -> tuple[FloatArray, NDArray[np.bool_]]:
        """ECEF positions (n, 3), m, at epochs, and where they exist."""
        ...


@dataclass(frozen=True)
class InMissionEstimation:
    """The mission's own estimate of the motion part (:mod:`~theodolite_comp.procedure.in_mission`).

    Attributes:
        stream: The estimate, fed the measurements, then applied to them.
        station: The station's positions (the heave it must not take for an attitude
            error); None: no measurement enters the estimate.
        mode: "causal" (what a node knows when it answers) or "smoothed" (the whole
            record: the stream is finished first).
        fed: The stream was fed these measurements before (and finished, smoothed):
            only applied.
    """

    stream: InMissionStream
    station: StationPositions | None = None
    mode: str = CAUSAL
    fed: bool = False


def measurement_noise(settings: Settings) -> MeasurementNoise:
    """The random errors of one reading that the settings give (arcseconds there, rad here)."""
    return MeasurementNoise.from_arcsec(
        settings.theodolite_noise_arcsec, settings.attitude_noise_arcsec
    )
