"""An emulated Elmo CiA 402 drive on a python-can bus: a strict CiA 301/402 device, for machines
without CAN hardware.

A test double is only worth what it refuses. The object dictionary is a `canopen`
ObjectDictionary (data types, access, value ranges, PDO-mappability), served by canopen's
LocalNode and SdoServer (expedited and segmented transfers); on top of it the rules a real drive
enforces (SDO aborts, NMT, PDOs as configured, CiA 402, supervision) and faults on request
(`inject`). docs/driver.md, "The emulated drives"; more in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

import math
import struct
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Protocol, Sequence

import can
from canopen import LocalNode, ObjectDictionary
from canopen.objectdictionary import ODArray, ODRecord, ODVariable
from canopen.objectdictionary import datatypes as dt
from canopen.sdo import SdoAbortedError

from hop_driver.parameters import SPECS as DRIVER_SPECS
from hop_driver.protocol import (
    EMCY_HEARTBEAT,
    EMCY_RPDO_TIMEOUT,
    STATUSWORD_LIMIT_ACTIVE,
    STATUSWORD_OF,
    TPDO_NO_RTR,
    Cob,
    Emcy,
    Mode,
    Nmt,
    NmtState,
    Obj,
    State,
    drive_next_state,
    encode_emcy,
)
from hop_sim.parameters import SPECS
from hop_vmc.parameters import SPECS as VMC_SPECS
from hop_vmc.parameters import Binding

# SDO abort codes (CiA 301 table 22)
ABORT_UNSUPPORTED_ACCESS = 0x0601_0000
ABORT_READ_ONLY = 0x0601_0002
ABORT_NOT_IN_OD = 0x0602_0000
ABORT_NOT_MAPPABLE = 0x0604_0041
ABORT_PDO_TOO_LONG = 0x0604_0042
ABORT_LENGTH = 0x0607_0010
ABORT_SUBINDEX = 0x0609_0011
ABORT_VALUE_RANGE = 0x0609_0030
ABORT_VALUE_HIGH = 0x0609_0031
ABORT_VALUE_LOW = 0x0609_0032
ABORT_DEVICE_STATE = 0x0800_0022

EMCY_OVERCURRENT = 0x2310
EMCY_PDO_LENGTH = 0x8210            # PDO not processed due to length error
EMCY_PDO_LENGTH_EXCEEDED = 0x8220   # PDO length exceeded
ERROR_REGISTER_GENERIC = 0x01
ERROR_REGISTER_COMMUNICATION = 0x10

ELMO_VENDOR_ID = 0x0000_009A
DEVICE_TYPE_SERVO = 0x0002_0192     # 0x1000: CiA 402 (0x192), servo drive (0x0002)
DEVICE_NAME = "hop emulated Elmo CiA 402 servo drive"
PDO_COUNT = 4
PDO_MAX_BITS = 64
MAPPING_ENTRIES = 8
TRANSMISSION_SYNC_MAX = 240
TRANSMISSION_EVENT = (254, 255)
INTERPOLATION_EXPONENT_RANGE = (-6, 0)
MODEL_SUBSTEPS = 10
MODEL_STEP_S = 2.0e-4
BUS_TIME_EPS_S = 1.0e-6   # bus times are time.time() (~1.8e9 s): a double resolves 0.24 us there
MODEL_MAX_GAP_S = 1.0
#: The drive's time base: "sync", one interpolation period per SYNC (the leg waits for the
#: master); "bus", the SYNC frame's time on the bus (the leg moves on the wall clock).
CLOCKS = ("sync", "bus")


_EMULATOR_FIELDS = ("inertia_kgm2", "viscous_nms_per_rad", "static_nm", "load_stiffness_nm_per_rad", "rated_torque_nm",
                    "max_torque_permille", "enable_delay_s", "fault_reaction_s")
#: Each MotorModel field that is a parameter: the emulated joint's (emulator.<field>), and what the
#: drive and its motor are on the robot (the actuator's and the drives'), which drive_motors sets
MOTOR = Binding({**VMC_SPECS, **DRIVER_SPECS, **SPECS}, {
    **{f: (f"actuator.{f}", float) for f in ("gear_ratio", "torque_constant_nm_per_a", "rated_current_a",
                                             "max_current_a", "friction_velocity_eps_rad_s")},
    "encoder_counts_per_rev": ("drives.encoder_counts_per_rev", float),
    **{f: (f"emulator.{f}", float) for f in _EMULATOR_FIELDS}})
_d = MOTOR.default


@dataclass(frozen=True)
class MotorModel:
    """The drive's motor and, without a leg behind it, the joint it turns (output side)."""

    gear_ratio: float = _d("gear_ratio")
    torque_constant_nm_per_a: float = _d("torque_constant_nm_per_a")
    rated_current_a: float = _d("rated_current_a")
    max_current_a: float = _d("max_current_a")
    inertia_kgm2: float = _d("inertia_kgm2")
    viscous_nms_per_rad: float = _d("viscous_nms_per_rad")
    static_nm: float = _d("static_nm")
    friction_velocity_eps_rad_s: float = _d("friction_velocity_eps_rad_s")
    load_stiffness_nm_per_rad: float = _d("load_stiffness_nm_per_rad")
    encoder_counts_per_rev: float = _d("encoder_counts_per_rev")   # motor side
    polarity: int = 1
    zero_offset_rad: float = 0.0
    initial_position_rad: float = 0.0
    rated_torque_nm: float = _d("rated_torque_nm")   # 0x6076, motor side; 0: torque constant x rated current
    max_torque_permille: float = _d("max_torque_permille")   # 0x6072; 0: what max_current_a gives
    enable_delay_s: float = _d("enable_delay_s")     # switched on -> operation enabled takes this long
    fault_reaction_s: float = _d("fault_reaction_s")   # "fault reaction active" this long, then Fault

    def __post_init__(self) -> None:
        MOTOR.check(self)

    @property
    def rated_torque(self) -> float:
        return self.rated_torque_nm or self.torque_constant_nm_per_a * self.rated_current_a


class JointLoad(Protocol):
    """What a drive turns. `sample` is called at each SYNC the drive acts on, with the drive's
    time t_s [s]: the joint's angle and rate at that instant [rad, rad/s] (the load advances to it
    first, with the currents held since the last); `apply` sets the drive's motor current [A], held
    until the next SYNC, and says whether the drive is in operation enabled."""

    def sample(self, joint: int, t_s: float) -> tuple[float, float]: ...

    def apply(self, joint: int, current_a: float, enabled: bool) -> None: ...


