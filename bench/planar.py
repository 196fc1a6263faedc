#!/usr/bin/env python3
"""Forward hopping on the planar boom (issue 25), in the core's closed loop: the issue's speed
schedule at a 0.45 m target, a table per hop and the goals per speed segment.

    .venv/bin/python bench/planar.py [--segment 10] [--speeds 0,0.5,1.0,0.3,-0.5,0] [--mujoco] [--out FILE]

The plant: robot.yaml's leg on sim.yaml's boom (hop_sim/planar.py, foot friction 0.8; --mujoco:
MuJoCo's leg with sim.yaml's mujoco.* and a slide joint in x); the planner with forward.enabled.
Per hop: the speed target, the measured speed (/hop/hop_report's), the true
mean speed over the hop (the trunk's x over the time from the last landing), the touchdown angle,
the true rise. Per segment, from the 6th hop after the change: the worst |measured - target| and
|true - target|; from the 3rd, the worst |true rise - target|.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from hop_height.contact import ContactParams
from hop_height.height_map import load_height_map
from hop_height.planner_params import planner_params_from_parameters
from hop_sim.closed_loop import hops_with_truth, run_closed_loop
from hop_sim.dynamics import GroundParams
from hop_sim.mujoco_plant import MUJOCO, MujocoParams
from hop_sim.node import NODE_NAME, SIM_PREFIXES, SIM_SPECS, boom_from_values
from hop_vmc.config import RobotModel, config_path, load_parameters
from hop_vmc.ros_common import node_values

TARGET_M = 0.45
MU = 0.8


def run(segment_s: float, speeds: list[float], mujoco: bool = False) -> tuple[list[dict], int]:
    robot = {**load_parameters(config_path("robot.yaml")), "forward.enabled": True}
    sim = {**node_values(SIM_SPECS, SIM_PREFIXES, load_parameters(config_path("sim.yaml"), NODE_NAME)),
           "sim.planar": True}
    plant_mujoco = MujocoParams(**MUJOCO.read(sim)) if mujoco else None
    if plant_mujoco is not None:   # the robot described as that leg is: a ball foot
        robot["forward.foot_radius_m"] = plant_mujoco.foot_radius_m
    model = RobotModel.from_parameters(robot)
    params = planner_params_from_parameters(robot, load_height_map())
    schedule = [(i * segment_s, v) for i, v in enumerate(speeds)]
    trace = run_closed_loop(model, model, params, GroundParams(friction_coefficient=MU), segment_s * len(speeds),
                            contact=ContactParams(), target_schedule=[(0.0, TARGET_M)], initial_target_m=TARGET_M,
                            boom=boom_from_values(sim), speed_schedule=schedule,
                            mujoco=plant_mujoco)
    rows = [{**h, "true_speed_m_s": v, "true_rise_m": rise} for h, v, rise in hops_with_truth(trace)]
    return rows, trace.slip_steps


def table(rows: list[dict], speeds: list[float], slips: int, segment_s: float) -> str:
    lines = ["| t [s] | speed target | measured | true | touchdown angle [rad] | true rise [m] |",
             "|---:|---:|---:|---:|---:|---:|"]
    lines += [f"| {r['t_landing_s']:.2f} | {r['speed_target_m_s']:+.2f} | {r['speed_measured_m_s']:+.3f} | "
              f"{r['true_speed_m_s']:+.3f} | {r['touchdown_angle_rad']:+.3f} | {r['true_rise_m']:.3f} |" for r in rows]
    summary = ["| from [s] | speed [m/s] | hops | worst \\|measured - target\\| from hop 6 | worst \\|true - target\\| "
               "from hop 6 | worst \\|true rise - 0.45\\| from hop 3 [m] |", "|---:|---:|---:|---:|---:|---:|"]
    for i, v in enumerate(speeds):
        start, end = i * segment_s, (i + 1) * segment_s
        seg = [r for r in rows if start <= r["t_landing_s"] < end and r["speed_target_m_s"] == v]
        late, settled = seg[5:], seg[2:]
        meas = max((abs(r["speed_measured_m_s"] - v) for r in late), default=math.nan)
        true = max((abs(r["true_speed_m_s"] - v) for r in late), default=math.nan)
        rise = max((abs(r["true_rise_m"] - TARGET_M) for r in settled), default=math.nan)
        summary.append(f"| {i * segment_s:.0f} | {v:+.2f} | {len(seg)} | {meas:.3f} | {true:.3f} | {rise:.3f} |")
    slipped = f"{slips} plant steps (0.1 ms) with the foot at its friction cap (slipping)"
    return "\n".join(summary + ["", f"Foot friction {MU}: {slipped}.", ""] + lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench/planar.py", description=__doc__.splitlines()[0])
    ap.add_argument("--segment", type=float, default=10.0, help="seconds per speed")
    ap.add_argument("--speeds", default="0,0.5,1.0,0.3,-0.5,0", help="comma-separated speeds [m/s]")
    ap.add_argument("--mujoco", action="store_true", help="MuJoCo's leg as the plant")
    ap.add_argument("--out", default="", help="write the tables here (Markdown)")
    args = ap.parse_args(argv)
    speeds = [float(v) for v in args.speeds.split(",")]
    rows, slips = run(args.segment, speeds, args.mujoco)
    text = table(rows, speeds, slips, args.segment)
    print(text)
    if args.out:
        command = f"bench/planar.py --segment {args.segment:g} --speeds {args.speeds}{' --mujoco' * args.mujoco}"
        head = f"Measured by `.venv/bin/python {command}` (the core's closed loop, lockstep; target {TARGET_M} m)."
        Path(args.out).write_text(f"# Forward hopping on the boom, measured\n\n{head}\n\n" + text)
        print(f"planar: wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
