"""``theodolite-comp simulate OUT_BAG ...``: write a simulated scenario as a rosbag2.

Writes the CONTRACT topics, the truth (``OUT_BAG/simulation/truth.json`` and
``truth.npz``) and a parameter file for ``theodolite-comp regress OUT_BAG
--config OUT_BAG/simulation/theodolite_comp.yaml``. Prints a summary on
stdout and progress on stderr. Bad input (an unknown sea state, a negative
duration or rate, an existing output path) exits 2 with a one-line reason
before anything is written.
"""

from __future__ import annotations

import argparse
import math
import os
from dataclasses import replace

import numpy as np

from theodolite_comp.credentials import mask_url
from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.progress import ProgressLine
from theodolite_comp.simulation.bag_output import check_output_path, write_scenario_bag
from theodolite_comp.simulation.error_model import (
    MOTION_ERROR_GAIN_UNITS,
    MOTION_ERROR_SYNTAX,
    ErrorModel,
    MotionError,
)
from theodolite_comp.simulation.live import PublishOptions, publish_scenario
from theodolite_comp.simulation.scenario import Rates, Scenario, ScenarioConfig, simulate
from theodolite_comp.simulation.targets import AircraftTrack

#: --errors choices.
ERROR_CHOICES: tuple[str, ...] = ("default", "random", "none")


def _rates(text: str) -> dict[str, float]:
    """``attitude=50,gps=5,theodolite=10`` (any subset) or three numbers ``50,5,10``."""
    parts = [p.strip() for p in text.split(",") if p.strip()]
    keys = ("attitude", "gps", "theodolite")
    out: dict[str, float] = {}
    if parts and all("=" not in p for p in parts):
        if len(parts) != 3:
            raise InputError(
                f"--rates: expected attitude,gps,theodolite in Hz or key=value, got {text!r}"
            )
        pairs = list(zip(keys, parts, strict=True))
    else:
        pairs = []
        for p in parts:
            key, sep, value = p.partition("=")
            if not sep or key.strip() not in keys:
                raise InputError(
                    f"--rates: expected key=Hz with key in {', '.join(keys)}, got {p!r}"
                )
            pairs.append((key.strip(), value))
    for key, value in pairs:
        try:
            out[key] = float(value)
        except ValueError:
            raise InputError(f"--rates: {key} rate is not a number: {value!r}") from None
    return out


