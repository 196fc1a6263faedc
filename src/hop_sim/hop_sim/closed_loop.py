"""The whole control loop offline: plant, VMC and planner in one process, no ROS. Pure numpy.

The same core as the nodes, with the same timing as the ROS graph in lockstep mode: the joints
are sampled every control period, VMC and planner answer that sample, and the current is applied
over the next period (one period of delay). Used by the tests, for tuning, and as a baseline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from hop_vmc.config import RobotModel
from hop_vmc.vmc import vmc_step
from hop_height.planner import PlannerParams, PlannerState, planner_step, sample_from_joints
from hop_sim.dynamics import SCALAR, GroundParams, PlantState, flight_state, step


@dataclass
class Trace:
    t_s: list[float]
    hip_m: list[float]
    contact: list[bool]
    phase: list[str]
    summits: list[tuple[float, float]]   # (t, estimated)
    reports: list[tuple[float, ...]]
    report_t_s: list[float]
    apexes: list[tuple[float, float]]    # (t, true rise above the last liftoff)
    max_current_a: float


def run_closed_loop(plant: RobotModel, controller: RobotModel, params: PlannerParams,
                    ground: GroundParams, duration_s: float, dt_s: float = 1e-4,
                    target_schedule: Sequence[tuple[float, float]] = (),
                    ground_schedule: Sequence[tuple[float, float]] = (),
                    initial_hip_m: float = 0.8, initial_target_m: float = 0.5) -> Trace:
    """Simulate `duration_s` of hopping; schedules are (t_s, value) pairs applied in order."""
    state: PlantState = flight_state(plant, np.array([initial_hip_m]), params.machine.flight_length_m).floats()
    planner = PlannerState(target_m=initial_target_m)
    substeps = max(1, int(round(plant.control_period_s / dt_s)))
    dt = plant.control_period_s / substeps
    targets, grounds = list(target_schedule), list(ground_schedule)
    applied = np.zeros(2)
    trace = Trace([], [], [], [], [], [], [], [], 0.0)
    t, lo_z, apex = 0.0, math.nan, -math.inf
    for _ in range(int(round(duration_s / plant.control_period_s))):
        while targets and targets[0][0] <= t + 1e-9:
            planner = replace(planner, target_m=targets.pop(0)[1])
        while grounds and grounds[0][0] <= t + 1e-9:
            ground = replace(ground, height_m=grounds.pop(0)[1])
        q, qd = state.q_rad, state.qd_rad_s
        x = sample_from_joints(controller.geometry, q, qd, t, float(np.max(np.abs(applied))))
        planner, out = planner_step(params, planner, x)
        if out.summit_m is not None:
            trace.summits.append((t, out.summit_m))
        if out.report is not None:
            trace.reports.append(out.report)
            trace.report_t_s.append(t)
        gains = np.array(planner.gains.as_tuple())
        command = vmc_step(controller.geometry, controller.actuator, q, qd, gains).current_a
        current = (float(applied[0]), float(applied[1]))
        for _ in range(substeps):
            state, info = step(plant, ground, state, current, dt, SCALAR)
            t += dt
            if info.liftoff:
                lo_z, apex = float(state.z_m), -math.inf
            if not state.contact and math.isfinite(lo_z):
                apex = max(apex, float(state.z_m))
            if info.touchdown and math.isfinite(lo_z):
                trace.apexes.append((t, apex - lo_z))
                lo_z = math.nan
        applied = command
        trace.max_current_a = max(trace.max_current_a, float(np.abs(command).max()))
        trace.t_s.append(t)
        trace.hip_m.append(float(state.z_m - ground.height_m))
        trace.contact.append(bool(state.contact))
        trace.phase.append(planner.machine.phase.value)
    return trace


def true_rise_before(trace: Trace, t_s: float) -> float:
    """The true apex rise of the last flight that ended (touchdown) before t_s."""
    earlier = [rise for t, rise in trace.apexes if t <= t_s + 1e-9]
    return earlier[-1] if earlier else math.nan
