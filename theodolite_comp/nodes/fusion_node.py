"""Fusion node: attitude (ShipAttitude or REP-103 Imu) + two GPS antennas → ShipState.

Publishes ``ship_state`` (theodolite_comp_msgs/ShipState) once per attitude
message: the measured attitude, station T from both antennas through their
lever arms (:class:`theodolite_comp.procedure.station_filter.StationFilter`), the
antennas' disagreement and how many are in use. GPS fixes are fused with the
attitude interpolated to each fix's own stamp; a fix newer than the latest
attitude waits for it. Attitude stale → an invalid state is published each
``attitude_timeout`` so that nobody uses an old attitude unknowingly.

``attitude`` and ``gpsN/fix`` are taken serialized and ``ship_state`` published
serialized (:mod:`theodolite_comp.nodes.serialized_state`): rclpy's conversion of
each message to and from a Python object cost more than the fusion.
"""

from __future__ import annotations

import functools
import math
import sys
from collections import Counter
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import Imu, NavSatFix, NavSatStatus

from theodolite_comp.nodes.qos import ATTITUDE_DEPTH, GPS_DEPTH, output_qos, sensor_qos
from theodolite_comp.nodes.ros_support import (
    ERROR,
    OK,
    WARN,
    Diagnostics,
    NodeParameters,
    ParameterSpec,
    RateMeter,
    batch_subscription,
    changes_settings,
    debug,
    import_in_background,
    input_values,
    node_specs,
    node_usage,
    run_node,
    shared_settings,
    stamp_seconds,
    take_waiting,
)
from theodolite_comp.nodes.serialized_state import (
    AttitudeSample,
    FixSample,
    attitude_sample,
    attitude_samples,
    fix_samples,
    prepare_codecs,
    ship_state_records,
)
from theodolite_comp.procedure import sample_validation as sample_rule
from theodolite_comp.procedure.series import orientation_angles
from theodolite_comp.procedure.station_fusion import GpsFix, StationFusion

if TYPE_CHECKING:
    from theodolite_comp.procedure.station_filter import StationFilter
from theodolite_comp_msgs.msg import ShipAttitude, ShipState

NODE_NAME = "fusion_node"

#: The station filter imports filterpy, and with it scipy: 0.6 s of start-up. It is
#: imported in the background while the node sets up, before it subscribes; the filter
#: is made at the first fix.
STATION_FILTER_MODULE = "theodolite_comp.procedure.station_filter"

SPECS: tuple[ParameterSpec, ...] = node_specs(NODE_NAME)


