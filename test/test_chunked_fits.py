"""`regress` in chunks equals `regress` on the whole series (issue 25).

The joint robust fit, the motion-term selection's design and the outlier search
go through the observations a chunk at a time (``CHUNK_SAMPLES``, made small
here so that every fit takes many chunks, their edges inside the standard
errors' blocks); the whole-series computations they replace are kept
(``whole_series=True``: scipy's trf on the whole Jacobian, the whole weighted
design, ``np.linalg.lstsq`` of the whole stack) and are the reference here,
never the chunked code's own output. Tolerances (docs/offline_tools.md,
"Benchmark"): the estimates, τ and the motion coefficients within
``ESTIMATE_TOLERANCE`` of their standard errors (the two solvers stop at their
own convergence tests: the chunked Gauss-Newton at steps of 1e-9″, scipy's trf
at its ftol/xtol of 1e-8), the covariance within ``COVARIANCE_TOLERANCE`` of
``σ_i·σ_j``; the same estimator, terms, verdicts, outliers and sample counts.
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from motion_scenarios import error_model
from scenario_series import ScenarioInputs, scenario_inputs

from theodolite_comp.array_spool import ArraySpool
from theodolite_comp.commands import regress as regress_command
from theodolite_comp.method import estimator_choice, residuals
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.covariance import StackedFactor, singular_values
from theodolite_comp.method.error_terms import ErrorTerms
from theodolite_comp.method.joint_regression import RobustFitOptions, joint_robust_fit
from theodolite_comp.method.motion_selection import select_motion_terms
from theodolite_comp.method.outliers import measurement_outliers
from theodolite_comp.method.residuals import time_blocks
from theodolite_comp.procedure import calibration
from theodolite_comp.procedure.calibration import RegressionOutcome, motion_options, regress
from theodolite_comp.procedure.observations import observation_chunks, station_track
from theodolite_comp.simulation import simulate

#: Largest difference of an estimate (constant, τ, motion coefficient), in its σ.
ESTIMATE_TOLERANCE = 1e-3
#: Largest difference of a covariance entry, relative to σ_i·σ_j.
COVARIANCE_TOLERANCE = 1e-5
#: Chunks of this many observations (a prime: no edge falls on a block's).
SMALL_CHUNK = 251


def _wrong_measurements(run: ScenarioInputs, count: int) -> ScenarioInputs:
    """The run with ``count`` measurements of cooperative targets turned by 180° in azimuth."""
    th = run.theodolite
    known = np.flatnonzero(th.target_id != "")
    picked = known[np.linspace(0, known.size - 1, count + 2).astype(int)[1:-1]]
    a = th.azimuth.copy()
    a[picked] = (a[picked] + math.pi) % (2.0 * math.pi)
    return replace(run, theodolite=replace(th, azimuth=a))


SCENARIOS: dict[str, dict[str, Any]] = {
    "clean": {"sea_state": 3},
    "outliers": {"sea_state": 3},
    "clock offset": {"sea_state": 5, "clock_offset_s": 0.004},
    "motion terms": {"sea_state": 4, "errors": error_model("rate")},
    "sea state 1": {"sea_state": 1},
    "coastal (joint)": {"sea_state": 2, "layout": "coastal"},
}


@functools.cache
def _run(name: str) -> ScenarioInputs:
    run = scenario_inputs(
        simulate(kind="pre_mission", duration_s=400.0, seed=11, **SCENARIOS[name])
    )
    return _wrong_measurements(run, 5) if name == "outliers" else run


@pytest.fixture
def small_chunks(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(residuals, "CHUNK_SAMPLES", SMALL_CHUNK)


def _whole_series_regress(run: ScenarioInputs, monkeypatch: pytest.MonkeyPatch) -> Any:
    """`regress` with every chunked computation replaced by its whole-series one."""
    with monkeypatch.context() as m:
        for module, name, function in (
            (estimator_choice, "joint_robust_fit", joint_robust_fit),
            (estimator_choice, "select_motion_terms", select_motion_terms),
            (calibration, "measurement_outliers", measurement_outliers),
        ):
            m.setattr(module, name, functools.partial(function, whole_series=True))
        return regress(run.observations(), run.settings, run.gps_epochs())


def _assert_close(got: RegressionOutcome, want: RegressionOutcome, case: str) -> None:
    g, w = got.result, want.result
    assert g.sources == w.sources, case
    assert g.parameters == w.parameters, case
    assert g.n_samples == w.n_samples, case
    assert got.excluded == want.excluded, case
    assert g.motion_terms == w.motion_terms, case
    assert g.time_offset_status == w.time_offset_status, case
    sigma = np.sqrt(np.diag(w.covariance))
    values_w = [*w.errors.as_tuple(), *(w.motion.coefficients if w.motion else ())]
    values_g = [*g.errors.as_tuple(), *(g.motion.coefficients if g.motion else ())]
    sig = [*sigma[:3], *w.motion_sigmas]
    shifts = [abs(a - b) / s for a, b, s in zip(values_g, values_w, sig, strict=True)]
    assert max(shifts) <= ESTIMATE_TOLERANCE, f"{case}: shifts {shifts} σ"
    if math.isfinite(w.time_offset_stddev):
        tau_shift = abs(g.time_offset_estimate - w.time_offset_estimate) / w.time_offset_stddev
        assert tau_shift <= ESTIMATE_TOLERANCE, f"{case}: τ {tau_shift} σ"
    cov = np.abs(g.covariance - w.covariance) / np.outer(sigma, sigma)
    assert float(np.max(cov)) <= COVARIANCE_TOLERANCE, f"{case}: covariance {np.max(cov)}"
    assert abs(got.rms_azimuth_after - want.rms_azimuth_after) <= 1e-6 * ARCSEC, case
    assert abs(got.rms_elevation_after - want.rms_elevation_after) <= 1e-6 * ARCSEC, case


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_regress_in_chunks_equals_the_whole_series(
    name: str, small_chunks: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    run = _run(name)
    chunked = regress(run.observations(), run.settings, run.gps_epochs())
    whole = _whole_series_regress(run, monkeypatch)
    assert chunked.result.n_samples > 5 * SMALL_CHUNK  # many chunks
    joint = chunked.result.joint
    if joint is not None:
        assert joint.whole_series == "", joint.whole_series
        assert "chunked Gauss-Newton" in joint.message
    assert whole.result.joint is None or whole.result.joint.whole_series
    _assert_close(chunked, whole, name)
    if name == "outliers":
        assert sum(v for k, v in chunked.excluded.items() if "outlier" in k) == 5
    if name == "motion terms":
        assert chunked.result.motion_terms, "the scenario's terms were not kept"
    if name == "coastal (joint)":
        assert "joint" in chunked.result.sources


def test_outliers_in_chunks_are_the_whole_series_ones(small_chunks: None) -> None:
    run = _run("outliers")
    found = run.observations()
    assert found.observations is not None
    whole = measurement_outliers(found.observations, found.target_id, whole_series=True)
    chunked = measurement_outliers(found.observations, found.target_id)
    assert whole.count == 5
    assert np.array_equal(chunked.outlier, whole.outlier)
    assert chunked.largest_sigma == pytest.approx(whole.largest_sigma, rel=1e-9)


def _observations(name: str) -> tuple[ScenarioInputs, residuals.Observations, Any]:
    """A scenario, its observations and their blocks of ``error_block_s``."""
    run = _run(name)
    obs = run.observations().observations
    assert obs is not None
    return run, obs, time_blocks(obs, run.settings.error_block_s)


@pytest.mark.parametrize("tau", [True, False])
def test_the_selection_in_chunks_gives_the_whole_designs_verdicts(
    tau: bool, small_chunks: None
) -> None:
    run, obs, blocks = _observations("motion terms")
    options = motion_options(run.settings)
    assert options is not None
    whole = select_motion_terms(obs, options, time_offset=tau, blocks=blocks, whole_series=True)
    chunked = select_motion_terms(obs, options, time_offset=tau, blocks=blocks)
    assert whole.terms and chunked.terms == whole.terms
    assert chunked.cv_rms == pytest.approx(whole.cv_rms, rel=1e-12)
    for a, b in zip(chunked.verdicts, whole.verdicts, strict=True):
        assert (a.term, a.kept, a.reason) == (b.term, b.kept, b.reason)
        if math.isfinite(b.sigma):
            assert abs(a.coefficient - b.coefficient) <= 1e-9 * b.sigma, a.term
            assert a.sigma == pytest.approx(b.sigma, rel=1e-9), a.term


def test_a_minimum_at_a_bound_is_left_to_the_whole_series_solver(small_chunks: None) -> None:
    _, obs, blocks = _observations("clean")
    # Bounds far inside the true errors (some 10-40″): the minimum is on them.
    tight = RobustFitOptions(bounds=(0.5 * ARCSEC, 0.5 * ARCSEC, 0.5 * ARCSEC), bound_factor=1.0)
    got = joint_robust_fit(obs, tight, blocks=blocks)
    want = joint_robust_fit(obs, tight, blocks=blocks, whole_series=True)
    assert "bound" in got.whole_series
    assert any(got.at_bound)
    assert got.values == want.values
    assert np.array_equal(got.covariance, want.covariance)


@pytest.mark.parametrize("terms", [ErrorTerms(), ErrorTerms(time_offset=True)])
def test_the_joint_fit_in_chunks_equals_scipys_on_the_whole_series(
    terms: ErrorTerms, small_chunks: None
) -> None:
    _, obs, by_time = _observations("clock offset")
    for blocks in (by_time, None):
        got = joint_robust_fit(obs, blocks=blocks, terms=terms)
        want = joint_robust_fit(obs, blocks=blocks, terms=terms, whole_series=True)
        sigma = np.sqrt(np.diag(want.covariance))
        shifts = np.abs(np.array(got.values) - np.array(want.values)) / sigma
        assert float(np.max(shifts)) <= ESTIMATE_TOLERANCE, shifts
        cov = np.abs(got.covariance - want.covariance) / np.outer(sigma, sigma)
        assert float(np.max(cov)) <= COVARIANCE_TOLERANCE
        assert got.n_blocks == want.n_blocks
        assert got.condition_number == pytest.approx(want.condition_number, rel=1e-9)
        assert got.rms_residual_azimuth == pytest.approx(want.rms_residual_azimuth, rel=1e-9)


@pytest.mark.parametrize("rank", [4, 3])
def test_stacked_factor_gives_lstsq_and_the_singular_values(rank: int) -> None:
    rng = np.random.default_rng(rank)
    x = rng.normal(size=(5000, 4)) * np.array([1.0, 1e3, 1e-3, 1.0])
    if rank < 4:
        x[:, 3] = 2.0 * x[:, 0] - x[:, 1]  # dependent columns
    y = rng.normal(size=5000)
    stack = StackedFactor(5)
    for start in range(0, 5000, 613):
        stack.add(np.column_stack((x[start : start + 613], y[start : start + 613])))
    s_whole = singular_values(x)
    s_stack = singular_values(stack.r[:4, :4])
    assert s_stack == pytest.approx(s_whole, rel=1e-10, abs=1e-12 * s_whole[0])
    if rank == 4:
        want = np.linalg.lstsq(x, y, rcond=None)[0]
        assert stack.solve() == pytest.approx(want, rel=1e-9)


@pytest.mark.parametrize("name", ["clean", "clock offset"])
def test_observations_made_in_chunks_are_the_whole_series_ones(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    run = _run(name)
    monkeypatch.setattr(residuals, "CHUNK_SAMPLES", 10**9)  # one chunk: the whole series
    whole = run.observations()
    monkeypatch.setattr(residuals, "CHUNK_SAMPLES", SMALL_CHUNK)
    chunked = run.observations()
    assert whole.observations is not None and chunked.observations is not None
    assert chunked.observations.n_samples > 5 * SMALL_CHUNK
    assert np.array_equal(chunked.index, whole.index)
    assert chunked.excluded == whole.excluded
    assert np.array_equal(chunked.target_id, whole.target_id)
    w, c = whole.observations, chunked.observations
    pairs = [(getattr(c, k), getattr(w, k)) for k in ("A", "E", "R", "P", "H", "err_a", "err_e")]
    pairs += [(getattr(c.partials, k), getattr(w.partials, k)) for k in ("dar", "dap", "der")]
    assert c.rates is not None and w.rates is not None
    pairs += list(zip(c.rates, w.rates, strict=True))
    assert c.t is not None and w.t is not None
    pairs.append((c.t, w.t))
    assert chunked.station is not None and whole.station is not None
    pairs += [(np.asarray(chunked.station.lat), np.asarray(whole.station.lat))]
    for got, want in pairs:
        # elementwise: the same bits but for an ulp where numpy's vector loops round apart
        np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-15)


def test_observations_kept_in_a_spool_are_those_made_in_memory(
    small_chunks: None, tmp_path: Path
) -> None:
    """`regress` spools the observations' chunks as they are made and reads them back
    once the bag's series are let go (issue 25): every field, the same bits."""
    run = _run("clock offset")
    kept = run.observations()
    track = station_track(run.gps1, run.gps2, run.attitude, run.settings)
    made = observation_chunks(run.theodolite, run.attitude, track, run.settings)
    with ArraySpool(tmp_path) as spool:
        spooled = regress_command._spooled(made.chunks, spool)
        assert len(spool) > 5  # every chunk written before any is read back
        back = made.joined(spooled)
    assert back.observations is not None and kept.observations is not None
    assert back.excluded == kept.excluded and back.samples_excluded == kept.samples_excluded
    assert np.array_equal(back.index, kept.index)
    assert np.array_equal(back.target_id, kept.target_id)
    got, want = back.observations.fields(), kept.observations.fields()
    assert got.keys() == want.keys()
    for name, value in want.items():
        same = got[name]
        assert value is not None and same is not None and np.array_equal(same, value), name
    assert back.station is not None and kept.station is not None
    for a, b in zip(back.station, kept.station, strict=True):
        assert np.array_equal(np.asarray(a), np.asarray(b))


