"""CANopen (CiA 301) and CiA 402 as data, both sides of the bus: the master's and a drive's. Pure Python.

Objects as IntEnum, frames as pure encode/decode functions returning NamedTuples. PDO layout
(CAN 2.0 frames carry at most 8 bytes, so the drive's four cyclic values take two TPDOs):

    RPDO1 0x200+id  controlword u16 | target torque i16 [per mille of rated]       (4 bytes)
    TPDO1 0x180+id  position actual i32 [counts] | velocity actual i32 [counts/s]  (8 bytes)
    TPDO2 0x280+id  statusword u16 | current actual i16 [per mille of rated]       (4 bytes)

All little endian, as CANopen is. Torque set points are sent in per mille of the rated torque,
which for a motor with a torque constant equals per mille of the rated current (0x6075).
"""

from __future__ import annotations

import struct
from enum import Enum, IntEnum
from typing import NamedTuple


class Obj(IntEnum):
    """Object dictionary indices used (CiA 301, CiA 402)."""

    ERROR_REGISTER = 0x1001
    COMM_CYCLE_PERIOD = 0x1006        # u32 [us]
    CONSUMER_HEARTBEAT = 0x1016       # sub 1: u32 (node id << 16) | time [ms]
    HEARTBEAT_PRODUCER = 0x1017       # u16 [ms]
    ABORT_CONNECTION = 0x6007         # i16: reaction to a heartbeat event (1 fault, 2 disable voltage, 3 quick stop)
    RPDO1_COMM = 0x1400
    RPDO2_COMM = 0x1401
    RPDO3_COMM = 0x1402
    RPDO4_COMM = 0x1403
    RPDO1_MAP = 0x1600
    TPDO1_COMM = 0x1800
    TPDO2_COMM = 0x1801
    TPDO3_COMM = 0x1802
    TPDO4_COMM = 0x1803
    TPDO1_MAP = 0x1A00
    TPDO2_MAP = 0x1A01
    ERROR_CODE = 0x603F               # u16
    CONTROLWORD = 0x6040              # u16
    STATUSWORD = 0x6041               # u16
    MODES_OF_OPERATION = 0x6060       # i8
    MODES_DISPLAY = 0x6061            # i8
    POSITION_ACTUAL = 0x6064          # i32 [counts]
    VELOCITY_ACTUAL = 0x606C          # i32 [counts/s]
    TARGET_TORQUE = 0x6071            # i16 [per mille of rated torque 0x6076]
    MAX_TORQUE = 0x6072               # u16 [per mille of rated torque 0x6076]
    MAX_CURRENT = 0x6073              # u16 [per mille of rated current 0x6075]
    MOTOR_RATED_CURRENT = 0x6075      # u32 [mA]
    MOTOR_RATED_TORQUE = 0x6076       # u32 [mN m], motor side
    CURRENT_ACTUAL = 0x6078           # i16 [per mille of rated current]
    TORQUE_SLOPE = 0x6087             # u32 [per mille of rated torque per s], profile torque mode
    INTERPOLATION_PERIOD = 0x60C2     # sub 1 u8 value, sub 2 i8 power of ten [s]
    SUPPORTED_MODES = 0x6502          # u32, bit (mode - 1)


class Mode(IntEnum):
    PROFILE_TORQUE = 4
    CYCLIC_SYNC_TORQUE = 10


class Cob(IntEnum):
    """COB-ID bases; add the node ID where one belongs."""

    NMT = 0x000
    SYNC = 0x080
    EMCY = 0x080
    TPDO1 = 0x180
    RPDO1 = 0x200
    TPDO2 = 0x280
    SDO_TX = 0x580
    SDO_RX = 0x600
    HEARTBEAT = 0x700


class Nmt(IntEnum):
    START = 0x01
    STOP = 0x02
    PRE_OPERATIONAL = 0x80
    RESET_NODE = 0x81
    RESET_COMMUNICATION = 0x82


