"""The emulated drive is a strict CiA 301/402 device: what a real Elmo refuses, it refuses, with the
abort code CiA 301 gives, so that the driver's tests can fail. Talked to with canopen's own SDO
client (an implementation we did not write), on a virtual bus answered in bus order (hop_sim.emulated_bus.PolledBus)."""

from __future__ import annotations

import itertools
import struct
import time

import can
import canopen
import pytest

from hop_driver.protocol import STATUSWORD_OF, Cob, Nmt, NmtState, Obj, State
from hop_sim import emulator as emu
from hop_sim.emulated_bus import PolledBus
from hop_sim.emulator import EmulatedDrive, MotorModel

CHANNELS = itertools.count()
NODE = 1


class Rig:
    """One drive, canopen's SDO client, and a sniffer of everything the drive sends."""

    def __init__(self, motor: MotorModel = MotorModel()) -> None:
        channel = f"strict{next(CHANNELS)}"
        self.drive = EmulatedDrive(NODE, channel, motor)
        self.sniffer = can.Bus(interface="virtual", channel=channel)
        self.bus = PolledBus(can.Bus(interface="virtual", channel=channel), [self.drive])
        self.network = canopen.Network(self.bus)
        self.network.NOTIFIER_CYCLE = 0.02   # its receive thread stops within this at disconnect
        self.network.connect()
        self.node = canopen.RemoteNode(NODE, canopen.ObjectDictionary())
        self.node.sdo.RESPONSE_TIMEOUT = 0.3
        self.network.add_node(self.node)
        self.sent: set[int] = {Cob.NMT, Cob.SYNC}

    def close(self) -> None:
        self.network.disconnect()
        self.sniffer.shutdown()
        self.drive.close()

    def frames(self) -> list[tuple[int, bytes]]:
        """What the drive sent since the last call (not what we sent: NMT, SYNC, SDO requests, RPDOs)."""
        out = []
        while (msg := self.sniffer.recv(0.0)) is not None:
            if msg.arbitration_id not in self.sent and msg.arbitration_id != Cob.SDO_RX + NODE:
                out.append((msg.arbitration_id, bytes(msg.data)))
        return out

    def send(self, cob: int, data: bytes) -> None:
        self.sent.add(cob)
        self.bus.send(can.Message(arbitration_id=cob, data=data, is_extended_id=False))

    def nmt(self, command: int) -> None:
        self.send(Cob.NMT, bytes([command, NODE]))

    def sync(self, n: int = 1) -> None:
        for _ in range(n):
            self.send(Cob.SYNC, b"")

    def write(self, index: int, sub: int, fmt: str, value: int) -> None:
        self.node.sdo.download(index, sub, struct.pack(fmt, value))

    def read(self, index: int, sub: int, fmt: str) -> int:
        return struct.unpack(fmt, self.node.sdo.upload(index, sub))[0]

    def abort(self, index: int, sub: int, data: bytes) -> int:
        with pytest.raises(canopen.SdoAbortedError) as err:
            self.node.sdo.download(index, sub, data)
        return err.value.code

    def map_pdo(self, comm: int, mapping: int, entries: list[tuple[int, int, int]], cob: int, kind: int) -> None:
        """The CiA 301 sequence: invalidate, sub 0 = 0, entries, sub 0 = n, type, valid."""
        self.write(comm, 1, "<I", 0x8000_0000 | cob)
        self.write(mapping, 0, "<B", 0)
        for k, (index, sub, bits) in enumerate(entries, 1):
            self.write(mapping, k, "<I", index << 16 | sub << 8 | bits)
        self.write(mapping, 0, "<B", len(entries))
        self.write(comm, 2, "<B", kind)
        self.write(comm, 1, "<I", cob | (0x4000_0000 if comm >= Obj.TPDO1_COMM else 0))   # a TPDO: no RTR


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def test_identity_device_type_and_a_segmented_upload(rig):
    assert rig.read(0x1000, 0, "<I") == emu.DEVICE_TYPE_SERVO
    assert rig.read(0x1018, 1, "<I") == emu.ELMO_VENDOR_ID
    name = rig.node.sdo.upload(0x1008, 0)   # longer than 4 bytes: canopen's client does it segmented
    assert name.decode() == emu.DEVICE_NAME and len(name) > 4
    assert rig.read(Obj.STATUSWORD, 0, "<H") == STATUSWORD_OF[State.SWITCH_ON_DISABLED]


