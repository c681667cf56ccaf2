"""Sea-state parameter Ks (Eq. 13) from simulated swings."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from theodolite_comp.errors import EstimationError, InputError
from theodolite_comp.method import sea_state as sea_state_module
from theodolite_comp.method.sea_state import (
    estimate_sea_state,
    sea_state_ks,
    swing_amplitude_deg,
)

RNG_SEED = 20140901
NOISE_DEG = 0.01  # attitude noise, about 36″: far above a real INS, still small
KS_REL_TOL = 0.01  # Ks within 1 %: noise adds at most a few σ to each amplitude
PERIOD_TOL_S = 0.04  # 0.5 % of 8 s: 8x zero-padding plus a parabolic peak refinement
AMPLITUDE_TOL_DEG = 0.05  # 5 σ of the noise


def swing(
    t: np.ndarray, amplitude_deg: float, period_s: float, phase: float, offset_deg: float = 0.0
) -> np.ndarray:
    return np.radians(offset_deg + amplitude_deg * np.sin(2.0 * math.pi * t / period_s + phase))


def test_ks_of_sinusoidal_swing_matches_eq_13_by_hand() -> None:
    rng = np.random.default_rng(RNG_SEED)
    t = np.arange(0.0, 180.0, 0.1)  # 10 Hz, 3 minutes
    noise = np.radians(NOISE_DEG)
    roll = swing(t, 5.0, 8.0, 0.3, offset_deg=1.5) + rng.normal(0.0, noise, t.size)
    pitch = swing(t, 2.0, 8.0, 1.9, offset_deg=-0.7) + rng.normal(0.0, noise, t.size)

    sea = estimate_sea_state(t, roll, pitch)

    expected_ks = (5.0 + 2.0) * math.exp(-8.0 / 60.0)  # Eq. 13 by hand: 6.1262
    assert sea.ks == pytest.approx(expected_ks, rel=KS_REL_TOL)
    assert sea.period_s == pytest.approx(8.0, abs=PERIOD_TOL_S)
    assert sea.roll_period_s == pytest.approx(8.0, abs=PERIOD_TOL_S)
    assert sea.pitch_period_s == pytest.approx(8.0, abs=PERIOD_TOL_S)
    assert sea.swing_roll_deg == pytest.approx(5.0, abs=AMPLITUDE_TOL_DEG)
    assert sea.swing_pitch_deg == pytest.approx(2.0, abs=AMPLITUDE_TOL_DEG)
    assert sea.method == "periodogram"
    assert sea.samples == t.size
    # Ks is Eq. 13 of the reported parts, exactly.
    assert sea.ks == pytest.approx(
        sea_state_ks(sea.swing_roll_deg, sea.swing_pitch_deg, sea.period_s), rel=1e-12
    )


def test_uneven_sampling_uses_lomb_scargle() -> None:
    rng = np.random.default_rng(RNG_SEED + 1)
    t = np.sort(rng.uniform(0.0, 180.0, 1500))
    roll = swing(t, 5.0, 8.0, 0.3) + rng.normal(0.0, np.radians(NOISE_DEG), t.size)
    pitch = swing(t, 2.0, 8.0, 1.9) + rng.normal(0.0, np.radians(NOISE_DEG), t.size)

    sea = estimate_sea_state(t, roll, pitch)

    assert sea.method == "lombscargle"
    assert sea.period_s == pytest.approx(8.0, abs=PERIOD_TOL_S)
    # Random sampling may miss the crests: allow 1 % of amplitude more.
    assert sea.ks == pytest.approx(7.0 * math.exp(-8.0 / 60.0), rel=0.02)


def test_dominant_period_of_summed_spectra_follows_the_larger_swing() -> None:
    t = np.arange(0.0, 240.0, 0.2)
    roll = swing(t, 4.0, 11.0, 0.0)
    pitch = swing(t, 1.0, 6.0, 0.5)

    sea = estimate_sea_state(t, roll, pitch)

    assert sea.roll_period_s == pytest.approx(11.0, rel=0.005)
    assert sea.pitch_period_s == pytest.approx(6.0, rel=0.005)
    assert sea.period_s == pytest.approx(11.0, rel=0.005)
    assert sea.ks == pytest.approx(5.0 * math.exp(-11.0 / 60.0), rel=0.005)


def test_pitch_dominant_swing_sets_the_period() -> None:
    t = np.arange(0.0, 240.0, 0.2)
    sea = estimate_sea_state(t, swing(t, 0.5, 12.0, 0.0), swing(t, 3.0, 7.0, 0.0))
    assert sea.period_s == pytest.approx(7.0, rel=0.005)


@settings(max_examples=15, deadline=None)
@given(
    roll_deg=st.floats(0.5, 15.0),
    pitch_deg=st.floats(0.2, 6.0),
    period=st.floats(4.0, 20.0),
    phase=st.floats(0.0, 2.0 * math.pi),
)
def test_recovers_any_clean_swing(
    roll_deg: float, pitch_deg: float, period: float, phase: float
) -> None:
    t = np.arange(0.0, 10.0 * period, period / 40.0)
    sea = estimate_sea_state(t, swing(t, roll_deg, period, phase), swing(t, pitch_deg, period, 0.0))
    assert sea.period_s == pytest.approx(period, rel=0.005)
    # 40 samples per period: a sampled crest lies within cos(π/40) of the true one.
    assert sea.swing_roll_deg == pytest.approx(roll_deg, rel=0.004)
    assert sea.ks == pytest.approx((roll_deg + pitch_deg) * math.exp(-period / 60.0), rel=0.01)


def test_static_ship_has_ks_zero_and_no_period() -> None:
    t = np.arange(0.0, 60.0, 0.1)
    list_rad = np.full(t.size, math.radians(2.0))
    sea = estimate_sea_state(t, list_rad, np.zeros(t.size))
    assert sea.ks == 0.0
    assert math.isnan(sea.period_s)
    assert sea.swing_roll_deg == 0.0


def test_amplitude_is_half_peak_to_peak_whatever_the_list() -> None:
    x = np.radians(np.array([3.0, 7.0, 3.0, -1.0] * 8))
    assert swing_amplitude_deg(x) == pytest.approx(4.0)


def test_eq_13() -> None:
    assert sea_state_ks(5.0, 2.0, 8.0) == pytest.approx(7.0 * math.exp(-8.0 / 60.0), rel=1e-15)
    assert sea_state_ks(0.6, 0.3, 10.0) == pytest.approx(0.9 * math.exp(-1.0 / 6.0))
    with pytest.raises(InputError, match="period_s"):
        sea_state_ks(1.0, 1.0, 0.0)
    with pytest.raises(InputError, match="swing_roll_deg"):
        sea_state_ks(math.nan, 1.0, 8.0)


def test_nan_input_is_refused_with_its_position() -> None:
    t = np.arange(0.0, 60.0, 0.1)
    roll = swing(t, 3.0, 8.0, 0.0)
    roll[17] = math.nan
    with pytest.raises(InputError, match=r"roll_rad: 1 non-finite value\(s\), first at sample 17"):
        estimate_sea_state(t, roll, roll)


def test_too_few_samples_are_refused() -> None:
    t = np.arange(10.0)
    with pytest.raises(InputError, match="at least 16 samples"):
        estimate_sea_state(t, np.zeros(10), np.zeros(10))


def test_too_short_segment_for_the_period_range() -> None:
    t = np.arange(0.0, 3.0, 0.1)  # 3 s: no two swings of 2 s or more
    with pytest.raises(EstimationError, match="cannot resolve swing periods"):
        estimate_sea_state(t, swing(t, 3.0, 8.0, 0.0), swing(t, 1.0, 8.0, 0.0))


def test_shape_and_time_errors() -> None:
    t = np.arange(0.0, 60.0, 0.1)
    x = swing(t, 3.0, 8.0, 0.0)
    with pytest.raises(InputError, match="lengths differ"):
        estimate_sea_state(t, x, x[:-1])
    t_bad = t.copy()
    t_bad[50] = t_bad[49]
    with pytest.raises(InputError, match="strictly increasing"):
        estimate_sea_state(t_bad, x, x)
    with pytest.raises(InputError, match="1-D"):
        estimate_sea_state(t, np.vstack([x, x]), x)
    with pytest.raises(InputError, match="min_period_s"):
        estimate_sea_state(t, x, x, min_period_s=10.0, max_period_s=5.0)


# -- the band-limited periodogram against scipy.signal.periodogram --------------------------

#: How far the periods (and so Ks) may differ from those of the full zero-padded periodogram:
#: the same bins, evaluated by a chirp z-transform instead of one FFT (about 1e-13 of the
#: peak); a looser bound than what is seen (1e-12 or less), a far tighter one than matters.
REFERENCE_REL_TOL = 1e-9


def _reference_periods(
    t: np.ndarray, roll: np.ndarray, pitch: np.ndarray
) -> tuple[float, float, float]:
    """The periods as estimate_sea_state found them before: scipy's periodogram of every bin."""
    from scipy import signal

    from theodolite_comp.method.sea_state import PAD_FACTOR, _peak_period

    roll_d, pitch_d = roll - np.mean(roll), pitch - np.mean(pitch)
    steps = np.diff(t)
    step = float(np.median(steps))
    longest = min(120.0, float(t[-1] - t[0]) / 2.0)
    shortest = max(2.0, 2.0 * step)
    nfft = 1 << math.ceil(math.log2(PAD_FACTOR * roll.size))
    kwargs = {"fs": 1.0 / step, "window": "hann", "nfft": nfft, "detrend": False}
    freqs, p_roll = signal.periodogram(roll_d, **kwargs)
    _, p_pitch = signal.periodogram(pitch_d, **kwargs)
    band = (freqs >= 1.0 / longest) & (freqs <= 1.0 / shortest)
    return (
        _peak_period(freqs, p_roll + p_pitch, band),
        _peak_period(freqs, p_roll, band),
        _peak_period(freqs, p_pitch, band),
    )


