#!/usr/bin/env python3
"""Profile the composed lockstep loop (sim + VMC + planner in one process) with pyinstrument.

    bench/profile_lockstep.py [--duration 10] [--out build/bench/profile_lockstep.txt]

Runs launch/sim.py's composed process under pyinstrument and its scenario beside it, both stopped
by PID at the end.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "launch"))
import sim  # noqa: E402
from launcher import environment  # noqa: E402

sys.path.insert(0, str(REPO / "bench"))
from run import stop_all  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--out", default=str(REPO / "build" / "bench" / "profile_lockstep.txt"))
    ap.add_argument("--cprofile", action="store_true", help="cProfile (function totals, .prof) instead of pyinstrument")
    args = ap.parse_args()
    procs = sim.build(sim.parse(["--lockstep", "--compose", "--duration", str(args.duration), "--targets", "0.5@0"]))
    env = environment(None)
    env.setdefault("ROS_DOMAIN_ID", str(210 + os.getpid() % 20))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    loop = next(p for p in procs if p.name == "loop")
    scenario = next(p for p in procs if p.main)
    tool = ["-m", "cProfile", "-o", args.out] if args.cprofile else ["-m", "pyinstrument", "-r", "text", "-o", args.out]
    prof = subprocess.Popen([sys.executable, *tool, *loop.argv],
                            env=env, start_new_session=True)
    main_proc = subprocess.Popen(scenario.argv, env=env, start_new_session=True)
    try:
        main_proc.wait(timeout=600)
    finally:
        stop_all([main_proc, prof])
    print(f"profile: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
