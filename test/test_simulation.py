"""The scenario simulator: residuals from injected errors (Eq. 6), sea states, GPS, bad input."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC, angle_difference
from theodolite_comp.method.attitude import Attitude, interpolate_attitude
from theodolite_comp.method.frames import deck_to_station
from theodolite_comp.method.geodesy import (
    Geodetic,
    geodetic_to_ecef,
    geodetic_to_enu,
    station_position,
)
from theodolite_comp.method.partials import attitude_partials
from theodolite_comp.method.sea_state import estimate_sea_state
from theodolite_comp.simulation.error_model import BOUNDS, ErrorModel
from theodolite_comp.simulation.scenario import Rates, Scenario, ScenarioConfig, simulate
from theodolite_comp.simulation.sea_states import (
    GRAVITY,
    SEA_STATE_TABLE,
    motion_spec,
    sea_state_row,
)

KINDS = ("swing_table", "pre_mission", "mission")
MAX_BIAS = (24.0 * ARCSEC, -24.0 * ARCSEC, 72.0 * ARCSEC)


def _published_at_theodolite(s: Scenario) -> Attitude:
    """The published attitude interpolated to each theodolite stamp (what a user does)."""
    a, th = s.attitude, s.theodolite
    t0 = int(a.stamp_ns[0])
    att = interpolate_attitude(
        (th.stamp_ns - t0) * 1e-9, (a.stamp_ns - t0) * 1e-9, a.roll, a.pitch, a.heading
    )
    assert att.valid.all()
    return att


def _residuals(s: Scenario, att: Attitude) -> tuple[np.ndarray, np.ndarray]:
    th = s.theodolite
    ca, ce = deck_to_station(th.azimuth, th.elevation, att.roll, att.pitch, att.heading)
    return angle_difference(ca, th.ca_true), ce - th.ce_true


@pytest.mark.parametrize("kind", KINDS)
def test_zero_errors_give_zero_residuals(kind: str) -> None:
    quiet = simulate(
        kind=kind, sea_state=5, duration_s=120.0, noise=False, errors=ErrorModel.zero()
    )
    err_a, err_e = _residuals(quiet, _published_at_theodolite(quiet))
    assert len(quiet.theodolite) > 500
    assert np.abs(err_a).max() < 1e-9 * ARCSEC * 1e3  # 1e-6″: rounding only
    assert np.abs(err_e).max() < 1e-9 * ARCSEC * 1e3
    # With the theodolite's 2″ noise on, the residuals are that noise and nothing more.
    noisy = simulate(kind=kind, sea_state=5, duration_s=120.0, errors=ErrorModel.zero())
    err_a, err_e = _residuals(noisy, _published_at_theodolite(noisy))
    sigma = noisy.config.theodolite_noise
    for r in (err_a, err_e):
        assert abs(float(np.mean(r))) < 0.3 * ARCSEC
        assert 0.7 * sigma < float(np.std(r)) < 1.6 * sigma


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("sea_state", [1, 5])
def test_residuals_follow_eq6_from_the_injected_bias(kind: str, sea_state: int) -> None:
    s = simulate(
        kind=kind,
        sea_state=sea_state,
        duration_s=200.0,
        noise=False,
        errors=ErrorModel.constant(MAX_BIAS),
    )
    att = _published_at_theodolite(s)
    # The published attitude is exactly true + bias at every sample.
    np.testing.assert_allclose(s.attitude.roll - s.attitude.true_roll, MAX_BIAS[0], atol=1e-15)
    np.testing.assert_allclose(
        angle_difference(s.attitude.heading, s.attitude.true_heading), MAX_BIAS[2], atol=1e-14
    )
    err_a, err_e = _residuals(s, att)
    th = s.theodolite
    p = attitude_partials(th.azimuth, th.elevation, att.roll, att.pitch)
    r, pt, h = MAX_BIAS
    # Eq. 6, computed here from the partials, not by the simulator.
    assert np.abs(err_a - (p.dar * r + p.dap * pt + h)).max() < 0.05 * ARCSEC
    assert np.abs(err_e - (p.der * r + p.dep * pt)).max() < 0.05 * ARCSEC
    # And the residuals are not trivially small: the bias shows through.
    assert np.abs(err_a).max() > 50.0 * ARCSEC


def test_truth_errors_at_theodolite_epochs_match_published_attitude() -> None:
    s = simulate(duration_s=120.0, noise=False)  # the full default model: bias, settling, periodic
    att = _published_at_theodolite(s)
    m = s.theodolite.measured_attitude
    np.testing.assert_allclose(att.roll, m.roll, atol=1e-12)
    np.testing.assert_allclose(att.pitch, m.pitch, atol=1e-12)
    np.testing.assert_allclose(angle_difference(att.heading, m.heading), 0.0, atol=1e-12)


def test_error_model_bounds_settling_and_periodic_growth() -> None:
    model = ErrorModel()
    for ks in (0.0, 1.0, 3.0, 6.0, 50.0):
        assert np.all(np.abs(model.constant_bias(ks)) <= np.array(BOUNDS) + 1e-18)
    for seed in range(20):
        drawn = ErrorModel.random(np.random.default_rng(seed))
        worst = np.abs(drawn.constant_bias(6.0)) + np.abs(drawn.settling_bias(np.zeros(1), 0.0)[0])
        assert np.all(worst <= np.array(BOUNDS))
    early = simulate(duration_s=60.0, noise=False, power_on_s=0.0)
    late = simulate(duration_s=60.0, noise=False, power_on_s=3600.0)
    assert early.truth.settling_bias_start == pytest.approx(model.settling)
    assert np.abs(late.truth.settling_bias_start).max() < 0.01 * np.abs(model.settling).max()
    # Fig. 4: the periodic part (error minus its constant and settling parts) grows with sea state.
    spread = []
    for sea_state in (1, 3, 5):
        s = simulate(sea_state=sea_state, duration_s=120.0, noise=False, power_on_s=1e6)
        periodic = s.attitude.err_roll - s.truth.constant_bias[0]
        spread.append(float(np.std(periodic)))
        assert abs(float(np.mean(periodic))) < 0.2 * ARCSEC  # zero-mean over whole swings
    assert spread[0] < spread[1] < spread[2]
    assert spread[2] > 1.0 * ARCSEC


def test_sea_state_table_is_the_cited_one() -> None:
    # Bales (1983) North Atlantic: mean H1/3 and most probable modal period; WMO ranges.
    expected = {
        1: ((0.0, 0.1), 0.05, 7.5),
        2: ((0.1, 0.5), 0.3, 7.5),
        3: ((0.5, 1.25), 0.88, 7.5),
        4: ((1.25, 2.5), 1.88, 8.8),
        5: ((2.5, 4.0), 3.25, 9.7),
    }
    for code, (wmo, height, period) in expected.items():
        row = SEA_STATE_TABLE[code]
        assert (row.wave_height_range_m, row.significant_wave_height_m, row.modal_period_s) == (
            wmo,
            height,
            period,
        )
        assert wmo[0] <= height <= wmo[1]
        spec = motion_spec(code)
        slope = 2.0 * math.pi**2 * height / (GRAVITY * period**2)
        assert spec.roll_amplitude == pytest.approx(slope)  # roll gain 1.0 (assumed)
        assert spec.pitch_amplitude == pytest.approx(0.5 * slope)  # pitch gain 0.5 (assumed)
        assert spec.roll[0].period_s == 10.0 and spec.pitch[0].period_s == period
    assert SEA_STATE_TABLE[1].periods_assumed and not SEA_STATE_TABLE[2].periods_assumed
    assert math.degrees(motion_spec(5).roll_amplitude) == pytest.approx(3.98, abs=0.01)


def test_ks_of_the_simulated_motion_increases_with_sea_state() -> None:
    ks = []
    for sea_state in (1, 2, 3, 4, 5):
        s = simulate(
            kind="swing_table",
            sea_state=sea_state,
            duration_s=300.0,
            rates=Rates(attitude=10.0, gps=1.0, theodolite=1.0),
            seed=7,
        )
        # Ks of the published (measured) attitude, as the pipeline will compute it.
        a = s.attitude
        est = estimate_sea_state((a.stamp_ns - a.stamp_ns[0]) * 1e-9, a.roll, a.pitch)
        assert est.ks == pytest.approx(s.truth.ks, rel=0.01, abs=0.005)
        assert s.truth.ks == pytest.approx(s.spec.nominal_ks, rel=0.12)
        assert est.period_s == pytest.approx(10.0, rel=0.05)  # the natural roll period dominates
        assert math.degrees(float(np.ptp(a.true_roll)) / 2) == pytest.approx(
            math.degrees(s.spec.roll_amplitude), rel=0.12
        )
        ks.append(s.truth.ks)
    assert all(a < b for a, b in itertools.pairwise(ks)), ks


def test_gps_antennas_reproduce_the_station_through_eq10_11() -> None:
    s = simulate(kind="mission", sea_state=4, duration_s=60.0, noise=False)
    a = s.attitude
    every = slice(None, None, round(s.config.rates.attitude / s.config.rates.gps))
    true_att = Attitude(a.true_roll[every], a.true_pitch[every], a.true_heading[every])
    station = geodetic_to_ecef(
        Geodetic(
            np.radians(s.truth.station_latitude_deg[every]),
            np.radians(s.truth.station_longitude_deg[every]),
            s.truth.station_height_m[every],
        )
    )
    for fix in (s.gps1, s.gps2):
        np.testing.assert_array_equal(fix.stamp_ns, s.attitude.stamp_ns[every])
        antenna = Geodetic(
            np.radians(fix.latitude_deg), np.radians(fix.longitude_deg), fix.altitude_m
        )
        assert np.abs(station_position(antenna, true_att, fix.lever_arm) - station).max() < 1e-6
    # The two antennas are 30 m apart, as the lever arms say (to 0.1 mm: Eq. 10-11 take the
    # local frame at each antenna, which bends a rigid baseline by ~20 µm).
    e1, e2 = (
        geodetic_to_ecef(
            Geodetic(np.radians(f.latitude_deg), np.radians(f.longitude_deg), f.altitude_m)
        )
        for f in (s.gps1, s.gps2)
    )
    baseline = np.linalg.norm(np.subtract(s.gps1.lever_arm, s.gps2.lever_arm))
    np.testing.assert_allclose(np.linalg.norm(e1 - e2, axis=-1), baseline, atol=1e-4)
    # Underway: the ship covers speed x duration (the first turn comes after 600 s).
    lat, lon = np.radians(s.truth.station_latitude_deg), np.radians(s.truth.station_longitude_deg)
    moved = geodetic_to_enu(Geodetic(lat[-1], lon[-1], 0.0), Geodetic(lat[0], lon[0], 0.0))
    assert np.linalg.norm(moved[:2]) == pytest.approx(5.0 * 60.0, rel=0.01)
    # With noise: differential GPS of about 5 cm per axis, the covariance says so.
    noisy = simulate(kind="mission", sea_state=4, duration_s=120.0).gps1
    enu = geodetic_to_enu(
        Geodetic(np.radians(noisy.latitude_deg), np.radians(noisy.longitude_deg), noisy.altitude_m),
        Geodetic(
            np.radians(noisy.true_latitude_deg),
            np.radians(noisy.true_longitude_deg),
            noisy.true_altitude_m,
        ),
    )
    np.testing.assert_allclose(enu.std(axis=0), 0.05, rtol=0.15)
    np.testing.assert_allclose(noisy.covariance, np.diag([0.05**2] * 3).ravel())


def test_schedule_clock_offset_and_mission_target() -> None:
    s = simulate(duration_s=200.0, clock_offset_s=0.0125, noise=False)
    th = s.theodolite
    assert np.all(th.stamp_ns - th.true_time_ns == 12_500_000)
    ids, counts = np.unique(th.target_id, return_counts=True)
    assert set(ids) == {t.target_id for t in s.targets}
    assert counts.min() >= 20 * s.config.rates.theodolite  # one dwell each at least
    assert {t.segment for t in s.targets} == {"ErrP_A", "ErrR_A", "ErrP_E", "ErrR_E"}
    mission = simulate(kind="mission", duration_s=300.0)
    assert set(mission.theodolite.target_id.tolist()) == {""}
    gaps = np.diff(mission.theodolite.true_time_ns)
    assert int((gaps > 1e9).sum()) == mission.config.mission_segments - 1


def test_same_seed_same_scenario() -> None:
    a, b = simulate(duration_s=30.0, seed=5), simulate(duration_s=30.0, seed=5)
    c = simulate(duration_s=30.0, seed=6)
    np.testing.assert_array_equal(a.attitude.roll, b.attitude.roll)
    np.testing.assert_array_equal(a.theodolite.azimuth, b.theodolite.azimuth)
    np.testing.assert_array_equal(a.gps2.latitude_deg, b.gps2.latitude_deg)
    assert not np.array_equal(a.attitude.roll, c.attitude.roll)
    with pytest.raises(ValueError, match="read-only"):
        a.attitude.roll[0] = 0.0


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"sea_state": 0}, "sea_state"),
        ({"sea_state": 6}, "sea_state"),
        ({"sea_state": True}, "sea_state"),
        ({"sea_state": 2.5}, "sea_state"),
        ({"duration_s": -1.0}, "duration"),
        ({"duration_s": 0.0}, "duration"),
        ({"duration_s": math.nan}, "duration"),
        ({"power_on_s": -1.0}, "power_on"),
        ({"rates": "fast"}, "rates"),
        ({"kind": "dock"}, "kind"),
        ({"seed": -3}, "seed"),
        ({"dwell_s": 0.0}, "dwell"),
    ],
)
def test_bad_configuration_is_refused(changes: dict[str, object], match: str) -> None:
    with pytest.raises(InputError, match=match) as info:
        ScenarioConfig(**changes)  # type: ignore[arg-type]
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("field", ["attitude", "gps", "theodolite"])
@pytest.mark.parametrize("value", [-1.0, 0.0, math.inf])
def test_bad_rates_are_refused(field: str, value: float) -> None:
    with pytest.raises(InputError, match=f"{field} rate"):
        Rates(**{field: value})


def test_unknown_sea_state_row() -> None:
    for bad in (0, 6, -1, "3"):
        with pytest.raises(InputError, match="sea_state"):
            sea_state_row(bad)  # type: ignore[arg-type]
