"""Online adaptation of the height map: recursive least squares with forgetting on a correction of
few parameters (issue 13; the paper's proposed future work). Pure Python.

The map f(k, h_B) was fitted for the model; the robot's hops come out as

    h_measured = a f(k, h_B) + b

with a scale a and an offset b that RLS learns from each hop's (f(k, h_B) as the planner predicted
it, h_measured), with forgetting factor lambda (older hops count lambda^n). The planner then asks
the map for (h_d - b) / a. Against the per-hop relative correction (planner.adaptation
"relative": the map is asked for h_d (1 + r), r += gain (h_d - h) / h_d), the offset b carries over
a change of target where a scale alone would not, and the scale where an offset would not.

Anti-windup: with forgetting, the direction that a run of hops at one target does not excite grows
in P by 1/lambda per hop; P is held within its initial size (P0) so that a change of target does
not meet an exploded gain. A hop that misses by more than outlier_m at an unchanged target (the
ground moved in its flight) is not learned from, as with the relative correction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: planner.adaptation: what the planner does with each hop's measured height.
ADAPTATIONS = ("relative", "rls")


@dataclass(frozen=True)
class RlsParams:
    forgetting: float = 0.95
    scale_std: float = 0.1          # the prior's standard deviation of a (P0 = diag(scale_std^2, offset_std^2))
    offset_std_m: float = 0.05      # ... and of b [m]
    noise_m: float = 0.01           # a hop's measured height scatters this much around a f + b [m]
    min_scale: float = 0.5          # a is kept within [min_scale, max_scale] when the map is asked
    max_scale: float = 1.5

    def __post_init__(self) -> None:
        if not 0.0 < self.forgetting <= 1.0:
            raise ValueError(f"RlsParams.forgetting must be in (0, 1], got {self.forgetting}")
        if not (self.scale_std > 0.0 and self.offset_std_m > 0.0 and self.noise_m > 0.0):
            raise ValueError("RlsParams: the prior's standard deviations must be positive")
        if not 0.0 < self.min_scale < 1.0 < self.max_scale:
            raise ValueError("RlsParams needs 0 < min_scale < 1 < max_scale")

    def prior(self) -> tuple[float, float, float]:
        """P0 = diag(scale_std^2, offset_std^2) / noise^2, as (p_aa, p_ab, p_bb)."""
        return (self.scale_std / self.noise_m) ** 2, 0.0, (self.offset_std_m / self.noise_m) ** 2


@dataclass(frozen=True)
class RlsState:
    """theta = (a, b) and P (symmetric 2x2: p_aa, p_ab, p_bb), the covariance of theta over the
    hop's noise variance (the form in which RLS's gain is P phi / (lambda + phi^T P phi))."""

    a: float = 1.0
    b: float = 0.0
    p_aa: float = math.nan
    p_ab: float = 0.0
    p_bb: float = math.nan

    @classmethod
    def initial(cls, params: RlsParams) -> "RlsState":
        return cls(1.0, 0.0, *params.prior())

    def predict(self, predicted_by_map_m: float) -> float:
        return self.a * predicted_by_map_m + self.b


def rls_update(params: RlsParams, s: RlsState, predicted_by_map_m: float, measured_m: float) -> RlsState:
    """One hop: regressor phi = (f, 1), observation the measured height."""
    if not (math.isfinite(predicted_by_map_m) and math.isfinite(measured_m)):
        return s
    if not math.isfinite(s.p_aa):
        s = RlsState.initial(params)
    lam = params.forgetting
    f = predicted_by_map_m
    p_phi_a = s.p_aa * f + s.p_ab       # P phi
    p_phi_b = s.p_ab * f + s.p_bb
    denom = lam + f * p_phi_a + p_phi_b
    k_a, k_b = p_phi_a / denom, p_phi_b / denom
    error = measured_m - (s.a * f + s.b)
    a, b = s.a + k_a * error, s.b + k_b * error
    # P = (P - K phi^T P) / lambda
    p_aa = (s.p_aa - k_a * p_phi_a) / lam
    p_ab = (s.p_ab - k_a * p_phi_b) / lam
    p_bb = (s.p_bb - k_b * p_phi_b) / lam
    # anti-windup: no variance above the prior's
    p0_aa, _, p0_bb = params.prior()
    p_aa, p_bb = min(p_aa, p0_aa), min(p_bb, p0_bb)
    p_ab = max(min(p_ab, math.sqrt(p_aa * p_bb)), -math.sqrt(p_aa * p_bb))
    return RlsState(a, b, p_aa, p_ab, p_bb)


def rls_goal_m(params: RlsParams, s: RlsState, target_m: float) -> float:
    """What to ask the map for so that a f + b = target."""
    a = min(max(s.a, params.min_scale), params.max_scale)
    return (target_m - s.b) / a
