"""Dynamics model (eq. 5-10): analytic cross-checks with the losses switched off, eq. 8's B_eq,
the inelastic touchdown, ballistic flight on the rail, and the vectorised batch."""

from dataclasses import replace

import numpy as np
import pytest

from hop_sim.dynamics import (
    SCALAR,
    GroundParams,
    ScalarDynamics,
    _kinematics,
    _mass,
    flight_state,
    flight_step,
    ground_energy_j,
    impact_velocity,
    lossless,
    mechanical_energy_j,
    rest_state_on_ground,
    step,
)
from hop_vmc.config import LinkParams
from hop_vmc.kinematics import cartesian_jacobian, inverse_kinematics, leg_polar
from hop_vmc.vmc import vmc_step

STIFF = GroundParams(stiffness_n_per_m=1e5, damping_ns_per_m=0.0, tangential_damping_ns_per_m=0.0)


def _run_continuous(model, ground, state, gains, dt, t_end, record=None):
    """Integrate with the VMC evaluated at every step (a continuous controller)."""
    t = 0.0
    while t < t_end:
        cur = vmc_step(model.geometry, model.actuator, state.q_rad, state.qd_rad_s, gains).current_a
        state, info = step(model, ground, state, cur, dt)
        t += dt
        if record is not None:
            record(t, state, info)
    return state


def _vmc_energy(model, state, gains):
    leg = leg_polar(model.geometry, state.q_rad, state.qd_rad_s)
    return (0.5 * gains[:, 2] * (gains[:, 0] - leg.length_m) ** 2
            + 0.5 * gains[:, 4] * (gains[:, 1] - leg.angle_rad) ** 2)


def test_energy_is_conserved_through_a_takeoff_and_flight_with_losses_off(robot_model):
    model = lossless(robot_model)
    ks = np.array([700.0, 900.0, 1100.0])
    # start pressed into the ground by the spring force, so the foot does not vibrate on it
    state = rest_state_on_ground(model, STIFF, np.full(3, 0.42), penetration_m=ks * 0.18 / STIFF.stiffness_n_per_m)
    gains = np.stack([np.full(3, 0.6), np.zeros(3), ks, np.zeros(3), np.full(3, 50.0), np.zeros(3)], -1)

    def total(s):
        return mechanical_energy_j(model, s) + ground_energy_j(STIFF, model, s) + _vmc_energy(model, s, gains)

    e0 = total(state)
    worst = np.zeros(3)
    lifted = np.zeros(3, dtype=bool)

    def record(t, s, info):
        nonlocal worst, lifted
        lifted |= info.liftoff
        worst = np.maximum(worst, np.abs(total(s) - e0))

    final = _run_continuous(model, STIFF, state, gains, 2e-5, 0.25, record)
    assert lifted.all() and not final.contact.any(), "every leg must have taken off"
    assert np.all(worst < 2e-3 * e0), f"energy drift {worst} J of {e0} J"


def test_takeoff_speed_of_an_ideal_spring(robot_model):
    """Massless leg, no losses: 1/2 M v^2 = 1/2 k (l0 - h_B)^2 - M g (l0 - h_B + d) + 1/2 k_g d^2,
    with d the initial compression of the ground spring under the leg's force."""
    act = replace(robot_model.actuator, rotor_inertia_kgm2=1e-8, viscous_friction_nms_per_rad=0.0,
                  static_friction_nm=0.0)
    model = replace(lossless(robot_model), actuator=act, foot_mass_kg=0.01, links=LinkParams())   # massless links
    k, h_b, l0 = np.array([600.0, 800.0, 1000.0]), 0.4, 0.6
    depth = k * (l0 - h_b) / STIFF.stiffness_n_per_m
    state = rest_state_on_ground(model, STIFF, np.full(3, h_b), penetration_m=depth)
    gains = np.stack([np.full(3, l0), np.zeros(3), k, np.zeros(3), np.full(3, 20.0), np.zeros(3)], -1)
    speed = np.full(3, np.nan)

    def record(t, s, info):
        speed[info.liftoff] = s.zd_m_s[info.liftoff]

    _run_continuous(model, STIFF, state, gains, 1e-5, 0.4, record)
    m_total, g, x = model.total_mass_kg, model.gravity_m_s2, l0 - h_b
    energy = 0.5 * k * x ** 2 - m_total * g * (x + depth) + 0.5 * STIFF.stiffness_n_per_m * depth ** 2
    expected = np.sqrt(2 * energy / m_total)
    np.testing.assert_allclose(speed, expected, rtol=0.01)


