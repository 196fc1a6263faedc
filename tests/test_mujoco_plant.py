"""MuJoCo's leg as a plant (hop_sim.mujoco_plant, sim.engine mujoco): its truth against a ballistic
flight of the free trunk (with and without Coulomb rail friction), the whole control loop on it in
the core (no ROS), the floor moved under a leg that keeps its state, and bad parameters refused.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("mujoco")

from hop_height.contact import ContactParams  # noqa: E402
from hop_height.height_map import load_height_map  # noqa: E402
from hop_height.planner_params import planner_params_from_parameters  # noqa: E402
from hop_height.report import HOP_REPORT_FIELDS  # noqa: E402
from hop_sim.closed_loop import hops_with_truth, run_closed_loop, true_rise_before  # noqa: E402
from hop_sim.dynamics import FlightTruth, GroundParams, flight_state  # noqa: E402
from hop_sim.mujoco_plant import MujocoDynamics, MujocoParams, plant_dynamics  # noqa: E402
from hop_sim.node import SimParams, boom_from_values, sim_defaults  # noqa: E402
from hop_vmc.config import config_path, load_parameters  # noqa: E402

DT_S = 1e-4


def _throw(model, v0_m_s: float):
    """The leg standing with its ball on the ground, thrown up at v0 with the joints at rest and no
    current: the trunk's steps until the touchdown, and the truth of that flight."""
    dyn = MujocoDynamics(model, GroundParams(), MujocoParams(), DT_S)
    s = flight_state(model, np.array([0.5]), 0.5, v0_m_s).floats()
    x = (s.z_m, s.zd_m_s, s.q1_rad, s.q2_rad, 0.0, 0.0, True, 0.0)
    truth, t, zs = FlightTruth(), 0.0, []
    for _ in range(int(2.0 / DT_S)):
        x, liftoff, touchdown = dyn.step(x, 0.0, 0.0, DT_S)
        t += DT_S
        truth.update(t, x[0], x[6], dyn.normal_force_n, liftoff, touchdown)
        zs.append((t, x[0]))
        if touchdown:
            break
    return truth, np.array(zs), dyn


@pytest.mark.parametrize("rail_friction_n", [0.0, 6.2])
def test_the_truth_of_a_thrown_leg_is_its_ballistic_flight(rigid_model, rail_friction_n):
    """Up at g + f/M, down at g - f/M (M the whole leg: it moves as one body): the truth's rise and
    flight time are those of the arc; without friction the trajectory is the parabola itself."""
    model = replace(rigid_model, rail_friction_n=rail_friction_n)
    v0 = 2.5
    truth, zs, dyn = _throw(model, v0)
    g, a = model.gravity_m_s2, rail_friction_n / model.total_mass_kg
    rise = v0 ** 2 / (2.0 * (g + a))
    # the trunk lands where the trajectory says (with friction the links float a little in the
    # trunk's frame, so the leg lands a few millimetres shorter): down from the apex to there
    drop = 0.5 - zs[-1, 1]
    flight = v0 / (g + a) + math.sqrt(2.0 * (rise + drop) / (g - a))
    print(f"f {rail_friction_n} N: rise {truth.rise_m:.5f} m (arc {rise:.5f}), flight "
          f"{truth.touchdown_s - truth.liftoff_s:.4f} s (arc {flight:.4f}), drop {drop * 1e3:.2f} mm, loop "
          f"{dyn.loop_error_m() * 1e6:.1f} um")
    assert truth.rise_m == pytest.approx(rise, abs=1e-3)
    assert truth.touchdown_s - truth.liftoff_s == pytest.approx(flight, abs=1e-3)
    assert truth.rise_m == pytest.approx(zs[:, 1].max() - 0.5, abs=5e-4)   # from where it left, to its apex
    if rail_friction_n == 0.0:   # the parabola as semi-implicit Euler (implicitfast) steps it: g dt t / 2 lower
        t = zs[:, 0]
        parabola = 0.5 + v0 * t - 0.5 * g * t ** 2 - 0.5 * g * DT_S * t
        assert np.abs(zs[:, 1] - parabola).max() < 1e-6
    assert dyn.loop_error_m() < 1e-4


@pytest.fixture(scope="module")
def loop_setup():
    robot = load_parameters(config_path("robot.yaml"))
    from hop_vmc.config import RobotModel

    return RobotModel.from_parameters(robot), planner_params_from_parameters(robot, load_height_map())


