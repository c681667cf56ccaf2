"""`theodolite-comp regress BAG --config CFG`: segmented dual regression on a bag's targets."""

from __future__ import annotations

import argparse
import math
import sys
from contextlib import ExitStack

from theodolite_comp.commands.common import (
    add_config_argument,
    add_database_argument,
    add_topic_arguments,
    check_json_target,
    database_url_of,
    human_stream,
    record_summary,
    settings_of,
    topics_of,
    write_json,
)
from theodolite_comp.database import RegressionDatabase, mask_url
from theodolite_comp.errors import EstimationError
from theodolite_comp.io.bag_reading import read_bag_data
from theodolite_comp.procedure.calibration import (
    conditions_of,
    failed_record,
    paired_gps_epochs,
    record_from_outcome,
    regress,
    sea_state_of,
)
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.observations import observe_targets, station_track
from theodolite_comp.progress import ProgressLine


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "regress",
        help="segmented dual regression of a bag's target observations",
        description="Estimate ErrR, ErrP, ErrH (Eq. 7-9, weights by Eq. 10-12) from the "
        "cooperative-target measurements of BAG and store the result in the database.",
    )
    p.add_argument("bag", metavar="BAG", help="rosbag2 directory (mcap or sqlite3)")
    add_config_argument(p)
    add_database_argument(p)
    add_topic_arguments(p)
    p.add_argument("--json", metavar="FILE", help="also write the result as JSON ('-': stdout)")
    p.add_argument(
        "--source",
        choices=("swing_table", "pre_mission", "mission"),
        default="pre_mission",
        help="where the data comes from (stored condition)",
    )
    p.add_argument("--campaign", default="default", help="database campaign name")
    p.add_argument("--run", default="default", help="database run name")
    p.add_argument(
        "--power-on",
        type=float,
        default=None,
        metavar="S",
        help="attitude-system power-on duration at the data, s",
    )
    p.add_argument(
        "--sea-state",
        type=int,
        default=None,
        choices=range(1, 6),
        metavar="N",
        help="sea state 1-5, if known (stored condition)",
    )
    p.add_argument("--ship-id", default="", help="ship id (stored condition)")
    p.add_argument("--device-id", default="", help="theodolite id (stored condition)")
    p.add_argument(
        "--heading-estimator",
        choices=("mean", "rms"),
        default=None,
        help="Eq. 7's ErrH estimator (default: the config's)",
    )
    p.add_argument("--no-store", action="store_true", help="do not write to the database")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    settings = settings_of(args)
    check_json_target(args)
    if args.power_on is not None and not (math.isfinite(args.power_on) and args.power_on >= 0):
        msg = f"--power-on: expected a duration >= 0 s, got {args.power_on}"
        raise ValueError(msg)
    out = human_stream(args)
    url = database_url_of(args)
    with ExitStack() as stack:
        # Opened first: an unreachable database or one of a newer schema fails before the work.
        db = None if args.no_store else stack.enter_context(RegressionDatabase(url))
        data = read_bag_data(
            args.bag,
            topics_of(args),
            need_gps=True,
            progress=stack.enter_context(ProgressLine("regress: reading bag", not args.quiet)),
        )
        track = station_track(data.gps1, data.gps2, data.attitude, settings)
        observations = observe_targets(data.theodolite, data.attitude, track, settings)
        for reason, count in observations.excluded.items():
            print(f"regress: {count} measurement(s) not used: {reason}", file=sys.stderr)
        sea = sea_state_of(data.attitude)
        gps = paired_gps_epochs(data.gps1, data.gps2, data.attitude)
        conditions = conditions_of(
            sea,
            source=args.source,
            power_on_s=args.power_on,
            ship_id=args.ship_id,
            device_id=args.device_id,
            sea_state_code=args.sea_state,
        )
        record: CalibrationRecord
        try:
            outcome = regress(observations, settings, gps, heading_estimator=args.heading_estimator)
        except EstimationError as err:
            record = failed_record(str(err), conditions, samples=len(observations))
            status = 1
        else:
            record = record_from_outcome(outcome, decision="accepted", conditions=conditions)
            status = 0
        if db is not None:
            db.store(record, campaign=args.campaign, run=args.run)
    print(record_summary(record), file=out)
    if not args.no_store:
        print(f"stored in {mask_url(url)}", file=out)
    if args.json:
        write_json(record.to_json_dict(), args.json)
    if status:
        print(f"regress: {record.message}", file=sys.stderr)
    return status
