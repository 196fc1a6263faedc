"""An independent model of the leg for the tests: MuJoCo's rigid-body engine on the closed chain.

The parallelogram as MuJoCo sees it: a trunk on a vertical slide joint; the thigh on a hinge at the
hip (q1) with the shank on a hinge at the knee; the crank on a second hinge at the hip (q2) with
the coupler on a hinge at the crank's end; an `equality/connect` closes the loop where the coupler
meets the shank, l4_m behind the knee. Nothing of hop_sim.dynamics is used: the links are bodies
with their mass, centre of mass and inertia, MuJoCo builds M(q), the Coriolis terms and the loop
constraint itself. The rotors are the hinges' armature. The ground is the same penalty law as in
hop_sim.dynamics (ground_force_n), applied at the toe each step, since what is checked here is the
linkage, not a contact model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hop_vmc.config import RobotModel

HINGE_AXIS = "0 -1 0"   # a positive angle turns the downward link towards +x, as in kinematics.py


def mjcf(model: RobotModel, timestep_s: float) -> str:
    g, k = model.geometry, model.links
    rotor = model.actuator.reflected_inertia_kgm2

    def inertial(mass: float, z: float, inertia: float) -> str:
        if mass <= 0.0:
            return ""
        i = max(inertia, 1e-9)
        return f'<inertial pos="0 0 {z}" mass="{mass}" diaginertia="{i} {i} {i}"/>'

    return f"""
<mujoco model="hop_leg">
  <option timestep="{timestep_s}" gravity="0 0 {-model.gravity_m_s2}" integrator="RK4">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="trunk">
      <joint name="z" type="slide" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="{model.trunk_mass_kg}" diaginertia="1 1 1"/>
      <body name="thigh">
        <joint name="q1" type="hinge" axis="{HINGE_AXIS}" armature="{rotor}"/>
        {inertial(k.thigh_kg, -k.thigh_com_m, k.thigh_inertia_kgm2)}
        <body name="shank" pos="0 0 {-g.l1_m}">
          <joint name="knee" type="hinge" axis="{HINGE_AXIS}"/>
          {inertial(k.shank_kg, -k.shank_com_m, k.shank_inertia_kgm2)}
          <body name="foot" pos="0 0 {-g.l2_m}">
            {inertial(model.foot_mass_kg, 0.0, 1e-9)}
            <site name="toe"/>
          </body>
        </body>
      </body>
      <body name="crank">
        <joint name="q2" type="hinge" axis="{HINGE_AXIS}" armature="{rotor}"/>
        {inertial(k.crank_kg, k.crank_com_m, k.crank_inertia_kgm2)}
        <body name="coupler" pos="0 0 {g.l4_m}">
          <joint name="elbow" type="hinge" axis="{HINGE_AXIS}"/>
          {inertial(k.coupler_kg, -k.coupler_com_m, k.coupler_inertia_kgm2)}
        </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <connect body1="coupler" body2="shank" anchor="0 0 {-g.l3_m}" solref="{4 * timestep_s} 1"
             solimp="0.9999 0.9999 0.001"/>
  </equality>
</mujoco>"""


@dataclass
class MujocoLeg:
    """The leg in MuJoCo, stepped with held motor currents and the penalty ground."""

    model: RobotModel
    timestep_s: float = 1e-5

    def __post_init__(self) -> None:
        import mujoco

        self.mj = mujoco
        self.m = mujoco.MjModel.from_xml_string(mjcf(self.model, self.timestep_s))
        self.d = mujoco.MjData(self.m)
        self.dof = {name: self.m.joint(name).dofadr[0] for name in ("z", "q1", "knee", "q2", "elbow")}
        self.shank = self.m.body("shank").id
        self.toe_site = self.m.site("toe").id

    def set_state(self, z: float, q1: float, q2: float, zd: float = 0.0, qd1: float = 0.0, qd2: float = 0.0) -> None:
        d, j = self.d, self.dof
        for name, pos, vel in (("z", z, zd), ("q1", q1, qd1), ("knee", q2 - q1, qd2 - qd1), ("q2", q2, qd2),
                               ("elbow", q1 - q2, qd1 - qd2)):
            d.qpos[self.m.joint(name).qposadr[0]] = pos
            d.qvel[j[name]] = vel
        self.mj.mj_forward(self.m, d)

    def state(self) -> tuple[float, float, float, float, float, float]:
        d, j = self.d, self.dof
        return (float(d.qpos[0]), float(d.qpos[self.m.joint("q1").qposadr[0]]),
                float(d.qpos[self.m.joint("q2").qposadr[0]]),
                float(d.qvel[j["z"]]), float(d.qvel[j["q1"]]), float(d.qvel[j["q2"]]))

    def loop_error_m(self) -> float:
        """How far the shank's and the coupler's ends of the closing joint are apart [m]."""
        g, d = self.model.geometry, self.d
        coupler, shank = self.m.body("coupler").id, self.m.body("shank").id
        end = d.xpos[coupler] + d.xmat[coupler].reshape(3, 3) @ np.array([0.0, 0.0, -g.l3_m])
        hold = d.xpos[shank] + d.xmat[shank].reshape(3, 3) @ np.array([0.0, 0.0, g.l4_m])
        return float(np.linalg.norm(end - hold))

    def step(self, torque_nm: tuple[float, float], ground_force_n: tuple[float, float] = (0.0, 0.0)) -> None:
        d = self.d
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[self.dof["q1"]] = torque_nm[0]
        d.qfrc_applied[self.dof["q2"]] = torque_nm[1]
        if ground_force_n != (0.0, 0.0):
            force = np.array([ground_force_n[0], 0.0, ground_force_n[1]])
            self.mj.mj_applyFT(self.m, d, force, np.zeros(3), d.site_xpos[self.toe_site].copy(), self.shank,
                               d.qfrc_applied)
        self.mj.mj_step(self.m, d)

    def toe(self) -> tuple[float, float]:
        x, _, z = self.d.site_xpos[self.toe_site]
        return float(x), float(z)


def angle_wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))
