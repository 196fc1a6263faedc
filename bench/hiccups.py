#!/usr/bin/env python3
"""The machine's own stalls: a thread at SCHED_FIFO 90 (normal priority where that is not allowed)
that sleeps 1 ms again and again and records each wake-up later than --gap-ms, until SIGINT/SIGTERM
or --seconds. On a VM whose virtual CPU the host takes away, no process of ours runs in that time,
whatever its priority: bench/stalls.py runs this beside each run to tell such stalls from ours.

    bench/hiccups.py --out FILE.json [--seconds S] [--gap-ms 5]

Writes {"seconds", "start_time_s", "gap_ms", "gaps": [[t_s, length_ms], ...], "max_ms", "real_time"}
(t_s from start_time_s, the wall clock at the start; a gap ends at t_s).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time

PRIORITY = 90   # above every process of the robot path (the loop and the drives at 50)


def main() -> int:
    ap = argparse.ArgumentParser(prog="bench/hiccups.py", description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--seconds", type=float, default=0.0, help="0: until SIGINT or SIGTERM")
    ap.add_argument("--gap-ms", type=float, default=5.0)
    args = ap.parse_args()
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(PRIORITY))
        real_time = True
    except (OSError, AttributeError):
        real_time = False
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    start = prev = time.monotonic()
    start_time_s = time.time()   # the wall clock (the bus's, the planner's stamps) at `start`
    gaps: list[list[float]] = []
    while not stop and not (args.seconds and prev - start > args.seconds):
        time.sleep(0.001)
        now = time.monotonic()
        if (now - prev) * 1e3 > args.gap_ms:
            gaps.append([round(now - start, 3), round((now - prev) * 1e3, 2)])
        prev = now
    with open(args.out, "w") as fh:
        json.dump({"seconds": prev - start, "start_time_s": start_time_s, "gap_ms": args.gap_ms, "gaps": gaps,
                   "real_time": real_time,
                   "max_ms": max((g[1] for g in gaps), default=0.0)}, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main())
