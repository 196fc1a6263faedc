"""The CANopen master of the leg's two drives (no ROS).

`canopen` does NMT, SDO (configuration only, never in the cycle) and EMCY; the cyclic exchange is
packed by hand with protocol.py (measured here: ~0.2 ms per cycle against ~0.4 ms with canopen's PDO
API). Every 2 ms `cycle()` sends one RPDO per drive and a SYNC (on socketcan the SYNC is sent
by the kernel with `send_periodic`), and returns what the drives' TPDOs said after the last SYNC.

Each sample is stamped with the time its SYNC was on the bus: the receive time stamp of the
SYNC's echo (socketcan: the kernel's; hop_unix and virtual: the sender's clock when it went out),
never a count of periods, so a SYNC that comes late is measured (`late_syncs`), not assumed.

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

import math
import struct
import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping, NamedTuple, Sequence

import can
import canopen
import numpy as np

from hop_driver.parameters import SPECS
from hop_driver.protocol import (
    EMCY_HEARTBEAT,
    ENABLE_PATH,
    FAULT_STATES,
    INTERPOLATION_PERIOD_EXPONENT,
    PDO_DISABLED,
    RPDO1_MAP,
    TORQUE_SLOPE_STEP,
    TPDO1_MAP,
    TPDO2_MAP,
    TPDO_NO_RTR,
    TRANSMISSION_SYNC,
    UNUSED_PDOS,
    Cob,
    Control,
    Mode,
    Nmt,
    NmtState,
    Obj,
    Rpdo1,
    State,
    decode_emcy,
    decode_tpdo1,
    decode_tpdo2,
    encode_rpdo1,
    pdo_mapping_entry,
    state_from_statusword,
)
from hop_driver.receiver import Receiver
from hop_vmc.parameters import SPECS as VMC_SPECS
from hop_vmc.parameters import Binding, tuple_of

#: What a drive's 0x603F = 0x8130 (heartbeat event) at configure says
LOST_MASTER = ", its master heartbeat was lost: the last driver died"
#: Attempts of an SDO transfer that times out (a drive that boots late, a lost frame).
SDO_ATTEMPTS = 3
#: SYNC times kept (by the SYNC's number on the bus), for the sample time of a reading.
SYNC_TIMES = 64
#: A SYNC this many periods after the one before is late (counted in `late_syncs`).
LATE_SYNC_PERIODS = 1.5


class DriveError(Exception):
    """Something went wrong with a drive or the bus."""


class DriveTimeoutError(DriveError):
    """A drive did not answer in time (SDO): booting, gone, or the bus lost the frames."""


class SdoRefusedError(DriveError):
    """A drive answered an SDO transfer with an abort (CiA 301 table 22): it is there and says no.
    `abort_code`: what it said (0x06020000 no such object, 0x06090030 value out of range, ...)."""

    def __init__(self, message: str, abort_code: int) -> None:
        super().__init__(message)
        self.abort_code = abort_code


class SdoReplyError(DriveError):
    """A drive's SDO upload that does not fit the object read (too few bytes)."""


#: Each DriverConfig field's parameter and reader: its declaration gives the default and the range
DRIVER = Binding({**VMC_SPECS, **SPECS}, {
    "interface": ("can.interface", str),
    "channel": ("can.channel", str),
    "bitrate": ("can.bitrate", int),
    "node_ids": ("drives.node_ids", tuple_of(int)),
    "joints": ("joints", tuple_of(str)),
    "polarity": ("drives.polarity", tuple_of(int)),
    "encoder_counts_per_rev": ("drives.encoder_counts_per_rev", float),
    "zero_offsets_rad": ("drives.zero_offsets_rad", tuple_of(float)),
    "gear_ratio": ("actuator.gear_ratio", float),
    "torque_constant_nm_per_a": ("actuator.torque_constant_nm_per_a", float),
    "rated_current_a": ("actuator.rated_current_a", float),
    "max_current_a": ("actuator.max_current_a", float),
    "cycle_period_s": ("control_period_s", float),
    **{f: (f"drives.{f}", int) for f in ("heartbeat_ms", "master_node_id", "consumer_heartbeat_ms", "rpdo_timeout_ms",
                                        "abort_connection_option", "tpdo_timeout_cycles")},
    **{f: (f"drives.{f}", float) for f in ("heartbeat_timeout_s", "receive_lag_timeout_s", "enable_timeout_s",
                                          "fault_reset_timeout_s", "sdo_timeout_s")},
})
_d = DRIVER.default


