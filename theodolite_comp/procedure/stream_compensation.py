"""Compensate a stream of theodolite measurements: the one path of the node and the bag tool.

Each measurement gets the attitude interpolated to its own stamp (plus the
calibration's clock offset: the attitude stamped ``t + time_offset``), then
:func:`theodolite_comp.method.compensation.compensate` (Eq. 6, 16). A measurement
that cannot be computed is INVALID with its reason counted; every input leads
to exactly one output. The reasons, the first that applies:

* its azimuth or elevation fails the sample rule
  (:mod:`theodolite_comp.procedure.sample_validation`: not finite, out of range);
* its frame is not the deck frame;
* it is interpolated from an excluded attitude sample (one the rule refused,
  or a stamp with conflicting values), named with that sample's topic and reason;
* there is no attitude at its epoch (a gap, stale, or outside the record).

With ``max_extrapolation_s`` > 0, a measurement whose epoch (its stamp plus the
clock offset) is newer than the latest attitude sample by at most that much
gets the attitude extrapolated to that epoch
(:mod:`theodolite_comp.procedure.attitude_extrapolation`) instead of being
INVALID. The rules above still apply to it; an extrapolated epoch past an
excluded attitude sample newer than the latest usable one gets that sample's
reason, as the epoch interpolated from it would. The batch carries, per
measurement, the horizon and the standard deviation the extrapolation adds to
the azimuth and elevation (:class:`ExtrapolationError`); the outputs' standard
deviations include it, root-sum-square with those of the calibration and the
measurement noise.

The attitude's rates and accelerations (motion terms in them, the outputs'
σ) come from the fit ``CompensationOptions.rate_filter`` names:
"centred" (``attitude_derivatives``, symmetric: a live answer waits for
:func:`derivative_lead_s` of attitude after the epoch) or "causal"
(``causal_attitude_derivatives``, one-sided, up to the epoch's bracket: no
wait). The node computes causal ones; ``compensate --rate-filter causal``
gives its answers offline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.method.attitude import (
    DEFAULT_DERIVATIVE_WINDOW_S,
    Attitude,
    AttitudeDerivatives,
    attitude_derivatives,
    causal_attitude_derivatives,
)
from theodolite_comp.method.compensation import (
    COMPENSATED,
    INVALID,
    UNCOMPENSATED,
    Calibration,
    CompensationResult,
    MeasurementNoise,
    MotionPart,
    RandomError,
    ResidualScatter,
    compensate,
)
from theodolite_comp.method.mission_motion import motion_delta
from theodolite_comp.method.motion_terms import MotionAt, regressor_values
from theodolite_comp.method.partials import (
    _partials,
    _station_angles_and_partials,
    angle_error_stddev,
)
from theodolite_comp.method.validation import FloatArray
from theodolite_comp.procedure.attitude_extrapolation import extrapolate_attitude
from theodolite_comp.procedure.compensation_options import (
    CompensationOptions,
    InMissionEstimation,
    StationPositions,
)
from theodolite_comp.procedure.in_mission import (
    SMOOTHED,
    InMissionStream,
    MissionSamples,
)
from theodolite_comp.procedure.observations import (
    attitude_at,
    excluded_attitude_reason,
    seconds,
)
from theodolite_comp.procedure.sample_validation import Codes, Tally, Verdicts
from theodolite_comp.procedure.series import AttitudeSeries, TheodoliteSeries

NO_ATTITUDE = "no attitude at the epoch (gap, stale, or outside the record)"

#: Attitude after the rates' local fit's half window that a live answer waits for, s.
LEAD_MARGIN_S = 0.05
WRONG_FRAME = "frame_id is not the deck frame"

#: The rates' local fits by ``rate_filter`` (``CompensationOptions``).
RATE_FILTER_FITS = {"centred": attitude_derivatives, "causal": causal_attitude_derivatives}


@dataclass(frozen=True)
class ExtrapolationError:
    """What extrapolating the attitude adds to each output, per measurement.

    0 where the attitude was interpolated, NaN where the output is INVALID.

    Attributes:
        horizon_s: Measurement epoch (stamp + clock offset) minus the latest attitude
            sample, s.
        azimuth_stddev, elevation_stddev: σA, σE of the extrapolated attitude's
            σ(d) (attitude_extrapolation (X2)) through Eq. 6, rad.
        attitude_stddev: That σ(d) itself per axis, rad, for adding to other
            attitude uncertainties before Eq. 6 (``partials.angle_error_stddev``).
    """

    horizon_s: NDArray[np.float64]
    azimuth_stddev: NDArray[np.float64]
    elevation_stddev: NDArray[np.float64]
    attitude_stddev: Attitude

    @property
    def extrapolated(self) -> NDArray[np.bool_]:
        """Where the attitude was extrapolated."""
        return np.asarray(self.horizon_s > 0.0)


@dataclass(frozen=True)
class CompensatedBatch:
    """One output per input measurement.

    Attributes:
        result: The compensated angles and statuses.
        invalid_reason: Per measurement, 0 or 1 + the index of its reason in `reasons`.
        reasons: The reasons of the INVALID measurements.
    """

    result: CompensationResult
    invalid_reason: Codes
    reasons: tuple[str, ...] = ()
    extrapolation: ExtrapolationError | None = None  # None: no attitude was extrapolated

    @property
    def counts(self) -> dict[str, int]:
        """Reason → INVALID measurements."""
        tally = np.bincount(self.invalid_reason, minlength=len(self.reasons) + 1)
        return {r: int(tally[k]) for k, r in enumerate(self.reasons, 1) if tally[k]}

    @property
    def status_counts(self) -> dict[str, int]:
        s = self.result.status
        return {
            "compensated": int(np.count_nonzero(s == COMPENSATED)),
            "uncompensated": int(np.count_nonzero(s == UNCOMPENSATED)),
            "invalid": int(np.count_nonzero(s == INVALID)),
        }


def compensate_measurements(
    measurements: TheodoliteSeries,
    attitude: AttitudeSeries,
    calibration: Calibration | None,
    options: CompensationOptions | None = None,
    in_mission: InMissionEstimation | None = None,
) -> CompensatedBatch:
    """Compensated station angles of every measurement (see the module docstring).

    Args:
        measurements: Theodolite measurements (deck frame), any order.
        attitude: Measured attitude, sorted by stamp.
        calibration: The calibration in force; None = UNCOMPENSATED pass-through.
        options: How (method, attitude gap, deck frame, noise, extrapolation);
            None: the defaults of `CompensationOptions`.
        in_mission: The mission's own estimate of the motion part (fed these
            measurements, then applied); None, or no calibration: the calibration's
            terms as they are.
    """
    options = options or CompensationOptions()
    if calibration is None:
        in_mission = None
    epochs = measurement_epochs(measurements, calibration)
    origin = attitude.origin_ns
    att, ok, horizon, sigma = _attitude_at_epochs(
        attitude, epochs, origin, options.max_attitude_gap, options.max_extrapolation_s
    )
    found = _first_reasons(measurements, attitude, epochs, ok, options)
    bad = ~found.usable
    a = np.where(bad, np.nan, measurements.azimuth.astype(np.float64))
    e = np.where(bad, np.nan, measurements.elevation.astype(np.float64))
    derivatives = _attitude_rates(
        calibration, in_mission, attitude, epochs, origin, options.rate_filter
    )
    scatter = calibration_scatter(calibration)
    part = None
    if in_mission is not None:
        assert calibration is not None and derivatives is not None
        inputs = MeasurementInputs(
            epochs, measurements.target_id, a, e, att, derivatives, ~bad, options.noise
        )
        part, scatter = _in_mission_part(in_mission, inputs, calibration, scatter)
    result = compensate(
        a,
        e,
        att.roll,
        att.pitch,
        att.heading,
        calibration=calibration if in_mission is None else in_mission.stream.constants,
        method=options.method,
        random=RandomError.of(options.noise, scatter),
        derivatives=derivatives,
        motion=part,
    )
    if sigma is None:
        return CompensatedBatch(result, found.code, found.reasons)
    extrapolation = _extrapolation_error(a, e, att, horizon, sigma, bad)
    # Independent errors: the extrapolation's adds to the others' in quadrature.
    result = replace(
        result,
        azimuth_stddev=np.hypot(result.azimuth_stddev, extrapolation.azimuth_stddev),
        elevation_stddev=np.hypot(result.elevation_stddev, extrapolation.elevation_stddev),
    )
    return CompensatedBatch(result, found.code, found.reasons, extrapolation)


def measurement_epochs(
    measurements: TheodoliteSeries, calibration: Calibration | None
) -> NDArray[np.int64]:
    """The epoch of the attitude valid at each measurement, ns: the one stamped
    time_offset later (METHOD.md §9)."""
    tau = float(getattr(calibration, "time_offset", 0.0)) if calibration is not None else 0.0
    epochs: NDArray[np.int64] = measurements.stamp_ns + round(tau * 1e9)
    return epochs


def in_mission_samples(
    measurements: TheodoliteSeries,
    attitude: AttitudeSeries,
    calibration: Calibration,
    options: CompensationOptions,
    in_mission: InMissionEstimation,
) -> MissionSamples:
    """(M2)'s terms of the usable measurements among these, in their order: what
    `compensate_measurements` feeds the stream (the first pass over a record read in
    chunks; see :mod:`theodolite_comp.procedure.chunked_compensation`)."""
    epochs = measurement_epochs(measurements, calibration)
    origin = attitude.origin_ns
    att, ok = attitude_at(attitude, epochs, origin, options.max_attitude_gap)
    usable = _first_reasons(measurements, attitude, epochs, ok, options).usable
    rows = np.flatnonzero(usable)
    derivatives = _attitude_rates(
        calibration, in_mission, attitude, epochs[rows], origin, options.rate_filter
    )
    assert derivatives is not None
    m = MeasurementInputs(
        epochs[rows],
        measurements.target_id[rows],
        measurements.azimuth[rows].astype(np.float64),
        measurements.elevation[rows].astype(np.float64),
        Attitude(att.roll[rows], att.pitch[rows], att.heading[rows]),
        derivatives,
        np.ones(rows.size, dtype=bool),
        options.noise,
    )
    terms = chunk_terms(in_mission.stream, m)
    return mission_samples(in_mission.stream, m, terms, calibration, in_mission.station)


def _first_reasons(
    measurements: TheodoliteSeries,
    attitude: AttitudeSeries,
    epochs: NDArray[np.int64],
    has_attitude: NDArray[np.bool_],
    options: CompensationOptions,
) -> Verdicts:
    """Why each measurement cannot be compensated, the first reason of the module docstring's
    list that applies (usable: none)."""
    tally = Tally(measurements.azimuth.size)
    tally.add_verdicts(measurements.verdicts())
    if options.deck_frame_id:
        tally.add(WRONG_FRAME, measurements.frame_id != options.deck_frame_id)
    tally.add_verdicts(
        _excluded_near(attitude, epochs, options.max_extrapolation_s),
        lambda reason: excluded_attitude_reason(attitude, reason),
    )
    tally.add(NO_ATTITUDE, ~has_attitude)
    return tally.verdicts()


def _attitude_rates(
    calibration: Calibration | None,
    in_mission: InMissionEstimation | None,
    attitude: AttitudeSeries,
    epochs: NDArray[np.int64],
    origin: int,
    rate_filter: str,
) -> AttitudeDerivatives | None:
    """The attitude's rates and accelerations at the epochs (by the ``rate_filter`` fit),
    when the outputs' σ (a covariance) or motion terms in them need them; else None."""
    if calibration is None or not takes_rates(
        calibration, in_mission.stream if in_mission is not None else None
    ):
        return None
    needs = needs_rates(calibration, in_mission.stream if in_mission is not None else None)
    if len(attitude) >= 3:
        record = attitude.record
        if record is None or rate_filter != "centred":
            return RATE_FILTER_FITS[rate_filter](
                seconds(epochs, origin),
                seconds(attitude.stamp_ns, origin),
                attitude.roll,
                attitude.pitch,
                attitude.heading,
            )
        # A streamed window: the centred fit on the whole record's grid and unwrap (the
        # causal one is not streamed: compensate takes the whole path for it).
        return attitude_derivatives(
            seconds(epochs, origin),
            seconds(attitude.stamp_ns, origin),
            attitude.roll,
            attitude.pitch,
            attitude.heading,
            grid=record.grid,
            heading_unwrapped=record.heading_unwrapped,
        )
    if not needs:
        return None
    # Too little attitude for a rate: such measurements have no attitude either.
    zero = np.zeros(epochs.size)
    return AttitudeDerivatives((zero, zero, zero), (zero, zero, zero))


