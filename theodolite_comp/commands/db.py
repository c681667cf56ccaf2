"""``theodolite-comp db ...``: list, show, fit (Eq. 14), export and import stored results.

The database comes from ``--database-url URL`` or the ``database_url`` of
``--config CFG`` (either before or after the subcommand). Human output shows
angles in arcseconds; ``--json`` writes one JSON document on stdout, angles in
radians under the CONTRACT names (CalibrationResult fields), NaN as null.

A stored row that cannot be read back as a result (edited by hand or by
another tool) is skipped by ``list``, ``fit`` and ``export``, each named on
stderr with the reason (``--json``: under ``unreadable``); ``show`` of its id
says what is wrong with it.

Exit status: 0 success; 2 bad usage or bad input (an unknown id, an
unreadable or invalid import file, an existing export file, a SQLite file
that does not exist or is empty (0 bytes) for a reading subcommand); 1
anything else (an unreachable database, a database of a newer or foreign
schema, an import that conflicts with stored ids, fewer than three distinct
Ks for ``fit``, ``show`` of a row that cannot be read, an ``export`` that
skipped rows that cannot be read: the file holds every other one).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal, TextIO

from sqlalchemy.engine import make_url
from sqlalchemy.exc import ArgumentError

from theodolite_comp.bounded_yaml import not_a_regular_file
from theodolite_comp.commands.common import (
    arcsec_text,
    database_url_of,
    record_summary,
    report_unreadable_rows,
)
from theodolite_comp.commands.common import write_json as write_json_document
from theodolite_comp.database import RegressionDatabase, StoredResult, mask_url
from theodolite_comp.errors import EstimationError, InputError
from theodolite_comp.method.angles import to_arcsec
from theodolite_comp.method.extrapolation import Extrapolation, QuadraticFit
from theodolite_comp.procedure.calibration_record import (
    DECISIONS,
    SEGMENTS,
    SOURCES,
    CalibrationRecord,
)

#: z of the band `db fit` shows: value ± z · prediction standard error (95 %).
BAND_Z = 1.96
#: Export/import formats.
FORMATS: tuple[str, ...] = ("json", "csv")

Format = Literal["json", "csv"]


# -- parsers ----------------------------------------------------------------------------


def _database_options(parser: argparse.ArgumentParser) -> None:
    # SUPPRESS: given before or after the subcommand, neither level overwrites the other.
    parser.add_argument(
        "--database-url",
        metavar="URL",
        default=argparse.SUPPRESS,
        help="regression database (default: database_url of --config)",
    )
    parser.add_argument(
        "--config",
        metavar="CFG",
        type=Path,
        default=argparse.SUPPRESS,
        help="ROS 2 parameter file whose database_url to use",
    )


def _filters(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--decision", choices=DECISIONS, default=None, help="only this decision")
    parser.add_argument("--source", choices=SOURCES, default=None, help="only this data source")
    parser.add_argument("--campaign", default=None, help="only this campaign")
    parser.add_argument("--run", default=None, help="only this run")


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``db`` parser and its subcommands."""
    p = subparsers.add_parser(
        "db",
        help="list, show, export and import stored results; fit the extrapolation (Eq. 14)",
        description="The regression database: every calibration result with its conditions.",
    )
    _database_options(p)
    sub = p.add_subparsers(dest="db_command", metavar="SUBCOMMAND", required=True)

    ls = sub.add_parser("list", help="stored results, newest first")
    _database_options(ls)
    _filters(ls)
    ls.add_argument("--limit", type=int, default=None, metavar="N", help="at most N results")
    ls.add_argument("--json", action="store_true", help="JSON on stdout (radians)")
    ls.set_defaults(handler=run_list)

    show = sub.add_parser("show", help="one stored result in full")
    _database_options(show)
    show.add_argument("calibration_id", metavar="ID")
    show.add_argument("--json", action="store_true", help="JSON on stdout (radians)")
    show.set_defaults(handler=run_show)

    fit = sub.add_parser(
        "fit",
        help="fit Eq. 14 over the stored results and evaluate it",
        description="Fit a·Ks² + b·Ks + c to each of ErrR, ErrP, ErrH over the stored "
        "measured results (accepted, and failed attempts with finite estimates), weighted "
        "by the similarity of their conditions, and evaluate it at --ks. Needs results at "
        "three distinct Ks at least.",
    )
    _database_options(fit)
    fit.add_argument(
        "--ks", type=float, default=None, help="Ks to evaluate at (default: the latest result's)"
    )
    fit.add_argument(
        "--power-on",
        type=float,
        default=None,
        metavar="S",
        help="power-on duration now, s (default: the latest result's)",
    )
    fit.add_argument("--json", action="store_true", help="JSON on stdout (radians)")
    fit.set_defaults(handler=run_fit)

    export = sub.add_parser("export", help="write stored results to a JSON or CSV file")
    _database_options(export)
    export.add_argument("file", metavar="FILE", help="file to write ('-': stdout)")
    export.add_argument(
        "--format", choices=FORMATS, default=None, help="default: from FILE's suffix, else json"
    )
    export.add_argument("--force", action="store_true", help="overwrite FILE if it exists")
    _filters(export)
    export.add_argument("--json", action="store_true", help="summary as JSON on stdout")
    export.set_defaults(handler=run_export)

    imp = sub.add_parser("import", help="read results from a JSON or CSV file (one transaction)")
    _database_options(imp)
    imp.add_argument("file", metavar="FILE", help="file to read ('-': stdin)")
    imp.add_argument(
        "--format", choices=FORMATS, default=None, help="default: from FILE's suffix, else json"
    )
    imp.add_argument(
        "--on-conflict",
        choices=("error", "skip"),
        default="error",
        help="an id already stored: fail the import, writing nothing (default), or skip the row",
    )
    imp.add_argument("--campaign", default="default", help="campaign of rows that name none")
    imp.add_argument("--run", default="default", help="run of rows that name none")
    imp.add_argument("--json", action="store_true", help="summary as JSON on stdout")
    imp.set_defaults(handler=run_import)