class MotorLoad:
    """One joint of its own behind one drive: current -> torque (N C i) -> inertia, viscous and
    static friction, and a spring back to the start pose."""

    def __init__(self, motor: MotorModel) -> None:
        self.motor = motor
        self.q = motor.initial_position_rad
        self.qd = 0.0
        self.current_a = 0.0
        self._t_s: float | None = None

    def sample(self, joint: int, t_s: float) -> tuple[float, float]:
        m = self.motor
        if self._t_s is not None and t_s > self._t_s:
            # on the bus's clock the gap since the last SYNC can be seconds (no master): explicit
            # Euler in steps of at most MODEL_STEP_S, over at most MODEL_MAX_GAP_S (settled by then)
            duration = min(t_s - self._t_s, MODEL_MAX_GAP_S)
            steps = max(MODEL_SUBSTEPS, math.ceil(duration / MODEL_STEP_S))
            dt_s = duration / steps
            for _ in range(steps):
                torque = (m.polarity * m.gear_ratio * m.torque_constant_nm_per_a * self.current_a
                          - m.viscous_nms_per_rad * self.qd
                          - m.static_nm * math.tanh(self.qd / m.friction_velocity_eps_rad_s)
                          - m.load_stiffness_nm_per_rad * (self.q - m.initial_position_rad))
                self.qd += dt_s * torque / m.inertia_kgm2
                self.q += dt_s * self.qd
        self._t_s = t_s
        return self.q, self.qd

    def apply(self, joint: int, current_a: float, enabled: bool) -> None:
        self.current_a = current_a


# --- the object dictionary

def _var(name: str, index: int, sub: int, data_type: int, access: str, default: Any,
         mappable: bool = False, lo: int | None = None, hi: int | None = None) -> ODVariable:
    v = ODVariable(name, index, sub)
    v.data_type, v.access_type, v.default, v.pdo_mappable, v.min, v.max = data_type, access, default, mappable, lo, hi
    return v


def _group(cls: type, name: str, index: int, members: Sequence[ODVariable]) -> ODRecord | ODArray:
    group = cls(name, index)
    for m in members:
        group.add_member(m)
    return group


def build_object_dictionary(node_id: int, motor: MotorModel) -> ObjectDictionary:
    """The drive's object dictionary with its power-on values, as an Elmo comes: PDOs mapped and
    valid as the factory left them (not as the driver needs them), RPDO2-4 and TPDO3-4 valid."""
    od = ObjectDictionary()
    u8, u16, u32, i8, i16, i32 = dt.UNSIGNED8, dt.UNSIGNED16, dt.UNSIGNED32, dt.INTEGER8, dt.INTEGER16, dt.INTEGER32
    rated_torque_mnm = int(round(motor.rated_torque * 1000))
    max_torque = int(round(motor.max_torque_permille or motor.max_current_a * motor.torque_constant_nm_per_a
                           / motor.rated_torque * 1000))
    for v in (
        _var("Device type", 0x1000, 0, u32, "ro", DEVICE_TYPE_SERVO),
        _var("Error register", Obj.ERROR_REGISTER, 0, u8, "ro", 0, mappable=True),
        _var("Communication cycle period", Obj.COMM_CYCLE_PERIOD, 0, u32, "rw", 0),
        _var("Manufacturer device name", 0x1008, 0, dt.VISIBLE_STRING, "const", DEVICE_NAME),
        _var("Manufacturer hardware version", 0x1009, 0, dt.VISIBLE_STRING, "const", "emulated"),
        _var("Manufacturer software version", 0x100A, 0, dt.VISIBLE_STRING, "const", "hop emulator 2"),
        _var("Producer heartbeat time", Obj.HEARTBEAT_PRODUCER, 0, u16, "rw", 0),
        _var("Abort connection option code", Obj.ABORT_CONNECTION, 0, i16, "rw", 0, lo=0, hi=3),
        _var("Error code", Obj.ERROR_CODE, 0, u16, "ro", 0, mappable=True),
        _var("Controlword", Obj.CONTROLWORD, 0, u16, "rw", 0, mappable=True),
        _var("Statusword", Obj.STATUSWORD, 0, u16, "ro", 0, mappable=True),
        _var("Modes of operation", Obj.MODES_OF_OPERATION, 0, i8, "rw", 0, mappable=True),
        _var("Modes of operation display", Obj.MODES_DISPLAY, 0, i8, "ro", 0, mappable=True),
        _var("Position actual value", Obj.POSITION_ACTUAL, 0, i32, "ro", 0, mappable=True),
        _var("Velocity actual value", Obj.VELOCITY_ACTUAL, 0, i32, "ro", 0, mappable=True),
        _var("Target torque", Obj.TARGET_TORQUE, 0, i16, "rw", 0, mappable=True),
        _var("Max torque", Obj.MAX_TORQUE, 0, u16, "rw", max_torque, mappable=True),
        _var("Max current", Obj.MAX_CURRENT, 0, u16, "rw",
             int(round(motor.max_current_a / motor.rated_current_a * 1000))),
        _var("Motor rated current", Obj.MOTOR_RATED_CURRENT, 0, u32, "rw", int(round(motor.rated_current_a * 1000))),
        _var("Motor rated torque", Obj.MOTOR_RATED_TORQUE, 0, u32, "rw", rated_torque_mnm),
        _var("Torque actual value", 0x6077, 0, i16, "ro", 0, mappable=True),
        _var("Current actual value", Obj.CURRENT_ACTUAL, 0, i16, "ro", 0, mappable=True),
        _var("Torque slope", Obj.TORQUE_SLOPE, 0, u32, "rw", 0),
        _var("Supported drive modes", Obj.SUPPORTED_MODES, 0, u32, "ro",
             (1 << (Mode.PROFILE_TORQUE - 1)) | (1 << (Mode.CYCLIC_SYNC_TORQUE - 1))),
    ):
        od.add_object(v)
    od.add_object(_group(ODArray, "Consumer heartbeat time", Obj.CONSUMER_HEARTBEAT, [
        _var("Number of entries", Obj.CONSUMER_HEARTBEAT, 0, u8, "ro", 1),
        _var("Consumer heartbeat time 1", Obj.CONSUMER_HEARTBEAT, 1, u32, "rw", 0)]))
    od.add_object(_group(ODRecord, "Identity object", 0x1018, [
        _var("Highest sub-index supported", 0x1018, 0, u8, "ro", 4),
        _var("Vendor-ID", 0x1018, 1, u32, "ro", ELMO_VENDOR_ID),
        _var("Product code", 0x1018, 2, u32, "ro", 0x0000_0402),
        _var("Revision number", 0x1018, 3, u32, "ro", 0x0001_0000),
        _var("Serial number", 0x1018, 4, u32, "ro", 0x00C0_0000 + node_id)]))
    od.add_object(_group(ODRecord, "Interpolation time period", Obj.INTERPOLATION_PERIOD, [
        _var("Highest sub-index supported", Obj.INTERPOLATION_PERIOD, 0, u8, "ro", 2),
        _var("Interpolation time period value", Obj.INTERPOLATION_PERIOD, 1, u8, "rw", 1, lo=1),
        _var("Interpolation time index", Obj.INTERPOLATION_PERIOD, 2, i8, "rw", -3,
             lo=INTERPOLATION_EXPONENT_RANGE[0], hi=INTERPOLATION_EXPONENT_RANGE[1])]))
    _add_pdos(od, node_id)
    return od