def needs_rates(calibration: Calibration | None, in_mission: InMissionStream | None) -> bool:
    """Whether motion terms in rates or accelerations (M1), the calibration's or those a
    mission estimates, enter the outputs."""
    if calibration is None:
        return False
    motion = getattr(calibration, "motion", None)
    return (motion is not None and motion.needs_derivatives) or (
        in_mission is not None and in_mission.needs_derivatives
    )


def takes_rates(calibration: Calibration | None, in_mission: InMissionStream | None) -> bool:
    """Whether compensating with `calibration` takes the attitude's rates: for the outputs'
    σ (a covariance) or for motion terms (:func:`needs_rates`)."""
    if calibration is None:
        return False
    return calibration.covariance is not None or needs_rates(calibration, in_mission)


def derivative_lead_s(
    calibration: Calibration | None,
    in_mission: InMissionStream | None = None,
    rate_filter: str = "centred",
) -> float:
    """How much attitude after a measurement its compensation needs, s (beyond the bracket).

    Motion terms in rates or accelerations (:func:`needs_rates`) by the centred
    fit (``attitude_derivatives``) need half its window after the epoch, and one
    more attitude period for the grid point after the epoch that the rate is
    interpolated from (:data:`LEAD_MARGIN_S`: attitude at 20 Hz or more), for the
    value a whole recording gives. The causal fit (``causal_attitude_derivatives``)
    ends at the bracket's later sample: 0, as without such terms.
    """
    if rate_filter == "causal" or not needs_rates(calibration, in_mission):
        return 0.0
    return 0.5 * DEFAULT_DERIVATIVE_WINDOW_S + LEAD_MARGIN_S


