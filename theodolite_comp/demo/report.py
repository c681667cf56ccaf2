"""Step 4: the report, in the shape of the paper's Table 1, as text (its numbers as JSON:
:mod:`theodolite_comp.demo.report_json`).

Every number is computed from this run's data, except `PAPER_TABLE_1`: the
paper's published Table 1 (SHENG Lei et al. 2014, Tab. 1), typed in and
labelled as the paper's wherever it is shown.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from theodolite_comp.demo.campaign import SwingTableRun
from theodolite_comp.demo.clock_offset_stage import ClockOffsetResult
from theodolite_comp.demo.coastal_stage import COASTAL_ESTIMATORS, CoastalCalibration
from theodolite_comp.demo.evaluate import ESTIMATORS, Evaluation, pooled
from theodolite_comp.demo.flexure_stage import FlexureResult
from theodolite_comp.demo.mission import MissionSegment
from theodolite_comp.demo.options import SWING_TABLE_SEA_STATES, DemoOptions
from theodolite_comp.demo.pre_mission_stage import PreMissionResult
from theodolite_comp.method.angles import to_arcsec
from theodolite_comp.method.sea_state import SeaState
from theodolite_comp.procedure.calibration import sea_state_of

#: Format tag of the JSON report.
REPORT_FORMAT = "theodolite_comp.demo.report/1"

#: The paper's azimuth improvement on the swing table, "42″ → 11″" (its §6).
PAPER_SWING_TABLE_FACTOR = 42.0 / 11.0


@dataclass(frozen=True)
class PaperRow:
    """One row of the paper's Table 1 (″); ``bound``: the paper writes "≤" (aggregate rows)."""

    label: str
    before_azimuth: float
    before_elevation: float
    after_azimuth: float
    after_elevation: float
    bound: bool = False


#: The paper's Table 1, as published (″). Keys are the demo's row keys.
PAPER_TABLE_1: dict[str, PaperRow] = {
    "swing_table_1": PaperRow("swing table group 1, simulated sea state 1", 32, 25, 7, 3),
    "swing_table_2": PaperRow("swing table group 2, simulated sea state 2", 34, 23, 7, 4),
    "swing_table_3": PaperRow("swing table group 3, simulated sea state 3", 39, 25, 8, 5),
    "swing_table_4": PaperRow("swing table group 4, simulated sea state 4", 40, 29, 10, 6),
    "swing_table_5": PaperRow("swing table group 5, simulated sea state 5", 42, 25, 11, 5),
    "swing_table_all": PaperRow("swing table, combined", 42, 29, 11, 6, bound=True),
    "mission_1": PaperRow("mission group 1, sea state about 1", 18, 34, 13, 12),
    "mission_2": PaperRow("mission group 2, sea state about 1", 57, 28, 21, 17),
    "mission_3": PaperRow("mission group 3, sea state about 1", 32, 16, 17, 7),
    "mission_all": PaperRow("mission, combined", 57, 34, 21, 17, bound=True),
}


@dataclass(frozen=True)
class TableRow:
    """One row of the demo's Table 1 (RMS in ″).

    Attributes:
        key: Row key ("swing_table_1" ... "swing_table_all", "mission_1" ... "mission_all").
        label: Row title.
        runs: Runs (or segments) pooled in the row.
        samples: Measurements in the row.
        ks: Mean Ks (Eq. 13 of the measured attitude) of the row's runs.
        before: (azimuth, elevation) RMS before compensation.
        after: Estimator → (azimuth, elevation) RMS after compensation (NaN: no calibration).
    """

    key: str
    label: str
    runs: int
    samples: int
    ks: float
    before: tuple[float, float]
    after: dict[str, tuple[float, float]]

    @property
    def paper(self) -> PaperRow | None:
        """The paper's row of the same place in Table 1."""
        return PAPER_TABLE_1.get(self.key)

    def to_json(self) -> dict[str, Any]:
        """Plain JSON values (arcseconds)."""
        paper = self.paper
        return {
            "key": self.key,
            "label": self.label,
            "runs": self.runs,
            "samples": self.samples,
            "ks": self.ks,
            "rms_before_arcsec": {"azimuth": self.before[0], "elevation": self.before[1]},
            "rms_after_arcsec": {
                name: {"azimuth": a, "elevation": e} for name, (a, e) in self.after.items()
            },
            "paper_table_1_arcsec": asdict(paper) if paper else None,
        }


