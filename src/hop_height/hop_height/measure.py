"""What one hop's flight measured: its summit with the standard error (planner.estimator), and the
rail's friction learnt from it (summit.rail_online). Pure Python; the planner's glue to
flight_arc.py and summit.py.
"""

from __future__ import annotations

import math
from typing import Any

from hop_height.flight_arc import (
    RailFilter,
    arc_summit,
    com_offset_m,
    liftoff_end,
    nearer_apex,
    rail_update,
    touchdown_end,
)
from hop_height.planner_params import PlannerParams
from hop_height.sample import Sample
from hop_height.summit import summit_asymmetric, summit_from_flight_time


def rail_now(params: PlannerParams, rail: RailFilter | None) -> tuple[float, float, float]:
    """(g, a, the standard deviation of a) for this hop, the rising trunk decelerated by g + a: a
    the filter's, or the model's."""
    g, a = 0.5 * (params.g_up_m_s2 + params.g_down_m_s2), 0.5 * (params.g_up_m_s2 - params.g_down_m_s2)
    std = params.rail.prior_std_m_s2 if params.rail is not None else 0.0
    if params.rail_online and rail is not None:
        a, std = rail.a_m_s2, rail.std_m_s2
    return g, a, std


def apex_so_far(params: PlannerParams, s: Any, in_flight: bool, x: Sample) -> tuple[float, float, float, float]:
    """PlannerState.apex after sample x: with the 'com' estimator, in a flight whose liftoff is
    settled, the joints of the sample nearest the COM's apex (the trunk's apex is the COM's minus
    its offset there). The other estimators need none of it."""
    if params.estimator != "com" or params.com_terms is None or not in_flight or s.liftoff is None:
        return s.apex
    g, a, _ = rail_now(params, s.rail)
    return nearer_apex(s.apex, params.com_terms, s.link_scale, s.liftoff, g + a, x)


def measure_summit(params: PlannerParams, s: Any, prev: Sample | None, x: Sample, t_td: float,
                   hip_td: float) -> tuple[float, float]:
    """(the summit the flight that ended at t_td measured, its standard error: NaN for 'eq13').
    `s`: the PlannerState (its liftoff, link scale, apex and rail)."""
    flight, drop = t_td - s.t_liftoff_s, s.hip_liftoff_m - hip_td
    if not flight > 0.0:
        return math.nan, math.nan
    if params.estimator == "eq13":
        return float(summit_from_flight_time(flight, drop, params.g_up_m_s2)), math.nan
    if params.com_terms is None or s.liftoff is None:
        return float(summit_asymmetric(flight, drop, params.g_up_m_s2, params.g_down_m_s2)), math.nan
    g, a, a_std = rail_now(params, s.rail)
    lo, _ = liftoff_end(params.com_terms, s.link_scale, s.liftoff, params.timing_floor_s, params.chatter_margin_n)
    td = touchdown_end(params.com_terms, s.link_scale, prev, x, t_td, hip_td, params.timing_floor_s)
    apex = com_offset_m(params.com_terms, s.link_scale, s.apex[2], s.apex[3])[0] if math.isfinite(s.apex[1]) \
        else td.com_m
    if params.estimator == "asymmetric":   # the trunk's own arc: the same with no COM below the hip
        lo, td, apex = lo._replace(com_m=0.0, com_rate_m_s=0.0), td._replace(com_m=0.0, com_rate_m_s=0.0), 0.0
    return arc_summit(lo, td, apex, g, a, a_std if params.rail_online else 0.0)


def learn_rail(params: PlannerParams, s: Any, prev: Sample | None, x: Sample, t_td: float,
               hip_td: float) -> RailFilter | None:
    """summit.rail_online: this hop's flight time and COM liftoff speed into the rail's filter."""
    if not (params.rail_online and params.rail is not None and params.com_terms is not None
            and s.liftoff is not None):
        return s.rail
    lo, speed = liftoff_end(params.com_terms, s.link_scale, s.liftoff, params.timing_floor_s, params.chatter_margin_n)
    td = touchdown_end(params.com_terms, s.link_scale, prev, x, t_td, hip_td, params.timing_floor_s)
    return rail_update(params.rail, s.rail or RailFilter.initial(params.rail), lo, td, speed,
                       rail_now(params, s.rail)[0])
