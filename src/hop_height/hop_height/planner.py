"""The hopping planner: state machine, bottom height, summit estimate and stiffness. Pure Python.

One `planner_step(params, state, sample)` per joint-state sample returns the new state and what to
publish. Per hop:

- FLIGHT: flight VMC (l0 = 0.5 m, k = 1000 N/m, c = 30 N s/m in the paper).
- TOUCHDOWN: the ground force estimate rose (or, without one, the leg compressed); the time of
  contact is back-dated within the last sample interval from the leg's rate before and after the
  impact (_touchdown_time), which removes most of the up-to-2 ms sampling error from the flight
  time. The flight that just ended gives the summit height (eq. 13, or the asymmetric estimator)
  and one hop report. Before that, with contact.identify_link_scale, the flight teaches the
  force estimate's link scale (_learn_link_scale: in flight the estimate must read zero), and the
  liftoff is dated again if the scale changed.
- BOTTOM: h_B is the lowest hip height seen in stance; the stiffness for the next takeoff is
  k = S(h_d + c, h_B) from the height map, where c is a per-hop correction (below).
- TAKEOFF: takeoff VMC (k, c = 0, l0 = 0.6 m) until the unfiltered force estimate falls below
  liftoff_force_n (or the leg reaches the liftoff length).
- LIFTOFF: back to the flight VMC. That switch itself ends the stance: the flight VMC pulls the
  foot up (k (l - l0) + c l_dot, ~150 N), so the foot leaves the ground when the flight current
  reaches the motors, one period or more after the decision, while the force estimate still reads
  10-20 N. When the liftoff happened is settled over the next samples (_LiftoffSearch): the
  hip's rate relative to the toe, which follows the trunk while the toe stands, drops away from the
  ballistic continuation (by ~0.5 m/s per 2 ms once the foot is pulled up) -- the kinematic
  liftoff, extrapolated back to where that drop began; unless the force ran out before (the
  force ramp, a line through the last liftoff_fit_samples unfiltered values, reached zero
  first). The hip's height there is the last stance sample's, extrapolated with its rate.

Each hop corrects the map (planner.adaptation): "rls", recursive least squares on
h = a f + b + c (h_B - h_ref) (adaptation.py), or "relative": the map is asked for h_d (1 + r), and
after every hop r += gain (h_d - h_measured) / h_d, clamped. Either skips a hop whose error is an
outlier (the ground moved, as in the paper's stool experiment, where the measured height is
meaningless) or whose flight time does not fit its liftoff speed (the foot landed elsewhere than
it took off); a second outlier in a row is learned from (a plant far from the model misses every
hop by that much, a moved ground only one), and so is the first hop at a new target. This is the
online rectification the paper proposes in its discussion; "relative" with gain 0 is the paper's
open loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, Mapping, NamedTuple

import numpy as np

from hop_vmc.kinematics import LegGeometry, leg_pose
from hop_height.height_map import HeightMap, solve_stiffness
from hop_height.adaptation import ADAPTATIONS, RlsParams, RlsState, rls_goal_m, rls_update
from hop_height.state_machine import Inputs, MachineState, Phase, StateMachineParams, step
from hop_height.summit import summit_asymmetric, summit_from_flight_time

#: Labels of /hop/hop_report, in order: the hop's target, the map's prediction for the k used
#: (for the corrected goal), the measured summit (eq. 13 / asymmetric), k, h_B, the times of the
#: stance's touchdown, bottom and liftoff, the time of the landing that ended the flight, the peak
#: |current| commanded in the hop, and the correction the map was asked to add.
HOP_REPORT_FIELDS: tuple[str, ...] = (
    "target_m", "predicted_m", "measured_m", "k_n_per_m", "h_b_m", "t_touchdown_s", "t_bottom_s",
    "t_liftoff_s", "t_landing_s", "peak_current_a", "correction_m", "disturbed",
)
#: The report's fields that came after the first (a bag recorded before lacks them): `disturbed`.
HOP_REPORT_ADDED = 1


class TargetRejected(ValueError):
    """A target height that the planner will not take."""


@dataclass(frozen=True)
class Gains:
    """One VMC set point, in the order of /hop/vmc_target."""

    leg_length_m: float
    leg_angle_rad: float
    k_length_n_per_m: float
    c_length_ns_per_m: float
    k_angle_nm_per_rad: float
    c_angle_nms_per_rad: float

    def as_tuple(self) -> tuple[float, ...]:
        return (self.leg_length_m, self.leg_angle_rad, self.k_length_n_per_m, self.c_length_ns_per_m,
                self.k_angle_nm_per_rad, self.c_angle_nms_per_rad)


@dataclass(frozen=True)
class PlannerParams:
    machine: StateMachineParams
    height_map: HeightMap
    flight_k_n_per_m: float = 1000.0
    flight_c_ns_per_m: float = 30.0
    takeoff_length_m: float = 0.6
    takeoff_c_ns_per_m: float = 0.0
    angle_k_nm_per_rad: float = 100.0
    angle_c_nms_per_rad: float = 4.0
    k_min_n_per_m: float = 800.0
    k_max_n_per_m: float = 3000.0
    g_up_m_s2: float = 11.0
    g_down_m_s2: float = 8.6
    estimator: str = "asymmetric"          # or "eq13" (one g' = g_up)
    min_target_m: float = 0.2
    max_target_m: float = 1.0
    correction_gain: float = 0.8
    max_correction_ratio: float = 0.5
    outlier_m: float = 0.15
    flight_check_ratio: float = 0.3        # summit from the flight time vs from the liftoff speed; 0: off
    adaptation: str = "relative"           # or "rls" (hop_height/adaptation.py)
    rls: RlsParams = field(default_factory=RlsParams)
    liftoff_rate_drop_m_s: float = 0.2     # the hip's rate below the ballistic by this: the foot is off
    liftoff_search_s: float = 0.012        # how long after the liftoff decision the drop is looked for
    liftoff_fit_samples: int = 5           # unfiltered force values in the line that says when the force ran out
    link_scale_identify: bool = False      # learn the force estimate's link scale from the flights
    link_scale_prior_weight_n2: float = 1.0e4   # how much the scale's prior (1: robot.yaml's links) weighs [N^2]
    link_scale_forgetting: float = 0.9     # per flight
    link_scale_max: float = 3.0            # the scale is kept in [0, this]
    link_scale_guard_s: float = 0.02       # flight samples this close before the touchdown decision are not used
    link_scale_min_links_force_n: float = 10.0   # flight samples whose links' part is smaller are not used
    down_summit_m: float = 0.05            # a hop whose summit estimate is below this is no hop ...
    down_hops: int = 3                     # ... and this many in a row: the leg is down, the planner stops
    disturbed_gap_s: float = 0.01          # a longer joint-state interval in a hop: disturbed, not learned from

    def __post_init__(self) -> None:
        if self.adaptation not in ADAPTATIONS:
            raise ValueError(f"PlannerParams.adaptation must be one of {ADAPTATIONS}, got {self.adaptation!r}")
        if self.estimator not in ("asymmetric", "eq13"):
            raise ValueError(f"PlannerParams.estimator must be 'asymmetric' or 'eq13', got {self.estimator!r}")
        if not 0.0 <= self.correction_gain <= 1.0:
            raise ValueError(f"PlannerParams.correction_gain must be in [0, 1], got {self.correction_gain}")
        if not 0.0 < self.min_target_m < self.max_target_m:
            raise ValueError(f"PlannerParams needs 0 < min_target_m < max_target_m, got "
                             f"{self.min_target_m}, {self.max_target_m}")
        if not 0.0 < self.k_min_n_per_m < self.k_max_n_per_m:
            raise ValueError("PlannerParams needs 0 < k_min_n_per_m < k_max_n_per_m")
        if not (math.isfinite(self.flight_check_ratio) and self.flight_check_ratio >= 0.0):
            raise ValueError(f"PlannerParams.flight_check_ratio must be finite and >= 0, got {self.flight_check_ratio}")
        if not (math.isfinite(self.liftoff_rate_drop_m_s) and self.liftoff_rate_drop_m_s > 0.0):
            raise ValueError(f"PlannerParams.liftoff_rate_drop_m_s must be finite and > 0, got {self.liftoff_rate_drop_m_s}")
        if not (math.isfinite(self.liftoff_search_s) and self.liftoff_search_s >= 0.0):
            raise ValueError(f"PlannerParams.liftoff_search_s must be finite and >= 0, got {self.liftoff_search_s}")
        if self.liftoff_fit_samples < 2:
            raise ValueError(f"PlannerParams.liftoff_fit_samples must be >= 2, got {self.liftoff_fit_samples}")
        for name in ("link_scale_prior_weight_n2", "link_scale_max", "link_scale_guard_s", "link_scale_min_links_force_n"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0.0):
                raise ValueError(f"PlannerParams.{name} must be finite and > 0, got {getattr(self, name)}")
        if not (math.isfinite(self.disturbed_gap_s) and self.disturbed_gap_s > 0.0):
            raise ValueError(f"PlannerParams.disturbed_gap_s must be finite and > 0, got {self.disturbed_gap_s}")
        if not 0.0 < self.link_scale_forgetting <= 1.0:
            raise ValueError(f"PlannerParams.link_scale_forgetting must be in (0, 1], got {self.link_scale_forgetting}")

    @property
    def flight_gains(self) -> Gains:
        return Gains(self.machine.flight_length_m, 0.0, self.flight_k_n_per_m, self.flight_c_ns_per_m,
                     self.angle_k_nm_per_rad, self.angle_c_nms_per_rad)

    def takeoff_gains(self, k_n_per_m: float) -> Gains:
        return Gains(self.takeoff_length_m, 0.0, k_n_per_m, self.takeoff_c_ns_per_m,
                     self.angle_k_nm_per_rad, self.angle_c_nms_per_rad)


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
    raw_forces: tuple[tuple[float, float, float], ...] = ()   # (interval middle [s], unfiltered F_z, its links' part [N]), newest last
    liftoff_search: "_LiftoffSearch | None" = None      # set from the liftoff decision until its time is settled
    liftoff: "_Liftoff | None" = None                   # the settled liftoff of this flight
    link_scale: float = 1.0                            # the force estimate's link scale (contact.py)
    link_scale_sums: tuple[float, float] = (0.0, 0.0)  # over the flights, forgotten per flight: (sum D^2, sum F_0 D) [N^2]
    flight_sums: tuple[float, float] = (0.0, 0.0)      # the same for this flight so far
    flight_recent: tuple[tuple[float, float, float], ...] = ()   # (t, D^2, F_0 D) of the guard time, not yet summed
    gains: Gains | None = None
    rls: RlsState = field(default_factory=RlsState)    # planner.adaptation "rls": the map's correction
    goal_m: float = math.nan                           # what the map was asked for at the last bottom
    low_hops: int = 0                                  # hops in a row whose summit was below down_summit_m
    stopped_reason: str = ""                           # why the planner stopped (phase STOPPED)
    max_gap_s: float = 0.0                             # the longest joint-state interval of this hop that counts
    extrapolated: bool = False                         # this hop's bottom was outside the map's domain
    landed_disturbed: bool = False                     # this hop began with the landing of a disturbed one
    flight_gap: tuple[float, float] = (-math.inf, 0.0)  # (end [s], length [s]) of the last long flight interval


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
    gains: Gains | None            # set when the VMC target changed
    summit_m: float | None         # set once per touchdown after a flight
    report: tuple[float, ...] | None
    notes: tuple[str, ...]         # warnings for the log


def sample_from_joints(geometry: LegGeometry, q_rad: np.ndarray, qd_rad_s: np.ndarray, t_s: float,
                       current_abs_max_a: float = 0.0, contact_force_n: float = math.nan,
                       contact_force_raw_n: float = math.nan, contact_force_links_raw_n: float = math.nan) -> Sample:
    """The planner's view of one joint sample: leg length, the hip's height above the toe (-p_z)
    and its rate, from the encoders only."""
    pose = leg_pose(geometry, float(q_rad[0]), float(q_rad[1]), float(qd_rad_s[0]), float(qd_rad_s[1]))
    return Sample(t_s, pose.polar.length_m, -pose.z_m, -pose.z_rate_m_s, pose.polar.length_rate_m_s, current_abs_max_a,
                  contact_force_n, contact_force_raw_n, contact_force_links_raw_n)


def check_target(params: PlannerParams, target_m: float) -> float:
    """The target if it is acceptable, else TargetRejected with the reason."""
    if not math.isfinite(target_m):
        raise TargetRejected(f"target height must be finite, got {target_m}")
    if not params.min_target_m <= target_m <= params.max_target_m:
        raise TargetRejected(f"target height {target_m:.3f} m outside the reachable range "
                             f"[{params.min_target_m:.3f}, {params.max_target_m:.3f}] m")
    return float(target_m)


def reachable_range_m(height_map: HeightMap, k_min: float, k_max: float) -> tuple[float, float]:
    """Targets the map reaches from some bottom height of its domain with k in [k_min, k_max]
    (where a given bottom height cannot, the planner clamps k and says so)."""
    lo_hb, hi_hb = height_map.h_b_range_m
    grid = [lo_hb + i * (hi_hb - lo_hb) / 20 for i in range(21)]
    lows = [float(height_map.predict(k_min, h)) for h in grid]
    highs = [float(height_map.predict(k_max, h)) for h in grid]
    return min(lows), max(highs)


def _summit(params: PlannerParams, flight_s: float, drop_m: float) -> float:
    if params.estimator == "eq13":
        return float(summit_from_flight_time(flight_s, drop_m, params.g_up_m_s2))
    return float(summit_asymmetric(flight_s, drop_m, params.g_up_m_s2, params.g_down_m_s2))


def planner_step(params: PlannerParams, state: PlannerState, x: Sample) -> tuple[PlannerState, PlannerOutput]:
    """Advance the planner by one joint-state sample."""
    notes: list[str] = []
    if state.machine.phase is Phase.STOPPED:
        return state, PlannerOutput(None, None, None, None, ())
    if state.gains is None:  # first sample: start compliant
        state = _with(state, gains=params.flight_gains, machine=MachineState(Phase.FLIGHT, x.t_s))
        first_gains: Gains | None = params.flight_gains
    else:
        first_gains = None
    machine = step(state.machine, Inputs(x.t_s, x.leg_length_m, x.trunk_rate_m_s, x.contact_force_n,
                                         x.contact_force_raw_n), params.machine)
    peak = max(state.peak_current_a, x.current_abs_max_a if math.isfinite(x.current_abs_max_a) else 0.0)
    window = _force_window(params, state, x)
    # a late sample disturbs the hop in the stance (the set point held that long changes what the
    # spring puts in) and where it dates the touchdown or the liftoff; in mid-flight it changes nothing
    gap = x.t_s - state.prev.t_s if state.prev is not None and math.isfinite(state.prev.t_s) else 0.0
    counts = (state.machine.phase is not Phase.FLIGHT or machine.phase is not Phase.FLIGHT
              or state.liftoff_search is not None)
    s = _with(state, machine=machine, prev=x, peak_current_a=peak, raw_forces=window,
              max_gap_s=max(state.max_gap_s, gap) if counts else state.max_gap_s,
              flight_gap=(x.t_s, gap) if not counts and gap > params.disturbed_gap_s else state.flight_gap)
    if s.liftoff_search is not None:
        s = _settle_liftoff(s, _advance_liftoff_search(params, s.liftoff_search, x))
    elif (params.link_scale_identify and machine.phase is Phase.FLIGHT and s.liftoff is not None
          and math.isfinite(s.liftoff.t_kin_s)   # the foot seen leaving, not only the force
          and math.isfinite(x.contact_force_raw_n) and math.isfinite(x.contact_force_links_raw_n)):
        s = _flight_sample(params, s, x)
    phase, gains, summit, report = None, first_gains, None, None
    if machine.phase is not state.machine.phase:
        phase = machine.phase
        if phase is Phase.TOUCHDOWN and state.machine.phase is Phase.FLIGHT:
            if x.t_s - s.flight_gap[0] <= TOUCHDOWN_LOOKBACK_S:   # a gap just before it dates it too
                s = _with(s, max_gap_s=max(s.max_gap_s, s.flight_gap[1]))
            if s.liftoff_search is not None:   # a flight shorter than the search: what the force said
                s = _settle_liftoff(s, _date_liftoff(s.liftoff_search, math.inf, s.liftoff_search.scale))
            if params.link_scale_identify and not (s.landed_disturbed or _own_disturbance(params, s)):
                s = _learn_link_scale(params, s)
                if s.liftoff is not None and s.liftoff.search.scale != s.link_scale:
                    # this flight has just taught the scale: when the force ran out, with it
                    s = _settle_liftoff(s, _date_liftoff(s.liftoff.search, s.liftoff.t_kin_s, s.link_scale))
            s, summit, report = _on_touchdown(params, s, state.prev, x, notes)
            if summit is not None:
                s = _with(s, low_hops=s.low_hops + 1 if summit < params.down_summit_m else 0)
                if s.low_hops >= params.down_hops:
                    s = stop_planning(s, x.t_s, f"the leg is down: {s.low_hops} hops in a row with a summit under "
                                                f"{params.down_summit_m:.2f} m")
                    return s, PlannerOutput(Phase.STOPPED, params.flight_gains, None, None, (s.stopped_reason,))
        elif phase is Phase.TOUCHDOWN:  # takeoff abandoned
            notes.append("no liftoff within the takeoff timeout: thrust abandoned")
            gains = params.flight_gains
        elif phase is Phase.BOTTOM:
            s, gains = _on_bottom(params, s, x, notes)
        elif phase is Phase.LIFTOFF:
            search = _LiftoffSearch(x.t_s, window, s.link_scale, tuple(p for p in (state.prev, x) if p is not None))
            s = _with(s, liftoff_search=search, liftoff=None, t_liftoff_s=math.nan)
            gains = params.flight_gains
    if machine.phase is Phase.TOUCHDOWN:
        s = _with(s, h_b_m=min(s.h_b_m, x.hip_height_m))
    if gains is not None:
        s = _with(s, gains=gains)
    return s, PlannerOutput(phase, gains, summit, report, tuple(notes))


def stop_planning(state: PlannerState, t_s: float, reason: str) -> PlannerState:
    """The run is over (the driver latched a fault, the leg is down): phase STOPPED from t_s on,
    for good; planner_step answers nothing more."""
    if state.machine.phase is Phase.STOPPED:
        return state
    return _with(state, machine=MachineState(Phase.STOPPED, t_s), stopped_reason=reason, liftoff_search=None)


#: ref counts as having begun to drop (the pull began inside its interval) when its own drop from
#: the sample before is this fraction of liftoff_rate_drop_m_s (0.05 m/s at 0.2: above the stance's
#: few hundredths, below a quarter interval of the pull's ~0.5 m/s per 2 ms)
BEGUN_DROP_FRACTION = 0.25


class _LiftoffSearch(NamedTuple):
    """From the liftoff decision until the liftoff's time is settled: the decision's time, the
    last unfiltered force values up to it ((interval middle, F_z, links' part), estimated at link
    scale `scale`), the samples known to be stance (the decision's and the one before it, then each
    that stayed on the ballistic), and the first sample whose rate dropped away from it (None: not
    yet)."""

    t_decided_s: float
    window: tuple[tuple[float, float, float], ...]
    scale: float
    stance: tuple[Sample, ...]
    dropped: Sample | None = None


class _Liftoff(NamedTuple):
    """A settled liftoff, and what it was settled from (the flight's landing dates it again if the
    link scale the forces were estimated at has changed since)."""

    t_s: float
    hip_m: float
    speed_m_s: float
    search: _LiftoffSearch
    t_kin_s: float            # where the rate's drop began; inf: no drop found


def _force_window(params: PlannerParams, state: PlannerState, x: Sample) -> tuple[tuple[float, float, float], ...]:
    """The last liftoff_fit_samples (time, unfiltered force, its links' part) with x's. Each value
    is the mean over the interval before its sample, so it belongs to the interval's middle."""
    if not (math.isfinite(x.contact_force_raw_n) and state.prev is not None and x.t_s > state.prev.t_s):
        return ()
    mid = x.t_s - 0.5 * (x.t_s - state.prev.t_s)
    links = x.contact_force_links_raw_n if math.isfinite(x.contact_force_links_raw_n) else 0.0
    return (state.raw_forces + ((mid, x.contact_force_raw_n, links),))[-params.liftoff_fit_samples:]


def _force_ran_out_s(search: _LiftoffSearch, scale: float) -> float:
    """Where a straight line through the unfiltered force values up to the decision (at link scale
    `scale`) reaches zero (least squares; the velocity noise differentiated in the estimate averages
    down over the samples), not before the interval that ended at the decision began; inf when the
    force was not falling."""
    window = search.window
    if len(window) < 2:
        return math.inf
    t = np.array([w[0] for w in window])
    f = np.array([w[1] + (scale - search.scale) * w[2] for w in window])
    slope, offset = np.polyfit(t - t[-1], f, 1)
    if not slope < 0.0:
        return math.inf
    return max(float(t[-1] - offset / slope), search.stance[0].t_s)


def _rate_drop_m_s(params: PlannerParams, ref: Sample, x: Sample) -> float:
    """How far the hip's rate relative to the toe fell below the ballistic continuation of the
    stance sample ref: ~0 while the toe stands (the last stance force slows the trunk by less than
    g'), growing with the foot's acceleration once the flight VMC has pulled it off."""
    return ref.trunk_rate_m_s - params.g_up_m_s2 * (x.t_s - ref.t_s) - x.trunk_rate_m_s


def _date_liftoff(search: _LiftoffSearch, t_kin: float, scale: float) -> _Liftoff:
    """The liftoff from the rate's drop (t_kin) unless the force, at link scale `scale`, ran out
    first; without a drop (t_kin inf), where the force ran out, at most one period after the
    decision (the earliest the flight current reaches the motors). The hip's height and rate
    there: the last stance sample at or before it, extrapolated with its rate (the earliest one
    backwards)."""
    t_force = _force_ran_out_s(search, scale)
    stance = search.stance
    if math.isfinite(t_kin):
        t_lo = min(t_kin, t_force)
    else:
        first, decided = stance[0], stance[min(1, len(stance) - 1)]
        stance = (first, decided)
        t_lo = min(t_force, decided.t_s + (decided.t_s - first.t_s))
    before = [p for p in stance if p.t_s <= t_lo + 1e-12]
    p = before[-1] if before else stance[0]
    return _Liftoff(t_lo, p.hip_height_m + p.trunk_rate_m_s * (t_lo - p.t_s), p.trunk_rate_m_s, search, t_kin)


def _advance_liftoff_search(params: PlannerParams, search: _LiftoffSearch, x: Sample) -> _LiftoffSearch | _Liftoff:
    """One more sample after the decision: the search goes on, or the liftoff is settled."""
    if not (math.isfinite(x.trunk_rate_m_s) and x.t_s > search.stance[-1].t_s):
        return search
    ref = search.stance[-1]
    if search.dropped is not None:
        # the drop grows linearly from the liftoff: back along the line through the two samples,
        # measured from the stance sample before ref when ref itself had begun to drop (the pull
        # began inside ref's interval, too little to cross the threshold by ref)
        base = search.stance[-2] if len(search.stance) >= 2 else ref
        if _rate_drop_m_s(params, base, ref) < BEGUN_DROP_FRACTION * params.liftoff_rate_drop_m_s:
            base = ref
        d1, d2 = _rate_drop_m_s(params, base, search.dropped), _rate_drop_m_s(params, base, x)
        growth = (d2 - d1) / (x.t_s - search.dropped.t_s)
        t_kin = search.dropped.t_s - d1 / growth if growth > 0.0 else base.t_s
        t_kin = min(max(t_kin, base.t_s), search.dropped.t_s)
        return _date_liftoff(search, t_kin, search.scale)
    if _rate_drop_m_s(params, ref, x) > params.liftoff_rate_drop_m_s:
        return search._replace(dropped=x)
    if x.t_s - search.t_decided_s > params.liftoff_search_s:
        return _date_liftoff(search, math.inf, search.scale)
    return search._replace(stance=search.stance + (x,))


def _settle_liftoff(s: PlannerState, result: _LiftoffSearch | _Liftoff) -> PlannerState:
    if isinstance(result, _LiftoffSearch):
        return _with(s, liftoff_search=result)
    return _with(s, liftoff_search=None, liftoff=result, t_liftoff_s=result.t_s, hip_liftoff_m=result.hip_m,
                   liftoff_speed_m_s=result.speed_m_s)


def _flight_sample(params: PlannerParams, s: PlannerState, x: Sample) -> PlannerState:
    """One flight sample for the link scale: the ground force is zero, so F_0 + scale D should be.
    A sample waits link_scale_guard_s before it counts (the landing's impact comes before the
    touchdown decision). A sample whose links' part D is small teaches nothing but noise: the
    velocity noise, differentiated, enters F_0 and D alike, and their correlation biases the
    scale low (0.91 instead of 1.0 under 0.05 rad/s without this floor)."""
    d = x.contact_force_links_raw_n
    f0 = x.contact_force_raw_n - s.link_scale * d
    recent = s.flight_recent
    if abs(d) >= params.link_scale_min_links_force_n:
        recent += ((x.t_s, d * d, f0 * d),)
    dd, fd = s.flight_sums
    while recent and recent[0][0] < x.t_s - params.link_scale_guard_s:
        dd, fd = dd + recent[0][1], fd + recent[0][2]
        recent = recent[1:]
    return _with(s, flight_sums=(dd, fd), flight_recent=recent)


def _learn_link_scale(params: PlannerParams, s: PlannerState) -> PlannerState:
    """At touchdown: the scale that makes the flights' force estimate zero in the least-squares
    sense, min W (scale - 1)^2 + sum (F_0 + scale D)^2 over the flights (older ones forgotten),
    i.e. scale = (W - sum F_0 D) / (W + sum D^2)."""
    lam = params.link_scale_forgetting
    dd = lam * s.link_scale_sums[0] + s.flight_sums[0]
    fd = lam * s.link_scale_sums[1] + s.flight_sums[1]
    w = params.link_scale_prior_weight_n2
    scale = min(max((w - fd) / (w + dd), 0.0), params.link_scale_max)
    return _with(s, link_scale=scale, link_scale_sums=(dd, fd), flight_sums=(0.0, 0.0), flight_recent=())


def _touchdown_time(prev: Sample | None, x: Sample) -> tuple[float, float]:
    """(time, hip height above the toe) of the impact within the last sample interval: the leg
    moved at the previous sample's rate until the impact and at the current one after it (with
    the links' inertia the flight leg is not still, so its previous rate is not zero)."""
    if prev is None:
        return x.t_s, x.hip_height_m
    dt = x.t_s - prev.t_s
    rate_change = prev.leg_length_rate_m_s - x.leg_length_rate_m_s
    t_td = x.t_s
    if dt > 0.0 and rate_change > 0.0:
        # l_x = l_p + rate_p (t - t_p) + rate_x (t_x - t)  solved for t
        t_td = prev.t_s + (x.leg_length_m - prev.leg_length_m - x.leg_length_rate_m_s * dt) / rate_change
        t_td = min(max(t_td, prev.t_s), x.t_s)
    return t_td, prev.hip_height_m + prev.trunk_rate_m_s * (t_td - prev.t_s)


def _on_touchdown(params: PlannerParams, s: PlannerState, prev: Sample | None, x: Sample,
                  notes: list[str]) -> tuple[PlannerState, float | None, tuple[float, ...] | None]:
    t_td, hip_td = _touchdown_time(prev, x)
    summit = None
    report = None
    own = _own_disturbance(params, s)
    disturbed = ", ".join(own) or (_AFTER_DISTURBED if s.landed_disturbed else "")
    if math.isfinite(s.t_liftoff_s):
        flight = t_td - s.t_liftoff_s
        drop = s.hip_liftoff_m - hip_td
        measured = _summit(params, flight, drop) if flight > 0 else math.nan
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
            report = (s.takeoff_target_m, s.predicted_m, measured, s.k_n_per_m, s.h_b_m, s.t_touchdown_s,
                      s.t_bottom_s, s.t_liftoff_s, t_td, s.peak_current_a, s.goal_m - s.takeoff_target_m,
                      1.0 if disturbed else 0.0)
            s = _with(s, correction_ratio=ratio, hops=s.hops + 1, outliers_in_row=outliers,
                        last_target_m=s.takeoff_target_m, rls=rls)
        else:
            notes.append(f"flight of {flight:.3f} s with a drop of {drop:.3f} m fits no ballistic arc")
    return _with(s, t_touchdown_s=t_td, hip_touchdown_m=hip_td, h_b_m=x.hip_height_m,
                 t_liftoff_s=math.nan, liftoff_speed_m_s=math.nan, liftoff=None, peak_current_a=0.0, max_gap_s=0.0,
                 extrapolated=False, landed_disturbed=bool(own) and report is not None), summit, report


def _own_disturbance(params: PlannerParams, s: PlannerState) -> list[str]:
    """Why this hop (touchdown to touchdown) is by itself no measure of the map: a late sample in
    its stance or at its liftoff or touchdown (the drives held a set point that long: a stalled
    loop, a late SYNC), or a bottom the map does not know. Empty: none. Such a hop disturbs the
    next one too (PlannerState.landed_disturbed): its touchdown speed and bottom came from a
    disturbed flight (seen: 6 cm over after a hop that a stall in its takeoff cut to half its
    height); a hop disturbed only so does not pass it on."""
    why = []
    if s.max_gap_s > params.disturbed_gap_s:
        why.append(f"a joint-state interval of {s.max_gap_s * 1000:.1f} ms")
    if s.extrapolated:
        why.append(f"the bottom {s.h_b_m:.3f} m outside the map's domain")
    return why


_AFTER_DISTURBED = "the landing of a disturbed hop"


def _on_bottom(params: PlannerParams, s: PlannerState, x: Sample, notes: list[str]) -> tuple[PlannerState, Gains]:
    h_b = s.h_b_m if math.isfinite(s.h_b_m) else x.hip_height_m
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


class VmcSettings(NamedTuple):
    """The flight and takeoff VMC of robot.yaml, shared by the planner and the calibration."""

    flight_length_m: float
    flight_k_n_per_m: float
    flight_c_ns_per_m: float
    takeoff_length_m: float
    takeoff_c_ns_per_m: float
    angle_k_nm_per_rad: float
    angle_c_nms_per_rad: float
    liftoff_length_m: float


def vmc_settings_from_parameters(flat: Mapping[str, Any]) -> VmcSettings:
    """VmcSettings from robot.yaml's flat parameters (KeyError names a missing one)."""
    return VmcSettings(
        float(flat["flight_vmc.leg_length_m"]), float(flat["flight_vmc.k_length_n_per_m"]),
        float(flat["flight_vmc.c_length_ns_per_m"]), float(flat["takeoff_vmc.leg_length_m"]),
        float(flat["takeoff_vmc.c_length_ns_per_m"]), float(flat["vmc.angle_stiffness_nm_per_rad"]),
        float(flat["vmc.angle_damping_nms_per_rad"]), float(flat["state_machine.liftoff_length_m"]))


def planner_params_from_parameters(flat: Mapping[str, Any], height_map: HeightMap) -> PlannerParams:
    """PlannerParams from robot.yaml's flat parameters; the target range is narrowed to what the
    map can reach."""
    from hop_vmc.config import ConfigError, RobotModel

    model = RobotModel.from_parameters(flat)
    try:
        vmc = vmc_settings_from_parameters(flat)
        machine = StateMachineParams(
            flight_length_m=vmc.flight_length_m,
            **{name: float(flat[f"state_machine.{name}"]) for name in StateMachineParams.__dataclass_fields__
               if f"state_machine.{name}" in flat})
        k_min, k_max = float(flat["takeoff_vmc.min_k_n_per_m"]), float(flat["takeoff_vmc.max_k_n_per_m"])
        height_map = height_map.with_form(str(flat.get("planner.height_map_form", height_map.form)))
        lo, hi = reachable_range_m(height_map, k_min, k_max)
        return PlannerParams(
            machine=machine, height_map=height_map,
            flight_k_n_per_m=vmc.flight_k_n_per_m, flight_c_ns_per_m=vmc.flight_c_ns_per_m,
            takeoff_length_m=vmc.takeoff_length_m, takeoff_c_ns_per_m=vmc.takeoff_c_ns_per_m,
            angle_k_nm_per_rad=vmc.angle_k_nm_per_rad, angle_c_nms_per_rad=vmc.angle_c_nms_per_rad,
            k_min_n_per_m=k_min, k_max_n_per_m=k_max,
            g_up_m_s2=model.g_up_m_s2, g_down_m_s2=model.g_down_m_s2,
            estimator=str(flat.get("planner.estimator", "asymmetric")),
            min_target_m=max(float(flat["planner.min_target_m"]), lo),
            max_target_m=min(float(flat["planner.max_target_m"]), hi),
            correction_gain=float(flat["planner.correction_gain"]),
            max_correction_ratio=float(flat["planner.max_correction_ratio"]),
            outlier_m=float(flat["planner.outlier_m"]),
            flight_check_ratio=float(flat.get("planner.flight_check_ratio", PlannerParams.flight_check_ratio)),
            adaptation=str(flat.get("planner.adaptation", PlannerParams.adaptation)),
            link_scale_identify=bool(flat.get("contact.identify_link_scale", PlannerParams.link_scale_identify)),
            down_summit_m=float(flat.get("planner.down_summit_m", PlannerParams.down_summit_m)),
            down_hops=int(flat.get("planner.down_hops", PlannerParams.down_hops)),
            disturbed_gap_s=float(flat.get("planner.disturbed_gap_s", PlannerParams.disturbed_gap_s)),
            link_scale_prior_weight_n2=float(flat.get("contact.link_scale_prior_weight_n2",
                                                      PlannerParams.link_scale_prior_weight_n2)),
            link_scale_forgetting=float(flat.get("contact.link_scale_forgetting", PlannerParams.link_scale_forgetting)),
            link_scale_max=float(flat.get("contact.link_scale_max", PlannerParams.link_scale_max)),
            link_scale_guard_s=float(flat.get("contact.link_scale_guard_s", PlannerParams.link_scale_guard_s)),
            link_scale_min_links_force_n=float(flat.get("contact.link_scale_min_links_force_n",
                                                        PlannerParams.link_scale_min_links_force_n)),
            liftoff_rate_drop_m_s=float(flat.get("planner.liftoff_rate_drop_m_s", PlannerParams.liftoff_rate_drop_m_s)),
            liftoff_search_s=float(flat.get("planner.liftoff_search_s", PlannerParams.liftoff_search_s)),
            liftoff_fit_samples=int(flat.get("planner.liftoff_fit_samples", PlannerParams.liftoff_fit_samples)),
            # planner.rls_<field> in robot.yaml; a missing one keeps RlsParams' default
            rls=RlsParams(**{name: float(flat[f"planner.rls_{name}"]) for name in RlsParams.__dataclass_fields__
                             if f"planner.rls_{name}" in flat}))
    except KeyError as err:
        raise ConfigError(f"missing parameter {err}") from err
    except ValueError as err:
        raise ConfigError(str(err)) from err
