"""The CONTRACT topics of a rosbag2 as arrays, for the offline tools.

Stamps are the messages' header stamps (the measurement epochs), not the bag's
receive times. Attitude is sorted by stamp and exact duplicates are dropped
(counted), so it can be interpolated to each theodolite epoch; theodolite
measurements keep their order, since each one must lead to one output.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.attitude import quaternion_to_attitude
from theodolite_comp.bag_io import BagReader
from theodolite_comp.errors import BagError, InputError

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TopicNames:
    """Topic names to read (CONTRACT defaults; a leading '/' in the bag is accepted)."""

    theodolite: str = "theodolite/angles"
    attitude: str = "attitude"
    imu: str = "imu"
    gps1: str = "gps1/fix"
    gps2: str = "gps2/fix"


@dataclass(frozen=True)
class TheodoliteSeries:
    """Theodolite measurements in bag order."""

    stamp_ns: IntArray
    target_id: NDArray[np.str_]
    azimuth: FloatArray
    elevation: FloatArray
    frame_id: NDArray[np.str_]

    def __len__(self) -> int:
        return int(self.stamp_ns.size)


@dataclass(frozen=True)
class AttitudeSeries:
    """Attitude samples sorted by stamp, duplicates removed."""

    stamp_ns: IntArray
    roll: FloatArray
    pitch: FloatArray
    heading: FloatArray
    source_topic: str
    duplicates_dropped: int = 0
    out_of_order: int = 0

    def __len__(self) -> int:
        return int(self.stamp_ns.size)


@dataclass(frozen=True)
class FixSeries:
    """GPS fixes sorted by stamp (sensor_msgs/NavSatFix)."""

    stamp_ns: IntArray
    latitude: FloatArray  # deg
    longitude: FloatArray  # deg
    altitude: FloatArray  # m, ellipsoidal (NavSatFix convention)
    covariance: FloatArray  # (n, 9) m^2, ENU
    status: NDArray[np.int8]

    def __len__(self) -> int:
        return int(self.stamp_ns.size)


@dataclass(frozen=True)
class BagData:
    """What the offline tools read from one bag."""

    path: Path
    theodolite: TheodoliteSeries
    attitude: AttitudeSeries
    gps1: FixSeries | None = None
    gps2: FixSeries | None = None
    topics: dict[str, tuple[str, int]] = field(default_factory=dict)


Progress = Callable[[int, int], None]


class _Counter:
    """Counts messages read across topics and reports them to a progress callback."""

    def __init__(self, total: int, progress: Progress | None) -> None:
        self.total = total
        self.done = 0
        self.progress = progress

    def each(self, reader: BagReader, topic: str) -> Iterator[Any]:
        for msg in reader.messages([topic]):
            self.done += 1
            if self.progress is not None and self.done % 20000 == 0:
                self.progress(self.done, self.total)
            yield msg.message


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _resolve(present: Iterable[str], name: str) -> str | None:
    names = set(present)
    for candidate in (name, "/" + name.lstrip("/"), name.lstrip("/")):
        if candidate in names:
            return candidate
    return None


def _sorted_attitude(
    stamps: IntArray, r: FloatArray, p: FloatArray, h: FloatArray, topic: str
) -> AttitudeSeries:
    out_of_order = int(np.count_nonzero(np.diff(stamps) < 0)) if stamps.size > 1 else 0
    order = np.argsort(stamps, kind="stable")
    stamps, r, p, h = stamps[order], r[order], p[order], h[order]
    keep = np.ones(stamps.size, dtype=bool)
    keep[1:] = np.diff(stamps) != 0
    return AttitudeSeries(
        stamps[keep],
        r[keep],
        p[keep],
        h[keep],
        topic,
        duplicates_dropped=int(np.count_nonzero(~keep)),
        out_of_order=out_of_order,
    )


def _read_theodolite(
    reader: BagReader, topic: str, counter: _Counter | None = None
) -> TheodoliteSeries:
    msgs = list((counter or _Counter(0, None)).each(reader, topic))
    return TheodoliteSeries(
        stamp_ns=np.fromiter((_stamp_ns(m.header) for m in msgs), np.int64, len(msgs)),
        target_id=np.array([m.target_id for m in msgs], dtype=np.str_),
        azimuth=np.fromiter((m.azimuth for m in msgs), np.float64, len(msgs)),
        elevation=np.fromiter((m.elevation for m in msgs), np.float64, len(msgs)),
        frame_id=np.array([m.header.frame_id for m in msgs], dtype=np.str_),
    )


def _read_attitude(
    reader: BagReader, topic: str, counter: _Counter | None = None
) -> AttitudeSeries:
    msgs = list((counter or _Counter(0, None)).each(reader, topic))
    n = len(msgs)
    return _sorted_attitude(
        np.fromiter((_stamp_ns(m.header) for m in msgs), np.int64, n),
        np.fromiter((m.roll for m in msgs), np.float64, n),
        np.fromiter((m.pitch for m in msgs), np.float64, n),
        np.fromiter((m.heading for m in msgs), np.float64, n),
        topic,
    )


def _read_imu(reader: BagReader, topic: str, counter: _Counter | None = None) -> AttitudeSeries:
    msgs = list((counter or _Counter(0, None)).each(reader, topic))
    n = len(msgs)
    q = np.empty((n, 4))
    for i, m in enumerate(msgs):
        o = m.orientation
        q[i] = (o.x, o.y, o.z, o.w)
    try:
        att = quaternion_to_attitude(q)
    except InputError as err:
        msg = f"{topic}: orientation is not a usable REP-103 quaternion: {err}"
        raise BagError(msg) from err
    stamps = np.fromiter((_stamp_ns(m.header) for m in msgs), np.int64, n)
    return _sorted_attitude(stamps, att.roll, att.pitch, att.heading, topic)


def read_fixes(reader: BagReader, topic: str, counter: _Counter | None = None) -> FixSeries:
    """The NavSatFix messages of one topic, sorted by stamp."""
    msgs = list((counter or _Counter(0, None)).each(reader, topic))
    n = len(msgs)
    stamps = np.fromiter((_stamp_ns(m.header) for m in msgs), np.int64, n)
    order = np.argsort(stamps, kind="stable")
    cov = np.array([m.position_covariance for m in msgs], dtype=np.float64).reshape(n, 9)
    return FixSeries(
        stamp_ns=stamps[order],
        latitude=np.fromiter((m.latitude for m in msgs), np.float64, n)[order],
        longitude=np.fromiter((m.longitude for m in msgs), np.float64, n)[order],
        altitude=np.fromiter((m.altitude for m in msgs), np.float64, n)[order],
        covariance=cov[order],
        status=np.fromiter((m.status.status for m in msgs), np.int8, n)[order],
    )


def read_attitude(
    reader: BagReader, names: TopicNames | None = None, counter: _Counter | None = None
) -> AttitudeSeries:
    """Attitude from the ShipAttitude topic, or else from the Imu topic (REP-103)."""
    names = names or TopicNames()
    present = reader.topics()
    att = _resolve(present, names.attitude)
    if att is not None:
        return _read_attitude(reader, att, counter)
    imu = _resolve(present, names.imu)
    if imu is not None:
        return _read_imu(reader, imu, counter)
    msg = (
        f"bag {reader.path} lacks topic(s) {names.attitude} (or {names.imu}); it has: "
        f"{', '.join(sorted(present)) or 'none'}"
    )
    raise BagError(msg)


def read_bag_data(
    path: Path | str,
    topics: TopicNames | None = None,
    *,
    need_gps: bool = False,
    read_gps: bool = True,
    progress: Progress | None = None,
) -> BagData:
    """Read the theodolite, attitude (or Imu) and GPS topics of a bag.

    Args:
        path: The bag (directory, or its .mcap/.db3 file).
        topics: Topic names (CONTRACT defaults).
        need_gps: Refuse a bag with neither GPS topic.
        read_gps: Read the GPS topics (compensation does not need them).
        progress: Called as ``progress(messages_read, total)``.

    Raises:
        BagError: The bag is unreadable, or lacks a needed topic (named, with
            the topics it does have).
    """
    names = topics or TopicNames()
    with BagReader(path) as reader:
        present = reader.topics()
        theo = _resolve(present, names.theodolite)
        att = _resolve(present, names.attitude)
        imu = _resolve(present, names.imu)
        gps = [_resolve(present, names.gps1), _resolve(present, names.gps2)]
        missing = []
        if theo is None:
            missing.append(names.theodolite)
        if att is None and imu is None:
            missing.append(f"{names.attitude} (or {names.imu})")
        if need_gps and gps[0] is None and gps[1] is None:
            missing.append(f"{names.gps1} or {names.gps2}")
        if missing:
            msg = (
                f"bag {Path(path)} lacks topic(s) {', '.join(missing)}; it has: "
                f"{', '.join(sorted(present)) or 'none'}"
            )
            raise BagError(msg)
        assert theo is not None
        if not read_gps:
            gps = [None, None]
        wanted = [theo, att if att is not None else imu, *gps]
        counter = _Counter(sum(present[t][1] for t in wanted if t is not None), progress)
        attitude = read_attitude(reader, names, counter)
        data = BagData(
            path=Path(path),
            theodolite=_read_theodolite(reader, theo, counter),
            attitude=attitude,
            gps1=read_fixes(reader, gps[0], counter) if gps[0] else None,
            gps2=read_fixes(reader, gps[1], counter) if gps[1] else None,
            topics=present,
        )
        if progress is not None:
            progress(counter.total, counter.total)
        return data
