"""The mission's own estimate of the motion part, over a stream of measurements (METHOD.md §10).

The one stateful piece of the compensation path
(:mod:`theodolite_comp.procedure.stream_compensation`, the same for the node and for
`compensate`). It takes each measurement's terms of (M2)
(:class:`MissionSamples`), cuts trend windows on an absolute grid of stamps (window
k holds the stamps in ``[k·W, (k+1)·W)`` ns since the epoch, so that the node and the
bag tool cut the same windows), within a window one piece per tracked object (its
target id) and per stretch without a gap, and keeps the estimate in force
(:mod:`theodolite_comp.method.mission_motion`):

* **causal** (the node; ``compensate --in-mission causal``): a measurement of window
  k gets the estimate of the windows before k, weighted by the forgetting time: what
  the node knew when it answered. A window closes when the first measurement past it
  comes, so a measurement's own window never enters its estimate;
* **smoothed** (``compensate``'s default): every window, weighted by
  ``e^{-|k - w|·W/T}``: the mission seen whole, the same estimator fed the same
  samples.

A measurement whose window has already closed (it came late) is compensated but not
used; so is one without a station position (the station's heave could not be told
from an attitude error). The scatter an estimate leaves unexplained is measured on
the windows it was applied to (causal: before the window entered; smoothed: its own
estimate), forgetting-weighted like the evidence.
"""

from __future__ import annotations

import bisect
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import partial

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.config import Settings, motion_term_names
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.compensation import Calibration, MeasurementNoise, without_motion
from theodolite_comp.method.geodesy import LocalFrame, ecef_to_geodetic
from theodolite_comp.method.mission_motion import (
    PRIOR_NOT_TRACKED,
    STATUS_MEANING,
    InMissionEstimate,
    InMissionOptions,
    MissionEvidence,
    TermPrior,
    WindowSamples,
    estimate_terms,
    forgetting_weight,
    in_mission_terms,
    prior_estimate,
    term_prior,
    window_evidence,
)
from theodolite_comp.method.motion_terms import REGRESSORS
from theodolite_comp.method.validation import FloatArray
from theodolite_comp.procedure.window_sums import TwoSidedSums, WindowRows

#: Modes of the estimate in force.
CAUSAL = "causal"
SMOOTHED = "smoothed"
MODES: tuple[str, ...] = (CAUSAL, SMOOTHED)

LATE = "late: its trend window had closed"
NO_STATION = "no station position at its epoch"

#: Step of the motion log kept for a mission record's conditions, s.
LOG_STEP_S: float = 0.5
#: Longest motion log kept, s.
LOG_SPAN_S: float = 7200.0


@dataclass(frozen=True)
class MissionSamples:
    """What each measurement gives the estimator (M2), arrays of n rows.

    Attributes:
        stamp_ns: Measurement epochs (stamp + clock offset), ns.
        track: The tracked object of each (its target id).
        y: (n, 2): azimuth and elevation compensated with the constants, rad.
        z: (n, 2, K): the terms' columns.
        x: (n, K): the terms' regressors.
        attitude: (n, 3): measured roll, pitch, heading, rad (for the conditions).
        position: (n, 3): the station's ENU position about the stream's origin, m (NaN:
            none at the epoch).
    """

    stamp_ns: NDArray[np.int64]
    track: NDArray[np.str_]
    y: FloatArray
    z: FloatArray
    x: FloatArray
    attitude: FloatArray
    position: FloatArray

    def __len__(self) -> int:
        return int(self.stamp_ns.size)

    def take(self, rows: NDArray[np.intp] | NDArray[np.bool_]) -> MissionSamples:
        """These rows."""
        return MissionSamples(
            self.stamp_ns[rows],
            self.track[rows],
            self.y[rows],
            self.z[rows],
            self.x[rows],
            self.attitude[rows],
            self.position[rows],
        )

    @classmethod
    def concatenate(cls, parts: list[MissionSamples]) -> MissionSamples:
        """The rows of all parts, in order."""
        return cls(
            *(
                np.concatenate([getattr(p, name) for p in parts])
                for name in (
                    "stamp_ns",
                    "track",
                    "y",
                    "z",
                    "x",
                    "attitude",
                    "position",
                )
            )
        )


