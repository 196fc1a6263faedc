"""The whole control loop offline: plant, VMC, ground-force estimate and planner in one process,
no ROS. Pure numpy.

The same core as the nodes, with the same timing as the ROS graph in lockstep mode: the joints
are sampled every control period (with the simulator's noise and encoder quantisation), the
joint state's effort is the torque estimated from the applied current through the *controller's*
actuator model (what the driver reports), the VMC answers that sample with the target it has and
the planner's new target counts from the next, and the current is applied over the next period
(one period of delay, `extra_delay_periods` more on request). Used
by the tests (the force estimate on simulated trajectories) and as a fast check of a plant.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from hop_height.contact import ContactParams, ForceEstimate, estimate_step
from hop_height.planner import PlannerOutput, PlannerState, planner_step
from hop_height.planner_params import PlannerParams
from hop_height.sample import current_abs_max_a, sample_from_joints
from hop_height.state_machine import Phase
from hop_sim.dynamics import IN_AIR_CLEARANCE_M, FlightTruth, GroundParams, Sensing, flight_state
from hop_sim.mujoco_plant import MujocoParams, plant_dynamics
from hop_sim.planar import BoomParams
from hop_vmc.actuator import estimated_output_torque_nm
from hop_vmc.config import RobotModel
from hop_vmc.vmc import vmc_step

__all__ = ["Sensing", "Trace", "hops_with_truth", "run_closed_loop", "true_rise_before"]


@dataclass
class Trace:
    t_s: list[float] = field(default_factory=list)
    hip_m: list[float] = field(default_factory=list)        # trunk above the ground
    hip_world_m: list[float] = field(default_factory=list)  # trunk in the world (truth)
    ground_m: list[float] = field(default_factory=list)     # the ground's height (truth)
    q_rad: list[np.ndarray] = field(default_factory=list)   # the joint angles and rates as measured
    qd_rad_s: list[np.ndarray] = field(default_factory=list)
    effort_nm: list[np.ndarray] = field(default_factory=list)   # the joint state's effort, as the driver reports it
    toe_m: list[float] = field(default_factory=list)        # toe above the ground (truth)
    contact: list[bool] = field(default_factory=list)       # the plant's contact flag (truth)
    phase: list[str] = field(default_factory=list)
    force_n: list[float] = field(default_factory=list)      # the estimate's F_z (NaN: off)
    force_raw_n: list[float] = field(default_factory=list)  # unfiltered, for the interval before the sample
    summits: list[tuple[float, float]] = field(default_factory=list)   # (t, estimated)
    reports: list[tuple[float, ...]] = field(default_factory=list)
    report_t_s: list[float] = field(default_factory=list)
    apexes: list[tuple[float, float]] = field(default_factory=list)    # (t touchdown, true rise above the liftoff)
    liftoffs_s: list[float] = field(default_factory=list)              # true liftoff times
    link_scales: list[float] = field(default_factory=list)            # the planner's link scale after each hop
    adaptations: list[tuple[float, ...]] = field(default_factory=list)   # rls (a, b, c), correction ratio, per hop
    touchdowns_in_air: int = 0      # the planner entered touchdown with the toe > IN_AIR_CLEARANCE_M up
    max_current_a: float = 0.0
    x_m: list[float] = field(default_factory=list)          # planar: the trunk's x and forward speed (truth)
    xd_m_s: list[float] = field(default_factory=list)
    slip_steps: int = 0             # planar: plant steps with the foot at the friction cap


class _Plant:
    """The plant on its own clock: `advance` moves it one control period with the currents held,
    noting each true liftoff and each landing's true rise in the trace."""

    def __init__(self, plant: RobotModel, ground: GroundParams, x: tuple, dt_s: float, trace: Trace,
                 mujoco: MujocoParams | None = None, boom: BoomParams | None = None) -> None:
        self.plant, self.x, self.trace, self.t, self.mujoco, self.boom = plant, x, trace, 0.0, mujoco, boom
        self.substeps = max(1, int(round(plant.control_period_s / dt_s)))
        self.dt = plant.control_period_s / self.substeps
        self.truth = FlightTruth()
        self.dyn = None
        self.set_ground(ground)

    def set_ground(self, ground: GroundParams) -> None:
        dyn = plant_dynamics(self.plant, ground, self.dt, self.mujoco, self.dyn, self.boom)
        if self.boom is not None and self.dyn is not None and dyn is not self.dyn:   # MuJoCo's leg stays, its count too
            self.trace.slip_steps += self.dyn.slip_steps
        self.ground, self.dyn = ground, dyn

    def advance(self, current: np.ndarray) -> None:
        i1, i2 = float(current[0]), float(current[1])
        dyn, truth, trace, dt = self.dyn, self.truth, self.trace, self.dt
        x, t = self.x, self.t
        for _ in range(self.substeps):
            x, liftoff, touchdown = dyn.step(x, i1, i2, dt)
            t += dt
            truth.update(t, x[0], x[6], dyn.normal_force_n, liftoff, touchdown)
            if liftoff:
                trace.liftoffs_s.append(truth.liftoff_s)
            if touchdown and math.isfinite(truth.rise_m) and truth.touchdown_s == t:
                trace.apexes.append((t, truth.rise_m))
        self.x, self.t = x, t


