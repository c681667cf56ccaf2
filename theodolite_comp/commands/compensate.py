"""`theodolite-comp compensate BAG --config CFG --out OUT_BAG`: every measurement, compensated."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import TextIO

import numpy as np

from theodolite_comp.bounded_yaml import read_bounded_text
from theodolite_comp.commands.common import (
    add_config_argument,
    add_database_argument,
    add_topic_arguments,
    check_json_target,
    database_url_of,
    human_stream,
    record_summary,
    report_out_of_order,
    report_reading,
    report_sample_exclusions,
    report_unreadable_rows,
    settings_of,
    topics_of,
    write_json,
)
from theodolite_comp.config import Settings
from theodolite_comp.database import RegressionDatabase, mask_url
from theodolite_comp.database.store_retry import (
    KeepError,
    StoreOutcome,
    keep_dirs_of,
    keep_unstored,
    store_or_keep,
)
from theodolite_comp.errors import DatabaseError, InputError
from theodolite_comp.io.bag_chunks import SpooledBag
from theodolite_comp.io.bag_files import BagReader, BagWriter, check_new_path
from theodolite_comp.io.bag_reading import Progress, chosen_topics, read_bag_data
from theodolite_comp.io.bag_writing import COMPENSATED_TOPIC, COMPENSATED_TYPE, write_compensated
from theodolite_comp.io.provenance import Provenance, attach_provenance
from theodolite_comp.parameters import RATE_FILTERS
from theodolite_comp.procedure.attitude_window import AttitudeWindow, NotStreamableError
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.chunked_compensation import ChunkedCompensation
from theodolite_comp.procedure.compensation_options import CompensationOptions, InMissionEstimation
from theodolite_comp.procedure.in_mission import (
    CAUSAL,
    MODES,
    SMOOTHED,
    InMissionReport,
    InMissionStream,
    in_mission_json,
    settings_stream,
)
from theodolite_comp.procedure.mission_record import (
    MISSION_CAMPAIGN,
    mission_conditions,
    mission_record,
    mission_record_id,
)
from theodolite_comp.procedure.observations import station_track
from theodolite_comp.procedure.series import AttitudeSeries, require_plausible_units
from theodolite_comp.procedure.stamp_range import EVERY_STAMP, StampCounts, StampRange
from theodolite_comp.procedure.stream_compensation import compensate_measurements, takes_rates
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
    p.add_argument(
        "--rate-filter",
        choices=RATE_FILTERS,
        default="centred",
        help="the attitude rates' local fit for motion terms in them and the outputs' stddev: "
        "'centred' (default: symmetric, the offline best) or 'causal' (one-sided up to the "
        "attitude sample after each measurement: the compensation node's default, its answers)",
    )
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    p.add_argument(
        "--max-attitude-gap",
        type=float,
        default=0.2,
        metavar="S",
        help="longest attitude gap interpolated across, s (default 0.2)",
    )
    p.add_argument(
        "--in-mission",
        choices=(*MODES, "off"),
        default=None,
        help="the motion part measured in the mission itself (METHOD.md §10): 'smoothed' "
        "(every trend window, weighted both ways in time; the default when the config's "
        "in_mission is true), 'causal' (what the compensation node knows when it answers) "
        "or 'off' (the calibration's terms as they are)",
    )
    p.add_argument(
        "--store-mission",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="store the mission's own terms in the database as an 'in_mission' record, "
        "when the mission measured any (default: when the calibration came from the "
        "database, not with --calibration FILE)",
    )
    p.add_argument("--json", metavar="FILE", help="write the summary as JSON ('-': stdout)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(handler=run)


def calibration_in_force(args: argparse.Namespace) -> CalibrationRecord | None:
    """--calibration FILE.json, else the database's latest in-force result (or None)."""
    if args.calibration is not None:
        # A regular file of bounded size: a FIFO blocked here, /dev/zero took 17 GB.
        text = read_bounded_text(args.calibration, "--calibration")
        try:
            document = json.loads(text)
        except RecursionError:
            msg = f"--calibration {args.calibration}: JSON nested too deeply to read"
            raise InputError(msg) from None
        except ValueError as err:  # JSONDecodeError, or an integer of over 4300 digits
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
        # A newer row no record can be made of is passed over for the newest good one.
        report_unreadable_rows("compensate", db.unreadable_rows)
    if in_force is None:
        print(
            f"compensate: no calibration in force in {mask_url(url)}: measurements are "
            "written UNCOMPENSATED",
            file=sys.stderr,
        )
    return in_force


