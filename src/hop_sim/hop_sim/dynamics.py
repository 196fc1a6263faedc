"""Dynamics of the leg on its vertical rail: the parallelogram as a linkage of rigid bodies (paper
eq. 5-10, with the links' inertia). Vectorised over samples. Pure numpy.

Generalised coordinates s = (z, q1, q2): z is the hip (trunk) height in the world [m], q the joint
angles of kinematics.py. The bodies: the trunk at the hip; the thigh and the coupler, which turn
with q1; the crank and the shank, which turn with q2; the foot, a point mass at the toe; and the
two rotors, whose reflected inertia I_r sits on q1 and q2 (config.LinkParams says where each
centre of mass is). Every body's centre of mass is at (0, z) + a1 u(q1) + a2 u(q2), u(q) = (sin q,
-cos q), so with the constants of RobotModel.mass_terms() (total m, first moments A1, A2, second
moments B11, B22, B12, inertias included) the kinetic energy T = 1/2 s_d^T M(q) s_d has

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, NamedTuple, Sequence

import numpy as np
from numpy.typing import NDArray

from hop_sim.parameters import SPECS
from hop_vmc.actuator import friction_torque_nm, motor_torque_nm
from hop_vmc.config import RobotModel
from hop_vmc.kinematics import inverse_kinematics
from hop_vmc.leg_dynamics import bias_terms, mass_entries
from hop_vmc.parameters import Binding

FloatArray = NDArray[np.float64]

#: A touchdown declared with the toe this far above the ground counts as declared in the air (a
#: bounce off a stiff ground, a fraction of a millimetre, does not): the simulator's check of the
#: planner's phase (hop_sim.node, closed_loop, make robustness) [m].
IN_AIR_CLEARANCE_M = 0.002

#: A flight shorter than this is the foot bouncing on a stiff ground, not a hop (FlightTruth) [s].
BOUNCE_S = 0.02


class _ScalarMath:
    """The numpy functions used below, for one robot in Python floats and bools."""

    sin, cos, tanh = staticmethod(math.sin), staticmethod(math.cos), staticmethod(math.tanh)

    @staticmethod
    def maximum(a: float, b: float) -> float:
        return a if a > b else b

    @staticmethod
    def minimum(a: float, b: float) -> float:
        return a if a < b else b

    @staticmethod
    def clip(a: float, lo: float, hi: float) -> float:
        return lo if a < lo else hi if a > hi else a

    @staticmethod
    def logical_and(a: bool, b: bool) -> bool:
        return bool(a and b)

    @staticmethod
    def logical_or(a: bool, b: bool) -> bool:
        return bool(a or b)

    @staticmethod
    def logical_not(a: bool) -> bool:
        return not a

    @staticmethod
    def where(c: bool, a: Any, b: Any) -> Any:
        return a if c else b

    @staticmethod
    def any(a: bool) -> bool:
        return bool(a)


SCALAR = _ScalarMath()


_GROUND_FIELDS = ("height_m", "stiffness_n_per_m", "damping_ns_per_m", "tangential_stiffness_n_per_m",
                  "tangential_damping_ns_per_m", "friction_coefficient")
#: Each field is ground.<field>: its declaration gives the default and the range
GROUND = Binding(SPECS, {f: (f"ground.{f}", float) for f in _GROUND_FIELDS})


@dataclass(frozen=True)
class GroundParams:
    """The floor under the foot (or the stool)."""

    height_m: float = GROUND.default("height_m")
    stiffness_n_per_m: float = GROUND.default("stiffness_n_per_m")
    damping_ns_per_m: float = GROUND.default("damping_ns_per_m")
    tangential_stiffness_n_per_m: float = GROUND.default("tangential_stiffness_n_per_m")
    tangential_damping_ns_per_m: float = GROUND.default("tangential_damping_ns_per_m")
    friction_coefficient: float = GROUND.default("friction_coefficient")

    def __post_init__(self) -> None:
        GROUND.check(self)


@dataclass(frozen=True)
class PlantState:
    """State of n simulated legs: every field an (n,) array, or a numpy scalar for one leg."""

    z_m: Any
    zd_m_s: Any
    q1_rad: Any
    q2_rad: Any
    qd1_rad_s: Any
    qd2_rad_s: Any
    contact: Any
    anchor_x_m: Any

    @property
    def q_rad(self) -> FloatArray:
        return np.stack((self.q1_rad, self.q2_rad), axis=-1)

    @property
    def qd_rad_s(self) -> FloatArray:
        return np.stack((self.qd1_rad_s, self.qd2_rad_s), axis=-1)

    @property
    def n(self) -> int:
        return int(np.size(self.z_m))

    @classmethod
    def from_joints(cls, z_m: Any, zd_m_s: Any, q_rad: FloatArray, qd_rad_s: FloatArray, contact: Any,
                    anchor_x_m: Any) -> "PlantState":
        q, qd = np.asarray(q_rad, float), np.asarray(qd_rad_s, float)
        return cls(z_m, zd_m_s, q[..., 0], q[..., 1], qd[..., 0], qd[..., 1], contact, anchor_x_m)

    def take(self, index: Any) -> "PlantState":
        """The samples at `index` (a mask or indices) of a batch."""
        return PlantState(*(getattr(self, f.name)[index] for f in fields(self)))

    @staticmethod
    def join(parts: Sequence["PlantState"]) -> "PlantState":
        """Batches one after the other, as one."""
        return PlantState(*(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(PlantState)))

    def scalar(self, i: int = 0) -> "PlantState":
        """Sample i of a batch as a single-robot state of numpy scalars."""
        return PlantState(*(getattr(self, f.name)[i] for f in fields(self)))

    def floats(self, i: int = 0) -> "PlantState":
        """Sample i (or the scalar state itself) as Python floats and a bool, for xp=SCALAR."""
        values = [np.asarray(getattr(self, f.name)).reshape(-1)[i] for f in fields(self)]
        return PlantState(*(bool(v) if f.name == "contact" else float(v) for f, v in zip(fields(self), values)))


class StepInfo(NamedTuple):
    """What happened during one step."""

    grf_z_n: Any        # normal ground reaction on the foot during the step [N]
    touchdown: Any
    liftoff: Any
    kin: Any = None     # the new state's kinematics, for the next step (None after an impact)


def toe_world(model: RobotModel, state: PlantState) -> FloatArray:
    """Toe position in the world (X, Z) [m], shape (..., 2)."""
    k = _kinematics(model, state)
    return np.stack((k.x, k.z), axis=-1)


def rest_state_on_ground(model: RobotModel, ground: GroundParams, leg_length_m: FloatArray,
                         zd_m_s: FloatArray | float = 0.0, penetration_m: FloatArray | float = 0.0) -> PlantState:
    """Legs standing vertically with the toe on (and penetration_m into) the ground, the hip
    leg_length_m above the toe."""
    length = np.atleast_1d(np.asarray(leg_length_m, dtype=float))
    n = length.shape[0]
    q = inverse_kinematics(model.geometry, length, np.zeros(n))
    z = ground.height_m - np.asarray(penetration_m, dtype=float) + length
    return PlantState.from_joints(z, np.broadcast_to(np.asarray(zd_m_s, float), (n,)).copy(), q,
                                  np.zeros((n, 2)), np.ones(n, dtype=bool), np.zeros(n))


def flight_state(model: RobotModel, z_m: FloatArray, leg_length_m: float,
                 zd_m_s: FloatArray | float = 0.0) -> PlantState:
    """Legs in the air at hip height z with a vertical leg of the given length."""
    z = np.atleast_1d(np.asarray(z_m, dtype=float))
    n = z.shape[0]
    q = inverse_kinematics(model.geometry, np.full(n, leg_length_m), np.zeros(n))
    return PlantState.from_joints(z.copy(), np.broadcast_to(np.asarray(zd_m_s, float), (n,)).copy(), q,
                                  np.zeros((n, 2)), np.zeros(n, dtype=bool), np.zeros(n))


class _Kin(NamedTuple):
    """Toe Jacobian columns (d toe / d q_i = (jx_i, jz_i)), toe position and velocity, and the
    joint angles' sines and cosines."""

    jx1: Any
    jx2: Any
    jz1: Any
    jz2: Any
    x: Any
    z: Any
    xd: Any
    zd: Any
    s1: Any
    c1: Any
    s2: Any
    c2: Any


