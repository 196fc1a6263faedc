#!/usr/bin/env python3
"""Cost of one integration step of one robot, three ways, on the same state and currents:
dynamics.step on numpy scalars (the reference), step(xp=SCALAR) on Python floats, and
ScalarDynamics.step (what the simulator node runs). Also checks that the last two agree to the bit
and how far the numpy path is from them (numpy's sin and tanh may round differently from math's).

    .venv/bin/python bench/dynamics_step.py [--steps 20000]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import astuple

import numpy as np

from hop_sim.dynamics import SCALAR, GroundParams, ScalarDynamics, flight_state, step
from hop_vmc.config import RobotModel, config_path, load_parameters


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=20000)
    args = ap.parse_args()
    model = RobotModel.from_parameters(load_parameters(config_path("sim.yaml"), "hop_sim"))
    ground = GroundParams()
    dt = 1e-4
    start = flight_state(model, np.array([0.7]), 0.5)
    a, b, x = start.scalar(), start.floats(), astuple(start.floats())
    fast = ScalarDynamics(model, ground)
    current = (5.0, -5.0)
    timings = {}
    t0 = time.perf_counter()
    for _ in range(args.steps):
        a, _ = step(model, ground, a, np.array(current), dt)
    timings["dynamics.step, numpy scalars"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(args.steps):
        b, _ = step(model, ground, b, current, dt, SCALAR)
    timings["dynamics.step, xp=SCALAR floats"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(args.steps):
        x, _, _ = fast.step(x, *current, dt)
    timings["ScalarDynamics.step"] = time.perf_counter() - t0
    same = [float(v) for v in astuple(b)] == [float(v) for v in x]
    numpy_gap = max(abs(float(u) - float(v)) for u, v in zip(astuple(a), x))
    for label, seconds in timings.items():
        print(f"{label:<34} {1e6 * seconds / args.steps:6.2f} us per step")
    print(f"{args.steps} steps: ScalarDynamics == step(xp=SCALAR) to the bit: {same}; "
          f"largest difference to the numpy path: {numpy_gap:.3g}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
