"""What every node shares: main(), validated parameters, /diagnostics, stamps.

Nothing here computes the method; it moves values between ROS and the plain
modules. Parameters are declared with descriptors (description, range) and
checked on set: a refused value keeps the old one and says why. A parameter
file with a value of the wrong type (``50`` for a double) does not stop the
node: the default stays in force, and the log and /diagnostics say so.
"""

from __future__ import annotations

import array
import importlib
import math
import os
import re
import signal
import sys
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.impl.logging_severity import LoggingSeverity
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.utilities import try_shutdown

from theodolite_comp.bounded_yaml import load_bounded_yaml
from theodolite_comp.config import Settings, settings_from_parameters
from theodolite_comp.credentials import mask_credentials
from theodolite_comp.errors import ConfigError
from theodolite_comp.nodes.node_arguments import params_files, wants_help
from theodolite_comp.parameters import NODES, SHARED, ParameterEntry

# Diagnostic levels (bytes in rclpy's DiagnosticStatus).
OK: bytes = DiagnosticStatus.OK
WARN: bytes = DiagnosticStatus.WARN
ERROR: bytes = DiagnosticStatus.ERROR


def node_usage(node_name: str, about: str, specs: Sequence[ParameterSpec]) -> str:
    """What ``<node> --help`` prints: what the node does, how to start it, its parameters."""
    lines = [
        f"usage: ros2 run theodolite_comp {node_name} [--ros-args --params-file FILE "
        "[-p NAME:=VALUE ...] [-r __ns:=/NAMESPACE]]",
        "",
        about.strip(),
        "",
        "parameters (config/theodolite_comp.yaml documents each; `ros2 param describe` "
        "gives the range):",
    ]
    for spec in specs:
        default = "required" if spec.entry.required else f"default {spec.default!r}"
        lines.append(f"  {spec.name} ({spec.entry.kind}, {default}): {spec.entry.description}")
    return "\n".join(lines) + "\n"


#: The environment variable that picks a node's executor, and its values.
EXECUTOR_VARIABLE = "THEODOLITE_COMP_EXECUTOR"
EXECUTORS = ("events", "single_threaded")


def node_executor() -> Callable[[], Executor]:
    """The executor a node process spins (``THEODOLITE_COMP_EXECUTOR``, default ``events``).

    rclpy's EventsExecutor (rclpy.experimental, C++) costs about 80 µs of CPU per
    message where the SingleThreadedExecutor, which rebuilds its wait set in Python
    at every wake, costs about 250 µs (docs/nodes.md, "Executor"); the stock one stays
    selectable for an rclpy where the experimental one misbehaves.

    Raises:
        ConfigError: Another value of the variable (named, with those it takes).
    """
    choice = os.environ.get(EXECUTOR_VARIABLE, "events") or "events"
    if choice not in EXECUTORS:
        msg = f"{EXECUTOR_VARIABLE}={choice!r}: expected one of {', '.join(EXECUTORS)}"
        raise ConfigError(msg)
    return EventsExecutor if choice == "events" else SingleThreadedExecutor


class StopRequest:
    """A signal handler that only notes the signal: the spin loop ends at its next turn."""

    def __init__(self) -> None:
        self.signal = 0

    def __call__(self, signum: int, _frame: object) -> None:
        self.signal = signum


#: The exit status of a node whose ROS arguments rcl refuses (the command line's for bad usage).
EXIT_BAD_USAGE = 2


def rcl_reason(err: Exception) -> str:
    """rcl's message on one line, without the C source locations it appends (``, at x.c:7``)."""
    text = " ".join(str(err).split())
    return re.sub(r", at \S+:\d+", "", text)


