"""hop-record against a live graph: what was published is what is in the bag, after Ctrl-C, after
SIGTERM, and (through hop-bag repair) after SIGKILL; read back with rosbags and with the
independent mcap reader. The recorder is stopped by its PID in every case."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from hop_height.bag import open_reader

from graph import Probe, until

COUNT = 1500
TOPIC = "/hop/test/counter"      # not in the hop interface: found by the recorder's discovery of /hop/


@contextmanager
def recorder(venv_bin: Path, bag: Path, storage: str, log: Path,
             executor: str = "single") -> Iterator[subprocess.Popen]:
    handle = log.open("w")
    proc = subprocess.Popen([str(venv_bin / "hop-record"), "--out", str(bag), "--storage", storage,
                             "--executor", executor, "--ros-args", "-p", "record.flush_period_s:=0.2"],
                            stdout=handle, stderr=subprocess.STDOUT, env=dict(os.environ), start_new_session=True)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=30)
        handle.close()


@pytest.fixture
def probe():
    p = Probe("record_probe")
    yield p
    p.close()


CHUNK = 250                       # well inside the recorder's queue depth (record.queue_depth, 1000)


class RecorderStatus:
    """What the recorder reports on /diagnostics (status hop_record, 1 Hz): how many TOPIC messages
    it has taken, and how many reports came."""

    def __init__(self, probe: Probe) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        from hop_vmc.ros_common import DIAGNOSTICS_QOS
        self.probe, self.taken, self.reports = probe, 0, 0
        probe.node.create_subscription(DiagnosticArray, "/diagnostics", self._on, DIAGNOSTICS_QOS)

    def _on(self, msg) -> None:
        for status in msg.status:
            if status.name.endswith("hop_record"):
                self.reports += 1
                for kv in status.values:
                    if kv.key == f"{TOPIC} count":
                        self.taken = int(kv.value)

    def wait(self, cond, what: str, timeout_s: float = 120.0) -> None:
        deadline = time.monotonic() + timeout_s   # a generous bound on a starved machine, not a timing
        while not cond():
            assert time.monotonic() < deadline, f"the recorder never {what}"
            self.probe.spin_for(0.05)


def publish_counter(probe: Probe, count: int) -> RecorderStatus:
    """Int32 0..count-1 on TOPIC, reliable and keep-all, once the recorder is matched: in chunks of
    CHUNK at about 2 kHz (four times the control rate), each once the recorder has reported taking
    the one before, so that how fast this machine schedules the recorder cannot overflow its queue
    (a busy machine starved it for longer than a whole burst takes)."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Int32
    status = RecorderStatus(probe)
    qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1, reliability=ReliabilityPolicy.RELIABLE)
    pub = probe.node.create_publisher(Int32, TOPIC, qos)
    status.wait(lambda: pub.get_subscription_count() >= 1, "subscribed to a new /hop/ topic")
    probe.spin_for(0.3)
    for start in range(0, count, CHUNK):
        for i in range(start, min(start + CHUNK, count)):
            pub.publish(Int32(data=i))
            if i % 50 == 0:
                probe.spin_for(0.02)
        sent = min(start + CHUNK, count)
        status.wait(lambda: status.taken >= sent, f"took {sent} messages")
    return status


def bag_counter(bag: Path) -> list[int]:
    with open_reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == TOPIC]
        assert conns and conns[0].msgtype == "std_msgs/msg/Int32"
        return [int(reader.deserialize(raw, c.msgtype).data) for c, _, raw in reader.messages(connections=conns)]


def mcap_counter(bag: Path) -> list[int]:
    (path,) = list(bag.glob("*.mcap"))
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [int(m.data) for _, _, _, m in reader.iter_decoded_messages(topics=[TOPIC])]


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_stop_closes_the_bag_with_every_message(tmp_path, venv_bin, probe, storage, stop):
    bag = tmp_path / "bag"
    with recorder(venv_bin, bag, storage, tmp_path / "record.log") as proc:
        status = publish_counter(probe, COUNT)
        reports = status.reports
        status.wait(lambda: status.reports > reports, "reported again")   # a /diagnostics with every message
        proc.send_signal(stop)
        assert proc.wait(timeout=30) == 0
    log = (tmp_path / "record.log").read_text()
    assert (bag / "metadata.yaml").exists(), log
    assert bag_counter(bag) == list(range(COUNT)), log
    if storage == "mcap":
        assert mcap_counter(bag) == list(range(COUNT))
    assert f"{TOPIC}: {COUNT} messages, 0 missed" in log
    with open_reader(bag) as reader:   # the recorder's own report went into the bag too
        conns = [c for c in reader.connections if c.topic == "/diagnostics"]
        statuses = [s for c, _, raw in reader.messages(connections=conns)
                    for s in reader.deserialize(raw, c.msgtype).status if s.name.endswith("hop_record")]
    assert statuses and any(kv.key == f"{TOPIC} missed" for kv in statuses[-1].values)


