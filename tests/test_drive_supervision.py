"""Drive-side supervision with the emulated drives in their own process (hop-emulated-drives on a
hop_unix bus): the python-can interface between processes, and the drives stopping by themselves
when the driver's process is killed (kill -9: no shutdown, no last frame)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import can
import pytest
from conftest import CONFIG

from graph import call_until_answered, stop_process, until

BIN = Path(sys.executable).parent


def test_the_hop_unix_bus_carries_frames_between_clients_in_order_with_own_echo(tmp_path):
    from hop_driver.unixbus import Hub

    hub = Hub(str(tmp_path / "bus.sock"))
    heard: list[int] = []
    hub.listeners.append(lambda m: heard.append(m.arbitration_id))
    a = can.Bus(interface="hop_unix", channel=hub.path, receive_own_messages=True)
    b = can.Bus(interface="hop_unix", channel=hub.path)
    try:
        time.sleep(0.1)   # both accepted by the hub
        for i in range(5):
            a.send(can.Message(arbitration_id=0x100 + i, data=bytes([i] * i), is_extended_id=False))
        got_b = [b.recv(2.0) for _ in range(5)]
        got_a = [a.recv(2.0) for _ in range(5)]   # its own, as echoes
        assert [m.arbitration_id for m in got_b] == [0x100 + i for i in range(5)]
        assert [bytes(m.data) for m in got_b] == [bytes([i] * i) for i in range(5)]
        assert [m.arbitration_id for m in got_a] == [0x100 + i for i in range(5)]
        hub.send(can.Message(arbitration_id=0x80, data=b"", is_extended_id=False))   # from the hub's side
        assert a.recv(2.0).arbitration_id == 0x80 and b.recv(2.0).arbitration_id == 0x80
        assert b.recv(0.05) is None   # b does not get its own frames back, nor a's twice
        deadline = time.monotonic() + 2.0
        while len(heard) < 5 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert heard == [0x100 + i for i in range(5)]
    finally:
        a.shutdown()
        b.shutdown()
        hub.close()


class Lines:
    """A process's stdout, read line by line on a thread of its own (select() on a buffered
    text stream misses lines already in its buffer)."""

    def __init__(self, stream) -> None:
        import threading
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:
        for line in stream:
            self.lines.append(line)

    def count(self, text: str) -> int:
        return sum(text in line for line in list(self.lines))

    def wait_for(self, text: str, n: int, timeout_s: float, spin=None) -> bool:
        return until(lambda: self.count(text) >= n, timeout_s, spin)

    def text(self) -> str:
        return "".join(self.lines)


def _file_says(path: Path, text: str, timeout_s: float, spin) -> bool:
    return until(lambda: path.exists() and text in path.read_text(), timeout_s, spin)


def test_a_sender_never_waits_for_a_hub_that_does_not_read(tmp_path, monkeypatch):
    """A CAN controller's transmit never waits for the bus's readers: with the hub's process
    stopped (here: a socket that accepts and does not read), a client's sends return at once, the
    frames the socket has no room for are queued in the client, stamped when they were sent, and
    reach the hub in order once it reads; beyond TX_QUEUE_FRAMES they are lost, counted."""
    import socket as socketlib

    from hop_driver import unixbus

    monkeypatch.setattr(unixbus, "TX_QUEUE_FRAMES", 200)
    path = str(tmp_path / "stopped.sock")
    server = socketlib.socket(socketlib.AF_UNIX, socketlib.SOCK_SEQPACKET)
    server.bind(path)
    server.listen(1)
    sender = can.Bus(interface="hop_unix", channel=path)
    peer, _ = server.accept()
    count = 3000   # more than the socket (~280 small datagrams here) and the queue hold
    sent_s: list[float] = []
    done = threading.Event()

    def send_all() -> None:
        for i in range(count):
            sent_s.append(time.time())
            sender.send(can.Message(arbitration_id=0x080, data=bytes([i % 256]), is_extended_id=False))
        done.set()

    thread = threading.Thread(target=send_all, daemon=True)
    try:
        thread.start()
        assert done.wait(30.0), f"a send waited for the stopped hub ({len(sent_s)} of {count} returned)"
        queued, lost = sender.tx_queued, sender.tx_dropped
        assert queued == 200 and lost > 0, (queued, lost)          # the socket took what it holds, the queue 200
        frames = []
        peer.settimeout(2.0)
        while len(frames) < count - lost:
            sender.recv(0.0)   # the client's receive (its driver's thread) sends what waits
            try:
                raw = peer.recv(unixbus.FRAME.size + 64)
            except socketlib.timeout:
                break
            if len(raw) == unixbus.FRAME.size:   # not the client's filter datagram (python-can sets none)
                frames.append(unixbus.FRAME.unpack(raw))
        assert len(frames) == count - lost and sender.tx_queued == 0
        data = [f[3][0] for f in frames]
        assert data == [i % 256 for i in range(len(frames))]     # in order, the lost ones the newest
        assert all(abs(f[4] - sent_s[i]) < 0.05 for i, f in enumerate(frames))   # stamped when sent, not when taken
    finally:
        sender.shutdown()
        peer.close()
        server.close()


def test_a_client_that_does_not_read_blocks_no_sender_and_loses_what_its_queue_cannot_hold(tmp_path, monkeypatch):
    """A CAN bus never waits for a slow reader: the hub queues frames for a client whose socket is
    full (up to PENDING_FRAMES) and loses the rest, counted; every other client gets every frame."""
    from hop_driver import unixbus

    monkeypatch.setattr(unixbus, "PENDING_FRAMES", 100)
    hub = unixbus.Hub(str(tmp_path / "bus.sock"))
    sender = can.Bus(interface="hop_unix", channel=hub.path)
    reader = can.Bus(interface="hop_unix", channel=hub.path)
    asleep = can.Bus(interface="hop_unix", channel=hub.path)   # never reads
    count = 3000
    try:
        time.sleep(0.1)   # all three accepted by the hub
        got: list = []

        def read() -> None:   # the reader keeps up, as a driver's receive thread does
            while len(got) < count and (msg := reader.recv(5.0)) is not None:
                got.append(msg)

        thread = threading.Thread(target=read)
        thread.start()
        for i in range(count):
            sender.send(can.Message(arbitration_id=0x200 + i % 0x100, data=bytes([i % 256]), is_extended_id=False))
            if i % 50 == 49:   # the reader within 50 frames of the sender, however the machine schedules it
                deadline = time.monotonic() + 30.0
                while len(got) <= i - 50 and time.monotonic() < deadline:
                    time.sleep(0.001)
        thread.join(timeout=60)
        assert len(got) == count, len(got)
        assert [m.data[0] for m in got] == [i % 256 for i in range(count)]   # all, in order
        deadline = time.monotonic() + 5.0
        while hub.dropped < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        # the sleeper's socket held some, its queue 100: the rest is lost, as on an overrun
        assert 0 < hub.dropped < count - 100, hub.dropped
        waiting = 0
        while asleep.recv(0.2) is not None:
            waiting += 1
        assert waiting + hub.dropped == count, (waiting, hub.dropped)   # what it gets is what was not lost
    finally:
        for bus in (sender, reader, asleep):
            bus.shutdown()
        hub.close()


def test_drives_in_their_own_process_stop_by_themselves_when_the_driver_is_killed(tmp_path):
    """The driver configures the drives to consume its heartbeat (0x1016, 100 ms) and to fault
    when it stops (0x6007 = 1). After kill -9 of the driver's process nothing is sent any more;
    the drives, on their own clock, must raise EMCY 0x8130 and fault. A driver started again
    finds them in Fault, says why (0x603F), and its ~/reset_fault brings them back."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    from hop_vmc.ros_common import CONTROL_QOS

    sock = str(tmp_path / "bus.sock")
    drives = subprocess.Popen([str(BIN / "hop-emulated-drives"), "--socket", sock], stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True, bufsize=1)
    driver = driver2 = None
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("supervision_probe", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    out = Lines(drives.stdout)
    try:
        assert out.wait_for("on hop_unix", 1, 60), out.text()
        command = [str(BIN / "driver_node"), "--ros-args", "--params-file", str(CONFIG / "driver.yaml"),
                   "-p", "can.interface:=hop_unix", "-p", f"can.channel:={sock}",
                   "-p", "autostart:=true", "-p", "safety.soft_start_s:=0.0"]
        driver = subprocess.Popen(command, stdout=(tmp_path / "driver.txt").open("w"), stderr=subprocess.STDOUT)
        pub = node.create_publisher(Float64MultiArray, "/hop/current_cmd", CONTROL_QOS)
        node.create_timer(0.002, lambda: pub.publish(Float64MultiArray(data=[0.5, 0.5])))
        spin = lambda: executor.spin_once(timeout_sec=0.01)   # noqa: E731
        assert out.wait_for("operation enabled", 2, 90,
                            spin), out.text() + (tmp_path / "driver.txt").read_text()[-3000:]
        for _ in range(20):
            spin()
        os.kill(driver.pid, signal.SIGKILL)   # the driver process dies: no frame goes out any more
        driver.wait(timeout=30)
        assert out.wait_for("0x8130", 2, 30), out.text()   # both drives
        events = [line for line in out.lines if "0x8130" in line]
        assert all("now fault" in e for e in events), events
        lines = out.lines
        # when: measured by the drives' own clock, from the master's last heartbeat (a generous
        # bound here; the number itself is docs/driver.md's, from quiet runs of this test with -s)
        silent_ms = [float(line.split("missing for ")[1].split(" ms")[0]) for line in lines if "0x8130" in line]
        print(f"supervision: the drives faulted {silent_ms} ms after the master's last heartbeat")
        # the consumer fires once the heartbeat is older than 100 ms; the log rounds to 0.1 ms, so
        # a timeout 100.04 ms after the last heartbeat reads 100.0
        assert all(100.0 <= ms < 1000.0 for ms in silent_ms), silent_ms
        # started again: the drives are in Fault from the dead driver, and the new one says so
        log2 = tmp_path / "driver2.txt"
        # (its own supervision at 2 s: a stall of this loaded machine must not fault them again)
        driver2 = subprocess.Popen(command + ["-p", "drives.consumer_heartbeat_ms:=2000"], stdout=log2.open("w"),
                                   stderr=subprocess.STDOUT)
        assert _file_says(log2, "0x603F = 0x8130", 90, spin), log2.read_text()[-3000:]
        assert _file_says(log2, "fault latched", 90, spin), log2.read_text()[-3000:]
        assert out.count("operation enabled") == 2, out.text()   # nothing enabled with the fault
        client = node.create_client(Trigger, "/hop_driver/reset_fault")
        answer, attempts = call_until_answered(client, Trigger.Request(), spin, 90.0)
        print(f"supervision: ~/reset_fault answered after {attempts} request(s): {answer}")
        # a second request after a lost answer finds the fault already cleared
        assert answer is not None and (answer.success or answer.message == "no fault latched"), \
            (answer, log2.read_text()[-3000:])
        assert _file_says(log2, "fault reset (", 30, spin)
        assert out.wait_for("operation enabled", 4, 90, spin), out.text() + log2.read_text()[-3000:]
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        for proc in (driver2, driver, drives):
            stop_process(proc, signal.SIGTERM, 10)


class DrivesOnAHub:
    """The two emulated drives on their own clock behind a hop_unix hub in this process, as
    hop-emulated-drives runs them; `events` collects what they report."""

    def __init__(self, path: str, config, clock: str = "sync") -> None:
        from hop_driver.unixbus import Hub
        from hop_sim.emulated_bus import drive_motors, emulator_defaults
        from hop_sim.emulator import emulated_drives

        self.hub = Hub(path)
        self.clock = clock
        motors = drive_motors(config, emulator_defaults())
        self.drives = emulated_drives(config.node_ids, motors, send=self.hub.send, clock=clock)
        self.events: list[str] = []
        self.hub.listeners = [d.on_message_received for d in self.drives]
        self.hub.idle_s, self.hub.on_idle = 0.001, self._tick

    def _tick(self) -> None:
        from hop_sim.emulator import tick_at_deadlines

        now, bus_now = time.monotonic(), time.time()
        if self.clock == "bus":   # a set point's deadline is the drive's hardware timer: at its time
            tick_at_deadlines(self.drives, now, bus_now)
        for d in self.drives:
            d.tick(now, bus_now if self.clock == "bus" else float("nan"))
            while d.events:
                self.events.append(d.events.pop(0))

    def wait_for(self, text: str, n: int, timeout_s: float) -> bool:
        """Whether `n` events containing `text` came within timeout_s (the drives' own clock reports them)."""
        return until(lambda: sum(text in e for e in list(self.events)) >= n, timeout_s)

    def close(self) -> None:
        self.hub.close()


def _hub_master(tmp_path, consumer_heartbeat_ms: int):
    from dataclasses import replace

    from hop_driver.master import DriverConfig, ElmoMaster
    from hop_vmc.config import load_parameters

    config = DriverConfig.from_parameters(load_parameters(str(CONFIG / "driver.yaml"), "hop_driver"))
    config = replace(config, interface="hop_unix", channel=str(tmp_path / "bus.sock"),
                     consumer_heartbeat_ms=consumer_heartbeat_ms)
    return config, ElmoMaster(config)


def _cycle_for(master, duration_s: float) -> None:
    from hop_driver.master import disable_controlwords

    end = time.monotonic() + duration_s
    while time.monotonic() < end:
        master.cycle([0.0, 0.0], disable_controlwords(2))
        time.sleep(master.config.cycle_period_s)


def test_the_time_between_configure_and_the_first_cycle_is_no_heartbeat_event(tmp_path):
    """Composed in one process, the driver configures the drives in its constructor and cycles
    only once the executor spins, after the other nodes are built: seconds on a loaded machine.
    The drives' heartbeat consumer (0x1016) starts at the master's first heartbeat (CiA 301), so
    the master must send none before it cycles; from then on it is supervised."""
    consumer_ms = 1000   # > any stall of this test's own 2 ms loop on a loaded machine
    config, master = _hub_master(tmp_path, consumer_ms)
    drives = DrivesOnAHub(config.channel, config)
    try:
        master.open()
        master.configure()
        time.sleep(2.5 * consumer_ms / 1000.0)   # the other nodes of the process being built
        _cycle_for(master, 1.0)
        assert not any("0x8130" in e for e in drives.events), drives.events
        assert all(d.state.value != "fault" for d in drives.drives), [d.state.value for d in drives.drives]
        assert not master.pop_emcy()
        # and now the master stops: the drives fault by themselves
        drives.wait_for("0x8130", 2, 30.0)
        assert sum("0x8130" in e and "now fault" in e for e in drives.events) == 2, drives.events
    finally:
        master.close()
        drives.close()


def test_a_driver_that_stops_in_order_leaves_the_drives_unfaulted_one_that_dies_does_not(tmp_path):
    """close() takes our heartbeat off the drives' watch (0x1016 = 0) before it goes, so the next
    start finds them ready; a master that vanishes leaves them in Fault 0x8130, and the next
    configure says so (0x603F) instead of a bare fault at activation."""
    consumer_ms = 1000   # > any stall of this test's own 2 ms loop on a loaded machine
    config, master = _hub_master(tmp_path, consumer_ms)
    drives = DrivesOnAHub(config.channel, config)
    masters = [master]
    try:
        master.open()
        master.configure()
        assert not master.notes
        _cycle_for(master, 0.3)
        master.close()
        time.sleep(2.5 * consumer_ms / 1000.0)
        assert not any("0x8130" in e for e in drives.events), drives.events
        assert all(d.state.value == "switch on disabled" for d in drives.drives)
        _, master = _hub_master(tmp_path, consumer_ms)
        masters.append(master)
        master.open()
        master.configure()
        assert not master.notes
        _cycle_for(master, 0.3)
        assert all(s.value == "switch on disabled" for s in master.reading().states)
        assert not master.pop_emcy()
        # now it vanishes (kill -9: no close); the drives fault, and the next start says why
        drives.wait_for("0x8130", 2, 30.0)
        assert all(d.state.value == "fault" for d in drives.drives)
        _, master = _hub_master(tmp_path, consumer_ms)
        masters.append(master)
        master.open()
        master.configure()
        assert len(master.notes) == 2 and all("0x603F = 0x8130" in n and "reset_fault" in n for n in master.notes), \
            master.notes
    finally:
        for m in masters:
            m.close()
        drives.close()


def test_a_master_that_dies_with_current_on_leaves_zero_current_within_25_ms(tmp_path):
    """The set point's deadline (0x1400:5, drives.rpdo_timeout_ms: 20 written at configure): the
    master sends 5 A to enabled drives and then dies (kill -9: nothing more on the bus). Each drive
    holds its set point until its deadline and then, by its own clock, zero current with EMCY 0x8250,
    within 25 ms of the last set point, long before the heartbeat consumer (0x1016) faults it."""
    from hop_driver.master import enable_controlwords
    from hop_driver.protocol import State

    consumer_ms = 1000   # > any stall of this test's own 2 ms loop on a loaded machine
    config, master = _hub_master(tmp_path, consumer_ms)
    assert config.rpdo_timeout_ms == 20   # the shipped value
    drives = DrivesOnAHub(config.channel, config, clock="bus")
    try:
        master.open()
        master.configure()
        assert not master.notes, master.notes
        deadline = time.monotonic() + 30.0
        while not all(d.state is State.OPERATION_ENABLED for d in drives.drives) and time.monotonic() < deadline:
            master.cycle([5.0, 5.0], enable_controlwords(master.reading().states))
            time.sleep(config.cycle_period_s)
        end = time.monotonic() + 0.2
        while time.monotonic() < end:
            master.cycle([5.0, 5.0], enable_controlwords(master.reading().states))
            time.sleep(config.cycle_period_s)
        assert all(abs(d.current_a) == pytest.approx(5.0, abs=0.05) for d in drives.drives)
        died_s = time.time()   # the master's last frames are out: from here on it is dead
        assert drives.wait_for("EMCY 0x8250", 2, 30.0), drives.events
        for d in drives.drives:
            assert d.current_a == 0.0 and d.rpdo_expired
            assert d.expired_at_s >= died_s - 0.025   # this stop, not an earlier stall of the loop
            assert d.expired_at_s - d.last_rpdo_s <= 0.025
        assert not any("0x8130" in e for e in drives.events)   # the heartbeat consumer comes later
    finally:
        master.close()
        drives.close()
