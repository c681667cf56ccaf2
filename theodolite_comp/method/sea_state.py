"""Sea-state parameter Ks (Eq. 13) from a segment of roll and pitch.

    Ks = |S_R + S_P| · exp(-T_per / 60)                       (Eq. 13)

Definitions used here (METHOD.md §6 leaves them to us):

* **Swing amplitude** S_R, S_P (degrees): half the peak-to-peak excursion of
  the segment, ``(max(x) - min(x)) / 2``. For a sinusoid of amplitude S about
  any mean this is S, so a static list or trim does not count as swing
  (a drift of it during the segment does; keep segments to minutes). It is
  the largest swing of the segment: a larger swing anywhere in it raises the
  value. Measurement noise of standard deviation σ adds at most a few σ,
  negligible for attitude noise at the arcsecond level. (A least-squares
  line is *not* removed first: over a finite window a sinusoid correlates
  with a ramp, and removing the ramp would distort the amplitude by percents.)
* **Swing period** T_per (seconds): the period of the highest peak of the
  *sum* of the roll and the pitch power spectra (mean removed, in radians),
  i.e. the dominant swing of the ship whichever axis carries it; the larger
  swing weighs more, as it does in S_R + S_P. The spectra are
  periodograms (Hann window, zero-padded 8x: `scipy.signal.periodogram`'s)
  for even sampling, `scipy.signal.lombscargle` for uneven sampling (time
  steps differing by more than 1 % of the median step). Even sampling with a
  few samples missing (steps of whole median steps, within 1 %; at most
  `MAX_MISSING_FRACTION` of the grid) is even sampling: the missing samples
  are filled by linear interpolation. (One excluded sample sent a 300 s
  record at 50 Hz to Lomb-Scargle: 1 GB and three times the time; its
  periods agree with the filled periodogram's.) The peak is refined
  by a parabola through the three highest bins. Only periods from
  `min_period_s` up to `max_period_s` and to half the segment length (two
  full swings at least) are searched. The per-axis periods are reported too.

  The periodogram is evaluated only on the bins of that band (about 1 % of
  them at 100 Hz), with Bluestein's chirp z-transform in blocks of at most
  2¹⁹ points (the band's bins in groups of at most 2¹⁸), rather than by an
  FFT of the whole 8x zero-padded record: the
  same frequency grid and values (to about 1e-13 of the peak), in a
  fraction of the time and with memory bounded (an FFT of 8x a 24 h record
  at 100 Hz held 4.6 GB). The periods agree with those of
  `scipy.signal.periodogram` to 1e-9 relative (test/test_sea_state.py
  compares them on simulated and recorded motion; they differ by 1e-12 or
  less in practice).

A sample out of line with its neighbours on one axis (a glitch in range: one
10° roll sample doubled Ks, :func:`theodolite_comp.method.outliers.spikes`)
takes no part in that axis' swing or spectrum: it is replaced by the line
through its neighbours (the time grid stays even), and counted
(`SeaState.spikes_roll`, `SeaState.spikes_pitch`).

Input angles are radians (REP-103), times seconds; S_R, S_P and Ks are in
degrees, as in the paper (which reports Ks = 0.76 at sea state 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from theodolite_comp.errors import EstimationError, InputError
from theodolite_comp.method.outliers import repaired, spikes

MIN_SAMPLES: Final = 16
"""Fewest samples a segment may have."""

EVEN_SAMPLING_TOLERANCE: Final = 0.01
"""Steps within this fraction of the median step count as even sampling."""

MAX_MISSING_FRACTION: Final = 0.01
"""An even record missing at most this fraction of its grid's samples is filled in."""

PAD_FACTOR: Final = 8
"""Zero-padding of the periodogram (finer frequency grid for the peak search)."""

_FLAT_RAD: Final = 1e-12
"""Below this peak-to-peak (rad) a signal has no swing at all."""


