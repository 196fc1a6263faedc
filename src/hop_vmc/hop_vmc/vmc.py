"""Virtual model control of the leg (paper eq. 11, 12). Pure numpy.

The leg behaves as a polar spring-damper:

    f_l     = k_l (l0 - l) - c_l l_dot                (radial force along the leg [N])
    tau_th  = k_th (th0 - th) - c_th th_dot           (torque about the hip [N m])
    tau_S   = J_P^T [f_l, tau_th]                     (joint torques [N m], eq. 12)

and the joint torques become motor currents through the actuator model, saturated at its limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from hop_vmc.actuator import ActuatorParams, current_for_torque, current_for_torque_1
from hop_vmc.kinematics import LegGeometry, LegPolar, check_in_workspace, leg_polar, leg_pose, polar_jacobian
from hop_vmc.parameters import SPECS, Binding

FloatArray = NDArray[np.float64]

#: Field order of /hop/vmc_target (also the labels of its layout).
VMC_TARGET_FIELDS: tuple[str, ...] = (
    "leg_length_m", "leg_angle_rad", "k_length_n_per_m", "c_length_ns_per_m",
    "k_angle_nm_per_rad", "c_angle_nms_per_rad",
)


_LIMIT_FIELDS = ("max_k_length_n_per_m", "max_c_length_ns_per_m", "max_k_angle_nm_per_rad", "max_c_angle_nms_per_rad")
#: Each field is vmc_limits.<field>: its declaration gives the default and the range
LIMITS = Binding(SPECS, {f: (f"vmc_limits.{f}", float) for f in _LIMIT_FIELDS})


@dataclass(frozen=True)
class VmcLimits:
    """Largest gains a target may ask for (a guard against typos and corrupt messages)."""

    max_k_length_n_per_m: float = LIMITS.default("max_k_length_n_per_m")
    max_c_length_ns_per_m: float = LIMITS.default("max_c_length_ns_per_m")
    max_k_angle_nm_per_rad: float = LIMITS.default("max_k_angle_nm_per_rad")
    max_c_angle_nms_per_rad: float = LIMITS.default("max_c_angle_nms_per_rad")

    def __post_init__(self) -> None:
        LIMITS.check(self)


@dataclass(frozen=True)
class VmcTarget:
    """Set point and gains of the virtual spring-damper (one row of /hop/vmc_target)."""

    leg_length_m: float
    leg_angle_rad: float
    k_length_n_per_m: float
    c_length_ns_per_m: float
    k_angle_nm_per_rad: float
    c_angle_nms_per_rad: float

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not np.isfinite(value):
                raise ValueError(f"VmcTarget.{f.name} must be finite, got {value}")
        for name in VMC_TARGET_FIELDS[2:]:
            if getattr(self, name) < 0.0:
                raise ValueError(f"VmcTarget.{name} must be >= 0, got {getattr(self, name)}")

    def as_tuple(self) -> tuple[float, ...]:
        return tuple(float(getattr(self, name)) for name in VMC_TARGET_FIELDS)

    @classmethod
    def from_sequence(cls, values: "list[float] | tuple[float, ...] | FloatArray") -> "VmcTarget":
        if len(values) != len(VMC_TARGET_FIELDS):
            raise ValueError(f"a VMC target has {len(VMC_TARGET_FIELDS)} values "
                             f"{VMC_TARGET_FIELDS}, got {len(values)}")
        return cls(*(float(v) for v in values))


def validate_target(target: VmcTarget, geometry: LegGeometry, limits: VmcLimits) -> None:
    """Raise ValueError (WorkspaceError for the pose) if the target is not safe to apply."""
    check_in_workspace(geometry, target.leg_length_m, target.leg_angle_rad)
    pairs = (("k_length_n_per_m", limits.max_k_length_n_per_m),
             ("c_length_ns_per_m", limits.max_c_length_ns_per_m),
             ("k_angle_nm_per_rad", limits.max_k_angle_nm_per_rad),
             ("c_angle_nms_per_rad", limits.max_c_angle_nms_per_rad))
    for name, limit in pairs:
        if getattr(target, name) > limit:
            raise ValueError(f"VmcTarget.{name} = {getattr(target, name)} above the limit {limit}")


class VmcOutput(NamedTuple):
    """Everything one VMC evaluation yields."""

    leg: LegPolar
    force_length_n: FloatArray
    torque_angle_nm: FloatArray
    tau_joint_nm: FloatArray
    current_a: FloatArray
    saturated: NDArray[np.bool_]


def virtual_force(leg: LegPolar, gains: FloatArray) -> tuple[FloatArray, FloatArray]:
    """f_l and tau_th of eq. 11 for gains = (..., 6) in VMC_TARGET_FIELDS order."""
    return _spring_damper(leg, *(gains[..., i] for i in range(len(VMC_TARGET_FIELDS))))


def _spring_damper(leg: LegPolar, l0: Any, th0: Any, k_l: Any, c_l: Any, k_th: Any, c_th: Any) -> tuple[Any, Any]:
    """Eq. 11 on arrays or floats alike."""
    return (k_l * (l0 - leg.length_m) - c_l * leg.length_rate_m_s,
            k_th * (th0 - leg.angle_rad) - c_th * leg.angle_rate_rad_s)


def vmc_step(geometry: LegGeometry, actuator: ActuatorParams, q_rad: FloatArray,
             qd_rad_s: FloatArray, gains: FloatArray) -> VmcOutput:
    """One VMC evaluation, vectorised: q, qd (..., 2), gains (..., 6) -> currents (..., 2).

    tau = J_P^T f (eq. 12), then i = current_for_torque(tau) saturated at the actuator's limit.
    One sample (q, qd of shape (2,), gains (6,)) is evaluated in floats (vmc_step_1).
    """
    q = np.asarray(q_rad, dtype=float)
    qd = np.asarray(qd_rad_s, dtype=float)
    if q.shape == (2,) and qd.shape == (2,) and np.shape(gains) == (6,):
        return vmc_step_1(geometry, actuator, float(q[0]), float(q[1]), float(qd[0]), float(qd[1]),
                          tuple(float(g) for g in gains))
    leg = leg_polar(geometry, q, qd)
    f_l, tau_th = virtual_force(leg, np.asarray(gains, dtype=float))
    jac_p = polar_jacobian(geometry, q)
    f = np.stack((f_l, tau_th), axis=-1)
    tau = (np.swapaxes(jac_p, -1, -2) @ f[..., None])[..., 0]
    command = current_for_torque(actuator, tau, qd)
    return VmcOutput(leg, f_l, tau_th, tau, command.current_a, command.saturated)


def command_lead_s(age_s: float, period_s: float, max_lead_s: float) -> float:
    """How much later than one period after its sample a command computed now takes effect [s].

    A sample `age_s` old when the VMC answers it (now minus its stamp, the time its SYNC was on
    the bus) has its command sent with the next SYNC: at the first multiple of the period after the
    age. One period is the loop as the height map was built (sample, then set point at the next
    SYNC); every period beyond it the set point comes late, and a spring fed an older leg length
    pushes harder while the leg extends (a delayed stiffness puts energy in: measured on the
    wall-clock leg, a loop 10-16 ms behind in a takeoff threw the trunk 15 cm above the target).
    0 when the age is unknown, negative or not on this clock (above 5 s: a simulator's stamps);
    at most max_lead_s (older still, the driver's receive-lag watchdog takes over)."""
    if not (math.isfinite(age_s) and 0.0 <= age_s <= STAMP_CLOCK_LIMIT_S) or period_s <= 0.0:
        return 0.0
    periods = math.ceil(age_s / period_s - LEAD_ROUNDING)
    return min(max(periods - 1, 0) * period_s, max_lead_s)


#: An age above this is no lateness but stamps on another clock (a simulator's time from 0).
STAMP_CLOCK_LIMIT_S = 5.0
#: Ages within this fraction of a period of a multiple count as that multiple (stamp rounding).
LEAD_ROUNDING = 1e-3


def predicted_joints(q_rad: FloatArray, qd_rad_s: FloatArray, lead_s: float) -> FloatArray:
    """The joint angles lead_s later at the sampled rates (first order): what the leg will be
    when a late set point acts. The rates are kept (the damper acts on them as sampled)."""
    return np.asarray(q_rad, dtype=float) + lead_s * np.asarray(qd_rad_s, dtype=float)


def vmc_step_1(geometry: LegGeometry, actuator: ActuatorParams, q1_rad: float, q2_rad: float, qd1_rad_s: float,
               qd2_rad_s: float, gains: tuple[float, ...]) -> VmcOutput:
    """vmc_step of one sample in floats (the 2 ms loop); the same equations, held to the arrays'
    result by tests/test_actuator_vmc.py. Arrays of shape (2,) in the output, scalars for the leg's values."""
    pose = leg_pose(geometry, q1_rad, q2_rad, qd1_rad_s, qd2_rad_s)
    leg = pose.polar
    f_l, tau_th = _spring_damper(leg, *gains)
    tau1 = pose.jp_length[0] * f_l + pose.jp_angle[0] * tau_th
    tau2 = pose.jp_length[1] * f_l + pose.jp_angle[1] * tau_th
    i1, sat1 = current_for_torque_1(actuator, tau1, qd1_rad_s)
    i2, sat2 = current_for_torque_1(actuator, tau2, qd2_rad_s)
    return VmcOutput(leg, np.float64(f_l), np.float64(tau_th), np.array([tau1, tau2]), np.array([i1, i2]),
                     np.array([sat1, sat2]))
