"""The driver with two emulated drives: configuration frames, the cycle, and each safety behaviour."""

from __future__ import annotations

import gc
import itertools
import math
import struct
import threading
import time

import can
import numpy as np
import pytest
import rclpy
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from hop_driver.master import DriverConfig, ElmoMaster
from hop_driver.protocol import NmtState, State
from hop_sim.emulated_bus import EmulatorConfig, InProcessDrives, emulator_defaults
from hop_vmc.ros_common import CONTROL_QOS

from graph import call_until_answered, until

CHANNELS = itertools.count()


def test_configuration_frames_byte_by_byte():
    channel = f"cfg{next(CHANNELS)}"
    master = ElmoMaster(DriverConfig(interface="virtual", channel=channel), InProcessDrives())
    master.open()
    sniffer = can.Bus(interface="virtual", channel=channel)
    try:
        master.configure()
        frames = []
        while (msg := sniffer.recv(0.05)) is not None:
            frames.append((msg.arbitration_id, bytes(msg.data)))
    finally:
        sniffer.shutdown()
        master.close()
    sent = set(frames)
    assert (0x000, bytes([0x80, 0x00])) in sent                                   # NMT: all to pre-operational
    assert (0x601, bytes([0x40, 0x02, 0x65, 0x00, 0, 0, 0, 0])) in sent            # SDO upload 0x6502 supported modes
    assert (0x601, bytes([0x2F, 0x60, 0x60, 0x00, 0x0A, 0, 0, 0])) in sent         # 0x6060 = 10 (cyclic sync torque)
    assert (0x602, bytes([0x23, 0x06, 0x10, 0x00, 0xD0, 0x07, 0, 0])) in sent      # 0x1006 = 2000 us
    assert (0x602, bytes([0x2B, 0x17, 0x10, 0x00, 0x14, 0x00, 0, 0])) in sent      # 0x1017 = 20 ms heartbeat
    assert (0x601, bytes([0x23, 0x00, 0x14, 0x01, 0x01, 0x02, 0x00, 0x80])) in sent  # RPDO1 COB-ID 0x201, disabled
    assert (0x601, bytes([0x23, 0x00, 0x16, 0x01, 0x10, 0x00, 0x40, 0x60])) in sent  # RPDO1 map 1: 0x6040, 16 bit
    assert (0x601, bytes([0x23, 0x00, 0x16, 0x02, 0x10, 0x00, 0x71, 0x60])) in sent  # RPDO1 map 2: 0x6071, 16 bit
    assert (0x602, bytes([0x23, 0x00, 0x1A, 0x01, 0x20, 0x00, 0x64, 0x60])) in sent  # TPDO1 map 1: 0x6064, 32 bit
    assert (0x602, bytes([0x2F, 0x01, 0x18, 0x02, 0x01, 0, 0, 0])) in sent          # TPDO2 sent at every SYNC
    assert (0x581, bytes([0x60, 0x60, 0x60, 0x00, 0, 0, 0, 0])) in sent            # the drive's download response
    # the master's own frames (NMT, SDO requests, its heartbeat): the drives' heartbeats go on by
    # their clock, before and after
    ours = [f for f in frames if f[0] == 0x000 or 0x600 < f[0] < 0x680 or f[0] == 0x700 + master.config.master_node_id]
    assert ours[-1] == (0x000, bytes([0x01, 0x00]))                               # NMT: start all, last
    # no heartbeat of ours yet: the drives' consumers (0x1016) start at the first, which the cycle sends
    assert not any(f[0] == 0x700 + master.config.master_node_id for f in frames)
    assert master.mode == 10


