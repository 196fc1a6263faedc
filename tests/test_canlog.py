"""The CAN log of a run (hop-can-log): every frame on the bus, with its time on the bus, in a file
python-can's readers (and candump's tools) read; what a log says about the drives; and
launch/robot.py --record starting it beside the bag."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest

from hop_driver.canlog import DONE_LINE, READY_LINE, summary_lines
from hop_driver.unixbus import Hub

from graph import stop_process, until

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


@pytest.mark.parametrize("batch", [[], ["--batch-s", "0"]], ids=["queue every 10 ms", "each frame"])
def test_the_log_holds_every_frame_on_the_bus_with_its_time_on_the_bus(tmp_path, batch):
    """A hub with a master-like client and frames of its own (the drives'): the logger, a client of
    its own, writes every frame both sent, in bus order, stamped as the bus stamped them; reading
    its queue every 10 ms (the default: a burst of 400 frames waits in the hub) or woken by each."""
    hub = Hub(str(tmp_path / "bus.sock"))
    out = tmp_path / "run.log"
    logger = subprocess.Popen([str(BIN / "hop-can-log"), "--interface", "hop_unix", "--channel", hub.path,
                               "--out", str(out), *batch], stdout=subprocess.PIPE, text=True)
    master = None
    try:
        assert READY_LINE.split("{")[0] in logger.stdout.readline()
        master = can.Bus(interface="hop_unix", channel=hub.path)
        assert until(lambda: hub.client_count == 2, 30.0)
        sent = []
        started_s = time.time()
        for i in range(200):
            msg = can.Message(arbitration_id=0x201 + i % 2, data=bytes([i % 256, 0]), is_extended_id=False)
            master.send(msg)
            hub.send(can.Message(arbitration_id=0x181 + i % 2, data=bytes([i % 256]), is_extended_id=False))
            sent.append(i)
        ended_s = time.time()
        stop_process(logger, signal.SIGINT, 30)
        done = logger.stdout.read()
    finally:
        stop_process(logger, signal.SIGKILL, 5)
        if master is not None:
            master.shutdown()
        hub.close()
    assert logger.returncode == 0
    frames = list(can.LogReader(str(out)))
    assert DONE_LINE.format(count=len(frames), out=out) in done
    assert len(frames) == hub.frames == 400 and hub.dropped == 0  # the drives' own count: every frame
    ours = [m for m in frames if m.arbitration_id in (0x201, 0x202)]
    theirs = [m for m in frames if m.arbitration_id in (0x181, 0x182)]
    assert [m.data[0] for m in ours] == [m.data[0] for m in theirs] == [i % 256 for i in sent]
    # each stamped with its time on the bus (hop_unix: its sender's clock when it went out), not when logged
    assert all(started_s <= m.timestamp <= ended_s for m in frames)
    for same_sender in (ours, theirs):
        times = [m.timestamp for m in same_sender]
        assert times == sorted(times)


def _frame(t_s: float, can_id: int, data: bytes) -> can.Message:
    return can.Message(timestamp=t_s, arbitration_id=can_id, data=data, is_extended_id=False)


def test_the_summary_says_what_the_drives_did_in_a_window():
    frames = [
        _frame(100.000, 0x282, bytes([0x40, 0x02, 0, 0])),            # drive 2: switch on disabled
        _frame(100.002, 0x282, bytes([0x40, 0x02, 0, 0])),            # the same state: no line
        _frame(100.010, 0x282, bytes([0x27, 0x02, 0, 0])),            # operation enabled
        _frame(100.500, 0x081, bytes([0x30, 0x81, 0x11, 0, 0, 0, 0, 0])),   # EMCY 0x8130 from drive 1
        _frame(100.600, 0x582, bytes([0x80, 0x16, 0x10, 0x01, 0x30, 0x00, 0x09, 0x06])),   # abort on 0x1016:1
        _frame(101.000, 0x701, bytes([0x00])),                        # drive 1 boots
        _frame(101.010, 0x701, bytes([0x7F])),                        # and is pre-operational: no line
        _frame(101.020, 0x080, b""),                                  # a SYNC: nothing to say
    ]
    lines = summary_lines(frames)
    assert [line.split(" s  ", 1)[1] for line in lines] == [
        "drive 2: switch on disabled", "drive 2: operation enabled", "drive 1: EMCY 0x8130 (register 0x11)",
        "drive 2: SDO abort 0x06090030 on 0x1016:1", "drive 1: boot-up"]
    assert float(lines[3].split()[0]) == pytest.approx(0.6)       # seconds from the log's first frame
    window = summary_lines(frames, (0.4, 0.7))
    assert [line.split(" s  ", 1)[1] for line in window] == [
        "drive 1: EMCY 0x8130 (register 0x11)", "drive 2: SDO abort 0x06090030 on 0x1016:1"]


@pytest.mark.parametrize("emulate", [True, False])
def test_robot_py_records_the_can_bus_beside_the_bag(tmp_path, emulate):
    sys.path.insert(0, str(REPO / "launch"))
    import robot
    from launcher import recorder

    args = robot.parse((["--emulate"] if emulate else []) + ["--record", str(tmp_path)])
    rec, bag = recorder(args)
    procs = robot.build(args, rec)
    logs = [p for p in procs if p.name == "canlog"]
    assert len(logs) == 1 and logs[0].stop_last
    argv = logs[0].argv
    assert argv[argv.index("--out") + 1] == f"{bag}_can.log"
    interface, channel = argv[argv.index("--interface") + 1], argv[argv.index("--channel") + 1]
    if emulate:   # the emulated drives' bus, the one the driver is told
        driver = next(p for p in procs if p.name in ("loop", "driver"))
        assert interface == "hop_unix" and f"can.channel:={channel}" in " ".join(driver.argv)
    else:         # the robot's, as driver.yaml says
        assert (interface, channel) == ("socketcan", "can0")
    without = robot.build(robot.parse(["--emulate"] if emulate else []))
    assert not [p for p in without if p.name == "canlog"]
    args = robot.parse((["--emulate"] if emulate else []) + ["--record", str(tmp_path), "--no-can-log"])
    assert not [p for p in robot.build(args, recorder(args)[0]) if p.name == "canlog"]



def test_the_summary_of_a_runs_bag_reads_the_can_log_beside_it(tmp_path):
    """hop-can-log --summary BAG: the CAN log beside a robot run's bag (BAG_can.log, python-can's
    writer), what it says about the drives, of a window; a bag without one, a bad window: a clear
    message and exit 2, no traceback."""
    bag = tmp_path / "hop_20261221_120000"
    bag.mkdir()
    writer = can.Logger(str(tmp_path / "hop_20261221_120000_can.log"))
    for msg in (_frame(100.000, 0x282, bytes([0x27, 0x02, 0, 0])),
                _frame(100.500, 0x081, bytes([0x30, 0x81, 0x11, 0, 0, 0, 0, 0]))):
        writer.on_message_received(msg)
    writer.stop()

    def summary(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([str(BIN / "hop-can-log"), "--summary", *args], capture_output=True, text=True,
                              timeout=60)

    out = summary(str(bag))
    assert out.returncode == 0 and "drive 2: operation enabled" in out.stdout and "EMCY 0x8130" in out.stdout
    out = summary(str(bag) + "/", "--window", "0.4-0.6")
    assert out.returncode == 0 and "EMCY 0x8130" in out.stdout and "operation enabled" not in out.stdout
    other = tmp_path / "hop_20261221_130000"
    other.mkdir()
    out = summary(str(other))
    assert out.returncode == 2 and "no CAN log" in out.stderr and "Traceback" not in out.stderr
    out = summary(str(bag), "--window", "soon")
    assert out.returncode != 0 and "Traceback" not in out.stderr
