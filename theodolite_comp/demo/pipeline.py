"""The whole demo, in order: campaign, pre-mission calibration, mission, report, plots.

Output directory (assembled aside, renamed into place at the end; see
:mod:`theodolite_comp.demo.output`)::

    OUT/
      report.txt      the printed report
      report.json     its numbers
      regression.db   the regression database (SQLite): every swing-table result
                      and every pre-mission attempt, with their conditions
      plots/*.png     the figures (:mod:`theodolite_comp.demo.plots`)
      bags/           the simulated rosbag2 directories (only with keep_bags)
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from theodolite_comp.database import RegressionDatabase
from theodolite_comp.demo.campaign import SwingTableRun, run_swing_table, swing_table_plan
from theodolite_comp.demo.clock_offset_stage import (
    CLOCK_OFFSET_S,
    ClockOffsetResult,
    run_clock_offset,
)
from theodolite_comp.demo.coastal_stage import CoastalCalibration, run_coastal
from theodolite_comp.demo.flexure_stage import FlexureResult, run_flexure
from theodolite_comp.demo.mission import MissionSegment, run_mission_segment
from theodolite_comp.demo.options import MISSION_HEADINGS_DEG, DemoOptions
from theodolite_comp.demo.output import staged_output
from theodolite_comp.demo.plots import write_plots
from theodolite_comp.demo.pre_mission_stage import PreMissionResult, run_pre_mission
from theodolite_comp.demo.report import ReportInputs, TableRow, report_text, table_rows
from theodolite_comp.demo.report_json import report_json
from theodolite_comp.method.angles import to_arcsec
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.progress import Steps

DATABASE_FILE = "regression.db"
REPORT_TEXT = "report.txt"
REPORT_JSON = "report.json"
PLOTS_DIR = "plots"
BAGS_DIR = "bags"

#: Number of mission segments (the paper's Table 1 has three).
MISSION_SEGMENTS = len(MISSION_HEADINGS_DEG)


@dataclass(frozen=True)
class DemoResult:
    """Everything the demo computed, and where it wrote it."""

    options: DemoOptions
    out: Path
    swing: list[SwingTableRun]
    pre_mission: PreMissionResult
    mission: list[MissionSegment]
    coastal: CoastalCalibration
    clock_offset: ClockOffsetResult
    flexure: FlexureResult
    rows: list[TableRow]
    text: str
    document: dict[str, Any]
    plots: list[Path]
    elapsed_s: float


def _arcsec(value: float) -> str:
    return f"{float(to_arcsec(value)):+.2f}″"


def _terms_applied(status: str) -> str:
    """What an in-mission status means for the terms applied, in the progress line."""
    return "the mission's own" if status == "in-mission" else status


def demo_step_count(options: DemoOptions) -> int:
    """The steps :func:`run_demo` announces: the swing-table runs, the pre-mission
    calibration, the mission segments, the coastal layout, the clock offset, the
    flexure mission, the plots (if made) and the report."""
    return len(swing_table_plan(options)) + 1 + MISSION_SEGMENTS + 3 + int(options.plots) + 1


@dataclass(frozen=True)
class _Stage:
    """What every stage is run with: the options, where bags go, the progress it reports."""

    options: DemoOptions
    bag_dir: Path
    progress: Steps


def _campaign(
    stage: _Stage, plan: list[tuple[int, int]], db: RegressionDatabase
) -> list[SwingTableRun]:
    """Step 1: the swing-table runs of the plan, each stored in the database."""
    options, progress = stage.options, stage.progress
    swing: list[SwingTableRun] = []
    for index, (state, number) in enumerate(plan):
        progress.step(
            f"swing table, sea state {state}, run {number + 1} of "
            f"{options.runs_per_sea_state}: simulate, bag, regress, store, compensate"
        )
        run = run_swing_table(options, state, number, index, stage.bag_dir, db)
        swing.append(run)
        rec = run.record
        progress.note(
            f"Ks {rec.sea_state_ks:.3f}: {rec.decision}, ErrR {_arcsec(rec.err_roll)} "
            f"ErrP {_arcsec(rec.err_pitch)} ErrH {_arcsec(rec.err_heading)}, "
            f"{rec.samples} samples"
        )
    return swing


def _pre_mission(stage: _Stage, index: int, db: RegressionDatabase) -> PreMissionResult:
    """Step 2: the pre-mission calibration against the campaign's Eq. 14 extrapolation."""
    stage.progress.step(
        f"pre-mission calibration at sea state {stage.options.premission_sea_state}: "
        "observation windows → PreMission machine (simulated clock) → Eq. 14 check"
    )
    pre = run_pre_mission(stage.options, index, stage.bag_dir, db)
    stage.progress.note(f"{pre.decision}: {pre.machine.message}")
    return pre


def _mission(
    stage: _Stage, first_index: int, pre: PreMissionResult, in_force: CalibrationRecord | None
) -> list[MissionSegment]:
    """Step 3: the mission segments, after the pre-mission run, compensated with ``in_force``."""
    options = stage.options
    pre_end = options.warm_up_s + pre.run.scenario.config.duration_s
    mission: list[MissionSegment] = []
    for k in range(MISSION_SEGMENTS):
        power_on = pre_end + (k + 1) * options.mission_gap_s + k * options.mission_duration_s
        stage.progress.step(
            f"mission segment {k + 1} of {MISSION_SEGMENTS}: simulate, bag, compensate "
            f"with {in_force.calibration_id if in_force else 'no calibration'}"
        )
        segment = run_mission_segment(
            options, k + 1, first_index + k, stage.bag_dir, power_on, in_force, pre.calibrations
        )
        mission.append(segment)
    return mission


