"""ROS 2 plumbing shared by the hop nodes: QoS, parameters with descriptors, diagnostics, main().

This is shell, not core: it imports rclpy. The core modules never import it.
"""

from __future__ import annotations

import gc
import math
import os
import signal
import sys
import threading
import time
from typing import Any, Callable, Mapping, Sequence

import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from hop_vmc.parameters import ParamSpec, Specs, defaults

#: /joint_states and /hop/current_cmd: reliable, newest only. Measured here between two processes
#: at 500 Hz with the default executor, best effort lost 3-12 % of the messages and reliable ~0 %;
#: with depth 1 a late retransmission never queues behind a newer sample (docs/topics.md, "QoS").
CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
#: The planner's joint states in lockstep: reliable and 100 ms deep (it catches up on a backlog;
#: see its node), as the sim waits for its answer to each.
SAMPLE_QUEUE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)
#: ... on the wall clock: best effort, as deep. A reliable reader costs the writer (the loop's
#: process) its acknowledgements: bench/dds_floor.py, 2026-12-22, the publisher ~200 µs of CPU per
#: message with a reliable reader, ~160 with this one; 0 lost by either (docs/topics.md, "QoS").
SAMPLE_STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.BEST_EFFORT,
                               durability=DurabilityPolicy.VOLATILE)
#: Targets, reports, summit heights: reliable, a few deep.
SETPOINT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
#: /hop/vmc_target and /hop/phase: reliable and transient local, so a late joiner gets the value.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSTICS_QOS = SETPOINT_QOS
#: The lockstep recorder's ack of each step (std_msgs/Header, the step's joint-state stamp).
RECORD_ACK_TOPIC = "/hop/record/ack"
#: /hop/hop_report: reliable and transient local with a deep history, so that a report reader that
#: matches the planner late (a loaded machine, a process that came up last) still gets every hop.
REPORT_HISTORY = 1000
REPORT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=REPORT_HISTORY, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)

DIAGNOSTICS_PERIOD_S = 1.0
#: The executor's longest wait: with sim time and no /clock no timer fires, and a wait without
#: timeout would never return to Python, where the SIGINT/SIGTERM handler runs.
SPIN_WAKE_S = 0.1
GC_ENV = "HOP_GC"
GC_THRESHOLD = 20000   # allocations between young-generation collections (Python's default: 700)


#: How often an observation topic's publisher asks whether anyone listens (Listened)
LISTENED_PERIOD_S = 0.25


class Listened:
    """Whether a publisher has readers, asked of the middleware at most every period_s: the
    question cost ~18 µs here, at 500 Hz. A reader that joins is served from the next answer."""

    def __init__(self, publisher: Any, period_s: float = LISTENED_PERIOD_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._publisher, self._period_s, self._clock = publisher, period_s, clock
        self._next_s, self._value = -math.inf, False

    def __call__(self) -> bool:
        now = self._clock()
        if now >= self._next_s:
            self._next_s = now + self._period_s
            self._value = self._publisher.get_subscription_count() > 0
        return self._value


def descriptor(name: str, spec: ParamSpec) -> ParameterDescriptor:
    desc = ParameterDescriptor(name=name, description=spec.description, read_only=not spec.live)
    if spec.low is not None and spec.high is not None:
        desc.floating_point_range = [FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high),
                                                        step=0.0)]
        # `-p x:=0` or `524288` in a file arrive as integers: accept them, the frozen dataclasses
        # that every value goes through convert with float() and validate the range themselves
        desc.dynamic_typing = True
    return desc


def _typed(value: Any) -> Any:
    """YAML ints for float parameters become floats, so that a file may say `1` for `1.0`."""
    if isinstance(value, bool) or not isinstance(value, int):
        return value
    return float(value)


def node_values(specs: Specs, prefixes: Sequence[str], file_values: Mapping[str, Any]) -> dict[str, Any]:
    """A node's parameters: every one of `specs` whose name starts with one of `prefixes`, at its
    default unless the node's file (`file_values`, flat) sets it."""
    values = defaults(specs, prefixes)
    values.update((k, v) for k, v in file_values.items() if k in values)
    return values


def declare_all(node: Node, values: Mapping[str, Any], specs: Specs) -> dict[str, Any]:
    """Declare every parameter in `values` (flat names: the node's defaults, node_values) with the
    descriptor of its row in `specs`; return the values in effect (overridden by --params-file / -p /
    parameter_overrides). KeyError for a name without a row."""
    missing = [name for name in values if name not in specs]
    if missing:
        raise KeyError(f"parameters without a declaration (a ParamSpec row): {missing}")
    declared = node.declare_parameters("", [(name, _typed(value), descriptor(name, specs[name])) for name,
                                            value in values.items()])
    return {p.name: p.value for p in declared}


def live_update_callback(node: Node, values: dict[str, Any], rebuild: Callable[[dict[str, Any]], None]):
    """An on-set-parameters callback: apply the change to a copy, rebuild the node's frozen
    parameter objects from it (which validates), and refuse with the reason if that raises."""

    def callback(params: list[Parameter]) -> SetParametersResult:
        candidate = dict(values)
        for p in params:
            candidate[p.name] = _typed(p.value)
        try:
            rebuild(candidate)
        except (ValueError, KeyError, TypeError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        values.update(candidate)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(callback)
    return callback


def status(node: Node, level: int, message: str, values: Mapping[str, Any]) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.status = [DiagnosticStatus(level=bytes([level]), name=node.get_fully_qualified_name(), message=message,
                                   hardware_id="hop",
                                   values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])]
    return msg


