"""The toe force estimate (hop_height/contact.py) on trajectories of the rigid-body leg: near zero in
flight while the links swing, the true ground force in stance, and up within a sample of touchdown."""

from __future__ import annotations

from dataclasses import astuple

import numpy as np
import pytest

from hop_height.contact import ContactParams, ForceEstimate, estimate_step, toe_force_residual_n
from hop_sim.dynamics import SCALAR, GroundParams, ScalarDynamics, accelerations, flight_state
from hop_vmc.actuator import estimated_output_torque_nm
from hop_vmc.vmc import vmc_step

DT_S = 0.002
SUBSTEPS = 20


def test_the_residual_gives_back_the_force_that_moved_the_leg(rigid_model):
    """With the true joint accelerations, the residual returns the ground force of the model."""
    ground = GroundParams(height_m=0.0)
    state = flight_state(rigid_model, np.array([0.499]), 0.5).floats()
    state = type(state)(*astuple(state)[:6], True, 0.01)
    current = (8.0, -6.0)
    zdd, q1dd, q2dd, fz = accelerations(rigid_model, ground, state, current, xp=SCALAR)
    tau = estimated_output_torque_nm(rigid_model.actuator, np.array(current), np.array([state.qd1_rad_s,
                                                                                        state.qd2_rad_s]))
    zdd_est, fx, fz_est = toe_force_residual_n(rigid_model, np.array([state.q1_rad, state.q2_rad]),
                                               np.array([state.qd1_rad_s, state.qd2_rad_s]), np.array([q1dd, q2dd]),
                                               tau)
    assert fz > 10.0
    assert fz_est == pytest.approx(fz, rel=1e-9) and zdd_est == pytest.approx(zdd, rel=1e-9)


def test_flight_swing_reads_no_force_and_touchdown_reads_it_at_once(rigid_model):
    """A drop with the flight VMC: the leg's swing (links with inertia) gives a small estimate in the
    air; the first sample after the impact is far above the touchdown threshold."""
    ground = GroundParams(height_m=0.0)
    sim = ScalarDynamics(rigid_model, ground)
    x = astuple(flight_state(rigid_model, np.array([0.62]), 0.46).floats())   # released off its rest length
    gains = np.array([0.5, 0.0, 1000.0, 30.0, 100.0, 4.0])
    est, params = ForceEstimate(), ContactParams()
    applied = np.zeros(2)
    in_air, at_impact = [], None
    for k in range(400):
        q, qd = np.array(x[2:4]), np.array(x[4:6])
        tau = estimated_output_torque_nm(rigid_model.actuator, applied, qd)
        est = estimate_step(rigid_model, params, est, k * DT_S, q, qd, tau)
        if x[6] and at_impact is None:
            at_impact = est.fz_n
        elif not x[6] and k > 2:
            in_air.append(abs(est.fz_n))
        if at_impact is not None and k > 200:
            break
        applied = np.asarray(vmc_step(rigid_model.geometry, rigid_model.actuator, q, qd, gains).current_a)
        for _ in range(SUBSTEPS):
            x, _, _ = sim.step(x, float(applied[0]), float(applied[1]), DT_S / SUBSTEPS)
    print(f"in the air: |F_z| <= {max(in_air):.1f} N; first sample in contact: {at_impact:.0f} N")
    assert len(in_air) > 20 and max(in_air) < 20.0   # half the touchdown threshold (40 N)
    assert at_impact is not None and at_impact > 100.0


@pytest.fixture(scope="module")
def loop_setup(rigid_model):
    from hop_height.height_map import load_height_map
    from hop_height.planner_params import planner_params_from_parameters
    from hop_sim.calibrate import ground_from_parameters
    from hop_vmc.config import RobotModel, config_path, load_parameters

    sim = load_parameters(config_path("sim.yaml"))
    params = planner_params_from_parameters(load_parameters(config_path("robot.yaml")), load_height_map())
    return RobotModel.from_parameters(sim), rigid_model, params, ground_from_parameters(sim)


