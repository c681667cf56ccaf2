"""`theodolite-comp regress BAG --config CFG`: the attitude errors from a bag's targets.

The paper's segmented dual regression where the targets fill its segments,
one-sided or joint where they do not (``--estimator``, METHOD.md §4).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterable, Iterator
from contextlib import ExitStack
from dataclasses import replace
from pathlib import Path

import numpy as np

from theodolite_comp.array_spool import ArraySpool
from theodolite_comp.commands.common import (
    add_config_argument,
    add_database_argument,
    add_topic_arguments,
    check_json_target,
    database_url_of,
    exclusion_summary,
    human_stream,
    record_summary,
    report_exclusions,
    report_reading,
    settings_of,
    topics_of,
    write_json,
)
from theodolite_comp.config import Settings, with_motion_terms
from theodolite_comp.database import RegressionDatabase, mask_url
from theodolite_comp.database.exchange import check_name
from theodolite_comp.database.store_retry import (
    DEFAULT_STORE_TIMEOUT_S,
    StoreOutcome,
    busy_timeout_for,
    keep_dirs_of,
    store_or_keep,
)
from theodolite_comp.errors import EstimationError
from theodolite_comp.io.bag_reading import read_bag_data
from theodolite_comp.method.geodesy import Geodetic
from theodolite_comp.method.residuals import Observations
from theodolite_comp.method.sea_state import SeaState
from theodolite_comp.parameters import ESTIMATORS, HEADING_ESTIMATORS
from theodolite_comp.procedure.calibration import (
    GpsEpochs,
    conditions_of,
    failed_record,
    median_station,
    paired_gps_epochs,
    record_from_outcome,
    record_seconds,
    regress,
    sea_state_of_samples,
    with_sea_state_spikes,
)
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.observations import (
    ObservationSet,
    observation_chunks,
    station_track,
    with_unwrapped_record,
)
from theodolite_comp.procedure.series import require_plausible_units
from theodolite_comp.progress import ProgressLine
from theodolite_comp.stored_text import NAME_LENGTH, check_text


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "regress",
        help="attitude errors from a bag's target observations",
        description="Estimate ErrR, ErrP, ErrH from the cooperative-target measurements "
        "of BAG (the paper's Eq. 7-9 with weights by Eq. 10-12 where the targets fill its "
        "segments; one-sided or joint where they do not) and store the result in the "
        "database. A parameter the data do not determine is refused with the headings or "
        "target sectors that would determine it.",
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
        choices=HEADING_ESTIMATORS,
        default=None,
        help="Eq. 7's ErrH estimator (default: the config's)",
    )
    p.add_argument(
        "--estimator",
        choices=ESTIMATORS,
        default=None,
        help="how the errors are computed: 'auto' uses the paper's segmented regression "
        "where the targets fill its segments, one-sided Eq. 9 or a joint robust fit where "
        "they do not; 'segmented' only the paper's; 'joint' always jointly "
        "(default: the config's estimator, 'auto')",
    )
    p.add_argument(
        "--motion-terms",
        default=None,
        metavar="TERMS",
        help="attitude-error terms that follow the motion the calibration may keep: 'auto' "
        "(the 18 default candidates), 'none' (constants only) or candidates "
        "'<axis>:<regressor>' separated by commas (default: the config's motion_terms, "
        "'auto'; docs/method.md)",
    )
    p.add_argument("--no-store", action="store_true", help="do not write to the database")
    p.add_argument(
        "--store-timeout",
        type=float,
        default=DEFAULT_STORE_TIMEOUT_S,
        metavar="S",
        help="how long to keep trying to store the result (a SQLite write lock held by "
        "another process, a PostgreSQL server away) before keeping it in a file "
        f"<calibration_id>.unstored.json beside the output (default {DEFAULT_STORE_TIMEOUT_S:g})",
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(handler=run)


def _check_options(args: argparse.Namespace) -> None:
    """The options' values, before any work (a bad name found at the store cost the
    whole regression)."""
    if args.power_on is not None and not (math.isfinite(args.power_on) and args.power_on >= 0):
        msg = f"--power-on: expected a duration >= 0 s, got {args.power_on}"
        raise ValueError(msg)
    if not (math.isfinite(args.store_timeout) and args.store_timeout >= 0):
        msg = f"--store-timeout: expected a duration >= 0 s, got {args.store_timeout}"
        raise ValueError(msg)
    check_name("--campaign", args.campaign)
    check_name("--run", args.run)
    check_text("--ship-id", args.ship_id, NAME_LENGTH)
    check_text("--device-id", args.device_id, NAME_LENGTH)


def run(args: argparse.Namespace) -> int:
    settings = settings_of(args)
    if args.motion_terms is not None:
        settings = with_motion_terms(settings, args.motion_terms)
    check_json_target(args)
    _check_options(args)
    out = human_stream(args)
    url = database_url_of(args)
    with ExitStack() as stack:
        # Opened first: an unreachable database or one of a newer schema fails before the work.
        db = (
            None
            if args.no_store
            else stack.enter_context(
                RegressionDatabase(url, busy_timeout_s=busy_timeout_for(args.store_timeout))
            )
        )
        observations, gps, sea, attitude_topic = _observed(args, settings, stack)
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
            outcome = regress(
                observations,
                settings,
                gps,
                heading_estimator=args.heading_estimator,
                estimator=args.estimator,
            )
        except EstimationError as err:
            excluded = observations.exclusions()
            reason = str(err)
            if excluded:
                reason += f" [samples not used: {exclusion_summary(excluded)}]"
            record = failed_record(reason, conditions, samples=len(observations), excluded=excluded)
            status = 1
        else:
            record = record_from_outcome(outcome, decision="accepted", conditions=conditions)
            status = 0
            joint = outcome.result.joint
            if joint is not None and joint.whole_series:
                # As compensate says when it reads a bag whole: the memory is the series'.
                print(f"regress: the joint robust fit took {joint.whole_series}", file=sys.stderr)
        record = with_sea_state_spikes(record, sea, attitude_topic)
        # The estimates first: nothing the store does can lose them.
        print(record_summary(record), file=out)
        if status:
            print(f"regress: {record.message}", file=sys.stderr)
        if args.json and not _json_written(record, args.json):
            status = 1
        if db is None:
            return status
        json_file = None if args.json in (None, "-") else Path(args.json)
        stored = store_or_keep(
            db,
            record,
            campaign=args.campaign,
            run=args.run,
            keep_dirs=keep_dirs_of(url, json_file),
            timeout_s=args.store_timeout,
        )
    if stored.stored:
        print(f"stored in {mask_url(url)}", file=out)
        return status
    _report_unstored(url, stored)
    return 1


def _observed(
    args: argparse.Namespace, settings: Settings, stack: ExitStack
) -> tuple[ObservationSet, GpsEpochs | None, SeaState, str]:
    """The bag's target observations, its two-antenna GPS epochs, Ks and the attitude's
    topic.

    The observations are made a chunk at a time into a spool (a file, not the process'
    memory), the measurements and fixes let go, then Ks' periodogram of the attitude's
    roll and pitch alone, then the attitude let go: the fits hold the observations without
    the bag's series, nor the series' temporaries (issue 25). The spool is closed with
    `stack`.
    """
    data = read_bag_data(
        args.bag,
        topics_of(args),
        need_gps=True,
        lean=True,
        progress=stack.enter_context(ProgressLine("regress: reading bag", not args.quiet)),
    )
    report_reading("regress", data.altered)
    require_plausible_units(data.theodolite, data.attitude, data.gps1, data.gps2)
    # The record's unwrapped roll and heading made once for every interpolation of it.
    attitude = with_unwrapped_record(data.attitude)
    gps = paired_gps_epochs(data.gps1, data.gps2, attitude)
    track = station_track(data.gps1, data.gps2, attitude, settings)
    made = observation_chunks(data.theodolite, attitude, track, settings)
    spooled = _spooled(made.chunks, stack.enter_context(ArraySpool()))
    report_exclusions("regress", made.head, attitude)
    topic = attitude.source_topic
    del data, track
    swing = (record_seconds(attitude.stamp_ns), attitude.roll, attitude.pitch)
    del attitude
    sea = sea_state_of_samples(*swing)
    del swing
    observed = made.joined(spooled)
    # T at each observation serves the planning advice's median alone: kept as that (the
    # same value), not 24 bytes an observation through the fits.
    return replace(observed, station=median_station([observed])), gps, sea, topic


def _spooled(
    chunks: Iterable[tuple[Observations, Geodetic]] | None, spool: ArraySpool
) -> Iterator[tuple[Observations, Geodetic]] | None:
    """The observations' chunks written to `spool` as they are made (each let go once
    written), and read back in order when iterated (None: no chunk)."""
    if chunks is None:
        return None
    for obs, at in chunks:
        fields = {k: v for k, v in obs.fields().items() if v is not None}
        place = {"@lat": at.lat, "@lon": at.lon, "@h": at.h}
        spool.append({**fields, **{k: np.asarray(v) for k, v in place.items()}})

    def parts() -> Iterator[tuple[Observations, Geodetic]]:
        for batch in spool:
            at = Geodetic(batch.pop("@lat"), batch.pop("@lon"), batch.pop("@h"))
            yield Observations.of_fields(batch), at

    return parts()


def _json_written(record: CalibrationRecord, target: str) -> bool:
    """Write ``--json``; a failure is said, and does not stop the store (nor lose the result)."""
    try:
        write_json(record.to_json_dict(), target)
    except OSError as err:
        print(f"regress: --json {target} not written: {err.strerror or err}", file=sys.stderr)
        return False
    return True


def _report_unstored(url: str, stored: StoreOutcome) -> None:
    """Why the result is not in the database, and where it is kept (each place refused)."""
    for refusal in stored.refusals:
        print(f"regress: not kept in {refusal}", file=sys.stderr)
    head = (
        f"regress: not stored in {mask_url(url)} after {stored.attempts} attempt(s): {stored.error}"
    )
    if stored.kept_in is None:
        print(
            f"{head}; nor kept in a file (no place took it): the estimates printed above "
            "are all that is left of it",
            file=sys.stderr,
        )
        return
    print(
        f"{head}; the result is kept in {stored.kept_in} (store it later with: "
        f"theodolite-comp db import {stored.kept_in} --database-url URL)",
        file=sys.stderr,
    )