def run_node(
    factory: Callable[[], Node], args: Sequence[str] | None = None, *, usage: str = ""
) -> int:
    """Init, spin one node until shutdown, clean up (the ros2/demos main pattern).

    ``--help`` (before any ``--ros-args``) prints ``usage`` and starts nothing.
    ROS arguments rcl refuses (a ``--params-file`` it cannot parse or open) are
    said in one line on stderr, and the status is 2.

    SIGINT or SIGTERM ends the spin after the callback that is running (rclpy's
    own handlers, which shut the context down at once, in the middle of a callback,
    are not installed: the callback then failed on its next publish, and the
    EventsExecutor logged that as FATAL); the node is then destroyed with its
    context still up (the compensation node stores its in-mission terms) and the
    process exits with 0. Any error while the context is still up is raised.
    """
    argv = sys.argv if args is None else args
    if usage and wants_help(argv):
        sys.stdout.write(usage)
        return 0
    program = Path(argv[0]).name if argv else "node"
    try:
        executor_class = node_executor()
        # Read first as the command line reads --config (bounded, one line for any fault):
        # rcl would log its own error line, then raise a traceback.
        for path in params_files(argv):
            load_bounded_yaml(Path(path), "parameter file")
        rclpy.init(
            args=list(args) if args is not None else None,
            signal_handler_options=SignalHandlerOptions.NO,
        )
    except ConfigError as err:
        sys.stderr.write(f"{program}: cannot start: {err}\n")
        return EXIT_BAD_USAGE
    except _rclpy.RCLError as err:  # rcl refused its arguments otherwise (a bad remap, ...)
        sys.stderr.write(f"{program}: cannot start: {rcl_reason(err)}\n")
        return EXIT_BAD_USAGE
    stop = StopRequest()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    node: Node | None = None
    try:
        # The executor before the node: a signal right after the node says
        # "ready" must not interrupt an executor half built (its __del__ then
        # prints a traceback on the way out).
        executor = executor_class()
        node = factory()
        executor.add_node(node)
        # spin_once in a loop: the EventsExecutor's spin() of rclpy 7.1 runs no timer
        # and does not return on SIGINT.
        while node.context.ok() and not stop.signal:
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if node is None or node.context.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        try_shutdown()
    return 0


def batch_subscription(
    node: Node,
    msg_type: Any,
    topic: str,
    on_batch: Callable[[list[Any]], None],
    qos: QoSProfile,
    *,
    raw: bool = False,
) -> Subscription:
    """A subscription whose callback gets every message waiting, oldest first
    (``raw``: their CDR bytes, for a batch decoded at once: :mod:`.serialized`).

    rclpy's executors take one message per subscription per wait and rebuild
    the wait set in Python each time: a node whose loop takes longer than the
    input period (1 ms at 1 kHz, 5 ms at 200 Hz; longer on a busy machine)
    falls behind, and its KEEP_LAST queue then drops the oldest messages. This
    callback takes the backlog itself (the take the executor makes, repeated
    up to the queue depth) and hands it over in one call.
    """
    subscription: Subscription | None = None

    def on_message(msg: Any) -> None:
        assert subscription is not None
        on_batch([msg, *_waiting(subscription, qos.depth)])

    subscription = node.create_subscription(msg_type, topic, on_message, qos, raw=raw)
    return subscription


def _waiting(subscription: Subscription, most: int) -> list[Any]:
    """The messages waiting in a subscription's queue, oldest first (at most ``most``)."""
    batch: list[Any] = []
    with subscription.handle:
        while len(batch) < most:
            item = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            if item is None:
                break
            batch.append(item[0])
    return batch


def take_waiting(
    subscription: Subscription, on_batch: Callable[[list[Any]], None], most: int
) -> int:
    """Hand what waits in a subscription's queue to ``on_batch`` now, outside its callback;
    the number taken. For a decision that must not be made on a backlog not yet taken
    (a starved process's queues hold what it has not run to take)."""
    batch = _waiting(subscription, most)
    if batch:
        on_batch(batch)
    return len(batch)


def debug(node: Node, text: Callable[[], str]) -> None:
    """Log ``text()`` at DEBUG; built only when DEBUG is on (``--log-level <node>:=debug``):
    the nodes call this once per batch, at kHz rates."""
    logger = node.get_logger()
    if logger.is_enabled_for(LoggingSeverity.DEBUG):
        logger.debug(text())


#: What `attitude_derivatives` imports to compute the attitude rates: the compensation
#: node (outputs' σ, terms in rates) and the calibration node (every window's regression)
#: import it in the background at start-up, not in their first batch (0.3-1 s, and
#: seconds on a busy machine: a calibration's first result came 7 s after its window),
#: and wait for it before they subscribe (beside the stream it starved the callbacks).
RATES_MODULE = "scipy.signal"