def _kinematics(model: RobotModel, s: PlantState, xp: Any = np) -> _Kin:
    l1, l2 = model.geometry.l1_m, model.geometry.l2_m
    s1, c1, s2, c2 = xp.sin(s.q1_rad), xp.cos(s.q1_rad), xp.sin(s.q2_rad), xp.cos(s.q2_rad)
    jx1, jx2, jz1, jz2 = l1 * c1, l2 * c2, l1 * s1, l2 * s2
    return _Kin(jx1, jx2, jz1, jz2, jz1 + jz2, s.z_m - jx1 - jx2,
                jx1 * s.qd1_rad_s + jx2 * s.qd2_rad_s, s.zd_m_s + jz1 * s.qd1_rad_s + jz2 * s.qd2_rad_s,
                s1, c1, s2, c2)


class _Mass(NamedTuple):
    """The symmetric mass matrix [[a, b, c], [b, d, e], [c, e, f]]."""

    a: Any
    b: Any
    c: Any
    d: Any
    e: Any
    f: Any


def _mass(model: RobotModel, k: _Kin) -> _Mass:
    """M(q) of the module docstring from RobotModel.mass_terms()."""
    return _Mass(*mass_entries(model.mass_terms(), k.s1, k.c1, k.s2, k.c2))


def solve_symmetric3(mm: _Mass, r0: Any, r1: Any, r2: Any) -> tuple[Any, Any, Any]:
    """x = M^-1 r for symmetric 3x3 M by the adjugate, elementwise over the batch. M is positive
    definite here (trunk, foot and rotor masses are all > 0), so the determinant never vanishes."""
    a, b, c, d, e, f = mm
    c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
    c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
    inv_det = 1.0 / (a * c00 + b * c01 + c * c02)
    return ((c00 * r0 + c01 * r1 + c02 * r2) * inv_det, (c01 * r0 + c11 * r1 + c12 * r2) * inv_det,
            (c02 * r0 + c12 * r1 + c22 * r2) * inv_det)


