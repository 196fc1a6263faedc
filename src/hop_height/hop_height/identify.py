"""Identify the plant from recorded hops: what the robot records (joint states with the effort,
the planner's phases and hop reports) against the rigid-body leg model. Pure numpy.

The unknowns: the torque scale kappa (the motor torque is kappa N C i), the joint viscous and
static friction B, S, the rail friction rising and falling f_up, f_down, and the trunk mass m_t;
the links' masses and inertias and the rotors are the model's (robot.yaml). Per 2 ms interval,
the joint acceleration is the difference of the joint rates, and the torque is the motor torque
held in the interval: the effort of the sample that starts or ends it (which, depends on who
measured the current: both are fitted and the better kept) plus the friction the driver's model
took off when it reported the effort. The equations of motion are those of hop_sim/dynamics.py:

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from hop_height.leg_view import STANCE_PHASES, leg_measures
from hop_vmc.actuator import friction_torque_nm
from hop_vmc.config import RobotModel

#: The unknowns of the flight equations (step 1), in their order, then the trunk mass (step 2).
FLIGHT_PARAMETERS = ("torque_scale", "viscous_friction_nms_per_rad", "static_friction_nm", "rail_up_n", "rail_down_n")
PARAMETERS = FLIGHT_PARAMETERS + ("trunk_kg",)
#: Samples left out after touchdown (the impact) and before liftoff (the toe unloading).
SKIP_AFTER_TOUCHDOWN = 6
SKIP_BEFORE_LIFTOFF = 6
SKIP_AFTER_LIFTOFF = 6
SKIP_BEFORE_TOUCHDOWN = 6
APEX_GUARD_S = 0.03          # flight samples this close to the apex (unknown sign of the rail friction) left out
ITERATIONS = 4
MIN_FLIGHTS = 3
SMOOTH_WINDOW = 7           # samples (22 ms at 2 ms) of the Savitzky-Golay fit of the joint angles
OUTLIER_MADS = 5.0
#: Which sample's effort is the torque of the interval k -> k+1: the one that starts it (the
#: simulator reports the current it will hold) or the one that ends it (a drive that measures its
#: current at the SYNC). identify() fits both and keeps the better.
ALIGNMENTS = ("start", "end")


class IdentificationError(ValueError):
    """Too little or unsuitable data to identify the plant."""


@dataclass
class Recording:
    """What identification needs from a bag, as arrays (one row per joint state)."""

    t_s: np.ndarray                      # stamps [s]
    q_rad: np.ndarray                    # (n, 2)
    qd_rad_s: np.ndarray                 # (n, 2)
    effort_nm: np.ndarray                # (n, 2): the driver's estimated output torque
    phase: list[str]                     # the planner's phase at each sample
    hops: list[tuple[float, float]] = field(default_factory=list)   # (t_liftoff_s, t_landing_s) per hop
    targets: list[tuple[float, float]] = field(default_factory=list)  # (t_touchdown_s, target_m) per hop
    _smooth: tuple[np.ndarray, np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    def smoothed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The joint angles, rates and accelerations from the angles alone: a Savitzky-Golay fit
        (SMOOTH_WINDOW samples, cubic) within each stretch of stance or of flight, never across a
        touchdown or a liftoff. The measured rates are not used: their noise, differentiated and
        inside the friction's tanh, would bias the fit (errors in the variables)."""
        if self._smooth is None:
            from scipy.signal import savgol_filter

            q = np.array(self.q_rad, dtype=float)
            qd, qdd = np.zeros_like(q), np.zeros_like(q)
            stance = np.array([p in STANCE_PHASES for p in self.phase])
            dt = float(np.median(np.diff(self.t_s))) if len(self.t_s) > 1 else 1.0
            for a, b in _segments(stance) + _segments(~stance):
                if b - a < SMOOTH_WINDOW:
                    qd[a:b] = np.nan
                    qdd[a:b] = np.nan
                    continue
                seg = self.q_rad[a:b]
                q[a:b] = savgol_filter(seg, SMOOTH_WINDOW, 3, axis=0)
                qd[a:b] = savgol_filter(seg, SMOOTH_WINDOW, 3, deriv=1, delta=dt, axis=0)
                qdd[a:b] = savgol_filter(seg, SMOOTH_WINDOW, 3, deriv=2, delta=dt, axis=0)
            self._smooth = (q, qd, qdd)
        return self._smooth

    def smooth_like_angles(self, values: np.ndarray) -> np.ndarray:
        """The same Savitzky-Golay fit (value, not derivative) over the same stretches: applied to the
        torques, so that both sides of the equations of motion are filtered alike (the smoothed
        accelerations cannot follow a current that jumps from one sample to the next)."""
        from scipy.signal import savgol_filter

        out = np.array(values, dtype=float)
        stance = np.array([p in STANCE_PHASES for p in self.phase])
        for a, b in _segments(stance) + _segments(~stance):
            if b - a >= SMOOTH_WINDOW:
                out[a:b] = savgol_filter(values[a:b], SMOOTH_WINDOW, 3, axis=0)
        return out


