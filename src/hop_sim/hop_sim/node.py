"""Simulator node: the leg on its rail, in place of the CAN driver (same topics).

Integrates hop_sim.dynamics at `sim.dt_s` with the plant of config/sim.yaml, applies each current
command one control period after the joint state it answers (as the driver does at the next SYNC),
and publishes /joint_states (with optional encoder quantisation and noise), /hop/sim/truth and
/diagnostics. /hop/sim/ground_height moves the ground.

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

import math
import os
import time
from collections import deque
from dataclasses import astuple, dataclass, replace
from typing import Any, Callable, NamedTuple, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock as RclpyClock
from rclpy.node import Node
from rclpy.time_source import TimeSource
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, Header, String

from hop_height.report import TRUTH_FIELDS
from hop_sim.calibrate import ground_from_parameters
from hop_sim.dynamics import (
    IN_AIR_CLEARANCE_M,
    FlightTruth,
    GroundParams,
    PlantState,
    Sensing,
    flight_state,
    step,
    toe_world,
)
from hop_sim.mujoco_plant import MUJOCO, MujocoParams, plant_dynamics
from hop_sim.parameters import SPECS as SIM_OWN_SPECS
from hop_sim.planar import BoomParams
from hop_vmc.actuator import ActuatorParams, estimated_output_torque_nm
from hop_vmc.cdr import HeaderCdr, JointStateCdr, JointStateView, LabelledCdr, joint_state_of
from hop_vmc.config import RobotModel, config_path, load_parameters
from hop_vmc.conversions import (
    MessageError,
    current_cmd_from_msg,
    stamp_ns,
    time_from_ns,
)
from hop_vmc.loop_timing import LoopTiming
from hop_vmc.parameters import SPECS as VMC_SPECS
from hop_vmc.parameters import with_defaults
from hop_vmc.ros_common import (
    CONTROL_QOS,
    DIAGNOSTICS_PERIOD_S,
    DIAGNOSTICS_QOS,
    ERROR,
    LATCHED_QOS,
    OK,
    RECORD_ACK_TOPIC,
    SETPOINT_QOS,
    WARN,
    Listened,
    declare_all,
    node_values,
    run,
    status,
)

NODE_NAME = "hop_sim"
STALE_STEPS = 10          # steps without a fresh command before the current drops to zero
GROUND_LIMIT_M = 10.0     # |ground height| accepted on /hop/sim/ground_height
LOG_THROTTLE_S = 1.0
WATCHDOG_MAX_PERIOD_S = 0.01   # the lockstep watchdog looks at least this often
STARTUP_REPUBLISH_S = 0.25      # before the start, the first state is offered again this often
MODES = ("realtime", "lockstep")
ENGINES = ("hop", "mujoco")
DYNAMICS_ENV = "HOP_SIM_DYNAMICS"   # "reference": integrate with dynamics.step on numpy scalars
LOCAL_BATCH_S = 0.002   # composed lockstep: wall time stepped before the executor's next turn [s]

#: hop-composed's direct hand-off: the VMC's answer() to a joint state, (command, publish it)
Answer = Callable[[JointStateView], tuple[Float64MultiArray, Callable[[], None]]]


class LocalLoop(NamedTuple):
    """The nodes composed with the sim that it calls instead of going through DDS."""

    answer: Answer                                          # the VMC
    readers: tuple[Callable[[JointStateView], None], ...]   # the planner: each joint state
    time_source: TimeSource | None                          # lockstep: sets the composed nodes' clocks


@dataclass(frozen=True)
class SimParams:
    plant: RobotModel
    ground: GroundParams
    joints: tuple[str, ...]
    dt_s: float
    initial_hip_m: float
    initial_leg_m: float
    counts_per_rev: float
    angle_noise_rad: float
    velocity_noise_rad_s: float
    mode: str
    lockstep_timeout_s: float
    wait_for_planner: bool
    seed: int
    fall_height_m: float
    start_after_nodes: tuple[str, ...] = ()
    wait_for_recorder: bool = False
    command_delay_periods: int = 0
    effort_actuator: ActuatorParams | None = None   # the driver's model, for the joint states' effort
    mujoco: MujocoParams | None = None   # sim.engine mujoco: MuJoCo's leg (hop_sim.mujoco_plant)
    boom: BoomParams | None = None       # sim.planar: the trunk on a boom (hop_sim.planar)

    @property
    def substeps(self) -> int:
        return max(1, int(round(self.plant.control_period_s / self.dt_s)))

    @property
    def step_s(self) -> float:
        """The integration step: sim.dt_s made a whole fraction of the control period [s]."""
        return self.plant.control_period_s / self.substeps

    @property
    def sensing(self) -> Sensing:
        return Sensing(self.angle_noise_rad, self.velocity_noise_rad_s, self.counts_per_rev, self.seed)

    @classmethod
    def from_values(cls, values: dict[str, Any]) -> "SimParams":
        """From the sim's flat parameters: the plant's robot model (all of it), and the sim's own,
        where the values lack one, at its declared default."""
        v = with_defaults(values, SIM_OWN_SPECS)
        mode = str(v["sim.clock_mode"])
        if mode not in MODES:
            raise ValueError(f"sim.clock_mode must be one of {MODES}, got {mode!r}")
        joints = tuple(str(j) for j in v["joints"])
        if len(joints) != 2 or len(set(joints)) != 2:
            raise ValueError(f"joints must name two different joints, got {list(joints)}")
        plant = RobotModel.from_parameters(v)
        p = cls(plant, ground_from_parameters(v), joints, float(v["sim.dt_s"]), float(v["sim.initial_hip_height_m"]),
                float(v["sim.initial_leg_length_m"]), float(v["sim.encoder_counts_per_rev"]),
                float(v["sim.encoder_noise_rad"]), float(v["sim.velocity_noise_rad_s"]), mode,
                float(v["sim.lockstep_timeout_s"]), bool(v["sim.lockstep_wait_for_planner"]), int(v["sim.seed"]),
                float(v["sim.fall_height_m"]),
                tuple(n.strip() for n in str(v["sim.start_after_nodes"]).split(",") if n.strip()),
                bool(v["sim.lockstep_wait_for_recorder"]), int(v["sim.command_delay_periods"]),
                replace(plant.actuator,
                        viscous_friction_nms_per_rad=float(v["sim.effort_viscous_friction_nms_per_rad"]),
                        static_friction_nm=float(v["sim.effort_static_friction_nm"])),
                mujoco_from_values(v), boom_from_values(v))
        if p.boom is not None and os.environ.get(DYNAMICS_ENV, "scalar") == "reference":
            raise ValueError(f"sim.planar needs the scalar dynamics ({DYNAMICS_ENV} unset)")
        if p.initial_hip_m <= p.initial_leg_m:
            raise ValueError(f"sim.initial_hip_height_m ({p.initial_hip_m} m above the ground) must exceed "
                             f"sim.initial_leg_length_m ({p.initial_leg_m} m), so that the foot starts in the air")
        return p


def boom_from_values(v: dict[str, Any]) -> BoomParams | None:
    """sim.planar: the boom's parameters, None on the vertical rail."""
    if not bool(v["sim.planar"]):
        return None
    return BoomParams(float(v["boom.mass_kg"]), float(v["boom.friction_n"]), float(v["boom.friction_velocity_eps_m_s"]),
                      float(v["boom.weight_n"]))