def import_in_background(module: str) -> Future[ModuleType]:
    """Import a module on a thread of its own, so that a node sets up meanwhile.

    For what a node needs only later (scipy costs 0.3-1 s to import): the node
    makes its parameters, database connection and publishers meanwhile, then
    waits for the import (``result()``) before it subscribes, so that no import
    shares the GIL with its callbacks (on a busy machine one took 14 s beside the
    stream, and the compensation node lost 2 034 measurements to its queue).
    """
    loader = ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"import-{module}")
    future = loader.submit(importlib.import_module, module)
    loader.shutdown(wait=False)
    return future


def stamp_seconds(sec: int, nanosec: int) -> float:
    """builtin_interfaces/Time's ``sec`` and ``nanosec`` as float seconds."""
    return float(sec) + 1e-9 * float(nanosec)


def stamp_ns(stamp: Any) -> int:
    """builtin_interfaces/Time as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


_TYPES: dict[str, int] = {
    "double": ParameterType.PARAMETER_DOUBLE,
    "integer": ParameterType.PARAMETER_INTEGER,
    "string": ParameterType.PARAMETER_STRING,
    "bool": ParameterType.PARAMETER_BOOL,
    "double_list": ParameterType.PARAMETER_DOUBLE_ARRAY,
    "string_list": ParameterType.PARAMETER_STRING_ARRAY,
}


@dataclass(frozen=True)
class ParameterSpec:
    """One node parameter as ROS declares it: an entry of theodolite_comp.parameters.

    A required entry (no default) is declared without a value: it must come
    from the parameter file (e.g. the lever arms).
    """

    entry: ParameterEntry

    @property
    def name(self) -> str:
        return self.entry.name

    @property
    def default(self) -> Any:
        """The default as ROS takes it (lists, not tuples); None when required."""
        default = self.entry.default
        return list(default) if isinstance(default, tuple) else default

    def parameter_type(self) -> int:
        return int(_TYPES[self.entry.kind])

    def descriptor(self) -> ParameterDescriptor:
        """Type, description and range; what a range cannot say, in additional_constraints."""
        entry, bounds = self.entry, self.entry.bounds
        d = ParameterDescriptor(
            name=entry.name,
            type=self.parameter_type(),
            description=entry.description
            + (" Read at start-up: restart the node to change it." if entry.read_only else ""),
            additional_constraints=constraints(entry),
            read_only=entry.read_only,
        )
        if bounds is not None and bounds.low is not None and bounds.high is not None:
            # ROS ranges are closed: an open end is refused by check() on set.
            if entry.kind == "integer":
                d.integer_range = [
                    IntegerRange(from_value=int(bounds.low), to_value=int(bounds.high))
                ]
            elif entry.kind == "double":
                d.floating_point_range = [
                    FloatingPointRange(from_value=float(bounds.low), to_value=float(bounds.high))
                ]
        return d

    def check(self, value: Any) -> str | None:
        """Why `value` is refused (the table's rule, beyond ROS's type/range checks), or None."""
        # rclpy gives double arrays as array.array.
        return self.entry.problem(list(value) if isinstance(value, array.array) else value)


def constraints(entry: ParameterEntry) -> str:
    """What a valid value is, in words: choices, open ends, a list's length and elements."""
    parts = []
    if entry.choices:
        parts.append(f"One of: {', '.join(entry.choices)}.")
    if entry.length is not None:
        parts.append(f"{entry.length} elements.")
    if entry.bounds is not None:
        subject = "Each element" if entry.kind == "double_list" else "Value"
        parts.append(f"{subject} {entry.bounds}.")
    if entry.non_empty:
        parts.append("Not empty.")
    return " ".join(parts)


#: The CONTRACT keys every node reads from `/**` (the parameter file's shared section).
SHARED_SPECS: tuple[ParameterSpec, ...] = tuple(ParameterSpec(e) for e in SHARED)


def node_specs(node_name: str) -> tuple[ParameterSpec, ...]:
    """What a node declares: the shared parameters, then its own (parameters.NODES)."""
    return (*SHARED_SPECS, *(ParameterSpec(e) for e in NODES[node_name]))