class Rig:
    """A driver node and a controller stand-in in one executor, the drives emulated on its bus
    (hop_sim.emulated_bus: `emulator.*` overrides go to them, the others to the driver)."""

    def __init__(self, overrides: list[Parameter]) -> None:
        from hop_driver.node import DriverNode

        # as every node's main does (ros_common.run): what earlier tests left collected now, and
        # frozen, so that no full collection of it stalls the cycle (seen: 123 ms on the receive
        # thread, which the cycle runs on, in the 25th test of this file)
        gc.collect()
        gc.freeze()
        self.ctx = Context()
        rclpy.init(context=self.ctx)
        channel = Parameter("can.channel", value=f"node{next(CHANNELS)}")
        emulator = emulator_defaults()
        emulated = {p.name.removeprefix("emulator."): float(p.value) for p in overrides
                    if p.name.startswith("emulator.")}
        self.emulator = EmulatorConfig({**emulator.motor, **emulated}, emulator.initial_rad)
        self.bus = InProcessDrives(self.emulator)
        driver = [p for p in overrides if not p.name.startswith("emulator")]
        self.node = DriverNode(bus=self.bus, context=self.ctx, parameter_overrides=[channel, *driver])
        self.client = rclpy.create_node("controller", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.client)
        self.command: list[float] | None = [0.0, 0.0]
        self.states: list[JointState] = []
        self.diag: list = []
        self.pub = pub = self.client.create_publisher(Float64MultiArray, "/hop/current_cmd", CONTROL_QOS)
        self.client.create_timer(0.002,
                                 lambda: self.command is not None and pub.publish(Float64MultiArray(data=self.command)))
        self.client.create_subscription(JointState, "/joint_states", self.states.append, CONTROL_QOS)
        self.log: list[tuple[float, list[float], list[int]]] = []
        self.used_qd: list[list[float]] = []   # per logged cycle: the joint rates its decision used
        self.sent_s: list[float] = []          # per logged cycle: when it was sent (monotonic)

    def start(self) -> None:
        assert self.node.trigger_configure().value == 1 or self.node.master is not None
        master = self.node.master
        # every set point sent, and the reading its safety decision used (on the sample, composed,
        # or at the cycle): the decision's, not a later sample's
        original, original_decide = master.cycle, self.node._decide
        last = []

        def decide(reading, sampled, now):
            last[:] = [reading]
            return original_decide(reading, sampled, now)

        def recorded(current, controlwords):
            # stamped with the time the node's safety decision used, not when the frame went out
            self.log.append((self.node.cycle_time_s, [float(c) for c in current], list(controlwords)))
            self.used_qd.append([float(v) for v in last[0].qd_rad_s] if last else [math.nan, math.nan])
            self.sent_s.append(time.monotonic())
            return original(current, controlwords)

        self.node._decide = decide
        master.cycle = recorded
        # activate once the command topic is matched both ways (as autostart does): discovery on
        # a loaded machine can take longer than the command watchdog's 0.5 s
        assert self.spin_until(lambda: self.pub.get_subscription_count() > 0
                               and self.node.count_publishers("/hop/current_cmd") > 0, 30.0)
        self.node.trigger_activate()

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.002)

    def spin_until(self, cond, timeout_s: float = 3.0) -> bool:
        return until(cond, timeout_s, lambda: self.executor.spin_once(timeout_sec=0.002))

    def call(self, name: str) -> Trigger.Response:
        """One Trigger call, sent again every 5 s without an answer (graph.call_until_answered)."""
        cli = self.client.create_client(Trigger, f"/hop_driver/{name}")
        answer, attempts = call_until_answered(cli, Trigger.Request(),
                                               lambda: self.executor.spin_once(timeout_sec=0.002),
                                               45.0)
        assert answer is not None, f"/hop_driver/{name}: no answer to {attempts} requests"
        return answer

    def emulated_states(self) -> list[State]:
        return [d.state for d in self.bus.drives]

    def close(self) -> None:
        self.node.on_exit()
        self.executor.shutdown()
        self.node.destroy_node()
        self.client.destroy_node()
        rclpy.shutdown(context=self.ctx)
        gc.unfreeze()


@pytest.fixture
def rig():
    made: list[Rig] = []

    def make(*overrides: Parameter) -> Rig:
        r = Rig(list(overrides))
        made.append(r)
        return r

    yield make
    for r in made:
        r.close()


NO_SOFT_START = Parameter("safety.soft_start_s", value=0.0)


def test_commands_in_joint_states_out(rig):
    r = rig(NO_SOFT_START)
    r.start()
    assert r.spin_until(lambda: all(s is State.OPERATION_ENABLED for s in r.emulated_states()))
    r.command = [3.0, -3.0]
    count0 = len(r.states)
    # the cycle runs (its rate is measured in make bench, not asserted here)
    assert r.spin_until(lambda: len(r.states) > count0 + 200 and r.log[-1][1] == [3.0, -3.0], 20.0)
    last = r.states[-1]
    assert list(last.name) == ["joint1", "joint2"] and len(last.position) == 2
    assert r.log[-1][1] == [3.0, -3.0]
    # joint 2 has polarity -1: +3 A at joint 1 and -3 A at joint 2 drive both emulated motors alike
    # (waited for, not read once: a cycle held up past the set point's 20 ms deadline on a loaded
    # machine makes the drives hold zero current until the next set point, as they must)
    emu = r.bus.drives
    assert r.spin_until(lambda: all(abs(d.current_a - 3.0) < 0.01 for d in emu), 5.0), [d.current_a for d in emu]
    # effort = estimated torque from the measured current: N C i minus friction, sign per joint
    assert last.effort[0] > 5.0 and last.effort[1] < -5.0


def test_joint_states_are_the_drives_samples_each_once_stamped_with_their_syncs_bus_time(rig):
    """A joint state is published once per complete sample (both drives' TPDOs of one SYNC), and
    stamped with the time that SYNC was on the bus (its receive time stamp, as every node on the
    bus saw it), not with a count of periods and not when it was published: the planner works in
    these times, and a SYNC that went out late must show as a longer interval."""
    r = rig(NO_SOFT_START)
    sniffer = can.Bus(interface="virtual", channel=r.node.config.channel)
    try:
        r.start()
        assert r.spin_until(lambda: len(r.states) > 300, 20.0)
        syncs = []
        while (msg := sniffer.recv(0.0)) is not None:
            if msg.arbitration_id == 0x080:
                syncs.append(int(round(msg.timestamp * 1e9)))
    finally:
        sniffer.shutdown()
    stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in r.states]
    assert all(b > a for a, b in zip(stamps, stamps[1:])), "a sample published twice or out of order"
    sync_times = np.array(syncs)
    nearest = np.abs(sync_times[None, :] - np.array(stamps)[:, None]).min(axis=1)
    assert nearest.max() < 2_000, "a stamp that is no SYNC's time on the bus"   # ns: the stamp's rounding


