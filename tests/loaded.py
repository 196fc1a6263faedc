#!/usr/bin/env python3
"""Run a command N times in a row with CPU-bound processes beside it (make test-loaded).

    python tests/loaded.py [--runs 3] [--hogs 2] -- make -s test

The hogs are plain Python busy loops that end by themselves after --max-s seconds; this script
also stops them by their PIDs when it ends, whatever happens. Exit code: 0 only if every run passed.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

HOG = "import time\nend = time.monotonic() + {max_s}\nwhile time.monotonic() < end: pass\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="loaded.py", description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--hogs", type=int, default=2)
    ap.add_argument("--max-s", type=float, default=3600.0, help="each hog ends by itself after this long")
    ap.add_argument("command", nargs=argparse.REMAINDER)
    args = ap.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        ap.error("no command given")
    hogs = [subprocess.Popen([sys.executable, "-c", HOG.format(max_s=args.max_s)]) for _ in range(args.hogs)]
    print(f"loaded: {args.hogs} CPU-bound processes (pids {[h.pid for h in hogs]})", flush=True)
    results = []
    try:
        for run in range(1, args.runs + 1):
            t0 = time.monotonic()
            code = subprocess.call(command)
            results.append(code)
            print(f"loaded: run {run}/{args.runs}: exit {code} in {time.monotonic() - t0:.0f} s", flush=True)
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    passed = sum(1 for c in results if c == 0)
    print(f"loaded: {passed} passed, {len(results) - passed} failed")
    return 0 if results and passed == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
