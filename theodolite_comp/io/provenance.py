"""Where a bag written by theodolite_comp came from, carried inside the bag.

A :class:`Provenance` names the command and package version that wrote the bag,
when, the input bag (path, storage, counts, and each file's size and SHA-256),
the parameter file (path, SHA-256 and text), the calibration record applied
(its JSON document, and whether it came from a file or the database) and the
command's other options. Where it is kept:

- in every bag, the summary as JSON under the metadata's ``custom_data`` key
  ``theodolite_comp.provenance`` (metadata.yaml, and inside the bag file,
  where ``ros2 bag`` and rosbags keep the metadata);
- MCAP: the summary again as a metadata record ``theodolite_comp.provenance``
  (string pairs) and the documents as attachments ``calibration.json``,
  ``configuration.yaml`` and ``input_metadata.yaml`` (the input bag's own
  metadata), written with the mcap library, so any MCAP tool (Foxglove, the
  ``mcap`` CLI: ``mcap get attachment``) can show them;
- sqlite3, which has no attachments: each document under the ``custom_data``
  key ``theodolite_comp.provenance.<document name>``.

No credential is kept: every URL in the summary and the documents (a
parameter file's ``database_url``, an input bag's own provenance) is masked
(:mod:`theodolite_comp.credentials`) when written and again when read (a bag
written before this rule), and the parameter file's SHA-256 is that of the
text kept.

:func:`read_provenance` reads it back from either storage.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader

from theodolite_comp import __version__
from theodolite_comp.credentials import mask_credentials
from theodolite_comp.errors import BagError
from theodolite_comp.io.bag_files import BagWriter, check_bag_files
from theodolite_comp.io.mcap_storage import Attachment

#: Format tag of the summary.
PROVENANCE_FORMAT = "theodolite_comp.provenance/1"
#: custom_data key and MCAP metadata record name of the summary.
PROVENANCE_KEY = "theodolite_comp.provenance"

CALIBRATION_DOCUMENT = "calibration.json"
CONFIGURATION_DOCUMENT = "configuration.yaml"
INPUT_METADATA_DOCUMENT = "input_metadata.yaml"
MEDIA_TYPES = {
    CALIBRATION_DOCUMENT: "application/json",
    CONFIGURATION_DOCUMENT: "application/yaml",
    INPUT_METADATA_DOCUMENT: "application/yaml",
}


def sha256_of(path: Path) -> str:
    """Hex SHA-256 of a file, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        while block := handle.read(1 << 20):
            digest.update(block)
    return digest.hexdigest()