def test_ballistic_flight_on_the_rail_matches_the_closed_form(robot_model):
    """The centre of mass of trunk, links and foot decelerates by g + f/M rising and accelerates by
    g - f/M falling, whatever the leg swings inside (the rigid-body leg of robot.yaml)."""
    model = robot_model
    assert model.links.mass_kg > 0.0
    v0 = 3.0
    state = flight_state(model, np.array([1.0]), 0.5, v0)
    gains = np.array([[0.5, 0.0, 1000.0, 30.0, 100.0, 4.0]])
    t = model.mass_terms()

    def com(s):   # every body at (0, z) + a1 u(q1) + a2 u(q2), u(q) = (sin q, -cos q)
        return s.z_m - (t.a1 * np.cos(s.q1_rad) + t.a2 * np.cos(s.q2_rad)) / t.total

    c0 = com(state)[0]
    times, heights = [], []
    _run_continuous(model, GroundParams(height_m=-10.0), state, gains, 1e-4, 0.75,
                    lambda t, s, i: (times.append(t), heights.append(com(s)[0])))
    times, heights = np.array(times), np.array(heights)
    g_up, g_down = model.g_up_m_s2, model.g_down_m_s2
    apex = int(np.argmax(heights))
    assert times[apex] == pytest.approx(v0 / g_up, abs=1e-3)
    assert heights[apex] - c0 == pytest.approx(v0 ** 2 / (2 * g_up), abs=1e-3)
    back = apex + int(np.argmax(heights[apex:] <= c0))
    assert times[back] - times[apex] == pytest.approx(np.sqrt(v0 ** 2 / (g_up * g_down)), abs=2e-3)


def test_flight_step_keeps_the_ballistic_apex_where_euler_sinks_it(robot_model):
    """The calibration's step in the air (velocity Verlet at 0.2 ms): a rising leg without friction
    and without current keeps its shape (in free fall nothing acts inside it), so the trunk flies
    the parabola v0 t - g t^2 / 2 and reaches v0^2 / 2g. Verlet is exact for a constant
    acceleration; semi-implicit Euler at the same step ends v0 dt / 2 low."""
    model = lossless(robot_model)
    v0, dt, n = 3.0, 2e-4, 1000
    start = flight_state(model, np.array([1.0]), 0.5, v0)
    air = GroundParams(height_m=-10.0)
    verlet, euler, acc = start, start, None
    zero = np.zeros((1, 2))
    for _ in range(n):
        verlet, _, acc = flight_step(model, air, verlet, zero, dt, acc)
        euler, _ = step(model, air, euler, zero, dt)
    t, g = n * dt, model.gravity_m_s2
    exact = 1.0 + v0 * t - 0.5 * g * t * t
    assert abs(verlet.z_m[0] - exact) < 1e-9
    assert verlet.zd_m_s[0] == pytest.approx(v0 - g * t, abs=1e-9)
    assert verlet.q1_rad[0] == pytest.approx(start.q1_rad[0], abs=1e-9)
    assert euler.z_m[0] - exact == pytest.approx(-0.5 * g * t * dt, rel=1e-3)   # 2 mm here


