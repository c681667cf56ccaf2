"""Export and import of stored results as JSON and CSV.

JSON: one object ``{"format": "theodolite_comp.regression_database",
"format_version": 1, "schema_version": N, "results": [...]}``; each result is
`CalibrationRecord.to_json_dict` (the CalibrationResult fields at the top
level, NaN as ``null``) plus ``campaign`` and ``run``. On import a bare list
of results, or a single result object (what ``regress --json`` writes), is
accepted too; a result without ``campaign``/``run`` gets the defaults given.

CSV (RFC 4180: CRLF line ends, a field holding a line end quoted): a header
row, then one row per result: ``campaign``, ``run``, then
`calibration_record.FLAT_FIELDS` (conditions as ``conditions.<name>``).
An empty cell is None in an optional field and NaN in a plain float field;
floats are written with ``repr`` and read back bit-exact.

Parsing validates every row and names the row (1-based, in file order) and
the field of the first error; nothing is half-parsed.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Final, TextIO, cast

from theodolite_comp.errors import InputError
from theodolite_comp.procedure.calibration_record import (
    FLAT_FIELDS,
    OPTIONAL_FIELDS,
    CalibrationRecord,
    current_names,
)
from theodolite_comp.stored_text import NAME_LENGTH, check_text

EXPORT_FORMAT: Final = "theodolite_comp.regression_database"
EXPORT_FORMAT_VERSION: Final = 1
CSV_COLUMNS: Final[tuple[str, ...]] = ("campaign", "run", *FLAT_FIELDS)
#: The longest CSV field read, characters.
CSV_FIELD_LIMIT: Final = 1 << 30

PathOrFile = str | os.PathLike[str] | TextIO
"""A file name, or an open text file."""


@dataclass(frozen=True)
class StoredResult:
    """A stored result with where it belongs.

    Attributes:
        record: the calibration result.
        campaign: its campaign name.
        run: its run name inside the campaign.
    """

    record: CalibrationRecord
    campaign: str
    run: str


def check_name(label: str, value: object) -> str:
    """A campaign or run name: a non-empty string of at most `NAME_LENGTH` characters that
    both backends store (`stored_text`)."""
    if not isinstance(value, str) or not value.strip() or len(value) > NAME_LENGTH:
        shown = repr(value) if not isinstance(value, str) or len(value) <= 200 else len(value)
        raise InputError(f"{label}: expected a name of 1-{NAME_LENGTH} characters, got {shown}")
    return check_text(label, value)


def to_json_document(entries: Sequence[StoredResult], schema_version: int) -> dict[str, object]:
    """The JSON export document of ``entries``."""
    return {
        "format": EXPORT_FORMAT,
        "format_version": EXPORT_FORMAT_VERSION,
        "schema_version": schema_version,
        "results": [
            {"campaign": e.campaign, "run": e.run, **e.record.to_json_dict()} for e in entries
        ],
    }


def write_json(entries: Sequence[StoredResult], target: PathOrFile, schema_version: int) -> None:
    """Write ``entries`` as a JSON export document (strict JSON: no NaN tokens)."""
    document = to_json_document(entries, schema_version)
    with _open(target, "w") as handle:
        json.dump(document, handle, indent=2, allow_nan=False)
        handle.write("\n")


def parse_json_document(
    document: object, *, default_campaign: str, default_run: str
) -> list[StoredResult]:
    """Validate and parse an export document, a list of results or one result.

    Raises:
        InputError: naming the row and the field of the first bad value.
    """
    items: list[object]
    if isinstance(document, list):
        items = document
    elif isinstance(document, Mapping) and "results" in document:
        fmt = document.get("format", EXPORT_FORMAT)
        if fmt != EXPORT_FORMAT:
            raise InputError(f"format: expected {EXPORT_FORMAT!r}, got {fmt!r}")
        results = document["results"]
        if not isinstance(results, list):
            raise InputError("results: expected a list")
        items = cast(list[object], results)
    elif isinstance(document, Mapping) and "calibration_id" in document:
        items = [document]
    else:
        raise InputError("expected an export document, a list of results or one result object")
    parsed = []
    for number, item in enumerate(items, start=1):
        if not isinstance(item, Mapping):
            raise InputError(f"row {number}: expected an object, got {type(item).__name__}")
        data = cast(Mapping[str, object], item)
        try:
            campaign = check_name("field 'campaign'", data.get("campaign", default_campaign))
            run = check_name("field 'run'", data.get("run", default_run))
            record = CalibrationRecord.from_json_dict(data)
        except InputError as exc:
            raise InputError(f"row {number}: {exc}") from None
        parsed.append(StoredResult(record=record, campaign=campaign, run=run))
    return _no_duplicates(parsed)


def read_json(source: PathOrFile, *, default_campaign: str, default_run: str) -> list[StoredResult]:
    """Read and validate a JSON file (see `parse_json_document`)."""
    with _open(source, "r") as handle:
        try:
            document = json.load(handle)
        except RecursionError:
            raise InputError(f"{_name(source)}: JSON nested too deeply to read") from None
        except ValueError as exc:  # JSONDecodeError, or an integer of over 4300 digits
            raise InputError(f"{_name(source)}: not JSON ({exc})") from None
    return parse_json_document(document, default_campaign=default_campaign, default_run=default_run)


def write_csv(entries: Sequence[StoredResult], target: PathOrFile) -> None:
    """Write ``entries`` as CSV (header `CSV_COLUMNS`)."""
    with _open(target, "w") as handle:
        # RFC 4180's CRLF: csv quotes a field holding any character of the line end, so a
        # lone "\r" in a text (not quoted with "\n" alone) cannot split the row on reading.
        writer = csv.writer(handle, lineterminator="\r\n")
        writer.writerow(CSV_COLUMNS)
        for entry in entries:
            flat = entry.record.to_flat_dict()
            row = [entry.campaign, entry.run, *(_cell(flat[name]) for name in FLAT_FIELDS)]
            writer.writerow(row)


def read_csv(source: PathOrFile, *, default_campaign: str, default_run: str) -> list[StoredResult]:
    """Read and validate a CSV file as written by `write_csv`.

    ``campaign`` and ``run`` columns may be absent (the defaults apply).

    Raises:
        InputError: a column is missing, or naming the row and field of the
            first bad value.
    """
    # A field may be long (``excluded`` names every unknown target: 760 of them made
    # 128 KB, csv's default limit): the limit is what one row of a 1 GB file could hold.
    csv.field_size_limit(max(csv.field_size_limit(), CSV_FIELD_LIMIT))
    with _open(source, "r") as handle:
        reader = csv.DictReader(handle)
        header = reader.fieldnames or []
        present = {*current_names(dict.fromkeys(header)), *OPTIONAL_FIELDS}
        missing = [name for name in FLAT_FIELDS if name not in present]
        if missing:
            raise InputError(
                f"{_name(source)}: header lacks column(s) {', '.join(repr(m) for m in missing)}"
            )
        parsed = []
        for number, row in enumerate(reader, start=1):
            if None in row:
                raise InputError(f"row {number}: more cells than header columns")
            try:
                campaign = check_name("field 'campaign'", row.get("campaign") or default_campaign)
                run = check_name("field 'run'", row.get("run") or default_run)
                record = CalibrationRecord.from_text_row(row)
            except InputError as exc:
                raise InputError(f"row {number}: {exc}") from None
            parsed.append(StoredResult(record=record, campaign=campaign, run=run))
    return _no_duplicates(parsed)


def _no_duplicates(entries: list[StoredResult]) -> list[StoredResult]:
    first: dict[str, int] = {}
    for number, entry in enumerate(entries, start=1):
        cid = entry.record.calibration_id
        if cid in first:
            raise InputError(
                f"row {number}: field 'calibration_id': {cid!r} repeats row {first[cid]}"
            )
        first[cid] = number
    return entries


def _cell(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return "nan" if math.isnan(value) else repr(value)
    return str(value)


def _name(source: PathOrFile) -> str:
    if isinstance(source, str | os.PathLike):
        return os.fspath(source)
    return getattr(source, "name", "<stream>")


@contextmanager
def _open(target: PathOrFile, mode: str) -> Iterator[TextIO]:
    if isinstance(target, io.TextIOBase) or not isinstance(target, str | os.PathLike):
        yield cast(TextIO, target)
        return
    path = Path(target)
    try:
        handle = path.open(mode, encoding="utf-8", newline="")
    except OSError as exc:
        verb = "read" if mode == "r" else "write"
        raise InputError(f"{path}: cannot {verb} ({exc.strerror or exc})") from None
    with handle:
        yield cast(TextIO, handle)
