"""Benchmark of the method's hot paths on 10⁶ samples.

Runs the segmented dual regression (observation checks, partials, Eq. 7-9) and
the compensation (linearized, the default, and exact) and prints, side by
side, the best wall time of a few repeats, the throughput, the peak memory
allocated during one run (tracemalloc, which numpy reports its buffers to),
and the target.

Usage: ``python bench/bench_method.py [--samples N] [--repeats K]``
"""

from __future__ import annotations

import argparse
import gc
import math
import time
import tracemalloc
from collections.abc import Callable

import numpy as np

from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.method.compensation import compensate
from theodolite_comp.method.partials import attitude_partials
from theodolite_comp.method.residuals import Observations
from theodolite_comp.method.segmented_regression import (
    SegmentedRegressionResult,
    segmented_regression,
)

TARGETS = {
    "segmented regression": 1.0,
    "compensation (linearized)": 0.5,
    "compensation (exact)": 0.5,
}


def make_data(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Swinging attitude, targets all round, Eq. 6 residuals with 5″ noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.02
    data = {
        "A": rng.uniform(0.0, 2 * math.pi, n),
        "E": np.radians(rng.uniform(-5.0, 65.0, n)),
        "R": np.radians(3.0) * np.sin(2 * math.pi * t / 9.0),
        "P": np.radians(2.0) * np.sin(2 * math.pi * t / 7.0 + 1.0),
        "H": np.full(n, np.radians(198.0)),
    }
    p = attitude_partials(data["A"], data["E"], data["R"], data["P"])
    er, ep, eh = 15 * ARCSEC, -20 * ARCSEC, 50 * ARCSEC
    data["err_a"] = p.dar * er + p.dap * ep + eh + rng.normal(0.0, 5 * ARCSEC, n)
    data["err_e"] = p.der * er + p.dep * ep + rng.normal(0.0, 5 * ARCSEC, n)
    return data


def measure(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """(best seconds over repeats, peak MiB of one traced run)."""
    best = math.inf
    for _ in range(repeats):
        gc.collect()
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    gc.collect()
    tracemalloc.start()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return best, peak / 2**20


def main() -> None:
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    n = args.samples
    d = make_data(n)
    model = AttitudeErrorModel(15 * ARCSEC, -20 * ARCSEC, 50 * ARCSEC, calibration_id="bench")

    def regress() -> SegmentedRegressionResult:
        obs = Observations(
            A=d["A"], E=d["E"], R=d["R"], P=d["P"], H=d["H"], err_a=d["err_a"], err_e=d["err_e"]
        )
        return segmented_regression(obs)

    def comp_lin() -> object:
        return compensate(d["A"], d["E"], d["R"], d["P"], d["H"], calibration=model)

    def comp_exact() -> object:
        return compensate(d["A"], d["E"], d["R"], d["P"], d["H"], calibration=model, method="exact")

    rows = []
    for name, fn in (
        ("segmented regression", regress),
        ("compensation (linearized)", comp_lin),
        ("compensation (exact)", comp_exact),
    ):
        seconds, peak = measure(fn, args.repeats)
        rows.append((name, seconds, n / seconds, peak, TARGETS[name]))

    res = regress()
    print(f"theodolite_comp method benchmark: {n:,} samples, best of {args.repeats}")
    header = f"{'path':<27}{'seconds':>9}{'samples/s':>14}{'peak MiB':>10}{'target s':>10}  ok"
    print(header)
    print("-" * len(header))
    for name, seconds, rate, peak, target in rows:
        ok = "yes" if seconds < target else "NO"
        print(f"{name:<27}{seconds:>9.3f}{rate:>14,.0f}{peak:>10.1f}{target:>10.2f}  {ok}")
    print(
        f"(regression result: ErrR={res.errors.roll / ARCSEC:.2f}″ "
        f"ErrP={res.errors.pitch / ARCSEC:.2f}″ "
        f"ErrH={res.errors.heading / ARCSEC:.2f}″; true 15, -20, 50)"
    )


if __name__ == "__main__":
    main()