@dataclass(frozen=True)
class DriverConfig:
    """The drives and the bus (defaults and ranges: their declarations, DRIVER)."""

    interface: str = _d("interface")
    channel: str = _d("channel")
    bitrate: int = _d("bitrate")
    node_ids: tuple[int, ...] = _d("node_ids")
    joints: tuple[str, ...] = _d("joints")
    polarity: tuple[int, ...] = _d("polarity")
    encoder_counts_per_rev: float = _d("encoder_counts_per_rev")
    zero_offsets_rad: tuple[float, ...] = _d("zero_offsets_rad")
    gear_ratio: float = _d("gear_ratio")
    torque_constant_nm_per_a: float = _d("torque_constant_nm_per_a")
    rated_current_a: float = _d("rated_current_a")
    max_current_a: float = _d("max_current_a")
    cycle_period_s: float = _d("cycle_period_s")
    heartbeat_ms: int = _d("heartbeat_ms")
    heartbeat_timeout_s: float = _d("heartbeat_timeout_s")
    master_node_id: int = _d("master_node_id")   # our heartbeat's node ID (COB 0x700 + it), every heartbeat_ms
    consumer_heartbeat_ms: int = _d("consumer_heartbeat_ms")   # 0x1016 on the drives; 0: off
    rpdo_timeout_ms: int = _d("rpdo_timeout_ms")   # 0x1400:5 on the drives: no set point this long, zero current
    abort_connection_option: int = _d("abort_connection_option")   # 0x6007 on the drives: the reaction to it
    tpdo_timeout_cycles: int = _d("tpdo_timeout_cycles")
    receive_lag_timeout_s: float = _d("receive_lag_timeout_s")
    enable_timeout_s: float = _d("enable_timeout_s")
    fault_reset_timeout_s: float = _d("fault_reset_timeout_s")
    sdo_timeout_s: float = _d("sdo_timeout_s")

    def __post_init__(self) -> None:
        DRIVER.check(self)
        n = len(self.node_ids)
        if n != 2 or len(set(self.node_ids)) != 2 or not all(1 <= i <= 127 for i in self.node_ids):
            raise ValueError(f"DriverConfig.node_ids must be two different IDs in 1..127, got {self.node_ids}")
        if self.master_node_id in self.node_ids:
            raise ValueError(f"DriverConfig.master_node_id must not be a drive's, got {self.master_node_id}")
        if self.consumer_heartbeat_ms and self.consumer_heartbeat_ms <= self.heartbeat_ms:
            raise ValueError(f"DriverConfig.consumer_heartbeat_ms ({self.consumer_heartbeat_ms}) must exceed "
                             f"heartbeat_ms ({self.heartbeat_ms}), our heartbeat's period")
        for name in ("joints", "polarity", "zero_offsets_rad"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"DriverConfig.{name} needs {n} entries, got {getattr(self, name)}")
        if any(p not in (1, -1) for p in self.polarity):
            raise ValueError(f"DriverConfig.polarity entries must be 1 or -1, got {self.polarity}")
        for name in ("rated_current_a", "max_current_a"):   # their declarations allow 0 (the robot model's)
            if not getattr(self, name) > 0.0:
                raise ValueError(f"DriverConfig.{name} must be > 0, got {getattr(self, name)}")

    @property
    def counts_per_rad(self) -> float:
        return self.encoder_counts_per_rev * self.gear_ratio / (2.0 * math.pi)

    @classmethod
    def from_parameters(cls, v: Mapping[str, Any]) -> "DriverConfig":
        """From the driver's flat parameters (driver.yaml's); a parameter not set takes its default."""
        return cls(**DRIVER.read(v))


class Reading(NamedTuple):
    """The drives after the last SYNC; arrays in joint order."""

    q_rad: np.ndarray
    qd_rad_s: np.ndarray
    current_a: np.ndarray
    statusword: tuple[int, ...]
    states: tuple[State, ...]
    sample_time_s: float = math.nan   # when the drives sampled these values: their SYNC on the bus [s, time.time()]
    sample_sync: int = 0              # that SYNC's number on the bus (0: none yet)