def derivative_span_s(
    calibration: Calibration | None, in_mission: InMissionStream | None = None
) -> float:
    """How much attitude a live buffer must hold before motion terms in rates are computed
    on it, s: the fits' whole window and a margin each side (at a record's start both fits
    take the first window's), 0 without such terms."""
    if not needs_rates(calibration, in_mission):
        return 0.0
    return DEFAULT_DERIVATIVE_WINDOW_S + 2 * LEAD_MARGIN_S


def calibration_scatter(calibration: Calibration | None) -> ResidualScatter | None:
    """The residual RMS after the fit a calibration observed (A, E), as the outputs' least
    random σ; None when it has none."""
    if calibration is None:
        return None
    rms = (
        getattr(calibration, "rms_azimuth_after", math.nan),
        getattr(calibration, "rms_elevation_after", math.nan),
    )
    if not all(isinstance(v, float | int) and math.isfinite(v) and v > 0.0 for v in rms):
        return None
    return ResidualScatter(float(rms[0]), float(rms[1]))


@dataclass(frozen=True)
class MeasurementInputs:
    """What the in-mission estimate takes of a batch of measurements (all rows).

    Attributes:
        epochs: Stamps plus the clock offset, ns.
        target_id: The tracked object of each.
        azimuth, elevation: Deck angles, rad (NaN where not usable).
        attitude: Measured attitude at the epochs.
        derivatives: Its rates and accelerations.
        usable: Rows with an attitude and valid angles.
        noise: The configured random errors.
    """

    epochs: NDArray[np.int64]
    target_id: NDArray[np.str_]
    azimuth: FloatArray
    elevation: FloatArray
    attitude: Attitude
    derivatives: AttitudeDerivatives
    usable: NDArray[np.bool_]
    noise: MeasurementNoise | None

    def take(self, rows: NDArray[np.intp]) -> MeasurementInputs:
        """These rows."""
        d = self.derivatives
        return MeasurementInputs(
            self.epochs[rows],
            self.target_id[rows],
            self.azimuth[rows],
            self.elevation[rows],
            Attitude(
                self.attitude.roll[rows], self.attitude.pitch[rows], self.attitude.heading[rows]
            ),
            AttitudeDerivatives(
                (d.rate[0][rows], d.rate[1][rows], d.rate[2][rows]),
                (d.acceleration[0][rows], d.acceleration[1][rows], d.acceleration[2][rows]),
            ),
            self.usable[rows],
            self.noise,
        )