def _row(key: str, label: str, evaluation: Evaluation, ks: Sequence[float], runs: int) -> TableRow:
    return TableRow(
        key=key,
        label=label,
        runs=runs,
        samples=len(evaluation.before),
        ks=float(np.mean(ks)) if len(ks) else math.nan,
        before=evaluation.before.rms_arcsec,
        after={name: evaluation.after[name].rms_arcsec for name in ESTIMATORS},
    )


def mission_sea_state(segment: MissionSegment) -> SeaState:
    """Eq. 13 of a mission segment's measured attitude."""
    return sea_state_of(segment.run.data.attitude)


def table_rows(swing: Sequence[SwingTableRun], mission: Sequence[MissionSegment]) -> list[TableRow]:
    """The rows of Table 1: swing-table groups 1-5 and all, mission segments 1-3 and all."""
    rows: list[TableRow] = []
    for state in SWING_TABLE_SEA_STATES:
        group = [r for r in swing if r.sea_state == state]
        if group:
            rows.append(
                _row(
                    f"swing_table_{state}",
                    f"swing table group {state}",
                    pooled(r.evaluation for r in group),
                    [r.record.sea_state_ks for r in group],
                    len(group),
                )
            )
    if swing:
        rows.append(
            _row(
                "swing_table_all",
                "swing table, all groups",
                pooled(r.evaluation for r in swing),
                [r.record.sea_state_ks for r in swing],
                len(swing),
            )
        )
    mission_ks = [mission_sea_state(m).ks for m in mission]
    for segment, ks in zip(mission, mission_ks, strict=True):
        rows.append(
            _row(
                f"mission_{segment.number}",
                f"mission segment {segment.number}",
                segment.evaluation,
                [ks],
                1,
            )
        )
    if mission:
        rows.append(
            _row(
                "mission_all",
                "mission, all segments",
                pooled(m.evaluation for m in mission),
                mission_ks,
                len(mission),
            )
        )
    return rows


# -- text --------------------------------------------------------------------------------

_LABEL = 26


def _f(value: float, digits: int = 1, width: int = 5) -> str:
    return f"{value:{width}.{digits}f}" if math.isfinite(value) else f"{'n/a':>{width}}"


def _paper(value: float, bound: bool) -> str:
    text = f"{'≤' if bound else ''}{value:.0f}"
    return f"{text:>4}"


def format_table(rows: Sequence[TableRow]) -> list[str]:
    """Table 1 as text lines."""
    groups = ("before", *ESTIMATORS)
    titles = {
        "before": ("before", "(raw)"),
        "segmented": ("segmented", "(paper)"),
        "conventional": ("conventional", "OLS Eq. 6"),
        "joint_robust": ("joint", "robust"),
        "motion_model": ("motion", "model"),
        "floor": ("true-bias", "floor"),
    }
    cell = 12
    head1 = " " * (_LABEL + 5) + "".join(f"{titles[g][0]:^{cell}}" for g in groups)
    head2 = " " * (_LABEL + 5) + "".join(f"{titles[g][1]:^{cell}}" for g in groups)
    head3 = f"{'':{_LABEL}}{'Ks':>5}" + "".join(f"{'A':>6}{'E':>6}" for _ in groups)
    head1 += " | paper's Table 1"
    head2 += " | before   after"
    head3 += " |   A   E    A   E"
    lines = [head1, head2, head3, "-" * len(head3)]
    for row in rows:
        cells = f"{_f(row.before[0]):>6}{_f(row.before[1]):>6}"
        for name in ESTIMATORS:
            a, e = row.after[name]
            cells += f"{_f(a, 2):>6}{_f(e, 2):>6}"
        paper = row.paper
        tail = (
            " | "
            + _paper(paper.before_azimuth, paper.bound)
            + _paper(paper.before_elevation, paper.bound)
            + " "
            + _paper(paper.after_azimuth, paper.bound)
            + _paper(paper.after_elevation, paper.bound)
            if paper
            else " |"
        )
        lines.append(f"{row.label:{_LABEL}}{_f(row.ks, 2)}{cells}{tail}")
        if row.key.endswith("_all"):
            lines.append("")
    return lines


