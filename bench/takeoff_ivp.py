"""The calibration's takeoff simulations written the way one would without the vectorised batch:
one takeoff at a time with scipy's solve_ivp and events, on the same model, controller and
procedure (hop_sim.takeoff's at_the_bottom and flight_now: one definition, used by both).

Every control period the VMC current is computed from the sampled joints and applied during the
next (zero-order hold); the flight VMC takes over at the sample where flight_now says so (the leg
at the liftoff length, or the period's mean normal force below liftoff_force_n). Within each period
solve_ivp (RK45, rtol 1e-9) integrates the same equations of motion (hop_sim.dynamics.accelerations)
and the normal force's integral, with events: the normal force running out (the last loaded
instant, where the rise counts from, as the batch's last step with a normal force), the foot
leaving the ground's surface (then the flight mode), a touchdown before the apex (no takeoff, as in
the batch) and the apex.

compare() runs the batch on the whole calibration grid and solve_ivp on a random subset of it for a
given wall-time budget, and reports both times per sample and the largest difference in summit
height on the common samples.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from hop_sim.calibrate import ground_from_parameters, run_grid, takeoff_setup_from_parameters
from hop_sim.dynamics import GroundParams, PlantState, accelerations
from hop_sim.takeoff import TakeoffSetup, at_the_bottom, flight_now, simulate_takeoff
from hop_vmc.config import RobotModel, config_path, load_parameters
from hop_vmc.vmc import vmc_step

RTOL, ATOL = 1e-9, 1e-11
PAST_EVENT_S = 1e-12   # a segment restarts this far past its event, so that the event does not fire again


def _state(y: np.ndarray, contact: bool, anchor: float) -> PlantState:
    return PlantState(y[0], y[1], y[2], y[3], y[4], y[5], contact, anchor)


class _Takeoff:
    """The event functions of one takeoff (solve_ivp's `events` take (t, y, *args))."""

    def __init__(self, model: RobotModel, ground: GroundParams) -> None:
        self.model, self.ground = model, ground
        self.l1, self.l2 = model.geometry.l1_m, model.geometry.l2_m

    def rhs(self, t: float, y: np.ndarray, current: np.ndarray, contact: bool, anchor: float) -> np.ndarray:
        zdd, q1dd, q2dd, f_z = accelerations(self.model, self.ground, _state(y, contact, anchor), current)
        return np.array([y[1], zdd, y[4], y[5], q1dd, q2dd, f_z])

    def toe_above_ground(self, t: float, y: np.ndarray, *args: Any) -> float:
        return y[0] - self.l1 * np.cos(y[2]) - self.l2 * np.cos(y[3]) - self.ground.height_m

    def normal_force(self, t: float, y: np.ndarray, *args: Any) -> float:
        """The ground's spring-damper force before it is clipped at zero (dynamics.ground_force_n)."""
        depth = -self.toe_above_ground(t, y)
        toe_rate = y[1] + self.l1 * np.sin(y[2]) * y[4] + self.l2 * np.sin(y[3]) * y[5]
        return self.ground.stiffness_n_per_m * depth - self.ground.damping_ns_per_m * toe_rate

    @staticmethod
    def trunk_velocity(t: float, y: np.ndarray, *args: Any) -> float:
        return y[1]


def takeoff_ivp(model: RobotModel, ground: GroundParams, setup: TakeoffSetup, k: float, h_b: float) -> float:
    """Summit rise [m] of one takeoff (NaN if the leg did not take off)."""
    start, takeoff_gains, flight, applied = at_the_bottom(model, ground, setup, np.array([k]), np.array([h_b]))
    s0 = start.scalar()
    y = np.array([s0.z_m, s0.zd_m_s, s0.q1_rad, s0.q2_rad, s0.qd1_rad_s, s0.qd2_rad_s, 0.0], dtype=float)
    anchor, applied, takeoff = float(s0.anchor_x_m), applied[0], takeoff_gains[0]
    ev = _Takeoff(model, ground)
    unloaded, left, landed, apex = ev.normal_force, ev.toe_above_ground, ev.toe_above_ground, ev.trunk_velocity
    period, t = model.control_period_s, 0.0
    contact, switched, mean_force, z_liftoff = True, False, np.inf, np.nan
    for _ in range(int(np.ceil(setup.max_time_s / period))):
        out = vmc_step(model.geometry, model.actuator, y[2:4], y[4:6], flight if switched else takeoff)
        switched |= bool(flight_now(setup, out.leg.length_m, mean_force))
        t_end, y[6] = t + period, 0.0
        while t < t_end - 1e-15:
            # in contact: the normal force running out (recorded, the integration goes on) and the
            # foot leaving the surface (then the flight mode); in the air: a landing, the apex
            events = [_event(unloaded, -1.0, False), _event(left, 1.0)] if contact else [_event(landed, -1.0),
                                                                                         _event(apex, -1.0)]
            sol = solve_ivp(ev.rhs, (t, t_end), y, method="RK45", rtol=RTOL, atol=ATOL, events=events,
                            args=(applied, contact, anchor))
            if contact and sol.t_events[0].size:   # the last loaded instant so far
                z_liftoff = float(sol.y_events[0][-1][0])
            if sol.status != 1:
                y, t = sol.y[:, -1], t_end
                continue
            hit = 1 if contact else next(i for i, times in enumerate(sol.t_events) if times.size)
            y, t = sol.y_events[hit][0], float(sol.t_events[hit][0]) + PAST_EVENT_S
            if contact:                  # the foot left the surface: in the air
                contact = False
            elif hit == 0:               # landed again before the apex: not a takeoff
                return float("nan")
            else:
                return float(y[0]) - z_liftoff
        mean_force = y[6] / period
        applied = out.current_a
    return float("nan")   # no apex within max_time_s


def _event(fn: Any, direction: float, terminal: bool = True) -> Any:
    """An event of solve_ivp in one direction (terminal: it ends the segment)."""
    def event(t: float, y: np.ndarray, *args: Any) -> float:
        return fn(t, y, *args)
    event.terminal, event.direction = terminal, direction
    return event


def grid_from_config() -> tuple[RobotModel, GroundParams, TakeoffSetup, np.ndarray, np.ndarray]:
    robot = load_parameters(config_path("robot.yaml"))
    cal = load_parameters(config_path("calibration.yaml"), "hop_calibrate")
    model = RobotModel.from_parameters(robot)
    setup = takeoff_setup_from_parameters(robot, cal)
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
