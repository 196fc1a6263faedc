"""The leg on a planarizing boom (issue 25, sim.planar): the trunk moves in x and z, held level by
the boom; the same parallelogram as dynamics.py with one more coordinate. Pure Python, one robot.

Generalised coordinates s = (X, z, q1, q2). Every body's centre of mass is at (X, z) + a1 u(q1) +
a2 u(q2), so M = [[m_b, 0, A1 c1, A2 c2], [0, m_b, A1 s1, A2 s2], [., ., B11, B12 cos(q1 - q2)],
[., ., ., B22]] with m_b = m + the boom's mass reduced to the hip, which also carries the boom's
weight there; X adds the bias -(A1 s1 q1_d^2 + A2 s2 q2_d^2), the ground's F_x and the boom's
Coulomb friction; the rest is dynamics.py's. X goes first (no gravity, no coupling to z), then the 3x3
solve. The foot holds its touchdown point through the tangential spring, capped at mu F_z: a
capped step is a slip (counted). State: ScalarDynamics' tuple, then X and X_d.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hop_sim.dynamics import GroundParams, ScalarDynamics, _Mass, solve_symmetric3
from hop_vmc.config import RobotModel


@dataclass(frozen=True)
class BoomParams:
    """The boom at the hip: its mass reduced there (I / L^2) [kg], its Coulomb friction in x [N],
    the speed over which that friction's sign turns (tanh) [m/s], and the part of its weight the
    hip carries [N] (a counterweighted boom: 0; a mass at the hip: mass x g)."""

    mass_kg: float
    friction_n: float
    friction_velocity_eps_m_s: float
    weight_n: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mass_kg) and self.mass_kg >= 0.0):
            raise ValueError(f"boom mass_kg must be finite and >= 0, got {self.mass_kg}")
        if not (math.isfinite(self.friction_n) and self.friction_n >= 0.0):
            raise ValueError(f"boom friction_n must be finite and >= 0, got {self.friction_n}")
        if not (math.isfinite(self.weight_n) and self.weight_n >= 0.0):
            raise ValueError(f"boom weight_n must be finite and >= 0, got {self.weight_n}")
        if not self.friction_velocity_eps_m_s > 0.0:
            raise ValueError(f"boom friction_velocity_eps_m_s must be > 0, got {self.friction_velocity_eps_m_s}")


class PlanarDynamics(ScalarDynamics):
    """ScalarDynamics' interface with (X, X_d) after its state: step(s, i1, i2, dt) -> (new state,
    liftoff, touchdown); normal_force_n as there, slip_steps the contact steps at the friction cap."""

    def __init__(self, model: RobotModel, ground: GroundParams, boom: BoomParams) -> None:
        super().__init__(model, ground)
        self.boom = boom
        self.m_x = self.m_z = self.a + boom.mass_kg   # the leg's and the boom's mass, moving in x and z
        self.slip_steps = 0

    def solve(self, s1: float, c1: float, s2: float, c2: float, r_x: float, r0: float, r1: float,
              r2: float) -> tuple[float, float, float, float]:
        """(X_dd, z_dd, q1_dd, q2_dd) = M^-1 r: X eliminated, then solve_symmetric3."""
        m_x, p1, p2 = self.m_x, self.a1 * c1, self.a2 * c2
        e = self.b12 * (c1 * c2 + s1 * s2)
        reduced = _Mass(self.m_z, self.a1 * s1, self.a2 * s2, self.d - p1 * p1 / m_x, e - p1 * p2 / m_x,
                        self.f - p2 * p2 / m_x)
        zdd, q1dd, q2dd = solve_symmetric3(reduced, r0, r1 - p1 * r_x / m_x, r2 - p2 * r_x / m_x)
        return (r_x - p1 * q1dd - p2 * q2dd) / m_x, zdd, q1dd, q2dd

    def step(self, s: tuple, i1: float, i2: float, dt: float) -> tuple[tuple, bool, bool]:
        z, zd, q1, q2, qd1, qd2, contact, anchor, x_hip, xd_hip = s
        l1, l2, g = self.l1, self.l2, self.g
        s1, c1, s2, c2 = math.sin(q1), math.cos(q1), math.sin(q2), math.cos(q2)
        jx1, jx2, jz1, jz2 = l1 * c1, l2 * c2, l1 * s1, l2 * s2
        toe_x, toe_z = x_hip + jz1 + jz2, z - jx1 - jx2
        toe_xd, toe_zd = xd_hip + jx1 * qd1 + jx2 * qd2, zd + jz1 * qd1 + jz2 * qd2
        fn = self.gk * (self.gh - toe_z) - self.gc * toe_zd
        f_z = contact * (fn if fn > 0.0 else 0.0)
        self.normal_force_n = f_z
        f_x = -(self.gkt * (toe_x - anchor) + self.gct * toe_xd)
        cap = self.mu * f_z
        if contact and abs(f_x) > cap:
            self.slip_steps += 1
        f_x = contact * max(-cap, min(cap, f_x))
        lim = self.limit
        i1, i2 = max(-lim, min(lim, i1)), max(-lim, min(lim, i2))
        tau1 = self.tpa * i1 - (self.b_visc * qd1 + self.s_stat * math.tanh(qd1 / self.eps_q))
        tau2 = self.tpa * i2 - (self.b_visc * qd2 + self.s_stat * math.tanh(qd2 / self.eps_q))
        w1, w2 = qd1 * qd1, qd2 * qd2
        s12 = s1 * c2 - c1 * s2
        a1, a2, b12 = self.a1, self.a2, self.b12
        boom = self.boom.friction_n * math.tanh(xd_hip / self.boom.friction_velocity_eps_m_s)
        r_x = f_x - boom + (a1 * s1 * w1 + a2 * s2 * w2)
        weight = self.a * g + self.boom.weight_n
        r0 = f_z - self.rail * math.tanh(zd / self.eps_z) - (weight + a1 * c1 * w1 + a2 * c2 * w2)
        r1 = tau1 + jx1 * f_x + jz1 * f_z - (a1 * g * s1 + b12 * s12 * w2)
        r2 = tau2 + jx2 * f_x + jz2 * f_z - (a2 * g * s2 - b12 * s12 * w1)
        xdd, zdd, q1dd, q2dd = self.solve(s1, c1, s2, c2, r_x, r0, r1, r2)
        xd_hip, zd, qd1, qd2 = xd_hip + dt * xdd, zd + dt * zdd, qd1 + dt * q1dd, qd2 + dt * q2dd
        x_hip, z, q1, q2 = x_hip + dt * xd_hip, z + dt * zd, q1 + dt * qd1, q2 + dt * qd2
        s1, c1, s2, c2 = math.sin(q1), math.cos(q1), math.sin(q2), math.cos(q2)
        jx1, jx2, jz1, jz2 = l1 * c1, l2 * c2, l1 * s1, l2 * s2
        depth = self.gh - (z - jx1 - jx2)
        toe_zd = zd + jz1 * qd1 + jz2 * qd2
        liftoff = bool(contact and depth <= 0.0)
        touchdown = bool((not contact) and depth > 0.0 and toe_zd < 0.0)
        contact = bool((contact and not liftoff) or touchdown)
        if touchdown:
            toe_xd = xd_hip + jx1 * qd1 + jx2 * qd2
            xd_hip, zd, qd1, qd2 = self.impact((s1, c1, s2, c2), (jx1, jx2, jz1, jz2), toe_xd, toe_zd,
                                               (xd_hip, zd, qd1, qd2))
            anchor = x_hip + jz1 + jz2
        return (z, zd, q1, q2, qd1, qd2, contact, anchor, x_hip, xd_hip), liftoff, touchdown

    def impact(self, trig: tuple[float, float, float, float], jac: tuple[float, float, float, float],
               toe_xd: float, toe_zd: float, v: tuple[float, float, float, float]) -> tuple[float, ...]:
        """The velocities after a plastic impact that stops the toe in x and z:
        s_d+ = s_d - M^-1 J^T (J M^-1 J^T)^-1 J s_d, J's rows (1, 0, jx1, jx2) and (0, 1, jz1, jz2)."""
        jx1, jx2, jz1, jz2 = jac
        ux = self.solve(*trig, 1.0, 0.0, jx1, jx2)
        uz = self.solve(*trig, 0.0, 1.0, jz1, jz2)
        a_xx = ux[0] + jx1 * ux[2] + jx2 * ux[3]
        a_xz = uz[0] + jx1 * uz[2] + jx2 * uz[3]
        a_zz = uz[1] + jz1 * uz[2] + jz2 * uz[3]
        inv_det = 1.0 / (a_xx * a_zz - a_xz * a_xz)
        lam_x = (a_zz * toe_xd - a_xz * toe_zd) * inv_det
        lam_z = (a_xx * toe_zd - a_xz * toe_xd) * inv_det
        return tuple(vi - uxi * lam_x - uzi * lam_z for vi, uxi, uzi in zip(v, ux, uz))

    def energy_j(self, s: tuple) -> float:
        """Kinetic plus gravitational energy [J], the boom's weight at the hip included."""
        z, zd, q1, q2, qd1, qd2, _, _, _, xd_hip = s
        s1, c1, s2, c2 = math.sin(q1), math.cos(q1), math.sin(q2), math.cos(q2)
        e = self.b12 * (c1 * c2 + s1 * s2)
        kinetic = (0.5 * (self.m_x * xd_hip * xd_hip + self.m_z * zd * zd)
                   + 0.5 * (self.d * qd1 * qd1 + self.f * qd2 * qd2) + e * qd1 * qd2
                   + xd_hip * (self.a1 * c1 * qd1 + self.a2 * c2 * qd2)
                   + zd * (self.a1 * s1 * qd1 + self.a2 * s2 * qd2))
        return kinetic + self.g * (self.a * z - self.a1 * c1 - self.a2 * c2) + self.boom.weight_n * z

    def momentum_x(self, s: tuple) -> float:
        """The horizontal momentum dT/dX_d [kg m/s]: kept in a flight without the boom's friction."""
        _, _, q1, q2, qd1, qd2, _, _, _, xd_hip = s
        return self.m_x * xd_hip + self.a1 * math.cos(q1) * qd1 + self.a2 * math.cos(q2) * qd2