OK, WARN, ERROR = 0, 1, 2
ERROR_LEVEL = bytes([ERROR])   # as a received DiagnosticStatus.level reads (a byte)


EXECUTOR_ENV = "HOP_EXECUTOR"


def make_executor(kind: str | None = None) -> Any:
    """rclpy.experimental.EventsExecutor (measured here: the same rates at about a quarter of the
    CPU of the default executor, and lower latency), or SingleThreadedExecutor with
    HOP_EXECUTOR=single (or kind="single") or where Jazzy's rclpy has no EventsExecutor."""
    if (kind or os.environ.get(EXECUTOR_ENV, "events")) == "events":
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            return SingleThreadedExecutor()
        return EventsExecutor()
    return SingleThreadedExecutor()


_STOP = threading.Event()


def _request_stop(signum: int, frame: Any) -> None:
    _STOP.set()


def run(node_factory: Callable[[], Any], args: list[str] | None = None, executor: str | None = None) -> int:
    """main() of every hop node, as in the Jazzy demos: spin, Ctrl-C, clean shutdown. The
    factory returns one node, or several to compose in one process and one executor.

    rclpy's own SIGINT handler shuts the context down before our `finally` runs, and then the VMC
    could no longer publish its zero currents; so the node takes SIGINT and SIGTERM itself: the
    handler only sets a flag, which the spin loop checks between callbacks (a signal never cuts a
    control step in half), and `on_exit` runs with the context still up. A node ends itself
    by setting its `finished` attribute, and makes the process exit non-zero with `exit_code`.
    `executor` "single" or "events" overrides HOP_EXECUTOR.
    """
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, _request_stop)
    signal.signal(signal.SIGTERM, _request_stop)
    nodes: list[Node] = []
    try:
        made = node_factory()
        nodes = list(made) if isinstance(made, (list, tuple)) else [made]
        if os.environ.get(GC_ENV, "tuned") == "tuned":
            # everything made so far lives as long as the process: out of the cyclic collector's
            # way, and young collections rarer (every message allocates, few form cycles). make
            # bench's "before" rows run with HOP_GC=default, Python's own settings.
            gc.freeze()
            gc.set_threshold(GC_THRESHOLD, 20, 20)
        spinner = make_executor(executor)
        for node in nodes:
            spinner.add_node(node)
        works = [n.spin_work for n in nodes if hasattr(n, "spin_work")]
        while not _STOP.is_set() and not any(getattr(n, "finished", False) for n in nodes):
            # a node's spin_work() (the composed lockstep sim's step) runs between the executor's
            # callbacks; True: more to do, so the executor only takes what is ready
            busy = any([work() for work in works])
            # spin_once, not spin_until_future_complete(timeout): with Jazzy's EventsExecutor the
            # latter did not come back (seen here: the loop hung and took no signal)
            spinner.spin_once(timeout_sec=0.0 if busy else SPIN_WAKE_S)  # wakes up to see the flag
        _drain(spinner, [n for n in nodes if hasattr(n, "messages_taken")])
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, KeyError) as err:  # ConfigError, WorkspaceError, a bad parameter value
        if not nodes:
            print(f"[FATAL] cannot start: {err}", file=sys.stderr, flush=True)
            return 2
        raise
    finally:
        for node in nodes:
            on_exit = getattr(node, "on_exit", None)
            if on_exit is not None:
                on_exit()
            node.destroy_node()
        rclpy.try_shutdown()
    return max((int(getattr(n, "exit_code", 0)) for n in nodes), default=0)


#: On a stop, a node that counts what it takes (the recorder: messages_taken()) is spun on until
#: nothing new arrived for DRAIN_IDLE_S, at most DRAIN_MAX_S: what was already on its way when
#: Ctrl-C came (a loaded machine delivers late) goes into the bag too.
DRAIN_IDLE_S = 0.3
DRAIN_MAX_S = 10.0


def _drain(spinner: Any, nodes: Sequence[Any]) -> None:
    if not nodes:
        return
    start = idle_since = time.monotonic()
    last = sum(n.messages_taken() for n in nodes)
    while time.monotonic() - idle_since < DRAIN_IDLE_S and time.monotonic() - start < DRAIN_MAX_S:
        spinner.spin_once(timeout_sec=0.01)
        taken = sum(n.messages_taken() for n in nodes)
        if taken != last:
            last, idle_since = taken, time.monotonic()


def composed_overrides(path: str, extra: Sequence[str], node: str) -> list[Parameter]:
    """Parameters of one node of a composed process: its parameter file (the `/**` section and
    the node's own), then the `node:name:=value` items of the command line for that node."""
    from hop_vmc.config import load_parameters
    values = load_parameters(path)
    for item in extra:
        target, _, assignment = item.partition(":")
        name, sep, text = assignment.partition(":=")
        if target == node and sep:
            values[name] = yaml.safe_load(text)
    out = []
    for name, value in values.items():
        if isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        out.append(Parameter(name, value=value))
    return out
