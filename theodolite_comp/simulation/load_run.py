"""A load run: the nodes started as their commands, fed a scenario at a ship's rates, counted.

What the pipeline test and ``bench/bench_pipeline.py`` share. :class:`LoadRun`
writes the scenario's parameter file, stores a calibration in force in a
database of the run's own, starts the nodes as the commands a ship would run
(``theodolite-comp node all``, or one ``theodolite-comp node X`` per node) in
subprocesses on this machine's isolated DDS domain (the caller has called
:func:`theodolite_comp.dds_isolation.isolate_dds`; the children inherit it), waits
until they are up and the calibration is in force, then replays the scenario in
real time (:class:`.live.ScenarioPublisher`) while a :class:`.pipeline_probe.PipelineProbe`
records every output and calls ``calibration/start`` on the way.

Every input is accounted for: :meth:`LoadRun.inputs` pairs what was published
on each topic with what each node says it took (its /diagnostics counts over
the feed), so a loss is found and located. For ``ship_state`` the count is of
the states with an attitude (one per attitude sample; the fusion node sends
them during the feed only, so no count straddles a report).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.utilities import try_shutdown

from theodolite_comp.database import RegressionDatabase
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.procedure.calibration_record import CalibrationRecord, Conditions
from theodolite_comp.simulation.bag_output import write_parameters
from theodolite_comp.simulation.busy_load import raised_priority
from theodolite_comp.simulation.live import PublishOptions, ScenarioPublisher
from theodolite_comp.simulation.pipeline_probe import (
    NODE_NAMES,
    FeedTimeline,
    PipelineProbe,
    feed_and_follow,
)
from theodolite_comp.simulation.scenario import Rates, Scenario, simulate

#: A ship's load the nodes are built for (issue 10): 200 Hz attitude, 1 kHz theodolite, 20 Hz GPS.
SHIP_RATES = Rates(attitude=200.0, gps=20.0, theodolite=1000.0)

#: The inputs of each node: (its /diagnostics count of the input, the topic; None = ship_state).
NODE_INPUTS: dict[str, tuple[tuple[str, str | None], ...]] = {
    "fusion_node": (
        ("attitude received", "attitude"),
        ("gps1 received", "gps1/fix"),
        ("gps2 received", "gps2/fix"),
    ),
    "calibration_node": (
        ("theodolite received", "theodolite/angles"),
        ("attitude received", "attitude"),
        ("gps1 received", "gps1/fix"),
        ("gps2 received", "gps2/fix"),
    ),
    "compensation_node": (
        ("theodolite received", "theodolite/angles"),
        ("ship_state attitude samples", None),
    ),
}

Commands = Callable[[list[str]], list[list[str]]]


def load_scenario(
    duration_s: float,
    *,
    rates: Rates = SHIP_RATES,
    dwell_s: float = 1.5,
    seed: int = 5,
    noise: bool = True,
) -> Scenario:
    """A pre-mission scenario in sea state 3 measuring all the time (no slews: a steady rate).

    Every target is observed within ``6 · dwell_s`` (six planned targets), so that a
    calibration window of that length can estimate every parameter. ``noise=False``
    turns the sensors' noise off (the attitude system's errors stay).
    """
    return simulate(
        kind="pre_mission",
        sea_state=3,
        duration_s=duration_s,
        rates=rates,
        dwell_s=dwell_s,
        slew_s=0.0,
        seed=seed,
        noise=noise,
    )


def node_commands(deployment: str) -> Commands:
    """The commands of a deployment: ``"node-all"`` or ``"separate"`` (one per node)."""
    exe = str(Path(sys.executable).with_name("theodolite-comp"))
    if deployment == "node-all":
        return lambda ros_args: [[exe, "node", "all", *ros_args]]
    if deployment == "separate":
        nodes = ("fusion", "calibration", "compensation")
        return lambda ros_args: [[exe, "node", n, *ros_args] for n in nodes]
    raise ValueError(f"deployment: expected 'node-all' or 'separate', got {deployment!r}")


def calibration_in_force(calibration_id: str) -> CalibrationRecord:
    """An accepted calibration (ErrR 10″, ErrP -6″, ErrH 30″): one in force from the start."""
    return CalibrationRecord(
        calibration_id=calibration_id,
        decision="accepted",
        err_roll=10 * ARCSEC,
        err_pitch=-6 * ARCSEC,
        err_heading=30 * ARCSEC,
        fusion_roll=0.5,
        fusion_pitch=0.5,
        sea_state_ks=0.8,
        rms_azimuth_before=30 * ARCSEC,
        rms_elevation_before=20 * ARCSEC,
        rms_azimuth_after=5 * ARCSEC,
        rms_elevation_after=3 * ARCSEC,
        samples=500,
        message="stored by a load run",
        stamp_ns=time.time_ns(),
        conditions=Conditions(ks=0.8),
    )


@dataclass(frozen=True)
class InputCount:
    """One input of one node over the feed: what was published, what the node took."""

    node: str
    input: str
    published: int
    received: int

    @property
    def dropped(self) -> int:
        return self.published - self.received


class LoadRun:
    """See the module docstring. Use as a context manager; :meth:`feed` once.

    Args:
        scenario: What to replay.
        workdir: For the parameter file, the database and the nodes' logs.
        commands: The node processes' command lines, from the ROS arguments.
        parameters: Further ``-p name:=value`` arguments (e.g. ``compensation_node:...``).
        extra_commands: Further processes of the run (e.g. a reference echo node).
        compensated_topics: CompensatedAngles topics the probe logs.
        in_force_id: Id of the calibration stored in force before the start.
        ready_timeout_s: How long the nodes may take to come up.
        harness_priority: Nice levels the feeder and probe (this process) rise above the
            nodes once they are started (:func:`.busy_load.raised_priority`; 0: none), so
            that on a busy machine what is measured is the nodes' shortfall.
    """

    def __init__(
        self,
        scenario: Scenario,
        workdir: Path,
        commands: Commands,
        *,
        parameters: Sequence[str] = (),
        extra_commands: Sequence[list[str]] = (),
        compensated_topics: tuple[str, ...] = ("theodolite/compensated",),
        in_force_id: str = "load-run-in-force",
        ready_timeout_s: float = 60.0,
        harness_priority: int = 5,
    ) -> None:
        self.scenario = scenario
        self.workdir = workdir
        self.in_force_id = in_force_id
        self.ready_timeout_s = ready_timeout_s
        params = workdir / "load_run.yaml"
        write_parameters(scenario, params)
        database = workdir / "load_run.db"
        database.unlink(missing_ok=True)
        url = f"sqlite:///{database}"
        with RegressionDatabase(url) as db:
            db.store(calibration_in_force(in_force_id))
        ros_args = ["--ros-args", "--params-file", str(params), "-p", f"database_url:={url}"]
        for p in parameters:
            ros_args += ["-p", p]
        self._command_lines = [*commands(ros_args), *extra_commands]
        self._compensated_topics = compensated_topics
        self.processes: list[subprocess.Popen[bytes]] = []
        self._logs: list[IO[bytes]] = []
        self.timeline = FeedTimeline()
        self.ready_s = float("nan")
        self._harness_priority = harness_priority
        self._priority = ExitStack()
        self.harness_raised = False

    # --- set-up and tear-down ------------------------------------------------------------
    def __enter__(self) -> LoadRun:
        self.context = Context()
        rclpy.init(context=self.context)
        self.probe = PipelineProbe(self.context, compensated_topics=self._compensated_topics)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.probe.node)
        self.publisher = ScenarioPublisher(
            self.scenario,
            PublishOptions(restamp=True, depth=1000, record_publication=True),
            context=self.context,
        )
        launched = time.monotonic()
        for k, cmd in enumerate(self._command_lines):
            log = (self.workdir / f"process-{k}.log").open("wb")
            self._logs.append(log)
            self.processes.append(
                subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=self.workdir)
            )
        # The nodes keep the priority they were started with; the harness rises above it.
        self.harness_raised = self._priority.enter_context(raised_priority(self._harness_priority))
        self._wait_ready()
        self.ready_s = time.monotonic() - launched
        return self

    def _wait_ready(self) -> None:
        probe = self.probe

        def up() -> bool:
            comp = probe.nodes.get("compensation_node")
            # The nodes found each other too: the compensation node takes the fusion
            # node's ship_state (sent every 0.5 s while there is no attitude).
            return (
                set(NODE_NAMES) <= set(probe.nodes)
                and comp is not None
                and comp.values.get("calibration in force") == self.in_force_id
                and comp.count("ship_state received") > 0
                and probe.outputs_matched()
                and probe.service_ready()
            )

        if not self.spin_until(up, self.ready_timeout_s):
            raise RuntimeError(
                f"the nodes did not come up in {self.ready_timeout_s:g} s "
                f"(seen: {sorted(probe.nodes)}; logs in {self.workdir})"
            )
        if not self.publisher.wait_for_subscribers(2, 20.0):
            raise RuntimeError("the nodes' subscriptions were not matched in 20 s")

    def __exit__(self, *exc: object) -> None:
        self.publisher.close()
        self.stop()
        self.executor.shutdown()
        self.probe.close()
        try_shutdown(context=self.context)
        for log in self._logs:
            log.close()
        self._priority.close()

    def stop(self, timeout_s: float = 30.0) -> list[int]:
        """SIGINT to every process (once), then their exit statuses (killed after the timeout)."""
        for proc in self.processes:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        codes = []
        for proc in self.processes:
            try:
                codes.append(proc.wait(timeout_s))
            except subprocess.TimeoutExpired:
                proc.kill()
                codes.append(proc.wait())
        return codes

    # --- the run -------------------------------------------------------------------------------
    def spin_until(self, done: Callable[[], bool], timeout_s: float) -> bool:
        """Spin the probe until ``done()`` or the timeout; returns ``done()``."""
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return bool(done())

    def feed(
        self,
        *,
        calibrate_at_s: float | None = None,
        calibration: tuple[float, float, int] = (0.0, 10.0, 1),
        on_start: Callable[[], None] | None = None,
    ) -> FeedTimeline:
        """Replay the scenario in real time (see :func:`.pipeline_probe.feed_and_follow`).

        Args:
            calibrate_at_s: When to call calibration/start, s into the feed (None: never).
            calibration: Its (warm_up_s, observation_s, max_attempts).
            on_start: Called just before the first message (e.g. to sample CPU times).
        """
        if on_start is not None:
            on_start()
        self.timeline = feed_and_follow(
            self.probe,
            self.publisher,
            self.executor,
            calibrate_at_s=calibrate_at_s,
            calibration=calibration,
        )
        return self.timeline

    def calibration_result(self, timeout_s: float = 60.0) -> Any:
        """The outcome of the calibration started during the feed (None if none came)."""
        session = getattr(self.timeline.calibration_response, "calibration_id", "")
        if not session:
            return None

        def outcome() -> Any:
            return next(
                (r for r in self.probe.results if r.calibration_id.startswith(session + "-")),
                None,
            )

        self.spin_until(lambda: outcome() is not None, timeout_s)
        return outcome()

    def inputs(self) -> list[InputCount]:
        """Each node's inputs over the feed: published and taken (see the module docstring)."""
        counts = []
        for node, inputs in NODE_INPUTS.items():
            for key, topic in inputs:
                if topic is None:
                    # ship_state: one per attitude sample sent (the fusion node's own count of
                    # those it took is its "attitude received") against those the node
                    # buffered; a probe in this busy process would miss some.
                    published = self.publisher.counts["attitude"]
                else:
                    published = self.publisher.counts[topic]
                received = self.timeline.received(self.probe, node, key)
                counts.append(InputCount(node, key.split(" ")[0], published, received))
        return counts