def ground_force_n(ground: GroundParams, contact: Any, anchor_x_m: Any, k: _Kin, xp: Any = np) -> tuple[Any, Any]:
    """Ground reaction (F_x, F_z) on the foot [N]: max(0, k d - c Z_dot) normal, a tangential
    spring-damper to the touchdown point capped at mu F_z; zero without contact."""
    depth = ground.height_m - k.z
    f_z = contact * xp.maximum(ground.stiffness_n_per_m * depth - ground.damping_ns_per_m * k.zd, 0.0)
    f_x = -(ground.tangential_stiffness_n_per_m * (k.x - anchor_x_m) + ground.tangential_damping_ns_per_m * k.xd)
    cap = ground.friction_coefficient * f_z
    return contact * xp.minimum(xp.maximum(f_x, -cap), cap), f_z


def accelerations(model: RobotModel, ground: GroundParams, state: PlantState,
                  current_a: FloatArray, xp: Any = np, kin: _Kin | None = None) -> tuple[Any, Any, Any, Any]:
    """(z_dd, q1_dd, q2_dd, F_z) for the motor currents (..., 2) held over the step (`kin`: the
    state's kinematics when the caller has them)."""
    k = _kinematics(model, state, xp) if kin is None else kin
    f_x, f_z = ground_force_n(ground, state.contact, state.anchor_x_m, k, xp)
    t, g = model.mass_terms(), model.gravity_m_s2
    act = model.actuator
    if xp is np:
        cur = np.asarray(current_a)
        i1, i2, fxp = cur[..., 0], cur[..., 1], None
    else:
        (i1, i2), fxp = current_a, xp
    tau1 = motor_torque_nm(act, i1, fxp) - friction_torque_nm(act, state.qd1_rad_s, fxp)
    tau2 = motor_torque_nm(act, i2, fxp) - friction_torque_nm(act, state.qd2_rad_s, fxp)
    w1, w2 = state.qd1_rad_s * state.qd1_rad_s, state.qd2_rad_s * state.qd2_rad_s
    h0, h1, h2 = bias_terms(t, g, k.s1, k.c1, k.s2, k.c2, w1, w2)
    rail = model.rail_friction_n * xp.tanh(state.zd_m_s / model.rail_friction_velocity_eps_m_s)
    # Q - h - dV/ds of the module docstring
    r0 = f_z - rail - h0
    r1 = tau1 + k.jx1 * f_x + k.jz1 * f_z - h1
    r2 = tau2 + k.jx2 * f_x + k.jz2 * f_z - h2
    zdd, q1dd, q2dd = solve_symmetric3(_mass(model, k), r0, r1, r2)
    return zdd, q1dd, q2dd, f_z