def _triple_arcsec(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise InputError(
            f"--bias: expected three numbers R,P,H in arcseconds, got {text!r}"
        ) from None
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise InputError(f"--bias: expected three finite numbers R,P,H in arcseconds, got {text!r}")
    return (values[0] * ARCSEC, values[1] * ARCSEC, values[2] * ARCSEC)


def _scenario_arguments(p: argparse.ArgumentParser) -> None:
    """The bag, the scenario's kind, sea state, length, seed, rates and clocks."""
    p.add_argument("out_bag", metavar="OUT_BAG", help="bag directory to create (must not exist)")
    p.add_argument(
        "--kind", choices=("swing_table", "pre_mission", "mission"), default="pre_mission"
    )
    p.add_argument("--sea-state", type=int, default=3, help="WMO sea state 1-5 (default 3)")
    p.add_argument("--duration", type=float, default=600.0, help="scenario length, s (default 600)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    p.add_argument(
        "--rates",
        default="",
        help="sampling rates in Hz: attitude=50,gps=5,theodolite=10 (any subset) or 50,5,10",
    )
    p.add_argument(
        "--clock-offset", type=float, default=0.0, help="theodolite clock minus attitude clock, s"
    )
    p.add_argument(
        "--power-on",
        type=float,
        default=1800.0,
        help="attitude system on-time at the start, s (default 1800)",
    )


def _error_arguments(p: argparse.ArgumentParser) -> None:
    """The attitude system's errors and the noise."""
    p.add_argument(
        "--errors",
        choices=ERROR_CHOICES,
        default="default",
        help="attitude-system errors: the reference system (default), one drawn from --seed, "
        "or none",
    )
    p.add_argument("--bias", type=str, default=None, help="constant bias only: R,P,H in arcseconds")
    units = ", ".join(f"{k} {v}" for k, v in MOTION_ERROR_GAIN_UNITS.items() if k != "none")
    p.add_argument(
        "--motion-error",
        type=str,
        default="none",
        metavar=MOTION_ERROR_SYNTAX,
        help="add an attitude error that follows the motion: gain·x per axis (roll, pitch, "
        "heading), on top of --errors/--bias. x by FORM: swing ΔR,ΔP,ΔR (swing about the "
        "static list/trim); rate dR/dt,dP/dt,dR/dt; acceleration d²R/dt²,d²P/dt²,d²R/dt²; "
        "rectified |ΔR|,|ΔP|,|ΔR|; squared ΔR²,ΔP²,ΔR²; product ΔR·ΔP on all three; delayed "
        "ΔR,ΔP,ΔR at t - DELAY_S (default 0.1 s); flexure ΔR,ΔP,ΔR advanced by PHASE_DEG at "
        "the roll period (default: a phase drawn per seed, so a calibration and a mission "
        "differ). Gains G_R,G_P,G_H in SI units: "
        f"{units}; e.g. swing:2e-4,2e-4,1e-4 (default none)",
    )
    p.add_argument("--no-noise", action="store_true", help="turn off every noise")


def _topic_arguments(p: argparse.ArgumentParser) -> None:
    """Which attitude topics the bag carries."""
    p.add_argument("--imu", action="store_true", help="also write the imu topic (sensor_msgs/Imu)")
    p.add_argument(
        "--no-attitude", action="store_true", help="omit the attitude topic (use with --imu)"
    )


def _geometry_arguments(p: argparse.ArgumentParser) -> None:
    """The targets, the true motion, the start and the refraction."""
    p.add_argument(
        "--layout",
        choices=("planned", "coastal"),
        default="planned",
        help="cooperative targets: 'planned' in every Eq. 8 sector (the paper's §4a), or "
        "'coastal': shore markers 1-2° up and GPS targets about 10° up where the coast "
        "and the sky put them (default planned)",
    )
    p.add_argument(
        "--underway",
        action="store_true",
        help="pre_mission: observe the targets steaming (legs and turns at --speed) "
        "instead of moored",
    )
    p.add_argument(
        "--motion",
        choices=("simulated", "recorded"),
        default="simulated",
        help="true motion: sea-state sinusoids, or the R/V Palmer's recorded Seapath log "
        "(its roll, pitch, heading, heave and track; --heading, --latitude, --longitude "
        "are then the recording's)",
    )
    p.add_argument(
        "--recording-start",
        type=float,
        default=0.0,
        metavar="S",
        help="with --motion recorded: start this far into the recording, s",
    )
    p.add_argument(
        "--target-sway",
        default=None,
        metavar="E,N,U[:PERIOD_S]",
        help="mission: the aircraft's own sway about its track, amplitudes east, north, up "
        "in m, period in s (default 12)",
    )
    p.add_argument("--heading", type=float, default=45.0, help="initial heading, deg")
    p.add_argument("--speed", type=float, default=5.0, help="speed when underway (mission), m/s")
    p.add_argument("--latitude", type=float, default=30.0, help="start latitude of T, deg")
    p.add_argument("--longitude", type=float, default=122.0, help="start longitude of T, deg")
    p.add_argument(
        "--refraction", type=float, default=0.0, help="refraction coefficient k (0: none)"
    )


def _output_arguments(p: argparse.ArgumentParser) -> None:
    """The parameter file's database and the progress."""
    p.add_argument(
        "--database-url",
        default="sqlite:///regression.db",
        help="database_url of the parameter file",
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


def _live_arguments(p: argparse.ArgumentParser) -> None:
    """Publishing over ROS 2 after the bag is written."""
    p.add_argument(
        "--live",
        action="store_true",
        help="after writing the bag, also publish the scenario over ROS 2 (stamped "
        "with the wall clock), for the nodes; uses the environment's DDS settings",
    )
    p.add_argument(
        "--rate-factor",
        type=float,
        default=1.0,
        metavar="X",
        help="with --live: scenario seconds per wall-clock second (default 1)",
    )
    p.add_argument(
        "--wait-for-subscribers",
        type=int,
        default=0,
        metavar="N",
        help="with --live: wait for N subscribers on every topic first",
    )


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``simulate`` parser."""
    p = subparsers.add_parser(
        "simulate",
        help="write a simulated scenario (swing table, pre-mission, mission) as a rosbag2",
        description="Simulate ship motion, attitude-system errors, two GPS antennas and the "
        "theodolite, and write them as a rosbag2 with the truth and a parameter file in "
        "OUT_BAG/simulation/.",
    )
    _scenario_arguments(p)
    _error_arguments(p)
    _topic_arguments(p)
    _geometry_arguments(p)
    _output_arguments(p)
    _live_arguments(p)
    p.set_defaults(handler=run)


def _numbers(option: str, text: str, count: int) -> list[float]:
    """``count`` comma-separated finite numbers of an option, else InputError naming it."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise InputError(f"{option}: expected {count} number(s) separated by commas, got {text!r}")
    return values


def build_config(args: argparse.Namespace) -> ScenarioConfig:
    """The ScenarioConfig of the command line (checks every value)."""
    rates = Rates(**_rates(args.rates)) if args.rates else Rates()
    if args.bias is not None:
        errors = ErrorModel.constant(_triple_arcsec(args.bias))
    elif args.errors == "none":
        errors = ErrorModel.zero()
    elif args.errors == "random":
        if args.seed < 0:
            raise InputError(f"seed: expected an integer >= 0, got {args.seed!r}")
        errors = ErrorModel.random(np.random.default_rng([args.seed, 1]))
    else:
        errors = ErrorModel()
    motion_error = MotionError.parse(args.motion_error, name="--motion-error")
    if motion_error.form != "none":
        errors = replace(errors, motion=motion_error)
    aircraft = AircraftTrack()
    if args.target_sway is not None:
        amplitudes, _, period = args.target_sway.partition(":")
        sway = _numbers("--target-sway", amplitudes, 3)
        aircraft = AircraftTrack(
            sway_m=(sway[0], sway[1], sway[2]),
            sway_period_s=_numbers("--target-sway", period, 1)[0] if period else 12.0,
        )
    return ScenarioConfig(
        kind=args.kind,
        aircraft=aircraft,
        sea_state=args.sea_state,
        duration_s=args.duration,
        seed=args.seed,
        rates=rates,
        power_on_s=args.power_on,
        clock_offset_s=args.clock_offset,
        errors=errors,
        noise=not args.no_noise,
        heading_deg=args.heading,
        speed_mps=args.speed,
        origin_latitude_deg=args.latitude,
        origin_longitude_deg=args.longitude,
        refraction_k=args.refraction,
        database_url=args.database_url,
        layout=args.layout,
        underway=args.underway,
        motion_source=args.motion,
        recording_start_s=args.recording_start,
    )


def run(args: argparse.Namespace) -> int:
    """Handler of ``simulate``."""
    out = check_output_path(args.out_bag)
    if args.live and not (math.isfinite(args.rate_factor) and args.rate_factor > 0):
        raise InputError(f"--rate-factor: expected a number > 0, got {args.rate_factor}")
    if args.no_attitude and not args.imu:
        raise InputError("--no-attitude needs --imu: the bag must carry an attitude topic")
    config = build_config(args)
    scenario = simulate(config)
    with ProgressLine("simulate: writing bag", enabled=not args.quiet) as progress:
        summary = write_scenario_bag(
            scenario,
            out,
            storage=args.storage,
            attitude=not args.no_attitude,
            imu=args.imu,
            progress=progress,
        )
    truth = scenario.truth
    bias = ", ".join(f"{v / ARCSEC:+.2f}" for v in truth.constant_bias)
    print(f"wrote {summary.path} ({summary.storage})")
    for topic, count in summary.counts.items():
        print(f"  {topic}: {count} messages")
    print(
        f"kind {config.kind}, sea state {config.sea_state}, Ks {truth.ks:.3f}, seed {config.seed}"
    )
    print(f"injected constant bias (ErrR, ErrP, ErrH): {bias} arcsec")
    motion = scenario.config.errors.motion
    if motion.form != "none":
        period = f" (period {motion.period_s:.2f} s)" if motion.period_s is not None else ""
        print(f"injected motion-correlated error: {motion.text()}{period}")
    print(f"truth: {summary.truth_dir}")
    print(f"parameters: {summary.parameters_file}")
    if mask_url(args.database_url) != args.database_url:
        print(
            "  its database_url has the password masked (***): give the URL again with "
            "--database-url to the commands that store or read results"
        )
    if args.live:
        publish_live(scenario, args)
    return 0


def publish_live(scenario: Scenario, args: argparse.Namespace) -> None:
    """Publish the scenario over ROS 2 too (the environment's DDS settings), stamped now."""
    print(
        f"publishing live at {args.rate_factor:g}x real time (ROS_DOMAIN_ID="
        f"{os.environ.get('ROS_DOMAIN_ID', '0')}) ...",
        flush=True,
    )
    options = PublishOptions(
        rate_factor=args.rate_factor, restamp=True, imu=args.imu, attitude=not args.no_attitude
    )
    counts = publish_scenario(scenario, options, wait_for_subscribers=args.wait_for_subscribers)
    print("published: " + ", ".join(f"{t} {n}" for t, n in counts.items()))