@dataclass(frozen=True)
class SeaState:
    """The swing of a segment and its Ks.

    Attributes:
        ks: Eq. 13 (degrees).
        swing_roll_deg: S_R (degrees), half the peak-to-peak of roll.
        swing_pitch_deg: S_P (degrees).
        period_s: T_per (s) from the summed spectra; NaN when the segment
            has no swing at all (then ks is 0).
        roll_period_s: period of the roll spectrum's peak alone (NaN if flat).
        pitch_period_s: period of the pitch spectrum's peak alone (NaN if flat).
        method: "periodogram" or "lombscargle".
        samples: number of samples used.
        spikes_roll: roll samples out of line with their neighbours, left out.
        spikes_pitch: pitch samples likewise.
    """

    ks: float
    swing_roll_deg: float
    swing_pitch_deg: float
    period_s: float
    roll_period_s: float
    pitch_period_s: float
    method: str
    samples: int
    spikes_roll: int = 0
    spikes_pitch: int = 0

    def exclusions(self, topic: str) -> dict[str, int]:
        """The spikes left out, "topic: reason" → count (none: empty)."""
        counts = {f"{topic}: {axis} {SPIKE_REASON}": n for axis, n in self._spikes()}
        return {k: v for k, v in counts.items() if v}

    def note(self) -> str:
        """What a result says of the spikes ("" without)."""
        parts = [f"{n} {axis}" for axis, n in self._spikes() if n]
        return f"Ks without {' and '.join(parts)} sample(s): {SPIKE_REASON}" if parts else ""

    def _spikes(self) -> tuple[tuple[str, int], tuple[str, int]]:
        return (("roll", self.spikes_roll), ("pitch", self.spikes_pitch))


#: How a spike is counted (docs/offline_tools.md, "Bad samples").
SPIKE_REASON: Final = "out of line with its neighbours (spike), not used for Ks"


def sea_state_ks(swing_roll_deg: float, swing_pitch_deg: float, period_s: float) -> float:
    """Eq. 13: ``|S_R + S_P| · exp(-T_per / 60)``.

    Args:
        swing_roll_deg: S_R (degrees).
        swing_pitch_deg: S_P (degrees).
        period_s: T_per (s), > 0.

    Raises:
        InputError: a value is not finite or the period is not positive.
    """
    for name, value in (
        ("swing_roll_deg", swing_roll_deg),
        ("swing_pitch_deg", swing_pitch_deg),
        ("period_s", period_s),
    ):
        if not math.isfinite(value):
            raise InputError(f"{name}: must be finite, got {value}")
    if period_s <= 0.0:
        raise InputError(f"period_s: must be > 0, got {period_s}")
    return abs(swing_roll_deg + swing_pitch_deg) * math.exp(-period_s / 60.0)


def swing_amplitude_deg(angle_rad: ArrayLike) -> float:
    """Largest swing amplitude (degrees): half the peak-to-peak excursion.

    Raises:
        InputError: not a 1-D array of at least `MIN_SAMPLES` finite values.
    """
    x = _as_series("angle_rad", angle_rad)
    return _amplitude_deg(x)