# -- database ---------------------------------------------------------------------------


def _sqlite_file(url: str) -> Path | None:
    """The file of a file-backed SQLite URL, else None."""
    try:
        parsed = make_url(url)
    except (ArgumentError, ValueError):
        return None
    if parsed.get_backend_name() != "sqlite":
        return None
    database = parsed.database or ""
    if database in ("", ":memory:") or database.startswith("file:"):
        return None
    return Path(database).expanduser()


def open_database(args: argparse.Namespace, *, must_exist: bool = True) -> RegressionDatabase:
    """The database of --database-url or --config.

    Args:
        args: The parsed command line.
        must_exist: Refuse a SQLite file that does not exist or is empty
            (rather than make an empty database for a command that only reads;
            a writer initialises an empty file as it creates a missing one).

    Raises:
        InputError: No database given, or (must_exist) no such SQLite file.
        DatabaseError: Unreachable, or of a newer or foreign schema.
    """
    url = database_url_of(args)
    path = _sqlite_file(url)
    if must_exist and path is not None:
        if not path.exists():
            msg = f"no regression database at {mask_url(url)}: {path} does not exist"
            raise InputError(msg)
        if path.is_file() and path.stat().st_size == 0:
            msg = f"{path} is not a theodolite_comp database (0 bytes)"
            raise InputError(msg)
    return RegressionDatabase(url)


# -- output helpers ---------------------------------------------------------------------


def _utc(stamp_ns: int) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(stamp_ns / 1e9))


def _number(value: float | None, fmt: str = ".3f") -> str:
    if value is None or not math.isfinite(value):
        return "n/a"
    return f"{value:{fmt}}"


def _seconds(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.0f} s"


def _arcsec_cell(value: float) -> str:
    return f"{float(to_arcsec(value)):+8.2f}" if math.isfinite(value) else f"{'n/a':>8}"


def _entry_json(entry: StoredResult) -> dict[str, Any]:
    return {"campaign": entry.campaign, "run": entry.run, **entry.record.to_json_dict()}


def _emit_json(document: Any) -> None:
    write_json_document(document, "-")


# -- list, show -------------------------------------------------------------------------