def _add_pdos(od: ObjectDictionary, node_id: int) -> None:
    """The PDOs as an Elmo ships them (RPDO1: controlword, TPDO1: statusword + position, TPDO2:
    statusword, asynchronous), every one valid: the master must remap and disable what it does not use."""
    u8, u16, u32 = dt.UNSIGNED8, dt.UNSIGNED16, dt.UNSIGNED32
    rpdo_defaults = {0: [(Obj.CONTROLWORD, 0, 16)], 1: [(Obj.CONTROLWORD, 0, 16), (Obj.TARGET_TORQUE, 0, 16)]}
    tpdo_defaults = {0: [(Obj.STATUSWORD, 0, 16), (Obj.POSITION_ACTUAL, 0, 32)], 1: [(Obj.STATUSWORD, 0, 16)]}
    for n in range(PDO_COUNT):
        for comm, mapping, cob, defaults, subs in (
                (Obj.RPDO1_COMM + n, Obj.RPDO1_MAP + n, 0x200 + 0x100 * n, rpdo_defaults, 2),
                (Obj.TPDO1_COMM + n, Obj.TPDO1_MAP + n, 0x180 + 0x100 * n, tpdo_defaults, 5)):
            members = [_var("Highest sub-index supported", comm, 0, u8, "ro", 5),
                       _var("COB-ID", comm, 1, u32, "rw", cob + node_id),
                       _var("Transmission type", comm, 2, u8, "rw", 255)]
            if subs == 5:   # TPDO: inhibit time, (3), event timer (5); sub 4 is reserved
                members += [_var("Inhibit time", comm, 3, u16, "rw", 0), _var("Event timer", comm, 5, u16, "rw", 0)]
            else:           # RPDO: the event timer (5) is a deadline (CiA 301 v4.2): no RPDO this long
                members += [_var("Event timer", comm, 5, u16, "rw", 0)]
            od.add_object(_group(ODRecord, f"PDO communication parameter 0x{comm:04X}", comm, members))
            entries = defaults.get(n, [])
            od.add_object(_group(ODRecord, f"PDO mapping parameter 0x{mapping:04X}", mapping, [
                _var("Number of mapped objects", mapping, 0, u8, "rw", len(entries), hi=MAPPING_ENTRIES)] + [
                _var(f"Mapped object {k}", mapping, k, u32, "rw",
                     (entries[k - 1][0] << 16 | entries[k - 1][1] << 8 | entries[k - 1][2]) if k <= len(entries) else 0)
                for k in range(1, MAPPING_ENTRIES + 1)]))


def _is_comm(index: int) -> bool:
    return 0x1000 <= index <= 0x1FFF


def _pdo_of(index: int) -> tuple[str, int, bool] | None:
    """('rpdo'|'tpdo', number 0.., is_mapping) for a PDO communication or mapping object."""
    for kind, comm0, map0 in (("rpdo", Obj.RPDO1_COMM, Obj.RPDO1_MAP), ("tpdo", Obj.TPDO1_COMM, Obj.TPDO1_MAP)):
        if comm0 <= index < comm0 + PDO_COUNT:
            return kind, index - comm0, False
        if map0 <= index < map0 + PDO_COUNT:
            return kind, index - map0, True
    return None


class _Network:
    """What canopen's LocalNode sends through: our bus (or the Hub's send)."""

    def __init__(self, send: Any) -> None:
        self._send = send

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        self._send(can_id, bytes(data))


class _OdView:
    """(index, sub) -> raw bytes of the drive's object dictionary, past every SDO rule: setting a
    value changes what the drive came with from the factory (it survives a reset), as a test sets
    up a particular drive."""

    def __init__(self, drive: "EmulatedDrive") -> None:
        self._drive = drive

    def __getitem__(self, key: tuple[int, int]) -> bytes:
        return self._drive.node.get_data(*key)

    def __setitem__(self, key: tuple[int, int], value: bytes) -> None:
        self._drive.factory[key] = bytes(value)
        self._drive.node.data_store.setdefault(key[0], {})[key[1]] = bytes(value)
        self._drive._pdos = None
        self._drive._values.pop(key, None)


