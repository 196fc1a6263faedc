"""When the foot left the ground and when it came back, dated from the samples around the
decisions. Pure Python.

The liftoff is settled over the samples after the decision (LiftoffSearch): the hip's rate
relative to the toe, which follows the trunk while the toe stands, drops away from the ballistic
continuation once the flight VMC pulls the foot up (the kinematic liftoff, extrapolated back to
where the drop began), unless the force ran out before: a line through the last unfiltered values
reached zero first or, where the force rose again on its way down (a foot that bounces), the
interval of its last touch. The touchdown is back-dated within the last sample interval from the
leg's rate before and after the impact (touchdown_time).
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from hop_height.sample import Sample

#: ref counts as having begun to drop (the pull began inside its interval) when its own drop from
#: the sample before is this fraction of the rate drop threshold (0.05 m/s at 0.2: above the
#: stance's few hundredths, below a quarter interval of the pull's ~0.5 m/s per 2 ms)
BEGUN_DROP_FRACTION = 0.25

#: A bounce is looked for up to this many force values after the decision, its last touch up to
#: one more (MuJoCo's ball: the decision came 1-3.4 ms before the last touch)
BOUNCE_AFTER_VALUES = 2

#: (interval middle [s], unfiltered F_z, its links' part [N]) of one sample, newest last
ForceWindow = tuple[tuple[float, float, float], ...]


class LiftoffRule(NamedTuple):
    """The planner's parameters the dating uses (PlannerParams)."""

    g_up_m_s2: float              # the trunk's deceleration on the way up
    rate_drop_m_s: float          # the hip's rate below the ballistic by this: the foot is off
    search_s: float               # how long after the liftoff decision the drop is looked for
    fit_samples: int              # unfiltered force values in the line that says when the force ran out
    level_s: float = 0.0          # the flight's level of the force estimate: its values up to this after the decision
    chatter_n: float = math.inf   # a force value above the one before by this: the foot left and came back
    touch_n: float = math.inf     # a force value this far above the flight's level: the foot touched in its interval


class LiftoffSearch(NamedTuple):
    """From the liftoff decision until the liftoff's time is settled: the decision's time, the
    last unfiltered force values up to it (estimated at link scale `scale`), the samples known to
    be stance (the decision's and the one before it, then each that stayed on the ballistic), the
    first sample whose rate dropped away from it (None: not yet), the unfiltered force values after
    the decision, and where the drop began once found (inf: not yet; the search waits for the
    force's flight level, LiftoffRule.level_s)."""

    t_decided_s: float
    window: ForceWindow
    scale: float
    stance: tuple[Sample, ...]
    dropped: Sample | None = None
    after: ForceWindow = ()
    t_kin_s: float = math.inf


class Liftoff(NamedTuple):
    """A settled liftoff, and what it was settled from (the flight's landing dates it again if the
    link scale the forces were estimated at has changed since)."""

    t_s: float
    hip_m: float
    speed_m_s: float
    search: LiftoffSearch
    t_kin_s: float            # where the rate's drop began; inf: no drop found
    t_force_s: float = math.inf   # where the force ran out (inf: it was not falling)
    sample: Sample | None = None  # the stance sample the hip's height and rate come from
    touch_interval_s: float = 0.0  # > 0: the force bounced, t_force_s is in the last touch's interval, this long
    t_force_std_s: float = 0.0    # the standard error of t_force_s where the line dated it (its fit's)


def force_window(window: ForceWindow, prev: Sample | None, x: Sample, fit_samples: int) -> ForceWindow:
    """The last fit_samples (time, unfiltered force, its links' part) with x's. Each value is the
    mean over the interval before its sample, so it belongs to the interval's middle."""
    if not (math.isfinite(x.contact_force_raw_n) and prev is not None and x.t_s > prev.t_s):
        return ()
    mid = x.t_s - 0.5 * (x.t_s - prev.t_s)
    links = x.contact_force_links_raw_n if math.isfinite(x.contact_force_links_raw_n) else 0.0
    return (window + ((mid, x.contact_force_raw_n, links),))[-fit_samples:]