@dataclass
class NodeParameters:
    """Declares specs on a node, keeps their current values, refuses bad updates."""

    node: Node
    specs: Sequence[ParameterSpec]
    on_change: Callable[[list[str]], None] | None = None
    values: dict[str, Any] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._by_name = {s.name: s for s in self.specs}
        for spec in self.specs:
            self.values[spec.name] = self._declare(spec)
        self.node.add_on_set_parameters_callback(self._validate)
        self.node.add_post_set_parameters_callback(self._applied)

    def _declare(self, spec: ParameterSpec) -> Any:
        descriptor = spec.descriptor()
        value: Any = spec.default if spec.default is not None else Parameter.Type(descriptor.type)
        try:
            param = self.node.declare_parameter(spec.name, value, descriptor)
        except (InvalidParameterTypeException, InvalidParameterValueException) as err:
            problem = f"parameter {spec.name}: {err}; default {spec.default!r} kept"
            self._report(problem)
            param = self.node.declare_parameter(spec.name, value, descriptor, ignore_override=True)
        try:
            current = param.value
        except ParameterUninitializedException:
            return None
        reason = spec.check(current)
        if reason is not None:
            self._report(f"parameter {reason}; default {spec.default!r} kept")
            self.node.set_parameters([Parameter(spec.name, value=spec.default)])
            return spec.default
        return current

    def _report(self, problem: str) -> None:
        problem = mask_credentials(problem)  # a database_url's value may be quoted
        self.problems.append(problem)
        self.node.get_logger().error(problem)

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            spec = self._by_name.get(param.name)
            if spec is None:
                continue
            reason = spec.check(param.value)
            if reason is not None:
                return self._refuse(reason, param.name)
        reason = self._settings_problem(params)
        if reason is not None:
            return self._refuse(reason, params[0].name)
        return SetParametersResult(successful=True)

    def _refuse(self, reason: str, name: str) -> SetParametersResult:
        self.node.get_logger().warning(
            mask_credentials(f"refused: {reason}; keeping {self.values[name]!r}")
        )
        return SetParametersResult(successful=False, reason=reason)

    def _settings_problem(self, params: list[Parameter]) -> str | None:
        """Why the shared settings would become unusable with ``params`` (checked together:
        a set of several, as ``ros2 param load`` makes, may change the target arrays at once).

        Only usable settings are guarded: while they are not, each value is taken, so
        that they can be completed one at a time."""
        if not any(p.name in _SHARED_NAMES for p in params):
            return None
        if _settings_error(self.values) is not None:
            return None
        return _settings_error({**self.values, **{p.name: p.value for p in params}})

    def _applied(self, params: list[Parameter]) -> None:
        changed = []
        for param in params:
            if param.name in self._by_name:
                self.values[param.name] = param.value
                changed.append(param.name)
        if changed and self.on_change is not None:
            self.on_change(changed)

    def __getitem__(self, name: str) -> Any:
        return self.values[name]


_SHARED_NAMES = frozenset(e.name for e in SHARED)


def _plain(values: Mapping[str, Any]) -> dict[str, Any]:
    """Parameter values as the command line's validation takes them (lists, not arrays)."""
    return {
        k: (list(v) if isinstance(v, Sequence) and not isinstance(v, str) else v)
        for k, v in values.items()
        if v is not None
    }


def _settings_error(values: Mapping[str, Any]) -> str | None:
    try:
        settings_from_parameters(_plain(values), source="parameters")
    except ConfigError as err:
        return str(err)
    return None


def shared_settings(params: NodeParameters) -> Settings | None:
    """Validated shared settings from a node's parameters; None (and a problem) if unusable."""
    try:
        return settings_from_parameters(
            _plain(params.values), source=f"node {params.node.get_name()} parameters"
        )
    except ConfigError as err:
        params._report(
            f"{err} (start the node with --ros-args --params-file config/theodolite_comp.yaml)"
        )
        return None


def changes_settings(names: Sequence[str]) -> bool:
    """Whether a change of these parameters changes the shared settings."""
    return any(name in _SHARED_NAMES for name in names)


