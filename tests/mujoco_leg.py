"""An independent model of the leg for the tests: MuJoCo's rigid-body engine on the closed chain.

The parallelogram as MuJoCo sees it: a trunk on a vertical slide joint; the thigh on a hinge at the
hip (q1) with the shank on a hinge at the knee; the crank on a second hinge at the hip (q2) with
the coupler on a hinge at the crank's end; an `equality/connect` closes the loop where the coupler
meets the shank, l4_m behind the knee (hop_sim.mujoco_plant.mjcf without its contact and friction).
Nothing of hop_sim.dynamics is used: the links are bodies with their mass, centre of mass and
inertia, MuJoCo builds M(q), the Coriolis terms and the loop constraint itself. The rotors are the
hinges' armature. The ground is the same penalty law as in hop_sim.dynamics (ground_force_n),
applied at the toe each step, since what is checked here is the linkage, not a contact model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hop_sim.mujoco_plant import loop_error_m, mjcf
from hop_vmc.config import RobotModel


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
        return loop_error_m(self.m, self.d, self.model.geometry)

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