def _at(search: LiftoffSearch, scale: float, w: tuple[float, float, float]) -> float:
    """A force value of the search at link scale `scale` (its links' part rescaled)."""
    return w[1] + (scale - search.scale) * w[2]


def flight_level_n(rule: LiftoffRule, search: LiftoffSearch, scale: float) -> float:
    """What the force estimate reads once the foot is off (joint friction and link inertia the
    model lacks; 10 N on a plant with 30 % more friction): the median of the values after the
    decision's next one, up to rule.level_s after the decision; 0 without any."""
    values = [_at(search, scale, w) for w in search.after[1:] if w[0] <= search.t_decided_s + rule.level_s]
    return float(np.median(values)) if values else 0.0


def first_rise(values: Sequence[float], margin: float) -> int | None:
    """The index of the first value the next one exceeds by more than margin (a foot that left
    and came back); None where none does."""
    return next((k for k, (a, b) in enumerate(zip(values, values[1:])) if b > a + margin), None)


def last_touch_s(rule: LiftoffRule, search: LiftoffSearch, scale: float, level: float) -> tuple[float, float]:
    """(where the foot last left, the interval it was dated in) when the force bounced on its way
    down (a value above the one before by rule.chatter_n, up to BOUNCE_AFTER_VALUES after the
    decision); (inf, 0) otherwise. The last touch is in the last interval whose value is
    rule.touch_n above the flight's level (up to one value more): where the line from the value
    before reaches the level when it was falling into it, else the interval's middle."""
    series = search.window + search.after[:BOUNCE_AFTER_VALUES + 1]
    f = [_at(search, scale, w) for w in series]
    if first_rise(f[:len(search.window) + BOUNCE_AFTER_VALUES], rule.chatter_n) is None:
        return math.inf, 0.0
    touched = [j for j in range(1, len(f)) if f[j] - level > rule.touch_n]
    if not touched:
        return math.inf, 0.0
    j = touched[-1]
    mid0, mid1 = series[j - 1][0], series[j][0]
    dt = mid1 - mid0
    if f[j - 1] > f[j]:
        t = mid1 + (f[j] - level) * dt / (f[j - 1] - f[j])
        return min(max(t, mid1 - 0.5 * dt), mid1 + dt), dt
    return mid1, dt


def force_ran_out_s(rule: LiftoffRule, search: LiftoffSearch, scale: float) -> tuple[float, float, float]:
    """(where the force ran out, the touch interval: > 0 where it bounced, last_touch_s; the line's
    standard error) at link scale `scale`: else where a straight line through the unfiltered values
    up to the decision reaches zero (least squares; the velocity noise differentiated in the
    estimate averages down over the samples), not before the interval that ended at the decision
    began, with the standard error of that zero from the fit's residuals; inf when the force was
    not falling. Zero, not the flight's level: what the estimate reads in the flight, where the
    flight VMC swings the links, is not what it read in the stance (massless links: 12 N in the
    flight, 0 at the end of the stance)."""
    touch = last_touch_s(rule, search, scale, flight_level_n(rule, search, scale))
    if math.isfinite(touch[0]):
        return (*touch, 0.0)
    window = search.window
    if len(window) < 2:
        return math.inf, 0.0, 0.0
    t = np.array([w[0] for w in window])
    f = np.array([_at(search, scale, w) for w in window])
    tau = t - t[-1]
    slope, offset = np.polyfit(tau, f, 1)
    if not slope < 0.0:
        return math.inf, 0.0, 0.0
    zero = -offset / slope
    n, spread = len(tau), float(np.sum((tau - tau.mean()) ** 2))
    resid = f - (slope * tau + offset)
    var = float(resid @ resid) / (n - 2) / slope ** 2 * (1.0 / n + (zero - tau.mean()) ** 2 / spread) if n > 2 else 0.0
    return max(float(t[-1] + zero), search.stance[0].t_s), 0.0, math.sqrt(var)


