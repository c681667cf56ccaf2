"""The mission measures its own motion-correlated error (issue 20): the whole sweep, its figures.

Every case calibrates a 10 min pre-mission recording as configured (motion terms on)
and compensates a 5 min mission (the next seed) four ways, each against the
mission's truth (``test/in_mission_scenarios.py``): the constant model, the
calibration's terms as they are, the in-mission estimate offline (smoothed, what
``compensate`` does) and as the node runs it (causal, judged after its first 2
minutes); ratios to the mission's constant-bias floor, and how many errors the
outputs' σ covers.

* the failing family: a flexure (4″, 3″, 8″ on roll, pitch, heading at the sea
  state's swing) whose phase to the roll is drawn per run; sea states 2-5, moored and
  underway, planned and coastal layouts, ``--seeds`` seeds (3: 48 cases);
* errors that follow the motion (the earlier forms) at sea states 2 and 4;
* no motion error; an aircraft swaying 0.5 m at 12 s (the terms right); a flat sea;
* an hour's mission under way (18 km from its start): no motion error, the swing
  error, the flexure.

Goals (issue 20): the family <= 0.8 (azimuth) and <= 1.0 (elevation) of the floor
offline, <= 0.85 (azimuth) live; the others no worse than the calibration's terms by
more than 0.05 of the floor, <= 1.02 without motion error; 60-76 % within 1σ and
90-98 % within 2σ. Prints every case and a summary; exits 1 if a goal is missed.

Usage: ``python bench/bench_in_mission.py [--seeds N]``
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))

from in_mission_scenarios import InMissionCase, run_in_mission_case
from motion_scenarios import GAINS, NO_MOTION, error_model

from theodolite_comp.simulation.error_model import ErrorModel
from theodolite_comp.simulation.targets import AircraftTrack

WAYS = ("constant", "terms", "smoothed", "causal")


def summary(title: str, cases: list[InMissionCase]) -> dict[str, np.ndarray]:
    """Print the max and mean ratio of each way, and the σ coverage; return the maxima."""
    print(f"\n{title}: {len(cases)} cases (ratio to the constant-bias floor, azimuth/elevation)")
    worst = {}
    for way in WAYS:
        r = np.array([[c.ratio(way, 0), c.ratio(way, 1)] for c in cases])
        one = np.array([c.outcomes[way].within_1sigma for c in cases])
        two = np.array([c.outcomes[way].within_2sigma for c in cases])
        worst[way] = r.max(axis=0)
        print(
            f"  {way:<9} max {r[:, 0].max():.3f}/{r[:, 1].max():.3f}  mean "
            f"{r[:, 0].mean():.3f}/{r[:, 1].mean():.3f}   within 1σ {one.min():.2f}-{one.max():.2f}"
            f", 2σ {two.min():.2f}-{two.max():.2f}"
        )
    return worst


def flexure_family(seeds: int, failures: list[str]) -> None:
    """The failing family: the sweep, its goals, the σ's coverage."""
    family = []
    for ss, underway, layout, s in itertools.product(
        (2, 3, 4, 5), (False, True), ("planned", "coastal"), range(1, seeds + 1)
    ):
        case = run_in_mission_case(
            ss, 1000 * ss + 10 * s + int(underway), layout=layout, underway=underway
        )
        family.append(case)
        print(case.line(), f"[{case.report.estimate.status}]", flush=True)
    worst = summary("phase-changing flexure", family)
    if worst["smoothed"][0] > 0.8 or worst["smoothed"][1] > 1.0 or worst["causal"][0] > 0.85:
        failures.append("the flexure family above its goal")
    for way, c in itertools.product(("smoothed", "causal"), family):
        o = c.outcomes[way]
        one_ok = all(0.60 <= v <= 0.76 for v in o.within_1sigma)
        if not one_ok or not all(0.90 <= v <= 0.98 for v in o.within_2sigma):
            failures.append(f"{c.label} {way}: σ covers {o.within_1sigma}, {o.within_2sigma}")


