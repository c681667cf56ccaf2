"""Residuals against the truth: what "before" and "after" mean in the demo's Table 1.

For every measurement the residual is the station angle minus the true
direction of the target from the true station, both from the simulator's
truth (``Scenario.theodolite.ca_true``, ``ce_true``):

* **before**: the raw station angles with the measured attitude (CA, CE of
  Eq. 1-3, the ``raw_*`` of the compensation output);
* **after**: the compensated angles (REA, REE of Eq. 16).

Every compensation goes through
:func:`theodolite_comp.procedure.stream_compensation.compensate_measurements`, the
one path of the compensation node and ``theodolite-comp compensate``, with the
calibration of each estimator; the **true-bias floor** is the same
compensation with the true mean attitude error of the segment. So "after" is
never the estimator's own fit residual. Azimuth residuals are plain ΔA
(wrapped), not ΔA·cos E, as in the paper.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from theodolite_comp.demo.runs import SimulatedRun
from theodolite_comp.method.angles import angle_difference, to_arcsec
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.method.compensation import INVALID, Calibration
from theodolite_comp.method.validation import FloatArray
from theodolite_comp.procedure.compensation_options import CompensationOptions
from theodolite_comp.procedure.stream_compensation import (
    CompensatedBatch,
    compensate_measurements,
)

#: The estimators compared, in table order.
ESTIMATORS: tuple[str, ...] = ("segmented", "conventional", "joint_robust", "motion_model", "floor")

#: Column titles of the estimators.
ESTIMATOR_TITLES: Mapping[str, str] = {
    "segmented": "segmented (paper)",
    "conventional": "conventional OLS",
    "joint_robust": "joint robust",
    "motion_model": "motion model (stored calibration)",
    "floor": "true-bias floor",
}


@dataclass(frozen=True)
class Residuals:
    """Residuals of some measurements against the truth (rad), with their times (s)."""

    azimuth: FloatArray
    elevation: FloatArray
    t_s: FloatArray

    def __len__(self) -> int:
        return int(self.azimuth.size)

    @property
    def rms_arcsec(self) -> tuple[float, float]:
        """(azimuth, elevation) RMS in arcseconds (NaN when empty)."""
        if self.azimuth.size == 0:
            return (float("nan"), float("nan"))
        a = to_arcsec(self.azimuth)
        e = to_arcsec(self.elevation)
        return (float(np.sqrt(np.mean(a * a))), float(np.sqrt(np.mean(e * e))))

    @classmethod
    def pooled(cls, parts: Iterable[Residuals]) -> Residuals:
        """All samples of several residual sets (for the aggregate rows)."""
        items = list(parts)
        if not items:
            return cls(np.empty(0), np.empty(0), np.empty(0))
        return cls(
            np.concatenate([p.azimuth for p in items]),
            np.concatenate([p.elevation for p in items]),
            np.concatenate([p.t_s for p in items]),
        )


def compensate_run(run: SimulatedRun, calibration: Calibration | None) -> CompensatedBatch:
    """Every measurement of the run through the one compensation path."""
    return compensate_measurements(
        run.data.theodolite,
        run.data.attitude,
        calibration,
        CompensationOptions.from_settings(run.settings),
    )


def truth_residuals(run: SimulatedRun, batch: CompensatedBatch, *, raw: bool) -> Residuals:
    """Compensated (or, with ``raw``, uncompensated) angles minus the true direction."""
    result = batch.result
    ok = result.status != INVALID
    theo = run.scenario.theodolite
    azimuth = result.raw_azimuth if raw else result.azimuth
    elevation = result.raw_elevation if raw else result.elevation
    return Residuals(
        azimuth=np.asarray(angle_difference(azimuth[ok], theo.ca_true[ok])),
        elevation=np.asarray(elevation[ok] - theo.ce_true[ok]),
        t_s=run.seconds(run.data.theodolite.stamp_ns[ok]),
    )


def floor_model(run: SimulatedRun) -> AttitudeErrorModel:
    """The true mean attitude error over the run's measurement epochs (the floor's calibration).

    From the simulator's truth (``Scenario.theodolite.err_*``: bias, settling
    and periodic error at each measurement epoch, without the white noise of
    the published samples, whose mean is zero): the best constant-offset
    correction short of fitting the truth itself.
    """
    theo = run.scenario.theodolite
    return AttitudeErrorModel(
        err_roll=float(np.mean(theo.err_roll)),
        err_pitch=float(np.mean(theo.err_pitch)),
        err_heading=float(np.mean(theo.err_heading)),
        calibration_id=f"truth-{run.name}",
        method="truth",
    )


@dataclass(frozen=True)
class Evaluation:
    """Before and after (per estimator) residuals of one run."""

    before: Residuals
    after: Mapping[str, Residuals]
    invalid: int


def evaluate(run: SimulatedRun, calibrations: Mapping[str, Calibration | None]) -> Evaluation:
    """Compensate the run with each estimator's calibration and measure against the truth.

    An estimator without a calibration (None) gets an empty residual set (NaN RMS).
    """
    raw = compensate_run(run, None)
    after: dict[str, Residuals] = {}
    for name in ESTIMATORS:
        calibration = calibrations.get(name)
        if calibration is None:
            after[name] = Residuals(np.empty(0), np.empty(0), np.empty(0))
        else:
            after[name] = truth_residuals(run, compensate_run(run, calibration), raw=False)
    invalid = int(np.count_nonzero(raw.result.status == INVALID))
    return Evaluation(truth_residuals(run, raw, raw=True), after, invalid)


def pooled(evaluations: Iterable[Evaluation]) -> Evaluation:
    """The evaluations of several runs as one (an aggregate row of Table 1)."""
    items = list(evaluations)
    return Evaluation(
        before=Residuals.pooled(e.before for e in items),
        after={n: Residuals.pooled(e.after[n] for e in items) for n in ESTIMATORS},
        invalid=sum(e.invalid for e in items),
    )
