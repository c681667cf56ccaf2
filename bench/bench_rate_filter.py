"""How far the causal attitude rates are from the centred ones (issue 23, item 3).

Simulated missions (sea states 3 and 5, and the recorded Seapath motion; the
simulator's attitude with its noise, at 20, 50 and 200 Hz; the theodolite at
10 Hz) are differentiated by both fits (``attitude_derivatives``, centred;
``causal_attitude_derivatives``, one-sided) at the measurement epochs, and
compensated by the one path (``compensate_measurements``) under a calibration
with motion terms in the rates and accelerations, once with each
``rate_filter``. Printed, per mission: the RMS of causal minus centred rate and
acceleration (roll, pitch) relative to the centred RMS, the RMS and max
difference of the compensated azimuth and elevation, arcsec, and beside them
the RMS of what the motion terms themselves change (the same calibration
without its terms), for scale.

Usage: ``python bench/bench_rate_filter.py [--duration-s S]``
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))

from motion_scenarios import RATE_TERMS
from scenario_series import scenario_inputs

from theodolite_comp.method.angles import ARCSEC, to_arcsec, wrap_pi
from theodolite_comp.method.attitude import attitude_derivatives, causal_attitude_derivatives
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.method.compensation import COMPENSATED
from theodolite_comp.procedure.compensation_options import CompensationOptions
from theodolite_comp.procedure.stream_compensation import compensate_measurements
from theodolite_comp.simulation.scenario import Rates, simulate

CALIBRATION = AttitudeErrorModel(
    10 * ARCSEC, -6 * ARCSEC, 35 * ARCSEC, calibration_id="bench", motion=RATE_TERMS
)

MISSIONS = (
    ("sea state 3", {"sea_state": 3}),
    ("sea state 5", {"sea_state": 5}),
    ("Seapath", {"motion_source": "recorded", "recording_start_s": 60.0}),
)


def relative_rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b**2)))


def rms_arcsec(d: np.ndarray) -> float:
    return float(np.sqrt(np.mean(to_arcsec(wrap_pi(d)) ** 2)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=300.0)
    args = parser.parse_args()
    print(
        "mission        Hz  rate R/P (rel)      accel R/P (rel)     "
        "ΔA rms/max ″     ΔE rms/max ″    terms A/E ″"
    )
    for name, overrides in MISSIONS:
        for hz in (20.0, 50.0, 200.0):
            scenario = simulate(
                kind="mission",
                duration_s=args.duration_s,
                seed=3,
                rates=dataclasses.replace(Rates(), attitude=hz),
                **overrides,
            )
            inputs = scenario_inputs(scenario)
            att, th = inputs.attitude, inputs.theodolite
            t = (th.stamp_ns - att.stamp_ns[0]) * 1e-9
            ta = (att.stamp_ns - att.stamp_ns[0]) * 1e-9
            inside = (t > ta[0] + 1.0) & (t < ta[-1] - 1.0)
            series = (ta, att.roll, att.pitch, att.heading)
            centred = attitude_derivatives(t[inside], *series)
            causal = causal_attitude_derivatives(t[inside], *series)
            rates = [relative_rms(causal.rate[i], centred.rate[i]) for i in (0, 1)]
            accels = [relative_rms(causal.acceleration[i], centred.acceleration[i]) for i in (0, 1)]
            out = {
                f: compensate_measurements(
                    th, att, CALIBRATION, CompensationOptions(rate_filter=f)
                ).result
                for f in ("centred", "causal")
            }
            bare = compensate_measurements(
                th, att, dataclasses.replace(CALIBRATION, motion=None)
            ).result
            ok = (out["centred"].status == COMPENSATED) & inside
            da = to_arcsec(wrap_pi(out["causal"].azimuth[ok] - out["centred"].azimuth[ok]))
            de = to_arcsec(out["causal"].elevation[ok] - out["centred"].elevation[ok])
            print(
                f"{name:12s} {hz:5.0f}  {rates[0]:.1e}/{rates[1]:.1e}    "
                f"{accels[0]:.1e}/{accels[1]:.1e}    "
                f"{np.sqrt(np.mean(da**2)):.3f}/{np.max(np.abs(da)):.3f}    "
                f"{np.sqrt(np.mean(de**2)):.3f}/{np.max(np.abs(de)):.3f}    "
                f"{rms_arcsec(out['centred'].azimuth[ok] - bare.azimuth[ok]):.2f}/"
                f"{rms_arcsec(out['centred'].elevation[ok] - bare.elevation[ok]):.2f}"
            )


if __name__ == "__main__":
    main()
