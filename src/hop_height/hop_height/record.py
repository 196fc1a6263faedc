"""hop-record: a rosbag2 recorder for the hop topics (there is no `ros2 bag` here).

    hop-record [--out BAG] [--storage mcap|sqlite3] [--topics /joint_states,/hop/,/diagnostics]
               [--ros-args -p record.flush_period_s:=0.5 ...]

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

import argparse
import importlib
import struct
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from std_msgs.msg import Header

from hop_height.bag import STORAGES, BackgroundWriter, BagError
from hop_height.parameters import SPECS
from hop_vmc.config import config_path, load_parameters
from hop_vmc.conversions import STAMP_LABEL, time_from_ns
from hop_vmc.ros_common import (
    CONTROL_QOS,
    DIAGNOSTICS_PERIOD_S,
    DIAGNOSTICS_QOS,
    LATCHED_QOS,
    OK,
    RECORD_ACK_TOPIC,
    REPORT_QOS,
    SETPOINT_QOS,
    WARN,
    declare_all,
    node_values,
    run,
    status,
)

NODE_NAME = "hop_record"

#: The hop interface (docs/topics.md): type and the QoS its publishers offer. Subscribed at
#: start, so that nothing is missed while the graph is being discovered.
HOP_TOPICS: dict[str, tuple[str, QoSProfile]] = {
    "/joint_states": ("sensor_msgs/msg/JointState", CONTROL_QOS),
    "/hop/current_cmd": ("std_msgs/msg/Float64MultiArray", CONTROL_QOS),
    "/hop/leg_state": ("sensor_msgs/msg/JointState", CONTROL_QOS),
    "/hop/vmc_target": ("std_msgs/msg/Float64MultiArray", LATCHED_QOS),
    "/hop/phase": ("std_msgs/msg/String", LATCHED_QOS),
    "/hop/target_height": ("std_msgs/msg/Float64", SETPOINT_QOS),
    "/hop/summit_height": ("std_msgs/msg/Float64", SETPOINT_QOS),
    "/hop/hop_report": ("std_msgs/msg/Float64MultiArray", REPORT_QOS),
    "/hop/planner/tick": ("std_msgs/msg/Header", CONTROL_QOS),
    "/hop/sim/truth": ("std_msgs/msg/Float64MultiArray", CONTROL_QOS),
    "/hop/contact_force": ("std_msgs/msg/Float64MultiArray", CONTROL_QOS),
    "/hop/sim/ground_height": ("std_msgs/msg/Float64", SETPOINT_QOS),
    "/hop/leg_markers": ("visualization_msgs/msg/MarkerArray", SETPOINT_QOS),
    "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", DIAGNOSTICS_QOS),
}
_INFINITE = QosTime(2147483647, 4294967295)   # how rosbag2 writes an infinite duration
STAMP_LABEL_BYTES = STAMP_LABEL.encode()


def _endian(data: bytes) -> str:
    """The byte order of a CDR payload from its encapsulation header (0x0001: little endian)."""
    return "<" if data[1] & 1 else ">"


def cdr_header_stamp_ns(data: bytes) -> int:
    """The stamp [ns] of a message that begins with a std_msgs/Header (JointState, Header), read
    from its serialized bytes: 4 bytes of encapsulation, then stamp.sec (int32), stamp.nanosec (uint32)."""
    sec, nanosec = struct.unpack_from(_endian(data) + "iI", data, 4)
    return sec * 1_000_000_000 + nanosec


def cdr_multiarray_stamp_ns(data: bytes) -> int | None:
    """The joint_state_stamp dimension [ns] of a serialized Float64MultiArray (None without one):
    layout.dim is a sequence of (label: string, size: uint32, stride: uint32), CDR-aligned to 4
    bytes from the end of the encapsulation header."""
    e = _endian(data)
    (count,) = struct.unpack_from(e + "I", data, 4)
    pos = 8
    for _ in range(count):
        (length,) = struct.unpack_from(e + "I", data, pos)
        label = bytes(data[pos + 4:pos + 3 + length])   # without the terminating NUL
        pos += 4 + length
        pos += (-(pos - 4)) % 4
        size, stride = struct.unpack_from(e + "II", data, pos)
        pos += 8
        if label == STAMP_LABEL_BYTES:
            return size * 1_000_000_000 + stride
    return None


#: How the joint-state stamp of each per-step message is read (record.lockstep_topics).
STAMP_READERS: dict[str, Callable[[bytes], int | None]] = {
    "sensor_msgs/msg/JointState": cdr_header_stamp_ns,
    "std_msgs/msg/Header": cdr_header_stamp_ns,
    "std_msgs/msg/Float64MultiArray": cdr_multiarray_stamp_ns,
}


def matches(topic: str, patterns: Sequence[str]) -> bool:
    return any(topic == p or (p.endswith("/") and topic.startswith(p)) for p in patterns)


def message_class(msgtype: str) -> Any:
    """The Python class of 'pkg/msg/Name'."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _qos_time(duration: Any) -> QosTime:
    ns = int(duration.nanoseconds)
    if ns <= 0 or ns >= 2**62:
        return _INFINITE if ns else QosTime(0, 0)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def to_bag_qos(profile: QoSProfile) -> Qos:
    """rclpy QoSProfile -> the rosbags record of offered QoS (the enums have the same numbers)."""
    return Qos(QosHistory(int(profile.history)), int(profile.depth), QosReliability(int(profile.reliability)),
               QosDurability(int(profile.durability)), _qos_time(profile.deadline), _qos_time(profile.lifespan),
               QosLiveliness(int(profile.liveliness)), _qos_time(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


def subscription_qos(offered: Sequence[QoSProfile], depth: int) -> QoSProfile:
    """What rosbag2 does: reliable unless a publisher is best effort, transient local only if
    every publisher is (so that a latched value is received and nobody is incompatible)."""
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
    latched = bool(offered) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


@dataclass(frozen=True)
class RecordSettings:
    output: Path
    storage: str
    topics: tuple[str, ...]
    flush_period_s: float
    discovery_period_s: float
    queue_depth: int
    lockstep: bool = False
    lockstep_topics: tuple[str, ...] = ()

    @classmethod
    def from_parameters(cls, values: dict[str, Any]) -> "RecordSettings":
        storage = str(values["record.storage"])
        if storage not in STORAGES:
            raise ValueError(f"record.storage must be one of {sorted(STORAGES)}, got {storage!r}")
        topics = tuple(str(t) for t in values["record.topics"])
        bad = [t for t in topics if not t.startswith("/")]
        if not topics or bad:
            raise ValueError(f"record.topics must be absolute topic names or prefixes, got {list(topics)}")
        out = str(values["record.output"]) or time.strftime("hop_%Y%m%d_%H%M%S")
        lockstep_topics = tuple(str(t) for t in values["record.lockstep_topics"])
        unknown = [t for t in lockstep_topics if t not in HOP_TOPICS or HOP_TOPICS[t][0] not in STAMP_READERS]
        if unknown:
            raise ValueError(f"record.lockstep_topics: {unknown} carry no joint-state stamp; choose from "
                             f"{[t for t, (m, _) in HOP_TOPICS.items() if m in STAMP_READERS]}")
        return cls(Path(out), storage, topics, float(values["record.flush_period_s"]),
                   float(values["record.discovery_period_s"]), int(values["record.queue_depth"]),
                   bool(values["record.lockstep"]), lockstep_topics)


#: The message info of a message taken without one (--executor events): its time of taking is used.
NO_INFO: dict[str, Any] = {}


class TopicRecord:
    """One recorded topic: its bag connection, counts and sequence tracking."""

    def __init__(self, name: str, msgtype: str, connection: Any) -> None:
        self.name, self.msgtype, self.connection = name, msgtype, connection
        self.count = 0
        self.missed = 0
        self.last_seq = 0
        self.publishers = 0        # as last seen in the graph; gaps are counted only with exactly one
        self.subscription: Any = None
        self.on_message: Callable[..., None] | None = None          # the subscription's callback
        self.take: Callable[[bytes, dict[str, Any]], None] | None = None   # one message and its info

    def received(self, seq: int | None) -> None:
        """Count one message; `seq` is its DDS publication sequence number (None: not known)."""
        self.count += 1
        if seq:
            if self.publishers == 1 and self.last_seq and seq > self.last_seq + 1:
                self.missed += seq - self.last_seq - 1
            self.last_seq = seq   # a smaller number: the publisher restarted, count from there

    def publishers_seen(self, publishers: int) -> None:
        """The graph shows this many publishers now; with several, gaps cannot be told apart."""
        if publishers != self.publishers and (publishers > 1 or self.publishers > 1):
            self.last_seq = 0
        self.publishers = publishers


class RecorderNode(Node):
    """`with_info` False: for the EventsExecutor (message only; nothing missed is counted)."""

    def __init__(self, with_info: bool = True, **kwargs: Any) -> None:
        self.finished = False
        self._with_info = with_info
        self._writer: BackgroundWriter | None = None
        super().__init__(NODE_NAME, **kwargs)
        self._values = declare_all(self, node_values(SPECS, ("record.",), load_parameters(config_path("record.yaml"),
                                                                                            NODE_NAME)), SPECS)
        self.settings = RecordSettings.from_parameters(self._values)
        s = self.settings
        try:
            self._writer = BackgroundWriter(s.output, s.storage, s.flush_period_s)
        except BagError as err:  # the folder exists, no permission
            raise ValueError(str(err)) from None
        self._topics: dict[str, TopicRecord] = {}
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        # lockstep: the newest step each per-step topic has delivered, and the newest step acked
        self._step_ns = {t: -1 for t in s.lockstep_topics} if s.lockstep else {}
        self._acked_ns = -1
        self._ack_pub = self.create_publisher(Header, RECORD_ACK_TOPIC, CONTROL_QOS) if s.lockstep else None
        for name, (msgtype, qos) in HOP_TOPICS.items():
            if matches(name, s.topics):
                self._subscribe(name, msgtype, [qos])
        self._discover()
        self.create_timer(s.discovery_period_s, self._discover)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        self.get_logger().info(f"recording {', '.join(s.topics)} into {s.output} ({s.storage})")

    # -- graph ------------------------------------------------------------------------------
    def _subscribe(self, name: str, msgtype: str, offered: Sequence[QoSProfile]) -> None:
        assert self._writer is not None
        try:
            cls = message_class(msgtype)
        except (ImportError, AttributeError, ValueError):
            self.get_logger().warning(f"{name}: message type {msgtype} is not installed; not recorded")
            self._topics[name] = TopicRecord(name, msgtype, None)
            return
        try:
            conn = self._writer.add_topic(name, msgtype, [to_bag_qos(q) for q in offered])
        except (KeyError, BagError) as err:
            self.get_logger().warning(f"{name}: {msgtype} has no definition for the bag ({err}); not recorded")
            self._topics[name] = TopicRecord(name, msgtype, None)
            return
        rec = TopicRecord(name, msgtype, conn)
        rec.take = self._callback(rec)
        if self._with_info:
            rec.on_message = rec.take
        else:   # rclpy hands info only to a callback of two parameters; the EventsExecutor never
            take = rec.take
            rec.on_message = lambda data: take(data, NO_INFO)
        rec.subscription = self.create_subscription(
            cls, name, rec.on_message, subscription_qos(offered, self.settings.queue_depth), raw=True)
        self._topics[name] = rec

    def _callback(self, rec: TopicRecord) -> Callable[[bytes, dict[str, Any]], None]:
        writer = self._writer
        assert writer is not None
        conn = rec.connection

        put = writer.put
        if rec.name not in self._step_ns:
            def on_message(data: bytes, info: dict[str, Any]) -> None:
                put(conn, info.get("received_timestamp") or time.time_ns(), data)
                rec.received(info.get("publication_sequence_number"))
            return on_message

        read_stamp, steps, name = STAMP_READERS[rec.msgtype], self._step_ns, rec.name

        def on_step_message(data: bytes, info: dict[str, Any]) -> None:
            put(conn, info.get("received_timestamp") or time.time_ns(), data)
            rec.received(info.get("publication_sequence_number"))
            try:
                stamp = read_stamp(data)
            except (struct.error, IndexError):
                stamp = None
            if stamp is None or stamp <= steps[name]:
                return
            steps[name] = stamp
            step = min(steps.values())
            if step > self._acked_ns:   # every per-step message of this step is in the writer's queue
                self._acked_ns = step
                self._ack_pub.publish(Header(stamp=time_from_ns(step), frame_id=NODE_NAME))
        return on_step_message

    def _discover(self) -> None:
        for name, types in self.get_topic_names_and_types():
            if name == RECORD_ACK_TOPIC:
                continue   # our own handshake with the simulator
            rec = self._topics.get(name)
            if rec is None:
                if not matches(name, self.settings.topics):
                    continue
                if len(types) != 1:
                    self.get_logger().warning(f"{name} has several types {types}; not recorded",
                                              throttle_duration_sec=10.0)
                    continue
            publishers = self.get_publishers_info_by_topic(name)
            if rec is None:
                if not publishers:
                    continue  # no publisher yet: its QoS is not known
                self._subscribe(name, types[0], [i.qos_profile for i in publishers])
                rec = self._topics[name]
            own = 1 if name == "/diagnostics" else 0
            rec.publishers_seen(len(publishers) - own)

    # -- reporting --------------------------------------------------------------------------
    def counts(self) -> dict[str, tuple[int, int | None]]:
        """topic -> (messages written, messages missed; None where it cannot be known)."""
        return {r.name: (r.count, r.missed if r.publishers <= 1 and self._with_info else None)
                for r in self._topics.values() if r.connection is not None}

    def _publish_diagnostics(self) -> None:
        counts = self.counts()
        missed = sum(m for _, m in counts.values() if m)
        values: dict[str, Any] = {"bag": str(self.settings.output), "storage": self.settings.storage,
                                  "messages": sum(c for c, _ in counts.values()), "missed": missed}
        for name, (count, miss) in sorted(counts.items()):
            values[f"{name} count"] = count
            unknown = "n/a (several publishers)" if self._with_info else "not counted (--executor events)"
            values[f"{name} missed"] = unknown if miss is None else miss
        level, message = (WARN, f"{missed} messages missed") if missed else (OK, "recording")
        self._diag_pub.publish(status(self, level, message, values))

    def messages_taken(self) -> int:
        """Every message taken so far (the stop drains until this stands still: ros_common.run)."""
        return sum(count for count, _ in self.counts().values())

    def on_exit(self) -> None:
        """Close the bag (Ctrl-C, SIGTERM or the end of the run): every message received is in it."""
        writer, self._writer = self._writer, None
        if writer is None:
            return
        # take what is still queued in the subscriptions, without waiting for more
        for rec in self._topics.values():
            if rec.subscription is None:
                continue
            with rec.subscription.handle:
                while True:
                    taken = rec.subscription.handle.take_message(rec.subscription.msg_type, True)
                    if taken is None:
                        break
                    rec.take(*taken)
        try:
            writer.close()
        except BagError as err:
            self.get_logger().error(f"{err}; `hop-bag repair {self.settings.output}` recovers what reached the disk")
            return
        lines = [f"{name}: {count} messages" + ("" if miss is None else f", {miss} missed")
                 for name, (count, miss) in sorted(self.counts().items())]
        self.get_logger().info(f"bag closed: {self.settings.output}\n  " + "\n  ".join(lines))


def parse_args(argv: Sequence[str]) -> tuple[argparse.Namespace, list[str]]:
    parser = argparse.ArgumentParser(prog="hop-record", description=__doc__.splitlines()[0])
    parser.add_argument("--out", "-o", default="", help="the bag folder to create (record.output)")
    parser.add_argument("--storage", "-s", choices=sorted(STORAGES), help="record.storage (default mcap)")
    parser.add_argument("--topics", default="", help="comma-separated names or prefixes ending in / (record.topics)")
    parser.add_argument("--executor", choices=("single", "events"), default="single",
                        help="single (default): counts missed messages; events: less CPU, no missed count")
    ours, ros = [], []
    if "--ros-args" in argv:
        i = list(argv).index("--ros-args")
        ours, ros = list(argv[:i]), list(argv[i:])
    else:
        ours = list(argv)
    return parser.parse_args(ours), ros


def main(argv: Sequence[str] | None = None) -> int:
    args, ros_args = parse_args(sys.argv[1:] if argv is None else argv)
    overrides = []
    if args.out:
        overrides += ["-p", f"record.output:={args.out}"]
    if args.storage:
        overrides += ["-p", f"record.storage:={args.storage}"]
    if args.topics:
        topics = [t.strip() for t in args.topics.split(",") if t.strip()]
        overrides += ["-p", "record.topics:=[" + ",".join(f"'{t}'" for t in topics) + "]"]
    if overrides:
        ros_args = (ros_args or ["--ros-args"]) + overrides
    with_info = args.executor == "single"
    return run(lambda: RecorderNode(with_info=with_info), ["hop-record"] + ros_args, executor=args.executor)


if __name__ == "__main__":
    sys.exit(main())
