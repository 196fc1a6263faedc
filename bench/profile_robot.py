#!/usr/bin/env python3
"""Profile the robot path (launch/robot.py --emulate, default layout): the drives' process, the
loop's process (driver + VMC), the planner's and with --record the recorder's, each under
bench/sampler.py (a cProfile per thread, in that thread's CPU time).

    bench/profile_robot.py [--duration 25] [--out build/bench/profile_robot] [robot.py arguments...]

Writes OUT/<process>.txt.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "launch"))
import robot  # noqa: E402
from launcher import Launcher, environment, recorder  # noqa: E402

PROFILED = ("drives", "loop", "planner", "record")


def main() -> int:
    ap = argparse.ArgumentParser(prog="bench/profile_robot.py", description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=25.0)
    ap.add_argument("--out", default=str(REPO / "build" / "bench" / "profile_robot"))
    args, rest = ap.parse_known_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    parsed = robot.parse(["--emulate", "--duration", str(args.duration), "--targets", "0.45@0", *rest])
    rec, _ = recorder(parsed)
    procs = ([rec] if rec is not None else []) + robot.build(parsed, rec)
    for p in procs:
        if p.name in PROFILED:
            p.argv = [sys.executable, str(REPO / "bench" / "sampler.py"), "--out", str(out / f"{p.name}.txt"),
                      "--", *p.argv]
    env = environment(None)
    env.setdefault("ROS_DOMAIN_ID", str(180 + os.getpid() % 20))
    code = Launcher(procs, env).run(args.duration + 60.0)
    for name in PROFILED:
        if (out / f"{name}.txt").exists():
            print(f"profile: {out / name}.txt")
    return code


if __name__ == "__main__":
    sys.exit(main())