@dataclass
class MotionLog:
    """The measured attitude and the station's position every ``LOG_STEP_S``: a mission
    record's conditions (Ks, heading, speed)."""

    t_ns: list[NDArray[np.int64]] = field(default_factory=list)
    attitude: list[FloatArray] = field(default_factory=list)
    position: list[FloatArray] = field(default_factory=list)
    _last_bin: int | None = None

    def add(self, s: MissionSamples) -> None:
        """Keep the first sample of each new step (at most ``LOG_SPAN_S`` of them)."""
        if not len(s):
            return
        bins = s.stamp_ns // round(LOG_STEP_S * 1e9)
        if self._last_bin is not None and bins[-1] <= self._last_bin:
            return
        _, first = np.unique(bins, return_index=True)
        keep = first[bins[first] > (self._last_bin if self._last_bin is not None else -(2**62))]
        if not keep.size:
            return
        self._last_bin = int(bins[keep[-1]])
        self.t_ns.append(s.stamp_ns[keep])
        self.attitude.append(s.attitude[keep])
        self.position.append(s.position[keep])
        while sum(a.size for a in self.t_ns) > LOG_SPAN_S / LOG_STEP_S + 1 and len(self.t_ns) > 1:
            del self.t_ns[0], self.attitude[0], self.position[0]

    def arrays(self) -> tuple[NDArray[np.int64], FloatArray, FloatArray]:
        """(stamps, attitude (m, 3), position (m, 3)) kept."""
        if not self.t_ns:
            return np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3))
        return (
            np.concatenate(self.t_ns),
            np.concatenate(self.attitude),
            np.concatenate(self.position),
        )


@dataclass(frozen=True)
class InMissionReport:
    """What the estimator did: the estimate, the windows, the samples.

    Attributes:
        estimate: The estimate in force now (causal) or over the whole mission.
        windows_used: Windows that gave evidence.
        windows_cut: Pieces of windows not used, by reason.
        samples_used: Measurements that entered.
        samples_not_used: Measurements not used, by reason.
    """

    estimate: InMissionEstimate
    windows_used: int
    windows_cut: dict[str, int]
    samples_used: int
    samples_not_used: dict[str, int]

    def describe(self) -> list[str]:
        """Lines for a summary: the status, the counts, the terms."""
        e = self.estimate
        lines = [
            f"in-mission motion terms: {e.status} ({self.windows_used} trend windows, "
            f"{self.samples_used} measurements; freed: {', '.join(e.freed) or '-'})",
            f"  {STATUS_MEANING[e.status]}",
        ]
        if e.dispersion > 1.5:
            lines.append(
                f"  the windows disagree {e.dispersion:.1f}x beyond their noise (an object's own "
                "sway, or an error the terms do not describe): their weight is cut by that"
            )
        if e.scatter is not None:
            lines.append(
                f"  unexplained scatter {e.scatter[0] / ARCSEC:.2f}″ azimuth, "
                f"{e.scatter[1] / ARCSEC:.2f}″ elevation"
            )
        lines.extend(f"  {line}" for line in e.describe_terms())
        for reason, count in sorted(self.windows_cut.items()):
            lines.append(f"  windows not used: {count} × {reason}")
        for reason, count in sorted(self.samples_not_used.items()):
            lines.append(f"  measurements not used: {count} × {reason}")
        return lines