@pytest.mark.parametrize("polarity", [(1, -1), (-1, 1)])
def test_the_driver_starts_with_a_robots_zero_offsets_in_either_polarity(rig, polarity):
    """Real encoders read their zero offset at the joint's zero: with offsets [0.3, -0.45] a drive
    that has not sampled yet reads 0 counts, q = -offset, beyond joint 2's limit of 0.3 rad. No
    limit is judged before every drive has sampled, and then the joints read where they are."""
    offsets = [0.3, -0.45]
    r = rig(NO_SOFT_START, Parameter("drives.zero_offsets_rad", value=offsets),
            Parameter("drives.polarity", value=list(polarity)))
    r.start()
    assert r.spin_until(lambda: all(s is State.OPERATION_ENABLED for s in r.emulated_states()), 10.0)
    assert r.spin_until(lambda: len(r.states) > 50, 10.0)
    assert r.node.fault is None, r.node.fault
    start = r.emulator.initial_rad
    assert list(r.states[-1].position) == pytest.approx(list(start), abs=0.01)
    # the emulated encoders carry the offset and the polarity: what a drive sends is not the joint angle
    emu = r.bus.drives
    assert emu[1]._position_counts() * polarity[1] / r.node.master.config.counts_per_rad == pytest.approx(
        start[1] + offsets[1], abs=1e-4)


def test_watchdog_zero_current_after_command_timeout_then_disable(rig):
    r = rig(NO_SOFT_START, Parameter("safety.disable_timeout_s", value=0.3))
    r.start()
    r.command = [2.0, 2.0]
    assert r.spin_until(lambda: r.log and r.log[-1][1] == [2.0, 2.0])
    r.spin_for(0.2)
    r.command = None
    r.spin_for(0.5)
    stopped = r.node.safety.command_t_s   # the last command received (one may still have been in flight)
    after = [(t - stopped, c) for t, c, _ in r.log if t > stopped]
    first_zero = next(dt for dt, c in after if c == [0.0, 0.0])
    assert all(c == [2.0, 2.0] for dt, c in after if dt <= 0.02)   # nothing cut before the deadline
    assert all(c == [0.0, 0.0] for dt, c in after if dt > 0.02)   # nothing repeated after it
    print(f"zero current {first_zero * 1000:.1f} ms after the last command (timeout 20 ms)")
    assert first_zero < 0.02 + 0.25   # a generous bound: the reaction time is measured, not asserted
    assert "no valid command" in (r.node.fault or "")
    assert all(s is not State.OPERATION_ENABLED for s in r.emulated_states())


@pytest.mark.parametrize("fault,expect", [("emcy", "EMCY 0x2310"), ("fault_bit", "reports a fault"),
                                          ("silent", "silent"), ("missing_tpdo", "silent"),
                                          ("no_heartbeat", "heartbeat lost")])
def test_drive_faults_disable_and_latch(rig, fault, expect):
    r = rig(NO_SOFT_START)
    r.start()
    r.command = [2.0, 2.0]
    assert r.spin_until(lambda: all(s is State.OPERATION_ENABLED for s in r.emulated_states()))
    t0 = time.monotonic()
    r.bus.drives[1].inject(fault, count=40)
    assert r.spin_until(lambda: r.node.fault is not None)
    print(f"{fault}: latched after {(time.monotonic() - t0) * 1000:.1f} ms: {r.node.fault}")
    assert expect in r.node.fault
    r.spin_for(0.05)
    assert r.log[-1][1] == [0.0, 0.0] and r.log[-1][2] == [0, 0]   # zero current, disable voltage
    if fault == "emcy":
        assert r.node.status_values()["error_code"] == "0x2310"


def test_a_short_tpdo_gap_is_tolerated(rig):
    r = rig(NO_SOFT_START)
    r.start()
    assert r.spin_until(lambda: all(s is State.OPERATION_ENABLED for s in r.emulated_states()))
    r.bus.drives[0].inject("missing_tpdo", count=3)   # below tpdo_timeout_cycles = 10
    r.spin_for(0.2)
    assert r.node.fault is None


def test_bus_error_latches(rig):
    r = rig(NO_SOFT_START)
    r.start()
    assert r.spin_until(lambda: all(s is State.OPERATION_ENABLED for s in r.emulated_states()))

    def bus_off(msg, timeout=None):
        raise can.CanOperationError("bus-off")

    r.node.master.bus.send = bus_off
    assert r.spin_until(lambda: r.node.fault is not None)
    assert "CAN error" in r.node.fault and "bus-off" in r.node.fault