@dataclass(frozen=True)
class Estimate:
    name: str
    value: float
    std_error: float


@dataclass
class Identification:
    estimates: dict[str, Estimate]       # PARAMETERS
    alignment: str                       # which sample's effort was the interval's torque (ALIGNMENTS)
    links_kg: float                      # the links' and the foot's mass (the model's)
    gravity_m_s2: float
    rows_flight: int
    rows_stance: int
    spread_flight_nm: float              # robust spread of the residuals kept
    spread_stance_n: float
    residuals_flight_nm: np.ndarray
    residuals_stance_n: np.ndarray
    flight_time_s: np.ndarray            # per hop: measured, and predicted from the identified plant
    flight_time_predicted_s: np.ndarray
    v_liftoff_m_s: np.ndarray
    uncertainty: dict[str, "Uncertainty"] = field(default_factory=dict)   # corrected_identify's, per parameter
    correction: "CorrectionSettings | None" = None                       # None: the raw fit

    def value(self, name: str) -> float:
        return self.estimates[name].value

    @property
    def total_mass_kg(self) -> float:
        return self.value("trunk_kg") + self.links_kg

    @property
    def g_up_m_s2(self) -> float:
        return self.gravity_m_s2 + self.value("rail_up_n") / self.total_mass_kg

    @property
    def g_down_m_s2(self) -> float:
        return self.gravity_m_s2 - self.value("rail_down_n") / self.total_mass_kg

    def overlay_values(self, model: RobotModel) -> dict[str, float]:
        """The robot.yaml keys this identification replaces."""
        return overlay_values({name: self.value(name) for name in PARAMETERS}, model)


def overlay_values(values: Mapping[str, float], model: RobotModel) -> dict[str, float]:
    """The robot.yaml keys that PARAMETERS values replace in `model`'s file (the rail friction: the
    mean of rising and falling)."""
    return {"mass.trunk_kg": float(values["trunk_kg"]),
            "rail.friction_n": 0.5 * (float(values["rail_up_n"]) + float(values["rail_down_n"])),
            "actuator.viscous_friction_nms_per_rad": float(values["viscous_friction_nms_per_rad"]),
            "actuator.static_friction_nm": float(values["static_friction_nm"]),
            "actuator.torque_constant_nm_per_a":
                model.actuator.torque_constant_nm_per_a * float(values["torque_scale"])}


def _least_squares(a: np.ndarray, b: np.ndarray, theta0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                             np.ndarray]:
    """theta, its standard errors, the residuals, the rows kept. Rows whose residual is more than
    OUTLIER_MADS robust deviations off are dropped and the fit repeated (intervals in which the
    current steps or a joint reverses: the friction's tanh and the held current are not their
    interval's mean there). The first cut is made at theta0 (the model's own values), so that a
    few large outliers cannot steer the first fit."""
    theta = np.asarray(theta0, dtype=float)
    r = b - a @ theta
    mad = 1.4826 * np.median(np.abs(r - np.median(r)))
    keep = np.abs(r - np.median(r)) <= OUTLIER_MADS * max(mad, 1e-12)
    for _ in range(6):
        theta, *_ = np.linalg.lstsq(a[keep], b[keep], rcond=None)
        r = b - a @ theta
        mad = 1.4826 * np.median(np.abs(r[keep] - np.median(r[keep])))
        new = np.abs(r) <= OUTLIER_MADS * max(mad, 1e-12)
        if np.array_equal(new, keep):
            break
        keep = new
    rk = r[keep]
    dof = max(1, int(keep.sum()) - len(theta))
    cov = (rk @ rk / dof) * np.linalg.pinv(a[keep].T @ a[keep])
    return theta, np.sqrt(np.maximum(np.diag(cov), 0.0)), r, keep


