"""The driver's safety layer: what current may reach the motors, every cycle. Pure numpy.

    safe_output(params, state, t, q, qd) -> Verdict(current, enable, new fault)

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple, Sequence

import numpy as np
from numpy.typing import NDArray

from hop_driver.parameters import SPECS
from hop_vmc.parameters import Binding, tuple_of

FloatArray = NDArray[np.float64]
DAMP = "damp"
DISABLE = "disable"


class CommandError(ValueError):
    """A current command that must not be used."""


#: Each field is safety.<field>: its declaration gives the default and the range
SAFETY = Binding(SPECS, {
    **{f: (f"safety.{f}", float) for f in ("max_current_a", "command_timeout_s", "disable_timeout_s", "soft_start_s",
                                          "max_velocity_rad_s", "limit_damping_a_per_rad_s")},
    **{f: (f"safety.{f}", tuple_of(float)) for f in ("min_position_rad", "max_position_rad")}})


@dataclass(frozen=True)
class SafetyParams:
    max_current_a: float = SAFETY.default("max_current_a")
    command_timeout_s: float = SAFETY.default("command_timeout_s")
    disable_timeout_s: float = SAFETY.default("disable_timeout_s")
    soft_start_s: float = SAFETY.default("soft_start_s")
    min_position_rad: tuple[float, float] = SAFETY.default("min_position_rad")
    max_position_rad: tuple[float, float] = SAFETY.default("max_position_rad")
    max_velocity_rad_s: float = SAFETY.default("max_velocity_rad_s")
    limit_damping_a_per_rad_s: float = SAFETY.default("limit_damping_a_per_rad_s")

    def __post_init__(self) -> None:
        SAFETY.check(self)
        if self.max_current_a <= 0.0:
            raise ValueError(f"SafetyParams.max_current_a must be > 0, got {self.max_current_a}")
        if not all(math.isfinite(v) for v in (*self.min_position_rad, *self.max_position_rad)):
            raise ValueError(f"SafetyParams position limits must be finite: {self.min_position_rad} / "
                             f"{self.max_position_rad}")
        if self.disable_timeout_s < self.command_timeout_s:
            raise ValueError("SafetyParams.disable_timeout_s must be >= command_timeout_s")
        if any(lo >= hi for lo, hi in zip(self.min_position_rad, self.max_position_rad)):
            raise ValueError(f"SafetyParams position limits must increase: {self.min_position_rad} / "
                             f"{self.max_position_rad}")


@dataclass(frozen=True)
class SafetyState:
    command_a: FloatArray | None = None     # the newest valid command
    command_t_s: float = -math.inf
    activated_t_s: float = math.nan         # NaN: not active (zero current)
    fault: str | None = None                # latched fault text
    fault_action: str | None = None         # DAMP or DISABLE
    rejected: int = 0


class Verdict(NamedTuple):
    current_a: FloatArray
    enable: bool
    new_fault: str | None
    fault_action: str | None = None   # DAMP or DISABLE, with new_fault


def validate_command(values: Sequence[float], count: int) -> FloatArray:
    """The command as an array, or CommandError (wrong length, NaN, inf)."""
    if len(values) != count:
        raise CommandError(f"current command has {len(values)} values for {count} joints")
    try:   # in floats: two values every 2 ms, where numpy's per-call cost is most of the check
        current = [float(v) for v in values]
    except (TypeError, ValueError) as err:
        raise CommandError(f"current command holds a value that is no number: {err}") from err
    if not all(map(math.isfinite, current)):
        raise CommandError("current command holds NaN or inf")
    return np.array(current)


def accept_command(state: SafetyState, values: Sequence[float], count: int, t_s: float) -> SafetyState:
    """The state with a new command, or with one more rejection (and the old command)."""
    try:
        current = validate_command(values, count)
    except CommandError:
        return replace(state, rejected=state.rejected + 1)
    return SafetyState(command_a=current, command_t_s=t_s, activated_t_s=state.activated_t_s, fault=state.fault,
                       fault_action=state.fault_action, rejected=state.rejected)


def latch(state: SafetyState, fault: str, action: str) -> SafetyState:
    """Latch a fault; the first one stays (a later fault does not overwrite its cause)."""
    if state.fault is not None:
        return state
    return replace(state, fault=fault, fault_action=action)


def current_limit_a(params: SafetyParams, state: SafetyState, t_s: float) -> float:
    """The soft-start ramp: 0 before activation, max_current_a after soft_start_s."""
    if math.isnan(state.activated_t_s):
        return 0.0
    if params.soft_start_s <= 0.0:
        return params.max_current_a
    return params.max_current_a * min(max((t_s - state.activated_t_s) / params.soft_start_s, 0.0), 1.0)


def damping_current(params: SafetyParams, qd: FloatArray) -> FloatArray:
    limit = params.max_current_a
    return np.clip(-params.limit_damping_a_per_rad_s * np.asarray(qd, dtype=float), -limit, limit)


def safe_output(params: SafetyParams, state: SafetyState, t_s: float, q: FloatArray, qd: FloatArray,
                sampled: bool = True) -> Verdict:
    """`sampled`: every drive has sent its joint's state at least once (rule 0)."""
    zero = np.zeros(len(params.min_position_rad))
    if not sampled:
        return Verdict(zero, False, None)
    if state.fault is not None:
        if state.fault_action == DAMP:
            return Verdict(damping_current(params, qd), True, None)
        return Verdict(zero, False, None)
    # in floats: two joints, every 2 ms (numpy's per-call cost is most of the check on arrays of two)
    q, qd = [float(v) for v in q], [float(v) for v in qd]
    if not (all(map(math.isfinite, q)) and all(map(math.isfinite, qd))):
        return Verdict(zero, False, "joint state not finite", DISABLE)
    low, high = params.min_position_rad, params.max_position_rad
    for joint, (angle, rate) in enumerate(zip(q, qd)):
        outside = angle < low[joint] or angle > high[joint]
        if outside or abs(rate) > params.max_velocity_rad_s:
            what = (f"position {angle:.3f} rad outside [{low[joint]:.3f}, {high[joint]:.3f}]" if outside
                    else f"velocity {rate:.2f} rad/s above {params.max_velocity_rad_s}")
            return Verdict(damping_current(params, qd), True, f"joint {joint + 1} {what}", DAMP)
    age = t_s - state.command_t_s
    if state.command_a is None or age > params.disable_timeout_s:
        if math.isnan(state.activated_t_s) or t_s - state.activated_t_s <= params.disable_timeout_s:
            return Verdict(zero, True, None)  # just activated: give the controller its time
        return Verdict(zero, False, f"no valid command for {params.disable_timeout_s:.3f} s", DISABLE)
    if age > params.command_timeout_s:
        return Verdict(zero, True, None)
    limit = current_limit_a(params, state, t_s)
    return Verdict(np.array([min(max(c, -limit), limit) for c in state.command_a.tolist()]), True, None)
