"""hop-can-log: every frame on the bus into a file the CAN tools read, and what a log says.

    hop-can-log --interface socketcan --channel can0 --out run.log     (.log candump, .asc, .blf: python-can's writers)
    hop-can-log --summary run.log [--window 2.0-3.5]                   the drive states, EMCYs and SDO aborts in it
    hop-can-log --summary runs/hop_<time>                              ... of the log beside a robot run's bag

A reader of its own on the bus (socketcan: another raw socket, which the kernel hands every frame
sent on the machine and received; hop_unix: a client of the hub without echo), so the driver's
process does no more work for it. Each frame is written with its time on the bus. SIGINT or
SIGTERM closes the file and prints how many frames it holds. launch/robot.py --record runs it.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Iterable, Sequence

import can

from hop_driver.protocol import Cob, decode_emcy, state_from_statusword

#: The first line hop-can-log prints once it reads the bus, and the last, with the count
READY_LINE = "hop-can-log: logging {channel} into {out}"
DONE_LINE = "hop-can-log: {count} frames in {out}"
#: It wakes this often and takes what the bus's queue holds, instead of once per round of frames
#: (500-1000 wake-ups a second, each a switch on a CPU the loop may want next): the frames keep their
#: time on the bus, and 10 ms is what a hop_unix socket holds (10 datagrams) without the hub queueing
LOG_BATCH_S = 0.01
#: It runs at SCHED_IDLE (only on a CPU nobody else wants; where not allowed, at niceness LOG_NICE):
#: it takes 3-4 % of a CPU at the robot path's ~4800 frames/s (6-8 % waking to each frame), and a
#: log that falls behind loses nothing its socket's queue holds, while a loop that does loses the leg
LOG_NICE = 10
#: After the stop: frames still on their way are written until the bus is quiet this long, at most DRAIN_MAX_S
DRAIN_QUIET_S = 0.2
DRAIN_MAX_S = 5.0
_SDO_ABORT = 0x80   # the command specifier of an SDO abort (CiA 301)


def log_bus(bus: can.BusABC, out: Path, stop: threading.Event, batch_s: float = LOG_BATCH_S) -> tuple[int, str]:
    """Every frame `bus` receives into `out` until `stop` is set, and then what was already on its
    way (until the bus has been quiet for DRAIN_QUIET_S, at most DRAIN_MAX_S); the number written,
    and why the bus ended before, if it did ("": it did not). It reads what is queued every
    `batch_s` (0: it wakes to each frame)."""
    writer = can.Logger(str(out))
    count = 0
    try:
        while not stop.is_set():
            msg = bus.recv(0.0 if batch_s > 0.0 else DRAIN_QUIET_S)
            if msg is None:
                stop.wait(batch_s)
                continue
            writer.on_message_received(msg)
            count += 1
        deadline = time.monotonic() + DRAIN_MAX_S
        while time.monotonic() < deadline and (msg := bus.recv(DRAIN_QUIET_S)) is not None:
            writer.on_message_received(msg)
            count += 1
    except can.CanError as err:   # the bus went away (a hop_unix hub that closed first): the log ends here
        return count, str(err)
    finally:
        writer.stop()
    return count, ""


def summary_lines(messages: Iterable[can.Message], window: tuple[float, float] | None = None) -> list[str]:
    """What a log says about the drives, a line each: every change of a drive's CiA 402 state (from
    its statusword in TPDO2), every EMCY, every SDO abort (with its code), every boot-up; with
    the time on the bus, relative to the first frame."""
    lines: list[str] = []
    states: dict[int, str] = {}
    t0 = None
    for msg in messages:
        if msg.is_error_frame or msg.is_remote_frame:
            continue
        t0 = msg.timestamp if t0 is None else t0
        t = msg.timestamp - t0
        if window is not None and not window[0] <= t <= window[1]:
            continue
        can_id, data = msg.arbitration_id, bytes(msg.data)
        node = can_id & 0x7F
        base = can_id - node
        if base == Cob.TPDO2 and len(data) >= 2:
            state = state_from_statusword(int.from_bytes(data[:2], "little")).value
            if states.get(node) != state:
                states[node] = state
                lines.append(f"{t:9.4f} s  drive {node}: {state}")
        elif base == Cob.EMCY and node and len(data) == 8:
            code, register, _ = decode_emcy(data)
            lines.append(f"{t:9.4f} s  drive {node}: EMCY 0x{code:04X} (register 0x{register:02X})")
        elif base == Cob.SDO_TX and len(data) == 8 and data[0] == _SDO_ABORT:
            index, sub, code = int.from_bytes(data[1:3], "little"), data[3], int.from_bytes(data[4:8], "little")
            lines.append(f"{t:9.4f} s  drive {node}: SDO abort 0x{code:08X} on 0x{index:04X}:{sub}")
        elif base == Cob.HEARTBEAT and node and data[:1] == b"\x00":
            lines.append(f"{t:9.4f} s  drive {node}: boot-up")
    return lines


def _run_idle() -> None:
    """This process at SCHED_IDLE, or at niceness LOG_NICE where the system does not allow it."""
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (OSError, AttributeError):
        os.nice(LOG_NICE)


def can_log_of(path: str) -> Path:
    """The log itself, or the CAN log beside a robot run's bag (BAG_can.log, launch/robot.py
    --record); OSError if there is none."""
    given = Path(path.rstrip("/"))
    if given.is_file():
        return given
    beside = given.with_name(given.name + "_can.log")
    if beside.is_file():
        return beside
    raise OSError(f"no CAN log at {given} nor beside it ({beside.name}): recorded with --no-can-log?")


def _window(text: str) -> tuple[float, float]:
    lo, _, hi = text.partition("-")
    return float(lo), float(hi)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hop-can-log", description=__doc__.splitlines()[0])
    ap.add_argument("--interface", default="socketcan", help="python-can interface (socketcan, hop_unix, ...)")
    ap.add_argument("--channel", default="can0")
    ap.add_argument("--bitrate", type=int, default=0, help="set the bitrate (interfaces that take one); 0: as it is")
    ap.add_argument("--out", default="", help="the log: .log (candump), .asc, .blf, .csv, .trc")
    ap.add_argument("--scheduling", choices=("idle", "normal"), default="idle",
                    help="idle (default): SCHED_IDLE, the loop's processes first, the log catching up from its "
                         f"socket's queue (niceness {LOG_NICE} where SCHED_IDLE is not allowed); normal: as started")
    ap.add_argument("--batch-s", type=float, default=LOG_BATCH_S,
                    help=f"read the bus's queue this often (default {LOG_BATCH_S}); 0: wake to each frame")
    ap.add_argument("--summary", metavar="LOG", default="",
                    help="print what a log (or the one beside a robot run's bag) says about the drives")
    ap.add_argument("--window", default="", help="with --summary: s0-s1 from the log's first frame")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    if args.summary:
        try:
            lines = summary_lines(can.LogReader(str(can_log_of(args.summary))),
                                  _window(args.window) if args.window else None)
        except (OSError, ValueError) as err:
            print(f"hop-can-log: {args.summary}: {err}", file=sys.stderr)
            return 2
        try:
            print("\n".join(lines) if lines else "hop-can-log: nothing about the drives in that window")
        except BrokenPipeError:   # | head
            pass
        return 0
    if not args.out:
        ap.error("--out LOG or --summary LOG")
    if args.scheduling == "idle":
        _run_idle()
    kwargs = {"bitrate": args.bitrate} if args.bitrate else {}
    try:
        bus = can.Bus(interface=args.interface, channel=args.channel, **kwargs)
    except (can.CanError, OSError, ValueError) as err:
        print(f"hop-can-log: no bus {args.interface}:{args.channel}: {err}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(READY_LINE.format(channel=f"{args.interface}:{args.channel}", out=args.out), flush=True)
    try:
        count, ended = log_bus(bus, Path(args.out), stop, max(0.0, args.batch_s))
    finally:
        bus.shutdown()
    if ended:
        print(f"hop-can-log: the bus ended ({ended})", file=sys.stderr, flush=True)
    print(DONE_LINE.format(count=count, out=args.out), flush=True)
    return 0 if not ended or stop.is_set() else 1


if __name__ == "__main__":
    sys.exit(main())