def estimate_sea_state(
    time_s: ArrayLike,
    roll_rad: ArrayLike,
    pitch_rad: ArrayLike,
    *,
    min_period_s: float = 2.0,
    max_period_s: float = 120.0,
) -> SeaState:
    """S_R, S_P, T_per and Ks (Eq. 13) of one data segment.

    Args:
        time_s: sample times (s), strictly increasing; even or uneven steps.
        roll_rad: roll (rad), same length.
        pitch_rad: pitch (rad), same length.
        min_period_s: shortest swing period searched (s).
        max_period_s: longest swing period searched (s); also capped at half
            the segment duration.

    Returns:
        The `SeaState` of the segment.

    Raises:
        InputError: arrays of different lengths, fewer than `MIN_SAMPLES`
            samples, NaN or infinite values, times not increasing, bad bounds.
        EstimationError: the segment is too short for the period range (no
            period from `min_period_s` to half its duration can be searched).
    """
    t = _as_series("time_s", time_s)
    roll = _as_series("roll_rad", roll_rad)
    pitch = _as_series("pitch_rad", pitch_rad)
    if not (t.size == roll.size == pitch.size):
        raise InputError(
            f"time_s, roll_rad, pitch_rad: lengths differ ({t.size}, {roll.size}, {pitch.size})"
        )
    if not (math.isfinite(min_period_s) and math.isfinite(max_period_s)):
        raise InputError("min_period_s, max_period_s: must be finite")
    if not 0.0 < min_period_s < max_period_s:
        raise InputError(
            f"min_period_s, max_period_s: need 0 < min < max, got {min_period_s}, {max_period_s}"
        )
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        index = int(np.argmax(steps <= 0.0))
        raise InputError(f"time_s: must be strictly increasing (sample {index + 1})")
    duration = float(t[-1] - t[0])
    longest = min(max_period_s, duration / 2.0)
    median_step = float(np.median(steps))
    shortest = max(min_period_s, 2.0 * median_step)
    if longest <= shortest:
        raise EstimationError(
            f"segment of {duration:.3g} s with steps of {median_step:.3g} s cannot resolve "
            f"swing periods from {min_period_s:g} s (needs at least two swings of the period)"
        )
    even = bool(np.all(np.abs(steps - median_step) <= EVEN_SAMPLING_TOLERANCE * median_step))
    del steps  # made again where an uneven record needs them (a long record's size)

    # A long record's whole-series vectors are each let go when done with (issue 25).
    roll_spikes, pitch_spikes = spikes(t, roll), spikes(t, pitch)
    roll_d = _demeaned(repaired(t, roll, roll_spikes))
    pitch_d = _demeaned(repaired(t, pitch, pitch_spikes))
    del roll, pitch
    s_r = _amplitude_deg(roll_d)
    s_p = _amplitude_deg(pitch_d)
    roll_swings = float(np.ptp(roll_d)) > _FLAT_RAD
    pitch_swings = float(np.ptp(pitch_d)) > _FLAT_RAD

    filled = None if even else _filled_grid(np.diff(t), median_step, roll_d, pitch_d)
    if filled is not None:
        even = True
    if even:
        on_grid = filled or (roll_d, pitch_d)
        del roll_d, pitch_d, filled
        freqs, p_roll, p_pitch = _even_spectra(on_grid, median_step, 1.0 / longest, 1.0 / shortest)
    else:
        freqs, p_roll, p_pitch = _uneven_spectra(t, roll_d, pitch_d, 1.0 / longest, 1.0 / shortest)
    band = (freqs >= 1.0 / longest) & (freqs <= 1.0 / shortest)
    period = (
        _peak_period(freqs, p_roll + p_pitch, band) if roll_swings or pitch_swings else math.nan
    )
    roll_period = _peak_period(freqs, p_roll, band) if roll_swings else math.nan
    pitch_period = _peak_period(freqs, p_pitch, band) if pitch_swings else math.nan
    ks = 0.0 if math.isnan(period) else sea_state_ks(s_r, s_p, period)
    return SeaState(
        ks=ks,
        swing_roll_deg=s_r,
        swing_pitch_deg=s_p,
        period_s=period,
        roll_period_s=roll_period,
        pitch_period_s=pitch_period,
        method="periodogram" if even else "lombscargle",
        samples=int(t.size),
        spikes_roll=int(np.count_nonzero(roll_spikes)),
        spikes_pitch=int(np.count_nonzero(pitch_spikes)),
    )


def _as_series(name: str, values: ArrayLike) -> NDArray[np.float64]:
    try:
        x = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected an array of numbers") from None
    if x.ndim != 1:
        raise InputError(f"{name}: expected a 1-D array, got shape {x.shape}")
    if x.size < MIN_SAMPLES:
        raise InputError(f"{name}: needs at least {MIN_SAMPLES} samples, got {x.size}")
    bad = ~np.isfinite(x)
    if np.any(bad):
        raise InputError(
            f"{name}: {int(np.count_nonzero(bad))} non-finite value(s), first at sample "
            f"{int(np.argmax(bad))}"
        )
    return x


