"""The leg as MuJoCo models it, a plant the project did not write (sim.engine: "mujoco").

The closed chain as MuJoCo bodies: the trunk on a vertical slide joint with Coulomb friction
(frictionloss), the thigh (q1) and the crank (q2) on hinges at the hip with the rotors as armature
and the actuator's viscous and static friction (damping, frictionloss), the shank and the coupler
on passive hinges closed by an equality constraint; a rubber ball foot (a sphere) on a floor plane,
in contact through MuJoCo's own soft constraint (solref/solimp, friction), not hop_sim.dynamics'
penalty law. Nothing of hop_sim.dynamics is used. The ground height is where the ball's centre is
when it touches (the floor plane one radius lower), so heights mean what they mean elsewhere.
`MujocoDynamics.step` has ScalarDynamics' interface; MuJoCo's state is its own and the tuple is
what it shows. mujoco is imported only here (an optional dependency: requirements.txt).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hop_sim.dynamics import GroundParams, ScalarDynamics
from hop_sim.parameters import SPECS
from hop_sim.planar import BoomParams, PlanarDynamics
from hop_vmc.config import RobotModel
from hop_vmc.parameters import Binding, tuple_of

HINGE_AXIS = "0 -1 0"   # a positive angle turns the downward link towards +x, as in kinematics.py
JOINTS = ("z", "q1", "knee", "q2", "elbow")
#: A contact whose tangential force is this share of the friction cone's or more is sliding
SLIP_CONE = 0.99
#: The loop-closing constraint's solref time constant, in time steps (the linkage check's too)
LOOP_TIMECONST_STEPS = 4.0

_FLOATS = ("foot_radius_m", "contact_timeconst_s", "contact_dampratio", "passive_damping_nms_per_rad",
           "friction_timeconst_s")
MUJOCO = Binding(SPECS, {**{f: (f"mujoco.{f}", float) for f in _FLOATS},
                         "contact_solimp": ("mujoco.contact_solimp", tuple_of(float))})


@dataclass(frozen=True)
class MujocoParams:
    """What MuJoCo's plant has that robot.yaml's model has not (sim.yaml's mujoco.*; the defaults
    and ranges are their declarations')."""

    foot_radius_m: float = MUJOCO.default("foot_radius_m")
    contact_timeconst_s: float = MUJOCO.default("contact_timeconst_s")   # solref[0]
    contact_dampratio: float = MUJOCO.default("contact_dampratio")       # solref[1]
    contact_solimp: tuple[float, ...] = MUJOCO.default("contact_solimp")
    passive_damping_nms_per_rad: float = MUJOCO.default("passive_damping_nms_per_rad")   # knee and elbow
    friction_timeconst_s: float = MUJOCO.default("friction_timeconst_s")   # solreffriction of the dry friction

    def __post_init__(self) -> None:
        MUJOCO.check(self)
        if len(self.contact_solimp) != 3 or not 0.0 < self.contact_solimp[0] <= self.contact_solimp[1] < 1.0:
            raise ValueError(f"mujoco.contact_solimp must be (d0, dwidth, width), 0 < d0 <= dwidth < 1: "
                             f"{self.contact_solimp}")


def _inertial(mass: float, z: float, inertia: float) -> str:
    if mass <= 0.0:
        return ""
    i = max(inertia, 1e-9)
    return f'<inertial pos="0 0 {z}" mass="{mass}" diaginertia="{i} {i} {i}"/>'


def _plant_parts(model: RobotModel, contact: MujocoParams | None) -> tuple[str, str, str, str, str, str]:
    """(rail, hinge, passive hinge attributes, floor, foot, option) of the MJCF."""
    if contact is None:
        return "", "", "", "", "", 'integrator="RK4"><flag contact="disable"/>'
    act, c = model.actuator, contact
    # MuJoCo's dry friction is a soft constraint: it drives the velocity to zero within its time
    # constant, so below about g x that time constant it no longer acts as Coulomb friction
    # (with the default 0.02 s it pushed the trunk up from 0.09 m/s before the apex)
    dry = f'solreffriction="{c.friction_timeconst_s} 1"'
    surface = (f'solref="{c.contact_timeconst_s} {c.contact_dampratio}" '
               f'solimp="{" ".join(str(v) for v in c.contact_solimp)}"')
    return (f'frictionloss="{model.rail_friction_n}" {dry}',
            f'damping="{act.viscous_friction_nms_per_rad}" frictionloss="{act.static_friction_nm}" {dry}',
            f'damping="{c.passive_damping_nms_per_rad}"',
            f'<geom name="floor" type="plane" size="0 0 1" pos="0 0 {-c.foot_radius_m}" {surface}/>',
            f'<geom name="ball" type="sphere" size="{c.foot_radius_m}" mass="0" condim="3" {surface}/>',
            'integrator="implicitfast">')


def mjcf(model: RobotModel, timestep_s: float, contact: MujocoParams | None = None,
         boom: BoomParams | None = None) -> str:
    """The leg's MJCF. contact None: no ground, no friction anywhere, RK4 (the linkage alone, for
    the cross-check of hop_sim.dynamics in tests/test_mujoco.py); else the full plant, its floor at
    a ground height of 0. boom: the trunk on a planar boom, a slide joint in x too (with the boom's
    friction; its mass rides on the trunk, MujocoDynamics takes off the part of its weight the hip
    does not carry)."""
    g, k = model.geometry, model.links
    rotor = model.actuator.reflected_inertia_kgm2
    rail, hinge, passive, floor, foot, option = _plant_parts(model, contact)
    slide_x, boom_kg = "", 0.0
    if boom is not None and contact is not None:
        slide_x = (f'<joint name="x" type="slide" axis="1 0 0" frictionloss="{boom.friction_n}" '
                   f'solreffriction="{contact.friction_timeconst_s} 1"/>')
        boom_kg = boom.mass_kg
    return f"""
<mujoco model="hop_leg">
  <option timestep="{timestep_s}" gravity="0 0 {-model.gravity_m_s2}" {option}
  </option>
  <worldbody>
    {floor}
    <body name="trunk">
      {slide_x}
      <joint name="z" type="slide" axis="0 0 1" {rail}/>
      <inertial pos="0 0 0" mass="{model.trunk_mass_kg + boom_kg}" diaginertia="1 1 1"/>
      <body name="thigh">
        <joint name="q1" type="hinge" axis="{HINGE_AXIS}" armature="{rotor}" {hinge}/>
        {_inertial(k.thigh_kg, -k.thigh_com_m, k.thigh_inertia_kgm2)}
        <body name="shank" pos="0 0 {-g.l1_m}">
          <joint name="knee" type="hinge" axis="{HINGE_AXIS}" {passive}/>
          {_inertial(k.shank_kg, -k.shank_com_m, k.shank_inertia_kgm2)}
          <body name="foot" pos="0 0 {-g.l2_m}">
            {_inertial(model.foot_mass_kg, 0.0, 1e-9)}
            <site name="toe"/>
            {foot}
          </body>
        </body>
      </body>
      <body name="crank">
        <joint name="q2" type="hinge" axis="{HINGE_AXIS}" armature="{rotor}" {hinge}/>
        {_inertial(k.crank_kg, k.crank_com_m, k.crank_inertia_kgm2)}
        <body name="coupler" pos="0 0 {g.l4_m}">
          <joint name="elbow" type="hinge" axis="{HINGE_AXIS}" {passive}/>
          {_inertial(k.coupler_kg, -k.coupler_com_m, k.coupler_inertia_kgm2)}
        </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <connect body1="coupler" body2="shank" anchor="0 0 {-g.l3_m}"
             solref="{LOOP_TIMECONST_STEPS * timestep_s} 1"
             solimp="0.9999 0.9999 0.001"/>
  </equality>
</mujoco>"""


def loop_error_m(m: Any, d: Any, geometry: Any) -> float:
    """How far the shank's and the coupler's ends of the closing joint are apart in MuJoCo [m]."""
    coupler, shank = m.body("coupler").id, m.body("shank").id
    end = d.xpos[coupler] + d.xmat[coupler].reshape(3, 3) @ np.array([0.0, 0.0, -geometry.l3_m])
    hold = d.xpos[shank] + d.xmat[shank].reshape(3, 3) @ np.array([0.0, 0.0, geometry.l4_m])
    return float(np.linalg.norm(end - hold))


class MujocoDynamics:
    """One leg in MuJoCo, stepped with held currents: ScalarDynamics' step() and normal_force_n.
    The state tuple (z, zd, q1, q2, qd1, qd2, contact, toe_x), with a boom (x, xd) after it, is
    read from MuJoCo after each step; a state other than the last one returned (the initial state,
    a robot lifted onto a raised ground) is written into MuJoCo first."""

    def __init__(self, model: RobotModel, ground: GroundParams, params: MujocoParams, timestep_s: float,
                 boom: BoomParams | None = None) -> None:
        import mujoco

        self._mj = mujoco
        self.model, self.params, self.boom = model, params, boom
        self.m = mujoco.MjModel.from_xml_string(mjcf(model, timestep_s, params, boom))
        self.d = mujoco.MjData(self.m)
        self._qpos = [self.m.joint(n).qposadr[0] for n in JOINTS]
        self._dof = [self.m.joint(n).dofadr[0] for n in JOINTS]
        self._x = (self.m.joint("x").qposadr[0], self.m.joint("x").dofadr[0]) if boom is not None else None
        # the boom's weight the hip does not carry, held up (its mass rides on the trunk in MuJoCo)
        self._lift_n = boom.mass_kg * model.gravity_m_s2 - boom.weight_n if boom is not None else 0.0
        self._floor = self.m.geom("floor").id
        self._ball = self.m.geom("ball").id
        self._toe = self.m.site("toe").id
        self._tpa, self._limit = model.actuator.torque_per_amp_nm_per_a, model.actuator.current_limit_a
        self._force = np.zeros(6)
        self.slip_steps = 0
        self._last: tuple | None = None
        self.normal_force_n = 0.0
        self.set_ground(ground)

    def set_ground(self, ground: GroundParams) -> None:
        """Move the floor to ground.height_m (the ball's centre on it) with its friction; the
        leg's state stays."""
        self.ground = ground
        self.m.geom_pos[self._floor][2] = ground.height_m - self.params.foot_radius_m
        self.m.geom_friction[self._ball][0] = ground.friction_coefficient
        self.m.geom_friction[self._floor][0] = ground.friction_coefficient
        self._mj.mj_forward(self.m, self.d)

    def set_state(self, s: tuple) -> None:
        z, zd, q1, q2, qd1, qd2 = (float(v) for v in s[:6])
        d, qp, dof = self.d, self._qpos, self._dof
        for i, pos, vel in ((0, z, zd), (1, q1, qd1), (2, q2 - q1, qd2 - qd1), (3, q2, qd2), (4, q1 - q2, qd1 - qd2)):
            d.qpos[qp[i]], d.qvel[dof[i]] = pos, vel
        if self._x is not None and len(s) >= 10:
            d.qpos[self._x[0]], d.qvel[self._x[1]] = float(s[8]), float(s[9])
        self._mj.mj_forward(self.m, d)

    def _normal_force(self) -> float:
        """The ball's normal force [N]; a step whose tangential force reaches the friction cone
        (SLIP_CONE of mu times the normal) counts in slip_steps."""
        d, total, tangential = self.d, 0.0, 0.0
        for i in range(d.ncon):
            con = d.contact[i]
            if self._ball in (con.geom1, con.geom2):
                self._mj.mj_contactForce(self.m, d, i, self._force)
                total += self._force[0]
                tangential += math.hypot(self._force[1], self._force[2])
        if total > 0.0 and tangential >= SLIP_CONE * self.ground.friction_coefficient * total:
            self.slip_steps += 1
        return total

    def step(self, s: tuple, i1: float, i2: float, dt: float) -> tuple[tuple, bool, bool]:
        if s != self._last:
            self.set_state(s)
        if dt != self.m.opt.timestep:
            self.m.opt.timestep = dt
        lim, d, dof = self._limit, self.d, self._dof
        d.qfrc_applied[dof[1]] = self._tpa * min(max(i1, -lim), lim)
        d.qfrc_applied[dof[3]] = self._tpa * min(max(i2, -lim), lim)
        d.qfrc_applied[dof[0]] = self._lift_n
        before = bool(s[6])
        self._mj.mj_step(self.m, d)
        self.normal_force_n = fn = self._normal_force()
        contact = fn > 0.0
        qp = self._qpos
        out = (float(d.qpos[qp[0]]), float(d.qvel[dof[0]]), float(d.qpos[qp[1]]), float(d.qpos[qp[3]]),
               float(d.qvel[dof[1]]), float(d.qvel[dof[3]]), contact, float(d.site_xpos[self._toe][0]))
        if self._x is not None:
            out += (float(d.qpos[self._x[0]]), float(d.qvel[self._x[1]]))
        self._last = out
        return out, before and not contact, contact and not before

    def loop_error_m(self) -> float:
        return loop_error_m(self.m, self.d, self.model.geometry)

def plant_dynamics(model: RobotModel, ground: GroundParams, dt_s: float, mujoco: MujocoParams | None = None,
                   previous: Any = None, boom: BoomParams | None = None) -> Any:
    """The plant's integrator: hop_sim.dynamics' ScalarDynamics, or MuJoCo's leg with `mujoco`;
    with `boom` the trunk on a planar boom (hop_sim.planar's, or MuJoCo's with a slide joint in x).
    With `previous` (a ground that moved) MuJoCo's leg keeps its state and only its floor moves."""
    if mujoco is None:
        return ScalarDynamics(model, ground) if boom is None else PlanarDynamics(model, ground, boom)
    if isinstance(previous, MujocoDynamics):
        previous.set_ground(ground)
        return previous
    return MujocoDynamics(model, ground, mujoco, dt_s, boom)