def test_joint_limit_gives_damping_only_and_latches(rig):
    r = rig(NO_SOFT_START, Parameter("safety.max_position_rad", value=[0.9, 0.3]))
    r.start()
    r.command = [15.0, 0.0]   # drives joint 1 up past its 0.9 rad limit (start 0.775)
    assert r.spin_until(lambda: r.node.fault is not None, 5)
    assert r.node.fault.startswith("joint 1 position")
    r.spin_for(0.05)
    # one cycle's command and the rates its decision read (a later joint state may differ): the same
    # index of both lists, which the cycle's thread appends one after the other while this reads
    i = min(len(r.log), len(r.used_qd)) - 1
    t, current, _ = r.log[i]
    qd = r.used_qd[i]
    assert current[0] == pytest.approx(-1.0 * qd[0], abs=1e-6) and abs(current[0]) < 15.0


def test_reset_fault_and_estop(rig):
    r = rig(NO_SOFT_START)
    r.start()
    r.command = [1.0, 1.0]
    assert r.spin_until(lambda: all(s is State.OPERATION_ENABLED for s in r.emulated_states()))
    assert not r.call("reset_fault").success          # nothing to reset
    resp = r.call("estop")
    assert resp.success and r.node.fault == "emergency stop requested"
    r.spin_for(0.05)
    assert r.log[-1][1] == [0.0, 0.0]
    r.bus.drives[0].inject("emcy")
    # wait until the node has seen the fault itself (the EMCY comes before the statusword)
    assert r.spin_until(lambda: r.node.status_values()["drive_states"][:1] == [State.FAULT.value])
    assert r.call("reset_fault").success
    assert r.spin_until(lambda: all(s is State.OPERATION_ENABLED for s in r.emulated_states()))
    assert r.spin_until(lambda: r.log[-1][1] == [1.0, 1.0])
    assert r.node.fault is None


@pytest.mark.parametrize("comes_back", [True, False])
def test_a_drive_that_reboots_is_configured_again_by_the_fault_reset(rig, comes_back):
    """A drive that reboots mid-run (NMT reset node: a power glitch, its own watchdog) comes back
    at its power-on values, pre-operational, its PDOs unmapped: its boot-up latches a fault, and
    ~/reset_fault configures that drive again (the SDOs, its PDOs, 0x1016, NMT start) before it
    enables. One that does not answer after its reboot keeps the fault, and the answer says so."""
    # drives.sdo_timeout_s 0.05 s, not the shipped 0.3: a drive that does not come back is asked three
    # times per SDO, which only makes that case slower
    r = rig(NO_SOFT_START, Parameter("drives.sdo_timeout_s", value=0.05))
    r.start()
    r.command = [1.0, 1.0]
    assert r.spin_until(lambda: all(s is State.OPERATION_ENABLED for s in r.emulated_states()))
    nmt = can.Bus(interface="virtual", channel=r.node.config.channel)
    try:
        nmt.send(can.Message(arbitration_id=0x000, data=bytes([0x81, 2]), is_extended_id=False))   # reset node 2
        assert r.spin_until(lambda: r.node.fault is not None and "rebooted" in r.node.fault), r.node.fault
    finally:
        nmt.shutdown()
    assert "drive 2 rebooted" in r.node.fault
    drive = r.bus.drives[1]
    assert drive.nmt is NmtState.PRE_OPERATIONAL and r.bus.drives[0].nmt is NmtState.OPERATIONAL
    if not comes_back:
        drive.inject("silent")
        resp = r.call("reset_fault")
        assert not resp.success and "drive 2 did not come back" in resp.message
        assert "rebooted" in (r.node.fault or "")
        return
    t0 = time.monotonic()
    resp = r.call("reset_fault")
    assert resp.success and "configured drive 2 again after a reboot" in resp.message, resp.message
    assert r.spin_until(lambda: all(s is State.OPERATION_ENABLED for s in r.emulated_states()), 10.0)
    print(f"rebooted drive back in operation enabled {(time.monotonic() - t0) * 1000:.0f} ms after the reset request")
    assert drive.nmt is NmtState.OPERATIONAL
    # it acts on the set points again, as drive 1 does (polarity -1: joint +1 A is motor -1 A; the
    # set point in per mille of the rated torque rounds 1 A to 1.005 A)
    other = r.bus.drives[0]
    assert r.spin_until(lambda: r.log[-1][1] == [1.0, 1.0] and abs(drive.current_a) > 0.9
                        and abs(abs(drive.current_a) - abs(other.current_a)) < 1e-9, 5.0), drive.current_a
    assert r.node.fault is None


