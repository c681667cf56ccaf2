"""The regression history as the input of the Eq. 14 extrapolation.

Which stored results enter the fit (`MEASURED_DECISIONS`): those of an
actual regression, i.e. decision "accepted", and "failed" attempts whose
regression did give finite numbers (a pre-mission attempt that disagreed with
the extrapolation: the paper feeds every observation into the next fit).
"blended" and "extrapolated" results are made from the fit itself and are
left out, as is anything with an unknown Ks or a non-finite estimate.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np

from theodolite_comp.errors import EstimationError, InputError
from theodolite_comp.method.covariance import ParameterCovariance
from theodolite_comp.method.extrapolation import (
    Extrapolation,
    QuadraticFit,
    SimilarityKernel,
    fit_motion_trend,
    fit_quadratic,
)
from theodolite_comp.method.motion_terms import MotionModel
from theodolite_comp.procedure.calibration_record import CalibrationRecord, Decision

MEASURED_DECISIONS: Final[tuple[Decision, ...]] = ("accepted", "failed")
"""Decisions whose (finite) estimates come from a regression and enter Eq. 14."""

MOTION_DECISIONS: Final[tuple[Decision, ...]] = (*MEASURED_DECISIONS, "in_mission")
"""Decisions whose motion terms were measured: those of a regression, and those a mission
measured itself (whose constants are the calibration's, so only its terms enter)."""


def usable_for_extrapolation(record: CalibrationRecord) -> bool:
    """True when a stored result enters the Eq. 14 fit (see `MEASURED_DECISIONS`)."""
    return (
        record.decision in MEASURED_DECISIONS
        and record.conditions.ks is not None
        and all(math.isfinite(v) for v in (record.err_roll, record.err_pitch, record.err_heading))
    )


def usable_for_motion_trend(record: CalibrationRecord) -> bool:
    """True when a stored result's motion terms enter Eq. 14's motion trend."""
    return (
        record.decision in MOTION_DECISIONS
        and record.conditions.ks is not None
        and (record.decision == "in_mission" or usable_for_extrapolation(record))
    )


def fit_extrapolation(
    records: Iterable[CalibrationRecord],
    ks: float,
    power_on_s: float | None = None,
    *,
    kernel: SimilarityKernel | None = None,
) -> Extrapolation:
    """Fit Eq. 14 over stored results, weighted by similarity to (ks, power_on_s).

    Args:
        records: stored results; those not `usable_for_extrapolation` are skipped.
        ks: the current Ks (Eq. 13).
        power_on_s: the current power-on duration of the attitude system (s).
        kernel: the similarity kernel (default `SimilarityKernel()`).

    Raises:
        InputError: ks not finite and >= 0, or power_on_s negative.
        EstimationError: fewer than three distinct Ks among the usable results.
    """
    if not (math.isfinite(ks) and ks >= 0.0):
        raise InputError(f"ks: must be finite and >= 0, got {ks}")
    if power_on_s is not None and not (math.isfinite(power_on_s) and power_on_s >= 0.0):
        raise InputError(f"power_on_s: must be finite and >= 0, got {power_on_s}")
    kern = kernel or SimilarityKernel()
    records = list(records)
    usable: Sequence[CalibrationRecord] = [r for r in records if usable_for_extrapolation(r)]
    with_terms = [r for r in records if usable_for_motion_trend(r)]
    motion_weights = [
        kern.weight(_ks_of(r), r.conditions.power_on_s, ks, power_on_s) for r in with_terms
    ]
    ks_values = np.array([_ks_of(r) for r in usable], dtype=np.float64)
    weights = np.array(
        [kern.weight(_ks_of(r), r.conditions.power_on_s, ks, power_on_s) for r in usable],
        dtype=np.float64,
    )

    def fit(values: list[float], axis: str) -> QuadraticFit:
        try:
            return fit_quadratic(ks_values, np.array(values, dtype=np.float64), weights)
        except EstimationError as exc:
            raise EstimationError(
                f"no extrapolation of {axis} from {len(usable)} usable stored result(s): {exc}"
            ) from None

    return Extrapolation(
        motion=fit_motion_trend(
            [r.motion for r in with_terms],
            [_ks_of(r) for r in with_terms],
            motion_weights,
            [r.calibration_id for r in with_terms],
        ),
        roll=fit([r.err_roll for r in usable], "ErrR"),
        pitch=fit([r.err_pitch for r in usable], "ErrP"),
        heading=fit([r.err_heading for r in usable], "ErrH"),
        reference_ks=ks,
        reference_power_on_s=power_on_s,
        kernel=kern,
        calibration_ids=tuple(r.calibration_id for r in usable),
        weights=tuple(float(w) for w in weights),
    )


def _ks_of(record: CalibrationRecord) -> float:
    ks = record.conditions.ks
    return math.nan if ks is None else ks


@dataclass(frozen=True)
class WeightedRecord:
    """A stored result with its similarity weight (`SimilarityKernel`) in (0, 1]."""

    record: CalibrationRecord
    weight: float


def weigh_by_similarity(
    records: Iterable[CalibrationRecord],
    ks: float,
    power_on_s: float | None = None,
    *,
    kernel: SimilarityKernel | None = None,
    measured_only: bool = True,
    min_weight: float = 0.0,
    limit: int | None = None,
) -> list[WeightedRecord]:
    """Results weighted by the similarity of their conditions, most similar first.

    Args:
        records: Stored results.
        ks: The Ks now (Eq. 13).
        power_on_s: The attitude system's power-on duration now (s).
        kernel: The similarity kernel (default `SimilarityKernel()`).
        measured_only: Keep only results usable by Eq. 14 (`usable_for_extrapolation`);
            else every result with a known Ks.
        min_weight: Drop results weighing less.
        limit: At most this many.

    Raises:
        InputError: ks not finite.
    """
    if not math.isfinite(ks):
        raise InputError(f"ks: must be finite, got {ks}")
    kern = kernel or SimilarityKernel()
    weighted = []
    for record in records:
        if measured_only and not usable_for_extrapolation(record):
            continue
        if record.conditions.ks is None:
            continue
        weight = kern.weight(record.conditions.ks, record.conditions.power_on_s, ks, power_on_s)
        if weight >= min_weight:
            weighted.append(WeightedRecord(record=record, weight=weight))
    weighted.sort(key=lambda w: (-w.weight, -w.record.stamp_ns))
    return weighted[:limit] if limit is not None else weighted


@dataclass(frozen=True)
class StoredTerm:
    """What the stored results say of one motion term (METHOD.md §10).

    Attributes:
        term: Its name.
        mean: The similarity- and precision-weighted mean coefficient.
        sigma: The σ of that mean from the results' own σ (NaN when none states one).
        spread: The weighted standard deviation of the results' coefficients: how
            much they disagree among themselves (0 with one result).
        calibration_ids: The results that have it, most similar first.
    """

    term: str
    mean: float
    sigma: float
    spread: float
    calibration_ids: tuple[str, ...]


def stored_terms(
    records: Iterable[CalibrationRecord],
    ks: float,
    power_on_s: float | None = None,
    *,
    kernel: SimilarityKernel | None = None,
) -> dict[str, StoredTerm]:
    """Every motion term of the stored results (calibrations and missions' own), weighted by
    their similarity to (ks, power_on_s) and their stated σ."""
    found: dict[str, list[tuple[float, float, float, str]]] = {}
    for weighted in weigh_by_similarity(
        records, ks, power_on_s, kernel=kernel, measured_only=False
    ):
        r = weighted.record
        if r.motion is None or not usable_for_motion_trend(r):
            continue
        for name, coefficient in zip(r.motion.terms, r.motion.coefficients, strict=True):
            stated = math.nan
            if r.covariance is not None and name in r.covariance.parameters:
                stated = float(np.sqrt(max(r.covariance.restricted((name,))[0, 0], 0.0)))
            found.setdefault(name, []).append(
                (coefficient, stated, weighted.weight, r.calibration_id)
            )
    return {name: _stored_term(name, rows) for name, rows in found.items()}


def _stored_term(name: str, rows: list[tuple[float, float, float, str]]) -> StoredTerm:
    """One term's stored values (coefficient, stated σ, similarity weight, id) combined."""
    c = np.array([row[0] for row in rows])
    s = np.array([row[1] for row in rows])
    w = np.array([row[2] for row in rows])
    known = np.isfinite(s) & (s > 0.0)
    precision = np.where(known, 1.0 / np.where(known, s, 1.0) ** 2, 0.0)
    weights = w * precision if known.all() else w
    mean = float(np.average(c, weights=weights)) if weights.sum() > 0 else float(np.mean(c))
    sigma = float(1.0 / math.sqrt(precision.sum())) if known.all() else math.nan
    spread = float(np.sqrt(np.average((c - mean) ** 2, weights=w))) if c.size > 1 else 0.0
    return StoredTerm(name, mean, sigma, spread, tuple(row[3] for row in rows))


def term_disagreements(
    motion: MotionModel | None,
    covariance: ParameterCovariance | None,
    stored: Mapping[str, StoredTerm],
    *,
    significance: float = 3.0,
) -> list[str]:
    """One line per term of a new result whose coefficient disagrees with the stored results
    of the same term beyond ``significance`` times their combined σ."""
    if motion is None:
        return []
    lines = []
    for name, c in zip(motion.terms, motion.coefficients, strict=True):
        if name not in stored:
            continue
        s = stored[name]
        own = math.nan
        if covariance is not None and name in covariance.parameters:
            own = float(np.sqrt(max(covariance.restricted((name,))[0, 0], 0.0)))
        combined = math.sqrt(np.nansum([own**2, s.sigma**2]))
        if not combined > 0.0 or abs(c - s.mean) <= significance * combined:
            continue
        lines.append(
            f"motion term {name} = {c:.3g} disagrees with the {len(s.calibration_ids)} stored "
            f"result(s) of it ({s.mean:.3g} ± {s.sigma:.2g}, which scatter by {s.spread:.2g} "
            f"among themselves) by {abs(c - s.mean) / combined:.1f}σ: its relation to the "
            "motion may not carry into the mission, which measures it itself (METHOD.md §10)"
        )
    return lines
