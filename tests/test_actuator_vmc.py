"""Actuator model (eq. 1, 3, 4) and the VMC law (eq. 11, 12)."""

import math

import numpy as np
import pytest

from hop_height.sample import current_abs_max_a
from hop_vmc.actuator import (
    ActuatorParams,
    current_for_torque,
    current_for_torque_1,
    current_from_output_torque_1,
    estimated_output_torque_1,
    estimated_output_torque_nm,
    friction_torque_nm,
    motor_torque_nm,
)
from hop_vmc.kinematics import WorkspaceError, inverse_kinematics, leg_polar, polar_jacobian
from hop_vmc.vmc import VmcLimits, VmcTarget, validate_target, vmc_step


def test_peak_torque_matches_the_paper(robot_model):
    act = robot_model.actuator
    assert act.gear_ratio == 31.0
    assert act.torque_per_amp_nm_per_a * act.current_limit_a == pytest.approx(124.0)


@pytest.mark.parametrize("tau,qd", [(10.0, 0.0), (-35.0, 2.0), (60.0, -3.0), (0.0, 0.5)])
def test_current_for_torque_inverts_the_model_with_full_compensation(tau, qd):
    act = ActuatorParams(static_friction_compensation=1.0, viscous_friction_compensation=1.0)
    cmd = current_for_torque(act, tau, qd)
    assert not cmd.saturated
    assert estimated_output_torque_nm(act, cmd.current_a, qd) == pytest.approx(tau, abs=1e-9)
    one, saturated = current_for_torque_1(act, tau, qd)   # the 2 ms loop's floats
    assert one == pytest.approx(float(cmd.current_a), rel=1e-12) and not saturated
    assert estimated_output_torque_1(act, one, qd) == pytest.approx(tau, abs=1e-9)


def test_current_is_saturated_and_flagged():
    act = ActuatorParams()
    cmd = current_for_torque(act, np.array([500.0, -500.0, 1.0]), np.zeros(3))
    np.testing.assert_allclose(cmd.current_a, [act.current_limit_a, -act.current_limit_a, 1.0 / 3.1])
    assert cmd.saturated.tolist() == [True, True, False]
    assert abs(motor_torque_nm(act, 1e6)) == pytest.approx(act.max_torque_nm)


def test_nan_torque_gives_zero_current_and_a_flag():
    cmd = current_for_torque(ActuatorParams(), np.array([np.nan, np.inf]), np.zeros(2))
    np.testing.assert_array_equal(cmd.current_a, [0.0, 0.0])
    assert cmd.saturated.all()


def test_friction_opposes_motion_and_is_odd():
    act = ActuatorParams()
    v = np.linspace(-3, 3, 13)
    f = friction_torque_nm(act, v)
    np.testing.assert_allclose(f, -friction_torque_nm(act, -v))
    assert np.all(f[v > 0] > 0)


@pytest.mark.parametrize("kwargs", [{"gear_ratio": 0.0}, {"max_current_a": -1.0},
                                    {"static_friction_compensation": 1.5}, {"rotor_inertia_kgm2": float("nan")}])
def test_bad_actuator_params_are_rejected(kwargs):
    with pytest.raises(ValueError):
        ActuatorParams(**kwargs)


def _gains(l0, k, c, th0=0.0, kt=100.0, ct=4.0):
    return np.array([l0, th0, k, c, kt, ct])


def test_vmc_is_silent_at_its_rest_point(robot_model):
    geo, act = robot_model.geometry, ActuatorParams(static_friction_compensation=0.0)
    q = inverse_kinematics(geo, 0.5, 0.0)
    out = vmc_step(geo, act, q, np.zeros(2), _gains(0.5, 1000.0, 30.0))
    np.testing.assert_allclose(out.current_a, 0.0, atol=1e-12)


def test_vmc_force_is_a_spring_damper_and_maps_through_jp(robot_model):
    geo, act = robot_model.geometry, ActuatorParams(static_friction_compensation=0.0)
    q = inverse_kinematics(geo, 0.4, 0.1)
    qd = np.array([1.0, -0.5])
    out = vmc_step(geo, act, q, qd, _gains(0.5, 1000.0, 30.0, 0.0, 100.0, 4.0))
    leg = leg_polar(geo, q, qd)
    assert out.force_length_n == pytest.approx(1000.0 * (0.5 - 0.4) - 30.0 * leg.length_rate_m_s)
    assert out.torque_angle_nm == pytest.approx(100.0 * (0.0 - 0.1) - 4.0 * leg.angle_rate_rad_s)
    tau = polar_jacobian(geo, q).T @ [out.force_length_n, out.torque_angle_nm]
    np.testing.assert_allclose(out.tau_joint_nm, tau)
    np.testing.assert_allclose(out.current_a, tau / act.torque_per_amp_nm_per_a)


def test_vmc_saturates_and_flags_a_stiff_compressed_leg(robot_model):
    geo, act = robot_model.geometry, robot_model.actuator
    q = inverse_kinematics(geo, 0.25, 0.0)
    out = vmc_step(geo, act, q, np.zeros(2), _gains(0.6, 2500.0, 0.0))
    assert out.saturated.all()
    assert np.all(np.abs(out.current_a) <= act.current_limit_a)