class NmtState(IntEnum):
    """Heartbeat state byte."""

    BOOTUP = 0x00
    STOPPED = 0x04
    OPERATIONAL = 0x05
    PRE_OPERATIONAL = 0x7F


class Control(IntEnum):
    """CiA 402 controlword commands."""

    DISABLE_VOLTAGE = 0x0000
    QUICK_STOP = 0x0002
    SHUTDOWN = 0x0006
    SWITCH_ON = 0x0007           # also "disable operation"
    ENABLE_OPERATION = 0x000F
    FAULT_RESET = 0x0080


class State(Enum):
    """CiA 402 power states."""

    NOT_READY_TO_SWITCH_ON = "not ready to switch on"
    SWITCH_ON_DISABLED = "switch on disabled"
    READY_TO_SWITCH_ON = "ready to switch on"
    SWITCHED_ON = "switched on"
    OPERATION_ENABLED = "operation enabled"
    QUICK_STOP_ACTIVE = "quick stop active"
    FAULT_REACTION_ACTIVE = "fault reaction active"
    FAULT = "fault"


#: The power states in which a drive is in fault (a reset is needed to leave them).
FAULT_STATES = frozenset({State.FAULT, State.FAULT_REACTION_ACTIVE})


#: (mask, value, state) of the statusword, CiA 402 table 30.
STATUSWORD_STATES: tuple[tuple[int, int, State], ...] = (
    (0x4F, 0x00, State.NOT_READY_TO_SWITCH_ON),
    (0x4F, 0x40, State.SWITCH_ON_DISABLED),
    (0x6F, 0x21, State.READY_TO_SWITCH_ON),
    (0x6F, 0x23, State.SWITCHED_ON),
    (0x6F, 0x27, State.OPERATION_ENABLED),
    (0x6F, 0x07, State.QUICK_STOP_ACTIVE),
    (0x4F, 0x0F, State.FAULT_REACTION_ACTIVE),
    (0x4F, 0x08, State.FAULT),
)
STATUS_VOLTAGE_ENABLED = 0x0010

#: Statusword a drive reports in each state (bits 0-6, plus voltage enabled and remote).
STATUSWORD_OF: dict[State, int] = {
    State.NOT_READY_TO_SWITCH_ON: 0x0000,
    State.SWITCH_ON_DISABLED: 0x0040,
    State.READY_TO_SWITCH_ON: 0x0021 | STATUS_VOLTAGE_ENABLED,
    State.SWITCHED_ON: 0x0023 | STATUS_VOLTAGE_ENABLED,
    State.OPERATION_ENABLED: 0x0027 | STATUS_VOLTAGE_ENABLED,
    State.QUICK_STOP_ACTIVE: 0x0007 | STATUS_VOLTAGE_ENABLED,
    State.FAULT_REACTION_ACTIVE: 0x000F,
    State.FAULT: 0x0008,
}


def state_from_statusword(statusword: int) -> State:
    for mask, value, state in STATUSWORD_STATES:
        if statusword & mask == value:
            return state
    return State.NOT_READY_TO_SWITCH_ON


def command_of(controlword: int) -> Control | None:
    """Which device-control command a controlword carries (CiA 402 table 27)."""
    if controlword & 0x0080:
        return Control.FAULT_RESET
    low = controlword & 0x000F
    if low & 0x0002 == 0:
        return Control.DISABLE_VOLTAGE
    if low & 0x0006 == 0x0002:
        return Control.QUICK_STOP
    if low & 0x0007 == 0x0006:
        return Control.SHUTDOWN
    if low == 0x0007:
        return Control.SWITCH_ON
    if low == 0x000F:
        return Control.ENABLE_OPERATION
    return None


