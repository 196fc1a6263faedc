"""The leg to look at: every link, the trunk on its rail and the ground, in the world, from what the
robot measures (joint angles and rates) and the planner's phase. Pure numpy, no ROS.

Used by the planner node for /hop/leg_markers (visualization_msgs/MarkerArray) and by
`hop-analyze --animate`; the same code draws the leg live and from a bag.

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np

from hop_height.parameters import SPECS
from hop_vmc.config import RobotModel
from hop_vmc.kinematics import FloatArray, LegGeometry, cartesian_jacobian, forward_kinematics, link_direction
from hop_vmc.parameters import Binding

#: How many of the last stance samples the liftoff may go back over (see the module docstring).
LIFTOFF_SAMPLES = 3
#: The phases in which the toe stands on the ground (state_machine.Phase values).
STANCE_PHASES = ("touchdown", "bottom", "takeoff")
#: The joints of the linkage, in the order linkage_points returns them.
POINT_NAMES = ("hip", "knee", "crank_end", "coupler_joint", "toe")
#: The four links as pairs of POINT_NAMES indices: thigh L1, shank L2 (with its extension
#: behind the knee to the coupler joint), crank L4, coupler L3.
LINKS = {"thigh": (0, 1), "shank": (3, 4), "crank": (0, 2), "coupler": (2, 3)}


def linkage_points(geometry: LegGeometry, q_rad: FloatArray) -> FloatArray:
    """The linkage's joints in the hip frame [m], shape (..., 5, 2) as (x, z), POINT_NAMES order."""
    q = np.asarray(q_rad, dtype=float)
    u1, u2 = link_direction(q[..., 0]), link_direction(q[..., 1])
    hip = np.zeros_like(u1)
    knee = geometry.l1_m * u1
    crank_end = -geometry.l4_m * u2
    coupler_joint = knee - geometry.l4_m * u2
    toe = knee + geometry.l2_m * u2
    return np.stack((hip, knee, crank_end, coupler_joint, toe), axis=-2)


#: Each ViewParams field that is a parameter (markers.<field>): its declaration gives the default and range
VIEW = Binding(SPECS, {f: (f"markers.{f}", float) for f in ("ground_step_m", "bias_weight", "max_liftoff_accel_m_s2")})


@dataclass(frozen=True)
class ViewParams:
    """What the height estimate needs: the decelerations of the trunk [m/s^2] (the rail model's)
    and the markers.* parameters (VIEW)."""

    g_up_m_s2: float = 11.0
    g_down_m_s2: float = 8.6
    ground_step_m: float = VIEW.default("ground_step_m")
    bias_weight: float = VIEW.default("bias_weight")   # how much of a touchdown's reading error the bias learns
    max_liftoff_accel_m_s2: float = VIEW.default("max_liftoff_accel_m_s2")   # faster: the leg in the air
    planar: bool = False   # on a boom (forward.enabled): the trunk's x tracked too; on the rail it stays 0

    def __post_init__(self) -> None:
        VIEW.check(self)
        for name in ("g_up_m_s2", "g_down_m_s2"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f"ViewParams.{name} must be a positive finite number, got {value}")


class TrunkEstimate(NamedTuple):
    hip_m: float      # the hip (trunk) height in the world [m]
    ground_m: float   # the ground's height under the leg [m]
    stance: bool
    x_m: float = 0.0  # the hip's x in the world [m] (ViewParams.planar; 0 on the rail)


class LegMeasures(NamedTuple):
    """What the tracker needs from one joint state (leg_measures)."""

    hip_above_toe_m: float     # -p_z
    hip_rate_m_s: float        # -p_z_dot: the trunk's velocity while the toe stands
    com_below_hip_m: float     # the system's centre of mass below the hip, (A1 c1 + A2 c2) / m
    com_below_hip_rate_m_s: float
    toe_x_m: float = 0.0       # p_x: the toe ahead of the hip, and its rate
    toe_x_rate_m_s: float = 0.0
    com_x_m: float = 0.0       # the centre of mass ahead of the hip, (A1 s1 + A2 s2) / m, and its rate
    com_x_rate_m_s: float = 0.0