def run_list(args: argparse.Namespace) -> int:
    """Handler of ``db list``."""
    if args.limit is not None and args.limit < 0:
        raise InputError(f"--limit: expected N >= 0, got {args.limit}")
    with open_database(args) as db:
        found = db.entries(
            decision=args.decision,
            source=args.source,
            campaign=args.campaign,
            run=args.run,
            limit=args.limit,
        )
        where = db.url
        unreadable = db.unreadable_rows
    report_unreadable_rows("db list", unreadable)
    if args.json:
        _emit_json(
            {
                "database": where,
                "count": len(found),
                "results": [_entry_json(e) for e in found],
                "unreadable": [row.to_json_dict() for row in unreadable],
            }
        )
        return 0
    skipped = f"; {len(unreadable)} unreadable row(s) skipped" if unreadable else ""
    print(f"{len(found)} result(s) in {where}, newest first (angles in arcseconds){skipped}")
    if not found:
        return 0
    header = (
        f"{'calibration_id':<36} {'stamp (UTC)':<20} {'decision':<12} {'source':<11} "
        f"{'Ks':>6} {'ErrR″':>8} {'ErrP″':>8} {'ErrH″':>8} {'samples':>7}  campaign/run"
    )
    print(header)
    for entry in found:
        r = entry.record
        print(
            f"{r.calibration_id:<36} {_utc(r.stamp_ns):<20} {r.decision:<12} "
            f"{r.conditions.source:<11} {_number(r.conditions.ks):>6} "
            f"{_arcsec_cell(r.err_roll)} {_arcsec_cell(r.err_pitch)} "
            f"{_arcsec_cell(r.err_heading)} {r.samples:>7}  {entry.campaign}/{entry.run}"
        )
    return 0


def _details(entry: StoredResult) -> str:
    r = entry.record
    c = r.conditions
    lines = [
        record_summary(r),
        f"  stamp {_utc(r.stamp_ns)} ({r.stamp_ns} ns); campaign {entry.campaign!r}, "
        f"run {entry.run!r}; heading estimator {r.heading_estimator}",
        f"  conditions: source {c.source}, Ks {_number(c.ks)}, swing R "
        f"{_number(c.swing_roll_deg)}°, P {_number(c.swing_pitch_deg)}°, period "
        f"{_number(c.swing_period_s, '.2f')} s, power-on {_seconds(c.power_on_s)}, "
        f"sea state {c.sea_state if c.sea_state is not None else 'n/a'}, "
        f"ship {c.ship_id or 'n/a'}, device {c.device_id or 'n/a'}",
    ]
    segments = []
    for segment in SEGMENTS:
        value = getattr(r, f"err_{segment}")
        samples = getattr(r, f"samples_{segment}")
        segments.append(
            f"{segment.replace('_', ' ')} {arcsec_text(value)} ({samples} samples)"
            if value is not None
            else f"{segment.replace('_', ' ')} n/a ({samples} samples)"
        )
    lines.append("  Eq. 8 segments: " + "; ".join(segments))
    lines.extend(f"  not used: {count} × {key}" for key, count in r.excluded.items())
    return "\n".join(lines)


def run_show(args: argparse.Namespace) -> int:
    """Handler of ``db show``."""
    with open_database(args) as db:
        found = db.entry(args.calibration_id)
        where = db.url
    if found is None:
        raise InputError(f"no result {args.calibration_id!r} in {where}")
    if args.json:
        _emit_json(_entry_json(found))
    else:
        print(_details(found))
    return 0


# -- fit --------------------------------------------------------------------------------


def _reference_conditions(
    records: list[CalibrationRecord], ks: float | None, power_on_s: float | None
) -> tuple[float, float | None, str]:
    """(Ks, power-on, where they come from): the options, else the latest result's.

    `records` are newest first; "the latest result" is the newest with a known Ks.
    """
    latest = next((r for r in records if r.conditions.ks is not None), None)
    from_latest: list[str] = []
    given: list[str] = []
    if ks is None:
        if latest is None or latest.conditions.ks is None:
            msg = "no stored result has a known Ks to evaluate at; give --ks"
            raise InputError(msg)
        ks = latest.conditions.ks
        from_latest.append("Ks")
    else:
        given.append("--ks")
    if power_on_s is None:
        if latest is not None and latest.conditions.power_on_s is not None:
            power_on_s = latest.conditions.power_on_s
            from_latest.append("power-on")
    else:
        given.append("--power-on")
    origin = []
    if from_latest and latest is not None:
        origin.append(f"{' and '.join(from_latest)} of the latest result {latest.calibration_id}")
    if given:
        origin.append(f"{' and '.join(given)} given")
    return ks, power_on_s, "; ".join(origin)


