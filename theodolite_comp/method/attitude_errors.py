"""The three attitude errors (ErrR, ErrP, ErrH) as one value.

The method's and the procedure's results carry the roll, pitch and heading
errors together (and often their standard errors): :class:`AttitudeErrors`
is that triplet, in the paper's order (roll, pitch, heading), rad.

The records that CONTRACT.md names field by field (CalibrationRecord, the
database row, AttitudeErrorModel's public fields) keep the three fields.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from theodolite_comp.method.validation import FloatArray


@dataclass(frozen=True)
class AttitudeErrors:
    """ErrR, ErrP, ErrH (or their standard errors), rad.

    Attributes:
        roll: ErrR, rad (measured minus true roll).
        pitch: ErrP, rad.
        heading: ErrH, rad.
    """

    roll: float
    pitch: float
    heading: float

    def __iter__(self) -> Iterator[float]:
        """roll, pitch, heading (so that ``r, p, h = errors``)."""
        return iter((self.roll, self.pitch, self.heading))

    def as_tuple(self) -> tuple[float, float, float]:
        """``(roll, pitch, heading)``, rad."""
        return (self.roll, self.pitch, self.heading)

    def as_array(self) -> FloatArray:
        """``[roll, pitch, heading]`` as a new float array, rad."""
        return np.array([self.roll, self.pitch, self.heading], dtype=float)

    @classmethod
    def from_array(cls, values: ArrayLike) -> AttitudeErrors:
        """The errors of three values in roll-pitch-heading order (floats)."""
        r, p, h = np.asarray(values, dtype=float).reshape(3)
        return cls(float(r), float(p), float(h))