def test_the_events_executor_records_every_message_and_says_it_counts_no_missed_ones(tmp_path, venv_bin, probe):
    """--executor events (launch/robot.py --record): the same bag, at a fraction of the CPU; the
    EventsExecutor hands over no message info, so nothing missed can be counted, and it says so."""
    bag = tmp_path / "bag"
    with recorder(venv_bin, bag, "mcap", tmp_path / "record.log", executor="events") as proc:
        status = publish_counter(probe, COUNT)
        reports = status.reports
        status.wait(lambda: status.reports > reports, "reported again")
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
    log = (tmp_path / "record.log").read_text()
    assert bag_counter(bag) == list(range(COUNT)), log
    assert f"{TOPIC}: {COUNT} messages\n" in log + "\n" and f"{TOPIC}: {COUNT} messages," not in log, log


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_sigkill_then_repair_keeps_what_was_flushed(tmp_path, venv_bin, probe, storage):
    bag = tmp_path / "bag"
    with recorder(venv_bin, bag, storage, tmp_path / "record.log") as proc:
        status = publish_counter(probe, COUNT)
        # two more reports (1 s apart on the recorder's own timer): its 0.2 s flush timer, in the same
        # executor, has run since it took the last message
        reports = status.reports
        status.wait(lambda: status.reports >= reports + 2, "reported twice more")
        proc.kill()
        assert proc.wait(timeout=30) == -signal.SIGKILL
    assert not (bag / "metadata.yaml").exists()
    out = tmp_path / "repaired"
    done = subprocess.run([str(venv_bin / "hop-bag"), "repair", str(bag), "--out", str(out)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert f"into {out}" in done.stdout
    assert bag_counter(out) == list(range(COUNT))
    if storage == "mcap":
        assert mcap_counter(out) == list(range(COUNT))
    info = subprocess.run([str(venv_bin / "hop-bag"), "info", str(out)], capture_output=True, text=True, timeout=60)
    assert info.returncode == 0 and TOPIC in info.stdout


def test_bad_storage_is_refused(tmp_path, venv_bin):
    done = subprocess.run([str(venv_bin / "hop-record"), "--out", str(tmp_path / "b"), "--ros-args", "-p",
                           "record.storage:=zip"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "record.storage must be one of" in done.stderr + done.stdout
    assert not (tmp_path / "b").exists()


@pytest.mark.parametrize("endian", ["little", "big"])
def test_joint_state_stamps_are_read_from_the_cdr_bytes(endian):
    """The lockstep ack reads each step's stamp from the serialized message, without deserialising:
    checked against rclpy's own serializer (and by hand for big-endian CDR, which rclpy never writes)."""
    import struct

    from rclpy.serialization import serialize_message
    from std_msgs.msg import Header

    from hop_height.record import cdr_header_stamp_ns, cdr_multiarray_stamp_ns
    from hop_sim.node import TRUTH_FIELDS
    from hop_vmc.conversions import current_cmd_to_msg, joint_state_to_msg, labelled_to_msg, time_from_ns

    stamp = time_from_ns(12_345_678_901)
    js = serialize_message(joint_state_to_msg(stamp, ["joint1", "joint2"], [0.1, 0.2], [0.0, 0.0], [0.0, 0.0]))
    tick = serialize_message(Header(stamp=stamp, frame_id="hop_planner"))
    cmd = serialize_message(current_cmd_to_msg([1.0, -2.0], stamp))
    truth = serialize_message(labelled_to_msg(TRUTH_FIELDS, [0.0] * len(TRUTH_FIELDS), stamp))
    bare = serialize_message(labelled_to_msg(TRUTH_FIELDS, [0.0] * len(TRUTH_FIELDS)))
    if endian == "big":   # CDR_BE: encapsulation 0x0000, then the same fields big-endian
        js = b"\x00\x00\x00\x00" + struct.pack(">iI", 12, 345_678_901)
        tick = js
        label = b"joint_state_stamp\x00"
        cmd = (b"\x00\x00\x00\x00" + struct.pack(">I", 1) + struct.pack(">I", len(label)) + label
               + b"\x00" * ((-len(label)) % 4) + struct.pack(">II", 12, 345_678_901))
        truth = cmd
        bare = b"\x00\x00\x00\x00" + struct.pack(">I", 0)
    for data in (js, tick):
        assert cdr_header_stamp_ns(data) == 12_345_678_901
    for data in (cmd, truth):
        assert cdr_multiarray_stamp_ns(data) == 12_345_678_901
    assert cdr_multiarray_stamp_ns(bare) is None


def test_lockstep_recorder_acks_a_step_only_when_all_its_messages_are_taken(tmp_path):
    """In-process: the recorder acks step t on /hop/record/ack once every per-step topic has
    delivered t, not before."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, Header

    from hop_height.record import RecorderNode
    from hop_sim.node import TRUTH_FIELDS
    from hop_vmc.conversions import current_cmd_to_msg, joint_state_to_msg, labelled_to_msg, time_from_ns
    from hop_vmc.ros_common import CONTROL_QOS, RECORD_ACK_TOPIC

    ctx = Context()
    rclpy.init(context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    rec = RecorderNode(context=ctx, parameter_overrides=[
        Parameter("record.output", value=str(tmp_path / "bag")), Parameter("record.lockstep", value=True)])
    client = rclpy.create_node("stepper", context=ctx)
    executor.add_node(rec)
    executor.add_node(client)
    acks: list[int] = []
    client.create_subscription(Header, RECORD_ACK_TOPIC,
                               lambda m: acks.append(m.stamp.sec * 10**9 + m.stamp.nanosec), CONTROL_QOS)
    pubs = {t: client.create_publisher(cls, t, CONTROL_QOS) for t, cls in (
        ("/joint_states", JointState), ("/hop/leg_state", JointState), ("/hop/planner/tick", Header),
        ("/hop/current_cmd", Float64MultiArray), ("/hop/sim/truth", Float64MultiArray),
        ("/hop/contact_force", Float64MultiArray))}

    def spin(cond, timeout_s=10.0):
        return until(cond, timeout_s, lambda: executor.spin_once(timeout_sec=0.02))

    def send(topic, t_ns):
        stamp = time_from_ns(t_ns)
        msg = {"/joint_states": lambda: joint_state_to_msg(stamp, ["joint1", "joint2"], [0.0, 0.0], [0.0, 0.0], [0.0,
                                                                                                                 0.0]),
               "/hop/leg_state": lambda: joint_state_to_msg(stamp, ["length", "angle"], [0.5, 0.0], [0.0, 0.0], [0.0,
                                                                                                                 0.0]),
               "/hop/planner/tick": lambda: Header(stamp=stamp),
               "/hop/current_cmd": lambda: current_cmd_to_msg([0.0, 0.0], stamp),
               "/hop/sim/truth": lambda: labelled_to_msg(TRUTH_FIELDS, [0.0] * len(TRUTH_FIELDS), stamp),
               "/hop/contact_force": lambda: labelled_to_msg(("fx_n", "fz_n"), [0.0, 0.0], stamp)}[topic]()
        pubs[topic].publish(msg)

    try:
        assert spin(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()))
        ack_sub = client.get_subscriptions_info_by_topic(RECORD_ACK_TOPIC)
        assert ack_sub
        topics = list(pubs)
        for topic in topics[:-1]:
            send(topic, 2_000_000)
        spin(lambda: False, 0.3)
        assert acks == []                     # one per-step message of the step is still missing
        send(topics[-1], 2_000_000)
        assert spin(lambda: acks == [2_000_000])
    finally:
        executor.shutdown()
        rec.on_exit()
        rec.destroy_node()
        client.destroy_node()
        rclpy.shutdown(context=ctx)