def test_flight_step_follows_a_fine_step_through_a_swinging_flight(robot_model):
    """With the flight VMC swinging the leg (currents held per 2 ms period, rail and joint friction
    on), flight_step at 0.2 ms tracks step() at 5 us to a few micrometres over 0.4 s."""
    model = robot_model
    air = GroundParams(height_m=-10.0)
    gains = np.array([[0.5, 0.1, 1000.0, 30.0, 100.0, 4.0]])
    coarse = fine = flight_state(model, np.array([1.0]), 0.6, 3.0)
    acc = None
    for _ in range(200):
        cur = vmc_step(model.geometry, model.actuator, coarse.q_rad, coarse.qd_rad_s, gains).current_a
        for _ in range(10):
            coarse, _, acc = flight_step(model, air, coarse, cur, 2e-4, acc)
        acc = None   # new currents: the held accelerations are stale
        cur = vmc_step(model.geometry, model.actuator, fine.q_rad, fine.qd_rad_s, gains).current_a
        for _ in range(400):
            fine, _ = step(model, air, fine, cur, 5e-6)
    assert abs(coarse.z_m[0] - fine.z_m[0]) < 2e-5
    assert abs(coarse.q1_rad[0] - fine.q1_rad[0]) < 1e-4 and abs(coarse.q2_rad[0] - fine.q2_rad[0]) < 1e-4


def test_a_step_given_the_last_kinematics_is_the_same_to_the_bit(robot_model):
    """step(kin=info.kin) reuses the kinematics the last step computed for its new state: the same
    numbers as computing them again, through a drop, a touchdown (after which none are handed on)
    and a stance."""
    state = flight_state(robot_model, np.array([0.62, 0.7]), 0.55)
    ground = GroundParams()
    cur = np.array([[0.5, -0.5], [-0.5, 0.5]])
    a, b, kin, touchdowns = state, state, None, 0
    for _ in range(3000):
        a, info_a = step(robot_model, ground, a, cur, 1e-4)
        b, info_b = step(robot_model, ground, b, cur, 1e-4, kin=kin)
        kin = info_b.kin
        touchdowns += int(np.sum(info_a.touchdown))
        for x, y in zip((a.z_m, a.zd_m_s, a.q1_rad, a.q2_rad, a.qd1_rad_s, a.qd2_rad_s), (b.z_m, b.zd_m_s, b.q1_rad,
                                                                                           b.q2_rad, b.qd1_rad_s,
                                                                                           b.qd2_rad_s)):
            assert np.array_equal(x, y)
    assert touchdowns >= 2 and np.all(a.contact)


@pytest.mark.parametrize("height", [0.3, 0.45, 0.6])
def test_joint_friction_seen_at_the_hip_is_the_papers_b_eq(robot_model, height):
    """Eq. 8: with the toe on the ground, B q_dot . q_dot = B_eq z_dot^2, B_eq = 2B / (4 L1^2 - z^2)."""
    geo, b = robot_model.geometry, robot_model.actuator.viscous_friction_nms_per_rad
    q = inverse_kinematics(geo, height, 0.0)
    zd = 0.7
    qd = np.linalg.solve(cartesian_jacobian(geo, q), [0.0, -zd])  # toe fixed while the hip moves
    power = b * qd @ qd
    assert power == pytest.approx(2 * b / (4 * geo.l1_m ** 2 - height ** 2) * zd ** 2, rel=1e-9)


def test_touchdown_is_a_completely_inelastic_impact(robot_model):
    model = robot_model
    state = flight_state(model, np.array([0.5, 0.7]), 0.5, np.array([-3.0, -2.0]))
    state = replace(state, qd1_rad_s=np.array([0.5, -1.0]), qd2_rad_s=np.array([-0.2, 1.0]))
    zd, qd1, qd2 = impact_velocity(model, state)
    after = replace(state, zd_m_s=zd, qd1_rad_s=qd1, qd2_rad_s=qd2)
    k = _kinematics(model, after)
    np.testing.assert_allclose([k.xd, k.zd], 0.0, atol=1e-12)
    assert np.all(mechanical_energy_j(model, after) < mechanical_energy_j(model, state))
    assert np.all(zd < 0)  # the trunk keeps moving down
    # the impulse acts only at the foot: the momentum of the trunk-leg system along z changes by
    # exactly the foot's vertical impulse, and generalised momentum orthogonal to J_f is kept
    mm = _mass(model, k)
    p_before = mm.a * state.zd_m_s + mm.b * state.qd1_rad_s + mm.c * state.qd2_rad_s
    p_after = mm.a * zd + mm.b * qd1 + mm.c * qd2
    assert np.all(p_after > p_before)  # the ground pushed up