def test_a_reset_that_meets_a_present_cause_latches_again_and_a_second_reset_recovers(rig):
    """CiA 402 resets on the rising edge of bit 7 only. With the fault's cause still there at the
    edge the drive stays in Fault: the driver must say so (a fault latched, not OK with a drive in
    Fault) and take a second reset, which makes a new edge once the cause is gone."""
    r = rig(NO_SOFT_START)
    r.start()
    r.command = [1.0, 1.0]
    assert r.spin_until(lambda: all(s is State.OPERATION_ENABLED for s in r.emulated_states()))
    drive = r.bus.drives[0]
    drive.inject("fault_cause")
    assert r.spin_until(lambda: r.node.fault is not None)
    assert r.call("reset_fault").success
    assert r.spin_until(lambda: r.node.fault is not None and "did not clear" in r.node.fault, 3.0), \
        r.node.fault
    assert r.emulated_states()[0] is State.FAULT
    drive.clear("fault_cause")
    r.spin_for(0.05)
    assert r.emulated_states()[0] is State.FAULT     # no new edge: still in Fault
    assert r.call("reset_fault").success
    assert r.spin_until(lambda: all(s is State.OPERATION_ENABLED for s in r.emulated_states()))
    assert r.spin_until(lambda: r.log[-1][1] == [1.0, 1.0])
    assert r.node.fault is None
    # the reset went out as an edge: bit 7 low in a cycle before each cycle it was high
    words = [cw[0] for _, _, cw in r.log]
    rises = [i for i in range(1, len(words)) if words[i] & 0x80 and not words[i - 1] & 0x80]
    assert len(rises) >= 2 and all(not words[i - 1] & 0x80 for i in rises)


def test_emcy_by_class_a_warning_is_shown_an_error_reset_is_logged_an_error_stops(rig):
    from hop_driver.protocol import Cob, Emcy, encode_emcy

    r = rig(NO_SOFT_START)
    r.start()
    r.command = [1.0, 1.0]
    assert r.spin_until(lambda: all(s is State.OPERATION_ENABLED for s in r.emulated_states()))
    drive = r.bus.drives[0]
    drive._send(Cob.EMCY + drive.node_id, encode_emcy(Emcy(0x8120, 0x11, b"")))   # CAN error passive
    drive._send(Cob.EMCY + drive.node_id, encode_emcy(Emcy(0x0000, 0x00, b"")))   # error reset
    assert r.spin_until(lambda: r.node.status_values()["emcy_warnings"] == 1)
    # the commands still go through (waited for: a cycle more than command_timeout_s after the last
    # command it got, on a loaded machine, rightly sends zero)
    assert r.spin_until(lambda: r.log[-1][1] == [1.0, 1.0])
    assert r.node.fault is None
    assert "error passive" in r.node.status_values()["last_warning"]
    drive._send(Cob.EMCY + drive.node_id, encode_emcy(Emcy(0x4310, 0x09, b"")))   # drive temperature
    assert r.spin_until(lambda: r.node.fault is not None)
    assert "EMCY 0x4310" in r.node.fault


def test_configure_disables_a_drive_left_enabled_and_sets_up_what_it_does_not_use(rig):
    """A drive still enabled from an earlier run (its old set point acting) is disabled and its set
    point zeroed before the PDOs start; the PDOs we do not use are disabled; our TPDOs say "no RTR"
    (COB-ID bit 30); 0x60C2 is the cycle."""
    from hop_driver.protocol import UNUSED_PDOS, Obj

    r = rig(NO_SOFT_START)

    def as_an_earlier_run_left_them(drives):   # enabled, 300 per mille
        for d in drives:
            d.state, d.target_permille = State.OPERATION_ENABLED, 300

    r.bus.prepare = as_an_earlier_run_left_them
    r.start()
    for d in r.bus.drives:
        assert d.state_at_start is State.SWITCH_ON_DISABLED and d.target_at_start == 0
        for comm, base in UNUSED_PDOS:   # disabled; a TPDO's with bit 30 (no RTR) too
            no_rtr = 0x4000_0000 if comm >= Obj.TPDO1_COMM else 0
            assert struct.unpack("<I", d.od[(comm, 1)])[0] == 0x8000_0000 | no_rtr | (base + d.node_id)
        # ours valid, the TPDOs without RTR (drives without RTR support refuse it), RPDO bit 30 reserved
        assert struct.unpack("<I", d.od[(Obj.TPDO1_COMM, 1)])[0] == 0x4000_0000 | (0x180 + d.node_id)
        assert struct.unpack("<I", d.od[(Obj.TPDO2_COMM, 1)])[0] == 0x4000_0000 | (0x280 + d.node_id)
        assert struct.unpack("<I", d.od[(Obj.RPDO1_COMM, 1)])[0] == 0x200 + d.node_id
        assert struct.unpack("<B", d.od[(Obj.INTERPOLATION_PERIOD, 1)])[0] == 2
        assert struct.unpack("<b", d.od[(Obj.INTERPOLATION_PERIOD, 2)])[0] == -3


def test_the_torque_set_point_is_per_mille_of_the_rated_torque_and_the_drive_limit_is_reported(rig):
    """0x6071 is per mille of 0x6076 (here 2.0 N m, not 0.1 N m/A x 15 A); a drive whose 0x6072
    allows only 20 A clamps a 30 A command, and the driver says so."""
    r = rig(NO_SOFT_START, Parameter("emulator.rated_torque_nm", value=2.0),
            Parameter("emulator.max_torque_permille", value=1000.0))   # 2.0 N m = 20 A
    r.start()
    assert r.node.master.rated_torque_nm == [2.0, 2.0]
    assert r.node.master.drive_max_current_a == [pytest.approx(20.0)] * 2
    assert r.node.master.to_permille(0, 5.0) == 250   # 5 A x 0.1 N m/A / 2.0 N m
    r.command = [5.0, 0.0]
    assert r.spin_until(lambda: abs(r.bus.drives[0].current_a - 5.0) < 1e-9)
    r.command = [30.0, 0.0]
    assert r.spin_until(lambda: r.node.status_values()["drive_limit_cycles"] > 0 or
                        abs(r.bus.drives[0].current_a - 20.0) < 1e-9)
    assert abs(r.bus.drives[0].current_a) <= 20.0 + 1e-9


