"""The calibration's takeoff simulations written the way one would without the vectorised batch:
one takeoff at a time with scipy's solve_ivp and events, on the same model and controller.

The controller is the same sampled one as in hop_sim/takeoff.py: every control period the VMC
current is computed from the sampled joints and applied during the next period (zero-order hold),
the flight VMC takes over when the sampled leg length passes the liftoff length. Within each
period solve_ivp (RK45, rtol 1e-9) integrates the same equations of motion
(hop_sim.dynamics.accelerations) with two events: the foot leaving the ground surface (liftoff,
then the flight mode) and the trunk's vertical velocity crossing zero after liftoff (the apex). A
touchdown in flight before the apex (a stumble) makes the sample fail, as in the batch.

compare() runs the batch on the whole calibration grid and solve_ivp on an evenly spread subset of
it for a given wall-time budget, and reports both times per sample and the largest difference in
summit height on the common samples.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from hop_sim.calibrate import ground_from_parameters, run_grid, takeoff_setup_from_parameters
from hop_sim.dynamics import GroundParams, PlantState, accelerations, rest_state_on_ground
from hop_sim.takeoff import TakeoffSetup, simulate_takeoff
from hop_vmc.config import RobotModel, config_path, load_parameters
from hop_vmc.vmc import vmc_step

RTOL, ATOL = 1e-9, 1e-11


def _state(y: np.ndarray, contact: bool, anchor: float) -> PlantState:
    return PlantState(y[0], y[1], y[2], y[3], y[4], y[5], contact, anchor)


def takeoff_ivp(model: RobotModel, ground: GroundParams, setup: TakeoffSetup, k: float, h_b: float) -> float:
    """Summit rise [m] of one takeoff (NaN if the leg did not take off)."""
    s0 = rest_state_on_ground(model, ground, np.array([h_b])).scalar()
    y = np.array([s0.z_m, s0.zd_m_s, s0.q1_rad, s0.q2_rad, s0.qd1_rad_s, s0.qd2_rad_s], dtype=float)
    anchor = float(s0.anchor_x_m)
    l1, l2 = model.geometry.l1_m, model.geometry.l2_m
    takeoff = np.array([setup.takeoff_length_m, 0.0, k, setup.takeoff_damping_ns_per_m,
                        setup.angle_k_nm_per_rad, setup.angle_c_nms_per_rad])
    flight = np.array([setup.flight_length_m, 0.0, setup.flight_k_n_per_m, setup.flight_c_ns_per_m,
                       setup.angle_k_nm_per_rad, setup.angle_c_nms_per_rad])
    applied = vmc_step(model.geometry, model.actuator, y[2:4], y[4:6], flight).current_a
    period = model.control_period_s
    contact, switched = True, False
    z_liftoff = np.nan

    def toe_above_ground(t: float, yy: np.ndarray, *args: Any) -> float:
        return yy[0] - l1 * np.cos(yy[2]) - l2 * np.cos(yy[3]) - ground.height_m

    def trunk_velocity(t: float, yy: np.ndarray, *args: Any) -> float:
        return yy[1]

    toe_above_ground.terminal = True
    trunk_velocity.terminal, trunk_velocity.direction = True, -1.0

    def rhs(t: float, yy: np.ndarray, current: np.ndarray, in_contact: bool) -> np.ndarray:
        zdd, q1dd, q2dd, _ = accelerations(model, ground, _state(yy, in_contact, anchor), current)
        return np.array([yy[1], zdd, yy[4], yy[5], q1dd, q2dd])

    t = 0.0
    for _ in range(int(np.ceil(setup.max_time_s / period))):
        gains = flight if switched else takeoff
        out = vmc_step(model.geometry, model.actuator, y[2:4], y[4:6], gains)
        switched |= bool(out.leg.length_m >= setup.liftoff_length_m)
        t_end = t + period
        while t < t_end - 1e-15:
            if contact:
                toe_above_ground.direction = 1.0
                events = [toe_above_ground]
            else:
                toe_above_ground.direction = -1.0     # a touchdown before the apex
                events = [toe_above_ground, trunk_velocity]
            sol = solve_ivp(rhs, (t, t_end), y, method="RK45", rtol=RTOL, atol=ATOL, events=events,
                            args=(applied, contact))
            if sol.status == 1:   # an event ended the segment
                if contact:
                    y, t = sol.y_events[0][0], float(sol.t_events[0][0])
                    contact, z_liftoff = False, float(y[0])
                    t += 1e-12   # past the event, so that it does not fire again at once
                    continue
                if sol.t_events[0].size:          # landed again before the apex: not a takeoff
                    return float("nan")
                return float(sol.y_events[1][0][0]) - z_liftoff
            y, t = sol.y[:, -1], t_end
        applied = out.current_a
    return float("nan")   # no apex within max_time_s


def grid_from_config() -> tuple[RobotModel, GroundParams, TakeoffSetup, np.ndarray, np.ndarray]:
    robot = load_parameters(config_path("robot.yaml"))
    cal = load_parameters(config_path("calibration.yaml"), "hop_calibrate")
    model = RobotModel.from_parameters(robot)
    setup = takeoff_setup_from_parameters(robot, float(cal["integration.dt_s"]), float(cal["integration.max_time_s"]))
    ground = ground_from_parameters(cal)
    k_values = np.linspace(float(cal["grid.k_min_n_per_m"]), float(cal["grid.k_max_n_per_m"]), int(cal["grid.k_count"]))
    h_values = np.linspace(float(cal["grid.h_b_min_m"]), float(cal["grid.h_b_max_m"]), int(cal["grid.h_b_count"]))
    return model, ground, setup, k_values, h_values


def compare(budget_s: float) -> dict[str, Any]:
    model, ground, setup, k_values, h_values = grid_from_config()
    t0 = time.perf_counter()
    k_flat, h_flat, batch = run_grid(model, ground, setup, k_values, h_values, progress=False)
    batch_s = time.perf_counter() - t0
    # an evenly spread subset, in an order that covers the grid early (so any budget samples all of it)
    order = np.random.default_rng(0).permutation(k_flat.size)
    rises, picked = [], []
    t0 = time.perf_counter()
    for i in order:
        rises.append(takeoff_ivp(model, ground, setup, float(k_flat[i]), float(h_flat[i])))
        picked.append(i)
        if time.perf_counter() - t0 > budget_s:
            break
    ivp_s = time.perf_counter() - t0
    ivp = np.array(rises)
    ref = batch.rise_m[np.array(picked)]
    both = np.isfinite(ivp) & np.isfinite(ref)
    diff = np.abs(ivp[both] - ref[both])
    per_batch, per_ivp = batch_s / k_flat.size, ivp_s / len(picked)
    note = (f"solve_ivp ran on {len(picked)} of the {k_flat.size} grid points (random, seed 0) within its "
            f"{budget_s:.0f} s budget; the ratio is per sample.")
    if np.sum(np.isfinite(ivp) != np.isfinite(ref)):
        note += f" {int(np.sum(np.isfinite(ivp) != np.isfinite(ref)))} samples took off in one method only."
    return {"batch_samples": int(k_flat.size), "batch_s": batch_s, "ivp_samples": len(picked), "ivp_s": ivp_s,
            "ratio": per_ivp / per_batch, "max_diff_m": float(diff.max()) if diff.size else float("nan"),
            "rms_diff_m": float(np.sqrt(np.mean(diff ** 2))) if diff.size else float("nan"), "note": note,
            "dt_s": setup.dt_s}


def main() -> None:
    model, ground, setup, k_values, h_values = grid_from_config()
    for k, hb in ((1200.0, 0.28), (2000.0, 0.31)):
        t0 = time.perf_counter()
        r_ivp = takeoff_ivp(model, ground, setup, k, hb)
        t1 = time.perf_counter()
        r_b = float(simulate_takeoff(model, ground, setup, np.array([k]), np.array([hb])).rise_m[0])
        print(f"k {k:.0f} h_B {hb:.3f}: ivp {r_ivp:.6f} m in {t1 - t0:.2f} s, batch {r_b:.6f} m, "
              f"diff {1e3 * (r_ivp - r_b):+.3f} mm")


if __name__ == "__main__":
    main()