def compensation_provenance(
    args: argparse.Namespace, calibration: CalibrationRecord | None
) -> Provenance:
    """What the output bag records of its making: input, configuration, calibration, options."""
    if args.calibration is not None:
        source = f"--calibration {args.calibration.absolute()}"
    else:
        url = mask_url(database_url_of(args))
        source = f"the database {url}" if calibration else f"none in force in {url}: uncompensated"
    topics = topics_of(args)
    options = {
        "method": args.method,
        "rate_filter": args.rate_filter,
        "in_mission": args.in_mission_mode,
        "max_attitude_gap_s": args.max_attitude_gap,
        "storage": args.storage,
        "theodolite_topic": topics.theodolite,
        "attitude_topic": topics.attitude,
        "imu_topic": topics.imu,
    }
    return (
        Provenance(command="compensate", options=options)
        .with_input_bag(args.bag)
        .with_configuration(args.config)
        .with_calibration(calibration.to_json_dict() if calibration else None, source)
    )


def _known_urls(settings: Settings, args: argparse.Namespace) -> tuple[str, str]:
    """The database URLs the provenance may quote, to be masked in it."""
    return (settings.database_url, args.database_url or "")


@dataclass(frozen=True)
class _Compensated:
    """What a run wrote and found, for its summary."""

    measurements: int
    written: int
    status: dict[str, int]
    invalid_reasons: dict[str, int]
    excluded: dict[str, int]
    stamps: tuple[int, int]  # the first and last measurement stamps, ns
    stream: InMissionStream | None = None
    station: bool = False
    attitude: AttitudeSeries | None = None  # the whole record, when read whole
    read: dict[str, int] = field(default_factory=dict)  # "topic: what" -> messages altered


def run(args: argparse.Namespace) -> int:
    settings = settings_of(args)
    check_json_target(args)
    check_new_path(args.out, "--out")  # before any work: a dangling link, a parent not writable
    calibration = calibration_in_force(args)
    mode = args.in_mission or (SMOOTHED if settings.in_mission else "off")
    args.in_mission_mode = mode
    options = replace(
        CompensationOptions.from_settings(settings),
        method=args.method,
        max_attitude_gap=args.max_attitude_gap,
        rate_filter=args.rate_filter,
    )
    try:
        done = _compensate_in_chunks(args, settings, calibration, options)
    except NotStreamableError as err:
        if not args.quiet:
            print(
                f"compensate: {err}: the bag is read whole (memory grows with its length)",
                file=sys.stderr,
            )
        done = _compensate_whole(args, settings, calibration, options)
    counts = done.status
    out = human_stream(args)
    if calibration is not None:
        print(record_summary(calibration), file=out)
    print(
        f"wrote {args.out}: {done.written} {COMPENSATED_TOPIC} messages for {done.measurements} "
        f"measurements ({counts['compensated']} compensated, {counts['uncompensated']} "
        f"uncompensated, {counts['invalid']} invalid)",
        file=out,
    )
    for reason, count in done.invalid_reasons.items():
        print(f"  invalid: {count} × {reason}", file=out)
    report_sample_exclusions("compensate", done.excluded)
    if done.attitude is not None:
        report_out_of_order("compensate", done.attitude)
    mission: dict[str, object] = {"mode": mode}
    status = 0
    stream = done.stream
    if stream is not None and calibration is not None:
        report = stream.report(SMOOTHED)
        for line in report.describe():
            print(line, file=out)
        if not done.station:
            print(
                "  no GPS fixes in the bag: without the station's position its heave cannot "
                "be told from an attitude error, so no measurement entered (the "
                "calibration's terms are applied)",
                file=out,
            )
        mission.update(in_mission_json(report))
        store = args.store_mission if args.store_mission is not None else args.calibration is None
        if store and report.windows_used:
            status = _store_mission(args, stream, report, calibration, done.stamps, mission, out)
    if args.json:
        write_json(
            {
                "out": str(args.out),
                "measurements": done.measurements,
                "written": done.written,
                "status": counts,
                "invalid_reasons": done.invalid_reasons,
                "excluded": done.excluded,
                "read": done.read,
                "calibration_id": calibration.calibration_id if calibration else "",
                "method": args.method,
                "rate_filter": args.rate_filter,
                "in_mission": mission,
            },
            args.json,
        )
    return status