def test_an_sdo_that_times_out_is_retried(rig):
    """A drive that does not answer its first SDOs (still booting) is configured on the retry."""
    r = rig(NO_SOFT_START, Parameter("drives.sdo_timeout_s", value=0.05))
    r.bus.prepare = lambda drives: drives[1].inject("sdo_timeout", count=2)
    r.start()
    assert r.spin_until(lambda: all(s is State.OPERATION_ENABLED for s in r.emulated_states()))


def test_the_shutdown_disables_with_syncs_one_cycle_apart(rig):
    r = rig(NO_SOFT_START)
    r.start()
    r.command = [1.0, 1.0]
    assert r.spin_until(lambda: all(s is State.OPERATION_ENABLED for s in r.emulated_states()))
    before = len(r.log)
    r.node.on_exit()
    last = r.log[before:]
    assert len(last) >= 3 and all(cw == [0, 0] and cur == [0.0, 0.0] for _, cur, cw in last[-3:])
    gaps = np.diff(r.sent_s[-3:])
    assert np.all(gaps >= 0.9 * r.node.config.cycle_period_s), gaps


def test_soft_start_ramps_the_current(rig):
    # the ramp reaches 40 A after 8 s, so 5 A after 1 s: a second of cycles in which the command is
    # ramped, so that a loaded machine, whose first commands may come late and be zeroed by the
    # command timeout, still shows the ramp (with 1 s to 40 A the 5 A came after 125 ms, and once
    # no command got through before that)
    r = rig(Parameter("safety.soft_start_s", value=8.0))
    r.command = [5.0, 5.0]   # small enough to stay inside the joint limits while it ramps
    r.start()
    # until the command got through once (not "the last cycle": on a loaded machine a late
    # command is zeroed by the command timeout now and then, while the joints keep moving)
    assert r.spin_until(lambda: any(c == [5.0, 5.0] for _, c, _ in r.log), 10.0)
    activated = r.node.safety.activated_t_s
    assert r.node.fault is None, r.node.fault
    ramping = [c[0] for t, c, _ in r.log if 0.0 < c[0] < 5.0]
    assert ramping   # it ramped, then reached the command
    for t, current, _ in r.log:
        assert abs(current[0]) <= min(5.0, 40.0 * max(t - activated, 0.0) / 8.0) + 1e-6


def test_lifecycle_invalid_transition_is_refused_and_deactivate_disables(rig):
    r = rig(NO_SOFT_START)
    cli = r.client.create_client(ChangeState, "/hop_driver/change_state")
    assert cli.wait_for_service(timeout_sec=5)
    future = cli.call_async(ChangeState.Request(transition=Transition(id=Transition.TRANSITION_ACTIVATE)))
    assert r.spin_until(future.done, 5) and future.result().success is False   # unconfigured: refused, node alive
    r.start()
    r.command = [2.0, 2.0]
    assert r.spin_until(lambda: all(s is State.OPERATION_ENABLED for s in r.emulated_states()))
    r.node.trigger_deactivate()
    r.spin_for(0.1)
    assert r.log[-1][1] == [0.0, 0.0]
    assert all(s is State.SWITCH_ON_DISABLED for s in r.emulated_states())
    r.node.trigger_cleanup()
    assert r.node.master is None


@pytest.mark.parametrize("fault,count,error", [("sdo_abort", 1, "refused"), ("sdo_timeout", 99, "no answer")])
def test_configure_tells_a_refused_sdo_from_one_without_an_answer(fault, count, error):
    """A drive that aborts an SDO is there and says no (SdoRefusedError with its abort code, not
    retried); one that does not answer timed out (DriveTimeoutError, after the retries)."""
    from hop_driver.master import DriveTimeoutError, SdoRefusedError

    drives = InProcessDrives()
    drives.prepare = lambda ds: ds[1].inject(fault, count=count)
    config = DriverConfig(interface="virtual", channel=f"cfg{next(CHANNELS)}", sdo_timeout_s=0.02)
    master = ElmoMaster(config, drives)
    master.open()
    try:
        with pytest.raises((SdoRefusedError, DriveTimeoutError)) as raised:
            master.configure()
    finally:
        master.close()
    if error == "refused":
        assert type(raised.value) is SdoRefusedError and raised.value.abort_code == 0x0800_0022
        assert drives.drives[1].faults.get("sdo_abort", 0) == 0          # one abort, no retry
    else:
        assert type(raised.value) is DriveTimeoutError
        assert "failed 3 times" in str(raised.value)