#: Drive side: (state, command) -> next state. Transitions of CiA 402 Fig. 25; anything not
#: listed leaves the state as it is.
DRIVE_TRANSITIONS: dict[tuple[State, Control], State] = {
    (State.SWITCH_ON_DISABLED, Control.SHUTDOWN): State.READY_TO_SWITCH_ON,                 # 2
    (State.READY_TO_SWITCH_ON, Control.SWITCH_ON): State.SWITCHED_ON,                       # 3
    (State.READY_TO_SWITCH_ON, Control.ENABLE_OPERATION): State.OPERATION_ENABLED,          # 3+4
    (State.SWITCHED_ON, Control.ENABLE_OPERATION): State.OPERATION_ENABLED,                 # 4
    (State.OPERATION_ENABLED, Control.SWITCH_ON): State.SWITCHED_ON,                        # 5
    (State.SWITCHED_ON, Control.SHUTDOWN): State.READY_TO_SWITCH_ON,                        # 6
    (State.READY_TO_SWITCH_ON, Control.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,          # 7
    (State.OPERATION_ENABLED, Control.SHUTDOWN): State.READY_TO_SWITCH_ON,                  # 8
    (State.OPERATION_ENABLED, Control.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,           # 9
    (State.SWITCHED_ON, Control.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,                 # 10
    (State.OPERATION_ENABLED, Control.QUICK_STOP): State.QUICK_STOP_ACTIVE,                 # 11
    (State.READY_TO_SWITCH_ON, Control.QUICK_STOP): State.SWITCH_ON_DISABLED,               # 7
    (State.SWITCHED_ON, Control.QUICK_STOP): State.SWITCH_ON_DISABLED,                      # 10
    (State.QUICK_STOP_ACTIVE, Control.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,           # 12
    (State.QUICK_STOP_ACTIVE, Control.ENABLE_OPERATION): State.OPERATION_ENABLED,           # 16
    (State.FAULT, Control.FAULT_RESET): State.SWITCH_ON_DISABLED,                           # 15
}


def drive_next_state(state: State, controlword: int) -> State:
    """A CiA 402 drive's reaction to a controlword (the device side of the power state machine)."""
    command = command_of(controlword)
    if command is None:
        return state
    return DRIVE_TRANSITIONS.get((state, command), state)


#: Master side: the controlword that moves a drive one step towards operation enabled.
ENABLE_PATH: dict[State, int] = {
    State.NOT_READY_TO_SWITCH_ON: Control.DISABLE_VOLTAGE,
    State.SWITCH_ON_DISABLED: Control.SHUTDOWN,
    State.READY_TO_SWITCH_ON: Control.SWITCH_ON,
    State.SWITCHED_ON: Control.ENABLE_OPERATION,
    State.OPERATION_ENABLED: Control.ENABLE_OPERATION,
    State.QUICK_STOP_ACTIVE: Control.DISABLE_VOLTAGE,
    State.FAULT_REACTION_ACTIVE: Control.DISABLE_VOLTAGE,
    State.FAULT: Control.DISABLE_VOLTAGE,   # a fault is reset only on request (reset_fault)
}


class Rpdo1(NamedTuple):
    controlword: int
    target_torque_permille: int


class Tpdo1(NamedTuple):
    position_counts: int
    velocity_counts_s: int


class Tpdo2(NamedTuple):
    statusword: int
    current_permille: int


class Emcy(NamedTuple):
    error_code: int
    error_register: int
    vendor: bytes


_RPDO1 = struct.Struct("<Hh")
_TPDO1 = struct.Struct("<ii")
_TPDO2 = struct.Struct("<Hh")
_EMCY = struct.Struct("<HB5s")
I16 = (-32768, 32767)


def encode_rpdo1(p: Rpdo1) -> bytes:
    return _RPDO1.pack(p.controlword & 0xFFFF, max(I16[0], min(I16[1], int(p.target_torque_permille))))


def decode_rpdo1(data: bytes) -> Rpdo1:
    return Rpdo1(*_RPDO1.unpack(bytes(data[:4])))


def encode_tpdo1(p: Tpdo1) -> bytes:
    return _TPDO1.pack(int(p.position_counts), int(p.velocity_counts_s))


def decode_tpdo1(data: bytes) -> Tpdo1:
    return Tpdo1(*_TPDO1.unpack(bytes(data[:8])))


def encode_tpdo2(p: Tpdo2) -> bytes:
    return _TPDO2.pack(p.statusword & 0xFFFF, max(I16[0], min(I16[1], int(p.current_permille))))


def decode_tpdo2(data: bytes) -> Tpdo2:
    return Tpdo2(*_TPDO2.unpack(bytes(data[:4])))


EMCY_HEARTBEAT = 0x8130   # life guard / heartbeat error (CiA 301)

#: EMCY codes (CiA 301 table 21) that report a degraded but working link: logged and shown, no stop.
EMCY_RPDO_TIMEOUT = 0x8250
EMCY_WARNINGS: dict[int, str] = {
    0x8110: "CAN overrun (a frame was lost)",
    0x8120: "CAN in error passive mode",
    0x8140: "recovered from bus-off",
    # the set-point RPDO's deadline (0x1400:5) ran out: the drive holds zero current until set
    # points come again (our cycle was late, docs/driver.md "Drive-side stop")
    EMCY_RPDO_TIMEOUT: "RPDO deadline missed (the drive held zero current until the next set point)",
}


def emcy_class(code: int, register: int) -> str:
    """'reset' for 0x00xx (error reset / no error: the drive's earlier error is gone), 'warning'
    for EMCY_WARNINGS and for any code sent with an empty error register (no error active),
    'error' for everything else: the drive has an error, the driver stops."""
    if code & 0xFF00 == 0x0000:
        return "reset"
    if code in EMCY_WARNINGS or register == 0:
        return "warning"
    return "error"


def encode_emcy(e: Emcy) -> bytes:
    return _EMCY.pack(e.error_code, e.error_register, e.vendor.ljust(5, b"\0")[:5])


def decode_emcy(data: bytes) -> Emcy:
    return Emcy(*_EMCY.unpack(bytes(data[:8]).ljust(8, b"\0")))


def pdo_mapping_entry(index: int, subindex: int, bits: int) -> int:
    """A PDO mapping entry: index << 16 | subindex << 8 | length in bits (CiA 301 7.4.8)."""
    return (index << 16) | (subindex << 8) | bits


#: What the driver maps into each PDO: (object, subindex, bits).
RPDO1_MAP = ((Obj.CONTROLWORD, 0, 16), (Obj.TARGET_TORQUE, 0, 16))
TPDO1_MAP = ((Obj.POSITION_ACTUAL, 0, 32), (Obj.VELOCITY_ACTUAL, 0, 32))
TPDO2_MAP = ((Obj.STATUSWORD, 0, 16), (Obj.CURRENT_ACTUAL, 0, 16))
PDO_DISABLED = 0x8000_0000
#: COB-ID bit 30 of a TPDO: no remote request (RTR) for it (CiA 301 7.5.2.35). Drives without RTR
#: support refuse a TPDO COB-ID that allows it; the driver asks for none. Reserved in an RPDO's COB-ID.
TPDO_NO_RTR = 0x4000_0000
TRANSMISSION_SYNC = 1   # act on / send at every SYNC
INTERPOLATION_PERIOD_EXPONENT = -3   # 0x60C2 sub 2: the period in 0x60C2 sub 1 is in milliseconds
#: 0x6087 in profile torque mode (4): rated torque per millisecond, i.e. a set point is a step
#: within one 2 ms cycle, as in cyclic synchronous torque mode [per mille of rated torque per s].
TORQUE_SLOPE_STEP = 1_000_000
STATUSWORD_LIMIT_ACTIVE = 0x0800   # bit 11: internal limit active (the drive clamped the set point)
#: The PDOs we do not use, disabled at configure (COB-ID with bit 31) whatever the drive had:
#: (communication object, COB-ID base).
UNUSED_PDOS = ((Obj.RPDO2_COMM, 0x300), (Obj.RPDO3_COMM, 0x400), (Obj.RPDO4_COMM, 0x500),
               (Obj.TPDO3_COMM, 0x380), (Obj.TPDO4_COMM, 0x480))