def _mission_stream(
    settings: Settings, calibration: CalibrationRecord | None, mode: str
) -> InMissionStream | None:
    """The in-mission estimate to feed (None: off, or no calibration)."""
    if mode == "off" or calibration is None:
        return None
    # Each mode keeps what it asks for of every window: the evidence, or the causal estimate.
    return settings_stream(
        calibration,
        replace(settings, in_mission=True),
        keep_windows=mode == SMOOTHED,
        keep_history=mode == CAUSAL,
    )


def _compensate_in_chunks(
    args: argparse.Namespace,
    settings: Settings,
    calibration: CalibrationRecord | None,
    options: CompensationOptions,
) -> _Compensated:
    """The record taken a chunk at a time (procedure/chunked_compensation.py), written as it
    goes: the whole record's bytes in bounded memory.

    Raises:
        NotStreamableError: The record cannot be taken so (then nothing is written).
    """
    path = Path(args.bag)
    with BagReader(path) as reader:
        return _compensate_bag(reader, args, settings, calibration, options)


def _compensate_bag(
    reader: BagReader,
    args: argparse.Namespace,
    settings: Settings,
    calibration: CalibrationRecord | None,
    options: CompensationOptions,
) -> _Compensated:
    """`_compensate_in_chunks` of an open bag (read once; spooled for the other passes)."""
    stream = _mission_stream(settings, calibration, args.in_mission_mode)
    chosen = chosen_topics(reader, Path(args.bag), topics_of(args), read_gps=stream is not None)
    rates = takes_rates(calibration, stream)
    if rates and options.rate_filter != "centred":
        # The one-sided fit is not computed on the whole record's grid in parts.
        msg = f"--rate-filter {options.rate_filter} is not taken in parts"
        raise NotStreamableError(msg)
    # Read once: the passes after the first read its decoded records from disk.
    spooled = SpooledBag(reader, chosen, tool="compensate")
    try:
        return _compensate_spooled(spooled, args, settings, calibration, options, stream, rates)
    finally:
        spooled.close()


