"""``theodolite-comp plan --config CFG --heading DEG``: what the configured targets determine.

For the targets of the parameter file, seen from the station T (``--position``,
or the first GPS fix of ``--bag`` through its lever arm) at a ship heading:
each target's direction, the Eq. 8 segments it fills, the segments none
fills and the headings that would bring a target into them, and the joint
fit's expected standard errors for an observation of ``--samples`` per
target (:mod:`theodolite_comp.procedure.target_planning`). ``--plot FILE``
draws the targets over the sectors of the four partials. Exit 0 when the
geometry determines every attitude error (by the paper's segments or
jointly), 1 when it does not.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from theodolite_comp.commands.common import (
    add_config_argument,
    check_json_target,
    human_stream,
    settings_of,
    write_json,
)
from theodolite_comp.errors import InputError
from theodolite_comp.io.bag_reading import read_bag_data
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.geodesy import Geodetic, ecef_to_geodetic
from theodolite_comp.method.partials import attitude_partials
from theodolite_comp.method.target_sectors import SEGMENTS
from theodolite_comp.procedure.observations import station_track
from theodolite_comp.procedure.target_planning import TargetPlan, plan_targets


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``plan`` parser."""
    p = subparsers.add_parser(
        "plan",
        help="which Eq. 8 segments the configured targets fill at a heading, and which "
        "headings would fill the rest",
        description="Plan a calibration: for the targets of CFG seen from the station at "
        "--heading, the segments of Eq. 8 each fills, the segments left empty and the ship "
        "headings that would fill them, and whether a joint fit determines every attitude "
        "error. Exit 0 when the geometry determines them, 1 when it does not.",
    )
    add_config_argument(p)
    p.add_argument("--heading", type=float, required=True, metavar="DEG", help="ship heading, deg")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument(
        "--position",
        metavar="LAT,LON,H",
        help="station T: latitude and longitude (deg, WGS-84) and ellipsoidal height (m)",
    )
    where.add_argument(
        "--bag", type=Path, help="take T from the first usable fix of this bag's gps1/fix"
    )
    p.add_argument("--roll", type=float, default=0.0, metavar="DEG", help="static list, deg")
    p.add_argument("--pitch", type=float, default=0.0, metavar="DEG", help="static trim, deg")
    p.add_argument(
        "--samples",
        type=int,
        default=200,
        metavar="N",
        help="samples per target for the expected standard errors (default 200: 20 s at 10 Hz)",
    )
    p.add_argument("--json", metavar="FILE", help="also write the plan as JSON ('-': stdout)")
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="draw the targets on the sectors")
    p.set_defaults(handler=run)


def _position(text: str) -> Geodetic:
    parts = [v.strip() for v in text.split(",")]
    try:
        lat, lon, h = (float(v) for v in parts)
    except ValueError:
        msg = f"--position: expected LAT,LON,H (deg, deg, m), got {text!r}"
        raise InputError(msg) from None
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 360.0 and math.isfinite(h)):
        msg = f"--position: latitude/longitude out of range or height not finite: {text!r}"
        raise InputError(msg)
    return Geodetic(math.radians(lat), math.radians(lon), h)


def _station_from_bag(args: argparse.Namespace) -> Geodetic:

    settings = settings_of(args)
    data = read_bag_data(args.bag, need_gps=True)
    track = station_track(data.gps1, data.gps2, data.attitude, settings)
    stamps = data.attitude.stamp_ns
    ecef, ok = track.at(stamps)
    if not np.any(ok):
        msg = f"--bag {args.bag}: no epoch with both attitude and a GPS fix to place T"
        raise InputError(msg)
    first = ecef[np.flatnonzero(ok)[0]].reshape(1, 3)
    geo = ecef_to_geodetic(first)
    return Geodetic(
        float(np.asarray(geo.lat).ravel()[0]),
        float(np.asarray(geo.lon).ravel()[0]),
        float(np.asarray(geo.h).ravel()[0]),
    )


