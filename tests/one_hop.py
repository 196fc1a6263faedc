"""One hop of the rigid-body leg (hop_sim.dynamics) from a bottom, for the summit tests: the
physical liftoff and touchdown with the trunk's height, the hip's height above the toe and the
joints at each, the flight's joints, and the trunk's true apex."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from hop_sim.dynamics import GroundParams, rest_state_on_ground, step
from hop_vmc.kinematics import forward_kinematics
from hop_vmc.vmc import vmc_step


class Event(NamedTuple):
    t_s: float
    z_m: float          # the trunk in the world
    hip_m: float        # the hip above the toe, from the joints
    q_rad: np.ndarray


class Hop(NamedTuple):
    liftoff: Event
    touchdown: Event
    flight: list[tuple[float, np.ndarray]]   # (t, q) of every step in the air
    apex_m: float


def one_hop(model, k: float, h_b: float, dt: float = 1e-4) -> Hop:
    """Bottom -> takeoff VMC -> liftoff -> flight VMC (the leg pulled up) -> touchdown."""
    ground = GroundParams()
    state = rest_state_on_ground(model, ground, np.array([h_b]))
    takeoff = np.array([[0.6, 0.0, k, 0.0, 100.0, 4.0]])
    flight = np.array([[0.5, 0.0, 1000.0, 30.0, 100.0, 4.0]])
    t, gains, lo, apex, path = 0.0, takeoff, None, -np.inf, []
    while t < 3.0:
        cur = vmc_step(model.geometry, model.actuator, state.q_rad, state.qd_rad_s, gains).current_a
        state, info = step(model, ground, state, cur, dt)
        t += dt
        now = Event(t, float(state.z_m[0]), float(-forward_kinematics(model.geometry, state.q_rad)[0, 1]),
                    state.q_rad[0].copy())
        if info.liftoff[0] and lo is None:
            lo, gains = now, flight
        if lo is not None:
            apex = max(apex, now.z_m)
            path.append((t, now.q_rad))
        if info.touchdown[0] and lo is not None:
            return Hop(lo, now, path, apex)
    raise AssertionError("no hop")
