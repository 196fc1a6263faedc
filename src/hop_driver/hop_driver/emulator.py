"""An emulated Elmo CiA 402 drive on a python-can bus, for machines without CAN hardware.

It answers as the real drive does, for what the driver uses: NMT, expedited SDO upload and
download of the objects in `OD_DEFAULTS`, the CiA 402 power state machine driven by the RPDO's
controlword, at every SYNC (when operational) the set point applied, the motor model stepped and
TPDO1/TPDO2 sent, a heartbeat every producer time, and EMCY on faults. Behind it a motor: current
-> torque (N C i) -> joint inertia with viscous and static friction and a spring-like load.

Faults on request (`inject`): "emcy" (EMCY 0x2310 and FAULT), "fault_bit" (FAULT, no EMCY),
"silent" (answers nothing, no heartbeat), "missing_tpdo" (skips the next n TPDO pairs),
"missing_tpdo1" (sends TPDO2 but not TPDO1 for the next n SYNCs), "late_tpdo" (sends each TPDO
pair one SYNC late), "no_heartbeat" (everything but the heartbeat), "fault_cause" (FAULT with
EMCY 0x2310, and the cause stays until clear("fault_cause"): a reset edge while it lasts leaves
the drive in FAULT). As in CiA 402, a fault is reset on the rising edge of controlword bit 7
only, and the reset is announced with EMCY 0x0000 ("error reset"). "sdo_timeout" (leaves the next n
SDO downloads unanswered, as a drive still booting). The set point 0x6071 is per mille of the
rated torque 0x6076 and is clamped to 0x6072/0x6073, with statusword bit 11 set while it is.

Timing as on a real bus: a real drive answers a SYNC within microseconds, before the master's next
frame, whatever the master's computer is doing. A thread of our own process cannot promise that
(a busy 2-core machine starves it for tens of milliseconds, and the drive then looks silent). So
the drive has no thread: `poll()` takes every frame waiting on its bus and answers it, and the
master's bus (`PolledBus`) calls it right after each frame it sends. The answers are then on the
bus in the order real drives would put them there, and the master's watchdogs, which count in
that order, see exactly what they would see on the robot.
"""

from __future__ import annotations

import math
import struct
import threading
import time
from dataclasses import dataclass
from typing import Any, Sequence

import can

from hop_driver.protocol import (
    EMCY_HEARTBEAT, INTERPOLATION_PERIOD_EXPONENT, STATUSWORD_LIMIT_ACTIVE, STATUSWORD_OF, UNUSED_PDOS, Cob, Emcy, Mode,
    Nmt, NmtState, Obj, State, Tpdo1, Tpdo2, decode_rpdo1, drive_next_state, encode_emcy, encode_tpdo1, encode_tpdo2)

SDO_ABORT_NOT_FOUND = 0x0602_0000
SDO_ABORT_COMMAND = 0x0504_0001
EMCY_OVERCURRENT = 0x2310
MODEL_SUBSTEPS = 10


@dataclass(frozen=True)
class MotorModel:
    """The joint behind the emulated drive (output side)."""

    gear_ratio: float = 31.0
    torque_constant_nm_per_a: float = 0.1
    rated_current_a: float = 15.0
    max_current_a: float = 40.0
    inertia_kgm2: float = 0.05
    viscous_nms_per_rad: float = 0.35
    static_nm: float = 1.5
    friction_velocity_eps_rad_s: float = 0.05
    load_stiffness_nm_per_rad: float = 20.0
    encoder_counts_per_rev: float = 16384.0   # motor side
    polarity: int = 1
    zero_offset_rad: float = 0.0
    initial_position_rad: float = 0.0
    rated_torque_nm: float = 0.0          # 0x6076, motor side; 0: torque constant x rated current
    max_torque_permille: float = 0.0      # 0x6072; 0: what max_current_a gives

    @property
    def rated_torque(self) -> float:
        return self.rated_torque_nm or self.torque_constant_nm_per_a * self.rated_current_a