@pytest.mark.parametrize("index, sub, data, code", [
    (Obj.STATUSWORD, 0, struct.pack("<H", 0), emu.ABORT_READ_ONLY),
    (0x1000, 0, struct.pack("<I", 0), emu.ABORT_READ_ONLY),
    (Obj.SUPPORTED_MODES, 0, struct.pack("<I", 0xFF), emu.ABORT_READ_ONLY),
    (0x5FFF, 0, struct.pack("<H", 0), emu.ABORT_NOT_IN_OD),
    (0x1018, 9, struct.pack("<I", 0), emu.ABORT_SUBINDEX),
    (Obj.CONTROLWORD, 0, struct.pack("<I", 6), emu.ABORT_LENGTH),            # u16 written with 4 bytes
    (Obj.TARGET_TORQUE, 0, struct.pack("<b", 1), emu.ABORT_LENGTH),          # i16 written with 1 byte
    (Obj.MODES_OF_OPERATION, 0, struct.pack("<b", 99), emu.ABORT_VALUE_RANGE),   # no mode 99
    (Obj.MODES_OF_OPERATION, 0, struct.pack("<b", 8), emu.ABORT_VALUE_RANGE),    # CSP: not supported here
    (Obj.ABORT_CONNECTION, 0, struct.pack("<h", 7), emu.ABORT_VALUE_HIGH),
    (Obj.INTERPOLATION_PERIOD, 2, struct.pack("<b", 3), emu.ABORT_VALUE_HIGH),
    (Obj.INTERPOLATION_PERIOD, 1, struct.pack("<B", 0), emu.ABORT_VALUE_LOW),
    (Obj.TPDO1_MAP, 1, struct.pack("<I", 0x6041_0010), emu.ABORT_DEVICE_STATE),   # TPDO1 valid: no remapping
    (Obj.TPDO1_COMM, 1, struct.pack("<I", 0x1F1), emu.ABORT_VALUE_RANGE),          # new COB-ID while valid
    (Obj.TPDO1_COMM, 2, struct.pack("<B", 245), emu.ABORT_VALUE_RANGE),            # reserved type
    (Obj.TPDO2_COMM, 1, struct.pack("<I", 0x281), emu.ABORT_VALUE_RANGE),          # RTR allowed: no RTR here
], ids=lambda v: f"0x{v:04X}" if isinstance(v, int) and v > 0xFF else None)
def test_what_a_real_drive_refuses_is_refused_with_its_abort_code(rig, index, sub, data, code):
    assert rig.abort(index, sub, data) == code


def test_reading_a_missing_object_aborts(rig):
    with pytest.raises(canopen.SdoAbortedError) as err:
        rig.node.sdo.upload(0x2FFF, 0)
    assert err.value.code == emu.ABORT_NOT_IN_OD


def test_pdo_mapping_rules(rig):
    rig.write(Obj.TPDO1_COMM, 1, "<I", 0x8000_0000 | 0x181)          # invalid: may be remapped now
    # entries only while sub-index 0 is 0
    assert rig.abort(Obj.TPDO1_MAP, 1, struct.pack("<I", 0x6041_0010)) == emu.ABORT_UNSUPPORTED_ACCESS
    rig.write(Obj.TPDO1_MAP, 0, "<B", 0)
    # not mappable (rated current), wrong length, write-only direction for an RPDO
    assert rig.abort(Obj.TPDO1_MAP, 1, struct.pack("<I", 0x6075_0020)) == emu.ABORT_NOT_MAPPABLE
    assert rig.abort(Obj.TPDO1_MAP, 1, struct.pack("<I", 0x6041_0020)) == emu.ABORT_NOT_MAPPABLE
    rig.write(Obj.RPDO1_COMM, 1, "<I", 0x8000_0000 | 0x201)
    rig.write(Obj.RPDO1_MAP, 0, "<B", 0)
    assert rig.abort(Obj.RPDO1_MAP, 1, struct.pack("<I", 0x6041_0010)) == emu.ABORT_NOT_MAPPABLE   # statusword: ro
    # more than 64 bits
    for k in (1, 2, 3):
        rig.write(Obj.TPDO1_MAP, k, "<I", 0x6064_0020)
    assert rig.abort(Obj.TPDO1_MAP, 0, struct.pack("<B", 3)) == emu.ABORT_PDO_TOO_LONG
    rig.write(Obj.TPDO1_MAP, 0, "<B", 2)
    # no mapping change in operational, even with the PDO invalid
    rig.nmt(Nmt.START)
    assert rig.abort(Obj.TPDO1_MAP, 0, struct.pack("<B", 0)) == emu.ABORT_DEVICE_STATE