def impact_velocity(model: RobotModel, state: PlantState, xp: Any = np) -> tuple[Any, Any, Any]:
    """Velocities (z_d, q1_d, q2_d) after a completely inelastic impact that stops the foot:
    s_d+ = s_d - M^-1 J_f^T (J_f M^-1 J_f^T)^-1 J_f s_d."""
    k = _kinematics(model, state, xp)
    mm = _mass(model, k)
    ux = solve_symmetric3(mm, 0.0, k.jx1, k.jx2)      # M^-1 times the X row of J_f
    uz = solve_symmetric3(mm, 1.0, k.jz1, k.jz2)      # M^-1 times the Z row
    a_xx = k.jx1 * ux[1] + k.jx2 * ux[2]
    a_xz = k.jx1 * uz[1] + k.jx2 * uz[2]
    a_zz = uz[0] + k.jz1 * uz[1] + k.jz2 * uz[2]
    inv_det = 1.0 / (a_xx * a_zz - a_xz * a_xz)
    lam_x = (a_zz * k.xd - a_xz * k.zd) * inv_det
    lam_z = (a_xx * k.zd - a_xz * k.xd) * inv_det
    return (state.zd_m_s - ux[0] * lam_x - uz[0] * lam_z,
            state.qd1_rad_s - ux[1] * lam_x - uz[1] * lam_z,
            state.qd2_rad_s - ux[2] * lam_x - uz[2] * lam_z)


def step(model: RobotModel, ground: GroundParams, state: PlantState, current_a: FloatArray,
         dt_s: float, xp: Any = np, kin: _Kin | None = None) -> tuple[PlantState, StepInfo]:
    """Advance by dt_s with the motor currents held (semi-implicit Euler plus events). With
    xp=SCALAR the state is one robot in Python floats and current_a two floats. `kin`: the last
    step's StepInfo.kin of this same state (saves computing them again; the same numbers)."""
    zdd, q1dd, q2dd, f_z = accelerations(model, ground, state, current_a, xp, kin)
    zd = state.zd_m_s + dt_s * zdd
    qd1 = state.qd1_rad_s + dt_s * q1dd
    qd2 = state.qd2_rad_s + dt_s * q2dd
    new = PlantState(state.z_m + dt_s * zd, zd, state.q1_rad + dt_s * qd1, state.q2_rad + dt_s * qd2,
                     qd1, qd2, state.contact, state.anchor_x_m)
    return _events(model, ground, state, new, f_z, xp)


