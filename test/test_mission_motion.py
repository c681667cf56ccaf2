"""The in-mission estimate's method (method/mission_motion.py), on synthetic windows.

Every expectation is computed here independently: the direction change of a
displaced station by differencing the geometric direction, the windows' data made
from chosen coefficients (so the truth is known), sums and quadratic forms by loops.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.covariance import ParameterCovariance
from theodolite_comp.method.mission_motion import (
    IN_MISSION,
    PRIOR_CONFIRMED,
    PRIOR_IMPLAUSIBLE,
    PRIOR_LITTLE_MOTION,
    PRIOR_NOT_TRACKED,
    InMissionOptions,
    MissionEvidence,
    WindowSamples,
    estimate_terms,
    in_mission_terms,
    motion_delta,
    station_direction_change,
    term_prior,
    window_evidence,
)
from theodolite_comp.method.motion_terms import MotionModel

OPTIONS = InMissionOptions()
TERMS = ("heading:roll", "heading:roll_rate", "roll:roll", "pitch:pitch")
NOISE = 2.0 * ARCSEC


def _direction(position: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CA, CE of a target seen from a station (ENU, m), by plain geometry."""
    d = target - position
    return np.arctan2(d[..., 0], d[..., 1]), np.arctan2(d[..., 2], np.hypot(d[..., 0], d[..., 1]))


def test_station_direction_change_is_the_derivative_of_the_direction() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        r = rng.uniform(2e3, 3e4)
        ca, ce = rng.uniform(0, 2 * math.pi), rng.uniform(-0.2, 1.2)
        target = r * np.array(
            [math.sin(ca) * math.cos(ce), math.cos(ca) * math.cos(ce), math.sin(ce)]
        )
        d = rng.normal(0.0, 1.0, 3)
        a0, e0 = _direction(np.zeros(3), target)
        a1, e1 = _direction(d, target)
        g = station_direction_change(d[None, :], np.array([a0]), np.array([e0]))[0]
        da = (a1 - a0 + math.pi) % (2 * math.pi) - math.pi
        # First order in |d|/r: the remainder is of the order of (|d|/r)².
        assert g[0] / r == pytest.approx(da, abs=3 * (3.0 / r) ** 2)
        assert g[1] / r == pytest.approx(e1 - e0, abs=3 * (3.0 / r) ** 2)


def _window(
    rng: np.random.Generator,
    coefficients: np.ndarray,
    *,
    motion: float = 0.05,
    inverse_range: float = 1.0 / 15000.0,
    heave_m: float = 1.0,
    sway: float = 0.0,
    n: int = 200,
    phase: float | None = None,
    start_m: float = 0.0,
    speed_mps: float = 0.0,
    azimuth_rate: float = 1e-3,
    object_follows_ship: bool = True,
) -> WindowSamples:
    """A 20 s window of one object: a smooth track, the station's heave, the terms, noise.

    The angles are the geometric direction from the station to the object (``_direction``),
    the station heaving (and swaying a little) about a path that starts ``start_m`` east
    of the origin and runs east at ``speed_mps``; the object is at ``1/inverse_range`` on
    a smooth track about the ship's path (or about the origin: ``object_follows_ship``
    False). Columns: z_A = (1, 1, dAR, 0)·x and z_E = (0, 0, dER, dEP)·x for the terms of
    TERMS, x = (roll, roll rate, roll, pitch) of a swing at 10 s and 8 s.
    """
    t = np.linspace(0.0, 20.0, n, endpoint=False)
    ph = rng.uniform(0, 2 * math.pi) if phase is None else phase
    w = 2 * math.pi / 10.0
    roll = motion * np.sin(w * t + ph)
    roll_rate = motion * w * np.cos(w * t + ph)
    pitch = 0.5 * motion * np.sin(2 * math.pi / 8.0 * t + 2 * ph)
    x = np.stack([roll, roll_rate, roll, pitch], axis=-1)
    dar, der, dep = 0.2, -0.9, 0.4
    z = np.zeros((n, 2, 4))
    z[:, 0, 0], z[:, 0, 1], z[:, 0, 2] = roll, roll_rate, dar * roll
    z[:, 1, 2], z[:, 1, 3] = der * roll, dep * pitch
    heave = heave_m * np.sin(2 * math.pi / 9.0 * t + ph / 3)
    path = np.zeros((n, 3))
    path[:, 0] = start_m + speed_mps * t
    station = path + np.stack([0.05 * heave, np.zeros(n), heave], axis=-1)
    a, e = 1.0 + azimuth_rate * t + 1e-6 * t**2, 0.2 - 2e-4 * t
    r = 1.0 / inverse_range
    offset = r * np.stack([np.sin(a) * np.cos(e), np.cos(a) * np.cos(e), np.sin(e)], axis=-1)
    target = offset + (path if object_follows_ship else 0.0)
    y = np.stack(_direction(station, target), axis=-1)
    y[:, 0] = np.unwrap(y[:, 0])
    y += np.einsum("nak,k->na", z, coefficients)
    y += rng.normal(0.0, NOISE, (n, 2))
    if sway:
        y[:, 0] += sway * np.sin(2 * math.pi / 12.0 * t + rng.uniform(0, 2 * math.pi))
    return WindowSamples(t, y, z, station, x)


