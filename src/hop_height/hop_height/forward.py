"""Forward speed on a planar boom (issue 25): the speed the robot measures, where it puts its foot
down, how its stance drives it, the planner's part of it (Stride). Pure Python, encoders only.

A stance's mean speed v_s is the standing toe's travel back in the hip frame over the stance time;
a hop's speed v adds the flight at the mean of the hip's rates at its liftoff and next touchdown.
The foot lands at the neutral point plus Raibert's correction (theta > 0: toe ahead):
    x_f = v_s T_s / 2 + k (v - v_target),   theta_td = asin(x_f / l_td).
The leg is no SLIP: with the angle free the compressed leg falls like an inverted pendulum, so
the stance keeps the angle spring, its rest angle driving the hip (the boom holds the trunk level):
    theta_s = -(v_target / G + k_s (v_target - v) + b),   b += k_i (v_target - v) per hop,
G the speed a rest angle gives (feed-forward), b learnt; T_s learnt as a mean. docs/forward.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple

from hop_height.parameters import SPECS
from hop_height.sample import Sample
from hop_vmc.parameters import Binding
from hop_vmc.vmc import VmcTarget

#: Each ForwardParams field is the parameter forward.<field>: its declaration gives the default and the range
FORWARD = Binding(SPECS, {f: (f"forward.{f}", float) for f in (
    "speed_gain_s", "max_angle_rad", "learn_weight", "stance_k_nm_per_rad", "stance_c_nms_per_rad",
    "speed_per_rad_m_s", "stance_gain_rad_s_per_m", "integral_gain_rad_s_per_m", "max_stance_angle_rad",
    "max_speed_m_s", "stick_force_n", "boom_mass_kg", "boom_friction_n", "foot_radius_m")})
_d = FORWARD.default


@dataclass(frozen=True)
class ForwardParams:
    """speed_gain_s: Raibert's k [m per m/s]; max_angle_rad: |theta_td| at most; learn_weight: the
    newest stance's share in the mean stance time, (0, 1]; stance_k_nm_per_rad, stance_c_nms_per_rad:
    the stance's angle spring and damper; speed_per_rad_m_s: G; stance_gain_rad_s_per_m: k_s;
    integral_gain_rad_s_per_m: k_i; max_stance_angle_rad: |theta_s| and |b| at most; max_speed_m_s:
    the speed targets taken; stick_force_n, boom_mass_kg, boom_friction_n: the flight's speed from
    the COM (see flight_speed_m_s)."""

    speed_gain_s: float = _d("speed_gain_s")
    max_angle_rad: float = _d("max_angle_rad")
    learn_weight: float = _d("learn_weight")
    stance_k_nm_per_rad: float = _d("stance_k_nm_per_rad")
    stance_c_nms_per_rad: float = _d("stance_c_nms_per_rad")
    speed_per_rad_m_s: float = _d("speed_per_rad_m_s")
    stance_gain_rad_s_per_m: float = _d("stance_gain_rad_s_per_m")
    integral_gain_rad_s_per_m: float = _d("integral_gain_rad_s_per_m")
    max_stance_angle_rad: float = _d("max_stance_angle_rad")
    max_speed_m_s: float = _d("max_speed_m_s")
    stick_force_n: float = _d("stick_force_n")
    boom_mass_kg: float = _d("boom_mass_kg")
    boom_friction_n: float = _d("boom_friction_n")
    foot_radius_m: float = _d("foot_radius_m")
    #: the robot's mass and its COM's lever terms (MassTerms: the COM ahead of the hip is
    #: (a1 sin q1 + a2 sin q2) / (mass + boom mass)); NaN: not known, the flight from the hip's rates
    mass_kg: float = math.nan
    a1_kg_m: float = math.nan
    a2_kg_m: float = math.nan

    def __post_init__(self) -> None:
        FORWARD.check(self)


class ForwardState(NamedTuple):
    """What the hops have taught: the last hop's speed and its stance's (0 before one), the mean
    stance time (NaN before one), the stance's learnt rest angle b, and the last stance until its
    flight has been timed: its toe travel [m] and time [s] up to where the flight is counted from,
    the hip's rate there [m/s], the COM ahead of the hip there [m] (NaN: from the hip's rates),
    and how long before the dated liftoff that was [s]."""

    speed_m_s: float = 0.0
    stance_speed_m_s: float = 0.0
    stance_s: float = math.nan
    offset_rad: float = 0.0
    last_stance: tuple[float, float, float, float, float] = (math.nan,) * 5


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


def learn_stance(params: ForwardParams, state: ForwardState, toe_x_touchdown_m: float, toe_x_liftoff_m: float,
                 stance_s: float, liftoff_rate_m_s: float,
                 flight_from: tuple[float, float, float, float, float] | None = None) -> ForwardState:
    """The state after one more stance: its mean speed, its time into the mean, the stance kept
    for its hop (a stance without a positive time teaches nothing). flight_from: the last_stance
    to keep (where the flight is counted from, at_liftoff); None: the liftoff's own."""
    speed = stance_speed_m_s(toe_x_touchdown_m, toe_x_liftoff_m, stance_s)
    if not math.isfinite(speed):
        return state
    mean_s = stance_s if not math.isfinite(state.stance_s) else state.stance_s + params.learn_weight * (
        stance_s - state.stance_s)
    kept = flight_from or (toe_x_touchdown_m - toe_x_liftoff_m, stance_s, liftoff_rate_m_s, math.nan, 0.0)
    return state._replace(stance_speed_m_s=speed, stance_s=mean_s, last_stance=kept)