def test_profile_torque_where_the_drive_has_no_cyclic_synchronous_torque():
    import struct

    from hop_driver.protocol import Obj

    drives = InProcessDrives()
    master = ElmoMaster(DriverConfig(interface="virtual", channel=f"cfg{next(CHANNELS)}"), drives)
    master.open()
    try:
        for drive in drives.drives:
            drive.od[(Obj.SUPPORTED_MODES, 0)] = struct.pack("<I", 1 << 3)   # profile torque only
        master.configure()
        assert master.mode == 4
        assert all(d.od[(Obj.MODES_OF_OPERATION, 0)] == bytes([4]) for d in drives.drives)
    finally:
        master.close()


def test_bad_commands_are_rejected_counted_and_not_applied(rig):
    r = rig(NO_SOFT_START)
    r.start()
    r.command = [2.0, 2.0]
    assert r.spin_until(lambda: r.log and r.log[-1][1] == [2.0, 2.0])
    for k, bad in enumerate(([5.0], [5.0, 5.0, 5.0], [float("nan"), 5.0], [float("inf"), 5.0]), 1):
        r.command = bad   # until the driver has rejected it (counted, not timed: a busy machine delivers late)
        assert r.spin_until(lambda: r.node.status_values()["rejected_commands"] >= k)
    r.command = None
    assert all(abs(c) <= 2.0 for _, cur, _ in r.log for c in cur)


class ReceiveStall:
    """Holds the master's CAN receive thread inside a callback while armed, as a starved thread
    would be held: frames on time on the bus reach the driver late."""

    def __init__(self, master) -> None:

        from hop_driver.protocol import Cob

        self.release = threading.Event()
        self.entered = threading.Event()
        self.armed = False
        self._handler = master.receiver.fast[Cob.SYNC]   # the SYNC echo's handler, held up first
        master.receiver.fast[Cob.SYNC] = self._on_sync

    def _on_sync(self, can_id, data, timestamp) -> None:
        if self.armed:
            self.armed = False
            self.entered.set()
            self.release.wait(5.0)
        self._handler(can_id, data, timestamp)


def test_a_stalled_receive_thread_is_not_a_silent_drive(rig):
    """TPDOs that were on time on the bus but reach the driver late (its receive thread starved,
    seen with real drives under load: 24-61 ms) are not a silent drive: the watchdog counts SYNCs
    in bus order. Here the receive thread (and the cycle on it) is held while SYNCs go on out on
    its bus, as socketcan's kernel sends them (counted: tpdo_timeout_cycles + 10 of them, and the
    drives answer each); then it takes the backlog in bus order."""
    r = rig(NO_SOFT_START)
    r.start()
    assert r.spin_until(lambda: all(s is State.OPERATION_ENABLED for s in r.emulated_states()))
    r.command = [1.0, 1.0]
    master = r.node.master
    stall = ReceiveStall(master)
    stall.armed = True
    assert r.spin_until(stall.entered.is_set)
    cycles = master.cycles
    try:
        for _ in range(r.node.config.tpdo_timeout_cycles + 10):   # the kernel's SYNCs; the drives answer
            master.bus.send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))
        assert master.cycles == cycles            # no cycle ran while its thread was held
    finally:
        stall.release.set()
    assert r.spin_until(lambda: master.cycles > cycles + 20)
    assert r.node.fault is None, r.node.fault
    assert all(s is State.OPERATION_ENABLED for s in r.emulated_states())
    # the commands go through again (waited for: a cycle more than command_timeout_s after the last
    # command it got, on a loaded machine, rightly sends zero; seen in CI)
    assert r.spin_until(lambda: r.log[-1][1] == [1.0, 1.0])
    assert r.node.fault is None


def test_a_receive_thread_stalled_too_long_latches(rig):
    """Joint states older than drives.receive_lag_timeout_s must not drive the motors: the cycle,
    on the receive thread, held past it, latches before it sends anything."""
    r = rig(NO_SOFT_START, Parameter("drives.receive_lag_timeout_s", value=0.05))
    r.start()
    assert r.spin_until(lambda: all(s is State.OPERATION_ENABLED for s in r.emulated_states()))
    r.command = [1.0, 1.0]
    assert r.spin_until(lambda: r.log and r.log[-1][1] == [1.0, 1.0])
    stall = ReceiveStall(r.node.master)
    stall.armed = True
    assert r.spin_until(stall.entered.is_set)
    sent = len(r.log)
    try:
        time.sleep(0.06)   # past the 0.05 s above (a loaded machine only makes it longer)
    finally:
        stall.release.set()
    assert r.spin_until(lambda: r.node.fault is not None)
    assert "receive path" in r.node.fault
    assert r.log[sent][1] == [0.0, 0.0] and r.log[sent][2] == [0, 0]   # the first set point after it
    r.spin_for(0.05)
    assert r.log[-1][1] == [0.0, 0.0] and r.log[-1][2] == [0, 0]


def test_a_lost_tpdo1_is_detected(rig):
    """TPDO2 (statusword, current) still comes, TPDO1 (position, velocity) does not: the joint
    state is frozen, which is a silent drive as much as a missing TPDO2."""
    r = rig(NO_SOFT_START)
    r.start()
    r.command = [1.0, 1.0]
    assert r.spin_until(lambda: all(s is State.OPERATION_ENABLED for s in r.emulated_states()))
    r.bus.drives[1].inject("missing_tpdo1", count=200)
    assert r.spin_until(lambda: r.node.fault is not None)
    assert "drive 2 silent" in r.node.fault
    r.spin_for(0.05)
    assert r.log[-1][1] == [0.0, 0.0]


