"""Simulated takeoffs, from the bottom at rest to the apex, vectorised (paper section 5.1, Fig. 7).

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from hop_sim.dynamics import GroundParams, PlantState, rest_state_on_ground, step
from hop_vmc.config import RobotModel
from hop_vmc.vmc import vmc_step

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TakeoffSetup:
    """The controller around one takeoff and the integration settings."""

    takeoff_length_m: float = 0.6
    takeoff_damping_ns_per_m: float = 0.0
    flight_length_m: float = 0.5
    flight_k_n_per_m: float = 1000.0
    flight_c_ns_per_m: float = 30.0
    angle_k_nm_per_rad: float = 100.0
    angle_c_nms_per_rad: float = 4.0
    liftoff_length_m: float = 0.595
    liftoff_force_n: float = 0.0       # > 0: also switch when the period's mean ground force falls below it
    dt_s: float = 1.0e-4
    max_time_s: float = 2.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not np.isfinite(value) or value < 0.0:
                raise ValueError(f"TakeoffSetup.{f.name} must be finite and >= 0, got {value}")
        if self.dt_s <= 0.0:
            raise ValueError("TakeoffSetup.dt_s must be > 0")


class TakeoffResult(NamedTuple):
    """Per sample; NaN where the leg never left the ground."""

    rise_m: FloatArray
    liftoff_speed_m_s: FloatArray
    liftoff_time_s: FloatArray
    liftoff_height_m: FloatArray
    apex_height_m: FloatArray
    peak_current_a: FloatArray
    lifted: NDArray[np.bool_]


def bottom_penetration_m(model: RobotModel, ground: GroundParams, setup: TakeoffSetup,
                         h_b_m: FloatArray) -> FloatArray:
    """How far the foot sits in the ground at the bottom: the flight VMC's radial force at rest
    (k_flight (l_flight - h_B), the leg vertical) plus the foot's weight, on the ground's spring."""
    push_n = np.maximum(setup.flight_k_n_per_m * (setup.flight_length_m - np.asarray(h_b_m, float)), 0.0)
    return (push_n + model.foot_mass_kg * model.gravity_m_s2) / ground.stiffness_n_per_m


def at_the_bottom(model: RobotModel, ground: GroundParams, setup: TakeoffSetup, k_arr: np.ndarray,
                  hb_arr: np.ndarray) -> tuple[PlantState, np.ndarray, np.ndarray, np.ndarray]:
    """Where a takeoff starts (the calibration's procedure, also bench/takeoff_ivp.py's): the batch
    at rest at its bottom heights, sunk into the ground as a landing leaves it, the takeoff and
    flight VMC set points, and the currents in the pipe: at the bottom the flight VMC was still on,
    so its command is the one applied during the first period."""
    n = k_arr.size
    state = rest_state_on_ground(model, ground, hb_arr, penetration_m=bottom_penetration_m(model, ground, setup,
                                                                                           hb_arr))
    takeoff_gains = np.stack((np.full(n, setup.takeoff_length_m), np.zeros(n), k_arr,
                              np.full(n, setup.takeoff_damping_ns_per_m),
                              np.full(n, setup.angle_k_nm_per_rad), np.full(n, setup.angle_c_nms_per_rad)), -1)
    flight_gains = np.array([setup.flight_length_m, 0.0, setup.flight_k_n_per_m, setup.flight_c_ns_per_m,
                             setup.angle_k_nm_per_rad, setup.angle_c_nms_per_rad])
    applied = vmc_step(model.geometry, model.actuator, state.q_rad, state.qd_rad_s,
                       np.broadcast_to(flight_gains, (n, 6))).current_a
    return state, takeoff_gains, flight_gains, applied


def flight_now(setup: TakeoffSetup, leg_length_m: FloatArray, mean_force_n: FloatArray) -> FloatArray:
    """Whether the controller switches to the flight VMC at a period's sample (the calibration's rule,
    also bench/takeoff_ivp.py's): the sampled leg has reached the liftoff length, or (liftoff_force_n
    > 0) the ground's mean normal force over the last period fell below it (inf before the first)."""
    switched = np.asarray(leg_length_m) >= setup.liftoff_length_m
    if setup.liftoff_force_n > 0.0:
        switched = switched | (np.asarray(mean_force_n) < setup.liftoff_force_n)
    return switched


