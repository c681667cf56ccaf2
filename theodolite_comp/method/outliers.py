"""Single outliers, found before the estimators and before Ks, leaving genuine data alone.

The estimators of Eq. 7-9 are least squares, and Ks (Eq. 13) takes the
extremes of the swing: one wrong sample in range moves them (one measurement
at 80° elevation moved ErrH by 14 σ, one 10° roll glitch doubled Ks). Two
rules, one per kind of sample:

* **Measurements** (:func:`measurement_outliers`): the residuals of a robust
  preliminary fit of the exact model (Eq. 1-3 with the three constants and, when
  the observations carry the attitude rates, the clock offset: Gauss-Newton,
  Huber weights) are judged per target and per axis: a residual further than
  ``OUTLIER_SIGMA`` robust σ (MAD) of its target's and axis' residuals from their
  median is an outlier, and the whole observation goes. The fit is repeated
  without the outliers until none is added (an outlier that pulled one fit shows
  in the next). Per target, so that a target far off the deck plane (its azimuth
  residuals amplified by 1/cos E near the zenith) or with a surveying offset is
  judged by its own scatter; the fit first, so that a large but consistent
  attitude error (Eq. 6 turns it into residuals that follow the partials) or a
  clock offset at sea state 5 is explained, not rejected. A target with fewer
  than ``MIN_TARGET_SAMPLES`` samples, and any σ below all the data's, take all
  the data's σ (a target too clean or too small for a scale of its own).
* **Attitude** (:func:`spikes`): a sample out of line with its neighbours, per
  axis: its deviation from the line through the samples either side of it (at
  the ends, through the third and fourth) beyond ``SPIKE_SIGMA`` robust σ of all the
  deviations (σ at least ``STEP_FRACTION`` of the median step between samples),
  and beyond ``SPIKE_FLOOR``; and the largest of its neighbourhood
  (the neighbours of a spike deviate by half of it). Ship motion is smooth at the
  attitude rates (the deviation is half the acceleration times the step squared,
  some 0.001° at sea state 5 and 100 Hz), so a glitch of a fraction of a degree
  stands out by orders of magnitude. Samples next to a gap of more than
  ``GAP_STEPS`` median steps are not judged: a line across a gap predicts nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.covariance import StackedFactor
from theodolite_comp.method.error_terms import ErrorTerms
from theodolite_comp.method.joint_regression import (
    MAD_SCALE,
    exact_jacobian,
    exact_residuals,
    true_directions,
)
from theodolite_comp.method.residuals import (
    Observations,
    chunk_bounds,
    chunk_rows,
)
from theodolite_comp.method.validation import FloatArray

#: A residual this many robust σ of its target and axis from their median is an outlier.
OUTLIER_SIGMA: Final = 10.0
#: Fewest samples a target needs for a median and σ of its own.
MIN_TARGET_SAMPLES: Final = 10
#: Huber's inlier scale of the preliminary fit, in σ.
HUBER_SCALE: Final = 2.0
#: Most Gauss-Newton steps of the preliminary fit (it is near-linear: a few suffice).
MAX_STEPS: Final = 20
#: The fit has converged when no parameter moves by more than this, rad (or s).
STEP_TOLERANCE: Final = 1e-3 * ARCSEC
#: Smallest σ a residual scale takes (noise-free synthetic data would give 0), rad.
SIGMA_FLOOR: Final = 1e-3 * ARCSEC

#: A deviation from the neighbours' line this many robust σ of all deviations is a spike.
SPIKE_SIGMA: Final = 12.0
#: ... the σ taken as at least this fraction of the median step between samples: the motion
#: itself bends the line by up to a step or two where it turns (a record resampled by linear
#: interpolation deviates from the line only at its original samples: the σ of its
#: deviations is 0, the bends at those samples are what is left).
STEP_FRACTION: Final = 1.0
#: ... and at least this large, rad (the attitude systems' resolution: below it, no swing
#: of interest is changed).
SPIKE_FLOOR: Final = 1.0 * ARCSEC
#: Neighbours further away than this many median steps are not a line to judge by.
GAP_STEPS: Final = 3.0
#: Rounds of spike search (spikes next to each other show once the first is replaced).
SPIKE_ROUNDS: Final = 4

#: How an outlying measurement is counted (docs/offline_tools.md, "Bad samples").
OUTLIER_REASON: Final = (
    f"residual beyond {OUTLIER_SIGMA:g} σ of its target's after a robust fit (outlier)"
)


@dataclass(frozen=True)
class MeasurementOutliers:
    """The outliers among some observations.

    Attributes:
        outlier: Per observation, whether it is one.
        largest_sigma: The largest outlier's distance from its target's median, in its σ
            (0 without outliers).
    """

    outlier: NDArray[np.bool_]
    largest_sigma: float

    @property
    def count(self) -> int:
        """Outliers found."""
        return int(np.count_nonzero(self.outlier))

    def note(self) -> str:
        """What a result says of them ("" without)."""
        if not self.count:
            return ""
        return (
            f"{self.count} measurement(s) not used: {OUTLIER_REASON}, "
            f"the largest {self.largest_sigma:.3g} σ"
        )


def measurement_outliers(
    obs: Observations, target_id: NDArray[np.str_], *, whole_series: bool = False
) -> MeasurementOutliers:
    """The observations whose residual is an outlier for its target (module docstring).

    Args:
        obs: Target observations with residuals.
        target_id: The target of each observation.
        whole_series: Take the fit's Jacobian of the whole series at once (else a chunk of
            observations at a time, its steps by QR updates: the same to rounding).

    Returns:
        The outliers.
    """
    _, groups = np.unique(np.asarray(target_id), return_inverse=True)
    groups = groups.reshape(-1)
    terms = ErrorTerms(time_offset=obs.rates is not None and obs.accelerations is not None)
    # A chunk of observations at a time (the model's temporaries and the Jacobian of one
    # chunk); the residuals, two floats a sample, whole for the medians; each target's and
    # axis' median and σ a table, not a value per row.
    chunks = [obs] if whole_series else obs.chunks()
    bounds = [(0, obs.n_samples)] if whole_series else chunk_bounds(obs.n_samples)
    truths = [true_directions(c) for c in chunks]
    n = obs.n_samples
    theta = np.zeros(len(terms.parameters))
    outlier = np.zeros(n, dtype=bool)
    distance = np.zeros(n)
    r = np.empty(2 * n)
    for _ in range(MAX_STEPS):
        for c, t, (a, b) in zip(chunks, truths, bounds, strict=True):
            part = exact_residuals(c, theta, t, terms)
            r[a:b], r[n + a : n + b] = part[: b - a], part[b - a :]
        tables = _target_scales(r, groups, ~outlier, n)
        distance = _distances(r, groups, tables, n)
        found = distance > OUTLIER_SIGMA
        step = _step(chunks, bounds, theta, terms, (r, groups, tables, ~outlier), whole_series)
        theta = theta + step
        settled = bool(np.all(np.abs(step) <= STEP_TOLERANCE))
        if settled and np.array_equal(found, outlier):
            break
        outlier = found
    largest = float(np.max(distance[outlier])) if outlier.any() else 0.0
    return MeasurementOutliers(outlier, largest)


#: Per axis (its rows of the stacked residuals): each target's median and σ.
_Tables = list[tuple[slice, tuple[FloatArray, FloatArray]]]


def _distances(r: FloatArray, groups: NDArray[np.intp], tables: _Tables, n: int) -> FloatArray:
    """Each observation's larger distance from its target's median, A or E, in their σ
    (``r`` the stacked residuals; a chunk of observations at a time: each its own value,
    the temporaries a chunk's)."""
    out = np.empty(n)
    for a, b in chunk_bounds(n):
        g = groups[a:b]
        out[a:b] = np.maximum(
            *(np.abs(r[rows][a:b] - centre[g]) / sigma[g] for rows, (centre, sigma) in tables)
        )
    return out


def _step(
    chunks: list[Observations],
    bounds: list[tuple[int, int]],
    theta: FloatArray,
    terms: ErrorTerms,
    residuals: tuple[FloatArray, NDArray[np.intp], _Tables, NDArray[np.bool_]],
    whole_series: bool,
) -> FloatArray:
    """The Gauss-Newton step of Huber-weighted residuals: ``residuals`` are the stacked
    residuals ``r``, each observation's target, the targets' σ per axis and which
    observations are kept; by QR updates a chunk at a time (np.linalg.lstsq of the whole
    stack with ``whole_series``, the same to rounding).
    """
    r, groups, tables, keep = residuals
    (_, (_, sigma_a)), (_, (_, sigma_e)) = tables
    stack = StackedFactor(theta.size + 1)
    for c, (a, b) in zip(chunks, bounds, strict=True):
        r_c = chunk_rows(r, a, b)
        s_c = np.concatenate((sigma_a[groups[a:b]], sigma_e[groups[a:b]]))
        kept = np.concatenate((keep[a:b], keep[a:b]))
        # Huber weights of the uncentred residuals (the fit explains the partials' pattern).
        u = r_c / s_c
        w = np.where(kept, np.minimum(1.0, HUBER_SCALE / np.maximum(np.abs(u), 1e-300)), 0.0)
        root = np.sqrt(w) / s_c
        rows = exact_jacobian(c, theta, terms) * root[:, None]
        if whole_series:
            whole = np.linalg.lstsq(rows, -r_c * root, rcond=None)[0]
            return np.asarray(whole, dtype=np.float64)
        stack.add(np.column_stack((rows, -r_c * root)))
    return stack.solve()


def _target_scales(
    r: FloatArray, groups: NDArray[np.intp], keep: NDArray[np.bool_], n: int
) -> _Tables:
    """Per axis, each target's median and robust σ of its kept residuals (a target with
    fewer than ``MIN_TARGET_SAMPLES`` takes all the data's; no σ below all the data's);
    ``groups`` (0 to the number of targets - 1) and ``keep`` per observation."""
    targets = int(groups.max()) + 1 if groups.size else 0
    out: _Tables = []
    for rows in (slice(0, n), slice(n, 2 * n)):
        axis_r = r[rows]
        centre_all, sigma_all = _median_and_sigma(axis_r[keep])
        centre = np.full(targets, centre_all)
        sigma = np.full(targets, sigma_all)
        for g in np.unique(groups):
            kept = axis_r[(groups == g) & keep]
            if kept.size >= MIN_TARGET_SAMPLES:
                c, s = _median_and_sigma(kept)
                centre[g] = c
                sigma[g] = max(s, sigma_all)
        out.append((rows, (centre, sigma)))
    return out


def _median_and_sigma(x: FloatArray) -> tuple[float, float]:
    """Median and MAD σ (floored) of some residuals, `x` (a temporary) reused in place
    (the same values: order does not change a median)."""
    if x.size == 0:
        return 0.0, SIGMA_FLOOR
    centre = _median_of(x)
    x -= centre
    np.abs(x, out=x)
    return centre, max(MAD_SCALE * _median_of(x), SIGMA_FLOOR)


def spikes(t: FloatArray, x: FloatArray) -> NDArray[np.bool_]:
    """The samples of one axis out of line with their neighbours (module docstring).

    Args:
        t: Sample times, s, strictly increasing.
        x: The axis' values, rad.

    Returns:
        Per sample, whether it is a spike.
    """
    found = np.zeros(x.size, dtype=bool)
    if x.size < 5:
        return found
    judged = _judged(t)
    if not judged.any():
        return found
    values = x
    for _ in range(SPIKE_ROUNDS):
        d = _deviation(t, values)
        mad = MAD_SCALE * _median_absolute_deviation(d[judged])
        step = np.diff(values)
        np.abs(step, out=step)
        limit = max(SPIKE_SIGMA * max(mad, STEP_FRACTION * _median_of(step)), SPIKE_FLOOR)
        del step
        a = np.abs(d, out=d)
        # At least each neighbour's (0 beyond the ends): the largest of the three.
        new = judged & ~found & (a > limit)
        new[:-1] &= a[:-1] >= a[1:]
        new[1:] &= a[1:] >= a[:-1]
        del a, d
        if not new.any():
            break
        found |= new
        values = repaired(t, x, found)
    return found


def _median_of(x: FloatArray) -> float:
    """``np.median(x)``, `x` (a temporary) reordered in place instead of copied."""
    return float(np.median(x, overwrite_input=True))


def _median_absolute_deviation(x: FloatArray) -> float:
    """``np.median(np.abs(x - np.median(x)))`` (the same value: order does not change a
    median), `x` (a temporary) reused in place (a long record's copies are its size)."""
    x -= np.median(x, overwrite_input=True)
    np.abs(x, out=x)
    return _median_of(x)


def repaired(t: FloatArray, x: FloatArray, bad: NDArray[np.bool_]) -> FloatArray:
    """``x`` with the ``bad`` samples replaced by the line through their good neighbours
    (the ends by the nearest good value): the even time grid kept for the spectra."""
    if not bad.any() or bad.all():
        return x.copy()
    good = ~bad
    out = x.copy()
    out[bad] = np.interp(t[bad], t[good], x[good])
    return out


def _deviation(t: FloatArray, x: FloatArray) -> FloatArray:
    """Each sample minus the line through its two neighbours; at the ends, through the
    third and fourth samples (not the second: a spike there would be the end's too)."""
    d = np.empty_like(x)
    # A chunk of samples at a time: each its own value, the temporaries a chunk's (issue 25).
    for a, b in chunk_bounds(x.size - 2):
        t0, t1, t2 = t[a:b], t[a + 1 : b + 1], t[a + 2 : b + 2]
        w = (t1 - t0) / (t2 - t0)
        d[a + 1 : b + 1] = x[a + 1 : b + 1] - (x[a:b] + w * (x[a + 2 : b + 2] - x[a:b]))
    for end, a, b in ((0, 2, 3), (-1, -3, -4)):
        d[end] = x[end] - (x[a] + (x[a] - x[b]) * (t[end] - t[a]) / (t[a] - t[b]))
    return d


def _judged(t: FloatArray) -> NDArray[np.bool_]:
    """The samples whose neighbours used by `_deviation` are within ``GAP_STEPS`` steps."""
    steps = np.diff(t)
    close = steps <= GAP_STEPS * float(np.median(steps))
    ok = np.zeros(t.size, dtype=bool)
    ok[1:-1] = close[:-1] & close[1:]
    ok[0] = bool(close[:3].all())
    ok[-1] = bool(close[-3:].all())
    return ok