def _evidence(windows: list[WindowSamples]) -> MissionEvidence:
    total = MissionEvidence.none(len(TERMS))
    for w in windows:
        found = window_evidence(w, OPTIONS, (NOISE, NOISE))
        assert found.evidence is not None, found.reason
        total = total.plus(found.evidence)
    return total


def _prior(coefficients: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)) -> object:
    motion = MotionModel(TERMS, coefficients, (0.0,) * 4, (0.0, 0.0)) if any(coefficients) else None
    return term_prior(TERMS, motion, None, OPTIONS)


def test_the_terms_are_recovered_through_the_track_and_the_heave() -> None:
    truth = np.array([3e-4, 2e-4, -1.5e-4, 2.5e-4])
    rng = np.random.default_rng(2)
    evidence = _evidence([_window(rng, truth) for _ in range(12)])
    estimate = estimate_terms(_prior(), evidence, OPTIONS)  # type: ignore[arg-type]
    assert estimate.status == IN_MISSION
    assert set(estimate.freed) == set(TERMS)
    z = (estimate.coefficients - truth) / estimate.sigmas
    assert np.all(np.abs(z) < 4.0), z
    # Against the prior (0): each term moved by many σ.
    assert np.all(np.abs(estimate.moved) > 5.0)


def test_the_stated_sigmas_are_honest_over_seeds() -> None:
    truth = np.array([3e-4, 2e-4, -1.5e-4, 2.5e-4])
    z = []
    for seed in range(40):
        rng = np.random.default_rng(100 + seed)
        evidence = _evidence([_window(rng, truth) for _ in range(6)])
        e = estimate_terms(_prior(), evidence, OPTIONS)  # type: ignore[arg-type]
        z.append((e.coefficients - truth) / e.sigmas)
    rms = float(np.sqrt(np.mean(np.square(z))))
    assert 0.7 < rms < 1.4, rms


def test_a_heaving_station_is_not_taken_for_an_attitude_error() -> None:
    rng = np.random.default_rng(3)
    # 1.5 m of heave at 15 km: 20″ of elevation at the wave frequency, no attitude error.
    windows = [_window(rng, np.zeros(4), heave_m=1.5) for _ in range(12)]
    estimate = estimate_terms(_prior(), _evidence(windows), OPTIONS)  # type: ignore[arg-type]
    assert estimate.status == PRIOR_CONFIRMED, estimate.describe_terms()
    assert np.all(estimate.coefficients == 0.0)


