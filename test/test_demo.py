"""`theodolite-comp demo`: the paper's claims on simulated data, numbers checked independently.

One reduced demo (one 400 s run per sea state, short mission segments) is run
once for the module; a second one with another seed goes through the command
line. "Independent" means: from the in-memory scenario, not the bag, with
numpy interpolation and the exact deck-to-station transform, not the
compensation path the demo uses.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.image import imread

from theodolite_comp.cli import EXIT_BAD_INPUT, EXIT_OK, main
from theodolite_comp.database import RegressionDatabase
from theodolite_comp.demo import DemoOptions, DemoResult, run_demo
from theodolite_comp.demo import pipeline as demo_pipeline
from theodolite_comp.demo.campaign import run_swing_table
from theodolite_comp.demo.output import MARKER
from theodolite_comp.demo.pre_mission_stage import PreMissionResult, calibrate, run_pre_mission
from theodolite_comp.demo.report import PAPER_SWING_TABLE_FACTOR, PAPER_TABLE_1, TableRow
from theodolite_comp.demo.runs import SimulatedRun
from theodolite_comp.errors import TheodoliteCompError
from theodolite_comp.method.angles import angle_difference, to_arcsec, wrap_two_pi
from theodolite_comp.method.frames import deck_to_station
from theodolite_comp.progress import Steps
from theodolite_comp.simulation.scenario import Scenario

OPTIONS = DemoOptions.quick(runs_per_sea_state=1, seed=1)


#: The progress of the module's demo run (its steps counted, nothing printed).
PROGRESS = Steps(demo_pipeline.demo_step_count(OPTIONS), enabled=False)


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> DemoResult:
    return run_demo(OPTIONS, tmp_path_factory.mktemp("demo") / "demo_output", steps=PROGRESS)


def test_the_progress_announces_the_steps_it_makes(demo: DemoResult) -> None:
    # 5 swing-table runs (sea states 1-5, one each), the pre-mission calibration,
    # 3 mission segments, the coastal layout, the clock offset, the flexure
    # mission, the plots, the report.
    assert OPTIONS.plots
    assert PROGRESS.done == PROGRESS.total == 5 + 1 + 3 + 3 + 1 + 1


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, dict[str, Any]]]:
    """The same reduced demo with another seed, through the command line, over an earlier output."""
    base = tmp_path_factory.mktemp("cli")
    out = base / "out"
    out.mkdir()
    (out / MARKER).write_text("earlier demo\n", encoding="utf-8")
    (out / "stale.txt").write_text("from an earlier run\n", encoding="utf-8")
    argv = ["demo", "--quick", "--runs", "1", "--seed", "2", "--no-plots", "--quiet"]
    status = main([*argv, "--out", str(out), "--force", "--json", str(base / "report.json")])
    assert status == EXIT_OK
    yield out, json.loads((base / "report.json").read_text(encoding="utf-8"))


def _rows(demo: DemoResult) -> dict[str, TableRow]:
    return {r.key: r for r in demo.rows}


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(to_arcsec(x)))))


def _measured_attitude_at_measurements(
    s: Scenario, *, true_epochs: bool = False
) -> tuple[np.ndarray, ...]:
    """The published attitude linearly interpolated to each theodolite stamp (numpy only).

    With ``true_epochs`` it is taken at each measurement's true epoch instead
    (the simulator's attitude stamps are true epochs).
    """
    at_ns = s.theodolite.true_time_ns if true_epochs else s.theodolite.stamp_ns
    t = (s.attitude.stamp_ns - s.attitude.stamp_ns[0]).astype(float)
    tq = (at_ns - s.attitude.stamp_ns[0]).astype(float)
    roll = np.interp(tq, t, s.attitude.roll)
    pitch = np.interp(tq, t, s.attitude.pitch)
    heading = wrap_two_pi(np.interp(tq, t, np.unwrap(s.attitude.heading)))
    return roll, pitch, heading


def _independent_motion_error(s: Scenario, motion: Any) -> tuple[np.ndarray, ...]:
    """The motion terms' δ (roll, pitch, heading) at each measurement, by hand (M1).

    Regressors of the published attitude interpolated to the stamps; rates and
    accelerations by a 0.5 s quadratic Savitzky-Golay fit (docs/method.md).
    """
    from scipy.signal import savgol_filter

    roll, pitch, _ = _measured_attitude_at_measurements(s)
    a = s.attitude
    t = (a.stamp_ns - a.stamp_ns[0]) * 1e-9
    tq = (s.theodolite.stamp_ns - a.stamp_ns[0]) * 1e-9
    dt = float(np.median(np.diff(t)))
    n = 2 * round(0.25 / dt) + 1

    def deriv(x: np.ndarray, k: int) -> np.ndarray:
        return np.asarray(
            np.interp(tq, t, savgol_filter(x, n, 3, deriv=k, delta=dt, mode="interp"))
        )

    r0, p0 = motion.reference
    values = {
        "roll": roll - r0,
        "pitch": pitch - p0,
        "abs_roll": np.abs(roll - r0),
        "abs_pitch": np.abs(pitch - p0),
        "roll_pitch": (roll - r0) * (pitch - p0),
        "roll_rate": deriv(a.roll, 1),
        "pitch_rate": deriv(a.pitch, 1),
        "heading_rate": deriv(np.unwrap(a.heading), 1),
        "roll_accel": deriv(a.roll, 2),
        "pitch_accel": deriv(a.pitch, 2),
    }
    delta = [np.zeros(tq.size) for _ in range(3)]
    for name, c, centre in zip(motion.terms, motion.coefficients, motion.centres, strict=True):
        axis, _, regressor = name.partition(":")
        delta[("roll", "pitch", "heading").index(axis)] += c * (values[regressor] - centre)
    return tuple(delta)


def _independent_residuals(
    s: Scenario,
    offsets: tuple[Any, Any, Any] = (0.0, 0.0, 0.0),
    *,
    true_epochs: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """(station angles with the measured attitude minus offsets) - true direction, exact."""
    roll, pitch, heading = _measured_attitude_at_measurements(s, true_epochs=true_epochs)
    th = s.theodolite
    station = deck_to_station(
        th.azimuth, th.elevation, roll - offsets[0], pitch - offsets[1], heading - offsets[2]
    )
    return (
        np.asarray(angle_difference(station.azimuth, th.ca_true)),
        np.asarray(station.elevation - th.ce_true),
    )


def _runs_of(demo: DemoResult, key: str) -> list[SimulatedRun]:
    if key.startswith("swing_table_") and key != "swing_table_all":
        state = int(key.rsplit("_", 1)[1])
        return [r.run for r in demo.swing if r.sea_state == state]
    if key == "swing_table_all":
        return [r.run for r in demo.swing]
    if key == "mission_all":
        return [m.run for m in demo.mission]
    number = int(key.rsplit("_", 1)[1])
    return [m.run for m in demo.mission if m.number == number]


def _pooled_rms(parts: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[float, float]:
    return (
        _rms(np.concatenate([p[0] for p in parts])),
        _rms(np.concatenate([p[1] for p in parts])),
    )


def test_table_has_the_papers_rows_and_columns(demo: DemoResult) -> None:
    assert [r.key for r in demo.rows] == list(PAPER_TABLE_1)
    text = demo.text
    for word in ("segmented", "conventional", "joint", "motion", "true-bias", "paper's Table 1"):
        assert word in text
    for row in demo.rows:
        assert set(row.after) == {
            "segmented",
            "conventional",
            "joint_robust",
            "motion_model",
            "floor",
        }
        assert all(math.isfinite(v) for v in (*row.before, *np.ravel(list(row.after.values()))))
    # The paper's numbers are shown, and labelled as the paper's.
    assert "≤42 ≤29  ≤11  ≤6" in text and "Right-hand columns: the paper's published" in text
    assert (demo.out / "report.txt").read_text(encoding="utf-8") == text


def test_swing_table_beats_the_papers_factor_and_reaches_the_floor(demo: DemoResult) -> None:
    # Per group (each sea state on its own), which implies the aggregate too.
    for key, row in _rows(demo).items():
        if not key.startswith("swing_table"):
            continue
        before_a = row.before[0]
        after_a, floor_a = row.after["segmented"][0], row.after["floor"][0]
        assert before_a / after_a >= PAPER_SWING_TABLE_FACTOR, (key, before_a, after_a)
        assert after_a <= 1.2 * floor_a, (key, after_a, floor_a)
        assert row.after["segmented"][1] <= 1.2 * row.after["floor"][1], key


def test_ks_spans_at_least_three_values_in_the_database(demo: DemoResult) -> None:
    with RegressionDatabase(f"sqlite:///{demo.out / 'regression.db'}") as db:
        stored = db.list(source="swing_table")
        assert len(stored) == len(demo.swing) == 5
        ks = sorted({round(r.conditions.ks or math.nan, 2) for r in stored})
        assert len(ks) >= 3, ks
        assert {r.conditions.sea_state for r in stored} == {1, 2, 3, 4, 5}
        assert all(r.conditions.power_on_s is not None for r in stored)
        # Every record: the campaign, each pre-mission attempt, the coastal calibration (last).
        assert db.count() == len(demo.swing) + len(demo.pre_mission.machine.records) + 1
        in_force = db.latest_in_force()
        assert in_force is not None
        assert in_force.calibration_id == demo.coastal.record.calibration_id
        outcome = demo.pre_mission.outcome
        assert outcome is not None
        # The mission segments were compensated with the pre-mission outcome, then in force.
        assert {m.in_force.calibration_id for m in demo.mission if m.in_force} == {
            outcome.calibration_id
        }


def test_before_rms_equals_an_independent_computation(demo: DemoResult) -> None:
    for key, row in _rows(demo).items():
        parts = [_independent_residuals(run.scenario) for run in _runs_of(demo, key)]
        expected = _pooled_rms(parts)
        np.testing.assert_allclose(row.before, expected, atol=0.01, err_msg=key)
        assert row.samples == sum(p[0].size for p in parts), key


def test_floor_equals_an_independent_computation(demo: DemoResult) -> None:
    for key, row in _rows(demo).items():
        parts = []
        for run in _runs_of(demo, key):
            th = run.scenario.theodolite
            offsets = (
                float(np.mean(th.err_roll)),
                float(np.mean(th.err_pitch)),
                float(np.mean(th.err_heading)),
            )
            parts.append(_independent_residuals(run.scenario, offsets))
        # Exact recomputation here, Eq. 6/16 linearized in the demo: well under 0.1″ apart.
        np.testing.assert_allclose(row.after["floor"], _pooled_rms(parts), atol=0.05, err_msg=key)


def _with_motion(s: Scenario, cal: Any) -> tuple[Any, Any, Any]:
    """A calibration's δ at each measurement: its constants, plus its motion terms by hand."""
    constants = (cal.err_roll, cal.err_pitch, cal.err_heading)
    if cal.motion is None:
        return constants
    motion = _independent_motion_error(s, cal.motion)
    return (constants[0] + motion[0], constants[1] + motion[1], constants[2] + motion[2])


def test_columns_use_the_papers_fit_and_the_stored_calibration(demo: DemoResult) -> None:
    # Swing table: "segmented" the paper's constants fit of each run, "motion model" its
    # stored record; mission: the paper's fit of the pre-mission observations, and the
    # database's calibration in force.
    for run in demo.swing:
        rec = run.record
        paper = run.calibrations["segmented"]
        assert paper is not None and getattr(paper, "motion", None) is None
        a, e = _independent_residuals(
            run.run.scenario, (paper.err_roll, paper.err_pitch, paper.err_heading)
        )
        np.testing.assert_allclose(
            run.evaluation.after["segmented"].rms_arcsec, (_rms(a), _rms(e)), atol=0.05
        )
        a, e = _independent_residuals(run.run.scenario, _with_motion(run.run.scenario, rec))
        np.testing.assert_allclose(
            run.evaluation.after["motion_model"].rms_arcsec, (_rms(a), _rms(e)), atol=0.05
        )
    cal = demo.pre_mission.outcome
    assert cal is not None and cal.in_force
    segment = demo.mission[0]
    assert segment.in_force is not None
    assert segment.in_force.calibration_id == cal.calibration_id
    a, e = _independent_residuals(segment.run.scenario, _with_motion(segment.run.scenario, cal))
    np.testing.assert_allclose(
        _rows(demo)["mission_1"].after["motion_model"], (_rms(a), _rms(e)), atol=0.05
    )


def test_the_motion_model_removes_what_a_constant_cannot(demo: DemoResult) -> None:
    # The reference attitude system's error has a part that follows the swing (Fig. 4):
    # where the motion is large the stored calibrations keep terms and go below the
    # constant-bias floor; nowhere above it.
    rows = _rows(demo)
    for key, row in rows.items():
        for axis in (0, 1):
            assert row.after["motion_model"][axis] <= 1.02 * row.after["floor"][axis], key
    kept = [r for r in demo.swing if r.sea_state >= 4 and r.record.motion is not None]
    assert kept, "no stored calibration at sea states 4-5 kept a motion term"
    for axis in (0, 1):
        assert rows["swing_table_5"].after["motion_model"][axis] < (
            0.97 * rows["swing_table_5"].after["floor"][axis]
        )


def test_another_seed_changes_every_number(
    demo: DemoResult, cli_run: tuple[Path, dict[str, Any]]
) -> None:
    _, document = cli_run
    other = {r["key"]: r for r in document["table_1"]}
    for row in demo.rows:
        theirs = other[row.key]
        assert theirs["rms_before_arcsec"]["azimuth"] != row.before[0], row.key
        assert theirs["rms_before_arcsec"]["elevation"] != row.before[1], row.key
        for name, (a, e) in row.after.items():
            assert theirs["rms_after_arcsec"][name]["azimuth"] != a, (row.key, name)
            assert theirs["rms_after_arcsec"][name]["elevation"] != e, (row.key, name)
    assert document["pre_mission"]["decision"] in ("accepted", "blended")


def test_cli_replaces_an_earlier_output_and_writes_json(
    cli_run: tuple[Path, dict[str, Any]],
) -> None:
    out, document = cli_run
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([MARKER, "regression.db", "report.json", "report.txt"]), names
    assert json.loads((out / "report.json").read_text(encoding="utf-8")) == document
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".out.demo-")]


