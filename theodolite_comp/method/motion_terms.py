"""Attitude errors that follow the motion: terms beyond the constants (METHOD.md §3, Fig. 4).

The paper finds the swing-table residuals periodic with the swing: the roll and
pitch errors grow with its amplitude and acceleration. A constant offset cannot
remove such a part, so the error model of a calibration may add, per axis,
terms linear in the instantaneous motion (TPOINT's extra terms, for a ship)::

    δ_axis(t) = Err_axis + Σ_k c_k · (x_k(t) - x̄_k)                  (M1)

``x_k`` one of :data:`REGRESSORS` of the measured attitude at the sample
(the swing ΔR = R - R₀, ΔP = P - P₀ about the reference list and trim
``(R₀, P₀)``, their absolute values and product, the rates Ṙ, Ṗ, Ḣ and the
accelerations R̈, P̈), ``x̄_k`` its mean over the calibration's samples (its
*centre*: the constant keeps its meaning, the mean error) and ``c_k`` its
coefficient (rad per unit of ``x_k``). A term is named ``"<axis>:<regressor>"``
(``"roll:roll_rate"``: a roll error proportional to the roll rate).

Which terms a calibration keeps is decided by
:mod:`theodolite_comp.method.motion_selection`; this module holds the model,
its evaluation at any samples (the one used by the fit and by the
compensation) and its derivatives in the coefficients.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol, cast

import numpy as np

from theodolite_comp.errors import InputError
from theodolite_comp.method.validation import FloatArray

#: Attitude axes a term may act on, in δ's column order.
AXES: tuple[str, str, str] = ("roll", "pitch", "heading")


class MotionSamples(Protocol):
    """The measured attitude at some samples with its derivatives (Observations has them)."""

    @property
    def R(self) -> FloatArray:  # noqa: N802 (the paper's symbol)
        """Measured roll, rad."""
        ...

    @property
    def P(self) -> FloatArray:  # noqa: N802
        """Measured pitch, rad."""
        ...

    @property
    def rates(self) -> tuple[FloatArray, FloatArray, FloatArray] | None:
        """(Ṙ, Ṗ, Ḣ), rad/s, or None when not known."""
        ...

    @property
    def accelerations(self) -> tuple[FloatArray, FloatArray, FloatArray] | None:
        """(R̈, P̈, Ḧ), rad/s², or None when not known."""
        ...


@dataclass(frozen=True)
class MotionAt:
    """:class:`MotionSamples` made of plain arrays (e.g. the compensation's samples)."""

    R: FloatArray
    P: FloatArray
    rates: tuple[FloatArray, FloatArray, FloatArray] | None = None
    accelerations: tuple[FloatArray, FloatArray, FloatArray] | None = None


@dataclass(frozen=True)
class Regressor:
    """One quantity of the motion a term may be proportional to.

    Attributes:
        unit: Its unit (a coefficient is in rad per this unit).
        meaning: What it is, in words.
        needs_derivatives: Whether it needs the attitude's rates or accelerations.
        value: Its value at samples, given the reference (R₀, P₀).
    """

    unit: str
    meaning: str
    needs_derivatives: bool
    value: Callable[[MotionSamples, tuple[float, float]], FloatArray]


def _rate(k: int) -> Callable[[MotionSamples, tuple[float, float]], FloatArray]:
    def value(s: MotionSamples, _: tuple[float, float]) -> FloatArray:
        if s.rates is None:
            raise InputError("motion terms: the samples carry no attitude rates")
        return np.asarray(s.rates[k], dtype=np.float64)

    return value


def _acceleration(k: int) -> Callable[[MotionSamples, tuple[float, float]], FloatArray]:
    def value(s: MotionSamples, _: tuple[float, float]) -> FloatArray:
        if s.accelerations is None:
            raise InputError("motion terms: the samples carry no attitude accelerations")
        return np.asarray(s.accelerations[k], dtype=np.float64)

    return value


def _swing_roll(s: MotionSamples, ref: tuple[float, float]) -> FloatArray:
    return np.asarray(s.R, dtype=np.float64) - ref[0]


def _swing_pitch(s: MotionSamples, ref: tuple[float, float]) -> FloatArray:
    return np.asarray(s.P, dtype=np.float64) - ref[1]


#: The regressors of (M1), by name.
REGRESSORS: Mapping[str, Regressor] = {
    "roll": Regressor("rad", "swing in roll, ΔR = R - R₀", False, _swing_roll),
    "pitch": Regressor("rad", "swing in pitch, ΔP = P - P₀", False, _swing_pitch),
    "abs_roll": Regressor(
        "rad", "rectified roll swing |ΔR|", False, lambda s, r: np.abs(_swing_roll(s, r))
    ),
    "abs_pitch": Regressor(
        "rad", "rectified pitch swing |ΔP|", False, lambda s, r: np.abs(_swing_pitch(s, r))
    ),
    "roll_pitch": Regressor(
        "rad²", "product ΔR·ΔP", False, lambda s, r: _swing_roll(s, r) * _swing_pitch(s, r)
    ),
    "roll_rate": Regressor("rad/s", "roll rate Ṙ", True, _rate(0)),
    "pitch_rate": Regressor("rad/s", "pitch rate Ṗ", True, _rate(1)),
    "heading_rate": Regressor("rad/s", "heading rate Ḣ (turning)", True, _rate(2)),
    "roll_accel": Regressor("rad/s²", "roll acceleration R̈", True, _acceleration(0)),
    "pitch_accel": Regressor("rad/s²", "pitch acceleration P̈", True, _acceleration(1)),
}

#: The terms a selection tries by default: per axis, the motion a real attitude system's
#: error follows (Fig. 4: its own swing and acceleration; the other axis's swing through
#: cross-coupling; the rates through a lag; a heading error coupled to roll and turning).
CANDIDATES: tuple[str, ...] = (
    "roll:roll",
    "roll:roll_rate",
    "roll:roll_accel",
    "roll:abs_roll",
    "roll:pitch",
    "roll:roll_pitch",
    "pitch:pitch",
    "pitch:pitch_rate",
    "pitch:pitch_accel",
    "pitch:abs_pitch",
    "pitch:roll",
    "pitch:roll_pitch",
    "heading:roll",
    "heading:pitch",
    "heading:roll_rate",
    "heading:heading_rate",
    "heading:abs_roll",
    "heading:roll_pitch",
)


@dataclass(frozen=True)
class MotionTerm:
    """One term of (M1): an axis and a regressor."""

    axis: str
    regressor: str

    @property
    def name(self) -> str:
        """``"<axis>:<regressor>"``."""
        return f"{self.axis}:{self.regressor}"

    @property
    def axis_index(self) -> int:
        """Column of δ it adds to (0 roll, 1 pitch, 2 heading)."""
        return AXES.index(self.axis)

    @property
    def unit(self) -> str:
        """Unit of its coefficient."""
        unit = REGRESSORS[self.regressor].unit
        return "rad/rad" if unit == "rad" else f"rad per {unit}"

    @classmethod
    def parse(cls, name: str) -> MotionTerm:
        """A term from its name.

        Raises:
            InputError: not ``"<axis>:<regressor>"`` with a known axis and regressor.
        """
        axis, sep, regressor = str(name).strip().partition(":")
        if not sep or axis not in AXES or regressor not in REGRESSORS:
            raise InputError(
                f"motion term {name!r}: expected '<axis>:<regressor>' with axis one of "
                f"{', '.join(AXES)} and regressor one of {', '.join(REGRESSORS)}"
            )
        return cls(axis, regressor)


def parse_terms(names: Sequence[str]) -> tuple[MotionTerm, ...]:
    """Terms from their names, each once (order kept).

    Raises:
        InputError: an unknown or repeated term.
    """
    terms = tuple(MotionTerm.parse(n) for n in names)
    seen = [t.name for t in terms]
    if len(set(seen)) != len(seen):
        raise InputError(f"motion terms: each term once, got {', '.join(seen)}")
    return terms


def reference_of(samples: MotionSamples) -> tuple[float, float]:
    """The reference list and trim (R₀, P₀) of (M1): the mean roll and pitch of the samples."""
    return (float(np.mean(samples.R)), float(np.mean(samples.P)))


def regressor_values(
    samples: MotionSamples, terms: Sequence[MotionTerm], reference: tuple[float, float]
) -> FloatArray:
    """``x_k`` of each term at each sample, shape (n, k) (uncentred)."""
    n = int(np.asarray(samples.R).size)
    out = np.empty((n, len(terms)))
    for j, term in enumerate(terms):
        out[:, j] = REGRESSORS[term.regressor].value(samples, reference)
    return out


@dataclass(frozen=True)
class MotionModel:
    """The motion terms of a calibration: (M1) without the constants.

    Attributes:
        terms: Term names, ``"<axis>:<regressor>"``.
        coefficients: ``c_k``, rad per unit of the regressor (SI).
        centres: ``x̄_k``, the regressor's mean over the calibration's samples.
        reference: (R₀, P₀), rad: the swing's zero.
    """

    terms: tuple[str, ...]
    coefficients: tuple[float, ...]
    centres: tuple[float, ...]
    reference: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        """Require known terms, one finite coefficient and centre each, a finite reference."""
        parsed = parse_terms(self.terms)
        object.__setattr__(self, "terms", tuple(t.name for t in parsed))
        for name in ("coefficients", "centres"):
            values = tuple(float(v) for v in getattr(self, name))
            if len(values) != len(parsed) or not all(math.isfinite(v) for v in values):
                raise InputError(
                    f"motion {name}: expected {len(parsed)} finite numbers (one per term "
                    f"{', '.join(self.terms) or '-'}), got {getattr(self, name)!r}"
                )
            object.__setattr__(self, name, values)
        ref = tuple(float(v) for v in self.reference)
        if len(ref) != 2 or not all(math.isfinite(v) for v in ref):
            raise InputError(
                f"motion reference: expected (roll, pitch) rad, got {self.reference!r}"
            )
        object.__setattr__(self, "reference", ref)

    @property
    def parsed(self) -> tuple[MotionTerm, ...]:
        """The terms as :class:`MotionTerm`."""
        return tuple(MotionTerm.parse(n) for n in self.terms)

    @property
    def needs_derivatives(self) -> bool:
        """Whether evaluating the model needs the attitude's rates or accelerations."""
        return any(REGRESSORS[t.regressor].needs_derivatives for t in self.parsed)

    def columns(self, samples: MotionSamples) -> FloatArray:
        """``dδ/dc``: shape (n, 3, k), the centred regressor on its term's axis."""
        parsed = self.parsed
        x = regressor_values(samples, parsed, self.reference) - np.asarray(self.centres)
        out = np.zeros((x.shape[0], 3, len(parsed)))
        for j, term in enumerate(parsed):
            out[:, term.axis_index, j] = x[:, j]
        return out

    def error(self, samples: MotionSamples) -> FloatArray:
        """The motion part of δ of (M1) at each sample, shape (n, 3), rad."""
        out: FloatArray = self.columns(samples) @ np.asarray(self.coefficients)
        return out

    def to_json_dict(self) -> dict[str, object]:
        """``{"terms": [...], "coefficients": [...], "centres": [...], "reference": [R₀, P₀]}``."""
        return {
            "terms": list(self.terms),
            "coefficients": list(self.coefficients),
            "centres": list(self.centres),
            "reference": list(self.reference),
        }

    @classmethod
    def from_json_dict(cls, data: Mapping[str, object]) -> MotionModel:
        """From :meth:`to_json_dict`'s form.

        Raises:
            InputError: not that form (the message says what is wrong).
        """
        if not isinstance(data, Mapping) or not all(
            isinstance(data.get(k), list) for k in ("terms", "coefficients", "centres")
        ):
            raise InputError(
                "motion: expected an object with lists 'terms', 'coefficients', 'centres', "
                f"got {data!r}"
            )
        lists = {k: cast(list[object], data[k]) for k in ("terms", "coefficients", "centres")}
        reference = data.get("reference", [0.0, 0.0])
        numbers = [*lists["coefficients"], *lists["centres"]]
        if not isinstance(reference, list) or any(
            isinstance(v, bool) or not isinstance(v, int | float) for v in [*numbers, *reference]
        ):
            raise InputError("motion: coefficients, centres and reference must be numbers")
        return cls(
            terms=tuple(str(t) for t in lists["terms"]),
            coefficients=tuple(float(cast(float, v)) for v in lists["coefficients"]),
            centres=tuple(float(cast(float, v)) for v in lists["centres"]),
            reference=tuple(float(v) for v in reference),  # type: ignore[arg-type]
        )

    def describe(self, sigmas: Sequence[float] | None = None) -> str:
        """``roll:roll_rate = 2.1e-04 ± 1.0e-05 rad per rad/s; ...`` (``-`` without terms)."""
        if not self.terms:
            return "-"
        parts = []
        for k, term in enumerate(self.parsed):
            text = f"{term.name} = {self.coefficients[k]:.3g}"
            if sigmas is not None:
                text += f" ± {sigmas[k]:.2g}"
            parts.append(f"{text} {term.unit}")
        return "; ".join(parts)
