#!/usr/bin/env python3
"""The planner's core per joint state, without ROS: the wall time of each core function per call
inside hop_sim.closed_loop (10 s of hopping at 0.5 m on config/sim.yaml's plant, the force
estimate filtered as robot.yaml's contact.filter_hz), a warm loop with no sleep between samples.
What the planner node's own work costs at best, beside the floor of bench/dds_floor.py (what
taking a message costs).

    .venv/bin/python bench/planner_core.py [--seconds 10]
"""

from __future__ import annotations

import argparse
import collections
import sys
import time

import hop_sim.closed_loop as closed_loop
from hop_height.contact import ContactParams
from hop_height.height_map import load_height_map
from hop_height.planner_params import planner_params_from_parameters
from hop_sim.calibrate import ground_from_parameters
from hop_vmc.config import RobotModel, config_path, load_parameters

TIMED = ("planner_step", "estimate_step", "sample_from_joints", "current_abs_max_a", "vmc_step")


def main() -> int:
    ap = argparse.ArgumentParser(prog="bench/planner_core.py", description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args()
    spent: dict[str, float] = collections.defaultdict(float)
    calls: collections.Counter[str] = collections.Counter()

    def timed(name: str):
        f = getattr(closed_loop, name)

        def call(*a, **k):
            t0 = time.perf_counter()
            out = f(*a, **k)
            spent[name] += time.perf_counter() - t0
            calls[name] += 1
            return out
        return call
    for name in TIMED:
        setattr(closed_loop, name, timed(name))
    robot, sim = load_parameters(config_path("robot.yaml")), load_parameters(config_path("sim.yaml"))
    params = planner_params_from_parameters(robot, load_height_map())
    trace = closed_loop.run_closed_loop(RobotModel.from_parameters(sim), RobotModel.from_parameters(robot), params,
                                        ground_from_parameters(sim), args.seconds, target_schedule=[(0.0, 0.5)],
                                        contact=ContactParams(float(robot["contact.filter_hz"])))
    print(f"{len(trace.reports)} hops; µs per call:")
    for name in TIMED:
        print(f"  {name:20s} {spent[name] / max(calls[name], 1) * 1e6:6.1f}  ({calls[name]} calls)")
    planner = sum(spent[n] for n in TIMED if n != "vmc_step") / max(calls["planner_step"], 1) * 1e6
    print(f"the planner's core per joint state (all but vmc_step): {planner:.1f} µs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
