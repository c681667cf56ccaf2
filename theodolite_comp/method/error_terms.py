"""The attitude-error model a joint fit estimates: constants, a clock offset, motion terms.

Measured attitude = true attitude + δ, with δ per sample (roll, pitch,
heading) linear in the model's parameters but for the clock offset:

* the constants of Eq. 6: ``δ = (ErrR, ErrP, ErrH)``;
* the time offset τ (METHOD.md §9; CONTRACT ``time_offset``: attitude stamp
  minus measurement epoch). The attitude valid at a measurement is the one
  stamped τ later: with ``M`` the measured attitude interpolated at the
  measurement's own stamp, the true one is ``M(t + τ) = M + τ·Ṁ + τ²/2·M̈`` to
  second order, so ``δ += -(τ·Ṁ + τ²/2·M̈)`` on every axis, with the rates and
  accelerations of the measured attitude at each sample (``Observations.rates``).
  First order: ``ErrA`` gains ``-τ·(dAR·Ṙ + dAP·Ṗ + Ḣ)``, ``ErrE`` gains
  ``-τ·(dER·Ṙ + dEP·Ṗ)``: observable from the motion itself, with any layout;
* the motion terms of (M1) (:mod:`theodolite_comp.method.motion_terms`):
  ``δ_axis += c_k·(x_k - x̄_k)``, linear in their coefficients.

The corrected attitude of the exact model is ``measured - δ``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.covariance import ATTITUDE_PARAMETERS
from theodolite_comp.method.motion_terms import MotionModel, MotionSamples
from theodolite_comp.method.validation import FloatArray

#: The CONTRACT name of the clock offset.
TIME_OFFSET: str = "time_offset"

#: Units the solver works in, per parameter kind (its tolerances are then meaningful).
ANGLE_SCALE: float = ARCSEC
TIME_SCALE: float = 1e-3


@dataclass(frozen=True)
class ErrorTerms:
    """Which parameters a joint fit estimates beyond the three constants.

    Attributes:
        time_offset: Estimate the clock offset τ too.
        motion: Motion terms to estimate (their names, centres and reference; the
            coefficients of the fit's vector replace the model's), or None.
    """

    time_offset: bool = False
    motion: MotionModel | None = None

    @classmethod
    def of_parameters(
        cls, parameters: tuple[str, ...], motion: MotionModel | None = None
    ) -> ErrorTerms:
        """The terms of a calibration: its motion model, and τ when its covariance names it.

        Raises:
            InputError: covariance names the model does not explain.
        """
        terms = motion.terms if motion is not None else ()
        extra = [p for p in parameters if p not in (*ATTITUDE_PARAMETERS, TIME_OFFSET, *terms)]
        if extra:
            raise InputError(f"covariance parameters {', '.join(extra)}: not in the error model")
        return cls(time_offset=TIME_OFFSET in parameters, motion=motion if terms else None)

    @property
    def motion_terms(self) -> tuple[str, ...]:
        """Names of the motion terms (empty without)."""
        return self.motion.terms if self.motion is not None else ()

    @property
    def parameters(self) -> tuple[str, ...]:
        """Parameter names (CONTRACT field names, then the terms), in the fit vector's order."""
        return (
            *ATTITUDE_PARAMETERS,
            *((TIME_OFFSET,) if self.time_offset else ()),
            *self.motion_terms,
        )

    @property
    def needs_derivatives(self) -> bool:
        """Whether δ needs the attitude's rates and accelerations at the samples."""
        return self.time_offset or (self.motion is not None and self.motion.needs_derivatives)

    def scales(
        self, samples: MotionSamples | None = None, chunks: Sequence[MotionSamples] | None = None
    ) -> FloatArray:
        """The solver's unit of each parameter: 1″, 1 ms, and for a motion term the
        coefficient that moves δ by 1″ RMS over ``samples`` (taken a chunk at a time when
        ``chunks``, its consecutive parts, are given)."""
        units = [ANGLE_SCALE] * 3 + ([TIME_SCALE] if self.time_offset else [])
        if self.motion is not None and self.motion.terms:
            if samples is None:
                raise InputError("error terms: the motion terms' scales need the samples")
            if chunks is None:
                columns = self._motion_columns(samples)
                spread = np.sqrt(np.mean(np.sum(columns**2, axis=1), axis=0))
            else:
                squares = np.zeros(len(self.motion.terms))
                for part in chunks:
                    squares += np.sum(self.motion.columns(part) ** 2, axis=(0, 1))
                spread = np.sqrt(squares / int(np.asarray(samples.R).size))
            units.extend(ANGLE_SCALE / np.maximum(spread, 1e-12))
        return np.array(units, dtype=np.float64)

    def check(self, samples: MotionSamples) -> None:
        """Require what the terms need of the samples.

        Raises:
            InputError: a time offset or a motion term in rates without the attitude rates.
        """
        if self.needs_derivatives and (samples.rates is None or samples.accelerations is None):
            what = "time offset" if self.time_offset else "motion terms"
            raise InputError(
                f"{what}: the observations carry no attitude rates (observe_targets gives them)"
            )

    def error(self, samples: MotionSamples, theta: FloatArray) -> tuple[FloatArray, FloatArray]:
        """δ at each sample and its derivative in the parameters.

        Args:
            samples: The measured attitude at the samples (with rates when needed).
            theta: Parameter values, in `parameters` order, SI units (rad, s, rad per unit).

        Returns:
            ``δ`` of shape (n, 3) (roll, pitch, heading), rad, and ``dδ/dθ`` of
            shape (n, 3, p).
        """
        n = int(np.asarray(samples.R).size)
        p = len(self.parameters)
        delta = np.tile(np.asarray(theta[:3], dtype=np.float64), (n, 1))
        d_delta = np.zeros((n, 3, p))
        d_delta[:, 0, 0] = d_delta[:, 1, 1] = d_delta[:, 2, 2] = 1.0
        k = 3
        if self.time_offset:
            self.check(samples)
            assert samples.rates is not None and samples.accelerations is not None
            tau = float(theta[3])
            rate = np.column_stack(samples.rates)
            accel = np.column_stack(samples.accelerations)
            delta -= tau * rate + 0.5 * tau * tau * accel
            d_delta[:, :, 3] = -(rate + tau * accel)
            k = 4
        if self.motion is not None and self.motion.terms:
            columns = self._motion_columns(samples)
            delta += columns @ np.asarray(theta[k:], dtype=np.float64)
            d_delta[:, :, k:] = columns
        return delta, d_delta

    def _motion_columns(self, samples: MotionSamples) -> FloatArray:
        """The motion terms' dδ/dc at the samples: the same at every point of a fit, so kept
        for the samples last asked about (a solver evaluates δ a dozen times)."""
        assert self.motion is not None
        cached = self.__dict__.get("_columns_of")
        if cached is not None and cached[0] is samples:
            out: FloatArray = cached[1]
            return out
        columns = self.motion.columns(samples)
        object.__setattr__(self, "_columns_of", (samples, columns))
        return columns