@dataclass(frozen=True)
class Checks:
    """The numbers the demo is judged by (also in the JSON)."""

    swing_reduction_all: float
    swing_reduction_min_group: float
    swing_floor_ratio_all: float
    swing_floor_ratio_max_group: float
    mission_reduction_all: float
    mission_floor_ratio_all: float
    motion_swing_floor_ratio_all: tuple[float, float] = (math.nan, math.nan)
    motion_mission_floor_ratio_all: tuple[float, float] = (math.nan, math.nan)


def _ratio(x: float, y: float) -> float:
    return x / y if y > 0 and math.isfinite(x) and math.isfinite(y) else math.nan


def checks_of(rows: Sequence[TableRow]) -> Checks:
    """Azimuth before/after reduction and after/floor ratio of the segmented method."""
    by_key = {r.key: r for r in rows}
    groups = [r for r in rows if r.key.startswith("swing_table_") and r.key != "swing_table_all"]

    def reduction(r: TableRow) -> float:
        return _ratio(r.before[0], r.after["segmented"][0])

    def floor_ratio(r: TableRow) -> float:
        return _ratio(r.after["segmented"][0], r.after["floor"][0])

    def motion_ratios(r: TableRow | None) -> tuple[float, float]:
        if r is None:
            return (math.nan, math.nan)
        model, floor = r.after["motion_model"], r.after["floor"]
        return (_ratio(model[0], floor[0]), _ratio(model[1], floor[1]))

    nan = math.nan
    swing_all = by_key.get("swing_table_all")
    mission_all = by_key.get("mission_all")
    return Checks(
        swing_reduction_all=reduction(swing_all) if swing_all else nan,
        swing_reduction_min_group=min((reduction(r) for r in groups), default=nan),
        swing_floor_ratio_all=floor_ratio(swing_all) if swing_all else nan,
        swing_floor_ratio_max_group=max((floor_ratio(r) for r in groups), default=nan),
        mission_reduction_all=reduction(mission_all) if mission_all else nan,
        mission_floor_ratio_all=floor_ratio(mission_all) if mission_all else nan,
        motion_swing_floor_ratio_all=motion_ratios(swing_all),
        motion_mission_floor_ratio_all=motion_ratios(mission_all),
    )


def _arcsec3(values: Sequence[float]) -> str:
    return " ".join(
        f"{float(to_arcsec(v)):+7.2f}" if math.isfinite(v) else f"{'n/a':>7}" for v in values
    )


_ERR_HEAD = f"{'ErrR':>7} {'ErrP':>7} {'ErrH':>7}"
_INDENT = "   "