def test_pdos_follow_their_configuration(rig):
    """COB-ID, mapping and transmission type as written, not as assumed: TPDO1 moved to 0x1F1
    with the statusword alone, every 2nd SYNC; nothing on 0x181 any more."""
    rig.map_pdo(Obj.TPDO1_COMM, Obj.TPDO1_MAP, [(Obj.STATUSWORD, 0, 16)], 0x1F1, 2)
    for comm in (Obj.TPDO2_COMM, Obj.TPDO3_COMM, Obj.TPDO4_COMM):
        rig.write(comm, 1, "<I", 0x8000_0000 | 0x181)
    rig.nmt(Nmt.START)
    rig.frames()
    rig.sync(4)
    got = rig.frames()
    tpdo = [f for f in got if f[0] == 0x1F1]
    assert len(tpdo) == 2 and all(len(d) == 2 for _, d in tpdo), got
    assert not [f for f in got if f[0] in (0x181, 0x281, 0x381, 0x481)], got
    assert struct.unpack("<H", tpdo[0][1])[0] == STATUSWORD_OF[State.SWITCH_ON_DISABLED]


def test_rpdos_are_applied_at_the_next_sync_and_a_short_one_is_refused_with_emcy(rig):
    rig.map_pdo(Obj.RPDO1_COMM, Obj.RPDO1_MAP, [(Obj.CONTROLWORD, 0, 16), (Obj.TARGET_TORQUE, 0, 16)], 0x201, 1)
    rig.nmt(Nmt.START)
    rig.frames()
    rig.send(0x201, struct.pack("<Hh", 0x0006, 0))
    assert rig.drive.state is State.SWITCH_ON_DISABLED        # synchronous: not before the SYNC
    rig.sync()
    assert rig.drive.state is State.READY_TO_SWITCH_ON
    rig.send(0x201, struct.pack("<H", 0x0007))                  # 2 bytes for a 4-byte mapping
    rig.sync()
    assert rig.drive.state is State.READY_TO_SWITCH_ON         # not processed
    emcy = [d for cob, d in rig.frames() if cob == Cob.EMCY + NODE]
    assert emcy and struct.unpack_from("<H", emcy[0])[0] == emu.EMCY_PDO_LENGTH
    rig.write(Obj.RPDO1_COMM, 1, "<I", 0x8000_0000 | 0x201)    # disabled: ignored
    rig.send(0x201, struct.pack("<Hh", 0x0007, 0))
    rig.sync()
    assert rig.drive.state is State.READY_TO_SWITCH_ON


def test_enable_delay_and_fault_reaction(rig):
    m = MotorModel()
    rig.write(Obj.INTERPOLATION_PERIOD, 1, "<B", 2)
    rig.map_pdo(Obj.RPDO1_COMM, Obj.RPDO1_MAP, [(Obj.CONTROLWORD, 0, 16), (Obj.TARGET_TORQUE, 0, 16)], 0x201, 1)
    rig.nmt(Nmt.START)
    for cw in (0x0006, 0x0007):
        rig.send(0x201, struct.pack("<Hh", cw, 0))
        rig.sync()
    assert rig.drive.state is State.SWITCHED_ON
    syncs = 0
    while rig.drive.state is not State.OPERATION_ENABLED and syncs < 100:
        rig.send(0x201, struct.pack("<Hh", 0x000F, 0))
        rig.sync()
        syncs += 1
    # the motor is ready enable_delay_s after the enable command, not at once
    assert syncs == round(m.enable_delay_s / 0.002) + 1, syncs
    rig.drive.inject("emcy")
    assert rig.drive.state is State.FAULT_REACTION_ACTIVE and rig.drive.current_a == 0.0
    rig.sync(round(m.fault_reaction_s / 0.002))
    assert rig.drive.state is State.FAULT


