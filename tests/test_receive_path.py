"""The driver's cyclic path without ROS: the cycle's deadline grid (hop_driver.grid), the
receive thread's dispatch (hop_driver.receiver), the acceptance filters the master asks the bus
for (the hop_unix hub filters as socketcan's kernel does), and the command message filled again
for every sample (hop_vmc.conversions.CurrentCmdOut)."""

from __future__ import annotations

import threading
import time

import can
import pytest

from hop_driver.grid import Tick, due_grid_point
from hop_driver.master import receive_filters
from hop_driver.protocol import Cob
from hop_driver.receiver import Receiver

WAIT_S = 10.0   # an upper bound for a thread's answer on a busy machine, never a timing check


def test_a_step_less_than_a_period_late_keeps_its_grid_point_one_later_skips_to_the_last_passed():
    assert due_grid_point(1.000, 1.0019, 0.002) == (1.000, 0)   # late, within the period: this point
    deadline, missed = due_grid_point(1.000, 1.0051, 0.002)     # 5.1 ms late: 1.000 and 1.002 skipped
    assert missed == 2 and deadline == pytest.approx(1.004)
    assert due_grid_point(1.000, 1.000, 0.002) == (1.000, 0)


class FakeTime:
    def __init__(self) -> None:
        self.now = 100.0

    def clock(self) -> float:
        return self.now


def test_the_cycle_steps_on_the_grid_skips_after_a_late_step_and_reports_an_error():
    """As the receive thread drives it: run what is due, then wait for a frame no longer than
    the next grid point (here no frame comes: the wait is the whole of it)."""
    t = FakeTime()
    steps: list[float] = []
    errors: list[BaseException] = []

    def step() -> None:
        steps.append(t.now)
        if len(steps) == 3:
            t.now += 0.0031   # this step overran by 3.1 ms: the next starts at once, 1.1 ms late, on its grid
        if len(steps) == 4:
            t.now += 0.0042   # and this one by 4.2 ms: the next starts 3.3 ms late, one grid point skipped
        if len(steps) == 6:
            raise RuntimeError("bus gone")

    tick = Tick(0.002, step, errors.append)
    for _ in range(20):
        tick.run_due(t.now)
        if not tick.running:
            break
        t.now += tick.wait_s(t.now)
    assert not tick.running
    assert [round(s - 100.0, 4) for s in steps] == [0.0, 0.002, 0.004, 0.0071, 0.0113, 0.012]
    assert tick.skipped == 1
    assert len(errors) == 1 and "bus gone" in str(errors[0])
    with pytest.raises(ValueError, match="positive"):
        Tick(0.0, step, errors.append)


def test_the_receive_thread_steps_the_cycle_between_frames_and_ends_it_when_its_bus_fails():
    channel = f"receive-tick-{id(object())}"
    rx_bus = can.Bus(interface="virtual", channel=channel)
    tx_bus = can.Bus(interface="virtual", channel=channel)
    frames: list[int] = []
    steps: list[int] = []
    errors: list[BaseException] = []
    failed = threading.Event()
    receiver = Receiver(rx_bus, lambda *a: None, {0x181: lambda can_id, data, ts: frames.append(can_id)})
    tick = Tick(0.002, lambda: steps.append(len(frames)), lambda err: (errors.append(err), failed.set()))
    receiver.set_tick(tick)
    receiver.start()
    try:
        for _ in range(50):
            tx_bus.send(can.Message(arbitration_id=0x181, data=b"", is_extended_id=False))
        assert until(lambda: len(frames) == 50 and len(steps) > 5)   # steps go on beside the frames
        receiver.set_tick(None)              # no step after this
        n = len(steps)
        tx_bus.send(can.Message(arbitration_id=0x181, data=b"", is_extended_id=False))
        assert until(lambda: len(frames) == 51)
        assert len(steps) == n and not tick.running
        tick2 = Tick(0.002, lambda: None, lambda err: (errors.append(err), failed.set()))
        receiver.set_tick(tick2)

        def broken(timeout=None):
            raise can.CanOperationError("bus-off")

        rx_bus._recv_internal = broken   # what BusABC.recv, which the thread holds, calls
        assert failed.wait(WAIT_S)
        assert "bus-off" in str(errors[0]) and not tick2.running
    finally:
        receiver.stop()
        rx_bus.shutdown()
        tx_bus.shutdown()


def until(cond, timeout_s: float = WAIT_S) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.005)
    return cond()