def swing_lines(swing: Sequence[SwingTableRun]) -> list[str]:
    """Section 1: the campaign, per sea state (errors in ″, mean of the runs)."""
    lines = [
        f"{'sea':>3} {'runs':>4} {'Ks (Eq. 13)':>13}  stored calibration, ″  | true mean error, ″",
        f"{'':>3} {'':>4} {'':>13}  {_ERR_HEAD}  | {_ERR_HEAD}",
    ]
    for state in SWING_TABLE_SEA_STATES:
        group = [r for r in swing if r.sea_state == state]
        if not group:
            continue
        ks = [r.record.sea_state_ks for r in group]
        est = np.mean(
            [[r.record.err_roll, r.record.err_pitch, r.record.err_heading] for r in group], axis=0
        )
        true = np.mean(
            [
                [c.err_roll, c.err_pitch, c.err_heading]
                for r in group
                if (c := r.calibrations["floor"]) is not None
            ],
            axis=0,
        )
        lines.append(
            f"{state:>3} {len(group):>4} {min(ks):6.3f}-{max(ks):6.3f}  "
            f"{_arcsec3(est.tolist())}  | {_arcsec3(true.tolist())}"
        )
        kept = Counter(t for r in group for t in (r.record.motion.terms if r.record.motion else ()))
        terms = ", ".join(f"{t} ({n}/{len(group)})" for t, n in kept.most_common()) or "none"
        lines.append(f"{'':>9}motion terms kept (runs): {terms}")
    failed = [r.run.name for r in swing if r.outcome is None]
    if failed:
        lines.append(f"regression failed (stored as failed): {', '.join(failed)}")
    fallback = sum(1 for r in swing if r.outcome is not None and "0.5" in r.outcome.weights_note)
    lines.append(
        f"fusion weights (Eq. 10-12): 0.5 fallback in {fallback} of {len(swing)} runs "
        "(METHOD.md §5: 5 cm GPS vs mm lever-arm motion)"
    )
    conds = [
        r.references.condition_number for r in swing if math.isfinite(r.references.condition_number)
    ]
    if conds:
        lines.append(
            f"conventional OLS (Eq. 6) design condition number: {min(conds):.2f}-{max(conds):.2f}"
        )
    return lines


def premission_lines(pre: PreMissionResult) -> list[str]:
    """Section 2: every stored record, the extrapolation it was checked against, the decision."""
    machine = pre.machine
    cfg = machine.config
    lines = [
        f"windows of {pre.window_s:.0f} s (one target cycle), {pre.min_samples} samples per "
        f"attempt, tolerance {float(to_arcsec(cfg.tolerance_roll)):.2f}″ per axis, warm-up "
        f"{cfg.warm_up_s:.0f} s, retry after {cfg.retry_delay_s:.0f} s, "
        f"at most {cfg.max_attempts} attempts",
        f"{'stored as':<12} {'Ks':>6} {'power-on':>8} {'samples':>7}  "
        f"{'fj (regression), ″':<23}  | {'wt (Eq. 14 fit), ″':<23} points",
        f"{'':<12} {'':>6} {'':>8} {'':>7}  {_ERR_HEAD}  | {_ERR_HEAD}",
    ]
    calls = {round(c.ks, 12): c for c in pre.extrapolations}
    for record in machine.records:
        power = record.conditions.power_on_s
        call = calls.get(round(record.sea_state_ks, 12))
        wt = call.value if call is not None else None
        wt_text = (
            f"{_arcsec3(wt.errors.as_tuple())} {wt.points:>6}"
            if wt is not None
            else f"{'none':>23}"
        )
        lines.append(
            f"{record.decision:<12} {record.sea_state_ks:6.3f} "
            f"{power if power is not None else math.nan:6.0f} s {record.samples:>7}  "
            f"{_arcsec3((record.err_roll, record.err_pitch, record.err_heading))}  | {wt_text}"
        )
        lines.append(f"{'':<12} {record.message}")
    outcome = pre.outcome
    lines.append(
        f"decision: {pre.decision.upper()}"
        + (
            f"; calibration {outcome.calibration_id} in force"
            if outcome is not None and outcome.in_force
            else "; no calibration in force"
        )
    )
    return lines


