"""Dynamics of the leg on its vertical rail (paper eq. 5-10), vectorised over samples. Pure numpy.

Generalised coordinates s = (z, q1, q2): z is the hip (trunk) height in the world [m], q the joint
angles of kinematics.py. The trunk mass M sits at the hip, the foot mass m at the toe, the links
are massless, and each joint carries the reflected rotor inertia I_r of its actuator. The toe is at
X = p_x(q), Z = z + p_z(q). Lagrange (eq. 5, 6) gives

    M(q) s_dd = Q - m J_f^T (J_dot q_dot)

    M(q) = [[M + m,     m J_z          ],        J_f = d(X, Z)/ds = [[0, J_x],
            [m J_z^T,   m J^T J + I_r 1]]                            [1, J_z]]

    Q = (-M g - f_rail sgn(z_d),  tau - B q_d - S sgn(q_d)) + J_f^T (F_ground - (0, m g))

The rail friction f_rail opposes the motion, so the trunk decelerates by g + f/(M+m) rising and
g - f/(M+m) falling (eq. 9). The joint friction B, seen at the hip in stance, is the paper's
B_eq(l) = (B1 + B2) / (4 L1^2 - z^2) of eq. 8. The ground is a spring-damper of finite stiffness
under the foot, with a tangential spring to the touchdown point capped by Coulomb friction.

Hybrid events, checked after every step:
- touchdown: the foot below the ground and moving down; a completely inelastic impact stops the
  foot (eq. 10): s_d+ = (1 - M^-1 J_f^T (J_f M^-1 J_f^T)^-1 J_f) s_d-;
- liftoff: the foot is back above the ground surface. The normal force max(0, k d - c Z_dot)
  has vanished by then (the damper cannot pull), so this is the paper's "ground reaction force
  vanishes"; waiting for the surface avoids declaring liftoff, and then a second inelastic impact,
  when the force only dips to zero in a vibration of the foot on the ground spring.

Integration is semi-implicit (symplectic) Euler at a fixed step; the motor current is an input
held over the step, saturated by the actuator model.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from hop_vmc.actuator import friction_torque_nm, motor_torque_nm
from hop_vmc.config import RobotModel
from hop_vmc.kinematics import forward_kinematics, inverse_kinematics

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class GroundParams:
    """The floor under the foot (or the stool)."""

    height_m: float = 0.0
    stiffness_n_per_m: float = 1.0e5
    damping_ns_per_m: float = 300.0
    tangential_stiffness_n_per_m: float = 1.0e5
    tangential_damping_ns_per_m: float = 300.0
    friction_coefficient: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not np.isfinite(value):
                raise ValueError(f"GroundParams.{f.name} must be finite, got {value}")
            if f.name != "height_m" and value < 0.0:
                raise ValueError(f"GroundParams.{f.name} must be >= 0, got {value}")
        if self.stiffness_n_per_m <= 0.0:
            raise ValueError("GroundParams.stiffness_n_per_m must be > 0")


@dataclass(frozen=True)
class PlantState:
    """State of n simulated legs. Arrays: (n,) or (n, 2) for the joints."""

    z_m: FloatArray
    zd_m_s: FloatArray
    q_rad: FloatArray
    qd_rad_s: FloatArray
    contact: BoolArray
    anchor_x_m: FloatArray

    @property
    def n(self) -> int:
        return int(self.z_m.shape[0])


class StepInfo(NamedTuple):
    """What happened during one step (arrays of shape (n,) or (n, 2))."""

    grf_n: FloatArray          # ground reaction on the foot (x, z) [N] during the step
    tau_motor_nm: FloatArray   # N C i after saturation
    touchdown: BoolArray
    liftoff: BoolArray


def toe_world(model: RobotModel, state: PlantState) -> FloatArray:
    """Toe position in the world (X, Z) [m], shape (n, 2)."""
    p = forward_kinematics(model.geometry, state.q_rad)
    return np.stack((p[:, 0], state.z_m + p[:, 1]), axis=-1)


def rest_state_on_ground(model: RobotModel, ground: GroundParams, leg_length_m: FloatArray,
                         zd_m_s: FloatArray | float = 0.0, penetration_m: FloatArray | float = 0.0) -> PlantState:
    """Legs standing vertically with the toe on (and penetration_m into) the ground, the hip
    leg_length_m above the toe."""
    length = np.atleast_1d(np.asarray(leg_length_m, dtype=float))
    n = length.shape[0]
    q = inverse_kinematics(model.geometry, length, np.zeros(n))
    return PlantState(
        z_m=ground.height_m - np.asarray(penetration_m, dtype=float) + length, zd_m_s=np.broadcast_to(np.asarray(zd_m_s, float), (n,)).copy(),
        q_rad=q, qd_rad_s=np.zeros((n, 2)), contact=np.ones(n, dtype=bool), anchor_x_m=np.zeros(n))


def flight_state(model: RobotModel, z_m: FloatArray, leg_length_m: float,
                 zd_m_s: FloatArray | float = 0.0) -> PlantState:
    """Legs in the air at hip height z with a vertical leg of the given length."""
    z = np.atleast_1d(np.asarray(z_m, dtype=float))
    n = z.shape[0]
    q = inverse_kinematics(model.geometry, np.full(n, leg_length_m), np.zeros(n))
    return PlantState(z_m=z.copy(), zd_m_s=np.broadcast_to(np.asarray(zd_m_s, float), (n,)).copy(),
                      q_rad=q, qd_rad_s=np.zeros((n, 2)), contact=np.zeros(n, dtype=bool),
                      anchor_x_m=np.zeros(n))


class _Terms(NamedTuple):
    mass: FloatArray       # (n, 3, 3) symmetric
    jac_f: FloatArray      # (n, 2, 3)
    toe: FloatArray        # (n, 2)
    toe_vel: FloatArray    # (n, 2)
    jdot_qdot: FloatArray  # (n, 2)


def _toe_kinematics(model: RobotModel, state: PlantState) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Toe (X, Z), its velocity, and J_f (n, 2, 3) with the sines and cosines reused."""
    geo = model.geometry
    q1, q2 = state.q_rad[:, 0], state.q_rad[:, 1]
    s1, c1, s2, c2 = np.sin(q1), np.cos(q1), np.sin(q2), np.cos(q2)
    l1, l2 = geo.l1_m, geo.l2_m
    jac_f = np.empty((state.n, 2, 3))
    jac_f[:, 0, 0] = 0.0
    jac_f[:, 1, 0] = 1.0
    jac_f[:, 0, 1] = l1 * c1
    jac_f[:, 0, 2] = l2 * c2
    jac_f[:, 1, 1] = l1 * s1
    jac_f[:, 1, 2] = l2 * s2
    qd1, qd2 = state.qd_rad_s[:, 0], state.qd_rad_s[:, 1]
    toe = np.stack((l1 * s1 + l2 * s2, state.z_m - l1 * c1 - l2 * c2), axis=-1)
    toe_vel = np.stack((l1 * c1 * qd1 + l2 * c2 * qd2, state.zd_m_s + l1 * s1 * qd1 + l2 * s2 * qd2), axis=-1)
    return toe, toe_vel, jac_f


