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
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np

from theodolite_comp.errors import EstimationError, InputError
from theodolite_comp.method.extrapolation import (
    Extrapolation,
    QuadraticFit,
    SimilarityKernel,
    fit_motion_trend,
    fit_quadratic,
)
from theodolite_comp.procedure.calibration_record import CalibrationRecord, Decision

MEASURED_DECISIONS: Final[tuple[Decision, ...]] = ("accepted", "failed")
"""Decisions whose (finite) estimates come from a regression and enter Eq. 14."""


def usable_for_extrapolation(record: CalibrationRecord) -> bool:
    """True when a stored result enters the Eq. 14 fit (see `MEASURED_DECISIONS`)."""
    return (
        record.decision in MEASURED_DECISIONS
        and record.conditions.ks is not None
        and all(math.isfinite(v) for v in (record.err_roll, record.err_pitch, record.err_heading))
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
    usable: Sequence[CalibrationRecord] = [r for r in records if usable_for_extrapolation(r)]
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
            [r.motion for r in usable], ks_values, weights, [r.calibration_id for r in usable]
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
