"""The rigid-body leg of hop_sim.dynamics against MuJoCo's model of the same closed chain
(tests/mujoco_leg.py): free swing, a drop with the leg swinging, and a stance on the ground under
constant currents agree within 1 mm and 1 mrad over 0.5 s; the loop constraint holds in MuJoCo.
Friction is off in both (what is compared is the linkage). The link parameters are robot.yaml's estimates."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from hop_sim.dynamics import GroundParams, ScalarDynamics, lossless  # noqa: E402
from hop_vmc.config import LinkParams  # noqa: E402
from hop_vmc.kinematics import inverse_kinematics  # noqa: E402

from mujoco_leg import MujocoLeg  # noqa: E402

DT_S = 1e-5
DURATION_S = 0.5
TOL_M = 1e-3
TOL_RAD = 1e-3


def _run(model, ground, x0, current_a, contact: bool):
    """Both models from x0 = (z, q1, q2, zd, qd1, qd2) with held currents; the largest differences."""
    ours = ScalarDynamics(model, ground)
    leg = MujocoLeg(model, DT_S)
    z, q1, q2, zd, qd1, qd2 = x0
    leg.set_state(z, q1, q2, zd, qd1, qd2)
    g = model.geometry
    anchor = g.l1_m * math.sin(q1) + g.l2_m * math.sin(q2)
    x = (z, zd, q1, q2, qd1, qd2, contact, anchor)
    tpa = model.actuator.torque_per_amp_nm_per_a
    torque = (tpa * current_a[0], tpa * current_a[1])
    worst = np.zeros(3)
    loop = 0.0
    jac = np.zeros((3, leg.m.nv))
    for _ in range(int(round(DURATION_S / DT_S))):
        force = (0.0, 0.0)
        if contact:   # the same penalty law as hop_sim.dynamics.ground_force_n, at MuJoCo's toe
            tx, tz = leg.toe()
            mujoco.mj_jacSite(leg.m, leg.d, jac, None, leg.toe_site)
            v = jac @ leg.d.qvel
            fz = max(ground.stiffness_n_per_m * (ground.height_m - tz) - ground.damping_ns_per_m * v[2], 0.0)
            fx = -(ground.tangential_stiffness_n_per_m * (tx - anchor) + ground.tangential_damping_ns_per_m * v[0])
            cap = ground.friction_coefficient * fz
            force = (min(max(fx, -cap), cap), fz)
        x, liftoff, _ = ours.step(x, current_a[0], current_a[1], DT_S)
        assert not liftoff, "the stance case must stay on the ground"
        leg.step(torque, force)
        s = leg.state()
        worst = np.maximum(worst, np.abs(np.array(s[:3]) - np.array((x[0], x[2], x[3]))))
        loop = max(loop, leg.loop_error_m())
    return worst, loop


@pytest.fixture(scope="module")
def model(rigid_model):
    return lossless(rigid_model)


def _flight_start(model, length_m=0.5):
    q = inverse_kinematics(model.geometry, np.array(length_m), np.array(0.0))
    return float(q[0]), float(q[1])


@pytest.mark.parametrize("case", ["free swing", "drop"])
def test_flight_agrees_with_mujoco(model, case):
    q1, q2 = _flight_start(model)
    # free swing: currents swing the leg through whole turns; drop: no current, the leg thrown
    current, qd = ((1.0, -0.5), (0.0, 0.0)) if case == "free swing" else ((0.0, 0.0), (3.0, -2.0))
    worst, loop = _run(model, GroundParams(height_m=-10.0), (1.0, q1, q2, 0.0, *qd), current, contact=False)
    print(f"{case}: |dz| {worst[0] * 1e3:.4f} mm, |dq1| {worst[1] * 1e3:.4f} mrad, |dq2| {worst[2] * 1e3:.4f} mrad, "
          f"loop {loop * 1e6:.2f} um")
    assert worst[0] < TOL_M and worst[1] < TOL_RAD and worst[2] < TOL_RAD, worst
    assert loop < 1e-4


def test_stance_under_constant_currents_agrees_with_mujoco(model):
    """On a stiff ground from rest, with currents that hold 97 % of the weight: the leg yields
    slowly, the toe stays on the ground."""
    from hop_vmc.kinematics import polar_jacobian

    q1, q2 = _flight_start(model, 0.45)
    ground = GroundParams(height_m=0.0, stiffness_n_per_m=1e5, damping_ns_per_m=300.0)
    weight_n = model.total_mass_kg * model.gravity_m_s2
    tau = polar_jacobian(model.geometry, np.array([q1, q2])).T @ np.array([0.97 * weight_n, 0.0])
    current = tuple(float(t) / model.actuator.torque_per_amp_nm_per_a for t in tau)
    z0 = 0.45 - weight_n / ground.stiffness_n_per_m
    worst, loop = _run(model, ground, (z0, q1, q2, 0.0, 0.0, 0.0), current, contact=True)
    print(f"stance: |dz| {worst[0] * 1e3:.4f} mm, |dq| {worst[1] * 1e3:.4f} / {worst[2] * 1e3:.4f} mrad")
    assert worst[0] < TOL_M and worst[1] < TOL_RAD and worst[2] < TOL_RAD, worst


def test_the_comparison_tells_a_wrong_model_apart(model):
    """The check can fail: the same MuJoCo leg against the point-mass model (massless links, the
    model of earlier versions) differs by far more than the tolerance."""
    q1, q2 = _flight_start(model)
    point = replace(model, links=LinkParams(), foot_mass_kg=model.foot_mass_kg + model.links.mass_kg)
    ours = ScalarDynamics(point, GroundParams(height_m=-10.0))
    leg = MujocoLeg(model, DT_S)
    leg.set_state(1.0, q1, q2)
    x = (1.0, 0.0, q1, q2, 0.0, 0.0, False, 0.0)
    tpa = model.actuator.torque_per_amp_nm_per_a
    for _ in range(int(0.2 / DT_S)):
        x, _, _ = ours.step(x, 1.0, -0.5, DT_S)
        leg.step((tpa * 1.0, tpa * -0.5))
    assert abs(leg.state()[1] - x[2]) > 20 * TOL_RAD