def _outputs(trace: Trace, t: float, planner: PlannerState, out: PlannerOutput) -> None:
    """The planner's summit and hop report of this sample, with the link scale and the map's correction."""
    if out.summit_m is not None:
        trace.summits.append((t, out.summit_m))
    if out.report is not None:
        trace.reports.append(out.report)
        trace.report_t_s.append(t)
        trace.link_scales.append(planner.link_scale)
        trace.adaptations.append((planner.rls.a, planner.rls.b, planner.rls.c, planner.correction_ratio))


def _record(trace: Trace, t: float, x: tuple, ground_m: float, q: np.ndarray, qd: np.ndarray, effort: np.ndarray,
            toe_clearance: float, planner: PlannerState, force: float, force_raw: float) -> None:
    """One control period of the trace: the plant's truth and what the controller saw and decided."""
    trace.t_s.append(t)
    trace.hip_m.append(float(x[0] - ground_m))
    trace.hip_world_m.append(float(x[0]))
    trace.ground_m.append(float(ground_m))
    trace.q_rad.append(q)
    trace.qd_rad_s.append(qd)
    trace.effort_nm.append(effort)
    trace.toe_m.append(float(toe_clearance))
    trace.contact.append(bool(x[6]))
    trace.phase.append(planner.machine.phase.value)
    trace.force_n.append(force)
    trace.force_raw_n.append(force_raw)
    if len(x) >= 10:   # on the boom
        trace.x_m.append(float(x[8]))
        trace.xd_m_s.append(float(x[9]))


def _scheduled(planner: PlannerState, leg: _Plant, t: float, targets: list, speeds: list,
               grounds: list) -> PlannerState:
    """The schedules' changes due at t (each list of (t_s, value), consumed): the planner's targets,
    the plant's ground."""
    while targets and targets[0][0] <= t + 1e-9:
        planner = replace(planner, target_m=targets.pop(0)[1])
    while speeds and speeds[0][0] <= t + 1e-9:
        planner = replace(planner, stride=planner.stride._replace(target_m_s=speeds.pop(0)[1]))
    while grounds and grounds[0][0] <= t + 1e-9:
        leg.set_ground(replace(leg.ground, height_m=grounds.pop(0)[1]))
    return planner


