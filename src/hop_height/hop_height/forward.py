"""Forward speed on a planar boom (issue 25): the speed the robot measures and where it puts its
foot down. Pure Python; the planner's glue and the planar plant are not in yet.

All from the encoders, the hip relative to the standing toe: the flight speed v is the hip's
forward rate at the liftoff (constant in the air, the boom's friction aside); a stance's mean
speed is the toe's travel back in the hip frame over the stance time. The foot lands at the
neutral point, half a stance's hip travel ahead of the hip, plus Raibert's correction (further
ahead the stance brakes, nearer it drives):
    x_f = rho v T_s / 2 + k (v - v_target),   theta_td = asin(x_f / l_td)   (theta > 0: toe ahead),
rho the stance's mean speed over its ends' mean (the hip slows in mid-stance), T_s and rho
learnt over the hops as exponential means.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple


@dataclass(frozen=True)
class ForwardParams:
    """speed_gain_s: k, the foot placed this much further ahead per m/s of speed above the target
    [m per m/s]; max_angle_rad: |theta_td| at most this; learn_weight: the newest hop's share in
    the learnt stance time and speed ratio, in (0, 1]; min_speed_m_s: a stance whose ends are
    slower than this on average teaches no speed ratio (0/0)."""

    speed_gain_s: float
    max_angle_rad: float
    learn_weight: float
    min_speed_m_s: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.speed_gain_s) and self.speed_gain_s >= 0.0):
            raise ValueError(f"speed_gain_s must be finite and >= 0, got {self.speed_gain_s}")
        if not 0.0 < self.max_angle_rad < math.pi / 2:
            raise ValueError(f"max_angle_rad must be in (0, pi/2), got {self.max_angle_rad}")
        if not 0.0 < self.learn_weight <= 1.0:
            raise ValueError(f"learn_weight must be in (0, 1], got {self.learn_weight}")
        if not (math.isfinite(self.min_speed_m_s) and self.min_speed_m_s > 0.0):
            raise ValueError(f"min_speed_m_s must be finite and > 0, got {self.min_speed_m_s}")


class Stance(NamedTuple):
    """One stance as the encoders saw it: the toe's x in the hip frame at its two ends [m], its
    time [s], the hip's forward rate relative to the toe at the touchdown and the liftoff [m/s]."""

    toe_x_touchdown_m: float
    toe_x_liftoff_m: float
    stance_s: float
    speed_touchdown_m_s: float
    speed_liftoff_m_s: float


class ForwardState(NamedTuple):
    """What the hops have taught: the flight speed now, the stance time and the speed ratio rho
    (NaN until a stance has taught them; rho counts as 1 until then), the last stance's mean speed."""

    speed_m_s: float = 0.0
    stance_s: float = math.nan
    ratio: float = math.nan
    stance_speed_m_s: float = math.nan


def stance_speed_m_s(toe_x_touchdown_m: float, toe_x_liftoff_m: float, stance_s: float) -> float:
    """The hip's mean forward velocity over a stance [m/s]: the standing toe's travel backwards
    in the hip frame over the stance time; NaN for a stance without a positive time."""
    if not (stance_s > 0.0 and math.isfinite(toe_x_touchdown_m) and math.isfinite(toe_x_liftoff_m)):
        return math.nan
    return (toe_x_touchdown_m - toe_x_liftoff_m) / stance_s


def neutral_point_m(speed_m_s: float, stance_s: float) -> float:
    """x_f = v T_s / 2 [m]: the foot this far ahead of the hip makes the stance symmetric, v the
    stance's mean speed."""
    return 0.5 * speed_m_s * stance_s


def _mean(params: ForwardParams, old: float, new: float) -> float:
    return new if not math.isfinite(old) else old + params.learn_weight * (new - old)


def learn(params: ForwardParams, state: ForwardState, stance: Stance) -> ForwardState:
    """The state after one more stance: its liftoff rate is the flight speed now; its time and
    speed ratio join the means (a stance without a positive finite time teaches nothing)."""
    mean_speed = stance_speed_m_s(stance.toe_x_touchdown_m, stance.toe_x_liftoff_m, stance.stance_s)
    if not (math.isfinite(mean_speed) and math.isfinite(stance.speed_liftoff_m_s)):
        return state
    ends = 0.5 * (stance.speed_touchdown_m_s + stance.speed_liftoff_m_s)
    ratio = state.ratio
    if math.isfinite(ends) and abs(ends) >= params.min_speed_m_s:
        ratio = _mean(params, ratio, mean_speed / ends)
    return ForwardState(stance.speed_liftoff_m_s, _mean(params, state.stance_s, stance.stance_s), ratio, mean_speed)


def touchdown_angle_rad(params: ForwardParams, state: ForwardState, target_m_s: float, leg_length_m: float) -> float:
    """theta_td = asin((rho v T_s / 2 + k (v - v_target)) / l_td), within +-max_angle_rad; 0
    (straight down) before a stance has been seen."""
    if not (math.isfinite(state.stance_s) and math.isfinite(state.speed_m_s) and leg_length_m > 0.0):
        return 0.0
    rho = state.ratio if math.isfinite(state.ratio) else 1.0
    x_f = (neutral_point_m(rho * state.speed_m_s, state.stance_s)
           + params.speed_gain_s * (state.speed_m_s - target_m_s))
    sine = max(-1.0, min(1.0, x_f / leg_length_m))
    return max(-params.max_angle_rad, min(params.max_angle_rad, math.asin(sine)))


def hop_speed_m_s(stance_speed: float, stance_s: float, flight_speed: float, flight_s: float) -> float:
    """The mean forward speed over a hop, a stance and the flight after it [m/s]."""
    total = stance_s + flight_s
    return (stance_speed * stance_s + flight_speed * flight_s) / total if total > 0.0 else math.nan
