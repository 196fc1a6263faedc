"""Conversions between ROS messages and the core's numbers. Message types only, no rclpy.

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

import math
from array import array
from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

CURRENT_LABEL = "current_a"
STAMP_LABEL = "joint_state_stamp"


class MessageError(ValueError):
    """A message that cannot be used (wrong length, missing joint, NaN)."""


def stamp_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def time_from_ns(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def joint_indices(msg_names: Sequence[str], joints: Sequence[str]) -> tuple[int, ...]:
    try:
        return tuple(list(msg_names).index(j) for j in joints)
    except ValueError as err:
        raise MessageError(f"joint state lacks one of the joints {list(joints)} (has {list(msg_names)})") from err


def joints_from_msg(msg: JointState, index: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Joint positions [rad] and velocities [rad/s] at `index`; MessageError if any is missing or
    not finite."""
    q, qd = joint_lists(msg, index)
    return np.array(q), np.array(qd)


def joint_lists(msg: JointState, index: Sequence[int]) -> tuple[list[float], list[float]]:
    """joints_from_msg as lists of floats (the 2 ms path: numpy's per-call cost on two values)."""
    if len(msg.velocity) != len(msg.position) or max(index) >= len(msg.position):
        raise MessageError(f"joint state has {len(msg.position)} positions and {len(msg.velocity)} velocities")
    q = [float(msg.position[i]) for i in index]
    qd = [float(msg.velocity[i]) for i in index]
    if not (all(map(math.isfinite, q)) and all(map(math.isfinite, qd))):
        raise MessageError("joint state holds NaN or inf")
    return q, qd


def joint_state_to_msg(stamp: Time, names: Sequence[str], q: Sequence[float], qd: Sequence[float],
                       effort: Sequence[float]) -> JointState:
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(names)
    # array('d') is the generated setters' fast path (a list is checked element by element)
    msg.position = array("d", map(float, q))
    msg.velocity = array("d", map(float, qd))
    msg.effort = array("d", map(float, effort))
    return msg


class CurrentCmdOut:
    """One /hop/current_cmd message filled again for every command (rclpy serialises it inside
    publish(), so it can be filled again once published): the currents and the stamp of the
    joint state answered. Publish what `fill` returns before the next `fill`."""

    def __init__(self, count: int) -> None:
        self.msg = Float64MultiArray()
        self._stamp = MultiArrayDimension(label=STAMP_LABEL, size=0, stride=0)
        self.msg.layout.dim = [MultiArrayDimension(label=CURRENT_LABEL, size=count, stride=count), self._stamp]

    def fill(self, current_a: Sequence[float], sec: int, nanosec: int) -> Float64MultiArray:
        self._stamp.size, self._stamp.stride = sec, nanosec
        self.msg.data = array("d", [float(c) for c in current_a])
        return self.msg


def current_cmd_to_msg(current_a: Sequence[float], stamp: Time | None) -> Float64MultiArray:
    msg = Float64MultiArray()
    dims = [MultiArrayDimension(label=CURRENT_LABEL, size=len(current_a), stride=len(current_a))]
    if stamp is not None:
        dims.append(MultiArrayDimension(label=STAMP_LABEL, size=int(stamp.sec), stride=int(stamp.nanosec)))
    msg.layout.dim = dims
    msg.data = array("d", map(float, current_a))
    return msg


def current_cmd_from_msg(msg: Float64MultiArray, count: int) -> tuple[np.ndarray, int | None]:
    """Currents [A] and the stamp [ns] of the joint state they answer (None if not given)."""
    if len(msg.data) != count:
        raise MessageError(f"current command has {len(msg.data)} values for {count} joints")
    current = np.asarray(msg.data, dtype=float)
    if not np.all(np.isfinite(current)):
        raise MessageError("current command holds NaN or inf")
    return current, command_stamp_ns(msg)


def command_stamp_ns(msg: Float64MultiArray) -> int | None:
    """The stamp [ns] of the joint state a current command answers (None if it carries none)."""
    for dim in msg.layout.dim:
        if dim.label == STAMP_LABEL:
            return int(dim.size) * 1_000_000_000 + int(dim.stride)
    return None


def labelled_to_msg(labels: Sequence[str], values: Sequence[float], stamp: Time | None = None) -> Float64MultiArray:
    """A labelled array; with `stamp`, a last dimension labelled joint_state_stamp carries it."""
    if len(labels) != len(values):
        raise ValueError(f"{len(labels)} labels for {len(values)} values")
    msg = Float64MultiArray()
    key = tuple(labels)
    dims = _LABELLED_DIMS.get(key)
    if dims is None:
        dims = _LABELLED_DIMS[key] = tuple(MultiArrayDimension(label=label, size=1, stride=1) for label in labels)
    msg.layout.dim = list(dims)   # the dimension messages are shared between messages and never changed
    if stamp is not None:
        msg.layout.dim.append(MultiArrayDimension(label=STAMP_LABEL, size=int(stamp.sec), stride=int(stamp.nanosec)))
    msg.data = array("d", map(float, values))
    return msg


_LABELLED_DIMS: dict[tuple[str, ...], tuple[MultiArrayDimension, ...]] = {}


def labelled_from_msg(msg: Float64MultiArray, labels: Sequence[str], added: int = 0) -> dict[str, float]:
    """Values by label; MessageError if the length is wrong, or if labels are given and differ.
    `added`: the last this many labels came later (a message recorded before them lacks them: NaN)."""
    missing = len(labels) - len(msg.data)
    if not 0 <= missing <= added:
        raise MessageError(f"expected {len(labels)} values {list(labels)}, got {len(msg.data)}")
    given = [d.label for d in msg.layout.dim]
    if given and given[-1] == STAMP_LABEL:
        given = given[:-1]
    if given and given != list(labels[:len(labels) - missing]):
        raise MessageError(f"expected labels {list(labels)}, got {given}")
    values = dict(zip(labels, (float(v) for v in msg.data)))
    return values | {label: math.nan for label in labels[len(labels) - missing:]}


def finite(values: Sequence[float]) -> bool:
    return all(math.isfinite(v) for v in values)
