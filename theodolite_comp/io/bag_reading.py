"""The CONTRACT topics of a rosbag2 as arrays, for the offline tools.

Stamps are the messages' header stamps (the measurement epochs), not the bag's
receive times. The arrays become :mod:`theodolite_comp.procedure.series`, which
sort and check them (one rule of usable samples, the same as the nodes'):
attitude is sorted by stamp and de-duplicated, so it can be interpolated to
each theodolite epoch; theodolite measurements keep their order, since each
one must lead to one output.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.errors import BagError
from theodolite_comp.io.bag_files import READ_ERRORS, BagReader
from theodolite_comp.procedure.series import (
    AttitudeSeries,
    FixSeries,
    FloatArray,
    IntArray,
    TheodoliteSeries,
    attitude_series_from_quaternions,
    sorted_attitude_series,
    sorted_fix_series,
)


@dataclass(frozen=True)
class TopicNames:
    """Topic names to read (CONTRACT defaults; a leading '/' in the bag is accepted)."""

    theodolite: str = "theodolite/angles"
    attitude: str = "attitude"
    imu: str = "imu"
    gps1: str = "gps1/fix"
    gps2: str = "gps2/fix"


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

#: How often (messages) the progress callback is called while reading.
_PROGRESS_EVERY = 20000


class _Counter:
    """Counts messages read across topics and reports them to a progress callback."""

    def __init__(self, total: int, progress: Progress | None) -> None:
        self.total = total
        self.done = 0
        self.progress = progress

    def feed(self, reader: BagReader, adders: dict[str, Callable[[Any], None]]) -> None:
        """Deserialize every message of the adders' topics, in one pass, into its adder.

        Raises:
            BagError: The bag is damaged, including when it yields fewer
                messages of a topic than its index declares (damage that the
                storage did not flag).
        """
        deserialize = reader.deserializer()
        progress, every = self.progress, _PROGRESS_EVERY
        read = dict.fromkeys(adders, 0)
        done = self.done
        try:
            for conn, _, raw in reader.connection_messages(list(adders)):
                adders[conn.topic](deserialize(raw, conn.msgtype))
                read[conn.topic] += 1
                done += 1
                if progress is not None and done % every == 0:
                    progress(done, self.total)
        except READ_ERRORS as err:
            msg = f"bag {reader.path} is corrupt or truncated: {err}"
            raise BagError(msg) from err
        finally:
            self.done = done
        declared = reader.topics()
        short = [
            f"{t} ({n} of {declared[t][1]} messages)"
            for t, n in read.items()
            if t in declared and n < declared[t][1]
        ]
        if short:
            msg = f"bag {reader.path} is corrupt or truncated: read only {', '.join(short)}"
            raise BagError(msg)


def _resolve(present: Iterable[str], name: str) -> str | None:
    names = set(present)
    for candidate in (name, "/" + name.lstrip("/"), name.lstrip("/")):
        if candidate in names:
            return candidate
    return None


class _Columns:
    """Per-topic field columns, fed one deserialized message at a time (one bag pass).

    One plain list per field: appending floats, ints and strings allocates no
    object the garbage collector tracks, whatever the bag's length.
    """

    def __init__(self, width: int) -> None:
        self.fields: list[list[Any]] = [[] for _ in range(width)]

    def __len__(self) -> int:
        return len(self.fields[0])


def _collect_theodolite(cols: _Columns) -> Callable[[Any], None]:
    stamp, az, el, target, frame = (f.append for f in cols.fields)

    def add(m: Any) -> None:
        h = m.header
        t = h.stamp
        stamp(t.sec * 1_000_000_000 + t.nanosec)
        az(m.azimuth)
        el(m.elevation)
        target(m.target_id)
        frame(h.frame_id)

    return add


def _collect_attitude(cols: _Columns) -> Callable[[Any], None]:
    stamp, roll, pitch, heading = (f.append for f in cols.fields)

    def add(m: Any) -> None:
        t = m.header.stamp
        stamp(t.sec * 1_000_000_000 + t.nanosec)
        roll(m.roll)
        pitch(m.pitch)
        heading(m.heading)

    return add


def _collect_imu(cols: _Columns) -> Callable[[Any], None]:
    stamp, x, y, z, w = (f.append for f in cols.fields)

    def add(m: Any) -> None:
        t = m.header.stamp
        o = m.orientation
        stamp(t.sec * 1_000_000_000 + t.nanosec)
        x(o.x)
        y(o.y)
        z(o.z)
        w(o.w)

    return add


def _collect_fix(cols: _Columns) -> Callable[[Any], None]:
    stamp, lat, lon, alt, status, cov = (f.append for f in cols.fields)

    def add(m: Any) -> None:
        t = m.header.stamp
        stamp(t.sec * 1_000_000_000 + t.nanosec)
        lat(m.latitude)
        lon(m.longitude)
        alt(m.altitude)
        status(m.status.status)
        cov(m.position_covariance)

    return add


#: Fields each collector fills.
_WIDTH: dict[Callable[[_Columns], Callable[[Any], None]], int] = {
    _collect_theodolite: 5,
    _collect_attitude: 4,
    _collect_imu: 5,
    _collect_fix: 6,
}


def _new_columns(collect: Callable[[_Columns], Callable[[Any], None]]) -> _Columns:
    return _Columns(_WIDTH[collect])


def _ints(values: list[Any]) -> IntArray:
    return np.array(values, dtype=np.int64).reshape(len(values))


def _floats(values: list[Any]) -> FloatArray:
    return np.array(values, dtype=np.float64).reshape(len(values))


def _texts(values: list[Any]) -> NDArray[np.str_]:
    return np.array(values, dtype=np.str_).reshape(len(values))


def _theodolite_series(cols: _Columns, topic: str) -> TheodoliteSeries:
    stamp, az, el, target, frame = cols.fields
    return TheodoliteSeries(
        stamp_ns=_ints(stamp),
        target_id=_texts(target),
        azimuth=_floats(az),
        elevation=_floats(el),
        frame_id=_texts(frame),
        source_topic=topic,
    )


def _attitude_series(cols: _Columns, topic: str) -> AttitudeSeries:
    stamp, roll, pitch, heading = cols.fields
    return sorted_attitude_series(
        _ints(stamp), _floats(roll), _floats(pitch), _floats(heading), topic
    )


def _imu_series(cols: _Columns, topic: str) -> AttitudeSeries:
    stamp, *xyzw = cols.fields
    q = np.column_stack([_floats(c) for c in xyzw]) if len(cols) else np.empty((0, 4))
    return attitude_series_from_quaternions(_ints(stamp), q, topic)


def _fix_series(cols: _Columns, topic: str) -> FixSeries:
    stamp, lat, lon, alt, status, cov = cols.fields
    return sorted_fix_series(
        _ints(stamp),
        _floats(lat),
        _floats(lon),
        _floats(alt),
        np.array(cov, dtype=np.float64).reshape(len(cov), 9),
        np.array(status, dtype=np.int8).reshape(len(status)),
        topic,
    )


def _read_topic(
    reader: BagReader,
    topic: str,
    collect: Callable[[_Columns], Callable[[Any], None]],
    counter: _Counter | None,
) -> _Columns:
    cols = _new_columns(collect)
    (counter or _Counter(0, None)).feed(reader, {topic: collect(cols)})
    return cols


def _read_attitude(
    reader: BagReader, topic: str, counter: _Counter | None = None
) -> AttitudeSeries:
    return _attitude_series(_read_topic(reader, topic, _collect_attitude, counter), topic)


def _read_imu(reader: BagReader, topic: str, counter: _Counter | None = None) -> AttitudeSeries:
    return _imu_series(_read_topic(reader, topic, _collect_imu, counter), topic)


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
            the topics it does have); a topic declared without any message
            counts as missing (said so).
    """
    names = topics or TopicNames()
    with BagReader(path) as reader:
        present = reader.topics()
        # Only topics with messages count: an empty one is missing for the tools.
        usable = {t: v for t, v in present.items() if v[1] > 0}
        theo = _resolve(usable, names.theodolite)
        att = _resolve(usable, names.attitude)
        imu = _resolve(usable, names.imu)
        gps = [_resolve(usable, names.gps1), _resolve(usable, names.gps2)]
        missing = []
        if theo is None:
            missing.append(names.theodolite)
        if att is None and imu is None:
            missing.append(f"{names.attitude} (or {names.imu})")
        if need_gps and gps[0] is None and gps[1] is None:
            missing.append(f"{names.gps1} or {names.gps2}")
        if missing:
            empty = sorted(set(present) - set(usable))
            msg = (
                f"bag {Path(path)} lacks topic(s) {', '.join(missing)}; it has: "
                f"{', '.join(sorted(usable)) or 'none'}"
                + (f" (and, without messages: {', '.join(empty)})" if empty else "")
            )
            raise BagError(msg)
        assert theo is not None
        if not read_gps:
            gps = [None, None]
        att_topic = att if att is not None else imu
        assert att_topic is not None
        wanted = [theo, att_topic, *(g for g in gps if g is not None)]
        counter = _Counter(sum(present[t][1] for t in wanted), progress)
        # One pass over the bag for every topic (the storage decodes each chunk once).
        collect_att = _collect_attitude if att is not None else _collect_imu
        collectors = {theo: _collect_theodolite, att_topic: collect_att}
        collectors.update({g: _collect_fix for g in gps if g is not None})
        columns = {t: _new_columns(c) for t, c in collectors.items()}
        adders = {t: c(columns[t]) for t, c in collectors.items()}
        counter.feed(reader, adders)
        attitude = (
            _attitude_series(columns[att_topic], att_topic)
            if att is not None
            else _imu_series(columns[att_topic], att_topic)
        )
        data = BagData(
            path=Path(path),
            theodolite=_theodolite_series(columns[theo], theo),
            attitude=attitude,
            gps1=_fix_series(columns[gps[0]], gps[0]) if gps[0] else None,
            gps2=_fix_series(columns[gps[1]], gps[1]) if gps[1] else None,
            topics=present,
        )
        if progress is not None:
            progress(counter.total, counter.total)
        return data