#: Measurements the in-mission estimate takes at a time (bounds its arrays on a long record).
IN_MISSION_CHUNK = 65536


def _in_mission_part(
    in_mission: InMissionEstimation,
    m: MeasurementInputs,
    calibration: Calibration,
    fallback: ResidualScatter | None,
) -> tuple[MotionPart, ResidualScatter | None]:
    """Feed the batch to the stream (M2) in time order (unless it was fed them before), then
    δ's motion part of the estimates in force; both a chunk of measurements at a time (a
    node's batch is one chunk)."""
    stream, station, mode = in_mission.stream, in_mission.station, in_mission.mode
    n = m.epochs.size
    order = np.flatnonzero(m.usable)
    if np.any(np.diff(m.epochs[order]) < 0):
        order = order[np.argsort(m.epochs[order], kind="stable")]
    chunks = [order[i : i + IN_MISSION_CHUNK] for i in range(0, order.size, IN_MISSION_CHUNK)]
    kept: ChunkTerms | None = None
    if not in_mission.fed:
        for rows in chunks:
            terms = chunk_terms(stream, m.take(rows))
            stream.feed(mission_samples(stream, m.take(rows), terms, calibration, station))
            kept = terms if len(chunks) == 1 else None
        if mode == SMOOTHED:
            stream.finish()
    which, estimates = stream.estimates_for(m.epochs, mode)
    delta, var_a, var_e = np.zeros((n, 3)), np.zeros(n), np.zeros(n)
    sa, se = np.full(n, math.nan), np.full(n, math.nan)
    for rows in chunks:
        terms = kept if kept is not None else chunk_terms(stream, m.take(rows))
        for j in np.unique(which[rows]):
            here = which[rows] == j
            at = rows[here]
            delta[at], var_a[at], var_e[at] = motion_delta(
                estimates[j],
                terms.x[here],
                stream.prior.axes,
                terms.azimuth_partials[here],
                terms.elevation_partials[here],
            )
            if estimates[j].scatter is not None:
                sa[at], se[at] = estimates[j].scatter
    if fallback is not None:
        sa = np.where(np.isnan(sa), float(np.asarray(fallback.azimuth)), sa)
        se = np.where(np.isnan(se), float(np.asarray(fallback.elevation)), se)
    return MotionPart(delta, var_a, var_e), ResidualScatter(sa, se)