def mujoco_from_values(v: dict[str, Any]) -> MujocoParams | None:
    """sim.engine: None for hop_sim.dynamics, MuJoCo's plant parameters for 'mujoco'."""
    engine = str(v["sim.engine"])
    if engine not in ENGINES:
        raise ValueError(f"sim.engine must be one of {ENGINES}, got {engine!r}")
    if engine == "hop":
        return None
    return MujocoParams(**MUJOCO.read(v))


def ground_lift_m(plant: RobotModel, old_height_m: float, new_height_m: float, state: PlantState) -> float:
    """How far the robot is lifted when the ground moves from old_height_m to new_height_m [m]: a
    foot standing on it (in contact) rises with it and keeps its sinkage; a foot in the air is
    lifted only if the new surface would be above it (then it stands on the top). 0 when lowered."""
    if bool(state.contact):
        return max(0.0, new_height_m - old_height_m)
    return max(0.0, new_height_m - float(toe_world(plant, state)[1]))


def toe_clearance_m(plant: RobotModel, ground_height_m: float, state: PlantState) -> float:
    """The toe's height above the ground [m] (<= 0 in contact)."""
    return float(toe_world(plant, state)[1]) - ground_height_m


#: The simulator's parameters: the plant's robot model (hop_vmc.parameters) and its own
#: (hop_sim.parameters) but the emulated drives'; sim.yaml's values where it has them
SIM_SPECS = {**VMC_SPECS, **SIM_OWN_SPECS}
SIM_PREFIXES = ("joints", "control_period_s", "leg.", "mass.", "links.", "gravity_m_s2", "rail.", "actuator.",
                "bench.", "ground.", "sim.", "mujoco.", "boom.")