def test_the_receive_thread_hands_cyclic_frames_to_their_handlers_drops_echoes_and_passes_on_the_rest():
    channel = f"receive-path-{id(object())}"
    rx_bus = can.Bus(interface="virtual", channel=channel)
    tx_bus = can.Bus(interface="virtual", channel=channel)
    fast: list[tuple[int, bytes]] = []
    other: list[int] = []
    last = threading.Event()

    def tpdo(can_id: int, data: bytearray, timestamp: float) -> None:
        if data == b"bad":
            raise ValueError("cannot decode")
        fast.append((can_id, bytes(data)))

    def notify(can_id: int, data: bytearray, timestamp: float) -> None:
        other.append(can_id)
        if can_id == 0x701:
            last.set()

    receiver = Receiver(rx_bus, notify, {0x181: tpdo}, drop=[0x201])
    receiver.start()
    try:
        for can_id, data in [(0x181, b"\x01"), (0x201, b"\x02"), (0x181, b"bad"), (0x581, b"\x03"),
                             (0x181, b"\x04"), (0x701, b"\x05")]:
            tx_bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        assert last.wait(WAIT_S)
        assert fast == [(0x181, b"\x01"), (0x181, b"\x04")]   # a frame whose handler failed ends nothing
        assert other == [0x581, 0x701]                         # the set point's echo (0x201) dropped
        assert receiver.handler_errors == 1
    finally:
        receiver.stop()
        rx_bus.shutdown()
        tx_bus.shutdown()


def test_the_master_reads_the_sync_and_each_drives_tpdos_emcy_sdo_and_heartbeat_but_not_its_set_points():
    ids = {f["can_id"] for f in receive_filters([1, 2])}
    assert all(f["can_mask"] == 0x7FF and f["extended"] is False for f in receive_filters([1, 2]))
    assert Cob.SYNC in ids
    for n in (1, 2):
        assert {Cob.TPDO1 + n, Cob.TPDO2 + n, Cob.EMCY + n, Cob.SDO_TX + n, Cob.HEARTBEAT + n} <= ids
        assert Cob.RPDO1 + n not in ids and Cob.SDO_RX + n not in ids


def test_the_hop_unix_hub_hands_a_filtered_client_only_the_frames_it_accepts_its_own_echoes_too(tmp_path):
    from hop_driver.unixbus import Hub

    hub = Hub(str(tmp_path / "bus.sock"))
    reader = can.Bus(interface="hop_unix", channel=hub.path, receive_own_messages=True,
                     can_filters=receive_filters([1]))
    sender = can.Bus(interface="hop_unix", channel=hub.path)
    try:
        # the hub takes a client's datagrams in order: once its SYNC comes back, its filters are in
        reader.send(can.Message(arbitration_id=Cob.RPDO1 + 1, data=b"\x00" * 6, is_extended_id=False))
        reader.send(can.Message(arbitration_id=Cob.SYNC, data=b"", is_extended_id=False))
        assert reader.recv(WAIT_S).arbitration_id == Cob.SYNC   # its set point's echo was not handed back
        # the sender may connect after the hub saw the reader's filters: frames until one comes through
        for can_id in (Cob.RPDO1 + 2, Cob.TPDO1 + 2, 0x123, Cob.TPDO1 + 1):
            sender.send(can.Message(arbitration_id=can_id, data=b"\x01", is_extended_id=False))
        got = reader.recv(WAIT_S)
        assert got is not None and got.arbitration_id == Cob.TPDO1 + 1, got
        # no filters: every frame again
        reader.set_filters(None)
        reader.send(can.Message(arbitration_id=0x123, data=b"", is_extended_id=False))
        assert reader.recv(WAIT_S).arbitration_id == 0x123
        # a masked filter (every heartbeat), either frame type
        reader.set_filters([{"can_id": 0x700, "can_mask": 0x780}])
        for can_id in (0x123, 0x705):
            reader.send(can.Message(arbitration_id=can_id, data=b"", is_extended_id=False))
        assert reader.recv(WAIT_S).arbitration_id == 0x705
    finally:
        reader.shutdown()
        sender.shutdown()
        hub.close()


def test_the_hub_hands_a_rounds_frames_to_each_client_in_one_datagram_in_bus_order(tmp_path):
    """What the hub's thread puts on the bus in one round (a SYNC's echo and the drives' answers
    to it) reaches a client as one datagram, and the client's bus gives the frames one by one, in
    bus order; a frame sent from another thread goes out at once."""
    import socket

    from hop_driver import unixbus

    hub = unixbus.Hub(str(tmp_path / "bus.sock"))

    def answer(msg: can.Message) -> None:   # two drives answer a SYNC at once, on the hub's thread
        if msg.arbitration_id == Cob.SYNC:
            for n in (1, 2):
                hub.send(can.Message(arbitration_id=Cob.TPDO1 + n, data=bytes([n]), is_extended_id=False))

    hub.listeners = [answer]
    raw = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    raw.connect(hub.path)
    raw.settimeout(WAIT_S)
    bus = can.Bus(interface="hop_unix", channel=hub.path, receive_own_messages=True)
    try:
        until(lambda: hub.client_count == 2)   # both accepted: the hub hands them what comes from now on
        raw.send(unixbus.HELLO_ECHO)
        raw.send(unixbus.encode(can.Message(arbitration_id=Cob.SYNC, data=b"", is_extended_id=False)))
        datagram = raw.recv(4096)
        assert len(datagram) == 3 * unixbus.FRAME.size   # the echo and both answers, one wake-up
        ids = [unixbus.FRAME.unpack_from(datagram, k * unixbus.FRAME.size)[0] for k in range(3)]
        assert ids == [Cob.SYNC, Cob.TPDO1 + 1, Cob.TPDO1 + 2]
        # the other client (it asked for no echo of its own frames: it gets the raw client's SYNC)
        got = [bus.recv(WAIT_S) for _ in range(3)]
        assert [m.arbitration_id for m in got] == [Cob.SYNC, Cob.TPDO1 + 1, Cob.TPDO1 + 2]
        assert [bytes(m.data) for m in got] == [b"", b"\x01", b"\x02"]
        hub.send(can.Message(arbitration_id=0x123, data=b"", is_extended_id=False))   # from this thread
        assert len(raw.recv(4096)) == unixbus.FRAME.size
        assert bus.recv(WAIT_S).arbitration_id == 0x123
    finally:
        raw.close()
        bus.shutdown()
        hub.close()