def _terms(model: RobotModel, state: PlantState) -> _Terms:
    """Mass matrix M = m J_f^T J_f + diag(M, I_r, I_r) and the velocity-product term J_dot q_dot."""
    toe, toe_vel, jac_f = _toe_kinematics(model, state)
    m = model.foot_mass_kg
    inertia = model.actuator.reflected_inertia_kgm2
    l1, l2 = model.geometry.l1_m, model.geometry.l2_m
    q1, q2 = state.q_rad[:, 0], state.q_rad[:, 1]
    mass = np.empty((state.n, 3, 3))
    mass[:, 0, 0] = model.trunk_mass_kg + m
    mass[:, 0, 1] = mass[:, 1, 0] = m * jac_f[:, 1, 1]
    mass[:, 0, 2] = mass[:, 2, 0] = m * jac_f[:, 1, 2]
    mass[:, 1, 1] = m * l1 * l1 + inertia
    mass[:, 2, 2] = m * l2 * l2 + inertia
    mass[:, 1, 2] = mass[:, 2, 1] = m * l1 * l2 * np.cos(q1 - q2)
    w1, w2 = state.qd_rad_s[:, 0] ** 2, state.qd_rad_s[:, 1] ** 2
    jdot_qdot = np.stack((-(jac_f[:, 1, 1] * w1 + jac_f[:, 1, 2] * w2),
                          jac_f[:, 0, 1] * w1 + jac_f[:, 0, 2] * w2), axis=-1)
    return _Terms(mass, jac_f, toe, toe_vel, jdot_qdot)