def _demeaned(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``x - np.mean(x)``, in place (`x` is a copy of the caller's)."""
    x -= np.mean(x)
    return x


def _amplitude_deg(x: NDArray[np.float64]) -> float:
    return math.degrees(float(np.max(x) - np.min(x)) / 2.0)


def _filled_grid(
    steps: NDArray[np.float64],
    step: float,
    roll: NDArray[np.float64],
    pitch: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """Roll and pitch on their even grid of `step`, missing samples linearly interpolated;
    None unless every step is a whole number of `step`s and few samples are missing."""
    whole = np.rint(steps / step)
    if np.any(whole < 1) or np.any(np.abs(steps - whole * step) > EVEN_SAMPLING_TOLERANCE * step):
        return None
    at = np.concatenate([[0.0], np.cumsum(whole)])  # grid index of each sample
    n = int(at[-1]) + 1
    if n - roll.size > MAX_MISSING_FRACTION * n:
        return None
    grid = np.arange(n, dtype=np.float64)
    return np.interp(grid, at, roll), np.interp(grid, at, pitch)


def _even_spectra(
    signals: tuple[NDArray[np.float64], NDArray[np.float64]],
    step: float,
    f_low: float,
    f_high: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Hann periodograms of roll and pitch, zero-padded 8x, on the bins of [f_low, f_high].

    The bins and values of ``scipy.signal.periodogram(x, fs=1/step,
    window="hann", nfft=nfft, detrend=False)`` (nfft: 8x the samples, to a
    power of two), from one bin below `f_low` to one above `f_high` (the
    peak's parabola needs its neighbours). `signals` (roll, pitch) are the
    caller's to give: they are windowed in place.
    """
    # Imported here: scipy.signal costs 0.3-1 s of start-up to every node importing this module.
    from scipy import signal  # noqa: PLC0415

    roll, pitch = signals
    nfft = 1 << math.ceil(math.log2(PAD_FACTOR * roll.size))
    fs = 1.0 / step
    val = 1.0 / (nfft * (1 / fs))  # numpy's rfftfreq spacing, as periodogram computes it
    last_bin = nfft // 2
    first = max(math.floor(f_low / val) - 2, 0)
    last = min(math.ceil(f_high / val) + 2, last_bin)
    freqs = np.asarray(np.arange(first, last + 1) * val, dtype=np.float64)  # as rfftfreq does
    window = np.asarray(signal.get_window("hann", roll.size), dtype=np.float64)
    scale = 1.0 / (fs * float(np.sum(window * window)))
    roll *= window
    pitch *= window
    del window
    roll_x, pitch_x = _dft_bins((roll, pitch), nfft, first, last + 1 - first)
    bins = np.arange(first, last + 1)
    double = np.where((bins > 0) & (bins < last_bin), 2.0, 1.0)  # one-sided, as periodogram
    return (
        freqs,
        (roll_x.real**2 + roll_x.imag**2) * (scale * double),
        (pitch_x.real**2 + pitch_x.imag**2) * (scale * double),
    )


#: Largest FFT of the chirp z-transform: longer records are taken in blocks, and a band of
#: more than half as many bins in groups of bins (each FFT's temporaries some 10 × 8 MB;
#: 2^21 points with the 24 h band whole held some 350 MB, issue 25).
_MAX_CHIRP_FFT: Final = 1 << 19


def _chirp(exponent: NDArray[np.int64], nfft: int, sign: float) -> NDArray[np.complex128]:
    """``exp(sign·iπ·e/nfft)`` for integer exponents already reduced modulo 2·nfft."""
    angle = exponent.astype(np.float64) * (math.pi / nfft)
    out: NDArray[np.complex128] = np.cos(angle) + (sign * 1j) * np.sin(angle)
    return out


def _dft_bins(
    signals: tuple[NDArray[np.float64], ...], nfft: int, first: int, count: int
) -> list[NDArray[np.complex128]]:
    """``X(k) = Σ_n x[n]·exp(-2πi·k·n/nfft)`` for ``k = first .. first + count - 1``, per signal.

    Bluestein's chirp z-transform (``k·n = (k² + n² - (k - n)²) / 2``), its
    phases reduced modulo 2·nfft in integers so that they stay exact for any
    record length, the convolution done by FFTs of at most `_MAX_CHIRP_FFT`
    points over blocks of the record (overlap-save), the bins in groups of at
    most half that: memory is bounded and time grows with the record, not with
    its 8x zero-padded length.
    """
    group = _MAX_CHIRP_FFT // 2
    if count <= group:
        return _dft_bin_group(signals, nfft, first, count)
    parts = [
        _dft_bin_group(signals, nfft, first + k0, min(group, count - k0))
        for k0 in range(0, count, group)
    ]
    return [np.concatenate([p[i] for p in parts]) for i in range(len(signals))]


def _dft_bin_group(
    signals: tuple[NDArray[np.float64], ...], nfft: int, first: int, count: int
) -> list[NDArray[np.complex128]]:
    """:func:`_dft_bins` of at most ``_MAX_CHIRP_FFT // 2`` bins."""
    from scipy import fft  # noqa: PLC0415 (see _even_spectra)

    n_total = signals[0].size
    two = 2 * nfft
    size = 1 << math.ceil(math.log2(count + min(n_total, max(count, _MAX_CHIRP_FFT // 2)) - 1))
    block = size - count + 1
    sums = [np.zeros(count, dtype=np.complex128) for _ in signals]
    m = np.arange(count, dtype=np.int64)
    for n0 in range(0, n_total, block):
        nb = min(block, n_total - n0)
        n = np.arange(n0, n0 + nb, dtype=np.int64)
        modulation = _chirp((2 * first * n + n * n) % two, nfft, -1.0)
        j = np.arange(-(n0 + nb - 1), count - n0, dtype=np.int64)  # k - n over the block
        kernel = fft.fft(_chirp((j * j) % two, nfft, 1.0), size)
        for k, x in enumerate(signals):
            part = fft.ifft(fft.fft(x[n0 : n0 + nb] * modulation, size) * kernel)
            sums[k] += part[nb - 1 : nb - 1 + count]
    out = _chirp((m * m) % two, nfft, -1.0)
    return [out * total for total in sums]


def _uneven_spectra(
    t: NDArray[np.float64],
    roll: NDArray[np.float64],
    pitch: NDArray[np.float64],
    f_low: float,
    f_high: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    duration = float(t[-1] - t[0])
    # A grid PAD_FACTOR times finer than the natural resolution 1/duration.
    count = max(64, math.ceil(PAD_FACTOR * (f_high - f_low) * duration) + 1)
    freqs = np.linspace(f_low, f_high, count)
    omega = 2.0 * math.pi * freqs
    from scipy import signal  # noqa: PLC0415 (see _even_spectra)

    p_roll = signal.lombscargle(t, roll, omega)
    p_pitch = signal.lombscargle(t, pitch, omega)
    # lombscargle's power scales with N·A²/4 per axis; the sum keeps the ratio.
    return freqs, np.asarray(p_roll, dtype=np.float64), np.asarray(p_pitch, dtype=np.float64)


def _peak_period(
    freqs: NDArray[np.float64], power: NDArray[np.float64], band: NDArray[np.bool_]
) -> float:
    """Period of the highest peak of ``power`` inside ``band`` (NaN if none)."""
    indices = np.flatnonzero(band)
    if indices.size == 0:
        return math.nan
    local = power[indices]
    if not float(np.max(local)) > 0.0:
        return math.nan
    k = int(indices[int(np.argmax(local))])
    f_peak = float(freqs[k])
    if 0 < k < freqs.size - 1:
        y0, y1, y2 = (float(power[k - 1]), float(power[k]), float(power[k + 1]))
        denominator = y0 - 2.0 * y1 + y2
        if denominator < 0.0:
            shift = 0.5 * (y0 - y2) / denominator
            if abs(shift) <= 1.0:
                f_peak = float(freqs[k]) + shift * float(freqs[k + 1] - freqs[k])
    return 1.0 / f_peak