def _recordings() -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """Roll and pitch of simulated sea states 1-5, the recorded Seapath motion, and odd cases."""
    from theodolite_comp.simulation.motion import Route, build_motion
    from theodolite_comp.simulation.recorded_motion import read_seapath_log
    from theodolite_comp.simulation.sea_states import motion_spec
    from theodolite_comp.simulation.start_pose import StartPose

    out = []
    rng = np.random.default_rng(RNG_SEED + 7)
    for sea_state, (duration, rate) in zip(
        range(1, 6), [(600, 100), (1800, 50), (240, 10), (3600, 20), (900, 200)], strict=True
    ):
        motion = build_motion(
            kind="pre_mission",
            spec=motion_spec(sea_state),
            duration_s=duration,
            rng=rng,
            start=StartPose(origin=(0.5, 2.1, 15.0), heading=0.3),
            route=Route(speed_mps=0.0),
        )
        t = np.arange(0.0, duration, 1.0 / rate)
        state = motion.at(t)
        noise = rng.normal(0.0, 5e-6, (2, t.size))  # an INS's arcsecond noise
        out.append(
            (
                f"sea state {sea_state}",
                t,
                state.attitude.roll + noise[0],
                state.attitude.pitch + noise[1],
            )
        )
    log = read_seapath_log()
    t = np.arange(log.t[0], log.t[-1], 0.1)  # the recording, resampled evenly at 10 Hz
    out.append(
        (
            "Seapath recording",
            t,
            np.radians(np.interp(t, log.t, log.roll)),
            np.radians(np.interp(t, log.t, log.pitch)),
        )
    )
    t = np.arange(0.0, 40.0, 1.0)  # 40 samples at 1 Hz: a band near Nyquist
    out.append(("short, coarse", t, swing(t, 3.0, 2.5, 0.2), swing(t, 1.0, 5.0, 1.0)))
    t = np.arange(0.0, 600.0, 0.05)
    out.append(("pitch flat", t, swing(t, 2.0, 9.0, 0.1), np.full(t.size, 0.01)))
    out.append(("peak at the band's edge", t, swing(t, 2.0, 130.0, 0.1), swing(t, 1.0, 1.5, 0)))
    return out


