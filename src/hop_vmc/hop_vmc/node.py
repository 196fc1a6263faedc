"""VMC node: joint states in, motor currents out (paper eq. 11, 12 through the actuator model).

Subscribes /joint_states and /hop/vmc_target; publishes /hop/current_cmd and /hop/leg_state on
every joint state, and /diagnostics at 1 Hz. A joint state answered late (its stamp, on this
node's clock, more than a period old) is answered for the leg as it will be when the set point acts
(vmc.latency_compensation). Until a target arrives it holds the flight VMC of
robot.yaml. A target that is malformed, not finite, outside the workspace or above the gain limits
is rejected with a log and the previous one is kept. A joint state that is malformed gives zero
current. On shutdown it publishes zero currents.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from hop_vmc.actuator import ActuatorParams
from hop_vmc.cdr import CurrentCmdCdr, JointStateCdr, JointStateDecoder, JointStateView
from hop_vmc.config import RobotModel, config_path, load_parameters, vmc_limits_from_parameters
from hop_vmc.conversions import (
    CurrentCmdOut,
    MessageError,
    current_cmd_to_msg,
    joint_indices,
    joint_lists,
    labelled_from_msg,
    stamp_ns,
)
from hop_vmc.kinematics import LegGeometry
from hop_vmc.parameters import SPECS
from hop_vmc.ros_common import (
    CONTROL_QOS,
    DIAGNOSTICS_PERIOD_S,
    DIAGNOSTICS_QOS,
    ERROR,
    LATCHED_QOS,
    OK,
    WARN,
    Listened,
    declare_all,
    live_update_callback,
    node_values,
    run,
    status,
)
from hop_vmc.vmc import (
    STAMP_CLOCK_LIMIT_S,
    VMC_TARGET_FIELDS,
    VmcLimits,
    VmcTarget,
    command_lead_s,
    predicted_joints,
    validate_target,
    vmc_step_1,
)

NODE_NAME = "hop_vmc"
LOG_THROTTLE_S = 1.0
ZERO_BURST = 3  # zero-current messages sent on shutdown
LOCAL_TARGETS = 16   # a composed planner's targets whose copies on /hop/vmc_target are awaited


@dataclass(frozen=True)
class VmcNodeParams:
    joints: tuple[str, ...]
    geometry: LegGeometry
    actuator: ActuatorParams
    limits: VmcLimits
    initial: VmcTarget
    period_s: float = 0.002
    max_lead_s: float = 0.0   # 0: no latency compensation (vmc.latency_compensation false)

    @classmethod
    def from_values(cls, values: dict[str, Any]) -> "VmcNodeParams":
        model = RobotModel.from_parameters(values)
        joints = tuple(str(j) for j in values["joints"])
        if len(joints) != 2 or len(set(joints)) != 2:
            raise ValueError(f"joints must name two different joints, got {list(joints)}")
        initial = VmcTarget(values["flight_vmc.leg_length_m"], 0.0, values["flight_vmc.k_length_n_per_m"],
                            values["flight_vmc.c_length_ns_per_m"], values["vmc.angle_stiffness_nm_per_rad"],
                            values["vmc.angle_damping_nms_per_rad"])
        limits = vmc_limits_from_parameters(values)
        validate_target(initial, model.geometry, limits)
        period_s = float(values["control_period_s"])
        max_lead_s = float(values["vmc.max_command_lead_s"])
        if not (period_s > 0.0 and max_lead_s >= 0.0):
            raise ValueError(f"control_period_s must be > 0 and vmc.max_command_lead_s >= 0, "
                             f"got {period_s}, {max_lead_s}")
        return cls(joints, model.geometry, model.actuator, limits, initial, period_s,
                   max_lead_s if values["vmc.latency_compensation"] else 0.0)


#: The VMC node's parameters (hop_vmc.parameters.SPECS), robot.yaml's values where it has them
VMC_PREFIXES = ("joints", "control_period_s", "leg.", "mass.", "gravity_m_s2", "rail.", "actuator.", "vmc.",
                "vmc_limits.", "flight_vmc.")


def vmc_defaults() -> dict[str, Any]:
    return node_values(SPECS, VMC_PREFIXES, load_parameters(config_path("robot.yaml"), NODE_NAME))


class LocalTargets:
    """The targets a composed planner handed the VMC, whose copies on /hop/vmc_target are still
    to come: copies come in order, and one may be lost (a reader of depth 1), so a copy also
    passes every older target; anything else is someone else's target."""

    def __init__(self, size: int = LOCAL_TARGETS) -> None:
        self._pending: deque[tuple[float, ...]] = deque(maxlen=size)

    def handed(self, values: tuple[float, ...]) -> None:
        self._pending.append(values)

    def is_copy(self, values: tuple[float, ...]) -> bool:
        if values not in self._pending:
            return False
        while self._pending.popleft() != values:
            pass
        return True


