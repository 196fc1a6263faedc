"""Per-hop table and settling summary of a run. Pure Python.

A segment starts at every target or ground change. A hop belongs to the last target change before
its bottom (where the planner fixes k for its target) and to the last ground change before its
landing (the ground it lands on), whichever came later: the hop in whose flight the stool is
removed lands on the floor and opens the stool-removed segment. Within a segment, hop i (1-based)
is its i-th hop; "settled from hop 3" means every hop from the third on is within the tolerance of
the target (measured, and true where the simulator knows it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence

TOLERANCE_M = 0.02
SETTLE_HOP = 3
MATCH_S = 0.02   # a planner report's landing and the simulator's true touchdown are this close at most

# /hop/sim/truth, a Float64MultiArray labelled with these names (published by hop_sim, read by the
# scenario and by hop-analyze, so it lives here with the rest of the run-report interface)
TRUTH_FIELDS: tuple[str, ...] = (
    "trunk_height_m", "toe_height_m", "ground_height_m", "trunk_velocity_m_s", "contact", "apex_rise_m",
    "last_liftoff_s", "last_touchdown_s", "trunk_x_m", "trunk_forward_velocity_m_s",
)
#: The truth's fields that came later (a bag recorded before lacks them): the trunk's x and speed (sim.planar)
TRUTH_ADDED = 2


class HopReport(NamedTuple):
    """One hop, as /hop/hop_report labels it (HOP_REPORT_FIELDS): its target, the map's prediction for
    the k used, the measured summit (measure.py), k, h_B, the times of the stance's touchdown, bottom and
    liftoff and of the landing, the peak |current| of the hop, the correction the map was asked to add,
    whether it was disturbed (1), the summit's standard error, the rail's f/M it was measured with,
    and the forward speed's target and measure with the leg's touchdown angle (forward.py)."""

    target_m: float
    predicted_m: float
    measured_m: float
    k_n_per_m: float
    h_b_m: float
    t_touchdown_s: float
    t_bottom_s: float
    t_liftoff_s: float
    t_landing_s: float
    peak_current_a: float
    correction_m: float
    disturbed: float
    summit_std_m: float = math.nan      # the measured summit's standard error (NaN with 'eq13')
    rail_a_m_s2: float = math.nan       # the rail's deceleration f/M the summit was measured with
    speed_target_m_s: float = math.nan  # forward.enabled (forward.py): the speed steered to,
    speed_measured_m_s: float = math.nan   # the mean over the last stance and the flight this touchdown ended,
    touchdown_angle_rad: float = math.nan  # the leg's angle at this touchdown (NaN: not steered, the rail)


#: Labels of /hop/hop_report, in order
HOP_REPORT_FIELDS: tuple[str, ...] = HopReport._fields
#: The fields that came after the first (a bag recorded before lacks them): from disturbed on
HOP_REPORT_ADDED = 6


@dataclass(frozen=True)
class HopRow:
    t_landing_s: float
    t_bottom_s: float
    target_m: float
    predicted_m: float
    measured_m: float
    true_m: float
    k_n_per_m: float
    h_b_m: float
    peak_current_a: float
    disturbed: bool = False   # the planner's flag (a late sample in the hop, a bottom off the map)

    @property
    def error_m(self) -> float:
        return self.measured_m - self.target_m

    @property
    def true_error_m(self) -> float:
        return self.true_m - self.target_m

    @property
    def estimate_error_m(self) -> float:
        return self.measured_m - self.true_m


@dataclass(frozen=True)
class Segment:
    start_s: float
    label: str
    rows: tuple[HopRow, ...]

    def worst_after(self, hop: int = SETTLE_HOP) -> tuple[float, float]:
        """max |measured - target| and max |true - target| from hop `hop` on (NaN if none)."""
        rest = self.rows[hop - 1:]
        if not rest:
            return math.nan, math.nan
        true = [abs(r.true_error_m) for r in rest if math.isfinite(r.true_m)]
        return max(abs(r.error_m) for r in rest), (max(true) if true else math.nan)

    def hops_to_settle(self, tolerance: float = TOLERANCE_M) -> int | None:
        """First hop from which every later hop is within the tolerance (measured and true)."""
        def ok(r: HopRow) -> bool:
            return abs(r.error_m) <= tolerance and (not math.isfinite(r.true_m) or abs(r.true_error_m) <= tolerance)
        for i in range(len(self.rows)):
            if all(ok(r) for r in self.rows[i:]):
                return i + 1
        return None


def landings_from_truth(truths: Sequence[dict[str, float]]) -> list[tuple[float, float]]:
    """(true touchdown time, true rise of the flight before it) for each landing in a truth stream."""
    out: list[tuple[float, float]] = []
    for truth in truths:
        t_td, rise = truth["last_touchdown_s"], truth["apex_rise_m"]
        if math.isfinite(t_td) and (not out or out[-1][0] != t_td):
            out.append((t_td, rise))
    return out


def hop_rows(reports: Sequence[dict[str, float]], landings: Sequence[tuple[float, float]],
             match_s: float = MATCH_S) -> list[HopRow]:
    """One row per planner report (/hop/hop_report), with the true summit where the simulator's
    landing matches the report's landing time within match_s (NaN otherwise, e.g. on the robot)."""
    out = []
    for r in reports:
        near = [rise for t, rise in landings if abs(t - r["t_landing_s"]) <= match_s]
        true = near[-1] if near else math.nan
        out.append(HopRow(r["t_landing_s"], r["t_bottom_s"], r["target_m"], r["predicted_m"],
                          r["measured_m"], true, r["k_n_per_m"], r["h_b_m"], r["peak_current_a"],
                          r.get("disturbed", 0.0) == 1.0))
    return out