def test_single_robot_scalars_match_the_batch(robot_model):
    ground = GroundParams()
    batch = flight_state(robot_model, np.array([0.52, 0.53]), 0.5, np.array([-1.0, -1.5]))
    one = batch.scalar(1)
    gains = np.array([0.5, 0.0, 1000.0, 30.0, 100.0, 4.0])
    touched = False
    for _ in range(800):  # through touchdown and into stance
        cur = vmc_step(robot_model.geometry, robot_model.actuator, batch.q_rad, batch.qd_rad_s, gains).current_a
        batch, info = step(robot_model, ground, batch, cur, 1e-4)
        one, _ = step(robot_model, ground, one, cur[1], 1e-4)
        touched |= bool(info.touchdown[1])
    assert touched and np.ndim(one.z_m) == 0 and bool(one.contact)
    assert float(one.z_m) == pytest.approx(batch.z_m[1], abs=1e-12)
    assert float(one.qd2_rad_s) == pytest.approx(batch.qd2_rad_s[1], abs=1e-9)


def test_the_simulators_scalar_dynamics_equal_step_to_the_last_bit(robot_model):
    """ScalarDynamics (the sim node's integrator) and step() on Python floats and on numpy scalars
    give the same numbers, through many touchdowns and liftoffs under random currents."""
    from dataclasses import astuple
    ground = GroundParams(height_m=0.05)
    fast = ScalarDynamics(robot_model, ground)
    ref = flight_state(robot_model, np.array([0.75]), 0.5).floats()
    ref_np = flight_state(robot_model, np.array([0.75]), 0.5).scalar()
    x = astuple(ref)
    rng = np.random.default_rng(3)
    events = 0
    for k in range(12000):
        if k % 20 == 0:
            i1, i2 = (float(v) for v in rng.normal(0.0, 25.0, 2))
        ref, info = step(robot_model, ground, ref, (i1, i2), 1e-4, SCALAR)
        ref_np, info_np = step(robot_model, ground, ref_np, np.array([i1, i2]), 1e-4)
        x, liftoff, touchdown = fast.step(x, i1, i2, 1e-4)
        assert x == astuple(ref), k
        assert (liftoff, touchdown) == (bool(info.liftoff), bool(info.touchdown)) == (
            bool(info_np.liftoff), bool(info_np.touchdown))
        events += touchdown
    assert events >= 5
    assert [float(v) for v in astuple(ref_np)] == [float(v) for v in x]


def test_a_dropped_leg_lands_and_the_ground_pushes_back(robot_model):
    ground = GroundParams()
    state = flight_state(robot_model, np.array([0.6]), 0.5)
    gains = np.array([[0.5, 0.0, 1000.0, 30.0, 100.0, 4.0]])
    events = {"touchdown": None}

    def record(t, s, info):
        if np.any(info.touchdown) and events["touchdown"] is None:
            events["touchdown"] = t

    final = _run_continuous(robot_model, ground, state, gains, 1e-4, 0.6, record)
    v = np.sqrt(2 * robot_model.g_down_m_s2 * 0.1)
    assert events["touchdown"] == pytest.approx(0.1 * 2 / v, abs=3e-3)
    assert final.contact[0]
    # standing on the spring: hip above the ground by the leg's static deflection M g / k below 0.5
    assert final.z_m[0] == pytest.approx(0.5 - robot_model.total_mass_kg * 9.81 / 1000.0, abs=0.02)