class EmulatedDrive:
    """One drive. On a python-can bus of its own (`channel`, in-process, answered through
    PolledBus), or, with `send`, on a Hub in the drives' own process (hop-emulated-drives): then
    frames come in through on_message_received and `tick()` keeps the drive's own clock
    (heartbeat producer by time, heartbeat consumer 0x1016 with the reaction 0x6007), as a
    real drive does whatever the master's computer does. `load` (default: a MotorLoad of its own)
    is what the drive turns, `joint` its index there."""

    def __init__(self, node_id: int, channel: str, motor: MotorModel, interface: str = "virtual",
                 send: Any = None, load: JointLoad | None = None, joint: int = 0, clock: str = "sync") -> None:
        if clock not in CLOCKS:
            raise ValueError(f"EmulatedDrive clock must be one of {CLOCKS}, got {clock!r}")
        self.clock = clock
        self.node_id = node_id
        self.motor = motor
        self.load: JointLoad = load if load is not None else MotorLoad(motor)
        self.joint = joint
        self.factory: dict[tuple[int, int], bytes] = {}   # power-on values set past the SDO rules (_OdView)
        self.node = LocalNode(node_id, build_object_dictionary(node_id, motor))
        self.node._write_callbacks = [self._on_sdo_write]   # not canopen's heartbeat thread (0x1017): our clock
        self.node.add_read_callback(self._on_sdo_read)
        self.node.sdo.network = _Network(self._send)
        self.od = _OdView(self)
        self.nmt = NmtState.PRE_OPERATIONAL
        self.state = State.SWITCH_ON_DISABLED
        self.controlword = 0
        self.state_at_start: State | None = None   # power state and set point when NMT start came
        self.target_at_start = 0
        self.limit_active = False                  # the set point was clamped (statusword bit 11)
        self._last_controlword = 0   # as applied at the previous SYNC (bit 7's edge)
        self.q = motor.initial_position_rad
        self.qd = 0.0
        self.current_a = 0.0
        self.sync_count = 0
        self.drive_time_s = 0.0       # the drive's time at its last SYNC (see _on_sync) [s]
        self.last_rpdo_s = math.nan   # the bus time of the last RPDO received in operational [s]
        self.rpdo_expired = False     # the RPDO deadline (0x1400:5) ran out: set point held at zero
        self._expired_rpdo_s = math.nan   # the last RPDO's time when it ran out
        self.expired_at_s = math.nan      # the bus time at which it last ran out (the current went to zero)
        self.faults: dict[str, int] = {}
        self.refused_writes: set[int] = set()   # objects whose SDO writes it refuses (read-only in its firmware)
        self.emcy_sent: list[int] = []    # every EMCY code this drive sent, oldest first
        self._pending: list[tuple[int, bytes]] = []
        self._rpdo_buffer: dict[int, bytes] = {}    # synchronous RPDOs received, applied at the next SYNC
        self._tpdo_last: dict[int, bytes] = {}      # acyclic TPDOs: their last data
        self._enable_at_s: float | None = None      # switched on -> operation enabled at this drive time
        self._fault_at_s: float | None = None       # fault reaction active -> fault at this drive time
        self._pdos: tuple[list, list] | None = None   # (RPDOs, TPDOs) as configured; None: read again
        self._unpack: dict[tuple[int, int], tuple[Any, bytes]] = {}   # (decoder, power-on raw) per object
        # decoded values of _get, dropped wherever the dictionary is written (_set, _restore, an
        # RPDO, an SDO request, the factory view)
        self._values: dict[tuple[int, int], int] = {}
        self._objects: dict[tuple[int, int], ODVariable] = {}   # canopen's entry per (index, sub)
        self._lock = threading.RLock()
        self.timed = send is not None          # keeps its own clock (tick)
        self._send_fn = send
        self.bus = None if send is not None else can.Bus(interface=interface, channel=channel,
                                                         receive_own_messages=False)
        self._master_heartbeat_s: float | None = None   # last heartbeat of the consumed node (monotonic)
        self._heartbeat_sent_s = time.monotonic()
        self.last_sync_read_s = 0.0   # when the last SYNC was read here (monotonic) [s]
        self.max_sync_lag_s = 0.0     # the longest wait of a SYNC for this drive (clock "bus"); reset by its reader [s]
        self.events: list[str] = []   # what happened, for the drives' process to print
        self._boot()

    # --- plumbing
    def _send(self, cob_id: int, data: bytes) -> None:
        msg = can.Message(arbitration_id=cob_id, data=data, is_extended_id=False)
        if self._send_fn is not None:
            self._send_fn(msg)
        else:
            self.bus.send(msg)

    def _emcy(self, code: int, register: int) -> None:
        self.emcy_sent.append(code)
        self._send(Cob.EMCY + self.node_id, encode_emcy(Emcy(code, register, b"")))

    def close(self) -> None:
        if self.bus is not None:
            self.bus.shutdown()

    def _boot(self) -> None:
        self.nmt = NmtState.PRE_OPERATIONAL
        self._send(Cob.HEARTBEAT + self.node_id, bytes([NmtState.BOOTUP]))

    def _get(self, index: int, sub: int = 0) -> int:
        """A stored object's value, as the application sees it (past read access; not the live
        values of _on_sdo_read). Per SYNC and frame, so without canopen's lookups on the way."""
        value = self._values.get((index, sub))
        if value is not None:
            return value
        unpack = self._unpack.get((index, sub))
        if unpack is None:
            obj = self.node._find_object(index, sub)
            unpack = self._unpack[(index, sub)] = (obj.STRUCT_TYPES[obj.data_type].unpack,
                                                    obj.encode_raw(obj.default))
        raw = self.node.data_store.get(index, {}).get(sub)
        value = self._values[(index, sub)] = unpack[0](unpack[1] if raw is None else raw)[0]
        return value

    def _set(self, index: int, sub: int, value: int) -> None:
        """The application writes its own object (error code, display, ...)."""
        obj = self.node._find_object(index, sub)
        self.node.data_store.setdefault(index, {})[sub] = obj.encode_raw(value)
        self._values.pop((index, sub), None)

    def _restore(self, communication_only: bool) -> None:
        """Reset node (everything) or reset communication (0x1000-0x1FFF) to the power-on values."""
        for index in list(self.node.data_store):
            if not communication_only or _is_comm(index):
                del self.node.data_store[index]
        for (index, sub), raw in self.factory.items():
            if not communication_only or _is_comm(index):
                self.node.data_store.setdefault(index, {})[sub] = raw
        self._rpdo_buffer.clear()
        self._tpdo_last.clear()
        self._pending = []
        self._pdos = None
        self._values.clear()

    def tick(self, now_s: float, bus_now_s: float = math.nan) -> None:
        """The drive's own clock (timed drives only): heartbeat producer, heartbeat consumer, the
        RPDO deadline at `bus_now_s` (the bus's clock, time.time()), and the fault reaction
        finishing when no SYNC comes any more."""
        with self._lock:
            if "silent" in self.faults:
                return
            if math.isfinite(bus_now_s) and self.nmt == NmtState.OPERATIONAL:
                self._check_rpdo_deadline(bus_now_s)
            if self.state is State.FAULT_REACTION_ACTIVE and self._fault_at_s is not None \
                    and now_s - self.last_sync_read_s > self.motor.fault_reaction_s:
                self._finish_fault_reaction()
            self._heartbeat_by_clock(now_s)
            time_ms = self._get(Obj.CONSUMER_HEARTBEAT, 1) & 0xFFFF
            if time_ms and self._master_heartbeat_s is not None and now_s - self._master_heartbeat_s > time_ms / 1000.0:
                silent_ms = (now_s - self._master_heartbeat_s) * 1000.0
                self._master_heartbeat_s = None   # one event; monitoring again from the next heartbeat
                self._heartbeat_event(silent_ms)

    def clock_due_s(self) -> float:
        """When tick() next has something to do by the drive's own clock (monotonic; inf: nothing):
        the master's heartbeat counted missing (0x1016), its own heartbeat due without SYNCs
        (0x1017), a fault reaction ending. The set point's deadline is on the bus's clock:
        rpdo_deadline_s."""
        due = math.inf
        time_ms = self._get(Obj.CONSUMER_HEARTBEAT, 1) & 0xFFFF
        if time_ms and self._master_heartbeat_s is not None:
            due = self._master_heartbeat_s + time_ms / 1000.0
        heartbeat_s = self._get(Obj.HEARTBEAT_PRODUCER) / 1000.0
        if heartbeat_s:
            due = min(due, max(self._heartbeat_sent_s, self.last_sync_read_s) + heartbeat_s)
        if self.state is State.FAULT_REACTION_ACTIVE and self._fault_at_s is not None:
            due = min(due, self.last_sync_read_s + self.motor.fault_reaction_s)
        return due

    def _heartbeat_event(self, silent_ms: float) -> None:
        """CiA 301 heartbeat event: EMCY 0x8130, then the reaction of 0x6007."""
        option = self._get(Obj.ABORT_CONNECTION)
        self._emcy(EMCY_HEARTBEAT, ERROR_REGISTER_COMMUNICATION | ERROR_REGISTER_GENERIC)
        if option == 1:
            self._enter_fault(EMCY_HEARTBEAT, send=False)
            self._finish_fault_reaction()   # no SYNC comes to count the reaction: the motor is off now
        elif option == 2:
            self.state = State.SWITCH_ON_DISABLED
        elif option == 3 and self.state is State.OPERATION_ENABLED:
            self.state = State.QUICK_STOP_ACTIVE
        self._set(Obj.TARGET_TORQUE, 0, 0)
        self.current_a = 0.0
        self.load.apply(self.joint, 0.0, False)
        self.events.append(f"drive {self.node_id}: heartbeat of the master missing for {silent_ms:.1f} ms: "
                           f"EMCY 0x8130, 0x6007 = {option}, now {self.state.value}")

    def poll(self) -> None:
        """Take and answer every frame waiting on the bus (PolledBus calls this after each send)."""
        with self._lock:
            while (msg := self.bus.recv(0.0)) is not None:
                self.on_message_received(msg)
            if not self.timed and "silent" not in self.faults:   # no clock of its own: asked now
                self._heartbeat_by_clock(time.monotonic())

    def _heartbeat_by_clock(self, now_s: float) -> None:
        """The heartbeat producer between SYNCs. While SYNCs come, the heartbeat follows them
        (_on_sync): this process may run late (a real drive's clock does not), and the master
        counts our heartbeat's age in its SYNCs; without SYNCs, the wall clock."""
        heartbeat_s = self._get(Obj.HEARTBEAT_PRODUCER) / 1000.0
        if (heartbeat_s and "no_heartbeat" not in self.faults and now_s - self._heartbeat_sent_s >= heartbeat_s
                and now_s - self.last_sync_read_s >= heartbeat_s):
            self._heartbeat_sent_s = now_s
            self._send(Cob.HEARTBEAT + self.node_id, bytes([self.nmt]))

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

    def turn_by_hand(self, q_rad: float) -> None:
        """The joint turned from outside, the drive disabled (an operator's hand): the encoder
        reads q_rad from now on, at rest."""
        with self._lock:
            self.q, self.qd = q_rad, 0.0
            if isinstance(self.load, MotorLoad):
                self.load.q, self.load.qd = q_rad, 0.0

    def clear(self, fault: str) -> None:
        with self._lock:
            self.faults.pop(fault, None)

    def _enter_fault(self, code: int, send: bool) -> None:
        """A fault: the motor off at once, "fault reaction active" for fault_reaction_s, then Fault."""
        if self.state is not State.FAULT:
            self.state = State.FAULT_REACTION_ACTIVE
            self._fault_at_s = self.drive_time_s + self.motor.fault_reaction_s
        self._enable_at_s = None
        self.current_a = 0.0
        self.load.apply(self.joint, 0.0, False)
        self._set(Obj.ERROR_CODE, 0, code)
        self._set(Obj.ERROR_REGISTER, 0, ERROR_REGISTER_GENERIC)
        if send:
            self._emcy(code, ERROR_REGISTER_GENERIC)
        if self.motor.fault_reaction_s <= 0.0:
            self._finish_fault_reaction()

    def _finish_fault_reaction(self) -> None:
        if self.state is State.FAULT_REACTION_ACTIVE:
            self.state = State.FAULT
        self._fault_at_s = None

    # --- the bus
    def on_message_received(self, msg: can.Message) -> None:
        with self._lock:
            if "silent" in self.faults or msg.is_error_frame or msg.is_remote_frame:
                return
            cob = msg.arbitration_id
            consumer = self._get(Obj.CONSUMER_HEARTBEAT, 1)
            if consumer & 0xFFFF and cob == Cob.HEARTBEAT + (consumer >> 16 & 0x7F):
                self._master_heartbeat_s = time.monotonic()
            if cob == Cob.NMT:
                self._on_nmt(bytes(msg.data))
                return
            if self.nmt == NmtState.STOPPED:   # only NMT (and our heartbeat) in stopped
                return
            if cob == Cob.SDO_RX + self.node_id:
                self._on_sdo(bytes(msg.data))
            elif cob == Cob.SYNC:
                self._on_sync(msg.timestamp)
            elif self.nmt == NmtState.OPERATIONAL:
                for n, cob_id, kind, entries in self._pdo_config()[0]:
                    if cob == cob_id:
                        self.last_rpdo_s = msg.timestamp
                        self._on_rpdo(n, kind, entries, bytes(msg.data))

    def _on_nmt(self, data: bytes) -> None:
        if len(data) < 2 or data[1] not in (0, self.node_id):
            return
        command = data[0]
        if command == Nmt.START:
            self.nmt = NmtState.OPERATIONAL
            self.last_rpdo_s, self.rpdo_expired = math.nan, False   # the deadline runs from the first RPDO
            self.state_at_start, self.target_at_start = self.state, self._get(Obj.TARGET_TORQUE)
        elif command == Nmt.STOP:
            self.nmt = NmtState.STOPPED
        elif command == Nmt.PRE_OPERATIONAL:
            self.nmt = NmtState.PRE_OPERATIONAL
        elif command == Nmt.RESET_NODE:
            # the application restarts: power state, set point, motor off, the whole dictionary
            self._restore(communication_only=False)
            self.state, self.controlword, self._last_controlword = State.SWITCH_ON_DISABLED, 0, 0
            self._enable_at_s = self._fault_at_s = None
            self.current_a = 0.0
            self.load.apply(self.joint, 0.0, False)
            if "fault_cause" in self.faults:   # a cause that persists is there again after the boot
                self._enter_fault(EMCY_OVERCURRENT, send=False)
            self._boot()
        elif command == Nmt.RESET_COMMUNICATION:
            self._restore(communication_only=True)
            self._boot()

    def _on_sdo(self, req: bytes) -> None:
        if len(req) != 8:   # an SDO is always 8 bytes (CiA 301 7.2.4.3): not ours to guess
            return
        if req[0] >> 5 == 1 and "sdo_timeout" in self.faults:   # booting: no answer yet
            self.faults["sdo_timeout"] -= 1
            if self.faults["sdo_timeout"] <= 0:
                del self.faults["sdo_timeout"]
            return
        try:
            self.node.sdo.on_request(Cob.SDO_RX + self.node_id, req, 0.0)
        finally:   # a download stores after our checks, which may have read the old value
            self._values.clear()

    # --- object dictionary rules
    def _on_sdo_read(self, index: int, subindex: int, od: ODVariable) -> int | None:
        """Live values, computed when read."""
        if index == Obj.STATUSWORD:
            return STATUSWORD_OF[self.state] | (STATUSWORD_LIMIT_ACTIVE if self.limit_active else 0)
        if index == Obj.POSITION_ACTUAL:
            return self._position_counts()
        if index == Obj.VELOCITY_ACTUAL:
            return self._velocity_counts()
        if index == Obj.CURRENT_ACTUAL:
            return self._clamp_i16(round(self.current_a / self.motor.rated_current_a * 1000.0))
        if index == 0x6077:   # torque actual, per mille of rated torque
            rated = self._get(Obj.MOTOR_RATED_TORQUE) / 1000.0 or self.motor.rated_torque
            return self._clamp_i16(round(self.current_a * self.motor.torque_constant_nm_per_a / rated * 1000.0))
        return None

    @staticmethod
    def _clamp_i16(value: int) -> int:
        return max(-32768, min(32767, int(value)))

    def _on_sdo_write(self, index: int, subindex: int, od: ODVariable, data: bytes) -> None:
        """Every SDO download, before it is stored: raise SdoAbortedError to refuse it."""
        if self.faults.get("sdo_abort", 0) > 0:   # on request: refused, as in a state that does not allow it
            self.faults["sdo_abort"] -= 1
            raise SdoAbortedError(ABORT_DEVICE_STATE)
        if index in self.refused_writes:
            raise SdoAbortedError(ABORT_READ_ONLY)
        value = od.decode_raw(data) if od.data_type in dt.NUMBER_TYPES else None
        if value is not None:
            if od.min is not None and value < od.min:
                raise SdoAbortedError(ABORT_VALUE_LOW)
            if od.max is not None and value > od.max:
                raise SdoAbortedError(ABORT_VALUE_HIGH)
        if index == Obj.MODES_OF_OPERATION:
            if value < 1 or not self._get(Obj.SUPPORTED_MODES) & (1 << (value - 1)):
                raise SdoAbortedError(ABORT_VALUE_RANGE)
            self._set(Obj.MODES_DISPLAY, 0, value)
        elif index == Obj.CONTROLWORD:
            self.controlword = value
            self._apply_controlword(edge=False)
        elif index == Obj.CONSUMER_HEARTBEAT:   # a new consumer entry watches from the next heartbeat on
            self._master_heartbeat_s = None
        pdo = _pdo_of(index)
        if pdo is not None:
            self._check_pdo_write(*pdo, index, subindex, value)
            self._pdos = None   # stored after this returns; read again at the next use

    def _check_pdo_write(self, kind: str, n: int, is_mapping: bool, index: int, sub: int, value: int) -> None:
        comm = (Obj.RPDO1_COMM if kind == "rpdo" else Obj.TPDO1_COMM) + n
        valid = not self._get(comm, 1) & 0x8000_0000
        if not is_mapping:
            if sub == 1:
                if value & 0x2000_0000:   # 29-bit identifiers: not on this drive
                    raise SdoAbortedError(ABORT_VALUE_RANGE)
                if valid and not value & 0x8000_0000 and (value & 0x7FF) != (self._get(comm, 1) & 0x7FF):
                    raise SdoAbortedError(ABORT_VALUE_RANGE)   # CiA 301: no new COB-ID while the PDO exists
                if kind == "tpdo" and not value & 0x8000_0000 and not value & TPDO_NO_RTR:
                    raise SdoAbortedError(ABORT_VALUE_RANGE)   # no RTR support: a valid TPDO must say "no RTR"
                if not value & 0x8000_0000:
                    self._check_mapping(kind, n, self._get(comm + (Obj.RPDO1_MAP - Obj.RPDO1_COMM), 0))
            elif sub == 2:
                allowed = value <= TRANSMISSION_SYNC_MAX or value in TRANSMISSION_EVENT
                if not allowed:
                    raise SdoAbortedError(ABORT_VALUE_RANGE)
            return
        if self.nmt == NmtState.OPERATIONAL or valid:
            raise SdoAbortedError(ABORT_DEVICE_STATE)
        if sub == 0:
            self._check_mapping(kind, n, value)
        else:
            if self._get(index, 0) != 0:
                raise SdoAbortedError(ABORT_UNSUPPORTED_ACCESS)
            self._check_entry(kind, value)

    def _mapped(self, kind: str, n: int, count: int | None = None) -> list[tuple[int, int, int]]:
        mapping = (Obj.RPDO1_MAP if kind == "rpdo" else Obj.TPDO1_MAP) + n
        count = self._get(mapping, 0) if count is None else count
        return [((e := self._get(mapping, k)) >> 16, e >> 8 & 0xFF, e & 0xFF) for k in range(1, count + 1)]

    def _check_entry(self, kind: str, entry: int) -> ODVariable:
        index, sub, bits = entry >> 16, entry >> 8 & 0xFF, entry & 0xFF
        try:
            obj = self.node._find_object(index, sub)
        except SdoAbortedError:
            raise SdoAbortedError(ABORT_NOT_MAPPABLE) from None
        usable = obj.writable if kind == "rpdo" else obj.readable
        if not (obj.pdo_mappable and usable and len(obj) == bits):
            raise SdoAbortedError(ABORT_NOT_MAPPABLE)
        return obj

    def _check_mapping(self, kind: str, n: int, count: int) -> None:
        if count > MAPPING_ENTRIES:
            raise SdoAbortedError(ABORT_VALUE_HIGH)
        mapping = (Obj.RPDO1_MAP if kind == "rpdo" else Obj.TPDO1_MAP) + n
        bits = sum(len(self._check_entry(kind, self._get(mapping, k))) for k in range(1, count + 1))
        if bits > PDO_MAX_BITS:
            raise SdoAbortedError(ABORT_PDO_TOO_LONG)

    # --- PDOs
    def _pdo_config(self) -> tuple[list, list]:
        """The valid RPDOs and TPDOs: (number, COB-ID, transmission type, mapping entries) each."""
        if self._pdos is None:
            self._pdos = tuple(
                [(n, cob_id & 0x7FF, self._get(comm0 + n, 2), self._mapped(kind, n))
                 for n in range(PDO_COUNT) if not (cob_id := self._get(comm0 + n, 1)) & 0x8000_0000]
                for kind, comm0 in (("rpdo", Obj.RPDO1_COMM), ("tpdo", Obj.TPDO1_COMM)))
        return self._pdos

    def _on_rpdo(self, n: int, kind: int, entries: list[tuple[int, int, int]], data: bytes) -> None:
        length = sum(bits for _, _, bits in entries) // 8
        if len(data) < length:
            self._emcy(EMCY_PDO_LENGTH, ERROR_REGISTER_COMMUNICATION | ERROR_REGISTER_GENERIC)
            return
        if len(data) > length:
            self._emcy(EMCY_PDO_LENGTH_EXCEEDED, ERROR_REGISTER_COMMUNICATION | ERROR_REGISTER_GENERIC)
        if kind in TRANSMISSION_EVENT:
            self._apply_rpdo(entries, data)
        else:
            self._rpdo_buffer[n] = data

    def _apply_rpdo(self, entries: list[tuple[int, int, int]], data: bytes) -> None:
        offset = 0
        for index, sub, bits in entries:
            raw = data[offset:offset + bits // 8]
            offset += bits // 8
            self.node.data_store.setdefault(index, {})[sub] = raw
            self._values.pop((index, sub), None)
            if index == Obj.CONTROLWORD:
                self.controlword = struct.unpack("<H", raw)[0]

    def _tpdo_entry(self, index: int, sub: int) -> bytes:
        """A mapped object's bytes as canopen's get_data gives them (a live value, else the
        stored one), without its lookups: twice per SYNC for each TPDO entry."""
        obj = self._objects.get((index, sub))
        if obj is None:
            obj = self._objects[(index, sub)] = self.node._find_object(index, sub)
        value = self._on_sdo_read(index, sub, obj)
        return self.node.get_data(index, sub) if value is None else obj.encode_raw(value)

    def _tpdo_frames(self) -> list[tuple[int, bytes]]:
        frames = []
        for n, cob_id, kind, entries in self._pdo_config()[1]:
            data = b"".join(self._tpdo_entry(index, sub) for index, sub, _ in entries)
            if 1 <= kind <= TRANSMISSION_SYNC_MAX:
                due = self.sync_count % kind == 0
            else:   # acyclic (0) and event-driven (254, 255): when the data changed
                due = self._tpdo_last.get(n) != data
            if due:
                self._tpdo_last[n] = data
                frames.append((cob_id, data))
        return frames

    # --- the cycle
    def _period_s(self) -> float:
        """The interpolation period 0x60C2 (value x 10^index s): the drive's cycle in CSx modes."""
        return self._get(Obj.INTERPOLATION_PERIOD, 1) * 10.0 ** self._get(Obj.INTERPOLATION_PERIOD, 2)

    def _apply_controlword(self, edge: bool) -> None:
        """The power state machine. A fault is reset only on bit 7's rising edge (at a SYNC)."""
        if self.state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
            rising = bool(self.controlword & 0x80) and not self._last_controlword & 0x80
            if edge and rising and self.state is State.FAULT and "fault_cause" not in self.faults:
                self.state = drive_next_state(self.state, self.controlword)
                if self.state is not State.FAULT:
                    self._set(Obj.ERROR_CODE, 0, 0)
                    self._set(Obj.ERROR_REGISTER, 0, 0)
                    self._emcy(0x0000, 0x00)
            return
        nxt = drive_next_state(self.state, self.controlword)
        if nxt is State.OPERATION_ENABLED and self.state in (State.READY_TO_SWITCH_ON, State.SWITCHED_ON):
            # transition 4 (or 3 + 4): the motor needs enable_delay_s; until then, switched on
            if self._enable_at_s is None:
                self._enable_at_s = self.drive_time_s + self.motor.enable_delay_s
            self.state = State.SWITCHED_ON
            if self.drive_time_s + 1e-12 < self._enable_at_s:
                return
        self._enable_at_s = None
        self.state = nxt

    def _on_sync(self, bus_time_s: float = math.nan) -> None:
        self.sync_count += 1
        period = self._period_s()
        heartbeat_ms = self._get(Obj.HEARTBEAT_PRODUCER)
        self.last_sync_read_s = time.monotonic()
        comm_period_ms = (self._get(Obj.COMM_CYCLE_PERIOD) / 1000.0) or period * 1000.0
        if (heartbeat_ms and "no_heartbeat" not in self.faults
                and (self.sync_count * comm_period_ms) % heartbeat_ms < comm_period_ms):
            self._heartbeat_sent_s = self.last_sync_read_s
            self._send(Cob.HEARTBEAT + self.node_id, bytes([self.nmt]))
        if self.nmt != NmtState.OPERATIONAL:
            return
        # the drive's time: clock "bus", the SYNC's time on the bus (a drive samples when the SYNC
        # arrives, whenever that is); clock "sync", one interpolation period per SYNC
        if self.clock == "bus" and math.isfinite(bus_time_s):
            self.drive_time_s = bus_time_s
            # how late this process took the SYNC: a real drive samples as the SYNC arrives
            self.max_sync_lag_s = max(self.max_sync_lag_s, time.time() - bus_time_s)
        else:
            self.drive_time_s += period
        if self._rpdo_buffer:
            entries = {n: e for n, _, _, e in self._pdo_config()[0]}
            for n, data in sorted(self._rpdo_buffer.items()):
                if n in entries:
                    self._apply_rpdo(entries[n], data)
            self._rpdo_buffer.clear()
        if self.state is State.FAULT_REACTION_ACTIVE and self._fault_at_s is not None \
                and self.drive_time_s + 1e-12 >= self._fault_at_s:
            self._finish_fault_reaction()
        if math.isfinite(bus_time_s):
            self._check_rpdo_deadline(bus_time_s)
        self._apply_controlword(edge=True)
        self._last_controlword = self.controlword
        # sample the encoder at the SYNC, then apply the new set point until the next one
        self.q, self.qd = self.load.sample(self.joint, self.drive_time_s)
        self._apply_set_point()
        frames = self._tpdo_frames()
        if self.faults.get("missing_tpdo", 0) > 0:
            self.faults["missing_tpdo"] -= 1
            if self.faults["missing_tpdo"] == 0:
                del self.faults["missing_tpdo"]
            return
        if self.faults.get("missing_tpdo1", 0) > 0:
            self.faults["missing_tpdo1"] -= 1
            if self.faults["missing_tpdo1"] == 0:
                del self.faults["missing_tpdo1"]
            tpdo1 = self._get(Obj.TPDO1_COMM, 1) & 0x7FF
            frames = [f for f in frames if f[0] != tpdo1]
        if "late_tpdo" in self.faults:
            frames, self._pending = self._pending, frames
        for cob, data in frames:
            self._send(cob, data)

    def rpdo_deadline_s(self) -> float:
        """The bus time at which the set point's deadline runs out (inf: none pending)."""
        timer_ms = self._get(Obj.RPDO1_COMM, 5)
        if not timer_ms or self.rpdo_expired or self.state is not State.OPERATION_ENABLED \
                or not math.isfinite(self.last_rpdo_s):
            return math.inf
        return self.last_rpdo_s + timer_ms / 1000.0

    def _check_rpdo_deadline(self, bus_now_s: float) -> None:
        """RPDO1's event timer (0x1400:5, ms) as a deadline: no set point within it and the drive
        holds zero current (EMCY 0x8250) until the next RPDO comes (EMCY 0x0000)."""
        if self.rpdo_expired:
            if self.last_rpdo_s != self._expired_rpdo_s:   # a set point came since: applied again
                self.rpdo_expired = False
                self._emcy(0x0000, 0x00)
            return
        if bus_now_s >= self.rpdo_deadline_s() - BUS_TIME_EPS_S:
            self.rpdo_expired, self._expired_rpdo_s, self.expired_at_s = True, self.last_rpdo_s, bus_now_s
            self._emcy(EMCY_RPDO_TIMEOUT, ERROR_REGISTER_COMMUNICATION | ERROR_REGISTER_GENERIC)
            was_a, self.current_a = self.current_a, 0.0
            self.load.apply(self.joint, 0.0, True)
            self.events.append(f"drive {self.node_id}: no set point for {(bus_now_s - self.last_rpdo_s) * 1000:.1f} "
                               f"ms: "
                               f"EMCY 0x8250, zero current (was {was_a:.1f} A)")

    def _apply_set_point(self) -> None:
        """The set point is per mille of the rated torque 0x6076; the drive clamps it to
        0x6072/0x6073 and shows that in statusword bit 11."""
        m = self.motor
        enabled = self.state is State.OPERATION_ENABLED
        rated_torque = self._get(Obj.MOTOR_RATED_TORQUE) / 1000.0
        live = enabled and not self.rpdo_expired
        current = rated_torque * self._get(Obj.TARGET_TORQUE) / 1000.0 / m.torque_constant_nm_per_a if live else 0.0
        max_torque_a = self._get(Obj.MAX_TORQUE) / 1000.0 * rated_torque / m.torque_constant_nm_per_a
        max_current_a = self._get(Obj.MAX_CURRENT) / 1000.0 * self._get(Obj.MOTOR_RATED_CURRENT) / 1000.0
        limit = min(m.max_current_a, max_torque_a, max_current_a)
        self.limit_active = abs(current) > limit + 1e-9
        self.current_a = max(-limit, min(limit, current))
        self.load.apply(self.joint, self.current_a, enabled)

    def _counts_per_rad(self) -> float:
        return self.motor.encoder_counts_per_rev * self.motor.gear_ratio / (2.0 * math.pi)

    def _position_counts(self) -> int:
        m = self.motor
        return int(round((self.q + m.zero_offset_rad) * self._counts_per_rad() * m.polarity))

    def _velocity_counts(self) -> int:
        return int(round(self.qd * self._counts_per_rad() * self.motor.polarity))

    @property
    def target_permille(self) -> int:
        return self._get(Obj.TARGET_TORQUE)

    @target_permille.setter
    def target_permille(self, value: int) -> None:   # as an earlier run left the drive
        self._set(Obj.TARGET_TORQUE, 0, value)


def emulated_drives(node_ids: Sequence[int], motors: Sequence[MotorModel], channel: str = "",
                    send: Any = None, load: JointLoad | None = None, clock: str = "sync") -> list[EmulatedDrive]:
    """The leg's drives: each with a joint of its own, or all on one `load` (joint i = drive i)."""
    return [EmulatedDrive(node_id, channel, motor, send=send, load=load, joint=i, clock=clock)
            for i, (node_id, motor) in enumerate(zip(node_ids, motors))]


def tick_at_deadlines(drives: Sequence[EmulatedDrive], now_s: float, bus_now_s: float,
                      advance: Callable[[float], None] | None = None) -> None:
    """Timed drives on the bus's clock: each set-point deadline (0x1400:5) that ran out before
    bus_now_s acts at its own time, as the drive's hardware timer does, however late this process
    got here; `advance(t)` first moves what the drives turn (the leg) on to that time."""
    while (due := min(d.rpdo_deadline_s() for d in drives)) <= bus_now_s:
        if advance is not None:
            advance(due)
        for d in drives:
            d.tick(now_s, due)
