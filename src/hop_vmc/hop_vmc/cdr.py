"""The 500 Hz messages as serialized CDR bytes, without rclpy's conversion to and from Python
message objects: sensor_msgs/JointState (/joint_states, /hop/leg_state) and
std_msgs/Float64MultiArray (/hop/current_cmd, labelled arrays such as /hop/contact_force).
Publishers hand `publish()` the bytes, subscriptions with `raw=True` get them (rclpy's own paths
for serialized messages). Plain CDR (XCDR1) as rmw_fastrtps writes it:
a 4-byte encapsulation header, then the fields with each primitive aligned to its size, counted
from the end of that header. Little- and big-endian are read; written is little-endian. Pure
Python, cross-checked with rclpy.serialization both ways (tests/test_cdr.py).
"""

from __future__ import annotations

import struct
from typing import NamedTuple, Sequence

from hop_vmc.conversions import CURRENT_LABEL, STAMP_LABEL, MessageError

#: encapsulation: representation identifier (big-endian on the wire) and 2 option bytes
CDR_BE, CDR_LE = b"\x00\x00", b"\x00\x01"
_HEADER = 4


def _align(offset: int, size: int) -> int:
    return (offset + size - 1) // size * size


class _Writer:
    """Little-endian CDR into a bytearray (offsets counted from after the encapsulation)."""

    def __init__(self) -> None:
        self.buf = bytearray(CDR_LE + b"\x00\x00")

    def _pad(self, size: int) -> None:
        pos = len(self.buf) - _HEADER
        self.buf += b"\x00" * (_align(pos, size) - pos)

    def u32(self, value: int) -> int:
        self._pad(4)
        at = len(self.buf)
        self.buf += struct.pack("<I", value)
        return at

    def i32(self, value: int) -> int:
        self._pad(4)
        at = len(self.buf)
        self.buf += struct.pack("<i", value)
        return at

    def string(self, text: str) -> None:
        data = text.encode("utf-8") + b"\x00"
        self.u32(len(data))
        self.buf += data

    def doubles(self, count: int) -> int:
        """A sequence<double> of `count` zeros; the offset of its first value."""
        self.u32(count)
        if count:
            self._pad(8)
        at = len(self.buf)
        self.buf += b"\x00" * (8 * count)
        return at


class JointStateCdr:
    """A JointState with fixed names (and frame_id), serialized again for each sample: the
    stamp and the three arrays are packed into a template at their fixed offsets."""

    def __init__(self, names: Sequence[str], frame_id: str = "") -> None:
        w = _Writer()
        self._stamp_at = w.i32(0)
        w.u32(0)
        w.string(frame_id)
        w.u32(len(names))
        for name in names:
            w.string(name)
        n = len(names)
        self._at = (w.doubles(n), w.doubles(n), w.doubles(n))
        self._buf = w.buf
        self._values = struct.Struct(f"<{n}d")
        self._stamp = struct.Struct("<iI")
        self.names = tuple(names)

    def encode(self, sec: int, nanosec: int, position: Sequence[float], velocity: Sequence[float],
               effort: Sequence[float]) -> bytes:
        buf = self._buf
        self._stamp.pack_into(buf, self._stamp_at, sec, nanosec)
        pack, (p, v, e) = self._values.pack_into, self._at
        pack(buf, p, *position)
        pack(buf, v, *velocity)
        pack(buf, e, *effort)
        return bytes(buf)


class CurrentCmdCdr:
    """/hop/current_cmd (conversions.CurrentCmdOut's message) serialized again for each command:
    dim[0] `current_a` (size = stride = count), dim[1] `joint_state_stamp` (size = sec, stride =
    nanosec), data_offset 0, data = the currents."""

    def __init__(self, count: int) -> None:
        w = _Writer()
        w.u32(2)
        w.string(CURRENT_LABEL)
        w.u32(count)
        w.u32(count)
        w.string(STAMP_LABEL)
        self._stamp_at = w.u32(0)
        w.u32(0)
        w.u32(0)   # data_offset
        self._data_at = w.doubles(count)
        self._buf = w.buf
        self._values = struct.Struct(f"<{count}d")
        self._stamp = struct.Struct("<II")

    def encode(self, current_a: Sequence[float], sec: int, nanosec: int) -> bytes:
        buf = self._buf
        self._stamp.pack_into(buf, self._stamp_at, sec, nanosec)
        self._values.pack_into(buf, self._data_at, *current_a)
        return bytes(buf)