def test_a_clients_batch_goes_to_the_hub_in_one_datagram_and_onto_the_bus_frame_by_frame(tmp_path):
    """The driver's cycle sends its set points, SYNC and heartbeat together (send_batch): one
    datagram to the hub, which puts each frame on the bus in order, to its listeners and to the
    other clients, each with the batch's time, and counts each."""
    import socket

    from hop_driver import unixbus

    hub = unixbus.Hub(str(tmp_path / "bus.sock"))
    heard: list[int] = []
    hub.listeners = [lambda m: heard.append(m.arbitration_id)]
    other = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    other.connect(hub.path)
    other.settimeout(WAIT_S)
    bus = can.Bus(interface="hop_unix", channel=hub.path)
    try:
        until(lambda: hub.client_count == 2)
        ids = [Cob.RPDO1 + 1, Cob.RPDO1 + 2, Cob.SYNC, Cob.HEARTBEAT + 127]
        before = hub.frames
        bus.send_batch([can.Message(arbitration_id=i, data=bytes([k]), is_extended_id=False)
                        for k, i in enumerate(ids)])
        assert until(lambda: len(heard) == 4)
        assert heard == ids and hub.frames - before == 4
        datagram = other.recv(4096)   # the other client: the four frames of the hub's round, in order
        frames = [unixbus.FRAME.unpack_from(datagram, k * unixbus.FRAME.size) for k in range(4)]
        assert len(datagram) == 4 * unixbus.FRAME.size and [f[0] for f in frames] == ids
        assert len({f[4] for f in frames}) == 1 and frames[0][4] > 0   # one time on the bus for all
    finally:
        other.close()
        bus.shutdown()
        hub.close()


def test_the_filled_command_carries_each_samples_values_and_stamp():
    from hop_vmc.conversions import CurrentCmdOut, command_stamp_ns, current_cmd_from_msg

    cmd = CurrentCmdOut(2)
    msg = cmd.fill([1.5, -2.5], 1_797_000_000, 999_999_999)
    assert cmd.fill([1.5, -2.5], 1_797_000_000, 999_999_999) is msg   # the same message, filled again
    current, stamp = current_cmd_from_msg(msg, 2)
    assert list(current) == [1.5, -2.5] and stamp == 1_797_000_000 * 1_000_000_000 + 999_999_999
    assert command_stamp_ns(cmd.fill([0.0, 0.0], 1, 2)) == 1_000_000_002


def test_the_hubs_acceptance_takes_exact_filters_by_id_and_masked_ones_by_mask():
    from hop_driver.unixbus import _EXTENDED_FLAG, _EXTENDED_GIVEN, _acceptance

    exact, general = _acceptance([(0x181 | _EXTENDED_GIVEN, 0x7FF), (0x100, 0x700),
                                  (0x1234567 | _EXTENDED_GIVEN | _EXTENDED_FLAG, 0x1FFFFFFF)])
    assert exact == {(0x181, False), (0x1234567, True)}
    assert general == ((0x100, 0x700, None),)   # no frame type given: both types, by mask


def test_an_observation_topic_asks_for_its_readers_at_most_every_period():
    from hop_vmc.ros_common import Listened

    class Publisher:
        readers, asked = 0, 0

        def get_subscription_count(self) -> int:
            self.asked += 1
            return self.readers

    pub, now = Publisher(), [100.0]
    listened = Listened(pub, period_s=0.25, clock=lambda: now[0])
    assert not listened() and pub.asked == 1   # the first question goes out at once
    pub.readers = 1
    for _ in range(50):   # 500 Hz for 0.1 s: the answer is kept
        now[0] += 0.002
        assert not listened()
    assert pub.asked == 1
    now[0] += 0.2   # the period is over: asked again, and the new reader is served
    assert listened() and pub.asked == 2
    pub.readers = 0
    now[0] += 0.3
    assert not listened() and pub.asked == 3