def leg_measures(model: RobotModel, q_rad: FloatArray, qd_rad_s: FloatArray) -> LegMeasures:
    """LegMeasures from joint angles [rad] and rates [rad/s], any leading shape (arrays then)."""
    q = np.asarray(q_rad, dtype=float)
    qd = np.asarray(qd_rad_s, dtype=float)
    terms = model.mass_terms()
    height, rate = hip_above_toe(model.geometry, q, qd)
    s1, c1, s2, c2 = np.sin(q[..., 0]), np.cos(q[..., 0]), np.sin(q[..., 1]), np.cos(q[..., 1])
    below = (terms.a1 * c1 + terms.a2 * c2) / terms.total
    below_rate = -(terms.a1 * s1 * qd[..., 0] + terms.a2 * s2 * qd[..., 1]) / terms.total
    l1, l2 = model.geometry.l1_m, model.geometry.l2_m
    toe_x, toe_x_rate = l1 * s1 + l2 * s2, l1 * c1 * qd[..., 0] + l2 * c2 * qd[..., 1]
    com_x = (terms.a1 * s1 + terms.a2 * s2) / terms.total
    com_x_rate = (terms.a1 * c1 * qd[..., 0] + terms.a2 * c2 * qd[..., 1]) / terms.total
    return LegMeasures(height, rate, below, below_rate, toe_x, toe_x_rate, com_x, com_x_rate)


def leg_measures_at(model: RobotModel, q_rad: Sequence[float], qd_rad_s: Sequence[float]) -> LegMeasures:
    """leg_measures for one joint state, in Python floats (the planner node's per-sample path)."""
    g, t = model.geometry, model.mass_terms()
    s1, c1, s2, c2 = math.sin(q_rad[0]), math.cos(q_rad[0]), math.sin(q_rad[1]), math.cos(q_rad[1])
    w1, w2 = float(qd_rad_s[0]), float(qd_rad_s[1])
    height = g.l1_m * c1 + g.l2_m * c2                     # -p_z
    rate = -(g.l1_m * s1 * w1 + g.l2_m * s2 * w2)         # -p_z_dot
    below = (t.a1 * c1 + t.a2 * c2) / t.total
    below_rate = -(t.a1 * s1 * w1 + t.a2 * s2 * w2) / t.total
    return LegMeasures(height, rate, below, below_rate, g.l1_m * s1 + g.l2_m * s2, g.l1_m * c1 * w1 + g.l2_m * c2 * w2,
                       (t.a1 * s1 + t.a2 * s2) / t.total, (t.a1 * c1 * w1 + t.a2 * c2 * w2) / t.total)


@dataclass
class TrunkTracker:
    """The trunk's height on the rail from joint states and phases (see the module docstring)."""

    params: ViewParams
    ground_m: float = 0.0
    stance: bool | None = None      # None: nothing seen yet
    hip_m: float = math.nan
    recent: deque[tuple[float, ...]] = field(default_factory=lambda: deque(maxlen=LIFTOFF_SAMPLES))
    # the last stance samples: (t [s], centre of mass [m], its vertical velocity [m/s], its x [m] and
    # forward velocity [m/s])
    t_liftoff_s: float = math.nan
    com_liftoff_m: float = math.nan
    v_liftoff_m_s: float = 0.0
    x_m: float = 0.0                # ViewParams.planar: the hip's x [m]
    anchor_x_m: float = 0.0         # the standing toe's x [m]
    com_x_liftoff_m: float = 0.0    # the centre of mass's x and forward velocity at the liftoff
    vx_liftoff_m_s: float = 0.0
    bias_m: float = 0.0             # how far the flight estimate lands from the ground, learnt [m]
    landing_error_m: float = math.nan   # the last touchdown's reading less the ground it found [m]

    def flight_com_m(self, t_s: float) -> float:
        """The centre of mass's ballistic height t_s - t_liftoff after the last stance sample [m]."""
        p = self.params
        tau = max(0.0, t_s - self.t_liftoff_s)
        v0 = max(0.0, self.v_liftoff_m_s)
        t_apex = v0 / p.g_up_m_s2
        if tau <= t_apex:
            return self.com_liftoff_m + v0 * tau - 0.5 * p.g_up_m_s2 * tau * tau
        apex = self.com_liftoff_m + 0.5 * v0 * t_apex
        return apex - 0.5 * p.g_down_m_s2 * (tau - t_apex) ** 2

    def flight_x_m(self, t_s: float, m: LegMeasures) -> float:
        """The hip's x in the flight: its centre of mass on at the liftoff's forward velocity (dead
        reckoning: the boom's friction and the estimate's errors add up hop by hop) [m]."""
        return self.com_x_liftoff_m + self.vx_liftoff_m_s * max(0.0, t_s - self.t_liftoff_s) - m.com_x_m

    def _liftoff_sample(self) -> tuple[float, ...]:
        samples = list(self.recent)
        while len(samples) > 1:
            (t0, _, v0, *_), (t1, _, v1, *_) = samples[-2], samples[-1]
            if v1 - v0 <= self.params.max_liftoff_accel_m_s2 * max(t1 - t0, 0.0):
                break
            samples.pop()
        return samples[-1]

    def update(self, t_s: float, m: LegMeasures, stance: bool) -> TrunkEstimate:
        """One sample: its time [s], what the joints say (leg_measures), the planner's phase."""
        values = (t_s, *m)
        if not all(math.isfinite(float(v)) for v in values):
            return TrunkEstimate(self.hip_m, self.ground_m, bool(self.stance), self.x_m)
        in_flight = self.stance is False and math.isfinite(self.t_liftoff_s)
        if stance:
            if in_flight:   # touchdown: the toe is where the ground is
                reading = self.flight_com_m(t_s) + m.com_below_hip_m - m.hip_above_toe_m
                if abs(reading - self.bias_m - self.ground_m) > self.params.ground_step_m:
                    self.ground_m = reading - self.bias_m
                else:
                    self.bias_m += self.params.bias_weight * (reading - self.ground_m - self.bias_m)
                self.landing_error_m = reading - self.ground_m
                self.anchor_x_m = self.flight_x_m(t_s, m) + m.toe_x_m
            elif not self.stance:   # the first stance seen
                self.anchor_x_m = self.x_m + m.toe_x_m
            self.hip_m = self.ground_m + m.hip_above_toe_m
            self._stance_x(m)
            self.recent.append((t_s, self.hip_m - m.com_below_hip_m, m.hip_rate_m_s - m.com_below_hip_rate_m_s,
                                self.x_m + m.com_x_m, m.com_x_rate_m_s - m.toe_x_rate_m_s))
        elif self.stance:   # liftoff: ballistic from the last stance sample that the toe stood in
            (self.t_liftoff_s, self.com_liftoff_m, self.v_liftoff_m_s, self.com_x_liftoff_m,
             self.vx_liftoff_m_s) = self._liftoff_sample()
            self.recent.clear()
            self._flight(t_s, m)
        elif in_flight:
            self._flight(t_s, m)
        else:               # no stance seen yet: drawn standing
            self.hip_m = self.ground_m + m.hip_above_toe_m
        self.stance = stance
        return TrunkEstimate(self.hip_m, self.ground_m, stance, self.x_m)

    def _stance_x(self, m: LegMeasures) -> None:
        if self.params.planar:
            self.x_m = self.anchor_x_m - m.toe_x_m

    def _flight(self, t_s: float, m: LegMeasures) -> None:
        self.hip_m = self.flight_com_m(t_s) + m.com_below_hip_m
        if self.params.planar:
            self.x_m = self.flight_x_m(t_s, m)