def run_closed_loop(plant: RobotModel, controller: RobotModel, params: PlannerParams,
                    ground: GroundParams, duration_s: float, dt_s: float = 1e-4,
                    target_schedule: Sequence[tuple[float, float]] = (),
                    ground_schedule: Sequence[tuple[float, float]] = (),
                    initial_hip_m: float = 0.8, initial_target_m: float = 0.5,
                    contact: ContactParams | None = None, sensing: Sensing = Sensing(),
                    extra_delay_periods: int = 0, stalls: Sequence[tuple[float, float]] = (),
                    mujoco: MujocoParams | None = None, boom: BoomParams | None = None,
                    speed_schedule: Sequence[tuple[float, float]] = ()) -> Trace:
    """Simulate `duration_s` of hopping; schedules are (t_s, value) pairs applied in order.
    `stalls`: (start [s], length [s]) windows in which the controller gets no sample (a stalled
    loop): the plant goes on with the last set point held, as a drive holds it.
    `contact` None: the kinematic touchdown and liftoff rules (robot.yaml contact.estimate false).
    `mujoco`: the plant is MuJoCo's leg (hop_sim.mujoco_plant) instead of hop_sim.dynamics'.
    `boom`: the trunk on a planar boom (hop_sim.planar), `speed_schedule` its speed targets [m/s]."""
    s0 = flight_state(plant, np.array([initial_hip_m]), params.machine.flight_length_m).floats()
    trace = Trace()
    x0 = (s0.z_m, s0.zd_m_s, s0.q1_rad, s0.q2_rad, s0.qd1_rad_s, s0.qd2_rad_s, s0.contact, s0.anchor_x_m)
    leg = _Plant(plant, ground, x0 + ((0.0, 0.0) if boom is not None else ()), dt_s, trace, mujoco, boom)
    rng = np.random.default_rng(sensing.seed)
    planner = PlannerState(target_m=initial_target_m)
    estimate = ForceEstimate()
    targets, grounds, speeds = list(target_schedule), list(ground_schedule), list(speed_schedule)
    pipe: deque[np.ndarray] = deque(np.zeros(2) for _ in range(1 + extra_delay_periods))
    l1, l2 = plant.geometry.l1_m, plant.geometry.l2_m
    for _ in range(int(round(duration_s / plant.control_period_s))):
        t = leg.t
        if any(t0 <= t + 1e-9 < t0 + length for t0, length in stalls):
            leg.advance(pipe[0])   # no sample, no new set point: the drives hold the last one
            continue
        planner = _scheduled(planner, leg, t, targets, speeds, grounds)
        x, ground, applied = leg.x, leg.ground, pipe[0]
        q, qd = sensing.measure(rng, np.array([x[2], x[3]]), np.array([x[4], x[5]]))
        effort = estimated_output_torque_nm(controller.actuator, applied, qd)
        force = force_raw = links_raw = math.nan
        if contact is not None:
            estimate = estimate_step(controller, contact, estimate, t, q, qd, effort, planner.link_scale)
            force = estimate.fz_n if estimate.valid else math.nan
            force_raw, links_raw = estimate.fz_raw_n, estimate.fz_links_raw_n
        sample = sample_from_joints(controller.geometry, q, qd, t, current_abs_max_a(controller.actuator, effort, qd),
                                    force, force_raw, links_raw)
        before = planner.machine.phase
        # the VMC answers the joint state with the target it has, the planner's answer to the same
        # state reaches it for the next one (as in the ROS graph: the VMC beside the sim or the
        # driver, the planner after it)
        gains = np.array((planner.gains or params.flight_gains).as_tuple())
        planner, out = planner_step(params, planner, sample)
        toe_clearance = x[0] - l1 * math.cos(x[2]) - l2 * math.cos(x[3]) - ground.height_m
        if planner.machine.phase is Phase.TOUCHDOWN and before is Phase.FLIGHT and toe_clearance > IN_AIR_CLEARANCE_M:
            trace.touchdowns_in_air += 1
        _outputs(trace, t, planner, out)
        command = vmc_step(controller.geometry, controller.actuator, q, qd, gains).current_a
        _record(trace, t, x, ground.height_m, q, qd, effort, toe_clearance, planner, force, force_raw)
        leg.advance(applied)
        pipe.popleft()
        pipe.append(command)
        trace.max_current_a = max(trace.max_current_a, float(np.abs(command).max()))
    if boom is not None:
        trace.slip_steps += leg.dyn.slip_steps
    return trace


def hops_with_truth(trace: Trace) -> list[tuple[dict[str, float], float, float]]:
    """Per hop report (labelled): the report, the true mean forward speed over the hop (the
    trunk's from the last landing to this one; NaN on the rail) and the true rise of its flight."""
    from hop_height.report import HOP_REPORT_FIELDS

    t, xd = np.array(trace.t_s), np.array(trace.xd_m_s)
    out, last = [], 0.0
    for report, t_report in zip(trace.reports, trace.report_t_s):
        h = dict(zip(HOP_REPORT_FIELDS, report))
        inside = (t[:len(xd)] >= last) & (t[:len(xd)] < h["t_landing_s"])
        out.append((h, float(xd[inside].mean()) if inside.any() else math.nan, true_rise_before(trace, t_report)))
        last = h["t_landing_s"]
    return out


def true_rise_before(trace: Trace, t_s: float) -> float:
    """The true apex rise of the last flight that ended (touchdown) before t_s."""
    earlier = [rise for t, rise in trace.apexes if t <= t_s + 1e-9]
    return earlier[-1] if earlier else math.nan