def learn_hop(params: ForwardParams, state: ForwardState, flight_s: float, touchdown_rate_m_s: float,
              target_m_s: float, touchdown_com_x_m: float = math.nan) -> ForwardState:
    """The hop's speed once its flight of flight_s has ended (touchdown_rate_m_s: the hip's rate
    at the touchdown, touchdown_com_x_m the COM ahead of the hip there), and its error into the
    rest angle: b += k_i (v_target - v)."""
    travel, stance_s, rate, com_x, gap_s = state.last_stance
    flight = flight_s + gap_s
    if math.isfinite(com_x) and math.isfinite(touchdown_com_x_m):
        flight_speed = flight_speed_m_s(params, rate, com_x, touchdown_com_x_m, flight)
    else:
        flight_speed = 0.5 * (rate + touchdown_rate_m_s)
    speed = hop_speed_m_s(travel, stance_s, flight_speed, flight)
    if not math.isfinite(speed):
        return state
    b = state.offset_rad + params.integral_gain_rad_s_per_m * (target_m_s - speed)
    return state._replace(speed_m_s=speed, offset_rad=_clip(b, params.max_stance_angle_rad),
                          last_stance=(math.nan,) * 5)


def com_ahead_m(params: ForwardParams, x: Sample) -> tuple[float, float]:
    """(the COM ahead of the hip [m], its rate relative to the hip [m/s]): (a1 sin q1 + a2 sin q2) / m
    with the boom's mass at the hip; NaN without the robot's mass terms."""
    m = params.mass_kg + params.boom_mass_kg
    s1, c1, s2, c2 = math.sin(x.q1_rad), math.cos(x.q1_rad), math.sin(x.q2_rad), math.cos(x.q2_rad)
    a1, a2 = params.a1_kg_m, params.a2_kg_m
    return (a1 * s1 + a2 * s2) / m, (a1 * c1 * x.qd1_rad_s + a2 * c2 * x.qd2_rad_s) / m


def flight_speed_m_s(params: ForwardParams, hip_rate_m_s: float, com_x_m: float, touchdown_com_x_m: float,
                     flight_s: float) -> float:
    """The hip's mean speed over a flight of flight_s that began where the hip moved at hip_rate_m_s
    (rate: the COM's speed, hip_rate plus the COM's rate relative to the hip) with the COM com_x_m
    ahead of it: the COM keeps its speed but for the boom's friction (a = f / m, until it stops),
    the hip differs by the COM's move relative to it (the leg swung forward: the hip slower)."""
    if not flight_s > 0.0:
        return math.nan
    a = params.boom_friction_n / (params.mass_kg + params.boom_mass_kg)
    v = hip_rate_m_s
    stop_s = abs(v) / a if a > 0.0 else math.inf
    mean = v - math.copysign(a, v) * flight_s / 2.0 if flight_s < stop_s else v * stop_s / (2.0 * flight_s)
    return mean - (touchdown_com_x_m - com_x_m) / flight_s


def hop_speed_m_s(stance_travel_m: float, stance_s: float, flight_speed_m_s: float, flight_s: float) -> float:
    """The mean forward speed over a hop [m/s]: a stance's travel and a flight at its speed."""
    total = stance_s + flight_s
    return (stance_travel_m + flight_speed_m_s * flight_s) / total if total > 0.0 else math.nan


