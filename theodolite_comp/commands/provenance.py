"""`theodolite-comp provenance BAG`: where a bag this package wrote came from.

Shows what `compensate` (or `simulate`) recorded inside the bag
(io/provenance.py): the package version, the input bag and its files' SHA-256,
the parameter file, the calibration record applied and the options.
``--json`` writes all of it, the documents' texts included; ``--extract DIR``
writes the documents as files (``configuration.yaml`` and ``calibration.json``
can be passed straight back to ``compensate --config``/``--calibration``).
Exit status 2 for a bag without provenance.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from theodolite_comp.commands.common import (
    check_json_target,
    human_stream,
    record_summary,
    write_json,
)
from theodolite_comp.errors import InputError
from theodolite_comp.io.provenance import Provenance, read_provenance
from theodolite_comp.procedure.calibration_record import CalibrationRecord


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "provenance",
        help="show where a bag written by theodolite-comp came from",
        description="Show the provenance a bag written by `compensate` or `simulate` "
        "carries: package version, input bag, parameter file, calibration, options.",
    )
    p.add_argument("bag", metavar="BAG", type=Path, help="rosbag2 directory (or one .mcap file)")
    p.add_argument("--json", metavar="FILE", help="write everything as JSON ('-': stdout)")
    p.add_argument(
        "--extract",
        metavar="DIR",
        type=Path,
        help="write the documents (configuration.yaml, calibration.json, ...) into DIR",
    )
    p.set_defaults(handler=run)


def _input_lines(bag: dict[str, Any]) -> list[str]:
    head = f"input bag: {bag.get('path', '?')}"
    if "storage" in bag:
        head += (
            f" ({bag['storage']}, {bag.get('message_count', 0)} messages, "
            f"{bag.get('duration_ns', 0) / 1e9:.1f} s)"
        )
    return [head] + [
        f"  {f['name']}: {f['size']} bytes, sha256 {f['sha256']}" for f in bag.get("files", [])
    ]


def provenance_text(bag: Path, found: Provenance) -> str:
    """The human report of a bag's provenance."""
    lines = [
        f"{bag}: written by theodolite_comp {found.package_version} "
        f"({found.command}) at {found.created}"
    ]
    if found.input_bag:
        lines += _input_lines(found.input_bag)
    if found.configuration_path:
        lines.append(
            f"configuration: {found.configuration_path} (sha256 {found.configuration_sha256})"
        )
    document = found.calibration()
    if document is not None:
        lines.append(f"calibration from {found.calibration_source}:")
        lines += [
            f"  {line}"
            for line in record_summary(CalibrationRecord.from_json_dict(document)).splitlines()
        ]
    elif found.calibration_source:
        lines.append(f"calibration: {found.calibration_source}")
    if found.options:
        lines.append(
            "options: "
            + ", ".join(f"{k}={json.dumps(v)}" for k, v in sorted(found.options.items()))
        )
    if found.documents:
        lines.append("documents: " + ", ".join(sorted(found.documents)))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    check_json_target(args)
    found = read_provenance(args.bag)
    if found is None:
        msg = f"{args.bag} carries no theodolite_comp provenance (not written by compensate?)"
        raise InputError(msg)
    if args.extract is not None:
        existing = sorted(n for n in found.documents if (args.extract / n).exists())
        if existing:
            msg = f"--extract {args.extract}: {', '.join(existing)} exist(s) already"
            raise InputError(msg)
        args.extract.mkdir(parents=True, exist_ok=True)
        for name, text in sorted(found.documents.items()):
            (args.extract / name).write_text(text, encoding="utf-8")
    print(provenance_text(args.bag, found), file=human_stream(args))
    if args.json:
        write_json(found.to_json_dict(), args.json)
    return 0
