"""The fusion node's messages as CDR bytes: attitude and fixes in, ShipState out.

At 200 Hz of attitude rclpy's conversion of each message to and from a Python
object (some 25 µs each way for a ShipState) cost more than the fusion. The
node takes ``attitude`` and ``gpsN/fix`` serialized and decodes each record with
:class:`~theodolite_comp.io.cdr_struct.RecordDecoder` (rclpy's deserializer
for any record it would not take as it is), and publishes ``ship_state`` as
bytes: a batch of :data:`VECTOR_STATES` states or more column-wise with numpy
(:func:`~theodolite_comp.io.cdr_encoding.encode_records`: some 150 µs of
set-up per batch, then 3 µs a state), a smaller one, the usual batch of one,
state by state with :class:`~theodolite_comp.io.cdr_struct.RecordEncoder`
(2-8 µs). Each gives rosbags' bytes, which rclpy decodes to the same values
(tested).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import NavSatFix

from theodolite_comp.io.cdr_encoding import encode_records
from theodolite_comp.io.cdr_layout import CdrLayout, cdr_layout
from theodolite_comp.io.cdr_struct import RecordDecoder, RecordEncoder, path_picker, values_of
from theodolite_comp.io.interfaces import typestore
from theodolite_comp_msgs.msg import ShipAttitude

#: From this many states on, a batch is encoded column-wise (measured break-even:
#: about 100 ShipStates; below it the per-batch set-up costs more than it saves).
VECTOR_STATES = 128

SHIP_STATE_TYPE = "theodolite_comp_msgs/msg/ShipState"
SHIP_ATTITUDE_TYPE = "theodolite_comp_msgs/msg/ShipAttitude"
NAV_SAT_FIX_TYPE = "sensor_msgs/msg/NavSatFix"

#: An attitude sample as the node passes it on: ShipAttitude's stamp (sec, nanosec),
#: frame_id, roll, pitch, heading (rad).
AttitudeSample = tuple[int, int, str, float, float, float]
ATTITUDE_PATHS = (
    "header.stamp.sec",
    "header.stamp.nanosec",
    "header.frame_id",
    "roll",
    "pitch",
    "heading",
)
#: A fix's stamp (sec, nanosec), status, latitude, longitude (deg), altitude (m), ENU
#: covariance (9 values, m²) and covariance type, as NavSatFix carries them.
FixSample = tuple[int, int, int, float, float, float, tuple[float, ...], int]
FIX_PATHS = (
    "header.stamp.sec",
    "header.stamp.nanosec",
    "status.status",
    "latitude",
    "longitude",
    "altitude",
    "position_covariance",
    "position_covariance_type",
)

#: rclpy's class of each type the node takes serialized (the decoders' fallback).
_CLASSES: dict[str, Any] = {SHIP_ATTITUDE_TYPE: ShipAttitude, NAV_SAT_FIX_TYPE: NavSatFix}


@functools.cache
def layout(msgtype: str) -> CdrLayout:
    """The CDR layout of one of the node's message types."""
    found = cdr_layout(typestore(), msgtype)
    assert found is not None, f"{msgtype} has only fixed-size fields and strings"
    return found


@functools.cache
def decoder(msgtype: str) -> RecordDecoder:
    """Records of ``attitude`` (ShipAttitude) or ``gpsN/fix`` (NavSatFix) to their values
    in the layout's order (:attr:`CdrLayout.paths`)."""
    found = layout(msgtype)
    cls = _CLASSES[msgtype]
    return RecordDecoder(found, lambda raw: values_of(found, deserialize_message(raw, cls)))


@functools.cache
def _encoder() -> RecordEncoder:
    return RecordEncoder(layout(SHIP_STATE_TYPE))


def prepare_codecs() -> None:
    """Make the node's decoders and encoder now (they read the message definitions)."""
    for msgtype, paths in ((SHIP_ATTITUDE_TYPE, ATTITUDE_PATHS), (NAV_SAT_FIX_TYPE, FIX_PATHS)):
        decoder(msgtype)
        _picker(msgtype, paths)
    _encoder()


def ship_state_records(states: Sequence[Mapping[str, Any]]) -> list[bytes]:
    """One serialized ShipState per state (its values by path), in order."""
    if len(states) < VECTOR_STATES:
        encode = _encoder().encode_mapping
        return [encode(s) for s in states]
    found = layout(SHIP_STATE_TYPE)
    columns = {p: [s[p] for s in states] for p in found.paths}
    return encode_records(found, {p: np.asarray(v) for p, v in columns.items()}, len(states))


@functools.cache
def _picker(msgtype: str, paths: tuple[str, ...]) -> Callable[[tuple[Any, ...]], Any]:
    """The decoded values at ``paths``, in that order (wherever the layout has them)."""
    return path_picker(layout(msgtype), paths)


def attitude_samples(records: Sequence[bytes]) -> list[AttitudeSample]:
    """Serialized ShipAttitude as attitude samples."""
    decode, pick = decoder(SHIP_ATTITUDE_TYPE).decode, _picker(SHIP_ATTITUDE_TYPE, ATTITUDE_PATHS)
    return [pick(decode(r)) for r in records]


def attitude_sample(header: Any, angles: tuple[float, float, float]) -> AttitudeSample:
    """An attitude sample of an rclpy message's header (ShipAttitude's, Imu's) and angles."""
    stamp = header.stamp
    return (stamp.sec, stamp.nanosec, header.frame_id, *angles)


def fix_samples(records: Sequence[bytes]) -> list[FixSample]:
    """Serialized NavSatFix as fix samples."""
    decode, pick = decoder(NAV_SAT_FIX_TYPE).decode, _picker(NAV_SAT_FIX_TYPE, FIX_PATHS)
    return [pick(decode(r)) for r in records]