class InMissionStream:
    """The in-mission estimator over a stream (module docstring).

    Args:
        prior: The calibration's terms.
        options: The estimator's settings.
        keep_windows: Keep every window's evidence (needed for the smoothed mode;
            the node keeps none).
        keep_history: Keep the causal estimate of every window (needed for the
            causal estimates of a whole record; None: as ``keep_windows``). Either
            grows with the record's windows, so a long one keeps only what its mode
            asks for.
    """

    def __init__(
        self,
        prior: TermPrior,
        options: InMissionOptions,
        *,
        keep_windows: bool = False,
        keep_history: bool | None = None,
        constants: Calibration | None = None,
        noise: MeasurementNoise | None = None,
    ) -> None:
        self.prior = prior
        self.options = options
        self.keep_windows = keep_windows
        self.keep_history = keep_windows if keep_history is None else keep_history
        #: The calibration the estimate is applied over: its constants and clock offset.
        self.constants = constants
        #: One reading's random errors: what a window's noise is checked against (None: not).
        self.noise = noise
        self._window_ns = round(options.window_s * 1e9)
        k = len(prior.terms)
        self._open: int | None = None
        self._chunks: list[MissionSamples] = []
        self._forward = MissionEvidence.none(k)
        self._total = MissionEvidence.none(k)
        self._last: int | None = None
        start = prior_estimate(prior, PRIOR_NOT_TRACKED, self._forward)
        # (first window, the causal estimate from then on, or the evidence it is made of
        # when first asked for: the smoothed mode never asks).
        self._history: list[tuple[int, InMissionEstimate | MissionEvidence]] = [(-(2**62), start)]
        # Each window's evidence packed in a row (MissionEvidence.packed; 1.9 KB at 8 terms),
        # kept on disk past a block (window_sums).
        self._windows = WindowRows(MissionEvidence.none(k).packed().size)
        # The two-sided sums at the windows asked for and those with evidence; the
        # smoothed estimates of the windows last asked for.
        self._smoothed: TwoSidedSums | None = None
        self._estimates: dict[int, InMissionEstimate] = {}
        self._cut = Counter[str]()
        self._not_used = Counter[str]()
        self._used = 0
        self._span = (0, 0)
        self.log = MotionLog()
        self.frame: LocalFrame | None = None

    @property
    def needs_derivatives(self) -> bool:
        """Whether its terms need the attitude's rates or accelerations."""
        return any(REGRESSORS[t.regressor].needs_derivatives for t in self.prior.parsed)

    def enu(self, ecef: FloatArray) -> FloatArray:
        """The station's ENU position about the stream's origin (the first position it saw)."""
        xyz = np.asarray(ecef, dtype=np.float64).reshape(-1, 3)
        if not xyz.shape[0]:
            return np.zeros((0, 3))
        if self.frame is None:
            self.frame = LocalFrame.at(ecef_to_geodetic(xyz[0]))
        return self.frame.enu(xyz)

    # --- feeding -------------------------------------------------------------------
    def feed(self, samples: MissionSamples) -> None:
        """Take measurements (any order within the batch); close the windows they pass."""
        if not len(samples):
            return
        self._forget_smoothed()
        s = samples
        if np.any(np.diff(s.stamp_ns) < 0):
            s = s.take(np.argsort(s.stamp_ns, kind="stable"))
        usable = np.all(np.isfinite(s.position), axis=1)
        if not usable.all():
            self._not_used[NO_STATION] += int(np.count_nonzero(~usable))
            s = s.take(usable)
        index = s.stamp_ns // self._window_ns
        if self._open is not None and len(s) and index[0] < self._open:
            late = index < self._open
            self._not_used[LATE] += int(np.count_nonzero(late))
            s, index = s.take(~late), index[~late]
        if not len(s):
            return
        self.log.add(s)
        if index[0] == index[-1]:  # the usual batch: one window
            self._enter(int(index[0]), s)
            return
        cuts = np.flatnonzero(np.diff(index)) + 1
        for part in np.split(np.arange(len(s)), cuts):
            self._enter(int(index[part[0]]), s.take(part))

    def _enter(self, window: int, s: MissionSamples) -> None:
        """Samples of one window: the open one, or a later one (the open one closes)."""
        if self._open is not None and window > self._open:
            self._close()
        self._open = window
        self._chunks.append(s)

    def finish(self) -> None:
        """Close the open window (the end of a recording)."""
        if self._open is not None and self._chunks:
            self._close()
        self._forget_smoothed()

    def _close(self) -> None:
        assert self._open is not None
        parts = self._chunks
        index, s = self._open, parts[0] if len(parts) == 1 else MissionSamples.concatenate(parts)
        self._chunks = []
        evidence = self._window(index, s)
        if evidence is not None:
            self._take(index, evidence)

    def _window(self, index: int, s: MissionSamples) -> MissionEvidence | None:
        """The evidence of one window: a piece per tracked object and stretch without a gap."""
        total: MissionEvidence | None = None
        start = index * self._window_ns
        gap = round(self.options.max_gap_s * 1e9)
        for track in np.unique(s.track):
            rows = np.flatnonzero(s.track == track)
            breaks = np.flatnonzero(np.diff(s.stamp_ns[rows]) > gap) + 1
            for piece in np.split(rows, breaks):
                w = s if piece.size == len(s) else s.take(piece)  # usually the whole window
                y = w.y.copy()
                y[:, 0] = np.unwrap(y[:, 0])
                found = window_evidence(
                    WindowSamples(
                        (w.stamp_ns - start).astype(np.float64) * 1e-9, y, w.z, w.position, w.x
                    ),
                    self.options,
                    self.noise.level_deck_sigmas() if self.noise is not None else None,
                )
                if found.evidence is None:
                    self._cut[found.reason] += 1
                    continue
                self._used += len(w)
                first = (
                    int(w.stamp_ns[0])
                    if not self._span[1]
                    else min(self._span[0], int(w.stamp_ns[0]))
                )
                self._span = (first, max(self._span[1], int(w.stamp_ns[-1])))
                total = found.evidence if total is None else total.plus(found.evidence)
        return total

    def _take(self, index: int, evidence: MissionEvidence) -> None:
        f = 1.0 if self._last is None else forgetting_weight(index - self._last, self.options)
        self._forward = self._forward.scaled(f).plus(evidence)
        self._total = self._total.plus(evidence)
        self._last = index
        self._history.append((index + 1, self._forward))
        if not self.keep_history and len(self._history) > 4:
            del self._history[1:-3]
        if self.keep_windows:
            self._windows.append(index, evidence.packed())

    # --- the estimates in force ----------------------------------------------------
    def in_force(self) -> InMissionEstimate:
        """The estimate a measurement of the open window gets (causal)."""
        return self._in_history(len(self._history) - 1)

    def _in_history(self, i: int) -> InMissionEstimate:
        """The causal estimate of history entry i (made once)."""
        first, entry = self._history[i]
        if isinstance(entry, MissionEvidence):
            entry = self._estimate(entry)
            self._history[i] = (first, entry)
        return entry

    def estimates_for(
        self, stamp_ns: NDArray[np.int64], mode: str = CAUSAL
    ) -> tuple[NDArray[np.intp], list[InMissionEstimate]]:
        """The estimate in force for each epoch: an index into the list returned."""
        index = np.asarray(stamp_ns, dtype=np.int64) // self._window_ns
        if mode == SMOOTHED:
            smoothed = self._smoothed_estimates(np.unique(index))
            keys = sorted(smoothed)
            where = np.searchsorted(np.asarray(keys, dtype=np.int64), index)
            return where.astype(np.intp), [smoothed[k] for k in keys]
        firsts = [first for first, _ in self._history]
        where = np.array([bisect.bisect_right(firsts, int(k)) - 1 for k in np.unique(index)])
        unique, inverse = np.unique(index, return_inverse=True)
        del unique
        return where[inverse].astype(np.intp), [
            self._in_history(i) for i in range(len(self._history))
        ]

    def prepare(self, stamp_ns: NDArray[np.int64], mode: str = CAUSAL) -> None:
        """Make at once what `estimates_for` takes for these epochs: the two-sided sums at
        their windows (smoothed; each estimate is then made when asked for) or the causal
        estimates (made once each)."""
        if mode == SMOOTHED:
            self._smoothed_sums(np.unique(np.asarray(stamp_ns, dtype=np.int64) // self._window_ns))
        else:
            self.estimates_for(stamp_ns, CAUSAL)

    def _smoothed_sums(self, wanted: NDArray[np.int64]) -> TwoSidedSums:
        """The two-sided sums at every wanted window and every window with evidence (made
        again only for a window not among them)."""
        known = self._smoothed
        if known is not None and np.isin(wanted, known.queries).all():
            return known
        self._forget_smoothed()
        queries = sorted({int(k) for k in wanted} | set(self._windows.windows))
        self._smoothed = TwoSidedSums(
            self._windows,
            np.array(queries, dtype=np.int64),
            partial(forgetting_weight, options=self.options),
        )
        return self._smoothed

    def _forget_smoothed(self) -> None:
        """New evidence: the two-sided sums and the smoothed estimates are made again."""
        if self._smoothed is not None:
            self._smoothed.close()
        self._smoothed = None
        self._estimates = {}

    def _smoothed_estimates(self, wanted: NDArray[np.int64]) -> dict[int, InMissionEstimate]:
        """The two-sided estimate at every wanted window (those of the last call kept: a
        record's chunks ask for their windows in turn)."""
        sums = self._smoothed_sums(wanted)
        k = len(self.prior.terms)
        made = {}
        for w in (int(v) for v in wanted):
            found = self._estimates.get(w)
            if found is None:
                found = self._estimate(MissionEvidence.unpacked(sums.at(w), k))
            made[w] = found
        self._estimates = made
        return made

    def overall(self) -> InMissionEstimate:
        """The estimate of every window weighted alike (a mission record's)."""
        return self._estimate(self._total)

    def _estimate(self, evidence: MissionEvidence) -> InMissionEstimate:
        """The estimate of some (weighted) windows, with the scatter it leaves in them: the
        RMS of their projected residuals about its coefficients."""
        estimate = estimate_terms(self.prior, evidence, self.options)
        if evidence.windows <= 0.0:
            return estimate
        return estimate.with_scatter(_rms(*evidence.residual_sums(estimate.coefficients)))

    def take_total(self) -> tuple[InMissionReport, int, int]:
        """The report over the windows since the last call (a periodic record's), and the
        first and last stamps they span (ns); those windows are then forgotten here."""
        report = self.report(SMOOTHED)
        first, last = self._span
        k = len(self.prior.terms)
        self._total, self._used, self._span = MissionEvidence.none(k), 0, (0, 0)
        self._cut.clear()
        self._not_used.clear()
        return report, first, last

    def report(self, mode: str = CAUSAL) -> InMissionReport:
        """The estimate (in force now, causal; over the mission, smoothed) and the counts."""
        estimate = self.in_force() if mode == CAUSAL else self.overall()
        return InMissionReport(
            estimate,
            round(self._total.windows),
            dict(self._cut),
            self._used,
            dict(self._not_used),
        )


def _rms(rss: FloatArray, dof: FloatArray) -> FloatArray | None:
    if not np.all(dof > 0.0):
        return None
    out: FloatArray = np.sqrt(np.maximum(rss, 0.0) / dof)
    return out


def stream_for(
    calibration: Calibration,
    options: InMissionOptions,
    candidates: Sequence[str] | None = None,
    *,
    keep_windows: bool = False,
    keep_history: bool | None = None,
    noise: MeasurementNoise | None = None,
) -> InMissionStream:
    """The in-mission estimator of a calibration: its terms and ``candidates`` (None: the
    wave-band terms), its coefficients the prior."""
    motion = getattr(calibration, "motion", None)
    terms = in_mission_terms(motion, candidates)
    prior = term_prior(terms, motion, calibration.covariance, options)
    return InMissionStream(
        prior,
        options,
        keep_windows=keep_windows,
        keep_history=keep_history,
        constants=without_motion(calibration),
        noise=noise,
    )


def in_mission_options(settings: Settings) -> InMissionOptions:
    """The estimator's settings of the parameter file."""
    return InMissionOptions(
        window_s=settings.in_mission_window_s,
        forgetting_s=settings.in_mission_forgetting_s,
        prior_arcsec=settings.in_mission_prior_arcsec,
        significance=settings.in_mission_significance,
    )


def in_mission_candidates(settings: Settings) -> tuple[str, ...] | None:
    """The candidates of ``in_mission_terms`` (None: 'auto')."""
    value = settings.in_mission_terms.strip()
    return None if value == "auto" else motion_term_names(value)


def settings_stream(
    calibration: Calibration | None,
    settings: Settings,
    *,
    keep_windows: bool,
    keep_history: bool | None = None,
) -> InMissionStream | None:
    """The in-mission estimator the settings ask for under a calibration (None: off, or no
    calibration in force)."""
    if calibration is None or not settings.in_mission:
        return None
    return stream_for(
        calibration,
        in_mission_options(settings),
        in_mission_candidates(settings),
        keep_windows=keep_windows,
        keep_history=keep_history,
        noise=MeasurementNoise.from_arcsec(
            settings.theodolite_noise_arcsec, settings.attitude_noise_arcsec
        ),
    )


def in_mission_json(report: InMissionReport) -> dict[str, object]:
    """The report for ``--json``: status, counts, scatter (″) and each term (SI units)."""
    e = report.estimate
    sig = e.sigmas
    return {
        "status": e.status,
        "windows_used": report.windows_used,
        "samples_used": report.samples_used,
        "windows_not_used": report.windows_cut,
        "samples_not_used": report.samples_not_used,
        "freed": list(e.freed),
        "scatter_arcsec": None if e.scatter is None else [v / ARCSEC for v in e.scatter],
        "terms": [
            {
                "term": name,
                "coefficient": float(e.coefficients[j]),
                "sigma": float(sig[j]),
                "calibration": float(e.prior[j]),
                "moved_sigma": float(e.moved[j]) if e.moved.size else None,
                "freed": name in e.freed,
            }
            for j, name in enumerate(e.terms)
        ],
    }


def in_mission_values(report: InMissionReport) -> dict[str, object]:
    """The report as /diagnostics values (coefficients in SI units, scatter in ″)."""
    e = report.estimate
    values: dict[str, object] = {
        "in-mission status": e.status,
        "in-mission windows used": report.windows_used,
        "in-mission measurements used": report.samples_used,
        "in-mission freed terms": ", ".join(e.freed) or "none",
    }
    if e.scatter is not None:
        values["in-mission scatter azimuth (arcsec)"] = e.scatter[0] / ARCSEC
        values["in-mission scatter elevation (arcsec)"] = e.scatter[1] / ARCSEC
    for line in e.describe_terms():
        name, _, rest = line.partition(" = ")
        values[f"in-mission {name}"] = rest
    values.update({f"in-mission windows not used: {k}": v for k, v in report.windows_cut.items()})
    values.update(
        {f"in-mission measurements not used: {k}": v for k, v in report.samples_not_used.items()}
    )
    return values
