"""CAN driver node for the leg's two Elmo drives: a lifecycle node (CiA 402 over CANopen).

configure: open the bus, configure the drives over SDO, start the 2 ms cycle (drives disabled,
           /joint_states published); activate: enable the drives (CiA 402 path), soft start;
deactivate: zero current, disable; cleanup: stop the cycle, close the bus; shutdown (from any
state, and on Ctrl-C): zero current, disable, close. The cycle runs on the bus's receive thread
(hop_driver.grid): the newest valid command through the safety layer (safety.py) and out in the
RPDOs with the SYNC; composed with the VMC, decided as its answer to each sample comes. Faults
(EMCY, a fault bit, a drive silent for N cycles, a lost heartbeat, a failed CAN write, a joint
limit, no command for disable_timeout_s, ~/estop) are latched until ~/reset_fault and published
on /diagnostics with the drive's error code.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from hop_driver.grid import Tick
from hop_driver.master import (
    BusFactory,
    DriveError,
    DriverConfig,
    ElmoMaster,
    Reading,
    disable_controlwords,
    enable_controlwords,
    fault_reset_controlwords,
)
from hop_driver.parameters import SPECS as DRIVER_OWN_SPECS
from hop_driver.protocol import EMCY_WARNINGS, FAULT_STATES, STATUSWORD_LIMIT_ACTIVE, State, emcy_class
from hop_driver.safety import DISABLE, SAFETY, SafetyParams, SafetyState, accept_command, latch, safe_output
from hop_vmc.actuator import ActuatorParams, estimated_output_torque_1
from hop_vmc.cdr import JointStateCdr, joint_state_of
from hop_vmc.config import config_path, load_parameters
from hop_vmc.conversions import command_stamp_ns
from hop_vmc.loop_timing import LoopTiming
from hop_vmc.parameters import SPECS as VMC_SPECS
from hop_vmc.ros_common import (
    CONTROL_QOS,
    DIAGNOSTICS_PERIOD_S,
    DIAGNOSTICS_QOS,
    ERROR,
    OK,
    WARN,
    declare_all,
    node_values,
    run,
    status,
)

NODE_NAME = "hop_driver"
LOG_THROTTLE_S = 1.0
AUTOSTART_POLL_S = 0.05
SHUTDOWN_CYCLES = 3   # cycles of zero current and disable sent on the way out
STARTUP_CYCLES = 250  # a drive must send its first TPDO within this many cycles of configure
#: The bus is read by python-can's notifier thread; with CPython's default 5 ms GIL switch
#: interval a TPDO could wait several 2 ms cycles for its thread to run (seen here: 6 cycles).
#: The watchdogs count in bus order (master.py) and so do not fault on that; the readings are
#: fresher with a shorter interval.
GIL_SWITCH_INTERVAL_S = 0.0005


class Decision(NamedTuple):
    """The safety layer's set points for one SYNC: for our `cycle`-th, taken on this SafetyState
    and enable request (a change of either since: decided again), and the drives' states read."""

    cycle: int
    safety: SafetyState
    want_enabled: bool
    current_a: Any
    controlwords: list[int]
    states: tuple[State, ...]


class Mail(NamedTuple):
    """The composed VMC's answer to one sample, to the next safety decision (on the sample, or at
    the cycle when that period's decision was taken already): its number (each is taken once), the
    joint currents [A] and when it came (monotonic [s])."""

    number: int
    currents_a: list[float]
    received_s: float


@dataclass(frozen=True)
class DriverParams:
    config: DriverConfig
    safety: SafetyParams
    actuator: ActuatorParams

    @classmethod
    def from_values(cls, v: dict[str, Any]) -> "DriverParams":
        config = DriverConfig.from_parameters(v)
        safety = SafetyParams(**SAFETY.read(v))
        if safety.max_current_a > config.max_current_a:
            raise ValueError(f"safety.max_current_a ({safety.max_current_a} A) above actuator.max_current_a "
                             f"({config.max_current_a} A)")
        actuator = ActuatorParams(**{k.removeprefix("actuator."): float(val) for k, val in v.items()
                                     if k.startswith("actuator.")})
        return cls(config, safety, actuator)


