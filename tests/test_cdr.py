"""hop_vmc.cdr against rclpy's own serialization (and rosbags' CDR reader): rclpy reads our bytes
as the message, we read rclpy's as it wrote them, both byte orders read, bad bytes a MessageError."""

from __future__ import annotations

import math
import struct

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from hop_vmc.cdr import (
    CurrentCmdCdr,
    HeaderCdr,
    JointStateCdr,
    JointStateDecoder,
    LabelledCdr,
    current_cmd_data,
    joint_state_view,
)
from hop_vmc.conversions import (
    MessageError,
    command_stamp_ns,
    current_cmd_to_msg,
    joint_state_to_msg,
    joints_from_msg,
    labelled_from_msg,
    labelled_to_msg,
    time_from_ns,
)


@pytest.mark.parametrize("names", [("hip", "knee"), ("a",), ("joint_one", "j2", "third_joint")])
def test_joint_state_bytes_read_as_rclpys(names):
    enc = JointStateCdr(names)
    n = len(names)
    for k, (sec, nsec) in enumerate([(0, 0), (12, 999_999_999), (-3, 5), (2**31 - 1, 1)]):
        q = [0.1 * (k + i) - 1.0 for i in range(n)]
        qd = [-2.5 * (i + 1) + k for i in range(n)]
        tau = [math.pi * i for i in range(n)]
        msg = joint_state_to_msg(time_from_ns(0), names, q, qd, tau)
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
        raw = enc.encode(sec, nsec, q, qd, tau)
        theirs = serialize_message(msg)   # their padding bytes are whatever was in memory
        assert len(raw) == len(theirs) and deserialize_message(raw, JointState) == msg
        view = joint_state_view(theirs)
        assert (view.header.stamp.sec, view.header.stamp.nanosec) == (sec, nsec) and view.name == names
        assert (view.position, view.velocity, view.effort) == (tuple(q), tuple(qd), tuple(tau))


def test_joint_state_decodes_what_rclpy_wrote():
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1734, 123_456_789
    msg.header.frame_id = "base"
    msg.name = ["hip", "knee", "x"]
    msg.position = [0.5, -1.25, 3.0]
    msg.velocity = [0.0, 7.5, -1e-9]
    msg.effort = []   # empty sequences, as a driver without torque might send
    view = joint_state_view(serialize_message(msg))
    assert (view.header.stamp.sec, view.header.stamp.nanosec, view.header.frame_id) == (1734, 123_456_789, "base")
    assert view.name == ("hip", "knee", "x")
    assert view.position == (0.5, -1.25, 3.0) and view.velocity == (0.0, 7.5, -1e-9) and view.effort == ()
    q, qd = joints_from_msg(view, (1, 0))   # the node's own check takes the view as a message
    assert list(q) == [-1.25, 0.5] and list(qd) == [7.5, 0.0]


@pytest.mark.parametrize("stamped", [False, True])
def test_labelled_array_bytes_read_as_rclpys(stamped):
    """/hop/contact_force and /hop/sim/truth as CDR bytes: rclpy reads them as labelled_to_msg's
    message, NaN and all, with and without the stamp dimension."""
    labels = ("fx_n", "fz_n", "fz_raw_n", "link_scale")
    enc = LabelledCdr(labels, stamped=stamped)
    for values, (sec, nsec) in [((1.0, -2.5, math.nan, 0.75), (1_797_000_000, 999_999_999)),
                                ((0.0, 3e5, -1e-9, 1.0), (0, 1))]:
        theirs = labelled_to_msg(labels, values, time_from_ns(sec * 1_000_000_000 + nsec) if stamped else None)
        ours = deserialize_message(enc.encode(values, sec, nsec), Float64MultiArray)
        assert [(d.label, d.size, d.stride) for d in ours.layout.dim] == \
            [(d.label, d.size, d.stride) for d in theirs.layout.dim]
        assert ours.layout.data_offset == 0 and len(serialize_message(theirs)) == len(enc.encode(values, sec, nsec))
        read = labelled_from_msg(ours, labels)
        assert [read[k] for k in labels] == pytest.approx(list(values), nan_ok=True)
        assert (command_stamp_ns(ours) == sec * 1_000_000_000 + nsec) if stamped else command_stamp_ns(ours) is None