def _clip(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


def touchdown_angle_rad(params: ForwardParams, state: ForwardState, target_m_s: float, leg_length_m: float) -> float:
    """theta_td = asin((v_s T_s / 2 + k (v - v_target)) / l_td), within +-max_angle_rad; 0
    (straight down) before a stance has been seen."""
    if not (math.isfinite(state.stance_s) and math.isfinite(state.speed_m_s) and leg_length_m > 0.0):
        return 0.0
    x_f = neutral_point_m(state.stance_speed_m_s, state.stance_s) + params.speed_gain_s * (state.speed_m_s - target_m_s)
    return _clip(math.asin(_clip(x_f / leg_length_m, 1.0)), params.max_angle_rad)


def stance_angle_rad(params: ForwardParams, state: ForwardState, target_m_s: float) -> float:
    """theta_s = -(v_target / G + k_s (v_target - v) + b), within +-max_stance_angle_rad."""
    drive = (target_m_s / params.speed_per_rad_m_s + params.stance_gain_rad_s_per_m * (target_m_s - state.speed_m_s)
             + state.offset_rad)
    return _clip(-drive, params.max_stance_angle_rad)


class Stride(NamedTuple):
    """The planner's forward speed (PlannerState.stride): what the hops taught, the speed target,
    this stance's touchdown (time, the toe's x, q2), its last sample with the contact force above
    stick_force_n (None: none yet)."""

    learnt: ForwardState = ForwardState()
    target_m_s: float = 0.0
    touchdown: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    stick: Sample | None = None


def at_touchdown(params: ForwardParams, stride: Stride, t_s: float, x: Sample, flight_s: float) -> Stride:
    """A stance begins at t_s (x: its first sample) after a flight of flight_s: the hop before it
    is measured."""
    com_x = com_ahead_m(params, x)[0] if math.isfinite(params.mass_kg) else math.nan
    learnt = learn_hop(params, stride.learnt, flight_s, -x.toe_x_rate_m_s, stride.target_m_s, com_x)
    return stride._replace(learnt=learnt, touchdown=(t_s, x.toe_x_m, x.q2_rad), stick=None)


def in_stance(params: ForwardParams, stride: Stride, x: Sample) -> Stride:
    """A stance sample: kept as where the flight is counted from while the foot is loaded."""
    if params.stick_force_n > 0.0 and x.contact_force_n > params.stick_force_n:
        return stride._replace(stick=x)
    return stride


def at_liftoff(params: ForwardParams, stride: Stride, t_s: float, p: Sample | None) -> Stride:
    """The stance ended at t_s (p: the stance sample the liftoff was dated from, carried to t_s):
    what it teaches. Its flight is counted from its last loaded sample (the unloading foot slides,
    the hip's rate over it no longer the hip's): the COM's speed there, which the flight keeps."""
    t_td, toe_td, q2_td = stride.touchdown
    if p is None or not math.isfinite(p.toe_x_m):
        return stride
    toe_lo = p.toe_x_m + p.toe_x_rate_m_s * (t_s - p.t_s)
    k = stride.stick
    flight_from = None
    if k is not None and math.isfinite(params.mass_kg) and t_td < k.t_s <= t_s and math.isfinite(k.toe_x_m):
        com_x, com_rate = com_ahead_m(params, k)
        r = params.foot_radius_m   # a ball foot rolls with the shank (q2): its centre moves by -r dq2
        travel = toe_td - k.toe_x_m - r * (k.q2_rad - q2_td)   # t_td finite above: so is the q2 noted with it
        flight_from = (travel, k.t_s - t_td, -k.toe_x_rate_m_s - r * k.qd2_rad_s + com_rate, com_x, t_s - k.t_s)
    return stride._replace(learnt=learn_stance(params, stride.learnt, toe_td, toe_lo, t_s - t_td, -p.toe_x_rate_m_s,
                                               flight_from))


def hop_speeds(stride: Stride, angle_rad: float) -> tuple[float, float, float]:
    """(the speed target, the measured speed [m/s] of the hop that this touchdown ends, angle_rad:
    the leg's at it) for /hop/hop_report."""
    return stride.target_m_s, stride.learnt.speed_m_s, angle_rad


def steered(params: ForwardParams | None, stride: Stride, gains: VmcTarget, in_stance: bool,
            leg_length_m: float) -> VmcTarget:
    """The VMC target with the angle as forward speed wants it: in a stance the angle spring at
    theta_s, in the flight the foot at theta_td for a leg of leg_length_m; unchanged on the rail
    (None)."""
    if params is None:
        return gains
    if in_stance:
        return replace(gains, leg_angle_rad=stance_angle_rad(params, stride.learnt, stride.target_m_s),
                       k_angle_nm_per_rad=params.stance_k_nm_per_rad, c_angle_nms_per_rad=params.stance_c_nms_per_rad)
    return replace(gains, leg_angle_rad=touchdown_angle_rad(params, stride.learnt, stride.target_m_s, leg_length_m))