def mission_lines(mission: Sequence[MissionSegment]) -> list[str]:
    """Section 3: the segments and the calibration they were compensated with."""
    lines: list[str] = []
    for m in mission:
        cfg = m.run.scenario.config
        sea = mission_sea_state(m)
        lines.append(
            f"segment {m.number}: heading {cfg.heading_deg:.0f}° at the start, "
            f"{cfg.speed_mps:g} m/s, "
            f"sea state {cfg.sea_state} (Ks {sea.ks:.3f}), powered on {m.power_on_s:.0f} s, "
            f"{len(m.evaluation.before)} measurements of the aircraft"
            + (f", {m.evaluation.invalid} invalid" if m.evaluation.invalid else "")
        )
    if mission:
        cal = mission[0].in_force
        lines.append(
            "calibration in force (the database's latest_in_force): "
            + (
                f"{cal.calibration_id} ({cal.decision}, {cal.conditions.source})"
                if cal
                else "none: measurements UNCOMPENSATED"
            )
        )
    return lines


def coastal_lines(coastal: CoastalCalibration) -> list[str]:
    """Step 4: the coastal layout, each estimator's result, and the mission it compensates."""
    cfg = coastal.run.scenario.config
    lines = [
        f"moored at heading {cfg.heading_deg:.0f}°, sea state {cfg.sea_state}, "
        f"{cfg.duration_s:.0f} s; targets where the coast puts them:",
    ]
    ca_true = coastal.run.scenario.theodolite.ca_true
    ce_true = coastal.run.scenario.theodolite.ce_true
    ids = coastal.run.scenario.theodolite.target_id
    for target in coastal.run.scenario.targets:
        k = np.flatnonzero(ids == target.target_id)
        if k.size:
            lines.append(
                f"  {target.target_id} ({target.kind}): bearing "
                f"{math.degrees(float(ca_true[k[0]])):6.1f}°, elevation "
                f"{math.degrees(float(ce_true[k[0]])):5.2f}°"
            )
    before = coastal.before.rms_arcsec
    floor = coastal.results["floor"].after.rms_arcsec
    lines += [
        f"{'':<20} {'calibration, ″':<23} {'σ, ″':<17} mission after, ″  after / floor",
        f"{'':<20} {_ERR_HEAD} {'R':>5} {'P':>5} {'H':>5} {'A':>8} {'E':>6}  {'A':>6} {'E':>6}",
        f"{'true mean error':<20} {_arcsec3(coastal.true_mean_error)}",
    ]
    for name, title in COASTAL_ESTIMATORS.items():
        result = coastal.results[name]
        if name == "floor":
            blank = " " * 41
            lines.append(f"{title:<20} {blank} {_f(floor[0], 2):>8}{_f(floor[1], 2):>7}")
            continue
        cal = result.calibration
        if cal is None:
            lines.append(f"{title:<20} refused: {result.refusal.splitlines()[0]}")
            continue
        a, e = result.after.rms_arcsec
        sig = " ".join(
            f"{float(to_arcsec(v)):5.2f}" if math.isfinite(v) else f"{'n/a':>5}"
            for v in result.sigmas
        )
        lines.append(
            f"{title:<20} {_arcsec3((cal.err_roll, cal.err_pitch, cal.err_heading))} {sig} "
            f"{_f(a, 2):>8}{_f(e, 2):>7}  {_ratio(a, floor[0]):6.3f} {_ratio(e, floor[1]):6.3f}"
        )
        if result.estimator and name == "auto":
            lines.append(f"{'':<20} estimator: {result.estimator}")
    lines.append(
        f"mission before compensation: A {before[0]:.2f}″, E {before[1]:.2f}″; "
        "the paper's method needs a target in every Eq. 8 sector and refuses this layout"
    )
    return lines


