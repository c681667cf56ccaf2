"""Options and output shared by the commands: --config, --database-url, --json, records."""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import tempfile
from collections import Counter
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, TextIO

from theodolite_comp.config import Settings, load_settings
from theodolite_comp.database import UnreadableRow
from theodolite_comp.errors import BagError, InputError
from theodolite_comp.io.bag_files import check_new_path
from theodolite_comp.io.bag_reading import TopicNames
from theodolite_comp.method.angles import to_arcsec
from theodolite_comp.method.covariance import ParameterCovariance
from theodolite_comp.method.motion_terms import MotionModel
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.observations import ObservationSet
from theodolite_comp.procedure.series import AttitudeSeries


def add_topic_arguments(parser: argparse.ArgumentParser) -> None:
    """--*-topic options: the bag's topic names when they differ from CONTRACT's."""
    defaults = TopicNames()
    group = parser.add_argument_group("topics (a leading '/' in the bag is accepted)")
    for field, what in (
        ("theodolite", "TheodoliteAngles"),
        ("attitude", "ShipAttitude"),
        ("imu", "sensor_msgs/Imu, used when there is no attitude topic"),
        ("gps1", "NavSatFix of antenna 1"),
        ("gps2", "NavSatFix of antenna 2"),
    ):
        group.add_argument(
            f"--{field}-topic",
            default=getattr(defaults, field),
            metavar="TOPIC",
            help=f"{what} (default {getattr(defaults, field)})",
        )


def topics_of(args: argparse.Namespace) -> TopicNames:
    """The topic names given with --*-topic."""
    return TopicNames(
        theodolite=args.theodolite_topic,
        attitude=args.attitude_topic,
        imu=args.imu_topic,
        gps1=args.gps1_topic,
        gps2=args.gps2_topic,
    )


def add_config_argument(parser: argparse.ArgumentParser, required: bool = True) -> None:
    parser.add_argument(
        "--config",
        metavar="CFG",
        required=required,
        type=Path,
        help="ROS 2 parameter file (config/theodolite_comp.yaml shape)",
    )


def add_database_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--database-url",
        metavar="URL",
        default=None,
        help="regression database (default: database_url of --config)",
    )


def settings_of(args: argparse.Namespace) -> Settings:
    return load_settings(args.config)


def database_url_of(args: argparse.Namespace) -> str:
    """--database-url, else the config's database_url."""
    if getattr(args, "database_url", None):
        return str(args.database_url)
    if getattr(args, "config", None) is not None:
        return load_settings(args.config).database_url
    msg = "no database: give --database-url URL or --config CFG"
    raise InputError(msg)


def check_json_target(args: argparse.Namespace) -> None:
    """Refuse a --json FILE that cannot be written, before any work is done.

    Its directory must exist and be writable; a file there is replaced, but a
    directory, or a dangling symbolic link, is refused.
    """
    target = getattr(args, "json", None)
    if isinstance(target, str | Path) and str(target) != "-":
        path = Path(target)
        parent = path.parent
        if not parent.is_dir():
            msg = f"--json {target}: directory {parent} does not exist"
            raise InputError(msg)
        if path.is_dir():
            msg = f"--json {target}: is a directory, expected a file name"
            raise InputError(msg)
        if path.exists() and path.is_file():
            return
        try:
            check_new_path(path, "--json")
        except BagError as err:
            raise InputError(str(err)) from None


def exclusion_summary(counts: Mapping[str, int]) -> str:
    """Counts for a message: 3 × attitude: roll not finite; ..."""
    return "; ".join(f"{count} × {key}" for key, count in counts.items())


def report_sample_exclusions(command: str, counts: Mapping[str, int]) -> None:
    """One stderr line per "topic: reason" count of samples not used."""
    for key, count in counts.items():
        topic, _, reason = key.partition(": ")
        print(f"{command}: {count} {topic} sample(s) not used: {reason}", file=sys.stderr)


def report_reading(command: str, altered: Mapping[str, int]) -> None:
    """One stderr line per "topic: what" count of messages read bounded or left out
    (`BagData.altered`)."""
    for key, count in altered.items():
        topic, _, what = key.partition(": ")
        print(f"{command}: {count} {topic} message(s): {what}", file=sys.stderr)


def report_exclusions(command: str, observations: ObservationSet, attitude: AttitudeSeries) -> None:
    """The measurements not used by reason, the samples not used by topic and reason, on stderr.

    Args:
        command: The command's name, starting each line.
        observations: The target observations (their ``excluded``, ``samples_excluded``).
        attitude: The attitude record (its samples out of stamp order, which were sorted).
    """
    for reason, count in observations.excluded.items():
        print(f"{command}: {count} measurement(s) not used: {reason}", file=sys.stderr)
    report_sample_exclusions(command, observations.samples_excluded)
    report_out_of_order(command, attitude)