def test_vmc_target_validation(robot_model):
    geo = robot_model.geometry
    validate_target(VmcTarget(0.5, 0.0, 1000, 30, 100, 4), geo, VmcLimits())
    with pytest.raises(WorkspaceError):
        validate_target(VmcTarget(0.69, 0.0, 1000, 30, 100, 4), geo, VmcLimits())
    with pytest.raises(ValueError, match="above the limit"):
        validate_target(VmcTarget(0.5, 0.0, 1e6, 30, 100, 4), geo, VmcLimits())
    with pytest.raises(ValueError, match="finite"):
        VmcTarget(0.5, float("nan"), 1000, 30, 100, 4)
    with pytest.raises(ValueError, match=">= 0"):
        VmcTarget(0.5, 0.0, -1.0, 30, 100, 4)
    with pytest.raises(ValueError, match="6 values"):
        VmcTarget.from_sequence([0.5, 0.0])


def test_one_sample_in_floats_is_the_batched_vmc(robot_model):
    """The 2 ms loop's path (one sample, floats) against the vectorised one on the same samples
    (a batch of shape (n, 2) takes the arrays' path), saturation and NaN included."""
    geo, act = robot_model.geometry, robot_model.actuator
    rng = np.random.default_rng(3)
    lengths, angles = rng.uniform(0.23, 0.65, 200), rng.uniform(-0.55, 0.55, 200)
    q = inverse_kinematics(geo, lengths, angles)
    qd = rng.normal(0.0, 8.0, (200, 2))
    gains = np.column_stack([rng.uniform(0.25, 0.65, 200), rng.uniform(-0.3, 0.3, 200), rng.uniform(0, 5000, 200),
                             rng.uniform(0, 200, 200), rng.uniform(0, 500, 200), rng.uniform(0, 50, 200)])
    batch = vmc_step(geo, act, q, qd, gains)
    assert batch.saturated.any() and not batch.saturated.all()
    for n in range(200):
        one = vmc_step(geo, act, q[n], qd[n], gains[n])
        np.testing.assert_allclose(one.current_a, batch.current_a[n], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(one.tau_joint_nm, batch.tau_joint_nm[n], rtol=1e-12, atol=1e-9)
        np.testing.assert_array_equal(one.saturated, batch.saturated[n])
        for field in one.leg._fields:
            assert getattr(one.leg, field) == pytest.approx(getattr(batch.leg, field)[n], rel=1e-12, abs=1e-12)
        assert one.force_length_n == pytest.approx(batch.force_length_n[n], rel=1e-12, abs=1e-9)
    bad = vmc_step(geo, act, np.array([np.nan, 0.0]), np.zeros(2), gains[0])
    np.testing.assert_array_equal(bad.current_a, [0.0, 0.0])
    assert bad.saturated.all()


@pytest.mark.parametrize("age_ms, lead_ms", [
    (0.0, 0.0), (0.8, 0.0), (2.0, 0.0),   # answered within a period: in time for the next SYNC
    (2.1, 2.0), (4.0, 2.0), (4.5, 4.0),   # each period beyond the first: one period late
    (50.0, 20.0),                          # capped (older still: the driver's receive-lag watchdog)
    (-1.0, 0.0), (float("nan"), 0.0), (1e9, 0.0)])   # unknown, or stamps on another clock
def test_a_command_answering_an_old_sample_looks_ahead_by_the_periods_it_comes_late(age_ms, lead_ms):
    from hop_vmc.vmc import command_lead_s

    assert command_lead_s(age_ms / 1000, 0.002, 0.02) == pytest.approx(lead_ms / 1000)


def test_the_look_ahead_gives_the_command_of_the_leg_where_it_will_be(robot_model):
    """At constant joint rates the leg lead_s later is q + q_dot lead_s exactly: the look-ahead's
    command is the command of that later sample, and a delayed spring fed the old sample pushes
    harder while the leg extends (the energy a late loop puts in)."""
    from hop_vmc.vmc import predicted_joints

    q0 = inverse_kinematics(robot_model.geometry, 0.40, 0.0)
    qd = np.array([-4.0, 4.0])   # extending
    gains = np.array([0.6, 0.0, 1100.0, 0.0, 100.0, 4.0])
    later = vmc_step(robot_model.geometry, robot_model.actuator, q0 + 0.004 * qd, qd, gains)
    ahead = vmc_step(robot_model.geometry, robot_model.actuator, predicted_joints(q0, qd, 0.004), qd, gains)
    stale = vmc_step(robot_model.geometry, robot_model.actuator, q0, qd, gains)
    np.testing.assert_allclose(ahead.current_a, later.current_a)
    assert later.leg.length_m > stale.leg.length_m and stale.force_length_n > later.force_length_n > 0


@pytest.mark.parametrize("current_a,qd", [(12.3, 0.0), (-35.0, 2.0), (40.0, -3.0), (-0.4, 0.02)])
def test_the_current_behind_an_estimated_output_torque_is_read_back_exactly(current_a, qd):
    """The planner reads a hop's peak current from /joint_states' effort, which the driver (and
    the sim) compute from the measured current with estimated_output_torque_1: both signs, in
    either direction of motion, and in the friction's smooth band near zero speed."""
    act = ActuatorParams()
    tau = estimated_output_torque_1(act, current_a, qd)
    assert current_from_output_torque_1(act, tau, qd) == pytest.approx(current_a, abs=1e-12)

    other = estimated_output_torque_1(act, 0.5 * current_a, -qd)
    assert current_abs_max_a(act, [other, tau], [-qd, qd]) == pytest.approx(abs(current_a), abs=1e-12)
    assert math.isnan(current_abs_max_a(act, [], []))   # a joint state without efforts
