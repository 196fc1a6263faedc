"""The hopping planner: state machine, bottom height, summit estimate and stiffness. Pure Python.

One `planner_step(params, state, sample)` per joint-state sample returns the new state and what to
publish. Per hop: FLIGHT (flight VMC) -> TOUCHDOWN (the ground force estimate rose: the flight
that ended gives the summit (measure.py) and one HopReport) -> BOTTOM
(h_B, and k = S(h_d + c, h_B) from the height map with a per-hop correction c) -> TAKEOFF (takeoff
VMC until the force runs out) -> LIFTOFF (flight VMC; when the foot left is settled over the next
samples, hop_height.liftoff). The map's correction is "rls" (adaptation.py) or "relative"; a hop
that is an outlier, disturbed, or whose flight time does not fit its liftoff speed is reported and
not learned from. docs/architecture.md, "The planner", says why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, NamedTuple

from hop_height.adaptation import RlsState, rls_goal_m, rls_update
from hop_height.contact import LinkScaleFit, link_scale_at_touchdown, link_scale_flight_sample
from hop_height.flight_arc import NO_APEX, RailFilter
from hop_height.forward import Stride, at_liftoff, at_touchdown, hop_speeds, in_stance, steered
from hop_height.height_map import solve_stiffness
from hop_height.liftoff import (
    ForceWindow,
    Liftoff,
    LiftoffSearch,
    advance_liftoff_search,
    date_liftoff,
    force_window,
    touchdown_time,
)
from hop_height.measure import apex_so_far, learn_rail, measure_summit, rail_now
from hop_height.planner_params import PlannerParams
from hop_height.report import HopReport
from hop_height.sample import Sample
from hop_height.state_machine import Inputs, MachineState, Phase, step
from hop_vmc.vmc import VmcTarget


@dataclass(frozen=True)
class PlannerState:
    machine: MachineState = field(default_factory=MachineState)
    target_m: float = 0.5
    correction_ratio: float = 0.0
    prev: Sample | None = None
    h_b_m: float = math.inf
    t_touchdown_s: float = math.nan
    hip_touchdown_m: float = math.nan
    t_bottom_s: float = math.nan
    t_liftoff_s: float = math.nan
    hip_liftoff_m: float = math.nan
    liftoff_speed_m_s: float = math.nan   # the hip's rate relative to the toe at the liftoff sample
    k_n_per_m: float = math.nan
    takeoff_target_m: float = math.nan
    predicted_m: float = math.nan
    peak_current_a: float = 0.0
    hops: int = 0
    outliers_in_row: int = 0
    last_target_m: float = math.nan   # the target of the last reported hop
    # (interval middle [s], unfiltered F_z, its links' part [N]), newest last
    raw_forces: ForceWindow = ()
    liftoff_search: LiftoffSearch | None = None        # set from the liftoff decision until its time is settled
    liftoff: Liftoff | None = None                     # the settled liftoff of this flight
    link_fit: LinkScaleFit = LinkScaleFit()            # the force estimate's link scale (contact.py)
    gains: VmcTarget | None = None
    rls: RlsState = field(default_factory=RlsState)    # planner.adaptation "rls": the map's correction
    goal_m: float = math.nan                           # what the map was asked for at the last bottom
    low_hops: int = 0                                  # hops in a row whose summit was below down_summit_m
    stopped_reason: str = ""                           # why the planner stopped (phase STOPPED)
    max_gap_s: float = 0.0                             # the longest joint-state interval of this hop that counts
    extrapolated: bool = False                         # this hop's bottom was outside the map's domain
    landed_disturbed: bool = False                     # this hop began with the landing of a disturbed one
    flight_gap: tuple[float, float] = (-math.inf, 0.0)  # (end [s], length [s]) of the last long flight interval
    apex: tuple[float, float, float, float] = NO_APEX  # 'com': (t_apex, |t - t_apex| [s], q1, q2), nearest sample
    rail: RailFilter | None = None                     # 'com' with summit.rail_online: the rail's f/M
    stride: Stride = Stride()                          # forward.enabled: the forward speed (forward.py)

    @property
    def link_scale(self) -> float:
        return self.link_fit.scale


#: A long joint-state interval in flight this shortly before the touchdown decision disturbs the hop:
#: the estimate needs two samples after the contact to see it (qdd by backward difference), so a
#: stall across the contact ends a sample or two before the decision.
TOUCHDOWN_LOOKBACK_S = 0.01

_STATE_FIELDS = frozenset(f.name for f in fields(PlannerState))


def _with(state: PlannerState, **changes: Any) -> PlannerState:
    """dataclasses.replace(state, **changes) without its __init__ call (PlannerState checks nothing
    there): ~1 us against ~40 us here, and it runs several times per joint state."""
    unknown = changes.keys() - _STATE_FIELDS
    if unknown:
        raise TypeError(f"PlannerState has no field {sorted(unknown)}")
    new = object.__new__(PlannerState)
    new.__dict__.update(state.__dict__, **changes)
    return new


class PlannerOutput(NamedTuple):
    phase: Phase | None            # set when the phase changed
    gains: VmcTarget | None        # set when the VMC target changed
    summit_m: float | None         # set once per touchdown after a flight
    report: HopReport | None
    notes: tuple[str, ...]         # warnings for the log


def planner_step(params: PlannerParams, state: PlannerState, x: Sample) -> tuple[PlannerState, PlannerOutput]:
    """Advance the planner by one joint-state sample."""
    notes: list[str] = []
    if state.machine.phase is Phase.STOPPED:
        return state, PlannerOutput(None, None, None, None, ())
    first_gains = params.flight_gains if state.gains is None else None   # first sample: start compliant
    if first_gains is not None:
        state = _with(state, gains=params.flight_gains, machine=MachineState(Phase.FLIGHT, x.t_s))
    machine = step(state.machine, Inputs(x.t_s, x.leg_length_m, x.trunk_rate_m_s, x.contact_force_n,
                                         x.contact_force_raw_n), params.machine)
    s = _observe(params, state, machine, x)
    phase, gains, summit, report = None, first_gains, None, None
    if machine.phase is not state.machine.phase:
        phase = machine.phase
        if phase is Phase.TOUCHDOWN and state.machine.phase is Phase.FLIGHT:
            s, summit, report = _landed(params, s, state.prev, x, notes)
            if s.machine.phase is Phase.STOPPED:
                return s, PlannerOutput(Phase.STOPPED, params.flight_gains, None, None, (s.stopped_reason,))
        elif phase is Phase.TOUCHDOWN:  # takeoff abandoned
            notes.append("no liftoff within the takeoff timeout: thrust abandoned")
            gains = params.flight_gains
        elif phase is Phase.BOTTOM:
            s, gains = _on_bottom(params, s, x, notes)
            phase = s.machine.phase   # FLIGHT or STOPPED with no ground under the foot
            if phase is Phase.STOPPED:
                return s, PlannerOutput(phase, gains, None, None, (*notes, s.stopped_reason))
        elif phase is Phase.LIFTOFF:
            stance = tuple(p for p in (state.prev, x) if p is not None)
            search = LiftoffSearch(x.t_s, s.raw_forces, s.link_scale, stance)
            s = _with(s, liftoff_search=search, liftoff=None, t_liftoff_s=math.nan)
            gains = params.flight_gains
    if machine.phase is Phase.TOUCHDOWN:
        s = _with(s, h_b_m=min(s.h_b_m, x.hip_height_m))
    if params.forward is not None:
        s, gains = _steer(params, state, s, phase, gains, x)
    if gains is not None:
        s = _with(s, gains=gains)
    return s, PlannerOutput(phase, gains, summit, report, tuple(notes))


def _steer(params: PlannerParams, before: PlannerState, s: PlannerState, phase: Phase | None,
           gains: VmcTarget | None, x: Sample) -> tuple[PlannerState, VmcTarget | None]:
    """Forward speed (forward.py; the touchdown is noted in _landed): a settled liftoff learnt from
    (and the flight's angle set again), the VMC's angle spring at the stance's rest angle in a
    stance and at the touchdown angle in the flight."""
    stance = s.machine.phase in (Phase.TOUCHDOWN, Phase.BOTTOM, Phase.TAKEOFF)
    stride = in_stance(params.forward, s.stride, x) if stance else s.stride
    if phase is Phase.TOUCHDOWN and before.machine.phase is Phase.FLIGHT:
        gains = gains or params.flight_gains
    if before.liftoff is None and s.liftoff is not None:
        stride = at_liftoff(params.forward, stride, s.liftoff.t_s, s.liftoff.sample)
        gains = gains or params.flight_gains
    if gains is not None:
        gains = steered(params.forward, stride, gains, stance, params.machine.flight_length_m)
    return (s if stride is s.stride else _with(s, stride=stride)), gains


def _observe(params: PlannerParams, state: PlannerState, machine: MachineState, x: Sample) -> PlannerState:
    """What one sample tells before any phase change: the peak current, the force window, the
    longest interval that counts, and the liftoff search or the link scale's flight sample."""
    peak = max(state.peak_current_a, x.current_abs_max_a if math.isfinite(x.current_abs_max_a) else 0.0)
    window = force_window(state.raw_forces, state.prev, x, params.liftoff_fit_samples)
    # a late sample disturbs the hop in the stance (the set point held that long changes what the
    # spring puts in) and where it dates the touchdown or the liftoff; in mid-flight it changes nothing
    gap = x.t_s - state.prev.t_s if state.prev is not None and math.isfinite(state.prev.t_s) else 0.0
    counts = (state.machine.phase is not Phase.FLIGHT or machine.phase is not Phase.FLIGHT
              or state.liftoff_search is not None)
    s = _with(state, machine=machine, prev=x, peak_current_a=peak, raw_forces=window,
              max_gap_s=max(state.max_gap_s, gap) if counts else state.max_gap_s,
              flight_gap=(x.t_s, gap) if not counts and gap > params.disturbed_gap_s else state.flight_gap)
    s = _with(s, apex=apex_so_far(params, s, machine.phase is Phase.FLIGHT, x))
    if s.liftoff_search is not None:
        return _settle_liftoff(s, advance_liftoff_search(params.liftoff_rule, s.liftoff_search, x, window))
    if (params.link_scale_identify and machine.phase is Phase.FLIGHT and s.liftoff is not None
            and math.isfinite(s.liftoff.t_kin_s)   # the foot seen leaving, not only the force
            and math.isfinite(x.contact_force_raw_n) and math.isfinite(x.contact_force_links_raw_n)):
        fit = link_scale_flight_sample(params.link_scale_rule, s.link_fit, x.t_s, x.contact_force_raw_n,
                                       x.contact_force_links_raw_n)
        return _with(s, link_fit=fit)
    return s


def _landed(params: PlannerParams, s: PlannerState, prev: Sample | None, x: Sample,
            notes: list[str]) -> tuple[PlannerState, float | None, HopReport | None]:
    """The touchdown that ends a flight: the liftoff settled (and the link scale learnt from the
    flight), the hop measured and reported; the planner stops when the leg is down."""
    if x.t_s - s.flight_gap[0] <= TOUCHDOWN_LOOKBACK_S:   # a gap just before it dates it too
        s = _with(s, max_gap_s=max(s.max_gap_s, s.flight_gap[1]))
    if s.liftoff_search is not None:   # a flight shorter than the search: what the force said
        s = _settle_liftoff(s, date_liftoff(params.liftoff_rule, s.liftoff_search, math.inf, s.liftoff_search.scale))
    if params.link_scale_identify and not (s.landed_disturbed or _own_disturbance(params, s)):
        s = _with(s, link_fit=link_scale_at_touchdown(params.link_scale_rule, s.link_fit))
        if s.liftoff is not None and s.liftoff.search.scale != s.link_scale:
            # this flight has just taught the scale: when the force ran out, with it
            s = _settle_liftoff(s, date_liftoff(params.liftoff_rule, s.liftoff.search, s.liftoff.t_kin_s, s.link_scale))
    if params.forward is not None:   # the hop that ends, measured before it is reported
        t_td = touchdown_time(prev, x)[0]
        s = _with(s, stride=at_touchdown(params.forward, s.stride, t_td, x, t_td - s.t_liftoff_s))
    s, summit, report = _on_touchdown(params, s, prev, x, notes)
    if summit is not None:
        s = _with(s, low_hops=s.low_hops + 1 if summit < params.down_summit_m else 0)
        if s.low_hops >= params.down_hops:
            s = stop_planning(s, x.t_s, f"the leg is down: {s.low_hops} hops in a row with a summit under "
                                        f"{params.down_summit_m:.2f} m")
    return s, summit, report


def stop_planning(state: PlannerState, t_s: float, reason: str) -> PlannerState:
    """The run is over (the driver latched a fault, the leg is down): phase STOPPED from t_s on,
    for good; planner_step answers nothing more."""
    if state.machine.phase is Phase.STOPPED:
        return state
    return _with(state, machine=MachineState(Phase.STOPPED, t_s), stopped_reason=reason, liftoff_search=None)


def _settle_liftoff(s: PlannerState, result: LiftoffSearch | Liftoff) -> PlannerState:
    if isinstance(result, LiftoffSearch):
        return _with(s, liftoff_search=result)
    return _with(s, liftoff_search=None, liftoff=result, t_liftoff_s=result.t_s, hip_liftoff_m=result.hip_m,
                   liftoff_speed_m_s=result.speed_m_s)


def _on_touchdown(params: PlannerParams, s: PlannerState, prev: Sample | None, x: Sample,
                  notes: list[str]) -> tuple[PlannerState, float | None, HopReport | None]:
    t_td, hip_td = touchdown_time(prev, x)
    summit = None
    report = None
    own = _own_disturbance(params, s)
    disturbed = ", ".join(own) or (_AFTER_DISTURBED if s.landed_disturbed else "")
    if math.isfinite(s.t_liftoff_s):
        flight = t_td - s.t_liftoff_s
        drop = s.hip_liftoff_m - hip_td
        measured, measured_std = measure_summit(params, s, prev, x, t_td, hip_td)
        if math.isfinite(measured):
            summit = measured
            error = s.takeoff_target_m - measured
            ratio = s.correction_ratio
            # the planner expected to measure its target
            # the first hop at a new target may miss by much (a plant far from the map): it is
            # learned from; a miss that large at an unchanged target is an outlier
            outlier = abs(error) > params.outlier_m and s.takeoff_target_m == s.last_target_m
            outliers = s.outliers_in_row + 1 if outlier else 0
            # the flight time gives the summit only if the foot landed where it took off: the liftoff
            # speed says how high the trunk went whatever the ground did
            by_speed = s.liftoff_speed_m_s ** 2 / (2.0 * params.g_up_m_s2) if s.liftoff_speed_m_s > 0.0 else math.nan
            moved = (params.flight_check_ratio > 0.0 and math.isfinite(by_speed)
                     and abs(measured / by_speed - 1.0) > params.flight_check_ratio)
            if moved:
                notes.append(f"hop {s.hops + 1}: the flight time gives {measured:.3f} m, the liftoff speed "
                             f"{s.liftoff_speed_m_s:.2f} m/s {by_speed:.3f} m: the ground moved, not learned from")
            elif outlier and outliers == 1:
                notes.append(f"hop {s.hops + 1}: measured {measured:.3f} m for a target of {s.takeoff_target_m:.3f} m: "
                             "outlier (ground moved?), not used for the correction")
            elif math.isfinite(error) and params.adaptation == "relative" and not disturbed:
                ratio = min(max(ratio + params.correction_gain * error / s.takeoff_target_m,
                                -params.max_correction_ratio), params.max_correction_ratio)
            rls = s.rls
            if disturbed:
                notes.append(f"hop {s.hops + 1}: disturbed ({disturbed}): reported, not learned from")
            skipped = moved or (outlier and outliers == 1) or bool(disturbed)   # the first outlier in a row only
            if params.adaptation == "rls" and not skipped:
                rls = rls_update(params.rls, rls, s.predicted_m, measured, s.h_b_m)
            report = HopReport(s.takeoff_target_m, s.predicted_m, measured, s.k_n_per_m, s.h_b_m, s.t_touchdown_s,
                               s.t_bottom_s, s.t_liftoff_s, t_td, s.peak_current_a, s.goal_m - s.takeoff_target_m,
                               1.0 if disturbed else 0.0, measured_std, rail_now(params, s.rail)[1],
                               *(hop_speeds(s.stride, x.leg_angle_rad) if params.forward else ()))
            rail = s.rail if skipped else learn_rail(params, s, prev, x, t_td, hip_td)
            s = _with(s, correction_ratio=ratio, hops=s.hops + 1, outliers_in_row=outliers,
                        last_target_m=s.takeoff_target_m, rls=rls, rail=rail)
        else:
            notes.append(f"flight of {flight:.3f} s with a drop of {drop:.3f} m fits no ballistic arc")
    return _with(s, t_touchdown_s=t_td, hip_touchdown_m=hip_td, h_b_m=x.hip_height_m,
                 t_liftoff_s=math.nan, liftoff_speed_m_s=math.nan, liftoff=None, peak_current_a=0.0, max_gap_s=0.0,
                 extrapolated=False, landed_disturbed=bool(own) and report is not None, apex=NO_APEX), summit, report


def _own_disturbance(params: PlannerParams, s: PlannerState) -> list[str]:
    """Why this hop (touchdown to touchdown) is by itself no measure of the map: a late sample in
    its stance or at its liftoff or touchdown (the drives held a set point that long: a stalled
    loop, a late SYNC), or a bottom the map does not know. Empty: none. Such a hop disturbs the
    next one too (PlannerState.landed_disturbed): its touchdown speed and bottom came from a disturbed
    flight (seen: 6 cm over after a stall in a takeoff); a hop disturbed only so does not pass it on."""
    why = []
    if s.max_gap_s > params.disturbed_gap_s:
        why.append(f"a joint-state interval of {s.max_gap_s * 1000:.1f} ms")
    if s.extrapolated:
        why.append(f"the bottom {s.h_b_m:.3f} m outside the map's domain")
    return why


_AFTER_DISTURBED = "the landing of a disturbed hop"


def _no_stance(params: PlannerParams, s: PlannerState, x: Sample, h_b: float, notes: list[str]) -> PlannerState:
    """A bottom that the stance did not compress to (not a touchdown compression below the flight
    length) has no ground under the foot (seen after a stall in a takeoff: h_B 0.70 m, and a clipped
    3000 N/m spring drove the leg into its joint limit in the air): no takeoff, the flight VMC on;
    down_hops of them in a row are a leg that is down, as low hops are."""
    notes.append(f"bottom at h_B = {h_b:.3f} m, the leg never shorter than its flight length "
                 f"{params.machine.flight_length_m:.3f} m: no ground under the foot, no takeoff")
    s = _with(s, machine=MachineState(Phase.FLIGHT, x.t_s), low_hops=s.low_hops + 1)
    if s.low_hops < params.down_hops:
        return s
    return stop_planning(s, x.t_s, f"the leg is down: {s.low_hops} stances in a row without a compressed leg")


def _on_bottom(params: PlannerParams, s: PlannerState, x: Sample, notes: list[str]) -> tuple[PlannerState, VmcTarget]:
    h_b = s.h_b_m if math.isfinite(s.h_b_m) else x.hip_height_m
    if h_b > params.machine.touchdown_length_m:
        return _no_stance(params, s, x, h_b, notes), params.flight_gains
    if params.adaptation == "rls":
        goal = rls_goal_m(params.rls, s.rls, s.target_m, h_b)
    else:
        goal = s.target_m * (1.0 + s.correction_ratio)
    lo, hi = params.height_map.h_b_range_m
    if not lo <= h_b <= hi:
        notes.append(f"bottom height {h_b:.3f} m outside the map's domain [{lo:.3f}, {hi:.3f}] m")
    extrapolated = h_b < lo < params.takeoff_length_m
    if extrapolated:
        # deeper than the map knows (a leg that sagged while its drives held zero): the quadratic
        # extrapolated there asks for k_min and the spring, compressed that far, threw the trunk
        # 1.9 m (seen on the wall-clock leg). Plan at the domain's edge and store what the spring
        # stores there: k (L_to - h_B)^2 = k_edge (L_to - lo)^2, a hop lower rather than higher
        edge = solve_stiffness(params.height_map, goal, lo, params.k_min_n_per_m, params.k_max_n_per_m)
        k = edge.k_n_per_m * ((params.takeoff_length_m - lo) / (params.takeoff_length_m - h_b)) ** 2
        predicted = edge.predicted_height_m
        notes.append(f"bottom {h_b:.3f} m below the map's domain: k {k:.0f} N/m stores what "
                     f"{edge.k_n_per_m:.0f} N/m stores from {lo:.3f} m")
    else:
        sol = solve_stiffness(params.height_map, goal, h_b, params.k_min_n_per_m, params.k_max_n_per_m)
        k, predicted = sol.k_n_per_m, sol.predicted_height_m
        if not sol.reachable:
            notes.append(f"{goal:.3f} m not reachable from h_B = {h_b:.3f} m: k clamped to {k:.0f} N/m")
    s = _with(s, t_bottom_s=x.t_s, h_b_m=h_b, k_n_per_m=k, takeoff_target_m=s.target_m, predicted_m=predicted,
              goal_m=goal, extrapolated=extrapolated)
    return s, params.takeoff_gains(k)