def rate_drop_m_s(g_up_m_s2: float, ref: Sample, x: Sample) -> float:
    """How far the hip's rate relative to the toe fell below the ballistic continuation of the
    stance sample ref: ~0 while the toe stands (the last stance force slows the trunk by less than
    g'), growing with the foot's acceleration once the flight VMC has pulled it off."""
    return ref.trunk_rate_m_s - g_up_m_s2 * (x.t_s - ref.t_s) - x.trunk_rate_m_s


def date_liftoff(rule: LiftoffRule, search: LiftoffSearch, t_kin: float, scale: float) -> Liftoff:
    """The liftoff from the rate's drop (t_kin) unless the force, at link scale `scale`, ran out
    first; without a drop (t_kin inf), where the force ran out, at most one period after the
    decision (the earliest the flight current reaches the motors). The hip's height and rate
    there: the last stance sample at or before it, extrapolated with its rate (the earliest one
    backwards)."""
    t_force, touch_s, force_std = force_ran_out_s(rule, search, scale)
    stance = search.stance
    if math.isfinite(t_kin):
        t_lo = min(t_kin, t_force)
    else:
        first, decided = stance[0], stance[min(1, len(stance) - 1)]
        stance = (first, decided)
        t_lo = min(t_force, decided.t_s + (decided.t_s - first.t_s))
    before = [p for p in stance if p.t_s <= t_lo + 1e-12]
    p = before[-1] if before else stance[0]
    return Liftoff(t_lo, p.hip_height_m + p.trunk_rate_m_s * (t_lo - p.t_s), p.trunk_rate_m_s, search, t_kin,
                   t_force, p, touch_s if t_force <= t_lo else 0.0, force_std)


def advance_liftoff_search(rule: LiftoffRule, search: LiftoffSearch, x: Sample,
                           force: ForceWindow = ()) -> LiftoffSearch | Liftoff:
    """One more sample after the decision (`force`: its unfiltered force value, force_window's
    last): the search goes on, or the liftoff is settled."""
    if not (math.isfinite(x.trunk_rate_m_s) and x.t_s > search.stance[-1].t_s):
        return search
    search = search._replace(after=search.after + tuple(force[-1:]))
    timed_out = x.t_s - search.t_decided_s > rule.search_s
    ref = search.stance[-1]
    if search.dropped is not None and not math.isfinite(search.t_kin_s):
        # the drop grows linearly from the liftoff: back along the line through the two samples,
        # measured from the stance sample before ref when ref itself had begun to drop (the pull
        # began inside ref's interval, too little to cross the threshold by ref)
        base = search.stance[-2] if len(search.stance) >= 2 else ref
        if rate_drop_m_s(rule.g_up_m_s2, base, ref) < BEGUN_DROP_FRACTION * rule.rate_drop_m_s:
            base = ref
        d1, d2 = rate_drop_m_s(rule.g_up_m_s2, base, search.dropped), rate_drop_m_s(rule.g_up_m_s2, base, x)
        growth = (d2 - d1) / (x.t_s - search.dropped.t_s)
        t_kin = search.dropped.t_s - d1 / growth if growth > 0.0 else base.t_s
        search = search._replace(t_kin_s=min(max(t_kin, base.t_s), search.dropped.t_s))
    if math.isfinite(search.t_kin_s):   # the drop dated: the liftoff once the force's flight level is in
        if timed_out or x.t_s - search.t_decided_s >= rule.level_s:
            return date_liftoff(rule, search, search.t_kin_s, search.scale)
        return search
    if rate_drop_m_s(rule.g_up_m_s2, ref, x) > rule.rate_drop_m_s:
        return search._replace(dropped=x)
    if timed_out:
        return date_liftoff(rule, search, math.inf, search.scale)
    return search._replace(stance=search.stance + (x,))


def touchdown_time(prev: Sample | None, x: Sample) -> tuple[float, float]:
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