def test_no_sdo_in_stopped_and_resets_restore_the_power_on_values(rig):
    rig.write(Obj.HEARTBEAT_PRODUCER, 0, "<H", 20)
    rig.write(Obj.MODES_OF_OPERATION, 0, "<b", 10)
    assert rig.read(Obj.MODES_DISPLAY, 0, "<b") == 10
    rig.nmt(Nmt.STOP)
    rig.node.sdo.RESPONSE_TIMEOUT = 0.05
    with pytest.raises(canopen.SdoCommunicationError):
        rig.node.sdo.upload(Obj.HEARTBEAT_PRODUCER, 0)
    rig.node.sdo.RESPONSE_TIMEOUT = 0.3
    rig.frames()
    rig.nmt(Nmt.RESET_COMMUNICATION)                            # communication objects only
    assert (Cob.HEARTBEAT + NODE, bytes([NmtState.BOOTUP])) in rig.frames()
    assert rig.read(Obj.HEARTBEAT_PRODUCER, 0, "<H") == 0 and rig.read(Obj.MODES_OF_OPERATION, 0, "<b") == 10
    rig.nmt(Nmt.RESET_NODE)                                     # everything
    assert (Cob.HEARTBEAT + NODE, bytes([NmtState.BOOTUP])) in rig.frames()
    assert rig.read(Obj.MODES_OF_OPERATION, 0, "<b") == 0
    assert rig.drive.nmt == NmtState.PRE_OPERATIONAL


def test_the_heartbeat_comes_by_time_without_any_sync(rig):
    import time

    rig.write(Obj.HEARTBEAT_PRODUCER, 0, "<H", 10)
    rig.frames()
    t0 = time.monotonic()
    beats = 0
    while time.monotonic() - t0 < 0.2:                          # no SYNC at all; the drive is asked now and then
        rig.drive.poll()
        beats += sum(1 for cob, _ in rig.frames() if cob == Cob.HEARTBEAT + NODE)
        time.sleep(0.002)
    assert beats >= 5, beats                                    # ~20 in 0.2 s at 10 ms; poll gaps allowed for


def test_the_driver_configures_the_strict_drive_without_an_abort():
    """The driver's whole configure sequence against the strict drive: every SDO accepted, the
    mapping it wants in place, the unused PDOs invalid (the factory had them valid)."""
    from hop_driver.master import DriverConfig, ElmoMaster
    from hop_driver.protocol import RPDO1_MAP, TPDO1_MAP, TPDO2_MAP, UNUSED_PDOS
    from hop_sim.emulated_bus import InProcessDrives

    drives = InProcessDrives()
    master = ElmoMaster(DriverConfig(interface="virtual", channel=f"strict{next(CHANNELS)}"), drives)
    master.open()
    try:
        master.configure()
        for d in drives.drives:
            for mapping, entries in ((Obj.RPDO1_MAP, RPDO1_MAP), (Obj.TPDO1_MAP, TPDO1_MAP), (Obj.TPDO2_MAP,
                                                                                              TPDO2_MAP)):
                assert d._mapped("rpdo" if mapping == Obj.RPDO1_MAP else "tpdo", mapping & 0xF) == \
                    [(int(i), s, b) for i, s, b in entries]
            for comm, _ in UNUSED_PDOS:
                assert struct.unpack("<I", d.od[(comm, 1)])[0] & 0x8000_0000
            assert d.nmt == NmtState.OPERATIONAL
    finally:
        master.close()


