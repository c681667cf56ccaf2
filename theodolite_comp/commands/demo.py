"""`theodolite-comp demo`: simulate a campaign and a mission, run the whole method, report."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from theodolite_comp.commands.common import write_json
from theodolite_comp.demo import DemoOptions, run_demo
from theodolite_comp.demo.output import check_target
from theodolite_comp.demo.pipeline import demo_step_count
from theodolite_comp.errors import InputError
from theodolite_comp.progress import Steps


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    defaults = DemoOptions()
    p = subparsers.add_parser(
        "demo",
        help="the whole method on simulated data: campaign, pre-mission, mission, Table 1",
        description="Simulate a swing-table campaign (sea states 1-5) and fill a regression "
        "database, run a pre-mission calibration against its Eq. 14 extrapolation, compensate "
        "three mission segments, then print a report shaped like the paper's Table 1 (against "
        "the simulator's truth, next to two reference estimators and the true-bias floor) and "
        "write plots. About half a minute on two cores; --quick: about 15 s.",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        type=Path,
        default=Path("demo_output"),
        help="output directory, must not exist or be empty (default: demo_output)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace DIR if it is an earlier demo output (never any other directory)",
    )
    p.add_argument("--seed", type=int, default=defaults.seed, metavar="N", help="base seed")
    p.add_argument(
        "--quick",
        action="store_true",
        help="2 shorter runs per sea state and shorter segments (a quick look, and the tests)",
    )
    p.add_argument(
        "--runs",
        type=int,
        default=None,
        metavar="N",
        help=f"swing-table runs per sea state (default {defaults.runs_per_sea_state})",
    )
    p.add_argument(
        "--swing-duration",
        type=float,
        default=None,
        metavar="S",
        help=f"length of a swing-table run, s (default {defaults.swing_duration_s:g})",
    )
    p.add_argument(
        "--mission-duration",
        type=float,
        default=None,
        metavar="S",
        help=f"length of a mission segment, s (default {defaults.mission_duration_s:g})",
    )
    p.add_argument(
        "--warm-up",
        type=float,
        default=None,
        metavar="S",
        help="attitude-system settling time before the pre-mission observations, s "
        f"(default {defaults.warm_up_s:g}, the paper's 30 min; try 120 to see a retry)",
    )
    p.add_argument(
        "--tolerance",
        type=float,
        default=None,
        metavar="ARCSEC",
        help="pre-mission agreement tolerance per axis, ″ (default: the parameter file's "
        "agreement_tolerance_arcsec, 6″; try 0.05 to see the Eq. 15 blend)",
    )
    p.add_argument("--no-plots", action="store_true", help="do not write the PNG figures")
    p.add_argument(
        "--keep-bags", action="store_true", help="keep the simulated rosbag2s in DIR/bags"
    )
    p.add_argument(
        "--json",
        metavar="FILE",
        help="also write the report's numbers as JSON ('-': stdout, instead of the text)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(handler=run)


def options_of(args: argparse.Namespace) -> DemoOptions:
    """The demo options of the command line."""
    changes: dict[str, object] = {"seed": args.seed, "plots": not args.no_plots}
    changes["keep_bags"] = bool(args.keep_bags)
    for option, name in (
        ("runs", "runs_per_sea_state"),
        ("swing_duration", "swing_duration_s"),
        ("mission_duration", "mission_duration_s"),
        ("warm_up", "warm_up_s"),
        ("tolerance", "tolerance_arcsec"),
    ):
        value = getattr(args, option)
        if value is not None:
            changes[name] = value
    return DemoOptions.quick(**changes) if args.quick else DemoOptions().replace(**changes)


def run(args: argparse.Namespace) -> int:
    options = options_of(args)
    check_target(args.out, force=args.force)
    if args.json and args.json != "-" and not Path(args.json).absolute().parent.is_dir():
        msg = (
            f"--json {args.json}: the directory {Path(args.json).absolute().parent} does not exist"
        )
        raise InputError(msg)
    with Steps(demo_step_count(options), not args.quiet) as steps:
        result = run_demo(options, args.out, force=args.force, steps=steps)
        steps.finish()
    if args.json != "-":  # with --json -, stdout is the JSON alone (the text is in DIR)
        sys.stdout.write(result.text)
    if args.json:
        write_json(result.document, args.json)
    return 0