def plan_document(plan: TargetPlan, max_sigma: float) -> dict[str, object]:
    """The plan as JSON (degrees and arcseconds for people, as in the text)."""
    return {
        "heading_deg": math.degrees(plan.heading),
        "targets": [
            {
                "target_id": v.target.target_id,
                "azimuth_deg": math.degrees(v.azimuth),
                "elevation_deg": math.degrees(v.elevation),
                "slant_range_m": v.slant_range_m,
                "deck_azimuth_deg": math.degrees(v.deck_azimuth),
                "deck_elevation_deg": math.degrees(v.deck_elevation),
                "segments": list(v.segments),
            }
            for v in plan.views
        ],
        "missing_segments": list(plan.missing),
        "headings_to_fill": {
            segment: [
                {
                    "target_id": tid,
                    "headings_deg": [
                        [math.degrees(i.start), math.degrees(i.end)] for i in intervals
                    ],
                }
                for tid, intervals in advice
            ]
            for segment, advice in plan.headings.items()
        },
        "samples_per_target": plan.samples_per_target,
        "joint_sigma_arcsec": [s / ARCSEC if math.isfinite(s) else None for s in plan.joint_sigmas],
        "determined": all(math.isfinite(s) and s <= max_sigma for s in plan.joint_sigmas),
    }


def run(args: argparse.Namespace) -> int:
    """Handler of ``plan``."""
    settings = settings_of(args)
    check_json_target(args)
    if args.samples < 1:
        msg = f"--samples: expected an integer >= 1, got {args.samples}"
        raise InputError(msg)
    if not settings.targets:
        msg = f"{settings.source}: no targets configured (target_ids is empty)"
        raise InputError(msg)
    station = _position(args.position) if args.position else _station_from_bag(args)
    plan = plan_targets(
        settings,
        station,
        math.radians(args.heading),
        roll=math.radians(args.roll),
        pitch=math.radians(args.pitch),
        samples_per_target=args.samples,
    )
    max_sigma = settings.max_estimate_sigma_arcsec * ARCSEC
    print(plan.describe(max_sigma), file=human_stream(args))
    document = plan_document(plan, max_sigma)
    if args.json:
        write_json(document, args.json)
    if args.plot:
        plot_target_plan(plan, args.plot, eps=(settings.epsilon_roll, settings.epsilon_pitch))
        print(f"plot: {args.plot}", file=human_stream(args))
    return 0 if document["determined"] else 1


def plot_target_plan(plan: TargetPlan, path: Path, *, eps: tuple[float, float]) -> Path:
    """The targets' deck directions over the sectors where each partial vanishes (PNG)."""
    # matplotlib only when a plot is asked for: it costs a second of start-up.
    from matplotlib.figure import Figure  # noqa: PLC0415

    a = np.radians(np.arange(0.0, 360.0, 0.5))
    e_max = max(20.0, max(math.degrees(v.deck_elevation) for v in plan.views) + 5.0)
    e = np.radians(np.arange(-5.0, e_max, 0.25))
    grid_e, grid_a = np.meshgrid(e, a, indexing="ij")
    p = attitude_partials(grid_a, grid_e, plan.roll, plan.pitch)
    fig = Figure(figsize=(11.0, 5.5), layout="constrained")
    ax = fig.subplots()
    colors = {"dAR": "tab:blue", "dAP": "tab:orange", "dER": "tab:green", "dEP": "tab:red"}
    for (segment, partial, kind, _), color in zip(SEGMENTS, colors.values(), strict=True):
        z = np.abs(getattr(p, partial.lower()))
        bound = eps[0] if kind == "roll" else eps[1]
        ax.contourf(
            np.degrees(grid_a),
            np.degrees(grid_e),
            z,
            levels=[0.0, bound],
            colors=[color],
            alpha=0.35,
        )
        ax.plot(
            [],
            [],
            color=color,
            linewidth=8,
            alpha=0.35,
            label=f"|{partial}| ≤ {bound:g}: {segment}",
        )
    for v in plan.views:
        ax.plot(math.degrees(v.deck_azimuth), math.degrees(v.deck_elevation), "k^")
        ax.annotate(
            v.target.target_id,
            (math.degrees(v.deck_azimuth), math.degrees(v.deck_elevation)),
            textcoords="offset points",
            xytext=(4, 4),
        )
    ax.set_xlim(0.0, 360.0)
    ax.set_xlabel("deck azimuth A (°, from the bow, clockwise)")
    ax.set_ylabel("deck elevation E (°)")
    ax.set_title(
        f"targets at heading {math.degrees(plan.heading):.1f}° and the Eq. 8 sectors "
        f"(missing: {', '.join(plan.missing) or 'none'})"
    )
    ax.legend(loc="upper right", fontsize="small")
    fig.savefig(path, dpi=100)
    return path
