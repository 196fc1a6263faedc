"""The offline takeoff (what the height map is made of) against the closed loop it stands for."""

import dataclasses

import numpy as np

from hop_height.contact import ContactParams
from hop_height.height_map import load_height_map
from hop_height.planner_params import planner_params_from_parameters
from hop_sim.calibrate import ground_from_parameters, takeoff_setup_from_parameters
from hop_sim.closed_loop import run_closed_loop, true_rise_before
from hop_sim.dynamics import GroundParams, rest_state_on_ground, step
from hop_sim.takeoff import TakeoffSetup, bottom_penetration_m, simulate_takeoff
from hop_vmc.config import RobotModel, config_path, load_parameters
from hop_vmc.vmc import vmc_step


def test_the_bottom_state_is_in_equilibrium_with_the_flight_vmc(robot_model):
    """At the bottom the foot carries what the flight VMC pushes: the ground's first force is that
    push, not zero (an unloaded contact would let the foot sink and the trunk start with a jolt)."""
    ground, setup = GroundParams(), TakeoffSetup()
    h_b = np.array([0.26, 0.30, 0.34])
    depth = bottom_penetration_m(robot_model, ground, setup, h_b)
    push = setup.flight_k_n_per_m * (setup.flight_length_m - h_b) + robot_model.foot_mass_kg * robot_model.gravity_m_s2
    np.testing.assert_allclose(depth * ground.stiffness_n_per_m, push)
    state = rest_state_on_ground(robot_model, ground, h_b, penetration_m=depth)
    gains = np.broadcast_to([setup.flight_length_m, 0.0, setup.flight_k_n_per_m, setup.flight_c_ns_per_m,
                             setup.angle_k_nm_per_rad, setup.angle_c_nms_per_rad], (3, 6))
    current = vmc_step(robot_model.geometry, robot_model.actuator, state.q_rad, state.qd_rad_s, gains).current_a
    _, info = step(robot_model, ground, state, current, 1e-5)
    np.testing.assert_allclose(info.grf_z_n, push, rtol=0.05)


def test_an_offline_takeoff_gives_the_closed_loops_hop():
    """Each hop of the closed loop (the controller's own plant, correction off) against the offline
    takeoff from the same (k, h_B) that the planner measured: the map is made of the latter."""
    robot = load_parameters(config_path("robot.yaml"))
    cal = load_parameters(config_path("calibration.yaml"), "hop_calibrate")
    model = RobotModel.from_parameters(robot)
    ground = ground_from_parameters(cal)
    params = dataclasses.replace(planner_params_from_parameters(robot, load_height_map()), correction_gain=0.0,
                                 adaptation="relative")
    trace = run_closed_loop(model, model, params, ground, 6.0, target_schedule=[(0.0, 0.5), (3.0, 0.7)],
                            contact=ContactParams(60.0))
    setup = takeoff_setup_from_parameters(robot, cal)
    reports = list(zip(trace.reports, trace.report_t_s))[1:]   # the first hop starts from the drop
    assert len(reports) >= 4
    k = np.array([r[3] for r, _ in reports])
    h_b = np.array([r[4] for r, _ in reports])
    offline = simulate_takeoff(model, ground, setup, k, h_b).rise_m
    true = np.array([true_rise_before(trace, t) for _, t in reports])
    np.testing.assert_allclose(offline, true, atol=0.004)
    assert np.ptp(h_b) > 0.02     # two targets: two different bottoms


def test_the_batch_takeoff_agrees_with_solve_ivp_on_the_same_procedure_within_1_mm():
    """The calibration's batch integrator (25 us semi-implicit Euler on the ground, 0.2 ms velocity
    Verlet in the air: config/calibration.yaml) against scipy's RK45 at rtol 1e-9
    with events (bench/takeoff_ivp.py), both from hop_sim.takeoff's one definition of the procedure
    (start state, flight switch, rise from the last loaded instant): a low, a middle and a stiff
    takeoff of the grid. Before the reference took the procedure from there it was 25 mm off."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("takeoff_ivp", config_path("robot.yaml").parents[1]
                                                  / "bench" / "takeoff_ivp.py")
    ivp = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ivp)
    model, ground, setup, _, _ = ivp.grid_from_config()
    for k, h_b in ((800.0, 0.26), (1500.0, 0.30), (2500.0, 0.35)):
        batch = float(simulate_takeoff(model, ground, setup, np.array([k]), np.array([h_b])).rise_m[0])
        reference = ivp.takeoff_ivp(model, ground, setup, k, h_b)
        assert np.isfinite(batch) and abs(batch - reference) < 1e-3, (k, h_b, batch, reference)
