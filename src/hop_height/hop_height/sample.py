"""The planner's view of one joint state: time, leg length, the hip's height above the toe and
their rates, from the encoders only (leg_pose), and the toe's ground force estimate (contact.py).
Pure Python."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from hop_vmc.actuator import ActuatorParams, current_from_output_torque_1
from hop_vmc.kinematics import LegGeometry, leg_pose


@dataclass(frozen=True)
class Sample:
    """What the planner needs from one joint state: time and the hip's height above the toe."""

    t_s: float
    leg_length_m: float
    hip_height_m: float         # -p_z: the hip above the toe
    trunk_rate_m_s: float       # -p_z_dot: the hip's velocity relative to the toe
    leg_length_rate_m_s: float
    current_abs_max_a: float = 0.0
    contact_force_n: float = math.nan   # the toe's vertical ground force, estimated (contact.py), low-passed [N]
    contact_force_raw_n: float = math.nan   # the same unfiltered: the mean over the interval before t_s [N]
    contact_force_links_raw_n: float = math.nan   # the links' part of it at link scale 1 (contact.py) [N]
    q1_rad: float = math.nan    # the joints (for the COM's place below the hip: flight_arc.py)
    q2_rad: float = math.nan
    qd1_rad_s: float = math.nan
    qd2_rad_s: float = math.nan
    toe_x_m: float = math.nan          # the toe ahead of the hip, and its rate (forward.py: the stance's speed)
    toe_x_rate_m_s: float = math.nan
    leg_angle_rad: float = math.nan    # theta of kinematics.py (> 0: toe ahead)


def current_abs_max_a(actuator: ActuatorParams, effort_nm: Sequence[float], qd_rad_s: Sequence[float]) -> float:
    """The larger motor current of the joints [A] behind the efforts a joint state reports (the
    output torque the driver estimates from each measured current, through the same actuator
    model): what a hop's peak current is read from; NaN without efforts."""
    if not len(effort_nm):
        return math.nan
    return max(abs(current_from_output_torque_1(actuator, float(t), float(w))) for t, w in zip(effort_nm, qd_rad_s))


def sample_from_joints(geometry: LegGeometry, q_rad: np.ndarray, qd_rad_s: np.ndarray, t_s: float,
                       current_abs_max_a: float = 0.0, contact_force_n: float = math.nan,
                       contact_force_raw_n: float = math.nan, contact_force_links_raw_n: float = math.nan) -> Sample:
    """The planner's view of one joint sample: leg length, the hip's height above the toe (-p_z)
    and its rate, the toe's x and the leg's angle, from the encoders only."""
    pose = leg_pose(geometry, float(q_rad[0]), float(q_rad[1]), float(qd_rad_s[0]), float(qd_rad_s[1]))
    return Sample(t_s, pose.polar.length_m, -pose.z_m, -pose.z_rate_m_s, pose.polar.length_rate_m_s, current_abs_max_a,
                  contact_force_n, contact_force_raw_n, contact_force_links_raw_n, float(q_rad[0]), float(q_rad[1]),
                  float(qd_rad_s[0]), float(qd_rad_s[1]), pose.x_m, pose.x_rate_m_s, pose.polar.angle_rad)
