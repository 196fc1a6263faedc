#!/usr/bin/env python3
"""A profile of every thread of a Python process in CPU time (cProfile per thread).

    bench/sampler.py [--out FILE] [--top 30] -- SCRIPT [ARGS...]

pyinstrument follows only the thread it starts on, and the loop's work is on the CAN receive
thread. This runs SCRIPT (a path, e.g. .venv/bin/hop-composed) in this process with a cProfile of
its own in every thread (threading.Thread.run wrapped before SCRIPT starts any), each timed by its
thread's CPU clock (time.thread_time), so waiting costs nothing. At exit (SIGINT as the launcher
stops it, or SIGTERM) it writes, per thread, the functions by CPU time with their callees (cumtime)
and by their own (tottime). The profiler slows every call: compare shares, not absolute times.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import runpy
import signal
import sys
import threading
import time
from pathlib import Path

PROFILES: dict[str, cProfile.Profile] = {}


def _profiled_run(original):
    def run(self: threading.Thread) -> None:
        profile = cProfile.Profile(time.thread_time)
        PROFILES[f"{self.name} ({threading.get_native_id()})"] = profile
        profile.enable()
        try:
            original(self)
        finally:
            profile.disable()
    return run


def report(top: int) -> str:
    out = io.StringIO()
    for name, profile in list(PROFILES.items()):
        try:
            profile.create_stats()
        except Exception as err:  # noqa: BLE001 - a thread's profile still running elsewhere
            out.write(f"thread {name}: {err}\n")
            continue
        stats = pstats.Stats(profile, stream=out)
        out.write(f"\n===== thread {name}: {stats.total_tt:.3f} s CPU (profiled)\n")
        stats.sort_stats("cumulative").print_stats(top)
        stats.sort_stats("tottime").print_stats(top)
    return out.getvalue()


def main() -> None:
    ap = argparse.ArgumentParser(prog="bench/sampler.py", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="build/bench/sampler.txt")
    ap.add_argument("--top", type=int, default=30)
    ap.add_argument("script")
    ap.add_argument("args", nargs=argparse.REMAINDER)
    args = ap.parse_args()
    threading.Thread.run = _profiled_run(threading.Thread.run)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    main_profile = cProfile.Profile(time.thread_time)
    PROFILES[f"MainThread ({threading.get_native_id()})"] = main_profile
    sys.argv = [args.script, *args.args]
    main_profile.enable()
    try:
        runpy.run_path(args.script, run_name="__main__")
    except (SystemExit, KeyboardInterrupt):
        pass
    finally:
        main_profile.disable()
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(report(args.top))


if __name__ == "__main__":
    main()
