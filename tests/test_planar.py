"""The leg on a planarizing boom (hop_sim.planar): energy and horizontal momentum kept in a lossless
flight, the rail's dynamics (hop_sim.dynamics.ScalarDynamics) when x is held, an impact that stops
the toe in x and z, a foot that slips when the friction cone is too narrow, bad boom parameters.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from hop_sim.dynamics import GroundParams, ScalarDynamics, flight_state, lossless
from hop_sim.planar import BoomParams, PlanarDynamics

BOOM = BoomParams(mass_kg=0.8, friction_n=0.0, friction_velocity_eps_m_s=0.01)


def _flight(model, z_m: float = 1.0, qd=(3.0, -5.0), xd_m_s: float = 0.7, zd_m_s: float = 1.0) -> tuple:
    s = flight_state(model, [z_m], 0.5, zd_m_s).floats()
    return (s.z_m, s.zd_m_s, s.q1_rad, s.q2_rad, qd[0], qd[1], False, 0.0, 0.0, xd_m_s)


def test_a_lossless_flight_keeps_energy_and_horizontal_momentum(rigid_model):
    """No current, no friction, the leg swinging: energy and dT/dX_d stay (semi-implicit Euler at
    10 us, first order: to 1e-4 and 1e-5 relative over 0.3 s; the trunk moves forward)."""
    model = lossless(rigid_model)
    dyn = PlanarDynamics(model, GroundParams(height_m=-10.0), BOOM)
    s = _flight(model)
    e0, p0 = dyn.energy_j(s), dyn.momentum_x(s)
    for _ in range(30000):
        s, liftoff, touchdown = dyn.step(s, 0.0, 0.0, 1e-5)
        assert not (liftoff or touchdown)
    print(f"energy {e0:.6f} -> {dyn.energy_j(s):.6f} J, momentum {p0:.9f} -> {dyn.momentum_x(s):.9f}, x {s[8]:.4f} m")
    assert dyn.energy_j(s) == pytest.approx(e0, rel=1e-4)
    assert dyn.momentum_x(s) == pytest.approx(p0, rel=1e-5)
    assert s[8] > 0.1   # it moved forward


def test_with_x_held_it_is_the_rails_dynamics(rigid_model):
    """An x mass without bound is the rail: z and the joints step as ScalarDynamics steps them,
    through a touchdown and a stance under current."""
    ground = GroundParams(height_m=0.0)
    rail, planar = ScalarDynamics(rigid_model, ground), PlanarDynamics(rigid_model, ground, BOOM)
    planar.m_x, planar.m_z = 1e15, rail.a
    s = _flight(rigid_model, z_m=0.51, qd=(0.5, -0.5), xd_m_s=0.0, zd_m_s=-1.0)
    r, events = s[:8], []
    for i in range(6000):
        current = (4.0, -4.0) if i > 3000 else (0.0, 0.0)
        r, lo_r, td_r = rail.step(r, *current, 1e-5)
        s, lo_s, td_s = planar.step(s, *current, 1e-5)
        assert (lo_r, td_r) == (lo_s, td_s)
        events += ["touchdown"] * td_s + ["liftoff"] * lo_s
    assert events == ["touchdown", "liftoff"]   # the current pulls the foot off again
    assert max(abs(a - b) for a, b in zip(r[:6], s[:6])) < 1e-9
    assert abs(s[8]) < 1e-9


def test_the_impact_stops_the_toe(rigid_model):
    ground = GroundParams(height_m=0.0)
    dyn = PlanarDynamics(rigid_model, ground, BOOM)
    s = _flight(rigid_model, z_m=0.502, qd=(1.0, 2.0), xd_m_s=0.8, zd_m_s=-1.5)
    for _ in range(2000):
        s, _, touchdown = dyn.step(s, 0.0, 0.0, 1e-5)
        if touchdown:
            break
    assert touchdown
    z, zd, q1, q2, qd1, qd2, _, anchor, x, xd = s
    l1, l2 = rigid_model.geometry.l1_m, rigid_model.geometry.l2_m
    toe_xd = xd + l1 * math.cos(q1) * qd1 + l2 * math.cos(q2) * qd2
    toe_zd = zd + l1 * math.sin(q1) * qd1 + l2 * math.sin(q2) * qd2
    assert abs(toe_xd) < 1e-9 and abs(toe_zd) < 1e-9
    assert anchor == pytest.approx(x + l1 * math.sin(q1) + l2 * math.sin(q2))
    assert xd > 0.0   # the trunk goes on over the foot


@pytest.mark.parametrize("mu, slips", [(0.05, True), (0.8, False)])
def test_a_foot_slips_when_the_friction_cone_is_narrow(rigid_model, mu, slips):
    """Landing at 1 m/s with the leg straight down: the stance's horizontal force, above 0.05 F_z,
    below 0.8 F_z."""
    ground = GroundParams(height_m=0.0, friction_coefficient=mu)
    dyn = PlanarDynamics(rigid_model, ground, BOOM)
    s = _flight(rigid_model, z_m=0.52, qd=(0.0, 0.0), xd_m_s=1.0, zd_m_s=-1.0)
    for _ in range(20000):
        s, liftoff, _ = dyn.step(s, 8.0, -8.0, 1e-5)
        if liftoff:
            break
    print(f"mu {mu}: {dyn.slip_steps} slipping steps")
    assert (dyn.slip_steps > 0) == slips


def test_bad_boom_parameters_are_refused():
    with pytest.raises(ValueError, match="mass_kg"):
        BoomParams(mass_kg=-1.0, friction_n=0.0, friction_velocity_eps_m_s=0.01)
    with pytest.raises(ValueError, match="friction_n"):
        BoomParams(mass_kg=1.0, friction_n=math.nan, friction_velocity_eps_m_s=0.01)
    with pytest.raises(ValueError, match="eps"):
        replace(BOOM, friction_velocity_eps_m_s=0.0)


@pytest.fixture(scope="module")
def boom_run():
    """The planner with forward.enabled on the boom, in the core's closed loop, 20 s: hopping in
    place, then 0.5 m/s from 4 s: (robot.yaml's flat parameters with it, the model, the trace)."""
    from hop_height.contact import ContactParams
    from hop_height.height_map import load_height_map
    from hop_height.planner_params import planner_params_from_parameters
    from hop_sim.closed_loop import run_closed_loop
    from hop_sim.node import boom_from_values, sim_defaults
    from hop_vmc.config import RobotModel, config_path, load_parameters

    robot = {**load_parameters(config_path("robot.yaml")), "forward.enabled": True}
    model = RobotModel.from_parameters(robot)
    params = planner_params_from_parameters(robot, load_height_map())
    boom = boom_from_values({**sim_defaults(), "sim.planar": True})   # sim.yaml's boom
    trace = run_closed_loop(model, model, params, GroundParams(friction_coefficient=0.8), 20.0, contact=ContactParams(),
                            target_schedule=[(0.0, 0.45)], initial_target_m=0.45, boom=boom,
                            speed_schedule=[(0.0, 0.0), (4.0, 0.5)])
    return robot, model, trace


def test_the_leg_on_the_boom_hops_at_a_commanded_speed(boom_run):
    """The planner with forward.enabled (hop_height/forward.py) on the boom, in the core's closed
    loop: hopping in place, then 0.5 m/s. From the 6th hop after the change the measured speed
    (report) within 0.06 m/s of the target and the true mean speed over each hop within 0.08; the
    true summit within 2 cm of its 0.45 m target from the 3rd hop, but for the three after the change
    (the first at the new speed rose 7.5 cm short: the stance that speeds the hip up takes it from
    the height); no fall, no touchdown in the air."""
    from hop_sim.closed_loop import hops_with_truth

    _, _, trace = boom_run
    hops = hops_with_truth(trace)
    fast = [hop for hop in hops if hop[0]["speed_target_m_s"] == 0.5]
    for h, true_speed, rise in hops:
        print(f"{h['t_landing_s']:6.2f} target {h['speed_target_m_s']:+.2f} measured {h['speed_measured_m_s']:+.3f} "
              f"true {true_speed:+.3f} angle {h['touchdown_angle_rad']:+.3f} rise {rise:.3f}")
    print(f"slipping steps {trace.slip_steps}")
    assert trace.touchdowns_in_air == 0 and min(trace.hip_m) > 0.25
    assert len(fast) >= 12
    assert all(abs(h["speed_measured_m_s"] - 0.5) < 0.06 for h, _, _ in fast[5:])
    assert all(abs(v - 0.5) < 0.08 for _, v, _ in fast[5:])
    slow = [hop for hop in hops if hop[0]["speed_target_m_s"] == 0.0]
    assert all(abs(rise - 0.45) < 0.02 for _, _, rise in slow[2:] + fast[3:])


def test_the_picture_follows_the_trunk_along_x(boom_run):
    """leg_view's tracker on the boom (ViewParams.planar, from forward.enabled): the hip's x from
    the joints alone (the standing toe's anchor, the centre of mass in the flight) follows the true x
    within 15 % of the distance travelled (dead reckoning: it drifts); on the rail it stays 0."""
    import numpy as np

    from hop_height.leg_view import STANCE_PHASES, track, view_params

    robot, model, trace = boom_run
    stance = np.array([p in STANCE_PHASES for p in trace.phase])
    args = (model, np.array(trace.t_s), np.array(trace.q_rad), np.array(trace.qd_rad_s), stance)
    hip, _, x = track(view_params(robot, model), *args)
    true_x = np.array(trace.x_m)
    travel = true_x[-1] - true_x[0]
    print(f"travel {travel:.3f} m, x estimate off by {np.abs(x - true_x).max():.3f} m at most")
    assert travel > 5.0 and np.abs(x - true_x).max() < 0.15 * travel
    assert np.abs(hip - np.array(trace.hip_world_m))[len(hip) // 4:].max() < 0.05
    _, _, rail_x = track(view_params({**robot, "forward.enabled": False}, model), *args)
    assert not rail_x.any()