class FusionNode(Node):
    """Attitude + GPS 1/2 → fused ShipState (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.params = NodeParameters(self, SPECS, on_change=self._parameters_changed)
        self.settings = shared_settings(self.params)
        self._filter: StationFilter | None = None
        self._filter_module = import_in_background(STATION_FILTER_MODULE)
        self._fusion = StationFusion()
        self._meters = {"attitude": RateMeter(), "gps1": RateMeter(), "gps2": RateMeter()}
        self._counts = {
            "invalid_attitude": 0,
            "out_of_order_attitude": 0,
            "fix_no_attitude": 0,
            "fix_rejected": 0,
        }
        self._excluded = Counter[str]()
        self._published = Counter[str]()
        self._last_state_valid = False
        self._last_message = "waiting for attitude"
        self._last_disagreement = math.nan
        self._pub = self.create_publisher(ShipState, "ship_state", output_qos(ATTITUDE_DEPTH))
        self._outbox: list[dict[str, Any]] = []  # the states of the batch being taken
        self._att_sub: Any = None
        # Inputs only once it is imported (an import beside the stream holds the GIL in turns
        # with the callbacks: on a busy machine for seconds).
        # The codecs read the message definitions (rosbags' typestore: 0.1 s) before the
        # inputs come, as the filter's import; not in the first callback.
        prepare_codecs()
        self._filter_module.result()
        self._subscribe_attitude()
        # Each GPS callback takes its whole backlog too: a fix left waiting behind the attitude
        # batches is a fix the station track lacks.
        self._fix_subs = [
            batch_subscription(
                self,
                NavSatFix,
                f"gps{antenna}/fix",
                functools.partial(self._on_fixes, antenna),
                sensor_qos(GPS_DEPTH),
                raw=True,
            )
            for antenna in (1, 2)
        ]
        self._stale_reported_at = -math.inf
        self._watchdog = self.create_timer(self.params["attitude_timeout"], self._check_stale)
        self._diagnostics = Diagnostics(self, self._diagnostic_report)
        self.get_logger().info("ready")

    # --- configuration ----------------------------------------------------
    def _make_filter(self) -> None:
        """A new filter for new settings (made at the next fix; the old one's track is gone)."""
        self._filter = None

    def _station_filter(self) -> StationFilter | None:
        """The filter of T, made on first use; None without usable settings."""
        if self._filter is None and self.settings is not None:
            module = self._filter_module.result()  # imported by now, or shortly
            self._filter = module.StationFilter(
                self.settings.lever_arm_gps1,
                self.settings.lever_arm_gps2,
                acceleration_sigma=self.params["acceleration_sigma"],
                default_fix_sigma=self.params["default_fix_sigma"],
                antenna_timeout=self.params["gps_timeout"],
            )
        return self._filter

    def _subscribe_attitude(self) -> None:
        if self._att_sub is not None:
            self.destroy_subscription(self._att_sub)
        if self.params["attitude_source"] == "imu":
            self._att_sub = self.create_subscription(
                Imu, "imu", self._on_imu, sensor_qos(ATTITUDE_DEPTH)
            )
            self._att_batch: Callable[[list[Any]], None] = self._on_imus
        else:
            self._att_batch = self._on_attitudes
            self._att_sub = batch_subscription(
                self,
                ShipAttitude,
                "attitude",
                self._on_attitudes,
                sensor_qos(ATTITUDE_DEPTH),
                raw=True,
            )

    def _parameters_changed(self, names: list[str]) -> None:
        if "attitude_source" in names:
            self._subscribe_attitude()
        if changes_settings(names) or any(
            n in names for n in ("acceleration_sigma", "default_fix_sigma", "gps_timeout")
        ):
            self.settings = shared_settings(self.params)
            self._make_filter()
        if "attitude_timeout" in names:
            self._watchdog.cancel()
            self._watchdog = self.create_timer(self.params["attitude_timeout"], self._check_stale)

    # --- inputs -----------------------------------------------------------
    def _on_imu(self, msg: Imu) -> None:
        self._take_imu(msg)
        self._send()

    def _take_imu(self, msg: Imu) -> None:
        o = msg.orientation
        angles, fault = orientation_angles(o.x, o.y, o.z, o.w)
        if fault:
            self._counts["invalid_attitude"] += 1
            self._excluded[f"imu: {fault}"] += 1
            stamp = msg.header.stamp
            self._publish_invalid(
                (stamp.sec, stamp.nanosec),
                f"imu orientation unusable: {fault}",
                (stamp.sec, stamp.nanosec, msg.header.frame_id, math.nan, math.nan, math.nan),
            )
            return
        self._meters["attitude"].took(self._now(), 1)
        self._take_attitude(attitude_sample(msg.header, angles))

    def _on_imus(self, batch: list[Imu]) -> None:
        for msg in batch:
            self._take_imu(msg)
        self._send()

    def _on_attitudes(self, batch: list[bytes]) -> None:
        """A batch of serialized ShipAttitude: one ship_state each."""
        self._meters["attitude"].took(self._now(), len(batch))
        for sample in attitude_samples(batch):
            self._take_attitude(sample)
        self._send()
        debug(self, lambda: f"attitude: {len(batch)} sample(s) taken, ship_state published")

    def _on_attitude(self, msg: ShipAttitude) -> None:
        """One attitude message as an rclpy object (the Imu input's, converted)."""
        self._meters["attitude"].took(self._now(), 1)
        self._take_attitude(attitude_sample(msg.header, (msg.roll, msg.pitch, msg.heading)))
        self._send()

    def _take_attitude(self, sample: AttitudeSample) -> None:
        sec, nanosec, _, roll, pitch, heading = sample
        t = stamp_seconds(sec, nanosec)
        values = (roll, pitch, heading)
        fault = sample_rule.fault(sample_rule.ATTITUDE, values)
        if fault:
            self._counts["invalid_attitude"] += 1
            self._excluded[f"attitude: {fault}"] += 1
            self._publish_invalid(
                (sec, nanosec),
                f"attitude not usable ({fault}): roll, pitch, heading = {values}",
                (*sample[:3], math.nan, math.nan, math.nan),
            )
            return
        previous = self._fusion.latest
        if not self._fusion.add_attitude(t, values, self.params["attitude_buffer_s"]):
            self._counts["out_of_order_attitude"] += 1
            self._publish_invalid(
                (sec, nanosec),
                f"attitude stamp {t:.9f} not after the previous one ({previous:.9f})",
                sample,
            )
            return
        self._fuse_waiting()
        self._publish_state(sample, t)

    def _on_fixes(self, antenna: int, batch: list[bytes]) -> None:
        """A batch of serialized NavSatFix of antenna 1 or 2."""
        self._meters[f"gps{antenna}"].took(self._now(), len(batch))
        for fix in fix_samples(batch):
            self._take_fix(antenna, fix)
        debug(self, lambda: f"gps{antenna}: {len(batch)} fix(es) taken")

    def _take_fix(self, antenna: int, fix: FixSample) -> None:
        sec, nanosec, status, latitude, longitude, altitude, covariance, covariance_type = fix
        fault = sample_rule.fault(sample_rule.FIX, (latitude, longitude, altitude))
        if fault:
            self._excluded[f"gps{antenna}/fix: {fault}"] += 1
        if status < NavSatStatus.STATUS_FIX or fault:
            self._counts["fix_rejected"] += 1
            return
        self._fusion.waiting.append(
            GpsFix(
                antenna,
                stamp_seconds(sec, nanosec),
                latitude,
                longitude,
                altitude,
                np.array(covariance, dtype=np.float64),
                covariance_type,
            )
        )
        self._fuse_waiting()

    def _fuse_waiting(self) -> None:
        """Fuse the fixes the attitude now covers (the filter made at the first)."""
        lost = self._fusion.fuse(self._station_filter, self.params["attitude_timeout"])
        self._counts["fix_no_attitude"] += lost

    # --- outputs ----------------------------------------------------------
    def _frame(self) -> str:
        return str(self.params["station_frame_id"])

    def _state(self, stamp: tuple[int, int], attitude: AttitudeSample) -> dict[str, Any]:
        """A ShipState's values by path: its header and attitude (the rest to be added)."""
        a_sec, a_nanosec, a_frame, roll, pitch, heading = attitude
        return {
            "header.stamp.sec": stamp[0],
            "header.stamp.nanosec": stamp[1],
            "header.frame_id": self._frame(),
            "attitude.header.stamp.sec": a_sec,
            "attitude.header.stamp.nanosec": a_nanosec,
            "attitude.header.frame_id": a_frame,
            "attitude.roll": roll,
            "attitude.pitch": pitch,
            "attitude.heading": heading,
        }

    def _publish_state(self, attitude: AttitudeSample, t: float) -> None:
        state = self._state((attitude[0], attitude[1]), attitude)
        if self.settings is None:
            state.update(_invalid("no usable lever arms/targets in the parameters"))
        elif self._filter is None:
            state.update(_invalid("no GPS fix yet"))
        else:
            est = self._filter.estimate(t)
            state["latitude"] = est.latitude
            state["longitude"] = est.longitude
            state["height"] = est.height
            state["position_covariance"] = est.covariance_enu.ravel().tolist()
            state["antenna_disagreement"] = est.disagreement
            state["antennas_in_use"] = est.antennas_in_use
            state["gps1_ok"], state["gps2_ok"] = est.gps_ok
            state["valid"] = est.valid
            state["status_message"] = est.message
            self._last_disagreement = est.disagreement
        self._last_state_valid = state["valid"]
        self._last_message = state["status_message"]
        self._publish(state)

    def _publish_invalid(
        self, stamp: tuple[int, int], reason: str, attitude: AttitudeSample
    ) -> None:
        state = self._state(stamp, attitude)
        state.update(_invalid(reason))
        self._last_state_valid = False
        self._last_message = reason
        self._publish(state)

    def _publish(self, state: dict[str, Any]) -> None:
        """One ship state to publish, counted (of an attitude sample, or a stale state)."""
        stale = not state["attitude.header.stamp.sec"]
        self._published["stale" if stale else "of an attitude"] += 1
        self._outbox.append(state)

    def _send(self) -> None:
        """Publish the states of the batch taken, serialized, in order."""
        if not self._outbox:
            return
        records = ship_state_records(self._outbox)
        self._outbox.clear()
        for record in records:
            self._pub.publish(record)

    def _check_stale(self) -> None:
        age = self._meters["attitude"].age(self._now())
        if age > self.params["attitude_timeout"] and self._att_sub is not None:
            # Late is not stale: what a starved process has not run to take is taken first.
            take_waiting(self._att_sub, self._att_batch, ATTITUDE_DEPTH)
            age = self._meters["attitude"].age(self._now())
        if age > self.params["attitude_timeout"]:
            now = self.get_clock().now().to_msg()
            what = (
                "no attitude received yet" if math.isinf(age) else f"attitude stale ({age:.2f} s)"
            )
            # Stamped now, but with no attitude there is no attitude epoch: its attitude
            # carries none (zero stamp), so the attitude record's users (the compensation
            # node) tell this state from an unusable attitude sample.
            nan = math.nan
            self._publish_invalid((now.sec, now.nanosec), what, (0, 0, "", nan, nan, nan))
            self._send()

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _diagnostic_report(self) -> tuple[bytes, str, dict[str, Any]]:
        now = self._now()
        values: dict[str, Any] = input_values(self._meters, now)
        values["antenna disagreement (m)"] = self._last_disagreement
        values.update(self._counts)
        values.update({f"ship_state published {k}": v for k, v in self._published.items()})
        values.update({f"not used: {k}": v for k, v in self._excluded.items()})
        for i, problem in enumerate(self.params.problems):
            values[f"problem {i + 1}"] = problem
        if self.params.problems or self.settings is None:
            return ERROR, "; ".join(self.params.problems) or "not configured", values
        if not self._last_state_valid:
            return WARN, self._last_message, values
        return (WARN if "lost" in self._last_message else OK), self._last_message, values


def _invalid(reason: str) -> dict[str, Any]:
    """A ShipState's values beyond its header and attitude when it is not valid."""
    nan = math.nan
    return {
        "latitude": nan,
        "longitude": nan,
        "height": nan,
        "position_covariance": (nan,) * 9,
        "antenna_disagreement": nan,
        "antennas_in_use": 0,
        "gps1_ok": False,
        "gps2_ok": False,
        "valid": False,
        "status_message": reason,
    }


def main(args: Sequence[str] | None = None) -> int:
    """`ros2 run theodolite_comp fusion_node`."""
    return run_node(FusionNode, args, usage=node_usage(NODE_NAME, __doc__ or "", SPECS))


if __name__ == "__main__":
    sys.exit(main())