class _Latest:
    """Newest TPDO values of one drive, written by the bus thread, read by the cycle."""

    def __init__(self) -> None:
        self.position = 0
        self.velocity = 0
        self.statusword = 0
        self.current = 0
        self.tpdo1_sync = -1      # the bus's SYNC count when TPDO1 (position, velocity) last came
        self.tpdo2_sync = -1      # ... and TPDO2 (statusword, current)
        self.watch_from_sync = -1   # the TPDO watchdog counts from here if later (the drive configured again)
        self.heartbeat_sync = 0
        self.emcy: list[tuple[int, int]] = []   # every EMCY since the last pop_emcy, oldest first
        self.boot_ups = 0         # boot-up messages (heartbeat COB, state 0) since the last pop_boot_ups

    @property
    def tpdo_sync(self) -> int:
        """The SYNC count of the older of the two TPDOs (-1: one of them never came)."""
        return min(self.tpdo1_sync, self.tpdo2_sync)


def cob_id_flags(comm: int) -> int:
    """The flags of a PDO's COB-ID besides bit 31 (valid): bit 30 (no RTR) for a TPDO
    (communication objects 0x1800-0x19FF), none for an RPDO (its bit 30 is reserved)."""
    return TPDO_NO_RTR if Obj.TPDO1_COMM <= comm < Obj.TPDO1_COMM + 0x200 else 0


def filters_natively(bus: can.BusABC) -> bool:
    """The interface filters in its kernel, hub or hardware (it has python-can's `_apply_filters`).
    Where python-can would filter in Python instead, the receive thread takes every frame (and drops
    what it does not read): python-can's filtered recv(0) answers None with frames still waiting,
    which would look to the thread like a bus gone quiet."""
    return type(bus)._apply_filters is not can.BusABC._apply_filters


def receive_filters(node_ids: Sequence[int]) -> list[dict[str, Any]]:
    """python-can acceptance filters for what the master reads: the SYNC's echo (its time on the
    bus), and of each drive its TPDOs, EMCY, SDO answers and heartbeat; not our set points' echoes."""
    ids = [Cob.SYNC] + [base + n for n in node_ids for base in (Cob.TPDO1, Cob.TPDO2, Cob.EMCY, Cob.SDO_TX,
                                                                Cob.HEARTBEAT)]
    return [{"can_id": int(i), "can_mask": 0x7FF, "extended": False} for i in ids]


#: What opens the master's bus from its configuration (ElmoMaster's `bus`)
BusFactory = Callable[[DriverConfig], can.BusABC]