def _compensate_spooled(
    spooled: SpooledBag,
    args: argparse.Namespace,
    settings: Settings,
    calibration: CalibrationRecord | None,
    options: CompensationOptions,
    stream: InMissionStream | None,
    rates: bool,
) -> _Compensated:
    """`_compensate_bag`'s passes over the record."""
    chosen = spooled.chosen
    with ProgressLine("compensate: stamps", not args.quiet) as reading:
        kept, altered, window, far = _stamp_ranges(spooled, rates, reading)
    report_reading("compensate", altered)
    grid = None
    if rates:
        if far:
            # The first pass took every stamp: its steps are the record's only if none is far.
            with ProgressLine("compensate: attitude", not args.quiet) as reading:
                window = AttitudeWindow(chosen.attitude, steps=True, kept=kept[chosen.attitude])
                for chunk in spooled.chunks(theodolite=False, gps=False, progress=reading):
                    if chunk.attitude is not None:
                        window.add(chunk.attitude)
                window.close()
        grid = window.summary().grid()
        if grid is None:
            msg = "too short an attitude record to take in parts"
            raise NotStreamableError(msg)
    estimation = None
    if stream is not None:
        estimation = InMissionEstimation(stream, None, args.in_mission_mode)
    chunked = partial(
        ChunkedCompensation,
        calibration,
        options,
        estimation,
        settings,
        chosen.attitude,
        grid,
        kept=kept[chosen.attitude],
        antennas=(chosen.gps[0] is not None, chosen.gps[1] is not None),
    )
    station = False
    if stream is not None:
        first = chunked(feeding=True)
        with ProgressLine("compensate: in-mission estimate", not args.quiet) as feeding:
            for chunk in spooled.chunks(progress=feeding, kept=kept):
                first.add(chunk.theodolite, chunk.attitude, chunk.fixes)
            first.close()
        _refuse_wrong_units(first)
        station = first.track is not None and first.track.fixes > 0
        # Every window any measurement falls in, at once: the sums the whole record's path
        # takes (each estimate the same whichever are asked for).
        window_ns = round(stream.options.window_s * 1e9)
        stream.prepare(
            np.array(sorted(first.windows), dtype=np.int64) * window_ns, args.in_mission_mode
        )
    work = chunked()
    frame = str(settings.parameters.get("station_frame_id", "station"))
    written = 0
    with (
        ProgressLine("compensate: compensating", not args.quiet) as progress,
        BagWriter(args.out, storage=args.storage) as writer,
    ):
        writer.add_topic(COMPENSATED_TOPIC, COMPENSATED_TYPE)
        for chunk in spooled.chunks(gps=False, progress=progress, kept=kept):
            for taken in work.add(chunk.theodolite, chunk.attitude, chunk.fixes):
                written += write_compensated(
                    writer, taken.measurements, taken.batch, station_frame_id=frame
                )
        for taken in work.close():
            written += write_compensated(
                writer, taken.measurements, taken.batch, station_frame_id=frame
            )
        _refuse_wrong_units(work)
        provenance = compensation_provenance(args, calibration)
        attach_provenance(writer, provenance, _known_urls(settings, args))
    totals = work.totals
    return _Compensated(
        totals.measurements,
        written,
        {k: totals.status.get(k, 0) for k in ("compensated", "uncompensated", "invalid")},
        dict(totals.invalid_reasons),
        work.attitude.exclusion_counts(),
        (totals.first_stamp_ns or 0, totals.last_stamp_ns or 0),
        stream,
        station,
        read=altered,
    )


def _stamp_ranges(
    spooled: SpooledBag, steps: bool, progress: Progress
) -> tuple[dict[str, StampRange], dict[str, int], AttitudeWindow, bool]:
    """A first pass over the topics the whole record's path reads: each one's stamp range
    (the range of its stamps, as the whole series take it: :mod:`.stamp_range`), the
    messages read with something bounded or left out, and the attitude's window of that
    pass (its steps counted with ``steps``; no stamp excluded as far), and whether the
    attitude's range leaves a sample out (then those steps are not the record's). Holds
    each topic's stamps counted per 10 s until the ranges are taken."""
    chosen = spooled.chosen
    stamps: dict[str, StampCounts] = {}
    altered: dict[str, int] = {}
    window = AttitudeWindow(chosen.attitude, steps=steps, kept=EVERY_STAMP, stamps=True)
    everything = dict.fromkeys(chosen.fields(), EVERY_STAMP)
    for chunk in spooled.first(progress=progress, altered=altered, kept=everything, stamps=stamps):
        if chunk.attitude is not None:
            window.add(chunk.attitude)
    window.close()
    kept = {t: counts.range() for t, counts in stamps.items() if t != chosen.attitude}
    kept[chosen.attitude], far = window.stamp_range()
    for t in chosen.fields():
        kept.setdefault(t, EVERY_STAMP)  # no message read
    return kept, altered, window, far