def clock_offset_lines(clock: ClockOffsetResult) -> list[str]:
    """Step 6: the late attitude stamps, with and without the estimate of the offset."""
    cfg = clock.run.scenario.config
    floor = clock.floor.rms_arcsec
    before = clock.before.rms_arcsec
    lines = [
        f"attitude stamped {clock.time_offset * 1e3:+.3f} ms late (true), sea state "
        f"{cfg.sea_state}; mission before compensation: A {before[0]:.2f}″, E {before[1]:.2f}″",
        f"{'':<22} {'time offset, ms':<20} mission after, ″  after / synchronised floor",
        f"{'':<22} {'':<20} {'A':>7} {'E':>6}   {'A':>6} {'E':>6}",
    ]
    cases = (
        ("offset estimated", clock.estimated),
        ("offset ignored", clock.ignored),
        ("configured (+ motion)", clock.configured),
    )
    for title, case in cases:
        if case.outcome is None:
            lines.append(f"{title:<22} refused: {case.refusal.splitlines()[0]}")
            continue
        r = case.outcome.result
        tau = (
            f"{case.outcome.time_offset * 1e3:+.3f} ± {r.time_offset_stddev * 1e3:.3f}"
            if r.time_offset_status == "estimated"
            else "not estimated"
        )
        a, e = case.after.rms_arcsec
        lines.append(
            f"{title:<22} {tau:<20} {_f(a, 2):>7}{_f(e, 2):>7}   "
            f"{_ratio(a, floor[0]):6.3f} {_ratio(e, floor[1]):6.3f}"
        )
    lines.append(
        f"{'synchronised floor':<22} {clock.time_offset * 1e3:+.3f} (true){'':<7} "
        f"{_f(floor[0], 2):>7}{_f(floor[1], 2):>7}"
    )
    return lines


def flexure_lines(flex: FlexureResult) -> list[str]:
    """Step 7: the flexure whose phase changed, four ways of compensating the mission."""
    floor = flex.floor.rms_arcsec
    before = flex.before.rms_arcsec
    pre_phase, mission_phase = flex.phases_deg
    terms = ", ".join(flex.calibration.motion.terms) if flex.calibration.motion else "none"
    lines = [
        f"sea state {flex.mission.scenario.config.sea_state}: flexure phase to the swing "
        f"{pre_phase:.0f}° in the calibration, {mission_phase:.0f}° in the mission; "
        f"before compensation: A {before[0]:.2f}″, E {before[1]:.2f}″",
        f"the calibration kept: {terms}",
        f"{'':<34} mission after, ″  after / floor",
        f"{'':<34} {'A':>7} {'E':>6}   {'A':>6} {'E':>6}",
    ]
    for title, residuals in (
        ("constant model (motion_terms none)", flex.constant),
        ("the calibration's terms", flex.terms),
        ("in-mission terms (compensate)", flex.in_mission),
    ):
        a, e = residuals.rms_arcsec
        lines.append(
            f"{title:<34} {_f(a, 2):>7}{_f(e, 2):>7}   "
            f"{_ratio(a, floor[0]):6.3f} {_ratio(e, floor[1]):6.3f}"
        )
    lines.append(f"{'true-bias floor':<34} {_f(floor[0], 2):>7}{_f(floor[1], 2):>7}")
    lines.extend(flex.report.describe())
    return lines


def check_lines(checks: Checks) -> list[str]:
    """Section 5: the figures of merit."""
    return [
        f"swing table, azimuth RMS before / after (segmented): {checks.swing_reduction_all:.1f}× "
        f"all groups, ≥ {checks.swing_reduction_min_group:.1f}× per group "
        f"(paper: 42″/11″ = {PAPER_SWING_TABLE_FACTOR:.1f}×)",
        f"swing table, azimuth after (segmented) / after (true-bias floor): "
        f"{checks.swing_floor_ratio_all:.3f} all groups, ≤ "
        f"{checks.swing_floor_ratio_max_group:.3f} per group",
        f"mission, azimuth RMS before / after (segmented): {checks.mission_reduction_all:.1f}×; "
        f"after / floor: {checks.mission_floor_ratio_all:.3f}",
        "motion model (stored calibration) / true-bias floor, A and E: swing table "
        f"{checks.motion_swing_floor_ratio_all[0]:.3f} {checks.motion_swing_floor_ratio_all[1]:.3f}"
        f", mission {checks.motion_mission_floor_ratio_all[0]:.3f} "
        f"{checks.motion_mission_floor_ratio_all[1]:.3f} (below 1: the terms remove what a "
        "constant cannot)",
    ]