def _segments(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of each run of True."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(int), 0]))
    return list(zip(edges[::2], edges[1::2]))


def _motor_torque(model: RobotModel, rec: Recording, alignment: str) -> np.ndarray:
    """N C i of each interval, indexed by the sample that ends it: the effort plus the friction the
    driver's model took off it, from the sample that starts or ends the interval."""
    tau = rec.effort_nm + friction_torque_nm(model.actuator, rec.qd_rad_s)
    if alignment == "start":
        tau = np.vstack((tau[:1], tau[:-1]))
    elif alignment != "end":
        raise ValueError(f"alignment must be one of {ALIGNMENTS}, got {alignment!r}")
    return rec.smooth_like_angles(tau)


def _intervals(rec: Recording, mask: np.ndarray, skip_start: int, skip_end: int) -> np.ndarray:
    """Indices k of the intervals k -> k+1 inside each run of mask, trimmed at both ends."""
    out = []
    for a, b in _segments(mask):
        lo, hi = a + skip_start, b - 1 - skip_end
        if hi > lo:
            out.append(np.arange(lo, hi))
    return np.concatenate(out) if out else np.zeros(0, dtype=int)


def _interval_state(rec: Recording, k: np.ndarray) -> tuple[np.ndarray, ...]:
    """Interval k -> k+1: its length and the smoothed angles, rates, accelerations at its middle."""
    qs, qds, qdds = rec.smoothed()
    dt = rec.t_s[k + 1] - rec.t_s[k]
    return dt, 0.5 * (qs[k] + qs[k + 1]), 0.5 * (qds[k] + qds[k + 1]), 0.5 * (qdds[k] + qdds[k + 1])


def stance_rows(model: RobotModel, rec: Recording, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A theta = b for the stance intervals, columns as PARAMETERS (module docstring, 2)."""
    stance = np.array([p in STANCE_PHASES for p in rec.phase])
    k = _intervals(rec, stance, SKIP_AFTER_TOUCHDOWN, SKIP_BEFORE_LIFTOFF)
    if len(k) < 10:
        raise IdentificationError(f"only {len(k)} stance intervals; record more hops")
    g, t, geo, act = model.gravity_m_s2, model.mass_terms(), model.geometry, model.actuator
    dt, q, qd, qdd = _interval_state(rec, k)
    s1, c1, s2, c2 = np.sin(q[:, 0]), np.cos(q[:, 0]), np.sin(q[:, 1]), np.cos(q[:, 1])
    # the trunk's rate and acceleration with the toe standing: z_dot = -p_z_dot, z_dd its derivative
    zd = -(geo.l1_m * s1 * qd[:, 0] + geo.l2_m * s2 * qd[:, 1])
    zdd = -(geo.l1_m * (s1 * qdd[:, 0] + c1 * qd[:, 0] ** 2) + geo.l2_m * (s2 * qdd[:, 1] + c2 * qd[:, 1] ** 2))
    n = np.stack((geo.l1_m * geo.l2_m * np.sin(q[:, 1] - q[:, 0]), geo.l2_m * c2, -geo.l1_m * c1), axis=1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    links_kg = t.total - model.trunk_mass_kg
    c12, s12 = np.cos(q[:, 0] - q[:, 1]), np.sin(q[:, 0] - q[:, 1])
    # links' part of M s_dd + h + dV/ds
    r0 = links_kg * zdd + t.a1 * s1 * qdd[:, 0] + t.a2 * s2 * qdd[:, 1] \
        + t.a1 * c1 * qd[:, 0] ** 2 + t.a2 * c2 * qd[:, 1] ** 2 + g * links_kg
    r1 = t.a1 * s1 * zdd + t.b11 * qdd[:, 0] + t.b12 * c12 * qdd[:, 1] + t.b12 * s12 * qd[:, 1] ** 2 + g * t.a1 * s1
    r2 = t.a2 * s2 * zdd + t.b12 * c12 * qdd[:, 0] + t.b22 * qdd[:, 1] - t.b12 * s12 * qd[:, 0] ** 2 + g * t.a2 * s2
    tau_k = tau[k + 1]
    th = np.tanh(qd / act.friction_velocity_eps_rad_s)
    rail = np.tanh(zd / model.rail_friction_velocity_eps_m_s)
    a = np.stack((-(n[:, 1] * tau_k[:, 0] + n[:, 2] * tau_k[:, 1]),
                  n[:, 1] * qd[:, 0] + n[:, 2] * qd[:, 1],
                  n[:, 1] * th[:, 0] + n[:, 2] * th[:, 1],
                  n[:, 0] * rail * (zd > 0), n[:, 0] * rail * (zd < 0),
                  n[:, 0] * (zdd + g)), axis=1)
    b = -(n[:, 0] * r0 + n[:, 1] * r1 + n[:, 2] * r2)
    ok = np.all(np.isfinite(a), axis=1) & np.isfinite(b)
    return a[ok], b[ok]


def flight_rows(model: RobotModel, rec: Recording, tau: np.ndarray, total_kg: float,
                apex_s: Sequence[tuple[float, float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """A theta_f = b for the flight intervals, theta_f = (kappa, B, S, f_up, f_down) (module
    docstring); apex_s: (t_liftoff, t_apex, t_landing) per hop, for the sign of the rail friction."""
    flight = np.array([p == "flight" for p in rec.phase])
    k = _intervals(rec, flight, SKIP_AFTER_LIFTOFF, SKIP_BEFORE_TOUCHDOWN)
    tm = 0.5 * (rec.t_s[k] + rec.t_s[k + 1])
    sign = np.full(len(k), np.nan)
    for t_lo, t_apex, t_td in apex_s:
        inside = (tm > t_lo) & (tm < t_td)
        sign[inside & (tm < t_apex - APEX_GUARD_S)] = 1.0
        sign[inside & (tm > t_apex + APEX_GUARD_S)] = -1.0
    keep = np.isfinite(sign)
    k, sign = k[keep], sign[keep]
    if len(k) < 10:
        raise IdentificationError(f"only {len(k)} flight intervals away from the apex; record more hops")
    t, act = model.mass_terms(), model.actuator
    dt, q, qd, qdd = _interval_state(rec, k)
    s1, c1, s2, c2 = np.sin(q[:, 0]), np.cos(q[:, 0]), np.sin(q[:, 1]), np.cos(q[:, 1])
    c12, s12 = np.cos(q[:, 0] - q[:, 1]), np.sin(q[:, 0] - q[:, 1])
    h0 = t.a1 * c1 * qd[:, 0] ** 2 + t.a2 * c2 * qd[:, 1] ** 2
    coupling = t.a1 * s1 * qdd[:, 0] + t.a2 * s2 * qdd[:, 1]
    tau_k = tau[k + 1]
    th = np.tanh(qd / act.friction_velocity_eps_rad_s)
    rows_a, rows_b = [], []
    for i, (ai, si) in enumerate(((t.a1, s1), (t.a2, s2))):
        inertial = (t.b11 * qdd[:, 0] + t.b12 * c12 * qdd[:, 1] + t.b12 * s12 * qd[:, 1] ** 2 if i == 0 else
                    t.b12 * c12 * qdd[:, 0] + t.b22 * qdd[:, 1] - t.b12 * s12 * qd[:, 0] ** 2)
        w = ai * si / total_kg
        rows_a.append(np.stack((tau_k[:, i], -qd[:, i], -th[:, i], w * (sign > 0), -w * (sign < 0)), axis=1))
        rows_b.append(inertial - w * (h0 + coupling))
    a, b = np.concatenate(rows_a), np.concatenate(rows_b)
    ok = np.all(np.isfinite(a), axis=1) & np.isfinite(b)
    return a[ok], b[ok]


def flights(model: RobotModel, rec: Recording) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per complete flight: the centre of mass's speed at liftoff [m/s], how much higher it lands
    [m] (both from the joint angles and rates, the toe on the ground), the flight time [s], and
    the time of the liftoff [s]."""
    m = leg_measures(model, rec.q_rad, rec.qd_rad_s)   # at the ends of the stances: as measured
    com = m.hip_above_toe_m - m.com_below_hip_m          # the centre of mass above the toe, standing
    com_rate = m.hip_rate_m_s - m.com_below_hip_rate_m_s
    stance = np.array([p in STANCE_PHASES for p in rec.phase])
    v, delta, duration, t0 = [], [], [], []
    for t_lo, t_td in rec.hops:
        if not (math.isfinite(t_lo) and math.isfinite(t_td) and t_td > t_lo):
            continue
        i_lo = int(np.searchsorted(rec.t_s, t_lo)) - 1          # the last sample before liftoff: toe down
        i_td = int(np.searchsorted(rec.t_s, t_td))              # the first sample after touchdown: toe down
        # the planner declares liftoff from the force of the interval before a sample and dates it
        # where that force reaches zero, which may be after the sample: the toe is down at i_lo
        # (in a bag the phases are placed by their receive time, a sample or two late)
        recent = rec.phase[max(0, i_lo - 3):i_lo + 1]
        if i_lo < 1 or i_td + 3 >= len(rec.t_s) or t_lo - rec.t_s[i_lo] > 0.006 \
                or not any(p in STANCE_PHASES + ("liftoff",) for p in recent) or not stance[i_td:i_td + 4].any():
            continue
        # carried to the (back-dated) liftoff and touchdown times with the rates there
        acc = (com_rate[i_lo] - com_rate[i_lo - 1]) / (rec.t_s[i_lo] - rec.t_s[i_lo - 1])
        gap = t_lo - rec.t_s[i_lo]
        v.append(com_rate[i_lo] + acc * gap)
        com_lo = com[i_lo] + com_rate[i_lo] * gap + 0.5 * acc * gap * gap
        com_td = com[i_td] - com_rate[i_td] * (rec.t_s[i_td] - t_td)
        delta.append(com_td - com_lo)
        duration.append(t_td - t_lo)
        t0.append(t_lo)
    return np.array(v), np.array(delta), np.array(duration), np.array(t0)


def flight_time_s(v_m_s: np.ndarray, delta_m: np.ndarray, g_up: float, g_down: float) -> np.ndarray:
    """The flight time of a centre of mass leaving at v, rising at g_up, landing delta higher at g_down."""
    rise = v_m_s ** 2 / (2 * g_up)
    return v_m_s / g_up + np.sqrt(np.maximum(2 * (rise - delta_m) / g_down, 0.0))


def identify(model: RobotModel, recordings: Sequence[Recording]) -> Identification:
    """Steps 1 and 2 over every recording, iterated (module docstring)."""
    if not recordings:
        raise IdentificationError("no recordings")
    links_kg = model.mass_terms().total - model.trunk_mass_kg
    act, g = model.actuator, model.gravity_m_s2
    nominal = np.array([1.0, act.viscous_friction_nms_per_rad, act.static_friction_nm, model.rail_friction_n,
                        model.rail_friction_n, model.trunk_mass_kg])
    flights_of = [flights(model, r) for r in recordings]
    if sum(len(f[0]) for f in flights_of) < MIN_FLIGHTS:
        raise IdentificationError(f"{sum(len(f[0]) for f in flights_of)} complete hops; at least {MIN_FLIGHTS} are "
                                  "needed (record more)")
    best = None
    for alignment in ALIGNMENTS:
        taus = [_motor_torque(model, r, alignment) for r in recordings]
        stance = [stance_rows(model, r, tau) for r, tau in zip(recordings, taus)]
        a_s, b_s = np.concatenate([p[0] for p in stance]), np.concatenate([p[1] for p in stance])
        theta = nominal.copy()
        for _ in range(ITERATIONS):
            total = theta[5] + links_kg
            g_up = g + theta[3] / total
            rows = []
            for r, tau, (v, _, _, t0) in zip(recordings, taus, flights_of):
                apexes = [(t_lo, t_lo + max(vv, 0.0) / g_up, t_lo + 10.0) for vv, t_lo in zip(v, t0)]
                # each flight ends at the next touchdown: the flight mask bounds it
                rows.append(flight_rows(model, r, tau, total, apexes))
            a_f, b_f = np.concatenate([p[0] for p in rows]), np.concatenate([p[1] for p in rows])
            theta_f, se_f, res_f, keep_f = _least_squares(a_f, b_f, theta[:5])
            b_m = b_s - a_s[:, :5] @ theta_f
            theta_m, se_m, res_s, keep_s = _least_squares(a_s[:, 5:], b_m, theta[5:])
            theta = np.r_[theta_f, theta_m]
        score = _spread(res_f[keep_f]) / max(_spread(b_f), 1e-12)   # the share of the motion left unexplained
        if best is None or score < best[0]:
            best = (score, alignment, theta, np.r_[se_f, se_m], res_f[keep_f], res_s[keep_s], len(b_f), len(b_s))
    assert best is not None
    _, alignment, theta, se, res_f, res_s, n_f, n_s = best
    estimates = {name: Estimate(name, float(v), float(e)) for name, v, e in zip(PARAMETERS, theta, se)}
    out = Identification(estimates, alignment, links_kg, g, n_f, n_s, _spread(res_f), _spread(res_s), res_f, res_s,
                         np.zeros(0), np.zeros(0), np.zeros(0))
    v = np.concatenate([f[0] for f in flights_of])
    delta = np.concatenate([f[1] for f in flights_of])
    out.flight_time_s = np.concatenate([f[2] for f in flights_of])
    out.flight_time_predicted_s = flight_time_s(v, delta, out.g_up_m_s2, out.g_down_m_s2)
    out.v_liftoff_m_s = v
    return out


# ---------------------------------------------------------------------------------------------
# The simulation-based correction: the bias of the method and standard errors that hold

#: simulate(values, like, seed, ground_scale) -> Recording: a run like `like` (its length, its
#: targets, its sensors' noise) of the plant with these PARAMETERS values, on the model's ground
#: with its stiffness times ground_scale. hop_sim.identify_sim provides it (the closed-loop core).
Simulator = Callable[[Mapping[str, float], Recording, int, float], Recording]


@dataclass(frozen=True)
class CorrectionSettings:
    """config/identification.yaml (hop_identify.correction)."""

    replicates: int = 4                    # simulated runs per iteration
    iterations: int = 2                    # of theta = theta_raw - bias(theta)
    ground_stiffness_factor: float = 10.0  # the ground's stiffness is known within this factor either way
    seed: int = 1000

    def __post_init__(self) -> None:
        if self.replicates < 2 or self.iterations < 1 or not self.ground_stiffness_factor >= 1.0:
            raise ValueError(f"correction needs replicates >= 2, iterations >= 1, ground_stiffness_factor >= 1; "
                             f"got {self}")

    @property
    def runs(self) -> int:
        """Simulated runs per recording: every iteration's, and one at each end of the ground's range."""
        return self.iterations * self.replicates + (2 if self.ground_stiffness_factor > 1.0 else 0)


@dataclass(frozen=True)
class Uncertainty:
    """One parameter's correction and the parts of its standard error (all in its unit)."""

    raw: float           # the least-squares estimate from the recordings
    bias: float          # what the method does to a simulated plant with the corrected values (subtracted)
    regression: float    # sigma^2 (A^T A)^-1 of the raw fit: statistical, assumes white residuals
    replicates: float    # the spread of the simulated runs' estimates (noise, smoothing, data), x sqrt(1 + 1/n)
    iteration: float     # how much the last iteration still moved the corrected value
    ground: float        # the bias's change over the ground's stiffness range, as a uniform spread

    @property
    def total(self) -> float:
        return math.sqrt(max(self.regression, self.replicates) ** 2 + self.iteration ** 2 + self.ground ** 2)


def simulated_values(values: Mapping[str, float]) -> dict[str, float]:
    """The PARAMETERS a simulated plant with these values has: its rail has one friction, the
    mean of rising and falling, and nothing negative."""
    out = {name: max(float(values[name]), 0.0) for name in PARAMETERS}
    out["rail_up_n"] = out["rail_down_n"] = 0.5 * (out["rail_up_n"] + out["rail_down_n"])
    return out


def sensor_noise(rec: Recording) -> tuple[float, float, float]:
    """What the recording's sensors do: (angle noise [rad], velocity noise [rad/s], encoder counts
    per revolution, 0 if the angles lie on no lattice), from the recording alone. The velocity noise
    is the robust spread of the measured rates about the Savitzky-Golay rates of the angles; the
    encoder's step the smallest angle change, if every change is a whole number of it; the angle
    noise what the Savitzky-Golay residual has beyond that step's."""
    q_s, qd_s, _ = rec.smoothed()
    ok = np.isfinite(qd_s).all(axis=1)
    velocity = _spread((np.asarray(rec.qd_rad_s)[ok] - qd_s[ok]).ravel())
    step = np.abs(np.diff(np.asarray(rec.q_rad, dtype=float), axis=0)).ravel()
    step = step[step > 1e-12]
    counts, quantum = 0.0, 0.0
    if len(step) > 100:
        q0 = float(np.min(step))
        if np.quantile(np.abs(step / q0 - np.round(step / q0)), 0.99) < 0.01:
            counts, quantum = 2.0 * math.pi / q0, q0
    resid = (np.asarray(rec.q_rad) - q_s)[ok].ravel()
    # the residual of a Savitzky-Golay fit keeps 1 - c0 of white noise's variance (c0: its centre weight)
    from scipy.signal import savgol_coeffs

    kept = 1.0 - float(savgol_coeffs(SMOOTH_WINDOW, 3)[SMOOTH_WINDOW // 2])
    white = _spread(resid) ** 2 / kept - quantum ** 2 / 12.0
    return math.sqrt(max(white, 0.0)), velocity, counts


def _vector(result: Identification) -> np.ndarray:
    return np.array([result.value(name) for name in PARAMETERS])


def corrected_identify(model: RobotModel, recordings: Sequence[Recording], simulate: Simulator,
                       settings: CorrectionSettings = CorrectionSettings()) -> Identification:
    """identify(), its bias removed and its standard errors made to hold, by simulation: the
    estimate is theta = theta_raw - bias(theta), where bias(theta) is what identify() does to
    simulated runs like the recorded ones (same length, targets, sensor noise) of a plant with
    theta (indirect inference, iterated `iterations` times from theta_raw). The standard error of
    each value (Uncertainty.total) combines the regression's or, if larger, the spread over the
    simulated runs' noise; how much the last iteration still moved it; and how much the bias
    changes if the ground is ground_stiffness_factor stiffer or softer than the model's. What it
    cannot hold: a plant whose structure differs from the rigid-body model's (links, rotors)."""
    raw = identify(model, recordings)
    theta_raw = _vector(raw)
    theta = theta_raw.copy()
    history = [theta]
    n = settings.replicates

    def estimate(values: np.ndarray, seed: int, ground_scale: float) -> np.ndarray:
        sims = [simulate(dict(zip(PARAMETERS, values)), rec, seed + 97 * j, ground_scale)
                for j, rec in enumerate(recordings)]
        try:
            return _vector(identify(model, sims))
        except IdentificationError as err:
            raise IdentificationError(f"the simulated runs of the correction could not be identified ({err}); "
                                      "use --no-correction") from err

    for it in range(settings.iterations):   # at least one (CorrectionSettings): plant and reps are set
        plant = theta
        truth = np.array([simulated_values(dict(zip(PARAMETERS, plant)))[name] for name in PARAMETERS])
        reps = np.array([estimate(plant, settings.seed + 1000 * it + i, 1.0) for i in range(n)])
        theta = theta_raw - (reps.mean(axis=0) - truth)
        history.append(theta)
    f = settings.ground_stiffness_factor
    ground = np.zeros(len(PARAMETERS))
    if f > 1.0:
        seed0 = settings.seed + 1000 * (settings.iterations - 1)
        for scale in (1.0 / f, f):
            ground = np.maximum(ground, np.abs(estimate(plant, seed0, scale) - reps[0]))
    ground /= math.sqrt(3.0)
    spread = reps.std(axis=0, ddof=1) * math.sqrt(1.0 + 1.0 / n)
    moved = np.abs(history[-1] - history[-2])
    uncertainty = {name: Uncertainty(raw=float(theta_raw[i]), bias=float(theta_raw[i] - theta[i]),
                                     regression=raw.estimates[name].std_error, replicates=float(spread[i]),
                                     iteration=float(moved[i]), ground=float(ground[i]))
                   for i, name in enumerate(PARAMETERS)}
    out = dataclasses.replace(raw, estimates={name: Estimate(name, float(theta[i]), uncertainty[name].total)
                                              for i, name in enumerate(PARAMETERS)},
                              uncertainty=uncertainty, correction=settings)
    v = out.v_liftoff_m_s
    delta = np.concatenate([flights(model, r)[1] for r in recordings])
    out.flight_time_predicted_s = flight_time_s(v, delta, out.g_up_m_s2, out.g_down_m_s2)
    return out


def _spread(r: np.ndarray) -> float:
    """A robust standard deviation (1.4826 MAD)."""
    return float(1.4826 * np.median(np.abs(r - np.median(r)))) if len(r) else math.nan


# ---------------------------------------------------------------------------------------------
# hop-identify: bags in, a fit report and a robot.yaml overlay out

def recording_from_bag(bag: Path, joints: Sequence[str]) -> Recording:
    """A Recording from a bag of hop-record (or ros2 bag record): /joint_states with the effort,
    /hop/phase (placed on the joint states' time line), /hop/hop_report (liftoff, landing)."""
    from hop_height.analyze import phase_at, read_run

    d = read_run(bag, joints)
    if len(d.js_t) < 100:
        raise IdentificationError(f"{bag}: {len(d.js_t)} joint states; nothing to identify from")
    if not np.isfinite(d.effort).all():
        raise IdentificationError(f"{bag}: joint states without effort (the torque from the current)")
    if not d.phases:
        raise IdentificationError(f"{bag}: no /hop/phase (the planner's phases are needed)")
    hops = [(r["t_liftoff_s"], r["t_landing_s"]) for r in d.reports]
    targets = [(r["t_touchdown_s"], r["target_m"]) for r in d.reports]
    return Recording(d.js_t, d.q, d.qd, d.effort, phase_at(d, d.js_t), hops, targets)


def overlay_text(result: Identification, model: RobotModel, sources: Sequence[str], base: str) -> str:
    """The robot.yaml overlay with its provenance in comments."""
    import datetime as _dt

    import yaml

    values = result.overlay_values(model)
    tree: dict[str, Any] = {}
    for key, value in values.items():
        node = tree
        *parents, leaf = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = round(float(value), 6)
    when = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    lines = [f"# robot.yaml overlay written by hop-identify, {when}",
             f"# use: --robot-params {base},THIS_FILE (later files win); ros2 run: a second --params-file",
             f"# from: {', '.join(str(s) for s in sources)}",
             f"# model: {base}; torque of an interval: the effort of the sample that {result.alignment}s it",
             f"# fit: {result.rows_flight} flight rows (spread {result.spread_flight_nm:.4f} N m), "
             f"{result.rows_stance} stance rows (spread {result.spread_stance_n:.4f} N); flight-time check over "
             f"{len(result.flight_time_s)} hops: rms "
             f"{1000 * _rms(result.flight_time_s - result.flight_time_predicted_s):.1f} ms",
             ("# estimates (corrected by simulation; standard errors: noise, correction, ground; raw fit beside):"
              if result.uncertainty else "# estimates (raw fit; statistical standard errors):")]
    lines += [f"#   {e.name}: {e.value:.5g} +- {e.std_error:.2g}"
              + (f" (raw {result.uncertainty[e.name].raw:.5g})" if result.uncertainty else "")
              for e in result.estimates.values()]
    return "\n".join(lines) + "\n" + yaml.safe_dump({"/**": {"ros__parameters": tree}}, sort_keys=False)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else math.nan


def model_values(model: RobotModel) -> dict[str, float]:
    """A model's values of PARAMETERS (the base, or the truth of a simulated plant)."""
    act = model.actuator
    return {"torque_scale": 1.0, "viscous_friction_nms_per_rad": act.viscous_friction_nms_per_rad,
            "static_friction_nm": act.static_friction_nm, "rail_up_n": model.rail_friction_n,
            "rail_down_n": model.rail_friction_n, "trunk_kg": model.trunk_mass_kg}


def report_markdown(result: Identification, model: RobotModel, truth: RobotModel | None, sources: Sequence[str],
                    overlay: Path, figure: str) -> str:
    base = model_values(model)
    true = model_values(truth) if truth is not None else None
    if truth is not None:
        true["torque_scale"] = truth.actuator.torque_constant_nm_per_a / model.actuator.torque_constant_nm_per_a
    u = result.uncertainty
    lines = ["# Plant identification (hop-identify)", "", f"From: {', '.join(f'`{s}`' for s in sources)}.", "",
             f"Rows: {result.rows_flight} flight, {result.rows_stance} stance; robust residual spread "
             f"{result.spread_flight_nm:.4f} N m (flight), {result.spread_stance_n:.4f} N (stance). "
             f"Interval torque: the effort of the sample that {result.alignment}s it. Overlay: `{overlay}`.", "",
             "| parameter | estimate | std. error |" + (" raw fit | bias |" if u else "") + " model (base) |"
             + (" true | error | error / std. error |" if true else ""),
             "|---|---:|---:|" + ("---:|---:|" if u else "") + "---:|" + ("---:|---:|---:|" if true else "")]
    for name, e in result.estimates.items():
        row = f"| {name} | {e.value:.4f} | {e.std_error:.2g} |"
        if u:
            row += f" {u[name].raw:.4f} | {u[name].bias:+.2g} |"
        row += f" {base[name]:.4f} |"
        if true:
            z = (e.value - true[name]) / e.std_error if e.std_error > 0 else math.inf
            row += f" {true[name]:.4f} | {100 * (e.value / true[name] - 1):+.1f} % | {z:+.1f} |"
        lines.append(row)
    if u:
        c = result.correction
        lines += ["", f"Corrected by simulation ({c.iterations} iterations of {c.replicates} simulated runs like the "
                  "recorded ones, of a plant with the corrected values: estimate = raw fit - bias). The standard "
                  "error combines, per parameter [in its unit]:", "",
                  "| parameter | regression | simulated runs | last iteration | ground "
                  "x/" f"{c.ground_stiffness_factor:g} |",
                  "|---|---:|---:|---:|---:|"]
        lines += [f"| {name} | {x.regression:.2g} | {x.replicates:.2g} | {x.iteration:.2g} | {x.ground:.2g} |"
                  for name, x in u.items()]
        lines += ["", "(the larger of the first two, then in quadrature). They hold for a plant of the model's "
                  "structure (links, rotors as in the model); a real leg's other differences are not in them."]
    else:
        lines += ["", "The standard errors are statistical (the raw fit, no correction): they assume the model's "
                  "structure and white residuals, so systematic errors are not in them."]
    errors_s = result.flight_time_predicted_s - result.flight_time_s
    mean_error_ms = 1000 * float(np.mean(errors_s)) if len(result.flight_time_s) else math.nan
    lines += ["", f"g_up = {result.g_up_m_s2:.3f} m/s^2, g_down = {result.g_down_m_s2:.3f} m/s^2 (total mass "
              f"{result.total_mass_kg:.3f} kg).", "",
              f"Check (no fitted equation in it): {len(result.flight_time_s)} flight times predicted from the "
              f"liftoff speed with g_up, g_down: error mean "
              f"{mean_error_ms:+.1f} ms, rms {1000 * _rms(errors_s):.1f} ms.", "",
              f"![residuals]({figure})", ""]
    return "\n".join(lines)


def figure_residuals(path: Path, result: Identification) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    axes[0].hist(result.residuals_flight_nm, bins=80, color="tab:blue")
    axes[0].set_title("flight rows: residual [N m]", fontsize=9)
    axes[1].hist(result.residuals_stance_n, bins=80, color="tab:orange")
    axes[1].set_title("stance rows: residual [N]", fontsize=9)
    if len(result.flight_time_s):
        axes[2].plot(result.v_liftoff_m_s, 1000 * (result.flight_time_predicted_s - result.flight_time_s), "o")
    axes[2].axhline(0.0, color="k", lw=0.6)
    axes[2].set_xlabel("liftoff speed of the centre of mass [m/s]")
    axes[2].set_title("flight time: predicted - measured [ms]", fontsize=9)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


#: corrector(params, settings_file) -> (simulator, settings): what hop-identify's correction runs on
#: (hop_sim.identify_sim.main passes the closed-loop core's; without one the raw fit is reported).
Corrector = Callable[[Mapping[str, Any], str], tuple[Simulator, CorrectionSettings]]


def main(argv: Sequence[str] | None = None, corrector: Corrector | None = None) -> int:
    import argparse
    import sys
    import time

    from hop_height.bag import BagError
    from hop_vmc.config import config_path, load_parameters

    ap = argparse.ArgumentParser(prog="hop-identify", description="identify the plant from recorded hops: a fit "
                                 "report and a robot.yaml overlay")
    ap.add_argument("bags", nargs="+", help="rosbag2 bags of hop runs (hop-record or ros2 bag record)")
    ap.add_argument("--robot-params", default=str(config_path("robot.yaml")),
                    help="the model the fit starts from (base.yaml,overlay.yaml allowed)")
    ap.add_argument("--out", default="identification", help="folder for overlay.yaml, report.md, residuals.png")
    ap.add_argument("--truth", default="", help="a simulated plant's parameter file (sim.yaml): reported beside")
    ap.add_argument("--identification-params", default="",
                    help="the correction's settings (default config/identification.yaml)")
    ap.add_argument("--no-correction", action="store_true",
                    help="the raw least-squares fit, without the simulated runs (statistical standard errors only)")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        params = load_parameters(args.robot_params)
        model = RobotModel.from_parameters(params)
        joints = tuple(str(j) for j in params["joints"])
        recordings = [recording_from_bag(Path(b), joints) for b in args.bags]
        truth = RobotModel.from_parameters(load_parameters(args.truth)) if args.truth else None
        if args.no_correction or corrector is None:
            result = identify(model, recordings)
        else:
            simulate, settings = corrector(params, args.identification_params)
            started = time.monotonic()
            result = corrected_identify(model, recordings, simulate, settings)
            print(f"hop-identify: correction from {settings.runs} simulated runs per recording in "
                  f"{time.monotonic() - started:.1f} s", file=sys.stderr)
    except (IdentificationError, BagError, ValueError, KeyError) as err:
        print(f"hop-identify: {err}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    overlay = out / "overlay.yaml"
    overlay.write_text(overlay_text(result, model, args.bags, args.robot_params))
    figure_residuals(out / "residuals.png", result)
    report = report_markdown(result, model, truth, args.bags, overlay, "residuals.png")
    (out / "report.md").write_text(report)
    print(report)
    print(f"overlay: {overlay}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
