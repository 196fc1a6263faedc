#!/usr/bin/env python3
"""The height map's error on floors of other stiffness (docs/identification.md, "Online adaptation"):
takeoffs simulated on 1e4 and 1e6 N/m floors against the map (calibrated on 1e5), and how much of
the difference RLS's correction models leave: a f + b, and a f + b + c (h_B - h_ref).

    .venv/bin/python bench/map_ground.py
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from hop_height.height_map import load_height_map
from hop_height.planner_params import planner_params_from_parameters
from hop_sim.calibrate import NODE, ground_from_parameters, run_grid, takeoff_setup_from_parameters
from hop_vmc.config import RobotModel, config_path, load_parameters

STIFFNESSES_N_PER_M = (1.0e4, 1.0e6)
K_N_PER_M = np.linspace(850.0, 1800.0, 20)     # where the planner asks for 0.25-0.75 m
H_B_M = np.linspace(0.27, 0.35, 9)
PREDICTED_M = (0.25, 0.75)                      # the map's predictions that count


def main() -> None:
    robot = load_parameters(config_path("robot.yaml"))
    cal = load_parameters(config_path("calibration.yaml"), NODE)
    model = RobotModel.from_parameters(robot)
    setup = takeoff_setup_from_parameters(robot, cal)
    height_map = load_height_map()
    h_ref = planner_params_from_parameters(robot, height_map).rls.h_b_ref_m
    print("floor [N/m]  correction              a, b[, c]                   RMS [mm]  max [mm]")
    for stiffness in STIFFNESSES_N_PER_M:
        ground = replace(ground_from_parameters(cal), stiffness_n_per_m=stiffness)
        k, h_b, result = run_grid(model, ground, setup, K_N_PER_M, H_B_M, progress=False)
        f = height_map.predict(k, h_b)
        sel = (f > PREDICTED_M[0]) & (f < PREDICTED_M[1])
        for name, columns in (("a f + b", (f, np.ones_like(f))),
                              ("a f + b + c (h_B - h_ref)", (f, np.ones_like(f), h_b - h_ref))):
            a = np.stack([c[sel] for c in columns], -1)
            coef, *_ = np.linalg.lstsq(a, result.rise_m[sel], rcond=None)
            residual = result.rise_m[sel] - a @ coef
            print(f"{stiffness:10.0e}   {name:<25} {np.array2string(coef, precision=4):<27} "
                  f"{1000 * np.sqrt(np.mean(residual ** 2)):7.2f}  {1000 * np.abs(residual).max():7.2f}")


if __name__ == "__main__":
    main()