@dataclass(frozen=True)
class ChunkTerms:
    """What the estimate and its application share of some measurements (n rows).

    Attributes:
        x: (n, K): the terms' regressors.
        station_angles: CA, CE with the measured attitude, rad.
        azimuth_partials: (n, 3): (dAR, dAP, 1), the row of Eq. 6 that carries δ into CA.
        elevation_partials: (n, 3): (dER, dEP, 0).
    """

    x: FloatArray
    station_angles: tuple[FloatArray, FloatArray]
    azimuth_partials: FloatArray
    elevation_partials: FloatArray


def chunk_terms(stream: InMissionStream, m: MeasurementInputs) -> ChunkTerms:
    """The stream's terms' regressors at the measurements and Eq. 6's rows there."""
    att = m.attitude
    (ca, ce), p = _station_angles_and_partials(
        m.azimuth, m.elevation, att.roll, att.pitch, att.heading
    )
    samples = MotionAt(att.roll, att.pitch, m.derivatives.rate, m.derivatives.acceleration)
    x = regressor_values(samples, stream.prior.parsed, stream.prior.reference)
    ka = np.stack((p.dar, p.dap, np.ones_like(p.dar)), axis=-1)
    ke = np.stack((p.der, p.dep, np.zeros_like(p.der)), axis=-1)
    return ChunkTerms(x, (ca, ce), ka, ke)