def bag_metadata(path: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` of a bag directory's metadata.yaml."""
    try:
        document = yaml.safe_load((path / "metadata.yaml").read_text(encoding="utf-8"))
        info = document["rosbag2_bagfile_information"]
    except (OSError, yaml.YAMLError, KeyError, TypeError) as err:
        msg = f"{path}: no readable rosbag2 metadata.yaml ({err})"
        raise BagError(msg) from err
    if not isinstance(info, dict):
        msg = f"{path}/metadata.yaml: rosbag2_bagfile_information is not a mapping"
        raise BagError(msg)
    return info


@dataclass(frozen=True)
class Provenance:
    """Where a bag came from (module docstring). Documents are texts, "" when absent."""

    command: str
    package_version: str = __version__
    created: str = field(default_factory=lambda: datetime.now(UTC).isoformat(timespec="seconds"))
    input_bag: dict[str, Any] | None = None
    configuration_path: str = ""
    configuration_sha256: str = ""
    calibration_id: str = ""
    calibration_source: str = ""
    options: dict[str, Any] = field(default_factory=dict)
    documents: dict[str, str] = field(default_factory=dict)

    def with_input_bag(self, path: Path) -> Provenance:
        """This provenance with the input bag described (metadata, file sizes, SHA-256)."""
        path = Path(path)
        check_bag_files(path)  # its files are read whole below (SHA-256)
        description: dict[str, Any] = {"path": str(path.absolute())}
        documents = dict(self.documents)
        if path.is_dir():
            info = bag_metadata(path)
            description |= {
                "storage": info.get("storage_identifier", ""),
                "message_count": info.get("message_count", 0),
                "starting_time_ns": (info.get("starting_time") or {}).get(
                    "nanoseconds_since_epoch", 0
                ),
                "duration_ns": (info.get("duration") or {}).get("nanoseconds", 0),
                "files": [_file_entry(path / name) for name in info.get("relative_file_paths", [])],
            }
            documents[INPUT_METADATA_DOCUMENT] = (path / "metadata.yaml").read_text("utf-8")
        else:
            description["files"] = [_file_entry(path)]
        return replace(self, input_bag=description, documents=documents)

    def with_configuration(self, path: Path) -> Provenance:
        """This provenance with the parameter file's path, SHA-256 and text."""
        path = Path(path)
        return self.with_configuration_text(str(path.absolute()), path.read_text("utf-8"))

    def with_configuration_text(self, where: str, text: str) -> Provenance:
        """This provenance with a parameter file's text, and where it is."""
        return replace(
            self,
            configuration_path=where,
            configuration_sha256=hashlib.sha256(text.encode()).hexdigest(),
            documents={**self.documents, CONFIGURATION_DOCUMENT: text},
        )

    def with_calibration(self, document: dict[str, Any] | None, source: str) -> Provenance:
        """This provenance with the calibration record applied (None: none was)."""
        documents = dict(self.documents)
        if document is not None:
            documents[CALIBRATION_DOCUMENT] = json.dumps(document, indent=2, allow_nan=False) + "\n"
        calibration_id = "" if document is None else str(document.get("calibration_id", ""))
        return replace(
            self, calibration_id=calibration_id, calibration_source=source, documents=documents
        )

    def masked(self, urls: Iterable[str] = ()) -> Provenance:
        """This provenance with every credential masked (``urls``: ones known to be in it)."""
        known = tuple(urls)

        def mask(text: str) -> str:
            return mask_credentials(text, known)

        documents = {name: mask(text) for name, text in self.documents.items()}
        configuration = documents.get(CONFIGURATION_DOCUMENT)
        digest = self.configuration_sha256
        if configuration is not None and configuration != self.documents[CONFIGURATION_DOCUMENT]:
            digest = hashlib.sha256(configuration.encode()).hexdigest()
        return replace(
            self,
            input_bag=_masked_json(self.input_bag, mask),
            configuration_path=mask(self.configuration_path),
            configuration_sha256=digest,
            calibration_source=mask(self.calibration_source),
            options=_masked_json(self.options, mask) or {},
            documents=documents,
        )

    def summary(self) -> dict[str, str]:
        """The string pairs of the MCAP metadata record (and of the custom_data JSON)."""
        return {
            "format": PROVENANCE_FORMAT,
            "command": self.command,
            "package_version": self.package_version,
            "created": self.created,
            "input_bag": json.dumps(self.input_bag, sort_keys=True) if self.input_bag else "",
            "configuration_path": self.configuration_path,
            "configuration_sha256": self.configuration_sha256,
            "calibration_id": self.calibration_id,
            "calibration_source": self.calibration_source,
            "options": json.dumps(self.options, sort_keys=True),
            "documents": ",".join(sorted(self.documents)),
        }

    @classmethod
    def from_summary(cls, summary: dict[str, str], documents: dict[str, str]) -> Provenance:
        """Back from :meth:`summary` and the documents; BagError if it is not ours."""
        if summary.get("format") != PROVENANCE_FORMAT:
            msg = f"provenance format {summary.get('format')!r}, expected {PROVENANCE_FORMAT!r}"
            raise BagError(msg)
        try:
            return cls(
                command=summary["command"],
                package_version=summary["package_version"],
                created=summary["created"],
                input_bag=json.loads(summary["input_bag"]) if summary["input_bag"] else None,
                configuration_path=summary["configuration_path"],
                configuration_sha256=summary["configuration_sha256"],
                calibration_id=summary["calibration_id"],
                calibration_source=summary["calibration_source"],
                options=json.loads(summary["options"]),
                documents=documents,
            )
        except (KeyError, json.JSONDecodeError) as err:
            msg = f"damaged provenance: {type(err).__name__} {err}"
            raise BagError(msg) from err

    def calibration(self) -> dict[str, Any] | None:
        """The calibration record's JSON document, or None."""
        text = self.documents.get(CALIBRATION_DOCUMENT)
        return None if text is None else dict(json.loads(text))

    def to_json_dict(self) -> dict[str, Any]:
        """Everything, the documents as texts (the calibration as its JSON object)."""
        out: dict[str, Any] = {
            k: v for k, v in self.summary().items() if k not in ("input_bag", "options")
        }
        out |= {"input_bag": self.input_bag, "options": self.options}
        out["calibration"] = self.calibration()
        out["documents"] = dict(self.documents)
        return out


def _masked_json(value: dict[str, Any] | None, mask: Callable[[str], str]) -> dict[str, Any] | None:
    """A JSON object with its strings masked (through its text: every string, at any depth)."""
    if value is None:
        return None
    return dict(json.loads(mask(json.dumps(value))))


def _file_entry(path: Path) -> dict[str, Any]:
    return {"name": path.name, "size": path.stat().st_size, "sha256": sha256_of(path)}


def attach_provenance(writer: BagWriter, provenance: Provenance, urls: Iterable[str] = ()) -> None:
    """Put `provenance`, credentials masked, into the bag being written (module docstring:
    where); ``urls``: database URLs known to be in it (the parameter file's)."""
    provenance = provenance.masked(urls)
    summary = provenance.summary()
    writer.set_custom_data(PROVENANCE_KEY, json.dumps(summary, sort_keys=True))
    if writer.storage == "mcap":
        writer.add_metadata(PROVENANCE_KEY, summary)
        for name, text in sorted(provenance.documents.items()):
            writer.attach(Attachment(name, MEDIA_TYPES.get(name, "text/plain"), text.encode()))
    else:
        for name, text in sorted(provenance.documents.items()):
            writer.set_custom_data(f"{PROVENANCE_KEY}.{name}", text)


def read_provenance(path: Path | str) -> Provenance | None:
    """The provenance of a bag directory (or one .mcap file); None if it has none.

    Raises:
        BagError: the path is not a readable bag, or its provenance is damaged.
    """
    path = Path(path)
    if not path.exists():
        msg = f"bag {path} does not exist"
        raise BagError(msg)
    check_bag_files(path)
    if path.is_file():
        return _from_mcap(path) if path.suffix == ".mcap" else None
    info = bag_metadata(path)
    for name in info.get("relative_file_paths", []):
        if str(name).endswith(".mcap"):
            found = _from_mcap(path / name)
            if found is not None:
                return found
    custom = info.get("custom_data") or {}
    if PROVENANCE_KEY not in custom:
        return None
    try:
        summary = json.loads(custom[PROVENANCE_KEY])
    except json.JSONDecodeError as err:
        msg = f"{path}: damaged provenance in custom_data: {err}"
        raise BagError(msg) from err
    prefix = f"{PROVENANCE_KEY}."
    documents = {k[len(prefix) :]: v for k, v in custom.items() if k.startswith(prefix)}
    return Provenance.from_summary(summary, documents).masked()


def _from_mcap(path: Path) -> Provenance | None:
    """The provenance records of one MCAP file, or None."""
    try:
        with path.open("rb") as handle:
            reader = make_reader(handle)
            summary = next(
                (dict(m.metadata) for m in reader.iter_metadata() if m.name == PROVENANCE_KEY),
                None,
            )
            if summary is None:
                return None
            wanted = set(summary.get("documents", "").split(",")) - {""}
            documents = {
                a.name: bytes(a.data).decode("utf-8")
                for a in reader.iter_attachments()
                if a.name in wanted
            }
    except (OSError, McapError, UnicodeDecodeError, ValueError) as err:
        msg = f"cannot read the provenance of {path}: {err}"
        raise BagError(msg) from err
    return Provenance.from_summary(summary, documents).masked()