class HeaderCdr:
    """A std_msgs/Header with a fixed frame_id (or, `frame_id` None, a rosgraph_msgs/Clock: the
    stamp alone), serialized again for each stamp: the planner's tick and the sim's /clock."""

    def __init__(self, frame_id: str | None) -> None:
        w = _Writer()
        self._stamp_at = w.i32(0)
        w.u32(0)
        if frame_id is not None:
            w.string(frame_id)
        self._buf = w.buf
        self._stamp = struct.Struct("<iI")

    def encode(self, sec: int, nanosec: int) -> bytes:
        self._stamp.pack_into(self._buf, self._stamp_at, sec, nanosec)
        return bytes(self._buf)


class LabelledCdr:
    """A labelled std_msgs/Float64MultiArray (conversions.labelled_to_msg's message) serialized
    again for each sample: one dimension per label (size = stride = 1), with `stamped` a last one
    labelled `joint_state_stamp` (size = sec, stride = nanosec), data_offset 0, the values."""

    def __init__(self, labels: Sequence[str], stamped: bool = False) -> None:
        w = _Writer()
        w.u32(len(labels) + int(stamped))
        for label in labels:
            w.string(label)
            w.u32(1)
            w.u32(1)
        self._stamp_at = -1
        if stamped:
            w.string(STAMP_LABEL)
            self._stamp_at = w.u32(0)
            w.u32(0)
        w.u32(0)   # data_offset
        self._data_at = w.doubles(len(labels))
        self._buf = w.buf
        self._values = struct.Struct(f"<{len(labels)}d")
        self._stamp = struct.Struct("<II")

    def encode(self, values: Sequence[float], sec: int = 0, nanosec: int = 0) -> bytes:
        buf = self._buf
        if self._stamp_at >= 0:
            self._stamp.pack_into(buf, self._stamp_at, sec, nanosec)
        self._values.pack_into(buf, self._data_at, *values)
        return bytes(buf)


class _Reader:
    def __init__(self, raw: bytes) -> None:
        if len(raw) < _HEADER:
            raise MessageError(f"CDR message of {len(raw)} bytes, shorter than its header")
        kind = bytes(raw[:2])
        if kind == CDR_LE:
            self.end = "<"
        elif kind == CDR_BE:
            self.end = ">"
        else:
            raise MessageError(f"CDR representation 0x{kind.hex()} is not plain CDR (0x0000 or 0x0001)")
        self.raw = raw
        self.pos = 0   # from the end of the header

    def _take(self, fmt: str, size: int, count: int = 1) -> tuple:
        self.pos = _align(self.pos, size)
        at = _HEADER + self.pos
        self.pos += size * count
        if _HEADER + self.pos > len(self.raw):
            raise MessageError(f"CDR message of {len(self.raw)} bytes ends inside a field")
        return struct.unpack_from(f"{self.end}{count}{fmt}", self.raw, at)

    def u32(self) -> int:
        return self._take("I", 4)[0]

    def i32(self) -> int:
        return self._take("i", 4)[0]

    def string(self) -> str:
        n = self.u32()
        if n == 0 or _HEADER + self.pos + n > len(self.raw):
            raise MessageError("CDR string without its terminating NUL or past the message's end")
        at = _HEADER + self.pos
        self.pos += n
        return bytes(self.raw[at:at + n - 1]).decode("utf-8", errors="replace")

    def count(self, item_size: int) -> int:
        n = self.u32()
        if _HEADER + self.pos + n * item_size > len(self.raw):
            raise MessageError(f"CDR sequence of {n} items runs past the message's end")
        return n

    def doubles(self) -> tuple[float, ...]:
        n = self.count(8)
        return self._take("d", 8, n) if n else ()


class Stamp:
    """builtin_interfaces/Time's two fields."""

    __slots__ = ("sec", "nanosec")

    def __init__(self, sec: int, nanosec: int) -> None:
        self.sec, self.nanosec = sec, nanosec


class _Header:
    __slots__ = ("stamp", "frame_id")

    def __init__(self, stamp: Stamp, frame_id: str) -> None:
        self.stamp, self.frame_id = stamp, frame_id