def report_out_of_order(command: str, attitude: AttitudeSeries) -> None:
    if attitude.out_of_order:
        print(
            f"{command}: {attitude.out_of_order} {attitude.source_topic} sample(s) stamped "
            "before their predecessor (sorted by stamp)",
            file=sys.stderr,
        )


def report_unreadable_rows(command: str, rows: Iterable[UnreadableRow]) -> int:
    """Name on stderr each stored row a read skipped (and why); return how many."""
    shown = list(rows)
    for row in shown:
        print(f"{command}: skipped {row.describe()}", file=sys.stderr)
    return len(shown)


def human_stream(args: argparse.Namespace) -> TextIO:
    """Where the human summary goes: stderr when --json writes to stdout ('-'), else stdout.

    So that ``--json -`` leaves exactly one JSON document on stdout.
    """
    return sys.stderr if str(getattr(args, "json", None) or "") == "-" else sys.stdout


def write_json(document: Any, target: str | Path) -> None:
    """JSON to a file ("-" = stdout); NaN written as null.

    The file is written whole or not at all (a full disk leaves no empty file):
    to a temporary file beside it, then renamed over it.
    """
    text = json.dumps(_nan_to_none(document), indent=2, sort_keys=False) + "\n"
    if str(target) == "-":
        sys.stdout.write(text)
        return
    path = Path(os.path.realpath(target))  # a link to the file: the file is replaced
    mode = path.stat().st_mode & 0o777 if path.is_file() else 0o644
    fd, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
        os.chmod(temporary, mode)
        os.replace(temporary, path)
    finally:
        Path(temporary).unlink(missing_ok=True)


def _nan_to_none(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _nan_to_none(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_nan_to_none(v) for v in value]
    return value


def arcsec_text(value: float | None, signed: bool = True) -> str:
    """An angle in rad as arcseconds for people ("n/a" when unknown)."""
    if value is None or not math.isfinite(value):
        return "n/a"
    return f"{float(to_arcsec(value)):{'+' if signed else ''}.2f}″"


def record_summary(record: CalibrationRecord) -> str:
    """A few human lines about a calibration (angles in arcseconds)."""

    def estimate(name: str, value: float, se: float | None) -> str:
        return f"{name} {arcsec_text(value)} ± {arcsec_text(se, signed=False)}"

    def size(value: float) -> str:
        return arcsec_text(value, signed=False)

    lines = [
        f"calibration {record.calibration_id}: {record.decision}, {record.samples} samples, "
        f"Ks {record.sea_state_ks:.3f}",
        "  "
        + "   ".join(
            (
                estimate("ErrR", record.err_roll, record.err_roll_stddev),
                estimate("ErrP", record.err_pitch, record.err_pitch_stddev),
                estimate("ErrH", record.err_heading, record.err_heading_stddev),
            )
        ),
        f"  estimator: {record.estimator or 'n/a'}; fusion weights dR {record.fusion_roll:.3f}, "
        f"dP {record.fusion_pitch:.3f}",
        f"  RMS before: A {size(record.rms_azimuth_before)}, E {size(record.rms_elevation_before)};"
        f" after: A {size(record.rms_azimuth_after)}, E {size(record.rms_elevation_after)}",
    ]
    if record.covariance is not None:
        names = record.covariance.parameters
        corr = record.covariance.correlation
        pairs = [
            f"{_short(names[i])}-{_short(names[j])} {corr[i, j]:+.2f}"
            for i in range(len(names))
            for j in range(i + 1, len(names))
        ]
        cond = (
            f"; condition number {record.condition_number:.1f}"
            if record.condition_number is not None
            else ""
        )
        lines.append(f"  correlations {', '.join(pairs)}{cond}")
    lines.extend(motion_lines(record.motion, record.covariance, record.motion_selection))
    if record.message:
        lines.append(f"  {record.message}")
    return "\n".join(lines)


def motion_lines(
    motion: MotionModel | None, covariance: ParameterCovariance | None, selection: str = ""
) -> list[str]:
    """The motion terms of a calibration for people, and how the selection judged the others."""
    lines = []
    if motion is not None:
        sigmas = None
        if covariance is not None and all(t in covariance.parameters for t in motion.terms):
            sigmas = [covariance.sigma(t) for t in motion.terms]
        lines.append(f"  motion terms: {motion.describe(sigmas)}")
    if selection:
        verdicts = [line.split(": ", 2) for line in selection.splitlines() if ": " in line]
        dropped = Counter(
            re.split(r"[:(]", parts[2])[0].strip()
            for parts in verdicts
            if len(parts) == 3 and parts[1] == "dropped"
        )
        summary = ", ".join(f"{n} {why}" for why, n in dropped.most_common())
        kept = "none kept" if motion is None else f"{len(motion.terms)} kept"
        lines.append(f"  motion term selection: {kept}; dropped: {summary or 'none'}")
    return lines


def _short(name: str) -> str:
    """``err_roll`` → ``ErrR`` (the paper's symbols), other names as they are."""
    return {"err_roll": "ErrR", "err_pitch": "ErrP", "err_heading": "ErrH"}.get(name, name)