def _refuse_wrong_units(work: ChunkedCompensation) -> None:
    """As `require_plausible_units` of the whole record."""
    found = work.wrong_units()
    if found:
        raise InputError("; ".join(found))


def _compensate_whole(
    args: argparse.Namespace,
    settings: Settings,
    calibration: CalibrationRecord | None,
    options: CompensationOptions,
) -> _Compensated:
    """The record read whole, compensated whole, then written (memory grows with it)."""
    stream = _mission_stream(settings, calibration, args.in_mission_mode)
    with ProgressLine("compensate: reading bag", not args.quiet) as reading:
        data = read_bag_data(
            args.bag, topics_of(args), read_gps=stream is not None, progress=reading
        )
    report_reading("compensate", data.altered)
    require_plausible_units(data.theodolite, data.attitude)
    station = None
    if stream is not None and (len(data.gps1 or ()) or len(data.gps2 or ())):
        station = station_track(data.gps1, data.gps2, data.attitude, settings)
    batch = compensate_measurements(
        data.theodolite,
        data.attitude,
        calibration,
        options,
        InMissionEstimation(stream, station, args.in_mission_mode) if stream is not None else None,
    )
    with (
        ProgressLine("compensate: writing bag", not args.quiet) as writing,
        BagWriter(args.out, storage=args.storage) as writer,
    ):
        written = write_compensated(
            writer,
            data.theodolite,
            batch,
            station_frame_id=str(settings.parameters.get("station_frame_id", "station")),
            progress=writing,
        )
        provenance = compensation_provenance(args, calibration)
        attach_provenance(writer, provenance, _known_urls(settings, args))
    stamps = data.theodolite.stamp_ns
    return _Compensated(
        len(data.theodolite),
        written,
        batch.status_counts,
        batch.counts,
        data.attitude.exclusion_counts(),
        (int(stamps.min()), int(stamps.max())),
        stream,
        station is not None,
        data.attitude,
        data.altered,
    )


def _store_mission(
    args: argparse.Namespace,
    stream: InMissionStream,
    report: InMissionReport,
    calibration: CalibrationRecord,
    stamps: tuple[int, int],
    summary: dict[str, object],
    out: TextIO,
) -> int:
    """Store the mission's own terms (an "in_mission" record); 1 when kept in a file instead.

    Args:
        stamps: The first and last measurement stamps, ns.
    """
    first, last = stamps
    record_id = mission_record_id(calibration.calibration_id, first, last, report.samples_used)
    record = mission_record(
        report,
        calibration,
        mission_conditions(stream.log),
        calibration_id=record_id,
        stamp_ns=last,
    )
    summary["record_id"] = record_id
    url = database_url_of(args)
    places = keep_dirs_of(url, args.out)
    try:
        with RegressionDatabase(url) as db:
            if db.list(calibration_id=record_id):
                summary["stored"] = "already"
                print(f"mission terms {record_id} already stored in {mask_url(url)}", file=out)
                return 0
            stored = store_or_keep(
                db, record, campaign=MISSION_CAMPAIGN, run=record_id, keep_dirs=places
            )
    except DatabaseError as err:
        try:
            kept, refusals = keep_unstored(
                record, campaign=MISSION_CAMPAIGN, run=record_id, directories=places
            )
        except KeepError as keep_error:
            kept, refusals = None, keep_error.refusals
        stored = StoreOutcome(False, 0, str(err), kept, refusals)
    summary["stored"] = stored.stored
    if stored.stored:
        print(f"mission terms stored in {mask_url(url)} as {record_id}", file=out)
        return 0
    for refusal in stored.refusals:
        print(f"compensate: not kept in {refusal}", file=sys.stderr)
    where = (
        f"kept in {stored.kept_in} (store it later with: theodolite-comp db import "
        f"{stored.kept_in})"
        if stored.kept_in is not None
        else "nor kept in a file (no place took it)"
    )
    print(
        f"compensate: mission terms not stored in {mask_url(url)}: {stored.error}; {where}",
        file=sys.stderr,
    )
    return 1