def flight_step(model: RobotModel, ground: GroundParams, state: PlantState, current_a: FloatArray, dt_s: float,
                acc: tuple[Any, Any, Any] | None = None) -> tuple[PlantState, StepInfo, tuple[Any, Any, Any] | None]:
    """Advance a batch whose feet are off the ground by dt_s (velocity Verlet, second order: the
    free flight needs no stiff contact resolved, so a longer step than step()'s keeps the apex to a
    fraction of a millimetre). `acc`: the accelerations the last flight_step returned for this
    state (None: computed). Events as step(); returns (state, info, accelerations at the new state
    with its predicted velocities, or None after an impact)."""
    if acc is None:
        acc = accelerations(model, ground, state, current_a)[:3]
    zdd, q1dd, q2dd = acc
    h = 0.5 * dt_s
    vz, v1, v2 = state.zd_m_s + h * zdd, state.qd1_rad_s + h * q1dd, state.qd2_rad_s + h * q2dd
    moved = PlantState(state.z_m + dt_s * vz, vz + h * zdd, state.q1_rad + dt_s * v1, state.q2_rad + dt_s * v2,
                       v1 + h * q1dd, v2 + h * q2dd, state.contact, state.anchor_x_m)
    k = _kinematics(model, moved)
    zdd, q1dd, q2dd, f_z = accelerations(model, ground, moved, current_a, np, k)
    new = PlantState(moved.z_m, vz + h * zdd, moved.q1_rad, moved.q2_rad, v1 + h * q1dd, v2 + h * q2dd,
                     state.contact, state.anchor_x_m)
    # the same positions: only the toe's velocity changes
    k = k._replace(xd=k.jx1 * new.qd1_rad_s + k.jx2 * new.qd2_rad_s,
                   zd=new.zd_m_s + k.jz1 * new.qd1_rad_s + k.jz2 * new.qd2_rad_s)
    new, info = _events(model, ground, state, new, f_z, np, k)
    return new, info, ((zdd, q1dd, q2dd) if info.kin is not None else None)


def _events(model: RobotModel, ground: GroundParams, state: PlantState, new: PlantState, f_z: Any,
            xp: Any, kin: _Kin | None = None) -> tuple[PlantState, StepInfo]:
    """Liftoff and touchdown between `state` and `new` (the foot leaving or entering the ground),
    with the inelastic impact of a touchdown applied (`kin`: new's kinematics, if known)."""
    zd, qd1, qd2 = new.zd_m_s, new.qd1_rad_s, new.qd2_rad_s
    k = _kinematics(model, new, xp) if kin is None else kin
    depth = ground.height_m - k.z
    liftoff = xp.logical_and(state.contact, depth <= 0.0)
    touchdown = xp.logical_and(xp.logical_not(state.contact), xp.logical_and(depth > 0.0, k.zd < 0.0))
    contact = xp.logical_or(xp.logical_and(state.contact, xp.logical_not(liftoff)), touchdown)
    if xp.any(touchdown):
        zd_p, qd1_p, qd2_p = impact_velocity(model, new, xp)
        new = PlantState(new.z_m, xp.where(touchdown, zd_p, zd), new.q1_rad, new.q2_rad,
                         xp.where(touchdown, qd1_p, qd1), xp.where(touchdown, qd2_p, qd2), contact,
                         xp.where(touchdown, k.x, state.anchor_x_m))
        if xp is np and np.ndim(state.z_m) == 0:
            new = PlantState(*(v[()] for v in (new.z_m, new.zd_m_s, new.q1_rad, new.q2_rad, new.qd1_rad_s,
                                               new.qd2_rad_s, new.contact, new.anchor_x_m)))
        return new, StepInfo(f_z, touchdown, liftoff)
    new = PlantState(new.z_m, zd, new.q1_rad, new.q2_rad, qd1, qd2, contact, state.anchor_x_m)
    return new, StepInfo(f_z, touchdown, liftoff, k)