def od_defaults(motor: MotorModel) -> dict[tuple[int, int], bytes]:
    return {
        (Obj.ERROR_REGISTER, 0): b"\0",
        (Obj.COMM_CYCLE_PERIOD, 0): struct.pack("<I", 2000),
        (Obj.HEARTBEAT_PRODUCER, 0): struct.pack("<H", 0),
        (Obj.ERROR_CODE, 0): struct.pack("<H", 0),
        (Obj.MODES_OF_OPERATION, 0): struct.pack("<b", 0),
        (Obj.MODES_DISPLAY, 0): struct.pack("<b", 0),
        (Obj.MOTOR_RATED_CURRENT, 0): struct.pack("<I", int(round(motor.rated_current_a * 1000))),
        (Obj.MOTOR_RATED_TORQUE, 0): struct.pack("<I", int(round(motor.rated_torque * 1000))),
        (Obj.MAX_TORQUE, 0): struct.pack("<H", int(round(motor.max_torque_permille or motor.max_current_a
                                                           * motor.torque_constant_nm_per_a / motor.rated_torque * 1000))),
        (Obj.MAX_CURRENT, 0): struct.pack("<H", int(round(motor.max_current_a / motor.rated_current_a * 1000))),
        (Obj.CONTROLWORD, 0): struct.pack("<H", 0),
        (Obj.TARGET_TORQUE, 0): struct.pack("<h", 0),
        (Obj.TORQUE_SLOPE, 0): struct.pack("<I", 0),
        (Obj.INTERPOLATION_PERIOD, 1): struct.pack("<B", 1),
        (Obj.INTERPOLATION_PERIOD, 2): struct.pack("<b", INTERPOLATION_PERIOD_EXPONENT),
        # PDOs we do not use, valid as a drive may come: the master must disable them
        **{(comm, 1): struct.pack("<I", base) for comm, base in UNUSED_PDOS},
        (Obj.SUPPORTED_MODES, 0): struct.pack("<I", (1 << (Mode.PROFILE_TORQUE - 1)) | (1 << (Mode.CYCLIC_SYNC_TORQUE - 1))),
        (Obj.CONSUMER_HEARTBEAT, 0): struct.pack("<B", 1),
        (Obj.CONSUMER_HEARTBEAT, 1): struct.pack("<I", 0),
        (Obj.ABORT_CONNECTION, 0): struct.pack("<h", 0),
        **{(idx, sub): struct.pack("<I", 0) for idx in (Obj.RPDO1_COMM, Obj.TPDO1_COMM, Obj.TPDO2_COMM) for sub in (1, 2)},
        **{(idx, sub): struct.pack("<I", 0) for idx in (Obj.RPDO1_MAP, Obj.TPDO1_MAP, Obj.TPDO2_MAP) for sub in range(0, 9)},
    }


