"""The summit from the flight as the physics has it: the leg's centre of mass flies a ballistic arc
(with the rail's Coulomb friction: up at g + a, down at g - a, a = f/M), the trunk does not (the
leg moves on it: the flight VMC pulls the foot up after liftoff). Pure numpy.

At the dated liftoff and touchdown the toe stands, so the encoders give the hip's height and the
COM's offset below it (ComTerms, at the planner's link scale): two points of the COM's arc and the
time between them give its rise (summit_asymmetric), and the trunk's rise is that plus the offset
at liftoff minus the offset at the apex. A point dated late but on the arc changes nothing. The
standard error comes from how well each end is dated (the liftoff's force line, bounce or clocks,
the touchdown's interval; a liftoff dated later also counts from higher up) and from a's.
RailFilter estimates a from the flight time and the COM's liftoff speed.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from hop_height.liftoff import Liftoff, first_rise
from hop_height.sample import Sample
from hop_height.summit import summit_asymmetric
from hop_vmc.config import RobotModel


class ComTerms(NamedTuple):
    """The COM's vertical place below the hip: -(A1 cos q1 + A2 cos q2) / M, each sum the fixed
    bodies' (trunk, foot) plus the links' times the link scale."""

    m_fixed: float
    a1_fixed: float
    a2_fixed: float
    m_links: float
    a1_links: float
    a2_links: float

    @classmethod
    def of(cls, model: RobotModel) -> "ComTerms":
        full, fixed = model.mass_terms(), model.without_links.mass_terms()
        return cls(fixed.total, fixed.a1, fixed.a2, full.total - fixed.total, full.a1 - fixed.a1, full.a2 - fixed.a2)


def com_offset_m(terms: ComTerms, scale: float, q1: float, q2: float, qd1: float = 0.0,
                 qd2: float = 0.0) -> tuple[float, float]:
    """(the COM's height relative to the hip [m], negative below it; its rate [m/s])."""
    m = terms.m_fixed + scale * terms.m_links
    a1, a2 = terms.a1_fixed + scale * terms.a1_links, terms.a2_fixed + scale * terms.a2_links
    s1, c1, s2, c2 = math.sin(q1), math.cos(q1), math.sin(q2), math.cos(q2)
    return -(a1 * c1 + a2 * c2) / m, (a1 * s1 * qd1 + a2 * s2 * qd2) / m


class ArcEnd(NamedTuple):
    """One end of the flight: its time, the hip above the toe, the COM's offset below the hip,
    the standard deviation of its time [s], and how the hip's height and the COM's offset move
    with that time [m/s] (a liftoff dated later is a point higher up the stance: its height comes
    from the stance sample's, extrapolated at its rate)."""

    t_s: float
    hip_m: float
    com_m: float
    t_std_s: float
    hip_rate_m_s: float = 0.0
    com_rate_m_s: float = 0.0


#: RailFilter leaves out a hop whose a is this many standard deviations from its own (a skim, a moved ground)
RAIL_GATE_SIGMAS = 3.0


def _com_rise(flight_s: float, drop_m: float, g: float, a: float) -> float:
    return float(summit_asymmetric(flight_s, drop_m, g + a, g - a))


def _span(lo: ArcEnd, td: ArcEnd) -> tuple[float, float]:
    """(the flight time, how much lower the COM lands than it left)."""
    return td.t_s - lo.t_s, (lo.hip_m + lo.com_m) - (td.hip_m + td.com_m)


def _moved(lo: ArcEnd, td: ArcEnd, d_lo: float, d_td: float, apex_com_m: float, g: float, a: float) -> float:
    """The trunk's rise with each end dated d later, its heights moved at their rates."""
    def at(end: ArcEnd, d: float) -> ArcEnd:
        return end._replace(t_s=end.t_s + d, hip_m=end.hip_m + end.hip_rate_m_s * d,
                            com_m=end.com_m + end.com_rate_m_s * d)
    lo, td = at(lo, d_lo), at(td, d_td)
    flight, drop = _span(lo, td)
    return _com_rise(flight, drop, g, a) + lo.com_m - apex_com_m


def arc_summit(lo: ArcEnd, td: ArcEnd, apex_com_m: float, g: float, a: float,
               a_std: float = 0.0) -> tuple[float, float]:
    """(the trunk's rise above its liftoff point [m], its standard error [m]); NaN when no arc
    fits. apex_com_m: the COM's offset at the apex (the flight leg's, held still there)."""
    flight, drop = _span(lo, td)
    if not flight > 0.0:
        return math.nan, math.nan
    rise = _com_rise(flight, drop, g, a)
    if not math.isfinite(rise):
        return math.nan, math.nan
    dt, da = 1e-4, 0.05
    d_lo = (_moved(lo, td, dt, 0.0, apex_com_m, g, a) - _moved(lo, td, -dt, 0.0, apex_com_m, g, a)) / (2.0 * dt)
    d_td = (_moved(lo, td, 0.0, dt, apex_com_m, g, a) - _moved(lo, td, 0.0, -dt, apex_com_m, g, a)) / (2.0 * dt)
    d_a = (_com_rise(flight, drop, g, a + da) - _com_rise(flight, drop, g, a - da)) / (2.0 * da)
    var = d_lo ** 2 * lo.t_std_s ** 2 + d_td ** 2 * td.t_std_s ** 2 + d_a ** 2 * a_std ** 2
    if not math.isfinite(var):
        var = math.nan
    return rise + lo.com_m - apex_com_m, math.sqrt(var)


def arc_flight_s(speed_m_s: float, drop_m: float, g: float, a: float) -> float:
    """The flight time of a COM that leaves at speed_m_s and lands drop_m lower."""
    up = speed_m_s / (g + a)
    fall = speed_m_s ** 2 / (2.0 * (g + a)) + drop_m
    return up + math.sqrt(2.0 * fall / (g - a)) if fall >= 0.0 else math.nan


class RailParams(NamedTuple):
    """RailFilter's prior (the model's a = f/M) and noise: per hop a drifts by drift_m_s2, the
    COM's liftoff speed is known to speed_std_m_s."""

    prior_m_s2: float
    prior_std_m_s2: float
    drift_m_s2: float
    speed_std_m_s: float


class RailFilter(NamedTuple):
    """The rail's a = f/M [m/s^2] and its variance, filtered over hops (a scalar Kalman filter)."""

    a_m_s2: float
    var: float

    @classmethod
    def initial(cls, params: RailParams) -> "RailFilter":
        return cls(params.prior_m_s2, params.prior_std_m_s2 ** 2)

    @property
    def std_m_s2(self) -> float:
        return math.sqrt(self.var)


def rail_of_hop(flight_s: float, speed_m_s: float, drop_m: float, g: float) -> float:
    """The a for which a COM leaving at speed_m_s and landing drop_m lower flies flight_s
    (bisection: the flight time falls as a grows); NaN when none in [-g/2, g/2]."""
    lo, hi = -0.5 * g, 0.5 * g
    f_lo, f_hi = arc_flight_s(speed_m_s, drop_m, g, lo) - flight_s, arc_flight_s(speed_m_s, drop_m, g, hi) - flight_s
    if not (math.isfinite(f_lo) and math.isfinite(f_hi)) or f_lo * f_hi > 0.0:
        return math.nan
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        f_mid = arc_flight_s(speed_m_s, drop_m, g, mid) - flight_s
        if f_mid * f_lo > 0.0:
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def rail_update(params: RailParams, state: RailFilter, lo: ArcEnd, td: ArcEnd, speed_m_s: float,
                g: float) -> RailFilter:
    """One hop's a (from its flight time and COM liftoff speed) into the filter; a hop whose a is
    more than RAIL_GATE_SIGMAS from the filter's is left out."""
    flight, drop = _span(lo, td)
    a = rail_of_hop(flight, speed_m_s, drop, g)
    if not math.isfinite(a):
        return state
    dv, dt = 1e-3, 1e-4
    da_dv = (rail_of_hop(flight, speed_m_s + dv, drop, g) - rail_of_hop(flight, speed_m_s - dv, drop, g)) / (2 * dv)
    da_dt = (rail_of_hop(flight + dt, speed_m_s, drop, g) - rail_of_hop(flight - dt, speed_m_s, drop, g)) / (2 * dt)
    r = da_dv ** 2 * params.speed_std_m_s ** 2 + da_dt ** 2 * (lo.t_std_s ** 2 + td.t_std_s ** 2)
    p = state.var + params.drift_m_s2 ** 2
    if not math.isfinite(r) or (a - state.a_m_s2) ** 2 > RAIL_GATE_SIGMAS ** 2 * (p + r):
        return RailFilter(state.a_m_s2, p)
    gain = p / (p + r)
    return RailFilter(state.a_m_s2 + gain * (a - state.a_m_s2), (1.0 - gain) * p)


def liftoff_time_std_s(liftoff: Liftoff, chatter_margin_n: float) -> float:
    """How uncertain the liftoff's time is: dated at the last touch of a foot that bounced, as half
    that interval (it is anywhere in it, or early in the next); dated where the force's line ran
    out, as that line's standard error (the rate's clock comes a period or more later: the flight
    current's delay, not a doubt); dated by the rate's drop, as the two clocks disagree, or, with
    one, as a stance interval; and where the force rose again by more than chatter_margin_n on its
    way down but no touch was found, over half the time from there to the liftoff: the last touch
    may have been anywhere in it."""
    if liftoff.touch_interval_s > 0.0:
        return liftoff.touch_interval_s / 2.0
    if math.isfinite(liftoff.t_force_s) and liftoff.t_force_s <= liftoff.t_s:
        std = liftoff.t_force_std_s
    elif math.isfinite(liftoff.t_kin_s) and math.isfinite(liftoff.t_force_s):
        std = abs(liftoff.t_kin_s - liftoff.t_force_s) / 2.0
    else:
        stance = liftoff.search.stance
        std = (stance[-1].t_s - stance[0].t_s) / max(1, len(stance) - 1) / math.sqrt(12.0)
    window = liftoff.search.window
    rose = first_rise([w[1] for w in window], chatter_margin_n)
    if rose is not None:
        std = max(std, (liftoff.t_s - window[rose][0]) / 2.0)
    return std


def liftoff_end(terms: ComTerms, scale: float, liftoff: Liftoff, floor_s: float,
                chatter_margin_n: float = math.inf) -> tuple[ArcEnd, float]:
    """(the settled liftoff as an arc end, the COM's speed there [m/s]), its time's standard
    deviation from liftoff_time_std_s, at least floor_s."""
    std = max(liftoff_time_std_s(liftoff, chatter_margin_n), floor_s)
    c, c_rate = _liftoff_com(terms, scale, liftoff)
    return ArcEnd(liftoff.t_s, liftoff.hip_m, c, std, liftoff.speed_m_s, c_rate), liftoff.speed_m_s + c_rate


def _liftoff_com(terms: ComTerms, scale: float, liftoff: Liftoff) -> tuple[float, float]:
    """The COM's offset below the hip at the liftoff (its stance sample's carried to the liftoff's
    time) and its rate; (0, 0) without the joints."""
    p = liftoff.sample
    if p is None or not math.isfinite(p.q1_rad):
        return 0.0, 0.0
    c, c_rate = com_offset_m(terms, scale, p.q1_rad, p.q2_rad, p.qd1_rad_s, p.qd2_rad_s)
    return c + c_rate * (liftoff.t_s - p.t_s), c_rate


def touchdown_end(terms: ComTerms, scale: float, prev: Sample | None, x: Sample, t_td: float, hip_td: float,
                  floor_s: float) -> ArcEnd:
    """The touchdown as an arc end: the COM's offset of the last flight sample carried to t_td; its
    time uniform within the interval it was back-dated in."""
    p = prev if prev is not None else x
    if not math.isfinite(p.q1_rad):
        return ArcEnd(t_td, hip_td, 0.0, floor_s)
    c, c_rate = com_offset_m(terms, scale, p.q1_rad, p.q2_rad, p.qd1_rad_s, p.qd2_rad_s)
    interval = x.t_s - p.t_s
    return ArcEnd(t_td, hip_td, c + c_rate * (t_td - p.t_s), max(interval / math.sqrt(12.0), floor_s),
                  p.trunk_rate_m_s if math.isfinite(p.trunk_rate_m_s) else 0.0, c_rate)


#: PlannerState.apex before a flight's first sample: (the COM's apex time, not yet known; no sample
#: nearer to it than infinity; its joints)
NO_APEX = (math.nan, math.inf, math.nan, math.nan)


def nearer_apex(best: tuple[float, float, float, float], terms: ComTerms, scale: float, liftoff: Liftoff,
                g_up: float, x: Sample) -> tuple[float, float, float, float]:
    """(the COM's apex time, |x's time to it|, q1, q2) of the flight sample nearest the apex so far:
    the apex time from the liftoff's COM speed once, at the flight's first sample; the joints, so
    that the COM's offset there is taken at the link scale of the touchdown, which the flight may
    change."""
    if not math.isfinite(x.q1_rad):
        return best
    t_apex = best[0]
    if not math.isfinite(t_apex):
        t_apex = liftoff.t_s + (liftoff.speed_m_s + _liftoff_com(terms, scale, liftoff)[1]) / g_up
    distance = abs(x.t_s - t_apex)
    if distance >= best[1]:   # never at the first sample: NO_APEX's distance is infinite
        return best
    return t_apex, distance, x.q1_rad, x.q2_rad