def _coastal(stage: _Stage, index: int, db: RegressionDatabase) -> CoastalCalibration:
    """Step 5: the unplanned (coastal) layout, calibrated by every estimator."""
    stage.progress.step(
        "unplanned (coastal) target layout: simulate, regress by every estimator, "
        "compensate a mission segment with each"
    )
    coastal = run_coastal(stage.options, index, stage.bag_dir, db)
    stage.progress.note(
        f"auto: {coastal.results['auto'].estimator or 'refused'}; "
        "segmented (paper): " + ("refused" if coastal.results["segmented"].refusal else "used")
    )
    return coastal


def _clock_offset(stage: _Stage, index: int) -> ClockOffsetResult:
    """Step 6: late attitude stamps, calibrated with and without the offset's estimate."""
    stage.progress.step(
        f"clock offset: attitude stamped {CLOCK_OFFSET_S * 1e3:g} ms late; calibrate "
        "with and without its estimate, compensate a mission segment with each"
    )
    clock = run_clock_offset(stage.options, index, stage.bag_dir)
    if clock.estimated.outcome is not None:
        stage.progress.note(
            f"estimated {clock.estimated.outcome.time_offset * 1e3:+.3f} ms "
            f"(true {clock.time_offset * 1e3:+.3f} ms)"
        )
    return clock


def _flexure(stage: _Stage, index: int) -> FlexureResult:
    """Step 7: a flexure whose phase to the roll changes between calibration and mission."""
    stage.progress.step(
        "a flexure error whose phase to the roll changes: calibrate, compensate a "
        "mission with the constants, the calibration's terms, the in-mission estimate"
    )
    flexure = run_flexure(stage.options, index, stage.bag_dir)
    stage.progress.note(f"motion terms applied: {_terms_applied(flexure.report.estimate.status)}")
    return flexure


def _outputs(out: Path, stored: int, plots: list[Path], keep_bags: bool) -> list[str]:
    """The files the demo wrote, as the report lists them (under ``out``, its final place)."""
    outputs = [
        f"{out}/{REPORT_TEXT}",
        f"{out}/{REPORT_JSON}",
        f"{out}/{DATABASE_FILE} ({stored} results)",
        *(f"{out}/{PLOTS_DIR}/{p.name}" for p in plots),
    ]
    if keep_bags:
        outputs.append(f"{out}/{BAGS_DIR}/")
    return outputs


def _write_report(staged: Path, inputs: ReportInputs) -> tuple[str, dict[str, Any]]:
    """The report as text and JSON, written into ``staged``."""
    text = report_text(inputs)
    document = report_json(inputs)
    (staged / REPORT_TEXT).write_text(text, encoding="utf-8")
    (staged / REPORT_JSON).write_text(
        json.dumps(_finite(document), indent=2) + "\n", encoding="utf-8"
    )
    return text, document


def run_demo(
    options: DemoOptions, out: Path, *, force: bool = False, steps: Steps | None = None
) -> DemoResult:
    """Run the demo into ``out`` (see the module docstring).

    Raises:
        InputError: ``out`` may not be written (it exists; see ``output.check_target``).
    """
    plan = swing_table_plan(options)
    progress = steps or Steps(demo_step_count(options), False)
    with staged_output(out, force=force) as staged:
        bag_dir = staged / BAGS_DIR if options.keep_bags else staged.parent / BAGS_DIR
        bag_dir.mkdir()
        stage = _Stage(options, bag_dir, progress)
        url = f"sqlite:///{(staged / DATABASE_FILE).absolute()}"
        # Scenario indices (they seed the runs): the plan's, then pre-mission, mission, the rest.
        first_mission = len(plan) + 1
        with RegressionDatabase(url) as db:
            swing = _campaign(stage, plan, db)
            pre = _pre_mission(stage, len(plan), db)
            mission = _mission(stage, first_mission, pre, db.latest_in_force())
            coastal = _coastal(stage, first_mission + MISSION_SEGMENTS, db)
            clock = _clock_offset(stage, first_mission + MISSION_SEGMENTS + 2)
            flexure = _flexure(stage, first_mission + MISSION_SEGMENTS + 4)
            stored = db.count()
        rows = table_rows(swing, mission)
        plots: list[Path] = []
        if options.plots:
            progress.step("plots: Fig. 1-2 partials, Fig. 5-6 residuals, Ks extrapolation")
            plots = write_plots(staged / PLOTS_DIR, swing, pre, mission)
        progress.step("report")
        inputs = ReportInputs(
            options=options,
            swing=swing,
            pre=pre,
            mission=mission,
            coastal=coastal,
            clock=clock,
            flexure=flexure,
            rows=rows,
            outputs=_outputs(out, stored, plots, options.keep_bags),
            elapsed_s=progress.elapsed_s,
        )
        text, document = _write_report(staged, inputs)
    return DemoResult(
        options=options,
        out=out,
        swing=swing,
        pre_mission=pre,
        mission=mission,
        coastal=coastal,
        clock_offset=clock,
        flexure=flexure,
        rows=rows,
        text=text,
        document=document,
        plots=[out / PLOTS_DIR / p.name for p in plots],
        elapsed_s=inputs.elapsed_s,
    )


def _finite(value: Any) -> Any:
    """NaN and infinities as null (strict JSON)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value