def test_periods_are_those_of_the_full_zero_padded_periodogram() -> None:
    for name, t, roll, pitch in _recordings():
        sea = estimate_sea_state(t, roll, pitch)
        expected = _reference_periods(t, roll, pitch)
        got = (sea.period_s, sea.roll_period_s, sea.pitch_period_s)
        for what, e, g in zip(("T_per", "roll", "pitch"), expected, got, strict=True):
            if math.isnan(e):
                assert math.isnan(g), f"{name}: {what} period {g}, expected none"
            else:
                assert g == pytest.approx(e, rel=REFERENCE_REL_TOL), f"{name}: {what} period"
        assert sea.method == "periodogram", name


def test_long_record_in_blocks_matches_the_full_periodogram() -> None:
    """A record longer than one chirp FFT block (2¹⁹ points), several blocks summed."""
    rng = np.random.default_rng(RNG_SEED + 8)
    t = np.arange(0.0, 36000.0, 0.01)[:2_500_000]  # 7 h at 100 Hz, cut to 2.5 M samples
    roll = swing(t, 2.0, 9.3, 0.4) + swing(t, 0.5, 13.0, 1.0) + rng.normal(0.0, 1e-3, t.size)
    pitch = swing(t, 0.7, 7.1, 0.2) + rng.normal(0.0, 1e-3, t.size)
    sea = estimate_sea_state(t, roll, pitch)
    expected = _reference_periods(t, roll, pitch)
    got = (sea.period_s, sea.roll_period_s, sea.pitch_period_s)
    assert got == pytest.approx(expected, rel=REFERENCE_REL_TOL)


def test_band_in_groups_of_bins_matches_the_direct_dft(monkeypatch: pytest.MonkeyPatch) -> None:
    """A band of more bins than half the largest chirp FFT is taken in groups of bins (the
    24 h band of 2^19 points, issue 25), each bin the DFT's, whatever the group and block."""
    rng = np.random.default_rng(RNG_SEED + 9)
    x = (rng.normal(size=3000), rng.normal(size=3000))
    nfft, first, count = 1 << 15, 37, 700
    k = np.arange(first, first + count)[:, None]
    n = np.arange(3000)[None, :]
    expected = [np.exp(-2j * np.pi * ((k * n) % nfft) / nfft) @ s for s in x]
    scale = max(float(np.max(np.abs(e))) for e in expected)
    for largest in (1 << 8, 1 << 10, 1 << 19):  # groups of 128 and 512 bins; one group
        monkeypatch.setattr(sea_state_module, "_MAX_CHIRP_FFT", largest)
        got = sea_state_module._dft_bins(x, nfft, first, count)
        for g, e in zip(got, expected, strict=True):
            assert np.max(np.abs(g - e)) <= 1e-11 * scale
