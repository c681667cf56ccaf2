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
  ``-τ·(dER·Ṙ + dEP·Ṗ)``: observable from the motion itself, with any layout.

The corrected attitude of the exact model is ``measured - δ``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.covariance import ATTITUDE_PARAMETERS
from theodolite_comp.method.residuals import Observations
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
    """

    time_offset: bool = False

    @property
    def parameters(self) -> tuple[str, ...]:
        """Parameter names (CONTRACT field names), in the order of the fit's vector."""
        return (*ATTITUDE_PARAMETERS, *((TIME_OFFSET,) if self.time_offset else ()))

    @property
    def scales(self) -> FloatArray:
        """The solver's unit of each parameter (rad per arcsecond, s per millisecond)."""
        return np.array(
            [ANGLE_SCALE] * 3 + ([TIME_SCALE] if self.time_offset else []), dtype=np.float64
        )

    def check(self, obs: Observations) -> None:
        """Require what the terms need of the observations.

        Raises:
            InputError: a time offset without the attitude rates.
        """
        if self.time_offset and (obs.rates is None or obs.accelerations is None):
            raise InputError(
                "time offset: the observations carry no attitude rates (observe_targets gives them)"
            )

    def error(self, obs: Observations, theta: FloatArray) -> tuple[FloatArray, FloatArray]:
        """δ at each sample and its derivative in the parameters.

        Args:
            obs: Observations (with rates when the time offset is estimated).
            theta: Parameter values, in `parameters` order, SI units (rad, s).

        Returns:
            ``δ`` of shape (n, 3) (roll, pitch, heading), rad, and ``dδ/dθ`` of
            shape (n, 3, p).
        """
        n = obs.n_samples
        p = len(self.parameters)
        delta = np.tile(theta[:3], (n, 1))
        d_delta = np.zeros((n, 3, p))
        d_delta[:, 0, 0] = d_delta[:, 1, 1] = d_delta[:, 2, 2] = 1.0
        if self.time_offset:
            assert obs.rates is not None and obs.accelerations is not None  # check() ran
            tau = float(theta[3])
            rate = np.column_stack(obs.rates)
            accel = np.column_stack(obs.accelerations)
            delta -= tau * rate + 0.5 * tau * tau * accel
            d_delta[:, :, 3] = -(rate + tau * accel)
        return delta, d_delta
