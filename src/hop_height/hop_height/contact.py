"""The toe's ground reaction force from what the robot measures: joint angles, rates and motor
torques (from the currents). Pure numpy.

The model residual of the rigid-body leg (hop_sim.dynamics' equations, RobotModel.mass_terms()):
with s = (z, q1, q2),

    M(q) s_dd + h(q, q_d) + G(q) = (0, tau) + J_f(q)^T F

The trunk's height z is not measured, but its acceleration is one more unknown of the same three
equations: given q, q_d, the joint acceleration q_dd (the backward difference of q_d) and tau,

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from hop_height.parameters import SPECS
from hop_vmc.config import RobotModel
from hop_vmc.leg_dynamics import bias_terms, mass_entries
from hop_vmc.parameters import Binding


class ContactForce(NamedTuple):
    """One sample of /hop/contact_force: F_x and F_z low-passed, F_z of the last sample interval
    unfiltered [N], and the link scale it was estimated with."""

    fx_n: float = math.nan
    fz_n: float = math.nan
    fz_raw_n: float = math.nan
    link_scale: float = 1.0


#: Labels of /hop/contact_force (with a joint_state_stamp dimension after them)
CONTACT_FORCE_FIELDS: tuple[str, ...] = ContactForce._fields


CONTACT = Binding(SPECS, {"filter_hz": ("contact.filter_hz", float)})


@dataclass(frozen=True)
class ContactParams:
    """The estimate's low-pass [Hz] (the contact decision's thresholds are the state machine's)."""

    filter_hz: float = CONTACT.default("filter_hz")

    def __post_init__(self) -> None:
        CONTACT.check(self)


class ForceEstimate(NamedTuple):
    """The estimator's memory and its output: the last joint state and torque, the filtered force,
    and the unfiltered vertical force of the last sample interval (the mean over the interval that
    ended at t_s, so it belongs to t_s - dt/2)."""

    t_s: float = math.nan
    qd_rad_s: tuple[float, float] = (math.nan, math.nan)
    tau_nm: tuple[float, float] = (math.nan, math.nan)
    fx_n: float = 0.0
    fz_n: float = 0.0
    valid: bool = False
    fz_raw_n: float = math.nan
    fz_links_raw_n: float = math.nan   # the links' part of fz_raw_n at link scale 1 (F_1 - F_0)


def toe_force_residual_n(model: RobotModel, q_rad: np.ndarray, qd_rad_s: np.ndarray, qdd_rad_s2: np.ndarray,
                         tau_nm: np.ndarray) -> tuple[float, float, float]:
    """(z_dd [m/s^2], F_x [N], F_z [N]) that explain the joint motion with torques tau (module
    docstring); NaN where the leg is stretched straight (the three equations are singular)."""
    t = model.mass_terms()
    l1, l2 = model.geometry.l1_m, model.geometry.l2_m
    q1, q2 = float(q_rad[0]), float(q_rad[1])
    s1, c1, s2, c2 = math.sin(q1), math.cos(q1), math.sin(q2), math.cos(q2)
    w1, w2 = float(qd_rad_s[0]) ** 2, float(qd_rad_s[1]) ** 2
    a, b, c, d, e, f = mass_entries(t, s1, c1, s2, c2)
    h0, h1, h2 = bias_terms(t, model.gravity_m_s2, s1, c1, s2, c2, w1, w2)
    qdd1, qdd2 = float(qdd_rad_s2[0]), float(qdd_rad_s2[1])
    r0 = -h0 - (b * qdd1 + c * qdd2)
    r1 = float(tau_nm[0]) - h1 - (d * qdd1 + e * qdd2)
    r2 = float(tau_nm[1]) - h2 - (e * qdd1 + f * qdd2)
    # [[a, 0, -1], [b, m11, m12], [c, m21, m22]] (z_dd, F_x, F_z) = (r0, r1, r2), by Cramer's rule
    # (in floats: numpy's solve costs ~50 us on a 3x3 here, this ~2 us)
    m11, m12, m21, m22 = -l1 * c1, -l1 * s1, -l2 * c2, -l2 * s2
    minor = m11 * m22 - m12 * m21
    det = a * minor - (b * m21 - c * m11)
    if det == 0.0 or not math.isfinite(det):   # a stretched leg (q1 = q2: the toe's force has no lever): no estimate
        return math.nan, math.nan, math.nan
    zdd = (r0 * minor - (r1 * m21 - r2 * m11)) / det
    fx = (a * (r1 * m22 - r2 * m12) - r0 * (b * m22 - c * m12) - (b * r2 - c * r1)) / det
    fz = (a * (m11 * r2 - m21 * r1) + r0 * (b * m21 - c * m11)) / det
    return zdd, fx, fz