def mission_samples(
    stream: InMissionStream,
    m: MeasurementInputs,
    terms: ChunkTerms,
    calibration: Calibration,
    station: StationPositions | None,
) -> MissionSamples:
    """(M2)'s terms of the measurements (all usable)."""
    att = m.attitude
    ca, ce = terms.station_angles
    ka, ke = terms.azimuth_partials, terms.elevation_partials
    constants = np.array((calibration.err_roll, calibration.err_pitch, calibration.err_heading))
    axes = list(stream.prior.axes)
    z = np.stack((ka[:, axes] * terms.x, ke[:, axes] * terms.x), axis=1)
    position = np.full((m.epochs.size, 3), np.nan)
    if station is not None:
        ecef, ok = station.at(m.epochs)
        position[ok] = stream.enu(ecef[ok])
    return MissionSamples(
        m.epochs,
        np.asarray(m.target_id).astype(np.str_),
        np.stack((ca - ka @ constants, ce - ke @ constants), axis=-1),
        z,
        terms.x,
        np.stack((att.roll, att.pitch, att.heading), axis=-1),
        position,
    )


def _excluded_near(
    attitude: AttitudeSeries, epochs: NDArray[np.int64], max_extrapolation_s: float
) -> Verdicts:
    """`AttitudeSeries.excluded_near`, with an epoch to be extrapolated past excluded samples
    newer than the latest usable one given the newest one's reason (the sample its
    interpolation would use once the attitude after it came)."""
    if max_extrapolation_s > 0.0 and len(attitude) and len(attitude.excluded):
        last = int(attitude.stamp_ns[-1])
        end = max(last, int(attitude.excluded.stamp_ns.max()))
        ahead = (epochs > end) & (epochs - last <= round(max_extrapolation_s * 1e9))
        epochs = np.where(ahead, end, epochs)
    return attitude.excluded_near(epochs)


def _attitude_at_epochs(
    attitude: AttitudeSeries,
    epochs: NDArray[np.int64],
    origin: int,
    max_attitude_gap: float,
    max_extrapolation_s: float,
) -> tuple[Attitude, NDArray[np.bool_], NDArray[np.float64], Attitude | None]:
    """Attitude at each epoch: interpolated, or extrapolated past the latest sample.

    Returns:
        The attitude, where it exists, the horizon (s, 0 when interpolated) and,
        if any was extrapolated, the σ of each axis (0 when interpolated).
    """
    n = epochs.size
    beyond = np.zeros(n, dtype=bool)
    if max_extrapolation_s > 0.0 and len(attitude):
        beyond = epochs > attitude.stamp_ns[-1]
    horizon = np.zeros(n)
    if bool(beyond.all()) and n:  # the live case: skip the interpolation
        nan = np.full(n, np.nan)
        att, ok = Attitude(nan, nan.copy(), nan.copy()), np.zeros(n, dtype=bool)
    else:
        att, ok = attitude_at(attitude, epochs, origin, max_attitude_gap)
    if not bool(beyond.any()):
        return att, ok, horizon, None
    ext = extrapolate_attitude(
        attitude, epochs[beyond], max_horizon_s=max_extrapolation_s, max_gap_s=max_attitude_gap
    )
    att.roll[beyond], att.pitch[beyond], att.heading[beyond] = ext.roll, ext.pitch, ext.heading
    ok[beyond] = ext.valid
    horizon[beyond] = ext.horizon_s
    sigma = Attitude(np.zeros(n), np.zeros(n), np.zeros(n))
    sigma.roll[beyond], sigma.pitch[beyond] = ext.err_roll_stddev, ext.err_pitch_stddev
    sigma.heading[beyond] = ext.err_heading_stddev
    return att, ok, horizon, sigma


def _extrapolation_error(
    a: NDArray[np.float64],
    e: NDArray[np.float64],
    att: Attitude,
    horizon: NDArray[np.float64],
    sigma: Attitude,
    bad: NDArray[np.bool_],
) -> ExtrapolationError:
    """σA, σE that the extrapolated attitude adds (Eq. 6 in variance form), NaN where INVALID."""
    good = ~bad
    sa, se = np.full(a.size, np.nan), np.full(a.size, np.nan)
    partials = _partials(a[good], e[good], att.roll[good], att.pitch[good])  # checked already
    sa[good], se[good] = angle_error_stddev(
        partials, sigma.roll[good], sigma.pitch[good], sigma.heading[good]
    )
    per_axis = Attitude(
        *(np.where(good, x, np.nan) for x in (sigma.roll, sigma.pitch, sigma.heading))
    )
    return ExtrapolationError(np.where(good, horizon, np.nan), sa, se, per_axis)