@pytest.mark.parametrize("follows", [True, False], ids=["object-with-the-ship", "object-apart"])
def test_a_ship_under_way_far_from_the_origin_keeps_the_terms(follows: bool) -> None:
    """3 km from the origin at 5 m/s, an object circling at 0.01 rad/s: the station's smooth
    path times the turning direction is kilometres of a smooth g whose part beyond the trend
    (centimetres) moved the pitch terms by tens of σ when g took the absolute position."""
    truth = np.array([3e-4, 2e-4, -1.5e-4, 2.5e-4])
    rng = np.random.default_rng(21)
    windows = [
        _window(
            rng,
            truth,
            start_m=3000.0 + 100.0 * k,
            speed_mps=5.0,
            azimuth_rate=0.01,
            object_follows_ship=follows,
        )
        for k in range(12)
    ]
    estimate = estimate_terms(_prior(), _evidence(windows), OPTIONS)  # type: ignore[arg-type]
    z = (estimate.coefficients - truth) / estimate.sigmas
    assert np.all(np.abs(z) < 4.0), z
    assert estimate.dispersion < 1.6


def test_gates_keep_the_calibrations_terms_exactly() -> None:
    prior = _prior((1e-4, 0.0, 0.0, 0.0))
    none = estimate_terms(prior, MissionEvidence.none(4), OPTIONS)  # type: ignore[arg-type]
    assert none.status == PRIOR_NOT_TRACKED
    assert np.array_equal(none.coefficients, [1e-4, 0.0, 0.0, 0.0])
    rng = np.random.default_rng(4)
    calm = [_window(rng, np.array([5e-4, 0, 0, 0]), motion=1e-4) for _ in range(6)]
    flat = estimate_terms(prior, _evidence(calm), OPTIONS)  # type: ignore[arg-type]
    assert flat.status == PRIOR_LITTLE_MOTION
    assert np.array_equal(flat.coefficients, [1e-4, 0.0, 0.0, 0.0])
    agree = [_window(rng, np.array([1e-4, 0, 0, 0])) for _ in range(6)]
    confirmed = estimate_terms(prior, _evidence(agree), OPTIONS)  # type: ignore[arg-type]
    assert confirmed.status == PRIOR_CONFIRMED
    assert np.array_equal(confirmed.coefficients, [1e-4, 0.0, 0.0, 0.0])
    # A deck-fixed "track": the data ask for an error far beyond the attitude system's bounds.
    wild = [_window(rng, np.array([0.05, 0, 0, 0])) for _ in range(6)]
    implausible = estimate_terms(prior, _evidence(wild), OPTIONS)  # type: ignore[arg-type]
    assert implausible.status == PRIOR_IMPLAUSIBLE
    assert np.array_equal(implausible.coefficients, [1e-4, 0.0, 0.0, 0.0])


def test_windows_that_disagree_beyond_their_noise_count_for_less() -> None:
    rng = np.random.default_rng(5)
    white = _evidence([_window(rng, np.zeros(4)) for _ in range(12)])
    e = estimate_terms(_prior(), white, OPTIONS)  # type: ignore[arg-type]
    assert 0.99 <= e.dispersion < 1.6
    # An object of its own swaying 6″ at 12 s: in step with the 10 s roll over a window,
    # not over the mission; the terms must not take it.
    swaying = _evidence([_window(rng, np.zeros(4), sway=6 * ARCSEC) for _ in range(12)])
    s = estimate_terms(_prior(), swaying, OPTIONS)  # type: ignore[arg-type]
    assert s.dispersion > 3.0
    assert s.status == PRIOR_CONFIRMED, s.describe_terms()


def test_a_window_with_a_jump_is_cut() -> None:
    rng = np.random.default_rng(6)
    w = _window(rng, np.zeros(4))
    y = w.y.copy()
    y[100:, 0] += 200 * ARCSEC  # a manoeuvre / a new object inside the window
    found = window_evidence(WindowSamples(w.t, y, w.z, w.position, w.x), OPTIONS, (NOISE, NOISE))
    assert found.evidence is None and "not smooth" in found.reason
    few = WindowSamples(w.t[:10], w.y[:10], w.z[:10], w.position[:10], w.x[:10])
    assert window_evidence(few, OPTIONS, (NOISE, NOISE)).reason == "too few samples in the window"


