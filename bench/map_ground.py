#!/usr/bin/env python3
"""The height map's error on floors of other stiffness (docs/identification.md, "Online adaptation"):
takeoffs simulated on 1e4 and 1e6 N/m floors against the map (calibrated on 1e5), and how much of
the difference RLS's correction models leave: a f + b, and a f + b + c (h_B - 0.31).

    .venv/bin/python bench/map_ground.py
"""
import numpy as np
from dataclasses import replace
from hop_vmc.config import RobotModel, config_path, load_parameters
from hop_sim.calibrate import run_grid, takeoff_setup_from_parameters, ground_from_parameters
from hop_height.height_map import load_height_map
robot = load_parameters(config_path("robot.yaml")); cal = load_parameters(config_path("calibration.yaml"), "hop_calibrate")
model = RobotModel.from_parameters(robot)
setup = takeoff_setup_from_parameters(robot, 2.5e-5, 2.0)
hm = load_height_map()
kv = np.linspace(850, 1800, 20); hv = np.linspace(0.27, 0.35, 9)
for stiff in (1e4, 1e6):
    ground = replace(ground_from_parameters(cal), stiffness_n_per_m=stiff)
    k, hb, r = run_grid(model, ground, setup, kv, hv, progress=False)
    f = hm.predict(k, hb); h = r.rise_m
    sel = (f > 0.25) & (f < 0.75)
    for cols, name in (([f, np.ones_like(f)], "a f + b"), ([f, np.ones_like(f), hb - 0.31], "a f + b + c hB")):
        A = np.stack([c[sel] for c in cols], -1); c, *_ = np.linalg.lstsq(A, h[sel], rcond=None)
        res = h[sel] - A @ c
        print(stiff, name, np.round(c, 4), "rms mm", round(1000*np.sqrt(np.mean(res**2)), 2), "max", round(1000*np.abs(res).max(), 2))