def test_header_and_clock_bytes_read_as_rclpys():
    """The planner's tick (std_msgs/Header with its frame id) and the sim's /clock
    (rosgraph_msgs/Clock) as CDR bytes: rclpy reads them as the messages it would have built."""
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Header

    tick, clock = HeaderCdr("hop_planner"), HeaderCdr(None)
    for sec, nsec in [(0, 0), (1_797_000_000, 999_999_999), (-3, 5)]:
        header = Header(frame_id="hop_planner")
        header.stamp.sec, header.stamp.nanosec = sec, nsec
        assert deserialize_message(tick.encode(sec, nsec), Header) == header
        assert len(tick.encode(sec, nsec)) == len(serialize_message(header))
        theirs = Clock()
        theirs.clock.sec, theirs.clock.nanosec = sec, nsec
        assert deserialize_message(clock.encode(sec, nsec), Clock) == theirs
        assert clock.encode(sec, nsec) == serialize_message(theirs)   # no padding to differ in


def _fields(view):
    return (view.header.stamp.sec, view.header.stamp.nanosec, view.header.frame_id, view.name, view.position,
            view.velocity, view.effort)


def test_a_stream_decoder_reads_every_layout_as_the_full_parse_does():
    """JointStateDecoder keeps the last message's layout and reads one of the same layout by one
    struct call: a stream whose names, frame id, sequence lengths or byte order change in between
    (messages of the same length among them) is read as joint_state_view reads each message."""
    stream = []
    for k, (frame, names, n_q, n_qd, n_tau) in enumerate(
            [("", ("joint1", "joint2"), 2, 2, 2), ("", ("joint1", "joint2"), 2, 2, 2),
             ("", ("joint2", "joint1"), 2, 2, 2),     # the same length, other names
             ("", ("joint1", "joint2"), 2, 2, 0), ("", ("joint1", "joint2"), 2, 2, 0),   # no efforts
             ("", ("joint1", "joint2"), 2, 0, 4),     # the same length, other sequence lengths
             ("base", ("joint1", "joint2"), 2, 2, 2), ("", ("joint1", "joint2"), 2, 2, 2)]):
        msg = JointState(name=list(names), position=[0.1 * k + i for i in range(n_q)],
                         velocity=[-0.5 * k - i for i in range(n_qd)], effort=[3.0 * k + i for i in range(n_tau)])
        msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = k, 1000 * k + 7, frame
        stream.append(serialize_message(msg))
    le = stream[0]
    stream.append(le[:1] + b"\x00" + le[2:4] + struct.pack(">iI", *struct.unpack_from("<iI", le, 4))
                  + _big_endian_rest(le))
    decode = JointStateDecoder()
    for raw in stream + stream[:2]:
        assert _fields(decode(raw)) == _fields(joint_state_view(raw))
    with pytest.raises(MessageError):
        decode(stream[0][:-3])


def _big_endian_rest(le: bytes) -> bytes:
    """The JointState of `le` (names joint1, joint2, three sequences of 2) after its stamp, big-endian."""
    view = joint_state_view(le)
    out = struct.pack(">I", 1) + b"\x00"   # frame_id "" (its NUL)
    out += b"\x00" * 3 + struct.pack(">I", 2)
    for n in view.name:
        b = n.encode() + b"\x00"
        out += b"\x00" * (-(len(out) + 8) % 4) + struct.pack(">I", len(b)) + b
    for seq in (view.position, view.velocity, view.effort):
        out += b"\x00" * (-(len(out) + 8) % 4) + struct.pack(">I", len(seq))
        out += b"\x00" * (-(len(out) + 8) % 8) + struct.pack(f">{len(seq)}d", *seq)
    return out