def test_in_the_closed_loop_contact_is_declared_where_it_happens(loop_setup):
    """sim.yaml's plant (heavier, more friction than the model) hopping at 0.6 m under the whole
    controller (closed_loop.py, the nodes' core and timing): no touchdown declared in the air, each
    landing dated within 0.2 ms of the true touchdown, each liftoff within 2.5 ms of the physical
    one, and the summit estimate within 1 cm of the true rise."""
    from hop_sim.closed_loop import run_closed_loop, true_rise_before

    plant, controller, params, ground = loop_setup
    trace = run_closed_loop(plant, controller, params, ground, 7.0, target_schedule=[(0.0, 0.6)],
                            contact=ContactParams(60.0))
    assert trace.touchdowns_in_air == 0
    assert len(trace.reports) >= 5
    # the estimate with the toe in the air (joint friction the controller's model lacks): below
    # the liftoff threshold, or liftoff would come late and touchdown early
    raw = np.array(trace.force_raw_n)
    airborne = np.array(trace.toe_m) > 0.001
    in_air_n = float(np.nanmax(np.abs(raw[airborne][5:])))
    print(f"unfiltered F_z with the toe in the air: |F_z| <= {in_air_n:.1f} N "
          f"(liftoff threshold {params.machine.liftoff_force_n:.0f} N)")
    assert in_air_n < params.machine.liftoff_force_n
    touchdowns = np.array([t for t, _ in trace.apexes])
    liftoffs = np.array(trace.liftoffs_s)
    for report, t_report in zip(trace.reports, trace.report_t_s):
        t_liftoff, t_landing, measured = report[7], report[8], report[2]
        assert np.min(np.abs(touchdowns - t_landing)) < 2e-4
        assert np.min(np.abs(liftoffs - t_liftoff)) < 2.5e-3
        assert measured == pytest.approx(true_rise_before(trace, t_report), abs=0.01)


@pytest.mark.parametrize("case", ["velocity noise", "command delay"])
def test_in_the_closed_loop_the_liftoff_holds_through_noise_and_delay(loop_setup, case):
    """The same hopping with 0.05 rad/s of velocity noise and 0.0005 rad of angle noise (the
    differentiated rate scatters the force estimate by ~6 N per sample), or with one more period
    before the flight current reaches the motors (the stance then ends later than the decision, or
    the force runs out first): each liftoff within two periods of the physical one (sim.yaml's
    joint friction, which the model lacks, reads as force, so the force runs out late) and each
    summit estimate within 12 mm of the true rise (1 cm until the offline loop had the graph's
    timing, where the planner's new target reaches the VMC a period later: with the noise, seeds 3-5
    then err by up to 10.5 mm with either estimator, the trunk's arc or the COM's)."""
    from hop_sim.closed_loop import Sensing, run_closed_loop, true_rise_before

    plant, controller, params, ground = loop_setup
    extra = ({"sensing": Sensing(angle_noise_rad=0.0005, velocity_noise_rad_s=0.05, seed=3)}
             if case == "velocity noise" else {"extra_delay_periods": 1})
    trace = run_closed_loop(plant, controller, params, ground, 7.0, target_schedule=[(0.0, 0.6)],
                            contact=ContactParams(60.0), **extra)
    assert trace.touchdowns_in_air == 0
    assert len(trace.reports) >= 5
    liftoffs = np.array(trace.liftoffs_s)
    lags = [float(np.min(np.abs(liftoffs - report[7]))) for report in trace.reports]
    errors = [report[2] - true_rise_before(trace, t) for report, t in zip(trace.reports, trace.report_t_s)]
    print(f"{case}: liftoff off by [ms]", np.round(np.array(lags) * 1e3, 2), "estimate - true [mm]",
          np.round(np.array(errors) * 1e3, 1))
    assert max(lags) < 2 * DT_S
    assert max(abs(e) for e in errors) < 0.012


def test_the_leg_length_rule_declares_touchdown_in_the_air_on_the_same_plant(loop_setup):
    """What the force estimate replaces: the paper's kinematic rule (contact.estimate false) on the
    leg with link inertia fires while the foot is still in the air."""
    from hop_sim.closed_loop import run_closed_loop

    plant, controller, params, ground = loop_setup
    trace = run_closed_loop(plant, controller, params, ground, 7.0, target_schedule=[(0.0, 0.6)], contact=None)
    assert trace.touchdowns_in_air > 0


def test_a_stretched_leg_gives_no_estimate_and_no_exception(rigid_model):
    """q1 = q2 (a driver's first joint state before its drives report, or a leg pulled straight):
    the equations are singular; the estimate says so (NaN, not valid) and the next sample goes on."""
    params = ContactParams(60.0)
    est = estimate_step(rigid_model, params, ForceEstimate(), 0.0, np.zeros(2), np.zeros(2), np.zeros(2))
    est = estimate_step(rigid_model, params, est, 0.002, np.zeros(2), np.zeros(2), np.zeros(2))
    assert not est.valid and np.isnan(est.fz_raw_n)
    assert np.isnan(toe_force_residual_n(rigid_model, np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2))[2])
    q = np.array([0.7754, -0.7754])
    est = estimate_step(rigid_model, params, est, 0.004, q, np.zeros(2), np.zeros(2))
    est = estimate_step(rigid_model, params, est, 0.006, q, np.zeros(2), np.zeros(2))
    assert est.valid and np.isfinite(est.fz_n)