def test_composed_with_the_vmc_the_command_comes_by_direct_hand_off(rig):
    """hop-composed's direct hand-off (DriverNode.use_local_controller with VmcNode.answer): each
    sample goes to the VMC on the bus's thread and its answer goes out at the next cycles, through
    the same safety layer; /hop/current_cmd from anyone else (here 7 A) is not read; the VMC still
    publishes its commands, stamped with the sample's stamp; a controller that raises sends no
    command: the current goes to zero (command timeout) and the disable watchdog latches its fault,
    and the bus thread lives on."""
    from hop_vmc.config import config_path, load_parameters
    from hop_vmc.node import VmcNode

    # the receive-lag watch at 2 s (not 0.1 s): the fault this test waits for is the command
    # watchdog's, and a test machine's stall of 0.1 s (seen once in CI) would latch the other first
    r = rig(NO_SOFT_START, Parameter("drives.receive_lag_timeout_s", value=2.0))
    robot = load_parameters(config_path("robot.yaml"))
    vmc = VmcNode(context=r.ctx, joint_states_topic=False,
                  parameter_overrides=[Parameter(k, value=v) for k, v in robot.items()
                                       if k.startswith(("leg.", "actuator.", "flight_vmc.", "vmc."))])
    r.executor.add_node(vmc)
    published: list[list[float]] = []
    r.client.create_subscription(Float64MultiArray, "/hop/current_cmd", lambda m: published.append(list(m.data)),
                                 CONTROL_QOS)
    r.command = [7.0, 7.0]                   # a foreign publisher on /hop/current_cmd
    handed: list[tuple[float, ...]] = []

    def answer(msg):
        command, publish = vmc.answer(msg)
        handed.append(tuple(round(v, 9) for v in command.data))
        return command, publish

    try:
        r.node.use_local_controller(answer)
        r.start()
        assert r.spin_until(lambda: all(s is State.OPERATION_ENABLED for s in r.emulated_states()), 10.0)
        assert r.spin_until(lambda: sum(1 for _, c, _ in r.log if any(c)) > 100, 20.0)
        sent = [tuple(round(v, 9) for v in c) for _, c, _ in r.log if any(c)]
        assert all(max(abs(v) for v in c) < 7.0 for c in sent)          # the topic's 7 A never went out
        assert all(c in set(handed) for c in sent), (sent[:5], handed[:5])
        assert r.spin_until(lambda: any(c != [7.0, 7.0] for c in published), 5.0)   # the VMC publishes
        assert r.node.status_values()["controller_errors"] == 0

        def broken(msg):
            raise RuntimeError("controller bug")

        r.node.use_local_controller(broken)
        assert r.spin_until(lambda: r.node.status_values()["controller_errors"] > 50, 10.0)
        assert r.spin_until(lambda: r.log[-1][1] == [0.0, 0.0], 5.0)    # the command timeout zeroes it
        assert r.spin_until(lambda: r.node.fault is not None, 10.0), r.node.status_values()
        assert "command" in r.node.fault
        n = len(r.states)
        assert r.spin_until(lambda: len(r.states) > n + 20, 5.0)          # the bus thread still publishes
    finally:
        r.node.on_exit()                      # the bus thread first: it calls into the VMC
        r.executor.remove_node(vmc)
        vmc.destroy_node()


def test_autostart_configures_once_the_expected_readers_of_the_joint_states_have_matched(rig):
    """launch/robot.py tells the driver how many readers /joint_states will have
    (autostart_subscribers): the drives are configured (and watch our heartbeat) only once they
    have matched and settled, not while a reader joins the 500 Hz stream. One reader of two: not
    configured; the second: configured, then activated as the commands arrive."""
    r = rig(Parameter("autostart", value=True), Parameter("autostart_subscribers", value=2), NO_SOFT_START)
    assert r.spin_until(lambda: r.node.count_subscribers("/joint_states") >= 1, 30.0)
    r.spin_for(1.0)   # well inside the shipped 10 s timeout and past the 0.5 s settle
    assert r.node.master is None
    second: list[JointState] = []
    r.client.create_subscription(JointState, "/joint_states", second.append, CONTROL_QOS)
    assert r.spin_until(lambda: r.node.master is not None, 30.0)
    assert r.spin_until(lambda: r.node.status_values()["enabled"] and len(second) > 0, 30.0)


def test_autostart_configures_after_its_timeout_with_fewer_readers(rig):
    """Readers that never come (a layout counted wrong, a recorder that failed): configured after
    autostart_subscriber_timeout_s all the same (here 0.5 s instead of the shipped 10 s, so that
    the test is short)."""
    r = rig(Parameter("autostart", value=True), Parameter("autostart_subscribers", value=5),
            Parameter("autostart_subscriber_timeout_s", value=0.5), NO_SOFT_START)
    assert r.spin_until(lambda: r.node.master is not None, 30.0)