def mechanical_energy_j(model: RobotModel, state: PlantState) -> Any:
    """Kinetic plus gravitational energy of trunk, links, foot and rotors [J] (no spring terms):
    1/2 s_d^T M s_d + g (m z - A1 c1 - A2 c2)."""
    k = _kinematics(model, state)
    a, b, c, d, e, f = _mass(model, k)
    t = model.mass_terms()
    v0, v1, v2 = state.zd_m_s, state.qd1_rad_s, state.qd2_rad_s
    kinetic = 0.5 * (a * v0 * v0 + d * v1 * v1 + f * v2 * v2) + b * v0 * v1 + c * v0 * v2 + e * v1 * v2
    return kinetic + model.gravity_m_s2 * (t.total * state.z_m - t.a1 * k.c1 - t.a2 * k.c2)


def ground_energy_j(ground: GroundParams, model: RobotModel, state: PlantState) -> Any:
    """Energy stored in the ground spring under feet in contact [J]."""
    depth = np.maximum(ground.height_m - _kinematics(model, state).z, 0.0)
    return state.contact * 0.5 * ground.stiffness_n_per_m * depth ** 2


def lossless(model: RobotModel) -> RobotModel:
    """The same robot with every friction removed (for the energy cross-checks)."""
    actuator = replace(model.actuator, viscous_friction_nms_per_rad=0.0, static_friction_nm=0.0)
    return replace(model, actuator=actuator, rail_friction_n=0.0)


