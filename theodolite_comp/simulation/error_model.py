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
4. a configurable **motion-correlated** part (:class:`MotionError`, default
   none): ``gain[axis]·x[axis](t)`` with x one of several forms of the
   ship's motion (swing, rate, acceleration, |swing|, swing², roll·pitch,
   delayed swing, and "flexure": the swing at a phase drawn per run, so that
   a calibration and a mission see different relations to the measured
   motion; roll and pitch axes follow roll and pitch, the heading axis
   follows roll), for holding estimators of motion-following errors against
   forms they do not assume;
5. white **noise** on every published attitude sample.

Defaults are one "reference attitude system" (fixed numbers, so that scenarios
of different sea states share the same Ks law, as a real system's database
would); :meth:`ErrorModel.random` draws another, :meth:`ErrorModel.zero` has
none. Every value is in radians (1″ = ``theodolite_comp.method.angles.ARCSEC``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from types import MappingProxyType
from typing import Any

import numpy as np

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.validation import FloatArray
from theodolite_comp.simulation.motion import MotionState
from theodolite_comp.simulation.sea_states import motion_spec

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


#: Forms of the motion-correlated error (:class:`MotionError`).
MOTION_ERROR_FORMS: tuple[str, ...] = (
    "none",
    "swing",
    "rate",
    "acceleration",
    "rectified",
    "squared",
    "product",
    "delayed",
    "flexure",
)

#: SI unit of each form's gains: error (rad) per unit of its regressor.
MOTION_ERROR_GAIN_UNITS: Mapping[str, str] = MappingProxyType(
    {
        "none": "-",
        "swing": "rad/rad",
        "rate": "s",
        "acceleration": "s²",
        "rectified": "rad/rad",
        "squared": "1/rad",
        "product": "1/rad",
        "delayed": "rad/rad",
        "flexure": "rad/rad",
    }
)

#: Default delay of the "delayed" form, s.
DEFAULT_MOTION_DELAY_S: float = 0.1

#: Syntax of :meth:`MotionError.parse` (the simulate command's ``--motion-error``).
MOTION_ERROR_SYNTAX: str = "FORM:G_R,G_P,G_H[:DELAY_S|:PHASE_DEG]"


def _needed(form: str, name: str, value: FloatArray | None) -> FloatArray:
    """The array a form needs, or a ValueError naming it."""
    if value is None:
        raise ValueError(f"MotionError form {form!r} needs {name}")
    return value


@dataclass(frozen=True)
class Swing:
    """The motion an attitude error follows at a set of epochs (roll and pitch, rad).

    Attributes:
        roll_deviation: ΔR, the roll minus the static list.
        pitch_deviation: ΔP, the pitch minus the static trim.
        roll_acceleration: R̈, rad/s².
        pitch_acceleration: P̈, rad/s².
        roll_rate: Ṙ, rad/s (needed by motion forms "rate" and "flexure").
        pitch_rate: Ṗ, rad/s (likewise).
        delayed_roll_deviation: ΔR at ``t - delay_s`` (needed by "delayed").
        delayed_pitch_deviation: ΔP at ``t - delay_s`` (likewise).
    """

    roll_deviation: FloatArray
    pitch_deviation: FloatArray
    roll_acceleration: FloatArray
    pitch_acceleration: FloatArray
    roll_rate: FloatArray | None = None
    pitch_rate: FloatArray | None = None
    delayed_roll_deviation: FloatArray | None = None
    delayed_pitch_deviation: FloatArray | None = None

    @classmethod
    def of(cls, state: MotionState, delayed: MotionState | None = None) -> Swing:
        """The swing of a true motion state (and of the state ``delay_s`` earlier, if given)."""
        return cls(
            roll_deviation=state.roll_deviation,
            pitch_deviation=state.pitch_deviation,
            roll_acceleration=state.roll_acceleration,
            pitch_acceleration=state.pitch_acceleration,
            roll_rate=state.roll_rate,
            pitch_rate=state.pitch_rate,
            delayed_roll_deviation=None if delayed is None else delayed.roll_deviation,
            delayed_pitch_deviation=None if delayed is None else delayed.pitch_deviation,
        )


@dataclass(frozen=True)
class MotionError:
    """An attitude error that follows the ship's motion: ``gain[axis]·x[axis](t)``, rad.

    The regressor x of each axis (roll, pitch, heading) is made of the roll
    motion for the roll and heading axes (a roll-coupled heading error, as a
    gyrocompass has) and of the pitch motion for the pitch axis; ΔR, ΔP are
    the swing (roll and pitch minus the static list and trim), Ṙ, Ṗ their
    rates, R̈, P̈ their accelerations, d = ``delay_s``:

    ============  ====================  =========
    form          x (roll, pitch, hdg)  gain unit
    ============  ====================  =========
    none          0, 0, 0               -
    swing         ΔR, ΔP, ΔR            rad/rad
    rate          Ṙ, Ṗ, Ṙ               s
    acceleration  R̈, P̈, R̈               s²
    rectified     |ΔR|, |ΔP|, |ΔR|      rad/rad
    squared       ΔR², ΔP², ΔR²         1/rad
    product       ΔR·ΔP on all three    1/rad
    delayed       ΔR, ΔP, ΔR at t - d   rad/rad
    flexure       ΔR_φ, ΔP_φ, ΔR_φ      rad/rad
    ============  ====================  =========

    "rectified", "squared" and "product" are not centred: they have a mean,
    which a constant calibration absorbs. For "delayed" the scenario
    evaluates the motion at t - d; where that falls before what the motion
    can give (:attr:`~theodolite_comp.simulation.motion.Motion.earliest_s`:
    the start of a recording) it is clamped there.

    "flexure" is the swing advanced by a phase φ at the swing period T:
    ``ΔX_φ = cos φ·ΔX + sin φ·Ẋ·T/2π`` (exactly ΔX shifted by φ for a swing at
    T). It stands for an error at the wave frequency whose phase to the roll
    depends on the wave encounter (hull flexure between the INS and the
    theodolite): a scenario draws φ per run (from its seed) unless
    ``phase_deg`` is given, and takes T from its own roll spectrum unless
    ``period_s`` is given, so a calibration and a mission of different seeds
    see different relations of the same size (METHOD.md §10).

    Attributes:
        form: One of :data:`MOTION_ERROR_FORMS` (default "none": no error).
        gain: (roll, pitch, heading) gains in the form's unit
            (:data:`MOTION_ERROR_GAIN_UNITS`); must be 0 for "none".
        delay_s: d of "delayed", s (> 0); the other forms take none (leave the default).
        phase_deg: φ of "flexure", deg; None: drawn by the scenario.
        period_s: T of "flexure", s (> 0); None: the scenario's roll period.
    """

    form: str = "none"
    gain: Triple = (0.0, 0.0, 0.0)
    delay_s: float = DEFAULT_MOTION_DELAY_S
    phase_deg: float | None = None
    period_s: float | None = None

    def __post_init__(self) -> None:
        """Check the form, the gains (three finite numbers) and the delay; gains as floats."""
        if not isinstance(self.form, str) or self.form not in MOTION_ERROR_FORMS:
            raise InputError(
                f"MotionError.form: expected one of {', '.join(MOTION_ERROR_FORMS)}, "
                f"got {self.form!r}"
            )
        gain = self.gain
        if not isinstance(gain, tuple | list) or len(gain) != 3:
            raise InputError(
                f"MotionError.gain: expected three gains (roll, pitch, heading), got {gain!r}"
            )
        if not all(
            not isinstance(g, bool) and isinstance(g, int | float) and math.isfinite(g)
            for g in gain
        ):
            raise InputError(f"MotionError.gain: expected finite numbers, got {gain!r}")
        object.__setattr__(self, "gain", (float(gain[0]), float(gain[1]), float(gain[2])))
        if self.form == "none" and any(self.gain):
            raise InputError(
                f"MotionError.gain: form 'none' takes no gain, got {gain!r}; choose a form"
            )
        d = self.delay_s
        if isinstance(d, bool) or not isinstance(d, int | float) or not math.isfinite(d):
            raise InputError(f"MotionError.delay_s: expected a finite number of s, got {d!r}")
        if self.form == "delayed" and d <= 0.0:
            raise InputError(f"MotionError.delay_s: expected > 0 s for form 'delayed', got {d!r}")
        if self.form != "delayed" and d != DEFAULT_MOTION_DELAY_S:
            raise InputError(
                f"MotionError.delay_s: only for form 'delayed' (leave it at "
                f"{DEFAULT_MOTION_DELAY_S:g} s for {self.form!r}), got {d!r}"
            )
        object.__setattr__(self, "delay_s", float(d))
        self._check_flexure()

    def _check_flexure(self) -> None:
        """phase_deg and period_s: finite (period > 0), and only for form "flexure"."""
        for name, low in (("phase_deg", -math.inf), ("period_s", 0.0)):
            v = getattr(self, name)
            if v is None:
                continue
            if self.form != "flexure":
                raise InputError(f"MotionError.{name}: only for form 'flexure', got {v!r}")
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise InputError(f"MotionError.{name}: expected a finite number, got {v!r}")
            if v <= low:
                raise InputError(f"MotionError.{name}: expected > {low:g}, got {v!r}")
            object.__setattr__(self, name, float(v))

    @property
    def delayed(self) -> bool:
        """True when the error needs the motion ``delay_s`` earlier (form "delayed")."""
        return self.form == "delayed"

    @property
    def unresolved(self) -> bool:
        """True for a "flexure" whose phase or period the scenario still has to set."""
        return self.form == "flexure" and (self.phase_deg is None or self.period_s is None)

    def resolved(self, rng: np.random.Generator, period_s: float) -> MotionError:
        """This error with a "flexure"'s missing phase drawn (uniform in [0°, 360°)) and its
        missing period set to ``period_s``; other forms unchanged."""
        if not self.unresolved:
            return self
        phase = self.phase_deg if self.phase_deg is not None else float(rng.uniform(0.0, 360.0))
        period = self.period_s if self.period_s is not None else float(period_s)
        return replace(self, phase_deg=phase, period_s=period)

    def regressors(
        self,
        *,
        roll_deviation: FloatArray,
        pitch_deviation: FloatArray,
        roll_rate: FloatArray | None = None,
        pitch_rate: FloatArray | None = None,
        roll_acceleration: FloatArray | None = None,
        pitch_acceleration: FloatArray | None = None,
        delayed_roll_deviation: FloatArray | None = None,
        delayed_pitch_deviation: FloatArray | None = None,
    ) -> FloatArray:
        """The regressor x of each axis (class table), shape (n, 3).

        Args:
            roll_deviation: ΔR, rad.
            pitch_deviation: ΔP, rad.
            roll_rate: Ṙ, rad/s ("rate" and "flexure" only).
            pitch_rate: Ṗ, rad/s ("rate" and "flexure" only).
            roll_acceleration: R̈, rad/s² ("acceleration" only).
            pitch_acceleration: P̈, rad/s² ("acceleration" only).
            delayed_roll_deviation: ΔR at t - delay_s, rad ("delayed" only).
            delayed_pitch_deviation: ΔP at t - delay_s, rad ("delayed" only).

        Raises:
            ValueError: the form needs an array that was not given.
        """
        form = self.form
        dev_r, dev_p = roll_deviation, pitch_deviation
        if form == "none":
            return np.zeros((np.asarray(dev_r).size, 3))
        if form == "swing":
            r, p = dev_r, dev_p
        elif form == "rate":
            r = _needed(form, "roll_rate", roll_rate)
            p = _needed(form, "pitch_rate", pitch_rate)
        elif form == "acceleration":
            r = _needed(form, "roll_acceleration", roll_acceleration)
            p = _needed(form, "pitch_acceleration", pitch_acceleration)
        elif form == "rectified":
            r, p = np.abs(dev_r), np.abs(dev_p)
        elif form == "squared":
            r, p = dev_r * dev_r, dev_p * dev_p
        elif form == "product":
            r = p = dev_r * dev_p
        elif form == "flexure":
            if self.phase_deg is None or self.period_s is None:
                raise ValueError("MotionError form 'flexure' needs its phase and period")
            phi, lead = math.radians(self.phase_deg), self.period_s / (2.0 * math.pi)
            r = math.cos(phi) * dev_r + math.sin(phi) * lead * _needed(form, "roll_rate", roll_rate)
            p = math.cos(phi) * dev_p + math.sin(phi) * lead * _needed(
                form, "pitch_rate", pitch_rate
            )
        else:  # "delayed"
            r = _needed(form, "delayed_roll_deviation", delayed_roll_deviation)
            p = _needed(form, "delayed_pitch_deviation", delayed_pitch_deviation)
        return np.stack([r, p, r], axis=-1)

    def error(
        self,
        *,
        roll_deviation: FloatArray,
        pitch_deviation: FloatArray,
        roll_rate: FloatArray | None = None,
        pitch_rate: FloatArray | None = None,
        roll_acceleration: FloatArray | None = None,
        pitch_acceleration: FloatArray | None = None,
        delayed_roll_deviation: FloatArray | None = None,
        delayed_pitch_deviation: FloatArray | None = None,
    ) -> FloatArray:
        """``gain[axis]·x[axis]``, shape (n, 3), rad; arguments as :meth:`regressors`."""
        x = self.regressors(
            roll_deviation=roll_deviation,
            pitch_deviation=pitch_deviation,
            roll_rate=roll_rate,
            pitch_rate=pitch_rate,
            roll_acceleration=roll_acceleration,
            pitch_acceleration=pitch_acceleration,
            delayed_roll_deviation=delayed_roll_deviation,
            delayed_pitch_deviation=delayed_pitch_deviation,
        )
        out: FloatArray = x * np.array(self.gain)
        return out

    def at(self, state: MotionState, delayed: MotionState | None = None) -> FloatArray:
        """The error at the epochs of a true motion state, shape (n, 3), rad.

        Args:
            state: The motion at the epochs.
            delayed: The motion ``delay_s`` earlier (form "delayed" only).
        """
        return self.of_swing(Swing.of(state, delayed))

    def of_swing(self, swing: Swing) -> FloatArray:
        """``gain[axis]·x[axis]`` of a swing, shape (n, 3), rad."""
        return self.error(
            roll_deviation=swing.roll_deviation,
            pitch_deviation=swing.pitch_deviation,
            roll_rate=swing.roll_rate,
            pitch_rate=swing.pitch_rate,
            roll_acceleration=swing.roll_acceleration,
            pitch_acceleration=swing.pitch_acceleration,
            delayed_roll_deviation=swing.delayed_roll_deviation,
            delayed_pitch_deviation=swing.delayed_pitch_deviation,
        )

    @classmethod
    def parse(cls, text: str, *, name: str = "motion error") -> MotionError:
        """``FORM:G_R,G_P,G_H[:DELAY_S|:PHASE_DEG]`` (gains in the form's SI unit), or ``none``.

        Args:
            text: e.g. ``swing:2e-4,2e-4,1e-4``, ``delayed:1e-4,1e-4,0:0.5`` or
                ``flexure:0,0,3e-4`` (phase drawn per run) / ``flexure:0,0,3e-4:90``.
            name: What the messages call the text (the CLI passes its option).

        Raises:
            InputError: the text does not follow the syntax, or a value is invalid.
        """
        parts = [p.strip() for p in text.strip().split(":")]
        form = parts[0]
        if form not in MOTION_ERROR_FORMS:
            raise InputError(
                f"{name}: expected {MOTION_ERROR_SYNTAX} with FORM one of "
                f"{', '.join(MOTION_ERROR_FORMS)}, got {text!r}"
            )
        if form == "none" and len(parts) == 1:
            return cls()
        if len(parts) not in (2, 3) or (len(parts) == 3 and form not in ("delayed", "flexure")):
            extra = (
                "; DELAY_S only for form 'delayed', PHASE_DEG only for 'flexure'"
                if len(parts) == 3
                else ""
            )
            raise InputError(f"{name}: expected {MOTION_ERROR_SYNTAX}{extra}, got {text!r}")
        try:
            gain = tuple(float(g) for g in parts[1].split(","))
            third = float(parts[2]) if len(parts) == 3 else None
        except ValueError:
            raise InputError(
                f"{name}: expected numbers in {MOTION_ERROR_SYNTAX}, got {text!r}"
            ) from None
        if len(gain) != 3:
            raise InputError(
                f"{name}: expected three gains G_R,G_P,G_H in {MOTION_ERROR_GAIN_UNITS[form]}, "
                f"got {parts[1]!r}"
            )
        try:
            if form == "flexure":
                return cls(form, gain, phase_deg=third)
            delay = DEFAULT_MOTION_DELAY_S if third is None else third
            return cls(form, gain, delay)
        except InputError as err:
            raise InputError(f"{name}: {err}") from None

    def text(self) -> str:
        """This error in the syntax of :meth:`parse` (``parse(e.text()) == e`` but for a
        flexure's period, which the syntax leaves to the scenario)."""
        if self.form == "none":
            return "none"
        out = f"{self.form}:{','.join(repr(g) for g in self.gain)}"
        if self.form == "flexure" and self.phase_deg is not None:
            return f"{out}:{self.phase_deg!r}"
        return f"{out}:{self.delay_s!r}" if self.delayed else out

    def to_dict(self) -> dict[str, Any]:
        """Plain values: form, gain (list), delay_s, phase_deg, period_s (None: not set)."""
        return {
            "form": self.form,
            "gain": list(self.gain),
            "delay_s": self.delay_s,
            "phase_deg": self.phase_deg,
            "period_s": self.period_s,
        }

    @classmethod
    def from_dict(cls, record: Mapping[str, Any]) -> MotionError:
        """The error of :meth:`to_dict` (missing keys take the defaults).

        Raises:
            InputError: unknown keys, or invalid values (named).
        """
        if not isinstance(record, Mapping):
            raise InputError(f"MotionError: expected a mapping, got {record!r}")
        unknown = sorted(set(record) - {f.name for f in fields(cls)})
        if unknown:
            raise InputError(f"MotionError: unknown keys {unknown}")
        values = dict(record)
        if isinstance(values.get("gain"), list):
            values["gain"] = tuple(values["gain"])
        return cls(**values)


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
        motion: Motion-correlated part (default none).
    """

    bias: Triple = DEFAULT_BIAS
    bias_per_ks: Triple = DEFAULT_BIAS_PER_KS
    bias_per_ks2: Triple = DEFAULT_BIAS_PER_KS2
    settling: Triple = DEFAULT_SETTLING
    settling_time_s: float = 600.0
    periodic_scale: float = 2.0e-4
    periodic_accel_s2: float = 5.0e-4
    noise: Triple = DEFAULT_NOISE
    motion: MotionError = field(default_factory=MotionError)

    def __post_init__(self) -> None:
        """Check every value (finite; non-negative where a size)."""
        if not isinstance(self.motion, MotionError):
            raise InputError(f"ErrorModel.motion: expected a MotionError, got {self.motion!r}")
        for f in fields(self):
            if f.name == "motion":
                continue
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
        return cls(z, z, z, z, 600.0, 0.0, 0.0, z, MotionError())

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
        self, t: FloatArray, *, ks: float, power_on_s: float, swing: Swing
    ) -> FloatArray:
        """Bias + settling + periodic + motion-correlated error at epochs ``t``, rad (no noise).

        Args:
            t: Epochs, s from the start.
            ks: Sea state Ks (Eq. 13).
            power_on_s: Time the system has been on at t = 0, s.
            swing: The motion at ``t`` (and ``motion.delay_s`` earlier, for "delayed").

        Returns:
            Shape (n, 3): roll, pitch, heading error. With motion form "none" the
            motion part is not added at all (the numbers are those without it).
        """
        out: FloatArray = (
            self.constant_bias(ks)
            + self.settling_bias(t, power_on_s)
            + self.periodic(
                swing.roll_deviation,
                swing.pitch_deviation,
                swing.roll_acceleration,
                swing.pitch_acceleration,
            )
        )
        if self.motion.form != "none":
            out = out + self.motion.of_swing(swing)
        return out

    def draw_noise(self, n: int, rng: np.random.Generator) -> FloatArray:
        """White noise for ``n`` published samples, shape (n, 3), rad."""
        out: FloatArray = rng.standard_normal((n, 3)) * np.array(self.noise)
        return out

    def to_dict(self) -> dict[str, Any]:
        """Plain values (radians; ``motion`` as :meth:`MotionError.to_dict`), for the truth file."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["motion"] = self.motion.to_dict()
        return out

    @classmethod
    def from_dict(cls, record: Mapping[str, Any]) -> ErrorModel:
        """The model of :meth:`to_dict`, or of a truth file's ``config.errors``.

        Lists read as tuples; a record without ``motion`` (written before it
        existed) has none. Every other field is required.

        Raises:
            InputError: a missing or unknown key, or an invalid value (named).
        """
        if not isinstance(record, Mapping):
            raise InputError(f"ErrorModel: expected a mapping, got {record!r}")
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(record) - names)
        missing = sorted(names - set(record) - {"motion"})
        if unknown or missing:
            raise InputError(f"ErrorModel: unknown keys {unknown}, missing keys {missing}")
        values: dict[str, Any] = {
            k: tuple(v) if isinstance(v, list) else v for k, v in record.items()
        }
        values["motion"] = MotionError.from_dict(record.get("motion", {}))
        return cls(**values)


#: The flexure family's amplitudes on the roll, pitch and heading axes, ″ at the sea state's
#: swing (METHOD.md §10; issue 20's failing case).
FLEXURE_ARCSEC: Triple = (4.0, 3.0, 8.0)


def flexure_error_model(sea_state: int, arcsec: Triple = FLEXURE_ARCSEC) -> ErrorModel:
    """The reference attitude system whose only motion-following error is a flexure of these
    amplitudes at the sea state's swing (its phase drawn per run; Fig. 4's periodic part off).
    """
    spec = motion_spec(sea_state)
    a_r, a_p = spec.roll_amplitude, spec.pitch_amplitude
    gains = (arcsec[0] * ARCSEC / a_r, arcsec[1] * ARCSEC / a_p, arcsec[2] * ARCSEC / a_r)
    return replace(
        ErrorModel(),
        periodic_scale=0.0,
        periodic_accel_s2=0.0,
        motion=MotionError("flexure", gains),
    )