def test_current_command_bytes_read_as_rclpys_both_ways():
    enc = CurrentCmdCdr(2)
    for current, ns in [([1.5, -2.25], 3_000_000_007), ([0.0, 0.0], 0), ([-37.0, 12.0], 99 * 10**9 + 5)]:
        msg = current_cmd_to_msg(current, time_from_ns(ns))
        raw = enc.encode(current, ns // 10**9, ns % 10**9)
        theirs = serialize_message(msg)
        assert len(raw) == len(theirs) and deserialize_message(raw, Float64MultiArray) == msg
        assert current_cmd_data(theirs) == current_cmd_data(raw) == (tuple(current), ns)
        assert command_stamp_ns(deserialize_message(raw, Float64MultiArray)) == ns
    plain = Float64MultiArray()   # a reader that only looks at data (ForwardCommandController's convention)
    plain.data = [4.0, 5.0, 6.0]
    assert current_cmd_data(serialize_message(plain)) == ((4.0, 5.0, 6.0), None)


def _big_endian_joint_state() -> bytes:
    """A JointState in big-endian CDR (an encapsulation other DDS vendors may write), built by hand."""
    body = struct.pack(">iI", 7, 8) + struct.pack(">I", 1) + b"\x00"   # stamp, frame_id ""
    body += b"\x00" * 3 + struct.pack(">I", 1) + struct.pack(">I", 2) + b"j\x00"   # name = ["j"]
    body += b"\x00" * 2 + struct.pack(">I", 1) + struct.pack(">d", 0.25)   # position (at 32: aligned)
    body += struct.pack(">I", 1) + b"\x00" * 4 + struct.pack(">d", -0.5)   # velocity
    body += struct.pack(">I", 0)   # effort
    return b"\x00\x00\x00\x00" + body


def test_big_endian_is_read():
    view = joint_state_view(_big_endian_joint_state())
    assert (view.header.stamp.sec, view.header.stamp.nanosec, view.name) == (7, 8, ("j",))
    assert view.position == (0.25,) and view.velocity == (-0.5,) and view.effort == ()


def test_rosbags_reads_the_bytes_as_rclpy_does():
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    raw = JointStateCdr(("hip", "knee")).encode(5, 6, [1.0, 2.0], [3.0, 4.0], [5.0, 6.0])
    msg = store.deserialize_cdr(raw, "sensor_msgs/msg/JointState")
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, list(msg.name)) == (5, 6, ["hip", "knee"])
    assert list(msg.position) == [1.0, 2.0] and list(msg.velocity) == [3.0, 4.0] and list(msg.effort) == [5.0, 6.0]
    cmd = store.deserialize_cdr(CurrentCmdCdr(2).encode([1.0, -1.0], 3, 4), "std_msgs/msg/Float64MultiArray")
    assert [d.label for d in cmd.layout.dim] == ["current_a", "joint_state_stamp"] and list(cmd.data) == [1.0, -1.0]


@pytest.mark.parametrize("cut", [0, 3, 9, 20, 40, -9, -1])
def test_cut_or_foreign_bytes_are_a_message_error(cut):
    raw = JointStateCdr(("hip", "knee")).encode(1, 2, [1.0, 2.0], [3.0, 4.0], [5.0, 6.0])
    with pytest.raises(MessageError):
        joint_state_view(raw[:cut])
    with pytest.raises(MessageError):
        current_cmd_data(CurrentCmdCdr(2).encode([1.0, 2.0], 1, 2)[:cut])


def test_an_unknown_encapsulation_is_a_message_error():
    raw = bytearray(JointStateCdr(("hip",)).encode(1, 2, [1.0], [3.0], [5.0]))
    raw[1] = 0x03   # PL_CDR_LE: parameter lists, not plain CDR
    with pytest.raises(MessageError, match="not plain CDR"):
        joint_state_view(bytes(raw))
    with pytest.raises(MessageError):
        joint_state_view(b"\x00\x01\x00\x00" + struct.pack("<iII", 0, 0, 10**6))   # frame_id of a million bytes
