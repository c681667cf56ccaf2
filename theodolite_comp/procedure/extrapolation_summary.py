"""What extrapolating the attitude cost a stream of outputs, for /diagnostics.

A count of the extrapolated outputs since start-up, and per report the largest
horizon and the largest σA, σE the extrapolation added
(:class:`~theodolite_comp.procedure.stream_compensation.ExtrapolationError`).
"""

from __future__ import annotations

import numpy as np

from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.procedure.stream_compensation import ExtrapolationError


class ExtrapolationSummary:
    """Extrapolated outputs: a count since start-up, the largest horizon and σ per report."""

    def __init__(self) -> None:
        self.count = 0
        self._horizon = self._sigma_a = self._sigma_e = 0.0

    def add(self, ext: ExtrapolationError) -> None:
        """Count a batch's extrapolated outputs, and keep its maxima."""
        used = ext.extrapolated
        if not bool(used.any()):
            return
        self.count += int(np.count_nonzero(used))
        self._horizon = max(self._horizon, float(ext.horizon_s[used].max()))
        self._sigma_a = max(self._sigma_a, float(ext.azimuth_stddev[used].max()))
        self._sigma_e = max(self._sigma_e, float(ext.elevation_stddev[used].max()))

    def report(self) -> dict[str, float | int]:
        """The /diagnostics values; the maxima start again after each report."""
        values: dict[str, float | int] = {
            "outputs extrapolated": self.count,
            "extrapolation horizon max (ms)": 1e3 * self._horizon,
            "extrapolation azimuth stddev max (arcsec)": self._sigma_a / ARCSEC,
            "extrapolation elevation stddev max (arcsec)": self._sigma_e / ARCSEC,
        }
        self._horizon = self._sigma_a = self._sigma_e = 0.0
        return values