def estimate_step(model: RobotModel, params: ContactParams, est: ForceEstimate, t_s: float, q_rad: np.ndarray,
                  qd_rad_s: np.ndarray, tau_nm: np.ndarray, link_scale: float = 1.0) -> ForceEstimate:
    """The estimate after one joint state (q, q_d, and the torque `tau_nm` it reports), with the
    links' masses and inertias scaled by link_scale (module docstring)."""
    qd = (float(qd_rad_s[0]), float(qd_rad_s[1]))
    tau = (float(tau_nm[0]), float(tau_nm[1]))
    dt = t_s - est.t_s
    if not (math.isfinite(dt) and dt > 0.0 and all(map(math.isfinite, est.tau_nm))
            and all(map(math.isfinite, qd)) and all(map(math.isfinite, tau)) and math.isfinite(link_scale)):
        return ForceEstimate(t_s, qd, tau, est.fx_n, est.fz_n, est.valid and dt > 0.0, math.nan)
    qdd = ((qd[0] - est.qd_rad_s[0]) / dt, (qd[1] - est.qd_rad_s[1]) / dt)
    _, fx1, fz1 = toe_force_residual_n(model, q_rad, qd, qdd, est.tau_nm)
    _, fx0, fz0 = toe_force_residual_n(model.without_links, q_rad, qd, qdd, est.tau_nm)
    fx, fz = fx0 + link_scale * (fx1 - fx0), fz0 + link_scale * (fz1 - fz0)
    if not (math.isfinite(fx) and math.isfinite(fz)):
        return ForceEstimate(t_s, qd, tau, est.fx_n, est.fz_n, False, math.nan)
    alpha = dt / (dt + 1.0 / (2.0 * math.pi * params.filter_hz)) if est.valid else 1.0
    return ForceEstimate(t_s, qd, tau, est.fx_n + alpha * (fx - est.fx_n), est.fz_n + alpha * (fz - est.fz_n), True, fz,
                         fz1 - fz0)


class LinkScaleRule(NamedTuple):
    """How the planner learns the link scale from the flights: PlannerParams.link_scale_* (its
    link_scale_rule), which hold the defaults."""

    prior_weight_n2: float     # how much the scale's prior (1: robot.yaml's links) weighs [N^2]
    forgetting: float          # per flight
    max_scale: float           # the scale is kept in [0, this]
    guard_s: float             # flight samples this close before the touchdown decision are not used
    min_links_force_n: float   # flight samples whose links' part is smaller are not used


class LinkScaleFit(NamedTuple):
    """The link scale s learnt over the flights: in flight the ground force is zero, so
    F_0 + s D should be, for each sample's massless-links residual F_0 and links' part D."""

    scale: float = 1.0
    sums: tuple[float, float] = (0.0, 0.0)          # over the flights, forgotten per flight: (sum D^2, sum F_0 D) [N^2]
    flight_sums: tuple[float, float] = (0.0, 0.0)   # the same for this flight so far
    flight_recent: tuple[tuple[float, float, float], ...] = ()   # (t, D^2, F_0 D) of the guard time, not yet summed


def link_scale_flight_sample(rule: LinkScaleRule, fit: LinkScaleFit, t_s: float, raw_n: float,
                             links_raw_n: float) -> LinkScaleFit:
    """One flight sample (unfiltered F_z at the fit's scale, its links' part D). A sample waits
    guard_s before it counts (the landing's impact comes before the touchdown decision). A sample
    whose D is small teaches nothing but noise: the velocity noise, differentiated, enters F_0 and
    D alike, and their correlation biases the scale low (0.91 instead of 1.0 under 0.05 rad/s
    without this floor)."""
    d = links_raw_n
    f0 = raw_n - fit.scale * d
    recent = fit.flight_recent
    if abs(d) >= rule.min_links_force_n:
        recent += ((t_s, d * d, f0 * d),)
    dd, fd = fit.flight_sums
    while recent and recent[0][0] < t_s - rule.guard_s:
        dd, fd = dd + recent[0][1], fd + recent[0][2]
        recent = recent[1:]
    return fit._replace(flight_sums=(dd, fd), flight_recent=recent)


def link_scale_at_touchdown(rule: LinkScaleRule, fit: LinkScaleFit) -> LinkScaleFit:
    """At touchdown: the scale that makes the flights' force estimate zero in the least-squares
    sense, min W (s - 1)^2 + sum (F_0 + s D)^2 over the flights (older ones forgotten), i.e.
    s = (W - sum F_0 D) / (W + sum D^2)."""
    lam = rule.forgetting
    dd = lam * fit.sums[0] + fit.flight_sums[0]
    fd = lam * fit.sums[1] + fit.flight_sums[1]
    w = rule.prior_weight_n2
    scale = min(max((w - fd) / (w + dd), 0.0), rule.max_scale)
    return LinkScaleFit(scale, (dd, fd))