def test_evidence_sums_are_the_windows_sums() -> None:
    rng = np.random.default_rng(7)
    windows = [_window(rng, np.array([1e-4, 0, 0, 2e-4])) for _ in range(3)]
    parts = [window_evidence(w, OPTIONS, (NOISE, NOISE)).evidence for w in windows]
    total = _evidence(windows)
    assert all(p is not None for p in parts)
    np.testing.assert_allclose(
        total.information, sum(p.information for p in parts if p is not None), rtol=1e-12
    )
    c = np.array([1e-4, -1e-4, 5e-5, 0.0])
    rss, dof = total.residual_sums(c)
    # The same sum of squares from the windows' own projected data.
    expected = np.zeros(2)
    for p in parts:
        assert p is not None
        expected += p.energy - 2 * p.cross @ c + np.einsum("k,akl,l->a", c, p.gram, c)
    np.testing.assert_allclose(rss, expected, rtol=1e-9)
    assert np.all(dof == sum(p.dof for p in parts if p is not None))
    half = total.scaled(0.5)
    assert half.windows == pytest.approx(1.5) and half.samples == pytest.approx(0.5 * total.samples)


def test_motion_delta_against_a_loop() -> None:
    rng = np.random.default_rng(8)
    prior = term_prior(TERMS, None, None, OPTIONS)
    evidence = _evidence([_window(rng, np.array([3e-4, 2e-4, -1.5e-4, 2.5e-4])) for _ in range(8)])
    e = estimate_terms(prior, evidence, OPTIONS)
    n = 50
    x = rng.normal(0, 0.05, (n, 4))
    ka = np.column_stack([rng.normal(0, 0.2, n), rng.normal(0, 0.2, n), np.ones(n)])
    ke = np.column_stack([rng.normal(0, 1, n), rng.normal(0, 1, n), np.zeros(n)])
    axes = (2, 2, 0, 1)
    delta, va, ve = motion_delta(e, x, axes, ka, ke)
    for i in range(n):
        d = np.zeros(3)
        ja, je = np.zeros(4), np.zeros(4)
        for k, axis in enumerate(axes):
            u = x[i, k] - e.centres[k]
            d[axis] += e.coefficients[k] * u
            ja[k], je[k] = ka[i, axis] * u, ke[i, axis] * u
        np.testing.assert_allclose(delta[i], d, rtol=1e-12, atol=1e-18)
        assert va[i] == pytest.approx(ja @ e.covariance @ ja, rel=1e-9)
        assert ve[i] == pytest.approx(je @ e.covariance @ je, rel=1e-9)


def test_the_prior_of_a_calibration() -> None:
    motion = MotionModel(
        ("heading:roll", "pitch:pitch_accel"), (2e-4, -3e-4), (0.0, 1e-4), (0.01, -0.02)
    )
    cov = ParameterCovariance.of(("err_roll", "heading:roll"), np.diag([1e-12, 4e-10]))
    terms = in_mission_terms(motion, None)
    # The calibration's terms first, then the wave-band terms not among them.
    assert terms[:2] == ("heading:roll", "pitch:pitch_accel") and "roll:roll" in terms
    assert len(terms) == len(set(terms)) == 9
    prior = term_prior(terms, motion, cov, OPTIONS)
    assert prior.mean[0] == 2e-4 and prior.mean[1] == -3e-4 and np.all(prior.mean[2:] == 0)
    assert prior.centres[1] == 1e-4 and np.all(np.isnan(prior.centres[2:]))
    assert prior.reference == (0.01, -0.02)
    # σ₀ = the calibration's σ ⊕ 10″ at the working motion (5° of roll for a roll term).
    transfer = 10 * ARCSEC / math.radians(5.0)
    assert prior.sigma[0] == pytest.approx(math.hypot(2e-5, transfer))
    assert prior.covariance[0, 0] == pytest.approx(4e-10) and prior.covariance[1, 1] == 0.0