#: The driver's parameters: its own (hop_driver.parameters) and the actuator's (hop_vmc.parameters);
#: robot.yaml's values, then driver.yaml's, where they have them
DRIVER_SPECS = {**VMC_SPECS, **DRIVER_OWN_SPECS}
DRIVER_PREFIXES = ("joints", "control_period_s", "actuator.", "bench.", "autostart", "can.", "drives.", "safety.")
#: What the driver reads, the later file's values winning: the robot's, then the drives' and the bus's
DRIVER_FILES = f"{config_path('robot.yaml')},{config_path('driver.yaml')}"


def driver_defaults() -> dict[str, Any]:
    """The driver's parameters at their defaults, robot.yaml's (the joints, the control period, the
    actuator) and driver.yaml's values on top."""
    return node_values(DRIVER_SPECS, DRIVER_PREFIXES, load_parameters(DRIVER_FILES, NODE_NAME))


class DriverNode(LifecycleNode):
    """`bus`: opens the bus at configure instead of `can.interface`/`can.channel` (a composition
    that has the drives in its own process hands it in, ElmoMaster's `bus`)."""

    def __init__(self, bus: BusFactory | None = None, **kwargs: Any) -> None:
        self._open_bus = bus
        self._p: DriverParams | None = None
        self._master: ElmoMaster | None = None
        self._safety = SafetyState()
        self._want_enabled = False
        self._enable_started = math.nan
        self._reset_started_s: float | None = None   # a fault reset in progress since (monotonic)
        self._last_warning = ""
        self._reset_cycle = 0
        self._tick: Tick | None = None
        # the cycle runs on the bus's receive thread (a Tick); this lock serialises it with the
        # executor's callbacks (commands, services, lifecycle, diagnostics) that change its state
        self._lock = threading.RLock()
        self.finished = False   # ros_common.run ends the process when the cycle failed
        self.exit_code = 0
        self._fault_code: dict[str, str] = {}
        self._rebooted: set[int] = set()   # drives that sent a boot-up while configured: ~/reset_fault configures them
        self._counts = {"cycles": 0, "rejected_commands": 0, "faults": 0, "emcy_warnings": 0,
                        "drive_limit_cycles": 0, "stale_readings": 0, "controller_errors": 0}
        # composed with the VMC (use_local_controller): its answer to each sample (Mail), written and
        # taken on the bus's receive thread, by the next safety decision
        self._local_controller: Callable[[JointState], tuple[Float64MultiArray, Callable[[], None]]] | None = None
        self._mail: Mail | None = None
        self._decided: Decision | None = None   # the set points for the coming SYNC, decided on a sample
        self._mail_taken = 0
        self._cycle_sync = 0       # the bus's number of the SYNC of the newest sample the last cycle saw
        self._last_current = np.zeros(2)
        self._last_states: tuple[State, ...] = ()
        self._cycle_cpu_s = 0.0
        self.cycle_time_s = math.nan
        super().__init__(NODE_NAME, **kwargs)
        sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        values = declare_all(self, driver_defaults(), DRIVER_SPECS)
        self._p = DriverParams.from_values(values)
        self._timing_file = str(values["bench.timing_file"])
        self._timing = LoopTiming() if self._timing_file else None
        self._js_pub = self.create_publisher(JointState, "/joint_states", CONTROL_QOS)
        # serialized for each sample on the bus thread (hop_vmc.cdr: rclpy's conversion of a message
        # object cost 40-90 µs a publish more here)
        self._js_cdr = JointStateCdr(self._p.config.joints)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self._cmd_sub: Any = self.create_subscription(Float64MultiArray, "/hop/current_cmd", self._on_command,
                                                       CONTROL_QOS)
        self.create_service(Trigger, "~/reset_fault", self._on_reset_fault)
        self.create_service(Trigger, "~/estop", self._on_estop)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        self._guard_change_state()
        self._autostart_timer = None
        self._graph_timer = None
        if values["autostart"]:
            self._readers_wanted = int(values["autostart_subscribers"])
            self._readers_wait_s = float(values["autostart_subscriber_timeout_s"])
            self._readers_settle_s = float(values["autostart_settle_s"])
            self._readers_since_s = math.nan
            self._created_s = time.monotonic()
            if self._readers_wanted > 0:
                self._graph_timer = self.create_timer(AUTOSTART_POLL_S, self._autostart_when_subscribed)
            else:
                self._autostart_configure()

    def _autostart_when_subscribed(self) -> None:
        """Configure once the readers of /joint_states that the launcher expects have matched it,
        and a little later: a reader that matches a writer in the middle of its 500 Hz stream held
        the writer's publish 330-340 ms (seen here in 3 of ~20 robot runs with --record, each ~2 s
        after the start; 0 of 14 without the recorder), and with the GIL the whole loop with it:
        the drives' 100 ms heartbeat check faulted them and the leg fell. Before configure the
        drives do not watch us yet, and nothing is published at 500 Hz."""
        if self._graph_timer is None:
            return
        now = time.monotonic()
        if self._js_pub.get_subscription_count() >= self._readers_wanted:
            if math.isnan(self._readers_since_s):
                self._readers_since_s = now
            if now - self._readers_since_s < self._readers_settle_s:
                return
        elif now - self._created_s < self._readers_wait_s:
            self._readers_since_s = math.nan
            return
        else:
            self.get_logger().warning(
                f"autostart: {self._js_pub.get_subscription_count()} of {self._readers_wanted} readers of "
                f"/joint_states after {self._readers_wait_s:.0f} s; configuring all the same")
        self.destroy_timer(self._graph_timer)
        self._graph_timer = None
        self._autostart_configure()

    def _autostart_configure(self) -> None:
        self.trigger_configure()
        if self._master is not None:
            # activate once the controller's commands arrive: the command watchdog (no valid
            # command within disable_timeout_s of activation: fault) must not race the start
            # of the VMC's process, which on a loaded machine takes seconds
            self._autostart_timer = self.create_timer(AUTOSTART_POLL_S, self._autostart_when_commanded)

    def _autostart_when_commanded(self) -> None:
        # the controller answers the joint states we publish while inactive: a valid command fresh
        # within command_timeout_s (a publisher alone can still be seconds from its first message)
        s, p = self._safety, self._p
        if self._autostart_timer is None:   # already done: a timer event queued before it was destroyed
            return
        if p is None or s.command_a is None or time.monotonic() - s.command_t_s > p.safety.command_timeout_s:
            return
        self.destroy_timer(self._autostart_timer)
        self._autostart_timer = None
        self.get_logger().info("autostart: the controller's commands arrive, activating")
        try:
            self.trigger_activate()
        except RuntimeError as err:   # not inactive (a failed configure, a transition by hand meanwhile)
            self.get_logger().error(f"autostart: activate refused: {err}")

    def _guard_change_state(self) -> None:
        """rclpy 7.1.6 (ros2/rclpy#1209): a transition that is invalid in the current state raises
        inside spin and kills the node. Answer success=False instead."""
        service = self._service_change_state
        original = service.callback

        def guarded(req: Any, resp: Any) -> Any:
            valid = {(t[0], t[1]) for t in self._state_machine.available_transitions}
            wanted = req.transition
            if not any(wanted.id == tid or (wanted.label and wanted.label == label) for tid, label in valid):
                self.get_logger().warning(f"transition {wanted.id} '{wanted.label}' is not valid now; refused")
                resp.success = False
                return resp
            return original(req, resp)

        service.callback = guarded

    # --- lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        assert self._p is not None
        master = ElmoMaster(self._p.config, self._open_bus)
        try:
            master.open()
            master.configure()
        except DriveError as err:
            master.close()
            self.get_logger().error(f"configure failed: {err}")
            return TransitionCallbackReturn.FAILURE
        self._master = master
        self._cycle_sync = 0
        master.on_sample = self._on_sample
        self._safety = SafetyState()
        self._decided = None
        self._tick = Tick(self._p.config.cycle_period_s, self._cycle, self._cycle_failed)
        assert master.receiver is not None   # open() started it
        master.receiver.set_tick(self._tick)
        c = self._p.config
        where = f"{c.interface}:{c.channel}" if self._open_bus is None else getattr(master.bus, "channel_info", "")
        self.get_logger().info(f"drives {list(c.node_ids)} on {where} configured, mode {int(master.mode or 0)}")
        for note in master.notes:
            self.get_logger().warning(note)
        return TransitionCallbackReturn.SUCCESS

    def _cycle_failed(self, err: BaseException) -> None:
        """The cycle's end on an exception (its own or its bus's): said, and the process ends (run()
        sees `finished`); the drives, without SYNC and heartbeat, stop by themselves."""
        self.get_logger().fatal(f"the driver's cycle failed, stopping: {err!r}")
        self.exit_code, self.finished = 1, True

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        now = time.monotonic()
        with self._lock:
            self._want_enabled = True
            self._enable_started = now
            self._safety = SafetyState(activated_t_s=now, fault=self._safety.fault,
                                       fault_action=self._safety.fault_action)
        self.get_logger().info("activating: enabling the drives, soft start")
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self._lock:
            self._want_enabled = False
            self._safety = SafetyState(fault=self._safety.fault, fault_action=self._safety.fault_action)
            self._send_disable()
        self.get_logger().info("deactivated: zero current, drives disabled")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def on_exit(self) -> None:
        """Ctrl-C or SIGTERM: the same as shutdown from any state."""
        self._close()
        if self._timing is not None:
            self._timing.save(self._timing_file)

    def _send_disable(self) -> None:
        if self._master is None:
            return
        assert self._p is not None   # a master exists only after configure read the parameters
        period = self._p.config.cycle_period_s
        for k in range(SHUTDOWN_CYCLES):
            if k:   # one cycle period apart, as the drives expect their SYNCs (0x1006)
                time.sleep(period)
            try:
                self._master.cycle([0.0, 0.0], disable_controlwords(2))
            except DriveError:
                break

    def _close(self) -> None:
        self._want_enabled = False
        if self._tick is not None:   # not under the lock: its last step may wait for it
            self._tick.stop()
            self._tick = None
        with self._lock:
            if self._master is not None:
                self._send_disable()
                self._master.close()
                self._master = None
                self.get_logger().info("drives disabled, bus closed")

    def use_local_controller(self, answer: Callable[[JointState], tuple[Float64MultiArray, Callable[[],
                                                                                                    None]]]) -> None:
        """Composed with the VMC in one process (hop-composed): each complete sample goes to
        `answer` (VmcNode.answer) on the bus's receive thread, and the command it returns is taken
        by the next cycle, without the round trip through DDS and the executor; then the joint
        state and the VMC's topics are published. /hop/current_cmd, which the VMC still publishes
        (bags, the planner), is no longer read: the command has one source. It passes the same
        safety layer and watchdogs as a command from the topic."""
        self._local_controller = answer
        if self._cmd_sub is not None:
            self.destroy_subscription(self._cmd_sub)
            self._cmd_sub = None

    # --- inputs
    def _on_command(self, msg: Float64MultiArray) -> None:
        if self._timing is not None:
            self._timing.answered(command_stamp_ns(msg))
        with self._lock:
            self._take_command(msg.data, time.monotonic())

    def _take_command(self, data: Any, received_s: float) -> None:
        before = self._safety.rejected
        self._safety = accept_command(self._safety, data, 2, received_s)
        if self._safety.rejected > before:
            self._counts["rejected_commands"] += 1
            self.get_logger().warning("current command rejected (wrong length, NaN or inf)",
                                      throttle_duration_sec=LOG_THROTTLE_S)

    def _latch(self, fault: str, action: str, code: str = "") -> None:
        if self._safety.fault is None:
            self._counts["faults"] += 1
            self.get_logger().error(f"fault latched: {fault}")
            if code:
                self._fault_code["error_code"] = code
        self._safety = latch(self._safety, fault, action)

    def _on_reset_fault(self, req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        with self._lock:
            rebooted, master, fault = sorted(self._rebooted), self._master, self._safety.fault
        done = []
        if rebooted and master is not None and fault is not None:
            # not under the lock: the cycle goes on (SYNCs and our heartbeat for the other drive)
            # while the SDOs of a whole configuration go to the drive that rebooted
            for node_id in rebooted:
                try:
                    master.reconfigure(node_id)
                except DriveError as err:
                    resp.success = False
                    resp.message = f"drive {node_id} did not come back after its reboot: {err}; fault kept"
                    self.get_logger().error(resp.message)
                    return resp
                done.append(node_id)
            self.get_logger().info(f"drives {done} configured again after their reboot")
        with self._lock:
            self._rebooted.difference_update(done)
            resp = self._reset_fault(resp)
        if done and resp.success:
            resp.message = f"configured drive{'s' if len(done) > 1 else ''} {', '.join(map(str, done))} again " \
                           f"after a reboot; {resp.message}"
        return resp

    def _reset_fault(self, resp: Trigger.Response) -> Trigger.Response:
        if self._safety.fault is None:
            resp.success, resp.message = False, "no fault latched"
            return resp
        old = self._safety.fault
        if self._master is not None:
            self._master.pop_emcy()  # EMCY frames received so far belong to the fault being reset
        self._safety = SafetyState(command_a=None, activated_t_s=time.monotonic() if self._want_enabled else math.nan)
        self._fault_code = {}
        self._reset_started_s, self._reset_cycle = time.monotonic(), 0
        self._enable_started = time.monotonic()
        resp.success, resp.message = True, f"cleared: {old}"
        self.get_logger().info(f"fault reset ({old})")
        return resp

    def _on_estop(self, req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        with self._lock:
            self._latch("emergency stop requested", DISABLE)
            self._send_disable()
        resp.success, resp.message = True, "stopped: zero current, drives disabled, fault latched"
        return resp

    # --- the 2 ms cycle
    def _check_drives(self, reading: Reading) -> None:
        """What the drives said since the last check (EMCY, boot-ups) and in this sample (a fault
        state, the limit bit): before each set point."""
        p, master = self._p, self._master
        assert p is not None and master is not None
        for node_id, code, register in master.pop_emcy():
            kind = emcy_class(code, register)
            text = f"EMCY 0x{code:04X} (register 0x{register:02X}) from drive {node_id}"
            if kind == "error":
                self._latch(text, DISABLE, f"0x{code:04X}")
            elif kind == "warning":
                self._counts["emcy_warnings"] += 1
                self._last_warning = f"{text}: {EMCY_WARNINGS.get(code, 'no error active')}"
                self.get_logger().warning(self._last_warning)
            else:
                self.get_logger().info(f"{text}: error reset")
        for node_id in master.pop_boot_ups():
            self._rebooted.add(node_id)
            self._latch(f"drive {node_id} rebooted (boot-up on the bus): its configuration is gone; "
                        f"~/reset_fault configures it again", DISABLE)
        for i, state in enumerate(reading.states):
            if state in FAULT_STATES and self._reset_started_s is None:
                self._latch(f"drive {p.config.node_ids[i]} reports a fault (statusword 0x{reading.statusword[i]:04X})",
                            DISABLE)
        for i, word in enumerate(reading.statusword):
            if word & STATUSWORD_LIMIT_ACTIVE:   # the drive clamps the set point: say so
                self._counts["drive_limit_cycles"] += 1
                self._last_warning = f"drive {p.config.node_ids[i]} limits the set point (statusword bit 11)"
                self.get_logger().warning(self._last_warning, throttle_duration_sec=LOG_THROTTLE_S)

    def _check_watchdogs(self) -> None:
        """Every cycle: a drive silent (no TPDO, no heartbeat), our own receive path behind."""
        p, master = self._p, self._master
        assert p is not None and master is not None
        for i, age in enumerate(master.tpdo_age_cycles()):
            if master.latest[i].tpdo_sync < 0:
                if master.cycles > STARTUP_CYCLES:
                    self._latch(f"drive {p.config.node_ids[i]} sends no TPDO after configure", DISABLE)
                continue  # not heard from yet: the watchdog starts with the first TPDO
            if age > p.config.tpdo_timeout_cycles:
                self._latch(f"drive {p.config.node_ids[i]} silent: no TPDO for {age} cycles", DISABLE)
        lag_s = master.receive_lag_cycles() * p.config.cycle_period_s
        if lag_s > p.config.receive_lag_timeout_s:
            self._latch(f"CAN receive path {lag_s * 1000:.0f} ms behind the cycle (our SYNCs not seen on the bus: "
                        f"receive thread stalled, or an interface that does not echo sent frames)", DISABLE)
        for i, age in enumerate(master.heartbeat_age_s()):
            if age > p.config.heartbeat_timeout_s:
                self._latch(f"drive {p.config.node_ids[i]} heartbeat lost ({age * 1000:.0f} ms)", DISABLE)

    def _cycle(self) -> None:
        with self._lock:
            self._cycle_locked()

    def _cycle_locked(self) -> None:
        """At each grid point: the set points (decided on this period's sample when composed, else
        now on the newest reading and command), out with the SYNC; then the watchdogs."""
        p, master = self._p, self._master
        if p is None or master is None:
            return
        cpu0 = time.process_time()
        late_s = self._tick.late_s if self._tick is not None else 0.0
        if late_s > p.config.receive_lag_timeout_s:   # before any set point: the readings are that old
            self._latch(f"CAN receive path stalled: the cycle (on the receive thread) ran {late_s * 1000:.0f} ms "
                        f"late; readings that old do not drive the motors", DISABLE)
        decided = self._decided
        if decided is None or decided.cycle != master.cycles or decided.safety is not self._safety \
                or decided.want_enabled != self._want_enabled:
            # no limit is judged on a drive that has not sampled yet: its position reads 0 counts,
            # which with a zero offset is a joint angle the leg is not at. Judged before the reading is
            # taken: the receive thread sets a TPDO's values before its SYNC count, so a drive seen
            # sampled here has its values in the reading (the other way round, a TPDO coming in between
            # made a reading of 0 counts look sampled)
            sampled = all(latest.tpdo_sync >= 0 for latest in master.latest)
            decided = self._decide(master.reading(), sampled, time.monotonic())
        self._decided = None
        try:
            master.cycle(decided.current_a, decided.controlwords)
        except DriveError as err:
            self._latch(f"CAN error: {err}", DISABLE)
        self._last_current = decided.current_a
        self._last_states = decided.states
        self._check_watchdogs()
        if master.sampled_sync <= self._cycle_sync:   # no complete sample came in the last period
            self._counts["stale_readings"] += 1
        self._cycle_sync = master.sampled_sync
        self._counts["cycles"] += 1
        self._cycle_cpu_s += time.process_time() - cpu0

    def _decide(self, reading: Reading, sampled: bool, now: float) -> Decision:
        """The safety layer's decision on the newest command and `reading` for the coming SYNC."""
        p, master = self._p, self._master
        assert p is not None and master is not None
        mail = self._mail   # one read: the receive thread replaces it, never changes it
        if mail is not None and mail.number != self._mail_taken:
            self._mail_taken = mail.number
            self._take_command(mail.currents_a, mail.received_s)
        self.cycle_time_s = now  # the time this cycle's safety decision used
        self._check_drives(reading)
        verdict = safe_output(p.safety, self._safety, now, reading.q_rad, reading.qd_rad_s, sampled)
        if verdict.new_fault:
            self._latch(verdict.new_fault, verdict.fault_action or DISABLE)
            verdict = safe_output(p.safety, self._safety, now, reading.q_rad, reading.qd_rad_s, sampled)
        enabled = self._want_enabled and verdict.enable
        if self._reset_started_s is not None:
            in_fault = [i for i, st in enumerate(reading.states) if st in FAULT_STATES]
            if self._reset_cycle > 0 and not in_fault:
                self._reset_started_s = None        # every drive out of Fault: enable as usual
                self._enable_started = now
            elif in_fault and now - self._reset_started_s > p.config.fault_reset_timeout_s:
                self._reset_started_s = None
                self._latch(f"fault reset did not clear drive {p.config.node_ids[in_fault[0]]} (statusword "
                            f"0x{reading.statusword[in_fault[0]]:04X}): its cause is still present; reset again "
                            f"once it is gone", DISABLE)
        if self._reset_started_s is not None:
            controlwords = fault_reset_controlwords(self._reset_cycle, reading.states)
            self._reset_cycle += 1
        elif enabled:
            controlwords = enable_controlwords(reading.states)
            if (not all(s is State.OPERATION_ENABLED for s in reading.states)
                    and now - self._enable_started > p.config.enable_timeout_s):
                self._latch(f"drives not enabled within {p.config.enable_timeout_s} s: "
                            f"{[s.value for s in reading.states]}",
                            DISABLE)
        else:
            controlwords = disable_controlwords(2)
        operating = enabled and all(s is State.OPERATION_ENABLED for s in reading.states)
        current = verdict.current_a if operating else np.zeros(2)
        return Decision(master.cycles, self._safety, self._want_enabled, current, controlwords, reading.states)

    def _on_sample(self, reading: Reading) -> None:
        """A complete sample (both drives' TPDOs of one SYNC), on the bus's receive thread: published
        at once, not at our next cycle. Composed with the VMC, its answer goes through the safety
        layer here too, while this thread has the sample in hand, and the cycle sends the set points
        with the next SYNC (one period from sample to set point, as the simulator has it). Each
        sample once, stamped when the drives took it (their SYNC), not when we got round to
        publishing: the planner differentiates the rates over these stamps, and a late thread must
        not look like a longer sample interval."""
        p = self._p   # the master hands each SYNC's sample on once (ElmoMaster._maybe_sample)
        if math.isfinite(reading.sample_time_s):
            ns = int(reading.sample_time_s * 1e9)
        else:
            ns = self.get_clock().now().nanoseconds
        effort = [estimated_output_torque_1(p.actuator, float(i), float(w))
                  for i, w in zip(reading.current_a, reading.qd_rad_s)]
        sec, nanosec = ns // 1_000_000_000, ns % 1_000_000_000
        raw = self._js_cdr.encode(sec, nanosec, reading.q_rad, reading.qd_rad_s, effort)
        if self._timing is not None:   # before: the answer may come on the executor's thread at once
            self._timing.published(ns)
        if self._local_controller is None:
            self._js_pub.publish(raw)
            return
        msg = joint_state_of(sec, nanosec, self._js_cdr.names, reading.q_rad, reading.qd_rad_s, effort)
        # composed: the command first, then what others read (joint state, the VMC's topics)
        try:
            command, publish = self._local_controller(msg)
        except Exception as err:   # noqa: BLE001 - a controller's bug must not end the bus thread
            # no command: the command timeout zeroes the current, the disable timeout disables
            self._counts["controller_errors"] += 1
            self.get_logger().error(f"the composed VMC failed on a sample: "
                                    f"{err!r}", throttle_duration_sec=LOG_THROTTLE_S)
            self._js_pub.publish(raw)
            return
        now = time.monotonic()
        number = self._mail.number + 1 if self._mail is not None else 1
        self._mail = Mail(number, list(command.data), now)
        with self._lock:
            master = self._master
            # decided while this thread has the sample in hand, sent with the SYNC; once per period
            # (a second sample in one period, after a stall, waits for the next: the fault reset's
            # controlwords go one per SYNC)
            if master is not None and (self._decided is None or self._decided.cycle != master.cycles):
                cpu0 = time.process_time()
                self._decided = self._decide(reading, True, now)
                self._cycle_cpu_s += time.process_time() - cpu0
        if self._timing is not None:
            self._timing.answered(command_stamp_ns(command))
        self._js_pub.publish(raw)
        publish()

    def _publish_diagnostics(self) -> None:
        with self._lock:
            msg = self._diagnostics()
        self._diag_pub.publish(msg)

    def _diagnostics(self) -> DiagnosticArray:
        s = self._safety
        level, message = OK, "ok"
        if s.fault is not None:
            level, message = ERROR, s.fault
        elif self._counts["rejected_commands"]:
            level, message = WARN, "commands rejected"
        elif self._last_warning:
            level, message = WARN, self._last_warning
        return status(self, level, message, self._status_values())

    def _status_values(self) -> dict[str, Any]:
        s = self._safety
        cycles = max(self._counts["cycles"], 1)
        return {**self._counts, **self._fault_code, "fault": s.fault or "", "enabled": self._want_enabled,
                "fault_reset": "in progress" if self._reset_started_s is not None else "",
                "last_warning": self._last_warning,
                "drive_states": [st.value for st in self._last_states],
                "current_a": list(np.round(self._last_current, 3)),
                "cycle_cpu_us": f"{self._cycle_cpu_s / cycles * 1e6:.0f}",
                "late_syncs": self._master.late_syncs if self._master is not None else 0,
                "skipped_cycles": self._tick.skipped if self._tick is not None else 0}

    # --- what tests and tools read (documented hooks; /diagnostics publishes the same values)
    def status_values(self) -> dict[str, Any]:
        """The values of the driver's /diagnostics status, now: counts, fault, error code, drive states."""
        with self._lock:
            return self._status_values()

    @property
    def fault(self) -> str | None:
        """The latched fault (None: none)."""
        return self._safety.fault

    @property
    def safety(self) -> SafetyState:
        """The safety layer's state (the last command's and the activation's times, the fault)."""
        return self._safety

    @property
    def config(self) -> DriverConfig | None:
        """The driver's configuration from its parameters."""
        return self._p.config if self._p is not None else None

    @property
    def master(self) -> ElmoMaster | None:
        """The CANopen master while configured (its drives' rated values and limits, its bus)."""
        return self._master

def main(args: list[str] | None = None) -> int:
    return run(DriverNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