def test_the_set_point_deadline_zeroes_the_current_by_itself_and_the_next_set_point_brings_it_back(rig):
    """RPDO1's event timer (0x1400:5) is the set point's deadline: no RPDO for that long and the
    drive, by its own clock, holds zero current (EMCY 0x8250), whatever the master does; set points
    that come again are applied again (EMCY 0x0000). This is what stops the motors within 25 ms
    when the master dies in a takeoff, long before the heartbeat consumer (100 ms)."""
    rig.map_pdo(Obj.RPDO1_COMM, Obj.RPDO1_MAP, [(Obj.CONTROLWORD, 0, 16), (Obj.TARGET_TORQUE, 0, 16)], 0x201, 1)
    rig.write(Obj.RPDO1_COMM, 5, "<H", 20)
    rig.nmt(Nmt.START)
    for cw in (0x0006, 0x0007, 0x000F):
        rig.send(0x201, struct.pack("<Hh", cw, 0))
        rig.sync()
    while rig.drive.state is not State.OPERATION_ENABLED:
        rig.send(0x201, struct.pack("<Hh", 0x000F, 500))
        rig.sync()
    rig.send(0x201, struct.pack("<Hh", 0x000F, 500))
    rig.sync()
    assert rig.drive.current_a == pytest.approx(7.5)        # 500 per mille of 15 A
    rig.frames()
    last = rig.drive.last_rpdo_s
    assert rig.drive.rpdo_deadline_s() == pytest.approx(last + 0.020)
    rig.drive.tick(0.0, last + 0.0199)
    assert rig.drive.current_a == pytest.approx(7.5)        # within the deadline: the set point holds (CST)
    rig.drive.tick(0.0, last + 0.020)
    assert rig.drive.current_a == 0.0 and rig.drive.state is State.OPERATION_ENABLED
    emcy = [struct.unpack_from("<H", d)[0] for cob, d in rig.frames() if cob == Cob.EMCY + NODE]
    assert emcy == [0x8250]
    # make stalls (bench/stalls.py) reads the stop from the drives' output: the hop that lands next
    # after a stop of at least its current is the one the stop spoiled
    from hop_sim.drives_process import LANDING_LINE, cut_landings_from_log
    landing = [LANDING_LINE.format(n=n, rise_m=0.45, t_s=n, clock_s=100.0 + n) for n in range(3)]
    log = "\n".join([landing[0], rig.drive.events[-1], landing[1], landing[2]])
    assert cut_landings_from_log(log, 7.0) == [101.0]
    assert cut_landings_from_log(log, 8.0) == []              # 7.5 A was cut
    from hop_sim.drives_process import LATE_LINE, late_syncs_from_log
    late = LATE_LINE.format(lag_ms=6.7, clock_s=101.5)
    assert late_syncs_from_log("\n".join([landing[1], late, landing[2]])) == [(101.5, pytest.approx(0.0067))]
    rig.sync()
    assert rig.drive.current_a == 0.0                       # a SYNC alone brings nothing back
    rig.send(0x201, struct.pack("<Hh", 0x000F, 200))
    rig.sync()
    assert rig.drive.current_a == pytest.approx(3.0)
    emcy = [struct.unpack_from("<H", d)[0] for cob, d in rig.frames() if cob == Cob.EMCY + NODE]
    assert emcy == [0x0000]
    rig.write(Obj.RPDO1_COMM, 5, "<H", 0)                   # 0: no deadline
    rig.drive.tick(0.0, rig.drive.last_rpdo_s + 10.0)
    assert rig.drive.current_a == pytest.approx(3.0)


def test_a_drive_on_the_bus_clock_measures_how_late_it_took_a_sync():
    """hop-emulated-drives prints a SYNC its process took late (LATE_LINE): the lag is the SYNC's
    bus time to now, the longest since the reader last reset it."""
    from hop_driver.protocol import Cob, Nmt
    from hop_sim.drives_process import LATE_SYNC_S
    from hop_sim.emulator import MotorModel, emulated_drives

    sent: list = []
    drive = emulated_drives([1], [MotorModel()], send=sent.append, clock="bus")[0]
    drive.on_message_received(can.Message(arbitration_id=Cob.NMT, data=bytes([Nmt.START, 1]), is_extended_id=False))
    now = time.time()
    drive.on_message_received(can.Message(arbitration_id=Cob.SYNC, data=b"", is_extended_id=False,
                                          timestamp=now - 0.05))
    assert drive.drive_time_s == now - 0.05   # sampled at the SYNC's time, however late it was taken
    assert drive.max_sync_lag_s >= 0.05 > LATE_SYNC_S
    drive.max_sync_lag_s = 0.0
    drive.on_message_received(can.Message(arbitration_id=Cob.SYNC, data=b"", is_extended_id=False,
                                          timestamp=time.time()))
    assert drive.max_sync_lag_s < 0.05
