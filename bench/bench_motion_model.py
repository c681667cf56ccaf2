"""What the motion-term model (issue 15) costs, side by side with the constant model.

One simulated pre-mission recording (sea state 4, 10 min, the reference
attitude system with a motion-correlated part) is calibrated as configured
(``motion_terms: auto``) and with the constant model (``motion_terms: none``);
one mission stream (1 h at 10 Hz) is compensated with each result through the
one compensation path (``compensate_measurements``: interpolation, the
attitude rates, Eq. 6/16, the uncertainty). Printed: the best wall time of a
few repeats, the ratio motion/constant, the terms kept, and the compensated
RMS against the simulator's truth (the reason to pay).

Usage: ``python bench/bench_motion_model.py [--repeats K] [--mission-s S]``
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))

from motion_scenarios import NO_MOTION
from scenario_series import scenario_inputs

from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.procedure.calibration import regress
from theodolite_comp.simulation.error_model import MotionError
from theodolite_comp.simulation.scenario import simulate


def best_of(fn: Callable[[], object], repeats: int) -> tuple[float, object]:
    best, out = math.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--mission-s", type=float, default=3600.0)
    args = parser.parse_args()
    errors = dataclasses.replace(
        NO_MOTION, motion=MotionError("acceleration", (1.8e-3, 1.8e-3, 1.2e-3))
    )
    pre = scenario_inputs(
        simulate(kind="pre_mission", sea_state=4, duration_s=600.0, seed=7, errors=errors)
    )
    mission = scenario_inputs(
        simulate(kind="mission", sea_state=4, duration_s=args.mission_s, seed=8, errors=errors)
    )
    obs = pre.observations()
    gps = pre.gps_epochs()
    print(
        f"pre-mission: {len(obs)} observations; mission: {len(mission.theodolite)} measurements, "
        f"{len(mission.attitude)} attitude samples"
    )
    rows = []
    for name, terms in (("constant model", "none"), ("motion model", "auto")):
        settings = dataclasses.replace(pre.settings, motion_terms=terms)
        t_cal, outcome = best_of(functools.partial(regress, obs, settings, gps), args.repeats)
        result = outcome.result  # type: ignore[attr-defined]
        model = AttitudeErrorModel.from_estimate(result, name)
        model = dataclasses.replace(model, time_offset=outcome.time_offset)  # type: ignore[attr-defined]
        t_comp, batch = best_of(functools.partial(mission.compensate, model), args.repeats)
        rms = mission.rms_after_arcsec(batch)  # type: ignore[arg-type]
        rows.append((name, t_cal, t_comp, rms, result.motion_terms))
    floor = mission.floor_rms_arcsec()
    head = f"{'calibration, s':>15} {'compensation, s':>16} {'per measurement, µs':>20}"
    print(f"{'':16} {head}  RMS after A/E, ″")
    n = len(mission.theodolite)
    for name, t_cal, t_comp, rms, _ in rows:
        print(
            f"{name:16} {t_cal:15.3f} {t_comp:16.3f} {1e6 * t_comp / n:20.2f}  "
            f"{rms[0]:.2f} / {rms[1]:.2f}"
        )
    (_, c_cal, c_comp, c_rms, _), (_, m_cal, m_comp, m_rms, terms) = rows
    print(f"{'ratio motion/constant':16} {m_cal / c_cal:15.2f} {m_comp / c_comp:16.2f}")
    print(f"terms kept: {', '.join(terms) or 'none'}")
    print(
        f"constant-bias floor {floor[0]:.2f} / {floor[1]:.2f} ″: motion model "
        f"{m_rms[0] / floor[0]:.3f} / {m_rms[1] / floor[1]:.3f} of it, constant model "
        f"{c_rms[0] / floor[0]:.3f} / {c_rms[1] / floor[1]:.3f}"
    )


if __name__ == "__main__":
    main()