def sim_defaults() -> dict[str, Any]:
    return node_values(SIM_SPECS, SIM_PREFIXES, load_parameters(config_path("sim.yaml"), NODE_NAME))


class SimNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        self._p: SimParams | None = None
        self._state: PlantState | None = None
        self._t_ns = 0
        self._applied = np.zeros(2)
        self._latest = np.zeros(2)
        self._latest_stamp: int | None = None
        self._fresh_for: int | None = None   # stamp of the state the newest command answered
        self._tick_for: int | None = None
        self._ack_for: int | None = None
        self._started = False
        self._stale = 0
        self._published_wall = 0.0
        self._truth = FlightTruth()
        self._counts = {"steps": 0, "lockstep_misses": 0, "bad_commands": 0, "late_commands": 0, "falls": 0,
                        "commands_over_limit": 0, "zero_current_steps": 0, "recorder_misses": 0,
                        "ground_lifts": 0, "touchdowns_in_air": 0, "controller_errors": 0}
        self._max_cmd_a = 0.0
        self._fallen = False
        self._timing: LoopTiming | None = None
        self._local: LocalLoop | None = None
        super().__init__(NODE_NAME, **kwargs)
        values = declare_all(self, sim_defaults(), SIM_SPECS)
        self._timing_file = str(values["bench.timing_file"])
        if self._timing_file:
            self._timing = LoopTiming()
        self._p = SimParams.from_values(values)
        p = self._p
        self._ground = p.ground
        self._dynamics = self._plant_dynamics(None)
        self._boom_x = (0.0, 0.0)   # sim.planar: the trunk's x [m] and forward speed [m/s]
        self._reference_dynamics = p.mujoco is None and os.environ.get(DYNAMICS_ENV, "scalar") == "reference"
        self._rng = np.random.default_rng(p.seed)
        self._sensing = p.sensing
        self._delay: deque[np.ndarray] = deque(np.zeros(2) for _ in range(p.command_delay_periods))
        self._state = flight_state(p.plant, np.array([self._ground.height_m + p.initial_hip_m]),
                                   p.initial_leg_m).floats()
        self._period_ns = int(round(p.plant.control_period_s * 1e9))
        self._create_interfaces(p)
        self.get_logger().info(f"simulating {'MuJoCo' if p.mujoco else 'hop_sim.dynamics'} at "
                               f"{p.dt_s * 1e3:.3f} ms steps, {p.mode} mode, trunk "
                               f"{p.plant.trunk_mass_kg} kg, ground {self._ground.height_m} m")
        self._publish_state()

    def _create_interfaces(self, p: SimParams) -> None:
        """Publishers, subscriptions and timers (the mode decides which)."""
        self._js_pub = self.create_publisher(JointState, "/joint_states", CONTROL_QOS)
        self._truth_pub = self.create_publisher(Float64MultiArray, "/hop/sim/truth", CONTROL_QOS)
        self._truth_listened = Listened(self._truth_pub)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self._clock_pub = self.create_publisher(Clock, "/clock", CONTROL_QOS) if p.mode == "lockstep" else None
        self._js_cdr = JointStateCdr(p.joints)   # /joint_states published as CDR bytes (hop_vmc.cdr)
        self._truth_cdr = LabelledCdr(TRUTH_FIELDS, stamped=True)   # and /hop/sim/truth
        self._clock_cdr = HeaderCdr(None)                           # and /clock
        self._cmd_sub = self.create_subscription(Float64MultiArray, "/hop/current_cmd", self._on_command, CONTROL_QOS)
        # the truth against the planner's phase: a touchdown declared while the toe is in the air
        # (in lockstep the phase of a joint state arrives before the sim steps past it)
        self.create_subscription(String, "/hop/phase", self._on_phase, LATCHED_QOS)
        self.create_subscription(Float64, "/hop/sim/ground_height", self._on_ground, SETPOINT_QOS)
        self._tick_sub = None
        if p.mode == "lockstep" and p.wait_for_planner:
            self._tick_sub = self.create_subscription(Header, "/hop/planner/tick", self._on_tick, CONTROL_QOS)
        if p.mode == "lockstep" and p.wait_for_recorder:
            self.create_subscription(Header, RECORD_ACK_TOPIC, self._on_ack, CONTROL_QOS)
        if p.mode == "realtime":
            self.create_timer(p.plant.control_period_s, self._on_realtime_timer)
        else:
            self.create_timer(min(p.lockstep_timeout_s / 2.0, WATCHDOG_MAX_PERIOD_S), self._on_lockstep_watchdog)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)

    def on_exit(self) -> None:
        if self._timing is not None:
            self._timing.save(self._timing_file)

    # --- inputs
    def _on_phase(self, msg: String) -> None:
        if msg.data == "touchdown" and self._state is not None and toe_clearance_m(
                self._p.plant, self._ground.height_m, self._state) > IN_AIR_CLEARANCE_M:
            self._counts["touchdowns_in_air"] += 1
            self.get_logger().warning("the planner declared touchdown with the toe in the air",
                                      throttle_duration_sec=LOG_THROTTLE_S)

    def _on_command(self, msg: Float64MultiArray) -> None:
        try:
            current, stamp = current_cmd_from_msg(msg, 2)
        except MessageError as err:
            self._counts["bad_commands"] += 1
            self.get_logger().warning(f"current command rejected: {err}", throttle_duration_sec=LOG_THROTTLE_S)
            return
        if not self._take_command(current, stamp):
            return
        if self._p.mode == "lockstep":
            self._maybe_step()
        elif self._awaited_node_ready():
            self._started = True

    def _take_command(self, current: np.ndarray, stamp: int | None) -> bool:
        """Keep a current command for the next step; False for one rejected or older than the last."""
        if self._timing is not None:
            self._timing.answered(stamp)
        if stamp is not None and stamp > self._t_ns:
            self._counts["bad_commands"] += 1
            self.get_logger().warning("current command answers a state not yet published; rejected",
                                      throttle_duration_sec=LOG_THROTTLE_S)
            return False
        limit = self._p.plant.actuator.current_limit_a
        peak = float(np.max(np.abs(current)))
        self._max_cmd_a = max(self._max_cmd_a, peak)
        if peak > limit + 1e-9:
            self._counts["commands_over_limit"] += 1
        if stamp is not None and self._latest_stamp is not None and stamp < self._latest_stamp:
            self._counts["late_commands"] += 1
            return False  # older than what we have: never let it replace a newer command
        self._latest, self._latest_stamp = current, stamp
        self._fresh_for = stamp if stamp is not None else self._t_ns
        return True

    def _on_tick(self, msg: Header) -> None:
        self._tick_for = stamp_ns(msg.stamp)
        self._maybe_step()

    def _on_ack(self, msg: Header) -> None:
        self._ack_for = stamp_ns(msg.stamp)
        self._maybe_step()

    def _on_ground(self, msg: Float64) -> None:
        height = float(msg.data)
        if not (math.isfinite(height) and abs(height) <= GROUND_LIMIT_M):
            self.get_logger().warning(f"ground height {height} rejected (finite, |h| <= {GROUND_LIMIT_M} m)")
            return
        lift = ground_lift_m(self._p.plant, self._ground.height_m, height, self._state)
        self._ground = replace(self._ground, height_m=height)
        self._dynamics = self._plant_dynamics(self._dynamics)
        if lift > 0.0:   # raised into the foot: the robot stands on its top
            self._state = replace(self._state, z_m=self._state.z_m + lift)
            self._counts["ground_lifts"] += 1
            self._truth.forget_flight()   # no hop of its own: no true rise for it
            self.get_logger().warning(f"ground raised to {height:.3f} m into the foot: the robot is lifted by "
                                      f"{lift * 1000:.1f} mm and stands on it")
        else:
            self.get_logger().info(f"ground moved to {height:.3f} m")

    def _plant_dynamics(self, previous: Any) -> Any:
        p = self._p
        return plant_dynamics(p.plant, self._ground, p.step_s, p.mujoco, previous, p.boom)

    # --- stepping
    def _awaited_node_ready(self) -> bool:
        """Every node of sim.start_after_nodes (the recorder, the scenario) subscribes to /hop/sim/truth."""
        names = self._p.start_after_nodes
        if not names or self._started:
            return True
        subscribers = {i.node_name for i in self.get_subscriptions_info_by_topic("/hop/sim/truth")}
        return all(name in subscribers for name in names)

    def _ready_to_step(self) -> bool:
        if self._fresh_for != self._t_ns:
            return False
        if not self._awaited_node_ready():
            return False
        if self._p.wait_for_planner and self._tick_for != self._t_ns:
            return False
        return not (self._p.wait_for_recorder and self._ack_for != self._t_ns)

    def _maybe_step(self) -> bool:
        """Lockstep: the next step once everyone it waits for has answered the last (the first
        time: once they have all answered once); True if it stepped."""
        if not self._ready_to_step():
            return False
        self._started = True
        self._step_and_publish()
        return True

    def spin_work(self) -> bool:
        """Composed lockstep with the direct hand-off (the VMC and the planner answer by function
        calls): steps for up to LOCAL_BATCH_S of wall time, between the executor's turns
        (hop_vmc.ros_common.run: a turn costs as much as a good part of a step)."""
        if self._local is None or self._p.mode != "lockstep":
            return False
        deadline = time.monotonic() + LOCAL_BATCH_S
        stepped = False
        while self._maybe_step():
            stepped = True
            if time.monotonic() >= deadline:
                break
        return stepped

    def _on_lockstep_watchdog(self) -> None:
        waited = time.monotonic() - self._published_wall
        if not self._started:
            if waited >= min(self._p.lockstep_timeout_s, STARTUP_REPUBLISH_S):
                self._publish_state()  # the graph is coming up: offer the same state again
            return
        if waited < self._p.lockstep_timeout_s:
            return
        if (self._p.wait_for_recorder and self._ack_for != self._t_ns
                and self.count_publishers(RECORD_ACK_TOPIC) > 0):
            # the recorder is still there, only late (a loaded machine): a step without its ack
            # would be a hole in the bag, so wait on; only a recorder gone from the graph is skipped
            self.get_logger().warning("lockstep: waiting for the recorder's ack", throttle_duration_sec=LOG_THROTTLE_S)
            return
        self._counts["lockstep_misses"] += 1
        if self._p.wait_for_recorder and self._ack_for != self._t_ns:
            self._counts["recorder_misses"] += 1
        self.get_logger().warning("lockstep: no command in time, stepping on", throttle_duration_sec=LOG_THROTTLE_S)
        self._step_and_publish()

    def _on_realtime_timer(self) -> None:
        if not self._started:
            self._publish_state()
            return
        self._step_and_publish()

    def _step_and_publish(self) -> None:
        p = self._p
        fresh = self._fresh_for is not None and self._fresh_for >= self._t_ns - self._period_ns
        self._stale = 0 if fresh else self._stale + 1
        applied = self._applied
        if self._stale >= STALE_STEPS:
            applied = np.zeros(2)
            self._counts["zero_current_steps"] += 1
        dt = p.step_s
        t0 = self._t_ns * 1e-9
        i1, i2 = float(applied[0]), float(applied[1])
        dynamics, track = self._dynamics, self._truth.update
        if self._reference_dynamics:   # dynamics.step on numpy scalars: the "before" of make bench
            state = PlantState(*(np.bool_(v) if isinstance(v, bool) else np.float64(v) for v in astuple(self._state)))
            for i in range(p.substeps):
                state, info = step(p.plant, self._ground, state, applied, dt)
                track(t0 + (i + 1) * dt, float(state.z_m), bool(state.contact), float(info.grf_z_n),
                      bool(info.liftoff), bool(info.touchdown))
            self._state = state = PlantState(*(bool(v) if isinstance(v, np.bool_) else float(v)
                                               for v in astuple(state)))
        else:
            s0 = self._state
            x = (s0.z_m, s0.zd_m_s, s0.q1_rad, s0.q2_rad, s0.qd1_rad_s, s0.qd2_rad_s, s0.contact, s0.anchor_x_m)
            if p.boom is not None:
                x += self._boom_x
            for i in range(p.substeps):
                x, liftoff, touchdown = dynamics.step(x, i1, i2, dt)
                track(t0 + (i + 1) * dt, x[0], x[6], dynamics.normal_force_n, liftoff, touchdown)
            self._state = state = PlantState(*x[:8])
            self._boom_x = x[8:] or self._boom_x
        self._delay.append(self._latest.copy())
        self._applied = self._delay.popleft()
        self._t_ns += self._period_ns
        self._counts["steps"] += 1
        hip = float(state.z_m) - self._ground.height_m
        if hip < p.fall_height_m and not self._fallen:
            self._counts["falls"] += 1
            self.get_logger().error(f"fall: hip {hip:.3f} m above the ground")
        self._fallen = hip < p.fall_height_m
        self._publish_state()

    # --- outputs
    @property
    def time_ns(self) -> int:
        """The simulated time of the state last published [ns]."""
        return self._t_ns

    @property
    def plant_state(self) -> PlantState:
        return self._state

    @property
    def ground(self) -> GroundParams:
        return self._ground

    @property
    def params(self) -> SimParams:
        return self._p

    @property
    def counts(self) -> dict[str, int]:
        """What its /diagnostics counts (steps, bad commands, falls, ...), now."""
        return dict(self._counts)

    def use_local_loop(self, answer: Answer, readers: Sequence[Callable[[JointStateView], None]] = (),
                       clocks: Sequence[RclpyClock] = ()) -> None:
        """hop-composed's direct hand-off: each joint state goes to answer (the VMC's) by a
        function call and its command is taken back at once, then the joint state goes to each
        reader (the planner's take_sample); with readers the planner's tick is that
        call. In lockstep the sim sets clocks (the composed nodes', made without use_sim_time)
        to its time itself, and steps in spin_work()."""
        lockstep = self._p.mode == "lockstep"
        source = None
        if lockstep and clocks:
            source = TimeSource()
            for clock in clocks:
                source.attach_clock(clock)
            source.ros_time_is_active = True
            source.clock_callback(Clock(clock=time_from_ns(self._t_ns)))
        self._local = LocalLoop(answer, tuple(readers), source)
        # the commands come back by the call, and with readers the planner's tick is the call
        self.destroy_subscription(self._cmd_sub)
        if readers and self._tick_sub is not None:
            self.destroy_subscription(self._tick_sub)

    def _answer_locally(self, sec: int, nanosec: int, q: list[float], qd: list[float], effort: list[float]) -> None:
        local = self._local
        assert local is not None
        msg = joint_state_of(sec, nanosec, self._js_cdr.names, q, qd, effort)
        try:
            command, publish = local.answer(msg)
        except Exception as err:   # noqa: BLE001 - no command: the stale steps zero the current
            self._counts["controller_errors"] += 1
            self.get_logger().error(f"the composed VMC failed on a joint state: {err!r}",
                                    throttle_duration_sec=LOG_THROTTLE_S)
            return
        current = np.array(command.data, dtype=float)
        if self._take_command(current, self._t_ns) and self._p.mode != "lockstep" and self._awaited_node_ready():
            self._started = True
        publish()
        for reader in local.readers:
            reader(msg)
        if local.readers:
            self._tick_for = self._t_ns

    def _publish_state(self) -> None:
        p, s = self._p, self._state
        stamp = time_from_ns(self._t_ns)
        local = self._local
        if local is not None and local.time_source is not None:
            local.time_source.clock_callback(Clock(clock=stamp))
        if self._clock_pub is not None:   # for the processes outside (the scenario, the recorder)
            self._clock_pub.publish(self._clock_cdr.encode(stamp.sec, stamp.nanosec))
        q = np.array([float(s.q1_rad), float(s.q2_rad)])
        qd = np.array([float(s.qd1_rad_s), float(s.qd2_rad_s)])
        q, qd = self._sensing.measure(self._rng, q, qd)
        # what the driver reports: the torque from the current through *its* actuator model, at the
        # measured rates (the plant's own friction is what the controller does not know)
        effort = estimated_output_torque_nm(p.effort_actuator or p.plant.actuator, self._applied, qd)
        sec, nanosec = divmod(self._t_ns, 1_000_000_000)
        q_l, qd_l, effort_l = q.tolist(), qd.tolist(), effort.tolist()
        self._js_pub.publish(self._js_cdr.encode(sec, nanosec, q_l, qd_l, effort_l))
        if self._timing is not None:
            self._timing.published(self._t_ns)
        if local is not None:
            self._answer_locally(sec, nanosec, q_l, qd_l, effort_l)
        toe_z = float(s.z_m) - p.plant.geometry.l1_m * math.cos(float(s.q1_rad)) \
            - p.plant.geometry.l2_m * math.cos(float(s.q2_rad))
        tr = self._truth
        if self._truth_listened():   # an observation topic: no work when nobody listens
            self._truth_pub.publish(self._truth_cdr.encode((
                float(s.z_m), toe_z, self._ground.height_m, float(s.zd_m_s), float(bool(s.contact)), tr.rise_m,
                tr.liftoff_s, tr.touchdown_s, *self._boom_x), stamp.sec, stamp.nanosec))
        self._published_wall = time.monotonic()

    def _publish_diagnostics(self) -> None:
        c = self._counts
        level, message = OK, "ok"
        if c["bad_commands"] or c["lockstep_misses"] or c["late_commands"]:
            level, message = WARN, "commands missing or rejected"
        if c["falls"] or c["commands_over_limit"]:
            level, message = ERROR, "fall" if c["falls"] else "command over the current limit"
        values = {"sim_time_s": f"{self._t_ns * 1e-9:.3f}", "mode": self._p.mode, **c,
                  "max_current_cmd_a": f"{self._max_cmd_a:.3f}", "ground_height_m": self._ground.height_m,
                  "started": self._started}
        self._diag_pub.publish(status(self, level, message, values))


def main(args: list[str] | None = None) -> int:
    return run(SimNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
