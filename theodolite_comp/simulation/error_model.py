"""Errors of the simulated attitude system: measured = true + error (METHOD.md §3).

Per axis (roll, pitch, heading) the error is the sum of:

1. a **constant bias** that depends on the sea state through Ks (Eq. 13):
   ``b0 + b1·Ks + b2·Ks²`` — a quadratic, the form Eq. 14 extrapolates —
   clipped to the paper's bounds |ErrR|, |ErrP| ≤ 24″, |ErrH| ≤ 72″;
2. a **settling** term after power-on: ``s·exp(-(T_on + t)/τ)``, with T_on the
   power-on duration at the scenario start (the paper powers the attitude
   system on early and waits for it to settle, §4(b));
3. a **periodic** part for roll and pitch that grows with swing amplitude and
   acceleration (the paper's Fig. 4): ``k_s·ΔX(t) - k_a·Ẍ(t)``, ΔX the swing
   (deviation from the static list/trim), Ẍ its angular acceleration. For a
   sinusoid of angular frequency ω the two terms add: ``(k_s + k_a·ω²)·ΔX``;
   its mean over whole swings is zero, so it is the floor left after a
   constant compensation (METHOD.md §9);
4. white **noise** on every published attitude sample.

Defaults are one "reference attitude system" (fixed numbers, so that scenarios
of different sea states share the same Ks law, as a real system's database
would); :meth:`ErrorModel.random` draws another, :meth:`ErrorModel.zero` has
none. Every value is in radians (1″ = ``theodolite_comp.method.angles.ARCSEC``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.validation import FloatArray

#: The paper's bounds on |ErrR|, |ErrP|, |ErrH|, rad.
BOUNDS: tuple[float, float, float] = (24.0 * ARCSEC, 24.0 * ARCSEC, 72.0 * ARCSEC)

Triple = tuple[float, float, float]


def _arcsec(r: float, p: float, h: float) -> Triple:
    return (r * ARCSEC, p * ARCSEC, h * ARCSEC)


#: The reference attitude system's defaults (see :class:`ErrorModel`).
DEFAULT_BIAS: Triple = _arcsec(8.0, -6.0, 30.0)
DEFAULT_BIAS_PER_KS: Triple = _arcsec(1.5, -1.0, 4.0)
DEFAULT_BIAS_PER_KS2: Triple = _arcsec(0.1, -0.1, 0.3)
DEFAULT_SETTLING: Triple = _arcsec(5.0, -5.0, 12.0)
DEFAULT_NOISE: Triple = _arcsec(1.0, 1.0, 2.0)


@dataclass(frozen=True)
class ErrorModel:
    """Attitude-system error model; all triples are (roll, pitch, heading), rad.

    Attributes:
        bias: Constant bias at Ks = 0.
        bias_per_ks: Bias change per unit of Ks.
        bias_per_ks2: Bias change per unit of Ks².
        settling: Extra bias at the instant of power-on, decaying with ``settling_time_s``.
        settling_time_s: Settling time constant τ, s.
        periodic_scale: k_s: periodic roll/pitch error per rad of swing (dimensionless).
        periodic_accel_s2: k_a: periodic roll/pitch error per rad/s² of swing acceleration, s².
        noise: Standard deviation of the white noise on each published sample.
    """

    bias: Triple = DEFAULT_BIAS
    bias_per_ks: Triple = DEFAULT_BIAS_PER_KS
    bias_per_ks2: Triple = DEFAULT_BIAS_PER_KS2
    settling: Triple = DEFAULT_SETTLING
    settling_time_s: float = 600.0
    periodic_scale: float = 2.0e-4
    periodic_accel_s2: float = 5.0e-4
    noise: Triple = DEFAULT_NOISE

    def __post_init__(self) -> None:
        """Check every value (finite; non-negative where a size)."""
        for f in fields(self):
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple) else (value,)
            if isinstance(value, tuple) and len(value) != 3:
                raise InputError(
                    f"ErrorModel.{f.name}: expected (roll, pitch, heading), got {value!r}"
                )
            for v in values:
                if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                    raise InputError(f"ErrorModel.{f.name}: expected finite numbers, got {value!r}")
        for name in ("settling_time_s", "periodic_scale", "periodic_accel_s2"):
            if getattr(self, name) < 0.0:
                raise InputError(f"ErrorModel.{name}: expected >= 0, got {getattr(self, name)!r}")
        if self.settling_time_s == 0.0 and any(self.settling):
            raise InputError("ErrorModel.settling_time_s: must be > 0 when a settling bias is set")
        if any(n < 0.0 for n in self.noise):
            raise InputError(
                f"ErrorModel.noise: expected standard deviations >= 0, got {self.noise!r}"
            )

    @classmethod
    def zero(cls) -> ErrorModel:
        """No error at all: measured attitude = true attitude."""
        z = (0.0, 0.0, 0.0)
        return cls(z, z, z, z, 600.0, 0.0, 0.0, z)

    @classmethod
    def constant(cls, bias: Triple) -> ErrorModel:
        """Only a constant bias (rad), nothing else: the pure Eq. 6 case."""
        return replace(cls.zero(), bias=tuple(float(b) for b in bias))  # type: ignore[arg-type]

    @classmethod
    def random(cls, rng: np.random.Generator) -> ErrorModel:
        """Another attitude system, drawn within bounds that cannot exceed the paper's.

        |b0| ≤ (10″, 10″, 34″), |b1| ≤ (1″, 1″, 3″), |b2| ≤ (0.1″, 0.1″, 0.2″),
        |s| ≤ (4″, 4″, 12″): at Ks ≤ 6 the sum stays within (24″, 24″, 72″).
        """

        def draw(limits: Triple) -> Triple:
            r, p, h = (float(v) for v in rng.uniform(-1.0, 1.0, 3) * np.array(limits) * ARCSEC)
            return (r, p, h)

        return replace(
            cls(),
            bias=draw((10.0, 10.0, 34.0)),
            bias_per_ks=draw((1.0, 1.0, 3.0)),
            bias_per_ks2=draw((0.1, 0.1, 0.2)),
            settling=draw((4.0, 4.0, 12.0)),
        )

    def constant_bias(self, ks: float) -> FloatArray:
        """The constant bias (roll, pitch, heading) at sea state Ks, clipped to the bounds, rad."""
        b = (
            np.array(self.bias)
            + np.array(self.bias_per_ks) * ks
            + np.array(self.bias_per_ks2) * ks * ks
        )
        bounds = np.array(BOUNDS)
        out: FloatArray = np.clip(b, -bounds, bounds)
        return out

    def settling_bias(self, t: FloatArray, power_on_s: float) -> FloatArray:
        """Settling term at epochs ``t`` (s from the start), shape (n, 3), rad."""
        if self.settling_time_s == 0.0:
            return np.zeros((t.size, 3))
        decay = np.exp(-(power_on_s + t) / self.settling_time_s)
        out: FloatArray = np.multiply.outer(decay, np.array(self.settling))
        return out

    def periodic(
        self,
        roll_deviation: FloatArray,
        pitch_deviation: FloatArray,
        roll_acceleration: FloatArray,
        pitch_acceleration: FloatArray,
    ) -> FloatArray:
        """Periodic roll/pitch error (Fig. 4) from the swing, shape (n, 3), rad (heading 0)."""
        k_s, k_a = self.periodic_scale, self.periodic_accel_s2
        roll = k_s * roll_deviation - k_a * roll_acceleration
        pitch = k_s * pitch_deviation - k_a * pitch_acceleration
        return np.stack([roll, pitch, np.zeros_like(roll)], axis=-1)

    def deterministic(
        self,
        t: FloatArray,
        *,
        ks: float,
        power_on_s: float,
        roll_deviation: FloatArray,
        pitch_deviation: FloatArray,
        roll_acceleration: FloatArray,
        pitch_acceleration: FloatArray,
    ) -> FloatArray:
        """Bias + settling + periodic error at epochs ``t``, shape (n, 3), rad (no noise)."""
        return (
            self.constant_bias(ks)
            + self.settling_bias(t, power_on_s)
            + self.periodic(roll_deviation, pitch_deviation, roll_acceleration, pitch_acceleration)
        )

    def draw_noise(self, n: int, rng: np.random.Generator) -> FloatArray:
        """White noise for ``n`` published samples, shape (n, 3), rad."""
        out: FloatArray = rng.standard_normal((n, 3)) * np.array(self.noise)
        return out

    def to_dict(self) -> dict[str, Any]:
        """Plain values (radians), for the truth file."""
        return {f.name: getattr(self, f.name) for f in fields(self)}