class ElmoMaster:
    """The CANopen master of the drives. Its bus is the one `can.interface` and `can.channel`
    name, opened at open(); `bus`, where given, opens it instead: a composition that has the
    drives in its own process hands in the bus they are on (with receive_own_messages)."""

    def __init__(self, config: DriverConfig, bus: BusFactory | None = None) -> None:
        self.config = config
        self.bus: can.BusABC | None = None
        self.network: canopen.Network | None = None
        self.nodes: list[canopen.RemoteNode] = []
        self._open_bus = bus
        self.bus_syncs = 0        # echoes of our SYNC seen by the receive thread: the bus's own count
        self.latest = [_Latest() for _ in config.node_ids]
        self.mode: Mode | None = None
        self.cycles = 0
        self._sync_task: Any = None
        self.receiver: Receiver | None = None   # the receive thread, from open() to close()
        self.rated_current_a = [config.rated_current_a] * len(config.node_ids)
        # torque set points are per mille of the motor's rated torque (0x6076), read at configure
        self.rated_torque_nm = [config.torque_constant_nm_per_a * config.rated_current_a] * len(config.node_ids)
        self.drive_max_current_a = [config.max_current_a] * len(config.node_ids)   # from 0x6072 and 0x6073
        self.notes: list[str] = []   # what configure found worth a warning
        self._supervised: list[canopen.RemoteNode] = []   # drives whose 0x1016 watches our heartbeat
        # when each SYNC was on the bus (its echo's receive time stamp: socketcan's kernel time,
        # the hop_unix and virtual buses' send time), by its number there: the drives sample then
        self._sync_time_s = [math.nan] * SYNC_TIMES
        self.late_syncs = 0   # SYNCs more than LATE_SYNC_PERIODS after the one before
        #: Called on the receive thread with each complete sample (both TPDOs of every drive after
        #: one SYNC), once per SYNC: the driver publishes it at once.
        self.on_sample: Callable[[Reading], None] | None = None
        self._sampled_sync = 0
        #: our heartbeat goes out with every this many cycles (the first with cycle 0)
        self.heartbeat_every = max(1, int(round(config.heartbeat_ms / 1000.0 / config.cycle_period_s)))

    # --- lifecycle
    def open(self) -> None:
        c = self.config
        try:
            if self._open_bus is not None:
                self.bus = self._open_bus(c)
            else:
                kwargs: dict[str, Any] = {"interface": c.interface, "channel": c.channel, "receive_own_messages": True}
                if c.interface not in ("virtual",):
                    kwargs["bitrate"] = c.bitrate
                self.bus = can.Bus(**kwargs)
            # canopen's Network sends through the bus; frames come in through our Receiver, not
            # through Network.connect()'s Notifier (hop_driver.receiver: the 2 ms path's frames by
            # one dict lookup)
            self.network = canopen.Network(self.bus)
        except (can.CanError, OSError, ValueError, ImportError) as err:
            self.close()
            raise DriveError(f"cannot open CAN {c.interface}:{c.channel}: {err}") from err
        fast = {Cob.SYNC: self._sync_echo}
        for i, node_id in enumerate(c.node_ids):
            node = canopen.RemoteNode(node_id, canopen.ObjectDictionary())
            node.sdo.RESPONSE_TIMEOUT = c.sdo_timeout_s
            self.network.add_node(node)
            self.nodes.append(node)
            fast[Cob.TPDO1 + node_id] = self._tpdo1_callback(i)
            fast[Cob.TPDO2 + node_id] = self._tpdo2_callback(i)
            self.network.subscribe(Cob.EMCY + node_id, self._emcy_callback(i))
            self.network.subscribe(Cob.HEARTBEAT + node_id, self._heartbeat_callback(i))
        try:   # the bus (the kernel, the hub) hands us only what we read: no wake-up for our own set points
            if filters_natively(self.bus):
                self.bus.set_filters(receive_filters(c.node_ids))
        except can.CanError as err:
            self.close()
            raise DriveError(f"cannot set CAN filters on {c.interface}:{c.channel}: {err}") from err
        self.receiver = Receiver(self.bus, self.network.notify, fast, drop=[Cob.RPDO1 + n for n in c.node_ids])
        self.receiver.start()

    def _sync_echo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        t_s = timestamp if timestamp > 0.0 else time.time()   # an interface without time stamps: now
        previous = self._sync_time_s[self.bus_syncs % SYNC_TIMES]
        if self.bus_syncs and t_s - previous > LATE_SYNC_PERIODS * self.config.cycle_period_s:
            self.late_syncs += 1
        self.bus_syncs += 1
        self._sync_time_s[self.bus_syncs % SYNC_TIMES] = t_s

    def _tpdo1_callback(self, i: int):
        def cb(can_id: int, data: bytearray, timestamp: float) -> None:
            p = decode_tpdo1(data)
            latest = self.latest[i]
            latest.position, latest.velocity = p.position_counts, p.velocity_counts_s
            latest.tpdo1_sync = self.bus_syncs
            self._maybe_sample()
        return cb

    def _tpdo2_callback(self, i: int):
        def cb(can_id: int, data: bytearray, timestamp: float) -> None:
            p = decode_tpdo2(data)
            latest = self.latest[i]
            latest.statusword, latest.current = p.statusword, p.current_permille
            latest.tpdo2_sync = self.bus_syncs
            self._maybe_sample()
        return cb

    def _maybe_sample(self) -> None:
        """On the receive thread after each TPDO: hand on the sample once every drive's TPDOs of
        one SYNC are in."""
        sync = self.latest[0].tpdo1_sync
        if self.on_sample is None or sync <= self._sampled_sync:
            return
        if all(latest.tpdo1_sync == sync and latest.tpdo2_sync == sync for latest in self.latest):
            self._sampled_sync = sync
            self.on_sample(self.reading())

    def _emcy_callback(self, i: int):
        def cb(can_id: int, data: bytearray, timestamp: float) -> None:
            e = decode_emcy(data)
            self.latest[i].emcy.append((e.error_code, e.error_register))
        return cb

    def _heartbeat_callback(self, i: int):
        def cb(can_id: int, data: bytearray, timestamp: float) -> None:
            latest = self.latest[i]
            latest.heartbeat_sync = self.bus_syncs
            if data[:1] == bytes([NmtState.BOOTUP]):   # the drive (re)started: its configuration is gone
                latest.boot_ups += 1
        return cb

    def _heartbeat_message(self) -> can.Message:
        """Our heartbeat (NMT state operational), which the drives consume (0x1016)."""
        return can.Message(arbitration_id=Cob.HEARTBEAT + self.config.master_node_id,
                           data=bytes([NmtState.OPERATIONAL]), is_extended_id=False)

    def _sdo_write(self, node: canopen.RemoteNode, index: int, sub: int, fmt: str, value: int,
                   attempts: int = SDO_ATTEMPTS) -> None:
        self._sdo(node, f"write 0x{index:04X}:{sub}", lambda: node.sdo.download(index, sub, struct.pack(fmt, value)),
                  attempts)

    def _sdo_read(self, node: canopen.RemoteNode, index: int, sub: int, fmt: str) -> int:
        raw = self._sdo(node, f"read 0x{index:04X}:{sub}", lambda: node.sdo.upload(index, sub))
        try:
            return struct.unpack(fmt, raw[:struct.calcsize(fmt)])[0]
        except struct.error as err:
            raise SdoReplyError(f"drive {node.id}: SDO read 0x{index:04X}:{sub}: {len(raw)} bytes: {err}") from err

    def _sdo(self, node: canopen.RemoteNode, what: str, call: Any, attempts: int = SDO_ATTEMPTS) -> Any:
        """One SDO transfer; a time-out (a drive still booting, a lost frame) is retried up to
        `attempts` times, an abort (the drive refused) is not."""
        for attempt in range(1, attempts + 1):
            try:
                return call()
            except canopen.SdoAbortedError as err:
                raise SdoRefusedError(f"drive {node.id}: SDO {what} refused: {err}", err.code) from err
            except canopen.SdoCommunicationError as err:
                if attempt == attempts:
                    raise DriveTimeoutError(f"drive {node.id}: SDO {what} failed {attempts} times: {err}") from err
        raise AssertionError("unreachable")

    def configure(self) -> None:
        """SDO configuration (pre-operational): mode, cycle, heartbeat, PDO mapping; then start."""
        c = self.config
        assert self.network is not None
        self.network.send_message(Cob.NMT, bytes([Nmt.PRE_OPERATIONAL, 0]))
        for latest in self.latest:   # a drive that booted before this configuration lost nothing of it
            latest.boot_ups = 0
        modes = []
        self.notes = []
        for i, node in enumerate(self.nodes):
            self._quiet(node)
            modes.append(self._set_mode(node))
            self._set_timing_and_supervision(node)
            self._read_limits(i, node)
            self._map_pdos(node)
        self.mode = modes[0]
        # no heartbeat of ours yet: a consumer starts watching at the first one it gets (CiA 301),
        # and ours come with the cycle (cycle 0 sends one). Sent here, the drives would count the
        # time until the first cycle: in a composed process the executor spins only once the
        # other nodes are built, seconds on a loaded machine, and the drives faulted (0x8130)
        self.network.send_message(Cob.NMT, bytes([Nmt.START, 0]))
        if c.interface == "socketcan" and self._open_bus is None:  # kernel-timed SYNC (a bus handed in: ours)
            self._sync_task = self.bus.send_periodic(can.Message(arbitration_id=Cob.SYNC, data=b"",
                                                                 is_extended_id=False),
                                                     c.cycle_period_s)

    def _quiet(self, node: canopen.RemoteNode) -> None:
        """Disabled, its set point zero, and a fault from before us said."""
        # a drive left enabled by an earlier run keeps acting on its old set point while we
        # configure it: disable it and zero its set point first
        self._sdo_write(node, Obj.CONTROLWORD, 0, "<H", int(Control.DISABLE_VOLTAGE))
        self._sdo_write(node, Obj.TARGET_TORQUE, 0, "<h", 0)
        statusword = self._sdo_read(node, Obj.STATUSWORD, 0, "<H")
        if state_from_statusword(statusword) in FAULT_STATES:   # from before us: say why
            code = self._sdo_read(node, Obj.ERROR_CODE, 0, "<H")
            self.notes.append(f"drive {node.id} is in Fault from before this start (0x603F = 0x{code:04X}"
                              f"{LOST_MASTER if code == EMCY_HEARTBEAT else ''}"
                              f"): ~/reset_fault clears it once its cause is gone")

    def _set_mode(self, node: canopen.RemoteNode) -> Mode:
        """Cyclic synchronous torque where the drive has it, else profile torque (0x6502, 0x6060)."""
        supported = self._sdo_read(node, Obj.SUPPORTED_MODES, 0, "<I")
        mode = Mode.CYCLIC_SYNC_TORQUE if supported & (1 << (Mode.CYCLIC_SYNC_TORQUE - 1)) else Mode.PROFILE_TORQUE
        if not supported & (1 << (mode - 1)):
            raise DriveError(f"drive {node.id} supports neither cyclic synchronous nor profile torque")
        self._sdo_write(node, Obj.MODES_OF_OPERATION, 0, "<b", mode)
        if mode == Mode.PROFILE_TORQUE:   # the set point ramps at this slope: make it a step
            self._sdo_write(node, Obj.TORQUE_SLOPE, 0, "<I", TORQUE_SLOPE_STEP)
        return mode

    def _set_timing_and_supervision(self, node: canopen.RemoteNode) -> None:
        """The cycle (0x1006, 0x60C2), the heartbeats (0x1017, 0x1016) and the reaction to ours lost (0x6007)."""
        c = self.config
        self._sdo_write(node, Obj.COMM_CYCLE_PERIOD, 0, "<I", int(round(c.cycle_period_s * 1e6)))
        period_ms = int(round(c.cycle_period_s * 1e3))
        self._sdo_write(node, Obj.INTERPOLATION_PERIOD, 1, "<B", period_ms)
        self._sdo_write(node, Obj.INTERPOLATION_PERIOD, 2, "<b", INTERPOLATION_PERIOD_EXPONENT)
        self._sdo_write(node, Obj.HEARTBEAT_PRODUCER, 0, "<H", c.heartbeat_ms)
        # drive-side supervision: the drive watches our heartbeat and stops by itself when it
        # stops (this process hung or died), whatever happens on this computer
        self._sdo_write(node, Obj.CONSUMER_HEARTBEAT, 1, "<I",
                        (c.master_node_id << 16) | c.consumer_heartbeat_ms if c.consumer_heartbeat_ms else 0)
        if c.consumer_heartbeat_ms:
            if node not in self._supervised:
                self._supervised.append(node)
        self._sdo_write(node, Obj.ABORT_CONNECTION, 0, "<h", c.abort_connection_option)

    def _read_limits(self, i: int, node: canopen.RemoteNode) -> None:
        """The drive's rated current and torque (the set point's units) and its current limit."""
        c = self.config
        rated_current = self._sdo_read(node, Obj.MOTOR_RATED_CURRENT, 0, "<I") / 1000.0
        self.rated_current_a[i] = rated_current or c.rated_current_a
        rated_torque = self._sdo_read(node, Obj.MOTOR_RATED_TORQUE, 0, "<I") / 1000.0
        self.rated_torque_nm[i] = rated_torque or c.torque_constant_nm_per_a * self.rated_current_a[i]
        max_torque_a = (self._sdo_read(node, Obj.MAX_TORQUE, 0, "<H") / 1000.0 * self.rated_torque_nm[i]
                        / c.torque_constant_nm_per_a)
        max_current_a = self._sdo_read(node, Obj.MAX_CURRENT, 0, "<H") / 1000.0 * self.rated_current_a[i]
        self.drive_max_current_a[i] = min(max_torque_a, max_current_a)
        if self.drive_max_current_a[i] < c.max_current_a - 1e-6:
            self.notes.append(f"drive {node.id} limits the current to {self.drive_max_current_a[i]:.1f} A "
                              f"(0x6072 torque {max_torque_a:.1f} A, 0x6073 current {max_current_a:.1f} A), below "
                              f"actuator.max_current_a {c.max_current_a:.1f} A: commands are clamped to it")

    def _map_pdos(self, node: canopen.RemoteNode) -> None:
        """Our PDOs mapped and SYNC-triggered, the others disabled."""
        for comm, cob in UNUSED_PDOS:
            self._sdo_write(node, comm, 1, "<I", PDO_DISABLED | cob_id_flags(comm) | (cob + node.id))
        for comm, mapping, entries, cob in ((Obj.RPDO1_COMM, Obj.RPDO1_MAP, RPDO1_MAP, Cob.RPDO1),
                                            (Obj.TPDO1_COMM, Obj.TPDO1_MAP, TPDO1_MAP, Cob.TPDO1),
                                            (Obj.TPDO2_COMM, Obj.TPDO2_MAP, TPDO2_MAP, Cob.TPDO2)):
            self._sdo_write(node, comm, 1, "<I", PDO_DISABLED | cob_id_flags(comm) | (cob + node.id))
            self._sdo_write(node, mapping, 0, "<B", 0)
            for k, (index, sub, bits) in enumerate(entries, 1):
                self._sdo_write(node, mapping, k, "<I", pdo_mapping_entry(index, sub, bits))
            self._sdo_write(node, mapping, 0, "<B", len(entries))
            self._sdo_write(node, comm, 2, "<B", TRANSMISSION_SYNC)
            if comm == Obj.RPDO1_COMM:
                self._rpdo_deadline(node)
            self._sdo_write(node, comm, 1, "<I", cob_id_flags(comm) | (cob + node.id))

    def _rpdo_deadline(self, node: canopen.RemoteNode) -> None:
        """The set point's deadline on the drive: RPDO1's event timer 0x1400:5 [ms] (CiA 301 v4.2).
        A drive without it is still stopped by its heartbeat consumer (0x1016), later: say so."""
        c = self.config
        try:
            self._sdo_write(node, Obj.RPDO1_COMM, 5, "<H", c.rpdo_timeout_ms, attempts=1)
        except DriveError as err:
            if c.rpdo_timeout_ms:
                self.notes.append(f"drive {node.id} takes no RPDO deadline (0x1400:5 = {c.rpdo_timeout_ms} ms: {err}): "
                                  f"a dead master is stopped by its heartbeat consumer only "
                                  f"({c.consumer_heartbeat_ms} ms)")

    def close(self) -> None:
        """Stop everything we opened; safe to call twice and after a failed open."""
        if self._sync_task is not None:
            self._sync_task.stop()
            self._sync_task = None
        if self.network is not None:
            # leaving in order is no lost master: the drives stop watching our heartbeat first,
            # or they would fault 0x8130 a consumer time after we close and the next start would
            # find them in Fault. One attempt each: a drive that does not answer faults as it should
            for node in self._supervised:
                try:
                    self._sdo_write(node, Obj.CONSUMER_HEARTBEAT, 1, "<I", 0, attempts=1)
                except (DriveError, can.CanError, OSError):
                    pass
            self._supervised = []
            try:
                self.network.send_message(Cob.NMT, bytes([Nmt.PRE_OPERATIONAL, 0]))
            except (can.CanError, DriveError):
                pass
            if self.receiver is not None:
                self.receiver.stop()
                self.receiver = None
            self.network.disconnect()
            self.network = None
        elif self.bus is not None:
            self.bus.shutdown()
        self.bus = None
        self.nodes = []

    # --- the cycle
    def to_permille(self, i: int, current_a: float) -> int:
        """The target torque 0x6071 for a current: per mille of the motor's rated torque 0x6076,
        the current clamped to what the drive allows (0x6072, 0x6073)."""
        limit = self.drive_max_current_a[i]
        c = self.config
        torque = min(max(current_a, -limit), limit) * c.torque_constant_nm_per_a
        return int(round(c.polarity[i] * torque / self.rated_torque_nm[i] * 1000.0))

    def cycle(self, current_a: Sequence[float], controlwords: Sequence[int]) -> None:
        """Send set points and SYNC (`reading()` has what the drives sent). Raises DriveError when a
        write to the bus fails (bus-off and the like)."""
        assert self.bus is not None
        rpdo1, permille = Cob.RPDO1, self.to_permille
        frames = [can.Message(arbitration_id=rpdo1 + node_id, is_extended_id=False,
                              data=encode_rpdo1(Rpdo1(word, permille(i, float(current)))))
                  for i, (node_id, word, current) in enumerate(zip(self.config.node_ids, controlwords, current_a))]
        if self._sync_task is None:
            frames.append(can.Message(arbitration_id=Cob.SYNC, data=b"", is_extended_id=False))
        if self.cycles % self.heartbeat_every == 0:
            frames.append(self._heartbeat_message())
        try:
            # an interface that takes frames together (hop_unix: one datagram, one wake-up of the
            # hub) gets them so, in the same order; any other one frame by frame
            send_batch = getattr(self.bus, "send_batch", None)
            if send_batch is not None:
                send_batch(frames)
            else:
                for frame in frames:
                    self.bus.send(frame)
        except can.CanError as err:
            raise DriveError(f"CAN write failed: {err}") from err
        self.cycles += 1

    def reading(self) -> Reading:
        c = self.config
        per_rad = c.counts_per_rad
        q, qd, cur, sw, st = [], [], [], [], []
        for latest, pol, offset, rated in zip(self.latest, c.polarity, c.zero_offsets_rad, self.rated_current_a):
            q.append(pol * latest.position / per_rad - offset)
            qd.append(pol * latest.velocity / per_rad)
            cur.append(pol * latest.current / 1000.0 * rated)
            sw.append(latest.statusword)
            st.append(state_from_statusword(latest.statusword))
        # the values are from the SYNC of the oldest TPDO: the drives sampled them when it was on the bus
        sync = min(latest.tpdo_sync for latest in self.latest)
        known = 0 < sync and self.bus_syncs - sync < SYNC_TIMES - 1
        sampled = self._sync_time_s[sync % SYNC_TIMES] if known else math.nan
        return Reading(np.array(q), np.array(qd), np.array(cur), tuple(sw), tuple(st), sampled, max(sync, 0))

    def tpdo_age_cycles(self) -> list[int]:
        """Per drive, SYNCs seen on the bus since its older TPDO came (or since it was configured
        again, or since the first SYNC when it never sent one)."""
        ages = []
        for latest in self.latest:
            last = max(latest.tpdo_sync, latest.watch_from_sync) if latest.tpdo_sync >= 0 else -1
            ages.append(self.bus_syncs - last if last >= 0 else self.bus_syncs)
        return ages

    @property
    def sampled_sync(self) -> int:
        """The bus's number of the SYNC of the newest complete sample handed on (0: none yet)."""
        return self._sampled_sync

    def receive_lag_cycles(self) -> int:
        """SYNCs sent that the receive thread has not yet seen on the bus: how old the readings are."""
        return max(0, self.cycles - self.bus_syncs)

    def heartbeat_age_s(self) -> list[float]:
        """Time since each drive's last heartbeat, counted in SYNCs seen on the bus: a stall of
        our own process (seen here: 100 ms on a loaded 2-core machine) is not a drive's fault."""
        period = self.config.cycle_period_s
        return [(self.bus_syncs - latest.heartbeat_sync) * period for latest in self.latest]

    def pop_boot_ups(self) -> list[int]:
        """The node IDs of the drives that sent a boot-up message since the last call."""
        out = [self.config.node_ids[i] for i, latest in enumerate(self.latest) if latest.boot_ups]
        for latest in self.latest:
            latest.boot_ups = 0
        return out

    def reconfigure(self, node_id: int) -> None:
        """Configure one drive again (a drive that rebooted is back at its power-on values): the
        same SDOs as configure(), then NMT start for it alone. The cycle goes on meanwhile (the
        other drive keeps its SYNCs and our heartbeat). Raises DriveError when it does not answer."""
        assert self.network is not None
        i = self.config.node_ids.index(node_id)
        node = self.nodes[i]
        self._quiet(node)
        self._set_mode(node)
        self._set_timing_and_supervision(node)
        self._read_limits(i, node)
        self._map_pdos(node)
        # its TPDOs stopped while it rebooted and was configured: the watchdog starts again from now
        self.latest[i].watch_from_sync = self.bus_syncs
        self.network.send_message(Cob.NMT, bytes([Nmt.START, node_id]))

    def pop_emcy(self) -> list[tuple[int, int, int]]:
        """(node id, error code, register) of EMCY frames since the last call."""
        out = []
        for i, latest in enumerate(self.latest):
            while latest.emcy:
                out.append((self.config.node_ids[i], *latest.emcy.pop(0)))
        return out


def enable_controlwords(states: Sequence[State]) -> list[int]:
    """The next controlword of each drive on the way to operation enabled."""
    return [int(ENABLE_PATH[s]) for s in states]


def disable_controlwords(count: int) -> list[int]:
    return [int(Control.DISABLE_VOLTAGE)] * count


def fault_reset_controlwords(cycle: int, states: Sequence[State]) -> list[int]:
    """Controlwords of cycle `cycle` (0, 1, ...) of a fault reset. A CiA 402 drive resets on the
    rising edge of bit 7 only (DS402 transition 15), so the first cycle sends it low to every drive;
    then a drive still in Fault gets 0x0080, the others stay disabled."""
    if cycle == 0:
        return disable_controlwords(len(states))
    return [int(Control.FAULT_RESET) if st in FAULT_STATES else int(Control.DISABLE_VOLTAGE) for st in states]