def test_the_link_scale_blends_the_massless_and_the_modelled_links(rigid_model):
    """estimate_step at link scale 1 is robot.yaml's residual, at 0 the massless links' (trunk, foot
    and rotors kept), and in between their blend; the links' part it reports is the difference."""
    from dataclasses import replace

    from hop_vmc.config import LinkParams

    massless = replace(rigid_model, links=replace(rigid_model.links, **{
        n: 0.0 for n in LinkParams.__dataclass_fields__ if n.endswith("_kg") or n.endswith("_kgm2")}))
    assert rigid_model.without_links.mass_terms() == massless.mass_terms()
    assert rigid_model.without_links.links.shank_com_m == rigid_model.links.shank_com_m
    q0, q1 = np.array([0.9, -0.5]), np.array([0.91, -0.52])
    qd0, qd1 = np.array([3.0, -4.0]), np.array([3.5, -5.0])
    tau = np.array([20.0, -15.0])
    params = ContactParams(60.0)

    def raw(model, scale=1.0):
        est = estimate_step(model, params, ForceEstimate(), 0.0, q0, qd0, tau, scale)
        return estimate_step(model, params, est, DT_S, q1, qd1, tau, scale)

    f1, f0 = raw(rigid_model).fz_raw_n, raw(massless).fz_raw_n
    assert f1 != pytest.approx(f0, abs=1.0)
    assert raw(rigid_model, 0.0).fz_raw_n == pytest.approx(f0, abs=1e-9)
    assert raw(rigid_model, 0.4).fz_raw_n == pytest.approx(f0 + 0.4 * (f1 - f0), abs=1e-9)
    assert raw(rigid_model, 0.4).fz_links_raw_n == pytest.approx(f1 - f0, abs=1e-9)
    assert not raw(rigid_model, float("nan")).valid


@pytest.mark.parametrize("factor", [0.0, 1.0, 1.5])
def test_in_the_closed_loop_the_flights_teach_the_link_scale(loop_setup, factor):
    """The nominal plant with its links' masses and inertias times 0, 1 and 1.5 against the
    controller's robot.yaml: after 6 s of hopping the planner's link scale (learnt from the
    flights, where the estimate must read zero) is within 0.15 of the factor."""
    from dataclasses import replace

    from hop_sim.closed_loop import run_closed_loop

    _, controller, params, ground = loop_setup
    assert params.link_scale_identify        # robot.yaml turns it on
    plant = replace(controller, links=controller.links.scaled(factor))
    trace = run_closed_loop(plant, controller, params, ground, 6.0, target_schedule=[(0.0, 0.5)],
                            contact=ContactParams(60.0))
    scale = trace.link_scales[-1]
    print(f"links x{factor}: link scale per flight", np.round(trace.link_scales, 3))
    assert len(trace.link_scales) >= 4 and trace.touchdowns_in_air == 0
    assert scale == pytest.approx(factor, abs=0.15)


def test_the_residual_solves_the_three_equations_as_numpy_does(rigid_model):
    """Cramer's rule in floats (the planner's 2 ms path) against numpy's solve of the module
    docstring's system [M[:, 0]  -J_f^T] (z_dd, F_x, F_z) = (0, tau) - h - G - M[:, 1:] q_dd."""
    import math

    from hop_vmc.kinematics import inverse_kinematics
    from hop_vmc.leg_dynamics import bias_terms, mass_entries

    rng = np.random.default_rng(5)
    t, (l1, l2) = rigid_model.mass_terms(), (rigid_model.geometry.l1_m, rigid_model.geometry.l2_m)
    for _ in range(50):
        q = inverse_kinematics(rigid_model.geometry, rng.uniform(0.25, 0.64), rng.uniform(-0.5, 0.5))
        qd, qdd, tau = rng.normal(0, 5, 2), rng.normal(0, 200, 2), rng.normal(0, 60, 2)
        s1, c1, s2, c2 = math.sin(q[0]), math.cos(q[0]), math.sin(q[1]), math.cos(q[1])
        a, b, c, d, e, f = mass_entries(t, s1, c1, s2, c2)
        h0, h1, h2 = bias_terms(t, rigid_model.gravity_m_s2, s1, c1, s2, c2, qd[0] ** 2, qd[1] ** 2)
        lhs = np.array([[a, 0.0, -1.0], [b, -l1 * c1, -l1 * s1], [c, -l2 * c2, -l2 * s2]])
        rhs = np.array([-h0 - (b * qdd[0] + c * qdd[1]), tau[0] - h1 - (d * qdd[0] + e * qdd[1]),
                        tau[1] - h2 - (e * qdd[0] + f * qdd[1])])
        np.testing.assert_allclose(toe_force_residual_n(rigid_model, q, qd, qdd, tau), np.linalg.solve(lhs, rhs),
                                   rtol=1e-9, atol=1e-9)