@dataclass(frozen=True)
class ReportInputs:
    """What the report shows: the options, every stage's result, Table 1, and where it went.

    Attributes:
        options: The demo's options.
        swing: The swing-table campaign's runs.
        pre: The pre-mission calibration.
        mission: The mission segments.
        coastal: The unplanned (coastal) layout's calibrations.
        clock: The clock-offset stage.
        flexure: The flexure stage.
        rows: Table 1's rows (:func:`table_rows`).
        elapsed_s: Time the demo took, s.
        outputs: The files written, as printed.
    """

    options: DemoOptions
    swing: Sequence[SwingTableRun]
    pre: PreMissionResult
    mission: Sequence[MissionSegment]
    coastal: CoastalCalibration
    clock: ClockOffsetResult
    flexure: FlexureResult
    rows: Sequence[TableRow]
    elapsed_s: float
    outputs: Sequence[str]


def report_text(inputs: ReportInputs) -> str:
    """The whole printed report."""
    options, swing, pre, mission = inputs.options, inputs.swing, inputs.pre, inputs.mission
    rows = inputs.rows
    checks = checks_of(rows)

    def section(title: str, body: Sequence[str]) -> list[str]:
        return [title, *(f"{_INDENT}{line}" if line else "" for line in body), ""]

    lines = [
        f"theodolite-comp demo, seed {options.seed}: {len(swing)} swing-table runs "
        f"(sea states 1-5 × {options.runs_per_sea_state}, {options.swing_duration_s:.0f} s), "
        f"a pre-mission calibration, {len(mission)} mission segments "
        f"({options.mission_duration_s:.0f} s)",
        "",
        *section(
            f"1. Swing-table campaign → regression database ({len(swing)} results stored)",
            swing_lines(swing),
        ),
        *section(
            f"2. Pre-mission calibration, moored, sea state {options.premission_sea_state} "
            f"(true Ks {pre.run.scenario.truth.ks:.3f}; the paper's: 0.76)",
            premission_lines(pre),
        ),
        *section(
            "3. Mission segments, compensated with the calibration in force", mission_lines(mission)
        ),
        *section(
            "4. Table 1: RMS of the residuals against the true direction, ″ "
            "(A azimuth, E elevation)",
            [
                *format_table(rows),
                "after: compensated angles minus the true target direction (simulator truth).",
                "floor: compensated with the segment's true mean attitude error (the best",
                "constant offsets). Swing table: each run's own fits; mission: the pre-mission",
                "fits. Aggregate rows pool all samples (the paper's give the largest group, ≤).",
                "Right-hand columns: the paper's published Table 1, for comparison.",
            ],
        ),
        *section(
            "5. Unplanned target layout (the coast's), calibrated by every estimator; a mission "
            "segment compensated with each",
            coastal_lines(inputs.coastal),
        ),
        *section(
            "6. Clock offset: the attitude stamped late, calibrated with and without its estimate",
            clock_offset_lines(inputs.clock),
        ),
        *section(
            "7. A flexure error whose phase to the roll changed: the mission measures its own "
            "motion terms",
            flexure_lines(inputs.flexure),
        ),
        *section("8. Checks", check_lines(checks)),
        "output:",
        *(f"{_INDENT}{o}" for o in inputs.outputs),
        f"elapsed: {inputs.elapsed_s:.1f} s",
    ]
    return "\n".join(lines) + "\n"
