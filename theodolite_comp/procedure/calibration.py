"""One calibration, end to end: observations → the estimator → a record.

The offline `regress`, the calibration node (through the pre-mission state
machine) and the demo call these functions; the equations themselves live in
:mod:`theodolite_comp.method.segmented_regression`,
:mod:`theodolite_comp.method.joint_regression` and
:mod:`theodolite_comp.method.fusion_weights`, the choice between them in
:mod:`theodolite_comp.method.estimator_choice`.
"""

from __future__ import annotations

import dataclasses
import math
import time
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.config import Settings, motion_term_names
from theodolite_comp.errors import EstimationError, InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.attitude import Attitude
from theodolite_comp.method.attitude_error import residual_rms_after
from theodolite_comp.method.covariance import ParameterCovariance
from theodolite_comp.method.estimator_choice import (
    AttitudeEstimate,
    DeterminationRule,
    TimeOffsetOptions,
    estimate_attitude_errors,
    sector_advice,
)
from theodolite_comp.method.fusion_weights import FusionWeights, estimate_fusion_weights
from theodolite_comp.method.geodesy import Geodetic
from theodolite_comp.method.motion_selection import SelectionOptions
from theodolite_comp.method.motion_terms import CANDIDATES
from theodolite_comp.method.outliers import OUTLIER_REASON, measurement_outliers
from theodolite_comp.method.residuals import Observations, rms, time_blocks
from theodolite_comp.method.sea_state import SeaState, estimate_sea_state
from theodolite_comp.method.segmented_regression import SegmentEstimates, SegmentOptions
from theodolite_comp.procedure.attempt_records import RegressionEstimate
from theodolite_comp.procedure.calibration_record import (
    CalibrationRecord,
    Conditions,
    Decision,
    Source,
)
from theodolite_comp.procedure.observations import (
    ObservationSet,
    attitude_at,
    merged_exclusions,
    seconds,
)
from theodolite_comp.procedure.series import AttitudeSeries, FixSeries, FloatArray
from theodolite_comp.procedure.target_planning import refusal_advice

#: The paper steps the GPS epochs of Eq. 12 by 200 ms (decorrelation from Eq. 8's samples).
GPS_EPOCH_STEP_S = 0.2
#: Fixes of the two antennas closer in time than this are one epoch.
GPS_PAIR_SKEW_S = 0.005


@dataclass(frozen=True)
class GpsEpochs:
    """Simultaneous fixes of both antennas with the measured attitude at each (Eq. 12)."""

    antenna1: Geodetic
    antenna2: Geodetic
    attitude: Attitude

    def __len__(self) -> int:
        return int(np.size(self.antenna1.lat))