def _attitude_with_gaps_and_exclusions() -> Any:
    """A long-ish attitude record (heading across north, a gap, excluded samples)."""
    from theodolite_comp.procedure.series import sorted_attitude_series

    rng = np.random.default_rng(25)
    n = 20 * SMALL_CHUNK
    stamps = np.cumsum(rng.integers(9_000_000, 11_000_000, n)).astype(np.int64)
    stamps[n // 2 :] += 2_000_000_000  # a 2 s gap, beyond the interpolation's limit
    roll = 0.1 * np.sin(np.arange(n) / 50.0)
    pitch = 0.05 * np.cos(np.arange(n) / 70.0)
    heading = np.mod(6.2 + np.arange(n) * 2e-3, 2 * np.pi)  # across north
    roll[[7, 3 * SMALL_CHUNK]] = np.nan  # excluded by the sample rule
    return sorted_attitude_series(stamps, roll, pitch, heading, "attitude")


def test_attitude_interpolated_in_chunks_is_the_whole_records(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """`attitude_at` on a long record takes each chunk of epochs from the slice of the
    record about it, the record's unwrap made once (issue 25): the same bits and masks as
    at once, also across a gap, beside excluded samples and outside the record."""
    from theodolite_comp.procedure.observations import attitude_at, with_unwrapped_record

    attitude = _attitude_with_gaps_and_exclusions()
    assert len(attitude.excluded) == 2
    rng = np.random.default_rng(3)
    first, last = int(attitude.stamp_ns[0]), int(attitude.stamp_ns[-1])
    epochs = rng.integers(first - 10**9, last + 10**9, 7 * SMALL_CHUNK).astype(np.int64)
    epochs[:5] = attitude.stamp_ns[:5]  # on samples, the excluded one's neighbours
    monkeypatch.setattr(residuals, "CHUNK_SAMPLES", 10**9)
    whole, whole_ok = attitude_at(attitude, epochs, first)
    monkeypatch.setattr(residuals, "CHUNK_SAMPLES", SMALL_CHUNK)
    for series in (attitude, with_unwrapped_record(attitude)):
        got, ok = attitude_at(series, epochs, first)
        assert np.array_equal(ok, whole_ok)
        assert 0 < np.count_nonzero(ok) < ok.size
        for axis in ("roll", "pitch", "heading"):
            assert np.array_equal(getattr(got, axis), getattr(whole, axis), equal_nan=True)


def test_the_records_unwrap_and_grid_in_chunks_are_the_whole_records(small_chunks: None) -> None:
    from theodolite_comp.method.attitude import DerivativeGrid
    from theodolite_comp.procedure import observations

    attitude = _attitude_with_gaps_and_exclusions()
    record = observations.with_unwrapped_record(attitude).record
    assert record is not None
    assert np.array_equal(record.heading_unwrapped, np.unwrap(attitude.heading))
    assert record.roll_unwrapped is attitude.roll  # no bit changed: no copy
    origin = int(attitude.stamp_ns[0])
    want = DerivativeGrid.of(observations.seconds(attitude.stamp_ns, origin))
    assert observations._record_grid(attitude.stamp_ns, origin) == want


def test_stamps_counted_in_parts_are_counted_as_one(monkeypatch: pytest.MonkeyPatch) -> None:
    from theodolite_comp.procedure import stamp_range

    rng = np.random.default_rng(4)
    stamps = np.sort(rng.integers(0, 3600 * 10**9, 50_000)).astype(np.int64)
    stamps[:3] = [-(10**15), 10**15, 7]  # far ones
    whole = stamp_range.StampCounts()
    whole.add(stamps)
    monkeypatch.setattr(stamp_range, "COUNTED_AT_ONCE", 997)
    parts = stamp_range.StampCounts.of(stamps)
    for name in ("quanta", "counts", "first_ns", "last_ns"):
        assert np.array_equal(getattr(parts, name), getattr(whole, name)), name
    assert parts.range() == whole.range()