class JointStateView:
    """A decoded JointState with the fields hop reads, named as the message's (header.stamp.sec,
    .nanosec, name, position, velocity, effort), so that conversions.joints_from_msg takes it."""

    __slots__ = ("header", "name", "position", "velocity", "effort")

    def __init__(self, header: _Header, name: tuple[str, ...], position: tuple[float, ...],
                 velocity: tuple[float, ...], effort: tuple[float, ...]) -> None:
        self.header, self.name = header, name
        self.position, self.velocity, self.effort = position, velocity, effort


def joint_state_of(sec: int, nanosec: int, names: tuple[str, ...], position: Sequence[float],
                   velocity: Sequence[float], effort: Sequence[float]) -> JointStateView:
    """A JointStateView of the given values (what the composed VMC takes from the driver)."""
    return JointStateView(_Header(Stamp(sec, nanosec), ""), names, tuple(position), tuple(velocity), tuple(effort))


def joint_state_view(raw: bytes) -> JointStateView:
    """Decodes /joint_states bytes (MessageError if they are not a JointState)."""
    return _parse_joint_state(raw)[0]


def _parse_joint_state(raw: bytes) -> tuple[JointStateView, str, int]:
    """The message, the struct format of its stamp and sequences (the frame id and names skipped),
    and where the names end."""
    r = _Reader(raw)
    sec, nanosec = r.i32(), r.u32()
    frame_id = r.string()
    name = tuple(r.string() for _ in range(r.count(5)))   # each name at least a length and its NUL
    names_end, at = _HEADER + r.pos, r.pos
    fmt = [r.end, "iI", f"{at - 8}x"]
    arrays = []
    for _ in range(3):   # position, velocity, effort: where each count and its doubles sit
        arrays.append(r.doubles())
        n = len(arrays[-1])
        count_at = _align(at, 4)
        data_at = _align(count_at + 4, 8) if n else count_at + 4
        fmt.append(f"{count_at - at}xI{data_at - count_at - 4}x{n}d")
        at = data_at + 8 * n
    return JointStateView(_Header(Stamp(sec, nanosec), frame_id), name, *arrays), "".join(fmt), names_end


class _Layout(NamedTuple):
    """Where a JointState's values sit, for the next message of the same stream."""

    size: int
    head: bytes           # the encapsulation
    prefix: bytes         # the frame id and the names, as serialized
    values: struct.Struct   # the stamp, and each sequence's count and values
    counts: tuple[int, int, int]
    frame_id: str
    name: tuple[str, ...]


class JointStateDecoder:
    """joint_state_view for a stream of joint states: the layout of the last one (encapsulation,
    frame id, names, sequence lengths) is kept, and a message with the same bytes there is read by
    one struct call; any other by the full parse, whose layout is kept then."""

    def __init__(self) -> None:
        self._layout: _Layout | None = None

    def __call__(self, raw: bytes) -> JointStateView:
        lay = self._layout
        if lay is not None and len(raw) == lay.size and raw[_HEADER + 8:_HEADER + 8 + len(lay.prefix)] == lay.prefix \
                and raw[:_HEADER] == lay.head:
            v = lay.values.unpack_from(raw, _HEADER)
            n1, n2, n3 = lay.counts
            if (v[2], v[3 + n1], v[4 + n1 + n2]) == lay.counts:
                return JointStateView(_Header(Stamp(v[0], v[1]), lay.frame_id), lay.name, v[3:3 + n1],
                                      v[4 + n1:4 + n1 + n2], v[5 + n1 + n2:5 + n1 + n2 + n3])
        msg, fmt, names_end = _parse_joint_state(raw)
        counts = (len(msg.position), len(msg.velocity), len(msg.effort))
        self._layout = _Layout(len(raw), bytes(raw[:_HEADER]), bytes(raw[_HEADER + 8:names_end]), struct.Struct(fmt),
                               counts, msg.header.frame_id, msg.name)
        return msg


def current_cmd_data(raw: bytes) -> tuple[tuple[float, ...], int | None]:
    """/hop/current_cmd bytes: (data, the stamp [ns] in a `joint_state_stamp` dimension or None)."""
    r = _Reader(raw)
    stamp = None
    for _ in range(r.count(12)):   # a dimension: label (length, NUL), size, stride
        label = r.string()
        size, stride = r.u32(), r.u32()
        if label == STAMP_LABEL and stamp is None:
            stamp = size * 1_000_000_000 + stride
    r.u32()   # data_offset
    return r.doubles(), stamp