class ScalarDynamics:
    """step() for one robot with the constants hoisted and the state a plain tuple
    (z, zd, q1, q2, qd1, qd2, contact, anchor_x): the same equations in the same floating-point
    order as step(xp=SCALAR), so the same numbers to the last bit (tests/test_dynamics.py), at a
    fraction of the cost (no function call per term; bench/dynamics_step.py). The simulator node runs this;
    step() stays the reference and the batch implementation."""

    def __init__(self, model: RobotModel, ground: GroundParams) -> None:
        act = model.actuator
        self.l1, self.l2 = model.geometry.l1_m, model.geometry.l2_m
        self.g = model.gravity_m_s2
        self.terms = t = model.mass_terms()
        self.tpa, self.limit = act.torque_per_amp_nm_per_a, act.current_limit_a
        self.b_visc, self.s_stat, self.eps_q = (act.viscous_friction_nms_per_rad, act.static_friction_nm,
                                                act.friction_velocity_eps_rad_s)
        self.rail, self.eps_z = model.rail_friction_n, model.rail_friction_velocity_eps_m_s
        self.gh, self.gk, self.gc = ground.height_m, ground.stiffness_n_per_m, ground.damping_ns_per_m
        self.gkt, self.gct, self.mu = (ground.tangential_stiffness_n_per_m, ground.tangential_damping_ns_per_m,
                                       ground.friction_coefficient)
        self.a, self.d, self.f = t.total, t.b11, t.b22
        self.a1, self.a2, self.b12 = t.a1, t.a2, t.b12
        self.normal_force_n = 0.0   # the ground's normal force during the last step [N]

    def step(self, s: tuple, i1: float, i2: float, dt: float) -> tuple[tuple, bool, bool]:
        """One step of dt with currents i1, i2 held: (new state, liftoff, touchdown); the normal
        force during the step is left in normal_force_n."""
        z, zd, q1, q2, qd1, qd2, contact, anchor = s
        l1, l2, g = self.l1, self.l2, self.g
        sin, cos, tanh = math.sin, math.cos, math.tanh
        # kinematics
        s1, c1, s2, c2 = sin(q1), cos(q1), sin(q2), cos(q2)
        jx1, jx2, jz1, jz2 = l1 * c1, l2 * c2, l1 * s1, l2 * s2
        x, zt = jz1 + jz2, z - jx1 - jx2
        xd, ztd = jx1 * qd1 + jx2 * qd2, zd + jz1 * qd1 + jz2 * qd2
        # ground
        depth = self.gh - zt
        fn = self.gk * depth - self.gc * ztd
        f_z = contact * (fn if fn > 0.0 else 0.0)
        self.normal_force_n = f_z
        f_x = -(self.gkt * (x - anchor) + self.gct * xd)
        cap = self.mu * f_z
        f_x = f_x if f_x > -cap else -cap
        f_x = contact * (cap if f_x > cap else f_x)
        # torques
        lim = self.limit
        i1 = -lim if i1 < -lim else lim if i1 > lim else i1
        i2 = -lim if i2 < -lim else lim if i2 > lim else i2
        tau1 = self.tpa * i1 - (self.b_visc * qd1 + self.s_stat * tanh(qd1 / self.eps_q))
        tau2 = self.tpa * i2 - (self.b_visc * qd2 + self.s_stat * tanh(qd2 / self.eps_q))
        w1, w2 = qd1 * qd1, qd2 * qd2
        # bias_terms() written out (a call per term costs more than the step's arithmetic)
        s12 = s1 * c2 - c1 * s2
        a1, a2, b12 = self.a1, self.a2, self.b12
        h0 = self.a * g + (a1 * c1 * w1 + a2 * c2 * w2)
        h1 = a1 * g * s1 + b12 * s12 * w2
        h2 = a2 * g * s2 - b12 * s12 * w1
        rail = self.rail * tanh(zd / self.eps_z)
        r0 = f_z - rail - h0
        r1 = tau1 + jx1 * f_x + jz1 * f_z - h1
        r2 = tau2 + jx2 * f_x + jz2 * f_z - h2
        zdd, q1dd, q2dd = self._solve(s1, c1, s2, c2, r0, r1, r2)
        # semi-implicit Euler
        zd = zd + dt * zdd
        qd1 = qd1 + dt * q1dd
        qd2 = qd2 + dt * q2dd
        z, q1, q2 = z + dt * zd, q1 + dt * qd1, q2 + dt * qd2
        # events
        s1, c1, s2, c2 = sin(q1), cos(q1), sin(q2), cos(q2)
        jx1, jx2, jz1, jz2 = l1 * c1, l2 * c2, l1 * s1, l2 * s2
        x, zt = jz1 + jz2, z - jx1 - jx2
        xd, ztd = jx1 * qd1 + jx2 * qd2, zd + jz1 * qd1 + jz2 * qd2
        depth = self.gh - zt
        liftoff = bool(contact and depth <= 0.0)
        touchdown = bool((not contact) and (depth > 0.0 and ztd < 0.0))
        contact = bool((contact and not liftoff) or touchdown)
        if touchdown:
            zd, qd1, qd2 = self._impact((s1, c1, s2, c2), (jx1, jx2, jz1, jz2), xd, ztd, zd, qd1, qd2)
            anchor = x
        return (z, zd, q1, q2, qd1, qd2, contact, anchor), liftoff, touchdown

    def _impact(self, trig: tuple[float, float, float, float], jac: tuple[float, float, float, float], xd: float,
                ztd: float, zd: float, qd1: float, qd2: float) -> tuple[float, float, float]:
        """The velocities after a plastic impact of the foot (impact_velocity() written out)."""
        s1, c1, s2, c2 = trig
        jx1, jx2, jz1, jz2 = jac
        ux0, ux1, ux2 = self._solve(s1, c1, s2, c2, 0.0, jx1, jx2)
        uz0, uz1, uz2 = self._solve(s1, c1, s2, c2, 1.0, jz1, jz2)
        a_xx = jx1 * ux1 + jx2 * ux2
        a_xz = jx1 * uz1 + jx2 * uz2
        a_zz = uz0 + jz1 * uz1 + jz2 * uz2
        inv_det = 1.0 / (a_xx * a_zz - a_xz * a_xz)
        lam_x = (a_zz * xd - a_xz * ztd) * inv_det
        lam_z = (a_xx * ztd - a_xz * xd) * inv_det
        return (zd - ux0 * lam_x - uz0 * lam_z, qd1 - ux1 * lam_x - uz1 * lam_z,
                qd2 - ux2 * lam_x - uz2 * lam_z)

    def _solve(self, s1: float, c1: float, s2: float, c2: float,
               r0: float, r1: float, r2: float) -> tuple[float, float, float]:
        """solve_symmetric3 with the mass matrix of _mass()."""
        a, b, c, d, e, f = self.a, self.a1 * s1, self.a2 * s2, self.d, self.b12 * (c1 * c2 + s1 * s2), self.f
        c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
        c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
        inv_det = 1.0 / (a * c00 + b * c01 + c * c02)
        return ((c00 * r0 + c01 * r1 + c02 * r2) * inv_det, (c01 * r0 + c11 * r1 + c12 * r2) * inv_det,
                (c02 * r0 + c12 * r1 + c22 * r2) * inv_det)