def test_batch_equals_one_by_one(robot_model):
    ground = GroundParams()
    lengths = np.array([0.26, 0.3, 0.38])
    batch = rest_state_on_ground(robot_model, ground, lengths)
    cur = np.array([[20.0, -20.0], [30.0, -30.0], [5.0, -5.0]])
    for _ in range(50):
        batch, _ = step(robot_model, ground, batch, cur, 1e-4)
    for i, length in enumerate(lengths):
        single = rest_state_on_ground(robot_model, ground, np.array([length]))
        for _ in range(50):
            single, _ = step(robot_model, ground, single, cur[i:i + 1], 1e-4)
        assert single.z_m[0] == pytest.approx(batch.z_m[i], abs=1e-12)
        np.testing.assert_allclose(single.q_rad[0], batch.q_rad[i], atol=1e-12)


def test_bad_ground_is_rejected():
    with pytest.raises(ValueError, match="stiffness"):
        GroundParams(stiffness_n_per_m=0.0)
    with pytest.raises(ValueError, match="finite"):
        GroundParams(height_m=float("nan"))


def _body_points(model, z, q1, q2):
    """World (x, z) of every body's centre of mass, from the linkage's geometry drawn point by
    point (hip, knee, crank end), with the angle each body turns with."""
    g, k = model.geometry, model.links
    u = lambda q: np.array([np.sin(q), -np.cos(q)])   # noqa: E731
    hip = np.array([0.0, z])
    knee, crank_end = hip + g.l1_m * u(q1), hip - g.l4_m * u(q2)
    return [(model.trunk_mass_kg, 0.0, hip, None),
            (k.thigh_kg, k.thigh_inertia_kgm2, hip + k.thigh_com_m * u(q1), 1),
            (k.coupler_kg, k.coupler_inertia_kgm2, crank_end + k.coupler_com_m * u(q1), 1),
            (k.crank_kg, k.crank_inertia_kgm2, hip - k.crank_com_m * u(q2), 2),
            (k.shank_kg, k.shank_inertia_kgm2, knee + k.shank_com_m * u(q2), 2),
            (model.foot_mass_kg, 0.0, knee + g.l2_m * u(q2), None)]


def test_the_mass_matrix_is_symmetric_positive_definite_and_gives_the_kinetic_energy(robot_model):
    """M(q) of the rigid-body leg over the working range: symmetric, positive definite, and
    1/2 s_d^T M s_d equals the kinetic energy summed body by body (velocities by central differences
    of the drawn linkage, rotors on each joint)."""
    from hop_vmc.leg_dynamics import mass_entries

    model = robot_model
    assert model.links.mass_kg > 0.0
    t = model.mass_terms()
    rotor = model.actuator.reflected_inertia_kgm2
    rng = np.random.default_rng(7)
    for _ in range(200):
        length, angle = rng.uniform(0.25, 0.65), rng.uniform(-0.5, 0.5)
        q1, q2 = inverse_kinematics(model.geometry, np.array([length]), np.array([angle]))[0]
        a, b, c, d, e, f = mass_entries(t, np.sin(q1), np.cos(q1), np.sin(q2), np.cos(q2))
        m = np.array([[a, b, c], [b, d, e], [c, e, f]])
        assert np.all(np.linalg.eigvalsh(m) > 0.0)
        s_d = rng.normal(0.0, 1.0, 3) * np.array([2.0, 10.0, 10.0])
        h = 1e-6
        plus = _body_points(model, 0.5 + h * s_d[0], q1 + h * s_d[1], q2 + h * s_d[2])
        minus = _body_points(model, 0.5 - h * s_d[0], q1 - h * s_d[1], q2 - h * s_d[2])
        energy = 0.5 * rotor * (s_d[1] ** 2 + s_d[2] ** 2)
        for (mass, inertia, p1, turns), (_, _, p0, _) in zip(plus, minus):
            v = (p1 - p0) / (2 * h)
            omega = s_d[turns] if turns else 0.0
            energy += 0.5 * mass * v @ v + 0.5 * inertia * omega ** 2
        assert 0.5 * s_d @ m @ s_d == pytest.approx(energy, rel=1e-7)
