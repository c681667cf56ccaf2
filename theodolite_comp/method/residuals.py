"""Residuals of target observations (METHOD.md §3) and the data the estimators share.

A target whose true direction (CA_true, CE_true) from T is known (surveyed,
:func:`theodolite_comp.method.geodesy.target_direction`) is observed at deck angles
(A, E) while the attitude system reports (R, P, H). The residuals::

    ErrA = CA(A, E, R, P, H) - CA_true     wrapped to (-π, π]
    ErrE = CE(A, E, R, P, H) - CE_true

are what the measured attitude's errors add to the station angles (Eq. 6).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import wrap_pi
from theodolite_comp.method.frames import _deck_to_station
from theodolite_comp.method.partials import Partials, _partials
from theodolite_comp.method.validation import (
    FloatArray,
    azimuth_array,
    elevation_array,
    finite_array,
    finite_scalar,
    positive_scalar,
    roll_array,
    same_length_1d,
)


@dataclass(frozen=True)
class AngleResiduals:
    """Station-angle residuals, rad.

    Attributes:
        err_a: ErrA, wrapped to (-π, π].
        err_e: ErrE.
    """

    err_a: FloatArray
    err_e: FloatArray


def angle_residuals(
    ca: ArrayLike, ce: ArrayLike, ca_true: ArrayLike, ce_true: ArrayLike
) -> AngleResiduals:
    """Residuals of computed against true station angles.

    Args:
        ca: Station azimuth computed with the measured attitude, rad.
        ce: Station elevation computed with the measured attitude, rad.
        ca_true: True azimuth of the target, rad.
        ce_true: True (apparent, if refraction is modelled) elevation, rad.

    Returns:
        ``ErrA = wrap_pi(ca - ca_true)`` and ``ErrE = ce - ce_true``.

    Raises:
        InputError: an argument is missing, not finite, out of range, or the
            lengths differ.
    """
    a, e, at, et = same_length_1d(
        1,
        ca=azimuth_array("ca", ca),
        ce=elevation_array("ce", ce),
        ca_true=azimuth_array("ca_true", ca_true),
        ce_true=elevation_array("ce_true", ce_true),
    )
    return AngleResiduals(err_a=wrap_pi(a - at), err_e=e - et)


@dataclass(frozen=True, init=False)
class Observations:
    """Target observations with their residuals: the input of every estimator.

    Construct with keywords; every array is checked (finite, in range, one
    length; scalars broadcast, e.g. one attitude for a static test) and
    stored as a 1-D float64 array.

    Attributes:
        A: Deck azimuth, rad.
        E: Deck elevation, rad.
        R: Measured roll, rad.
        P: Measured pitch, rad.
        H: Measured heading, rad.
        err_a: ErrA, rad, in (-π, π].
        err_e: ErrE, rad.
        t: Epoch of each sample, s on any clock shared by the data set (None
            when not known); the estimators use it to find samples whose
            errors may be correlated (:func:`time_blocks`).
        rates: (Ṙ, Ṗ, Ḣ) of the measured attitude at each sample, rad/s (None
            when not known): what a time offset between the clocks turns
            into attitude error (METHOD.md §9).
        accelerations: (R̈, P̈, Ḧ), rad/s², for a time shift to second order.
        partials: dAR, dAP, dER, dEP at each sample (Eq. 4-5), computed once.
    """

    A: FloatArray
    E: FloatArray
    R: FloatArray
    P: FloatArray
    H: FloatArray
    err_a: FloatArray
    err_e: FloatArray
    t: FloatArray | None = field(repr=False, compare=False)
    rates: tuple[FloatArray, FloatArray, FloatArray] | None = field(repr=False, compare=False)
    accelerations: tuple[FloatArray, FloatArray, FloatArray] | None = field(
        repr=False, compare=False
    )
    partials: Partials = field(repr=False, compare=False)

    def __init__(
        self,
        *,
        A: ArrayLike,
        E: ArrayLike,
        R: ArrayLike,
        P: ArrayLike,
        H: ArrayLike,
        err_a: ArrayLike,
        err_e: ArrayLike,
        t: ArrayLike | None = None,
        rates: tuple[ArrayLike, ArrayLike, ArrayLike] | None = None,
        accelerations: tuple[ArrayLike, ArrayLike, ArrayLike] | None = None,
    ) -> None:
        """Check the arrays and compute the partials.

        Raises:
            InputError: an argument is missing, not finite, out of range, or the
                lengths differ.
        """
        arrays = same_length_1d(
            1,
            A=azimuth_array("A", A),
            E=elevation_array("E", E),
            R=roll_array("R", R),
            P=elevation_array("P", P),
            H=azimuth_array("H", H),
            err_a=finite_array("err_a", err_a, -np.pi, np.pi),
            err_e=finite_array("err_e", err_e, -np.pi, np.pi),
        )
        for name, arr in zip(("A", "E", "R", "P", "H", "err_a", "err_e"), arrays, strict=True):
            # Broadcast views are read-only and may share memory: keep contiguous copies.
            object.__setattr__(self, name, np.ascontiguousarray(arr))
        epochs = None
        if t is not None:
            epochs = np.ascontiguousarray(
                np.broadcast_to(finite_array("t", t, unit="s"), self.A.shape), dtype=np.float64
            )
        object.__setattr__(self, "t", epochs)
        for name, value in (("rates", rates), ("accelerations", accelerations)):
            triple = None
            if value is not None:
                triple = tuple(
                    np.ascontiguousarray(
                        np.broadcast_to(
                            finite_array(f"{name}[{k}]", v, unit="rad/s"), self.A.shape
                        ),
                        dtype=np.float64,
                    )
                    for k, v in enumerate(value)
                )
                if len(triple) != 3:
                    raise InputError(f"{name}: expected (roll, pitch, heading), got {len(triple)}")
            object.__setattr__(self, name, triple)
        object.__setattr__(self, "partials", _partials(self.A, self.E, self.R, self.P))

    @property
    def n_samples(self) -> int:
        """Number of observations."""
        return int(self.A.size)

    @classmethod
    def concatenate(cls, parts: Sequence[Observations]) -> Observations:
        """One set of several; an optional field (epochs, rates) only when every part has it.

        Raises:
            InputError: no part.
        """
        if not parts:
            raise InputError("observations: nothing to concatenate")

        def cat(name: str) -> FloatArray:
            return np.concatenate([getattr(o, name) for o in parts])

        def cat3(name: str) -> tuple[FloatArray, FloatArray, FloatArray] | None:
            values = [getattr(o, name) for o in parts]
            if any(v is None for v in values):
                return None
            r, p, h = (np.concatenate([v[k] for v in values]) for k in range(3))
            return (r, p, h)

        return cls(
            A=cat("A"),
            E=cat("E"),
            R=cat("R"),
            P=cat("P"),
            H=cat("H"),
            err_a=cat("err_a"),
            err_e=cat("err_e"),
            t=None if any(o.t is None for o in parts) else cat("t"),
            rates=cat3("rates"),
            accelerations=cat3("accelerations"),
        )

    def select(self, keep: NDArray[np.bool_]) -> Observations:
        """The observations where ``keep`` is true, with their epochs and rates.

        Raises:
            InputError: ``keep`` is not one flag per observation, or keeps none.
        """
        mask = np.asarray(keep, dtype=bool)
        if mask.shape != self.A.shape or not mask.any():
            raise InputError(
                f"observations: expected one flag per observation ({self.n_samples}) keeping "
                f"at least one, got shape {mask.shape} keeping {int(np.count_nonzero(mask))}"
            )

        def part(
            value: tuple[FloatArray, FloatArray, FloatArray] | None,
        ) -> tuple[FloatArray, FloatArray, FloatArray] | None:
            return None if value is None else (value[0][mask], value[1][mask], value[2][mask])

        return Observations(
            A=self.A[mask],
            E=self.E[mask],
            R=self.R[mask],
            P=self.P[mask],
            H=self.H[mask],
            err_a=self.err_a[mask],
            err_e=self.err_e[mask],
            t=None if self.t is None else self.t[mask],
            rates=part(self.rates),
            accelerations=part(self.accelerations),
        )

    def rows(self, start: int, stop: int) -> Observations:
        """The observations ``start:stop`` as views (no copy, no check: they are this one's),
        for the estimators that go through a long record a chunk at a time
        (:func:`chunk_bounds`)."""
        out = object.__new__(Observations)
        part = slice(start, stop)
        for name in ("A", "E", "R", "P", "H", "err_a", "err_e"):
            object.__setattr__(out, name, getattr(self, name)[part])
        object.__setattr__(out, "t", None if self.t is None else self.t[part])
        for name in ("rates", "accelerations"):
            value = getattr(self, name)
            object.__setattr__(out, name, None if value is None else tuple(v[part] for v in value))
        p = self.partials
        object.__setattr__(
            out, "partials", Partials(p.dar[part], p.dap[part], p.der[part], p.dep[part])
        )
        return out

    @classmethod
    def joined(cls, n: int, parts: Iterable[Observations]) -> Observations:
        """The ``n`` observations of consecutive chunks made apart (:meth:`chunks` undone),
        taken one at a time from ``parts`` (each part can go once copied), not checked nor
        their partials computed again (each part was). An optional field only when every
        part has it.

        Raises:
            InputError: the parts do not hold ``n`` observations.
        """
        chunks = iter(parts)
        first = next(chunks, None)
        second = next(chunks, None)
        if first is not None and second is None and first.n_samples == n:
            return first  # one chunk: the whole series, as it was made
        arrays: dict[str, FloatArray | None] = {}
        start = 0
        for part in itertools.chain((first, second), chunks):
            if part is None:
                continue
            fields = _flat_fields(part)
            if not arrays:
                arrays = {k: None if v is None else np.empty(n) for k, v in fields.items()}
            stop = start + part.n_samples
            if stop > n:
                break
            for k, v in fields.items():
                target = arrays[k]
                if v is None:
                    arrays[k] = None
                elif target is not None:
                    target[start:stop] = v
            start = stop
        if start != n or not arrays:
            raise InputError(f"observations: expected parts of {n} observations in all")
        return cls.of_fields(arrays)

    def fields(self) -> dict[str, FloatArray | None]:
        """Every per-observation array by name (the rates' and accelerations' three apart,
        the partials by their names; None where not known): what :meth:`of_fields` takes
        back, e.g. from a store kept outside the process' memory."""
        return _flat_fields(self)

    @classmethod
    def of_fields(cls, fields: Mapping[str, FloatArray | None]) -> Observations:
        """The observations of :meth:`fields` (the arrays taken as they are: not checked nor
        their partials computed again; an optional field may be left out)."""
        out = object.__new__(cls)
        for name in ("A", "E", "R", "P", "H", "err_a", "err_e"):
            object.__setattr__(out, name, fields[name])
        object.__setattr__(out, "t", fields.get("t"))
        for name in ("rates", "accelerations"):
            triple = [fields.get(f"{name}{k}") for k in range(3)]
            object.__setattr__(out, name, None if any(v is None for v in triple) else tuple(triple))
        dar, dap, der, dep = (fields[k] for k in ("dar", "dap", "der", "dep"))
        assert dar is not None and dap is not None and der is not None and dep is not None
        object.__setattr__(out, "partials", Partials(dar, dap, der, dep))
        return out

    def chunks(self, size: int | None = None) -> list[Observations]:
        """The observations in consecutive chunks of at most ``size`` (default
        :data:`CHUNK_SAMPLES`), as views (:meth:`rows`)."""
        return [self.rows(a, b) for a, b in chunk_bounds(self.n_samples, size)]

    def shifted(self, time_offset: float) -> Observations:
        """The observations with the attitude taken at ``t + time_offset`` (METHOD.md §9).

        The attitude stamped ``time_offset`` late is the one valid at each
        measurement's epoch: ``X(t + τ) = X + τ·Ẋ + τ²/2·Ẍ`` (second order; the
        third-order term is below 0.2″ for τ ≤ 50 ms at sea state 5). The true
        directions stay; the residuals are recomputed.

        Raises:
            InputError: the observations carry no rates, or a non-finite offset.
        """
        tau = finite_scalar("time_offset", time_offset)
        if tau == 0.0:
            return self
        if self.rates is None or self.accelerations is None:
            raise InputError(
                "observations: no attitude rates, cannot apply a time offset "
                "(build them with rates, as observe_targets does)"
            )
        ca, ce = _deck_to_station(self.A, self.E, self.R, self.P, self.H)
        shifted = [
            x + tau * v + 0.5 * tau * tau * a
            for x, v, a in zip(
                (self.R, self.P, self.H), self.rates, self.accelerations, strict=True
            )
        ]
        r, p, h = shifted[0], shifted[1], np.mod(shifted[2], 2.0 * np.pi)
        ca_new, ce_new = _deck_to_station(self.A, self.E, r, p, h)
        return Observations(
            A=self.A,
            E=self.E,
            R=wrap_pi(r),
            P=p,
            H=h,
            err_a=wrap_pi(self.err_a + ca_new - ca),
            err_e=self.err_e + ce_new - ce,
            t=self.t,
            rates=self.rates,
            accelerations=self.accelerations,
        )

    @classmethod
    def from_targets(
        cls,
        A: ArrayLike,
        E: ArrayLike,
        R: ArrayLike,
        P: ArrayLike,
        H: ArrayLike,
        *,
        ca_true: ArrayLike,
        ce_true: ArrayLike,
        t: ArrayLike | None = None,
        rates: tuple[ArrayLike, ArrayLike, ArrayLike] | None = None,
        accelerations: tuple[ArrayLike, ArrayLike, ArrayLike] | None = None,
    ) -> Observations:
        """Observations of targets of known direction; computes the residuals.

        Args:
            A: Deck azimuth of each observation, rad.
            E: Deck elevation, rad.
            R: Measured roll, rad.
            P: Measured pitch, rad.
            H: Measured heading, rad.
            ca_true: True azimuth of the observed target from T, rad.
            ce_true: True (apparent) elevation, rad.
            t: Epoch of each observation, s (optional).
            rates: (Ṙ, Ṗ, Ḣ) at each observation, rad/s (optional).
            accelerations: (R̈, P̈, Ḧ), rad/s² (optional).

        Returns:
            The observations with ErrA, ErrE.

        Raises:
            InputError: an argument is missing, not finite, out of range, or the
                lengths differ.
        """
        a, e, r, p, h = same_length_1d(
            1,
            A=azimuth_array("A", A),
            E=elevation_array("E", E),
            R=roll_array("R", R),
            P=elevation_array("P", P),
            H=azimuth_array("H", H),
        )
        ca, ce = _deck_to_station(a, e, r, p, h)
        res = angle_residuals(ca, ce, ca_true, ce_true)
        return cls(
            A=a,
            E=e,
            R=r,
            P=p,
            H=h,
            err_a=res.err_a,
            err_e=res.err_e,
            t=t,
            rates=rates,
            accelerations=accelerations,
        )


def _flat_fields(obs: Observations) -> dict[str, FloatArray | None]:
    """Every per-observation array of some observations by name (the rates' and the
    accelerations' three apart, the partials by their names; None where not known)."""
    out: dict[str, FloatArray | None] = {
        name: getattr(obs, name) for name in ("A", "E", "R", "P", "H", "err_a", "err_e", "t")
    }
    for name in ("rates", "accelerations"):
        value = getattr(obs, name)
        for k in range(3):
            out[f"{name}{k}"] = None if value is None else value[k]
    for name in ("dar", "dap", "der", "dep"):
        out[name] = getattr(obs.partials, name)
    return out


#: Observations an estimator takes at a time when it goes through a long record in chunks:
#: the temporaries of one chunk (a Jacobian of some ten columns, the levelled vectors) are a
#: few tens of MB whatever the record's length, and numpy's per-call overhead is negligible.
CHUNK_SAMPLES: int = 65536


def chunk_bounds(n: int, size: int | None = None) -> list[tuple[int, int]]:
    """``(start, stop)`` of consecutive chunks of at most ``size`` of ``n`` items (one empty
    chunk when ``n`` is 0)."""
    step = CHUNK_SAMPLES if size is None else int(size)
    if step < 1:
        raise InputError(f"chunk size: expected an integer >= 1, got {size!r}")
    return [(a, min(a + step, n)) for a in range(0, max(n, 1), step)]


def chunk_rows(stacked: FloatArray, start: int, stop: int) -> FloatArray:
    """The rows of observations ``start:stop`` of a stacked ``[A rows; E rows]`` array (2n
    rows): their A rows, then their E rows."""
    n = stacked.shape[0] // 2
    out: FloatArray = np.concatenate((stacked[start:stop], stacked[n + start : n + stop]))
    return out


#: Default length of a block of possibly correlated residuals, s: several swing
#: periods (5-12 s at sea states 1-5), so that the periodic error averages out
#: within a block and neighbouring blocks are nearly independent.
DEFAULT_BLOCK_S: float = 30.0


def time_blocks(obs: Observations, block_s: float = DEFAULT_BLOCK_S) -> NDArray[np.int64] | None:
    """Block id of each observation: consecutive windows of ``block_s`` seconds.

    Args:
        obs: Observations (with epochs ``t``).
        block_s: Window length, s.

    Returns:
        Integer block ids, or None when the observations carry no epochs.

    Raises:
        InputError: a window length that is not a finite positive number.
    """
    if obs.t is None:
        return None
    length = positive_scalar("block_s", block_s)
    out: NDArray[np.int64] = np.floor((obs.t - float(np.min(obs.t))) / length).astype(np.int64)
    return out


def rms(x: ArrayLike) -> float:
    """Root mean square (the paper's "std", Table 1).

    Args:
        x: Values (non-empty).

    Returns:
        ``sqrt(mean(x²))``.

    Raises:
        InputError: empty or not finite.
    """
    (arr,) = same_length_1d(1, x=finite_array("x", x))
    return float(np.sqrt(np.mean(arr * arr)))