def solve_symmetric3(mass: FloatArray, rhs: FloatArray) -> FloatArray:
    """x = M^-1 r for a batch of symmetric 3x3 matrices (n, 3, 3) by the adjugate (n, 3).

    Several times faster than a batched np.linalg.solve for this size; M is positive definite
    here (trunk, foot and rotor masses are all > 0), so the determinant never vanishes.
    """
    a, b, c = mass[:, 0, 0], mass[:, 0, 1], mass[:, 0, 2]
    d, e, f = mass[:, 1, 1], mass[:, 1, 2], mass[:, 2, 2]
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    c11 = a * f - c * c
    c12 = b * c - a * e
    c22 = a * d - b * b
    det = a * c00 + b * c01 + c * c02
    r0, r1, r2 = rhs[:, 0], rhs[:, 1], rhs[:, 2]
    return np.stack((c00 * r0 + c01 * r1 + c02 * r2,
                     c01 * r0 + c11 * r1 + c12 * r2,
                     c02 * r0 + c12 * r1 + c22 * r2), axis=-1) / det[:, None]


def ground_force_n(ground: GroundParams, contact: BoolArray, anchor_x_m: FloatArray,
                   toe: FloatArray, toe_vel: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Ground reaction (F_x, F_z) on the foot [N] and the unclipped normal force k d + c d_dot."""
    depth = ground.height_m - toe[:, 1]
    normal_raw = ground.stiffness_n_per_m * depth - ground.damping_ns_per_m * toe_vel[:, 1]
    f_z = np.where(contact, np.maximum(normal_raw, 0.0), 0.0)
    f_x = -(ground.tangential_stiffness_n_per_m * (toe[:, 0] - anchor_x_m)
            + ground.tangential_damping_ns_per_m * toe_vel[:, 0])
    cap = ground.friction_coefficient * f_z
    f_x = np.where(contact, np.clip(f_x, -cap, cap), 0.0)
    return np.stack((f_x, f_z), axis=-1), normal_raw


def accelerations(model: RobotModel, ground: GroundParams, state: PlantState,
                  current_a: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, _Terms, FloatArray]:
    """s_dd (n, 3), ground force (n, 2), motor torque (n, 2), the terms, unclipped normal force."""
    t = _terms(model, state)
    grf, normal_raw = ground_force_n(ground, state.contact, state.anchor_x_m, t.toe, t.toe_vel)
    m, g = model.foot_mass_kg, model.gravity_m_s2
    tau = motor_torque_nm(model.actuator, current_a)
    tau = np.clip(tau, -model.actuator.max_torque_nm, model.actuator.max_torque_nm)
    friction = friction_torque_nm(model.actuator, state.qd_rad_s)
    rail = model.rail_friction_n * np.tanh(state.zd_m_s / model.rail_friction_velocity_eps_m_s)
    foot_force = grf - m * t.jdot_qdot
    foot_force[:, 1] -= m * g
    rhs = (np.swapaxes(t.jac_f, 1, 2) @ foot_force[:, :, None])[:, :, 0]
    rhs[:, 0] += -model.trunk_mass_kg * g - rail
    rhs[:, 1:] += tau - friction
    sdd = solve_symmetric3(t.mass, rhs)
    return sdd, grf, tau, t, normal_raw


def impact_velocity(mass: FloatArray, jac_f: FloatArray, sd: FloatArray) -> FloatArray:
    """Velocities after a completely inelastic impact of the foot (its velocity becomes zero)."""
    m_inv_jt = np.linalg.solve(mass, np.swapaxes(jac_f, 1, 2))                  # (k, 3, 2)
    lam = np.linalg.solve(jac_f @ m_inv_jt, (jac_f @ sd[:, :, None]))           # (k, 2, 1)
    return sd - (m_inv_jt @ lam)[:, :, 0]


def step(model: RobotModel, ground: GroundParams, state: PlantState, current_a: FloatArray,
         dt_s: float) -> tuple[PlantState, StepInfo]:
    """Advance n legs by dt_s with the motor currents held (semi-implicit Euler plus events)."""
    sdd, grf, tau, _, _ = accelerations(model, ground, state, current_a)
    zd = state.zd_m_s + dt_s * sdd[:, 0]
    qd = state.qd_rad_s + dt_s * sdd[:, 1:]
    z = state.z_m + dt_s * zd
    q = state.q_rad + dt_s * qd
    toe, toe_vel, _ = _toe_kinematics(model, PlantState(z, zd, q, qd, state.contact, state.anchor_x_m))
    depth = ground.height_m - toe[:, 1]
    liftoff = state.contact & (depth <= 0.0)
    touchdown = ~state.contact & (depth > 0.0) & (toe_vel[:, 1] < 0.0)
    contact = (state.contact & ~liftoff) | touchdown
    anchor = state.anchor_x_m
    if np.any(touchdown):
        idx = np.flatnonzero(touchdown)
        t = _terms(model, PlantState(z[idx], zd[idx], q[idx], qd[idx], contact[idx], anchor[idx]))
        sd_plus = impact_velocity(t.mass, t.jac_f, np.stack((zd[idx], qd[idx, 0], qd[idx, 1]), axis=-1))
        zd, qd, anchor = zd.copy(), qd.copy(), anchor.copy()
        zd[idx] = sd_plus[:, 0]
        qd[idx] = sd_plus[:, 1:]
        anchor[idx] = toe[idx, 0]
    new = PlantState(z, zd, q, qd, contact, anchor)
    return new, StepInfo(grf, tau, touchdown, liftoff)


def mechanical_energy_j(model: RobotModel, state: PlantState) -> FloatArray:
    """Kinetic plus gravitational energy of trunk, foot and rotors [J] (no spring terms)."""
    t = _terms(model, state)
    sd = np.stack((state.zd_m_s, state.qd_rad_s[:, 0], state.qd_rad_s[:, 1]), axis=-1)
    kinetic = 0.5 * np.einsum("ni,nij,nj->n", sd, t.mass, sd)
    g = model.gravity_m_s2
    return kinetic + g * (model.trunk_mass_kg * state.z_m + model.foot_mass_kg * t.toe[:, 1])


def ground_energy_j(ground: GroundParams, model: RobotModel, state: PlantState) -> FloatArray:
    """Energy stored in the ground spring under feet in contact [J]."""
    depth = np.maximum(ground.height_m - toe_world(model, state)[:, 1], 0.0)
    return np.where(state.contact, 0.5 * ground.stiffness_n_per_m * depth ** 2, 0.0)


def lossless(model: RobotModel) -> RobotModel:
    """The same robot with every friction removed (for the energy cross-checks)."""
    actuator = replace(model.actuator, viscous_friction_nms_per_rad=0.0, static_friction_nm=0.0)
    return replace(model, actuator=actuator, rail_friction_n=0.0)
