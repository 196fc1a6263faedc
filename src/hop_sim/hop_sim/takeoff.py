"""Simulated takeoffs, from the bottom at rest to the apex, vectorised (paper section 5.1, Fig. 7).

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from hop_sim.dynamics import GroundParams, PlantState, flight_step, rest_state_on_ground, step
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
    flight_dt_s: float = 0.0           # the step with the foot off the ground (0: dt_s)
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


class _Batch(NamedTuple):
    """The unfinished samples of a batch, every field aligned with `idx` (their places in the full one)."""

    idx: NDArray[np.int64]
    state: PlantState
    switched: NDArray[np.bool_]     # the flight VMC is on
    lifted: NDArray[np.bool_]       # left the ground (and not landed again)
    applied: FloatArray             # the currents during this period (one period of delay)
    next_applied: FloatArray        # ... and during the next one
    mean_force: FloatArray          # the normal force over the last period
    loaded_t: FloatArray            # time, height and rate at the end of the last loaded step
    loaded_z: FloatArray
    loaded_zd: FloatArray

    def take(self, sel: NDArray[Any]) -> "_Batch":
        return _Batch(*(v.take(sel) if isinstance(v, PlantState) else v[sel] for v in self))

    @staticmethod
    def join(parts: list["_Batch"]) -> "_Batch":
        if len(parts) == 1:
            return parts[0]
        return _Batch(*(PlantState.join(v) if isinstance(v[0], PlantState) else np.concatenate(v) for v in zip(*parts)))


def _one_period(model: RobotModel, ground: GroundParams, b: _Batch, substeps: int, t0_s: float,
                out: dict[str, FloatArray], airborne: bool = False) -> tuple[_Batch, NDArray[np.bool_]]:
    """One control period of `substeps` steps with the batch's currents held (dynamics.step, or
    flight_step for a batch whose feet are off the ground): the first liftoff of each sample and
    its apex written into `out` (full-batch arrays); (the batch after it, at apex)."""
    dt = model.control_period_s / substeps
    state, lifted = b.state, b.lifted.copy()
    loaded_t, loaded_z, loaded_zd = b.loaded_t.copy(), b.loaded_z.copy(), b.loaded_zd.copy()
    done = np.zeros(b.idx.size, dtype=bool)
    mean_force = np.zeros(b.idx.size)
    kin = acc = None
    for j in range(substeps):
        if airborne:
            state, info, acc = flight_step(model, ground, state, b.applied, dt, acc)
        else:
            state, info = step(model, ground, state, b.applied, dt, kin=kin)
            kin = info.kin
        t = t0_s + (j + 1) * dt
        mean_force += info.grf_z_n / substeps
        loaded = state.contact & (info.grf_z_n > 0.0)
        if np.any(loaded):
            loaded_t[loaded], loaded_z[loaded], loaded_zd[loaded] = t, state.z_m[loaded], state.zd_m_s[loaded]
        first = info.liftoff & ~lifted
        if np.any(first):
            where = b.idx[first]
            out["lo_speed"][where] = loaded_zd[first]
            out["lo_time"][where] = loaded_t[first]
            out["lo_height"][where] = loaded_z[first]
            lifted |= first
        # a foot that lands again before the apex (a stumble) is not a takeoff
        lifted &= ~info.touchdown
        at_apex = lifted & ~done & (state.zd_m_s <= 0.0)
        out["apex"][b.idx[at_apex]] = state.z_m[at_apex]
        done |= at_apex
    return b._replace(state=state, lifted=lifted, mean_force=mean_force, loaded_t=loaded_t, loaded_z=loaded_z,
                      loaded_zd=loaded_zd), done


def simulate_takeoff(model: RobotModel, ground: GroundParams, setup: TakeoffSetup,
                     k_n_per_m: FloatArray, h_b_m: FloatArray) -> TakeoffResult:
    """Simulate len(k) takeoffs at once (k and h_B broadcast to one flat batch). The rise counts from
    the trunk's height at the end of the last step with a normal force (the physical liftoff) to
    the apex; a foot that lands again before the apex is no takeoff (NaN). Steps of dt_s, and of
    flight_dt_s for a sample whose foot is off the ground at a period's start (no stiff contact)."""
    k_arr, hb_arr = np.broadcast_arrays(np.asarray(k_n_per_m, float), np.asarray(h_b_m, float))
    k_arr, hb_arr = k_arr.ravel(), hb_arr.ravel()
    n = k_arr.size
    state, takeoff_gains, flight_gains, applied = at_the_bottom(model, ground, setup, k_arr, hb_arr)
    period = model.control_period_s
    substeps = max(1, int(round(period / setup.dt_s)))
    flight_substeps = max(1, int(round(period / (setup.flight_dt_s or setup.dt_s))))
    out = {name: np.full(n, np.nan) for name in ("lo_speed", "lo_time", "lo_height", "apex")}
    peak = np.zeros(n)
    lifted_all, done_all = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    b = _Batch(np.arange(n), state, np.zeros(n, dtype=bool), np.zeros(n, dtype=bool), applied, applied,
               np.full(n, np.inf), np.full(n, np.nan), state.z_m.copy(), state.zd_m_s.copy())
    for count in range(int(np.ceil(setup.max_time_s / period))):
        gains = np.where(b.switched[:, None], flight_gains, takeoff_gains[b.idx])
        cmd = vmc_step(model.geometry, model.actuator, b.state.q_rad, b.state.qd_rad_s, gains)
        b = b._replace(switched=b.switched | flight_now(setup, cmd.leg.length_m, b.mean_force),
                       next_applied=cmd.current_a)
        peak[b.idx] = np.maximum(peak[b.idx], np.abs(b.applied).max(axis=-1))
        airborne = b.lifted & ~b.state.contact
        if flight_substeps != substeps and np.any(airborne):
            groups = [(b.take(~airborne), substeps), (b.take(airborne), flight_substeps)]
        else:
            groups = [(b, substeps)]
        parts = [_one_period(model, ground, g, m, count * period, out, m != substeps) for g, m in groups
                 if g.idx.size]
        b = _Batch.join([p for p, _ in parts])
        done = np.concatenate([d for _, d in parts])
        b = b._replace(applied=b.next_applied)
        if np.any(done):
            done_all[b.idx[done]] = True
            lifted_all[b.idx[done]] = b.lifted[done]
            b = b.take(~done)
            if b.idx.size == 0:
                break
    ok = done_all & lifted_all
    lo_height, apex = out["lo_height"], out["apex"]
    return TakeoffResult(np.where(ok, apex - lo_height, np.nan), np.where(ok, out["lo_speed"], np.nan),
                         np.where(ok, out["lo_time"], np.nan), np.where(ok, lo_height, np.nan),
                         np.where(ok, apex, np.nan), peak, ok)
