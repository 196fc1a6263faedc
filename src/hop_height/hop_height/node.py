"""Planner node: the hopping state machine and the stiffness solver (paper 4.2, 4.3).

Subscribes /joint_states (a hop's peak current from their effort, not /hop/current_cmd: one
500 Hz topic), /hop/target_height and /hop/target_speed (forward.enabled); publishes
/hop/vmc_target and /hop/phase (transient local) on every change, /hop/summit_height and
/hop/hop_report once per hop, /diagnostics at 1 Hz, and,
for a lockstep simulator, /hop/planner/tick (std_msgs/Header with the stamp of each joint state
it has handled), and /hop/leg_markers (visualization_msgs/MarkerArray in frame `world`, the leg
to look at, at markers.rate_hz) only while someone subscribes.
A target that is not finite or out of range is rejected with a log, the previous one kept.
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Float64, Float64MultiArray, Header, String
from visualization_msgs.msg import Marker, MarkerArray

from hop_height.contact import CONTACT_FORCE_FIELDS, ContactForce, ContactParams, ForceEstimate, estimate_step
from hop_height.height_map import HeightMap, load_height_map
from hop_height.leg_markers import FRAME_ID, Shape, leg_shapes
from hop_height.leg_view import STANCE_PHASES, TrunkTracker, leg_measures_at, view_params
from hop_height.parameters import SPECS as HEIGHT_SPECS
from hop_height.planner import PlannerOutput, PlannerState, planner_step, stop_planning
from hop_height.planner_params import (
    PlannerParams,
    TargetRejected,
    check_speed_target,
    check_target,
    planner_params_from_parameters,
)
from hop_height.report import HOP_REPORT_FIELDS
from hop_height.sample import current_abs_max_a, sample_from_joints
from hop_height.state_machine import Phase
from hop_vmc.cdr import HeaderCdr, JointStateDecoder, JointStateView, LabelledCdr
from hop_vmc.config import RobotModel, config_path, load_parameters
from hop_vmc.conversions import MessageError, joint_indices, joints_from_msg, labelled_to_msg, stamp_ns, time_from_ns
from hop_vmc.kinematics import LegGeometry
from hop_vmc.parameters import SPECS as VMC_SPECS
from hop_vmc.realtime import take_rt_priority
from hop_vmc.ros_common import (
    CONTROL_QOS,
    DIAGNOSTICS_PERIOD_S,
    DIAGNOSTICS_QOS,
    ERROR,
    ERROR_LEVEL,
    LATCHED_QOS,
    OK,
    REPORT_QOS,
    SAMPLE_QUEUE_QOS,
    SAMPLE_STREAM_QOS,
    SETPOINT_QOS,
    WARN,
    Listened,
    declare_all,
    live_update_callback,
    node_values,
    run,
    status,
)
from hop_vmc.vmc import VMC_TARGET_FIELDS, VmcTarget

NODE_NAME = "hop_planner"
DRIVER_NODE = "hop_driver"          # whose latched fault (/diagnostics, level ERROR) ends the run
LOG_THROTTLE_S = 1.0
MARKER_TYPES = {"cube": Marker.CUBE, "sphere": Marker.SPHERE, "cylinder": Marker.CYLINDER,
                "line_list": Marker.LINE_LIST, "line_strip": Marker.LINE_STRIP, "text": Marker.TEXT_VIEW_FACING}


def markers_to_msg(shapes: list[Shape], stamp: Any) -> MarkerArray:
    """leg_markers.Shape -> visualization_msgs/MarkerArray (ADD, same ns/id each time: updated in place)."""
    out = MarkerArray()
    for s in shapes:
        m = Marker()
        m.header.stamp = stamp
        m.header.frame_id = FRAME_ID
        m.ns, m.id, m.type, m.action = s.ns, s.id, MARKER_TYPES[s.kind], Marker.ADD
        m.pose.position.x, m.pose.position.y, m.pose.position.z = s.position
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = s.scale
        m.color = ColorRGBA(r=s.rgba[0], g=s.rgba[1], b=s.rgba[2], a=s.rgba[3])
        m.points = [Point(x=p[0], y=p[1], z=p[2]) for p in s.points]
        m.text = s.text
        m.frame_locked = True
        out.markers.append(m)
    return out


#: The planner's parameters: the robot model and the VMC's set points (hop_vmc.parameters) and its
#: own (hop_height.parameters) but the recorder's; robot.yaml's values where it has them
PLANNER_SPECS = {**VMC_SPECS, **HEIGHT_SPECS}
PLANNER_PREFIXES = ("joints", "control_period_s", "leg.", "mass.", "links.", "gravity_m_s2", "rail.", "actuator.",
                    "vmc.", "flight_vmc.", "takeoff_vmc.", "contact.", "markers.", "state_machine.", "summit.",
                    "planner.", "forward.")


def planner_defaults() -> dict[str, Any]:
    return node_values(PLANNER_SPECS, PLANNER_PREFIXES, load_parameters(config_path("robot.yaml"), NODE_NAME))


class PlannerNode(Node):
    """samples_topic=False: no /joint_states subscription; the sim composed with it hands each
    joint state to take_sample() (hop-composed's direct hand-off), and use_local_vmc() hands each
    new VMC target straight to the VMC."""

    def __init__(self, samples_topic: bool = True, **kwargs: Any) -> None:
        self._local_vmc: Callable[[VmcTarget], Any] | None = None
        self._params: PlannerParams | None = None
        self._geometry: LegGeometry | None = None
        self._joints: tuple[str, ...] = ()
        self._index: tuple[int, ...] | None = None
        self._index_names: tuple[str, ...] = ()
        self._state = PlannerState()
        self._counts = {"joint_states": 0, "hops": 0, "rejected_targets": 0, "bad_joint_states": 0, "notes": 0,
                        "stale_joint_states": 0}
        self._last_t_s = -math.inf   # the stamp of the last joint state used [s]
        self._decode_joint_state = JointStateDecoder()
        self._force_cdr = LabelledCdr(CONTACT_FORCE_FIELDS, stamped=True)   # /hop/contact_force as CDR bytes
        self._tick_cdr = HeaderCdr(NODE_NAME)                               # and /hop/planner/tick
        self._last_force = ContactForce()   # its contact force estimate
        self._last = {"summit_m": math.nan, "error_m": math.nan, "k_n_per_m": math.nan, "note": ""}
        self._height_map: HeightMap | None = None
        self._model: RobotModel | None = None
        self._contact = ContactParams()
        self._use_force = True
        self._force = ForceEstimate()
        self._tracker: TrunkTracker | None = None   # the leg's picture, while /hop/leg_markers is listened to
        self._marker_period_s = 0.0
        self._next_marker_s = -math.inf
        super().__init__(NODE_NAME, **kwargs)
        self._values = declare_all(self, planner_defaults(), PLANNER_SPECS)
        map_file = str(self._values["planner.height_map_file"]) or str(config_path("height_map.yaml"))
        self._height_map = load_height_map(Path(map_file))
        self._rebuild(self._values)
        assert self._params is not None
        self._state = PlannerState(target_m=check_target(self._params, float(self._values["planner.initial_target_m"])))
        live_update_callback(self, self._values, self._rebuild)
        self._target_pub = self.create_publisher(Float64MultiArray, "/hop/vmc_target", LATCHED_QOS)
        self._phase_pub = self.create_publisher(String, "/hop/phase", LATCHED_QOS)
        self._summit_pub = self.create_publisher(Float64, "/hop/summit_height", SETPOINT_QOS)
        self._report_pub = self.create_publisher(Float64MultiArray, "/hop/hop_report", REPORT_QOS)
        self._force_pub = self.create_publisher(Float64MultiArray, "/hop/contact_force", CONTROL_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self._marker_pub = self.create_publisher(MarkerArray, "/hop/leg_markers", SETPOINT_QOS)
        self._force_listened, self._marker_listened = Listened(self._force_pub), Listened(self._marker_pub)
        self._tick_pub = (self.create_publisher(Header, "/hop/planner/tick", CONTROL_QOS)
                          if self._values["planner.publish_tick"] else None)
        self.create_subscription(Float64, "/hop/target_height", self._on_target, SETPOINT_QOS)
        self.create_subscription(Float64, "/hop/target_speed", self._on_target_speed, SETPOINT_QOS)
        # the 500 Hz topic taken as its CDR bytes (hop_vmc.cdr): rclpy's conversion to message
        # objects cost ~100 µs a message here
        if samples_topic:
            # a queue, not the latest sample only: the planner works in the samples' own time, so a
            # backlog after a stall is caught up on, while an overwritten sample is a hole in the
            # force estimate and the liftoff's dating. Reliable only in lockstep (the sim waits for
            # each answer); else best effort: a reliable reader costs the driver acknowledgements
            qos = SAMPLE_QUEUE_QOS if self._values["planner.publish_tick"] else SAMPLE_STREAM_QOS
            self.create_subscription(JointState, "/joint_states", self._on_joint_state, qos, raw=True)
        # the run ends when the driver latches a fault: no more planning on a leg without motors
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, DIAGNOSTICS_QOS)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        self.get_logger().info(
            f"height map {self._params.height_map.form} from {map_file} (eq. 17 fits it to R^2 = "
            f"{self._height_map.r_squared:.5f}); targets "
            f"{self._params.min_target_m:.3f}-{self._params.max_target_m:.3f} m; initial {self._state.target_m:.3f} m")

    def _rebuild(self, values: dict[str, Any]) -> None:
        assert self._height_map is not None
        params = planner_params_from_parameters(values, self._height_map)
        joints = tuple(str(j) for j in values["joints"])
        if len(joints) != 2:
            raise ValueError(f"joints must name two joints, got {list(joints)}")
        self._params, self._joints = params, joints
        self._model = RobotModel.from_parameters(values)
        self._geometry = self._model.geometry
        self._contact = ContactParams(float(values["contact.filter_hz"]))
        self._use_force = bool(values["contact.estimate"])
        self._view = view_params(values, self._model)
        self._marker_period_s = 1.0 / float(values["markers.rate_hz"])
        self._tracker = None

    def _on_target(self, msg: Float64) -> None:
        assert self._params is not None
        try:
            target = check_target(self._params, float(msg.data))
        except TargetRejected as err:
            self._counts["rejected_targets"] += 1
            self.get_logger().warning(f"{err}; keeping {self._state.target_m:.3f} m")
            return
        self._state = replace(self._state, target_m=target)
        self.get_logger().info(f"target summit height {target:.3f} m")

    def _on_target_speed(self, msg: Float64) -> None:
        assert self._params is not None
        try:
            target = check_speed_target(self._params, float(msg.data))
        except TargetRejected as err:
            self._counts["rejected_targets"] += 1
            self.get_logger().warning(f"{err}; keeping {self._state.stride.target_m_s:.2f} m/s")
            return
        self._state = replace(self._state, stride=self._state.stride._replace(target_m_s=target))
        self.get_logger().info(f"target forward speed {target:.2f} m/s")

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name.endswith(DRIVER_NODE) and st.level == ERROR_LEVEL:
                self._stop(f"the driver latched a fault: {st.message}")

    def _stop(self, reason: str) -> None:
        if self._state.machine.phase is Phase.STOPPED:
            return
        t_s = self._last_t_s if math.isfinite(self._last_t_s) else self.get_clock().now().nanoseconds * 1e-9
        self._state = stop_planning(self._state, t_s, reason)
        self._phase_pub.publish(String(data=Phase.STOPPED.value))
        self._log_stopped(t_s)

    def _log_stopped(self, t_s: float) -> None:
        self.get_logger().error(f"planning stopped at t = {t_s:.3f} s: {self._state.stopped_reason}")

    @property
    def state(self) -> PlannerState:
        """The planner's state (frozen: the target, the phase, the hop under way)."""
        return self._state

    @property
    def counts(self) -> dict[str, int]:
        """What its /diagnostics counts (joint states, hops, rejected input, ...), now."""
        return dict(self._counts)

    @property
    def drawing(self) -> bool:
        """Whether the leg's picture is being built (only while /hop/leg_markers is listened to)."""
        return self._tracker is not None

    def markers_listened(self) -> bool:
        """Whether /hop/leg_markers has readers, as the planner sees it now (asked every 0.25 s)."""
        return self._marker_listened()

    def use_local_vmc(self, set_target: Callable[[VmcTarget], Any]) -> None:
        """Composed: each new VMC target also goes to set_target (the VMC's) by a function call."""
        self._local_vmc = set_target

    def take_sample(self, msg: JointStateView) -> None:
        """Composed: one joint state, as /joint_states carries it."""
        self._on_joint_state(msg)

    def _on_joint_state(self, raw: bytes | JointStateView) -> None:
        """decode -> estimate the ground force -> plan -> publish."""
        params, geometry = self._params, self._geometry
        assert params is not None and geometry is not None
        self._counts["joint_states"] += 1
        decoded = self._decode(raw)
        if decoded is None:
            return
        msg, t_s, q, qd = decoded
        assert self._model is not None and self._index is not None
        effort = [msg.effort[i] for i in self._index] if len(msg.effort) == len(msg.position) else []
        force, links_raw_n = self._estimate_force(t_s, q, qd, effort)
        self._publish_force(force, msg)
        sample = sample_from_joints(geometry, q, qd, t_s, current_abs_max_a(self._model.actuator, effort, qd),
                                    force.fz_n, force.fz_raw_n, links_raw_n)
        self._state, out = planner_step(params, self._state, sample)
        self._publish_plan(out, t_s)
        self._publish_markers(t_s, q, qd, msg)
        self._tick(msg)

    def _decode(self, raw: bytes | JointStateView) -> tuple[JointStateView, float, np.ndarray, np.ndarray] | None:
        """The joint state (CDR bytes, or decoded by the sim composed with us), its stamp [s] and
        the joints in our order; None (counted, logged, the per-step outputs still answered) for a
        bad or a stale one."""
        try:
            msg = raw if isinstance(raw, JointStateView) else self._decode_joint_state(raw)
        except MessageError as err:
            self._counts["bad_joint_states"] += 1
            self.get_logger().warning(f"bad joint state ignored: {err}", throttle_duration_sec=LOG_THROTTLE_S)
            return None
        try:
            names = msg.name
            if names != self._index_names:
                self._index, self._index_names = joint_indices(names, self._joints), names
            q, qd = joints_from_msg(msg, self._index)
        except MessageError as err:
            self._counts["bad_joint_states"] += 1
            self.get_logger().warning(f"bad joint state ignored: {err}", throttle_duration_sec=LOG_THROTTLE_S)
            self._tick(msg)
            return None
        t_s = stamp_ns(msg.header.stamp) * 1e-9
        if t_s <= self._last_t_s:
            # not newer than the last (the sim offering its first state again, a driver's repeat):
            # nothing new for the state machine, and no time to differentiate over; the per-step
            # outputs still answer it (a lockstep recorder waits for them)
            self._counts["stale_joint_states"] += 1
            self._publish_force(self._last_force, msg)
            self._tick(msg)
            return None
        self._last_t_s = t_s
        return msg, t_s, q, qd

    def _estimate_force(self, t_s: float, q: np.ndarray, qd: np.ndarray,
                        effort: list[float]) -> tuple[ContactForce, float]:
        """The toe's ground force from a joint state and the effort it reports (contact.py; `effort`
        in our joints' order, empty: none), and the links' part of the unfiltered value; NaN
        without efforts."""
        force_n = force_raw_n = links_raw_n = math.nan
        scale = self._state.link_scale
        if self._use_force and effort:
            tau = np.array(effort)
            self._force = estimate_step(self._model, self._contact, self._force, t_s, q, qd, tau, scale)
            force_n = self._force.fz_n if self._force.valid else math.nan
            force_raw_n, links_raw_n = self._force.fz_raw_n, self._force.fz_links_raw_n
        self._last_force = ContactForce(self._force.fx_n if self._use_force else math.nan, force_n, force_raw_n, scale)
        return self._last_force, links_raw_n

    def _publish_plan(self, out: PlannerOutput, t_s: float) -> None:
        if out.gains is not None:
            if self._local_vmc is not None:
                self._local_vmc(out.gains)
            self._target_pub.publish(labelled_to_msg(VMC_TARGET_FIELDS, out.gains.as_tuple()))
        if out.phase is not None:
            self._phase_pub.publish(String(data=out.phase.value))
            if out.phase is Phase.STOPPED:
                self._log_stopped(t_s)
        if out.summit_m is not None:
            self._summit_pub.publish(Float64(data=out.summit_m))
            self._last["summit_m"] = out.summit_m
        if out.report is not None:
            self._report_pub.publish(labelled_to_msg(HOP_REPORT_FIELDS, out.report))
            self._counts["hops"] += 1
            self._last["error_m"] = out.report.measured_m - out.report.target_m
            self._last["k_n_per_m"] = out.report.k_n_per_m
        for note in out.notes:
            self._counts["notes"] += 1
            self._last["note"] = note
            self.get_logger().warning(note, throttle_duration_sec=LOG_THROTTLE_S)

    def _publish_force(self, values: ContactForce, msg: JointStateView) -> None:
        if self._force_listened():   # an observation topic: built only when listened to
            stamp = msg.header.stamp
            self._force_pub.publish(self._force_cdr.encode(values, stamp.sec, stamp.nanosec))

    def _publish_markers(self, t_s: float, q: np.ndarray, qd: np.ndarray, msg: JointStateView) -> None:
        """The leg's picture: the trunk tracked every sample while someone listens, sent at markers.rate_hz."""
        if not self._marker_listened():
            self._tracker = None
            return
        if self._tracker is None:
            self._tracker = TrunkTracker(self._view)
        phase = self._state.machine.phase.value
        assert self._model is not None and self._geometry is not None
        estimate = self._tracker.update(t_s, leg_measures_at(self._model, q, qd), phase in STANCE_PHASES)
        if t_s >= self._next_marker_s:
            self._next_marker_s = t_s + self._marker_period_s
            self._marker_pub.publish(markers_to_msg(leg_shapes(self._geometry, q, estimate, phase),
                                                    time_from_ns(stamp_ns(msg.header.stamp))))

    def _tick(self, msg: JointStateView) -> None:
        if self._tick_pub is not None:
            stamp = msg.header.stamp
            self._tick_pub.publish(self._tick_cdr.encode(stamp.sec, stamp.nanosec))

    def _publish_diagnostics(self) -> None:
        level = WARN if self._counts["rejected_targets"] or self._counts["bad_joint_states"] else OK
        if self._state.machine.phase is Phase.STOPPED:
            level = ERROR
        values = {"phase": self._state.machine.phase.value, "target_m": f"{self._state.target_m:.3f}",
                  "correction_ratio": f"{self._state.correction_ratio:+.4f}",
                  "rls_scale": f"{self._state.rls.a:.4f}", "rls_offset_m": f"{self._state.rls.b:+.4f}",
                  "rls_h_b_slope": f"{self._state.rls.c:+.4f}", **self._counts,
                  **{k: (f"{v:.4f}" if isinstance(v, float) else v) for k, v in self._last.items()}}
        message = self._state.stopped_reason or self._state.machine.phase.value
        self._diag_pub.publish(status(self, level, message, values))


def main(args: list[str] | None = None) -> int:
    """planner_node [--rt-priority N] [--ros-args ...]: with --rt-priority, at SCHED_FIFO N (below
    the loop's: its phase changes switch the VMC's gains, and a planner starved behind the loop
    and the drives switches them late)."""
    argv = take_rt_priority(list(sys.argv if args is None else args), "planner_node")
    return run(PlannerNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
