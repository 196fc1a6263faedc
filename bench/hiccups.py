#!/usr/bin/env python3
"""The machine's own stalls: on each CPU a process pinned to it at SCHED_FIFO 90 (normal priority
where that is not allowed) that sleeps 1 ms again and again and records each wake-up later than
--gap-ms, until SIGINT/SIGTERM or --seconds. A VM's host can take one virtual CPU away while the
other runs on: a probe on one CPU alone sees only its own CPU's stalls, so there is one per CPU.
bench/stalls.py runs this beside each run to tell such stalls from ours.

    bench/hiccups.py --out FILE.json [--seconds S] [--gap-ms 5] [--cpu N]

Writes {"seconds", "start_time_s", "gap_ms", "gaps": [[t_s, length_ms, cpu], ...], "max_ms",
"real_time", "cpus"} (t_s from start_time_s, the wall clock at the start; a gap ends at t_s).
--cpu N: one probe on CPU N only (what each of the per-CPU processes runs).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PRIORITY = 90   # above every process of the robot path (the loop and the drives at 50)


def probe(args: argparse.Namespace) -> dict:
    """One probe on this process's CPU (--cpu pins it): its gaps, [t_s, length_ms, cpu]."""
    if args.cpu is not None:
        os.sched_setaffinity(0, {args.cpu})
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
    cpu = -1 if args.cpu is None else args.cpu
    parent, n = os.getppid(), 0
    while not stop and not (args.seconds and prev - start > args.seconds):
        time.sleep(0.001)
        n += 1
        if n % 1000 == 0 and os.getppid() != parent:   # the tool that started this probe is gone
            break
        now = time.monotonic()
        if (now - prev) * 1e3 > args.gap_ms:
            gaps.append([round(now - start, 3), round((now - prev) * 1e3, 2), cpu])
        prev = now
    return {"seconds": prev - start, "start_time_s": start_time_s, "gap_ms": args.gap_ms, "gaps": gaps,
            "real_time": real_time, "cpus": [cpu]}


def merged(parts: list[dict], start_time_s: float, gap_ms: float) -> dict:
    """The per-CPU probes' results as one, their gaps on the clock of `start_time_s`, in time order."""
    gaps = sorted([round(t + p["start_time_s"] - start_time_s, 3), ms, cpu] for p in parts for t, ms, cpu in p["gaps"])
    return {"seconds": max((p["seconds"] for p in parts), default=0.0), "start_time_s": start_time_s,
            "gap_ms": gap_ms, "gaps": gaps, "real_time": bool(parts) and all(p["real_time"] for p in parts),
            "cpus": sorted(c for p in parts for c in p["cpus"]), "max_ms": max((g[1] for g in gaps), default=0.0)}


def main() -> int:
    ap = argparse.ArgumentParser(prog="bench/hiccups.py", description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--seconds", type=float, default=0.0, help="0: until SIGINT or SIGTERM")
    ap.add_argument("--gap-ms", type=float, default=5.0)
    ap.add_argument("--cpu", type=int, default=None, help="one probe, pinned to this CPU")
    args = ap.parse_args()
    if args.cpu is not None:
        result = probe(args)
        result["max_ms"] = max((g[1] for g in result["gaps"]), default=0.0)
        Path(args.out).write_text(json.dumps(result))
        return 0
    start_time_s = time.time()
    with tempfile.TemporaryDirectory(prefix="hiccups-") as tmp:
        children = [(subprocess.Popen([sys.executable, __file__, "--out", f"{tmp}/{cpu}.json", "--seconds",
                                       str(args.seconds), "--gap-ms", str(args.gap_ms), "--cpu", str(cpu)]),
                     Path(tmp) / f"{cpu}.json") for cpu in sorted(os.sched_getaffinity(0))]
        stop = []
        signal.signal(signal.SIGINT, lambda *_: stop.append(1))
        signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
        while not stop and any(child.poll() is None for child, _ in children):
            time.sleep(0.05)
        for child, _ in children:   # ours, by PID
            if child.poll() is None:
                child.send_signal(signal.SIGINT)
            child.wait()
        parts = [json.loads(path.read_text()) for _, path in children if path.exists()]
    Path(args.out).write_text(json.dumps(merged(parts, start_time_s, args.gap_ms)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