def following_forms(failures: list[str]) -> None:
    """Errors that follow the motion: no worse than the calibration's terms."""
    follows = []
    for form, ss in itertools.product(GAINS, (2, 4)):
        case = run_in_mission_case(ss, 700 + ss, errors=error_model(form))
        follows.append(case)
        delta = [
            case.ratio(w, a) - case.ratio("terms", a)
            for w, a in itertools.product(("smoothed", "causal"), (0, 1))
        ]
        print(f"{form:<12} {case.line()}  worst Δ {max(delta):+.3f}", flush=True)
        if max(delta) > 0.05:
            failures.append(f"{form} ss{ss}: {max(delta):+.3f} beyond the calibration's terms")
    summary("errors that follow the motion", follows)


def neutral_cases(failures: list[str]) -> None:
    """No motion error, an object's own sway, a flat sea."""
    plain = [run_in_mission_case(ss, 800 + ss, errors=NO_MOTION) for ss in (2, 3, 4, 5)]
    worst = summary("no motion error", plain)
    if max(worst["smoothed"].max(), worst["causal"].max()) > 1.02:
        failures.append("no motion error: above 1.02 of the floor")
    sway = AircraftTrack(sway_m=(0.5, 0.0, 0.0))
    swaying = [
        run_in_mission_case(ss, 800 + ss, errors=ErrorModel(), aircraft=sway) for ss in (2, 3, 4, 5)
    ]
    summary("an aircraft swaying 0.5 m at 12 s (the reference system's swing error)", swaying)
    for c, way, a in itertools.product(swaying, ("smoothed", "causal"), (0, 1)):
        if c.ratio(way, a) > 1.02 * c.ratio("terms", a):
            failures.append(f"sway {c.label} {way}: above 1.02 of the calibration's terms")
    flat = run_in_mission_case(1, 901)
    print(f"\nflat sea: {flat.line()}  [{flat.report.estimate.status}]")
    if flat.report.estimate.status != "prior: too little motion":
        failures.append("flat sea: the calibration's terms not kept")


def long_missions(failures: list[str]) -> None:
    """An hour under way (six legs, five turns, 18 km from its start): no motion error, the
    reference system's swing error, the flexure; the same goals as the 5 min missions."""
    cases = {
        "no motion error": run_in_mission_case(3, 833, errors=NO_MOTION, mission_s=3600.0),
        "swing error": run_in_mission_case(3, 833, errors=ErrorModel(), mission_s=3600.0),
        "flexure": run_in_mission_case(4, 4051, mission_s=3600.0),
    }
    print("\nan hour's mission under way:")
    for name, c in cases.items():
        print(f"  {name:<16} {c.line()}  [{c.report.estimate.status}]", flush=True)
    for way, a in itertools.product(("smoothed", "causal"), (0, 1)):
        if cases["no motion error"].ratio(way, a) > 1.02:
            failures.append(f"an hour's mission, no motion error, {way}: above 1.02")
        swing = cases["swing error"]
        if swing.ratio(way, a) > swing.ratio("terms", a) + 0.05:
            failures.append(f"an hour's mission, swing error, {way}: beyond the terms")
    flexure = cases["flexure"]
    if flexure.ratio("smoothed", 0) > 0.8 or flexure.ratio("causal", 0) > 0.85:
        failures.append("an hour's mission, flexure: azimuth above its goal")
    if max(flexure.ratio(w, 1) for w in ("smoothed", "causal")) > 1.0:
        failures.append("an hour's mission, flexure: elevation above the floor")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    args = parser.parse_args()
    start = time.perf_counter()
    failures: list[str] = []
    flexure_family(args.seeds, failures)
    following_forms(failures)
    neutral_cases(failures)
    long_missions(failures)
    print(f"\n{time.perf_counter() - start:.0f} s")
    for f in failures:
        print(f"MISSED: {f}")
    print("every goal met" if not failures else f"{len(failures)} goal(s) missed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