class EmulatedDrive:
    """One drive. On a python-can bus of its own (`channel`, in-process, answered through
    PolledBus), or, with `send`, on a Hub in the drives' own process (hop-emulated-drives): then
    frames come in through on_message_received and `tick()` keeps the drive's own clock
    (heartbeat producer by time, heartbeat consumer 0x1016 with the reaction 0x6007), as a
    real drive does whatever the master's computer does."""

    def __init__(self, node_id: int, channel: str, motor: MotorModel, interface: str = "virtual",
                 send: Any = None) -> None:
        self.node_id = node_id
        self.motor = motor
        self.od = od_defaults(motor)
        self.nmt = NmtState.PRE_OPERATIONAL
        self.state = State.SWITCH_ON_DISABLED
        self.controlword = 0
        self.state_at_start: State | None = None   # power state and set point when NMT start came
        self.target_at_start = 0
        self.limit_active = False                  # the set point was clamped (statusword bit 11)
        self._last_controlword = 0   # as applied at the previous SYNC (bit 7's edge)
        self.target_permille = 0
        self.q = motor.initial_position_rad
        self.qd = 0.0
        self.current_a = 0.0
        self.sync_count = 0
        self.faults: dict[str, int] = {}
        self._pending: list[tuple[int, bytes]] = []
        self._lock = threading.RLock()
        self.timed = send is not None          # keeps its own clock (tick)
        self._send_fn = send
        self.bus = None if send is not None else can.Bus(interface=interface, channel=channel, receive_own_messages=False)
        self._master_heartbeat_s: float | None = None   # last heartbeat of the consumed node (monotonic)
        self._heartbeat_sent_s = 0.0
        self._last_sync_s = 0.0
        self.events: list[str] = []   # what happened, for the drives' process to print
        self._send(Cob.HEARTBEAT + node_id, bytes([NmtState.BOOTUP]))

    # --- plumbing
    def _send(self, cob_id: int, data: bytes) -> None:
        msg = can.Message(arbitration_id=cob_id, data=data, is_extended_id=False)
        if self._send_fn is not None:
            self._send_fn(msg)
        else:
            self.bus.send(msg)

    def close(self) -> None:
        if self.bus is not None:
            self.bus.shutdown()

    def tick(self, now_s: float) -> None:
        """The drive's own clock (timed drives only): heartbeat producer, heartbeat consumer."""
        with self._lock:
            if "silent" in self.faults:
                return
            heartbeat_s = struct.unpack("<H", self.od[(Obj.HEARTBEAT_PRODUCER, 0)])[0] / 1000.0
            # while SYNCs come, the heartbeat follows them (_on_sync): this process may run late
            # (a real drive's clock does not), and the master counts our heartbeat's age in its
            # SYNCs; without SYNCs, the wall clock
            if (heartbeat_s and "no_heartbeat" not in self.faults and now_s - self._heartbeat_sent_s >= heartbeat_s
                    and now_s - self._last_sync_s >= heartbeat_s):
                self._heartbeat_sent_s = now_s
                self._send(Cob.HEARTBEAT + self.node_id, bytes([self.nmt]))
            consumer = struct.unpack("<I", self.od[(Obj.CONSUMER_HEARTBEAT, 1)])[0]
            time_ms = consumer & 0xFFFF
            if time_ms and self._master_heartbeat_s is not None and now_s - self._master_heartbeat_s > time_ms / 1000.0:
                silent_ms = (now_s - self._master_heartbeat_s) * 1000.0
                self._master_heartbeat_s = None   # one event; monitoring again from the next heartbeat
                self._heartbeat_event(silent_ms)

    def _heartbeat_event(self, silent_ms: float) -> None:
        """CiA 301 heartbeat event: EMCY 0x8130, then the reaction of 0x6007."""
        option = struct.unpack("<h", self.od[(Obj.ABORT_CONNECTION, 0)])[0]
        self._send(Cob.EMCY + self.node_id, encode_emcy(Emcy(EMCY_HEARTBEAT, 0x11, b"")))
        if option == 1:
            self.state = State.FAULT
            self.od[(Obj.ERROR_CODE, 0)] = struct.pack("<H", EMCY_HEARTBEAT)
        elif option == 2:
            self.state = State.SWITCH_ON_DISABLED
        elif option == 3 and self.state is State.OPERATION_ENABLED:
            self.state = State.QUICK_STOP_ACTIVE
        self.target_permille = 0
        self.current_a = 0.0
        self.events.append(f"drive {self.node_id}: heartbeat of the master missing for {silent_ms:.1f} ms: "
                           f"EMCY 0x8130, 0x6007 = {option}, now {self.state.value}")

    def poll(self) -> None:
        """Take and answer every frame waiting on the bus (PolledBus calls this after each send)."""
        with self._lock:
            while (msg := self.bus.recv(0.0)) is not None:
                self.on_message_received(msg)

    def inject(self, fault: str, count: int = 1) -> None:
        """Start a fault (see module docstring); count = how many TPDO pairs for missing_tpdo."""
        with self._lock:
            if fault in ("emcy", "fault_bit"):
                self._enter_fault(EMCY_OVERCURRENT, send=fault == "emcy")
            elif fault == "fault_cause":
                self.faults[fault] = 1
                self._enter_fault(EMCY_OVERCURRENT, send=True)
            else:
                self.faults[fault] = count

    def clear(self, fault: str) -> None:
        with self._lock:
            self.faults.pop(fault, None)

    def _enter_fault(self, code: int, send: bool) -> None:
        self.state = State.FAULT
        self.od[(Obj.ERROR_CODE, 0)] = struct.pack("<H", code)
        self.od[(Obj.ERROR_REGISTER, 0)] = b"\x01"
        if send:
            self._send(Cob.EMCY + self.node_id, encode_emcy(Emcy(code, 0x01, b"")))

    # --- the bus
    def on_message_received(self, msg: can.Message) -> None:
        with self._lock:
            if "silent" in self.faults:
                return
            cob = msg.arbitration_id
            consumer = struct.unpack("<I", self.od[(Obj.CONSUMER_HEARTBEAT, 1)])[0]
            if consumer and cob == Cob.HEARTBEAT + (consumer >> 16 & 0x7F):
                self._master_heartbeat_s = time.monotonic()
            if cob == Cob.NMT:
                self._on_nmt(msg.data)
            elif cob == Cob.SDO_RX + self.node_id:
                self._on_sdo(bytes(msg.data))
            elif cob == Cob.RPDO1 + self.node_id and self.nmt == NmtState.OPERATIONAL:
                rpdo = decode_rpdo1(msg.data)
                self.controlword, self.target_permille = rpdo.controlword, rpdo.target_torque_permille
            elif cob == Cob.SYNC:
                self._on_sync()

    def _on_nmt(self, data: bytes) -> None:
        if len(data) < 2 or data[1] not in (0, self.node_id):
            return
        command = data[0]
        if command == Nmt.START:
            self.nmt = NmtState.OPERATIONAL
            self.state_at_start, self.target_at_start = self.state, self.target_permille
        elif command == Nmt.STOP:
            self.nmt = NmtState.STOPPED
        elif command == Nmt.PRE_OPERATIONAL:
            self.nmt = NmtState.PRE_OPERATIONAL
        elif command in (Nmt.RESET_NODE, Nmt.RESET_COMMUNICATION):
            self.nmt = NmtState.PRE_OPERATIONAL
            self._send(Cob.HEARTBEAT + self.node_id, bytes([NmtState.BOOTUP]))

    def _on_sdo(self, req: bytes) -> None:
        ccs = req[0] >> 5
        index, sub = struct.unpack_from("<HB", req, 1)
        key = (index, sub)
        reply = Cob.SDO_TX + self.node_id
        if ccs == 1:   # initiate download, expedited only (all our objects are <= 4 bytes)
            if not req[0] & 0x02:
                self._send(reply, struct.pack("<BHBI", 0x80, index, sub, SDO_ABORT_COMMAND))
                return
            size = 4 - ((req[0] >> 2) & 0x3) if req[0] & 0x01 else 4
            if key not in self.od:
                self._send(reply, struct.pack("<BHBI", 0x80, index, sub, SDO_ABORT_NOT_FOUND))
                return
            if "sdo_timeout" in self.faults:   # booting: no answer yet
                self.faults["sdo_timeout"] -= 1
                if self.faults["sdo_timeout"] <= 0:
                    del self.faults["sdo_timeout"]
                return
            self.od[key] = req[4:4 + size]
            if key == (Obj.MODES_OF_OPERATION, 0):
                self.od[(Obj.MODES_DISPLAY, 0)] = req[4:5]
            elif key == (Obj.CONTROLWORD, 0):
                self.controlword = struct.unpack("<H", req[4:6])[0]
                if self.state is not State.FAULT:
                    self.state = drive_next_state(self.state, self.controlword)
            elif key == (Obj.TARGET_TORQUE, 0):
                self.target_permille = struct.unpack("<h", req[4:6])[0]
            self._send(reply, struct.pack("<BHB4x", 0x60, index, sub))
        elif ccs == 2:   # initiate upload
            if key == (Obj.STATUSWORD, 0):
                value = struct.pack("<H", STATUSWORD_OF[self.state])
            elif key not in self.od:
                self._send(reply, struct.pack("<BHBI", 0x80, index, sub, SDO_ABORT_NOT_FOUND))
                return
            else:
                value = self.od[key]
            n = len(value)
            self._send(reply, struct.pack("<BHB", 0x43 | ((4 - n) << 2), index, sub) + value.ljust(4, b"\0"))
        elif ccs == 4:   # the client aborted the transfer: nothing to answer
            return
        else:
            self._send(reply, struct.pack("<BHBI", 0x80, index, sub, SDO_ABORT_COMMAND))

    def _period_s(self) -> float:
        return struct.unpack("<I", self.od[(Obj.COMM_CYCLE_PERIOD, 0)])[0] * 1e-6 or 0.002

    def _on_sync(self) -> None:
        self.sync_count += 1
        period = self._period_s()
        heartbeat_ms = struct.unpack("<H", self.od[(Obj.HEARTBEAT_PRODUCER, 0)])[0]
        if self.timed:
            self._last_sync_s = time.monotonic()
        if (heartbeat_ms and "no_heartbeat" not in self.faults
                and (self.sync_count * period * 1000.0) % heartbeat_ms < period * 1000.0):
            self._heartbeat_sent_s = self._last_sync_s
            self._send(Cob.HEARTBEAT + self.node_id, bytes([self.nmt]))
        if self.nmt != NmtState.OPERATIONAL:
            return
        rising = bool(self.controlword & 0x80) and not self._last_controlword & 0x80
        self._last_controlword = self.controlword
        if self.state is not State.FAULT:
            self.state = drive_next_state(self.state, self.controlword)
        elif rising and "fault_cause" not in self.faults:
            self.state = drive_next_state(self.state, self.controlword)
            if self.state is not State.FAULT:
                self.od[(Obj.ERROR_CODE, 0)] = struct.pack("<H", 0)
                self.od[(Obj.ERROR_REGISTER, 0)] = b"\x00"
                self._send(Cob.EMCY + self.node_id, encode_emcy(Emcy(0x0000, 0x00, b"")))
        self._step_motor(period)
        frames = [(Cob.TPDO1 + self.node_id, encode_tpdo1(self._tpdo1())),
                  (Cob.TPDO2 + self.node_id, encode_tpdo2(self._tpdo2()))]
        if self.faults.get("missing_tpdo", 0) > 0:
            self.faults["missing_tpdo"] -= 1
            if self.faults["missing_tpdo"] == 0:
                del self.faults["missing_tpdo"]
            return
        if self.faults.get("missing_tpdo1", 0) > 0:
            self.faults["missing_tpdo1"] -= 1
            if self.faults["missing_tpdo1"] == 0:
                del self.faults["missing_tpdo1"]
            frames = frames[1:]
        if "late_tpdo" in self.faults:
            frames, self._pending = self._pending, frames
        for cob, data in frames:
            self._send(cob, data)

    def _step_motor(self, period_s: float) -> None:
        m = self.motor
        enabled = self.state is State.OPERATION_ENABLED
        # the set point is per mille of the rated torque 0x6076; the drive clamps it to 0x6072/0x6073
        rated_torque = struct.unpack("<I", self.od[(Obj.MOTOR_RATED_TORQUE, 0)])[0] / 1000.0
        current = rated_torque * self.target_permille / 1000.0 / m.torque_constant_nm_per_a if enabled else 0.0
        max_torque_a = struct.unpack("<H", self.od[(Obj.MAX_TORQUE, 0)])[0] / 1000.0 * rated_torque / m.torque_constant_nm_per_a
        limit = min(m.max_current_a, max_torque_a)
        self.limit_active = abs(current) > limit + 1e-9
        self.current_a = max(-limit, min(limit, current))
        dt = period_s / MODEL_SUBSTEPS
        for _ in range(MODEL_SUBSTEPS):
            torque = (m.polarity * m.gear_ratio * m.torque_constant_nm_per_a * self.current_a
                      - m.viscous_nms_per_rad * self.qd - m.static_nm * math.tanh(self.qd / m.friction_velocity_eps_rad_s)
                      - m.load_stiffness_nm_per_rad * (self.q - m.initial_position_rad))
            self.qd += dt * torque / m.inertia_kgm2
            self.q += dt * self.qd

    def _counts_per_rad(self) -> float:
        return self.motor.encoder_counts_per_rev * self.motor.gear_ratio / (2.0 * math.pi)

    def _tpdo1(self) -> Tpdo1:
        m = self.motor
        scale = self._counts_per_rad() * m.polarity
        return Tpdo1(int(round((self.q + m.zero_offset_rad) * scale)), int(round(self.qd * scale)))

    def _tpdo2(self) -> Tpdo2:
        m = self.motor
        statusword = STATUSWORD_OF[self.state] | (STATUSWORD_LIMIT_ACTIVE if self.limit_active else 0)
        return Tpdo2(statusword, int(round(self.current_a / m.rated_current_a * 1000.0)))


class PolledBus(can.BusABC):
    """The master's bus with in-process devices on it: after each frame sent, every device takes
    and answers what is waiting for it (EmulatedDrive.poll), so that its answers are on the bus
    before the master's next frame, as a real drive's are."""

    def __init__(self, inner: can.BusABC, devices: Sequence[EmulatedDrive]) -> None:
        self._inner = inner
        self._devices = list(devices)
        self._lock = threading.Lock()
        super().__init__(channel=getattr(inner, "channel_info", "polled"))
        self.channel_info = f"polled {getattr(inner, 'channel_info', '')}"

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        with self._lock:
            self._inner.send(msg, timeout)
            for device in self._devices:
                device.poll()

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self._inner.recv(timeout), False

    def shutdown(self) -> None:
        self._inner.shutdown()
        super().shutdown()