def test_the_control_loop_hops_on_mujocos_leg(loop_setup):
    """The unchanged controller (robot.yaml's model and map) on MuJoCo's leg, its own contact and a
    ball foot: hops near the target, no touchdown declared in the air, no fall."""
    model, params = loop_setup
    trace = run_closed_loop(model, model, params, GroundParams(), 7.0, contact=ContactParams(), mujoco=MujocoParams(),
                            target_schedule=[(0.0, 0.45)], initial_target_m=0.45)
    hops = [(dict(zip(HOP_REPORT_FIELDS, r)), t) for r, t in zip(trace.reports, trace.report_t_s)]
    true = [true_rise_before(trace, t) for _, t in hops]
    print("estimated", [round(h["measured_m"], 4) for h, _ in hops], "true", [round(v, 4) for v in true])
    assert len(hops) >= 6 and trace.touchdowns_in_air == 0
    assert min(trace.hip_m) > 0.3
    assert all(abs(v - 0.45) < 0.03 for v in true[2:]), true
    assert all(abs(h["measured_m"] - v) < 0.02 for (h, _), v in zip(hops[1:], true[1:]))


def test_the_floor_moves_under_a_leg_that_keeps_its_state(rigid_model):
    dyn = plant_dynamics(rigid_model, GroundParams(), DT_S, MujocoParams())
    s = flight_state(rigid_model, np.array([0.8]), 0.5).floats()
    x = (s.z_m, s.zd_m_s, s.q1_rad, s.q2_rad, 0.0, 0.0, False, 0.0)
    x, _, _ = dyn.step(x, 0.0, 0.0, DT_S)
    moved = plant_dynamics(rigid_model, GroundParams(height_m=0.302), DT_S, MujocoParams(), dyn)
    assert moved is dyn
    assert dyn.m.geom_pos[dyn.m.geom("floor").id][2] == pytest.approx(0.302 - MujocoParams().foot_radius_m)
    x2, _, touchdown = dyn.step(x, 0.0, 0.0, DT_S)
    assert abs(x2[0] - x[0]) < 1e-5 and touchdown   # the same leg, its ball (centre at 0.30 m) now in the floor


def test_bad_engine_or_contact_is_refused():
    values = {**sim_defaults(), "sim.engine": "bullet"}
    with pytest.raises(ValueError, match="sim.engine"):
        SimParams.from_values(values)
    assert SimParams.from_values({**sim_defaults(), "sim.engine": "mujoco"}).mujoco == MujocoParams()
    with pytest.raises(ValueError, match="solimp"):
        MujocoParams(contact_solimp=(0.99, 0.9, 0.001))
    with pytest.raises(ValueError):
        MujocoParams(foot_radius_m=0.0)


def test_on_mujocos_boom_the_leg_hops_at_a_commanded_speed(loop_setup):
    """MuJoCo's leg with a slide joint in x (hop_sim/planar.py's boom), the planner with
    forward.enabled: in place, then 0.5 m/s. From the 6th hop whose stance came after the change
    the measured and the true speed within 0.1 m/s (the issue's MuJoCo tolerance), the true summit
    within 3 cm from the 4th; no fall, no touchdown in the air."""
    from hop_height.planner_params import planner_params_from_parameters as from_parameters

    model, _ = loop_setup
    # the robot described as MuJoCo's leg is: its ball foot (the flight's speed counts its rolling)
    robot = {**load_parameters(config_path("robot.yaml")), "forward.enabled": True,
             "forward.foot_radius_m": MujocoParams().foot_radius_m}
    params = from_parameters(robot, load_height_map())
    boom = boom_from_values({**sim_defaults(), "sim.planar": True})   # sim.yaml's boom
    trace = run_closed_loop(model, model, params, GroundParams(friction_coefficient=0.8), 16.0, contact=ContactParams(),
                            mujoco=MujocoParams(), boom=boom, target_schedule=[(0.0, 0.45)], initial_target_m=0.45,
                            speed_schedule=[(0.0, 0.0), (4.0, 0.5)])
    hops = [hop for hop in hops_with_truth(trace) if hop[0]["t_bottom_s"] > 4.0]   # its stance after the change
    for h, v, rise in hops:
        print(f"{h['t_landing_s']:6.2f} measured {h['speed_measured_m_s']:+.3f} true {v:+.3f} rise {rise:.3f}")
    print(f"slipping steps {trace.slip_steps}")
    assert trace.touchdowns_in_air == 0 and min(trace.hip_m) > 0.25 and len(hops) >= 10
    assert all(abs(h["speed_measured_m_s"] - 0.5) < 0.1 and abs(v - 0.5) < 0.1 for h, v, _ in hops[5:])
    assert all(abs(rise - 0.45) < 0.03 for _, _, rise in hops[3:])