def test_plots_exist_and_are_not_trivial(demo: DemoResult) -> None:
    names = sorted(p.name for p in demo.plots)
    assert names == [
        "fig1_partials_AE.png",
        "fig2_partials_RP.png",
        "fig5_swing_table_residuals.png",
        "fig6_mission_residuals.png",
        "ks_extrapolation.png",
    ]
    for path in demo.plots:
        assert 20_000 < path.stat().st_size < 3_000_000, path
        image = imread(path)
        height, width = image.shape[:2]
        assert height >= 400 and width >= 800, (path, image.shape)
        rgb = image[..., :3].reshape(-1, 3)
        assert float(rgb.std()) > 0.05, path
        packed = np.round(rgb * 255).astype(np.int64) @ np.array([65536, 256, 1])
        assert np.unique(packed).size > 100, path


@pytest.mark.parametrize("kind", ["non_empty", "file", "force_on_foreign"])
def test_existing_output_is_refused_and_left_alone(
    tmp_path: Path, kind: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    if kind == "file":
        out.write_text("mine\n", encoding="utf-8")
    else:
        out.mkdir()
        (out / "mine.txt").write_text("mine\n", encoding="utf-8")
    before = sorted(p.name for p in tmp_path.rglob("*"))
    argv = ["demo", "--quick", "--out", str(out), "--quiet"]
    if kind == "force_on_foreign":
        argv.append("--force")
    assert main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith("theodolite-comp demo: --out") and err.count("\n") == 1, err
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


def test_a_failure_midway_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = [0]
    real = run_swing_table

    def failing(*args: Any, **kwargs: Any) -> Any:
        calls[0] += 1
        if calls[0] == 2:
            raise TheodoliteCompError("simulated failure")
        return real(*args, **kwargs)

    monkeypatch.setattr(demo_pipeline, "run_swing_table", failing)
    with pytest.raises(TheodoliteCompError, match="simulated failure"):
        run_demo(OPTIONS.replace(swing_duration_s=200.0), tmp_path / "out")
    assert list(tmp_path.iterdir()) == []


def _premission_again(demo: DemoResult, tmp_path: Path, **changes: Any) -> PreMissionResult:
    """The pre-mission step alone, against the demo's swing-table results."""
    (tmp_path / "bags").mkdir()
    options = OPTIONS.replace(**changes)
    with RegressionDatabase("sqlite://") as db:
        for run in demo.swing:
            db.store(run.record, campaign="swing", run=run.run.name)
        if options.warm_up_s == OPTIONS.warm_up_s:  # same recording: reuse it
            return calibrate(options, demo.pre_mission.run, db)
        return run_pre_mission(options, 99, tmp_path / "bags", db)


def test_premission_retries_while_the_attitude_system_settles(
    demo: DemoResult, tmp_path: Path
) -> None:
    # Observing right after power-on: the settling term (12″ in heading, τ = 600 s) makes
    # the first attempt disagree with the extrapolation; a later one agrees.
    pre = _premission_again(demo, tmp_path, warm_up_s=0.0)
    decisions = [r.decision for r in pre.machine.records]
    assert (
        decisions[0] == "failed" and "disagrees with the extrapolation" in pre.machine.failures[0]
    )
    assert pre.decision == "accepted" and decisions[-1] == "accepted", pre.machine.message


def test_premission_blends_when_no_attempt_agrees(demo: DemoResult, tmp_path: Path) -> None:
    pre = _premission_again(demo, tmp_path, tolerance_arcsec=0.01)
    assert pre.decision == "blended", pre.machine.message
    assert len(pre.machine.failures) == OPTIONS.max_attempts
    # Eq. 15: 0.8·fj (the last regression) + 0.2·wt (its extrapolation).
    fj = pre.machine.records[-2]
    wt = pre.extrapolations[-1].value
    assert wt is not None and pre.outcome is not None
    for axis in ("roll", "pitch", "heading"):
        expected = 0.8 * getattr(fj, f"err_{axis}") + 0.2 * getattr(wt.errors, axis)
        assert getattr(pre.outcome, f"err_{axis}") == pytest.approx(expected, abs=1e-12)


def test_unplanned_layout_is_refused_by_the_paper_and_calibrated_by_auto(demo: DemoResult) -> None:
    coastal = demo.coastal
    results = coastal.results
    assert results["segmented"].calibration is None
    assert "segments" in results["segmented"].refusal
    auto = results["auto"]
    assert auto.calibration is not None and auto.estimator != "segmented"
    cal = auto.calibration
    # Independently of the tool: the recording's true mean error, from the simulator.
    th = coastal.run.scenario.theodolite
    truth = np.array([th.err_roll.mean(), th.err_pitch.mean(), th.err_heading.mean()])
    got = np.array([cal.err_roll, cal.err_pitch, cal.err_heading])
    assert np.all(np.abs(to_arcsec(got - truth)) <= 1.5)
    # The mission compensated with it reaches the floor, computed here from the scenario.
    mission = coastal.mission.scenario
    floor = tuple(
        _rms(x)
        for x in _independent_residuals(
            mission,
            (
                float(mission.theodolite.err_roll.mean()),
                float(mission.theodolite.err_pitch.mean()),
                float(mission.theodolite.err_heading.mean()),
            ),
        )
    )
    after = auto.after.rms_arcsec
    for axis, a, f in zip("AE", after, floor, strict=True):
        assert a <= 1.05 * f, f"{axis}: {a:.2f}″ vs floor {f:.2f}″"
    assert "5. Unplanned target layout" in demo.text and "refused: Eq. 8 segments" in demo.text
    stored = demo.document["coastal"]["record"]
    assert stored["estimator"] == auto.estimator and stored["covariance"] is not None


def test_late_attitude_stamps_are_estimated_and_reach_the_synchronised_floor(
    demo: DemoResult,
) -> None:
    clock = demo.clock_offset
    # The simulator's truth: the theodolite's clock ahead by -clock_offset_s.
    true_offset = -clock.run.scenario.config.clock_offset_s
    assert true_offset == pytest.approx(0.005)
    estimated = clock.estimated.outcome
    assert estimated is not None, clock.estimated.refusal
    assert estimated.result.time_offset_status == "estimated"
    assert abs(estimated.time_offset - true_offset) <= 0.2e-3
    assert estimated.result.time_offset_stddev < 0.1e-3
    ignored = clock.ignored.outcome
    assert ignored is not None and ignored.result.time_offset_status == "not estimated"
    # The floor, computed here: the true mean error taken off at the true epochs.
    mission = clock.mission.scenario
    th = mission.theodolite
    mean_error = (
        float(th.err_roll.mean()),
        float(th.err_pitch.mean()),
        float(th.err_heading.mean()),
    )
    floor = [_rms(x) for x in _independent_residuals(mission, mean_error, true_epochs=True)]
    after = clock.estimated.after.rms_arcsec
    for axis, a, f in zip("AE", after, floor, strict=True):
        assert a <= 1.05 * f, f"{axis}: {a:.2f}″ vs synchronised floor {f:.2f}″"
    # Ignoring a 5 ms offset on a moving ship costs at least half as much again.
    assert max(r / f for r, f in zip(clock.ignored.after.rms_arcsec, floor, strict=True)) >= 1.5
    assert "6. Clock offset" in demo.text and "offset estimated" in demo.text
    document = demo.document["clock_offset"]
    assert document["true_s"] == pytest.approx(true_offset)


def test_a_flexure_whose_phase_changed_is_measured_in_the_mission(demo: DemoResult) -> None:
    """Step 7 (METHOD.md §10): the calibration's terms hurt; the mission's own help."""
    flex = demo.flexure
    assert flex.phases_deg == (30.0, 150.0)
    mission = flex.mission.scenario
    th = mission.theodolite
    mean_error = (
        float(th.err_roll.mean()),
        float(th.err_pitch.mean()),
        float(th.err_heading.mean()),
    )
    floor = [_rms(x) for x in _independent_residuals(mission, mean_error)]
    assert flex.floor.rms_arcsec == pytest.approx(floor, rel=0.02)
    terms, own = flex.terms.rms_arcsec, flex.in_mission.rms_arcsec
    # The case the step is about: the calibration's relation did not carry over.
    assert terms[0] >= 1.2 * floor[0], (terms, floor)
    assert own[0] <= 0.8 * floor[0] and own[1] <= 1.0 * floor[1], (own, floor)
    assert flex.report.estimate.status == "in-mission"
    assert "heading:roll" in flex.report.estimate.freed
    assert "7. A flexure error whose phase to the roll changed" in demo.text
    document = demo.document["flexure"]
    assert document["rms_after_arcsec"]["in_mission"] == pytest.approx(list(own))
    assert document["in_mission"]["status"] == "in-mission"