@dataclass(frozen=True)
class Sensing:
    """What the encoders do to the true joint state (sim.yaml's sim.encoder_noise_rad,
    sim.velocity_noise_rad_s, sim.encoder_counts_per_rev): the simulator node and closed_loop."""

    angle_noise_rad: float = 0.0
    velocity_noise_rad_s: float = 0.0
    counts_per_rev: float = 0.0    # 0: no quantisation
    seed: int = 1

    def measure(self, rng: np.random.Generator, q_rad: FloatArray, qd_rad_s: FloatArray) -> tuple[FloatArray,
                                                                                                  FloatArray]:
        """(q, q_d) as measured: white noise on both, then q quantised to the encoder's counts."""
        q, qd = np.asarray(q_rad, dtype=float), np.asarray(qd_rad_s, dtype=float)
        if self.angle_noise_rad > 0.0:
            q = q + rng.normal(0.0, self.angle_noise_rad, q.shape)
        if self.velocity_noise_rad_s > 0.0:
            qd = qd + rng.normal(0.0, self.velocity_noise_rad_s, qd.shape)
        if self.counts_per_rev > 0.0:
            resolution = 2.0 * math.pi / self.counts_per_rev
            q = np.round(q / resolution) * resolution
        return q, qd


class FlightTruth:
    """The true hop of one simulated robot, step by step: the physical liftoff (the end of the last
    step with a normal force before the foot left the surface), the apex, and the rise of the
    trunk from the one to the other once the flight has ended in a touchdown. A flight shorter
    than BOUNCE_S is a bounce of the landing foot: it leaves the landing's rise and time as they were."""

    def __init__(self) -> None:
        self.rise_m = math.nan          # of the last completed flight
        self.liftoff_s = math.nan       # the last physical liftoff
        self.touchdown_s = math.nan     # the last touchdown
        self._loaded = (math.nan, math.nan)   # (t, z) at the end of the last loaded step
        self._lo_z = math.nan
        self._lo_t = math.nan
        self._apex = -math.inf

    def forget_flight(self) -> None:
        """The flight under way is no hop (the robot was lifted onto a raised ground)."""
        self._lo_z, self._apex = math.nan, -math.inf

    def update(self, t_s: float, z_m: float, contact: bool, normal_force_n: float, liftoff: bool,
               touchdown: bool) -> None:
        """After one step ending at t_s: the trunk height, the contact flag, the normal force
        during the step and the step's events."""
        if contact and normal_force_n > 0.0:
            self._loaded = (t_s, z_m)
        if liftoff:
            t_lo, z_lo = self._loaded if math.isfinite(self._loaded[0]) else (t_s, z_m)
            self.liftoff_s, self._lo_t, self._lo_z, self._apex = t_lo, t_lo, z_lo, z_m
        if not contact and math.isfinite(self._lo_z):
            self._apex = max(self._apex, z_m)
        if touchdown:
            bounce = t_s - self._lo_t < BOUNCE_S
            if math.isfinite(self._lo_z) and not bounce:
                self.rise_m, self.touchdown_s = self._apex - self._lo_z, t_s
            elif not math.isfinite(self._lo_z):
                self.touchdown_s = t_s
            self._lo_z = math.nan
            self._loaded = (math.nan, math.nan)