def paired_gps_epochs(
    gps1: FixSeries | None,
    gps2: FixSeries | None,
    attitude: AttitudeSeries,
    *,
    step_s: float = GPS_EPOCH_STEP_S,
    max_skew_s: float = GPS_PAIR_SKEW_S,
) -> GpsEpochs | None:
    """Epochs, at least `step_s` apart, where both antennas have a fix within `max_skew_s`.

    None when either antenna is missing or no epoch pairs up.
    """
    if gps1 is None or gps2 is None or len(gps1) == 0 or len(gps2) == 0 or len(attitude) < 2:
        return None
    ok1 = gps1.status >= 0
    ok2 = gps2.status >= 0
    t2 = gps2.stamp_ns[ok2]
    if t2.size == 0:
        return None
    idx1 = np.flatnonzero(ok1)
    right = np.clip(np.searchsorted(t2, gps1.stamp_ns[idx1]), 1, max(t2.size - 1, 1))
    left = right - 1
    near = (
        np.where(
            np.abs(t2[left] - gps1.stamp_ns[idx1]) <= np.abs(t2[right] - gps1.stamp_ns[idx1]),
            left,
            right,
        )
        if t2.size > 1
        else np.zeros(idx1.size, dtype=np.int64)
    )
    skew = np.abs(t2[near] - gps1.stamp_ns[idx1]) * 1e-9
    paired = skew <= max_skew_s
    i1 = idx1[paired]
    i2 = np.flatnonzero(ok2)[near[paired]]
    if i1.size == 0:
        return None
    # Thin to one epoch per step (vectorized: the first fix of each step-long bin).
    stamps = gps1.stamp_ns[i1]
    bins = ((stamps - stamps[0]) // int(step_s * 1e9)).astype(np.int64)
    first = np.flatnonzero(np.r_[True, np.diff(bins) > 0])
    i1, i2 = i1[first], i2[first]
    origin = int(attitude.stamp_ns[0])
    att, valid = attitude_at(attitude, gps1.stamp_ns[i1], origin)
    i1, i2 = i1[valid], i2[valid]
    if i1.size == 0:
        return None
    return GpsEpochs(
        Geodetic(np.radians(gps1.latitude[i1]), np.radians(gps1.longitude[i1]), gps1.altitude[i1]),
        Geodetic(np.radians(gps2.latitude[i2]), np.radians(gps2.longitude[i2]), gps2.altitude[i2]),
        Attitude(att.roll[valid], att.pitch[valid], att.heading[valid]),
    )


@dataclass(frozen=True)
class RegressionOutcome:
    """The calibration of one data segment (Eq. 7-9, or what the geometry determines),
    with its diagnostics."""

    result: AttitudeEstimate
    weights: FusionWeights | None
    weights_note: str
    rms_azimuth_before: float
    rms_elevation_before: float
    rms_azimuth_after: float
    rms_elevation_after: float
    known_time_offset: float = 0.0

    @property
    def time_offset(self) -> float:
        """The clock offset in force: the known one plus what the data determined, s."""
        return self.known_time_offset + self.result.time_offset

    @property
    def message(self) -> str:
        """How the result was obtained: the estimator's notes, the weights' note, the
        outliers left out."""
        notes = (self.weights_note, self.blocks_note, self.outliers_note)
        # Each once: the estimator's notes may hold the weights' note already.
        return "; ".join(dict.fromkeys((*self.result.notes, *(n for n in notes if n))))

    #: "topic: reason" → samples not used (sample_validation, observations, outliers).
    excluded: dict[str, int] = dataclasses.field(default_factory=dict)
    #: How the standard errors' blocks were made when not of ``error_block_s`` ("" else).
    blocks_note: str = ""
    #: The outlying measurements left out (method.outliers; "" without).
    outliers_note: str = ""

    def estimate(self) -> RegressionEstimate:
        """The pre-mission state machine's view of this outcome."""
        r = self.result
        w = self.weights
        fits = r.survey.fits if r.survey is not None else {}
        counts = {name: n for name, n, _ in r.survey.shortfalls} if r.survey else {}
        counts.update({name: f.n_samples for name, f in fits.items()})

        def segment(name: str) -> float | None:
            return fits[name].value if name in fits else None

        return RegressionEstimate(
            errors=r.errors,
            samples=r.n_samples,
            fusion_roll=r.fusion_roll,
            fusion_pitch=r.fusion_pitch,
            rms_azimuth_before=self.rms_azimuth_before,
            rms_elevation_before=self.rms_elevation_before,
            rms_azimuth_after=self.rms_azimuth_after,
            rms_elevation_after=self.rms_elevation_after,
            heading_estimator="rms" if r.heading_estimator == "rms" else "mean",
            err_roll_stddev=r.stddev.roll,
            err_pitch_stddev=r.stddev.pitch,
            err_heading_stddev=r.stddev.heading,
            fusion_roll_stddev=_finite_or_none(w.fusion_roll_stddev)
            if w and not w.roll_fallback
            else None,
            fusion_pitch_stddev=_finite_or_none(w.fusion_pitch_stddev)
            if w and not w.pitch_fallback
            else None,
            err_pitch_from_azimuth=segment("ErrP_A"),
            err_roll_from_azimuth=segment("ErrR_A"),
            err_pitch_from_elevation=segment("ErrP_E"),
            err_roll_from_elevation=segment("ErrR_E"),
            samples_pitch_from_azimuth=counts.get("ErrP_A", 0),
            samples_roll_from_azimuth=counts.get("ErrR_A", 0),
            samples_pitch_from_elevation=counts.get("ErrP_E", 0),
            samples_roll_from_elevation=counts.get("ErrR_E", 0),
            estimator=r.estimator,
            condition_number=_finite_or_none(r.condition_number),
            covariance=ParameterCovariance.of(r.parameters, r.covariance),
            time_offset=self.time_offset,
            time_offset_stddev=r.time_offset_stddev,
            excluded=dict(self.excluded),
            motion=r.motion,
            motion_selection=r.motion_selection.describe() if r.motion_selection else "",
        )


def _shallow_fields(estimate: RegressionEstimate) -> dict[str, Any]:
    """The estimate's fields by name (not converted recursively, unlike dataclasses.asdict),
    its errors under the record's three names."""
    out = {f.name: getattr(estimate, f.name) for f in dataclasses.fields(estimate)}
    errors = out.pop("errors")
    out.update(err_roll=errors.roll, err_pitch=errors.pitch, err_heading=errors.heading)
    return out


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


def motion_options(settings: Settings) -> SelectionOptions | None:
    """The motion-term selection the settings ask for (None: ``motion_terms: none``)."""
    if settings.motion_terms == "none":
        return None
    candidates = (
        CANDIDATES if settings.motion_terms == "auto" else motion_term_names(settings.motion_terms)
    )
    return SelectionOptions(
        candidates=candidates,
        min_gain=settings.motion_min_gain,
        max_terms=settings.motion_max_terms,
        max_effect_sigma=settings.max_estimate_sigma_arcsec * ARCSEC,
    )


def regress(
    observations: ObservationSet | Sequence[ObservationSet],
    settings: Settings,
    gps: GpsEpochs | None = None,
    *,
    heading_estimator: str | None = None,
    estimator: str | None = None,
) -> RegressionOutcome:
    """The attitude errors of some target observations, by the configured estimator.

    ``estimator`` (default the settings' ``estimator``, "auto") chooses between
    the paper's segmented dual regression (Eq. 7-9, weights from both antennas
    by Eq. 10-12), its one-sided form and the joint robust fit
    (:mod:`theodolite_comp.method.estimator_choice`). Without two antennas the
    weights fall back to 0.5 (METHOD.md §5) and the outcome says so.

    Raises:
        EstimationError: No usable observation; a segment cannot be fitted with
            ``estimator="segmented"`` (SegmentShortfallError names it and the
            sectors that would fill it); or a parameter is not determined
            (UndeterminedError names it and the headings that would determine it).
    """
    batches = [observations] if isinstance(observations, ObservationSet) else list(observations)
    obs = merge_observations(batches)
    excluded = merged_exclusions(batches)
    outliers = measurement_outliers(
        obs, np.concatenate([b.target_id for b in batches if b.observations is not None])
    )
    if outliers.count:
        obs = obs.select(~outliers.outlier)
        key = f"{batches[0].topic}: {OUTLIER_REASON}"
        excluded[key] = excluded.get(key, 0) + outliers.count
    found: list[tuple[FusionWeights | None, str]] = []

    def weights_for(segments: SegmentEstimates) -> tuple[FusionWeights | None, str]:
        found.append(fusion_weights(segments, settings, gps))
        return found[-1]

    def advice(parameters: Sequence[str]) -> str:
        station = median_station(batches)
        if station is None or not settings.targets:
            return sector_advice(None, parameters)
        return refusal_advice(
            settings, station, float(np.median(obs.R)), float(np.median(obs.P)), parameters
        )

    block_s, blocks_note = error_block_length(obs, settings)
    result = estimate_attitude_errors(
        obs,
        estimator=estimator or settings.estimator,
        segments=SegmentOptions(
            eps_roll=settings.epsilon_roll,
            eps_pitch=settings.epsilon_pitch,
            heading_estimator=heading_estimator or settings.heading_estimator,
            min_samples=settings.min_segment_samples,
        ),
        determination=DeterminationRule(settings.max_estimate_sigma_arcsec * ARCSEC, advice),
        blocks=time_blocks(obs, block_s),
        weights=weights_for,
        time_offset=TimeOffsetOptions(
            estimate=settings.estimate_time_offset,
            max_sigma=settings.max_time_offset_sigma_s,
            bound=settings.max_time_offset_s,
        ),
        motion=motion_options(settings),
    )
    weights, note = found[-1] if found and result.segmented is not None else (None, "")
    after = residual_rms_after(obs, result.errors, result.motion, result.time_offset)
    return RegressionOutcome(
        result,
        weights,
        note,
        rms(obs.err_a),
        rms(obs.err_e),
        *after,
        known_time_offset=settings.time_offset_s,
        excluded=excluded,
        blocks_note=blocks_note,
        outliers_note=outliers.note(),
    )


#: Fewest blocks the standard errors are made over, beyond the fit's motion terms: the
#: blocked sandwich over G blocks has rank at most G - 1, so with fewer blocks than
#: parameters some standard errors come out as 0 (a window shorter than two blocks
#: stated "± 0.00″").
MIN_ERROR_BLOCKS = 8


def error_block_length(obs: Observations, settings: Settings) -> tuple[float, str]:
    """The blocks' length for the standard errors and, when it is not ``error_block_s``,
    why: enough blocks for every parameter a fit may have (three constants, τ, up to
    ``motion_max_terms`` terms), shortened to fit data shorter than that many blocks."""
    least = MIN_ERROR_BLOCKS + settings.motion_max_terms
    span = float(np.ptp(obs.t)) if obs.t is not None and obs.t.size else 0.0
    if span <= 0.0 or span >= least * settings.error_block_s:
        return settings.error_block_s, ""
    # (the last block ends at the last sample: ``least`` whole blocks over the span)
    block = span / (least - 0.5)
    return block, (
        f"standard errors over {least} blocks of {block:.3g} s: the {span:.0f} s of data "
        f"hold fewer than {least} blocks of error_block_s ({settings.error_block_s:g} s), "
        "so residuals correlated over longer times are not accounted for"
    )


def fusion_weights(
    segments: SegmentEstimates, settings: Settings, gps: GpsEpochs | None
) -> tuple[FusionWeights | None, str]:
    """∂P, ∂R from both antennas (Eq. 10-12) for some segment estimates, and how they were got."""
    if gps is None or len(gps) < 3:
        return (
            None,
            "fusion weights 0.5 (fallback): fewer than two GPS antennas with simultaneous fixes",
        )
    try:
        weights = estimate_fusion_weights(
            gps.antenna1,
            gps.antenna2,
            gps.attitude,
            segments,
            lever_arm_1=settings.lever_arm_gps1,
            lever_arm_2=settings.lever_arm_gps2,
        )
    except (EstimationError, InputError) as err:
        return None, f"fusion weights 0.5 (fallback): {err}"
    return weights, (
        f"fusion weights fell back to 0.5: {weights.reason}"
        if weights.fallback
        else f"fusion weights from {weights.n_epochs} two-antenna epochs"
    )


def median_station(batches: Sequence[ObservationSet]) -> Geodetic | None:
    """The median position of T over the observations (for planning advice)."""
    parts = [b.station for b in batches if b.station is not None]
    if not parts:
        return None
    lat = np.concatenate([np.atleast_1d(p.lat) for p in parts])
    lon = np.concatenate([np.atleast_1d(p.lon) for p in parts])
    h = np.concatenate([np.atleast_1d(p.h) for p in parts])
    return Geodetic(float(np.median(lat)), float(np.median(lon)), float(np.median(h)))


def merge_observations(observations: ObservationSet | Sequence[ObservationSet]) -> Observations:
    """One Observations of one or several batches.

    Raises:
        EstimationError: No usable observation in any batch (with the reasons).
    """
    batches = [observations] if isinstance(observations, ObservationSet) else list(observations)
    usable = [b.observations for b in batches if b.observations is not None]
    if not usable:
        reasons: dict[str, int] = {}
        for b in batches:
            for k, v in b.excluded.items():
                reasons[k] = reasons.get(k, 0) + v
        detail = "; ".join(f"{v} × {k}" for k, v in reasons.items()) or "no measurements"
        msg = f"no usable target observation ({detail})"
        raise EstimationError(msg)
    return usable[0] if len(usable) == 1 else Observations.concatenate(usable)


def sea_state_of(attitude: AttitudeSeries) -> SeaState:
    """Ks and the swing (Eq. 13) of an attitude record."""
    return sea_state_of_samples(record_seconds(attitude.stamp_ns), attitude.roll, attitude.pitch)


def record_seconds(stamp_ns: NDArray[np.int64]) -> FloatArray:
    """An attitude record's stamps as float seconds from its first (what Ks takes)."""
    return seconds(stamp_ns, int(stamp_ns[0])) if stamp_ns.size else np.empty(0)


def sea_state_of_samples(t: FloatArray, roll: FloatArray, pitch: FloatArray) -> SeaState:
    """:func:`sea_state_of` of an attitude record's times (:func:`record_seconds`), roll and
    pitch alone (what a caller that lets the rest of the record go, its stamps included,
    keeps)."""
    return estimate_sea_state(t, roll, pitch)


def with_sea_state_spikes(
    record: CalibrationRecord, sea: SeaState, topic: str
) -> CalibrationRecord:
    """The record with the attitude spikes its Ks left out counted (``topic``) and said."""
    note = sea.note()
    if not note:
        return record
    return dataclasses.replace(
        record,
        excluded={**record.excluded, **sea.exclusions(topic)},
        message="; ".join(m for m in (record.message, note) if m),
    )


def new_calibration_id(prefix: str = "cal") -> str:
    """A unique, sortable id: prefix, UTC time, random suffix."""
    return f"{prefix}-{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}-{uuid.uuid4().hex[:8]}"


def conditions_of(
    sea_state: SeaState,
    *,
    source: Source,
    power_on_s: float | None = None,
    ship_id: str = "",
    device_id: str = "",
    sea_state_code: int | None = None,
) -> Conditions:
    """The stored conditions of a data segment."""
    return Conditions(
        ks=sea_state.ks if math.isfinite(sea_state.ks) else None,
        swing_roll_deg=sea_state.swing_roll_deg,
        swing_pitch_deg=sea_state.swing_pitch_deg,
        swing_period_s=sea_state.period_s if math.isfinite(sea_state.period_s) else None,
        power_on_s=power_on_s,
        source=source,
        ship_id=ship_id,
        device_id=device_id,
        sea_state=sea_state_code,
    )


def failed_record(
    reason: str,
    conditions: Conditions,
    *,
    samples: int = 0,
    calibration_id: str | None = None,
    excluded: dict[str, int] | None = None,
) -> CalibrationRecord:
    """A "failed" record: the regression could not be made (every attempt is kept)."""
    nan = math.nan
    return CalibrationRecord(
        calibration_id=calibration_id or new_calibration_id(),
        decision="failed",
        err_roll=nan,
        err_pitch=nan,
        err_heading=nan,
        fusion_roll=nan,
        fusion_pitch=nan,
        sea_state_ks=conditions.ks if conditions.ks is not None else nan,
        rms_azimuth_before=nan,
        rms_elevation_before=nan,
        rms_azimuth_after=nan,
        rms_elevation_after=nan,
        samples=samples,
        message=reason,
        stamp_ns=time.time_ns(),
        conditions=conditions,
        excluded=dict(excluded or {}),
    )


def record_from_outcome(
    outcome: RegressionOutcome,
    *,
    decision: Decision,
    conditions: Conditions,
    calibration_id: str | None = None,
    message: str = "",
) -> CalibrationRecord:
    """The database/CONTRACT record of an outcome."""
    # Every field of the estimate is a field of the record, under the same name (the errors
    # under the three names of theirs).
    return CalibrationRecord(
        calibration_id=calibration_id or new_calibration_id(),
        decision=decision,
        sea_state_ks=conditions.ks if conditions.ks is not None else math.nan,
        message=message or outcome.message,
        stamp_ns=time.time_ns(),
        conditions=conditions,
        **_shallow_fields(outcome.estimate()),
    )
