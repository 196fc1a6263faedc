"""Online adaptation of the height map: recursive least squares with forgetting on a correction of
few parameters (issue 13; the paper's proposed future work). Pure numpy.

The map f(k, h_B) was fitted for the model; the robot's hops come out as

    h_measured = a f(k, h_B) + b + c (h_B - h_ref)

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hop_height.parameters import SPECS
from hop_vmc.parameters import Binding

#: planner.adaptation: what the planner does with each hop's measured height.
ADAPTATIONS = ("relative", "rls")


#: Each field of RlsParams read from planner.rls_<field> (min_scale and max_scale are no parameters)
_RLS_FIELDS = ("forgetting", "scale_std", "offset_std_m", "h_b_slope_std", "h_b_ref_m", "noise_m")
RLS = Binding(SPECS, {f: (f"planner.rls_{f}", float) for f in _RLS_FIELDS})


@dataclass(frozen=True)
class RlsParams:
    forgetting: float = RLS.default("forgetting")
    # the prior's standard deviation of a (P0 = diag(scale_std, offset_std, slope_std)^2)
    scale_std: float = RLS.default("scale_std")
    offset_std_m: float = RLS.default("offset_std_m")     # ... of b [m]
    h_b_slope_std: float = RLS.default("h_b_slope_std")   # ... of c [m/m]; 0: no slope (a f + b)
    h_b_ref_m: float = RLS.default("h_b_ref_m")           # h_ref [m]: a bottom height where the robot usually is
    noise_m: float = RLS.default("noise_m")   # a hop's measured height scatters this much around the correction [m]
    min_scale: float = 0.5          # a is kept within [min_scale, max_scale] when the map is asked
    max_scale: float = 1.5

    def __post_init__(self) -> None:
        RLS.check(self)
        if not 0.0 < self.min_scale < 1.0 < self.max_scale:
            raise ValueError("RlsParams needs 0 < min_scale < 1 < max_scale")

    def prior_diagonal(self) -> np.ndarray:
        """diag(P0) = (scale_std, offset_std, slope_std)^2 / noise^2."""
        return (np.array([self.scale_std, self.offset_std_m, self.h_b_slope_std]) / self.noise_m) ** 2

    def prior(self) -> tuple[float, float, float]:
        """P0's (p_aa, p_ab, p_bb), the scale and offset block."""
        d = self.prior_diagonal()
        return float(d[0]), 0.0, float(d[1])


def _dh_b_m(params: RlsParams, h_b_m: float | None) -> float:
    """h_B - h_ref, the slope's regressor; 0 (h_B at h_ref) when h_B is not known."""
    return 0.0 if h_b_m is None or not math.isfinite(h_b_m) else h_b_m - params.h_b_ref_m


@dataclass(frozen=True)
class RlsState:
    """theta = (a, b, c) and P (symmetric 3x3, row by row), the covariance of theta over the hop's
    noise variance (the form in which RLS's gain is P phi / (lambda + phi^T P phi)); an empty P:
    not started (the prior)."""

    a: float = 1.0
    b: float = 0.0
    c: float = 0.0
    p: tuple[float, ...] = field(default=())

    @classmethod
    def initial(cls, params: RlsParams) -> "RlsState":
        return cls(1.0, 0.0, 0.0, tuple(np.diag(params.prior_diagonal()).ravel().tolist()))

    def _p(self, i: int, j: int) -> float:
        return self.p[3 * i + j] if self.p else math.nan

    @property
    def p_aa(self) -> float:
        return self._p(0, 0)

    @property
    def p_ab(self) -> float:
        return self._p(0, 1)

    @property
    def p_bb(self) -> float:
        return self._p(1, 1)

    def predict(self, predicted_by_map_m: float, dh_b_m: float = 0.0) -> float:
        """a f + b + c (h_B - h_ref), with dh_b_m = h_B - h_ref."""
        return self.a * predicted_by_map_m + self.b + self.c * dh_b_m


def _held_within(p: np.ndarray, p0_diagonal: np.ndarray) -> np.ndarray:
    """P with no direction above the prior: in P0's coordinates (P0^-1/2 P P0^-1/2) eigenvalues
    clipped to [0, 1]; directions the prior fixes (zero variance) stay zero."""
    scale = np.sqrt(p0_diagonal)
    live = scale > 0.0
    out = np.zeros_like(p)
    if not np.any(live):
        return out
    s = scale[live]
    q = p[np.ix_(live, live)] / np.outer(s, s)
    w, v = np.linalg.eigh(0.5 * (q + q.T))
    q = (v * np.clip(w, 0.0, 1.0)) @ v.T
    out[np.ix_(live, live)] = q * np.outer(s, s)
    return out


def rls_update(params: RlsParams, s: RlsState, predicted_by_map_m: float, measured_m: float,
               h_b_m: float | None = None) -> RlsState:
    """One hop: regressor phi = (f, 1, h_B - h_ref) (h_B None or not finite: h_ref), observation
    the measured height."""
    if not (math.isfinite(predicted_by_map_m) and math.isfinite(measured_m)):
        return s
    if not s.p:
        s = RlsState.initial(params)
    lam = params.forgetting
    p = np.asarray(s.p, dtype=float).reshape(3, 3)
    phi = np.array([predicted_by_map_m, 1.0, _dh_b_m(params, h_b_m)])
    p_phi = p @ phi
    gain = p_phi / (lam + phi @ p_phi)
    theta = np.array([s.a, s.b, s.c]) + gain * (measured_m - phi @ np.array([s.a, s.b, s.c]))
    p = (p - np.outer(gain, p_phi)) / lam
    p = _held_within(0.5 * (p + p.T), params.prior_diagonal())
    return RlsState(float(theta[0]), float(theta[1]), float(theta[2]), tuple(p.ravel().tolist()))


def rls_goal_m(params: RlsParams, s: RlsState, target_m: float, h_b_m: float | None = None) -> float:
    """What to ask the map for so that a f + b + c (h_B - h_ref) = target."""
    a = min(max(s.a, params.min_scale), params.max_scale)
    return (target_m - s.b - s.c * _dh_b_m(params, h_b_m)) / a