def _fit_json(fit: QuadraticFit, ks: float) -> dict[str, Any]:
    low, high = fit.band(ks, BAND_Z)
    return {
        "a": fit.a,
        "b": fit.b,
        "c": fit.c,
        "residual_std": fit.residual_std,
        "points": fit.points,
        "distinct_ks": fit.distinct_ks,
        "dof": fit.dof,
        "ks_min": fit.ks_min,
        "ks_max": fit.ks_max,
        "value": fit.value(ks),
        "standard_error": fit.standard_error(ks),
        "prediction_standard_error": fit.prediction_standard_error(ks),
        "band": [low, high],
    }


def _fit_document(ext: Extrapolation, where: str, origin: str) -> dict[str, Any]:
    at = ext.estimate
    return {
        "database": where,
        "ks": ext.reference_ks,
        "power_on_s": ext.reference_power_on_s,
        "reference": origin,
        "outside_range": at.outside_range,
        "points": at.points,
        "err_roll": at.errors.roll,
        "err_pitch": at.errors.pitch,
        "err_heading": at.errors.heading,
        "err_roll_stddev": at.stddev.roll,
        "err_pitch_stddev": at.stddev.pitch,
        "err_heading_stddev": at.stddev.heading,
        "band_z": BAND_Z,
        "fits": {
            "err_roll": _fit_json(ext.roll, ext.reference_ks),
            "err_pitch": _fit_json(ext.pitch, ext.reference_ks),
            "err_heading": _fit_json(ext.heading, ext.reference_ks),
        },
        "calibration_ids": list(ext.calibration_ids),
        "weights": list(ext.weights),
        "motion": None
        if ext.motion is None
        else {
            **at.motion.to_json_dict(),  # type: ignore[union-attr]
            "coefficient_fits": [_fit_json(f, ext.reference_ks) for f in ext.motion.coefficients],
            "calibration_ids": list(ext.motion.calibration_ids),
        },
    }


def _fit_lines(ext: Extrapolation, where: str, origin: str) -> list[str]:
    ks = ext.reference_ks
    power_on = ext.reference_power_on_s
    fits = (("ErrR", ext.roll), ("ErrP", ext.pitch), ("ErrH", ext.heading))
    first = ext.roll
    lines = [
        f"Eq. 14 over {first.points} stored result(s) in {where}: {first.distinct_ks} distinct "
        f"Ks in [{first.ks_min:.3f}, {first.ks_max:.3f}], {first.dof} degree(s) of freedom",
        f"weighted for Ks {ks:.3f}, power-on "
        f"{'unknown' if power_on is None else f'{power_on:.0f} s'} ({origin})",
    ]
    for name, fit in fits:
        a, b, c = (float(to_arcsec(v)) for v in fit.coefficients)
        lines.append(
            f"  {name}(Ks) = {a:+.4f}″·Ks² {b:+.4f}″·Ks {c:+.4f}″   "
            f"σ {arcsec_text(fit.residual_std, signed=False)}"
        )
    cells = []
    for name, fit in fits:
        half = BAND_Z * fit.prediction_standard_error(ks)
        cells.append(f"{name} {arcsec_text(fit.value(ks))} ± {arcsec_text(half, signed=False)}")
    lines.append(f"at Ks {ks:.3f}: " + "   ".join(cells))
    lines.append(f"  (± {BAND_Z}·prediction standard error, 95 % band)")
    if not math.isfinite(ext.roll.residual_std):
        lines.append("  no band: exactly three points leave no degree of freedom")
    if ext.estimate.outside_range:
        lines.append(f"  Ks {ks:.3f} is outside the fitted range: this extrapolates the fit")
    if ext.motion is not None:
        model = ext.motion.at(ks)
        lines.append(
            f"motion terms of the most similar result, over the {len(ext.motion.calibration_ids)} "
            f"result(s) with the same terms (Eq. 14 where 3 Ks, else their weighted mean):"
        )
        lines.append(f"  at Ks {ks:.3f}: {model.describe()}")
    return lines


