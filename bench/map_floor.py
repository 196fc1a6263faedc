#!/usr/bin/env python3
"""The height map's own error (docs/identification.md): the controller's model as the plant, its own
map, the per-hop correction off; the true rise of every hop against its target.

    .venv/bin/python bench/map_floor.py [--form grid|quadratic]
"""

from __future__ import annotations

import argparse
import dataclasses

from hop_height.contact import ContactParams
from hop_height.height_map import load_height_map
from hop_height.planner_params import planner_params_from_parameters
from hop_sim.calibrate import ground_from_parameters
from hop_sim.closed_loop import run_closed_loop, true_rise_before
from hop_vmc.config import RobotModel, config_path, load_parameters

SCHEDULE = [(0.0, 0.5), (6.0, 0.3), (12.0, 0.7), (18.0, 0.4), (24.0, 0.6)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--form", choices=("grid", "quadratic"), default=None,
                        help="height map form (default: robot.yaml's planner.height_map_form)")
    args = parser.parse_args()
    robot = load_parameters(config_path("robot.yaml"))
    if args.form:
        robot["planner.height_map_form"] = args.form
    model = RobotModel.from_parameters(robot)
    ground = ground_from_parameters(load_parameters(config_path("sim.yaml")))
    params = dataclasses.replace(planner_params_from_parameters(robot, load_height_map()), correction_gain=0.0,
                                 adaptation="relative")
    trace = run_closed_loop(model, model, params, ground, 30.0, target_schedule=SCHEDULE, contact=ContactParams(60.0))
    print(f"form {params.height_map.form}")
    print("target   k [N/m]  h_B [m]  true [m]  error [mm]")
    errors = []
    for report, t in zip(trace.reports, trace.report_t_s):
        true = true_rise_before(trace, t)
        errors.append(1000 * (true - report[0]))
        print(f"{report[0]:6.2f}  {report[3]:8.0f}  {report[4]:7.3f}  {true:8.4f}  {errors[-1]:+8.1f}")
    print(f"worst |error| {max(abs(e) for e in errors):.1f} mm over {len(errors)} hops")


if __name__ == "__main__":
    main()