class VmcNode(Node):
    """joint_states_topic=False: no /joint_states subscription; the driver or the sim composed
    with it calls answer() with each joint state instead (hop-composed's direct hand-off). A
    planner composed with it hands its targets to take_local_target(); their copies on
    /hop/vmc_target are then recognised when they arrive and not applied again (one could come
    after a newer target), while a target from anyone else is taken as always."""

    def __init__(self, joint_states_topic: bool = True, **kwargs: Any) -> None:
        self._params: VmcNodeParams | None = None
        self._gains: tuple[float, ...] = (0.0,) * 6   # the target in effect, VMC_TARGET_FIELDS order
        self._index: tuple[int, ...] | None = None
        self._index_names: tuple[str, ...] = ()
        self._counts = {"joint_states": 0, "saturated": 0, "bad_joint_states": 0, "rejected_targets": 0,
                        "late_answers": 0}
        self._last_counts = 0
        self._local_targets = LocalTargets()
        self._decode_joint_state = JointStateDecoder()
        super().__init__(NODE_NAME, **kwargs)
        self._values = declare_all(self, vmc_defaults(), SPECS)
        self._params = VmcNodeParams.from_values(self._values)
        self._gains = tuple(float(v) for v in self._params.initial.as_tuple())
        live_update_callback(self, self._values, self._rebuild)
        self._cmd_pub = self.create_publisher(Float64MultiArray, "/hop/current_cmd", CONTROL_QOS)
        self._leg_pub = self.create_publisher(JointState, "/hop/leg_state", CONTROL_QOS)
        self._leg_listened = Listened(self._leg_pub)
        self._cmd_listened: Listened | None = None   # publish_commands_when_listened()
        # one message each, filled again for every answer (published before the next: answer() is
        # called on one thread, the executor's or the driver's bus thread)
        self._cmd_out = CurrentCmdOut(2)
        self._cmd_cdr = CurrentCmdCdr(2)   # and published as CDR bytes (hop_vmc.cdr: 40-90 µs less a publish)
        self._leg_cdr = JointStateCdr(("leg_length", "leg_angle"))
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        # created first: when a target and a joint state are both waiting, the target is taken first
        self.create_subscription(Float64MultiArray, "/hop/vmc_target", self._on_target, LATCHED_QOS)
        if joint_states_topic:
            self.create_subscription(JointState, "/joint_states", self._on_joint_state, CONTROL_QOS, raw=True)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        self.get_logger().info(f"VMC for joints {list(self._params.joints)}, current limit "
                               f"{self._params.actuator.current_limit_a:.1f} A")

    def _rebuild(self, values: dict[str, Any]) -> None:
        self._params = VmcNodeParams.from_values(values)

    def _on_target(self, msg: Float64MultiArray) -> None:
        try:
            target = VmcTarget(**labelled_from_msg(msg, VMC_TARGET_FIELDS))
        except (MessageError, ValueError) as err:
            self._reject_target(err)
            return
        if self._local_targets.is_copy(target.as_tuple()):   # one a composed planner handed us: had
            return
        self.set_target(target)

    def take_local_target(self, target: VmcTarget) -> bool:
        """set_target() for a planner composed with this VMC, which also publishes the target."""
        taken = self.set_target(target)
        if taken:
            self._local_targets.handed(target.as_tuple())
        return taken

    @property
    def target(self) -> VmcTarget:
        """The target in effect."""
        return VmcTarget(*(float(v) for v in self._gains))

    @property
    def counts(self) -> dict[str, int]:
        """What its /diagnostics counts (joint states, rejected input, ...), now."""
        return dict(self._counts)

    def set_target(self, target: VmcTarget) -> bool:
        """Take a new target (what /hop/vmc_target carries); False, logged and counted, for one
        outside the limits (the previous one is kept)."""
        assert self._params is not None
        try:
            validate_target(target, self._params.geometry, self._params.limits)
        except ValueError as err:
            self._reject_target(err)
            return False
        self._gains = tuple(float(v) for v in target.as_tuple())
        return True

    def _age_s(self, stamp_ns: int) -> float:
        """How old a sample stamped `stamp_ns` is now. A stamp on the system's clock (the drives'
        bus times) is read against it without rclpy's clock and Time objects (20-70 µs a call on
        the 2 ms path here); any other (a simulator's time from 0) against the node's clock."""
        age_s = (time.time_ns() - stamp_ns) * 1e-9
        if 0.0 <= age_s <= STAMP_CLOCK_LIMIT_S:
            return age_s
        return (self.get_clock().now().nanoseconds - stamp_ns) * 1e-9

    def _reject_target(self, err: Exception) -> None:
        self._counts["rejected_targets"] += 1
        self.get_logger().warning(f"VMC target rejected, keeping the previous one: {err}")

    def _on_joint_state(self, raw: bytes) -> None:
        try:
            msg = self._decode_joint_state(raw)
        except MessageError as err:   # not even a joint state: no stamp to answer, nothing to command
            self._counts["joint_states"] += 1
            self._counts["bad_joint_states"] += 1
            self.get_logger().warning(f"undecodable joint state ignored: {err}", throttle_duration_sec=LOG_THROTTLE_S)
            return
        _, publish = self.answer(msg)
        publish()

    def answer(self, msg: JointState | JointStateView) -> tuple[Float64MultiArray, Callable[[], None]]:
        """The command for one joint state, and a function that publishes it (/hop/current_cmd) and
        the leg's state: the driver composed with the VMC takes the command first and has it
        published after. Safe to call from another thread than the executor's (the driver's bus
        thread), from one thread at a time: it reads the target as one reference and changes
        nothing but counters, its cache of the joints' indices and the two messages it fills again
        for each answer (published before the next answer)."""
        params = self._params
        assert params is not None
        self._counts["joint_states"] += 1
        try:
            names = tuple(msg.name)
            if names != self._index_names:
                self._index, self._index_names = joint_indices(names, params.joints), names
            q, qd = joint_lists(msg, self._index)
        except MessageError as err:
            self._counts["bad_joint_states"] += 1
            zero = current_cmd_to_msg([0.0, 0.0], msg.header.stamp)
            why = str(err)   # `err` is gone after the except block

            def publish_zero() -> None:
                self._cmd_pub.publish(zero)
                self.get_logger().warning(f"bad joint state, commanding zero current: {why}",
                                          throttle_duration_sec=LOG_THROTTLE_S)
            return zero, publish_zero
        if params.max_lead_s > 0.0:   # a late answer: the leg as it will be when the set point acts
            age_s = self._age_s(stamp_ns(msg.header.stamp))
            lead_s = command_lead_s(age_s, params.period_s, params.max_lead_s)
            if lead_s > 0.0:
                self._counts["late_answers"] += 1
                q = [float(v) for v in predicted_joints(q, qd, lead_s)]
        out = vmc_step_1(params.geometry, params.actuator, q[0], q[1], qd[0], qd[1], self._gains)
        if out.saturated[0] or out.saturated[1]:
            self._counts["saturated"] += 1
        stamp = msg.header.stamp
        sec, nanosec = stamp.sec, stamp.nanosec
        command = self._cmd_out.fill(out.current_a, sec, nanosec)

        def publish() -> None:
            if self._cmd_listened is None or self._cmd_listened():
                self._cmd_pub.publish(self._cmd_cdr.encode(out.current_a, sec, nanosec))
            if self._leg_listened():   # an observation topic: no work when nobody listens
                self._leg_pub.publish(self._leg_cdr.encode(
                    sec, nanosec, (out.leg.length_m, out.leg.angle_rad),
                    (out.leg.length_rate_m_s, out.leg.angle_rate_rad_s), (out.force_length_n, out.torque_angle_nm)))
        return command, publish

    def publish_commands_when_listened(self) -> None:
        """For the driver composed with us, which takes each command by the call: /hop/current_cmd
        is then for the processes outside (a recorder, a viewer) and goes out only while one
        listens, as the observation topics do (the zero currents at shutdown always go out)."""
        self._cmd_listened = Listened(self._cmd_pub)

    def _publish_diagnostics(self) -> None:
        c = self._counts
        rate = (c["joint_states"] - self._last_counts) / DIAGNOSTICS_PERIOD_S
        self._last_counts = c["joint_states"]
        level, message = OK, "ok"
        if c["bad_joint_states"] or c["rejected_targets"]:
            level, message = WARN, "bad input rejected"
        if rate == 0.0:
            level, message = ERROR if c["joint_states"] else WARN, "no joint states"
        values = {"joint_state_rate_hz": f"{rate:.1f}", **c, "target": list(np.round(self._gains, 4))}
        self._diag_pub.publish(status(self, level, message, values))

    def on_exit(self) -> None:
        """Leave the motors without torque: zero currents, a few times (the link is reliable)."""
        for _ in range(ZERO_BURST):
            self._cmd_pub.publish(current_cmd_to_msg([0.0, 0.0], None))
        self.get_logger().info("shutdown: zero currents published")


def main(args: list[str] | None = None) -> int:
    return run(VmcNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
