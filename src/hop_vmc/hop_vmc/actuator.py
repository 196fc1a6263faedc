"""Actuator model: BLDC motor behind a 1:N harmonic drive (paper eq. 1, 3, 4). Pure numpy.

All torques, inertias and frictions are expressed at the joint (output) side:

    tau_out = N C i - I_r q_ddot - B q_dot - S sgn(q_dot)          (eq. 1 moved to the output)
    tau_S   = N C i                                                  (eq. 4: the "static" torque)

with C the motor torque constant [N m/A], I_r = N^2 J_rotor the reflected inertia, B the viscous
and S the static (Coulomb) friction; sgn is smoothed as tanh(q_dot / eps). The controller turns a
desired joint torque into a current with optional friction compensation and saturates it at the
current and torque limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from hop_vmc.parameters import SPECS, Binding

FloatArray = NDArray[np.float64]


_ACTUATOR_FIELDS = ("gear_ratio", "torque_constant_nm_per_a", "max_current_a", "rated_current_a", "max_torque_nm",
                    "rotor_inertia_kgm2", "viscous_friction_nms_per_rad", "static_friction_nm",
                    "friction_velocity_eps_rad_s", "static_friction_compensation", "viscous_friction_compensation")
#: Each field is actuator.<field>: its declaration gives the default and the range
ACTUATOR = Binding(SPECS, {f: (f"actuator.{f}", float) for f in _ACTUATOR_FIELDS})
_d = ACTUATOR.default


@dataclass(frozen=True)
class ActuatorParams:
    """One joint's actuator; values at the output side unless the name says motor side."""

    gear_ratio: float = _d("gear_ratio")
    torque_constant_nm_per_a: float = _d("torque_constant_nm_per_a")
    max_current_a: float = _d("max_current_a")
    rated_current_a: float = _d("rated_current_a")
    max_torque_nm: float = _d("max_torque_nm")
    rotor_inertia_kgm2: float = _d("rotor_inertia_kgm2")
    viscous_friction_nms_per_rad: float = _d("viscous_friction_nms_per_rad")
    static_friction_nm: float = _d("static_friction_nm")
    friction_velocity_eps_rad_s: float = _d("friction_velocity_eps_rad_s")
    static_friction_compensation: float = _d("static_friction_compensation")
    viscous_friction_compensation: float = _d("viscous_friction_compensation")

    def __post_init__(self) -> None:
        ACTUATOR.check(self)
        for name in ("max_current_a", "max_torque_nm"):   # their declarations allow 0
            if getattr(self, name) <= 0.0:
                raise ValueError(f"ActuatorParams.{name} must be > 0, got {getattr(self, name)}")

    @cached_property
    def torque_per_amp_nm_per_a(self) -> float:
        """N C: output torque per ampere of motor current."""
        return self.gear_ratio * self.torque_constant_nm_per_a

    @cached_property
    def reflected_inertia_kgm2(self) -> float:
        """I_r = N^2 J_rotor, the rotor inertia seen at the joint."""
        return self.gear_ratio ** 2 * self.rotor_inertia_kgm2

    @cached_property
    def current_limit_a(self) -> float:
        """The tighter of the current limit and the current that gives the torque limit."""
        return min(self.max_current_a, self.max_torque_nm / self.torque_per_amp_nm_per_a)


class CurrentCommand(NamedTuple):
    """Motor currents [A] and whether each one hit the limit."""

    current_a: FloatArray
    saturated: NDArray[np.bool_]


def friction_torque_nm(params: ActuatorParams, qd_rad_s: FloatArray, xp: Any = None) -> FloatArray:
    """Friction at the output: B q_dot + S tanh(q_dot / eps) [N m], opposing the motion when subtracted.
    `xp`: the math namespace (numpy by default; hop_sim.dynamics.SCALAR for one joint in floats)."""
    qd = np.asarray(qd_rad_s, dtype=float) if xp is None else qd_rad_s
    return (params.viscous_friction_nms_per_rad * qd
            + params.static_friction_nm * (xp or np).tanh(qd / params.friction_velocity_eps_rad_s))


def motor_torque_nm(params: ActuatorParams, current_a: FloatArray, xp: Any = None) -> FloatArray:
    """tau_S = N C i [N m], the electromagnetic torque at the output (eq. 4), current saturated."""
    limit = params.current_limit_a
    current = np.asarray(current_a, dtype=float) if xp is None else current_a
    return params.torque_per_amp_nm_per_a * (xp or np).clip(current, -limit, limit)


def estimated_output_torque_nm(params: ActuatorParams, current_a: FloatArray,
                               qd_rad_s: FloatArray) -> FloatArray:
    """Output torque estimated from the measured current, without the unknown inertial term:
    tau = N C i - B q_dot - S sgn(q_dot) [N m]. This is the `effort` of /joint_states."""
    return motor_torque_nm(params, current_a) - friction_torque_nm(params, qd_rad_s)


def current_for_torque(params: ActuatorParams, tau_nm: FloatArray, qd_rad_s: FloatArray) -> CurrentCommand:
    """Current [A] that makes the actuator deliver tau_nm at the output, saturated.

    i = (tau + a_S S tanh(q_dot/eps) + a_B B q_dot) / (N C), clipped to +-current_limit_a, where
    a_S and a_B are the friction-compensation fractions. NaN in gives 0 A and saturated=True, so a
    bad torque never reaches a motor.
    """
    tau = np.asarray(tau_nm, dtype=float)
    qd = np.asarray(qd_rad_s, dtype=float)
    raw = (tau + _compensation_nm(params, qd, np)) / params.torque_per_amp_nm_per_a
    limit = params.current_limit_a
    finite = np.isfinite(raw)
    raw = np.where(finite, raw, 0.0)
    saturated = (np.abs(raw) > limit) | ~finite
    return CurrentCommand(np.clip(raw, -limit, limit), saturated)


def _compensation_nm(params: ActuatorParams, qd_rad_s: Any, xp: Any) -> Any:
    """The friction compensation a_S S tanh(q_dot / eps) + a_B B q_dot [N m] (xp: numpy or math)."""
    return (params.static_friction_compensation * params.static_friction_nm
            * xp.tanh(qd_rad_s / params.friction_velocity_eps_rad_s)
            + params.viscous_friction_compensation * params.viscous_friction_nms_per_rad * qd_rad_s)


def current_for_torque_1(params: ActuatorParams, tau_nm: float, qd_rad_s: float) -> tuple[float, bool]:
    """current_for_torque of one joint in floats: (current [A], saturated)."""
    raw = (tau_nm + _compensation_nm(params, qd_rad_s, math)) / params.torque_per_amp_nm_per_a
    if not math.isfinite(raw):
        return 0.0, True
    limit = params.current_limit_a
    return min(max(raw, -limit), limit), abs(raw) > limit


def estimated_output_torque_1(params: ActuatorParams, current_a: float, qd_rad_s: float) -> float:
    """estimated_output_torque_nm of one joint in floats [N m]."""
    limit = params.current_limit_a
    return (params.torque_per_amp_nm_per_a * min(max(current_a, -limit), limit)
            - friction_torque_nm(params, qd_rad_s, xp=math))


def current_from_output_torque_1(params: ActuatorParams, tau_nm: float, qd_rad_s: float) -> float:
    """The current [A] behind an output torque that estimated_output_torque_1 gave, its inverse
    within the current limit: i = (tau + B q_dot + S tanh(q_dot / eps)) / (N C). The planner reads
    a hop's peak current from /joint_states' effort this way."""
    return (tau_nm + friction_torque_nm(params, qd_rad_s, xp=math)) / params.torque_per_amp_nm_per_a
