"""Write a scenario as a rosbag2 (MCAP or sqlite3) with its truth and a parameter file.

Layout of ``OUT_BAG/`` (one directory to move around)::

    OUT_BAG/
      metadata.yaml, OUT_BAG_0.mcap (or .db3)   the rosbag2, as ros2 bag record writes it,
                                              with its provenance (io/provenance.py)
      simulation/
        truth.json            config, targets, injected errors, Ks, counts (radians;
                              arcseconds repeated under "_arcsec" keys for people)
        truth.npz             every array of the in-memory Scenario ("attitude.roll", ...)
        theodolite_comp.yaml  ROS 2 parameter file of the scenario (lever arms,
                              targets, database_url, thresholds): pass it as
                              ``theodolite-comp regress OUT_BAG --config ...``

No database password is written anywhere (truth, parameter file, provenance):
it is masked as ``***``, and a masked URL is refused when used, so a
``--database-url`` with a password is given again to the commands reading
the bag.

rosbag2 readers (rosbags, ``ros2 bag``) open only the files ``metadata.yaml``
lists, so the ``simulation/`` subdirectory is invisible to them.

Nothing half-written is left under the requested name: the bag and the
truth are assembled in a hidden staging directory beside it and renamed into
place at the very end; any failure (or Ctrl-C) removes the staging directory.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from theodolite_comp.config import SHARED_SECTION, Settings
from theodolite_comp.credentials import mask_url
from theodolite_comp.errors import BagError, InputError, OutputError
from theodolite_comp.io.bag_files import BagWriter, Storage
from theodolite_comp.io.bag_reading import TopicNames
from theodolite_comp.io.interfaces import typestore
from theodolite_comp.io.provenance import Provenance, attach_provenance
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.simulation import wire
from theodolite_comp.simulation.scenario import Scenario

#: Subdirectory of the bag holding the truth and the parameter file.
TRUTH_DIR: str = "simulation"
TRUTH_JSON: str = "truth.json"
TRUTH_NPZ: str = "truth.npz"
PARAMETERS_FILE: str = "theodolite_comp.yaml"

#: Format tag of truth.json.
TRUTH_FORMAT: str = "theodolite_comp.simulation.truth/1"

#: Progress callback: (messages written, messages in all).
Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class BagSummary:
    """What :func:`write_scenario_bag` wrote.

    Attributes:
        path: The bag directory.
        storage: "mcap" or "sqlite3".
        counts: Messages per topic.
        truth_dir: Directory with truth.json, truth.npz and the parameter file.
        parameters_file: The ROS 2 parameter file of the scenario.
    """

    path: Path
    storage: str
    counts: dict[str, int]
    truth_dir: Path
    parameters_file: Path


def check_output_path(path: Path | str) -> Path:
    """A new bag path: must not exist; its parent directory must.

    Raises:
        InputError: the path exists, or its parent is missing or not a directory.
    """
    p = Path(path)
    if p.exists() or p.is_symlink():
        raise InputError(f"{p} exists already; choose a new output path")
    parent = p.parent if str(p.parent) else Path()
    if not parent.is_dir():
        raise InputError(f"output directory {parent} does not exist")
    if not p.name or p.name in {".", ".."}:
        raise InputError(f"{p}: expected a new directory name for the bag")
    return p


def scenario_parameters(scenario: Scenario) -> dict[str, Any]:
    """The ROS 2 parameter document (``/**: ros__parameters: ...``) describing a scenario.

    The CONTRACT keys (lever arms, targets, database_url) plus the method
    thresholds at their defaults (:class:`theodolite_comp.config.Settings`),
    with ``refraction_coefficient`` and the theodolite's and attitude
    system's random errors the scenario's. Doubles are written as doubles
    (ROS 2 typing).
    """
    cfg = scenario.config
    defaults = {f.name: f.default for f in fields(Settings)}
    params: dict[str, Any] = {
        "lever_arm_gps1": [float(v) for v in cfg.lever_arm_gps1],
        "lever_arm_gps2": [float(v) for v in cfg.lever_arm_gps2],
        "target_ids": [t.target_id for t in scenario.targets],
        "target_latitudes": [float(t.latitude_deg) for t in scenario.targets],
        "target_longitudes": [float(t.longitude_deg) for t in scenario.targets],
        "target_heights": [float(t.height_m) for t in scenario.targets],
        # Never the password: the file goes wherever the bag goes (--database-url gives it).
        "database_url": mask_url(cfg.database_url),
    }
    for key in ("epsilon_roll", "epsilon_pitch", "min_segment_samples", "heading_estimator"):
        params[key] = defaults[key]
    params["refraction_coefficient"] = float(cfg.refraction_k)
    for key in (
        "agreement_tolerance_arcsec",
        "estimator",
        "max_estimate_sigma_arcsec",
        "error_block_s",
    ):
        params[key] = defaults[key]
    # The random errors the scenario draws, as an operator would configure them.
    noise = cfg.noise
    params["theodolite_noise_arcsec"] = float(cfg.theodolite_noise / ARCSEC) if noise else 0.0
    params["attitude_noise_arcsec"] = [
        float(v / ARCSEC) if noise else 0.0 for v in cfg.errors.noise
    ]
    return {SHARED_SECTION: {"ros__parameters": params}}


def write_parameters(scenario: Scenario, path: Path) -> None:
    """Write :func:`parameters_text` to `path`."""
    path.write_text(parameters_text(scenario), encoding="utf-8")


def parameters_text(scenario: Scenario) -> str:
    """:func:`scenario_parameters` as a commented YAML file's text."""
    cfg = scenario.config
    header = (
        "# ROS 2 parameter file written by theodolite-comp simulate for a simulated\n"
        f"# scenario: kind {cfg.kind}, sea state {cfg.sea_state}, seed {cfg.seed}, "
        f"duration {cfg.duration_s:g} s.\n"
        "# Lever arms: T as seen from each antenna, deck frame [x bow, y up, z starboard], m.\n"
        "# Targets: WGS-84 degrees, ellipsoidal heights in metres.\n"
        "# Every key is explained in config/theodolite_comp.yaml.\n"
    )
    body = yaml.safe_dump(
        scenario_parameters(scenario), sort_keys=False, default_flow_style=None, width=100000
    )
    return header + body


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    return value


def truth_document(scenario: Scenario, counts: dict[str, int] | None = None) -> dict[str, Any]:
    """The scalar truth of a scenario as plain JSON values (radians, and arcseconds for people)."""
    truth = scenario.truth

    def arcsec(v: tuple[float, float, float]) -> list[float]:
        return [x / ARCSEC for x in v]

    config = asdict(scenario.config)
    config["database_url"] = mask_url(scenario.config.database_url)
    doc = {
        "format": TRUTH_FORMAT,
        "config": config,
        "targets": [asdict(t) for t in scenario.targets],
        "motion": asdict(scenario.spec),
        "truth": {
            "constant_bias": list(truth.constant_bias),
            "constant_bias_arcsec": arcsec(truth.constant_bias),
            "settling_bias_start": list(truth.settling_bias_start),
            "settling_bias_end": list(truth.settling_bias_end),
            "mean_error": list(truth.mean_error),
            "mean_error_arcsec": arcsec(truth.mean_error),
            # CONTRACT time_offset: attitude stamp minus measurement epoch (the
            # theodolite's clock runs clock_offset_s ahead of the attitude's).
            "time_offset_s": -scenario.config.clock_offset_s,
            "ks": truth.ks,
            "nominal_ks": truth.nominal_ks,
            "sea_state": asdict(truth.sea_state),
            "clock_offset_s": scenario.config.clock_offset_s,
            "power_on_s": scenario.config.power_on_s,
        },
        "counts": counts or {},
        "axes": "triples are (roll, pitch, heading); errors are measured minus true",
    }
    out: dict[str, Any] = _jsonable(doc)
    return out


def truth_arrays(scenario: Scenario) -> dict[str, np.ndarray]:
    """Every array of the scenario, keyed ``group.field`` (for truth.npz)."""
    out: dict[str, np.ndarray] = {}
    for group in ("attitude", "gps1", "gps2", "theodolite"):
        data = getattr(scenario, group)
        for f in fields(data):
            out[f"{group}.{f.name}"] = np.asarray(getattr(data, f.name))
    for name in (
        "station_stamp_ns",
        "station_latitude_deg",
        "station_longitude_deg",
        "station_height_m",
    ):
        out[f"truth.{name}"] = np.asarray(getattr(scenario.truth, name))
    return out


def write_truth(scenario: Scenario, directory: Path, counts: dict[str, int] | None = None) -> None:
    """Write truth.json, truth.npz and the parameter file into ``directory`` (created)."""
    directory.mkdir()
    (directory / TRUTH_JSON).write_text(
        json.dumps(truth_document(scenario, counts), indent=2, allow_nan=False) + "\n",
        encoding="utf-8",
    )
    np.savez_compressed(directory / TRUTH_NPZ, allow_pickle=False, **truth_arrays(scenario))
    write_parameters(scenario, directory / PARAMETERS_FILE)


def read_truth(bag: Path | str) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The truth written beside a simulated bag: (truth.json document, truth.npz arrays).

    Raises:
        BagError: the bag has no readable simulation truth.
    """
    directory = Path(bag) / TRUTH_DIR
    try:
        doc = json.loads((directory / TRUTH_JSON).read_text(encoding="utf-8"))
        with np.load(directory / TRUTH_NPZ, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError) as err:
        raise BagError(f"{bag}: no readable simulation truth in {directory}: {err}") from err
    if doc.get("format") != TRUTH_FORMAT:
        raise BagError(f"{directory / TRUTH_JSON}: unknown format {doc.get('format')!r}")
    return doc, arrays


class _RosbagsMessages:
    """Builds rosbags message objects of the scenario, one per (stream, index)."""

    def __init__(self, scenario: Scenario) -> None:
        store = typestore()
        types = store.types
        self._header = types["std_msgs/msg/Header"]
        self._time = types["builtin_interfaces/msg/Time"]
        self._attitude = types[wire.SHIP_ATTITUDE]
        self._angles = types[wire.THEODOLITE_ANGLES]
        self._fix = types[wire.NAV_SAT_FIX]
        self._status = types["sensor_msgs/msg/NavSatStatus"]
        self._imu = types[wire.IMU]
        self._quaternion = types["geometry_msgs/msg/Quaternion"]
        self._vector = types["geometry_msgs/msg/Vector3"]
        self.c = wire.columns(scenario)

    def header(self, stamp_ns: int, frame_id: str) -> Any:
        sec, nanosec = wire.split_stamp(stamp_ns)
        return self._header(stamp=self._time(sec=sec, nanosec=nanosec), frame_id=frame_id)

    def build(self, key: str, i: int) -> Any:
        c = self.c
        if key == "attitude":
            return self._attitude(
                header=self.header(c.att_stamp[i], wire.DECK_FRAME),
                roll=c.roll[i],
                pitch=c.pitch[i],
                heading=c.heading[i],
            )
        if key == "imu":
            x, y, z, w = c.quaternion[i]
            zero = self._vector(x=0.0, y=0.0, z=0.0)
            return self._imu(
                header=self.header(c.att_stamp[i], wire.DECK_FRAME),
                orientation=self._quaternion(x=x, y=y, z=z, w=w),
                orientation_covariance=c.imu_covariance,
                angular_velocity=zero,
                angular_velocity_covariance=wire.IMU_NOT_PROVIDED,
                linear_acceleration=zero,
                linear_acceleration_covariance=wire.IMU_NOT_PROVIDED,
            )
        if key in ("gps1", "gps2"):
            j = 0 if key == "gps1" else 1
            return self._fix(
                header=self.header(c.fix_stamp[j][i], wire.GPS_FRAMES[j]),
                status=self._status(status=wire.STATUS_GBAS_FIX, service=wire.SERVICE_GPS),
                latitude=c.fix_lat[j][i],
                longitude=c.fix_lon[j][i],
                altitude=c.fix_alt[j][i],
                position_covariance=c.fix_covariance[j],
                position_covariance_type=wire.COVARIANCE_TYPE_DIAGONAL_KNOWN,
            )
        return self._angles(
            header=self.header(c.theo_stamp[i], wire.DECK_FRAME),
            target_id=c.target_id[i],
            azimuth=c.azimuth[i],
            elevation=c.elevation[i],
        )


def simulation_provenance(scenario: Scenario) -> Provenance:
    """What a simulated bag records of its making: the scenario and its parameter file."""
    where = f"{TRUTH_DIR}/{PARAMETERS_FILE} (in the bag)"
    provenance = Provenance(command="simulate", options=_jsonable(asdict(scenario.config)))
    return provenance.with_configuration_text(where, parameters_text(scenario))


def write_scenario_bag(
    scenario: Scenario,
    path: Path | str,
    *,
    storage: Storage = "mcap",
    attitude: bool = True,
    imu: bool = False,
    names: TopicNames | None = None,
    progress: Progress | None = None,
) -> BagSummary:
    """Write a scenario as a rosbag2 with its truth and parameter file (module docstring).

    Args:
        scenario: The scenario.
        path: The bag directory to create; must not exist (its parent must).
        storage: "mcap" (default) or "sqlite3".
        attitude: Write the ``attitude`` topic (ShipAttitude).
        imu: Write the ``imu`` topic (sensor_msgs/Imu) as well.
        names: Topic names (CONTRACT defaults).
        progress: Called as ``progress(done, total)`` while writing.

    Returns:
        What was written.

    Raises:
        InputError: the path exists, its parent is missing, or the storage is unknown.
        BagError: the finished bag could not be moved into place.
        OutputError: writing failed (a disk full; nothing is left under ``path``).
    """
    out = check_output_path(path)
    if storage not in ("mcap", "sqlite3"):
        raise InputError(f"storage: expected 'mcap' or 'sqlite3', got {storage!r}")
    if not (attitude or imu):
        raise InputError("attitude, imu: at least one attitude topic must be written")
    selected = wire.streams(scenario, names=names, attitude=attitude, imu=imu)
    which, index, stamps = wire.merged_order(selected)
    keys = [s.key for s in selected]
    total = int(stamps.size)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.simulate-", dir=out.parent))
    try:
        staged = staging / out.name
        builder = _RosbagsMessages(scenario)
        step = max(1, total // 200)
        with BagWriter(staged, storage=storage) as writer:
            for s in selected:
                writer.add_topic(s.topic, s.msgtype)
            topics = [s.topic for s in selected]
            msgtypes = [s.msgtype for s in selected]
            # One message per iteration: the writer's API is per message; the math is done.
            for n, (k, i, stamp) in enumerate(
                zip(which.tolist(), index.tolist(), stamps.tolist(), strict=True)
            ):
                writer.write(topics[k], msgtypes[k], stamp, builder.build(keys[k], i))
                if progress is not None and n % step == 0:
                    progress(n, total)
            attach_provenance(
                writer, simulation_provenance(scenario), [scenario.config.database_url]
            )
            counts = dict(writer.counts)
        write_truth(scenario, staged / TRUTH_DIR, counts)
        try:
            os.rename(staged, out)
        except OSError as err:
            raise BagError(f"could not move the finished bag to {out}: {err.strerror}") from err
        if progress is not None:
            progress(total, total)
    except (OSError, OutputError) as err:  # a disk full: no fault of the input
        cause = err.__cause__ if isinstance(err, OutputError) and err.__cause__ else err
        raise OutputError(f"could not write {out}: {cause}") from err
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    truth_dir = out / TRUTH_DIR
    return BagSummary(
        path=out,
        storage=storage,
        counts=counts,
        truth_dir=truth_dir,
        parameters_file=truth_dir / PARAMETERS_FILE,
    )
