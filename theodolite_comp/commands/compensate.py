"""`theodolite-comp compensate BAG --config CFG --out OUT_BAG`: every measurement, compensated."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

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
from theodolite_comp.errors import BagError, InputError
from theodolite_comp.io.bag_files import BagWriter
from theodolite_comp.io.bag_reading import read_bag_data
from theodolite_comp.io.bag_writing import COMPENSATED_TOPIC, write_compensated
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.stream_compensation import compensate_measurements
from theodolite_comp.progress import ProgressLine


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "compensate",
        help="compensate every theodolite measurement of a bag",
        description=f"Write {COMPENSATED_TOPIC} (one message per measurement, with its status) "
        "to a new bag, using --calibration FILE.json or the database's result in force.",
    )
    p.add_argument("bag", metavar="BAG", help="input rosbag2 directory")
    add_config_argument(p)
    add_database_argument(p)
    add_topic_arguments(p)
    p.add_argument(
        "--out",
        metavar="OUT_BAG",
        required=True,
        type=Path,
        help="output bag directory (must not exist)",
    )
    p.add_argument(
        "--calibration",
        metavar="FILE.json",
        type=Path,
        default=None,
        help="result JSON of `regress --json` (default: the database's result in force)",
    )
    p.add_argument(
        "--method",
        choices=("linearized", "exact"),
        default="linearized",
        help="Eq. 6/16 linearized (default) or recomputed with the corrected attitude",
    )
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    p.add_argument(
        "--max-attitude-gap",
        type=float,
        default=0.2,
        metavar="S",
        help="longest attitude gap interpolated across, s (default 0.2)",
    )
    p.add_argument("--json", metavar="FILE", help="write the summary as JSON ('-': stdout)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(handler=run)


def calibration_in_force(args: argparse.Namespace) -> CalibrationRecord | None:
    """--calibration FILE.json, else the database's latest in-force result (or None)."""
    if args.calibration is not None:
        try:
            document = json.loads(args.calibration.read_text(encoding="utf-8"))
        except OSError as err:
            msg = f"--calibration {args.calibration}: {err.strerror}"
            raise InputError(msg) from err
        except json.JSONDecodeError as err:
            msg = f"--calibration {args.calibration}: not JSON ({err})"
            raise InputError(msg) from err
        record = CalibrationRecord.from_json_dict(document)
        if not record.in_force:
            msg = (
                f"--calibration {args.calibration}: decision {record.decision!r} cannot be "
                "used to compensate (expected accepted, blended or extrapolated)"
            )
            raise InputError(msg)
        return record
    url = database_url_of(args)
    with RegressionDatabase(url) as db:
        in_force = db.latest_in_force()
    if in_force is None:
        print(
            f"compensate: no calibration in force in {mask_url(url)}: measurements are "
            "written UNCOMPENSATED",
            file=sys.stderr,
        )
    return in_force


def run(args: argparse.Namespace) -> int:
    settings = settings_of(args)
    check_json_target(args)
    if args.out.exists():
        msg = f"--out {args.out} exists already; choose a new output path"
        raise BagError(msg)
    calibration = calibration_in_force(args)
    data = read_bag_data(
        args.bag,
        topics_of(args),
        read_gps=False,
        progress=ProgressLine("compensate: reading bag", not args.quiet),
    )
    batch = compensate_measurements(
        data.theodolite,
        data.attitude,
        calibration,
        method=args.method,
        max_attitude_gap=args.max_attitude_gap,
        deck_frame_id=str(settings.parameters.get("deck_frame_id", "")),
    )
    with BagWriter(args.out, storage=args.storage) as writer:
        written = write_compensated(
            writer,
            data.theodolite,
            batch,
            station_frame_id=str(settings.parameters.get("station_frame_id", "station")),
            progress=ProgressLine("compensate: writing bag", not args.quiet),
        )
    counts = batch.status_counts
    out = human_stream(args)
    if calibration is not None:
        print(record_summary(calibration), file=out)
    print(
        f"wrote {args.out}: {written} {COMPENSATED_TOPIC} messages for {len(data.theodolite)} "
        f"measurements ({counts['compensated']} compensated, {counts['uncompensated']} "
        f"uncompensated, {counts['invalid']} invalid)",
        file=out,
    )
    for reason, count in batch.counts.items():
        print(f"  invalid: {count} × {reason}", file=out)
    if args.json:
        write_json(
            {
                "out": str(args.out),
                "measurements": len(data.theodolite),
                "written": written,
                "status": counts,
                "invalid_reasons": batch.counts,
                "calibration_id": calibration.calibration_id if calibration else "",
                "method": args.method,
            },
            args.json,
        )
    return 0