def view_params(values: Mapping[str, Any], model: RobotModel) -> ViewParams:
    """ViewParams from the planner's parameters (markers.*, forward.enabled: the boom) and the rail
    model's g_up, g_down: what the planner node and hop-analyze --animate both use."""
    return ViewParams(model.g_up_m_s2, model.g_down_m_s2, **VIEW.read(values),
                      planar=bool(values.get("forward.enabled", False)))


def hip_above_toe(geometry: LegGeometry, q_rad: FloatArray, qd_rad_s: FloatArray) -> tuple[FloatArray, FloatArray]:
    """-p_z [m] and -p_z_dot [m/s]: the hip above the toe and its rate (any leading shape)."""
    q = np.asarray(q_rad, dtype=float)
    p = forward_kinematics(geometry, q)
    pz_dot = np.einsum("...j,...j->...", cartesian_jacobian(geometry, q)[..., 1, :], np.asarray(qd_rad_s, dtype=float))
    return -p[..., 1], -pz_dot


def track(params: ViewParams, model: RobotModel, t_s: FloatArray, q_rad: FloatArray, qd_rad_s: FloatArray,
          stance: np.ndarray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The tracker over a recording: hip and ground heights [m] and the hip's x (0 on the rail) per
    sample (for the animation), each flight's landing mismatch spread over it."""
    measures = leg_measures(model, q_rad, qd_rad_s)
    tracker = TrunkTracker(params)
    hip = np.empty(len(t_s))
    ground = np.empty(len(t_s))
    x = np.empty(len(t_s))
    flight_start = None
    for i in range(len(t_s)):
        was_flying = tracker.stance is False and math.isfinite(tracker.t_liftoff_s)
        est = tracker.update(float(t_s[i]), LegMeasures(*(float(v[i]) for v in measures)), bool(stance[i]))
        hip[i], ground[i], x[i] = est.hip_m, est.ground_m, est.x_m
        if not est.stance and flight_start is None and math.isfinite(tracker.t_liftoff_s):
            flight_start = i
        if est.stance and was_flying and flight_start is not None:
            t0, duration = tracker.t_liftoff_s, float(t_s[i]) - tracker.t_liftoff_s
            if duration > 0.0 and math.isfinite(tracker.landing_error_m):
                share = (t_s[flight_start:i] - t0) / duration
                hip[flight_start:i] -= tracker.landing_error_m * share
            flight_start = None
    return hip, ground, x
