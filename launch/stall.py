#!/usr/bin/env python3
"""Stalls on demand: stop processes by PID (SIGSTOP) for a while, again and again (SIGCONT).

    launch/stall.py --pid PID [--pid PID ...] [--ms 10-40] [--every-s 1-3] [--seed 1] [--duration S]
                    [--log FILE]

Each stall is drawn (seeded): a length in --ms, the next one after a pause in --every-s; every
PID given is stopped together. A machine that takes the CPU from the loop for tens of ms (another
process, RT throttling, a swap-in) does this to the robot's processes; a test that waits for the
controller never sees it. Every stopped process is continued before this exits, also on SIGINT or
SIGTERM (which end a stall at once) or an error; only the PIDs given are signalled.
Prints (and with --log writes) one line per stall: its wall-clock start [s, time.time()] and length.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import sys
import time
from pathlib import Path


class _Stop(Exception):
    """SIGINT or SIGTERM: end now (after continuing every stopped PID)."""


def span(text: str) -> tuple[float, float]:
    lo, _, hi = text.partition("-")
    a, b = float(lo), float(hi or lo)
    if not 0.0 < a <= b:
        raise argparse.ArgumentTypeError(f"{text!r}: need 0 < low <= high")
    return a, b


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="launch/stall.py", description=__doc__.splitlines()[0])
    ap.add_argument("--pid", type=int, action="append", required=True)
    ap.add_argument("--ms", type=span, default=(10.0, 40.0), help="stall length range [ms]")
    ap.add_argument("--every-s", type=span, default=(1.0, 3.0), help="pause between stalls [s]")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--start-s", type=float, default=5.0, help="first stall not before this [s]")
    ap.add_argument("--duration", type=float, default=0.0, help="stop after this [s]; 0: until stopped")
    ap.add_argument("--log", default="")
    args = ap.parse_args(argv)
    rng = random.Random(args.seed)
    def stop(*_: object) -> None:
        raise _Stop

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, stop)
    log = open(args.log, "a") if args.log else None   # noqa: SIM115 - closed in finally
    stopped: list[int] = []
    start = time.monotonic()

    try:
        time.sleep(args.start_s)
        while not args.duration or time.monotonic() - start < args.duration:
            length_s = rng.uniform(*args.ms) / 1000.0
            t0 = time.time()
            for pid in args.pid:
                try:
                    os.kill(pid, signal.SIGSTOP)
                    stopped.append(pid)
                except ProcessLookupError:
                    pass
            time.sleep(length_s)   # a signal ends it (_Stop) and the finally continues them
            for pid in list(stopped):
                try:
                    os.kill(pid, signal.SIGCONT)
                except ProcessLookupError:
                    pass
                stopped.remove(pid)
            line = f"stall {t0:.4f} {length_s * 1000:.1f} ms pids {' '.join(map(str, args.pid))}"
            print(f"launch/stall.py: {line}", flush=True)
            if log is not None:
                log.write(line + "\n")
                log.flush()
            if not stopped and all(not Path(f"/proc/{pid}").exists() for pid in args.pid):
                break
            time.sleep(rng.uniform(*args.every_s))
    except _Stop:
        pass
    finally:
        for pid in stopped:
            try:
                os.kill(pid, signal.SIGCONT)
            except ProcessLookupError:
                pass
        if log is not None:
            log.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