GROUND_LABEL = "ground"   # a change whose label starts with this moves the ground (else: a target)


def segments(rows: Sequence[HopRow], changes: Sequence[tuple[float, str]]) -> list[Segment]:
    """Split hops at the changes (module docstring): a target change takes the hops whose bottom
    came after it, a ground change those that landed after it; each hop goes to the later of the two."""
    starts = sorted(changes) or [(0.0, "start")]
    members: list[list[HopRow]] = [[] for _ in starts]
    for r in rows:
        owner = None
        for i, (t0, label) in enumerate(starts):
            t_hop = r.t_landing_s if label.startswith(GROUND_LABEL) else r.t_bottom_s
            if t0 <= t_hop:
                owner = i
        if owner is not None:
            members[owner].append(r)
    return [Segment(t0, label, tuple(m)) for (t0, label), m in zip(starts, members)]


def format_table(rows: Sequence[HopRow]) -> str:
    lines = [f"{'hop':>4} {'t_land':>7} {'target':>7} {'pred':>7} {'measured':>8} {'true':>7} {'error':>7} "
             f"{'est-true':>8} {'k':>6} {'h_B':>6} {'I_peak':>6} disturbed",
             f"{'':>4} {'[s]':>7} {'[m]':>7} {'[m]':>7} {'[m]':>8} {'[m]':>7} {'[m]':>7} {'[m]':>8} "
             f"{'[N/m]':>6} {'[m]':>6} {'[A]':>6}"]
    for i, r in enumerate(rows, 1):
        lines.append(f"{i:>4} {r.t_landing_s:7.2f} {r.target_m:7.3f} {r.predicted_m:7.3f} {r.measured_m:8.3f} "
                     f"{r.true_m:7.3f} {r.error_m:+7.3f} {r.estimate_error_m:+8.4f} {r.k_n_per_m:6.0f} "
                     f"{r.h_b_m:6.3f} {r.peak_current_a:6.1f}{' yes' if r.disturbed else ''}")
    return "\n".join(lines)


def format_summary(segs: Sequence[Segment]) -> str:
    lines = [f"{'from [s]':>8}  {'change':<22} {'hops':>4} {'settled at hop':>14} "
             f"{'max |err| from hop 3 (meas / true) [m]':>40}"]
    for s in segs:
        meas, true = s.worst_after()
        settle = s.hops_to_settle()
        lines.append(f"{s.start_s:8.2f}  {s.label:<22} {len(s.rows):>4} {str(settle) if settle else '-':>14} "
                     f"{meas:>18.4f} / {true:.4f}")
    return "\n".join(lines)