def simulate_takeoff(model: RobotModel, ground: GroundParams, setup: TakeoffSetup,
                     k_n_per_m: FloatArray, h_b_m: FloatArray) -> TakeoffResult:
    """Simulate len(k) takeoffs at once (k and h_B broadcast to one flat batch). The rise counts from
    the trunk's height at the end of the last step with a normal force (the physical liftoff) to
    the apex; a foot that lands again before the apex is no takeoff (NaN)."""
    k_arr, hb_arr = np.broadcast_arrays(np.asarray(k_n_per_m, float), np.asarray(h_b_m, float))
    k_arr, hb_arr = k_arr.ravel(), hb_arr.ravel()
    n = k_arr.size
    state, takeoff_gains, flight_gains, applied = at_the_bottom(model, ground, setup, k_arr, hb_arr)
    substeps = max(1, int(round(model.control_period_s / setup.dt_s)))
    dt = model.control_period_s / substeps
    lo_speed, lo_time, lo_height, apex = (np.full(n, np.nan) for _ in range(4))
    peak = np.zeros(n)
    lifted_all, done_all, switched, lifted = (np.zeros(n, dtype=bool) for _ in range(4))
    # Work on the unfinished samples only: `idx` maps the working batch to the full one.
    idx = np.arange(n)
    t, mean_force = 0.0, np.full(n, np.inf)
    loaded_t, loaded_z, loaded_zd = np.full(n, np.nan), state.z_m.copy(), state.zd_m_s.copy()
    for _ in range(int(np.ceil(setup.max_time_s / model.control_period_s))):
        gains = np.where(switched[:, None], flight_gains, takeoff_gains[idx])
        out = vmc_step(model.geometry, model.actuator, state.q_rad, state.qd_rad_s, gains)
        switched |= flight_now(setup, out.leg.length_m, mean_force)
        peak[idx] = np.maximum(peak[idx], np.abs(applied).max(axis=-1))
        done = np.zeros(idx.size, dtype=bool)
        mean_force = np.zeros(idx.size)
        for _ in range(substeps):
            state, info = step(model, ground, state, applied, dt)
            t += dt
            mean_force += info.grf_z_n / substeps
            loaded = state.contact & (info.grf_z_n > 0.0)
            loaded_t = np.where(loaded, t, loaded_t)
            loaded_z = np.where(loaded, state.z_m, loaded_z)
            loaded_zd = np.where(loaded, state.zd_m_s, loaded_zd)
            first = info.liftoff & ~lifted
            if np.any(first):
                where = idx[first]
                lo_speed[where] = loaded_zd[first]
                lo_time[where] = loaded_t[first]
                lo_height[where] = loaded_z[first]
                lifted |= first
            # a foot that lands again before the apex (a stumble) is not a takeoff
            lifted &= ~info.touchdown
            at_apex = lifted & ~done & (state.zd_m_s <= 0.0)
            apex[idx[at_apex]] = state.z_m[at_apex]
            done |= at_apex
        applied = out.current_a
        if np.any(done):
            done_all[idx[done]] = True
            lifted_all[idx[done]] = lifted[done]
            keep = ~done
            idx, switched, lifted, applied, mean_force, loaded_t, loaded_z, loaded_zd = (
                a[keep] for a in (idx, switched, lifted, applied, mean_force, loaded_t, loaded_z, loaded_zd))
            state = state.take(keep)
            if idx.size == 0:
                break
    ok = done_all & lifted_all
    return TakeoffResult(np.where(ok, apex - lo_height, np.nan), np.where(ok, lo_speed, np.nan),
                         np.where(ok, lo_time, np.nan), np.where(ok, lo_height, np.nan), np.where(ok, apex, np.nan),
                         peak, ok)