def run_fit(args: argparse.Namespace) -> int:
    """Handler of ``db fit``."""
    for name, value in (("--ks", args.ks), ("--power-on", args.power_on)):
        if value is not None and not (math.isfinite(value) and value >= 0.0):
            raise InputError(f"{name}: expected a finite value >= 0, got {value}")
    with open_database(args) as db:
        where = db.url
        ks, power_on, origin = _reference_conditions(db.list(), args.ks, args.power_on)
        try:
            ext = db.extrapolate(ks, power_on)
        except EstimationError as err:
            msg = f"cannot fit Eq. 14: {err}"
            raise EstimationError(msg) from None
        finally:
            report_unreadable_rows("db fit", db.unreadable_rows)
    if args.json:
        _emit_json(_fit_document(ext, where, origin))
    else:
        print("\n".join(_fit_lines(ext, where, origin)))
    return 0


# -- export, import ---------------------------------------------------------------------


def _format_of(file: str, given: str | None) -> Format:
    if given is not None:
        return "csv" if given == "csv" else "json"
    return "csv" if file.lower().endswith(".csv") else "json"


@contextmanager
def _atomic_text(path: Path) -> Iterator[TextIO]:
    """A text file written beside `path` and renamed onto it only on success."""
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"{path}: directory {parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as handle:
            yield handle
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def run_export(args: argparse.Namespace) -> int:
    """Handler of ``db export``."""
    fmt = _format_of(args.file, args.format)
    to_stdout = args.file == "-"
    path = Path(args.file)
    if not to_stdout and path.exists() and not args.force:
        raise InputError(f"{path} exists already; choose another file or give --force")
    filters = {
        "decision": args.decision,
        "source": args.source,
        "campaign": args.campaign,
        "run": args.run,
    }
    with open_database(args) as db:
        where = db.url
        export = db.export_csv if fmt == "csv" else db.export_json
        if to_stdout:
            count = export(sys.stdout, **filters)
        else:
            with _atomic_text(path) as handle:
                count = export(handle, **filters)
        unreadable = db.unreadable_rows
    summary = {
        "database": where,
        "file": args.file,
        "format": fmt,
        "exported": count,
        "unreadable": [row.to_json_dict() for row in unreadable],
    }
    skipped = f"; skipped {len(unreadable)} row(s) that cannot be read" if unreadable else ""
    if args.json and not to_stdout:
        _emit_json(summary)
    elif not to_stdout:
        print(f"exported {count} result(s) from {where} to {path} ({fmt}){skipped}")
    else:
        print(f"exported {count} result(s) from {where} ({fmt}){skipped}", file=sys.stderr)
    if report_unreadable_rows("db export", unreadable):
        # The file is the backup of every readable row; the status says it is not all.
        return 1
    return 0


def run_import(args: argparse.Namespace) -> int:
    """Handler of ``db import``."""
    fmt = _format_of(args.file, args.format)
    source: str | TextIO = sys.stdin if args.file == "-" else args.file
    if isinstance(source, str):
        # A FIFO would block the import, a device (/dev/zero) never end: said, not "no such file".
        refusal = not_a_regular_file(Path(source), "import file")
        if refusal is not None:
            raise InputError(refusal)
        if not Path(source).is_file():
            raise InputError(f"{source}: no such file")
    with open_database(args, must_exist=False) as db:
        where = db.url
        read = db.import_csv if fmt == "csv" else db.import_json
        summary = read(source, campaign=args.campaign, run=args.run, on_conflict=args.on_conflict)
    if args.json:
        _emit_json(
            {
                "database": where,
                "file": args.file,
                "format": fmt,
                "imported": summary.imported,
                "skipped": summary.skipped,
            }
        )
    else:
        print(
            f"imported {summary.imported} result(s) into {where} from {args.file} ({fmt}); "
            f"skipped {summary.skipped} already stored"
        )
    return 0