def status_name(fully_qualified_name: str) -> str:
    """The node as /diagnostics names it: ``fusion_node`` at the root, ``ship2/fusion_node``
    under ``/ship2`` (two ships' nodes must not share a status name)."""
    return fully_qualified_name.lstrip("/")


def namesakes(node: Node) -> int:
    """How many other nodes on the graph have this node's full name (DDS allows it)."""
    own = (node.get_name(), node.get_namespace())
    return sum(1 for name in node.get_node_names_and_namespaces() if name == own) - 1


class Diagnostics:
    """Publishes one DiagnosticStatus of this node on /diagnostics, once per period.

    It also watches the graph for another node of the same full name: two
    compensation nodes would publish ``theodolite/compensated`` twice and two
    calibration nodes serve ``calibration/start`` side by side. Such a node is
    logged as an error once and its status is an ERROR for as long as it runs.
    """

    def __init__(
        self,
        node: Node,
        report: Callable[[], tuple[bytes, str, dict[str, Any]]],
        period: float = 1.0,
    ) -> None:
        self._node = node
        self._report = report
        self._pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._timer = node.create_timer(period, self.publish)
        self._namesakes = 0

    def _check_namesakes(self) -> None:
        found = namesakes(self._node)
        if found > 0 and self._namesakes == 0:
            self._node.get_logger().error(
                f"{found} other node(s) named {self._node.get_fully_qualified_name()} are "
                "running: their outputs and services mix with this one's; stop one, or start "
                "this one under its own namespace (-r __ns:=/NAME)"
            )
        self._namesakes = found

    def publish(self) -> None:
        self._check_namesakes()
        level, message, values = self._report()
        if self._namesakes > 0:
            level = ERROR
            name = self._node.get_fully_qualified_name()
            message = f"another node named {name} is running; {message}"
            # The process id tells the namesakes apart (their statuses share one name).
            values = {**values, "nodes of the same name": self._namesakes + 1, "pid": os.getpid()}
        status = DiagnosticStatus(
            level=level,
            name=f"theodolite_comp: {status_name(self._node.get_fully_qualified_name())}",
            message=message,
            hardware_id="theodolite_comp",
            values=[KeyValue(key=k, value=_format(v)) for k, v in values.items()],
        )
        array = DiagnosticArray(status=[status])
        array.header.stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(array)


def _format(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


class RateMeter:
    """Message rate, staleness and backlog of one input, for /diagnostics.

    ``backlog`` is the largest batch taken at once (:func:`batch_subscription`)
    since the last report: 1 while the node keeps up message by message, more
    when it is busy, near the queue depth before it would lose messages.
    """

    def __init__(self, window: float = 5.0) -> None:
        self.window = window
        self._times: deque[float] = deque()
        self.count = 0
        self.backlog = 0

    def took(self, now: float, n: int) -> None:
        """A batch of ``n`` messages taken at once (each counted)."""
        for _ in range(n):
            self.tick(now)
        self.note_batch(n)

    def note_batch(self, n: int) -> None:
        """A batch of ``n`` messages taken at once, counted one by one elsewhere."""
        self.backlog = max(self.backlog, n)

    def _expire(self, now: float) -> None:
        while self._times and self._times[0] < now - self.window:
            self._times.popleft()

    def tick(self, now: float) -> None:
        self.count += 1
        self._times.append(now)
        self._expire(now)

    def rate(self, now: float) -> float:
        self._expire(now)
        return len(self._times) / self.window

    def age(self, now: float) -> float:
        return now - self._times[-1] if self._times else math.inf


def input_values(meters: Mapping[str, RateMeter], now: float) -> dict[str, Any]:
    """Rate, age and count of every input, as /diagnostics shows them.

    The count (``<input> received``) is every message the node took since it
    started; beside the publisher's count it tells whether any was lost. The
    backlog (``<input> backlog max``, see :class:`RateMeter`) starts again after
    each report.
    """
    values: dict[str, Any] = {}
    for name, meter in meters.items():
        values[f"{name} rate (Hz)"] = meter.rate(now)
        values[f"{name} age (s)"] = meter.age(now)
        values[f"{name} received"] = meter.count
        values[f"{name} backlog max"] = meter.backlog
        meter.backlog = 0
    return values
